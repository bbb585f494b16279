//! The hard cases of a real start: air not as configured, changing air, a
//! robot lifted and put down elsewhere, arrivals lost in a turn, echoes, one
//! receiver, a start while moving. Each is a [`Scenario`] the tests and the
//! `robustness` example run, and [`ErrorTrace`] scores an estimator on it
//! over time (how fast it settles, not only how well on average).

use nalgebra::{Point3, Vector3};

use super::scenario::{Dropout, Scenario};
use super::trajectory::Trajectory;
use crate::error::Result;
use crate::estimator::Estimator;
use crate::geometry::{Body, Pose, wrap_angle};
use crate::input::Input;

/// The paper's scenario with a body of one receiver at its reference point
/// (a ranging tag).
#[must_use]
pub fn one_receiver(mut scenario: Scenario) -> Scenario {
    scenario.body = Body::from_offsets(&[Vector3::zeros()]).expect("one finite offset is a body");
    scenario
}

/// A robot standing at the middle of the paper's room, lifted at `at`
/// seconds and put down `distance` metres away along x.
#[must_use]
pub fn kidnap(distance: f64, at: f64) -> Scenario {
    let mut scenario = Scenario::paper(0.0);
    scenario.trajectory = Trajectory::Kidnapped {
        path: Box::new(Trajectory::Still(Pose::new(2.0, 2.5, 0.0, 0.3))),
        at,
        offset: Vector3::new(distance, 0.0, 0.0),
    };
    scenario.end_time = at + 3.0;
    scenario
}

/// A turn on a circle at 0.5 m/s and 0.5 rad/s about the middle of the
/// paper's room, with no arrivals for `duration` seconds from `at`.
#[must_use]
pub fn dropout_in_turn(at: f64, duration: f64) -> Scenario {
    let mut scenario = Scenario::paper(0.0);
    // Radius 1 m about (2.5, 2.5): start at (3.5, 2.5) heading +y.
    scenario.trajectory = Trajectory::Arc {
        start: Pose::new(3.5, 2.5, 0.0, std::f64::consts::FRAC_PI_2),
        speed: 0.5,
        yaw_rate: 0.5,
    };
    scenario.noise.dropout = Some(Dropout {
        start: at,
        duration,
    });
    scenario.end_time = at + duration + 3.0;
    scenario
}

/// A slow loop (0.3 m/s, radius 1.2 m) about the middle of the paper's room
/// for `duration` seconds while the air warms by `kelvin_per_minute`.
#[must_use]
pub fn temperature_ramp(kelvin_per_minute: f64, duration: f64) -> Scenario {
    let mut scenario = Scenario::paper(0.0);
    scenario.trajectory = Trajectory::Arc {
        start: Pose::new(3.7, 2.5, 0.0, std::f64::consts::FRAC_PI_2),
        speed: 0.3,
        yaw_rate: 0.25,
    };
    scenario.end_time = duration;
    scenario.with_temperature_ramp(kelvin_per_minute / 60.0)
}

/// The paper's run at `speed` m/s with no stationary hold: the first
/// firing finds the robot already moving at (1, 1, 0).
#[must_use]
pub fn moving_start(speed: f64) -> Scenario {
    let mut scenario = Scenario::paper(speed);
    scenario.trajectory = Trajectory::Line {
        start: Point3::new(0.8, 0.8, 0.0),
        end: Point3::new(4.0, 4.0, 0.0),
        speed,
    };
    scenario.start_time = 0.05;
    scenario.end_time = scenario.trajectory.end_time().unwrap_or(5.0);
    scenario
}

/// One estimate against the truth at its time.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TracePoint {
    /// The estimate's time, seconds.
    pub time: f64,
    /// 3-D position error, metres.
    pub position_error: f64,
    /// Height error (estimate minus truth), metres.
    #[cfg_attr(feature = "serde", serde(default))]
    pub height_error: f64,
    /// Heading error, radians, wrapped.
    pub heading_error: f64,
    /// The estimate's heading variance, rad², if it has a covariance.
    pub heading_variance: Option<f64>,
    /// NEES of (x, y, z, ψ), if the estimate has a positive-definite
    /// covariance.
    pub nees: Option<f64>,
}

/// An estimator's errors over one run, estimate by estimate, and the number
/// of firings it saw.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ErrorTrace {
    /// Every estimate's errors, in time order.
    pub points: Vec<TracePoint>,
    /// Firings fed to the estimator.
    pub firings: usize,
}

impl ErrorTrace {
    /// Runs `estimator` over `scenario`'s seeded run, one estimate per
    /// firing that gives one.
    ///
    /// # Errors
    /// Those of the simulation and the estimator.
    pub fn run(scenario: &Scenario, seed: u64, estimator: &mut impl Estimator) -> Result<Self> {
        let mut trace = Self::default();
        for input in scenario.inputs(seed)? {
            let ranges = matches!(input.input, Input::Ranges(_));
            trace.firings += usize::from(ranges);
            // Estimates are scored at the firings (the sensors' own
            // estimates come between them).
            if let Some(estimate) = input.feed(estimator)?.filter(|_| ranges) {
                let truth = scenario.trajectory.state_at(estimate.time).pose;
                let d = estimate.pose.position - truth.position;
                let dpsi = wrap_angle(estimate.pose.heading - truth.heading);
                let e = nalgebra::Vector4::new(d.x, d.y, d.z, dpsi);
                let nees = estimate
                    .covariance
                    .and_then(|p| p.cholesky())
                    .map(|c| e.dot(&c.solve(&e)));
                trace.points.push(TracePoint {
                    time: estimate.time,
                    position_error: d.norm(),
                    height_error: d.z,
                    heading_error: dpsi,
                    heading_variance: estimate.covariance.map(|p| p[(3, 3)]),
                    nees,
                });
            }
        }
        Ok(trace)
    }

