//! The inverse-matrix method (docs/maths.md §2, eqs. 4–6), generalised to N ≥ 4.

use crate::settings::Settings;
use nalgebra::{Matrix3, Point3, Vector3};

use super::{
    FixDetails, PositionSolver, check_inputs, check_max_range, condition_from_eigenvalues,
    finish_fix, invert_gram, symmetric_eigenvalues,
};
use crate::error::{Degeneracy, Error, Result};
use crate::geometry::Transmitter;
use crate::solver::Fix;

/// Linear position from sphere differences: rows `A_r = (T_r − T_N)ᵀ`,
/// `B_r = ½(|T_r|² − |T_N|² − d_r² + d_N²)`, `R = argmin |A R − B|²`
/// (docs/maths.md §2). For N = 4 this is the paper's `R = A⁻¹B` (eq. 6).
///
/// Needs four transmitters that are not coplanar; with ceiling transmitters
/// whose heights differ little, its z error is large (the paper's Table 1a).
///
/// ```
/// use usat::{InverseMatrix, PositionSolver};
/// use usat::geometry::paper_layout_sloped;
/// use nalgebra::Point3;
/// let layout = paper_layout_sloped();
/// let truth = Point3::new(1.2, 0.9, 0.3);
/// let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
/// let fix = InverseMatrix::default().solve(&layout, &ranges)?;
/// assert!((fix.position - truth).norm() < 1e-9);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct InverseMatrix {
    /// Largest accepted 2-norm condition number of `A`. Above it the layout
    /// is reported degenerate instead of returning a position dominated by
    /// noise. Default 1e4 (layout S: ≈ 33).
    pub max_condition_number: f64,
    /// Largest accepted range, metres. Default 100 m.
    pub max_range: f64,
}

impl Default for InverseMatrix {
    fn default() -> Self {
        Self {
            max_condition_number: 1e4,
            max_range: 100.0,
        }
    }
}

impl Settings for InverseMatrix {
    #[inline]
    fn validate(&self) -> Result<()> {
        if self.max_condition_number.is_nan() || self.max_condition_number < 1.0 {
            return Err(Error::InvalidSetting {
                name: "max_condition_number",
                value: self.max_condition_number,
            });
        }
        check_max_range(self.max_range)
    }
}

/// Transmitters closer than this are the same position, metres.
const DUPLICATE_DISTANCE: f64 = 1e-6;

impl InverseMatrix {
    /// Condition number of the layout's difference matrix `A`, and the
    /// degeneracy if it exceeds [`max_condition_number`](Self::max_condition_number).
    /// Depends on the transmitters only, so a caller may check a layout once.
    ///
    /// # Errors
    /// [`Error::DegenerateLayout`] for duplicate, collinear or coplanar
    /// transmitters; [`Error::TooFewTransmitters`] for fewer than four.
    pub fn condition_number(&self, transmitters: &[Transmitter]) -> Result<f64> {
        self.validate()?;
        self.layout_condition(transmitters)
    }

    /// [`condition_number`](Self::condition_number) with the settings
    /// already checked.
    fn layout_condition(&self, transmitters: &[Transmitter]) -> Result<f64> {
        let n = transmitters.len();
        if n < 4 {
            return Err(Error::TooFewTransmitters {
                required: 4,
                found: n,
            });
        }
        for (i, a) in transmitters.iter().enumerate() {
            for b in &transmitters[i + 1..] {
                if (a.position - b.position).norm_squared()
                    < DUPLICATE_DISTANCE * DUPLICATE_DISTANCE
                {
                    return Err(Error::DegenerateLayout {
                        degeneracy: Degeneracy::Duplicate,
                        condition_number: f64::INFINITY,
                    });
                }
            }
        }
        let reference = transmitters[n - 1].position;
        let mut gram = Matrix3::zeros();
        for t in &transmitters[..n - 1] {
            let row = t.position - reference;
            gram += row * row.transpose();
        }
        let [largest, middle, smallest] = symmetric_eigenvalues(&gram);
        let condition = condition_from_eigenvalues(largest, smallest);
        if condition > self.max_condition_number {
            // Rank 1 (all on a line) if the middle singular value vanishes too.
            let degeneracy =
                if condition_from_eigenvalues(largest, middle) > self.max_condition_number {
                    Degeneracy::Collinear
                } else {
                    Degeneracy::Coplanar
                };
            return Err(Error::DegenerateLayout {
                degeneracy,
                condition_number: condition,
            });
        }
        Ok(condition)
    }
}

