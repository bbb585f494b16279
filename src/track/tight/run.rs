//! The tight filter's run: its track, the alternatives it keeps beside it
//! (the heading search, the copy held at rest, the motion mix), its start
//! and restart, and what it has counted. Everything that changes as the
//! filter runs, and so what the history saves; the [`System`] it runs in
//! is handed to every step.

use super::config::TightEkfConfig;
use super::divergence::{self, Divergence};
use super::firing::{Counts, Reception};
use super::heading_search::HeadingSearch;
use super::held::HeldCopy;
use super::history::Checkpoint;
use super::mix::Mix;
use super::recent::RecentFirings;
use super::sensor_check::{OdometryCheck, Shown, YawRateCheck};
use super::start::{self, Carried, Start};
use super::system::System;
use super::track::Track;
use crate::error::{Error, Result};
use crate::estimator::check_event;
use crate::event::MeasurementEvent;
use crate::geometry::MAX_RECEIVERS;
use crate::track::measure::Measurement;
use crate::track::measure::NoiseLearning;
use crate::track::measure::range_noise::NoiseLearner;
use crate::track::motion::{ALPHA, FIRST_OWN, PSI, X, Y, Z};
use crate::track::start_problem::StartProblem;

/// What changes as the filter runs: everything but its fixed model and its
/// history, and so what a checkpoint of the history saves.
#[derive(Debug, Clone)]
pub(super) struct RunState {
    pub track: Track,
    /// The latest firings, for a start or a restart.
    pub recent: RecentFirings,
    /// What a lost track knew that a restart keeps.
    pub carried: Option<Carried>,
    /// Why the latest try to start failed.
    pub start_problem: Option<StartProblem>,
    pub divergence: Divergence,
    pub last_emission: f64,
    pub counts: Counts,
    /// Whether the track knows its heading: always with two receivers or
    /// more; with one, once it has moved far enough for its course to show.
    pub heading_known: bool,
    /// For a body of one receiver (without pair biases), the headings
    /// tried while the track's is unknown.
    pub search: Option<Box<HeadingSearch>>,
    /// A copy of the track held at rest while it may be standing, reported
    /// while the ranges favour it (see `rest`).
    pub held: Box<HeldCopy>,
    /// With [`TightEkfConfig::motion_mix`], the track moved by the smooth
    /// model beside this one's (see `mix`).
    pub mix: Option<Box<Mix>>,
    /// With [`TightEkfConfig::noise_learning`], the ranges' noise learnt
    /// from the track's innovations.
    pub noise: Option<NoiseLearner>,
    /// Wheel odometry checked against the ranges.
    pub odometry_check: OdometryCheck,
    /// The gyro checked against the ranges.
    pub gyro_check: YawRateCheck,
    /// The height's σ the layout leaves, where the transmitters lie in the
    /// tags' plane (see [`System::unobservable_height`]); found at the first
    /// start.
    pub unobservable_height: Option<f64>,
}

impl Checkpoint for RunState {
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
        self.held.clone_from(&other.held);
        self.mix.clone_from(&other.mix);
        match (&mut self.noise, &other.noise) {
            (Some(noise), Some(other)) => noise.copy_from(other),
            (noise, other) => noise.clone_from(other),
        }
        self.odometry_check = other.odometry_check;
        self.gyro_check = other.gyro_check;
        self.unobservable_height = other.unobservable_height;
    }
}

/// Where the run stands: what takes the next firing, and what the track
/// does after it to know its heading. Every rule between the track and
/// the alternatives beside it (`alternatives`) goes by it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    /// No track: the firings wait for a start.
    Lost,
    /// A body of one receiver, its heading unknown: the heading search's
    /// hypotheses take the firings (the mix parked), the held copy beside
    /// the likeliest.
    Searching,
    /// A body of one receiver, its heading unknown and no search (it has
    /// pair biases): the track takes the firings, its heading forgotten
    /// and refitted from the recent firings once a cycle.
    Refitting,
    /// The heading known (or a body of several receivers): the track takes
    /// the firings, the held copy and the motion mix beside it.
    Tracking,
}

/// How much older than the track a sensor reading may be, seconds: the
/// track's time is its last range's reception, up to a flight time after
/// the firing; a reading from that interval is fused at the track's time
/// (a rate or heading changes little in 0.1 s).
const READING_LAG: f64 = 0.1;

/// The heading standard deviation a fit must reach for a body of one
/// receiver to know its heading, radians: 10°.
pub(super) const HEADING_FOUND: f64 = 0.175;

