//! How a track takes a firing's ranges: each arrival's row at its own
//! reception time, chained through the motion since the firing's first
//! (docs/maths.md §10.1), the firing's updates, its score, and a coherent
//! misfit taken as a manoeuvre (§10.4).

use nalgebra::SVector;

use super::firing::{Counts, Fused, Reception};
use super::state::TrackState;
use super::system::{System, UNBIASED, hold_at_rest, leave_rest};
use crate::error::Result;
use crate::geometry::{MAX_RECEIVERS, wrap_angle};
use crate::track::kalman::{
    Row, ScalarMeasurement, ScalarOutcome, check_health, dot_arrays, noise_floor, scalar_update,
};
use crate::track::measure::range::PairRange;
use crate::track::measure::range_noise::RangeSeen;
use crate::track::motion::{FIRST_OWN, Motion, PSI, SinCos, X, Y};
use crate::track::state_kind::StateKind;

type State<const N: usize> = SVector<f64, N>;

/// The mean normalised innovation squared of a firing (of three ranges or
/// more) that ends a stationary hold at once: a robot setting off. Four
/// ranges at rest exceed it once in ten thousand firings; a slow start is
/// caught over a cycle instead (see `TightEkf`).
const REST_EXIT_NIS: f64 = 6.0;

impl System {
    /// Fuses one firing into `track`, treating a coherent misfit as a
    /// manoeuvre; with `score`, also sums the ranges' log-likelihood (see
    /// [`Fused::log_likelihood`]). On `Err` the track is unchanged.
    pub fn fuse_firing<M: Motion, const N: usize>(
        &self,
        motion: M,
        transmitter: usize,
        arrivals: &[Reception],
        track: &mut TrackState<N>,
        counts: &mut Counts,
        score: bool,
    ) -> Result<Fused> {
        // The state before this firing: restored on any failure, and the
        // starting point again if the firing turns out to be a manoeuvre.
        let saved = *track;
        let n = arrivals.len();
        let mut outcome = if track.at_rest || score {
            self.fuse_arrivals::<M, N, true>(motion, transmitter, arrivals, track)
        } else {
            self.fuse_arrivals::<M, N, false>(motion, transmitter, arrivals, track)
        };
        let (misfit, creeping) = match outcome {
            Ok(Fused {
                accepted,
                rejected,
                nis,
                ..
            }) => (
                rejected >= 3.min(n).max(2),
                // Held at rest, ranges that fit but all a little long or
                // short: the body has started to move, slowly.
                saved.at_rest && accepted >= 3 && nis > REST_EXIT_NIS * accepted as f64,
            ),
            Err(_) => (false, false),
        };
        let mut manoeuvre = false;
        if misfit || creeping {
            let unwidened = (*track, outcome);
            *track = saved;
            let widened = self.fuse_widened(motion, transmitter, arrivals, track, score);
            // Echoes (always too long, by far more than any motion change)
            // fit no better widened: then the firing stays as first fused.
            let first_rejected = unwidened.1.as_ref().map_or(0, |f| f.rejected);
            manoeuvre = creeping
                || matches!(widened, Ok(Fused { rejected, .. }) if rejected + 2 <= first_rejected);
            outcome = widened;
            if !manoeuvre {
                (*track, outcome) = unwidened;
            }
        }
        let checked = outcome.and_then(|fused| check_health(&track.x, &track.p).map(|()| fused));
        let mut fused = checked.inspect_err(|_| *track = saved)?;
        fused.manoeuvre = manoeuvre;
        if track.at_rest {
            hold_at_rest::<M, N>(track);
        }
        counts.record(&fused, manoeuvre);
        Ok(fused)
    }
    /// Fuses a firing that misfits across receivers as a manoeuvre: if the
    /// robot changed its motion, a wider speed, heading and position explain
    /// most of it. A body held at rest that starts to move ends its hold here.
    fn fuse_widened<M: Motion, const N: usize>(
        &self,
        motion: M,
        transmitter: usize,
        arrivals: &[Reception],
        track: &mut TrackState<N>,
        score: bool,
    ) -> Result<Fused> {
        if track.at_rest {
            leave_rest::<M, N>(track, &self.config);
        }
        let elapsed = arrivals[0].received - track.time;
        widen_for_manoeuvre::<M, N>(track, self.config.manoeuvre_speed_sigma, elapsed);
        // No longer at rest: innovations are summed only for a score.
        if score {
            self.fuse_arrivals::<M, N, true>(motion, transmitter, arrivals, track)
        } else {
            self.fuse_arrivals::<M, N, false>(motion, transmitter, arrivals, track)
        }
    }
    /// The range row for an arrival `delta` seconds after the state's time:
    /// the range predicted from the state moved by the motion model to the
    /// reception instant, and its row chained through that motion,
    /// `H·∂f/∂x` (docs/maths.md §7.3's motion error, modelled).
    #[inline]
    pub fn arrival_row<M: Motion, const N: usize>(
        &self,
        motion: M,
        x: &State<N>,
        sin_cos: SinCos,
        delta: f64,
        transmitter: usize,
        receiver: usize,
    ) -> (State<N>, f64) {
        let mut pair = self.pair_range::<M, N>(transmitter, receiver);
        pair.offset_slot = self.layout.slots.slot(StateKind::RangeOffset);
        pair.row_at(motion, x, sin_cos, delta)
    }
    /// [`arrival_row`](Self::arrival_row) for a start's fit, whose state
    /// holds the motion states alone: the common offset is its prior mean,
    /// zero (the setup's offset is already off the ranges).
    #[inline]
    pub fn fit_arrival_row<M: Motion, const N: usize>(
        &self,
        motion: M,
        x: &State<N>,
        sin_cos: SinCos,
        delta: f64,
        transmitter: usize,
        receiver: usize,
    ) -> (State<N>, f64) {
        self.pair_range::<M, N>(transmitter, receiver)
            .row_at(motion, x, sin_cos, delta)
    }
    /// The range of `transmitter` to `receiver` as the tight filter fuses
    /// it, with its pair's bias where the state of `N` slots has biases.
    #[inline(always)]
    fn pair_range<M: Motion, const N: usize>(
        &self,
        transmitter: usize,
        receiver: usize,
    ) -> PairRange<'_> {
        // The biases follow the model's and the sensors' states.
        let bias_slot = (N > UNBIASED).then(|| {
            let first_bias = FIRST_OWN + M::STATES.len() + self.layout.count;
            first_bias + transmitter * self.body.receiver_count() + receiver
        });
        PairRange {
            offset: &self.body.offsets()[receiver],
            transmitter: &self.transmitters[transmitter].position,
            bias_slot,
            offset_slot: None,
        }
    }
    /// Fuses one firing's arrivals in order; with `SCORE`, also sums
    /// their normalised innovations squared and their log-likelihood.
    ///
    /// Covariance and state move to the first arrival. Each later arrival
    /// (at most a few milliseconds after) is fused through the motion
    /// model: its range is predicted at its own reception time from
    /// f(x, δ), and its row is chained through f's Jacobian, H·(I + E). An
    /// arrival earlier than the filter's time (only possible when flights
    /// overlap the next firing) is fused at the filter's time.
    ///
    /// Every row is linearised at the predicted state, as in a batch EKF
    /// update (which these sequential updates then equal exactly), and each
    /// range's innovation is carried to the current state through its row:
    /// z − h(x̂⁻) − H (x̂ − x̂⁻). The rows do not wait on one another's
    /// updates (the processor computes them alongside), which shortens the
    /// step's chain of dependent arithmetic; relinearising after each
    /// update would change a range by (Δx)²/2d, under a micrometre once the
    /// filter has converged.
    fn fuse_arrivals<M: Motion, const N: usize, const SCORE: bool>(
        &self,
        motion: M,
        transmitter: usize,
        arrivals: &[Reception],
        track: &mut TrackState<N>,
    ) -> Result<Fused> {
        let first = arrivals.first().map_or(track.time, |a| a.received);
        if first > track.time {
            self.predict(motion, track, first - track.time);
            track.time = first;
        }
        let prior = track.x;
        let rows = self.arrival_rows(motion, transmitter, arrivals, track);
        let mut fused = Fused::default();
        // The innovation variances' product: one logarithm a firing for the
        // score, not one a range (a logarithm costs a tenth of an update).
        let mut spread = Spread::default();
        let floor = noise_floor(&track.p);
        for (k, (&(row, expected), arrival)) in rows.iter().zip(arrivals).enumerate() {
            // Before the first update the state is still the prior.
            let carried = if k == 0 {
                0.0
            } else {
                let moved = track.x - prior;
                dot_arrays(&row.data.0[0], &moved.data.0[0])
            };
            let measurement = ScalarMeasurement {
                row: Row::Dense(&row),
                innovation: arrival.range - expected - carried,
                variance: arrival.variance.max(floor),
            };
            let outcome = scalar_update(
                &mut track.x,
                &mut track.p,
                &measurement,
                self.config.gate,
                self.config.huber,
                self.config.covariance_update,
            )?;
            if let ScalarOutcome::Accepted(seen) = outcome {
                fused.seen[fused.accepted] = RangeSeen {
                    pair: transmitter * self.body.receiver_count() + arrival.receiver,
                    time: arrival.received,
                    innovation: measurement.innovation,
                    variance: seen.variance,
                    noise: measurement.variance,
                };
            }
            self.count::<SCORE>(&mut fused, &mut spread, outcome);
        }
        if SCORE {
            fused.log_likelihood -= 0.5 * spread.ln();
        }
        // Angles are wrapped once, after the firing, so the differences
        // above never see a jump of 2π.
        track.heading_changed_by(track.x[PSI] - prior[PSI]);
        for (i, slot) in M::STATES.iter().enumerate() {
            if slot.kind.is_angle() {
                track.x[FIRST_OWN + i] = wrap_angle(track.x[FIRST_OWN + i]);
            }
        }
        Ok(fused)
    }

    /// Each arrival's row and predicted range, all at the predicted state
    /// (see [`fuse_arrivals`](Self::fuse_arrivals)).
    #[inline(always)]
    fn arrival_rows<M: Motion, const N: usize>(
        &self,
        motion: M,
        transmitter: usize,
        arrivals: &[Reception],
        track: &TrackState<N>,
    ) -> [(State<N>, f64); MAX_RECEIVERS] {
        let mut rows = [(State::<N>::zeros(), 0.0); MAX_RECEIVERS];
        for (slot, arrival) in rows.iter_mut().zip(arrivals) {
            let delta = (arrival.received - track.time).max(0.0);
            *slot = self.arrival_row(
                motion,
                &track.x,
                track.sin_cos,
                delta,
                transmitter,
                arrival.receiver,
            );
        }
        rows
    }

    /// Counts one range's outcome into `fused`; with `SCORE`, its share of
    /// the firing's normalised innovations and log-likelihood too.
    #[inline(always)]
    fn count<const SCORE: bool>(
        &self,
        fused: &mut Fused,
        spread: &mut Spread,
        outcome: ScalarOutcome,
    ) {
        match outcome {
            ScalarOutcome::Accepted(seen) => {
                fused.accepted += 1;
                // Only a body held at rest and a heading hypothesis test
                // their innovations (a compile-time choice: the sum, kept
                // always, cost a sixth of the firing).
                if SCORE {
                    fused.nis += seen.nis;
                    fused.log_likelihood -= 0.5 * seen.nis;
                    spread.take(seen.variance);
                }
            }
            ScalarOutcome::Rejected(seen) => {
                fused.rejected += 1;
                if SCORE {
                    // A rejected range counts as if at the gate: an echo
                    // costs every hypothesis the same.
                    let gate = self.config.gate.unwrap_or(f64::INFINITY);
                    fused.log_likelihood -= 0.5 * seen.nis.min(gate);
                    spread.take(seen.variance);
                }
            }
        }
    }
}

