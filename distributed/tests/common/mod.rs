//! What the tests of real processes share: the repository, scratch folders,
//! the `fleet` binary's outputs, the in-process reference.

// Each test file uses a part of these.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use tempfile::TempDir;

use ccmpc::experiment::{
    run_with, CsvSink, ExperimentError, RunCollector, Scenario, Summary, VehicleFlight, VehicleRun,
};
use ccmpc::nalgebra::DVector;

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

/// A new empty scratch folder `ccmpc-fleet-<name>-<random>` in the
/// temporary folder, removed when the value is dropped: at the end of the
/// test, or as a failing test unwinds.
pub fn scratch(name: &str) -> TempDir {
    tempfile::Builder::new()
        .prefix(&format!("ccmpc-fleet-{name}-"))
        .tempdir()
        .unwrap()
}

/// A scratch folder `name` with `scenario.toml`: the seeded §4.4 scenario
/// (`scenarios/paper.toml`) followed by `more` (a `[network]` section).
pub fn paper_with(name: &str, more: &str) -> (TempDir, PathBuf) {
    scenario_with("paper.toml", name, more)
}

/// As [`paper_with`], from `scenarios/<scenario>`.
pub fn scenario_with(scenario: &str, name: &str, more: &str) -> (TempDir, PathBuf) {
    let dir = scratch(name);
    let paper = std::fs::read_to_string(repo().join("scenarios").join(scenario)).unwrap();
    let file = dir.path().join("scenario.toml");
    std::fs::write(&file, format!("{paper}\n{more}\n")).unwrap();
    (dir, file)
}

/// A `fleet` run of a scenario file and what the tests read of it.
pub struct FleetRun {
    /// Its scratch folder, the fleet's output in `out/` (removed with the
    /// run).
    pub dir: TempDir,
    /// The scenario, as the binaries read it.
    pub scenario: Scenario,
    /// `trajectory.csv`.
    pub csv: String,
    /// `summary.json`.
    pub summary: Summary,
    /// `network.csv`.
    pub used: Used,
}

impl FleetRun {
    /// `fleet` on `file` (in `dir`) for `duration` s with `more` arguments;
    /// it must exit with 0.
    pub fn of(dir: TempDir, file: &Path, duration: f64, more: &[&str]) -> Self {
        let out = dir.path().join("out");
        let (code, csv, summary) = fleet_with(file, duration, &out, more);
        assert_eq!(code, Some(0));
        let (scenario, _) = ccmpc_distributed::scenario(file, Some(duration)).unwrap();
        let used = read_network(&out, scenario.agents.len(), scenario.timing.T_out);
        Self {
            dir,
            scenario,
            csv,
            summary,
            used,
        }
    }

    /// The step from which agent `summary.lost[0]` was lost.
    pub fn lost_from(&self) -> usize {
        let lost = &self.summary.lost[0];
        (lost.t / self.scenario.timing.T_out).round() as usize
    }

