//! Nonlinear least squares on the ranges (docs/maths.md §2, refinement).

use crate::settings::Settings;
use nalgebra::{Matrix3, Point3, Vector3};

use super::{
    FixDetails, Geometric, InverseMatrix, Linearisation, PositionSolver, RESIDUAL_GATE, Side,
    check_inputs, check_max_range, check_residual_gate, check_sigma, finish_fix, invert_gram,
    linearise, residual_limit,
};
use crate::error::{Degeneracy, Error, Result};
use crate::geometry::Transmitter;
use crate::solver::Fix;

/// Maximum-likelihood position for independent Gaussian range noise:
/// minimises `Σ_i (|R − T_i| − d_i)²` by Levenberg–Marquardt, started from
/// the [`Geometric`] fix on the hinted [`side`](Self::side).
///
/// Works with N ≥ 3 transmitters at any heights. Its covariance
/// `σ_d²(JᵀJ)⁻¹` is the Cramér–Rao bound at the fix, and its static error
/// attains it (see the `static_accuracy` example).
///
/// ```
/// use usat::{LeastSquares, PositionSolver};
/// use usat::geometry::paper_layout_flat;
/// use usat::solver::FixDetails;
/// use nalgebra::Point3;
/// let layout = paper_layout_flat();
/// let truth = Point3::new(4.0, 1.0, 0.2);
/// let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm() + 0.003).collect();
/// let fix = LeastSquares::default().solve(&layout, &ranges)?;
/// assert!((fix.position - truth).norm() < 0.02);
/// let sigma_3d = fix.covariance.unwrap().trace().sqrt();
/// assert!(sigma_3d < 0.02);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct LeastSquares {
    /// Standard deviation of the range noise, metres; scales the covariance.
    /// Default 0.006 m.
    pub range_sigma: f64,
    /// Iteration limit. Default 20.
    pub max_iterations: usize,
    /// Convergence threshold on the step length, metres. Default 1e-7 m.
    pub tolerance: f64,
    /// Side of the transmitters' plane for the starting point. Default below.
    pub side: Side,
    /// Largest accepted range, metres. Default 100 m.
    pub max_range: f64,
    /// Known height of the receiver, metres (a robot on a level floor):
    /// `Some(z)` solves for x and y only. It matters most when the
    /// transmitters are barely above the receivers, where ranges hardly
    /// observe height and the mirror solutions lie close together. The
    /// covariance then has zero variance in z. Default `None`.
    pub known_height: Option<f64>,
    /// Largest accepted residual RMS, in multiples of `range_sigma` (floored
    /// at 1e-12 of the longest range, the rounding of exact ranges). A
    /// minimum that fits its ranges worse is a local minimum or ranges that
    /// contradict each other (an echo): the solver restarts from other
    /// points, and if none fits, returns
    /// [`Error::RangesDoNotFit`]. `f64::INFINITY` accepts any minimum.
    /// Default 10 (Gaussian noise leaves a residual RMS below σ).
    #[cfg_attr(feature = "serde", serde(default = "super::default_residual_gate"))]
    pub residual_gate: f64,
}

impl Default for LeastSquares {
    fn default() -> Self {
        Self {
            range_sigma: 0.006,
            max_iterations: 20,
            tolerance: 1e-7,
            side: Side::Below,
            max_range: 100.0,
            known_height: None,
            residual_gate: RESIDUAL_GATE,
        }
    }
}

impl Settings for LeastSquares {
    #[inline]
    fn validate(&self) -> Result<()> {
        check_sigma(self.range_sigma)?;
        check_max_range(self.max_range)?;
        if self.max_iterations == 0 {
            return Err(Error::InvalidSetting {
                name: "max_iterations",
                value: 0.0,
            });
        }
        if let Some(z) = self.known_height
            && !z.is_finite()
        {
            return Err(Error::InvalidSetting {
                name: "known_height",
                value: z,
            });
        }
        check_residual_gate(self.residual_gate)?;
        if !(self.tolerance > 0.0 && self.tolerance.is_finite()) {
            return Err(Error::InvalidSetting {
                name: "tolerance",
                value: self.tolerance,
            });
        }
        Ok(())
    }
}

