//! Over random event streams (NaN and negative ranges, echoes, gaps,
//! repeated and backward times, unknown transmitters) both filters never
//! panic; whenever they hold a state it is finite with a symmetric positive
//! semi-definite covariance.

use nalgebra::{DMatrix, Point3};
use proptest::prelude::*;
use usat::sim::Scenario;
use usat::track::VirtualSensorSource;
use usat::{
    Estimator, MeasurementEvent, MotionModel, PaperEkf, PaperEkfConfig, PoseReading, TightEkf,
    TightEkfConfig,
};

#[derive(Debug, Clone)]
enum RangeKind {
    Good,
    Missing,
    Nan,
    Negative,
    Echo(f64),
    Huge,
}

impl RangeKind {
    /// The range reported for a true range of `exact` metres; `None` for a
    /// missed arrival.
    fn range(&self, exact: f64) -> Option<f64> {
        match *self {
            RangeKind::Good => Some(exact + 0.004),
            RangeKind::Missing => None,
            RangeKind::Nan => Some(f64::NAN),
            RangeKind::Negative => Some(-exact),
            RangeKind::Echo(e) => Some(exact + e),
            RangeKind::Huge => Some(1e12),
        }
    }
}

fn range_kind() -> impl Strategy<Value = RangeKind> {
    prop_oneof![
        12 => Just(RangeKind::Good),
        2 => Just(RangeKind::Missing),
        1 => Just(RangeKind::Nan),
        1 => Just(RangeKind::Negative),
        2 => (0.3..3.0f64).prop_map(RangeKind::Echo),
        1 => Just(RangeKind::Huge),
    ]
}

/// Time step to the next event: mostly regular, sometimes a gap, a repeat or a step back.
fn time_step() -> impl Strategy<Value = f64> {
    prop_oneof![
        10 => Just(0.06),
        1 => 0.5..5.0f64,
        1 => Just(0.0),
        1 => -0.1..0.0f64,
        1 => 1e-6..0.01f64,
    ]
}

fn stream() -> impl Strategy<Value = Vec<(f64, usize, [RangeKind; 4])>> {
    prop::collection::vec(
        (
            time_step(),
            prop_oneof![9 => 0usize..4, 1 => 4usize..6],
            prop::array::uniform4(range_kind()),
        ),
        0..120,
    )
}

fn check_covariance(x: &[f64], p: DMatrix<f64>) -> Result<(), TestCaseError> {
    prop_assert!(x.iter().all(|v| v.is_finite()), "state {x:?}");
    prop_assert!(p.iter().all(|v| v.is_finite()));
    let asym = (&p - p.transpose()).abs().max();
    prop_assert!(asym <= 1e-12 * p.abs().max().max(1e-30), "asymmetry {asym}");
    let eigen = p.clone().symmetric_eigenvalues();
    let scale = p.abs().max();
    prop_assert!(
        eigen.iter().all(|&e| e >= -1e-9 * scale),
        "eigenvalues {eigen}"
    );
    Ok(())
}

/// Feeds a clean stationary start (so the filters initialise), then the random stream.
fn drive(
    filter: &mut dyn Estimator,
    steps: &[(f64, usize, [RangeKind; 4])],
    check: &dyn Fn(&dyn Estimator) -> Result<(), TestCaseError>,
) -> Result<(), TestCaseError> {
    let scenario = Scenario::paper(0.0);
    let mut time = 0.0;
    let mut last = PoseReading::default();
    for firing in scenario.simulate(3).unwrap().take(30) {
        time = firing.event.emitted_at();
        last = firing.reading;
        let _ = firing.feed(filter);
        check(filter)?;
    }
    let truth = scenario.trajectory.state_at(0.0).pose;
    for (dt, transmitter, kinds) in steps {
        time += dt;
        let mut event = MeasurementEvent::new(time, *transmitter, 4).unwrap();
        for (j, kind) in kinds.iter().enumerate() {
            let exact = scenario.transmitters.get(*transmitter).map_or(3.0, |t| {
                (scenario.body.receiver_position(&truth, j) - t.position).norm()
            });
            let value = kind.range(exact);
            // The event takes exactly the finite, positive ranges.
            if let Some(v) = value {
                prop_assert_eq!(event.set_range(j, v).is_ok(), v.is_finite() && v > 0.0);
            }
        }
        let reading = PoseReading {
            position: Some(Point3::new(f64::NAN, 1.0, 0.0)),
            ..last
        };
        let _ = filter.push(&usat::Input::Pose {
            time: event.emitted_at(),
            reading,
        });
        let _ = filter.update(&event);
        check(filter)?;
    }
    Ok(())
}

