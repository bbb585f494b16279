//! A tightly coupled range filter: every arrival is a scalar update at its
//! own reception time.
//!
//! - `config`: [`TightEkfConfig`] and the pair-bias model;
//! - `system`: the layout, body and settings, and how a track moves and
//!   takes a firing (`ranges`) or a reading (`reading`): everything but the
//!   state; `sensors`, the states the robot's own sensors add;
//! - `state`, `track`: one track's state and covariance, sized once for the
//!   motion model (`dispatch` names the model at run time);
//! - `run`: the track and what the run keeps beside it (`alternatives`,
//!   `bank`, `heading_search`, `held`, `mix`), its starts (`start`,
//!   `start_fit`, `recent`) and its checks (`divergence`, `sensor_check`);
//! - `history`: late inputs; `learnt`: what the filter learnt of its inputs.

mod alternatives;
mod bank;
mod config;
mod dispatch;
mod divergence;
mod firing;
mod heading_search;
mod held;
mod history;
mod learnt;
mod mix;
mod ranges;
mod reading;
mod recent;
mod run;
mod sensor_check;
mod sensors;
mod start;
mod start_fit;
mod state;
mod system;
mod track;

pub use config::{MAX_BIASED_PAIRS, MotionMix, PairBiasSettings, TightEkfConfig};
pub use learnt::LearntNoise;
pub use sensor_check::Verdict;

use crate::error::{Error, Result};
use crate::estimator::{Estimator, NoEstimate, PoseEstimate, check_layout, check_query};
use crate::event::MeasurementEvent;
use crate::geometry::{Body, Transmitter};
use crate::input::{Input, InputKind};
use crate::settings::Settings;
use crate::track::StateEstimate;
use crate::track::measure::{BarometricHeight, CompassHeading, Measurement, WheelOdometry};
use crate::track::smooth::{Reversible, SlotRole, Smoothable};
use history::History;
use run::RunState;
use system::System;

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
    system: System,
    run: RunState,
    /// The recent inputs and saved states, with
    /// [`TightEkfConfig::max_delay`]: late inputs are fused at their time.
    history: Option<Box<History<RunState>>>,
}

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
        let run = RunState::new(&config, transmitters.len(), body.receiver_count());
        let mut filter = Self {
            system: System {
                config,
                process_noise: config.process_noise_densities(),
                rest_noise: config.rest_noise_densities(),
                smooth_noise: config.smooth_noise_densities(body.receiver_count()),
                layout,
                transmitters: transmitters.to_vec(),
                body,
            },
            run,
            history: None,
        };
        if config.max_delay > 0.0 {
            filter.history = Some(Box::new(History::new(&filter.run, config.max_delay)));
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
                value: self.system.config.max_delay,
            });
        }
        self.run.fuse_reading(&self.system, time, measurement)?;
        Ok(self.estimate())
    }

    /// Ranges rejected by the χ² gate so far.
    #[must_use]
    pub fn rejected_ranges(&self) -> usize {
        self.run.counts.rejected
    }

    /// Ranges fused so far.
    #[must_use]
    pub fn accepted_ranges(&self) -> usize {
        self.run.counts.accepted
    }

    /// Times the filter lost track (a window of firings that mostly
    /// misfit, two cycles of manoeuvres, or a gap longer than
    /// [`TightEkfConfig::max_gap`]) and started again from fresh ranges.
    #[must_use]
    pub fn restarts(&self) -> usize {
        self.run.counts.restarts
    }

    /// Sensor readings (gyro, odometry, heading) fused so far, refused by
    /// the gate, and received before the filter had started (not fused).
    #[must_use]
    pub fn readings(&self) -> (usize, usize, usize) {
        let c = &self.run.counts;
        (c.readings, c.rejected_readings, c.readings_waiting)
    }

    /// Events that held no range so far: each was checked against the
    /// layout and otherwise changed nothing (the filter's time included).
    #[must_use]
    pub fn empty_events(&self) -> usize {
        self.run.counts.empty_events
    }

    /// Firings treated as manoeuvres so far (see
    /// [`TightEkfConfig::manoeuvre_speed_sigma`]).
    #[must_use]
    pub fn manoeuvres(&self) -> usize {
        self.run.counts.manoeuvres
    }

    /// The names of the state's entries in slot order: the motion model's
    /// ([`MotionModel::state_names`](crate::MotionModel::state_names)), the
    /// sensors' (`gyro_bias`, `speed_scale`, `yaw_rate_scale`, as
    /// configured), then `bias_T_R` for each transmitter–receiver pair with
    /// [`TightEkfConfig::pair_bias`].
    pub fn state_names(&self) -> impl Iterator<Item = String> + '_ {
        let receivers = self.system.body.receiver_count();
        let biases = self
            .system
            .config
            .pair_bias
            .map_or(0, |_| self.system.pairs());
        self.system
            .config
            .motion
            .state_names()
            .chain(self.system.layout.sensor_states().map(|s| s.state.name))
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
            let mut states = self.system.layout.sensor_states();
            states.find(|s| s.state.name == name).map(|s| s.slot)
        };
        let k = self.system.config.motion.slot(name).or_else(sensor)?;
        let (mean, variance) = self.run.reported_entry(&self.system, k)?;
        Some((mean, variance.sqrt()))
    }

    /// The estimated bias of the range from `transmitter` to `receiver`
    /// (indices), metres, and its standard deviation; `None` without
    /// [`TightEkfConfig::pair_bias`], before the first fix, or for an index
    /// out of range.
    #[must_use]
    pub fn pair_bias(&self, transmitter: usize, receiver: usize) -> Option<(f64, f64)> {
        let receivers = self.system.body.receiver_count();
        if transmitter >= self.system.transmitters.len() || receiver >= receivers {
            return None;
        }
        self.system.config.pair_bias?;
        let k = self.system.first_bias() + transmitter * receivers + receiver;
        let (mean, variance) = self.run.reported_entry(&self.system, k)?;
        Some((mean, variance.sqrt()))
    }
}

