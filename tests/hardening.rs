//! Root causes of broken promises (issue 16), each held by a property or a
//! test: bad settings are refused up front (physical bounds, unknown
//! keys), an `Ok` fix fits its ranges, a failed filter step leaves the
//! filter as it was, wild sensor readings are refused, covariances stay
//! positive semi-definite, the filters start again after gaps too long to
//! bridge, the smoothers refuse unsorted logs and label each epoch once,
//! truth rows interpolate without overflow, a garbled header is reported,
//! and what a writer writes reads back. Several were found by the fuzz
//! targets in `fuzz/`; their reproducers are the fixed-input tests here.
//!
//! Case counts follow proptest's default (256) and `PROPTEST_CASES`.

use nalgebra::Point3;
use proptest::prelude::*;
use usat::settings::MAX_LENGTH;
use usat::sim::Scenario;
use usat::solver::Side;
use usat::track::{PairBiasSettings, smooth, smooth_states};
use usat::{
    Body, Error, Estimator, Geometric, InverseMatrix, LeastSquares, MeasurementEvent, PaperEkf,
    PaperEkfConfig, PoseReading, PositionSolver, Settings, TightEkf, TightEkfConfig, Transmitter,
};

/// `detector` finds the arrival of `window` at the same time in `scaled`
/// (the same samples times a factor), and refuses `spiked` (one sample
/// beyond `MAX_SAMPLE`).
fn scale_free<D: usat::signal::ArrivalDetector>(
    detector: &D,
    window: &[f64],
    scaled: &[f64],
    spiked: &[f64],
) -> Result<(), TestCaseError> {
    let plain = detector.detect(window).map(|d| d.time);
    let scaled = detector.detect(scaled).map(|d| d.time);
    match (plain, scaled) {
        (Ok(p), Ok(s)) => prop_assert!((p - s).abs() < 1e-9, "{p} vs {s}"),
        (p, s) => prop_assert!(false, "{p:?} vs {s:?}"),
    }
    let refused = matches!(detector.detect(spiked), Err(Error::SampleTooLarge { .. }));
    prop_assert!(refused);
    Ok(())
}

/// `10^e` for a uniform exponent in `exponents`: every decade as likely.
fn decades(exponents: std::ops::Range<i32>) -> impl Strategy<Value = f64> {
    (exponents, 1.0..10.0f64).prop_map(|(e, m)| m * 10f64.powi(e))
}

/// Lengths past the physical bound, up to overflow.
fn oversized_length() -> impl Strategy<Value = f64> {
    prop_oneof![
        decades(7..300),
        Just(MAX_LENGTH * 1.0001),
        Just(f64::INFINITY),
        Just(f64::NAN),
        Just(f64::MAX),
    ]
}