proptest! {
    #[test]
    fn tight_filter_stays_healthy(steps in stream(), motion in proptest::sample::select(MotionModel::ALL)) {
        let s = Scenario::paper(0.0);
        let config = TightEkfConfig { motion, ..TightEkfConfig::default() };
        let mut filter = TightEkf::new(config, &s.transmitters, s.body.clone()).unwrap();
        let check = |f: &dyn Estimator| -> Result<(), TestCaseError> {
            if let Some(e) = f.estimate() {
                prop_assert!(e.pose.heading.is_finite());
                let c = e.covariance.unwrap();
                check_covariance(&[e.pose.position.x, e.pose.position.y, e.pose.position.z], DMatrix::from_iterator(4, 4, c.iter().copied()))?;
            }
            Ok(())
        };
        drive(&mut filter, &steps, &check)?;
        if let Some(state) = filter.state() {
            prop_assert_eq!(state.mean.len(), motion.state_len());
            check_covariance(state.mean.as_slice(), state.covariance)?;
        }
    }

    #[test]
    fn paper_ekf_stays_healthy(steps in stream(), real in any::<bool>()) {
        let s = Scenario::paper(0.0);
        let sensors = if real { VirtualSensorSource::GeometricFixes } else { VirtualSensorSource::Readings };
        let config = PaperEkfConfig { sensors, ..PaperEkfConfig::default().with_firing_interval(s.firing_interval) };
        let mut filter = PaperEkf::new(config, &s.transmitters, s.body.clone()).unwrap();
        let check = |f: &dyn Estimator| -> Result<(), TestCaseError> {
            if let Some(e) = f.estimate() {
                let c = e.covariance.unwrap();
                check_covariance(&[e.pose.position.x, e.pose.heading], DMatrix::from_iterator(4, 4, c.iter().copied()))?;
            }
            Ok(())
        };
        drive(&mut filter, &steps, &check)?;
        if let Some((x, p)) = filter.state() {
            check_covariance(x.as_slice(), DMatrix::from_iterator(6, 6, p.iter().copied()))?;
        }
    }
}

/// A step of a one-receiver robot's input stream after a clean start.
#[derive(Debug, Clone)]
enum Step {
    /// A firing of a transmitter (or an unknown one) with its one range.
    Firing(usize, RangeKind),
    /// Odometry: speed and yaw rate.
    Wheels(f64, f64),
}

fn one_receiver_stream() -> impl Strategy<Value = Vec<(f64, Step)>> {
    let step = prop_oneof![
        3 => (prop_oneof![9 => 0usize..4, 1 => 4usize..6], range_kind()).prop_map(|(t, k)| Step::Firing(t, k)),
        2 => (-2.0..2.0f64, -2.0..2.0f64).prop_map(|(v, w)| Step::Wheels(v, w)),
    ];
    prop::collection::vec((time_step(), step), 0..150)
}

proptest! {
    /// A body of one receiver runs a heading search through its start and
    /// whenever its heading is unknown: over random streams of ranges and
    /// odometry after a clean start (moving, so the search ends or is
    /// running), with and without a history for late inputs, its estimate
    /// stays finite and its state's covariance symmetric PSD.
    #[test]
    fn a_one_receiver_filter_stays_healthy(
        steps in one_receiver_stream(),
        motion in proptest::sample::select(MotionModel::ALL),
        clean in 10usize..80,
        late in any::<bool>(),
    ) {
        use usat::input::Odometry;
        use usat::sim::{SimulatedOdometry, cases::one_receiver};
        use usat::track::OdometrySettings;
        let mut scenario = one_receiver(Scenario::paper(0.5));
        scenario.sensors.odometry = Some(SimulatedOdometry::default());
        let config = TightEkfConfig {
            motion,
            odometry: Some(OdometrySettings::default()),
            max_delay: if late { 0.3 } else { 0.0 },
            ..TightEkfConfig::default()
        };
        let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        let check = |f: &TightEkf| -> Result<(), TestCaseError> {
            if let Some(e) = f.estimate() {
                prop_assert!(e.pose.heading.is_finite());
                let c = e.covariance.unwrap();
                check_covariance(&[e.pose.position.x, e.pose.position.y, e.pose.position.z], DMatrix::from_iterator(4, 4, c.iter().copied()))?;
            }
            Ok(())
        };
        let inputs = scenario.inputs(7).unwrap();
        // Up to the start of the motion at t = 0 and a little past it.
        let mut time = 0.0;
        for input in inputs.iter().take(clean * 4) {
            time = input.input.time();
            let _ = input.feed(&mut filter);
            check(&filter)?;
        }
        let truth = scenario.trajectory.state_at(time).pose;
        for (dt, step) in &steps {
            time += dt;
            let input = match *step {
                Step::Firing(transmitter, ref kind) => {
                    let mut event = MeasurementEvent::new(time, transmitter, 1).unwrap();
                    let exact = scenario.transmitters.get(transmitter).map_or(3.0, |t| (truth.position - t.position).norm());
                    if let Some(v) = kind.range(exact) {
                        let _ = event.set_range(0, v);
                    }
                    usat::Input::Ranges(event)
                }
                Step::Wheels(v, w) => usat::Input::Odometry(Odometry::new(time, v, w).unwrap()),
            };
            let _ = filter.push(&input);
            check(&filter)?;
        }
        if let Some(state) = filter.state() {
            check_covariance(state.mean.as_slice(), state.covariance)?;
        }
    }
}
