//! The geometric (plane-intersection) method (docs/maths.md §3, eqs. 7–10).

use crate::settings::Settings;
use nalgebra::{Point3, Vector3};

use super::{
    FixDetails, PositionSolver, RESIDUAL_GATE, Side, check_inputs, check_max_range,
    check_residual_gate, check_sigma, finish_fix, residual_limit,
};
use crate::error::{Degeneracy, Error, Result};
use crate::geometry::Transmitter;
use crate::solver::Fix;

/// Position from the intersection of range spheres, triple by triple.
///
/// For each cyclic triple (i, j, k) the planes Π_ij and Π_jk meet in a line
/// (eqs. 7–8, Cramer form), which meets sphere j in two points mirrored across
/// the triple's plane (eq. 9). The root on the [`side`](Self::side) of that
/// plane is kept (the paper's "z negative"), unless a transmitter outside
/// the triple clearly prefers the mirror root (docs/maths.md §3.3). The fix is the
/// mean over valid triples (eq. 10, corrected parentheses).
///
/// Unlike [`InverseMatrix`](crate::InverseMatrix), it works when all
/// transmitters share one height.
///
/// ```
/// use usat::{Geometric, PositionSolver};
/// use usat::geometry::paper_layout_flat;
/// use nalgebra::Point3;
/// let layout = paper_layout_flat();
/// let truth = Point3::new(1.2, 0.9, 0.3);
/// let ranges: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
/// let fix = Geometric::default().solve(&layout, &ranges)?;
/// assert!((fix.position - truth).norm() < 1e-9);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Geometric {
    /// Standard deviation of the range noise, metres; sets the clamp
    /// tolerance `s_tol = 6·d_j·σ_d` and the mirror-check threshold `6σ_d`.
    /// Default 0.006 m (the paper's 6 mm).
    pub range_sigma: f64,
    /// Relative tolerance `ε_Δ` of the plane-pair determinant test
    /// `|Δ| < ε_Δ·ℓ_ij·ℓ_jk` (docs/maths.md §3.4, with ℓ the 3-D distances
    /// between the transmitters). Default 1e-3.
    pub delta_tolerance: f64,
    /// Which side of each triple's plane the receiver is on. Default below.
    pub side: Side,
    /// Largest accepted range, metres. Default 100 m.
    pub max_range: f64,
    /// Largest accepted residual RMS of the fix, in multiples of
    /// `range_sigma` (floored at the ranges' rounding): triples that
    /// disagree beyond it (ranges that contradict each other, or a layout
    /// whose triples are ill-conditioned) give
    /// [`Error::RangesDoNotFit`]. `f64::INFINITY` accepts any mean.
    /// Default 10.
    #[cfg_attr(feature = "serde", serde(default = "super::default_residual_gate"))]
    pub residual_gate: f64,
}

impl Default for Geometric {
    fn default() -> Self {
        Self {
            range_sigma: 0.006,
            delta_tolerance: 1e-3,
            side: Side::Below,
            max_range: 100.0,
            residual_gate: RESIDUAL_GATE,
        }
    }
}

impl Settings for Geometric {
    #[inline]
    fn validate(&self) -> Result<()> {
        check_sigma(self.range_sigma)?;
        check_max_range(self.max_range)?;
        check_residual_gate(self.residual_gate)?;
        if !(self.delta_tolerance >= 0.0 && self.delta_tolerance < 1.0) {
            return Err(Error::InvalidSetting {
                name: "delta_tolerance",
                value: self.delta_tolerance,
            });
        }
        Ok(())
    }
}

/// The line-and-quadratic coefficients of one triple (docs/maths.md §3.2–3.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TripleCoefficients {
    pub c: f64,
    pub d: f64,
    pub e: f64,
    pub f: f64,
    pub h: f64,
    pub i: f64,
    pub j: f64,
}

