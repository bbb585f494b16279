//! The `[simulation]` section: a trajectory and noise that make a setup a
//! complete scenario for the simulator (feature `sim`).

use serde::{Deserialize, Serialize};

use super::Setup;
#[cfg(feature = "sim")]
use super::{Medium, point};
#[cfg(feature = "sim")]
use crate::error::Result;
#[cfg(feature = "sim")]
use crate::geometry::Pose;
#[cfg(feature = "sim")]
use crate::sim::{FiringTiming, RangeNoise, Scenario, Stop, Trajectory, WaypointPath};

/// A simulated trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// Standing still.
    Still {
        /// Position, metres.
        position: [f64; 3],
        /// Heading, radians.
        heading_rad: f64,
    },
    /// Straight line at constant speed.
    Line {
        /// Start, metres.
        start: [f64; 3],
        /// End, metres.
        end: [f64; 3],
        /// Speed, m/s.
        speed_mps: f64,
    },
    /// Circular arc.
    Arc {
        /// Start position, metres.
        start: [f64; 3],
        /// Start heading, radians.
        heading_rad: f64,
        /// Speed, m/s.
        speed_mps: f64,
        /// Yaw rate, rad/s.
        yaw_rate_radps: f64,
    },
    /// Straight segments through waypoints.
    Waypoints {
        /// Points, metres.
        points: Vec<[f64; 3]>,
        /// Speed of each segment, m/s.
        speeds_mps: Vec<f64>,
    },
}

impl TrajectorySpec {
    /// The simulator's trajectory (feature `sim`).
    ///
    /// # Errors
    /// As [`WaypointPath::new`].
    #[cfg(feature = "sim")]
    pub fn trajectory(&self) -> Result<Trajectory> {
        Ok(match self {
            TrajectorySpec::Still {
                position,
                heading_rad,
            } => Trajectory::Still(Pose {
                position: point(position),
                heading: *heading_rad,
            }),
            TrajectorySpec::Line {
                start,
                end,
                speed_mps,
            } => Trajectory::Line {
                start: point(start),
                end: point(end),
                speed: *speed_mps,
            },
            TrajectorySpec::Arc {
                start,
                heading_rad,
                speed_mps,
                yaw_rate_radps,
            } => Trajectory::Arc {
                start: Pose {
                    position: point(start),
                    heading: *heading_rad,
                },
                speed: *speed_mps,
                yaw_rate: *yaw_rate_radps,
            },
            TrajectorySpec::Waypoints { points, speeds_mps } => Trajectory::Waypoints(
                WaypointPath::new(points.iter().map(point).collect(), speeds_mps.clone())?,
            ),
        })
    }
}

/// A simulation: makes a setup a complete scenario. Every field may be
/// left out (the defaults below: a 10 s stationary run with the paper's
/// range noise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSpec {
    /// The body's motion (starting at t = 0). Default: still at the origin.
    pub trajectory: TrajectorySpec,
    /// Length of the run after the hold, seconds. Default 10.
    pub duration_s: f64,
    /// Stationary hold before the motion, seconds. Default 1.
    pub hold_s: f64,
    /// Gaussian range noise, metres. Default 0.006.
    pub range_sigma_m: f64,
    /// Probability of a missed arrival. Default 0.
    pub miss_probability: f64,
    /// Probability of an echo outlier (0.3–3 m too long). Default 0.
    pub outlier_probability: f64,
    /// Per-pair slowly wandering range error, metres. Default 0.
    pub correlated_sigma_m: f64,
    /// Its correlation time, seconds. Default 1.
    pub correlation_time_s: f64,
    /// Constant sideslip (course minus heading), radians. Default 0.
    pub sideslip_rad: f64,
    /// Stops on the way, each `[at_s, duration_s]` on the run's clock, in
    /// time order: the body halts where it is and goes on along its
    /// trajectory afterwards. Default none.
    pub stops_s: Vec<[f64; 2]>,
    /// All transmitters fire at once each interval (epochs of simultaneous
    /// ranges). Default false.
    pub simultaneous: bool,
    /// Firing-interval jitter (uniform ±), seconds. Default 0.
    pub jitter_s: f64,
    /// Probability that an interval stalls. Default 0.
    pub stall_probability: f64,
    /// Stall length, seconds. Default 0.
    pub stall_s: f64,
    /// The simulated air's temperature at t = 0, °C, when it differs from
    /// the `[air]` section's (which the ranging then assumes): ranges are
    /// scaled by the ratio of the two speeds of sound. Default: as `[air]`.
    pub air_temperature_c: Option<f64>,
    /// The simulated air warming (cooling if negative), kelvin per minute.
    /// Default 0.
    pub temperature_ramp_k_per_min: f64,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        Self {
            trajectory: TrajectorySpec::Still {
                position: [0.0; 3],
                heading_rad: 0.0,
            },
            duration_s: 10.0,
            hold_s: 1.0,
            range_sigma_m: 0.006,
            miss_probability: 0.0,
            outlier_probability: 0.0,
            correlated_sigma_m: 0.0,
            correlation_time_s: 1.0,
            sideslip_rad: 0.0,
            stops_s: Vec::new(),
            simultaneous: false,
            jitter_s: 0.0,
            stall_probability: 0.0,
            stall_s: 0.0,
            air_temperature_c: None,
            temperature_ramp_k_per_min: 0.0,
        }
    }
}

