//! A barometric height: `h_b = z + b_h + n`, the bias `b_h` a slowly
//! drifting state the barometer adds to the filter's (the weather moves the
//! air pressure, so a barometer knows changes of height far better than
//! height itself).

use super::{Jacobian, Measurement, MeasurementRow, SensorState, StateView, Taken};
use crate::error::Result;
use crate::settings::{MAX_LENGTH, MAX_NOISE_DENSITY, Settings, spread};
use crate::track::state_kind::StateKind;

/// A barometer measuring the body's height, with a drifting bias.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BarometerSettings {
    /// Each reading's noise, metres.
    pub sigma: f64,
    /// The bias's spread before any estimate, metres (the height a
    /// barometer reads at switch-on, against the room's frame).
    pub bias_sigma: f64,
    /// The bias's random walk, m/√s (the weather's drift of pressure).
    pub bias_drift: f64,
}

impl Default for BarometerSettings {
    /// A MEMS barometer: 2 cm of noise per reading, its height unknown to
    /// ±1 m, drifting by 1 mm/√s.
    fn default() -> Self {
        Self {
            sigma: 0.02,
            bias_sigma: 1.0,
            bias_drift: 0.001,
        }
    }
}

impl Settings for BarometerSettings {
    fn validate(&self) -> Result<()> {
        spread("barometer.sigma", self.sigma, MAX_LENGTH)?;
        spread("barometer.bias_sigma", self.bias_sigma, MAX_LENGTH)?;
        spread("barometer.bias_drift", self.bias_drift, MAX_NOISE_DENSITY)
    }
}

impl BarometerSettings {
    /// The bias state the barometer adds.
    pub(crate) fn state(&self) -> SensorState {
        SensorState {
            kind: StateKind::HeightBias,
            name: "height_bias",
            prior: self.bias_sigma * self.bias_sigma,
            density: self.bias_drift * self.bias_drift,
            bound: None,
        }
    }
}

/// One barometer reading: the height it read, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarometricHeight {
    height: f64,
    variance: f64,
}

impl BarometricHeight {
    /// A reading of `height` (metres) from a barometer of `settings`.
    #[must_use]
    pub fn new(height: f64, settings: &BarometerSettings) -> Self {
        Self {
            height,
            variance: settings.sigma * settings.sigma,
        }
    }
}

impl Measurement for BarometricHeight {
    fn row(&self, state: &StateView<'_>, _k: usize, _taken: Taken) -> Option<MeasurementRow> {
        let (z, bias) = (
            state.slot(StateKind::Z)?,
            state.slot(StateKind::HeightBias)?,
        );
        Some(MeasurementRow {
            jacobian: Jacobian::Pair((z, 1.0), (bias, 1.0)),
            innovation: self.height - state.at(z) - state.at(bias),
            variance: self.variance,
        })
    }
}
