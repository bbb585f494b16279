//! Settings of the tight filter.

use super::sensors::{Sensors, StateLayout};
use crate::error::{Error, Result};
use crate::settings::{
    MAX_ANGLE, MAX_DURATION, MAX_LENGTH, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, MIN_INTERVAL,
    PROPAGATION_SPEEDS, Settings, at_most, between, gate, length, positive, spread,
};
use crate::solver::Side;
use crate::track::CovarianceUpdate;
use crate::track::measure::range::RangeOffsetSettings;
use crate::track::measure::{BarometerSettings, GyroSettings, NoiseLearning, OdometrySettings};
use crate::track::motion::{FIRST_OWN, MAX_MOTION_STATES, MotionModel, MotionSettings, PSI, X, Y};
use crate::track::state_kind::StateKind;

/// Settings of [`TightEkf`](super::TightEkf). Process noise is given as continuous-time
/// densities, so the filter is right for any firing interval.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TightEkfConfig {
    /// Range noise standard deviation, metres. Default 0.006 m.
    pub range_sigma: f64,
    /// Nominal speed of sound used to turn ranges into flight times (and so
    /// reception times), m/s. Default 343.21 m/s (20 °C). α absorbs its error.
    pub speed_of_sound: f64,
    /// Motion model. Default constant turn rate.
    pub motion: MotionModel,
    /// Longitudinal acceleration noise density, m/s²/√Hz. Default 0.3
    /// (smooth robot motion; sudden starts are caught as manoeuvres).
    pub acceleration_noise: f64,
    /// Yaw acceleration noise density (CTRV), rad/s²/√Hz. Default 0.2.
    pub yaw_acceleration_noise: f64,
    /// Heading random walk, rad/√s (the only heading change of the straight
    /// model; a small allowance for slip in CTRV). Default 0.002.
    pub heading_noise: f64,
    /// Horizontal position random walk (wheel slip, lateral motion), m/√s.
    /// Default 0.001.
    pub position_noise: f64,
    /// Vertical position random walk, m/√s. Default 0.0001 (a floor robot).
    pub vertical_noise: f64,
    /// Random walk of α, 1/√s. Default 1e-4: enough to follow air warming
    /// by 5 K a minute (α changing by 1.4e-4 a second) with a lag of a few
    /// seconds, and below the ranges' resolution of α in still air.
    pub alpha_noise: f64,
    /// Random walk of the sideslip angle β ([`MotionModel::Sideslip`]),
    /// rad/√s. Default 0.01.
    pub sideslip_noise: f64,
    /// Prior standard deviation of β, radians. Default 0.35 (20°).
    pub sideslip_prior_sigma: f64,
    /// Known height of the body reference point, metres (a robot on a
    /// level floor): `Some(z)` pins z there (zero variance, no vertical
    /// process noise). Default `None` (z estimated).
    pub known_height: Option<f64>,
    /// Whether α is estimated. `false` holds it at 1 (radio ranging, or
    /// ultrasound with a trusted speed of sound). Default true.
    pub estimate_alpha: bool,
    /// Prior standard deviation of α: about 0.0018 per kelvin of air
    /// temperature uncertainty. Default 0.005 (≈3 K). The start counts it
    /// robustly (fully within one σ of 1, linearly beyond), so a setup
    /// temperature 10 K off costs little more than a right one; see
    /// [`with_known_temperature`](Self::with_known_temperature).
    pub alpha_prior_sigma: f64,
    /// Prior standard deviation of the speed, m/s. Default 0.5.
    pub speed_prior_sigma: f64,
    /// χ² gate on each range's normalised innovation squared; `None`
    /// accepts everything. Default 10.83 (1 degree of freedom, 0.1 %).
    pub gate: Option<f64>,
    /// Huber threshold on each range's normalised innovation (in standard
    /// deviations): a range inside the gate but beyond this counts as if its
    /// noise variance were larger in proportion, so multipath of a few
    /// centimetres pulls the state linearly, not quadratically. `None`
    /// treats every gated range as Gaussian. Default `None`: on the paper's
    /// run at 1 m/s a threshold of 2.5 costs 1.2 % of accuracy with Gaussian
    /// ranges and gains 1.5 % with 10 % multipath of 1–5 cm (echoes of
    /// 0.3 m and more the gate rejects either way); 2.5 suits logs with
    /// heavy-tailed errors inside the gate.
    pub huber: Option<f64>,
    /// The longest gap between ranges the filter predicts across, seconds:
    /// after a longer one the motion model's guess is worth nothing (and
    /// its covariance, grown by the cube of the gap, loses precision), so
    /// the filter starts again from fresh ranges, keeping α and the height.
    /// Default 5 s.
    pub max_gap: f64,
    /// Which side of the transmitters' plane the receivers are on, when
    /// the ranges cannot tell (transmitters and receivers nearly coplanar,
    /// and no known height): the start keeps both mirror images while it
    /// can, then takes this one. Default below (ceiling-mounted
    /// transmitters, or anchors above the tags).
    pub side: Side,
    /// Hold a body the start finds at rest there (a zero-velocity update:
    /// speeds and rates zero, no process noise on the motion) until its
    /// ranges show it moving: the stationary hold's ranges then add up as
    /// in one static fit. Default false. On the paper's runs (100 seeds,
    /// `reproduce_paper`) it takes the RMS at rest from 6.23 to 5.74 mm and
    /// the heading from 0.35° to 0.29°, but costs 1–2 % when moving, and
    /// in the firing or two before a sudden start is seen the estimate is
    /// over-confident (NEES 58 in the first 0.1 s of a 1 m/s start): for
    /// robots that stand still for long, not for stop-and-go.
    pub stationary_start: bool,
    /// Run a copy of the track held at rest while the track may be standing
    /// (its speeds and rates within two standard deviations of zero), and
    /// report it while the ranges favour it: a robot that stops, anywhere
    /// in a run, has its ranges added up as in one static fit, and one that
    /// sets off is followed by the track that kept moving. Default true. In
    /// the paper's room (100 seeds, `reproduce_paper`) it takes the RMS at
    /// rest from 6.20 to 4.34 mm and the heading from 0.35° to 0.10°; at the
    /// paper's instant step to 0.4–1 m/s the copy is sometimes reported for
    /// the one firing after the step, which costs 1–2 % of the moving RMS.
    /// While the copy runs, the filter does a firing's work twice.
    #[cfg_attr(feature = "serde", serde(default = "detect_rest_by_default"))]
    pub detect_rest: bool,
    /// Speed standard deviation, m/s, added when a firing looks like a
    /// manoeuvre rather than echoes: when at least three of its arrivals (or
    /// all, if fewer) fail the gate, the firing is undone, the speed, heading
    /// and position uncertainty are widened, and the firing is fused again.
    /// Echoes hit receivers independently, so this rarely mistakes them for
    /// motion. Default 0.5 m/s.
    pub manoeuvre_speed_sigma: f64,
    /// Ranges above this are dropped as impossible (docs/maths.md §1.1), metres.
    /// Default 100 m.
    pub max_range: f64,
    /// Range errors that wander: `Some` gives every transmitter–receiver
    /// pair (at most [`MAX_BIASED_PAIRS`]) a bias state that follows this
    /// first-order Gauss–Markov model, so the filter stops mistaking a slow
    /// error for motion or heading. Default `None` (errors white).
    pub pair_bias: Option<PairBiasSettings>,
    /// A gyro on the body: `Some` adds a bias state and makes the filter
    /// take [`Input::Gyro`](crate::Input::Gyro). Needs a motion model with a
    /// yaw rate. Default `None`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub gyro: Option<GyroSettings>,
    /// Wheel odometry: `Some` adds speed and yaw-rate scale states and makes
    /// the filter take [`Input::Odometry`](crate::Input::Odometry). Default
    /// `None`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub odometry: Option<OdometrySettings>,
    /// A barometer on the body: `Some` adds a height-bias state and makes
    /// the filter take [`Input::Height`](crate::Input::Height). Default
    /// `None`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub barometer: Option<BarometerSettings>,
    /// The ranges' common offset learnt as a state
    /// ([`RangeOffsetSettings`]): a UWB antenna delay or an ultrasonic
    /// `d0` the setup did not give, or gave wrong. `None` trusts the
    /// ranges' offset as given. Default `None`; a setup file of radio
    /// ranging turns it on (see `learn_range_offset` in
    /// [`FilterSpec`](crate::setup::FilterSpec)).
    ///
    /// With radio (α held at 1) the offset is seen clearly. With
    /// ultrasound in a room whose transmitters are all overhead, a common
    /// offset, the height and α change the ranges nearly alike, so the
    /// offset is learnt poorly and its state costs some accuracy.
    #[cfg_attr(feature = "serde", serde(default))]
    pub range_offset: Option<RangeOffsetSettings>,
    /// The range noise learnt from the ranges' innovations
    /// ([`NoiseLearning`]): how much heavier or lighter than
    /// [`range_sigma`](Self::range_sigma) (and the events' own σs) it is,
    /// and how much of it wanders from a pair's range to its next, so that
    /// the covariance the filter claims matches the errors it makes.
    /// `None` fuses each range with its σ as given. Default
    /// `Some(NoiseLearning::default())`, which learns only while no wheel
    /// odometry or gyro is fused (see [`NoiseLearning::beside_sensors`]).
    #[cfg_attr(feature = "serde", serde(default = "noise_learning_by_default"))]
    pub noise_learning: Option<NoiseLearning>,
    /// How late an input may arrive, seconds: with `max_delay > 0` the
    /// filter keeps the recent inputs and a few saved states, and an input
    /// older than the latest is fused at its own time (the filter goes
    /// back to the last state saved before it and fuses what came after
    /// again). An input later than this is refused. Default 0: inputs must
    /// come in time order.
    #[cfg_attr(feature = "serde", serde(default))]
    pub max_delay: f64,
    /// Covariance update form. Default Joseph.
    pub covariance_update: CovarianceUpdate,
    /// A second, smooth manner of motion beside the configured one, the two
    /// mixed by how well each explains the ranges (a variant of the
    /// interacting multiple model filter, docs/maths.md §10.5e): a robot
    /// cruising is followed with little process noise, and one that sets
    /// off, stops or turns with the configured noise. It runs only without
    /// wheels or a gyro. `None` runs the configured model alone. Default
    /// `Some(MotionMix::default())`.
    #[cfg_attr(feature = "serde", serde(default = "motion_mix_by_default"))]
    pub motion_mix: Option<MotionMix>,
}

