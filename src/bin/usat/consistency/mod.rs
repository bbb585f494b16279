//! `usat consistency`: whether the tight filter's claimed uncertainty
//! matches its errors when the ranges are not as its settings say, and
//! what it learns that a user cannot tell it: one table each.

mod noise;
mod offset;
mod standing;
mod wheels;

use crate::failure::Failure;

/// Whether the tight filter's claimed σ matches its errors when the
/// ranges are not as the setup says, and what it makes of wheels that
/// contradict the ranges.
///
/// The mean NEES of (x, y, z, ψ) (4 is consistent) and the position RMS on
/// the paper's room at each of the paper's speeds, the body standing 5 s
/// before it moves, scored from 1 s after it sets off (the lag behind the
/// step to full speed is a manoeuvre's, not the noise's). Ranges with the
/// noise as configured, three times heavier, and with a 6 mm error per
/// pair wandering over 1 s; each run with the noise learnt (the default),
/// not learnt, and with the filter told the truth. Then wheel odometry
/// whose yaw rate is right, twice too large, or flipped and twice too
/// large, and a gyro right or flipped, on a robot of one receiver driving
/// an arc. Last, the radio
/// trolley analog left standing twice for 10 s: its errors while standing
/// and while moving, with the copy held at rest and without. Means over
/// --seeds seeds from 1.
#[derive(clap::Args)]
pub struct Options {
    /// Seeds per figure.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    seeds: u64,
}

pub fn run(o: &Options) -> Result<(), Failure> {
    noise::table(o.seeds)?;
    wheels::table(o.seeds)?;
    standing::table(o.seeds)?;
    offset::table(o.seeds)?;
    Ok(())
}