proptest! {
    /// σ settings whose square would overflow are refused when built.
    #[test]
    fn oversized_sigmas_are_refused(sigma in oversized_length()) {
        let config = TightEkfConfig { range_sigma: sigma, ..TightEkfConfig::default() };
        prop_assert!(config.validate().is_err());
        let biased = TightEkfConfig {
            pair_bias: Some(PairBiasSettings { sigma, correlation_time: 1.0 }),
            ..TightEkfConfig::default()
        };
        prop_assert!(biased.validate().is_err());
        let solver = LeastSquares { range_sigma: sigma, ..LeastSquares::default() };
        prop_assert!(solver.validate().is_err());
        let geometric = Geometric { range_sigma: sigma, ..Geometric::default() };
        prop_assert!(geometric.validate().is_err());
    }

    /// A known height that is not a finite length is refused: it would
    /// leave the filter never initialised, or at z = inf.
    #[test]
    fn non_finite_known_heights_are_refused(height in oversized_length(), negative in any::<bool>()) {
        let height = if negative { -height } else { height };
        let config = TightEkfConfig { known_height: Some(height), ..TightEkfConfig::default() };
        let scenario = Scenario::paper(0.0);
        let built = TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
        let refused = matches!(built, Err(Error::InvalidSetting { name: "known_height", .. }));
        prop_assert!(refused, "{:?}", built.err());
    }

    /// An `Ok` fix carries a finite residual, even with a transmitter so far
    /// away that its squared residual overflows (from about 1e155 m on, the
    /// solvers used to return `Ok` with `residual_rms = inf`).
    #[test]
    fn ok_fixes_have_finite_residuals(far in decades(150..300), far_range in 1.0..99.0f64) {
        let layout = [
            Transmitter { id: 1, position: Point3::new(0.0, 0.0, 2.8) },
            Transmitter { id: 2, position: Point3::new(5.0, 0.0, 2.5) },
            Transmitter { id: 3, position: Point3::new(0.0, 5.0, 2.6) },
            Transmitter { id: 4, position: Point3::new(far, 5.0, 2.9) },
        ];
        let truth = Point3::new(1.2, 0.9, 0.3);
        let mut ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        ranges[3] = far_range;
        for (_, solver) in usat::solver::all_solvers() {
            if let Ok(fix) = solver.solve(&layout, &ranges) {
                prop_assert!(fix.residual_rms.is_finite(), "{fix:?}");
                prop_assert!(fix.position.coords.iter().all(|v| v.is_finite()));
            }
        }
    }

    /// Exact ranges give a geometric fix that fits them, with two
    /// transmitters nearly stacked (up to 0.1 mm apart horizontally, 0.4 to
    /// 2.3 m vertically; the plane-pair test was relative to their
    /// horizontal separation: `Ok`, 1.39 m off) or with a noise σ
    /// far below the arithmetic's rounding (the mirror check acted on
    /// rounding noise: `Ok`, 0.52 m off).
    #[test]
    fn geometric_fixes_from_exact_ranges_fit_them(
        offset in decades(-12..-4),
        height in 0.5..2.4f64,
        sigma in decades(-30..-3),
        x in 0.5..4.5f64,
        y in 0.5..4.5f64,
        z in 0.0..1.0f64,
    ) {
        let truth = Point3::new(x, y, z);
        let stacked = [
            Transmitter::new(1, 0.0, 0.0, 2.8),
            Transmitter::new(2, offset, 0.0, height),
            Transmitter::new(3, 5.0, 5.0, 2.8),
            Transmitter::new(4, 0.0, 5.0, 2.5),
        ];
        let flat: Vec<Transmitter> = (0..8)
            .map(|k| {
                let angle = k as f64 * std::f64::consts::FRAC_PI_4;
                Transmitter::new(k, 2.5 + 2.5 * angle.cos(), 2.5 + 2.5 * angle.sin(), 2.5)
            })
            .collect();
        for (layout, solver) in [
            (&stacked[..], Geometric::default()),
            (&flat[..], Geometric { range_sigma: sigma, ..Geometric::default() }),
        ] {
            let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
            if let Ok(fix) = solver.solve(layout, &ranges) {
                // Near a triple's plane the solver clamps within its own
                // noise σ: a fit is then good to a few σ, never metres.
                let fits = 3.0 * solver.range_sigma.max(1e-7);
                prop_assert!(fix.residual_rms < fits, "{fix:?}");
                prop_assert!((fix.position - truth).norm() < 2.0 * fits, "{fix:?}");
            }
        }
        // The flat room fixes every point below it.
        let ranges: Vec<f64> = flat.iter().map(|t| (t.position - truth).norm()).collect();
        let geometric = Geometric { range_sigma: sigma, ..Geometric::default() };
        prop_assert!(geometric.solve(&flat, &ranges).is_ok());
    }

    /// A least-squares fix from exact ranges fits them, or is an error: any
    /// layout of three to six transmitters (one of them perhaps doubled),
    /// either side hint, with or without a known height. The solver used
    /// to stop at local minima that left metres of residual (`Ok`, 0.24 %
    /// of such problems).
    #[test]
    fn least_squares_fixes_fit_their_ranges(
        layout in prop::collection::vec((-5.0..5.0f64, -5.0..5.0f64, -3.0..3.0f64), 3..7),
        doubled in any::<bool>(),
        (x, y, z) in (-5.0..5.0f64, -5.0..5.0f64, -3.0..3.0f64),
        above in any::<bool>(),
        planar in any::<bool>(),
        sigma in decades(-30..-2),
    ) {
        let mut layout: Vec<Transmitter> = layout
            .iter()
            .enumerate()
            .map(|(i, &(x, y, z))| Transmitter::new(i as u32, x, y, z))
            .collect();
        if doubled {
            let n = layout.len();
            layout[n - 1].position = layout[0].position;
        }
        let truth = Point3::new(x, y, z);
        let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        let solver = LeastSquares {
            range_sigma: sigma,
            side: if above { Side::Above } else { Side::Below },
            known_height: planar.then_some(z),
            ..LeastSquares::default()
        };
        if let Ok(fix) = solver.solve(&layout, &ranges) {
            let worst = layout
                .iter()
                .zip(&ranges)
                .map(|(t, d)| ((fix.position - t.position).norm() - d).abs())
                .fold(0.0, f64::max);
            // The gate's σ is floored at the ranges' rounding.
            let longest = ranges.iter().copied().fold(0.0, f64::max);
            let sigma = sigma.max(1e-12 * longest);
            prop_assert!(worst <= 3.0 * solver.residual_gate * sigma, "{worst} m off a range: {fix:?}");
        }
    }

    /// A paper-EKF step that fails (an absurd reading) leaves the filter
    /// exactly as it was: no inf or NaN stays behind. A gap beyond
    /// `max_gap` (up to 10³⁰⁰ s, which used to break it) starts the
    /// filter again instead.
    #[test]
    fn a_failed_paper_ekf_step_changes_nothing(gap in decades(1..300), speed in decades(150..300)) {
        let scenario = Scenario::paper(0.5);
        let config = PaperEkfConfig::default().with_firing_interval(scenario.firing_interval);
        let mut filter = PaperEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        let firings: Vec<_> = scenario.simulate(3).unwrap().take(40).collect();
        for firing in &firings {
            firing.feed(&mut filter).unwrap();
        }
        let before = filter.state().expect("initialised");
        let last = firings.last().unwrap();
        let wild = PoseReading { speed: Some(speed), ..last.reading };
        let next = delayed(&last.event, scenario.firing_interval);
        let step = usat::sim::SimulatedFiring { event: next, reading: wild, ..*last };
        if step.feed(&mut filter).is_err() {
            prop_assert_eq!(filter.state(), Some(before));
        } else {
            let (x, p) = filter.state().unwrap();
            prop_assert!(x.iter().chain(p.iter()).all(|v| v.is_finite()));
        }
        let far = usat::sim::SimulatedFiring { event: delayed(&last.event, config.max_gap + gap), ..*last };
        prop_assert!(far.feed(&mut filter).is_ok());
        prop_assert_eq!(filter.restarts(), 1);
        prop_assert!(filter.state().is_none());
        // And it starts again from the firings that follow.
        let span = last.event.emitted_at() - firings[0].event.emitted_at();
        for firing in &firings {
            let later = usat::sim::SimulatedFiring { event: delayed(&firing.event, span + config.max_gap + gap + 1.0), ..*firing };
            later.feed(&mut filter).unwrap();
        }
        prop_assert!(filter.state().is_some());
    }

    /// A sensor reading off by orders of magnitude is refused by the tight
    /// filter, with or without a gate on its ranges (without one it took an
    /// odometry speed of 1e32 m/s: the filters' fuzz target).
    #[test]
    fn the_tight_filter_refuses_wild_readings(off in decades(2..300), which in 0usize..3, gated in any::<bool>()) {
        use usat::track::{GyroSettings, OdometrySettings};
        use usat::{Input, input::{Gyro, Odometry}};
        let scenario = Scenario::paper(0.5);
        let config = TightEkfConfig {
            gyro: Some(GyroSettings::default()),
            odometry: Some(OdometrySettings::default()),
            gate: if gated { TightEkfConfig::default().gate } else { None },
            ..TightEkfConfig::default()
        };
        let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        let firings: Vec<_> = scenario.simulate(3).unwrap().take(41).collect();
        for firing in &firings[..40] {
            filter.update(&firing.event).unwrap();
        }
        let last = &firings[40];
        let time = last.event.emitted_at();
        let wild = match which {
            0 => Input::Odometry(Odometry::new(time, 0.5 + off, 0.0).unwrap()),
            1 => Input::Odometry(Odometry::new(time, 0.5, off).unwrap()),
            _ => Input::Gyro(Gyro::new(time, off).unwrap()),
        };
        let (_, refused_before, _) = filter.readings();
        let _ = filter.push(&wild);
        let estimate = filter.update(&last.event).unwrap().expect("tracking");
        let truth = last.truth.pose.position;
        prop_assert!((estimate.pose.position - truth).norm() < 0.2, "{estimate:?}");
        if which >= 1 {
            // A yaw rate, the wheels' or the gyro's, is on probation until
            // the ranges judge it, which a straight run never lets them: a
            // reading of motion is not fused at all, and the yaw rate stays
            // the ranges'.
            let verdict = if which == 1 { filter.odometry_verdicts().map(|v| v[1]) } else { filter.gyro_verdict() };
            prop_assert_eq!(verdict, Some(usat::track::Verdict::Unchecked));
            let (yaw_rate, _) = filter.state_entry("yaw_rate").unwrap();
            prop_assert!(yaw_rate.abs() < 0.1, "{yaw_rate}");
        } else {
            prop_assert!(filter.readings().1 > refused_before);
        }
    }

    /// A virtual-sensor reading off by orders of magnitude is refused, not
    /// taken at face value (the paper EKF had no gate on its readings): the
    /// filter stays where the ranges say.
    #[test]
    fn the_paper_ekf_refuses_wild_readings(off in decades(2..300), which in 0usize..3) {
        let scenario = Scenario::paper(0.5);
        let config = PaperEkfConfig::default().with_firing_interval(scenario.firing_interval);
        let mut filter = PaperEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        let firings: Vec<_> = scenario.simulate(3).unwrap().take(41).collect();
        for firing in &firings[..40] {
            firing.feed(&mut filter).unwrap();
        }
        let last = &firings[40];
        let mut wild = last.reading;
        match which {
            0 => wild.position = wild.position.map(|p| p + nalgebra::Vector3::new(off, 0.0, 0.0)),
            1 => wild.speed = wild.speed.map(|v| v + off),
            _ => wild.heading = wild.heading.map(|h| h + off.min(3.0)),
        }
        let refused_before = filter.rejected_readings();
        let step = usat::sim::SimulatedFiring { reading: wild, ..*last };
        let estimate = step.feed(&mut filter).unwrap().expect("initialised");
        let truth = last.truth.pose.position;
        prop_assert!((estimate.pose.position - truth).norm() < 0.2, "{estimate:?}");
        if which < 2 {
            prop_assert!(filter.rejected_readings() > refused_before);
        }
    }

    /// Both smoothers refuse events out of time order rather than return
    /// estimates out of order.
    #[test]
    fn smoothers_refuse_unsorted_logs(swap in 1usize..30) {
        let mut scenario = Scenario::paper(0.5);
        scenario.speed_of_sound = 299_792_458.0;
        let config = TightEkfConfig {
            speed_of_sound: scenario.speed_of_sound,
            estimate_alpha: false,
            ..TightEkfConfig::default()
        };
        let mut events: Vec<_> = scenario.simulate(1).unwrap().map(|f| f.event).take(40).collect();
        events.swap(swap, swap + 5);
        let body = scenario.body.clone();
        let make = || TightEkf::new(config, &scenario.transmitters, body.clone());
        let pose_level = matches!(smooth(&events, make), Err(Error::NonIncreasingTime { .. }));
        let whole_state = matches!(smooth_states(&events, make), Err(Error::NonIncreasingTime { .. }));
        prop_assert!(pose_level && whole_state);
    }
}

