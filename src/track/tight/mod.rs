//! A tightly coupled range filter: every arrival is a scalar update at its
//! own reception time.
//!
//! - `config`: [`TightEkfConfig`] and the pair-bias model;
//! - `model`: the layout, body and settings, and how a track moves and takes
//!   a firing (everything but the state);
//! - `track`: the state and covariance, sized once for the motion model.

mod config;
mod divergence;
mod firing;
mod heading_search;
mod history;
mod mix;
mod model;
mod reading;
mod rest;
mod sensors;
mod start;
mod state;
mod track;

pub use config::{MAX_BIASED_PAIRS, MotionMix, PairBiasSettings, TightEkfConfig};

use crate::error::{Error, Result};
use crate::estimator::{
    Estimator, NoEstimate, PoseEstimate, check_event, check_layout, check_query,
};
use crate::event::MeasurementEvent;
use crate::geometry::{Body, MAX_RECEIVERS, Transmitter};
use crate::input::{Input, InputKind};
use crate::settings::Settings;
use crate::track::StateEstimate;
use crate::track::measure::{
    BarometricHeight, CompassHeading, GyroRate, Measurement, WheelOdometry,
};
use crate::track::motion::{ALPHA, FIRST_OWN, PSI, Z};
use crate::track::smooth::{Reversible, SlotRole, Smoothable};
use crate::track::start_problem::StartProblem;
use divergence::Divergence;
use firing::{Arrival, Counts, Fused};
use heading_search::HeadingSearch;
use history::{Checkpoint, History};
use mix::Mix;
use model::FilterModel;
use rest::Rest;
use start::{Carried, RecentFirings, Start};
use track::Tracks;

/// Tightly coupled EKF on raw ranges. State `[x, y, z, ψ, α]`, then the
/// [`MotionModel`](crate::MotionModel)'s own states (speed first; see
/// [`state_names`](Self::state_names)), then a bias per
/// transmitter–receiver pair with [`TightEkfConfig::pair_bias`].
///
/// Each arrival is fused at its reception time `t_emit + d/c` with the
/// receiver's lever arm on the body, so position, heading, speed, yaw rate
/// and α are all observed from ranges alone; the motion between firings
/// (the paper's motion error, docs/maths.md §7.3) is modelled instead of
/// ignored. Ranges whose χ² statistic exceeds the gate (echoes, multipath)
/// are rejected and counted; missed arrivals are skipped. The filter
/// starts from a batch fit of its whole motion state to the first cycle of
/// ranges (each at its reception time, with its own covariance), and starts
/// again the same way when a cycle of ranges mostly misfits (a robot lifted
/// and put down elsewhere). A body of one receiver, which cannot know its
/// heading before it moves, runs a search over eight headings meanwhile
/// (docs/maths.md §10.5a); a track that may be standing runs a copy held
/// at rest beside it (§10.5b, [`TightEkfConfig::detect_rest`]).
///
/// ```
/// use usat::{Estimator, TightEkf, TightEkfConfig};
/// use usat::sim::Scenario;
/// let scenario = Scenario::paper(1.0);
/// let mut filter = TightEkf::new(TightEkfConfig::default(), &scenario.transmitters, scenario.body.clone())?;
/// for firing in scenario.simulate(1)? {
///     filter.update(&firing.event)?;
/// }
/// let estimate = filter.estimate().expect("initialised");
/// let truth = scenario.trajectory.state_at(estimate.time).pose;
/// assert!((estimate.pose.position - truth.position).norm() < 0.03);
/// # Ok::<(), usat::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct TightEkf {
    model: FilterModel,
    live: Live,
    /// The recent inputs and saved states, with
    /// [`TightEkfConfig::max_delay`]: late inputs are fused at their time.
    history: Option<Box<History<Live>>>,
}

/// What changes as the filter runs: everything but its fixed model and its
/// history, and so what a checkpoint of the history saves.
#[derive(Debug, Clone)]
struct Live {
    track: Tracks,
    /// The latest firings, for a start or a restart.
    recent: RecentFirings,
    /// What a lost track knew that a restart keeps.
    carried: Option<Carried>,
    /// Why the latest try to start failed.
    start_problem: Option<StartProblem>,
    divergence: Divergence,
    last_emission: f64,
    counts: Counts,
    /// Whether the track knows its heading: always with two receivers or
    /// more; with one, once it has moved far enough for its course to show.
    heading_known: bool,
    /// For a body of one receiver (without pair biases), the headings
    /// tried while the track's is unknown.
    search: Option<Box<HeadingSearch>>,
    /// A copy of the track held at rest while it may be standing, reported
    /// while the ranges favour it (see `rest`).
    rest: Box<Rest>,
    /// With [`TightEkfConfig::motion_mix`], the track moved by the smooth
    /// model beside this one's (see `mix`).
    mix: Option<Box<Mix>>,
}

impl Checkpoint for Live {
    /// Copies `other` in, reusing the storage this one holds (a
    /// checkpoint's, made with the history): no allocation.
    fn copy_from(&mut self, other: &Self) {
        self.track.copy_from(&other.track);
        self.recent.copy_from(&other.recent);
        self.carried = other.carried;
        self.start_problem = other.start_problem;
        self.divergence.copy_from(&other.divergence);
        self.last_emission = other.last_emission;
        self.counts = other.counts;
        self.heading_known = other.heading_known;
        self.search.clone_from(&other.search);
        self.rest.clone_from(&other.rest);
        self.mix.clone_from(&other.mix);
    }
}

/// How much older than the track a sensor reading may be, seconds: the
/// track's time is its last range's reception, up to a flight time after
/// the firing; a reading from that interval is fused at the track's time
/// (a rate or heading changes little in 0.1 s).
const READING_LAG: f64 = 0.1;

/// Firings between full checks of the covariance (an LDLᵀ factorisation,
/// N³/6 multiply-adds: about 220 for the eleven unbiased states, 13,000
/// with 32 pair biases): a small share of the work, and a covariance
/// broken by rounding is caught within a few seconds.
const FULL_CHECK_INTERVAL: usize = 64;

