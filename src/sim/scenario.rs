//! A simulated room, robot, trajectory, firing schedule and noise model, and
//! the event stream they produce.

use nalgebra::Point3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::motion_sensors::MotionSensors;
use super::trajectory::{MotionState, Trajectory};
use super::waveform::{FrontEnd, WaveformRanging};
use crate::error::{Error, Result};
use crate::estimator::{Estimator, MAX_TRANSMITTERS, PoseEstimate};
use crate::event::{MeasurementEvent, PoseReading};
use crate::geometry::{Body, MAX_RECEIVERS, Transmitter, paper_layout_sloped};
use crate::input::{Input, InputKind};
use crate::settings::Settings;

/// The firing interval of the paper preset, seconds: 60 ms.
///
/// The paper gives none. It must cover the longest flight in the default room
/// (7.61 m, 22 ms) plus time for echoes to decay (docs/maths.md §7.2 suggests
/// ≈25 ms, i.e. ≥ 47 ms). The geometric method's error at speed is
/// proportional to this interval (docs/maths.md §7.3), so it was calibrated
/// against Table 2: sweeping 50–62 ms with 100 runs per speed, 60 ms gives a
/// geometric 3-D RMS of 114 mm at 1 m/s and 46 mm at 0.4 m/s (paper: 113.2
/// and 46.2); 50 ms gives 93 mm at 1 m/s. Reproduce with
/// `cargo run --release --example reproduce_paper -- --firing-interval 0.05`.
pub const PAPER_FIRING_INTERVAL: f64 = 0.06;

/// Irregular firing: real schedulers jitter, and radio links stall.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FiringTiming {
    /// Each interval varies uniformly within ±`jitter`, seconds (below
    /// half the firing interval). Default 0.
    pub jitter: f64,
    /// Probability that an interval is stretched by a stall. Default 0.
    pub stall_probability: f64,
    /// Length of a stall, seconds. Default 0.
    pub stall: f64,
}

/// Where the range is measured from while the robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum RangeGeometry {
    /// From the receiver's true position when the burst arrives (solved
    /// with the flight time): the physical case, and the default.
    #[default]
    AtReception,
    /// From the receiver's position at the firing instant (motion during
    /// the flight ignored; docs/maths.md §7.2's simpler model).
    AtEmission,
}

/// What corrupts a simulated range.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RangeNoise {
    /// Standard deviation of the zero-mean Gaussian range noise, metres.
    /// Paper: 0.006 m.
    pub range_sigma: f64,
    /// Speed-of-sound factor `α = c_nominal / c_true` (docs/maths.md §1.2): the
    /// measured range is `α·d_true`. 1 for a correct temperature; ≈1.005 for
    /// a 3 K error.
    pub alpha: f64,
    /// Uncalibrated constant range offset (the part of `d0` calibration
    /// missed), metres, added to every range.
    pub range_bias: f64,
    /// Probability that an arrival is missed (`None` in the event).
    pub miss_probability: f64,
    /// Probability that an arrival is an echo or multipath reflection: the
    /// range is too long by a uniform amount in
    /// `[outlier_min_excess, outlier_max_excess)`.
    pub outlier_probability: f64,
    /// Smallest excess length of an outlier, metres.
    pub outlier_min_excess: f64,
    /// Largest excess length of an outlier, metres.
    pub outlier_max_excess: f64,
    /// Standard deviation of a slowly wandering error per transmitter–
    /// receiver pair, metres (first-order Gauss–Markov: multipath and air
    /// that change over about `correlation_time`). Default 0.
    pub correlated_sigma: f64,
    /// Correlation time of that error, seconds. Default 1.
    pub correlation_time: f64,
    /// Change of `alpha` per second (changing air: a temperature ramp; see
    /// [`Scenario::with_temperature_ramp`]): the factor at time `t` is
    /// `alpha + alpha_rate·t`. Default 0.
    #[cfg_attr(feature = "serde", serde(default))]
    pub alpha_rate: f64,
    /// A span with no arrivals at all (the robot behind an obstacle, a
    /// front end restarting). Default `None`.
    #[cfg_attr(feature = "serde", serde(default))]
    pub dropout: Option<Dropout>,
}

