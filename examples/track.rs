//! Tracks a robot from a logged arrival file: the estimator the setup
//! describes, fed one firing at a time.
//!
//! ```text
//! cargo run --release --example track -- --setup data/sample/setup.toml \
//!     --log data/sample/arrivals.csv [--truth data/sample/truth.csv] \
//!     [--filter tight|paper|geometric|least-squares] [--smooth] [--out track.csv]
//! ```
//!
//! Prints a summary of the log (arrivals used, rows skipped and why, gaps,
//! outliers rejected), writes the track CSV (`usat::replay::write_track`),
//! and with `--truth` the position and heading errors of the estimates from
//! t = 0 on (the motion; earlier estimates are the stationary start).
//! `plot_track` draws a track file.

use clap::Parser;
use std::fs::File;
use std::io::BufWriter;

use usat::replay::{ArrivalLog, read_truth, write_track};
use usat::setup::{FilterKind, Setup, SetupEstimator};
use usat::sim::ErrorAccumulator;
use usat::{Estimator, PoseEstimate};

/// Tracks a robot from a logged arrival file.
#[derive(Parser)]
struct Options {
    /// The setup file (TOML).
    #[arg(long)]
    setup: String,
    /// The arrival log (CSV).
    #[arg(long)]
    log: String,
    /// Ground truth to score the track against (CSV).
    #[arg(long)]
    truth: Option<String>,
    /// The estimator, instead of the setup's: tight, paper, geometric, least-squares.
    #[arg(long)]
    filter: Option<FilterKind>,
    /// Where to write the track (CSV).
    #[arg(long)]
    out: Option<String>,
    /// Smooth the whole log offline (radio logs).
    #[arg(long)]
    smooth: bool,
}

fn run(o: &Options) -> Result<(), String> {
    let read = |path: &str| std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"));
    let in_setup = |e: usat::Error| format!("{}: {e}", o.setup);
    let setup = Setup::from_toml(&read(&o.setup)?).map_err(in_setup)?;
    let log = setup.read_arrivals(&read(&o.log)?).map_err(in_setup)?;
    let kind = o.filter.unwrap_or(setup.filter.kind);
    let mut estimator = setup.estimator_of(kind).map_err(in_setup)?;

    let mut estimates = Vec::new();
    let mut refused = Vec::new();
    for event in &log.events {
        match estimator.update(event, None) {
            Ok(estimate) => estimates.extend(estimate),
            Err(e) => refused.push(format!("event at {} s: {e}", event.emitted_at())),
        }
    }

    print_summary(&o.log, &log, &setup, &estimator, &refused);
    println!("{kind:?}: {} estimates", estimates.len());
    if let Some(reason) = estimator.no_estimate() {
        println!("  no estimate at the end of the log: {reason}");
    }
    if o.smooth {
        // Offline: a forward and a time-reversed pass, their whole states
        // combined at each epoch (radio logs only).
        let smoothed = setup.smooth(&log.events).map_err(in_setup)?;
        println!("smoothed (whole state): {smoothed}");
        estimates = smoothed.estimates;
    }
    if let Some(path) = &o.out {
        let mut out = BufWriter::new(File::create(path).map_err(|e| format!("{path}: {e}"))?);
        write_track(&estimates, &mut out).map_err(|e| format!("{path}: {e}"))?;
        println!("track -> {path}");
    }
    if let Some(path) = &o.truth {
        let (rows, issues) = read_truth(&read(path)?);
        issues
            .iter()
            .for_each(|issue| println!("  {path}: {issue}"));
        print_errors(path, &estimates, &rows);
    }
    Ok(())
}

/// What the log held and what the estimator made of it.
fn print_summary(
    path: &str,
    log: &ArrivalLog,
    setup: &Setup,
    estimator: &SetupEstimator,
    refused: &[String],
) {
    println!(
        "{}: {} firings, {} arrivals used, {} rows skipped",
        path,
        log.events.len(),
        log.rows_used,
        log.issues.len()
    );
    log.issues
        .iter()
        .take(20)
        .for_each(|i| println!("  {}: {i}", path));
    println!(
        "  gaps (missing firings): {}",
        log.gaps(setup.firing_interval_s)
    );
    if let Some(f) = estimator.as_tight() {
        let (outliers, manoeuvres) = (f.rejected_ranges(), f.manoeuvres());
        println!(
            "  ranges rejected as outliers: {outliers}; manoeuvres: {manoeuvres}; restarts: {}",
            f.restarts()
        );
    }
    refused
        .iter()
        .take(10)
        .for_each(|r| println!("  refused {r}"));
}

/// The position and heading errors of the estimates from t = 0 on.
fn print_errors(path: &str, estimates: &[PoseEstimate], truth: &[(f64, usat::Pose)]) {
    let m = ErrorAccumulator::against_truth(estimates, truth, 0.0).metrics();
    println!(
        "error vs {path} ({} estimates, t >= 0): position RMS {:.2} mm, max {:.2} mm; heading RMS {:.3}°, max {:.3}°",
        m.estimates,
        m.position.rms * 1e3,
        m.position.max * 1e3,
        m.heading.rms.to_degrees(),
        m.heading.max.to_degrees()
    );
}

fn main() {
    if let Err(message) = run(&Options::parse()) {
        eprintln!("{message}");
        std::process::exit(1);
    }
}
