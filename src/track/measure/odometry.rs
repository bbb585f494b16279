//! Wheel odometry: `v_o = (1 + s_v)·v + n` and `ω_o = (1 + s_ω)·ω + n`, the
//! scale errors `s_v`, `s_ω` nearly constant states the wheels add to the
//! filter's (tyre radius, effective track width).

use super::{Jacobian, Manoeuvre, Measurement, MeasurementRow, SensorState, StateView, Taken};
use crate::error::Result;
use crate::settings::{
    MAX_DURATION, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, MIN_INTERVAL, Settings, between, spread,
};
use crate::track::state_kind::StateKind;

/// Wheel odometry measuring the body's speed and yaw rate, each with a
/// scale error the filter learns.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct OdometrySettings {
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
    /// Check the readings against the ranges before trusting them
    /// (docs/maths.md §10.5g): a yaw rate of the wrong sign, or a scale
    /// beyond the scale states' reach, is found, undone and reported; the
    /// yaw rate's readings of a turn wait until the ranges have judged
    /// them. Default true. False trusts the wheels from the first reading:
    /// for wheels known to be right, a body of one receiver then knows its
    /// heading within a second or two of moving rather than several.
    #[cfg_attr(feature = "serde", serde(default = "checked_by_default"))]
    pub checked: bool,
}

/// [`OdometrySettings::checked`]'s default, for settings read without it.
#[cfg(feature = "serde")]
fn checked_by_default() -> bool {
    true
}

impl Default for OdometrySettings {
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
            checked: true,
        }
    }
}

impl Settings for OdometrySettings {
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

/// How many of its prior's standard deviations a wheel scale error may
/// reach. The yaw-rate reading `(1 + s_ω)·ω` is bilinear: on a straight
/// course (ω ≈ 0) the linearised filter drifts toward `s_ω = −1`, where
/// the wheels would see no turn at all, which then explains every reading
/// of zero whatever ω is (one receiver on the paper's line learnt −0.96 in
/// 5 s, truth +0.1, and lost its heading at the next noisy reading). A
/// scale beyond that bound is the linearisation's, not the wheels'.
/// Readings at a rate that close to zero no longer teach the scale (see
/// [`WheelOdometry`]); the bound stays as the backstop.
const SCALE_BOUND: f64 = 3.0;

/// How many of a wheel reading's noise σs its rate estimate must exceed
/// before the reading teaches the wheels' scale: five, a rate no noise
/// fakes.
const SCALE_RATE_FLOOR: f64 = 5.0;

impl OdometrySettings {
    /// The scale states the wheels add: the speed's, and the yaw rate's
    /// beside a motion model with one.
    pub(crate) fn states(&self, with_yaw_rate: bool) -> [Option<SensorState>; 2] {
        let scale = |kind, name, sigma: f64| SensorState {
            kind,
            name,
            prior: sigma * sigma,
            density: self.scale_drift * self.scale_drift,
            bound: Some(SCALE_BOUND * sigma),
        };
        [
            Some(scale(
                StateKind::SpeedScale,
                "speed_scale",
                self.speed_scale_sigma,
            )),
            with_yaw_rate.then(|| {
                scale(
                    StateKind::YawRateScale,
                    "yaw_rate_scale",
                    self.yaw_rate_scale_sigma,
                )
            }),
        ]
    }
}

/// One odometry reading: the speed (m/s) and yaw rate (rad/s) the wheels
/// read.
///
/// A reading `(1 + s)·r` of a rate r teaches its scale s only where it
/// can: its row leaves s out for a reading taken as a manoeuvre (its rate
/// changed within its interval) and for a rate estimate within
/// `SCALE_RATE_FLOOR` of the reading's noise σ of zero. The linearised row
/// gives s a share of the innovation in proportion to the rate estimate:
/// near zero that share is the estimate's noise, which drifted the yaw-rate
/// scale toward −1 (to its bound on the paper's line, costing the heading a
/// third), and just after a spike, the estimate the spike's, it was most of
/// the widened reading's innovation (a truth that turns in steps ran the
/// scale to its bound in half a second).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelOdometry {
    /// The channels fused; `None`, one not fused (see `tight::sensor_check`).
    speed: Option<f64>,
    yaw_rate: Option<f64>,
    /// Whether the wheels read motion, fused or not.
    moving: bool,
    settings: OdometrySettings,
}

impl WheelOdometry {
    /// A reading of `speed` (m/s) and `yaw_rate` (rad/s) from wheels of
    /// `settings`.
    #[must_use]
    pub fn new(speed: f64, yaw_rate: f64, settings: &OdometrySettings) -> Self {
        Self::checked(Some(speed), Some(yaw_rate), speed, settings)
    }

    /// A reading of which only the channels given are fused, of wheels
    /// whose speed reads `read_speed` (for [`shows_motion`](Measurement::shows_motion)).
    pub(crate) fn checked(
        speed: Option<f64>,
        yaw_rate: Option<f64>,
        read_speed: f64,
        settings: &OdometrySettings,
    ) -> Self {
        Self {
            speed,
            yaw_rate,
            moving: read_speed.abs() > 3.0 * settings.speed_sigma,
            settings: *settings,
        }
    }
}

impl Measurement for WheelOdometry {
    fn rows(&self) -> usize {
        2
    }

    fn row(&self, state: &StateView<'_>, k: usize, taken: Taken) -> Option<MeasurementRow> {
        let (value, rate, scale, sigma) = match k {
            0 => (
                self.speed,
                StateKind::Speed,
                StateKind::SpeedScale,
                self.settings.speed_sigma,
            ),
            1 => (
                self.yaw_rate,
                StateKind::YawRate,
                StateKind::YawRateScale,
                self.settings.yaw_rate_sigma,
            ),
            _ => return None,
        };
        let value = value?;
        let (r, s) = (state.slot(rate)?, state.slot(scale)?);
        let (x_r, x_s) = (state.at(r), state.at(s));
        let share = if taken == Taken::AsManoeuvre || x_r.abs() <= SCALE_RATE_FLOOR * sigma {
            0.0
        } else {
            x_r
        };
        Some(MeasurementRow {
            jacobian: Jacobian::Pair((r, 1.0 + x_s), (s, share)),
            innovation: value - (1.0 + x_s) * x_r,
            variance: sigma * sigma,
        })
    }

    fn manoeuvre(&self, k: usize) -> Option<Manoeuvre> {
        match k {
            0 => Some(Manoeuvre::Speed {
                interval: self.settings.interval,
            }),
            _ => Some(Manoeuvre::YawRate),
        }
    }

    fn shows_motion(&self) -> bool {
        self.moving
    }
}