/// A span of time in which every arrival is missed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Dropout {
    /// Start, seconds.
    pub start: f64,
    /// Length, seconds.
    pub duration: f64,
}

impl Dropout {
    /// Whether `t` falls in the span.
    #[must_use]
    pub fn covers(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }
}

impl RangeNoise {
    /// The paper's noise: 6 mm Gaussian, nothing else (docs/maths.md §7.1).
    #[must_use]
    pub fn paper() -> Self {
        Self {
            range_sigma: 0.006,
            alpha: 1.0,
            range_bias: 0.0,
            miss_probability: 0.0,
            outlier_probability: 0.0,
            outlier_min_excess: 0.3,
            outlier_max_excess: 3.0,
            correlated_sigma: 0.0,
            correlation_time: 1.0,
            alpha_rate: 0.0,
            dropout: None,
        }
    }

    /// [`validate`](Self::validate), and `α` positive over a run from
    /// `start` to `end` seconds (it is linear in time: positive at both ends
    /// means positive throughout).
    fn validate_over(&self, start: f64, end: f64) -> Result<()> {
        self.validate()?;
        for t in [start, end] {
            let alpha = self.alpha_at(t);
            if !(alpha.is_finite() && alpha > 0.0) {
                return Err(Error::InvalidSetting {
                    name: "alpha_rate",
                    value: self.alpha_rate,
                });
            }
        }
        Ok(())
    }

    /// The factor `α` at time `t`.
    #[must_use]
    pub fn alpha_at(&self, t: f64) -> f64 {
        self.alpha + self.alpha_rate * t
    }

    fn validate(&self) -> Result<()> {
        let checks = [
            ("range_sigma", self.range_sigma, self.range_sigma >= 0.0),
            ("alpha", self.alpha, self.alpha > 0.0),
            ("range_bias", self.range_bias, true),
            (
                "miss_probability",
                self.miss_probability,
                (0.0..=1.0).contains(&self.miss_probability),
            ),
            (
                "outlier_probability",
                self.outlier_probability,
                (0.0..=1.0).contains(&self.outlier_probability),
            ),
            (
                "outlier_min_excess",
                self.outlier_min_excess,
                self.outlier_min_excess >= 0.0,
            ),
            (
                "correlated_sigma",
                self.correlated_sigma,
                self.correlated_sigma >= 0.0,
            ),
            (
                "correlation_time",
                self.correlation_time,
                self.correlation_time > 0.0,
            ),
            (
                "outlier_max_excess",
                self.outlier_max_excess,
                self.outlier_max_excess >= self.outlier_min_excess,
            ),
            ("alpha_rate", self.alpha_rate, true),
            ("dropout.start", self.dropout.map_or(0.0, |d| d.start), true),
            (
                "dropout.duration",
                self.dropout.map_or(0.0, |d| d.duration),
                self.dropout.is_none_or(|d| d.duration >= 0.0),
            ),
        ];
        for (name, value, ok) in checks {
            if !(ok && value.is_finite()) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        Ok(())
    }
}

/// The paper's virtual sensors (docs/maths.md eq. 15): true position, heading
/// and speed plus Gaussian noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct VirtualSensors {
    /// Position noise per axis, metres. Paper: 0.05 m.
    pub position_sigma: f64,
    /// Heading noise, radians. Paper: 0.1501 rad (8.6°).
    pub heading_sigma: f64,
    /// Speed noise, m/s. Paper: 0.005 m/s.
    pub speed_sigma: f64,
}

impl VirtualSensors {
    /// The paper's values (docs/maths.md §6.5).
    #[must_use]
    pub fn paper() -> Self {
        Self {
            position_sigma: 0.05,
            heading_sigma: 0.1501,
            speed_sigma: 0.005,
        }
    }

