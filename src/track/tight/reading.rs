//! How a track takes a [`Measurement`] of the robot's own sensors: the
//! prediction to its time, each row through the gate, a refused row
//! retried as the manoeuvre the measurement names, and the rollback of a
//! measurement that fails. Alike for every kind of measurement.

use super::state::TrackState;
use super::system::{System, change_speed, hold_at_rest, leave_rest};
use crate::error::{Error, Result};
use crate::track::kalman::{
    Row, ScalarMeasurement, ScalarOutcome, check_health, noise_floor, scalar_update,
    scalar_update_two,
};
use crate::track::measure::{Jacobian, Manoeuvre, Measurement, StateView, Taken};
use crate::track::motion::{Motion, PSI};
use crate::track::state_kind::StateKind;

/// The χ² gate on a sensor reading: a hundred standard deviations. A
/// reading is not an echo: a sudden start or stop is the motion model's
/// error, which the wheels see first, so only a reading off by far more
/// (a failed sensor, a unit error) is refused.
const READING_GATE: f64 = 1e4;

/// The yaw-rate spread of a sudden turn seen by a rate sensor, rad/s.
const MANOEUVRE_YAW_RATE_SIGMA: f64 = 1.0;

impl System {
    /// Fuses one measurement of the robot's own sensors into `track` at
    /// `time` (the track is predicted there first; a measurement a little
    /// older than the track, which ranges move to their reception times, is
    /// fused at the track's time). Returns whether the gate took it. On
    /// `Err` the track is unchanged.
    pub fn fuse_reading<M: Motion, const N: usize>(
        &self,
        motion: M,
        track: &mut TrackState<N>,
        time: f64,
        reading: &dyn Measurement,
    ) -> Result<bool> {
        let saved = *track;
        if time > track.time {
            if track.at_rest && reading.shows_motion() {
                // The wheels turn: the body is no longer at rest.
                leave_rest::<M, N>(track, &self.config);
            }
            self.predict(motion, track, time - track.time);
            track.time = time;
        }
        let prior_heading = track.x[PSI];
        let fused = if reading.rows() >= 2 {
            self.fuse_both_rows(track, reading)
        } else {
            self.fuse_reading_row(track, reading, 0)
        };
        let accepted = match fused {
            Ok(taken) => taken,
            Err(e) => {
                *track = saved;
                return Err(e);
            }
        };
        track.heading_changed_by(track.x[PSI] - prior_heading);
        self.bound_sensor_states(track);
        if let Err(e) = check_health(&track.x, &track.p) {
            *track = saved;
            return Err(e);
        }
        if track.at_rest {
            hold_at_rest::<M, N>(track);
        }
        Ok(accepted)
    }

    /// Keeps each sensor state that has a bound within it (the wheels'
    /// scale errors: see [`WheelOdometry`](crate::track::measure::WheelOdometry)).
    fn bound_sensor_states<const N: usize>(&self, track: &mut TrackState<N>) {
        for s in self.layout.sensor_states() {
            if let Some(bound) = s.state.bound {
                track.x[s.slot] = track.x[s.slot].clamp(-bound, bound);
            }
        }
    }

    /// Fuses row `k` of a reading; whether it was taken. A rate reading the
    /// motion model does not expect (beyond the ranges' gate) is the robot
    /// changing its motion, which the wheels or the gyro see first: the
    /// rate it measures is widened as for a manoeuvre and the reading fused
    /// again, so the change goes to the motion and not to the sensor's
    /// scale or bias. Only a reading beyond [`READING_GATE`] is refused.
    fn fuse_reading_row<const N: usize>(
        &self,
        track: &mut TrackState<N>,
        reading: &dyn Measurement,
        k: usize,
    ) -> Result<bool> {
        match self.update_reading_row(track, reading, k, self.reading_gate(), Taken::AsMeasured)? {
            Some(ScalarOutcome::Rejected(_)) => self.fuse_reading_row_widened(track, reading, k),
            Some(ScalarOutcome::Accepted(_)) | None => Ok(true),
        }
    }

    /// The gate a reading meets first: the ranges', and never wider than
    /// [`READING_GATE`] (a filter without a range gate still refuses an
    /// odometry speed of 1e32 m/s: the filters' fuzz target found one
    /// taken).
    fn reading_gate(&self) -> f64 {
        self.config
            .gate
            .map_or(READING_GATE, |g| g.min(READING_GATE))
    }

    /// Both rows of a reading (odometry's speed and yaw rate) as
    /// [`fuse_reading_row`](Self::fuse_reading_row) fuses them in turn, in
    /// one update (see [`scalar_update_two`]); a row the gate refuses is
    /// retried widened, as there. Both rows' noise is floored by P before
    /// the reading.
    fn fuse_both_rows<const N: usize>(
        &self,
        track: &mut TrackState<N>,
        reading: &dyn Measurement,
    ) -> Result<bool> {
        let floor = noise_floor(&track.p);
        let Some(first) =
            self.reading_measurement(&track.x, reading, 0, floor, Taken::AsMeasured)?
        else {
            return self.fuse_reading_row(track, reading, 1);
        };
        let mut invalid_second = false;
        let outcomes = scalar_update_two(
            &mut track.x,
            &mut track.p,
            &first,
            |x| match self.reading_measurement(x, reading, 1, floor, Taken::AsMeasured) {
                Ok(second) => second,
                Err(_) => {
                    invalid_second = true;
                    None
                }
            },
            Some(self.reading_gate()),
            self.config.covariance_update,
        );
        // A second row that is not a measurement: nothing was changed
        // that the caller does not roll back.
        if invalid_second {
            return Err(Error::InvalidMeasurementRow { row: 1 });
        }
        match outcomes? {
            (ScalarOutcome::Rejected(_), _) => {
                // Nothing changed: row by row, the first widened.
                let speed = self.fuse_reading_row_widened(track, reading, 0)?;
                Ok(self.fuse_reading_row(track, reading, 1)? && speed)
            }
            (_, Some(ScalarOutcome::Rejected(_))) => {
                self.fuse_reading_row_widened(track, reading, 1)
            }
            _ => Ok(true),
        }
    }

