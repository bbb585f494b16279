//! Everything an estimator can be fed, each with its own time stamp: the
//! ranges of a firing, and the robot's own sensors (wheel odometry, a gyro,
//! a compass, pose-level readings such as the paper's virtual sensors).
//!
//! Each reading is checked when it is made (finite values, a positive
//! track width), so an estimator receives only readings it can use. Which
//! kinds an estimator fuses it says itself
//! ([`Estimator::accepts`](crate::Estimator::accepts)); an input of a kind
//! it does not fuse is an [`Error::UnsupportedInput`], never ignored.

pub(crate) mod kind;

pub use kind::InputKind;

use crate::error::{Error, Result};
use crate::event::{MeasurementEvent, PoseReading};

/// Wheel odometry: the body's speed along its heading and its yaw rate, as
/// the wheels report them (scale errors and all; a filter that models them
/// estimates the scales).
///
/// ```
/// use usat::input::Odometry;
/// // A differential drive 0.4 m wide, left wheel 0.45 m/s, right 0.55 m/s.
/// let odometry = Odometry::from_wheels(1.25, 0.45, 0.55, 0.4)?;
/// assert!((odometry.speed - 0.5).abs() < 1e-12);
/// assert!((odometry.yaw_rate - 0.25).abs() < 1e-12);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Odometry {
    /// When the wheels were read, seconds (the clock of the range events).
    pub time: f64,
    /// Speed along the heading, m/s (negative backwards).
    pub speed: f64,
    /// Yaw rate, rad/s, counter-clockwise positive.
    pub yaw_rate: f64,
}

impl Odometry {
    /// Speed and yaw rate at `time`.
    ///
    /// # Errors
    /// [`Error::InvalidEventTime`] for a non-finite time;
    /// [`Error::InvalidSetting`] for a non-finite speed or yaw rate.
    pub fn new(time: f64, speed: f64, yaw_rate: f64) -> Result<Self> {
        check_time(time)?;
        check_finite("odometry.speed", speed)?;
        check_finite("odometry.yaw_rate", yaw_rate)?;
        Ok(Self {
            time,
            speed,
            yaw_rate,
        })
    }

    /// From a differential drive's wheel speeds (m/s at the contact) and its
    /// track width (m): speed `(l + r)/2`, yaw rate `(r − l)/width`.
    ///
    /// # Errors
    /// As [`new`](Self::new), and [`Error::InvalidSetting`] for a track
    /// width that is not finite and positive.
    pub fn from_wheels(time: f64, left: f64, right: f64, track_width: f64) -> Result<Self> {
        if !(track_width.is_finite() && track_width > 0.0) {
            return Err(Error::InvalidSetting {
                name: "odometry.track_width_m",
                value: track_width,
            });
        }
        check_finite("odometry.left_mps", left)?;
        check_finite("odometry.right_mps", right)?;
        Self::new(time, 0.5 * (left + right), (right - left) / track_width)
    }
}

/// A gyro's yaw rate, rad/s, counter-clockwise positive, bias and all.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Gyro {
    /// When it was sampled, seconds.
    pub time: f64,
    /// The measured yaw rate, rad/s.
    pub yaw_rate: f64,
}

impl Gyro {
    /// A yaw-rate sample at `time`.
    ///
    /// # Errors
    /// [`Error::InvalidEventTime`] for a non-finite time;
    /// [`Error::InvalidSetting`] for a non-finite rate.
    pub fn new(time: f64, yaw_rate: f64) -> Result<Self> {
        check_time(time)?;
        check_finite("gyro.yaw_rate", yaw_rate)?;
        Ok(Self { time, yaw_rate })
    }
}

/// An absolute heading (a compass, or a heading from another system) with
/// its standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Heading {
    /// When it was measured, seconds.
    pub time: f64,
    /// The heading, radians counter-clockwise from world +x.
    pub heading: f64,
    /// Its standard deviation, radians.
    pub sigma: f64,
}

impl Heading {
    /// A heading of `heading` ± `sigma` radians at `time`.
    ///
    /// # Errors
    /// [`Error::InvalidEventTime`] for a non-finite time;
    /// [`Error::NonFiniteAngle`] for a non-finite heading;
    /// [`Error::InvalidSetting`] for a σ that is not finite and positive.
    pub fn new(time: f64, heading: f64, sigma: f64) -> Result<Self> {
        check_time(time)?;
        if !heading.is_finite() {
            return Err(Error::NonFiniteAngle(heading));
        }
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(Error::InvalidSetting {
                name: "heading.sigma",
                value: sigma,
            });
        }
        Ok(Self {
            time,
            heading,
            sigma,
        })
    }
}

/// A height from a barometer, metres, with whatever bias the barometer
/// has (the filter estimates it).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Height {
    /// When it was measured, seconds.
    pub time: f64,
    /// The height read, metres.
    pub height: f64,
}

