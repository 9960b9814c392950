//! Real processes on the loopback interface: the `fleet` binary starts one
//! `agent` per agent; in lockstep its `trajectory.csv` and `summary.json`
//! are the in-process run's (`ccmpc::experiment::run_with`), to the bit but
//! for the wall-clock columns, and its `fig2.svg` and `fig3.svg` are the
//! `four_uav` example's figures of that run, byte for byte.

mod common;

use common::{
    fleet, in_process, repo, same_figures, same_summary, scratch, serial, without_solve_time,
};

/// The fleet of processes on `file` (of `scenarios/`) for 3 s in lockstep
/// against the run in one process: the same rows and summary (and, with
/// `figures`, the same figures).
fn lockstep_is_in_process(file: &str, name: &str, figures: bool) {
    let _one = serial();
    let scenario = repo().join("scenarios").join(file);
    let dir = scratch(name);
    let out = dir.path().join("out");
    let (code, csv, summary) = fleet(&scenario, 3.0, &out);
    assert_eq!(code, Some(0));
    let (reference_csv, reference) = in_process(&scenario, 3.0);
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    assert_eq!(summary.outer_steps, 15);
    same_summary(summary, reference);
    if figures {
        same_figures(&out, &scenario, 3.0, &dir.path().join("drawn"));
    }
    dir.close().unwrap();
}

/// The seeded §4.4 run, 3 s (15 outer steps of four agent processes): the
/// same rows and summary as in one process.
#[test]
fn a_lockstep_fleet_of_processes_is_the_in_process_run() {
    lockstep_is_in_process("paper.toml", "paper", true);
}

/// `--grid 3`, as `four_uav --grid 3`: nine agents on a jittered 10 m grid
/// of a 30 m square, 1 s over nine agent processes, the same rows and
/// summary as in one process.
#[test]
fn a_grid_fleet_of_processes_is_the_in_process_run() {
    let _one = serial();
    let scenario = repo().join("scenarios/paper.toml");
    let dir = scratch("grid");
    let out = dir.path().join("out");
    let (code, csv, summary) = common::fleet_with(&scenario, 1.0, &out, &["--grid", "3"]);
    assert_eq!(code, Some(0));
    assert_eq!(summary.agents, 9);
    let s = ccmpc::experiment::load_scenario(&scenario).unwrap();
    let seed = s.noise.seed;
    let mut s = s.with_grid(3, seed).unwrap();
    s.timing.duration = 1.0;
    let mut bytes = Vec::new();
    let reference = {
        let mut sink = ccmpc::experiment::CsvSink::new(&mut bytes).unwrap();
        let r = ccmpc::experiment::run_with(&s, &mut sink).unwrap();
        sink.finish().unwrap();
        r
    };
    assert_eq!(
        without_solve_time(&csv),
        without_solve_time(&String::from_utf8(bytes).unwrap())
    );
    same_summary(summary, reference);
    dir.close().unwrap();
}

/// A run that stops (the quadrotor's tilt guard under a gust no tilt can
/// hold): exit code 2, and the part simulated with the in-process run's
/// stop.
#[test]
fn a_lockstep_fleet_that_stops_keeps_what_it_simulated() {
    let _one = serial();
    let dir = scratch("tilting");
    let text = format!(
        "[quadrotor]\nangle_limit = {}\n[controller]\nu_max_deg = 87.0\n\
         [gust]\nstart = 0.0\nend = 2.0\nmu_d = [0.0, 30.0, 0.0, 30.0]\n",
        88f64.to_radians()
    );
    let file = dir.path().join("tilting.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.path().join("out");
    let (code, csv, summary) = fleet(&file, 2.0, &out);
    assert_eq!(code, Some(2));
    let (reference_csv, reference) = in_process(&file, 2.0);
    assert!(reference.stopped.is_some());
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    same_summary(summary, reference);
    same_figures(&out, &file, 2.0, &dir.path().join("drawn"));
    dir.close().unwrap();
}

/// The whole seeded §4.4 run (30 s, 150 outer steps of four agent
/// processes): the same rows and summary as in one process, which the
/// golden snapshots of the crate pin. Long: `cargo test --manifest-path
/// distributed/Cargo.toml -- --ignored`.
#[test]
#[ignore = "the whole 30 s run over processes; the 3 s run is always on"]
fn a_lockstep_fleet_of_processes_reproduces_the_whole_paper_run() {
    let _one = serial();
    let scenario = repo().join("scenarios/paper.toml");
    let dir = scratch("paper30");
    let out = dir.path().join("out");
    let started = std::time::Instant::now();
    let (code, csv, summary) = fleet(&scenario, 30.0, &out);
    let fleet_s = started.elapsed().as_secs_f64();
    assert_eq!(code, Some(0));
    let started = std::time::Instant::now();
    let (reference_csv, reference) = in_process(&scenario, 30.0);
    let in_process_s = started.elapsed().as_secs_f64();
    eprintln!("fleet of processes {fleet_s:.2} s, in one process {in_process_s:.2} s");
    assert_eq!(without_solve_time(&csv), without_solve_time(&reference_csv));
    assert_eq!(summary.outer_steps, 150);
    same_summary(summary, reference);
    same_figures(&out, &scenario, 30.0, &dir.path().join("drawn"));
    dir.close().unwrap();
}

/// Extension beyond the paper: the §4.4 run with the recursive safeguard
/// (`scenarios/paper_recursive.toml`, docs/safety.md), whose agents share
/// their references with their estimates: 3 s in lockstep, the same rows
/// and summary as in one process.
#[test]
fn a_lockstep_fleet_with_the_safeguard_is_the_in_process_run() {
    lockstep_is_in_process("paper_recursive.toml", "recursive", false);
}

/// Extension beyond the paper: the known gust with the tilt inverted exactly
/// (`scenarios/paper_exact_tilt.toml`, docs/offset_free.md): each agent
/// process sends its inner loops the exact tilt of its input; 3 s in
/// lockstep, the same rows and summary as in one process.
#[test]
fn a_lockstep_fleet_with_the_exact_tilt_is_the_in_process_run() {
    lockstep_is_in_process("paper_exact_tilt.toml", "exact_tilt", false);
}
