//! The paper's Tables 1 and 2 reproduced on the built-in simulator, beside
//! the paper's own figures.

use std::io::{self, Write};

use super::{AxisRow, PoseRow, SPEEDS, TABLE_1_GEOMETRIC, TABLE_1_INVERSE_MATRIX};
use super::{TABLE_2_EKF, TABLE_2_GEOMETRIC};
use crate::error::Result;
use crate::estimator::{Estimator, Snapshot};
use crate::sim::{MonteCarlo, RunMetrics, Scenario};
use crate::solver::{Geometric, InverseMatrix, PositionSolver};
use crate::track::{PaperEkf, PaperEkfConfig, TightEkf, TightEkfConfig, VirtualSensorSource};

/// One figure of the comparison: which table, method, speed and metric,
/// ours and the paper's.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Cell {
    /// `"1"` or `"2"`.
    pub table: &'static str,
    /// `inverse_matrix`, `geometric`, `ekf_paper`, `ekf_paper_geometric` or
    /// `ekf_tight`.
    pub method: &'static str,
    /// Robot speed, m/s.
    pub speed: f64,
    /// `x_max_mm` … `z_rms_mm` (Table 1), `p_max_mm`, `p_rms_mm`,
    /// `psi_max_deg`, `psi_rms_deg` (Table 2).
    pub metric: &'static str,
    /// Our figure, in the metric's unit.
    pub ours: f64,
    /// The paper's.
    pub paper: f64,
}

/// Tables 1 and 2 of the paper, ours beside the paper's, and each filter's
/// consistency (mean NEES of x, y, z, ψ per speed).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Comparison {
    /// Every figure.
    pub cells: Vec<Cell>,
    /// Each filter's mean NEES per speed of [`SPEEDS`].
    pub consistency: Vec<(&'static str, Vec<Option<f64>>)>,
    /// Runs per speed.
    pub runs: usize,
    /// The first run's seed.
    pub seed: u64,
    /// Firing interval, seconds.
    pub firing_interval: f64,
}

impl Comparison {
    /// Runs every method of the tables over `runs` seeds from `seed` at each
    /// of the paper's speeds ([`Scenario::paper`], firing every
    /// `firing_interval` seconds): the inverse-matrix and geometric
    /// snapshots, the paper's EKF with its virtual sensors as the paper
    /// simulated them and from the geometric fixes, and the tight filter,
    /// estimating the height and told it (`ekf_tight_planar`, as the
    /// paper's EKF is).
    ///
    /// # Errors
    /// Those of the scenario and the estimators (for example a bad firing
    /// interval), and [`Error::InvalidSetting`](crate::Error::InvalidSetting)
    /// for no runs.
    pub fn run(runs: usize, seed: u64, firing_interval: f64) -> Result<Self> {
        let sweep = Sweep {
            runs,
            seed,
            firing_interval,
        };
        let inverse = sweep.of(snapshot(InverseMatrix::default()))?;
        let geometric = sweep.of(snapshot(Geometric::default()))?;
        let ekf_readings = sweep.of(paper_ekf(VirtualSensorSource::Readings))?;
        let ekf_fixes = sweep.of(paper_ekf(VirtualSensorSource::GeometricFixes))?;
        let tight = sweep.of(|s: &Scenario| {
            TightEkf::new(TightEkfConfig::default(), &s.transmitters, s.body.clone())
        })?;
        // The tight filter told the height, as the paper's EKF is: a robot
        // on a level floor.
        let planar = sweep.of(|s: &Scenario| {
            let floor = s.trajectory.state_at(0.0).pose.position.z;
            let config = TightEkfConfig {
                known_height: Some(floor),
                ..TightEkfConfig::default()
            };
            TightEkf::new(config, &s.transmitters, s.body.clone())
        })?;
        let mut cells = Vec::new();
        axis_cells(
            "inverse_matrix",
            &inverse,
            &TABLE_1_INVERSE_MATRIX,
            &mut cells,
        );
        axis_cells("geometric", &geometric, &TABLE_1_GEOMETRIC, &mut cells);
        pose_cells("geometric", &geometric, &TABLE_2_GEOMETRIC, &mut cells);
        // Every filter row is set beside the paper's EKF column.
        pose_cells("ekf_paper", &ekf_readings, &TABLE_2_EKF, &mut cells);
        pose_cells("ekf_paper_geometric", &ekf_fixes, &TABLE_2_EKF, &mut cells);
        pose_cells("ekf_tight", &tight, &TABLE_2_EKF, &mut cells);
        pose_cells("ekf_tight_planar", &planar, &TABLE_2_EKF, &mut cells);
        let nees = |metrics: &[RunMetrics]| metrics.iter().map(|m| m.nees).collect();
        let consistency = vec![
            ("ekf_paper", nees(&ekf_readings)),
            ("ekf_paper_geometric", nees(&ekf_fixes)),
            ("ekf_tight", nees(&tight)),
        ];
        Ok(Self {
            cells,
            consistency,
            runs,
            seed,
            firing_interval,
        })
    }

