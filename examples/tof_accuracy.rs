//! Arrival-time accuracy of each detector against the Cramér–Rao bound.
//!
//! A 40 kHz, 10-cycle Hann burst sampled at 1 MHz arrives at a random
//! fractional delay between 4 and 6 ms in a 10 ms window; white Gaussian
//! noise sets the SNR (burst power over noise power). Each detector is first
//! calibrated at 30 dB (its constant trigger offset, as `d0` is calibrated),
//! then run at each SNR.
//!
//! ```text
//! cargo run --release --example tof_accuracy
//! cargo run --release --example tof_accuracy -- --format csv --trials 2000
//! ```
//!
//! CSV rows: `detector,snr_db,rms_us,bias_us,detect_rate,crlb_us`. `rms_us`
//! and `bias_us` are over detected trials, after calibration.

use clap::Parser;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use usat::signal::{
    ArrivalDetector, Burst, EnvelopeDetector, MatchedFilter, PeriodDetector, ThresholdDetector,
    calibration_offset,
};
use usat::sim::Channel;

const WINDOW: usize = 10_000;
const AMPLITUDE: f64 = 0.1;

/// Arrival-time accuracy of each detector against the Cramér–Rao bound.
#[derive(Parser)]
struct Options {
    /// Output format: text or csv.
    #[arg(long = "format", value_parser = ["text", "csv"], default_value = "text")]
    format: String,
    /// Trials per detector and SNR.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..))]
    trials: u64,
}

/// One SNR's statistics for one detector.
struct Row {
    rms: f64,
    bias: f64,
    rate: f64,
}

fn channel_at(snr_db: f64) -> Channel {
    let mut channel = Channel {
        adc: None,
        ..Channel::default()
    };
    channel.noise_sigma = channel.noise_sigma_for(AMPLITUDE, snr_db);
    channel
}

fn measure<D: ArrivalDetector>(
    detector: &D,
    snr_db: f64,
    offset: f64,
    trials: u64,
    seed: u64,
) -> Row {
    let channel = channel_at(snr_db);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut window = vec![0.0; WINDOW];
    let mut stream = detector.stream().expect("valid detector");
    let (mut sum, mut sum_sq, mut detected) = (0.0, 0.0, 0usize);
    for _ in 0..trials {
        let delay = rng.random_range(4e-3..6e-3);
        channel.synthesize_amplitude(delay, AMPLITUDE, 0.0, &mut rng, &mut window);
        usat::signal::ArrivalStream::push(&mut stream, &window);
        if let Ok(arrival) = usat::signal::ArrivalStream::finish(&mut stream) {
            let error = arrival.time - offset - delay;
            sum += error;
            sum_sq += error * error;
            detected += 1;
        }
    }
    let n = detected.max(1) as f64;
    Row {
        rms: (sum_sq / n).sqrt(),
        bias: sum / n,
        rate: detected as f64 / trials as f64,
    }
}

fn calibrate<D: ArrivalDetector>(detector: &D) -> f64 {
    let channel = channel_at(30.0);
    let mut rng = StdRng::seed_from_u64(7);
    let mut window = vec![0.0; WINDOW];
    calibration_offset(detector, &mut window, 5e-3, 200, |_, w| {
        channel.synthesize_amplitude(5e-3, AMPLITUDE, 0.0, &mut rng, w)
    })
    .expect("detects at 30 dB")
}

fn run<D: ArrivalDetector>(name: &str, detector: &D, options: &Options) {
    let offset = calibrate(detector);
    let burst = Burst::default();
    let csv = options.format == "csv";
    if !csv {
        println!("\n{name} (calibrated offset {:.3} µs)", offset * 1e6);
        println!(
            "{:>8}{:>12}{:>12}{:>12}{:>12}{:>10}",
            "SNR dB", "RMS µs", "bias µs", "CRLB µs", "RMS/CRLB", "detected"
        );
    }
    for (k, snr_db) in (0..=30).step_by(5).enumerate() {
        let snr_db = f64::from(snr_db);
        let row = measure(detector, snr_db, offset, options.trials, 1000 + k as u64);
        let sigma = channel_at(snr_db).noise_sigma;
        let crlb = burst.arrival_time_crlb(AMPLITUDE, sigma, 5e-3);
        if csv {
            println!(
                "{name},{snr_db},{:.5},{:.5},{:.4},{:.5}",
                row.rms * 1e6,
                row.bias * 1e6,
                row.rate,
                crlb * 1e6
            );
        } else {
            println!(
                "{snr_db:>8.0}{:>12.4}{:>12.4}{:>12.4}{:>12.2}{:>9.1}%",
                row.rms * 1e6,
                row.bias * 1e6,
                crlb * 1e6,
                row.rms / crlb,
                row.rate * 100.0
            );
        }
    }
}

fn main() {
    let options = Options::parse();
    if options.format == "csv" {
        println!("detector,snr_db,rms_us,bias_us,detect_rate,crlb_us");
    } else {
        println!(
            "Arrival-time error, {} trials per SNR, 40 kHz 10-cycle Hann burst at 1 MHz",
            options.trials
        );
    }
    run("matched_filter", &MatchedFilter::default(), &options);
    run("envelope", &EnvelopeDetector::default(), &options);
    run("threshold", &ThresholdDetector::default(), &options);
    run("period", &PeriodDetector::default(), &options);
}
