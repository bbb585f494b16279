//! The latest firings a start or a restart fits: every range of a
//! transmitter's firing together, oldest first, in storage made once.

use super::firing::Reception;
use crate::geometry::MAX_RECEIVERS;

/// One firing's usable arrivals, kept for a start.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Firing {
    /// The transmitter that fired.
    pub transmitter: usize,
    /// Its emission time, seconds: with the transmitter, which firing it is.
    emitted: f64,
    arrivals: [Reception; MAX_RECEIVERS],
    /// How many arrivals it holds.
    pub count: usize,
}

impl Firing {
    /// Its arrivals, in order of reception.
    pub fn arrivals(&self) -> &[Reception] {
        &self.arrivals[..self.count]
    }

    /// Adds an arrival delivered apart from the rest of its firing: in
    /// order of reception, replacing an earlier one of the same receiver.
    fn add(&mut self, arrival: Reception) {
        if let Some(same) = self.arrivals[..self.count]
            .iter_mut()
            .find(|a| a.receiver == arrival.receiver)
        {
            *same = arrival;
        } else if self.count < MAX_RECEIVERS {
            self.arrivals[self.count] = arrival;
            self.count += 1;
        }
        self.arrivals[..self.count].sort_by(|a, b| a.received.total_cmp(&b.received));
    }
}

/// The latest firings, oldest first, in a ring sized once.
#[derive(Debug, Clone)]
pub(super) struct RecentFirings {
    ring: Vec<Firing>,
    /// Index of the oldest firing.
    first: usize,
    len: usize,
}
impl RecentFirings {
    /// Room for `capacity` firings (at least one).
    pub fn new(capacity: usize) -> Self {
        Self {
            ring: vec![Firing::default(); capacity.max(1)],
            first: 0,
            len: 0,
        }
    }

    /// Adds a firing, dropping the oldest when full; arrivals of the latest
    /// firing (the same transmitter and emission time, delivered in several
    /// events) join it instead. Returns whether they joined it.
    pub fn push(&mut self, transmitter: usize, emitted: f64, arrivals: &[Reception]) -> bool {
        if let Some(last) = self.last_mut()
            && last.transmitter == transmitter
            && last.emitted == emitted
        {
            for arrival in arrivals {
                last.add(*arrival);
            }
            return true;
        }
        let capacity = self.ring.len();
        // A wrap, not a remainder: no division per firing.
        let mut slot = self.first + self.len;
        if slot >= capacity {
            slot -= capacity;
        }
        let firing = &mut self.ring[slot];
        firing.transmitter = transmitter;
        firing.emitted = emitted;
        firing.count = arrivals.len().min(MAX_RECEIVERS);
        firing.arrivals[..firing.count].copy_from_slice(&arrivals[..firing.count]);
        if self.len == capacity {
            self.first += 1;
            if self.first == capacity {
                self.first = 0;
            }
        } else {
            self.len += 1;
        }
        false
    }

    /// The latest firing.
    fn last_mut(&mut self) -> Option<&mut Firing> {
        let k = self.len.checked_sub(1)?;
        let mut slot = self.first + k;
        if slot >= self.ring.len() {
            slot -= self.ring.len();
        }
        Some(&mut self.ring[slot])
    }

    /// Copies `other` (of the same capacity) in, without allocating.
    pub fn copy_from(&mut self, other: &RecentFirings) {
        self.ring.copy_from_slice(&other.ring);
        self.first = other.first;
        self.len = other.len;
    }

    /// Whether the window holds as many firings as it can.
    pub fn is_full(&self) -> bool {
        self.len == self.ring.len()
    }

    /// Drops the firings emitted before `time`: a start must not fit one
    /// motion across a gap longer than the filter bridges (a window holding
    /// a firing 10¹¹³ s older gave the start a covariance of 10¹⁰⁸ m²).
    pub fn forget_before(&mut self, time: f64) {
        while self.len > 0 && self.ring[self.first].emitted < time {
            self.first += 1;
            if self.first == self.ring.len() {
                self.first = 0;
            }
            self.len -= 1;
        }
    }

    /// Keeps only the latest `n` firings.
    pub fn keep_last(&mut self, n: usize) {
        let drop = self.len.saturating_sub(n);
        self.first = (self.first + drop) % self.ring.len();
        self.len -= drop;
    }

    /// The firings, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &Firing> + '_ {
        (0..self.len).map(move |k| &self.ring[(self.first + k) % self.ring.len()])
    }

    /// How many transmitters the window has heard, and how many ranges it
    /// holds.
    pub fn coverage(&self) -> (usize, usize) {
        let mut heard = 0u64;
        let mut ranges = 0;
        for firing in self.iter().filter(|f| f.count > 0) {
            heard |= 1 << firing.transmitter.min(63);
            ranges += firing.count;
        }
        (heard.count_ones() as usize, ranges)
    }
}
