//! The offset table: a delay common to every range that the setup does not
//! give (a UWB antenna delay, an ultrasonic d₀ left uncalibrated), learnt
//! as a state, beside the bound of an estimator that knows the path.

use usat::bound::PathBound;
use usat::setup::Setup;
use usat::sim::Scenario;
use usat::sim::cases::{ErrorTrace, mean_over};
use usat::{Estimator, RangeOffsetSettings, TightEkf, TightEkfConfig};

/// The delay, metres.
const DELAY: f64 = 0.1;

/// The position RMS (mm, from `from` s on) over `seeds` runs, and the RMS
/// error (mm) of the learnt offset 10 s into each run (at its end, if
/// sooner), if it is learnt.
fn figures(
    scenario: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
    from: f64,
) -> usat::Result<(f64, Option<f64>)> {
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

/// The bound of a body whose path is known (perfect odometry), its
/// position RMS (mm, from `from` s on) over `seeds` runs, with the offset
/// known or not, `α` and the height as `config` has them: no estimator
/// of the ranges does better.
fn bound(
    scenario: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
    from: f64,
    offset: bool,
) -> usat::Result<f64> {
    let bound = PathBound {
        alpha_prior_sigma: config.estimate_alpha.then_some(config.alpha_prior_sigma),
        known_height: config.known_height.is_some(),
        speed_scale_sigma: None,
        offset_prior_sigma: offset.then(|| RangeOffsetSettings::default().prior_sigma),
    };
    let mut sum = 0.0;
    for seed in 1..=seeds {
        let along = bound.along(scenario, seed)?;
        let times = along.points().iter().map(|p| p.time).filter(|t| *t >= from);
        sum += along.position_rms(times).unwrap_or(f64::NAN);
    }
    Ok(sum / seeds as f64 * 1e3)
}

/// One scenario's rows: the bound with the offset known and unknown, then
/// the filter with the offset state and without, on ranges with and
/// without the delay.
fn rows(
    name: &str,
    plain: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
    from: f64,
    with_bound: bool,
) -> usat::Result<()> {
    let mut delayed = plain.clone();
    delayed.noise.range_bias = DELAY;
    let learning = TightEkfConfig {
        range_offset: Some(RangeOffsetSettings::default()),
        ..config
    };
    let trusting = TightEkfConfig {
        range_offset: None,
        ..config
    };
    crate::outln!("{name}, RMS from {from} s on");
    if with_bound {
        crate::outln!(
            "  {:<26} {:9.2} {:9.2}",
            "bound, the path known",
            bound(plain, config, seeds, from, false)?,
            bound(plain, config, seeds, from, true)?
        );
    }
    for (label, scenario) in [("no delay", plain), ("0.1 m delay", &delayed)] {
        let (without, _) = figures(scenario, trusting, seeds, from)?;
        let (with, learnt) = figures(scenario, learning, seeds, from)?;
        let learnt = learnt.map_or(String::new(), |e| format!(" {e:9.1}"));
        crate::outln!("  {label:<26} {without:9.2} {with:9.2}{learnt}");
    }
    Ok(())
}

/// A common delay of 0.1 m unconfigured, on the radio trolley analog
/// (40 s) and the paper's room standing and at 1 m/s: position RMS with
/// the offset known (no state) and learnt (the state), and the learnt
/// offset's error at 10 s; first, for the paper's room, the bound with the
/// path known.
pub fn table(seeds: u64) -> usat::Result<()> {
    crate::outln!(
        "\nA common range offset: position RMS [mm] with the offset not a state and with it, and \
         the learnt offset's RMS error at 10 s or the run's end [mm]; first, the bound of an \
         estimator that knows the path, with the offset known and not; {seeds} seeds"
    );
    crate::outln!(
        "  {:<26} {:>9} {:>9} {:>9}",
        "",
        "no state",
        "state",
        "at 10 s"
    );
    let setup = Setup::from_toml(include_str!("../../../../data/rooms/trolley_uwb.toml"))?;
    let mut trolley = setup.scenario()?.expect("a [simulation] section");
    trolley.end_time = trolley.end_time.min(40.0);
    rows(
        "UWB trolley analog, 40 s",
        &trolley,
        setup.tight_config()?,
        seeds,
        5.0,
        // The bound knows only the white noise, not the pair biases' wander
        // that limits the trolley.
        false,
    )?;
    for speed in [0.0, 1.0] {
        rows(
            &format!("paper scenario (ultrasound), {speed} m/s"),
            &Scenario::paper(speed),
            TightEkfConfig::default(),
            seeds,
            0.0,
            true,
        )?;
    }
    Ok(())
}
