//! Offline smoothing of a logged run: a forward and a time-reversed pass of
//! a filter, combined epoch by epoch.
//!
//! A filter's estimate at time t uses only the ranges up to t; a smoothed
//! one uses the whole log. With wandering range errors the difference is
//! large: the filter must follow each slow error for as long as it lasts,
//! while the pass from the other side sees it from its end.
//!
//! - [`smooth_states`] is the two-filter smoother of any [`Reversible`]
//!   filter (such as [`TightEkf`](crate::TightEkf)) on its whole state: at each epoch the forward estimate and the backward pass's
//!   prediction from the later epochs (disjoint data) are combined in
//!   information form, with the pair biases' prior, which both passes
//!   carry, counted once. Up to linearisation, the fixed-interval optimum.
//! - [`smooth`] works with any [`Estimator`], at the level of the pose:
//!   the two passes' estimates of (x, y, z, ψ) are combined by their
//!   covariances. The epoch's own ranges enter both, and errors the passes
//!   share through states not combined (biases, speed) are weighed as if
//!   independent, so it is close to, not exactly, the full smoother.
//!
//! The backward pass runs the estimator on the events in reverse order with
//! negated times, so the motion runs backwards and every model applies
//! unchanged. That is exact when flight times are negligible (radio
//! ranging); with ultrasound the backward pass would place each arrival
//! twice its flight time off, so use these for radio logs only.

use std::ops::Range;

use nalgebra::{DMatrix, DVector, Matrix4, Point3, Vector4};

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
    /// estimator's `update` reported an error for them).
    pub refused: (usize, usize),
    /// Epochs at which the two passes disagreed beyond their covariances
    /// (the χ² of their difference above the value chance exceeds once in
    /// a thousand) and the forward estimate was kept: a few in a thousand
    /// by chance; many say the model does not fit the log (a wrong motion
    /// model, range errors that wander unmodelled). A smoother that kept
    /// such combinations could be worse than the filter. Epochs whose
    /// combination was not finite (spreads too far apart) count here too.
    pub disagreements: usize,
    /// Epochs both passes estimated.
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
            "{} epoch estimates; the passes disagreed at {} of {} epochs",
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
struct Merge {
    estimates: Vec<PoseEstimate>,
    forward: Vec<(usize, PoseEstimate)>,
    disagreements: usize,
}

impl Merge {
    /// An epoch only one pass estimated.
    fn single(&mut self, estimate: PoseEstimate) {
        self.estimates.push(estimate);
    }

    /// An epoch both estimated: the combination (the forward estimate when
    /// they disagreed) and the forward estimate.
    fn both(&mut self, combined: PoseEstimate, forward: PoseEstimate, agreed: bool) {
        self.forward.push((self.estimates.len(), forward));
        self.estimates.push(combined);
        self.disagreements += usize::from(!agreed);
    }

