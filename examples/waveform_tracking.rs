//! The whole chain from waveforms: the paper's scenario with every range
//! produced by synthesising the received burst (spreading, air absorption,
//! Doppler, noise, 12-bit A/D) and running an arrival detector, then the
//! geometric method and the tight filter on those ranges.
//!
//! ```text
//! cargo run --release --example waveform_tracking
//! cargo run --release --example waveform_tracking -- --runs 10
//! ```

use usat::signal::{MatchedFilter, PeriodDetector};
use usat::sim::{DetectorChoice, MonteCarlo, Scenario, WaveformRanging};
use usat::{Geometric, Snapshot, TightEkf, TightEkfConfig};

fn runs_from_args() -> Result<usize, String> {
    let mut args = std::env::args().skip(1);
    let mut runs = 4;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--runs" => {
                runs = args
                    .next()
                    .ok_or("--runs needs a value")?
                    .parse()
                    .map_err(|e| format!("--runs: {e}"))?;
            }
            _ => return Err("usage: waveform_tracking [--runs N]".into()),
        }
    }
    if runs == 0 {
        return Err("--runs must be positive".into());
    }
    Ok(runs)
}

/// Range error statistics of one run: RMS and mean (m), and the miss rate.
fn range_errors(scenario: &Scenario) -> (f64, f64, f64) {
    let (mut sum, mut sum_sq, mut n, mut missed) = (0.0, 0.0, 0usize, 0usize);
    for firing in scenario.simulate(1).expect("valid scenario") {
        for (measured, truth) in firing.event.ranges().iter().zip(&firing.true_ranges) {
            match measured {
                Some(d) => {
                    let e = d - truth;
                    sum += e;
                    sum_sq += e * e;
                    n += 1;
                }
                None => missed += 1,
            }
        }
    }
    let count = n.max(1) as f64;
    (
        (sum_sq / count).sqrt(),
        sum / count,
        missed as f64 / (n + missed).max(1) as f64,
    )
}

/// Position RMS, mm, of the geometric snapshot and of the tight filter
/// told the range noise `range_rms` (m) that the detector delivers; or why
/// there is none.
fn position_errors(scenario: &Scenario, runs: usize, range_rms: f64) -> (String, String) {
    let monte_carlo = MonteCarlo {
        runs,
        ..MonteCarlo::default()
    };
    let show = |summary: usat::Result<usat::sim::MonteCarloSummary>| {
        summary
            .map(|s| format!("{:.2}", s.mean.position.rms * 1e3))
            .unwrap_or_else(|e| format!("{e}"))
    };
    let (transmitters, body) = (&scenario.transmitters, &scenario.body);
    let geometric = monte_carlo.run(scenario, || {
        Snapshot::new(Geometric::default(), transmitters, body.clone())
    });
    let config = TightEkfConfig {
        range_sigma: range_rms.max(1e-4),
        ..TightEkfConfig::default()
    };
    let tight = monte_carlo.run(scenario, || {
        TightEkf::new(config, transmitters, body.clone())
    });
    (show(geometric), show(tight))
}

fn main() {
    let runs = match runs_from_args() {
        Ok(r) => r,
        Err(message) => {
            eprintln!("{message}");
            std::process::exit(2);
        }
    };
    println!("Paper scenario, ranges from synthesised waveforms ({runs} runs per row)");
    println!(
        "{:<16}{:>8}{:>14}{:>14}{:>10}{:>18}{:>18}",
        "detector",
        "v m/s",
        "range RMS mm",
        "range bias mm",
        "missed",
        "geometric P mm",
        "tight filter P mm"
    );
    let detectors = [
        (
            "matched_filter",
            DetectorChoice::MatchedFilter(MatchedFilter::default()),
        ),
        ("period", DetectorChoice::Period(PeriodDetector::default())),
    ];
    for (name, detector) in detectors {
        for speed in [0.0, 1.0] {
            let scenario = Scenario {
                waveform: Some(WaveformRanging::with_detector(detector)),
                ..Scenario::paper(speed)
            };
            let (rms, bias, missed) = range_errors(&scenario);
            let (geometric, tight) = position_errors(&scenario, runs, rms);
            println!(
                "{name:<16}{speed:>8.1}{:>14.2}{:>14.2}{:>9.1}%{geometric:>18}{tight:>18}",
                rms * 1e3,
                bias * 1e3,
                missed * 100.0
            );
        }
    }
}
