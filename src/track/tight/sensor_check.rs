//! Wheel odometry and a gyro checked against the ranges before the filter
//! trusts them (docs/maths.md §10.5g): a rate the wheels or the gyro read
//! is compared with what the track shows of that rate while the ranges
//! alone drive it, and its sign and scale are judged from the two.
//!
//! Until a channel (the speed, the yaw rate) is judged, its readings are
//! fused only where they read no motion (within three σ of zero: whatever
//! the wheels' sign or scale, a body that does not turn reads no turn).
//! Readings of motion are compared, not fused: over each second, the
//! readings' integral `a` (the heading turned, the distance driven, as the
//! wheels read them) against the change `b` the track shows (ranges alone
//! drive it), `a ≈ k b` over the windows whose `b` is clearly away from
//! zero. A track's heading and position are known far better than its
//! rates, so the comparison of changes decides within seconds where one
//! of rates would take minutes. Once `k` is known well enough, the channel either
//! agrees (`k` within the reach of the filter's own scale state), and is
//! fused as read from then on, or contradicts the ranges, and is fused as
//! `z / k`: a flipped sign or a scale beyond that reach is learnt, and
//! reported. A channel whose `k` is near zero (a wheel that reads
//! nothing) is never fused.

use crate::track::measure::{GyroRate, GyroSettings};

/// How far a channel's scale may be from 1 and still agree, in the scale
/// state's prior σs (its own bound).
const AGREES_WITHIN: f64 = 3.0;
/// The largest relative spread of `k` at which a channel is judged.
const JUDGED_AT: f64 = 0.1;
/// Seconds of readings a window compares.
const WINDOW: f64 = 1.0;
/// How many of its σs a window's change must exceed to be compared.
const EXCITED_SIGMAS: f64 = 3.0;
/// A reading within this many of its σs of zero reads no motion.
const STILL_SIGMAS: f64 = 3.0;
/// A scale below this in magnitude reads nothing of the rate.
const DEAD: f64 = 0.1;
/// How long after a reading of a turn a reading of none on probation is
/// not fused, seconds.
const RECENT: f64 = 0.5;
/// The longest gap between readings integrated, seconds.
const MAX_STEP: f64 = 0.1;
/// The most windows an episode adds up (a long steady turn is compared
/// every few seconds; its lag is the same at both ends).
const EPISODE_WINDOWS: usize = 6;
/// How far a gyro's scale may be from 1 and still agree: it has no scale
/// state, and within this the motion model's yaw-rate noise takes the
/// rest.
const GYRO_REACH: f64 = 0.2;

/// What the ranges say of a sensor's channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Not judged yet: the body has not moved enough for the ranges to
    /// tell.
    Unchecked,
    /// The readings agree with the ranges: `scale` is what they read per
    /// unit of the rate the ranges show (near 1; the filter's scale state
    /// learns the rest).
    Agrees {
        /// Reading per unit of rate.
        scale: f64,
    },
    /// The readings contradict the ranges: they read `scale` per unit of
    /// the rate (negative: the sign is flipped), and are fused divided by
    /// it (never, for a scale near zero).
    Contradicts {
        /// Reading per unit of rate.
        scale: f64,
    },
}

/// What the filter's track shows at a reading: its position in the plane
/// and its heading (for the distance driven along it, and for the course).
#[derive(Debug, Clone, Copy)]
pub(super) struct Shown {
    /// `(x, y)` and the σ of each, metres.
    pub position: ([f64; 2], f64),
    /// The heading, radians.
    pub heading: f64,
}

/// Sums over the compared turns (or drives) for the scale `k` of
/// `a ≈ k b`, `a` the readings' integral and `b` the change shown, of σ
/// `σ_b`: `Σ a b`, `Σ b²`, `Σ b² σ_b²` and `Σ σ_b²`.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    sums: [f64; 4],
}

impl Moments {
    fn add(&mut self, a: f64, b: f64, spread: f64) {
        let variance = spread * spread;
        for (sum, term) in self
            .sums
            .iter_mut()
            .zip([a * b, b * b, b * b * variance, variance])
        {
            *sum += term;
        }
    }

