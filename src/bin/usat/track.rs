//! `usat track`: the estimator a setup describes, fed a logged arrival file
//! one firing at a time.

use std::io::Write;
use std::time::Instant;

use clap::builder::PossibleValuesParser;
use usat::replay::{
    ArrivalLog, read_gyro, read_height, read_odometry, read_truth, read_wheel_speeds, write_track,
};
use usat::setup::{FilterKind, Setup, SetupEstimator};
use usat::{Estimator, Input, PoseEstimate, TightEkf, TightEkfConfig};

use crate::failure::{self, Failure};

/// Track a robot from a logged arrival file.
///
/// Prints what the log held (arrivals used, rows skipped and why, gaps,
/// outliers rejected) and, with --truth, the position and heading errors
/// of the estimates from t = 0 on (earlier estimates are the stationary
/// start). Writes the track as CSV with --out.
#[derive(clap::Args)]
pub struct Options {
    /// The setup file (TOML): room, robot, ranging and filter.
    #[arg(long)]
    setup: String,
    /// The arrival log (CSV rows time_s,transmitter,receiver,tof_s; ids as in the setup).
    #[arg(long)]
    log: String,
    /// Ground truth to score the track against (CSV rows time_s,x,y,z,heading_rad).
    #[arg(long)]
    truth: Option<String>,
    /// The estimator, instead of the setup's.
    #[arg(long, value_parser = PossibleValuesParser::new(FilterKind::NAMES))]
    filter: Option<String>,
    /// Where to write the track (CSV rows time_s,x,y,z,heading_rad,sigma_x,sigma_y,sigma_z,sigma_heading).
    #[arg(long)]
    out: Option<String>,
    /// Smooth the whole log offline (Rauch–Tung–Striebel over the tight
    /// filter's steps; ultrasound and radio alike).
    #[arg(long)]
    smooth: bool,
    /// Wheel odometry to fuse (CSV rows time_s,speed_mps,yaw_rate_radps),
    /// with the setup's [sensors.odometry] model or the default one.
    #[arg(long)]
    odometry: Option<String>,
    /// A gyro to fuse (CSV rows time_s,yaw_rate_radps), with the setup's
    /// [sensors.gyro] model or the default one.
    #[arg(long)]
    gyro: Option<String>,
    /// A barometer's heights to fuse (CSV rows time_s,height_m), with the
    /// setup's [sensors.barometer] model or the default one.
    #[arg(long)]
    height: Option<String>,
    /// Wheel speeds to fuse as odometry (CSV rows time_s,left_mps,right_mps),
    /// with --track-width.
    #[arg(long, requires = "track_width")]
    wheels: Option<String>,
    /// The distance between the wheels of --wheels, metres.
    #[arg(long)]
    track_width: Option<f64>,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    let setup = failure::setup(&o.setup)?;
    let log = setup
        .read_arrivals(&failure::read(&o.log)?)
        .map_err(Failure::content(&o.log))?;
    let kind = match &o.filter {
        Some(name) => name
            .parse::<FilterKind>()
            .map_err(Failure::content(&o.setup))?,
        None => setup.filter.kind,
    };
    let mut estimator = setup
        .estimator_of(kind)
        .map_err(Failure::content(&o.setup))?;
    let sensors = read_sensors(o)?;
    if !sensors.is_empty() {
        estimator = with_sensors(&setup, estimator, o)?;
    }
    let mut inputs: Vec<Input> = log.events.iter().map(|e| Input::Ranges(*e)).collect();
    inputs.extend(sensors);
    // In time order; a firing before the readings of its own instant.
    inputs.sort_by(|a, b| a.time().total_cmp(&b.time()));

    let (mut estimates, refused) = estimate_all(&mut estimator, &inputs);

    print_summary(&o.log, &log, &setup, &estimator, &refused);
    crate::outln!("{kind:?}: {} estimates", estimates.len());
    if let Some(reason) = estimator.no_estimate() {
        if estimates.is_empty() {
            return Err(Failure::Run(format!("{}: no estimates: {reason}", o.log)));
        }
        crate::outln!("  no estimate at the end of the log: {reason}");
    }
    if let Some(filter) = estimator.as_tight() {
        crate::learnt::print(filter, log.events.len(), estimates.len());
    }
    if o.smooth {
        estimates = smooth(&setup, &inputs, o)?;
    }
    if let Some(path) = &o.out {
        let mut out = failure::create(path)?;
        write_track(&estimates, &mut out)
            .and_then(|()| out.flush())
            .map_err(Failure::io(path))?;
        crate::outln!("track -> {path}");
    }
    if let Some(path) = &o.truth {
        let (rows, issues) = read_truth(&failure::read(path)?);
        issues
            .iter()
            .for_each(|issue| crate::outln!("  {path}: {issue}"));
        crate::score::print(path, &estimates, &rows)?;
    }
    Ok(())
}

