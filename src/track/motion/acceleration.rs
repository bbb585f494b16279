//! Constant turn rate and constant longitudinal acceleration (CTRA).

use nalgebra::SVector;

use super::{JacobianSlot, Motion, PSI, SinCos, StateSlot, Step, X, Y, small_turn, turn_by};
use crate::track::state_kind::StateKind;

/// The speed's slot.
const SPEED: usize = super::FIRST_OWN;
/// The yaw rate's slot.
const YAW_RATE: usize = SPEED + 1;
/// The longitudinal acceleration's slot.
const ACCELERATION: usize = SPEED + 2;

/// The jerk noise density that drives the acceleration, m/s³/√Hz: a robot
/// that changes its acceleration by about 1 m/s² within a second.
const JERK_NOISE: f64 = 1.0;

/// CTRV with a speed that changes at a constant rate. Integrated along the
/// midpoint course at the mean speed `v + a·dt/2`: exact for straight
/// motion, O(dt³) for turns.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConstantAcceleration;

impl Motion for ConstantAcceleration {
    const STATES: &'static [StateSlot] = &[
        StateSlot {
            // The acceleration state carries the speed's changes: only a
            // small random walk of its own.
            noise: |c| 0.1 * c.acceleration_noise,
            ..StateSlot::SPEED
        },
        StateSlot::YAW_RATE,
        StateSlot {
            kind: StateKind::Acceleration,
            name: "acceleration",
            noise: |_| JERK_NOISE,
            prior_sigma: |_| 0.5,
        },
    ];
    const JACOBIAN: &'static [JacobianSlot] = &[
        (X, PSI),
        (X, SPEED),
        (X, YAW_RATE),
        (X, ACCELERATION),
        (Y, PSI),
        (Y, SPEED),
        (Y, YAW_RATE),
        (Y, ACCELERATION),
        (PSI, YAW_RATE),
        (SPEED, ACCELERATION),
    ];
    type Jacobian = [f64; 10];

    #[inline(always)]
    fn step<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        heading: SinCos,
        dt: f64,
    ) -> Step<N, Self::Jacobian> {
        let (v, w, a) = (x[SPEED], x[YAW_RATE], x[ACCELERATION]);
        let half = small_turn(0.5 * w * dt);
        let (s, c) = turn_by(heading, half);
        let mean_speed = v + 0.5 * a * dt;
        let half_dt2 = 0.5 * dt * dt;
        let mut state = *x;
        state[X] += mean_speed * c * dt;
        state[Y] += mean_speed * s * dt;
        state[PSI] = x[PSI] + w * dt;
        state[SPEED] = v + a * dt;
        Step {
            state,
            jacobian: [
                -mean_speed * s * dt,
                c * dt,
                -mean_speed * s * half_dt2,
                c * half_dt2,
                mean_speed * c * dt,
                s * dt,
                mean_speed * c * half_dt2,
                s * half_dt2,
                dt,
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
    fn a_straight_start_from_rest_covers_half_a_t_squared() {
        let mut x = state::<8>(&[0.0, 0.0, 0.4]);
        x[3] = 0.0;
        let start = x;
        let mut heading = (0.0, 1.0);
        for _ in 0..50 {
            (x, heading) =
                MotionModel::ConstantAcceleration.step_with(&x, heading, 0.04, |n, _, h| (n, h));
        }
        // 2 s at 0.4 m/s²: 0.8 m, and 0.8 m/s.
        assert_relative_eq!(x[0] - start[0], 0.8, epsilon = 1e-12);
        assert_relative_eq!(x[5], 0.8, epsilon = 1e-12);
    }
}
