//! The `[filter]` section: which estimator, and the tight filter's
//! settings a setup file can give.

use serde::{Deserialize, Serialize};

use super::estimator::FilterKind;
use super::{Medium, Setup};
use crate::error::{Error, Result};
use crate::track::{
    CovarianceUpdate, MotionMix, MotionModel, NoiseLearning, PairBiasSettings, RangeOffsetSettings,
    TightEkfConfig,
};

/// A motion model by its kebab-case name, as a setup file gives it
/// (`"straight"`, `"constant-turn-rate"`, `"holonomic"`, `"sideslip"`,
/// `"constant-acceleration"`: [`MotionModel::name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct MotionSpec(pub MotionModel);

impl TryFrom<String> for MotionSpec {
    type Error = String;

    fn try_from(name: String) -> core::result::Result<Self, String> {
        MotionModel::from_name(&name)
            .map(MotionSpec)
            .ok_or_else(|| {
                let known: Vec<&str> = MotionModel::ALL.iter().map(|m| m.name()).collect();
                format!("unknown motion model `{name}`; one of {}", known.join(", "))
            })
    }
}

impl From<MotionSpec> for String {
    fn from(spec: MotionSpec) -> Self {
        spec.0.name().to_owned()
    }
}

/// How the filters update their covariance ([`CovarianceUpdate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CovarianceUpdateSpec {
    /// [`CovarianceUpdate::Joseph`]. The default.
    #[default]
    Joseph,
    /// [`CovarianceUpdate::Standard`].
    Standard,
}

impl From<CovarianceUpdateSpec> for CovarianceUpdate {
    fn from(spec: CovarianceUpdateSpec) -> Self {
        match spec {
            CovarianceUpdateSpec::Joseph => CovarianceUpdate::Joseph,
            CovarianceUpdateSpec::Standard => CovarianceUpdate::Standard,
        }
    }
}

/// A χ² gate: a threshold on each range's normalised innovation squared,
/// or `"off"`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GateSpec {
    /// The threshold (positive).
    Threshold(f64),
    /// No gate: `gate = "off"`.
    Off(Off),
}

/// The word `off`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Off {
    /// `"off"`.
    Off,
}

impl GateSpec {
    /// The gate as the filters take it.
    #[must_use]
    pub fn threshold(self) -> Option<f64> {
        match self {
            GateSpec::Threshold(t) => Some(t),
            GateSpec::Off(_) => None,
        }
    }
}

/// Filter settings. Every field may be left out; the defaults are the
/// filters' own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSpec {
    /// Estimator. Default tight.
    pub kind: FilterKind,
    /// Range noise standard deviation, metres. Default 0.006.
    pub range_sigma_m: f64,
    /// χ² gate on each range of the tight filter, or `"off"`.
    /// Default 10.83 (1 degree of freedom, 0.1 %).
    pub gate: GateSpec,
    /// Motion model of the tight filter. Default `"constant-turn-rate"`.
    pub motion: MotionSpec,
    /// Covariance update form, `"joseph"` or `"standard"`. Default Joseph.
    pub covariance_update: CovarianceUpdateSpec,
    /// Heading random walk of the tight filter, rad/√s (the only heading
    /// change of the holonomic model). Default 0.002.
    pub heading_noise_rad: f64,
    /// Yaw acceleration noise of the tight filter, rad/s²/√Hz (turn-rate
    /// models). Default 0.2.
    pub yaw_acceleration_noise: f64,
    /// Random walk of the sideslip angle (`motion = "sideslip"`), rad/√s.
    /// Default 0.01.
    pub sideslip_noise_rad: f64,
    /// Standard deviation of a wandering per-pair range bias, metres: gives
    /// the tight filter a bias state per transmitter–receiver pair. Left
    /// out: no bias states (errors white).
    pub pair_bias_sigma_m: Option<f64>,
    /// Correlation time of the per-pair bias, seconds. Default 1 s.
    pub pair_bias_time_s: f64,
    /// Known height of the body reference point, metres (planar motion on a
    /// level floor), for the tight filter and the least-squares snapshot
    /// (which needs all receivers at one body-frame height). Default: none
    /// (height estimated).
    pub known_height_m: Option<f64>,
    /// Huber threshold of the tight filter's range update, in standard
    /// deviations (see [`TightEkfConfig::huber`]). Default: none.
    pub huber: Option<f64>,
    /// Whether the tight filter runs a copy held at rest while the robot
    /// may be standing (see [`TightEkfConfig::detect_rest`]). Default true.
    pub detect_rest: bool,
    /// Whether the tight filter mixes a smooth manner of motion with the
    /// configured one (see [`TightEkfConfig::motion_mix`]), with its
    /// default settings. Default true.
    pub motion_mix: bool,
    /// Whether the tight filter learns a range offset common to every pair
    /// (an antenna delay the setup's `range_offset_m` missed; see
    /// [`TightEkfConfig::range_offset`]). Default: true for radio, false
    /// for ultrasound.
    pub learn_range_offset: Option<bool>,
    /// Whether the tight filter learns the range noise from the ranges
    /// (how much heavier than `range_sigma_m`, and how much of it wanders;
    /// see [`TightEkfConfig::noise_learning`]). Default true.
    pub learn_range_noise: bool,
}

