//! Starting the tight filter from a batch of recent ranges (the window of
//! recent firings in `recent`), for a start or a restart after the track
//! is lost.
//!
//! A filter started from one snapshot fix inherits that fix's errors with
//! a covariance that does not describe them: a fix of one cycle takes an
//! error of the speed of sound into its height, and the filter, sure of
//! that height, then learns α only slowly. The batch fit here instead
//! solves for the whole motion state at once (position, heading, α, speed,
//! yaw rate, …) from every range of the window, each at its own reception
//! time through the motion model, by Gauss–Newton with a robust (Huber)
//! weight, and starts the filter with the fit's own covariance, so the
//! filter is consistent from its first estimate.

use nalgebra::{Matrix3, Point3, SMatrix, SVector, Vector3};

use super::recent::{Firing, RecentFirings};
use super::system::System;
use crate::estimator::MAX_TRANSMITTERS;
use crate::geometry::{MAX_RECEIVERS, Transmitter, wrap_angle};
use crate::solver::{LeastSquares, PositionSolver, Side};
use crate::track::motion::{
    ALPHA, FIRST_OWN, MAX_MOTION_STATES, Motion, MotionVisitor, PSI, X, Y, Z,
};
use crate::track::start_problem::StartProblem;

/// The fit's state: the longest motion state; slots past the model's are
/// held at zero.
pub(super) type FitState = SVector<f64, MAX_MOTION_STATES>;
/// Its covariance.
pub(super) type FitCovariance = SMatrix<f64, MAX_MOTION_STATES, MAX_MOTION_STATES>;

/// A fitted start: the motion state at `time`, its covariance, and the fit's
/// normalised residual.
#[derive(Debug, Clone, Copy)]
pub(super) struct Start {
    pub x: FitState,
    pub p: FitCovariance,
    pub time: f64,
    /// The common range offset as the fit's ranges leave it, where the
    /// filter has one to learn (a first start).
    pub offset: Option<OffsetStart>,
}

/// The common range offset at a start: its mean and variance, and its
/// covariance with each of the fit's states.
#[derive(Debug, Clone, Copy)]
pub(super) struct OffsetStart {
    pub mean: f64,
    pub variance: f64,
    pub cross: FitState,
}

/// What a lost track still knows and a restart keeps: the air (α) and the
/// floor (z) do not change when a robot is lifted and put down. Means and
/// variances.
#[derive(Debug, Clone, Copy)]
pub(super) struct Carried {
    pub alpha: (f64, f64),
    pub z: (f64, f64),
}

impl Carried {
    /// The lost track's α and z, their variances doubled and floored (the
    /// loss may have come from either).
    pub fn from_track(alpha: (f64, f64), z: (f64, f64)) -> Self {
        let widen =
            |(mean, variance): (f64, f64), floor: f64| (mean, 2.0 * variance + floor * floor);
        Self {
            alpha: widen(alpha, 2e-4),
            z: widen(z, 0.002),
        }
    }
}

/// The variance of a heading nothing is known of: uniform on the circle,
/// π²/3.
pub(super) const UNKNOWN_HEADING_VARIANCE: f64 = std::f64::consts::PI * std::f64::consts::PI / 3.0;

/// Huber's tuning constant: residuals beyond 2 σ count linearly, so one
/// echo cannot drag the fit.
pub(super) const HUBER: f64 = 2.0;
/// The difference of robust cost (χ²) below which a fit and its mirror
/// image explain the ranges alike: five standard deviations (α and the
/// height trade against each other near the plane, so a smaller
/// difference can come from noise).
const AMBIGUOUS_COST: f64 = 25.0;
/// Huber's constant for the prior on α, in its σ.
pub(super) const PRIOR_HUBER: f64 = 0.5;
/// Residuals beyond this many σ after the first fit are dropped as echoes.
pub(super) const OUTLIER: f64 = 5.0;
/// The largest χ² per degree of freedom of an accepted fit.
const MAX_MISFIT: f64 = 25.0;
/// Gauss–Newton iterations per fit.
const ITERATIONS: usize = 12;
/// The heading prior of the fit, radians: none to speak of, only enough to
/// keep the normal equations solvable while the heading is unobservable (one
/// receiver at rest).
const HEADING_PRIOR_SIGMA: f64 = std::f64::consts::PI;
/// Prior of the position and the other unbounded states: a regulariser.
const WIDE_PRIOR_SIGMA: f64 = 100.0;

