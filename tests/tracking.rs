//! The filters meet the tracking acceptance figures in the paper's scenario,
//! with fixed seeds. Each bound is the figure; the measured values
//! (100 runs, `reproduce_paper`) sit well inside them, so 20 runs' sampling
//! scatter (a few per cent) cannot flip a result.

use usat::sim::{MonteCarlo, RunMetrics, Scenario, Trajectory};
use usat::track::VirtualSensorSource;
use usat::{
    Estimator, Geometric, MotionModel, PaperEkf, PaperEkfConfig, Pose, Snapshot, TightEkf,
    TightEkfConfig,
};

const RUNS: usize = 20;

fn run<E: Estimator>(
    scenario: &Scenario,
    make: impl Fn(&Scenario) -> usat::Result<E> + Sync,
) -> RunMetrics {
    MonteCarlo {
        runs: RUNS,
        first_seed: 500,
        ..MonteCarlo::default()
    }
    .run(scenario, || make(scenario))
    .unwrap()
    .mean
}

fn tight(s: &Scenario) -> usat::Result<TightEkf> {
    TightEkf::new(TightEkfConfig::default(), &s.transmitters, s.body.clone())
}

fn geometric(s: &Scenario) -> usat::Result<Snapshot<Geometric>> {
    Snapshot::new(Geometric::default(), &s.transmitters, s.body.clone())
}

fn paper_ekf(sensors: VirtualSensorSource) -> impl Fn(&Scenario) -> usat::Result<PaperEkf> + Sync {
    move |s| {
        let config = PaperEkfConfig {
            sensors,
            ..PaperEkfConfig::default().with_firing_interval(s.firing_interval)
        };
        PaperEkf::new(config, &s.transmitters, s.body.clone())
    }
}

/// A tight filter with the default settings but `motion`.
fn with_motion(motion: MotionModel) -> impl Fn(&Scenario) -> usat::Result<TightEkf> + Sync {
    move |s| {
        let config = TightEkfConfig {
            motion,
            ..TightEkfConfig::default()
        };
        TightEkf::new(config, &s.transmitters, s.body.clone())
    }
}

/// Position and heading RMS under the bounds, and a consistent filter.
fn assert_tracks(m: &RunMetrics, max_rms: f64, max_heading_deg: f64) {
    assert!(m.position.rms < max_rms, "RMS {} m", m.position.rms);
    assert!(
        m.heading.rms.to_degrees() < max_heading_deg,
        "heading {}°",
        m.heading.rms.to_degrees()
    );
    assert!((2.0..6.0).contains(&m.nees.unwrap()), "NEES {:?}", m.nees);
}

#[test]
fn paper_ekf_beats_the_geometric_method_in_both_sensor_modes() {
    for speed in [0.2, 0.6, 1.0] {
        let scenario = Scenario::paper(speed);
        let geo = run(&scenario, geometric).position.rms;
        for sensors in [
            VirtualSensorSource::Readings,
            VirtualSensorSource::GeometricFixes,
        ] {
            let ekf = run(&scenario, paper_ekf(sensors)).position.rms;
            assert!(
                ekf < geo,
                "v={speed} {sensors:?}: EKF {ekf} vs geometric {geo}"
            );
            if speed == 1.0 {
                assert!(
                    ekf <= 0.02282,
                    "{sensors:?}: {ekf} m vs the paper's 22.82 mm"
                );
            }
        }
    }
}

#[test]
fn tight_filter_removes_the_motion_error() {
    // The same model at rest and at speed: without the copy held at rest,
    // which at rest adds up a standing robot's ranges instead (3.5 mm here
    // with it).
    let moving_model = |s: &Scenario| {
        let config = TightEkfConfig {
            detect_rest: false,
            ..TightEkfConfig::default()
        };
        TightEkf::new(config, &s.transmitters, s.body.clone())
    };
    let rest = run(&Scenario::paper(0.0), moving_model);
    let fast = run(&Scenario::paper(1.0), tight);
    assert!(
        fast.position.rms < 0.008,
        "1 m/s RMS {} m",
        fast.position.rms
    );
    assert!(
        fast.position.rms <= 1.3 * rest.position.rms,
        "{} vs rest {}",
        fast.position.rms,
        rest.position.rms
    );
    assert!(
        fast.heading.rms.to_degrees() < 0.4,
        "heading RMS {}°",
        fast.heading.rms.to_degrees()
    );
}

#[test]
fn tight_filter_rejects_echo_outliers() {
    let clean = Scenario::paper(1.0);
    let mut echoes = clean.clone();
    echoes.noise.outlier_probability = 0.1;
    echoes.noise.outlier_min_excess = 0.3;
    echoes.noise.outlier_max_excess = 3.0;
    let base = run(&clean, tight).position.rms;
    let dirty = run(&echoes, tight).position.rms;
    assert!(dirty <= 1.25 * base, "with echoes {dirty} vs clean {base}");
    // And the gate reports what it rejected.
    let mut filter = tight(&echoes).unwrap();
    let mut total = 0;
    for firing in echoes.simulate(9).unwrap() {
        filter.update(&firing.event).unwrap();
        total += firing.event.ranges().iter().flatten().count();
    }
    let rejected = filter.rejected_ranges() as f64 / total as f64;
    assert!(
        rejected > 0.05 && rejected < 0.2,
        "rejected fraction {rejected}"
    );
}

