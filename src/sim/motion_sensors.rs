//! The robot's own sensors as a scenario describes them: a gyro and wheel
//! odometry, with their noise, bias, scale errors and latencies.

use crate::error::{Error, Result};
use crate::settings::{Settings, positive};

/// A simulated gyro: the mean yaw rate over each sample interval, plus a
/// bias that starts at `initial_bias` and walks, plus white noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimulatedGyro {
    /// Samples per second, Hz.
    pub rate: f64,
    /// White rate noise density, rad/s/√Hz.
    pub noise_density: f64,
    /// The bias at the first sample, rad/s.
    pub initial_bias: f64,
    /// The bias's random walk, rad/s/√s.
    pub bias_drift: f64,
    /// The scale error: the gyro reads `1 + scale` times the yaw rate
    /// (−2: mounted upside down, the sign flipped).
    pub scale: f64,
    /// How long after its time stamp a sample reaches the estimator, s.
    pub latency: f64,
}

impl Default for SimulatedGyro {
    /// 100 Hz, 0.005 rad/s/√Hz, 0.5 °/s of bias drifting by 1e-4 rad/s/√s,
    /// no scale error, no latency.
    fn default() -> Self {
        Self {
            rate: 100.0,
            noise_density: 0.005,
            initial_bias: 0.5f64.to_radians(),
            bias_drift: 1e-4,
            scale: 0.0,
            latency: 0.0,
        }
    }
}

/// Simulated wheel odometry: the mean speed along the heading and the mean
/// yaw rate over each sample interval, each scaled by its error, plus white
/// noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimulatedOdometry {
    /// Readings per second, Hz.
    pub rate: f64,
    /// Speed noise per reading, m/s.
    pub speed_sigma: f64,
    /// Yaw-rate noise per reading, rad/s.
    pub yaw_rate_sigma: f64,
    /// The speed's scale error: the wheels read `1 + speed_scale` times
    /// the speed (0.02: 2 % fast; −2: the sign flipped).
    pub speed_scale: f64,
    /// The yaw rate's scale error, alike (−3: the sign flipped and the
    /// scale doubled, a yaw rate in the other convention and of twice the
    /// track width).
    pub yaw_rate_scale: f64,
    /// How long after its time stamp a reading reaches the estimator, s.
    pub latency: f64,
}

impl Default for SimulatedOdometry {
    /// 50 Hz, the paper's 5 mm/s of speed noise (eq. 15), 0.02 rad/s of
    /// yaw-rate noise, 2 % and 10 % scale errors, no latency.
    fn default() -> Self {
        Self {
            rate: 50.0,
            speed_sigma: 0.005,
            yaw_rate_sigma: 0.02,
            speed_scale: 0.02,
            yaw_rate_scale: 0.1,
            latency: 0.0,
        }
    }
}

/// A simulated barometer: the true height plus a bias that starts at
/// `initial_bias` and walks, plus white noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimulatedBarometer {
    /// Readings per second, Hz.
    pub rate: f64,
    /// Each reading's noise, metres.
    pub sigma: f64,
    /// The bias at the first reading, metres.
    pub initial_bias: f64,
    /// The bias's random walk, m/√s.
    pub bias_drift: f64,
    /// How long after its time stamp a reading reaches the estimator, s.
    pub latency: f64,
}

impl Default for SimulatedBarometer {
    /// 25 Hz, 2 cm of noise, 0.4 m of bias drifting by 1 mm/√s, no
    /// latency.
    fn default() -> Self {
        Self {
            rate: 25.0,
            sigma: 0.02,
            initial_bias: 0.4,
            bias_drift: 0.001,
            latency: 0.0,
        }
    }
}

/// The robot's own sensors in a scenario; none by default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MotionSensors {
    /// A gyro.
    pub gyro: Option<SimulatedGyro>,
    /// Wheel odometry.
    pub odometry: Option<SimulatedOdometry>,
    /// A barometer.
    #[cfg_attr(feature = "serde", serde(default))]
    pub barometer: Option<SimulatedBarometer>,
    /// How late the ranging front end delivers each firing after its last
    /// burst arrived, seconds (the other sensors' latencies are their own).
    #[cfg_attr(feature = "serde", serde(default))]
    pub range_latency: f64,
    /// The probability that a firing is delivered after the next one.
    #[cfg_attr(feature = "serde", serde(default))]
    pub out_of_order: f64,
}

impl Settings for MotionSensors {
    fn validate(&self) -> Result<()> {
        if let Some(g) = &self.gyro {
            positive("gyro.rate", g.rate)?;
            positive("gyro.noise_density", g.noise_density)?;
            finite_non_negative("gyro.bias_drift", g.bias_drift)?;
            finite_non_negative("gyro.latency", g.latency)?;
            for (name, value) in [
                ("gyro.initial_bias", g.initial_bias),
                ("gyro.scale", g.scale),
            ] {
                if !value.is_finite() {
                    return Err(Error::InvalidSetting { name, value });
                }
            }
        }
        if let Some(o) = &self.odometry {
            positive("odometry.rate", o.rate)?;
            positive("odometry.speed_sigma", o.speed_sigma)?;
            positive("odometry.yaw_rate_sigma", o.yaw_rate_sigma)?;
            finite_non_negative("odometry.latency", o.latency)?;
            for (name, scale) in [
                ("odometry.speed_scale", o.speed_scale),
                ("odometry.yaw_rate_scale", o.yaw_rate_scale),
            ] {
                // Any finite scale: below −1 the reading's sign is flipped
                // (wheels wired the wrong way round, or another convention).
                if !scale.is_finite() {
                    return Err(Error::InvalidSetting { name, value: scale });
                }
            }
        }
        if let Some(b) = &self.barometer {
            positive("barometer.rate", b.rate)?;
            positive("barometer.sigma", b.sigma)?;
            finite_non_negative("barometer.bias_drift", b.bias_drift)?;
            finite_non_negative("barometer.latency", b.latency)?;
            if !b.initial_bias.is_finite() {
                return Err(Error::InvalidSetting {
                    name: "barometer.initial_bias",
                    value: b.initial_bias,
                });
            }
        }
        finite_non_negative("range_latency", self.range_latency)?;
        if !(0.0..=1.0).contains(&self.out_of_order) {
            return Err(Error::InvalidSetting {
                name: "out_of_order",
                value: self.out_of_order,
            });
        }
        Ok(())
    }
}

fn finite_non_negative(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}