proptest! {
    /// Spreads that would become state variances near the underflow are
    /// refused when built: below `MIN_SPREAD` a pair-bias σ of 1.3e-71 m
    /// left covariance entries of 1e-285 (the filters' fuzz target).
    #[test]
    fn undersized_spreads_are_refused(sigma in prop_oneof![decades(-300..-9), Just(f64::MIN_POSITIVE), Just(0.0)]) {
        use usat::track::{GyroSettings, OdometrySettings};
        let sigma = sigma.min(0.999 * usat::settings::MIN_SPREAD);
        let configs = [
            TightEkfConfig { pair_bias: Some(PairBiasSettings { sigma, correlation_time: 1.0 }), ..TightEkfConfig::default() },
            TightEkfConfig { acceleration_noise: sigma, ..TightEkfConfig::default() },
            TightEkfConfig { alpha_prior_sigma: sigma, ..TightEkfConfig::default() },
            TightEkfConfig { gyro: Some(GyroSettings { bias_sigma: sigma, ..GyroSettings::default() }), ..TightEkfConfig::default() },
            TightEkfConfig { odometry: Some(OdometrySettings { speed_scale_sigma: sigma, ..OdometrySettings::default() }), ..TightEkfConfig::default() },
        ];
        for config in configs {
            prop_assert!(matches!(config.validate(), Err(Error::InvalidSetting { .. })), "{config:?}");
        }
        let mut paper = PaperEkfConfig::default();
        paper.process.alpha = sigma;
        prop_assert!(paper.validate().is_err());
    }
}

#[test]
fn settings_within_the_bounds_are_accepted() {
    let config = TightEkfConfig {
        range_sigma: MAX_LENGTH,
        known_height: Some(-MAX_LENGTH),
        ..TightEkfConfig::default()
    };
    assert!(config.validate().is_ok());
    assert!(Body::paper().level_height().is_some());
    use usat::settings::{
        MAX_ANGLE, MAX_DURATION, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, PROPAGATION_SPEEDS,
    };
    let noisiest = TightEkfConfig {
        acceleration_noise: MAX_NOISE_DENSITY,
        yaw_acceleration_noise: MAX_NOISE_DENSITY,
        heading_noise: MAX_NOISE_DENSITY,
        position_noise: MAX_NOISE_DENSITY,
        vertical_noise: MAX_NOISE_DENSITY,
        alpha_noise: MAX_NOISE_DENSITY,
        sideslip_noise: MAX_NOISE_DENSITY,
        sideslip_prior_sigma: MAX_ANGLE,
        alpha_prior_sigma: MAX_RATIO,
        speed_prior_sigma: MAX_RATE,
        manoeuvre_speed_sigma: MAX_RATE,
        max_gap: MAX_DURATION,
        ..TightEkfConfig::default()
    };
    assert!(noisiest.validate().is_ok());
    let tiny = usat::settings::MIN_SPREAD;
    let quietest = TightEkfConfig {
        acceleration_noise: tiny,
        alpha_prior_sigma: tiny,
        pair_bias: Some(PairBiasSettings {
            sigma: tiny,
            correlation_time: 1.0,
        }),
        ..TightEkfConfig::default()
    };
    assert!(quietest.validate().is_ok());
    for speed_of_sound in [PROPAGATION_SPEEDS.0, PROPAGATION_SPEEDS.1] {
        assert!(
            TightEkfConfig {
                speed_of_sound,
                ..TightEkfConfig::default()
            }
            .validate()
            .is_ok()
        );
    }
}

