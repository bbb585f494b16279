//! The simulator reproduces the shape of the paper's Tables 1 and 2, and is
//! bit-for-bit reproducible.

use usat::sim::{MonteCarlo, RunMetrics, Scenario, paper};
use usat::{Estimator, Geometric, InverseMatrix, PositionSolver, Snapshot};

/// Mean metrics over `runs` seeds at each of the paper's speeds.
fn sweep<S: PositionSolver + Clone + Sync>(solver: S, runs: usize) -> Vec<RunMetrics> {
    paper::SPEEDS
        .iter()
        .map(|&speed| {
            let scenario = Scenario::paper(speed);
            let make = || {
                Snapshot::new(
                    solver.clone(),
                    &scenario.transmitters,
                    scenario.body.clone(),
                )
            };
            MonteCarlo {
                runs,
                first_seed: 1000,
                ..MonteCarlo::default()
            }
            .run(&scenario, make)
            .unwrap()
            .mean
        })
        .collect()
}

fn event_bits(scenario: &Scenario, seed: u64) -> Vec<u64> {
    scenario
        .simulate(seed)
        .unwrap()
        .flat_map(|f| {
            let mut bits = vec![f.event.emitted_at().to_bits(), f.event.transmitter() as u64];
            bits.extend(
                f.event
                    .ranges()
                    .iter()
                    .map(|d| d.map_or(u64::MAX, f64::to_bits)),
            );
            let reading = f.reading;
            bits.push(reading.position.unwrap().x.to_bits());
            bits.push(reading.heading.unwrap().to_bits());
            bits
        })
        .collect()
}

#[test]
fn same_seed_gives_bit_identical_events() {
    let mut scenario = Scenario::paper(0.6);
    scenario.noise.miss_probability = 0.05;
    scenario.noise.outlier_probability = 0.05;
    let first = event_bits(&scenario, 42);
    assert_eq!(first, event_bits(&scenario, 42));
    assert_ne!(first, event_bits(&scenario, 43));
    // A pinned value guards against silent changes of the stream across
    // platforms and dependency updates (ChaCha8 and rand_distr's normal
    // sampler): the first range of seed 42, recorded when this test was
    // written. If a deliberate change of the simulator moves it, update it
    // and say so in the changelog.
    let firing = scenario.simulate(42).unwrap().next().unwrap();
    assert_eq!(
        firing.event.ranges()[0].map(f64::to_bits),
        Some(0x4007_f4dc_25bc_221f)
    );
}

#[test]
fn parallel_and_serial_runs_agree_exactly() {
    let scenario = Scenario::paper(0.8);
    let make = || {
        Snapshot::new(
            Geometric::default(),
            &scenario.transmitters,
            scenario.body.clone(),
        )
    };
    let parallel = MonteCarlo {
        runs: 12,
        parallel: true,
        ..MonteCarlo::default()
    }
    .run(&scenario, make)
    .unwrap();
    let serial = MonteCarlo {
        runs: 12,
        parallel: false,
        ..MonteCarlo::default()
    }
    .run(&scenario, make)
    .unwrap();
    assert_eq!(parallel, serial);
}

