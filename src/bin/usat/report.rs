//! `usat report`: every measured figure of docs/results.md, made anew.

use std::io::Write;

use usat::replay::{read_truth, truth_at};
use usat::setup::Setup;
use usat::sim::cases::{self, ErrorTrace};
use usat::sim::{ErrorAccumulator, RunMetrics, Scenario, SimulatedBarometer};
use usat::track::{smooth_rts, smooth_states};
use usat::{
    BarometerSettings, Estimator, MeasurementEvent, PoseEstimate, TightEkf, TightEkfConfig,
};

use crate::failure::{self, Failure};
use crate::out;

/// Write the measured figures (docs/results.md) anew.
///
/// Runs each measurement the page holds on the built-in simulator and the
/// shipped logs, all seeded, and writes them as one Markdown page: the
/// same page on any machine, so it is never edited by hand. Takes a few
/// minutes; progress goes to stderr.
#[derive(clap::Args)]
pub struct Options {
    /// Where to write the page; without it, stdout.
    #[arg(long)]
    out: Option<String>,
}

/// One section: its heading, what it shows, and the command that makes it.
struct Section {
    title: &'static str,
    about: &'static str,
    command: &'static [&'static str],
}

const SECTIONS: &[Section] = &[
    Section {
        title: "The paper's simulation (Tables 1 and 2)",
        about: "The paper's scenario (layout S, its body, the straight run at 45° after a 1 s hold, 60 ms firings, 6 mm range noise): each method's statistics per run, averaged over 100 seeds per speed, beside the paper's.",
        command: &["reproduce-paper", "--runs", "100"],
    },
    Section {
        title: "Static accuracy against the Cramér–Rao bound",
        about: "The three position solvers on a standing receiver, RMS error over the bound per axis: the least-squares fix sits on it.",
        command: &["accuracy", "static"],
    },
    Section {
        title: "Time of arrival against the Cramér–Rao bound",
        about: "The arrival detectors on simulated bursts, by signal-to-noise ratio.",
        command: &["accuracy", "toa"],
    },
    Section {
        title: "Robust start and recovery",
        about: "The tight filter where a real start is hard: air not as configured, a kidnap, a dropout in a turn, changing air, echoes, one receiver.",
        command: &["robustness", "--runs", "100"],
    },
    Section {
        title: "The robot's own sensors",
        about: "Odometry and a gyro beside the ranges, the radio trolley analog beside its bounds, and late ranges.",
        command: &["sensors", "--seeds", "6"],
    },
    Section {
        title: "Uncertainty that matches the error",
        about: "Whether the tight filter's claimed σ covers its errors when the ranges are noisier than the setup says, and what learning the noise (`TightEkfConfig::noise_learning`, docs/maths.md §10.3a) does: with it, without it, and with the filter told the truth.",
        command: &["consistency", "--seeds", "20"],
    },
    Section {
        title: "How well any filter could do in the sample room",
        about: "The Cramér–Rao bound of a robot standing in `data/sample`'s room.",
        command: &["accuracy", "pose", "--setup", "data/sample/setup.toml"],
    },
    Section {
        title: "The bound along the sample run",
        about: "The Cramér–Rao bound along `data/sample`'s simulated run (seed 1) for a robot that knew its path: no estimator, with odometry or without, beats it on that run.",
        command: &["accuracy", "path", "--setup", "data/sample/setup.toml"],
    },
];

pub fn run(o: &Options) -> Result<(), Failure> {
    let mut page = String::from(
        "# Measured figures\n\n\
         Written by `usat report --out docs/results.md` (from a checkout, `cargo run \
         --release --features cli -- report --out docs/results.md`); never edited by hand. \
         Every figure is seeded: the page is the same on any machine. Speed is not here \
         (it is the machine's): `cargo bench` measures it.\n",
    );
    for section in SECTIONS {
        eprintln!("report: {} …", section.title);
        let (result, text) = out::capture(|| crate::run_args(section.command));
        result?;
        page.push_str(&format!(
            "\n## {}\n\n{}\n\n`usat {}`\n\n```text\n{}\n```\n",
            section.title,
            section.about,
            section.command.join(" "),
            text.trim_end()
        ));
    }
    for (title, about, make) in [
        (
            "Smoothing",
            "Rauch–Tung–Striebel over the tight filter's own steps (`track::smooth_rts`, `usat track --smooth`) against the filter, and on the radio trolley against the two-filter smoother it replaced.",
            smoothing as fn() -> Result<(), Failure>,
        ),
        (
            "A barometer",
            "A barometric height with its own drifting bias (`TightEkfConfig::barometer`) on the paper's floor, the height not told to the filter.",
            barometer,
        ),
    ] {
        eprintln!("report: {title} …");
        let (result, text) = out::capture(make);
        result?;
        page.push_str(&format!(
            "\n## {title}\n\n{about}\n\n```text\n{}\n```\n",
            text.trim_end()
        ));
    }
    match &o.out {
        Some(path) => {
            let mut file = failure::create(path)?;
            file.write_all(page.as_bytes())
                .and_then(|()| file.flush())
                .map_err(Failure::io(path))?;
            eprintln!("report: written to {path}");
            Ok(())
        }
        None => {
            crate::outln!("{}", page.trim_end());
            Ok(())
        }
    }
}