    /// `k` and its relative σ, from the first episode on (each is several
    /// windows); `None` before it.
    fn scale(&self) -> Option<(f64, f64)> {
        let [ab, bb, bbs, ss] = self.sums;
        // k = Σab/Σb², less its shrinking by the errors in b (Σb² holds
        // their Σσ² too); relative σ √(Σb²σ²)/Σb².
        let scale = ab / (bb - ss);
        // Before any episode, 0/0.
        scale.is_finite().then(|| (scale, bbs.sqrt() / bb))
    }
}

/// One turn (or drive) as its windows add up: the readings' integral and
/// the change shown over all of them, the largest σ of a window's change,
/// its windows so far and the quiet ones at its end.
#[derive(Debug, Clone, Copy, Default)]
struct Episode {
    read: f64,
    shown: f64,
    spread: f64,
    windows: usize,
    quiet: usize,
}

/// The readings' integrals against what the track shows, window by
/// window, and the verdict they come to.
///
/// Windows are added up into episodes, a turn (or a drive) from the first
/// window in which either change is clearly away from zero to the second
/// quiet one after (or at most [`EPISODE_WINDOWS`]), and the episodes
/// compared. Window by window, the track's change lags and is smeared
/// across the next windows (its motion model foresees no turn, and the
/// readings of one are not fused until judged): a window's `b` is smaller
/// than its `a` at a turn's start and larger after its end, shrinking `k`
/// or, chosen by `a`, inflating it (docs/maths.md §10.5g has the trolley
/// analog's figures). Over a whole episode the smear adds up to nothing,
/// and the change shown is the difference of its ends, of about one
/// window's σ however long it is.
#[derive(Debug, Clone, Copy)]
struct Scale {
    verdict: Verdict,
    moments: Moments,
    episode: Episode,
    /// The latest reading's time.
    last: f64,
}

impl Scale {
    fn new() -> Self {
        Self {
            verdict: Verdict::Unchecked,
            moments: Moments::default(),
            episode: Episode::default(),
            last: f64::NEG_INFINITY,
        }
    }

    /// The time a reading at `time` integrates over (since the last,
    /// at most [`MAX_STEP`]), while the channel is still to be judged.
    fn step(&mut self, time: f64) -> Option<f64> {
        let step = (time - self.last).clamp(0.0, MAX_STEP);
        self.last = time;
        (self.verdict == Verdict::Unchecked).then_some(step)
    }

    /// Forgets the episode open (the track's change is no longer shown).
    fn interrupt(&mut self) {
        self.episode = Episode::default();
    }

    /// Adds one window, the readings' integral `a` against the change `b`
    /// the track shows, of σ `spread`, to its episode; judges the channel
    /// once `k` is known to [`JUDGED_AT`], a scale within `reach` of 1
    /// agreeing.
    fn compare(&mut self, a: f64, b: f64, spread: f64, reach: f64) {
        if !(a.is_finite() && b.is_finite() && spread.is_finite()) {
            self.interrupt();
            return;
        }
        let active = a.abs().max(b.abs()) > EXCITED_SIGMAS * spread;
        let episode = &mut self.episode;
        if episode.windows == 0 && !active {
            return;
        }
        episode.read += a;
        episode.shown += b;
        episode.spread = episode.spread.max(spread);
        episode.windows += 1;
        episode.quiet = if active { 0 } else { episode.quiet + 1 };
        if episode.quiet < 2 && episode.windows < EPISODE_WINDOWS {
            return;
        }
        let Episode {
            read,
            shown,
            spread,
            ..
        } = std::mem::take(episode);
        if read.abs().max(shown.abs()) <= EXCITED_SIGMAS * spread {
            return;
        }
        self.moments.add(read, shown, spread);
        let Some((scale, relative)) = self.moments.scale() else {
            return;
        };
        // Agreeing needs `k` only within the scale state's reach, two σ
        // and all; contradicting, `k` well enough to divide by.
        let sigma = relative * scale.abs();
        if (scale - 1.0).abs() + 2.0 * sigma <= reach {
            self.verdict = Verdict::Agrees { scale };
        } else if relative <= JUDGED_AT && (scale - 1.0).abs() > reach {
            self.verdict = Verdict::Contradicts { scale };
        }
    }

