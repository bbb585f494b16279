//! Rauch–Tung–Striebel smoothing over the forward pass's own steps
//! (docs/maths.md §10.7a): the filter runs forward once; each input that
//! moved its state leaves a step (the state after it, and the prediction
//! and Jacobian that led to it from the state before), and the steps are
//! run back from the last:
//!
//! `C = P_k Fᵀ P⁻_{k+1}⁻¹`, `x̂_k = x_k + C (x̂_{k+1} − x⁻_{k+1})`,
//! `P̂_k = P_k + C (P̂_{k+1} − P⁻_{k+1}) Cᵀ`.
//!
//! No filter runs backwards in time, so ultrasound smooths as radio does.
//! Memory stays bounded however long the log: the forward pass leaves a
//! copy of the filter every [`CHUNK`] inputs, and the steps are made again
//! chunk by chunk from those copies, last chunk first, as the backward run
//! reaches them.

use nalgebra::DMatrix;

use super::{
    Merge, SlotRole, Smoothable, Smoothed, agree, check_order, epochs, pose_estimate, ranges_of,
};
use crate::error::Result;
use crate::estimator::PoseEstimate;
use crate::event::MeasurementEvent;
use crate::geometry::wrap_angle;
use crate::input::Input;
use crate::track::StateEstimate;

/// Inputs between the forward pass's copies of the filter.
const CHUNK: usize = 512;

/// More states than any filter here holds.
const MAX_STATE_LEN: usize = 64;

/// The state before a step predicted to its time, and that prediction's
/// Jacobian.
type Prior = (StateEstimate, DMatrix<f64>);

/// What one input that moved the filter's state left.
struct Step {
    /// The input's index in the log.
    input: usize,
    /// Whether the input was a firing's ranges.
    ranges: bool,
    /// The state after it.
    filtered: StateEstimate,
    /// The state before it predicted to `filtered`'s time, and that
    /// prediction's Jacobian; `None` where the filter's track does not
    /// continue the one before (a start, a restart, a switch of track).
    prior: Option<Prior>,
}

/// Smooths `events` (in time order) with the filter `make` gives, run as
/// one Gaussian track ([`Smoothable::single_track`]), by
/// Rauch–Tung–Striebel over its forward pass: every epoch (events sharing
/// an emission time) the filter estimated gets the estimate of the whole
/// log, at the time of the filter's state after the epoch (for ultrasound,
/// its first reception; for radio, the emission). Where the smoothed state
/// disagrees with the filter's beyond what smoothing can change
/// (`x̂ − x` against `P − P̂`), the filter's estimate is kept; where more
/// than [`MAX_DISAGREEMENT`](super::MAX_DISAGREEMENT) of the epochs do, the
/// filter's estimates are given throughout ([`Smoothed::fell_back`]).
///
/// ```
/// use usat::{TightEkf, TightEkfConfig};
/// use usat::sim::Scenario;
/// use usat::track::smooth_rts;
/// let scenario = Scenario::paper(0.5); // ultrasound
/// let events: Vec<_> = scenario.simulate(1)?.map(|f| f.event).collect();
/// let make = || TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone());
/// let smoothed = smooth_rts(&events, make)?;
/// assert!(!smoothed.estimates.is_empty() && !smoothed.fell_back);
/// # Ok::<(), usat::Error>(())
/// ```
///
/// # Errors
/// [`Error::NonIncreasingTime`](crate::Error::NonIncreasingTime) for
/// events out of time order; those of `make`.
pub fn smooth_rts<F: Smoothable>(
    events: &[MeasurementEvent],
    make: impl Fn() -> Result<F>,
) -> Result<Smoothed> {
    smooth_rts_inputs(&ranges_of(events), make)
}

