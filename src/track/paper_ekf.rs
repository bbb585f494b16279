//! The paper's 6-state EKF (docs/maths.md §6, eqs. 16–26, corrected).

use nalgebra::{Matrix4, Matrix6, Point3, SVector, Vector3, Vector6};

use super::kalman::{
    CovarianceUpdate, Row, RowGroups, ScalarMeasurement, ScalarOutcome, check_health,
    check_health_fully, propagate_sparse, scalar_update,
};
use super::range_row::range_row;
use crate::error::{Error, Result};
use crate::estimator::{Estimator, NoEstimate, PoseEstimate, Snapshot, check_event, check_query};
use crate::event::{MeasurementEvent, PoseReading};
use crate::geometry::{Body, Pose, Transmitter, wrap_angle};
use crate::input::{Input, InputKind};
use crate::settings::{
    MAX_ANGLE, MAX_DURATION, MAX_LENGTH, MAX_NOISE_DENSITY, MAX_RATE, MAX_RATIO, MIN_INTERVAL,
    Settings, at_most, between, gate, spread,
};
use crate::solver::Geometric;

/// Measurement rows: (row, innovation, variance, the state a unit row
/// reads, if it is one).
type Rows = [(Vector6<f64>, f64, f64, Option<usize>); MAX_ROWS];

/// Where the motion step's Jacobian (eq. 26) differs from the identity:
/// x and y by heading and speed.
const JACOBIAN: [(usize, usize); 4] = [(0, 3), (0, 5), (1, 3), (1, 5)];
/// Its row structure.
const ROW_GROUPS: RowGroups = RowGroups::of(&JACOBIAN);

/// Measurement noise standard deviations, the paper's R (docs/maths.md §6.5).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PaperMeasurementNoise {
    /// Virtual position sensor, per axis, metres. Paper: 0.05 m.
    pub position: f64,
    /// Virtual heading sensor, radians. Paper: 0.1501 rad (8.6°).
    pub heading: f64,
    /// Each range, metres. Paper: 0.006 m.
    pub range: f64,
    /// Virtual speed sensor, m/s. Paper: 0.005 m/s.
    pub speed: f64,
}

/// Process noise standard deviations per firing step, the paper's Q
/// (docs/maths.md §6.5).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PaperProcessNoise {
    /// Position, per axis, metres. Paper: 0.001 m.
    pub position: f64,
    /// Heading, radians. Paper: 0.02967 rad (1.7°).
    pub heading: f64,
    /// Speed-of-sound factor α (dimensionless). Paper: 1e-4.
    pub alpha: f64,
    /// Speed, m/s. Paper: 0.0007 m/s.
    pub speed: f64,
}

/// Where the EKF's virtual position and heading rows come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum VirtualSensorSource {
    /// From the [`PoseReading`] passed with each event: in simulation the
    /// paper's truth-plus-noise sensors (eq. 15).
    #[default]
    Readings,
    /// As a real robot has them (docs/maths.md §6.3): position and heading from
    /// the geometric per-cycle fix, when a new one exists; speed only from a
    /// reading's `speed` (odometry), else that row is dropped.
    GeometricFixes,
}

/// Settings of [`PaperEkf`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PaperEkfConfig {
    /// Measurement noise R.
    pub measurement: PaperMeasurementNoise,
    /// Process noise Q, per step of `firing_interval`; scaled by `Δt/T_f`
    /// when the interval varies.
    pub process: PaperProcessNoise,
    /// Nominal firing interval `T_f`, seconds.
    pub firing_interval: f64,
    /// Stationary geometric fixes averaged for the initial state
    /// (docs/maths.md §6.7). Default 4 (about 1 s at 60 ms firings).
    pub init_cycles: usize,
    /// Source of the virtual position and heading rows.
    pub sensors: VirtualSensorSource,
    /// χ² gate on each range's normalised innovation squared; `None` (the
    /// paper's choice, and the default) accepts every range.
    pub gate: Option<f64>,
    /// Ranges above this are dropped as impossible (docs/maths.md §1.1), metres.
    /// Default 100 m.
    pub max_range: f64,
    /// Covariance update form. Default Joseph (docs/maths.md §6.6).
    pub covariance_update: CovarianceUpdate,
    /// The longest gap between firings the filter predicts across, seconds:
    /// after a longer one it starts again from stationary fixes, as at
    /// first (its per-step process noise, scaled by the gap, would make a
    /// covariance the first ranges cannot bring back to a sound one).
    /// Default 5 s; at most an hour.
    #[cfg_attr(feature = "serde", serde(default = "default_max_gap"))]
    pub max_gap: f64,
}

