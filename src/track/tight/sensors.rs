//! The robot's own sensors in the tight filter: which states they add
//! (after the motion model's, in the order below) and where every kind of
//! state sits. What each sensor measures, and its settings, are in its
//! file under [`measure`](crate::track::measure).
//!
//! Sensors are fused as measurements of the motion state, not as control
//! inputs that drive it: a sensor that drops out or lags costs nothing (the
//! model carries on), each sensor's errors are states estimated from the
//! ranges, a wild reading is gated like a range, and sensors of any rates
//! mix without resampling.

use crate::error::{Error, Result};
use crate::track::measure::range::RangeOffsetSettings;
use crate::track::measure::{BarometerSettings, GyroSettings, OdometrySettings, SensorState};
use crate::track::motion::{ALPHA, FIRST_OWN, MotionModel, PSI, X, Y, Z};
use crate::track::state_kind::{SlotTable, StateKind};

/// The most sensor states a filter carries: a gyro bias, two odometry
/// scales, a barometer's bias, and the ranges' common offset.
pub(crate) const MAX_SENSOR_STATES: usize = 5;

/// The sensors a filter is configured with.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Sensors<'a> {
    pub gyro: Option<&'a GyroSettings>,
    pub odometry: Option<&'a OdometrySettings>,
    pub barometer: Option<&'a BarometerSettings>,
    /// The ranges' common offset (a state of the ranges, not of a sensor
    /// of the robot's, but kept alike).
    pub range_offset: Option<&'a RangeOffsetSettings>,
}

/// One sensor state, at its slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SlottedState {
    pub slot: usize,
    pub state: SensorState,
}

/// Where the states of a filter's motion model and sensors sit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StateLayout {
    /// The slot of each kind of state.
    pub slots: SlotTable,
    /// The sensor states, in slot order.
    pub sensor_states: [Option<SlottedState>; MAX_SENSOR_STATES],
    /// How many sensor states there are.
    pub count: usize,
}

impl StateLayout {
    /// The layout of `motion`'s states and then the `sensors`' states.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a gyro on a motion model without a yaw
    /// rate (a gyro measures nothing such a model has).
    pub fn of(motion: MotionModel, sensors: Sensors<'_>) -> Result<Self> {
        let mut slots = SlotTable::default();
        for (slot, kind) in [
            (X, StateKind::X),
            (Y, StateKind::Y),
            (Z, StateKind::Z),
            (PSI, StateKind::Heading),
            (ALPHA, StateKind::Alpha),
        ] {
            slots.register(kind, slot);
        }
        for (i, own) in motion.own_states().iter().enumerate() {
            slots.register(own.kind, FIRST_OWN + i);
        }
        let yaw_rate = slots.slot(StateKind::YawRate).is_some();
        if sensors.gyro.is_some() && !yaw_rate {
            return Err(Error::InvalidSetting {
                name: "gyro: the motion model has no yaw rate (use constant-turn-rate)",
                value: f64::NAN,
            });
        }
        // The sensors' states, one line a sensor.
        let [speed_scale, yaw_rate_scale] = sensors
            .odometry
            .map_or([None, None], |o| o.states(yaw_rate));
        let wanted = [
            sensors.gyro.map(GyroSettings::state),
            speed_scale,
            yaw_rate_scale,
            sensors.barometer.map(BarometerSettings::state),
            sensors.range_offset.map(RangeOffsetSettings::state),
        ];
        let mut sensor_states = [None; MAX_SENSOR_STATES];
        let mut count = 0;
        for state in wanted.into_iter().flatten() {
            let slot = motion.state_len() + count;
            slots.register(state.kind, slot);
            sensor_states[count] = Some(SlottedState { slot, state });
            count += 1;
        }
        Ok(Self {
            slots,
            sensor_states,
            count,
        })
    }

    /// The sensor states.
    pub fn sensor_states(&self) -> impl Iterator<Item = &SlottedState> + Clone {
        self.sensor_states.iter().flatten()
    }

    /// The sensor state at `slot`, if there is one.
    pub fn sensor_state_at(&self, slot: usize) -> Option<&SlottedState> {
        self.sensor_states().find(|s| s.slot == slot)
    }
}
