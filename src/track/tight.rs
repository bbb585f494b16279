//! A tightly coupled range filter: every arrival is a scalar update at its
//! own reception time.

use nalgebra::{Matrix4, Point3, SMatrix, SVector};

use super::{CovarianceUpdate, ScalarMeasurement, ScalarOutcome, check_health, scalar_update};
use crate::error::{Error, Result};
use crate::estimator::{Estimator, PoseEstimate, Snapshot, check_event};
use crate::event::{MeasurementEvent, PoseReading};
use crate::geometry::{Body, MAX_RECEIVERS, Pose, Transmitter, wrap_angle};
use crate::solver::LeastSquares;

type State = SVector<f64, 7>;
type Covariance = SMatrix<f64, 7, 7>;
/// The motion Jacobian as the identity plus these `(row, column, value)` entries.
type SparseJacobian = [(usize, usize, f64); 7];

// State layout: [x, y, z, ψ, α, v, ω].
const PSI: usize = 3;
const ALPHA: usize = 4;
const SPEED: usize = 5;
const YAW_RATE: usize = 6;

/// `P ← A P Aᵀ` for the motion Jacobian `A = I + E` of [`TightEkf::step_mean_from`],
/// whose entries sit in rows x, y, ψ and columns ψ, v, ω; the same as
/// [`propagate_sparse`](super::propagate_sparse) with the indices fixed.
fn propagate_ctrv(p: &mut Covariance, jacobian: &SparseJacobian) {
    let e = jacobian.map(|(_, _, v)| v);
    debug_assert!(jacobian.iter().map(|&(r, c, _)| (r, c)).eq([
        (0, PSI),
        (0, SPEED),
        (0, YAW_RATE),
        (1, PSI),
        (1, SPEED),
        (1, YAW_RATE),
        (PSI, YAW_RATE)
    ]));
    let columns = &mut p.data.0;
    // (I + E) P: rows x and y gain multiples of rows ψ, v, ω; then row ψ of ω
    // (last, so rows x and y read the original row ψ).
    for c in columns.iter_mut() {
        let (psi, v, w) = (c[PSI], c[SPEED], c[YAW_RATE]);
        c[0] += e[0] * psi + e[1] * v + e[2] * w;
        c[1] += e[3] * psi + e[4] * v + e[5] * w;
        c[PSI] += e[6] * w;
    }
    // … (I + E)ᵀ: the same on columns.
    let (psi, v, w) = (columns[PSI], columns[SPEED], columns[YAW_RATE]);
    for i in 0..7 {
        columns[0][i] += e[0] * psi[i] + e[1] * v[i] + e[2] * w[i];
        columns[1][i] += e[3] * psi[i] + e[4] * v[i] + e[5] * w[i];
        columns[PSI][i] += e[6] * w[i];
    }
    super::symmetrise(p);
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ`: a Taylor rotation for the
/// turns within a firing interval (|θ| < 0.1, error below 1e-17), the
/// library functions otherwise.
fn rotate((s, c): (f64, f64), theta: f64) -> (f64, f64) {
    let t2 = theta * theta;
    let (st, ct) = if theta.abs() < 1e-3 {
        // Error below θ⁵/120 < 1e-17.
        (theta * (1.0 - t2 / 6.0), 1.0 - t2 * (0.5 - t2 / 24.0))
    } else if theta.abs() < 0.1 {
        // Taylor to θ⁹ and θ¹⁰: error below θ¹¹/11! < 3e-19.
        let sin =
            theta * (1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0))));
        let cos = 1.0
            - t2 / 2.0
                * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (1.0 - t2 / 90.0))));
        (sin, cos)
    } else {
        theta.sin_cos()
    };
    (s * ct + c * st, c * ct - s * st)
}

/// The motion model of [`TightEkf`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum MotionModel {
    /// The paper's model: straight line at constant speed, yaw rate fixed at
    /// zero (heading changes only through process noise).
    Straight,
    /// Constant turn rate and speed (CTRV): the yaw rate is a state.
    #[default]
    ConstantTurnRate,
    /// Velocity not tied to the heading (omnidirectional robots, pushed
    /// trolleys, sideslip): the speed state is the forward and the yaw-rate
    /// state the lateral body-frame velocity, m/s; the heading follows its
    /// random walk (`heading_noise`), and the lateral velocity the
    /// acceleration noise.
    Holonomic,
}

/// Settings of [`TightEkf`]. Process noise is given as continuous-time
/// densities, so the filter is right for any firing interval.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TightEkfConfig {
    /// Range noise standard deviation, metres. Default 0.006 m.
    pub range_sigma: f64,
    /// Nominal speed of sound used to turn ranges into flight times (and so
    /// reception times), m/s. Default 343.21 m/s (20 °C). α absorbs its error.
    pub speed_of_sound: f64,
    /// Motion model. Default constant turn rate.
    pub motion: MotionModel,
    /// Longitudinal acceleration noise density, m/s²/√Hz. Default 0.3
    /// (smooth robot motion; sudden starts are caught as manoeuvres).
    pub acceleration_noise: f64,
    /// Yaw acceleration noise density (CTRV), rad/s²/√Hz. Default 0.2.
    pub yaw_acceleration_noise: f64,
    /// Heading random walk, rad/√s (the only heading change of the straight
    /// model; a small allowance for slip in CTRV). Default 0.002.
    pub heading_noise: f64,
    /// Horizontal position random walk (wheel slip, lateral motion), m/√s.
    /// Default 0.001.
    pub position_noise: f64,
    /// Vertical position random walk, m/√s. Default 0.0001 (a floor robot).
    pub vertical_noise: f64,
    /// Random walk of α, 1/√s. Default 1e-5.
    pub alpha_noise: f64,
    /// Known height of the body reference point, metres (a robot on a
    /// level floor): `Some(z)` pins z there (zero variance, no vertical
    /// process noise). Default `None` (z estimated).
    pub known_height: Option<f64>,
    /// Whether α is estimated. `false` holds it at 1 (radio ranging, or
    /// ultrasound with a trusted speed of sound). Default true.
    pub estimate_alpha: bool,
    /// Prior standard deviation of α: about 0.0018 per kelvin of air
    /// temperature uncertainty. Default 0.005 (≈3 K); see
    /// [`with_known_temperature`](Self::with_known_temperature).
    pub alpha_prior_sigma: f64,
    /// Prior standard deviation of the speed, m/s. Default 0.5.
    pub speed_prior_sigma: f64,
    /// χ² gate on each range's normalised innovation squared; `None`
    /// accepts everything. Default 10.83 (1 degree of freedom, 0.1 %).
    pub gate: Option<f64>,
    /// Speed standard deviation, m/s, added when a firing looks like a
    /// manoeuvre rather than echoes: when at least three of its arrivals (or
    /// all, if fewer) fail the gate, the firing is undone, the speed, heading
    /// and position uncertainty are widened, and the firing is fused again.
    /// Echoes hit receivers independently, so this rarely mistakes them for
    /// motion. Default 0.5 m/s.
    pub manoeuvre_speed_sigma: f64,
    /// Ranges above this are dropped as impossible (usat-math §1.1), metres.
    /// Default 100 m.
    pub max_range: f64,
    /// Covariance update form. Default Joseph.
    pub covariance_update: CovarianceUpdate,
}

impl Default for TightEkfConfig {
    fn default() -> Self {
        Self {
            range_sigma: 0.006,
            speed_of_sound: 343.21,
            motion: MotionModel::ConstantTurnRate,
            acceleration_noise: 0.3,
            yaw_acceleration_noise: 0.2,
            heading_noise: 0.002,
            position_noise: 0.001,
            vertical_noise: 0.0001,
            alpha_noise: 1e-5,
            known_height: None,
            estimate_alpha: true,
            alpha_prior_sigma: 0.005,
            speed_prior_sigma: 0.5,
            gate: Some(10.83),
            manoeuvre_speed_sigma: 0.5,
            max_range: 100.0,
            covariance_update: CovarianceUpdate::Joseph,
        }
    }
}

impl TightEkfConfig {
    /// The same settings for air whose temperature is known to within
    /// `sigma_kelvin`: sets the nominal speed of sound from
    /// `temperature_celsius` and α's prior to `sigma_kelvin·∂c/∂T / c`.
    ///
    /// # Errors
    /// As [`speed_of_sound`](crate::speed_of_sound);
    /// [`Error::InvalidSetting`] for a negative or non-finite `sigma_kelvin`.
    pub fn with_known_temperature(
        self,
        temperature_celsius: f64,
        sigma_kelvin: f64,
    ) -> Result<Self> {
        if !(sigma_kelvin.is_finite() && sigma_kelvin >= 0.0) {
            return Err(Error::InvalidSetting {
                name: "sigma_kelvin",
                value: sigma_kelvin,
            });
        }
        let c = crate::ranging::speed_of_sound(temperature_celsius)?;
        // dc/dT = c / (2 (273.15 + T)); a floor keeps the prior proper.
        let relative = sigma_kelvin / (2.0 * (273.15 + temperature_celsius));
        Ok(Self {
            speed_of_sound: c,
            alpha_prior_sigma: relative.max(1e-5),
            ..self
        })
    }

    fn validate(&self) -> Result<()> {
        for (name, value) in [
            ("range_sigma", self.range_sigma),
            ("speed_of_sound", self.speed_of_sound),
            ("acceleration_noise", self.acceleration_noise),
            ("yaw_acceleration_noise", self.yaw_acceleration_noise),
            ("heading_noise", self.heading_noise),
            ("position_noise", self.position_noise),
            ("vertical_noise", self.vertical_noise),
            ("alpha_noise", self.alpha_noise),
            ("alpha_prior_sigma", self.alpha_prior_sigma),
            ("speed_prior_sigma", self.speed_prior_sigma),
            ("manoeuvre_speed_sigma", self.manoeuvre_speed_sigma),
            ("max_range", self.max_range),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        if let Some(gate) = self.gate {
            if gate.is_nan() || gate <= 0.0 {
                return Err(Error::InvalidSetting {
                    name: "gate",
                    value: gate,
                });
            }
        }
        Ok(())
    }
}

/// Tightly coupled EKF on raw ranges. State `[x, y, z, ψ, α, v, ω]`.
///
/// Each arrival is fused at its reception time `t_emit + d/c` with the
/// receiver's lever arm on the body, so position, heading, speed, yaw rate
/// and α are all observed from ranges alone; the motion between firings
/// (the paper's motion error, usat-math §7.3) is modelled instead of
/// ignored. Ranges whose χ² statistic exceeds the gate (echoes, multipath)
/// are rejected and counted; missed arrivals are skipped. Initialisation
/// uses the first full cycle of ranges ([`LeastSquares`] per receiver).
///
/// ```
/// use usat::{Estimator, TightEkf, TightEkfConfig};
/// use usat::sim::Scenario;
/// let scenario = Scenario::paper(1.0);
/// let mut filter = TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone())?;
/// for firing in scenario.simulate(1)? {
///     filter.update(&firing.event, None)?;
/// }
/// let estimate = filter.estimate().expect("initialised");
/// let truth = scenario.trajectory.state_at(estimate.time).pose;
/// assert!((estimate.pose.position - truth.position).norm() < 0.03);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct TightEkf {
    config: TightEkfConfig,
    transmitters: Vec<Transmitter>,
    body: Body,
    snapshot: Snapshot<LeastSquares>,
    state: Option<(State, Covariance, f64)>,
    last_emission: f64,
    rejected: usize,
    accepted: usize,
    manoeuvres: usize,
    consecutive_manoeuvres: usize,
    restarts: usize,
}

