//! Measured data on disk: the arrival log, the robot's own sensors'
//! logs, the ground-truth file and the track an estimator wrote.
//!
//! # Arrival log (CSV, one row per detected arrival)
//! ```text
//! time_s,transmitter,receiver,tof_s
//! 0.000000,1,1,0.0087153
//! 0.000000,1,2,0.0090011
//! ```
//! `time_s` is the emission time of the burst (from the RF sync), seconds;
//! `transmitter` and `receiver` are the ids of the setup; `tof_s` the measured
//! time of flight, seconds. Rows of one firing (same `time_s` and
//! transmitter) must be consecutive; a missed arrival is simply absent. A
//! header line is optional; blank lines and lines starting with `#` are
//! skipped.
//!
//! # Odometry (CSV): `time_s,speed_mps,yaw_rate_radps`
//! The body's speed along its heading (m/s) and its yaw rate (rad/s,
//! counter-clockwise) as the wheels report them, on the clock of the
//! arrival log. ([`Odometry::from_wheels`](crate::input::Odometry::from_wheels) turns a differential drive's
//! wheel speeds into this form.)
//!
//! # Gyro (CSV): `time_s,yaw_rate_radps`
//! The gyro's yaw rate, bias and all.
//!
//! # Height (CSV): `time_s,height_m`
//! A barometer's height, metres, bias and all.
//!
//! # Truth (CSV): `time_s,x,y,z,heading_rad`
//! The body reference point and heading at `time_s`, metres and radians.
//!
//! # Track (CSV): `time_s,x,y,z,heading_rad,sigma_x,sigma_y,sigma_z,sigma_heading`
//! One estimate per row; the standard deviations (metres, radians) are
//! empty for estimators without a covariance.
//!
//! Readers never stop at a bad row: each one is reported as a [`LogIssue`]
//! naming its line, and the rest of the file is used.

mod arrivals;
mod calibration;
mod sensors;
mod truth;

pub use arrivals::{
    ArrivalLog, read_arrivals, read_arrivals_calibrated, write_arrivals, write_arrivals_calibrated,
};
pub use calibration::PairCalibration;
pub use sensors::{
    read_gyro, read_height, read_odometry, read_wheel_speeds, write_gyro, write_height,
    write_odometry, write_wheel_speeds,
};
pub use truth::{
    TRACK_HEADER, read_track, read_truth, truth_at, truth_has_headings, write_track, write_truth,
};

use core::fmt;

/// What was wrong with one line of a log.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum LogProblem {
    /// The line does not have the expected fields, or a field is not a number.
    Malformed(String),
    /// The transmitter id is not in the setup.
    UnknownTransmitter(u32),
    /// The receiver id is not in the setup.
    UnknownReceiver(u32),
    /// The time of flight is NaN, infinite, negative, or gives no valid range.
    InvalidTimeOfFlight(f64),
    /// The emission time is not finite.
    InvalidTime(f64),
    /// The emission time is earlier than the previous firing's.
    TimeBackwards {
        /// Previous firing's emission time, seconds.
        previous: f64,
        /// This row's, seconds.
        current: f64,
    },
    /// The same receiver appears twice in one firing; the first is kept.
    DuplicateArrival(u32),
}

/// One problem in a log, with its 1-based line number.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LogIssue {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong.
    pub problem: LogProblem,
}

impl fmt::Display for LogIssue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: ", self.line)?;
        match &self.problem {
            LogProblem::Malformed(what) => write!(f, "malformed row ({what}); skipped"),
            LogProblem::UnknownTransmitter(id) => write!(f, "unknown transmitter id {id}; skipped"),
            LogProblem::UnknownReceiver(id) => write!(f, "unknown receiver id {id}; skipped"),
            LogProblem::InvalidTimeOfFlight(t) => {
                write!(f, "invalid time of flight {t} s; skipped")
            }
            LogProblem::InvalidTime(t) => write!(f, "invalid emission time {t} s; skipped"),
            LogProblem::TimeBackwards { previous, current } => {
                write!(
                    f,
                    "emission time {current} s is before the previous firing at {previous} s; skipped"
                )
            }
            LogProblem::DuplicateArrival(id) => write!(
                f,
                "receiver {id} appears twice in one firing; second skipped"
            ),
        }
    }
}

