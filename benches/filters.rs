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
use usat::sim::{Scenario, SimulatedFiring};
use usat::track::CovarianceUpdate;
use usat::{Estimator, PaperEkf, PaperEkfConfig, TightEkf, TightEkfConfig};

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
}

criterion_group!(benches, filters);
criterion_main!(benches);