/// [`smooth_rts`] of a log of every input kind (ranges and the robot's
/// own sensors, in time order): every reading is a step of its own.
///
/// # Errors
/// As [`smooth_rts`].
pub fn smooth_rts_inputs<F: Smoothable>(
    inputs: &[Input],
    make: impl Fn() -> Result<F>,
) -> Result<Smoothed> {
    check_order(inputs)?;
    let epochs = epochs(inputs);
    let mut forward = make()?.single_track();
    let roles: Vec<SlotRole> = (0..MAX_STATE_LEN).map(|k| forward.slot_role(k)).collect();
    // The forward pass, leaving a copy of the filter every CHUNK inputs.
    let mut copies = Vec::with_capacity(inputs.len().div_ceil(CHUNK));
    let mut refused = 0;
    for (j, input) in inputs.iter().enumerate() {
        if j % CHUNK == 0 {
            copies.push(forward.clone());
        }
        refused += usize::from(forward.accepts(input.kind()) && forward.push(input).is_err());
    }
    // Back through the chunks, last first: each made again from its copy.
    let mut merge = Vec::with_capacity(epochs.len());
    let mut later: Option<(StateEstimate, Option<Prior>)> = None;
    let mut epoch = epochs.len();
    for (c, copy) in copies.into_iter().enumerate().rev() {
        let chunk = c * CHUNK..((c + 1) * CHUNK).min(inputs.len());
        for step in steps(copy, inputs, chunk).into_iter().rev() {
            let smoothed = match &later {
                Some((next, Some((predicted, jacobian)))) => {
                    rts_step(&step.filtered, predicted, jacobian, next, &roles)
                        .unwrap_or_else(|| step.filtered.clone())
                }
                _ => step.filtered.clone(),
            };
            // The epochs this step ends (their last input at or after it,
            // before the next step's).
            while epoch > 0 && epochs[epoch - 1].end > step.input {
                epoch -= 1;
                let range = &epochs[epoch];
                if step.ranges && range.contains(&step.input) {
                    merge.push(epoch_estimate(&step.filtered, &smoothed));
                }
            }
            later = Some((smoothed, step.prior));
        }
    }
    merge.reverse();
    let mut out = Merge::default();
    for (smoothed, filtered, agreed) in merge {
        out.both(smoothed, filtered, agreed);
    }
    out.floor_height(forward.height_floor());
    Ok(out.finish((refused, 0)))
}

/// The steps of the inputs in `chunk`, run from `filter` (the forward
/// pass's copy at the chunk's start).
fn steps<F: Smoothable>(
    mut filter: F,
    inputs: &[Input],
    chunk: std::ops::Range<usize>,
) -> Vec<Step> {
    let mut steps = Vec::with_capacity(chunk.len());
    for j in chunk {
        let input = &inputs[j];
        if !filter.accepts(input.kind()) {
            continue;
        }
        let before = filter.clone();
        if filter.push(input).is_err() {
            continue;
        }
        let Some(filtered) = filter.predicted_state(f64::NEG_INFINITY) else {
            continue;
        };
        let before_state = before.predicted_state(f64::NEG_INFINITY);
        if before_state.as_ref() == Some(&filtered) {
            // Nothing fused (a reading before the start, a range gated out).
            continue;
        }
        let prior = (before.lineage() == filter.lineage() && before_state.is_some())
            .then(|| {
                let predicted = before.predicted_state(filtered.time)?;
                let jacobian = before.transition(filtered.time)?;
                Some((predicted, jacobian))
            })
            .flatten()
            .filter(|(predicted, _)| updated_from(predicted, &filtered));
        steps.push(Step {
            input: j,
            ranges: matches!(input, Input::Ranges(_)),
            filtered,
            prior,
        });
    }
    steps
}

/// Whether `filtered` can be `predicted` updated by measurements: no
/// variance grew. A filter that widened its prior first (a manoeuvre, a
/// hold at rest let go) did so for a motion change its model does not
/// foresee, and the smoother must not carry what came after back across it
/// by that model.
fn updated_from(predicted: &StateEstimate, filtered: &StateEstimate) -> bool {
    let (p, f) = (&predicted.covariance, &filtered.covariance);
    p.nrows() == f.nrows() && (0..p.nrows()).all(|k| f[(k, k)] <= p[(k, k)] * (1.0 + 1e-9))
}

/// One epoch's smoothed and filtered estimates, at the time of the state
/// (an ultrasonic firing's first reception, not its emission), and
/// whether they agree: `x̂ − x` of the pose against `P − P̂`, which it
/// should be distributed by (the smoothed error is orthogonal to the
/// difference).
fn epoch_estimate(
    filtered: &StateEstimate,
    smoothed: &StateEstimate,
) -> (PoseEstimate, PoseEstimate, bool) {
    let at = pose_estimate;
    let pose: Vec<usize> = (0..4)
        .filter(|&k| filtered.covariance[(k, k)] - smoothed.covariance[(k, k)] > 0.0)
        .collect();
    let d = nalgebra::DVector::from_fn(pose.len(), |i, _| {
        let k = pose[i];
        let d = smoothed.mean[k] - filtered.mean[k];
        if k == 3 { wrap_angle(d) } else { d }
    });
    let s = DMatrix::from_fn(pose.len(), pose.len(), |i, j| {
        let (k, l) = (pose[i], pose[j]);
        filtered.covariance[(k, l)] - smoothed.covariance[(k, l)]
    });
    (at(smoothed), at(filtered), agree(&d, &s))
}

