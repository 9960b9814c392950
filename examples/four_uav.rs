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
    error_chain, load_scenario, quiet_broken_pipe, run_with, CsvSink, ExperimentError, FineSample,
    OutputDir, RunSink, Scenario, StepRow, Summary, EXIT_ERROR, EXIT_STOPPED,
};
use plotters::prelude::*;

/// Beyond this many agents `fig2.svg` draws paths as polylines and the
/// printed summary lists the first [`PRINTED_AGENTS`] agents.
const LARGE_FLEET: usize = 32;

/// The agents listed in the printed summary of a large fleet.
const PRINTED_AGENTS: usize = 8;

/// The time of Fig. 2, s (the partition at the last outer step at or
/// before it).
const T_FIG: f64 = 9.8 + 1e-9;

/// Fig. 2's picture, in pixels.
const FIG2_PX: u32 = 800;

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
            .map_err(|e| format!("--duration {d}: {}", error_chain(&e)))?;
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

/// Where the run's rows and samples go: `trajectory.csv`, and what the
/// figures draw.
struct Recorder {
    csv: CsvSink<std::io::BufWriter<std::fs::File>>,
    figures: Figures,
}

impl RunSink for Recorder {
    fn row(&mut self, row: StepRow) -> std::io::Result<()> {
        self.figures.row(&row);
        self.csv
            .row(row)
            .map_err(|e| std::io::Error::new(e.kind(), format!("trajectory.csv: {e}")))
    }
    fn fine(&mut self, agent: usize, sample: FineSample) -> std::io::Result<()> {
        if agent == self.figures.fig3_agent {
            self.figures.fig3.push(sample);
        }
        Ok(())
    }
}

/// One agent at one outer step, as Fig. 2 draws it: true and estimated
/// positions and the centre.
struct Marker {
    truth: (f64, f64),
    estimate: (f64, f64),
    centre: (f64, f64),
}

/// What the figures need of a run, kept as it goes: up to [`T_FIG`], the
/// markers (a small fleet) or each agent's decimated path (a large one),
/// and the cells of the last outer step; agent 2's 10 ms samples.
struct Figures {
    large: bool,
    /// Fig. 2's pixel in metres: a large fleet's paths keep a point only
    /// once it is a pixel away from the last one kept.
    pixel: f64,
    markers: Vec<Marker>,
    paths: Vec<Vec<(f64, f64)>>,
    t_last: f64,
    cells: Vec<Vec<[f64; 2]>>,
    fig3_agent: usize,
    fig3: Vec<FineSample>,
}

impl Figures {
    fn new(scenario: &Scenario) -> Self {
        let n = scenario.agents.len();
        let ((x0, x1), (y0, y1)) = extent(scenario);
        Self {
            large: n > LARGE_FLEET,
            pixel: (x1 - x0).max(y1 - y0) / f64::from(FIG2_PX),
            markers: Vec::new(),
            paths: vec![Vec::new(); if n > LARGE_FLEET { n } else { 0 }],
            t_last: 0.0,
            cells: Vec::new(),
            fig3_agent: 1.min(n.saturating_sub(1)),
            fig3: Vec::new(),
        }
    }

    fn row(&mut self, row: &StepRow) {
        if row.t > T_FIG {
            return;
        }
        let truth = (row.state[0], row.state[2]);
        if self.large {
            let path = &mut self.paths[row.agent];
            let far = path
                .last()
                .is_none_or(|p| (p.0 - truth.0).hypot(p.1 - truth.1) >= self.pixel);
            if far {
                path.push(truth);
            }
        } else {
            self.markers.push(Marker {
                truth,
                estimate: (row.x_hat[0], row.x_hat[2]),
                centre: (row.centre[0], row.centre[1]),
            });
        }
        if row.t > self.t_last + 1e-9 {
            self.t_last = row.t;
            self.cells.clear();
        }
        if (row.t - self.t_last).abs() < 1e-9 {
            self.cells.push(row.cell.clone());
        }
    }
}

/// The region's bounding box `((x0, x1), (y0, y1))`.
fn extent(scenario: &Scenario) -> ((f64, f64), (f64, f64)) {
    let range = |d: usize| {
        scenario
            .region
            .vertices
            .iter()
            .map(|v| v[d])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x), hi.max(x))
            })
    };
    (range(0), range(1))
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

