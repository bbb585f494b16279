//! The robot's own sensors as the simulator makes them: a gyro and wheel
//! odometry, sampled from the true motion with noise, bias and scale
//! errors, merged with the firings into one time-ordered input stream.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::scenario::{Scenario, SimulatedFiring};
use super::trajectory::MotionState;
use crate::error::{Error, Result};
use crate::estimator::{Estimator, PoseEstimate};
use crate::geometry::wrap_angle;
use crate::input::{Gyro, Input, Odometry};
use crate::settings::{Settings, positive};

/// A simulated gyro: the mean yaw rate over each sample interval, plus a
/// bias that starts at `initial_bias` and walks, plus white noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimulatedGyro {
    /// Samples per second, Hz.
    pub rate: f64,
    /// White rate noise density, rad/s/√Hz.
    pub noise_density: f64,
    /// The bias at the first sample, rad/s.
    pub initial_bias: f64,
    /// The bias's random walk, rad/s/√s.
    pub bias_drift: f64,
    /// How long after its time stamp a sample reaches the estimator, s.
    pub latency: f64,
}

impl Default for SimulatedGyro {
    /// 100 Hz, 0.005 rad/s/√Hz, 0.5 °/s of bias drifting by 1e-4 rad/s/√s,
    /// no latency.
    fn default() -> Self {
        Self {
            rate: 100.0,
            noise_density: 0.005,
            initial_bias: 0.5f64.to_radians(),
            bias_drift: 1e-4,
            latency: 0.0,
        }
    }
}

/// Simulated wheel odometry: the mean speed along the heading and the mean
/// yaw rate over each sample interval, each scaled by its error, plus white
/// noise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SimulatedOdometry {
    /// Readings per second, Hz.
    pub rate: f64,
    /// Speed noise per reading, m/s.
    pub speed_sigma: f64,
    /// Yaw-rate noise per reading, rad/s.
    pub yaw_rate_sigma: f64,
    /// The speed's scale error (0.02: the wheels read 2 % fast).
    pub speed_scale: f64,
    /// The yaw rate's scale error.
    pub yaw_rate_scale: f64,
    /// How long after its time stamp a reading reaches the estimator, s.
    pub latency: f64,
}

impl Default for SimulatedOdometry {
    /// 50 Hz, the paper's 5 mm/s of speed noise (eq. 15), 0.02 rad/s of
    /// yaw-rate noise, 2 % and 10 % scale errors, no latency.
    fn default() -> Self {
        Self {
            rate: 50.0,
            speed_sigma: 0.005,
            yaw_rate_sigma: 0.02,
            speed_scale: 0.02,
            yaw_rate_scale: 0.1,
            latency: 0.0,
        }
    }
}

/// The robot's own sensors in a scenario; none by default.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MotionSensors {
    /// A gyro.
    pub gyro: Option<SimulatedGyro>,
    /// Wheel odometry.
    pub odometry: Option<SimulatedOdometry>,
    /// How late the ranging front end delivers each firing after its last
    /// burst arrived, seconds (the other sensors' latencies are their own).
    #[cfg_attr(feature = "serde", serde(default))]
    pub range_latency: f64,
    /// The probability that a firing is delivered after the next one.
    #[cfg_attr(feature = "serde", serde(default))]
    pub out_of_order: f64,
}

impl Settings for MotionSensors {
    fn validate(&self) -> Result<()> {
        if let Some(g) = &self.gyro {
            positive("gyro.rate", g.rate)?;
            positive("gyro.noise_density", g.noise_density)?;
            finite_non_negative("gyro.bias_drift", g.bias_drift)?;
            finite_non_negative("gyro.latency", g.latency)?;
            if !g.initial_bias.is_finite() {
                return Err(Error::InvalidSetting {
                    name: "gyro.initial_bias",
                    value: g.initial_bias,
                });
            }
        }
        if let Some(o) = &self.odometry {
            positive("odometry.rate", o.rate)?;
            positive("odometry.speed_sigma", o.speed_sigma)?;
            positive("odometry.yaw_rate_sigma", o.yaw_rate_sigma)?;
            finite_non_negative("odometry.latency", o.latency)?;
            for (name, scale) in [
                ("odometry.speed_scale", o.speed_scale),
                ("odometry.yaw_rate_scale", o.yaw_rate_scale),
            ] {
                if !(scale.is_finite() && scale > -1.0) {
                    return Err(Error::InvalidSetting { name, value: scale });
                }
            }
        }
        finite_non_negative("range_latency", self.range_latency)?;
        if !(0.0..=1.0).contains(&self.out_of_order) {
            return Err(Error::InvalidSetting {
                name: "out_of_order",
                value: self.out_of_order,
            });
        }
        Ok(())
    }
}

fn finite_non_negative(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}

/// One input of a simulated run, as the estimator receives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulatedInput {
    /// The input.
    pub input: Input,
    /// When it reaches the estimator, seconds (its time plus any latency).
    pub delivered: f64,
    /// True motion at the input's time.
    pub truth: MotionState,
}

impl SimulatedInput {
    /// Pushes the input to `estimator` if it fuses this kind; `None` for an
    /// input it does not take. Returns what the input gave.
    ///
    /// # Errors
    /// The estimator's.
    pub fn feed(&self, estimator: &mut (impl Estimator + ?Sized)) -> Result<Option<PoseEstimate>> {
        if estimator.accepts(self.input.kind()) {
            estimator.push(&self.input)
        } else {
            Ok(None)
        }
    }
}

