//! What a [`TightEkf`] has learnt of its inputs that its settings did not
//! say: the range noise, a height the layout cannot tell, and the verdicts
//! of the ranges on its wheels and gyro.

use super::{TightEkf, Verdict};
// For the documentation's links.
#[cfg(doc)]
use super::TightEkfConfig;

/// The range noise a [`TightEkf`] has learnt ([`TightEkf::learnt_noise`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearntNoise {
    /// The white noise's variance over the configured one, `λ`.
    pub scale: f64,
    /// The factor by which a wandering error makes successive ranges of a
    /// pair worth less than independent ones, `κ` (1 for white errors).
    pub wandering: f64,
    /// The learnt white range σ: [`TightEkfConfig::range_sigma`] times
    /// `√λ`, metres.
    pub range_sigma: f64,
}

impl TightEkf {
    /// The range noise learnt so far ([`TightEkfConfig::noise_learning`]);
    /// `None` without it, or where it does not run (beside wheel odometry
    /// or a gyro, unless [`NoiseLearning::beside_sensors`](crate::NoiseLearning::beside_sensors)).
    #[must_use]
    pub fn learnt_noise(&self) -> Option<LearntNoise> {
        let noise = self.run.noise.as_ref()?;
        let (scale, wandering) = (noise.scale(), noise.wandering());
        Some(LearntNoise {
            scale,
            wandering,
            range_sigma: self.system.config.range_sigma * scale.sqrt(),
        })
    }

    /// The height's σ, metres, where this layout cannot tell the height:
    /// no known height is set, the transmitters lie within 10 cm of one
    /// plane and the tags near it (their median elevation, seen from the
    /// tags at the first start, under 0.2 rad). The ranges then say
    /// nearly nothing of the height (a height `Δz` off the plane lengthens a
    /// range of `r` by `Δz²/2r`), and the estimate's height σ is at least
    /// this, `√(2 r σ_r)`. [`TightEkfConfig::known_height`] fixes it.
    #[must_use]
    pub fn unobservable_height(&self) -> Option<f64> {
        self.run.unobservable_height
    }

    /// What the ranges say of the wheel odometry's speed and yaw rate
    /// (in that order), with [`TightEkfConfig::odometry`]: whether each
    /// agrees, contradicts them (a flipped sign, a scale beyond what the
    /// filter's scale state reaches: then the filter fuses the readings
    /// divided by the scale found), or is not judged yet. Until judged, a
    /// channel's readings of motion are not fused. A body of one receiver
    /// cannot tell its speed's sign from the ranges: its speed is always
    /// fused, and never judged.
    #[must_use]
    pub fn odometry_verdicts(&self) -> Option<[Verdict; 2]> {
        self.system.config.odometry?;
        let check = &self.run.odometry_check;
        Some([check.speed.verdict(), check.yaw_rate.verdict()])
    }

    /// What the ranges say of the gyro, with [`TightEkfConfig::gyro`]:
    /// whether it agrees, contradicts them (a flipped sign, a scale more
    /// than 10 % off: then the filter fuses its readings divided by the
    /// scale found), or is not judged yet (its readings of a turn then
    /// wait). [`GyroSettings::checked`](crate::GyroSettings::checked) off:
    /// never judged.
    #[must_use]
    pub fn gyro_verdict(&self) -> Option<Verdict> {
        self.system.config.gyro?;
        Some(self.run.gyro_check.verdict())
    }
}