/// [`PaperEkfConfig::max_gap`]'s default, seconds.
#[cfg(feature = "serde")]
fn default_max_gap() -> f64 {
    PaperEkfConfig::default().max_gap
}

impl Default for PaperEkfConfig {
    /// The paper's settings (docs/maths.md §6.5), for its firings every 60 ms.
    fn default() -> Self {
        Self {
            measurement: PaperMeasurementNoise {
                position: 0.05,
                heading: 0.1501,
                range: 0.006,
                speed: 0.005,
            },
            process: PaperProcessNoise {
                position: 0.001,
                heading: 0.02967,
                alpha: 1e-4,
                speed: 0.0007,
            },
            firing_interval: 0.06,
            init_cycles: 4,
            sensors: VirtualSensorSource::Readings,
            gate: None,
            max_range: 100.0,
            covariance_update: CovarianceUpdate::Joseph,
            max_gap: 5.0,
        }
    }
}

impl PaperEkfConfig {
    /// The same settings for firings every `firing_interval` seconds (the
    /// process noise is per firing step).
    #[must_use]
    pub fn with_firing_interval(self, firing_interval: f64) -> Self {
        Self {
            firing_interval,
            ..self
        }
    }
}

impl Settings for PaperEkfConfig {
    fn validate(&self) -> Result<()> {
        let m = &self.measurement;
        let q = &self.process;
        for (name, value, max) in [
            ("measurement.position", m.position, MAX_LENGTH),
            ("measurement.heading", m.heading, MAX_ANGLE),
            ("measurement.range", m.range, MAX_LENGTH),
            ("measurement.speed", m.speed, MAX_RATE),
        ] {
            at_most(name, value, max)?;
        }
        // Process noises become state variances: kept off the underflow.
        for (name, value, max) in [
            ("process.position", q.position, MAX_NOISE_DENSITY),
            ("process.heading", q.heading, MAX_ANGLE),
            ("process.alpha", q.alpha, MAX_RATIO),
            ("process.speed", q.speed, MAX_RATE),
        ] {
            spread(name, value, max)?;
        }
        at_most("max_range", self.max_range, MAX_LENGTH)?;
        at_most("max_gap", self.max_gap, MAX_DURATION)?;
        between(
            "firing_interval",
            self.firing_interval,
            (MIN_INTERVAL, MAX_DURATION),
        )?;
        if self.init_cycles == 0 {
            return Err(Error::InvalidSetting {
                name: "init_cycles",
                value: 0.0,
            });
        }
        gate("gate", self.gate)
    }
}

/// Running mean and variance of the stationary fixes (Welford).
#[derive(Debug, Clone, Copy, Default)]
struct StationaryFixes {
    count: usize,
    mean: Vector3<f64>,
    m2: Vector3<f64>,
    heading_ref: f64,
    heading_mean: f64,
    heading_m2: f64,
}

