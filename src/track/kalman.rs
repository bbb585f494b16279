//! The numerical kernels both filters share: the scalar Kalman update in
//! either covariance form, the in-place sparse propagation `A P Aᵀ`, and the
//! health check.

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

/// `a · b`, summed as a balanced tree: a shorter dependency chain than a
/// running sum, which matters on the filters' critical path.
#[inline(always)]
pub(crate) fn dot_arrays<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    let mut terms = [0.0; N];
    for ((t, x), y) in terms.iter_mut().zip(a).zip(b) {
        *t = x * y;
    }
    tree_sum(terms)
}

/// Sum of `terms` by pairwise halving (a balanced tree of additions); the
/// loops have constant bounds and unroll completely.
#[inline(always)]
pub(crate) fn tree_sum<const N: usize>(mut terms: [f64; N]) -> f64 {
    let mut n = N;
    while n > 1 {
        let half = n.div_ceil(2);
        for i in 0..n / 2 {
            terms[i] += terms[i + half];
        }
        n = half;
    }
    if N == 0 { 0.0 } else { terms[0] }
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

/// Errors unless the state and covariance are finite and the covariance
/// diagonal is non-negative: the failures that matter (NaN, blow-up, a
/// variance driven below zero) show there first. A zero is allowed: a state
/// held fixed by the model, such as the straight model's yaw rate. The
/// full condition is [`positive_semidefinite`], at O(N³). Only the lower
/// triangle is read: the filters keep P exactly symmetric.
pub(crate) fn check_health<const N: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
) -> Result<()> {
    // A sum is finite only if every term is (an infinity or NaN anywhere,
    // or an overflow, makes it infinite or NaN). Summed column-wise into one
    // vector, then as a tree: independent additions that vectorise, not one
    // long chain.
    let columns = &p.data.0;
    let mut sums = x.data.0[0];
    for (j, column) in columns.iter().enumerate() {
        for (sum, v) in sums[j..].iter_mut().zip(&column[j..]) {
            *sum += v;
        }
    }
    let finite = tree_sum(sums).is_finite();
    let diagonal_ok = columns.iter().enumerate().all(|(i, c)| c[i] >= 0.0);
    if finite && diagonal_ok {
        Ok(())
    } else {
        Err(Error::CovarianceNotPositive)
    }
}

/// [`check_health`] and the full [`positive_semidefinite`] test: for a
/// small state (the paper EKF's six) at every step.
pub(crate) fn check_health_fully<const N: usize>(
    x: &SVector<f64, N>,
    p: &SMatrix<f64, N, N>,
) -> Result<()> {
    check_health(x, p)?;
    if positive_semidefinite(p) {
        Ok(())
    } else {
        Err(Error::CovarianceNotPositive)
    }
}

/// Tolerance of [`positive_semidefinite`], relative to the largest variance.
pub(crate) const PSD_TOLERANCE: f64 = 1e-9;

/// Whether `p` is positive semi-definite to within rounding (its
/// eigenvalues no lower than `−PSD_TOLERANCE` of its largest variance): the
/// full condition that [`check_health`]'s diagonal test only samples. By
/// Sylvester's criterion that holds exactly when `p + tolerance·I` is
/// positive definite, which an LDLᵀ factorisation (on a copy, N³/6
/// multiply-adds) shows by meeting only positive pivots. Only the lower
/// triangle is read: the filters keep P exactly symmetric.
// Elimination reads and writes two columns by index.
#[allow(clippy::needless_range_loop)]
pub(crate) fn positive_semidefinite<const N: usize>(p: &SMatrix<f64, N, N>) -> bool {
    // Column-major: a[j][i] is entry (i, j); the lower triangle, i ≥ j, is
    // the factorisation's.
    let mut a = p.data.0;
    let largest = (0..N).map(|k| a[k][k]).fold(0.0, f64::max);
    if !largest.is_finite() {
        return false;
    }
    // A zero matrix is semi-definite; the floor keeps its pivots positive.
    let tolerance = (PSD_TOLERANCE * largest).max(f64::MIN_POSITIVE);
    for k in 0..N {
        a[k][k] += tolerance;
    }
    for k in 0..N {
        let pivot = a[k][k];
        // NaN fails here too.
        if pivot.is_nan() || pivot <= 0.0 {
            return false;
        }
        let inverse = 1.0 / pivot;
        let column = a[k];
        for j in k + 1..N {
            let l = column[j] * inverse;
            // The whole column, a constant bound that vectorises: entries
            // above the diagonal take garbage and are never read.
            for (aji, aki) in a[j].iter_mut().zip(&column) {
                *aji -= l * aki;
            }
        }
    }
    true
}