impl TightEkf {
    /// A filter for `transmitters` and `body`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad configuration, and the errors of
    /// [`Snapshot::new`].
    pub fn new(config: TightEkfConfig, transmitters: &[Transmitter], body: Body) -> Result<Self> {
        config.validate()?;
        // With a known body height and level receivers, the first fixes are
        // planar too (the receivers' height is the body's plus their offset).
        let level_height = body
            .offsets()
            .first()
            .map(|o| o.z)
            .filter(|z0| body.offsets().iter().all(|o| (o.z - z0).abs() < 1e-9));
        let solver = LeastSquares {
            range_sigma: config.range_sigma,
            known_height: config.known_height.zip(level_height).map(|(h, z0)| h + z0),
            ..LeastSquares::default()
        };
        Ok(Self {
            config,
            transmitters: transmitters.to_vec(),
            // A full set of ranges over-determines each receiver (N ≥ 4), so
            // an echo among them shows as a residual well above the noise.
            snapshot: Snapshot::new(solver, transmitters, body.clone())?
                .with_max_residual(3.0 * config.range_sigma),
            body,
            state: None,
            last_emission: f64::NEG_INFINITY,
            rejected: 0,
            accepted: 0,
            manoeuvres: 0,
            consecutive_manoeuvres: 0,
            restarts: 0,
        })
    }

