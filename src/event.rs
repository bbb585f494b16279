//! Measurement events: what one transmitter firing produced.
//!
//! The same plain-data type comes from the simulator, from a log file and from
//! hardware; every estimator consumes it. An event is valid by construction:
//! its time is finite, it has at most [`MAX_RECEIVERS`] receivers, and every
//! range it holds is finite and positive (with a finite, positive σ if it
//! has one), so no estimator checks those again.

use crate::error::{Error, Result};
use crate::geometry::MAX_RECEIVERS;
use nalgebra::Point3;

/// One receiver's range from a firing, and its standard deviation when the
/// ranging front end reports one.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "(f64, Option<f64>)", into = "(f64, Option<f64>)")
)]
pub struct Arrival {
    range: f64,
    sigma: Option<f64>,
}

impl Arrival {
    /// An arrival of `range` metres with standard deviation `sigma`, if the
    /// front end reports one.
    ///
    /// # Errors
    /// [`Error::InvalidRange`] unless the range is finite and positive;
    /// [`Error::InvalidRangeSigma`] unless σ is.
    pub fn new(range: f64, sigma: Option<f64>) -> Result<Self> {
        crate::ranging::check_range(0, range)?;
        if let Some(value) = sigma.filter(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::InvalidRangeSigma { index: 0, value });
        }
        Ok(Self { range, sigma })
    }

    /// The range, metres: finite and positive.
    #[must_use]
    pub fn range(&self) -> f64 {
        self.range
    }

    /// The range's standard deviation, metres (finite and positive), if the
    /// front end reported one; `None` makes an estimator use its configured
    /// range noise.
    #[must_use]
    pub fn sigma(&self) -> Option<f64> {
        self.sigma
    }
}

/// One transmitter firing and the range each receiver measured from it.
///
/// ```
/// use usat::MeasurementEvent;
/// let mut event = MeasurementEvent::new(0.05, 2, 4)?;
/// event.set_range(0, 3.21)?;
/// event.set_range_with_sigma(1, 3.18, 0.004)?;
/// assert_eq!(event.ranges(), &[Some(3.21), Some(3.18), None, None]);
/// assert!(event.set_range(2, f64::NAN).is_err());
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(
    feature = "serde",
    serde(try_from = "EventRecord", into = "EventRecord")
)]
pub struct MeasurementEvent {
    emitted_at: f64,
    transmitter: usize,
    receiver_count: usize,
    ranges: [Option<f64>; MAX_RECEIVERS],
    range_sigmas: [Option<f64>; MAX_RECEIVERS],
}

impl MeasurementEvent {
    /// An event with no arrivals yet: transmitter `transmitter` (its index
    /// in the layout) fired at `emitted_at` seconds (the RF sync time), heard
    /// by a body of `receiver_count` receivers.
    ///
    /// # Errors
    /// [`Error::InvalidEventTime`] for a non-finite time;
    /// [`Error::TooManyReceivers`] above [`MAX_RECEIVERS`].
    pub fn new(emitted_at: f64, transmitter: usize, receiver_count: usize) -> Result<Self> {
        if !emitted_at.is_finite() {
            return Err(Error::InvalidEventTime(emitted_at));
        }
        if receiver_count > MAX_RECEIVERS {
            return Err(Error::TooManyReceivers {
                max: MAX_RECEIVERS,
                found: receiver_count,
            });
        }
        Ok(Self {
            emitted_at,
            transmitter,
            receiver_count,
            ranges: [None; MAX_RECEIVERS],
            range_sigmas: [None; MAX_RECEIVERS],
        })
    }

    /// Sets receiver `receiver`'s range, metres, with no σ of its own.
    ///
    /// # Errors
    /// [`Error::UnknownReceiver`] for an index past the body's receivers;
    /// [`Error::InvalidRange`] for a range that is not finite and positive.
    pub fn set_range(&mut self, receiver: usize, range: f64) -> Result<()> {
        self.set(receiver, range, None)
    }

    /// Sets receiver `receiver`'s range and its standard deviation, metres.
    ///
    /// # Errors
    /// As [`set_range`](Self::set_range); [`Error::InvalidRangeSigma`] for
    /// a σ that is not finite and positive.
    pub fn set_range_with_sigma(&mut self, receiver: usize, range: f64, sigma: f64) -> Result<()> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(Error::InvalidRangeSigma {
                index: receiver,
                value: sigma,
            });
        }
        self.set(receiver, range, Some(sigma))
    }

    /// Removes receiver `receiver`'s range (a missed arrival); an index past
    /// the body's receivers is ignored.
    pub fn clear_range(&mut self, receiver: usize) {
        if receiver < self.receiver_count {
            self.ranges[receiver] = None;
            self.range_sigmas[receiver] = None;
        }
    }

    fn set(&mut self, receiver: usize, range: f64, sigma: Option<f64>) -> Result<()> {
        if receiver >= self.receiver_count {
            return Err(Error::UnknownReceiver(receiver));
        }
        if !(range.is_finite() && range > 0.0) {
            return Err(Error::InvalidRange {
                index: receiver,
                value: range,
            });
        }
        self.ranges[receiver] = Some(range);
        self.range_sigmas[receiver] = sigma;
        Ok(())
    }

    /// Emission time of the burst, seconds (the RF sync time).
    #[must_use]
    pub fn emitted_at(&self) -> f64 {
        self.emitted_at
    }

    /// Index of the firing transmitter in the layout's slice.
    #[must_use]
    pub fn transmitter(&self) -> usize {
        self.transmitter
    }

    /// Number of receivers on the body.
    #[must_use]
    pub fn receiver_count(&self) -> usize {
        self.receiver_count
    }

    /// Receiver `receiver`'s arrival, if it heard the firing.
    #[must_use]
    pub fn arrival(&self, receiver: usize) -> Option<Arrival> {
        let range = self.ranges().get(receiver).copied().flatten()?;
        Some(Arrival {
            range,
            sigma: self.range_sigmas[receiver],
        })
    }

    /// Standard deviation of receiver `j`'s range: the reported one if there
    /// is one, else `default` (metres).
    #[must_use]
    pub fn range_sigma(&self, j: usize, default: f64) -> f64 {
        self.range_sigmas
            .get(j)
            .copied()
            .flatten()
            .unwrap_or(default)
    }

    /// Whether no receiver heard the firing: the event holds no range.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.ranges().iter().all(Option::is_none)
    }

    /// The per-receiver ranges, metres (`None` = missed arrival), each
    /// finite and positive.
    #[must_use]
    pub fn ranges(&self) -> &[Option<f64>] {
        &self.ranges[..self.receiver_count]
    }

    /// The same event emitted at `-emitted_at`: a backward pass's view,
    /// in which time runs the other way.
    pub(crate) fn time_reversed(&self) -> Self {
        Self {
            emitted_at: -self.emitted_at,
            ..*self
        }
    }
}

