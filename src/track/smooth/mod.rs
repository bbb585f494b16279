//! Offline smoothing of a logged run: estimates that use the whole log.
//!
//! A filter's estimate at time t uses only the ranges up to t; a smoothed
//! one uses the whole log. With wandering range errors the difference is
//! large: the filter must follow each slow error for as long as it lasts,
//! while the smoother sees it from its end.
//!
//! - [`smooth_rts`] (`rts`): Rauch–Tung–Striebel over the forward pass's own
//!   steps, for any [`Smoothable`] filter such as
//!   [`TightEkf`](crate::TightEkf). It needs no filter that runs backwards
//!   in time, so it smooths every medium, ultrasound as well as radio.
//! - [`smooth_states`] (`two_filter`): the two-filter smoother of a
//!   [`Reversible`] filter on its whole state: at each epoch the forward
//!   estimate and a time-reversed pass's prediction from the later epochs
//!   are combined in information form. Radio only.
//! - [`smooth`] (`pose_level`): any [`Estimator`], at the level of the
//!   pose: a forward and a time-reversed pass's estimates of (x, y, z, ψ)
//!   combined by their covariances. Radio only.
//!
//! Every smoother checks that what it combines agrees within the
//! covariances, and gives the filter's own estimates where too many epochs
//! disagree ([`Smoothed::fell_back`]).

mod pose_level;
mod rts;
mod two_filter;

pub use pose_level::{smooth, smooth_inputs};
pub use rts::{smooth_rts, smooth_rts_inputs};
pub use two_filter::{MIN_REVERSIBLE_SPEED, smooth_states, smooth_states_inputs};

use std::ops::Range;

use nalgebra::{DMatrix, DVector, Matrix4, Point3};

use super::StateEstimate;
use super::kalman::chi_square_quantile;
use super::motion::PSI;

use crate::error::{Error, Result};
use crate::estimator::{Estimator, PoseEstimate};
use crate::event::MeasurementEvent;
use crate::geometry::{Pose, wrap_angle};
use crate::input::Input;

/// The outcome of [`smooth`].
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Smoothed {
    /// One estimate per epoch (events sharing an emission time) that either
    /// pass estimated, in time order.
    pub estimates: Vec<PoseEstimate>,
    /// Events refused by the forward and by the backward pass (as the
    /// estimator's `update` reported an error for them); a smoother without
    /// a backward pass counts none there.
    pub refused: (usize, usize),
    /// Epochs at which what the smoother combined disagreed beyond its
    /// covariances (two passes' estimates; the smoothed and the filtered
    /// state, against the spread smoothing may remove) by a χ² that chance
    /// exceeds once in a thousand, and the forward estimate was kept: a few in a thousand
    /// by chance; many say the model does not fit the log (a wrong motion
    /// model, range errors that wander unmodelled). A smoother that kept
    /// such combinations could be worse than the filter. Epochs whose
    /// combination was not finite (spreads too far apart) count here too.
    pub disagreements: usize,
    /// Epochs where an estimate was combined (both passes estimated, or
    /// the smoother smoothed the filter's).
    pub combined: usize,
    /// Whether the passes disagreed at more than [`MAX_DISAGREEMENT`] of
    /// the combined epochs, so that the smoother gave the forward pass's
    /// estimates there instead: the passes' covariances do not describe
    /// their errors, and no combination of them can be trusted.
    pub fell_back: bool,
}

impl std::fmt::Display for Smoothed {
    /// A one-line summary: estimates, disagreements, and a warning when the
    /// smoother fell back to the forward pass.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} epoch estimates; what was combined disagreed beyond its covariances at {} of {} epochs",
            self.estimates.len(),
            self.disagreements,
            self.combined
        )?;
        if self.fell_back {
            write!(
                f,
                " (too many: the filter's own estimates are given there; the model does not fit this log)"
            )?;
        }
        Ok(())
    }
}

