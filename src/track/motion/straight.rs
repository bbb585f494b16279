//! The paper's motion model: a straight line at constant speed.

use nalgebra::SVector;

use super::{JacobianSlot, Motion, PSI, SinCos, StateSlot, Step, X, Y};

/// The speed's slot.
const SPEED: usize = super::FIRST_OWN;

/// Straight-line motion at constant speed along the heading; the heading
/// changes only through its random walk (docs/maths.md §6.1, eq. 16).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Straight;

impl Motion for Straight {
    const STATES: &'static [StateSlot] = &[StateSlot::SPEED];
    const JACOBIAN: &'static [JacobianSlot] = &[
        (X, PSI),
        (X, SPEED),
        (Y, PSI),
        (Y, SPEED),
    ];
    type Jacobian = [f64; 4];

    #[inline(always)]
    fn step<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        heading: SinCos,
        dt: f64,
    ) -> Step<N, Self::Jacobian> {
        let v = x[SPEED];
        let (s, c) = heading;
        let mut state = *x;
        state[X] += v * c * dt;
        state[Y] += v * s * dt;
        Step {
            state,
            jacobian: [
                -v * s * dt,
                c * dt,
                v * c * dt,
                s * dt,
            ],
            heading,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{MotionModel, tests::state};
    use approx::assert_relative_eq;

    #[test]
    fn moves_along_the_heading_and_keeps_it() {
        let x = state::<6>(&[2.0]);
        let next = MotionModel::Straight.step_with(&x, x[3].sin_cos(), 0.5, |n, _, _| n);
        assert_relative_eq!(next[0], 1.0 + 0.7f64.cos(), epsilon = 1e-15);
        assert_relative_eq!(next[1], 2.0 + 0.7f64.sin(), epsilon = 1e-15);
        assert_eq!(next[3], x[3]);
    }
}
