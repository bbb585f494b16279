//! What the tight filter knows besides its state: the layout, the body, the
//! settings, and how a track moves and takes a firing's ranges.

use super::config::{PairBiasSettings, TightEkfConfig};
use super::sensors::{MAX_SENSOR_STATES, StateLayout};
use super::state::TrackState;
use crate::geometry::{Body, Transmitter, wrap_angle};
use crate::track::kalman::propagate_sparse;
use crate::track::motion::{FIRST_OWN, MAX_MOTION_STATES, Motion, PSI, StateSlot, Step, X, Y};
use crate::track::smooth::SlotRole;
use crate::track::state_kind::StateKind;

/// The measurement and motion model of the tight filter: everything but
/// the track, so a step can borrow it and the track at once.
#[derive(Debug, Clone)]
pub(super) struct System {
    pub config: TightEkfConfig,
    pub transmitters: Vec<Transmitter>,
    pub body: Body,
    /// [`TightEkfConfig::process_noise_densities`].
    pub process_noise: [f64; MAX_MOTION_STATES],
    /// The same while the body is held at rest: only the air and the
    /// height still change.
    pub rest_noise: [f64; MAX_MOTION_STATES],
    /// The same for the smooth model of
    /// [`TightEkfConfig::motion_mix`].
    pub smooth_noise: [f64; MAX_MOTION_STATES],
    /// Where every kind of state sits, and the sensor states (after the
    /// motion states) with their priors and random walks.
    pub layout: StateLayout,
}

/// The longest state without pair biases: a track longer than this carries
/// them.
pub(super) const UNBIASED: usize = MAX_MOTION_STATES + MAX_SENSOR_STATES;

/// The fastest speed at which a body may be standing, m/s.
const STILL_SPEED: f64 = 0.05;