/// The filter's estimate at the end of each epoch, as a smoother reports.
fn filtered(events: &[MeasurementEvent], filter: &mut TightEkf) -> usat::Result<Vec<PoseEstimate>> {
    let mut out = Vec::new();
    for (k, event) in events.iter().enumerate() {
        filter.update(event)?;
        if events
            .get(k + 1)
            .is_none_or(|next| next.emitted_at() != event.emitted_at())
        {
            out.extend(filter.estimate());
        }
    }
    Ok(out)
}

/// Errors from t = 0 on, each estimate against the truth at its time.
fn score(estimates: &[PoseEstimate], truth: impl Fn(f64) -> Option<usat::Pose>) -> RunMetrics {
    let mut errors = ErrorAccumulator::default();
    for e in estimates.iter().filter(|e| e.time >= 0.0) {
        if let Some(t) = truth(e.time) {
            errors.add(&e.pose, &t);
        }
    }
    errors.metrics()
}

fn row(label: &str, m: &RunMetrics) {
    crate::outln!(
        "  {label:<34} {:7.2} mm {:7.3}°",
        m.position.rms * 1e3,
        m.heading.rms.to_degrees()
    );
}

fn smoothing() -> Result<(), Failure> {
    smoothing_sample()?;
    smoothing_paper()?;
    smoothing_trolley()
}

/// The shipped ultrasonic log, filtered and smoothed.
fn smoothing_sample() -> Result<(), Failure> {
    let sample = Setup::from_toml(include_str!("../../../data/sample/setup.toml"))?;
    let log = sample.read_arrivals(include_str!("../../../data/sample/arrivals.csv"))?;
    let (truth, _) = read_truth(include_str!("../../../data/sample/truth.csv"));
    let config = sample.tight_config()?;
    let make = || TightEkf::new(config, &sample.transmitters(), sample.body()?);
    let at = |t| truth_at(&truth, t);
    crate::outln!("data/sample (ultrasound), position and heading RMS from t = 0");
    row("filter", &score(&filtered(&log.events, &mut make()?)?, at));
    row(
        "smoothed",
        &score(&smooth_rts(&log.events, make)?.estimates, at),
    );
    Ok(())
}

/// The paper's runs, filtered and smoothed.
fn smoothing_paper() -> Result<(), Failure> {
    crate::outln!("the paper's runs, 4 seeds (RMS of the runs' RMS)");
    for speed in [0.5, 1.0] {
        let scenario = Scenario::paper(speed);
        let (mut f, mut s) = (0.0, 0.0);
        for seed in 1..=4 {
            let events: Vec<_> = scenario.simulate(seed)?.map(|x| x.event).collect();
            let make = || {
                TightEkf::new(
                    TightEkfConfig::default(),
                    &scenario.transmitters,
                    scenario.body.clone(),
                )
            };
            let truth = |t| Some(scenario.trajectory.state_at(t).pose);
            f += score(&filtered(&events, &mut make()?)?, truth)
                .position
                .rms
                .powi(2);
            s += score(&smooth_rts(&events, make)?.estimates, truth)
                .position
                .rms
                .powi(2);
        }
        crate::outln!(
            "  {speed} m/s: filter {:.2} mm, smoothed {:.2} mm",
            (f / 4.0).sqrt() * 1e3,
            (s / 4.0).sqrt() * 1e3
        );
    }
    Ok(())
}

/// The radio trolley analog, filtered and smoothed both ways.
fn smoothing_trolley() -> Result<(), Failure> {
    let trolley = Setup::from_toml(include_str!("../../../data/rooms/trolley_uwb.toml"))?;
    let mut scenario = trolley
        .scenario()?
        .ok_or_else(|| Failure::Run("the trolley setup has no [simulation] section".into()))?;
    scenario.end_time = 40.0;
    let config = trolley.tight_config()?;
    let events: Vec<_> = scenario.simulate(1)?.map(|f| f.event).collect();
    let make = || TightEkf::new(config, &trolley.transmitters(), trolley.body()?);
    let truth = |t| Some(scenario.trajectory.state_at(t).pose);
    crate::outln!("the radio trolley analog, first 40 s, seed 1");
    row("filter", &score(&filtered(&events, &mut make()?)?, truth));
    row(
        "smoothed (RTS)",
        &score(&smooth_rts(&events, make)?.estimates, truth),
    );
    row(
        "two-filter smoother",
        &score(&smooth_states(&events, make)?.estimates, truth),
    );
    Ok(())
}

fn barometer() -> Result<(), Failure> {
    let plain = Scenario::paper(1.0);
    let mut with = plain.clone();
    with.sensors.barometer = Some(SimulatedBarometer::default());
    let rms = |scenario: &Scenario, config: TightEkfConfig| -> Result<f64, Failure> {
        let traces = ErrorTrace::runs(scenario, 1..=6, || {
            TightEkf::new(config, &scenario.transmitters, scenario.body.clone())
        })?;
        cases::mean_over(&traces, |t| t.height_rms(2.0, f64::INFINITY))
            .ok_or_else(|| Failure::Run("no estimates".into()))
    };
    let config = TightEkfConfig {
        barometer: Some(BarometerSettings::default()),
        ..TightEkfConfig::default()
    };
    crate::outln!("the paper's run at 1 m/s, height RMS after 2 s, 6 seeds");
    crate::outln!(
        "  ranges only          {:6.2} mm",
        rms(&plain, TightEkfConfig::default())? * 1e3
    );
    crate::outln!(
        "  with a barometer     {:6.2} mm",
        rms(&with, config)? * 1e3
    );
    Ok(())
}
