//! Setup files and logs: round trips through the on-disk formats, and
//! parsers that never panic on malformed input.

use proptest::prelude::*;
use usat::replay::{read_arrivals, read_truth, truth_at, write_arrivals, write_truth};
use usat::setup::Setup;
use usat::sim::ErrorAccumulator;
use usat::track::Smoothable;
use usat::{Estimator, TightEkf, TightEkfConfig};

const SAMPLE: &str = include_str!("../data/sample/setup.toml");
const SIX: &str = include_str!("../data/rooms/six_transmitters_s_path.toml");

/// simulate -> CSV text -> parse -> tight filter; returns the position RMS
/// from t = 0, metres, of the filter on the parsed log and on the simulated
/// events themselves.
fn round_trip_rms(setup_text: &str, seed: u64) -> (f64, f64) {
    let setup = Setup::from_toml(setup_text).unwrap();
    let scenario = setup.scenario().unwrap().unwrap();
    let model = setup.range_equation().unwrap();
    let firings: Vec<_> = scenario.simulate(seed).unwrap().collect();
    let events: Vec<_> = firings.iter().map(|f| f.event).collect();
    let truth: Vec<_> = firings
        .iter()
        .map(|f| (f.event.emitted_at(), f.truth.pose))
        .collect();
    let (mut log_text, mut truth_text) = (Vec::new(), Vec::new());
    write_arrivals(
        &events,
        &setup.transmitter_ids(),
        &setup.receiver_ids(),
        &model,
        &mut log_text,
    )
    .unwrap();
    write_truth(&truth, &mut truth_text).unwrap();

    let log = read_arrivals(
        std::str::from_utf8(&log_text).unwrap(),
        &setup.transmitter_ids(),
        &setup.receiver_ids(),
        &model,
    );
    assert!(log.issues.is_empty(), "{:?}", log.issues);
    assert_eq!(log.events.len(), events.len());
    let (truth, issues) = read_truth(std::str::from_utf8(&truth_text).unwrap());
    assert!(issues.is_empty());
    let config = TightEkfConfig {
        speed_of_sound: model.speed_of_sound,
        ..TightEkfConfig::default()
    };
    let rms = |events: &[usat::MeasurementEvent]| {
        let mut filter =
            TightEkf::new(config, &setup.transmitters(), setup.body().unwrap()).unwrap();
        let mut errors = ErrorAccumulator::default();
        for event in events {
            if let Some(e) = filter.update(event).unwrap() {
                // The last estimates lie past the last truth row (reception
                // after the final emission); they are not scored.
                if let Some(t) = truth_at(&truth, e.time).filter(|_| e.time >= 0.0) {
                    errors.add(&e.pose, &t);
                }
            }
        }
        errors.metrics().position.rms
    };
    (rms(&log.events), rms(&events))
}

#[test]
fn simulate_then_track_round_trips_at_the_filters_accuracy() {
    // The CSV round trip (µs-rounded times of flight) must not lose the
    // filter's accuracy: within 1 % of the filter on the simulated events
    // themselves (measured: 8.14 mm both ways at 1 m/s, mean of 5 seeds).
    let (mut logged, mut direct) = (0.0, 0.0);
    for seed in 1..=5 {
        let (l, d) = round_trip_rms(SAMPLE, seed);
        logged += l / 5.0;
        direct += d / 5.0;
    }
    assert!(
        logged < 1.01 * direct,
        "round-trip RMS {logged} m, direct {direct} m"
    );
}

#[test]
fn six_transmitters_and_an_s_path_track_without_code_changes() {
    // 8 m × 6 m, mixed heights, five receivers, 0.5 m/s S-curve.
    let (rms, _) = round_trip_rms(SIX, 3);
    assert!(rms < 0.012, "RMS {rms} m");
}

