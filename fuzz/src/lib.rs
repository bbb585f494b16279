//! What the fuzz targets share: values an input decodes to (any `f64` bit
//! pattern, or one within a physical range), event streams, and the
//! checks every target makes of what the crate returns.

use arbitrary::{Arbitrary, Unstructured};
use usat::nalgebra::DMatrix;
use usat::{Input, MeasurementEvent};

/// A number from the input: any bit pattern (NaN, infinities, subnormals,
/// 1e308) an eighth of the time, otherwise `lo + (hi − lo)·u` for a
/// uniform `u`, so that most inputs exercise the arithmetic, not only the
/// checks.
pub fn number(u: &mut Unstructured, lo: f64, hi: f64) -> arbitrary::Result<f64> {
    if u.ratio(1, 8)? {
        return f64::arbitrary(u);
    }
    let fraction = f64::from(u32::arbitrary(u)?) / f64::from(u32::MAX);
    Ok(lo + (hi - lo) * fraction)
}

/// `10^e` for `e` drawn from `lo..=hi`, or any bit pattern now and then.
pub fn decade(u: &mut Unstructured, lo: i32, hi: i32) -> arbitrary::Result<f64> {
    if u.ratio(1, 8)? {
        return f64::arbitrary(u);
    }
    let e = u.int_in_range(lo..=hi)?;
    let mantissa = number(u, 1.0, 10.0)?;
    Ok(mantissa * 10f64.powi(e))
}

/// Events of a room of `transmitters` and a body of `receivers`: emission
/// times mostly increasing by a firing interval, sometimes jumping (gaps
/// up to 10¹² s) or going back; ranges mostly plausible, some any value.
/// Events the crate refuses to build are dropped here (their refusal is
/// its own property).
pub fn events(
    u: &mut Unstructured,
    transmitters: usize,
    receivers: usize,
) -> arbitrary::Result<Vec<MeasurementEvent>> {
    let count = u.int_in_range(0..=200)?;
    let mut time = number(u, -10.0, 10.0)?;
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        time += match u.int_in_range(0..=15)? {
            0 => decade(u, -3, 12)?,
            1 => -number(u, 0.0, 1.0)?,
            _ => 0.06,
        };
        let transmitter = if u.ratio(1, 16)? {
            u.int_in_range(0..=transmitters + 2)?
        } else {
            k % transmitters.max(1)
        };
        let Ok(mut event) = MeasurementEvent::new(time, transmitter, receivers) else {
            continue;
        };
        for receiver in 0..receivers {
            if u.ratio(1, 10)? {
                continue;
            }
            let range = if u.ratio(1, 16)? {
                f64::arbitrary(u)?
            } else {
                number(u, 1.0, 6.0)?
            };
            let _ = event.set_range(receiver, range);
        }
        out.push(event);
    }
    Ok(out)
}

/// Inputs of every kind between the ranges of `events`, in time order
/// mostly (a reading's time is drawn near its event's).
pub fn inputs(u: &mut Unstructured, events: &[MeasurementEvent]) -> arbitrary::Result<Vec<Input>> {
    let mut out = Vec::with_capacity(2 * events.len());
    for event in events {
        out.push(Input::Ranges(*event));
        let time = event.emitted_at() + number(u, -0.01, 0.05)?;
        let reading = match u.int_in_range(0..=4)? {
            0 => usat::input::Odometry::new(time, number(u, -2.0, 2.0)?, number(u, -2.0, 2.0)?)
                .map(Input::Odometry),
            1 => usat::input::Gyro::new(time, number(u, -2.0, 2.0)?).map(Input::Gyro),
            2 => usat::input::Heading::new(time, number(u, -4.0, 4.0)?, decade(u, -6, 1)?)
                .map(Input::Heading),
            _ => continue,
        };
        if let Ok(reading) = reading {
            out.push(reading);
        }
    }
    Ok(out)
}

/// The text before the first NUL byte of `data` (lossily UTF-8), and the
/// bytes after it, for the structured part of an input: so that a seed
/// file can be a plain setup file or log.
pub fn text_then_bytes(data: &[u8]) -> (String, Unstructured<'_>) {
    let end = data.iter().position(|&b| b == 0).unwrap_or(data.len());
    let rest = data.get(end + 1..).unwrap_or(&[]);
    (
        String::from_utf8_lossy(&data[..end]).into_owned(),
        Unstructured::new(rest),
    )
}

/// Panics unless `p` is finite, symmetric and positive semi-definite to
/// 10⁻⁹ of its largest eigenvalue: the crate's promise for any covariance
/// it gives.
pub fn assert_sound(p: &DMatrix<f64>, what: &str) {
    assert!(p.iter().all(|v| v.is_finite()), "{what}: not finite: {p}");
    assert_eq!(p, &p.transpose(), "{what}: not symmetric");
    let eigenvalues = p.clone().symmetric_eigen().eigenvalues;
    let largest = eigenvalues.max().max(0.0);
    assert!(
        eigenvalues.min() >= -1e-9 * largest,
        "{what}: indefinite: {eigenvalues:?}"
    );
}

/// Panics unless every coordinate is finite.
pub fn assert_finite<'a>(values: impl IntoIterator<Item = &'a f64>, what: &str) {
    for v in values {
        assert!(v.is_finite(), "{what}: {v}");
    }
}
