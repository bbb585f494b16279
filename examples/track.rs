//! Replays a logged arrival file through the estimator its setup describes,
//! one firing at a time, as a robot program would feed live firings. The
//! full tool, with truth scoring, smoothing and track output, is
//! `usat track` (feature `cli`).
//!
//! ```text
//! cargo run --release --example track -- data/sample/setup.toml data/sample/arrivals.csv
//! ```

use usat::Estimator;
use usat::setup::Setup;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: track SETUP.toml ARRIVALS.csv";
    let (setup, log) = (args.next().ok_or(usage)?, args.next().ok_or(usage)?);

    let setup = Setup::from_toml(&std::fs::read_to_string(setup)?)?;
    // Rows the log could not use are reported with their line, not dropped.
    let log = setup.read_arrivals(&std::fs::read_to_string(log)?)?;
    for issue in log.issues.iter().take(5) {
        println!("skipped {issue}");
    }
    let mut estimator = setup.estimator()?;
    let mut estimates = 0;
    for event in &log.events {
        if let Some(estimate) = estimator.update(event)? {
            estimates += 1;
            if estimates % 200 == 1 {
                let p = estimate.pose.position;
                let heading = estimate.pose.heading.to_degrees();
                println!(
                    "t = {:6.2} s: ({:.3}, {:.3}, {:.3}) m, heading {heading:.1}°",
                    estimate.time, p.x, p.y, p.z
                );
            }
        }
    }
    println!("{estimates} estimates from {} firings", log.events.len());
    if let Some(reason) = estimator.no_estimate() {
        println!("no estimate at the end: {reason}");
    }
    Ok(())
}