impl RunState {
    /// A run not started, of a filter of `config` for `transmitters`
    /// transmitters and a body of `receivers`.
    pub(super) fn new(config: &TightEkfConfig, transmitters: usize, receivers: usize) -> Self {
        // Two cycles of every transmitter: a start needs one, and a restart
        // keeps the one in which the track was lost.
        let cycle = transmitters;
        let receivers = receivers.max(1);
        Self {
            track: Track::Lost,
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
            held: Box::new(HeldCopy::new()),
            // Wheels measure the motion the mix would guess at from the
            // ranges alone (docs/maths.md §10.5e); a gyro only the turn
            // rate, and the speed is still the mix's to guess.
            mix: config
                .motion_mix
                .filter(|_| config.odometry.is_none())
                .map(|mix| Box::new(Mix::new(mix))),
            noise: config
                .noise_learning
                .filter(|l| {
                    l.beside_sensors || (config.odometry.is_none() && config.gyro.is_none())
                })
                // Pair biases model what wanders: only the white part is
                // learnt beside them.
                .map(|learning| NoiseLearning {
                    wandering: learning.wandering && config.pair_bias.is_none(),
                    ..learning
                })
                .map(|learning| NoiseLearner::new(learning, transmitters * receivers)),
            odometry_check: OdometryCheck::new(),
            gyro_check: YawRateCheck::new(),
            unobservable_height: None,
        }
    }

    /// Where the run stands (see [`Phase`]).
    pub(super) fn phase(&self, system: &System) -> Phase {
        if matches!(self.track, Track::Lost) {
            Phase::Lost
        } else if self.heading_known || system.body.receiver_count() > 1 {
            Phase::Tracking
        } else if self.search.is_some() {
            Phase::Searching
        } else {
            Phase::Refitting
        }
    }

    /// The reported mean and variance of state `k` (see
    /// [`reported`](Self::reported)), mixed with the smooth track's while
    /// a motion mix runs.
    pub(super) fn reported_entry(&self, system: &System, k: usize) -> Option<(f64, f64)> {
        let own = self.reported().active()?.entry(k);
        Some(match self.reported_mix() {
            Some(mix) => mix.entry(own, k, system.slot_role(k).angle),
            None => own,
        })
    }

    /// What the reported track shows of the motion the wheels read: its
    /// position, with σ, and its heading (see `sensor_check`).
    pub(super) fn shown_motion(&self, system: &System) -> Option<Shown> {
        let entry = |k| self.reported_entry(system, k);
        let (x, y, psi) = (entry(X)?, entry(Y)?, entry(PSI)?);
        let sigma = (0.5 * (x.1 + y.1)).max(0.0).sqrt();
        Some(Shown {
            position: ([x.0, y.0], sigma),
            heading: psi.0,
        })
    }

    /// The motion mix, while its mixture is reported: not while the copy
    /// held at rest leads.
    pub(super) fn reported_mix(&self) -> Option<&Mix> {
        if self.held.leading().is_some() {
            return None;
        }
        self.mix.as_deref()
    }

    /// The track whose estimate is reported: the copy held at rest while
    /// the ranges favour it, else the track.
    pub(super) fn reported(&self) -> &Track {
        if matches!(self.track, Track::Lost) {
            return &self.track;
        }
        self.held.leading().unwrap_or(&self.track)
    }

    /// Starts the track from `start`, pair biases (if any) at zero with
    /// their stationary spread.
    pub(super) fn initialise(&mut self, system: &System, start: &Start) {
        let c = &system.config;
        let bias_variance = c.pair_bias.map_or(0.0, |b| b.sigma * b.sigma);
        let at_rest = self.at_rest(system, start);
        let mut start = *start;
        if at_rest {
            // Held from the first estimate: speeds and rates zero and certain.
            for (i, slot) in system.own_states().iter().enumerate() {
                if !slot.kind.is_angle() {
                    let k = FIRST_OWN + i;
                    start.x[k] = 0.0;
                    start.p.row_mut(k).fill(0.0);
                    start.p.column_mut(k).fill(0.0);
                    if let Some(offset) = start.offset.as_mut() {
                        offset.cross[k] = 0.0;
                    }
                }
            }
        }
        // A search running gives the track back the rate sensors' states
        // its hypotheses held fixed.
        if let Some(search) = self.search.as_deref_mut() {
            search.clear(&mut self.track);
        }
        // What the sensors' states learnt survives a restart: a gyro's
        // bias and the wheels' scales do not change with the robot's place.
        let learnt = system.layout.sensor_states.map(|state| {
            let slot = state?.slot;
            Some((slot, self.track.active()?.entry(slot)))
        });
        self.track = Track::from_start(system, &start, bias_variance, at_rest);
        if let Some(track) = self.track.active_mut() {
            for (slot, (mean, variance)) in learnt.into_iter().flatten() {
                track.set_entry(slot, mean, variance);
            }
        }
        self.heading_known = start.p[(PSI, PSI)] < HEADING_FOUND * HEADING_FOUND;
        if self.counts.starts == 0 {
            self.unobservable_height = system.unobservable_height(start.x[Z]);
        }
        self.counts.starts += 1;
        self.held.clear();
        self.park_mix();
        self.divergence.clear();
        self.start_problem = None;
        self.counts.consecutive_manoeuvres = 0;
        self.counts.since_heading_fit = 0;
    }

    /// Whether a start finds the body at rest, to hold it there (with
    /// [`TightEkfConfig::stationary_start`]): its speeds and rates within
    /// two standard deviations of zero, and the speed below 5 cm/s.
    pub(super) fn at_rest(&self, system: &System, start: &Start) -> bool {
        if !system.config.stationary_start {
            return false;
        }
        system.may_be_standing(|k| start.x[k], |k| start.p[(k, k)])
    }

