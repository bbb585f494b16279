//! Arrival detectors: samples in, a time of arrival out (docs/maths.md §1.3–1.4).
//!
//! Every detector is streaming: [`ArrivalDetector::stream`] gives an
//! [`ArrivalStream`] that takes the listening window in chunks, as an A/D
//! driver delivers it, and [`ArrivalStream::finish`] reports the arrival.
//! Streams allocate once, when created, and never per sample.
//!
//! Window convention: sample `n` (0-based) is taken `n·T_s` after the
//! burst's emission; arrival times are seconds from emission. The first
//! `noise_samples` samples must be signal-free (nothing arrives that early);
//! they set the noise level that gates detection. Each detector's arrival
//! differs from the true time of flight by a constant of its own (where in
//! the burst it triggers); calibrate it out with [`calibration_offset`],
//! as `d0` is calibrated (docs/maths.md §1.1).

mod envelope;
mod matched;
mod period;
mod threshold;

pub use envelope::{EnvelopeDetector, EnvelopeStream};
pub use matched::{MatchedFilter, MatchedFilterStream};
pub use period::{PeriodDetector, PeriodStream};
pub use threshold::{ThresholdDetector, ThresholdStream};

use super::burst::Burst;
use crate::error::{Error, Result};
use crate::settings::Settings;

/// A detected arrival.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Detection {
    /// Arrival time, seconds after the first sample (the emission).
    pub time: f64,
    /// Output SNR of the matched correlation at the arrival (linear power
    /// ratio `A² Σs²/σ²`), the quality figure.
    pub snr: f64,
    /// Arrival-time standard deviation implied by `snr`, seconds:
    /// `1/(ω_c·sqrt(snr))`, the Cramér–Rao level for a phase-resolved
    /// estimate. Optimistic for detectors that do not reach it.
    pub time_sigma: f64,
}

impl Detection {
    /// Range standard deviation for speed of sound `speed_of_sound` m/s,
    /// metres.
    #[must_use]
    pub fn range_sigma(&self, speed_of_sound: f64) -> f64 {
        self.time_sigma * speed_of_sound
    }
}

/// One listening window, fed in chunks.
pub trait ArrivalStream {
    /// Feeds the next samples of the window.
    fn push(&mut self, chunk: &[f64]);

    /// Ends the window: the arrival, or why there is none. The stream is then
    /// reset for the next window.
    ///
    /// # Errors
    /// [`Error::NoArrival`], [`Error::Saturated`], [`Error::WindowTooShort`],
    /// [`Error::NonFiniteSample`].
    fn finish(&mut self) -> Result<Detection>;
}

/// Turns a sampled receiver signal into a time of arrival.
pub trait ArrivalDetector {
    /// The detector's streaming state.
    type Stream: ArrivalStream;

    /// Whether this detector's [`Detection::time_sigma`] is a usable
    /// arrival-time standard deviation, so that its square (times c²) may
    /// serve an estimator as the range variance. Only the matched filter's
    /// is: `tof_accuracy` checks it against the Cramér–Rao bound; the other
    /// detectors do not reach that bound, so the figure is optimistic.
    const SIGMA_IS_CALIBRATED: bool = false;

    /// A stream for one window at a time (reusable after `finish`).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad configuration.
    fn stream(&self) -> Result<Self::Stream>;

    /// Detects the arrival in a whole window.
    ///
    /// # Errors
    /// As [`stream`](Self::stream) and [`ArrivalStream::finish`].
    fn detect(&self, samples: &[f64]) -> Result<Detection> {
        let mut stream = self.stream()?;
        stream.push(samples);
        stream.finish()
    }
}

/// Work done with each detector of the crate (see [`each_detector`]).
pub trait DetectorVisitor {
    /// Does the work with `detector`, named `name` (snake case, as the
    /// `usat accuracy toa` table names it).
    fn visit<D: ArrivalDetector>(&mut self, name: &'static str, detector: D);
}

/// Declares the crate's detectors in one list: [`each_detector`] and
/// [`DETECTOR_NAMES`] come from it, so a new detector is one file plus one
/// line here, and every conformance test, bench and accuracy table that
/// walks the list takes it.
macro_rules! detectors {
    ($($name:literal => $detector:ident;)*) => {
        /// Hands `visitor` each of the crate's detectors with `settings`
        /// and its own defaults otherwise, in the list's order.
        pub fn each_detector(settings: DetectorSettings, visitor: &mut impl DetectorVisitor) {
            $(visitor.visit($name, $detector { settings, ..$detector::default() });)*
        }

        /// The detectors' names, in the order [`each_detector`] hands them.
        pub const DETECTOR_NAMES: &[&str] = &[$($name,)*];
    };
}

detectors! {
    "matched_filter" => MatchedFilter;
    "envelope" => EnvelopeDetector;
    "threshold" => ThresholdDetector;
    "period" => PeriodDetector;
}

/// Samples processed per inner block (stack buffer, no allocation).
const BLOCK: usize = 256;

/// Settings shared by all detectors.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DetectorSettings {
    /// The transmitted burst (and sample rate).
    pub burst: Burst,
    /// Leading signal-free samples used to estimate the noise: 16 to
    /// 10,000,000. Default 256.
    pub noise_samples: usize,
    /// A/D full scale, if known: more than 5 % of a template length of
    /// samples at or beyond it is [`Error::Saturated`]. Default `None`.
    pub full_scale: Option<f64>,
}

impl Default for DetectorSettings {
    fn default() -> Self {
        Self {
            burst: Burst::default(),
            noise_samples: 256,
            full_scale: None,
        }
    }
}

