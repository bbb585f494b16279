//! Position from ranges: one trait, three solvers (docs/maths.md §2–3).
//!
//! | solver | transmitters | works when all share one height | output extras |
//! |---|---|---|---|
//! | [`InverseMatrix`] | N ≥ 4, not coplanar | no (reports [`Degeneracy::Coplanar`]) | condition number |
//! | [`Geometric`] | N ≥ 3 | yes | triples used, their spread, clamp flag |
//! | [`LeastSquares`] | N ≥ 3 | yes | covariance, iterations |
//!
//! Every [`Fix`] carries the RMS range residual and the dilution of
//! precision of the geometry at the fix, so a caller can judge it. None of the
//! solvers allocates on the heap.
//!
//! [`Degeneracy::Coplanar`]: crate::error::Degeneracy::Coplanar

mod geometric;
mod inverse_matrix;
mod least_squares;
mod registry;

pub use geometric::Geometric;
pub use inverse_matrix::InverseMatrix;
pub use least_squares::LeastSquares;
pub use registry::{SOLVER_NAMES, SolverVisitor, all_solvers, each_solver};

use nalgebra::{Matrix3, Point3, Vector3};

use crate::error::{Degeneracy, Error, Result};
use crate::geometry::Transmitter;
use crate::ranging::check_range;

/// Turns transmitter positions and the ranges measured from them into a
/// position fix.
///
/// `ranges[i]` is the range in metres from `transmitters[i]` to the receiver.
/// Implementations validate their input and return an [`Error`] rather than
/// panic or produce a non-finite position.
pub trait PositionSolver {
    /// Computes the receiver position.
    ///
    /// # Errors
    /// Mismatched lengths, too few transmitters, invalid ranges, non-finite
    /// coordinates, degenerate layouts and non-convergence, each as its
    /// [`Error`] variant.
    fn solve(&self, transmitters: &[Transmitter], ranges: &[f64]) -> Result<Fix>;
}

/// Which side of the transmitters' plane the receiver is on. Ranges alone
/// cannot tell a point from its mirror image across that plane (docs/maths.md
/// §3.3), so solvers that can see both take this as a hint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Side {
    /// Below the transmitters (ceiling-mounted transmitters, the usual case).
    #[default]
    Below,
    /// Above the transmitters (floor-mounted transmitters).
    Above,
}

/// A position fix and the figures needed to judge it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Fix {
    /// Receiver position in the world frame, metres.
    pub position: Point3<f64>,
    /// RMS of the range residuals `|position − T_i| − d_i`, metres.
    pub residual_rms: f64,
    /// Dilution of precision of the transmitter geometry seen from
    /// `position`; `None` when the lines of sight do not span 3-D.
    pub dop: Option<Dop>,
    /// Position covariance `σ_d²(JᵀJ)⁻¹`, m², for solvers that estimate it
    /// (the least-squares solver, from its configured range noise).
    pub covariance: Option<Matrix3<f64>>,
    /// Solver-specific diagnostics.
    pub details: FixDetails,
}

/// Solver-specific diagnostics of a [`Fix`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum FixDetails {
    /// From [`InverseMatrix`].
    InverseMatrix {
        /// 2-norm condition number of the difference matrix `A`.
        condition_number: f64,
    },
    /// From [`Geometric`].
    Geometric {
        /// Number of transmitter triples that gave a valid fix.
        triples_used: usize,
        /// RMS distance of the per-triple fixes from their mean, metres.
        spread: f64,
        /// Whether any triple's slightly negative discriminant was clamped to
        /// zero (docs/maths.md §3.4).
        clamped: bool,
    },
    /// From [`LeastSquares`].
    LeastSquares {
        /// Gauss–Newton / Levenberg–Marquardt iterations performed.
        iterations: usize,
    },
}

/// Dilution of precision: how range noise maps into position noise at a
/// point, `Q = (GᵀG)⁻¹` with `G` the unit lines of sight (docs/maths.md §2,
/// refinement). Position standard deviation ≈ DOP × range standard deviation.
///
/// Ranges here are synchronised by RF, so there is no clock unknown and the
/// geometric DOP equals the position DOP.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Dop {
    /// `sqrt(Q_xx)`.
    pub x: f64,
    /// `sqrt(Q_yy)`.
    pub y: f64,
    /// `sqrt(Q_zz)` (vertical DOP).
    pub z: f64,
}

