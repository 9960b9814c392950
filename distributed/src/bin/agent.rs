//! One vehicle of a distributed run (see the crate's documentation):
//!
//! ```sh
//! agent --scenario FILE --id I --fleet NAME --connect tcp/127.0.0.1:PORT [--duration S] \
//!     [--grid K] [--join K --start-at NS]
//! ```
//!
//! Started by `fleet`, one per agent; with `--join`, a restarted agent of a
//! `deadline` run (a new vehicle from its start) that joins at outer step
//! `K` of the run that started at `NS` (ns since the Unix epoch). Exits with
//! 0 once the `fleet` process has its end, 1 on an error (said on stderr),
//! 3 once the fleet is gone (its liveliness token ended, or this process's
//! parent did). Every message it receives is checked
//! ([`ccmpc_distributed::decode_checked`], [`Estimate::check`],
//! [`Stop::check`]); one refused is counted and reported in its [`End`].
//! Its Zenoh credentials come from the environment
//! ([`ccmpc_distributed::CREDENTIALS_ENV`], set by `fleet`), never from the
//! command line.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ccmpc::experiment::{AgentMetrics, Scenario, VehicleRun};
use ccmpc::nalgebra::DVector;
use ccmpc_distributed::{
    agent_config, agent_of, decode_checked, encode, fleet_key, key, limited, scenario_with_grid,
    start_key, stop_key, user_of, Credentials, End, Error, Estimate, Kind, Mode, Network, Reason,
    Record, Rejections, RunShape, Start, Stop, WireFailure, CREDENTIALS_ENV, REPUBLISH,
};
use zenoh::handlers::{FifoChannel, FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample, SampleKind};
use zenoh::Session;

mod common;
use common::{outer_steps, parse};

/// How long an agent waits for anything before it gives up.
const PATIENCE: Duration = Duration::from_secs(60);

/// How many estimates an agent's subscription holds unread (each at most
/// [`Kind::limit`] bytes); a newer one pushes out the oldest, so that no
/// sender ever waits on it.
const ESTIMATE_QUEUE: usize = 256;

/// How many of the fleet's words and of the liveliness changes an agent's
/// subscriptions hold unread (drained in every wait).
const WORD_QUEUE: usize = 64;

/// How often an agent looks whether its parent process (the fleet) is
/// still the one that started it.
const PARENT_POLL: Duration = Duration::from_millis(250);

/// The exit code of an agent whose fleet is gone.
const EXIT_FLEET_GONE: i32 = 3;

/// The command line.
struct Arguments {
    scenario: PathBuf,
    id: usize,
    fleet: String,
    connect: String,
    duration: Option<f64>,
    /// `four_uav --grid K`: the scenario's agents replaced by a grid.
    grid: Option<usize>,
    /// A restarted agent (`deadline` only): the step it joins at, and the
    /// run's start, ns since the Unix epoch.
    join: Option<(usize, u64)>,
}

/// Reads the command line.
fn arguments() -> Result<Arguments, Error> {
    let mut args = std::env::args().skip(1);
    let (mut scenario, mut id, mut fleet, mut connect, mut duration) =
        (None, None, None, None, None);
    let (mut join, mut start_at, mut grid) = (None, None, None);
    while let Some(flag) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| Error::Other(format!("{flag} needs a value")))
        };
        match flag.as_str() {
            "--scenario" => scenario = Some(PathBuf::from(value()?)),
            "--id" => id = Some(parse(&flag, &value()?, "an agent index")?),
            "--fleet" => fleet = Some(value()?),
            "--connect" => connect = Some(value()?),
            "--duration" => duration = Some(parse(&flag, &value()?, "seconds")?),
            "--grid" => grid = Some(parse(&flag, &value()?, "a count")?),
            "--join" => join = Some(parse(&flag, &value()?, "an outer step")?),
            "--start-at" => {
                start_at = Some(parse(&flag, &value()?, "ns since the Unix epoch")?);
            }
            other => {
                return Err(Error::Other(format!(
                    "unknown argument {other:?} (use --scenario FILE --id I --fleet NAME \
                     --connect ENDPOINT [--duration S] [--grid K] [--join K --start-at NS])"
                )))
            }
        }
    }
    let missing = |what: &str| Error::Other(format!("{what} is required"));
    Ok(Arguments {
        scenario: scenario.ok_or_else(|| missing("--scenario"))?,
        id: id.ok_or_else(|| missing("--id"))?,
        fleet: fleet.ok_or_else(|| missing("--fleet"))?,
        connect: connect.ok_or_else(|| missing("--connect"))?,
        duration,
        grid,
        join: match (join, start_at) {
            (Some(k), Some(at)) => Some((k, at)),
            (None, None) => None,
            _ => return Err(Error::Other("--join and --start-at go together".to_owned())),
        },
    })
}

/// Runs the agent; exits with 1 on an error.
#[tokio::main(flavor = "multi_thread", worker_threads = 1)]
async fn main() -> ExitCode {
    match agent().await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agent: {e}");
            ExitCode::FAILURE
        }
    }
}