impl Settings for DetectorSettings {
    fn validate(&self) -> Result<()> {
        self.burst.validate()?;
        // At most ten million samples (10 s at 1 MHz) of noise before the
        // arrival: counts and sums over them stay far from overflow.
        if !(16..=10_000_000).contains(&self.noise_samples) {
            return Err(Error::InvalidSetting {
                name: "noise_samples",
                value: self.noise_samples as f64,
            });
        }
        if let Some(fs) = self.full_scale
            && (fs.is_nan() || fs <= 0.0)
        {
            return Err(Error::InvalidSetting {
                name: "full_scale",
                value: fs,
            });
        }
        Ok(())
    }
}

impl DetectorSettings {
    fn omega(&self) -> f64 {
        core::f64::consts::TAU * self.burst.carrier_hz
    }
}

/// The largest sample magnitude the detectors take: their energies sum
/// squares of samples (and of correlations over a template), which stay
/// finite, with room for a million-sample window, below it. No converter
/// comes near it; a larger sample is an error at `finish`.
pub const MAX_SAMPLE: f64 = 1e100;

/// Bookkeeping every stream does per sample: index, noise estimate, bad
/// and clipped samples.
#[derive(Debug, Clone)]
struct Intake {
    settings: DetectorSettings,
    index: usize,
    noise_sum_sq: f64,
    first_bad: Option<usize>,
    first_large: Option<(usize, f64)>,
    clipped: usize,
}

impl Intake {
    fn new(settings: DetectorSettings) -> Self {
        Self {
            settings,
            index: 0,
            noise_sum_sq: 0.0,
            first_bad: None,
            first_large: None,
            clipped: 0,
        }
    }

    /// Checks and accounts one sample; returns the value to process (a bad
    /// sample becomes 0 and is reported at `finish`).
    #[inline]
    fn take(&mut self, x: f64) -> f64 {
        let n = self.index;
        self.index += 1;
        if !x.is_finite() {
            self.first_bad.get_or_insert(n);
            return 0.0;
        }
        if x.abs() > MAX_SAMPLE {
            self.first_large.get_or_insert((n, x));
            return 0.0;
        }
        if let Some(fs) = self.settings.full_scale
            && x.abs() >= fs
        {
            self.clipped += 1;
        }
        if n < self.settings.noise_samples {
            self.noise_sum_sq += x * x;
        }
        x
    }

    /// Checks and accounts a block; returns the sanitised samples.
    #[inline]
    fn take_block<'a>(&mut self, raw: &[f64], buffer: &'a mut [f64; BLOCK]) -> &'a [f64] {
        let out = &mut buffer[..raw.len()];
        for (o, &x) in out.iter_mut().zip(raw) {
            *o = self.take(x);
        }
        out
    }

    fn noise_ready(&self) -> bool {
        self.index >= self.settings.noise_samples
    }

    /// Noise standard deviation per sample, from the leading samples.
    fn noise_sigma(&self) -> f64 {
        let n = self.index.min(self.settings.noise_samples).max(1);
        (self.noise_sum_sq / n as f64).sqrt()
    }

    /// Output SNR `envelope²/(σ̂²·Σs²)` of a correlation peak with squared
    /// envelope `peak_sq`, for a template of energy `energy`; infinite when
    /// the leading samples held no noise at all.
    fn output_snr(&self, peak_sq: f64, energy: f64) -> f64 {
        let sigma = self.noise_sigma();
        let noise = sigma * sigma * energy;
        if noise > 0.0 {
            peak_sq / noise
        } else {
            f64::INFINITY
        }
    }

    /// Errors that override any detection, checked at `finish`.
    fn check(&self, required: usize) -> Result<()> {
        if let Some(index) = self.first_bad {
            return Err(Error::NonFiniteSample { index });
        }
        if let Some((index, value)) = self.first_large {
            return Err(Error::SampleTooLarge { index, value });
        }
        if self.index < required {
            return Err(Error::WindowTooShort {
                samples: self.index,
                required,
            });
        }
        let limit = self.settings.burst.template_len() / 20;
        if self.clipped > limit {
            return Err(Error::Saturated {
                clipped: self.clipped,
            });
        }
        Ok(())
    }

    fn reset(&mut self) {
        *self = Self::new(self.settings);
    }
}

/// The detection at `time` seconds with output SNR `snr`, or no arrival
/// when the arithmetic that found it failed (a time that is not finite: an
/// interpolation of 0/0 between vanishing samples, an overflowed envelope).
fn arrival(time: f64, snr: f64, omega: f64) -> Result<Detection> {
    if !time.is_finite() {
        let snr = if snr.is_finite() { snr } else { 0.0 };
        return Err(Error::NoArrival { snr });
    }
    Ok(Detection {
        time,
        snr,
        time_sigma: 1.0 / (omega * snr.max(f64::MIN_POSITIVE).sqrt()),
    })
}

/// The constant offset between `detector`'s arrival time and the true time
/// of flight, seconds: the mean over `trials` windows of a burst of
/// `amplitude` at delay `delay` seconds in noise `noise_sigma`, produced by
/// `synthesize(trial, delay, out)`. Subtract it from detected times, as the
/// range offset `d0` is calibrated at a known distance (docs/maths.md §1.1).
///
/// # Errors
/// The detector's error if any trial has no arrival.
pub fn calibration_offset<D: ArrivalDetector>(
    detector: &D,
    window: &mut [f64],
    delay: f64,
    trials: usize,
    mut synthesize: impl FnMut(usize, &mut [f64]),
) -> Result<f64> {
    let mut stream = detector.stream()?;
    let mut sum = 0.0;
    for trial in 0..trials.max(1) {
        synthesize(trial, window);
        stream.push(window);
        sum += stream.finish()?.time - delay;
    }
    Ok(sum / trials.max(1) as f64)
}
