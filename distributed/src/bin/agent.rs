//! One vehicle of a distributed run (see the crate's documentation):
//!
//! ```sh
//! agent --scenario FILE --id I --fleet NAME --connect tcp/127.0.0.1:PORT [--duration S]
//! ```
//!
//! Started by `fleet`, one per agent. Exits with 0 once the `fleet` process
//! has its end, 1 on an error (said on stderr).

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use ccmpc::experiment::{AgentMetrics, VehicleRun};
use ccmpc::nalgebra::DVector;
use ccmpc_distributed::{
    agent_config, decode, encode, key, scenario, stop_key, End, Error, Estimate, Record, Stop,
    WireFailure, REPUBLISH,
};
use zenoh::qos::CongestionControl;

/// How long an agent waits for anything before it gives up.
const PATIENCE: Duration = Duration::from_secs(60);

struct Arguments {
    scenario: PathBuf,
    id: usize,
    fleet: String,
    connect: String,
    duration: Option<f64>,
}

fn arguments() -> Result<Arguments, Error> {
    let mut args = std::env::args().skip(1);
    let (mut scenario, mut id, mut fleet, mut connect, mut duration) =
        (None, None, None, None, None);
    while let Some(flag) = args.next() {
        let mut value = || {
            args.next()
                .ok_or_else(|| Error::Other(format!("{flag} needs a value")))
        };
        match flag.as_str() {
            "--scenario" => scenario = Some(PathBuf::from(value()?)),
            "--id" => {
                let v = value()?;
                id = Some(
                    v.parse()
                        .map_err(|_| Error::Other(format!("--id {v}: expected an agent index")))?,
                );
            }
            "--fleet" => fleet = Some(value()?),
            "--connect" => connect = Some(value()?),
            "--duration" => {
                let v = value()?;
                duration = Some(
                    v.parse()
                        .map_err(|_| Error::Other(format!("--duration {v}: expected seconds")))?,
                );
            }
            other => {
                return Err(Error::Other(format!(
                    "unknown argument {other:?} (use --scenario FILE --id I --fleet NAME \
                     --connect ENDPOINT [--duration S])"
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
    })
}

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

async fn agent() -> Result<(), Error> {
    let args = arguments()?;
    let s = scenario(&args.scenario, args.duration)?;
    let mut v = VehicleRun::new(&s, args.id)?;
    let (n, id, fleet) = (s.agents.len(), args.id, args.fleet.as_str());
    let outer_steps = (s.timing.duration / s.timing.T_out).round() as usize;

    let session = zenoh::open(agent_config(&args.connect)?)
        .await
        .map_err(Error::zenoh)?;
    let estimates = session
        .declare_subscriber(key(fleet, "*", "estimate"))
        .await
        .map_err(Error::zenoh)?;
    let stops = session
        .declare_subscriber(stop_key(fleet))
        .await
        .map_err(Error::zenoh)?;
    let own = id.to_string();
    let estimate_pub = session
        .declare_publisher(key(fleet, &own, "estimate"))
        .await
        .map_err(Error::zenoh)?;
    let record_pub = session
        .declare_publisher(key(fleet, &own, "record"))
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(Error::zenoh)?;
    let end_pub = session
        .declare_publisher(key(fleet, &own, "end"))
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(Error::zenoh)?;
    let _alive = session
        .liveliness()
        .declare_token(key(fleet, &own, "alive"))
        .await
        .map_err(Error::zenoh)?;

    // The others' estimates by (agent, step); this agent's last two; its
    // state at the start of its last steps (for the End the fleet asks).
    let mut known: HashMap<(usize, usize), Vec<f64>> = HashMap::new();
    let mut sent: VecDeque<Vec<u8>> = VecDeque::new();
    let mut states: VecDeque<(usize, [f64; 2], AgentMetrics)> = VecDeque::new();
    let mut stop: Option<Stop> = None;
    let republish = |sent: &VecDeque<Vec<u8>>| {
        let sent = sent.clone();
        let publisher = &estimate_pub;
        async move {
            for bytes in sent {
                publisher.put(bytes).await.map_err(Error::zenoh)?;
            }
            Ok::<(), Error>(())
        }
    };
    'run: for k in 0..outer_steps {
        states.push_back((k, v.position(), v.metrics().clone()));
        if states.len() > 3 {
            states.pop_front();
        }
        let mine = Estimate {
            agent: id,
            k,
            x_hat: v.estimate().as_slice().to_vec(),
            sigma_eps_trace: v.agent().moments().Sigma_eps().trace(),
        };
        sent.push_back(encode(&mine));
        if sent.len() > 2 {
            sent.pop_front();
        }
        republish(&sent).await?;
        // Lockstep: every other agent's estimate of step k.
        let mut waited = Duration::ZERO;
        while (0..n).any(|j| j != id && !known.contains_key(&(j, k))) {
            tokio::select! {
                sample = estimates.recv_async() => {
                    let sample = sample.map_err(Error::zenoh)?;
                    let e: Estimate = decode(&sample.payload().to_bytes(), "estimate")?;
                    if e.agent != id && e.agent < n && e.k + 1 >= k {
                        known.insert((e.agent, e.k), e.x_hat);
                    }
                }
                sample = stops.recv_async() => {
                    let sample = sample.map_err(Error::zenoh)?;
                    stop = Some(decode(&sample.payload().to_bytes(), "stop")?);
                    break 'run;
                }
                () = tokio::time::sleep(REPUBLISH) => {
                    waited += REPUBLISH;
                    if waited > PATIENCE {
                        return Err(Error::Timeout(format!(
                            "agent {id}: no estimate of step {k} from some agent in {PATIENCE:?}"
                        )));
                    }
                    republish(&sent).await?;
                }
            }
        }
        let others: Vec<(usize, DVector<f64>)> = (0..n)
            .filter(|&j| j != id)
            .map(|j| (j, DVector::from_vec(known[&(j, k)].clone())))
            .collect();
        known.retain(|&(_, kk), _| kk >= k);
        let neighbours: Vec<(usize, &DVector<f64>)> = others.iter().map(|(j, e)| (*j, e)).collect();
        let record = match v.control(k, &neighbours) {
            Err(f) => Record::Failed {
                k,
                agent: id,
                failure: WireFailure::of(&f),
            },
            Ok(step) => {
                let flight = v.fly().map_err(|f| Error::Other(f.error.to_string()))?;
                Record::Step {
                    k,
                    row: Box::new(step.row),
                    partition_has_ties: step.partition_has_ties,
                    path: flight.path,
                    fine: flight.fine,
                    failure: flight.failure.as_deref().map(WireFailure::of),
                }
            }
        };
        let done = !matches!(record, Record::Step { failure: None, .. });
        record_pub
            .put(encode(&record))
            .await
            .map_err(Error::zenoh)?;
        if done {
            break;
        }
        if k + 1 == outer_steps {
            states.push_back((outer_steps, v.position(), v.metrics().clone()));
        }
    }
    if matches!(states.back(), Some(&(k, ..)) if k < outer_steps) {
        // Stopped during a step: the state after it, should the fleet ask.
        let after = states.back().map_or(0, |s| s.0) + 1;
        states.push_back((after, v.position(), v.metrics().clone()));
    }
    // Wait for the fleet's word, still serving the last estimates to the
    // agents that may lack them.
    let mut waited = Duration::ZERO;
    while stop.is_none() {
        tokio::select! {
            sample = stops.recv_async() => {
                let sample = sample.map_err(Error::zenoh)?;
                stop = Some(decode(&sample.payload().to_bytes(), "stop")?);
            }
            () = tokio::time::sleep(REPUBLISH) => {
                waited += REPUBLISH;
                if waited > PATIENCE {
                    return Err(Error::Timeout(format!("agent {id}: no word from the fleet in {PATIENCE:?}")));
                }
                republish(&sent).await?;
            }
        }
    }
    let after = stop.map_or(outer_steps, |s| s.after);
    let Some((_, position, metrics)) = states.iter().find(|s| s.0 == after).cloned() else {
        return Err(Error::Other(format!(
            "agent {id}: the fleet asks for the state at the start of step {after}, which it does not have (it has {:?})",
            states.iter().map(|s| s.0).collect::<Vec<_>>()
        )));
    };
    let end = End {
        agent: id,
        after,
        position,
        metrics,
        alpha: v.alpha(),
    };
    end_pub.put(encode(&end)).await.map_err(Error::zenoh)?;
    session.close().await.map_err(Error::zenoh)?;
    Ok(())
}
