//! The robot's own sensors in a setup file: `[sensors.gyro]`,
//! `[sensors.odometry]` and `[sensors.barometer]`, each read into the tight
//! filter's settings of it and what the simulator makes of it.

use serde::{Deserialize, Serialize};

use crate::track::{BarometerSettings, GyroSettings, OdometrySettings};

/// A gyro: `[sensors.gyro]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroSpec {
    /// Samples per second. Default 100.
    #[serde(default = "GyroSpec::default_rate")]
    pub rate_hz: f64,
    /// White rate noise, rad/s/√Hz. Default 0.005.
    #[serde(default = "GyroSpec::default_noise")]
    pub noise_density: f64,
    /// The bias's spread before any estimate, rad/s. Default 0.5 °/s.
    #[serde(default = "GyroSpec::default_bias")]
    pub bias_sigma_radps: f64,
    /// The bias's random walk, rad/s/√s. Default 1e-4.
    #[serde(default = "GyroSpec::default_drift")]
    pub bias_drift: f64,
    /// Simulation: the bias at the start, rad/s. Default 0.5 °/s.
    #[serde(default = "GyroSpec::default_bias")]
    pub initial_bias_radps: f64,
    /// Whether the tight filter checks the gyro against the ranges before
    /// trusting it (see [`GyroSettings::checked`]). Default true.
    #[serde(default = "GyroSpec::default_checked")]
    pub checked: bool,
    /// Simulation: the scale error, the gyro reading `1 + scale` times the
    /// yaw rate (−2: the sign flipped). Default 0.
    #[serde(default)]
    pub scale: f64,
    /// Simulation: how late each sample reaches the filter, s. Default 0.
    #[serde(default)]
    pub latency_s: f64,
}

impl GyroSpec {
    fn default_checked() -> bool {
        GyroSettings::default().checked
    }
    fn default_rate() -> f64 {
        GyroSettings::default().sample_rate
    }
    fn default_noise() -> f64 {
        GyroSettings::default().noise_density
    }
    fn default_bias() -> f64 {
        GyroSettings::default().bias_sigma
    }
    fn default_drift() -> f64 {
        GyroSettings::default().bias_drift
    }

    /// What the simulator makes of it.
    #[cfg(feature = "sim")]
    #[must_use]
    pub fn simulated(&self) -> crate::sim::SimulatedGyro {
        crate::sim::SimulatedGyro {
            rate: self.rate_hz,
            noise_density: self.noise_density,
            initial_bias: self.initial_bias_radps,
            bias_drift: self.bias_drift,
            scale: self.scale,
            latency: self.latency_s,
        }
    }

    /// The tight filter's model of it.
    #[must_use]
    pub fn model(&self) -> GyroSettings {
        GyroSettings {
            noise_density: self.noise_density,
            sample_rate: self.rate_hz,
            bias_sigma: self.bias_sigma_radps,
            bias_drift: self.bias_drift,
            checked: self.checked,
        }
    }
}

/// Wheel odometry: `[sensors.odometry]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometrySpec {
    /// Readings per second. Default 50.
    #[serde(default = "OdometrySpec::default_rate")]
    pub rate_hz: f64,
    /// Each reading's speed noise, m/s. Default 0.005.
    #[serde(default = "OdometrySpec::default_speed_sigma")]
    pub speed_sigma_mps: f64,
    /// Each reading's yaw-rate noise, rad/s. Default 0.02.
    #[serde(default = "OdometrySpec::default_yaw_rate_sigma")]
    pub yaw_rate_sigma_radps: f64,
    /// The speed scale error's spread before any estimate. Default 0.05.
    #[serde(default = "OdometrySpec::default_speed_scale_sigma")]
    pub speed_scale_sigma: f64,
    /// The yaw-rate scale error's spread before any estimate. Default 0.2.
    #[serde(default = "OdometrySpec::default_yaw_rate_scale_sigma")]
    pub yaw_rate_scale_sigma: f64,
    /// Whether the tight filter checks the wheels against the ranges
    /// before trusting them (see [`OdometrySettings::checked`]). Default
    /// true.
    #[serde(default = "OdometrySpec::default_checked")]
    pub checked: bool,
    /// Simulation: the wheels' speed scale error. Default 0.02.
    #[serde(default = "OdometrySpec::default_speed_scale")]
    pub speed_scale: f64,
    /// Simulation: the yaw-rate scale error. Default 0.1.
    #[serde(default = "OdometrySpec::default_yaw_rate_scale")]
    pub yaw_rate_scale: f64,
    /// Simulation: how late each reading reaches the filter, s. Default 0.
    #[serde(default)]
    pub latency_s: f64,
}