impl Setup {
    /// The simulation scenario, if the setup has a `[simulation]` section
    /// (feature `sim`).
    ///
    /// # Errors
    /// Invalid trajectory or noise settings.
    #[cfg(feature = "sim")]
    pub fn scenario(&self) -> Result<Option<Scenario>> {
        self.simulation
            .as_ref()
            .map(|sim| self.scenario_from(sim))
            .transpose()
    }

    #[cfg(feature = "sim")]
    pub(super) fn scenario_from(&self, sim: &SimulationSpec) -> Result<Scenario> {
        let trajectory = sim.trajectory.trajectory()?;
        let trajectory = if sim.stops_s.is_empty() {
            trajectory
        } else {
            Trajectory::Pausing {
                path: Box::new(trajectory),
                stops: sim
                    .stops_s
                    .iter()
                    .map(|&[at, duration]| Stop { at, duration })
                    .collect(),
            }
        };
        trajectory.validate()?;
        let trajectory = if sim.sideslip_rad == 0.0 {
            trajectory
        } else {
            Trajectory::Slipping {
                path: Box::new(trajectory),
                sideslip: sim.sideslip_rad,
            }
        };
        let noise = RangeNoise {
            range_sigma: sim.range_sigma_m,
            miss_probability: sim.miss_probability,
            outlier_probability: sim.outlier_probability,
            correlated_sigma: sim.correlated_sigma_m,
            correlation_time: sim.correlation_time_s,
            ..RangeNoise::paper()
        };
        let assumed = self.propagation_speed()?;
        let mut scenario = Scenario {
            transmitters: self.transmitters(),
            body: self.body()?,
            trajectory,
            firing_interval: self.firing_interval_s,
            start_time: -sim.hold_s,
            end_time: sim.duration_s,
            speed_of_sound: assumed,
            noise,
            simultaneous: sim.simultaneous,
            timing: FiringTiming {
                jitter: sim.jitter_s,
                stall_probability: sim.stall_probability,
                stall: sim.stall_s,
            },
            ..Scenario::paper(0.0)
        };
        if self.medium == Medium::Ultrasound {
            if let Some(air) = sim.air_temperature_c {
                let true_speed = crate::ranging::speed_of_sound(air)?;
                scenario.speed_of_sound = true_speed;
                scenario.noise.alpha = assumed / true_speed;
            }
            scenario = scenario.with_temperature_ramp(sim.temperature_ramp_k_per_min / 60.0);
        }
        scenario.sensors.gyro = self.sensors.gyro.map(|g| g.simulated());
        scenario.sensors.odometry = self.sensors.odometry.map(|o| o.simulated());
        scenario.sensors.barometer = self.sensors.barometer.map(|b| b.simulated());
        Ok(scenario)
    }
}
