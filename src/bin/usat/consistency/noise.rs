//! The noise table: the NEES and the position RMS on the paper's room
//! with the range noise as configured, heavier, and wandering.

use usat::sim::Scenario;
use usat::sim::cases::{ErrorTrace, mean_over};
use usat::sim::paper::SPEEDS;
use usat::track::PairBiasSettings;
use usat::{TightEkf, TightEkfConfig};

/// Seconds the body stands before it moves (the paper's hold is 1 s).
const HOLD: f64 = 5.0;
/// Estimates from this time on are scored, seconds after the set-off.
const FROM: f64 = 1.0;

/// How a case corrupts the ranges, and the filter's settings that would
/// describe it.
struct Case {
    name: &'static str,
    corrupt: fn(&mut Scenario),
    told: fn(TightEkfConfig) -> TightEkfConfig,
}

const CASES: [Case; 3] = [
    Case {
        name: "noise as configured",
        corrupt: |_| {},
        told: |c| c,
    },
    Case {
        name: "noise 3x heavier",
        corrupt: |s| s.noise.range_sigma *= 3.0,
        told: |c| TightEkfConfig {
            range_sigma: 3.0 * c.range_sigma,
            ..c
        },
    },
    Case {
        name: "6 mm wandering",
        corrupt: |s| s.noise.correlated_sigma = 0.006,
        told: |c| TightEkfConfig {
            pair_bias: Some(PairBiasSettings {
                sigma: 0.006,
                correlation_time: 1.0,
            }),
            ..c
        },
    },
];

/// The mean NEES and the position RMS (mm) over `seeds` runs of `scenario`.
fn figures(scenario: &Scenario, config: TightEkfConfig, seeds: u64) -> usat::Result<(f64, f64)> {
    let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
    let traces = ErrorTrace::runs(scenario, 1..=seeds, make)?;
    let nees = mean_over(&traces, |t| t.mean_nees(FROM, f64::INFINITY));
    let rms = mean_over(&traces, |t| t.position_rms(FROM, f64::INFINITY));
    Ok((nees.unwrap_or(f64::NAN), rms.unwrap_or(f64::NAN) * 1e3))
}

/// The noise cases' table.
pub fn table(seeds: u64) -> usat::Result<()> {
    use std::fmt::Write;
    let learning = TightEkfConfig::default();
    let fixed = TightEkfConfig {
        noise_learning: None,
        ..learning
    };
    crate::outln!(
        "Mean NEES of (x, y, z, ψ) and position RMS [mm]; paper room, {HOLD} s standing, \
         scored from {FROM} s after the set-off; {seeds} seeds"
    );
    let mut line = format!("{:<30}", "speed [m/s]");
    for speed in SPEEDS {
        let _ = write!(line, " {speed:>13.1}");
    }
    crate::outln!("{line}");
    for case in &CASES {
        crate::outln!("{}", case.name);
        let rows: [(&str, TightEkfConfig); 3] = [
            ("  learnt (default)", learning),
            ("  not learnt", fixed),
            ("  the filter told the truth", (case.told)(fixed)),
        ];
        for (label, config) in rows {
            let mut line = format!("{label:<30}");
            for speed in SPEEDS {
                let mut scenario = Scenario::paper(speed);
                scenario.start_time = -HOLD;
                (case.corrupt)(&mut scenario);
                let (nees, rms) = figures(&scenario, config, seeds)?;
                let _ = write!(line, " {nees:5.2} ({rms:5.2})");
            }
            crate::outln!("{line}");
        }
    }
    Ok(())
}
