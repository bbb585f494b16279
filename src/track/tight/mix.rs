//! Two manners of motion mixed by the ranges: a variant of the interacting
//! multiple model filter (docs/maths.md §10.5e).
//!
//! The filter's own track moves by the configured (agile) motion model; a
//! second track beside it moves by a smooth one, whose speeds and rates
//! change less. Before each firing the smooth track is drawn toward the
//! own one by the chance that the robot switched to cruising since the
//! last (the own track is left as it is, so it follows a sudden stop as
//! it would alone); each then takes the firing, and the chance of each
//! manner is weighed by how well it foresaw the ranges. The estimate
//! reported is the mixture of the two.

use nalgebra::{DMatrix, DVector, Matrix4, Point3, SVector};

use super::bank::Bank;
use super::config::MotionMix;
use super::firing::{Counts, Fused, Reception};
use super::state::TrackState;
use super::system::System;
use super::track::Track;
use crate::estimator::PoseEstimate;
use crate::geometry::{Pose, wrap_angle};
use crate::track::StateEstimate;
use crate::track::kalman::mirror_lower;
use crate::track::measure::Measurement;
use crate::track::motion::{FIRST_OWN, PSI};

/// The chance the smooth manner is given when the mix starts: the two
/// tracks are then the same, and the ranges soon tell them apart.
const START_PROBABILITY: f64 = 0.5;

/// The least chance either manner keeps, so that a long stretch of one
/// never makes the other unreachable through rounding.
const FLOOR_PROBABILITY: f64 = 1e-6;

/// The smooth track beside the filter's own, and the chance that the robot
/// moves smoothly.
#[derive(Debug)]
pub(super) struct Mix {
    settings: MotionMix,
    /// A bank of one: the track moved by the smooth model, scored by the
    /// chance of the smooth manner given the ranges so far. In use while
    /// the mix runs; it follows the filter's own track only then.
    smooth: Bank<1>,
    /// The same chance foreseen for the firing being fused: after the
    /// chance of a switch, before its ranges.
    foreseen: f64,
    /// The latest interval between firings and the chance of a switch in it.
    switch: (f64, f64),
}

impl Clone for Mix {
    fn clone(&self) -> Self {
        Self {
            settings: self.settings,
            smooth: self.smooth.clone(),
            foreseen: self.foreseen,
            switch: self.switch,
        }
    }

    /// Reuses the smooth track's storage (a checkpoint's): no allocation.
    fn clone_from(&mut self, source: &Self) {
        self.settings = source.settings;
        self.smooth.clone_from(&source.smooth);
        self.foreseen = source.foreseen;
        self.switch = source.switch;
    }
}

impl Mix {
    pub fn new(settings: MotionMix) -> Self {
        Self {
            settings,
            smooth: Bank::new(),
            foreseen: START_PROBABILITY,
            switch: (0.0, 0.0),
        }
    }

    /// Multiplies the smooth track's covariance by `factor`.
    pub fn scale_covariance(&mut self, factor: f64) {
        self.smooth.scale_covariance(factor);
    }

    /// Stops the mix: the filter's own track is reported alone until the
    /// mix starts again from it (a hold, a heading search, a restart, a
    /// set-off: anything done to the own track alone).
    pub fn park(&mut self) {
        self.smooth.clear();
    }

    /// Whether the mix runs: the estimate reported is a mixture.
    #[cfg(all(test, feature = "sim"))]
    pub fn is_running(&self) -> bool {
        self.smooth.in_use() > 0
    }

    /// The smooth track and the chance of its manner, while the mix runs.
    fn smooth(&self) -> Option<(&Track, f64)> {
        Some((self.smooth.track(0)?, self.smooth.score(0)?))
    }

    /// Before a firing received from `time` on: moves the smooth track
    /// toward `agile` (the filter's own track, left as it is) by the chance
    /// that the robot switched to cruising since their time; if the mix
    /// does not run yet, starts it as a copy of `agile`.
    pub fn interact(&mut self, system: &System, agile: &Track, time: f64) {
        let Some(own) = agile.active() else {
            self.park();
            return;
        };
        let Some(mu) = self.smooth.score(0) else {
            if let Some(track) = self.smooth.start(0, agile, START_PROBABILITY) {
                track.set_smooth();
            }
            self.foreseen = START_PROBABILITY;
            return;
        };
        let dt = (time - own.time()).max(0.0);
        // Firings come at one interval, mostly: the chance is kept for it.
        if dt != self.switch.0 {
            self.switch = (dt, -(-dt / self.settings.mean_sojourn).exp_m1());
        }
        let switch = self.switch.1;
        let foreseen = (1.0 - switch) * mu + switch * (1.0 - mu);
        // Where the smooth track starts from: the agile track's share in
        // it, as in the chance that the robot came from there. The agile
        // track is not drawn toward the smooth one: kept as the configured
        // model alone would keep it, it follows a sudden stop at once
        // (docs/maths.md §10.5e).
        let share = switch * (1.0 - mu) / foreseen;
        let smooth = self.smooth.track_mut(0).expect("in use");
        if agile.mix_into(smooth, system, share) {
            self.foreseen = foreseen;
        } else {
            self.park();
        }
    }

