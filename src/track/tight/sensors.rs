//! The robot's own sensors in the tight filter: what a gyro and wheel
//! odometry measure, the states that carry their errors, and their rows.
//!
//! Both are fused as measurements of the motion state, not as control
//! inputs that drive it. The motion model keeps its speed and yaw rate, and
//! each reading is a scalar update at its own time:
//!
//! - gyro: `ω_g = ω + b_g + n`, the bias `b_g` a random-walk state;
//! - odometry: `v_o = (1 + s_v)·v + n` and `ω_o = (1 + s_ω)·ω + n`, the scale
//!   errors `s_v`, `s_ω` nearly constant states.
//!
//! Measurements, because then a sensor that drops out or lags costs
//! nothing (the model carries on), each sensor's noise and errors are
//! modelled and estimated from the ranges instead of integrated into the
//! state unchecked, a wild reading is gated like a range, and sensors of any
//! rates mix without resampling. A control input would have the motion
//! model's process noise stand for the sensor's, with no state for its
//! bias or scale, and would need every sensor at every step.

use crate::error::{Error, Result};
use crate::settings::{
    MAX_DURATION, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, MIN_INTERVAL, Settings, at_most, between,
    spread,
};
use crate::track::motion::{FIRST_OWN, MotionModel};

/// A gyro measuring the body's yaw rate, with a slowly drifting bias.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GyroModel {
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
}

impl Default for GyroModel {
    /// A MEMS gyro: 0.005 rad/s/√Hz at 100 Hz, ±0.5 °/s of bias drifting
    /// by 1e-4 rad/s/√s.
    fn default() -> Self {
        Self {
            noise_density: 0.005,
            sample_rate: 100.0,
            bias_sigma: 0.5f64.to_radians(),
            bias_drift: 1e-4,
        }
    }
}

impl Settings for GyroModel {
    fn validate(&self) -> Result<()> {
        spread("gyro.noise_density", self.noise_density, MAX_NOISE_DENSITY)?;
        at_most("gyro.sample_rate", self.sample_rate, 1.0 / MIN_INTERVAL)?;
        spread("gyro.bias_sigma", self.bias_sigma, MAX_RATE)?;
        spread("gyro.bias_drift", self.bias_drift, MAX_NOISE_DENSITY)
    }
}

impl GyroModel {
    /// One sample's noise variance, (rad/s)².
    #[must_use]
    pub fn sample_variance(&self) -> f64 {
        self.noise_density * self.noise_density * self.sample_rate
    }
}

/// Wheel odometry measuring the body's speed and yaw rate, each with a
/// scale error (tyre radius, track width) the filter learns.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct OdometryModel {
    /// Each reading's speed noise, m/s.
    pub speed_sigma: f64,
    /// Each reading's yaw-rate noise, rad/s.
    pub yaw_rate_sigma: f64,
    /// The speed scale error's spread before any estimate (0.05: ±5 %).
    pub speed_scale_sigma: f64,
    /// The yaw-rate scale error's spread before any estimate (0.2: ±20 %,
    /// as the effective track width of skid-prone wheels).
    pub yaw_rate_scale_sigma: f64,
    /// How fast the scales may change, 1/√s (a tyre warming up, a load).
    pub scale_drift: f64,
    /// The time between readings, seconds: how long a sudden change of
    /// speed may have acted before a reading shows it.
    pub interval: f64,
}

impl Default for OdometryModel {
    /// The paper's speed noise (5 mm/s), 0.02 rad/s of yaw-rate noise,
    /// scales within ±5 % and ±20 %.
    fn default() -> Self {
        Self {
            speed_sigma: 0.005,
            yaw_rate_sigma: 0.02,
            speed_scale_sigma: 0.05,
            yaw_rate_scale_sigma: 0.2,
            scale_drift: 1e-4,
            interval: 0.02,
        }
    }
}

impl Settings for OdometryModel {
    fn validate(&self) -> Result<()> {
        spread("odometry.speed_sigma", self.speed_sigma, MAX_RATE)?;
        spread("odometry.yaw_rate_sigma", self.yaw_rate_sigma, MAX_RATE)?;
        spread(
            "odometry.speed_scale_sigma",
            self.speed_scale_sigma,
            MAX_RATIO,
        )?;
        spread(
            "odometry.yaw_rate_scale_sigma",
            self.yaw_rate_scale_sigma,
            MAX_RATIO,
        )?;
        spread("odometry.scale_drift", self.scale_drift, MAX_NOISE_DENSITY)?;
        between(
            "odometry.interval",
            self.interval,
            (MIN_INTERVAL, MAX_DURATION),
        )
    }
}

