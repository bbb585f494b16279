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

use clap::Parser;
use nalgebra::{Point3, Vector3};
use rand::{SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};
use usat::geometry::{paper_layout_flat, paper_layout_sloped};
use usat::solver::cramer_rao_covariance;
use usat::{Geometric, InverseMatrix, LeastSquares, PositionSolver, Transmitter};

const RANGE_SIGMA: f64 = 0.006;

/// Static accuracy of the three solvers against the Cramér–Rao bound.
#[derive(Parser)]
struct Options {
    /// Output format.
    #[arg(long = "format", value_enum, default_value = "text")]
    format: Format,
    /// The receiver's position, metres: x,y,z.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 1.0, 0.0])]
    point: Vec<f64>,
    /// Fixes per solver and layout.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
    fixes: u64,
    /// Seed of the range noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum Format {
    Text,
    Csv,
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
    Ok(per_axis(sum_sq / options.fixes as f64))
}

/// Standard deviations of x, y, z and in 3-D from the variances of x, y, z.
fn per_axis(variances: Vector3<f64>) -> [f64; 4] {
    let v = variances;
    [v.x.sqrt(), v.y.sqrt(), v.z.sqrt(), v.sum().sqrt()]
}

/// One solver's row: RMS beside the bound per axis, or why it has none.
fn report(
    options: &Options,
    layout: &str,
    solver: &str,
    rms: Result<[f64; 4], usat::Error>,
    bound: &[f64; 4],
) {
    match (rms, options.format == Format::Csv) {
        (Ok(rms), true) => {
            for (axis, (r, b)) in ["x", "y", "z", "p"].iter().zip(rms.iter().zip(bound)) {
                println!("{layout},{solver},{axis},{:.4},{:.4}", r * 1e3, b * 1e3);
            }
        }
        (Ok(rms), false) => {
            let cells = rms.iter().zip(bound).map(|(r, b)| {
                let cell = format!("{:.2}/{:.2} ({:.2}×)", r * 1e3, b * 1e3, r / b);
                format!("{cell:>22}")
            });
            println!("{solver:<16}{}", cells.collect::<String>());
        }
        (Err(e), true) => eprintln!("# {layout},{solver}: {e}"),
        (Err(e), false) => println!("{solver:<16}rejected: {e}"),
    }
}

fn main() {
    let options = Options::parse();
    let layouts = [("S", paper_layout_sloped()), ("F", paper_layout_flat())];
    let solvers: [(&str, &dyn PositionSolver); 3] = [
        ("inverse_matrix", &InverseMatrix::default()),
        ("geometric", &Geometric::default()),
        ("least_squares", &LeastSquares::default()),
    ];
    let [x, y, z] = options.point[..] else {
        eprintln!("--point needs x,y,z");
        std::process::exit(2);
    };
    let truth = Point3::new(x, y, z);
    let csv = options.format == Format::Csv;
    if csv {
        println!("layout,solver,axis,rms_mm,crlb_mm");
    } else {
        let (fixes, seed) = (options.fixes, options.seed);
        println!(
            "Static accuracy at ({x}, {y}, {z}) m, {fixes} fixes, σ_d = {} mm, seed {seed}",
            RANGE_SIGMA * 1e3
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
        let bound = per_axis(crlb.diagonal());
        if !csv {
            println!("\nLayout {layout_name}   RMS error / Cramér–Rao bound [mm]");
            println!(
                "{:<16}{:>22}{:>22}{:>22}{:>22}",
                "solver", "x", "y", "z", "3-D"
            );
        }
        for (solver_name, solver) in &solvers {
            let rms = rms_error(*solver, layout, &truth, &options);
            report(&options, layout_name, solver_name, rms, &bound);
        }
    }
}