/// The largest fraction of combined epochs at which the passes may
/// disagree before the smoother falls back to the forward pass: 5 %, fifty
/// times what chance gives.
pub const MAX_DISAGREEMENT: f64 = 0.05;

/// The smoothed estimates as they are merged, with the forward pass's own
/// where both passes estimated (for a fall-back).
#[derive(Default)]
pub(super) struct Merge {
    estimates: Vec<PoseEstimate>,
    forward: Vec<(usize, PoseEstimate)>,
    disagreements: usize,
}

impl Merge {
    /// An epoch only one pass estimated.
    pub(super) fn single(&mut self, estimate: PoseEstimate) {
        self.estimates.push(estimate);
    }

    /// An epoch both estimated: the combination (the forward estimate when
    /// they disagreed) and the forward estimate.
    pub(super) fn both(&mut self, combined: PoseEstimate, forward: PoseEstimate, agreed: bool) {
        self.forward.push((self.estimates.len(), forward));
        self.estimates.push(combined);
        self.disagreements += usize::from(!agreed);
    }

    /// Reports no height with a σ below `floor` (see
    /// [`Smoothable::height_floor`]).
    pub(super) fn floor_height(&mut self, floor: Option<f64>) {
        let Some(floor) = floor else {
            return;
        };
        let estimates = self.estimates.iter_mut();
        for estimate in estimates.chain(self.forward.iter_mut().map(|(_, e)| e)) {
            if let Some(covariance) = estimate.covariance.as_mut() {
                covariance[(2, 2)] = covariance[(2, 2)].max(floor * floor);
            }
        }
    }

    pub(super) fn finish(mut self, refused: (usize, usize)) -> Smoothed {
        let combined = self.forward.len();
        let fell_back = self.disagreements as f64 > MAX_DISAGREEMENT * combined as f64;
        if fell_back {
            for (k, forward) in self.forward {
                self.estimates[k] = forward;
            }
        }
        Smoothed {
            estimates: self.estimates,
            refused,
            disagreements: self.disagreements,
            combined,
            fell_back,
        }
    }
}

/// What a smoother needs of a filter: its whole state predicted to any
/// time without a measurement, the Jacobian of that prediction, what each
/// state is (an angle, a rate that changes sign when time runs backwards,
/// a state both passes of a two-filter smoother start from the same
/// prior), and where its track is not the continuation of the one before.
pub trait Smoothable: Estimator + Clone {
    /// The whole state, its covariance and time, predicted by the motion
    /// model to `time` without any measurement (a time before the
    /// filter's is taken as the filter's); `None` before the first fix, and
    /// when the filter cannot predict that far (a gap longer than its model
    /// bridges, a prediction that is not finite).
    fn predicted_state(&self, time: f64) -> Option<StateEstimate>;

    /// What state `slot` is.
    fn slot_role(&self, slot: usize) -> SlotRole;

    /// The Jacobian `∂x(time)/∂x` of [`predicted_state`](Self::predicted_state)
    /// at the filter's state (the identity for a time not after the
    /// filter's); `None` before the first fix.
    fn transition(&self, time: f64) -> Option<DMatrix<f64>>;

    /// Changes whenever the state the filter reports is not its previous
    /// one moved by its motion model and updated: a start or restart, a
    /// switch to another of the tracks it keeps. A smoother does not carry
    /// information across such a change.
    fn lineage(&self) -> u64;

    /// The least σ the height may be reported with, metres, where the
    /// filter found the layout cannot tell it (the tight filter's
    /// [`unobservable_height`](crate::TightEkf::unobservable_height)): a
    /// smoother reports none smaller, since two passes that each cannot
    /// see the height do not see it together. `None` by default.
    fn height_floor(&self) -> Option<f64> {
        None
    }

