//! A distributed run of a scenario (see the crate's documentation): one
//! `agent` process per agent on this machine, exchanging estimates over
//! Zenoh on the loopback interface, in the scenario's `[network]` mode
//! (`lockstep` without one).
//!
//! ```sh
//! cargo run --release --manifest-path distributed/Cargo.toml --bin fleet -- \
//!     --scenario scenarios/paper.toml --out out/fleet \
//!     [--kill AGENT@SECONDS] [--restart AGENT@SECONDS]
//! ```
//!
//! Takes the flags of the `four_uav` example (`--scenario FILE`, `--out DIR`,
//! `--duration S`, `--grid K`) and writes the same `trajectory.csv`,
//! `summary.json`, `fig2.svg` and `fig3.svg` (drawn by the same code), and
//! `network.csv`: per
//! step, agent and other agent, the step of the estimate used (empty for
//! an agent lost). `--kill AGENT@SECONDS` (fault injection, repeatable)
//! kills that agent's process once the round at that time is recorded; an
//! agent whose liveliness token goes (killed or not) is lost from the step
//! after its last record, the others go on, and `summary.json` names it.
//! `--restart AGENT@SECONDS` (`deadline` only, after a `--kill` of it)
//! starts a new process for it, a new vehicle from its start that joins
//! at that step.
//! A run that stops mid-way (a failure, or every agent lost) writes the
//! part simulated and exits with code 2; any other error writes nothing and
//! exits with code 1. Every record and end it receives is checked
//! ([`Record::check`], [`End::check`]); the messages refused, its own and
//! those its agents report, are counted in `network.json`'s `rejected`.
//! Its router admits only the agents it starts, with credentials made for
//! the run and given in their environment, each allowed its own keys
//! ([`ccmpc_distributed::fleet_config`]).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::{Child, ExitCode};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use zenoh::handlers::{FifoChannel, FifoChannelHandler};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

mod common;
use common::{outer_steps, parse};

// The figures of the four_uav example, from the same file.
#[path = "../../../examples/common/figures.rs"]
mod figures;
use figures::{fig2, fig3, Figures, Recorder};

// The exit codes of the four_uav example, from the same file.
#[path = "../../../examples/common/cli.rs"]
mod cli;
use cli::{EXIT_ERROR, EXIT_STOPPED};

use ccmpc::experiment::{
    error_chain, AgentMetrics, ExperimentError, OutputDir, RunCollector, RunFailure, Scenario,
    Summary, VehicleEnd, VehicleFlight, VehicleRun, VehicleStep,
};
use ccmpc::linalg::Num;
use ccmpc_distributed::{
    agent_of, binary_beside_exe, decode_checked, encode, fleet_config, fleet_key, key, limited,
    overlap_area, scenario_with_grid, start_key, stop_key, Credentials, End, Error, Kind, Mode,
    Network, NetworkReport, Reason, Record, Rejections, RunShape, Start, Stop, CREDENTIALS_ENV,
    OVERLAP_REL, REPUBLISH,
};

/// How long the fleet waits for the agents' next message before it gives
/// up.
const PATIENCE: Duration = Duration::from_secs(60);

/// In `deadline` mode, how long after every agent is up outer step 0
/// starts (wall time): for the agents to find each other.
const START_MARGIN: Duration = Duration::from_millis(300);

/// How many records (each at most [`Kind::limit`] bytes) and ends the
/// fleet's subscriptions hold unread. They are drained in every wait; a
/// full one makes its senders wait (a record is never dropped).
const QUEUE: usize = 64;

/// How long the fleet waits for an agent's process to exit once the run
/// is over (its end is in, or it was lost) before it kills it.
const EXIT_PATIENCE: Duration = Duration::from_secs(10);

/// The command line.
struct Arguments {
    scenario: PathBuf,
    out: PathBuf,
    duration: Option<f64>,
    /// `four_uav --grid K`: the scenario's agents replaced by `K × K` on a
    /// grid.
    grid: Option<usize>,
    /// Fault injection: kill agent `.0`'s process once the round at `.1`
    /// s is recorded.
    kill: Vec<(usize, f64)>,
    /// Start agent `.0` again (a new vehicle from its start), to join at
    /// the step at `.1` s (`deadline` only).
    restart: Vec<(usize, f64)>,
}

/// Reads the command line.
fn arguments() -> Result<Arguments, Error> {
    let mut args = std::env::args().skip(1);
    let mut a = Arguments {
        scenario: PathBuf::from("scenarios/paper.toml"),
        out: PathBuf::from("out/fleet"),
        duration: None,
        grid: None,
        kill: Vec::new(),
        restart: Vec::new(),
    };
    while let Some(flag) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| Error::Other(format!("{flag} needs a value")))
        };
        match flag.as_str() {
            "--scenario" => a.scenario = PathBuf::from(value()?),
            "--out" => a.out = PathBuf::from(value()?),
            "--duration" => a.duration = Some(parse(&flag, &value()?, "seconds")?),
            "--grid" => a.grid = Some(parse(&flag, &value()?, "a count")?),
            "--kill" | "--restart" => {
                let v = value()?;
                let parsed = v
                    .split_once('@')
                    .and_then(|(i, t)| Some((i.parse().ok()?, t.parse().ok()?)))
                    .filter(|&(_, t): &(usize, f64)| t.is_finite() && t >= 0.0)
                    .ok_or_else(|| {
                        Error::Other(format!(
                            "{flag} {v}: expected AGENT@SECONDS (an agent index and a time ≥ 0)"
                        ))
                    })?;
                if flag == "--kill" {
                    a.kill.push(parsed);
                } else {
                    a.restart.push(parsed);
                }
            }
            other => {
                return Err(Error::Other(format!(
                    "unknown argument {other:?} (use --scenario FILE, --out DIR, --duration S, \
                     --grid K, --kill AGENT@SECONDS, --restart AGENT@SECONDS)"
                )))
            }
        }
    }
    Ok(a)
}