impl TripleCoefficients {
    /// Point on the line `x = C − D z`, `y = E − F z` at height `z`.
    fn point_at(&self, z: f64) -> Point3<f64> {
        Point3::new(self.c - self.d * z, self.e - self.f * z, z)
    }

    #[cfg(test)]
    /// `s = (I² − 4HJ)/(4H)`: squared distance from the triple's plane.
    fn discriminant(&self) -> f64 {
        (self.i * self.i - 4.0 * self.h * self.j) / (4.0 * self.h)
    }
}

/// Roots of one triple: `lower` and `upper` along the line (the two mirror
/// images across the triple's plane).
struct TripleRoots {
    lower: Point3<f64>,
    upper: Point3<f64>,
    clamped: bool,
}

impl Geometric {
    /// Coefficients C, D, E, F, H, I, J for the triple (i, j, k); `None` when
    /// the plane pair is degenerate (`|Δ| < ε_Δ·ℓ_ij·ℓ_jk`).
    pub(crate) fn coefficients(
        &self,
        t: [&Point3<f64>; 3],
        d: [f64; 3],
    ) -> Option<TripleCoefficients> {
        let [ti, tj, tk] = t;
        let [di, dj, dk] = d;
        let (a_ij, b_ij, c_ij) = (ti.x - tj.x, ti.y - tj.y, ti.z - tj.z);
        let (a_jk, b_jk, c_jk) = (tj.x - tk.x, tj.y - tk.y, tj.z - tk.z);
        // e_ij includes the factor ½, like B_i of eq. 5 (erratum E5).
        let e_ij =
            0.5 * (ti.coords.norm_squared() - tj.coords.norm_squared() - (di * di - dj * dj));
        let e_jk =
            0.5 * (tj.coords.norm_squared() - tk.coords.norm_squared() - (dj * dj - dk * dk));
        let delta = a_ij * b_jk - a_jk * b_ij;
        // |Δ| ≥ ε_Δ·ℓ_ij·ℓ_jk, compared in squares to spare a square root,
        // with the full 3-D lengths: two transmitters nearly stacked have a
        // tiny horizontal separation, and a plane pair relative to that
        // would pass while the Cramer form (x, y in terms of z) cannot
        // represent their nearly horizontal bisecting plane.
        let scale_sq =
            (a_ij * a_ij + b_ij * b_ij + c_ij * c_ij) * (a_jk * a_jk + b_jk * b_jk + c_jk * c_jk);
        let tolerance = self.delta_tolerance * self.delta_tolerance * scale_sq;
        // NaN coordinates fail here too, since every NaN comparison is false.
        if delta.is_nan() || delta * delta < tolerance || scale_sq == 0.0 {
            return None;
        }
        // Eqs. 7–8 in Cramer form (docs/maths.md §3.2).
        let inv_delta = 1.0 / delta;
        let c = (e_ij * b_jk - e_jk * b_ij) * inv_delta;
        let dd = (c_ij * b_jk - c_jk * b_ij) * inv_delta;
        let e = (a_ij * e_jk - a_jk * e_ij) * inv_delta;
        let f = (a_ij * c_jk - a_jk * c_ij) * inv_delta;
        // Eq. 9 coefficients from sphere j (erratum E4).
        let cx = c - tj.x;
        let ey = e - tj.y;
        Some(TripleCoefficients {
            c,
            d: dd,
            e,
            f,
            h: 1.0 + dd * dd + f * f,
            i: -2.0 * (dd * cx + f * ey + tj.z),
            j: cx * cx + ey * ey + tj.z * tj.z - dj * dj,
        })
    }

    /// The range noise σ_d, but no smaller than the rounding of the
    /// arithmetic on ranges near `range` (1e-12 of it): below that, the
    /// clamp and the mirror check would act on rounding noise (with σ_d
    /// under about 1e-17 m the mirror check picked the wrong root for exact
    /// ranges).
    fn effective_sigma(&self, range: f64) -> f64 {
        self.range_sigma.max(1e-12 * range)
    }

