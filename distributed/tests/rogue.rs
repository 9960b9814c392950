//! Real processes on the loopback interface, and a stranger among them: a
//! Zenoh session of this test joins the fleet's router (found as any
//! process of the machine can find it: the fleet's name is `run<pid>`, its
//! port the one it listens on) and floods the agents' keys with malformed
//! and inconsistent messages while a short lockstep run goes on. Every one
//! is refused and counted, and the run is the in-process run.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ccmpc_distributed::{
    encode, key, stop_key, End, Estimate, Kind, Reason, Record, Rejections, Stop, WireFailure,
};
use rand::{Rng, RngCore, SeedableRng};
use zenoh::Wait;

use common::{in_process, outputs, paper_with, same_summary, serial, without_solve_time};

/// At most this many rounds of the flood (one every 10 ms at most: each
/// waits on the receivers, then 10 ms).
const ROUNDS: usize = 600;

/// An estimate of agent `agent` of step `k`: `len.0` numbers of `x̂`, every
/// one `value`, and `len.1` points of reference.
fn estimate(agent: usize, k: usize, len: (usize, usize), value: f64) -> Vec<u8> {
    encode(&Estimate {
        agent,
        k,
        x_hat: vec![value; len.0],
        sigma_eps_trace: 0.1,
        reference: vec![[value, 1.0]; len.1],
    })
}

/// A failed step `k` of agent `agent`.
fn failed(agent: usize, k: usize) -> Vec<u8> {
    encode(&Record::Failed {
        k,
        agent,
        failure: WireFailure {
            t: 0.2,
            agent: None,
            message: "forged".to_owned(),
        },
    })
}

/// An end of agent `agent` of step `after`.
fn end(agent: usize, after: usize, x: f64) -> Vec<u8> {
    encode(&End {
        agent,
        after,
        position: [x, 1.0],
        metrics: ccmpc::experiment::AgentMetrics::default(),
        alpha: 3.0,
        rejected: Rejections::default(),
    })
}

/// `bytes` with one more byte.
fn trailing(mut bytes: Vec<u8>) -> Vec<u8> {
    bytes.push(0);
    bytes
}

/// `bytes` cut in half.
fn truncated(bytes: &[u8]) -> Vec<u8> {
    bytes[..bytes.len() / 2].to_vec()
}

