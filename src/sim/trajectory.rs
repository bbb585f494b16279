//! How the simulated robot moves.

use nalgebra::{Point3, Vector3};

use crate::error::{Error, Result};
use crate::geometry::{Pose, wrap_angle};

/// The true motion of the body at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MotionState {
    /// Pose of the reference point.
    pub pose: Pose,
    /// Speed along the heading, m/s.
    pub speed: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
}

/// A body trajectory. Time `t` is in seconds; before `t = 0` every
/// trajectory holds its start pose at rest (the paper's stationary start).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Trajectory {
    /// Standing still at a pose.
    Still(Pose),
    /// A straight line from `start` to `end` at constant `speed` (m/s),
    /// heading along the line; it stops at `end`. The paper's run is
    /// (1, 1, 0) m to (4, 4, 0) m at 45° (docs/maths.md §7.1).
    Line {
        /// Start point, metres.
        start: Point3<f64>,
        /// End point, metres.
        end: Point3<f64>,
        /// Speed, m/s.
        speed: f64,
    },
    /// A circular arc (or turn on the spot) at constant speed and yaw rate.
    Arc {
        /// Start pose.
        start: Pose,
        /// Speed, m/s.
        speed: f64,
        /// Yaw rate, rad/s (positive turns left).
        yaw_rate: f64,
    },
    /// Straight segments through waypoints, each at its own speed.
    Waypoints(WaypointPath),
    /// A straight line along the start heading, from `speed` m/s changing
    /// at a constant `acceleration` (m/s²); a deceleration stops the body
    /// where its speed reaches zero.
    Accelerating {
        /// Start pose.
        start: Pose,
        /// Speed at the start of the motion, m/s.
        speed: f64,
        /// Longitudinal acceleration, m/s² (negative slows down).
        acceleration: f64,
    },
    /// Another trajectory driven with a constant sideslip: the body's
    /// heading is the path's course minus `sideslip` radians (a pushed
    /// trolley or slipping wheels), position and speed unchanged.
    Slipping {
        /// The path the reference point follows.
        path: Box<Trajectory>,
        /// Course minus heading, radians.
        sideslip: f64,
    },
    /// Another trajectory, with the body lifted and put down elsewhere at
    /// time `at` (a kidnapped robot): from then on every position is moved
    /// by `offset`.
    Kidnapped {
        /// The motion before and (displaced) after the kidnap.
        path: Box<Trajectory>,
        /// When the body is moved, seconds.
        at: f64,
        /// Displacement, metres.
        offset: Vector3<f64>,
    },
    /// Another trajectory with stops: at each [`Stop`] the body halts where
    /// it is, with the heading it has, and goes on along `path` from the
    /// same place when the stop ends (a trolley left standing).
    Pausing {
        /// The motion between the stops.
        path: Box<Trajectory>,
        /// The stops, in time order and not overlapping.
        stops: Vec<Stop>,
    },
}

/// A stop of [`Trajectory::Pausing`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Stop {
    /// When the body halts, seconds on the run's clock.
    pub at: f64,
    /// How long it stands, seconds.
    pub duration: f64,
}

impl Stop {
    /// Whether the body stands at time `t`.
    #[must_use]
    pub fn covers(&self, t: f64) -> bool {
        t >= self.at && t < self.at + self.duration
    }
}

/// A path through waypoints with one speed per segment. Built by
/// [`WaypointPath::new`], which checks it.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "PathRecord", into = "PathRecord")
)]
pub struct WaypointPath {
    points: Vec<Point3<f64>>,
    speeds: Vec<f64>,
    /// Time at which each waypoint is reached; `arrival[0] = 0`.
    arrival: Vec<f64>,
}

