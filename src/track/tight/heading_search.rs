//! Finding the heading of a body of one receiver once it moves.
//!
//! One receiver's ranges say nothing of the heading while the body stands
//! still; once it moves, the heading shows only through the course the
//! ranges trace. A single EKF, its heading unknown (σ ≈ 104°), linearises
//! the motion about whatever heading it holds: with odometry saying
//! 0.5 m/s it drives the estimate off that way (112 mm off 0.2 s after a
//! start in the paper's room) until the ranges pull it round. The search
//! instead runs the filter from [`HYPOTHESES`] headings around the circle
//! at once, each within a sector's width of the truth for one of them, so
//! its linearisation holds, and weighs them by how likely each made the
//! ranges it then saw: a Gaussian-sum filter over the heading. A hypothesis
//! far less likely than the best is dropped, and two that have come to the
//! same course are one; the one left, once it knows its heading, is the
//! track (docs/maths.md §10.5a).

use std::f64::consts::{PI, TAU};

use super::bank::Bank;
use super::firing::{Counts, Fused, Reception};
use super::system::System;
use super::track::Track;
use crate::error::{Error, Result};
use crate::geometry::wrap_angle;
use crate::track::measure::Measurement;
use crate::track::motion::{FIRST_OWN, PSI, X, Y};
use crate::track::state_kind::StateKind;
use nalgebra::{Matrix3, Vector3};

/// Headings tried, evenly around the circle.
pub(super) const HYPOTHESES: usize = 8;

/// Each hypothesis's heading variance: half its sector's width as σ
/// (22.5°), so neighbouring hypotheses overlap.
const SECTOR_VARIANCE: f64 = (PI / HYPOTHESES as f64) * (PI / HYPOTHESES as f64);

/// How much less log-likelihood than the best a hypothesis may have before
/// it is dropped: a likelihood ratio of e⁻¹², which a heading 45° off
/// reaches within a few ranges of a robot moving at walking pace, and the
/// right one does not from noise.
const DROP_BELOW_BEST: f64 = 12.0;

/// Two hypotheses closer than this in heading, radians (10°) ...
const SAME_HEADING: f64 = 0.175;
/// ... and in position, metres, have come to the same course.
const SAME_POSITION: f64 = 0.03;

/// The hypotheses: a bank of tracks, each scored by its log-likelihood
/// since it was seeded, and the search running while any is in use.
#[derive(Debug, Clone)]
pub(super) struct HeadingSearch {
    hypotheses: Bank<HYPOTHESES>,
    /// The rate sensors' states (the gyro's bias, the wheels' yaw-rate
    /// scale) as the track held them before the search: slot, mean and
    /// variance. The hypotheses hold them fixed; see [`thaw`](Self::thaw).
    frozen: [Option<(usize, f64, f64)>; 2],
}

impl HeadingSearch {
    /// An idle search.
    pub fn new() -> Self {
        Self {
            hypotheses: Bank::new(),
            frozen: [None; 2],
        }
    }

    /// Multiplies every hypothesis's covariance by `factor`.
    pub fn scale_covariance(&mut self, factor: f64) {
        self.hypotheses.scale_covariance(factor);
    }

    /// Whether the hypotheses are running.
    pub fn is_seeded(&self) -> bool {
        self.hypotheses.in_use() > 0
    }

    /// Stops the search (the track knows its heading, or starts again),
    /// giving `main` back the rate sensors' states.
    pub fn clear(&mut self, main: &mut Track) {
        self.thaw(main);
        self.hypotheses.clear();
    }

    /// Puts the rate sensors' states held fixed during the search back
    /// into `main`, as they were before it (their mean and variance,
    /// uncorrelated with the rest). A hypothesis that turns to its
    /// course would explain the turn as a gyro bias or a yaw-rate scale
    /// (the wheels' scale was learnt as −0.08 to −0.35 against a true
    /// +0.1, sure to ±0.03), so the hypotheses learn neither.
    pub fn thaw(&mut self, main: &mut Track) {
        if let Some(core) = main.active_mut() {
            for &(slot, mean, variance) in self.frozen.iter().flatten() {
                core.set_entry(slot, mean, variance);
            }
        }
        self.frozen = [None; 2];
    }

