//! `usat accuracy`: solvers and detectors against the Cramér–Rao bound.

use usat::bound::AxisErrors;
use usat::geometry::{paper_layout_flat, paper_layout_sloped};
use usat::nalgebra::Point3;
use usat::signal::{ArrivalDetector, DetectorSettings, DetectorVisitor, each_detector};
use usat::sim::accuracy::{ArrivalTrials, StaticTrials};

use crate::failure::Failure;

/// Measure accuracy against the Cramér–Rao bound.
#[derive(clap::Subcommand)]
pub enum Command {
    Static(StaticOptions),
    Toa(ToaOptions),
    Pose(PoseOptions),
    Path(PathOptions),
}

/// Static accuracy of the three solvers against the Cramér–Rao bound.
///
/// A stationary receiver in the paper's room (layouts S and F), Gaussian
/// range noise, --fixes fixes per solver and layout. Prints each solver's
/// RMS error per axis and in 3-D beside the bound for that geometry.
///
/// CSV rows: layout,solver,axis,rms_mm,crlb_mm with axis one of x,y,z,p (p
/// the 3-D error). A solver that rejects a layout (the inverse-matrix
/// method on layout F) prints no rows; the reason goes to stderr.
#[derive(clap::Args)]
pub struct StaticOptions {
    /// Output format.
    #[arg(long, value_parser = ["text", "csv"], default_value = "text")]
    format: String,
    /// The receiver's position, metres: x,y,z.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 1.0, 0.0])]
    point: Vec<f64>,
    /// Range noise σ, metres.
    #[arg(long, default_value_t = 0.006)]
    range_sigma: f64,
    /// Fixes per solver and layout.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
    fixes: u64,
    /// Seed of the range noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Arrival-time accuracy of each detector against the Cramér–Rao bound.
///
/// A 40 kHz, 10-cycle Hann burst sampled at 1 MHz arrives at a random
/// fractional delay between 4 and 6 ms in a 10 ms window; white Gaussian
/// noise sets the SNR (burst power over noise power), 0 to 30 dB. Each
/// detector is first calibrated at 30 dB.
///
/// CSV rows: detector,snr_db,rms_us,bias_us,detect_rate,crlb_us (RMS and
/// bias over the detected trials, after calibration).
#[derive(clap::Args)]
pub struct ToaOptions {
    /// Output format.
    #[arg(long, value_parser = ["text", "csv"], default_value = "text")]
    format: String,
    /// Trials per detector and SNR.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..))]
    trials: u64,
}

/// The Cramér–Rao bound of a standing robot's pose in a setup's room.
///
/// The setup's transmitters and receivers, the robot standing at --point
/// with --heading, every transmitter ranging every receiver once a cycle
/// with the setup filter's range σ (or --range-sigma). Prints the bound on
/// x, y, z, the heading and α after each of --cycles, with the height and
/// α estimated (α's prior from the setup filter) and with the height known:
/// how well any filter can do there, and what telling it the floor is
/// worth.
///
/// CSV rows: height,cycles,x_mm,y_mm,z_mm,p_mm,heading_deg,alpha with
/// height `estimated` or `known` (heading empty when no range depends on
/// it, α empty when the setup's filter does not estimate it).
#[derive(clap::Args)]
pub struct PoseOptions {
    /// Setup file (TOML): transmitters, receivers, filter.
    #[arg(long)]
    setup: String,
    /// Output format.
    #[arg(long, value_parser = ["text", "csv"], default_value = "text")]
    format: String,
    /// The body's reference point, metres: x,y,z.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 1.0, 0.0])]
    point: Vec<f64>,
    /// The body's heading, degrees counter-clockwise from +x.
    #[arg(long, default_value_t = 45.0)]
    heading: f64,
    /// Range noise σ, metres (default: the setup filter's).
    #[arg(long)]
    range_sigma: Option<f64>,
    /// Cycle counts to report.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 4, 25, 100])]
    cycles: Vec<usize>,
}

/// The Cramér–Rao bound along a setup's simulated run, path known.
///
/// The setup's [simulation] run --seed, as a robot whose path relative to
/// its start is known exactly (perfect wheels) would see it: after each
/// firing, the bound on its position and heading then, from every range
/// so far, with the height estimated and known (α's prior from the setup
/// filter). Printed every --every seconds, and as the RMS over all
/// firings: no estimator with odometry or without beats it on that run.
/// With --speed-scale-sigma the path's length is known only to that
/// fraction (wheels whose scale error the filter learns).
///
/// CSV rows: time_s,height,x_mm,y_mm,z_mm,p_mm,heading_deg (heading empty
/// while no range depends on it).
#[derive(clap::Args)]
pub struct PathOptions {
    /// Setup file (TOML) with a [simulation] section.
    #[arg(long)]
    setup: String,
    /// Output format.
    #[arg(long, value_parser = ["text", "csv"], default_value = "text")]
    format: String,
    /// Seed of the simulated run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seconds between the printed points.
    #[arg(long, default_value_t = 0.5)]
    every: f64,
    /// The path's length scale is unknown, to this fraction (0.05: wheels
    /// within ±5 %); by default it is known.
    #[arg(long)]
    speed_scale_sigma: Option<f64>,
}

pub fn run(command: &Command) -> Result<(), Failure> {
    match command {
        Command::Static(o) => run_static(o),
        Command::Toa(o) => run_toa(o),
        Command::Pose(o) => run_pose(o),
        Command::Path(o) => run_path(o),
    }
}

fn run_path(o: &PathOptions) -> Result<(), Failure> {
    use usat::bound::PathBound;
    if !(o.every.is_finite() && o.every > 0.0) {
        return Err(Failure::Run(
            "--every needs a positive number of seconds".into(),
        ));
    }
    let setup = crate::failure::setup(&o.setup)?;
    let Some(scenario) = setup.scenario()? else {
        return Err(Failure::Run(format!(
            "{}: no [simulation] section",
            o.setup
        )));
    };
    let filter = setup.tight_config()?;
    let alpha_prior_sigma = filter.estimate_alpha.then_some(filter.alpha_prior_sigma);
    let along = |known_height| {
        PathBound {
            alpha_prior_sigma,
            known_height,
            speed_scale_sigma: o.speed_scale_sigma,
            offset_prior_sigma: filter.range_offset.map(|r| r.prior_sigma),
        }
        .along(&scenario, o.seed)
    };
    let (estimated, known) = (along(false)?, along(true)?);
    // From the firing that completes the first cycle: before it a few
    // ranges fix the unknowns only barely (one transmitter's ranges to
    // the body put its bound in kilometres), and no estimator starts.
    let cycle = scenario.transmitters.len();
    let from = scenario
        .simulate(o.seed)?
        .nth(cycle - 1)
        .map_or(f64::INFINITY, |f| f.event.emitted_at());
    let csv = o.format == "csv";
    path_header(o, csv);
    path_rows(o, csv, from, &estimated, &known);
    if !csv {
        let times = || {
            estimated
                .points()
                .iter()
                .map(|p| p.time)
                .filter(|&t| t >= from)
        };
        let rms =
            |bound: &usat::bound::Along| bound.position_rms(times()).map_or(f64::NAN, |r| r * 1e3);
        crate::outln!(
            "RMS over the {} firings from the first full cycle: {:.2} mm, height known {:.2} mm",
            times().count(),
            rms(&estimated),
            rms(&known)
        );
    }
    Ok(())
}

/// The header of `usat accuracy path`'s table.
fn path_header(o: &PathOptions, csv: bool) {
    if csv {
        crate::outln!("time_s,height,x_mm,y_mm,z_mm,p_mm,heading_deg");
    } else {
        let path = o.speed_scale_sigma.map_or("path known".into(), |s| {
            format!("path known but for its length (±{:.1} %)", s * 100.0)
        });
        crate::outln!(
            "Cramér–Rao bound along the run of {} (seed {}), {path}: position mm, heading °",
            o.setup,
            o.seed
        );
        crate::outln!(
            "{:>8}{:>10}{:>10}{:>10}{:>10}{:>11}   {:>16}{:>11}",
            "t s",
            "x",
            "y",
            "z",
            "3-D",
            "heading",
            "3-D, height known",
            "heading"
        );
    }
}

/// The rows of `usat accuracy path`'s table, every `--every` seconds from
/// `from`: the bound with the height estimated beside it known.
fn path_rows(
    o: &PathOptions,
    csv: bool,
    from: f64,
    estimated: &usat::bound::Along,
    known: &usat::bound::Along,
) {
    let degrees =
        |h: Option<f64>, none: &str| h.map_or(none.into(), |h| format!("{:.4}", h.to_degrees()));
    let mut next = from;
    for (a, b) in estimated.points().iter().zip(known.points()) {
        if a.time < next {
            continue;
        }
        next = a.time + o.every;
        if csv {
            for (label, p) in [("estimated", a), ("known", b)] {
                let e = p.bound.position;
                crate::outln!(
                    "{:.4},{label},{:.4},{:.4},{:.4},{:.4},{}",
                    p.time,
                    e.x * 1e3,
                    e.y * 1e3,
                    e.z * 1e3,
                    e.p * 1e3,
                    degrees(p.bound.heading, "")
                );
            }
        } else {
            let e = a.bound.position;
            crate::outln!(
                "{:>8.3}{:>10.2}{:>10.2}{:>10.2}{:>10.2}{:>11}   {:>16.2}{:>11}",
                a.time,
                e.x * 1e3,
                e.y * 1e3,
                e.z * 1e3,
                e.p * 1e3,
                degrees(a.bound.heading, "unseen"),
                b.bound.position.p * 1e3,
                degrees(b.bound.heading, "unseen")
            );
        }
    }
}

fn run_pose(o: &PoseOptions) -> Result<(), Failure> {
    use usat::bound::StandingBound;
    use usat::geometry::Pose;
    let [x, y, z] = o.point[..] else {
        return Err(Failure::Run("--point needs x,y,z".into()));
    };
    let setup = crate::failure::setup(&o.setup)?;
    let (transmitters, body) = (setup.transmitters(), setup.body()?);
    let filter = setup.tight_config()?;
    let pose = Pose::new(x, y, z, o.heading.to_radians());
    let range_sigma = o.range_sigma.unwrap_or(filter.range_sigma);
    let alpha_prior_sigma = filter.estimate_alpha.then_some(filter.alpha_prior_sigma);
    let csv = o.format == "csv";
    if csv {
        crate::outln!("height,cycles,x_mm,y_mm,z_mm,p_mm,heading_deg,alpha");
    } else {
        crate::outln!(
            "Cramér–Rao bound of a body standing at ({x}, {y}, {z}) m, heading {}°, σ_d = {} mm, {} transmitters × {} receivers a cycle",
            o.heading,
            range_sigma * 1e3,
            transmitters.len(),
            body.receiver_count()
        );
    }
    for known_height in [false, true] {
        let label = if known_height { "known" } else { "estimated" };
        if !csv {
            crate::outln!(
                "
height {label}"
            );
            crate::outln!(
                "{:>8}{:>10}{:>10}{:>10}{:>10}{:>12}{:>10}",
                "cycles",
                "x mm",
                "y mm",
                "z mm",
                "3-D mm",
                "heading °",
                "α"
            );
        }
        for &cycles in &o.cycles {
            let bound = StandingBound {
                range_sigma,
                cycles,
                alpha_prior_sigma,
                known_height,
                offset_prior_sigma: filter.range_offset.map(|r| r.prior_sigma),
            }
            .at(&transmitters, &body, &pose)?;
            pose_row(label, cycles, &bound, csv);
        }
    }
    Ok(())
}

/// One row of `usat accuracy pose`'s table.
fn pose_row(label: &str, cycles: usize, bound: &usat::bound::PoseBound, csv: bool) {
    let p = bound.position;
    if csv {
        // An unseen heading (one receiver on the body's axis) and
        // a known α leave their cells empty.
        let heading = bound
            .heading
            .map_or(String::new(), |h| format!("{:.5}", h.to_degrees()));
        let alpha = bound.alpha.map_or(String::new(), |a| format!("{a:.6}"));
        crate::outln!(
            "{label},{cycles},{:.4},{:.4},{:.4},{:.4},{heading},{alpha}",
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3,
            p.p * 1e3
        );
    } else {
        let heading = bound
            .heading
            .map_or("unseen".into(), |h| format!("{:.4}", h.to_degrees()));
        let alpha = bound.alpha.map_or("known".into(), |a| format!("{a:.5}"));
        crate::outln!(
            "{cycles:>8}{:>10.2}{:>10.2}{:>10.2}{:>10.2}{heading:>12}{alpha:>10}",
            p.x * 1e3,
            p.y * 1e3,
            p.z * 1e3,
            p.p * 1e3
        );
    }
}

fn run_static(o: &StaticOptions) -> Result<(), Failure> {
    let [x, y, z] = o.point[..] else {
        return Err(Failure::Run("--point needs x,y,z".into()));
    };
    let trials = StaticTrials {
        point: Point3::new(x, y, z),
        range_sigma: o.range_sigma,
        fixes: o.fixes,
        seed: o.seed,
    };
    let layouts = [("S", paper_layout_sloped()), ("F", paper_layout_flat())];
    let solvers = usat::solver::all_solvers();
    let csv = o.format == "csv";
    if csv {
        crate::outln!("layout,solver,axis,rms_mm,crlb_mm");
    } else {
        crate::outln!(
            "Static accuracy at ({x}, {y}, {z}) m, {} fixes, σ_d = {} mm, seed {}",
            o.fixes,
            o.range_sigma * 1e3,
            o.seed
        );
    }
    for (layout_name, layout) in &layouts {
        let bound = match trials.cramer_rao(layout) {
            Ok(bound) => bound,
            Err(e) => {
                eprintln!("layout {layout_name}: no Cramér–Rao bound at this point: {e}");
                continue;
            }
        };
        if !csv {
            crate::outln!("\nLayout {layout_name}   RMS error / Cramér–Rao bound [mm]");
            crate::outln!(
                "{:<16}{:>22}{:>22}{:>22}{:>22}",
                "solver",
                "x",
                "y",
                "z",
                "3-D"
            );
        }
        for (solver_name, solver) in &solvers {
            eprintln!("layout {layout_name}, {solver_name}: {} fixes …", o.fixes);
            let rms = trials.rms_error(solver.as_ref(), layout);
            report_static(csv, layout_name, solver_name, rms, bound);
        }
    }
    Ok(())
}

/// One solver's row: RMS beside the bound per axis, or why it has none.
fn report_static(
    csv: bool,
    layout: &str,
    solver: &str,
    rms: usat::Result<AxisErrors>,
    bound: AxisErrors,
) {
    let bound = bound.to_array();
    match (rms.map(AxisErrors::to_array), csv) {
        (Ok(rms), true) => {
            for (axis, (r, b)) in ["x", "y", "z", "p"].iter().zip(rms.iter().zip(&bound)) {
                crate::outln!("{layout},{solver},{axis},{:.4},{:.4}", r * 1e3, b * 1e3);
            }
        }
        (Ok(rms), false) => {
            let cells = rms.iter().zip(&bound).map(|(r, b)| {
                let cell = format!("{:.2}/{:.2} ({:.2}×)", r * 1e3, b * 1e3, r / b);
                format!("{cell:>22}")
            });
            crate::outln!("{solver:<16}{}", cells.collect::<String>());
        }
        (Err(e), true) => eprintln!("# {layout},{solver}: {e}"),
        (Err(e), false) => crate::outln!("{solver:<16}rejected: {e}"),
    }
}

fn run_toa(o: &ToaOptions) -> Result<(), Failure> {
    let trials = ArrivalTrials {
        trials: o.trials,
        ..ArrivalTrials::default()
    };
    let csv = o.format == "csv";
    if csv {
        crate::outln!("detector,snr_db,rms_us,bias_us,detect_rate,crlb_us");
    } else {
        crate::outln!(
            "Arrival-time error, {} trials per SNR, 40 kHz 10-cycle Hann burst at 1 MHz",
            o.trials
        );
    }
    // Every detector of the crate's list, in its order.
    struct Rows<'a> {
        trials: &'a ArrivalTrials,
        csv: bool,
        result: Result<(), Failure>,
    }
    impl DetectorVisitor for Rows<'_> {
        fn visit<D: ArrivalDetector>(&mut self, name: &'static str, detector: D) {
            if self.result.is_ok() {
                self.result = detector_rows(name, &detector, self.trials, self.csv);
            }
        }
    }
    let mut rows = Rows {
        trials: &trials,
        csv,
        result: Ok(()),
    };
    each_detector(DetectorSettings::default(), &mut rows);
    rows.result
}

