//! The received signal: the burst after its flight through the air, plus
//! noise and the A/D converter.

use crate::settings::Settings;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};
use crate::signal::Burst;

/// A second, weaker, later copy of the burst (a floor or wall reflection).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Echo {
    /// Delay after the direct arrival, seconds.
    pub extra_delay: f64,
    /// Amplitude relative to the direct arrival, dB (negative: weaker).
    pub relative_gain_db: f64,
}

/// The A/D converter: bipolar, `bits` of resolution over ±`full_scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Adc {
    /// Resolution, bits. Default 12 (common in microcontroller ADCs).
    pub bits: u32,
    /// Full scale, A/D units; inputs beyond it clip. Default 1.
    pub full_scale: f64,
}

impl Default for Adc {
    fn default() -> Self {
        Self {
            bits: 12,
            full_scale: 1.0,
        }
    }
}

/// How the transmitted burst reaches the A/D samples.
///
/// Amplitude at range `d`: `A₁/d · 10^(−a·d/20)` (spherical spreading and air
/// absorption `a` dB/m); delay and Doppler compression `1 + v_r/c` from the
/// flight; additive white Gaussian noise; an optional echo; quantisation and
/// clipping by the A/D.
///
/// SNR, where quoted, is `10·log₁₀(A²·P/σ²)` with `P` the burst's mean power
/// at unit amplitude ([`Burst::mean_power`]): burst power over noise power.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Channel {
    /// The transmitted burst and the sample rate.
    pub burst: Burst,
    /// Peak amplitude 1 m from the transmitter, A/D units. Default 0.5 (a
    /// receiver gain set so the nearest transmitter stays below full scale).
    pub amplitude_at_1m: f64,
    /// Air absorption at the carrier, dB/m. Default 1.3 dB/m: ISO 9613-1 at
    /// 40 kHz, 20 °C, 50 % relative humidity.
    pub absorption_db_per_m: f64,
    /// Noise standard deviation per sample, A/D units. Default 0.002 (about
    /// 20 dB SNR at 5 m with the defaults above).
    pub noise_sigma: f64,
    /// Optional reflection.
    pub echo: Option<Echo>,
    /// A/D converter; `None` keeps samples unquantised.
    pub adc: Option<Adc>,
    /// Speed of sound, m/s, for the Doppler factor. Default 343.21.
    pub speed_of_sound: f64,
}

impl Default for Channel {
    fn default() -> Self {
        Self {
            burst: Burst::default(),
            amplitude_at_1m: 0.5,
            absorption_db_per_m: 1.3,
            noise_sigma: 0.002,
            echo: None,
            adc: Some(Adc::default()),
            speed_of_sound: 343.21,
        }
    }
}

impl Settings for Channel {
    fn validate(&self) -> Result<()> {
        self.burst.validate()?;
        for (name, value, ok) in [
            (
                "amplitude_at_1m",
                self.amplitude_at_1m,
                self.amplitude_at_1m > 0.0,
            ),
            (
                "absorption_db_per_m",
                self.absorption_db_per_m,
                self.absorption_db_per_m >= 0.0,
            ),
            ("noise_sigma", self.noise_sigma, self.noise_sigma >= 0.0),
            (
                "speed_of_sound",
                self.speed_of_sound,
                self.speed_of_sound > 0.0,
            ),
        ] {
            if !(ok && value.is_finite()) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        if let Some(echo) = self.echo {
            if !(echo.extra_delay.is_finite() && echo.extra_delay >= 0.0) {
                return Err(Error::InvalidSetting {
                    name: "echo.extra_delay",
                    value: echo.extra_delay,
                });
            }
            if !echo.relative_gain_db.is_finite() {
                return Err(Error::InvalidSetting {
                    name: "echo.relative_gain_db",
                    value: echo.relative_gain_db,
                });
            }
        }
        if let Some(adc) = self.adc
            && !((1..=24).contains(&adc.bits) && adc.full_scale.is_finite() && adc.full_scale > 0.0)
        {
            return Err(Error::InvalidSetting {
                name: "adc",
                value: f64::from(adc.bits),
            });
        }
        Ok(())
    }
}

impl Channel {
    /// Peak amplitude of the direct arrival at `range` metres.
    #[must_use]
    pub fn amplitude_at(&self, range: f64) -> f64 {
        self.amplitude_at_1m / range.max(1e-3)
            * 10f64.powf(-self.absorption_db_per_m * range / 20.0)
    }

    /// SNR in dB of the direct arrival at `range` metres.
    #[must_use]
    pub fn snr_db_at(&self, range: f64) -> f64 {
        let a = self.amplitude_at(range);
        10.0 * (a * a * self.burst.mean_power() / (self.noise_sigma * self.noise_sigma)).log10()
    }

    /// Noise standard deviation that gives `snr_db` for peak amplitude
    /// `amplitude`.
    #[must_use]
    pub fn noise_sigma_for(&self, amplitude: f64, snr_db: f64) -> f64 {
        amplitude * (self.burst.mean_power() / 10f64.powf(snr_db / 10.0)).sqrt()
    }

    /// Fills `window` (sample `n` at `n·T_s` after emission) with the signal
    /// of a burst arriving after `delay` seconds from `range` metres, the
    /// receiver closing on the transmitter at `radial_speed` m/s.
    pub fn synthesize(
        &self,
        delay: f64,
        range: f64,
        radial_speed: f64,
        rng: &mut impl Rng,
        window: &mut [f64],
    ) {
        self.synthesize_amplitude(delay, self.amplitude_at(range), radial_speed, rng, window);
    }

    /// As [`synthesize`](Self::synthesize) with the direct arrival's peak
    /// amplitude given instead of derived from the range.
    pub fn synthesize_amplitude(
        &self,
        delay: f64,
        amplitude: f64,
        radial_speed: f64,
        rng: &mut impl Rng,
        window: &mut [f64],
    ) {
        for sample in window.iter_mut() {
            let z: f64 = StandardNormal.sample(rng);
            *sample = self.noise_sigma * z;
        }
        // Doppler: the receiver closing at v_r sees time compressed by 1 + v_r/c.
        let compression = 1.0 + radial_speed / self.speed_of_sound;
        self.add_burst(delay, amplitude, compression, window);
        if let Some(echo) = self.echo {
            let gain = 10f64.powf(echo.relative_gain_db / 20.0);
            self.add_burst(
                delay + echo.extra_delay,
                amplitude * gain,
                compression,
                window,
            );
        }
        if let Some(adc) = self.adc {
            let step = 2.0 * adc.full_scale / f64::from(1u32 << adc.bits);
            for sample in window.iter_mut() {
                *sample = ((*sample / step).round() * step).clamp(-adc.full_scale, adc.full_scale);
            }
        }
    }

    /// Adds `amplitude·b(γ(t − delay))` to the samples the burst covers (at
    /// its exact fractional delay, no rounding to a sample).
    fn add_burst(&self, delay: f64, amplitude: f64, compression: f64, window: &mut [f64]) {
        let ts = self.burst.sample_interval();
        let first = (delay / ts).floor().max(0.0) as usize;
        // Saturating: a delay of 1e300 s casts to usize::MAX.
        let last = (((delay + self.burst.duration() / compression) / ts)
            .ceil()
            .max(0.0) as usize)
            .saturating_add(1);
        for n in first..last.min(window.len()) {
            let t = n as f64 * ts - delay;
            window[n] += amplitude * self.burst.value_at(compression * t);
        }
    }
}
