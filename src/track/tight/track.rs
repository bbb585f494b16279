//! The tight filter's estimate between firings, sized once for its model.

use nalgebra::{DMatrix, DVector, Matrix3, Point3, SMatrix, SVector, Vector3};

use super::dispatch::{Fuse, FuseReading, Hold, LeaveRest, Predict, PredictPose, Transition};
use super::firing::Fused;
use super::firing::{Counts, Reception};
use super::start::Start;
use super::state::TrackState;
use super::system::{System, UNBIASED};
use crate::error::Result;
use crate::estimator::PoseEstimate;
use crate::geometry::{Pose, wrap_angle};
use crate::track::StateEstimate;
use crate::track::kalman::positive_semidefinite;
use crate::track::measure::Measurement;
use crate::track::motion::{FIRST_OWN, MAX_MOTION_STATES, PSI};
use crate::track::state_kind::StateKind;

/// The speed's slot: every model's first own state.
const SPEED: usize = FIRST_OWN;
use super::config::MAX_BIASED_PAIRS;

/// The state length of a track with pair biases: room for the longest
/// motion and sensor states and every pair.
const BIASED: usize = UNBIASED + MAX_BIASED_PAIRS;

impl<const N: usize> TrackState<N> {
    /// A track from a fitted start: its state and covariance in the motion
    /// slots, the sensor states at zero with their priors, and independent
    /// pair biases (if `N` has room for them) of variance `bias_variance`
    /// at zero.
    fn from_start(start: &Start, system: &System, bias_variance: f64, at_rest: bool) -> Self {
        let m = system.config.motion.state_len().min(N);
        let prior = |k: usize| {
            let sensor = system.layout.sensor_state_at(k);
            sensor.map_or(bias_variance, |s| s.state.prior)
        };
        let mut x = SVector::<f64, N>::from_fn(|i, _| if i < m { start.x[i] } else { 0.0 });
        let mut p = SMatrix::<f64, N, N>::from_fn(|i, j| match (i < m, j < m) {
            (true, true) => start.p[(i, j)],
            _ if i == j => prior(i),
            _ => 0.0,
        });
        // The offset as the fit's ranges left it, and how it goes with the
        // fit's states.
        let offset_slot = system.layout.slots.slot(StateKind::RangeOffset);
        if let (Some(k), Some(offset)) = (offset_slot.filter(|&k| k < N), start.offset) {
            x[k] = offset.mean;
            p[(k, k)] = offset.variance;
            for i in 0..m {
                p[(i, k)] = offset.cross[i];
                p[(k, i)] = offset.cross[i];
            }
        }
        Self::new(x, p, start.time, at_rest)
    }
}

/// What the filter does with a track of any size: one call per firing or
/// query, inside which everything is sized at compile time.
pub(super) trait DynTrack {
    /// [`System::fuse_firing`].
    fn fuse_firing(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        counts: &mut Counts,
        score: bool,
    ) -> Result<Fused>;

    /// [`System::fuse_reading`].
    fn fuse_reading(
        &mut self,
        system: &System,
        time: f64,
        reading: &dyn Measurement,
    ) -> Result<bool>;

    /// The pose part of the estimate.
    fn pose(&self) -> PoseEstimate;

    /// The pose part predicted to `time` (at or after the track's) by the
    /// motion model, the track unchanged.
    fn pose_at(&self, system: &System, time: f64) -> PoseEstimate;

    /// The first `len` states, their covariance and time, predicted to
    /// `time` by the motion model when that is later than the track's.
    fn state(&self, system: &System, len: usize, time: f64) -> StateEstimate;

    /// State `k`'s mean and variance.
    fn entry(&self, k: usize) -> (f64, f64);

    /// Whether the covariance is positive semi-definite (the full test,
    /// O(N³)).
    fn covariance_is_sound(&self) -> bool;

    /// Multiplies the covariance by `factor` (the range noise learnt
    /// heavier or lighter by as much).
    fn scale_covariance(&mut self, factor: f64);

    /// Sets state `k` to `mean` with `variance`, uncorrelated with the rest.
    fn set_entry(&mut self, k: usize, mean: f64, variance: f64);

    /// Sets the position to `mean` with `covariance`, uncorrelated with
    /// the rest.
    fn set_position(&mut self, mean: Vector3<f64>, covariance: Matrix3<f64>);

    /// Makes the heading unknown: variance `variance`, uncorrelated with
    /// the rest (what one receiver's ranges say of it before it moves).
    fn forget_heading(&mut self, variance: f64);

    /// Sets the heading to `heading` with `variance`, uncorrelated with the
    /// rest: a hypothesis of a heading search.
    fn set_heading(&mut self, heading: f64, variance: f64);

