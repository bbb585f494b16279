//! Detector throughput on a 30 ms listening window at 1 MHz (30,000
//! samples) holding one burst at 20 dB SNR. Reported as samples per second.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::hint::black_box;
use usat::signal::{
    ArrivalDetector, ArrivalStream, EnvelopeDetector, MatchedFilter, PeriodDetector,
    ThresholdDetector,
};
use usat::sim::Channel;

const WINDOW: usize = 30_000;

fn window() -> Vec<f64> {
    let mut channel = Channel::default();
    channel.noise_sigma = channel.noise_sigma_for(0.1, 20.0);
    let mut samples = vec![0.0; WINDOW];
    let mut rng = StdRng::seed_from_u64(42);
    channel.synthesize_amplitude(12.3456e-3, 0.1, 0.0, &mut rng, &mut samples);
    samples
}

fn bench<D: ArrivalDetector>(c: &mut Criterion, name: &str, detector: D, samples: &[f64]) {
    let mut group = c.benchmark_group("detector_30ms_window");
    group.throughput(Throughput::Elements(WINDOW as u64));
    let mut stream = detector.stream().unwrap();
    group.bench_function(name, |b| {
        b.iter(|| {
            stream.push(black_box(samples));
            stream.finish()
        })
    });
    group.finish();
}

fn detectors(c: &mut Criterion) {
    let samples = window();
    bench(c, "matched_filter", MatchedFilter::default(), &samples);
    bench(c, "envelope", EnvelopeDetector::default(), &samples);
    bench(c, "threshold", ThresholdDetector::default(), &samples);
    bench(c, "period", PeriodDetector::default(), &samples);
}

criterion_group!(benches, detectors);
criterion_main!(benches);
