//! A tightly coupled range filter: every arrival is a scalar update at its
//! own reception time.

use nalgebra::{Matrix4, Point3, SMatrix, SVector};

use super::motion::{
    ALPHA, BETA, MotionModel, PSI, SPEED, YAW_RATE, chain_row, propagate, rotate, step_mean,
};
use super::{CovarianceUpdate, ScalarMeasurement, ScalarOutcome, check_health, scalar_update};
use crate::error::{Error, Result};
use crate::estimator::{Estimator, PoseEstimate, Snapshot, check_event};
use crate::event::{MeasurementEvent, PoseReading};
use crate::geometry::{Body, MAX_RECEIVERS, Pose, Transmitter, wrap_angle};
use crate::solver::LeastSquares;

type State<const N: usize> = SVector<f64, N>;
type Covariance<const N: usize> = SMatrix<f64, N, N>;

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
    /// Random walk of the sideslip angle β ([`MotionModel::Sideslip`]),
    /// rad/√s. Default 0.01.
    pub sideslip_noise: f64,
    /// Prior standard deviation of β, radians. Default 0.35 (20°).
    pub sideslip_prior_sigma: f64,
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
    /// Range errors that wander: `Some` gives every transmitter–receiver
    /// pair (at most [`MAX_BIASED_PAIRS`]) a bias state that follows this
    /// first-order Gauss–Markov model, so the filter stops mistaking a slow
    /// error for motion or heading. Default `None` (errors white).
    pub pair_bias: Option<PairBiasModel>,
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
            sideslip_noise: 0.01,
            sideslip_prior_sigma: 0.35,
            known_height: None,
            estimate_alpha: true,
            alpha_prior_sigma: 0.005,
            speed_prior_sigma: 0.5,
            gate: Some(10.83),
            manoeuvre_speed_sigma: 0.5,
            max_range: 100.0,
            pair_bias: None,
            covariance_update: CovarianceUpdate::Joseph,
        }
    }
}

impl TightEkfConfig {
    /// The process noise densities of the eight motion states (variance per
    /// second): fixed by the settings, so worked out once, not per step.
    fn process_noise_densities(&self) -> [f64; 8] {
        let yaw = match self.motion {
            MotionModel::Straight => 0.0,
            MotionModel::ConstantTurnRate | MotionModel::Sideslip => self.yaw_acceleration_noise,
            // The slot holds the lateral velocity: an acceleration.
            MotionModel::Holonomic => self.acceleration_noise,
        };
        let held = |noise: f64, estimated: bool| if estimated { noise } else { 0.0 };
        [
            self.position_noise,
            self.position_noise,
            held(self.vertical_noise, self.known_height.is_none()),
            self.heading_noise,
            held(self.alpha_noise, self.estimate_alpha),
            self.acceleration_noise,
            yaw,
            held(self.sideslip_noise, self.motion == MotionModel::Sideslip),
        ]
        .map(|sigma| sigma * sigma)
    }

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
            ("sideslip_noise", self.sideslip_noise),
            ("sideslip_prior_sigma", self.sideslip_prior_sigma),
            ("alpha_prior_sigma", self.alpha_prior_sigma),
            ("speed_prior_sigma", self.speed_prior_sigma),
            ("manoeuvre_speed_sigma", self.manoeuvre_speed_sigma),
            ("max_range", self.max_range),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        if let Some(bias) = self.pair_bias {
            for (name, value) in [
                ("pair_bias.sigma", bias.sigma),
                ("pair_bias.correlation_time", bias.correlation_time),
            ] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(Error::InvalidSetting { name, value });
                }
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

/// The most transmitter–receiver pairs that [`TightEkfConfig::pair_bias`]
/// gives bias states (the state then has 8 + 32 entries).
pub const MAX_BIASED_PAIRS: usize = 32;

/// The state length with pair biases: the eight of the sideslip model, then
/// one bias per pair.
const BIASED: usize = 8 + MAX_BIASED_PAIRS;
/// The length of a [`FullState`]: the largest track's.
pub(crate) const FULL: usize = BIASED;
/// Index of the first pair bias.
const FIRST_BIAS: usize = 8;

/// A range error that wanders: a first-order Gauss–Markov process with
/// standard deviation `sigma` and correlation time `correlation_time`
/// (`b' = −b/τ + w`), one per transmitter–receiver pair.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PairBiasModel {
    /// Standard deviation of the bias, metres.
    pub sigma: f64,
    /// Correlation time, seconds.
    pub correlation_time: f64,
}

