//! Extension beyond the paper: the deployment of `ccmpc` run as a real fleet
//! runs it, one process per vehicle, the vehicles exchanging their
//! estimates over [Eclipse Zenoh](https://zenoh.io).
//!
//! Two binaries: `agent` is one vehicle ([`ccmpc::experiment::VehicleRun`]:
//! its quadrotor with inner loops and noise, its 1 ms observer, its CCMPC),
//! which publishes its estimate on `ccmpc/<fleet>/agent/<id>/estimate` and
//! subscribes to `ccmpc/<fleet>/agent/*/estimate`; `fleet` starts one
//! `agent` per agent of a scenario on this machine, gathers what they
//! record ([`ccmpc::experiment::RunCollector`]) and writes the same
//! `trajectory.csv` and `summary.json` as the `four_uav` example.
//!
//! **Exchange** (`lockstep`, this version's only mode): at outer step `k`
//! each agent publishes its estimate of step `k` and waits for every other
//! agent's estimate of step `k` before it computes its cell, so the run is
//! the in-process run of `ccmpc::experiment::run`, bit for bit. Zenoh does
//! not keep a message for a subscriber that comes later, and a message may
//! be dropped under congestion: an agent that is waiting publishes its
//! estimates of steps `k − 1` and `k` again every [`REPUBLISH`] until it has
//! every estimate of step `k` (the others may still be at `k − 1`, never
//! further behind).
//!
//! **Network**: Zenoh over TCP on the loopback interface only; multicast
//! scouting is off, and every endpoint is explicit: the `fleet` process
//! listens on one port of `127.0.0.1` as a router, the agents are peers that
//! connect to it, listen on ports of `127.0.0.1` the system chooses, learn
//! of each other by gossip through the router and connect to each other
//! directly ([`agent_config`], [`fleet_config`]).
//!
//! The payloads are [`bincode`] encodings of the messages below, so that
//! every `f64` arrives with its bits.

use std::time::Duration;

use ccmpc::experiment::{AgentMetrics, FineSample, StepRow};
use serde::{Deserialize, Serialize};

/// How often a waiting agent publishes its last estimates again.
pub const REPUBLISH: Duration = Duration::from_millis(20);

/// An agent's estimate of one outer step: what its neighbours need for
/// their cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The agent.
    pub agent: usize,
    /// The outer step.
    pub k: usize,
    /// Its 1 ms observer's estimate `x̂(k)`.
    pub x_hat: Vec<f64>,
    /// The trace of its error covariance `Σ_ε(k)`, m² (its summary).
    pub sigma_eps_trace: f64,
}

/// What stopped a vehicle, by its message ([`ccmpc::experiment::RunFailure`]
/// on the wire).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireFailure {
    /// The simulated time, s.
    pub t: f64,
    /// The agent whose step failed, if one did.
    pub agent: Option<usize>,
    /// The failure's `Display` chain.
    pub message: String,
}

impl WireFailure {
    /// The failure `f` on the wire.
    #[must_use]
    pub fn of(f: &ccmpc::experiment::RunFailure) -> Self {
        Self {
            t: f.t,
            agent: f.agent,
            message: f.error.to_string(),
        }
    }

    /// The failure again, its error [`ccmpc::experiment::ExperimentError::Reported`].
    #[must_use]
    pub fn failure(&self) -> Box<ccmpc::experiment::RunFailure> {
        Box::new(ccmpc::experiment::RunFailure {
            error: ccmpc::experiment::ExperimentError::Reported(self.message.clone()),
            t: self.t,
            agent: self.agent,
        })
    }
}

/// What an agent did at one outer step: its step of the round (or why it
/// could not take it) and its inner steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// The step and the flight of outer step `k`.
    Step {
        /// The outer step.
        k: usize,
        /// Its row ([`ccmpc::experiment::VehicleStep::row`]).
        row: Box<StepRow>,
        /// [`ccmpc::experiment::VehicleStep::partition_has_ties`].
        partition_has_ties: bool,
        /// [`ccmpc::experiment::VehicleFlight::path`].
        path: Vec<[f64; 2]>,
        /// [`ccmpc::experiment::VehicleFlight::fine`].
        fine: Vec<FineSample>,
        /// [`ccmpc::experiment::VehicleFlight::failure`].
        failure: Option<WireFailure>,
    },
    /// The step of outer step `k` failed (the round cannot be completed).
    Failed {
        /// The outer step.
        k: usize,
        /// The agent.
        agent: usize,
        /// Why.
        failure: WireFailure,
    },
}

/// What an agent hands over at the end, as of the end of its flight of
/// outer step `after − 1` (its state at the start of step `after`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct End {
    /// The agent.
    pub agent: usize,
    /// The outer step whose start this is.
    pub after: usize,
    /// Its true position then, m.
    pub position: [f64; 2],
    /// Its metrics then.
    pub metrics: AgentMetrics,
    /// `α` of (13) of its controller.
    pub alpha: f64,
}

/// The `fleet` process's word to the agents: report your [`End`] as of the
/// start of outer step `after`, and stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stop {
    /// The outer step.
    pub after: usize,
}

/// The key of agent `id`'s messages of kind `what` (`estimate`, `record`,
/// `end`, `alive`) in fleet `fleet`; `*` for every agent.
#[must_use]
pub fn key(fleet: &str, id: &str, what: &str) -> String {
    format!("ccmpc/{fleet}/agent/{id}/{what}")
}

