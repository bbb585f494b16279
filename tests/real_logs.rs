//! Real logs without hand-tuning (issue 30), on the crate's simulator: what
//! the filter learns that a user cannot give it.

use usat::TightEkf;
use usat::setup::Setup;
use usat::sim::Scenario;
use usat::sim::cases::{ErrorTrace, mean_over};

const TROLLEY: &str = include_str!("../data/rooms/trolley_uwb.toml");

/// The trolley analog, 20 s of it, with every range `delay` metres long (a
/// UWB antenna delay the setup does not give).
fn trolley(delay: f64) -> (Setup, Scenario) {
    let setup = Setup::from_toml(TROLLEY).unwrap();
    let mut scenario = setup.scenario().unwrap().unwrap();
    scenario.end_time = scenario.end_time.min(20.0);
    scenario.noise.range_bias = delay;
    (setup, scenario)
}

fn position_rms(setup: &Setup, scenario: &Scenario, learn: Option<bool>) -> f64 {
    let mut setup = setup.clone();
    setup.filter.learn_range_offset = learn;
    let config = setup.tight_config().unwrap();
    let traces = ErrorTrace::runs(scenario, 1..=4, || {
        TightEkf::new(config, &scenario.transmitters, scenario.body.clone())
    })
    .unwrap();
    mean_over(&traces, |t| t.position_rms(5.0, f64::INFINITY)).unwrap()
}

/// A common delay of 0.1 m that the setup does not give costs the radio
/// trolley little: the filter learns it (on by default for radio) to
/// 10 mm RMS in 10 s, its σ covering the error, and tracks within
/// 1.1× of a run whose delay was configured. Without the offset state the same delay costs several
/// times the error.
#[test]
fn an_unconfigured_antenna_delay_is_learnt() {
    let (setup, plain) = trolley(0.0);
    let (_, delayed) = trolley(0.1);
    let configured = position_rms(&setup, &plain, None);
    let learnt = position_rms(&setup, &delayed, None);
    let ignored = position_rms(&setup, &delayed, Some(false));
    // Measured (4 seeds, 20 s): 1.01×; without the state 3×.
    assert!(
        learnt <= 1.1 * configured,
        "{learnt} m against {configured} m"
    );
    assert!(
        ignored >= 2.0 * configured,
        "{ignored} m against {configured} m"
    );
    let config = setup.tight_config().unwrap();
    let seeds = 1..=12;
    let mut squared = 0.0;
    for seed in seeds.clone() {
        let mut filter =
            TightEkf::new(config, &delayed.transmitters, delayed.body.clone()).unwrap();
        for firing in delayed.simulate(seed).unwrap() {
            if firing.event.emitted_at() > 10.0 {
                break;
            }
            usat::Estimator::update(&mut filter, &firing.event).unwrap();
        }
        let (offset, sigma) = filter.state_entry("range_offset").unwrap();
        assert!(sigma > 0.0 && sigma < 0.02, "σ {sigma} m");
        // The claimed σ covers the error.
        assert!(
            (offset - 0.1).abs() <= 4.0 * sigma,
            "{offset} m, σ {sigma} m"
        );
        squared += (offset - 0.1).powi(2);
    }
    // Measured: 8.8 mm RMS over these 12 seeds, 7.5 mm over 20, σ about 5.6 mm
    // (examples/range_offset.rs); the pair biases' common part (24 pairs of
    // 60 mm, wandering over 1 s) limits it to a few millimetres by 10 s.
    let error = (squared / seeds.count() as f64).sqrt();
    assert!(error <= 0.010, "offset learnt to {error} m");
}
