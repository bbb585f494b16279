//! The range measurement both filters fuse: a receiver on the body, at its
//! lever arm from the reference point, and one transmitter (docs/maths.md eqs.
//! 13 and 24).

use nalgebra::{Point3, Vector3};

use super::motion::SinCos;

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
