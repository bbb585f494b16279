//! The one way in for every input kind, `pose_at` and `finish`, as a robot
//! program uses them.

use usat::estimator::SnapshotSchedule;
use usat::input::{Gyro, Odometry};
use usat::sim::Scenario;
use usat::{
    Error, Estimator, Geometric, Input, InputKind, NoEstimate, PaperEkf, PaperEkfConfig, Snapshot,
    TightEkf, TightEkfConfig,
};

fn tight(scenario: &Scenario) -> TightEkf {
    TightEkf::new(
        TightEkfConfig::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap()
}

#[test]
fn pose_at_predicts_without_changing_the_filter() {
    let scenario = Scenario::paper(1.0);
    let at = |f: &TightEkf, t| f.pose_at(t);
    assert!(matches!(
        at(&tight(&scenario), 0.0),
        Err(Error::NoEstimate(NoEstimate::NoEvents))
    ));
    let truth = |t| scenario.trajectory.state_at(t).pose.position;
    let (mut own, mut ahead, mut n) = (0.0, 0.0, 0);
    let mut filter = tight(&scenario);
    for seed in 1..=6 {
        filter = tight(&scenario);
        for firing in scenario.simulate(seed).unwrap() {
            let Some(estimate) = filter.update(&firing.event).unwrap() else {
                continue;
            };
            let later = estimate.time + 0.05;
            if estimate.time < 0.0 || later > scenario.end_time {
                continue; // the stationary start; the run's end, where the robot stops
            }
            let predicted = filter.pose_at(later).unwrap();
            assert_eq!(predicted.time, later);
            assert_eq!(filter.estimate(), Some(estimate), "pose_at changes nothing");
            let sigma = predicted.covariance.unwrap()[(0, 0)].sqrt();
            assert!(sigma >= estimate.covariance.unwrap()[(0, 0)].sqrt());
            own += (estimate.pose.position - truth(estimate.time)).norm_squared();
            ahead += (predicted.pose.position - truth(later)).norm_squared();
            n += 1;
        }
    }
    let (own, ahead) = ((own / n as f64).sqrt(), (ahead / n as f64).sqrt());
    // From ranges alone the speed is known to a few cm/s, which 50 ms
    // turns into millimetres: measured 1.40× the filter's own error (6
    // seeds). Issue 14's 1.2× needs odometry (see the odometry tests).
    assert!(ahead <= 1.5 * own, "ahead {ahead} m, own {own} m");
    let last = filter.estimate().unwrap().time;
    assert!(matches!(
        at(&filter, last - 0.01),
        Err(Error::QueryBeforeEstimate { query, estimated_at })
            if query == last - 0.01 && estimated_at == last
    ));
    // The message names the query, not an event.
    let message = at(&filter, last - 0.01).unwrap_err().to_string();
    assert!(message.contains("a pose asked for at"), "{message}");
    assert!(matches!(
        at(&filter, last + 60.0),
        Err(Error::TooFarAhead { .. })
    ));
    assert!(matches!(
        at(&filter, f64::NAN),
        Err(Error::InvalidEventTime(_))
    ));
}

#[test]
fn inputs_an_estimator_does_not_fuse_are_refused_not_ignored() {
    let scenario = Scenario::paper(0.5);
    let mut snapshot = Snapshot::new(
        Geometric::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    let odometry = Input::Odometry(Odometry::new(0.0, 0.5, 0.0).unwrap());
    assert_eq!(
        snapshot.push(&odometry),
        Err(Error::UnsupportedInput(InputKind::Odometry))
    );
    assert!(!snapshot.accepts(InputKind::Odometry));
    let mut paper = PaperEkf::new(
        PaperEkfConfig::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    assert!(paper.accepts(InputKind::Odometry) && paper.accepts(InputKind::Pose));
    let gyro = Input::Gyro(Gyro::new(0.0, 0.1).unwrap());
    assert_eq!(
        paper.push(&gyro),
        Err(Error::UnsupportedInput(InputKind::Gyro))
    );
    let mut filter = tight(&scenario);
    let pose = Input::Pose {
        time: 0.0,
        reading: usat::PoseReading::default(),
    };
    assert_eq!(
        filter.push(&pose),
        Err(Error::UnsupportedInput(InputKind::Pose))
    );
    assert!(filter.accepts(InputKind::Ranges));
}

#[test]
fn the_paper_ekf_fuses_the_readings_it_is_pushed() {
    let scenario = Scenario::paper(0.5);
    let config = PaperEkfConfig::default().with_firing_interval(scenario.firing_interval);
    let make = || PaperEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
    let (mut with, mut without) = (make(), make());
    for firing in scenario.simulate(2).unwrap() {
        firing.feed(&mut with).unwrap();
        without.update(&firing.event).unwrap();
    }
    let (a, b) = (with.estimate().unwrap(), without.estimate().unwrap());
    assert_ne!(a.pose, b.pose, "the virtual sensors' readings count");
    // Odometry's speed stands in for the speed reading.
    let mut odometry = make();
    for firing in scenario.simulate(2).unwrap() {
        let speed = firing.reading.speed.unwrap();
        let time = firing.event.emitted_at();
        odometry
            .push(&Input::Odometry(Odometry::new(time, speed, 0.0).unwrap()))
            .unwrap();
        odometry.update(&firing.event).unwrap();
    }
    assert!(odometry.estimate().is_some());
    // A compass pulls the heading: a steady 0.05 rad offset shows.
    let (mut compass, mut plain) = (make(), make());
    for firing in scenario.simulate(2).unwrap() {
        let time = firing.event.emitted_at();
        let heading = firing.truth.pose.heading + 0.05;
        let reading = usat::input::Heading::new(time, heading, 0.01).unwrap();
        compass.push(&Input::Heading(reading)).unwrap();
        compass.update(&firing.event).unwrap();
        plain.update(&firing.event).unwrap();
    }
    let truth = scenario
        .trajectory
        .state_at(compass.estimate().unwrap().time)
        .pose
        .heading;
    let off = |f: &PaperEkf| usat::geometry::wrap_angle(f.estimate().unwrap().pose.heading - truth);
    assert!(
        off(&compass) > 0.03 && off(&plain).abs() < 0.03,
        "{} {}",
        off(&compass),
        off(&plain)
    );
}

#[test]
fn finish_gives_the_epoch_a_snapshot_held_back() {
    let mut scenario = Scenario::paper(0.0);
    scenario.simultaneous = true;
    let mut snapshot = Snapshot::new(
        Geometric::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap()
    .with_schedule(SnapshotSchedule::PerEpoch);
    let mut last_time = 0.0;
    for firing in scenario.simulate(1).unwrap() {
        snapshot.update(&firing.event).unwrap();
        last_time = firing.event.emitted_at();
    }
    let held = snapshot.finish().unwrap().expect("the last epoch");
    assert_eq!(held.time, last_time);
    assert_eq!(snapshot.finish().unwrap(), None, "nothing more held");
}

#[test]
fn a_firing_delivered_one_arrival_at_a_time_tracks_as_a_whole_one() {
    let scenario = Scenario::paper(0.5);
    let mut whole = tight(&scenario);
    let mut parts = tight(&scenario);
    let truth = |t| scenario.trajectory.state_at(t).pose.position;
    let (mut a, mut b, mut n) = (0.0, 0.0, 0);
    for firing in scenario.simulate(3).unwrap() {
        let w = whole.update(&firing.event).unwrap();
        let mut p = None;
        // As a receiver driver delivers them: one event per arrival.
        for (j, range) in firing.event.ranges().iter().enumerate() {
            if let Some(range) = range {
                let mut one = usat::MeasurementEvent::new(
                    firing.event.emitted_at(),
                    firing.event.transmitter(),
                    firing.event.ranges().len(),
                )
                .unwrap();
                one.set_range(j, *range).unwrap();
                p = parts.update(&one).unwrap().or(p);
            }
        }
        if let (Some(w), Some(p)) = (w, p)
            && w.time >= 0.0
        {
            a += (w.pose.position - truth(w.time)).norm_squared();
            b += (p.pose.position - truth(p.time)).norm_squared();
            n += 1;
        }
    }
    assert!(n > 40, "both started: {n} firings scored");
    let (a, b) = ((a / n as f64).sqrt(), (b / n as f64).sqrt());
    assert!(
        b < 1.05 * a,
        "one arrival at a time {b} m, whole firings {a} m"
    );
}

/// Ranges 150 ms late, one in ten held up past the next firing, beside
/// odometry on time: fused with a history, the filter ends exactly where
/// it ends when every input comes in time order.
#[test]
fn late_and_out_of_order_inputs_are_fused_at_their_own_time() {
    use usat::sim::SimulatedOdometry;
    use usat::track::OdometrySettings;
    let mut scenario = Scenario::paper(1.0);
    scenario.sensors.odometry = Some(SimulatedOdometry::default());
    scenario.sensors.range_latency = 0.15;
    scenario.sensors.out_of_order = 0.1;
    let config = TightEkfConfig {
        max_delay: 0.3,
        odometry: Some(OdometrySettings::default()),
        ..TightEkfConfig::default()
    };
    for seed in 1..=3 {
        let delivered = scenario.inputs(seed).unwrap();
        let mut in_time_order = delivered.clone();
        in_time_order.sort_by(|a, b| a.input.time().total_cmp(&b.input.time()));
        assert_ne!(delivered, in_time_order, "some inputs come late");
        let make = |max_delay| {
            let config = TightEkfConfig {
                max_delay,
                ..config
            };
            TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap()
        };
        let (mut late, mut ordered) = (make(0.3), make(0.0));
        for input in &delivered {
            input.feed(&mut late).unwrap();
        }
        for input in &in_time_order {
            input.feed(&mut ordered).unwrap();
        }
        assert_eq!(late.estimate(), ordered.estimate());
        assert_eq!(late.state(), ordered.state());
    }
}

#[test]
fn late_ranges_cost_a_ranges_only_filter_almost_nothing() {
    let plain = Scenario::paper(1.0);
    let mut late = plain.clone();
    late.sensors.range_latency = 0.15;
    late.sensors.out_of_order = 0.1;
    let config = TightEkfConfig {
        max_delay: 0.3,
        ..TightEkfConfig::default()
    };
    let rms = |s: &Scenario| {
        let traces = usat::sim::cases::ErrorTrace::runs(s, 1..=6, || {
            TightEkf::new(config, &s.transmitters, s.body.clone())
        })
        .unwrap();
        usat::sim::cases::mean_over(&traces, |t| t.position_rms(0.0, f64::INFINITY)).unwrap()
    };
    // Measured: 1.010× (6 seeds); issue 14 asks for at most 1.05×.
    let ratio = rms(&late) / rms(&plain);
    assert!(ratio <= 1.05, "{ratio}");
}

#[test]
fn an_input_later_than_max_delay_is_refused() {
    let scenario = Scenario::paper(0.5);
    let config = TightEkfConfig {
        max_delay: 0.2,
        ..TightEkfConfig::default()
    };
    let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
    let firings: Vec<_> = scenario.simulate(1).unwrap().collect();
    for (k, firing) in firings.iter().enumerate().take(40).skip(10) {
        if k != 37 {
            filter.update(&firing.event).unwrap();
        }
    }
    let before = filter.state();
    assert!(matches!(
        filter.update(&firings[2].event),
        Err(Error::NonIncreasingTime { .. })
    ));
    assert_eq!(filter.state(), before, "a refused input changes nothing");
    // One two firings (0.12 s) late is taken, and changes the state.
    assert!(filter.update(&firings[37].event).is_ok());
    assert_ne!(filter.state(), before);
}

/// An event no receiver heard changes nothing, the filter's time included
/// (a firing emitted before it is still taken), and is counted; one of a
/// transmitter the layout lacks is still refused.
#[test]
fn an_event_with_no_ranges_changes_nothing_and_is_counted() {
    use usat::MeasurementEvent;
    let scenario = Scenario::paper(0.5);
    let receivers = scenario.body.receiver_count();
    let firings: Vec<_> = scenario.simulate(1).unwrap().collect();
    let paper_config = PaperEkfConfig::default();
    let mut paper =
        PaperEkf::new(paper_config, &scenario.transmitters, scenario.body.clone()).unwrap();
    let (mut filter, mut with_empties) = (tight(&scenario), tight(&scenario));
    let mut paper_with_empties = paper.clone();
    for (k, firing) in firings.iter().enumerate().take(60) {
        if k == 30 {
            // Heard by nobody, 10 ms after the next firing's emission.
            let time = firings[31].event.emitted_at() + 0.01;
            let empty = MeasurementEvent::new(time, 0, receivers).unwrap();
            assert!(empty.is_empty());
            with_empties.update(&empty).unwrap();
            paper_with_empties.update(&empty).unwrap();
            let stranger = MeasurementEvent::new(time, 99, receivers).unwrap();
            assert!(matches!(
                with_empties.update(&stranger),
                Err(Error::UnknownTransmitter { .. })
            ));
            assert!(paper_with_empties.update(&stranger).is_err());
        }
        let a = filter.update(&firing.event).unwrap();
        let b = with_empties.update(&firing.event).unwrap();
        assert_eq!(a, b, "firing {k}");
        assert_eq!(
            paper.update(&firing.event).unwrap(),
            paper_with_empties.update(&firing.event).unwrap(),
            "firing {k}"
        );
    }
    assert_eq!(filter.state(), with_empties.state());
    assert_eq!((filter.empty_events(), with_empties.empty_events()), (0, 1));
    assert_eq!(paper_with_empties.empty_events(), 1);
}
