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
