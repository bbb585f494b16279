//! The crate's error type.
//!
//! Every fallible operation in `usat` returns [`Error`]. Variants carry the
//! offending value so a caller (or a log line) can tell what went wrong without
//! re-running the computation.

use core::fmt;

/// Why a transmitter layout cannot determine a position.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum Degeneracy {
    /// Two transmitters share one position (within 1 µm).
    Duplicate,
    /// All transmitters lie on one line.
    Collinear,
    /// All transmitters lie in one plane (for example all at one height), so
    /// the inverse-matrix method cannot separate the two mirror solutions
    /// (docs/maths.md §2).
    Coplanar,
    /// The horizontal projections of a triple are collinear, so the radical
    /// line of its spheres cannot be parametrised by z (docs/maths.md §3.4).
    VerticalPlane,
    /// The lines of sight from the solved point to the transmitters do not
    /// span 3-D (the point lies in the transmitters' plane, or too few
    /// distinct directions), so its covariance is unbounded.
    SingularGeometry,
}

impl fmt::Display for Degeneracy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = match self {
            Degeneracy::Duplicate => "two transmitters share one position",
            Degeneracy::Collinear => "the transmitters are collinear",
            Degeneracy::Coplanar => "the transmitters are coplanar",
            Degeneracy::VerticalPlane => {
                "the horizontal projections of a transmitter triple are collinear"
            }
            Degeneracy::SingularGeometry => {
                "the lines of sight to the transmitters do not span three dimensions"
            }
        };
        f.write_str(text)
    }
}

/// The names something may be given (a setup's estimator kind), for
/// [`Error::UnknownName`]: kept in a `static`, so the error holds one
/// pointer to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct NameList {
    /// What the names name (`"filter"`).
    pub of: &'static str,
    /// The names there are.
    pub names: &'static [&'static str],
}