/// A prediction longer than this (seconds, many firing intervals) is
/// followed by a full check of the covariance too: across a long gap the
/// process noise grows the variances by many orders of magnitude, and the
/// firing after it shrinks them again, where rounding can leave the
/// covariance indefinite with every variance still positive (after 661 s
/// with the largest accepted noise densities and ranges of 10⁻⁸ m, an
/// eigenvalue of −38 beside one of 66,000).
const LONG_PREDICTION: f64 = 1.0;

/// The heading standard deviation a fit must reach for a body of one
/// receiver to know its heading, radians: 10°.
const HEADING_FOUND: f64 = 0.175;

impl TightEkf {
    /// A filter for `transmitters` and `body`.
    ///
    /// # Errors
    /// [`Error::InvalidSetting`] for a bad configuration,
    /// [`Error::TooManyBiasedPairs`] for pair biases on more than
    /// [`MAX_BIASED_PAIRS`] pairs, [`Error::TooFewTransmitters`] for an
    /// empty layout, [`Error::InvalidSetting`] for more than
    /// [`MAX_TRANSMITTERS`](crate::estimator::MAX_TRANSMITTERS) transmitters and
    /// [`Error::NonFiniteCoordinate`] for one not at a finite position.
    pub fn new(config: TightEkfConfig, transmitters: &[Transmitter], body: Body) -> Result<Self> {
        config.validate()?;
        check_layout(transmitters)?;
        let pairs = transmitters.len() * body.receiver_count();
        if config.pair_bias.is_some() && pairs > MAX_BIASED_PAIRS {
            return Err(Error::TooManyBiasedPairs {
                pairs,
                max: MAX_BIASED_PAIRS,
            });
        }
        let layout = sensors::StateLayout::of(config.motion, config.sensors())?;
        // Two cycles of every transmitter: a start needs one, and a restart
        // keeps the one in which the track was lost.
        let cycle = transmitters.len();
        let receivers = body.receiver_count().max(1);
        let mut filter = Self {
            model: FilterModel {
                config,
                process_noise: config.process_noise_densities(),
                rest_noise: config.rest_noise_densities(),
                smooth_noise: config.smooth_noise_densities(body.receiver_count()),
                layout,
                transmitters: transmitters.to_vec(),
                body,
            },
            live: Live {
                track: Tracks::Lost,
                recent: RecentFirings::new(2 * cycle),
                carried: None,
                start_problem: None,
                // A cycle, or more firings when a cycle holds too few ranges
                // to judge (a body of one receiver).
                divergence: Divergence::new(cycle.max(divergence::MIN_RANGES.div_ceil(receivers))),
                last_emission: f64::NEG_INFINITY,
                counts: Counts::default(),
                heading_known: false,
                search: (receivers == 1 && config.pair_bias.is_none())
                    .then(|| Box::new(HeadingSearch::new())),
                rest: Box::new(Rest::new()),
                // Wheels or a gyro measure the motion the mix would guess
                // at from the ranges alone (docs/maths.md §10.5e).
                mix: config
                    .motion_mix
                    .filter(|_| config.gyro.is_none() && config.odometry.is_none())
                    .map(|mix| Box::new(Mix::new(mix))),
            },
            history: None,
        };
        if config.max_delay > 0.0 {
            filter.history = Some(Box::new(History::new(&filter.live, config.max_delay)));
        }
        Ok(filter)
    }

    /// Fuses `measurement`, taken at `time` (seconds), now: a measurement
    /// of a kind defined outside the crate, through the [`Measurement`]
    /// trait (see [`measure`](crate::track::measure)). It is gated,
    /// retried as the manoeuvre it names and counted as a sensor reading
    /// (see [`readings`](Self::readings)); before the filter has started it
    /// waits, as readings do. Returns the estimate after it.
    ///
    /// # Errors
    /// As a sensor input: [`Error::InvalidEventTime`],
    /// [`Error::NonIncreasingTime`] for a time before the track's,
    /// [`Error::TooFarAhead`]; [`Error::InvalidMeasurementRow`] for a row
    /// outside the state or not finite (the filter is then unchanged);
    /// [`Error::InvalidSetting`] with [`TightEkfConfig::max_delay`] set, as
    /// the history could not fuse it again after a late input.
    pub fn fuse_measurement(
        &mut self,
        time: f64,
        measurement: &impl Measurement,
    ) -> Result<Option<PoseEstimate>> {
        if self.history.is_some() {
            return Err(Error::InvalidSetting {
                name: "max_delay (a measurement fused directly cannot be replayed after a late input)",
                value: self.model.config.max_delay,
            });
        }
        self.fuse_reading(time, measurement)
    }

    /// Ranges rejected by the χ² gate so far.
    #[must_use]
    pub fn rejected_ranges(&self) -> usize {
        self.live.counts.rejected
    }

    /// Ranges fused so far.
    #[must_use]
    pub fn accepted_ranges(&self) -> usize {
        self.live.counts.accepted
    }

    /// Times the filter lost track (a window of firings that mostly
    /// misfit, two cycles of manoeuvres, or a gap longer than
    /// [`TightEkfConfig::max_gap`]) and started again from fresh ranges.
    #[must_use]
    pub fn restarts(&self) -> usize {
        self.live.counts.restarts
    }

    /// Sensor readings (gyro, odometry, heading) fused so far, refused by
    /// the gate, and received before the filter had started (not fused).
    #[must_use]
    pub fn readings(&self) -> (usize, usize, usize) {
        let c = &self.live.counts;
        (c.readings, c.rejected_readings, c.readings_waiting)
    }

    /// Firings treated as manoeuvres so far (see
    /// [`TightEkfConfig::manoeuvre_speed_sigma`]).
    #[must_use]
    pub fn manoeuvres(&self) -> usize {
        self.live.counts.manoeuvres
    }

