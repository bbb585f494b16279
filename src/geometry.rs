//! Transmitters, the robot body and its receivers, poses.
//!
//! # Frame and units
//! World frame: right-handed, z up, origin on the floor, metres. Body frame:
//! x forward (along the heading), y to the left, z up, origin at the body's
//! reference point `P`. Heading `ψ` is the angle of the body x axis from the
//! world +x axis, counter-clockwise, radians.

use nalgebra::{Point3, Vector2, Vector3};

use crate::error::{Error, Result};

/// Maps any angle into (−π, π] (docs/maths.md §0, `wrap`).
///
/// ```
/// use std::f64::consts::PI;
/// assert!((usat::geometry::wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// ```
#[must_use]
pub fn wrap_angle(angle: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    // Filters wrap every step, so the common in-range case returns at once
    // and the rest avoids transcendental functions.
    if angle > -PI && angle <= PI {
        return angle;
    }
    let wrapped = (angle + PI).rem_euclid(TAU) - PI;
    if wrapped <= -PI {
        wrapped + TAU
    } else {
        wrapped
    }
}

/// A fixed ultrasonic transmitter ("satellite") on or near the ceiling.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Transmitter {
    /// Identifier as used by the hardware or log (firing slot, address, …).
    pub id: u32,
    /// Position of the transducer's acoustic centre in the world frame, metres.
    pub position: Point3<f64>,
}

impl Transmitter {
    /// A transmitter with id `id` at `(x, y, z)` metres.
    #[must_use]
    pub fn new(id: u32, x: f64, y: f64, z: f64) -> Self {
        Self {
            id,
            position: Point3::new(x, y, z),
        }
    }
}

/// The spec's default layout S (docs/maths.md §7.2): a 5 m × 5 m room with two
/// transmitters at 2.8 m and two at 2.5 m, not coplanar (det A = 15 m³), so
/// every solver works.
#[must_use]
pub fn paper_layout_sloped() -> [Transmitter; 4] {
    [
        Transmitter::new(1, 0.0, 0.0, 2.8),
        Transmitter::new(2, 5.0, 0.0, 2.5),
        Transmitter::new(3, 5.0, 5.0, 2.8),
        Transmitter::new(4, 0.0, 5.0, 2.5),
    ]
}

/// The spec's layout F (docs/maths.md §7.2): the same room with all four
/// transmitters at 2.8 m. Coplanar, so the inverse-matrix method must fail
/// while the geometric and least-squares methods work.
#[must_use]
pub fn paper_layout_flat() -> [Transmitter; 4] {
    [
        Transmitter::new(1, 0.0, 0.0, 2.8),
        Transmitter::new(2, 5.0, 0.0, 2.8),
        Transmitter::new(3, 5.0, 5.0, 2.8),
        Transmitter::new(4, 0.0, 5.0, 2.8),
    ]
}

/// Position and heading of the robot's reference point.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Pose {
    /// Reference point `P` in the world frame, metres.
    pub position: Point3<f64>,
    /// Heading `ψ`, radians, counter-clockwise from world +x.
    pub heading: f64,
}

impl Pose {
    /// A pose at `(x, y, z)` metres with heading `heading` radians.
    #[must_use]
    pub fn new(x: f64, y: f64, z: f64, heading: f64) -> Self {
        Self {
            position: Point3::new(x, y, z),
            heading,
        }
    }

    /// Maps a body-frame offset (x forward, y left, z up; metres) to the world
    /// frame.
    #[must_use]
    pub fn transform(&self, offset: &Vector3<f64>) -> Point3<f64> {
        let (s, c) = self.heading.sin_cos();
        Point3::new(
            self.position.x + c * offset.x - s * offset.y,
            self.position.y + s * offset.x + c * offset.y,
            self.position.z + offset.z,
        )
    }
}

/// Maximum number of receivers a [`Body`] may carry. Fixed so that per-step
/// code can keep receiver data on the stack.
pub const MAX_RECEIVERS: usize = 8;

/// Horizontal edges shorter than this carry no heading, metres.
const MIN_EDGE: f64 = 1e-6;

/// The robot body: where its receivers sit relative to the reference point.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "BodyRecord", into = "BodyRecord")
)]
pub struct Body {
    offsets: [Vector3<f64>; MAX_RECEIVERS],
    count: usize,
}

