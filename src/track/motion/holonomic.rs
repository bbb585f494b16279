//! Omnidirectional motion: velocity not tied to the heading.

use nalgebra::SVector;

use super::{JacobianSlot, Motion, PSI, SinCos, StateSlot, Step, X, Y};
use crate::track::state_kind::StateKind;

/// The forward body-frame velocity's slot.
const FORWARD: usize = super::FIRST_OWN;
/// The lateral (leftward) body-frame velocity's slot.
const LATERAL: usize = FORWARD + 1;

/// A body-frame velocity (forward, lateral) turned into the world; the
/// heading follows its random walk, the lateral velocity the acceleration
/// noise.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Holonomic;

impl Motion for Holonomic {
    const STATES: &'static [StateSlot] = &[
        StateSlot::SPEED,
        StateSlot {
            kind: StateKind::LateralSpeed,
            name: "lateral_speed",
            // A velocity like the forward one: the same acceleration noise.
            noise: |c| c.acceleration_noise,
            prior_sigma: |c| c.speed_prior_sigma,
        },
    ];
    const JACOBIAN: &'static [JacobianSlot] = &[
        (X, PSI),
        (X, FORWARD),
        (X, LATERAL),
        (Y, PSI),
        (Y, FORWARD),
        (Y, LATERAL),
    ];
    type Jacobian = [f64; 6];

    #[inline(always)]
    fn step<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        heading: SinCos,
        dt: f64,
    ) -> Step<N, Self::Jacobian> {
        let (vf, vl) = (x[FORWARD], x[LATERAL]);
        let (s, c) = heading;
        let mut state = *x;
        state[X] += (vf * c - vl * s) * dt;
        state[Y] += (vf * s + vl * c) * dt;
        Step {
            state,
            jacobian: [
                -(vf * s + vl * c) * dt,
                c * dt,
                -s * dt,
                (vf * c - vl * s) * dt,
                s * dt,
                c * dt,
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
    fn lateral_velocity_moves_to_the_left_of_the_heading() {
        let mut x = state::<7>(&[0.0, 1.0]);
        x[3] = 0.0;
        let next = MotionModel::Holonomic.step_with(&x, (0.0, 1.0), 1.0, |n, _, _| n);
        assert_relative_eq!(next[0], x[0]);
        assert_relative_eq!(next[1], x[1] + 1.0);
    }
}
