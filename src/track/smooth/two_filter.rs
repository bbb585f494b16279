//! The two-filter smoother on a filter's whole state: at each epoch the
//! forward filter's state and a time-reversed pass's prediction to it from
//! the later epochs (disjoint data) are combined in information form, with
//! the pair biases' prior, which both passes carry, counted once. Up to
//! linearisation, the fixed-interval optimum; radio logs only (the
//! backward pass negates emission times).

use nalgebra::{DMatrix, DVector};

use super::pose_level::backward_events;
use super::{
    Merge, Reversible, SlotRole, Smoothed, agree, check_order, epoch_time, epochs, fuse_epoch,
    pose_estimate, ranges_of,
};
use crate::error::{Error, Result};
use crate::estimator::PoseEstimate;
use crate::event::MeasurementEvent;
use crate::geometry::wrap_angle;
use crate::input::Input;
use crate::track::StateEstimate;
use std::ops::Range;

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
/// [`TightEkf`](crate::TightEkf): like [`smooth`](super::smooth), but at each epoch the
/// forward filter's whole state (pose, speed, yaw rate, sideslip, pair
/// biases) is combined with the backward pass's *prediction*
/// to that epoch from the later ones, so no range enters twice, and the pair
/// biases' stationary prior, which both passes carry, is counted once. For
/// a linear model this is the optimal fixed-interval smoother; here it is
/// that up to linearisation. The errors of the two passes, correlated
/// through the biases they share, are then weighed correctly, which the
/// pose-level combination of [`smooth`](super::smooth) cannot do.
///
/// The backward pass is run twice (once to leave a checkpoint every 256
/// epochs, then chunk by chunk beside the forward pass), so memory stays
/// at a few megabytes whatever the log's length. Radio logs only, as
/// [`smooth`](super::smooth).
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

/// [`smooth_states`] of a log of every input kind, as [`smooth_inputs`](super::smooth_inputs).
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
    // The forward filter's time at its last estimate (see `epoch_estimates`).
    let mut last = f64::NEG_INFINITY;
    for (c, backward) in checkpoints.into_iter().enumerate() {
        let chunk = &epochs[c * CHUNK..((c + 1) * CHUNK).min(epochs.len())];
        let predictions = chunk_predictions(backward, events, chunk, &roles);
        for (epoch, (prediction, fused_backward)) in chunk.iter().zip(predictions) {
            let (fused, refused) = fuse_epoch(&mut forward, events[epoch.clone()].iter().copied());
            refused_forward += refused;
            let filtered = forward
                .predicted_state(f64::NEG_INFINITY)
                .filter(|f| fused && f.time > last);
            if let Some(f) = &filtered {
                last = f.time;
            }
            let time = epoch_time(events, epoch);
            merge_epoch(
                &mut merge,
                time,
                filtered,
                prediction,
                fused_backward,
                &roles,
            );
        }
    }
    merge.floor_height(forward.height_floor());
    Ok(merge.finish((refused_forward, refused_backward)))
}

/// The backward pass's prediction to each epoch of `chunk` (in forward
/// time) before it fuses that epoch, and whether it then fused any of its
/// ranges, run from `backward` (its checkpoint after the chunk).
fn chunk_predictions<F: Reversible>(
    mut backward: F,
    events: &[Input],
    chunk: &[Range<usize>],
    roles: &[SlotRole],
) -> Vec<(Option<StateEstimate>, bool)> {
    let mut predictions = Vec::with_capacity(chunk.len());
    for epoch in chunk.iter().rev() {
        let time = epoch_time(events, epoch);
        let prediction = backward
            .predicted_state(-time)
            .map(|b| reversed_state(b, roles));
        let (fused, _) = fuse_epoch(&mut backward, backward_events(events, epoch));
        predictions.push((prediction, fused));
    }
    predictions.reverse();
    predictions
}

/// One epoch of the two passes into `merge`: their combination where both
/// estimated, else the one that did. Labelled with the epoch's `time`, as
/// `smooth` does: the forward state is at the epoch's last reception, the
/// backward one at its emission.
fn merge_epoch(
    merge: &mut Merge,
    time: f64,
    filtered: Option<StateEstimate>,
    prediction: Option<StateEstimate>,
    fused_backward: bool,
    roles: &[SlotRole],
) {
    let at = |state: &StateEstimate| PoseEstimate {
        time,
        ..pose_estimate(state)
    };
    match (filtered, prediction) {
        (Some(f), Some(b)) => {
            let (combined, agreed) = combine_states(&f, &b, roles);
            merge.both(at(&combined), at(&f), agreed);
        }
        (Some(f), None) => merge.single(at(&f)),
        // An epoch only the backward pass took (the forward one lost
        // track): its prediction, which lacks the epoch's own ranges.
        (None, Some(b)) if fused_backward => merge.single(at(&b)),
        _ => {}
    }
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

/// A backward-pass state in forward time: the motion runs the other way, so
/// the rates (speed and yaw rate, or the holonomic model's two velocities)
/// change sign.
pub(super) fn reversed_state(mut state: StateEstimate, roles: &[SlotRole]) -> StateEstimate {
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

/// The smoothed state from the forward filter's `f` and the backward pass's
/// prediction `b` (in forward time) of one epoch: in information form,
/// `Y = Y_f + Y_b − Π⁻¹` and `Y x = Y_f x_f + Y_b x_b`, with Π the prior
/// both passes carry (the pair biases', zero mean: see
/// [`SlotRole::shared_prior`]), counted once. States either holds fixed (a
/// known height, an unestimated α) keep the forward value. Falls back to
/// the forward estimate if a covariance is not positive definite.
pub(super) fn combine_states(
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
    (spread_over(f, &active, &delta, &covariance), true)
}

/// `f` moved by `delta` on the `active` slots, with `covariance` there
/// (symmetrised) and none elsewhere (the states either pass held fixed).
fn spread_over(
    f: &StateEstimate,
    active: &[usize],
    delta: &DVector<f64>,
    covariance: &DMatrix<f64>,
) -> StateEstimate {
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
    smoothed
}
