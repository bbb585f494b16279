//! Weighted tracks beside the filter's own: the one mechanism behind the
//! heading search (hypotheses scored by their ranges' summed
//! log-likelihood, docs/maths.md §10.5a), the copy held at rest (scored
//! by its lead over the moving track, §10.5b) and the motion mix (scored
//! by the chance of its manner, §10.5e).
//!
//! A bank holds `K` members, each a track and a score while in use. Every
//! member in use takes the firings and readings the filter's own track
//! takes, scored, and one that cannot take them is dropped. What a score
//! means, how a member starts and moves toward the own track, and what is
//! reported are each configuration's own: its policy, in `heading_search`,
//! `held` and `mix`; the rules between the three are in `alternatives`.

use super::firing::{Counts, Fused, Reception};
use super::system::System;
use super::track::{DynTrack, Track};
use crate::error::Error;
use crate::track::measure::Measurement;

/// `K` tracks and their scores; a member without a score is not in use
/// (its storage is kept, to start again without allocating).
#[derive(Debug)]
pub(super) struct Bank<const K: usize> {
    tracks: [Track; K],
    /// Each member's score while in use; a member in use has an active
    /// track.
    scores: [Option<f64>; K],
}

impl<const K: usize> Clone for Bank<K> {
    fn clone(&self) -> Self {
        Self {
            tracks: self.tracks.clone(),
            scores: self.scores,
        }
    }

    /// Reuses the members' storage (a checkpoint's): no allocation.
    fn clone_from(&mut self, source: &Self) {
        for (to, from) in self.tracks.iter_mut().zip(&source.tracks) {
            to.copy_from(from);
        }
        self.scores = source.scores;
    }
}

impl<const K: usize> Bank<K> {
    /// A bank with no member in use.
    pub fn new() -> Self {
        Self {
            tracks: std::array::from_fn(|_| Track::Lost),
            scores: [None; K],
        }
    }

    /// Starts member `k` as a copy of `from`, scored `score`, and hands it
    /// back for its policy to shape; `None`, the member out of use, if
    /// `from` is lost.
    pub fn start(&mut self, k: usize, from: &Track, score: f64) -> Option<&mut dyn DynTrack> {
        self.tracks[k].copy_from(from);
        self.scores[k] = self.tracks[k].active().map(|_| score);
        self.active_mut(k)
    }

    /// Takes member `k` out of use.
    pub fn drop_member(&mut self, k: usize) {
        self.scores[k] = None;
    }

    /// Multiplies every member's covariance by `factor`.
    pub fn scale_covariance(&mut self, factor: f64) {
        for track in &mut self.tracks {
            track.scale_covariance(factor);
        }
    }

    /// Takes every member out of use.
    pub fn clear(&mut self) {
        self.scores = [None; K];
    }

    /// How many members are in use.
    #[inline]
    pub fn in_use(&self) -> usize {
        self.scores.iter().flatten().count()
    }

    /// Member `k`'s score, while in use.
    #[inline]
    pub fn score(&self, k: usize) -> Option<f64> {
        self.scores[k]
    }

    /// Sets member `k`'s score, if it is in use.
    pub fn set_score(&mut self, k: usize, score: f64) {
        if let Some(s) = self.scores[k].as_mut() {
            *s = score;
        }
    }

    /// Member `k`'s track, while in use.
    pub fn track(&self, k: usize) -> Option<&Track> {
        self.scores[k].map(|_| &self.tracks[k])
    }

    /// Member `k`'s track, while in use, to change in place: its policy
    /// moves it (toward the own track), never loses it.
    pub fn track_mut(&mut self, k: usize) -> Option<&mut Track> {
        match self.scores[k] {
            Some(_) => Some(&mut self.tracks[k]),
            None => None,
        }
    }

    /// Member `k`'s estimate, while in use.
    pub fn active(&self, k: usize) -> Option<&dyn DynTrack> {
        self.scores[k].and(self.tracks[k].active())
    }

    /// [`active`](Self::active), to change.
    pub fn active_mut(&mut self, k: usize) -> Option<&mut dyn DynTrack> {
        match self.scores[k] {
            Some(_) => self.tracks[k].active_mut(),
            None => None,
        }
    }

    /// The member in use with the highest score.
    pub fn best(&self) -> Option<usize> {
        self.scores
            .iter()
            .enumerate()
            .filter_map(|(k, s)| Some((k, (*s)?)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(k, _)| k)
    }

    /// Fuses a firing into every member in use, scored, each with counts of
    /// its own: its outcome in `outcomes`. A member that cannot take the
    /// firing is dropped; the first such error is returned.
    pub fn fuse_firing(
        &mut self,
        system: &System,
        transmitter: usize,
        arrivals: &[Reception],
        outcomes: &mut [(Fused, Counts); K],
    ) -> Option<Error> {
        let mut error = None;
        for ((track, score), outcome) in self.tracks.iter_mut().zip(&mut self.scores).zip(outcomes)
        {
            let (Some(_), Some(core)) = (*score, track.active_mut()) else {
                continue;
            };
            match core.fuse_firing(system, transmitter, arrivals, &mut outcome.1, true) {
                Ok(fused) => outcome.0 = fused,
                Err(e) => {
                    *score = None;
                    error.get_or_insert(e);
                }
            }
        }
        error
    }

    /// Fuses a reading of the robot's own sensors into every member in
    /// use: whether each took it in `taken`. A member that cannot is
    /// dropped; the first such error is returned.
    pub fn fuse_reading(
        &mut self,
        system: &System,
        time: f64,
        reading: &dyn Measurement,
        taken: &mut [bool; K],
    ) -> Option<Error> {
        let mut error = None;
        for ((track, score), taken) in self.tracks.iter_mut().zip(&mut self.scores).zip(taken) {
            let (Some(_), Some(core)) = (*score, track.active_mut()) else {
                continue;
            };
            match core.fuse_reading(system, time, reading) {
                Ok(t) => *taken = t,
                Err(e) => {
                    *score = None;
                    error.get_or_insert(e);
                }
            }
        }
        error
    }
}
