//! Simulates the robot a setup file describes and writes its arrival log
//! and ground truth, in the formats `track` reads (see `usat::replay`).
//! The full tool is `usat simulate` (feature `cli`).
//!
//! ```text
//! cargo run --release --example simulate -- data/sample/setup.toml arrivals.csv truth.csv
//! ```

use std::fs::File;
use std::io::BufWriter;

use usat::replay::{write_arrivals_calibrated, write_truth};
use usat::setup::Setup;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: simulate SETUP.toml ARRIVALS.csv TRUTH.csv";
    let mut next = || args.next().ok_or(usage);
    let (setup, log, truth) = (next()?, next()?, next()?);

    let setup = Setup::from_toml(&std::fs::read_to_string(setup)?)?;
    let scenario = setup.scenario()?.ok_or("the setup has no [simulation]")?;
    let firings: Vec<_> = scenario.simulate(1)?.collect();
    let events: Vec<_> = firings.iter().map(|f| f.event).collect();
    // One truth row per emission time (an epoch fires its transmitters at once).
    let mut poses: Vec<_> = firings
        .iter()
        .map(|f| (f.event.emitted_at(), f.truth.pose))
        .collect();
    poses.dedup_by(|b, a| b.0 == a.0);

    // The log holds raw times of flight: the setup's calibration is undone.
    write_arrivals_calibrated(
        &events,
        &setup.transmitter_ids(),
        &setup.receiver_ids(),
        &setup.range_equation()?,
        &setup.calibration()?,
        &mut BufWriter::new(File::create(&log)?),
    )?;
    write_truth(&poses, &mut BufWriter::new(File::create(&truth)?))?;
    println!("{} firings -> {log}; truth -> {truth}", events.len());
    Ok(())
}
