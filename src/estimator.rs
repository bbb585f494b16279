//! Pose estimators that consume measurement events, and the snapshot
//! estimator of the paper's Tables 1–2 (a position solver per receiver, once
//! per firing cycle).

use nalgebra::{Matrix4, Point3};

use crate::error::{Error, Result};
use crate::event::MeasurementEvent;
use crate::geometry::{Body, MAX_RECEIVERS, Pose, Transmitter};
use crate::input::{Input, InputKind};
pub use crate::no_estimate::NoEstimate;
use crate::solver::PositionSolver;

/// A pose estimate at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PoseEstimate {
    /// Time the estimate refers to, seconds.
    pub time: f64,
    /// Estimated pose of the body reference point.
    pub pose: Pose,
    /// Covariance of (x, y, z, heading) in m² / m·rad / rad², when the
    /// estimator has one.
    pub covariance: Option<Matrix4<f64>>,
}

/// Turns a stream of inputs (the ranges of each firing, and whatever else
/// the robot senses) into pose estimates.
///
/// Feed every input through [`push`](Self::push) (or a firing's ranges
/// through [`update`](Self::update)), in time order; ask for the pose at
/// any later instant with [`pose_at`](Self::pose_at), and call
/// [`finish`](Self::finish) after the last input for what an estimator
/// still holds back.
pub trait Estimator {
    /// Consumes one input. Returns a new estimate when there is one.
    ///
    /// # Errors
    /// [`Error::UnsupportedInput`] for a kind the estimator does not fuse
    /// ([`accepts`](Self::accepts)); inputs out of time order; a failure
    /// that prevents any estimate. A single unusable measurement is dropped
    /// rather than reported.
    fn push(&mut self, input: &Input) -> Result<Option<PoseEstimate>>;

    /// Consumes one firing's ranges: [`push`](Self::push) of
    /// [`Input::Ranges`].
    ///
    /// # Errors
    /// As [`push`](Self::push).
    fn update(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
        self.push(&Input::Ranges(*event))
    }

    /// Whether the estimator fuses inputs of `kind`; others are refused
    /// with [`Error::UnsupportedInput`]. Every estimator takes ranges.
    fn accepts(&self, kind: InputKind) -> bool {
        kind == InputKind::Ranges
    }

    /// The current estimate, if the estimator has one yet.
    fn estimate(&self) -> Option<PoseEstimate>;

    /// The estimate predicted to `time`, at or after the latest input,
    /// without changing the estimator. An estimator without a motion model
    /// (a snapshot) gives its latest estimate, at that estimate's time.
    ///
    /// # Errors
    /// [`Error::NoEstimate`] with the reason while there is none;
    /// [`Error::QueryBeforeEstimate`] for a time before the estimate's;
    /// [`Error::InvalidEventTime`] for a non-finite time.
    fn pose_at(&self, time: f64) -> Result<PoseEstimate>;

    /// Closes the stream: an estimator that holds inputs back (a snapshot
    /// collecting an epoch) gives its last estimate. Later inputs start a
    /// new stream where the estimator allows it.
    ///
    /// # Errors
    /// Those of a last update.
    fn finish(&mut self) -> Result<Option<PoseEstimate>> {
        Ok(None)
    }

    /// Why there is no [`estimate`](Self::estimate); `None` when there is
    /// one. Estimators here say why; the default only knows that there is
    /// none.
    fn no_estimate(&self) -> Option<NoEstimate> {
        self.estimate().is_none().then_some(NoEstimate::Unknown)
    }
}

/// The checks every [`Estimator::pose_at`] makes: a finite time at or
/// after that of the estimate, made at `estimated_at` (`None`: there is
/// none). Returns that time.
///
/// # Errors
/// As [`Estimator::pose_at`].
pub(crate) fn check_query(
    time: f64,
    estimated_at: Option<f64>,
    no_estimate: impl FnOnce() -> Option<NoEstimate>,
) -> Result<f64> {
    if !time.is_finite() {
        return Err(Error::InvalidEventTime(time));
    }
    let Some(estimated_at) = estimated_at else {
        return Err(Error::NoEstimate(
            no_estimate().unwrap_or(NoEstimate::Unknown),
        ));
    };
    if time < estimated_at {
        return Err(Error::QueryBeforeEstimate {
            query: time,
            estimated_at,
        });
    }
    Ok(estimated_at)
}