/// The most rows a sparse Jacobian of [`propagate_sparse`] may change.
const MAX_CHANGED_ROWS: usize = 4;
/// The most entries a sparse Jacobian may have.
const MAX_ENTRIES: usize = 16;

/// The row structure of a sparse Jacobian `I + E` (entries at `(row,
/// column)` slots, grouped by row), worked out once, at compile time for
/// the motion models, so [`propagate_sparse`]'s loops fold to fixed indices.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowGroups {
    /// The rows E changes, in order.
    rows: [usize; MAX_CHANGED_ROWS],
    /// How many.
    count: usize,
    /// Each entry's group (its row's index in `rows`).
    group_of: [usize; MAX_ENTRIES],
    /// Bit k set when row k changes.
    changed: u64,
}

impl RowGroups {
    /// The structure of `slots`.
    ///
    /// # Panics
    /// If the slots are not grouped by row, change more than four rows,
    /// number more than sixteen, or name a row past 63 (at compile time for
    /// a constant).
    pub(crate) const fn of(slots: &[(usize, usize)]) -> Self {
        let mut groups = Self {
            rows: [0; MAX_CHANGED_ROWS],
            count: 0,
            group_of: [0; MAX_ENTRIES],
            changed: 0,
        };
        assert!(slots.len() <= MAX_ENTRIES, "too many Jacobian entries");
        let mut k = 0;
        while k < slots.len() {
            let row = slots[k].0;
            if groups.count == 0 || groups.rows[groups.count - 1] != row {
                assert!(groups.count < MAX_CHANGED_ROWS, "too many changed rows");
                assert!(
                    row < 64 && groups.changed & (1 << row) == 0,
                    "rows not grouped"
                );
                groups.rows[groups.count] = row;
                groups.changed |= 1 << row;
                groups.count += 1;
            }
            groups.group_of[k] = groups.count - 1;
            k += 1;
        }
        groups
    }
}

