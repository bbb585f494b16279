//! The Rauch–Tung–Striebel smoother over the tight filter's own steps: it
//! smooths ultrasound (the paper's medium, which no backward pass can run)
//! and radio alike, beats the filter on both, and on the radio trolley
//! analog matches the two-filter smoother it replaces.

use usat::replay::{read_truth, truth_at};
use usat::setup::Setup;
use usat::sim::{ErrorAccumulator, RunMetrics, Scenario};
use usat::track::{smooth_rts, smooth_states};
use usat::{Estimator, MeasurementEvent, PoseEstimate, TightEkf, TightEkfConfig};

const SAMPLE: &str = include_str!("../data/sample/setup.toml");
const SAMPLE_LOG: &str = include_str!("../data/sample/arrivals.csv");
const SAMPLE_TRUTH: &str = include_str!("../data/sample/truth.csv");
const TROLLEY: &str = include_str!("../data/rooms/trolley_uwb.toml");

/// The filter's estimate at the end of each epoch, as a smoother reports.
fn filtered(events: &[MeasurementEvent], filter: &mut impl Estimator) -> Vec<PoseEstimate> {
    let mut out = Vec::new();
    for (k, event) in events.iter().enumerate() {
        filter.update(event).unwrap();
        if events
            .get(k + 1)
            .is_none_or(|next| next.emitted_at() != event.emitted_at())
        {
            out.extend(filter.estimate());
        }
    }
    out
}

/// Errors from t = 0 on (before, the stationary start), each estimate
/// against the truth at its own time.
fn score(estimates: &[PoseEstimate], truth: impl Fn(f64) -> Option<usat::Pose>) -> RunMetrics {
    let mut errors = ErrorAccumulator::default();
    for e in estimates.iter().filter(|e| e.time >= 0.0) {
        if let Some(t) = truth(e.time) {
            errors.add(&e.pose, &t);
        }
    }
    errors.metrics()
}

#[test]
fn the_ultrasonic_sample_log_smooths_better_than_it_filters() {
    let setup = Setup::from_toml(SAMPLE).unwrap();
    let log = setup.read_arrivals(SAMPLE_LOG).unwrap();
    let (truth, issues) = read_truth(SAMPLE_TRUTH);
    assert!(issues.is_empty() && log.issues.is_empty());
    let config = setup.tight_config().unwrap();
    let make = || TightEkf::new(config, &setup.transmitters(), setup.body().unwrap());
    let truth = |t| truth_at(&truth, t);
    let f = score(&filtered(&log.events, &mut make().unwrap()), truth);
    let smoothed = smooth_rts(&log.events, make).unwrap();
    assert!(!smoothed.fell_back, "{smoothed}");
    let s = score(&smoothed.estimates, truth);
    // Measured: 5.39 → 3.76 mm, 0.232 → 0.166°.
    assert!(
        s.position.rms < 0.8 * f.position.rms && s.heading.rms < 0.8 * f.heading.rms,
        "smoothed {:.2} mm {:.3}°, filtered {:.2} mm {:.3}°",
        s.position.rms * 1e3,
        s.heading.rms.to_degrees(),
        f.position.rms * 1e3,
        f.heading.rms.to_degrees()
    );
}

#[test]
fn the_papers_runs_smooth_better_than_they_filter() {
    for speed in [0.5, 1.0] {
        let scenario = Scenario::paper(speed);
        let (mut f, mut s) = (0.0, 0.0);
        for seed in 1..=4 {
            let events: Vec<_> = scenario.simulate(seed).unwrap().map(|x| x.event).collect();
            let make = || {
                TightEkf::new(
                    TightEkfConfig::default(),
                    &scenario.transmitters,
                    scenario.body.clone(),
                )
            };
            let truth = |t| Some(scenario.trajectory.state_at(t).pose);
            let smoothed = smooth_rts(&events, make).unwrap();
            assert!(!smoothed.fell_back, "{smoothed}");
            f += score(&filtered(&events, &mut make().unwrap()), truth)
                .position
                .rms
                .powi(2);
            s += score(&smoothed.estimates, truth).position.rms.powi(2);
        }
        // Measured (4 seeds): 0.5 m/s 6.24 → 4.23 mm, 1 m/s 7.65 → 4.73 mm.
        assert!(
            s < 0.8f64.powi(2) * f,
            "{speed} m/s: {:.2} vs {:.2} mm",
            s.sqrt() / 2e-3,
            f.sqrt() / 2e-3
        );
    }
}

/// The first 40 s of the radio trolley analog, seed 1: within 0.5 mm and
/// 0.05° of the two-filter smoother (18.9 mm, 1.91°), and its heading σ
/// matches its error.
#[test]
fn the_trolley_smooths_as_well_as_by_two_filters() {
    let setup = Setup::from_toml(TROLLEY).unwrap();
    let mut scenario = setup.scenario().unwrap().unwrap();
    scenario.end_time = 40.0;
    let config = setup.tight_config().unwrap();
    let events: Vec<_> = scenario.simulate(1).unwrap().map(|f| f.event).collect();
    let make = || TightEkf::new(config, &setup.transmitters(), setup.body().unwrap());
    let truth = |t| Some(scenario.trajectory.state_at(t).pose);
    let rts = smooth_rts(&events, make).unwrap();
    let two = smooth_states(&events, make).unwrap();
    let (r, t) = (score(&rts.estimates, truth), score(&two.estimates, truth));
    eprintln!(
        "RTS {:.2} mm {:.3}° ({rts}); two filters {:.2} mm {:.3}°",
        r.position.rms * 1e3,
        r.heading.rms.to_degrees(),
        t.position.rms * 1e3,
        t.heading.rms.to_degrees()
    );
    // Measured: 18.98 mm 1.929°, against 18.89 mm 1.913°.
    assert!(r.position.rms < t.position.rms + 0.5e-3);
    assert!(r.heading.rms < t.heading.rms + 0.05f64.to_radians());
    let normalised: Vec<f64> = rts
        .estimates
        .iter()
        .filter(|e| e.time >= 0.0)
        .map(|e| {
            let error = usat::geometry::wrap_angle(e.pose.heading - truth(e.time).unwrap().heading);
            error * error / e.covariance.unwrap()[(3, 3)]
        })
        .collect();
    let nees = normalised.iter().sum::<f64>() / normalised.len() as f64;
    eprintln!("RTS heading NEES {nees:.2}");
    assert!((0.5..2.0).contains(&nees), "heading NEES {nees}");
}
