//! Measurement events: what one transmitter firing produced.
//!
//! The same plain-data type comes from the simulator, from a log file and from
//! hardware; every estimator consumes it.

use crate::geometry::MAX_RECEIVERS;
use nalgebra::Point3;

/// One transmitter firing and the range each receiver measured from it.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MeasurementEvent {
    /// Emission time of the burst, seconds (the RF sync time).
    pub emitted_at: f64,
    /// Index of the firing transmitter in the layout's slice.
    pub transmitter: usize,
    /// Range per receiver in body order, metres; `None` where the arrival was
    /// missed. Only the first `receiver_count` entries are meaningful.
    pub ranges: [Option<f64>; MAX_RECEIVERS],
    /// Number of receivers on the body.
    pub receiver_count: usize,
}

impl MeasurementEvent {
    /// An event with no arrivals yet for `receiver_count` receivers.
    ///
    /// # Panics
    /// If `receiver_count > MAX_RECEIVERS`.
    #[must_use]
    pub fn new(emitted_at: f64, transmitter: usize, receiver_count: usize) -> Self {
        assert!(
            receiver_count <= MAX_RECEIVERS,
            "at most {MAX_RECEIVERS} receivers"
        );
        Self {
            emitted_at,
            transmitter,
            ranges: [None; MAX_RECEIVERS],
            receiver_count,
        }
    }

    /// The per-receiver ranges, metres (`None` = missed arrival).
    #[must_use]
    pub fn ranges(&self) -> &[Option<f64>] {
        &self.ranges[..self.receiver_count]
    }
}

/// A pose-level reading from a sensor other than the ultrasonic ranges:
/// the paper's "virtual sensors" (usat-math eq. 15) in simulation, odometry or
/// a compass on a real robot. Any field may be absent.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PoseReading {
    /// Position of the body reference point, metres.
    pub position: Option<Point3<f64>>,
    /// Heading, radians.
    pub heading: Option<f64>,
    /// Longitudinal speed, m/s.
    pub speed: Option<f64>,
}
