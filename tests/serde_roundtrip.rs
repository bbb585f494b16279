//! Every plain-data type survives a serde round trip (JSON, floats exact)
//! unchanged, for values a real run produces: a simulated run at a random
//! speed and seed gives the events, fixes, estimates and states; the
//! settings are the defaults with random fields changed. Types with
//! invariants (a body, a waypoint path, a calibration) are checked again
//! when read, so a file cannot smuggle in what their constructors refuse.

use std::fmt::Debug;

use proptest::prelude::*;
use serde::Serialize;
use serde::de::DeserializeOwned;
use usat::bound::AxisErrors;
use usat::estimator::SnapshotSchedule;
use usat::nalgebra::{Point3, Vector3};
use usat::replay::{ArrivalLog, LogIssue, LogProblem, PairCalibration};
use usat::setup::Setup;
use usat::signal::{
    Burst, BurstWindow, DetectorSettings, EnvelopeDetector, MatchedFilter, PeriodDetector,
    ThresholdDetector,
};
use usat::sim::accuracy::{ArrivalTrials, StaticTrials};
use usat::sim::cases::ErrorTrace;
use usat::sim::{
    Adc, Channel, DetectorChoice, Dropout, Echo, FiringTiming, MonteCarlo, MotionState,
    RangeGeometry, RangeNoise, Scenario, Trajectory, VirtualSensors, WaveformRanging, WaypointPath,
};
use usat::solver::Side;
use usat::track::{CovarianceUpdate, PairBiasSettings, StartProblem, VirtualSensorSource, smooth};
use usat::{
    Body, Estimator, Geometric, InverseMatrix, LeastSquares, MotionModel, NoEstimate, PaperEkf,
    PaperEkfConfig, Pose, PositionSolver, RangeEquation, TightEkf, TightEkfConfig, Transmitter,
};

/// Written and read back, `value` is unchanged; the JSON is returned.
fn round_trip<T: Serialize + DeserializeOwned + PartialEq + Debug>(value: &T) -> String {
    let json = serde_json::to_string(value).expect("serialises");
    let back: T = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
    assert_eq!(&back, value, "{json}");
    json
}

