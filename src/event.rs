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
    /// Standard deviation of each range, metres, when the ranging front end
    /// reports one (from its detector's quality figure); `None` makes an
    /// estimator use its configured range noise.
    pub range_sigmas: [Option<f64>; MAX_RECEIVERS],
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
            range_sigmas: [None; MAX_RECEIVERS],
        }
    }

    /// Standard deviation of receiver `j`'s range: the reported one if it is
    /// finite and positive, else `default` (metres).
    #[must_use]
    pub fn range_sigma(&self, j: usize, default: f64) -> f64 {
        self.range_sigmas
            .get(j)
            .copied()
            .flatten()
            .filter(|s| s.is_finite() && *s > 0.0)
            .unwrap_or(default)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reported_sigmas_override_the_default_only_when_valid() {
        let mut event = MeasurementEvent::new(0.0, 0, 4);
        event.range_sigmas[0] = Some(0.002);
        event.range_sigmas[1] = Some(f64::NAN);
        event.range_sigmas[2] = Some(-1.0);
        assert_eq!(event.range_sigma(0, 0.006), 0.002);
        assert_eq!(event.range_sigma(1, 0.006), 0.006);
        assert_eq!(event.range_sigma(2, 0.006), 0.006);
        assert_eq!(event.range_sigma(3, 0.006), 0.006);
        assert_eq!(event.range_sigma(99, 0.006), 0.006);
    }
}