#[test]
fn tables_have_the_papers_shape() {
    // 30 runs per speed: run-to-run scatter of an RMS over a 5 s run is a
    // few per cent, so the factor-of-3 and ±30 % bands below are wide of
    // sampling error while still failing for a wrong model.
    let inverse = sweep(InverseMatrix::default(), 30);
    let geometric = sweep(Geometric::default(), 30);
    for (k, speed) in paper::SPEEDS.iter().enumerate() {
        let (im, geo) = (&inverse[k], &geometric[k]);
        // Table 1a: the inverse-matrix z error dwarfs its x and y errors...
        assert!(
            im.z.rms > 3.0 * im.x.rms.max(im.y.rms),
            "v={speed}: IM z {} vs x,y {} {}",
            im.z.rms,
            im.x.rms,
            im.y.rms
        );
        // ...and the geometric method's z error.
        assert!(
            im.z.rms > 3.0 * geo.z.rms,
            "v={speed}: IM z {} vs geometric z {}",
            im.z.rms,
            geo.z.rms
        );
    }
    // Table 1b at rest: the geometric errors are alike on all axes.
    let rest = &geometric[0];
    let axes = [rest.x.rms, rest.y.rms, rest.z.rms];
    let (lo, hi) = (
        axes.iter().cloned().fold(f64::INFINITY, f64::min),
        axes.iter().cloned().fold(0.0, f64::max),
    );
    assert!(hi / lo < 1.5, "geometric RMS per axis at rest {axes:?}");
    // Errors grow roughly linearly with speed: the excess over the static
    // error, per unit speed, is within ±30 % of its mean over the speeds.
    for (name, series) in [
        (
            "geometric 3-D",
            geometric.iter().map(|m| m.position.rms).collect::<Vec<_>>(),
        ),
        (
            "inverse-matrix z",
            inverse.iter().map(|m| m.z.rms).collect::<Vec<_>>(),
        ),
    ] {
        let slopes: Vec<f64> = paper::SPEEDS[1..]
            .iter()
            .zip(&series[1..])
            .map(|(v, rms)| (rms - series[0]) / v)
            .collect();
        let mean = slopes.iter().sum::<f64>() / slopes.len() as f64;
        for s in &slopes {
            assert!((s / mean - 1.0).abs() < 0.3, "{name}: slopes {slopes:?}");
        }
    }
    // The acceptance figures against Table 2's geometric column.
    let p_rest = geometric[0].position.rms * 1e3;
    let p_fast = geometric[5].position.rms * 1e3;
    assert!(
        p_rest > 8.53 / 2.0 && p_rest < 8.53 * 2.0,
        "at rest {p_rest} mm vs 8.53"
    );
    assert!(
        p_fast > 113.2 / 1.5 && p_fast < 113.2 * 1.5,
        "at 1 m/s {p_fast} mm vs 113.2"
    );
}

#[test]
fn snapshot_survives_missed_arrivals() {
    let mut scenario = Scenario::paper(0.4);
    scenario.noise.miss_probability = 0.1;
    let mut estimator = Snapshot::new(
        Geometric::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    let (mut estimates, mut cycles) = (0, 0);
    for firing in scenario.simulate(5).unwrap() {
        if firing.event.transmitter() == 3 {
            cycles += 1;
        }
        if let Some(e) = estimator.update(&firing.event).unwrap() {
            estimates += 1;
            let truth = scenario.trajectory.state_at(e.time).pose;
            assert!((e.pose.position - truth.position).norm() < 0.3);
        }
    }
    // A receiver missing one of four ranges is solved from the other three,
    // so most cycles still give a pose (all four receivers complete in
    // 0.9¹⁶ ≈ 19 % of cycles; with three-of-four allowed, far more).
    assert!(estimates * 2 > cycles, "{estimates} of {cycles} cycles");
}

#[test]
fn non_increasing_times_are_rejected() {
    let scenario = Scenario::paper(0.0);
    let mut estimator = Snapshot::new(
        Geometric::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    let mut firings = scenario.simulate(1).unwrap();
    let (first, second) = (firings.next().unwrap(), firings.next().unwrap());
    estimator.update(&second.event).unwrap();
    // An earlier event is refused; an equal time is another part of one epoch.
    assert!(matches!(
        estimator.update(&first.event),
        Err(usat::Error::NonIncreasingTime { .. })
    ));
    assert!(estimator.update(&second.event).is_ok());
}

#[test]
fn waveform_ranging_runs_the_whole_chain() {
    use usat::signal::{MatchedFilter, PeriodDetector};
    use usat::sim::{DetectorChoice, WaveformRanging};
    let base = Scenario {
        end_time: 0.0,
        ..Scenario::paper(1.0)
    };
    for (detector, tolerance) in [
        // Matched filtering at 15–27 dB SNR resolves ranges to micrometres;
        // the period detector slips by carrier periods (8.6 mm each) with SNR.
        (
            DetectorChoice::MatchedFilter(MatchedFilter::default()),
            0.001,
        ),
        (DetectorChoice::Period(PeriodDetector::default()), 0.03),
    ] {
        let scenario = Scenario {
            waveform: Some(WaveformRanging::with_detector(detector)),
            ..base.clone()
        };
        let mut compared = 0;
        for firing in scenario.simulate(3).unwrap() {
            for (measured, truth) in firing.event.ranges().iter().zip(&firing.true_ranges) {
                let d = measured.expect("every arrival detected at these SNRs");
                assert!(
                    (d - truth).abs() < tolerance,
                    "{detector:?}: {d} vs {truth}"
                );
                compared += 1;
            }
        }
        assert_eq!(compared, 4 * scenario.firing_count());
    }
}
