//! Constant turn rate and speed (CTRV).

use nalgebra::SVector;

use super::{JacobianSlot, Motion, PSI, SinCos, StateSlot, Step, X, Y, small_turn, turn_by};

/// The speed's slot.
const SPEED: usize = super::FIRST_OWN;
/// The yaw rate's slot.
const YAW_RATE: usize = SPEED + 1;

/// Constant speed along the heading and a constant yaw rate, integrated
/// along the midpoint course: exact for straight motion, O(dt³) for turns.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConstantTurnRate;

impl Motion for ConstantTurnRate {
    const STATES: &'static [StateSlot] = &[StateSlot::SPEED, StateSlot::YAW_RATE];
    const JACOBIAN: &'static [JacobianSlot] = &[
        (X, PSI),
        (X, SPEED),
        (X, YAW_RATE),
        (Y, PSI),
        (Y, SPEED),
        (Y, YAW_RATE),
        (PSI, YAW_RATE),
    ];
    type Jacobian = [f64; 7];

    #[inline(always)]
    fn step<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        heading: SinCos,
        dt: f64,
    ) -> Step<N, Self::Jacobian> {
        let (v, w) = (x[SPEED], x[YAW_RATE]);
        // Midpoint heading, then the same half turn again to the end.
        let half = small_turn(0.5 * w * dt);
        let (s, c) = turn_by(heading, half);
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
                v * c * dt,
                s * dt,
                v * c * dt * dt * 0.5,
                dt,
            ],
            heading: turn_by((s, c), half),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{MotionModel, tests::state};
    use approx::assert_relative_eq;

    #[test]
    fn a_full_turn_at_constant_rate_closes_the_circle() {
        // 1 m/s at 0.5 rad/s: radius 2 m; 4π s of small steps come back.
        let mut x = state::<7>(&[1.0, 0.5]);
        let start = x;
        let mut heading = x[3].sin_cos();
        let steps = 4000;
        let dt = 4.0 * std::f64::consts::PI / steps as f64;
        for _ in 0..steps {
            (x, heading) = MotionModel::ConstantTurnRate.step_with(&x, heading, dt, |n, _, h| (n, h));
        }
        assert_relative_eq!(x[0], start[0], epsilon = 1e-9);
        assert_relative_eq!(x[1], start[1], epsilon = 1e-9);
    }
}