#[test]
fn turn_rate_model_tracks_a_turn() {
    let mut scenario = Scenario::paper(0.0);
    scenario.trajectory = Trajectory::Arc {
        start: Pose::new(2.5, 1.0, 0.0, 0.0),
        speed: 0.75,
        yaw_rate: 0.5,
    };
    scenario.end_time = 8.0;
    let ctrv = run(&scenario, tight).position.rms;
    assert!(ctrv < 0.010, "turning RMS {ctrv} m");
    let straight = run(&scenario, |s| {
        let config = TightEkfConfig {
            motion: MotionModel::Straight,
            ..TightEkfConfig::default()
        };
        TightEkf::new(config, &s.transmitters, s.body.clone())
    })
    .position
    .rms;
    assert!(
        straight > ctrv,
        "the straight model should do worse on a turn: {straight} vs {ctrv}"
    );
}

#[test]
fn known_height_pins_z_and_does_not_hurt() {
    let scenario = Scenario::paper(1.0);
    let planar = |s: &Scenario| {
        let config = TightEkfConfig {
            known_height: Some(0.0),
            ..TightEkfConfig::default()
        };
        TightEkf::new(config, &s.transmitters, s.body.clone())
    };
    let free = run(&scenario, tight);
    let pinned = run(&scenario, planar);
    assert_eq!(pinned.z.max, 0.0, "z is held at the known height");
    assert!(
        pinned.position.rms <= free.position.rms,
        "{} vs {}",
        pinned.position.rms,
        free.position.rms
    );
}

#[test]
fn irregular_firings_with_jitter_and_stalls_still_track() {
    // ±10 ms jitter on the 60 ms interval and 3 % of intervals stalled by
    // 0.3 s: the filters scale their process noise with the actual interval.
    let mut scenario = Scenario::paper(1.0);
    scenario.timing = usat::sim::FiringTiming {
        jitter: 0.01,
        stall_probability: 0.03,
        stall: 0.3,
    };
    let irregular = run(&scenario, tight);
    let regular = run(&Scenario::paper(1.0), tight);
    assert!(
        irregular.position.rms < 0.010,
        "RMS {} m",
        irregular.position.rms
    );
    assert!(
        irregular.position.rms < 1.5 * regular.position.rms,
        "{} vs {}",
        irregular.position.rms,
        regular.position.rms
    );
    // The stream really is irregular, and strictly increasing (seed 2 has
    // stalls; seed 1 happens to have none).
    let times: Vec<f64> = scenario
        .simulate(2)
        .unwrap()
        .map(|f| f.event.emitted_at())
        .collect();
    let gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(gaps.iter().all(|g| *g > 0.0));
    assert!(gaps.iter().any(|g| *g > 0.3) && gaps.iter().any(|g| (g - 0.06).abs() > 0.005));
}

#[test]
fn nees_exposes_correlated_range_errors_and_inflated_noise_restores_consistency() {
    // 6 mm of per-pair error wandering over 1 s on top of 6 mm white noise
    // (measured, 20 runs: NEES 13.9 at the nominal σ, 4.8 at σ = 12 mm),
    // the σ as set, not learnt (`tests/real_logs.rs` learns it).
    let mut scenario = Scenario::paper(1.0);
    scenario.noise.correlated_sigma = 0.006;
    scenario.noise.correlation_time = 1.0;
    let with_sigma = |sigma: f64| {
        move |s: &Scenario| {
            let config = TightEkfConfig {
                range_sigma: sigma,
                noise_learning: None,
                ..TightEkfConfig::default()
            };
            TightEkf::new(config, &s.transmitters, s.body.clone())
        }
    };
    let nominal = run(&scenario, with_sigma(0.006)).nees.unwrap();
    let inflated = run(&scenario, with_sigma(0.012)).nees.unwrap();
    assert!(nominal > 8.0, "over-confidence should show: NEES {nominal}");
    assert!((2.0..6.0).contains(&inflated), "NEES {inflated}");
}

#[test]
fn pair_bias_states_stay_consistent_and_beat_inflated_noise() {
    use usat::track::PairBiasSettings;
    // As above (measured, 20 runs: inflated σ 10.9 mm RMS, NEES 4.8; a
    // bias state per pair 10.35 mm, NEES 4.25, its white noise learnt;
    // 10.30 mm and 4.34 not learnt), the inflated σ as set.
    let mut scenario = Scenario::paper(1.0);
    scenario.noise.correlated_sigma = 0.006;
    scenario.noise.correlation_time = 1.0;
    let inflated = run(&scenario, |s: &Scenario| {
        let config = TightEkfConfig {
            range_sigma: 0.012,
            noise_learning: None,
            ..TightEkfConfig::default()
        };
        TightEkf::new(config, &s.transmitters, s.body.clone())
    });
    let biased = run(&scenario, |s: &Scenario| {
        let config = TightEkfConfig {
            pair_bias: Some(PairBiasSettings {
                sigma: 0.006,
                correlation_time: 1.0,
            }),
            ..TightEkfConfig::default()
        };
        TightEkf::new(config, &s.transmitters, s.body.clone())
    });
    let nees = biased.nees.unwrap();
    assert!((2.0..6.0).contains(&nees), "NEES {nees}");
    assert!(
        biased.position.rms < 0.95 * inflated.position.rms,
        "{} vs {}",
        biased.position.rms,
        inflated.position.rms
    );
}

