//! The crate's one configuration convention.
//!
//! Every solver, detector and estimator takes its settings the same way:
//!
//! - a settings type is plain data: public fields in SI units, each field's
//!   documentation naming its unit and default;
//! - its [`Default`] is valid and is what the crate recommends;
//! - `with_*` methods derive a setting from others (for example
//!   [`TightEkfConfig::with_known_temperature`](crate::TightEkfConfig::with_known_temperature));
//! - [`Settings::validate`] checks every value once, when the solver,
//!   detector or estimator is built (solvers, being plain values themselves,
//!   check at each solve: a handful of comparisons). A bad value is an
//!   [`Error::InvalidSetting`] naming the
//!   setting and carrying the value, never a panic or a NaN later.
//!
//! A χ² gate is always an `Option<f64>` field named `gate`: the threshold
//! on a measurement's normalised innovation squared, `None` to accept
//! everything.
//!
//! ```
//! use usat::{Settings, TightEkfConfig};
//! let config = TightEkfConfig { range_sigma: -1.0, ..TightEkfConfig::default() };
//! assert!(config.validate().is_err());
//! assert!(TightEkfConfig::default().validate().is_ok());
//! ```

use crate::error::{Error, Result};

/// The longest length any setting may give, metres (a range noise, a known
/// height, a bias spread): 1000 km, beyond any ranging system, and far
/// enough from overflow that squares and sums of such lengths stay finite.
pub const MAX_LENGTH: f64 = 1e6;

/// The largest process-noise density a setting may give, in the setting's
/// own unit (m/s²/√Hz, rad/s²/√Hz, m/√s, rad/√s, 1/√s): 10, beyond any
/// robot's motion (the defaults are 0.3 m/s²/√Hz and below). Within it the
/// filters' covariance stays positive semi-definite to 10⁻⁹ of its largest
/// eigenvalue for any range σ and gap (`tests/hardening.rs`); at 1000,
/// with a range σ of 10⁻⁸ m, rounding left an eigenvalue of −1.4e-9 of the
/// largest, and from about 10⁷ on the covariance broke with any σ. The
/// paper EKF's per-step noise σs are held to the same number.
pub const MAX_NOISE_DENSITY: f64 = 10.0;

/// The largest speed or rate spread a setting may give, m/s or rad/s
/// (a prior σ, a sensor's noise σ, a manoeuvre's widening): 100.
pub const MAX_RATE: f64 = 100.0;

/// The largest spread of a dimensionless ratio (α's prior, an odometry
/// scale error): 1, beyond which the ratio's sign is unknown.
pub const MAX_RATIO: f64 = 1.0;

/// The largest angle spread, radians: π, a heading known not at all.
pub const MAX_ANGLE: f64 = core::f64::consts::PI;

/// The slowest and the fastest propagation speed a filter takes, m/s:
/// 100 m/s (slower than sound in any gas near room temperature; the slowest,
/// sulphur hexafluoride, carries it at about 135 m/s) to 10⁹ m/s (faster
/// than light). At 10⁻¹⁰ m/s a range's flight time is 10¹⁰ s, and
/// predicting across it wrecks the covariance; at 7.5 m/s, with flights of
/// half a second overlapping several firings, the covariance lost positive
/// semi-definiteness (an eigenvalue of −1.8e-8 of the largest).
pub const PROPAGATION_SPEEDS: (f64, f64) = (100.0, 1e9);

/// The shortest interval a setting may give, seconds (a firing interval,
/// a sensor's sample interval): 1 µs.
pub const MIN_INTERVAL: f64 = 1e-6;

/// The longest duration a setting may give, seconds (a gap to bridge, a
/// correlation time, an interval): an hour.
pub const MAX_DURATION: f64 = 3600.0;

/// The smallest spread a setting may give, in the setting's own SI unit (a
/// standard deviation, a noise density): 10⁻⁹, a nanometre or a
/// nanoradian, far below any sensor. Variances then stay above 10⁻¹⁸, and
/// the products a filter forms of them far from the underflow near
/// 10⁻³⁰⁸, where arithmetic turns subnormal (many times slower) and
/// eigen-solvers fail: the filters' fuzz target found a pair-bias σ of
/// 1.3e-71 m leaving covariance entries of 1e-285, sound by the filter's
/// own test but with eigenvalues nalgebra returned as NaN.
pub const MIN_SPREAD: f64 = 1e-9;

/// Settings that can say whether they are usable.
pub trait Settings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] naming the first bad setting.
    fn validate(&self) -> Result<()>;
}

/// `Ok` when `value` is finite and positive, else the setting `name`'s error.
pub(crate) fn positive(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}

/// `Ok` when `value` is positive and at most `max`, else the setting
/// `name`'s error.
pub(crate) fn at_most(name: &'static str, value: f64, max: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}

/// `Ok` when `value` is a spread in [[`MIN_SPREAD`], `max`], else the
/// setting `name`'s error.
pub(crate) fn spread(name: &'static str, value: f64, max: f64) -> Result<()> {
    between(name, value, (MIN_SPREAD, max))
}

/// `Ok` when `value` lies in `[min, max]`, else the setting `name`'s error.
pub(crate) fn between(name: &'static str, value: f64, (min, max): (f64, f64)) -> Result<()> {
    if value >= min && value <= max {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}

/// `Ok` when `value` is a length in (0, [`MAX_LENGTH`]] metres.
pub(crate) fn length(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 && value <= MAX_LENGTH {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}

/// `Ok` for no gate or a positive threshold, else the setting `name`'s error.
pub(crate) fn gate(name: &'static str, gate: Option<f64>) -> Result<()> {
    match gate {
        Some(value) if value.is_nan() || value <= 0.0 => Err(Error::InvalidSetting { name, value }),
        _ => Ok(()),
    }
}