    /// Ends a stationary hold (see [`TrackState::at_rest`]).
    fn leave_rest(&mut self, system: &System);

    /// Starts a stationary hold: speeds and rates zero and certain.
    fn hold(&mut self, system: &System);

    /// [`System::may_be_standing`] of this track.
    fn still(&self, system: &System) -> bool;

    /// [`System::clearly_moving`] of this track.
    fn clearly_moving(&self, system: &System) -> bool;

    /// Whether the track is held at rest.
    fn at_rest(&self) -> bool;

    /// The time of the track's state, seconds.
    fn time(&self) -> f64;

    /// Turns the heading by π and negates the speed: the same course, and
    /// the same ranges for a body of one receiver at its reference point.
    fn reverse_course(&mut self);

    /// Makes the track move by the smooth model of a motion mix.
    fn set_smooth(&mut self);

    /// The Jacobian of [`state`](Self::state)'s prediction to `time`, over
    /// the first `len` states (the identity for a time not after the
    /// track's).
    fn transition(&self, system: &System, len: usize, time: f64) -> DMatrix<f64>;
}

impl<const N: usize> TrackState<N> {
    /// A copy predicted to `time` by the motion model, when that is later
    /// than the track's.
    fn predicted(&self, system: &System, time: f64) -> Self {
        let mut track = *self;
        if time > track.time {
            let dt = time - track.time;
            system.config.motion.visit(Predict {
                system,
                track: &mut track,
                dt,
            });
            track.time = time;
        }
        track
    }
}

impl<const N: usize> DynTrack for TrackState<N> {
    fn fuse_firing(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        counts: &mut Counts,
        score: bool,
    ) -> Result<Fused> {
        system.config.motion.visit(Fuse {
            system,
            track: self,
            transmitter,
            arrivals,
            counts,
            score,
        })
    }

    fn fuse_reading(
        &mut self,
        system: &System,
        time: f64,
        reading: &dyn Measurement,
    ) -> Result<bool> {
        system.config.motion.visit(FuseReading {
            system,
            track: self,
            time,
            reading,
        })
    }

    fn pose(&self) -> PoseEstimate {
        let TrackState { x, p, time, .. } = self;
        PoseEstimate {
            time: *time,
            pose: Pose {
                position: Point3::new(x[0], x[1], x[2]),
                heading: x[PSI],
            },
            covariance: Some(p.fixed_view::<4, 4>(0, 0).into_owned()),
        }
    }

    fn pose_at(&self, system: &System, time: f64) -> PoseEstimate {
        if time <= self.time {
            return self.pose();
        }
        system.config.motion.visit(PredictPose {
            system,
            track: self,
            time,
        })
    }

    fn state(&self, system: &System, len: usize, time: f64) -> StateEstimate {
        let track = self.predicted(system, time);
        let len = len.min(N);
        StateEstimate {
            time: track.time,
            mean: DVector::from_fn(len, |i, _| track.x[i]),
            covariance: DMatrix::from_fn(len, len, |i, j| track.p[(i, j)]),
        }
    }

    fn entry(&self, k: usize) -> (f64, f64) {
        (self.x[k], self.p[(k, k)])
    }

    fn covariance_is_sound(&self) -> bool {
        positive_semidefinite(&self.p)
    }

    fn scale_covariance(&mut self, factor: f64) {
        self.p *= factor;
    }

    fn set_entry(&mut self, k: usize, mean: f64, variance: f64) {
        self.x[k] = mean;
        self.p.row_mut(k).fill(0.0);
        self.p.column_mut(k).fill(0.0);
        self.p[(k, k)] = variance;
    }

    fn set_position(&mut self, mean: Vector3<f64>, covariance: Matrix3<f64>) {
        for k in 0..3 {
            self.p.row_mut(k).fill(0.0);
            self.p.column_mut(k).fill(0.0);
        }
        self.x.fixed_view_mut::<3, 1>(0, 0).copy_from(&mean);
        self.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&covariance);
    }

    fn leave_rest(&mut self, system: &System) {
        system.config.motion.visit(LeaveRest {
            system,
            track: self,
        });
    }

    fn hold(&mut self, system: &System) {
        system.config.motion.visit(Hold { track: self });
    }

    fn still(&self, system: &System) -> bool {
        system.may_be_standing(|k| self.x[k], |k| self.p[(k, k)])
    }

    fn clearly_moving(&self, system: &System) -> bool {
        system.clearly_moving(|k| self.x[k], |k| self.p[(k, k)])
    }

    fn at_rest(&self) -> bool {
        self.at_rest
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn forget_heading(&mut self, variance: f64) {
        self.p.row_mut(PSI).fill(0.0);
        self.p.column_mut(PSI).fill(0.0);
        self.p[(PSI, PSI)] = variance;
    }

    fn set_heading(&mut self, heading: f64, variance: f64) {
        self.forget_heading(variance);
        self.set_heading_mean(heading);
    }

    fn set_smooth(&mut self) {
        self.smooth = true;
    }

    fn transition(&self, system: &System, len: usize, time: f64) -> DMatrix<f64> {
        let mut jacobian = DMatrix::identity(len, len);
        if time > self.time {
            system.config.motion.visit(Transition {
                system,
                track: self,
                dt: time - self.time,
                jacobian: &mut jacobian,
            });
        }
        jacobian
    }

    fn reverse_course(&mut self) {
        self.x[PSI] = wrap_angle(self.x[PSI] + std::f64::consts::PI);
        self.sin_cos = (-self.sin_cos.0, -self.sin_cos.1);
        self.x[SPEED] = -self.x[SPEED];
        // The speed's sign flips: so do its covariances with the rest.
        self.p.row_mut(SPEED).neg_mut();
        self.p.column_mut(SPEED).neg_mut();
    }
}

