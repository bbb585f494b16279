//! The work each [`DynTrack`](super::track::DynTrack) call hands to the
//! motion model named at run time ([`MotionModel::visit`](crate::MotionModel)):
//! everything below the call is compiled for that model and the track's size.

use nalgebra::{DMatrix, Matrix4, Point3};

use super::firing::{Counts, Fused, Reception};
use super::state::TrackState;
use super::system::{System, UNBIASED};
use crate::error::Result;
use crate::estimator::PoseEstimate;
use crate::geometry::{Pose, wrap_angle};
use crate::track::measure::Measurement;
use crate::track::motion::{FIRST_OWN, Motion, MotionVisitor, PSI};

/// [`System::fuse_firing`] with the configured motion model.
pub(super) struct Fuse<'a, const N: usize> {
    pub system: &'a System,
    pub track: &'a mut TrackState<N>,
    pub transmitter: usize,
    pub arrivals: &'a [Reception],
    pub counts: &'a mut Counts,
    pub score: bool,
}
impl<const N: usize> MotionVisitor for Fuse<'_, N> {
    type Output = Result<Fused>;

    #[inline(always)]
    fn visit<M: Motion>(self, motion: M) -> Result<Fused> {
        self.system.fuse_firing(
            motion,
            self.transmitter,
            self.arrivals,
            self.track,
            self.counts,
            self.score,
        )
    }
}
/// [`System::fuse_reading`] with the configured motion model.
pub(super) struct FuseReading<'a, const N: usize> {
    pub system: &'a System,
    pub track: &'a mut TrackState<N>,
    pub time: f64,
    pub reading: &'a dyn Measurement,
}
impl<const N: usize> MotionVisitor for FuseReading<'_, N> {
    type Output = Result<bool>;

    #[inline(always)]
    fn visit<M: Motion>(self, motion: M) -> Result<bool> {
        self.system
            .fuse_reading(motion, self.track, self.time, self.reading)
    }
}
/// [`DynTrack::pose_at`]: the pose part of [`System::predict`] alone. Of
/// `P' = (I + E) P (I + E)ᵀ + Q` only the pose rows and columns are formed,
/// from the rows of `E` that move the pose: a few dozen products instead of
/// a whole prediction, and no copy of the track.
pub(super) struct PredictPose<'a, const N: usize> {
    pub system: &'a System,
    pub track: &'a TrackState<N>,
    pub time: f64,
}
impl<const N: usize> MotionVisitor for PredictPose<'_, N> {
    type Output = PoseEstimate;

    #[inline(always)]
    fn visit<M: Motion>(self, motion: M) -> PoseEstimate {
        const POSE: usize = 4;
        let TrackState { x, p, .. } = self.track;
        let dt = self.time - self.track.time;
        let step = motion.step(x, self.track.sin_cos, dt);
        let e = step.jacobian.as_ref();
        // G = the pose rows of (I + E)·P, in the columns the pose's
        // covariance reads: its own and those E moves it by, all of them
        // motion states (not the sensors' or the pairs' beyond).
        let motion = (FIRST_OWN + M::STATES.len()).min(N);
        let mut g = [[0.0; N]; POSE];
        for (i, row) in g.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate().take(motion) {
                *v = p[(i, c)];
            }
        }
        for (&(r, k), &value) in M::JACOBIAN.iter().zip(e) {
            if r < POSE {
                for (c, v) in g[r].iter_mut().enumerate().take(motion) {
                    *v += value * p[(k, c)];
                }
            }
        }
        // P' = G·(I + E)ᵀ in the pose columns, plus the process noise.
        let mut covariance = Matrix4::from_fn(|i, j| g[i][j]);
        for (&(r, k), &value) in M::JACOBIAN.iter().zip(e) {
            if r < POSE {
                for (i, row) in g.iter().enumerate() {
                    covariance[(i, r)] += value * row[k];
                }
            }
        }
        let noise = self.system.noise_of(self.track.at_rest, self.track.smooth);
        for k in 0..POSE {
            covariance[(k, k)] += noise[k] * dt;
        }
        let s = step.state;
        PoseEstimate {
            time: self.time,
            pose: Pose {
                position: Point3::new(s[0], s[1], s[2]),
                heading: wrap_angle(s[PSI]),
            },
            covariance: Some(covariance),
        }
    }
}
/// [`DynTrack::transition`]: `I + E` of the motion step, and the pair biases'
/// decay `φ` on their diagonal.
pub(super) struct Transition<'a, const N: usize> {
    pub system: &'a System,
    pub track: &'a TrackState<N>,
    pub dt: f64,
    pub jacobian: &'a mut DMatrix<f64>,
}
impl<const N: usize> MotionVisitor for Transition<'_, N> {
    type Output = ();

    fn visit<M: Motion>(self, motion: M) {
        let len = self.jacobian.nrows();
        let step = motion.step(&self.track.x, self.track.sin_cos, self.dt);
        for (&(r, c), &value) in M::JACOBIAN.iter().zip(step.jacobian.as_ref()) {
            if r < len && c < len {
                self.jacobian[(r, c)] += value;
            }
        }
        if let Some(bias) = self.system.config.pair_bias.filter(|_| N > UNBIASED) {
            let phi = (-self.dt / bias.correlation_time).exp();
            for k in self.system.first_bias()..len {
                self.jacobian[(k, k)] = phi;
            }
        }
    }
}
/// [`leave_rest`](super::system::leave_rest) with the configured motion model.
pub(super) struct LeaveRest<'a, const N: usize> {
    pub system: &'a System,
    pub track: &'a mut TrackState<N>,
}
impl<const N: usize> MotionVisitor for LeaveRest<'_, N> {
    type Output = ();

    fn visit<M: Motion>(self, _motion: M) {
        super::system::leave_rest::<M, N>(self.track, &self.system.config);
    }
}
/// [`super::system::hold_at_rest`] with the configured motion model.
pub(super) struct Hold<'a, const N: usize> {
    pub track: &'a mut TrackState<N>,
}
impl<const N: usize> MotionVisitor for Hold<'_, N> {
    type Output = ();

    fn visit<M: Motion>(self, _motion: M) {
        super::system::hold_at_rest::<M, N>(self.track);
        self.track.at_rest = true;
    }
}
/// [`System::predict`] with the configured motion model.
pub(super) struct Predict<'a, const N: usize> {
    pub system: &'a System,
    pub track: &'a mut TrackState<N>,
    pub dt: f64,
}
impl<const N: usize> MotionVisitor for Predict<'_, N> {
    type Output = ();

    fn visit<M: Motion>(self, motion: M) {
        self.system.predict(motion, self.track, self.dt);
    }
}