    /// Ranges rejected by the χ² gate so far.
    #[must_use]
    pub fn rejected_ranges(&self) -> usize {
        self.rejected
    }

    /// Ranges fused so far.
    #[must_use]
    pub fn accepted_ranges(&self) -> usize {
        self.accepted
    }

    /// Times the filter lost track (manoeuvres on two full cycles in a row)
    /// and re-initialised from fresh ranges.
    #[must_use]
    pub fn restarts(&self) -> usize {
        self.restarts
    }

    /// Firings treated as manoeuvres so far (see
    /// [`TightEkfConfig::manoeuvre_speed_sigma`]).
    #[must_use]
    pub fn manoeuvres(&self) -> usize {
        self.manoeuvres
    }

    /// The full state `[x, y, z, ψ, α, v, ω]`, its covariance and its time.
    #[must_use]
    pub fn state(&self) -> Option<(SVector<f64, 7>, SMatrix<f64, 7, 7>, f64)> {
        self.state
    }

    fn initialise(&mut self, pose: &Pose, time: f64) {
        let c = &self.config;
        let x = State::from_column_slice(&[
            pose.position.x,
            pose.position.y,
            c.known_height.unwrap_or(pose.position.z),
            pose.heading,
            1.0,
            0.0,
            0.0,
        ]);
        let yaw_rate_var = match c.motion {
            MotionModel::Straight => 0.0,
            MotionModel::ConstantTurnRate => 0.3f64.powi(2),
            MotionModel::Holonomic => c.speed_prior_sigma.powi(2),
        };
        // A single cycle's fix: a few centimetres if the robot was moving.
        let p = Covariance::from_diagonal(&State::from_column_slice(&[
            0.03f64.powi(2),
            0.03f64.powi(2),
            if c.known_height.is_some() {
                0.0
            } else {
                0.01f64.powi(2)
            },
            3f64.to_radians().powi(2),
            if c.estimate_alpha {
                c.alpha_prior_sigma.powi(2)
            } else {
                0.0
            },
            c.speed_prior_sigma.powi(2),
            yaw_rate_var,
        ]));
        self.state = Some((x, p, time));
    }