    /// The names of the state's entries in slot order: the motion model's
    /// ([`MotionModel::state_names`](crate::MotionModel::state_names)), the
    /// sensors' (`gyro_bias`, `speed_scale`, `yaw_rate_scale`, as
    /// configured), then `bias_T_R` for each transmitter–receiver pair with
    /// [`TightEkfConfig::pair_bias`].
    pub fn state_names(&self) -> impl Iterator<Item = String> + '_ {
        let receivers = self.model.body.receiver_count();
        let biases = self
            .model
            .config
            .pair_bias
            .map_or(0, |_| self.model.pairs());
        self.model
            .config
            .motion
            .state_names()
            .chain(self.model.layout.sensor_states().map(|s| s.state.name))
            .map(str::to_owned)
            .chain((0..biases).map(move |k| format!("bias_{}_{}", k / receivers, k % receivers)))
    }

    /// The whole state in use (see [`state_names`](Self::state_names)), its
    /// covariance and time; `None` before the first fix. Allocates: for
    /// inspection, not for a control loop (use
    /// [`estimate`](Estimator::estimate) there).
    #[must_use]
    pub fn state(&self) -> Option<StateEstimate> {
        self.predicted_state(f64::NEG_INFINITY)
    }

    /// The mean and standard deviation of the state named `name` (as
    /// [`MotionModel::state_names`](crate::MotionModel::state_names): `"speed"`, `"yaw_rate"`, …); `None`
    /// before the first fix or if the model has no such state.
    #[must_use]
    pub fn state_entry(&self, name: &str) -> Option<(f64, f64)> {
        let sensor = || {
            let mut states = self.model.layout.sensor_states();
            states.find(|s| s.state.name == name).map(|s| s.slot)
        };
        let k = self.model.config.motion.slot(name).or_else(sensor)?;
        let (mean, variance) = self.reported_entry(k)?;
        Some((mean, variance.sqrt()))
    }

    /// The reported mean and variance of state `k` (see
    /// [`reported`](Self::reported)), mixed with the smooth track's while
    /// a motion mix runs.
    fn reported_entry(&self, k: usize) -> Option<(f64, f64)> {
        let own = self.reported().core()?.entry(k);
        Some(match self.reported_mix() {
            Some(mix) => mix.entry(own, k, self.slot_role(k).angle),
            None => own,
        })
    }

    /// The estimated bias of the range from `transmitter` to `receiver`
    /// (indices), metres, and its standard deviation; `None` without
    /// [`TightEkfConfig::pair_bias`], before the first fix, or for an index
    /// out of range.
    #[must_use]
    pub fn pair_bias(&self, transmitter: usize, receiver: usize) -> Option<(f64, f64)> {
        let receivers = self.model.body.receiver_count();
        if transmitter >= self.model.transmitters.len() || receiver >= receivers {
            return None;
        }
        self.model.config.pair_bias?;
        let k = self.model.first_bias() + transmitter * receivers + receiver;
        let (mean, variance) = self.reported_entry(k)?;
        Some((mean, variance.sqrt()))
    }

    /// The motion mix, while its mixture is reported: not while the copy
    /// held at rest leads.
    fn reported_mix(&self) -> Option<&Mix> {
        if self.live.rest.leading().is_some() {
            return None;
        }
        self.live.mix.as_deref()
    }

    /// The track whose estimate is reported: the copy held at rest while
    /// the ranges favour it, else the track.
    fn reported(&self) -> &Tracks {
        if matches!(self.live.track, Tracks::Lost) {
            return &self.live.track;
        }
        self.live.rest.leading().unwrap_or(&self.live.track)
    }

    /// Starts the track from `start`, pair biases (if any) at zero with
    /// their stationary spread.
    fn initialise(&mut self, start: &Start) {
        let c = &self.model.config;
        let bias_variance = c.pair_bias.map_or(0.0, |b| b.sigma * b.sigma);
        let at_rest = self.at_rest(start);
        let mut start = *start;
        if at_rest {
            // Held from the first estimate: speeds and rates zero and certain.
            for (i, slot) in self.model.own_states().iter().enumerate() {
                if !slot.angle {
                    let k = FIRST_OWN + i;
                    start.x[k] = 0.0;
                    start.p.row_mut(k).fill(0.0);
                    start.p.column_mut(k).fill(0.0);
                }
            }
        }
        // A search running gives the track back the rate sensors' states
        // its hypotheses held fixed.
        if let Some(search) = self.live.search.as_deref_mut() {
            search.clear(&mut self.live.track);
        }
        // What the sensors' states learnt survives a restart: a gyro's
        // bias and the wheels' scales do not change with the robot's place.
        let learnt = self.model.layout.sensor_states.map(|state| {
            let slot = state?.slot;
            Some((slot, self.live.track.core()?.entry(slot)))
        });
        self.live.track = Tracks::from_start(&self.model, &start, bias_variance, at_rest);
        if let Some(track) = self.live.track.core_mut() {
            for (slot, (mean, variance)) in learnt.into_iter().flatten() {
                track.set_entry(slot, mean, variance);
            }
        }
        self.live.heading_known = start.p[(PSI, PSI)] < HEADING_FOUND * HEADING_FOUND;
        self.live.counts.starts += 1;
        self.live.rest.clear();
        self.park_mix();
        self.live.divergence.clear();
        self.live.start_problem = None;
        self.live.counts.consecutive_manoeuvres = 0;
        self.live.counts.since_heading_fit = 0;
    }

    /// Whether a start finds the body at rest, to hold it there (with
    /// [`TightEkfConfig::stationary_start`]): its speeds and rates within
    /// two standard deviations of zero, and the speed below 5 cm/s.
    fn at_rest(&self, start: &Start) -> bool {
        if !self.model.config.stationary_start {
            return false;
        }
        self.model
            .may_be_standing(|k| start.x[k], |k| start.p[(k, k)])
    }

    /// Tries to start from the recent firings, once they hold a cycle of
    /// every transmitter.
    fn try_start(&mut self) {
        let (heard, _) = self.live.recent.coverage();
        if heard < self.model.transmitters.len() {
            return;
        }
        match start::fit(&self.model, &self.live.recent, self.live.carried) {
            Ok(start) => self.initialise(&start),
            Err(problem) => self.live.start_problem = Some(problem),
        }
    }

    /// Starts again from this firing on when ranges come back after more
    /// than [`TightEkfConfig::max_gap`].
    fn restart_after_gap(&mut self, time: f64) {
        let Some(track) = self.live.track.core() else {
            return;
        };
        if time - track.time() > self.model.config.max_gap {
            self.live.carried = Some(Carried::from_track(track.entry(ALPHA), track.entry(Z)));
            self.live.track = Tracks::Lost;
            self.live.rest.clear();
            self.park_mix();
            self.live.recent.keep_last(1);
            self.live.counts.restarts += 1;
        }
    }

    /// Fuses a firing's arrivals into the track; a window of misfits (or
    /// two cycles of manoeuvres) loses it, to be started again from the
    /// firings of that window.
    /// `more_of_the_last`: the arrivals belong to the previous event's
    /// firing, delivered apart, and count with it.
    fn fuse(
        &mut self,
        transmitter: usize,
        arrivals: &[Arrival],
        more_of_the_last: bool,
    ) -> Result<()> {
        if self.live.track.core().is_none() {
            return Ok(());
        }
        self.live.rest.consider(&self.model, &self.live.track);
        // An event may bring no usable range (an arrival delivered apart).
        let predicted_for = match (self.live.track.core(), arrivals.first()) {
            (Some(track), Some(first)) => first.received - track.time(),
            _ => 0.0,
        };
        let searching = self.live.search.is_some() && !self.live.heading_known;
        // A firing that ends the held copy's lead shows the robot setting
        // off (docs/maths.md §10.5b).
        let was_leading = self.live.rest.leading().is_some();
        let fused = match self.live.search.as_deref_mut() {
            Some(search) if searching => {
                if let Some(mix) = self.live.mix.as_deref_mut() {
                    mix.park();
                }
                let fused = search.fuse_firing(
                    &self.model,
                    &self.live.track,
                    transmitter,
                    arrivals,
                    &mut self.live.counts,
                )?;
                // Standing, the heading no range sees does not matter: the
                // held copy is weighed against the likeliest hypothesis.
                self.live
                    .rest
                    .fuse_firing(&self.model, transmitter, arrivals, &fused);
                if was_leading && self.live.rest.leading().is_none() {
                    // The firing that ends the copy's lead shows the tag
                    // setting off: each hypothesis has stood beside it, its
                    // speed spread a standing tag's.
                    search.set_off(&self.model);
                }
                fused
            }
            _ => {
                if was_leading {
                    self.live.rest.keep_before(&self.live.track);
                }
                let counts = self.live.counts;
                let mixing = self.mix_before(arrivals, was_leading);
                let fused = self.fuse_track(transmitter, arrivals, mixing)?;
                if let Some(mix) = self.live.mix.as_deref_mut().filter(|_| mixing) {
                    mix.fuse_firing(&self.model, transmitter, arrivals, &fused);
                }
                self.live
                    .rest
                    .fuse_firing(&self.model, transmitter, arrivals, &fused);
                if was_leading && self.live.rest.leading().is_none() {
                    self.fuse_set_off(transmitter, arrivals, fused, counts)
                } else {
                    fused
                }
            }
        };
        let track = self.live.track.core_mut().expect("checked above");
        self.live.counts.firings += 1;
        // Each step checks the covariance's diagonal; this, the whole of it,
        // now and then, as rounding would break it slowly if at all.
        let unsound = (self.live.counts.firings.is_multiple_of(FULL_CHECK_INTERVAL)
            || predicted_for > LONG_PREDICTION)
            && !track.covariance_is_sound();
        let manoeuvring =
            self.live.counts.consecutive_manoeuvres > 2 * self.model.transmitters.len();
        let ranges = fused.accepted + fused.rejected;
        let diverged = if more_of_the_last {
            self.live
                .divergence
                .record_more(ranges, fused.rejected, fused.nis)
        } else {
            self.live
                .divergence
                .record(ranges, fused.rejected, fused.nis)
        };
        if track.at_rest() && self.live.divergence.misfits() {
            // A cycle of ranges a little off: the body creeps away.
            track.leave_rest(&self.model);
        }
        if diverged || manoeuvring || unsound {
            // No motion change explains a cycle of misfits (or the
            // covariance no longer describes any state): start again from
            // that cycle rather than coast on a wrong state.
            self.live.carried = Some(Carried::from_track(track.entry(ALPHA), track.entry(Z)));
            self.live.track = Tracks::Lost;
            self.live.rest.clear();
            self.park_mix();
            self.live.recent.keep_last(self.live.divergence.firings());
            self.live.counts.restarts += 1;
            self.try_start();
        } else {
            self.find_heading();
        }
        Ok(())
    }

    /// Before a firing into the moving track: runs the motion mix, if there
    /// is one, when the track moves and is reported (not held, not just
    /// set off), else parks it; whether it runs.
    fn mix_before(&mut self, arrivals: &[Arrival], was_leading: bool) -> bool {
        let Some(mix) = self.live.mix.as_deref_mut() else {
            return false;
        };
        let moving = self.live.track.core().is_some_and(|t| !t.at_rest());
        match arrivals.first() {
            Some(first) if moving && !was_leading => {
                mix.interact(&self.model, &self.live.track, first.received);
                true
            }
            _ => {
                mix.park();
                false
            }
        }
    }

    /// Stops the motion mix (see `mix`): what is done next to the track is
    /// done to it alone.
    fn park_mix(&mut self) {
        if let Some(mix) = self.live.mix.as_deref_mut() {
            mix.park();
        }
    }

    /// Fuses again a firing that ended the held copy's lead, from the
    /// moving track before it with its speed as unknown as when a hold ends
    /// (the robot may have set off). Kept if the ranges favour it over
    /// `first`, the firing as the moving track first took it, and it shows
    /// the robot clearly moving; else the first take stands. `counts`: the
    /// filter's counts before the firing (docs/maths.md §10.5b).
    fn fuse_set_off(
        &mut self,
        transmitter: usize,
        arrivals: &[Arrival],
        first: Fused,
        counts: Counts,
    ) -> Fused {
        let first_counts = self.live.counts;
        self.live.rest.swap_before(&mut self.live.track);
        self.live.counts = counts;
        let track = self.live.track.core_mut().expect("the caller checked");
        track.leave_rest(&self.model);
        match self.fuse_track(transmitter, arrivals, true) {
            Ok(widened)
                if widened.log_likelihood > first.log_likelihood
                    && self
                        .live
                        .track
                        .core()
                        .is_some_and(|t| t.clearly_moving(&self.model)) =>
            {
                widened
            }
            _ => {
                self.live.rest.swap_before(&mut self.live.track);
                self.live.counts = first_counts;
                first
            }
        }
    }

    /// Fuses a firing into the moving track, scored if `score` or while a
    /// held copy runs (to weigh the two).
    fn fuse_track(
        &mut self,
        transmitter: usize,
        arrivals: &[Arrival],
        score: bool,
    ) -> Result<Fused> {
        let score = score || self.live.rest.is_active();
        let track = self.live.track.core_mut().expect("the caller checked");
        track.fuse_firing(
            &self.model,
            transmitter,
            arrivals,
            &mut self.live.counts,
            score,
        )
    }

    /// A track of one receiver: before its heading is known, the heading
    /// search (see `heading_search`) runs; after, a speed clearly negative
    /// is the same course driven forward with the heading turned by π.
    /// Without a search (a track with pair biases), the heading stays
    /// unknown (the linearised update would otherwise claim one from noise
    /// in a speed near zero) and is refitted from the recent firings once a
    /// cycle, until a fit knows it.
    fn find_heading(&mut self) {
        if self.model.body.receiver_count() > 1 {
            return;
        }
        if !self.live.heading_known
            && let Some(search) = self.live.search.as_deref_mut()
        {
            // The speed's sign is measured only by odometry.
            let reverse = self.model.config.odometry.is_none();
            let found = HEADING_FOUND * HEADING_FOUND;
            self.live.heading_known = search.settle(&mut self.live.track, found, reverse);
            return;
        }
        let Some(track) = self.live.track.core_mut() else {
            return;
        };
        if self.live.heading_known {
            let (speed, variance) = track.entry(FIRST_OWN);
            if speed < -3.0 * variance.sqrt() {
                track.reverse_course();
                self.park_mix();
            }
            return;
        }
        track.forget_heading(start::UNKNOWN_HEADING_VARIANCE);
        self.live.counts.since_heading_fit += 1;
        if self.live.counts.since_heading_fit < self.model.transmitters.len() {
            return;
        }
        self.live.counts.since_heading_fit = 0;
        let carried = Carried::from_track(track.entry(ALPHA), track.entry(Z));
        if let Some(start) = start::fit(&self.model, &self.live.recent, Some(carried))
            .ok()
            .filter(|s| s.p[(PSI, PSI)] < HEADING_FOUND * HEADING_FOUND)
        {
            self.initialise(&start);
        }
    }

    /// Fuses a reading of the robot's own sensors at `time`; before the
    /// track has started it has nothing to correct, and waits.
    fn fuse_reading(
        &mut self,
        time: f64,
        reading: &dyn Measurement,
    ) -> Result<Option<PoseEstimate>> {
        if !time.is_finite() {
            return Err(Error::InvalidEventTime(time));
        }
        let Some(track) = self.live.track.core_mut() else {
            self.live.counts.readings_waiting += 1;
            return Ok(None);
        };
        if time < track.time() - READING_LAG {
            return Err(Error::NonIncreasingTime {
                previous: track.time(),
                current: time,
            });
        }
        let (ahead, max) = (time - track.time(), self.model.config.max_gap);
        if ahead > max {
            // The ranges restart the track after such a gap; a reading
            // alone cannot.
            return Err(Error::TooFarAhead { ahead, max });
        }
        let taken = match self.live.search.as_deref_mut() {
            Some(search) if !self.live.heading_known && search.is_seeded() => {
                if let Some(mix) = self.live.mix.as_deref_mut() {
                    mix.park();
                }
                let taken = search.fuse_reading(&self.model, time, reading)?;
                search.report(&mut self.live.track);
                taken
            }
            _ => {
                let taken = track.fuse_reading(&self.model, time, reading)?;
                if let Some(mix) = self.live.mix.as_deref_mut() {
                    mix.fuse_reading(&self.model, time, reading);
                }
                taken
            }
        };
        self.live.rest.fuse_reading(&self.model, time, reading);
        if taken {
            self.live.counts.readings += 1;
        } else {
            self.live.counts.rejected_readings += 1;
        }
        Ok(self.estimate())
    }

    /// The event's usable ranges in order of reception time `t_emit + d/c`,
    /// sorted by insertion as they are read (a handful, usually in order
    /// already); returns how many.
    fn sorted_arrivals(&self, event: &MeasurementEvent, arrivals: &mut [Arrival]) -> usize {
        let config = &self.model.config;
        let mut n = 0;
        let flight_per_metre = 1.0 / config.speed_of_sound;
        for (j, range) in event.ranges().iter().enumerate() {
            // Finite and positive already (the event's invariant).
            if let Some(d) = range.filter(|d| *d <= config.max_range) {
                let arrival = Arrival {
                    received: event.emitted_at() + d * flight_per_metre,
                    receiver: j,
                    range: d,
                    variance: event.range_sigma(j, config.range_sigma).powi(2),
                };
                let mut slot = n;
                while slot > 0 && arrivals[slot - 1].received > arrival.received {
                    arrivals[slot] = arrivals[slot - 1];
                    slot -= 1;
                }
                arrivals[slot] = arrival;
                n += 1;
            }
        }
        n
    }
}

