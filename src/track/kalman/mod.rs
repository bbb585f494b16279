//! The numerical kernels both filters share: the scalar Kalman update in
//! either covariance form, the in-place sparse propagation `A P Aᵀ`, and the
//! health check.

mod health;
mod propagate;
mod sums;

pub(crate) use health::{check_health, check_health_fully, positive_semidefinite};
pub(crate) use propagate::{RowGroups, propagate_sparse};
pub(crate) use sums::dot_arrays;

use nalgebra::{SMatrix, SVector};

use crate::error::{Error, Result};

/// Outcome of one scalar measurement update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum ScalarOutcome {
    /// Applied.
    Accepted(Innovation),
    /// Rejected by the χ² gate.
    Rejected(Innovation),
}

/// What a scalar update saw of its measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Innovation {
    /// Normalised innovation squared `ν²/S`.
    pub nis: f64,
    /// The innovation variance `S = H P Hᵀ + r` (before any Huber
    /// weight): with `nis`, the measurement's likelihood.
    pub variance: f64,
}

/// How a measurement update recomputes the covariance. A runtime choice:
/// it changes results only by rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum CovarianceUpdate {
    /// The Joseph form `(I − K H) P (I − K H)ᵀ + K R Kᵀ`, which is right for
    /// any gain: an error in K changes P only to second order (the standard
    /// form's error is first order). The filters update one row at a time,
    /// with the gain `K = κ b` (`b = P Hᵀ`, κ the computed `1/s`, `s = H P
    /// Hᵀ + R`), and for such a gain the form is exactly `P − γ b bᵀ` with
    /// `γ = 2κ − sκ² = κ (2 − sκ)`: evaluated so, it keeps that property
    /// (γ is one Newton step on 1/s, its error the square of κ's), and γ ≤
    /// 1/s for every κ, so a wrong gain can only remove less variance than
    /// the optimal one, never more. The cost is the standard form's.
    #[default]
    Joseph,
    /// The standard form `P − K H P` (here `P − κ b bᵀ`): first order in the
    /// gain's error.
    Standard,
}

/// The least noise variance a measurement counts with, relative to the
/// largest variance of the state it updates: see [`noise_floor`].
pub(crate) const MIN_NOISE_RATIO: f64 = 1e-10;

/// The least noise variance of a measurement fused into a state of
/// covariance `p`: [`MIN_NOISE_RATIO`] of its largest variance. Rounding
/// errs by about 10⁻¹⁶ of that largest variance, and measurements much
/// sharper than it (a tiny range σ, or the first ranges after a long gap,
/// several receivers along nearly one line of sight) would leave variances
/// below the rounding and P indefinite; at the floor P's spread stays
/// within about 10¹⁰. A running filter's ranges are far above it (6 mm
/// against a largest variance near 0.25: a floor of 5 µm σ).
pub(crate) fn noise_floor<const N: usize>(p: &SMatrix<f64, N, N>) -> f64 {
    let largest = (0..N).map(|k| p[(k, k)]).fold(0.0, f64::max);
    MIN_NOISE_RATIO * largest
}

/// The χ² quantile of `k` degrees of freedom that chance exceeds with the
/// upper-tail probability of the standard normal's `z` (3.09: once in a
/// thousand; 2.33: once in a hundred), by the Wilson–Hilferty
/// approximation: 3 % high at one degree of freedom, 1.4 % at four, less
/// beyond.
pub(crate) fn chi_square_quantile(k: usize, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k as f64);
    k as f64 * (1.0 - a + z * a.sqrt()).powi(3)
}

/// One scalar measurement for [`scalar_update`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct ScalarMeasurement<'a, const N: usize> {
    /// ∂h/∂x.
    pub row: Row<'a, N>,
    /// `z − h(x̂)`.
    pub innovation: f64,
    /// Noise variance `r`.
    pub variance: f64,
}

