//! Real processes on the loopback interface in `deadline` mode, with
//! delays and drops injected: whatever reached each agent in time, the run
//! is the in-process run of vehicles given the estimates that `network.csv`
//! says each agent used, to the bit; and what the injection dropped was
//! never used.

mod common;

use common::{paper_with, scenario_with, serial, FleetRun};

/// 3 s of the seeded §4.4 run in real time, with delays of 40 ± 30 ms
/// against a deadline of 50 ms and 30 % of the messages dropped: estimates
/// arrive, some too late, and the run is the replay of what was used.
#[test]
fn a_deadline_fleet_is_the_replay_of_the_estimates_it_used() {
    let _one = serial();
    let (dir, file) = paper_with(
        "deadline",
        "[network]\nmode = \"deadline\"\ndeadline = 0.05\nlatency = 0.04\njitter = 0.03\n\
         loss = 0.3\nseed = 11\ntime_scale = 1.0\n",
    );
    let run = FleetRun::of(dir, &file, 3.0, &[]);
    let (_, network) = ccmpc_distributed::scenario(&file, Some(3.0)).unwrap();
    let (n, used) = (run.scenario.agents.len(), &run.used);
    assert_eq!(used.steps.len(), 15);
    assert_eq!(used.rows, 15 * n * (n - 1));
    // What the injection dropped was never used; something arrived, and
    // something was stale (the draws drop some current estimates).
    let (mut stale, mut arrived) = (0, 0);
    for k in 0..used.steps.len() {
        for i in 0..n {
            for j in (0..n).filter(|&j| j != i) {
                let u = used.of(k, i, j).expect("every agent there");
                // Any estimate used but a start went through its link.
                if u > 0 {
                    assert!(
                        network.link(i, j, u).is_some(),
                        "agent {i} used the dropped estimate {u} of {j} at step {k}"
                    );
                }
                stale += usize::from(u < k);
                arrived += usize::from(u > 0);
            }
        }
    }
    assert!(stale > 0 && arrived > 0, "stale {stale}, arrived {arrived}");
    run.assert_replayed();
}

/// Every message dropped: each agent knows of the others only their start
/// (age `k` at step `k`), and the run is that replay.
#[test]
fn a_deadline_fleet_that_hears_nothing_uses_the_starts() {
    let _one = serial();
    let (dir, file) = paper_with(
        "deaf",
        "[network]\nmode = \"deadline\"\ndeadline = 0.02\nloss = 1.0\ntime_scale = 0.1\n",
    );
    let run = FleetRun::of(dir, &file, 2.0, &[]);
    let n = run.scenario.agents.len();
    assert_eq!(run.used.steps.len(), 10);
    for k in 0..10 {
        for i in 0..n {
            for j in 0..n {
                assert_eq!(run.used.of(k, i, j), Some(if i == j { k } else { 0 }));
            }
        }
    }
    run.assert_replayed();
}

/// Extension beyond the paper: the §4.4 run with the recursive safeguard
/// (`scenarios/paper_recursive.toml`, docs/safety.md) in deadline mode with
/// delays and drops: stale and missing references are (A4) of
/// docs/safety.md failing, yet every step applies the optimum of a problem
/// that has one (solved in full or relaxed, no fallback), and the run is the
/// replay of the estimates and references each agent used.
#[test]
fn a_deadline_fleet_with_the_safeguard_is_the_replay_and_never_falls_back() {
    let _one = serial();
    let (dir, file) = scenario_with(
        "paper_recursive.toml",
        "recursive-deadline",
        "[network]\nmode = \"deadline\"\ndeadline = 0.05\nlatency = 0.04\njitter = 0.03\n\
         loss = 0.3\nseed = 11\ntime_scale = 1.0\n",
    );
    let run = FleetRun::of(dir, &file, 3.0, &[]);
    let (n, used) = (run.scenario.agents.len(), &run.used);
    let stale = (0..used.steps.len())
        .flat_map(|k| (0..n).flat_map(move |i| (0..n).map(move |j| (k, i, j))))
        .filter(|&(k, i, j)| i != j && used.of(k, i, j).is_some_and(|u| u < k))
        .count();
    assert!(stale > 0, "no stale estimate: the test would not test (A4)");
    assert!(
        run.summary
            .status_counts
            .keys()
            .all(|k| k == "solved" || k == "relaxed"),
        "{:?}",
        run.summary.status_counts
    );
    let fallbacks: usize = run
        .summary
        .per_agent
        .iter()
        .map(|a| a.shifted_plan_steps + a.clipped_unconstrained_steps + a.softened_steps)
        .sum();
    assert_eq!(fallbacks, 0);
    run.assert_replayed();
}
