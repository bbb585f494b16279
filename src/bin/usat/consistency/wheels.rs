//! The wheels' and gyro's table: what the ranges say of a yaw rate read
//! right, scaled or flipped, on one receiver's arc.

use usat::sim::cases::{ErrorTrace, mean_over};
use usat::{TightEkf, TightEkfConfig};

/// Wheels whose yaw rate is right, twice too large, or of the wrong sign
/// and twice too large, and a gyro right or of the wrong sign, checked and
/// trusted, on a robot of one receiver in the six-transmitter room driving
/// a 0.5 m/s arc at 0.4 rad/s, the height known.
pub fn table(seeds: u64) -> usat::Result<()> {
    use usat::sim::{SimulatedGyro, SimulatedOdometry, Trajectory, cases};
    use usat::track::{GyroSettings, OdometrySettings, Verdict};
    let six = usat::setup::Setup::from_toml(include_str!(
        "../../../../data/rooms/six_transmitters_s_path.toml"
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