impl System {
    /// The motion model's own states.
    pub fn own_states(&self) -> &'static [StateSlot] {
        self.config.motion.own_states()
    }

    /// The slot of the first pair bias: right after the motion and sensor
    /// states.
    pub fn first_bias(&self) -> usize {
        self.config.motion.state_len() + self.layout.count
    }

    /// Whether a state of these means and variances (by slot) may be of a
    /// body standing: the speed below [`STILL_SPEED`] and every speed and
    /// rate within two standard deviations of zero (compared squared: no
    /// square root on a moving track's firing, which the speed ends first).
    pub fn may_be_standing(
        &self,
        mean: impl Fn(usize) -> f64,
        variance: impl Fn(usize) -> f64,
    ) -> bool {
        if mean(FIRST_OWN).abs() >= STILL_SPEED {
            return false;
        }
        self.own_states().iter().enumerate().all(|(i, slot)| {
            let k = FIRST_OWN + i;
            slot.kind.is_angle() || mean(k) * mean(k) <= 4.0 * variance(k)
        })
    }

    /// Whether a state of these means and variances (by slot) is of a body
    /// clearly moving: some velocity beyond three standard deviations of
    /// zero.
    pub fn clearly_moving(
        &self,
        mean: impl Fn(usize) -> f64,
        variance: impl Fn(usize) -> f64,
    ) -> bool {
        self.own_states().iter().enumerate().any(|(i, slot)| {
            let k = FIRST_OWN + i;
            slot.kind.is_velocity() && mean(k) * mean(k) > 9.0 * variance(k)
        })
    }

    /// What state `slot` is, for a smoother.
    pub fn slot_role(&self, slot: usize) -> SlotRole {
        let first_bias = self.first_bias();
        match slot.checked_sub(FIRST_OWN) {
            None => SlotRole {
                angle: slot == PSI,
                ..SlotRole::default()
            },
            Some(i) if slot < self.config.motion.state_len() => {
                let own = self.own_states()[i];
                SlotRole {
                    angle: own.kind.is_angle(),
                    reverses: own.kind.reverses_in_time(),
                    shared_prior: None,
                }
            }
            // A sensor state: both passes start from its prior.
            Some(_) if slot < first_bias => {
                let state = self.layout.sensor_state_at(slot);
                SlotRole {
                    angle: false,
                    reverses: state.is_some_and(|s| s.state.kind.reverses_in_time()),
                    shared_prior: state.map(|s| s.state.prior),
                }
            }
            // A pair bias: both passes start from its stationary prior.
            Some(_) => SlotRole {
                shared_prior: self.config.pair_bias.map(|b| b.sigma * b.sigma),
                ..SlotRole::default()
            },
        }
    }

    /// The common range offset state's prior variance, where the filter
    /// learns one.
    pub fn offset_prior(&self) -> Option<f64> {
        let slot = self.layout.slots.slot(StateKind::RangeOffset)?;
        Some(self.layout.sensor_state_at(slot)?.state.prior)
    }

    /// The number of transmitter–receiver pairs.
    pub fn pairs(&self) -> usize {
        self.transmitters.len() * self.body.receiver_count()
    }

    /// The length of the state in use: the motion states, the sensor
    /// states, and the pair biases when there are any.
    pub fn state_len(&self) -> usize {
        self.first_bias() + self.config.pair_bias.map_or(0, |_| self.pairs())
    }

    /// The process noise densities of a track held at rest, of the smooth
    /// model, or of the configured one.
    #[inline]
    pub fn noise_of(&self, at_rest: bool, smooth: bool) -> &[f64; MAX_MOTION_STATES] {
        if at_rest {
            &self.rest_noise
        } else if smooth {
            &self.smooth_noise
        } else {
            &self.process_noise
        }
    }

    /// Propagates the track by `dt` seconds with `motion` (the model the
    /// settings name).
    #[inline]
    pub fn predict<M: Motion, const N: usize>(
        &self,
        motion: M,
        track: &mut TrackState<N>,
        dt: f64,
    ) {
        let Step {
            state,
            jacobian,
            heading,
        } = motion.step(&track.x, track.sin_cos, dt);
        track.x = state;
        track.x[PSI] = wrap_angle(track.x[PSI]);
        track.sin_cos = heading;
        propagate_sparse(&mut track.p, M::JACOBIAN, jacobian.as_ref(), &M::ROW_GROUPS);
        let q = self
            .noise_of(track.at_rest, track.smooth)
            .map(|density| density * dt);
        for (k, qk) in q.iter().enumerate().take(N) {
            track.p[(k, k)] += qk;
        }
        for s in self.layout.sensor_states() {
            track.p[(s.slot, s.slot)] += s.state.density * dt;
        }
        if let Some(bias) = self.config.pair_bias.filter(|_| N > UNBIASED) {
            let first_bias = FIRST_OWN + M::STATES.len() + self.layout.count;
            decay_biases(track, first_bias, &bias, dt);
        }
    }
}

/// Which of a model's own states a body at rest holds at zero: all but
/// angles (a sideslip has no meaning at rest, and is left as it is).
fn held_at_rest(slot: &StateSlot) -> bool {
    !slot.kind.is_angle()
}

/// Holds the body at rest: its speeds and rates zero and certain (a
/// zero-velocity update), so the ranges of the hold add up as in one
/// static fit.
pub(super) fn hold_at_rest<M: Motion, const N: usize>(track: &mut TrackState<N>) {
    for (i, slot) in M::STATES.iter().enumerate() {
        if held_at_rest(slot) {
            let k = FIRST_OWN + i;
            track.x[k] = 0.0;
            track.p.row_mut(k).fill(0.0);
            track.p.column_mut(k).fill(0.0);
        }
    }
}

/// Ends the hold: the speeds and rates get their priors back.
pub(super) fn leave_rest<M: Motion, const N: usize>(
    track: &mut TrackState<N>,
    config: &TightEkfConfig,
) {
    track.at_rest = false;
    // The hold held the position and heading exactly: they get back the
    // process noise of the moments before the ranges showed the motion (a
    // firing interval or two, 0.1 s).
    let held = 0.1;
    for k in [X, Y, PSI] {
        track.p[(k, k)] += config.process_noise_densities()[k] * held;
    }
    for (i, slot) in M::STATES.iter().enumerate() {
        if held_at_rest(slot) {
            let k = FIRST_OWN + i;
            track.p[(k, k)] =
                track.p[(k, k)].max((slot.prior_sigma)(&config.motion_settings()).powi(2));
        }
    }
}

