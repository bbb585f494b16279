//! `usat sensors`: the tight filter with the robot's own sensors against
//! ranges alone, the trolley analog's heading beside its bounds, and
//! ranges delivered late.

use usat::bound::{Along, GyroBound, UnknownSpeed};
use usat::setup::Setup;
use usat::sim::cases::{self, ErrorTrace};
use usat::sim::{Scenario, SimulatedGyro, SimulatedOdometry};
use usat::track::{GyroSettings, OdometrySettings};
use usat::{TightEkf, TightEkfConfig};

use crate::failure::Failure;

/// Mean position RMS (mm) from t = 0 and heading RMS (°) from
/// `heading_from` over the seeds.
fn figures(
    scenario: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
    heading_from: f64,
) -> usat::Result<(f64, f64)> {
    Ok(summary(&traces(scenario, config, seeds)?, heading_from))
}

/// The filter's errors over seeds 1 to `seeds`.
fn traces(
    scenario: &Scenario,
    config: TightEkfConfig,
    seeds: u64,
) -> usat::Result<Vec<ErrorTrace>> {
    ErrorTrace::runs(scenario, 1..=seeds, || {
        TightEkf::new(config, &scenario.transmitters, scenario.body.clone())
    })
}

/// [`figures`] of traces already run.
fn summary(traces: &[ErrorTrace], heading_from: f64) -> (f64, f64) {
    let mean = |f: &dyn Fn(&ErrorTrace) -> Option<f64>| cases::mean_over(traces, f);
    let position = mean(&|t| t.position_rms(0.0, f64::INFINITY)).unwrap_or(f64::NAN);
    let heading = mean(&|t| t.heading_rms(heading_from, f64::INFINITY)).unwrap_or(f64::NAN);
    (position * 1e3, heading.to_degrees())
}

/// A [`GyroBound`] on the runs of `traces` (seeds 1, 2, …; `bound` gives
/// the run of a seed), pooled over their estimates from t = 0 as
/// [`summary`] pools their errors: mean position (mm) and heading (°).
fn pooled(
    bound: impl Fn(u64) -> usat::Result<Along>,
    traces: &[ErrorTrace],
) -> usat::Result<(f64, f64)> {
    let (mut position, mut heading) = (0.0, 0.0);
    for (trace, seed) in traces.iter().zip(1..) {
        let bound = bound(seed)?;
        let times = || trace.between(0.0, f64::INFINITY).map(|p| p.time);
        position += bound.position_rms(times()).unwrap_or(f64::NAN) * 1e3;
        heading += bound.heading_rms(times()).unwrap_or(f64::NAN).to_degrees();
    }
    let n = traces.len() as f64;
    Ok((position / n, heading / n))
}

/// The scenario with the sensors, and the filter told of them.
fn equipped(mut scenario: Scenario, gyro: bool, odometry: bool) -> (Scenario, TightEkfConfig) {
    let mut config = TightEkfConfig::default();
    if gyro {
        scenario.sensors.gyro = Some(SimulatedGyro::default());
        config.gyro = Some(GyroSettings::default());
    }
    if odometry {
        scenario.sensors.odometry = Some(SimulatedOdometry::default());
        config.odometry = Some(OdometrySettings::default());
    }
    (scenario, config)
}

/// The tight filter with the robot's own sensors.
///
/// Wheel odometry (2 % speed and 10 % yaw-rate scale errors, learnt) and a
/// 100 Hz gyro (0.5 °/s of bias, learnt) against ranges alone, in the
/// paper's room and with one receiver; the radio trolley analog with a
/// gyro beside the bounds that say how far it can go; and ranges delivered
/// late.
#[derive(clap::Args)]
pub struct Options {
    /// Seeds per case.
    #[arg(long, default_value_t = 6, value_parser = clap::value_parser!(u64).range(1..))]
    seeds: u64,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    let seeds = o.seeds;
    eprintln!("the robot's own sensors: {seeds} seeds a case …");
    crate::outln!("Position RMS [mm] and heading RMS [°] from t = 0, mean of {seeds} seeds");
    paper_rooms(seeds)?;
    trolley(seeds)?;
    late_ranges(seeds)
}