impl LeastSquares {
    /// Starting point: the geometric fix if it exists, otherwise the point on
    /// the hinted side of the transmitters' centroid whose mean squared range
    /// matches (exact for a horizontal layout and a receiver under the centroid).
    fn start(&self, transmitters: &[Transmitter], ranges: &[f64]) -> Point3<f64> {
        let geometric = Geometric {
            range_sigma: self.range_sigma,
            side: self.side,
            max_range: self.max_range,
            ..Geometric::default()
        };
        if let Ok(position) = geometric.position(transmitters, ranges) {
            return position;
        }
        centroid_start(transmitters, ranges, self.side)
    }
}

/// The point on `side` of the transmitters' centroid whose mean squared range
/// matches (exact for a horizontal layout and a receiver under the centroid).
fn centroid_start(transmitters: &[Transmitter], ranges: &[f64], side: Side) -> Point3<f64> {
    let n = transmitters.len() as f64;
    let centroid = transmitters
        .iter()
        .fold(Vector3::zeros(), |a, t| a + t.position.coords)
        / n;
    let spread = transmitters
        .iter()
        .map(|t| (t.position.coords - centroid).norm_squared())
        .sum::<f64>()
        / n;
    let mean_square = ranges.iter().map(|d| d * d).sum::<f64>() / n;
    let depth = (mean_square - spread).max(1e-4).sqrt();
    let sign = match side {
        Side::Below => -1.0,
        Side::Above => 1.0,
    };
    Point3::from(centroid + Vector3::z() * (sign * depth))
}

/// Where to start again when the first minimum does not fit: the linear
/// inverse-matrix fix (exact for exact ranges from four transmitters off one
/// plane), the centroid start on either side, and points a layout's spread
/// away from it on the hinted side, so that a local minimum of one start is
/// not the minimum of all. In the plane z = `height` when it is known.
fn restarts(
    transmitters: &[Transmitter],
    ranges: &[f64],
    side: Side,
    height: Option<f64>,
) -> impl Iterator<Item = Point3<f64>> {
    let linear = (height.is_none() && transmitters.len() >= 4)
        .then(|| {
            InverseMatrix {
                max_condition_number: f64::MAX,
                max_range: f64::MAX,
            }
            .solve(transmitters, ranges)
            .ok()
        })
        .flatten()
        .map(|fix| fix.position);
    let other = match side {
        Side::Below => Side::Above,
        Side::Above => Side::Below,
    };
    let hinted = centroid_start(transmitters, ranges, side);
    let spread = transmitters
        .iter()
        .map(|t| (t.position - hinted).xy().norm())
        .fold(0.0, f64::max)
        .max(1.0);
    let offsets = [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)]
        .map(|(dx, dy)| hinted + Vector3::new(dx * spread, dy * spread, 0.0));
    linear
        .into_iter()
        .chain([hinted, centroid_start(transmitters, ranges, other)])
        .chain(offsets)
        .map(move |mut p| {
            if let Some(h) = height {
                p.z = h;
            }
            p
        })
}