/// The most sensor states a filter carries: a gyro bias and two odometry
/// scales.
pub(crate) const MAX_SENSOR_STATES: usize = 3;

/// Where the sensor states sit (right after the motion states) and which
/// motion states the sensors measure.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct SensorSlots {
    /// The motion model's speed slot.
    pub speed: usize,
    /// The motion model's yaw-rate slot, if it has one.
    pub yaw_rate: Option<usize>,
    /// The gyro bias, rad/s.
    pub gyro_bias: Option<usize>,
    /// The odometry speed scale error.
    pub speed_scale: Option<usize>,
    /// The odometry yaw-rate scale error.
    pub yaw_rate_scale: Option<usize>,
    /// How many sensor states there are.
    pub count: usize,
}

impl SensorSlots {
    /// The slots of a `gyro` and `odometry` (those that are `Some`) beside
    /// `motion`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a gyro on a motion model without a yaw
    /// rate (a gyro measures nothing such a model has).
    pub fn of(
        motion: MotionModel,
        gyro: Option<&GyroModel>,
        odometry: Option<&OdometryModel>,
    ) -> Result<Self> {
        let yaw_rate = motion.slot("yaw_rate");
        if gyro.is_some() && yaw_rate.is_none() {
            return Err(Error::InvalidSetting {
                name: "gyro: the motion model has no yaw rate (use constant-turn-rate)",
                value: f64::NAN,
            });
        }
        let mut next = motion.state_len();
        let mut take = |wanted: bool| {
            wanted.then(|| {
                next += 1;
                next - 1
            })
        };
        let gyro_bias = take(gyro.is_some());
        let speed_scale = take(odometry.is_some());
        let yaw_rate_scale = take(odometry.is_some() && yaw_rate.is_some());
        Ok(Self {
            speed: FIRST_OWN,
            yaw_rate,
            gyro_bias,
            speed_scale,
            yaw_rate_scale,
            count: next - motion.state_len(),
        })
    }

    /// Each sensor state's slot, name, prior variance and random-walk
    /// density (per second).
    pub fn states(
        &self,
        gyro: Option<GyroModel>,
        odometry: Option<OdometryModel>,
    ) -> [Option<SensorState>; MAX_SENSOR_STATES] {
        let gyro = gyro.unwrap_or_default();
        let odometry = odometry.unwrap_or_default();
        let square = |v: f64| v * v;
        [
            self.gyro_bias.map(|slot| SensorState {
                slot,
                name: "gyro_bias",
                prior: square(gyro.bias_sigma),
                density: square(gyro.bias_drift),
                reverses: true,
            }),
            self.speed_scale.map(|slot| SensorState {
                slot,
                name: "speed_scale",
                prior: square(odometry.speed_scale_sigma),
                density: square(odometry.scale_drift),
                reverses: false,
            }),
            self.yaw_rate_scale.map(|slot| SensorState {
                slot,
                name: "yaw_rate_scale",
                prior: square(odometry.yaw_rate_scale_sigma),
                density: square(odometry.scale_drift),
                reverses: false,
            }),
        ]
    }
}

/// One sensor state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SensorState {
    pub slot: usize,
    pub name: &'static str,
    /// Prior variance (zero mean).
    pub prior: f64,
    /// Random-walk density, variance per second.
    pub density: f64,
    /// Changes sign when time runs backwards: a gyro bias does (the
    /// backward pass negates the measured rate and the yaw rate alike).
    pub reverses: bool,
}

/// One reading of the robot's own sensors, as the filter fuses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Reading {
    /// A gyro's yaw rate, rad/s.
    Gyro(f64),
    /// Odometry's speed (m/s) and yaw rate (rad/s).
    Odometry { speed: f64, yaw_rate: f64 },
    /// An absolute heading and its standard deviation, radians.
    Heading { heading: f64, sigma: f64 },
}

impl Reading {
    /// How many scalar rows the reading has (odometry's second, the yaw
    /// rate, only on a motion model with one).
    pub fn rows(&self) -> usize {
        match self {
            Self::Odometry { .. } => 2,
            Self::Gyro(_) | Self::Heading { .. } => 1,
        }
    }

    /// Whether every value is finite (the inputs' fields are public).
    pub fn is_finite(&self) -> bool {
        match *self {
            Self::Gyro(rate) => rate.is_finite(),
            Self::Odometry { speed, yaw_rate } => speed.is_finite() && yaw_rate.is_finite(),
            Self::Heading { heading, sigma } => {
                heading.is_finite() && sigma.is_finite() && sigma > 0.0
            }
        }
    }
}