/// The paper's room, its three-transmitter variant and one receiver, with
/// each set of sensors.
fn paper_rooms(seeds: u64) -> Result<(), Failure> {
    // A body of one receiver reports its heading as unknown until it has
    // moved: its heading is scored from 0.5 s.
    let (fast, one) = (
        Scenario::paper(1.0),
        cases::one_receiver(Scenario::paper(0.5)),
    );
    let mut three = fast.clone();
    three.transmitters.truncate(3);
    // A floor robot's filter may be told its height (the paper's EKF
    // assumes it): `known_height`.
    let rooms = [
        ("paper room, 1 m/s", fast.clone(), 0.0, None),
        ("paper room, 1 m/s, height known", fast, 0.0, Some(0.0)),
        ("paper room, 1 m/s, three transmitters", three, 0.0, None),
        (
            "one receiver, paper room, 0.5 m/s (heading from 0.5 s)",
            one.clone(),
            0.5,
            None,
        ),
        (
            "one receiver, paper room, 0.5 m/s, height known",
            one,
            0.5,
            Some(0.0),
        ),
    ];
    for (name, room, heading_from, known_height) in rooms {
        crate::outln!("{name}");
        for (label, gyro, odometry) in [
            ("ranges only", false, false),
            ("odometry", false, true),
            ("gyro", true, false),
            ("odometry and gyro", true, true),
        ] {
            let (scenario, mut config) = equipped(room.clone(), gyro, odometry);
            config.known_height = known_height;
            let (p, h) = figures(&scenario, config, seeds, heading_from)?;
            crate::outln!("  {label:<20} {p:6.2} mm {h:6.3}°");
        }
    }
    Ok(())
}

/// The radio trolley analog with a gyro, beside the bounds that say what
/// limits it.
fn trolley(seeds: u64) -> Result<(), Failure> {
    let trolley = Setup::from_toml(include_str!("../../../data/rooms/trolley_uwb.toml"))?;
    let room = trolley
        .scenario()?
        .ok_or_else(|| Failure::Run("the trolley setup has no [simulation] section".into()))?;
    crate::outln!("trolley analog (UWB, pair biases, sideslip), 120 s");
    // The last two rows show what limits it: the wandering part of its
    // range error (60 mm over ~1 s), which no motion sensor sees, cut.
    // Beside each gyro row, the bound of an estimator told the speed; the
    // best a filter of the tight filter's own model could do (its speed a
    // random walk of its acceleration noise), were it linearised at the
    // truth; and the bound of one told the speed with a perfect gyro.
    let cases = [
        (false, None),
        (true, None),
        (true, Some(0.03)),
        (true, Some(0.0)),
    ];
    for (gyro, wandering) in cases {
        let (mut scenario, config) = equipped(room.clone(), gyro, false);
        let config = TightEkfConfig {
            gyro: config.gyro,
            ..trolley.tight_config()?
        };
        let label = match wandering {
            Some(sigma) => {
                scenario.noise.correlated_sigma = sigma;
                format!("gyro, wander {:.0} mm", sigma * 1e3)
            }
            None if gyro => "gyro".into(),
            None => "ranges only".into(),
        };
        let traces = traces(&scenario, config, seeds)?;
        let (p, h) = summary(&traces, 0.0);
        crate::outln!("  {label:<20} {p:6.2} mm {h:6.3}°");
        if gyro {
            bounds(&scenario, &config, &traces)?;
        }
    }
    Ok(())
}

/// The gyro bounds beside a trolley row: told the speed, of the filter's
/// own speed model, and told the speed with an exact gyro.
fn bounds(
    scenario: &Scenario,
    config: &TightEkfConfig,
    traces: &[ErrorTrace],
) -> Result<(), Failure> {
    let told = GyroBound::default();
    let (p, h) = pooled(|seed| told.along(scenario, seed), traces)?;
    crate::outln!("  {:<20} {p:6.2} mm {h:6.3}°", "  bound, speed told");
    let walk = GyroBound {
        speed: Some(UnknownSpeed {
            prior_sigma: config.speed_prior_sigma,
            acceleration_noise: config.acceleration_noise,
        }),
        ..told
    };
    let (p, h) = pooled(|seed| walk.along(scenario, seed), traces)?;
    crate::outln!("  {:<20} {p:6.2} mm {h:6.3}°", "  the filter's model");
    // A gyro without noise or drift, its bias known: what is left of the
    // heading's error is the ranges', whatever an estimator assumes of the
    // turn rate.
    let exact = |seed| told.along_with_exact_gyro(scenario, seed);
    let (p, h) = pooled(exact, traces)?;
    crate::outln!("  {:<20} {p:6.2} mm {h:6.3}°", "  bound, exact gyro");
    Ok(())
}

/// Ranges delivered late and out of order, with and without odometry.
fn late_ranges(seeds: u64) -> Result<(), Failure> {
    crate::outln!(
        "ranges 150 ms late, one in ten out of order (max_delay 0.3 s), paper room, 1 m/s"
    );
    for odometry in [false, true] {
        let (on_time, config) = equipped(Scenario::paper(1.0), false, odometry);
        let config = TightEkfConfig {
            max_delay: 0.3,
            ..config
        };
        let mut late = on_time.clone();
        late.sensors.range_latency = 0.15;
        late.sensors.out_of_order = 0.1;
        let (a, _) = figures(&on_time, config, seeds, 0.0)?;
        let (b, _) = figures(&late, config, seeds, 0.0)?;
        let label = if odometry {
            "with odometry"
        } else {
            "ranges only"
        };
        crate::outln!(
            "  {label:<20} {a:6.2} mm on time, {b:6.2} mm late ({:.3}×)",
            b / a
        );
    }
    Ok(())
}