/// Planar starting point: with z known, each sphere is a circle in the
/// plane z = h of radius² `d² − (h − c)²`; differences against the last
/// transmitter are linear in (x, y), solved by 2×2 normal equations.
/// `None` when those equations are singular to working precision (fewer
/// than three distinct transmitters, or all on one line).
fn planar_start(transmitters: &[Transmitter], ranges: &[f64], h: f64) -> Option<Point3<f64>> {
    let n = transmitters.len();
    let (reference, d_ref) = (transmitters[n - 1].position, ranges[n - 1]);
    let radius_sq = |t: &Point3<f64>, d: f64| d * d - (h - t.z) * (h - t.z);
    let r_ref = radius_sq(&reference, d_ref);
    let (mut a, mut b) = (nalgebra::Matrix2::zeros(), nalgebra::Vector2::zeros());
    for (t, &d) in transmitters[..n - 1].iter().zip(ranges) {
        // With p = (x, y) − ref: 2 (t − ref)·p = |t − ref|² − r_t + r_ref.
        let row = nalgebra::Vector2::new(t.position.x - reference.x, t.position.y - reference.y);
        let rhs = 0.5 * (row.norm_squared() - radius_sq(&t.position, d) + r_ref);
        a += row * row.transpose();
        b += row * rhs;
    }
    let trace = a.trace();
    let det = a.determinant();
    if det.is_nan() || det <= 1e-12 * trace * trace {
        return None;
    }
    let p = a.try_inverse()? * b;
    let start = Point3::new(reference.x + p.x, reference.y + p.y, h);
    start.coords.iter().all(|v| v.is_finite()).then_some(start)
}

/// A damped step from a linearisation with damping λ: `None` when singular.
type Step = fn(&Linearisation, f64) -> Option<Vector3<f64>>;

/// The damped step `−(JᵀJ + λ·diag JᵀJ)⁻¹ Jᵀr` in all three coordinates.
fn full_step(lin: &Linearisation, damping: f64) -> Option<Vector3<f64>> {
    let mut damped = lin.gram;
    for k in 0..3 {
        damped[(k, k)] *= 1.0 + damping;
    }
    invert_gram(&damped)
        .ok()
        .map(|inverse| -(inverse * lin.gradient))
}

/// The damped step in x and y only (z known), by the 2×2 closed form.
fn planar_step(lin: &Linearisation, damping: f64) -> Option<Vector3<f64>> {
    let g = &lin.gram;
    let (a, b, d) = (
        g[(0, 0)] * (1.0 + damping),
        g[(0, 1)],
        g[(1, 1)] * (1.0 + damping),
    );
    let det = a * d - b * b;
    if det.is_nan() || det <= 1e-12 * (a + d) * (a + d) {
        return None;
    }
    let (gx, gy) = (lin.gradient.x, lin.gradient.y);
    Some(Vector3::new(
        -(d * gx - b * gy) / det,
        -(a * gy - b * gx) / det,
        0.0,
    ))
}

/// σ²·(JᵀJ)⁻¹ restricted to x and y, embedded with zero z rows and columns.
fn planar_covariance(lin: &Linearisation, range_sigma: f64) -> Result<Matrix3<f64>> {
    let g = &lin.gram;
    let det = g[(0, 0)] * g[(1, 1)] - g[(0, 1)] * g[(0, 1)];
    let trace = g[(0, 0)] + g[(1, 1)];
    if det.is_nan() || det <= 1e-12 * trace * trace {
        return Err(Error::DegenerateLayout {
            degeneracy: Degeneracy::SingularGeometry,
            condition_number: f64::INFINITY,
        });
    }
    let scale = range_sigma * range_sigma / det;
    let mut covariance = Matrix3::zeros();
    covariance[(0, 0)] = g[(1, 1)] * scale;
    covariance[(1, 1)] = g[(0, 0)] * scale;
    covariance[(0, 1)] = -g[(0, 1)] * scale;
    covariance[(1, 0)] = -g[(0, 1)] * scale;
    Ok(covariance)
}

impl LeastSquares {
    /// Levenberg–Marquardt from `start` with the damped step `step` (`None`
    /// when singular). Returns the minimum, its linearisation and the
    /// iteration count.
    fn minimise(
        &self,
        transmitters: &[Transmitter],
        ranges: &[f64],
        start: Point3<f64>,
        step: Step,
    ) -> Result<(Point3<f64>, Linearisation, usize)> {
        let mut position = start;
        let mut current = linearise(transmitters, ranges, &position);
        // Damping relative to the diagonal of JᵀJ.
        let mut damping = 1e-6;
        let mut last_step = f64::INFINITY;
        for iteration in 1..=self.max_iterations {
            let mut accepted = false;
            // A rejected step raises the damping; ten rejections in a row
            // means the cost cannot decrease any more from here.
            for _ in 0..10 {
                let Some(delta) = step(&current, damping) else {
                    damping *= 10.0;
                    continue;
                };
                let candidate = position + delta;
                let next = linearise(transmitters, ranges, &candidate);
                if next.cost <= current.cost {
                    last_step = delta.norm();
                    position = candidate;
                    current = next;
                    damping = (damping * 0.1).max(1e-12);
                    accepted = true;
                    break;
                }
                damping *= 10.0;
            }
            if !accepted || last_step < self.tolerance {
                // No downhill step left: a minimum to working precision.
                return Ok((position, current, iteration));
            }
        }
        Err(Error::NoConvergence {
            iterations: self.max_iterations,
            last_step,
        })
    }
}

