//! No solver allocates on the heap per fix (the brief's hot-path rule).
//!
//! A counting global allocator tallies allocations made by this thread while
//! fixes are computed. Thread-local, so the test harness's own threads do not
//! disturb the count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::Point3;
use usat::geometry::{MAX_RECEIVERS, paper_layout_sloped};
use usat::sim::Scenario;
use usat::track::VirtualSensorSource;
use usat::{
    Body, Estimator, Geometric, InverseMatrix, LeastSquares, PaperEkf, PaperEkfConfig, Pose,
    PositionSolver, TightEkf, TightEkfConfig, Transmitter,
};

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: defers every call to the system allocator unchanged; the counter is
// a const-initialised thread-local that never allocates itself.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> usize {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

#[test]
fn fixes_and_headings_do_not_allocate() {
    let mut layout = paper_layout_sloped().to_vec();
    layout.extend([
        Transmitter::new(5, 2.5, 0.0, 2.9),
        Transmitter::new(6, 5.0, 2.5, 2.6),
        Transmitter::new(7, 2.5, 5.0, 2.7),
        Transmitter::new(8, 0.0, 2.5, 3.0),
    ]);
    let truth = Point3::new(1.3, 2.1, 0.1);
    let ranges: Vec<f64> = layout
        .iter()
        .map(|t| (t.position - truth).norm() + 0.004)
        .collect();
    let solvers: [&dyn PositionSolver; 3] = [
        &InverseMatrix::default(),
        &Geometric::default(),
        &LeastSquares::default(),
    ];
    // Sanity check that the counter works at all.
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
    for n in [4, 8] {
        for solver in solvers {
            let count = allocations_during(|| {
                for _ in 0..100 {
                    let fix = solver.solve(&layout[..n], &ranges[..n]);
                    std::hint::black_box(fix.unwrap());
                }
            });
            assert_eq!(count, 0, "{n} transmitters");
        }
    }
    let body = Body::paper();
    let mut buf = [Point3::origin(); MAX_RECEIVERS];
    let count = allocations_during(|| {
        let receivers = body.receiver_positions(&Pose::new(1.0, 2.0, 0.0, 0.3), &mut buf);
        std::hint::black_box(body.pose_from_receivers(receivers).unwrap());
    });
    assert_eq!(count, 0, "pose from receivers");
}

#[test]
fn filter_steps_do_not_allocate() {
    let scenario = Scenario::paper(1.0);
    let firings: Vec<_> = scenario.simulate(4).unwrap().collect();
    let (warm_up, measured) = firings.split_at(40);
    let sideslip_with_biases = TightEkfConfig {
        motion: usat::MotionModel::Sideslip,
        pair_bias: Some(usat::track::PairBiasSettings {
            sigma: 0.006,
            correlation_time: 1.0,
        }),
        ..TightEkfConfig::default()
    };
    // The longest unbiased state: the sideslip model, a gyro and the
    // common range offset (a track of 13 states).
    let longest = TightEkfConfig {
        motion: usat::MotionModel::Sideslip,
        range_offset: Some(usat::RangeOffsetSettings::default()),
        gyro: Some(usat::GyroSettings::default()),
        odometry: Some(usat::OdometrySettings::default()),
        barometer: Some(usat::BarometerSettings::default()),
        ..TightEkfConfig::default()
    };
    let mut filters: Vec<Box<dyn Estimator>> = vec![
        Box::new(TightEkf::new(longest, &scenario.transmitters, scenario.body.clone()).unwrap()),
        Box::new(
            TightEkf::new(
                TightEkfConfig::default(),
                &scenario.transmitters,
                scenario.body.clone(),
            )
            .unwrap(),
        ),
        Box::new(
            TightEkf::new(
                sideslip_with_biases,
                &scenario.transmitters,
                scenario.body.clone(),
            )
            .unwrap(),
        ),
        Box::new(
            PaperEkf::new(
                PaperEkfConfig::default().with_firing_interval(scenario.firing_interval),
                &scenario.transmitters,
                scenario.body.clone(),
            )
            .unwrap(),
        ),
        Box::new(
            PaperEkf::new(
                PaperEkfConfig {
                    sensors: VirtualSensorSource::GeometricFixes,
                    ..PaperEkfConfig::default().with_firing_interval(scenario.firing_interval)
                },
                &scenario.transmitters,
                scenario.body.clone(),
            )
            .unwrap(),
        ),
    ];
    for filter in &mut filters {
        for firing in warm_up {
            firing.feed(filter.as_mut()).unwrap();
        }
        let count = allocations_during(|| {
            for firing in measured {
                std::hint::black_box(firing.feed(filter.as_mut()).unwrap());
            }
        });
        assert_eq!(count, 0);
    }
}

