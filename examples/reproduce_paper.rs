//! Reproduces the paper's simulation Tables 1 and 2 on the built-in
//! simulator: 100 seeded runs per speed of [`usat::sim::Scenario::paper`]
//! (layout S, the paper's body, the straight run (1,1,0) → (4,4,0) m at
//! 45°, 60 ms firing interval, 6 mm range noise), every method's statistics
//! averaged over the runs ([`usat::sim::paper::Comparison`]).
//!
//! ```text
//! cargo run --release --example reproduce_paper
//! cargo run --release --example reproduce_paper -- --format csv
//! ```
//!
//! CSV rows: `table,method,speed_mps,metric,ours,paper`. Other seeds, run
//! counts and firing intervals: `usat reproduce-paper --help` (feature `cli`).

use std::time::Instant;

use usat::sim::PAPER_FIRING_INTERVAL;
use usat::sim::paper::Comparison;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let csv = match std::env::args().nth(1).as_deref() {
        None => false,
        Some("--format") if std::env::args().nth(2).as_deref() == Some("csv") => true,
        Some(_) => return Err("usage: reproduce_paper [--format csv]".into()),
    };
    let started = Instant::now();
    let comparison = Comparison::run(100, 1, PAPER_FIRING_INTERVAL)?;
    let mut out = std::io::stdout().lock();
    if csv {
        comparison.write_csv(&mut out)?;
    } else {
        comparison.write_text(&mut out)?;
        println!("\nComputed in {:.2} s", started.elapsed().as_secs_f64());
    }
    Ok(())
}