#[test]
fn epochs_of_simultaneous_ranges_remove_the_motion_error_even_for_snapshots() {
    use usat::estimator::SnapshotSchedule;
    // All four transmitters at once every 60 ms: no staleness between
    // ranges, so even a per-epoch geometric fix has no motion error.
    let scenario = Scenario {
        simultaneous: true,
        ..Scenario::paper(1.0)
    };
    let per_epoch = |s: &Scenario| {
        Snapshot::new(Geometric::default(), &s.transmitters, s.body.clone())
            .map(|e| e.with_schedule(SnapshotSchedule::PerEpoch))
    };
    let snapshot = run(&scenario, per_epoch);
    assert!(
        snapshot.position.rms < 0.02,
        "per-epoch geometric RMS {} m",
        snapshot.position.rms
    );
    let filter = run(&scenario, tight);
    assert!(
        filter.position.rms < 0.008,
        "tight RMS {} m",
        filter.position.rms
    );
    let nees = filter.nees.unwrap();
    assert!((2.0..6.0).contains(&nees), "NEES {nees}");
}

#[test]
fn sideslip_model_tracks_a_slipping_turn() {
    // An arc at 0.5 m/s and 0.3 rad/s driven with 12° between course and
    // heading (measured, 20 runs: sideslip model 7.0 mm RMS, heading 0.39°,
    // NEES 3.7; holonomic 202 mm; CTRV 58 mm).
    let mut scenario = Scenario::paper(0.5);
    let start = Pose {
        position: nalgebra::Point3::new(1.0, 2.0, 0.0),
        heading: 0.0,
    };
    scenario.trajectory = Trajectory::Slipping {
        path: Box::new(Trajectory::Arc {
            start,
            speed: 0.5,
            yaw_rate: 0.3,
        }),
        sideslip: 12f64.to_radians(),
    };
    scenario.end_time = 8.0;
    let slip = run(&scenario, with_motion(MotionModel::Sideslip));
    let ctrv = run(&scenario, with_motion(MotionModel::ConstantTurnRate));
    let holonomic = run(&scenario, with_motion(MotionModel::Holonomic));
    assert_tracks(&slip, 0.012, 1.0);
    for other in [ctrv, holonomic] {
        assert!(
            other.position.rms > 3.0 * slip.position.rms,
            "{} vs {}",
            other.position.rms,
            slip.position.rms
        );
    }
}

#[test]
fn holonomic_model_tracks_sideslip_that_a_unicycle_model_cannot() {
    use usat::sim::Trajectory;
    // 0.5 m/s along the paper's line with 12° between course and heading
    // (measured, 20 runs: CTRV 24.8 mm RMS with NEES 106; holonomic 7.4 mm,
    // heading 0.09°, NEES 2.8).
    let mut scenario = Scenario::paper(0.5);
    scenario.trajectory = Trajectory::Slipping {
        path: Box::new(Trajectory::paper_line(0.5)),
        sideslip: 12f64.to_radians(),
    };
    scenario.end_time = scenario.trajectory.end_time().unwrap();
    let slip = run(&scenario, with_motion(MotionModel::Holonomic));
    let unicycle = run(&scenario, tight);
    assert_tracks(&slip, 0.010, 0.5);
    assert!(
        unicycle.position.rms > 2.0 * slip.position.rms,
        "{} vs {}",
        unicycle.position.rms,
        slip.position.rms
    );
}

#[test]
fn constant_acceleration_model_follows_a_speeding_up_robot() {
    // From 0.1 m/s at 0.8 m/s² along the paper's diagonal for 2.5 s (to
    // 2.1 m/s; measured, 20 runs: CA 5.78 mm RMS, heading 0.35°, NEES 3.1;
    // CTRV 6.45 mm, which follows the speed only through its noise).
    let mut scenario = Scenario::paper(0.0);
    scenario.trajectory = Trajectory::Accelerating {
        start: Pose::new(1.0, 1.0, 0.0, std::f64::consts::FRAC_PI_4),
        speed: 0.1,
        acceleration: 0.8,
    };
    scenario.end_time = 2.5;
    let accelerating = run(&scenario, with_motion(MotionModel::ConstantAcceleration));
    let ctrv = run(&scenario, tight);
    assert_tracks(&accelerating, 0.008, 0.5);
    assert!(
        accelerating.position.rms < 0.95 * ctrv.position.rms,
        "{} vs {}",
        accelerating.position.rms,
        ctrv.position.rms
    );
}
