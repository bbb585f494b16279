//! Static accuracy of the three solvers against the Cramér–Rao bound.
//!
//! A stationary receiver in the spec's default room (usat-math §7.2), 6 mm
//! Gaussian range noise, 10,000 fixes per solver and layout. Prints each
//! solver's RMS error per axis and in 3-D beside the Cramér–Rao bound for
//! that geometry.
//!
//! ```text
//! cargo run --release --example static_accuracy
//! cargo run --release --example static_accuracy -- --format csv
//! cargo run --release --example static_accuracy -- --point 2.5,2.5,0 --fixes 20000 --seed 7
//! ```
//!
//! CSV rows: `layout,solver,axis,rms_mm,crlb_mm` with axis one of `x,y,z,p`
//! (`p` the 3-D error). A solver that rejects the layout (the inverse-matrix
//! method on layout F) prints no rows; the reason goes to stderr.

use nalgebra::{Point3, Vector3};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use usat::{
    Geometric, InverseMatrix, LeastSquares, PositionSolver, Transmitter, cramer_rao_covariance,
    paper_layout_flat, paper_layout_sloped,
};

const RANGE_SIGMA: f64 = 0.006;

struct Options {
    csv: bool,
    point: Point3<f64>,
    fixes: usize,
    seed: u64,
}

fn parse_options() -> Result<Options, String> {
    let mut options = Options {
        csv: false,
        point: Point3::new(1.0, 1.0, 0.0),
        fixes: 10_000,
        seed: 1,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg.as_str() {
            "--format" => match value()?.as_str() {
                "csv" => options.csv = true,
                "text" => options.csv = false,
                other => return Err(format!("unknown format {other}; use text or csv")),
            },
            "--point" => {
                let text = value()?;
                let parts: Vec<f64> = text
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|e| format!("--point {text}: {e}"))?;
                let [x, y, z] = parts[..] else {
                    return Err(format!("--point {text}: expected x,y,z"));
                };
                options.point = Point3::new(x, y, z);
            }
            "--fixes" => options.fixes = value()?.parse().map_err(|e| format!("--fixes: {e}"))?,
            "--seed" => options.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--help" | "-h" => {
                return Err(
                    "usage: static_accuracy [--format text|csv] [--point x,y,z] [--fixes N] [--seed S]"
                        .into(),
                );
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if options.fixes == 0 {
        return Err("--fixes must be positive".into());
    }
    Ok(options)
}

/// Per-axis and 3-D RMS error of `fixes` noisy fixes, metres, or the first error.
fn rms_error(
    solver: &dyn PositionSolver,
    layout: &[Transmitter],
    truth: &Point3<f64>,
    options: &Options,
) -> Result<[f64; 4], usat::Error> {
    let mut rng = StdRng::seed_from_u64(options.seed);
    let noise = Normal::new(0.0, RANGE_SIGMA).expect("positive sigma");
    let exact: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
    let mut ranges = exact.clone();
    let mut sum_sq = Vector3::zeros();
    for _ in 0..options.fixes {
        for (r, e) in ranges.iter_mut().zip(&exact) {
            *r = e + noise.sample(&mut rng);
        }
        let error = solver.solve(layout, &ranges)?.position - truth;
        sum_sq += error.component_mul(&error);
    }
    let mean = sum_sq / options.fixes as f64;
    Ok([
        mean.x.sqrt(),
        mean.y.sqrt(),
        mean.z.sqrt(),
        mean.sum().sqrt(),
    ])
}

fn main() {
    let options = match parse_options() {
        Ok(o) => o,
        Err(message) => {
            eprintln!("{message}");
            std::process::exit(2);
        }
    };
    let layouts: [(&str, [Transmitter; 4]); 2] =
        [("S", paper_layout_sloped()), ("F", paper_layout_flat())];
    let solvers: [(&str, &dyn PositionSolver); 3] = [
        ("inverse_matrix", &InverseMatrix::default()),
        ("geometric", &Geometric::default()),
        ("least_squares", &LeastSquares::default()),
    ];
    let truth = options.point;
    if options.csv {
        println!("layout,solver,axis,rms_mm,crlb_mm");
    } else {
        println!(
            "Static accuracy at ({}, {}, {}) m, {} fixes, σ_d = {} mm, seed {}",
            truth.x,
            truth.y,
            truth.z,
            options.fixes,
            RANGE_SIGMA * 1e3,
            options.seed
        );
    }
    for (layout_name, layout) in &layouts {
        let crlb = match cramer_rao_covariance(layout, &truth, RANGE_SIGMA) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("layout {layout_name}: no Cramér–Rao bound at this point: {e}");
                continue;
            }
        };
        let bound = [
            crlb[(0, 0)].sqrt(),
            crlb[(1, 1)].sqrt(),
            crlb[(2, 2)].sqrt(),
            crlb.trace().sqrt(),
        ];
        if !options.csv {
            println!("\nLayout {layout_name}   RMS error / Cramér–Rao bound [mm]");
            println!(
                "{:<16}{:>22}{:>22}{:>22}{:>22}",
                "solver", "x", "y", "z", "3-D"
            );
        }
        for (solver_name, solver) in &solvers {
            match rms_error(*solver, layout, &truth, &options) {
                Ok(rms) => {
                    if options.csv {
                        for (axis, (r, b)) in
                            ["x", "y", "z", "p"].iter().zip(rms.iter().zip(&bound))
                        {
                            println!(
                                "{layout_name},{solver_name},{axis},{:.4},{:.4}",
                                r * 1e3,
                                b * 1e3
                            );
                        }
                    } else {
                        let cells: Vec<String> = rms
                            .iter()
                            .zip(&bound)
                            .map(|(r, b)| format!("{:.2}/{:.2} ({:.2}×)", r * 1e3, b * 1e3, r / b))
                            .collect();
                        println!(
                            "{solver_name:<16}{:>22}{:>22}{:>22}{:>22}",
                            cells[0], cells[1], cells[2], cells[3]
                        );
                    }
                }
                Err(e) => {
                    if options.csv {
                        eprintln!("# {layout_name},{solver_name}: {e}");
                    } else {
                        println!("{solver_name:<16}rejected: {e}");
                    }
                }
            }
        }
    }
}
