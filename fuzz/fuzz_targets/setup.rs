//! Setup files: any text is a setup or an error, never a panic; every
//! estimator a setup describes takes any event stream with `Ok` or `Err`
//! and gives finite estimates with sound covariances.
#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use usat::Estimator;
use usat::nalgebra::DMatrix;
use usat::setup::{FilterKind, Setup};
use usat_fuzz::{assert_finite, assert_sound, events, text_then_bytes};

fuzz_target!(|data: &[u8]| {
    let (text, mut rest) = text_then_bytes(data);
    let _ = run(&text, &mut rest);
});

fn run(text: &str, u: &mut Unstructured) -> arbitrary::Result<()> {
    let Ok(setup) = Setup::from_toml(text) else {
        return Ok(());
    };
    let transmitters = setup.transmitters.len();
    let receivers = setup.receivers.len();
    let events = events(u, transmitters, receivers)?;
    for kind in [
        FilterKind::Tight,
        FilterKind::Paper,
        FilterKind::Geometric,
        FilterKind::LeastSquares,
    ] {
        let Ok(mut estimator) = setup.estimator_of(kind) else {
            continue;
        };
        for event in &events {
            if let Ok(Some(estimate)) = estimator.update(event) {
                assert_finite(estimate.pose.position.coords.iter(), "setup estimate");
                assert!(estimate.pose.heading.is_finite());
                if let Some(c) = estimate.covariance {
                    assert_sound(&DMatrix::from_fn(4, 4, |i, j| c[(i, j)]), "setup estimate");
                }
            }
        }
    }
    if let Ok(log) = setup.read_arrivals(text) {
        let _ = log.events.len();
    }
    Ok(())
}
