//! The paper's experiment (§4.4): four quadrotors in a 20 m square, the
//! CCMPC at 0.2 s, inner loops and observer at 1 ms, a gust from 12 s to
//! 20 s.
//!
//! ```sh
//! cargo run --release --example four_uav                      # scenarios/paper.toml → out/four_uav/
//! cargo run --release --example four_uav -- --scenario scenarios/hexagon7.toml --out out/hexagon7
//! cargo run --release --example four_uav -- --scenario scenarios/large_fleet.toml --grid 100 --out out/grid10000
//! ```
//!
//! `--duration S` overrides `timing.duration`; `--grid K` replaces the
//! scenario's region and agents by `K × K` agents
//! on a jittered 10 m grid ([`ccmpc::experiment::Scenario::with_grid`],
//! the scenario's seed), for the large-fleet measurements of
//! `docs/performance.md#large-fleets`.
//!
//! Writes `trajectory.csv`, `summary.json`, `fig2.svg` (the partition at
//! 9.8 s with the positions every 0.2 s, as Fig. 2 of the paper) and
//! `fig3.svg` (agent 2's distance to its centre and estimation error, as
//! Fig. 3), and prints a summary. The run is streamed
//! ([`ccmpc::experiment::run_with`]): `trajectory.csv` is written as it
//! goes, and only what the figures need is kept. Beyond
//! [`LARGE_FLEET`] agents (an extension for large fleets), `fig2.svg` draws
//! each agent's true path as one polyline, decimated to the picture's
//! pixels, and the partition, and the printed summary lists the first
//! agents only. The files are staged beside the output
//! folder and replace it together at the end. A run that stops mid-way
//! (e.g. the quadrotor's tilt guard) writes the same files for the part
//! simulated, `summary.json`'s `stopped` saying why, and exits with code 2;
//! any other error writes nothing and exits with code 1.

use std::error::Error;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ccmpc::experiment::{
    error_chain, load_scenario, run_with, ExperimentError, OutputDir, Summary,
};
use ccmpc::linalg::Num;

#[path = "common/cli.rs"]
mod cli;
use cli::{quiet_broken_pipe, EXIT_ERROR, EXIT_STOPPED};

#[path = "common/figures.rs"]
mod figures;
use figures::{fig2, fig3, Figures, Recorder, LARGE_FLEET};

/// The agents listed in the printed summary of a large fleet.
const PRINTED_AGENTS: usize = 8;

/// Exit code 0: a complete run, its outputs written; [`EXIT_STOPPED`]: a
/// run that stopped mid-way, its partial outputs written; [`EXIT_ERROR`]:
/// nothing written. Errors print as one line on stderr, `error: ` and the
/// message of each cause, the scenario file first.
fn main() -> ExitCode {
    match four_uav() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_chain(&*e));
            ExitCode::from(EXIT_ERROR)
        }
    }
}

/// `--scenario FILE`, `--out DIR`, `--grid K`, `--duration S`.
struct Arguments {
    scenario: PathBuf,
    out: PathBuf,
    grid: Option<usize>,
    duration: Option<f64>,
}

fn arguments() -> Result<Arguments, String> {
    let mut a = Arguments {
        scenario: PathBuf::from("scenarios/paper.toml"),
        out: PathBuf::from("out/four_uav"),
        grid: None,
        duration: None,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--scenario" => a.scenario = args.next().ok_or("--scenario needs a file")?.into(),
            "--out" => a.out = args.next().ok_or("--out needs a directory")?.into(),
            "--grid" => {
                let k = args.next().ok_or("--grid needs a number of agents per side")?;
                let k = k
                    .parse()
                    .map_err(|_| format!("--grid {k:?}: expected a number of agents per side"))?;
                a.grid = Some(k);
            }
            "--duration" => {
                let d = args.next().ok_or("--duration needs a time in seconds")?;
                let d = d
                    .parse()
                    .map_err(|_| format!("--duration {d:?}: expected a time in seconds"))?;
                a.duration = Some(d);
            }
            other => {
                return Err(format!(
                    "unknown argument {other:?} (use --scenario FILE, --out DIR, --grid K, --duration S)"
                ))
            }
        }
    }
    Ok(a)
}

