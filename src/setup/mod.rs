//! Setup files: a room, a robot, the air, the filter and (optionally) a
//! simulation, in TOML. Needs the `setup` feature (on by default).
//!
//! ```toml
//! firing_interval_s = 0.06
//! range_offset_m = 0.0
//! medium = "ultrasound"          # or "radio": speed of light, α fixed
//!
//! [air]
//! temperature_c = 20.0          # or: speed_of_sound_mps = 343.2; neither: 20 °C ± 15 K
//! # temperature_sigma_k = 3.0   # how far the path's air may be from it (default 3 K)
//!
//! [[calibration]]               # optional, per pair: (raw − bias_m)/(1 + scale)
//! transmitter = 1
//! receiver = 1
//! bias_m = 0.012
//! scale = 0.0004
//!
//! [[transmitter]]
//! id = 1
//! position = [0.0, 0.0, 2.8]    # metres, world frame (z up)
//!
//! [[receiver]]
//! id = 1
//! offset = [-0.4425, -0.4075, 0.0]   # metres, body frame (x forward, y left)
//!
//! [filter]
//! kind = "tight"                 # tight | paper | geometric | least-squares
//! range_sigma_m = 0.006
//! motion = "constant-turn-rate"  # | "straight" | "holonomic" | "sideslip" | "constant-acceleration"
//! gate = 10.83                   # χ² threshold per range, or "off"
//! # known_height_m = 0.0         # planar motion on a level floor
//! # detect_rest = true           # a copy held at rest while the robot stands
//! # motion_mix = true            # a smooth manner of motion mixed with the agile one
//! # pair_bias_sigma_m = 0.06     # a wandering bias state per pair …
//! # pair_bias_time_s = 1.0       # … with this correlation time
//!
//! [sensors.gyro]                 # optional: a gyro the tight filter fuses
//! rate_hz = 100.0
//! noise_density = 0.005          # rad/s/√Hz
//! bias_sigma_radps = 0.0087      # the bias's spread before any estimate
//!
//! [sensors.odometry]             # optional: wheel odometry
//! rate_hz = 50.0
//! speed_sigma_mps = 0.005
//! yaw_rate_sigma_radps = 0.02
//!
//! [sensors.barometer]            # optional: a barometric height
//! sigma_m = 0.02
//! bias_sigma_m = 1.0             # its height against the room's, unknown
//!
//! [simulation]                   # optional; makes the file a scenario too
//! duration_s = 4.0
//! hold_s = 1.0
//! range_sigma_m = 0.006
//! trajectory = { kind = "line", start = [1.0, 1.0, 0.0], end = [4.0, 4.0, 0.0], speed_mps = 1.0 }
//! ```
//!
//! ```
//! let text = r#"
//! firing_interval_s = 0.06
//! [air]
//! temperature_c = 20.0
//! [[transmitter]]
//! id = 1
//! position = [0.0, 0.0, 2.8]
//! [[receiver]]
//! id = 7
//! offset = [0.0, 0.0, 0.0]
//! "#;
//! let setup = usat::setup::Setup::from_toml(text)?;
//! assert_eq!(setup.receiver_ids(), vec![7]);
//! # Ok::<(), usat::Error>(())
//! ```

mod estimator;
mod sensors;

pub use estimator::{FilterKind, SetupEstimator};
pub use sensors::{BarometerSpec, GyroSpec, OdometrySpec, SensorsSpec};

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
#[cfg(feature = "sim")]
use crate::geometry::Pose;
use crate::geometry::{Body, Transmitter};
use crate::ranging::RangeEquation;
use crate::replay::PairCalibration;
#[cfg(feature = "sim")]
use crate::sim::{FiringTiming, RangeNoise, Scenario, Trajectory, WaypointPath};
use crate::track::{CovarianceUpdate, MotionMix, MotionModel, PairBiasSettings, TightEkfConfig};

/// Speed of light in vacuum, m/s (air slows radio by 0.03 %, inside any
/// ranging system's calibration).
pub const SPEED_OF_LIGHT: f64 = 299_792_458.0;

/// A transmitter entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransmitterSpec {
    /// Hardware id, as in the log.
    pub id: u32,
    /// Position, metres.
    pub position: [f64; 3],
}

/// A receiver entry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReceiverSpec {
    /// Hardware id, as in the log.
    pub id: u32,
    /// Offset from the body reference point in the body frame, metres.
    pub offset: [f64; 3],
}

