//! What the tight filter's parts hand each other for one firing: its
//! arrivals ready to fuse, what fusing them did, and the running counts.

use crate::geometry::MAX_RECEIVERS;
use crate::track::measure::range_noise::RangeSeen;

/// One range of a firing, ready to fuse.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Reception {
    /// Reception time `t_emit + d/c`, seconds.
    pub received: f64,
    /// The receiver's index on the body.
    pub receiver: usize,
    /// The range, metres.
    pub range: f64,
    /// Its noise variance, m².
    pub variance: f64,
}

/// What the filter has done so far.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Counts {
    pub rejected: usize,
    pub accepted: usize,
    pub manoeuvres: usize,
    pub consecutive_manoeuvres: usize,
    pub restarts: usize,
    /// Starts and restarts of the track (a refit of its heading included).
    pub starts: usize,
    /// Firings fused, for the covariance's full check every
    /// `FULL_CHECK_INTERVAL`.
    pub firings: usize,
    /// Firings since the last try to fit a heading the track lacks.
    pub since_heading_fit: usize,
    /// Sensor readings fused, refused by the gate, and come before a start.
    pub readings: usize,
    pub rejected_readings: usize,
    pub readings_waiting: usize,
    /// Events that held no range, which changed nothing.
    pub empty_events: usize,
}

impl Counts {
    /// Counts a fused firing.
    pub fn record(&mut self, fused: &Fused, manoeuvre: bool) {
        self.accepted += fused.accepted;
        self.rejected += fused.rejected;
        if manoeuvre {
            self.manoeuvres += 1;
            self.consecutive_manoeuvres += 1;
        } else {
            self.consecutive_manoeuvres = 0;
        }
    }
}

/// What one firing's arrivals did.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Fused {
    /// Ranges fused.
    pub accepted: usize,
    /// Ranges the gate rejected.
    pub rejected: usize,
    /// Sum of the fused ranges' normalised innovations squared, for a
    /// track held at rest or scored (zero otherwise).
    pub nis: f64,
    /// For a scored firing, the log-likelihood of its ranges given the
    /// track before it, up to a constant per range: `−½ Σ (ν²/S + ln S)`,
    /// a rejected range counted at the gate (zero otherwise).
    pub log_likelihood: f64,
    /// Whether the firing was fused as a manoeuvre (its ranges misfitting
    /// the motion model's prediction, the state widened first).
    pub manoeuvre: bool,
    /// The fused ranges' innovations, for learning their noise: the first
    /// `accepted` entries.
    pub seen: [RangeSeen; MAX_RECEIVERS],
}

impl Fused {
    /// The fused ranges' innovations.
    pub fn seen(&self) -> &[RangeSeen] {
        &self.seen[..self.accepted.min(MAX_RECEIVERS)]
    }
}