    /// One trace per seed of `seeds`, each of a fresh estimator from
    /// `make`.
    ///
    /// # Errors
    /// Those of `make`, the simulation and the estimator.
    pub fn runs<E: Estimator>(
        scenario: &Scenario,
        seeds: impl IntoIterator<Item = u64>,
        make: impl Fn() -> Result<E>,
    ) -> Result<Vec<Self>> {
        seeds
            .into_iter()
            .map(|seed| Self::run(scenario, seed, &mut make()?))
            .collect()
    }

    /// The estimates from `from` to `to` seconds.
    pub fn between(&self, from: f64, to: f64) -> impl Iterator<Item = &TracePoint> {
        self.points
            .iter()
            .filter(move |p| p.time >= from && p.time < to)
    }

    /// RMS position error from `from` to `to` seconds, metres; `None`
    /// without estimates there.
    #[must_use]
    pub fn position_rms(&self, from: f64, to: f64) -> Option<f64> {
        rms(self.between(from, to).map(|p| p.position_error))
    }

    /// RMS height error from `from` to `to` seconds, metres.
    #[must_use]
    pub fn height_rms(&self, from: f64, to: f64) -> Option<f64> {
        rms(self.between(from, to).map(|p| p.height_error))
    }

    /// RMS heading error from `from` to `to` seconds, radians.
    #[must_use]
    pub fn heading_rms(&self, from: f64, to: f64) -> Option<f64> {
        rms(self.between(from, to).map(|p| p.heading_error))
    }

    /// Mean NEES of (x, y, z, ψ) from `from` to `to` seconds.
    #[must_use]
    pub fn mean_nees(&self, from: f64, to: f64) -> Option<f64> {
        mean(self.between(from, to).filter_map(|p| p.nees))
    }

    /// Mean heading NEES from `from` to `to` seconds.
    #[must_use]
    pub fn heading_nees(&self, from: f64, to: f64) -> Option<f64> {
        mean(
            self.between(from, to)
                .filter_map(|p| p.heading_variance.map(|v| p.heading_error.powi(2) / v)),
        )
    }

    /// The position error of the last estimate at or before `time`.
    #[must_use]
    pub fn error_at(&self, time: f64) -> Option<f64> {
        self.points
            .iter()
            .take_while(|p| p.time <= time)
            .last()
            .map(|p| p.position_error)
    }

    /// Seconds after `from` until the estimates settle: the first estimate
    /// from which the RMS position error over the next `window` seconds is
    /// below `threshold` metres; `None` if that never happens.
    #[must_use]
    pub fn settling_time(&self, from: f64, threshold: f64, window: f64) -> Option<f64> {
        self.points
            .iter()
            .filter(|p| p.time >= from)
            .find(|p| {
                self.position_rms(p.time, p.time + window)
                    .is_some_and(|rms| rms < threshold)
            })
            .map(|p| p.time - from)
    }
}

/// The mean of `f` over the traces that have a value for it; `None` if
/// none has.
pub fn mean_over(traces: &[ErrorTrace], f: impl Fn(&ErrorTrace) -> Option<f64>) -> Option<f64> {
    mean(traces.iter().filter_map(f))
}

fn rms(values: impl Iterator<Item = f64>) -> Option<f64> {
    mean(values.map(|v| v * v)).map(f64::sqrt)
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_is_a_valid_scenario() {
        for scenario in [
            one_receiver(Scenario::paper(0.5)),
            kidnap(1.0, 2.0),
            dropout_in_turn(2.0, 2.0),
            temperature_ramp(5.0, 60.0),
            moving_start(1.0),
        ] {
            scenario.validate().unwrap();
        }
    }

    #[test]
    fn kidnap_moves_the_truth_and_dropout_empties_events() {
        let s = kidnap(1.0, 2.0);
        let before = s.trajectory.state_at(1.99).pose.position;
        let after = s.trajectory.state_at(2.0).pose.position;
        assert!(((after - before).norm() - 1.0).abs() < 1e-12);
        let s = dropout_in_turn(2.0, 2.0);
        for firing in s.simulate(1).unwrap() {
            let t = firing.event.emitted_at();
            let heard = firing.event.ranges().iter().any(Option::is_some);
            assert_eq!(heard, !(2.0..4.0).contains(&t), "at {t}");
        }
    }

    #[test]
    fn a_ramp_changes_alpha_at_the_rate_of_the_air() {
        // 5 K/min at 20 °C (343.21 m/s is 19.99 °C): c changes by
        // c/(2·293.15) per kelvin, so α by −α/(2·293.15).
        let s = temperature_ramp(5.0, 60.0);
        let per_second = 5.0 / 60.0 / (2.0 * 293.15);
        assert!((s.noise.alpha_rate / -per_second - 1.0).abs() < 1e-4);
    }

    #[test]
    fn settling_time_is_after_the_last_large_error() {
        let point = |time, e| TracePoint {
            time,
            position_error: e,
            height_error: 0.0,
            heading_error: 0.0,
            heading_variance: None,
            nees: None,
        };
        let trace = ErrorTrace {
            points: vec![
                point(0.0, 1.0),
                point(1.0, 0.001),
                point(2.0, 0.5),
                point(3.0, 0.001),
            ],
            firings: 4,
        };
        assert_eq!(trace.settling_time(0.0, 0.01, 0.5), Some(1.0));
        assert_eq!(trace.settling_time(0.0, 0.01, 1.5), Some(3.0));
        assert_eq!(trace.settling_time(2.5, 0.01, 1.0), Some(0.5));
        assert_eq!(trace.error_at(1.5), Some(0.001));
    }
}
