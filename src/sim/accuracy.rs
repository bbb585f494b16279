//! Accuracy against the Cramér–Rao bound, measured by Monte Carlo: one
//! solver at a fixed point, and one arrival detector at a given SNR. The
//! `usat accuracy` command and the `static_accuracy` and `tof_accuracy`
//! examples print these.

use nalgebra::{Point3, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};

use super::Channel;
use crate::bound::AxisErrors;
use crate::error::{Error, Result};
use crate::geometry::Transmitter;
use crate::signal::{ArrivalDetector, ArrivalStream, Burst, calibration_offset};
use crate::solver::{PositionSolver, cramer_rao_covariance};

/// A stationary receiver fixed again and again from noisy ranges.
///
/// ```
/// use usat::nalgebra::Point3;
/// use usat::geometry::paper_layout_sloped;
/// use usat::sim::accuracy::StaticTrials;
/// use usat::LeastSquares;
///
/// let trials = StaticTrials { fixes: 500, ..StaticTrials::default() };
/// let layout = paper_layout_sloped();
/// let rms = trials.rms_error(&LeastSquares::default(), &layout)?;
/// let bound = trials.cramer_rao(&layout)?;
/// assert!(rms.p < 1.2 * bound.p);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StaticTrials {
    /// The receiver, metres.
    pub point: Point3<f64>,
    /// Gaussian range noise, metres.
    pub range_sigma: f64,
    /// Fixes per solver and layout.
    pub fixes: u64,
    /// Seed of the range noise.
    pub seed: u64,
}

impl Default for StaticTrials {
    /// The spec's default room point (1, 1, 0) m, 6 mm noise, 10,000 fixes,
    /// seed 1.
    fn default() -> Self {
        Self {
            point: Point3::new(1.0, 1.0, 0.0),
            range_sigma: 0.006,
            fixes: 10_000,
            seed: 1,
        }
    }
}

impl StaticTrials {
    fn check(&self) -> Result<()> {
        if self.fixes == 0 {
            return Err(Error::InvalidSetting {
                name: "fixes",
                value: 0.0,
            });
        }
        if !(self.range_sigma.is_finite() && self.range_sigma > 0.0) {
            return Err(Error::InvalidSetting {
                name: "range_sigma",
                value: self.range_sigma,
            });
        }
        if !self.point.coords.iter().all(|c| c.is_finite()) {
            return Err(Error::NonFiniteCoordinate { index: 0 });
        }
        Ok(())
    }

    /// The solver's RMS error per axis over `fixes` fixes.
    ///
    /// # Errors
    /// Invalid settings, or the solver's first error (a layout it cannot
    /// use, say).
    pub fn rms_error(
        &self,
        solver: &dyn PositionSolver,
        layout: &[Transmitter],
    ) -> Result<AxisErrors> {
        self.check()?;
        let mut rng = StdRng::seed_from_u64(self.seed);
        let noise = Normal::new(0.0, self.range_sigma).map_err(|_| Error::InvalidSetting {
            name: "range_sigma",
            value: self.range_sigma,
        })?;
        let exact: Vec<f64> = layout
            .iter()
            .map(|t| (t.position - self.point).norm())
            .collect();
        let mut ranges = exact.clone();
        let mut sum_sq = Vector3::zeros();
        for _ in 0..self.fixes {
            for (r, e) in ranges.iter_mut().zip(&exact) {
                *r = e + noise.sample(&mut rng);
            }
            let error = solver.solve(layout, &ranges)?.position - self.point;
            sum_sq += error.component_mul(&error);
        }
        Ok(AxisErrors::from_variances(sum_sq / self.fixes as f64))
    }

    /// The Cramér–Rao bound at the point, per axis.
    ///
    /// # Errors
    /// Invalid settings, or a geometry that cannot fix the point.
    pub fn cramer_rao(&self, layout: &[Transmitter]) -> Result<AxisErrors> {
        self.check()?;
        let covariance = cramer_rao_covariance(layout, &self.point, self.range_sigma)?;
        Ok(AxisErrors::from_variances(covariance.diagonal()))
    }
}

