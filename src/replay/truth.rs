//! The ground-truth file and the track an estimator wrote.

use std::io::{self, Write};

use nalgebra::Point3;

use super::{LogIssue, read_rows_where};
use crate::estimator::PoseEstimate;
use crate::geometry::Pose;

/// Reads a truth file: `(time, pose)` rows and the skipped lines. A
/// heading of `NaN` (a truth from a tracker of positions only) is kept as
/// NaN, the row's heading unknown: [`truth_has_headings`] tells whether a
/// file's rows all have one. Every other field must be finite.
#[must_use]
pub fn read_truth(text: &str) -> (Vec<(f64, Pose)>, Vec<LogIssue>) {
    let usable = |[t, x, y, z, heading]: &[f64; 5]| {
        [t, x, y, z].iter().all(|v| v.is_finite()) && (heading.is_finite() || heading.is_nan())
    };
    read_rows_where(text, usable, |[t, x, y, z, heading]| {
        Ok((t, Pose::new(x, y, z, heading)))
    })
}

/// Whether every row of a truth has a heading (none is NaN): a truth
/// without scores positions only.
#[must_use]
pub fn truth_has_headings(rows: &[(f64, Pose)]) -> bool {
    rows.iter().all(|(_, pose)| !pose.heading.is_nan())
}

/// Writes a truth file (with header): times exactly (see
/// [`write_arrivals`](super::write_arrivals)), poses to the micrometre and microradian.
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
