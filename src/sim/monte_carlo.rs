//! Many seeded runs of one scenario, spread over the machine's cores.

#[cfg(feature = "parallel")]
use rayon::prelude::*;

use super::metrics::{ErrorAccumulator, RunMetrics};
use super::scenario::Scenario;
use crate::error::{Error, Result};
use crate::estimator::{Estimator, PoseEstimate};
use crate::input::Input;

/// Monte Carlo settings. Each run owns its seed (`first_seed + run`), so a
/// parallel sweep gives exactly the serial result.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MonteCarlo {
    /// Number of runs.
    pub runs: usize,
    /// Seed of the first run.
    pub first_seed: u64,
    /// Spread runs over threads (rayon; without the `parallel` feature the
    /// runs are serial). Results are identical either way.
    pub parallel: bool,
    /// Estimates before this time (seconds) are not scored: the stationary
    /// hold in which filters initialise. Default 0.
    pub score_from: f64,
}

impl Default for MonteCarlo {
    fn default() -> Self {
        Self {
            runs: 20,
            first_seed: 1,
            parallel: true,
            score_from: 0.0,
        }
    }
}

/// The result of a Monte Carlo sweep.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MonteCarloSummary {
    /// Per-run metrics, in seed order.
    pub runs: Vec<RunMetrics>,
    /// Seeds used, in order.
    pub seeds: Vec<u64>,
    /// Mean of the per-run metrics.
    pub mean: RunMetrics,
}

impl MonteCarlo {
    /// Runs `make_estimator()`'s estimator over `runs` seeds of `scenario`
    /// and scores every estimate against the truth at its time.
    ///
    /// # Errors
    /// A scenario or estimator error from any run, or
    /// [`Error::NoEstimates`] if a run produced no scored estimate.
    ///
    /// ```
    /// use usat::{Geometric, Snapshot};
    /// use usat::sim::{MonteCarlo, Scenario};
    /// let scenario = Scenario::paper(0.0);
    /// let make = || Snapshot::new(Geometric::default(), &scenario.transmitters, scenario.body.clone());
    /// let summary = MonteCarlo { runs: 4, ..MonteCarlo::default() }.run(&scenario, make)?;
    /// assert!(summary.mean.position.rms < 0.02);
    /// # Ok::<(), usat::Error>(())
    /// ```
    pub fn run<E, F>(&self, scenario: &Scenario, make_estimator: F) -> Result<MonteCarloSummary>
    where
        E: Estimator,
        F: Fn() -> Result<E> + Sync,
    {
        if self.runs == 0 {
            return Err(Error::InvalidSetting {
                name: "runs",
                value: 0.0,
            });
        }
        scenario.validate()?;
        let seeds: Vec<u64> = (0..self.runs as u64)
            .map(|r| self.first_seed.wrapping_add(r))
            .collect();
        let one = |&seed: &u64| self.run_one(scenario, &make_estimator, seed);
        #[cfg(feature = "parallel")]
        let runs: Vec<RunMetrics> = if self.parallel {
            seeds.par_iter().map(one).collect::<Result<_>>()?
        } else {
            seeds.iter().map(one).collect::<Result<_>>()?
        };
        #[cfg(not(feature = "parallel"))]
        let runs: Vec<RunMetrics> = seeds.iter().map(one).collect::<Result<_>>()?;
        let mean = RunMetrics::mean(&runs);
        Ok(MonteCarloSummary { runs, seeds, mean })
    }

    fn run_one<E: Estimator>(
        &self,
        scenario: &Scenario,
        make_estimator: &impl Fn() -> Result<E>,
        seed: u64,
    ) -> Result<RunMetrics> {
        let mut estimator = make_estimator()?;
        let mut errors = ErrorAccumulator::default();
        let score_from = self.score_from;
        let mut score = |estimate: Option<PoseEstimate>| {
            if let Some(estimate) = estimate.filter(|e| e.time >= score_from) {
                let truth = scenario.trajectory.state_at(estimate.time).pose;
                errors.add(&estimate.pose, &truth);
                if let Some(covariance) = &estimate.covariance {
                    errors.add_nees(&estimate.pose, covariance, &truth);
                }
            }
        };
        for input in scenario.inputs(seed)? {
            let estimate = input.feed(&mut estimator)?;
            // Scored at the firings, as the paper's tables are.
            if matches!(input.input, Input::Ranges(_)) {
                score(estimate);
            }
        }
        // What the estimator held back (a snapshot's last epoch).
        score(estimator.finish()?);
        if errors.count() == 0 {
            return Err(Error::NoEstimates { seed });
        }
        Ok(errors.metrics())
    }
}