/// Runs the fleet; exits with 2 for a run that stopped mid-way, 1 on any
/// other error.
#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> ExitCode {
    match fleet().await {
        Ok(None) => ExitCode::SUCCESS,
        Ok(Some(stopped)) => {
            eprintln!("error: {stopped}");
            ExitCode::from(EXIT_STOPPED)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_ERROR)
        }
    }
}

/// A free port of the loopback interface.
fn free_port() -> Result<u16, Error> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0")
        .map_err(|e| Error::Other(format!("no free port on 127.0.0.1: {e}")))?;
    let port = listener
        .local_addr()
        .map_err(|e| Error::Other(e.to_string()))?
        .port();
    Ok(port)
}

/// The agents' processes, killed if the fleet stops early.
struct Agents(Vec<Child>);

impl Drop for Agents {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// What the fleet knows of the agents while it gathers their records.
/// What it holds is bounded: one record per agent and step of the run not
/// yet gathered, each checked against the run.
struct Gathering {
    /// The records not yet gathered, per outer step, in agent order.
    pending: BTreeMap<usize, Vec<Option<Record>>>,
    /// Per agent: its last record (step, last position, metrics after it).
    last: Vec<Option<(usize, [f64; 2], AgentMetrics)>>,
    /// Per agent: the step from which it is lost, once its token is gone.
    lost_from: Vec<Option<usize>>,
    /// Per agent: the step at which it joins again, once restarted.
    back_from: Vec<Option<usize>>,
    /// Per agent: its position at the start (the last position of a
    /// record whose path is empty).
    starts: Vec<[f64; 2]>,
    /// Per agent: whether its token has been seen.
    up: Vec<bool>,
    /// The first step not yet gathered: a record of an earlier one is
    /// refused.
    next: usize,
    /// What the messages are checked against.
    shape: RunShape,
    /// The messages refused by the fleet.
    rejected: Rejections,
}

impl Gathering {
    /// Nothing gathered yet of agents that start at `starts`, in a run of
    /// the `shape`.
    fn new(starts: Vec<[f64; 2]>, shape: RunShape) -> Self {
        let n = starts.len();
        Self {
            pending: BTreeMap::new(),
            last: vec![None; n],
            lost_from: vec![None; n],
            back_from: vec![None; n],
            starts,
            up: vec![false; n],
            next: 0,
            shape,
            rejected: Rejections::default(),
        }
    }

    /// Whether agent `j` is in outer step `k`: not lost by then, or back
    /// by then.
    fn in_step(&self, j: usize, k: usize) -> bool {
        self.lost_from[j].is_none_or(|l| k < l) || self.back_from[j].is_some_and(|b| k >= b)
    }

    /// Whether the records of step `k` of every agent in it are in.
    fn complete(&self, k: usize) -> bool {
        self.pending.get(&k).is_some_and(|r| {
            r.iter()
                .enumerate()
                .all(|(j, r)| r.is_some() || !self.in_step(j, k))
        })
    }

    /// Whether no agent is in step `k` (every one lost).
    fn nobody(&self, k: usize) -> bool {
        (0..self.starts.len()).all(|j| !self.in_step(j, k))
    }

    /// A message of `kind` decoded and checked by `check` against the
    /// run, the agent of its key and (for a record) the first step not
    /// gathered; refused (counted), `None`.
    fn checked<T: serde::de::DeserializeOwned + serde::Serialize>(
        &mut self,
        sample: &Sample,
        kind: Kind,
        check: impl FnOnce(&T, Option<usize>, &RunShape, usize) -> Result<(), Reason>,
    ) -> Option<T> {
        let from = agent_of(sample.key_expr().as_str());
        decode_checked::<T>(&sample.payload().to_bytes(), kind)
            .and_then(|m| check(&m, from, &self.shape, self.next).map(|()| m))
            .map_err(|reason| self.rejected.add(kind, reason))
            .ok()
    }

    /// A record: checked ([`Record::check`]), then kept if its agent is in
    /// its step (the first of an agent and step; another is refused), and
    /// then its agent's last.
    fn take(&mut self, sample: &Sample) {
        let n = self.starts.len();
        let Some(r) = self.checked(sample, Kind::Record, Record::check) else {
            return;
        };
        let (rk, agent) = r.step_and_agent();
        if !self.in_step(agent, rk) {
            return;
        }
        let slot = &mut self.pending.entry(rk).or_insert_with(|| vec![None; n])[agent];
        if slot.is_some() {
            self.rejected.add(Kind::Record, Reason::Duplicate);
            return;
        }
        if let Record::Step { path, metrics, .. } = &r {
            let position = path.last().copied().unwrap_or(self.starts[agent]);
            self.last[agent] = Some((rk, position, metrics.clone()));
        }
        *slot = Some(r);
    }

    /// A record once the rounds are over: refused ones counted, the others
    /// (of agents that ran ahead of a failure) dropped.
    fn after_rounds(&mut self, sample: &Sample) {
        let _ = self.checked(sample, Kind::Record, Record::check);
    }

    /// An end, checked ([`End::check`]) against the step `asked` (the
    /// fleet's [`Stop`]; none yet during the rounds).
    fn end(&mut self, sample: &Sample, asked: Option<usize>) -> Option<End> {
        self.checked(sample, Kind::End, |e: &End, from, shape, _| {
            e.check(from, shape, asked)
        })
    }