proptest! {
    /// No detector reports an arrival at a time that is not finite, for
    /// windows of vanishing or enormous (finite) samples.
    #[test]
    fn detectors_never_report_a_non_finite_time(
        magnitude in prop_oneof![Just(f64::MIN_POSITIVE), Just(1e-300), decades(150..300)],
        at in 300usize..9000,
        width in 1usize..40,
    ) {
        use usat::signal::{
            ArrivalDetector, EnvelopeDetector, MatchedFilter, PeriodDetector, ThresholdDetector,
        };
        let mut window = vec![0.0; 10_000];
        for (k, sample) in window[at..(at + width).min(10_000)].iter_mut().enumerate() {
            *sample = if k % 2 == 0 { magnitude } else { -magnitude };
        }
        let outcomes = [
            MatchedFilter::default().detect(&window),
            EnvelopeDetector::default().detect(&window),
            ThresholdDetector::default().detect(&window),
            PeriodDetector::default().detect(&window),
        ];
        for detection in outcomes.into_iter().flatten() {
            prop_assert!(detection.time.is_finite(), "{detection:?}");
        }
    }

    /// A firing interval so short that the run's count of firings would
    /// overflow is refused, not simulated as an empty run.
    #[test]
    fn runs_with_too_many_firings_are_refused(interval in decades(-300..-9), simultaneous in any::<bool>()) {
        let scenario = Scenario { firing_interval: interval, simultaneous, ..Scenario::paper(0.5) };
        prop_assert!(scenario.simulate(1).is_err());
        // Counting them does not overflow (it saturates) either.
        prop_assert!(scenario.firing_count() > usat::sim::MAX_FIRINGS);
    }

    /// The arrival writer refuses a range it cannot write (shorter than the
    /// range offset) instead of dropping it.
    #[test]
    fn writers_refuse_rather_than_drop(range in 0.001..0.099f64) {
        let model = usat::RangeEquation::new(343.0, 0.1).unwrap();
        let mut event = MeasurementEvent::new(0.5, 0, 1).unwrap();
        event.set_range(0, range).unwrap();
        let mut out = Vec::new();
        let written = usat::replay::write_arrivals(&[event], &[1], &[1], &model, &mut out);
        prop_assert_eq!(written.map_err(|e| e.kind()), Err(std::io::ErrorKind::InvalidInput));
    }

    /// What a writer writes reads back as as many rows, however close in
    /// time (the logs' fuzz target found two truth rows under a microsecond
    /// apart written with one time, and read back as a step back in time).
    #[test]
    fn written_logs_keep_every_row(t in decades(-3..6), apart in decades(-12..-3)) {
        use usat::input::{Gyro, Odometry};
        use usat::replay::*;
        // At least the next number: a time 10⁻¹² s after 10⁵ s is itself.
        let later = (t + apart).max(t.next_up());
        let pose = usat::Pose::new(1.0, 2.0, 0.0, 0.5);
        let mut out = Vec::new();
        write_truth(&[(t, pose), (later, pose)], &mut out).unwrap();
        let (rows, issues) = read_truth(std::str::from_utf8(&out).unwrap());
        prop_assert_eq!((rows.len(), issues.len()), (2, 0));
        let mut out = Vec::new();
        write_odometry(&[Odometry::new(t, 0.5, 0.0).unwrap(), Odometry::new(later, 0.5, 0.0).unwrap()], &mut out).unwrap();
        let (rows, issues) = read_odometry(std::str::from_utf8(&out).unwrap());
        prop_assert_eq!((rows.len(), issues.len()), (2, 0));
        let mut out = Vec::new();
        write_gyro(&[Gyro::new(t, 0.1).unwrap(), Gyro::new(later, 0.1).unwrap()], &mut out).unwrap();
        let (rows, issues) = read_gyro(std::str::from_utf8(&out).unwrap());
        prop_assert_eq!((rows.len(), issues.len()), (2, 0));
        let model = usat::RangeEquation::new(343.0, 0.0).unwrap();
        let events: Vec<MeasurementEvent> = [t, later]
            .iter()
            .map(|&time| {
                let mut e = MeasurementEvent::new(time, 0, 1).unwrap();
                e.set_range(0, 3.0).unwrap();
                e
            })
            .collect();
        let mut out = Vec::new();
        write_arrivals(&events, &[1], &[1], &model, &mut out).unwrap();
        let log = read_arrivals(std::str::from_utf8(&out).unwrap(), &[1], &[1], &model);
        prop_assert_eq!((log.events.len(), log.issues.len()), (2, 0));
    }

    /// Truth rows anywhere in the finite range interpolate to a finite pose
    /// between them (the difference of two far-apart rows overflowed).
    #[test]
    fn truth_interpolates_between_far_rows(
        a in decades(0..308),
        b in decades(0..308),
        signs in any::<(bool, bool)>(),
        heading in decades(0..308),
        w in 0.0..1.0f64,
    ) {
        let a = if signs.0 { -a } else { a };
        let b = if signs.1 { -b } else { b };
        let rows = [
            (0.0, usat::Pose::new(a, b, a, heading)),
            (1.0, usat::Pose::new(b, a, -b, -heading)),
        ];
        let pose = usat::replay::truth_at(&rows, w).expect("inside the span");
        prop_assert!(pose.position.coords.iter().all(|v| v.is_finite()));
        prop_assert!(pose.heading.is_finite());
        // Between the two rows, coordinate by coordinate.
        for k in 0..3 {
            let (lo, hi) = {
                let (p, q) = (rows[0].1.position[k], rows[1].1.position[k]);
                (p.min(q), p.max(q))
            };
            let slack = 1e-12 * lo.abs().max(hi.abs());
            prop_assert!(pose.position[k] >= lo - slack && pose.position[k] <= hi + slack);
        }
    }

    /// A first line that starts with `time_s` but holds numbers is a bad
    /// row, reported, not a header silently dropped.
    #[test]
    fn garbled_headers_are_reported(t in 0.0..10.0f64, tof in 0.001..0.02f64) {
        let model = usat::RangeEquation::new(343.0, 0.0).unwrap();
        let text = format!("time_s,1,1,{tof}\n{t},1,1,{tof}\n");
        let log = usat::replay::read_arrivals(&text, &[1], &[1], &model);
        prop_assert_eq!(log.issues.len(), 1);
        prop_assert_eq!(log.issues[0].line, 1);
        let truth = format!("time_s,1,2,0,0.5\n{t},1,2,0,0.5\n");
        let (rows, issues) = usat::replay::read_truth(&truth);
        prop_assert_eq!((rows.len(), issues.len()), (1, 1));
        // A real header is still taken as one.
        let header = format!("time_s,transmitter,receiver,tof_s\n{t},1,1,{tof}\n");
        prop_assert!(usat::replay::read_arrivals(&header, &[1], &[1], &model).issues.is_empty());
    }

    /// After a gap longer than the model bridges, the tight filter starts
    /// again from fresh ranges: its covariance stays finite, symmetric and
    /// positive definite, and the smoothers give finite estimates, for any
    /// gap up to 1e300 s.
    #[test]
    fn long_gaps_restart_rather_than_predict(gap in decades(1..300)) {
        let mut scenario = Scenario::paper(0.0);
        scenario.end_time = 0.5;
        let mut events: Vec<MeasurementEvent> = scenario.simulate(3).unwrap().map(|f| f.event).collect();
        let later: Vec<MeasurementEvent> = events
            .iter()
            .map(|e| {
                let mut moved = MeasurementEvent::new(e.emitted_at() + gap, e.transmitter(), e.receiver_count()).unwrap();
                for (j, r) in e.ranges().iter().enumerate() {
                    if let Some(d) = r {
                        moved.set_range(j, *d).unwrap();
                    }
                }
                moved
            })
            .collect();
        events.extend(later);
        let mut filter = TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone()).unwrap();
        for event in &events {
            filter.update(event).unwrap();
        }
        prop_assert!(filter.restarts() >= 1);
        let state = filter.state().expect("started again");
        let p = &state.covariance;
        prop_assert!(p.iter().all(|v| v.is_finite()));
        prop_assert_eq!(p, &p.transpose());
        prop_assert!(semi_definite(p), "{:?}", p.symmetric_eigenvalues());
        // The pose-level smoother (the whole-state one is for radio logs).
        let smoothed = smooth(&events, || TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone())).unwrap();
        for e in &smoothed.estimates {
            prop_assert!(e.pose.position.coords.iter().all(|v| v.is_finite()));
            prop_assert!(e.covariance.is_none_or(|c| c.iter().all(|v| v.is_finite()) && (0..4).all(|k| c[(k, k)] >= 0.0)));
            prop_assert!(e.covariance.is_none_or(|c| c == c.transpose()), "not symmetric: {:?}", e.covariance);
        }
        let radio = TightEkfConfig { speed_of_sound: 299_792_458.0, estimate_alpha: false, ..TightEkfConfig::default() };
        let smoothed = smooth_states(&events, || TightEkf::new(radio, &scenario.transmitters, scenario.body.clone())).unwrap();
        for e in &smoothed.estimates {
            prop_assert!(e.pose.position.coords.iter().all(|v| v.is_finite()));
            prop_assert!(e.covariance.is_none_or(|c| c.iter().all(|v| v.is_finite()) && (0..4).all(|k| c[(k, k)] >= 0.0)));
            prop_assert!(e.covariance.is_none_or(|c| c == c.transpose()), "not symmetric: {:?}", e.covariance);
        }
    }

    /// A start never fits one motion across a gap longer than `max_gap`: a
    /// lone firing long before the rest (found by the filters' fuzz target,
    /// 10¹¹³ s) made the start's covariance 10¹⁰⁸ m², and the smoother NaN.
    #[test]
    fn starts_never_span_a_gap(gap in decades(1..300)) {
        let scenario = Scenario::paper(0.5);
        let firings: Vec<_> = scenario.simulate(4).unwrap().take(40).collect();
        let lone = delayed(&firings[0].event, -gap);
        let mut filter = TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone()).unwrap();
        filter.update(&lone).unwrap();
        for firing in &firings {
            filter.update(&firing.event).unwrap();
        }
        let estimate = filter.estimate().expect("started");
        let c = estimate.covariance.unwrap();
        prop_assert!(c[(0, 0)] < 1.0 && c[(1, 1)] < 1.0, "{c}");
        let truth = firings.last().unwrap().truth.pose.position;
        prop_assert!((estimate.pose.position - truth).norm() < 0.2, "{estimate:?}");
        let events: Vec<MeasurementEvent> = std::iter::once(lone).chain(firings.iter().map(|f| f.event)).collect();
        let smoothed = smooth(&events, || TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone())).unwrap();
        prop_assert!(smoothed.estimates.iter().all(|e| e.pose.position.coords.iter().all(|v| v.is_finite())));
    }

    /// Detectors see the same arrival at any sample scale up to
    /// `MAX_SAMPLE` (no square overflows or underflows), and refuse a window
    /// holding a sample beyond it (at 1e154 the matched filter's envelope
    /// overflowed and it reported an arrival 0.26 ms early).
    #[test]
    fn detectors_are_scale_free_up_to_their_bound(
        scale in decades(-80..98),
        delay in 2e-3..7e-3f64,
        beyond in decades(100..308),
        at in 0usize..10_000,
    ) {
        use rand::SeedableRng;
        use usat::signal::{ArrivalDetector, EnvelopeDetector, MatchedFilter, PeriodDetector, ThresholdDetector};
        let channel = usat::sim::Channel { noise_sigma: 1e-4, adc: None, ..usat::sim::Channel::default() };
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        let mut window = vec![0.0; 10_000];
        channel.synthesize_amplitude(delay, 0.1, 0.0, &mut rng, &mut window);
        let scaled: Vec<f64> = window.iter().map(|x| x * scale).collect();
        let mut spiked = window.clone();
        spiked[at] = beyond;
        scale_free(&MatchedFilter::default(), &window, &scaled, &spiked)?;
        scale_free(&EnvelopeDetector::default(), &window, &scaled, &spiked)?;
        scale_free(&PeriodDetector::default(), &window, &scaled, &spiked)?;
        // The threshold detector's level is absolute (in the samples' unit):
        // only the refusal applies to it.
        let refused = matches!(ThresholdDetector::default().detect(&spiked), Err(Error::SampleTooLarge { .. }));
        prop_assert!(refused);
    }
}