    /// Starts the hypotheses from `track`: its state, with the heading set
    /// around the circle from its own, and the rate sensors' states fixed.
    pub fn seed(&mut self, system: &System, track: &Track) {
        let Some(core) = track.active() else {
            return;
        };
        let heading = core.entry(PSI).0;
        // A search seeded again (every hypothesis lost) keeps what the
        // track held before the first.
        if self.frozen.iter().all(Option::is_none) {
            let slots = [StateKind::GyroBias, StateKind::YawRateScale]
                .map(|kind| system.layout.slots.slot(kind));
            self.frozen = slots.map(|slot| {
                let slot = slot?;
                let (mean, variance) = core.entry(slot);
                Some((slot, mean, variance))
            });
        }
        for k in 0..HYPOTHESES {
            let turn = TAU * k as f64 / HYPOTHESES as f64;
            if let Some(core) = self.hypotheses.start(k, track, 0.0) {
                core.set_heading(heading + turn, SECTOR_VARIANCE);
                for &(slot, mean, _) in self.frozen.iter().flatten() {
                    core.set_entry(slot, mean, 0.0);
                }
            }
        }
    }

    /// Fuses a firing into every hypothesis, seeding them from `main`
    /// first if they are not running, and scores each by its ranges'
    /// likelihood. Returns the likeliest's outcome, recorded in `counts`;
    /// a hypothesis that cannot take the firing is dropped. If none can,
    /// the search stops (the next firing seeds it again from `main`, which
    /// this call leaves unchanged) and the first error is returned.
    pub fn fuse_firing(
        &mut self,
        system: &System,
        main: &Track,
        transmitter: usize,
        arrivals: &[Reception],
        counts: &mut Counts,
    ) -> Result<Fused> {
        if !self.is_seeded() {
            self.seed(system, main);
        }
        let mut outcomes = [(Fused::default(), Counts::default()); HYPOTHESES];
        let error = self
            .hypotheses
            .fuse_firing(system, transmitter, arrivals, &mut outcomes);
        for (k, (fused, _)) in outcomes.iter().enumerate() {
            if let Some(so_far) = self.hypotheses.score(k) {
                self.hypotheses.set_score(k, so_far + fused.log_likelihood);
            }
        }
        let Some(best) = self.hypotheses.best() else {
            return Err(error.unwrap_or(Error::CovarianceNotPositive));
        };
        let (fused, seen) = outcomes[best];
        counts.record(&fused, seen.manoeuvres > 0);
        Ok(fused)
    }

    /// The robot has set off from a stand: every hypothesis's speeds as
    /// unknown as when a hold ends.
    pub fn set_off(&mut self, system: &System) {
        for k in 0..HYPOTHESES {
            if let Some(core) = self.hypotheses.active_mut(k) {
                core.leave_rest(system);
            }
        }
    }

    /// Fuses a reading of the robot's own sensors into every hypothesis
    /// (unscored: the rates and speeds it reads do not depend on the
    /// heading). Returns whether the likeliest took it.
    pub fn fuse_reading(
        &mut self,
        system: &System,
        time: f64,
        reading: &dyn Measurement,
    ) -> Result<bool> {
        let mut taken = [false; HYPOTHESES];
        let error = self
            .hypotheses
            .fuse_reading(system, time, reading, &mut taken);
        match self.hypotheses.best() {
            Some(best) => Ok(taken[best]),
            None => Err(error.unwrap_or(Error::CovarianceNotPositive)),
        }
    }