/// Whether `line` is a header: its first field `time_s` and no field a
/// number. A garbled first data row (`time_s,1,1,0.01`) is not one, and is
/// reported like any other bad row.
pub(super) fn is_header(line: &str) -> bool {
    let mut parts = line.split(',').map(str::trim);
    parts.next() == Some("time_s") && parts.all(|p| p.parse::<f64>().is_err())
}

pub(super) fn is_skippable(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

pub(super) fn fields<const N: usize>(line: &str) -> Result<[f64; N], String> {
    let mut out = [0.0; N];
    let mut parts = line.split(',');
    for (k, slot) in out.iter_mut().enumerate() {
        let part = parts
            .next()
            .ok_or_else(|| format!("expected {N} fields, found {k}"))?;
        *slot = part
            .trim()
            .parse::<f64>()
            .map_err(|e| format!("field {}: {e}", k + 1))?;
    }
    if parts.next().is_some() {
        return Err(format!("more than {N} fields"));
    }
    Ok(out)
}

pub(super) fn id_field(value: f64) -> Result<u32, String> {
    if value.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&value) {
        Ok(value as u32)
    } else {
        Err(format!("id {value} is not a non-negative integer"))
    }
}

/// Rows of `K` finite numbers, the first a time that increases, made into
/// `(time, T)`; every other line (but a first header) is reported.
pub(super) fn read_timed_rows<const K: usize, T>(
    text: &str,
    make: impl Fn([f64; K]) -> Result<(f64, T), String>,
) -> (Vec<(f64, T)>, Vec<LogIssue>) {
    read_rows_where(
        text,
        |values: &[f64; K]| values.iter().all(|v| v.is_finite()),
        make,
    )
}

