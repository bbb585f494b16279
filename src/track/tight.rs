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
/// whose entries sit in rows x, y, ψ and columns ψ, v, ω.
///
/// Only rows and columns x, y, ψ change. With `M = A P`, whose rows x, y, ψ
/// are the rows of P combined by E, entry `(i, j)` of `M Aᵀ` is row j of M
/// at i when only j is in {x, y, ψ} (P is symmetric), and `M_i · A_j` when
/// both are. Each entry is computed once and written to both triangles, so
/// P stays exactly symmetric with no separate pass; about 130 flops instead
/// of two dense 7×7 products' 700.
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
    let (c_psi, c_v, c_w) = (columns[PSI], columns[SPEED], columns[YAW_RATE]);
    // Rows x, y, ψ of M = A P (columns of the symmetric P serve as rows).
    let mut m = [columns[0], columns[1], c_psi];
    for i in 0..7 {
        m[0][i] += e[0] * c_psi[i] + e[1] * c_v[i] + e[2] * c_w[i];
        m[1][i] += e[3] * c_psi[i] + e[4] * c_v[i] + e[5] * c_w[i];
        m[2][i] += e[6] * c_w[i];
    }
    // Rows of E for x, y, ψ over columns ψ, v, ω.
    let e_rows = [[e[0], e[1], e[2]], [e[3], e[4], e[5]], [0.0, 0.0, e[6]]];
    const CHANGED: [usize; 3] = [0, 1, PSI];
    for (a, &i) in CHANGED.iter().enumerate() {
        // Both in {x, y, ψ}: the lower triangle, mirrored.
        for (b, &j) in CHANGED.iter().enumerate().take(a + 1) {
            let row = &m[a];
            let value = row[j]
                + e_rows[b][0] * row[PSI]
                + e_rows[b][1] * row[SPEED]
                + e_rows[b][2] * row[YAW_RATE];
            columns[j][i] = value;
            columns[i][j] = value;
        }
        // One index outside: row i of M, unchanged by Aᵀ there.
        for k in [2, ALPHA, SPEED, YAW_RATE] {
            columns[k][i] = m[a][k];
            columns[i][k] = m[a][k];
        }
    }
}

