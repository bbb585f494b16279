//! The kinds of input, for asking an estimator which it fuses.

/// The kind of an [`Input`](super::Input), for asking an estimator which it fuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum InputKind {
    /// [`Input::Ranges`](super::Input::Ranges).
    Ranges,
    /// [`Input::Odometry`](super::Input::Odometry).
    Odometry,
    /// [`Input::Gyro`](super::Input::Gyro).
    Gyro,
    /// [`Input::Heading`](super::Input::Heading).
    Heading,
    /// [`Input::Height`](super::Input::Height).
    Height,
    /// [`Input::Pose`](super::Input::Pose).
    Pose,
}

impl std::fmt::Display for InputKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Ranges => "ranges",
            Self::Odometry => "odometry",
            Self::Gyro => "gyro",
            Self::Heading => "heading",
            Self::Height => "height",
            Self::Pose => "pose reading",
        })
    }
}
