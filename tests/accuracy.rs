//! Statistical accuracy under Gaussian range noise, with fixed seeds.
//!
//! Each test states its tolerance and why it is wide enough for sampling
//! error yet narrow enough to catch a real defect.

use nalgebra::{Matrix3, Point3, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use usat::geometry::{paper_layout_flat, paper_layout_sloped};
use usat::solver::cramer_rao_covariance;
use usat::{Geometric, LeastSquares, PositionSolver, Transmitter};

const SIGMA: f64 = 0.006;

/// Errors of `count` fixes of `truth` with N(0, SIGMA²) range noise.
fn fix_errors(
    solver: &dyn PositionSolver,
    layout: &[Transmitter],
    truth: &Point3<f64>,
    count: usize,
    seed: u64,
) -> Vec<Vector3<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let noise = Normal::new(0.0, SIGMA).unwrap();
    let exact: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
    (0..count)
        .map(|_| {
            let d: Vec<f64> = exact.iter().map(|e| e + noise.sample(&mut rng)).collect();
            solver.solve(layout, &d).unwrap().position - truth
        })
        .collect()
}

fn empirical_covariance(errors: &[Vector3<f64>]) -> Matrix3<f64> {
    let n = errors.len() as f64;
    let mean = errors.iter().sum::<Vector3<f64>>() / n;
    errors
        .iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix3<f64>>()
        / (n - 1.0)
}

#[test]
fn least_squares_covariance_matches_empirical_scatter() {
    // 20,000 fixes: the relative standard error of a sample variance is
    // sqrt(2/n) = 1 %, so a 5 % band on each variance is a 5σ test; the
    // correlation terms are compared on the correlation scale, ±0.05.
    let layout = paper_layout_sloped();
    for (seed, truth) in [
        (11, Point3::new(1.0, 1.0, 0.0)),
        (12, Point3::new(3.7, 2.2, 0.6)),
    ] {
        let errors = fix_errors(&LeastSquares::default(), &layout, &truth, 20_000, seed);
        let empirical = empirical_covariance(&errors);
        let d: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        let predicted = LeastSquares::default()
            .solve(&layout, &d)
            .unwrap()
            .covariance
            .unwrap();
        for i in 0..3 {
            let ratio = empirical[(i, i)] / predicted[(i, i)];
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "axis {i} at {truth}: variance ratio {ratio}"
            );
            for j in 0..i {
                let scale = (predicted[(i, i)] * predicted[(j, j)]).sqrt();
                let gap = (empirical[(i, j)] - predicted[(i, j)]) / scale;
                assert!(
                    gap.abs() < 0.05,
                    "({i},{j}) at {truth}: correlation gap {gap}"
                );
            }
        }
    }
}

#[test]
fn least_squares_rms_is_within_five_percent_of_cramer_rao() {
    // The acceptance figure, checked on both default layouts.
    for layout in [paper_layout_sloped(), paper_layout_flat()] {
        let truth = Point3::new(1.0, 1.0, 0.0);
        let errors = fix_errors(&LeastSquares::default(), &layout, &truth, 10_000, 3);
        let rms =
            (errors.iter().map(|e| e.norm_squared()).sum::<f64>() / errors.len() as f64).sqrt();
        let bound = cramer_rao_covariance(&layout, &truth, SIGMA)
            .unwrap()
            .trace()
            .sqrt();
        let ratio = rms / bound;
        assert!(
            (ratio - 1.0).abs() < 0.05,
            "RMS {rms} vs bound {bound}: ratio {ratio}"
        );
    }
}

#[test]
fn geometric_is_unbiased_and_near_the_bound() {
    // The geometric mean of triples is not efficient, but stays within 20 %
    // of the bound here (measured ≈ 1.1×) and has no bias beyond 3 standard
    // errors of the mean.
    let layout = paper_layout_flat();
    let truth = Point3::new(2.0, 3.0, 0.2);
    let errors = fix_errors(&Geometric::default(), &layout, &truth, 10_000, 5);
    let n = errors.len() as f64;
    let rms = (errors.iter().map(|e| e.norm_squared()).sum::<f64>() / n).sqrt();
    let bound = cramer_rao_covariance(&layout, &truth, SIGMA)
        .unwrap()
        .trace()
        .sqrt();
    assert!(rms / bound < 1.2, "ratio {}", rms / bound);
    assert!(
        rms / bound >= 0.97,
        "below the bound is impossible: {}",
        rms / bound
    );
    let mean = errors.iter().sum::<Vector3<f64>>() / n;
    assert!(mean.norm() < 3.0 * rms / n.sqrt(), "bias {mean}");
}