    /// A change of a token. One that comes: its agent is up (a token that
    /// comes back is a restarted agent, whose records the restart already
    /// expects). One that goes: every record its agent sent came before
    /// (one link, in order), so the records in `records` (at most a
    /// queue's worth were there before it) are taken, and it is lost after
    /// the last of them. `kill`: the `--kill` flags, to say whether it was
    /// killed.
    fn on_liveliness(
        &mut self,
        sample: &Sample,
        records: &Subscriber<FifoChannelHandler<Sample>>,
        kill: &[(usize, f64)],
    ) -> Result<(), Error> {
        let Some(j) = agent_of(sample.key_expr().as_str()).filter(|&j| j < self.starts.len())
        else {
            return Ok(());
        };
        if sample.kind() != SampleKind::Delete {
            self.up[j] = true;
            return Ok(());
        }
        if self.lost_from[j].is_some() {
            return Err(Error::Other(format!(
                "agent {j} lost a second time (its token went again): this version handles \
                 one loss per agent"
            )));
        }
        for _ in 0..QUEUE {
            let Some(sample) = records.try_recv().map_err(Error::zenoh)? else {
                break;
            };
            self.take(&sample);
        }
        let from = self.last[j].as_ref().map_or(0, |l| l.0 + 1);
        self.lost_from[j] = Some(from);
        let killed = kill.iter().any(|&(a, _)| a == j);
        eprintln!(
            "fleet: agent {j} lost (its liveliness token is gone{}) after its record of step {}",
            if killed {
                ", killed by --kill"
            } else {
                "; not killed by --kill"
            },
            from.saturating_sub(1)
        );
        Ok(())
    }

    /// The agents lost, in words: `agent 0 (from step 3), …`.
    fn lost(&self) -> String {
        self.lost_from
            .iter()
            .enumerate()
            .filter_map(|(j, l)| l.map(|l| format!("agent {j} (from step {l})")))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Runs the fleet; `Some(message)` for a run that stopped mid-way.
async fn fleet() -> Result<Option<String>, Error> {
    let args = arguments()?;
    let (s, network) = scenario_with_grid(&args.scenario, args.duration, args.grid)?;
    let outer_steps = outer_steps(&s);
    check_faults(&args, &s, network.mode, outer_steps)?;
    let staged = OutputDir::prepare(&args.out).map_err(|e| Error::Other(error_chain(&e)))?;
    // trajectory.csv, and what the figures draw (as four_uav's).
    let mut recorder = Recorder {
        csv: staged
            .trajectory()
            .map_err(|e| Error::Other(error_chain(&e)))?,
        figures: Figures::new(&s),
    };
    let mut fleet = Fleet::start(&args, &s, network.mode, outer_steps).await?;
    let mut network_csv = NetworkCsv::create(&staged)?;
    let mut tally = Tally::new(&network, region_area(&s, &args)?);
    let mut collector = RunCollector::new(&s, &mut recorder)?;
    let (after, failure) = fleet
        .rounds(&mut collector, &mut tally, &mut network_csv)
        .await?;
    let (got, gone) = fleet.ends(after).await?;
    let rejected = fleet.rejected(&got);
    let (summary, stopped) = fleet.summary(collector, got, failure)?;
    fleet.reap(after, &gone)?;
    network_csv.flush()?;
    let mut report = tally.report();
    report.rejected = rejected;
    let out = write_outputs(staged, recorder, &report, &summary, &s)?;
    // A closed stdout (`fleet … | head -0`) ends the run quietly.
    cli::quiet_broken_pipe(writeln!(
        std::io::stdout(),
        "{} agents, {} outer steps: {}",
        s.agents.len(),
        summary.outer_steps,
        out.display()
    ))
    .map_err(|e| Error::Other(format!("standard output: {e}")))?;
    Ok(stopped.map(|r| {
        format!(
            "{}: {r}; what it computed is in {}",
            args.scenario.display(),
            out.display()
        )
    }))
}

/// The outer step at the time `t`, s, of a run of outer period `t_out`.
fn step_of(t: f64, t_out: f64) -> usize {
    (t / t_out).round() as usize
}

/// Checks the `--kill` and `--restart` flags against the scenario `s` of
/// `outer_steps` steps and the exchange `mode`.
fn check_faults(
    args: &Arguments,
    s: &Scenario,
    mode: Mode,
    outer_steps: usize,
) -> Result<(), Error> {
    let n = s.agents.len();
    let step_of = |t: f64| step_of(t, s.timing.T_out);
    for (flag, list) in [("--kill", &args.kill), ("--restart", &args.restart)] {
        for (i, &(j, t)) in list.iter().enumerate() {
            // A kill needs a step after it to be lost from, a restart a
            // step to join at: the last outer step is `outer_steps - 1`.
            let last_step = if flag == "--kill" {
                outer_steps.saturating_sub(2)
            } else {
                outer_steps.saturating_sub(1)
            };
            if j >= n || step_of(t) > last_step {
                return Err(Error::Other(format!(
                    "{flag} {j}@{}: expected an agent of the {n} (0 to {}) and a time of an \
                     outer step up to {} s (the run's last outer step is at {} s)",
                    Num(t),
                    n - 1,
                    Num(last_step as f64 * s.timing.T_out),
                    Num(outer_steps.saturating_sub(1) as f64 * s.timing.T_out)
                )));
            }
            if list[..i].iter().any(|&(other, _)| other == j) {
                return Err(Error::Other(format!(
                    "{flag} {j}@{}: agent {j} is named twice (once each in this version)",
                    Num(t)
                )));
            }
        }
    }
    for &(j, t) in &args.restart {
        if mode != Mode::Deadline {
            return Err(Error::Other(format!(
                "--restart {j}@{}: a restarted agent rejoins a `deadline` run only",
                Num(t)
            )));
        }
        if !args
            .kill
            .iter()
            .any(|&(k, tk)| k == j && step_of(tk) + 1 < step_of(t))
        {
            return Err(Error::Other(format!(
                "--restart {j}@{}: expected a --kill {j}@T at least two steps earlier",
                Num(t)
            )));
        }
    }
    Ok(())
}

/// The area of the scenario's region `W`, m², against which overlaps
/// count.
fn region_area(s: &Scenario, args: &Arguments) -> Result<f64, Error> {
    Ok(
        ccmpc::geometry::ConvexPolygon::from_vertices(s.region.vertices.clone())
            .map_err(|e| Error::Other(format!("{}: region: {e}", args.scenario.display())))?
            .area(),
    )
}

/// The Zenoh side of the fleet: its router session, what it hears of the
/// agents and what it says to them.
struct Links {
    /// The agents' liveliness tokens.
    alive: Subscriber<FifoChannelHandler<Sample>>,
    start_pub: Publisher<'static>,
    stop_pub: Publisher<'static>,
    ends: Subscriber<FifoChannelHandler<Sample>>,
    records: Subscriber<FifoChannelHandler<Sample>>,
    /// Records and ends refused for their size before they were queued.
    too_large: [Arc<AtomicU64>; 2],
    /// The fleet's own token, which its agents watch: they exit once it is
    /// gone (this process died).
    _token: LivelinessToken,
    /// The session, closed after everything declared on it.
    _session: zenoh::Session,
}

/// What came in ([`Links::next`]).
enum Heard {
    Record(Sample),
    End(Sample),
    Token(Sample),
}

impl Links {
    /// A router listening on `endpoint`, for the fleet `name` of the agents
    /// with `credentials` (agent `i` the `i`-th): the only users it admits,
    /// each allowed its own keys ([`fleet_config`]).
    async fn open(name: &str, endpoint: &str, credentials: &[Credentials]) -> Result<Self, Error> {
        let dictionary = Dictionary::write(credentials)?;
        let session = zenoh::open(fleet_config(
            endpoint,
            name,
            credentials.len(),
            &dictionary.file(),
        )?)
        .await
        .map_err(Error::zenoh)?;
        // Zenoh has read it: the secrets leave the disk.
        drop(dictionary);
        let too_large = [Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0))];
        let records = session
            .declare_subscriber(key(name, "*", "record"))
            .with(limited(
                FifoChannel::new(QUEUE),
                Kind::Record.limit(),
                too_large[0].clone(),
            ))
            .await
            .map_err(Error::zenoh)?;
        let ends = session
            .declare_subscriber(key(name, "*", "end"))
            .with(limited(
                FifoChannel::new(QUEUE),
                Kind::End.limit(),
                too_large[1].clone(),
            ))
            .await
            .map_err(Error::zenoh)?;
        let stop_pub = session
            .declare_publisher(stop_key(name))
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(Error::zenoh)?;
        let start_pub = session
            .declare_publisher(start_key(name))
            .await
            .map_err(Error::zenoh)?;
        let alive = session
            .liveliness()
            .declare_subscriber(key(name, "*", "alive"))
            .history(true)
            .with(FifoChannel::new(QUEUE))
            .await
            .map_err(Error::zenoh)?;
        let token = session
            .liveliness()
            .declare_token(fleet_key(name))
            .await
            .map_err(Error::zenoh)?;
        Ok(Self {
            alive,
            start_pub,
            stop_pub,
            ends,
            records,
            too_large,
            _token: token,
            _session: session,
        })
    }