#[cfg(feature = "serde")]
impl TryFrom<(f64, Option<f64>)> for Arrival {
    type Error = Error;

    fn try_from((range, sigma): (f64, Option<f64>)) -> Result<Self> {
        Self::new(range, sigma)
    }
}

#[cfg(feature = "serde")]
impl From<Arrival> for (f64, Option<f64>) {
    fn from(arrival: Arrival) -> Self {
        (arrival.range, arrival.sigma)
    }
}

/// The serialised form of a [`MeasurementEvent`], checked when read back.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct EventRecord {
    emitted_at: f64,
    transmitter: usize,
    /// One entry per receiver: its range and σ, if heard.
    arrivals: Vec<Option<(f64, Option<f64>)>>,
}

#[cfg(feature = "serde")]
impl TryFrom<EventRecord> for MeasurementEvent {
    type Error = Error;

    fn try_from(record: EventRecord) -> Result<Self> {
        let mut event = Self::new(record.emitted_at, record.transmitter, record.arrivals.len())?;
        for (j, arrival) in record.arrivals.into_iter().enumerate() {
            match arrival {
                Some((range, Some(sigma))) => event.set_range_with_sigma(j, range, sigma)?,
                Some((range, None)) => event.set_range(j, range)?,
                None => {}
            }
        }
        Ok(event)
    }
}

#[cfg(feature = "serde")]
impl From<MeasurementEvent> for EventRecord {
    fn from(event: MeasurementEvent) -> Self {
        Self {
            emitted_at: event.emitted_at,
            transmitter: event.transmitter,
            arrivals: (0..event.receiver_count)
                .map(|j| event.arrival(j).map(|a| (a.range, a.sigma)))
                .collect(),
        }
    }
}

/// A pose-level reading from a sensor other than the ultrasonic ranges:
/// the paper's "virtual sensors" (docs/maths.md eq. 15) in simulation, odometry or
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
    fn reported_sigmas_override_the_default() {
        let mut event = MeasurementEvent::new(0.0, 0, 4).unwrap();
        event.set_range_with_sigma(0, 2.0, 0.002).unwrap();
        event.set_range(1, 2.0).unwrap();
        assert_eq!(event.range_sigma(0, 0.006), 0.002);
        assert_eq!(event.range_sigma(1, 0.006), 0.006);
        assert_eq!(event.range_sigma(3, 0.006), 0.006);
        assert_eq!(event.range_sigma(99, 0.006), 0.006);
        assert_eq!(event.arrival(0).unwrap().sigma(), Some(0.002));
        assert_eq!(event.arrival(1).unwrap().range(), 2.0);
        assert_eq!(event.arrival(2), None);
    }

    #[test]
    fn invalid_input_is_refused_when_the_event_is_built() {
        assert!(matches!(
            MeasurementEvent::new(f64::NAN, 0, 4),
            Err(Error::InvalidEventTime(t)) if t.is_nan()
        ));
        assert!(matches!(
            MeasurementEvent::new(f64::INFINITY, 0, 4),
            Err(Error::InvalidEventTime(_))
        ));
        assert!(matches!(
            MeasurementEvent::new(0.0, 0, MAX_RECEIVERS + 1),
            Err(Error::TooManyReceivers { .. })
        ));
        let mut event = MeasurementEvent::new(0.0, 0, 2).unwrap();
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                event.set_range(0, bad),
                Err(Error::InvalidRange { index: 0, .. })
            ));
        }
        assert_eq!(event.set_range(2, 1.0), Err(Error::UnknownReceiver(2)));
        for bad in [0.0, -1.0, f64::NAN] {
            assert!(matches!(
                event.set_range_with_sigma(1, 1.0, bad),
                Err(Error::InvalidRangeSigma { index: 1, .. })
            ));
        }
        assert_eq!(event.ranges(), &[None, None], "nothing set by a refusal");
        event.set_range(1, 1.5).unwrap();
        event.clear_range(1);
        assert_eq!(event.ranges(), &[None, None]);
    }
}
