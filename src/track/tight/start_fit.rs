//! The start fit's normal equations: each range's robust (Huber) row at
//! its own reception time through the motion model, and the priors.

use super::start::{FitCovariance, FitState, HUBER, OUTLIER, PRIOR_HUBER, Problem};
use crate::track::motion::{ALPHA, Motion, PSI};

/// The normal equations of a Gauss–Newton step as they are summed, and
/// the cost at the state they are taken at.
pub(super) struct Normal {
    /// `A = Σ w hᵀh/σ²` and the priors' information.
    pub a: FitCovariance,
    /// The matching gradient.
    pub b: FitState,
    pub cost: f64,
    /// A common range offset's column beside them (each range reads it with
    /// weight 1): `Σ w h/σ²`, `Σ w/σ²` and `Σ w e/σ²`.
    pub offset: (FitState, f64, f64),
}

impl<M: Motion> Problem<'_, M> {
    /// The normal equations of one Gauss–Newton step at `x`: `A = Σ w hᵀh/r`
    /// plus the prior information, `b` the matching gradient; held states
    /// get a unit diagonal and no step.
    pub(super) fn normal_equations(
        &self,
        x: &FitState,
        inliers_of: Option<&FitState>,
        robust: bool,
    ) -> Option<Normal> {
        let mut normal = Normal {
            a: FitCovariance::zeros(),
            b: FitState::zeros(),
            cost: 0.0,
            offset: (FitState::zeros(), 0.0, 0.0),
        };
        let sin_cos = x[PSI].sin_cos();
        let reference = inliers_of.map(|r| (r, r[PSI].sin_cos()));
        for firing in self.recent.iter() {
            for arrival in firing.arrivals() {
                let delta = arrival.received - self.time;
                let sigma = (arrival.variance + self.extra_variance).sqrt();
                let residual = |state: &FitState, sin_cos| {
                    let (row, expected) = self.system.fit_arrival_row(
                        self.motion,
                        state,
                        sin_cos,
                        delta,
                        firing.transmitter,
                        arrival.receiver,
                    );
                    (row, arrival.range - expected)
                };
                if let Some((r, r_sin_cos)) = reference
                    && residual(r, r_sin_cos).1.abs() > OUTLIER * sigma
                {
                    continue;
                }
                let (row, e) = residual(x, sin_cos);
                self.add_range(&mut normal, row / sigma, e / sigma, 1.0 / sigma, robust);
            }
        }
        self.add_priors(&mut normal, x);
        normal.cost.is_finite().then_some(normal)
    }
    /// Adds one range's row `h` and normalised residual `e` (Huber-weighted
    /// if `robust`), with the held states' entries left out; `unit` is the
    /// offset's normalised row, `1/σ`.
    fn add_range(&self, normal: &mut Normal, mut h: FitState, e: f64, unit: f64, robust: bool) {
        let large = robust && e.abs() > HUBER;
        let weight = if large { HUBER / e.abs() } else { 1.0 };
        normal.cost += if large {
            HUBER * (2.0 * e.abs() - HUBER)
        } else {
            e * e
        };
        for (k, free) in self.free.iter().enumerate() {
            if !free {
                h[k] = 0.0;
            }
        }
        normal.a += weight * h * h.transpose();
        normal.b += weight * e * h;
        let (column, information, gradient) = &mut normal.offset;
        *column += (weight * unit) * h;
        *information += weight * unit * unit;
        *gradient += weight * unit * e;
    }
    /// Adds the priors at `x`, and a unit diagonal for the held states.
    fn add_priors(&self, normal: &mut Normal, x: &FitState) {
        for (k, &(mean, information)) in self.prior.iter().enumerate() {
            if !self.free[k] {
                normal.a[(k, k)] = 1.0;
                continue;
            }
            let d = if k == PSI { 0.0 } else { mean - x[k] };
            // The speed of sound a setup names can be off by more than its
            // stated spread (a thermometer in the wrong place): the prior on
            // α counts fully near its mean and linearly beyond PRIOR_HUBER of
            // its σ, so the ranges correct a bad one.
            let e = d * information.sqrt();
            let weight = if k == ALPHA && self.robust_alpha && e.abs() > PRIOR_HUBER {
                PRIOR_HUBER / e.abs()
            } else {
                1.0
            };
            normal.a[(k, k)] += weight * information;
            normal.b[k] += weight * information * d;
            normal.cost += weight * information * d * d;
        }
    }
}
