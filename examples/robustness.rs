//! The tight filter finding a robot again after it was lifted and put down
//! 1 m away ([`usat::sim::cases::kidnap`]), and the error trace that shows
//! it. The full set of hard cases (air not as configured, dropouts,
//! changing air, echoes, one receiver) is `usat robustness` (feature
//! `cli`).
//!
//! ```text
//! cargo run --release --example robustness
//! ```

use usat::sim::cases::{self, ErrorTrace};
use usat::{Estimator, TightEkf, TightEkfConfig};

fn main() -> usat::Result<()> {
    // Lifted at t = 2 s, moving at 1 m/s.
    let scenario = cases::kidnap(1.0, 2.0);
    let mut filter = TightEkf::new(
        TightEkfConfig::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )?;
    let trace = ErrorTrace::run(&scenario, 1, &mut filter)?;
    for (from, to) in [(0.0, 2.0), (2.0, 2.5), (2.5, 4.0)] {
        let rms = trace.position_rms(from, to).unwrap_or(f64::NAN);
        println!("{from:.1}–{to:.1} s: position RMS {:.1} mm", rms * 1e3);
    }
    if let Some(back) = trace.settling_time(2.0, 0.01, 0.5) {
        println!("back under 10 mm RMS {back:.2} s after the kidnap");
    }
    println!("the filter restarted {} time(s)", filter.restarts());
    if let Some(reason) = filter.no_estimate() {
        println!("no estimate at the end: {reason}");
    }
    Ok(())
}
