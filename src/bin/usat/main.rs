//! `usat`: track a robot from a logged arrival file, simulate logs from a
//! setup, reproduce the paper's tables, and measure accuracy against the
//! Cramér–Rao bound. Built with the `cli` feature:
//!
//! ```text
//! cargo install usat --features cli          # or, from a checkout:
//! cargo install --path . --features cli
//! usat --help
//! ```
//!
//! Results go to stdout, progress and diagnostics to stderr. Exit codes:
//! 0 success, 1 the estimation or simulation failed, 2 a usage error,
//! 3 a file could not be read or written, 4 a file's content was refused.

mod accuracy;
mod consistency;
mod failure;
mod learnt;
mod out;
mod paper;
mod report;
mod robustness;
mod score;
mod sensors;
mod simulate;
mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use failure::Failure;

/// Indoor positioning of mobile robots from ranges (ultrasonic or radio).
///
/// Every command reads SI units and writes them; a setup file (TOML)
/// describes the room, the robot, the ranging and the filter (see
/// data/sample/setup.toml in the repository).
#[derive(Parser)]
#[command(name = "usat", version, about, long_about = None, after_help = EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

const EXAMPLES: &str = "Examples (from a checkout of the repository):
  usat simulate --setup data/sample/setup.toml --log arrivals.csv --truth truth.csv
  usat track --setup data/sample/setup.toml --log arrivals.csv --truth truth.csv --out track.csv
  usat reproduce-paper --format csv
  usat robustness --runs 100
  usat consistency --seeds 20
  usat report --out docs/results.md
  usat accuracy static --point 2.5,2.5,0
  usat accuracy toa --trials 2000
  usat accuracy pose --setup data/sample/setup.toml --point 2.5,2.5,0

Exit codes: 0 success, 1 the estimation or simulation failed (a log with no
estimate at all, say), 2 a usage error, 3 a file could not be read or
written, 4 a file's content was refused (the error names file and line).";

#[derive(Subcommand)]
enum Command {
    Track(track::Options),
    Simulate(simulate::Options),
    ReproducePaper(paper::Options),
    Robustness(robustness::Options),
    Sensors(sensors::Options),
    Consistency(consistency::Options),
    Report(report::Options),
    #[command(subcommand)]
    Accuracy(accuracy::Command),
}

/// Runs one command.
fn dispatch(command: &Command) -> Result<(), Failure> {
    match command {
        Command::Track(options) => track::run(options),
        Command::Simulate(options) => simulate::run(options),
        Command::ReproducePaper(options) => paper::run(options),
        Command::Robustness(options) => robustness::run(options),
        Command::Sensors(options) => sensors::run(options),
        Command::Consistency(options) => consistency::run(options),
        Command::Report(options) => report::run(options),
        Command::Accuracy(command) => accuracy::run(command),
    }
}

/// Runs the command `args` (without the program's name) name.
fn run_args(args: &[&str]) -> Result<(), Failure> {
    let cli = Cli::try_parse_from(std::iter::once("usat").chain(args.iter().copied()))
        .map_err(|e| Failure::Run(format!("usat {}: {e}", args.join(" "))))?;
    dispatch(&cli.command)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = dispatch(&cli.command);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("usat: {failure}");
            failure.exit_code()
        }
    }
}
