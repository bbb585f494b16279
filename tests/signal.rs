//! Arrival detectors against known delays, noise, echoes and garbage.

use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use usat::Error;
use usat::signal::{
    ArrivalDetector, ArrivalStream, Burst, DETECTOR_NAMES, DetectorVisitor, EnvelopeDetector,
    MatchedFilter, PeriodDetector, ThresholdDetector, calibration_offset, each_detector,
};
use usat::sim::{Channel, Echo};

const WINDOW: usize = 10_000;
const AMPLITUDE: f64 = 0.1;

fn quiet_channel() -> Channel {
    Channel {
        noise_sigma: 0.0,
        adc: None,
        ..Channel::default()
    }
}

fn noisy_channel(snr_db: f64) -> Channel {
    let mut channel = Channel {
        adc: None,
        ..Channel::default()
    };
    channel.noise_sigma = channel.noise_sigma_for(AMPLITUDE, snr_db);
    channel
}

fn offset<D: ArrivalDetector>(detector: &D, channel: &Channel, seed: u64) -> f64 {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut window = vec![0.0; WINDOW];
    calibration_offset(detector, &mut window, 5e-3, 50, |_, w| {
        channel.synthesize_amplitude(5e-3, AMPLITUDE, 0.0, &mut rng, w)
    })
    .unwrap()
}

/// Calibration offsets of the four detectors on a noise-free burst at 5 ms
/// (matched filter, envelope, period, threshold), computed once.
fn noise_free_offsets() -> [f64; 4] {
    static OFFSETS: std::sync::OnceLock<[f64; 4]> = std::sync::OnceLock::new();
    *OFFSETS.get_or_init(|| {
        let channel = quiet_channel();
        [
            offset(&MatchedFilter::default(), &channel, 1),
            offset(&EnvelopeDetector::default(), &channel, 1),
            offset(&PeriodDetector::default(), &channel, 1),
            offset(&ThresholdDetector::default(), &channel, 1),
        ]
    })
}

/// Detects a noise-free burst at `delay` after calibrating at 5 ms; returns the error, seconds.
fn noise_free_error<D: ArrivalDetector>(detector: &D, calibration: f64, delay: f64) -> f64 {
    let mut rng = StdRng::seed_from_u64(2);
    let mut window = vec![0.0; WINDOW];
    quiet_channel().synthesize_amplitude(delay, AMPLITUDE, 0.0, &mut rng, &mut window);
    detector.detect(&window).unwrap().time - calibration - delay
}

