//! Arrival-time accuracy of each detector against the Cramér–Rao bound: a
//! 40 kHz, 10-cycle Hann burst at 1 MHz in white noise, 500 trials per SNR,
//! each detector calibrated at 30 dB first ([`usat::sim::accuracy`]). The
//! full tool, with bias, detection rate and CSV: `usat accuracy toa`.
//!
//! ```text
//! cargo run --release --example tof_accuracy
//! ```

use usat::signal::{
    ArrivalDetector, EnvelopeDetector, MatchedFilter, PeriodDetector, ThresholdDetector,
};
use usat::sim::accuracy::ArrivalTrials;

fn show<D: ArrivalDetector>(name: &str, detector: &D) -> Result<(), usat::Error> {
    let trials = ArrivalTrials::default();
    let offset = trials.calibrate(detector)?;
    print!("{name:<15}");
    // The seeds `usat accuracy toa` uses at these SNRs.
    for (seed, snr_db) in [(1000, 0.0), (1002, 10.0), (1004, 20.0), (1006, 30.0)] {
        let row = trials.measure(detector, snr_db, offset, seed)?;
        print!("  {snr_db:>2} dB: {:.2}× CRLB", row.rms / row.crlb);
    }
    println!();
    Ok(())
}

fn main() -> Result<(), usat::Error> {
    println!("RMS arrival-time error over the Cramér–Rao bound");
    show("matched filter", &MatchedFilter::default())?;
    show("envelope", &EnvelopeDetector::default())?;
    show("threshold", &ThresholdDetector::default())?;
    show("period", &PeriodDetector::default())
}
