//! The paper's 6-state EKF (docs/maths.md §6, eqs. 16–26, corrected).

use nalgebra::{Matrix6, SVector, Vector6};

mod config;
mod state;

pub use config::{PaperEkfConfig, PaperMeasurementNoise, PaperProcessNoise, VirtualSensorSource};
use state::{FilterState, StationaryFixes};

use crate::error::{Error, Result};
use crate::estimator::{Estimator, NoEstimate, PoseEstimate, Snapshot, check_event, check_query};
use crate::event::{MeasurementEvent, PoseReading};
use crate::geometry::{Body, Pose, Transmitter, wrap_angle};
use crate::input::{Input, InputKind};
use crate::settings::Settings;
use crate::solver::Geometric;
use crate::track::kalman::{
    Row, ScalarMeasurement, ScalarOutcome, check_health, check_health_fully, scalar_update,
};
use crate::track::measure::range::range_row;
use crate::track::measure::{CompassHeading, Jacobian, Measurement, StateView, Taken};

/// Measurement rows: (row, innovation, variance, the state a unit row
/// reads, if it is one).
type Rows = [(Vector6<f64>, f64, f64, Option<usize>); MAX_ROWS];

/// The paper's extended Kalman filter (docs/maths.md §6), one predict/update per
/// firing. State `[x, y, z, ψ, α, v]`; process model of eq. 17 (straight
/// line, no yaw rate); measurement = virtual position, heading and speed plus
/// `α·d_ij` for the receivers that heard the firing transmitter (eq. 16).
/// Rows without a value are dropped.
///
/// The update is linearised once at the predicted state (eq. 24) and applied
/// row by row (equivalent to the batch update for a diagonal R), each with
/// the Joseph form by default ([`PaperEkfConfig::covariance_update`]).
///
/// ```
/// use usat::{Estimator, PaperEkf, PaperEkfConfig};
/// use usat::sim::Scenario;
/// let scenario = Scenario::paper(1.0);
/// let config = PaperEkfConfig::default().with_firing_interval(scenario.firing_interval);
/// let mut ekf = PaperEkf::new(config, &scenario.transmitters, scenario.body.clone())?;
/// for firing in scenario.simulate(1)? {
///     firing.feed(&mut ekf)?;
/// }
/// let estimate = ekf.estimate().expect("initialised during the stationary hold");
/// let truth = scenario.trajectory.state_at(estimate.time).pose;
/// assert!((estimate.pose.position - truth.position).norm() < 0.05);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct PaperEkf {
    config: PaperEkfConfig,
    transmitters: Vec<Transmitter>,
    body: Body,
    snapshot: Snapshot<Geometric>,
    stationary: StationaryFixes,
    state: Option<FilterState>,
    rejected_ranges: usize,
    rejected_readings: usize,
    /// Readings pushed since the last firing, fused with the next.
    held: PoseReading,
    /// A compass heading and its σ pushed since the last firing.
    compass: Option<(f64, f64)>,
    /// Times the filter started again after a gap beyond `max_gap`.
    restarts: usize,
    empty_events: usize,
}

/// Maximum rows of one update: position (3), heading, speed, and one range
/// per receiver.
const MAX_ROWS: usize = 6 + crate::geometry::MAX_RECEIVERS;

impl PaperEkf {
    /// A filter for `transmitters` and `body`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad configuration, and the errors of
    /// [`Snapshot::new`].
    pub fn new(config: PaperEkfConfig, transmitters: &[Transmitter], body: Body) -> Result<Self> {
        config.validate()?;
        let geometric = Geometric {
            range_sigma: config.measurement.range,
            ..Geometric::default()
        };
        Ok(Self {
            config,
            transmitters: transmitters.to_vec(),
            snapshot: Snapshot::new(geometric, transmitters, body.clone())?,
            body,
            stationary: StationaryFixes::default(),
            state: None,
            rejected_ranges: 0,
            rejected_readings: 0,
            held: PoseReading::default(),
            compass: None,
            restarts: 0,
            empty_events: 0,
        })
    }

    /// Number of ranges the χ² gate has rejected so far.
    #[must_use]
    pub fn rejected_ranges(&self) -> usize {
        self.rejected_ranges
    }

