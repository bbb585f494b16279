//! `usat consistency`: whether the tight filter's claimed uncertainty
//! matches its errors when the ranges are noisier than its settings say.

use usat::sim::Scenario;
use usat::sim::cases::{ErrorTrace, mean_over};
use usat::sim::paper::SPEEDS;
use usat::track::PairBiasSettings;
use usat::{TightEkf, TightEkfConfig};

use crate::failure::Failure;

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

/// Whether the tight filter's claimed σ matches its errors when the
/// ranges are not as the setup says.
///
/// The mean NEES of (x, y, z, ψ) (4 is consistent) and the position RMS on
/// the paper's room at each of the paper's speeds, the body standing 5 s
/// before it moves, scored from 1 s after it sets off (the lag behind the
/// step to full speed is a manoeuvre's, not the noise's). Ranges with the
/// noise as configured, three times heavier, and with a 6 mm error per
/// pair wandering over 1 s; each run with the noise learnt (the default),
/// not learnt, and with the filter told the truth. Means over --seeds
/// seeds from 1.
#[derive(clap::Args)]
pub struct Options {
    /// Seeds per figure.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    seeds: u64,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    Ok(noise(o.seeds)?)
}

/// The noise cases' table.
fn noise(seeds: u64) -> usat::Result<()> {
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
