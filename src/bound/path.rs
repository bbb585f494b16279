//! The Cramér–Rao bound of a moving body whose path relative to its start
//! is known (docs/maths.md §10.6a): perfect odometry. The unknowns are
//! where the body started (x, y and its height z), which way it faced (ψ)
//! and `α`; every range of a simulated run bears on all of them, seen from
//! wherever the body then was. Real odometry knows the path less well, and
//! ranges alone less still, so no estimator with or without wheels beats
//! this bound: a figure below it is out of reach, one above it shows how
//! much the motion's uncertainty costs. Wheels whose scale error is learnt
//! know the path but for its length: [`PathBound::speed_scale_sigma`] adds
//! that scale as a sixth unknown, the bound such a filter can reach.

use nalgebra::{SMatrix, SVector, Vector3};

use super::standing::{ALPHA, OFFSET, PSI, Z, remove_known};
use super::{Along, AxisErrors, BoundPoint, PoseBound};
use crate::error::Result;
use crate::settings::{MAX_RATIO, Settings, spread};
use crate::sim::Scenario;

/// The unknowns: the standing bound's six, of the start, and the path's
/// length scale.
const UNKNOWNS: usize = 7;
const SCALE: usize = 6;

/// What the bound assumes beside the path: which of the height, `α` and
/// the path's length are known. The ranges' noise is the scenario's.
///
/// ```
/// use usat::bound::PathBound;
/// use usat::sim::{cases, Scenario};
///
/// let one = cases::one_receiver(Scenario::paper(0.5));
/// let free = PathBound::default().along(&one, 1)?;
/// let floor = PathBound { known_height: true, ..PathBound::default() }.along(&one, 1)?;
/// // One receiver under ceiling transmitters, one second in: the height
/// // and α trade against each other, and the course has shown little.
/// let (a, b) = (free.at(1.0).unwrap(), floor.at(1.0).unwrap());
/// assert!(a.position.p > 4.0 * b.position.p);
/// assert!(free.at(one.end_time).unwrap().position.p < 0.2 * a.position.p);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PathBound {
    /// `α`'s spread before any range; `None` when it is known exactly.
    pub alpha_prior_sigma: Option<f64>,
    /// The height is known (a robot on a level floor).
    pub known_height: bool,
    /// The path's length scale is unknown, with this spread before any
    /// range (0.05: wheels that read within ±5 %, as
    /// [`OdometrySettings`](crate::track::OdometrySettings) assumes by default);
    /// `None` when it is known (perfect wheels).
    #[cfg_attr(feature = "serde", serde(default))]
    pub speed_scale_sigma: Option<f64>,
    /// A common offset of every range is unknown, with this spread before
    /// any range, as [`StandingBound::offset_prior_sigma`](crate::bound::StandingBound::offset_prior_sigma);
    /// `None` when it is known.
    #[cfg_attr(feature = "serde", serde(default))]
    pub offset_prior_sigma: Option<f64>,
}

impl Default for PathBound {
    /// `α` known to ±0.5 % and the height unknown: what the tight filter
    /// assumes by default.
    fn default() -> Self {
        Self {
            alpha_prior_sigma: Some(0.005),
            known_height: false,
            speed_scale_sigma: None,
            offset_prior_sigma: None,
        }
    }
}

impl Settings for PathBound {
    fn validate(&self) -> Result<()> {
        let spreads = [
            ("alpha_prior_sigma", self.alpha_prior_sigma),
            ("speed_scale_sigma", self.speed_scale_sigma),
            ("offset_prior_sigma", self.offset_prior_sigma),
        ];
        for (name, sigma) in spreads {
            if let Some(sigma) = sigma {
                spread(name, sigma, MAX_RATIO)?;
            }
        }
        Ok(())
    }
}