impl TightEkf {
    /// `estimate` with a height the layout cannot tell given the σ it
    /// leaves ([`unobservable_height`](Self::unobservable_height); adding to
    /// the diagonal keeps the covariance positive), for every pose the
    /// filter reports.
    fn reported_height(&self, mut estimate: PoseEstimate) -> PoseEstimate {
        if let (Some(sigma), Some(covariance)) =
            (self.run.unobservable_height, estimate.covariance.as_mut())
        {
            covariance[(2, 2)] = covariance[(2, 2)].max(sigma * sigma);
        }
        estimate
    }

    /// An input, through the history when there is one: in order, it is
    /// recorded and fused; late, the filter goes back to the last state
    /// saved before it and fuses it and everything after again.
    fn push_in_order(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        let empty = matches!(input, Input::Ranges(event) if event.is_empty());
        let Some(mut history) = self.history.take().filter(|_| !empty) else {
            // An empty event is checked and counted, never kept.
            return self.fuse_input(input);
        };
        let result = if input.time() >= history.latest() {
            history.record(&self.run, input);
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
        history: &mut History<RunState>,
        late: &Input,
    ) -> Result<Option<PoseEstimate>> {
        let mut k = history.rewind(&mut self.run, late)?;
        history.replaying = true;
        // The late input's own result is the one reported; the others
        // gave theirs when they came.
        let mut result = Ok(None);
        while let Some(input) = history.input(k) {
            history.replayed(&self.run, k);
            let outcome = self.fuse_input(&input);
            if input == *late {
                result = outcome;
            }
            k += 1;
        }
        history.replaying = false;
        result.map(|_| self.estimate())
    }

    /// Fuses one input now, at its time.
    fn fuse_input(&mut self, input: &Input) -> Result<Option<PoseEstimate>> {
        let (system, run) = (&self.system, &mut self.run);
        let config = &system.config;
        let time = input.time();
        if !input_is_finite(input) {
            return Err(Error::InvalidSetting {
                name: "sensor reading",
                value: f64::NAN,
            });
        }
        match *input {
            Input::Ranges(ref event) => run.fuse_event(system, event),
            Input::Gyro(g) if let Some(gyro) = config.gyro => {
                // As the check against the ranges says; a reading it
                // withholds changes nothing. The track is shown to the
                // check only while it judges.
                let judging = run.gyro_check.judging(gyro.checked);
                let shown = judging.then(|| run.shown_motion(system)).flatten();
                match run.gyro_check.take_gyro(time, g.yaw_rate, shown, &gyro) {
                    Some(reading) => run.fuse_reading(system, time, &reading),
                    None => Ok(()),
                }
            }
            Input::Odometry(o) if let Some(wheels) = config.odometry => {
                // Each channel as the check against the ranges says.
                let one_receiver = system.body.receiver_count() == 1;
                let judging = run.odometry_check.judging(&wheels, one_receiver);
                let shown = judging.then(|| run.shown_motion(system)).flatten();
                let taken = run.odometry_check.take(
                    time,
                    (o.speed, o.yaw_rate),
                    shown,
                    &wheels,
                    one_receiver,
                );
                let reading = WheelOdometry::checked(taken.speed, taken.yaw_rate, o.speed, &wheels);
                run.fuse_reading(system, time, &reading)
            }
            Input::Heading(h) => {
                run.fuse_reading(system, time, &CompassHeading::new(h.heading, h.sigma))
            }
            Input::Height(h) if let Some(barometer) = config.barometer => {
                run.fuse_reading(system, time, &BarometricHeight::new(h.height, &barometer))
            }
            other => Err(Error::UnsupportedInput(other.kind())),
        }?;
        Ok(self.estimate())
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
        let config = &self.system.config;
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
        let track = self.run.reported().active();
        let estimated_at = check_query(time, track.map(|t| t.time()), || self.no_estimate())?;
        let track = track.expect("checked: there is an estimate");
        let (ahead, max) = (time - estimated_at, self.system.config.max_gap);
        if ahead > max {
            // The filter itself starts again after such a gap.
            return Err(Error::TooFarAhead { ahead, max });
        }
        let pose = track.pose_at(&self.system, time);
        let pose = self.reported_height(match self.run.reported_mix() {
            Some(mix) => mix.pose(pose, |t| Some(t.active()?.pose_at(&self.system, time))),
            None => pose,
        });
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
        self.run.fuse_event(&self.system, event)?;
        Ok(self.estimate())
    }

    fn estimate(&self) -> Option<PoseEstimate> {
        let own = self.run.reported().active()?.pose();
        let estimate = match self.run.reported_mix() {
            Some(mix) => mix.pose(own, |t| Some(t.active()?.pose())),
            None => own,
        };
        Some(self.reported_height(estimate))
    }

    fn no_estimate(&self) -> Option<NoEstimate> {
        if self.run.track.active().is_some() {
            return None;
        }
        if self.run.last_emission == f64::NEG_INFINITY {
            return Some(NoEstimate::NoEvents);
        }
        let transmitters = self.system.transmitters.len();
        let (heard, _) = self.run.recent.coverage();
        Some(match self.run.start_problem {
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
        let len = self.system.state_len();
        let track = self.run.reported().active()?;
        // No prediction across a gap the filter itself would not bridge.
        if time - track.time() > self.system.config.max_gap {
            return None;
        }
        let own = track.state(&self.system, len, time);
        let state = match self.run.reported_mix() {
            Some(mix) => mix.state(
                own,
                |t| Some(t.active()?.state(&self.system, len, time)),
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
        self.system.slot_role(slot)
    }

    fn transition(&self, time: f64) -> Option<nalgebra::DMatrix<f64>> {
        let track = self.run.reported().active()?;
        Some(track.transition(&self.system, self.system.state_len(), time))
    }

    /// On the trolley analog the full-state smoother's passes, each a
    /// mixture, disagreed beyond their covariances on more epochs and lost
    /// a third of the smoothed heading: its backward pass runs the
    /// configured model alone.
    fn single_track(mut self) -> Self {
        self.run.mix = None;
        self
    }

    fn height_floor(&self) -> Option<f64> {
        self.run.unobservable_height
    }

    fn lineage(&self) -> u64 {
        let c = &self.run.counts;
        // While a body of one receiver searches for its heading, the track
        // reported is the likeliest hypothesis of the moment: no lineage.
        if self.run.phase(&self.system) == run::Phase::Searching {
            return u64::MAX - (c.firings + c.readings + c.rejected_readings) as u64;
        }
        2 * c.starts as u64 + u64::from(self.run.held.leading().is_some())
    }
}

impl Reversible for TightEkf {
    fn propagation_speed(&self) -> f64 {
        self.system.config.speed_of_sound
    }
}

#[cfg(test)]
mod tests;
