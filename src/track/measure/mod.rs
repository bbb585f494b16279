//! Measurements of the tight filter's state, one kind a file.
//!
//! A [`Measurement`] forms its rows: for each scalar it measures, the
//! slots it reads and their weights (the Jacobian `∂h/∂x`, one or two
//! entries), the innovation `z − h(x̂)` and the noise variance. It finds
//! the slots it reads by [`StateKind`], through a [`StateView`]. The
//! filter does the rest, alike for every kind: the prediction to the
//! measurement's time, the gate, the scalar update, the retry of a refused
//! row as a manoeuvre where the measurement says which rate changed, and
//! the rollback of a measurement that fails.
//!
//! - [`GyroRate`]: a gyro's yaw rate, plus its bias state;
//! - [`WheelOdometry`]: wheel speed and yaw rate, each with a scale error;
//! - [`CompassHeading`]: an absolute heading;
//! - [`BarometricHeight`]: a height, plus a slowly drifting bias.
//!
//! The range (`range`: lever arm, `α`, the pair's bias, the reception
//! time) is a unit of its own here; its rows, dense and chained through the
//! motion between a firing's arrivals, are fused on the filter's firing
//! path rather than through the trait.
//!
//! A measurement defined outside the crate is fused with
//! [`TightEkf::fuse_measurement`](crate::TightEkf::fuse_measurement):
//!
//! ```
//! use usat::track::measure::{Jacobian, Measurement, MeasurementRow, StateView, Taken};
//! use usat::track::StateKind;
//!
//! /// A speed read off a treadmill's belt, m/s.
//! struct BeltSpeed(f64);
//!
//! impl Measurement for BeltSpeed {
//!     fn row(&self, state: &StateView<'_>, _row: usize, _taken: Taken) -> Option<MeasurementRow> {
//!         let v = state.slot(StateKind::Speed)?;
//!         Some(MeasurementRow {
//!             jacobian: Jacobian::Unit(v),
//!             innovation: self.0 - state.at(v),
//!             variance: 0.01 * 0.01,
//!         })
//!     }
//! }
//! ```

mod barometer;
mod compass;
mod gyro;
mod odometry;
pub(crate) mod range;
pub(crate) mod range_noise;

pub use barometer::{BarometerSettings, BarometricHeight};
pub use compass::CompassHeading;
pub use gyro::{GyroRate, GyroSettings};
pub use odometry::{OdometrySettings, WheelOdometry};
pub use range::RangeOffsetSettings;
pub use range_noise::NoiseLearning;

use crate::track::state_kind::{SlotTable, StateKind};

/// The most rows one measurement has.
pub const MAX_ROWS: usize = 2;

/// The filter's state as a measurement reads it: values by slot, and the
/// slot of each [`StateKind`] the state has.
#[derive(Debug, Clone, Copy)]
pub struct StateView<'a> {
    values: &'a [f64],
    slots: &'a SlotTable,
}

impl<'a> StateView<'a> {
    /// A view of `values`, whose kinds sit as `slots` says.
    pub(crate) fn new(values: &'a [f64], slots: &'a SlotTable) -> Self {
        Self { values, slots }
    }

    /// The slot of `kind`; `None` if the state has no such state.
    #[inline(always)]
    #[must_use]
    pub fn slot(&self, kind: StateKind) -> Option<usize> {
        self.slots.slot(kind)
    }

    /// The value in `slot` (as [`slot`](Self::slot) gives it), in its unit.
    ///
    /// # Panics
    /// For a slot beyond the state.
    #[inline(always)]
    #[must_use]
    pub fn at(&self, slot: usize) -> f64 {
        self.values[slot]
    }

    /// The value of `kind`, if the state has it.
    #[must_use]
    pub fn value(&self, kind: StateKind) -> Option<f64> {
        self.slot(kind).map(|k| self.values[k])
    }

    /// The number of slots.
    #[must_use]
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether the state has no slots (never, for a running filter).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

/// A row's Jacobian `∂h/∂x`: the few slots it reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Jacobian {
    /// Reads one slot with weight 1 (a compass reads the heading).
    Unit(usize),
    /// Reads two distinct slots, `(slot, weight)` each (a rate sensor
    /// reads a rate and its bias or scale).
    Pair((usize, f64), (usize, f64)),
}

/// One scalar row of a measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementRow {
    /// Which slots the row reads, and how.
    pub jacobian: Jacobian,
    /// `z − h(x̂)`, in the measurement's unit (an angle wrapped).
    pub innovation: f64,
    /// The noise variance, in the unit squared; positive.
    pub variance: f64,
}

/// How a row is fused: as measured, or, refused at the gate and tried
/// again with a rate widened (see [`Measurement::manoeuvre`]), as a
/// manoeuvre.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Taken {
    /// The first try.
    AsMeasured,
    /// The retry after a manoeuvre widened the rate the row measures.
    AsManoeuvre,
}

/// What a row refused at the gate says of the motion: the rate it
/// measures changed since the filter last saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Manoeuvre {
    /// The speed changed at some moment of the last `interval` seconds
    /// (the time between the sensor's readings): the filter widens the
    /// speed, and moves the position by what the change ran.
    Speed {
        /// Seconds.
        interval: f64,
    },
    /// The yaw rate changed: the filter widens it.
    YawRate,
}

/// A measurement of the tight filter's state (docs/maths.md §10.5f).
pub trait Measurement {
    /// How many scalar rows the measurement has, at most [`MAX_ROWS`]. Two
    /// rows are fused in one update.
    fn rows(&self) -> usize {
        1
    }

    /// Row `k` at `state`; `None` where the state lacks what the row reads
    /// (odometry's yaw rate beside a model without one).
    fn row(&self, state: &StateView<'_>, k: usize, taken: Taken) -> Option<MeasurementRow>;

    /// What row `k`, refused at the gate, says of the motion; `None` (the
    /// default): a refused row is dropped.
    fn manoeuvre(&self, k: usize) -> Option<Manoeuvre> {
        let _ = k;
        None
    }

    /// Whether the measurement shows the body moving, which ends a hold
    /// at rest (wheels turning).
    fn shows_motion(&self) -> bool {
        false
    }
}

/// A state a sensor adds to the filter's, after the motion model's: its
/// kind, name, prior and random walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SensorState {
    pub kind: StateKind,
    /// As [`TightEkf::state_names`](crate::TightEkf::state_names) reports it.
    pub name: &'static str,
    /// Prior variance (zero mean).
    pub prior: f64,
    /// Random-walk density, variance per second.
    pub density: f64,
    /// A bound on the mean, if the state's linearisation can run it away
    /// (see [`WheelOdometry`]).
    pub bound: Option<f64>,
}