/// Two manners of motion mixed ([`TightEkfConfig::motion_mix`]): the
/// configured one (agile) and one whose speed and turn rate change less (a
/// cruise).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MotionMix {
    /// The smooth model's noise densities of the speeds and rates (along
    /// the course and across it, and the turn rate) as a fraction of the
    /// configured ones, in (0, 1]; accelerations and sideslip change as
    /// configured in both. A body of one receiver, which sees its heading
    /// only through its course, keeps the configured turn rate in both: a
    /// turn its smooth track did not foresee stays in the heading until the
    /// course shows it (on a six-transmitter S-path the heading's NEES was
    /// 3.9, against 1.5 with the turn rate agile).
    pub smooth_ratio: f64,
    /// How long, on average, the robot keeps to either manner of motion,
    /// seconds: the chance of a switch between two firings `dt` apart is
    /// `1 − exp(−dt / mean_sojourn)`.
    pub mean_sojourn: f64,
}

impl Default for MotionMix {
    fn default() -> Self {
        Self {
            smooth_ratio: 0.05,
            mean_sojourn: 5.0,
        }
    }
}

/// [`TightEkfConfig::detect_rest`]'s default, for a setting read without it.
#[cfg(feature = "serde")]
fn detect_rest_by_default() -> bool {
    true
}