/// A run of the paper's scenario at `speed` and `seed`, and every output
/// type it gives.
fn outputs_of_a_run(speed: f64, seed: u64) {
    let mut scenario = Scenario::paper(speed);
    scenario.end_time = 1.0;
    round_trip(&scenario);
    let firings: Vec<_> = scenario.simulate(seed).unwrap().collect();
    let mut tight = TightEkf::new(
        TightEkfConfig::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    round_trip(&tight.no_estimate().unwrap());
    for firing in &firings {
        round_trip(firing);
        round_trip(&firing.event);
        if let Some(arrival) = firing.event.arrival(0) {
            round_trip(&arrival);
        }
        if let Some(estimate) = tight.update(&firing.event).unwrap() {
            round_trip(&estimate);
        }
    }
    round_trip(&tight.state().expect("started"));
    let mut fresh = TightEkf::new(
        TightEkfConfig::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    let trace = ErrorTrace::run(&scenario, seed, &mut fresh).unwrap();
    round_trip(&trace);

    // A fix from the last firing's receiver positions.
    let truth = firings.last().unwrap().truth;
    round_trip(&truth);
    let mut receivers = vec![Point3::origin(); scenario.body.offsets().len()];
    scenario
        .body
        .receiver_positions(&truth.pose, &mut receivers);
    let receiver = receivers[0];
    let ranges: Vec<f64> = scenario
        .transmitters
        .iter()
        .map(|t| (t.position - receiver).norm() + 0.001)
        .collect();
    let fix = LeastSquares::default()
        .solve(&scenario.transmitters, &ranges)
        .unwrap();
    round_trip(&fix);
    round_trip(&fix.dop.unwrap());

    let events: Vec<_> = firings.iter().map(|f| f.event).collect();
    let smoothed = smooth(&events, || {
        PaperEkf::new(
            PaperEkfConfig::default(),
            &scenario.transmitters,
            scenario.body.clone(),
        )
    })
    .unwrap();
    round_trip(&smoothed);

    let monte_carlo = MonteCarlo {
        runs: 2,
        first_seed: seed,
        parallel: false,
        ..MonteCarlo::default()
    };
    let summary = monte_carlo
        .run(&scenario, || {
            TightEkf::new(
                TightEkfConfig::default(),
                &scenario.transmitters,
                scenario.body.clone(),
            )
        })
        .unwrap();
    round_trip(&summary);
    round_trip(&summary.mean);
}

fn settings(a: f64, b: f64, n: usize) {
    round_trip(&Transmitter::new(n as u32, a, b, 2.5));
    round_trip(&Pose {
        position: Point3::new(a, b, 0.1),
        heading: b,
    });
    round_trip(&Body::rectangle(0.1 + a.abs(), 0.2).unwrap());
    round_trip(&RangeEquation::new(300.0 + a, b).unwrap());
    let mut calibration = PairCalibration::none();
    calibration.set(n, 1, a, 0.01).unwrap();
    round_trip(&calibration);
    round_trip(&TightEkfConfig {
        range_sigma: 0.001 + a.abs(),
        motion: MotionModel::ALL[n % MotionModel::ALL.len()],
        pair_bias: Some(PairBiasSettings {
            sigma: 0.01,
            correlation_time: 1.0 + b.abs(),
        }),
        huber: Some(2.0),
        side: Side::Above,
        detect_rest: n.is_multiple_of(2),
        ..TightEkfConfig::default()
    });
    round_trip(&PaperEkfConfig {
        sensors: VirtualSensorSource::GeometricFixes,
        covariance_update: CovarianceUpdate::Standard,
        ..PaperEkfConfig::default()
    });
    let config = PaperEkfConfig::default();
    round_trip(&config.measurement);
    round_trip(&config.process);
    round_trip(&LeastSquares {
        range_sigma: 0.001 + a.abs(),
        ..LeastSquares::default()
    });
    round_trip(&Geometric::default());
    round_trip(&InverseMatrix::default());
    round_trip(&SnapshotSchedule::PerEpoch);
    round_trip(&usat::PoseReading {
        speed: Some(b),
        ..usat::PoseReading::default()
    });
    round_trip(&usat::error::Degeneracy::Coplanar);
    round_trip(&usat::signal::Detection {
        time: a.abs(),
        snr: 10.0,
        time_sigma: 1e-7,
    });
    round_trip(&Burst {
        window: BurstWindow::Rectangular,
        ..Burst::default()
    });
    let detector = DetectorSettings {
        noise_samples: n + 1,
        ..DetectorSettings::default()
    };
    round_trip(&detector);
    round_trip(&MatchedFilter::default());
    round_trip(&EnvelopeDetector::default());
    round_trip(&ThresholdDetector::default());
    round_trip(&PeriodDetector::default());
    round_trip(&WaveformRanging::with_detector(DetectorChoice::Envelope(
        EnvelopeDetector::default(),
    )));
    round_trip(&Channel {
        adc: Some(Adc::default()),
        echo: Some(Echo {
            extra_delay: 1e-3 + a.abs(),
            relative_gain_db: -6.0,
        }),
        ..Channel::default()
    });
    round_trip(&RangeNoise {
        dropout: Some(Dropout {
            start: a,
            duration: 2.0,
        }),
        range_sigma: 0.001 + b.abs(),
        ..RangeNoise::paper()
    });
    round_trip(&FiringTiming {
        jitter: a.abs(),
        ..FiringTiming::default()
    });
    round_trip(&RangeGeometry::default());
    round_trip(&VirtualSensors::paper());
    round_trip(&MonteCarlo {
        runs: n + 1,
        ..MonteCarlo::default()
    });
    round_trip(&StaticTrials::default());
    round_trip(&ArrivalTrials::default());
    round_trip(&AxisErrors::from_variances(Vector3::new(a * a, b * b, 1.0)));
    round_trip(&MotionState {
        pose: Pose {
            position: Point3::new(a, b, 0.0),
            heading: 0.3,
        },
        speed: b,
        yaw_rate: a,
    });
    let path = WaypointPath::new(
        vec![Point3::new(a, b, 0.0), Point3::new(a + 1.0, b, 0.0)],
        vec![0.5],
    )
    .unwrap();
    round_trip(&Trajectory::Kidnapped {
        path: Box::new(Trajectory::Waypoints(path)),
        at: 1.0,
        offset: Vector3::new(1.0, 0.0, 0.0),
    });
    round_trip(&ArrivalLog {
        events: Vec::new(),
        rows_used: n,
        issues: vec![LogIssue {
            line: n + 1,
            problem: LogProblem::TimeBackwards {
                previous: b,
                current: a,
            },
        }],
    });
    for problem in [
        StartProblem::TooFewRanges {
            ranges: n,
            needed: n + 1,
        },
        StartProblem::MirrorAmbiguous,
    ] {
        round_trip(&NoEstimate::StartFailed(problem));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(
        std::env::var("PROPTEST_CASES").ok().and_then(|n| n.parse().ok()).unwrap_or(8)
    ))]

    #[test]
    fn outputs_round_trip(speed in 0.0..1.2f64, seed in 0u64..1000) {
        outputs_of_a_run(speed, seed);
    }

    #[test]
    fn settings_round_trip(a in -3.0..3.0f64, b in -3.0..3.0f64, n in 0usize..7) {
        settings(a, b, n);
    }
}

#[test]
fn a_setup_round_trips() {
    let setup = Setup::from_toml(include_str!("../data/sample/setup.toml")).unwrap();
    round_trip(&setup);
}

#[test]
fn reading_checks_what_constructors_check() {
    // A body with no receivers, a one-point path, a calibration scale of −1.
    assert!(serde_json::from_str::<Body>(r#"{"receivers":[]}"#).is_err());
    let path = r#"{"points":[[0.0,0.0,0.0]],"speeds":[]}"#;
    assert!(serde_json::from_str::<WaypointPath>(path).is_err());
    let pair = r#"[{"transmitter":0,"receiver":0,"bias_m":0.0,"scale":-1.0}]"#;
    assert!(serde_json::from_str::<PairCalibration>(pair).is_err());
    assert!(serde_json::from_str::<usat::Arrival>("[-1.0,null]").is_err());
    assert!(serde_json::from_str::<usat::Arrival>("[2.0,0.0]").is_err());
    // Misspelt fields are refused, not ignored.
    assert!(serde_json::from_str::<Body>(r#"{"receiver":[[0.0,0.0,0.0]]}"#).is_err());
}