/// Fig. 2: the partition at the last outer step at or before 9.8 s, with
/// the true (blue) and estimated (red) positions and the centres (black)
/// every 0.2 s up to then; the start positions as filled red discs. For a
/// large fleet, each agent's true path up to then as one blue polyline
/// instead of the markers.
fn fig2(f: &Figures, scenario: &Scenario, path: &Path) -> Result<(), Box<dyn Error>> {
    let ((x0, x1), (y0, y1)) = extent(scenario);
    let root = SVGBackend::new(path, (FIG2_PX, FIG2_PX)).into_drawing_area();
    root.fill(&WHITE)?;
    let caption = if f.large {
        "Fig. 2: paths and the partition at t = 9.8 s"
    } else {
        "Fig. 2: positions every 0.2 s and the partition at t = 9.8 s"
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(x0 - 0.5..x1 + 0.5, y0 - 0.5..y1 + 0.5)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .disable_mesh()
        .draw()?;
    for cell in &f.cells {
        let mut poly: Vec<(f64, f64)> = cell.iter().map(|v| (v[0], v[1])).collect();
        poly.push(poly[0]);
        chart.draw_series(LineSeries::new(poly, BLACK.stroke_width(1)))?;
    }
    if f.large {
        for p in f.paths.iter().filter(|p| p.len() > 1) {
            chart.draw_series(LineSeries::new(p.iter().copied(), BLUE.stroke_width(1)))?;
        }
        root.present()?;
        return Ok(());
    }
    chart
        .draw_series(
            f.markers
                .iter()
                .map(|m| Circle::new(m.truth, 3, BLUE.stroke_width(1))),
        )?
        .label("true position")
        .legend(|(x, y)| Circle::new((x, y), 3, BLUE.stroke_width(1)));
    chart
        .draw_series(
            f.markers
                .iter()
                .map(|m| Circle::new(m.estimate, 2, RED.stroke_width(1))),
        )?
        .label("estimated position")
        .legend(|(x, y)| Circle::new((x, y), 2, RED.stroke_width(1)));
    chart
        .draw_series(
            f.markers
                .iter()
                .map(|m| Cross::new(m.centre, 4, BLACK.stroke_width(1))),
        )?
        .label("Chebyshev centre")
        .legend(|(x, y)| Cross::new((x, y), 4, BLACK.stroke_width(1)));
    chart.draw_series(
        scenario
            .agents
            .iter()
            .map(|a| Circle::new((a.position[0], a.position[1]), 5, RED.filled())),
    )?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperMiddle)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// Fig. 3: agent 2's distance from its true position to its Chebyshev
/// centre (top) and to its estimated position (bottom), every 10 ms.
fn fig3(f: &Figures, path: &Path) -> Result<(), Box<dyn Error>> {
    let (agent, fine) = (f.fig3_agent, &f.fig3);
    let t_end = fine.last().map_or(1.0, |s| s.t);
    let root = SVGBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(350);
    let d_max = fine
        .iter()
        .map(|s| s.distance_to_centre)
        .fold(0.0, f64::max)
        * 1.05;
    let mut c1 = ChartBuilder::on(&top)
        .caption(
            format!(
                "Fig. 3 (top): agent {}, distance to its Chebyshev centre",
                agent + 1
            ),
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0..d_max.max(1e-3))?;
    c1.configure_mesh().x_desc("t (s)").y_desc("m").draw()?;
    c1.draw_series(LineSeries::new(
        fine.iter().map(|s| (s.t, s.distance_to_centre)),
        BLUE,
    ))?;
    let e_max = fine.iter().map(|s| s.estimation_error).fold(6e-3, f64::max) * 1.05;
    let mut c2 = ChartBuilder::on(&bottom)
        .caption(
            "Fig. 3 (bottom): distance between true and estimated position",
            ("sans-serif", 16),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0..e_max)?;
    c2.configure_mesh().x_desc("t (s)").y_desc("m").draw()?;
    c2.draw_series(LineSeries::new(
        fine.iter().map(|s| (s.t, s.estimation_error)),
        RED,
    ))?
    .label("simulated")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], RED));
    c2.draw_series(LineSeries::new(
        vec![(0.0, 6e-3), (t_end, 6e-3)],
        BLACK.stroke_width(2),
    ))?
    .label("paper's bound 6e-3 m")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK));
    c2.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