/// Tightly coupled EKF on raw ranges. State `[x, y, z, ψ, α, v, ω]`, the
/// sideslip angle β with [`MotionModel::Sideslip`], and a bias per
/// transmitter–receiver pair with [`TightEkfConfig::pair_bias`].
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
    /// [`TightEkfConfig::process_noise_densities`].
    process_noise: [f64; 8],
    transmitters: Vec<Transmitter>,
    body: Body,
    snapshot: Snapshot<LeastSquares>,
    track: Tracks,
    last_emission: f64,
    counts: Counts,
}

/// The track, sized for the motion model and the pair biases; `Lost`
/// before the first fix and after a restart.
#[derive(Debug, Clone)]
enum Tracks {
    Lost,
    Seven(Track<7>),
    Eight(Track<8>),
    Biased(Box<Track<BIASED>>),
}

/// A track's whole state for the smoother, padded to the largest track:
/// entries from `len` on are unused.
#[derive(Debug, Clone)]
pub(crate) struct FullState {
    pub(crate) x: SVector<f64, FULL>,
    pub(crate) p: Box<SMatrix<f64, FULL, FULL>>,
    pub(crate) len: usize,
    pub(crate) time: f64,
}

/// What the filter has done so far.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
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
        let pairs = transmitters.len() * body.receiver_count();
        if config.pair_bias.is_some() && pairs > MAX_BIASED_PAIRS {
            return Err(Error::InvalidSetting {
                name: "pair_bias (more transmitter-receiver pairs than MAX_BIASED_PAIRS)",
                value: pairs as f64,
            });
        }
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
            process_noise: config.process_noise_densities(),
            transmitters: transmitters.to_vec(),
            // A full set of ranges over-determines each receiver (N ≥ 4), so
            // an echo among them shows as a residual well above the noise.
            snapshot: Snapshot::new(solver, transmitters, body.clone())?
                .with_max_residual(3.0 * config.range_sigma),
            body,
            track: Tracks::Lost,
            last_emission: f64::NEG_INFINITY,
            counts: Counts::default(),
        })
    }

    /// Ranges rejected by the χ² gate so far.
    #[must_use]
    pub fn rejected_ranges(&self) -> usize {
        self.counts.rejected
    }

    /// Ranges fused so far.
    #[must_use]
    pub fn accepted_ranges(&self) -> usize {
        self.counts.accepted
    }

    /// Times the filter lost track (manoeuvres on two full cycles in a row)
    /// and re-initialised from fresh ranges.
    #[must_use]
    pub fn restarts(&self) -> usize {
        self.counts.restarts
    }

    /// Firings treated as manoeuvres so far (see
    /// [`TightEkfConfig::manoeuvre_speed_sigma`]).
    #[must_use]
    pub fn manoeuvres(&self) -> usize {
        self.counts.manoeuvres
    }

    /// The full state `[x, y, z, ψ, α, v, ω, β]`, its covariance and its
    /// time. For the models without sideslip β and its row and column are
    /// zero.
    #[must_use]
    pub fn state(&self) -> Option<(SVector<f64, 8>, SMatrix<f64, 8, 8>, f64)> {
        fn padded<const N: usize>(t: &Track<N>) -> (SVector<f64, 8>, SMatrix<f64, 8, 8>, f64) {
            let x = SVector::<f64, 8>::from_fn(|i, _| if i < N { t.x[i] } else { 0.0 });
            let p = SMatrix::<f64, 8, 8>::from_fn(
                |i, j| {
                    if i < N && j < N { t.p[(i, j)] } else { 0.0 }
                },
            );
            (x, p, t.time)
        }
        match &self.track {
            Tracks::Lost => None,
            Tracks::Seven(t) => Some(padded(t)),
            Tracks::Eight(t) => Some(padded(t)),
            Tracks::Biased(t) => Some(padded(t)),
        }
    }

    /// The estimated bias of the range from `transmitter` to `receiver`
    /// (indices), metres, and its standard deviation; `None` without
    /// [`TightEkfConfig::pair_bias`], before the first fix, or for an index
    /// out of range.
    #[must_use]
    pub fn pair_bias(&self, transmitter: usize, receiver: usize) -> Option<(f64, f64)> {
        let receivers = self.body.receiver_count();
        if transmitter >= self.transmitters.len() || receiver >= receivers {
            return None;
        }
        let k = FIRST_BIAS + transmitter * receivers + receiver;
        match &self.track {
            Tracks::Biased(t) => Some((t.x[k], t.p[(k, k)].sqrt())),
            _ => None,
        }
    }

    /// The whole state (motion states, then the pair biases in use), its
    /// covariance and time, padded to the largest track; `None` while lost.
    pub(crate) fn full_state(&self) -> Option<FullState> {
        self.full_state_at(f64::NEG_INFINITY)
    }

    /// [`full_state`](Self::full_state) predicted to `time` by the motion
    /// model, without any measurement (a time before the track's is taken
    /// as the track's).
    pub(crate) fn full_state_at(&self, time: f64) -> Option<FullState> {
        fn full<const N: usize>(
            track: &Track<N>,
            len: usize,
            model: &Model,
            time: f64,
        ) -> FullState {
            let mut track = *track;
            if time > track.time {
                let dt = time - track.time;
                model.predict(&mut track, dt);
                track.time = time;
            }
            let mut state = FullState {
                x: SVector::zeros(),
                p: Box::new(SMatrix::zeros()),
                len,
                time: track.time,
            };
            state.x.fixed_rows_mut::<N>(0).copy_from(&track.x);
            state.p.fixed_view_mut::<N, N>(0, 0).copy_from(&track.p);
            state
        }
        let model = self.model();
        let pairs = self.transmitters.len() * self.body.receiver_count();
        match &self.track {
            Tracks::Lost => None,
            Tracks::Seven(t) => Some(full(t, 7, &model, time)),
            Tracks::Eight(t) => Some(full(t, 8, &model, time)),
            Tracks::Biased(t) => Some(full(t.as_ref(), FIRST_BIAS + pairs, &model, time)),
        }
    }

    /// The measurement and motion model, borrowed from the filter.
    fn model(&self) -> Model<'_> {
        Model {
            config: &self.config,
            transmitters: &self.transmitters,
            body: &self.body,
            process_noise: &self.process_noise,
        }
    }

    /// The propagation speed the ranges were made with, m/s.
    pub(crate) fn propagation_speed(&self) -> f64 {
        self.config.speed_of_sound
    }

    /// The pair biases' index range in a [`FullState`] and their stationary
    /// variance; `None` without [`TightEkfConfig::pair_bias`].
    pub(crate) fn bias_prior(&self) -> Option<(std::ops::Range<usize>, f64)> {
        let pairs = self.transmitters.len() * self.body.receiver_count();
        self.config
            .pair_bias
            .map(|b| (FIRST_BIAS..FIRST_BIAS + pairs, b.sigma * b.sigma))
    }

    fn initialise(&mut self, pose: &Pose, time: f64) {
        let c = &self.config;
        let yaw_rate_var = match c.motion {
            MotionModel::Straight => 0.0,
            MotionModel::ConstantTurnRate | MotionModel::Sideslip => 0.3f64.powi(2),
            MotionModel::Holonomic => c.speed_prior_sigma.powi(2),
        };
        let mean = [
            pose.position.x,
            pose.position.y,
            c.known_height.unwrap_or(pose.position.z),
            pose.heading,
            1.0,
            0.0,
            0.0,
            0.0,
        ];
        // A single cycle's fix: a few centimetres if the robot was moving.
        let variance: [f64; 8] = [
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
            if c.motion == MotionModel::Sideslip {
                c.sideslip_prior_sigma.powi(2)
            } else {
                0.0
            },
        ];
        // Pair biases (if any) start at zero with their stationary spread.
        let bias_variance = c.pair_bias.map_or(0.0, |b| b.sigma * b.sigma);
        /// A track of N states: the eight above, then the biases.
        fn track<const N: usize>(
            mean: &[f64; 8],
            variance: &[f64; 8],
            bias_variance: f64,
            time: f64,
        ) -> Track<N> {
            let x = State::<N>::from_fn(|i, _| mean.get(i).copied().unwrap_or(0.0));
            let p = Covariance::<N>::from_diagonal(&State::<N>::from_fn(|i, _| {
                variance.get(i).copied().unwrap_or(bias_variance)
            }));
            Track::new(x, p, time)
        }
        let (m, v, b) = (&mean, &variance, bias_variance);
        self.track = if c.pair_bias.is_some() {
            Tracks::Biased(Box::new(track(m, v, b, time)))
        } else if c.motion.state_len() == 8 {
            Tracks::Eight(track(m, v, b, time))
        } else {
            Tracks::Seven(track(m, v, b, time))
        };
    }

    fn fuse(&mut self, event: &MeasurementEvent) -> Result<()> {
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
        // Field by field, not `self.model()`: the track is borrowed mutably below.
        let model = Model {
            config: &self.config,
            transmitters: &self.transmitters,
            body: &self.body,
            process_noise: &self.process_noise,
        };
        let lost = match &mut self.track {
            Tracks::Lost => return Ok(()),
            Tracks::Seven(track) => {
                model.fuse_firing(event.transmitter, &arrivals[..n], track, &mut self.counts)?
            }
            Tracks::Eight(track) => {
                model.fuse_firing(event.transmitter, &arrivals[..n], track, &mut self.counts)?
            }
            Tracks::Biased(track) => {
                model.fuse_firing(event.transmitter, &arrivals[..n], track, &mut self.counts)?
            }
        };
        if lost {
            // Lost: no motion change explains two cycles of misfits. Start
            // again from the next clean cycle rather than coast on a wrong state.
            self.track = Tracks::Lost;
            self.counts.consecutive_manoeuvres = 0;
            self.counts.restarts += 1;
        }
        Ok(())
    }
}

