//! A bound on the heading of a body with a gyro whose ranges' error wanders
//! (docs/maths.md §10.6b): what an estimator told the body's speed could
//! know of its heading and position, firing by firing.
//!
//! The estimator is told the truth but for the pose: the body's speed at
//! every instant (so its way between firings, but for the direction), and
//! the gyro's model. It must find where the body started, which way it
//! faces, the gyro's bias, the sideslip between its heading and its course
//! (constant, of known spread), and every transmitter–receiver pair's
//! wandering range error (a Gauss–Markov process, as the simulator draws
//! it). Told that much, the ranges and the gyro are linear in those
//! unknowns about the true path, so a Kalman filter on them, linearised
//! there, is the best causal estimator: its variances after each firing
//! are the bound. A real estimator, which must also find the speed and
//! does not know the path, does no better.
//!
//! Not told the speed ([`GyroBound::speed`]), the same filter with the
//! speed a random walk is no longer a bound on every estimator but on
//! those whose speed model is that walk, such as the tight filter's: what
//! it could reach were it linearised at the truth.

use nalgebra::{DMatrix, DVector, Point3, Vector2, Vector3};

use super::{Along, AxisErrors, BoundPoint, PoseBound};
use crate::error::{Error, Result};
use crate::geometry::Pose;
use crate::settings::{
    MAX_ANGLE, MAX_NOISE_DENSITY, MAX_RATE, MIN_SPREAD, Settings, between, spread,
};
use crate::sim::{RangeNoise, Scenario, SimulatedGyro};

/// The unknowns before the pairs' wandering errors: the horizontal position,
/// the heading, the gyro's bias, the sideslip and the speed (known, of no
/// spread, unless [`GyroBound::speed`] says otherwise).
const X: usize = 0;
const Y: usize = 1;
const HEADING: usize = 2;
const BIAS: usize = 3;
const SIDESLIP: usize = 4;
const SPEED: usize = 5;
const PAIRS_FROM: usize = 6;

/// The position's spread before any range, metres: unknown.
const POSITION_PRIOR_SIGMA: f64 = 100.0;

/// What the bound assumes beside the scenario: how well the heading, the
/// gyro's bias and the sideslip are known before any range. The gyro (its
/// noise and its bias's drift), the ranges' white noise and their
/// wandering error are the scenario's; the height and `α` are known.
///
/// ```
/// use usat::setup::Setup;
/// use usat::bound::GyroBound;
/// use usat::sim::SimulatedGyro;
///
/// let setup = Setup::from_toml(include_str!("../../data/rooms/trolley_uwb.toml"))?;
/// let mut trolley = setup.scenario()?.expect("a [simulation] section");
/// trolley.end_time = 5.0;
/// trolley.sensors.gyro = Some(SimulatedGyro::default());
/// let bound = GyroBound::default().along(&trolley, 1)?;
/// let last = bound.points().last().unwrap().bound.heading.unwrap();
/// // Five seconds in, even told its speed it knows its heading to a
/// // degree or more: the ranges' error wanders by 60 mm.
/// assert!(last > 1f64.to_radians() && last < 5f64.to_radians());
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct GyroBound {
    /// The heading's spread before any range, radians (π: unknown).
    pub heading_prior_sigma: f64,
    /// The gyro bias's spread before any reading, rad/s.
    pub bias_prior_sigma: f64,
    /// The spread of the constant angle between the body's course and its
    /// heading before any range, radians; `None` when it is known (a body
    /// that moves along its heading, or one told its sideslip).
    pub sideslip_prior_sigma: Option<f64>,
    /// `None` (the bound): the speed is told. Otherwise the speed is
    /// unknown, a random walk, and what results bounds only the estimators
    /// whose speed model is that walk.
    pub speed: Option<UnknownSpeed>,
}

/// A speed not told: a random walk along the course from a prior spread,
/// as the tight filter models it.
///
/// ```
/// use usat::bound::UnknownSpeed;
/// use usat::TightEkfConfig;
///
/// // The tight filter's own speed model.
/// let config = TightEkfConfig::default();
/// let speed = UnknownSpeed {
///     prior_sigma: config.speed_prior_sigma,
///     acceleration_noise: config.acceleration_noise,
/// };
/// # use usat::Settings;
/// assert!(speed.validate().is_ok());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct UnknownSpeed {
    /// The speed's spread before any range, m/s.
    pub prior_sigma: f64,
    /// The walk's density, m/s²/√Hz; 0 for a constant unknown speed.
    pub acceleration_noise: f64,
}

impl Settings for UnknownSpeed {
    fn validate(&self) -> Result<()> {
        spread("speed.prior_sigma", self.prior_sigma, MAX_RATE)?;
        between(
            "speed.acceleration_noise",
            self.acceleration_noise,
            (0.0, MAX_NOISE_DENSITY),
        )
    }
}

