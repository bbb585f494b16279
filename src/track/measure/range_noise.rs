//! The ranges' noise learnt from their own innovations (docs/maths.md
//! §10.3a): how much heavier (or lighter) it is than the settings say, and
//! how much of it wanders from one range of a pair to its next.
//!
//! Two numbers come out, both factors on the variance each range comes
//! with:
//!
//! - the *scale* `λ`, by covariance matching: a fused range's innovation
//!   `ν` has variance `H P Hᵀ + λ r` if its noise is `λ r`, so each range
//!   gives the sample `(ν² − H P Hᵀ)/r`, and `λ` is their running mean;
//! - the *wandering* factor `κ`: an error that wanders (multipath, air)
//!   makes a pair's successive innovations alike, and a filter that takes
//!   them as independent then averages away less noise than it believes.
//!   From the correlations `c₁`, `c₂` of a pair's normalised innovations
//!   with its previous one and the one before, a white part plus a
//!   wandering part of correlation `ρ = c₂/c₁` from range to range, the
//!   variance of a long average of such ranges is `1 + 2 c₁/(1 − ρ)` times
//!   that of independent ones: the factor by which each range's weight is
//!   too large.
//!
//! The filter fuses each range with variance `κ λ r`. Everything here is
//! sized when the filter is built: learning allocates nothing.

use crate::error::Result;
use crate::settings::{MAX_DURATION, Settings, at_most, between};

/// How the range noise is learnt ([`TightEkfConfig::noise_learning`](crate::TightEkfConfig::noise_learning)).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct NoiseLearning {
    /// How many recent ranges the estimates weigh (the running means
    /// forget with weight `1/window`; before that many, every range alike,
    /// the setting itself counting as 40 ranges). Default 1000: `λ` then
    /// has a relative spread of about `√(2/1000)`, 4.5 %, and follows a
    /// change of the noise over some 15 s of the paper's four receivers,
    /// 4 s of a radio trolley's three tags and eight anchors.
    pub window: f64,
    /// The learnt variance's bounds, as factors on the configured one:
    /// `(lowest, highest)`. Default `(1, 100)`: the configured σ is a
    /// floor (the innovations also carry the motion model's slack, which
    /// reads as less noise; docs/maths.md §10.3a), and the σ learnt is at
    /// most ten times it. A lowest below 1 lets the filter learn noise
    /// lighter than configured.
    pub scale_bounds: (f64, f64),
    /// Learn how much of the error wanders (see the module). Default true.
    pub wandering: bool,
    /// The largest correlation `ρ` of a pair's successive wandering errors
    /// taken. Default 0.9: the wandering factor is then at most
    /// `1 + 20 c₁`, `c₁` the correlation of successive innovations.
    pub max_correlation: f64,
    /// A pair's previous innovation older than this, seconds, is not
    /// compared with its next (the pair was out of sight). Default 2.
    pub max_lag: f64,
    /// Learn also when the filter fuses wheel odometry or a gyro. Default
    /// false: beside them, misfits that come of the motion (a path whose
    /// heading steps at its corners, which the wheels read as rate spikes)
    /// were learnt as noise, the ranges then weighed less and the wheels
    /// more, and the misfits grew (a robot of one receiver on the
    /// six-transmitter S-path: 12 mm RMS became 63 mm).
    pub beside_sensors: bool,
}

impl Default for NoiseLearning {
    fn default() -> Self {
        Self {
            window: 1000.0,
            scale_bounds: (1.0, 100.0),
            wandering: true,
            max_correlation: 0.9,
            max_lag: 2.0,
            beside_sensors: false,
        }
    }
}

impl Settings for NoiseLearning {
    fn validate(&self) -> Result<()> {
        between("noise_learning.window", self.window, (1.0, 1e9))?;
        let (low, high) = self.scale_bounds;
        between("noise_learning.scale_bounds.0", low, (1e-6, 1.0))?;
        between("noise_learning.scale_bounds.1", high, (1.0, 1e6))?;
        between(
            "noise_learning.max_correlation",
            self.max_correlation,
            (0.0, 0.99),
        )?;
        at_most("noise_learning.max_lag", self.max_lag, MAX_DURATION)
    }
}

/// One fused range as the learner reads it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct RangeSeen {
    /// The transmitter–receiver pair, `transmitter · receivers + receiver`.
    pub pair: usize,
    /// Reception time, seconds.
    pub time: f64,
    /// `z − h(x̂)`, metres.
    pub innovation: f64,
    /// The innovation's variance as fused, `H P Hᵀ + v`, m².
    pub variance: f64,
    /// The noise variance it was fused with, `v = κ λ r`, m².
    pub noise: f64,
}

/// A pair's latest two normalised innovations, and when.
#[derive(Debug, Clone, Copy)]
struct Last {
    time: [f64; 2],
    normalised: [f64; 2],
}

/// A correlation of successive normalised innovations at or below this is
/// taken as none: white noise shows as much over a window.
const NOT_WANDERING: f64 = 0.05;