impl Body {
    /// A body with receivers at the given body-frame offsets (x forward, y
    /// left, z up; metres).
    ///
    /// # Errors
    /// [`Error::TooFewReceivers`] when the list is empty,
    /// [`Error::TooManyReceivers`] when it is longer than [`MAX_RECEIVERS`];
    /// [`Error::NonFiniteCoordinate`] for a NaN or infinite offset.
    pub fn from_offsets(offsets: &[Vector3<f64>]) -> Result<Self> {
        if offsets.is_empty() {
            return Err(Error::TooFewReceivers {
                required: 1,
                found: 0,
            });
        }
        if offsets.len() > MAX_RECEIVERS {
            return Err(Error::TooManyReceivers {
                max: MAX_RECEIVERS,
                found: offsets.len(),
            });
        }
        let mut stored = [Vector3::zeros(); MAX_RECEIVERS];
        for (index, (slot, offset)) in stored.iter_mut().zip(offsets).enumerate() {
            if !offset.iter().all(|v| v.is_finite()) {
                return Err(Error::NonFiniteCoordinate { index });
            }
            *slot = *offset;
        }
        Ok(Self {
            offsets: stored,
            count: offsets.len(),
        })
    }

    /// Four receivers on the corners of a rectangle (docs/maths.md eq. 13):
    /// half-spacing `half_forward` (the paper's W) along the heading and
    /// `half_lateral` (the paper's L) across it, metres. Receivers are
    /// numbered rear-right, front-right, front-left, rear-left
    /// (counter-clockwise seen from above).
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] when a half-spacing is not finite and positive.
    pub fn rectangle(half_forward: f64, half_lateral: f64) -> Result<Self> {
        for (name, value) in [
            ("half_forward", half_forward),
            ("half_lateral", half_lateral),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidSetting { name, value });
            }
        }
        let (w, l) = (half_forward, half_lateral);
        Self::from_offsets(&[
            Vector3::new(-w, -l, 0.0),
            Vector3::new(w, -l, 0.0),
            Vector3::new(w, l, 0.0),
            Vector3::new(-w, l, 0.0),
        ])
    }

    /// The paper's experimental robot (docs/maths.md §7.2): 2W = 0.885 m along the
    /// heading, 2L = 0.815 m across it.
    #[must_use]
    pub fn paper() -> Self {
        // Both half-spacings are positive constants, so this cannot fail.
        match Self::rectangle(0.4425, 0.4075) {
            Ok(body) => body,
            Err(_) => unreachable!("constant rectangle is valid"),
        }
    }

    /// Number of receivers.
    #[must_use]
    pub fn receiver_count(&self) -> usize {
        self.count
    }

    /// The receivers' common body-frame height, metres, when they are all
    /// level (within 1 nm); `None` otherwise. With a known body height,
    /// level receivers let each receiver's fix be solved in the plane.
    #[must_use]
    pub fn level_height(&self) -> Option<f64> {
        let z0 = self.offsets().first()?.z;
        self.offsets()
            .iter()
            .all(|o| (o.z - z0).abs() < 1e-9)
            .then_some(z0)
    }

    /// Body-frame offsets of the receivers, metres.
    #[must_use]
    pub fn offsets(&self) -> &[Vector3<f64>] {
        &self.offsets[..self.count]
    }

    /// World position of receiver `j` (0-based) at `pose` (docs/maths.md eq. 13,
    /// corrected: `R_j = P + s_j W f + t_j L l`).
    ///
    /// # Panics
    /// If `j >= self.receiver_count()`.
    #[must_use]
    pub fn receiver_position(&self, pose: &Pose, j: usize) -> Point3<f64> {
        pose.transform(&self.offsets()[j])
    }

    /// World positions of all receivers at `pose`, written into `out` (which
    /// must hold at least [`receiver_count`](Self::receiver_count) points).
    /// Returns the filled prefix.
    ///
    /// # Panics
    /// If `out` is shorter than the receiver count.
    pub fn receiver_positions<'a>(
        &self,
        pose: &Pose,
        out: &'a mut [Point3<f64>],
    ) -> &'a [Point3<f64>] {
        for (slot, offset) in out[..self.count].iter_mut().zip(self.offsets()) {
            *slot = pose.transform(offset);
        }
        &out[..self.count]
    }

    /// Heading from the world positions of the receivers (docs/maths.md §4,
    /// corrected eqs. 11–12), in the same order as the body's offsets.
    ///
    /// Each cyclic edge `j → j+1` gives one estimate: the world direction of
    /// `R_j − R_{j+1}` minus its body-frame direction. For the paper's
    /// rectangle these are exactly `ψ12 − π`, `ψ23 + π/2`, `ψ34`,
    /// `ψ41 − π/2`. They are combined by the circular mean, which (unlike
    /// the paper's arithmetic mean) is correct across ±π.
    ///
    /// # Errors
    /// [`Error::LengthMismatch`] when the number of positions differs from
    /// the receiver count, [`Error::TooFewReceivers`] for fewer than two
    /// receivers, [`Error::NonFiniteCoordinate`] for a NaN/infinite position,
    /// [`Error::HeadingUndetermined`] when the resultant is below `1e-6` per
    /// edge (receivers coincide or the estimates cancel).
    ///
    /// ```
    /// use usat::{Body, Pose};
    /// use nalgebra::Point3;
    /// let body = Body::paper();
    /// let pose = Pose::new(1.0, 2.0, 0.0, 3.0);
    /// let mut buf = [Point3::origin(); usat::geometry::MAX_RECEIVERS];
    /// let receivers = body.receiver_positions(&pose, &mut buf);
    /// let heading = body.heading_from_receivers(receivers)?;
    /// assert!((heading - 3.0).abs() < 1e-12);
    /// # Ok::<(), usat::Error>(())
    /// ```
    pub fn heading_from_receivers(&self, receivers: &[Point3<f64>]) -> Result<f64> {
        self.check_receivers(receivers)?;
        let n = self.count;
        let mut sum = Vector2::zeros();
        let mut used = 0usize;
        for j in 0..if n == 2 { 1 } else { n } {
            let k = (j + 1) % n;
            let world = receivers[j] - receivers[k];
            let body = self.offsets[j] - self.offsets[k];
            // An edge with no horizontal length has no direction to offer.
            if body.xy().norm_squared() < MIN_EDGE * MIN_EDGE
                || world.xy().norm_squared() < MIN_EDGE * MIN_EDGE
            {
                continue;
            }
            let psi_world = world.y.atan2(world.x);
            let psi_body = body.y.atan2(body.x);
            // Weight each edge estimate equally, as eq. 12 does.
            let estimate = psi_world - psi_body;
            sum += Vector2::new(estimate.cos(), estimate.sin());
            used += 1;
        }
        let resultant = sum.norm();
        if used == 0 || resultant.is_nan() || resultant < 1e-6 * used as f64 {
            return Err(Error::HeadingUndetermined { resultant });
        }
        Ok(wrap_angle(sum.y.atan2(sum.x)))
    }

    /// Pose from the world positions of the receivers (one fix per receiver,
    /// in body order): heading by [`heading_from_receivers`](Self::heading_from_receivers),
    /// reference point from the centroid of the fixes minus the rotated
    /// centroid of the body offsets (docs/maths.md §5: for the paper's rectangle,
    /// `P` is the centroid of the four receivers).
    ///
    /// # Errors
    /// As [`heading_from_receivers`](Self::heading_from_receivers).
    pub fn pose_from_receivers(&self, receivers: &[Point3<f64>]) -> Result<Pose> {
        let heading = self.heading_from_receivers(receivers)?;
        let n = self.count as f64;
        let world_centroid = receivers
            .iter()
            .fold(Vector3::zeros(), |acc, r| acc + r.coords)
            / n;
        let body_centroid = self
            .offsets()
            .iter()
            .fold(Vector3::zeros(), |acc, o| acc + o)
            / n;
        let rotated = Pose {
            position: Point3::origin(),
            heading,
        }
        .transform(&body_centroid);
        Ok(Pose {
            position: Point3::from(world_centroid - rotated.coords),
            heading,
        })
    }

    /// Pose by a least-squares rigid fit of the body offsets to the
    /// receiver fixes (2-D Procrustes about the vertical, height from the
    /// mean): the optimal heading for any layout with a horizontal baseline,
    /// weighting every receiver equally rather than every edge.
    ///
    /// # Errors
    /// As [`heading_from_receivers`](Self::heading_from_receivers);
    /// [`Error::HeadingUndetermined`] when the offsets or fixes have no
    /// horizontal spread.
    ///
    /// ```
    /// use usat::{Body, Pose};
    /// use nalgebra::{Point3, Vector3};
    /// let body = Body::from_offsets(&[
    ///     Vector3::new(0.2, 0.0, 0.0),
    ///     Vector3::new(-0.1, 0.15, 0.0),
    ///     Vector3::new(-0.1, -0.15, 0.0),
    /// ])?;
    /// let pose = Pose::new(2.0, 1.0, 0.0, -1.2);
    /// let mut buf = [Point3::origin(); usat::geometry::MAX_RECEIVERS];
    /// let fit = body.fit_pose(body.receiver_positions(&pose, &mut buf))?;
    /// assert!((fit.heading + 1.2).abs() < 1e-12 && (fit.position - pose.position).norm() < 1e-12);
    /// # Ok::<(), usat::Error>(())
    /// ```
    pub fn fit_pose(&self, receivers: &[Point3<f64>]) -> Result<Pose> {
        self.check_receivers(receivers)?;
        let n = self.count as f64;
        let world_mean = receivers.iter().fold(Vector3::zeros(), |a, r| a + r.coords) / n;
        let body_mean = self.offsets().iter().fold(Vector3::zeros(), |a, o| a + o) / n;
        // Σ b wᵀ over centred horizontal coordinates; the rotation angle that
        // maximises Σ wᵢ·R bᵢ is atan2(Σ b×w, Σ b·w).
        let (mut cross, mut dot, mut spread) = (0.0, 0.0, 0.0);
        for (r, o) in receivers.iter().zip(self.offsets()) {
            let w = (r.coords - world_mean).xy();
            let b = (o - body_mean).xy();
            cross += b.x * w.y - b.y * w.x;
            dot += b.x * w.x + b.y * w.y;
            spread += b.norm_squared();
        }
        let resultant = cross.hypot(dot);
        if !(spread > MIN_EDGE * MIN_EDGE && resultant > 1e-6 * spread) {
            return Err(Error::HeadingUndetermined { resultant });
        }
        let heading = wrap_angle(cross.atan2(dot));
        let rotated = Pose {
            position: Point3::origin(),
            heading,
        }
        .transform(&body_mean);
        Ok(Pose {
            position: Point3::from(world_mean - rotated.coords),
            heading,
        })
    }

    fn check_receivers(&self, receivers: &[Point3<f64>]) -> Result<()> {
        if receivers.len() != self.count {
            return Err(Error::LengthMismatch {
                expected: self.count,
                found: receivers.len(),
            });
        }
        if self.count < 2 {
            return Err(Error::TooFewReceivers {
                required: 2,
                found: self.count,
            });
        }
        if let Some(index) = receivers
            .iter()
            .position(|r| !r.coords.iter().all(|v| v.is_finite()))
        {
            return Err(Error::NonFiniteCoordinate { index });
        }
        Ok(())
    }
}

