//! The experiment of §4: a fleet of nonlinear quadrotors with their inner
//! loops at `T_s^in`, a fast observer at `T_s^in` and the CCMPC at
//! `T_s^out` (Fig. 1), deployed in a convex region with a known gust.
//!
//! [`Scenario`] holds the data (its `Default` is §4.4), [`run`] simulates
//! it with a [`crate::Fleet`] and returns every sample and a [`Summary`] of
//! the paper's claims (or, for a run that stopped mid-way,
//! [`ExperimentError::Stopped`] with what it computed); [`write_csv`] and
//! [`Summary`]'s serde form are what
//! `cargo run --release --example four_uav` writes to disk, through an
//! [`OutputDir`] that is checked before the run and filled atomically, and
//! [`load_scenario`] and [`error_chain`] are its messages for people.
//!
//! Extension beyond the paper: [`VehicleRun`] is one vehicle of the loop on
//! its own (for a fleet whose vehicles run apart and exchange estimates),
//! and [`RunCollector`] records a run from what such vehicles return; in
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
pub use runner::{
    error_chain, load_scenario, quiet_broken_pipe, LoadError, LoadErrorKind, EXIT_ERROR,
    EXIT_STOPPED,
};
pub use scenario::{
    AgentStart, ControllerConfig, Gust, Noise, QpBackendChoice, Region, Scenario, ScenarioError,
    Timing,
};
