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

/// Three of four agents killed at once in lockstep, 30 s of the seeded
/// §4.4 run (150 outer steps): the survivor, alone from step 3, finishes
/// the run (its own estimates once filled a queue it no longer read, and
/// its publishing blocked at step 135), the summary names the three lost,
/// and the run is the replay.
#[test]
fn three_of_four_agents_killed_leave_the_survivor_to_finish() {
    let _one = serial();
    let (dir, file) = paper_with("kill-three", "");
    let kills = ["--kill", "0@0.4", "--kill", "1@0.4", "--kill", "3@0.4"];
    let run = FleetRun::of(dir, &file, 30.0, &kills);
    let mut lost: Vec<usize> = run.summary.lost.iter().map(|l| l.agent).collect();
    lost.sort_unstable();
    assert_eq!(lost, [0, 1, 3], "{:?}", run.summary.lost);
    assert!(run.summary.lost.iter().all(|l| l.rejoined.is_none()));
    assert_eq!(run.summary.outer_steps, 150);
    assert_eq!(rows(&run)[2], 150);
    assert!((1..150).all(|k| run.used.steps[k][2].is_some()));
    run.assert_replayed();
}

/// Every agent killed: the fleet stops at once (not after its patience of
/// 60 s), with exit code 2, and the summary's stop names every agent lost.
#[test]
fn a_fleet_whose_agents_are_all_lost_stops_at_once() {
    let _one = serial();
    let (dir, file) = paper_with("kill-all", "");
    let out = dir.path().join("out");
    let kills = [
        "--kill", "0@0.4", "--kill", "1@0.4", "--kill", "2@0.4", "--kill", "3@0.4",
    ];
    let started = std::time::Instant::now();
    let (code, _, summary) = common::fleet_with(&file, 3.0, &out, &kills);
    let took = started.elapsed();
    assert_eq!(code, Some(2));
    assert!(took < std::time::Duration::from_secs(20), "{took:?}");
    let stopped = summary.stopped.expect("stopped");
    assert!(stopped
        .reason
        .starts_with("every agent is lost: agent 0 (from step"));
    for j in 0..4 {
        assert!(
            stopped.reason.contains(&format!("agent {j} (from step")),
            "{stopped:?}"
        );
    }
    dir.close().unwrap();
}

/// The fleet process killed mid-run, with SIGKILL in lockstep and SIGTERM
/// in `deadline` mode: every agent process exits within 5 s (they watch
/// the fleet's liveliness token and their parent process).
#[test]
fn agents_exit_when_their_fleet_is_killed() {
    let _one = serial();
    for (mode, signal) in [("", "KILL"), (DEADLINE, "TERM")] {
        let (dir, file) = paper_with("fleet-killed", mode);
        let out = dir.path().join("out");
        let mut fleet = common::fleet_command(&file, 30.0, &out, &[])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let pid = fleet.id();
        // Its four agents, running for a second.
        let started = std::time::Instant::now();
        let agents = loop {
            let agents = common::children_of(pid);
            if agents.len() == 4 {
                break agents;
            }
            assert!(started.elapsed().as_secs() < 30, "agents {agents:?}");
            std::thread::sleep(std::time::Duration::from_millis(20));
        };
        std::thread::sleep(std::time::Duration::from_secs(1));
        let killed = std::process::Command::new("kill")
            .args([&format!("-{signal}"), &pid.to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        fleet.wait().unwrap();
        let killed_at = std::time::Instant::now();
        while agents.iter().any(|&a| common::running(a)) {
            assert!(
                killed_at.elapsed() < std::time::Duration::from_secs(5),
                "SIG{signal}: agents still running: {:?}",
                agents
                    .iter()
                    .filter(|&&a| common::running(a))
                    .collect::<Vec<_>>()
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        eprintln!(
            "SIG{signal}: the agents exited {:?} after the fleet",
            killed_at.elapsed()
        );
        dir.close().unwrap();
    }
}

/// Fault flags that name no agent or no step of the run, or a restart
/// without its kill, are refused before any process starts, their times
/// written as a person writes them.
#[test]
fn fault_flags_beyond_the_run_are_refused() {
    let (dir, file) = paper_with("bad-faults", "[network]\nmode = \"deadline\"\n");
    for (flags, expected) in [
        (
            &["--kill", "7@1e300"][..],
            "--kill 7@1e300: expected an agent of the 4 (0 to 3) and a time of an outer step up \
             to 2.6 s (the run's last outer step is at 2.8 s)",
        ),
        (
            &["--kill", "1@0.4", "--kill", "1@0.6"][..],
            "--kill 1@0.6: agent 1 is named twice (once each in this version)",
        ),
        (
            &["--restart", "2@0.6000000000000001"][..],
            "--restart 2@0.6: expected a --kill 2@T at least two steps earlier",
        ),
    ] {
        let out = common::fleet_command(&file, 3.0, &dir.path().join("out"), flags)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert_eq!(stderr.trim_end(), format!("error: {expected}"));
    }
    assert!(!dir.path().join("out").exists());
}
