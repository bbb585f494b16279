//! One track's state: its mean, covariance and time, and the heading's
//! sine and cosine carried along with it.

use nalgebra::{SMatrix, SVector};

use crate::geometry::wrap_angle;
use crate::track::motion::{PSI, SinCos, rotate};

/// The filter's estimate between firings.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TrackState<const N: usize> {
    pub x: SVector<f64, N>,
    pub p: SMatrix<f64, N, N>,
    pub time: f64,
    /// `(sin ψ, cos ψ)`, carried through each change of ψ by a small
    /// rotation: a library `sin_cos` costs as much as a range update.
    pub sin_cos: SinCos,
    /// Heading changes since `sin_cos` was last computed from ψ.
    turns: u32,
    /// Held at rest (the stationary hold of a start): no process noise on
    /// the motion, speeds and rates at zero, until the ranges say it moves.
    pub at_rest: bool,
    /// Moved by the smooth model of a motion mix (see `mix`), not the
    /// configured one.
    pub smooth: bool,
}

impl<const N: usize> TrackState<N> {
    /// Turns accumulated before `sin_cos` is recomputed from ψ, which bounds
    /// its rounding drift (each turn adds about 1e-16).
    const TURNS_PER_RESYNC: u32 = 256;

    /// A track of state `x`, covariance `p` at `time`.
    pub fn new(x: SVector<f64, N>, p: SMatrix<f64, N, N>, time: f64, at_rest: bool) -> Self {
        Self {
            x,
            p,
            time,
            sin_cos: x[PSI].sin_cos(),
            turns: 0,
            at_rest,
            smooth: false,
        }
    }

    /// Sets ψ to `heading` (wrapped), and its sine and cosine afresh.
    pub fn set_heading_mean(&mut self, heading: f64) {
        self.x[PSI] = wrap_angle(heading);
        self.sin_cos = self.x[PSI].sin_cos();
        self.turns = 0;
    }

    /// After an update changed ψ by `theta`: wraps ψ into (−π, π] and
    /// turns `sin_cos` with it.
    #[inline(always)]
    pub fn heading_changed_by(&mut self, theta: f64) {
        self.x[PSI] = wrap_angle(self.x[PSI]);
        self.turns += 1;
        if self.turns >= Self::TURNS_PER_RESYNC {
            self.sin_cos = self.x[PSI].sin_cos();
            self.turns = 0;
        } else {
            self.sin_cos = rotate(self.sin_cos, theta);
        }
    }
}