/// A measurement row ∂h/∂x, in the form that says which of its entries may
/// be non-zero: what [`scalar_update`] needs to read of P to form `P hᵀ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Row<'a, const N: usize> {
    /// Any entries (a range's row).
    Dense(&'a SVector<f64, N>),
    /// Only entry `k`, which is 1: the row reads state `k` directly (a
    /// virtual sensor, a compass).
    Unit(usize),
    /// Only entries `k < l`, of weights `hk` and `hl` (a rate sensor reads
    /// a rate and its bias or scale).
    Pair {
        k: usize,
        hk: f64,
        l: usize,
        hl: f64,
    },
}

impl<'a, const N: usize> Row<'a, N> {
    /// [`Row::Unit`] for `Some(k)`, else `row` as [`Row::Dense`].
    pub fn unit_or_dense(unit: Option<usize>, row: &'a SVector<f64, N>) -> Self {
        unit.map_or(Self::Dense(row), Self::Unit)
    }

    /// The row reading states `a` and `b` (distinct) with weights `ha` and
    /// `hb`, in either order.
    pub fn pair((a, ha): (usize, f64), (b, hb): (usize, f64)) -> Self {
        if a < b {
            Self::Pair {
                k: a,
                hk: ha,
                l: b,
                hl: hb,
            }
        } else {
            Self::Pair {
                k: b,
                hk: hb,
                l: a,
                hl: ha,
            }
        }
    }
}

/// One scalar Kalman update `z = h(x) + n`, `n ~ N(0, r)`, with measurement
/// row `row` (∂h/∂x, dense or sparse) and innovation `innovation = z −
/// h(x̂)`. Returns the innovation it saw, as a rejection if its NIS exceeds
/// `gate`. A sparse row gives its dense form's update bit for bit (it only
/// leaves out adding zeros).
/// With `huber = Some(k)`, an innovation beyond `k` of its standard
/// deviation is down-weighted by Huber's rule (see [`weigh`]).
/// Only one triangle is computed and then mirrored, so P stays exactly
/// symmetric. On `Err` nothing is changed.
#[inline(always)]
pub(crate) fn scalar_update<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    measurement: &ScalarMeasurement<N>,
    gate: Option<f64>,
    huber: Option<f64>,
    form: CovarianceUpdate,
) -> Result<ScalarOutcome> {
    let (b, hph) = project(&p.data.0, measurement.row)?;
    let weighed = weigh(measurement, hph, gate, huber, form)?;
    if let ScalarOutcome::Accepted(_) = weighed.outcome {
        for (xi, bi) in x.iter_mut().zip(&b) {
            *xi += bi * weighed.step;
        }
        downdate_lower(p, &b, weighed.gamma);
        mirror_lower(p);
    }
    Ok(weighed.outcome)
}