/// [`read_timed_rows`] for rows whose numbers pass `usable` (all finite
/// there; some fields of some files may be NaN, meaning not measured).
pub(super) fn read_rows_where<const K: usize, T>(
    text: &str,
    usable: impl Fn(&[f64; K]) -> bool,
    make: impl Fn([f64; K]) -> Result<(f64, T), String>,
) -> (Vec<(f64, T)>, Vec<LogIssue>) {
    let mut rows: Vec<(f64, T)> = Vec::new();
    let mut issues = Vec::new();
    let mut header_allowed = true;
    for (index, raw) in text.lines().enumerate() {
        let line = index + 1;
        if is_skippable(raw) {
            continue;
        }
        match fields::<K>(raw) {
            Ok(values) if usable(&values) => {
                let (t, row) = match make(values) {
                    Ok(made) => made,
                    Err(what) => {
                        issues.push(LogIssue {
                            line,
                            problem: LogProblem::Malformed(what),
                        });
                        header_allowed = false;
                        continue;
                    }
                };
                match rows.last() {
                    Some(&(previous, _)) if t <= previous => issues.push(LogIssue {
                        line,
                        problem: LogProblem::TimeBackwards {
                            previous,
                            current: t,
                        },
                    }),
                    _ => rows.push((t, row)),
                }
            }
            Ok(_) => issues.push(LogIssue {
                line,
                problem: LogProblem::Malformed("non-finite value".into()),
            }),
            Err(what) => {
                if !(header_allowed && is_header(raw)) {
                    issues.push(LogIssue {
                        line,
                        problem: LogProblem::Malformed(what),
                    });
                }
            }
        }
        header_allowed = false;
    }
    (rows, issues)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::PoseEstimate;
    use crate::event::MeasurementEvent;
    use crate::geometry::Pose;
    use crate::ranging::RangeEquation;

    fn model() -> RangeEquation {
        RangeEquation::new(343.0, 0.0).unwrap()
    }

    #[test]
    fn groups_rows_into_firings_and_reports_bad_lines() {
        let text = "time_s,transmitter,receiver,tof_s\n\
                    0.0,1,1,0.01\n\
                    0.0,1,2,0.011\n\
                    0.06,2,1,0.012\n\
                    oops\n\
                    0.06,9,1,0.012\n\
                    0.06,2,7,0.012\n\
                    0.06,2,2,-0.5\n\
                    0.03,1,1,0.01\n\
                    0.12,3,1,NaN\n\
                    0.12,3,2,0.013\n";
        let log = read_arrivals(text, &[1, 2, 3], &[1, 2], &model());
        assert_eq!(log.events.len(), 3);
        assert_eq!(log.rows_used, 4);
        assert!((log.events[0].ranges()[1].unwrap() - 3.773).abs() < 1e-9);
        assert_eq!(log.events[1].ranges()[1], None);
        let lines: Vec<usize> = log.issues.iter().map(|i| i.line).collect();
        assert_eq!(lines, vec![5, 6, 7, 8, 9, 10]);
        assert!(matches!(
            log.issues[1].problem,
            LogProblem::UnknownTransmitter(9)
        ));
        assert!(matches!(
            log.issues[4].problem,
            LogProblem::TimeBackwards { .. }
        ));
        assert!(log.issues[0].to_string().starts_with("line 5: malformed"));
    }

    #[test]
    fn tracks_round_trip_with_and_without_covariance() {
        let pose = Pose::new(1.25, -2.5, 0.125, 0.5);
        let estimates = [
            PoseEstimate {
                time: 0.5,
                pose,
                covariance: Some(nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(
                    1e-4, 4e-4, 9e-4, 0.01,
                ))),
            },
            PoseEstimate {
                time: 0.75,
                pose,
                covariance: None,
            },
        ];
        let mut text = Vec::new();
        write_track(&estimates, &mut text).unwrap();
        let text = String::from_utf8(text).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(TRACK_HEADER));
        assert_eq!(
            lines.next(),
            Some("0.5,1.250000,-2.500000,0.125000,0.500000,0.010000,0.020000,0.030000,0.100000")
        );
        assert_eq!(
            lines.next(),
            Some("0.75,1.250000,-2.500000,0.125000,0.500000,,,,")
        );
        let (rows, issues) = read_track(&text);
        assert!(issues.is_empty(), "{issues:?}");
        assert_eq!(rows, vec![(0.5, pose), (0.75, pose)]);
    }

    #[test]
    fn arrivals_round_trip() {
        let mut event = MeasurementEvent::new(0.12, 1, 2).unwrap();
        event.set_range(0, 3.2).unwrap();
        let mut text = Vec::new();
        write_arrivals(&[event], &[5, 6], &[1, 2], &model(), &mut text).unwrap();
        let log = read_arrivals(
            std::str::from_utf8(&text).unwrap(),
            &[5, 6],
            &[1, 2],
            &model(),
        );
        assert!(log.issues.is_empty());
        assert_eq!(log.events.len(), 1);
        assert!((log.events[0].ranges()[0].unwrap() - 3.2).abs() < 1e-6);
    }

    #[test]
    fn truth_interpolates() {
        let rows = vec![
            (0.0, Pose::new(0.0, 0.0, 0.0, 3.0)),
            (1.0, Pose::new(1.0, 2.0, 0.0, -3.0)),
        ];
        let mid = truth_at(&rows, 0.5).unwrap();
        assert!((mid.position.x - 0.5).abs() < 1e-12);
        // Heading interpolates across ±π, not through 0.
        assert!(mid.heading.abs() > 3.0);
        assert!(truth_at(&rows, 1.5).is_none());
        assert!(truth_at(&rows, -0.1).is_none());
    }
}