/// [`TightEkfConfig::noise_learning`]'s default, for a setting read without it.
#[cfg(feature = "serde")]
#[allow(clippy::unnecessary_wraps)] // serde's default must return the field's type
fn noise_learning_by_default() -> Option<NoiseLearning> {
    Some(NoiseLearning::default())
}

/// [`TightEkfConfig::motion_mix`]'s default, for a setting read without it.
#[cfg(feature = "serde")]
#[allow(clippy::unnecessary_wraps)] // serde's default must return the field's type
fn motion_mix_by_default() -> Option<MotionMix> {
    Some(MotionMix::default())
}

impl Default for TightEkfConfig {
    fn default() -> Self {
        Self {
            range_sigma: 0.006,
            speed_of_sound: 343.21,
            motion: MotionModel::ConstantTurnRate,
            acceleration_noise: 0.3,
            yaw_acceleration_noise: 0.2,
            heading_noise: 0.002,
            position_noise: 0.001,
            vertical_noise: 0.0001,
            alpha_noise: 1e-4,
            sideslip_noise: 0.01,
            sideslip_prior_sigma: 0.35,
            known_height: None,
            estimate_alpha: true,
            alpha_prior_sigma: 0.005,
            speed_prior_sigma: 0.5,
            gate: Some(10.83),
            huber: None,
            stationary_start: false,
            detect_rest: true,
            side: Side::Below,
            max_gap: 5.0,
            manoeuvre_speed_sigma: 0.5,
            max_range: 100.0,
            pair_bias: None,
            gyro: None,
            odometry: None,
            barometer: None,
            range_offset: None,
            noise_learning: Some(NoiseLearning::default()),
            max_delay: 0.0,
            covariance_update: CovarianceUpdate::Joseph,
            motion_mix: Some(MotionMix::default()),
        }
    }
}