/// Everything that can go wrong in `usat`.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
#[non_exhaustive]
pub enum Error {
    /// A range is NaN, infinite, zero or negative (metres).
    InvalidRange {
        /// Index of the range in the input slice.
        index: usize,
        /// The offending value, metres.
        value: f64,
    },
    /// A range's standard deviation is NaN, infinite, zero or negative
    /// (metres).
    InvalidRangeSigma {
        /// Index of the receiver whose range it is.
        index: usize,
        /// The offending value, metres.
        value: f64,
    },
    /// An event's emission time is NaN or infinite (seconds).
    InvalidEventTime(f64),
    /// More receivers than the crate supports.
    TooManyReceivers {
        /// The most supported (`usat::geometry::MAX_RECEIVERS`).
        max: usize,
        /// How many were given.
        found: usize,
    },
    /// Too few receivers for the operation.
    TooFewReceivers {
        /// The minimum it needs.
        required: usize,
        /// How many were given.
        found: usize,
    },
    /// An event's receiver count differs from the estimator's body.
    ReceiverCountMismatch {
        /// Receivers on the estimator's body.
        expected: usize,
        /// Receivers the event has.
        found: usize,
    },
    /// A receiver index past the body's receivers.
    UnknownReceiver(usize),
    /// Pair biases asked for more transmitter–receiver pairs than the
    /// filter has bias states for.
    TooManyBiasedPairs {
        /// The pairs of the layout and body.
        pairs: usize,
        /// The most supported
        /// ([`MAX_BIASED_PAIRS`](crate::track::MAX_BIASED_PAIRS)).
        max: usize,
    },
    /// The whole-state smoother was given a filter whose ranges travel too
    /// slowly for a backward pass (ultrasound): reversing time would
    /// misplace each arrival by twice its flight time.
    NotReversible {
        /// The filter's propagation speed, m/s.
        speed: f64,
        /// The slowest speed the smoother accepts
        /// ([`MIN_REVERSIBLE_SPEED`](crate::track::MIN_REVERSIBLE_SPEED)), m/s.
        min: f64,
    },
    /// A solver's arithmetic produced a non-finite position (inputs so
    /// extreme that a square overflowed).
    NonFiniteSolution,
    /// Two entries of a setup share an id.
    DuplicateId {
        /// What they are: `"transmitter"` or `"receiver"`.
        kind: &'static str,
        /// The id.
        id: u32,
    },
    /// A setup refers to an id it does not define.
    UnknownId {
        /// What it should name: `"transmitter"` or `"receiver"`.
        kind: &'static str,
        /// The id.
        id: u32,
    },
    /// A name that names nothing of its kind (a filter on the command line).
    UnknownName {
        /// What it should name, and the names there are.
        known: &'static NameList,
        /// The name given (boxed: it keeps every `Result` of the crate small).
        name: Box<str>,
    },
    /// A value could not be written out (a setup as TOML).
    Serialise {
        /// What went wrong, from the serialiser.
        message: String,
    },
    /// A range exceeds the configured maximum range.
    RangeTooLong {
        /// Index of the range in the input slice.
        index: usize,
        /// The offending value, metres.
        value: f64,
        /// The configured maximum, metres.
        max: f64,
    },
    /// A time of flight is NaN, infinite or negative (seconds).
    InvalidTimeOfFlight(f64),
    /// A speed of sound is NaN, infinite, zero or negative (m/s).
    InvalidSpeedOfSound(f64),
    /// An air temperature is NaN, infinite or at or below absolute zero (°C).
    InvalidTemperature(f64),
    /// A transmitter or receiver coordinate is NaN or infinite.
    NonFiniteCoordinate {
        /// Index of the point in its input slice.
        index: usize,
    },
    /// A heading or other angle is NaN or infinite (radians).
    NonFiniteAngle(f64),
    /// Two inputs that must have the same length do not.
    LengthMismatch {
        /// Number of transmitters (or receivers) given.
        expected: usize,
        /// Number of ranges (or fixes) given.
        found: usize,
    },
    /// The method needs more inputs than it was given.
    TooFewTransmitters {
        /// The minimum the method needs.
        required: usize,
        /// How many were given.
        found: usize,
    },
    /// The transmitter layout cannot determine a position.
    DegenerateLayout {
        /// What is wrong with the layout.
        degeneracy: Degeneracy,
        /// Condition number of the design matrix (infinite if exactly singular).
        condition_number: f64,
    },
    /// The spheres of a triple do not intersect: the discriminant `s`
    /// (squared distance from the transmitter plane, m²) is below `-s_tol`
    /// (docs/maths.md §3.4).
    ImaginaryIntersection {
        /// The discriminant `s = (I² − 4HJ)/(4H)`, m².
        discriminant: f64,
        /// The tolerance it was compared against, m².
        tolerance: f64,
    },
    /// An iterative solver stopped before its step fell below the tolerance.
    NoConvergence {
        /// Iterations performed.
        iterations: usize,
        /// Length of the last step, metres.
        last_step: f64,
    },
    /// The best position a solver found does not fit its ranges: their
    /// residual RMS is beyond the solver's gate (ranges that contradict
    /// each other, such as an echo, or a layout with no fitting point).
    RangesDoNotFit {
        /// Residual RMS of the best position found, metres.
        residual_rms: f64,
        /// The largest accepted residual RMS, metres.
        limit: f64,
    },
    /// The receivers are too close together (or their fixes too scattered)
    /// for a heading: the resultant of the per-edge estimates is too short.
    HeadingUndetermined {
        /// Length of the resultant of the unit heading vectors.
        resultant: f64,
    },
    /// Event times must not decrease (seconds); equal times form one epoch.
    NonIncreasingTime {
        /// Time of the previous event.
        previous: f64,
        /// Time of the offending event.
        current: f64,
    },
    /// A pose was asked for at a time before the estimate's
    /// ([`Estimator::pose_at`](crate::Estimator::pose_at) predicts forward
    /// only; a smoother gives earlier poses).
    QueryBeforeEstimate {
        /// The time asked for, seconds.
        query: f64,
        /// The time of the estimate, seconds.
        estimated_at: f64,
    },
    /// The estimator does not fuse inputs of this kind (see
    /// [`Estimator::accepts`](crate::Estimator::accepts)): it was not
    /// configured for the sensor, or has no model of it.
    UnsupportedInput(crate::input::kind::InputKind),
    /// Row `row` of a measurement reads a slot outside the filter's state
    /// (or the same slot twice), or has a non-finite Jacobian entry or
    /// innovation, or a variance that is not positive.
    InvalidMeasurementRow {
        /// The row's index in its measurement.
        row: usize,
    },
    /// A late input within the filter's `max_delay` whose replay would need
    /// inputs the history dropped to make room (inputs came faster than it
    /// holds in that time): refused, not fused without them.
    HistoryOverflow {
        /// How much older than the latest input it is, seconds.
        late_by: f64,
        /// How many inputs the history holds.
        held: usize,
    },
    /// The estimator has no estimate to give, for this reason.
    NoEstimate(crate::no_estimate::NoEstimate),
    /// A prediction asked for further ahead than the estimator bridges
    /// (seconds): it would start again after such a gap.
    TooFarAhead {
        /// How far ahead of the estimate.
        ahead: f64,
        /// The longest prediction it makes.
        max: f64,
    },
    /// A simulated run produced no estimate to score.
    NoEstimates {
        /// Seed of the run.
        seed: u64,
    },
    /// A filter's covariance lost positive definiteness or its state became
    /// non-finite; the filter must be re-initialised.
    CovarianceNotPositive,
    /// An event names a transmitter index the estimator does not know.
    UnknownTransmitter(usize),
    /// No arrival was found in the listening window: nothing rose far
    /// enough above the noise (or, for the period detector, no run of
    /// carrier periods matched).
    NoArrival {
        /// Best output SNR seen (linear power ratio).
        snr: f64,
    },
    /// Too many samples sat at the A/D full scale for an amplitude-based
    /// estimate.
    Saturated {
        /// Number of clipped samples.
        clipped: usize,
    },
    /// The listening window holds too few samples for the detector.
    WindowTooShort {
        /// Samples given.
        samples: usize,
        /// Samples needed.
        required: usize,
    },
    /// A sample is NaN or infinite.
    NonFiniteSample {
        /// Index of the first such sample in the window.
        index: usize,
    },
    /// A sample's magnitude exceeds
    /// [`MAX_SAMPLE`](crate::signal::MAX_SAMPLE): its square would overflow
    /// the detectors' energies.
    SampleTooLarge {
        /// Index of the first such sample in the window.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A setup or log file could not be read.
    Parse {
        /// 1-based line of the problem (0 when unknown).
        line: usize,
        /// What is wrong, from the parser.
        message: String,
    },
    /// A solver or filter setting is out of its valid range.
    InvalidSetting {
        /// Name of the setting.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // Every variant is named here, so a new one must be given a message.
        match self {
            Error::InvalidRange { .. }
            | Error::InvalidRangeSigma { .. }
            | Error::InvalidEventTime(..)
            | Error::TooManyReceivers { .. }
            | Error::TooFewReceivers { .. }
            | Error::ReceiverCountMismatch { .. }
            | Error::UnknownReceiver(..)
            | Error::RangeTooLong { .. }
            | Error::InvalidTimeOfFlight(..)
            | Error::InvalidSpeedOfSound(..)
            | Error::InvalidTemperature(..)
            | Error::NonFiniteCoordinate { .. }
            | Error::NonFiniteAngle(..)
            | Error::LengthMismatch { .. } => self.fmt_range(f),
            Error::NoArrival { .. }
            | Error::Saturated { .. }
            | Error::WindowTooShort { .. }
            | Error::NonFiniteSample { .. }
            | Error::SampleTooLarge { .. } => self.fmt_signal(f),
            Error::TooFewTransmitters { .. }
            | Error::DegenerateLayout { .. }
            | Error::ImaginaryIntersection { .. }
            | Error::NoConvergence { .. }
            | Error::RangesDoNotFit { .. }
            | Error::HeadingUndetermined { .. }
            | Error::NonFiniteSolution
            | Error::TooManyBiasedPairs { .. } => self.fmt_layout(f),
            Error::DuplicateId { .. }
            | Error::UnknownId { .. }
            | Error::UnknownName { .. }
            | Error::UnknownTransmitter(..)
            | Error::Parse { .. }
            | Error::InvalidSetting { .. }
            | Error::Serialise { .. } => self.fmt_setup(f),
            Error::NotReversible { .. }
            | Error::NonIncreasingTime { .. }
            | Error::QueryBeforeEstimate { .. }
            | Error::UnsupportedInput(..)
            | Error::InvalidMeasurementRow { .. }
            | Error::HistoryOverflow { .. }
            | Error::NoEstimate(..)
            | Error::TooFarAhead { .. }
            | Error::NoEstimates { .. }
            | Error::CovarianceNotPositive => self.fmt_estimation(f),
        }
    }
}

impl Error {
    /// Errors of a range, a time or a point.
    fn fmt_range(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidRange { index, value } => {
                write!(
                    f,
                    "range {index} is {value} m; a range must be finite and positive"
                )
            }
            Error::InvalidRangeSigma { index, value } => write!(
                f,
                "range {index} has the standard deviation {value} m; it must be finite and positive"
            ),
            Error::InvalidEventTime(t) => write!(f, "event time {t} s must be finite"),
            Error::TooManyReceivers { max, found } => {
                write!(f, "{found} receivers given; at most {max} are supported")
            }
            Error::TooFewReceivers { required, found } => {
                write!(f, "{found} receivers given; at least {required} are needed")
            }
            Error::ReceiverCountMismatch { expected, found } => write!(
                f,
                "the event has {found} receivers, the estimator's body {expected}"
            ),
            Error::UnknownReceiver(index) => {
                write!(f, "receiver index {index} is past the body's receivers")
            }
            Error::RangeTooLong { index, value, max } => {
                write!(
                    f,
                    "range {index} is {value} m, above the maximum of {max} m"
                )
            }
            Error::InvalidTimeOfFlight(t) => {
                write!(f, "time of flight {t} s must be finite and non-negative")
            }
            Error::InvalidSpeedOfSound(c) => {
                write!(f, "speed of sound {c} m/s must be finite and positive")
            }
            Error::InvalidTemperature(t) => {
                write!(
                    f,
                    "air temperature {t} °C must be finite and above absolute zero"
                )
            }
            Error::NonFiniteCoordinate { index } => {
                write!(f, "point {index} has a NaN or infinite coordinate")
            }
            Error::NonFiniteAngle(a) => write!(f, "angle {a} rad must be finite"),
            Error::LengthMismatch { expected, found } => {
                write!(f, "expected {expected} values, found {found}")
            }
            _ => unreachable!("Display::fmt hands fmt_range only its own variants"),
        }
    }

