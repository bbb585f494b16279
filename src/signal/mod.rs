//! The signal chain on the robot: the transmitted burst a detector matches,
//! and the arrival detectors (docs/maths.md §1.3–1.4), one file each under
//! `detect/`. The received-signal model that the simulator feeds them lives
//! in `sim` (`sim::Channel`, feature `sim`).

mod burst;
mod correlator;
mod detect;

pub use burst::{Burst, BurstWindow};
pub use detect::{
    ArrivalDetector, ArrivalStream, DETECTOR_NAMES, Detection, DetectorSettings, DetectorVisitor,
    EnvelopeDetector, EnvelopeStream, MAX_SAMPLE, MatchedFilter, MatchedFilterStream,
    PeriodDetector, PeriodStream, ThresholdDetector, ThresholdStream, calibration_offset,
    each_detector,
};
