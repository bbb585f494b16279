//! Arrival detectors: samples in, a time of arrival out (usat-math §1.3–1.4).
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
//! as `d0` is calibrated (usat-math §1.1).

use super::burst::Burst;
use super::correlator::{Correlator, Orientation};
use crate::error::{Error, Result};

/// A detected arrival.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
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

impl Arrival {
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
    fn finish(&mut self) -> Result<Arrival>;
}

/// Turns a sampled receiver signal into a time of arrival.
pub trait ArrivalDetector {
    /// The detector's streaming state.
    type Stream: ArrivalStream;

    /// A stream for one window at a time (reusable after `finish`).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad configuration.
    fn stream(&self) -> Result<Self::Stream>;

    /// Detects the arrival in a whole window.
    ///
    /// # Errors
    /// As [`stream`](Self::stream) and [`ArrivalStream::finish`].
    fn detect(&self, samples: &[f64]) -> Result<Arrival> {
        let mut stream = self.stream()?;
        stream.push(samples);
        stream.finish()
    }
}

/// Samples processed per inner block (stack buffer, no allocation).
const BLOCK: usize = 256;

/// Settings shared by all detectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorSettings {
    /// The transmitted burst (and sample rate).
    pub burst: Burst,
    /// Leading signal-free samples used to estimate the noise. Default 256.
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

impl DetectorSettings {
    fn validate(&self) -> Result<()> {
        self.burst.validate()?;
        if self.noise_samples < 16 {
            return Err(Error::InvalidSetting {
                name: "noise_samples",
                value: self.noise_samples as f64,
            });
        }
        if let Some(fs) = self.full_scale {
            if fs.is_nan() || fs <= 0.0 {
                return Err(Error::InvalidSetting {
                    name: "full_scale",
                    value: fs,
                });
            }
        }
        Ok(())
    }

    fn omega(&self) -> f64 {
        core::f64::consts::TAU * self.burst.carrier_hz
    }
}

/// Bookkeeping every stream does per sample: index, noise estimate, bad
/// and clipped samples.
#[derive(Debug, Clone)]
struct Intake {
    settings: DetectorSettings,
    index: usize,
    noise_sum_sq: f64,
    first_bad: Option<usize>,
    clipped: usize,
}

