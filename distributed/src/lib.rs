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
//! lost by `fleet` ([`ccmpc::experiment::RunCollector::lose`]).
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

use std::path::{Path, PathBuf};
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
    /// A binary of this crate is not where [`binary_beside_exe`] looks for
    /// it.
    #[error(
        "the `{name}` binary is in none of the folders looked in ({}): build the binaries \
         first (cargo build --manifest-path distributed/Cargo.toml --bins, with --release \
         for a release executable)",
        folders(.looked_in)
    )]
    MissingBinary {
        /// The binary's file name.
        name: String,
        /// The folders looked in, in order.
        looked_in: Vec<PathBuf>,
    },
}

/// `folders`, shown one after the other.
fn folders(folders: &[PathBuf]) -> String {
    if folders.is_empty() {
        return "none: the executable's path has no folder".to_owned();
    }
    folders
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

impl Error {
    /// A Zenoh error.
    pub fn zenoh(e: impl std::fmt::Display) -> Self {
        Self::Zenoh(e.to_string())
    }
}

/// Where [`binary_beside_exe`] looks for the binary `name` of this crate
/// (`agent`, `fleet`; the platform's executable suffix is added) for the
/// executable `exe`, in order: the folder of `exe`; then, if that folder is
/// named `examples` or `deps` (an example or a test built by Cargo), the
/// folder above it (`target/<profile>/`, where Cargo puts the binaries).
/// Empty when `exe` has no parent (a root or an empty path); a bare file
/// name's folder is the empty path, so its candidate is `name` relative to
/// the current folder (the running executable's path, from
/// [`std::env::current_exe`], is absolute).
#[must_use]
pub fn binary_candidates(exe: &Path, name: &str) -> Vec<PathBuf> {
    let file = format!("{name}{}", std::env::consts::EXE_SUFFIX);
    let Some(folder) = exe.parent() else {
        return Vec::new();
    };
    let mut candidates = vec![folder.join(&file)];
    if folder
        .file_name()
        .is_some_and(|f| f == "examples" || f == "deps")
    {
        if let Some(above) = folder.parent() {
            candidates.push(above.join(&file));
        }
    }
    candidates
}

/// The binary `name` of this crate (`agent`, `fleet`) built beside the
/// running executable: the first of [`binary_candidates`] of
/// [`std::env::current_exe`] that is a file.
///
/// # Errors
/// [`Error::MissingBinary`], naming the binary and the folders looked in,
/// if none is; [`Error::Other`] if the running executable's path is not
/// known.
pub fn binary_beside_exe(name: &str) -> Result<PathBuf, Error> {
    let exe = std::env::current_exe()
        .map_err(|e| Error::Other(format!("the path of this executable: {e}")))?;
    let candidates = binary_candidates(&exe, name);
    if let Some(found) = candidates.iter().find(|c| c.is_file()) {
        return Ok(found.clone());
    }
    Err(Error::MissingBinary {
        name: format!("{name}{}", std::env::consts::EXE_SUFFIX),
        looked_in: candidates
            .iter()
            .filter_map(|c| c.parent().map(Path::to_path_buf))
            .collect(),
    })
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

/// How the agents exchange their estimates (`[network] mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Each agent waits for every estimate of step `k` before it computes
    /// its cell: the in-process run, bit for bit.
    #[default]
    Lockstep,
    /// The agents keep time (outer step `k` starts `k T_out` after the
    /// common start, in wall time scaled by `time_scale`); each waits at
    /// most `deadline` into the step for the estimates of step `k`, then
    /// uses the newest estimate it has of each other agent, however old.
    Deadline,
}

/// The `[network]` section of a scenario file: an extension read by this
/// crate only (the library's loader refuses it as an unknown field). Its
/// times are in simulated seconds; the agents' clocks run them at
/// `time_scale` wall seconds per simulated second.
///
/// `deadline` mode: what an agent receives is delayed and dropped on
/// purpose, per link and message, by seeded draws ([`Network::link`]):
/// the estimate of step `k` that agent `sender` publishes reaches agent
/// `receiver` `latency ± jitter` (uniform) after it arrives, or never with
/// probability `loss`. An agent at step `k` uses, of each other agent, the
/// newest estimate of a step `≤ k` that has reached it by then, held as it
/// is (no prediction of where that agent went since: the paper assumes
/// every estimate is current and says nothing of stale ones); before any,
/// the scenario's start, which is every agent's estimate of step 0. The
/// step of the estimate used is recorded (`network.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Network {
    /// The exchange.
    pub mode: Mode,
    /// How long into outer step `k` an agent waits for the estimates of
    /// step `k`, s, in `(0, T_out)` (`deadline` mode only).
    pub deadline: f64,
    /// The delay added to every message, s (`deadline` mode only).
    pub latency: f64,
    /// The half-width of the uniform spread around `latency`, s, at most
    /// `latency` (`deadline` mode only).
    pub jitter: f64,
    /// The probability that a message is dropped, in `[0, 1]` (`deadline`
    /// mode only).
    pub loss: f64,
    /// The seed of the delays and drops.
    pub seed: u64,
    /// Wall seconds per simulated second of the agents' clocks (`deadline`
    /// mode only), in `(0, 1000]`: 1 runs in real time, 0.1 ten times
    /// faster.
    pub time_scale: f64,
}