impl TightEkf {
    /// An input, through the history when there is one: in order, it is
    /// recorded and fused; late, the filter goes back to the last state
    /// saved before it and fuses it and everything after again.
    fn push_in_order(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        let Some(mut history) = self.history.take() else {
            return self.fuse_input(input);
        };
        let result = if input.time() >= history.latest() {
            history.record(&self.live, input);
            self.fuse_input(input)
        } else {
            self.replay(&mut history, input)
        };
        self.history = Some(history);
        result
    }

    /// Fuses a late input at its time, and every later one again.
    fn replay(
        &mut self,
        history: &mut History<Live>,
        late: &Input,
    ) -> Result<Option<PoseEstimate>> {
        let mut k = history.rewind(&mut self.live, late)?;
        history.replaying = true;
        // The late input's own result is the one reported; the others
        // gave theirs when they came.
        let mut result = Ok(None);
        while let Some(input) = history.input(k) {
            history.replayed(&self.live, k);
            let outcome = self.fuse_input(&input);
            if input == *late {
                result = outcome;
            }
            k += 1;
        }
        history.replaying = false;
        result.map(|_| self.estimate())
    }

    /// Fuses one firing's ranges now.
    fn fuse_event(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
        check_event(
            event,
            self.live.last_emission,
            self.model.transmitters.len(),
            self.model.body.receiver_count(),
        )?;
        self.live.last_emission = event.emitted_at();
        let mut arrivals = [Arrival::default(); MAX_RECEIVERS];
        let n = self.sorted_arrivals(event, &mut arrivals);
        self.live
            .recent
            .forget_before(event.emitted_at() - self.model.config.max_gap);
        let more_of_the_last =
            self.live
                .recent
                .push(event.transmitter(), event.emitted_at(), &arrivals[..n]);
        if n > 0 {
            self.restart_after_gap(event.emitted_at());
        }
        if matches!(self.live.track, Tracks::Lost) {
            self.try_start();
        } else {
            self.fuse(event.transmitter(), &arrivals[..n], more_of_the_last)?;
        }
        Ok(self.estimate())
    }

