//! The Cramér–Rao bound of a standing body's pose (docs/maths.md §10.6):
//! how well any unbiased estimator can know the position, heading and
//! speed-of-sound factor `α` of a body that stands still while every
//! transmitter ranges every receiver, cycle after cycle. A filter that
//! estimates the height and `α` cannot beat it; the figures show what
//! telling it the height (a robot on a level floor) or `α` (the air) is
//! worth.

use nalgebra::{SMatrix, SVector};

use super::{AxisErrors, PoseBound};
use crate::error::{Degeneracy, Error, Result};
use crate::geometry::{Body, Pose, Transmitter};
use crate::settings::{MAX_RATIO, Settings, length, spread};

/// What the bound assumes: the range noise, how many cycles of ranges, and
/// which of the height and `α` are known.
///
/// ```
/// use usat::geometry::{paper_layout_sloped, Body, Pose};
/// use usat::bound::StandingBound;
///
/// let pose = Pose::new(1.0, 1.0, 0.0, std::f64::consts::FRAC_PI_4);
/// let layout = paper_layout_sloped();
/// let free = StandingBound { cycles: 25, ..StandingBound::default() };
/// let floor = StandingBound { known_height: true, ..free };
/// let estimated = free.at(&layout, &Body::paper(), &pose)?;
/// let told = floor.at(&layout, &Body::paper(), &pose)?;
/// // Ceiling transmitters: the height and α trade against each other.
/// assert!(estimated.position.z > 2e-3 && told.position.z == 0.0);
/// assert!(told.position.p < 0.5 * estimated.position.p);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StandingBound {
    /// Each range's Gaussian noise, metres.
    pub range_sigma: f64,
    /// Full cycles: each one ranges every receiver from every transmitter.
    pub cycles: usize,
    /// `α`'s spread before any range (0.005: about 3 K of air temperature);
    /// `None` when `α` is known exactly.
    pub alpha_prior_sigma: Option<f64>,
    /// The height is known (a robot on a level floor).
    pub known_height: bool,
    /// A common offset `b` of every range (an antenna delay, an
    /// ultrasonic d₀) is unknown, with this spread before any range (0.2 m:
    /// the tight filter's [`RangeOffsetSettings`](crate::track::RangeOffsetSettings)
    /// prior); `None` when it is known.
    #[cfg_attr(feature = "serde", serde(default))]
    pub offset_prior_sigma: Option<f64>,
}

impl Default for StandingBound {
    /// One cycle of ranges at the paper's 6 mm, `α` known to ±0.5 %, the
    /// height unknown, no range offset: what the tight filter assumes by
    /// default.
    fn default() -> Self {
        Self {
            range_sigma: 0.006,
            cycles: 1,
            alpha_prior_sigma: Some(0.005),
            known_height: false,
            offset_prior_sigma: None,
        }
    }
}

impl Settings for StandingBound {
    fn validate(&self) -> Result<()> {
        length("range_sigma", self.range_sigma)?;
        if self.cycles == 0 {
            return Err(Error::InvalidSetting {
                name: "cycles",
                value: 0.0,
            });
        }
        self.alpha_prior_sigma.map_or(Ok(()), |sigma| {
            spread("alpha_prior_sigma", sigma, MAX_RATIO)
        })?;
        self.offset_prior_sigma
            .map_or(Ok(()), |sigma| length("offset_prior_sigma", sigma))
    }
}

/// The states of the bound: x, y, z, ψ, α and the common range offset.
pub(super) const STATES: usize = 6;
pub(super) const Z: usize = 2;
pub(super) const PSI: usize = 3;
pub(super) const ALPHA: usize = 4;
pub(super) const OFFSET: usize = 5;

/// The bound `J⁻¹` of information `J` with the states `known` flags as
/// known taken out: each one's row and column cleared and a one on the
/// diagonal, which inverts to itself and leaves the others' block as if
/// the state were absent.
///
/// # Errors
/// [`Error::DegenerateLayout`] when the rest does not invert.
pub(super) fn remove_known<const N: usize>(
    information: SMatrix<f64, N, N>,
    known: &[(usize, bool)],
) -> Result<SMatrix<f64, N, N>> {
    let mut reduced = information;
    for (k, _) in known.iter().filter(|(_, is_known)| *is_known) {
        reduced.row_mut(*k).fill(0.0);
        reduced.column_mut(*k).fill(0.0);
        reduced[(*k, *k)] = 1.0;
    }
    reduced
        .cholesky()
        .map(|c| c.inverse())
        .filter(|c| c.iter().all(|v| v.is_finite()))
        .ok_or_else(|| singular(&reduced))
}