impl PathBound {
    /// The bound along run `seed` of `scenario`: its true poses at each
    /// firing and the ranges the simulation delivers (a missed one adds
    /// nothing), each of the scenario's range noise.
    ///
    /// # Errors
    /// [`crate::Error::InvalidSetting`] for a bad setting; the
    /// simulation's errors.
    pub fn along(&self, scenario: &Scenario, seed: u64) -> Result<Along> {
        self.validate()?;
        let variance = scenario.noise.range_sigma.powi(2);
        let mut information = SMatrix::<f64, UNKNOWNS, UNKNOWNS>::zeros();
        if let Some(sigma) = self.alpha_prior_sigma {
            information[(ALPHA, ALPHA)] = 1.0 / (sigma * sigma);
        }
        if let Some(sigma) = self.speed_scale_sigma {
            information[(SCALE, SCALE)] = 1.0 / (sigma * sigma);
        }
        if let Some(sigma) = self.offset_prior_sigma {
            information[(OFFSET, OFFSET)] = 1.0 / (sigma * sigma);
        }
        let mut start = None;
        let mut points = Vec::new();
        for firing in scenario.simulate(seed)? {
            let pose = firing.truth.pose;
            let start = *start.get_or_insert(pose.position);
            let transmitter = &scenario.transmitters[firing.event.transmitter()];
            // The body's way from the start: scaling the path stretches it
            // (its receivers' levers about it are the body's own).
            let moved = pose.position - start;
            for (offset, range) in scenario.body.offsets().iter().zip(firing.event.ranges()) {
                if range.is_none() {
                    continue;
                }
                let receiver = pose.transform(offset);
                let d = receiver - transmitter.position;
                let distance = d.norm();
                if distance == 0.0 {
                    continue;
                }
                let u = d / distance;
                // Turning the start turns the whole path about it: the
                // receiver moves at right angles to its lever from there.
                let lever = receiver - start;
                let turned = Vector3::new(-lever.y, lever.x, 0.0);
                let g = SVector::<f64, UNKNOWNS>::from([
                    u.x,
                    u.y,
                    u.z,
                    u.dot(&turned),
                    distance,
                    1.0,
                    u.dot(&moved),
                ]);
                information += g * g.transpose() / variance;
            }
            let heading_seen = information[(PSI, PSI)] > 0.0;
            let known = [
                (Z, self.known_height),
                (PSI, !heading_seen),
                (ALPHA, self.alpha_prior_sigma.is_none()),
                (SCALE, self.speed_scale_sigma.is_none()),
                (OFFSET, self.offset_prior_sigma.is_none()),
            ];
            let Ok(covariance) = remove_known(information, &known) else {
                continue;
            };
            // The body's position now, as a function of the unknowns.
            let mut jacobian = SMatrix::<f64, 3, UNKNOWNS>::zeros();
            jacobian[(0, 0)] = 1.0;
            jacobian[(1, 1)] = 1.0;
            jacobian[(2, Z)] = if self.known_height { 0.0 } else { 1.0 };
            if heading_seen {
                jacobian[(0, PSI)] = -moved.y;
                jacobian[(1, PSI)] = moved.x;
            }
            if self.speed_scale_sigma.is_some() {
                jacobian.set_column(SCALE, &moved);
            }
            let position = jacobian * covariance * jacobian.transpose();
            points.push(BoundPoint {
                time: firing.event.emitted_at(),
                bound: PoseBound {
                    position: AxisErrors::from_variances(position.diagonal()),
                    heading: heading_seen.then(|| covariance[(PSI, PSI)].sqrt()),
                    alpha: self
                        .alpha_prior_sigma
                        .map(|_| covariance[(ALPHA, ALPHA)].sqrt()),
                },
            });
        }
        Ok(Along::new(points))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bound::StandingBound;
    use crate::geometry::Pose;
    use crate::sim::cases;

    /// A body that stands still knows its path: after whole cycles the
    /// bound is the standing body's.
    #[test]
    fn a_standing_body_has_the_standing_bound() {
        let scenario = Scenario::paper(0.0);
        let bound = PathBound::default().along(&scenario, 3).unwrap();
        let firings: Vec<_> = scenario.simulate(3).unwrap().collect();
        let transmitters = scenario.transmitters.len();
        let pose: Pose = scenario.trajectory.state_at(0.0).pose;
        for cycles in [2usize, 5, 10] {
            // The firings go round the transmitters, and none misses.
            let last = &firings[cycles * transmitters - 1];
            let point = bound.at(last.event.emitted_at()).unwrap();
            let standing = StandingBound {
                range_sigma: scenario.noise.range_sigma,
                cycles,
                ..StandingBound::default()
            }
            .at(&scenario.transmitters, &scenario.body, &pose)
            .unwrap();
            assert!(
                (point.position.p / standing.position.p - 1.0).abs() < 1e-9,
                "{cycles} cycles: {point:?} against {standing:?}"
            );
            assert!((point.heading.unwrap() / standing.heading.unwrap() - 1.0).abs() < 1e-9);
        }
    }

    /// One receiver moving along a line: the heading comes from the course
    /// (none until it has moved), and knowing the height or α only helps.
    #[test]
    fn one_receiver_learns_its_heading_from_its_course() {
        let scenario = cases::one_receiver(Scenario::paper(0.5));
        let free = PathBound::default().along(&scenario, 1).unwrap();
        let first = free.points()[0];
        let last = *free.points().last().unwrap();
        assert!(last.bound.heading.unwrap() < 0.01, "{last:?}");
        assert!(
            first
                .bound
                .heading
                .is_none_or(|h| h > 10.0 * last.bound.heading.unwrap())
        );
        for told in [
            PathBound {
                known_height: true,
                ..PathBound::default()
            },
            PathBound {
                alpha_prior_sigma: None,
                ..PathBound::default()
            },
        ] {
            let b = told.along(&scenario, 1).unwrap();
            let end = b.at(last.time).unwrap();
            assert!(end.position.p < last.bound.position.p);
        }
        let times = free.points().iter().map(|p| p.time);
        let rms = free.position_rms(times).unwrap();
        assert!(rms > last.bound.position.p && rms.is_finite());
        assert_eq!(free.at(first.time - 1e-6), None);
        assert_eq!(free.position_rms([first.time - 1.0]), None);
    }

    /// Wheels of unknown scale know the path less well, by more the
    /// farther the body has gone (3.6 mm against 1.9 mm at the end of the
    /// paper's line at 1 m/s); standing, not at all.
    #[test]
    fn a_path_known_but_for_its_length_bounds_more_loosely() {
        let scale = |sigma| PathBound {
            speed_scale_sigma: sigma,
            ..PathBound::default()
        };
        let moving = Scenario::paper(1.0);
        let (known, stretched) = (
            scale(None).along(&moving, 2).unwrap(),
            scale(Some(0.05)).along(&moving, 2).unwrap(),
        );
        let standing = |b: &Along| b.at(-0.01).unwrap().position.p;
        assert!((standing(&stretched) / standing(&known) - 1.0).abs() < 1e-9);
        let end = |b: &Along| b.points().last().unwrap().bound.position.p;
        assert!(
            end(&stretched) > 1.3 * end(&known),
            "{} {}",
            end(&stretched),
            end(&known)
        );
        let tighter = scale(Some(0.001)).along(&moving, 2).unwrap();
        assert!(end(&tighter) < end(&stretched) && end(&tighter) >= end(&known));
    }

    #[test]
    fn bad_settings_are_errors() {
        let scenario = Scenario::paper(0.5);
        for sigma in [0.0, f64::NAN, f64::INFINITY] {
            let bad = PathBound {
                alpha_prior_sigma: Some(sigma),
                ..PathBound::default()
            };
            assert!(bad.along(&scenario, 1).is_err());
            let bad = PathBound {
                speed_scale_sigma: Some(sigma),
                ..PathBound::default()
            };
            assert!(bad.along(&scenario, 1).is_err());
        }
    }
}