/// A product of positive variances and its logarithm, `Σ ln S` taken as
/// `ln Π S`: a product far from 1 is folded into the sum before it could
/// leave the floating-point range.
#[derive(Debug, Clone, Copy)]
struct Spread {
    product: f64,
    folded: f64,
}
impl Default for Spread {
    fn default() -> Self {
        Self {
            product: 1.0,
            folded: 0.0,
        }
    }
}
impl Spread {
    /// Multiplies `variance` in.
    #[inline(always)]
    fn take(&mut self, variance: f64) {
        self.product *= variance;
        if !(1e-100..=1e100).contains(&self.product) {
            self.folded += self.product.ln();
            self.product = 1.0;
        }
    }

    /// `Σ ln S` of the variances taken.
    fn ln(self) -> f64 {
        self.folded + self.product.ln()
    }
}
/// Widens the velocities, position and heading of `track` for a motion
/// change (speed standard deviation `v`) that acted over the `elapsed`
/// seconds since the last fused arrival.
fn widen_for_manoeuvre<M: Motion, const N: usize>(track: &mut TrackState<N>, v: f64, elapsed: f64) {
    let p = &mut track.p;
    for (i, slot) in M::STATES.iter().enumerate() {
        if slot.kind.is_velocity() {
            p[(FIRST_OWN + i, FIRST_OWN + i)] += v * v;
        }
    }
    // At least 50 ms, a firing interval.
    let spread = v * elapsed.max(0.05);
    for k in [X, Y] {
        p[(k, k)] += spread * spread;
    }
    p[(PSI, PSI)] += (5f64.to_radians()).powi(2);
}

#[cfg(test)]
mod tests {
    use super::Spread;

    /// The product's logarithm is the sum of the logarithms, also where the
    /// product alone would leave the floating-point range.
    #[test]
    fn a_spread_sums_logarithms() {
        for variances in [
            vec![3.6e-5, 4.1e-5, 3.9e-5, 5.0e-5],
            vec![1e-200, 1e-200, 1e-200, 2.0],
            vec![1e200, 1e200, 3e-7],
            vec![],
        ] {
            let mut spread = Spread::default();
            for &v in &variances {
                spread.take(v);
            }
            let sum: f64 = variances.iter().map(|v: &f64| v.ln()).sum();
            assert!((spread.ln() - sum).abs() <= 1e-12 * sum.abs().max(1.0));
        }
    }
}
