//! Offline smoothing of a logged run: a forward and a time-reversed pass of
//! any estimator, combined epoch by epoch.
//!
//! A filter's estimate at time t uses only the ranges up to t; a smoothed
//! one uses the whole log. With wandering range errors the difference is
//! large: the filter must follow each slow error for as long as it lasts,
//! while the pass from the other side sees it from its end. This is the
//! two-filter smoother in its estimate-level form: at each epoch the forward
//! and backward estimates of (x, y, z, ψ), whose errors come from disjoint
//! data, are combined by their covariances. (The epoch's own ranges enter
//! both; at tens of epochs a second that double count is negligible, and
//! the nuisance states a filter carries — speed, α, biases — are not
//! combined, so the result is close to, not exactly, the full smoother.)
//!
//! The backward pass runs the estimator on the events in reverse order with
//! negated times, so the motion runs backwards and every model applies
//! unchanged. That is exact when flight times are negligible (radio
//! ranging); with ultrasound the backward pass would place each arrival
//! twice its flight time off, so use it for radio logs only.

use nalgebra::{Matrix4, Point3, Vector4};

use crate::error::Result;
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
    let (forward, refused_forward) = epoch_estimates(&mut make()?, events.iter().copied());
    let reversed = events.iter().rev().map(|e| MeasurementEvent {
        emitted_at: -e.emitted_at,
        ..*e
    });
    let (mut backward, refused_backward) = epoch_estimates(&mut make()?, reversed);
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

/// The estimator's estimate after the last event of each epoch, keyed by
/// the epoch's emission time, and the number of events it refused.
fn epoch_estimates<E: Estimator>(
    estimator: &mut E,
    events: impl Iterator<Item = MeasurementEvent>,
) -> (Vec<(f64, PoseEstimate)>, usize) {
    let mut out = Vec::new();
    let mut refused = 0;
    // Whether the open epoch fused any event: a refused event (bad time,
    // unknown transmitter, …) keys no epoch, so the keys keep increasing.
    let mut fused = false;
    let mut events = events.peekable();
    while let Some(event) = events.next() {
        match estimator.update(&event, None) {
            Ok(_) => fused = true,
            Err(_) => refused += 1,
        }
        let epoch_ends = events
            .peek()
            .is_none_or(|next| next.emitted_at != event.emitted_at);
        if epoch_ends {
            if let Some(estimate) = estimator.estimate().filter(|_| fused) {
                out.push((event.emitted_at, estimate));
            }
            fused = false;
        }
    }
    (out, refused)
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
