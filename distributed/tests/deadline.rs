//! Real processes on the loopback interface in `deadline` mode, with
//! delays and drops injected: whatever reached each agent in time, the run
//! is the in-process run of vehicles given the estimates that `network.csv`
//! says each agent used, to the bit; and what the injection dropped was
//! never used.

mod common;

use std::path::Path;

use ccmpc::experiment::{CsvSink, RunCollector, VehicleFlight, VehicleRun};
use ccmpc::nalgebra::DVector;
use common::{fleet, same_summary, scratch, serial, without_solve_time};

/// `network.csv`: for each outer step, agent and other agent, the step of
/// the estimate used; and every row's age and lag.
struct Used {
    /// `[k][i][j]`: the step of agent `j`'s estimate that agent `i` used at
    /// step `k` (`k` for `j = i`).
    steps: Vec<Vec<Vec<usize>>>,
    rows: usize,
}

fn read_network(out: &Path, n: usize, t_out: f64) -> Used {
    let text = std::fs::read_to_string(out.join("network.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t,agent,lag_s,neighbour,estimate_step,age_steps")
    );
    let mut steps: Vec<Vec<Vec<usize>>> = Vec::new();
    let mut rows = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[0].parse().unwrap();
        let k = (t / t_out).round() as usize;
        let (i, j): (usize, usize) = (f[1].parse().unwrap(), f[3].parse().unwrap());
        let lag: f64 = f[2].parse().unwrap();
        let (used, age): (usize, usize) = (f[4].parse().unwrap(), f[5].parse().unwrap());
        assert!(lag >= 0.0, "{line}");
        assert!(used <= k && age == k - used, "{line}");
        while steps.len() <= k {
            // Unknown until read, but each agent's own estimate.
            let k = steps.len();
            let mut step = vec![vec![usize::MAX; n]; n];
            for (i, row) in step.iter_mut().enumerate() {
                row[i] = k;
            }
            steps.push(step);
        }
        assert_eq!(steps[k][i][j], usize::MAX, "a second row for {line}");
        steps[k][i][j] = used;
        rows += 1;
    }
    Used { steps, rows }
}

/// The run of `s` in one process in which agent `i` at step `k` is given
/// agent `j`'s estimate of step `used.steps[k][i][j]`: its CSV and summary.
fn replay(s: &ccmpc::experiment::Scenario, used: &Used) -> (String, ccmpc::experiment::Summary) {
    let n = s.agents.len();
    let mut vehicles: Vec<VehicleRun> = (0..n).map(|i| VehicleRun::new(s, i).unwrap()).collect();
    let mut history: Vec<Vec<DVector<f64>>> = vec![Vec::new(); n];
    let mut bytes = Vec::new();
    let summary = {
        let mut csv = CsvSink::new(&mut bytes).unwrap();
        let mut collector = RunCollector::new(s, &mut csv).unwrap();
        for (k, used) in used.steps.iter().enumerate() {
            let time = k as f64 * s.timing.T_out;
            for (j, v) in vehicles.iter().enumerate() {
                history[j].push(v.estimate().clone());
            }
            let mut steps = Vec::with_capacity(n);
            for (i, v) in vehicles.iter_mut().enumerate() {
                let others: Vec<(usize, &DVector<f64>)> = (0..n)
                    .filter(|&j| j != i)
                    .map(|j| (j, &history[j][used[i][j]]))
                    .collect();
                steps.push(v.control(k, &others).unwrap());
            }
            collector.round(time, steps).unwrap();
            let flights: Vec<VehicleFlight> =
                vehicles.iter_mut().map(|v| v.fly().unwrap()).collect();
            collector.flights(time, flights).unwrap();
        }
        let alpha = vehicles[0].alpha();
        let ends = vehicles.iter().map(VehicleRun::end).collect();
        let summary = collector.finish(alpha, ends, None).unwrap();
        csv.finish().unwrap();
        summary
    };
    (String::from_utf8(bytes).unwrap(), summary)
}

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
    for (k, used) in used.steps.iter().enumerate() {
        for (i, row) in used.iter().enumerate() {
            for (j, &u) in row.iter().enumerate().filter(|&(j, _)| j != i) {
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
    for (k, used) in used.steps.iter().enumerate() {
        for (i, row) in used.iter().enumerate() {
            for (j, &u) in row.iter().enumerate() {
                assert_eq!(u, if i == j { k } else { 0 });
            }
        }
    }
    let (reference_csv, reference) = replay(&s, &used);
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    same_summary(summary, reference);
    std::fs::remove_dir_all(&dir).unwrap();
}
