//! Real processes on the loopback interface: an agent process killed
//! mid-run (`fleet --kill AGENT@SECONDS`). Its liveliness token goes with
//! its Zenoh session; the other agents drop it from their partitions, the
//! fleet records it lost, and the run goes on.

mod common;

use common::{paper_with, serial, FleetRun};

/// `deadline` mode, no delay or loss injected.
const DEADLINE: &str = "[network]\nmode = \"deadline\"\ndeadline = 0.05\n";

/// The rows of each agent in the summary.
fn rows(run: &FleetRun) -> Vec<usize> {
    run.summary
        .per_agent
        .iter()
        .map(|a| a.status_counts.values().sum())
        .collect()
}

/// The seeded §4.4 run for 3 s in `deadline` mode in real time (no delay
/// or loss injected), agent 2 killed once the round at 1 s is recorded:
/// the three others finish the run, none uses agent 2 from two steps after
/// its last record on, no true position leaves its cell, the summary names
/// agent 2 and the step from which it was lost, and the run is the
/// in-process replay of those partitions.
#[test]
fn a_killed_agent_is_lost_and_the_others_go_on_without_it() {
    let _one = serial();
    let (dir, file) = paper_with("kill", DEADLINE);
    let run = FleetRun::of(dir, &file, 3.0, &["--kill", "2@1.0"]);
    let (n, t_out, used) = (
        run.scenario.agents.len(),
        run.scenario.timing.T_out,
        &run.used,
    );
    assert_eq!(used.steps.len(), 15);
    // Lost from the step after its last record: at least step 6 (killed
    // after the round of step 5), at most a step later (it may have run
    // ahead of the fleet).
    assert_eq!(run.summary.lost.len(), 1, "{:?}", run.summary.lost);
    let (lost, from) = (&run.summary.lost[0], run.lost_from());
    assert_eq!((lost.agent, lost.rejoined), (2, None));
    assert!((6..=7).contains(&from), "lost from step {from}");
    assert_eq!(lost.t, from as f64 * t_out);
    for k in 0..15 {
        assert_eq!(used.steps[k][2].is_some(), k < from, "step {k}");
        for i in (0..n).filter(|&i| i != 2) {
            assert!(used.steps[k][i].is_some());
            if k >= from + 2 {
                assert_eq!(
                    used.of(k, i, 2),
                    None,
                    "agent {i} still uses agent 2 at step {k}"
                );
            }
        }
    }
    assert_eq!(rows(&run), [15, 15, from, 15]);
    assert_eq!(run.summary.outer_steps, 15);
    assert_eq!(run.summary.inner_steps_outside_cell, 0);
    run.assert_replayed();
}

/// The same kill in lockstep: the others stop waiting for agent 2 once its
/// token is gone, so they drop it at the step after its last record, or
/// the one after (an estimate it published just before it died); the run
/// is the replay of what they used.
#[test]
fn a_killed_agent_in_lockstep_is_lost_and_the_others_go_on_without_it() {
    let _one = serial();
    let (dir, file) = paper_with("kill-lockstep", "");
    let run = FleetRun::of(dir, &file, 3.0, &["--kill", "2@1.0"]);
    let n = run.scenario.agents.len();
    assert_eq!(run.summary.lost.len(), 1, "{:?}", run.summary.lost);
    let from = run.lost_from();
    assert!((6..=7).contains(&from), "lost from step {from}");
    for k in 0..15 {
        for i in (0..n).filter(|&i| i != 2) {
            for j in (0..n).filter(|&j| j != i) {
                let expected = (j != 2 || k <= from).then_some(k);
                let u = run.used.of(k, i, j);
                assert!(
                    u == expected || (j == 2 && k == from && u.is_none()),
                    "step {k}, agent {i} of {j}: {u:?}"
                );
            }
        }
    }
    assert_eq!(run.summary.inner_steps_outside_cell, 0);
    run.assert_replayed();
}

/// Agent 2 killed once the round at 1 s is recorded and started again to
/// join at 2 s (`--restart 2@2.0`), 4 s of the seeded §4.4 run in
/// `deadline` mode in real time: a new vehicle from its start, back in the
/// summary's record and in every other agent's partition from two steps
/// after it joins, and the run is the replay (the vehicle made anew at that
/// step).
#[test]
fn a_restarted_agent_rejoins_as_a_new_vehicle() {
    let _one = serial();
    let (dir, file) = paper_with("restart", DEADLINE);
    let run = FleetRun::of(dir, &file, 4.0, &["--kill", "2@1.0", "--restart", "2@2.0"]);
    let n = run.scenario.agents.len();
    assert_eq!(run.summary.lost.len(), 1, "{:?}", run.summary.lost);
    let (lost, from) = (&run.summary.lost[0], run.lost_from());
    assert!((6..=7).contains(&from), "lost from step {from}");
    assert_eq!((lost.agent, lost.rejoined), (2, Some(2.0)));
    for k in 0..20 {
        assert_eq!(
            run.used.steps[k][2].is_some(),
            !(from..10).contains(&k),
            "step {k}"
        );
        for i in (0..n).filter(|&i| i != 2) {
            let u = run.used.of(k, i, 2);
            if (from + 2..10).contains(&k) {
                assert_eq!(u, None, "agent {i} uses agent 2 at step {k}");
            }
            if k >= 10 {
                // Only estimates of its new life, once back.
                assert!(u.is_none_or(|u| u >= 10), "agent {i} at step {k}: {u:?}");
            }
            if k >= 12 {
                assert!(u.is_some_and(|u| u >= 10), "agent {i} at step {k}: {u:?}");
            }
        }
    }
    assert_eq!(rows(&run), [20, 20, from + 10, 20]);
    assert_eq!(run.summary.inner_steps_outside_cell, 0);
    run.assert_replayed();
}

/// The case, long: the whole seeded §4.4 run (30 s, real time, in
/// `deadline` mode), agent 2 killed at 10 s. The three others finish, none
/// uses agent 2 from two steps after its last record on, no true position
/// leaves its cell, and the run is the replay. `cargo test --manifest-path
/// distributed/Cargo.toml --test faults -- --ignored`.
#[test]
#[ignore = "30 s in real time; the 3 s kill is always on"]
fn killing_one_of_four_agents_at_10_s_of_the_paper_run() {
    let _one = serial();
    let (dir, file) = paper_with("kill30", DEADLINE);
    let run = FleetRun::of(dir, &file, 30.0, &["--kill", "2@10.0"]);
    let n = run.scenario.agents.len();
    let from = run.lost_from();
    assert!((51..=52).contains(&from), "lost from step {from}");
    for k in from + 2..150 {
        for i in (0..n).filter(|&i| i != 2) {
            assert_eq!(
                run.used.of(k, i, 2),
                None,
                "agent {i} uses agent 2 at step {k}"
            );
        }
    }
    assert_eq!(run.summary.outer_steps, 150);
    assert_eq!(run.summary.inner_steps_outside_cell, 0);
    run.assert_replayed();
}