    /// The motion model's mean step by `dt` seconds from a state whose
    /// heading has sine and cosine `(s0, c0)`, the Jacobian of the step (the
    /// identity plus the returned entries), and the sine and cosine of the
    /// new heading. Midpoint-heading integration: exact for straight
    /// motion, O(dt³) for turns.
    #[inline(always)]
    fn step_mean_from(
        x: &State,
        (s0, c0): (f64, f64),
        dt: f64,
        motion: MotionModel,
    ) -> (State, SparseJacobian, (f64, f64)) {
        if motion == MotionModel::Holonomic {
            // Body-frame velocity (forward, lateral) turned into the world.
            let (vf, vl) = (x[SPEED], x[YAW_RATE]);
            let (s, c) = (s0, c0);
            let jacobian = [
                (0, PSI, -(vf * s + vl * c) * dt),
                (0, SPEED, c * dt),
                (0, YAW_RATE, -s * dt),
                (1, PSI, (vf * c - vl * s) * dt),
                (1, SPEED, s * dt),
                (1, YAW_RATE, c * dt),
                (PSI, YAW_RATE, 0.0),
            ];
            let mut next = *x;
            next[0] += (vf * c - vl * s) * dt;
            next[1] += (vf * s + vl * c) * dt;
            return (next, jacobian, (s0, c0));
        }
        let v = x[SPEED];
        // The straight model has no turn, whatever the yaw-rate slot holds.
        let w = if motion == MotionModel::Straight {
            0.0
        } else {
            x[YAW_RATE]
        };
        let (s, c) = rotate((s0, c0), 0.5 * w * dt);
        let psi_from_yaw_rate = if motion == MotionModel::Straight {
            0.0
        } else {
            dt
        };
        let jacobian = [
            (0, PSI, -v * s * dt),
            (0, SPEED, c * dt),
            (0, YAW_RATE, -v * s * dt * psi_from_yaw_rate * 0.5),
            (1, PSI, v * c * dt),
            (1, SPEED, s * dt),
            (1, YAW_RATE, v * c * dt * psi_from_yaw_rate * 0.5),
            (PSI, YAW_RATE, psi_from_yaw_rate),
        ];
        let mut next = *x;
        next[0] += v * c * dt;
        next[1] += v * s * dt;
        next[PSI] = wrap_angle(x[PSI] + w * dt);
        (next, jacobian, rotate((s0, c0), w * dt))
    }