    /// Row `k` of a reading at state `x` as a measurement, its noise
    /// floored at `floor`, `taken` as measured or as a manoeuvre; `None`
    /// for a row the reading does not have or the state cannot give.
    ///
    /// # Errors
    /// [`Error::InvalidMeasurementRow`] for a row outside the state, or
    /// one whose values are not finite or whose variance is not positive
    /// (a measurement defined outside the crate).
    #[inline(always)]
    fn reading_measurement<const N: usize>(
        &self,
        x: &nalgebra::SVector<f64, N>,
        reading: &dyn Measurement,
        k: usize,
        floor: f64,
        taken: Taken,
    ) -> Result<Option<ScalarMeasurement<'static, N>>> {
        let view = StateView::new(x.as_slice(), &self.layout.slots);
        let Some(row) = reading.row(&view, k, taken) else {
            return Ok(None);
        };
        let invalid = || Err(Error::InvalidMeasurementRow { row: k });
        let (row_of, weights) = match row.jacobian {
            Jacobian::Unit(slot) if slot < N => (Row::Unit(slot), 0.0),
            Jacobian::Pair((a, wa), (b, wb)) if a != b && a < N && b < N => {
                (Row::pair((a, wa), (b, wb)), wa * 0.0 + wb * 0.0)
            }
            _ => return invalid(),
        };
        // x·0 is zero for a finite x and NaN for an infinite or NaN one: one
        // test of every value the row carries, without a branch for each
        // (this runs for every row of every reading).
        let finite = weights + row.innovation * 0.0 + row.variance * 0.0 == 0.0;
        if !(finite && row.variance > 0.0) {
            return invalid();
        }
        Ok(Some(ScalarMeasurement {
            row: row_of,
            innovation: row.innovation,
            variance: row.variance.max(floor),
        }))
    }

    /// [`fuse_reading_row`](Self::fuse_reading_row) after its first try
    /// was refused: the rate the reading measures widened as for a
    /// manoeuvre, and the reading fused again at [`READING_GATE`]. Apart,
    /// and cold, so the common path stays short.
    #[cold]
    #[inline(never)]
    fn fuse_reading_row_widened<const N: usize>(
        &self,
        track: &mut TrackState<N>,
        reading: &dyn Measurement,
        k: usize,
    ) -> Result<bool> {
        // Refused even widened, the reading leaves the track as it was (the
        // widening moved the position by the speed change it claims).
        let before = *track;
        let slots = &self.layout.slots;
        let manoeuvre = reading.manoeuvre(k);
        match manoeuvre {
            Some(Manoeuvre::Speed { .. }) => {
                // The speed changed since the last reading.
                let Some(v) = slots.slot(StateKind::Speed) else {
                    return Ok(false);
                };
                let sigma = self.config.manoeuvre_speed_sigma;
                track.p[(v, v)] += sigma * sigma;
            }
            Some(Manoeuvre::YawRate) => {
                let Some(omega) = slots.slot(StateKind::YawRate) else {
                    return Ok(false);
                };
                track.p[(omega, omega)] += MANOEUVRE_YAW_RATE_SIGMA.powi(2);
            }
            None => return Ok(false),
        }
        let outcome =
            self.update_reading_row(track, reading, k, READING_GATE, Taken::AsManoeuvre)?;
        let taken = !matches!(outcome, Some(ScalarOutcome::Rejected(_)));
        if !taken {
            *track = before;
        } else if let (Some(Manoeuvre::Speed { interval }), Some(v)) =
            (manoeuvre, slots.slot(StateKind::Speed))
        {
            // The position has run ahead of the model by up to that change
            // times the interval.
            change_speed::<N>(track, track.x[v] - before.x[v], interval);
        }
        Ok(taken)
    }

    /// One scalar update of row `k` of a reading, gated at `gate`, `taken`
    /// as measured or as a manoeuvre; `None` for a row the reading does
    /// not have.
    #[inline(always)]
    fn update_reading_row<const N: usize>(
        &self,
        track: &mut TrackState<N>,
        reading: &dyn Measurement,
        k: usize,
        gate: f64,
        taken: Taken,
    ) -> Result<Option<ScalarOutcome>> {
        let floor = noise_floor(&track.p);
        let Some(measurement) = self.reading_measurement(&track.x, reading, k, floor, taken)?
        else {
            return Ok(None);
        };
        scalar_update(
            &mut track.x,
            &mut track.p,
            &measurement,
            Some(gate),
            None,
            self.config.covariance_update,
        )
        .map(Some)
    }
}