/// Two scalar updates in turn, as two calls of [`scalar_update`], the
/// second's measurement formed by `second` from the state the first left
/// (`None`: there is none), in one pass over P. After the first update
/// `P' = P − γ₁ b₁ b₁ᵀ`, so the second's `P' h₂ᵀ` is `b₂ − γ₁ (h₂·b₁) b₁`
/// with `b₂ = P h₂ᵀ`: both read P before either changes it, and P is
/// downdated by both and mirrored once. The same update up to rounding,
/// without the second reading back what the first just stored, one
/// entry at a time in the mirroring (a stall on every load).
///
/// Returns the first's outcome and the second's; a first one rejected
/// ends it there, with nothing changed, so the caller can retry it. On
/// `Err` nothing is changed.
// Index loops over fixed bounds: the form the vectoriser handles best here.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
pub(crate) fn scalar_update_two<'a, const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    first: &ScalarMeasurement<N>,
    second: impl FnOnce(&SVector<f64, N>) -> Option<ScalarMeasurement<'a, N>>,
    gate: Option<f64>,
    form: CovarianceUpdate,
) -> Result<(ScalarOutcome, Option<ScalarOutcome>)> {
    let (b1, hph1) = project(&p.data.0, first.row)?;
    let one = weigh(first, hph1, gate, None, form)?;
    if let ScalarOutcome::Rejected(_) = one.outcome {
        return Ok((one.outcome, None));
    }
    let mut x1 = *x;
    for (xi, bi) in x1.iter_mut().zip(&b1) {
        *xi += bi * one.step;
    }
    let only_the_first = |x: &mut SVector<f64, N>, p: &mut SMatrix<f64, N, N>| {
        *x = x1;
        downdate_lower(p, &b1, one.gamma);
        mirror_lower(p);
    };
    let Some(measurement) = second(&x1) else {
        only_the_first(x, p);
        return Ok((one.outcome, None));
    };
    let (mut b2, _) = project(&p.data.0, measurement.row)?;
    let scale = one.gamma * row_dot(measurement.row, &b1);
    for i in 0..N {
        b2[i] -= b1[i] * scale;
    }
    let two = weigh(
        &measurement,
        row_dot(measurement.row, &b2),
        gate,
        None,
        form,
    )?;
    if let ScalarOutcome::Rejected(_) = two.outcome {
        only_the_first(x, p);
        return Ok((one.outcome, Some(two.outcome)));
    }
    for (xi, (x1i, bi)) in x.iter_mut().zip(x1.iter().zip(&b2)) {
        *xi = x1i + bi * two.step;
    }
    let columns = &mut p.data.0;
    for (j, column) in columns.iter_mut().enumerate() {
        let (scale1, scale2) = (b1[j] * one.gamma, b2[j] * two.gamma);
        for i in j..N {
            column[i] = (column[i] - b1[i] * scale1) - b2[i] * scale2;
        }
    }
    mirror_lower(p);
    Ok((one.outcome, Some(two.outcome)))
}

/// `P hᵀ` and `h P hᵀ` for a row in any form: a sum of the columns of P.
/// A row that reads one state directly (as the virtual sensors do) just
/// picks that column, and one of two states sums two.
// Index loops over fixed bounds: the form the vectoriser handles best here.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn project<const N: usize>(columns: &[[f64; N]; N], row: Row<N>) -> Result<([f64; N], f64)> {
    // Plain column-major arrays (nalgebra's storage) with constant loop
    // bounds, so the compiler unrolls and vectorises these loops over rows.
    match row {
        Row::Unit(k) if k < N => Ok((columns[k], columns[k][k])),
        Row::Pair { k, hk, l, hl } if k < l && l < N => {
            let mut b = [0.0; N];
            for (i, bi) in b.iter_mut().enumerate() {
                *bi = columns[k][i] * hk + columns[l][i] * hl;
            }
            Ok((b, row_dot(row, &b)))
        }
        Row::Dense(row) => {
            let h = &row.data.0[0];
            // Two interleaved partial sums halve the chain of dependent additions.
            let mut parts = [[0.0; N]; 2];
            for (j, (column, &weight)) in columns.iter().zip(h).enumerate() {
                // Large states (pair biases) have sparse rows.
                if N > 16 && weight == 0.0 {
                    continue;
                }
                let part = &mut parts[j % 2];
                for i in 0..N {
                    part[i] += column[i] * weight;
                }
            }
            let mut b = parts[0];
            for i in 0..N {
                b[i] += parts[1][i];
            }
            Ok((b, dot_arrays(h, &b)))
        }
        // A sparse row naming a state the filter does not have.
        Row::Unit(_) | Row::Pair { .. } => Err(Error::CovarianceNotPositive),
    }
}

/// `h · v` for a row in any form (checked by [`project`] first).
#[inline(always)]
fn row_dot<const N: usize>(row: Row<N>, v: &[f64; N]) -> f64 {
    match row {
        Row::Unit(k) => v[k],
        Row::Pair { k, hk, l, hl } => hk * v[k] + hl * v[l],
        Row::Dense(row) => dot_arrays(&row.data.0[0], v),
    }
}

