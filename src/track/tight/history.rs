//! Late and out-of-order inputs: the recent inputs and a few saved states
//! of the filter, so an input that arrives late is fused at its own time by
//! going back to the last state saved before it and replaying what came
//! after.
//!
//! A history and replay rather than a fixed lag: inputs that arrive in
//! order (nearly all of them) are fused at once, so the estimate and
//! `pose_at` stay current; only a late one costs a replay of at most
//! `max_delay` plus a checkpoint interval of inputs. Everything is sized
//! when the filter is made: recording an input and saving a state copy into
//! slots allocated then. The history holds whatever state the filter hands
//! it ([`Checkpoint`]) and never looks inside.
//!
//! It holds [`CAPACITY`] inputs. Where inputs come faster than that many
//! in `max_delay` (a 4 kHz compass beside the ranges), the oldest go; a
//! saved state from before one that went can no longer be replayed from,
//! and a late input that would need it is refused
//! ([`Error::HistoryOverflow`]) rather than fused without it.

use crate::error::{Error, Result};
use crate::input::Input;

/// Inputs the history holds: a second of a 100 Hz gyro, 50 Hz odometry and
/// a UWB system ranging eight anchors at 100 Hz, with room to spare.
pub(super) const CAPACITY: usize = 1024;

/// States saved, `max_delay / (CHECKPOINTS − 2)` apart: the oldest is always
/// older than the latest input by more than `max_delay`.
const CHECKPOINTS: usize = 6;

/// A state the history saves and restores: copied in place, into storage
/// allocated when the history was made.
pub(super) trait Checkpoint: Clone {
    /// Copies `other` into `self`, reusing `self`'s storage.
    fn copy_from(&mut self, other: &Self);
}

/// One saved state.
#[derive(Debug, Clone)]
struct Saved<S> {
    /// The time from which this state is the filter's before any input at
    /// or after it.
    time: f64,
    state: S,
}

/// The recent inputs, in time order, and the saved states.
#[derive(Debug, Clone)]
pub(super) struct History<S> {
    /// How late an input may be, seconds.
    max_delay: f64,
    inputs: Vec<Input>,
    /// Index of the oldest input and how many there are.
    first: usize,
    len: usize,
    /// The newest time of an input dropped to make room, if any was: a
    /// state saved at or before it lacks that input on a replay.
    dropped: Option<f64>,
    checkpoints: Vec<Saved<S>>,
    /// How many checkpoints hold a state, the newest last.
    saved: usize,
    /// While replaying, inputs are not recorded again.
    pub replaying: bool,
}

impl<S: Checkpoint> History<S> {
    /// A history starting from `fresh` (the filter before any input),
    /// taking inputs up to `max_delay` late.
    pub fn new(fresh: &S, max_delay: f64) -> Self {
        let blank = Saved {
            time: f64::NEG_INFINITY,
            state: fresh.clone(),
        };
        let placeholder = Input::Gyro(crate::input::Gyro {
            time: 0.0,
            yaw_rate: 0.0,
        });
        Self {
            max_delay,
            inputs: vec![placeholder; CAPACITY],
            first: 0,
            len: 0,
            dropped: None,
            checkpoints: vec![blank; CHECKPOINTS],
            // The fresh filter is the first saved state: an input late from
            // the start replays from it.
            saved: 1,
            replaying: false,
        }
    }

    fn interval(&self) -> f64 {
        self.max_delay / (CHECKPOINTS - 2) as f64
    }

    /// The latest input's time.
    pub fn latest(&self) -> f64 {
        self.get(self.len.wrapping_sub(1))
            .map_or(f64::NEG_INFINITY, |i| i.time())
    }

    fn get(&self, k: usize) -> Option<&Input> {
        (k < self.len).then(|| &self.inputs[(self.first + k) % CAPACITY])
    }

    /// Before an in-order input is fused into `state`: saves the state when
    /// a checkpoint interval has passed since the last save, and records
    /// the input.
    pub fn record(&mut self, state: &S, input: &Input) {
        let time = input.time();
        let newest = self.checkpoints[self.saved - 1].time;
        // Saved only before the first input of a new time, so a state
        // saved at `time` holds exactly the inputs before it.
        if time > self.latest() && time >= newest + self.interval() {
            self.save(state, time);
        }
        self.insert(input);
    }