/// How many ranges the configured noise counts as, before the first: the
/// estimates start from it (`λ = 1`, no wandering) and move from it as
/// ranges come, so that a few ranges after the start, whose innovations
/// the start's uncertainty dominates, cannot swing them.
const PRIOR_RANGES: f64 = 40.0;

/// The largest innovation a range counts with, squared, over its expected
/// variance: three σ.
const WINSOR: f64 = 9.0;

/// How far the learnt factor moves before the tracks' covariances follow.
const RESCALE: f64 = 1.1;

/// The running estimates (see the module).
#[derive(Debug, Clone)]
pub(crate) struct NoiseLearner {
    settings: NoiseLearning,
    /// `λ`.
    scale: f64,
    /// Ranges learnt from, up to the window.
    taken: f64,
    /// Running means over all pairs of `z²`, and of `z zₚ` and `z zₚₚ`
    /// with a pair's previous innovation and the one before.
    power: f64,
    lagged: [f64; 2],
    /// Successive pairs compared, up to the window.
    compared: f64,
    last: Box<[Last]>,
    /// The factor the tracks' covariances were last scaled to.
    applied: f64,
}

impl NoiseLearner {
    /// A learner for `pairs` transmitter–receiver pairs, knowing nothing:
    /// the noise as configured.
    pub fn new(settings: NoiseLearning, pairs: usize) -> Self {
        let never = Last {
            time: [f64::NEG_INFINITY; 2],
            normalised: [0.0; 2],
        };
        Self {
            settings,
            scale: 1.0,
            taken: PRIOR_RANGES,
            power: 1.0,
            lagged: [0.0; 2],
            compared: PRIOR_RANGES,
            last: vec![never; pairs].into_boxed_slice(),
            applied: 1.0,
        }
    }

    /// Copies `other` in without allocating (both for the same layout).
    pub fn copy_from(&mut self, other: &Self) {
        self.settings = other.settings;
        self.scale = other.scale;
        self.taken = other.taken;
        self.lagged = other.lagged;
        self.power = other.power;
        self.compared = other.compared;
        self.last.copy_from_slice(&other.last);
        self.applied = other.applied;
    }

    /// The factor on each range's configured variance, `κ λ`.
    #[inline]
    pub fn factor(&self) -> f64 {
        self.scale * self.wandering()
    }

    /// `λ`: the white part of the noise over the configured variance.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// `κ`: the wandering factor, 1 while nothing shows the errors
    /// correlated.
    pub fn wandering(&self) -> f64 {
        if !self.settings.wandering || self.power <= 0.0 {
            return 1.0;
        }
        // A white part and a wandering one of correlation ρ from a pair's
        // range to its next: lag one correlates `a ρ`, lag two `a ρ²`.
        let max = self.settings.max_correlation;
        let first = (self.lagged[0] / self.power).min(max);
        // Over few ranges, chance (or a filter lagging a set-off, alike
        // over a second or so) correlates them as much.
        if first.is_nan() || first <= NOT_WANDERING + 2.0 / self.compared.sqrt() {
            return 1.0;
        }
        // ρ is at least the lag-one correlation (`a` at most 1).
        let second = self.lagged[1] / self.power;
        let rho = (second / first).max(first).min(max);
        1.0 + 2.0 * first / (1.0 - rho)
    }

    /// The factor by which the tracks' covariances are to be scaled now
    /// (docs/maths.md §10.3a): while the first window of ranges is learnt
    /// (when the ranges fused with the setting's σ still weigh in the
    /// state), once the learnt factor has moved by more than [`RESCALE`]
    /// since they last were. A smoother cannot carry a state back across
    /// a covariance that grew, so small moves wait, and later ones, made
    /// as the noise changes, are left to the filter's own forgetting.
    pub fn rescale(&mut self) -> Option<f64> {
        let change = self.factor() / self.applied;
        let learning = self.taken < self.settings.window;
        if !learning || (1.0 / RESCALE..=RESCALE).contains(&change) {
            return None;
        }
        self.applied = self.factor();
        Some(change)
    }

    /// Learns from one firing's fused ranges, each fused with the
    /// configured variance times [`factor`](Self::factor).
    pub fn learn(&mut self, ranges: &[RangeSeen]) {
        let factor = self.factor();
        for seen in ranges {
            self.learn_one(seen, factor);
        }
    }

