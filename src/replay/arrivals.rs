//! The arrival log: rows of detected arrivals read into measurement
//! events, and events written back as rows.

use std::io::{self, Write};

use super::calibration::PairCalibration;
use super::{LogIssue, LogProblem, fields, id_field, is_header, is_skippable};
use crate::event::MeasurementEvent;
use crate::geometry::MAX_RECEIVERS;
use crate::ranging::RangeEquation;

/// The events read from an arrival log, and what was skipped.
#[derive(Debug, Clone, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ArrivalLog {
    /// One event per firing, in time order.
    pub events: Vec<MeasurementEvent>,
    /// Rows turned into ranges.
    pub rows_used: usize,
    /// Every skipped row and why.
    pub issues: Vec<LogIssue>,
}

impl ArrivalLog {
    /// Places where firings are missing: successive events more than 1.5
    /// firing intervals (`firing_interval`, seconds) apart.
    #[must_use]
    pub fn gaps(&self, firing_interval: f64) -> usize {
        self.events
            .windows(2)
            .filter(|w| w[1].emitted_at() - w[0].emitted_at() > 1.5 * firing_interval)
            .count()
    }
}

/// Reads an arrival log. Ids are looked up in `transmitter_ids` and
/// `receiver_ids` (the setup's order gives the indices); times of flight
/// become ranges through `model` (`d = c·TOF + d0`).
#[must_use]
pub fn read_arrivals(
    text: &str,
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
) -> ArrivalLog {
    read_arrivals_calibrated(
        text,
        transmitter_ids,
        receiver_ids,
        model,
        &PairCalibration::none(),
    )
}

/// [`read_arrivals`] with a per-pair calibration applied to every range.
#[must_use]
pub fn read_arrivals_calibrated(
    text: &str,
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
    calibration: &PairCalibration,
) -> ArrivalLog {
    let layout = LogLayout {
        transmitter_ids,
        receiver_ids: &receiver_ids[..receiver_ids.len().min(MAX_RECEIVERS)],
        model,
        calibration,
    };
    let mut log = ArrivalLog::default();
    let mut current: Option<MeasurementEvent> = None;
    let mut header_allowed = true;
    for (index, raw) in text.lines().enumerate() {
        if is_skippable(raw) {
            continue;
        }
        // The first content line may be the header.
        let header = header_allowed && is_header(raw);
        header_allowed = false;
        let added = layout
            .row(raw)
            .and_then(|row| add_row(&mut log, &mut current, &row, layout.receiver_ids.len()));
        match added {
            Err(LogProblem::Malformed(_)) if header => {}
            Err(problem) => log.issues.push(LogIssue {
                line: index + 1,
                problem,
            }),
            Ok(()) => log.rows_used += 1,
        }
    }
    log.events.extend(current);
    log
}

/// What an arrival log's rows are read against.
struct LogLayout<'a> {
    transmitter_ids: &'a [u32],
    receiver_ids: &'a [u32],
    model: &'a RangeEquation,
    calibration: &'a PairCalibration,
}

/// One arrival log row, read.
struct LogRow {
    time: f64,
    transmitter: usize,
    receiver: usize,
    receiver_id: u32,
    tof: f64,
    range: f64,
}

impl LogLayout<'_> {
    /// Reads one row: its fields, ids and calibrated range.
    fn row(&self, raw: &str) -> Result<LogRow, LogProblem> {
        let [time, transmitter, receiver, tof] = fields::<4>(raw).map_err(LogProblem::Malformed)?;
        let (transmitter_id, receiver_id) = (
            id_field(transmitter).map_err(LogProblem::Malformed)?,
            id_field(receiver).map_err(LogProblem::Malformed)?,
        );
        if !time.is_finite() {
            return Err(LogProblem::InvalidTime(time));
        }
        let find = |ids: &[u32], id: u32| ids.iter().position(|&known| known == id);
        let transmitter = find(self.transmitter_ids, transmitter_id)
            .ok_or(LogProblem::UnknownTransmitter(transmitter_id))?;
        let receiver =
            find(self.receiver_ids, receiver_id).ok_or(LogProblem::UnknownReceiver(receiver_id))?;
        let range = self
            .model
            .range(tof)
            .map(|raw| self.calibration.apply(transmitter, receiver, raw))
            .map_err(|_| LogProblem::InvalidTimeOfFlight(tof))?;
        Ok(LogRow {
            time,
            transmitter,
            receiver,
            receiver_id,
            tof,
            range,
        })
    }
}

