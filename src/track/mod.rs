//! Tracking filters (docs/maths.md §6).
//!
//! - [`PaperEkf`]: the paper's 6-state EKF (eqs. 16–26, corrected): virtual
//!   pose sensors plus α times the four ranges of each firing.
//! - [`TightEkf`]: a tightly coupled filter that fuses every arrival as a
//!   scalar update at its own reception time, with the receiver's lever arm,
//!   a choice of [`MotionModel`], optional per-pair bias states and χ²
//!   gating of echoes.
//! - [`smooth_states`] and [`smooth`]: offline forward–backward smoothing of
//!   a logged run.
//!
//! Both filters implement [`Estimator`](crate::Estimator); neither allocates
//! per step.
//!
//! Inside: `motion` holds the motion models (one file each, behind one
//! trait), `measure` the measurements (the range both filters fuse among them), `kalman`
//! the update and propagation kernels they share.

mod kalman;
pub mod measure;
mod motion;
mod paper_ekf;
mod smooth;
pub(crate) mod start_problem;
pub(crate) mod state_kind;
mod tight;

pub use kalman::CovarianceUpdate;
pub use measure::{
    BarometerSettings, GyroSettings, Measurement, NoiseLearning, OdometrySettings,
    RangeOffsetSettings,
};
pub use motion::MotionModel;
pub use paper_ekf::{
    PaperEkf, PaperEkfConfig, PaperMeasurementNoise, PaperProcessNoise, VirtualSensorSource,
};
pub use smooth::{
    MAX_DISAGREEMENT, MIN_REVERSIBLE_SPEED, Reversible, SlotRole, Smoothable, Smoothed, smooth,
    smooth_inputs, smooth_rts, smooth_rts_inputs, smooth_states, smooth_states_inputs,
};
pub use start_problem::StartProblem;
pub use state_kind::StateKind;
pub use tight::{
    LearntNoise, MAX_BIASED_PAIRS, MotionMix, PairBiasSettings, TightEkf, TightEkfConfig, Verdict,
};

use nalgebra::{DMatrix, DVector};

/// A filter's whole state at one instant: what [`TightEkf::state`] reports
/// and what [`smooth_states`] combines. Its entries are named by the
/// filter (see [`TightEkf::state_names`]).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StateEstimate {
    /// Time the state refers to, seconds.
    pub time: f64,
    /// The state, in the filter's units (metres, radians, m/s, …).
    pub mean: DVector<f64>,
    /// Its covariance.
    pub covariance: DMatrix<f64>,
}