/// The free states among position and heading, which have no prior to
/// speak of: the ones the ranges alone must determine.
fn unconstrained(free: &[bool; MAX_MOTION_STATES]) -> usize {
    [X, Y, Z, PSI].iter().filter(|&&k| free[k]).count()
}

/// Fits the motion state at the latest reception time to every range of
/// `recent`; `None` when the window does not determine it (too few ranges
/// for the states, an inconsistent fit, a failed solve). A restart passes
/// what the lost track `carried`.
pub(super) fn fit(
    system: &System,
    recent: &RecentFirings,
    carried: Option<Carried>,
) -> Result<Start, StartProblem> {
    system.config.motion.visit(Fit {
        system,
        recent,
        carried,
    })
}

/// [`fit`] with the configured motion model.
struct Fit<'a> {
    system: &'a System,
    recent: &'a RecentFirings,
    carried: Option<Carried>,
}

impl MotionVisitor for Fit<'_> {
    type Output = Result<Start, StartProblem>;

    fn visit<M: Motion>(self, motion: M) -> Result<Start, StartProblem> {
        let problem = Problem::new(self.system, motion, self.recent, self.carried)?;
        let guesses = problem.guesses().ok_or(StartProblem::NoFirstFix)?;
        // Every starting point, then the best by its robust cost.
        let best = problem.best_of(guesses);
        // Ranges cannot tell a point from its mirror image in the plane of
        // the transmitters: the same fit from the mirrored guesses.
        let mirror = problem.mirror();
        let mirrored = mirror
            .as_ref()
            .and_then(|mirror| problem.best_of(guesses.map(|g| g.map(|x| mirror.reflect(x)))));
        let (_, x) = match (best, mirrored, mirror) {
            (Some(b), Some(m), Some(mirror)) if (b.0 - m.0).abs() < AMBIGUOUS_COST => {
                // Both explain the ranges: wait for more (the robot moves,
                // the geometry changes) while the window has room; then
                // take the configured side of the plane.
                if !self.recent.is_full() {
                    return Err(StartProblem::MirrorAmbiguous);
                }
                let below = |x: &FitState| mirror.height(x) <= 0.0;
                let want_below = self.system.config.side == Side::Below;
                if below(&b.1) == want_below { b } else { m }
            }
            (Some(b), Some(m), _) => {
                if b.0 <= m.0 {
                    b
                } else {
                    m
                }
            }
            (Some(one), None, _) | (None, Some(one), _) => one,
            (None, None, _) => return Err(StartProblem::NoConvergence),
        };
        let x = problem.forward(x);
        // Refit without the ranges the first fit could not explain.
        let (x, _) = problem
            .solve(x, Some(&x))
            .ok_or(StartProblem::NoConvergence)?;
        let x = problem.forward(x);
        problem.finish(x).ok_or(StartProblem::Misfit)
    }
}

/// A plane to reflect guesses in.
struct Mirror {
    centroid: Vector3<f64>,
    normal: Vector3<f64>,
}

impl Mirror {
    /// The height of `x`'s position above the plane, along its normal
    /// turned up.
    fn height(&self, x: &FitState) -> f64 {
        let p = Vector3::new(x[X], x[Y], x[Z]);
        (p - self.centroid).dot(&self.normal) * self.normal.z.signum()
    }

    /// `x` with its position reflected in the plane.
    fn reflect(&self, mut x: FitState) -> FitState {
        let p = Vector3::new(x[X], x[Y], x[Z]);
        let r = p - 2.0 * (p - self.centroid).dot(&self.normal) * self.normal;
        (x[X], x[Y], x[Z]) = (r.x, r.y, r.z);
        x
    }
}

/// The normal equations' pieces that stay fixed over a fit.
pub(super) struct Problem<'a, M> {
    pub(super) system: &'a System,
    pub(super) motion: M,
    pub(super) recent: &'a RecentFirings,
    /// The reference time: the latest reception.
    pub(super) time: f64,
    /// Which states the fit estimates.
    pub(super) free: [bool; MAX_MOTION_STATES],
    /// Prior mean and information of each state.
    pub(super) prior: [(f64, f64); MAX_MOTION_STATES],
    /// Ranges in the window.
    pub(super) ranges: usize,
    /// Whether α's prior is the settings' (robust) or a lost track's.
    pub(super) robust_alpha: bool,
    /// The variance a range has beyond its noise: the pair biases' spread,
    /// which the fit does not estimate.
    pub(super) extra_variance: f64,
    /// Earliest reception, seconds.
    pub(super) earliest: f64,
    /// The common range offset's prior variance, where the filter learns
    /// one and this is its first start.
    pub(super) offset_prior: Option<f64>,
}