impl Intake {
    fn new(settings: DetectorSettings) -> Self {
        Self {
            settings,
            index: 0,
            noise_sum_sq: 0.0,
            first_bad: None,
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
        if let Some(fs) = self.settings.full_scale {
            if x.abs() >= fs {
                self.clipped += 1;
            }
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

fn arrival(time: f64, snr: f64, omega: f64) -> Arrival {
    Arrival {
        time,
        snr,
        time_sigma: 1.0 / (omega * snr.max(f64::MIN_POSITIVE).sqrt()),
    }
}

// ---------------------------------------------------------------------------

/// Matched-filter peak (the cross-correlation method, usat-math §1.4): the
/// lag of the correlation envelope's peak, refined by the carrier phase of
/// the analytic correlation there (`arg Z = π/2 + ω(τ/T_s − m)`), which
/// resolves the delay to a small fraction of a sample. The strongest
/// arrival wins, so a weaker later echo is ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchedFilter {
    /// Shared settings.
    pub settings: DetectorSettings,
    /// Minimum output SNR for a detection, dB. Default 13 dB (a false peak
    /// in noise alone stays below it in practice for windows of 10⁵ lags).
    pub min_snr_db: f64,
}

impl Default for MatchedFilter {
    fn default() -> Self {
        Self {
            settings: DetectorSettings::default(),
            min_snr_db: 13.0,
        }
    }
}

/// Half-width, in lags, of the correlation kept around the best peak.
const PEAK_HALF_WIDTH: usize = 4;

/// (squared envelope, Re Z, Im Z) at the 2H+1 lags around a peak.
type PeakWindow = [(f64, f64, f64); 2 * PEAK_HALF_WIDTH + 1];

/// Stream of [`MatchedFilter`].
#[derive(Debug, Clone)]
pub struct MatchedFilterStream {
    detector: MatchedFilter,
    intake: Intake,
    correlator: Correlator,
    energy: f64,
    /// Last 2H+1 outputs: (squared envelope, Re Z, Im Z).
    ring: [(f64, f64, f64); 2 * PEAK_HALF_WIDTH + 1],
    outputs: usize,
    ring_slot: usize,
    best: Option<(usize, PeakWindow)>,
    best_envelope: f64,
}

impl ArrivalDetector for MatchedFilter {
    type Stream = MatchedFilterStream;

    fn stream(&self) -> Result<MatchedFilterStream> {
        self.settings.validate()?;
        if self.min_snr_db.is_nan() {
            return Err(Error::InvalidSetting {
                name: "min_snr_db",
                value: self.min_snr_db,
            });
        }
        Ok(MatchedFilterStream {
            detector: *self,
            intake: Intake::new(self.settings),
            correlator: Correlator::new(&self.settings.burst, Orientation::Correlation),
            energy: Correlator::template_energy(&self.settings.burst),
            ring: [(0.0, 0.0, 0.0); 2 * PEAK_HALF_WIDTH + 1],
            outputs: 0,
            ring_slot: 0,
            best: None,
            best_envelope: 0.0,
        })
    }
}

impl ArrivalStream for MatchedFilterStream {
    fn push(&mut self, chunk: &[f64]) {
        const W: usize = 2 * PEAK_HALF_WIDTH + 1;
        let mut buffer = [0.0; BLOCK];
        let noise_samples = self.detector.settings.noise_samples;
        for block in chunk.chunks(BLOCK) {
            let clean = self.intake.take_block(block, &mut buffer);
            let Self {
                correlator,
                ring,
                ring_slot,
                outputs,
                best,
                best_envelope,
                ..
            } = self;
            correlator.push_block(clean, |out| {
                ring[*ring_slot] = (out.envelope_sq, out.phase_re, out.value);
                *ring_slot = if *ring_slot + 1 == W {
                    0
                } else {
                    *ring_slot + 1
                };
                *outputs += 1;
                // The centre of the ring is a candidate once its neighbours
                // exist and it lies past the noise-estimation samples.
                if *outputs < W || out.index < noise_samples + PEAK_HALF_WIDTH {
                    return;
                }
                // The centre is H slots after the next write position.
                let centre_slot = *ring_slot + PEAK_HALF_WIDTH;
                let centre = ring[if centre_slot >= W {
                    centre_slot - W
                } else {
                    centre_slot
                }];
                if centre.0 > *best_envelope {
                    *best_envelope = centre.0;
                    let centre_lag = *outputs - 1 - PEAK_HALF_WIDTH;
                    let mut window = [(0.0, 0.0, 0.0); W];
                    for (i, slot) in window.iter_mut().enumerate() {
                        *slot = ring[(centre_lag - PEAK_HALF_WIDTH + i) % W];
                    }
                    *best = Some((centre_lag, window));
                }
            });
        }
    }

    fn finish(&mut self) -> Result<Arrival> {
        let required = self
            .intake
            .settings
            .noise_samples
            .max(self.correlator_len())
            + 2 * PEAK_HALF_WIDTH
            + 1;
        let result = self.intake.check(required).and_then(|()| self.estimate());
        self.intake.reset();
        self.correlator.reset();
        self.outputs = 0;
        self.ring_slot = 0;
        self.best = None;
        self.best_envelope = 0.0;
        result
    }
}

impl MatchedFilterStream {
    fn correlator_len(&self) -> usize {
        self.correlator.len()
    }

    fn estimate(&self) -> Result<Arrival> {
        let snr = self.intake.output_snr(self.best_envelope, self.energy);
        let Some((lag, window)) = self.best else {
            return Err(Error::NoArrival { snr: 0.0 });
        };
        // A NaN SNR (no noise estimate) is no detection either.
        if snr.is_nan() || snr < 10f64.powf(self.detector.min_snr_db / 10.0) {
            return Err(Error::NoArrival { snr });
        }
        let settings = &self.detector.settings;
        let ts = settings.burst.sample_interval();
        let omega_per_sample = settings.omega() * ts;
        // Envelope peak to a fraction of a lag (parabola through three lags).
        let (e0, e1, e2) = (
            window[PEAK_HALF_WIDTH - 1].0.sqrt(),
            window[PEAK_HALF_WIDTH].0.sqrt(),
            window[PEAK_HALF_WIDTH + 1].0.sqrt(),
        );
        let curvature = e0 - 2.0 * e1 + e2;
        let envelope_offset = if curvature < 0.0 {
            (0.5 * (e0 - e2) / curvature).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let envelope_lag = lag as f64 + envelope_offset;
        // Carrier phase at the peak lag: τ/T_s = m + (arg Z − π/2)/ω, taking
        // the carrier cycle nearest the envelope peak.
        let (_, re, im) = window[PEAK_HALF_WIDTH];
        let phase = crate::geometry::wrap_angle(im.atan2(re) - core::f64::consts::FRAC_PI_2);
        let mut delay = lag as f64 + phase / omega_per_sample;
        let period = core::f64::consts::TAU / omega_per_sample;
        delay += ((envelope_lag - delay) / period).round() * period;
        Ok(arrival(delay * ts, snr, settings.omega()))
    }
}

// ---------------------------------------------------------------------------

/// Envelope detector (usat-math §1.4): the time the matched-correlation
/// envelope first reaches `fraction` of its peak, interpolated between
/// lags. Amplitude-independent, but blind to the carrier phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeDetector {
    /// Shared settings.
    pub settings: DetectorSettings,
    /// Fraction of the peak that marks the arrival. Default 0.5.
    pub fraction: f64,
    /// Minimum output SNR for a detection, dB. Default 13 dB.
    pub min_snr_db: f64,
}

impl Default for EnvelopeDetector {
    fn default() -> Self {
        Self {
            settings: DetectorSettings::default(),
            fraction: 0.5,
            min_snr_db: 13.0,
        }
    }
}

/// Stream of [`EnvelopeDetector`].
#[derive(Debug, Clone)]
pub struct EnvelopeStream {
    detector: EnvelopeDetector,
    intake: Intake,
    correlator: Correlator,
    energy: f64,
    /// The last `2N + BLOCK` squared envelope values, by lag modulo the length.
    ring: Vec<f64>,
    /// Envelope around the best peak, copied once the peak has stood for N
    /// lags (or at `finish`).
    settled: Vec<f64>,
    settled_peak_lag: usize,
    settled_base: i64,
    ring_slot: usize,
    outputs: usize,
    peak: f64,
    peak_lag: usize,
    pending: bool,
}

impl ArrivalDetector for EnvelopeDetector {
    type Stream = EnvelopeStream;

    fn stream(&self) -> Result<EnvelopeStream> {
        self.settings.validate()?;
        if !(self.fraction > 0.0 && self.fraction < 1.0) {
            return Err(Error::InvalidSetting {
                name: "fraction",
                value: self.fraction,
            });
        }
        if self.min_snr_db.is_nan() {
            return Err(Error::InvalidSetting {
                name: "min_snr_db",
                value: self.min_snr_db,
            });
        }
        let n = self.settings.burst.template_len();
        Ok(EnvelopeStream {
            detector: *self,
            intake: Intake::new(self.settings),
            correlator: Correlator::new(&self.settings.burst, Orientation::Correlation),
            energy: Correlator::template_energy(&self.settings.burst),
            ring: vec![0.0; 2 * n + BLOCK],
            settled: vec![0.0; 2 * n],
            settled_peak_lag: 0,
            settled_base: 0,
            ring_slot: 0,
            outputs: 0,
            peak: 0.0,
            peak_lag: 0,
            pending: false,
        })
    }
}

impl EnvelopeStream {
    /// Copies the envelope around the current peak, lags
    /// `peak − N + 1 ..= peak + N`, in time order (zero where not yet seen or
    /// before the first lag). The ring holds `2N + BLOCK` lags, so the whole
    /// span is still there at the end of the block in which it completes.
    fn settle(&mut self) {
        let len = self.ring.len();
        let n = self.correlator.len();
        let newest = self.outputs as i64 - 1;
        let base = self.peak_lag as i64 + 1 - n as i64;
        for (k, slot) in self.settled.iter_mut().enumerate() {
            let lag = base + k as i64;
            let kept = lag >= 0 && lag <= newest && lag > newest - len as i64;
            *slot = if kept {
                self.ring[lag as usize % len]
            } else {
                0.0
            };
        }
        self.settled_peak_lag = self.peak_lag;
        self.settled_base = base;
        self.pending = newest < self.peak_lag as i64 + n as i64;
    }
}

impl ArrivalStream for EnvelopeStream {
    fn push(&mut self, chunk: &[f64]) {
        let n = self.correlator.len();
        let len = self.ring.len();
        let noise_samples = self.detector.settings.noise_samples;
        let mut buffer = [0.0; BLOCK];
        for block in chunk.chunks(BLOCK) {
            let clean = self.intake.take_block(block, &mut buffer);
            let Self {
                correlator,
                ring,
                ring_slot,
                outputs,
                peak,
                peak_lag,
                pending,
                ..
            } = self;
            let mut settle_now = false;
            correlator.push_block(clean, |out| {
                let lag = out.index;
                ring[*ring_slot] = out.envelope_sq;
                *ring_slot = if *ring_slot + 1 == len {
                    0
                } else {
                    *ring_slot + 1
                };
                *outputs = lag + 1;
                if lag >= noise_samples && out.envelope_sq > *peak {
                    *peak = out.envelope_sq;
                    *peak_lag = lag;
                    *pending = true;
                }
                if *pending && lag == *peak_lag + n {
                    settle_now = true;
                }
            });
            // A peak that has stood for N lags is copied out before the ring
            // overwrites its rise.
            if settle_now && self.pending {
                self.settle();
            }
        }
    }

    fn finish(&mut self) -> Result<Arrival> {
        let required = self
            .intake
            .settings
            .noise_samples
            .max(self.correlator.len())
            + 1;
        if self.pending && self.outputs > 0 {
            self.settle();
        }
        let result = self.intake.check(required).and_then(|()| self.estimate());
        self.intake.reset();
        self.correlator.reset();
        self.ring.iter_mut().for_each(|v| *v = 0.0);
        self.outputs = 0;
        self.peak = 0.0;
        self.peak_lag = 0;
        self.pending = false;
        self.settled_base = 0;
        self.ring_slot = 0;
        result
    }
}

impl EnvelopeStream {
    fn estimate(&self) -> Result<Arrival> {
        let snr = self.intake.output_snr(self.peak, self.energy);
        if self.peak <= 0.0 || snr.is_nan() || snr < 10f64.powf(self.detector.min_snr_db / 10.0) {
            return Err(Error::NoArrival {
                snr: if snr.is_finite() { snr } else { 0.0 },
            });
        }
        // settled[k] is lag base + k.
        let base = self.settled_base;
        // Squared envelopes are compared with the squared level.
        let level_sq = self.detector.fraction.powi(2) * self.peak;
        let peak_k = (self.settled_peak_lag as i64 - base) as usize;
        let mut k = peak_k;
        while k > 0 && self.settled[k - 1] >= level_sq {
            k -= 1;
        }
        if k == 0 {
            // The rise began before the kept history (or before the window).
            return Err(Error::NoArrival { snr });
        }
        let (below, above) = (self.settled[k - 1].sqrt(), self.settled[k].sqrt());
        let level = self.detector.fraction * self.peak.sqrt();
        let fraction = (level - below) / (above - below);
        let lag = base as f64 + (k - 1) as f64 + fraction;
        let settings = &self.detector.settings;
        Ok(arrival(
            lag * settings.burst.sample_interval(),
            snr,
            settings.omega(),
        ))
    }
}

// ---------------------------------------------------------------------------

/// Threshold detector (usat-math §1.4): the first raw sample whose magnitude
/// reaches `threshold_sigmas` noise standard deviations, interpolated
/// linearly to the crossing. Cheapest, but its trigger slips by whole
/// carrier periods as attenuation changes the amplitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThresholdDetector {
    /// Shared settings.
    pub settings: DetectorSettings,
    /// Threshold in noise standard deviations. Default 6 (one false trigger
    /// in ~10⁹ noise samples).
    pub threshold_sigmas: f64,
}

impl Default for ThresholdDetector {
    fn default() -> Self {
        Self {
            settings: DetectorSettings::default(),
            threshold_sigmas: 6.0,
        }
    }
}

/// Stream of [`ThresholdDetector`].
#[derive(Debug, Clone)]
pub struct ThresholdStream {
    detector: ThresholdDetector,
    intake: Intake,
    threshold: f64,
    previous: f64,
    crossing: Option<f64>,
    /// Largest magnitude within a burst length after the crossing.
    peak: f64,
    peak_until: usize,
}

impl ArrivalDetector for ThresholdDetector {
    type Stream = ThresholdStream;

    fn stream(&self) -> Result<ThresholdStream> {
        self.settings.validate()?;
        if !(self.threshold_sigmas.is_finite() && self.threshold_sigmas > 0.0) {
            return Err(Error::InvalidSetting {
                name: "threshold_sigmas",
                value: self.threshold_sigmas,
            });
        }
        Ok(ThresholdStream {
            detector: *self,
            intake: Intake::new(self.settings),
            threshold: f64::INFINITY,
            previous: 0.0,
            crossing: None,
            peak: 0.0,
            peak_until: 0,
        })
    }
}

impl ArrivalStream for ThresholdStream {
    fn push(&mut self, chunk: &[f64]) {
        let n_noise = self.detector.settings.noise_samples;
        for &raw in chunk {
            let n = self.intake.index;
            let x = self.intake.take(raw);
            let magnitude = x.abs();
            if n + 1 == n_noise {
                // The noise estimate is complete: arm the trigger.
                let sigma = self.intake.noise_sigma();
                self.threshold = (self.detector.threshold_sigmas * sigma).max(f64::MIN_POSITIVE);
            }
            if n >= n_noise {
                match self.crossing {
                    None if magnitude >= self.threshold => {
                        let fraction =
                            (self.threshold - self.previous) / (magnitude - self.previous);
                        self.crossing = Some(n as f64 - 1.0 + fraction.clamp(0.0, 1.0));
                        self.peak = magnitude;
                        self.peak_until = n + self.detector.settings.burst.template_len();
                    }
                    Some(_) if n <= self.peak_until => self.peak = self.peak.max(magnitude),
                    _ => {}
                }
            }
            self.previous = magnitude;
        }
    }

    fn finish(&mut self) -> Result<Arrival> {
        let s = &self.detector.settings;
        let result = self.intake.check(s.noise_samples + 1).and_then(|()| {
            let crossing = self.crossing.ok_or(Error::NoArrival { snr: 0.0 })?;
            // Output-SNR equivalent from the peak amplitude after the trigger:
            // a matched correlation would peak at amplitude × Σs².
            let energy = Correlator::template_energy(&s.burst);
            let snr = self.intake.output_snr((self.peak * energy).powi(2), energy);
            Ok(arrival(
                crossing * s.burst.sample_interval(),
                snr,
                s.omega(),
            ))
        });
        self.intake.reset();
        self.threshold = f64::INFINITY;
        self.previous = 0.0;
        self.crossing = None;
        self.peak = 0.0;
        result
    }
}

// ---------------------------------------------------------------------------

/// The paper's period-detecting method (usat-math §1.3, eqs. 2–3): convolve
/// with the transmitted burst (eq. 2), take the upward zero crossings of the
/// result, and declare the arrival at the start of the first run of `n`
/// consecutive periods each within `epsilon` of the carrier period (eq. 3,
/// with the absolute value of erratum E1). Only crossings where the
/// convolution envelope stands `gate_sigmas` above its noise count: matched
/// filtering makes noise itself narrowband at the carrier, so without the
/// gate noise would pass the period test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodDetector {
    /// Shared settings.
    pub settings: DetectorSettings,
    /// Period tolerance ε as a fraction of the carrier period. Default 0.05
    /// (covers 1 m/s Doppler, 0.3 %, with room for jitter).
    pub epsilon: f64,
    /// Consecutive matching periods `n`. Default 4.
    pub periods: usize,
    /// Envelope gate, in output noise standard deviations. Default 5.
    pub gate_sigmas: f64,
}

impl Default for PeriodDetector {
    fn default() -> Self {
        Self {
            settings: DetectorSettings::default(),
            epsilon: 0.05,
            periods: 4,
            gate_sigmas: 5.0,
        }
    }
}

/// Most consecutive periods a [`PeriodDetector`] may require.
const MAX_PERIODS: usize = 32;

/// Stream of [`PeriodDetector`].
#[derive(Debug, Clone)]
pub struct PeriodStream {
    detector: PeriodDetector,
    intake: Intake,
    correlator: Correlator,
    energy: f64,
    gate: f64,
    previous: Option<(usize, f64)>,
    /// Crossing times of the current run, samples.
    run: [f64; MAX_PERIODS + 1],
    run_len: usize,
    arrival: Option<f64>,
    peak: f64,
    peak_until: usize,
}

impl ArrivalDetector for PeriodDetector {
    type Stream = PeriodStream;