/// What an agent keeps through its run.
struct Agent {
    v: VehicleRun,
    id: usize,
    n: usize,
    outer_steps: usize,
    /// This agent's last two estimates, encoded (lockstep republishes
    /// them).
    sent: VecDeque<Vec<u8>>,
    /// Its state at the start of its last steps, for the [`End`] the
    /// fleet asks of it.
    states: VecDeque<(usize, [f64; 2], AgentMetrics)>,
    /// The fleet's word, once it came.
    stop: Option<Stop>,
    /// Per agent, whether it is in the run: an agent whose liveliness
    /// token is gone is lost; in `deadline` mode, present again when its
    /// token comes back (a restarted agent).
    present: Vec<bool>,
    /// What the messages it receives are checked against.
    shape: RunShape,
    /// The messages it refused (reported in its [`End`]); those refused
    /// for their size before they were queued are counted in
    /// [`Links::too_large`].
    rejected: Rejections,
}

impl Agent {
    /// The vehicle `v` of agent `id` of a run of the `shape`, every agent
    /// present, nothing sent yet.
    fn new(v: VehicleRun, id: usize, shape: RunShape) -> Self {
        Self {
            v,
            id,
            n: shape.agents,
            outer_steps: shape.outer_steps,
            sent: VecDeque::new(),
            states: VecDeque::new(),
            stop: None,
            present: vec![true; shape.agents],
            shape,
            rejected: Rejections::default(),
        }
    }

    /// An estimate received, decoded and checked ([`Estimate::check`],
    /// of a step up to `latest`); refused (counted), `None`. One on this
    /// agent's own key is not its own (its subscription hears only other
    /// sessions).
    fn estimate(&mut self, sample: &Sample, latest: usize) -> Option<Estimate> {
        let from = agent_of(sample.key_expr().as_str()).filter(|&j| j != self.id);
        let checked = decode_checked::<Estimate>(&sample.payload().to_bytes(), Kind::Estimate)
            .and_then(|e| e.check(from, &self.shape, latest).map(|()| e));
        self.kept(Kind::Estimate, checked)
    }

    /// The fleet's word, decoded and checked ([`Stop::check`]); refused
    /// (counted), `None`.
    fn word(&mut self, sample: Result<Sample, zenoh::Error>) -> Result<Option<Stop>, Error> {
        let sample = sample.map_err(Error::zenoh)?;
        let checked = decode_checked::<Stop>(&sample.payload().to_bytes(), Kind::Stop)
            .and_then(|s| s.check(&self.shape).map(|()| s));
        Ok(self.kept(Kind::Stop, checked))
    }

    /// The message `checked`, or `None` with its refusal counted.
    fn kept<T>(&mut self, kind: Kind, checked: Result<T, Reason>) -> Option<T> {
        checked
            .map_err(|reason| self.rejected.add(kind, reason))
            .ok()
    }

    /// Notes the state at the start of step `k` and this agent's estimate
    /// of it, returned encoded.
    fn begin(&mut self, k: usize) -> Vec<u8> {
        // Every one: in `deadline` mode an agent may run far ahead of the
        // slowest one, whose record the fleet waits for, and the fleet may
        // then ask for any (a few numbers each).
        self.states
            .push_back((k, self.v.position(), self.v.metrics().clone()));
        let mine = Estimate {
            agent: self.id,
            k,
            x_hat: self.v.estimate().as_slice().to_vec(),
            sigma_eps_trace: self.v.agent().moments().Sigma_eps().trace(),
            reference: self.v.reference(),
        };
        let bytes = encode(&mine);
        self.sent.push_back(bytes.clone());
        if self.sent.len() > 2 {
            self.sent.pop_front();
        }
        bytes
    }

    /// Step `k` from the other agents' estimates and references `others`
    /// (of the steps `used`, in agent order): its record, and whether the
    /// run ends with it (a failed step or flight).
    fn step(
        &mut self,
        k: usize,
        others: &[Known],
        used: Vec<Option<usize>>,
        lag: f64,
    ) -> Result<(Record, bool), Error> {
        let neighbours: Vec<(usize, &DVector<f64>)> =
            others.iter().map(|(j, e, _)| (*j, e)).collect();
        let references: Vec<(usize, &[[f64; 2]])> =
            others.iter().map(|(j, _, r)| (*j, r.as_slice())).collect();
        let record = match self.v.control_with_references(k, &neighbours, &references) {
            Err(f) => Record::Failed {
                k,
                agent: self.id,
                failure: WireFailure::of(&f),
            },
            Ok(step) => {
                let flight = self
                    .v
                    .fly()
                    .map_err(|f| Error::Other(f.error.to_string()))?;
                Record::Step {
                    k,
                    row: Box::new(step.row),
                    partition_has_ties: step.partition_has_ties,
                    path: flight.path,
                    fine: flight.fine,
                    failure: flight.failure.as_deref().map(WireFailure::of),
                    used,
                    metrics: self.v.metrics().clone(),
                    lag,
                }
            }
        };
        let done = !matches!(record, Record::Step { failure: None, .. });
        if !done && k + 1 == self.outer_steps {
            self.states.push_back((
                self.outer_steps,
                self.v.position(),
                self.v.metrics().clone(),
            ));
        }
        Ok((record, done))
    }

