//! `usat robustness`: the tight filter on the hard cases of a real start.

use usat::bound::PathBound;
use usat::sim::Scenario;
use usat::sim::cases::{self, ErrorTrace};
use usat::{TightEkf, TightEkfConfig};

use crate::failure::Failure;

/// The tight filter on the hard cases of a real start.
///
/// Air not as the setup says (10 K either way, or no temperature at all),
/// a robot lifted and put down 1 m away, 2 s without arrivals in a turn,
/// air warming 5 K per minute, 10 % echoes, and one-receiver tags (the
/// height estimated, or known as on a floor robot, and with wheel
/// odometry). Each figure is a mean over --runs seeds from 1, with the
/// default settings otherwise.
#[derive(clap::Args)]
pub struct Options {
    /// Seeds per figure.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    runs: u64,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    air_table(o.runs)?;
    recovery(o.runs)?;
    one_receiver(o.runs)?;
    Ok(())
}

/// What the ranging system believes about the air.
#[derive(Clone, Copy)]
enum Air {
    /// The setup gives this temperature, °C (trusted to ±3 K).
    Given(f64),
    /// The setup gives none: 20 °C nominal, ±15 K.
    Unknown,
}

fn config(air: Air) -> usat::Result<TightEkfConfig> {
    match air {
        Air::Given(t) => TightEkfConfig::default().with_known_temperature(t, 3.0),
        Air::Unknown => TightEkfConfig::default().with_known_temperature(20.0, 15.0),
    }
}

/// Every seed's trace of the tight filter on `scenario`.
fn traces(scenario: &Scenario, air: Air, runs: u64) -> usat::Result<Vec<ErrorTrace>> {
    ErrorTrace::runs(scenario, 1..=runs, || {
        TightEkf::new(config(air)?, &scenario.transmitters, scenario.body.clone())
    })
}

/// The mean of `f` over the traces (NaN when none has it).
fn mean(traces: &[ErrorTrace], f: impl Fn(&ErrorTrace) -> Option<f64>) -> f64 {
    cases::mean_over(traces, f).unwrap_or(f64::NAN)
}

fn air_table(runs: u64) -> usat::Result<()> {
    eprintln!("air not as configured: 18 cases × {runs} seeds …");
    crate::outln!(
        "Air not as configured: position RMS [mm] over the run, and over the last cycle before t = 0 (1 s into the hold)"
    );
    crate::outln!("  setup says        0 m/s         0.5 m/s       1 m/s");
    let cases: [(&str, f64, Air); 6] = [
        ("20 °C (right)", 20.0, Air::Given(20.0)),
        ("10 °C (−10 K)", 20.0, Air::Given(10.0)),
        ("14 °C (−6 K)", 20.0, Air::Given(14.0)),
        ("26 °C (+6 K)", 20.0, Air::Given(26.0)),
        ("30 °C (+10 K)", 20.0, Air::Given(30.0)),
        ("nothing, 28 °C", 28.0, Air::Unknown),
    ];
    for (name, air_celsius, air) in cases {
        let mut line = format!("  {name:<16}");
        for speed in [0.0, 0.5, 1.0] {
            let assumed = match air {
                Air::Given(t) => t,
                Air::Unknown => 20.0,
            };
            let scenario = Scenario::paper(speed).with_air_temperature(air_celsius, assumed)?;
            let t = traces(&scenario, air, runs)?;
            let rms = mean(&t, |t| t.position_rms(f64::NEG_INFINITY, f64::INFINITY));
            let first = mean(&t, |t| t.position_rms(-0.25, 0.0));
            line.push_str(&format!("  {:5.2} {:6.2}  ", rms * 1e3, first * 1e3));
        }
        crate::outln!("{}", line.trim_end());
    }
    Ok(())
}

fn recovery(runs: u64) -> usat::Result<()> {
    eprintln!("recovery, changing air, echoes: 7 cases × {runs} seeds …");
    let right = Air::Given(20.0);
    let kidnap = traces(&cases::kidnap(1.0, 2.0), right, runs)?;
    let settle = |t: &[ErrorTrace], from| mean(t, |t| t.settling_time(from, 0.01, 0.5));
    crate::outln!(
        "Kidnap 1 m at 2 s: back under 10 mm RMS (over 0.5 s) after {:.2} s",
        settle(&kidnap, 2.0)
    );
    let dropout = traces(&cases::dropout_in_turn(2.0, 2.0), right, runs)?;
    crate::outln!(
        "Dropout 2 s in a 0.5 rad/s turn: under 10 mm RMS (over 0.5 s) {:.2} s after the arrivals return",
        settle(&dropout, 4.0)
    );
    let rms = |t: &[ErrorTrace]| mean(t, |t| t.position_rms(2.0, f64::INFINITY)) * 1e3;
    let still = traces(&cases::temperature_ramp(0.0, 60.0), right, runs)?;
    let ramp = traces(&cases::temperature_ramp(5.0, 60.0), right, runs)?;
    crate::outln!(
        "Ramp 5 K/min over 60 s: {:.2} mm RMS against {:.2} mm in constant air ({:.2}×)",
        rms(&ramp),
        rms(&still),
        rms(&ramp) / rms(&still)
    );
    let mut echoes = Scenario::paper(1.0);
    echoes.noise.outlier_probability = 0.1;
    let clean = traces(&Scenario::paper(1.0), right, runs)?;
    let echoed = traces(&echoes, right, runs)?;
    crate::outln!(
        "10 % echoes at 1 m/s: {:.2} mm RMS against {:.2} mm ({:+.1} %)",
        rms(&echoed),
        rms(&clean),
        (rms(&echoed) / rms(&clean) - 1.0) * 100.0
    );
    Ok(())
}