    /// What comes first of a record, an end and a change of a token, or
    /// `None` at `until`. No subscription is favoured (a flood on one
    /// delays the others, never the patience).
    async fn next(&self, until: tokio::time::Instant) -> Result<Option<Heard>, Error> {
        tokio::select! {
            sample = self.records.recv_async() => Ok(Some(Heard::Record(sample.map_err(Error::zenoh)?))),
            sample = self.ends.recv_async() => Ok(Some(Heard::End(sample.map_err(Error::zenoh)?))),
            sample = self.alive.recv_async() => Ok(Some(Heard::Token(sample.map_err(Error::zenoh)?))),
            () = tokio::time::sleep_until(until) => Ok(None),
        }
    }

    /// The records and ends refused for their size so far.
    fn too_large(&self) -> Rejections {
        let mut r = Rejections::default();
        for (kind, count) in [Kind::Record, Kind::End].into_iter().zip(&self.too_large) {
            r.add_n(kind, Reason::TooLarge, count.load(Ordering::Relaxed));
        }
        r
    }
}

/// The router's user/password file while Zenoh reads it: in a folder of
/// the system's temporary folder that only this user may enter (mode
/// 0700), the file itself mode 0600, both removed on drop.
struct Dictionary(PathBuf);

impl Dictionary {
    /// The file of `credentials`, one `USER:PASSWORD` line each.
    fn write(credentials: &[Credentials]) -> Result<Self, Error> {
        let mut suffix = [0u8; 8];
        rand::RngCore::fill_bytes(&mut rand::rng(), &mut suffix);
        let suffix: String = suffix.iter().map(|b| format!("{b:02x}")).collect();
        let folder =
            std::env::temp_dir().join(format!("ccmpc-fleet-{}-{suffix}", std::process::id()));
        let failed = |e: std::io::Error| Error::Other(format!("{}: {e}", folder.display()));
        let mut builder = std::fs::DirBuilder::new();
        #[cfg(unix)]
        std::os::unix::fs::DirBuilderExt::mode(&mut builder, 0o700);
        builder.create(&folder).map_err(failed)?;
        let dictionary = Self(folder);
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
        let text: String = credentials
            .iter()
            .map(|c| format!("{}\n", c.to_env()))
            .collect();
        options
            .open(dictionary.file())
            .and_then(|mut f| f.write_all(text.as_bytes()))
            .map_err(|e| Error::Other(format!("{}: {e}", dictionary.file().display())))?;
        Ok(dictionary)
    }