impl Default for GyroBound {
    /// The heading unknown, the bias within 0.5 °/s and the sideslip within
    /// 20°: what the tight filter assumes by default, with the default
    /// [`GyroSettings`](crate::track::GyroSettings) and the sideslip model.
    fn default() -> Self {
        Self {
            heading_prior_sigma: MAX_ANGLE,
            bias_prior_sigma: 0.5f64.to_radians(),
            sideslip_prior_sigma: Some(0.35),
            speed: None,
        }
    }
}

impl Settings for GyroBound {
    fn validate(&self) -> Result<()> {
        spread("heading_prior_sigma", self.heading_prior_sigma, MAX_ANGLE)?;
        spread("bias_prior_sigma", self.bias_prior_sigma, MAX_RATE)?;
        self.sideslip_prior_sigma.map_or(Ok(()), |sigma| {
            spread("sideslip_prior_sigma", sigma, MAX_ANGLE)
        })?;
        self.speed.as_ref().map_or(Ok(()), Settings::validate)
    }
}

impl GyroBound {
    /// [`along`](Self::along) with the scenario's gyro made exact: no
    /// noise, no drift, its bias known. What is left of the heading's
    /// bound is the ranges' (the start, the sideslip, the wander), which no
    /// estimator beats whatever it assumes of the turn rate: one sure the
    /// rate changes smoothly could average part of a real gyro's noise
    /// away, and beat [`along`](Self::along).
    ///
    /// ```
    /// use usat::bound::GyroBound;
    /// use usat::sim::{Scenario, SimulatedGyro};
    ///
    /// let mut scenario = Scenario::paper(0.5);
    /// scenario.end_time = 1.0;
    /// scenario.sensors.gyro = Some(SimulatedGyro::default());
    /// let settings = GyroBound::default();
    /// let real = settings.along(&scenario, 1)?;
    /// let exact = settings.along_with_exact_gyro(&scenario, 1)?;
    /// let end = |b: &usat::bound::Along| b.points().last().unwrap().bound.heading.unwrap();
    /// assert!(end(&exact) < end(&real));
    /// # Ok::<(), usat::Error>(())
    /// ```
    ///
    /// # Errors
    /// As [`along`](Self::along).
    pub fn along_with_exact_gyro(&self, scenario: &Scenario, seed: u64) -> Result<Along> {
        let Some(gyro) = scenario.sensors.gyro else {
            return self.along(scenario, seed);
        };
        let mut exact = scenario.clone();
        exact.sensors.gyro = Some(SimulatedGyro {
            noise_density: MIN_SPREAD,
            bias_drift: 0.0,
            ..gyro
        });
        let known_bias = Self {
            bias_prior_sigma: MIN_SPREAD,
            ..*self
        };
        known_bias.along(&exact, seed)
    }

    /// The bound along run `seed` of `scenario`, which must simulate a
    /// gyro: its true poses at each firing and the ranges the simulation
    /// delivers (a missed one adds nothing), each with the scenario's
    /// white range noise and its pair's wandering error.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad setting or a scenario without a
    /// gyro (`sensors.gyro`); the simulation's errors.
    pub fn along(&self, scenario: &Scenario, seed: u64) -> Result<Along> {
        self.validate()?;
        let Some(gyro) = scenario.sensors.gyro else {
            return Err(Error::InvalidSetting {
                name: "sensors.gyro",
                value: f64::NAN,
            });
        };
        let noise = &scenario.noise;
        let receivers = scenario.body.receiver_count();
        let wandering = noise.correlated_sigma > 0.0;
        let pairs = if wandering {
            scenario.transmitters.len() * receivers
        } else {
            0
        };
        let n = PAIRS_FROM + pairs;
        let mut p = DMatrix::<f64>::zeros(n, n);
        p[(X, X)] = POSITION_PRIOR_SIGMA.powi(2);
        p[(Y, Y)] = POSITION_PRIOR_SIGMA.powi(2);
        p[(HEADING, HEADING)] = self.heading_prior_sigma.powi(2);
        p[(BIAS, BIAS)] = self.bias_prior_sigma.powi(2);
        p[(SIDESLIP, SIDESLIP)] = self.sideslip_prior_sigma.map_or(0.0, |s| s * s);
        p[(SPEED, SPEED)] = self.speed.map_or(0.0, |s| s.prior_sigma.powi(2));
        let speed_noise = self.speed.map_or(0.0, |s| s.acceleration_noise);
        for k in PAIRS_FROM..n {
            p[(k, k)] = noise.correlated_sigma.powi(2);
        }
        let variance = noise.range_sigma.powi(2);
        let mut b = DVector::<f64>::zeros(n);
        let mut last = None;
        let mut points = Vec::new();
        for firing in scenario.simulate(seed)? {
            let time = firing.event.emitted_at();
            let pose = firing.truth.pose;
            if let Some((before, from)) = last.replace((time, pose.position)) {
                let dt = time - before;
                if dt > 0.0 {
                    let step = Step::between(from, &pose, dt);
                    predict(&mut p, &step, speed_noise, &gyro, noise, pairs);
                }
            }
            let transmitter = firing.event.transmitter();
            let at = scenario.transmitters[transmitter].position;
            let offsets = scenario.body.offsets();
            for (j, (offset, range)) in offsets.iter().zip(firing.event.ranges()).enumerate() {
                if range.is_none() {
                    continue;
                }
                let receiver = pose.transform(offset);
                let d = receiver - at;
                let distance = d.norm();
                if distance == 0.0 {
                    continue;
                }
                let u = d / distance;
                // Turning the body moves the receiver at right angles to its
                // lever; the wandering error adds to the range.
                let lever = receiver - pose.position;
                let pair = (PAIRS_FROM + transmitter * receivers + j, 1.0);
                let row = [
                    (X, u.x),
                    (Y, u.y),
                    (HEADING, u.x * -lever.y + u.y * lever.x),
                    pair,
                ];
                let row = &row[..if wandering { 4 } else { 3 }];
                b.fill(0.0);
                for &(k, h) in row {
                    b.axpy(h, &p.column(k), 1.0);
                }
                let s = row.iter().map(|&(k, h)| h * b[k]).sum::<f64>() + variance;
                // A perfect range of what is already known exactly adds
                // nothing (and would divide by zero).
                if s > 0.0 && s.is_finite() {
                    p.ger(-1.0 / s, &b, &b, 1.0);
                }
            }
            let (x, y) = (p[(X, X)].max(0.0), p[(Y, Y)].max(0.0));
            points.push(BoundPoint {
                time,
                bound: PoseBound {
                    position: AxisErrors::from_variances(Vector3::new(x, y, 0.0)),
                    heading: Some(p[(HEADING, HEADING)].max(0.0).sqrt()),
                    alpha: None,
                },
            });
        }
        Ok(Along::new(points))
    }
}