impl TightEkfConfig {
    /// The process noise densities (variance per second) of the motion
    /// model's states, zero past its last: fixed by the settings, so worked
    /// out once, not per step.
    pub(super) fn process_noise_densities(&self) -> [f64; MAX_MOTION_STATES] {
        let held = |noise: f64, estimated: bool| if estimated { noise } else { 0.0 };
        let shared = [
            self.position_noise,
            self.position_noise,
            held(self.vertical_noise, self.known_height.is_none()),
            self.heading_noise,
            held(self.alpha_noise, self.estimate_alpha),
        ];
        let own = self.motion.own_states();
        let motion = self.motion_settings();
        std::array::from_fn(|k| match k.checked_sub(FIRST_OWN) {
            None => shared[k],
            Some(i) => own.get(i).map_or(0.0, |slot| (slot.noise)(&motion)),
        })
        .map(|sigma| sigma * sigma)
    }

    /// [`process_noise_densities`](Self::process_noise_densities) for the
    /// smooth model of [`motion_mix`](Self::motion_mix) (the configured
    /// ones without it) on a body of `receivers`: the speeds' and rates'
    /// scaled by the square of its ratio, but a body of one receiver's turn
    /// rate (see [`MotionMix::smooth_ratio`]).
    pub(super) fn smooth_noise_densities(&self, receivers: usize) -> [f64; MAX_MOTION_STATES] {
        let mut noise = self.process_noise_densities();
        let ratio = self.motion_mix.map_or(1.0, |mix| mix.smooth_ratio);
        let own = self.motion.own_states();
        for (density, slot) in noise[FIRST_OWN..].iter_mut().zip(own) {
            let turn_rate = slot.kind == StateKind::YawRate;
            if slot.kind.is_velocity() || (turn_rate && receivers > 1) {
                *density *= ratio * ratio;
            }
        }
        noise
    }

    /// [`process_noise_densities`](Self::process_noise_densities) for a
    /// body held at rest: the height and α still change, nothing else.
    pub(super) fn rest_noise_densities(&self) -> [f64; MAX_MOTION_STATES] {
        let mut noise = self.process_noise_densities();
        for k in [X, Y, PSI].into_iter().chain(FIRST_OWN..MAX_MOTION_STATES) {
            noise[k] = 0.0;
        }
        noise
    }

    /// The sensors these settings configure.
    pub(crate) fn sensors(&self) -> Sensors<'_> {
        Sensors {
            gyro: self.gyro.as_ref(),
            odometry: self.odometry.as_ref(),
            barometer: self.barometer.as_ref(),
            range_offset: self.range_offset.as_ref(),
        }
    }

    /// What the motion model's states read of these settings.
    pub(crate) fn motion_settings(&self) -> MotionSettings {
        MotionSettings {
            acceleration_noise: self.acceleration_noise,
            yaw_acceleration_noise: self.yaw_acceleration_noise,
            sideslip_noise: self.sideslip_noise,
            speed_prior_sigma: self.speed_prior_sigma,
            sideslip_prior_sigma: self.sideslip_prior_sigma,
        }
    }

    /// The same settings for air whose temperature is known to within
    /// `sigma_kelvin`: sets the nominal speed of sound from
    /// `temperature_celsius` and α's prior to `sigma_kelvin·∂c/∂T / c`.
    ///
    /// # Errors
    /// As [`speed_of_sound`](crate::ranging::speed_of_sound);
    /// [`Error::InvalidSetting`] for a negative or non-finite `sigma_kelvin`.
    pub fn with_known_temperature(
        self,
        temperature_celsius: f64,
        sigma_kelvin: f64,
    ) -> Result<Self> {
        if !(sigma_kelvin.is_finite() && sigma_kelvin >= 0.0) {
            return Err(Error::InvalidSetting {
                name: "sigma_kelvin",
                value: sigma_kelvin,
            });
        }
        let c = crate::ranging::speed_of_sound(temperature_celsius)?;
        // dc/dT = c / (2 (273.15 + T)); a floor keeps the prior proper.
        let relative = sigma_kelvin / (2.0 * (273.15 + temperature_celsius));
        Ok(Self {
            speed_of_sound: c,
            alpha_prior_sigma: relative.max(1e-5),
            ..self
        })
    }
}

