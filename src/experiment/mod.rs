//! The experiment of §4: a fleet of nonlinear quadrotors with their inner
//! loops and a fast observer at `T_s^in` and the CCMPC at `T_s^out`
//! (Fig. 1), deployed in a convex region with a known gust.
//!
//! [`Scenario`] holds the data (its `Default` is §4.4); [`run`] simulates
//! it with a [`crate::Fleet`] and returns every sample and a [`Summary`] of
//! the paper's claims ([`ExperimentError::Stopped`] for a run stopped
//! mid-way). `cargo run --release --example four_uav` writes them
//! ([`write_csv`], `summary.json`) through an [`OutputDir`], its messages
//! from [`load_scenario`] and [`error_chain`].
//!
//! Extension beyond the paper: [`VehicleRun`] is one vehicle of the loop on
//! its own, and [`RunCollector`] records a run from such vehicles; in
//! lockstep they are [`run`] to the bit.

mod closed_loop;
mod grid;
mod output;
mod proximity;
mod report;
mod runner;
mod scenario;
mod tally;
mod validate;
pub use validate::{MAX_AGENTS, MAX_DURATION};

pub use tally::AgentMetrics;

#[doc(no_inline)]
pub use crate::deployment::{AppliedInput, InfeasiblePolicy, MuEpsPolicy, TargetPolicy};
pub use closed_loop::{
    run, run_with, ExperimentError, RunCollector, RunFailure, VehicleEnd, VehicleFlight,
    VehicleRun, VehicleStep,
};
pub use grid::{GRID_JITTER, GRID_SPACING};
pub use output::{OutputDir, OutputError};
pub use report::{
    write_csv, AgentSummary, CsvSink, FineSample, LostAgent, RunResult, RunSink, RunStop, StepRow,
    Summary, CSV_HEADER,
};
pub use runner::{error_chain, load_scenario, LoadError, LoadErrorKind};
pub use scenario::{
    AgentStart, ControllerConfig, Gust, Noise, QpBackendChoice, Region, Scenario, ScenarioError,
    Timing,
};