impl Dop {
    /// Computes the DOP of `transmitters` seen from `position`.
    ///
    /// # Errors
    /// [`Error::DegenerateLayout`] with [`Degeneracy::SingularGeometry`] when
    /// the lines of sight do not span 3-D (fewer than three distinct
    /// directions, or the point lies in the transmitters' plane).
    pub fn at(transmitters: &[Transmitter], position: &Point3<f64>) -> Result<Self> {
        let q = dop_matrix(transmitters, position)?;
        Ok(Self {
            x: q[(0, 0)].sqrt(),
            y: q[(1, 1)].sqrt(),
            z: q[(2, 2)].sqrt(),
        })
    }

    /// Position DOP `sqrt(tr Q)`.
    #[must_use]
    pub fn pdop(&self) -> f64 {
        (self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }

    /// Geometric DOP; equal to [`pdop`](Self::pdop) since there is no clock
    /// unknown.
    #[must_use]
    pub fn gdop(&self) -> f64 {
        self.pdop()
    }

    /// Horizontal DOP `sqrt(Q_xx + Q_yy)`.
    #[must_use]
    pub fn hdop(&self) -> f64 {
        (self.x * self.x + self.y * self.y).sqrt()
    }

    /// Vertical DOP `sqrt(Q_zz)`.
    #[must_use]
    pub fn vdop(&self) -> f64 {
        self.z
    }
}

/// The Cramér–Rao bound on the position covariance, m², for independent
/// Gaussian range noise of standard deviation `range_sigma` metres:
/// `σ_d² (GᵀG)⁻¹`. No unbiased solver can do better on average.
///
/// # Errors
/// As [`Dop::at`]; [`Error::InvalidSetting`] for a non-finite or
/// non-positive `range_sigma`.
///
/// ```
/// use usat::geometry::paper_layout_sloped;
/// use usat::solver::cramer_rao_covariance;
/// use nalgebra::Point3;
/// let bound = cramer_rao_covariance(&paper_layout_sloped(), &Point3::new(2.5, 2.5, 0.0), 0.006)?;
/// assert!(bound.trace().sqrt() < 0.02); // under 2 cm 3-D at 6 mm range noise
/// # Ok::<(), usat::Error>(())
/// ```
pub fn cramer_rao_covariance(
    transmitters: &[Transmitter],
    position: &Point3<f64>,
    range_sigma: f64,
) -> Result<Matrix3<f64>> {
    check_sigma(range_sigma)?;
    Ok(dop_matrix(transmitters, position)? * (range_sigma * range_sigma))
}

/// A range noise in (0, [`MAX_LENGTH`](crate::settings::MAX_LENGTH)]
/// metres, so that its square (the covariance's scale) stays finite.
pub(crate) fn check_sigma(range_sigma: f64) -> Result<()> {
    crate::settings::length("range_sigma", range_sigma)
}

/// The default of the solvers' `residual_gate`: a fix's residual RMS may be
/// at most ten range σs (Gaussian noise leaves less than one).
pub(crate) const RESIDUAL_GATE: f64 = 10.0;

/// [`RESIDUAL_GATE`], for serde's `default` of a field.
#[cfg(feature = "serde")]
pub(crate) fn default_residual_gate() -> f64 {
    RESIDUAL_GATE
}

/// `Ok` for a positive residual gate (infinity turns the check off).
pub(crate) fn check_residual_gate(gate: f64) -> Result<()> {
    if gate.is_nan() || gate <= 0.0 {
        Err(Error::InvalidSetting {
            name: "residual_gate",
            value: gate,
        })
    } else {
        Ok(())
    }
}

/// The largest residual RMS a solver's fix may have, metres: `gate` range
/// σs, σ floored at the rounding of the longest range (1e-12 of it), so
/// that exact ranges with a σ far below rounding still fit.
pub(crate) fn residual_limit(gate: f64, range_sigma: f64, ranges: &[f64]) -> f64 {
    let longest = ranges.iter().copied().fold(0.0, f64::max);
    gate * range_sigma.max(1e-12 * longest)
}

/// `(GᵀG)⁻¹` for the unit lines of sight from the transmitters to `position`.
fn dop_matrix(transmitters: &[Transmitter], position: &Point3<f64>) -> Result<Matrix3<f64>> {
    let mut gram = Matrix3::zeros();
    for t in transmitters {
        let (u, distance) = line_of_sight(position, &t.position);
        if distance > 0.0 {
            gram += u * u.transpose();
        }
    }
    invert_gram(&gram)
}

/// Inverts a symmetric positive semi-definite 3×3 Gram matrix, or reports it
/// singular. Uses the adjugate (one division, no square roots); the test
/// `det > 1e-12·tr³` bounds the smallest eigenvalue below by about
/// `1e-12·tr`, so near-singular geometry is an error rather than an enormous
/// but finite "covariance".
pub(crate) fn invert_gram(gram: &Matrix3<f64>) -> Result<Matrix3<f64>> {
    let m = gram;
    let c00 = m[(1, 1)] * m[(2, 2)] - m[(1, 2)] * m[(1, 2)];
    let c01 = m[(0, 2)] * m[(1, 2)] - m[(0, 1)] * m[(2, 2)];
    let c02 = m[(0, 1)] * m[(1, 2)] - m[(0, 2)] * m[(1, 1)];
    let det = m[(0, 0)] * c00 + m[(0, 1)] * c01 + m[(0, 2)] * c02;
    let trace = m.trace();
    if !(trace.is_finite() && det > 1e-12 * trace * trace * trace) {
        return Err(Error::DegenerateLayout {
            degeneracy: Degeneracy::SingularGeometry,
            condition_number: f64::INFINITY,
        });
    }
    let c11 = m[(0, 0)] * m[(2, 2)] - m[(0, 2)] * m[(0, 2)];
    let c12 = m[(0, 1)] * m[(0, 2)] - m[(0, 0)] * m[(1, 2)];
    let c22 = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(0, 1)];
    let inv_det = 1.0 / det;
    Ok(Matrix3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22) * inv_det)
}

