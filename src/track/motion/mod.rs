//! The tight filter's motion models, one file each, behind one trait.
//!
//! Every model's state begins with the five states all of them share,
//! `[x, y, z, ψ, α]` (slots [`X`] to [`ALPHA`]), followed by the model's own
//! states from slot [`FIRST_OWN`] on: the speed, and whatever else the model
//! moves by (yaw rate, lateral speed, sideslip, acceleration). Everything a
//! model knows lives in its file: its states ([`StateSlot`]: name, whether
//! it is an angle, whether it changes sign when time runs backwards, its
//! process noise and prior), its mean step and that step's Jacobian, of any
//! shape. Filters and smoothers ask the model, never a table kept elsewhere.
//!
//! Adding a model is one file implementing [`Motion`] and one line in the
//! [`models!`] list below, which declares the module and adds the model to
//! [`MotionModel`], the runtime choice a configuration or setup file makes.

mod turn;

use nalgebra::SVector;

use super::kalman::RowGroups;
use super::state_kind::StateKind;
pub(crate) use turn::{SinCos, rotate, small_turn, turn_by};

/// Slot of the body reference point's x, metres.
pub(crate) const X: usize = 0;
/// Slot of y, metres.
pub(crate) const Y: usize = 1;
/// Slot of z, metres.
pub(crate) const Z: usize = 2;
/// Slot of the heading ψ, radians.
pub(crate) const PSI: usize = 3;
/// Slot of α, the ratio of the true to the nominal propagation speed.
pub(crate) const ALPHA: usize = 4;
/// The first slot a model's own states take.
pub(crate) const FIRST_OWN: usize = 5;
/// The most states of its own a model may have: the filter's state sizes
/// are chosen for models of one to three own states.
pub(crate) const MAX_OWN_STATES: usize = 3;
/// The longest state without pair biases.
pub(crate) const MAX_MOTION_STATES: usize = FIRST_OWN + MAX_OWN_STATES;

/// The settings a motion model's states read: their process noise
/// densities and priors, handed in by the filter that runs the model (the
/// model never reads a filter's configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MotionSettings {
    /// Longitudinal acceleration noise density, m/s²/√Hz.
    pub acceleration_noise: f64,
    /// Yaw acceleration noise density, rad/s²/√Hz.
    pub yaw_acceleration_noise: f64,
    /// Random walk of a sideslip angle, rad/√s.
    pub sideslip_noise: f64,
    /// Prior standard deviation of the speed, m/s.
    pub speed_prior_sigma: f64,
    /// Prior standard deviation of a sideslip angle, radians.
    pub sideslip_prior_sigma: f64,
}

/// Where one non-zero entry of a motion step's Jacobian `I + E` sits:
/// `(row, column)` of `E`.
pub(crate) type JacobianSlot = (usize, usize);

/// A state a motion model adds to the shared five, and what filters and
/// smoothers need to know of it: whether it is an angle, reverses in time
/// or is a velocity the manoeuvre handling widens follows from its kind.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StateSlot {
    /// What it holds.
    pub kind: StateKind,
    /// Its name, as [`TightEkf::state_names`](super::TightEkf::state_names) reports it.
    pub name: &'static str,
    /// Its random-walk density from the settings, in its unit per √s.
    pub noise: fn(&MotionSettings) -> f64,
    /// Its prior standard deviation at initialisation, in its unit (the
    /// prior mean is zero).
    pub prior_sigma: fn(&MotionSettings) -> f64,
}

impl StateSlot {
    /// The speed along the course, m/s: every model's first own state.
    pub const SPEED: Self = Self {
        kind: StateKind::Speed,
        name: "speed",
        noise: |c| c.acceleration_noise,
        prior_sigma: |c| c.speed_prior_sigma,
    };
    /// The yaw rate, rad/s.
    pub const YAW_RATE: Self = Self {
        kind: StateKind::YawRate,
        name: "yaw_rate",
        noise: |c| c.yaw_acceleration_noise,
        prior_sigma: |_| 0.3,
    };
}