/// What the measurement model needs besides the state.
struct Model<'a> {
    config: &'a TightEkfConfig,
    transmitters: &'a [Transmitter],
    body: &'a Body,
    /// [`TightEkfConfig::process_noise_densities`].
    process_noise: &'a [f64; 8],
}

impl Model<'_> {
    /// Propagates the track by `dt` seconds.
    fn predict<const N: usize>(&self, track: &mut Track<N>, dt: f64) {
        let config = self.config;
        let (next, jacobian, sin_cos) = step_mean(&track.x, track.sin_cos, dt, config.motion);
        track.x = next;
        track.x[PSI] = wrap_angle(track.x[PSI]);
        track.sin_cos = sin_cos;
        let q = self.process_noise.map(|density| density * dt);
        propagate(&mut track.p, &jacobian);
        for (k, qk) in q.iter().enumerate().take(N) {
            track.p[(k, k)] += qk;
        }
        if let Some(bias) = config.pair_bias.filter(|_| N > FIRST_BIAS) {
            // Each bias decays by φ = e^(−dt/τ) and gains σ²(1 − φ²): rows
            // and columns of the biases scale by φ (their block by φ²).
            let phi = (-dt / bias.correlation_time).exp();
            let columns = &mut track.p.data.0;
            for (j, column) in columns.iter_mut().enumerate() {
                let column_factor = if j >= FIRST_BIAS { phi } else { 1.0 };
                for (i, pij) in column.iter_mut().enumerate() {
                    let row_factor = if i >= FIRST_BIAS { phi } else { 1.0 };
                    *pij *= row_factor * column_factor;
                }
            }
            let gain = bias.sigma * bias.sigma * (1.0 - phi * phi);
            for k in FIRST_BIAS..N {
                track.x[k] *= phi;
                track.p[(k, k)] += gain;
            }
        }
    }

    /// Fuses one firing into `track`, treating a coherent misfit as a
    /// manoeuvre; returns whether the track is lost. On `Err` the track is
    /// unchanged.
    fn fuse_firing<const N: usize>(
        &self,
        transmitter: usize,
        arrivals: &[(f64, usize, f64, f64)],
        track: &mut Track<N>,
        counts: &mut Counts,
    ) -> Result<bool> {
        // The state before this firing: restored on any failure, and the
        // starting point again if the firing turns out to be a manoeuvre.
        let saved = *track;
        let n = arrivals.len();
        let mut outcome = self.fuse_arrivals(transmitter, arrivals, track);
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
            outcome = self.fuse_arrivals(transmitter, arrivals, track);
        }
        let checked = outcome.and_then(|counts| check_health(&track.x, &track.p).map(|()| counts));
        let (accepted, rejected) = match checked {
            Ok(counts) => counts,
            Err(e) => {
                *track = saved;
                return Err(e);
            }
        };
        counts.accepted += accepted;
        counts.rejected += rejected;
        if manoeuvre {
            counts.manoeuvres += 1;
            counts.consecutive_manoeuvres += 1;
        } else {
            counts.consecutive_manoeuvres = 0;
        }
        Ok(counts.consecutive_manoeuvres > 2 * self.transmitters.len())
    }

    /// The range row for an arrival `delta` seconds after the state's time:
    /// the range predicted from the state moved by the motion model to the
    /// reception instant, and its row chained through that motion,
    /// `H·∂f/∂x` (usat-math §7.3's motion error, modelled).
    #[inline]
    fn arrival_row<const N: usize>(
        &self,
        x: &State<N>,
        sin_cos: (f64, f64),
        delta: f64,
        transmitter: usize,
        receiver: usize,
    ) -> (State<N>, f64) {
        // The first arrival of a firing is at the state's time: no motion.
        if delta == 0.0 {
            return self.range_row(x, sin_cos, transmitter, receiver);
        }
        let (moved, jacobian, moved_sin_cos) = step_mean(x, sin_cos, delta, self.config.motion);
        let (mut row, expected) = self.range_row(&moved, moved_sin_cos, transmitter, receiver);
        chain_row(&mut row, &jacobian);
        (row, expected)
    }

    /// Predicted range `α·|R_j − T_i|` and its row of H.
    #[inline(always)]
    fn range_row<const N: usize>(
        &self,
        x: &State<N>,
        sin_cos: (f64, f64),
        transmitter: usize,
        receiver: usize,
    ) -> (State<N>, f64) {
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
        let mut row = State::<N>::zeros();
        row[0] = scale * line.x;
        row[1] = scale * line.y;
        row[2] = scale * line.z;
        row[PSI] = scale * (line.y * lever_x - line.x * lever_y);
        row[ALPHA] = d;
        if N > FIRST_BIAS {
            // The pair's bias adds to the range.
            let k = FIRST_BIAS + transmitter * self.body.receiver_count() + receiver;
            row[k] = 1.0;
            return (row, alpha * d + x[k]);
        }
        (row, alpha * d)
    }

    /// Fuses one firing's arrivals in order; returns (accepted, rejected).
    fn fuse_arrivals<const N: usize>(
        &self,
        transmitter: usize,
        arrivals: &[(f64, usize, f64, f64)],
        track: &mut Track<N>,
    ) -> Result<(usize, usize)> {
        // Covariance and state move to the first arrival. Each later arrival
        // (at most a few milliseconds after) is fused through the motion
        // model: its range is predicted at its own reception time from
        // f(x, δ), and its row is chained through f's Jacobian, H·(I + E).
        // An arrival earlier than the filter's time (only possible when
        // flights overlap the next firing) is fused at the filter's time.
        let first = arrivals.first().map_or(track.time, |a| a.0);
        if first > track.time {
            self.predict(track, first - track.time);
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
        let mut rows = [(State::<N>::zeros(), 0.0); MAX_RECEIVERS];
        for (slot, &(received, j, _, _)) in rows.iter_mut().zip(arrivals) {
            let delta = (received - track.time).max(0.0);
            *slot = self.arrival_row(&prior, track.sin_cos, delta, transmitter, j);
        }
        let (mut accepted, mut rejected) = (0, 0);
        for (k, (&(row, expected), &(_, _, d, variance))) in rows.iter().zip(arrivals).enumerate() {
            // Before the first update the state is still the prior.
            let carried = if k == 0 {
                0.0
            } else {
                let moved = track.x - prior;
                super::dot_arrays(&row.data.0[0], &moved.data.0[0])
            };
            let measurement = ScalarMeasurement {
                row,
                innovation: d - expected - carried,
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
        // see a jump of 2π; β likewise.
        track.heading_changed_by(track.x[PSI] - prior[PSI]);
        if N > BETA {
            track.x[BETA] = wrap_angle(track.x[BETA]);
        }
        Ok((accepted, rejected))
    }
}

/// The filter's estimate between firings.
#[derive(Debug, Clone, Copy)]
struct Track<const N: usize> {
    x: State<N>,
    p: Covariance<N>,
    time: f64,
    /// `(sin ψ, cos ψ)`, carried through each change of ψ by a small
    /// rotation: a library `sin_cos` costs as much as a range update.
    sin_cos: (f64, f64),
    /// Heading changes since `sin_cos` was last computed from ψ.
    turns: u32,
}

impl<const N: usize> Track<N> {
    /// Turns accumulated before `sin_cos` is recomputed from ψ, which bounds
    /// its rounding drift (each turn adds about 1e-16).
    const TURNS_PER_RESYNC: u32 = 256;

    fn new(x: State<N>, p: Covariance<N>, time: f64) -> Self {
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
        if matches!(self.track, Tracks::Lost) {
            if let Some(fix) = self.snapshot.update(event, None)? {
                self.initialise(&fix.pose, fix.time);
            }
            return Ok(self.estimate());
        }
        self.fuse(event)?;
        Ok(self.estimate())
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        fn estimate<const N: usize>(track: &Track<N>) -> PoseEstimate {
            let Track { x, p, time, .. } = track;
            PoseEstimate {
                time: *time,
                pose: Pose {
                    position: Point3::new(x[0], x[1], x[2]),
                    heading: x[PSI],
                },
                covariance: Some(Matrix4::from_fn(|i, j| p[(i, j)])),
            }
        }
        match &self.track {
            Tracks::Lost => None,
            Tracks::Seven(t) => Some(estimate(t)),
            Tracks::Eight(t) => Some(estimate(t)),
            Tracks::Biased(t) => Some(estimate(t)),
        }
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

    fn check_range_rows<const N: usize>(f: &TightEkf, x: State<N>) {
        let model = Model {
            config: &f.config,
            transmitters: &f.transmitters,
            body: &f.body,
            process_noise: &f.process_noise,
        };
        // At a reception 3 ms after the state's time, through the motion.
        let range = |x: &State<N>, i, j| model.arrival_row(x, x[PSI].sin_cos(), 0.003, i, j);
        for (i, j) in [(0, 0), (1, 1), (2, 2), (3, 3), (2, 0)] {
            let (row, _) = range(&x, i, j);
            for k in 0..N {
                let step = 1e-6;
                let (mut up, mut down) = (x, x);
                up[k] += step;
                down[k] -= step;
                let numeric = (range(&up, i, j).1 - range(&down, i, j).1) / (2.0 * step);
                assert_relative_eq!(row[k], numeric, epsilon = 1e-8);
            }
        }
    }

    #[test]
    fn range_rows_match_finite_differences() {
        let x7 = State::<7>::from_column_slice(&[1.3, 2.2, 0.1, -2.4, 1.003, 0.7, 0.2]);
        for motion in [
            MotionModel::ConstantTurnRate,
            MotionModel::Holonomic,
            MotionModel::Straight,
        ] {
            check_range_rows(&filter(motion), x7);
        }
        let x8 = State::<8>::from_column_slice(&[1.3, 2.2, 0.1, -2.4, 1.003, 0.7, 0.2, 0.3]);
        check_range_rows(&filter(MotionModel::Sideslip), x8);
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