    /// Stopped during a step: notes the state after it, should the fleet
    /// ask for it.
    fn after_stop(&mut self) {
        if matches!(self.states.back(), Some(&(k, ..)) if k < self.outer_steps) {
            let after = self.states.back().map_or(0, |s| s.0) + 1;
            self.states
                .push_back((after, self.v.position(), self.v.metrics().clone()));
        }
    }

    /// The end the fleet asks for: the state at the start of the step of
    /// its word (of the run's end without one), with the messages refused
    /// (and those refused for their size, `too_large`).
    fn end(&self, too_large: &Rejections) -> Result<End, Error> {
        let after = self.stop.map_or(self.outer_steps, |s| s.after);
        let Some((_, position, metrics)) = self.states.iter().find(|s| s.0 == after).cloned()
        else {
            return Err(Error::Other(format!(
                "agent {}: the fleet asks for the state at the start of step {after}, which it does not have (it has {:?})",
                self.id,
                self.states.iter().map(|s| s.0).collect::<Vec<_>>()
            )));
        };
        let mut rejected = self.rejected.clone();
        rejected.merge(too_large);
        Ok(End {
            agent: self.id,
            after,
            position,
            metrics,
            alpha: self.v.alpha(),
            rejected,
        })
    }
}

/// The Zenoh side of an agent. No send waits on a queue of its own: its
/// estimates go to other sessions only, and each subscription either drops
/// its oldest sample when full (the estimates, republished in lockstep) or
/// is drained in every wait (the fleet's words, the tokens).
struct Links {
    estimates: Subscriber<RingChannelHandler<Sample>>,
    /// Estimates, words to stop and starts refused for their size before
    /// they were queued, in that order ([`Links::too_large`]).
    too_large: [Arc<AtomicU64>; 3],
    /// The agents' liveliness tokens.
    alive: Subscriber<FifoChannelHandler<Sample>>,
    stops: Subscriber<FifoChannelHandler<Sample>>,
    /// The fleet's token, watched: this process exits once it is gone
    /// ([`watch_fleet`]); undeclared before this agent's session closes.
    fleet_watch: Subscriber<()>,
    estimate_pub: Publisher<'static>,
    record_pub: Publisher<'static>,
    end_pub: Publisher<'static>,
}

impl Links {
    /// The subscriptions and publishers of agent `id` of the fleet `fleet`
    /// on `session`.
    async fn open(session: &Session, fleet: &str, id: usize) -> Result<Self, Error> {
        let own = id.to_string();
        let too_large: [Arc<AtomicU64>; 3] = Default::default();
        Ok(Self {
            estimates: session
                .declare_subscriber(key(fleet, "*", "estimate"))
                .allowed_origin(Locality::Remote)
                .with(limited(
                    RingChannel::new(ESTIMATE_QUEUE),
                    Kind::Estimate.limit(),
                    too_large[0].clone(),
                ))
                .await
                .map_err(Error::zenoh)?,
            alive: session
                .liveliness()
                .declare_subscriber(key(fleet, "*", "alive"))
                .history(true)
                .with(FifoChannel::new(WORD_QUEUE))
                .await
                .map_err(Error::zenoh)?,
            stops: session
                .declare_subscriber(stop_key(fleet))
                .with(limited(
                    FifoChannel::new(WORD_QUEUE),
                    Kind::Stop.limit(),
                    too_large[1].clone(),
                ))
                .await
                .map_err(Error::zenoh)?,
            fleet_watch: watch_fleet(session, fleet, id).await?,
            // Drop (Zenoh's default for a put): a lost estimate is
            // republished, or superseded by the next.
            estimate_pub: session
                .declare_publisher(key(fleet, &own, "estimate"))
                .congestion_control(CongestionControl::Drop)
                .allowed_destination(Locality::Remote)
                .await
                .map_err(Error::zenoh)?,
            // Block, bounded: Zenoh closes a link that cannot take a
            // blocking message within 5 s (`wait_before_close`).
            record_pub: session
                .declare_publisher(key(fleet, &own, "record"))
                .congestion_control(CongestionControl::Block)
                .allowed_destination(Locality::Remote)
                .await
                .map_err(Error::zenoh)?,
            end_pub: session
                .declare_publisher(key(fleet, &own, "end"))
                .congestion_control(CongestionControl::Block)
                .allowed_destination(Locality::Remote)
                .await
                .map_err(Error::zenoh)?,
            too_large,
        })
    }