/// The outcome of one mean step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Step<const N: usize, J> {
    /// The stepped state (ψ not wrapped: the filter wraps it when it keeps
    /// the step).
    pub state: SVector<f64, N>,
    /// The values of `E`'s non-zero entries in the step's Jacobian `I + E`,
    /// in the order of [`Motion::JACOBIAN`].
    pub jacobian: J,
    /// `(sin, cos)` of the new heading.
    pub heading: SinCos,
}

/// A motion model of the tight filter: how the state moves in `dt` seconds.
pub(crate) trait Motion: Copy {
    /// The model's own states, from slot [`FIRST_OWN`] on; the first is
    /// always [`StateSlot::SPEED`].
    const STATES: &'static [StateSlot];

    /// Where the non-zero entries of `E` in each step's Jacobian `I + E`
    /// sit, grouped by row, at most four rows (as
    /// [`propagate_sparse`](super::kalman::propagate_sparse) needs). A
    /// constant, so the filter's loops over it unroll with fixed indices.
    const JACOBIAN: &'static [JacobianSlot];

    /// The row structure of [`JACOBIAN`](Self::JACOBIAN), worked out at
    /// compile time (which also checks it).
    const ROW_GROUPS: RowGroups = RowGroups::of(Self::JACOBIAN);

    /// The values of those entries: `[f64; JACOBIAN.len()]`, so a step
    /// allocates nothing.
    type Jacobian: AsRef<[f64]> + Copy;

    /// The mean step by `dt` seconds from `x`, whose heading has sine and
    /// cosine `heading` (carried by the filter, which keeps them in step
    /// with ψ more cheaply than a library `sin_cos`). `N` is at least
    /// `FIRST_OWN + STATES.len()`; later entries (pair biases) stay put.
    fn step<const N: usize>(
        &self,
        x: &SVector<f64, N>,
        heading: SinCos,
        dt: f64,
    ) -> Step<N, Self::Jacobian>;
}

/// Work generic over the motion model, done by [`MotionModel::visit`] with
/// the model the runtime choice names: the filter dispatches once per
/// firing, and everything below is compiled for that model.
pub(crate) trait MotionVisitor {
    /// What the work returns.
    type Output;
    /// Does the work with `model`.
    fn visit<M: Motion>(self, model: M) -> Self::Output;
}

/// Declares each model's module and builds [`MotionModel`] with one variant
/// per model, dispatching to the model's [`Motion`] implementation.
macro_rules! models {
    ($(
        $(#[$doc:meta])*
        $variant:ident = $module:ident::$model:ident, $name:literal $(, $default:ident)?;
    )*) => {
        $(mod $module;)*

        /// The motion model of [`TightEkf`](crate::TightEkf): a runtime
        /// choice. Every model shares the states `[x, y, z, ψ, α]` and adds
        /// its own, listed by [`MotionModel::state_names`].
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
        #[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
        #[non_exhaustive]
        pub enum MotionModel {
            $($(#[$doc])* $(#[$default])? $variant,)*
        }

        impl MotionModel {
            /// Every model, in declaration order.
            pub const ALL: &'static [MotionModel] = &[$(MotionModel::$variant,)*];

            /// The model's name in setup files and on the command line
            /// (kebab-case, e.g. `constant-turn-rate`).
            #[must_use]
            pub fn name(self) -> &'static str {
                match self {
                    $(MotionModel::$variant => $name,)*
                }
            }

            /// The model named `name` (as [`name`](Self::name) gives it).
            #[must_use]
            pub fn from_name(name: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|m| m.name() == name)
            }

            /// The model's own states (after the shared five).
            pub(crate) fn own_states(self) -> &'static [StateSlot] {
                match self {
                    $(MotionModel::$variant => <$module::$model as Motion>::STATES,)*
                }
            }

            /// Does `visitor`'s work with this model.
            #[inline(always)]
            pub(crate) fn visit<V: MotionVisitor>(self, visitor: V) -> V::Output {
                match self {
                    $(MotionModel::$variant => visitor.visit($module::$model),)*
                }
            }

            /// Steps `x` by `dt`, then hands the step, its Jacobian's
            /// slots and values to `then` (for tests).
            #[cfg(test)]
            pub(crate) fn step_with<const N: usize, R>(
                self,
                x: &SVector<f64, N>,
                heading: SinCos,
                dt: f64,
                then: impl FnOnce(SVector<f64, N>, (&[JacobianSlot], &[f64], RowGroups), SinCos) -> R,
            ) -> R {
                match self {
                    $(MotionModel::$variant => {
                        let step = $module::$model.step(x, heading, dt);
                        let jacobian = (
                            <$module::$model as Motion>::JACOBIAN,
                            step.jacobian.as_ref(),
                            <$module::$model as Motion>::ROW_GROUPS,
                        );
                        then(step.state, jacobian, step.heading)
                    })*
                }
            }
        }
    };
}