impl<'a, M: Motion> Problem<'a, M> {
    fn new(
        system: &'a System,
        motion: M,
        recent: &'a RecentFirings,
        carried: Option<Carried>,
    ) -> Result<Self, StartProblem> {
        let c = &system.config;
        let len = FIRST_OWN + M::STATES.len();
        let mut free = [false; MAX_MOTION_STATES];
        for (k, f) in free.iter_mut().enumerate().take(len) {
            *f = match k {
                Z => c.known_height.is_none(),
                ALPHA => c.estimate_alpha,
                _ => true,
            };
        }
        let wide = WIDE_PRIOR_SIGMA.powi(-2);
        let mut prior = [(0.0, wide); MAX_MOTION_STATES];
        prior[PSI].1 = HEADING_PRIOR_SIGMA.powi(-2);
        prior[ALPHA] = (1.0, c.alpha_prior_sigma.powi(-2));
        for (i, slot) in M::STATES.iter().enumerate() {
            prior[FIRST_OWN + i] = (0.0, (slot.prior_sigma)(&c.motion_settings()).powi(-2));
        }
        if let Some(Carried { alpha, z }) = carried {
            prior[ALPHA] = (alpha.0, 1.0 / alpha.1);
            prior[Z] = (z.0, 1.0 / z.1);
        }
        let (time, earliest, ranges) = recent.iter().flat_map(Firing::arrivals).fold(
            (f64::NEG_INFINITY, f64::INFINITY, 0),
            |(latest, earliest, n), a| (latest.max(a.received), earliest.min(a.received), n + 1),
        );
        // Enough ranges to over-determine the states without a prior of
        // their own.
        let needed = unconstrained(&free) + 2;
        if ranges < needed {
            return Err(StartProblem::TooFewRanges { ranges, needed });
        }
        Ok(Self {
            system,
            motion,
            recent,
            time,
            free,
            prior,
            ranges,
            robust_alpha: carried.is_none(),
            extra_variance: c.pair_bias.map_or(0.0, |b| b.sigma * b.sigma),
            earliest,
            // A restart's offset is the one the lost track learnt.
            offset_prior: carried.is_none().then(|| system.offset_prior()).flatten(),
        })
    }

    /// Starting points: the pose from the latest range of every transmitter
    /// per receiver (a least-squares fix each, the body fitted to them),
    /// at rest; with a single receiver, whose ranges say nothing of the
    /// heading, four headings a quarter turn apart.
    fn guesses(&self) -> Option<[Option<FitState>; 4]> {
        let body = &self.system.body;
        let receivers = body.receiver_count();
        let mut fixes = [Point3::origin(); MAX_RECEIVERS];
        for (j, fix) in fixes.iter_mut().enumerate().take(receivers) {
            *fix = self.receiver_fix(j)?;
        }
        let mut x = FitState::zeros();
        x[ALPHA] = 1.0;
        let c = &self.system.config;
        let headings: [Option<f64>; 4] = if receivers >= 2 {
            let pose = body.fit_pose(&fixes[..receivers]).ok()?;
            x[X] = pose.position.x;
            x[Y] = pose.position.y;
            x[Z] = pose.position.z;
            [Some(pose.heading), None, None, None]
        } else {
            let offset = body.offsets()[0];
            x[X] = fixes[0].x - offset.x;
            x[Y] = fixes[0].y - offset.y;
            x[Z] = fixes[0].z - offset.z;
            let quarter = std::f64::consts::FRAC_PI_2;
            [0.0, quarter, 2.0 * quarter, -quarter].map(Some)
        };
        if let Some(h) = c.known_height {
            x[Z] = h;
        }
        Some(headings.map(|heading| {
            heading.map(|psi| {
                let mut guess = x;
                guess[PSI] = psi;
                guess
            })
        }))
    }

    /// The best converged fit from `guesses` by robust cost.
    fn best_of(&self, guesses: [Option<FitState>; 4]) -> Option<(f64, FitState)> {
        let mut best: Option<(f64, FitState)> = None;
        for guess in guesses.iter().flatten() {
            if let Some((x, cost)) = self.solve(*guess, None)
                && best.is_none_or(|(c, _)| cost < c)
            {
                best = Some((cost, x));
            }
        }
        best
    }

