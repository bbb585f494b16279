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
    // (`usat consistency`); the pair biases' common part (24 pairs of
    // 60 mm, wandering over 1 s) limits it to a few millimetres by 10 s.
    let error = (squared / seeds.count() as f64).sqrt();
    assert!(error <= 0.010, "offset learnt to {error} m");
}

/// The paper's room, the body standing 5 s before it moves at 0.4 m/s,
/// with the ranges corrupted by `corrupt`: the mean NEES of (x, y, z, ψ)
/// and the position RMS from 1 s after the set-off, over eight seeds, and
/// the noise one run learnt.
fn consistency(
    corrupt: impl Fn(&mut Scenario),
    learn: bool,
) -> (f64, f64, Option<usat::LearntNoise>) {
    let mut scenario = Scenario::paper(0.4);
    scenario.start_time = -5.0;
    corrupt(&mut scenario);
    let config = usat::TightEkfConfig {
        noise_learning: learn.then(usat::NoiseLearning::default),
        ..usat::TightEkfConfig::default()
    };
    let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
    let traces = ErrorTrace::runs(&scenario, 1..=8, make).unwrap();
    let nees = mean_over(&traces, |t| t.mean_nees(1.0, f64::INFINITY)).unwrap();
    let rms = mean_over(&traces, |t| t.position_rms(1.0, f64::INFINITY)).unwrap();
    let mut filter = make().unwrap();
    ErrorTrace::run(&scenario, 1, &mut filter).unwrap();
    (nees, rms, filter.learnt_noise())
}

/// Ranges three times noisier than the settings say: the filter learns
/// their σ (to within 15 % of 18 mm), its NEES is that of a consistent
/// filter, and it tracks as well as one told the noise. Without learning,
/// the gate throws most ranges away and the σ claimed is a tenth of the
/// error.
#[test]
fn noise_heavier_than_configured_is_learnt() {
    let heavier = |s: &mut Scenario| s.noise.range_sigma = 0.018;
    let (nees, rms, learnt) = consistency(heavier, true);
    let (nees_fixed, rms_fixed, _) = consistency(heavier, false);
    let sigma = learnt.unwrap().range_sigma;
    // Measured (8 seeds): NEES 5.2, σ 16.6 mm, RMS 10.8 mm; not learnt:
    // NEES 92, RMS 28 mm.
    assert!((sigma / 0.018 - 1.0).abs() < 0.15, "σ {sigma} m learnt");
    assert!((2.5..6.0).contains(&nees), "NEES {nees}");
    assert!(
        nees_fixed > 20.0 && rms < 0.5 * rms_fixed,
        "{rms} m against {rms_fixed} m"
    );
}

/// A 6 mm error per pair that wanders over 1 s: the filter finds the
/// ranges correlated (a wandering factor above 2) and claims a σ that
/// covers its error while moving, where without learning its NEES is
/// four times too large. Noise as configured is left as it is.
#[test]
fn a_wandering_error_is_found_and_white_noise_left_alone() {
    let wandering = |s: &mut Scenario| s.noise.correlated_sigma = 0.006;
    let (nees, _, learnt) = consistency(wandering, true);
    let (nees_fixed, _, _) = consistency(wandering, false);
    // Measured (8 seeds): NEES 3.7, factor 5.2; not learnt: NEES 21;
    // white noise, NEES 3.7, λ 1.02.
    assert!(learnt.unwrap().wandering > 2.0, "{learnt:?}");
    assert!((2.5..6.0).contains(&nees), "NEES {nees}");
    assert!(nees_fixed > 10.0, "NEES {nees_fixed} not learnt");
    let (nees_white, _, white) = consistency(|_| {}, true);
    let white = white.unwrap();
    assert!(white.wandering == 1.0 && white.scale < 1.1, "{white:?}");
    assert!((2.5..5.0).contains(&nees_white), "NEES {nees_white}");
}

