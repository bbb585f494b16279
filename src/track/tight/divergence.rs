//! Telling a lost track from a run of bad ranges.
//!
//! One echo, or one firing whose ranges all miss (a manoeuvre the widening
//! did not cover), is not divergence: the gate handles those. A track is
//! lost when the ranges of a whole window of firings, one cycle of every
//! transmitter, mostly fail the gate: the robot was lifted and put down
//! elsewhere, or the state drifted beyond what the ranges can pull back.

/// Fewest ranges in the window before it can declare the track lost.
pub(super) const MIN_RANGES: usize = 6;
/// Fewest fused ranges for the χ² test of [`Divergence::misfits`].
const MIN_TESTED: usize = 3;

/// The gate outcomes of the latest firings.
#[derive(Debug, Clone)]
pub(super) struct Divergence {
    /// `(ranges, rejected, NIS sum of the fused)` per firing, a ring of
    /// `len` entries from `next`.
    window: Vec<(u16, u16, f64)>,
    next: usize,
    len: usize,
    /// Ranges and rejections in the window, kept as the window moves (no
    /// pass over it per firing).
    ranges: usize,
    rejected: usize,
}

impl Divergence {
    /// A window of `firings` firings (at least one).
    pub fn new(firings: usize) -> Self {
        Self {
            window: vec![(0, 0, 0.0); firings.max(1)],
            next: 0,
            len: 0,
            ranges: 0,
            rejected: 0,
        }
    }

    /// Records a firing's ranges and rejections; returns whether the window
    /// now says the track is lost: more than half its ranges rejected, with
    /// at least [`MIN_RANGES`] in it.
    pub fn record(&mut self, ranges: usize, rejected: usize, nis: f64) -> bool {
        let capacity = self.window.len();
        let clamp = |n: usize| u16::try_from(n).unwrap_or(u16::MAX);
        let (old_ranges, old_rejected, _) = self.window[self.next];
        let entry = (clamp(ranges), clamp(rejected), nis);
        self.ranges = self.ranges + entry.0 as usize - old_ranges as usize;
        self.rejected = self.rejected + entry.1 as usize - old_rejected as usize;
        self.window[self.next] = entry;
        // A wrap, not a remainder: no division per firing.
        self.next += 1;
        if self.next == capacity {
            self.next = 0;
        }
        self.len = (self.len + 1).min(capacity);
        self.len == capacity && self.ranges >= MIN_RANGES && 2 * self.rejected > self.ranges
    }

    /// Whether a full window's fused ranges fit worse than their noise
    /// says, by a χ² test at about 0.1 % (mean NIS above `1 + 3.1·√(2/k)`
    /// for `k` ranges): what a body held at rest sees when it starts to
    /// creep away, before any single range misfits.
    pub fn misfits(&self) -> bool {
        let (k, sum) = self
            .window
            .iter()
            .fold((0usize, 0.0), |(k, s), &(n, r, nis)| {
                (k + n as usize - r as usize, s + nis)
            });
        let k = k as f64;
        self.len == self.window.len() && k >= MIN_TESTED as f64 && sum > k + 3.1 * (2.0 * k).sqrt()
    }

    /// Forgets every firing (after a restart).
    /// Adds to the latest record: more of the same firing, delivered
    /// apart. Returns what [`record`](Self::record) does.
    pub fn record_more(&mut self, ranges: usize, rejected: usize, nis: f64) -> bool {
        if self.len == 0 {
            return self.record(ranges, rejected, nis);
        }
        let capacity = self.window.len();
        let last = if self.next == 0 {
            capacity - 1
        } else {
            self.next - 1
        };
        let (r, j, s) = self.window[last];
        let clamp = |n: usize| u16::try_from(n).unwrap_or(u16::MAX);
        let entry = (
            clamp(r as usize + ranges),
            clamp(j as usize + rejected),
            s + nis,
        );
        self.ranges = self.ranges + entry.0 as usize - r as usize;
        self.rejected = self.rejected + entry.1 as usize - j as usize;
        self.window[last] = entry;
        self.len == capacity && self.ranges >= MIN_RANGES && 2 * self.rejected > self.ranges
    }

    /// Copies `other` (of the same length) in, without allocating.
    pub fn copy_from(&mut self, other: &Divergence) {
        self.window.copy_from_slice(&other.window);
        self.next = other.next;
        self.len = other.len;
        self.ranges = other.ranges;
        self.rejected = other.rejected;
    }

    pub fn clear(&mut self) {
        self.window.fill((0, 0, 0.0));
        self.len = 0;
        self.ranges = 0;
        self.rejected = 0;
    }

    /// Firings in a full window.
    pub fn firings(&self) -> usize {
        self.window.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn echoes_do_not_lose_the_track_but_a_cycle_of_misfits_does() {
        let mut d = Divergence::new(4);
        // One firing in four entirely rejected: a quarter of the ranges.
        for k in 0..40 {
            assert!(!d.record(4, if k % 4 == 0 { 4 } else { 0 }, 1.0));
        }
        // Then every range: lost once more than half the window misfits
        // (the window still holds one fully rejected firing of the echoes).
        let lost: Vec<bool> = (0..4).map(|_| d.record(4, 4, 0.0)).collect();
        assert_eq!(lost, [false, false, true, true]);
        d.clear();
        assert!(
            !d.record(4, 4, 0.0),
            "a cleared window needs a full cycle again"
        );
    }

    #[test]
    fn a_cycle_of_long_innovations_misfits() {
        let mut d = Divergence::new(4);
        // 16 ranges, NIS 1 each: as the noise says.
        (0..4).for_each(|_| _ = d.record(4, 0, 4.0));
        assert!(!d.misfits());
        // Each twice its noise's variance: χ² 32 on 16 ranges, p ≈ 1 %…
        (0..4).for_each(|_| _ = d.record(4, 0, 8.0));
        assert!(!d.misfits(), "below the 0.1 % threshold of 33.5");
        // …three times: χ² 48, p < 0.01 %.
        (0..4).for_each(|_| _ = d.record(4, 0, 12.0));
        assert!(d.misfits());
    }
}