    /// Fuses one input now, at its time.
    fn fuse_input(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        let config = &self.model.config;
        let time = input.time();
        if !input_is_finite(input) {
            return Err(Error::InvalidSetting {
                name: "sensor reading",
                value: f64::NAN,
            });
        }
        match *input {
            Input::Ranges(ref event) => self.fuse_event(event),
            Input::Gyro(g) if let Some(gyro) = config.gyro => {
                self.fuse_reading(time, &GyroRate::new(g.yaw_rate, &gyro))
            }
            Input::Odometry(o) if let Some(wheels) = config.odometry => {
                let reading = WheelOdometry::new(o.speed, o.yaw_rate, &wheels);
                self.fuse_reading(time, &reading)
            }
            Input::Heading(h) => self.fuse_reading(time, &CompassHeading::new(h.heading, h.sigma)),
            Input::Height(h) if let Some(barometer) = config.barometer => {
                self.fuse_reading(time, &BarometricHeight::new(h.height, &barometer))
            }
            other => Err(Error::UnsupportedInput(other.kind())),
        }
    }
}

/// Whether a sensor input's values are finite (the inputs' fields are
/// public), and a heading's σ positive; ranges are checked as events.
fn input_is_finite(input: &Input) -> bool {
    match *input {
        Input::Gyro(g) => g.yaw_rate.is_finite(),
        Input::Odometry(o) => o.speed.is_finite() && o.yaw_rate.is_finite(),
        Input::Heading(h) => h.heading.is_finite() && h.sigma.is_finite() && h.sigma > 0.0,
        Input::Height(h) => h.height.is_finite(),
        Input::Ranges(_) | Input::Pose { .. } => true,
    }
}

