//! Telling a robot at rest from a slow one: a second track, held at rest.
//!
//! The motion model lets a standing robot's speed wander with its
//! acceleration noise (a robot may set off at any moment), so at rest the
//! track follows the ranges' noise: 6.2 mm RMS in the paper's room, where
//! the same ranges fitted with the body known to stand reach about 1 mm.
//! While the track's speeds and rates are all within two standard
//! deviations of zero, a copy of it runs held at rest (speeds and rates
//! zero and certain, no motion process noise: a zero-velocity update), and
//! every firing's ranges score the two by their likelihood. The held copy
//! is reported while the ranges favour it. When the robot sets off they
//! stop favouring it within a firing or two (at 1 m/s a range moves ten
//! times its noise in one firing interval), and the moving track, which
//! ran all along, is reported again; the copy is dropped once it is
//! clearly less likely (docs/maths.md §10.5b).

use super::bank::Bank;
use super::firing::{Counts, Fused, Reception};
use super::system::System;
use super::track::Track;
use crate::track::kalman::chi_square_quantile;
use crate::track::measure::Measurement;

/// The most the held copy's log-likelihood may lead the moving track's
/// by: the margin a start must overcome before the moving track is
/// reported again (one firing at walking pace).
const MAX_LEAD: f64 = 6.0;

/// How much less likely than the moving track the latest firing may have
/// made the held copy for it still to be reported.
const HIDE_BELOW: f64 = 3.0;

/// How far the held copy may fall behind before it is dropped.
const DROP_BELOW: f64 = -8.0;

/// The held copy and how the ranges judge it against the moving track.
#[derive(Debug)]
pub(super) struct HeldCopy {
    /// A bank of one: the copy, scored by its lead, the log-likelihood of
    /// the ranges since it was made, held copy minus moving track, within
    /// [`DROP_BELOW`, `MAX_LEAD`].
    copy: Bank<1>,
    /// The moving track before the latest firing, kept while the held copy
    /// was reported: the state to fuse that firing from again if it turns
    /// out to be the robot setting off.
    before: Track,
    /// The latest firing's part of the lead.
    last: f64,
    /// Whether the latest firing's ranges fitted the held copy (their NIS
    /// below the χ² quantile chance exceeds once in a hundred).
    fits: bool,
    /// What the latest firing did to the copy.
    fused: Fused,
}

impl Clone for HeldCopy {
    fn clone(&self) -> Self {
        Self {
            copy: self.copy.clone(),
            before: self.before.clone(),
            last: self.last,
            fits: self.fits,
            fused: self.fused,
        }
    }

    /// Into the storage already held (a history's checkpoint).
    fn clone_from(&mut self, source: &Self) {
        self.copy.clone_from(&source.copy);
        self.before.copy_from(&source.before);
        self.last = source.last;
        self.fits = source.fits;
        self.fused = source.fused;
    }
}

impl HeldCopy {
    /// No held copy yet.
    pub fn new() -> Self {
        Self {
            copy: Bank::new(),
            before: Track::Lost,
            last: 0.0,
            fits: true,
            fused: Fused::default(),
        }
    }

    /// Whether a held copy is running (the moving track is then scored).
    pub fn is_active(&self) -> bool {
        self.copy.in_use() > 0
    }

    /// The held copy, when the ranges favour it over the moving track, and
    /// the latest firing's ranges neither fitted it badly nor clearly
    /// favoured the moving track: the first firing after a sudden start
    /// seldom refutes the hold at once, but it does one of these.
    pub fn leading(&self) -> Option<&Track> {
        let lead = self.copy.score(0)?;
        let favoured = lead > 0.0 && self.last > -HIDE_BELOW && self.fits;
        self.copy.track(0).filter(|_| favoured)
    }

    /// Multiplies the copy's covariances by `factor`.
    pub fn scale_covariance(&mut self, factor: f64) {
        self.copy.scale_covariance(factor);
        self.before.scale_covariance(factor);
    }

    /// What the latest firing did to the copy, while the copy leads and
    /// that firing's ranges fitted it (not the first firings of a robot
    /// setting off, before its lead is gone).
    pub fn leading_fused(&self) -> Option<&Fused> {
        self.leading().filter(|_| self.fits).map(|_| &self.fused)
    }

    /// Drops the held copy (the track starts again, or moves).
    pub fn clear(&mut self) {
        self.copy.clear();
    }

    /// Before a firing the held copy leads: keeps `main`, the moving track.
    /// If the firing ends the lead, it is the first to show the robot
    /// setting off, and the moving track, which has stood for as long as the
    /// copy was held, took it with the small speed spread of a robot
    /// standing: fused again from here with the speed widened, it follows
    /// the start at once (docs/maths.md §10.5b).
    pub fn keep_before(&mut self, main: &Track) {
        self.before.copy_from(main);
    }

    /// Swaps `main` with the moving track kept by
    /// [`keep_before`](Self::keep_before).
    pub fn swap_before(&mut self, main: &mut Track) {
        std::mem::swap(&mut self.before, main);
    }

    /// Before a firing: starts a held copy of `main` if none runs and
    /// `main` may be standing.
    pub fn consider(&mut self, system: &System, main: &Track) {
        if self.is_active() || !system.config.detect_rest {
            return;
        }
        let Some(core) = main.active() else {
            return;
        };
        if core.at_rest() || !core.still(system) {
            return;
        }
        if let Some(held) = self.copy.start(0, main, 0.0) {
            held.hold(system);
            self.last = 0.0;
            self.fits = true;
        }
    }

    /// Fuses the firing the moving track has just taken (scored, as
    /// `moving`) into the held copy, and weighs the two. A copy that cannot
    /// take it, that the ranges no longer hold at rest, or that falls
    /// clearly behind is dropped.
    pub fn fuse_firing(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        moving: &Fused,
    ) {
        if !self.is_active() {
            return;
        }
        let mut outcome = [(Fused::default(), Counts::default())];
        self.copy
            .fuse_firing(system, transmitter, arrivals, &mut outcome);
        let (Some(lead), Some(held)) = (self.copy.score(0), self.copy.active(0)) else {
            return;
        };
        let fused = outcome[0].0;
        self.fused = fused;
        // Ranges the moving track takes and the held copy refuses: the
        // body has moved.
        if !held.at_rest() || fused.rejected > moving.rejected {
            self.copy.clear();
            return;
        }
        self.last = fused.log_likelihood - moving.log_likelihood;
        let lead = (lead + self.last).min(MAX_LEAD);
        let tested = fused.accepted;
        self.fits = tested == 0 || fused.nis <= chi_square_quantile(tested, 2.326);
        if lead > DROP_BELOW {
            self.copy.set_score(0, lead);
        } else {
            self.copy.clear();
        }
    }

    /// Fuses a reading of the robot's own sensors into the held copy; one
    /// that shows the body moving (the wheels turning) drops it.
    pub fn fuse_reading(&mut self, system: &System, time: f64, reading: &dyn Measurement) {
        if !self.is_active() {
            return;
        }
        let mut taken = [false];
        self.copy.fuse_reading(system, time, reading, &mut taken);
        if self.copy.active(0).is_some_and(|held| !held.at_rest()) {
            self.copy.clear();
        }
    }
}