    /// Tries to start from the recent firings, once they hold a cycle of
    /// every transmitter.
    pub(super) fn try_start(&mut self, system: &System) {
        let (heard, _) = self.recent.coverage();
        if heard < system.transmitters.len() {
            return;
        }
        match start::fit(system, &self.recent, self.carried) {
            Ok(start) => self.initialise(system, &start),
            Err(problem) => self.start_problem = Some(problem),
        }
    }

    /// Starts again from this firing on when ranges come back after more
    /// than [`TightEkfConfig::max_gap`].
    pub(super) fn restart_after_gap(&mut self, system: &System, time: f64) {
        let Some(track) = self.track.active() else {
            return;
        };
        if time - track.time() > system.config.max_gap {
            self.carried = Some(Carried::from_track(track.entry(ALPHA), track.entry(Z)));
            self.track = Track::Lost;
            self.held.clear();
            self.park_mix();
            self.recent.keep_last(1);
            self.counts.restarts += 1;
        }
    }

    /// Fuses a reading of the robot's own sensors at `time`; before the
    /// track has started it has nothing to correct, and waits.
    pub(super) fn fuse_reading(
        &mut self,
        system: &System,
        time: f64,
        reading: &dyn Measurement,
    ) -> Result<()> {
        if !time.is_finite() {
            return Err(Error::InvalidEventTime(time));
        }
        // Asked only of a body with a search: the common case skips it.
        let searching = self.search.as_deref().is_some_and(HeadingSearch::is_seeded)
            && self.phase(system) == Phase::Searching;
        let Some(track) = self.track.active_mut() else {
            self.counts.readings_waiting += 1;
            return Ok(());
        };
        if time < track.time() - READING_LAG {
            return Err(Error::NonIncreasingTime {
                previous: track.time(),
                current: time,
            });
        }
        let (ahead, max) = (time - track.time(), system.config.max_gap);
        if ahead > max {
            // The ranges restart the track after such a gap; a reading
            // alone cannot.
            return Err(Error::TooFarAhead { ahead, max });
        }
        let taken = match self.search.as_deref_mut() {
            Some(search) if searching => {
                if let Some(mix) = self.mix.as_deref_mut() {
                    mix.park();
                }
                let taken = search.fuse_reading(system, time, reading)?;
                search.report(&mut self.track);
                taken
            }
            _ => {
                let taken = track.fuse_reading(system, time, reading)?;
                if let Some(mix) = self.mix.as_deref_mut() {
                    mix.fuse_reading(system, time, reading);
                }
                taken
            }
        };
        self.held.fuse_reading(system, time, reading);
        if taken {
            self.counts.readings += 1;
        } else {
            self.counts.rejected_readings += 1;
        }
        Ok(())
    }

    /// The event's usable ranges in order of reception time `t_emit + d/c`,
    /// sorted by insertion as they are read (a handful, usually in order
    /// already); returns how many.
    pub(super) fn sorted_arrivals(
        &self,
        system: &System,
        event: &MeasurementEvent,
        arrivals: &mut [Reception],
    ) -> usize {
        let config = &system.config;
        let mut n = 0;
        let flight_per_metre = 1.0 / config.speed_of_sound;
        let factor = self.noise.as_ref().map_or(1.0, NoiseLearner::factor);
        for (j, range) in event.ranges().iter().enumerate() {
            // Finite and positive already (the event's invariant).
            if let Some(d) = range.filter(|d| *d <= config.max_range) {
                let arrival = Reception {
                    received: event.emitted_at() + d * flight_per_metre,
                    receiver: j,
                    range: d,
                    variance: event.range_sigma(j, config.range_sigma).powi(2) * factor,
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

    /// Fuses one firing's ranges now.
    pub(super) fn fuse_event(&mut self, system: &System, event: &MeasurementEvent) -> Result<()> {
        check_event(
            event,
            self.last_emission,
            system.transmitters.len(),
            system.body.receiver_count(),
        )?;
        // A firing nobody heard says nothing, not even that time has
        // passed: a firing emitted before it may still come.
        if event.is_empty() {
            self.counts.empty_events += 1;
            return Ok(());
        }
        self.last_emission = event.emitted_at();
        let mut arrivals = [Reception::default(); MAX_RECEIVERS];
        let n = self.sorted_arrivals(system, event, &mut arrivals);
        self.recent
            .forget_before(event.emitted_at() - system.config.max_gap);
        let more_of_the_last =
            self.recent
                .push(event.transmitter(), event.emitted_at(), &arrivals[..n]);
        if n > 0 {
            self.restart_after_gap(system, event.emitted_at());
        }
        if matches!(self.track, Track::Lost) {
            self.try_start(system);
        } else {
            self.fuse(
                system,
                event.transmitter(),
                &arrivals[..n],
                more_of_the_last,
            )?;
        }
        Ok(())
    }
}
