//! Why the tight filter's batch start could not be fitted: a reason an
//! estimator reports while it has no estimate.

/// Why a start could not be fitted to the recent firings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum StartProblem {
    /// Fewer ranges than the position and heading need: `ranges` of at
    /// least `needed`.
    TooFewRanges {
        /// Ranges in the window.
        ranges: usize,
        /// The fewest that over-determine the unknown position and heading.
        needed: usize,
    },
    /// No first position for some receiver: it heard too few
    /// transmitters, or the layout cannot fix a point (collinear, or
    /// fewer than three transmitters without a known height).
    NoFirstFix,
    /// The fit did not converge.
    NoConvergence,
    /// The fit converged but does not explain the ranges: too many misfits
    /// (echoes), or a misfit far beyond the noise (a wrong solution).
    Misfit,
    /// The ranges fit a position and its mirror image in the transmitters'
    /// plane equally well (transmitters and receivers nearly coplanar):
    /// the start waits for ranges that tell them apart.
    MirrorAmbiguous,
}

impl std::fmt::Display for StartProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooFewRanges { ranges, needed } => {
                write!(f, "{ranges} ranges, {needed} needed to start")
            }
            Self::NoFirstFix => write!(
                f,
                "no first position: a receiver heard too few transmitters, or the layout cannot fix a point"
            ),
            Self::NoConvergence => write!(f, "the start fit did not converge"),
            Self::Misfit => write!(f, "the start fit does not explain the ranges"),
            Self::MirrorAmbiguous => write!(
                f,
                "the ranges fit a position and its mirror image in the transmitters' plane alike"
            ),
        }
    }
}