#[test]
fn sensor_inputs_and_predictions_do_not_allocate() {
    use usat::sim::{SimulatedGyro, SimulatedOdometry};
    use usat::track::{GyroSettings, OdometrySettings};
    let mut scenario = Scenario::paper(0.5);
    scenario.sensors.gyro = Some(SimulatedGyro::default());
    scenario.sensors.odometry = Some(SimulatedOdometry::default());
    // Ranges late beside the sensors: every firing is fused by a replay.
    scenario.sensors.range_latency = 0.1;
    scenario.sensors.out_of_order = 0.1;
    let config = TightEkfConfig {
        gyro: Some(GyroSettings::default()),
        odometry: Some(OdometrySettings::default()),
        max_delay: 0.3,
        ..TightEkfConfig::default()
    };
    let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
    let inputs = scenario.inputs(5).unwrap();
    let (warm_up, measured) = inputs.split_at(inputs.len() / 2);
    for input in warm_up {
        input.feed(&mut filter).unwrap();
    }
    let count = allocations_during(|| {
        for input in measured {
            std::hint::black_box(input.feed(&mut filter).unwrap());
            let now = filter.estimate().unwrap().time;
            std::hint::black_box(filter.pose_at(now + 0.05).unwrap());
        }
    });
    assert_eq!(count, 0);
}

/// A body of one receiver searches for its heading with several tracks at
/// once (see `TightEkf`), and a late input replays them: all in storage
/// sized when the filter is made.
#[test]
fn a_heading_search_does_not_allocate() {
    use usat::sim::SimulatedOdometry;
    use usat::sim::cases::one_receiver;
    use usat::track::OdometrySettings;
    let mut scenario = one_receiver(Scenario::paper(0.5));
    scenario.sensors.odometry = Some(SimulatedOdometry::default());
    scenario.sensors.range_latency = 0.1;
    scenario.sensors.out_of_order = 0.1;
    let config = TightEkfConfig {
        odometry: Some(OdometrySettings::default()),
        max_delay: 0.3,
        ..TightEkfConfig::default()
    };
    let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
    let inputs = scenario.inputs(3).unwrap();
    // Until the first estimate: the start's batch fit is not a step.
    let started = inputs
        .iter()
        .position(|input| input.feed(&mut filter).unwrap().is_some())
        .unwrap();
    let measured = &inputs[started + 1..];
    let count = allocations_during(|| {
        for input in measured {
            std::hint::black_box(input.feed(&mut filter).unwrap());
        }
    });
    assert_eq!(count, 0);
    // The search ran through the start of the motion, and ended.
    let heading = filter.estimate().unwrap().covariance.unwrap()[(3, 3)];
    assert!(
        heading.sqrt() < 0.1,
        "heading found: σ {} rad",
        heading.sqrt()
    );
}

/// A standing robot's track runs a copy held at rest (see `TightEkf`),
/// dropped and made again as the ranges judge it: in storage kept from
/// the first one, with pair biases too (whose track is on the heap).
#[test]
fn a_copy_held_at_rest_does_not_allocate() {
    let scenario = Scenario::paper(0.0);
    let firings: Vec<_> = scenario.simulate(6).unwrap().collect();
    let (warm_up, measured) = firings.split_at(12);
    let biased = TightEkfConfig {
        pair_bias: Some(usat::track::PairBiasSettings {
            sigma: 0.006,
            correlation_time: 1.0,
        }),
        ..TightEkfConfig::default()
    };
    for config in [TightEkfConfig::default(), biased] {
        let mut filter =
            TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
        for firing in warm_up {
            firing.feed(&mut filter).unwrap();
        }
        let count = allocations_during(|| {
            for firing in measured {
                std::hint::black_box(firing.feed(&mut filter).unwrap());
            }
        });
        assert_eq!(count, 0);
        // The copy was reported: speeds held at zero.
        assert_eq!(filter.state_entry("speed").unwrap(), (0.0, 0.0));
    }
}