    /// Propagates state and covariance by `dt` seconds; returns the sine and
    /// cosine of the new heading.
    fn predict(x: &mut State, p: &mut Covariance, dt: f64, config: &TightEkfConfig) -> (f64, f64) {
        let (next, jacobian, sin_cos) =
            Self::step_mean_from(x, x[PSI].sin_cos(), dt, config.motion);
        *x = next;
        let yaw_noise = match config.motion {
            MotionModel::Straight => 0.0,
            MotionModel::ConstantTurnRate => config.yaw_acceleration_noise.powi(2) * dt,
            // The slot holds the lateral velocity: an acceleration.
            MotionModel::Holonomic => config.acceleration_noise.powi(2) * dt,
        };
        let q = [
            config.position_noise.powi(2) * dt,
            config.position_noise.powi(2) * dt,
            if config.known_height.is_some() {
                0.0
            } else {
                config.vertical_noise.powi(2) * dt
            },
            config.heading_noise.powi(2) * dt,
            if config.estimate_alpha {
                config.alpha_noise.powi(2) * dt
            } else {
                0.0
            },
            config.acceleration_noise.powi(2) * dt,
            yaw_noise,
        ];
        propagate_ctrv(p, &jacobian);
        for (k, qk) in q.iter().enumerate() {
            p[(k, k)] += qk;
        }
        sin_cos
    }