    /// Errors of a signal and its detection.
    fn fmt_signal(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::NoArrival { snr } => {
                write!(f, "no arrival in the window (best output SNR {snr:.3})")
            }
            Error::Saturated { clipped } => {
                write!(f, "{clipped} samples clipped at full scale")
            }
            Error::WindowTooShort { samples, required } => {
                write!(
                    f,
                    "window of {samples} samples is shorter than the {required} needed"
                )
            }
            Error::NonFiniteSample { index } => write!(f, "sample {index} is NaN or infinite"),
            Error::SampleTooLarge { index, value } => write!(
                f,
                "sample {index} is {value}, beyond the detectors' bound of {:e}",
                crate::signal::MAX_SAMPLE
            ),
            _ => unreachable!("Display::fmt hands fmt_signal only its own variants"),
        }
    }

    /// Errors of a layout or a fix.
    fn fmt_layout(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::TooFewTransmitters { required, found } => {
                write!(
                    f,
                    "the method needs at least {required} transmitters, found {found}"
                )
            }
            Error::DegenerateLayout {
                degeneracy,
                condition_number,
            } => write!(
                f,
                "degenerate transmitter layout: {degeneracy} (condition number {condition_number:e})"
            ),
            Error::ImaginaryIntersection {
                discriminant,
                tolerance,
            } => write!(
                f,
                "the range spheres do not intersect: discriminant {discriminant:e} m² is below -{tolerance:e} m²"
            ),
            Error::NoConvergence {
                iterations,
                last_step,
            } => write!(
                f,
                "no convergence after {iterations} iterations (last step {last_step:e} m)"
            ),
            Error::RangesDoNotFit {
                residual_rms,
                limit,
            } => write!(
                f,
                "no position fits the ranges: best residual RMS {residual_rms:e} m is beyond {limit:e} m"
            ),
            Error::HeadingUndetermined { resultant } => write!(
                f,
                "heading undetermined: resultant of the edge estimates is {resultant:e}"
            ),
            Error::NonFiniteSolution => f.write_str("the solved position is not finite"),
            Error::TooManyBiasedPairs { pairs, max } => write!(
                f,
                "pair biases for {pairs} transmitter-receiver pairs; at most {max} are supported"
            ),
            _ => unreachable!("Display::fmt hands fmt_layout only its own variants"),
        }
    }

    /// Errors of a setting or a file.
    fn fmt_setup(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::DuplicateId { kind, id } => write!(f, "two entries share {kind} id {id}"),
            Error::UnknownId { kind, id } => write!(f, "no {kind} has the id {id}"),
            Error::UnknownName { known, name } => write!(
                f,
                "`{name}` is no {} (one of: {})",
                known.of,
                known.names.join(", ")
            ),
            Error::UnknownTransmitter(index) => {
                write!(
                    f,
                    "event names transmitter index {index}, which the layout lacks"
                )
            }
            Error::Parse { line, message } => write!(f, "line {line}: {message}"),
            Error::InvalidSetting { name, value } => {
                write!(f, "setting `{name}` has the invalid value {value}")
            }
            Error::Serialise { message } => write!(f, "cannot write the value: {message}"),
            _ => unreachable!("Display::fmt hands fmt_setup only its own variants"),
        }
    }

    /// Errors of an estimator as it runs.
    fn fmt_estimation(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::NotReversible { speed, min } => write!(
                f,
                "ranges at {speed} m/s cannot be smoothed backwards in time (needs at least {min} m/s: radio ranging)"
            ),
            Error::NonIncreasingTime { previous, current } => write!(
                f,
                "event time {current} s is before the previous event at {previous} s"
            ),
            Error::QueryBeforeEstimate {
                query,
                estimated_at,
            } => write!(
                f,
                "a pose asked for at {query} s, before the estimate at {estimated_at} s \
                 (pose_at predicts forward only; smooth the run for earlier poses)"
            ),
            Error::UnsupportedInput(kind) => {
                write!(f, "this estimator does not fuse {kind} inputs")
            }
            Error::InvalidMeasurementRow { row } => write!(
                f,
                "row {row} of a measurement reads a slot outside the state (or one slot twice), \
                 or has a non-finite value or a variance that is not positive"
            ),
            Error::HistoryOverflow { late_by, held } => write!(
                f,
                "an input {late_by} s late needs inputs the history dropped: it holds the latest \
                 {held}, and inputs came faster than that within max_delay"
            ),
            Error::NoEstimate(reason) => write!(f, "no estimate: {reason}"),
            Error::TooFarAhead { ahead, max } => write!(
                f,
                "a prediction {ahead} s ahead of the estimate; at most {max} s"
            ),
            Error::NoEstimates { seed } => write!(f, "run with seed {seed} produced no estimate"),
            Error::CovarianceNotPositive => f.write_str(
                "filter covariance is no longer positive definite (or the state is not finite)",
            ),
            _ => unreachable!("Display::fmt hands fmt_estimation only its own variants"),
        }
    }
}

impl std::error::Error for Error {}

/// Shorthand for `Result<T, usat::Error>`.
pub type Result<T> = core::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_stay_small() {
        // Every Result of the crate carries an Error on its hot paths (a
        // solver's checks): no variant may make it bigger than a String
        // and a word.
        assert!(
            core::mem::size_of::<Error>() <= 40,
            "{}",
            core::mem::size_of::<Error>()
        );
    }
}
