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
//! A run that stops mid-way writes the part simulated and exits with code
//! 2; any other error writes nothing and exits with code 1.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::{Child, ExitCode};
use std::time::Duration;

use zenoh::handlers::FifoChannelHandler;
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
    Summary, VehicleEnd, VehicleFlight, VehicleStep,
};
use ccmpc_distributed::{
    agent_of, binary_beside_exe, decode, encode, fleet_config, key, overlap_area,
    scenario_with_grid, start_key, stop_key, End, Error, Mode, Network, NetworkReport, Record,
    Start, Stop, OVERLAP_REL, REPUBLISH,
};

/// How long the fleet waits for the agents' next message before it gives
/// up.
const PATIENCE: Duration = Duration::from_secs(60);

/// In `deadline` mode, how long after every agent is up outer step 0
/// starts (wall time): for the agents to find each other.
const START_MARGIN: Duration = Duration::from_millis(300);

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
}

impl Gathering {
    /// Nothing gathered yet of agents that start at `starts`.
    fn new(starts: Vec<[f64; 2]>) -> Self {
        let n = starts.len();
        Self {
            pending: BTreeMap::new(),
            last: vec![None; n],
            lost_from: vec![None; n],
            back_from: vec![None; n],
            starts,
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

    /// A record: kept if its agent is in its step, and then its agent's
    /// last.
    fn take(&mut self, sample: Sample) -> Result<(), Error> {
        let n = self.starts.len();
        let r: Record = decode(&sample.payload().to_bytes(), "record")?;
        let (rk, agent) = match &r {
            Record::Step { k, row, .. } => (*k, row.agent),
            Record::Failed { k, agent, .. } => (*k, *agent),
        };
        if agent >= n {
            return Ok(());
        }
        if self.in_step(agent, rk) {
            if let Record::Step { path, metrics, .. } = &r {
                let position = path.last().copied().unwrap_or(self.starts[agent]);
                self.last[agent] = Some((rk, position, metrics.clone()));
            }
            self.pending.entry(rk).or_insert_with(|| vec![None; n])[agent] = Some(r);
        }
        Ok(())
    }

    /// A change of a token; only an end matters (a token that comes back is
    /// a restarted agent, whose records the restart already expects). An
    /// agent's token is gone: every record it sent came before (one link,
    /// in order), so the records still in `records` are taken, and it is
    /// lost after the last of them. `kill`: the `--kill` flags, to say
    /// whether it was killed.
    fn on_liveliness(
        &mut self,
        sample: Result<Sample, zenoh::Error>,
        records: &Subscriber<FifoChannelHandler<Sample>>,
        kill: &[(usize, f64)],
    ) -> Result<(), Error> {
        let sample = sample.map_err(Error::zenoh)?;
        let Some(j) = agent_of(sample.key_expr().as_str()).filter(|&j| j < self.starts.len())
        else {
            return Ok(());
        };
        if sample.kind() != SampleKind::Delete {
            return Ok(());
        }
        if self.lost_from[j].is_some() {
            return Err(Error::Other(format!(
                "agent {j} lost a second time (its token went again): this version handles \
                 one loss per agent"
            )));
        }
        while let Some(sample) = records.try_recv().map_err(Error::zenoh)? {
            self.take(sample)?;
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
    let (summary, stopped) = fleet.summary(collector, got, failure)?;
    fleet.reap(after, &gone)?;
    network_csv.flush()?;
    let out = write_outputs(staged, recorder, &tally.report(), &summary, &s)?;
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
                    "{flag} {j}@{t}: expected an agent of the {n} (0 to {}) and a time of an \
                     outer step up to {:.3} s (the run's last outer step is at {:.3} s)",
                    n - 1,
                    last_step as f64 * s.timing.T_out,
                    outer_steps.saturating_sub(1) as f64 * s.timing.T_out
                )));
            }
            if list[..i].iter().any(|&(other, _)| other == j) {
                return Err(Error::Other(format!(
                    "{flag} {j}@{t}: agent {j} is named twice (once each in this version)"
                )));
            }
        }
    }
    for &(j, t) in &args.restart {
        if mode != Mode::Deadline {
            return Err(Error::Other(format!(
                "--restart {j}@{t}: a restarted agent rejoins a `deadline` run only"
            )));
        }
        if !args
            .kill
            .iter()
            .any(|&(k, tk)| k == j && step_of(tk) + 1 < step_of(t))
        {
            return Err(Error::Other(format!(
                "--restart {j}@{t}: expected a --kill {j}@T at least two steps earlier"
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
    /// The session, closed after everything declared on it.
    _session: zenoh::Session,
}

impl Links {
    /// A router listening on `endpoint`, for the fleet `name`.
    async fn open(name: &str, endpoint: &str) -> Result<Self, Error> {
        let session = zenoh::open(fleet_config(endpoint)?)
            .await
            .map_err(Error::zenoh)?;
        let records = session
            .declare_subscriber(key(name, "*", "record"))
            .await
            .map_err(Error::zenoh)?;
        let ends = session
            .declare_subscriber(key(name, "*", "end"))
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
            .await
            .map_err(Error::zenoh)?;
        Ok(Self {
            alive,
            start_pub,
            stop_pub,
            ends,
            records,
            _session: session,
        })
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
        c.spawn().map_err(|e| {
            Error::Other(format!(
                "starting agent {i} ({}): {e}",
                self.agent.display()
            ))
        })
    }
}

/// Deadline: waits until every one of the `n` agents is up (its token is
/// there), then the common start, ns since the Unix epoch, and its
/// message.
async fn common_start(
    alive: &Subscriber<FifoChannelHandler<Sample>>,
    n: usize,
) -> Result<(u64, Vec<u8>), Error> {
    let mut up = vec![false; n];
    while up.iter().any(|u| !u) {
        let sample = tokio::time::timeout(PATIENCE, alive.recv_async())
            .await
            .map_err(|_| {
                Error::Timeout(format!(
                    "agents {:?} not up in {PATIENCE:?}",
                    (0..n).filter(|&i| !up[i]).collect::<Vec<_>>()
                ))
            })?
            .map_err(Error::zenoh)?;
        if let Some(i) = agent_of(sample.key_expr().as_str()) {
            if i < n && sample.kind() == SampleKind::Put {
                up[i] = true;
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
        let links = Links::open(&name, &endpoint).await?;
        let spawner = Spawner {
            agent: binary_beside_exe("agent")?,
            args,
            name,
            endpoint,
        };
        let mut children = Agents(Vec::with_capacity(n));
        for i in 0..n {
            children.0.push(spawner.spawn(i, None)?);
        }
        let start = match mode {
            Mode::Lockstep => None,
            Mode::Deadline => Some(common_start(&links.alive, n).await?),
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
            gathering: Gathering::new(s.agents.iter().map(|a| a.position).collect()),
            start,
        })
    }

    /// Gathers and records the rounds until the run's end or a failure:
    /// the step whose start the agents' ends are to be of, and the failure.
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

    /// Waits for the record of step `k` of every agent not lost by then,
    /// and returns them (in agent order).
    async fn gather(&mut self, k: usize) -> Result<Vec<Option<Record>>, Error> {
        let patience = tokio::time::Instant::now() + PATIENCE;
        while !self.gathering.complete(k) {
            // Until the first records, the start again and again: an agent
            // may have missed it.
            let tick = if k == 0 && self.start.is_some() {
                REPUBLISH
            } else {
                PATIENCE
            };
            let links = &self.links;
            // Records first: an agent's records reach the router before its
            // token's end, and must be taken before the end is.
            tokio::select! {
                biased;
                sample = links.records.recv_async() => {
                    self.gathering.take(sample.map_err(Error::zenoh)?)?;
                }
                sample = links.alive.recv_async() => {
                    self.gathering.on_liveliness(sample, &links.records, &self.args.kill)?;
                }
                () = tokio::time::sleep(tick.min(patience.saturating_duration_since(tokio::time::Instant::now()))) => {
                    if tokio::time::Instant::now() >= patience {
                        return Err(Error::Timeout(format!(
                            "no record of step {k} from every agent in {PATIENCE:?}"
                        )));
                    }
                    if let Some((_, bytes)) = self.start.as_ref().filter(|_| k == 0) {
                        links.start_pub.put(bytes.clone()).await.map_err(Error::zenoh)?;
                    }
                }
            }
        }
        let n = self.s.agents.len();
        Ok(self
            .gathering
            .pending
            .remove(&k)
            .unwrap_or_else(|| vec![None; n]))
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
                    .map_err(|e| Error::Other(format!("--kill {j}@{t}: {e}")))?;
                self.until_lost(j, t).await?;
            }
        }
        Ok(())
    }

    /// Waits for the end of the token of agent `j`, killed by `--kill
    /// j@t`, before anything else is decided.
    async fn until_lost(&mut self, j: usize, t: f64) -> Result<(), Error> {
        let patience = tokio::time::Instant::now() + PATIENCE;
        let links = &self.links;
        while self.gathering.lost_from[j].is_none() {
            tokio::select! {
                biased;
                sample = links.records.recv_async() => {
                    self.gathering.take(sample.map_err(Error::zenoh)?)?;
                }
                sample = links.alive.recv_async() => {
                    self.gathering.on_liveliness(sample, &links.records, &self.args.kill)?;
                }
                () = tokio::time::sleep_until(patience) => {
                    return Err(Error::Timeout(format!(
                        "--kill {j}@{t}: its liveliness token did not go in {PATIENCE:?}"
                    )));
                }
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
                        "--restart {j}@{t}: agent {j} ran to the run's end before it was lost; \
                         there is no step to rejoin at"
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
    /// whether its process died after its last step without one.
    async fn ends(&self, after: usize) -> Result<(Vec<Option<End>>, Vec<bool>), Error> {
        let n = self.s.agents.len();
        let links = &self.links;
        let stop = encode(&Stop { after });
        links
            .stop_pub
            .put(stop.clone())
            .await
            .map_err(Error::zenoh)?;
        let mut got: Vec<Option<End>> = vec![None; n];
        // The word again every REPUBLISH until every end is in; an agent that
        // dies now, after its last step, ends as its last record says.
        let patience = tokio::time::Instant::now() + PATIENCE;
        let mut gone = vec![false; n];
        while (0..n).any(|j| got[j].is_none() && !self.is_lost(j, after) && !gone[j]) {
            tokio::select! {
                sample = links.ends.recv_async() => {
                    let sample = sample.map_err(Error::zenoh)?;
                    let e: End = decode(&sample.payload().to_bytes(), "end")?;
                    if e.agent < n && e.after == after {
                        let agent = e.agent;
                        got[agent] = Some(e);
                    }
                }
                sample = links.alive.recv_async() => {
                    let sample = sample.map_err(Error::zenoh)?;
                    if let Some(j) = agent_of(sample.key_expr().as_str()).filter(|&j| j < n) {
                        let ended_there = self.gathering.last[j].as_ref().is_some_and(|l| l.0 + 1 == after);
                        if sample.kind() == SampleKind::Delete && got[j].is_none() && ended_there {
                            gone[j] = true;
                        }
                    }
                }
                () = tokio::time::sleep(REPUBLISH) => {
                    if tokio::time::Instant::now() >= patience {
                        return Err(Error::Timeout(format!("no end from every agent in {PATIENCE:?}")));
                    }
                    links.stop_pub.put(stop.clone()).await.map_err(Error::zenoh)?;
                }
            }
        }
        Ok((got, gone))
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
        let alpha = got
            .iter()
            .flatten()
            .map(|e| e.alpha)
            .next()
            .ok_or_else(|| Error::Other("no agent is left at the end".to_owned()))?;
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

    /// Waits for every agent's process to end: an error for one that
    /// failed without being lost (at the start of step `after`, or `gone`
    /// after its last step); said for one lost without a `--kill`.
    fn reap(&mut self, after: usize, gone: &[bool]) -> Result<(), Error> {
        for (j, mut child) in std::mem::take(&mut self.children.0).into_iter().enumerate() {
            let status = child.wait().map_err(|e| Error::Other(e.to_string()))?;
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
