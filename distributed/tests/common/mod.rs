//! What the tests of real processes share: the repository, scratch folders,
//! the `fleet` binary's outputs, the in-process reference.

// Each test file uses a part of these.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use ccmpc::experiment::{run_with, CsvSink, ExperimentError, Summary};

/// One fleet at a time: the tests of a file run on threads of one process,
/// and two fleets of four agent processes each would share two cores.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static FLEETS: std::sync::Mutex<()> = std::sync::Mutex::new(());
    FLEETS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ccmpc-fleet-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The in-process run of `scenario` with `duration`: its CSV and summary.
pub fn in_process(scenario: &Path, duration: f64) -> (String, Summary) {
    let mut s = ccmpc::experiment::load_scenario(scenario).unwrap();
    s.timing.duration = duration;
    let mut bytes = Vec::new();
    let summary = {
        let mut csv = CsvSink::new(&mut bytes).unwrap();
        let r = run_with(&s, &mut csv);
        csv.finish().unwrap();
        match r {
            Ok(summary) => summary,
            Err(ExperimentError::Stopped { partial, .. }) => partial.summary,
            Err(e) => panic!("{e}"),
        }
    };
    (String::from_utf8(bytes).unwrap(), summary)
}

/// The CSV without its wall-clock column `solve_us`.
pub fn without_solve_time(csv: &str) -> Vec<String> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "solve_us").unwrap();
    lines
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f[col] = "";
            f.join(",")
        })
        .collect()
}

/// `fleet --scenario FILE --out DIR --duration S`: its exit code, CSV and
/// summary.
pub fn fleet(scenario: &Path, duration: f64, out: &Path) -> (Option<i32>, String, Summary) {
    let status = Command::new(env!("CARGO_BIN_EXE_fleet"))
        .arg("--scenario")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(["--duration", &duration.to_string()])
        .status()
        .unwrap();
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (status.code(), csv, summary)
}

pub fn same_summary(mut a: Summary, mut b: Summary) {
    (a.wall_time_s, b.wall_time_s) = (0.0, 0.0);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}
