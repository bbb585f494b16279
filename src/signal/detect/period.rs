//! The paper's carrier-period detector.

use super::{ArrivalDetector, ArrivalStream, BLOCK, Detection, DetectorSettings, Intake, arrival};
use crate::error::{Error, Result};
use crate::settings::Settings;
use crate::signal::correlator::{Correlator, Orientation};

/// The paper's period-detecting method (docs/maths.md §1.3, eqs. 2–3): convolve
/// with the transmitted burst (eq. 2), take the upward zero crossings of the
/// result, and declare the arrival at the start of the first run of `n`
/// consecutive periods each within `epsilon` of the carrier period (eq. 3,
/// with the absolute value of erratum E1). Only crossings where the
/// convolution envelope stands `gate_sigmas` above its noise count: matched
/// filtering makes noise itself narrowband at the carrier, so without the
/// gate noise would pass the period test.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
                    // Upward zero crossing between k and k + 1 (docs/maths.md §1.3).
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

    fn finish(&mut self) -> Result<Detection> {
        let s = &self.detector.settings;
        let required = s.noise_samples.max(s.burst.template_len()) + 1;
        let result = self.intake.check(required).and_then(|()| {
            let snr = self.intake.output_snr(self.peak, self.energy);
            let time = self.arrival.ok_or(Error::NoArrival { snr: 0.0 })?;
            arrival(time * s.burst.sample_interval(), snr, s.omega())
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
