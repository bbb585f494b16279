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
//! arrival log. ([`Odometry::from_wheels`] turns a differential drive's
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

use core::fmt;
use std::io::{self, Write};

use nalgebra::Point3;

use crate::estimator::PoseEstimate;
use crate::event::MeasurementEvent;
use crate::geometry::{MAX_RECEIVERS, Pose};
use crate::input::{Gyro, Height, Odometry};
use crate::ranging::RangeEquation;

/// Per transmitter–receiver pair range calibration: a logged (raw) range
/// becomes `(raw − bias)/(1 + scale)` before any solver or filter sees it.
/// Pairs not listed are used as logged.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "Vec<PairRecord>", into = "Vec<PairRecord>")
)]
pub struct PairCalibration {
    /// `(transmitter index, receiver index, bias m, scale)`.
    entries: Vec<(usize, usize, f64, f64)>,
}

impl PairCalibration {
    /// No calibration.
    #[must_use]
    pub fn none() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the calibration of one pair, by indices.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] for a non-finite bias or a scale
    /// that is not finite and above −1.
    pub fn set(
        &mut self,
        transmitter: usize,
        receiver: usize,
        bias: f64,
        scale: f64,
    ) -> crate::Result<()> {
        if !bias.is_finite() {
            return Err(crate::Error::InvalidSetting {
                name: "calibration.bias_m",
                value: bias,
            });
        }
        if !(scale.is_finite() && scale > -1.0) {
            return Err(crate::Error::InvalidSetting {
                name: "calibration.scale",
                value: scale,
            });
        }
        self.entries
            .retain(|&(t, r, _, _)| (t, r) != (transmitter, receiver));
        self.entries.push((transmitter, receiver, bias, scale));
        Ok(())
    }

    fn pair(&self, transmitter: usize, receiver: usize) -> (f64, f64) {
        self.entries
            .iter()
            .find(|&&(t, r, _, _)| (t, r) == (transmitter, receiver))
            .map_or((0.0, 0.0), |&(_, _, b, k)| (b, k))
    }

    /// The calibrated range from a raw one, metres.
    #[must_use]
    pub fn apply(&self, transmitter: usize, receiver: usize, raw: f64) -> f64 {
        let (bias, scale) = self.pair(transmitter, receiver);
        (raw - bias) / (1.0 + scale)
    }

    /// The raw range that calibrates to `range`, metres (the inverse of
    /// [`apply`](Self::apply)).
    #[must_use]
    pub fn raw(&self, transmitter: usize, receiver: usize, range: f64) -> f64 {
        let (bias, scale) = self.pair(transmitter, receiver);
        range * (1.0 + scale) + bias
    }
}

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

/// The events read from an arrival log, and what was skipped.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ArrivalLog {
    /// One event per firing, in time order.
    pub events: Vec<MeasurementEvent>,
    /// Rows turned into ranges.
    pub rows_used: usize,
    /// Every skipped row and why.
    pub issues: Vec<LogIssue>,
}

impl ArrivalLog {
    /// Places where firings are missing: successive events more than 1.5
    /// firing intervals (`firing_interval`, seconds) apart.
    #[must_use]
    pub fn gaps(&self, firing_interval: f64) -> usize {
        self.events
            .windows(2)
            .filter(|w| w[1].emitted_at() - w[0].emitted_at() > 1.5 * firing_interval)
            .count()
    }
}

/// Whether `line` is a header: its first field `time_s` and no field a
/// number. A garbled first data row (`time_s,1,1,0.01`) is not one, and is
/// reported like any other bad row.
fn is_header(line: &str) -> bool {
    let mut parts = line.split(',').map(str::trim);
    parts.next() == Some("time_s") && parts.all(|p| p.parse::<f64>().is_err())
}

fn is_skippable(line: &str) -> bool {
    let t = line.trim();
    t.is_empty() || t.starts_with('#')
}

fn fields<const N: usize>(line: &str) -> Result<[f64; N], String> {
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

fn id_field(value: f64) -> Result<u32, String> {
    if value.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&value) {
        Ok(value as u32)
    } else {
        Err(format!("id {value} is not a non-negative integer"))
    }
}