/// One receiver on the six-transmitter room's 0.5 m/s arc at 0.4 rad/s,
/// the height known, with the sensors `fit` gives the scenario and the
/// filter: the position RMS over four seeds, and the filter of one run.
fn arc(fit: impl Fn(&mut Scenario, &mut usat::TightEkfConfig)) -> (f64, TightEkf) {
    use usat::sim::cases;
    let six = Setup::from_toml(include_str!("../data/rooms/six_transmitters_s_path.toml")).unwrap();
    let mut arc = six.scenario().unwrap().unwrap();
    arc.trajectory = usat::sim::Trajectory::Arc {
        start: usat::geometry::Pose::new(2.5, 1.5, 0.0, 0.0),
        speed: 0.5,
        yaw_rate: 0.4,
    };
    arc.end_time = 15.0;
    let floor = arc.trajectory.state_at(0.0).pose.position.z;
    let mut scenario = cases::one_receiver(arc);
    let mut config = usat::TightEkfConfig {
        known_height: Some(floor),
        ..six.tight_config().unwrap()
    };
    fit(&mut scenario, &mut config);
    let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
    let traces = ErrorTrace::runs(&scenario, 1..=4, make).unwrap();
    let rms = mean_over(&traces, |t| {
        t.position_rms(f64::NEG_INFINITY, f64::INFINITY)
    })
    .unwrap();
    let mut filter = make().unwrap();
    ErrorTrace::run(&scenario, 1, &mut filter).unwrap();
    (rms, filter)
}

/// [`arc`] with wheels whose yaw rate reads `yaw_rate_scale` times the
/// truth (`None`: no wheels), and what the ranges said of them.
fn arc_with_wheels(yaw_rate_scale: Option<f64>) -> (f64, Option<[usat::track::Verdict; 2]>) {
    let (rms, filter) = arc(|scenario, config| {
        if let Some(scale) = yaw_rate_scale {
            scenario.sensors.odometry = Some(usat::sim::SimulatedOdometry {
                yaw_rate_scale: scale - 1.0,
                ..usat::sim::SimulatedOdometry::default()
            });
            config.odometry = Some(usat::track::OdometrySettings::default());
        }
    });
    (rms, filter.odometry_verdicts())
}

/// Wheels whose yaw rate has the wrong sign and twice the scale track no
/// worse than ranges alone (trusted, they made it four times worse),
/// and the filter says which channel disagrees and how; wheels of twice
/// the scale track within 1.2× of correct ones, the scale learnt. Correct
/// wheels are judged to agree.
#[test]
fn wheels_that_contradict_the_ranges_are_found() {
    use usat::track::Verdict;
    let (alone, _) = arc_with_wheels(None);
    let (correct, verdicts) = arc_with_wheels(Some(1.1));
    assert!(
        matches!(verdicts, Some([_, Verdict::Agrees { .. }])),
        "{verdicts:?}"
    );
    let (flipped, verdicts) = arc_with_wheels(Some(-2.0));
    let Some([_, Verdict::Contradicts { scale }]) = verdicts else {
        panic!("{verdicts:?}");
    };
    assert!(scale < -1.5, "scale {scale}");
    let (doubled, verdicts) = arc_with_wheels(Some(2.0));
    let Some([_, Verdict::Contradicts { scale }]) = verdicts else {
        panic!("{verdicts:?}");
    };
    assert!(scale > 1.6, "scale {scale}");
    // Measured (4 seeds): ranges alone 7.5 mm, correct wheels 5.4 mm,
    // flipped and doubled 5.3 mm, doubled 5.3 mm.
    assert!(flipped <= alone, "{flipped} m against {alone} m alone");
    assert!(doubled <= 1.2 * correct, "{doubled} m against {correct} m");
    assert!(correct < alone, "{correct} m against {alone} m alone");
}

/// [`arc`] with a gyro reading `scale` times the yaw rate, checked or
/// trusted as read, and what the ranges said of it.
fn arc_with_gyro(scale: f64, checked: bool) -> (f64, Option<usat::track::Verdict>) {
    let (rms, filter) = arc(|scenario, config| {
        scenario.sensors.gyro = Some(usat::sim::SimulatedGyro {
            scale: scale - 1.0,
            ..usat::sim::SimulatedGyro::default()
        });
        config.gyro = Some(usat::GyroSettings {
            checked,
            ..usat::GyroSettings::default()
        });
    });
    (rms, filter.gyro_verdict())
}