/// The key of the `fleet` process's [`Stop`].
#[must_use]
pub fn stop_key(fleet: &str) -> String {
    format!("ccmpc/{fleet}/stop")
}

/// Encodes a message.
///
/// # Panics
/// Never for the messages of this crate (bincode encodes every value of
/// their types).
#[must_use]
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    bincode::serialize(message).expect("bincode encodes the messages of this crate")
}

/// Decodes a message.
///
/// # Errors
/// [`Error::Decode`] for bytes that are not a message of type `T`.
pub fn decode<T: for<'de> Deserialize<'de>>(bytes: &[u8], what: &str) -> Result<T, Error> {
    bincode::deserialize(bytes).map_err(|e| Error::Decode {
        what: what.to_owned(),
        message: e.to_string(),
    })
}

/// What can go wrong in a distributed run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Zenoh failed (opening a session, declaring, publishing).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A message could not be decoded.
    #[error("a message ({what}) that cannot be decoded: {message}")]
    Decode {
        /// The message's kind.
        what: String,
        /// bincode's message.
        message: String,
    },
    /// The run itself failed before it could start.
    #[error(transparent)]
    Experiment(#[from] ccmpc::experiment::ExperimentError),
    /// Waiting for the other processes took too long.
    #[error("{0}")]
    Timeout(String),
    /// Something else, said in words (bad arguments, an agent process that
    /// could not be started, an output that could not be written).
    #[error("{0}")]
    Other(String),
}

impl Error {
    /// A Zenoh error.
    pub fn zenoh(e: impl std::fmt::Display) -> Self {
        Self::Zenoh(e.to_string())
    }
}

/// The Zenoh configuration of an agent: a peer that connects to the `fleet`
/// process at `endpoint` (`tcp/127.0.0.1:PORT`), listens on a port of
/// `127.0.0.1` the system chooses, and does not scout by multicast: the
/// peers learn of each other by gossip through the `fleet` process and
/// connect directly. (Listening nowhere, a peer is not routed to by the
/// router; measured: no estimate reached another agent.)
///
/// # Errors
/// [`Error::Zenoh`] if Zenoh refuses the configuration.
pub fn agent_config(endpoint: &str) -> Result<zenoh::Config, Error> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""peer""#).map_err(Error::zenoh)?;
    c.insert_json5("connect/endpoints", &format!(r#"["{endpoint}"]"#))
        .map_err(Error::zenoh)?;
    c.insert_json5("listen/endpoints", r#"["tcp/127.0.0.1:0"]"#)
        .map_err(Error::zenoh)?;
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(Error::zenoh)?;
    Ok(c)
}

/// The Zenoh configuration of the `fleet` process: a router that listens
/// on `endpoint` (`tcp/127.0.0.1:PORT`), connects nowhere, and does not
/// scout by multicast.
///
/// # Errors
/// [`Error::Zenoh`] if Zenoh refuses the configuration.
pub fn fleet_config(endpoint: &str) -> Result<zenoh::Config, Error> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""router""#)
        .map_err(Error::zenoh)?;
    c.insert_json5("listen/endpoints", &format!(r#"["{endpoint}"]"#))
        .map_err(Error::zenoh)?;
    c.insert_json5("connect/endpoints", "[]")
        .map_err(Error::zenoh)?;
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(Error::zenoh)?;
    Ok(c)
}

/// The scenario both binaries run: the file `path`, with `duration` (s),
/// if given, in place of its `timing.duration`.
///
/// # Errors
/// [`Error::Other`] with the loader's message for a file that cannot be
/// read or is not a valid scenario.
pub fn scenario(
    path: &std::path::Path,
    duration: Option<f64>,
) -> Result<ccmpc::experiment::Scenario, Error> {
    let mut s = ccmpc::experiment::load_scenario(path).map_err(|e| Error::Other(e.to_string()))?;
    if let Some(d) = duration {
        s.timing.duration = d;
        s.validate().map_err(|e| Error::Other(e.to_string()))?;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every `f64` of a record arrives with its bits, NaN and infinities
    /// included.
    #[test]
    fn a_record_round_trips_bit_for_bit() {
        let s = ccmpc::experiment::Scenario::default();
        let mut v = ccmpc::experiment::VehicleRun::new(&s, 0).unwrap();
        let others: Vec<_> = (1..4)
            .map(|i| ccmpc::experiment::VehicleRun::new(&s, i).unwrap())
            .collect();
        let x: Vec<_> = others
            .iter()
            .map(|o| (o.id(), o.estimate().clone()))
            .collect();
        let neighbours: Vec<_> = x.iter().map(|(i, e)| (*i, e)).collect();
        let step = v.control(0, &neighbours).unwrap();
        let flight = v.fly().unwrap();
        let mut row = step.row;
        row.mean_backoff = f64::NAN;
        row.radius = f64::NEG_INFINITY;
        let r = Record::Step {
            k: 0,
            row: Box::new(row),
            partition_has_ties: step.partition_has_ties,
            path: flight.path,
            fine: flight.fine,
            failure: None,
        };
        let back: Record = decode(&encode(&r), "record").unwrap();
        assert_eq!(format!("{back:?}"), format!("{r:?}"));
        let Record::Step { row: b, .. } = back else {
            panic!("{back:?}")
        };
        assert_eq!(b.mean_backoff.to_bits(), f64::NAN.to_bits());
        let err = decode::<Estimate>(&[1, 2], "estimate").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("a message (estimate) that cannot be decoded"),
            "{err}"
        );
    }
}