impl Height {
    /// A height reading of `height` metres at `time`.
    ///
    /// # Errors
    /// [`Error::InvalidEventTime`] for a non-finite time;
    /// [`Error::InvalidSetting`] for a non-finite height.
    pub fn new(time: f64, height: f64) -> Result<Self> {
        check_time(time)?;
        check_finite("height.height", height)?;
        Ok(Self { time, height })
    }
}

/// One input to an estimator, at its own time.
///
/// ```
/// use usat::input::{Gyro, Input, Odometry};
/// use usat::MeasurementEvent;
/// let mut firing = MeasurementEvent::new(0.06, 1, 4)?;
/// firing.set_range(0, 3.2)?;
/// let inputs = [
///     Input::Gyro(Gyro::new(0.05, 0.01)?),
///     Input::Odometry(Odometry::new(0.055, 0.5, 0.0)?),
///     Input::Ranges(firing),
/// ];
/// assert!(inputs.windows(2).all(|w| w[0].time() <= w[1].time()));
/// # Ok::<(), usat::Error>(())
/// ```
// A firing's ranges are held inline (no allocation per input); inputs are
// passed by reference, so the size of the small variants does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Input {
    /// The ranges of one firing, timed by its emission. A firing's arrivals
    /// may also come in several inputs of the same emission time and
    /// transmitter, as a receiver driver delivers them.
    Ranges(MeasurementEvent),
    /// Wheel odometry.
    Odometry(Odometry),
    /// A gyro's yaw rate.
    Gyro(Gyro),
    /// An absolute heading.
    Heading(Heading),
    /// A barometric height.
    Height(Height),
    /// Pose-level readings at `time` (the paper's virtual sensors).
    Pose {
        /// When they were taken, seconds.
        time: f64,
        /// The readings.
        reading: PoseReading,
    },
}

impl Input {
    /// The input's time, seconds.
    #[must_use]
    pub fn time(&self) -> f64 {
        match self {
            Self::Ranges(event) => event.emitted_at(),
            Self::Odometry(o) => o.time,
            Self::Gyro(g) => g.time,
            Self::Heading(h) => h.time,
            Self::Height(h) => h.time,
            Self::Pose { time, .. } => *time,
        }
    }

    /// The input as a filter running backwards in time sees it: time
    /// negated, and rates with it (a speed, a yaw rate); a firing's
    /// emission time negated (and its reception times with it, for radio).
    /// For smoothing.
    #[must_use]
    pub fn time_reversed(&self) -> Self {
        match *self {
            Self::Ranges(event) => Self::Ranges(event.time_reversed()),
            Self::Odometry(o) => Self::Odometry(Odometry {
                time: -o.time,
                speed: -o.speed,
                yaw_rate: -o.yaw_rate,
            }),
            Self::Gyro(g) => Self::Gyro(Gyro {
                time: -g.time,
                yaw_rate: -g.yaw_rate,
            }),
            Self::Heading(h) => Self::Heading(Heading { time: -h.time, ..h }),
            Self::Height(h) => Self::Height(Height { time: -h.time, ..h }),
            Self::Pose { time, reading } => Self::Pose {
                time: -time,
                reading: PoseReading {
                    speed: reading.speed.map(|v| -v),
                    ..reading
                },
            },
        }
    }

    /// Its kind.
    #[must_use]
    pub fn kind(&self) -> InputKind {
        match self {
            Self::Ranges(_) => InputKind::Ranges,
            Self::Odometry(_) => InputKind::Odometry,
            Self::Gyro(_) => InputKind::Gyro,
            Self::Heading(_) => InputKind::Heading,
            Self::Height(_) => InputKind::Height,
            Self::Pose { .. } => InputKind::Pose,
        }
    }
}

impl From<MeasurementEvent> for Input {
    fn from(event: MeasurementEvent) -> Self {
        Self::Ranges(event)
    }
}

fn check_time(time: f64) -> Result<()> {
    if time.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidEventTime(time))
    }
}

fn check_finite(name: &'static str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidSetting { name, value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_refuse_what_no_estimator_can_use() {
        assert!(Odometry::new(f64::NAN, 0.0, 0.0).is_err());
        assert!(Odometry::new(0.0, f64::INFINITY, 0.0).is_err());
        assert!(Odometry::from_wheels(0.0, 0.1, 0.1, 0.0).is_err());
        assert!(Odometry::from_wheels(0.0, f64::NAN, 0.1, 0.4).is_err());
        assert!(Gyro::new(0.0, f64::NAN).is_err());
        assert!(Heading::new(0.0, f64::NAN, 0.1).is_err());
        assert!(Heading::new(0.0, 0.0, 0.0).is_err());
        assert!(Heading::new(f64::INFINITY, 0.0, 0.1).is_err());
    }

    #[test]
    fn wheels_turn_left_when_the_right_one_is_faster() {
        let o = Odometry::from_wheels(0.0, 0.4, 0.6, 0.5).unwrap();
        assert_eq!(o.speed, 0.5);
        assert!((o.yaw_rate - 0.4).abs() < 1e-12);
    }
}