/// A body as written: its receivers' offsets, checked by
/// [`Body::from_offsets`] when read.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct BodyRecord {
    receivers: Vec<Vector3<f64>>,
}

#[cfg(feature = "serde")]
impl TryFrom<BodyRecord> for Body {
    type Error = Error;

    fn try_from(record: BodyRecord) -> Result<Self> {
        Body::from_offsets(&record.receivers)
    }
}

#[cfg(feature = "serde")]
impl From<Body> for BodyRecord {
    fn from(body: Body) -> Self {
        Self {
            receivers: body.offsets().to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use core::f64::consts::PI;

    #[test]
    fn receiver_one_matches_spec_test_vector() {
        // docs/maths.md §6.4: X = [1, 1, 0, π/4, …] gives R1 = (0.975251263, 0.398959236, 0).
        let body = Body::paper();
        let r1 = body.receiver_position(&Pose::new(1.0, 1.0, 0.0, PI / 4.0), 0);
        assert_relative_eq!(
            r1,
            Point3::new(0.975251263, 0.398959236, 0.0),
            epsilon = 1e-9
        );
    }

    #[test]
    fn receiver_four_has_corrected_y() {
        // Erratum E11: R4 y = y_P − W S_ψ + L C_ψ.
        let body = Body::paper();
        let r4 = body.receiver_position(&Pose::new(0.0, 0.0, 0.0, 0.0), 3);
        assert_relative_eq!(r4, Point3::new(-0.4425, 0.4075, 0.0), epsilon = 1e-15);
    }

    #[test]
    fn heading_round_trips_on_a_fine_grid() {
        let body = Body::paper();
        let mut buf = [Point3::origin(); MAX_RECEIVERS];
        for step in -1800..=1800 {
            let psi = f64::from(step) * 0.1_f64.to_radians();
            let pose = Pose::new(2.0, 3.0, 0.0, psi);
            let r = body.receiver_positions(&pose, &mut buf);
            let est = body.heading_from_receivers(r).unwrap();
            assert!(wrap_angle(est - psi).abs() < 1e-12, "psi {psi}: {est}");
        }
    }

    #[test]
    fn circular_mean_crosses_pi() {
        // docs/maths.md §4: estimates near ±180° must average near 180°, not 0.
        let body = Body::paper();
        let pose = Pose::new(0.0, 0.0, 0.0, 179.7_f64.to_radians());
        let mut buf = [Point3::origin(); MAX_RECEIVERS];
        let r = body.receiver_positions(&pose, &mut buf);
        let est = body.heading_from_receivers(r).unwrap();
        assert!((est.to_degrees() - 179.7).abs() < 1e-9);
    }

    #[test]
    fn coincident_receivers_are_an_error() {
        let body = Body::paper();
        let r = [Point3::origin(); 4];
        assert!(matches!(
            body.heading_from_receivers(&r),
            Err(Error::HeadingUndetermined { .. })
        ));
    }

    #[test]
    fn pose_from_offset_body_recovers_reference_point() {
        let body = Body::from_offsets(&[
            Vector3::new(0.5, 0.1, 0.2),
            Vector3::new(0.2, 0.3, 0.2),
            Vector3::new(-0.1, -0.2, 0.2),
        ])
        .unwrap();
        let pose = Pose::new(1.0, -2.0, 0.3, -2.5);
        let mut buf = [Point3::origin(); MAX_RECEIVERS];
        let r = body.receiver_positions(&pose, &mut buf);
        let est = body.pose_from_receivers(r).unwrap();
        assert_relative_eq!(est.position, pose.position, epsilon = 1e-12);
        assert_relative_eq!(est.heading, pose.heading, epsilon = 1e-12);
    }

    #[test]
    fn rigid_fit_agrees_with_edges_on_exact_data_and_averages_noise() {
        let body = Body::paper();
        let pose = Pose::new(3.0, 2.0, 0.1, 2.9);
        let mut buf = [Point3::origin(); MAX_RECEIVERS];
        let r = body.receiver_positions(&pose, &mut buf).to_vec();
        let fit = body.fit_pose(&r).unwrap();
        assert_relative_eq!(fit.heading, 2.9, epsilon = 1e-12);
        assert_relative_eq!(fit.position, pose.position, epsilon = 1e-12);
        // One fix off by 1 cm sideways: both methods move, both stay close.
        let mut noisy = r.clone();
        noisy[0].y += 0.01;
        let edges = body.heading_from_receivers(&noisy).unwrap();
        let fitted = body.fit_pose(&noisy).unwrap().heading;
        assert!(wrap_angle(edges - 2.9).abs() < 0.02 && wrap_angle(fitted - 2.9).abs() < 0.02);
        // A body with no horizontal spread has no heading.
        let mast = Body::from_offsets(&[Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.5)])
            .unwrap();
        let fixes = [Point3::new(1.0, 1.0, 0.0), Point3::new(1.0, 1.0, 0.5)];
        assert!(matches!(
            mast.fit_pose(&fixes),
            Err(Error::HeadingUndetermined { .. })
        ));
    }

    #[test]
    fn wrap_is_half_open() {
        assert_relative_eq!(wrap_angle(-PI), PI);
        assert_relative_eq!(wrap_angle(PI), PI);
        assert_relative_eq!(wrap_angle(0.25 + 4.0 * PI), 0.25, epsilon = 1e-12);
    }
}
