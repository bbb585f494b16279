//! `usat consistency`: whether the tight filter's claimed uncertainty
//! matches its errors when the ranges are noisier than its settings say.

use usat::sim::Scenario;
use usat::sim::cases::{ErrorTrace, mean_over};
use usat::sim::paper::SPEEDS;
use usat::track::PairBiasSettings;
use usat::{TightEkf, TightEkfConfig};

use crate::failure::Failure;

/// Seconds the body stands before it moves (the paper's hold is 1 s).
const HOLD: f64 = 5.0;
/// Estimates from this time on are scored, seconds after the set-off.
const FROM: f64 = 1.0;

/// How a case corrupts the ranges, and the filter's settings that would
/// describe it.
struct Case {
    name: &'static str,
    corrupt: fn(&mut Scenario),
    told: fn(TightEkfConfig) -> TightEkfConfig,
}

const CASES: [Case; 3] = [
    Case {
        name: "noise as configured",
        corrupt: |_| {},
        told: |c| c,
    },
    Case {
        name: "noise 3x heavier",
        corrupt: |s| s.noise.range_sigma *= 3.0,
        told: |c| TightEkfConfig {
            range_sigma: 3.0 * c.range_sigma,
            ..c
        },
    },
    Case {
        name: "6 mm wandering",
        corrupt: |s| s.noise.correlated_sigma = 0.006,
        told: |c| TightEkfConfig {
            pair_bias: Some(PairBiasSettings {
                sigma: 0.006,
                correlation_time: 1.0,
            }),
            ..c
        },
    },
];

/// The mean NEES and the position RMS (mm) over `seeds` runs of `scenario`.
fn figures(scenario: &Scenario, config: TightEkfConfig, seeds: u64) -> usat::Result<(f64, f64)> {
    let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
    let traces = ErrorTrace::runs(scenario, 1..=seeds, make)?;
    let nees = mean_over(&traces, |t| t.mean_nees(FROM, f64::INFINITY));
    let rms = mean_over(&traces, |t| t.position_rms(FROM, f64::INFINITY));
    Ok((nees.unwrap_or(f64::NAN), rms.unwrap_or(f64::NAN) * 1e3))
}

/// Whether the tight filter's claimed σ matches its errors when the
/// ranges are not as the setup says, and what it makes of wheels that
/// contradict the ranges.
///
/// The mean NEES of (x, y, z, ψ) (4 is consistent) and the position RMS on
/// the paper's room at each of the paper's speeds, the body standing 5 s
/// before it moves, scored from 1 s after it sets off (the lag behind the
/// step to full speed is a manoeuvre's, not the noise's). Ranges with the
/// noise as configured, three times heavier, and with a 6 mm error per
/// pair wandering over 1 s; each run with the noise learnt (the default),
/// not learnt, and with the filter told the truth. Then wheel odometry
/// whose yaw rate is right, twice too large, or flipped and twice too
/// large, and a gyro right or flipped, on a robot of one receiver driving
/// an arc. Last, the radio
/// trolley analog left standing twice for 10 s: its errors while standing
/// and while moving, with the copy held at rest and without. Means over
/// --seeds seeds from 1.
#[derive(clap::Args)]
pub struct Options {
    /// Seeds per figure.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    seeds: u64,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    noise(o.seeds)?;
    wheels(o.seeds)?;
    standing(o.seeds)?;
    Ok(())
}