    fn fuse(&mut self, event: &MeasurementEvent) -> Result<()> {
        let Some(state) = self.state.as_mut() else {
            return Ok(());
        };
        // The state before this firing: restored on any failure, and the
        // starting point again if the firing turns out to be a manoeuvre.
        let saved = *state;
        // Arrivals in order of reception time t_emit + d/c.
        let mut arrivals = [(0.0, 0usize, 0.0, 0.0); MAX_RECEIVERS];
        let mut n = 0;
        for (j, range) in event.ranges().iter().enumerate() {
            if let Some(d) =
                range.filter(|d| d.is_finite() && *d > 0.0 && *d <= self.config.max_range)
            {
                let variance = event.range_sigma(j, self.config.range_sigma).powi(2);
                arrivals[n] = (
                    event.emitted_at + d / self.config.speed_of_sound,
                    j,
                    d,
                    variance,
                );
                n += 1;
            }
        }
        let arrivals = &mut arrivals[..n];
        arrivals.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let model = Model {
            config: &self.config,
            transmitters: &self.transmitters,
            body: &self.body,
        };
        let mut outcome = model.fuse_arrivals(event.transmitter, arrivals, state);
        let manoeuvre = matches!(outcome, Ok((_, rejected)) if rejected >= 3.min(n).max(2));
        if manoeuvre {
            // Coherent misfit across receivers: the robot changed its motion.
            *state = saved;
            let v = self.config.manoeuvre_speed_sigma;
            let p = &mut state.1;
            p[(SPEED, SPEED)] += v * v;
            if self.config.motion == MotionModel::Holonomic {
                p[(YAW_RATE, YAW_RATE)] += v * v;
            }
            // The unmodelled motion acted since the last fused arrival (at
            // least 50 ms, a firing interval).
            let spread = v * (arrivals[0].0 - saved.2).max(0.05);
            for k in 0..2 {
                p[(k, k)] += spread * spread;
            }
            p[(PSI, PSI)] += (5f64.to_radians()).powi(2);
            outcome = model.fuse_arrivals(event.transmitter, arrivals, state);
        }
        let checked = outcome.and_then(|counts| check_health(&state.0, &state.1).map(|()| counts));
        let (accepted, rejected) = match checked {
            Ok(counts) => counts,
            Err(e) => {
                *state = saved;
                return Err(e);
            }
        };
        self.accepted += accepted;
        self.rejected += rejected;
        if manoeuvre {
            self.manoeuvres += 1;
            self.consecutive_manoeuvres += 1;
        } else {
            self.consecutive_manoeuvres = 0;
        }
        if self.consecutive_manoeuvres > 2 * self.transmitters.len() {
            // Lost: no motion change explains two cycles of misfits. Start
            // again from the next clean cycle rather than coast on a wrong state.
            self.state = None;
            self.consecutive_manoeuvres = 0;
            self.restarts += 1;
        }
        Ok(())
    }
}

/// What the measurement model needs besides the state.
struct Model<'a> {
    config: &'a TightEkfConfig,
    transmitters: &'a [Transmitter],
    body: &'a Body,
}