    fn sample(&self, truth: &MotionState, rng: &mut ChaCha8Rng) -> PoseReading {
        let mut normal = || -> f64 { StandardNormal.sample(rng) };
        let p = truth.pose.position;
        let position = Point3::new(
            p.x + self.position_sigma * normal(),
            p.y + self.position_sigma * normal(),
            p.z + self.position_sigma * normal(),
        );
        PoseReading {
            position: Some(position),
            heading: Some(crate::geometry::wrap_angle(
                truth.pose.heading + self.heading_sigma * normal(),
            )),
            speed: Some(truth.speed + self.speed_sigma * normal()),
        }
    }
}

/// A complete simulated experiment. Every field is public and may be
/// overridden; [`Scenario::paper`] is the paper's simulation.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Scenario {
    /// Transmitter layout; they fire in slice order, cyclically.
    pub transmitters: Vec<Transmitter>,
    /// The robot body and its receivers.
    pub body: Body,
    /// The body's true motion.
    pub trajectory: Trajectory,
    /// Time between successive firings, seconds.
    pub firing_interval: f64,
    /// Time of the first firing, seconds. Negative values give a stationary
    /// hold before the motion starts at `t = 0` (the paper initialises its
    /// EKF while the robot stands still).
    pub start_time: f64,
    /// No firing after this time, seconds.
    pub end_time: f64,
    /// True speed of sound, m/s (sets flight and reception times).
    pub speed_of_sound: f64,
    /// Range noise.
    pub noise: RangeNoise,
    /// Where moving ranges are measured from.
    pub range_geometry: RangeGeometry,
    /// Virtual pose sensors (eq. 15), sampled at every firing.
    pub virtual_sensors: VirtualSensors,
    /// `true`: every transmitter fires at once in each interval (an epoch of
    /// simultaneous ranges, as coded bursts or radio two-way ranging give),
    /// reported as one event per transmitter with the same time. Default
    /// `false` (the paper's one-after-another schedule).
    pub simultaneous: bool,
    /// Irregular intervals between firings (none by default). Times come
    /// from their own random stream, so enabling this leaves the ranges'
    /// noise unchanged.
    pub timing: FiringTiming,
    /// `Some`: ranges come from synthesised waveforms and an arrival
    /// detector (misses are the detector's), and of the [`RangeNoise`] only
    /// `alpha` and `range_bias` apply. `None` (default): true range plus the
    /// noise model.
    pub waveform: Option<WaveformRanging>,
    /// The robot's own sensors (gyro, odometry), sampled from the true
    /// motion into [`inputs`](Self::inputs). None by default.
    #[cfg_attr(feature = "serde", serde(default))]
    pub sensors: MotionSensors,
}

impl Scenario {
    /// The paper's simulation (docs/maths.md §7) at `speed` m/s: layout S, the
    /// paper's body (2W = 0.885 m, 2L = 0.815 m), the straight run
    /// (1, 1, 0) → (4, 4, 0) m at 45°, firing every
    /// [`PAPER_FIRING_INTERVAL`] (60 ms), 6 mm range noise, 20 °C air, a 1 s
    /// stationary hold, and the run ending when the robot reaches (4, 4, 0)
    /// (5 s when standing still).
    #[must_use]
    pub fn paper(speed: f64) -> Self {
        let trajectory = Trajectory::paper_line(speed);
        let end_time = trajectory.end_time().unwrap_or(5.0);
        Self {
            transmitters: paper_layout_sloped().to_vec(),
            body: Body::paper(),
            trajectory,
            firing_interval: PAPER_FIRING_INTERVAL,
            start_time: -1.0,
            end_time,
            speed_of_sound: 343.21,
            noise: RangeNoise::paper(),
            range_geometry: RangeGeometry::AtReception,
            virtual_sensors: VirtualSensors::paper(),
            simultaneous: false,
            timing: FiringTiming::default(),
            waveform: None,
            sensors: MotionSensors::default(),
        }
    }