/// A gyro mounted upside down (its sign flipped) tracks no worse than
/// ranges alone, where trusted it makes the track worse, and the filter
/// says it contradicts the ranges with a scale near −1; a gyro reading
/// twice the rate is found the same way and tracks within 1.2× of a
/// correct one. A correct gyro is judged to agree.
#[test]
fn a_gyro_that_contradicts_the_ranges_is_found() {
    use usat::track::Verdict;
    let (alone, _) = arc_with_wheels(None);
    let (correct, verdict) = arc_with_gyro(1.0, true);
    assert!(
        matches!(verdict, Some(Verdict::Agrees { .. })),
        "{verdict:?}"
    );
    let (flipped, verdict) = arc_with_gyro(-1.0, true);
    let Some(Verdict::Contradicts { scale }) = verdict else {
        panic!("{verdict:?}");
    };
    assert!((scale + 1.0).abs() < 0.2, "scale {scale}");
    let (trusted, _) = arc_with_gyro(-1.0, false);
    let (doubled, verdict) = arc_with_gyro(2.0, true);
    let Some(Verdict::Contradicts { scale }) = verdict else {
        panic!("{verdict:?}");
    };
    assert!((scale - 2.0).abs() < 0.3, "scale {scale}");
    // Measured (4 seeds): ranges alone 7.5 mm, a right gyro 6.8 mm (6.2
    // trusted as read), flipped 6.7 mm (40.5 trusted), doubled 6.7 mm.
    assert!(flipped <= alone, "{flipped} m against {alone} m alone");
    assert!(
        trusted > alone,
        "trusted: {trusted} m against {alone} m alone"
    );
    assert!(doubled <= 1.2 * correct, "{doubled} m against {correct} m");
    assert!(correct < alone, "{correct} m against {alone} m alone");
}

/// The trolley analog with its height not given: its anchors lie 8 cm
/// above its tags, in their plane as the ranges see it. The filter says the
/// height cannot be told, and reports a height σ that covers the height's
/// error (a z NEES of at most 2 over four seeds, measured 0.61; 78 before,
/// on seed 1 over 40 s).
/// Rooms whose transmitters are not one plane are not flagged.
#[test]
fn a_height_the_layout_cannot_tell_is_said_and_its_sigma_covers_the_error() {
    use usat::Estimator;
    let (mut setup, mut scenario) = trolley(0.0);
    setup.filter.known_height_m = None;
    scenario.end_time = 10.0;
    let config = setup.tight_config().unwrap();
    let (mut squared, mut n) = (0.0, 0);
    for seed in 1..=4 {
        let mut filter =
            TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        for firing in scenario.simulate(seed).unwrap() {
            if let Some(e) = filter.update(&firing.event).unwrap() {
                let truth = scenario.trajectory.state_at(e.time).pose.position;
                let variance = e.covariance.unwrap()[(2, 2)];
                squared += (e.pose.position.z - truth.z).powi(2) / variance;
                n += 1;
            }
        }
        let sigma = filter.unobservable_height().expect("flagged");
        // A pose asked for ahead carries the same σ.
        let ahead = filter.estimate().unwrap().time + 0.05;
        let predicted = filter.pose_at(ahead).unwrap().covariance.unwrap()[(2, 2)];
        assert!(predicted >= sigma * sigma, "seed {seed}: {predicted}");
    }
    let nees = squared / f64::from(n);
    assert!(nees <= 2.0, "z NEES {nees}");
    // The smoothers report the height no surer: both passes are blind to it.
    let events: Vec<_> = scenario.simulate(1).unwrap().map(|f| f.event).collect();
    let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
    let floor = {
        let mut filter = make().unwrap();
        for event in &events {
            usat::Estimator::update(&mut filter, event).unwrap();
        }
        filter.unobservable_height().unwrap()
    };
    for smoothed in [
        usat::track::smooth_rts(&events, make).unwrap(),
        usat::track::smooth_states(&events, make).unwrap(),
    ] {
        for estimate in &smoothed.estimates {
            let variance = estimate.covariance.unwrap()[(2, 2)];
            assert!(variance >= floor * floor, "{variance} against {floor}²");
        }
    }
    let paper = Scenario::paper(0.5);
    let mut filter = TightEkf::new(
        usat::TightEkfConfig::default(),
        &paper.transmitters,
        paper.body.clone(),
    )
    .unwrap();
    for firing in paper.simulate(1).unwrap() {
        filter.update(&firing.event).unwrap();
    }
    assert_eq!(filter.unobservable_height(), None);
}