models! {
    /// The paper's model: a straight line at constant speed. The heading
    /// changes only through its random walk. Own state: speed.
    Straight = straight::Straight, "straight";
    /// Constant turn rate and speed (CTRV). Own states: speed, yaw rate.
    ConstantTurnRate = turn_rate::ConstantTurnRate, "constant-turn-rate", default;
    /// Velocity not tied to the heading (omnidirectional robots): own states
    /// the forward and the lateral body-frame velocity, m/s; the heading
    /// follows its random walk (`heading_noise`), the lateral velocity the
    /// acceleration noise.
    Holonomic = holonomic::Holonomic, "holonomic";
    /// Constant turn rate and speed along a course that differs from the
    /// heading by a slowly wandering sideslip angle β (pushed trolleys,
    /// skidding, crabbing): course = ψ + β. The heading then follows the
    /// well-observed direction of travel, and the receivers' geometry only
    /// has to pin the nearly constant β, which it does over the whole run
    /// rather than epoch by epoch. Own states: speed, yaw rate, β.
    Sideslip = sideslip::Sideslip, "sideslip";
    /// Constant turn rate and constant acceleration along the heading
    /// (CTRA): robots that speed up and slow down smoothly. Own states:
    /// speed, yaw rate, longitudinal acceleration (m/s², driven by a jerk
    /// noise of 1 m/s³/√Hz).
    ConstantAcceleration = acceleration::ConstantAcceleration, "constant-acceleration";
}

impl MotionModel {
    /// The length of the model's state: the shared five plus its own.
    #[must_use]
    pub fn state_len(self) -> usize {
        FIRST_OWN + self.own_states().len()
    }

    /// The names of the model's states, in slot order: `x`, `y`, `z`,
    /// `heading`, `alpha`, then the model's own (`speed` first).
    pub fn state_names(self) -> impl Iterator<Item = &'static str> {
        SHARED_NAMES
            .iter()
            .copied()
            .chain(self.own_states().iter().map(|s| s.name))
    }

    /// The slot of the state named `name`, if the model has one.
    #[must_use]
    pub fn slot(self, name: &str) -> Option<usize> {
        self.state_names().position(|n| n == name)
    }
}

/// The names of the five shared states.
const SHARED_NAMES: [&str; FIRST_OWN] = ["x", "y", "z", "heading", "alpha"];

