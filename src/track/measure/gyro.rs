//! A gyro's yaw rate: `ω_g = ω + b_g + n`, the bias `b_g` a random-walk
//! state the gyro adds to the filter's.
//!
//! Fused as a measurement of the motion state, not as a control input that
//! drives it: the motion model keeps its yaw rate, so a gyro that drops
//! out or lags costs nothing, its bias is estimated from the ranges, and a
//! wild reading is gated like a range.

use super::{Manoeuvre, Measurement, MeasurementRow, SensorState, StateView, Taken};
use crate::error::Result;
use crate::settings::{MAX_NOISE_DENSITY, MAX_RATE, MIN_INTERVAL, Settings, at_most, spread};
use crate::track::state_kind::StateKind;

/// A gyro measuring the body's yaw rate, with a slowly drifting bias.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GyroSettings {
    /// White rate noise density, rad/s/√Hz.
    pub noise_density: f64,
    /// Samples per second, Hz: with the density, each sample's noise is
    /// `noise_density·sqrt(sample_rate)`.
    pub sample_rate: f64,
    /// The bias's spread before any estimate, rad/s (a MEMS gyro: about
    /// 0.5 °/s = 0.009 rad/s at switch-on).
    pub bias_sigma: f64,
    /// The bias's random walk, rad/s/√s.
    pub bias_drift: f64,
    /// Check the readings against the ranges before trusting them
    /// (docs/maths.md §10.5g): a gyro of the wrong sign (mounted upside
    /// down) or of a scale more than 10 % off is found, undone and
    /// reported; its readings of a turn wait until the ranges have judged
    /// them. Default true. False trusts the gyro from the first reading.
    #[cfg_attr(feature = "serde", serde(default = "checked_by_default"))]
    pub checked: bool,
}

/// [`GyroSettings::checked`]'s default, for settings read without it.
#[cfg(feature = "serde")]
fn checked_by_default() -> bool {
    true
}

impl Default for GyroSettings {
    /// A MEMS gyro: 0.005 rad/s/√Hz at 100 Hz, ±0.5 °/s of bias drifting
    /// by 1e-4 rad/s/√s.
    fn default() -> Self {
        Self {
            noise_density: 0.005,
            sample_rate: 100.0,
            bias_sigma: 0.5f64.to_radians(),
            bias_drift: 1e-4,
            checked: true,
        }
    }
}

impl Settings for GyroSettings {
    fn validate(&self) -> Result<()> {
        spread("gyro.noise_density", self.noise_density, MAX_NOISE_DENSITY)?;
        at_most("gyro.sample_rate", self.sample_rate, 1.0 / MIN_INTERVAL)?;
        spread("gyro.bias_sigma", self.bias_sigma, MAX_RATE)?;
        spread("gyro.bias_drift", self.bias_drift, MAX_NOISE_DENSITY)
    }
}

impl GyroSettings {
    /// One sample's noise variance, (rad/s)².
    #[must_use]
    pub fn sample_variance(&self) -> f64 {
        self.noise_density * self.noise_density * self.sample_rate
    }

    /// The bias state the gyro adds.
    pub(crate) fn state(&self) -> SensorState {
        SensorState {
            kind: StateKind::GyroBias,
            name: "gyro_bias",
            prior: self.bias_sigma * self.bias_sigma,
            density: self.bias_drift * self.bias_drift,
            bound: None,
        }
    }
}

/// One gyro sample: the yaw rate it read, rad/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroRate {
    rate: f64,
    variance: f64,
    /// Whether the sample reads the bias state too.
    biased: bool,
}

impl GyroRate {
    /// A sample of `rate` (rad/s) from a gyro of `settings`.
    #[must_use]
    pub fn new(rate: f64, settings: &GyroSettings) -> Self {
        Self {
            rate,
            variance: settings.sample_variance(),
            biased: true,
        }
    }

    /// A sample of a gyro not yet checked against the ranges, of no turn:
    /// a reading of the yaw rate alone, its bias's prior spread added to
    /// its noise. It leaves the bias alone: fused as `ω + b`, a reading of
    /// no turn at a stop would tie `b` to `−ω`, and the ranges, showing the
    /// turn that follows while the readings of it wait, would then drive
    /// the bias by the turn's rate.
    pub(crate) fn unchecked(rate: f64, settings: &GyroSettings) -> Self {
        Self {
            rate,
            variance: settings.sample_variance() + settings.bias_sigma * settings.bias_sigma,
            biased: false,
        }
    }
}

impl Measurement for GyroRate {
    fn row(&self, state: &StateView<'_>, _k: usize, _taken: Taken) -> Option<MeasurementRow> {
        let omega = state.slot(StateKind::YawRate)?;
        if !self.biased {
            return Some(MeasurementRow {
                jacobian: super::Jacobian::Unit(omega),
                innovation: self.rate - state.at(omega),
                variance: self.variance,
            });
        }
        let bias = state.slot(StateKind::GyroBias)?;
        Some(MeasurementRow {
            jacobian: super::Jacobian::Pair((omega, 1.0), (bias, 1.0)),
            innovation: self.rate - state.at(omega) - state.at(bias),
            variance: self.variance,
        })
    }

    fn manoeuvre(&self, _k: usize) -> Option<Manoeuvre> {
        Some(Manoeuvre::YawRate)
    }
}
