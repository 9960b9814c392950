//! Real processes on the loopback interface, and strangers among them. The
//! fleet's name (`run<pid>`) and port (the one it listens on) are found as
//! any process of the machine can find them. A Zenoh session without the
//! run's credentials, or with a wrong password, is not admitted. An
//! admitted one (agent 1's credentials, read from its environment as only
//! its own user can) floods agent 1's keys with malformed and inconsistent
//! messages, each refused and counted, and speaks for the other agents and
//! the fleet with well-formed forged messages, which the router drops;
//! in both, the run is the in-process run.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ccmpc_distributed::{
    encode, fleet_key, key, start_key, stop_key, Credentials, End, Estimate, Kind, Reason, Record,
    Rejections, Start, Stop, WireFailure, CREDENTIALS_ENV,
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
/// turn. Sent with agent 1's credentials, only those on agent 1's keys
/// pass the router; every other round, those over the size limits too.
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
    if round % 10 == 1 {
        // Over the limits: an estimate of 80 KB, a record of 1.5 MB.
        m.push((e, estimate(j, 1, (10_000, 0), 1.0)));
        let mut big = vec![0u8; 3 << 19];
        rng.fill_bytes(&mut big);
        m.push((r, big));
    }
    m
}

/// Agent `i`'s credentials, read from the environment of its process, a
/// child of the fleet `fleet_pid` (`/proc/PID/environ`, readable by the
/// processes' own user only); `None` until that process is there.
fn stolen_credentials(fleet_pid: u32, i: usize) -> Option<Credentials> {
    let user = format!("{CREDENTIALS_ENV}={}:", ccmpc_distributed::user_of(i));
    common::children_of(fleet_pid)
        .into_iter()
        .find_map(|child| {
            let environ = std::fs::read(format!("/proc/{child}/environ")).ok()?;
            environ.split(|&b| b == 0).find_map(|entry| {
                let entry = std::str::from_utf8(entry).ok()?;
                entry.starts_with(&user).then(|| {
                    Credentials::from_env_text(&entry[CREDENTIALS_ENV.len() + 1..]).unwrap()
                })
            })
        })
}