/// One detector's arrival-time statistics at one SNR, seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ArrivalAccuracy {
    /// RMS error of the detected arrivals, after calibration.
    pub rms: f64,
    /// Mean error of the detected arrivals, after calibration.
    pub bias: f64,
    /// Fraction of trials with an arrival.
    pub detect_rate: f64,
    /// The Cramér–Rao bound on the arrival time at this SNR.
    pub crlb: f64,
}

/// A burst arriving at a random fractional delay between 4 and 6 ms in a
/// 10 ms window at 1 MHz; white Gaussian noise sets the SNR (burst power
/// over noise power). A detector is first calibrated at 30 dB (its constant
/// trigger offset, as the range offset is calibrated), then run at each SNR.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ArrivalTrials {
    /// Trials per detector and SNR.
    pub trials: u64,
    /// The burst's amplitude (the noise is set from it and the SNR).
    pub amplitude: f64,
}

impl Default for ArrivalTrials {
    /// 500 trials of a burst of amplitude 0.1.
    fn default() -> Self {
        Self {
            trials: 500,
            amplitude: 0.1,
        }
    }
}

/// Samples in a trial's window (10 ms at 1 MHz).
const WINDOW: usize = 10_000;

impl ArrivalTrials {
    /// The channel at `snr_db`, without an ADC.
    #[must_use]
    pub fn channel_at(&self, snr_db: f64) -> Channel {
        let mut channel = Channel {
            adc: None,
            ..Channel::default()
        };
        channel.noise_sigma = channel.noise_sigma_for(self.amplitude, snr_db);
        channel
    }

    /// The detector's constant offset, seconds: its mean error over 200
    /// bursts at 5 ms and 30 dB (seed 7).
    ///
    /// # Errors
    /// The detector's error if it misses any of them.
    pub fn calibrate<D: ArrivalDetector>(&self, detector: &D) -> Result<f64> {
        let channel = self.channel_at(30.0);
        let mut rng = StdRng::seed_from_u64(7);
        let mut window = vec![0.0; WINDOW];
        calibration_offset(detector, &mut window, 5e-3, 200, |_, w| {
            channel.synthesize_amplitude(5e-3, self.amplitude, 0.0, &mut rng, w);
        })
    }

    /// The detector's statistics at `snr_db`, its calibrated `offset`
    /// removed, from the noise stream `seed`.
    ///
    /// # Errors
    /// Invalid settings, or a detector that cannot stream.
    pub fn measure<D: ArrivalDetector>(
        &self,
        detector: &D,
        snr_db: f64,
        offset: f64,
        seed: u64,
    ) -> Result<ArrivalAccuracy> {
        if self.trials == 0 {
            return Err(Error::InvalidSetting {
                name: "trials",
                value: 0.0,
            });
        }
        for (name, value) in [("snr_db", snr_db), ("offset", offset)] {
            if !value.is_finite() {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        let channel = self.channel_at(snr_db);
        let mut rng = StdRng::seed_from_u64(seed);
        let mut window = vec![0.0; WINDOW];
        let mut stream = detector.stream()?;
        let (mut sum, mut sum_sq, mut detected) = (0.0, 0.0, 0usize);
        for _ in 0..self.trials {
            let delay = rng.random_range(4e-3..6e-3);
            channel.synthesize_amplitude(delay, self.amplitude, 0.0, &mut rng, &mut window);
            stream.push(&window);
            if let Ok(arrival) = stream.finish() {
                let error = arrival.time - offset - delay;
                sum += error;
                sum_sq += error * error;
                detected += 1;
            }
        }
        let n = detected.max(1) as f64;
        let crlb = Burst::default().arrival_time_crlb(self.amplitude, channel.noise_sigma, 5e-3);
        Ok(ArrivalAccuracy {
            rms: (sum_sq / n).sqrt(),
            bias: sum / n,
            detect_rate: detected as f64 / self.trials as f64,
            crlb,
        })
    }
}
