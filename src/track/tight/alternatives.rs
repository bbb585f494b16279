//! The rules between the track and the alternatives the run keeps beside
//! it, for one firing: the heading search of a body of one receiver
//! (docs/maths.md §10.5a), the copy held at rest (§10.5b) and the motion
//! mix (§10.5e). While the heading is unknown the search takes the firing
//! and the mix is parked; else the moving track takes it, with the mix
//! beside it unless the held copy leads; the held copy is weighed against
//! whichever took it; and a firing that ends the held copy's lead is the
//! robot setting off. Then the covariance's check, the window of misfits,
//! and a restart or the heading's upkeep.

use super::firing::{Counts, Fused, Reception};
use super::run::{HEADING_FOUND, Phase, RunState};
use super::start::{self, Carried};
use super::system::System;
use super::track::Track;
use crate::error::Result;
use crate::track::motion::{ALPHA, FIRST_OWN, PSI, Z};

/// Firings between full checks of the covariance (an LDLᵀ factorisation,
/// N³/6 multiply-adds: about 220 for the eleven unbiased states, 13,000
/// with 32 pair biases): a small share of the work, and a covariance
/// broken by rounding is caught within a few seconds.
const FULL_CHECK_INTERVAL: usize = 64;
/// A prediction longer than this (seconds, many firing intervals) is
/// followed by a full check of the covariance too: across a long gap the
/// process noise grows the variances by many orders of magnitude, and the
/// firing after it shrinks them again, where rounding can leave the
/// covariance indefinite with every variance still positive (after 661 s
/// with the largest accepted noise densities and ranges of 10⁻⁸ m, an
/// eigenvalue of −38 beside one of 66,000).
const LONG_PREDICTION: f64 = 1.0;

