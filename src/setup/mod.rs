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
//! # learn_range_offset = true    # learn a delay common to every range (default: radio)
//! # learn_range_noise = true     # learn how noisy the ranges are, and how much it wanders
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
mod filter;
mod sensors;
mod simulation;

pub use estimator::{FilterKind, SetupEstimator};
pub use filter::{CovarianceUpdateSpec, FilterSpec, GateSpec, MotionSpec, Off};
pub use sensors::{BarometerSpec, GyroSpec, OdometrySpec, SensorsSpec};
pub use simulation::{SimulationSpec, TrajectorySpec};

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geometry::{Body, Transmitter};
use crate::ranging::RangeEquation;
use crate::replay::PairCalibration;
use crate::track::TightEkfConfig;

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

/// A setting refused by name, as [`Error::Parse`] at the line of the text
/// that sets it: a name `section.key` within that `[section]` (a key such
/// as `range_sigma_m` is in two), any other name where it is first set.
/// Other errors, and a setting the text leaves at its default, as they are.
fn at_its_line(text: &str, error: Error) -> Error {
    let Error::InvalidSetting { name, .. } = error else {
        return error;
    };
    let (section, key) = match name.split_once('.') {
        Some((section, key)) if text.lines().any(|l| l.trim() == format!("[{section}]")) => {
            (Some(format!("[{section}]")), key)
        }
        _ => (None, name),
    };
    let mut in_section = section.is_none();
    let sets_key = |line: &str| {
        let line = line.trim();
        if let Some(header) = &section
            && line.starts_with('[')
        {
            in_section = line == header;
        }
        in_section
            && line
                .strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
    };
    match text.lines().position(sets_key) {
        Some(k) => Error::Parse {
            line: k + 1,
            message: error.to_string(),
        },
        None => error,
    }
}

pub(super) fn point(p: &[f64; 3]) -> Point3<f64> {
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
        setup.validate().map_err(|e| at_its_line(text, e))?;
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
        self.validate_filter()?;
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

    /// The tight filter's prior on α from the `[air]` section: the spread
    /// of the temperature, as a fraction of the speed of sound.
    pub(super) fn alpha_prior_sigma(&self) -> Result<f64> {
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
mod tests;