proptest! {
    #[test]
    fn arrival_parser_never_panics(text in "(\\PC{0,40}\n){0,30}") {
        let setup = Setup::from_toml(SAMPLE).unwrap();
        let log = read_arrivals(&text, &setup.transmitter_ids(), &setup.receiver_ids(), &setup.range_equation().unwrap());
        for event in &log.events {
            prop_assert!(event.emitted_at().is_finite());
            prop_assert!(event.ranges().iter().flatten().all(|d| d.is_finite() && *d > 0.0));
        }
        // Every content line is accounted for: used or reported.
        let content = text.lines().filter(|l| !l.trim().is_empty() && !l.trim().starts_with('#')).count();
        prop_assert!(log.rows_used + log.issues.len() <= content);
    }

    #[test]
    fn arrival_parser_handles_numeric_garbage(
        rows in prop::collection::vec(
            (
                prop_oneof![Just(f64::NAN), -1.0..5.0f64, Just(1e300)],
                0u32..7,
                0u32..7,
                prop_oneof![Just(f64::NAN), Just(-0.01), 0.0..0.03f64, Just(f64::INFINITY)],
            ),
            0..60,
        ),
    ) {
        let text: String = rows.iter().map(|(t, tx, rx, tof)| format!("{t},{tx},{rx},{tof}\n")).collect();
        let setup = Setup::from_toml(SAMPLE).unwrap();
        let log = read_arrivals(&text, &setup.transmitter_ids(), &setup.receiver_ids(), &setup.range_equation().unwrap());
        // Nothing silently dropped: each row is used or reported.
        prop_assert_eq!(log.rows_used + log.issues.len(), rows.len());
        for pair in log.events.windows(2) {
            prop_assert!(pair[1].emitted_at() >= pair[0].emitted_at());
        }
    }

    #[test]
    fn truth_and_setup_parsers_never_panic(text in "\\PC{0,400}") {
        let (rows, _) = read_truth(&text);
        prop_assert!(rows.windows(2).all(|w| w[1].0 > w[0].0));
        let _ = Setup::from_toml(&text);
    }
}

const RADIO: &str = include_str!("../data/rooms/radio_uwb.toml");

proptest! {
    #[test]
    fn calibration_round_trips(bias in -1.0..1.0f64, scale in -0.5..0.5f64, range in 0.1..50.0f64) {
        let mut calibration = usat::replay::PairCalibration::none();
        calibration.set(2, 1, bias, scale).unwrap();
        let raw = calibration.raw(2, 1, range);
        prop_assert!((calibration.apply(2, 1, raw) - range).abs() < 1e-12 * range.max(1.0));
        // Other pairs pass through.
        prop_assert_eq!(calibration.apply(0, 0, range), range);
    }
}

#[test]
fn calibrated_radio_logs_round_trip() {
    let setup = Setup::from_toml(RADIO).unwrap();
    assert_eq!(
        setup.range_equation().unwrap().speed_of_sound,
        usat::setup::SPEED_OF_LIGHT
    );
    let calibration = setup.calibration().unwrap();
    let model = setup.range_equation().unwrap();
    let scenario = setup.scenario().unwrap().unwrap();
    let events: Vec<_> = scenario
        .simulate(2)
        .unwrap()
        .map(|f| f.event)
        .take(200)
        .collect();
    let mut text = Vec::new();
    let (tx, rx) = (setup.transmitter_ids(), setup.receiver_ids());
    usat::replay::write_arrivals_calibrated(&events, &tx, &rx, &model, &calibration, &mut text)
        .unwrap();
    let text = String::from_utf8(text).unwrap();
    // The raw log differs from the calibrated ranges on the calibrated pairs…
    let raw = read_arrivals(&text, &tx, &rx, &model);
    let back = usat::replay::read_arrivals_calibrated(&text, &tx, &rx, &model, &calibration);
    assert!(back.issues.is_empty());
    let mut differs = false;
    for ((original, raw), back) in events.iter().zip(&raw.events).zip(&back.events) {
        for j in 0..original.receiver_count() {
            let (o, r, b) = (
                original.ranges()[j].unwrap(),
                raw.ranges()[j].unwrap(),
                back.ranges()[j].unwrap(),
            );
            // … and the calibrated read recovers them to the log's 13 digits.
            assert!((o - b).abs() < 1e-6, "{o} vs {b}");
            differs |= (o - r).abs() > 0.05;
        }
    }
    assert!(differs, "the calibrated pairs should differ in the raw log");
}

const TROLLEY: &str = include_str!("../data/rooms/trolley_uwb.toml");