impl WaypointPath {
    /// A path through `points` (at least two), travelling segment `i` at
    /// `speeds[i]` m/s.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] unless `speeds.len() == points.len() − 1`;
    /// [`Error::TooFewTransmitters`] (required 2) for fewer than two points;
    /// [`Error::InvalidSetting`] for a non-positive or non-finite speed or a
    /// zero-length segment; [`Error::NonFiniteCoordinate`] for a bad point.
    pub fn new(points: Vec<Point3<f64>>, speeds: Vec<f64>) -> Result<Self> {
        if points.len() < 2 {
            return Err(Error::TooFewTransmitters {
                required: 2,
                found: points.len(),
            });
        }
        if speeds.len() + 1 != points.len() {
            return Err(Error::LengthMismatch {
                expected: points.len() - 1,
                found: speeds.len(),
            });
        }
        if let Some(index) = points
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(Error::NonFiniteCoordinate { index });
        }
        let mut arrival = Vec::with_capacity(points.len());
        arrival.push(0.0);
        for (pair, &speed) in points.windows(2).zip(&speeds) {
            let length = (pair[1] - pair[0]).norm();
            if !(speed.is_finite() && speed > 0.0) {
                return Err(Error::InvalidSetting {
                    name: "speed",
                    value: speed,
                });
            }
            if length == 0.0 {
                return Err(Error::InvalidSetting {
                    name: "segment_length",
                    value: 0.0,
                });
            }
            let last = arrival[arrival.len() - 1];
            arrival.push(last + length / speed);
        }
        Ok(Self {
            points,
            speeds,
            arrival,
        })
    }

    fn state_at(&self, t: f64) -> MotionState {
        let last = self.points.len() - 1;
        let total = self.arrival[last];
        let segment = if t <= 0.0 {
            0
        } else if t >= total {
            last - 1
        } else {
            self.arrival.partition_point(|&a| a <= t) - 1
        };
        let (a, b) = (self.points[segment], self.points[segment + 1]);
        let direction: Vector3<f64> = (b - a).normalize();
        let heading = direction.y.atan2(direction.x);
        let local = (t - self.arrival[segment])
            .clamp(0.0, self.arrival[segment + 1] - self.arrival[segment]);
        let moving = t > 0.0 && t < total;
        let speed = self.speeds[segment];
        MotionState {
            pose: Pose {
                position: a + direction * (speed * local),
                heading,
            },
            speed: if moving { speed } else { 0.0 },
            yaw_rate: 0.0,
        }
    }
}

impl Trajectory {
    /// The paper's straight run (docs/maths.md §7.1): (1, 1, 0) m to (4, 4, 0) m
    /// at `speed` m/s, heading 45°.
    #[must_use]
    pub fn paper_line(speed: f64) -> Self {
        Trajectory::Line {
            start: Point3::new(1.0, 1.0, 0.0),
            end: Point3::new(4.0, 4.0, 0.0),
            speed,
        }
    }

    /// Checks the trajectory's numbers.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a negative or non-finite speed or yaw
    /// rate, or a zero-length line; [`Error::NonFiniteCoordinate`] /
    /// [`Error::NonFiniteAngle`] for bad poses.
    pub fn validate(&self) -> Result<()> {
        let finite = |name: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(Error::InvalidSetting { name, value })
            }
        };
        match self {
            Trajectory::Still(pose) => check_pose(pose),
            Trajectory::Line { start, end, speed } => {
                let finite_point = |p: &Point3<f64>| p.coords.iter().all(|v| v.is_finite());
                if !(finite_point(start) && finite_point(end)) {
                    return Err(Error::NonFiniteCoordinate { index: 0 });
                }
                if start == end {
                    return Err(Error::InvalidSetting {
                        name: "line_length",
                        value: 0.0,
                    });
                }
                check_speed(*speed)
            }
            Trajectory::Arc {
                start,
                speed,
                yaw_rate,
            } => check_pose(start)
                .and(check_speed(*speed))
                .and(finite("yaw_rate", *yaw_rate)),
            Trajectory::Waypoints(_) => Ok(()),
            Trajectory::Accelerating {
                start,
                speed,
                acceleration,
            } => check_pose(start)
                .and(check_speed(*speed))
                .and(finite("acceleration", *acceleration)),
            Trajectory::Slipping { path, sideslip } => {
                if !sideslip.is_finite() {
                    return Err(Error::NonFiniteAngle(*sideslip));
                }
                path.validate()
            }
            Trajectory::Kidnapped { path, at, offset } => {
                finite("kidnap_time", *at)?;
                if !offset.iter().all(|v| v.is_finite()) {
                    return Err(Error::NonFiniteCoordinate { index: 0 });
                }
                path.validate()
            }
            Trajectory::Pausing { path, stops } => {
                let mut free_from = f64::NEG_INFINITY;
                for stop in stops {
                    finite("stop_time", stop.at)?;
                    if !(stop.duration.is_finite() && stop.duration > 0.0) {
                        return Err(Error::InvalidSetting {
                            name: "stop_duration",
                            value: stop.duration,
                        });
                    }
                    // Stops out of order or overlapping would make the
                    // path's clock run backwards.
                    if stop.at < free_from {
                        return Err(Error::InvalidSetting {
                            name: "stop_time",
                            value: stop.at,
                        });
                    }
                    free_from = stop.at + stop.duration;
                }
                path.validate()
            }
        }
    }

    /// Time at which the motion ends, seconds, if it does.
    #[must_use]
    pub fn end_time(&self) -> Option<f64> {
        match self {
            Trajectory::Line { start, end, speed } if *speed > 0.0 => {
                Some((end - start).norm() / speed)
            }
            Trajectory::Waypoints(path) => path.arrival.last().copied(),
            Trajectory::Slipping { path, .. } | Trajectory::Kidnapped { path, .. } => {
                path.end_time()
            }
            Trajectory::Pausing { path, stops } => {
                let end = path.end_time()?;
                // A stop counts if it begins before the path's end on the
                // run's clock, which the stops before it have delayed.
                let mut delayed = end;
                for stop in stops {
                    if stop.at < delayed {
                        delayed += stop.duration;
                    }
                }
                Some(delayed)
            }
            _ => None,
        }
    }

    /// The true motion at time `t` seconds.
    #[must_use]
    pub fn state_at(&self, t: f64) -> MotionState {
        match self {
            Trajectory::Still(pose) => MotionState {
                pose: *pose,
                speed: 0.0,
                yaw_rate: 0.0,
            },
            Trajectory::Line { start, end, speed } => line_state(start, end, *speed, t),
            Trajectory::Arc {
                start,
                speed,
                yaw_rate,
            } => arc_state(start, *speed, *yaw_rate, t),
            Trajectory::Waypoints(path) => path.state_at(t),
            Trajectory::Accelerating {
                start,
                speed,
                acceleration,
            } => accelerating_state(start, *speed, *acceleration, t),
            Trajectory::Slipping { path, sideslip } => {
                let mut state = path.state_at(t);
                state.pose.heading = wrap_angle(state.pose.heading - sideslip);
                state
            }
            Trajectory::Kidnapped { path, at, offset } => {
                let mut state = path.state_at(t);
                if t >= *at {
                    state.pose.position += offset;
                }
                state
            }
            Trajectory::Pausing { path, stops } => {
                let stood: f64 = stops
                    .iter()
                    .map(|stop| (t - stop.at).clamp(0.0, stop.duration))
                    .sum();
                let mut state = path.state_at(t - stood);
                if stops.iter().any(|stop| stop.covers(t)) {
                    state.speed = 0.0;
                    state.yaw_rate = 0.0;
                }
                state
            }
        }
    }
}

