//! Tracks a robot from a logged arrival file.
//!
//! ```text
//! cargo run --release --example track -- --setup data/sample/setup.toml \
//!     --log data/sample/arrivals.csv [--truth data/sample/truth.csv] \
//!     [--filter tight|paper|geometric|least-squares] [--smooth] [--out track.csv] [--plot track.svg]
//! ```
//!
//! Writes the track as CSV `time_s,x,y,z,heading_rad,sigma_x,sigma_y,sigma_z,sigma_heading`
//! (sigmas empty for estimators without a covariance), prints a summary of
//! the log (arrivals used, rows skipped and why, gaps, outliers rejected),
//! and with `--truth` the position and heading errors of estimates from
//! t = 0 on (the motion; earlier estimates are the stationary start).

use std::fs::File;
use std::io::{BufWriter, Write};

use plotters::prelude::*;
use usat::replay::read_arrivals_calibrated;
use usat::replay::{ArrivalLog, read_truth, truth_at};
use usat::setup::{FilterKind, Medium, Setup};
use usat::sim::ErrorAccumulator;
use usat::{
    Estimator, Geometric, LeastSquares, PaperEkf, PaperEkfConfig, PoseEstimate, Snapshot, TightEkf,
    VirtualSensorSource,
};

struct Options {
    setup: String,
    log: String,
    truth: Option<String>,
    filter: Option<FilterKind>,
    out: Option<String>,
    plot: Option<String>,
    smooth: bool,
}

fn usage() -> String {
    "usage: track --setup SETUP.toml --log ARRIVALS.csv [--truth TRUTH.csv] \
     [--filter tight|paper|geometric|least-squares] [--smooth] [--out TRACK.csv] [--plot TRACK.svg]"
        .into()
}

fn parse_options() -> Result<Options, String> {
    let mut o = Options {
        setup: String::new(),
        log: String::new(),
        truth: None,
        filter: None,
        out: None,
        plot: None,
        smooth: false,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg.as_str() {
            "--setup" => o.setup = value()?,
            "--log" => o.log = value()?,
            "--truth" => o.truth = Some(value()?),
            "--out" => o.out = Some(value()?),
            "--plot" => o.plot = Some(value()?),
            "--smooth" => o.smooth = true,
            "--filter" => {
                o.filter = Some(match value()?.as_str() {
                    "tight" => FilterKind::Tight,
                    "paper" => FilterKind::Paper,
                    "geometric" => FilterKind::Geometric,
                    "least-squares" => FilterKind::LeastSquares,
                    other => return Err(format!("unknown filter {other}\n{}", usage())),
                })
            }
            _ => return Err(usage()),
        }
    }
    if o.setup.is_empty() || o.log.is_empty() {
        return Err(usage());
    }
    Ok(o)
}

/// The height of every receiver when the body's height is known and all
/// receivers sit at one height in the body frame (a snapshot solves each
/// receiver with one solver); otherwise `None`, and height is estimated.
fn receiver_height(known: Option<f64>, body: &usat::Body) -> Option<f64> {
    let z0 = body.offsets().first()?.z;
    let level = body.offsets().iter().all(|o| (o.z - z0).abs() < 1e-9);
    if known.is_some() && !level {
        eprintln!(
            "known_height_m: receivers at different heights; the least-squares snapshot estimates height"
        );
    }
    known.filter(|_| level).map(|h| h + z0)
}

/// The estimator a run uses, kept concrete so its own counters can be read.
// One estimator per run: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Chosen {
    Tight(TightEkf),
    Paper(PaperEkf),
    Geometric(Snapshot<Geometric>),
    LeastSquares(Snapshot<LeastSquares>),
}

impl Chosen {
    fn as_estimator(&mut self) -> &mut dyn Estimator {
        match self {
            Chosen::Tight(e) => e,
            Chosen::Paper(e) => e,
            Chosen::Geometric(e) => e,
            Chosen::LeastSquares(e) => e,
        }
    }
}

/// Runs the estimator over the log; returns the estimates and a message for
/// each event the estimator refused.
fn run_estimator(
    estimator: &mut dyn Estimator,
    log: &ArrivalLog,
) -> (Vec<PoseEstimate>, Vec<String>) {
    let mut estimates = Vec::new();
    let mut refused = Vec::new();
    for event in &log.events {
        match estimator.update(event, None) {
            Ok(Some(estimate)) => estimates.push(estimate),
            Ok(None) => {}
            Err(e) => refused.push(format!("event at {} s: {e}", event.emitted_at())),
        }
    }
    (estimates, refused)
}

