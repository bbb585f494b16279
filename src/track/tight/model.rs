//! What the tight filter knows besides its state: the layout, the body, the
//! settings, and how a track moves and takes a firing's ranges.

use nalgebra::SVector;

use super::track::Track;
use super::{Arrival, Counts, PairBiasModel, TightEkfConfig};
use crate::error::Result;
use crate::geometry::{Body, MAX_RECEIVERS, Transmitter, wrap_angle};
use crate::track::kalman::{
    ScalarMeasurement, ScalarOutcome, check_health, dot_arrays, propagate_sparse, scalar_update,
};
use crate::track::motion::{
    ALPHA, FIRST_OWN, MAX_MOTION_STATES, PSI, SinCos, StateSlot, X, Y, Z, chain_row,
};
use crate::track::range_row::range_row;

type State<const N: usize> = SVector<f64, N>;

/// The measurement and motion model of the tight filter: everything but
/// the track, so a step can borrow it and the track at once.
#[derive(Debug, Clone)]
pub(super) struct FilterModel {
    pub config: TightEkfConfig,
    pub transmitters: Vec<Transmitter>,
    pub body: Body,
    /// [`TightEkfConfig::process_noise_densities`].
    pub process_noise: [f64; MAX_MOTION_STATES],
}

impl FilterModel {
    /// The motion model's own states.
    pub fn own_states(&self) -> &'static [StateSlot] {
        self.config.motion.own_states()
    }

    /// The slot of the first pair bias: right after the motion states.
    pub fn first_bias(&self) -> usize {
        self.config.motion.state_len()
    }

    /// The number of transmitter–receiver pairs.
    pub fn pairs(&self) -> usize {
        self.transmitters.len() * self.body.receiver_count()
    }

    /// The length of the state in use: the motion states, and the pair
    /// biases when there are any.
    pub fn state_len(&self) -> usize {
        self.first_bias() + self.config.pair_bias.map_or(0, |_| self.pairs())
    }

    /// Propagates the track by `dt` seconds.
    pub fn predict<const N: usize>(&self, track: &mut Track<N>, dt: f64) {
        let x = track.x;
        self.config
            .motion
            .step_with(&x, track.sin_cos, dt, |next, jacobian, sin_cos| {
                track.x = next;
                track.x[PSI] = wrap_angle(track.x[PSI]);
                track.sin_cos = sin_cos;
                propagate_sparse(&mut track.p, jacobian);
            });
        let q = self.process_noise.map(|density| density * dt);
        for (k, qk) in q.iter().enumerate().take(N) {
            track.p[(k, k)] += qk;
        }
        if let Some(bias) = self.config.pair_bias.filter(|_| N > MAX_MOTION_STATES) {
            decay_biases(track, self.first_bias(), &bias, dt);
        }
    }

    /// Fuses one firing into `track`, treating a coherent misfit as a
    /// manoeuvre; returns whether the track is lost. On `Err` the track is
    /// unchanged.
    pub fn fuse_firing<const N: usize>(
        &self,
        transmitter: usize,
        arrivals: &[Arrival],
        track: &mut Track<N>,
        counts: &mut Counts,
    ) -> Result<bool> {
        // The state before this firing: restored on any failure, and the
        // starting point again if the firing turns out to be a manoeuvre.
        let saved = *track;
        let n = arrivals.len();
        let mut outcome = self.fuse_arrivals(transmitter, arrivals, track);
        let manoeuvre = matches!(outcome, Ok((_, rejected)) if rejected >= 3.min(n).max(2));
        if manoeuvre {
            // Coherent misfit across receivers: the robot changed its motion.
            *track = saved;
            self.widen_for_manoeuvre(track, arrivals[0].received - saved.time);
            outcome = self.fuse_arrivals(transmitter, arrivals, track);
        }
        let checked = outcome.and_then(|counts| check_health(&track.x, &track.p).map(|()| counts));
        let (accepted, rejected) = match checked {
            Ok(counts) => counts,
            Err(e) => {
                *track = saved;
                return Err(e);
            }
        };
        counts.accepted += accepted;
        counts.rejected += rejected;
        if manoeuvre {
            counts.manoeuvres += 1;
            counts.consecutive_manoeuvres += 1;
        } else {
            counts.consecutive_manoeuvres = 0;
        }
        Ok(counts.consecutive_manoeuvres > 2 * self.transmitters.len())
    }

    /// Widens the velocities, position and heading for a motion change that
    /// acted over the `elapsed` seconds since the last fused arrival.
    fn widen_for_manoeuvre<const N: usize>(&self, track: &mut Track<N>, elapsed: f64) {
        let v = self.config.manoeuvre_speed_sigma;
        let p = &mut track.p;
        for (i, slot) in self.own_states().iter().enumerate() {
            if slot.velocity {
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

    /// The range row for an arrival `delta` seconds after the state's time:
    /// the range predicted from the state moved by the motion model to the
    /// reception instant, and its row chained through that motion,
    /// `H·∂f/∂x` (usat-math §7.3's motion error, modelled).
    #[inline]
    pub fn arrival_row<const N: usize>(
        &self,
        x: &State<N>,
        sin_cos: SinCos,
        delta: f64,
        transmitter: usize,
        receiver: usize,
    ) -> (State<N>, f64) {
        // The first arrival of a firing is at the state's time: no motion.
        if delta == 0.0 {
            return self.range_row(x, sin_cos, transmitter, receiver);
        }
        self.config
            .motion
            .step_with(x, sin_cos, delta, |moved, jacobian, moved_sin_cos| {
                let (mut row, expected) =
                    self.range_row(&moved, moved_sin_cos, transmitter, receiver);
                chain_row(&mut row, jacobian);
                (row, expected)
            })
    }

    /// Predicted range `α·|R_j − T_i|` (plus the pair's bias) and its row of H.
    #[inline(always)]
    fn range_row<const N: usize>(
        &self,
        x: &State<N>,
        sin_cos: SinCos,
        transmitter: usize,
        receiver: usize,
    ) -> (State<N>, f64) {
        let shared = range_row(
            [x[X], x[Y], x[Z]],
            sin_cos,
            x[ALPHA],
            &self.body.offsets()[receiver],
            &self.transmitters[transmitter].position,
        );
        let mut row = State::<N>::zeros();
        row.fixed_rows_mut::<5>(0).copy_from_slice(&shared.gradient);
        if N > MAX_MOTION_STATES {
            // The pair's bias adds to the range.
            let k = self.first_bias() + transmitter * self.body.receiver_count() + receiver;
            row[k] = 1.0;
            return (row, shared.expected + x[k]);
        }
        (row, shared.expected)
    }

    /// Fuses one firing's arrivals in order; returns (accepted, rejected).
    fn fuse_arrivals<const N: usize>(
        &self,
        transmitter: usize,
        arrivals: &[Arrival],
        track: &mut Track<N>,
    ) -> Result<(usize, usize)> {
        // Covariance and state move to the first arrival. Each later arrival
        // (at most a few milliseconds after) is fused through the motion
        // model: its range is predicted at its own reception time from
        // f(x, δ), and its row is chained through f's Jacobian, H·(I + E).
        // An arrival earlier than the filter's time (only possible when
        // flights overlap the next firing) is fused at the filter's time.
        let first = arrivals.first().map_or(track.time, |a| a.received);
        if first > track.time {
            self.predict(track, first - track.time);
            track.time = first;
        }
        // Every row is linearised at the predicted state, as in a batch EKF
        // update (which these sequential updates then equal exactly), and
        // each range's innovation is carried to the current state through
        // its row: z − h(x̂⁻) − H (x̂ − x̂⁻). The rows do not wait on one
        // another's updates (the processor computes them alongside), which
        // shortens the step's chain of dependent arithmetic; relinearising
        // after each update would change a range by (Δx)²/2d, under a
        // micrometre once the filter has converged.
        let prior = track.x;
        let mut rows = [(State::<N>::zeros(), 0.0); MAX_RECEIVERS];
        for (slot, arrival) in rows.iter_mut().zip(arrivals) {
            let delta = (arrival.received - track.time).max(0.0);
            *slot = self.arrival_row(&prior, track.sin_cos, delta, transmitter, arrival.receiver);
        }
        let (mut accepted, mut rejected) = (0, 0);
        for (k, (&(row, expected), arrival)) in rows.iter().zip(arrivals).enumerate() {
            // Before the first update the state is still the prior.
            let carried = if k == 0 {
                0.0
            } else {
                let moved = track.x - prior;
                dot_arrays(&row.data.0[0], &moved.data.0[0])
            };
            let measurement = ScalarMeasurement {
                row,
                innovation: arrival.range - expected - carried,
                variance: arrival.variance,
                unit: None,
            };
            match scalar_update(
                &mut track.x,
                &mut track.p,
                &measurement,
                self.config.gate,
                self.config.covariance_update,
            )? {
                ScalarOutcome::Accepted(_) => accepted += 1,
                ScalarOutcome::Rejected(_) => rejected += 1,
            }
        }
        // Angles are wrapped once, after the firing, so the differences
        // above never see a jump of 2π.
        track.heading_changed_by(track.x[PSI] - prior[PSI]);
        for (i, slot) in self.own_states().iter().enumerate() {
            if slot.angle {
                track.x[FIRST_OWN + i] = wrap_angle(track.x[FIRST_OWN + i]);
            }
        }
        Ok((accepted, rejected))
    }
}

/// Each bias decays by φ = e^(−dt/τ) and gains σ²(1 − φ²): rows and columns
/// of the biases scale by φ (their block by φ²).
fn decay_biases<const N: usize>(
    track: &mut Track<N>,
    first_bias: usize,
    bias: &PairBiasModel,
    dt: f64,
) {
    let phi = (-dt / bias.correlation_time).exp();
    let columns = &mut track.p.data.0;
    for (j, column) in columns.iter_mut().enumerate() {
        let column_factor = if j >= first_bias { phi } else { 1.0 };
        for (i, pij) in column.iter_mut().enumerate() {
            let row_factor = if i >= first_bias { phi } else { 1.0 };
            *pij *= row_factor * column_factor;
        }
    }
    let gain = bias.sigma * bias.sigma * (1.0 - phi * phi);
    for k in first_bias..N {
        track.x[k] *= phi;
        track.p[(k, k)] += gain;
    }
}
