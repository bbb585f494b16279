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
//! slots allocated then.

use super::{Live, TightEkf};
use crate::input::Input;

/// Inputs the history holds: a second of a 100 Hz gyro, 50 Hz odometry and
/// a UWB system ranging eight anchors at 100 Hz, with room to spare.
pub(super) const CAPACITY: usize = 1024;

/// States saved, `max_delay / (CHECKPOINTS − 2)` apart: the oldest is always
/// older than the latest input by more than `max_delay`.
const CHECKPOINTS: usize = 6;

/// What the filter is, apart from its fixed model: what a checkpoint saves.
#[derive(Debug, Clone)]
pub(super) struct Saved {
    /// The time from which this state is the filter's before any input at
    /// or after it.
    pub time: f64,
    live: Live,
}

impl Saved {
    fn of(filter: &TightEkf, time: f64) -> Self {
        Self {
            time,
            live: filter.live.clone(),
        }
    }

    /// Saves `filter` into this slot, reusing its storage.
    fn save(&mut self, filter: &TightEkf, time: f64) {
        self.time = time;
        self.live.copy_from(&filter.live);
    }

    /// Puts the saved state back into `filter`.
    fn restore(&self, filter: &mut TightEkf) {
        filter.live.copy_from(&self.live);
    }
}

/// The recent inputs, in time order, and the saved states.
#[derive(Debug, Clone)]
pub(super) struct History {
    /// How late an input may be, seconds.
    max_delay: f64,
    inputs: Vec<Input>,
    /// Index of the oldest input and how many there are.
    first: usize,
    len: usize,
    checkpoints: Vec<Saved>,
    /// How many checkpoints hold a state, the newest last.
    saved: usize,
    /// While replaying, inputs are not recorded again.
    pub replaying: bool,
}

impl History {
    /// A history for `filter` (fresh) taking inputs up to `max_delay` late.
    pub fn new(filter: &TightEkf, max_delay: f64) -> Self {
        let blank = Saved::of(filter, f64::NEG_INFINITY);
        let placeholder = Input::Gyro(crate::input::Gyro {
            time: 0.0,
            yaw_rate: 0.0,
        });
        Self {
            max_delay,
            inputs: vec![placeholder; CAPACITY],
            first: 0,
            len: 0,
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

    /// Before an in-order input at `time` is fused: saves the filter when a
    /// checkpoint interval has passed since the last save, and records the
    /// input.
    pub fn record(&mut self, filter: &TightEkf, input: &Input) {
        let time = input.time();
        let newest = self.checkpoints[self.saved - 1].time;
        // Saved only before the first input of a new time, so a state
        // saved at `time` holds exactly the inputs before it.
        if time > self.latest() && time >= newest + self.interval() {
            self.save(filter, time);
        }
        self.insert(input);
    }

    /// Saves `filter` as the state before `time`, dropping the oldest
    /// checkpoint when all are in use, and (outside a replay, whose input
    /// indices must stay put) the inputs only it needed.
    fn save(&mut self, filter: &TightEkf, time: f64) {
        if self.saved == CHECKPOINTS {
            self.checkpoints.rotate_left(1);
            self.saved -= 1;
            let oldest = self.checkpoints[0].time;
            while !self.replaying && self.get(0).is_some_and(|i| i.time() < oldest) {
                self.first = (self.first + 1) % CAPACITY;
                self.len -= 1;
            }
        }
        self.checkpoints[self.saved].save(filter, time);
        self.saved += 1;
    }

    /// Inserts an input in time order (after any of the same time).
    fn insert(&mut self, input: &Input) {
        if self.len == CAPACITY {
            // Full: the oldest input goes (and with it the replay reach).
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

    /// For a late input at `time`: the newest checkpoint at or before it,
    /// restored into `filter`, and the input recorded in its place; then
    /// the index of the first input to replay. `None` if the input is
    /// older than every checkpoint (or than `max_delay`): too late.
    pub fn rewind(&mut self, filter: &mut TightEkf, input: &Input) -> Option<usize> {
        let time = input.time();
        if time < self.latest() - self.max_delay {
            return None;
        }
        let k = (0..self.saved)
            .rev()
            .find(|&k| self.checkpoints[k].time <= time)?;
        self.checkpoints[k].restore(filter);
        let from = self.checkpoints[k].time;
        // Later checkpoints are redone during the replay.
        self.saved = k + 1;
        self.insert(input);
        (0..self.len).find(|&j| self.get(j).is_some_and(|i| i.time() >= from))
    }

    /// Input `k` (oldest first), for the replay.
    pub fn input(&self, k: usize) -> Option<Input> {
        self.get(k).copied()
    }

    /// During a replay, before input `k` is fused again: saves the filter
    /// where a checkpoint is due (before the first input of a new time).
    pub fn replayed(&mut self, filter: &TightEkf, k: usize) {
        let Some(time) = self.get(k).map(Input::time) else {
            return;
        };
        let previous = k.checked_sub(1).and_then(|j| self.get(j)).map(Input::time);
        let newest = self.checkpoints[self.saved - 1].time;
        if previous.is_none_or(|p| time > p) && time >= newest + self.interval() {
            self.save(filter, time);
        }
    }
}
