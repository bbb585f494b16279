//! Reproduces the paper's simulation Tables 1 and 2 on the built-in simulator.
//!
//! ```text
//! cargo run --release --example reproduce_paper
//! cargo run --release --example reproduce_paper -- --format csv
//! cargo run --release --example reproduce_paper -- --runs 20 --seed 100
//! cargo run --release --example reproduce_paper -- --firing-interval 0.05
//! ```
//!
//! Scenario: [`usat::sim::Scenario::paper`] (layout S, the paper's body, the
//! straight run (1,1,0) → (4,4,0) m at 45°, 60 ms firing interval, 6 mm
//! range noise). Each method's statistics are per run and averaged over
//! `--runs` seeds (default 100, seeds `--seed`, `--seed`+1, …): see
//! [`usat::sim::paper::Comparison`].
//!
//! CSV rows: `table,method,speed_mps,metric,ours,paper`, metric one of
//! `x_max_mm,x_rms_mm,y_max_mm,y_rms_mm,z_max_mm,z_rms_mm,p_max_mm,p_rms_mm,psi_max_deg,psi_rms_deg`.

use std::time::Instant;

use usat::sim::paper::Comparison;

struct Options {
    csv: bool,
    runs: usize,
    seed: u64,
    firing_interval: f64,
}

const USAGE: &str =
    "usage: reproduce_paper [--format text|csv] [--runs N] [--seed S] [--firing-interval SECONDS]";

fn parse_options() -> Result<Options, String> {
    let mut options = Options {
        csv: false,
        runs: 100,
        seed: 1,
        firing_interval: usat::sim::PAPER_FIRING_INTERVAL,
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
            "--runs" => options.runs = value()?.parse().map_err(|e| format!("--runs: {e}"))?,
            "--seed" => options.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--firing-interval" => {
                let text = value()?;
                options.firing_interval = text
                    .parse()
                    .map_err(|e| format!("--firing-interval: {e}"))?;
            }
            "--help" | "-h" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument {other}\n{USAGE}")),
        }
    }
    if options.runs == 0 {
        return Err("--runs must be positive".into());
    }
    Ok(options)
}

fn main() {
    let options = parse_options().unwrap_or_else(|message| {
        eprintln!("{message}");
        std::process::exit(2);
    });
    let started = Instant::now();
    let comparison = Comparison::run(options.runs, options.seed, options.firing_interval)
        .unwrap_or_else(|e| {
            eprintln!("simulation failed: {e}");
            std::process::exit(1);
        });
    let mut out = std::io::stdout().lock();
    let written = if options.csv {
        comparison.write_csv(&mut out)
    } else {
        comparison.write_text(&mut out).map(|()| {
            println!("\nComputed in {:.2} s", started.elapsed().as_secs_f64());
        })
    };
    if let Err(e) = written {
        eprintln!("{e}");
        std::process::exit(1);
    }
}
