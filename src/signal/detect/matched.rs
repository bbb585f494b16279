//! The matched-filter peak detector.

use super::{ArrivalDetector, ArrivalStream, BLOCK, Detection, DetectorSettings, Intake, arrival};
use crate::error::{Error, Result};
use crate::settings::Settings;
use crate::signal::correlator::{Correlator, Orientation};

/// Matched-filter peak (the cross-correlation method, docs/maths.md §1.4): the
/// lag of the correlation envelope's peak, refined by the carrier phase of
/// the analytic correlation there (`arg Z = π/2 + ω(τ/T_s − m)`), which
/// resolves the delay to a small fraction of a sample. The strongest
/// arrival wins, so a weaker later echo is ignored.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    // Validated against the Cramér–Rao bound (`tof_accuracy`).
    const SIGMA_IS_CALIBRATED: bool = true;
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

    fn finish(&mut self) -> Result<Detection> {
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

    fn estimate(&self) -> Result<Detection> {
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
        arrival(delay * ts, snr, settings.omega())
    }
}
