//! `usat reproduce-paper`: the paper's simulation tables on the built-in
//! simulator.

use std::time::Instant;

use usat::sim::paper::Comparison;

use crate::failure::Failure;

/// Reproduce the paper's simulation Tables 1 and 2.
///
/// The paper's scenario: layout S, the paper's body, the straight run
/// (1,1,0) → (4,4,0) m at 45° at 0 to 1 m/s, 60 ms firing interval, 6 mm
/// range noise. Each method's statistics are per run, averaged over --runs
/// seeds (--seed, --seed + 1, …).
///
/// CSV rows: table,method,speed_mps,metric,ours,paper.
#[derive(clap::Args)]
pub struct Options {
    /// Output format.
    #[arg(long, value_parser = ["text", "csv"], default_value = "text")]
    format: String,
    /// Seeds per speed.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    runs: u64,
    /// The first seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seconds between firings.
    #[arg(long, default_value_t = usat::sim::PAPER_FIRING_INTERVAL)]
    firing_interval: f64,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    let started = Instant::now();
    eprintln!("simulating {} runs per speed …", o.runs);
    let runs = usize::try_from(o.runs).map_err(|e| Failure::Run(format!("--runs: {e}")))?;
    let comparison = Comparison::run(runs, o.seed, o.firing_interval)?;
    eprintln!("done in {:.1} s", started.elapsed().as_secs_f64());
    let mut out = Vec::new();
    let written = if o.format == "csv" {
        comparison.write_csv(&mut out)
    } else {
        comparison.write_text(&mut out)
    };
    written.map_err(Failure::io("stdout"))?;
    crate::outln!("{}", String::from_utf8_lossy(&out).trim_end());
    Ok(())
}
