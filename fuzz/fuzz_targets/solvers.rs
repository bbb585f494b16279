//! The three solvers over arbitrary layouts and ranges: `Ok` or `Err`,
//! never a panic; an `Ok` fix is finite, its covariance sound; from exact
//! ranges, an `Ok` fix fits them.
#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use usat::nalgebra::{DMatrix, Point3};
use usat::solver::Side;
use usat::{Geometric, InverseMatrix, LeastSquares, PositionSolver, Transmitter};
use usat_fuzz::{assert_finite, assert_sound, decade, number};

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});

fn run(u: &mut Unstructured) -> arbitrary::Result<()> {
    let n = u.int_in_range(3..=8)?;
    let mut layout = Vec::with_capacity(n);
    for id in 0..n {
        let (x, y, z) = (
            number(u, -10.0, 10.0)?,
            number(u, -10.0, 10.0)?,
            number(u, -3.0, 5.0)?,
        );
        layout.push(Transmitter::new(id as u32, x, y, z));
    }
    if u.ratio(1, 8)? {
        let (a, b) = (u.choose_index(n)?, u.choose_index(n)?);
        layout[b].position = layout[a].position;
    }
    let truth = Point3::new(
        number(u, -10.0, 10.0)?,
        number(u, -10.0, 10.0)?,
        number(u, -3.0, 5.0)?,
    );
    let exact = u.arbitrary::<bool>()?;
    let ranges: Vec<f64> = if exact {
        layout.iter().map(|t| (t.position - truth).norm()).collect()
    } else {
        (0..n)
            .map(|_| number(u, 0.0, 20.0))
            .collect::<arbitrary::Result<_>>()?
    };
    let sigma = decade(u, -12, 0)?;
    let side = if u.arbitrary::<bool>()? {
        Side::Above
    } else {
        Side::Below
    };
    let known_height = if u.ratio(1, 4)? { Some(truth.z) } else { None };
    let least_squares = LeastSquares {
        range_sigma: sigma,
        side,
        known_height,
        ..LeastSquares::default()
    };
    let geometric = Geometric {
        range_sigma: sigma,
        side,
        ..Geometric::default()
    };
    let inverse = InverseMatrix::default();
    // What an `Ok` fix from exact ranges may miss a range by: the solver's
    // residual gate (an RMS in σ) on the worst of n ranges; the inverse
    // matrix has none, and must be exact but for rounding.
    let longest = ranges.iter().copied().fold(0.0, f64::max);
    let worst_of = |gate: f64| (n as f64).sqrt() * gate * sigma.max(1e-12 * longest);
    let solvers: [(&dyn PositionSolver, &str, f64); 3] = [
        (
            &least_squares,
            "least squares",
            worst_of(least_squares.residual_gate),
        ),
        (&geometric, "geometric", worst_of(geometric.residual_gate)),
        (&inverse, "inverse matrix", 0.0),
    ];
    let scale = layout
        .iter()
        .flat_map(|t| t.position.coords.iter().copied())
        .chain(truth.coords.iter().copied())
        .fold(1.0, |m: f64, v| m.max(v.abs()));
    for (solver, name, fits) in solvers {
        let Ok(fix) = solver.solve(&layout, &ranges) else {
            continue;
        };
        assert_finite(fix.position.coords.iter(), name);
        assert!(fix.residual_rms.is_finite(), "{name}: residual {fix:?}");
        if let Some(c) = fix.covariance {
            assert_sound(&DMatrix::from_fn(3, 3, |i, j| c[(i, j)]), name);
        }
        if exact {
            // Rounding of the squares the solvers difference, at this scale.
            let tolerance = fits.max(1e-6 * scale);
            let worst = layout
                .iter()
                .zip(&ranges)
                .map(|(t, d)| ((fix.position - t.position).norm() - d).abs())
                .fold(0.0, f64::max);
            assert!(
                worst <= tolerance,
                "{name}: {worst} m off an exact range (tolerance {tolerance}, sigma {sigma:e}): {fix:?} layout {layout:?} truth {truth:?}"
            );
        }
    }
    Ok(())
}
