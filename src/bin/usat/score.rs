//! `usat track --truth`: the track's errors against a truth file, and
//! whether the filter's claimed uncertainty covers them (the NEES).

use nalgebra::{Matrix2, Vector2};
use usat::replay::{truth_at, truth_has_headings};
use usat::sim::ErrorAccumulator;
use usat::{Pose, PoseEstimate};

use crate::failure::Failure;

/// Mean normalised estimation errors squared, each part on its own: a
/// consistent filter averages the part's dimension (2, 1, 1).
#[derive(Debug, Default)]
struct Nees {
    horizontal: Mean,
    vertical: Mean,
    heading: Mean,
}

/// A running mean.
#[derive(Debug, Default, Clone, Copy)]
struct Mean {
    sum: f64,
    count: usize,
}

impl Mean {
    fn add(&mut self, value: f64) {
        if value.is_finite() {
            self.sum += value;
            self.count += 1;
        }
    }

    fn get(self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
}

impl Nees {
    fn add(&mut self, estimate: &PoseEstimate, truth: &Pose) {
        let Some(p) = estimate.covariance else {
            return;
        };
        let d = estimate.pose.position - truth.position;
        let horizontal = Vector2::new(d.x, d.y);
        let block = Matrix2::new(p[(0, 0)], p[(0, 1)], p[(1, 0)], p[(1, 1)]);
        if let Some(chol) = block.cholesky() {
            self.horizontal
                .add(horizontal.dot(&chol.solve(&horizontal)));
        }
        if p[(2, 2)] > 0.0 {
            self.vertical.add(d.z * d.z / p[(2, 2)]);
        }
        if !truth.heading.is_nan() && p[(3, 3)] > 0.0 {
            let e = usat::geometry::wrap_angle(estimate.pose.heading - truth.heading);
            self.heading.add(e * e / p[(3, 3)]);
        }
    }
}

/// Prints the errors of the estimates from t = 0 on against the truth
/// rows of `path`, and the NEES beside them.
///
/// # Errors
/// [`Failure::Unusable`] (exit code 4) for a truth with no usable row, or
/// none within the estimates' span: a score of nothing is no score.
pub fn print(path: &str, estimates: &[PoseEstimate], truth: &[(f64, Pose)]) -> Result<(), Failure> {
    let unusable = |why: String| Failure::Unusable {
        path: path.to_owned(),
        why,
    };
    let (Some(first), Some(last)) = (truth.first(), truth.last()) else {
        return Err(unusable("no usable truth row".into()));
    };
    let mut errors = ErrorAccumulator::default();
    let mut nees = Nees::default();
    for estimate in estimates.iter().filter(|e| e.time >= 0.0) {
        if let Some(pose) = truth_at(truth, estimate.time) {
            errors.add(&estimate.pose, &pose);
            nees.add(estimate, &pose);
        }
    }
    if errors.count() == 0 {
        return Err(unusable(format!(
            "no estimate from t = 0 on lies within the truth's {} to {} s",
            first.0, last.0
        )));
    }
    let m = errors.metrics();
    let heading = if m.headings > 0 {
        format!(
            "heading RMS {:.3}°, max {:.3}°",
            m.heading.rms.to_degrees(),
            m.heading.max.to_degrees()
        )
    } else {
        "heading not scored (the truth has none)".to_owned()
    };
    crate::outln!(
        "error vs {path} ({} estimates, t >= 0): position RMS {:.2} mm, max {:.2} mm; {heading}",
        m.estimates,
        m.position.rms * 1e3,
        m.position.max * 1e3,
    );
    if !truth_has_headings(truth) && m.headings > 0 {
        crate::outln!("  headings scored where the truth has one: {}", m.headings);
    }
    let part = |name: &str, mean: Mean, dim: u32| {
        mean.get()
            .map(|v| format!("{name} {v:.2} ({dim} if consistent)"))
    };
    let parts: Vec<String> = [
        part("x–y", nees.horizontal, 2),
        part("z", nees.vertical, 1),
        part("heading", nees.heading, 1),
    ]
    .into_iter()
    .flatten()
    .collect();
    if parts.is_empty() {
        crate::outln!("  NEES: none (the estimates carry no covariance)");
    } else {
        crate::outln!("  NEES: {}", parts.join(", "));
    }
    Ok(())
}