    /// The run is the in-process [`replay`] of what `network.csv` says each
    /// agent used, to the bit; then its folder is removed (as it is, pass
    /// or fail, when the run is dropped).
    pub fn assert_replayed(self) {
        let (reference_csv, reference) = replay(&self.scenario, &self.used);
        assert_eq!(
            without_solve_time(&self.csv),
            without_solve_time(&reference_csv)
        );
        same_summary(self.summary, reference);
        self.dir.close().unwrap();
    }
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

// The figures of the four_uav example, from the same file as the fleet's.
#[path = "../../../examples/common/figures.rs"]
mod figures;

/// The figures of the in-process run of `scenario` with `duration`, as the
/// `four_uav` example draws them (into `dir`): `fig2.svg` and `fig3.svg`.
pub fn in_process_figures(scenario: &Path, duration: f64, dir: &Path) -> (String, String) {
    let mut s = ccmpc::experiment::load_scenario(scenario).unwrap();
    s.timing.duration = duration;
    let mut bytes = Vec::new();
    let mut recorder = figures::Recorder {
        csv: CsvSink::new(&mut bytes).unwrap(),
        figures: figures::Figures::new(&s),
    };
    match run_with(&s, &mut recorder) {
        Ok(_) | Err(ExperimentError::Stopped { .. }) => {}
        Err(e) => panic!("{e}"),
    }
    std::fs::create_dir_all(dir).unwrap();
    let (fig2, fig3) = (dir.join("fig2.svg"), dir.join("fig3.svg"));
    figures::fig2(&recorder.figures, &s, &fig2).unwrap();
    figures::fig3(&recorder.figures, &fig3).unwrap();
    (
        std::fs::read_to_string(fig2).unwrap(),
        std::fs::read_to_string(fig3).unwrap(),
    )
}

/// `out`'s `fig2.svg` and `fig3.svg` are those of the in-process run of
/// `scenario` with `duration` (drawn into `scratch`).
pub fn same_figures(out: &Path, scenario: &Path, duration: f64, scratch: &Path) {
    let (fig2, fig3) = in_process_figures(scenario, duration, scratch);
    assert_eq!(std::fs::read_to_string(out.join("fig2.svg")).unwrap(), fig2);
    assert_eq!(std::fs::read_to_string(out.join("fig3.svg")).unwrap(), fig3);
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
    fleet_with(scenario, duration, out, &[])
}

/// [`fleet`] with more arguments.
pub fn fleet_with(
    scenario: &Path,
    duration: f64,
    out: &Path,
    more: &[&str],
) -> (Option<i32>, String, Summary) {
    let status = fleet_command(scenario, duration, out, more)
        .status()
        .unwrap();
    let (csv, summary) = outputs(out);
    (status.code(), csv, summary)
}

/// The command of [`fleet_with`], to start it.
pub fn fleet_command(scenario: &Path, duration: f64, out: &Path, more: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fleet"));
    c.arg("--scenario")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(["--duration", &duration.to_string()])
        .args(more);
    c
}

/// `out`'s `trajectory.csv` and `summary.json`.
pub fn outputs(out: &Path) -> (String, Summary) {
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let summary: Summary =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    (csv, summary)
}

/// `out`'s `network.json`.
pub fn network_report(out: &Path) -> ccmpc_distributed::NetworkReport {
    serde_json::from_str(&std::fs::read_to_string(out.join("network.json")).unwrap()).unwrap()
}

/// The port on which the process `pid` listens on the loopback interface
/// (TCP), found as any process of the machine can find it: the sockets of
/// `/proc/PID/fd` among the listening ones of `/proc/net/tcp`. `None`
/// until it listens.
pub fn listening_port(pid: u32) -> Option<u16> {
    let inodes: std::collections::HashSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .ok()?
        .filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
        .filter_map(|l| {
            let l = l.to_str()?;
            Some(l.strip_prefix("socket:[")?.strip_suffix(']')?.to_owned())
        })
        .collect();
    let tcp = std::fs::read_to_string("/proc/net/tcp").ok()?;
    tcp.lines().skip(1).find_map(|line| {
        let f: Vec<&str> = line.split_whitespace().collect();
        let (local, state, inode) = (f.get(1)?, f.get(3)?, f.get(9)?);
        let (address, port) = local.split_once(':')?;
        (*state == "0A" && address == "0100007F" && inodes.contains(*inode))
            .then(|| u16::from_str_radix(port, 16).ok())
            .flatten()
    })
}

/// The processes whose parent is `pid` (from `/proc/*/stat`).
pub fn children_of(pid: u32) -> Vec<u32> {
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    dir.filter_map(|e| {
        let child: u32 = e.ok()?.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(format!("/proc/{child}/stat")).ok()?;
        // `pid (name) state ppid …`: the name may hold spaces.
        let after = &stat[stat.rfind(')')? + 1..];
        let ppid: u32 = after.split_whitespace().nth(1)?.parse().ok()?;
        (ppid == pid).then_some(child)
    })
    .collect()
}

/// Whether the process `pid` still runs (it exists and is not a zombie).
pub fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

pub fn same_summary(mut a: Summary, mut b: Summary) {
    (a.wall_time_s, b.wall_time_s) = (0.0, 0.0);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}

/// `network.csv`: for each outer step and agent, the step of the estimate
/// it used of each agent.
pub struct Used {
    /// `[k][i]`: `None` if agent `i` has no rows at step `k` (lost), else
    /// per agent `j` the step of `j`'s estimate that `i` used (`None`: `j`
    /// not in its partition; `k` for `j = i`).
    pub steps: Vec<Vec<Option<Vec<Option<usize>>>>>,
    /// The rows read.
    pub rows: usize,
}

impl Used {
    /// The step of `j`'s estimate that `i` used at step `k` (`None` if
    /// either was not there).
    pub fn of(&self, k: usize, i: usize, j: usize) -> Option<usize> {
        self.steps[k][i].as_ref().and_then(|u| u[j])
    }
}

/// Reads `out/network.csv` of a run of `n` agents, checking each row (its
/// age is `k − estimate_step`, `estimate_step ≤ k`, its lag `≥ 0`, each
/// (step, agent, other agent) once, each agent with a row of every other
/// agent).
pub fn read_network(out: &Path, n: usize, t_out: f64) -> Used {
    let text = std::fs::read_to_string(out.join("network.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t,agent,lag_s,neighbour,estimate_step,age_steps")
    );
    let mut steps: Vec<Vec<Option<Vec<Option<usize>>>>> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    let mut rows = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let t: f64 = f[0].parse().unwrap();
        let k = (t / t_out).round() as usize;
        let (i, j): (usize, usize) = (f[1].parse().unwrap(), f[3].parse().unwrap());
        let lag: f64 = f[2].parse().unwrap();
        assert!(lag >= 0.0 && i != j && seen.insert((k, i, j)), "{line}");
        let used = match (f[4], f[5]) {
            ("", "") => None,
            (u, age) => {
                let (u, age): (usize, usize) = (u.parse().unwrap(), age.parse().unwrap());
                assert!(u <= k && age == k - u, "{line}");
                Some(u)
            }
        };
        while steps.len() <= k {
            steps.push(vec![None; n]);
        }
        let row = steps[k][i].get_or_insert_with(|| {
            let mut row = vec![None; n];
            row[i] = Some(k);
            row
        });
        row[j] = used;
        rows += 1;
    }
    for (k, step) in steps.iter().enumerate() {
        for i in (0..n).filter(|&i| step[i].is_some()) {
            assert!(
                (0..n).all(|j| j == i || seen.contains(&(k, i, j))),
                "step {k}, agent {i}"
            );
        }
    }
    Used { steps, rows }
}