/// Checks an event against an estimator's layout and its last event time:
/// time not earlier (equal times are one epoch of simultaneous ranges; the
/// event's own constructor saw that it is finite), transmitter index known,
/// receiver count matching the body.
///
/// # Errors
/// [`Error::NonIncreasingTime`], [`Error::UnknownTransmitter`],
/// [`Error::ReceiverCountMismatch`].
pub(crate) fn check_event(
    event: &MeasurementEvent,
    previous_time: f64,
    transmitter_count: usize,
    receiver_count: usize,
) -> Result<()> {
    if event.emitted_at() < previous_time {
        return Err(Error::NonIncreasingTime {
            previous: previous_time,
            current: event.emitted_at(),
        });
    }
    if event.transmitter() >= transmitter_count {
        return Err(Error::UnknownTransmitter(event.transmitter()));
    }
    if event.receiver_count() != receiver_count {
        return Err(Error::ReceiverCountMismatch {
            expected: receiver_count,
            found: event.receiver_count(),
        });
    }
    Ok(())
}

/// Checks a layout an estimator is built for: one to [`MAX_TRANSMITTERS`]
/// transmitters at finite positions.
///
/// # Errors
/// [`Error::TooFewTransmitters`] for none, [`Error::InvalidSetting`] for
/// too many, [`Error::NonFiniteCoordinate`] for a position that is not
/// finite.
pub(crate) fn check_layout(transmitters: &[Transmitter]) -> Result<()> {
    if transmitters.is_empty() {
        return Err(Error::TooFewTransmitters {
            required: 1,
            found: 0,
        });
    }
    if transmitters.len() > MAX_TRANSMITTERS {
        return Err(Error::InvalidSetting {
            name: "transmitter_count",
            value: transmitters.len() as f64,
        });
    }
    match transmitters
        .iter()
        .position(|t| !t.position.coords.iter().all(|v| v.is_finite()))
    {
        Some(index) => Err(Error::NonFiniteCoordinate { index }),
        None => Ok(()),
    }
}

/// When a [`Snapshot`] estimator solves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum SnapshotSchedule {
    /// Once per full firing cycle, after the last transmitter fires, from the
    /// latest range of each transmitter (docs/maths.md §7.2; the paper's tables).
    #[default]
    PerCycle,
    /// After every firing, from the latest range of each transmitter (a
    /// sliding window).
    EveryFiring,
    /// Once per epoch of simultaneous ranges (events sharing one time, in
    /// any transmitter order, as from ultra-wideband or coded-burst
    /// systems): an epoch's fix is produced when the first event of the next
    /// epoch arrives, or by [`Snapshot::finish_epoch`].
    PerEpoch,
}

/// Largest number of transmitters a [`Snapshot`] estimator supports.
pub const MAX_TRANSMITTERS: usize = 32;

/// A memoryless estimator: each receiver's position from the latest range to
/// every transmitter by a [`PositionSolver`], then the body pose from those
/// fixes (docs/maths.md §4–5). This is how the paper's inverse-matrix and
/// geometric rows are produced. A receiver missing a range from this cycle
/// is solved from the transmitters it did hear, if the solver accepts that
/// many; a cycle without a pose is skipped.
///
/// ```
/// use usat::{Estimator, Geometric, Snapshot};
/// use usat::sim::Scenario;
/// let scenario = Scenario::paper(0.0);
/// let mut estimator = Snapshot::new(Geometric::default(), &scenario.transmitters, scenario.body.clone())?;
/// let mut estimates = 0;
/// for firing in scenario.simulate(1)? {
///     if let Some(estimate) = estimator.update(&firing.event)? {
///         assert!((estimate.pose.position - firing.truth.pose.position).norm() < 0.05);
///         estimates += 1;
///     }
/// }
/// assert!(estimates > 20);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Snapshot<S> {
    solver: S,
    transmitters: Vec<Transmitter>,
    body: Body,
    schedule: SnapshotSchedule,
    max_residual: f64,
    /// Latest range per (transmitter, receiver), with the cycle it belongs to.
    latest: Vec<[Option<(u64, f64)>; MAX_RECEIVERS]>,
    cycle: u64,
    last_time: f64,
    last_estimate: Option<PoseEstimate>,
    /// Time of the open epoch and whether it holds any range (per-epoch schedule).
    epoch: Option<f64>,
}