/// Reads an arrival log. Ids are looked up in `transmitter_ids` and
/// `receiver_ids` (the setup's order gives the indices); times of flight
/// become ranges through `model` (`d = c·TOF + d0`).
#[must_use]
pub fn read_arrivals(
    text: &str,
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
) -> ArrivalLog {
    read_arrivals_calibrated(
        text,
        transmitter_ids,
        receiver_ids,
        model,
        &PairCalibration::none(),
    )
}

/// [`read_arrivals`] with a per-pair calibration applied to every range.
#[must_use]
pub fn read_arrivals_calibrated(
    text: &str,
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
    calibration: &PairCalibration,
) -> ArrivalLog {
    let layout = LogLayout {
        transmitter_ids,
        receiver_ids: &receiver_ids[..receiver_ids.len().min(MAX_RECEIVERS)],
        model,
        calibration,
    };
    let mut log = ArrivalLog::default();
    let mut current: Option<MeasurementEvent> = None;
    let mut header_allowed = true;
    for (index, raw) in text.lines().enumerate() {
        if is_skippable(raw) {
            continue;
        }
        // The first content line may be the header.
        let header = header_allowed && is_header(raw);
        header_allowed = false;
        let added = layout
            .row(raw)
            .and_then(|row| add_row(&mut log, &mut current, &row, layout.receiver_ids.len()));
        match added {
            Err(LogProblem::Malformed(_)) if header => {}
            Err(problem) => log.issues.push(LogIssue {
                line: index + 1,
                problem,
            }),
            Ok(()) => log.rows_used += 1,
        }
    }
    log.events.extend(current);
    log
}

/// What an arrival log's rows are read against.
struct LogLayout<'a> {
    transmitter_ids: &'a [u32],
    receiver_ids: &'a [u32],
    model: &'a RangeEquation,
    calibration: &'a PairCalibration,
}

/// One arrival log row, read.
struct LogRow {
    time: f64,
    transmitter: usize,
    receiver: usize,
    receiver_id: u32,
    tof: f64,
    range: f64,
}

impl LogLayout<'_> {
    /// Reads one row: its fields, ids and calibrated range.
    fn row(&self, raw: &str) -> Result<LogRow, LogProblem> {
        let [time, transmitter, receiver, tof] = fields::<4>(raw).map_err(LogProblem::Malformed)?;
        let (transmitter_id, receiver_id) = (
            id_field(transmitter).map_err(LogProblem::Malformed)?,
            id_field(receiver).map_err(LogProblem::Malformed)?,
        );
        if !time.is_finite() {
            return Err(LogProblem::InvalidTime(time));
        }
        let find = |ids: &[u32], id: u32| ids.iter().position(|&known| known == id);
        let transmitter = find(self.transmitter_ids, transmitter_id)
            .ok_or(LogProblem::UnknownTransmitter(transmitter_id))?;
        let receiver =
            find(self.receiver_ids, receiver_id).ok_or(LogProblem::UnknownReceiver(receiver_id))?;
        let range = self
            .model
            .range(tof)
            .map(|raw| self.calibration.apply(transmitter, receiver, raw))
            .map_err(|_| LogProblem::InvalidTimeOfFlight(tof))?;
        Ok(LogRow {
            time,
            transmitter,
            receiver,
            receiver_id,
            tof,
            range,
        })
    }
}

