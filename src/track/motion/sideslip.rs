//! Constant turn rate and speed along a course offset from the heading.

use nalgebra::SVector;

use super::{JacobianSlot, Motion, PSI, SinCos, StateSlot, Step, X, Y, small_turn, turn_by};
use crate::track::state_kind::StateKind;

/// The speed's slot.
const SPEED: usize = super::FIRST_OWN;
/// The yaw rate's slot.
const YAW_RATE: usize = SPEED + 1;
/// The sideslip angle's slot.
const BETA: usize = SPEED + 2;

/// CTRV along the course ψ + β, with β a slowly wandering state of its own.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sideslip;

impl Motion for Sideslip {
    const STATES: &'static [StateSlot] = &[
        StateSlot::SPEED,
        StateSlot::YAW_RATE,
        StateSlot {
            kind: StateKind::Sideslip,
            name: "sideslip",
            noise: |c| c.sideslip_noise,
            prior_sigma: |c| c.sideslip_prior_sigma,
        },
    ];
    const JACOBIAN: &'static [JacobianSlot] = &[
        (X, PSI),
        (X, SPEED),
        (X, YAW_RATE),
        (X, BETA),
        (Y, PSI),
        (Y, SPEED),
        (Y, YAW_RATE),
        (Y, BETA),
        (PSI, YAW_RATE),
    ];
    type Jacobian = [f64; 9];

    #[inline(always)]
    fn step<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        heading: SinCos,
        dt: f64,
    ) -> Step<N, Self::Jacobian> {
        let (v, w) = (x[SPEED], x[YAW_RATE]);
        let half = small_turn(0.5 * w * dt);
        let heading_mid = turn_by(heading, half);
        // The midpoint course: the midpoint heading turned by β.
        let (s, c) = turn_by(heading_mid, x[BETA].sin_cos());
        let mut state = *x;
        state[X] += v * c * dt;
        state[Y] += v * s * dt;
        state[PSI] = x[PSI] + w * dt;
        Step {
            state,
            jacobian: [
                -v * s * dt,
                c * dt,
                -v * s * dt * dt * 0.5,
                -v * s * dt,
                v * c * dt,
                s * dt,
                v * c * dt * dt * 0.5,
                v * c * dt,
                dt,
            ],
            heading: turn_by(heading_mid, half),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{MotionModel, tests::state};
    use approx::assert_relative_eq;

    #[test]
    fn moves_along_the_course() {
        let mut x = state::<8>(&[1.0, 0.0, 0.2]);
        x[3] = 0.5;
        let next = MotionModel::Sideslip.step_with(&x, x[3].sin_cos(), 1.0, |n, _, _| n);
        assert_relative_eq!(next[0], x[0] + 0.7f64.cos(), epsilon = 1e-15);
        assert_relative_eq!(next[1], x[1] + 0.7f64.sin(), epsilon = 1e-15);
        assert_relative_eq!(next[3], 0.5);
    }
}