/// Air: give the temperature or the speed of sound.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AirSpec {
    /// Air temperature, °C.
    pub temperature_c: Option<f64>,
    /// Speed of sound, m/s (takes precedence over the temperature).
    pub speed_of_sound_mps: Option<f64>,
    /// How far the air on the robot's path may be from that temperature
    /// (or speed of sound), kelvin: the tight filter's prior on α. Default
    /// 3 K when either is given, 15 K when neither is (then 20 °C is
    /// assumed); the filter's start counts it robustly, so a temperature
    /// several of these off costs little.
    pub temperature_sigma_k: Option<f64>,
}

/// The temperature spread the tight filter assumes when the setup gives a
/// temperature or speed of sound without one, kelvin.
pub const GIVEN_TEMPERATURE_SIGMA_K: f64 = 3.0;
/// The spread it assumes about 20 °C when the setup gives neither, kelvin.
pub const UNKNOWN_TEMPERATURE_SIGMA_K: f64 = 15.0;

/// What carries the ranging signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Medium {
    /// Sound in air: speed from the air section, α estimated by the tight
    /// filter, flight time modelled. The default.
    #[default]
    Ultrasound,
    /// Radio (e.g. ultra-wideband): the speed of light, α fixed at 1, and
    /// flight times too short for motion during flight to matter.
    Radio,
}

/// Calibration of one transmitter–receiver pair: a logged range becomes
/// `(raw − bias_m)/(1 + scale)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSpec {
    /// Transmitter id.
    pub transmitter: u32,
    /// Receiver id.
    pub receiver: u32,
    /// Range bias, metres. Default 0.
    #[serde(default)]
    pub bias_m: f64,
    /// Range scale error (dimensionless). Default 0.
    #[serde(default)]
    pub scale: f64,
}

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
        }
    }
}

/// A simulated trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// Standing still.
    Still {
        /// Position, metres.
        position: [f64; 3],
        /// Heading, radians.
        heading_rad: f64,
    },
    /// Straight line at constant speed.
    Line {
        /// Start, metres.
        start: [f64; 3],
        /// End, metres.
        end: [f64; 3],
        /// Speed, m/s.
        speed_mps: f64,
    },
    /// Circular arc.
    Arc {
        /// Start position, metres.
        start: [f64; 3],
        /// Start heading, radians.
        heading_rad: f64,
        /// Speed, m/s.
        speed_mps: f64,
        /// Yaw rate, rad/s.
        yaw_rate_radps: f64,
    },
    /// Straight segments through waypoints.
    Waypoints {
        /// Points, metres.
        points: Vec<[f64; 3]>,
        /// Speed of each segment, m/s.
        speeds_mps: Vec<f64>,
    },
}

impl TrajectorySpec {
    /// The simulator's trajectory (feature `sim`).
    ///
    /// # Errors
    /// As [`WaypointPath::new`].
    #[cfg(feature = "sim")]
    pub fn trajectory(&self) -> Result<Trajectory> {
        Ok(match self {
            TrajectorySpec::Still {
                position,
                heading_rad,
            } => Trajectory::Still(Pose {
                position: point(position),
                heading: *heading_rad,
            }),
            TrajectorySpec::Line {
                start,
                end,
                speed_mps,
            } => Trajectory::Line {
                start: point(start),
                end: point(end),
                speed: *speed_mps,
            },
            TrajectorySpec::Arc {
                start,
                heading_rad,
                speed_mps,
                yaw_rate_radps,
            } => Trajectory::Arc {
                start: Pose {
                    position: point(start),
                    heading: *heading_rad,
                },
                speed: *speed_mps,
                yaw_rate: *yaw_rate_radps,
            },
            TrajectorySpec::Waypoints { points, speeds_mps } => Trajectory::Waypoints(
                WaypointPath::new(points.iter().map(point).collect(), speeds_mps.clone())?,
            ),
        })
    }
}