    /// The same scenario in air at `air_celsius`, ranged by a system that
    /// assumes `assumed_celsius` (a setup's temperature): the true speed of
    /// sound is the air's, and every range is scaled by
    /// `α = c(assumed) / c(air)`.
    ///
    /// # Errors
    /// As [`speed_of_sound`](crate::ranging::speed_of_sound), for either.
    pub fn with_air_temperature(mut self, air_celsius: f64, assumed_celsius: f64) -> Result<Self> {
        let air = crate::ranging::speed_of_sound(air_celsius)?;
        let assumed = crate::ranging::speed_of_sound(assumed_celsius)?;
        self.speed_of_sound = air;
        self.noise.alpha = assumed / air;
        Ok(self)
    }

    /// The same scenario with the air warming by `kelvin_per_second` (a
    /// cooling ramp if negative) from its temperature at `t = 0`, which
    /// `speed_of_sound` gives: `α` changes at
    /// `−α·(dc/dT)/c·dT/dt`, with `(dc/dT)/c = 1 / (2·(273.15 + T))`. The
    /// flight times keep the speed of sound at `t = 0` (a 5 K/min ramp moves
    /// a 10 ms flight by about 0.2 µs a second, a few micrometres of motion).
    #[must_use]
    pub fn with_temperature_ramp(mut self, kelvin_per_second: f64) -> Self {
        let kelvin = crate::ranging::temperature_kelvin(self.speed_of_sound);
        self.noise.alpha_rate = -self.noise.alpha * kelvin_per_second / (2.0 * kelvin);
        self
    }

    /// Checks every setting.
    ///
    /// # Errors
    /// [`Error::TooFewTransmitters`] for an empty layout,
    /// [`Error::NonFiniteCoordinate`] for a bad transmitter, and
    /// [`Error::InvalidSetting`] for any out-of-range number (a firing
    /// interval too short for the run gives more than [`MAX_FIRINGS`]).
    pub fn validate(&self) -> Result<()> {
        if self.transmitters.is_empty() {
            return Err(Error::TooFewTransmitters {
                required: 1,
                found: 0,
            });
        }
        if let Some(index) = self
            .transmitters
            .iter()
            .position(|t| !t.position.coords.iter().all(|v| v.is_finite()))
        {
            return Err(Error::NonFiniteCoordinate { index });
        }
        self.validate_values()?;
        // A run's firings are counted in a usize: bound them well inside it
        // (a billion firings is 2 years at 60 ms).
        let slots = (self.end_time - self.start_time) / self.firing_interval;
        if slots.is_nan() || slots > MAX_FIRINGS as f64 {
            return Err(Error::InvalidSetting {
                name: "firing_interval",
                value: self.firing_interval,
            });
        }
        self.noise.validate_over(self.start_time, self.end_time)?;
        self.timing.validate(self.firing_interval)?;
        if let Some(waveform) = &self.waveform {
            waveform.validate()?;
        }
        self.trajectory.validate()
    }