fn four_uav() -> Result<ExitCode, Box<dyn Error>> {
    let Arguments {
        scenario: scenario_path,
        out,
        grid,
        duration,
    } = arguments()?;
    let mut scenario = load_scenario(&scenario_path)?;
    if let Some(d) = duration {
        scenario.timing.duration = d;
        scenario
            .validate()
            .map_err(|e| format!("--duration {}: {}", Num(d), error_chain(&e)))?;
    }
    if let Some(k) = grid {
        let seed = scenario.noise.seed;
        scenario = scenario
            .with_grid(k, seed)
            .map_err(|e| format!("--grid {k}: {}", error_chain(&e)))?;
    }
    // Refuses an --out that cannot be created before simulating.
    let staged = OutputDir::prepare(&out)?;
    let mut recorder = Recorder {
        csv: staged.trajectory()?,
        figures: Figures::new(&scenario),
    };
    let (summary, stop) = match run_with(&scenario, &mut recorder) {
        Ok(summary) => (summary, None),
        Err(e) => {
            let message = format!("{}: {}", scenario_path.display(), error_chain(&e));
            match e {
                ExperimentError::Stopped { partial, .. } => (partial.summary, Some(message)),
                _ => return Err(message.into()),
            }
        }
    };
    let Recorder { csv, figures } = recorder;
    staged.finish_trajectory(csv)?;
    staged.write_summary(&summary)?;
    fig2(&figures, &scenario, &staged.file("fig2.svg"))
        .map_err(|e| format!("fig2.svg: {}", error_chain(&*e)))?;
    fig3(&figures, &staged.file("fig3.svg"))
        .map_err(|e| format!("fig3.svg: {}", error_chain(&*e)))?;
    let out = staged.commit()?;
    quiet_broken_pipe(print_summary(&summary, &out))?;
    Ok(match stop {
        None => ExitCode::SUCCESS,
        Some(message) => {
            eprintln!("error: {message}; what it computed is in {}", out.display());
            ExitCode::from(EXIT_STOPPED)
        }
    })
}

fn print_summary(s: &Summary, out: &Path) -> std::io::Result<()> {
    let mut w = std::io::stdout().lock();
    writeln!(
        w,
        "scenario {} — {} agents, {} outer steps, seed {}",
        s.scenario, s.agents, s.outer_steps, s.seed
    )?;
    writeln!(
        w,
        "  wall time {:.3} s, alpha = {:.6}",
        s.wall_time_s, s.alpha
    )?;
    writeln!(
        w,
        "  QP outcomes: {:?} (infeasible: {})",
        s.status_counts, s.infeasible_steps
    )?;
    writeln!(
        w,
        "  min distance between agents {:.3} m at t = {:.3} s; inner steps with a true position outside its cell: {}",
        s.min_inter_agent_distance, s.min_inter_agent_distance_t, s.inner_steps_outside_cell
    )?;
    writeln!(
        w,
        "  estimation error: theory (1 ms observer, Stein) RMS {:.4} m; paper's claim {:.3} m",
        s.fast_observer_theoretical_rms_error,
        ccmpc::paper::ESTIMATION_ERROR_CLAIM
    )?;
    let listed = if s.agents > LARGE_FLEET {
        PRINTED_AGENTS
    } else {
        s.agents
    };
    for a in s.per_agent.iter().take(listed) {
        writeln!(
            w,
            "  agent {}: final ({:.3}, {:.3}), centre ({:.3}, {:.3}), dist {:.3} m; est. error max {:.4} rms {:.4}; \
             within 0.1 m at {:?} s; gust offset {:?} m; infeasible {}",
            a.agent + 1,
            a.final_position[0],
            a.final_position[1],
            a.final_centre[0],
            a.final_centre[1],
            a.final_distance,
            a.max_estimation_error,
            a.rms_estimation_error,
            a.first_within_0_1,
            a.gust_offset_norm.map(|v| (v * 1000.0).round() / 1000.0),
            a.status_counts.get("infeasible").copied().unwrap_or(0),
        )?;
    }
    if listed < s.per_agent.len() {
        writeln!(
            w,
            "  … and {} more agents (summary.json has every one)",
            s.per_agent.len() - listed
        )?;
    }
    if let Some(stop) = &s.stopped {
        writeln!(w, "  STOPPED at t = {} s: {}", stop.t, stop.reason)?;
    }
    writeln!(w, "  written to {}", out.display())?;
    w.flush()
}
