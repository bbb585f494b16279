use super::*;
use approx::assert_relative_eq;
use core::f64::consts::FRAC_PI_4;

fn test_filter() -> PaperEkf {
    let transmitters = [Transmitter::new(1, 0.0, 0.0, 2.8)];
    PaperEkf::new(
        PaperEkfConfig::default().with_firing_interval(0.06),
        &transmitters,
        Body::paper(),
    )
    .unwrap()
}

#[test]
fn range_rows_match_the_spec_test_vector() {
    // docs/maths.md §6.4: X = [1, 1, 0, π/4, 1, 0.5], T = (0, 0, 2.8).
    let ekf = test_filter();
    let x = Vector6::new(1.0, 1.0, 0.0, FRAC_PI_4, 1.0, 0.5);
    let (row, d) = ekf.range_row(&x, 0, 0);
    assert_relative_eq!(d, 2.991702441, epsilon = 1e-9);
    let expected = Vector6::new(
        0.325985382,
        0.133355253,
        -0.935921956,
        0.192630129,
        2.991702441,
        0.0,
    );
    assert_relative_eq!(row, expected, epsilon = 1e-9);
    let h: Vec<f64> = (1..4).map(|j| ekf.range_row(&x, 0, j).0[3]).collect();
    assert_relative_eq!(h[0], 0.170284301, epsilon = 1e-9);
    assert_relative_eq!(h[1], -0.170284301, epsilon = 1e-9);
    assert_relative_eq!(h[2], -0.192630129, epsilon = 1e-9);
    let d: Vec<f64> = (0..4).map(|j| ekf.range_row(&x, 0, j).1).collect();
    assert_relative_eq!(d[1], 3.384293354, epsilon = 1e-9);
    assert_relative_eq!(d[3], 2.991702441, epsilon = 1e-9);
}

#[test]
fn range_rows_match_finite_differences() {
    let ekf = test_filter();
    for x in &[
        Vector6::new(1.0, 1.0, 0.0, FRAC_PI_4, 1.0, 0.5),
        Vector6::new(3.2, -0.4, 0.3, -2.9, 1.004, 0.0),
        Vector6::new(-1.0, 2.5, 0.1, 1.7, 0.998, 1.2),
    ] {
        for j in 0..4 {
            let (row, _) = ekf.range_row(x, 0, j);
            for i in 0..6 {
                let step = 1e-6;
                let mut up = *x;
                let mut down = *x;
                up[i] += step;
                down[i] -= step;
                let numeric =
                    (ekf.range_row(&up, 0, j).1 - ekf.range_row(&down, 0, j).1) / (2.0 * step);
                assert_relative_eq!(row[i], numeric, epsilon = 1e-8);
            }
        }
    }
}

#[test]
fn process_jacobian_matches_finite_differences() {
    // Eq. 26 (corrected sign of A[1,4]) against central differences of f.
    let config = PaperEkfConfig::default().with_firing_interval(0.06);
    let f = |x: Vector6<f64>| {
        let mut s = FilterState {
            x,
            p: Matrix6::identity(),
            time: 0.0,
        };
        s.predict(0.06, &config);
        s.x
    };
    let x = Vector6::new(1.0, 2.0, 0.0, 0.7, 1.0, 0.8);
    let mut s = FilterState {
        x,
        p: Matrix6::zeros(),
        time: 0.0,
    };
    s.predict(0.06, &config);
    // With P = 0 the predicted covariance is Q; use P = I to read A·Aᵀ.
    let mut numeric = Matrix6::zeros();
    for i in 0..6 {
        let step = 1e-6;
        let (mut up, mut down) = (x, x);
        up[i] += step;
        down[i] -= step;
        numeric.set_column(i, &((f(up) - f(down)) / (2.0 * step)));
    }
    let mut with_identity = FilterState {
        x,
        p: Matrix6::identity(),
        time: 0.0,
    };
    with_identity.predict(0.06, &config);
    let q = s.p;
    assert_relative_eq!(
        with_identity.p - q,
        numeric * numeric.transpose(),
        epsilon = 1e-9
    );
}