    fn triple_roots(&self, t: [&Point3<f64>; 3], d: [f64; 3]) -> Result<TripleRoots> {
        let k = self.coefficients(t, d).ok_or(Error::DegenerateLayout {
            degeneracy: Degeneracy::VerticalPlane,
            condition_number: f64::INFINITY,
        })?;
        let inv_2h = 0.5 / k.h;
        let quadratic = k.i * k.i - 4.0 * k.h * k.j;
        // s = (I² − 4HJ)/(4H), the squared distance from the triple's plane.
        let s = 0.5 * quadratic * inv_2h;
        // docs/maths.md §3.4: 3σ of the noise of d_j² is 6·d_j·σ_d (σ_d floored
        // at the rounding of the ranges themselves).
        let tolerance = 6.0 * d[1] * self.effective_sigma(d[1]);
        let clamped = s < 0.0;
        if s < -tolerance || !s.is_finite() {
            return Err(Error::ImaginaryIntersection {
                discriminant: s,
                tolerance,
            });
        }
        // A clamped s = 0 puts both roots at the foot of the line on the plane.
        let root = quadratic.max(0.0).sqrt() * inv_2h;
        let mid = -k.i * inv_2h;
        Ok(TripleRoots {
            lower: k.point_at(mid - root),
            upper: k.point_at(mid + root),
            clamped,
        })
    }

    /// Chooses between the mirror roots: the hinted side, unless the outside
    /// transmitter that best separates them says otherwise by more than 6σ_d.
    fn choose_root(
        &self,
        roots: &TripleRoots,
        transmitters: &[Transmitter],
        ranges: &[f64],
        triple: [usize; 3],
    ) -> Point3<f64> {
        let (hinted, mirror) = match self.side {
            Side::Below => (roots.lower, roots.upper),
            Side::Above => (roots.upper, roots.lower),
        };
        if roots.clamped {
            return hinted;
        }
        // Squared ranges spare the square roots: for ranges near d,
        // |a − b| ≈ |a² − b²|/(2d), to first order in the gap.
        let mut best_gap = 0.0;
        let mut prefers_mirror = false;
        for (l, (t, &d)) in transmitters.iter().zip(ranges).enumerate() {
            if triple.contains(&l) {
                continue;
            }
            let to_hinted = (hinted - t.position).norm_squared();
            let to_mirror = (mirror - t.position).norm_squared();
            let gap = (to_hinted - to_mirror).abs() / (2.0 * d);
            if gap > best_gap {
                best_gap = gap;
                let d2 = d * d;
                prefers_mirror = (to_mirror - d2).abs() < (to_hinted - d2).abs();
            }
        }
        let largest = ranges.iter().fold(0.0f64, |m, &d| m.max(d));
        if best_gap > 6.0 * self.effective_sigma(largest) && prefers_mirror {
            mirror
        } else {
            hinted
        }
    }
}

/// The mean of the per-triple fixes and how they scatter.
struct TripleMean {
    position: Point3<f64>,
    used: usize,
    spread: f64,
    clamped: bool,
}

impl Geometric {
    /// The first valid triple's position, without residual or DOP: a
    /// centimetre-level starting point for [`LeastSquares`](crate::LeastSquares).
    pub(crate) fn position(
        &self,
        transmitters: &[Transmitter],
        ranges: &[f64],
    ) -> Result<Point3<f64>> {
        self.mean_of_triples(transmitters, ranges, 1)
            .map(|m| m.position)
    }