impl RunState {
    /// Fuses a firing's arrivals into the track; a window of misfits (or
    /// two cycles of manoeuvres) loses it, to be started again from the
    /// firings of that window.
    /// `more_of_the_last`: the arrivals belong to the previous event's
    /// firing, delivered apart, and count with it.
    pub(super) fn fuse(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        more_of_the_last: bool,
    ) -> Result<()> {
        let phase = self.phase(system);
        if phase == Phase::Lost {
            return Ok(());
        }
        self.held.consider(system, &self.track);
        // An event may bring no usable range (an arrival delivered apart).
        let predicted_for = match (self.track.active(), arrivals.first()) {
            (Some(track), Some(first)) => first.received - track.time(),
            _ => 0.0,
        };
        let fused = match phase {
            Phase::Searching => self.fuse_searching(system, transmitter, arrivals)?,
            _ => self.fuse_moving(system, transmitter, arrivals)?,
        };
        // The reported track's innovations: the held copy's while it leads
        // (a wandering error shows fully only to a track of long memory),
        // else the moving track's. A heading hypothesis's say as much of
        // its heading as of the noise, and a manoeuvre's of the motion.
        let reported = *self.held.leading_fused().unwrap_or(&fused);
        let learns = phase != Phase::Searching && !reported.manoeuvre;
        if let Some(noise) = self.noise.as_mut().filter(|_| learns) {
            noise.learn(reported.seen());
            if let Some(change) = noise.rescale() {
                self.scale_covariances(change);
            }
        }
        self.after_firing(system, &fused, predicted_for, more_of_the_last);
        Ok(())
    }
    /// Multiplies every track's covariance by `factor`: the range noise
    /// learnt heavier or lighter by as much, which the information the
    /// ranges fused so far gave was too (docs/maths.md §10.3a).
    fn scale_covariances(&mut self, factor: f64) {
        self.track.scale_covariance(factor);
        self.held.scale_covariance(factor);
        if let Some(mix) = self.mix.as_deref_mut() {
            mix.scale_covariance(factor);
        }
        if let Some(search) = self.search.as_deref_mut() {
            search.scale_covariance(factor);
        }
    }
    /// A firing while a body of one receiver searches for its heading: into
    /// every hypothesis (the mix parked), and the held copy weighed against
    /// the likeliest.
    fn fuse_searching(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
    ) -> Result<Fused> {
        // A firing that ends the held copy's lead shows the robot setting
        // off (docs/maths.md §10.5b).
        let was_leading = self.held.leading().is_some();
        let search = self.search.as_deref_mut().expect("the caller checked");
        if let Some(mix) = self.mix.as_deref_mut() {
            mix.park();
        }
        let fused =
            search.fuse_firing(system, &self.track, transmitter, arrivals, &mut self.counts)?;
        // Standing, the heading no range sees does not matter: the held copy
        // is weighed against the likeliest hypothesis.
        self.held.fuse_firing(system, transmitter, arrivals, &fused);
        if was_leading && self.held.leading().is_none() {
            // The firing that ends the copy's lead shows the tag setting off:
            // each hypothesis has stood beside it, its speed spread a
            // standing tag's.
            search.set_off(system);
        }
        Ok(fused)
    }
    /// A firing into the moving track, the mix beside it when it runs and
    /// the held copy weighed against it; one that ends the held copy's lead
    /// is fused again as a setting off.
    fn fuse_moving(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
    ) -> Result<Fused> {
        let was_leading = self.held.leading().is_some();
        if was_leading {
            self.held.keep_before(&self.track);
        }
        let counts = self.counts;
        let mixing = self.mix_before(system, arrivals, was_leading);
        let fused = self.fuse_track(system, transmitter, arrivals, mixing)?;
        if let Some(mix) = self.mix.as_deref_mut().filter(|_| mixing) {
            mix.fuse_firing(system, transmitter, arrivals, &fused);
        }
        self.held.fuse_firing(system, transmitter, arrivals, &fused);
        Ok(if was_leading && self.held.leading().is_none() {
            self.fuse_set_off(system, transmitter, arrivals, fused, counts)
        } else {
            fused
        })
    }
    /// After a firing (`predicted_for` seconds after the track's time
    /// before it): the covariance's full check now and then, the window of
    /// misfits, and a restart from that window when no motion change
    /// explains it; else the heading's upkeep.
    fn after_firing(
        &mut self,
        system: &System,
        fused: &Fused,
        predicted_for: f64,
        more_of_the_last: bool,
    ) {
        let track = self.track.active_mut().expect("the caller checked");
        self.counts.firings += 1;
        // Each step checks the covariance's diagonal; this, the whole of it,
        // now and then, as rounding would break it slowly if at all.
        let unsound = (self.counts.firings.is_multiple_of(FULL_CHECK_INTERVAL)
            || predicted_for > LONG_PREDICTION)
            && !track.covariance_is_sound();
        let manoeuvring = self.counts.consecutive_manoeuvres > 2 * system.transmitters.len();
        let ranges = fused.accepted + fused.rejected;
        let diverged = if more_of_the_last {
            self.divergence
                .record_more(ranges, fused.rejected, fused.nis)
        } else {
            self.divergence.record(ranges, fused.rejected, fused.nis)
        };
        if track.at_rest() && self.divergence.misfits() {
            // A cycle of ranges a little off: the body creeps away.
            track.leave_rest(system);
        }
        if diverged || manoeuvring || unsound {
            // No motion change explains a cycle of misfits (or the
            // covariance no longer describes any state): start again from
            // that cycle rather than coast on a wrong state.
            self.carried = Some(Carried::from_track(track.entry(ALPHA), track.entry(Z)));
            self.track = Track::Lost;
            self.held.clear();
            self.park_mix();
            self.recent.keep_last(self.divergence.firings());
            self.counts.restarts += 1;
            self.try_start(system);
        } else {
            self.find_heading(system);
        }
    }
    /// Before a firing into the moving track: runs the motion mix, if there
    /// is one, when the track moves and is reported (not held, not just
    /// set off), else parks it; whether it runs.
    pub(super) fn mix_before(
        &mut self,
        system: &System,
        arrivals: &[Reception],
        was_leading: bool,
    ) -> bool {
        let Some(mix) = self.mix.as_deref_mut() else {
            return false;
        };
        let moving = self.track.active().is_some_and(|t| !t.at_rest());
        match arrivals.first() {
            Some(first) if moving && !was_leading => {
                mix.interact(system, &self.track, first.received);
                true
            }
            _ => {
                mix.park();
                false
            }
        }
    }
    /// Stops the motion mix (see `mix`): what is done next to the track is
    /// done to it alone.
    pub(super) fn park_mix(&mut self) {
        if let Some(mix) = self.mix.as_deref_mut() {
            mix.park();
        }
    }
    /// Fuses again a firing that ended the held copy's lead, from the
    /// moving track before it with its speed as unknown as when a hold ends
    /// (the robot may have set off). Kept if the ranges favour it over
    /// `first`, the firing as the moving track first took it, and it shows
    /// the robot clearly moving; else the first take stands. `counts`: the
    /// filter's counts before the firing (docs/maths.md §10.5b).
    pub(super) fn fuse_set_off(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        first: Fused,
        counts: Counts,
    ) -> Fused {
        let first_counts = self.counts;
        self.held.swap_before(&mut self.track);
        self.counts = counts;
        let track = self.track.active_mut().expect("the caller checked");
        track.leave_rest(system);
        match self.fuse_track(system, transmitter, arrivals, true) {
            Ok(widened)
                if widened.log_likelihood > first.log_likelihood
                    && self
                        .track
                        .active()
                        .is_some_and(|t| t.clearly_moving(system)) =>
            {
                widened
            }
            _ => {
                self.held.swap_before(&mut self.track);
                self.counts = first_counts;
                first
            }
        }
    }
    /// Fuses a firing into the moving track, scored if `score` or while a
    /// held copy runs (to weigh the two).
    pub(super) fn fuse_track(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        score: bool,
    ) -> Result<Fused> {
        let score = score || self.held.is_active();
        let track = self.track.active_mut().expect("the caller checked");
        track.fuse_firing(system, transmitter, arrivals, &mut self.counts, score)
    }
    /// A track of one receiver: before its heading is known, the heading
    /// search (see `heading_search`) runs; after, a speed clearly negative
    /// is the same course driven forward with the heading turned by π.
    /// Without a search (a track with pair biases), the heading stays
    /// unknown (the linearised update would otherwise claim one from noise
    /// in a speed near zero) and is refitted from the recent firings once a
    /// cycle, until a fit knows it.
    pub(super) fn find_heading(&mut self, system: &System) {
        match self.phase(system) {
            Phase::Lost => {}
            Phase::Searching => {
                let Some(search) = self.search.as_deref_mut() else {
                    return;
                };
                // The speed's sign is measured only by odometry.
                let reverse = system.config.odometry.is_none();
                let found = HEADING_FOUND * HEADING_FOUND;
                self.heading_known = search.settle(&mut self.track, found, reverse);
            }
            Phase::Tracking => {
                let Some(track) = self.track.active_mut() else {
                    return;
                };
                let (speed, variance) = track.entry(FIRST_OWN);
                if system.body.receiver_count() == 1 && speed < -3.0 * variance.sqrt() {
                    track.reverse_course();
                    self.park_mix();
                }
            }
            Phase::Refitting => self.refit_heading(system),
        }
    }

    /// The heading of a track of one receiver without a search: forgotten
    /// after each firing (the linearised update would otherwise claim one
    /// from noise in a speed near zero), and refitted from the recent
    /// firings once a cycle, until a fit knows it.
    fn refit_heading(&mut self, system: &System) {
        let Some(track) = self.track.active_mut() else {
            return;
        };
        track.forget_heading(start::UNKNOWN_HEADING_VARIANCE);
        self.counts.since_heading_fit += 1;
        if self.counts.since_heading_fit < system.transmitters.len() {
            return;
        }
        self.counts.since_heading_fit = 0;
        let carried = Carried::from_track(track.entry(ALPHA), track.entry(Z));
        if let Some(start) = start::fit(system, &self.recent, Some(carried))
            .ok()
            .filter(|s| s.p[(PSI, PSI)] < HEADING_FOUND * HEADING_FOUND)
        {
            self.initialise(system, &start);
        }
    }
}
