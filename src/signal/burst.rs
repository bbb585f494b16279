//! The transmitted ultrasonic burst.

use crate::error::{Error, Result};
use crate::settings::Settings;

/// Envelope of the transmitted burst.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum BurstWindow {
    /// Constant amplitude (an ideally driven transducer).
    Rectangular,
    /// Raised cosine `½(1 − cos(2πt/T))`: the smooth rise and decay of a
    /// resonant 40 kHz transducer driven for a few cycles.
    #[default]
    Hann,
}

/// A windowed sinusoidal burst `w(t/T)·sin(2π f_c t)`, `0 ≤ t < T`,
/// `T = cycles / f_c`, and the sample rate it is observed at.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Burst {
    /// Carrier frequency, Hz. Default 40 kHz, the usual air transducer
    /// (docs/maths.md §1.3).
    pub carrier_hz: f64,
    /// Number of carrier cycles. Default 10 (0.25 ms).
    pub cycles: u32,
    /// Envelope. Default Hann.
    pub window: BurstWindow,
    /// A/D sample rate, Hz. Default 1 MHz.
    pub sample_rate_hz: f64,
}

impl Default for Burst {
    fn default() -> Self {
        Self {
            carrier_hz: 40e3,
            cycles: 10,
            window: BurstWindow::Hann,
            sample_rate_hz: 1e6,
        }
    }
}

impl Settings for Burst {
    fn validate(&self) -> Result<()> {
        if !(self.carrier_hz.is_finite() && self.carrier_hz > 0.0) {
            return Err(Error::InvalidSetting {
                name: "carrier_hz",
                value: self.carrier_hz,
            });
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz >= 4.0 * self.carrier_hz) {
            return Err(Error::InvalidSetting {
                name: "sample_rate_hz",
                value: self.sample_rate_hz,
            });
        }
        if self.cycles == 0 || self.template_len() > 1 << 16 {
            return Err(Error::InvalidSetting {
                name: "cycles",
                value: f64::from(self.cycles),
            });
        }
        Ok(())
    }
}

impl Burst {
    /// Burst duration `T`, seconds.
    #[must_use]
    pub fn duration(&self) -> f64 {
        f64::from(self.cycles) / self.carrier_hz
    }

    /// Carrier period `T_T = 1/f_c`, seconds.
    #[must_use]
    pub fn period(&self) -> f64 {
        1.0 / self.carrier_hz
    }

    /// Sample interval, seconds.
    #[must_use]
    pub fn sample_interval(&self) -> f64 {
        1.0 / self.sample_rate_hz
    }

    /// Number of template samples `N_T` (the burst duration in samples).
    #[must_use]
    pub fn template_len(&self) -> usize {
        (self.duration() * self.sample_rate_hz).round().max(1.0) as usize
    }

    /// Window weight at sample `j` of the template (periodic form, so that
    /// the sliding correlator's recursion closes exactly).
    #[must_use]
    pub fn window_weight(&self, j: usize) -> f64 {
        match self.window {
            BurstWindow::Rectangular => 1.0,
            BurstWindow::Hann => {
                let n = self.template_len() as f64;
                0.5 - 0.5 * (core::f64::consts::TAU * j as f64 / n).cos()
            }
        }
    }

    /// The unit-amplitude burst at time `t` seconds after its start (zero
    /// outside the burst).
    #[must_use]
    pub fn value_at(&self, t: f64) -> f64 {
        let duration = self.duration();
        if !(0.0..duration).contains(&t) {
            return 0.0;
        }
        let envelope = match self.window {
            BurstWindow::Rectangular => 1.0,
            BurstWindow::Hann => 0.5 - 0.5 * (core::f64::consts::TAU * t / duration).cos(),
        };
        envelope * (core::f64::consts::TAU * self.carrier_hz * t).sin()
    }

    /// Time derivative of [`value_at`](Self::value_at), 1/s.
    #[must_use]
    pub fn derivative_at(&self, t: f64) -> f64 {
        let duration = self.duration();
        if !(0.0..duration).contains(&t) {
            return 0.0;
        }
        let omega = core::f64::consts::TAU * self.carrier_hz;
        let (s, c) = (omega * t).sin_cos();
        match self.window {
            BurstWindow::Rectangular => omega * c,
            BurstWindow::Hann => {
                let phase = core::f64::consts::TAU * t / duration;
                let envelope = 0.5 - 0.5 * phase.cos();
                let slope = 0.5 * phase.sin() * core::f64::consts::TAU / duration;
                slope * s + envelope * omega * c
            }
        }
    }

    /// Mean power of the unit-amplitude burst over its duration (the signal
    /// power in the SNR definition of `sim::Channel`).
    #[must_use]
    pub fn mean_power(&self) -> f64 {
        match self.window {
            BurstWindow::Rectangular => 0.5,
            // mean of w² sin²: ⟨w²⟩/2 with ⟨(½ − ½cos)²⟩ = 3/8.
            BurstWindow::Hann => 3.0 / 16.0,
        }
    }

    /// Cramér–Rao bound on the arrival-time standard deviation, seconds, for
    /// this burst at peak amplitude `amplitude` in white Gaussian noise of
    /// standard deviation `noise_sigma` per sample:
    /// `σ_τ ≥ σ / sqrt(Σ_k (A·ṡ(kT_s − τ))²)`, evaluated at `delay`.
    #[must_use]
    pub fn arrival_time_crlb(&self, amplitude: f64, noise_sigma: f64, delay: f64) -> f64 {
        let ts = self.sample_interval();
        let first = (delay / ts).floor() as i64 - 1;
        let last = ((delay + self.duration()) / ts).ceil() as i64 + 1;
        let information: f64 = (first..=last)
            .map(|k| (amplitude * self.derivative_at(k as f64 * ts - delay)).powi(2))
            .sum();
        noise_sigma / information.sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn derivative_matches_finite_differences() {
        for window in [BurstWindow::Rectangular, BurstWindow::Hann] {
            let burst = Burst {
                window,
                ..Burst::default()
            };
            for t in [1e-6, 3.3e-5, 1.2e-4, 2.4e-4] {
                let h = 1e-9;
                let numeric = (burst.value_at(t + h) - burst.value_at(t - h)) / (2.0 * h);
                assert_relative_eq!(burst.derivative_at(t), numeric, epsilon = 1e-3 * 2.5e5);
            }
        }
    }

    #[test]
    fn mean_power_matches_samples() {
        for window in [BurstWindow::Rectangular, BurstWindow::Hann] {
            let burst = Burst {
                window,
                ..Burst::default()
            };
            let n = 100_000;
            let mean: f64 = (0..n)
                .map(|k| {
                    burst
                        .value_at(burst.duration() * k as f64 / n as f64)
                        .powi(2)
                })
                .sum::<f64>()
                / n as f64;
            assert_relative_eq!(mean, burst.mean_power(), epsilon = 1e-4);
        }
    }

    #[test]
    fn bad_settings_are_rejected() {
        assert!(
            Burst {
                cycles: 0,
                ..Burst::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            Burst {
                sample_rate_hz: 100e3,
                ..Burst::default()
            }
            .validate()
            .is_err()
        );
        assert!(
            Burst {
                carrier_hz: f64::NAN,
                ..Burst::default()
            }
            .validate()
            .is_err()
        );
        assert_eq!(Burst::default().template_len(), 250);
    }
}