/// Adds a row to the open event, or closes that event and opens the row's.
fn add_row(
    log: &mut ArrivalLog,
    current: &mut Option<MeasurementEvent>,
    row: &LogRow,
    receivers: usize,
) -> Result<(), LogProblem> {
    let refused = || LogProblem::InvalidTimeOfFlight(row.tof);
    if let Some(event) = current {
        // Same firing as the open event?
        if event.emitted_at() == row.time && event.transmitter() == row.transmitter {
            if event.ranges()[row.receiver].is_some() {
                return Err(LogProblem::DuplicateArrival(row.receiver_id));
            }
            return event
                .set_range(row.receiver, row.range)
                .map_err(|_| refused());
        }
        if row.time < event.emitted_at() {
            return Err(LogProblem::TimeBackwards {
                previous: event.emitted_at(),
                current: row.time,
            });
        }
        // Another transmitter at the same time: the next part of one epoch
        // of simultaneous ranges, its own event.
        log.events.push(*event);
    }
    // The time is finite and the receiver known, so only a range that is not
    // finite and positive is refused here.
    let event = MeasurementEvent::new(row.time, row.transmitter, receivers)
        .and_then(|mut event| event.set_range(row.receiver, row.range).map(|()| event));
    *current = None;
    *current = Some(event.map_err(|_| refused())?);
    Ok(())
}

/// Writes events as an arrival log (with header), converting ranges back to
/// times of flight through `model`. Times of flight are written with 13
/// significant digits, enough for radio ranging's nanoseconds; emission
/// times exactly (the shortest decimal that reads back as the same number:
/// at a fixed resolution two firings closer than it would read back as
/// one, as every writer's times would collide).
///
/// # Errors
/// I/O errors from `out`.
pub fn write_arrivals(
    events: &[MeasurementEvent],
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
    out: &mut impl Write,
) -> io::Result<()> {
    write_arrivals_calibrated(
        events,
        transmitter_ids,
        receiver_ids,
        model,
        &PairCalibration::none(),
        out,
    )
}

/// [`write_arrivals`] writing raw ranges: the inverse of `calibration` is
/// applied, so that [`read_arrivals_calibrated`] recovers the events.
///
/// # Errors
/// I/O errors from `out`; [`io::ErrorKind::InvalidInput`] for an event
/// whose transmitter or receivers have no id in the lists, or a range that
/// has no time of flight (shorter than the range offset): the writer
/// refuses rather than drop it. Rows before the refused one are written.
pub fn write_arrivals_calibrated(
    events: &[MeasurementEvent],
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
    calibration: &PairCalibration,
    out: &mut impl Write,
) -> io::Result<()> {
    writeln!(out, "time_s,transmitter,receiver,tof_s")?;
    for event in events {
        for (j, range) in event.ranges().iter().enumerate() {
            let Some(range) = range else { continue };
            let refuse = |what: String| io::Error::new(io::ErrorKind::InvalidInput, what);
            let time = event.emitted_at();
            let (Some(transmitter), Some(receiver)) = (
                transmitter_ids.get(event.transmitter()),
                receiver_ids.get(j),
            ) else {
                return Err(refuse(format!(
                    "event at {time} s: transmitter {} or receiver {j} has no id",
                    event.transmitter()
                )));
            };
            let raw = calibration.raw(event.transmitter(), j, *range);
            let tof = model.time_of_flight(raw).map_err(|e| {
                refuse(format!(
                    "event at {time} s, receiver {receiver}: range {range} m: {e}"
                ))
            })?;
            writeln!(out, "{time:?},{transmitter},{receiver},{tof:.12e}")?;
        }
    }
    Ok(())
}

/// Reads a truth file: `(time, pose)` rows and the skipped lines.
#[must_use]
pub fn read_truth(text: &str) -> (Vec<(f64, Pose)>, Vec<LogIssue>) {
    read_timed_rows(text, |[t, x, y, z, heading]| {
        Ok((t, Pose::new(x, y, z, heading)))
    })
}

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

