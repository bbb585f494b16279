//! The log readers and writers: every content line of any text is used or
//! reported (the first may be a header), and what a writer writes reads
//! back as it was, or the writer refuses.
#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use usat::RangeEquation;
use usat::replay::{
    read_arrivals, read_gyro, read_odometry, read_track, read_truth, write_arrivals, write_gyro,
    write_odometry, write_truth,
};

fuzz_target!(|data: &[u8]| {
    let (text, mut rest) = usat_fuzz::text_then_bytes(data);
    let _ = run(text, &mut rest);
});

/// The content lines of `text` (not blank, not a comment), less a first
/// one that is a header (`time_s` and then no number).
fn content_lines(text: &str) -> usize {
    let mut lines = text.lines().filter(|l| {
        let t = l.trim();
        !t.is_empty() && !t.starts_with('#')
    });
    let header = lines.clone().next().is_some_and(|first| {
        let mut parts = first.split(',').map(str::trim);
        parts.next() == Some("time_s") && parts.all(|p| p.parse::<f64>().is_err())
    });
    lines.by_ref().count() - usize::from(header)
}

fn run(text: String, u: &mut Unstructured) -> arbitrary::Result<()> {
    let text: String = if !text.is_empty() || u.arbitrary::<bool>()? {
        text
    } else {
        // Rows that parse more often: numbers and commas.
        let mut s = String::new();
        for _ in 0..u.int_in_range(0..=64)? {
            for k in 0..u.int_in_range(1..=6)? {
                if k > 0 {
                    s.push(',');
                }
                match u.int_in_range(0..=5)? {
                    0 => s.push_str(&format!("{}", u.arbitrary::<f64>()?)),
                    1 => s.push_str(&format!("{}", u.int_in_range(0..=6)?)),
                    2 => s.push_str("time_s"),
                    _ => s.push_str(&format!("{:.6}", usat_fuzz::number(u, -1.0, 20.0)?)),
                }
            }
            s.push(if u.ratio(1, 16)? { '\r' } else { '\n' });
        }
        s
    };
    let lines = content_lines(&text);
    let ids = [1, 2, 3, 4];
    let Ok(model) = RangeEquation::new(
        usat_fuzz::number(u, 300.0, 400.0)?,
        usat_fuzz::number(u, -0.01, 0.01)?,
    ) else {
        return Ok(());
    };
    let log = read_arrivals(&text, &ids, &ids, &model);
    assert_eq!(log.rows_used + log.issues.len(), lines, "arrivals: {log:?}");
    let mut out = Vec::new();
    if write_arrivals(&log.events, &ids, &ids, &model, &mut out).is_ok() {
        let again = read_arrivals(std::str::from_utf8(&out).unwrap(), &ids, &ids, &model);
        assert!(again.issues.is_empty(), "{:?}", again.issues);
        assert_eq!(again.events.len(), log.events.len());
        for (a, b) in again.events.iter().zip(&log.events) {
            assert_eq!(a.transmitter(), b.transmitter());
            // Times and ranges are written to a resolution, not exactly.
            assert!((a.emitted_at() - b.emitted_at()).abs() <= 1e-6 * (1.0 + b.emitted_at().abs()));
            for (x, y) in a.ranges().iter().zip(b.ranges()) {
                match (x, y) {
                    (Some(x), Some(y)) => {
                        assert!((x - y).abs() <= 1e-6 * (1.0 + y.abs()), "{x} {y}")
                    }
                    (None, None) => {}
                    _ => panic!("a range lost: {a:?} {b:?}"),
                }
            }
        }
    }
    let (truth, issues) = read_truth(&text);
    assert_eq!(truth.len() + issues.len(), lines, "truth");
    let mut out = Vec::new();
    write_truth(&truth, &mut out).unwrap();
    let (again, issues) = read_truth(std::str::from_utf8(&out).unwrap());
    assert!(issues.is_empty(), "{issues:?}");
    assert_eq!(again.len(), truth.len());
    let (track, issues) = read_track(&text);
    // A track file is read by its first five fields (the pose; then come
    // its standard deviations), its header too.
    let poses: String = text
        .lines()
        .map(|l| l.splitn(6, ',').take(5).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    assert_eq!(track.len() + issues.len(), content_lines(&poses), "track");
    let (odometry, issues) = read_odometry(&text);
    assert_eq!(odometry.len() + issues.len(), lines, "odometry");
    let mut out = Vec::new();
    write_odometry(&odometry, &mut out).unwrap();
    let (again, issues) = read_odometry(std::str::from_utf8(&out).unwrap());
    assert!(issues.is_empty(), "{issues:?}");
    assert_eq!(again.len(), odometry.len());
    let width = usat_fuzz::decade(u, -3, 2)?;
    if let Ok((wheels, issues)) = usat::replay::read_wheel_speeds(&text, width) {
        assert_eq!(wheels.len() + issues.len(), lines, "wheels");
        assert!(
            wheels
                .iter()
                .all(|o| o.speed.is_finite() && o.yaw_rate.is_finite())
        );
    }
    let (gyro, issues) = read_gyro(&text);
    assert_eq!(gyro.len() + issues.len(), lines, "gyro");
    let mut out = Vec::new();
    write_gyro(&gyro, &mut out).unwrap();
    let (again, issues) = read_gyro(std::str::from_utf8(&out).unwrap());
    assert!(issues.is_empty(), "{issues:?}");
    assert_eq!(again.len(), gyro.len());
    Ok(())
}
