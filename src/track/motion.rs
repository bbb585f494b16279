//! The tight filter's motion models: the mean step, its Jacobian, and the
//! covariance propagation through it.
//!
//! State layout: `[x, y, z, ψ, α, v, ω]`, and for [`MotionModel::Sideslip`]
//! an eighth entry β, the course minus the heading.

use nalgebra::{SMatrix, SVector};

pub(super) const PSI: usize = 3;
pub(super) const ALPHA: usize = 4;
pub(super) const SPEED: usize = 5;
pub(super) const YAW_RATE: usize = 6;
pub(super) const BETA: usize = 7;

/// The states a motion step changes (x, y, ψ) …
const MOVED: [usize; 3] = [0, 1, PSI];
/// … and those it changes them by (ψ, v, ω, β).
const DRIVERS: [usize; 4] = [PSI, SPEED, YAW_RATE, BETA];

/// A motion step's Jacobian: the identity plus `e[r][c]` at row
/// `MOVED[r]` (x, y, ψ), column `DRIVERS[c]` (ψ, v, ω, β). Row ψ only
/// ever has its ω entry.
pub(super) type MotionJacobian = [[f64; 4]; 3];

/// The motion model of [`TightEkf`](super::TightEkf).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MotionModel {
    /// The paper's model: straight line at constant speed, yaw rate fixed at
    /// zero (heading changes only through process noise).
    Straight,
    /// Constant turn rate and speed (CTRV): the yaw rate is a state.
    #[default]
    ConstantTurnRate,
    /// Velocity not tied to the heading (omnidirectional robots): the speed
    /// state is the forward and the yaw-rate state the lateral body-frame
    /// velocity, m/s; the heading follows its random walk (`heading_noise`),
    /// and the lateral velocity the acceleration noise.
    Holonomic,
    /// Constant turn rate and speed along a course that differs from the
    /// heading by a slowly wandering sideslip angle β, an eighth state
    /// (pushed trolleys, skidding, crabbing): course = ψ + β. The heading
    /// then follows the well-observed direction of travel, and the
    /// receivers' geometry only has to pin the nearly constant β, which it
    /// does over the whole run rather than epoch by epoch.
    Sideslip,
}

impl MotionModel {
    /// The number of states the model needs: 8 with sideslip, else 7.
    #[must_use]
    pub fn state_len(self) -> usize {
        if self == MotionModel::Sideslip { 8 } else { 7 }
    }
}