/// Rows of `K` finite numbers, the first a time that increases, made into
/// `(time, T)`; every other line (but a first header) is reported.
fn read_timed_rows<const K: usize, T>(
    text: &str,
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
            Ok(values) if values.iter().all(|v| v.is_finite()) => {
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

/// Writes a truth file (with header): times exactly (see
/// [`write_arrivals`]), poses to the micrometre and microradian.
///
/// # Errors
/// I/O errors from `out`.
pub fn write_truth(rows: &[(f64, Pose)], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "time_s,x,y,z,heading_rad")?;
    for (t, pose) in rows {
        let p = pose.position;
        writeln!(
            out,
            "{t:?},{:.6},{:.6},{:.6},{:.6}",
            p.x, p.y, p.z, pose.heading
        )?;
    }
    Ok(())
}

/// The truth pose at `time`, linearly interpolated between rows (heading
/// along the shorter arc); `None` outside the rows' span.
#[must_use]
pub fn truth_at(rows: &[(f64, Pose)], time: f64) -> Option<Pose> {
    let after = rows.partition_point(|&(t, _)| t < time);
    if after == 0 {
        return rows.first().filter(|(t, _)| *t == time).map(|&(_, p)| p);
    }
    let (t1, p1) = *rows.get(after).unwrap_or(rows.last()?);
    let (t0, p0) = rows[after - 1];
    if after == rows.len() {
        return (t0 == time).then_some(p0);
    }
    // Halved differences and a weighted sum, so rows near ±1e308 (finite,
    // so accepted) cannot overflow the interpolation.
    let w = ((0.5 * time - 0.5 * t0) / (0.5 * t1 - 0.5 * t0)).clamp(0.0, 1.0);
    let position = Point3::from(p0.position.coords * (1.0 - w) + p1.position.coords * w);
    let wrap = crate::geometry::wrap_angle;
    let (h0, h1) = (wrap(p0.heading), wrap(p1.heading));
    let heading = wrap(h0 + w * wrap(h1 - h0));
    Some(Pose { position, heading })
}

/// The header of a track file.
pub const TRACK_HEADER: &str = "time_s,x,y,z,heading_rad,sigma_x,sigma_y,sigma_z,sigma_heading";

/// Writes estimates as a track file (with header): times exactly,
/// positions and headings to the micrometre and microradian, and each estimate's standard
/// deviations of x, y, z and heading (empty without a covariance).
///
/// # Errors
/// I/O errors from `out`.
pub fn write_track(estimates: &[PoseEstimate], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "{TRACK_HEADER}")?;
    for e in estimates {
        let p = e.pose.position;
        write!(
            out,
            "{:?},{:.6},{:.6},{:.6},{:.6}",
            e.time, p.x, p.y, p.z, e.pose.heading
        )?;
        match e.covariance {
            // A negative variance (rounding) is written as zero spread.
            Some(c) => (0..4).try_for_each(|k| write!(out, ",{:.6}", c[(k, k)].max(0.0).sqrt()))?,
            None => write!(out, ",,,,")?,
        }
        writeln!(out)?;
    }
    Ok(())
}

/// Reads a track file: its poses by time (as [`read_truth`] reads a truth
/// file, whose first five columns it shares), ignoring the standard
/// deviations, and the rows it could not use.
#[must_use]
pub fn read_track(text: &str) -> (Vec<(f64, Pose)>, Vec<LogIssue>) {
    let poses: String = text
        .lines()
        .map(|line| {
            let mut fields = line.splitn(6, ',');
            let first: Vec<&str> = fields.by_ref().take(5).collect();
            first.join(",") + "\n"
        })
        .collect();
    read_truth(&poses)
}

/// One calibrated pair as written, by indices; checked by
/// [`PairCalibration::set`] when read.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PairRecord {
    transmitter: usize,
    receiver: usize,
    bias_m: f64,
    scale: f64,
}

#[cfg(feature = "serde")]
impl TryFrom<Vec<PairRecord>> for PairCalibration {
    type Error = crate::Error;

    fn try_from(records: Vec<PairRecord>) -> crate::Result<Self> {
        let mut calibration = PairCalibration::none();
        for r in records {
            calibration.set(r.transmitter, r.receiver, r.bias_m, r.scale)?;
        }
        Ok(calibration)
    }
}

#[cfg(feature = "serde")]
impl From<PairCalibration> for Vec<PairRecord> {
    fn from(calibration: PairCalibration) -> Self {
        calibration
            .entries
            .into_iter()
            .map(|(transmitter, receiver, bias_m, scale)| PairRecord {
                transmitter,
                receiver,
                bias_m,
                scale,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
