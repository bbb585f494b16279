//! Sums the kernels share, in an order that vectorises and rounds alike
//! wherever they are taken.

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