    /// The messages refused for their size so far, per kind.
    fn too_large(&self) -> Rejections {
        let mut r = Rejections::default();
        for (kind, count) in [Kind::Estimate, Kind::Stop, Kind::Start]
            .into_iter()
            .zip(&self.too_large)
        {
            r.add_n(kind, Reason::TooLarge, count.load(Ordering::Relaxed));
        }
        r
    }

    /// Publishes the estimates `sent` (encoded), in order.
    async fn publish(&self, sent: &VecDeque<Vec<u8>>) -> Result<(), Error> {
        for bytes in sent {
            self.estimate_pub
                .put(bytes.clone())
                .await
                .map_err(Error::zenoh)?;
        }
        Ok(())
    }

    /// Publishes a record.
    async fn record(&self, record: &Record) -> Result<(), Error> {
        self.record_pub
            .put(encode(record))
            .await
            .map_err(Error::zenoh)
    }
}

/// Ends this process (agent `id`) with a word on stderr: its fleet is gone.
fn fleet_gone(id: usize, why: &str) -> ! {
    eprintln!("agent {id}: the fleet is gone ({why}); exiting");
    std::process::exit(EXIT_FLEET_GONE)
}

/// Watches this process's parent (the fleet, which started it): once it is
/// no longer the one that started it (looked at every [`PARENT_POLL`], from
/// before anything else), this process exits.
fn watch_parent(id: usize) {
    #[cfg(unix)]
    {
        let parent = std::os::unix::process::parent_id();
        std::thread::spawn(move || loop {
            std::thread::sleep(PARENT_POLL);
            if std::os::unix::process::parent_id() != parent {
                fleet_gone(id, "this process's parent ended");
            }
        });
    }
    #[cfg(not(unix))]
    let _ = id;
}

/// Watches the fleet `fleet`: once its liveliness token ends (within
/// milliseconds of its process's death on the loopback interface), this
/// process exits. The subscription to the token.
async fn watch_fleet(session: &Session, fleet: &str, id: usize) -> Result<Subscriber<()>, Error> {
    session
        .liveliness()
        .declare_subscriber(fleet_key(fleet))
        .history(true)
        .callback(move |sample: Sample| {
            if sample.kind() == SampleKind::Delete {
                fleet_gone(id, "its liveliness token is gone");
            }
        })
        .await
        .map_err(Error::zenoh)
}

impl Agent {
    /// A change of an agent's liveliness token: the agent whose presence
    /// it changes, if it does. A token that goes makes its agent lost; one
    /// that comes back (a restarted agent) makes it present again if
    /// `rejoin` (`deadline` mode; in lockstep a lost agent stays lost).
    fn liveliness(
        &mut self,
        sample: Result<Sample, zenoh::Error>,
        rejoin: bool,
    ) -> Result<Option<usize>, Error> {
        let sample = sample.map_err(Error::zenoh)?;
        let Some(j) = agent_of(sample.key_expr().as_str()).filter(|&j| j < self.n && j != self.id)
        else {
            return Ok(None);
        };
        let now = match sample.kind() {
            SampleKind::Delete => false,
            SampleKind::Put if rejoin => true,
            SampleKind::Put => return Ok(None),
        };
        if self.present[j] == now {
            return Ok(None);
        }
        self.present[j] = now;
        Ok(Some(j))
    }
}

/// The next time to republish on the fixed `REPUBLISH` schedule that
/// `due` is on, after `now` (a late wake-up skips the times it missed
/// rather than moving the schedule).
fn next_republish(due: tokio::time::Instant, now: tokio::time::Instant) -> tokio::time::Instant {
    let mut next = due + REPUBLISH;
    while next <= now {
        next += REPUBLISH;
    }
    next
}

/// Another agent's estimate and reference, as a step uses them: `(agent,
/// x̂, reference)`.
type Known = (usize, DVector<f64>, Vec<[f64; 2]>);

/// The newest estimate and reference of an agent: `(step, x̂, reference)`.
type Newest = (usize, DVector<f64>, Vec<[f64; 2]>);

/// What an estimate message carries for a step: `(x̂, reference)`.
type Payload = (Vec<f64>, Vec<[f64; 2]>);

/// Lockstep: at each step, every other agent's estimate of that step.
async fn lockstep(a: &mut Agent, links: &Links) -> Result<(), Error> {
    let (id, n) = (a.id, a.n);
    let mut known: HashMap<(usize, usize), Payload> = HashMap::new();
    for k in 0..a.outer_steps {
        a.begin(k);
        links.publish(&a.sent).await?;
        if let Some(stop) = estimates_of(a, links, &mut known, k).await? {
            a.stop = Some(stop);
            return Ok(());
        }
        // A lost agent's estimate of this step, had it come before the
        // token went, is not used: it is lost from the moment it is known
        // to be.
        let others: Vec<Known> = (0..n)
            .filter(|&j| j != id && a.present[j])
            .map(|j| {
                let (x, r) = &known[&(j, k)];
                (j, DVector::from_vec(x.clone()), r.clone())
            })
            .collect();
        known.retain(|&(_, kk), _| kk >= k);
        let used = (0..n)
            .map(|j| (j == id || a.present[j]).then_some(k))
            .collect();
        let (record, done) = a.step(k, &others, used, 0.0)?;
        links.record(&record).await?;
        if done {
            break;
        }
    }
    Ok(())
}