    /// Number of virtual-sensor readings refused so far: each row (a
    /// position axis, the heading, the speed) off by more than a thousand
    /// of its standard deviations.
    #[must_use]
    pub fn rejected_readings(&self) -> usize {
        self.rejected_readings
    }

    /// Times the filter started again from stationary fixes after a gap
    /// longer than [`PaperEkfConfig::max_gap`].
    #[must_use]
    pub fn restarts(&self) -> usize {
        self.restarts
    }

    /// Checks `event` against the layout (transmitter index, receiver
    /// count), not its time.
    fn check_layout(&self, event: &MeasurementEvent) -> Result<()> {
        check_event(
            event,
            f64::NEG_INFINITY,
            self.transmitters.len(),
            self.body.receiver_count(),
        )
    }

    /// Events that held no range so far: each was checked against the
    /// layout and otherwise changed nothing (the filter's time included).
    #[must_use]
    pub fn empty_events(&self) -> usize {
        self.empty_events
    }

    /// The full state `[x, y, z, ψ, α, v]` and its covariance, once
    /// initialised.
    #[must_use]
    pub fn state(&self) -> Option<(Vector6<f64>, Matrix6<f64>)> {
        self.state.map(|s| (s.x, s.p))
    }

    fn initialise(&mut self, time: f64) {
        let fixes = &self.stationary;
        let n = fixes.count as f64;
        // Sample variances need two fixes; one fix gets the floors only.
        let var = |m2: f64| if fixes.count > 1 { m2 / (n - 1.0) } else { 0.0 };
        let pos_floor = 0.005f64.powi(2);
        let heading_floor = 0.5f64.to_radians().powi(2);
        let x = Vector6::new(
            fixes.mean.x,
            fixes.mean.y,
            fixes.mean.z,
            wrap_angle(fixes.heading_ref + fixes.heading_mean),
            1.0,
            0.0,
        );
        let p = Matrix6::from_diagonal(&Vector6::new(
            var(fixes.m2.x).max(pos_floor),
            var(fixes.m2.y).max(pos_floor),
            var(fixes.m2.z).max(pos_floor),
            var(fixes.heading_m2).max(heading_floor),
            0.005f64.powi(2),
            0.05f64.powi(2),
        ));
        self.state = Some(FilterState { x, p, time });
    }

    /// Every measurement row of this step, linearised at the predicted
    /// state (eq. 24): the virtual sensors', then each usable range's.
    fn rows(
        &self,
        event: &MeasurementEvent,
        predicted: &Vector6<f64>,
        virtual_pose: Option<Pose>,
        speed: Option<f64>,
        compass: Option<(f64, f64)>,
    ) -> (Rows, usize) {
        let m = self.config.measurement;
        // (row, innovation, variance, the state a unit row reads, if it is one)
        let mut rows = [(Vector6::zeros(), 0.0, 0.0, None); MAX_ROWS];
        let mut n = 0;
        let mut push = |row: Vector6<f64>, innovation: f64, variance: f64, unit: Option<usize>| {
            rows[n] = (row, innovation, variance, unit);
            n += 1;
        };
        Self::pose_rows(&m, predicted, virtual_pose, speed, compass, &mut push);
        for (j, range) in event.ranges().iter().enumerate() {
            // Ranges beyond the maximum are dropped (docs/maths.md §6.3); the
            // event holds only finite, positive ones.
            let Some(d) = range.filter(|d| *d <= self.config.max_range) else {
                continue;
            };
            let (row, expected) = self.range_row(predicted, event.transmitter(), j);
            push(
                row,
                d - expected,
                event.range_sigma(j, m.range).powi(2),
                None,
            );
        }
        (rows, n)
    }

