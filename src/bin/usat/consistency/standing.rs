//! The standing table: the trolley analog left standing, against it
//! moving.

use usat::TightEkf;
use usat::sim::cases::ErrorTrace;

/// The trolley analog (data/rooms/trolley_uwb.toml) over 50 s, standing
/// from 12 s and from 32 s for 10 s each: RMS position and heading error,
/// and the heading σ the filter claims, while standing and while moving
/// (from 5 s), with rest detection (the default) and without.
pub fn table(seeds: u64) -> usat::Result<()> {
    const STOPS: [[f64; 2]; 2] = [[12.0, 10.0], [32.0, 10.0]];
    let mut setup =
        usat::setup::Setup::from_toml(include_str!("../../../../data/rooms/trolley_uwb.toml"))?;
    if let Some(simulation) = setup.simulation.as_mut() {
        simulation.stops_s = STOPS.to_vec();
        simulation.duration_s = 50.0;
    }
    let scenario = setup.scenario()?.expect("a [simulation] section");
    let standing = |t: f64| STOPS.iter().any(|[at, d]| (*at..at + d).contains(&t));
    crate::outln!(
        "\nStanding: the trolley analog over 50 s, standing 10 s from 12 s and from 32 s; RMS \
         position [mm], heading [°] and claimed heading σ [°] from 5 s, {seeds} seeds"
    );
    crate::outln!(
        "{:<26} {:>24}   {:>24}",
        "",
        "standing (pos, ψ, σψ)",
        "moving (pos, ψ, σψ)"
    );
    for (label, detect_rest) in [
        ("rest detected (default)", true),
        ("no rest detection", false),
    ] {
        let config = usat::TightEkfConfig {
            detect_rest,
            ..setup.tight_config()?
        };
        let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
        let traces = ErrorTrace::runs(&scenario, 1..=seeds, make)?;
        // Squared position and heading error and heading variance, summed
        // while standing [0] and while moving [1].
        let mut sums = [[0.0; 3]; 2];
        let mut counts = [0.0; 2];
        for point in traces.iter().flat_map(|t| t.between(5.0, f64::INFINITY)) {
            let phase = usize::from(!standing(point.time));
            sums[phase][0] += point.position_error.powi(2);
            sums[phase][1] += point.heading_error.powi(2);
            sums[phase][2] += point.heading_variance.unwrap_or(f64::NAN);
            counts[phase] += 1.0;
        }
        let rms = |phase: usize, k: usize| (sums[phase][k] / counts[phase]).sqrt();
        crate::outln!(
            "  {label:<24} {:8.2} {:6.2} {:6.2}    {:8.2} {:6.2} {:6.2}",
            rms(0, 0) * 1e3,
            rms(0, 1).to_degrees(),
            rms(0, 2).to_degrees(),
            rms(1, 0) * 1e3,
            rms(1, 1).to_degrees(),
            rms(1, 2).to_degrees(),
        );
    }
    Ok(())
}