/// `(sin θ, cos θ)` for the small turns within a firing interval: Taylor
/// series below 0.1 rad (error below 3e-19, no library call), the library
/// functions above.
#[inline(always)]
pub(super) fn small_turn(theta: f64) -> (f64, f64) {
    let t2 = theta * theta;
    if theta.abs() < 1e-3 {
        // Error below θ⁵/120 < 1e-17.
        (
            theta * (1.0 - t2 * (1.0 / 6.0)),
            1.0 - t2 * (0.5 - t2 * (1.0 / 24.0)),
        )
    } else if theta.abs() < 0.1 {
        // Taylor to θ⁹ and θ¹⁰: error below θ¹¹/11! < 3e-19. Horner form
        // with the reciprocals of the factorial ratios (multiplications, not
        // divisions, which would dominate the filter's step).
        let sin = theta
            * (1.0
                - t2 * (1.0 / 6.0)
                    * (1.0
                        - t2 * (1.0 / 20.0)
                            * (1.0 - t2 * (1.0 / 42.0) * (1.0 - t2 * (1.0 / 72.0)))));
        let cos = 1.0
            - t2 * 0.5
                * (1.0
                    - t2 * (1.0 / 12.0)
                        * (1.0
                            - t2 * (1.0 / 30.0)
                                * (1.0 - t2 * (1.0 / 56.0) * (1.0 - t2 * (1.0 / 90.0)))));
        (sin, cos)
    } else {
        theta.sin_cos()
    }
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ` and of `θ`.
#[inline(always)]
pub(super) fn turn_by((s, c): (f64, f64), (st, ct): (f64, f64)) -> (f64, f64) {
    (s * ct + c * st, c * ct - s * st)
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ`.
#[inline(always)]
pub(super) fn rotate(sin_cos: (f64, f64), theta: f64) -> (f64, f64) {
    turn_by(sin_cos, small_turn(theta))
}

/// The mean step of `motion` by `dt` seconds from a state whose heading has
/// sine and cosine `(s0, c0)`: the new state, the step's Jacobian, and the
/// sine and cosine of the new heading (ψ itself not wrapped). Midpoint-course
/// integration: exact for straight motion, O(dt³) for turns.
#[inline(always)]
pub(super) fn step_mean<const N: usize>(
    x: &SVector<f64, N>,
    (s0, c0): (f64, f64),
    dt: f64,
    motion: MotionModel,
) -> (SVector<f64, N>, MotionJacobian, (f64, f64)) {
    let mut next = *x;
    if motion == MotionModel::Holonomic {
        // Body-frame velocity (forward, lateral) turned into the world.
        let (vf, vl) = (x[SPEED], x[YAW_RATE]);
        let (s, c) = (s0, c0);
        let e = [
            [-(vf * s + vl * c) * dt, c * dt, -s * dt, 0.0],
            [(vf * c - vl * s) * dt, s * dt, c * dt, 0.0],
            [0.0; 4],
        ];
        next[0] += (vf * c - vl * s) * dt;
        next[1] += (vf * s + vl * c) * dt;
        return (next, e, (s0, c0));
    }
    let v = x[SPEED];
    // The straight model has no turn, whatever the yaw-rate slot holds.
    let turns = motion != MotionModel::Straight;
    let w = if turns { x[YAW_RATE] } else { 0.0 };
    // Midpoint heading, then the same half turn again to the end.
    let half = small_turn(0.5 * w * dt);
    let heading_mid = turn_by((s0, c0), half);
    // The course: the heading, or the heading turned by the sideslip.
    let slips = N > BETA && motion == MotionModel::Sideslip;
    let (s, c) = if slips {
        turn_by(heading_mid, x[BETA].sin_cos())
    } else {
        heading_mid
    };
    let psi_from_yaw_rate = if turns { dt } else { 0.0 };
    let beta_column = if slips { 1.0 } else { 0.0 };
    let e = [
        [
            -v * s * dt,
            c * dt,
            -v * s * dt * psi_from_yaw_rate * 0.5,
            -v * s * dt * beta_column,
        ],
        [
            v * c * dt,
            s * dt,
            v * c * dt * psi_from_yaw_rate * 0.5,
            v * c * dt * beta_column,
        ],
        [0.0, 0.0, psi_from_yaw_rate, 0.0],
    ];
    next[0] += v * c * dt;
    next[1] += v * s * dt;
    // Not wrapped: the caller wraps ψ when it keeps the step.
    next[PSI] = x[PSI] + w * dt;
    (next, e, turn_by(heading_mid, half))
}

/// `row · (I + E)`: a measurement row taken at the stepped state, chained
/// back through the step's Jacobian.
#[inline(always)]
pub(super) fn chain_row<const N: usize>(row: &mut SVector<f64, N>, e: &MotionJacobian) {
    let moved = [row[0], row[1], row[PSI]];
    for (c, &driver) in DRIVERS.iter().enumerate().take(drivers::<N>()) {
        let mut gain = moved[0] * e[0][c] + moved[1] * e[1][c];
        if driver == YAW_RATE {
            gain += moved[2] * e[2][c];
        }
        row[driver] += gain;
    }
}

/// The drivers present in a state of `N` entries: β only with eight.
#[inline(always)]
const fn drivers<const N: usize>() -> usize {
    if N > BETA { 4 } else { 3 }
}

/// `P ← A P Aᵀ` for a motion Jacobian `A = I + E`.
///
/// Only rows and columns x, y, ψ change. With `M = A P`, whose rows x, y, ψ
/// are the rows of P combined by E, entry `(i, j)` of `M Aᵀ` is row j of M
/// at i when only j is in {x, y, ψ} (P is symmetric), and `M_i · A_j` when
/// both are. Each entry is computed once and written to both triangles, so
/// P stays exactly symmetric with no separate pass; about 130 flops instead
/// of two dense 7×7 products' 700.
#[inline(always)]
pub(super) fn propagate<const N: usize>(p: &mut SMatrix<f64, N, N>, e: &MotionJacobian) {
    let columns = &mut p.data.0;
    let zero = [0.0; N];
    let source = [
        columns[PSI],
        columns[SPEED],
        columns[YAW_RATE],
        columns.get(BETA).copied().unwrap_or(zero),
    ];
    let d = drivers::<N>();
    // Rows x, y, ψ of M = A P (columns of the symmetric P serve as rows).
    let mut m = [columns[0], columns[1], columns[PSI]];
    for i in 0..N {
        for (r, row) in m.iter_mut().take(2).enumerate() {
            let mut change = e[r][0] * source[0][i];
            for c in 1..d {
                change += e[r][c] * source[c][i];
            }
            row[i] += change;
        }
        m[2][i] += e[2][2] * source[2][i];
    }
    for (a, &i) in MOVED.iter().enumerate() {
        // Both in {x, y, ψ}: the lower triangle, mirrored.
        for (b, &j) in MOVED.iter().enumerate().take(a + 1) {
            let row = &m[a];
            let mut value = row[j];
            for c in 0..d {
                value += e[b][c] * row[DRIVERS[c]];
            }
            columns[j][i] = value;
            columns[i][j] = value;
        }
        // One index outside: row i of M, unchanged by Aᵀ there.
        for k in (0..N).filter(|k| !MOVED.contains(k)) {
            columns[k][i] = m[a][k];
            columns[i][k] = m[a][k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The Jacobian of `step_mean` against central differences, and
    /// `propagate` against the dense `A P Aᵀ`.
    fn check<const N: usize>(motion: MotionModel, x0: SVector<f64, N>) {
        let dt = 0.04;
        let step = |x: &SVector<f64, N>| step_mean(x, x[PSI].sin_cos(), dt, motion).0;
        let mut numeric = SMatrix::<f64, N, N>::zeros();
        for k in 0..N {
            let h = 1e-6;
            let (mut up, mut down) = (x0, x0);
            up[k] += h;
            down[k] -= h;
            numeric.set_column(k, &((step(&up) - step(&down)) / (2.0 * h)));
        }
        let (_, e, _) = step_mean(&x0, x0[PSI].sin_cos(), dt, motion);
        let mut a = SMatrix::<f64, N, N>::identity();
        for (r, &row) in MOVED.iter().enumerate() {
            for (c, &column) in DRIVERS.iter().enumerate().take(drivers::<N>()) {
                a[(row, column)] += e[r][c];
            }
        }
        assert_relative_eq!(a, numeric, epsilon = 1e-8);
        let l = SMatrix::<f64, N, N>::from_fn(|i, j| ((i * 3 + j * 5) % 7) as f64 * 0.1);
        let p0 = l * l.transpose() + SMatrix::<f64, N, N>::identity();
        let mut p = p0;
        propagate(&mut p, &e);
        assert_relative_eq!(p, a * p0 * a.transpose(), epsilon = 1e-12);
        assert_eq!(p, p.transpose());
        // A row through the step, chained, against the chain rule.
        let row = SVector::<f64, N>::from_fn(|i, _| 0.3 + i as f64 * 0.1);
        let mut chained = row;
        chain_row(&mut chained, &e);
        assert_relative_eq!(chained, (row.transpose() * a).transpose(), epsilon = 1e-12);
    }

    #[test]
    fn jacobians_and_propagation_match_their_definitions() {
        let x7 = SVector::<f64, 7>::from_column_slice(&[1.0, 2.0, 0.0, 0.7, 1.0, 0.8, 0.5]);
        check(MotionModel::ConstantTurnRate, x7);
        check(MotionModel::Holonomic, x7);
        let mut straight = x7;
        straight[YAW_RATE] = 0.0;
        check(MotionModel::Straight, straight);
        let x8 = SVector::<f64, 8>::from_column_slice(&[1.0, 2.0, 0.0, 0.7, 1.0, 0.8, 0.5, 0.2]);
        check(MotionModel::Sideslip, x8);
    }

    #[test]
    fn sideslip_moves_along_the_course() {
        let x = SVector::<f64, 8>::from_column_slice(&[0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 0.0, 0.2]);
        let (next, _, _) = step_mean(&x, x[PSI].sin_cos(), 1.0, MotionModel::Sideslip);
        assert_relative_eq!(next[0], 0.7f64.cos(), epsilon = 1e-15);
        assert_relative_eq!(next[1], 0.7f64.sin(), epsilon = 1e-15);
        assert_relative_eq!(next[PSI], 0.5);
    }
}
