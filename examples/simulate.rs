//! Writes a setup's simulated arrival log and ground truth, in the formats
//! `track` reads (see the README and `usat::replay`).
//!
//! ```text
//! cargo run --release --example simulate -- --setup data/sample/setup.toml \
//!     --log arrivals.csv --truth truth.csv [--seed 1]
//! ```

use std::fs::File;
use std::io::BufWriter;

use usat::replay::{write_arrivals_calibrated, write_truth};
use usat::setup::Setup;

struct Options {
    setup: String,
    log: String,
    truth: String,
    seed: u64,
}

fn parse_options() -> Result<Options, String> {
    let (mut setup, mut log, mut truth, mut seed) = (None, None, None, 1);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg.as_str() {
            "--setup" => setup = Some(value()?),
            "--log" => log = Some(value()?),
            "--truth" => truth = Some(value()?),
            "--seed" => seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            _ => return Err(usage()),
        }
    }
    Ok(Options {
        setup: setup.ok_or_else(usage)?,
        log: log.ok_or_else(usage)?,
        truth: truth.ok_or_else(usage)?,
        seed,
    })
}

fn usage() -> String {
    "usage: simulate --setup SETUP.toml --log ARRIVALS.csv --truth TRUTH.csv [--seed N]".into()
}

fn run(options: &Options) -> Result<(), String> {
    let text =
        std::fs::read_to_string(&options.setup).map_err(|e| format!("{}: {e}", options.setup))?;
    let setup = Setup::from_toml(&text).map_err(|e| format!("{}: {e}", options.setup))?;
    let scenario = setup
        .scenario()
        .map_err(|e| format!("{}: {e}", options.setup))?
        .ok_or(format!("{}: no [simulation] section", options.setup))?;
    let model = setup.range_model().map_err(|e| e.to_string())?;
    let firings: Vec<_> = scenario
        .simulate(options.seed)
        .map_err(|e| e.to_string())?
        .collect();
    let events: Vec<_> = firings.iter().map(|f| f.event).collect();
    let mut truth: Vec<_> = firings
        .iter()
        .map(|f| (f.event.emitted_at(), f.truth.pose))
        .collect();
    // Epochs repeat a time once per transmitter: one truth row per time.
    truth.dedup_by(|b, a| b.0 == a.0);
    let create = |path: &str| {
        File::create(path)
            .map(BufWriter::new)
            .map_err(|e| format!("{path}: {e}"))
    };
    // The log holds raw ranges: undo the setup's per-pair calibration.
    let calibration = setup.calibration().map_err(|e| e.to_string())?;
    let ids = (setup.transmitter_ids(), setup.receiver_ids());
    write_arrivals_calibrated(
        &events,
        &ids.0,
        &ids.1,
        &model,
        &calibration,
        &mut create(&options.log)?,
    )
    .map_err(|e| format!("{}: {e}", options.log))?;
    write_truth(&truth, &mut create(&options.truth)?)
        .map_err(|e| format!("{}: {e}", options.truth))?;
    let arrivals: usize = events
        .iter()
        .map(|e| e.ranges().iter().flatten().count())
        .sum();
    println!(
        "{} firings, {arrivals} arrivals -> {}; truth -> {} (seed {})",
        events.len(),
        options.log,
        options.truth,
        options.seed
    );
    Ok(())
}

fn main() {
    let result = parse_options().and_then(|o| run(&o));
    if let Err(message) = result {
        eprintln!("{message}");
        std::process::exit(1);
    }
}