    /// The file's path.
    fn file(&self) -> PathBuf {
        self.0.join("users")
    }
}

impl Drop for Dictionary {
    fn drop(&mut self) {
        // A folder left behind (the process killed) holds the secrets of a
        // run that is over.
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// What starts an agent's process: the `agent` binary, and what it is
/// told.
struct Spawner<'a> {
    agent: PathBuf,
    args: &'a Arguments,
    /// The fleet's name in the keys.
    name: String,
    /// The fleet's router.
    endpoint: String,
    /// Agent `i`'s credentials, the `i`-th, given in its environment.
    credentials: Vec<Credentials>,
}

impl Spawner<'_> {
    /// Agent `i`'s process; a restarted one joins at a step, from the
    /// start (`join`: the step and the run's start, ns since the Unix
    /// epoch).
    fn spawn(&self, i: usize, join: Option<(usize, u64)>) -> Result<Child, Error> {
        let mut c = std::process::Command::new(&self.agent);
        c.arg("--scenario").arg(&self.args.scenario).args([
            "--id",
            &i.to_string(),
            "--fleet",
            &self.name,
            "--connect",
            &self.endpoint,
        ]);
        if let Some(d) = self.args.duration {
            c.args(["--duration", &d.to_string()]);
        }
        if let Some(k) = self.args.grid {
            c.args(["--grid", &k.to_string()]);
        }
        if let Some((k, at)) = join {
            c.args(["--join", &k.to_string(), "--start-at", &at.to_string()]);
        }
        let credentials = self
            .credentials
            .get(i)
            .ok_or_else(|| Error::Other(format!("agent {i}: not an agent of this run")))?;
        c.env(CREDENTIALS_ENV, credentials.to_env());
        c.spawn().map_err(|e| {
            Error::Other(format!(
                "starting agent {i} ({}): {e}",
                self.agent.display()
            ))
        })
    }
}

/// Deadline: waits until every agent is up (its token is there), within
/// one [`PATIENCE`], taking in what else comes; then the common start, ns
/// since the Unix epoch, and its message. An agent whose token goes before
/// is an error at once.
async fn common_start(links: &Links, gathering: &mut Gathering) -> Result<(u64, Vec<u8>), Error> {
    let patience = tokio::time::Instant::now() + PATIENCE;
    while gathering.up.iter().any(|u| !u) {
        match links.next(patience).await? {
            None => {
                let down: Vec<usize> = (0..gathering.up.len())
                    .filter(|&i| !gathering.up[i])
                    .collect();
                return Err(Error::Timeout(format!(
                    "agents {down:?} not up in {PATIENCE:?}"
                )));
            }
            Some(Heard::Token(sample)) if sample.kind() == SampleKind::Delete => {
                if let Some(j) =
                    agent_of(sample.key_expr().as_str()).filter(|&j| j < gathering.up.len())
                {
                    return Err(Error::Other(format!(
                        "agent {j}'s liveliness token went before the run's start"
                    )));
                }
            }
            Some(Heard::Token(sample)) => gathering.on_liveliness(&sample, &links.records, &[])?,
            Some(Heard::Record(sample)) => gathering.take(&sample),
            Some(Heard::End(sample)) => {
                gathering.end(&sample, None);
            }
        }
    }
    let at = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_err(|e| Error::Other(e.to_string()))?
        + START_MARGIN;
    let at = u64::try_from(at.as_nanos()).map_err(|e| Error::Other(e.to_string()))?;
    Ok((at, encode(&Start { at })))
}

/// `network.csv`: per step, agent and other agent, the step of the
/// estimate used (empty for an agent lost), in both modes.
struct NetworkCsv {
    path: PathBuf,
    w: BufWriter<File>,
}

impl NetworkCsv {
    /// The file in the staged output, with its header.
    fn create(staged: &OutputDir) -> Result<Self, Error> {
        let path = staged.file("network.csv");
        let file =
            File::create(&path).map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        let mut csv = Self {
            path,
            w: BufWriter::new(file),
        };
        csv.write(format_args!(
            "t,agent,lag_s,neighbour,estimate_step,age_steps"
        ))?;
        Ok(csv)
    }

    /// One line.
    fn write(&mut self, line: std::fmt::Arguments) -> Result<(), Error> {
        writeln!(self.w, "{line}")
            .map_err(|e| Error::Other(format!("{}: {e}", self.path.display())))
    }

    /// The rows of agent `i` at step `k` (at `time`, s), its step `lag`
    /// s late, having used the estimates of the steps `used` (in agent
    /// order).
    fn rows(
        &mut self,
        time: f64,
        k: usize,
        i: usize,
        lag: f64,
        used: &[Option<usize>],
    ) -> Result<(), Error> {
        for (j, kj) in used.iter().enumerate().filter(|&(j, _)| j != i) {
            let (kj, age) = kj.map_or((String::new(), String::new()), |kj| {
                (kj.to_string(), k.saturating_sub(kj).to_string())
            });
            self.write(format_args!("{time},{i},{lag},{j},{kj},{age}"))?;
        }
        Ok(())
    }

    /// Flushes the file.
    fn flush(mut self) -> Result<(), Error> {
        self.w
            .flush()
            .map_err(|e| Error::Other(format!("{}: {e}", self.path.display())))
    }
}

/// What the network did to the run, as the rounds come in
/// (`network.json`).
struct Tally {
    report: NetworkReport,
    /// The area of `W`, m².
    region_area: f64,
    /// The sum of the ages of the estimates used, steps.
    age_sum: usize,
    /// How many of them were of the current step.
    current: usize,
}

impl Tally {
    /// Nothing yet, of a run over `network` in a region of `region_area`
    /// m².
    fn new(network: &Network, region_area: f64) -> Self {
        Self {
            report: NetworkReport {
                network: network.clone(),
                ..NetworkReport::default()
            },
            region_area,
            age_sum: 0,
            current: 0,
        }
    }

    /// Agent `i`'s step `k`: the steps of the estimates it `used` (in agent
    /// order) and its `lag`, s.
    fn step(&mut self, k: usize, i: usize, used: &[Option<usize>], lag: f64) {
        let report = &mut self.report;
        for kj in used
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .filter_map(|(_, u)| *u)
        {
            let age = k.saturating_sub(kj);
            report.estimates_used += 1;
            self.age_sum += age;
            self.current += usize::from(age == 0);
            report.max_age_steps = report.max_age_steps.max(age);
        }
        report.max_lag_s = report.max_lag_s.max(lag);
    }

    /// A round of `steps`: the cells that overlap (the agents used
    /// different estimates).
    fn round(&mut self, steps: &[VehicleStep]) {
        let report = &mut self.report;
        report.rounds += 1;
        let mut overlapping = 0;
        for (a, sa) in steps.iter().enumerate() {
            for sb in &steps[a + 1..] {
                let area = overlap_area(&sa.row.cell, &sb.row.cell);
                if area > OVERLAP_REL * self.region_area {
                    overlapping += 1;
                    report.largest_overlap_m2 = report.largest_overlap_m2.max(area);
                }
            }
        }
        report.overlapping_pairs += overlapping;
        report.rounds_with_overlap += usize::from(overlapping > 0);
    }