    /// Writes every figure as CSV rows `table,method,speed_mps,metric,ours,paper`.
    ///
    /// # Errors
    /// I/O errors from `out`.
    pub fn write_csv(&self, out: &mut impl Write) -> io::Result<()> {
        writeln!(out, "table,method,speed_mps,metric,ours,paper")?;
        for c in &self.cells {
            writeln!(
                out,
                "{},{},{:.1},{},{:.4},{}",
                c.table, c.method, c.speed, c.metric, c.ours, c.paper
            )?;
        }
        Ok(())
    }

    /// Writes the two tables and the consistency as text, each figure as
    /// `ours/paper (ratio)`.
    ///
    /// # Errors
    /// I/O errors from `out`.
    pub fn write_text(&self, out: &mut impl Write) -> io::Result<()> {
        writeln!(
            out,
            "Paper simulation (docs/maths.md §7): layout S, {} ms firing interval, 6 mm range noise, {} runs per speed from seed {}",
            self.firing_interval * 1e3,
            self.runs,
            self.seed
        )?;
        let axes = [
            "x_max_mm", "x_rms_mm", "y_max_mm", "y_rms_mm", "z_max_mm", "z_rms_mm",
        ];
        self.write_table(out, "Table 1 — error per axis [mm]", "1", &axes)?;
        let pose = ["p_max_mm", "p_rms_mm", "psi_max_deg", "psi_rms_deg"];
        self.write_table(
            out,
            "Table 2 — position [mm] and heading [deg] error",
            "2",
            &pose,
        )?;
        writeln!(
            out,
            "\nFilter consistency: mean NEES of (x, y, z, ψ) per speed (4 = consistent, larger = over-confident)"
        )?;
        for (method, values) in &self.consistency {
            let cells: Vec<String> = values
                .iter()
                .map(|v| v.map_or("-".into(), |n| format!("{n:.1}")))
                .collect();
            writeln!(out, "  {method:<22}{}", cells.join("  "))?;
        }
        Ok(())
    }

    fn write_table(
        &self,
        out: &mut impl Write,
        title: &str,
        table: &str,
        metrics: &[&str],
    ) -> io::Result<()> {
        writeln!(out, "\n{title}")?;
        writeln!(out, "ours / paper (ratio)")?;
        let mut methods: Vec<&str> = self
            .cells
            .iter()
            .filter(|c| c.table == table)
            .map(|c| c.method)
            .collect();
        methods.dedup();
        for method in methods {
            writeln!(out, "\n  {method}")?;
            write!(out, "  {:>6}", "v m/s")?;
            for metric in metrics {
                write!(out, "{metric:>24}")?;
            }
            writeln!(out)?;
            for speed in SPEEDS {
                write!(out, "  {speed:>6.1}")?;
                for metric in metrics {
                    let cell = self.cells.iter().find(|c| {
                        c.table == table
                            && c.method == method
                            && c.speed == speed
                            && c.metric == *metric
                    });
                    let text = cell.map_or("-".into(), |c| {
                        format!("{:.2}/{:.2} ({:.2})", c.ours, c.paper, c.ours / c.paper)
                    });
                    write!(out, "{text:>24}")?;
                }
                writeln!(out)?;
            }
        }
        Ok(())
    }
}

