//! The range measurement both filters fuse: a receiver on the body, at its
//! lever arm from the reference point, and one transmitter (docs/maths.md
//! eqs. 13 and 24), scaled by `α`; in the tight filter also the pair's
//! bias, and the range's own reception time within its firing
//! (docs/maths.md §10.1).
//!
//! A range's row is dense over the pose, `α` and its pair's bias, and it is
//! chained through the motion between a firing's arrivals, so ranges are
//! not a [`Measurement`](super::Measurement): the tight filter's firing path
//! fuses them, a firing's rows linearised together at the predicted state.

use nalgebra::{Point3, SVector, Vector3};

use super::SensorState;
use crate::error::Result;
use crate::settings::{MAX_LENGTH, MAX_NOISE_DENSITY, Settings, spread};
use crate::track::motion::{ALPHA, Motion, SinCos, X, Y, Z, chain_row};
use crate::track::state_kind::StateKind;

/// A range offset common to every pair, learnt as a state: the part of a
/// UWB antenna delay, or of an ultrasonic `d0`, that the setup's
/// `range_offset_m` (already taken off each range) missed. Each range is
/// `α·d + b + (the pair's bias)`, `b` starting at zero, the setup's offset
/// being its prior mean.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RangeOffsetSettings {
    /// The offset's spread before any range, metres.
    pub prior_sigma: f64,
    /// How fast it may change, m/√s (an antenna's delay with temperature).
    pub drift: f64,
}

impl Default for RangeOffsetSettings {
    /// 0.2 m before any range (a UWB module's uncalibrated antenna delay is
    /// a few decimetres), drifting by 0.1 mm/√s.
    fn default() -> Self {
        Self {
            prior_sigma: 0.2,
            drift: 1e-4,
        }
    }
}

impl Settings for RangeOffsetSettings {
    fn validate(&self) -> Result<()> {
        spread("range_offset.prior_sigma", self.prior_sigma, MAX_LENGTH)?;
        spread("range_offset.drift", self.drift, MAX_NOISE_DENSITY)
    }
}

impl RangeOffsetSettings {
    /// The state the offset adds.
    pub(crate) fn state(&self) -> SensorState {
        SensorState {
            kind: StateKind::RangeOffset,
            name: "range_offset",
            prior: self.prior_sigma * self.prior_sigma,
            density: self.drift * self.drift,
            bound: None,
        }
    }
}

/// The predicted range `α·|R − T|` from a transmitter to one receiver, and
/// its gradient with respect to the shared states.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RangeRow {
    /// `∂h/∂(x, y, z, ψ, α)`.
    pub gradient: [f64; 5],
    /// The predicted range, metres.
    pub expected: f64,
}

/// The range row for the receiver at body-frame `offset` when the reference
/// point is at `position` with a heading of sine and cosine `heading`, the
/// transmitter at `transmitter`, and the propagation-speed ratio `alpha`.
#[inline(always)]
pub(crate) fn range_row(
    position: [f64; 3],
    heading: SinCos,
    alpha: f64,
    offset: &Vector3<f64>,
    transmitter: &Point3<f64>,
) -> RangeRow {
    let (s, c) = heading;
    // The receiver's lever arm turned into the world (eq. 13); ∂R/∂ψ is
    // that arm turned by a further 90°.
    let (lever_x, lever_y) = (c * offset.x - s * offset.y, s * offset.x + c * offset.y);
    let line = Vector3::new(
        position[0] + lever_x - transmitter.x,
        position[1] + lever_y - transmitter.y,
        position[2] + offset.z - transmitter.z,
    );
    let d = line.norm();
    let scale = alpha / d;
    RangeRow {
        gradient: [
            scale * line.x,
            scale * line.y,
            scale * line.z,
            scale * (line.y * lever_x - line.x * lever_y),
            d,
        ],
        expected: alpha * d,
    }
}

/// One transmitter–receiver pair's range as the tight filter fuses it: the
/// receiver's lever arm, the transmitter, and the slot of the pair's bias
/// if the state has one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PairRange<'a> {
    /// The receiver's body-frame offset from the reference point, metres.
    pub offset: &'a Vector3<f64>,
    /// The transmitter's position, metres.
    pub transmitter: &'a Point3<f64>,
    /// The pair's bias state, added to the range.
    pub bias_slot: Option<usize>,
    /// The common offset's state, added to the range.
    pub offset_slot: Option<usize>,
}

impl PairRange<'_> {
    /// The predicted range (plus the pair's bias) at state `x`, of heading
    /// sine and cosine `sin_cos`, and its row of H.
    #[inline(always)]
    pub fn row<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        sin_cos: SinCos,
    ) -> (SVector<f64, N>, f64) {
        let shared = range_row(
            [x[X], x[Y], x[Z]],
            sin_cos,
            x[ALPHA],
            self.offset,
            self.transmitter,
        );
        let mut row = SVector::<f64, N>::zeros();
        for (k, g) in shared.gradient.into_iter().enumerate() {
            row[k] = g;
        }
        let mut expected = shared.expected;
        for k in [self.offset_slot, self.bias_slot].into_iter().flatten() {
            row[k] = 1.0;
            expected += x[k];
        }
        (row, expected)
    }

    /// [`row`](Self::row) for a range received `delta` seconds after the
    /// state's time: predicted from the state moved by `motion` to the
    /// reception instant, and its row chained through that motion,
    /// `H·∂f/∂x` (docs/maths.md §7.3's motion error, modelled).
    #[inline(always)]
    pub fn row_at<M: Motion, const N: usize>(
        &self,
        motion: M,
        x: &SVector<f64, N>,
        sin_cos: SinCos,
        delta: f64,
    ) -> (SVector<f64, N>, f64) {
        // The first arrival of a firing is at the state's time: no motion.
        if delta == 0.0 {
            return self.row(x, sin_cos);
        }
        let moved = motion.step(x, sin_cos, delta);
        let (mut row, expected) = self.row(&moved.state, moved.heading);
        chain_row(&mut row, M::JACOBIAN, moved.jacobian.as_ref());
        (row, expected)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn gradient_matches_finite_differences() {
        let offset = Vector3::new(0.2, -0.15, 0.3);
        let t = Point3::new(1.0, 2.5, 2.8);
        let h =
            |s: [f64; 5]| range_row([s[0], s[1], s[2]], s[3].sin_cos(), s[4], &offset, &t).expected;
        let s0 = [1.3, 0.4, 0.1, -2.4, 1.003];
        let row = range_row([s0[0], s0[1], s0[2]], s0[3].sin_cos(), s0[4], &offset, &t);
        for k in 0..5 {
            let (mut up, mut down) = (s0, s0);
            up[k] += 1e-6;
            down[k] -= 1e-6;
            assert_relative_eq!(row.gradient[k], (h(up) - h(down)) / 2e-6, epsilon = 1e-8);
        }
    }
}
