//! The paper's filter state `X = [x, y, z, ψ, α, v]` (eq. 17) and its
//! prediction, and the running mean of the fixes it starts from.

use nalgebra::{Matrix4, Matrix6, Point3, Vector3, Vector6};

use super::config::PaperEkfConfig;
use crate::estimator::PoseEstimate;
use crate::geometry::{Pose, wrap_angle};
use crate::track::kalman::{RowGroups, propagate_sparse};
use crate::track::state_kind::{SlotTable, StateKind};

/// Where the motion step's Jacobian (eq. 26) differs from the identity:
/// x and y by heading and speed.
const JACOBIAN: [(usize, usize); 4] = [(0, 3), (0, 5), (1, 3), (1, 5)];
/// Its row structure.
const ROW_GROUPS: RowGroups = RowGroups::of(&JACOBIAN);
/// Running mean and variance of the stationary fixes (Welford).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct StationaryFixes {
    pub count: usize,
    pub mean: Vector3<f64>,
    pub m2: Vector3<f64>,
    pub heading_ref: f64,
    pub heading_mean: f64,
    pub heading_m2: f64,
}
impl StationaryFixes {
    pub(super) fn add(&mut self, pose: &Pose) {
        if self.count == 0 {
            self.heading_ref = pose.heading;
        }
        self.count += 1;
        let n = self.count as f64;
        let delta = pose.position.coords - self.mean;
        self.mean += delta / n;
        self.m2 += delta.component_mul(&(pose.position.coords - self.mean));
        // Headings relative to the first one, so the mean never straddles ±π.
        let h = wrap_angle(pose.heading - self.heading_ref);
        let dh = h - self.heading_mean;
        self.heading_mean += dh / n;
        self.heading_m2 += dh * (h - self.heading_mean);
    }
}
/// The filter's state `X = [x, y, z, ψ, α, v]` (eq. 17) and covariance.
#[derive(Debug, Clone, Copy)]
pub(super) struct FilterState {
    pub x: Vector6<f64>,
    pub p: Matrix6<f64>,
    pub time: f64,
}

impl FilterState {
    /// The pose part of the state.
    pub(super) fn pose(&self) -> PoseEstimate {
        let s = self;
        PoseEstimate {
            time: s.time,
            pose: Pose {
                position: Point3::new(s.x[0], s.x[1], s.x[2]),
                heading: s.x[3],
            },
            covariance: Some(Matrix4::from(s.p.fixed_view::<4, 4>(0, 0))),
        }
    }
    /// Predict (eqs. 17, 25, 26): `X ← f(X)`, `P ← A P Aᵀ + Q`.
    pub(super) fn predict(&mut self, dt: f64, config: &PaperEkfConfig) {
        let state = self;
        let x = &mut state.x;
        let (s, c) = x[3].sin_cos();
        let v = x[5];
        // Eq. 26 at X̂(k|k), before the state moves: the identity plus these.
        let jacobian = [-v * s * dt, c * dt, v * c * dt, s * dt];
        x[0] += v * c * dt;
        x[1] += v * s * dt;
        let q = &config.process;
        let scale = dt / config.firing_interval;
        let q_diag = [
            q.position.powi(2),
            q.position.powi(2),
            q.position.powi(2),
            q.heading.powi(2),
            q.alpha.powi(2),
            q.speed.powi(2),
        ];
        propagate_sparse(&mut state.p, &JACOBIAN, &jacobian, &ROW_GROUPS);
        for (k, qk) in q_diag.iter().enumerate() {
            state.p[(k, k)] += qk * scale;
        }
        state.time += dt;
    }
}

/// Where each kind of state sits in `X = [x, y, z, ψ, α, v]`, for the
/// measurements the paper's filter shares with the tight one.
pub(super) fn slots() -> SlotTable {
    let mut slots = SlotTable::default();
    for (slot, kind) in [
        StateKind::X,
        StateKind::Y,
        StateKind::Z,
        StateKind::Heading,
        StateKind::Alpha,
        StateKind::Speed,
    ]
    .into_iter()
    .enumerate()
    {
        slots.register(kind, slot);
    }
    slots
}
