//! The pose-level smoother: any estimator run forward and on the
//! time-reversed log, the two passes' poses combined by their covariances.
//!
//! The epoch's own ranges enter both passes, and errors the passes share
//! through states not combined (biases, speed) are weighed as if
//! independent, so it is close to, not exactly, the full smoother. The
//! backward pass runs the estimator on the events in reverse order with
//! negated times, so the motion runs backwards and every model applies
//! unchanged: exact when flight times are negligible (radio ranging); with
//! ultrasound the backward pass would place each arrival twice its flight
//! time off, so this is for radio logs only.

use std::ops::Range;

use nalgebra::{DMatrix, DVector, Matrix4, Point3, Vector4};

use super::{Merge, Smoothed, agree, check_order, epoch_time, epochs, fuse_epoch, ranges_of};
use crate::error::Result;
use crate::estimator::{Estimator, PoseEstimate};
use crate::event::MeasurementEvent;
use crate::geometry::{Pose, wrap_angle};
use crate::input::Input;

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
/// [`Error::NonIncreasingTime`](crate::Error::NonIncreasingTime) for events out of time order; those of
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
pub(super) fn backward_events<'a>(
    events: &'a [Input],
    epoch: &Range<usize>,
) -> impl Iterator<Item = Input> + 'a {
    events[epoch.clone()].iter().rev().map(Input::time_reversed)
}

/// The covariance-weighted combination of two independent estimates of one
/// pose (headings combined on the circle).
pub(super) fn combine(a: &PoseEstimate, b: &PoseEstimate) -> (PoseEstimate, bool) {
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