    /// What to fuse of a reading `z` (noise σ `sigma`) as judged so far;
    /// on `probation`, an unjudged channel's readings of motion are not
    /// fused, else they are, as read. `None`: nothing.
    fn fused(&self, z: f64, sigma: f64, probation: bool) -> Option<f64> {
        match self.verdict {
            Verdict::Agrees { .. } => Some(z),
            Verdict::Contradicts { scale } => (scale.abs() >= DEAD).then(|| z / scale),
            Verdict::Unchecked => (!probation || z.abs() <= STILL_SIGMAS * sigma).then_some(z),
        }
    }
}

/// The speed's check: a window's integral of the readings (the distance
/// the wheels drove) against the track's displacement over the window
/// along its heading at the window's middle.
#[derive(Debug, Clone, Copy)]
pub(super) struct SpeedCheck {
    scale: Scale,
    /// The window open: what the track showed at its start, and when.
    start: Option<(Shown, f64)>,
    integral: f64,
}

impl SpeedCheck {
    fn new() -> Self {
        Self {
            scale: Scale::new(),
            start: None,
            integral: 0.0,
        }
    }

    /// The verdict so far.
    pub fn verdict(&self) -> Verdict {
        self.scale.verdict
    }

    fn take(
        &mut self,
        time: f64,
        (z, sigma): (f64, f64),
        shown: Option<Shown>,
        reach: f64,
    ) -> Option<f64> {
        if let Some(step) = self.scale.step(time) {
            match (self.start, shown) {
                (Some((first, opened)), Some(now)) => {
                    self.integral += z * step;
                    if time - opened >= WINDOW {
                        let middle = first.heading
                            + 0.5 * crate::geometry::wrap_angle(now.heading - first.heading);
                        let (s, c) = middle.sin_cos();
                        let (from, to) = (first.position.0, now.position.0);
                        let driven = (to[0] - from[0]) * c + (to[1] - from[1]) * s;
                        let spread = first.position.1.hypot(now.position.1);
                        self.scale.compare(self.integral, driven, spread, reach);
                        (self.start, self.integral) = (Some((now, time)), 0.0);
                    }
                }
                (None, Some(now)) => (self.start, self.integral) = (Some((now, time)), 0.0),
                (_, None) => {
                    self.start = None;
                    self.scale.interrupt();
                }
            }
        }
        self.scale.fused(z, sigma, false)
    }
}

/// A closed window of the yaw rate's check: the course of the track's
/// displacement over it and that course's σ, and the readings' integral
/// over its second half.
#[derive(Debug, Clone, Copy)]
struct Course {
    course: f64,
    sigma: f64,
    second_half: f64,
}

/// The yaw rate's check: the readings' integral between the middles of
/// two successive windows (the turn the wheels read) against the change of
/// the course of the track's displacement from the one window to the next.
/// A course needs only positions, which the ranges give well before they
/// give a heading (one receiver: its heading is its course, once found).
#[derive(Debug, Clone, Copy)]
pub(super) struct YawRateCheck {
    scale: Scale,
    /// The window open: its start's position, σ and time, and the
    /// readings' integrals over its halves so far.
    start: Option<([f64; 2], f64, f64)>,
    halves: [f64; 2],
    previous: Option<Course>,
    /// When a reading last read a turn.
    turning: f64,
}

impl YawRateCheck {
    pub(super) fn new() -> Self {
        Self {
            scale: Scale::new(),
            start: None,
            halves: [0.0; 2],
            previous: None,
            turning: f64::NEG_INFINITY,
        }
    }

    /// The verdict so far.
    pub fn verdict(&self) -> Verdict {
        self.scale.verdict
    }