impl Default for Network {
    /// `lockstep`; for `deadline`, a wait of 0.05 s, no delay, no loss,
    /// seed 0, real time.
    fn default() -> Self {
        Self {
            mode: Mode::Lockstep,
            deadline: 0.05,
            latency: 0.0,
            jitter: 0.0,
            loss: 0.0,
            seed: 0,
            time_scale: 1.0,
        }
    }
}

impl Network {
    /// Checks the section against the scenario's outer period `t_out`, s.
    ///
    /// # Errors
    /// [`Error::Other`] naming the field, its value and what it must be:
    /// a `deadline` outside `(0, t_out)`, a negative or non-finite
    /// `latency`, a `jitter` outside `[0, latency]`, a `loss` outside
    /// `[0, 1]`, a `time_scale` outside `(0, 1000]`; and in
    /// `lockstep` mode, any delay or loss (it has none to inject).
    pub fn validate(&self, t_out: f64) -> Result<(), Error> {
        let bad = |field: &str, value: f64, expected: &str| {
            Err(Error::Other(format!(
                "[network] {field} = {value}: expected {expected}"
            )))
        };
        if !(self.deadline > 0.0 && self.deadline < t_out) {
            return bad(
                "deadline",
                self.deadline,
                &format!("a time in (0, T_out = {t_out}) s"),
            );
        }
        if !(self.latency >= 0.0 && self.latency.is_finite()) {
            return bad("latency", self.latency, "a finite time ≥ 0 s");
        }
        if !(self.jitter >= 0.0 && self.jitter <= self.latency) {
            return bad(
                "jitter",
                self.jitter,
                &format!(
                    "a time in [0, latency = {}] s (the delay latency ± jitter is never negative)",
                    self.latency
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.loss) {
            return bad("loss", self.loss, "a probability in [0, 1]");
        }
        if !(self.time_scale > 0.0 && self.time_scale <= 1e3) {
            return bad("time_scale", self.time_scale, "a factor in (0, 1000]");
        }
        if self.mode == Mode::Lockstep && (self.latency > 0.0 || self.loss > 0.0) {
            return Err(Error::Other(format!(
                "[network] latency = {} and loss = {} need mode = \"deadline\": lockstep waits \
                 for every estimate and injects nothing",
                self.latency, self.loss
            )));
        }
        Ok(())
    }

    /// What the link from `sender` to `receiver` does to the estimate of
    /// step `k`: `None` if it drops it, else the delay it adds, s of
    /// simulated time. A pure function of (`seed`, `receiver`, `sender`,
    /// `k`): the draws do not depend on the order in which messages
    /// arrive, and a test can recompute them.
    #[must_use]
    pub fn link(&self, receiver: usize, sender: usize, k: usize) -> Option<f64> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        // One stream per message: 16 bits of receiver and of sender, 32 of
        // the step (a scenario has fewer agents and steps).
        rng.set_stream(((receiver as u64) << 48) | ((sender as u64 & 0xffff) << 32) | k as u64);
        let dropped = rng.random::<f64>() < self.loss;
        let u: f64 = rng.random_range(-1.0..=1.0);
        (!dropped).then_some(self.latency + self.jitter * u)
    }
}

/// The area of the intersection of the convex polygons `a` and `b`
/// (vertices counter-clockwise, as the cells of
/// [`ccmpc::experiment::StepRow::cell`]), m²: `a` clipped by each edge of
/// `b` (Sutherland–Hodgman), then the shoelace formula. Two cells of one
/// partition meet along an edge, an intersection of zero area to rounding;
/// two cells computed from different estimates can overlap.
#[must_use]
pub fn overlap_area(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let mut clipped: Vec<[f64; 2]> = a.to_vec();
    for (i, &p) in b.iter().enumerate() {
        let q = b[(i + 1) % b.len()];
        // Inside: to the left of p → q.
        let side = |v: [f64; 2]| (q[0] - p[0]) * (v[1] - p[1]) - (q[1] - p[1]) * (v[0] - p[0]);
        let input = std::mem::take(&mut clipped);
        for (j, &u) in input.iter().enumerate() {
            let v = input[(j + 1) % input.len()];
            let (su, sv) = (side(u), side(v));
            if su >= 0.0 {
                clipped.push(u);
            }
            if (su >= 0.0) != (sv >= 0.0) {
                let t = su / (su - sv);
                clipped.push([u[0] + t * (v[0] - u[0]), u[1] + t * (v[1] - u[1])]);
            }
        }
        if clipped.is_empty() {
            return 0.0;
        }
    }
    let n = clipped.len();
    let twice: f64 = (0..n)
        .map(|i| {
            let (u, v) = (clipped[i], clipped[(i + 1) % n]);
            u[0] * v[1] - v[0] * u[1]
        })
        .sum();
    (0.5 * twice).max(0.0)
}

/// What the network did to a run (`network.json` of `fleet`): how old the
/// estimates used were, how late the steps started, and whether the cells
/// the agents computed from them overlapped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NetworkReport {
    /// The `[network]` section of the run.
    pub network: Network,
    /// The rounds recorded.
    pub rounds: usize,
    /// Estimates of other agents used (one per agent, other agent present
    /// and round).
    pub estimates_used: usize,
    /// Their mean age, outer steps.
    pub mean_age_steps: f64,
    /// Their largest age, outer steps.
    pub max_age_steps: usize,
    /// The share of them that were of the current step.
    pub current_share: f64,
    /// The largest delay of a step's start after its time, s of simulated
    /// time (0 in lockstep).
    pub max_lag_s: f64,
    /// Rounds in which two agents' cells overlap by more than
    /// [`OVERLAP_REL`] times the area of `W`.
    pub rounds_with_overlap: usize,
    /// Pairs of cells (per round, summed) that overlap so.
    pub overlapping_pairs: usize,
    /// The largest such overlap, m².
    pub largest_overlap_m2: f64,
}