proptest! {
    #[test]
    fn noise_free_bursts_are_found_at_their_delay(delay in 1e-3..8e-3f64) {
        // Tolerances: the phase-resolved matched filter to 5 ns (0.005
        // samples); the interpolated envelope and zero crossings to 50 ns
        // (their linear interpolation errs by a few hundredths of a sample);
        // the threshold detector triggers on the first sample above zero, so
        // to one sample (1 µs).
        let [matched, envelope, period, threshold] = noise_free_offsets();
        let e = noise_free_error(&MatchedFilter::default(), matched, delay);
        prop_assert!(e.abs() < 5e-9, "matched filter {e}");
        let e = noise_free_error(&EnvelopeDetector::default(), envelope, delay);
        prop_assert!(e.abs() < 50e-9, "envelope {e}");
        let e = noise_free_error(&PeriodDetector::default(), period, delay);
        prop_assert!(e.abs() < 50e-9, "period {e}");
        let e = noise_free_error(&ThresholdDetector::default(), threshold, delay);
        prop_assert!(e.abs() < 1e-6, "threshold {e}");
    }

    #[test]
    fn arbitrary_buffers_never_panic(
        samples in prop::collection::vec(
            prop_oneof![
                4 => -1.0..1.0f64,
                1 => Just(0.0),
                1 => Just(1.0),
                1 => Just(-1.0),
                1 => Just(f64::NAN),
                1 => Just(f64::INFINITY),
                1 => any::<f64>(),
            ],
            0..3000,
        ),
        clipped in any::<bool>(),
    ) {
        let mut buffer = samples.clone();
        if clipped {
            for v in &mut buffer { *v = v.clamp(-0.01, 0.01); }
        }
        let settings = usat::signal::DetectorSettings { full_scale: Some(0.01), ..Default::default() };
        // Every detector of the crate's list.
        struct Detect<'a>(&'a [f64], Vec<(&'static str, usat::Result<f64>)>);
        impl DetectorVisitor for Detect<'_> {
            fn visit<D: ArrivalDetector>(&mut self, name: &'static str, detector: D) {
                self.1.push((name, detector.detect(self.0).map(|a| a.time)));
            }
        }
        let mut detect = Detect(&buffer, Vec::new());
        each_detector(settings, &mut detect);
        prop_assert_eq!(detect.1.len(), DETECTOR_NAMES.len());
        for (name, time) in detect.1 {
            if let Ok(time) = time {
                prop_assert!(time.is_finite() && time >= -1e-3, "{name}: {time}");
            }
        }
    }

    #[test]
    fn chunked_streams_match_whole_windows(cuts in prop::collection::vec(1usize..3000, 1..8), seed in 0u64..1000) {
        let channel = noisy_channel(20.0);
        let mut rng = StdRng::seed_from_u64(seed);
        let mut window = vec![0.0; WINDOW];
        channel.synthesize_amplitude(rng.random_range(2e-3..7e-3), AMPLITUDE, 0.0, &mut rng, &mut window);
        fn chunked<D: ArrivalDetector>(d: &D, window: &[f64], cuts: &[usize]) -> usat::Result<f64> {
            let mut stream = d.stream()?;
            let mut rest = window;
            for &cut in cuts {
                let (head, tail) = rest.split_at(cut.min(rest.len()));
                stream.push(head);
                rest = tail;
            }
            stream.push(rest);
            stream.finish().map(|a| a.time)
        }
        // Every detector of the crate's list: chunked as whole.
        struct Compare<'a> {
            window: &'a [f64],
            cuts: &'a [usize],
            differing: Vec<&'static str>,
            visited: usize,
        }
        impl DetectorVisitor for Compare<'_> {
            fn visit<D: ArrivalDetector>(&mut self, name: &'static str, detector: D) {
                self.visited += 1;
                let whole = detector.detect(self.window).map(|a| a.time);
                if chunked(&detector, self.window, self.cuts) != whole {
                    self.differing.push(name);
                }
            }
        }
        let mut compare = Compare { window: &window, cuts: &cuts, differing: Vec::new(), visited: 0 };
        each_detector(usat::signal::DetectorSettings::default(), &mut compare);
        prop_assert_eq!(compare.visited, DETECTOR_NAMES.len());
        prop_assert!(compare.differing.is_empty(), "{:?}", compare.differing);
    }
}

fn rms_error<D: ArrivalDetector>(
    detector: &D,
    channel: &Channel,
    trials: usize,
    seed: u64,
) -> (f64, usize) {
    let calibration = offset(detector, &noisy_channel(30.0), 3);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut window = vec![0.0; WINDOW];
    let (mut sum_sq, mut worst, mut detected) = (0.0, 0.0f64, 0);
    for _ in 0..trials {
        let delay = rng.random_range(3e-3..6e-3);
        channel.synthesize_amplitude(delay, AMPLITUDE, 0.0, &mut rng, &mut window);
        if let Ok(a) = detector.detect(&window) {
            let e = a.time - calibration - delay;
            sum_sq += e * e;
            worst = worst.max(e.abs());
            detected += 1;
        }
    }
    assert!(
        worst < 0.5e-3,
        "an error of {worst} s: locked onto something else"
    );
    ((sum_sq / detected.max(1) as f64).sqrt(), detected)
}

