//! What each slot of the tight filter's state holds, named once: motion
//! models and sensors register their states by kind, and a measurement
//! finds the states it reads by kind, never by a name or a flag.

/// What a state holds. A filter's state has at most one slot of each kind
/// (pair biases, one per transmitter–receiver pair, are not kinds).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum StateKind {
    /// The body reference point's x, metres.
    X,
    /// Its y, metres.
    Y,
    /// Its z, metres.
    Z,
    /// The heading ψ, radians.
    Heading,
    /// α, the ratio of the true to the nominal propagation speed.
    Alpha,
    /// The speed along the course (forward), m/s.
    Speed,
    /// The body-frame lateral speed, m/s.
    LateralSpeed,
    /// The yaw rate, rad/s.
    YawRate,
    /// The sideslip angle between course and heading, radians.
    Sideslip,
    /// The longitudinal acceleration, m/s².
    Acceleration,
    /// A gyro's bias, rad/s.
    GyroBias,
    /// Wheel odometry's speed scale error (0.02: the wheels read 2 % fast).
    SpeedScale,
    /// Wheel odometry's yaw-rate scale error.
    YawRateScale,
    /// A barometer's height bias, metres.
    HeightBias,
    /// The range offset common to every pair, metres.
    RangeOffset,
}

impl StateKind {
    /// Every kind, in declaration order.
    pub const ALL: [Self; 15] = [
        Self::X,
        Self::Y,
        Self::Z,
        Self::Heading,
        Self::Alpha,
        Self::Speed,
        Self::LateralSpeed,
        Self::YawRate,
        Self::Sideslip,
        Self::Acceleration,
        Self::GyroBias,
        Self::SpeedScale,
        Self::YawRateScale,
        Self::HeightBias,
        Self::RangeOffset,
    ];

    /// The number of kinds.
    pub const COUNT: usize = Self::ALL.len();

    /// The kind's place in [`ALL`](Self::ALL).
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// A velocity: what a manoeuvre changes suddenly (the forward and the
    /// lateral speed).
    #[must_use]
    pub const fn is_velocity(self) -> bool {
        matches!(self, Self::Speed | Self::LateralSpeed)
    }

    /// An angle: differences are taken on the circle, values kept wrapped.
    #[must_use]
    pub const fn is_angle(self) -> bool {
        matches!(self, Self::Heading | Self::Sideslip)
    }

    /// Changes sign when time runs backwards: a rate of change of position
    /// or heading, and a gyro's bias (a backward pass negates the measured
    /// rate and the yaw rate alike). An acceleration keeps its sign
    /// (d²x/dt²), and so do a sideslip, a scale and a height bias.
    #[must_use]
    pub const fn reverses_in_time(self) -> bool {
        matches!(
            self,
            Self::Speed | Self::LateralSpeed | Self::YawRate | Self::GyroBias
        )
    }
}

/// Where each kind sits in one filter's state, looked up in one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct SlotTable {
    slots: [Option<u8>; StateKind::COUNT],
}

impl SlotTable {
    /// Records that `kind` sits at `slot`.
    pub fn register(&mut self, kind: StateKind, slot: usize) {
        debug_assert!(self.slots[kind.index()].is_none(), "{kind:?} twice");
        self.slots[kind.index()] = u8::try_from(slot).ok();
    }

    /// The slot of `kind`, if the state has one.
    #[inline(always)]
    #[must_use]
    pub fn slot(&self, kind: StateKind) -> Option<usize> {
        self.slots[kind.index()].map(usize::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_its_place() {
        for (i, kind) in StateKind::ALL.into_iter().enumerate() {
            assert_eq!(kind.index(), i);
        }
        let mut table = SlotTable::default();
        table.register(StateKind::GyroBias, 9);
        assert_eq!(table.slot(StateKind::GyroBias), Some(9));
        assert_eq!(table.slot(StateKind::HeightBias), None);
    }
}