/// 2-norm condition number of a matrix `A` from the eigenvalues of `AᵀA`.
pub(crate) fn condition_from_eigenvalues(largest: f64, smallest: f64) -> f64 {
    if smallest > 0.0 {
        (largest / smallest).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Eigenvalues of a symmetric 3×3 matrix, largest first, in closed form
/// (trigonometric solution of the characteristic cubic). Fixed cost and no
/// iteration, which keeps the per-fix condition check cheap.
pub(crate) fn symmetric_eigenvalues(m: &Matrix3<f64>) -> [f64; 3] {
    let off = m[(0, 1)].powi(2) + m[(0, 2)].powi(2) + m[(1, 2)].powi(2);
    let mut values = if off == 0.0 {
        [m[(0, 0)], m[(1, 1)], m[(2, 2)]]
    } else {
        let q = m.trace() / 3.0;
        let p2 =
            (m[(0, 0)] - q).powi(2) + (m[(1, 1)] - q).powi(2) + (m[(2, 2)] - q).powi(2) + 2.0 * off;
        let p = (p2 / 6.0).sqrt();
        let b = (m - Matrix3::identity() * q) / p;
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let first = q + 2.0 * p * phi.cos();
        let third = q + 2.0 * p * (phi + 2.0 * core::f64::consts::FRAC_PI_3).cos();
        [first, 3.0 * q - first - third, third]
    };
    values.sort_unstable_by(|a, b| b.total_cmp(a));
    values
}

/// Common input checks: equal lengths, enough transmitters, finite
/// coordinates, valid ranges within `max_range`.
pub(crate) fn check_inputs(
    transmitters: &[Transmitter],
    ranges: &[f64],
    required: usize,
    max_range: f64,
) -> Result<()> {
    if transmitters.len() != ranges.len() {
        return Err(Error::LengthMismatch {
            expected: transmitters.len(),
            found: ranges.len(),
        });
    }
    if transmitters.len() < required {
        return Err(Error::TooFewTransmitters {
            required,
            found: transmitters.len(),
        });
    }
    for (index, (t, &d)) in transmitters.iter().zip(ranges).enumerate() {
        if !t.position.coords.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFiniteCoordinate { index });
        }
        check_range(index, d)?;
        if d > max_range {
            return Err(Error::RangeTooLong {
                index,
                value: d,
                max: max_range,
            });
        }
    }
    Ok(())
}