impl<S: PositionSolver> Snapshot<S> {
    /// A per-cycle snapshot estimator.
    ///
    /// # Errors
    /// [`Error::TooFewTransmitters`] for an empty layout;
    /// [`Error::InvalidSetting`] for more than [`MAX_TRANSMITTERS`];
    /// [`Error::NonFiniteCoordinate`] for a transmitter not at a finite
    /// position.
    pub fn new(solver: S, transmitters: &[Transmitter], body: Body) -> Result<Self> {
        check_layout(transmitters)?;
        Ok(Self {
            solver,
            transmitters: transmitters.to_vec(),
            body,
            schedule: SnapshotSchedule::PerCycle,
            max_residual: f64::INFINITY,
            latest: vec![[None; MAX_RECEIVERS]; transmitters.len()],
            cycle: 0,
            last_time: f64::NEG_INFINITY,
            last_estimate: None,
            epoch: None,
        })
    }

    /// Closes the open epoch (per-epoch schedule): its fix from all of its
    /// ranges, or `None` if it has none or cannot be solved. Call after the
    /// last event of a stream; later epochs close themselves.
    pub fn finish_epoch(&mut self) -> Option<PoseEstimate> {
        let time = self.epoch.take()?;
        let estimate = self.solve_pose(time);
        self.cycle += 1;
        if estimate.is_some() {
            self.last_estimate = estimate;
        }
        estimate
    }

    /// The same estimator solving on `schedule`.
    #[must_use]
    pub fn with_schedule(mut self, schedule: SnapshotSchedule) -> Self {
        self.schedule = schedule;
        self
    }

    /// The same estimator rejecting any receiver fix whose RMS range
    /// residual exceeds `max_residual` metres (an echo among its ranges)
    /// after dropping its most positive residual once, and any pose whose
    /// receiver fixes stray more than `10·max_residual` from the rigid body.
    /// Default: no limit.
    #[must_use]
    pub fn with_max_residual(mut self, max_residual: f64) -> Self {
        self.max_residual = max_residual;
        self
    }

    /// One receiver's position. With a residual limit, a fix above it has
    /// its longest-by-residual range dropped (echoes are always too long)
    /// and is solved again from the rest.
    fn solve_receiver(
        &self,
        transmitters: &mut [Transmitter],
        ranges: &mut [f64],
    ) -> Option<Point3<f64>> {
        let fix = self.solver.solve(transmitters, ranges).ok()?;
        if fix.residual_rms <= self.max_residual {
            return Some(fix.position);
        }
        let n = ranges.len();
        if n < 4 || !fix.residual_rms.is_finite() {
            return None;
        }
        let residual = |k: usize| ranges[k] - (fix.position - transmitters[k].position).norm();
        let worst = (0..n).max_by(|&a, &b| residual(a).total_cmp(&residual(b)))?;
        transmitters.swap(worst, n - 1);
        ranges.swap(worst, n - 1);
        let again = self
            .solver
            .solve(&transmitters[..n - 1], &ranges[..n - 1])
            .ok()?;
        (again.residual_rms <= self.max_residual).then_some(again.position)
    }