/// An overlap of two cells counts when its area exceeds this share of the
/// area of `W`: far above rounding (cells of one partition meet along an
/// edge), far below any area a vehicle occupies.
pub const OVERLAP_REL: f64 = 1e-9;

/// The scenario both binaries run, from the file `path`, with `duration`
/// (s), if given, in place of its `timing.duration`, and its `[network]`
/// section (absent: [`Network::default`], lockstep). A file that has only
/// a `[network]` section is the §4.4 scenario with that network.
///
/// # Errors
/// [`Error::Other`] with the loader's message for a file that cannot be
/// read or is not a valid scenario, and [`Network::validate`]'s for a bad
/// `[network]` section.
pub fn scenario(
    path: &std::path::Path,
    duration: Option<f64>,
) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
    scenario_with_grid(path, duration, None)
}

/// [`scenario`], then, if `grid` is `Some(k)`, its region and agents
/// replaced by `k × k` agents on a jittered 10 m grid
/// ([`ccmpc::experiment::Scenario::with_grid`], the scenario's seed), as
/// `four_uav --grid K` does.
///
/// # Errors
/// As [`scenario`], and [`Error::Other`] naming `--grid` for a `k` that
/// `with_grid` refuses.
pub fn scenario_with_grid(
    path: &std::path::Path,
    duration: Option<f64>,
    grid: Option<usize>,
) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
    let (s, network) = scenario_file(path, duration)?;
    let s = match grid {
        None => s,
        Some(k) => {
            let seed = s.noise.seed;
            s.with_grid(k, seed)
                .map_err(|e| Error::Other(format!("--grid {k}: {e}")))?
        }
    };
    Ok((s, network))
}