pub(crate) fn check_max_range(max_range: f64) -> Result<()> {
    if max_range > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidSetting {
            name: "max_range",
            value: max_range,
        })
    }
}

/// Range residuals and normal equations at one point, from one pass over
/// the transmitters (one square root each).
pub(crate) struct Linearisation {
    /// `Σ (|p − T_i| − d_i)²`, m².
    pub cost: f64,
    /// `GᵀG` for the unit lines of sight.
    pub gram: Matrix3<f64>,
    /// `Gᵀr`, the half-gradient of the cost.
    pub gradient: Vector3<f64>,
}

pub(crate) fn linearise(
    transmitters: &[Transmitter],
    ranges: &[f64],
    p: &Point3<f64>,
) -> Linearisation {
    let mut out = Linearisation {
        cost: 0.0,
        gram: Matrix3::zeros(),
        gradient: Vector3::zeros(),
    };
    for (t, &d) in transmitters.iter().zip(ranges) {
        let (u, distance) = line_of_sight(p, &t.position);
        let r = distance - d;
        out.cost += r * r;
        if distance > 0.0 {
            out.gram += u * u.transpose();
            out.gradient += u * r;
        }
    }
    out
}

/// Builds a fix for `position`, or an error if it is not finite. `at` is the
/// linearisation at `position` when the caller already has it.
pub(crate) fn finish_fix(
    transmitters: &[Transmitter],
    ranges: &[f64],
    position: Point3<f64>,
    at: Option<Linearisation>,
    range_sigma_for_covariance: Option<f64>,
    details: FixDetails,
) -> Result<Fix> {
    if !position.coords.iter().all(|v| v.is_finite()) {
        return Err(Error::NonFiniteSolution);
    }
    let lin = at.unwrap_or_else(|| linearise(transmitters, ranges, &position));
    let inverse = invert_gram(&lin.gram);
    let covariance = match range_sigma_for_covariance {
        Some(sigma) => Some(inverse.clone()? * (sigma * sigma)),
        None => None,
    };
    let residual_rms = (lin.cost / ranges.len() as f64).sqrt();
    // Coordinates near the overflow limit square to infinity: an `Ok` fix
    // must fit its ranges by a finite residual.
    if !residual_rms.is_finite() {
        return Err(Error::NonFiniteSolution);
    }
    Ok(Fix {
        position,
        residual_rms,
        dop: inverse.ok().map(|q| Dop {
            x: q[(0, 0)].sqrt(),
            y: q[(1, 1)].sqrt(),
            z: q[(2, 2)].sqrt(),
        }),
        covariance,
        details,
    })
}

/// Unit vector `(position − t)/|position − t|` and the distance.
pub(crate) fn line_of_sight(position: &Point3<f64>, t: &Point3<f64>) -> (Vector3<f64>, f64) {
    let line = position - t;
    let distance = line.norm();
    (line / distance, distance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn closed_form_eigenvalues_match_nalgebra() {
        let m = Matrix3::new(4.0, 1.0, -2.0, 1.0, 3.0, 0.5, -2.0, 0.5, 6.0);
        let mut expected: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
        expected.sort_by(|a, b| b.total_cmp(a));
        let ours = symmetric_eigenvalues(&m);
        for (a, b) in ours.iter().zip(&expected) {
            assert_relative_eq!(a, b, epsilon = 1e-12);
        }
    }

    #[test]
    fn dop_is_singular_in_the_transmitter_plane() {
        let layout = crate::geometry::paper_layout_flat();
        let err = Dop::at(&layout, &Point3::new(2.0, 2.0, 2.8)).unwrap_err();
        assert!(matches!(
            err,
            Error::DegenerateLayout {
                degeneracy: Degeneracy::SingularGeometry,
                ..
            }
        ));
    }
}