    fn stream(&self) -> Result<PeriodStream> {
        self.settings.validate()?;
        if !(self.epsilon > 0.0 && self.epsilon < 0.5) {
            return Err(Error::InvalidSetting {
                name: "epsilon",
                value: self.epsilon,
            });
        }
        if self.periods == 0 || self.periods > MAX_PERIODS {
            return Err(Error::InvalidSetting {
                name: "periods",
                value: self.periods as f64,
            });
        }
        if !(self.gate_sigmas.is_finite() && self.gate_sigmas >= 0.0) {
            return Err(Error::InvalidSetting {
                name: "gate_sigmas",
                value: self.gate_sigmas,
            });
        }
        Ok(PeriodStream {
            detector: *self,
            intake: Intake::new(self.settings),
            correlator: Correlator::new(&self.settings.burst, Orientation::Convolution),
            energy: Correlator::template_energy(&self.settings.burst),
            gate: f64::INFINITY,
            previous: None,
            run: [0.0; MAX_PERIODS + 1],
            run_len: 0,
            arrival: None,
            peak: 0.0,
            peak_until: 0,
        })
    }
}

impl ArrivalStream for PeriodStream {
    fn push(&mut self, chunk: &[f64]) {
        let d = self.detector;
        let period = d.settings.burst.sample_rate_hz / d.settings.burst.carrier_hz;
        let tolerance = d.epsilon * period;
        let template_len = d.settings.burst.template_len();
        let mut buffer = [0.0; BLOCK];
        for block in chunk.chunks(BLOCK) {
            let clean = self.intake.take_block(block, &mut buffer);
            if self.gate.is_infinite() && self.intake.noise_ready() {
                let sigma = self.intake.noise_sigma() * self.energy.sqrt();
                // Compared with squared envelopes.
                self.gate = (d.gate_sigmas * sigma).powi(2).max(f64::MIN_POSITIVE);
            }
            let Self {
                correlator,
                gate,
                previous,
                run,
                run_len,
                arrival,
                peak,
                peak_until,
                ..
            } = self;
            let gate = *gate;
            correlator.push_block(clean, |out| {
                if arrival.is_some() {
                    if out.index <= *peak_until {
                        *peak = peak.max(out.envelope_sq);
                    }
                    return;
                }
                if out.index < d.settings.noise_samples {
                    *previous = Some((out.index, out.value));
                    return;
                }
                if let Some((k, c_prev)) = *previous {
                    // Upward zero crossing between k and k + 1 (usat-math §1.3).
                    if c_prev < 0.0
                        && out.value >= 0.0
                        && out.envelope_sq >= gate
                        && k + 1 == out.index
                    {
                        let time = k as f64 + c_prev / (c_prev - out.value);
                        let matches = *run_len > 0
                            && ((time - run[*run_len - 1]) - period).abs() <= tolerance;
                        if !matches {
                            *run_len = 0;
                        }
                        run[*run_len] = time;
                        *run_len += 1;
                        if *run_len > d.periods {
                            // t_R = τ_{m0−1}: the crossing that opens the run.
                            *arrival = Some(run[0]);
                            *peak = out.envelope_sq;
                            *peak_until = out.index + template_len;
                        }
                    } else if out.envelope_sq < gate {
                        *run_len = 0;
                    }
                }
                *previous = Some((out.index, out.value));
            });
        }
    }

    fn finish(&mut self) -> Result<Arrival> {
        let s = &self.detector.settings;
        let required = s.noise_samples.max(s.burst.template_len()) + 1;
        let result = self.intake.check(required).and_then(|()| {
            let snr = self.intake.output_snr(self.peak, self.energy);
            let time = self.arrival.ok_or(Error::NoArrival { snr: 0.0 })?;
            Ok(arrival(time * s.burst.sample_interval(), snr, s.omega()))
        });
        self.intake.reset();
        self.correlator.reset();
        self.gate = f64::INFINITY;
        self.previous = None;
        self.run_len = 0;
        self.arrival = None;
        self.peak = 0.0;
        result
    }
}

// ---------------------------------------------------------------------------

/// The constant offset between `detector`'s arrival time and the true time
/// of flight, seconds: the mean over `trials` windows of a burst of
/// `amplitude` at delay `delay` seconds in noise `noise_sigma`, produced by
/// `synthesize(trial, delay, out)`. Subtract it from detected times, as the
/// range offset `d0` is calibrated at a known distance (usat-math §1.1).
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
