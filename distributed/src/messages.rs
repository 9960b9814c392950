//! The wire messages: what the processes publish, under which keys, and
//! their [`bincode`] encoding (every `f64` arrives with its bits).

use std::time::Duration;

use ccmpc::experiment::{AgentMetrics, FineSample, StepRow};
use serde::{Deserialize, Serialize};

use crate::{decode_checked, Error, Kind, Rejections};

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
    /// Extension beyond the paper (`safeguard = "recursive"`): its
    /// reference for step `k`, the mean true positions of its last plan
    /// shifted and extended at rest (`VehicleRun::reference`), which its
    /// neighbours' cells of the plans are built from (docs/safety.md).
    pub reference: Vec<[f64; 2]>,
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
        /// The step of the estimate it used of each agent, in agent order
        /// (its own: `k`; `k` for all in lockstep), `None` for an agent it
        /// knew lost (not in its partition).
        used: Vec<Option<usize>>,
        /// Its metrics after the flight (what the fleet reports of it if
        /// it is lost later).
        metrics: AgentMetrics,
        /// How late its step started after its time, s of simulated time
        /// (`deadline` mode; 0 in lockstep).
        lag: f64,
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
    /// The messages it refused during the run (its estimates, the fleet's
    /// words), per kind and reason (`network.json`'s `rejected`).
    pub rejected: Rejections,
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

/// The `fleet` process's word to the agents in `deadline` mode: outer step
/// 0 starts at `at`, nanoseconds since the Unix epoch of this machine's
/// clock (the agents share it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Start {
    /// The start, ns since the Unix epoch.
    pub at: u64,
}

/// The agent of a key `ccmpc/<fleet>/agent/<id>/<what>` ([`key`]).
#[must_use]
pub fn agent_of(key: &str) -> Option<usize> {
    key.split('/').nth(3)?.parse().ok()
}

/// The key of the `fleet` process's [`Start`].
#[must_use]
pub fn start_key(fleet: &str) -> String {
    format!("ccmpc/{fleet}/start")
}

/// The key of the `fleet` process's liveliness token, which its agents
/// watch (they exit once it is gone).
#[must_use]
pub fn fleet_key(fleet: &str) -> String {
    format!("ccmpc/{fleet}/fleet/alive")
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

/// Decodes a message of `kind` as [`decode_checked`] does (a size limit,
/// no trailing bytes).
///
/// # Errors
/// [`Error::Decode`] for bytes that are not a message of type `T`, naming
/// the [`crate::Reason`].
pub fn decode<T: serde::de::DeserializeOwned + Serialize>(
    bytes: &[u8],
    kind: Kind,
) -> Result<T, Error> {
    decode_checked(bytes, kind).map_err(|reason| Error::Decode {
        what: format!("{kind:?}").to_lowercase(),
        message: format!("{reason:?}"),
    })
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
            used: vec![Some(0); 4],
            metrics: v.metrics().clone(),
            lag: 0.0,
        };
        // A record of the paper's run is a few KiB, far under its limit.
        assert!(
            encode(&r).len() < Kind::Record.limit() / 64,
            "{}",
            encode(&r).len()
        );
        let back: Record = decode(&encode(&r), Kind::Record).unwrap();
        assert_eq!(format!("{back:?}"), format!("{r:?}"));
        let Record::Step { row: b, .. } = back else {
            panic!("{back:?}")
        };
        assert_eq!(b.mean_backoff.to_bits(), f64::NAN.to_bits());
        let err = decode::<Estimate>(&[1, 2], Kind::Estimate).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("a message (estimate) that cannot be decoded"),
            "{err}"
        );
    }
}