/// A simulation: makes a setup a complete scenario. Every field may be
/// left out (the defaults below: a 10 s stationary run with the paper's
/// range noise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// The body's motion (starting at t = 0). Default: still at the origin.
    pub trajectory: TrajectorySpec,
    /// Length of the run after the hold, seconds. Default 10.
    pub duration_s: f64,
    /// Stationary hold before the motion, seconds. Default 1.
    pub hold_s: f64,
    /// Gaussian range noise, metres. Default 0.006.
    pub range_sigma_m: f64,
    /// Probability of a missed arrival. Default 0.
    pub miss_probability: f64,
    /// Probability of an echo outlier (0.3–3 m too long). Default 0.
    pub outlier_probability: f64,
    /// Per-pair slowly wandering range error, metres. Default 0.
    pub correlated_sigma_m: f64,
    /// Its correlation time, seconds. Default 1.
    pub correlation_time_s: f64,
    /// Constant sideslip (course minus heading), radians. Default 0.
    pub sideslip_rad: f64,
    /// All transmitters fire at once each interval (epochs of simultaneous
    /// ranges). Default false.
    pub simultaneous: bool,
    /// Firing-interval jitter (uniform ±), seconds. Default 0.
    pub jitter_s: f64,
    /// Probability that an interval stalls. Default 0.
    pub stall_probability: f64,
    /// Stall length, seconds. Default 0.
    pub stall_s: f64,
    /// The simulated air's temperature at t = 0, °C, when it differs from
    /// the `[air]` section's (which the ranging then assumes): ranges are
    /// scaled by the ratio of the two speeds of sound. Default: as `[air]`.
    pub air_temperature_c: Option<f64>,
    /// The simulated air warming (cooling if negative), kelvin per minute.
    /// Default 0.
    pub temperature_ramp_k_per_min: f64,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        Self {
            trajectory: TrajectorySpec::Still {
                position: [0.0; 3],
                heading_rad: 0.0,
            },
            duration_s: 10.0,
            hold_s: 1.0,
            range_sigma_m: 0.006,
            miss_probability: 0.0,
            outlier_probability: 0.0,
            correlated_sigma_m: 0.0,
            correlation_time_s: 1.0,
            sideslip_rad: 0.0,
            simultaneous: false,
            jitter_s: 0.0,
            stall_probability: 0.0,
            stall_s: 0.0,
            air_temperature_c: None,
            temperature_ramp_k_per_min: 0.0,
        }
    }
}

/// A whole setup file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// Time between firings, seconds.
    pub firing_interval_s: f64,
    /// Range offset `d0`, metres (docs/maths.md eq. 1). Default 0.
    #[serde(default)]
    pub range_offset_m: f64,
    /// Air.
    #[serde(default)]
    pub air: AirSpec,
    /// Signal medium. Default ultrasound.
    #[serde(default)]
    pub medium: Medium,
    /// Per-pair range calibrations.
    #[serde(default, rename = "calibration", skip_serializing_if = "Vec::is_empty")]
    pub calibrations: Vec<CalibrationSpec>,
    /// Transmitters, in firing order.
    #[serde(rename = "transmitter")]
    pub transmitters: Vec<TransmitterSpec>,
    /// Receivers, in body order.
    #[serde(rename = "receiver")]
    pub receivers: Vec<ReceiverSpec>,
    /// Filter.
    #[serde(default)]
    pub filter: FilterSpec,
    /// Optional simulation.
    #[serde(default)]
    pub simulation: Option<SimulationSpec>,
    /// The robot's own sensors: the tight filter's models of them, and
    /// what a simulation makes.
    #[serde(default)]
    pub sensors: SensorsSpec,
}

fn point(p: &[f64; 3]) -> Point3<f64> {
    Point3::new(p[0], p[1], p[2])
}

impl Setup {
    /// Parses and checks a setup.
    ///
    /// # Errors
    /// [`Error::Parse`] with the line of a TOML or schema error; the checks
    /// of [`Setup::validate`].
    pub fn from_toml(text: &str) -> Result<Self> {
        let setup: Setup = toml::from_str(text).map_err(|e| {
            let line = e.span().map_or(0, |span| {
                text[..span.start.min(text.len())].lines().count().max(1)
            });
            Error::Parse {
                line,
                message: e.message().to_string(),
            }
        })?;
        setup.validate()?;
        Ok(setup)
    }