fn one_receiver(runs: u64) -> usat::Result<()> {
    eprintln!("one receiver: 3 rooms × 3 settings × {runs} seeds …");
    let six = usat::setup::Setup::from_toml(include_str!(
        "../../../data/rooms/six_transmitters_s_path.toml"
    ))?;
    let s_path = six.scenario()?.expect("a [simulation] section");
    // The S-path is a polygon whose heading steps at each waypoint, which
    // simulated wheels read as rate spikes; the same room driven on a
    // smooth arc shows what odometry does on a real curve.
    let mut arc = s_path.clone();
    arc.trajectory = usat::sim::Trajectory::Arc {
        start: usat::geometry::Pose::new(2.5, 1.5, 0.0, 0.0),
        speed: 0.5,
        yaw_rate: 0.4,
    };
    arc.end_time = 15.0;
    let rooms = [
        ("paper room, 0.5 m/s line", Scenario::paper(0.5)),
        ("six transmitters, 0.5 m/s S-path", s_path),
        ("six transmitters, 0.5 m/s arc at 0.4 rad/s", arc),
    ];
    for (name, room) in rooms {
        let floor = room.trajectory.state_at(0.0).pose.position.z;
        let settings = [
            ("height estimated", None, false),
            ("height known", Some(floor), false),
            ("height known, odometry", Some(floor), true),
        ];
        for (label, known_height, wheels) in settings {
            let mut scenario = cases::one_receiver(room.clone());
            let mut config = TightEkfConfig {
                known_height,
                ..config(Air::Given(20.0))?
            };
            if wheels {
                scenario.sensors.odometry = Some(usat::sim::SimulatedOdometry::default());
                config.odometry = Some(usat::track::OdometrySettings::default());
            }
            let t = ErrorTrace::runs(&scenario, 1..=runs, || {
                TightEkf::new(config, &scenario.transmitters, scenario.body.clone())
            })?;
            let estimates = mean(&t, |t| Some(t.points.len() as f64 / t.firings as f64));
            let bound_rms = path_bound_rms(&scenario, &config, &t)?;
            let length = if wheels { " but for its length" } else { "" };
            crate::outln!(
                "One receiver, {name}, {label}: {:.2} mm RMS (bound with the path known{length} {:.2}), heading {:.2}° RMS and NEES {:.2} once moving, estimates for {:.0} % of firings",
                mean(&t, |t| t.position_rms(f64::NEG_INFINITY, f64::INFINITY)) * 1e3,
                bound_rms * 1e3,
                mean(&t, |t| t.heading_rms(0.5, f64::INFINITY)).to_degrees(),
                mean(&t, |t| t.heading_nees(0.5, f64::INFINITY)),
                estimates * 100.0
            );
        }
    }
    Ok(())
}

/// The bound with the path known (perfect wheels; with wheels, up to the
/// scale error the filter learns) at the estimates of `traces` (seeds 1,
/// 2, …), averaged over the runs: what no estimator beats.
fn path_bound_rms(
    scenario: &Scenario,
    config: &TightEkfConfig,
    traces: &[ErrorTrace],
) -> usat::Result<f64> {
    let bound = PathBound {
        alpha_prior_sigma: config.estimate_alpha.then_some(config.alpha_prior_sigma),
        known_height: config.known_height.is_some(),
        speed_scale_sigma: config.odometry.map(|o| o.speed_scale_sigma),
        offset_prior_sigma: config.range_offset.map(|r| r.prior_sigma),
    };
    let mut bounds = Vec::with_capacity(traces.len());
    for (seed, trace) in (1..).zip(traces) {
        let along = bound.along(scenario, seed)?;
        bounds.extend(along.position_rms(trace.points.iter().map(|p| p.time)));
    }
    Ok(bounds.iter().sum::<f64>() / bounds.len() as f64)
}