fn run(o: &Options) -> Result<(), String> {
    let read = |path: &str| std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"));
    let setup = Setup::from_toml(&read(&o.setup)?).map_err(|e| format!("{}: {e}", o.setup))?;
    let model = setup
        .range_model()
        .map_err(|e| format!("{}: {e}", o.setup))?;
    let transmitters = setup.transmitters();
    let body = setup.body().map_err(|e| format!("{}: {e}", o.setup))?;
    let calibration = setup
        .calibration()
        .map_err(|e| format!("{}: {e}", o.setup))?;
    let ids = (setup.transmitter_ids(), setup.receiver_ids());
    let log = read_arrivals_calibrated(&read(&o.log)?, &ids.0, &ids.1, &model, &calibration);

    let spec = setup.filter;
    let kind = o.filter.unwrap_or(spec.kind);
    let sigma = spec.range_sigma_m;
    let mut estimator = match kind {
        FilterKind::Tight => {
            let config = setup.tight_config().map_err(|e| e.to_string())?;
            Chosen::Tight(
                TightEkf::new(config, &transmitters, body.clone()).map_err(|e| e.to_string())?,
            )
        }
        FilterKind::Paper => {
            let mut config =
                PaperEkfConfig::default().with_firing_interval(setup.firing_interval_s);
            config.sensors = VirtualSensorSource::GeometricFixes;
            config.measurement.range = sigma;
            config.covariance_update = spec.covariance_update;
            Chosen::Paper(
                PaperEkf::new(config, &transmitters, body.clone()).map_err(|e| e.to_string())?,
            )
        }
        FilterKind::Geometric => Chosen::Geometric(
            Snapshot::new(
                Geometric {
                    range_sigma: sigma,
                    ..Geometric::default()
                },
                &transmitters,
                body.clone(),
            )
            .map_err(|e| e.to_string())?,
        ),
        FilterKind::LeastSquares => Chosen::LeastSquares(
            Snapshot::new(
                LeastSquares {
                    range_sigma: sigma,
                    known_height: receiver_height(spec.known_height_m, &body),
                    ..LeastSquares::default()
                },
                &transmitters,
                body.clone(),
            )
            .map_err(|e| e.to_string())?,
        ),
    };
    let (estimates, refused) = run_estimator(estimator.as_estimator(), &log);
    let rejected = match &estimator {
        Chosen::Tight(f) => Some((f.rejected_ranges(), f.manoeuvres(), f.restarts())),
        _ => None,
    };

    // Summary.
    let gaps = log
        .events
        .windows(2)
        .filter(|w| w[1].emitted_at() - w[0].emitted_at() > 1.5 * setup.firing_interval_s)
        .count();
    println!(
        "{}: {} firings, {} arrivals used, {} rows skipped",
        o.log,
        log.events.len(),
        log.rows_used,
        log.issues.len()
    );
    for issue in log.issues.iter().take(20) {
        println!("  {}: {issue}", o.log);
    }
    if log.issues.len() > 20 {
        println!("  … and {} more skipped rows", log.issues.len() - 20);
    }
    println!("  gaps (missing firings): {gaps}");
    if let Some((outliers, manoeuvres, restarts)) = rejected {
        println!(
            "  ranges rejected as outliers: {outliers}; manoeuvres: {manoeuvres}; restarts: {restarts}"
        );
    }
    for r in refused.iter().take(10) {
        println!("  refused {r}");
    }
    println!("{kind:?}: {} estimates", estimates.len());
    let estimates = if o.smooth {
        // Offline: the forward pass and a time-reversed one, their whole
        // states combined at each epoch (track::smooth_states).
        if kind != FilterKind::Tight || setup.medium != Medium::Radio {
            return Err(
                "--smooth needs the tight filter and a radio setup (negligible flight times)"
                    .into(),
            );
        }
        let config = setup.tight_config().map_err(|e| e.to_string())?;
        let smoothed = usat::track::smooth_states(&log.events, || {
            TightEkf::new(config, &transmitters, body.clone())
        })
        .map_err(|e| e.to_string())?;
        println!(
            "smoothed (forward and time-reversed passes, whole state): {} epoch estimates",
            smoothed.estimates.len()
        );
        smoothed.estimates
    } else {
        estimates
    };

    if let Some(path) = &o.out {
        let mut out = File::create(path)
            .map(BufWriter::new)
            .map_err(|e| format!("{path}: {e}"))?;
        let write = |out: &mut BufWriter<File>| -> std::io::Result<()> {
            writeln!(
                out,
                "time_s,x,y,z,heading_rad,sigma_x,sigma_y,sigma_z,sigma_heading"
            )?;
            for e in &estimates {
                let p = e.pose.position;
                let sigmas = match e.covariance {
                    Some(c) => (0..4)
                        .map(|k| format!("{:.6}", c[(k, k)].max(0.0).sqrt()))
                        .collect::<Vec<_>>()
                        .join(","),
                    None => ",,,".to_string(),
                };
                writeln!(
                    out,
                    "{:.6},{:.6},{:.6},{:.6},{:.6},{sigmas}",
                    e.time, p.x, p.y, p.z, e.pose.heading
                )?;
            }
            Ok(())
        };
        write(&mut out).map_err(|e| format!("{path}: {e}"))?;
        println!("track -> {path}");
    }

    let mut truth_rows = Vec::new();
    if let Some(path) = &o.truth {
        let (rows, issues) = read_truth(&read(path)?);
        for issue in &issues {
            println!("  {path}: {issue}");
        }
        let mut errors = ErrorAccumulator::default();
        for e in estimates.iter().filter(|e| e.time >= 0.0) {
            if let Some(truth) = truth_at(&rows, e.time) {
                errors.add(&e.pose, &truth);
            }
        }
        let m = errors.metrics();
        println!(
            "error vs {path} ({} estimates, t >= 0): position RMS {:.2} mm, max {:.2} mm; heading RMS {:.3}°, max {:.3}°",
            m.estimates,
            m.position.rms * 1e3,
            m.position.max * 1e3,
            m.heading.rms.to_degrees(),
            m.heading.max.to_degrees()
        );
        truth_rows = rows;
    }

    if let Some(path) = &o.plot {
        plot(path, &transmitters, &estimates, &truth_rows).map_err(|e| format!("{path}: {e}"))?;
        println!("plot -> {path}");
    }
    Ok(())
}