    /// The filter as one Gaussian track, as [`smooth_rts`] runs it forward
    /// and [`smooth_states`] backward: a filter that mixes several tracks
    /// (the tight filter's [`motion_mix`](crate::TightEkfConfig::motion_mix))
    /// gives the mix up, whose mixture no model of one step explains; by
    /// default the filter as it is.
    #[must_use]
    fn single_track(self) -> Self {
        self
    }
}

/// What the two-filter smoother [`smooth_states`] needs of a filter
/// besides what any smoother needs ([`Smoothable`]): whether it can run
/// backwards in time, and as what.
pub trait Reversible: Smoothable {
    /// The propagation speed the ranges were made with, m/s: a backward
    /// pass is exact only when flights are instantaneous by comparison.
    fn propagation_speed(&self) -> f64;
}

/// What a state is, for combining two passes' estimates of it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SlotRole {
    /// An angle: differences are taken on the circle.
    pub angle: bool,
    /// A rate (a velocity or yaw rate) that changes sign when time runs
    /// backwards.
    pub reverses: bool,
    /// The variance of a zero-mean prior that both passes start from and
    /// that the combination must count once (a pair bias's stationary
    /// spread).
    pub shared_prior: Option<f64>,
}

/// Whether the difference `d` between two independent estimates agrees
/// with the covariance `s` of that difference: `dᵀ s⁻¹ d` below the χ²
/// quantile that chance exceeds once in a thousand for `d`'s length
/// ([`chi_square_quantile`]). A singular `s` agrees: nothing to test
/// against.
pub(super) fn agree(d: &DVector<f64>, s: &DMatrix<f64>) -> bool {
    let k = d.len();
    if k == 0 {
        return true;
    }
    let Some(cholesky) = s.clone().cholesky() else {
        return true;
    };
    let statistic = d.dot(&cholesky.solve(d));
    // z of the upper 0.1 % tail of the standard normal.
    statistic <= chi_square_quantile(k, 3.090_232)
}

/// The events as inputs.
pub(super) fn ranges_of(events: &[MeasurementEvent]) -> Vec<Input> {
    events.iter().copied().map(Input::Ranges).collect()
}

/// `Ok` when the inputs' times never decrease: each pass must see its
/// inputs in order, and every estimate is keyed by its epoch's time.
pub(super) fn check_order(inputs: &[Input]) -> Result<()> {
    match inputs.windows(2).find(|w| w[1].time() < w[0].time()) {
        Some(w) => Err(Error::NonIncreasingTime {
            previous: w[0].time(),
            current: w[1].time(),
        }),
        None => Ok(()),
    }
}

/// The index ranges of the inputs' epochs: the sensor readings since the
/// previous epoch, then a run of range events sharing an emission time.
/// Readings after the last range event belong to no epoch.
pub(super) fn epochs(inputs: &[Input]) -> Vec<Range<usize>> {
    let mut epochs: Vec<Range<usize>> = Vec::new();
    let mut start = 0;
    for (k, input) in inputs.iter().enumerate() {
        let Input::Ranges(event) = input else {
            continue;
        };
        match epochs.last_mut() {
            // Readings between two events of one firing time join its epoch.
            Some(last) if epoch_time(inputs, last) == event.emitted_at() => {
                last.end = k + 1;
            }
            _ => epochs.push(start..k + 1),
        }
        start = k + 1;
    }
    epochs
}

/// An epoch's time: its range events' emission time.
pub(super) fn epoch_time(inputs: &[Input], epoch: &Range<usize>) -> f64 {
    inputs[epoch.end - 1].time()
}

/// Feeds one epoch's inputs; whether any of its ranges was fused, and how
/// many inputs were refused (kinds the estimator does not take are left
/// out, not refused).
pub(super) fn fuse_epoch<E: Estimator>(
    estimator: &mut E,
    inputs: impl Iterator<Item = Input>,
) -> (bool, usize) {
    let (mut fused, mut refused) = (false, 0);
    for input in inputs {
        if !estimator.accepts(input.kind()) {
            continue;
        }
        match estimator.push(&input) {
            Ok(_) => fused |= matches!(input, Input::Ranges(_)),
            Err(_) => refused += 1,
        }
    }
    (fused, refused)
}

