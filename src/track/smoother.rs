//! Offline smoothing of a logged run: a forward and a time-reversed pass of
//! a filter, combined epoch by epoch.
//!
//! A filter's estimate at time t uses only the ranges up to t; a smoothed
//! one uses the whole log. With wandering range errors the difference is
//! large: the filter must follow each slow error for as long as it lasts,
//! while the pass from the other side sees it from its end.
//!
//! - [`smooth_tight`] is the two-filter smoother of [`TightEkf`] on its
//!   whole state: at each epoch the forward estimate and the backward pass's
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

use nalgebra::{DMatrix, DVector, Matrix4, Point3, SMatrix, SVector, Vector4};

use super::motion::{BETA, PSI, SPEED, YAW_RATE};
use super::tight::{FULL, FullState, TightEkf};

use crate::error::{Error, Result};
use crate::estimator::{Estimator, PoseEstimate};
use crate::event::MeasurementEvent;
use crate::geometry::{Pose, wrap_angle};

/// The outcome of [`smooth`].
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothed {
    /// One estimate per epoch (events sharing an emission time) that either
    /// pass estimated, in time order.
    pub estimates: Vec<PoseEstimate>,
    /// Events refused by the forward and by the backward pass (as the
    /// estimator's `update` reported an error for them).
    pub refused: (usize, usize),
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
/// Those of `make`.
pub fn smooth<E: Estimator>(
    events: &[MeasurementEvent],
    make: impl Fn() -> Result<E>,
) -> Result<Smoothed> {
    let epochs = epochs(events);
    let (forward, refused_forward) = epoch_estimates(&mut make()?, events, &epochs, false);
    let (mut backward, refused_backward) = epoch_estimates(&mut make()?, events, &epochs, true);
    backward.reverse();
    // Both lists are in forward time order now, keyed by epoch time.
    let mut estimates = Vec::with_capacity(forward.len().max(backward.len()));
    let (mut f, mut b) = (
        forward.into_iter().peekable(),
        backward.into_iter().peekable(),
    );
    loop {
        let next = match (f.peek(), b.peek()) {
            (None, None) => break,
            (Some(_), None) => f.next().map(|(_, e)| e),
            (None, Some(_)) => b.next().map(|(_, e)| reversed_back(&e)),
            (Some((tf, _)), Some((tb, _))) => {
                let (tf, tb) = (*tf, -*tb);
                if tf < tb {
                    f.next().map(|(_, e)| e)
                } else if tb < tf {
                    b.next().map(|(_, e)| reversed_back(&e))
                } else {
                    let (_, ef) = f.next().expect("peeked");
                    let (_, eb) = b.next().expect("peeked");
                    Some(combine(&ef, &reversed_back(&eb)))
                }
            }
        };
        estimates.extend(next);
    }
    Ok(Smoothed {
        estimates,
        refused: (refused_forward, refused_backward),
    })
}

/// The slowest propagation speed, m/s, at which [`smooth_tight`] runs: a
/// million metres a second makes a 10 m flight 10 µs, which at robot speeds
/// moves the robot by micrometres. Radio ranging (the speed of light)
/// qualifies; ultrasound (about 343 m/s) does not.
pub const MIN_REVERSIBLE_SPEED: f64 = 1e6;

/// The events per epoch of the tight smoother's replays: a chunk's backward
/// predictions are held at once, so memory stays bounded however long the log.
const CHUNK: usize = 256;

/// The full two-filter smoother of [`TightEkf`]: like [`smooth`], but at
/// each epoch the forward filter's whole state (pose, speed, yaw rate,
/// sideslip, pair biases) is combined with the backward pass's *prediction*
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
/// use usat::track::smooth_tight;
/// let mut scenario = Scenario::paper(0.5);
/// scenario.speed_of_sound = 299_792_458.0;
/// let config = TightEkfConfig { speed_of_sound: scenario.speed_of_sound, estimate_alpha: false, ..TightEkfConfig::default() };
/// let events: Vec<_> = scenario.simulate(1)?.map(|f| f.event).collect();
/// let smoothed = smooth_tight(&events, || TightEkf::new(config, &scenario.transmitters, scenario.body.clone()))?;
/// assert!(!smoothed.estimates.is_empty());
/// # Ok::<(), usat::Error>(())
/// ```
///
/// # Errors
/// Those of `make`; [`Error::InvalidSetting`] when the filter's propagation
/// speed is below [`MIN_REVERSIBLE_SPEED`] (ultrasound: the backward pass
/// would be off by twice each flight time).
pub fn smooth_tight(
    events: &[MeasurementEvent],
    make: impl Fn() -> Result<TightEkf>,
) -> Result<Smoothed> {
    let epochs = epochs(events);
    // The backward pass, leaving a copy of itself before the last epoch of
    // each chunk: checkpoints[c] has fused every epoch after chunk c.
    let mut backward = make()?;
    let speed = backward.propagation_speed();
    if speed < MIN_REVERSIBLE_SPEED {
        return Err(Error::InvalidSetting {
            name: "speed_of_sound (smooth_tight needs radio ranging, with negligible flight times)",
            value: speed,
        });
    }
    let mut refused_backward = 0;
    let mut checkpoints = Vec::with_capacity(epochs.len().div_ceil(CHUNK));
    for (k, epoch) in epochs.iter().enumerate().rev() {
        if k % CHUNK == CHUNK - 1 || k + 1 == epochs.len() {
            checkpoints.push(backward.clone());
        }
        refused_backward += fuse_epoch(&mut backward, backward_events(events, epoch)).1;
    }
    checkpoints.reverse();

    let mut forward = make()?;
    let mut refused_forward = 0;
    let mut estimates = Vec::with_capacity(epochs.len());
    let mut predictions = Vec::with_capacity(CHUNK);
    for (c, mut backward) in checkpoints.into_iter().enumerate() {
        let chunk = &epochs[c * CHUNK..((c + 1) * CHUNK).min(epochs.len())];
        predictions.clear();
        for epoch in chunk.iter().rev() {
            let time = events[epoch.start].emitted_at;
            let prediction = backward.full_state_at(-time).map(reversed_state);
            let (fused, _) = fuse_epoch(&mut backward, backward_events(events, epoch));
            predictions.push((prediction, fused));
        }
        predictions.reverse();
        for (epoch, (prediction, fused_backward)) in chunk.iter().zip(predictions.drain(..)) {
            let (fused, refused) = fuse_epoch(&mut forward, events[epoch.clone()].iter().copied());
            refused_forward += refused;
            let filtered = forward.full_state().filter(|_| fused);
            let estimate = match (filtered, prediction) {
                (Some(f), Some(b)) => {
                    let smoothed = combine_states(&f, &b, forward.bias_prior());
                    pose_estimate(&smoothed.x, &smoothed.p, smoothed.time)
                }
                (Some(f), None) => pose_estimate(&f.x, &f.p, f.time),
                // An epoch only the backward pass took (the forward one lost
                // track): its prediction, which lacks the epoch's own ranges.
                (None, Some(b)) if fused_backward => pose_estimate(&b.x, &b.p, b.time),
                _ => continue,
            };
            estimates.push(estimate);
        }
    }
    Ok(Smoothed {
        estimates,
        refused: (refused_forward, refused_backward),
    })
}

/// The index ranges of `events`' epochs: runs of events sharing an emission
/// time.
fn epochs(events: &[MeasurementEvent]) -> Vec<Range<usize>> {
    let mut epochs: Vec<Range<usize>> = Vec::new();
    for (k, event) in events.iter().enumerate() {
        match epochs.last_mut() {
            Some(last) if events[last.start].emitted_at == event.emitted_at => last.end = k + 1,
            _ => epochs.push(k..k + 1),
        }
    }
    epochs
}

/// Feeds one epoch's events; whether any was fused, and how many were refused.
fn fuse_epoch<E: Estimator>(
    estimator: &mut E,
    events: impl Iterator<Item = MeasurementEvent>,
) -> (bool, usize) {
    let (mut fused, mut refused) = (false, 0);
    for event in events {
        match estimator.update(&event, None) {
            Ok(_) => fused = true,
            Err(_) => refused += 1,
        }
    }
    (fused, refused)
}

/// A backward-pass state in forward time: the motion runs the other way, so
/// the velocity states (speed and yaw rate, or the holonomic model's two
/// velocities) change sign.
fn reversed_state(mut state: FullState) -> FullState {
    for k in [SPEED, YAW_RATE] {
        state.x[k] = -state.x[k];
        state.p.row_mut(k).neg_mut();
        state.p.column_mut(k).neg_mut();
    }
    state.time = -state.time;
    state
}

/// The pose part of a full state.
fn pose_estimate(
    x: &SVector<f64, { FULL }>,
    p: &SMatrix<f64, { FULL }, { FULL }>,
    time: f64,
) -> PoseEstimate {
    PoseEstimate {
        time,
        pose: Pose {
            position: Point3::new(x[0], x[1], x[2]),
            heading: wrap_angle(x[PSI]),
        },
        covariance: Some(Matrix4::from_fn(|i, j| p[(i, j)])),
    }
}

/// The smoothed state from the forward filter's `f` and the backward pass's
/// prediction `b` (in forward time) of one epoch: in information form,
/// `Y = Y_f + Y_b − Π⁻¹` and `Y x = Y_f x_f + Y_b x_b`, with Π the pair
/// biases' stationary prior (zero mean), counted by both passes. States
/// either holds fixed (a known height, an unestimated α) keep the forward
/// value. Falls back to the forward estimate if a covariance is not
/// positive definite.
fn combine_states(
    f: &FullState,
    b: &FullState,
    bias_prior: Option<(Range<usize>, f64)>,
) -> FullState {
    let forward = || f.clone();
    let active: Vec<usize> = (0..f.len)
        .filter(|&k| f.p[(k, k)] > 0.0 && b.p[(k, k)] > 0.0)
        .collect();
    let m = active.len();
    let block =
        |p: &SMatrix<f64, FULL, FULL>| DMatrix::from_fn(m, m, |i, j| p[(active[i], active[j])]);
    let (Some(pf), Some(pb)) = (block(&f.p).cholesky(), block(&b.p).cholesky()) else {
        return forward();
    };
    let (yf, yb) = (pf.inverse(), pb.inverse());
    let difference = DVector::from_fn(m, |i, _| {
        let k = active[i];
        let d = b.x[k] - f.x[k];
        if k == PSI || k == BETA {
            wrap_angle(d)
        } else {
            d
        }
    });
    // Relative to x_f: Y (x − x_f) = Y_b (x_b − x_f) + Π⁻¹ x_f.
    let mut information = &yf + &yb;
    let mut rhs = &yb * &difference;
    let plain = (information.clone(), rhs.clone());
    if let Some((biases, variance)) = bias_prior {
        for (i, &k) in active.iter().enumerate() {
            if biases.contains(&k) {
                information[(i, i)] -= 1.0 / variance;
                rhs[i] += f.x[k] / variance;
            }
        }
    }
    let Some(solved) = information.cholesky().or_else(|| {
        rhs = plain.1.clone();
        plain.0.cholesky()
    }) else {
        return forward();
    };
    let delta = solved.solve(&rhs);
    let covariance = solved.inverse();
    let mut smoothed = FullState {
        p: Box::new(SMatrix::zeros()),
        ..f.clone()
    };
    for (i, &k) in active.iter().enumerate() {
        smoothed.x[k] += delta[i];
        for (j, &l) in active.iter().enumerate() {
            smoothed.p[(k, l)] = covariance[(i, j)];
        }
    }
    smoothed
}

/// The estimator's estimate after each epoch it fused anything of (a
/// refused event keys no epoch, so the keys keep increasing), keyed by the
/// epoch's emission time as the pass sees it, and the events it refused.
/// The backward pass takes the epochs last first, as [`backward_events`].
fn epoch_estimates<E: Estimator>(
    estimator: &mut E,
    events: &[MeasurementEvent],
    epochs: &[Range<usize>],
    backward: bool,
) -> (Vec<(f64, PoseEstimate)>, usize) {
    let mut out = Vec::with_capacity(epochs.len());
    let mut refused = 0;
    let mut take = |epoch: &Range<usize>| {
        let time = events[epoch.start].emitted_at;
        let (fused, refused_here) = if backward {
            fuse_epoch(estimator, backward_events(events, epoch))
        } else {
            fuse_epoch(estimator, events[epoch.clone()].iter().copied())
        };
        refused += refused_here;
        if let Some(estimate) = estimator.estimate().filter(|_| fused) {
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
    events: &'a [MeasurementEvent],
    epoch: &Range<usize>,
) -> impl Iterator<Item = MeasurementEvent> + 'a {
    events[epoch.clone()]
        .iter()
        .rev()
        .map(|e| MeasurementEvent {
            emitted_at: -e.emitted_at,
            ..*e
        })
}

/// A backward-pass estimate in forward time.
fn reversed_back(estimate: &PoseEstimate) -> PoseEstimate {
    PoseEstimate {
        time: -estimate.time,
        ..*estimate
    }
}

/// The covariance-weighted combination of two independent estimates of one
/// pose (headings combined on the circle).
fn combine(a: &PoseEstimate, b: &PoseEstimate) -> PoseEstimate {
    let mean = |e: &PoseEstimate| {
        let p = e.pose.position;
        Vector4::new(p.x, p.y, p.z, e.pose.heading)
    };
    let (xa, xb) = (mean(a), mean(b));
    let mut difference = xb - xa;
    difference[3] = wrap_angle(difference[3]);
    let equal = Matrix4::identity();
    let (pa, pb) = (a.covariance.unwrap_or(equal), b.covariance.unwrap_or(equal));
    // x = xa + Pa (Pa + Pb)⁻¹ (xb − xa), P = Pa − Pa (Pa + Pb)⁻¹ Pa. A state
    // both hold fixed (a known height) has zero variance in the sum: a tiny
    // ridge keeps the inverse, and its difference is zero anyway.
    let sum = pa + pb;
    let ridge = 1e-12 * sum.trace().max(f64::MIN_POSITIVE);
    let Some(inverse) = (sum + Matrix4::identity() * ridge).try_inverse() else {
        return *a;
    };
    let gain = pa * inverse;
    let x = xa + gain * difference;
    let p = pa - gain * pa;
    let covariance =
        (a.covariance.is_some() || b.covariance.is_some()).then(|| 0.5 * (p + p.transpose()));
    PoseEstimate {
        time: a.time,
        pose: Pose {
            position: Point3::new(x[0], x[1], x[2]),
            heading: wrap_angle(x[3]),
        },
        covariance,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// The bias's index in the nine-state test states.
    const FIRST: usize = 8;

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

    fn state(len: usize, mean: f64, variance: f64) -> FullState {
        let mut p = Box::new(SMatrix::zeros());
        for k in 0..len {
            p[(k, k)] = variance;
        }
        FullState {
            x: SVector::from_fn(|k, _| if k < len { mean } else { 0.0 }),
            p,
            len,
            time: 1.0,
        }
    }

    #[test]
    fn epochs_are_runs_of_equal_emission_times() {
        let times = [0.0, 0.0, 1.0, 1.0, 1.0, 2.0, f64::NAN, f64::NAN, 3.0];
        let events: Vec<_> = times
            .iter()
            .map(|&t| MeasurementEvent::new(t, 0, 1))
            .collect();
        // NaN equals nothing, so each NaN event is an epoch of its own.
        assert_eq!(epochs(&events), [0..2, 2..5, 5..6, 6..7, 7..8, 8..9]);
        assert!(epochs(&[]).is_empty());
    }

    #[test]
    fn reversal_turns_the_velocities_round() {
        let mut s = state(8, 0.5, 1.0);
        s.p[(SPEED, PSI)] = 0.3;
        s.p[(PSI, SPEED)] = 0.3;
        s.p[(SPEED, YAW_RATE)] = 0.2;
        s.p[(YAW_RATE, SPEED)] = 0.2;
        let r = reversed_state(s.clone());
        assert_eq!((r.x[SPEED], r.x[YAW_RATE], r.x[PSI]), (-0.5, -0.5, 0.5));
        assert_eq!(r.p[(SPEED, PSI)], -0.3);
        assert_eq!(r.p[(SPEED, YAW_RATE)], 0.2, "both signs flip");
        assert_eq!(r.p[(SPEED, SPEED)], 1.0);
        assert_eq!(r.time, -1.0);
    }

    #[test]
    fn state_combination_counts_the_bias_prior_once() {
        // Nine states: the eight motion states and one pair bias.
        let mut f = state(9, 0.0, 1.0);
        let mut b = state(9, 3.0, 2.0);
        // Neither pass has seen the bias: both hold its prior N(0, 0.25).
        for s in [&mut f, &mut b] {
            s.x[FIRST] = 0.0;
            s.p[(FIRST, FIRST)] = 0.25;
        }
        // A state the forward pass holds fixed keeps its value.
        f.p[(2, 2)] = 0.0;
        f.x[2] = 7.0;
        let c = combine_states(&f, &b, Some((FIRST..FIRST + 1, 0.25)));
        assert_relative_eq!(c.x[0], 1.0, epsilon = 1e-12);
        assert_relative_eq!(c.p[(0, 0)], 2.0 / 3.0, epsilon = 1e-12);
        assert_eq!((c.x[2], c.p[(2, 2)]), (7.0, 0.0));
        assert_relative_eq!(c.p[(FIRST, FIRST)], 0.25, epsilon = 1e-12);
        // Counted twice, the prior would halve the bias's variance.
        let twice = combine_states(&f, &b, None);
        assert_relative_eq!(twice.p[(FIRST, FIRST)], 0.125, epsilon = 1e-12);
        // Headings combine on the circle.
        f.x[PSI] = 3.1;
        b.x[PSI] = -3.1;
        let c = combine_states(&f, &b, None);
        let gap = wrap_angle(-3.1 - 3.1);
        assert_relative_eq!(
            wrap_angle(c.x[PSI]),
            wrap_angle(3.1 + gap / 3.0),
            epsilon = 1e-9
        );
    }

    #[test]
    fn combination_weights_by_covariance_and_wraps_heading() {
        let a = estimate(0.0, 3.1, 1.0);
        let b = estimate(3.0, -3.1, 2.0);
        let c = combine(&a, &b);
        // Weights 2/3 and 1/3.
        assert_relative_eq!(c.pose.position.x, 1.0, epsilon = 1e-9);
        // Across ±π: 3.1 and −3.1 are 0.083 rad apart, not 6.2.
        let gap = wrap_angle(-3.1 - 3.1);
        assert_relative_eq!(c.pose.heading, wrap_angle(3.1 + gap / 3.0), epsilon = 1e-9);
        let p = c.covariance.unwrap();
        assert_relative_eq!(p[(0, 0)], 2.0 / 3.0, epsilon = 1e-9);
    }
}