impl Model<'_> {
    /// The range row for an arrival `delta` seconds after the state's time:
    /// the range predicted from the state moved by the motion model to the
    /// reception instant, and its row chained through that motion,
    /// `H·∂f/∂x` (usat-math §7.3's motion error, modelled).
    #[inline]
    fn arrival_row(
        &self,
        x: &State,
        sin_cos: (f64, f64),
        delta: f64,
        transmitter: usize,
        receiver: usize,
    ) -> (State, f64) {
        if self.config.motion == MotionModel::Holonomic {
            // Body-frame velocity turned into the world; heading unchanged.
            let (vf, vl) = (x[SPEED], x[YAW_RATE]);
            let (s, c) = sin_cos;
            let mut moved = *x;
            moved[0] += (vf * c - vl * s) * delta;
            moved[1] += (vf * s + vl * c) * delta;
            let (mut row, expected) = self.range_row(&moved, sin_cos, transmitter, receiver);
            let (r0, r1) = (row[0], row[1]);
            row[PSI] += delta * (r1 * (vf * c - vl * s) - r0 * (vf * s + vl * c));
            row[SPEED] += delta * (r0 * c + r1 * s);
            row[YAW_RATE] += delta * (r1 * c - r0 * s);
            return (row, expected);
        }
        // The state moved by the motion model to the reception instant: only
        // x, y and ψ change (midpoint heading, as in `step_mean_from`).
        let (v, w) = (x[SPEED], x[YAW_RATE]);
        let turns = self.config.motion == MotionModel::ConstantTurnRate;
        let w = if turns { w } else { 0.0 };
        let (sm, cm) = rotate(sin_cos, 0.5 * w * delta);
        let mut moved = *x;
        moved[0] += v * cm * delta;
        moved[1] += v * sm * delta;
        moved[PSI] += w * delta;
        let (mut row, expected) =
            self.range_row(&moved, rotate(sin_cos, w * delta), transmitter, receiver);
        // Chain rule through the motion Jacobian (identity plus the entries
        // of `step_mean_from`).
        let (r0, r1, r_psi) = (row[0], row[1], row[PSI]);
        row[PSI] += v * delta * (r1 * cm - r0 * sm);
        row[SPEED] += delta * (r0 * cm + r1 * sm);
        if turns {
            row[YAW_RATE] += 0.5 * v * delta * delta * (r1 * cm - r0 * sm) + r_psi * delta;
        }
        (row, expected)
    }

    /// Predicted range `α·|R_j − T_i|` and its row of H.
    #[inline(always)]
    fn range_row(
        &self,
        x: &State,
        sin_cos: (f64, f64),
        transmitter: usize,
        receiver: usize,
    ) -> (State, f64) {
        let offset = &self.body.offsets()[receiver];
        let (s, c) = sin_cos;
        // Receiver j at the state's pose (eq. 13) and its lever arm ∂R/∂ψ.
        let (lever_x, lever_y) = (c * offset.x - s * offset.y, s * offset.x + c * offset.y);
        let t = &self.transmitters[transmitter].position;
        let line = nalgebra::Vector3::new(
            x[0] + lever_x - t.x,
            x[1] + lever_y - t.y,
            x[2] + offset.z - t.z,
        );
        let d = line.norm();
        let alpha = x[ALPHA];
        let scale = alpha / d;
        let row = State::from_column_slice(&[
            scale * line.x,
            scale * line.y,
            scale * line.z,
            scale * (line.y * lever_x - line.x * lever_y),
            d,
            0.0,
            0.0,
        ]);
        (row, alpha * d)
    }

    /// Fuses one firing's arrivals in order; returns (accepted, rejected).
    fn fuse_arrivals(
        &self,
        transmitter: usize,
        arrivals: &[(f64, usize, f64, f64)],
        state: &mut (State, Covariance, f64),
    ) -> Result<(usize, usize)> {
        let (x, p, time) = (&mut state.0, &mut state.1, &mut state.2);
        let (mut accepted, mut rejected) = (0, 0);
        // Covariance and state move to the first arrival. Each later arrival
        // (at most a few milliseconds after) is fused through the motion
        // model: its range is predicted at its own reception time from
        // f(x, δ), and its row is chained through f's Jacobian, H·(I + E).
        // An arrival earlier than the filter's time (only possible when
        // flights overlap the next firing) is fused at the filter's time.
        let first = arrivals.first().map_or(*time, |a| a.0);
        // sin ψ, cos ψ, carried through the updates by small rotations.
        let mut sin_cos = if first > *time {
            let sin_cos = TightEkf::predict(x, p, first - *time, self.config);
            *time = first;
            sin_cos
        } else {
            x[PSI].sin_cos()
        };
        for &(received, j, d, variance) in arrivals {
            let delta = (received - *time).max(0.0);
            let (row, expected) = self.arrival_row(x, sin_cos, delta, transmitter, j);
            let heading_before = x[PSI];
            let measurement = ScalarMeasurement {
                row,
                innovation: d - expected,
                variance,
                unit: None,
            };
            match scalar_update(
                x,
                p,
                &measurement,
                self.config.gate,
                self.config.covariance_update,
            )? {
                ScalarOutcome::Accepted(_) => accepted += 1,
                ScalarOutcome::Rejected(_) => rejected += 1,
            }
            sin_cos = rotate(sin_cos, x[PSI] - heading_before);
            x[PSI] = wrap_angle(x[PSI]);
        }
        Ok((accepted, rejected))
    }
}