    fn solve_pose(&self, time: f64) -> Option<PoseEstimate> {
        let mut fixes = [Point3::origin(); MAX_RECEIVERS];
        let mut transmitters = [self.transmitters[0]; MAX_TRANSMITTERS];
        let mut ranges = [0.0; MAX_TRANSMITTERS];
        // Per-cycle fixes use only this cycle's ranges; the sliding window
        // also accepts the previous cycle's (one full cycle back at most).
        let oldest = match self.schedule {
            SnapshotSchedule::PerCycle | SnapshotSchedule::PerEpoch => self.cycle,
            SnapshotSchedule::EveryFiring => self.cycle.saturating_sub(1),
        };
        for (j, fix) in fixes
            .iter_mut()
            .take(self.body.receiver_count())
            .enumerate()
        {
            let mut n = 0;
            for (t, latest) in self.transmitters.iter().zip(&self.latest) {
                if let Some((cycle, d)) = latest[j]
                    && cycle >= oldest
                {
                    transmitters[n] = *t;
                    ranges[n] = d;
                    n += 1;
                }
            }
            *fix = self.solve_receiver(&mut transmitters[..n], &mut ranges[..n])?;
        }
        let fixes = &fixes[..self.body.receiver_count()];
        let pose = self.body.pose_from_receivers(fixes).ok()?;
        if self.max_residual.is_finite() {
            // The receiver fixes must also fit the rigid body; a wrong
            // choice of which range to drop shows here.
            let fits = fixes.iter().enumerate().all(|(j, fix)| {
                (self.body.receiver_position(&pose, j) - fix).norm() <= 10.0 * self.max_residual
            });
            if !fits {
                return None;
            }
        }
        Some(PoseEstimate {
            time,
            pose,
            covariance: None,
        })
    }
}

impl<S: PositionSolver> Estimator for Snapshot<S> {
    fn push(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        match input {
            Input::Ranges(event) => self.update(event),
            other => Err(Error::UnsupportedInput(other.kind())),
        }
    }

    fn update(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
        check_event(
            event,
            self.last_time,
            self.transmitters.len(),
            self.body.receiver_count(),
        )?;
        self.last_time = event.emitted_at();
        let mut closed = None;
        if self.schedule == SnapshotSchedule::PerEpoch
            && self.epoch.is_some_and(|t| event.emitted_at() > t)
        {
            closed = self.finish_epoch();
        }
        let slot = &mut self.latest[event.transmitter()];
        for (j, range) in event.ranges().iter().enumerate() {
            // The event holds only finite, positive ranges.
            slot[j] = range.map(|d| (self.cycle, d));
        }
        if self.schedule == SnapshotSchedule::PerEpoch {
            self.epoch = Some(event.emitted_at());
            return Ok(closed);
        }
        let last_of_cycle = event.transmitter() + 1 == self.transmitters.len();
        let estimate = match self.schedule {
            SnapshotSchedule::PerCycle if !last_of_cycle => None,
            _ => self.solve_pose(event.emitted_at()),
        };
        if last_of_cycle {
            self.cycle += 1;
        }
        if estimate.is_some() {
            self.last_estimate = estimate;
        }
        Ok(estimate)
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.last_estimate
    }

    fn pose_at(&self, time: f64) -> Result<PoseEstimate> {
        // No motion model: the latest fix is the best there is.
        check_query(time, self.last_estimate.map(|e| e.time), || {
            self.no_estimate()
        })?;
        Ok(self.last_estimate.expect("checked: there is an estimate"))
    }

    fn finish(&mut self) -> Result<Option<PoseEstimate>> {
        Ok(self.finish_epoch())
    }

    fn no_estimate(&self) -> Option<NoEstimate> {
        if self.last_estimate.is_some() {
            return None;
        }
        let found = self.body.receiver_count();
        Some(if found < 2 {
            NoEstimate::TooFewReceivers { required: 2, found }
        } else if self.last_time == f64::NEG_INFINITY {
            NoEstimate::NoEvents
        } else if self.cycle == 0 && self.schedule == SnapshotSchedule::PerCycle {
            NoEstimate::Starting {
                heard: self
                    .latest
                    .iter()
                    .filter(|l| l.iter().any(Option::is_some))
                    .count(),
                transmitters: self.transmitters.len(),
            }
        } else {
            NoEstimate::NoFix
        })
    }
}