/// The wheels showed the speed changed by `change` (as their reading,
/// widened, was fused) at an unknown moment of the last `elapsed` seconds,
/// all moments alike (docs/maths.md §10.5d): beside the model's
/// prediction the body has gone `change·u` along its heading, u uniform on
/// [0, elapsed]. Its position moves by half of `change·elapsed` = `r`, and
/// gains that run's variance `r²/3` along the heading and, as far as the
/// heading is uncertain, `r²·σ_ψ²` across it (to first order). The
/// position used to gain the whole manoeuvre's spread (0.5 m/s over the
/// interval) every way and no shift: a robot that set off at 1 m/s in the
/// paper's room erred 13.1 mm over the next 0.1 s, now 8.6 mm.
pub(super) fn change_speed<const N: usize>(track: &mut TrackState<N>, change: f64, elapsed: f64) {
    let half = 0.5 * change * elapsed.max(0.0);
    let (s, c) = track.sin_cos;
    track.x[X] += half * c;
    track.x[Y] += half * s;
    let along = half * half / 3.0;
    let across = half * half * track.p[(PSI, PSI)];
    track.p[(X, X)] += along * c * c + across * s * s;
    track.p[(Y, Y)] += along * s * s + across * c * c;
    let shared = (along - across) * s * c;
    track.p[(X, Y)] += shared;
    track.p[(Y, X)] += shared;
}

/// Each bias decays by φ = e^(−dt/τ) and gains σ²(1 − φ²): rows and columns
/// of the biases scale by φ (their block by φ²).
fn decay_biases<const N: usize>(
    track: &mut TrackState<N>,
    first_bias: usize,
    bias: &PairBiasSettings,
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

/// The widest span of the transmitters' heights, metres, that makes them
/// one plane for [`System::unobservable_height`].
const FLAT_SPAN: f64 = 0.1;
/// The median elevation of the transmitters seen from the receivers below
/// which their plane is the tags' own: the ranges' information on the
/// height is then at most a twenty-fifth of that on the plane's position.
const FLAT_ELEVATION: f64 = 0.2;

impl System {
    /// The height's σ the ranges of this layout leave, if they cannot tell
    /// the height, the body's reference point at height `z` (the start's):
    /// no known height, the transmitters within [`FLAT_SPAN`] of one plane,
    /// seen from the receivers at a median elevation below
    /// [`FLAT_ELEVATION`] (docs/maths.md §10.5h). A height `Δz` off the
    /// plane then lengthens a range of horizontal length `r` by only
    /// `Δz²/2r`, and the height's σ is the `Δz` whose lengthening is one
    /// range σ, `√(2 r σ)`, `r` the median range.
    pub fn unobservable_height(&self, z: f64) -> Option<f64> {
        if self.config.known_height.is_some() || self.transmitters.is_empty() {
            return None;
        }
        let heights = self.transmitters.iter().map(|t| t.position.z);
        let (low, high) = heights.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), h| {
            (lo.min(h), hi.max(h))
        });
        if high - low > FLAT_SPAN {
            return None;
        }
        let offsets = self.body.offsets();
        let receivers = z + offsets.iter().map(|o| o.z).sum::<f64>() / offsets.len().max(1) as f64;
        let plane = 0.5 * (low + high);
        // Horizontal distances from the layout's centre stand in for the
        // receivers' own (the start's position is not needed for a median).
        let n = self.transmitters.len() as f64;
        let centre = self.transmitters.iter().fold([0.0; 2], |[x, y], t| {
            [x + t.position.x / n, y + t.position.y / n]
        });
        let mut distances = [0.0; crate::estimator::MAX_TRANSMITTERS];
        for (d, t) in distances.iter_mut().zip(&self.transmitters) {
            *d = (t.position.x - centre[0]).hypot(t.position.y - centre[1]);
        }
        let distances = &mut distances[..self.transmitters.len()];
        distances.sort_by(f64::total_cmp);
        let median = distances[distances.len() / 2];
        let elevation = (plane - receivers).abs() / median.max(f64::MIN_POSITIVE);
        (elevation < FLAT_ELEVATION).then(|| (2.0 * median * self.config.range_sigma).sqrt())
    }
}
