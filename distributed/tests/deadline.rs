//! Real processes on the loopback interface in `deadline` mode, with
//! delays and drops injected: whatever reached each agent in time, the run
//! is the in-process run of vehicles given the estimates that `network.csv`
//! says each agent used, to the bit; and what the injection dropped was
//! never used.

mod common;

use common::{paper_with, serial, FleetRun};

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
