//! # usat — ultrasonic satellite positioning for mobile robots
//!
//! Fixed ultrasonic transmitters on the ceiling fire one after another,
//! synchronised by radio; receivers on the robot time each burst's flight.
//! This crate turns those times of flight into ranges, ranges into
//! positions, four receiver positions into a heading, and (in later
//! modules) tracks the robot with Kalman filters. It follows Yoon, Kim and
//! Choi (2011), as corrected in `usat-math.md`.
//!
//! # Conventions
//! SI units everywhere: metres, seconds, radians, m/s. World frame
//! right-handed with z up and origin on the floor; body frame x forward,
//! y left, z up. Heading counter-clockwise from world +x.
//!
//! # Example
//! ```
//! use nalgebra::Point3;
//! use usat::{Geometric, LeastSquares, PositionSolver, RangeModel, paper_layout_sloped};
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
//! - [`geometry`]: transmitters, body and receivers, poses, heading.
//! - [`ranging`]: speed of sound, the range equation.
//! - [`solver`]: the [`PositionSolver`] trait and its three solvers.
//! - [`event`]: [`MeasurementEvent`], one firing's ranges, whatever produced them.
//! - [`estimator`]: the [`Estimator`] trait and the per-cycle [`Snapshot`] estimator.
//! - [`track`]: the paper's EKF and the tightly coupled range filter.
//! - [`sim`]: scenarios, the event simulator, Monte Carlo runs and metrics.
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
pub mod sim;
pub mod solver;
pub mod track;

pub use error::{Degeneracy, Error, Result};
pub use estimator::{Estimator, MAX_TRANSMITTERS, PoseEstimate, Snapshot, SnapshotSchedule};
pub use event::{MeasurementEvent, PoseReading};
pub use geometry::{
    Body, MAX_RECEIVERS, Pose, Transmitter, paper_layout_flat, paper_layout_sloped, wrap_angle,
};
pub use ranging::{RangeModel, check_range, speed_of_sound};
pub use settings::Settings;
pub use solver::{
    Dop, Fix, FixDetails, Geometric, InverseMatrix, LeastSquares, PositionSolver, Side,
    cramer_rao_covariance,
};
pub use track::{
    CovarianceUpdate, MAX_BIASED_PAIRS, MotionModel, PairBiasModel, PaperEkf, PaperEkfConfig,
    PaperMeasurementNoise, PaperProcessNoise, TightEkf, TightEkfConfig, VirtualSensorSource,
};