    /// Learns from one range fused with `factor` times its configured
    /// variance.
    fn learn_one(&mut self, seen: &RangeSeen, factor: f64) {
        let predicted = seen.variance - seen.noise;
        let configured = seen.noise / factor;
        if !(predicted >= 0.0 && configured > 0.0 && seen.innovation.is_finite()) {
            return;
        }
        let window = self.settings.window;
        // An innovation beyond three σ of what the noise learnt so far
        // allows counts as three σ: a filter lagging a manoeuvre, or an
        // echo the gate let through, is not noise. Noise heavier than
        // learnt still moves the estimate up, at most ninefold a range.
        let expected = predicted + self.scale * configured;
        let squared = (seen.innovation * seen.innovation).min(WINSOR * expected);
        let sample = (squared - predicted) / configured;
        // The sample's spread is `√2 S/r`: a range whose innovation the
        // state's own uncertainty dominates (after a start, or as a hold at
        // rest ends) says little of the noise, and counts by the inverse
        // of that spread's square, as a fraction of a range.
        let weight = (self.scale * configured / expected).powi(2);
        self.taken = (self.taken + weight).min(window);
        let (low, high) = self.settings.scale_bounds;
        self.scale = (self.scale + (sample - self.scale) * weight / self.taken).clamp(low, high);
        // Normalised by the white part alone, as the wandering factor is
        // to be found from the innovations, not from itself.
        let normalised = seen.innovation / (predicted + self.scale * configured).sqrt();
        let Some(last) = self.last.get_mut(seen.pair) else {
            return;
        };
        let lag = self.settings.max_lag;
        if seen.time - last.time[1] <= 2.0 * lag && seen.time - last.time[0] <= lag {
            self.compared = (self.compared + 1.0).min(window);
            let weight = 1.0 / self.compared;
            self.power += (normalised * normalised - self.power) * weight;
            for (lagged, before) in self.lagged.iter_mut().zip(last.normalised) {
                *lagged += (normalised * before - *lagged) * weight;
            }
        }
        *last = Last {
            time: [seen.time, last.time[0]],
            normalised: [normalised, last.normalised[0]],
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[cfg(feature = "sim")]
    use rand::SeedableRng;
    #[cfg(feature = "sim")]
    use rand::rngs::StdRng;
    #[cfg(feature = "sim")]
    use rand_distr::{Distribution, StandardNormal};

    /// Ranges of white noise `σ` on pairs fused with the configured
    /// variance `r` times the learner's factor: the scale found is `σ²/r`.
    #[test]
    #[cfg(feature = "sim")]
    fn white_noise_is_matched_and_not_taken_for_wandering() {
        let mut rng = StdRng::seed_from_u64(7);
        let (r, sigma, predicted): (f64, f64, f64) = (0.006_f64.powi(2), 0.018, 1e-6);
        let mut learner = NoiseLearner::new(NoiseLearning::default(), 8);
        for k in 0..4000_u32 {
            let noise = learner.factor() * r;
            let z: f64 = StandardNormal.sample(&mut rng);
            let w: f64 = StandardNormal.sample(&mut rng);
            let innovation = sigma * z + predicted.sqrt() * w;
            learner.learn(&[RangeSeen {
                pair: k as usize % 8,
                time: f64::from(k) * 0.06,
                innovation,
                variance: predicted + noise,
                noise,
            }]);
        }
        let truth = sigma * sigma / r;
        assert!(
            (learner.scale() / truth - 1.0).abs() < 0.2,
            "{}",
            learner.scale()
        );
        assert!(learner.wandering() < 1.3, "{}", learner.wandering());
    }

    /// Errors that carry over from a pair's range to its next (correlation
    /// 0.7) give a wandering factor near `(1 + 0.7)/(1 − 0.7)`.
    #[test]
    #[cfg(feature = "sim")]
    fn a_wandering_error_is_seen() {
        let mut rng = StdRng::seed_from_u64(3);
        let r = 0.006_f64.powi(2);
        let mut learner = NoiseLearner::new(NoiseLearning::default(), 4);
        let mut errors = [0.0; 4];
        let rho: f64 = 0.7;
        for k in 0..8000 {
            let pair = k % 4;
            let z: f64 = StandardNormal.sample(&mut rng);
            errors[pair] = rho * errors[pair] + (1.0 - rho * rho).sqrt() * 0.006 * z;
            let noise = learner.factor() * r;
            learner.learn(&[RangeSeen {
                pair,
                time: f64::from(k as u32) * 0.06,
                innovation: errors[pair],
                variance: noise,
                noise,
            }]);
        }
        let expected: f64 = (1.0 + rho) / (1.0 - rho);
        assert!(
            (learner.wandering() / expected - 1.0).abs() < 0.35,
            "{}",
            learner.wandering()
        );
    }

    /// A range whose numbers make no sense teaches nothing.
    #[test]
    fn nonsense_is_ignored() {
        let mut learner = NoiseLearner::new(NoiseLearning::default(), 1);
        for seen in [
            RangeSeen {
                innovation: f64::NAN,
                variance: 2.0,
                noise: 1.0,
                ..RangeSeen::default()
            },
            RangeSeen {
                innovation: 1.0,
                variance: 0.5,
                noise: 1.0,
                ..RangeSeen::default()
            },
            RangeSeen {
                innovation: 1.0,
                variance: 1.0,
                noise: 0.0,
                ..RangeSeen::default()
            },
            RangeSeen {
                pair: 9,
                innovation: 0.0,
                variance: 1.0,
                noise: 1.0,
                ..RangeSeen::default()
            },
        ] {
            learner.learn(&[seen]);
        }
        assert!(learner.factor().is_finite() && learner.factor() > 0.0);
    }
}