/// `P ← A P Aᵀ` for `A = I + E`, with `E` given by its few non-zero
/// entries: at `slots` (`(row, column)`, grouped by row as `groups`
/// describes), of `values`. The motion models' Jacobians are the identity
/// plus a handful of entries, so this costs O(n·|E|) instead of the O(n³)
/// of two dense products, and works in place.
///
/// Only the rows and columns in E's row set R change. With `M = A P`, whose
/// rows in R are rows of P combined by E (columns of the symmetric P serve
/// as rows, so the sums run over contiguous memory), entry `(r, k)` of
/// `M Aᵀ` is `M[r][k]` when only r is in R, and `M[r][s] + Σ E[s][c] M[r][c]`
/// when both are. Each entry is computed once and written to both
/// triangles, so P stays exactly symmetric with no separate pass.
#[inline(always)]
pub(crate) fn propagate_sparse<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    slots: &[(usize, usize)],
    values: &[f64],
    groups: &RowGroups,
) {
    let columns = &mut p.data.0;
    let rows = &groups.rows[..groups.count];
    // The rows of M = A P in R, from the original P.
    let mut m = [[0.0; N]; MAX_CHANGED_ROWS];
    for (row, &r) in m.iter_mut().zip(rows) {
        *row = columns[r];
    }
    for ((&(_, c), &v), &a) in slots.iter().zip(values).zip(&groups.group_of) {
        for (mi, pi) in m[a].iter_mut().zip(&columns[c]) {
            *mi += v * pi;
        }
    }
    for (a, &r) in rows.iter().enumerate() {
        let row = &m[a];
        // Both in R: the lower triangle, mirrored.
        for (b, &s) in rows.iter().enumerate().take(a + 1) {
            let mut value = row[s];
            for ((&(_, c), &v), &group) in slots.iter().zip(values).zip(&groups.group_of) {
                if group == b {
                    value += v * row[c];
                }
            }
            columns[s][r] = value;
            columns[r][s] = value;
        }
        // One index outside R: row r of M, unchanged by Aᵀ there.
        for k in (0..N).filter(|&k| k >= 64 || groups.changed & (1 << k) == 0) {
            columns[k][r] = row[k];
            columns[r][k] = row[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix5, Vector5};

    /// A well-spread covariance and a measurement row.
    fn example() -> (Matrix5<f64>, Vector5<f64>, f64) {
        let a = Matrix5::from_fn(|i, j| {
            ((i * 7 + j * 3) % 5) as f64 * 0.1 + if i == j { 0.5 } else { 0.0 }
        });
        (
            a * a.transpose(),
            Vector5::new(0.3, -1.2, 0.7, 0.05, 2.0),
            0.04,
        )
    }

    /// The LDLᵀ test agrees with the eigenvalues: full rank, rank one
    /// less, a zero row and column, and one eigenvalue pushed below zero
    /// by a little more, and a little less, than the tolerance.
    #[test]
    fn semi_definite_test_matches_the_eigenvalues() {
        let (p, h, _) = example();
        assert!(positive_semidefinite(&p));
        let rank_deficient = p - (p * h) * (p * h).transpose() / h.dot(&(p * h));
        assert!(positive_semidefinite(&rank_deficient));
        let mut held = p;
        held.row_mut(2).fill(0.0);
        held.column_mut(2).fill(0.0);
        assert!(positive_semidefinite(&held));
        let eigen = p.symmetric_eigen();
        let (k, smallest) = eigen.eigenvalues.argmin();
        let largest = eigen.eigenvalues.max();
        let v = eigen.eigenvectors.column(k).into_owned();
        for (below, expected) in [(1e-7, false), (1e-11, true)] {
            let shifted = p - v * v.transpose() * (smallest + below * largest);
            let shifted = (shifted + shifted.transpose()) * 0.5;
            assert_eq!(positive_semidefinite(&shifted), expected, "{below}");
        }
        let mut nan = p;
        nan[(3, 3)] = f64::NAN;
        assert!(!positive_semidefinite(&nan));
    }

    /// `(I − K h) P (I − K h)ᵀ + K r Kᵀ` as matrix products.
    fn joseph_product(
        p: &Matrix5<f64>,
        h: &Vector5<f64>,
        r: f64,
        k: &Vector5<f64>,
    ) -> Matrix5<f64> {
        let a = Matrix5::identity() - k * h.transpose();
        a * p * a.transpose() + k * k.transpose() * r
    }

    fn max_difference(a: &Matrix5<f64>, b: &Matrix5<f64>) -> f64 {
        (a - b).abs().max()
    }

    #[test]
    fn joseph_downdate_is_the_joseph_product_for_any_gain_along_b() {
        let (p, h, r) = example();
        let b = p * h;
        let s = h.dot(&b) + r;
        let optimal = p - b * b.transpose() / s;
        // The computed 1/s, and gains 20 % too small and too large.
        for kappa in [1.0 / s, 0.8 / s, 1.2 / s] {
            let mut q = p;
            downdate_lower(&mut q, &b.data.0[0], kappa * (2.0 - s * kappa));
            mirror_lower(&mut q);
            let expected = joseph_product(&p, &h, r, &(b * kappa));
            assert!(max_difference(&q, &expected) < 1e-12, "κ s = {}", kappa * s);
            // A wrong gain removes less variance than the optimal one: the
            // difference from the optimal update is positive semi-definite.
            let excess = (q - optimal).symmetric_eigenvalues();
            assert!(excess.min() > -1e-12, "{excess}");
        }
        // The standard form with a wrong gain over-corrects, to first order.
        let mut q = p;
        downdate_lower(&mut q, &b.data.0[0], 1.2 / s);
        mirror_lower(&mut q);
        assert!((q - optimal).symmetric_eigenvalues().min() < -1e-3);
    }

    /// A row's support is a shortcut only: the same update, bit for bit,
    /// as the dense row's.
    #[test]
    fn sparse_supports_update_as_the_dense_row() {
        let (p0, _, r) = example();
        let x0 = Vector5::new(1.0, 2.0, 3.0, 4.0, 5.0);
        let unit = Vector5::new(0.0, 0.0, 1.0, 0.0, 0.0);
        let pair = Vector5::new(0.0, 1.3, 0.0, -0.7, 0.0);
        let sparse = [(unit, Row::Unit(2)), (pair, Row::pair((3, -0.7), (1, 1.3)))];
        for (dense, row) in sparse {
            let update = |row| {
                let (mut x, mut p) = (x0, p0);
                let m = ScalarMeasurement {
                    row,
                    innovation: 0.1,
                    variance: r,
                };
                let outcome =
                    scalar_update(&mut x, &mut p, &m, None, None, CovarianceUpdate::Joseph);
                (outcome.unwrap(), x, p)
            };
            assert_eq!(update(row), update(Row::Dense(&dense)), "{row:?}");
        }
        let (mut x, mut p) = (x0, p0);
        let outside = ScalarMeasurement {
            row: Row::<5>::Unit(5),
            innovation: 0.1,
            variance: r,
        };
        let refused = scalar_update(
            &mut x,
            &mut p,
            &outside,
            None,
            None,
            CovarianceUpdate::Joseph,
        );
        assert!(refused.is_err() && x == x0 && p == p0);
    }

    #[test]
    fn scalar_update_matches_the_kalman_equations() {
        let (p0, h, r) = example();
        let x0 = Vector5::new(1.0, 2.0, 3.0, 4.0, 5.0);
        let innovation = 0.1;
        let b = p0 * h;
        let s = h.dot(&b) + r;
        for form in [CovarianceUpdate::Joseph, CovarianceUpdate::Standard] {
            let (mut x, mut p) = (x0, p0);
            let m = ScalarMeasurement {
                row: Row::Dense(&h),
                innovation,
                variance: r,
            };
            let outcome = scalar_update(&mut x, &mut p, &m, None, None, form).unwrap();
            let ScalarOutcome::Accepted(seen) = outcome else {
                panic!("no gate, yet {outcome:?}")
            };
            assert!((seen.nis - innovation * innovation / s).abs() < 1e-15);
            assert!((seen.variance - s).abs() < 1e-15);
            assert!((x - (x0 + b * (innovation / s))).abs().max() < 1e-12);
            assert!(max_difference(&p, &(p0 - b * b.transpose() / s)) < 1e-12);
            assert_eq!(p, p.transpose(), "exactly symmetric");
        }
    }

    /// Two updates in one pass are the two in turn, up to rounding, in
    /// every case: both taken, the second refused, the first refused
    /// (nothing changed), the second absent; the second's measurement is
    /// formed at the state the first left, as in turn.
    #[test]
    fn two_updates_in_one_pass_are_the_two_in_turn() {
        let (p0, _, r) = example();
        let x0 = Vector5::new(1.0, 2.0, 3.0, 4.0, 5.0);
        let first = |x: &Vector5<f64>, z: f64| ScalarMeasurement {
            row: Row::pair((1, 1.0 + x[4]), (4, x[1])),
            innovation: z - (1.0 + x[4]) * x[1],
            variance: r,
        };
        let second = |x: &Vector5<f64>, z: f64| ScalarMeasurement {
            row: Row::Unit(2),
            innovation: z - x[2],
            variance: r,
        };
        // (speed reading, second reading or none, gate): both fit; the
        // second off by far; the first off by far; no second.
        let cases = [
            (2.1, Some(3.05), 9.0),
            (2.1, Some(40.0), 9.0),
            (60.0, Some(3.05), 9.0),
            (2.1, None, 9.0),
        ];
        for form in [CovarianceUpdate::Joseph, CovarianceUpdate::Standard] {
            for (z1, z2, gate) in cases {
                let (mut x, mut p) = (x0, p0);
                let (one, two) = scalar_update_two(
                    &mut x,
                    &mut p,
                    &first(&x0, z1),
                    |x| z2.map(|z| second(x, z)),
                    Some(gate),
                    form,
                )
                .unwrap();
                let (mut xs, mut ps) = (x0, p0);
                let one_in_turn =
                    scalar_update(&mut xs, &mut ps, &first(&x0, z1), Some(gate), None, form)
                        .unwrap();
                assert_eq!(one, one_in_turn);
                let two_in_turn = match (one, z2) {
                    (ScalarOutcome::Accepted(_), Some(z)) => {
                        let m = second(&xs, z);
                        Some(scalar_update(&mut xs, &mut ps, &m, Some(gate), None, form).unwrap())
                    }
                    _ => None,
                };
                match (two, two_in_turn) {
                    (Some(ScalarOutcome::Accepted(a)), Some(ScalarOutcome::Accepted(b)))
                    | (Some(ScalarOutcome::Rejected(a)), Some(ScalarOutcome::Rejected(b))) => {
                        assert!((a.nis - b.nis).abs() < 1e-12 * b.nis.max(1.0));
                        assert!((a.variance - b.variance).abs() < 1e-12);
                    }
                    (None, None) => {}
                    other => panic!("{z1} {z2:?}: {other:?}"),
                }
                assert!((x - xs).abs().max() < 1e-12, "{z1} {z2:?}");
                assert!(max_difference(&p, &ps) < 1e-12, "{z1} {z2:?}");
                assert_eq!(p, p.transpose(), "exactly symmetric");
                if matches!(one, ScalarOutcome::Rejected(_)) {
                    assert_eq!((x, p), (x0, p0), "a refused first changes nothing");
                }
            }
        }
    }
}