/// Lockstep: waits until `known` holds the estimate of step `k` of every
/// other agent present, publishing this agent's last estimates again
/// meanwhile; the fleet's word, if it comes first.
async fn estimates_of(
    a: &mut Agent,
    links: &Links,
    known: &mut HashMap<(usize, usize), Payload>,
    k: usize,
) -> Result<Option<Stop>, Error> {
    let (id, n) = (a.id, a.n);
    // One fixed patience per step, and the estimates again every
    // REPUBLISH from the step's start: the other agents' republished
    // estimates, which come in all the while, re-arm neither.
    let started = tokio::time::Instant::now();
    let patience = started + PATIENCE;
    let mut republish = started + REPUBLISH;
    while (0..n).any(|j| j != id && a.present[j] && !known.contains_key(&(j, k))) {
        tokio::select! {
            sample = links.estimates.recv_async() => {
                // No other agent can be past step k + 1 (it needs this
                // one's estimate of it): `known` holds steps k − 1 to k + 1.
                let sample = sample.map_err(Error::zenoh)?;
                if let Some(e) = a.estimate(&sample, k + 1).filter(|e| e.k + 1 >= k) {
                    known.insert((e.agent, e.k), (e.x_hat, e.reference));
                }
            }
            sample = links.alive.recv_async() => {
                a.liveliness(sample, false)?;
            }
            sample = links.stops.recv_async() => {
                if let Some(stop) = a.word(sample)? {
                    return Ok(Some(stop));
                }
            }
            () = tokio::time::sleep_until(republish.min(patience)) => {
                let now = tokio::time::Instant::now();
                if now >= patience {
                    return Err(Error::Timeout(format!(
                        "agent {id}: no estimate of step {k} from some agent in {PATIENCE:?}"
                    )));
                }
                if now >= republish {
                    links.publish(&a.sent).await?;
                    republish = next_republish(republish, now);
                }
            }
        }
    }
    Ok(None)
}

/// An estimate on its way to this agent through the injected network:
/// usable from `at` on.
struct Arriving {
    at: Instant,
    agent: usize,
    k: usize,
    x_hat: Vec<f64>,
    reference: Vec<[f64; 2]>,
}

/// `simulated` seconds in wall time, at `scale` wall seconds per simulated
/// second.
fn wall(simulated: f64, scale: f64) -> Duration {
    Duration::from_secs_f64(simulated * scale)
}

/// Deadline: what an agent knows of the others' estimates, the newest
/// usable of each and those still on their way. What it holds is bounded:
/// per other agent, one estimate of each step newer than its newest usable
/// and not past the run's clock (the steps that can still come), each of
/// the run's lengths.
struct Inbox<'a> {
    id: usize,
    n: usize,
    network: &'a Network,
    /// Per agent, its newest usable estimate; `None` for an agent of which
    /// none is known (lost, or back and not heard from since).
    newest: Vec<Option<Newest>>,
    arriving: Vec<Arriving>,
    /// The start of outer step 0, and the wall time of an outer step.
    clock: (Instant, Duration),
}

impl<'a> Inbox<'a> {
    /// The estimates `newest` of the agents present in `a`, none on its
    /// way yet, in a run whose steps start every `clock.1` from `clock.0`.
    fn new(
        a: &Agent,
        network: &'a Network,
        newest: Vec<Newest>,
        clock: (Instant, Duration),
    ) -> Self {
        Self {
            id: a.id,
            n: a.n,
            network,
            newest: newest
                .into_iter()
                .enumerate()
                .map(|(j, e)| a.present[j].then_some(e))
                .collect(),
            arriving: Vec::new(),
            clock,
        }
    }

    /// The newest step another agent can have begun by `now`: the step of
    /// the run's clock, and one more for the clocks' difference between
    /// processes (an agent starts step `k` no earlier than its time).
    fn latest(&self, now: Instant) -> usize {
        let (start, step) = self.clock;
        let elapsed = now.saturating_duration_since(start).as_secs_f64();
        (elapsed / step.as_secs_f64()).floor() as usize + 1
    }

    /// A message received: checked ([`Agent::estimate`]), then on its way
    /// through the injected network, unless the link drops it, its sender
    /// is not `present`, or it is no newer than what this agent has of its
    /// sender (its newest usable, or one on its way of the same step).
    fn receive(&mut self, a: &mut Agent, sample: &Sample) {
        let Some(e) = a.estimate(sample, self.latest(Instant::now())) else {
            return;
        };
        let j = e.agent;
        let newer = self.newest[j].as_ref().is_none_or(|(kk, _, _)| e.k > *kk);
        let again = self.arriving.iter().any(|m| m.agent == j && m.k == e.k);
        if !a.present[j] || !newer || again {
            return;
        }
        if let Some(delay) = self.network.link(self.id, j, e.k) {
            self.arriving.push(Arriving {
                at: Instant::now() + wall(delay, self.network.time_scale),
                agent: j,
                k: e.k,
                x_hat: e.x_hat,
                reference: e.reference,
            });
        }
    }

