//! `usat simulate`: a setup's simulated arrival log and ground truth, in
//! the formats `usat track` reads.

use std::io::Write;

use usat::replay::{write_arrivals_calibrated, write_truth};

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
}

pub fn run(o: &Options) -> Result<(), Failure> {
    let setup = failure::setup(&o.setup)?;
    let in_setup = Failure::content(&o.setup);
    let scenario = setup
        .scenario()
        .map_err(&in_setup)?
        .ok_or_else(|| Failure::Run(format!("{}: no [simulation] section to simulate", o.setup)))?;
    let model = setup.range_model().map_err(&in_setup)?;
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
    let arrivals: usize = events
        .iter()
        .map(|e| e.ranges().iter().flatten().count())
        .sum();
    println!(
        "{} firings, {arrivals} arrivals -> {}; truth -> {} (seed {})",
        events.len(),
        o.log,
        o.truth,
        o.seed
    );
    Ok(())
}