/// [`Trajectory::Line`] at `t`.
fn line_state(start: &Point3<f64>, end: &Point3<f64>, speed: f64, t: f64) -> MotionState {
    let length = (end - start).norm();
    let direction = (end - start) / length;
    let travelled = (speed * t.max(0.0)).min(length);
    let moving = t > 0.0 && travelled < length;
    MotionState {
        pose: Pose {
            position: start + direction * travelled,
            heading: direction.y.atan2(direction.x),
        },
        speed: if moving { speed } else { 0.0 },
        yaw_rate: 0.0,
    }
}

/// [`Trajectory::Arc`] at `t`: exact integration of constant speed and yaw
/// rate.
fn arc_state(start: &Pose, speed: f64, yaw_rate: f64, t: f64) -> MotionState {
    if t <= 0.0 {
        return MotionState {
            pose: *start,
            speed: 0.0,
            yaw_rate: 0.0,
        };
    }
    let heading = start.heading + yaw_rate * t;
    // Exact integration of constant speed and yaw rate.
    let (dx, dy) = if yaw_rate.abs() < 1e-9 {
        let (s, c) = start.heading.sin_cos();
        (speed * t * c, speed * t * s)
    } else {
        let r = speed / yaw_rate;
        (
            r * (heading.sin() - start.heading.sin()),
            r * (start.heading.cos() - heading.cos()),
        )
    };
    MotionState {
        pose: Pose {
            position: start.position + Vector3::new(dx, dy, 0.0),
            heading: wrap_angle(heading),
        },
        speed,
        yaw_rate,
    }
}

/// [`Trajectory::Accelerating`] at `t`.
fn accelerating_state(start: &Pose, speed: f64, acceleration: f64, t: f64) -> MotionState {
    // Moving from t = 0 until (for a deceleration) it stops.
    let stop = if acceleration < 0.0 {
        speed / -acceleration
    } else {
        f64::INFINITY
    };
    let moving = t.clamp(0.0, stop);
    let travelled = speed * moving + 0.5 * acceleration * moving * moving;
    let (s, c) = start.heading.sin_cos();
    MotionState {
        pose: Pose {
            position: start.position + Vector3::new(c, s, 0.0) * travelled,
            heading: start.heading,
        },
        speed: if t > 0.0 && t < stop {
            speed + acceleration * t
        } else {
            0.0
        },
        yaw_rate: 0.0,
    }
}

/// `Ok` for a finite, non-negative speed, m/s.
fn check_speed(speed: f64) -> Result<()> {
    if speed.is_finite() && speed >= 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidSetting {
            name: "speed",
            value: speed,
        })
    }
}

fn check_pose(pose: &Pose) -> Result<()> {
    if !pose.position.coords.iter().all(|v| v.is_finite()) {
        return Err(Error::NonFiniteCoordinate { index: 0 });
    }
    if !pose.heading.is_finite() {
        return Err(Error::NonFiniteAngle(pose.heading));
    }
    Ok(())
}