    /// After a firing: drops the unlikely hypotheses and the duplicates
    /// (turning first, when the speed's sign is not measured, a course
    /// driven backwards into the same course forwards), and puts the
    /// likeliest into `main`. Returns whether the search is over: one
    /// hypothesis left whose heading variance is below `found`. A body
    /// standing still keeps every hypothesis (its ranges fit them alike),
    /// each learning that its speed is zero; restarting them from the
    /// likeliest at every firing instead would forget, with the heading's
    /// correlations, what the ranges said of the speed (a one-receiver
    /// track standing at the start then kept a speed of 0.4 m/s).
    pub fn settle(&mut self, main: &mut Track, found: f64, reverse: bool) -> bool {
        let Some(best) = self.hypotheses.best() else {
            return false;
        };
        let top = self.hypotheses.score(best).unwrap_or(0.0);
        for k in 0..HYPOTHESES {
            let likely = self
                .hypotheses
                .score(k)
                .is_some_and(|s| s >= top - DROP_BELOW_BEST);
            match self.hypotheses.active_mut(k).filter(|_| likely) {
                Some(core) => {
                    let (speed, variance) = core.entry(FIRST_OWN);
                    if reverse && speed < -3.0 * variance.sqrt() {
                        core.reverse_course();
                    }
                }
                None => self.hypotheses.drop_member(k),
            }
        }
        self.drop_duplicates();
        let Some(best) = self.hypotheses.best() else {
            return false;
        };
        let known = self
            .hypotheses
            .active(best)
            .is_some_and(|c| c.entry(PSI).1 < found);
        if self.hypotheses.in_use() == 1 && known {
            main.copy_from(self.hypotheses.track(best).expect("in use"));
            self.thaw(main);
            self.hypotheses.clear();
            return true;
        }
        self.report(main);
        false
    }

    /// Puts the likeliest hypothesis into `main` (after a reading). While
    /// others are still likely its heading is reported as unknown and its
    /// position as the hypotheses' mixture: their mean weighted by their
    /// likelihoods, and its covariance (each one's, and their spread about
    /// the mean). As a robot of one receiver sets off, hypotheses on
    /// different courses run apart; the likeliest alone, which may change
    /// from firing to firing, erred by up to 55 mm in the six-transmitter
    /// room.
    pub fn report(&self, main: &mut Track) {
        let bank = &self.hypotheses;
        let Some(best) = bank.best() else {
            return;
        };
        main.copy_from(bank.track(best).expect("in use"));
        if bank.in_use() <= 1 {
            return;
        }
        let top = bank.score(best).unwrap_or(0.0);
        let hypotheses = || {
            (0..HYPOTHESES).filter_map(move |k| {
                let weight = (bank.score(k)? - top).exp();
                let pose = bank.active(k)?.pose();
                let p = pose.covariance?.fixed_view::<3, 3>(0, 0).into_owned();
                Some((weight, pose.pose.position.coords, p))
            })
        };
        let total: f64 = hypotheses().map(|(w, _, _)| w).sum();
        let mean = hypotheses().fold(Vector3::zeros(), |sum, (w, m, _)| sum + w * m) / total;
        let covariance = hypotheses().fold(Matrix3::zeros(), |sum, (w, m, p)| {
            let d = m - mean;
            sum + w * (p + d * d.transpose())
        }) / total;
        if let Some(core) = main.active_mut() {
            core.forget_heading(super::start::UNKNOWN_HEADING_VARIANCE);
            let finite = mean.iter().chain(covariance.iter()).all(|v| v.is_finite());
            if finite {
                core.set_position(mean, covariance);
            }
        }
    }

    /// Drops the less likely of any two hypotheses on the same course.
    fn drop_duplicates(&mut self) {
        for i in 0..HYPOTHESES {
            for j in i + 1..HYPOTHESES {
                let bank = &self.hypotheses;
                let (Some(a), Some(b)) = (bank.score(i), bank.score(j)) else {
                    continue;
                };
                let (Some(p), Some(q)) = (bank.active(i), bank.active(j)) else {
                    continue;
                };
                let apart = |k: usize| p.entry(k).0 - q.entry(k).0;
                let same = wrap_angle(apart(PSI)).abs() < SAME_HEADING
                    && apart(X).hypot(apart(Y)) < SAME_POSITION;
                if same {
                    let worse = if a >= b { j } else { i };
                    self.hypotheses.drop_member(worse);
                }
            }
        }
    }
}

#[cfg(test)]
#[path = "heading_search_tests.rs"]
mod tests;