    /// The plane of the transmitters (its best fit), when the height is free
    /// and there are three transmitters or more.
    fn mirror(&self) -> Option<Mirror> {
        let points = &self.system.transmitters;
        if !self.free[Z] || points.len() < 3 {
            return None;
        }
        let n = points.len() as f64;
        let centroid = points
            .iter()
            .fold(Vector3::zeros(), |a, t| a + t.position.coords)
            / n;
        let scatter = points.iter().fold(Matrix3::zeros(), |a, t| {
            let d = t.position.coords - centroid;
            a + d * d.transpose()
        });
        let eigen = scatter.symmetric_eigen();
        let k = eigen.eigenvalues.imin();
        Some(Mirror {
            centroid,
            normal: eigen.eigenvectors.column(k).into_owned(),
        })
    }

    /// Receiver `j`'s position from the latest range of each transmitter in
    /// the window.
    fn receiver_fix(&self, j: usize) -> Option<Point3<f64>> {
        let transmitters = &self.system.transmitters;
        let mut latest = [None; MAX_TRANSMITTERS];
        for firing in self.recent.iter() {
            if let Some(a) = firing.arrivals().iter().find(|a| a.receiver == j) {
                latest[firing.transmitter] = Some(a.range);
            }
        }
        let mut used = [Transmitter::new(0, 0.0, 0.0, 0.0); MAX_TRANSMITTERS];
        let mut ranges = [0.0; MAX_TRANSMITTERS];
        let mut n = 0;
        for (t, d) in transmitters.iter().zip(latest) {
            if let Some(d) = d {
                used[n] = *t;
                ranges[n] = d;
                n += 1;
            }
        }
        let c = &self.system.config;
        let solver = LeastSquares {
            range_sigma: c.range_sigma,
            known_height: c.known_height.map(|h| h + self.system.body.offsets()[j].z),
            side: c.side,
            // The window may hold echoes: the batch fit refits without them,
            // from whatever minimum this finds.
            residual_gate: f64::INFINITY,
            ..LeastSquares::default()
        };
        solver
            .solve(&used[..n], &ranges[..n])
            .ok()
            .map(|f| f.position)
    }

    /// Gauss–Newton from `x` with Huber weights; with `inliers_of`, only
    /// the ranges within [`OUTLIER`] σ of that state count. Returns the
    /// state and its robust cost.
    fn solve(&self, mut x: FitState, inliers_of: Option<&FitState>) -> Option<(FitState, f64)> {
        let mut cost = f64::INFINITY;
        for _ in 0..ITERATIONS {
            let normal = self.normal_equations(&x, inliers_of, true)?;
            cost = normal.cost;
            let step = normal.a.cholesky()?.solve(&normal.b);
            x += step;
            x[PSI] = wrap_angle(x[PSI]);
            if !x.iter().all(|v| v.is_finite()) {
                return None;
            }
            if step.norm() < 1e-9 {
                break;
            }
        }
        Some((x, cost))
    }

    /// A single receiver cannot tell driving forward from reversing with
    /// the opposite heading; the fit takes the forward one.
    fn forward(&self, mut x: FitState) -> FitState {
        if self.system.body.receiver_count() == 1 && x[FIRST_OWN] < 0.0 {
            x[PSI] = wrap_angle(x[PSI] + std::f64::consts::PI);
            x[FIRST_OWN] = -x[FIRST_OWN];
        }
        x
    }