/// The pose part of a whole state.
pub(super) fn pose_estimate(state: &StateEstimate) -> PoseEstimate {
    let (x, p) = (&state.mean, &state.covariance);
    PoseEstimate {
        time: state.time,
        pose: Pose {
            position: Point3::new(x[0], x[1], x[2]),
            heading: wrap_angle(x[PSI]),
        },
        covariance: Some(Matrix4::from_fn(|i, j| p[(i, j)])),
    }
}

#[cfg(test)]
mod tests {
    use super::pose_level::combine;
    use super::two_filter::{combine_states, reversed_state};
    use super::*;
    use approx::assert_relative_eq;

    /// The bias's index in the nine-state test states.
    const FIRST: usize = 8;
    const SPEED: usize = 5;
    const YAW_RATE: usize = 6;

    fn estimate(x: f64, heading: f64, variance: f64) -> PoseEstimate {
        PoseEstimate {
            time: 1.0,
            pose: Pose {
                position: Point3::new(x, 0.0, 0.0),
                heading,
            },
            covariance: Some(Matrix4::identity() * variance),
        }
    }

    fn state(len: usize, mean: f64, variance: f64) -> StateEstimate {
        StateEstimate {
            mean: DVector::from_element(len, mean),
            covariance: DMatrix::identity(len, len) * variance,
            time: 1.0,
        }
    }

    /// Nine states: x, y, z, ψ, α, speed, yaw rate, an angle, a bias.
    fn roles(bias_prior: Option<f64>) -> Vec<SlotRole> {
        (0..9)
            .map(|k| SlotRole {
                angle: k == PSI || k == 7,
                reverses: k == SPEED || k == YAW_RATE,
                shared_prior: bias_prior.filter(|_| k == FIRST),
            })
            .collect()
    }

    #[test]
    fn epochs_are_runs_of_equal_emission_times() {
        let times = [0.0, 0.0, 1.0, 1.0, 1.0, 2.0, 3.0, 3.0];
        let events: Vec<_> = times
            .iter()
            .map(|&t| Input::Ranges(MeasurementEvent::new(t, 0, 1).unwrap()))
            .collect();
        assert_eq!(epochs(&events), [0..2, 2..5, 5..6, 6..8]);
        assert!(epochs(&[]).is_empty());
        // Sensor readings join the epoch after them; trailing ones none.
        let gyro = |t| Input::Gyro(crate::input::Gyro::new(t, 0.0).unwrap());
        let mixed = [
            gyro(-0.5),
            events[0],
            events[1],
            gyro(0.5),
            gyro(0.7),
            events[2],
            gyro(1.5),
        ];
        assert_eq!(epochs(&mixed), [0..3, 3..6]);
    }

    #[test]
    fn reversal_turns_the_velocities_round() {
        let mut s = state(8, 0.5, 1.0);
        let p = &mut s.covariance;
        p[(SPEED, PSI)] = 0.3;
        p[(PSI, SPEED)] = 0.3;
        p[(SPEED, YAW_RATE)] = 0.2;
        p[(YAW_RATE, SPEED)] = 0.2;
        let r = reversed_state(s.clone(), &roles(None));
        let (x, p) = (&r.mean, &r.covariance);
        assert_eq!((x[SPEED], x[YAW_RATE], x[PSI]), (-0.5, -0.5, 0.5));
        assert_eq!(p[(SPEED, PSI)], -0.3);
        assert_eq!(p[(SPEED, YAW_RATE)], 0.2, "both signs flip");
        assert_eq!(p[(SPEED, SPEED)], 1.0);
        assert_eq!(r.time, -1.0);
    }