/// Round `round` of the flood on fleet `fleet` (15 steps, estimates of the
/// lengths `len`): `(key, payload)`, of the agent keys 0 to 3 and 9 in
/// turn.
fn messages(
    fleet: &str,
    round: usize,
    len: (usize, usize),
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Vec<(String, Vec<u8>)> {
    let j = [0, 1, 2, 3, 9][round % 5];
    let other = (j + 1) % 4;
    let mut random = |max: usize| {
        let mut b = vec![0u8; rng.random_range(1..max)];
        rng.fill_bytes(&mut b);
        b
    };
    let (e, r, n) = (
        key(fleet, &j.to_string(), "estimate"),
        key(fleet, &j.to_string(), "record"),
        key(fleet, &j.to_string(), "end"),
    );
    // A length of 2^61 numbers, and a few bytes after it.
    let mut huge = estimate(j, 1, (0, 0), 0.0)[..16].to_vec();
    huge.extend_from_slice(&(1u64 << 61).to_le_bytes());
    huge.extend_from_slice(&[0; 24]);
    let mut m = vec![
        (e.clone(), random(200)),
        (e.clone(), truncated(&estimate(j, 1, len, 1.0))),
        // Would move agent j's estimate of step 1, were it taken.
        (e.clone(), trailing(estimate(j, 1, len, 7.0))),
        (e.clone(), huge),
        (e.clone(), estimate(other, 1, len, 7.0)),
        (e.clone(), estimate(j, 1 << 63, len, 7.0)),
        (e.clone(), estimate(j, 1, (len.0 - 1, len.1), 7.0)),
        (e.clone(), estimate(j, 1, len, f64::NAN)),
        (r.clone(), random(200)),
        (r.clone(), truncated(&failed(j, 1))),
        // Would stop the run, were it taken.
        (r.clone(), trailing(failed(j, 14))),
        (r.clone(), failed(other, 14)),
        (r.clone(), failed(j, 1 << 40)),
        (n.clone(), random(200)),
        (n.clone(), truncated(&end(j, 15, 1.0))),
        (n.clone(), trailing(end(j, 15, 1.0))),
        (n.clone(), end(other, 15, 1.0)),
        (n.clone(), end(j, 1 << 40, 1.0)),
        (n.clone(), end(j, 15, f64::NAN)),
        (stop_key(fleet), random(8)),
        (stop_key(fleet), encode(&Stop { after: 1 << 40 })),
    ];
    if round % 7 == 3 {
        // Over the limits: an estimate of 80 KB, a record of 1.5 MB.
        m.push((e, estimate(j, 1, (10_000, 0), 1.0)));
        let mut big = vec![0u8; 3 << 19];
        rng.fill_bytes(&mut big);
        m.push((r, big));
    }
    m
}

/// The flood on the router at `endpoint` of fleet `fleet` until `done`
/// (estimates of the lengths `len`): the messages sent.
fn flood(endpoint: &str, fleet: &str, len: (usize, usize), done: &AtomicBool) -> usize {
    let config = ccmpc_distributed::agent_config(endpoint).unwrap();
    let session = zenoh::open(config).wait().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let mut sent = 0;
    for round in 0..ROUNDS {
        if done.load(Ordering::Relaxed) {
            break;
        }
        // Blocking: every message flooded is delivered (the stranger waits
        // on the receivers instead).
        for (k, bytes) in messages(fleet, round, len, &mut rng) {
            session
                .put(k, bytes)
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .wait()
                .unwrap();
            sent += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    session.close().wait().unwrap();
    sent
}

/// A lockstep run of 3 s of the seeded §4.4 scenario under the flood: the
/// in-process run to the bit, and in `network.json` every kind of message
/// flooded counted refused, for each of its reasons.
#[test]
fn a_stranger_flooding_malformed_messages_changes_nothing() {
    let _one = serial();
    let (dir, file) = paper_with("rogue", "");
    let out = dir.path().join("out");
    let (s, _) = ccmpc_distributed::scenario(&file, Some(3.0)).unwrap();
    let shape = ccmpc_distributed::RunShape::of(&s, 15).unwrap();
    let len = (shape.estimate_len, shape.reference_len);
    let started = Instant::now();
    let mut fleet = common::fleet_command(&file, 3.0, &out, &[])
        .spawn()
        .unwrap();
    let pid = fleet.id();
    let port = loop {
        if let Some(port) = common::listening_port(pid) {
            break port;
        }
        assert!(
            started.elapsed().as_secs() < 30,
            "the fleet does not listen"
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    let done = AtomicBool::new(false);
    let (status, sent) = std::thread::scope(|scope| {
        let rogue = scope.spawn(|| {
            flood(
                &format!("tcp/127.0.0.1:{port}"),
                &format!("run{pid}"),
                len,
                &done,
            )
        });
        let status = fleet.wait().unwrap();
        done.store(true, Ordering::Relaxed);
        (status, rogue.join().unwrap())
    });
    eprintln!(
        "{sent} messages flooded; the run took {:?}",
        started.elapsed()
    );
    assert_eq!(status.code(), Some(0));
    let (csv, summary) = outputs(&out);
    let (reference_csv, reference) = in_process(&file, 3.0);
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    same_summary(summary, reference);
    let rejected = common::network_report(&out).rejected;
    eprintln!("rejected: {}", serde_json::to_string(&rejected).unwrap());
    use Reason::*;
    let expected = [
        (
            Kind::Estimate,
            &[
                TooLarge,
                Undecodable,
                TrailingBytes,
                WrongAgent,
                WrongStep,
                WrongSize,
                NotFinite,
            ][..],
        ),
        (
            Kind::Record,
            &[TooLarge, Undecodable, TrailingBytes, WrongAgent, WrongStep],
        ),
        (
            Kind::End,
            &[Undecodable, TrailingBytes, WrongAgent, WrongStep],
        ),
        (Kind::Stop, &[Undecodable, WrongStep]),
    ];
    for (kind, reasons) in expected {
        for &reason in reasons {
            assert!(
                rejected.count(kind, reason) > 0,
                "no {kind:?} refused for {reason:?}: {rejected:?}"
            );
        }
    }
    dir.close().unwrap();
}

/// The resident memory of the process `pid`, MiB (`VmRSS`).
fn resident_mib(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}

/// During a run of 8 s in real time, of step 2⁶³: 30 estimates of 200 000
/// numbers (1.6 MB: over the size limit, counted and dropped as they come
/// in), 30 of 8 000 (under it, refused by the checks), and three estimates
/// of 10⁶ numbers and three records of 8 MB (dropped by Zenoh; such
/// estimates were once kept by every agent for good): no process of the
/// fleet grows by more than 64 MiB, and the run ends well.
#[test]
fn huge_messages_leave_no_memory_behind() {
    let _one = serial();
    // In real time (`deadline` mode, nothing injected): the run lasts
    // its 8 s whatever the machine.
    let (dir, file) = paper_with("huge", "[network]\nmode = \"deadline\"\n");
    let out = dir.path().join("out");
    let started = Instant::now();
    let mut fleet = common::fleet_command(&file, 8.0, &out, &[])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pid = fleet.id();
    let (port, agents) = loop {
        let agents = common::children_of(pid);
        if let Some(port) = common::listening_port(pid).filter(|_| agents.len() == 4) {
            break (port, agents);
        }
        assert!(started.elapsed().as_secs() < 30, "the fleet does not start");
        std::thread::sleep(Duration::from_millis(5));
    };
    let config = ccmpc_distributed::agent_config(&format!("tcp/127.0.0.1:{port}")).unwrap();
    let session = zenoh::open(config).wait().unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let mut processes = agents.clone();
    processes.push(pid);
    let before: Vec<f64> = processes.iter().map(|&p| resident_mib(p)).collect();
    let fleet_name = format!("run{pid}");
    let (e, r) = (
        key(&fleet_name, "1", "estimate"),
        key(&fleet_name, "1", "record"),
    );
    // Over the size limit of an estimate, under what Zenoh reassembles.
    let large = estimate(1, 1 << 63, (200_000, 0), 1.0);
    let huge = estimate(1, 1 << 63, (1_000_000, 0), 1.0);
    let under = estimate(1, 1 << 63, (8_000, 0), 1.0);
    assert!(under.len() <= Kind::Estimate.limit());
    let put = |k: &str, bytes: &[u8]| {
        session
            .put(k, bytes.to_vec())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .unwrap();
    };
    let sending = Instant::now();
    for i in 0..30 {
        put(&e, &large);
        put(&e, &under);
        if i % 10 == 0 {
            put(&e, &huge);
            put(&r, &huge);
        }
    }
    eprintln!("sent in {:?}", sending.elapsed());
    std::thread::sleep(Duration::from_millis(300));
    let after: Vec<f64> = processes.iter().map(|&p| resident_mib(p)).collect();
    eprintln!("resident MiB before {before:.1?}, after {after:.1?} (agents, then the fleet)");
    session.close().wait().unwrap();
    assert_eq!(fleet.wait().unwrap().code(), Some(0));
    for (b, a) in before.iter().zip(&after) {
        assert!(a - b < 64.0, "before {before:?}, after {after:?}");
    }
    let rejected = common::network_report(&out).rejected;
    eprintln!("rejected: {}", serde_json::to_string(&rejected).unwrap());
    // Those of 8 000 numbers, by the three other agents and agent 1 (on
    // its own key: not its own).
    assert_eq!(rejected.count(Kind::Estimate, Reason::WrongStep), 3 * 30);
    assert_eq!(rejected.count(Kind::Estimate, Reason::WrongAgent), 30);
    assert_eq!(rejected.count(Kind::Estimate, Reason::TooLarge), 4 * 30);
    dir.close().unwrap();
}