    fn mean_of_triples(
        &self,
        transmitters: &[Transmitter],
        ranges: &[f64],
        max_triples: usize,
    ) -> Result<TripleMean> {
        self.validate()?;
        check_inputs(transmitters, ranges, 3, self.max_range)?;
        let n = transmitters.len();
        // Three transmitters form one triangle; its cyclic relabellings add nothing.
        let triples = if n == 3 { 1 } else { n };
        // Welford's running mean and scatter: no buffer of per-triple fixes.
        let mut mean = Vector3::zeros();
        let mut scatter = 0.0;
        let mut used = 0usize;
        let mut clamped = false;
        let mut last_error = None;
        for r in 0..triples {
            let triple = [r, (r + 1) % n, (r + 2) % n];
            let t = triple.map(|q| &transmitters[q].position);
            let d = triple.map(|q| ranges[q]);
            match self.triple_roots(t, d) {
                Ok(roots) => {
                    let p = self
                        .choose_root(&roots, transmitters, ranges, triple)
                        .coords;
                    used += 1;
                    clamped |= roots.clamped;
                    let before = p - mean;
                    mean += before / used as f64;
                    scatter += before.dot(&(p - mean));
                    if used == max_triples {
                        break;
                    }
                }
                Err(e) => last_error = Some(e),
            }
        }
        if used == 0 {
            return Err(last_error.unwrap_or(Error::TooFewTransmitters {
                required: 3,
                found: n,
            }));
        }
        Ok(TripleMean {
            position: Point3::from(mean),
            used,
            spread: (scatter / used as f64).sqrt(),
            clamped,
        })
    }
}

