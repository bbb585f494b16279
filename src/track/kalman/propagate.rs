//! The covariance's prediction through a sparse motion Jacobian
//! `P' = (I + E) P (I + E)ᵀ`, in place.

use nalgebra::SMatrix;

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