    /// The rows of the virtual sensors (position, heading, speed) and of a
    /// compass, each reading one state, handed to `push`. The compass is the
    /// tight filter's [`CompassHeading`], read through the same view.
    fn pose_rows(
        m: &PaperMeasurementNoise,
        predicted: &Vector6<f64>,
        virtual_pose: Option<Pose>,
        speed: Option<f64>,
        compass: Option<(f64, f64)>,
        push: &mut impl FnMut(Vector6<f64>, f64, f64, Option<usize>),
    ) {
        if let Some(pose) = virtual_pose {
            for axis in 0..3 {
                let innovation = pose.position[axis] - predicted[axis];
                push(
                    Vector6::ith(axis, 1.0),
                    innovation,
                    m.position.powi(2),
                    Some(axis),
                );
            }
            let innovation = wrap_angle(pose.heading - predicted[3]);
            push(Vector6::ith(3, 1.0), innovation, m.heading.powi(2), Some(3));
        }
        if let Some((heading, sigma)) = compass {
            let slots = state::slots();
            let view = StateView::new(predicted.as_slice(), &slots);
            let reading = CompassHeading::new(heading, sigma);
            if let Some(row) = reading.row(&view, 0, Taken::AsMeasured)
                && let Jacobian::Unit(k) = row.jacobian
            {
                push(Vector6::ith(k, 1.0), row.innovation, row.variance, Some(k));
            }
        }
        if let Some(v) = speed {
            push(
                Vector6::ith(5, 1.0),
                v - predicted[5],
                m.speed.powi(2),
                Some(5),
            );
        }
    }

    /// The virtual pose and speed readings of this step (finite ones
    /// only): from the pose reading, or the pose from the geometric `fix`
    /// in the real-robot mode (speed from the reading either way).
    fn virtual_sensors(
        &self,
        reading: Option<&PoseReading>,
        fix: Option<Pose>,
    ) -> (Option<Pose>, Option<f64>) {
        let pose = match self.config.sensors {
            VirtualSensorSource::Readings => reading.and_then(|r| {
                Some(Pose {
                    position: r.position?,
                    heading: r.heading?,
                })
            }),
            VirtualSensorSource::GeometricFixes => fix,
        };
        let finite_pose = pose
            .filter(|p| p.heading.is_finite() && p.position.coords.iter().all(|v| v.is_finite()));
        let speed = reading.and_then(|r| r.speed).filter(|v| v.is_finite());
        (finite_pose, speed)
    }

    /// The range row of H (eq. 24) and the predicted range `α·d_ij`.
    fn range_row(
        &self,
        x: &Vector6<f64>,
        transmitter: usize,
        receiver: usize,
    ) -> (SVector<f64, 6>, f64) {
        let shared = range_row(
            [x[0], x[1], x[2]],
            x[3].sin_cos(),
            x[4],
            &self.body.offsets()[receiver],
            &self.transmitters[transmitter].position,
        );
        let [gx, gy, gz, g_heading, g_alpha] = shared.gradient;
        let row = Vector6::new(gx, gy, gz, g_heading, g_alpha, 0.0);
        (row, shared.expected)
    }

    /// The predicted `state` updated with this step's rows, if healthy.
    fn correct(
        &mut self,
        mut state: FilterState,
        event: &MeasurementEvent,
        virtual_pose: Option<Pose>,
        speed: Option<f64>,
        compass: Option<(f64, f64)>,
    ) -> Result<FilterState> {
        let predicted = state.x;
        let (rows, n) = self.rows(event, &predicted, virtual_pose, speed, compass);
        for &(row, innovation, variance, unit) in &rows[..n] {
            // Sequential form of the batch update: the innovation is taken
            // about the predicted state, less what earlier rows already moved.
            let mut moved = state.x - predicted;
            moved[3] = wrap_angle(moved[3]);
            let nu = innovation - row.dot(&moved);
            let gate = if unit.is_none() {
                self.config.gate
            } else {
                Some(READING_GATE)
            };
            let measurement = ScalarMeasurement {
                row: Row::unit_or_dense(unit, &row),
                innovation: nu,
                variance,
            };
            if let ScalarOutcome::Rejected(_) = scalar_update(
                &mut state.x,
                &mut state.p,
                &measurement,
                gate,
                None,
                self.config.covariance_update,
            )? {
                if unit.is_some() {
                    self.rejected_readings += 1;
                } else {
                    self.rejected_ranges += 1;
                }
            }
        }
        state.x[3] = wrap_angle(state.x[3]);
        check_health_fully(&state.x, &state.p)?;
        Ok(state)
    }
}

/// The χ² gate on each virtual-sensor reading: a thousand standard
/// deviations. The paper's EKF is over-confident once its robot moves (its
/// NEES reaches 30 at 1 m/s), so a gate at a few σ would refuse the very
/// readings that keep it on track; this one refuses only readings off by
/// orders of magnitude (a failed sensor, a unit error), which it used to
/// take at face value.
const READING_GATE: f64 = 1e6;