/// Every input through `estimator`: its estimate at each firing, and the
/// inputs it refused, with why.
fn estimate_all(
    estimator: &mut SetupEstimator,
    inputs: &[Input],
) -> (Vec<PoseEstimate>, Vec<String>) {
    let mut estimates = Vec::new();
    let mut refused = Vec::new();
    for input in inputs {
        match estimator.push(input) {
            // The track holds one estimate per firing.
            Ok(estimate) if matches!(input, Input::Ranges(_)) => estimates.extend(estimate),
            Ok(_) => {}
            Err(e) => refused.push(format!("{} at {} s: {e}", input.kind(), input.time())),
        }
    }
    // What the estimator held back (a snapshot's last epoch).
    match estimator.finish() {
        Ok(estimate) => estimates.extend(estimate),
        Err(e) => refused.push(format!("the end of the log: {e}")),
    }
    (estimates, refused)
}

/// The whole log smoothed by the setup's tight filter, told of the sensor
/// logs given.
fn smooth(setup: &Setup, inputs: &[Input], o: &Options) -> Result<Vec<PoseEstimate>, Failure> {
    let started = Instant::now();
    let firings = inputs
        .iter()
        .filter(|i| matches!(i, Input::Ranges(_)))
        .count();
    eprintln!("smoothing {firings} firings …");
    let config = sensor_config(setup, o)?;
    let smoothed = setup
        .smooth_inputs(inputs, config)
        .map_err(Failure::content(&o.log))?;
    eprintln!("smoothed in {:.1} s", started.elapsed().as_secs_f64());
    crate::outln!("smoothed (Rauch–Tung–Striebel): {smoothed}");
    Ok(smoothed.estimates)
}

/// What the log held and what the estimator made of it.
fn print_summary(
    path: &str,
    log: &ArrivalLog,
    setup: &Setup,
    estimator: &SetupEstimator,
    refused: &[String],
) {
    crate::outln!(
        "{}: {} firings, {} arrivals used, {} rows skipped",
        path,
        log.events.len(),
        log.rows_used,
        log.issues.len()
    );
    log.issues
        .iter()
        .take(20)
        .for_each(|i| crate::outln!("  {}: {i}", path));
    crate::outln!(
        "  gaps (missing firings): {}",
        log.gaps(setup.firing_interval_s)
    );
    if let Some(f) = estimator.as_tight() {
        let (outliers, manoeuvres) = (f.rejected_ranges(), f.manoeuvres());
        crate::outln!(
            "  ranges rejected as outliers: {outliers}; manoeuvres: {manoeuvres}; restarts: {}",
            f.restarts()
        );
    }
    refused
        .iter()
        .take(10)
        .for_each(|r| crate::outln!("  refused {r}"));
}

/// The odometry, gyro and height logs given, as inputs; their skipped lines are
/// printed.
fn read_sensors(o: &Options) -> Result<Vec<Input>, Failure> {
    let mut inputs = Vec::new();
    if let Some(path) = &o.odometry {
        let (readings, issues) = read_odometry(&failure::read(path)?);
        issues.iter().for_each(|i| crate::outln!("  {path}: {i}"));
        crate::outln!("{path}: {} odometry readings", readings.len());
        inputs.extend(readings.into_iter().map(Input::Odometry));
    }
    if let (Some(path), Some(width)) = (&o.wheels, o.track_width) {
        let (readings, issues) =
            read_wheel_speeds(&failure::read(path)?, width).map_err(Failure::content(path))?;
        issues.iter().for_each(|i| crate::outln!("  {path}: {i}"));
        crate::outln!("{path}: {} wheel-speed readings", readings.len());
        inputs.extend(readings.into_iter().map(Input::Odometry));
    }
    if let Some(path) = &o.gyro {
        let (readings, issues) = read_gyro(&failure::read(path)?);
        issues.iter().for_each(|i| crate::outln!("  {path}: {i}"));
        crate::outln!("{path}: {} gyro readings", readings.len());
        inputs.extend(readings.into_iter().map(Input::Gyro));
    }
    if let Some(path) = &o.height {
        let (readings, issues) = read_height(&failure::read(path)?);
        issues.iter().for_each(|i| crate::outln!("  {path}: {i}"));
        crate::outln!("{path}: {} height readings", readings.len());
        inputs.extend(readings.into_iter().map(Input::Height));
    }
    Ok(inputs)
}

/// The tight filter of the setup told of the sensors given (other
/// estimators take what they can and refuse the rest).
fn with_sensors(
    setup: &Setup,
    estimator: SetupEstimator,
    o: &Options,
) -> Result<SetupEstimator, Failure> {
    if estimator.as_tight().is_none() {
        return Ok(estimator);
    }
    let config = sensor_config(setup, o)?;
    let body = setup.body().map_err(Failure::content(&o.setup))?;
    let filter =
        TightEkf::new(config, &setup.transmitters(), body).map_err(Failure::content(&o.setup))?;
    Ok(SetupEstimator::Tight(filter))
}

/// The setup's tight filter told of the sensor logs given: the setup's
/// [sensors] models, or the defaults.
fn sensor_config(setup: &Setup, o: &Options) -> Result<TightEkfConfig, Failure> {
    let config = setup.tight_config().map_err(Failure::content(&o.setup))?;
    Ok(TightEkfConfig {
        odometry: (o.odometry.is_some() || o.wheels.is_some())
            .then(|| config.odometry.unwrap_or_default()),
        gyro: o.gyro.as_ref().map(|_| config.gyro.unwrap_or_default()),
        barometer: o
            .height
            .as_ref()
            .map(|_| config.barometer.unwrap_or_default()),
        ..config
    })
}