    /// The scenario's times, speed of sound and virtual sensors' spreads:
    /// finite, and each within its range.
    fn validate_values(&self) -> Result<()> {
        let checks = [
            (
                "firing_interval",
                self.firing_interval,
                self.firing_interval > 0.0,
            ),
            ("start_time", self.start_time, true),
            ("end_time", self.end_time, self.end_time >= self.start_time),
            (
                "speed_of_sound",
                self.speed_of_sound,
                self.speed_of_sound > 0.0,
            ),
            (
                "position_sigma",
                self.virtual_sensors.position_sigma,
                self.virtual_sensors.position_sigma >= 0.0,
            ),
            (
                "heading_sigma",
                self.virtual_sensors.heading_sigma,
                self.virtual_sensors.heading_sigma >= 0.0,
            ),
            (
                "speed_sigma",
                self.virtual_sensors.speed_sigma,
                self.virtual_sensors.speed_sigma >= 0.0,
            ),
        ];
        for (name, value, ok) in checks {
            if !(ok && value.is_finite()) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        Ok(())
    }

    /// Number of events in the run: one per firing, or one per transmitter
    /// and epoch when [`simultaneous`](Self::simultaneous) (on the regular
    /// grid; with [`FiringTiming`] stalls the last ones fall later than
    /// `end_time`).
    #[must_use]
    pub fn firing_count(&self) -> usize {
        // Small epsilon so an end time on the grid includes its firing.
        // Saturating: a scenario that fails validation (more than
        // MAX_FIRINGS) may ask for more firings than a usize holds.
        let slots =
            ((self.end_time - self.start_time) / self.firing_interval + 1e-9).floor() as usize;
        let slots = slots.saturating_add(1);
        if self.simultaneous {
            slots.saturating_mul(self.transmitters.len())
        } else {
            slots
        }
    }

    /// The event stream for `seed`. The same seed gives bit-identical events
    /// on every platform (ChaCha8 streams, fixed draw order).
    ///
    /// # Errors
    /// As [`Scenario::validate`].
    ///
    /// ```
    /// use usat::sim::Scenario;
    /// let scenario = Scenario::paper(1.0);
    /// let firings: Vec<_> = scenario.simulate(7)?.collect();
    /// assert_eq!(firings.len(), scenario.firing_count());
    /// assert_eq!(firings[1].event.transmitter(), 1);
    /// # Ok::<(), usat::Error>(())
    /// ```
    pub fn simulate(&self, seed: u64) -> Result<Simulation<'_>> {
        self.validate()?;
        let range_rng = ChaCha8Rng::seed_from_u64(seed);
        let mut sensor_rng = ChaCha8Rng::seed_from_u64(seed);
        // A separate stream, so enabling or ignoring the virtual sensors never
        // changes the ranges.
        sensor_rng.set_stream(1);
        let mut timing_rng = ChaCha8Rng::seed_from_u64(seed);
        timing_rng.set_stream(2);
        let mut drift_rng = ChaCha8Rng::seed_from_u64(seed);
        drift_rng.set_stream(3);
        // Start each pair's wandering error in its stationary distribution.
        let mut drift = [[0.0; MAX_RECEIVERS]; MAX_TRANSMITTERS];
        if self.noise.correlated_sigma > 0.0 {
            for e in drift.iter_mut().flatten() {
                let z: f64 = StandardNormal.sample(&mut drift_rng);
                *e = self.noise.correlated_sigma * z;
            }
        }
        let front = match &self.waveform {
            Some(waveform) => Some(FrontEnd::new(waveform, self.speed_of_sound)?),
            None => None,
        };
        Ok(Simulation {
            scenario: self,
            index: 0,
            count: self.firing_count(),
            range_rng,
            sensor_rng,
            timing_rng,
            drift_rng,
            drift,
            last_emission: None,
            next_emission: self.start_time,
            slot_time: self.start_time,
            front,
        })
    }

    /// Measured range from transmitter `t` to receiver `j` for a burst
    /// emitted at `emitted_at`, before noise.
    fn true_range(&self, t: &Transmitter, j: usize, emitted_at: f64) -> f64 {
        let at = |time: f64| {
            self.body
                .receiver_position(&self.trajectory.state_at(time).pose, j)
        };
        let mut range = (at(emitted_at) - t.position).norm();
        if self.range_geometry == RangeGeometry::AtReception {
            // Fixed point of d = |R(t + d/c) − T|; contracts by v/c ≈ 0.003 per pass.
            for _ in 0..3 {
                range = (at(emitted_at + range / self.speed_of_sound) - t.position).norm();
            }
        }
        range
    }
}

/// One simulated firing: the event an estimator sees, and the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimulatedFiring {
    /// What the receivers measured.
    pub event: MeasurementEvent,
    /// True motion at the emission time.
    pub truth: MotionState,
    /// The virtual sensors' reading at the emission time (eq. 15).
    pub reading: PoseReading,
    /// True range per receiver (at reception, or emission, per
    /// [`RangeGeometry`]), metres; zero beyond the receiver count.
    pub true_ranges: [f64; MAX_RECEIVERS],
}