    /// The setup as TOML.
    ///
    /// # Errors
    /// [`Error::Serialise`] if serialisation fails (it does not for valid
    /// setups).
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Serialise {
            message: e.to_string(),
        })
    }

    /// Checks ids are unique, numbers finite, and the pieces consistent.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`], [`Error::TooFewTransmitters`], and the
    /// errors of [`Body::from_offsets`] and [`RangeEquation::new`].
    pub fn validate(&self) -> Result<()> {
        if self.transmitters.is_empty() {
            return Err(Error::TooFewTransmitters {
                required: 1,
                found: 0,
            });
        }
        for (k, t) in self.transmitters.iter().enumerate() {
            if self.transmitters[..k].iter().any(|o| o.id == t.id) {
                return Err(Error::DuplicateId {
                    kind: "transmitter",
                    id: t.id,
                });
            }
            if !t.position.iter().all(|v| v.is_finite()) {
                return Err(Error::NonFiniteCoordinate { index: k });
            }
        }
        for (k, r) in self.receivers.iter().enumerate() {
            if self.receivers[..k].iter().any(|o| o.id == r.id) {
                return Err(Error::DuplicateId {
                    kind: "receiver",
                    id: r.id,
                });
            }
        }
        if !(self.firing_interval_s.is_finite() && self.firing_interval_s > 0.0) {
            return Err(Error::InvalidSetting {
                name: "firing_interval_s",
                value: self.firing_interval_s,
            });
        }
        self.body()?;
        self.range_equation()?;
        self.calibration()?;
        if let Some(gyro) = &self.sensors.gyro {
            crate::settings::Settings::validate(&gyro.model())?;
        }
        if let Some(odometry) = &self.sensors.odometry {
            crate::settings::Settings::validate(&odometry.model())?;
        }
        if let Some(barometer) = &self.sensors.barometer {
            crate::settings::Settings::validate(&barometer.settings())?;
        }
        // Only the simulator uses the `[simulation]` section; without it
        // the section is read but not checked.
        #[cfg(feature = "sim")]
        if let Some(sim) = &self.simulation {
            self.scenario_from(sim)?.validate()?;
        }
        Ok(())
    }

    /// Transmitters in firing order.
    #[must_use]
    pub fn transmitters(&self) -> Vec<Transmitter> {
        self.transmitters
            .iter()
            .map(|t| Transmitter {
                id: t.id,
                position: point(&t.position),
            })
            .collect()
    }

    /// Transmitter ids in firing order.
    #[must_use]
    pub fn transmitter_ids(&self) -> Vec<u32> {
        self.transmitters.iter().map(|t| t.id).collect()
    }

    /// Receiver ids in body order.
    #[must_use]
    pub fn receiver_ids(&self) -> Vec<u32> {
        self.receivers.iter().map(|r| r.id).collect()
    }

    /// The robot body.
    ///
    /// # Errors
    /// As [`Body::from_offsets`].
    pub fn body(&self) -> Result<Body> {
        let offsets: Vec<Vector3<f64>> = self
            .receivers
            .iter()
            .map(|r| Vector3::new(r.offset[0], r.offset[1], r.offset[2]))
            .collect();
        Body::from_offsets(&offsets)
    }

    /// Propagation speed, m/s: the speed of light for radio; for
    /// ultrasound the given speed of sound, or that of the air temperature,
    /// or of 20 °C air.
    ///
    /// # Errors
    /// [`Error::InvalidSpeedOfSound`] / [`Error::InvalidTemperature`].
    pub fn propagation_speed(&self) -> Result<f64> {
        if self.medium == Medium::Radio {
            return Ok(SPEED_OF_LIGHT);
        }
        match (self.air.speed_of_sound_mps, self.air.temperature_c) {
            (Some(c), _) if c.is_finite() && c > 0.0 => Ok(c),
            (Some(c), _) => Err(Error::InvalidSpeedOfSound(c)),
            (None, Some(t)) => crate::ranging::speed_of_sound(t),
            (None, None) => crate::ranging::speed_of_sound(20.0),
        }
    }

    /// The per-pair calibration, by indices.
    ///
    /// # Errors
    /// [`Error::UnknownId`] for an id the setup lacks,
    /// [`Error::InvalidSetting`] for a bad bias or scale.
    pub fn calibration(&self) -> Result<PairCalibration> {
        let mut calibration = PairCalibration::none();
        for c in &self.calibrations {
            let t = self
                .transmitters
                .iter()
                .position(|t| t.id == c.transmitter)
                .ok_or(Error::UnknownId {
                    kind: "transmitter",
                    id: c.transmitter,
                })?;
            let r = self
                .receivers
                .iter()
                .position(|r| r.id == c.receiver)
                .ok_or(Error::UnknownId {
                    kind: "receiver",
                    id: c.receiver,
                })?;
            calibration.set(t, r, c.bias_m, c.scale)?;
        }
        Ok(calibration)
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

    /// Reads an arrival log made with this setup: its ids, range model and
    /// calibration (see [`read_arrivals_calibrated`](crate::replay::read_arrivals_calibrated)).
    ///
    /// # Errors
    /// As [`Setup::range_equation`] and [`Setup::calibration`]; bad rows are
    /// not errors but the log's issues.
    pub fn read_arrivals(&self, text: &str) -> Result<crate::replay::ArrivalLog> {
        Ok(crate::replay::read_arrivals_calibrated(
            text,
            &self.transmitter_ids(),
            &self.receiver_ids(),
            &self.range_equation()?,
            &self.calibration()?,
        ))
    }

    /// The Rauch–Tung–Striebel smoother
    /// ([`smooth_rts`](crate::track::smooth_rts)) of the setup's tight
    /// filter over `events`, for either medium.
    ///
    /// # Errors
    /// As [`Setup::tight_config`], [`TightEkf::new`](crate::TightEkf::new)
    /// and the smoother.
    pub fn smooth(&self, events: &[crate::MeasurementEvent]) -> Result<crate::track::Smoothed> {
        let inputs: Vec<crate::Input> = events.iter().copied().map(crate::Input::Ranges).collect();
        self.smooth_inputs(&inputs, self.tight_config()?)
    }

    /// [`Setup::smooth`] of a log of every input kind (in time order), with
    /// the tight filter `config` (the setup's, told of the sensors the log
    /// holds).
    ///
    /// # Errors
    /// As [`Setup::smooth`].
    pub fn smooth_inputs(
        &self,
        inputs: &[crate::Input],
        config: TightEkfConfig,
    ) -> Result<crate::track::Smoothed> {
        let (transmitters, body) = (self.transmitters(), self.body()?);
        crate::track::smooth_rts_inputs(inputs, || {
            crate::TightEkf::new(config, &transmitters, body.clone())
        })
    }

    /// The range model `d = c·TOF + d0`.
    ///
    /// # Errors
    /// As [`Setup::propagation_speed`] and [`RangeEquation::new`].
    pub fn range_equation(&self) -> Result<RangeEquation> {
        RangeEquation::new(self.propagation_speed()?, self.range_offset_m)
    }

    /// The simulation scenario, if the setup has a `[simulation]` section
    /// (feature `sim`).
    ///
    /// # Errors
    /// Invalid trajectory or noise settings.
    #[cfg(feature = "sim")]
    pub fn scenario(&self) -> Result<Option<Scenario>> {
        self.simulation
            .as_ref()
            .map(|sim| self.scenario_from(sim))
            .transpose()
    }

    #[cfg(feature = "sim")]
    fn scenario_from(&self, sim: &SimulationSpec) -> Result<Scenario> {
        let trajectory = sim.trajectory.trajectory()?;
        let trajectory = if sim.sideslip_rad == 0.0 {
            trajectory
        } else {
            Trajectory::Slipping {
                path: Box::new(trajectory),
                sideslip: sim.sideslip_rad,
            }
        };
        let noise = RangeNoise {
            range_sigma: sim.range_sigma_m,
            miss_probability: sim.miss_probability,
            outlier_probability: sim.outlier_probability,
            correlated_sigma: sim.correlated_sigma_m,
            correlation_time: sim.correlation_time_s,
            ..RangeNoise::paper()
        };
        let assumed = self.propagation_speed()?;
        let mut scenario = Scenario {
            transmitters: self.transmitters(),
            body: self.body()?,
            trajectory,
            firing_interval: self.firing_interval_s,
            start_time: -sim.hold_s,
            end_time: sim.duration_s,
            speed_of_sound: assumed,
            noise,
            simultaneous: sim.simultaneous,
            timing: FiringTiming {
                jitter: sim.jitter_s,
                stall_probability: sim.stall_probability,
                stall: sim.stall_s,
            },
            ..Scenario::paper(0.0)
        };
        if self.medium == Medium::Ultrasound {
            if let Some(air) = sim.air_temperature_c {
                let true_speed = crate::ranging::speed_of_sound(air)?;
                scenario.speed_of_sound = true_speed;
                scenario.noise.alpha = assumed / true_speed;
            }
            scenario = scenario.with_temperature_ramp(sim.temperature_ramp_k_per_min / 60.0);
        }
        scenario.sensors.gyro = self.sensors.gyro.map(|g| g.simulated());
        scenario.sensors.odometry = self.sensors.odometry.map(|o| o.simulated());
        scenario.sensors.barometer = self.sensors.barometer.map(|b| b.simulated());
        Ok(scenario)
    }

    /// The tight filter's prior on α from the `[air]` section: the spread
    /// of the temperature, as a fraction of the speed of sound.
    fn alpha_prior_sigma(&self) -> Result<f64> {
        let air = &self.air;
        let given = air.temperature_c.is_some() || air.speed_of_sound_mps.is_some();
        let sigma_k = air.temperature_sigma_k.unwrap_or(if given {
            GIVEN_TEMPERATURE_SIGMA_K
        } else {
            UNKNOWN_TEMPERATURE_SIGMA_K
        });
        if !(sigma_k.is_finite() && sigma_k > 0.0) {
            return Err(Error::InvalidSetting {
                name: "temperature_sigma_k",
                value: sigma_k,
            });
        }
        // dc/dT = c / (2T): the relative spread is σ_T / (2T).
        let kelvin = crate::ranging::temperature_kelvin(self.propagation_speed()?);
        Ok(sigma_k / (2.0 * kelvin))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: &str = include_str!("../../data/sample/setup.toml");

    #[test]
    fn a_sensors_section_configures_the_filter_and_the_simulation() {
        let text = format!(
            "{PAPER}\n[sensors.gyro]\nrate_hz = 200.0\n\n[sensors.odometry]\nspeed_scale = 0.03\n"
        );
        let setup = Setup::from_toml(&text).unwrap();
        let config = setup.tight_config().unwrap();
        assert_eq!(config.gyro.unwrap().sample_rate, 200.0);
        assert_eq!(
            config.odometry.unwrap(),
            crate::track::OdometrySettings::default()
        );
        #[cfg(feature = "sim")]
        {
            let scenario = setup.scenario().unwrap().unwrap();
            assert_eq!(scenario.sensors.odometry.unwrap().speed_scale, 0.03);
            assert_eq!(scenario.sensors.gyro.unwrap().rate, 200.0);
        }
        let typo = format!("{PAPER}\n[sensors.gyro]\nrate = 200.0\n");
        assert!(Setup::from_toml(&typo).is_err(), "unknown keys are refused");
        let bad = format!("{PAPER}\n[sensors.gyro]\nnoise_density = -1.0\n");
        assert!(Setup::from_toml(&bad).is_err(), "bad values are refused");
    }

    #[test]
    fn the_filter_section_turns_rest_detection_off() {
        assert!(
            Setup::from_toml(PAPER)
                .unwrap()
                .tight_config()
                .unwrap()
                .detect_rest
        );
        let text = PAPER.replacen("[filter]\n", "[filter]\ndetect_rest = false\n", 1);
        assert_ne!(text, PAPER, "the sample has a [filter] section");
        let config = Setup::from_toml(&text).unwrap().tight_config().unwrap();
        assert!(!config.detect_rest);
    }

    #[test]
    fn sample_setup_is_the_paper_scenario() {
        let setup = Setup::from_toml(PAPER).unwrap();
        let scenario = setup.scenario().unwrap().unwrap();
        assert_eq!(
            scenario.transmitters,
            crate::geometry::paper_layout_sloped().to_vec()
        );
        assert_eq!(scenario.body, Body::paper());
        let again = Setup::from_toml(&setup.to_toml().unwrap()).unwrap();
        assert_eq!(again, setup);
    }

    #[test]
    fn errors_name_the_line() {
        let bad = "firing_interval_s = 0.06\n[[transmitter]]\nid = 1\nposition = [0.0, 0.0]\n";
        match Setup::from_toml(bad) {
            Err(Error::Parse { line, .. }) => assert_eq!(line, 4),
            other => panic!("{other:?}"),
        }
        let dup = "firing_interval_s = 0.06\n[[transmitter]]\nid = 1\nposition = [0,0,2]\n[[transmitter]]\nid = 1\nposition = [1,0,2]\n[[receiver]]\nid = 1\noffset = [0,0,0]\n";
        assert_eq!(
            Setup::from_toml(dup),
            Err(Error::DuplicateId {
                kind: "transmitter",
                id: 1
            })
        );
    }
}
