//! # usat — indoor positioning of mobile robots from ranges
//!
//! Fixed transmitters (ultrasonic "satellites" on the ceiling, or radio
//! anchors) are ranged by receivers on the robot. This crate turns those
//! ranges into positions, headings and tracks: arrival detectors for the
//! raw signal, position solvers at the Cramér–Rao bound, the paper's EKF
//! and a tightly coupled filter that fuses every range at its reception
//! time, smoothers, setup files, logs and a simulator. It started from
//! Yoon, Kim and Choi (2011); the equations it implements, corrected, are
//! in the repository's `docs/maths.md` (the source cites its sections as
//! `docs/maths.md §N`).
//!
//! # Data flow
//! ```text
//! samples ──[signal detector]──► time of flight ──[RangeEquation]──► range
//! ranges of one firing ──► MeasurementEvent ──[Estimator::update]──► PoseEstimate
//!   (ranging front end,       (one transmitter,        (TightEkf, PaperEkf,   (position, heading,
//!    log file, simulator)      its emission time)       Snapshot)              covariance)
//! ```
//! A [`MeasurementEvent`] is one firing: its emission time, the transmitter,
//! and each receiver's range. Every estimator ([`TightEkf`], [`PaperEkf`],
//! [`Snapshot`] over a [`PositionSolver`]) consumes the same events, and the
//! robot's own sensors ([`Input`]: odometry, gyro, compass), through the
//! [`Estimator`] trait and returns [`PoseEstimate`]s: position, heading
//! and their covariance; [`Estimator::pose_at`] predicts them to any later
//! instant, and while there is none [`Estimator::no_estimate`] says why.
//! Offline, [`track::smooth_states`] and [`track::smooth`] smooth a whole
//! log.
//!
//! # Streaming the tight filter
//! Build the filter a setup file describes, feed it each firing as it
//! arrives, and read its pose (here the firings come from the sample log;
//! on a robot, from the ranging front end):
//! ```
//! # #[cfg(feature = "setup")] {
//! use usat::setup::Setup;
//! use usat::{Estimator, MeasurementEvent, TightEkf};
//!
//! let setup = Setup::from_toml(include_str!("../data/sample/setup.toml"))?;
//! let mut filter = TightEkf::new(setup.tight_config()?, &setup.transmitters(), setup.body()?)?;
//! let model = setup.range_equation()?; // range = c·tof + d0
//!
//! // One firing of transmitter 0 at t = −1 s, heard by the four receivers.
//! let times_of_flight = [8.697012440865e-3, 9.843071845173e-3, 9.862716195339e-3, 8.697940453954e-3];
//! let mut event = MeasurementEvent::new(-1.0, 0, times_of_flight.len())?;
//! for (receiver, tof) in times_of_flight.into_iter().enumerate() {
//!     event.set_range(receiver, model.range(tof)?)?;
//! }
//! assert!(filter.update(&event)?.is_none(), "one transmitter heard: still starting");
//! println!("{}", filter.no_estimate().unwrap());
//!
//! // The rest of the sample log, firing by firing.
//! let log = setup.read_arrivals(include_str!("../data/sample/arrivals.csv"))?;
//! for event in log.events.iter().skip(1) {
//!     if let Some(pose) = filter.update(event)? {
//!         let sigma_x = pose.covariance.expect("the filter reports one")[(0, 0)].sqrt();
//!         assert!(sigma_x < 0.05, "metres");
//!     }
//! }
//! let now = filter.estimate().expect("started");
//! println!("t = {:.2} s: {:.3} m, {:.3} m, heading {:.2} rad",
//!     now.time, now.pose.position.x, now.pose.position.y, now.pose.heading);
//! # }
//! # Ok::<(), usat::Error>(())
//! ```
//!
//! # Solving one set of ranges
//! ```
//! use usat::nalgebra::Point3;
//! use usat::{Geometric, LeastSquares, PositionSolver, RangeEquation};
//! use usat::geometry::paper_layout_sloped;
//!
//! let layout = paper_layout_sloped();
//! let receiver = Point3::new(1.2, 0.9, 0.3);
//! // Times of flight at 20 °C, as the detector would report them.
//! let model = RangeEquation::at_temperature(20.0, 0.0)?;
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
//!   ranges whatever produced them; [`PoseReading`], the paper's virtual
//!   sensors.
//! - [`input`]: [`Input`], everything an estimator takes, each with its
//!   time: ranges, wheel odometry, a gyro, a compass, pose readings.
//! - [`estimator`]: the [`Estimator`] trait (and [`NoEstimate`], why an
//!   estimator has none yet) and the per-cycle [`Snapshot`].
//! - [`track`]: the tight filter ([`TightEkf`], its [`MotionModel`]s, pair
//!   biases, its batch-fitted start and restart), the paper's EKF
//!   ([`PaperEkf`]) and the smoothers.
//! - [`solver`]: the [`PositionSolver`] trait, the inverse-matrix,
//!   geometric and least-squares solvers, DOP and the Cramér–Rao bound.
//! - [`geometry`]: transmitters, the body and its receivers, poses, heading
//!   from receivers, the paper's layouts.
//! - [`ranging`]: the speed of sound and the range equation ([`RangeEquation`]).
//! - [`signal`]: the burst and the arrival detectors (matched filter,
//!   envelope, threshold, the paper's period detector).
//! - [`replay`]: arrival logs, truth and track files, and per-pair range
//!   calibration.
//! - [`settings`]: the one configuration convention ([`Settings`]).
//! - [`error`]: the crate's [`Error`].
//! - [`bound`]: the Cramér–Rao bounds of a standing body's pose and (with
//!   `sim`) along a simulated run, told its path or a gyro.
//! - `setup` (feature `setup`): TOML setup files, and any estimator a file
//!   describes.
//! - `sim` (feature `sim`): scenarios, the event simulator, the
//!   received-signal channel, Monte Carlo runs, metrics, accuracy trials
//!   of the solvers and detectors, the paper's tables and the hard cases of
//!   a real start.
//!
//! # Features
//! | feature | default | adds |
//! |---|---|---|
//! | `sim` | yes | the simulator and Monte Carlo runs (rand, rand_chacha, rand_distr) |
//! | `parallel` | yes | Monte Carlo runs over the machine's cores (rayon; implies `sim`) |
//! | `setup` | yes | TOML setup files (serde, toml; implies `serde`) |
//! | `serde` | with `setup` | `Serialize`/`Deserialize` on every plain-data type |
//! | `cli` | no | the `usat` command-line tool (clap) |
//!
//! With `default-features = false` the crate depends on nalgebra alone and
//! still has the solvers, detectors, filters, smoothers and logs.
//!
//! # nalgebra
//! Points, vectors and matrices at the boundary are nalgebra 0.35's
//! (`Point3<f64>`, `Vector3<f64>`, `Matrix4<f64>`, …). The crate re-exports
//! it as [`usat::nalgebra`](nalgebra): use those types, or depend on the
//! same nalgebra version.
//!
//! # Conventions
//! SI units everywhere: metres, seconds, radians, m/s. World frame
//! right-handed with z up and origin on the floor; body frame x forward,
//! y left, z up. Heading counter-clockwise from world +x. Settings follow
//! one convention ([`settings`]). Fixed-size nalgebra types at the boundary;
//! no heap allocation per fix or per filter step. Bad input is an
//! [`Error`] naming the offending value, never a panic or a NaN.

#![deny(missing_docs)]
#![forbid(unsafe_code)]

// The README's Rust examples are compiled and run as doctests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

pub mod bound;
pub mod error;
pub mod estimator;
pub mod event;
pub mod geometry;
pub mod input;
pub(crate) mod no_estimate;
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
pub use input::{Input, InputKind};
pub use ranging::RangeEquation;
pub use settings::Settings;
pub use solver::{Fix, Geometric, InverseMatrix, LeastSquares, PositionSolver};
pub use track::{
    BarometerSettings, GyroSettings, LearntNoise, Measurement, MotionModel, NoiseLearning,
    OdometrySettings, PaperEkf, PaperEkfConfig, RangeOffsetSettings, TightEkf, TightEkfConfig,
};
