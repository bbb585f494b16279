//! A bound along a simulated run, firing by firing, and its pooling over
//! an estimator's estimate times: what [`path`](super::path) and
//! [`gyro`](super::gyro) give.

use super::PoseBound;

/// The bound after one firing, from every range up to it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BoundPoint {
    /// The firing's emission time, seconds.
    pub time: f64,
    /// The bound on the body's pose at that time.
    pub bound: PoseBound,
}

/// The bound after each firing of a run, in time order, from the first
/// firing whose ranges fix the unknowns. Fixing them barely, the first
/// firings' bound can be huge (one transmitter's ranges to a body of four
/// receivers: a kilometre), as it should: pool it over an estimator's own
/// estimates ([`position_rms`](Self::position_rms)), which no filter gives
/// so early.
///
/// ```
/// use usat::bound::PathBound;
/// use usat::sim::Scenario;
///
/// let bound = PathBound::default().along(&Scenario::paper(0.5), 1)?;
/// let first = bound.points()[0].time;
/// // None before the first firing; then the latest firing's.
/// assert!(bound.at(first - 1.0).is_none());
/// assert_eq!(bound.at(first + 1e-6), Some(&bound.points()[0].bound));
/// let later = bound.position_rms([first + 1.0]).unwrap();
/// assert!(later < bound.points()[0].bound.position.p);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Along {
    points: Vec<BoundPoint>,
}

impl Along {
    /// The points, which the bounds push in time order.
    pub(super) fn new(points: Vec<BoundPoint>) -> Self {
        Self { points }
    }

    /// The bound after each firing, in time order.
    #[must_use]
    pub fn points(&self) -> &[BoundPoint] {
        &self.points
    }

    /// The bound in force at `time`: after the last firing emitted at or
    /// before it (`None` before the first).
    #[must_use]
    pub fn at(&self, time: f64) -> Option<&PoseBound> {
        let after = self.points.partition_point(|p| p.time <= time);
        after.checked_sub(1).map(|k| &self.points[k].bound)
    }

    /// The root mean square of the position bound (`p`: 3-D, or horizontal
    /// where the bound is planar) in force at `times` (an estimator's
    /// estimate times, to set beside its RMS error over them), metres;
    /// `None` if no time has a bound.
    #[must_use]
    pub fn position_rms(&self, times: impl IntoIterator<Item = f64>) -> Option<f64> {
        self.rms_at(times, |b| Some(b.position.p))
    }

    /// [`position_rms`](Self::position_rms) of the heading, radians; `None`
    /// also when the heading is unbounded at any of `times` (no range has
    /// yet depended on it).
    #[must_use]
    pub fn heading_rms(&self, times: impl IntoIterator<Item = f64>) -> Option<f64> {
        self.rms_at(times, |b| b.heading)
    }

    /// The root mean square of `of` (a standard deviation) of the bound in
    /// force at each of `times`; `None` if no time has a bound, or `of` is
    /// `None` (unbounded) at one of them.
    fn rms_at(
        &self,
        times: impl IntoIterator<Item = f64>,
        of: impl Fn(&PoseBound) -> Option<f64>,
    ) -> Option<f64> {
        let mut sum = 0.0;
        let mut n = 0usize;
        for bound in times.into_iter().filter_map(|t| self.at(t)) {
            sum += of(bound)?.powi(2);
            n += 1;
        }
        (n > 0).then(|| (sum / n as f64).sqrt())
    }
}
