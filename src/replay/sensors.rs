//! The robot's own sensors' logs: odometry, wheel speeds, gyro and
//! height.

use std::io::{self, Write};

use super::{LogIssue, read_timed_rows};
use crate::input::{Gyro, Height, Odometry};

/// Reads an odometry log, rows `time_s,speed_mps,yaw_rate_radps` (the
/// body's speed along its heading and its yaw rate; optional header, `#`
/// comments), and the lines skipped with why: malformed rows, non-finite
/// values, times that do not increase.
///
/// ```
/// let (readings, issues) = usat::replay::read_odometry("time_s,speed_mps,yaw_rate_radps\n0.02,0.5,0.1\n0.01,0.5,0.1\n");
/// assert_eq!(readings.len(), 1);
/// assert_eq!(issues[0].line, 3);
/// ```
#[must_use]
pub fn read_odometry(text: &str) -> (Vec<Odometry>, Vec<LogIssue>) {
    let (rows, issues) = read_timed_rows(text, |[time, speed, yaw_rate]| {
        Ok((
            time,
            Odometry {
                time,
                speed,
                yaw_rate,
            },
        ))
    });
    (rows.into_iter().map(|(_, o)| o).collect(), issues)
}

/// Reads a gyro log, rows `time_s,yaw_rate_radps`, as [`read_odometry`].
#[must_use]
pub fn read_gyro(text: &str) -> (Vec<Gyro>, Vec<LogIssue>) {
    let (rows, issues) =
        read_timed_rows(text, |[time, yaw_rate]| Ok((time, Gyro { time, yaw_rate })));
    (rows.into_iter().map(|(_, g)| g).collect(), issues)
}

/// Reads a barometer's height log, rows `time_s,height_m`, as
/// [`read_odometry`].
///
/// ```
/// let (readings, issues) = usat::replay::read_height("time_s,height_m\n0.1,0.52\n0.2,nan\n");
/// assert_eq!((readings.len(), issues[0].line), (1, 3));
/// ```
#[must_use]
pub fn read_height(text: &str) -> (Vec<Height>, Vec<LogIssue>) {
    let (rows, issues) =
        read_timed_rows(text, |[time, height]| Ok((time, Height { time, height })));
    (rows.into_iter().map(|(_, h)| h).collect(), issues)
}

/// Reads a wheel-speed log, rows `time_s,left_mps,right_mps` (a
/// differential drive's wheel speeds at the ground, optional header, `#`
/// comments), as odometry for wheels `track_width` metres apart
/// ([`Odometry::from_wheels`]); skipped lines are reported as
/// [`read_odometry`] reports them.
///
/// ```
/// let text = "time_s,left_mps,right_mps\n0.00,0.25,0.75\n0.02,0.25,0.75\n";
/// let (readings, issues) = usat::replay::read_wheel_speeds(text, 0.5)?;
/// assert!(issues.is_empty());
/// assert_eq!((readings[0].speed, readings[0].yaw_rate), (0.5, 1.0));
/// # Ok::<(), usat::Error>(())
/// ```
///
/// # Errors
/// [`Error::InvalidSetting`](crate::Error::InvalidSetting) for a track
/// width that is not finite and positive.
pub fn read_wheel_speeds(
    text: &str,
    track_width: f64,
) -> crate::Result<(Vec<Odometry>, Vec<LogIssue>)> {
    // The width is checked once; a row whose speeds overflow is its line's issue.
    Odometry::from_wheels(0.0, 0.0, 0.0, track_width)?;
    let (rows, issues) = read_timed_rows(text, |[time, left, right]| {
        Odometry::from_wheels(time, left, right, track_width)
            .map(|o| (time, o))
            .map_err(|e| e.to_string())
    });
    Ok((rows.into_iter().map(|(_, o)| o).collect(), issues))
}

/// Writes wheel speeds in the format [`read_wheel_speeds`] reads: rows of
/// time, left and right speed, m/s.
///
/// # Errors
/// I/O errors from `out`.
pub fn write_wheel_speeds(rows: &[(f64, f64, f64)], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "time_s,left_mps,right_mps")?;
    for (time, left, right) in rows {
        writeln!(out, "{time:?},{left:.9},{right:.9}")?;
    }
    Ok(())
}

/// Writes odometry readings in the format [`read_odometry`] reads.
///
/// # Errors
/// I/O errors from `out`.
pub fn write_odometry(readings: &[Odometry], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "time_s,speed_mps,yaw_rate_radps")?;
    for o in readings {
        writeln!(out, "{:?},{:.9},{:.9}", o.time, o.speed, o.yaw_rate)?;
    }
    Ok(())
}

/// Writes gyro readings in the format [`read_gyro`] reads.
///
/// # Errors
/// I/O errors from `out`.
pub fn write_gyro(readings: &[Gyro], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "time_s,yaw_rate_radps")?;
    for g in readings {
        writeln!(out, "{:?},{:.9}", g.time, g.yaw_rate)?;
    }
    Ok(())
}

/// Writes height readings in the format [`read_height`] reads.
///
/// # Errors
/// I/O errors from `out`.
pub fn write_height(readings: &[Height], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "time_s,height_m")?;
    for h in readings {
        writeln!(out, "{:?},{:.9}", h.time, h.height)?;
    }
    Ok(())
}