/// Wheels whose yaw rate is right, twice too large, or of the wrong sign
/// and twice too large, and a gyro right or of the wrong sign, checked and
/// trusted, on a robot of one receiver in the six-transmitter room driving
/// a 0.5 m/s arc at 0.4 rad/s, the height known.
fn wheels(seeds: u64) -> usat::Result<()> {
    use usat::sim::{SimulatedGyro, SimulatedOdometry, Trajectory, cases};
    use usat::track::{GyroSettings, OdometrySettings, Verdict};
    let six = usat::setup::Setup::from_toml(include_str!(
        "../../../data/rooms/six_transmitters_s_path.toml"
    ))?;
    let mut arc = six.scenario()?.expect("a [simulation] section");
    arc.trajectory = Trajectory::Arc {
        start: usat::geometry::Pose::new(2.5, 1.5, 0.0, 0.0),
        speed: 0.5,
        yaw_rate: 0.4,
    };
    arc.end_time = 15.0;
    let floor = arc.trajectory.state_at(0.0).pose.position.z;
    crate::outln!(
        "\nWheels and a gyro against the ranges: one receiver, six transmitters, 0.5 m/s arc at \
         0.4 rad/s, height known; position and heading RMS over {seeds} seeds (heading from \
         0.5 s), and what the ranges said of the yaw rate read (seed 1); `not checked`: trusted \
         as read"
    );
    // What reads the yaw rate: nothing, the wheels or a gyro, at a scale.
    enum Reader {
        Nothing,
        Wheels(f64),
        Gyro(f64),
    }
    let cases = [
        ("ranges only", Reader::Nothing, true),
        ("wheels as configured", Reader::Wheels(1.1), true),
        ("yaw rate doubled", Reader::Wheels(2.0), true),
        ("yaw rate flipped, doubled", Reader::Wheels(-2.0), true),
        ("as configured, not checked", Reader::Wheels(1.1), false),
        ("doubled, not checked", Reader::Wheels(2.0), false),
        ("flipped, doubled, not checked", Reader::Wheels(-2.0), false),
        ("gyro, right", Reader::Gyro(1.0), true),
        ("gyro flipped", Reader::Gyro(-1.0), true),
        ("gyro right, not checked", Reader::Gyro(1.0), false),
        ("gyro flipped, not checked", Reader::Gyro(-1.0), false),
    ];
    for (label, reader, checked) in cases {
        let mut scenario = cases::one_receiver(arc.clone());
        let mut config = TightEkfConfig {
            known_height: Some(floor),
            ..six.tight_config()?
        };
        match reader {
            Reader::Nothing => {}
            Reader::Wheels(scale) => {
                scenario.sensors.odometry = Some(SimulatedOdometry {
                    yaw_rate_scale: scale - 1.0,
                    ..SimulatedOdometry::default()
                });
                config.odometry = Some(OdometrySettings {
                    checked,
                    ..OdometrySettings::default()
                });
            }
            Reader::Gyro(scale) => {
                scenario.sensors.gyro = Some(SimulatedGyro {
                    scale: scale - 1.0,
                    ..SimulatedGyro::default()
                });
                config.gyro = Some(GyroSettings {
                    checked,
                    ..GyroSettings::default()
                });
            }
        }
        let make = || TightEkf::new(config, &scenario.transmitters, scenario.body.clone());
        let traces = ErrorTrace::runs(&scenario, 1..=seeds, make)?;
        let position = mean_over(&traces, |t| {
            t.position_rms(f64::NEG_INFINITY, f64::INFINITY)
        });
        let heading = mean_over(&traces, |t| t.heading_rms(0.5, f64::INFINITY));
        let mut filter = make()?;
        ErrorTrace::run(&scenario, 1, &mut filter)?;
        let verdict = filter
            .odometry_verdicts()
            .map(|[_, yaw]| yaw)
            .or(filter.gyro_verdict());
        let said = verdict.map_or(String::new(), |verdict| match verdict {
            Verdict::Unchecked => "  not judged".into(),
            Verdict::Agrees { scale } => format!("  agrees, reads {scale:.2}×"),
            Verdict::Contradicts { scale } => format!("  contradicts, reads {scale:.2}×"),
        });
        crate::outln!(
            "  {label:<30} {:6.2} mm {:6.3}°{said}",
            position.unwrap_or(f64::NAN) * 1e3,
            heading.unwrap_or(f64::NAN).to_degrees()
        );
    }
    Ok(())
}

/// The trolley analog (data/rooms/trolley_uwb.toml) over 50 s, standing
/// from 12 s and from 32 s for 10 s each: RMS position and heading error,
/// and the heading σ the filter claims, while standing and while moving
/// (from 5 s), with rest detection (the default) and without.
fn standing(seeds: u64) -> usat::Result<()> {
    const STOPS: [[f64; 2]; 2] = [[12.0, 10.0], [32.0, 10.0]];
    let mut setup =
        usat::setup::Setup::from_toml(include_str!("../../../data/rooms/trolley_uwb.toml"))?;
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

/// The noise cases' table.
fn noise(seeds: u64) -> usat::Result<()> {
    use std::fmt::Write;
    let learning = TightEkfConfig::default();
    let fixed = TightEkfConfig {
        noise_learning: None,
        ..learning
    };
    crate::outln!(
        "Mean NEES of (x, y, z, ψ) and position RMS [mm]; paper room, {HOLD} s standing, \
         scored from {FROM} s after the set-off; {seeds} seeds"
    );
    let mut line = format!("{:<30}", "speed [m/s]");
    for speed in SPEEDS {
        let _ = write!(line, " {speed:>13.1}");
    }
    crate::outln!("{line}");
    for case in &CASES {
        crate::outln!("{}", case.name);
        let rows: [(&str, TightEkfConfig); 3] = [
            ("  learnt (default)", learning),
            ("  not learnt", fixed),
            ("  the filter told the truth", (case.told)(fixed)),
        ];
        for (label, config) in rows {
            let mut line = format!("{label:<30}");
            for speed in SPEEDS {
                let mut scenario = Scenario::paper(speed);
                scenario.start_time = -HOLD;
                (case.corrupt)(&mut scenario);
                let (nees, rms) = figures(&scenario, config, seeds)?;
                let _ = write!(line, " {nees:5.2} ({rms:5.2})");
            }
            crate::outln!("{line}");
        }
    }
    Ok(())
}