    /// The report, with its means.
    fn report(mut self) -> NetworkReport {
        let report = &mut self.report;
        if report.estimates_used > 0 {
            report.mean_age_steps = self.age_sum as f64 / report.estimates_used as f64;
            report.current_share = self.current as f64 / report.estimates_used as f64;
        }
        self.report
    }
}

/// A run in progress: the agents' processes, the fleet's Zenoh side, and
/// what it has gathered of the agents.
struct Fleet<'a> {
    args: &'a Arguments,
    s: &'a Scenario,
    outer_steps: usize,
    /// The agents' processes (a field before `links`: killed before the
    /// session closes).
    children: Agents,
    spawner: Spawner<'a>,
    links: Links,
    gathering: Gathering,
    /// Deadline: the common start, ns since the Unix epoch, and its
    /// message.
    start: Option<(u64, Vec<u8>)>,
}

impl<'a> Fleet<'a> {
    /// Opens the router, starts one agent per agent of `s` and, in
    /// `deadline` mode, gives them the common start once they are up.
    async fn start(
        args: &'a Arguments,
        s: &'a Scenario,
        mode: Mode,
        outer_steps: usize,
    ) -> Result<Self, Error> {
        let n = s.agents.len();
        let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
        let name = format!("run{}", std::process::id());
        let mut rng = rand::rng();
        let credentials: Vec<Credentials> =
            (0..n).map(|i| Credentials::generate(i, &mut rng)).collect();
        let links = Links::open(&name, &endpoint, &credentials).await?;
        let spawner = Spawner {
            agent: binary_beside_exe("agent")?,
            args,
            name,
            endpoint,
            credentials,
        };
        let mut children = Agents(Vec::with_capacity(n));
        for i in 0..n {
            children.0.push(spawner.spawn(i, None)?);
        }
        let shape = RunShape::of(s, outer_steps)?;
        let mut gathering = Gathering::new(s.agents.iter().map(|a| a.position).collect(), shape);
        let start = match mode {
            Mode::Lockstep => None,
            Mode::Deadline => Some(common_start(&links, &mut gathering).await?),
        };
        if let Some((_, bytes)) = &start {
            links
                .start_pub
                .put(bytes.clone())
                .await
                .map_err(Error::zenoh)?;
        }
        Ok(Self {
            args,
            s,
            outer_steps,
            children,
            spawner,
            links,
            gathering,
            start,
        })
    }

    /// Gathers and records the rounds until the run's end or a failure:
    /// the step whose start the agents' ends are to be of, and the failure
    /// (every agent lost is one, at once).
    async fn rounds(
        &mut self,
        collector: &mut RunCollector<'_>,
        tally: &mut Tally,
        csv: &mut NetworkCsv,
    ) -> Result<(usize, Option<Box<RunFailure>>), Error> {
        let n = self.s.agents.len();
        for k in 0..self.outer_steps {
            let round = self.gather(k).await?;
            let time = k as f64 * self.s.timing.T_out;
            let Some(round) = round else {
                // The run stops here (the collector keeps its last agent):
                // the reason names every agent lost, and when.
                let lost = self.gathering.lost();
                return Ok((
                    k,
                    Some(Box::new(RunFailure {
                        error: ExperimentError::Reported(format!("every agent is lost: {lost}")),
                        t: time,
                        agent: None,
                    })),
                ));
            };
            for j in (0..n).filter(|&j| self.gathering.lost_from[j] == Some(k)) {
                collector.lose(j, time)?;
            }
            for j in (0..n).filter(|&j| self.gathering.back_from[j] == Some(k)) {
                collector.rejoin(j, time)?;
            }
            // A failed step ends the round, as a failed round of the
            // in-process fleet does: the first in agent order.
            if let Some(f) = round.iter().flatten().find_map(|r| match r {
                Record::Failed { failure, .. } => Some(failure.failure()),
                Record::Step { .. } => None,
            }) {
                return Ok((k, Some(f)));
            }
            let (steps, flights) = self.unpack(k, round, tally, csv)?;
            tally.round(&steps);
            if let Err(f) = collector.round(time, steps) {
                return Ok((k, Some(f)));
            }
            if let Err(f) = collector.flights(time, flights) {
                return Ok((k + 1, Some(f)));
            }
            self.kill(k).await?;
            self.restart(k)?;
        }
        Ok((self.outer_steps, None))
    }

    /// Takes in what comes during the rounds, until `until`: records
    /// (checked, kept), ends (none is asked for yet: refused), changes of
    /// the tokens (an agent lost). Whether `until` came.
    async fn hear(&mut self, until: tokio::time::Instant) -> Result<bool, Error> {
        match self.links.next(until).await? {
            None => return Ok(true),
            Some(Heard::Record(sample)) => self.gathering.take(&sample),
            Some(Heard::End(sample)) => {
                self.gathering.end(&sample, None);
            }
            Some(Heard::Token(sample)) => {
                self.gathering
                    .on_liveliness(&sample, &self.links.records, &self.args.kill)?;
            }
        }
        Ok(false)
    }

    /// Waits for the record of step `k` of every agent not lost by then,
    /// and returns them (in agent order); `None` once every agent is lost.
    async fn gather(&mut self, k: usize) -> Result<Option<Vec<Option<Record>>>, Error> {
        self.gathering.next = k;
        let started = tokio::time::Instant::now();
        let patience = started + PATIENCE;
        // Until the first records, the start again and again on a fixed
        // schedule: an agent may have missed it.
        let mut republish = (k == 0 && self.start.is_some()).then_some(started + REPUBLISH);
        while !self.gathering.complete(k) {
            if self.gathering.nobody(k) {
                return Ok(None);
            }
            let now = tokio::time::Instant::now();
            if now >= patience {
                return Err(Error::Timeout(format!(
                    "no record of step {k} from every agent in {PATIENCE:?}"
                )));
            }
            if let Some(due) = republish.filter(|&due| now >= due) {
                if let Some((_, bytes)) = &self.start {
                    self.links
                        .start_pub
                        .put(bytes.clone())
                        .await
                        .map_err(Error::zenoh)?;
                }
                let mut next = due + REPUBLISH;
                while next <= now {
                    next += REPUBLISH;
                }
                republish = Some(next);
            }
            self.hear(republish.map_or(patience, |r| r.min(patience)))
                .await?;
        }
        let n = self.s.agents.len();
        Ok(Some(
            self.gathering
                .pending
                .remove(&k)
                .unwrap_or_else(|| vec![None; n]),
        ))
    }