impl StandingBound {
    /// The bound for `body` standing at `pose` among `transmitters`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad setting;
    /// [`Error::NonFiniteCoordinate`] for a pose that is not finite;
    /// [`Error::DegenerateLayout`] with [`Degeneracy::SingularGeometry`]
    /// (and the information's condition number)
    /// when the ranges cannot fix the unknowns (too few transmitters, or
    /// all of them in the receivers' plane with the height unknown).
    pub fn at(&self, transmitters: &[Transmitter], body: &Body, pose: &Pose) -> Result<PoseBound> {
        self.validate()?;
        if !(pose.position.coords.iter().all(|c| c.is_finite()) && pose.heading.is_finite()) {
            return Err(Error::NonFiniteCoordinate { index: 0 });
        }
        let information = self.information(transmitters, body, pose);
        let heading_seen = information[(PSI, PSI)] > 0.0;
        // A known state (or an unseen heading) is taken out.
        let known = [
            (Z, self.known_height),
            (PSI, !heading_seen),
            (ALPHA, self.alpha_prior_sigma.is_none()),
            (OFFSET, self.offset_prior_sigma.is_none()),
        ];
        let covariance = remove_known(information, &known)?;
        let variance = |k: usize, is_known: bool| if is_known { 0.0 } else { covariance[(k, k)] };
        let position = AxisErrors::from_variances(nalgebra::Vector3::new(
            covariance[(0, 0)],
            covariance[(1, 1)],
            variance(Z, self.known_height),
        ));
        Ok(PoseBound {
            position,
            heading: heading_seen.then(|| covariance[(PSI, PSI)].sqrt()),
            alpha: self
                .alpha_prior_sigma
                .map(|_| covariance[(ALPHA, ALPHA)].sqrt()),
        })
    }

    /// The Fisher information of every cycle's ranges and the priors: each
    /// range `α·|R_j − T_i| + b` adds `g gᵀ/σ²` with `g` its derivative at
    /// `α = 1` (the unit line of sight, its lever arm on ψ, the range, 1).
    fn information(
        &self,
        transmitters: &[Transmitter],
        body: &Body,
        pose: &Pose,
    ) -> SMatrix<f64, STATES, STATES> {
        let (s, c) = pose.heading.sin_cos();
        let mut information = SMatrix::<f64, STATES, STATES>::zeros();
        for offset in body.offsets() {
            let receiver = pose.transform(offset);
            // ∂R/∂ψ: the offset's horizontal part turned by a further 90°.
            let turned = nalgebra::Vector3::new(
                -s * offset.x - c * offset.y,
                c * offset.x - s * offset.y,
                0.0,
            );
            for t in transmitters {
                let d = receiver - t.position;
                let range = d.norm();
                if range == 0.0 {
                    continue;
                }
                let u = d / range;
                let g = SVector::<f64, STATES>::from([u.x, u.y, u.z, u.dot(&turned), range, 1.0]);
                information += g * g.transpose();
            }
        }
        information *= self.cycles as f64 / (self.range_sigma * self.range_sigma);
        if let Some(sigma) = self.alpha_prior_sigma {
            information[(ALPHA, ALPHA)] += 1.0 / (sigma * sigma);
        }
        if let Some(sigma) = self.offset_prior_sigma {
            information[(OFFSET, OFFSET)] += 1.0 / (sigma * sigma);
        }
        information
    }
}