/// The trolley analog left standing twice for 10 s on its loop (the
/// setup's `stops_s`): its position while standing is no worse than while
/// it moves, and the heading, which standing leaves to the tags' 0.3 m
/// spread alone (the sideslip model's course no longer helps), is as
/// close to the σ the filter claims for it as while moving.
#[test]
fn standing_is_no_worse_than_moving() {
    let text = TROLLEY.replace(
        "[simulation]\n",
        "[simulation]\nstops_s = [[12.0, 10.0], [32.0, 10.0]]\n",
    );
    let setup = Setup::from_toml(&text).unwrap();
    let mut scenario = setup.scenario().unwrap().unwrap();
    scenario.end_time = 50.0;
    let standing = |t: f64| (12.0..22.0).contains(&t) || (32.0..42.0).contains(&t);
    let config = setup.tight_config().unwrap();
    let traces = ErrorTrace::runs(&scenario, 1..=6, || {
        TightEkf::new(config, &scenario.transmitters, scenario.body.clone())
    })
    .unwrap();
    // Squared position error, squared heading error and heading variance,
    // summed while standing [0] and while moving [1].
    let mut sums = [[0.0; 3]; 2];
    let mut counts = [0.0; 2];
    for point in traces.iter().flat_map(|t| t.between(5.0, 50.0)) {
        let phase = usize::from(!standing(point.time));
        sums[phase][0] += point.position_error.powi(2);
        sums[phase][1] += point.heading_error.powi(2);
        sums[phase][2] += point.heading_variance.unwrap();
        counts[phase] += 1.0;
    }
    let rms = |phase: usize, k: usize| (sums[phase][k] / counts[phase]).sqrt();
    let (stood, moved) = (rms(0, 0), rms(1, 0));
    // Measured (these 6 seeds): 19.8 mm standing, 28.0 mm moving; over 20
    // (`usat consistency`) 16.6 and 25.2 mm.
    assert!(stood <= moved, "standing {stood} m, moving {moved} m");
    // The heading error over its claimed σ, standing and moving; measured
    // 1.14 and 1.12 (over 20 seeds 4.46° against 3.84°, 4.07° against 3.61°).
    let (stood, moved) = (rms(0, 1) / rms(0, 2), rms(1, 1) / rms(1, 2));
    assert!(
        stood <= 1.1 * moved,
        "heading error / σ: standing {stood}, moving {moved}"
    );
}

/// The paper's ultrasonic room with every range 0.1 m long, the offset
/// learnt as a state (off by default for ultrasound: learning one that is
/// not there costs what the bound says it must): the position is within
/// 1.25× of the bound of an estimator that knows the path and not the
/// offset, where the filter without the state is ten times off, and the
/// offset is learnt to 10 mm by the run's end, its σ covering the error.
#[test]
fn an_ultrasonic_delay_is_learnt_as_the_bound_allows() {
    use usat::Estimator;
    use usat::bound::PathBound;
    let learning = usat::TightEkfConfig {
        range_offset: Some(usat::RangeOffsetSettings::default()),
        ..usat::TightEkfConfig::default()
    };
    for speed in [0.0, 1.0] {
        let mut scenario = Scenario::paper(speed);
        scenario.noise.range_bias = 0.1;
        let seeds = 1..=8;
        let rms = |config: usat::TightEkfConfig| {
            let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
            let traces = ErrorTrace::runs(&scenario, seeds.clone(), make).unwrap();
            mean_over(&traces, |t| t.position_rms(0.0, f64::INFINITY)).unwrap()
        };
        let bound = PathBound {
            offset_prior_sigma: Some(usat::RangeOffsetSettings::default().prior_sigma),
            ..PathBound::default()
        };
        let mut bounds = 0.0;
        for seed in seeds.clone() {
            let along = bound.along(&scenario, seed).unwrap();
            let times = along.points().iter().map(|p| p.time).filter(|t| *t >= 0.0);
            bounds += along.position_rms(times).unwrap() / 8.0;
        }
        let (learnt, ignored) = (rms(learning), rms(usat::TightEkfConfig::default()));
        // Measured (these 8 seeds): 8.3 mm standing against the bound's
        // 7.7 mm, 7.2 mm at 1 m/s against 8.1 mm (the offset's error is one
        // draw a run: eight runs scatter by a quarter); without the state
        // 75 and 72 mm.
        assert!(
            learnt <= 1.25 * bounds,
            "{speed} m/s: {learnt} m, bound {bounds} m"
        );
        assert!(
            learnt <= 0.2 * ignored,
            "{speed} m/s: {learnt} m, without {ignored} m"
        );
        let mut squared = 0.0;
        for seed in seeds.clone() {
            let mut filter =
                TightEkf::new(learning, &scenario.transmitters, scenario.body.clone()).unwrap();
            for firing in scenario.simulate(seed).unwrap() {
                filter.update(&firing.event).unwrap();
            }
            let (offset, sigma) = filter.state_entry("range_offset").unwrap();
            assert!(
                (offset - 0.1).abs() <= 4.0 * sigma,
                "{offset} m, σ {sigma} m"
            );
            squared += (offset - 0.1).powi(2) / 8.0;
        }
        assert!(
            squared.sqrt() <= 0.010,
            "{speed} m/s: offset to {} m",
            squared.sqrt()
        );
    }
}
