//! An absolute heading (a compass, a magnetometer, a heading from another
//! system): it reads ψ directly.

use super::{Jacobian, Measurement, MeasurementRow, StateView, Taken};
use crate::geometry::wrap_angle;
use crate::track::state_kind::StateKind;

/// A heading reading, radians, with its standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompassHeading {
    heading: f64,
    sigma: f64,
}

impl CompassHeading {
    /// A reading of `heading` (radians, counter-clockwise from +x) with
    /// standard deviation `sigma` (radians).
    #[must_use]
    pub fn new(heading: f64, sigma: f64) -> Self {
        Self { heading, sigma }
    }
}

impl Measurement for CompassHeading {
    fn row(&self, state: &StateView<'_>, _k: usize, _taken: Taken) -> Option<MeasurementRow> {
        let psi = state.slot(StateKind::Heading)?;
        Some(MeasurementRow {
            jacobian: Jacobian::Unit(psi),
            innovation: wrap_angle(self.heading - state.at(psi)),
            variance: self.sigma * self.sigma,
        })
    }
}