    /// At step `k` and time `now`: the estimates arrived by now of a step
    /// up to `k` become the newest where they are newer; those of agents
    /// not `present`, or older than the newest, are dropped.
    fn settle(&mut self, k: usize, present: &[bool], now: Instant) {
        let newest = &mut self.newest;
        self.arriving.retain(|m| {
            if !present[m.agent] {
                return false;
            }
            let newer = newest[m.agent].as_ref().is_none_or(|(kk, _, _)| m.k > *kk);
            let usable = m.at <= now && m.k <= k;
            if usable && newer {
                newest[m.agent] =
                    Some((m.k, DVector::from_vec(m.x_hat.clone()), m.reference.clone()));
            }
            !usable && newer
        });
    }

    /// Whether the newest estimate of every other agent `present` is of
    /// step `k`.
    fn fresh(&self, k: usize, present: &[bool]) -> bool {
        (0..self.n)
            .filter(|&j| j != self.id && present[j])
            .all(|j| self.newest[j].as_ref().is_some_and(|(kk, _, _)| *kk == k))
    }

    /// When the next estimate of a step up to `k` arrives, or `until` if
    /// none does before.
    fn wake(&self, k: usize, until: Instant) -> Instant {
        self.arriving
            .iter()
            .filter(|m| m.k <= k)
            .map(|m| m.at)
            .fold(until, Instant::min)
    }

    /// The step of the newest estimate of each agent (in agent order; this
    /// agent's: `k`).
    fn used(&self, k: usize) -> Vec<Option<usize>> {
        self.newest
            .iter()
            .enumerate()
            .map(|(j, e)| {
                if j == self.id {
                    Some(k)
                } else {
                    e.as_ref().map(|e| e.0)
                }
            })
            .collect()
    }

    /// The newest estimates and references of the other agents.
    fn others(&self) -> Vec<Known> {
        self.newest
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != self.id)
            .filter_map(|(j, e)| e.as_ref().map(|(_, x, r)| (j, x.clone(), r.clone())))
            .collect()
    }
}

/// Deadline: the agents keep time from the fleet's start; at each step an
/// agent waits at most `deadline` for the estimates of that step, then uses
/// the newest it has of each other agent ([`ccmpc_distributed::Network`]).
async fn deadline(
    a: &mut Agent,
    links: &Links,
    network: &Network,
    t_out: f64,
    (start, first): (Instant, usize),
    newest: Vec<Newest>,
) -> Result<(), Error> {
    let scale = network.time_scale;
    let mut inbox = Inbox::new(a, network, newest, (start, wall(t_out, scale)));
    for k in first..a.outer_steps {
        let scheduled = start + wall(k as f64 * t_out, scale);
        if let Some(stop) = sleep_until(a, links, &mut inbox, scheduled).await? {
            a.stop = Some(stop);
            return Ok(());
        }
        let lag = Instant::now()
            .saturating_duration_since(scheduled)
            .as_secs_f64()
            / scale;
        let bytes = a.begin(k);
        links.estimate_pub.put(bytes).await.map_err(Error::zenoh)?;
        let until = scheduled + wall(network.deadline, scale);
        if let Some(stop) = until_deadline(a, links, &mut inbox, k, until).await? {
            a.stop = Some(stop);
            return Ok(());
        }
        let (record, done) = a.step(k, &inbox.others(), inbox.used(k), lag)?;
        links.record(&record).await?;
        if done {
            break;
        }
    }
    Ok(())
}

/// Deadline: a change of a token, as [`Agent::liveliness`] (a restarted
/// agent rejoins); what is known of an agent whose presence changed is
/// forgotten.
fn token(
    a: &mut Agent,
    inbox: &mut Inbox<'_>,
    sample: Result<Sample, zenoh::Error>,
) -> Result<(), Error> {
    if let Some(j) = a.liveliness(sample, true)? {
        inbox.newest[j] = None;
    }
    Ok(())
}

/// Deadline: takes in what comes until the newest estimate of every other
/// agent present is of step `k`, or `until`; the fleet's word, if it comes
/// first.
async fn until_deadline(
    a: &mut Agent,
    links: &Links,
    inbox: &mut Inbox<'_>,
    k: usize,
    until: Instant,
) -> Result<Option<Stop>, Error> {
    loop {
        // What has come in, even when the deadline has passed (a step
        // that starts late still takes what arrived before it): at most a
        // queue's worth, so that a flood cannot hold the step.
        for _ in 0..WORD_QUEUE {
            let Some(sample) = links.alive.try_recv().map_err(Error::zenoh)? else {
                break;
            };
            token(a, inbox, Ok(sample))?;
        }
        for _ in 0..ESTIMATE_QUEUE {
            let Some(sample) = links.estimates.try_recv().map_err(Error::zenoh)? else {
                break;
            };
            inbox.receive(a, &sample);
        }
        let now = Instant::now();
        inbox.settle(k, &a.present, now);
        if inbox.fresh(k, &a.present) || now >= until {
            return Ok(None);
        }
        let wake = inbox.wake(k, until);
        tokio::select! {
            sample = links.estimates.recv_async() => {
                inbox.receive(a, &sample.map_err(Error::zenoh)?);
            }
            sample = links.stops.recv_async() => {
                if let Some(stop) = a.word(sample)? {
                    return Ok(Some(stop));
                }
            }
            sample = links.alive.recv_async() => token(a, inbox, sample)?,
            () = tokio::time::sleep_until(wake.into()) => {}
        }
    }
}