impl Estimator for TightEkf {
    fn push(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        self.push_in_order(input)
    }

    fn accepts(&self, kind: InputKind) -> bool {
        let config = &self.model.config;
        match kind {
            InputKind::Ranges | InputKind::Heading => true,
            InputKind::Gyro => config.gyro.is_some(),
            InputKind::Odometry => config.odometry.is_some(),
            InputKind::Height => config.barometer.is_some(),
            _ => false,
        }
    }

    fn pose_at(&self, time: f64) -> Result<PoseEstimate> {
        // Only the estimate's time is checked: the estimate itself (a
        // mixture, with the mix running) would be work thrown away.
        let track = self.reported().core();
        let estimated_at = check_query(time, track.map(|t| t.time()), || self.no_estimate())?;
        let track = track.expect("checked: there is an estimate");
        let (ahead, max) = (time - estimated_at, self.model.config.max_gap);
        if ahead > max {
            // The filter itself starts again after such a gap.
            return Err(Error::TooFarAhead { ahead, max });
        }
        let pose = track.pose_at(&self.model, time);
        let pose = match self.reported_mix() {
            Some(mix) => mix.pose(pose, |t| Some(t.core()?.pose_at(&self.model, time))),
            None => pose,
        };
        // Every value looked at (`&`, not `&&`): no branch per value, and
        // the loop vectorises.
        let all_finite = |values: &[f64]| values.iter().fold(true, |ok, v| ok & v.is_finite());
        let finite = all_finite(pose.pose.position.coords.as_slice())
            && pose.covariance.is_some_and(|c| all_finite(c.as_slice()));
        if finite {
            Ok(pose)
        } else {
            Err(Error::CovarianceNotPositive)
        }
    }

