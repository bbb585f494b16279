//! A late input within `max_delay` ends bit for bit where time-ordered
//! delivery ends, or is refused with an error that says why, at any input
//! rate: here a compass reading thousands of times a second beside the
//! firings, one firing delivered late.
//!
//! Case counts: 12 by default, `PROPTEST_CASES` for a long run.

use proptest::prelude::*;
use usat::input::Heading;
use usat::sim::Scenario;
use usat::{Error, Estimator, Input, TightEkf, TightEkfConfig};

const MAX_DELAY: f64 = 0.3;

/// The firings of 2.4 s of the paper's run at 0.8 m/s, and a compass at
/// `rate` Hz over them (its readings the true heading plus a fixed
/// pattern of error), in time order.
fn inputs_in_time_order(rate: f64) -> (Scenario, Vec<Input>) {
    let scenario = Scenario::paper(0.8);
    let mut inputs: Vec<Input> = scenario
        .simulate(5)
        .unwrap()
        .take(40)
        .map(|f| Input::Ranges(f.event))
        .collect();
    let (start, end) = (inputs[0].time(), inputs[inputs.len() - 1].time());
    let count = ((end - start) * rate) as usize;
    for k in 0..count {
        // Off the firings' times: every input's time is its own.
        let t = start + (k as f64 + 0.37) / rate;
        let truth = scenario.trajectory.state_at(t).pose.heading;
        let error = 0.02 * (k as f64 * 0.7).sin();
        inputs.push(Input::Heading(
            Heading::new(t, truth + error, 0.05).unwrap(),
        ));
    }
    inputs.sort_by(|a, b| a.time().total_cmp(&b.time()));
    (scenario, inputs)
}

fn filter(scenario: &Scenario, max_delay: f64) -> TightEkf {
    let config = TightEkfConfig {
        max_delay,
        ..TightEkfConfig::default()
    };
    TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|n| n.parse().ok()).unwrap_or(12)
    ))]

    #[test]
    fn a_late_firing_ends_where_time_order_ends_or_is_refused(
        rate in 200.0f64..6000.0,
        which in 0usize..38,
        delay in 0.01f64..(MAX_DELAY - 0.01),
    ) {
        let (scenario, ordered) = inputs_in_time_order(rate);
        // The `which`-th firing, delivered `delay` seconds after its time.
        let late_at = ordered
            .iter()
            .enumerate()
            .filter(|(_, i)| matches!(i, Input::Ranges(_)))
            .nth(which)
            .unwrap()
            .0;
        let late = ordered[late_at];
        let mut delivered: Vec<Input> = ordered.clone();
        delivered.remove(late_at);
        let after = delivered
            .iter()
            .position(|i| i.time() > late.time() + delay)
            .unwrap_or(delivered.len());
        delivered.insert(after, late);

        let mut reference = filter(&scenario, 0.0);
        for input in &ordered {
            reference.push(input).unwrap();
        }
        let mut f = filter(&scenario, MAX_DELAY);
        let mut refused = None;
        for input in &delivered {
            match f.push(input) {
                Ok(_) => {}
                Err(e) => {
                    prop_assert!(*input == late, "only the late input may be refused: {e}");
                    refused = Some(e);
                }
            }
        }
        match refused {
            None => {
                // Fused at its time: bit for bit the time-ordered run.
                prop_assert_eq!(f.state(), reference.state());
                prop_assert_eq!(f.estimate(), reference.estimate());
            }
            Some(e) => {
                // Refused only where the history could not hold a replay.
                let held = matches!(e, Error::HistoryOverflow { .. });
                prop_assert!(held, "{e}");
                let inputs_since = (ordered.len() - late_at) as f64;
                prop_assert!(inputs_since > 1024.0 * 0.5, "refused with {inputs_since} inputs since");
                // And then the filter is the time-ordered run without it.
                let mut without = filter(&scenario, 0.0);
                for input in ordered.iter().filter(|i| **i != late) {
                    without.push(input).unwrap();
                }
                prop_assert_eq!(f.state(), without.state());
            }
        }
    }
}