impl SimulatedFiring {
    /// Feeds the firing to `estimator` as a robot would: the virtual
    /// sensors' reading first, if the estimator fuses pose readings, then
    /// the ranges. Returns what the ranges gave.
    ///
    /// # Errors
    /// The estimator's.
    pub fn feed(&self, estimator: &mut (impl Estimator + ?Sized)) -> Result<Option<PoseEstimate>> {
        if estimator.accepts(InputKind::Pose) {
            estimator.push(&Input::Pose {
                time: self.event.emitted_at(),
                reading: self.reading,
            })?;
        }
        estimator.update(&self.event)
    }
}

impl FiringTiming {
    /// Checks the timing against firings every `firing_interval` seconds:
    /// jitter below half an interval, a probability, a non-negative stall.
    fn validate(&self, firing_interval: f64) -> Result<()> {
        for (name, value, ok) in [
            (
                "timing.jitter",
                self.jitter,
                self.jitter >= 0.0 && self.jitter < 0.5 * firing_interval,
            ),
            (
                "timing.stall_probability",
                self.stall_probability,
                (0.0..=1.0).contains(&self.stall_probability),
            ),
            ("timing.stall", self.stall, self.stall >= 0.0),
        ] {
            if !(ok && value.is_finite()) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        Ok(())
    }
}

/// The most firings (slots) a simulated run may have.
pub const MAX_FIRINGS: usize = 1_000_000_000;

/// Iterator over a scenario's firings, from [`Scenario::simulate`]. Does not
/// allocate per firing.
#[derive(Debug, Clone)]
pub struct Simulation<'a> {
    scenario: &'a Scenario,
    index: usize,
    count: usize,
    range_rng: ChaCha8Rng,
    sensor_rng: ChaCha8Rng,
    timing_rng: ChaCha8Rng,
    drift_rng: ChaCha8Rng,
    /// Wandering error per (transmitter, receiver), metres.
    drift: [[f64; MAX_RECEIVERS]; MAX_TRANSMITTERS],
    last_emission: Option<f64>,
    next_emission: f64,
    /// Emission time of the current firing (or epoch).
    slot_time: f64,
    front: Option<FrontEnd>,
}