/// The Monte Carlo settings every method is run with.
struct Sweep {
    runs: usize,
    seed: u64,
    firing_interval: f64,
}

impl Sweep {
    /// Mean metrics over the runs at each of the paper's speeds, for the
    /// estimator `make` builds for a scenario.
    fn of<E: Estimator>(
        &self,
        make: impl Fn(&Scenario) -> Result<E> + Sync,
    ) -> Result<Vec<RunMetrics>> {
        SPEEDS
            .iter()
            .map(|&speed| {
                let scenario = Scenario {
                    firing_interval: self.firing_interval,
                    ..Scenario::paper(speed)
                };
                let monte_carlo = MonteCarlo {
                    runs: self.runs,
                    first_seed: self.seed,
                    ..MonteCarlo::default()
                };
                Ok(monte_carlo.run(&scenario, || make(&scenario))?.mean)
            })
            .collect()
    }
}

fn snapshot<S: PositionSolver + Clone + Sync>(
    solver: S,
) -> impl Fn(&Scenario) -> Result<Snapshot<S>> + Sync {
    move |s: &Scenario| Snapshot::new(solver.clone(), &s.transmitters, s.body.clone())
}

fn paper_ekf(sensors: VirtualSensorSource) -> impl Fn(&Scenario) -> Result<PaperEkf> + Sync {
    move |s: &Scenario| {
        let config = PaperEkfConfig {
            sensors,
            ..PaperEkfConfig::default().with_firing_interval(s.firing_interval)
        };
        PaperEkf::new(config, &s.transmitters, s.body.clone())
    }
}

/// The figures of one method in table `table`: per speed, each metric's
/// value (`values` of a run's metrics) beside the paper's row.
fn push_cells<const M: usize>(
    cells: &mut Vec<Cell>,
    (table, method): (&'static str, &'static str),
    ours: &[RunMetrics],
    paper: &[[f64; M]; 6],
    values: impl Fn(&RunMetrics) -> [(&'static str, f64); M],
) {
    for ((&speed, m), row) in SPEEDS.iter().zip(ours).zip(paper) {
        for ((metric, ours), &paper) in values(m).into_iter().zip(row) {
            cells.push(Cell {
                table,
                method,
                speed,
                metric,
                ours,
                paper,
            });
        }
    }
}

/// Table 1's figures of a method: per-axis error, mm.
fn axis_cells(
    method: &'static str,
    ours: &[RunMetrics],
    paper: &[AxisRow; 6],
    cells: &mut Vec<Cell>,
) {
    push_cells(cells, ("1", method), ours, paper, |m| {
        [
            ("x_max_mm", m.x.max * 1e3),
            ("x_rms_mm", m.x.rms * 1e3),
            ("y_max_mm", m.y.max * 1e3),
            ("y_rms_mm", m.y.rms * 1e3),
            ("z_max_mm", m.z.max * 1e3),
            ("z_rms_mm", m.z.rms * 1e3),
        ]
    });
}

/// Table 2's figures of a method: position (mm) and heading (°) error.
fn pose_cells(
    method: &'static str,
    ours: &[RunMetrics],
    paper: &[PoseRow; 6],
    cells: &mut Vec<Cell>,
) {
    push_cells(cells, ("2", method), ours, paper, |m| {
        [
            ("p_max_mm", m.position.max * 1e3),
            ("p_rms_mm", m.position.rms * 1e3),
            ("psi_max_deg", m.heading.max.to_degrees()),
            ("psi_rms_deg", m.heading.rms.to_degrees()),
        ]
    });
}