    #[test]
    fn state_combination_counts_the_bias_prior_once() {
        // Nine states: the eight motion states and one pair bias.
        let mut f = state(9, 0.0, 1.0);
        let mut b = state(9, 3.0, 2.0);
        // Neither pass has seen the bias: both hold its prior N(0, 0.25).
        for s in [&mut f, &mut b] {
            s.mean[FIRST] = 0.0;
            s.covariance[(FIRST, FIRST)] = 0.25;
        }
        // A state the forward pass holds fixed keeps its value.
        f.covariance[(2, 2)] = 0.0;
        f.mean[2] = 7.0;
        let c = combine_states(&f, &b, &roles(Some(0.25))).0;
        assert_relative_eq!(c.mean[0], 1.0, epsilon = 1e-12);
        assert_relative_eq!(c.covariance[(0, 0)], 2.0 / 3.0, epsilon = 1e-12);
        assert_eq!((c.mean[2], c.covariance[(2, 2)]), (7.0, 0.0));
        assert_relative_eq!(c.covariance[(FIRST, FIRST)], 0.25, epsilon = 1e-12);
        // Counted twice, the prior would halve the bias's variance.
        let twice = combine_states(&f, &b, &roles(None)).0;
        assert_relative_eq!(twice.covariance[(FIRST, FIRST)], 0.125, epsilon = 1e-12);
        // Headings combine on the circle.
        f.mean[PSI] = 3.1;
        b.mean[PSI] = -3.1;
        let c = combine_states(&f, &b, &roles(None)).0;
        let gap = wrap_angle(-3.1 - 3.1);
        assert_relative_eq!(
            wrap_angle(c.mean[PSI]),
            wrap_angle(3.1 + gap / 3.0),
            epsilon = 1e-9
        );
    }

    #[test]
    fn passes_that_disagree_keep_the_forward_estimate() {
        let f = state(8, 0.0, 1.0);
        let b = state(8, 3.0, 2.0);
        assert!(
            combine_states(&f, &b, &roles(None)).1,
            "χ² 24 on 8 states agrees"
        );
        // Ten standard deviations apart: keep the forward estimate.
        let far = state(8, 17.4, 2.0);
        let (kept, agreed) = combine_states(&f, &far, &roles(None));
        assert!(!agreed);
        assert_eq!(kept, f);
        let (a, b) = (estimate(0.0, 0.0, 1.0), estimate(10.0, 0.0, 1.0));
        assert_eq!(combine(&a, &b), (a, false));
        // χ² quantiles of one in a thousand: 10.83 (1), 18.47 (4); the
        // approximation's 11.16 and 18.72.
        let unit = |k: usize, v: f64| (DVector::from_element(k, v), DMatrix::identity(k, k));
        for (k, inside, outside) in [(1, 10.7f64, 11.5f64), (4, 18.3, 19.0)] {
            let (d, s) = unit(k, (inside / k as f64).sqrt());
            assert!(agree(&d, &s));
            let (d, s) = unit(k, (outside / k as f64).sqrt());
            assert!(!agree(&d, &s));
        }
    }

    #[test]
    fn combination_weights_by_covariance_and_wraps_heading() {
        let a = estimate(0.0, 3.1, 1.0);
        let b = estimate(3.0, -3.1, 2.0);
        let c = combine(&a, &b).0;
        // Weights 2/3 and 1/3.
        assert_relative_eq!(c.pose.position.x, 1.0, epsilon = 1e-9);
        // Across ±π: 3.1 and −3.1 are 0.083 rad apart, not 6.2.
        let gap = wrap_angle(-3.1 - 3.1);
        assert_relative_eq!(c.pose.heading, wrap_angle(3.1 + gap / 3.0), epsilon = 1e-9);
        let p = c.covariance.unwrap();
        assert_relative_eq!(p[(0, 0)], 2.0 / 3.0, epsilon = 1e-9);
    }
}