fn scenario_file(
    path: &std::path::Path,
    duration: Option<f64>,
) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
    let shown = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    let mut table: toml::Table =
        toml::from_str(&text).map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    let (mut s, network) = match table.remove("network") {
        // The library's loader, on the file itself: its messages keep
        // their lines and columns.
        None => (
            ccmpc::experiment::load_scenario(path).map_err(|e| Error::Other(e.to_string()))?,
            Network::default(),
        ),
        Some(section) => {
            let network: Network = section
                .try_into()
                .map_err(|e| Error::Other(format!("{shown}: [network]: {e}")))?;
            // A file of only `[network]` is §4.4 with that network (the
            // library refuses an empty scenario, as a mistake).
            let s = if table.is_empty() {
                ccmpc::experiment::Scenario::default()
            } else {
                let rest = toml::to_string(&table).map_err(|e| Error::Other(e.to_string()))?;
                ccmpc::experiment::Scenario::from_toml(&rest).map_err(|e| {
                    Error::Other(format!("{shown} (its [network] section aside): {e}"))
                })?
            };
            (s, network)
        }
    };
    if let Some(d) = duration {
        s.timing.duration = d;
        s.validate()
            .map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    }
    network
        .validate(s.timing.T_out)
        .map_err(|e| Error::Other(format!("{shown}: {e}")))?;
    Ok((s, network))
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

    /// [`scenario`] of a file holding `text`, in a scratch folder of its
    /// own (removed on drop, also when the test fails).
    fn network(text: &str) -> Result<(ccmpc::experiment::Scenario, Network), Error> {
        let dir = tempfile::Builder::new()
            .prefix("ccmpc-network-")
            .tempdir()
            .unwrap();
        let file = dir.path().join("scenario.toml");
        std::fs::write(&file, text).unwrap();
        scenario(&file, None)
    }

    /// The `[network]` section: read beside the library's scenario, every
    /// bad value refused by name, value and what it must be.
    #[test]
    fn the_network_section_is_read_and_checked() {
        let (s, n) = network("[timing]\nduration = 2.0\n").unwrap();
        assert_eq!((s.timing.duration, n), (2.0, Network::default()));
        let (s, n) = network("[network]\nmode = \"deadline\"\n").unwrap();
        assert_eq!(
            (s, n.mode),
            (ccmpc::experiment::Scenario::default(), Mode::Deadline)
        );
        let (s, n) = network(
            "[timing]\nduration = 2.0\n[network]\nmode = \"deadline\"\nlatency = 0.02\n\
             jitter = 0.01\nloss = 0.1\nseed = 3\n",
        )
        .unwrap();
        assert_eq!(s.timing.duration, 2.0);
        assert_eq!(
            (n.mode, n.latency, n.jitter, n.loss, n.seed, n.deadline),
            (Mode::Deadline, 0.02, 0.01, 0.1, 3, 0.05)
        );
        for (section, expected) in [
            ("deadline = 0.2", "[network] deadline = 0.2: expected a time in (0, T_out = 0.2) s"),
            ("deadline = 0.0", "[network] deadline = 0: expected a time in (0, T_out = 0.2) s"),
            ("latency = -0.1", "[network] latency = -0.1: expected a finite time ≥ 0 s"),
            ("latency = 0.01\njitter = 0.02", "[network] jitter = 0.02: expected a time in [0, latency = 0.01] s (the delay latency ± jitter is never negative)"),
            ("loss = 1.5", "[network] loss = 1.5: expected a probability in [0, 1]"),
            ("time_scale = 0.0", "[network] time_scale = 0: expected a factor in (0, 1000]"),
            ("time_scale = 1e20", "[network] time_scale = 100000000000000000000: expected a factor in (0, 1000]"),
        ] {
            let e = network(&format!("[network]\nmode = \"deadline\"\n{section}\n")).unwrap_err();
            assert!(e.to_string().ends_with(expected), "{e}");
        }
        let e = network("[network]\nloss = 0.1\n").unwrap_err();
        assert!(e.to_string().contains("need mode = \"deadline\""), "{e}");
        let e = network("[network]\nmode = \"deadlin\"\n").unwrap_err();
        assert!(
            e.to_string()
                .contains("[network]: unknown variant `deadlin`"),
            "{e}"
        );
        let e = network("[network]\nlatncy = 0.1\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `latncy`"), "{e}");
        // The rest of the file is still the library's scenario.
        let e = network("[network]\nmode = \"deadline\"\n[timing]\nduraton = 1.0\n").unwrap_err();
        assert!(
            e.to_string().contains("(its [network] section aside)"),
            "{e}"
        );
        assert!(e.to_string().contains("duraton"), "{e}");
    }

    /// The shipped `scenarios/paper_deadline.toml`: §4.4 but for its name,
    /// in `deadline` mode.
    #[test]
    fn the_shipped_deadline_scenario_is_section_4_4_over_a_network() {
        let file =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper_deadline.toml");
        let (s, n) = scenario(&file, None).unwrap();
        let paper = ccmpc::experiment::Scenario::default();
        assert_eq!(s.name, "paper-4.4-deadline");
        assert_eq!(
            ccmpc::experiment::Scenario {
                name: paper.name.clone(),
                ..s
            },
            paper
        );
        assert_eq!(
            (
                n.mode,
                n.deadline,
                n.latency,
                n.jitter,
                n.loss,
                n.time_scale
            ),
            (Mode::Deadline, 0.05, 0.02, 0.01, 0.1, 1.0)
        );
    }

    /// The link draws: a pure function of (seed, receiver, sender, step),
    /// dropping a share `loss` of the messages (within five standard
    /// deviations of the binomial count over 20 000 draws), their delays
    /// uniform in `latency ± jitter` (mean within five standard errors).
    #[test]
    fn the_links_drop_and_delay_as_drawn() {
        let n = Network {
            mode: Mode::Deadline,
            latency: 0.04,
            jitter: 0.03,
            loss: 0.3,
            seed: 5,
            ..Network::default()
        };
        assert_eq!(n.link(1, 2, 7), n.link(1, 2, 7));
        let draws: Vec<Option<f64>> = (0..20_000)
            .map(|m| n.link(m % 4, (m / 4) % 4, m / 16))
            .collect();
        let dropped = draws.iter().filter(|d| d.is_none()).count() as f64;
        let (count, p) = (draws.len() as f64, n.loss);
        assert!(
            (dropped - count * p).abs() < 5.0 * (count * p * (1.0 - p)).sqrt(),
            "{dropped}"
        );
        let delays: Vec<f64> = draws.into_iter().flatten().collect();
        assert!(delays.iter().all(|d| (0.01..=0.07).contains(d)));
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        let se = 0.03 / 3f64.sqrt() / (delays.len() as f64).sqrt();
        assert!((mean - 0.04).abs() < 5.0 * se, "{mean}");
        // Another seed, other draws; no loss, every message through.
        let other = Network {
            seed: 6,
            ..n.clone()
        };
        assert!((0..100).any(|k| other.link(0, 1, k) != n.link(0, 1, k)));
        let lossless = Network { loss: 0.0, ..n };
        assert!((0..1000).all(|k| lossless.link(0, 1, k).is_some()));
    }

    /// A binary is looked for beside the executable, and above an
    /// `examples/` or `deps/` folder; missing, the error names it and the
    /// folders looked in.
    #[test]
    fn binaries_are_looked_for_beside_the_executable_and_above_examples() {
        let exe = |name: &str| format!("{name}{}", std::env::consts::EXE_SUFFIX);
        let target = Path::new("/work/target/debug");
        assert_eq!(
            binary_candidates(&target.join(exe("fleet")), "agent"),
            [target.join(exe("agent"))]
        );
        for folder in ["examples", "deps"] {
            let built = target.join(folder).join(exe("network_effects-0123abcd"));
            assert_eq!(
                binary_candidates(&built, "fleet"),
                [
                    target.join(folder).join(exe("fleet")),
                    target.join(exe("fleet"))
                ]
            );
        }
        // An `examples` folder is one named so, not one whose name ends so.
        let other = Path::new("/work/my-examples").join(exe("x"));
        assert_eq!(
            binary_candidates(&other, "fleet"),
            [Path::new("/work/my-examples").join(exe("fleet"))]
        );
        assert!(binary_candidates(Path::new("/"), "fleet").is_empty());
        let missing = "no-such-binary-of-ccmpc-distributed";
        let message = binary_beside_exe(missing).unwrap_err().to_string();
        let looked_in: Vec<String> = binary_candidates(&std::env::current_exe().unwrap(), missing)
            .iter()
            .map(|c| c.parent().unwrap().display().to_string())
            .collect();
        // This test's binary is in `target/<profile>/deps/`: two folders.
        assert_eq!(looked_in.len(), 2, "{looked_in:?}");
        assert!(
            message.starts_with(&format!(
                "the `{}` binary is in none of the folders looked in ({}): build",
                exe(missing),
                looked_in.join(", ")
            )),
            "{message}"
        );
    }

    /// The intersection areas of hand-drawn squares and triangles.
    #[test]
    fn overlaps_are_the_areas_of_the_intersections() {
        let square = |x: f64, y: f64, side: f64| {
            vec![[x, y], [x + side, y], [x + side, y + side], [x, y + side]]
        };
        let unit = square(0.0, 0.0, 1.0);
        // Offset by half a side in x: half the area; in x and y: a quarter.
        assert_eq!(overlap_area(&unit, &square(0.5, 0.0, 1.0)), 0.5);
        assert_eq!(overlap_area(&unit, &square(0.5, 0.5, 1.0)), 0.25);
        // Inside, either way round; disjoint; meeting along an edge.
        assert_eq!(overlap_area(&unit, &square(0.25, 0.25, 0.5)), 0.25);
        assert_eq!(overlap_area(&square(0.25, 0.25, 0.5), &unit), 0.25);
        assert_eq!(overlap_area(&unit, &square(3.0, 0.0, 1.0)), 0.0);
        assert_eq!(overlap_area(&unit, &square(1.0, 0.0, 1.0)), 0.0);
        // The triangle under the diagonal y = x of the square [0, 2]²
        // clipped by the unit square: the unit square's lower triangle.
        let triangle = vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]];
        assert_eq!(overlap_area(&unit, &triangle), 0.5);
        // Two cells of one partition of [0, 2]² by the line x = 0.8.
        let left = vec![[0.0, 0.0], [0.8, 0.0], [0.8, 2.0], [0.0, 2.0]];
        let right = vec![[0.8, 0.0], [2.0, 0.0], [2.0, 2.0], [0.8, 2.0]];
        assert!(overlap_area(&left, &right) < 1e-15);
    }
}