    /// The steps and flights of the records of step `k` of the agents in
    /// it, each tallied and written to `network.csv`.
    fn unpack(
        &self,
        k: usize,
        round: Vec<Option<Record>>,
        tally: &mut Tally,
        csv: &mut NetworkCsv,
    ) -> Result<(Vec<VehicleStep>, Vec<VehicleFlight>), Error> {
        let n = self.s.agents.len();
        let time = k as f64 * self.s.timing.T_out;
        let (mut steps, mut flights) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for (i, r) in round.into_iter().enumerate() {
            let Some(Record::Step {
                row,
                partition_has_ties,
                path,
                fine,
                failure,
                used,
                lag,
                ..
            }) = r.filter(|_| self.gathering.in_step(i, k))
            else {
                continue;
            };
            tally.step(k, i, &used, lag);
            csv.rows(time, k, i, lag, &used)?;
            steps.push(VehicleStep {
                row: *row,
                partition_has_ties,
            });
            flights.push(VehicleFlight {
                agent: i,
                path,
                fine,
                failure: failure.map(|f| f.failure()),
            });
        }
        Ok((steps, flights))
    }

    /// Kills the processes that `--kill` names for step `k`, and waits for
    /// their tokens to go.
    async fn kill(&mut self, k: usize) -> Result<(), Error> {
        let args = self.args;
        for &(j, t) in &args.kill {
            if step_of(t, self.s.timing.T_out) == k {
                let child = &mut self.children.0[j];
                child
                    .kill()
                    .and_then(|()| child.wait().map(drop))
                    .map_err(|e| Error::Other(format!("--kill {j}@{}: {e}", Num(t))))?;
                self.until_lost(j, t).await?;
            }
        }
        Ok(())
    }

    /// Waits for the end of the token of agent `j`, killed by `--kill
    /// j@t`, before anything else is decided.
    async fn until_lost(&mut self, j: usize, t: f64) -> Result<(), Error> {
        let patience = tokio::time::Instant::now() + PATIENCE;
        while self.gathering.lost_from[j].is_none() {
            if self.hear(patience).await? {
                return Err(Error::Timeout(format!(
                    "--kill {j}@{}: its liveliness token did not go in {PATIENCE:?}",
                    Num(t)
                )));
            }
        }
        Ok(())
    }

    /// Starts the processes that `--restart` names for step `k + 1`: a
    /// restart a step before its step (or, for an agent that ran ahead
    /// before it died, at the step after its last record); the new process
    /// starts as the others begin that step, and catches up (its lag is
    /// recorded).
    fn restart(&mut self, k: usize) -> Result<(), Error> {
        let args = self.args;
        for &(j, t) in &args.restart {
            if step_of(t, self.s.timing.T_out) == k + 1 {
                let join = self.gathering.lost_from[j].map_or(k + 1, |l| l.max(k + 1));
                if join >= self.outer_steps {
                    return Err(Error::Other(format!(
                        "--restart {j}@{}: agent {j} ran to the run's end before it was lost; \
                         there is no step to rejoin at",
                        Num(t)
                    )));
                }
                let at = self.start.as_ref().map_or(0, |(at, _)| *at);
                self.children.0[j] = self.spawner.spawn(j, Some((join, at)))?;
                self.gathering.back_from[j] = Some(join);
            }
        }
        Ok(())
    }

    /// Whether agent `j` is lost at the start of step `after`.
    fn is_lost(&self, j: usize, after: usize) -> bool {
        !self.gathering.in_step(j, after)
    }

    /// Tells the agents to stop and gathers every agent's end as of the
    /// start of step `after` (of a lost agent, none); per agent, also
    /// whether its process died after its last step without one. The word
    /// goes again every [`REPUBLISH`] on a fixed schedule, within one
    /// [`PATIENCE`].
    async fn ends(&mut self, after: usize) -> Result<(Vec<Option<End>>, Vec<bool>), Error> {
        let n = self.s.agents.len();
        let stop = encode(&Stop { after });
        self.links
            .stop_pub
            .put(stop.clone())
            .await
            .map_err(Error::zenoh)?;
        let mut got: Vec<Option<End>> = vec![None; n];
        let started = tokio::time::Instant::now();
        let (patience, mut republish) = (started + PATIENCE, started + REPUBLISH);
        let mut gone = vec![false; n];
        while (0..n).any(|j| got[j].is_none() && !self.is_lost(j, after) && !gone[j]) {
            match self.links.next(republish.min(patience)).await? {
                Some(Heard::End(sample)) => self.take_end(&sample, after, &mut got),
                Some(Heard::Record(sample)) => self.gathering.after_rounds(&sample),
                Some(Heard::Token(sample)) => {
                    if let Some(j) = self.ended(&sample, after, &mut got)? {
                        gone[j] = true;
                    }
                }
                None => {
                    let now = tokio::time::Instant::now();
                    if now >= patience {
                        return Err(Error::Timeout(format!(
                            "no end from every agent in {PATIENCE:?}"
                        )));
                    }
                    self.links
                        .stop_pub
                        .put(stop.clone())
                        .await
                        .map_err(Error::zenoh)?;
                    while republish <= now {
                        republish += REPUBLISH;
                    }
                }
            }
        }
        Ok((got, gone))
    }

