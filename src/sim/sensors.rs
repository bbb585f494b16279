//! The robot's own sensors as the simulator makes them: a gyro and wheel
//! odometry, sampled from the true motion with noise, bias and scale
//! errors, merged with the firings into one time-ordered input stream.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::motion_sensors::{SimulatedBarometer, SimulatedGyro, SimulatedOdometry};
use super::scenario::{Scenario, SimulatedFiring};
use super::trajectory::MotionState;
use crate::error::Result;
use crate::estimator::{Estimator, PoseEstimate};
use crate::geometry::wrap_angle;
use crate::input::{Gyro, Height, Input, Odometry};
use crate::settings::Settings;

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
        rng.set_stream(7);
        if let Some(barometer) = &self.sensors.barometer {
            self.barometer_samples(barometer, &mut rng, &mut inputs)?;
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
                input: Input::Gyro(Gyro::new(
                    t,
                    (1.0 + gyro.scale) * yaw_rate + bias + white * noise,
                )?),
                delivered: t + gyro.latency,
                truth: self.trajectory.state_at(t),
            });
        }
        Ok(())
    }

    fn barometer_samples(
        &self,
        barometer: &SimulatedBarometer,
        rng: &mut ChaCha8Rng,
        inputs: &mut Vec<SimulatedInput>,
    ) -> Result<()> {
        let dt = 1.0 / barometer.rate;
        let mut bias = barometer.initial_bias;
        for t in self.sample_times(barometer.rate) {
            let truth = self.trajectory.state_at(t);
            let (noise, walk): (f64, f64) =
                (StandardNormal.sample(rng), StandardNormal.sample(rng));
            bias += barometer.bias_drift * dt.sqrt() * walk;
            let height = truth.pose.position.z + bias + barometer.sigma * noise;
            inputs.push(SimulatedInput {
                input: Input::Height(Height::new(t, height)?),
                delivered: t + barometer.latency,
                truth,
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