impl Estimator for TightEkf {
    fn update(
        &mut self,
        event: &MeasurementEvent,
        _reading: Option<&PoseReading>,
    ) -> Result<Option<PoseEstimate>> {
        check_event(
            event,
            self.last_emission,
            self.transmitters.len(),
            self.body.receiver_count(),
        )?;
        self.last_emission = event.emitted_at;
        if self.state.is_none() {
            if let Some(fix) = self.snapshot.update(event, None)? {
                self.initialise(&fix.pose, fix.time);
            }
            return Ok(self.estimate());
        }
        self.fuse(event)?;
        Ok(self.estimate())
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        self.state.as_ref().map(|(x, p, time)| PoseEstimate {
            time: *time,
            pose: Pose {
                position: Point3::new(x[0], x[1], x[2]),
                heading: x[PSI],
            },
            covariance: Some(Matrix4::from_fn(|i, j| p[(i, j)])),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn filter(motion: MotionModel) -> TightEkf {
        let config = TightEkfConfig {
            motion,
            ..TightEkfConfig::default()
        };
        TightEkf::new(
            config,
            &crate::geometry::paper_layout_sloped(),
            Body::paper(),
        )
        .unwrap()
    }

    #[test]
    fn range_rows_match_finite_differences() {
        let f = filter(MotionModel::ConstantTurnRate);
        let model = Model {
            config: &f.config,
            transmitters: &f.transmitters,
            body: &f.body,
        };
        let range = |x: &State, i, j| model.range_row(x, x[PSI].sin_cos(), i, j);
        let x = State::from_column_slice(&[1.3, 2.2, 0.1, -2.4, 1.003, 0.7, 0.2]);
        for (i, j) in [(0, 0), (1, 1), (2, 2), (3, 3), (2, 0)] {
            let (row, _) = range(&x, i, j);
            for k in 0..7 {
                let step = 1e-6;
                let (mut up, mut down) = (x, x);
                up[k] += step;
                down[k] -= step;
                let numeric = (range(&up, i, j).1 - range(&down, i, j).1) / (2.0 * step);
                assert_relative_eq!(row[k], numeric, epsilon = 1e-8);
            }
        }
    }

    /// The process Jacobian (read off the propagated covariance) against
    /// central differences of the mean step.
    fn assert_process_jacobian(config: &TightEkfConfig, x0: State) {
        let dt = 0.04;
        let f = |mut x: State| {
            let mut p = Covariance::identity();
            TightEkf::predict(&mut x, &mut p, dt, config);
            x
        };
        let mut numeric = Covariance::zeros();
        for k in 0..7 {
            let step = 1e-6;
            let (mut up, mut down) = (x0, x0);
            up[k] += step;
            down[k] -= step;
            numeric.set_column(k, &((f(up) - f(down)) / (2.0 * step)));
        }
        let (mut x, mut p_zero, mut p_one) = (x0, Covariance::zeros(), Covariance::identity());
        TightEkf::predict(&mut x, &mut p_zero, dt, config);
        let mut x = x0;
        TightEkf::predict(&mut x, &mut p_one, dt, config);
        // With P = I the propagated covariance is A Aᵀ + Q; with P = 0 it is Q.
        assert_relative_eq!(
            p_one - p_zero,
            numeric * numeric.transpose(),
            epsilon = 1e-9
        );
    }

    #[test]
    fn process_jacobians_match_finite_differences() {
        let x0 = State::from_column_slice(&[1.0, 2.0, 0.0, 0.7, 1.0, 0.8, 0.5]);
        assert_process_jacobian(&TightEkfConfig::default(), x0);
        let holonomic = TightEkfConfig {
            motion: MotionModel::Holonomic,
            ..TightEkfConfig::default()
        };
        assert_process_jacobian(
            &holonomic,
            State::from_column_slice(&[1.0, 2.0, 0.0, 0.7, 1.0, 0.8, -0.3]),
        );
        let straight = TightEkfConfig {
            motion: MotionModel::Straight,
            ..TightEkfConfig::default()
        };
        assert_process_jacobian(
            &straight,
            State::from_column_slice(&[1.0, 2.0, 0.0, 0.7, 1.0, 0.8, 0.0]),
        );
    }

    #[test]
    fn known_temperature_tightens_the_alpha_prior() {
        let c = TightEkfConfig::default()
            .with_known_temperature(25.0, 0.5)
            .unwrap();
        assert_relative_eq!(c.speed_of_sound, crate::speed_of_sound(25.0).unwrap());
        assert!(c.alpha_prior_sigma < 0.001);
        assert!(
            TightEkfConfig::default()
                .with_known_temperature(25.0, f64::NAN)
                .is_err()
        );
    }
}