impl Simulation<'_> {
    /// The emission time of firing `k`, drawing the timing of the next
    /// slot when this firing opens one.
    fn emission_time(&mut self, k: usize) -> f64 {
        let s = self.scenario;
        let n_tx = s.transmitters.len();
        // In epoch mode all transmitters of epoch k / N share one time.
        let (slot, opens_slot) = if s.simultaneous {
            (k / n_tx, k.is_multiple_of(n_tx))
        } else {
            (k, true)
        };
        if opens_slot {
            self.slot_time = if s.timing == FiringTiming::default() {
                // The regular grid, free of accumulated rounding.
                s.start_time + slot as f64 * s.firing_interval
            } else {
                self.next_emission
            };
            let timing = &s.timing;
            let jitter = (2.0 * self.timing_rng.random::<f64>() - 1.0) * timing.jitter;
            let stalled = self.timing_rng.random::<f64>() < timing.stall_probability;
            self.next_emission = self.slot_time
                + s.firing_interval
                + jitter
                + if stalled { timing.stall } else { 0.0 };
        }
        self.slot_time
    }

    /// Advances every pair's wandering error to a firing at `emitted_at`.
    fn advance_drift(&mut self, emitted_at: f64) {
        let noise = &self.scenario.noise;
        if noise.correlated_sigma > 0.0 {
            let dt = self.last_emission.map_or(0.0, |last| emitted_at - last);
            let keep = (-dt / noise.correlation_time).exp();
            let kick = noise.correlated_sigma * (1.0 - keep * keep).sqrt();
            for e in self.drift.iter_mut().flatten() {
                let z: f64 = StandardNormal.sample(&mut self.drift_rng);
                *e = keep * *e + kick * z;
            }
        }
        self.last_emission = Some(emitted_at);
    }

    /// Ranges from the detector run on each arrival's synthesised waveform.
    fn detect_waveforms(&mut self, event: &mut MeasurementEvent, true_ranges: &[f64]) {
        let s = self.scenario;
        let Some(front) = &mut self.front else {
            return;
        };
        let (emitted_at, t) = (event.emitted_at(), &s.transmitters[event.transmitter()]);
        if s.noise.dropout.is_some_and(|d| d.covers(emitted_at)) {
            return;
        }
        let scale = s.noise.alpha_at(emitted_at) * s.speed_of_sound;
        for (j, &range) in true_ranges.iter().enumerate().take(s.body.receiver_count()) {
            // Closing speed from the change of distance over ±1 ms.
            let h = 1e-3;
            let distance = |time: f64| {
                let pose = s.trajectory.state_at(time).pose;
                (s.body.receiver_position(&pose, j) - t.position).norm()
            };
            let closing = (distance(emitted_at - h) - distance(emitted_at + h)) / (2.0 * h);
            let delay = range / s.speed_of_sound;
            if let Some((tof, sigma)) =
                front.time_of_flight(delay, range, closing, &mut self.range_rng)
            {
                let d = scale * tof + s.noise.range_bias;
                // A range that is not finite and positive cannot be measured:
                // the detector would report nothing, and the event refuses it.
                let with_sigma = sigma.map(|t| event.set_range_with_sigma(j, d, scale * t));
                if !matches!(with_sigma, Some(Ok(()))) {
                    event.set_range(j, d).ok();
                }
            }
        }
    }

    /// Ranges from the noise model: misses, echoes, the wandering error and
    /// Gaussian noise on the true ranges.
    fn add_range_noise(&mut self, event: &mut MeasurementEvent, true_ranges: &[f64]) {
        let s = self.scenario;
        let noise = &s.noise;
        let drift = self.drift[event.transmitter().min(MAX_TRANSMITTERS - 1)];
        let count = s.body.receiver_count();
        for (j, (&true_range, &wander)) in true_ranges.iter().zip(&drift).enumerate().take(count) {
            // Fixed draw order per receiver (miss, outlier, excess, noise) keeps
            // streams aligned whatever the probabilities are.
            let missed = self.range_rng.random::<f64>() < noise.miss_probability;
            let outlier = self.range_rng.random::<f64>() < noise.outlier_probability;
            let excess = noise.outlier_min_excess
                + self.range_rng.random::<f64>()
                    * (noise.outlier_max_excess - noise.outlier_min_excess);
            let gaussian: f64 = StandardNormal.sample(&mut self.range_rng);
            if missed || noise.dropout.is_some_and(|d| d.covers(event.emitted_at())) {
                continue;
            }
            let alpha = noise.alpha_at(event.emitted_at());
            let mut range =
                alpha * true_range + noise.range_bias + wander + noise.range_sigma * gaussian;
            if outlier {
                range += excess;
            }
            // A range at or below zero cannot be measured; the detector would
            // report nothing, and the event refuses it.
            event.set_range(j, range).ok();
        }
    }
}

impl Iterator for Simulation<'_> {
    type Item = SimulatedFiring;

    fn next(&mut self) -> Option<SimulatedFiring> {
        if self.index >= self.count {
            return None;
        }
        let s = self.scenario;
        let k = self.index;
        self.index += 1;
        let emitted_at = self.emission_time(k);
        let transmitter = k % s.transmitters.len();
        // A scenario that passed validation has finite times and a body of
        // at most MAX_RECEIVERS; a time that still overflows ends the run.
        let mut event =
            MeasurementEvent::new(emitted_at, transmitter, s.body.receiver_count()).ok()?;
        self.advance_drift(emitted_at);
        let t = &s.transmitters[transmitter];
        let mut true_ranges = [0.0; MAX_RECEIVERS];
        for (j, slot) in true_ranges
            .iter_mut()
            .enumerate()
            .take(s.body.receiver_count())
        {
            *slot = s.true_range(t, j, emitted_at);
        }
        if self.front.is_some() {
            self.detect_waveforms(&mut event, &true_ranges);
        } else {
            self.add_range_noise(&mut event, &true_ranges);
        }
        let truth = s.trajectory.state_at(emitted_at);
        let reading = s.virtual_sensors.sample(&truth, &mut self.sensor_rng);
        Some(SimulatedFiring {
            event,
            truth,
            reading,
            true_ranges,
        })
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.count - self.index;
        (left, Some(left))
    }
}