/// Deadline: sleeps until `when`, taking in the changes of the tokens,
/// unless the fleet's word comes first.
async fn sleep_until(
    a: &mut Agent,
    links: &Links,
    inbox: &mut Inbox<'_>,
    when: Instant,
) -> Result<Option<Stop>, Error> {
    loop {
        tokio::select! {
            sample = links.stops.recv_async() => {
                if let Some(stop) = a.word(sample)? {
                    return Ok(Some(stop));
                }
            }
            sample = links.alive.recv_async() => token(a, inbox, sample)?,
            () = tokio::time::sleep_until(when.into()) => return Ok(None),
        }
    }
}

/// The time `at` (ns since the Unix epoch of this machine's clock) as an
/// instant of this process.
fn instant_of(at: u64) -> Result<Instant, Error> {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_err(|e| Error::Other(e.to_string()))?;
    let at = Duration::from_nanos(at);
    let here = Instant::now();
    Ok(if at >= now {
        here + (at - now)
    } else {
        here.checked_sub(now - at).unwrap_or(here)
    })
}

/// The fleet's start `s` as an instant of this process, if it is within
/// [`PATIENCE`] of now (the fleet's is [`REPUBLISH`]es ahead, or as far
/// behind as the wait for the first records).
fn start_of(s: &Start) -> Result<Instant, Reason> {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    if u128::from(s.at).abs_diff(now) > PATIENCE.as_nanos() {
        return Err(Reason::WrongStep);
    }
    instant_of(s.at).map_err(|_| Reason::WrongStep)
}

/// The fleet's start of a `deadline` run, as an instant of this process,
/// or its word to stop; within one [`PATIENCE`]. The subscription to the
/// start ends with it (nothing reads it after).
async fn start(
    a: &mut Agent,
    starts: Subscriber<FifoChannelHandler<Sample>>,
    links: &Links,
) -> Result<Result<Instant, Stop>, Error> {
    let patience = tokio::time::Instant::now() + PATIENCE;
    loop {
        tokio::select! {
            sample = starts.recv_async() => {
                let sample = sample.map_err(Error::zenoh)?;
                let checked = decode_checked::<Start>(&sample.payload().to_bytes(), Kind::Start)
                    .and_then(|s| start_of(&s));
                if let Some(at) = a.kept(Kind::Start, checked) {
                    return Ok(Ok(at));
                }
            }
            sample = links.stops.recv_async() => {
                if let Some(stop) = a.word(sample)? {
                    return Ok(Err(stop));
                }
            }
            sample = links.alive.recv_async() => {
                a.liveliness(sample, true)?;
            }
            () = tokio::time::sleep_until(patience) => {
                return Err(Error::Timeout(format!("no start from the fleet in {PATIENCE:?}")));
            }
        }
    }
}

/// Runs one vehicle: joins the fleet, takes its steps in the scenario's
/// mode, and hands its end over when the fleet asks.
async fn agent() -> Result<(), Error> {
    let args = arguments()?;
    watch_parent(args.id);
    let (s, network) = scenario_with_grid(&args.scenario, args.duration, args.grid)?;
    let v = VehicleRun::new(&s, args.id)?;
    let (n, id, fleet) = (s.agents.len(), args.id, args.fleet.as_str());
    let shape = RunShape::of(&s, outer_steps(&s))?;

    let credentials = Credentials::from_env()?;
    if credentials.user != user_of(id) {
        return Err(Error::Other(format!(
            "{CREDENTIALS_ENV} is for the user {}, not {} (agent {id}'s)",
            credentials.user,
            user_of(id)
        )));
    }
    let session = zenoh::open(agent_config(&args.connect, &credentials)?)
        .await
        .map_err(Error::zenoh)?;
    let links = Links::open(&session, fleet, id).await?;
    let mut a = Agent::new(v, id, shape);
    // The start subscription exists before the token that tells the fleet
    // this agent is ready.
    let starts = match network.mode {
        Mode::Deadline => Some(deadline_setup(&a, &s, (&session, &links), fleet).await?),
        Mode::Lockstep => None,
    };
    let _alive = session
        .liveliness()
        .declare_token(key(fleet, &id.to_string(), "alive"))
        .await
        .map_err(Error::zenoh)?;
    match (starts, args.join) {
        (None, None) => lockstep(&mut a, &links).await?,
        (None, Some(_)) => {
            return Err(Error::Other(
                "--join: a restarted agent rejoins a `deadline` run only".to_owned(),
            ))
        }
        (Some((sub, newest)), None) => match start(&mut a, sub, &links).await? {
            Ok(at) => deadline(&mut a, &links, &network, s.timing.T_out, (at, 0), newest).await?,
            Err(stop) => a.stop = Some(stop),
        },
        (Some((sub, newest)), Some((k, at))) => {
            // Restarted: it has the run's start; the agents there now are
            // those with a token.
            drop(sub);
            a.present = present_now(&session, fleet, id, n).await?;
            let start = instant_of(at)?;
            deadline(&mut a, &links, &network, s.timing.T_out, (start, k), newest).await?;
        }
    }
    a.after_stop();
    until_word(&mut a, &links, network.mode).await?;
    let end = a.end(&links.too_large())?;
    links
        .end_pub
        .put(encode(&end))
        .await
        .map_err(Error::zenoh)?;
    // Its own close is not the fleet's end.
    links.fleet_watch.undeclare().await.map_err(Error::zenoh)?;
    session.close().await.map_err(Error::zenoh)?;
    Ok(())
}

