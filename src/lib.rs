//! # usat — indoor positioning of mobile robots from ranges
//!
//! Fixed transmitters (ultrasonic "satellites" on the ceiling, or radio
//! anchors) are ranged by receivers on the robot. This crate turns those
//! ranges into positions, headings and tracks: arrival detectors for the
//! raw signal, position solvers at the Cramér–Rao bound, the paper's EKF
//! and a tightly coupled filter that fuses every range at its reception
//! time, smoothers, setup files, logs and a simulator. It started from
//! Yoon, Kim and Choi (2011), as corrected in `usat-math.md`.
//!
//! # Data flow
//! ```text
//! samples ──[signal detector]──► time of flight ──[RangeModel]──► range
//! ranges of one firing ──► MeasurementEvent ──[Estimator::update]──► PoseEstimate
//!                              (simulator, log file or hardware)
//! ```
//! A [`MeasurementEvent`] is one firing: its emission time, the transmitter,
//! and each receiver's range. Every estimator ([`TightEkf`], [`PaperEkf`],
//! [`Snapshot`] over a [`PositionSolver`]) consumes the same events and
//! returns [`PoseEstimate`]s: position, heading and their covariance.
//!
//! # Conventions
//! SI units everywhere: metres, seconds, radians, m/s. World frame
//! right-handed with z up and origin on the floor; body frame x forward,
//! y left, z up. Heading counter-clockwise from world +x. Settings follow
//! one convention ([`settings`]). Fixed-size nalgebra types at the boundary;
//! no heap allocation per fix or per filter step.
//!
//! # Streaming a filter
//! ```
//! use usat::{Estimator, MeasurementEvent, TightEkf, TightEkfConfig};
//! use usat::sim::Scenario;
//!
//! // The room and robot (here the paper's; a setup file gives yours).
//! let scenario = Scenario::paper(0.5);
//! let mut filter =
//!     TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone())?;
//! // Each firing's ranges as they arrive (here simulated; on a robot, from
//! // the ranging front end).
//! for firing in scenario.simulate(7)? {
//!     let ranges = firing.event.ranges();
//!     let mut event = MeasurementEvent::new(
//!         firing.event.emitted_at(),
//!         firing.event.transmitter(),
//!         ranges.len(),
//!     )?;
//!     for (receiver, range) in ranges.iter().enumerate() {
//!         if let Some(range) = range {
//!             event.set_range(receiver, *range)?;
//!         }
//!     }
//!     if let Some(pose) = filter.update(&event, None)? {
//!         let sigma_xy = (pose.covariance.unwrap()[(0, 0)]).sqrt();
//!         assert!(sigma_xy < 0.05, "metres");
//!     }
//! }
//! let last = filter.estimate().expect("initialised");
//! let truth = scenario.trajectory.state_at(last.time).pose;
//! assert!((last.pose.position - truth.position).norm() < 0.02);
//! # Ok::<(), usat::Error>(())
//! ```
//!
//! # Solving one set of ranges
//! ```
//! use nalgebra::Point3;
//! use usat::{Geometric, LeastSquares, PositionSolver, RangeModel};
//! use usat::geometry::paper_layout_sloped;
//!
//! let layout = paper_layout_sloped();
//! let receiver = Point3::new(1.2, 0.9, 0.3);
//! // Times of flight at 20 °C, as the detector would report them.
//! let model = RangeModel::at_temperature(20.0, 0.0)?;
//! let ranges: Vec<f64> = layout
//!     .iter()
//!     .map(|t| model.time_of_flight((t.position - receiver).norm()))
//!     .map(|tof| model.range(tof?))
//!     .collect::<Result<_, _>>()?;
//!
//! let fix = LeastSquares::default().solve(&layout, &ranges)?;
//! assert!((fix.position - receiver).norm() < 1e-9);
//! let dop = fix.dop.expect("four transmitters span 3-D");
//! println!("PDOP {:.2}, HDOP {:.2}", dop.pdop(), dop.hdop());
//!
//! // The paper's geometric method gives the same point from exact ranges.
//! let geometric = Geometric::default().solve(&layout, &ranges)?;
//! assert!((geometric.position - receiver).norm() < 1e-9);
//! # Ok::<(), usat::Error>(())
//! ```
//!
//! # Modules
//! The root re-exports what a robot program needs; everything else lives
//! in its module.
//! - [`event`]: [`MeasurementEvent`] and its [`Arrival`]s, one firing's
//!   ranges whatever produced them; [`PoseReading`], other sensors' readings.
//! - [`estimator`]: the [`Estimator`] trait (and [`NoEstimate`], why an
//!   estimator has none yet) and the per-cycle [`Snapshot`].
//! - [`track`]: the tight filter ([`TightEkf`], its [`MotionModel`]s, pair
//!   biases, its batch-fitted start and restart), the paper's EKF
//!   ([`PaperEkf`]) and the smoothers.
//! - [`solver`]: the [`PositionSolver`] trait, the inverse-matrix,
//!   geometric and least-squares solvers, DOP and the Cramér–Rao bound.
//! - [`geometry`]: transmitters, the body and its receivers, poses, heading
//!   from receivers, the paper's layouts.
//! - [`ranging`]: the speed of sound and the range equation ([`RangeModel`]).
//! - [`signal`]: the burst and the arrival detectors (matched filter,
//!   envelope, threshold, the paper's period detector).
//! - [`settings`]: the one configuration convention ([`Settings`]).
//! - [`setup`] (feature `setup`, on by default): TOML setup files, and any
//!   estimator a file describes.
//! - [`replay`]: arrival logs, truth and track files.
//! - [`sim`]: scenarios, the event simulator, the received-signal channel,
//!   Monte Carlo runs, metrics, the paper's tables and the hard cases of a
//!   real start ([`sim::cases`]).
//! - [`error`]: the crate's [`Error`].

#![deny(missing_docs)]
#![forbid(unsafe_code)]

// The README's Rust examples are compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

pub mod error;
pub mod estimator;
pub mod event;
pub mod geometry;
pub mod ranging;
pub mod replay;
pub mod settings;
#[cfg(feature = "setup")]
pub mod setup;
pub mod signal;
#[cfg(feature = "sim")]
pub mod sim;
pub mod solver;
pub mod track;

// The front door: what a robot program needs. Everything else is in its
// module.
/// The nalgebra this crate's types are built on (0.35), so a robot program
/// can name exactly the `Point3`, `Vector3` and matrices usat takes and
/// returns, whatever other nalgebra it depends on.
pub use nalgebra;

pub use error::{Error, Result};
pub use estimator::{Estimator, NoEstimate, PoseEstimate, Snapshot};
pub use event::{Arrival, MeasurementEvent, PoseReading};
pub use geometry::{Body, Pose, Transmitter};
pub use ranging::RangeModel;
pub use settings::Settings;
pub use solver::{Fix, Geometric, InverseMatrix, LeastSquares, PositionSolver};
pub use track::{MotionModel, PaperEkf, PaperEkfConfig, TightEkf, TightEkfConfig};