    fn update(&mut self, event: &MeasurementEvent) -> Result<Option<PoseEstimate>> {
        if self.history.is_some() {
            return self.push_in_order(&Input::Ranges(*event));
        }
        self.fuse_event(event)
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        let own = self.reported().core()?.pose();
        Some(match self.reported_mix() {
            Some(mix) => mix.pose(own, |t| Some(t.core()?.pose())),
            None => own,
        })
    }

    fn no_estimate(&self) -> Option<NoEstimate> {
        if self.live.track.core().is_some() {
            return None;
        }
        if self.live.last_emission == f64::NEG_INFINITY {
            return Some(NoEstimate::NoEvents);
        }
        let transmitters = self.model.transmitters.len();
        let (heard, _) = self.live.recent.coverage();
        Some(match self.live.start_problem {
            Some(problem) if heard >= transmitters => NoEstimate::StartFailed(problem),
            _ => NoEstimate::Starting {
                heard,
                transmitters,
            },
        })
    }
}

impl Smoothable for TightEkf {
    fn predicted_state(&self, time: f64) -> Option<StateEstimate> {
        let len = self.model.state_len();
        let track = self.reported().core()?;
        // No prediction across a gap the filter itself would not bridge.
        if time - track.time() > self.model.config.max_gap {
            return None;
        }
        let own = track.state(&self.model, len, time);
        let state = match self.reported_mix() {
            Some(mix) => mix.state(
                own,
                |t| Some(t.core()?.state(&self.model, len, time)),
                |k| self.slot_role(k).angle,
            ),
            None => own,
        };
        Some(state).filter(|s| {
            s.mean
                .iter()
                .chain(s.covariance.iter())
                .all(|v| v.is_finite())
        })
    }

    fn slot_role(&self, slot: usize) -> SlotRole {
        let first_bias = self.model.first_bias();
        match slot.checked_sub(FIRST_OWN) {
            None => SlotRole {
                angle: slot == PSI,
                ..SlotRole::default()
            },
            Some(i) if slot < self.model.config.motion.state_len() => {
                let own = self.model.own_states()[i];
                SlotRole {
                    angle: own.angle,
                    reverses: own.reverses,
                    shared_prior: None,
                }
            }
            // A sensor state: both passes start from its prior.
            Some(_) if slot < first_bias => {
                let state = self.model.layout.sensor_state_at(slot);
                SlotRole {
                    angle: false,
                    reverses: state.is_some_and(|s| s.state.reverses),
                    shared_prior: state.map(|s| s.state.prior),
                }
            }
            // A pair bias: both passes start from its stationary prior.
            Some(_) => SlotRole {
                shared_prior: self.model.config.pair_bias.map(|b| b.sigma * b.sigma),
                ..SlotRole::default()
            },
        }
    }

    fn transition(&self, time: f64) -> Option<nalgebra::DMatrix<f64>> {
        let track = self.reported().core()?;
        Some(track.transition(&self.model, self.model.state_len(), time))
    }

    /// On the trolley analog the full-state smoother's passes, each a
    /// mixture, disagreed beyond their covariances on more epochs and lost
    /// a third of the smoothed heading: its backward pass runs the
    /// configured model alone.
    fn single_track(mut self) -> Self {
        self.live.mix = None;
        self
    }

    fn lineage(&self) -> u64 {
        let c = &self.live.counts;
        // While a body of one receiver searches for its heading, the track
        // reported is the likeliest hypothesis of the moment: no lineage.
        if self.live.search.is_some() && !self.live.heading_known {
            return u64::MAX - (c.firings + c.readings + c.rejected_readings) as u64;
        }
        2 * c.starts as u64 + u64::from(self.live.rest.leading().is_some())
    }
}

impl Reversible for TightEkf {
    fn propagation_speed(&self) -> f64 {
        self.model.config.speed_of_sound
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::MotionModel;
    use approx::assert_relative_eq;
    use nalgebra::SVector;

    fn filter(motion: MotionModel) -> TightEkf {
        let config = TightEkfConfig {
            motion,
            ..TightEkfConfig::default()
        };
        TightEkf::new(
            config,
            &crate::geometry::paper_layout_sloped(),
            Body::paper(),
        )
        .unwrap()
    }

    /// The interaction of two tracks (docs/maths.md §10.5e): the smooth
    /// one moves toward the agile one by its share, its covariance takes in
    /// the agile one's and the spread between them, and it stays sound;
    /// tracks of two sizes are left as they are.
    #[cfg(feature = "sim")]
    #[test]
    fn the_smooth_track_is_drawn_toward_the_agile_one_by_its_share() {
        let mut f = filter(MotionModel::ConstantTurnRate);
        let scenario = crate::sim::Scenario::paper(1.0);
        for firing in scenario.simulate(3).unwrap().take(40) {
            f.update(&firing.event).unwrap();
        }
        let agile = f.live.track.clone();
        let mut smooth = agile.clone();
        let k = FIRST_OWN;
        let (v, pv) = agile.core().unwrap().entry(k);
        smooth.core_mut().unwrap().set_entry(k, v + 0.1, 4.0 * pv);
        smooth.core_mut().unwrap().set_smooth();
        let mut s = smooth.clone();
        assert!(agile.mix_into(&mut s, &f.model, 0.3));
        let s = s.core().unwrap();
        let d: f64 = -0.1;
        assert_relative_eq!(s.entry(k).0, v + 0.1 + 0.3 * d, epsilon = 1e-12);
        assert_relative_eq!(
            s.entry(k).1,
            0.7 * 4.0 * pv + 0.3 * pv + 0.3 * 0.7 * d * d,
            epsilon = 1e-12
        );
        // The rest of the state, alike in both, is unchanged.
        let x = crate::track::motion::X;
        assert_relative_eq!(
            s.entry(x).0,
            agile.core().unwrap().entry(x).0,
            epsilon = 1e-12
        );
        assert!(s.covariance_is_sound());
        let mut lost = Tracks::Lost;
        assert!(!agile.mix_into(&mut lost, &f.model, 0.3));
        assert!(lost.core().is_none());
    }

    /// [`FilterModel::arrival_row`] with the filter's motion model.
    struct Row<'a, const N: usize> {
        filter: &'a TightEkf,
        x: SVector<f64, N>,
        pair: (usize, usize),
    }