impl PositionSolver for Geometric {
    fn solve(&self, transmitters: &[Transmitter], ranges: &[f64]) -> Result<Fix> {
        let mean = self.mean_of_triples(transmitters, ranges, usize::MAX)?;
        let fix = finish_fix(
            transmitters,
            ranges,
            mean.position,
            None,
            None,
            FixDetails::Geometric {
                triples_used: mean.used,
                spread: mean.spread,
                clamped: mean.clamped,
            },
        )?;
        let limit = residual_limit(self.residual_gate, self.range_sigma, ranges);
        if fix.residual_rms > limit {
            return Err(Error::RangesDoNotFit {
                residual_rms: fix.residual_rms,
                limit,
            });
        }
        Ok(fix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{paper_layout_flat, paper_layout_sloped};
    use approx::assert_relative_eq;

    const SPEC_RANGES: [f64; 4] = [2.915475947, 4.482186966, 6.123724357, 4.805205511];

    #[test]
    fn spec_test_vector_coefficients() {
        // docs/maths.md §3.6, triple 123.
        let layout = paper_layout_sloped();
        let t = [
            &layout[0].position,
            &layout[1].position,
            &layout[2].position,
        ];
        let d = [SPEC_RANGES[0], SPEC_RANGES[1], SPEC_RANGES[2]];
        let geo = Geometric::default();
        let k = geo.coefficients(t, d).unwrap();
        assert_relative_eq!(k.c, 1.182, epsilon = 1e-8);
        assert_relative_eq!(k.d, -0.06, epsilon = 1e-12);
        assert_relative_eq!(k.e, 0.918, epsilon = 1e-8);
        assert_relative_eq!(k.f, 0.06, epsilon = 1e-12);
        assert_relative_eq!(k.h, 1.0072, epsilon = 1e-12);
        assert_relative_eq!(k.i, -5.56832, epsilon = 1e-7);
        assert_relative_eq!(k.j, 1.579848, epsilon = 1e-7);
        assert_relative_eq!(k.i * k.i - 4.0 * k.h * k.j, 24.641296, epsilon = 1e-6);
        assert_relative_eq!(k.discriminant(), 6.1163, epsilon = 1e-4);
        let roots = geo.triple_roots(t, d).unwrap();
        assert_relative_eq!(roots.lower, Point3::new(1.2, 0.9, 0.3), epsilon = 1e-8);
        assert_relative_eq!(
            roots.upper,
            Point3::new(1.495711, 0.604289, 5.228515),
            epsilon = 1e-6
        );
    }

    #[test]
    fn spec_test_vector_full_fix() {
        let fix = Geometric::default()
            .solve(&paper_layout_sloped(), &SPEC_RANGES)
            .unwrap();
        assert_relative_eq!(fix.position, Point3::new(1.2, 0.9, 0.3), epsilon = 1e-8);
        match fix.details {
            FixDetails::Geometric {
                triples_used,
                spread,
                clamped,
            } => {
                assert_eq!(triples_used, 4);
                assert!(spread < 1e-8);
                assert!(!clamped);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn equal_heights_reduce_to_closed_form() {
        // docs/maths.md §3.3: D = F = 0, H = 1, z = c − sqrt(d_j² − (C−a_j)² − (E−b_j)²).
        let layout = paper_layout_flat();
        let truth = Point3::new(3.3, 4.1, 0.0);
        let d: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        let k = Geometric::default()
            .coefficients(
                [
                    &layout[0].position,
                    &layout[1].position,
                    &layout[2].position,
                ],
                [d[0], d[1], d[2]],
            )
            .unwrap();
        assert_eq!((k.d, k.f, k.h), (0.0, 0.0, 1.0));
        let z = 2.8 - (d[1].powi(2) - (k.c - 5.0).powi(2) - k.e.powi(2)).sqrt();
        assert_relative_eq!(z, 0.0, epsilon = 1e-10);
    }

    #[test]
    fn near_plane_noise_is_clamped_far_noise_is_imaginary() {
        let layout = paper_layout_flat();
        // Receiver 1 mm below the ceiling plane: noise easily makes s < 0.
        let truth = Point3::new(2.0, 2.0, 2.799);
        let mut d: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        // Ranges 2 mm short: the spheres miss each other by a little.
        for v in &mut d {
            *v -= 0.002;
        }
        let fix = Geometric::default().solve(&layout, &d).unwrap();
        assert!(matches!(
            fix.details,
            FixDetails::Geometric { clamped: true, .. }
        ));
        assert!((fix.position.z - 2.8).abs() < 0.01);
        // Ranges far too long for the spheres to meet: an error, not a point.
        let short = [1.0, 1.0, 1.0, 1.0];
        assert!(matches!(
            Geometric::default().solve(&layout, &short),
            Err(Error::ImaginaryIntersection { .. })
        ));
    }

    #[test]
    fn vertical_triples_are_rejected() {
        // All transmitters on one vertical wall: every triple's projection is collinear.
        let wall = [
            Transmitter::new(1, 0.0, 0.0, 2.8),
            Transmitter::new(2, 5.0, 0.0, 2.5),
            Transmitter::new(3, 2.0, 0.0, 1.0),
            Transmitter::new(4, 3.0, 0.0, 2.0),
        ];
        let d = [3.0, 4.0, 3.5, 3.6];
        assert!(matches!(
            Geometric::default().solve(&wall, &d),
            Err(Error::DegenerateLayout {
                degeneracy: Degeneracy::VerticalPlane,
                ..
            })
        ));
    }

    #[test]
    fn mirror_check_picks_upper_root_under_a_steep_plane() {
        // A steep triple plane passing below the receiver; T4 disambiguates.
        let layout = [
            Transmitter::new(1, 0.0, 0.0, 2.0),
            Transmitter::new(2, 5.0, 0.0, 2.0),
            Transmitter::new(3, 5.0, 5.0, 1.9),
            Transmitter::new(4, 0.0, 5.0, 3.5),
        ];
        // Outside the projection of T3 T4 T1 and above that triple's plane.
        let truth = Point3::new(4.3, 0.4, 0.9);
        let d: Vec<f64> = layout.iter().map(|t| (t.position - truth).norm()).collect();
        let fix = Geometric::default().solve(&layout, &d).unwrap();
        assert_relative_eq!(fix.position, truth, epsilon = 1e-8);
        // With the check blinded (a huge σ_d), the lower roots are wrong.
        let blind = Geometric {
            range_sigma: 10.0,
            ..Geometric::default()
        };
        let wrong = blind.solve(&layout, &d).unwrap();
        assert!((wrong.position - truth).norm() > 0.01);
    }
}