impl OdometrySpec {
    fn default_checked() -> bool {
        OdometrySettings::default().checked
    }
    fn default_rate() -> f64 {
        1.0 / OdometrySettings::default().interval
    }
    fn default_speed_sigma() -> f64 {
        OdometrySettings::default().speed_sigma
    }
    fn default_yaw_rate_sigma() -> f64 {
        OdometrySettings::default().yaw_rate_sigma
    }
    fn default_speed_scale_sigma() -> f64 {
        OdometrySettings::default().speed_scale_sigma
    }
    fn default_yaw_rate_scale_sigma() -> f64 {
        OdometrySettings::default().yaw_rate_scale_sigma
    }
    fn default_speed_scale() -> f64 {
        0.02
    }
    fn default_yaw_rate_scale() -> f64 {
        0.1
    }

    /// What the simulator makes of it.
    #[cfg(feature = "sim")]
    #[must_use]
    pub fn simulated(&self) -> crate::sim::SimulatedOdometry {
        crate::sim::SimulatedOdometry {
            rate: self.rate_hz,
            speed_sigma: self.speed_sigma_mps,
            yaw_rate_sigma: self.yaw_rate_sigma_radps,
            speed_scale: self.speed_scale,
            yaw_rate_scale: self.yaw_rate_scale,
            latency: self.latency_s,
        }
    }

    /// The tight filter's model of it.
    #[must_use]
    pub fn model(&self) -> OdometrySettings {
        OdometrySettings {
            speed_sigma: self.speed_sigma_mps,
            yaw_rate_sigma: self.yaw_rate_sigma_radps,
            speed_scale_sigma: self.speed_scale_sigma,
            yaw_rate_scale_sigma: self.yaw_rate_scale_sigma,
            interval: 1.0 / self.rate_hz,
            checked: self.checked,
            ..OdometrySettings::default()
        }
    }
}

/// A barometer: `[sensors.barometer]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BarometerSpec {
    /// Readings per second. Default 25.
    #[serde(default = "BarometerSpec::default_rate")]
    pub rate_hz: f64,
    /// Each reading's noise, metres. Default 0.02.
    #[serde(default = "BarometerSpec::default_sigma")]
    pub sigma_m: f64,
    /// The bias's spread before any estimate, metres. Default 1.
    #[serde(default = "BarometerSpec::default_bias_sigma")]
    pub bias_sigma_m: f64,
    /// The bias's random walk, m/√s. Default 0.001.
    #[serde(default = "BarometerSpec::default_drift")]
    pub bias_drift: f64,
    /// Simulation: the bias at the start, metres. Default 0.4.
    #[serde(default = "BarometerSpec::default_initial_bias")]
    pub initial_bias_m: f64,
    /// Simulation: how late each reading reaches the filter, s. Default 0.
    #[serde(default)]
    pub latency_s: f64,
}

impl BarometerSpec {
    fn default_rate() -> f64 {
        25.0
    }
    fn default_sigma() -> f64 {
        BarometerSettings::default().sigma
    }
    fn default_bias_sigma() -> f64 {
        BarometerSettings::default().bias_sigma
    }
    fn default_drift() -> f64 {
        BarometerSettings::default().bias_drift
    }
    fn default_initial_bias() -> f64 {
        0.4
    }

    /// The tight filter's settings for it.
    #[must_use]
    pub fn settings(&self) -> BarometerSettings {
        BarometerSettings {
            sigma: self.sigma_m,
            bias_sigma: self.bias_sigma_m,
            bias_drift: self.bias_drift,
        }
    }

    /// What the simulator makes of it.
    #[cfg(feature = "sim")]
    #[must_use]
    pub fn simulated(&self) -> crate::sim::SimulatedBarometer {
        crate::sim::SimulatedBarometer {
            rate: self.rate_hz,
            sigma: self.sigma_m,
            initial_bias: self.initial_bias_m,
            bias_drift: self.bias_drift,
            latency: self.latency_s,
        }
    }
}

/// The robot's own sensors: `[sensors.gyro]`, `[sensors.odometry]`,
/// `[sensors.barometer]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsSpec {
    /// A gyro, if the robot has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro: Option<GyroSpec>,
    /// Wheel odometry, if the robot has it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry: Option<OdometrySpec>,
    /// A barometer, if the robot has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub barometer: Option<BarometerSpec>,
}