impl Estimator for PaperEkf {
    /// Ranges update the filter; pose readings, odometry (its speed) and a
    /// compass heading are held and fused with the next firing, as the
    /// paper samples its virtual sensors with each firing.
    fn push(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        let time = input.time();
        if let Some(state) = &self.state
            && time < state.time
        {
            return Err(Error::NonIncreasingTime {
                previous: state.time,
                current: time,
            });
        }
        match input {
            Input::Ranges(event) => return self.update(event),
            Input::Pose { reading, .. } => {
                let held = &mut self.held;
                held.position = reading.position.or(held.position);
                held.heading = reading.heading.or(held.heading);
                held.speed = reading.speed.or(held.speed);
            }
            Input::Odometry(odometry) => self.held.speed = Some(odometry.speed),
            Input::Heading(h) if h.heading.is_finite() && h.sigma.is_finite() && h.sigma > 0.0 => {
                self.compass = Some((h.heading, h.sigma));
            }
            other => return Err(Error::UnsupportedInput(other.kind())),
        }
        Ok(None)
    }

    fn accepts(&self, kind: InputKind) -> bool {
        matches!(
            kind,
            InputKind::Ranges | InputKind::Pose | InputKind::Odometry | InputKind::Heading
        )
    }

    fn pose_at(&self, time: f64) -> Result<PoseEstimate> {
        check_query(time, self.state.map(|s| s.time), || self.no_estimate())?;
        let mut state = self.state.expect("checked: there is an estimate");
        let dt = time - state.time;
        if dt > 0.0 {
            state.predict(dt, &self.config);
        }
        check_health(&state.x, &state.p)?;
        Ok(state.pose())
    }

    fn update(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
        // A firing nobody heard says nothing, not even that time has
        // passed: it is checked against the layout, counted, and dropped.
        if event.is_empty() {
            self.check_layout(event)?;
            self.empty_events += 1;
            return Ok(self.estimate());
        }
        let held = std::mem::take(&mut self.held);
        let compass = self.compass.take();
        let reading = (held != PoseReading::default()).then_some(&held);
        // The geometric snapshot serves the initialisation and, in the
        // real-robot mode, the virtual sensors; it also checks time order,
        // transmitter index and receiver count. Otherwise check here.
        if self
            .state
            .is_some_and(|s| event.emitted_at() - s.time > self.config.max_gap)
        {
            self.state = None;
            self.stationary = StationaryFixes::default();
            self.restarts += 1;
        }
        let needs_snapshot =
            self.state.is_none() || self.config.sensors == VirtualSensorSource::GeometricFixes;
        let fix = if needs_snapshot {
            self.snapshot.update(event)?
        } else {
            // Time order is checked against the filter's own time below.
            self.check_layout(event)?;
            None
        };
        let Some(mut state) = self.state else {
            if let Some(fix) = fix {
                self.stationary.add(&fix.pose);
                if self.stationary.count >= self.config.init_cycles {
                    self.initialise(fix.time);
                    return Ok(self.estimate());
                }
            }
            return Ok(None);
        };
        let dt = event.emitted_at() - state.time;
        if dt.is_nan() || dt < 0.0 {
            return Err(Error::NonIncreasingTime {
                previous: state.time,
                current: event.emitted_at(),
            });
        }
        // Equal times are one epoch: its rows apply at the same state time.
        if dt > 0.0 {
            state.predict(dt, &self.config);
        }
        let (virtual_pose, speed) = self.virtual_sensors(reading, fix.map(|f| f.pose));
        // Committed only once the update has passed its health check: a
        // failed step leaves the filter as it was.
        self.state = Some(self.correct(state, event, virtual_pose, speed, compass)?);
        Ok(self.estimate())
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.state.as_ref().map(FilterState::pose)
    }

    fn no_estimate(&self) -> Option<NoEstimate> {
        if self.state.is_some() {
            return None;
        }
        // It starts from the snapshot's fixes over its stationary cycles.
        Some(match self.snapshot.no_estimate() {
            None => NoEstimate::Starting {
                heard: self.transmitters.len(),
                transmitters: self.transmitters.len(),
            },
            Some(reason) => reason,
        })
    }
}

#[cfg(test)]
mod tests;