/// `row · (I + E)`: a measurement row taken at the stepped state, chained
/// back through the step's Jacobian (entries at `slots`, of `values`).
#[inline(always)]
pub(crate) fn chain_row<const N: usize>(
    row: &mut SVector<f64, N>,
    slots: &[JacobianSlot],
    values: &[f64],
) {
    let taken = *row;
    for (&(r, c), v) in slots.iter().zip(values) {
        row[c] += taken[r] * v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::kalman::propagate_sparse;
    use approx::assert_relative_eq;
    use nalgebra::SMatrix;

    /// The Jacobian of `model`'s step against central differences,
    /// the in-place propagation against the dense `A P Aᵀ`, and the chained
    /// row against the chain rule, at `x0` (padded with zeros to N).
    pub(super) fn check_jacobian<const N: usize>(model: MotionModel, x0: SVector<f64, N>) {
        let dt = 0.04;
        let step =
            |x: &SVector<f64, N>| model.step_with(x, x[PSI].sin_cos(), dt, |next, _, _| next);
        let mut numeric = SMatrix::<f64, N, N>::zeros();
        for k in 0..N {
            let h = 1e-6;
            let (mut up, mut down) = (x0, x0);
            up[k] += h;
            down[k] -= h;
            numeric.set_column(k, &((step(&up) - step(&down)) / (2.0 * h)));
        }
        let (slots, values, groups) =
            model.step_with(&x0, x0[PSI].sin_cos(), dt, |_, (s, v, g), _| {
                (s.to_vec(), v.to_vec(), g)
            });
        assert_eq!(slots.len(), values.len());
        let mut a = SMatrix::<f64, N, N>::identity();
        for (&(r, c), v) in slots.iter().zip(&values) {
            a[(r, c)] += v;
        }
        assert_relative_eq!(a, numeric, epsilon = 1e-8);
        let l = SMatrix::<f64, N, N>::from_fn(|i, j| ((i * 3 + j * 5) % 7) as f64 * 0.1);
        let p0 = l * l.transpose() + SMatrix::<f64, N, N>::identity();
        let mut p = p0;
        propagate_sparse(&mut p, &slots, &values, &groups);
        assert_relative_eq!(p, a * p0 * a.transpose(), epsilon = 1e-12);
        assert_eq!(p, p.transpose());
        let row = SVector::<f64, N>::from_fn(|i, _| 0.3 + i as f64 * 0.1);
        let mut chained = row;
        chain_row(&mut chained, &slots, &values);
        assert_relative_eq!(chained, (row.transpose() * a).transpose(), epsilon = 1e-12);
        // The heading it reports is that of the stepped ψ.
        let (s, c) = model.step_with(&x0, x0[PSI].sin_cos(), dt, |next, _, h| {
            assert_relative_eq!(h.0, next[PSI].sin(), epsilon = 1e-14);
            h
        });
        assert_relative_eq!(s * s + c * c, 1.0, epsilon = 1e-14);
    }

    /// A state of `N` entries for `model`: the shared five, the model's own,
    /// then zeros.
    pub(super) fn state<const N: usize>(own: &[f64]) -> SVector<f64, N> {
        let shared = [1.0, 2.0, 0.3, 0.7, 1.002];
        SVector::from_fn(|i, _| {
            shared
                .get(i)
                .or_else(|| own.get(i - FIRST_OWN))
                .copied()
                .unwrap_or(0.0)
        })
    }

    #[test]
    fn every_model_starts_with_the_speed_and_fits_the_state_sizes() {
        for &model in MotionModel::ALL {
            let own = model.own_states();
            assert_eq!(own[0].name, "speed", "{model:?}");
            assert!(own.len() <= MAX_OWN_STATES, "{model:?}");
            assert_eq!(model.slot("speed"), Some(FIRST_OWN));
            assert_eq!(model.slot("heading"), Some(PSI));
            let names: Vec<_> = model.state_names().collect();
            assert_eq!(names.len(), model.state_len());
            assert_eq!(MotionModel::from_name(model.name()), Some(model));
        }
    }

    #[test]
    fn every_jacobian_matches_its_step_with_biases_after_it() {
        // Trailing states (pair biases) must be left alone.
        let own = [0.8, 0.5, 0.2];
        for &model in MotionModel::ALL {
            check_jacobian::<10>(model, state(&own[..model.own_states().len()]));
        }
    }
}