impl LeastSquares {
    /// The minimum from `start`, or when it does not fit its ranges, the
    /// best-fitting minimum from the [`restarts`]; an error when none fits.
    fn fitting_minimum(
        &self,
        transmitters: &[Transmitter],
        ranges: &[f64],
        start: Point3<f64>,
        step: Step,
    ) -> Result<(Point3<f64>, Linearisation, usize)> {
        let rms = |lin: &Linearisation| (lin.cost / ranges.len() as f64).sqrt();
        let limit = residual_limit(self.residual_gate, self.range_sigma, ranges);
        let mut best = self.minimise(transmitters, ranges, start, step)?;
        if rms(&best.1) <= limit {
            return Ok(best);
        }
        for start in restarts(transmitters, ranges, self.side, self.known_height) {
            if let Ok(candidate) = self.minimise(transmitters, ranges, start, step)
                && candidate.1.cost < best.1.cost
            {
                best = candidate;
                if rms(&best.1) <= limit {
                    return Ok(best);
                }
            }
        }
        Err(Error::RangesDoNotFit {
            residual_rms: rms(&best.1),
            limit,
        })
    }
}

impl PositionSolver for LeastSquares {
    fn solve(&self, transmitters: &[Transmitter], ranges: &[f64]) -> Result<Fix> {
        self.validate()?;
        check_inputs(transmitters, ranges, 3, self.max_range)?;
        if let Some(h) = self.known_height {
            let start = planar_start(transmitters, ranges, h).unwrap_or_else(|| {
                let mut p = self.start(transmitters, ranges);
                p.z = h;
                p
            });
            let (position, lin, iterations) =
                self.fitting_minimum(transmitters, ranges, start, planar_step)?;
            let covariance = planar_covariance(&lin, self.range_sigma)?;
            let mut fix = finish_fix(
                transmitters,
                ranges,
                position,
                Some(lin),
                None,
                FixDetails::LeastSquares { iterations },
            )?;
            fix.covariance = Some(covariance);
            return Ok(fix);
        }
        let start = self.start(transmitters, ranges);
        let (position, lin, iterations) =
            self.fitting_minimum(transmitters, ranges, start, full_step)?;
        finish_fix(
            transmitters,
            ranges,
            position,
            Some(lin),
            Some(self.range_sigma),
            FixDetails::LeastSquares { iterations },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::Degeneracy;
    use crate::geometry::{paper_layout_flat, paper_layout_sloped};
    use approx::assert_relative_eq;

    fn ranges_to(layout: &[Transmitter], p: &Point3<f64>) -> Vec<f64> {
        layout.iter().map(|t| (t.position - p).norm()).collect()
    }

    #[test]
    fn round_trips_in_both_layouts() {
        for layout in [paper_layout_sloped(), paper_layout_flat()] {
            let truth = Point3::new(1.2, 0.9, 0.3);
            let fix = LeastSquares::default()
                .solve(&layout, &ranges_to(&layout, &truth))
                .unwrap();
            assert_relative_eq!(fix.position, truth, epsilon = 1e-9);
            assert!(fix.residual_rms < 1e-9);
        }
    }

    #[test]
    fn covariance_equals_cramer_rao_at_the_fix() {
        let layout = paper_layout_sloped();
        let truth = Point3::new(2.5, 2.5, 0.0);
        let fix = LeastSquares::default()
            .solve(&layout, &ranges_to(&layout, &truth))
            .unwrap();
        let bound = crate::solver::cramer_rao_covariance(&layout, &truth, 0.006).unwrap();
        assert_relative_eq!(fix.covariance.unwrap(), bound, epsilon = 1e-12);
        let dop = fix.dop.unwrap();
        assert_relative_eq!(dop.pdop() * 0.006, bound.trace().sqrt(), epsilon = 1e-12);
    }

    #[test]
    fn three_transmitters_use_the_side_hint() {
        let layout = &paper_layout_flat()[..3];
        let truth = Point3::new(3.0, 1.0, 0.5);
        let d = ranges_to(layout, &truth);
        let below = LeastSquares::default().solve(layout, &d).unwrap();
        assert_relative_eq!(below.position, truth, epsilon = 1e-8);
        let above = LeastSquares {
            side: Side::Above,
            ..LeastSquares::default()
        }
        .solve(layout, &d)
        .unwrap();
        assert_relative_eq!(above.position, Point3::new(3.0, 1.0, 5.1), epsilon = 1e-8);
    }

    #[test]
    fn receiver_in_transmitter_plane_has_no_covariance() {
        let layout = paper_layout_flat();
        let truth = Point3::new(2.0, 1.0, 2.8);
        let err = LeastSquares::default()
            .solve(&layout, &ranges_to(&layout, &truth))
            .unwrap_err();
        assert!(matches!(
            err,
            Error::DegenerateLayout {
                degeneracy: Degeneracy::SingularGeometry,
                ..
            }
        ));
    }

    #[test]
    fn known_height_solves_in_the_plane() {
        // Transmitters only 8 cm above the receiver: height is nearly
        // unobservable, but with z known x and y are exact and stable.
        let layout = [
            Transmitter::new(1, 0.0, 0.0, 0.08),
            Transmitter::new(2, 7.0, 0.0, 0.08),
            Transmitter::new(3, 7.0, 6.0, 0.08),
            Transmitter::new(4, 0.0, 6.0, 0.08),
            Transmitter::new(5, 3.5, 0.0, 0.08),
        ];
        let truth = Point3::new(2.3, 4.1, 0.0);
        let planar = LeastSquares {
            known_height: Some(0.0),
            ..LeastSquares::default()
        };
        let exact = planar.solve(&layout, &ranges_to(&layout, &truth)).unwrap();
        assert_relative_eq!(exact.position, truth, epsilon = 1e-9);
        let c = exact.covariance.unwrap();
        assert_eq!((c[(2, 2)], c[(0, 2)]), (0.0, 0.0));
        assert!(c[(0, 0)] > 0.0 && c[(1, 1)] > 0.0);
        // With noise, x and y stay within centimetres and z stays put.
        let mut noisy = ranges_to(&layout, &truth);
        noisy[0] += 0.006;
        noisy[3] -= 0.006;
        let fixed = planar.solve(&layout, &noisy).unwrap();
        assert!((fixed.position - truth).norm() < 0.05);
        assert_eq!(fixed.position.z, 0.0);
        assert!(
            LeastSquares {
                known_height: Some(f64::NAN),
                ..LeastSquares::default()
            }
            .solve(&layout, &noisy)
            .is_err()
        );
    }

    #[test]
    fn bad_settings_are_errors() {
        let layout = paper_layout_flat();
        let d = ranges_to(&layout, &Point3::new(1.0, 1.0, 0.0));
        for solver in [
            LeastSquares {
                range_sigma: 0.0,
                ..LeastSquares::default()
            },
            LeastSquares {
                tolerance: f64::NAN,
                ..LeastSquares::default()
            },
            LeastSquares {
                max_iterations: 0,
                ..LeastSquares::default()
            },
        ] {
            assert!(matches!(
                solver.solve(&layout, &d),
                Err(Error::InvalidSetting { .. })
            ));
        }
    }
}
