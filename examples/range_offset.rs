//! A common range offset the setup does not give (a UWB antenna delay, an
//! ultrasonic d0 left uncalibrated), learnt as a state: the position RMS
//! with and without the offset state, with and without a 0.1 m delay, and
//! the offset's error after 10 s.
//!
//! ```text
//! cargo run --release --features sim,setup --example range_offset -- [seeds]
//! ```

use usat::setup::Setup;
use usat::sim::Scenario;
use usat::sim::cases::{ErrorTrace, mean_over};
use usat::{Estimator, Result, TightEkf, TightEkfConfig};

const DELAY: f64 = 0.1;

/// The position RMS (mm, from `from` s on) over `seeds` runs, and the RMS
/// error (mm) of the learnt offset 10 s into each run, if it is learnt.
fn figures(
    scenario: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
    from: f64,
) -> Result<(f64, Option<f64>)> {
    let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
    let traces = ErrorTrace::runs(scenario, 1..=seeds, make)?;
    let rms = mean_over(&traces, |t| t.position_rms(from, f64::INFINITY)).unwrap_or(f64::NAN);
    if config.range_offset.is_none() {
        return Ok((rms * 1e3, None));
    }
    let mut squared = 0.0;
    for seed in 1..=seeds {
        let mut filter = make()?;
        for firing in scenario.simulate(seed)? {
            if firing.event.emitted_at() > 10.0 {
                break;
            }
            filter.update(&firing.event)?;
        }
        let (offset, _) = filter
            .state_entry("range_offset")
            .unwrap_or((f64::NAN, 0.0));
        squared += (offset - scenario.noise.range_bias).powi(2);
    }
    Ok((rms * 1e3, Some((squared / seeds as f64).sqrt() * 1e3)))
}

/// One scenario's four runs: with the offset state and without, on ranges
/// with and without the delay.
fn table(
    name: &str,
    plain: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
    from: f64,
) -> Result<()> {
    let mut delayed = plain.clone();
    delayed.noise.range_bias = DELAY;
    let learning = TightEkfConfig {
        range_offset: Some(usat::RangeOffsetSettings::default()),
        ..config
    };
    let trusting = TightEkfConfig {
        range_offset: None,
        ..config
    };
    println!("{name} ({seeds} seeds, RMS from {from} s on)");
    for (label, scenario) in [("no delay", plain), ("0.1 m delay", &delayed)] {
        let (without, _) = figures(scenario, trusting, seeds, from)?;
        let (with, learnt) = figures(scenario, learning, seeds, from)?;
        let learnt = learnt.map_or(String::new(), |e| {
            format!(", offset error at 10 s {e:.1} mm")
        });
        println!("  {label:<12} without the state {without:6.2} mm; with it {with:6.2} mm{learnt}");
    }
    Ok(())
}

fn main() -> Result<()> {
    let seeds: u64 = match std::env::args().nth(1) {
        None => 20,
        Some(arg) => arg.parse().map_err(|_| usat::Error::InvalidSetting {
            name: "seeds (a whole number)",
            value: f64::NAN,
        })?,
    };
    let setup = Setup::from_toml(include_str!("../data/rooms/trolley_uwb.toml"))?;
    let mut trolley = setup
        .scenario()?
        .expect("the trolley setup has a [simulation]");
    trolley.end_time = trolley.end_time.min(40.0);
    table(
        "UWB trolley analog, 40 s",
        &trolley,
        setup.tight_config()?,
        seeds,
        5.0,
    )?;
    for speed in [0.0, 1.0] {
        let name = format!("paper scenario (ultrasound), {speed} m/s");
        table(
            &name,
            &Scenario::paper(speed),
            TightEkfConfig::default(),
            seeds,
            0.0,
        )?;
    }
    Ok(())
}