/// What a vehicle shares at a step: its estimate and its reference.
type Shared = (DVector<f64>, Vec<[f64; 2]>);

/// The run of `s` in one process in which agent `i` at step `k` is given
/// agent `j`'s estimate and reference of step `used.of(k, i, j)` (none if
/// `None`; a vehicle without the safeguard ignores the reference), an
/// agent without rows from some step on is lost from then
/// ([`RunCollector::lose`]), and one with rows again is a new vehicle from
/// its start from then ([`RunCollector::rejoin`]): its CSV and summary.
pub fn replay(s: &Scenario, used: &Used) -> (String, Summary) {
    let n = s.agents.len();
    let mut vehicles: Vec<VehicleRun> = (0..n).map(|i| VehicleRun::new(s, i).unwrap()).collect();
    let mut history: Vec<Vec<Shared>> = vec![Vec::new(); n];
    let mut present = vec![true; n];
    let mut bytes = Vec::new();
    let summary = {
        let mut csv = CsvSink::new(&mut bytes).unwrap();
        let mut collector = RunCollector::new(s, &mut csv).unwrap();
        for (k, step) in used.steps.iter().enumerate() {
            let time = k as f64 * s.timing.T_out;
            for (j, v) in vehicles.iter().enumerate() {
                history[j].push((v.estimate().clone(), v.reference()));
            }
            for i in 0..n {
                if present[i] && step[i].is_none() {
                    present[i] = false;
                    collector.lose(i, time).unwrap();
                }
                if !present[i] && step[i].is_some() {
                    // Back: a new vehicle from its start.
                    present[i] = true;
                    collector.rejoin(i, time).unwrap();
                    vehicles[i] = VehicleRun::new(s, i).unwrap();
                    history[i][k] = (vehicles[i].estimate().clone(), vehicles[i].reference());
                }
            }
            let mut steps = Vec::with_capacity(n);
            for (i, v) in vehicles.iter_mut().enumerate().filter(|(i, _)| present[*i]) {
                let heard: Vec<(usize, &Shared)> = (0..n)
                    .filter(|&j| j != i)
                    .filter_map(|j| used.of(k, i, j).map(|u| (j, &history[j][u])))
                    .collect();
                let others: Vec<(usize, &DVector<f64>)> =
                    heard.iter().map(|(j, (x, _))| (*j, x)).collect();
                let references: Vec<(usize, &[[f64; 2]])> =
                    heard.iter().map(|(j, (_, r))| (*j, r.as_slice())).collect();
                steps.push(v.control_with_references(k, &others, &references).unwrap());
            }
            collector.round(time, steps).unwrap();
            let flights: Vec<VehicleFlight> = vehicles
                .iter_mut()
                .enumerate()
                .filter(|(i, _)| present[*i])
                .map(|(_, v)| v.fly().unwrap())
                .collect();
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
