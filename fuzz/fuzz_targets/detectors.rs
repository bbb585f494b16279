//! The four detectors over arbitrary samples and chunkings: `Ok` or `Err`,
//! never a panic; an `Ok` arrival is at a finite time inside its window,
//! and the same however the window is cut into chunks.
#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use usat::signal::{
    ArrivalDetector, ArrivalStream, EnvelopeDetector, MatchedFilter, PeriodDetector,
    ThresholdDetector,
};
use usat_fuzz::number;

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});

fn run(u: &mut Unstructured) -> arbitrary::Result<()> {
    let len = u.int_in_range(0..=12_000)?;
    let mut window = vec![0.0; len];
    if u.arbitrary::<bool>()? {
        // A burst at a random delay, in noise, at a random scale.
        use rand::SeedableRng;
        let channel = usat::sim::Channel {
            noise_sigma: number(u, 0.0, 0.3)?,
            ..usat::sim::Channel::default()
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(u64::arbitrary(u)?);
        channel.synthesize_amplitude(
            number(u, 0.0, 0.012)?,
            number(u, 0.0, 1.0)?,
            0.0,
            &mut rng,
            &mut window,
        );
        let scale = usat_fuzz::decade(u, -200, 200)?;
        for v in &mut window {
            *v *= scale;
        }
    }
    // Then any samples, anywhere.
    for _ in 0..u.int_in_range(0..=32)? {
        if len == 0 {
            break;
        }
        let at = u.choose_index(len)?;
        window[at] = f64::arbitrary(u)?;
    }
    let mut cuts = Vec::new();
    for _ in 0..u.int_in_range(0..=16)? {
        cuts.push(u.int_in_range(0..=len)?);
    }
    cuts.sort_unstable();
    check(&MatchedFilter::default(), &window, &cuts);
    check(&EnvelopeDetector::default(), &window, &cuts);
    check(&ThresholdDetector::default(), &window, &cuts);
    check(&PeriodDetector::default(), &window, &cuts);
    Ok(())
}

fn check<D: ArrivalDetector>(detector: &D, window: &[f64], cuts: &[usize]) {
    let whole = detector.detect(window);
    let mut stream = detector.stream().expect("default settings are valid");
    let mut from = 0;
    for &cut in cuts {
        stream.push(&window[from..cut]);
        from = cut;
    }
    stream.push(&window[from..]);
    let chunked = stream.finish();
    match (&whole, &chunked) {
        (Ok(a), Ok(b)) => {
            assert!(a.time.is_finite() && a.time >= 0.0, "{a:?}");
            assert!(a.time_sigma.is_finite(), "{a:?}");
            assert_eq!(
                a.time.to_bits(),
                b.time.to_bits(),
                "chunked {b:?}, whole {a:?}"
            );
        }
        (Err(a), Err(b)) => assert_eq!(a, b),
        _ => panic!("whole {whole:?}, chunked {chunked:?}"),
    }
}