/// `event`, emitted `gap` seconds later.
fn delayed(event: &MeasurementEvent, gap: f64) -> MeasurementEvent {
    let mut moved = MeasurementEvent::new(
        event.emitted_at() + gap,
        event.transmitter(),
        event.receiver_count(),
    )
    .unwrap();
    for (j, r) in event.ranges().iter().enumerate() {
        if let Some(d) = r {
            moved.set_range(j, *d).unwrap();
        }
    }
    moved
}

/// Whether `p`'s smallest eigenvalue is above `−1e-9` of its largest.
fn semi_definite(p: &nalgebra::DMatrix<f64>) -> bool {
    let eigenvalues = p.clone().symmetric_eigen().eigenvalues;
    p.iter().all(|v| v.is_finite())
        && p == &p.transpose()
        && eigenvalues.min() >= -1e-9 * eigenvalues.max().max(0.0)
}

proptest! {
    /// Any settings the filters accept, with a gap anywhere in the ranges,
    /// leave the covariance symmetric positive semi-definite after every
    /// step, in either update form, at any propagation speed from 100 m/s,
    /// with ranges as sharp as the filter's σ
    /// (down to 10⁻¹² m). Updates that shrank a variance more than 10¹⁰
    /// times left eigenvalues down to −1.2e-9 of the largest (σ = 10⁻¹² m
    /// at 1 m/s), and process noise densities of 10⁶–10¹² (now refused)
    /// broke it outright.
    #[test]
    fn covariances_stay_positive_semidefinite(
        noise in prop::collection::vec(prop_oneof![decades(-6..1), Just(usat::settings::MAX_NOISE_DENSITY)], 7),
        range_sigma in decades(-12..-2),
        speed_of_sound in decades(2..9),
        max_gap in decades(-2..3),
        gap in decades(-3..4),
        at in 1usize..120,
        standard in any::<bool>(),
        speed in 0.0..1.0f64,
    ) {
        use usat::track::CovarianceUpdate;
        let form = if standard { CovarianceUpdate::Standard } else { CovarianceUpdate::Joseph };
        let mut scenario = Scenario::paper(speed);
        scenario.noise.range_sigma = range_sigma;
        let firings: Vec<MeasurementEvent> = scenario.simulate(5).unwrap().take(120).map(|f| f.event).collect();
        let events: Vec<MeasurementEvent> = firings
            .iter()
            .enumerate()
            .map(|(k, e)| if k >= at { delayed(e, gap) } else { *e })
            .collect();
        let config = TightEkfConfig {
            range_sigma,
            speed_of_sound,
            acceleration_noise: noise[0],
            yaw_acceleration_noise: noise[1],
            heading_noise: noise[2],
            position_noise: noise[3],
            vertical_noise: noise[4],
            alpha_noise: noise[5],
            manoeuvre_speed_sigma: noise[6] * usat::settings::MAX_RATE / usat::settings::MAX_NOISE_DENSITY,
            max_gap: max_gap.min(usat::settings::MAX_DURATION),
            covariance_update: form,
            ..TightEkfConfig::default()
        };
        let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        for event in &events {
            let _ = filter.update(event);
            if let Some(state) = filter.state() {
                prop_assert!(semi_definite(&state.covariance), "{:?}", state.covariance.symmetric_eigenvalues());
            }
        }
        let paper = PaperEkfConfig {
            measurement: usat::track::PaperMeasurementNoise { range: range_sigma.max(1e-6), ..PaperEkfConfig::default().measurement },
            process: usat::track::PaperProcessNoise {
                position: noise[0],
                heading: noise[1].min(std::f64::consts::PI),
                alpha: noise[2].min(1.0),
                speed: noise[3].min(usat::settings::MAX_RATE),
            },
            covariance_update: form,
            ..PaperEkfConfig::default().with_firing_interval(scenario.firing_interval)
        };
        let mut filter = PaperEkf::new(paper, &scenario.transmitters, scenario.body.clone()).unwrap();
        for (k, firing) in scenario.simulate(5).unwrap().take(120).enumerate() {
            let firing = if k >= at {
                usat::sim::SimulatedFiring { event: delayed(&firing.event, gap), ..firing }
            } else {
                firing
            };
            let _ = firing.feed(&mut filter);
            if let Some((_, p)) = filter.state() {
                let p = nalgebra::DMatrix::from_fn(6, 6, |i, j| p[(i, j)]);
                prop_assert!(semi_definite(&p), "{:?}", p.symmetric_eigenvalues());
            }
        }
    }
}