/// Adds a row to the open event, or closes that event and opens the row's.
fn add_row(
    log: &mut ArrivalLog,
    current: &mut Option<MeasurementEvent>,
    row: &LogRow,
    receivers: usize,
) -> Result<(), LogProblem> {
    let refused = || LogProblem::InvalidTimeOfFlight(row.tof);
    if let Some(event) = current {
        // Same firing as the open event?
        if event.emitted_at() == row.time && event.transmitter() == row.transmitter {
            if event.ranges()[row.receiver].is_some() {
                return Err(LogProblem::DuplicateArrival(row.receiver_id));
            }
            return event
                .set_range(row.receiver, row.range)
                .map_err(|_| refused());
        }
        if row.time < event.emitted_at() {
            return Err(LogProblem::TimeBackwards {
                previous: event.emitted_at(),
                current: row.time,
            });
        }
        // Another transmitter at the same time: the next part of one epoch
        // of simultaneous ranges, its own event.
        log.events.push(*event);
    }
    // The time is finite and the receiver known, so only a range that is not
    // finite and positive is refused here.
    let event = MeasurementEvent::new(row.time, row.transmitter, receivers)
        .and_then(|mut event| event.set_range(row.receiver, row.range).map(|()| event));
    *current = None;
    *current = Some(event.map_err(|_| refused())?);
    Ok(())
}

/// Writes events as an arrival log (with header), converting ranges back to
/// times of flight through `model`. Times of flight are written with 13
/// significant digits, enough for radio ranging's nanoseconds; emission
/// times exactly (the shortest decimal that reads back as the same number:
/// at a fixed resolution two firings closer than it would read back as
/// one, as every writer's times would collide).
///
/// # Errors
/// I/O errors from `out`.
pub fn write_arrivals(
    events: &[MeasurementEvent],
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
    out: &mut impl Write,
) -> io::Result<()> {
    write_arrivals_calibrated(
        events,
        transmitter_ids,
        receiver_ids,
        model,
        &PairCalibration::none(),
        out,
    )
}

/// [`write_arrivals`] writing raw ranges: the inverse of `calibration` is
/// applied, so that [`read_arrivals_calibrated`] recovers the events.
///
/// # Errors
/// I/O errors from `out`; [`io::ErrorKind::InvalidInput`] for an event
/// whose transmitter or receivers have no id in the lists, or a range that
/// has no time of flight (shorter than the range offset): the writer
/// refuses rather than drop it. Rows before the refused one are written.
pub fn write_arrivals_calibrated(
    events: &[MeasurementEvent],
    transmitter_ids: &[u32],
    receiver_ids: &[u32],
    model: &RangeEquation,
    calibration: &PairCalibration,
    out: &mut impl Write,
) -> io::Result<()> {
    writeln!(out, "time_s,transmitter,receiver,tof_s")?;
    for event in events {
        for (j, range) in event.ranges().iter().enumerate() {
            let Some(range) = range else { continue };
            let refuse = |what: String| io::Error::new(io::ErrorKind::InvalidInput, what);
            let time = event.emitted_at();
            let (Some(transmitter), Some(receiver)) = (
                transmitter_ids.get(event.transmitter()),
                receiver_ids.get(j),
            ) else {
                return Err(refuse(format!(
                    "event at {time} s: transmitter {} or receiver {j} has no id",
                    event.transmitter()
                )));
            };
            let raw = calibration.raw(event.transmitter(), j, *range);
            let tof = model.time_of_flight(raw).map_err(|e| {
                refuse(format!(
                    "event at {time} s, receiver {receiver}: range {range} m: {e}"
                ))
            })?;
            writeln!(out, "{time:?},{transmitter},{receiver},{tof:.12e}")?;
        }
    }
    Ok(())
}