    /// The fitted start: the state, the inverse of the information at it
    /// (from the inliers, unweighted) widened by the process noise over
    /// half the window, and a check that the ranges fit as their noise says.
    fn finish(&self, x: FitState) -> Option<Start> {
        let normal = self.normal_equations(&x, Some(&x), false)?;
        let (a, cost) = (normal.a, normal.cost);
        let inliers = self.inliers(&x);
        let unknowns = unconstrained(&self.free);
        // Most ranges explained, and the rest fitting as their noise says.
        if inliers * 10 < self.ranges * 7 || inliers < unknowns + 2 {
            return None;
        }
        // A misfit far beyond the noise is a wrong solution (a mirror image,
        // a local minimum); a moderate one is noise larger than the settings
        // say, and widens the covariance by as much.
        let misfit = cost / (inliers - unknowns) as f64;
        if misfit > MAX_MISFIT {
            return None;
        }
        let mut p = a.cholesky()?.inverse();
        let (mut x, mut offset) = (x, None);
        if let Some(prior) = self.offset_prior {
            let mut joint = joint_with_offset(&normal, &p, prior);
            // P_xx = A⁻¹ + P_xb P_xbᵀ / P_bb.
            p += joint.cross * joint.cross.transpose() / joint.variance;
            // Where the layout cannot tell the height, it trades with the
            // offset almost exactly (every range's row in z nearly the
            // same constant): the ranges cannot place both, and the step
            // would move the height by metres. Both stay where the fit put
            // them, with the joint covariance.
            if self.system.unobservable_height(x[Z]).is_some() {
                joint.mean = 0.0;
            } else {
                // The states' part of the joint step: Δx = P_xb Δb / P_bb.
                x += joint.cross * (joint.mean / joint.variance);
            }
            joint.variance *= misfit.max(1.0);
            joint.cross *= misfit.max(1.0);
            offset = Some(joint);
        }
        p *= misfit.max(1.0);
        let half_window = 0.5 * (self.time - self.earliest);
        for (k, free) in self.free.iter().enumerate() {
            if *free {
                p[(k, k)] += self.system.process_noise[k] * half_window;
            } else {
                p.row_mut(k).fill(0.0);
                p.column_mut(k).fill(0.0);
                if let Some(offset) = offset.as_mut() {
                    offset.cross[k] = 0.0;
                }
            }
        }
        let mut p = 0.5 * (p + p.transpose());
        // One receiver's ranges give the heading only as the course of a
        // speed clearly away from zero; linearised at a speed within its noise
        // of zero, the information would claim a heading from that noise.
        let (speed, speed_variance) = (x[FIRST_OWN], p[(FIRST_OWN, FIRST_OWN)]);
        if self.system.body.receiver_count() == 1 && speed < 3.0 * speed_variance.sqrt() {
            p.row_mut(PSI).fill(0.0);
            p.column_mut(PSI).fill(0.0);
            p[(PSI, PSI)] = UNKNOWN_HEADING_VARIANCE;
        }
        Some(Start {
            x,
            p,
            time: self.time,
            offset,
        })
    }

    /// Ranges within [`OUTLIER`] σ of `x`.
    fn inliers(&self, x: &FitState) -> usize {
        let sin_cos = x[PSI].sin_cos();
        self.recent
            .iter()
            .flat_map(|f| f.arrivals().iter().map(move |a| (f.transmitter, a)))
            .filter(|(i, a)| {
                let (_, expected) = self.system.fit_arrival_row(
                    self.motion,
                    x,
                    sin_cos,
                    a.received - self.time,
                    *i,
                    a.receiver,
                );
                (a.range - expected).abs() <= OUTLIER * (a.variance + self.extra_variance).sqrt()
            })
            .count()
    }
}

/// The fit's ranges with a common offset `b` of prior mean zero and
/// variance `prior` beside its states (docs/maths.md §10.3): `b`'s
/// variance and covariance with the states in the joint fit, and its mean
/// after the joint fit's Gauss–Newton step from the fit's optimum at
/// `b = 0`, where the states' gradient is zero (`normal` is the fit's
/// there).
///
/// The fit holds `b` at zero, where z and α take up a delay, and its
/// covariance then claims them known to the ranges' noise, so a filter
/// started from it is sure of a `b` far from the truth under ceiling
/// transmitters. With `b` beside them, the joint information
/// `[[A, c], [cᵀ, d]]` (`c = Σ h/σ²`, `d = Σ 1/σ² + 1/prior`) gives
/// `P_bb = 1/(d − cᵀA⁻¹c)` and `P_xb = −A⁻¹c P_bb`, and the step
/// `[Δx; Δb] = P [0; g_b]` gives `Δb = P_bb g_b` (and `Δx = P_xb g_b`).
/// Taking the states' gradient as zero rather than as summed keeps out
/// its rounding, which `A⁻¹` would amplify along a state the ranges barely
/// see (a flat layout's height).
fn joint_with_offset(
    normal: &super::start_fit::Normal,
    inverse: &FitCovariance,
    prior: f64,
) -> OffsetStart {
    let (column, information, gradient) = normal.offset;
    let u = inverse * column;
    let variance = 1.0 / (information + 1.0 / prior - column.dot(&u));
    OffsetStart {
        mean: variance * gradient,
        variance,
        cross: -u * variance,
    }
}