#[test]
fn trolley_analog_tracks_with_the_planar_sideslip_filter() {
    // The issue-7 analog over its full 120 s with its own filter settings
    // (sideslip model, pair biases, planar). Measured, seeds 1-3: 24.2,
    // 23.5, 24.3 mm horizontal RMS (bound 30 mm) and 4.03, 4.56, 3.69°
    // heading RMS (the issue's 3° is reached offline by the smoother, next
    // test; this guards the causal filter's level).
    let setup = Setup::from_toml(TROLLEY).unwrap();
    let scenario = setup.scenario().unwrap().unwrap();
    let config = setup.tight_config().unwrap();
    assert!(!config.estimate_alpha, "radio holds α");
    let mut filter = TightEkf::new(config, &setup.transmitters(), setup.body().unwrap()).unwrap();
    let mut errors = ErrorAccumulator::default();
    for firing in scenario.simulate(1).unwrap() {
        if let Some(e) = filter.update(&firing.event).unwrap()
            && e.time >= 0.0
        {
            errors.add(&e.pose, &scenario.trajectory.state_at(e.time).pose);
        }
    }
    let m = errors.metrics();
    assert_eq!(m.z.max, 0.0, "planar: height held");
    assert!(
        m.position.rms < 0.030,
        "horizontal RMS {} m",
        m.position.rms
    );
    assert!(
        m.heading.rms.to_degrees() < 4.5,
        "heading RMS {}°",
        m.heading.rms.to_degrees()
    );
}

#[test]
fn smoothing_the_trolley_log_beats_filtering_it() {
    // The first 40 s of the analog, seed 1 (measured: filter 22.2 mm /
    // 3.48°, pose-level smoother 20.4 mm / 2.23° (21.0 mm / 2.75° with
    // unmixed passes), full-state smoother 18.9 mm / 1.91°).
    let setup = Setup::from_toml(TROLLEY).unwrap();
    let mut scenario = setup.scenario().unwrap().unwrap();
    scenario.end_time = 40.0;
    let config = setup.tight_config().unwrap();
    let firings: Vec<_> = scenario.simulate(1).unwrap().collect();
    let events: Vec<_> = firings.iter().map(|f| f.event).collect();
    let make = || TightEkf::new(config, &setup.transmitters(), setup.body().unwrap());
    let score = |estimates: &[usat::PoseEstimate]| {
        let mut errors = ErrorAccumulator::default();
        for e in estimates.iter().filter(|e| e.time >= 0.0) {
            errors.add(&e.pose, &scenario.trajectory.state_at(e.time).pose);
        }
        errors.metrics()
    };
    let mut filter = make().unwrap();
    let mut filtered = Vec::new();
    for (k, event) in events.iter().enumerate() {
        filter.update(event).unwrap();
        // The estimate at the end of each epoch, as the smoother reports.
        if events
            .get(k + 1)
            .is_none_or(|next| next.emitted_at() != event.emitted_at())
        {
            filtered.extend(filter.estimate());
        }
    }
    let smoothed = usat::track::smooth(&events, make).unwrap();
    assert_eq!(smoothed.refused, (0, 0));
    assert_eq!(smoothed.estimates.len(), filtered.len());
    let (f, s) = (score(&filtered), score(&smoothed.estimates));
    assert!(
        s.heading.rms < 0.85 * f.heading.rms,
        "heading {}° smoothed vs {}° filtered",
        s.heading.rms.to_degrees(),
        f.heading.rms.to_degrees()
    );
    assert!(
        s.position.rms < f.position.rms,
        "{} vs {}",
        s.position.rms,
        f.position.rms
    );

    // The full-state smoother weighs the passes' shared bias errors
    // correctly: better still, and its heading σ matches its error. Its
    // backward pass runs the configured model alone
    // (`Smoothable::single_track`), so it is compared with the pose-level
    // smoother of such passes too.
    let full = usat::track::smooth_states(&events, make).unwrap();
    assert_eq!(full.refused, (0, 0));
    assert_eq!(full.estimates.len(), filtered.len());
    let t = score(&full.estimates);
    let single = || make().map(Smoothable::single_track);
    let u = score(&usat::track::smooth(&events, single).unwrap().estimates);
    eprintln!(
        "filter {:.2} mm {:.2}°, pose-level smoother {:.2} mm {:.2}° ({:.2} mm {:.2}° unmixed), full {:.2} mm {:.2}°",
        f.position.rms * 1e3,
        f.heading.rms.to_degrees(),
        s.position.rms * 1e3,
        s.heading.rms.to_degrees(),
        u.position.rms * 1e3,
        u.heading.rms.to_degrees(),
        t.position.rms * 1e3,
        t.heading.rms.to_degrees()
    );
    assert!(
        t.heading.rms < 0.85 * u.heading.rms && t.position.rms < u.position.rms,
        "full {}° {} m vs pose-level {}° {} m",
        t.heading.rms.to_degrees(),
        t.position.rms,
        u.heading.rms.to_degrees(),
        u.position.rms
    );
    // And it beats the pose-level smoother of mixed passes too.
    assert!(t.heading.rms < s.heading.rms && t.position.rms < s.position.rms);
    // The issue's 3° (measured, 120 s: 2.07, 2.33, 2.41° for seeds 1-3).
    assert!(t.heading.rms.to_degrees() < 3.0 && t.position.rms < 0.030);
    let normalised: Vec<f64> = full
        .estimates
        .iter()
        .filter(|e| e.time >= 0.0)
        .map(|e| {
            let truth = scenario.trajectory.state_at(e.time).pose;
            let error = usat::geometry::wrap_angle(e.pose.heading - truth.heading);
            error * error / e.covariance.unwrap()[(3, 3)]
        })
        .collect();
    let nees = normalised.iter().sum::<f64>() / normalised.len() as f64;
    eprintln!("full smoother heading NEES {nees:.2}");
    assert!((0.5..2.0).contains(&nees), "heading NEES {nees}");
}