impl Scenario {
    /// Every input of the run with `seed`, in the order an estimator
    /// receives them: each firing's virtual-sensor reading and ranges (as
    /// [`simulate`](Self::simulate) makes them), and the samples of
    /// [`sensors`](Self::sensors), from their own random streams (so adding
    /// sensors leaves the ranges as they were).
    ///
    /// # Errors
    /// Invalid scenario or sensor settings.
    pub fn inputs(&self, seed: u64) -> Result<Vec<SimulatedInput>> {
        self.sensors.validate()?;
        let mut inputs = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(6);
        for firing in self.simulate(seed)? {
            let mut latency = self.sensors.range_latency;
            if self.sensors.out_of_order > 0.0 && rng.random::<f64>() < self.sensors.out_of_order {
                // Held up past the next firing.
                latency += 1.5 * self.firing_interval;
            }
            push_firing(&mut inputs, &firing, self.speed_of_sound, latency);
        }
        rng.set_stream(4);
        if let Some(gyro) = &self.sensors.gyro {
            self.gyro_samples(gyro, &mut rng, &mut inputs)?;
        }
        rng.set_stream(5);
        if let Some(odometry) = &self.sensors.odometry {
            self.odometry_samples(odometry, &mut rng, &mut inputs)?;
        }
        // Stable: a firing's reading stays before its ranges.
        inputs.sort_by(|a, b| a.delivered.total_cmp(&b.delivered));
        Ok(inputs)
    }

    /// The sample times from the first firing to the last, `1/rate` apart.
    fn sample_times(&self, rate: f64) -> impl Iterator<Item = f64> + '_ {
        let dt = 1.0 / rate;
        let count = ((self.end_time - self.start_time) * rate).floor().max(0.0) as usize;
        (1..=count.min(super::MAX_FIRINGS)).map(move |k| self.start_time + k as f64 * dt)
    }

    /// The true mean speed along the heading and mean yaw rate over the
    /// `dt` seconds before `t` (what an integrating sensor reports).
    fn mean_rates(&self, t: f64, dt: f64) -> (f64, f64) {
        let (now, before) = (
            self.trajectory.state_at(t).pose,
            self.trajectory.state_at(t - dt).pose,
        );
        let turn = wrap_angle(now.heading - before.heading);
        let middle = before.heading + 0.5 * turn;
        let moved = now.position - before.position;
        let along = moved.x * middle.cos() + moved.y * middle.sin();
        (along / dt, turn / dt)
    }

    fn gyro_samples(
        &self,
        gyro: &SimulatedGyro,
        rng: &mut ChaCha8Rng,
        inputs: &mut Vec<SimulatedInput>,
    ) -> Result<()> {
        let dt = 1.0 / gyro.rate;
        let white = gyro.noise_density * gyro.rate.sqrt();
        let mut bias = gyro.initial_bias;
        for t in self.sample_times(gyro.rate) {
            let (_, yaw_rate) = self.mean_rates(t, dt);
            let noise: f64 = StandardNormal.sample(rng);
            let walk: f64 = StandardNormal.sample(rng);
            bias += gyro.bias_drift * dt.sqrt() * walk;
            inputs.push(SimulatedInput {
                input: Input::Gyro(Gyro::new(t, yaw_rate + bias + white * noise)?),
                delivered: t + gyro.latency,
                truth: self.trajectory.state_at(t),
            });
        }
        Ok(())
    }

    fn odometry_samples(
        &self,
        odometry: &SimulatedOdometry,
        rng: &mut ChaCha8Rng,
        inputs: &mut Vec<SimulatedInput>,
    ) -> Result<()> {
        let dt = 1.0 / odometry.rate;
        for t in self.sample_times(odometry.rate) {
            let (speed, yaw_rate) = self.mean_rates(t, dt);
            let (a, b): (f64, f64) = (StandardNormal.sample(rng), StandardNormal.sample(rng));
            let reading = Odometry::new(
                t,
                (1.0 + odometry.speed_scale) * speed + odometry.speed_sigma * a,
                (1.0 + odometry.yaw_rate_scale) * yaw_rate + odometry.yaw_rate_sigma * b,
            )?;
            inputs.push(SimulatedInput {
                input: Input::Odometry(reading),
                delivered: t + odometry.latency,
                truth: self.trajectory.state_at(t),
            });
        }
        Ok(())
    }
}

/// A firing's inputs: its virtual-sensor reading, then its ranges, both
/// delivered `latency` after the last of its bursts has arrived (a ranging
/// front end reports a firing once it has heard it).
fn push_firing(
    inputs: &mut Vec<SimulatedInput>,
    firing: &SimulatedFiring,
    speed_of_sound: f64,
    latency: f64,
) {
    let time = firing.event.emitted_at();
    let longest = firing
        .event
        .ranges()
        .iter()
        .flatten()
        .fold(0.0, |a: f64, &d| a.max(d));
    let delivered = time + longest / speed_of_sound + latency;
    for input in [
        Input::Pose {
            time,
            reading: firing.reading,
        },
        Input::Ranges(firing.event),
    ] {
        inputs.push(SimulatedInput {
            input,
            delivered,
            truth: firing.truth,
        });
    }
}
