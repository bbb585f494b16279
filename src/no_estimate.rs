//! Why an estimator has no estimate: the reason it reports, and the
//! payload of [`Error::NoEstimate`](crate::Error::NoEstimate).

/// Why an estimator has no estimate (see [`Estimator::no_estimate`](crate::Estimator::no_estimate)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum NoEstimate {
    /// No event has been fed yet.
    NoEvents,
    /// Still collecting ranges for a first estimate: `heard` of the
    /// layout's `transmitters` so far.
    Starting {
        /// Transmitters heard since the (re)start.
        heard: usize,
        /// Transmitters in the layout.
        transmitters: usize,
    },
    /// A start was tried on the ranges so far and failed, for this reason;
    /// the estimator tries again as ranges come.
    StartFailed(crate::track::start_problem::StartProblem),
    /// The body cannot give a pose this way: a snapshot's heading needs at
    /// least `required` receivers, the body has `found`.
    TooFewReceivers {
        /// Receivers the estimator needs.
        required: usize,
        /// Receivers on the body.
        found: usize,
    },
    /// The latest cycle of ranges gave no fix (too few ranges, a receiver's
    /// ranges did not fit, a degenerate geometry).
    NoFix,
    /// The estimator has no estimate and does not say why.
    Unknown,
}

impl std::fmt::Display for NoEstimate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoEvents => write!(f, "no events yet"),
            Self::Starting {
                heard,
                transmitters,
            } => write!(
                f,
                "starting: heard {heard} of {transmitters} transmitters so far"
            ),
            Self::StartFailed(problem) => write!(f, "not started: {problem}"),
            Self::TooFewReceivers { required, found } => write!(
                f,
                "a pose needs {required} receivers on the body, it has {found}"
            ),
            Self::NoFix => write!(f, "the latest cycle of ranges gave no fix"),
            Self::Unknown => write!(f, "no estimate"),
        }
    }
}
