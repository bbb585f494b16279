//! Static accuracy of the three solvers against the Cramér–Rao bound, at
//! the spec's default room point (1, 1, 0) m, 6 mm Gaussian range noise,
//! 10,000 fixes per solver and layout ([`usat::sim::accuracy`]). The full
//! tool, per axis, other points and CSV: `usat accuracy static`.
//!
//! ```text
//! cargo run --release --example static_accuracy
//! ```

use usat::geometry::{paper_layout_flat, paper_layout_sloped};
use usat::sim::accuracy::StaticTrials;
use usat::{Geometric, InverseMatrix, LeastSquares, PositionSolver};

fn main() -> Result<(), usat::Error> {
    let trials = StaticTrials::default();
    let solvers: [(&str, &dyn PositionSolver); 3] = [
        ("inverse matrix", &InverseMatrix::default()),
        ("geometric", &Geometric::default()),
        ("least squares", &LeastSquares::default()),
    ];
    for (name, layout) in [("S", paper_layout_sloped()), ("F", paper_layout_flat())] {
        let bound = trials.cramer_rao(&layout)?;
        println!(
            "layout {name}: Cramér–Rao bound {:.2} mm (3-D)",
            bound.p * 1e3
        );
        for (solver_name, solver) in &solvers {
            match trials.rms_error(*solver, &layout) {
                Ok(rms) => println!(
                    "  {solver_name:<15} {:.2} mm RMS ({:.2}× the bound)",
                    rms.p * 1e3,
                    rms.p / bound.p
                ),
                Err(e) => println!("  {solver_name:<15} rejects the layout: {e}"),
            }
        }
    }
    Ok(())
}