/// `(sin θ, cos θ)` for the small turns within a firing interval: Taylor
/// series below 0.1 rad (error below 3e-19, no library call), the library
/// functions above.
#[inline(always)]
fn small_turn(theta: f64) -> (f64, f64) {
    let t2 = theta * theta;
    if theta.abs() < 1e-3 {
        // Error below θ⁵/120 < 1e-17.
        (
            theta * (1.0 - t2 * (1.0 / 6.0)),
            1.0 - t2 * (0.5 - t2 * (1.0 / 24.0)),
        )
    } else if theta.abs() < 0.1 {
        // Taylor to θ⁹ and θ¹⁰: error below θ¹¹/11! < 3e-19. Horner form
        // with the reciprocals of the factorial ratios (multiplications, not
        // divisions, which would dominate the filter's step).
        let sin = theta
            * (1.0
                - t2 * (1.0 / 6.0)
                    * (1.0
                        - t2 * (1.0 / 20.0)
                            * (1.0 - t2 * (1.0 / 42.0) * (1.0 - t2 * (1.0 / 72.0)))));
        let cos = 1.0
            - t2 * 0.5
                * (1.0
                    - t2 * (1.0 / 12.0)
                        * (1.0
                            - t2 * (1.0 / 30.0)
                                * (1.0 - t2 * (1.0 / 56.0) * (1.0 - t2 * (1.0 / 90.0)))));
        (sin, cos)
    } else {
        theta.sin_cos()
    }
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ` and of `θ`.
#[inline(always)]
fn turn_by((s, c): (f64, f64), (st, ct): (f64, f64)) -> (f64, f64) {
    (s * ct + c * st, c * ct - s * st)
}

/// `(sin, cos)` of `ψ + θ` from those of `ψ`.
#[inline(always)]
fn rotate(sin_cos: (f64, f64), theta: f64) -> (f64, f64) {
    turn_by(sin_cos, small_turn(theta))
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
    state: Option<Track>,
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
        self.state.map(|t| (t.x, t.p, t.time))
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
        self.state = Some(Track::new(x, p, time));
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
        // Midpoint heading, then the same half turn again to the end.
        let half = small_turn(0.5 * w * dt);
        let (s, c) = turn_by((s0, c0), half);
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
        (next, jacobian, turn_by((s, c), half))
    }

    /// Propagates the track by `dt` seconds.
    fn predict(track: &mut Track, dt: f64, config: &TightEkfConfig) {
        let (next, jacobian, sin_cos) =
            Self::step_mean_from(&track.x, track.sin_cos, dt, config.motion);
        track.x = next;
        track.sin_cos = sin_cos;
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
        propagate_ctrv(&mut track.p, &jacobian);
        for (k, qk) in q.iter().enumerate() {
            track.p[(k, k)] += qk;
        }
    }

    fn fuse(&mut self, event: &MeasurementEvent) -> Result<()> {
        let Some(track) = self.state.as_mut() else {
            return Ok(());
        };
        // The state before this firing: restored on any failure, and the
        // starting point again if the firing turns out to be a manoeuvre.
        let saved = *track;
        // Arrivals in order of reception time t_emit + d/c, sorted by
        // insertion as they are read (a handful, usually in order already).
        let mut arrivals = [(0.0, 0usize, 0.0, 0.0); MAX_RECEIVERS];
        let mut n = 0;
        let flight_per_metre = 1.0 / self.config.speed_of_sound;
        for (j, range) in event.ranges().iter().enumerate() {
            if let Some(d) =
                range.filter(|d| d.is_finite() && *d > 0.0 && *d <= self.config.max_range)
            {
                let variance = event.range_sigma(j, self.config.range_sigma).powi(2);
                let arrival = (event.emitted_at + d * flight_per_metre, j, d, variance);
                let mut slot = n;
                while slot > 0 && arrivals[slot - 1].0 > arrival.0 {
                    arrivals[slot] = arrivals[slot - 1];
                    slot -= 1;
                }
                arrivals[slot] = arrival;
                n += 1;
            }
        }
        let arrivals = &arrivals[..n];
        let model = Model {
            config: &self.config,
            transmitters: &self.transmitters,
            body: &self.body,
        };
        let mut outcome = model.fuse_arrivals(event.transmitter, arrivals, track);
        let manoeuvre = matches!(outcome, Ok((_, rejected)) if rejected >= 3.min(n).max(2));
        if manoeuvre {
            // Coherent misfit across receivers: the robot changed its motion.
            *track = saved;
            let v = self.config.manoeuvre_speed_sigma;
            let p = &mut track.p;
            p[(SPEED, SPEED)] += v * v;
            if self.config.motion == MotionModel::Holonomic {
                p[(YAW_RATE, YAW_RATE)] += v * v;
            }
            // The unmodelled motion acted since the last fused arrival (at
            // least 50 ms, a firing interval).
            let spread = v * (arrivals[0].0 - saved.time).max(0.05);
            for k in 0..2 {
                p[(k, k)] += spread * spread;
            }
            p[(PSI, PSI)] += (5f64.to_radians()).powi(2);
            outcome = model.fuse_arrivals(event.transmitter, arrivals, track);
        }
        let checked = outcome.and_then(|counts| check_health(&track.x, &track.p).map(|()| counts));
        let (accepted, rejected) = match checked {
            Ok(counts) => counts,
            Err(e) => {
                *track = saved;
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
        let half = small_turn(0.5 * w * delta);
        let (sm, cm) = turn_by(sin_cos, half);
        let mut moved = *x;
        moved[0] += v * cm * delta;
        moved[1] += v * sm * delta;
        moved[PSI] += w * delta;
        let (mut row, expected) =
            self.range_row(&moved, turn_by((sm, cm), half), transmitter, receiver);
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
        track: &mut Track,
    ) -> Result<(usize, usize)> {
        // Covariance and state move to the first arrival. Each later arrival
        // (at most a few milliseconds after) is fused through the motion
        // model: its range is predicted at its own reception time from
        // f(x, δ), and its row is chained through f's Jacobian, H·(I + E).
        // An arrival earlier than the filter's time (only possible when
        // flights overlap the next firing) is fused at the filter's time.
        let first = arrivals.first().map_or(track.time, |a| a.0);
        if first > track.time {
            TightEkf::predict(track, first - track.time, self.config);
            track.time = first;
        }
        // Every row is linearised at the predicted state, as in a batch EKF
        // update (which these sequential updates then equal exactly), and
        // each range's innovation is carried to the current state through
        // its row: z − h(x̂⁻) − H (x̂ − x̂⁻). The rows do not wait on one
        // another's updates (the processor computes them alongside), which
        // shortens the step's chain of dependent arithmetic; relinearising
        // after each update would change a range by (Δx)²/2d, under a
        // micrometre once the filter has converged.
        let prior = track.x;
        let mut rows = [(State::zeros(), 0.0); MAX_RECEIVERS];
        for (slot, &(received, j, _, _)) in rows.iter_mut().zip(arrivals) {
            let delta = (received - track.time).max(0.0);
            *slot = self.arrival_row(&prior, track.sin_cos, delta, transmitter, j);
        }
        let (mut accepted, mut rejected) = (0, 0);
        for (&(row, expected), &(_, _, d, variance)) in rows.iter().zip(arrivals) {
            let moved = track.x - prior;
            let measurement = ScalarMeasurement {
                row,
                innovation: d - expected - super::dot_arrays(&row.data.0[0], &moved.data.0[0]),
                variance,
                unit: None,
            };
            match scalar_update(
                &mut track.x,
                &mut track.p,
                &measurement,
                self.config.gate,
                self.config.covariance_update,
            )? {
                ScalarOutcome::Accepted(_) => accepted += 1,
                ScalarOutcome::Rejected(_) => rejected += 1,
            }
        }
        // ψ is wrapped once, after the firing, so the differences above never
        // see a jump of 2π.
        track.heading_changed_by(track.x[PSI] - prior[PSI]);
        Ok((accepted, rejected))
    }
}

/// The filter's estimate between firings.
#[derive(Debug, Clone, Copy)]
struct Track {
    x: State,
    p: Covariance,
    time: f64,
    /// `(sin ψ, cos ψ)`, carried through each change of ψ by a small
    /// rotation: a library `sin_cos` costs as much as a range update.
    sin_cos: (f64, f64),
    /// Heading changes since `sin_cos` was last computed from ψ.
    turns: u32,
}

impl Track {
    /// Turns accumulated before `sin_cos` is recomputed from ψ, which bounds
    /// its rounding drift (each turn adds about 1e-16).
    const TURNS_PER_RESYNC: u32 = 256;

    fn new(x: State, p: Covariance, time: f64) -> Self {
        Self {
            x,
            p,
            time,
            sin_cos: x[PSI].sin_cos(),
            turns: 0,
        }
    }

    /// After an update changed ψ by `theta`: wraps ψ into (−π, π] and
    /// turns `sin_cos` with it.
    fn heading_changed_by(&mut self, theta: f64) {
        self.x[PSI] = wrap_angle(self.x[PSI]);
        self.turns += 1;
        if self.turns >= Self::TURNS_PER_RESYNC {
            self.sin_cos = self.x[PSI].sin_cos();
            self.turns = 0;
        } else {
            self.sin_cos = rotate(self.sin_cos, theta);
        }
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
        self.state
            .as_ref()
            .map(|Track { x, p, time, .. }| PoseEstimate {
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
        let f = |x: State| {
            let mut track = Track::new(x, Covariance::identity(), 0.0);
            TightEkf::predict(&mut track, dt, config);
            track.x
        };
        let mut numeric = Covariance::zeros();
        for k in 0..7 {
            let step = 1e-6;
            let (mut up, mut down) = (x0, x0);
            up[k] += step;
            down[k] -= step;
            numeric.set_column(k, &((f(up) - f(down)) / (2.0 * step)));
        }
        let mut zero = Track::new(x0, Covariance::zeros(), 0.0);
        TightEkf::predict(&mut zero, dt, config);
        let mut one = Track::new(x0, Covariance::identity(), 0.0);
        TightEkf::predict(&mut one, dt, config);
        let (p_zero, p_one) = (zero.p, one.p);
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