    /// Saves `state` as the state before `time`, dropping the oldest
    /// checkpoint when all are in use, and (outside a replay, whose input
    /// indices must stay put) the inputs only it needed.
    fn save(&mut self, state: &S, time: f64) {
        if self.saved == CHECKPOINTS {
            self.checkpoints.rotate_left(1);
            self.saved -= 1;
            let oldest = self.checkpoints[0].time;
            while !self.replaying && self.get(0).is_some_and(|i| i.time() < oldest) {
                self.first = (self.first + 1) % CAPACITY;
                self.len -= 1;
            }
        }
        let slot = &mut self.checkpoints[self.saved];
        slot.time = time;
        slot.state.copy_from(state);
        self.saved += 1;
    }

    /// The newest dropped input's time once an input is inserted: a full
    /// history drops its oldest.
    fn dropped_after_insert(&self) -> Option<f64> {
        match self.get(0) {
            Some(oldest) if self.len == CAPACITY => {
                Some(self.dropped.map_or(oldest.time(), |d| d.max(oldest.time())))
            }
            _ => self.dropped,
        }
    }

    /// Inserts an input in time order (after any of the same time).
    fn insert(&mut self, input: &Input) {
        self.dropped = self.dropped_after_insert();
        if self.len == CAPACITY {
            self.first = (self.first + 1) % CAPACITY;
            self.len -= 1;
        }
        let time = input.time();
        let mut k = self.len;
        self.len += 1;
        while k > 0 && self.get(k - 1).is_some_and(|i| i.time() > time) {
            let (to, from) = ((self.first + k) % CAPACITY, (self.first + k - 1) % CAPACITY);
            self.inputs[to] = self.inputs[from];
            k -= 1;
        }
        self.inputs[(self.first + k) % CAPACITY] = *input;
    }

    /// For a late input: the newest checkpoint at or before its time that
    /// holds every input since (none dropped after it), restored into
    /// `state`, and the input recorded in its place; then the index of the
    /// first input to replay. On `Err`, nothing is changed.
    ///
    /// # Errors
    /// [`Error::NonIncreasingTime`] for an input older than `max_delay`
    /// before the latest; [`Error::HistoryOverflow`] for one whose replay
    /// would need an input dropped to make room.
    pub fn rewind(&mut self, state: &mut S, input: &Input) -> Result<usize> {
        let (time, latest) = (input.time(), self.latest());
        let too_late = Error::NonIncreasingTime {
            previous: latest,
            current: time,
        };
        if time < latest - self.max_delay {
            return Err(too_late);
        }
        let dropped = self.dropped_after_insert();
        let Some(k) = (0..self.saved)
            .rev()
            .find(|&k| self.checkpoints[k].time <= time)
        else {
            return Err(too_late);
        };
        if dropped.is_some_and(|d| self.checkpoints[k].time <= d) {
            return Err(Error::HistoryOverflow {
                late_by: latest - time,
                held: CAPACITY,
            });
        }
        state.copy_from(&self.checkpoints[k].state);
        let from = self.checkpoints[k].time;
        // Later checkpoints are redone during the replay.
        self.saved = k + 1;
        self.insert(input);
        Ok((0..self.len)
            .find(|&j| self.get(j).is_some_and(|i| i.time() >= from))
            .unwrap_or(self.len))
    }

    /// Input `k` (oldest first), for the replay.
    pub fn input(&self, k: usize) -> Option<Input> {
        self.get(k).copied()
    }

    /// During a replay, before input `k` is fused again into `state`: saves
    /// the state where a checkpoint is due (before the first input of a new
    /// time).
    pub fn replayed(&mut self, state: &S, k: usize) {
        let Some(time) = self.get(k).map(Input::time) else {
            return;
        };
        let previous = k.checked_sub(1).and_then(|j| self.get(j)).map(Input::time);
        let newest = self.checkpoints[self.saved - 1].time;
        if previous.is_none_or(|p| time > p) && time >= newest + self.interval() {
            self.save(state, time);
        }
    }
}