impl ExactSizeIterator for Simulation<'_> {}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn still_noise_free_ranges_are_exact() {
        let mut scenario = Scenario::paper(0.0);
        scenario.noise.range_sigma = 0.0;
        for firing in scenario.simulate(1).unwrap() {
            let t = &scenario.transmitters[firing.event.transmitter()];
            for (j, d) in firing.event.ranges().iter().enumerate() {
                let r = scenario.body.receiver_position(&firing.truth.pose, j);
                assert_relative_eq!(d.unwrap(), (r - t.position).norm(), epsilon = 1e-12);
            }
        }
    }

    #[test]
    fn reception_geometry_uses_the_position_at_arrival() {
        let mut scenario = Scenario::paper(1.0);
        scenario.noise.range_sigma = 0.0;
        let firing = scenario.simulate(1).unwrap().nth(40).unwrap();
        let t = &scenario.transmitters[firing.event.transmitter()];
        let d = firing.event.ranges()[0].unwrap();
        let arrival = firing.event.emitted_at() + d / scenario.speed_of_sound;
        let r = scenario
            .body
            .receiver_position(&scenario.trajectory.state_at(arrival).pose, 0);
        assert_relative_eq!(d, (r - t.position).norm(), epsilon = 1e-9);
    }

    #[test]
    fn misses_and_outliers_follow_their_probabilities() {
        let mut scenario = Scenario::paper(0.0);
        scenario.end_time = 200.0;
        scenario.noise.miss_probability = 0.1;
        scenario.noise.outlier_probability = 0.05;
        scenario.noise.outlier_min_excess = 0.0;
        scenario.noise.outlier_max_excess = 0.5;
        scenario.noise.range_sigma = 0.0;
        let (mut total, mut missed, mut long) = (0, 0, 0);
        for firing in scenario.simulate(3).unwrap() {
            let t = &scenario.transmitters[firing.event.transmitter()];
            for (j, d) in firing.event.ranges().iter().enumerate() {
                total += 1;
                match d {
                    None => missed += 1,
                    Some(d) => {
                        let r = scenario.body.receiver_position(&firing.truth.pose, j);
                        if *d > (r - t.position).norm() + 1e-9 {
                            long += 1;
                        }
                    }
                }
            }
        }
        // 16,004 draws: binomial standard errors ≈ 0.24 % and 0.17 %.
        let miss_rate = f64::from(missed) / f64::from(total);
        let outlier_rate = f64::from(long) / f64::from(total - missed);
        assert!((miss_rate - 0.1).abs() < 0.012, "{miss_rate}");
        assert!((outlier_rate - 0.05).abs() < 0.009, "{outlier_rate}");
    }

    #[test]
    fn invalid_settings_are_rejected() {
        let mut s = Scenario::paper(1.0);
        s.firing_interval = 0.0;
        assert!(matches!(
            s.simulate(1),
            Err(Error::InvalidSetting {
                name: "firing_interval",
                ..
            })
        ));
        let mut s = Scenario::paper(1.0);
        s.noise.miss_probability = 1.5;
        assert!(s.simulate(1).is_err());
        let mut s = Scenario::paper(1.0);
        s.transmitters.clear();
        assert!(s.simulate(1).is_err());
        let mut s = Scenario::paper(f64::NAN);
        s.end_time = 5.0;
        assert!(s.simulate(1).is_err());
    }
}
