//! The tight filter on a standing robot against the Cramér–Rao bound of its
//! pose ([`usat::sim::bound`]): the paper's room and body at (1, 1, 0) m,
//! 45°, 6 mm range noise, 100 runs of [`Scenario::paper`] at 0 m/s (a 1 s
//! hold, then 5 s scored as `reproduce_paper` scores them). The bound
//! after n cycles assumes what the filter does: α known to ±0.5 %, the
//! height unknown (or, second, told).
//!
//! ```text
//! cargo run --release --example standing_bound
//! ```

use usat::bound::StandingBound;
use usat::input::Input;
use usat::sim::Scenario;
use usat::{TightEkf, TightEkfConfig};

/// Half-second bins from the start of the hold.
const BINS: usize = 12;
const BIN: f64 = 0.5;
const RUNS: u64 = 100;

/// Squared errors of x, y, z and ψ summed per bin, and their count.
#[derive(Default, Clone, Copy)]
struct Bin {
    sum: [f64; 4],
    n: usize,
}

impl Bin {
    fn rms(&self, k: usize) -> f64 {
        (self.sum[k] / self.n as f64).sqrt()
    }
}

fn main() -> usat::Result<()> {
    let scenario = Scenario::paper(0.0);
    let truth = scenario.trajectory.state_at(0.0).pose;
    let start = scenario.start_time;
    let firings_per_cycle = scenario.transmitters.len();
    for known_height in [false, true] {
        let config = TightEkfConfig {
            known_height: known_height.then_some(truth.position.z),
            ..TightEkfConfig::default()
        };
        let mut bins = [Bin::default(); BINS];
        for seed in 1..=RUNS {
            let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone())?;
            for input in scenario.inputs(seed)? {
                let ranges = matches!(input.input, Input::Ranges(_));
                let Some(estimate) = input.feed(&mut filter)?.filter(|_| ranges) else {
                    continue;
                };
                let bin = ((estimate.time - start) / BIN) as usize;
                let Some(bin) = bins.get_mut(bin) else {
                    continue;
                };
                let d = estimate.pose.position - truth.position;
                let dpsi = usat::geometry::wrap_angle(estimate.pose.heading - truth.heading);
                for (sum, e) in bin.sum.iter_mut().zip([d.x, d.y, d.z, dpsi]) {
                    *sum += e * e;
                }
                bin.n += 1;
            }
        }
        let told = if known_height {
            "height told"
        } else {
            "height estimated"
        };
        println!(
            "{told}: filter / bound, RMS over {RUNS} runs, mm and degrees (bound after the cycles so far)"
        );
        println!(
            "  {:>6} {:>6} {:>13} {:>13} {:>13} {:>15}",
            "t s", "cycles", "x", "y", "z", "ψ"
        );
        let (mut filter_sq, mut bound_sq, mut scored) = (0.0, 0.0, 0);
        for (k, bin) in bins.iter().enumerate().filter(|(_, b)| b.n > 0) {
            let mid = start + (k as f64 + 0.5) * BIN;
            let firings = ((mid - start) / scenario.firing_interval) as usize + 1;
            let bound = StandingBound {
                cycles: (firings / firings_per_cycle).max(1),
                known_height,
                ..StandingBound::default()
            }
            .at(&scenario.transmitters, &scenario.body, &truth)?;
            let heading = bound.heading.unwrap_or(f64::NAN);
            println!(
                "  {mid:>6.2} {:>6} {:>6.2}/{:<6.2} {:>6.2}/{:<6.2} {:>6.2}/{:<6.2} {:>6.3}/{:<8.3}",
                firings / firings_per_cycle,
                bin.rms(0) * 1e3,
                bound.position.x * 1e3,
                bin.rms(1) * 1e3,
                bound.position.y * 1e3,
                bin.rms(2) * 1e3,
                bound.position.z * 1e3,
                bin.rms(3).to_degrees(),
                heading.to_degrees()
            );
            if mid >= 0.0 {
                filter_sq += bin.sum[..3].iter().sum::<f64>() / bin.n as f64;
                bound_sq += bound.position.p * bound.position.p;
                scored += 1;
            }
        }
        println!(
            "  scored 0-5 s, 3-D: filter {:.2} mm, bound {:.2} mm\n",
            (filter_sq / scored as f64).sqrt() * 1e3,
            (bound_sq / scored as f64).sqrt() * 1e3
        );
    }
    Ok(())
}
