//! The built-in simulator: scenarios, event streams, Monte Carlo runs and
//! error metrics (docs/maths.md §7).
//!
//! Tests, examples and benches use it to run estimators on realistic data;
//! [`Scenario::paper`] reproduces the paper's simulation.

pub mod accuracy;
pub mod cases;
mod channel;
mod metrics;
mod monte_carlo;
mod motion_sensors;
pub mod paper;
mod scenario;
mod sensors;
mod trajectory;
mod waveform;

pub use channel::{Adc, Channel, Echo};
pub use metrics::{ErrorAccumulator, ErrorStat, RunMetrics};
pub use monte_carlo::{MonteCarlo, MonteCarloSummary};
pub use motion_sensors::{MotionSensors, SimulatedBarometer, SimulatedGyro, SimulatedOdometry};
pub use scenario::{
    Dropout, FiringTiming, MAX_FIRINGS, PAPER_FIRING_INTERVAL, RangeGeometry, RangeNoise, Scenario,
    SimulatedFiring, Simulation, VirtualSensors,
};
pub use sensors::SimulatedInput;
pub use trajectory::{MotionState, Stop, Trajectory, WaypointPath};
pub use waveform::{DetectorChoice, WaveformRanging};
