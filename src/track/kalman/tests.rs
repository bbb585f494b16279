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
fn joseph_product(p: &Matrix5<f64>, h: &Vector5<f64>, r: f64, k: &Vector5<f64>) -> Matrix5<f64> {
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
            let outcome = scalar_update(&mut x, &mut p, &m, None, None, CovarianceUpdate::Joseph);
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
                scalar_update(&mut xs, &mut ps, &first(&x0, z1), Some(gate), None, form).unwrap();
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
