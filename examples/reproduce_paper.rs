//! Reproduces the paper's simulation Tables 1 and 2 on the built-in simulator.
//!
//! ```text
//! cargo run --release --example reproduce_paper
//! cargo run --release --example reproduce_paper -- --format csv
//! cargo run --release --example reproduce_paper -- --runs 20 --seed 100
//! cargo run --release --example reproduce_paper -- --firing-interval 0.05
//! ```
//!
//! Scenario: [`Scenario::paper`] (layout S, the paper's body, the straight run
//! (1,1,0) → (4,4,0) m at 45°, 60 ms firing interval, 6 mm range noise).
//! Each method's statistics are per run and averaged over `--runs` seeds
//! (default 100, seeds `--seed`, `--seed`+1, …).
//!
//! CSV rows: `table,method,speed_mps,metric,ours,paper`, metric one of
//! `x_max_mm,x_rms_mm,y_max_mm,y_rms_mm,z_max_mm,z_rms_mm,p_max_mm,p_rms_mm,psi_max_deg,psi_rms_deg`.

use std::time::Instant;

use usat::sim::{MonteCarlo, RunMetrics, Scenario, paper};
use usat::{
    Estimator, Geometric, InverseMatrix, PaperEkf, PaperEkfConfig, PositionSolver, Snapshot,
    TightEkf, TightEkfConfig, VirtualSensorSource,
};

struct Options {
    csv: bool,
    runs: usize,
    seed: u64,
    firing_interval: f64,
}

