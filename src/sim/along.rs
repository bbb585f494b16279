//! A bound along a simulated run, firing by firing, and its pooling over
//! an estimator's estimate times: what [`path_bound`](super::path_bound)
//! and [`gyro_bound`](super::gyro_bound) give.

/// A bound's value after one firing, stamped with the firing's time.
pub trait Timed {
    /// The firing's emission time, seconds.
    fn time(&self) -> f64;
}

/// The bound after each firing of a run, in time order.
///
/// ```
/// use usat::sim::path_bound::PathBound;
/// use usat::sim::Scenario;
///
/// let bound = PathBound::default().along(&Scenario::paper(0.5), 1)?;
/// let first = bound.points()[0].time;
/// // None before the first firing; then the latest firing's.
/// assert!(bound.at(first - 1.0).is_none());
/// assert_eq!(bound.at(first + 1e-6), Some(&bound.points()[0]));
/// let later = bound.rms_at([first + 1.0], |p| p.position.p).unwrap();
/// assert!(later < bound.points()[0].position.p);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Along<P> {
    points: Vec<P>,
}

impl<P> Default for Along<P> {
    fn default() -> Self {
        Self { points: Vec::new() }
    }
}

impl<P: Timed> Along<P> {
    /// The points, which the bounds push in time order.
    pub(crate) fn new(points: Vec<P>) -> Self {
        Self { points }
    }

    /// The bound after each firing, in time order.
    #[must_use]
    pub fn points(&self) -> &[P] {
        &self.points
    }

    /// The bound in force at `time`: after the last firing emitted at or
    /// before it (`None` before the first).
    #[must_use]
    pub fn at(&self, time: f64) -> Option<&P> {
        let after = self.points.partition_point(|p| p.time() <= time);
        after.checked_sub(1).map(|k| &self.points[k])
    }

    /// The root mean square of `of` (a standard deviation) of the bound in
    /// force at each of `times` (an estimator's estimate times, to set
    /// beside its RMS error over them); `None` if no time has a bound.
    #[must_use]
    pub fn rms_at(
        &self,
        times: impl IntoIterator<Item = f64>,
        of: impl Fn(&P) -> f64,
    ) -> Option<f64> {
        let (sum, n) = times
            .into_iter()
            .filter_map(|t| self.at(t))
            .fold((0.0, 0usize), |(sum, n), p| (sum + of(p).powi(2), n + 1));
        (n > 0).then(|| (sum / n as f64).sqrt())
    }
}