    /// Whether the track is still to be compared with the readings: the
    /// channel is checked and not yet judged.
    pub fn judging(&self, checked: bool) -> bool {
        checked && self.scale.verdict == Verdict::Unchecked
    }

    /// What to fuse of a gyro's reading `rate` at `time`, the track showing
    /// `shown` (needed only while [`judging`](Self::judging)); `None`:
    /// nothing. Unless `settings` trust the gyro as read,
    /// it is on probation as the wheels' yaw rate is (see
    /// [`OdometryCheck::take`]), a scale within 20 % of 1 agreeing, and its
    /// readings of no turn on probation are readings of the yaw rate alone
    /// (see [`GyroRate::unchecked`]).
    pub fn take_gyro(
        &mut self,
        time: f64,
        rate: f64,
        shown: Option<Shown>,
        settings: &GyroSettings,
    ) -> Option<GyroRate> {
        if !settings.checked {
            return Some(GyroRate::new(rate, settings));
        }
        let sigma = settings.sample_variance().sqrt();
        let taken = self.take(time, (rate, sigma), shown, GYRO_REACH)?;
        Some(if self.scale.verdict == Verdict::Unchecked {
            GyroRate::unchecked(taken, settings)
        } else {
            GyroRate::new(taken, settings)
        })
    }

    fn take(
        &mut self,
        time: f64,
        (z, sigma): (f64, f64),
        shown: Option<Shown>,
        reach: f64,
    ) -> Option<f64> {
        if z.abs() > STILL_SIGMAS * sigma {
            self.turning = time;
        }
        if let Some(step) = self.scale.step(time) {
            match (self.start, shown.map(|s| s.position)) {
                (Some((first, first_sigma, opened)), Some((now, sigma_now))) => {
                    let half = usize::from(time - opened >= 0.5 * WINDOW);
                    self.halves[half] += z * step;
                    if time - opened >= WINDOW {
                        self.close(first, first_sigma, (now, sigma_now), reach);
                        self.start = Some((now, sigma_now, time));
                        self.halves = [0.0; 2];
                    }
                }
                (None, Some((now, sigma_now))) => {
                    self.start = Some((now, sigma_now, time));
                    self.halves = [0.0; 2];
                    self.previous = None;
                }
                (_, None) => {
                    (self.start, self.previous) = (None, None);
                    self.scale.interrupt();
                }
            }
        }
        // On probation, a reading of no turn is fused only where no reading
        // of the last moments read one: a turn read as a few large
        // readings among readings of none (a rate sampled from a heading
        // that changes in steps) must not be fused as its readings of none.
        let fused = self.scale.fused(z, sigma, true);
        match self.scale.verdict {
            Verdict::Unchecked => fused.filter(|_| time - self.turning >= RECENT),
            _ => fused,
        }
    }

    /// Closes a window from `first` (σ `first_sigma`) to `now`: its course,
    /// compared with the previous window's.
    fn close(
        &mut self,
        first: [f64; 2],
        first_sigma: f64,
        (now, sigma_now): ([f64; 2], f64),
        reach: f64,
    ) {
        let (dx, dy) = (now[0] - first[0], now[1] - first[1]);
        let length = dx.hypot(dy);
        let spread = first_sigma.hypot(sigma_now);
        // Too short a displacement has no course worth the name.
        let course = (length > EXCITED_SIGMAS * spread).then(|| Course {
            course: dy.atan2(dx),
            sigma: spread / length,
            second_half: self.halves[1],
        });
        let turned = match (self.previous, course) {
            (Some(previous), Some(course)) => {
                let turned = crate::geometry::wrap_angle(course.course - previous.course);
                // More than a quarter turn in a window: a reversal, not a
                // turn.
                (turned.abs() < std::f64::consts::FRAC_PI_2).then(|| {
                    let read = previous.second_half + self.halves[0];
                    (read, turned, previous.sigma.hypot(course.sigma))
                })
            }
            _ => None,
        };
        match turned {
            Some((read, turned, spread)) => self.scale.compare(read, turned, spread, reach),
            // An episode's windows must follow on for its changes to add
            // up to the change between its ends.
            None => self.scale.interrupt(),
        }
        self.previous = course;
    }
}

