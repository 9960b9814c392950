//! Real processes on the loopback interface in `deadline` mode, with
//! delays and drops injected: whatever reached each agent in time, the run
//! is the in-process run of vehicles given the estimates that `network.csv`
//! says each agent used, to the bit; and what the injection dropped was
//! never used.

mod common;

use common::{fleet, read_network, replay, same_summary, scratch, serial, without_solve_time};

/// A scratch folder `name` with the seeded §4.4 scenario and the
/// `[network]` section `network`.
fn deadline_run(name: &str, network: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = scratch(name);
    std::fs::create_dir_all(&dir).unwrap();
    let paper = std::fs::read_to_string(common::repo().join("scenarios/paper.toml")).unwrap();
    let file = dir.join("deadline.toml");
    std::fs::write(&file, format!("{paper}\n[network]\n{network}\n")).unwrap();
    (dir, file)
}

/// 3 s of the seeded §4.4 run in real time, with delays of 40 ± 30 ms
/// against a deadline of 50 ms and 30 % of the messages dropped: estimates
/// arrive, some too late, and the run is the replay of what was used.
#[test]
fn a_deadline_fleet_is_the_replay_of_the_estimates_it_used() {
    let _one = serial();
    let (dir, file) = deadline_run(
        "deadline",
        "mode = \"deadline\"\ndeadline = 0.05\nlatency = 0.04\njitter = 0.03\nloss = 0.3\n\
         seed = 11\ntime_scale = 1.0\n",
    );
    let out = dir.join("out");
    let (code, csv, summary) = fleet(&file, 3.0, &out);
    assert_eq!(code, Some(0));
    let (s, network) = ccmpc_distributed::scenario(&file, Some(3.0)).unwrap();
    let n = s.agents.len();
    let used = read_network(&out, n, s.timing.T_out);
    assert_eq!(used.steps.len(), 15);
    assert_eq!(used.rows, 15 * n * (n - 1));
    // What the injection dropped was never used; something arrived, and
    // something was stale.
    let (mut stale, mut arrived) = (0, 0);
    for k in 0..used.steps.len() {
        for i in 0..n {
            for j in (0..n).filter(|&j| j != i) {
                let u = used.of(k, i, j).expect("every agent there");
                if k > 0 && network.link(i, j, k).is_none() {
                    assert_ne!(u, k, "agent {i} used the dropped estimate {k} of {j}");
                }
                stale += usize::from(u < k);
                arrived += usize::from(u > 0);
            }
        }
    }
    assert!(stale > 0 && arrived > 0, "stale {stale}, arrived {arrived}");
    let (reference_csv, reference) = replay(&s, &used);
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    same_summary(summary, reference);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every message dropped: each agent knows of the others only their start
/// (age `k` at step `k`), and the run is that replay.
#[test]
fn a_deadline_fleet_that_hears_nothing_uses_the_starts() {
    let _one = serial();
    let (dir, file) = deadline_run(
        "deaf",
        "mode = \"deadline\"\ndeadline = 0.02\nloss = 1.0\ntime_scale = 0.1\n",
    );
    let out = dir.join("out");
    let (code, csv, summary) = fleet(&file, 2.0, &out);
    assert_eq!(code, Some(0));
    let (s, _) = ccmpc_distributed::scenario(&file, Some(2.0)).unwrap();
    let n = s.agents.len();
    let used = read_network(&out, n, s.timing.T_out);
    assert_eq!(used.steps.len(), 10);
    for k in 0..used.steps.len() {
        for i in 0..n {
            for j in 0..n {
                assert_eq!(used.of(k, i, j), Some(if i == j { k } else { 0 }));
            }
        }
    }
    let (reference_csv, reference) = replay(&s, &used);
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    same_summary(summary, reference);
    std::fs::remove_dir_all(&dir).unwrap();
}