/// One detector's rows, 0 to 30 dB in steps of 5.
fn detector_rows<D: ArrivalDetector>(
    name: &str,
    detector: &D,
    trials: &ArrivalTrials,
    csv: bool,
) -> Result<(), Failure> {
    eprintln!("{name}: calibrating and measuring …");
    let offset = trials.calibrate(detector)?;
    if !csv {
        crate::outln!("\n{name} (calibrated offset {:.3} µs)", offset * 1e6);
        crate::outln!(
            "{:>8}{:>12}{:>12}{:>12}{:>12}{:>10}",
            "SNR dB",
            "RMS µs",
            "bias µs",
            "CRLB µs",
            "RMS/CRLB",
            "detected"
        );
    }
    for (k, snr_db) in (0..=30).step_by(5).enumerate() {
        let snr_db = f64::from(snr_db);
        let row = trials.measure(detector, snr_db, offset, 1000 + k as u64)?;
        if csv {
            crate::outln!(
                "{name},{snr_db},{:.5},{:.5},{:.4},{:.5}",
                row.rms * 1e6,
                row.bias * 1e6,
                row.detect_rate,
                row.crlb * 1e6
            );
        } else {
            crate::outln!(
                "{snr_db:>8.0}{:>12.4}{:>12.4}{:>12.4}{:>12.2}{:>9.1}%",
                row.rms * 1e6,
                row.bias * 1e6,
                row.crlb * 1e6,
                row.rms / row.crlb,
                row.detect_rate * 100.0
            );
        }
    }
    Ok(())
}
