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
//! **Exchange**, chosen by the scenario's `[network]` section
//! ([`Network`]): in `lockstep` (the default), at outer step `k` each agent
//! publishes its estimate of step `k` and waits for every other agent's
//! estimate of step `k` before it computes its cell, so the run is the
//! in-process run of `ccmpc::experiment::run`, bit for bit. Zenoh does not
//! keep a message for a subscriber that comes later, and a message may be
//! dropped under congestion: an agent that is waiting publishes its
//! estimates of steps `k − 1` and `k` again every [`REPUBLISH`] until it has
//! every estimate of step `k` (the others may still be at `k − 1`, never
//! further behind). In `deadline`, the agents keep time from a common
//! start, wait at most `deadline` into each step, and use the newest
//! estimate they have of each other agent, with delays and drops injected
//! by seeded draws ([`Network::link`]).
//!
//! **Faults**: each agent holds a liveliness token; one whose token goes
//! (its process died) is dropped from the others' partitions and recorded
//! lost by `fleet` ([`ccmpc::experiment::RunCollector::lose`]). The fleet
//! holds one too ([`fleet_key`]): an agent exits once it is gone.
//!
//! **Bounds and checks**: no send waits on a queue that nobody reads, every
//! queue is bounded in count and in the size of what it holds, every wait
//! has a patience. Every message received is decoded with a size limit and
//! without trailing bytes ([`decode_checked`]) and checked against the run
//! ([`RunShape`], [`Estimate::check`], [`Record::check`], [`End::check`]);
//! one that fails is dropped and counted ([`Rejections`]), never the end of
//! an agent or of the run.
//!
//! **Who may join**: the router admits only the run's agents, by Zenoh's
//! user/password authentication with [`Credentials`] made for the run and
//! given to each agent in its environment ([`CREDENTIALS_ENV`]), and lets
//! agent `i` publish under its own keys only ([`access_rules`]): a message
//! of an agent speaking for another, or for the fleet, is dropped by the
//! router.
//!
//! **Network**: Zenoh over TCP on the loopback interface only; multicast
//! scouting is off, and every endpoint is explicit: the `fleet` process
//! listens on one port of `127.0.0.1` as a router, the agents are its
//! clients and listen nowhere, so every message goes through it
//! ([`agent_config`], [`fleet_config`]).
//!
//! The payloads are [`bincode`] encodings of the messages ([`Estimate`],
//! [`Record`], [`End`], [`Stop`], [`Start`]), so that every `f64` arrives
//! with its bits.
//!
//! **Layout**: `messages` (the wire messages and their keys), `checks`
//! (their decoding and checks, [`Kind`], [`Reason`], [`Rejections`]), `error`
//! ([`Error`]), `binaries` (where the binaries are looked for),
//! `zenoh_config` (the Zenoh configurations), `network` (the `[network]`
//! section and [`NetworkReport`]), `overlap` (the overlap of two cells),
//! `scenario` (the scenario both binaries load); every public item is
//! re-exported here.

mod binaries;
mod checks;
mod error;
mod messages;
mod network;
mod overlap;
mod scenario;
mod zenoh_config;

pub use binaries::{binary_beside_exe, binary_candidates};
pub use checks::{decode_checked, Kind, Reason, Rejections, RunShape};
pub use error::Error;
pub use messages::{
    agent_of, decode, encode, fleet_key, key, start_key, stop_key, End, Estimate, Record, Start,
    Stop, WireFailure, REPUBLISH,
};
pub use network::{Mode, Network, NetworkReport};
pub use overlap::{overlap_area, OVERLAP_REL};
pub use scenario::{scenario, scenario_with_grid, MAX_FLEET_AGENTS};
pub use zenoh_config::{
    access_rules, agent_config, fleet_config, limited, user_of, Credentials, CREDENTIALS_ENV,
    MAX_ZENOH_MESSAGE,
};