    /// An end received: checked ([`End::check`], of the step `after`),
    /// then the first of its agent in `got` (another is refused).
    fn take_end(&mut self, sample: &Sample, after: usize, got: &mut [Option<End>]) {
        if let Some(e) = self.gathering.end(sample, Some(after)) {
            let agent = e.agent;
            if got[agent].is_some() {
                self.gathering.rejected.add(Kind::End, Reason::Duplicate);
            } else {
                got[agent] = Some(e);
            }
        }
    }

    /// A change of a token while the fleet gathers the ends of step
    /// `after`: a token that goes without its agent's end (the ends queued
    /// before it taken first, at most a queue's worth) is an agent that
    /// died after its last step, which ends as its last record says if
    /// that was the step before `after` (`Some`), else an error at once.
    fn ended(
        &mut self,
        sample: &Sample,
        after: usize,
        got: &mut [Option<End>],
    ) -> Result<Option<usize>, Error> {
        let n = got.len();
        let Some(j) = agent_of(sample.key_expr().as_str()).filter(|&j| j < n) else {
            return Ok(None);
        };
        if sample.kind() != SampleKind::Delete || self.is_lost(j, after) {
            return Ok(None);
        }
        for _ in 0..QUEUE {
            let Some(end) = self.links.ends.try_recv().map_err(Error::zenoh)? else {
                break;
            };
            self.take_end(&end, after, got);
        }
        if got[j].is_some() {
            return Ok(None);
        }
        if self.gathering.last[j]
            .as_ref()
            .is_some_and(|l| l.0 + 1 == after)
        {
            return Ok(Some(j));
        }
        Err(Error::Other(format!(
            "agent {j}'s liveliness token went before its end of step {after} came"
        )))
    }

    /// The run's summary from the agents' ends `got` (of an agent without
    /// one, its last record) and the `failure` that stopped it, and the
    /// reason it stopped, if it did.
    fn summary(
        &self,
        collector: RunCollector<'_>,
        got: Vec<Option<End>>,
        failure: Option<Box<RunFailure>>,
    ) -> Result<(Summary, Option<String>), Error> {
        // Every agent's controller has the same α; without any end (every
        // agent lost), a vehicle of the scenario says it.
        let alpha = match got.iter().flatten().map(|e| e.alpha).next() {
            Some(alpha) => alpha,
            None => VehicleRun::new(self.s, 0)?.alpha(),
        };
        let vehicle_ends = got
            .into_iter()
            .enumerate()
            .map(|(j, e)| match e {
                Some(e) => VehicleEnd {
                    position: e.position,
                    metrics: e.metrics,
                },
                None => {
                    let (position, metrics) = self.gathering.last[j]
                        .clone()
                        .map_or((self.s.agents[j].position, AgentMetrics::default()), |l| {
                            (l.1, l.2)
                        });
                    VehicleEnd { position, metrics }
                }
            })
            .collect();
        match collector.finish(alpha, vehicle_ends, failure) {
            Ok(summary) => Ok((summary, None)),
            Err(ExperimentError::Stopped { partial, .. }) => {
                let reason = partial.summary.stopped.as_ref().map(|r| r.reason.clone());
                Ok((partial.summary, reason))
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Waits for every agent's process to end, within [`EXIT_PATIENCE`]
    /// (one still running then is killed, and an error): an error for one
    /// that failed without being lost (at the start of step `after`, or
    /// `gone` after its last step); said for one lost without a `--kill`.
    fn reap(&mut self, after: usize, gone: &[bool]) -> Result<(), Error> {
        let deadline = std::time::Instant::now() + EXIT_PATIENCE;
        for (j, mut child) in std::mem::take(&mut self.children.0).into_iter().enumerate() {
            let status = loop {
                if let Some(status) = child.try_wait().map_err(|e| Error::Other(e.to_string()))? {
                    break status;
                }
                if std::time::Instant::now() >= deadline {
                    let _ = child.kill();
                    let _ = child.wait();
                    return Err(Error::Timeout(format!(
                        "agent {j}'s process did not exit within {EXIT_PATIENCE:?} of the run's end"
                    )));
                }
                std::thread::sleep(Duration::from_millis(5));
            };
            let killed = self.args.kill.iter().any(|&(a, _)| a == j);
            let lost = self.is_lost(j, after);
            if !status.success() && (lost || gone[j]) && !killed {
                // Lost without a --kill: the run went on without it, but say
                // how its process ended (its own message is on stderr above).
                eprintln!("fleet: agent {j}'s process, lost, ended with {status}");
            } else if !status.success() && !lost && !gone[j] {
                return Err(Error::Other(format!(
                    "agent {j}'s process ended with {status}"
                )));
            }
        }
        Ok(())
    }

    /// Every message refused: by the fleet, and by the agents whose ends
    /// are in `got`.
    fn rejected(&self, got: &[Option<End>]) -> Rejections {
        let mut r = self.gathering.rejected.clone();
        r.merge(&self.links.too_large());
        for e in got.iter().flatten() {
            r.merge(&e.rejected);
        }
        r
    }
}

/// Writes `network.json`, `trajectory.csv`, `summary.json` and the figures
/// into the staged output, and commits it: the output folder.
fn write_outputs(
    staged: OutputDir,
    recorder: Recorder<BufWriter<File>>,
    report: &NetworkReport,
    summary: &Summary,
    s: &Scenario,
) -> Result<PathBuf, Error> {
    let path = staged.file("network.json");
    let json = serde_json::to_string_pretty(report).map_err(|e| Error::Other(e.to_string()))?;
    std::fs::write(&path, json + "\n")
        .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
    let Recorder { csv, figures } = recorder;
    staged
        .finish_trajectory(csv)
        .map_err(|e| Error::Other(error_chain(&e)))?;
    staged
        .write_summary(summary)
        .map_err(|e| Error::Other(error_chain(&e)))?;
    fig2(&figures, s, &staged.file("fig2.svg"))
        .map_err(|e| Error::Other(format!("fig2.svg: {}", error_chain(&*e))))?;
    fig3(&figures, &staged.file("fig3.svg"))
        .map_err(|e| Error::Other(format!("fig3.svg: {}", error_chain(&*e))))?;
    staged.commit().map_err(|e| Error::Other(error_chain(&e)))
}