/// The error for an information matrix that does not invert, with its
/// condition number.
fn singular<const N: usize>(information: &SMatrix<f64, N, N>) -> Error {
    // Sized at run time: the eigen-solver's bounds do not hold for every
    // const size, and this is an error's path, not a hot one.
    let eigenvalues =
        nalgebra::DMatrix::from_column_slice(N, N, information.as_slice()).symmetric_eigenvalues();
    let (low, high) = (eigenvalues.min(), eigenvalues.max());
    Error::DegenerateLayout {
        degeneracy: Degeneracy::SingularGeometry,
        condition_number: if low > 0.0 { high / low } else { f64::INFINITY },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::paper_layout_sloped;
    use crate::solver::cramer_rao_covariance;
    use nalgebra::{Point3, Vector3};

    /// A body of one receiver at its reference point, α known, is a
    /// single point's fix: the solvers' bound over `cycles`.
    #[test]
    fn one_receiver_with_alpha_known_is_the_point_bound() {
        let layout = paper_layout_sloped();
        let body = Body::from_offsets(&[Vector3::zeros()]).unwrap();
        let pose = Pose::new(1.5, 2.0, 0.0, 0.3);
        let bound = StandingBound {
            cycles: 4,
            alpha_prior_sigma: None,
            ..StandingBound::default()
        };
        let b = bound.at(&layout, &body, &pose).unwrap();
        let point =
            cramer_rao_covariance(&layout, &Point3::new(1.5, 2.0, 0.0), 0.006).unwrap() / 4.0;
        assert!((b.position.x - point[(0, 0)].sqrt()).abs() < 1e-12);
        assert!((b.position.z - point[(2, 2)].sqrt()).abs() < 1e-12);
        assert_eq!(b.heading, None);
        assert_eq!(b.alpha, None);
    }

    #[test]
    fn more_cycles_shrink_the_bound_as_their_root() {
        let layout = paper_layout_sloped();
        let pose = Pose::new(1.0, 1.0, 0.0, 0.7);
        let one = StandingBound::default();
        let many = StandingBound {
            cycles: 16,
            alpha_prior_sigma: None,
            ..one
        };
        let a = StandingBound {
            alpha_prior_sigma: None,
            ..one
        }
        .at(&layout, &Body::paper(), &pose)
        .unwrap();
        let b = many.at(&layout, &Body::paper(), &pose).unwrap();
        assert!((a.position.p / b.position.p - 4.0).abs() < 1e-9);
        assert!((a.heading.unwrap() / b.heading.unwrap() - 4.0).abs() < 1e-9);
    }

    #[test]
    fn knowing_alpha_or_the_height_only_helps() {
        let layout = paper_layout_sloped();
        let pose = Pose::new(2.0, 1.0, 0.0, 1.0);
        let free = StandingBound::default();
        let unknown = free.at(&layout, &Body::paper(), &pose).unwrap();
        for told in [
            StandingBound {
                alpha_prior_sigma: None,
                ..free
            },
            StandingBound {
                known_height: true,
                ..free
            },
            StandingBound {
                alpha_prior_sigma: Some(0.001),
                ..free
            },
        ] {
            let b = told.at(&layout, &Body::paper(), &pose).unwrap();
            assert!(b.position.x <= unknown.position.x && b.position.p < unknown.position.p);
        }
    }

    /// An unknown common offset costs the ceiling's layout, where it
    /// trades with the height and α, far more than a ring of transmitters
    /// around the body at its height with α known (a radio room), where a
    /// constant is unlike every other state's signature.
    #[test]
    fn an_unknown_offset_costs_most_under_a_ceiling() {
        let pose = Pose::new(2.0, 1.5, 0.0, 0.4);
        let cost = |layout: &[Transmitter], alpha: Option<f64>| {
            let known = StandingBound {
                cycles: 20,
                alpha_prior_sigma: alpha,
                ..StandingBound::default()
            };
            let unknown = StandingBound {
                offset_prior_sigma: Some(0.2),
                ..known
            };
            let body = Body::paper();
            let (a, b) = (
                known.at(layout, &body, &pose).unwrap(),
                unknown.at(layout, &body, &pose).unwrap(),
            );
            b.position.p / a.position.p
        };
        let ceiling = cost(&paper_layout_sloped(), Some(0.005));
        let ring: Vec<Transmitter> = (0..8)
            .map(|k| {
                let angle = f64::from(k) * std::f64::consts::FRAC_PI_4;
                let (s, c) = angle.sin_cos();
                // Alternately above and below the tags: the height is seen.
                let z = if k % 2 == 0 { 1.5 } else { -0.5 };
                Transmitter::new(k, 2.0 + 3.0 * c, 1.5 + 3.0 * s, z)
            })
            .collect();
        let around = cost(&ring, None);
        assert!(ceiling > 1.3, "ceiling: {ceiling}×");
        assert!((1.0..1.1).contains(&around), "around: {around}×");
        assert!(
            StandingBound {
                offset_prior_sigma: Some(f64::NAN),
                ..StandingBound::default()
            }
            .at(&paper_layout_sloped(), &Body::paper(), &pose)
            .is_err()
        );
    }

    #[test]
    fn bad_settings_and_layouts_are_errors() {
        let layout = paper_layout_sloped();
        let pose = Pose::new(1.0, 1.0, 0.0, 0.0);
        let body = Body::paper();
        for bad in [
            StandingBound {
                cycles: 0,
                ..StandingBound::default()
            },
            StandingBound {
                range_sigma: f64::NAN,
                ..StandingBound::default()
            },
            StandingBound {
                alpha_prior_sigma: Some(0.0),
                ..StandingBound::default()
            },
            StandingBound {
                alpha_prior_sigma: Some(f64::INFINITY),
                ..StandingBound::default()
            },
        ] {
            assert!(matches!(
                bad.at(&layout, &body, &pose),
                Err(Error::InvalidSetting { .. })
            ));
        }
        let nan = Pose::new(f64::NAN, 1.0, 0.0, 0.0);
        assert!(StandingBound::default().at(&layout, &body, &nan).is_err());
        // Two transmitters cannot fix one receiver's x, y, z and α.
        let one = Body::from_offsets(&[Vector3::zeros()]).unwrap();
        let two = StandingBound::default().at(&layout[..2], &one, &pose);
        assert!(matches!(
            two,
            Err(Error::DegenerateLayout {
                degeneracy: Degeneracy::SingularGeometry,
                ..
            })
        ));
        // Transmitters in the receivers' plane leave the height free.
        let flat: Vec<Transmitter> = layout
            .iter()
            .map(|t| Transmitter::new(t.id, t.position.x, t.position.y, 0.0))
            .collect();
        assert!(StandingBound::default().at(&flat, &body, &pose).is_err());
        let on_floor = StandingBound {
            known_height: true,
            ..StandingBound::default()
        };
        assert!(on_floor.at(&flat, &body, &pose).is_ok());
    }
}