impl PositionSolver for InverseMatrix {
    fn solve(&self, transmitters: &[Transmitter], ranges: &[f64]) -> Result<Fix> {
        self.validate()?;
        check_inputs(transmitters, ranges, 4, self.max_range)?;
        let condition_number = self.layout_condition(transmitters)?;
        let n = transmitters.len();
        // Coordinates relative to T_N keep the normal equations well scaled:
        // with p = R − T_N, row r reads (T_r − T_N)·p = ½(|T_r − T_N|² − d_r² + d_N²).
        let reference = transmitters[n - 1].position;
        let d_ref = ranges[n - 1];
        let mut gram = Matrix3::zeros();
        let mut rhs = Vector3::zeros();
        for (t, &d) in transmitters[..n - 1].iter().zip(ranges) {
            let row = t.position - reference;
            let b = 0.5 * (row.norm_squared() - d * d + d_ref * d_ref);
            gram += row * row.transpose();
            rhs += row * b;
        }
        // The condition check above guarantees the Gram matrix is invertible.
        let inverse = invert_gram(&gram)?;
        let mut offset = inverse * rhs;
        // One step of iterative refinement: the normal equations square the
        // layout's condition number, and with transmitters a few
        // centimetres apart (condition 2500) exact ranges gave a fix 12 µm
        // off; the step against the rows' own residual brings it to 6 pm.
        let mut correction = Vector3::zeros();
        for (t, &d) in transmitters[..n - 1].iter().zip(ranges) {
            let row = t.position - reference;
            let b = 0.5 * (row.norm_squared() - d * d + d_ref * d_ref);
            correction += row * (b - row.dot(&offset));
        }
        offset += inverse * correction;
        finish_fix(
            transmitters,
            ranges,
            Point3::from(reference.coords + offset),
            None,
            None,
            FixDetails::InverseMatrix { condition_number },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{paper_layout_flat, paper_layout_sloped};
    use approx::assert_relative_eq;

    fn ranges_to(layout: &[Transmitter], p: &Point3<f64>) -> Vec<f64> {
        layout.iter().map(|t| (t.position - p).norm()).collect()
    }

    #[test]
    fn spec_test_vector_round_trips() {
        // docs/maths.md §3.6 ranges, solved by §2.
        let d = [2.915475947, 4.482186966, 6.123724357, 4.805205511];
        let fix = InverseMatrix::default()
            .solve(&paper_layout_sloped(), &d)
            .unwrap();
        assert_relative_eq!(fix.position, Point3::new(1.2, 0.9, 0.3), epsilon = 1e-8);
    }

    #[test]
    fn matches_paper_eq6_for_four_transmitters() {
        // Eq. 6 uses consecutive differences; §2 says the T_N form has the same solution.
        let layout = paper_layout_sloped();
        let truth = Point3::new(3.1, 1.7, 0.2);
        let mut d = ranges_to(&layout, &truth);
        d[0] += 0.01;
        d[2] -= 0.007;
        let t: Vec<Vector3<f64>> = layout.iter().map(|t| t.position.coords).collect();
        let a = Matrix3::from_rows(&[
            (t[0] - t[1]).transpose(),
            (t[1] - t[2]).transpose(),
            (t[2] - t[3]).transpose(),
        ]);
        let b = Vector3::from_fn(|i, _| {
            0.5 * (t[i].norm_squared()
                - t[i + 1].norm_squared()
                - (d[i] * d[i] - d[i + 1] * d[i + 1]))
        });
        let eq6 = a.try_inverse().unwrap() * b;
        let fix = InverseMatrix::default().solve(&layout, &d).unwrap();
        assert_relative_eq!(fix.position.coords, eq6, epsilon = 1e-10);
        // det A = 15 m³ for layout S (docs/maths.md §7.2).
        assert_relative_eq!(a.determinant().abs(), 15.0, epsilon = 1e-9);
    }

    #[test]
    fn flat_layout_is_coplanar() {
        let layout = paper_layout_flat();
        let d = ranges_to(&layout, &Point3::new(1.0, 1.0, 0.0));
        match InverseMatrix::default().solve(&layout, &d) {
            Err(Error::DegenerateLayout {
                degeneracy: Degeneracy::Coplanar,
                condition_number,
            }) => assert!(condition_number > 1e4),
            other => panic!("expected coplanar, got {other:?}"),
        }
    }

    #[test]
    fn tilted_coplanar_rectangle_is_coplanar() {
        // c1 + c3 = c2 + c4: different heights, still one plane (erratum E3).
        let layout = [
            Transmitter::new(1, 0.0, 0.0, 2.5),
            Transmitter::new(2, 5.0, 0.0, 2.7),
            Transmitter::new(3, 5.0, 5.0, 2.9),
            Transmitter::new(4, 0.0, 5.0, 2.7),
        ];
        let d = ranges_to(&layout, &Point3::new(1.0, 1.0, 0.0));
        assert!(matches!(
            InverseMatrix::default().solve(&layout, &d),
            Err(Error::DegenerateLayout {
                degeneracy: Degeneracy::Coplanar,
                ..
            })
        ));
    }

    #[test]
    fn collinear_and_duplicate_layouts_are_reported() {
        let line: Vec<Transmitter> = (0..5)
            .map(|i| Transmitter::new(i, f64::from(i), 0.5 * f64::from(i), 2.8))
            .collect();
        let d = ranges_to(&line, &Point3::new(1.0, 3.0, 0.0));
        assert!(matches!(
            InverseMatrix::default().solve(&line, &d),
            Err(Error::DegenerateLayout {
                degeneracy: Degeneracy::Collinear,
                ..
            })
        ));
        let mut dup = paper_layout_sloped().to_vec();
        dup[3].position = dup[0].position;
        let d = ranges_to(&dup, &Point3::new(1.0, 3.0, 0.0));
        assert!(matches!(
            InverseMatrix::default().solve(&dup, &d),
            Err(Error::DegenerateLayout {
                degeneracy: Degeneracy::Duplicate,
                ..
            })
        ));
    }

    #[test]
    fn eight_transmitters_round_trip() {
        let mut layout = paper_layout_sloped().to_vec();
        layout.extend([
            Transmitter::new(5, 2.5, 0.0, 2.9),
            Transmitter::new(6, 5.0, 2.5, 2.6),
            Transmitter::new(7, 2.5, 5.0, 2.7),
            Transmitter::new(8, 0.0, 2.5, 3.0),
        ]);
        let truth = Point3::new(4.0, 0.5, 0.8);
        let fix = InverseMatrix::default()
            .solve(&layout, &ranges_to(&layout, &truth))
            .unwrap();
        assert_relative_eq!(fix.position, truth, epsilon = 1e-9);
    }
}
