//! One filter step on the paper's scenario: the paper EKF's predict plus
//! 9-row update (virtual position, heading, speed and four ranges), and the
//! tight filter's firing (predict plus four scalar range updates). Filters
//! are initialised and events prepared outside the timed loop.
//!
//! Two ways, both reported:
//! - `…/joseph`, `…/standard`: each step on a fresh copy of a warmed-up
//!   filter (its state usually out of the cache, as after other work
//!   between firings);
//! - `…_stream/…`: one filter consuming a simulated run firing by firing,
//!   as on a robot whose filter stays in the cache; the time per firing.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::{Duration, Instant};
use usat::sim::{Scenario, SimulatedFiring, SimulatedGyro, SimulatedOdometry};
use usat::track::{CovarianceUpdate, GyroSettings, OdometrySettings};
use usat::{Estimator, Input, InputKind, PaperEkf, PaperEkfConfig, TightEkf, TightEkfConfig};

/// The filter after `warm_up` firings of a 1 m/s run, and the firings after.
fn prepared<E: Estimator + Clone>(mut filter: E, warm_up: usize) -> (E, Vec<SimulatedFiring>) {
    let scenario = Scenario::paper(1.0);
    let firings: Vec<SimulatedFiring> = scenario.simulate(42).unwrap().collect();
    for firing in &firings[..warm_up] {
        firing.feed(&mut filter).unwrap();
    }
    assert!(
        filter.estimate().is_some(),
        "filter initialised during warm-up"
    );
    (filter, firings[warm_up..].to_vec())
}

fn bench_step<E: Estimator + Clone>(c: &mut Criterion, name: &str, filter: E) {
    let (filter, firings) = prepared(filter, 40);
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter_batched_ref(
            || {
                k = (k + 1) % firings.len().min(20);
                (filter.clone(), firings[k])
            },
            |(f, firing)| black_box(&*firing).feed(f),
            BatchSize::SmallInput,
        )
    });
}

fn bench_stream<E: Estimator + Clone>(c: &mut Criterion, name: &str, filter: E) {
    let (filter, firings) = prepared(filter, 40);
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut elapsed = Duration::ZERO;
            let mut remaining = iters;
            while remaining > 0 {
                // Restart from the warmed-up filter when the run is used up
                // (outside the timing).
                let mut f = filter.clone();
                let chunk = remaining.min(firings.len() as u64);
                let start = Instant::now();
                for firing in &firings[..chunk as usize] {
                    let _ = black_box(black_box(firing).feed(&mut f));
                }
                elapsed += start.elapsed();
                remaining -= chunk;
            }
            elapsed
        })
    });
}

fn filters(c: &mut Criterion) {
    let s = Scenario::paper(1.0);
    for (form, label) in [
        (CovarianceUpdate::Joseph, "joseph"),
        (CovarianceUpdate::Standard, "standard"),
    ] {
        let config = PaperEkfConfig {
            covariance_update: form,
            ..PaperEkfConfig::default().with_firing_interval(s.firing_interval)
        };
        let paper = PaperEkf::new(config, &s.transmitters, s.body.clone()).unwrap();
        bench_step(c, &format!("paper_ekf_step_9_rows/{label}"), paper.clone());
        bench_stream(c, &format!("paper_ekf_step_9_rows_stream/{label}"), paper);
        let config = TightEkfConfig {
            covariance_update: form,
            ..TightEkfConfig::default()
        };
        let tight = TightEkf::new(config, &s.transmitters, s.body.clone()).unwrap();
        bench_step(
            c,
            &format!("tight_ekf_firing_4_ranges/{label}"),
            tight.clone(),
        );
        bench_stream(
            c,
            &format!("tight_ekf_firing_4_ranges_stream/{label}"),
            tight,
        );
    }
    // The configured motion model alone, as with wheels or a gyro.
    let config = TightEkfConfig {
        motion_mix: None,
        ..TightEkfConfig::default()
    };
    let unmixed = TightEkf::new(config, &s.transmitters, s.body.clone()).unwrap();
    bench_stream(c, "tight_ekf_firing_4_ranges_stream/unmixed", unmixed);
}

/// One input of the robot's own sensors on a warmed-up tight filter with a
/// gyro and odometry, streamed (a run of readings on one filter) and on a
/// fresh copy per input (as `bench_step`), and `pose_at` 50 ms ahead.
fn sensors(c: &mut Criterion) {
    let mut s = Scenario::paper(1.0);
    s.sensors.gyro = Some(SimulatedGyro::default());
    s.sensors.odometry = Some(SimulatedOdometry::default());
    let config = TightEkfConfig {
        gyro: Some(GyroSettings::default()),
        odometry: Some(OdometrySettings::default()),
        ..TightEkfConfig::default()
    };
    let mut filter = TightEkf::new(config, &s.transmitters, s.body.clone()).unwrap();
    let inputs = s.inputs(42).unwrap();
    let (warm_up, rest) = inputs.split_at(inputs.len() / 2);
    for input in warm_up {
        input.feed(&mut filter).unwrap();
    }
    for (name, kind) in [
        ("tight_ekf_gyro_input", InputKind::Gyro),
        ("tight_ekf_odometry_input", InputKind::Odometry),
    ] {
        let samples: Vec<Input> = rest
            .iter()
            .map(|i| i.input)
            .filter(|i| i.kind() == kind)
            .take(20)
            .collect();
        // One filter taking the readings of this kind one after another, as
        // between two firings, timed a run of them at a time: a clock read
        // per reading (20-27 ns on this machine) would weigh as much as a
        // tenth of what it times. Each run starts again from the warmed-up
        // filter (outside the timing): the 20 readings after it, 0.2 s of
        // gyro or 0.4 s of odometry.
        c.bench_function(&format!("{name}_stream"), |b| {
            b.iter_custom(|iters| {
                let mut elapsed = Duration::ZERO;
                let mut remaining = iters;
                while remaining > 0 {
                    let mut f = filter.clone();
                    let run = remaining.min(samples.len() as u64);
                    let start = Instant::now();
                    for input in &samples[..run as usize] {
                        let _ = black_box(f.push(black_box(input)));
                    }
                    elapsed += start.elapsed();
                    remaining -= run;
                }
                elapsed
            })
        });
        let mut k = 0;
        c.bench_function(name, |b| {
            b.iter_batched_ref(
                || {
                    k = (k + 1) % samples.len();
                    (filter.clone(), samples[k])
                },
                |(f, input)| f.push(black_box(input)),
                BatchSize::SmallInput,
            )
        });
    }
    let now = filter.estimate().unwrap().time;
    c.bench_function("tight_ekf_pose_at_50ms", |b| {
        b.iter(|| filter.pose_at(black_box(now + 0.05)))
    });
    // From the ranges alone, with the motion mix running: two tracks
    // predicted and their mixture.
    let plain = Scenario::paper(1.0);
    let mut mixed = TightEkf::new(
        TightEkfConfig::default(),
        &plain.transmitters,
        plain.body.clone(),
    )
    .unwrap();
    let firings = plain.inputs(42).unwrap();
    for input in &firings[..firings.len() / 2] {
        input.feed(&mut mixed).unwrap();
    }
    let now = mixed.estimate().unwrap().time;
    c.bench_function("tight_ekf_pose_at_50ms/mixed", |b| {
        b.iter(|| mixed.pose_at(black_box(now + 0.05)))
    });
}

criterion_group!(benches, filters, sensors);
criterion_main!(benches);
