//! Epochs of simultaneous ranges (issue 7): any number of transmitters, in
//! any order, duplicated or missing, to any receiver layout of two to six
//! receivers, at irregular times with stalls. Every estimator consumes them
//! without panicking and never reports a non-finite estimate; with exact
//! ranges the per-epoch fix is the true pose whatever the epoch's make-up.

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use usat::estimator::SnapshotSchedule;
use usat::track::PairBiasSettings;
use usat::{
    Body, Estimator, Geometric, LeastSquares, MeasurementEvent, MotionModel, Pose, Snapshot,
    TightEkf, TightEkfConfig, Transmitter,
};

/// Six transmitters on a ceiling with some slope, so no four are coplanar.
fn room() -> Vec<Transmitter> {
    [
        (0.0, 0.0, 2.6),
        (6.0, 0.2, 2.9),
        (6.2, 5.0, 2.7),
        (0.3, 5.5, 3.0),
        (3.0, 2.5, 3.2),
        (1.5, 4.0, 2.8),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(x, y, z))| Transmitter {
        id: i as u32,
        position: Point3::new(x, y, z),
    })
    .collect()
}

#[derive(Debug, Clone, Copy)]
enum Range {
    Exact,
    Missing,
    Nan,
    Negative,
    Echo(f64),
    Infinite,
}

fn range() -> impl Strategy<Value = Range> {
    prop_oneof![
        12 => Just(Range::Exact),
        3 => Just(Range::Missing),
        1 => Just(Range::Nan),
        1 => Just(Range::Negative),
        2 => (0.3..3.0f64).prop_map(Range::Echo),
        1 => Just(Range::Infinite),
    ]
}

/// Level receivers at random offsets within 0.4 m of the reference point.
fn body() -> impl Strategy<Value = Body> {
    prop::collection::vec((-0.4..0.4f64, -0.4..0.4f64), 2..=6).prop_filter_map(
        "receivers too close together",
        |xy| {
            Body::from_offsets(
                &xy.iter()
                    .map(|&(x, y)| Vector3::new(x, y, 0.1))
                    .collect::<Vec<_>>(),
            )
            .ok()
        },
    )
}

/// One epoch: the time step before it (jitter, a stall, rarely none) and
/// its events as (transmitter index, possibly unknown; one range kind per
/// receiver slot).
type Epoch = (f64, Vec<(usize, [Range; 6])>);

fn epochs() -> impl Strategy<Value = Vec<Epoch>> {
    let step = prop_oneof![
        8 => 0.007..0.013f64,
        1 => 0.1..0.3f64,
        1 => Just(0.0),
    ];
    let event = (
        prop_oneof![12 => 0usize..6, 1 => 6usize..9],
        prop::array::uniform6(range()),
    );
    prop::collection::vec((step, prop::collection::vec(event, 0..10)), 1..40)
}

fn events(
    epochs: &[Epoch],
    transmitters: &[Transmitter],
    body: &Body,
    truth: &Pose,
) -> Vec<MeasurementEvent> {
    let mut time = 0.0;
    let mut out = Vec::new();
    for (step, list) in epochs {
        time += step;
        for (transmitter, kinds) in list {
            let mut event =
                MeasurementEvent::new(time, *transmitter, body.receiver_count()).unwrap();
            for (j, kind) in kinds.iter().take(body.receiver_count()).enumerate() {
                let exact = transmitters.get(*transmitter).map_or(2.5, |t| {
                    (body.receiver_position(truth, j) - t.position).norm()
                });
                let value = match kind {
                    Range::Exact => Some(exact),
                    Range::Missing => None,
                    Range::Nan => Some(f64::NAN),
                    Range::Negative => Some(-exact),
                    Range::Echo(e) => Some(exact + e),
                    Range::Infinite => Some(f64::INFINITY),
                };
                // The event takes exactly the finite, positive ranges.
                if let Some(v) = value {
                    assert_eq!(event.set_range(j, v).is_ok(), v.is_finite() && v > 0.0);
                }
            }
            out.push(event);
        }
    }
    out
}

fn assert_finite(estimate: &usat::PoseEstimate) -> Result<(), TestCaseError> {
    prop_assert!(estimate.time.is_finite());
    prop_assert!(estimate.pose.position.coords.iter().all(|v| v.is_finite()));
    prop_assert!(estimate.pose.heading.is_finite());
    if let Some(c) = estimate.covariance {
        prop_assert!(c.iter().all(|v| v.is_finite()));
    }
    Ok(())
}

/// Feeds every event; errors are allowed, panics and non-finite estimates are not.
fn consume(
    estimator: &mut dyn Estimator,
    events: &[MeasurementEvent],
) -> Result<(), TestCaseError> {
    for event in events {
        if let Ok(Some(estimate)) = estimator.update(event) {
            assert_finite(&estimate)?;
        }
        if let Some(estimate) = estimator.estimate() {
            assert_finite(&estimate)?;
        }
    }
    Ok(())
}