proptest! {
    /// Every setting with a physical bound refuses a value beyond it: the
    /// covariance broke with process noise densities of 10⁷ (accepted
    /// before), and a propagation speed of 10⁻¹⁰ m/s made flight times of
    /// 10¹⁰ s.
    #[test]
    fn settings_beyond_their_bounds_are_refused(over in decades(-6..300), which in 0usize..26) {
        use usat::settings::{MAX_ANGLE, MAX_DURATION, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, MIN_INTERVAL, PROPAGATION_SPEEDS};
        use usat::track::{GyroSettings, MotionMix, OdometrySettings};
        let above = |bound: f64| bound * (1.0 + over);
        let t = TightEkfConfig::default();
        let p = PaperEkfConfig::default();
        let gyro = GyroSettings::default();
        let odometry = OdometrySettings::default();
        let refused = match which {
            0 => TightEkfConfig { acceleration_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            1 => TightEkfConfig { yaw_acceleration_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            2 => TightEkfConfig { heading_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            3 => TightEkfConfig { position_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            4 => TightEkfConfig { vertical_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            5 => TightEkfConfig { alpha_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            6 => TightEkfConfig { sideslip_noise: above(MAX_NOISE_DENSITY), ..t }.validate(),
            7 => TightEkfConfig { sideslip_prior_sigma: above(MAX_ANGLE), ..t }.validate(),
            8 => TightEkfConfig { alpha_prior_sigma: above(MAX_RATIO), ..t }.validate(),
            9 => TightEkfConfig { speed_prior_sigma: above(MAX_RATE), ..t }.validate(),
            10 => TightEkfConfig { manoeuvre_speed_sigma: above(MAX_RATE), ..t }.validate(),
            11 => TightEkfConfig { max_gap: above(MAX_DURATION), ..t }.validate(),
            12 => TightEkfConfig { speed_of_sound: above(PROPAGATION_SPEEDS.1), ..t }.validate(),
            13 => TightEkfConfig { speed_of_sound: PROPAGATION_SPEEDS.0 / (1.0 + over), ..t }.validate(),
            14 => TightEkfConfig { pair_bias: Some(PairBiasSettings { sigma: 0.01, correlation_time: above(MAX_DURATION) }), ..t }.validate(),
            15 => TightEkfConfig { gyro: Some(GyroSettings { noise_density: above(MAX_NOISE_DENSITY), ..gyro }), ..t }.validate(),
            16 => TightEkfConfig { gyro: Some(GyroSettings { bias_sigma: above(MAX_RATE), ..gyro }), ..t }.validate(),
            17 => TightEkfConfig { gyro: Some(GyroSettings { sample_rate: above(1.0 / MIN_INTERVAL), ..gyro }), ..t }.validate(),
            18 => TightEkfConfig { odometry: Some(OdometrySettings { speed_sigma: above(MAX_RATE), ..odometry }), ..t }.validate(),
            19 => TightEkfConfig { odometry: Some(OdometrySettings { speed_scale_sigma: above(MAX_RATIO), ..odometry }), ..t }.validate(),
            20 => TightEkfConfig { odometry: Some(OdometrySettings { interval: MIN_INTERVAL / (1.0 + over), ..odometry }), ..t }.validate(),
            21 => PaperEkfConfig { firing_interval: MIN_INTERVAL / (1.0 + over), ..p }.validate(),
            22 => PaperEkfConfig { firing_interval: above(MAX_DURATION), ..p }.validate(),
            23 => TightEkfConfig { motion_mix: Some(MotionMix { smooth_ratio: above(1.0), ..MotionMix::default() }), ..t }.validate(),
            24 => TightEkfConfig { motion_mix: Some(MotionMix { mean_sojourn: above(MAX_DURATION), ..MotionMix::default() }), ..t }.validate(),
            _ => PaperEkfConfig { process: usat::track::PaperProcessNoise { position: above(MAX_NOISE_DENSITY), ..p.process }, ..p }.validate(),
        };
        prop_assert!(matches!(refused, Err(Error::InvalidSetting { .. })), "{which}: {refused:?}");
    }
}

proptest! {
    /// Both smoothers give one estimate per epoch at most, labelled with
    /// that epoch's emission time, in strictly increasing time: with an
    /// epoch whose ranges are all gated out (the smoothers used to repeat
    /// the previous estimate under its time, or its own time twice), and a
    /// reading between two events of one firing time (which made two
    /// epochs of one time).
    #[test]
    fn smoothers_label_each_epoch_once(wild in 3usize..60, split in 3usize..60, off in 1.0..50.0f64) {
        use usat::track::{GyroSettings, smooth_inputs, smooth_states_inputs};
        use usat::{Input, input::Gyro};
        let scenario = Scenario::paper(0.5);
        let events: Vec<MeasurementEvent> = scenario.simulate(9).unwrap().take(64).map(|f| f.event).collect();
        let mut inputs: Vec<Input> = Vec::new();
        for (k, event) in events.iter().enumerate() {
            let mut event = *event;
            if k == wild {
                for j in 0..event.receiver_count() {
                    if let Some(d) = event.ranges()[j] {
                        event.set_range(j, d + off).unwrap();
                    }
                }
            }
            if k == split {
                // The firing's receivers in two events, a gyro reading between.
                let (mut first, mut second) = (event, event);
                first.clear_range(0);
                second.clear_range(1);
                inputs.push(Input::Ranges(first));
                inputs.push(Input::Gyro(Gyro::new(event.emitted_at(), 0.0).unwrap()));
                inputs.push(Input::Ranges(second));
            } else {
                inputs.push(Input::Ranges(event));
            }
        }
        let epoch_times: Vec<f64> = events.iter().map(|e| e.emitted_at()).collect();
        let config = TightEkfConfig { gyro: Some(GyroSettings::default()), ..TightEkfConfig::default() };
        let radio = TightEkfConfig { speed_of_sound: 299_792_458.0, estimate_alpha: false, ..config };
        let (transmitters, body) = (&scenario.transmitters, &scenario.body);
        let filtered = smooth_inputs(&inputs, || TightEkf::new(config, transmitters, body.clone())).unwrap();
        let whole = smooth_states_inputs(&inputs, || TightEkf::new(radio, transmitters, body.clone())).unwrap();
        for smoothed in [filtered, whole] {
            for pair in smoothed.estimates.windows(2) {
                prop_assert!(pair[0].time < pair[1].time, "{} then {}", pair[0].time, pair[1].time);
            }
            for e in &smoothed.estimates {
                prop_assert!(epoch_times.contains(&e.time), "{} is no epoch's time", e.time);
            }
        }
    }
}

/// Two problems the property above found, as they were found: exact
/// ranges the solver used to answer with `Ok` fixes that missed them (187 m
/// residual with a doubled transmitter at a known height; 5 mm residual and
/// 3.7 m off with four transmitters). Each has an exact solution, and the
/// solver now finds one.
#[test]
fn least_squares_finds_the_fitting_point() {
    let doubled = [
        Transmitter::new(
            1,
            -1.1914960560626509,
            4.127458799446586,
            -0.13491368988378705,
        ),
        Transmitter::new(
            2,
            -1.3389279356588424,
            -0.7980608418008028,
            -1.5646308369488273,
        ),
        Transmitter::new(
            3,
            -1.1914960560626509,
            4.127458799446586,
            -0.13491368988378705,
        ),
    ];
    let at = Point3::new(-0.4764363470974935, -4.6394082048181495, 1.4780836610976653);
    let tilted = [
        Transmitter::new(
            1,
            -2.440528081333031,
            3.6146235721572566,
            1.3126130186981042,
        ),
        Transmitter::new(
            2,
            3.4697902282435535,
            -3.772676951266851,
            -2.9274581035817286,
        ),
        Transmitter::new(
            3,
            -1.6587155556984956,
            -3.0257858890159017,
            1.1614295879102308,
        ),
        Transmitter::new(
            4,
            -2.2246178827532526,
            -4.402642791087537,
            1.671488222586511,
        ),
    ];
    let under = Point3::new(-2.486760754155024, 3.6041445246260118, -1.009556044818766);
    for (layout, truth, known_height) in
        [(&doubled[..], at, Some(at.z)), (&tilted[..], under, None)]
    {
        let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        let solver = LeastSquares {
            range_sigma: 1e-9,
            side: Side::Above,
            known_height,
            ..LeastSquares::default()
        };
        let fix = solver.solve(layout, &ranges).unwrap();
        assert!(fix.residual_rms < 1e-8, "{fix:?}");
    }
    // A σ far below rounding: exact ranges still fit (the gate took σ as
    // given and refused them: a residual of 4e-16 m against 1e-29 m).
    let layout = usat::geometry::paper_layout_sloped();
    for k in 0..100 {
        let truth = Point3::new(
            0.5 + 0.04 * k as f64,
            4.5 - 0.037 * k as f64,
            0.003 * k as f64,
        );
        let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        for range_sigma in [1e-30, 1e-20] {
            let solver = LeastSquares {
                range_sigma,
                ..LeastSquares::default()
            };
            let fix = solver.solve(&layout, &ranges);
            assert!(fix.is_ok(), "{truth}: {fix:?}");
        }
    }
}

/// A layout the solvers' fuzz target found: doubled, nearly doubled and
/// stacked transmitters, exact ranges and σ = 5e-12 m. `Geometric`'s
/// ill-conditioned triples disagreed by 88 µm and it returned `Ok` 46 µm
/// off a range; now a fix that misfits beyond its gate is an error.
#[test]
fn geometric_fixes_fit_their_ranges_or_are_errors() {
    let (a, b, c) = (-3.254901960784313, -0.8235294117647065, -0.3019607843137253);
    let layout = [
        Transmitter::new(0, a, a, c),
        Transmitter::new(1, a, a, c),
        Transmitter::new(2, a, a, 0.6705882352941175),
        Transmitter::new(3, b, b, 0.6705882352941175),
        Transmitter::new(4, -3.2549018164293138, a, c),
        Transmitter::new(5, 9.999999213032424, 10.0, 5.0),
        Transmitter::new(6, 10.0, 10.0, 5.0),
        Transmitter::new(7, -3.203125003074092, a, c),
    ];
    let truth = Point3::new(a, b, 0.6705882352941175);
    let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
    for side in [Side::Above, Side::Below] {
        let solver = Geometric {
            range_sigma: 5.129411764705882e-12,
            side,
            ..Geometric::default()
        };
        match solver.solve(&layout, &ranges) {
            Ok(fix) => assert!(fix.residual_rms < 1e-9, "{fix:?}"),
            Err(e) => assert!(matches!(e, Error::RangesDoNotFit { .. }), "{e:?}"),
        }
    }
}

/// A layout the solvers' fuzz target found: three transmitters within
/// 7 cm of one another (condition number 2500). The inverse-matrix method
/// solved its normal equations, squaring that, and missed exact ranges by
/// 12 µm; a step of iterative refinement brings it to rounding.
#[test]
fn inverse_matrix_fixes_fit_exact_ranges() {
    let layout = [
        Transmitter::new(0, -7.505370019354245, 0.0, -0.9687503832319635),
        Transmitter::new(1, 9.95544328818923, 10.0, 5.0),
        Transmitter::new(2, 10.0, 10.0, 5.0),
        Transmitter::new(3, 10.0, 9.936828613266542, 5.0),
    ];
    let truth = Point3::new(10.0, -7.031250003965397, 2.37814030921509);
    let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
    let fix = InverseMatrix::default().solve(&layout, &ranges).unwrap();
    assert!((fix.position - truth).norm() < 1e-9, "{fix:?}");
}

/// A typo in any entry of a setup file is refused, not ignored: the
/// `[[transmitter]]` and `[[receiver]]` entries took unknown keys.
#[test]
fn setup_entries_refuse_unknown_keys() {
    let sample = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/sample/setup.toml"
    ))
    .unwrap();
    assert!(usat::setup::Setup::from_toml(&sample).is_ok());
    for (entry, typo) in [
        (
            "position = [0.0, 0.0, 2.8]",
            "position = [0.0, 0.0, 2.8]\nheigth = 2.8",
        ),
        (
            "offset = [-0.4425, -0.4075, 0.0]",
            "offset = [-0.4425, -0.4075, 0.0]\nofset = 0.1",
        ),
        ("kind = \"tight\"", "kind = \"tight\"\nrange_sigma = 0.006"),
        ("hold_s = 1.0", "hold_s = 1.0\nhold = 2.0"),
        (
            "temperature_c = 20.0",
            "temperature_c = 20.0\ntemperature = 25.0",
        ),
    ] {
        let text = sample.replacen(entry, typo, 1);
        assert_ne!(text, sample);
        assert!(
            usat::setup::Setup::from_toml(&text).is_err(),
            "{typo} was taken"
        );
    }
}

#[test]
fn detector_settings_refuse_overflowing_sample_counts() {
    let settings = usat::signal::DetectorSettings {
        noise_samples: usize::MAX,
        ..usat::signal::DetectorSettings::default()
    };
    assert!(settings.validate().is_err());
}

#[test]
fn writers_refuse_events_without_ids() {
    let model = usat::RangeEquation::new(343.0, 0.0).unwrap();
    let mut event = MeasurementEvent::new(0.5, 3, 1).unwrap();
    event.set_range(0, 2.0).unwrap();
    let mut out = Vec::new();
    let written = usat::replay::write_arrivals(&[event], &[1], &[1], &model, &mut out);
    assert_eq!(
        written.map_err(|e| e.kind()),
        Err(std::io::ErrorKind::InvalidInput)
    );
}