fn parse_options() -> Result<Options, String> {
    let mut options = Options {
        csv: false,
        runs: 100,
        seed: 1,
        firing_interval: usat::sim::PAPER_FIRING_INTERVAL,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().ok_or(format!("{arg} needs a value"));
        match arg.as_str() {
            "--format" => match value()?.as_str() {
                "csv" => options.csv = true,
                "text" => options.csv = false,
                other => return Err(format!("unknown format {other}; use text or csv")),
            },
            "--runs" => options.runs = value()?.parse().map_err(|e| format!("--runs: {e}"))?,
            "--seed" => options.seed = value()?.parse().map_err(|e| format!("--seed: {e}"))?,
            "--firing-interval" => {
                options.firing_interval = value()?
                    .parse()
                    .map_err(|e| format!("--firing-interval: {e}"))?;
            }
            "--help" | "-h" => {
                return Err(
                    "usage: reproduce_paper [--format text|csv] [--runs N] [--seed S] [--firing-interval SECONDS]".into(),
                );
            }
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if options.runs == 0 {
        return Err("--runs must be positive".into());
    }
    Ok(options)
}

/// One output cell: which table, method, speed and metric, ours and the paper's.
struct Cell {
    table: &'static str,
    method: &'static str,
    speed: f64,
    metric: &'static str,
    ours: f64,
    paper: f64,
}

/// Mean metrics over the runs at each of the paper's speeds, for the
/// estimator `make` builds for a scenario.
fn sweep<E: Estimator>(
    options: &Options,
    make: impl Fn(&Scenario) -> Result<E, usat::Error> + Sync,
) -> Result<Vec<RunMetrics>, usat::Error> {
    paper::SPEEDS
        .iter()
        .map(|&speed| {
            let scenario = Scenario {
                firing_interval: options.firing_interval,
                ..Scenario::paper(speed)
            };
            let monte_carlo = MonteCarlo {
                runs: options.runs,
                first_seed: options.seed,
                ..MonteCarlo::default()
            };
            Ok(monte_carlo.run(&scenario, || make(&scenario))?.mean)
        })
        .collect()
}

fn snapshot<S: PositionSolver + Clone + Sync>(
    solver: S,
) -> impl Fn(&Scenario) -> Result<Snapshot<S>, usat::Error> + Sync {
    move |s: &Scenario| Snapshot::new(solver.clone(), &s.transmitters, s.body.clone())
}

fn paper_ekf(
    sensors: VirtualSensorSource,
) -> impl Fn(&Scenario) -> Result<PaperEkf, usat::Error> + Sync {
    move |s: &Scenario| {
        let config = PaperEkfConfig {
            sensors,
            ..PaperEkfConfig::default().with_firing_interval(s.firing_interval)
        };
        PaperEkf::new(config, &s.transmitters, s.body.clone())
    }
}

fn tight_ekf(s: &Scenario) -> Result<TightEkf, usat::Error> {
    TightEkf::new(TightEkfConfig::default(), &s.transmitters, s.body.clone())
}

fn axis_cells(
    method: &'static str,
    ours: &[RunMetrics],
    paper_rows: &[paper::AxisRow; 6],
    cells: &mut Vec<Cell>,
) {
    for ((speed, m), row) in paper::SPEEDS.iter().zip(ours).zip(paper_rows) {
        let values = [
            ("x_max_mm", m.x.max),
            ("x_rms_mm", m.x.rms),
            ("y_max_mm", m.y.max),
            ("y_rms_mm", m.y.rms),
            ("z_max_mm", m.z.max),
            ("z_rms_mm", m.z.rms),
        ];
        for ((metric, value), paper) in values.iter().zip(row) {
            cells.push(Cell {
                table: "1",
                method,
                speed: *speed,
                metric,
                ours: value * 1e3,
                paper: *paper,
            });
        }
    }
}

fn pose_cells(
    method: &'static str,
    ours: &[RunMetrics],
    paper_rows: &[paper::PoseRow; 6],
    cells: &mut Vec<Cell>,
) {
    for ((speed, m), row) in paper::SPEEDS.iter().zip(ours).zip(paper_rows) {
        let values = [
            ("p_max_mm", m.position.max * 1e3),
            ("p_rms_mm", m.position.rms * 1e3),
            ("psi_max_deg", m.heading.max.to_degrees()),
            ("psi_rms_deg", m.heading.rms.to_degrees()),
        ];
        for ((metric, value), paper) in values.iter().zip(row) {
            cells.push(Cell {
                table: "2",
                method,
                speed: *speed,
                metric,
                ours: *value,
                paper: *paper,
            });
        }
    }
}

fn print_table(title: &str, cells: &[Cell], table: &str, metrics: &[&str]) {
    println!("\n{title}");
    println!("ours / paper (ratio)");
    let methods: Vec<&str> = {
        let mut m: Vec<&str> = cells
            .iter()
            .filter(|c| c.table == table)
            .map(|c| c.method)
            .collect();
        m.dedup();
        m
    };
    for method in methods {
        println!("\n  {method}");
        print!("  {:>6}", "v m/s");
        for metric in metrics {
            print!("{metric:>24}");
        }
        println!();
        for speed in paper::SPEEDS {
            print!("  {speed:>6.1}");
            for metric in metrics {
                let cell = cells.iter().find(|c| {
                    c.table == table
                        && c.method == method
                        && c.speed == speed
                        && c.metric == *metric
                });
                match cell {
                    Some(c) => print!(
                        "{:>24}",
                        format!("{:.2}/{:.2} ({:.2})", c.ours, c.paper, c.ours / c.paper)
                    ),
                    None => print!("{:>24}", "-"),
                }
            }
            println!();
        }
    }
}

fn main() {
    let options = match parse_options() {
        Ok(o) => o,
        Err(message) => {
            eprintln!("{message}");
            std::process::exit(2);
        }
    };
    let started = Instant::now();
    type Consistency = Vec<(&'static str, Vec<Option<f64>>)>;
    let result = (|| -> Result<(Vec<Cell>, Consistency), usat::Error> {
        let inverse = sweep(&options, snapshot(InverseMatrix::default()))?;
        let geometric = sweep(&options, snapshot(Geometric::default()))?;
        let ekf_readings = sweep(&options, paper_ekf(VirtualSensorSource::Readings))?;
        let ekf_fixes = sweep(&options, paper_ekf(VirtualSensorSource::GeometricFixes))?;
        let tight = sweep(&options, tight_ekf)?;
        let mut cells = Vec::new();
        let t1 = (&paper::TABLE_1_INVERSE_MATRIX, &paper::TABLE_1_GEOMETRIC);
        axis_cells("inverse_matrix", &inverse, t1.0, &mut cells);
        axis_cells("geometric", &geometric, t1.1, &mut cells);
        pose_cells(
            "geometric",
            &geometric,
            &paper::TABLE_2_GEOMETRIC,
            &mut cells,
        );
        // Every filter row is set beside the paper's EKF column.
        pose_cells("ekf_paper", &ekf_readings, &paper::TABLE_2_EKF, &mut cells);
        pose_cells(
            "ekf_paper_geometric",
            &ekf_fixes,
            &paper::TABLE_2_EKF,
            &mut cells,
        );
        pose_cells("ekf_tight", &tight, &paper::TABLE_2_EKF, &mut cells);
        let consistency = vec![
            (
                "ekf_paper",
                ekf_readings.iter().map(|m| m.nees).collect::<Vec<_>>(),
            ),
            (
                "ekf_paper_geometric",
                ekf_fixes.iter().map(|m| m.nees).collect(),
            ),
            ("ekf_tight", tight.iter().map(|m| m.nees).collect()),
        ];
        Ok((cells, consistency))
    })();
    let (cells, consistency) = match result {
        Ok(found) => found,
        Err(e) => {
            eprintln!("simulation failed: {e}");
            std::process::exit(1);
        }
    };
    if options.csv {
        println!("table,method,speed_mps,metric,ours,paper");
        for c in &cells {
            println!(
                "{},{},{:.1},{},{:.4},{}",
                c.table, c.method, c.speed, c.metric, c.ours, c.paper
            );
        }
        return;
    }
    println!(
        "Paper simulation (usat-math §7): layout S, {} ms firing interval, 6 mm range noise, {} runs per speed from seed {}",
        options.firing_interval * 1e3,
        options.runs,
        options.seed
    );
    print_table(
        "Table 1 — error per axis [mm]",
        &cells,
        "1",
        &[
            "x_max_mm", "x_rms_mm", "y_max_mm", "y_rms_mm", "z_max_mm", "z_rms_mm",
        ],
    );
    print_table(
        "Table 2 — position [mm] and heading [deg] error",
        &cells,
        "2",
        &["p_max_mm", "p_rms_mm", "psi_max_deg", "psi_rms_deg"],
    );
    println!(
        "\nFilter consistency: mean NEES of (x, y, z, ψ) per speed (4 = consistent, larger = over-confident)"
    );
    for (method, values) in &consistency {
        let cells: Vec<String> = values
            .iter()
            .map(|v| v.map_or("-".into(), |n| format!("{n:.1}")))
            .collect();
        println!("  {method:<22}{}", cells.join("  "));
    }
    println!("\nComputed in {:.2} s", started.elapsed().as_secs_f64());
}