proptest! {
    #[test]
    fn any_epochs_are_consumed_without_panic(
        body in body(),
        epochs in epochs(),
        heading in -3.1..3.1f64,
        motion in proptest::sample::select(MotionModel::ALL),
        biased in any::<bool>(),
        planar in any::<bool>(),
        radio in any::<bool>(),
    ) {
        let transmitters = room();
        let truth = Pose { position: Point3::new(2.5, 2.0, 0.0), heading };
        let events = events(&epochs, &transmitters, &body, &truth);
        let config = TightEkfConfig {
            motion,
            pair_bias: biased.then_some(PairBiasSettings { sigma: 0.02, correlation_time: 1.0 }),
            known_height: planar.then_some(0.0),
            speed_of_sound: if radio { 299_792_458.0 } else { 343.21 },
            estimate_alpha: !radio,
            ..TightEkfConfig::default()
        };
        let pairs = transmitters.len() * body.receiver_count();
        match TightEkf::new(config, &transmitters, body.clone()) {
            Err(e) => prop_assert!(biased && pairs > usat::track::MAX_BIASED_PAIRS, "{e}"),
            Ok(mut tight) => {
                consume(&mut tight, &events)?;
                if let Some(state) = tight.state() {
                    let (x, p) = (&state.mean, &state.covariance);
                    prop_assert!(x.iter().all(|v| v.is_finite()));
                    prop_assert!(p.iter().all(|v| v.is_finite()));
                    prop_assert_eq!(p, &p.transpose());
                    prop_assert!((0..x.len()).all(|i| p[(i, i)] >= 0.0));
                }
            }
        }
        let mut least_squares = Snapshot::new(LeastSquares::default(), &transmitters, body.clone())
            .unwrap()
            .with_schedule(SnapshotSchedule::PerEpoch);
        consume(&mut least_squares, &events)?;
        if let Some(estimate) = least_squares.finish_epoch() {
            assert_finite(&estimate)?;
        }
        let mut geometric = Snapshot::new(Geometric::default(), &transmitters, body.clone())
            .unwrap()
            .with_schedule(SnapshotSchedule::PerEpoch);
        consume(&mut geometric, &events)?;
        // The offline smoother over the same events.
        if let Ok(smoothed) = usat::track::smooth(&events, || TightEkf::new(config, &transmitters, body.clone())) {
            for estimate in &smoothed.estimates {
                assert_finite(estimate)?;
            }
            prop_assert!(smoothed.estimates.windows(2).all(|w| w[0].time <= w[1].time));
        }
        let full = usat::track::smooth_states(&events, || TightEkf::new(config, &transmitters, body.clone()));
        prop_assert_eq!(full.is_err(), !radio || (biased && pairs > usat::track::MAX_BIASED_PAIRS));
        if let Ok(smoothed) = full {
            for estimate in &smoothed.estimates {
                assert_finite(estimate)?;
            }
            prop_assert!(smoothed.estimates.windows(2).all(|w| w[0].time <= w[1].time));
        }
    }

    #[test]
    fn per_epoch_fixes_from_exact_ranges_are_the_true_pose(
        body in body(),
        order in Just((0..6usize).collect::<Vec<_>>()).prop_shuffle(),
        present in prop::collection::vec(any::<bool>(), 6),
        duplicate in 0usize..6,
        x in 1.0..5.0f64,
        y in 1.0..4.5f64,
        heading in -3.1..3.1f64,
    ) {
        let transmitters = room();
        let truth = Pose { position: Point3::new(x, y, 0.0), heading };
        // One epoch of the present transmitters in shuffled order, one of
        // them twice, then a later epoch that closes it.
        let mut list: Vec<usize> = order.into_iter().filter(|&i| present[i]).collect();
        list.push(duplicate);
        let epoch: Vec<(usize, [Range; 6])> = list.iter().map(|&i| (i, [Range::Exact; 6])).collect();
        let events = events(&[(0.0, epoch), (0.01, vec![(0, [Range::Exact; 6])])], &transmitters, &body, &truth);
        let mut snapshot = Snapshot::new(LeastSquares::default(), &transmitters, body.clone())
            .unwrap()
            .with_schedule(SnapshotSchedule::PerEpoch);
        let mut fixes = Vec::new();
        for event in &events {
            if let Ok(Some(fix)) = snapshot.update(event) {
                fixes.push(fix);
            }
        }
        let distinct = (0..6).filter(|&i| present[i] || i == duplicate).count();
        if distinct >= 4 {
            // Four or more transmitters fix every receiver.
            let fix = fixes.first().expect("a fix for the first epoch");
            prop_assert_eq!(fix.time, 0.0);
            prop_assert!((fix.pose.position - truth.position).norm() < 1e-6, "{:?} vs {:?}", fix.pose, truth);
            prop_assert!(usat::geometry::wrap_angle(fix.pose.heading - truth.heading).abs() < 1e-6);
        }
    }
}