/// The fleet `fleet_pid`'s router endpoint and agent `i`'s credentials,
/// once both are there (within 30 s of `started`).
fn endpoint_and_credentials(fleet_pid: u32, i: usize, started: Instant) -> (String, Credentials) {
    loop {
        let port = common::listening_port(fleet_pid);
        if let (Some(port), Some(c)) = (port, stolen_credentials(fleet_pid, i)) {
            return (format!("tcp/127.0.0.1:{port}"), c);
        }
        assert!(started.elapsed().as_secs() < 30, "the fleet does not start");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The flood on the router at `endpoint` of fleet `fleet` until `done`
/// (estimates of the lengths `len`), admitted with `credentials`: the
/// messages sent.
fn flood(
    endpoint: &str,
    credentials: &Credentials,
    fleet: &str,
    len: (usize, usize),
    done: &AtomicBool,
) -> usize {
    let config = ccmpc_distributed::agent_config(endpoint, credentials).unwrap();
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

/// The run in `out` of the 3 s lockstep scenario `file` is the in-process
/// run to the bit (`trajectory.csv` but `solve_us`, `summary.json` but
/// `wall_time_s`).
fn is_the_in_process_run(out: &std::path::Path, file: &std::path::Path) {
    let (csv, summary) = outputs(out);
    let (reference_csv, reference) = in_process(file, 3.0);
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    same_summary(summary, reference);
}

/// The lengths of an estimate's `x̂` and reference in the 3 s run of the
/// scenario `file` (15 outer steps).
fn lengths(file: &std::path::Path) -> (usize, usize) {
    let (s, _) = ccmpc_distributed::scenario(file, Some(3.0)).unwrap();
    let shape = ccmpc_distributed::RunShape::of(&s, 15).unwrap();
    (shape.estimate_len, shape.reference_len)
}

/// A lockstep run of 3 s of the seeded §4.4 scenario under the flood: the
/// in-process run to the bit, and in `network.json` every kind of message
/// flooded counted refused, for each of its reasons.
#[test]
fn a_stranger_flooding_malformed_messages_changes_nothing() {
    let _one = serial();
    let (dir, file) = paper_with("rogue", "");
    let out = dir.path().join("out");
    let len = lengths(&file);
    let started = Instant::now();
    let mut fleet = common::fleet_command(&file, 3.0, &out, &[])
        .spawn()
        .unwrap();
    let pid = fleet.id();
    let (endpoint, credentials) = endpoint_and_credentials(pid, 1, started);
    let done = AtomicBool::new(false);
    let (status, sent) = std::thread::scope(|scope| {
        let rogue =
            scope.spawn(|| flood(&endpoint, &credentials, &format!("run{pid}"), len, &done));
        let status = fleet.wait().unwrap();
        done.store(true, Ordering::Relaxed);
        (status, rogue.join().unwrap())
    });
    eprintln!(
        "{sent} messages flooded; the run took {:?}",
        started.elapsed()
    );
    assert_eq!(status.code(), Some(0));
    is_the_in_process_run(&out, &file);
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
    ];
    for (kind, reasons) in expected {
        for &reason in reasons {
            assert!(
                rejected.count(kind, reason) > 0,
                "no {kind:?} refused for {reason:?}: {rejected:?}"
            );
        }
    }
    // Its stops, undecodable or of a step to come, never reached an agent:
    // agent 1 may not publish on the fleet's key.
    assert_eq!(rejected.of(Kind::Stop), 0, "{rejected:?}");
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
    let agents = loop {
        let agents = common::children_of(pid);
        if agents.len() == 4 {
            break agents;
        }
        assert!(started.elapsed().as_secs() < 30, "the fleet does not start");
        std::thread::sleep(Duration::from_millis(5));
    };
    let (endpoint, credentials) = endpoint_and_credentials(pid, 1, started);
    let config = ccmpc_distributed::agent_config(&endpoint, &credentials).unwrap();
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

/// A client configuration of the router at `endpoint` with `credentials`
/// (user, password), if any, that tries once.
fn stranger_config(endpoint: &str, credentials: Option<(&str, &str)>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    for (path, value) in [
        ("mode", r#""client""#.to_owned()),
        ("connect/endpoints", format!(r#"["{endpoint}"]"#)),
        ("connect/timeout_ms", "0".to_owned()),
        ("scouting/multicast/enabled", "false".to_owned()),
    ] {
        c.insert_json5(path, &value).unwrap();
    }
    if let Some((user, password)) = credentials {
        c.insert_json5("transport/auth/usrpwd/user", &format!("{user:?}"))
            .unwrap();
        c.insert_json5("transport/auth/usrpwd/password", &format!("{password:?}"))
            .unwrap();
    }
    c
}

/// During a lockstep run of 3 s, sessions without the run's credentials
/// (none, agent 1's user with another password, a user the fleet never
/// made, a peer) try the router: none is admitted; and the run is the
/// in-process run. Agent 1's own credentials are admitted (the test reads
/// the right port).
#[test]
fn a_client_without_the_credentials_is_not_admitted() {
    let _one = serial();
    let (dir, file) = paper_with("stranger", "");
    let out = dir.path().join("out");
    let started = Instant::now();
    let mut fleet = common::fleet_command(&file, 3.0, &out, &[])
        .spawn()
        .unwrap();
    let pid = fleet.id();
    let (endpoint, credentials) = endpoint_and_credentials(pid, 1, started);
    let wrong = "0".repeat(64);
    for (who, config) in [
        ("no credentials", stranger_config(&endpoint, None)),
        (
            "agent 1 with a wrong password",
            stranger_config(&endpoint, Some(("agent-1", &wrong))),
        ),
        (
            "a user the fleet never made",
            stranger_config(&endpoint, Some(("agent-9", &credentials.password))),
        ),
        ("a peer without credentials", {
            let mut c = stranger_config(&endpoint, None);
            c.insert_json5("mode", r#""peer""#).unwrap();
            c.insert_json5("connect/timeout_ms", "0").unwrap();
            c.insert_json5("connect/exit_on_failure", "true").unwrap();
            c
        }),
    ] {
        let opened = zenoh::open(config).wait();
        assert!(opened.is_err(), "{who}: admitted");
    }
    let admitted = zenoh::open(stranger_config(
        &endpoint,
        Some((&credentials.user, &credentials.password)),
    ))
    .wait();
    assert!(admitted.is_ok(), "agent 1's credentials: not admitted");
    drop(admitted);
    assert_eq!(fleet.wait().unwrap().code(), Some(0));
    is_the_in_process_run(&out, &file);
    dir.close().unwrap();
}

/// What an admitted agent publishing as agent `j` or as the fleet would
/// send in a round of steps `0..15` of fleet `fleet` (estimates of the
/// lengths `len`): well-formed messages that the checks would take, each
/// one that changes the run were it delivered.
fn forged(fleet: &str, j: usize, len: (usize, usize)) -> Vec<(String, Vec<u8>)> {
    let mut m = Vec::new();
    for k in 0..15 {
        m.push((
            key(fleet, &j.to_string(), "estimate"),
            estimate(j, k, len, 500.0),
        ));
    }
    m.push((key(fleet, &j.to_string(), "record"), failed(j, 14)));
    m.push((key(fleet, &j.to_string(), "end"), end(j, 15, 9.0)));
    m.push((stop_key(fleet), encode(&Stop { after: 2 })));
    m.push((start_key(fleet), encode(&Start { at: 0 })));
    m
}

/// During a lockstep run of 3 s, a session with agent 1's credentials
/// speaks for agents 0, 2 and 3 and for the fleet (estimates at
/// (500, 500) of every step, a failed step, an end at (9, 9), a stop after
/// step 2, a start at 0, liveliness tokens on agent 2's key and the fleet's)
/// while it reads every estimate of the run: the router drops all it says
/// for others, so the run is the in-process run, and no agent or the fleet
/// saw a forged message to refuse (`network.json` counts none but those on
/// agent 1's own key, undecodable bytes sent to show that the session's
/// messages are delivered where it may publish).
#[test]
fn an_admitted_agent_cannot_speak_for_another() {
    let _one = serial();
    let (dir, file) = paper_with("forger", "");
    let out = dir.path().join("out");
    let len = lengths(&file);
    let started = Instant::now();
    let mut fleet = common::fleet_command(&file, 3.0, &out, &[])
        .spawn()
        .unwrap();
    let pid = fleet.id();
    let name = format!("run{pid}");
    let (endpoint, credentials) = endpoint_and_credentials(pid, 1, started);
    let session = zenoh::open(ccmpc_distributed::agent_config(&endpoint, &credentials).unwrap())
        .wait()
        .unwrap();
    let heard = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counter = heard.clone();
    let _reader = session
        .declare_subscriber(key(&name, "*", "estimate"))
        .callback(move |_| {
            counter.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .unwrap();
    let mut tokens = Vec::new();
    for k in [key(&name, "2", "alive"), fleet_key(&name)] {
        // Declared as far as this session knows; never passed on.
        tokens.push(session.liveliness().declare_token(k).wait().unwrap());
    }
    let done = AtomicBool::new(false);
    let (status, sent) = std::thread::scope(|scope| {
        let rogue = scope.spawn(|| {
            let mut sent = 0;
            while !done.load(Ordering::Relaxed) && sent < 100_000 {
                for j in [0, 2, 3] {
                    for (k, bytes) in forged(&name, j, len) {
                        session
                            .put(k, bytes)
                            .congestion_control(zenoh::qos::CongestionControl::Block)
                            .wait()
                            .unwrap();
                        sent += 1;
                    }
                }
                session
                    .put(key(&name, "1", "estimate"), vec![0xff; 7])
                    .wait()
                    .unwrap();
                std::thread::sleep(Duration::from_millis(10));
            }
            sent
        });
        let status = fleet.wait().unwrap();
        done.store(true, Ordering::Relaxed);
        (status, rogue.join().unwrap())
    });
    eprintln!(
        "{sent} forged messages; {} estimates heard",
        heard.load(Ordering::Relaxed)
    );
    assert!(sent > 0);
    assert!(
        heard.load(Ordering::Relaxed) > 0,
        "the session read nothing"
    );
    assert_eq!(status.code(), Some(0));
    is_the_in_process_run(&out, &file);
    let rejected = common::network_report(&out).rejected;
    eprintln!("rejected: {}", serde_json::to_string(&rejected).unwrap());
    assert!(rejected.count(Kind::Estimate, Reason::Undecodable) > 0);
    for kind in [Kind::Record, Kind::End, Kind::Stop] {
        assert_eq!(rejected.of(kind), 0, "{kind:?}: {rejected:?}");
    }
    let estimates_refused = rejected.of(Kind::Estimate);
    assert_eq!(
        estimates_refused,
        rejected.count(Kind::Estimate, Reason::Undecodable),
        "{rejected:?}"
    );
    drop(tokens);
    dir.close().unwrap();
}

/// An agent started without credentials in its environment, or with
/// another agent's, says so and exits with 1 before it connects (the
/// endpoint given has no router).
#[test]
fn an_agent_needs_its_own_credentials() {
    let paper = common::repo().join("scenarios/paper.toml");
    for (env, expected) in [
        (
            None,
            "CCMPC_FLEET_CREDENTIALS is not set: an agent is started by the `fleet` binary, \
             which gives it its credentials there",
        ),
        (
            Some("agent-1:abc"),
            "CCMPC_FLEET_CREDENTIALS is for the user agent-1, not agent-0 (agent 0's)",
        ),
    ] {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_agent"));
        c.arg("--scenario").arg(&paper).args([
            "--id",
            "0",
            "--fleet",
            "nobody",
            "--connect",
            "tcp/127.0.0.1:9",
        ]);
        c.env_remove(CREDENTIALS_ENV);
        if let Some(v) = env {
            c.env(CREDENTIALS_ENV, v);
        }
        let out = c.output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(expected), "{stderr}");
    }
}