#[test]
fn matched_filter_is_near_the_cramer_rao_bound_at_20_db() {
    // 400 trials: the RMS estimate's relative standard error is ~4 %, far
    // inside the factor-2 acceptance band (measured ≈ 1.07×).
    let channel = noisy_channel(20.0);
    let (rms, detected) = rms_error(&MatchedFilter::default(), &channel, 400, 11);
    let crlb = Burst::default().arrival_time_crlb(AMPLITUDE, channel.noise_sigma, 5e-3);
    assert_eq!(detected, 400);
    assert!(rms < 2.0 * crlb, "RMS {rms} vs CRLB {crlb}");
    assert!(
        rms > 0.8 * crlb,
        "better than the bound by more than sampling error: {rms} vs {crlb}"
    );
}

#[test]
fn no_detector_locks_onto_a_weaker_later_echo() {
    let mut channel = noisy_channel(20.0);
    channel.echo = Some(Echo {
        extra_delay: 1e-3,
        relative_gain_db: -6.0,
    });
    // rms_error asserts every detection lies within 0.5 ms of the direct arrival.
    let (_, d1) = rms_error(&MatchedFilter::default(), &channel, 200, 21);
    let (_, d2) = rms_error(&EnvelopeDetector::default(), &channel, 200, 22);
    let (_, d3) = rms_error(&ThresholdDetector::default(), &channel, 200, 23);
    let (_, d4) = rms_error(&PeriodDetector::default(), &channel, 200, 24);
    for detected in [d1, d2, d3, d4] {
        assert!(detected >= 198, "detected {detected} of 200");
    }
}

#[test]
fn period_detector_tolerates_doppler_at_walking_speed() {
    // 1 m/s closing speed compresses the carrier by 0.3 %, inside ε = 5 %.
    let channel = noisy_channel(25.0);
    let detector = PeriodDetector::default();
    let mut rng = StdRng::seed_from_u64(5);
    let mut window = vec![0.0; WINDOW];
    channel.synthesize_amplitude(4e-3, AMPLITUDE, 1.0, &mut rng, &mut window);
    assert!(detector.detect(&window).is_ok());
    // A 25 % frequency error is not accepted as the burst. (Smaller errors
    // are partly pulled back to the carrier by the matched convolution.)
    channel.synthesize_amplitude(4e-3, AMPLITUDE, 0.25 * 343.21, &mut rng, &mut window);
    assert!(matches!(
        detector.detect(&window),
        Err(Error::NoArrival { .. })
    ));
}

#[test]
fn typed_reasons_for_no_arrival() {
    let detector = MatchedFilter::default();
    assert!(matches!(
        detector.detect(&[0.0; 100]),
        Err(Error::WindowTooShort { .. })
    ));
    let mut noise_only = vec![0.0; WINDOW];
    noisy_channel(20.0).synthesize_amplitude(
        1.0,
        0.0,
        0.0,
        &mut StdRng::seed_from_u64(1),
        &mut noise_only,
    );
    assert!(matches!(
        detector.detect(&noise_only),
        Err(Error::NoArrival { .. })
    ));
    let mut bad = vec![0.0; WINDOW];
    bad[77] = f64::NAN;
    assert_eq!(
        detector.detect(&bad).unwrap_err(),
        Error::NonFiniteSample { index: 77 }
    );
    let mut loud = vec![0.0; WINDOW];
    Channel {
        noise_sigma: 1e-3,
        ..Channel::default()
    }
    .synthesize_amplitude(4e-3, 5.0, 0.0, &mut StdRng::seed_from_u64(1), &mut loud);
    let clipping = MatchedFilter {
        settings: usat::signal::DetectorSettings {
            full_scale: Some(1.0),
            ..Default::default()
        },
        ..MatchedFilter::default()
    };
    assert!(matches!(
        clipping.detect(&loud),
        Err(Error::Saturated { .. })
    ));
}
