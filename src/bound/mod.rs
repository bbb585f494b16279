//! Cramér–Rao bounds: how well any unbiased estimator can know a body's
//! pose from its ranges (docs/maths.md §10.6). Each bound assumes what a
//! class of estimators is told (the height, `α`, the path, a gyro) and
//! gives the same [`PoseBound`], once for a standing body or firing by
//! firing along a simulated run ([`Along`]). A figure below a bound is out
//! of reach for such an estimator; one above it shows what is left to win.
//!
//! - [`standing`]: a body standing still among the transmitters.
//! - [`path`] (feature `sim`): a moving body whose path from its start is
//!   known, as perfect wheels would tell it.
//! - [`gyro`] (feature `sim`): a moving body told its turn rate by a gyro.

#[cfg(feature = "sim")]
mod along;
#[cfg(feature = "sim")]
pub mod gyro;
#[cfg(feature = "sim")]
pub mod path;
pub mod standing;

use nalgebra::Vector3;

#[cfg(feature = "sim")]
pub use along::{Along, BoundPoint};
#[cfg(feature = "sim")]
pub use gyro::{GyroBound, UnknownSpeed};
#[cfg(feature = "sim")]
pub use path::PathBound;
pub use standing::StandingBound;

/// Standard deviations (or RMS errors) per axis and in 3-D, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct AxisErrors {
    /// Along x.
    pub x: f64,
    /// Along y.
    pub y: f64,
    /// Along z.
    pub z: f64,
    /// In 3-D: the root of the three variances' sum.
    pub p: f64,
}

impl AxisErrors {
    /// From the variances (or mean squared errors) of x, y and z.
    #[must_use]
    pub fn from_variances(v: Vector3<f64>) -> Self {
        Self {
            x: v.x.sqrt(),
            y: v.y.sqrt(),
            z: v.z.sqrt(),
            p: v.sum().sqrt(),
        }
    }

    /// x, y, z and 3-D in that order.
    #[must_use]
    pub fn to_array(self) -> [f64; 4] {
        [self.x, self.y, self.z, self.p]
    }
}

/// A bound's standard deviations: what no unbiased estimator that is told
/// what the bound assumes can beat.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PoseBound {
    /// Position, metres (z is 0 when the height is known, and for the
    /// planar [`gyro`] bound; `p` is then the horizontal position's).
    pub position: AxisErrors,
    /// Heading, radians; `None` while the ranges say nothing of it (every
    /// receiver on the body's vertical axis, or one that has not moved).
    pub heading: Option<f64>,
    /// `α`; `None` when it is known or the bound does not estimate it.
    pub alpha: Option<f64>,
}
