//! The signal chain: the transmitted burst, the received-signal model, and
//! arrival detectors (usat-math §1.3–1.4).

mod burst;
mod channel;
mod correlator;
mod detect;

pub use burst::{Burst, BurstWindow};
pub use channel::{Adc, Channel, Echo};
pub use detect::{
    Arrival, ArrivalDetector, ArrivalStream, DetectorSettings, EnvelopeDetector, EnvelopeStream,
    MatchedFilter, MatchedFilterStream, PeriodDetector, PeriodStream, ThresholdDetector,
    ThresholdStream, calibration_offset,
};