impl Default for FilterSpec {
    fn default() -> Self {
        let tight = TightEkfConfig::default();
        Self {
            kind: FilterKind::Tight,
            range_sigma_m: tight.range_sigma,
            gate: tight
                .gate
                .map_or(GateSpec::Off(Off::Off), GateSpec::Threshold),
            motion: MotionSpec(tight.motion),
            covariance_update: CovarianceUpdateSpec::Joseph,
            known_height_m: None,
            heading_noise_rad: tight.heading_noise,
            yaw_acceleration_noise: tight.yaw_acceleration_noise,
            sideslip_noise_rad: tight.sideslip_noise,
            pair_bias_sigma_m: None,
            pair_bias_time_s: 1.0,
            huber: tight.huber,
            detect_rest: tight.detect_rest,
            motion_mix: tight.motion_mix.is_some(),
            learn_range_offset: None,
            learn_range_noise: tight.noise_learning.is_some(),
        }
    }
}

impl FilterSpec {
    /// The `filter.` key of a tight filter's setting that the section
    /// sets, by the name [`TightEkfConfig`]'s check gives it; the name
    /// itself for a setting the section cannot set.
    pub(super) fn key_of(setting: &'static str) -> &'static str {
        match setting {
            "range_sigma" => "filter.range_sigma_m",
            "gate" => "filter.gate",
            "known_height" => "filter.known_height_m",
            "heading_noise" => "filter.heading_noise_rad",
            "yaw_acceleration_noise" => "filter.yaw_acceleration_noise",
            "sideslip_noise" => "filter.sideslip_noise_rad",
            "pair_bias.sigma" => "filter.pair_bias_sigma_m",
            "pair_bias.correlation_time" => "filter.pair_bias_time_s",
            "huber" => "filter.huber",
            other => other,
        }
    }
}

impl Setup {
    /// Checks the tight filter's settings as the setup gives them, naming
    /// a refused one by its key in the file.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] with the key of the value refused.
    pub(super) fn validate_filter(&self) -> Result<()> {
        crate::settings::Settings::validate(&self.tight_config()?).map_err(|e| match e {
            Error::InvalidSetting { name, value } => Error::InvalidSetting {
                name: FilterSpec::key_of(name),
                value,
            },
            other => other,
        })
    }

    /// The tight filter's settings from the `[filter]` section and the
    /// medium: for radio α is held at 1, and the propagation speed is the
    /// nominal one either way.
    ///
    /// # Errors
    /// As [`Setup::propagation_speed`].
    pub fn tight_config(&self) -> Result<TightEkfConfig> {
        let spec = &self.filter;
        let defaults = TightEkfConfig::default();
        Ok(TightEkfConfig {
            range_sigma: spec.range_sigma_m,
            motion: spec.motion.0,
            covariance_update: spec.covariance_update.into(),
            gate: spec.gate.threshold(),
            speed_of_sound: self.propagation_speed()?,
            estimate_alpha: self.medium == Medium::Ultrasound,
            alpha_prior_sigma: if self.medium == Medium::Ultrasound {
                self.alpha_prior_sigma()?
            } else {
                defaults.alpha_prior_sigma
            },
            huber: spec.huber,
            detect_rest: spec.detect_rest,
            motion_mix: spec.motion_mix.then(MotionMix::default),
            range_offset: spec
                .learn_range_offset
                .unwrap_or(self.medium == Medium::Radio)
                .then(RangeOffsetSettings::default),
            noise_learning: spec.learn_range_noise.then(NoiseLearning::default),
            known_height: spec.known_height_m,
            heading_noise: spec.heading_noise_rad,
            yaw_acceleration_noise: spec.yaw_acceleration_noise,
            sideslip_noise: spec.sideslip_noise_rad,
            pair_bias: spec.pair_bias_sigma_m.map(|sigma| PairBiasSettings {
                sigma,
                correlation_time: spec.pair_bias_time_s,
            }),
            gyro: self.sensors.gyro.map(|g| g.model()),
            odometry: self.sensors.odometry.map(|o| o.model()),
            barometer: self.sensors.barometer.map(|b| b.settings()),
            ..defaults
        })
    }
}