/// A path as written: its waypoints and segment speeds, checked by
/// [`WaypointPath::new`] when read (the arrival times are derived).
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PathRecord {
    points: Vec<Point3<f64>>,
    speeds: Vec<f64>,
}

#[cfg(feature = "serde")]
impl TryFrom<PathRecord> for WaypointPath {
    type Error = Error;

    fn try_from(record: PathRecord) -> Result<Self> {
        WaypointPath::new(record.points, record.speeds)
    }
}

#[cfg(feature = "serde")]
impl From<WaypointPath> for PathRecord {
    fn from(path: WaypointPath) -> Self {
        Self {
            points: path.points,
            speeds: path.speeds,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use core::f64::consts::FRAC_PI_4;

    #[test]
    fn paper_line_moves_at_45_degrees_and_stops() {
        let line = Trajectory::paper_line(1.0);
        let hold = line.state_at(-0.5);
        assert_eq!(hold.pose.position, Point3::new(1.0, 1.0, 0.0));
        assert_eq!(hold.speed, 0.0);
        let mid = line.state_at(1.0);
        assert_relative_eq!(mid.pose.heading, FRAC_PI_4, epsilon = 1e-15);
        assert_relative_eq!(
            (mid.pose.position - Point3::new(1.0, 1.0, 0.0)).norm(),
            1.0,
            epsilon = 1e-12
        );
        let end = line.end_time().unwrap();
        assert_relative_eq!(end, 3.0 * 2f64.sqrt(), epsilon = 1e-12);
        assert_relative_eq!(
            line.state_at(end + 1.0).pose.position,
            Point3::new(4.0, 4.0, 0.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn arc_closes_a_circle() {
        let arc = Trajectory::Arc {
            start: Pose::new(1.0, 2.0, 0.0, 0.3),
            speed: 0.5,
            yaw_rate: 0.25,
        };
        let period = 2.0 * core::f64::consts::PI / 0.25;
        let back = arc.state_at(period);
        assert_relative_eq!(
            back.pose.position,
            Point3::new(1.0, 2.0, 0.0),
            epsilon = 1e-9
        );
        // Radius v/ω = 2 m: the far side of the circle is 4 m from the start.
        let far = arc.state_at(period / 2.0);
        assert_relative_eq!(
            (far.pose.position - Point3::new(1.0, 2.0, 0.0)).norm(),
            4.0,
            epsilon = 1e-9
        );
    }

    #[test]
    fn waypoints_follow_segments_at_their_speeds() {
        let path = WaypointPath::new(
            vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(2.0, 0.0, 0.0),
                Point3::new(2.0, 1.0, 0.0),
            ],
            vec![1.0, 0.5],
        )
        .unwrap();
        let traj = Trajectory::Waypoints(path);
        assert_relative_eq!(traj.end_time().unwrap(), 4.0);
        let s = traj.state_at(3.0);
        assert_relative_eq!(s.pose.position, Point3::new(2.0, 0.5, 0.0), epsilon = 1e-12);
        assert_relative_eq!(s.pose.heading, core::f64::consts::FRAC_PI_2);
        assert_eq!(s.speed, 0.5);
        assert!(WaypointPath::new(vec![Point3::origin()], vec![]).is_err());
        assert!(WaypointPath::new(vec![Point3::origin(), Point3::origin()], vec![1.0]).is_err());
    }

    #[test]
    fn a_stop_halts_the_body_where_it_is_and_it_goes_on_after() {
        let line = Trajectory::Line {
            start: Point3::new(0.0, 0.0, 0.0),
            end: Point3::new(10.0, 0.0, 0.0),
            speed: 1.0,
        };
        let pausing = Trajectory::Pausing {
            path: Box::new(line),
            stops: vec![Stop {
                at: 2.0,
                duration: 3.0,
            }],
        };
        pausing.validate().unwrap();
        assert_relative_eq!(pausing.end_time().unwrap(), 13.0);
        let standing = pausing.state_at(4.0);
        assert_relative_eq!(standing.pose.position.x, 2.0);
        assert_eq!(standing.speed, 0.0);
        let after = pausing.state_at(6.0);
        assert_relative_eq!(after.pose.position.x, 3.0);
        assert_eq!(after.speed, 1.0);
        let overlapping = Trajectory::Pausing {
            path: Box::new(Trajectory::paper_line(1.0)),
            stops: vec![
                Stop {
                    at: 1.0,
                    duration: 2.0,
                },
                Stop {
                    at: 2.0,
                    duration: 1.0,
                },
            ],
        };
        assert!(overlapping.validate().is_err());
        let empty = Trajectory::Pausing {
            path: Box::new(Trajectory::paper_line(1.0)),
            stops: vec![Stop {
                at: 1.0,
                duration: 0.0,
            }],
        };
        assert!(empty.validate().is_err());
    }
}