fn plot(
    path: &str,
    transmitters: &[usat::Transmitter],
    estimates: &[PoseEstimate],
    truth: &[(f64, usat::Pose)],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (900, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(680);
    let xs = transmitters.iter().map(|t| t.position.x);
    let ys = transmitters.iter().map(|t| t.position.y);
    let (x0, x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let mut room = ChartBuilder::on(&top)
        .caption("Room from above", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((x0 - 0.5)..(x1 + 0.5), (y0 - 0.5)..(y1 + 0.5))?;
    room.configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()?;
    room.draw_series(
        transmitters
            .iter()
            .map(|t| TriangleMarker::new((t.position.x, t.position.y), 9, RED.filled())),
    )?
    .label("transmitters")
    .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, RED.filled()));
    if !truth.is_empty() {
        room.draw_series(LineSeries::new(
            truth.iter().map(|(_, p)| (p.position.x, p.position.y)),
            BLACK.stroke_width(2),
        ))?
        .label("truth")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    }
    room.draw_series(LineSeries::new(
        estimates
            .iter()
            .map(|e| (e.pose.position.x, e.pose.position.y)),
        &BLUE,
    ))?
    .label("estimate")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    room.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;

    let errors: Vec<(f64, f64)> = estimates
        .iter()
        .filter_map(|e| {
            truth_at(truth, e.time).map(|t| (e.time, (e.pose.position - t.position).norm() * 1e3))
        })
        .collect();
    if !errors.is_empty() {
        let t0 = errors.first().map_or(0.0, |e| e.0);
        let t1 = errors.last().map_or(1.0, |e| e.0).max(t0 + 1e-3);
        let top_error = errors.iter().map(|e| e.1).fold(1.0, f64::max) * 1.1;
        let mut chart = ChartBuilder::on(&bottom)
            .caption("Position error", ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(t0..t1, 0.0..top_error)?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc("|error| [mm]")
            .draw()?;
        chart.draw_series(LineSeries::new(errors, &BLUE))?;
    }
    root.present()?;
    Ok(())
}

fn main() {
    if let Err(message) = parse_options().and_then(|o| run(&o)) {
        eprintln!("{message}");
        std::process::exit(1);
    }
}