/// What a scalar update does with a measurement, before it changes
/// anything: accepted, the state moves by `step · b` and P by `−γ b bᵀ`.
struct Weighed {
    outcome: ScalarOutcome,
    step: f64,
    gamma: f64,
}

/// Gates and weighs `measurement` of projected variance `hph = h P hᵀ`.
#[inline(always)]
fn weigh<const N: usize>(
    measurement: &ScalarMeasurement<N>,
    hph: f64,
    gate: Option<f64>,
    huber: Option<f64>,
    form: CovarianceUpdate,
) -> Result<Weighed> {
    let (innovation, r) = (measurement.innovation, measurement.variance);
    let s = hph + r;
    if !(s.is_finite() && s > 0.0 && innovation.is_finite()) {
        return Err(Error::CovarianceNotPositive);
    }
    let mut inv_s = 1.0 / s;
    let nis = innovation * innovation * inv_s;
    let seen = Innovation { nis, variance: s };
    if let Some(threshold) = gate
        && nis > threshold
    {
        return Ok(Weighed {
            outcome: ScalarOutcome::Rejected(seen),
            step: 0.0,
            gamma: 0.0,
        });
    }
    let mut s = s;
    if let Some(k) = huber.filter(|k| nis > k * k) {
        // Huber's weight k/|e| on a large normalised innovation e: the range
        // counts as if its noise variance were r·|e|/k, so one that is off by
        // more than the noise (multipath inside the gate) pulls linearly in
        // |e|, not quadratically.
        s += r * (nis.sqrt() / k - 1.0);
        inv_s = 1.0 / s;
    }
    // The covariance form (see [`CovarianceUpdate`]): `P − γ b bᵀ` with
    // `γ = κ` (standard) or `κ (2 − sκ)` (Joseph), κ the computed 1/s.
    let gamma = match form {
        CovarianceUpdate::Standard => inv_s,
        CovarianceUpdate::Joseph => inv_s * (2.0 - s * inv_s),
    };
    Ok(Weighed {
        outcome: ScalarOutcome::Accepted(seen),
        step: innovation * inv_s,
        gamma,
    })
}

/// The covariance change `P − γ b bᵀ` of one scalar update with
/// `b = P hᵀ` (γ from [`weigh`]), on the lower triangle only (entry i ≥ j
/// of column j): half the work, and [`mirror_lower`] then makes P exactly
/// symmetric.
// Compiled on its own, not into each caller: inlined into the scored
// firing (the motion mix scores every one), the triangle's loops were left
// scalar, a downdate costing 54 % more instructions than in the unscored
// one. Apart, by callgrind, the mixed firing takes 13 % fewer instructions
// in all, the unmixed 3.6 % and the paper EKF 2.7 % fewer, a gyro reading
// 1.6 % more; the price is one call a range.
#[inline(never)]
fn downdate_lower<const N: usize>(p: &mut SMatrix<f64, N, N>, b: &[f64; N], gamma: f64) {
    let columns = &mut p.data.0;
    for (j, column) in columns.iter_mut().enumerate() {
        let scale = b[j] * gamma;
        for (pij, bi) in column[j..].iter_mut().zip(&b[j..]) {
            *pij -= bi * scale;
        }
    }
}

/// Copies the lower triangle of `p` onto the upper.
// Mirrored access needs both indices; an iterator would hide the symmetry.
#[allow(clippy::needless_range_loop)]
pub(crate) fn mirror_lower<const N: usize>(p: &mut SMatrix<f64, N, N>) {
    let columns = &mut p.data.0;
    for j in 0..N {
        for i in j + 1..N {
            columns[i][j] = columns[j][i];
        }
    }
}

#[cfg(test)]
mod tests;