/// The track, sized for the motion model and the pair biases; `Lost`
/// before the first fix and after a restart.
// Each size is held inline, as its own variant, so copying a track (the
// held copy, the heading search) never allocates; only the pair biases'
// track, far larger, is boxed.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub(super) enum Track {
    Lost,
    Six(TrackState<6>),
    Seven(TrackState<7>),
    Eight(TrackState<8>),
    Nine(TrackState<9>),
    Ten(TrackState<10>),
    Eleven(TrackState<11>),
    Twelve(TrackState<12>),
    Thirteen(TrackState<13>),
    Biased(Box<TrackState<BIASED>>),
}

impl Track {
    /// A track of the model's states (pair biases, of variance
    /// `bias_variance`, if it has them) from a fitted start, held at rest if
    /// `at_rest`.
    pub fn from_start(system: &System, start: &Start, bias_variance: f64, at_rest: bool) -> Self {
        let biased = system.config.pair_bias.is_some();
        match system.state_len() {
            _ if biased => Self::Biased(Box::new(TrackState::from_start(
                start,
                system,
                bias_variance,
                at_rest,
            ))),
            6 => Self::Six(TrackState::from_start(start, system, 0.0, at_rest)),
            7 => Self::Seven(TrackState::from_start(start, system, 0.0, at_rest)),
            8 => Self::Eight(TrackState::from_start(start, system, 0.0, at_rest)),
            9 => Self::Nine(TrackState::from_start(start, system, 0.0, at_rest)),
            10 => Self::Ten(TrackState::from_start(start, system, 0.0, at_rest)),
            11 => Self::Eleven(TrackState::from_start(start, system, 0.0, at_rest)),
            12 => Self::Twelve(TrackState::from_start(start, system, 0.0, at_rest)),
            13 => Self::Thirteen(TrackState::from_start(start, system, 0.0, at_rest)),
            _ => unreachable!(
                "motion states are 6 to {MAX_MOTION_STATES} and sensor states 0 to 5, \
                 checked by the models' test"
            ),
        }
    }

    /// Copies `other` in, reusing the storage of a track with pair biases
    /// (only a change between lost and biased allocates).
    /// Multiplies the covariance by `factor`, if the track is active.
    pub fn scale_covariance(&mut self, factor: f64) {
        if let Some(track) = self.active_mut() {
            track.scale_covariance(factor);
        }
    }

    pub fn copy_from(&mut self, other: &Track) {
        match (self, other) {
            (Self::Biased(to), Self::Biased(from)) => **to = **from,
            (to, from) => *to = from.clone(),
        }
    }

    /// The track, whatever its size; `None` while lost.
    pub fn active(&self) -> Option<&dyn DynTrack> {
        match self {
            Self::Lost => None,
            Self::Six(t) => Some(t),
            Self::Seven(t) => Some(t),
            Self::Eight(t) => Some(t),
            Self::Nine(t) => Some(t),
            Self::Ten(t) => Some(t),
            Self::Eleven(t) => Some(t),
            Self::Twelve(t) => Some(t),
            Self::Thirteen(t) => Some(t),
            Self::Biased(t) => Some(t.as_ref()),
        }
    }

    /// [`active`](Self::active), to change.
    pub fn active_mut(&mut self) -> Option<&mut dyn DynTrack> {
        match self {
            Self::Lost => None,
            Self::Six(t) => Some(t),
            Self::Seven(t) => Some(t),
            Self::Eight(t) => Some(t),
            Self::Nine(t) => Some(t),
            Self::Ten(t) => Some(t),
            Self::Eleven(t) => Some(t),
            Self::Twelve(t) => Some(t),
            Self::Thirteen(t) => Some(t),
            Self::Biased(t) => Some(t.as_mut()),
        }
    }
}