impl StationaryFixes {
    fn add(&mut self, pose: &Pose) {
        if self.count == 0 {
            self.heading_ref = pose.heading;
        }
        self.count += 1;
        let n = self.count as f64;
        let delta = pose.position.coords - self.mean;
        self.mean += delta / n;
        self.m2 += delta.component_mul(&(pose.position.coords - self.mean));
        // Headings relative to the first one, so the mean never straddles ±π.
        let h = wrap_angle(pose.heading - self.heading_ref);
        let dh = h - self.heading_mean;
        self.heading_mean += dh / n;
        self.heading_m2 += dh * (h - self.heading_mean);
    }
}

/// The filter's state `X = [x, y, z, ψ, α, v]` (eq. 17) and covariance.
#[derive(Debug, Clone, Copy)]
struct FilterState {
    x: Vector6<f64>,
    p: Matrix6<f64>,
    time: f64,
}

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

    /// Predict (eqs. 17, 25, 26): `X ← f(X)`, `P ← A P Aᵀ + Q`.
    /// The pose part of a state.
    fn pose_of(s: &FilterState) -> PoseEstimate {
        PoseEstimate {
            time: s.time,
            pose: Pose {
                position: Point3::new(s.x[0], s.x[1], s.x[2]),
                heading: s.x[3],
            },
            covariance: Some(Matrix4::from(s.p.fixed_view::<4, 4>(0, 0))),
        }
    }

    fn predict(state: &mut FilterState, dt: f64, config: &PaperEkfConfig) {
        let x = &mut state.x;
        let (s, c) = x[3].sin_cos();
        let v = x[5];
        // Eq. 26 at X̂(k|k), before the state moves: the identity plus these.
        let jacobian = [-v * s * dt, c * dt, v * c * dt, s * dt];
        x[0] += v * c * dt;
        x[1] += v * s * dt;
        let q = &config.process;
        let scale = dt / config.firing_interval;
        let q_diag = [
            q.position.powi(2),
            q.position.powi(2),
            q.position.powi(2),
            q.heading.powi(2),
            q.alpha.powi(2),
            q.speed.powi(2),
        ];
        propagate_sparse(&mut state.p, &JACOBIAN, &jacobian, &ROW_GROUPS);
        for (k, qk) in q_diag.iter().enumerate() {
            state.p[(k, k)] += qk * scale;
        }
        state.time += dt;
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
        if let Some(pose) = virtual_pose {
            for axis in 0..3 {
                push(
                    Vector6::ith(axis, 1.0),
                    pose.position[axis] - predicted[axis],
                    m.position.powi(2),
                    Some(axis),
                );
            }
            push(
                Vector6::ith(3, 1.0),
                wrap_angle(pose.heading - predicted[3]),
                m.heading.powi(2),
                Some(3),
            );
        }
        if let Some((heading, sigma)) = compass {
            push(
                Vector6::ith(3, 1.0),
                wrap_angle(heading - predicted[3]),
                sigma * sigma,
                Some(3),
            );
        }
        if let Some(v) = speed {
            push(
                Vector6::ith(5, 1.0),
                v - predicted[5],
                m.speed.powi(2),
                Some(5),
            );
        }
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
            Self::predict(&mut state, dt, &self.config);
        }
        check_health(&state.x, &state.p)?;
        Ok(Self::pose_of(&state))
    }

    fn update(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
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
            check_event(
                event,
                f64::NEG_INFINITY,
                self.transmitters.len(),
                self.body.receiver_count(),
            )?;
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
            Self::predict(&mut state, dt, &self.config);
        }
        let (virtual_pose, speed) = self.virtual_sensors(reading, fix.map(|f| f.pose));
        // Committed only once the update has passed its health check: a
        // failed step leaves the filter as it was.
        self.state = Some(self.correct(state, event, virtual_pose, speed, compass)?);
        Ok(self.estimate())
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.state.as_ref().map(Self::pose_of)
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
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use core::f64::consts::FRAC_PI_4;

    fn test_filter() -> PaperEkf {
        let transmitters = [Transmitter::new(1, 0.0, 0.0, 2.8)];
        PaperEkf::new(
            PaperEkfConfig::default().with_firing_interval(0.06),
            &transmitters,
            Body::paper(),
        )
        .unwrap()
    }

    #[test]
    fn range_rows_match_the_spec_test_vector() {
        // docs/maths.md §6.4: X = [1, 1, 0, π/4, 1, 0.5], T = (0, 0, 2.8).
        let ekf = test_filter();
        let x = Vector6::new(1.0, 1.0, 0.0, FRAC_PI_4, 1.0, 0.5);
        let (row, d) = ekf.range_row(&x, 0, 0);
        assert_relative_eq!(d, 2.991702441, epsilon = 1e-9);
        let expected = Vector6::new(
            0.325985382,
            0.133355253,
            -0.935921956,
            0.192630129,
            2.991702441,
            0.0,
        );
        assert_relative_eq!(row, expected, epsilon = 1e-9);
        let h: Vec<f64> = (1..4).map(|j| ekf.range_row(&x, 0, j).0[3]).collect();
        assert_relative_eq!(h[0], 0.170284301, epsilon = 1e-9);
        assert_relative_eq!(h[1], -0.170284301, epsilon = 1e-9);
        assert_relative_eq!(h[2], -0.192630129, epsilon = 1e-9);
        let d: Vec<f64> = (0..4).map(|j| ekf.range_row(&x, 0, j).1).collect();
        assert_relative_eq!(d[1], 3.384293354, epsilon = 1e-9);
        assert_relative_eq!(d[3], 2.991702441, epsilon = 1e-9);
    }

    #[test]
    fn range_rows_match_finite_differences() {
        let ekf = test_filter();
        for x in &[
            Vector6::new(1.0, 1.0, 0.0, FRAC_PI_4, 1.0, 0.5),
            Vector6::new(3.2, -0.4, 0.3, -2.9, 1.004, 0.0),
            Vector6::new(-1.0, 2.5, 0.1, 1.7, 0.998, 1.2),
        ] {
            for j in 0..4 {
                let (row, _) = ekf.range_row(x, 0, j);
                for i in 0..6 {
                    let step = 1e-6;
                    let mut up = *x;
                    let mut down = *x;
                    up[i] += step;
                    down[i] -= step;
                    let numeric =
                        (ekf.range_row(&up, 0, j).1 - ekf.range_row(&down, 0, j).1) / (2.0 * step);
                    assert_relative_eq!(row[i], numeric, epsilon = 1e-8);
                }
            }
        }
    }

    #[test]
    fn process_jacobian_matches_finite_differences() {
        // Eq. 26 (corrected sign of A[1,4]) against central differences of f.
        let config = PaperEkfConfig::default().with_firing_interval(0.06);
        let f = |x: Vector6<f64>| {
            let mut s = FilterState {
                x,
                p: Matrix6::identity(),
                time: 0.0,
            };
            PaperEkf::predict(&mut s, 0.06, &config);
            s.x
        };
        let x = Vector6::new(1.0, 2.0, 0.0, 0.7, 1.0, 0.8);
        let mut s = FilterState {
            x,
            p: Matrix6::zeros(),
            time: 0.0,
        };
        PaperEkf::predict(&mut s, 0.06, &config);
        // With P = 0 the predicted covariance is Q; use P = I to read A·Aᵀ.
        let mut numeric = Matrix6::zeros();
        for i in 0..6 {
            let step = 1e-6;
            let (mut up, mut down) = (x, x);
            up[i] += step;
            down[i] -= step;
            numeric.set_column(i, &((f(up) - f(down)) / (2.0 * step)));
        }
        let mut with_identity = FilterState {
            x,
            p: Matrix6::identity(),
            time: 0.0,
        };
        PaperEkf::predict(&mut with_identity, 0.06, &config);
        let q = s.p;
        assert_relative_eq!(
            with_identity.p - q,
            numeric * numeric.transpose(),
            epsilon = 1e-9
        );
    }
}
