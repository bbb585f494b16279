//! The `usat` binary as a script sees it: outputs and exit codes, run from
//! a directory other than the checkout.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn usat(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_usat"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the usat binary runs")
}

fn sample(file: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/sample")
        .join(file)
        .to_string_lossy()
        .into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("usat-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

#[test]
fn simulate_then_track_scores_the_track() {
    let dir = scratch("track");
    let setup = sample("setup.toml");
    let out = usat(
        &dir,
        &[
            "simulate", "--setup", &setup, "--log", "a.csv", "--truth", "t.csv",
        ],
    );
    assert!(out.status.success(), "{out:?}");
    let out = usat(
        &dir,
        &[
            "track", "--setup", &setup, "--log", "a.csv", "--truth", "t.csv", "--out", "k.csv",
        ],
    );
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    let rms: f64 = text
        .split("position RMS ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|mm| mm.parse().ok())
        .unwrap_or_else(|| panic!("no position RMS in {text}"));
    assert!(rms > 0.5 && rms < 15.0, "position RMS {rms} mm");
    let track = std::fs::read_to_string(dir.join("k.csv")).unwrap();
    // A header, then one row per estimate (the sample run is 88 firings).
    assert!(track.lines().count() > 50, "{track}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_shipped_sample_log_tracks() {
    let dir = scratch("sample");
    let out = usat(
        &dir,
        &[
            "track",
            "--setup",
            &sample("setup.toml"),
            "--log",
            &sample("arrivals.csv"),
            "--truth",
            &sample("truth.csv"),
        ],
    );
    assert!(out.status.success(), "{out:?}");
    assert!(stdout(&out).contains("position RMS"));
    std::fs::remove_dir_all(dir).ok();
}

/// `--smooth` smooths the paper's own medium, and does better than the
/// filter on the shipped log.
#[test]
fn the_shipped_ultrasonic_log_smooths_better_than_it_tracks() {
    let dir = scratch("smooth");
    let rms = |smooth: bool| {
        let (setup, log, truth) = (
            sample("setup.toml"),
            sample("arrivals.csv"),
            sample("truth.csv"),
        );
        let mut args = vec!["track", "--setup", &setup, "--log", &log, "--truth", &truth];
        if smooth {
            args.push("--smooth");
        }
        let out = usat(&dir, &args);
        assert!(out.status.success(), "{out:?}");
        let text = stdout(&out);
        text.split("position RMS ")
            .nth(1)
            .and_then(|rest| rest.split(' ').next())
            .and_then(|mm| mm.parse::<f64>().ok())
            .unwrap_or_else(|| panic!("no position RMS in {text}"))
    };
    let (filtered, smoothed) = (rms(false), rms(true));
    assert!(
        smoothed < 0.8 * filtered,
        "{smoothed} mm smoothed, {filtered} mm filtered"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn exit_codes_tell_usage_io_and_content_apart() {
    let dir = scratch("codes");
    let code = |args: &[&str]| usat(&dir, args).status.code();
    assert_eq!(code(&["no-such-command"]), Some(2));
    assert_eq!(
        code(&["track", "--log", "x.csv"]),
        Some(2),
        "--setup missing"
    );
    assert_eq!(
        code(&["track", "--setup", "missing.toml", "--log", "x.csv"]),
        Some(3)
    );
    std::fs::write(dir.join("bad.toml"), "firing_interval_s = -1\n").unwrap();
    assert_eq!(
        code(&["track", "--setup", "bad.toml", "--log", "x.csv"]),
        Some(4)
    );
    // A log with no usable firing gives no estimate: the run failed.
    std::fs::write(
        dir.join("empty.csv"),
        "time_s,transmitter_id,receiver_id,tof_s\n",
    )
    .unwrap();
    let setup = sample("setup.toml");
    assert_eq!(
        code(&["track", "--setup", &setup, "--log", "empty.csv"]),
        Some(1)
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn accuracy_csv_has_its_header_and_rows() {
    let dir = scratch("accuracy");
    let out = usat(
        &dir,
        &["accuracy", "static", "--format", "csv", "--fixes", "200"],
    );
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("layout,solver,axis,rms_mm,crlb_mm"));
    // Layout S: three solvers × four axes; layout F: the inverse-matrix
    // method rejects it (said on stderr), two solvers × four axes.
    assert_eq!(lines.count(), 20);
    assert!(String::from_utf8_lossy(&out.stderr).contains("F,inverse_matrix"));
    std::fs::remove_dir_all(dir).ok();
}

/// The pose bound in a setup's room: one row per height setting and cycle
/// count, the bound shrinking as the root of the cycles, and a point given
/// as x,y,z.
#[test]
fn the_pose_bound_of_a_setups_room() {
    let dir = scratch("pose-bound");
    let setup = sample("setup.toml");
    let args = [
        "accuracy", "pose", "--setup", &setup, "--point", "2.5,2,0", "--cycles", "1,4", "--format",
        "csv",
    ];
    let out = usat(&dir, &args);
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(
        text.lines().next(),
        Some("height,cycles,x_mm,y_mm,z_mm,p_mm,heading_deg,alpha")
    );
    assert_eq!(rows.len(), 4);
    let x = |row: &Vec<&str>| row[2].parse::<f64>().unwrap();
    // Height known: α's prior counts as much in one cycle as in four, so
    // the horizontal bound shrinks by nearly, not exactly, 2.
    let (one, four) = (x(&rows[2]), x(&rows[3]));
    assert!(
        rows[2][0] == "known" && (1.8..2.01).contains(&(one / four)),
        "{rows:?}"
    );
    assert_eq!(rows[2][4], "0.0000");
    let short = usat(
        &dir,
        &["accuracy", "pose", "--setup", &setup, "--point", "2.5,2"],
    );
    assert_eq!(short.status.code(), Some(1), "{short:?}");
    std::fs::remove_dir_all(dir).ok();
}

/// The bound along a setup's simulated run: rows in pairs (height
/// estimated, known), the height's knowledge never hurting, the bound
/// shrinking as the ranges add up, looser for wheels of unknown scale; a
/// bad --every or scale spread is refused.
#[test]
fn the_path_bound_along_a_setups_run() {
    let dir = scratch("path-bound");
    let setup = sample("setup.toml");
    let args = [
        "accuracy", "path", "--setup", &setup, "--every", "1", "--format", "csv",
    ];
    let out = usat(&dir, &args);
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    assert_eq!(
        text.lines().next(),
        Some("time_s,height,x_mm,y_mm,z_mm,p_mm,heading_deg")
    );
    let rows: Vec<Vec<&str>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert!(rows.len() >= 8 && rows.len().is_multiple_of(2), "{rows:?}");
    let p = |row: &Vec<&str>| row[5].parse::<f64>().unwrap();
    for pair in rows.chunks(2) {
        assert_eq!((pair[0][1], pair[1][1]), ("estimated", "known"));
        assert_eq!(pair[0][0], pair[1][0]);
        assert!(p(&pair[1]) <= p(&pair[0]), "{pair:?}");
    }
    let (first, last) = (&rows[0], &rows[rows.len() - 2]);
    assert!(p(last) < 0.5 * p(first), "{first:?} {last:?}");
    // Wheels of unknown scale: the bound is looser by the end of the run.
    let scaled: Vec<&str> = args
        .iter()
        .copied()
        .chain(["--speed-scale-sigma", "0.05"])
        .collect();
    let out = usat(&dir, &scaled);
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    let last_scaled: Vec<&str> = text.lines().rev().nth(1).unwrap().split(',').collect();
    assert_eq!(last_scaled[0], last[0]);
    assert!(p(&last_scaled) > p(last), "{last_scaled:?} {last:?}");
    for bad_args in [
        &["accuracy", "path", "--setup", &setup, "--every", "0"][..],
        &[
            "accuracy",
            "path",
            "--setup",
            &setup,
            "--speed-scale-sigma=-1",
        ][..],
    ] {
        let bad = usat(&dir, bad_args);
        assert_eq!(bad.status.code(), Some(1), "{bad:?}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn simulated_odometry_and_gyro_logs_are_tracked() {
    let dir = scratch("sensors");
    let setup = sample("setup.toml");
    let out = usat(
        &dir,
        &[
            "simulate",
            "--setup",
            &setup,
            "--log",
            "a.csv",
            "--truth",
            "t.csv",
            "--odometry",
            "o.csv",
            "--gyro",
            "g.csv",
        ],
    );
    assert!(out.status.success(), "{out:?}");
    let heading = |args: &[&str]| {
        let out = usat(&dir, args);
        assert!(out.status.success(), "{out:?}");
        let text = stdout(&out);
        assert!(!text.contains("refused"), "{text}");
        text.split("heading RMS ")
            .nth(1)
            .and_then(|rest| rest.split('°').next())
            .and_then(|deg| deg.parse::<f64>().ok())
            .unwrap_or_else(|| panic!("no heading RMS in {text}"))
    };
    // The filter with sensors runs the configured motion model alone (the
    // sensors measure what the motion mix guesses at): so does the filter
    // it is compared with.
    let text = std::fs::read_to_string(&setup).unwrap();
    let unmixed = dir.join("unmixed.toml");
    std::fs::write(
        &unmixed,
        text.replacen("[filter]\n", "[filter]\nmotion_mix = false\n", 1),
    )
    .unwrap();
    let unmixed = unmixed.to_string_lossy().into_owned();
    let track = |setup: &str| {
        [
            "track", "--setup", setup, "--log", "a.csv", "--truth", "t.csv",
        ]
        .map(str::to_owned)
    };
    let ranges_only = heading(&track(&unmixed).each_ref().map(String::as_str));
    let mut with_sensors = track(&setup).to_vec();
    with_sensors.extend(["--odometry", "o.csv", "--gyro", "g.csv"].map(str::to_owned));
    let with_sensors: Vec<&str> = with_sensors.iter().map(String::as_str).collect();
    // The sample run measured: 0.327° from the ranges, 0.210° with both.
    assert!(heading(&with_sensors) < 0.8 * ranges_only);
    std::fs::remove_dir_all(dir).ok();
}

/// The hard cases' report: every one-receiver row gives its RMS and the
/// bound beside it as numbers where they belong, the bound below twice the
/// RMS (a filter comes below it only where the simulated air is exactly
/// as its α prior's mean says, and then by little).
#[test]
fn robustness_reports_each_one_receiver_row_with_its_bound() {
    let dir = scratch("robustness");
    let out = usat(&dir, &["robustness", "--runs", "2"]);
    assert!(out.status.success(), "{out:?}");
    let text = stdout(&out);
    let rows: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("One receiver"))
        .collect();
    assert_eq!(rows.len(), 9, "{text}");
    for row in rows {
        let number_before = |marker: &str| -> f64 {
            let head = &row[..row.find(marker).unwrap_or_else(|| panic!("{row}"))];
            let word = head.rsplit(' ').next().unwrap();
            word.parse().unwrap_or_else(|_| panic!("{row}"))
        };
        let rms = number_before(" mm RMS");
        let bound = number_before("), heading");
        assert!(rms > 0.0 && bound > 0.0 && bound < 2.0 * rms, "{row}");
    }
    std::fs::remove_dir_all(dir).ok();
}

/// A reader that stops early (`usat … | head -1`) closes the pipe: the
/// command ends quietly, with no panic and no backtrace on stderr.
#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    let dir = scratch("pipe");
    let mut child = Command::new(env!("CARGO_BIN_EXE_usat"))
        .current_dir(&dir)
        .args(["accuracy", "static", "--format", "csv", "--fixes", "200"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the usat binary runs");
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is gone: every later line meets a closed pipe.
    assert_eq!(first.trim(), "layout,solver,axis,rms_mm,crlb_mm");
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!stderr.contains("Broken pipe"), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    std::fs::remove_dir_all(dir).ok();
}

/// A truth without headings scores the position only and says so; a truth
/// with no usable row is refused (exit 4), never scored as 0.00 mm; the
/// NEES is printed beside the RMS.
#[test]
fn scoring_cannot_mislead() {
    let dir = scratch("score");
    let setup = sample("setup.toml");
    let out = usat(
        &dir,
        &[
            "simulate", "--setup", &setup, "--log", "a.csv", "--truth", "t.csv",
        ],
    );
    assert!(out.status.success(), "{out:?}");
    let truth = std::fs::read_to_string(dir.join("t.csv")).unwrap();
    let planar: String = truth
        .lines()
        .map(|line| match line.rsplit_once(',') {
            Some((pose, _)) if !line.starts_with("time") => format!("{pose},NaN\n"),
            _ => format!("{line}\n"),
        })
        .collect();
    std::fs::write(dir.join("planar.csv"), planar).unwrap();
    std::fs::write(dir.join("none.csv"), "time_s,x,y,z,heading_rad\n1,2,3\n").unwrap();
    let track = |truth: &str| {
        usat(
            &dir,
            &[
                "track", "--setup", &setup, "--log", "a.csv", "--truth", truth,
            ],
        )
    };
    let full = track("t.csv");
    let text = stdout(&full);
    assert!(text.contains("heading RMS"), "{text}");
    assert!(text.contains("NEES: x–y "), "{text}");
    let planar = track("planar.csv");
    assert!(planar.status.success(), "{planar:?}");
    let text = stdout(&planar);
    assert!(text.contains("heading not scored"), "{text}");
    assert!(!text.contains("malformed"), "{text}");
    let rms = |text: &str| -> f64 {
        let rest = text.split("position RMS ").nth(1).unwrap();
        rest.split(' ').next().unwrap().parse().unwrap()
    };
    assert_eq!(rms(&text), rms(&stdout(&full)), "the same positions scored");
    let none = track("none.csv");
    assert_eq!(none.status.code(), Some(4), "{none:?}");
    let stderr = String::from_utf8_lossy(&none.stderr);
    assert!(stderr.contains("no usable truth row"), "{stderr}");
    std::fs::remove_dir_all(dir).ok();
}
