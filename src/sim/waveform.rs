//! End-to-end ranging in the simulator: synthesise each arrival's waveform
//! and run an arrival detector on it, instead of adding Gaussian noise to
//! the true range.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::Channel;
use crate::error::{Error, Result};
use crate::settings::Settings;
use crate::signal::{
    ArrivalDetector, ArrivalStream, Detection, EnvelopeDetector, EnvelopeStream, MatchedFilter,
    MatchedFilterStream, PeriodDetector, PeriodStream, ThresholdDetector, ThresholdStream,
    calibration_offset,
};

/// Which arrival detector the simulated receivers run.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum DetectorChoice {
    /// [`MatchedFilter`].
    MatchedFilter(MatchedFilter),
    /// [`EnvelopeDetector`].
    Envelope(EnvelopeDetector),
    /// [`ThresholdDetector`].
    Threshold(ThresholdDetector),
    /// The paper's [`PeriodDetector`].
    Period(PeriodDetector),
}

/// Settings of waveform-level ranging.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct WaveformRanging {
    /// Propagation, noise, echo and A/D model.
    pub channel: Channel,
    /// The detector. Its burst should match the channel's.
    pub detector: DetectorChoice,
    /// Listening window after each emission, seconds. Default 25 ms (the
    /// longest flight in the default room, 22 ms, plus the burst).
    pub window: f64,
    /// Range at which the detector's constant offset is calibrated, metres
    /// (as `d0` is calibrated at a known distance). Default 3 m.
    pub calibration_range: f64,
}

impl WaveformRanging {
    /// Default channel with the given detector.
    #[must_use]
    pub fn with_detector(detector: DetectorChoice) -> Self {
        Self {
            channel: Channel::default(),
            detector,
            window: 0.025,
            calibration_range: 3.0,
        }
    }
}

impl Settings for WaveformRanging {
    fn validate(&self) -> Result<()> {
        self.channel.validate()?;
        let samples = self.window * self.channel.burst.sample_rate_hz;
        if !(1024.0..=1e7).contains(&samples) {
            return Err(Error::InvalidSetting {
                name: "window",
                value: self.window,
            });
        }
        if !(self.calibration_range.is_finite() && self.calibration_range > 0.0) {
            return Err(Error::InvalidSetting {
                name: "calibration_range",
                value: self.calibration_range,
            });
        }
        Ok(())
    }
}

#[derive(Debug, Clone)]
enum Stream {
    Matched(MatchedFilterStream),
    Envelope(EnvelopeStream),
    Threshold(ThresholdStream),
    Period(PeriodStream),
}

impl Stream {
    fn detect(&mut self, window: &[f64]) -> Result<Detection> {
        fn run(stream: &mut impl ArrivalStream, window: &[f64]) -> Result<Detection> {
            stream.push(window);
            stream.finish()
        }
        match self {
            Stream::Matched(s) => run(s, window),
            Stream::Envelope(s) => run(s, window),
            Stream::Threshold(s) => run(s, window),
            Stream::Period(s) => run(s, window),
        }
    }
}

/// The receiver front end of one simulation run: its buffer, detector
/// stream and calibrated offset. Allocated once per run.
#[derive(Debug, Clone)]
pub(crate) struct FrontEnd {
    settings: WaveformRanging,
    buffer: Vec<f64>,
    stream: Stream,
    offset: f64,
    /// [`ArrivalDetector::SIGMA_IS_CALIBRATED`] of the detector.
    sigma_is_calibrated: bool,
}

/// `detector`'s stream (wrapped by `wrap`), its constant offset and whether
/// its σ is usable. The offset is the mean detected-minus-true time at the
/// calibration range over 64 windows from a fixed seed: the same for every
/// run, like a lab calibration.
fn prepared<D: ArrivalDetector>(
    detector: &D,
    settings: &WaveformRanging,
    speed_of_sound: f64,
    buffer: &mut [f64],
    wrap: impl FnOnce(D::Stream) -> Stream,
) -> Result<(Stream, f64, bool)> {
    let range = settings.calibration_range;
    let delay = range / speed_of_sound;
    let channel = settings.channel;
    let mut rng = ChaCha8Rng::seed_from_u64(0x00ca_11b7);
    let offset = calibration_offset(detector, buffer, delay, 64, |_, out| {
        channel.synthesize(delay, range, 0.0, &mut rng, out);
    })?;
    Ok((wrap(detector.stream()?), offset, D::SIGMA_IS_CALIBRATED))
}

impl FrontEnd {
    pub(crate) fn new(settings: &WaveformRanging, speed_of_sound: f64) -> Result<Self> {
        settings.validate()?;
        let samples = (settings.window * settings.channel.burst.sample_rate_hz) as usize;
        let mut buffer = vec![0.0; samples];
        let (stream, offset, sigma_is_calibrated) = match settings.detector {
            DetectorChoice::MatchedFilter(d) => {
                prepared(&d, settings, speed_of_sound, &mut buffer, Stream::Matched)?
            }
            DetectorChoice::Envelope(d) => {
                prepared(&d, settings, speed_of_sound, &mut buffer, Stream::Envelope)?
            }
            DetectorChoice::Threshold(d) => {
                prepared(&d, settings, speed_of_sound, &mut buffer, Stream::Threshold)?
            }
            DetectorChoice::Period(d) => {
                prepared(&d, settings, speed_of_sound, &mut buffer, Stream::Period)?
            }
        };
        Ok(Self {
            settings: *settings,
            buffer,
            stream,
            offset,
            sigma_is_calibrated,
        })
    }

    /// Detected time of flight, seconds, for a burst from `range` metres
    /// arriving after `delay` s while closing at `radial_speed` m/s, with its
    /// standard deviation when the detector's is trustworthy (the matched
    /// filter's, which `tof_accuracy` validates against the Cramér–Rao
    /// bound; the others' quality figures are optimistic, so `None`).
    /// `None` overall when the detector finds no arrival.
    pub(crate) fn time_of_flight(
        &mut self,
        delay: f64,
        range: f64,
        radial_speed: f64,
        rng: &mut ChaCha8Rng,
    ) -> Option<(f64, Option<f64>)> {
        self.settings
            .channel
            .synthesize(delay, range, radial_speed, rng, &mut self.buffer);
        let arrival = self.stream.detect(&self.buffer).ok()?;
        let sigma = self.sigma_is_calibrated.then_some(arrival.time_sigma);
        Some((arrival.time - self.offset, sigma))
    }
}
