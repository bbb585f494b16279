//! Settings of the paper's EKF: its noise (the paper's R and Q), where its
//! virtual sensors come from, and the rest.

use crate::error::{Error, Result};
use crate::settings::{
    MAX_ANGLE, MAX_DURATION, MAX_LENGTH, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, MIN_INTERVAL,
    Settings, at_most, between, gate, spread,
};
use crate::track::kalman::CovarianceUpdate;

/// Measurement noise standard deviations, the paper's R (docs/maths.md §6.5).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PaperMeasurementNoise {
    /// Virtual position sensor, per axis, metres. Paper: 0.05 m.
    pub position: f64,
    /// Virtual heading sensor, radians. Paper: 0.1501 rad (8.6°).
    pub heading: f64,
    /// Each range, metres. Paper: 0.006 m.
    pub range: f64,
    /// Virtual speed sensor, m/s. Paper: 0.005 m/s.
    pub speed: f64,
}
/// Process noise standard deviations per firing step, the paper's Q
/// (docs/maths.md §6.5).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PaperProcessNoise {
    /// Position, per axis, metres. Paper: 0.001 m.
    pub position: f64,
    /// Heading, radians. Paper: 0.02967 rad (1.7°).
    pub heading: f64,
    /// Speed-of-sound factor α (dimensionless). Paper: 1e-4.
    pub alpha: f64,
    /// Speed, m/s. Paper: 0.0007 m/s.
    pub speed: f64,
}
/// Where the EKF's virtual position and heading rows come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum VirtualSensorSource {
    /// From the [`PoseReading`](crate::PoseReading) passed with each event: in simulation the
    /// paper's truth-plus-noise sensors (eq. 15).
    #[default]
    Readings,
    /// As a real robot has them (docs/maths.md §6.3): position and heading from
    /// the geometric per-cycle fix, when a new one exists; speed only from a
    /// reading's `speed` (odometry), else that row is dropped.
    GeometricFixes,
}
/// Settings of [`PaperEkf`](super::PaperEkf).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PaperEkfConfig {
    /// Measurement noise R.
    pub measurement: PaperMeasurementNoise,
    /// Process noise Q, per step of `firing_interval`; scaled by `Δt/T_f`
    /// when the interval varies.
    pub process: PaperProcessNoise,
    /// Nominal firing interval `T_f`, seconds.
    pub firing_interval: f64,
    /// Stationary geometric fixes averaged for the initial state
    /// (docs/maths.md §6.7). Default 4 (about 1 s at 60 ms firings).
    pub init_cycles: usize,
    /// Source of the virtual position and heading rows.
    pub sensors: VirtualSensorSource,
    /// χ² gate on each range's normalised innovation squared; `None` (the
    /// paper's choice, and the default) accepts every range.
    pub gate: Option<f64>,
    /// Ranges above this are dropped as impossible (docs/maths.md §1.1), metres.
    /// Default 100 m.
    pub max_range: f64,
    /// Covariance update form. Default Joseph (docs/maths.md §6.6).
    pub covariance_update: CovarianceUpdate,
    /// The longest gap between firings the filter predicts across, seconds:
    /// after a longer one it starts again from stationary fixes, as at
    /// first (its per-step process noise, scaled by the gap, would make a
    /// covariance the first ranges cannot bring back to a sound one).
    /// Default 5 s; at most an hour.
    #[cfg_attr(feature = "serde", serde(default = "default_max_gap"))]
    pub max_gap: f64,
}
/// [`PaperEkfConfig::max_gap`]'s default, seconds.
#[cfg(feature = "serde")]
fn default_max_gap() -> f64 {
    PaperEkfConfig::default().max_gap
}
impl Default for PaperEkfConfig {
    /// The paper's settings (docs/maths.md §6.5), for its firings every 60 ms.
    fn default() -> Self {
        Self {
            measurement: PaperMeasurementNoise {
                position: 0.05,
                heading: 0.1501,
                range: 0.006,
                speed: 0.005,
            },
            process: PaperProcessNoise {
                position: 0.001,
                heading: 0.02967,
                alpha: 1e-4,
                speed: 0.0007,
            },
            firing_interval: 0.06,
            init_cycles: 4,
            sensors: VirtualSensorSource::Readings,
            gate: None,
            max_range: 100.0,
            covariance_update: CovarianceUpdate::Joseph,
            max_gap: 5.0,
        }
    }
}
impl PaperEkfConfig {
    /// The same settings for firings every `firing_interval` seconds (the
    /// process noise is per firing step).
    #[must_use]
    pub fn with_firing_interval(self, firing_interval: f64) -> Self {
        Self {
            firing_interval,
            ..self
        }
    }
}
impl Settings for PaperEkfConfig {
    fn validate(&self) -> Result<()> {
        let m = &self.measurement;
        let q = &self.process;
        for (name, value, max) in [
            ("measurement.position", m.position, MAX_LENGTH),
            ("measurement.heading", m.heading, MAX_ANGLE),
            ("measurement.range", m.range, MAX_LENGTH),
            ("measurement.speed", m.speed, MAX_RATE),
        ] {
            at_most(name, value, max)?;
        }
        // Process noises become state variances: kept off the underflow.
        for (name, value, max) in [
            ("process.position", q.position, MAX_NOISE_DENSITY),
            ("process.heading", q.heading, MAX_ANGLE),
            ("process.alpha", q.alpha, MAX_RATIO),
            ("process.speed", q.speed, MAX_RATE),
        ] {
            spread(name, value, max)?;
        }
        at_most("max_range", self.max_range, MAX_LENGTH)?;
        at_most("max_gap", self.max_gap, MAX_DURATION)?;
        between(
            "firing_interval",
            self.firing_interval,
            (MIN_INTERVAL, MAX_DURATION),
        )?;
        if self.init_cycles == 0 {
            return Err(Error::InvalidSetting {
                name: "init_cycles",
                value: 0.0,
            });
        }
        gate("gate", self.gate)
    }
}
