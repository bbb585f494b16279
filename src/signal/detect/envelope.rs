//! The envelope-fraction detector.

use super::{ArrivalDetector, ArrivalStream, BLOCK, Detection, DetectorSettings, Intake, arrival};
use crate::error::{Error, Result};
use crate::settings::Settings;
use crate::signal::correlator::{Correlator, Orientation};

/// Envelope detector (docs/maths.md §1.4): the time the matched-correlation
/// envelope first reaches `fraction` of its peak, interpolated between
/// lags. Amplitude-independent, but blind to the carrier phase.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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

    fn finish(&mut self) -> Result<Detection> {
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
    fn estimate(&self) -> Result<Detection> {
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
        arrival(
            lag * settings.burst.sample_interval(),
            snr,
            settings.omega(),
        )
    }
}
