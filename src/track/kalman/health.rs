//! Whether a state and covariance are still sound: finite, variances
//! non-negative, and (now and then, fully) positive semidefinite.

use nalgebra::{SMatrix, SVector};

use super::sums::tree_sum;
use crate::error::{Error, Result};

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
