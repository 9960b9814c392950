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
use std::io::Write;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};

// The figures of the four_uav example, from the same file.
#[path = "../../../examples/common/figures.rs"]
mod figures;
use figures::{fig2, fig3, Figures, Recorder};

use ccmpc::experiment::{
    error_chain, AgentMetrics, ExperimentError, OutputDir, RunCollector, RunFailure, VehicleEnd,
    VehicleFlight, VehicleStep, EXIT_ERROR, EXIT_STOPPED,
};
use ccmpc_distributed::{
    agent_of, binary_beside_exe, decode, encode, fleet_config, key, overlap_area,
    scenario_with_grid, start_key, stop_key, End, Error, Mode, NetworkReport, Record, Start, Stop,
    OVERLAP_REL, REPUBLISH,
};

/// How long the fleet waits for the agents' next message before it gives
/// up.
const PATIENCE: Duration = Duration::from_secs(60);

/// In `deadline` mode, how long after every agent is up outer step 0
/// starts (wall time): for the agents to find each other.
const START_MARGIN: Duration = Duration::from_millis(300);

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
            "--duration" => {
                let v = value()?;
                a.duration = Some(
                    v.parse()
                        .map_err(|_| Error::Other(format!("--duration {v}: expected seconds")))?,
                );
            }
            "--grid" => {
                let v = value()?;
                a.grid = Some(
                    v.parse()
                        .map_err(|_| Error::Other(format!("--grid {v}: expected a count")))?,
                );
            }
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
struct Agents(Vec<std::process::Child>);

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
    let n = s.agents.len();
    let outer_steps = (s.timing.duration / s.timing.T_out).round() as usize;
    let step_of = |t: f64| (t / s.timing.T_out).round() as usize;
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
        if network.mode != Mode::Deadline {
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
    let staged = OutputDir::prepare(&args.out).map_err(|e| Error::Other(error_chain(&e)))?;
    // trajectory.csv, and what the figures draw (as four_uav's).
    let mut csv = Recorder {
        csv: staged
            .trajectory()
            .map_err(|e| Error::Other(error_chain(&e)))?,
        figures: Figures::new(&s),
    };

    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let name = format!("run{}", std::process::id());
    let session = zenoh::open(fleet_config(&endpoint)?)
        .await
        .map_err(Error::zenoh)?;
    let records = session
        .declare_subscriber(key(&name, "*", "record"))
        .await
        .map_err(Error::zenoh)?;
    let ends = session
        .declare_subscriber(key(&name, "*", "end"))
        .await
        .map_err(Error::zenoh)?;
    let stop_pub = session
        .declare_publisher(stop_key(&name))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .await
        .map_err(Error::zenoh)?;
    let start_pub = session
        .declare_publisher(start_key(&name))
        .await
        .map_err(Error::zenoh)?;
    let alive = session
        .liveliness()
        .declare_subscriber(key(&name, "*", "alive"))
        .history(true)
        .await
        .map_err(Error::zenoh)?;

    let agent = binary_beside_exe("agent")?;
    // Agent i's process; a restarted one joins at a step, from the start.
    let spawn = |i: usize, join: Option<(usize, u64)>| {
        let mut c = std::process::Command::new(&agent);
        c.arg("--scenario").arg(&args.scenario).args([
            "--id",
            &i.to_string(),
            "--fleet",
            &name,
            "--connect",
            &endpoint,
        ]);
        if let Some(d) = args.duration {
            c.args(["--duration", &d.to_string()]);
        }
        if let Some(k) = args.grid {
            c.args(["--grid", &k.to_string()]);
        }
        if let Some((k, at)) = join {
            c.args(["--join", &k.to_string(), "--start-at", &at.to_string()]);
        }
        c.spawn()
            .map_err(|e| Error::Other(format!("starting agent {i} ({}): {e}", agent.display())))
    };
    let mut children = Agents(Vec::with_capacity(n));
    for i in 0..n {
        children.0.push(spawn(i, None)?);
    }

    // Deadline: once every agent is up, the common start.
    let start = match network.mode {
        Mode::Lockstep => None,
        Mode::Deadline => {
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
            Some((at, encode(&Start { at })))
        }
    };
    if let Some((_, bytes)) = &start {
        start_pub.put(bytes.clone()).await.map_err(Error::zenoh)?;
    }
    // What each agent used of the others, in both modes (in lockstep,
    // every estimate of the step, but of an agent lost).
    let mut network_csv = {
        let path = staged.file("network.csv");
        let file = std::fs::File::create(&path)
            .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(w, "t,agent,lag_s,neighbour,estimate_step,age_steps")
            .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
        Some((path, w))
    };

    let mut report = NetworkReport {
        network: network.clone(),
        ..NetworkReport::default()
    };
    let region_area = ccmpc::geometry::ConvexPolygon::from_vertices(s.region.vertices.clone())
        .map_err(|e| Error::Other(format!("{}: region: {e}", args.scenario.display())))?
        .area();
    let (mut age_sum, mut current) = (0usize, 0usize);
    let mut collector = RunCollector::new(&s, &mut csv)?;
    let mut failure: Option<Box<RunFailure>> = None;
    let mut after = outer_steps;
    let mut gathering = Gathering::new(s.agents.iter().map(|a| a.position).collect());
    let mut k = 0;
    while k < outer_steps {
        // Gather the record of step k of every agent not lost by then.
        let patience = tokio::time::Instant::now() + PATIENCE;
        while !gathering.complete(k) {
            // Until the first records, the start again and again: an agent
            // may have missed it.
            let tick = if k == 0 && start.is_some() {
                REPUBLISH
            } else {
                PATIENCE
            };
            // Records first: an agent's records reach the router before its
            // token's end, and must be taken before the end is.
            tokio::select! {
                biased;
                sample = records.recv_async() => {
                    gathering.take(sample.map_err(Error::zenoh)?)?;
                }
                sample = alive.recv_async() => {
                    gathering.on_liveliness(sample, &records, &args.kill)?;
                }
                () = tokio::time::sleep(tick.min(patience.saturating_duration_since(tokio::time::Instant::now()))) => {
                    if tokio::time::Instant::now() >= patience {
                        return Err(Error::Timeout(format!(
                            "no record of step {k} from every agent in {PATIENCE:?}"
                        )));
                    }
                    if let Some((_, bytes)) = start.as_ref().filter(|_| k == 0) {
                        start_pub.put(bytes.clone()).await.map_err(Error::zenoh)?;
                    }
                }
            }
        }
        let round = gathering
            .pending
            .remove(&k)
            .unwrap_or_else(|| vec![None; n]);
        let time = k as f64 * s.timing.T_out;
        for j in (0..n).filter(|&j| gathering.lost_from[j] == Some(k)) {
            collector.lose(j, time)?;
        }
        for j in (0..n).filter(|&j| gathering.back_from[j] == Some(k)) {
            collector.rejoin(j, time)?;
        }
        // A failed step ends the round, as a failed round of the
        // in-process fleet does: the first in agent order.
        if let Some(f) = round.iter().flatten().find_map(|r| match r {
            Record::Failed { failure, .. } => Some(failure.failure()),
            Record::Step { .. } => None,
        }) {
            failure = Some(f);
            after = k;
            break;
        }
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
            }) = r.filter(|_| gathering.in_step(i, k))
            else {
                continue;
            };
            for kj in used
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .filter_map(|(_, u)| *u)
            {
                let age = k.saturating_sub(kj);
                report.estimates_used += 1;
                age_sum += age;
                current += usize::from(age == 0);
                report.max_age_steps = report.max_age_steps.max(age);
            }
            report.max_lag_s = report.max_lag_s.max(lag);
            if let Some((path, w)) = &mut network_csv {
                for (j, kj) in used.iter().enumerate().filter(|&(j, _)| j != i) {
                    let (kj, age) = kj.map_or((String::new(), String::new()), |kj| {
                        (kj.to_string(), k.saturating_sub(kj).to_string())
                    });
                    writeln!(w, "{time},{i},{lag},{j},{kj},{age}")
                        .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
                }
            }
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
        // Cells that overlap: the agents used different estimates.
        report.rounds += 1;
        let mut overlapping = 0;
        for (a, sa) in steps.iter().enumerate() {
            for sb in &steps[a + 1..] {
                let area = overlap_area(&sa.row.cell, &sb.row.cell);
                if area > OVERLAP_REL * region_area {
                    overlapping += 1;
                    report.largest_overlap_m2 = report.largest_overlap_m2.max(area);
                }
            }
        }
        report.overlapping_pairs += overlapping;
        report.rounds_with_overlap += usize::from(overlapping > 0);
        if let Err(f) = collector.round(time, steps) {
            failure = Some(f);
            after = k;
            break;
        }
        if let Err(f) = collector.flights(time, flights) {
            failure = Some(f);
            after = k + 1;
            break;
        }
        for &(j, t) in &args.kill {
            if step_of(t) == k {
                let child = &mut children.0[j];
                child
                    .kill()
                    .and_then(|()| child.wait().map(drop))
                    .map_err(|e| Error::Other(format!("--kill {j}@{t}: {e}")))?;
                // Its token's end, before anything else is decided.
                let patience = tokio::time::Instant::now() + PATIENCE;
                while gathering.lost_from[j].is_none() {
                    tokio::select! {
                        biased;
                        sample = records.recv_async() => {
                            gathering.take(sample.map_err(Error::zenoh)?)?;
                        }
                        sample = alive.recv_async() => {
                            gathering.on_liveliness(sample, &records, &args.kill)?;
                        }
                        () = tokio::time::sleep_until(patience) => {
                            return Err(Error::Timeout(format!(
                                "--kill {j}@{t}: its liveliness token did not go in {PATIENCE:?}"
                            )));
                        }
                    }
                }
            }
        }
        // A restart a step before its step (or, for an agent that ran
        // ahead before it died, at the step after its last record): the new
        // process starts as the others begin that step, and catches up
        // (its lag is recorded).
        for &(j, t) in &args.restart {
            if step_of(t) == k + 1 {
                let join = gathering.lost_from[j].map_or(k + 1, |l| l.max(k + 1));
                if join >= outer_steps {
                    return Err(Error::Other(format!(
                        "--restart {j}@{t}: agent {j} ran to the run's end before it was lost; \
                         there is no step to rejoin at"
                    )));
                }
                let at = start.as_ref().map_or(0, |(at, _)| *at);
                children.0[j] = spawn(j, Some((join, at)))?;
                gathering.back_from[j] = Some(join);
            }
        }
        k += 1;
    }

    // Every agent's end as of the start of step `after`; of a lost agent,
    // the last it recorded.
    stop_pub
        .put(encode(&Stop { after }))
        .await
        .map_err(Error::zenoh)?;
    let is_lost = |j: usize| !gathering.in_step(j, after);
    let mut got: Vec<Option<End>> = vec![None; n];
    // The word again every REPUBLISH until every end is in; an agent that
    // dies now, after its last step, ends as its last record says.
    let patience = tokio::time::Instant::now() + PATIENCE;
    let mut gone = vec![false; n];
    while (0..n).any(|j| got[j].is_none() && !is_lost(j) && !gone[j]) {
        tokio::select! {
            sample = ends.recv_async() => {
                let sample = sample.map_err(Error::zenoh)?;
                let e: End = decode(&sample.payload().to_bytes(), "end")?;
                if e.agent < n && e.after == after {
                    let agent = e.agent;
                    got[agent] = Some(e);
                }
            }
            sample = alive.recv_async() => {
                let sample = sample.map_err(Error::zenoh)?;
                if let Some(j) = agent_of(sample.key_expr().as_str()).filter(|&j| j < n) {
                    let ended_there = gathering.last[j].as_ref().is_some_and(|l| l.0 + 1 == after);
                    if sample.kind() == SampleKind::Delete && got[j].is_none() && ended_there {
                        gone[j] = true;
                    }
                }
            }
            () = tokio::time::sleep(REPUBLISH) => {
                if tokio::time::Instant::now() >= patience {
                    return Err(Error::Timeout(format!("no end from every agent in {PATIENCE:?}")));
                }
                stop_pub
                    .put(encode(&Stop { after }))
                    .await
                    .map_err(Error::zenoh)?;
            }
        }
    }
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
                let (position, metrics) = gathering.last[j]
                    .clone()
                    .map_or((s.agents[j].position, AgentMetrics::default()), |l| {
                        (l.1, l.2)
                    });
                VehicleEnd { position, metrics }
            }
        })
        .collect();
    let (summary, stopped) = match collector.finish(alpha, vehicle_ends, failure) {
        Ok(summary) => (summary, None),
        Err(ExperimentError::Stopped { partial, .. }) => {
            let reason = partial.summary.stopped.as_ref().map(|r| r.reason.clone());
            (partial.summary, reason)
        }
        Err(e) => return Err(e.into()),
    };
    for (j, mut child) in std::mem::take(&mut children.0).into_iter().enumerate() {
        let status = child.wait().map_err(|e| Error::Other(e.to_string()))?;
        let killed = args.kill.iter().any(|&(a, _)| a == j);
        if !status.success() && (is_lost(j) || gone[j]) && !killed {
            // Lost without a --kill: the run went on without it, but say
            // how its process ended (its own message is on stderr above).
            eprintln!("fleet: agent {j}'s process, lost, ended with {status}");
        } else if !status.success() && !is_lost(j) && !gone[j] {
            return Err(Error::Other(format!(
                "agent {j}'s process ended with {status}"
            )));
        }
    }
    if let Some((path, mut w)) = network_csv {
        w.flush()
            .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
    }
    if report.estimates_used > 0 {
        report.mean_age_steps = age_sum as f64 / report.estimates_used as f64;
        report.current_share = current as f64 / report.estimates_used as f64;
    }
    let path = staged.file("network.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| Error::Other(e.to_string()))?;
    std::fs::write(&path, json + "\n")
        .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
    let Recorder { csv, figures } = csv;
    staged
        .finish_trajectory(csv)
        .map_err(|e| Error::Other(error_chain(&e)))?;
    staged
        .write_summary(&summary)
        .map_err(|e| Error::Other(error_chain(&e)))?;
    fig2(&figures, &s, &staged.file("fig2.svg"))
        .map_err(|e| Error::Other(format!("fig2.svg: {}", error_chain(&*e))))?;
    fig3(&figures, &staged.file("fig3.svg"))
        .map_err(|e| Error::Other(format!("fig3.svg: {}", error_chain(&*e))))?;
    let out = staged.commit().map_err(|e| Error::Other(error_chain(&e)))?;
    println!(
        "{} agents, {} outer steps: {}",
        n,
        summary.outer_steps,
        out.display()
    );
    Ok(stopped.map(|r| {
        format!(
            "{}: {r}; what it computed is in {}",
            args.scenario.display(),
            out.display()
        )
    }))
}
