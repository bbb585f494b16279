//! The raw-sample threshold detector.

use super::{ArrivalDetector, ArrivalStream, Detection, DetectorSettings, Intake, arrival};
use crate::error::{Error, Result};
use crate::settings::Settings;
use crate::signal::correlator::Correlator;

/// Threshold detector (docs/maths.md §1.4): the first raw sample whose magnitude
/// reaches `threshold_sigmas` noise standard deviations, interpolated
/// linearly to the crossing. Cheapest, but its trigger slips by whole
/// carrier periods as attenuation changes the amplitude.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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

    fn finish(&mut self) -> Result<Detection> {
        let s = &self.detector.settings;
        let result = self.intake.check(s.noise_samples + 1).and_then(|()| {
            let crossing = self.crossing.ok_or(Error::NoArrival { snr: 0.0 })?;
            // Output-SNR equivalent from the peak amplitude after the trigger:
            // a matched correlation would peak at amplitude × Σs².
            let energy = Correlator::template_energy(&s.burst);
            let snr = self.intake.output_snr((self.peak * energy).powi(2), energy);
            arrival(crossing * s.burst.sample_interval(), snr, s.omega())
        });
        self.intake.reset();
        self.threshold = f64::INFINITY;
        self.previous = 0.0;
        self.crossing = None;
        self.peak = 0.0;
        result
    }
}