impl Settings for TightEkfConfig {
    fn validate(&self) -> Result<()> {
        length("range_sigma", self.range_sigma)?;
        if let Some(h) = self.known_height {
            // A height is a length from the floor, of either sign.
            if !(h.is_finite() && h.abs() <= MAX_LENGTH) {
                return Err(Error::InvalidSetting {
                    name: "known_height",
                    value: h,
                });
            }
        }
        between("speed_of_sound", self.speed_of_sound, PROPAGATION_SPEEDS)?;
        self.validate_spreads()?;
        at_most("max_range", self.max_range, MAX_LENGTH)?;
        at_most("max_gap", self.max_gap, MAX_DURATION)?;
        self.validate_options()?;
        if !(self.max_delay.is_finite() && self.max_delay >= 0.0 && self.max_delay <= self.max_gap)
        {
            return Err(Error::InvalidSetting {
                name: "max_delay",
                value: self.max_delay,
            });
        }
        gate("gate", self.gate)
    }
}

impl TightEkfConfig {
    /// The noise densities and prior spreads, each within its bound.
    fn validate_spreads(&self) -> Result<()> {
        for (name, value, max) in [
            (
                "acceleration_noise",
                self.acceleration_noise,
                MAX_NOISE_DENSITY,
            ),
            (
                "yaw_acceleration_noise",
                self.yaw_acceleration_noise,
                MAX_NOISE_DENSITY,
            ),
            ("heading_noise", self.heading_noise, MAX_NOISE_DENSITY),
            ("position_noise", self.position_noise, MAX_NOISE_DENSITY),
            ("vertical_noise", self.vertical_noise, MAX_NOISE_DENSITY),
            ("alpha_noise", self.alpha_noise, MAX_NOISE_DENSITY),
            ("sideslip_noise", self.sideslip_noise, MAX_NOISE_DENSITY),
            ("sideslip_prior_sigma", self.sideslip_prior_sigma, MAX_ANGLE),
            ("alpha_prior_sigma", self.alpha_prior_sigma, MAX_RATIO),
            ("speed_prior_sigma", self.speed_prior_sigma, MAX_RATE),
            (
                "manoeuvre_speed_sigma",
                self.manoeuvre_speed_sigma,
                MAX_RATE,
            ),
        ] {
            spread(name, value, max)?;
        }
        Ok(())
    }

    /// The optional parts: pair biases, the motion mix, the Huber weight
    /// and the sensors.
    fn validate_options(&self) -> Result<()> {
        if let Some(bias) = self.pair_bias {
            spread("pair_bias.sigma", bias.sigma, MAX_LENGTH)?;
            at_most(
                "pair_bias.correlation_time",
                bias.correlation_time,
                MAX_DURATION,
            )?;
        }
        if let Some(mix) = self.motion_mix {
            spread("motion_mix.smooth_ratio", mix.smooth_ratio, 1.0)?;
            between(
                "motion_mix.mean_sojourn",
                mix.mean_sojourn,
                (MIN_INTERVAL, MAX_DURATION),
            )?;
        }
        if let Some(k) = self.huber {
            positive("huber", k)?;
        }
        if let Some(gyro) = &self.gyro {
            gyro.validate()?;
        }
        if let Some(odometry) = &self.odometry {
            odometry.validate()?;
        }
        if let Some(barometer) = &self.barometer {
            barometer.validate()?;
        }
        if let Some(offset) = &self.range_offset {
            offset.validate()?;
        }
        if let Some(learning) = &self.noise_learning {
            learning.validate()?;
        }
        StateLayout::of(self.motion, self.sensors())?;
        Ok(())
    }
}

/// The most transmitter–receiver pairs that [`TightEkfConfig::pair_bias`]
/// gives bias states (the state then has 8 + 32 entries).
pub const MAX_BIASED_PAIRS: usize = 32;

/// A range error that wanders: a first-order Gauss–Markov process with
/// standard deviation `sigma` and correlation time `correlation_time`
/// (`b' = −b/τ + w`), one per transmitter–receiver pair.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PairBiasSettings {
    /// Standard deviation of the bias, metres.
    pub sigma: f64,
    /// Correlation time, seconds.
    pub correlation_time: f64,
}