    /// Fuses the firing into the smooth track, and weighs the two manners
    /// by how well each foresaw it (`agile`: the own track's take).
    pub fn fuse_firing(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        agile: &Fused,
    ) {
        if self.smooth.score(0).is_none() {
            return;
        }
        // Its counts are the own track's to keep.
        let mut outcome = [(Fused::default(), Counts::default())];
        self.smooth
            .fuse_firing(system, transmitter, arrivals, &mut outcome);
        if self.smooth.score(0).is_none() {
            return;
        }
        let smooth = outcome[0].0;
        // μ' = c L_s / (c L_s + (1 − c) L_a), with c foreseen.
        let odds = (1.0 - self.foreseen) / self.foreseen
            * (agile.log_likelihood - smooth.log_likelihood).exp();
        let mu = 1.0 / (1.0 + odds);
        let mu = if mu.is_finite() {
            mu.clamp(FLOOR_PROBABILITY, 1.0 - FLOOR_PROBABILITY)
        } else {
            self.foreseen
        };
        self.smooth.set_score(0, mu);
    }

    /// Fuses a reading of the robot's own sensors into the smooth track.
    pub fn fuse_reading(&mut self, system: &System, time: f64, reading: &dyn Measurement) {
        if self.smooth.score(0).is_none() {
            return;
        }
        // One that cannot take it is dropped: the mix is parked.
        self.smooth
            .fuse_reading(system, time, reading, &mut [false]);
    }

    /// The mixture of `own` (the filter's own pose) with the smooth track's
    /// `smooth` pose, while the mix runs.
    pub fn pose(
        &self,
        own: PoseEstimate,
        smooth: impl Fn(&Track) -> Option<PoseEstimate>,
    ) -> PoseEstimate {
        let Some((tracks, mu)) = self.smooth() else {
            return own;
        };
        let Some(other) = smooth(tracks) else {
            return own;
        };
        mixed_pose(&own, &other, mu)
    }

    /// The mixture of `own` (the filter's own state) with the smooth
    /// track's, while the mix runs; `angle` tells which slots are angles.
    pub fn state(
        &self,
        own: StateEstimate,
        smooth: impl Fn(&Track) -> Option<StateEstimate>,
        angle: impl Fn(usize) -> bool,
    ) -> StateEstimate {
        let Some(other) = self
            .smooth()
            .and_then(|(tracks, mu)| Some((smooth(tracks)?, mu)))
        else {
            return own;
        };
        let (other, mu) = other;
        if other.mean.len() != own.mean.len() {
            return own;
        }
        let mut d: DVector<f64> = &own.mean - &other.mean;
        for (k, v) in d.iter_mut().enumerate() {
            if angle(k) {
                *v = wrap_angle(*v);
            }
        }
        let mut mean = &own.mean - &d * mu;
        for (k, v) in mean.iter_mut().enumerate() {
            if angle(k) {
                *v = wrap_angle(*v);
            }
        }
        let covariance: DMatrix<f64> = &own.covariance * (1.0 - mu)
            + &other.covariance * mu
            + (&d * d.transpose()) * (mu * (1.0 - mu));
        StateEstimate {
            time: own.time,
            mean,
            covariance,
        }
    }

    /// The mixture of the own track's entry `(mean, variance)` with the
    /// smooth track's entry `k`, while the mix runs.
    pub fn entry(&self, own: (f64, f64), k: usize, angle: bool) -> (f64, f64) {
        let Some((Some(track), mu)) = self.smooth().map(|(t, mu)| (t.active(), mu)) else {
            return own;
        };
        let (mean, variance) = track.entry(k);
        let mut d = own.0 - mean;
        if angle {
            d = wrap_angle(d);
        }
        let mixed = own.0 - mu * d;
        (
            if angle { wrap_angle(mixed) } else { mixed },
            (1.0 - mu) * own.1 + mu * variance + mu * (1.0 - mu) * d * d,
        )
    }
}

/// The mixture of two poses, `mu` of the second.
fn mixed_pose(own: &PoseEstimate, other: &PoseEstimate, mu: f64) -> PoseEstimate {
    let (a, b) = (own.pose, other.pose);
    let d = SVector::<f64, 4>::new(
        a.position.x - b.position.x,
        a.position.y - b.position.y,
        a.position.z - b.position.z,
        wrap_angle(a.heading - b.heading),
    );
    let covariance = match (own.covariance, other.covariance) {
        (Some(pa), Some(pb)) => {
            Some(pa * (1.0 - mu) + pb * mu + (d * d.transpose()) * (mu * (1.0 - mu)))
        }
        _ => None::<Matrix4<f64>>,
    };
    PoseEstimate {
        time: own.time,
        pose: Pose {
            position: Point3::new(
                a.position.x - mu * d.x,
                a.position.y - mu * d.y,
                a.position.z - mu * d.z,
            ),
            heading: wrap_angle(a.heading - mu * d.w),
        },
        covariance,
    }
}

