//! Speed of sound and the range equation (docs/maths.md §1).

use crate::error::{Error, Result};

/// Speed of sound in dry air at 0 °C, m/s (docs/maths.md §1.2).
pub const SPEED_OF_SOUND_0C: f64 = 331.3;

/// Speed of sound in dry air at `temperature_celsius` °C, m/s:
/// `c(T) = 331.3·sqrt(1 + T/273.15)` (docs/maths.md §1.2, ideal-gas
/// approximation; humidity adds up to ≈0.6 %, which a tracker's `α` absorbs).
///
/// # Errors
/// [`Error::InvalidTemperature`] when the temperature is not finite or is at or
/// below absolute zero.
///
/// ```
/// let c = usat::ranging::speed_of_sound(20.0)?;
/// assert!((c - 343.21).abs() < 0.01);
/// # Ok::<(), usat::Error>(())
/// ```
pub fn speed_of_sound(temperature_celsius: f64) -> Result<f64> {
    let ratio = 1.0 + temperature_celsius / 273.15;
    if !(temperature_celsius.is_finite() && ratio > 0.0) {
        return Err(Error::InvalidTemperature(temperature_celsius));
    }
    Ok(SPEED_OF_SOUND_0C * ratio.sqrt())
}

/// The absolute temperature, kelvin, of dry air in which sound travels at
/// `speed_of_sound` m/s: the inverse of [`speed_of_sound`],
/// `273.15·(c/331.3)²`.
///
/// ```
/// let c = usat::ranging::speed_of_sound(20.0)?;
/// assert!((usat::ranging::temperature_kelvin(c) - 293.15).abs() < 1e-9);
/// # Ok::<(), usat::Error>(())
/// ```
#[must_use]
pub fn temperature_kelvin(speed_of_sound: f64) -> f64 {
    273.15 * (speed_of_sound / SPEED_OF_SOUND_0C).powi(2)
}

/// The range equation `d = c·TOF + d0` (docs/maths.md eq. 1) for one
/// transmitter/receiver pair.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RangeEquation {
    /// Speed of sound, m/s.
    pub speed_of_sound: f64,
    /// Constant range offset `d0` of the pair, metres (acoustic vs geometric
    /// centre, detection group delay), found by calibration.
    pub offset: f64,
}

impl RangeEquation {
    /// A model with speed of sound `speed_of_sound` m/s and offset `offset` m.
    ///
    /// # Errors
    /// [`Error::InvalidSpeedOfSound`] for a non-finite or non-positive speed;
    /// [`Error::InvalidSetting`] for a non-finite offset.
    pub fn new(speed_of_sound: f64, offset: f64) -> Result<Self> {
        if !(speed_of_sound.is_finite() && speed_of_sound > 0.0) {
            return Err(Error::InvalidSpeedOfSound(speed_of_sound));
        }
        if !offset.is_finite() {
            return Err(Error::InvalidSetting {
                name: "offset",
                value: offset,
            });
        }
        Ok(Self {
            speed_of_sound,
            offset,
        })
    }

    /// A model for air at `temperature_celsius` °C with offset `offset` m.
    ///
    /// # Errors
    /// As [`speed_of_sound`] and [`RangeEquation::new`].
    pub fn at_temperature(temperature_celsius: f64, offset: f64) -> Result<Self> {
        Self::new(speed_of_sound(temperature_celsius)?, offset)
    }

    /// Range in metres from a time of flight in seconds.
    ///
    /// # Errors
    /// [`Error::InvalidTimeOfFlight`] for a NaN, infinite or negative time;
    /// [`Error::InvalidRange`] (index 0) when the resulting range is not positive.
    ///
    /// ```
    /// let model = usat::RangeEquation::new(343.0, 0.01)?;
    /// let d = model.range(0.01)?;
    /// assert!((d - 3.44).abs() < 1e-12);
    /// assert!((model.time_of_flight(d)? - 0.01).abs() < 1e-15);
    /// # Ok::<(), usat::Error>(())
    /// ```
    pub fn range(&self, time_of_flight: f64) -> Result<f64> {
        if !(time_of_flight.is_finite() && time_of_flight >= 0.0) {
            return Err(Error::InvalidTimeOfFlight(time_of_flight));
        }
        let d = self.speed_of_sound * time_of_flight + self.offset;
        check_range(0, d)?;
        Ok(d)
    }

    /// Time of flight in seconds that produces range `range` metres.
    ///
    /// # Errors
    /// [`Error::InvalidRange`] for a NaN, infinite or non-positive range;
    /// [`Error::InvalidTimeOfFlight`] when the range is shorter than the offset.
    pub fn time_of_flight(&self, range: f64) -> Result<f64> {
        check_range(0, range)?;
        let t = (range - self.offset) / self.speed_of_sound;
        if !(t >= 0.0 && t.is_finite()) {
            return Err(Error::InvalidTimeOfFlight(t));
        }
        Ok(t)
    }
}

/// Checks one range (docs/maths.md §1.1): it must be finite and positive.
///
/// # Errors
/// [`Error::InvalidRange`] carrying `index` and the value.
pub fn check_range(index: usize, range: f64) -> Result<()> {
    if range.is_finite() && range > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidRange {
            index,
            value: range,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn speed_of_sound_reference_points() {
        assert_relative_eq!(speed_of_sound(0.0).unwrap(), 331.3);
        assert_relative_eq!(speed_of_sound(20.0).unwrap(), 343.21, epsilon = 0.01);
        // Linearised slope ≈ 0.606 m/s per kelvin near 0 °C.
        let slope = (speed_of_sound(1.0).unwrap() - speed_of_sound(-1.0).unwrap()) / 2.0;
        assert_relative_eq!(slope, 0.606, epsilon = 1e-3);
    }

    #[test]
    fn invalid_temperatures_are_errors() {
        for t in [f64::NAN, f64::INFINITY, -273.15, -300.0] {
            assert!(speed_of_sound(t).is_err(), "{t}");
        }
    }

    #[test]
    fn bad_times_of_flight_are_errors() {
        let model = RangeEquation::new(343.0, 0.0).unwrap();
        assert_eq!(model.range(-1.0), Err(Error::InvalidTimeOfFlight(-1.0)));
        assert!(model.range(f64::NAN).is_err());
        assert!(model.range(0.0).is_err(), "zero range is invalid");
        let negative_offset = RangeEquation::new(343.0, -0.1).unwrap();
        assert!(negative_offset.range(1e-5).is_err());
        assert!(RangeEquation::new(0.0, 0.0).is_err());
        assert!(RangeEquation::new(343.0, f64::NAN).is_err());
    }
}