    impl<const N: usize> crate::track::motion::MotionVisitor for Row<'_, N> {
        type Output = (SVector<f64, N>, f64);
        fn visit<M: crate::track::motion::Motion>(self, motion: M) -> Self::Output {
            let (i, j) = self.pair;
            // At a reception 3 ms after the state's time, through the motion.
            let x = &self.x;
            self.filter
                .model
                .arrival_row(motion, x, x[PSI].sin_cos(), 0.003, i, j)
        }
    }

    /// `pose_at`'s shortcut (only the pose rows of the prediction) gives
    /// what the whole prediction gives, for every model, with sensor states
    /// and with pair biases.
    #[cfg(feature = "sim")]
    #[test]
    fn pose_at_is_the_pose_part_of_the_full_prediction() {
        use crate::sim::Scenario;
        use crate::track::{GyroSettings, OdometrySettings, PairBiasSettings};
        let scenario = Scenario::paper(0.8);
        for &motion in MotionModel::ALL {
            for extra in 0..3 {
                let mut config = TightEkfConfig {
                    motion,
                    ..TightEkfConfig::default()
                };
                match extra {
                    1 => {
                        config.odometry = Some(OdometrySettings::default());
                        if motion.slot("yaw_rate").is_some() {
                            config.gyro = Some(GyroSettings::default());
                        }
                    }
                    2 => {
                        config.pair_bias = Some(PairBiasSettings {
                            sigma: 0.01,
                            correlation_time: 1.0,
                        });
                    }
                    _ => {}
                }
                let mut f =
                    TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
                for firing in scenario.simulate(2).unwrap().take(40) {
                    f.update(&firing.event).unwrap();
                }
                let now = f.estimate().unwrap().time;
                // The mix runs but with wheels or a gyro: the mixture's
                // prediction is checked too.
                let mixing = f.reported_mix().is_some_and(|m| m.is_running());
                assert_eq!(mixing, extra != 1, "{motion:?} {extra}");
                for ahead in [0.0, 0.01, 0.05, 0.3] {
                    let quick = f.pose_at(now + ahead).unwrap();
                    let full = f.predicted_state(now + ahead).unwrap();
                    let p = quick.pose.position;
                    for (k, v) in [p.x, p.y, p.z].into_iter().enumerate() {
                        assert_relative_eq!(v, full.mean[k], epsilon = 1e-12);
                    }
                    let dpsi = crate::geometry::wrap_angle(quick.pose.heading - full.mean[PSI]);
                    assert!(dpsi.abs() < 1e-12, "{motion:?} {extra} {ahead}");
                    let c = quick.covariance.unwrap();
                    for i in 0..4 {
                        for j in 0..4 {
                            assert_relative_eq!(
                                c[(i, j)],
                                full.covariance[(i, j)],
                                epsilon = 1e-15,
                                max_relative = 1e-9
                            );
                        }
                    }
                }
            }
        }
    }

    fn check_range_rows<const N: usize>(f: &TightEkf, x: SVector<f64, N>) {
        let range = |x: &SVector<f64, N>, i, j| {
            f.model.config.motion.visit(Row {
                filter: f,
                x: *x,
                pair: (i, j),
            })
        };
        for (i, j) in [(0, 0), (1, 1), (2, 2), (3, 3), (2, 0)] {
            let (row, _) = range(&x, i, j);
            for k in 0..N {
                let step = 1e-6;
                let (mut up, mut down) = (x, x);
                up[k] += step;
                down[k] -= step;
                let numeric = (range(&up, i, j).1 - range(&down, i, j).1) / (2.0 * step);
                assert_relative_eq!(row[k], numeric, epsilon = 1e-8);
            }
        }
    }

    #[test]
    fn range_rows_match_finite_differences() {
        let x = [1.3, 2.2, 0.1, -2.4, 1.003, 0.7, 0.2, 0.3];
        for &motion in MotionModel::ALL {
            match motion.state_len() {
                6 => check_range_rows(&filter(motion), SVector::<f64, 6>::from_fn(|i, _| x[i])),
                7 => check_range_rows(&filter(motion), SVector::<f64, 7>::from_fn(|i, _| x[i])),
                _ => check_range_rows(&filter(motion), SVector::<f64, 8>::from_fn(|i, _| x[i])),
            }
        }
    }

    #[test]
    fn state_names_follow_the_model_and_the_biases() {
        let f = filter(MotionModel::Sideslip);
        let names: Vec<String> = f.state_names().collect();
        assert_eq!(
            names,
            [
                "x", "y", "z", "heading", "alpha", "speed", "yaw_rate", "sideslip"
            ]
        );
        let config = TightEkfConfig {
            pair_bias: Some(PairBiasSettings {
                sigma: 0.01,
                correlation_time: 5.0,
            }),
            ..TightEkfConfig::default()
        };
        let f = TightEkf::new(
            config,
            &crate::geometry::paper_layout_sloped(),
            Body::paper(),
        )
        .unwrap();
        let names: Vec<String> = f.state_names().collect();
        assert_eq!(names.len(), 7 + 16);
        assert_eq!(names[7], "bias_0_0");
        assert_eq!(names[22], "bias_3_3");
    }

    #[test]
    fn known_temperature_tightens_the_alpha_prior() {
        let c = TightEkfConfig::default()
            .with_known_temperature(25.0, 0.5)
            .unwrap();
        assert_relative_eq!(
            c.speed_of_sound,
            crate::ranging::speed_of_sound(25.0).unwrap()
        );
        assert!(c.alpha_prior_sigma < 0.001);
        assert!(
            TightEkfConfig::default()
                .with_known_temperature(25.0, f64::NAN)
                .is_err()
        );
    }
}