/// A wheel-speed log reads as the odometry `Odometry::from_wheels` makes,
/// what `write_wheel_speeds` writes reads back, a row whose speeds
/// overflow is reported with its line, and a bad track width is an error.
#[test]
fn wheel_speed_logs_read_as_odometry() {
    use usat::input::Odometry;
    use usat::replay::{read_wheel_speeds, write_wheel_speeds};
    let rows = [(0.0, 0.25, 0.75), (0.02, -0.5, 0.5), (0.04, 1.0, 1.0)];
    let mut out = Vec::new();
    write_wheel_speeds(&rows, &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    let (readings, issues) = read_wheel_speeds(&text, 0.5).unwrap();
    assert!(issues.is_empty(), "{issues:?}");
    let expected: Vec<Odometry> = rows
        .iter()
        .map(|&(t, l, r)| Odometry::from_wheels(t, l, r, 0.5).unwrap())
        .collect();
    assert_eq!(readings, expected);
    assert_eq!((readings[1].speed, readings[1].yaw_rate), (0.0, 2.0));
    let overflowing = format!("{text}0.06,1e308,1.5e308\n0.08,1.0,1.0\n");
    let (readings, issues) = read_wheel_speeds(&overflowing, 0.5).unwrap();
    assert_eq!(readings.len(), 4);
    assert_eq!(issues.len(), 1);
    assert_eq!(issues[0].line, 5);
    for width in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(read_wheel_speeds(&text, width).is_err());
    }
}

/// Every estimator kind of the setup's list streams the sample log to
/// finite estimates near the truth, refuses an event it cannot take with
/// an error that leaves it as it was, and goes by the name the list gives
/// it: a new kind is held to the same.
#[test]
fn every_estimator_kind_tracks_the_sample_and_refuses_bad_events() {
    use usat::setup::FilterKind;
    let setup = Setup::from_toml(SAMPLE).unwrap();
    let log = setup
        .read_arrivals(include_str!("../data/sample/arrivals.csv"))
        .unwrap();
    let (truth, _) = read_truth(include_str!("../data/sample/truth.csv"));
    assert_eq!(FilterKind::ALL.len(), FilterKind::NAMES.len());
    for &kind in FilterKind::ALL {
        assert_eq!(kind.name().parse::<FilterKind>().unwrap(), kind);
        let mut estimator = setup.estimator_of(kind).unwrap();
        assert_eq!(estimator.kind(), kind);
        let mut errors = ErrorAccumulator::default();
        for event in &log.events {
            if let Some(e) = estimator.update(event).unwrap() {
                assert!(e.pose.position.coords.iter().all(|v| v.is_finite()));
                if let Some(t) = truth_at(&truth, e.time).filter(|_| e.time >= 0.0) {
                    errors.add(&e.pose, &t);
                }
            }
        }
        let rms = errors.metrics().position.rms;
        println!(
            "{}: {:.1} mm over {} estimates",
            kind.name(),
            rms * 1e3,
            errors.count()
        );
        // A conformance check, not an accuracy one: a per-cycle snapshot
        // of the moving robot is off by its motion within the cycle (about
        // 0.1 m here); a wrong frame or unit would be off by metres.
        assert!(
            errors.count() >= 10 && rms < 0.25,
            "{}: {rms} m",
            kind.name()
        );
        let before = estimator.estimate();
        let last = log.events.last().unwrap().emitted_at();
        let unknown = usat::MeasurementEvent::new(last + 1.0, 99, 1).unwrap();
        assert!(estimator.update(&unknown).is_err(), "{}", kind.name());
        assert_eq!(estimator.estimate(), before, "{}", kind.name());
    }
    let wrong = "kalman".parse::<FilterKind>().unwrap_err().to_string();
    for name in FilterKind::NAMES {
        assert!(wrong.contains(name), "{wrong}");
    }
}
