//! `usat simulate`: a setup's simulated arrival log and ground truth, in
//! the formats `usat track` reads.

use std::io::Write;

use usat::Input;
use usat::replay::{
    write_arrivals_calibrated, write_gyro, write_height, write_odometry, write_truth,
};

use crate::failure::{self, Failure};

/// Write a setup's simulated arrival log and ground truth.
///
/// The setup needs a [simulation] section (trajectory, noise, timing). The
/// log holds raw times of flight: the setup's per-pair calibration is
/// undone, so `usat track` with the same setup applies it again.
#[derive(clap::Args)]
pub struct Options {
    /// The setup file (TOML) with a [simulation] section.
    #[arg(long)]
    setup: String,
    /// Where to write the arrival log (CSV).
    #[arg(long)]
    log: String,
    /// Where to write the ground truth (CSV).
    #[arg(long)]
    truth: String,
    /// Seed of the simulated noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also write wheel odometry (CSV rows time_s,speed_mps,yaw_rate_radps),
    /// as the setup's [sensors.odometry] says or, without one, 50 Hz,
    /// 5 mm/s and 0.02 rad/s of noise, 2 % and 10 % scale errors.
    #[arg(long)]
    odometry: Option<String>,
    /// Also write a gyro (CSV rows time_s,yaw_rate_radps), as the setup's
    /// [sensors.gyro] says or, without one, 100 Hz, 0.005 rad/s/√Hz,
    /// 0.5 °/s of bias.
    #[arg(long)]
    gyro: Option<String>,
    /// Also write a barometer's heights (CSV rows time_s,height_m), as the
    /// setup's [sensors.barometer] says or, without one, 25 Hz, 2 cm of
    /// noise and a bias of 0.4 m drifting by 1 mm/√s.
    #[arg(long)]
    height: Option<String>,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    let setup = failure::setup(&o.setup)?;
    let in_setup = Failure::content(&o.setup);
    let scenario = setup
        .scenario()
        .map_err(&in_setup)?
        .ok_or_else(|| Failure::Run(format!("{}: no [simulation] section to simulate", o.setup)))?;
    let model = setup.range_equation().map_err(&in_setup)?;
    let firings: Vec<_> = scenario.simulate(o.seed)?.collect();
    let events: Vec<_> = firings.iter().map(|f| f.event).collect();
    let mut truth: Vec<_> = firings
        .iter()
        .map(|f| (f.event.emitted_at(), f.truth.pose))
        .collect();
    // Epochs repeat a time once per transmitter: one truth row per time.
    truth.dedup_by(|b, a| b.0 == a.0);
    let calibration = setup.calibration().map_err(&in_setup)?;
    let mut log = failure::create(&o.log)?;
    let ids = (setup.transmitter_ids(), setup.receiver_ids());
    write_arrivals_calibrated(&events, &ids.0, &ids.1, &model, &calibration, &mut log)
        .and_then(|()| log.flush())
        .map_err(Failure::io(&o.log))?;
    let mut out = failure::create(&o.truth)?;
    write_truth(&truth, &mut out)
        .and_then(|()| out.flush())
        .map_err(Failure::io(&o.truth))?;
    write_sensors(&scenario, o)?;
    let arrivals: usize = events
        .iter()
        .map(|e| e.ranges().iter().flatten().count())
        .sum();
    crate::outln!(
        "{} firings, {arrivals} arrivals -> {}; truth -> {} (seed {})",
        events.len(),
        o.log,
        o.truth,
        o.seed
    );
    Ok(())
}

/// The odometry, gyro and height logs asked for, from the same run's own
/// streams.
fn write_sensors(scenario: &usat::sim::Scenario, o: &Options) -> Result<(), Failure> {
    if o.odometry.is_none() && o.gyro.is_none() && o.height.is_none() {
        return Ok(());
    }
    let scenario = asked_sensors(scenario, o);
    let inputs: Vec<Input> = scenario.inputs(o.seed)?.iter().map(|i| i.input).collect();
    if let Some(path) = &o.height {
        let heights = readings(&inputs, |i| match i {
            Input::Height(r) => Some(*r),
            _ => None,
        });
        write_log(path, "height", heights.len(), |out| {
            write_height(&heights, out)
        })?;
    }
    if let Some(path) = &o.odometry {
        let odometry = readings(&inputs, |i| match i {
            Input::Odometry(r) => Some(*r),
            _ => None,
        });
        write_log(path, "odometry", odometry.len(), |out| {
            write_odometry(&odometry, out)
        })?;
    }
    if let Some(path) = &o.gyro {
        let gyro = readings(&inputs, |i| match i {
            Input::Gyro(r) => Some(*r),
            _ => None,
        });
        write_log(path, "gyro", gyro.len(), |out| write_gyro(&gyro, out))?;
    }
    Ok(())
}

/// `scenario` with the sensors whose logs are asked for: the setup's
/// [sensors], or the simulator's defaults.
fn asked_sensors(scenario: &usat::sim::Scenario, o: &Options) -> usat::sim::Scenario {
    let mut scenario = scenario.clone();
    let sensors = scenario.sensors;
    scenario.sensors.odometry = o
        .odometry
        .as_ref()
        .map(|_| sensors.odometry.unwrap_or_default());
    scenario.sensors.gyro = o.gyro.as_ref().map(|_| sensors.gyro.unwrap_or_default());
    scenario.sensors.barometer = o
        .height
        .as_ref()
        .map(|_| sensors.barometer.unwrap_or_default());
    scenario
}

/// The readings `pick` takes from `inputs`, in order.
fn readings<T>(inputs: &[Input], pick: impl Fn(&Input) -> Option<T>) -> Vec<T> {
    inputs.iter().filter_map(pick).collect()
}

/// Writes a sensor log of `count` readings of `kind` to `path` with `write`.
fn write_log(
    path: &str,
    kind: &str,
    count: usize,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), Failure> {
    let mut out = failure::create(path)?;
    write(&mut out)
        .and_then(|()| out.flush())
        .map_err(Failure::io(path))?;
    crate::outln!("{count} {kind} readings -> {path}");
    Ok(())
}