/// Deadline: every agent's estimate of step 0, its start, which the
/// scenario `s` gives (the newest of each until a later one arrives), and
/// the subscription to the fleet's start (on `session`, its refusals for
/// size counted in `links`).
async fn deadline_setup(
    a: &Agent,
    s: &Scenario,
    (session, links): (&Session, &Links),
    fleet: &str,
) -> Result<(Subscriber<FifoChannelHandler<Sample>>, Vec<Newest>), Error> {
    let mut newest = Vec::with_capacity(a.n);
    for j in 0..a.n {
        let (x, r) = if j == a.id {
            (a.v.estimate().clone(), a.v.reference())
        } else {
            let v = VehicleRun::new(s, j)?;
            (v.estimate().clone(), v.reference())
        };
        newest.push((0, x, r));
    }
    let sub = session
        .declare_subscriber(start_key(fleet))
        .with(limited(
            FifoChannel::new(WORD_QUEUE),
            Kind::Start.limit(),
            links.too_large[2].clone(),
        ))
        .await
        .map_err(Error::zenoh)?;
    Ok((sub, newest))
}

/// A restarted agent `id`: per agent of the `n`, whether it holds a token
/// now (this one does).
async fn present_now(
    session: &Session,
    fleet: &str,
    id: usize,
    n: usize,
) -> Result<Vec<bool>, Error> {
    let replies = session
        .liveliness()
        .get(key(fleet, "*", "alive"))
        .await
        .map_err(Error::zenoh)?;
    let mut present = vec![false; n];
    present[id] = true;
    while let Ok(reply) = replies.recv_async().await {
        if let Some(j) = reply
            .result()
            .ok()
            .and_then(|sample| agent_of(sample.key_expr().as_str()))
            .filter(|&j| j < n)
        {
            present[j] = true;
        }
    }
    Ok(present)
}

/// Waits for the fleet's word, still serving the last estimates to the
/// agents that may lack them (`mode` lockstep), for one fixed patience.
/// The estimates that come meanwhile are no longer read: their queue drops
/// its oldest ([`ESTIMATE_QUEUE`]); the tokens' changes are drained.
async fn until_word(a: &mut Agent, links: &Links, mode: Mode) -> Result<(), Error> {
    let started = tokio::time::Instant::now();
    let patience = started + PATIENCE;
    let mut republish = started + REPUBLISH;
    while a.stop.is_none() {
        tokio::select! {
            sample = links.stops.recv_async() => a.stop = a.word(sample)?,
            sample = links.alive.recv_async() => {
                a.liveliness(sample, mode == Mode::Deadline)?;
            }
            () = tokio::time::sleep_until(republish.min(patience)) => {
                let now = tokio::time::Instant::now();
                if now >= patience {
                    return Err(Error::Timeout(format!("agent {}: no word from the fleet in {PATIENCE:?}", a.id)));
                }
                if mode == Mode::Lockstep {
                    links.publish(&a.sent).await?;
                }
                republish = next_republish(republish, now);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The republishing keeps the schedule of its first time: the next is
    /// one `REPUBLISH` on, or the first of its times after a late wake-up.
    #[test]
    fn republishing_keeps_a_fixed_schedule() {
        let t0 = tokio::time::Instant::now();
        let ms = Duration::from_millis;
        assert_eq!(REPUBLISH, ms(20));
        assert_eq!(next_republish(t0, t0), t0 + ms(20));
        assert_eq!(next_republish(t0, t0 + ms(3)), t0 + ms(20));
        assert_eq!(next_republish(t0, t0 + ms(20)), t0 + ms(40));
        assert_eq!(next_republish(t0, t0 + ms(45)), t0 + ms(60));
    }
}