/// The checks of wheel odometry's two channels.
#[derive(Debug, Clone, Copy)]
pub(super) struct OdometryCheck {
    pub speed: SpeedCheck,
    pub yaw_rate: YawRateCheck,
}

/// A reading's channels as the filter is to fuse them: `None`, not fused.
pub(super) struct Taken {
    pub speed: Option<f64>,
    pub yaw_rate: Option<f64>,
}

impl OdometryCheck {
    pub fn new() -> Self {
        Self {
            speed: SpeedCheck::new(),
            yaw_rate: YawRateCheck::new(),
        }
    }

    /// Whether the track is still to be compared with the readings: the
    /// wheels are checked and a channel they judge is not yet judged.
    pub fn judging(
        &self,
        settings: &crate::track::measure::OdometrySettings,
        one_receiver: bool,
    ) -> bool {
        let speed = !one_receiver && self.speed.verdict() == Verdict::Unchecked;
        settings.checked && (speed || self.yaw_rate.verdict() == Verdict::Unchecked)
    }

    /// What to fuse of a wheel reading of `speed` and `yaw_rate` at `time`,
    /// the track showing `shown`; `settings` give the readings' noise and
    /// the scale states' priors.
    ///
    /// The yaw rate is on probation until judged: a yaw rate of the wrong
    /// sign turns the heading the ranges must then turn back, which one
    /// receiver's ranges (its heading their course) cannot. The speed is
    /// fused as read until judged: the ranges fix the position whatever
    /// the wheels say, so a wrong speed shows in the check even while it is
    /// fused, and a speed on probation would cost the start of every run.
    /// A body of one receiver cannot tell its speed's sign from the ranges
    /// (the same course, the heading turned by π): its speed is fused as
    /// read, and not judged.
    ///
    /// `shown` is needed only while [`judging`](Self::judging).
    pub fn take(
        &mut self,
        time: f64,
        (speed, yaw_rate): (f64, f64),
        shown: Option<Shown>,
        settings: &crate::track::measure::OdometrySettings,
        one_receiver: bool,
    ) -> Taken {
        if !settings.checked {
            return Taken {
                speed: Some(speed),
                yaw_rate: Some(yaw_rate),
            };
        }
        let speed = if one_receiver {
            Some(speed)
        } else {
            self.speed.take(
                time,
                (speed, settings.speed_sigma),
                shown,
                AGREES_WITHIN * settings.speed_scale_sigma,
            )
        };
        let yaw_rate = self.yaw_rate.take(
            time,
            (yaw_rate, settings.yaw_rate_sigma),
            shown,
            AGREES_WITHIN * settings.yaw_rate_scale_sigma,
        );
        Taken { speed, yaw_rate }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds 12 s of readings at 50 Hz of a body driving 0.5 m/s on a turn
    /// of `yaw_rate(t)` read `scale` times, its position shown to 5 mm.
    fn fed(
        check: &mut YawRateCheck,
        yaw_rate: impl Fn(f64) -> f64,
        scale: f64,
    ) -> Vec<Option<f64>> {
        let (mut heading, mut position) = (0.0_f64, [0.0, 0.0]);
        (0..600)
            .map(|k| {
                let t = f64::from(k) * 0.02;
                let w = yaw_rate(t);
                heading += w * 0.02;
                position[0] += 0.5 * heading.cos() * 0.02;
                position[1] += 0.5 * heading.sin() * 0.02;
                let shown = Shown {
                    position: (position, 0.005),
                    heading,
                };
                check.take(t, (scale * w, 0.02), Some(shown), 0.6)
            })
            .collect()
    }

    /// Readings of a turn with the sign flipped and twice the scale: not
    /// fused while unjudged, then judged contradicting, and fused divided
    /// by the scale.
    #[test]
    fn a_flipped_doubled_rate_is_found_and_undone() {
        let mut check = YawRateCheck::new();
        let taken = fed(&mut check, |_| 0.4, -2.0);
        let Verdict::Contradicts { scale } = check.verdict() else {
            panic!("{:?}", check.verdict());
        };
        assert!((scale + 2.0).abs() < 0.1, "{scale}");
        assert_eq!(taken[10], None);
        let last = taken.last().unwrap().unwrap();
        assert!((last - 0.4).abs() < 0.03, "{last}");
    }

    /// Readings that agree are judged so and fused as read; before any
    /// turn, a reading of none is fused.
    #[test]
    fn agreeing_readings_are_trusted_and_no_turn_is_fused_at_once() {
        let mut check = YawRateCheck::new();
        let taken = fed(&mut check, |t| if t < 1.0 { 0.0 } else { 0.4 }, 1.1);
        assert_eq!(taken[0], Some(0.0));
        assert!(
            matches!(check.verdict(), Verdict::Agrees { .. }),
            "{:?}",
            check.verdict()
        );
        assert_eq!(*taken.last().unwrap(), Some(1.1 * 0.4));
    }

    /// A wheel that reads nothing of a turn is never fused once judged.
    #[test]
    fn a_dead_channel_is_refused() {
        let mut check = YawRateCheck::new();
        let taken = fed(&mut check, |_| 0.4, 0.0);
        assert!(matches!(check.verdict(), Verdict::Contradicts { scale } if scale.abs() < DEAD));
        assert_eq!(*taken.last().unwrap(), None);
    }

    /// A speed of the wrong sign is found, fused as read until then.
    #[test]
    fn a_flipped_speed_is_found() {
        let mut check = SpeedCheck::new();
        let mut taken = Vec::new();
        // Eight seconds: the first episode closes after six windows.
        for k in 0..400 {
            let t = f64::from(k) * 0.02;
            let shown = Shown {
                position: ([0.5 * t, 0.0], 0.005),
                heading: 0.0,
            };
            taken.push(check.take(t, (-0.5, 0.005), Some(shown), 0.15));
        }
        assert_eq!(taken[0], Some(-0.5));
        assert!(
            matches!(check.verdict(), Verdict::Contradicts { scale } if (scale + 1.0).abs() < 0.05)
        );
        let last = taken.last().unwrap().unwrap();
        assert!((last - 0.5).abs() < 0.01, "{last}");
    }

    /// A track that shows each turn 0.4 s late (as a filter whose motion
    /// model foresees no turn does): corners of 90° at 0.4 rad/s between
    /// straights, read by a right gyro, are judged to agree, `k` within a
    /// few percent of 1. Window by window, `k` came out a tenth to a third
    /// off on the trolley analog's corners.
    #[test]
    fn a_track_late_in_its_turns_still_judges_a_right_rate() {
        // Yaw rate: 2 s straight, then a quarter turn at 0.4 rad/s, over
        // and over.
        let turn = std::f64::consts::FRAC_PI_2 / 0.4;
        let rate = |t: f64| {
            if t.rem_euclid(2.0 + turn) < 2.0 {
                0.0
            } else {
                0.4
            }
        };
        let step = 0.01;
        // Positions at every step, driven at 0.5 m/s.
        let (mut heading, mut position) = (0.0_f64, [0.0, 0.0]);
        let mut path = Vec::new();
        for k in 0..4000 {
            let t = f64::from(k) * step;
            heading += rate(t) * step;
            position[0] += 0.5 * heading.cos() * step;
            position[1] += 0.5 * heading.sin() * step;
            path.push((position, heading));
        }
        let mut check = YawRateCheck::new();
        for (k, &(_, _)) in path.iter().enumerate().skip(40) {
            let t = k as f64 * step;
            let (late, late_heading) = path[k - 40];
            let shown = Shown {
                position: (late, 0.01),
                heading: late_heading,
            };
            check.take(t, (rate(t), 0.02), Some(shown), 0.2);
        }
        let Verdict::Agrees { scale } = check.verdict() else {
            panic!("{:?}", check.verdict());
        };
        assert!((scale - 1.0).abs() < 0.05, "{scale}");
    }
}