/// One step of the backward run: the state after step k (`filtered`), the
/// prediction from it to step k + 1 and that prediction's Jacobian, and
/// the smoothed state at k + 1 (`next`). Over the slots the prediction
/// holds uncertain (a known height, a state held at rest, are not): the
/// others keep the filter's values. `None` when the prediction's
/// covariance cannot be inverted or the result is not finite.
fn rts_step(
    filtered: &StateEstimate,
    predicted: &StateEstimate,
    jacobian: &DMatrix<f64>,
    next: &StateEstimate,
    roles: &[SlotRole],
) -> Option<StateEstimate> {
    let n = filtered.mean.len();
    if predicted.mean.len() != n || next.mean.len() != n || jacobian.nrows() != n {
        return None;
    }
    let active: Vec<usize> = (0..n)
        .filter(|&k| predicted.covariance[(k, k)] > 0.0)
        .collect();
    let m = active.len();
    let block = |p: &DMatrix<f64>| DMatrix::from_fn(m, m, |i, j| p[(active[i], active[j])]);
    let inverse = block(&predicted.covariance).cholesky()?;
    // C = P Fᵀ P⁻⁻¹ on the active columns: Cᵀ = P⁻⁻¹ (P Fᵀ)ᵀ = P⁻⁻¹ F P.
    let f_p = jacobian * &filtered.covariance;
    let rows = DMatrix::from_fn(m, n, |i, j| f_p[(active[i], j)]);
    let gain = inverse.solve(&rows).transpose();
    let angle = |k: usize| roles.get(k).is_some_and(|r| r.angle);
    let d = nalgebra::DVector::from_fn(m, |i, _| {
        let k = active[i];
        let d = next.mean[k] - predicted.mean[k];
        if angle(k) { wrap_angle(d) } else { d }
    });
    let spread = block(&next.covariance) - block(&predicted.covariance);
    let mut mean = &filtered.mean + &gain * d;
    let covariance = &filtered.covariance + &gain * spread * gain.transpose();
    for k in (0..n).filter(|&k| angle(k)) {
        mean[k] = wrap_angle(mean[k]);
    }
    let covariance = 0.5 * (&covariance + covariance.transpose());
    let finite = mean.iter().chain(covariance.iter()).all(|v| v.is_finite());
    finite.then_some(StateEstimate {
        time: filtered.time,
        mean,
        covariance,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    fn scalar(time: f64, mean: f64, variance: f64) -> StateEstimate {
        StateEstimate {
            time,
            mean: DVector::from_element(1, mean),
            covariance: DMatrix::from_element(1, 1, variance),
        }
    }

    /// A random walk (q = 1) from N(0, 1), measured z₀ = 1 and z₁ = 3 with
    /// unit noise: the batch least-squares answer is x₀ = 1 with variance
    /// 0.4 (the inverse of [[3, −1], [−1, 2]] at (0, 0)), which one
    /// backward step from the filter's x₀ = 0.5, P₀ = 0.5 must give.
    #[test]
    fn one_backward_step_is_the_batch_solution() {
        let filtered = scalar(0.0, 0.5, 0.5);
        let predicted = scalar(1.0, 0.5, 1.5);
        let next = scalar(1.0, 2.0, 0.6);
        let identity = DMatrix::identity(1, 1);
        let smoothed = rts_step(&filtered, &predicted, &identity, &next, &[]).unwrap();
        assert!((smoothed.mean[0] - 1.0).abs() < 1e-12);
        assert!((smoothed.covariance[(0, 0)] - 0.4).abs() < 1e-12);
        assert_eq!(smoothed.time, 0.0);
    }

    /// A state the prediction holds certain (a known height) keeps the
    /// filter's value; an angle's difference is taken on the circle.
    #[test]
    fn held_states_stay_and_angles_wrap() {
        let state = |mean: [f64; 2], variance: [f64; 2]| StateEstimate {
            time: 0.0,
            mean: DVector::from_column_slice(&mean),
            covariance: DMatrix::from_diagonal(&DVector::from_column_slice(&variance)),
        };
        let roles = [
            SlotRole {
                angle: true,
                ..SlotRole::default()
            },
            SlotRole::default(),
        ];
        let filtered = state([3.1, 7.0], [0.5, 0.0]);
        let predicted = state([3.1, 7.0], [1.5, 0.0]);
        // The later smoothed heading is −3.1: 0.083 rad on from 3.1.
        let next = state([-3.1, 7.0], [0.6, 0.0]);
        let identity = DMatrix::identity(2, 2);
        let s = rts_step(&filtered, &predicted, &identity, &next, &roles).unwrap();
        let step = wrap_angle(-3.1 - 3.1) / 3.0;
        assert!((wrap_angle(s.mean[0] - 3.1) - step).abs() < 1e-12);
        assert_eq!((s.mean[1], s.covariance[(1, 1)]), (7.0, 0.0));
    }

    /// A widened prior (a variance that grew in the update) is not a
    /// measurement update of the prediction.
    #[test]
    fn a_widened_prior_breaks_the_chain() {
        assert!(updated_from(&scalar(1.0, 0.0, 1.5), &scalar(1.0, 0.3, 0.6)));
        assert!(!updated_from(
            &scalar(1.0, 0.0, 1.5),
            &scalar(1.0, 0.3, 1.6)
        ));
    }
}
