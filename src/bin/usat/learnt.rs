//! What `usat track`'s tight filter learnt of the log, printed at the end
//! of the run: the ranges' noise and offset, the speed of sound, the
//! sensors' biases and scales, each with its σ, and how much of the run
//! had an estimate.

use usat::TightEkf;
use usat::track::Verdict;

/// The learnt states, by the name the filter gives them, with how each is
/// printed: a label, a unit and the factor into it.
const STATES: [(&str, &str, &str, f64); 6] = [
    ("range_offset", "range offset", "mm", 1e3),
    ("alpha", "speed-of-sound factor α", "", 1.0),
    ("gyro_bias", "gyro bias", "°/s", 57.295_779_513_082_32),
    ("speed_scale", "wheel speed scale error", "", 1.0),
    ("yaw_rate_scale", "wheel yaw-rate scale error", "", 1.0),
    ("height_bias", "barometer bias", "mm", 1e3),
];

/// Prints what `filter` learnt, after `firings` firings of which
/// `estimated` gave an estimate.
pub fn print(filter: &TightEkf, firings: usize, estimated: usize) {
    crate::outln!("learnt from the log:");
    if let Some(noise) = filter.learnt_noise() {
        crate::outln!(
            "  range noise σ {:.2} mm ({:.2}× the setting's variance), wandering factor {:.2}{}",
            noise.range_sigma * 1e3,
            noise.scale,
            noise.wandering,
            if noise.wandering > 1.0 {
                " (errors carry over from a pair's range to its next; pair_bias_sigma_m models them)"
            } else {
                ""
            }
        );
    }
    if let Some(sigma) = filter.unobservable_height() {
        crate::outln!(
            "  height: NOT OBSERVABLE in this layout (the transmitters lie in the tags' plane); \
             reported with σ {sigma:.2} m. Set known_height_m in [filter] if the robot drives on a level floor"
        );
    }
    let names: Vec<String> = filter.state_names().collect();
    for (name, label, unit, factor) in STATES {
        if !names.iter().any(|n| n == name) {
            continue;
        }
        if name == "alpha" && filter.state_entry(name).is_some_and(|(_, s)| s == 0.0) {
            continue;
        }
        if let Some((mean, sigma)) = filter.state_entry(name) {
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            crate::outln!(
                "  {label} {:.4}{unit} ± {:.4}{unit}",
                mean * factor,
                sigma * factor
            );
        }
    }
    if let Some(verdicts) = filter.odometry_verdicts() {
        for (channel, verdict) in ["speed", "yaw rate"].into_iter().zip(verdicts) {
            crate::outln!("  wheel {channel}: {}", judged(verdict));
        }
    }
    if let Some(verdict) = filter.gyro_verdict() {
        crate::outln!("  gyro: {}", judged(verdict));
    }
    if firings > 0 {
        crate::outln!(
            "  an estimate at {:.1} % of the firings ({estimated} of {firings})",
            100.0 * estimated as f64 / firings as f64
        );
    }
}

/// What the ranges said of a wheel channel or the gyro, in words.
fn judged(verdict: Verdict) -> String {
    match verdict {
        Verdict::Unchecked => {
            "not judged (the robot did not move enough for the ranges to tell)".into()
        }
        Verdict::Agrees { scale } => format!("agrees with the ranges (reads {scale:.3}× the rate)"),
        Verdict::Contradicts { scale } if scale.abs() < 0.1 => {
            format!("CONTRADICTS the ranges: reads {scale:.3}× the rate, nearly nothing; not fused")
        }
        Verdict::Contradicts { scale } => {
            let sign = if scale < 0.0 {
                "its sign is flipped, and "
            } else {
                ""
            };
            format!(
                "CONTRADICTS the ranges: {sign}it reads {:.2}× the rate; fused divided by {scale:.2}",
                scale.abs()
            )
        }
    }
}