    fn finish(mut self, refused: (usize, usize)) -> Smoothed {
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

/// Whether two passes' states agree (see [`agree`]) on the `active` slots
/// whose errors they do not share (a pair bias's prior is in both), given
/// their `difference` there.
fn states_agree(
    f: &StateEstimate,
    b: &StateEstimate,
    roles: &[SlotRole],
    active: &[usize],
    difference: &DVector<f64>,
) -> bool {
    let own: Vec<usize> = (0..active.len())
        .filter(|&i| roles[active[i]].shared_prior.is_none())
        .collect();
    let d = DVector::from_fn(own.len(), |i, _| difference[own[i]]);
    let s = DMatrix::from_fn(own.len(), own.len(), |i, j| {
        let (k, l) = (active[own[i]], active[own[j]]);
        f.covariance[(k, l)] + b.covariance[(k, l)]
    });
    agree(&d, &s)
}

/// Whether the difference `d` between two independent estimates agrees
/// with the covariance `s` of that difference: `dᵀ s⁻¹ d` below the χ²
/// quantile that chance exceeds once in a thousand for `d`'s length
/// ([`chi_square_quantile`]). A singular `s` agrees: nothing to test
/// against.
fn agree(d: &DVector<f64>, s: &DMatrix<f64>) -> bool {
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

/// Smooths `events` (in time order) with estimators made by `make`: one
/// runs forward, one on the time-reversed events, and their estimates at the
/// end of each epoch are combined by their covariances. An epoch that only
/// one pass estimated keeps that estimate; estimates without a covariance
/// are averaged with equal weight.
///
/// Exact only when flight times are negligible (radio ranging): the
/// backward pass negates emission times, which with ultrasound would place
/// each arrival twice its flight time off.
///
/// ```
/// use usat::{TightEkf, TightEkfConfig};
/// use usat::sim::Scenario;
/// use usat::track::smooth;
/// let mut scenario = Scenario::paper(0.5);
/// scenario.speed_of_sound = 299_792_458.0; // radio: no time of flight to speak of
/// let config = TightEkfConfig { speed_of_sound: scenario.speed_of_sound, estimate_alpha: false, ..TightEkfConfig::default() };
/// let events: Vec<_> = scenario.simulate(1)?.map(|f| f.event).collect();
/// let smoothed = smooth(&events, || TightEkf::new(config, &scenario.transmitters, scenario.body.clone()))?;
/// assert!(!smoothed.estimates.is_empty());
/// # Ok::<(), usat::Error>(())
/// ```
///
/// # Errors
/// [`Error::NonIncreasingTime`] for events out of time order; those of
/// `make`.
pub fn smooth<E: Estimator>(
    events: &[MeasurementEvent],
    make: impl Fn() -> Result<E>,
) -> Result<Smoothed> {
    smooth_inputs(&ranges_of(events), make)
}

/// [`smooth`] of a log of every input kind (ranges and the robot's own
/// sensors, in time order): each epoch's estimate counts the sensor
/// readings since the previous epoch, which the backward pass takes
/// reversed (rates negated). Readings after the last epoch give none.
///
/// # Errors
/// As [`smooth`].
pub fn smooth_inputs<E: Estimator>(
    inputs: &[Input],
    make: impl Fn() -> Result<E>,
) -> Result<Smoothed> {
    let events = inputs;
    check_order(events)?;
    let epochs = epochs(events);
    let (forward, refused_forward) = epoch_estimates(&mut make()?, events, &epochs, false);
    let (mut backward, refused_backward) = epoch_estimates(&mut make()?, events, &epochs, true);
    backward.reverse();
    // Both lists are in forward time order now, keyed by epoch time.
    let mut merge = Merge::default();
    let (mut f, mut b) = (
        forward.into_iter().peekable(),
        backward.into_iter().peekable(),
    );
    // Each estimate is labelled with its epoch's emission time: the two
    // passes' own times differ by the flights (the forward pass is at the
    // epoch's last reception, the backward one before its emission).
    let at = |time: f64, e: PoseEstimate| PoseEstimate { time, ..e };
    loop {
        match (f.peek(), b.peek()) {
            (None, None) => break,
            (Some(&(tf, ef)), None) => {
                merge.single(at(tf, ef));
                f.next();
            }
            (None, Some(&(tb, eb))) => {
                merge.single(at(-tb, eb));
                b.next();
            }
            (Some(&(tf, ef)), Some(&(tb, eb))) => {
                let tb = -tb;
                if tf < tb {
                    merge.single(at(tf, ef));
                    f.next();
                } else if tb < tf {
                    merge.single(at(tb, eb));
                    b.next();
                } else {
                    let (combined, agreed) = combine(&ef, &eb);
                    merge.both(at(tf, combined), at(tf, ef), agreed);
                    f.next();
                    b.next();
                }
            }
        }
    }
    Ok(merge.finish((refused_forward, refused_backward)))
}

/// What the whole-state smoother [`smooth_states`] needs of a filter: its
/// state predicted to any time without a measurement, and what each state
/// is (an angle, a rate that changes sign when time runs backwards, a state
/// both passes start from the same prior).
pub trait Reversible: Estimator + Clone {
    /// The whole state, its covariance and time, predicted by the motion
    /// model to `time` without any measurement (a time before the
    /// filter's is taken as the filter's); `None` before the first fix, and
    /// when the filter cannot predict that far (a gap longer than its model
    /// bridges, a prediction that is not finite).
    fn predicted_state(&self, time: f64) -> Option<StateEstimate>;

    /// What state `slot` is.
    fn slot_role(&self, slot: usize) -> SlotRole;

    /// The propagation speed the ranges were made with, m/s: a backward
    /// pass is exact only when flights are instantaneous by comparison.
    fn propagation_speed(&self) -> f64;

    /// The filter as [`smooth_states`] runs its backward pass: one Gaussian
    /// track. A filter that mixes several tracks (the tight filter's
    /// [`motion_mix`](crate::TightEkfConfig::motion_mix)) gives the mix up;
    /// by default the filter as it is. The forward pass is the filter as
    /// made, so that where the passes disagree the estimate kept is the
    /// filter's own.
    #[must_use]
    fn single_track(self) -> Self {
        self
    }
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

/// The slowest propagation speed, m/s, at which [`smooth_states`] runs: a
/// million metres a second makes a 10 m flight 10 µs, which at robot speeds
/// moves the robot by micrometres. Radio ranging (the speed of light)
/// qualifies; ultrasound (about 343 m/s) does not.
pub const MIN_REVERSIBLE_SPEED: f64 = 1e6;

/// More states than any filter here holds.
const MAX_STATE_LEN: usize = 64;

/// The events per epoch of the tight smoother's replays: a chunk's backward
/// predictions are held at once, so memory stays bounded however long the log.
const CHUNK: usize = 256;

/// The full two-filter smoother of a [`Reversible`] filter such as
/// [`TightEkf`](crate::TightEkf): like [`smooth`], but at each epoch the
/// forward filter's whole state (pose, speed, yaw rate, sideslip, pair
/// biases) is combined with the backward pass's *prediction*
/// to that epoch from the later ones, so no range enters twice, and the pair
/// biases' stationary prior, which both passes carry, is counted once. For
/// a linear model this is the optimal fixed-interval smoother; here it is
/// that up to linearisation. The errors of the two passes, correlated
/// through the biases they share, are then weighed correctly, which the
/// pose-level combination of [`smooth`] cannot do.
///
/// The backward pass is run twice (once to leave a checkpoint every 256
/// epochs, then chunk by chunk beside the forward pass), so memory stays
/// at a few megabytes whatever the log's length. Radio logs only, as
/// [`smooth`].
///
/// ```
/// use usat::{TightEkf, TightEkfConfig};
/// use usat::sim::Scenario;
/// use usat::track::smooth_states;
/// let mut scenario = Scenario::paper(0.5);
/// scenario.speed_of_sound = 299_792_458.0;
/// let config = TightEkfConfig { speed_of_sound: scenario.speed_of_sound, estimate_alpha: false, ..TightEkfConfig::default() };
/// let events: Vec<_> = scenario.simulate(1)?.map(|f| f.event).collect();
/// let smoothed = smooth_states(&events, || TightEkf::new(config, &scenario.transmitters, scenario.body.clone()))?;
/// assert!(!smoothed.estimates.is_empty());
/// # Ok::<(), usat::Error>(())
/// ```
///
/// # Errors
/// [`Error::NonIncreasingTime`] for events out of time order; those of
/// `make`; [`Error::NotReversible`] when the filter's propagation
/// speed is below [`MIN_REVERSIBLE_SPEED`] (ultrasound: the backward pass
/// would be off by twice each flight time).
pub fn smooth_states<F: Reversible>(
    events: &[MeasurementEvent],
    make: impl Fn() -> Result<F>,
) -> Result<Smoothed> {
    smooth_states_inputs(&ranges_of(events), make)
}

/// [`smooth_states`] of a log of every input kind, as [`smooth_inputs`].
///
/// # Errors
/// As [`smooth_states`].
pub fn smooth_states_inputs<F: Reversible>(
    inputs: &[Input],
    make: impl Fn() -> Result<F>,
) -> Result<Smoothed> {
    let events = inputs;
    check_order(events)?;
    let epochs = epochs(events);
    let backward = make()?.single_track();
    let speed = backward.propagation_speed();
    if speed < MIN_REVERSIBLE_SPEED {
        return Err(Error::NotReversible {
            speed,
            min: MIN_REVERSIBLE_SPEED,
        });
    }
    // Every state's role, up to the longest state the filter holds.
    let roles: Vec<SlotRole> = (0..MAX_STATE_LEN).map(|k| backward.slot_role(k)).collect();
    let (checkpoints, refused_backward) = backward_checkpoints(backward, events, &epochs);

    let mut forward = make()?;
    let mut refused_forward = 0;
    let mut merge = Merge::default();
    let mut predictions = Vec::with_capacity(CHUNK);
    // The forward filter's time at its last estimate (see `epoch_estimates`).
    let mut last = f64::NEG_INFINITY;
    for (c, mut backward) in checkpoints.into_iter().enumerate() {
        let chunk = &epochs[c * CHUNK..((c + 1) * CHUNK).min(epochs.len())];
        predictions.clear();
        for epoch in chunk.iter().rev() {
            let time = epoch_time(events, epoch);
            let prediction = backward
                .predicted_state(-time)
                .map(|b| reversed_state(b, &roles));
            let (fused, _) = fuse_epoch(&mut backward, backward_events(events, epoch));
            predictions.push((prediction, fused));
        }
        predictions.reverse();
        for (epoch, (prediction, fused_backward)) in chunk.iter().zip(predictions.drain(..)) {
            let (fused, refused) = fuse_epoch(&mut forward, events[epoch.clone()].iter().copied());
            refused_forward += refused;
            let filtered = forward
                .predicted_state(f64::NEG_INFINITY)
                .filter(|f| fused && f.time > last);
            if let Some(f) = &filtered {
                last = f.time;
            }
            // Labelled with the epoch's time, as `smooth` does: the forward
            // state is at the epoch's last reception, the backward one at
            // its emission.
            let time = epoch_time(events, epoch);
            let at = |state: &StateEstimate| PoseEstimate {
                time,
                ..pose_estimate(state)
            };
            match (filtered, prediction) {
                (Some(f), Some(b)) => {
                    let (combined, agreed) = combine_states(&f, &b, &roles);
                    merge.both(at(&combined), at(&f), agreed);
                }
                (Some(f), None) => merge.single(at(&f)),
                // An epoch only the backward pass took (the forward one lost
                // track): its prediction, which lacks the epoch's own ranges.
                (None, Some(b)) if fused_backward => merge.single(at(&b)),
                _ => {}
            }
        }
    }
    Ok(merge.finish((refused_forward, refused_backward)))
}

/// Runs the backward pass over every epoch, leaving a copy of itself
/// before the last epoch of each chunk (`checkpoints[c]` has fused every
/// epoch after chunk c), and counts the events it refused.
fn backward_checkpoints<F: Reversible>(
    mut backward: F,
    events: &[Input],
    epochs: &[Range<usize>],
) -> (Vec<F>, usize) {
    let mut refused = 0;
    let mut checkpoints = Vec::with_capacity(epochs.len().div_ceil(CHUNK));
    for (k, epoch) in epochs.iter().enumerate().rev() {
        if k % CHUNK == CHUNK - 1 || k + 1 == epochs.len() {
            checkpoints.push(backward.clone());
        }
        refused += fuse_epoch(&mut backward, backward_events(events, epoch)).1;
    }
    checkpoints.reverse();
    (checkpoints, refused)
}

/// The events as inputs.
fn ranges_of(events: &[MeasurementEvent]) -> Vec<Input> {
    events.iter().copied().map(Input::Ranges).collect()
}

/// `Ok` when the inputs' times never decrease: each pass must see its
/// inputs in order, and every estimate is keyed by its epoch's time.
fn check_order(inputs: &[Input]) -> Result<()> {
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
fn epochs(inputs: &[Input]) -> Vec<Range<usize>> {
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
fn epoch_time(inputs: &[Input], epoch: &Range<usize>) -> f64 {
    inputs[epoch.end - 1].time()
}

/// Feeds one epoch's inputs; whether any of its ranges was fused, and how
/// many inputs were refused (kinds the estimator does not take are left
/// out, not refused).
fn fuse_epoch<E: Estimator>(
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

/// A backward-pass state in forward time: the motion runs the other way, so
/// the rates (speed and yaw rate, or the holonomic model's two velocities)
/// change sign.
fn reversed_state(mut state: StateEstimate, roles: &[SlotRole]) -> StateEstimate {
    for k in 0..state.mean.len() {
        if roles.get(k).is_some_and(|r| r.reverses) {
            state.mean[k] = -state.mean[k];
            state.covariance.row_mut(k).neg_mut();
            state.covariance.column_mut(k).neg_mut();
        }
    }
    state.time = -state.time;
    state
}

/// The pose part of a whole state.
fn pose_estimate(state: &StateEstimate) -> PoseEstimate {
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

/// The smoothed state from the forward filter's `f` and the backward pass's
/// prediction `b` (in forward time) of one epoch: in information form,
/// `Y = Y_f + Y_b − Π⁻¹` and `Y x = Y_f x_f + Y_b x_b`, with Π the prior
/// both passes carry (the pair biases', zero mean: see
/// [`SlotRole::shared_prior`]), counted once. States either holds fixed (a
/// known height, an unestimated α) keep the forward value. Falls back to
/// the forward estimate if a covariance is not positive definite.
fn combine_states(
    f: &StateEstimate,
    b: &StateEstimate,
    roles: &[SlotRole],
) -> (StateEstimate, bool) {
    let len = f.mean.len().min(b.mean.len()).min(roles.len());
    let active: Vec<usize> = (0..len)
        .filter(|&k| f.covariance[(k, k)] > 0.0 && b.covariance[(k, k)] > 0.0)
        .collect();
    let m = active.len();
    let block = |p: &DMatrix<f64>| DMatrix::from_fn(m, m, |i, j| p[(active[i], active[j])]);
    let (Some(pf), Some(pb)) = (
        block(&f.covariance).cholesky(),
        block(&b.covariance).cholesky(),
    ) else {
        return (f.clone(), true);
    };
    let (yf, yb) = (pf.inverse(), pb.inverse());
    let difference = DVector::from_fn(m, |i, _| {
        let k = active[i];
        let d = b.mean[k] - f.mean[k];
        if roles[k].angle { wrap_angle(d) } else { d }
    });
    if !states_agree(f, b, roles, &active, &difference) {
        return (f.clone(), false);
    }
    // Relative to x_f: Y (x − x_f) = Y_b (x_b − x_f) + Π⁻¹ x_f.
    let mut information = &yf + &yb;
    let mut rhs = &yb * &difference;
    let plain = (information.clone(), rhs.clone());
    for (i, &k) in active.iter().enumerate() {
        if let Some(variance) = roles[k].shared_prior {
            information[(i, i)] -= 1.0 / variance;
            rhs[i] += f.mean[k] / variance;
        }
    }
    let Some(solved) = information.cholesky().or_else(|| {
        rhs = plain.1.clone();
        plain.0.cholesky()
    }) else {
        return (f.clone(), true);
    };
    let delta = solved.solve(&rhs);
    let covariance = solved.inverse();
    if !(delta.iter().chain(covariance.iter()).all(|v| v.is_finite())) {
        // Information too large or too small to combine: keep the filter's.
        return (f.clone(), false);
    }
    let mut smoothed = StateEstimate {
        covariance: DMatrix::zeros(f.mean.len(), f.mean.len()),
        ..f.clone()
    };
    for (i, &k) in active.iter().enumerate() {
        smoothed.mean[k] += delta[i];
        for (j, &l) in active.iter().enumerate() {
            // The inverse of a Cholesky factorisation is symmetric only to
            // rounding; the crate's covariances are exactly symmetric.
            smoothed.covariance[(k, l)] = 0.5 * (covariance[(i, j)] + covariance[(j, i)]);
        }
    }
    (smoothed, true)
}

/// The estimator's estimate after each epoch it fused anything of (a
/// refused event keys no epoch, so the keys keep increasing), keyed by the
/// epoch's emission time as the pass sees it, and the events it refused.
/// The backward pass takes the epochs last first, as [`backward_events`].
fn epoch_estimates<E: Estimator>(
    estimator: &mut E,
    events: &[Input],
    epochs: &[Range<usize>],
    backward: bool,
) -> (Vec<(f64, PoseEstimate)>, usize) {
    let mut out = Vec::with_capacity(epochs.len());
    let mut refused = 0;
    // The pass's own time of its last estimate: an epoch that leaves it
    // unchanged (every range gated out, say) has no estimate of its own.
    let mut last = f64::NEG_INFINITY;
    let mut take = |epoch: &Range<usize>| {
        let time = epoch_time(events, epoch);
        let (fused, refused_here) = if backward {
            fuse_epoch(estimator, backward_events(events, epoch))
        } else {
            fuse_epoch(estimator, events[epoch.clone()].iter().copied())
        };
        refused += refused_here;
        if let Some(estimate) = estimator.estimate().filter(|e| fused && e.time > last) {
            last = estimate.time;
            out.push((if backward { -time } else { time }, estimate));
        }
    };
    if backward {
        epochs.iter().rev().for_each(&mut take);
    } else {
        epochs.iter().for_each(&mut take);
    }
    (out, refused)
}

/// The events of `epoch` as a backward pass sees them: last first, with
/// negated times, so the motion runs backwards.
fn backward_events<'a>(
    events: &'a [Input],
    epoch: &Range<usize>,
) -> impl Iterator<Item = Input> + 'a {
    events[epoch.clone()].iter().rev().map(Input::time_reversed)
}

/// The covariance-weighted combination of two independent estimates of one
/// pose (headings combined on the circle).
fn combine(a: &PoseEstimate, b: &PoseEstimate) -> (PoseEstimate, bool) {
    let mean = |e: &PoseEstimate| {
        let p = e.pose.position;
        Vector4::new(p.x, p.y, p.z, e.pose.heading)
    };
    let (xa, xb) = (mean(a), mean(b));
    let mut difference = xb - xa;
    difference[3] = wrap_angle(difference[3]);
    let equal = Matrix4::identity();
    let (pa, pb) = (a.covariance.unwrap_or(equal), b.covariance.unwrap_or(equal));
    if let (Some(ca), Some(cb)) = (a.covariance, b.covariance) {
        // The passes share the epoch's own ranges, so `Pa + Pb` overstates
        // the spread of their difference: the test errs toward agreeing.
        let tested: Vec<usize> = (0..4).filter(|&k| ca[(k, k)] + cb[(k, k)] > 0.0).collect();
        let d = DVector::from_fn(tested.len(), |i, _| difference[tested[i]]);
        let s = DMatrix::from_fn(tested.len(), tested.len(), |i, j| {
            let (k, l) = (tested[i], tested[j]);
            ca[(k, l)] + cb[(k, l)]
        });
        if !agree(&d, &s) {
            return (*a, false);
        }
    }
    // x = xa + Pa (Pa + Pb)⁻¹ (xb − xa), P = Pa − Pa (Pa + Pb)⁻¹ Pa. A state
    // both hold fixed (a known height) has zero variance in the sum: a tiny
    // ridge keeps the inverse, and its difference is zero anyway.
    let sum = pa + pb;
    let ridge = 1e-12 * sum.trace().max(f64::MIN_POSITIVE);
    let Some(inverse) = (sum + Matrix4::identity() * ridge).try_inverse() else {
        return (*a, true);
    };
    let gain = pa * inverse;
    let x = xa + gain * difference;
    let p = pa - gain * pa;
    if !(x.iter().chain(p.iter()).all(|v| v.is_finite())) {
        // Spreads too far apart to combine: keep the forward estimate.
        return (*a, false);
    }
    let covariance =
        (a.covariance.is_some() || b.covariance.is_some()).then(|| 0.5 * (p + p.transpose()));
    let combined = PoseEstimate {
        time: a.time,
        pose: Pose {
            position: Point3::new(x[0], x[1], x[2]),
            heading: wrap_angle(x[3]),
        },
        covariance,
    };
    (combined, true)
}

#[cfg(test)]
mod tests {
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
