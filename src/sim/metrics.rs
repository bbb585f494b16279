//! Error statistics with the paper's definitions (docs/maths.md §7.4).
//!
//! Per-axis errors are the signed components of `P̂ − P` (max of the absolute
//! value); the position error is the Euclidean norm `|P̂ − P|`; the heading
//! error is `|wrap(ψ̂ − ψ)|`. RMS is `sqrt(mean(e²))`. Statistics are per run;
//! a Monte Carlo summary averages them over runs.

use crate::estimator::PoseEstimate;
use crate::geometry::{Pose, wrap_angle};

/// Maximum absolute and RMS value of one error component, in SI units
/// (metres, or radians for heading).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ErrorStat {
    /// Largest absolute error.
    pub max: f64,
    /// Root mean square error.
    pub rms: f64,
}

/// Error statistics of one run (or their mean over runs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RunMetrics {
    /// x error, metres.
    pub x: ErrorStat,
    /// y error, metres.
    pub y: ErrorStat,
    /// z error, metres.
    pub z: ErrorStat,
    /// 3-D position error `|P̂ − P|`, metres.
    pub position: ErrorStat,
    /// Heading error `|wrap(ψ̂ − ψ)|`, radians.
    pub heading: ErrorStat,
    /// Number of estimates the statistics cover.
    pub estimates: usize,
    /// Number of them whose heading was scored (the truth had one there).
    pub headings: usize,
    /// Mean normalised estimation error squared of (x, y, z, ψ),
    /// `eᵀ P⁻¹ e`, over the estimates that carry a covariance; `None` when
    /// none does. A consistent filter averages 4 (the state dimension);
    /// larger means over-confident.
    pub nees: Option<f64>,
}

impl RunMetrics {
    /// The component-wise mean of several runs' metrics (`estimates` is summed).
    #[must_use]
    pub fn mean(runs: &[RunMetrics]) -> RunMetrics {
        let n = runs.len().max(1) as f64;
        let mean_stat = |pick: fn(&RunMetrics) -> ErrorStat| ErrorStat {
            max: runs.iter().map(|r| pick(r).max).sum::<f64>() / n,
            rms: runs.iter().map(|r| pick(r).rms).sum::<f64>() / n,
        };
        RunMetrics {
            x: mean_stat(|r| r.x),
            y: mean_stat(|r| r.y),
            z: mean_stat(|r| r.z),
            position: mean_stat(|r| r.position),
            heading: mean_stat(|r| r.heading),
            estimates: runs.iter().map(|r| r.estimates).sum(),
            headings: runs.iter().map(|r| r.headings).sum(),
            nees: {
                let values: Vec<f64> = runs.iter().filter_map(|r| r.nees).collect();
                (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
            },
        }
    }
}

/// Accumulates errors of estimates against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorAccumulator {
    max: [f64; 5],
    sum_sq: [f64; 5],
    count: usize,
    /// Estimates whose heading was scored (the truth had one).
    headings: usize,
    nees_sum: f64,
    nees_count: usize,
}

impl ErrorAccumulator {
    /// The errors of the `estimates` from `from` seconds on against a truth
    /// file's rows, interpolated to each estimate's time
    /// ([`truth_at`](crate::replay::truth_at)); estimates outside the
    /// truth's span are left out.
    #[must_use]
    pub fn against_truth(estimates: &[PoseEstimate], truth: &[(f64, Pose)], from: f64) -> Self {
        let mut errors = Self::default();
        for e in estimates.iter().filter(|e| e.time >= from) {
            if let Some(pose) = crate::replay::truth_at(truth, e.time) {
                errors.add(&e.pose, &pose);
            }
        }
        errors
    }

    /// Adds one estimate and the true pose at the same instant; a truth
    /// heading of NaN (unknown) scores the position only.
    pub fn add(&mut self, estimate: &Pose, truth: &Pose) {
        let d = estimate.position - truth.position;
        let errors = [
            d.x,
            d.y,
            d.z,
            d.norm(),
            wrap_angle(estimate.heading - truth.heading),
        ];
        let scored = if truth.heading.is_nan() { 4 } else { 5 };
        for ((max, sum), e) in self
            .max
            .iter_mut()
            .zip(&mut self.sum_sq)
            .zip(errors)
            .take(scored)
        {
            *max = max.max(e.abs());
            *sum += e * e;
        }
        self.count += 1;
        self.headings += scored - 4;
    }

    /// Adds an estimate's normalised estimation error squared from its
    /// (x, y, z, ψ) covariance; a singular covariance, and a truth without
    /// a heading, are skipped.
    pub fn add_nees(&mut self, estimate: &Pose, covariance: &nalgebra::Matrix4<f64>, truth: &Pose) {
        if truth.heading.is_nan() {
            return;
        }
        let d = estimate.position - truth.position;
        let e = nalgebra::Vector4::new(d.x, d.y, d.z, wrap_angle(estimate.heading - truth.heading));
        if let Some(chol) = covariance.cholesky() {
            let nees = e.dot(&chol.solve(&e));
            if nees.is_finite() {
                self.nees_sum += nees;
                self.nees_count += 1;
            }
        }
    }

    /// Number of estimates added.
    #[must_use]
    pub fn count(&self) -> usize {
        self.count
    }

    /// The statistics so far (all zero before any estimate).
    #[must_use]
    pub fn metrics(&self) -> RunMetrics {
        let stat = |k: usize| {
            let n = if k == 4 { self.headings } else { self.count };
            ErrorStat {
                max: self.max[k],
                rms: (self.sum_sq[k] / n.max(1) as f64).sqrt(),
            }
        };
        RunMetrics {
            x: stat(0),
            y: stat(1),
            z: stat(2),
            position: stat(3),
            heading: stat(4),
            estimates: self.count,
            headings: self.headings,
            nees: (self.nees_count > 0).then(|| self.nees_sum / self.nees_count as f64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn definitions_match_the_spec() {
        let mut acc = ErrorAccumulator::default();
        let truth = Pose::new(0.0, 0.0, 0.0, 3.1);
        acc.add(&Pose::new(0.003, -0.004, 0.0, -3.1), &truth);
        acc.add(&Pose::new(-0.001, 0.0, 0.0, 3.1), &truth);
        let m = acc.metrics();
        assert_relative_eq!(m.x.max, 0.003);
        assert_relative_eq!(m.x.rms, (0.00001f64 / 2.0).sqrt());
        assert_relative_eq!(m.position.max, 0.005, epsilon = 1e-15);
        // Heading error wraps across ±π: 3.1 vs −3.1 is 2π − 6.2 ≈ 0.083 rad.
        assert_relative_eq!(
            m.heading.max,
            2.0 * core::f64::consts::PI - 6.2,
            epsilon = 1e-12
        );
        assert_eq!((m.estimates, m.headings), (2, 2));
        // A truth without a heading scores the position alone.
        acc.add(
            &Pose::new(0.0, 0.0, 0.0, 1.0),
            &Pose::new(0.0, 0.0, 0.0, f64::NAN),
        );
        let m = acc.metrics();
        assert_eq!((m.estimates, m.headings), (3, 2));
        assert_relative_eq!(
            m.heading.max,
            2.0 * core::f64::consts::PI - 6.2,
            epsilon = 1e-12
        );
        assert!(m.heading.rms.is_finite());
    }
}