/// One step of the true path: `dt` seconds in which the body went `way`,
/// and how far along its course a unit of speed error takes it, `along`.
struct Step {
    way: Vector3<f64>,
    along: Vector2<f64>,
    dt: f64,
}

impl Step {
    /// From `from` to `pose` in `dt`: along the way, or along the heading
    /// for a body that stands.
    fn between(from: Point3<f64>, pose: &Pose, dt: f64) -> Self {
        let way = pose.position - from;
        let length = way.xy().norm();
        let course = if length > 0.0 {
            way.xy() / length
        } else {
            let (sin, cos) = pose.heading.sin_cos();
            Vector2::new(cos, sin)
        };
        Self {
            way,
            along: course * dt,
            dt,
        }
    }
}

/// `P ← F P Fᵀ + Q` over `step`. The way turns with the heading and the
/// sideslip (its direction is the course, their sum) and stretches with
/// the speed, the heading integrates the gyro's reading less the bias, the
/// speed walks at `speed_noise` and each wandering error decays.
fn predict(
    p: &mut DMatrix<f64>,
    step: &Step,
    speed_noise: f64,
    gyro: &SimulatedGyro,
    noise: &RangeNoise,
    pairs: usize,
) {
    // F P Fᵀ = F (F P)ᵀ for a symmetric P: the motion's part of F applied
    // to the rows, twice, with a transpose between (in place).
    step_rows(p, step);
    p.transpose_mut();
    step_rows(p, step);
    let dt = step.dt;
    let keep = (-dt / noise.correlation_time).exp();
    let n = p.nrows();
    let mut rows = p.view_mut((PAIRS_FROM, 0), (pairs, n));
    rows *= keep;
    let mut columns = p.view_mut((0, PAIRS_FROM), (n, pairs));
    columns *= keep;
    p[(HEADING, HEADING)] += gyro.noise_density.powi(2) * dt;
    p[(BIAS, BIAS)] += gyro.bias_drift.powi(2) * dt;
    p[(SPEED, SPEED)] += speed_noise.powi(2) * dt;
    let kick = noise.correlated_sigma.powi(2) * (1.0 - keep * keep);
    for k in PAIRS_FROM..n {
        p[(k, k)] += kick;
    }
}

/// `P ← (I + E) P` for the motion's sparse `E`: the position's rows take
/// the heading's and the sideslip's, turned by the way, and the speed's
/// along it, and the heading's the bias's, each from the rows as they were.
fn step_rows(p: &mut DMatrix<f64>, step: &Step) {
    let (way, along) = (step.way, step.along);
    for c in 0..p.ncols() {
        let (course, bias) = (p[(HEADING, c)] + p[(SIDESLIP, c)], p[(BIAS, c)]);
        let speed = p[(SPEED, c)];
        p[(X, c)] -= way.y * course - along.x * speed;
        p[(Y, c)] += way.x * course + along.y * speed;
        p[(HEADING, c)] -= step.dt * bias;
    }
}

#[cfg(test)]
#[path = "gyro_tests.rs"]
mod tests;