/// The interaction of two tracks of one size (docs/maths.md §10.5e): the
/// smooth track moves toward the agile one by `share`, and its covariance
/// takes in the agile one's and the spread between them.
fn mix_into<const N: usize>(
    agile: &TrackState<N>,
    smooth: &mut TrackState<N>,
    system: &System,
    share: f64,
) {
    let mut d: SVector<f64, N> = agile.x - smooth.x;
    d[PSI] = wrap_angle(d[PSI]);
    let own = system.own_states();
    for (i, slot) in own.iter().enumerate() {
        if slot.kind.is_angle() && FIRST_OWN + i < N {
            d[FIRST_OWN + i] = wrap_angle(d[FIRST_OWN + i]);
        }
    }
    let w = share;
    let c = w * (1.0 - w);
    // The lower triangle, column by column, then mirrored: both
    // covariances are symmetric, and so is the spread d dᵀ.
    let (from, to) = (&agile.p.data.0, &mut smooth.p.data.0);
    for (j, (column, own)) in to.iter_mut().zip(from).enumerate() {
        let cj = c * d[j];
        for i in j..N {
            // The same sums in the same order as entry by entry.
            column[i] = column[i] + w * (own[i] - column[i]) + cj * d[i];
        }
    }
    mirror_lower(&mut smooth.p);
    smooth.x += d * w;
    smooth.heading_changed_by(w * d[PSI]);
    for (i, slot) in own.iter().enumerate() {
        if slot.kind.is_angle() && FIRST_OWN + i < N {
            smooth.x[FIRST_OWN + i] = wrap_angle(smooth.x[FIRST_OWN + i]);
        }
    }
}

impl Track {
    /// Moves `smooth`, of the same size as this track, toward it by
    /// `share` (see `mix`); `false`, `smooth` unchanged, if their sizes
    /// differ.
    pub fn mix_into(&self, smooth: &mut Track, system: &System, share: f64) -> bool {
        match (self, smooth) {
            (Self::Six(a), Self::Six(s)) => mix_into(a, s, system, share),
            (Self::Seven(a), Self::Seven(s)) => mix_into(a, s, system, share),
            (Self::Eight(a), Self::Eight(s)) => mix_into(a, s, system, share),
            (Self::Nine(a), Self::Nine(s)) => mix_into(a, s, system, share),
            (Self::Ten(a), Self::Ten(s)) => mix_into(a, s, system, share),
            (Self::Eleven(a), Self::Eleven(s)) => mix_into(a, s, system, share),
            (Self::Twelve(a), Self::Twelve(s)) => mix_into(a, s, system, share),
            (Self::Biased(a), Self::Biased(s)) => mix_into(a, s, system, share),
            _ => return false,
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn pose(x: f64, heading: f64, variance: f64) -> PoseEstimate {
        PoseEstimate {
            time: 1.0,
            pose: Pose {
                position: Point3::new(x, 2.0, 0.0),
                heading,
            },
            covariance: Some(Matrix4::identity() * variance),
        }
    }

    /// The mixture's mean lies between the two, on the circle for the
    /// heading, and its covariance takes in the spread between them.
    #[test]
    fn a_mixture_of_two_poses_spans_both() {
        let pi = std::f64::consts::PI;
        let (a, b) = (pose(1.0, pi - 0.01, 1e-4), pose(1.1, -pi + 0.03, 4e-4));
        let m = mixed_pose(&a, &b, 0.25);
        assert_relative_eq!(m.pose.position.x, 1.025, epsilon = 1e-12);
        // 0.04 rad apart across ±π: a quarter of the way from a to b.
        assert_relative_eq!(
            m.pose.heading,
            wrap_angle(pi - 0.01 + 0.01),
            epsilon = 1e-12
        );
        let c = m.covariance.unwrap();
        assert_relative_eq!(c[(0, 0)], 0.75e-4 + 1e-4 + 0.1875 * 0.01, epsilon = 1e-12);
        assert_relative_eq!(c[(3, 3)], 0.75e-4 + 1e-4 + 0.1875 * 0.0016, epsilon = 1e-12);
        assert_relative_eq!(c[(0, 3)], 0.1875 * -0.1 * -0.04, epsilon = 1e-12);
        // All of one is that one.
        let same = mixed_pose(&a, &b, 0.0);
        assert_eq!(same.pose, a.pose);
        assert_eq!(same.covariance, a.covariance);
    }
}
