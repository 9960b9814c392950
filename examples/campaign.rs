//! Monte Carlo campaigns (an extension beyond the paper): many seeded
//! trials of the closed loop over fleets and a grid of policies, with the
//! exit rates' exact confidence intervals.
//!
//! ```sh
//! cargo run --release --example campaign -- campaigns/paper_seeds.toml --out out/paper_seeds
//! cargo run --release --example campaign -- campaigns/random_fleets.toml --out out/random_fleets --trials 20
//! ```
//!
//! `--trials N` overrides the campaign's trials per cell; `--resume` keeps
//! the rows of an existing `DIR/trials.csv` and runs only the trials it
//! lacks (without it an existing file is refused); `--quiet` hides the
//! progress bar, which is also hidden when stderr is not a terminal. The
//! trials run on all cores (`RAYON_NUM_THREADS` to choose); the results do
//! not depend on their number ([`ccmpc::campaign::trial_rng`]).
//!
//! Writes into `DIR`: `trials.csv` (one row per trial, appended and
//! flushed as each finishes, so an interrupted campaign keeps what it
//! did), `summary.json` and `summary.md` (one entry per cell: fleet ×
//! policy) and `frontier.svg` (per cell, the rate of inner steps with a
//! true position outside its cell, with its 95 % interval, against the
//! mean back-off of the tightened cell rows: the conservatism). Prints
//! `summary.md`. Exits
//! with code 1 and one line on stderr (`error: ` and the message of each
//! cause) if the campaign cannot be read or its files written; a trial
//! that fails is a row of `trials.csv` with its reason, not an error.

use std::error::Error;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use ccmpc::campaign::{
    run_campaign, summarise_trials, Campaign, CampaignReport, Policy, PolicyGrid, RunOptions,
};
use ccmpc::experiment::error_chain;

#[path = "common/cli.rs"]
mod cli;
use cli::EXIT_ERROR;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use plotters::prelude::*;

fn main() -> ExitCode {
    match campaign() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&*e));
            ExitCode::from(EXIT_ERROR)
        }
    }
}

/// `CAMPAIGN.toml`, `--out DIR`, `--trials N`, `--resume`, `--quiet`.
struct Arguments {
    file: PathBuf,
    out: Option<PathBuf>,
    options: RunOptions,
    quiet: bool,
}

const USAGE: &str = "use CAMPAIGN.toml [--out DIR] [--trials N] [--resume] [--quiet]";

fn arguments() -> Result<Arguments, String> {
    let mut file = None;
    let mut a = Arguments {
        file: PathBuf::new(),
        out: None,
        options: RunOptions::default(),
        quiet: false,
    };
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => a.out = Some(args.next().ok_or("--out needs a directory")?.into()),
            "--trials" => {
                let n = args.next().ok_or("--trials needs a number")?;
                let n: usize =
                    n.parse().ok().filter(|&n| n > 0).ok_or_else(|| {
                        format!("--trials {n:?}: expected a number of trials ≥ 1")
                    })?;
                a.options.trials = Some(n);
            }
            "--resume" => a.options.resume = true,
            "--quiet" => a.quiet = true,
            other if other.starts_with("--") => {
                return Err(format!("unknown argument {other:?} ({USAGE})"))
            }
            other => {
                if file.replace(PathBuf::from(other)).is_some() {
                    return Err(format!("{other:?}: one campaign file only ({USAGE})"));
                }
            }
        }
    }
    a.file = file.ok_or_else(|| format!("no campaign file ({USAGE})"))?;
    Ok(a)
}

fn campaign() -> Result<(), Box<dyn Error>> {
    let Arguments {
        file,
        out,
        options,
        quiet,
    } = arguments()?;
    let text = std::fs::read_to_string(&file)
        .map_err(|e| format!("{}: cannot be read: {e}", file.display()))?;
    let campaign = Campaign::from_toml(&text)
        .map_err(|e| format!("{}: {}", file.display(), error_chain(&e)))?;
    let dir = file.parent().unwrap_or(Path::new("."));
    let fleets = campaign
        .fleet_sources(dir)
        .map_err(|e| format!("{}: {}", file.display(), error_chain(&e)))?;
    let out = out.unwrap_or_else(|| Path::new("out").join(&campaign.name));

    let bar = if quiet || !std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(None, ProgressDrawTarget::hidden())
    } else {
        ProgressBar::new(0).with_style(ProgressStyle::with_template(
            "{bar:40} {pos}/{len} trials  {per_sec}  elapsed {elapsed}  ETA {eta}",
        )?)
    };
    let progress = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let run = run_campaign(&campaign, &fleets, &out, options, &progress)?;
    bar.finish_and_clear();

    let trials = options.trials.unwrap_or(campaign.trials);
    let summaries = summarise_trials(&out.join("trials.csv"), &campaign, fleets.len(), trials)?;
    let report = CampaignReport::new(&campaign, &fleets, summaries)?;
    report.write(&out)?;
    frontier(&report, &campaign.grid, &out.join("frontier.svg"))
        .map_err(|e| format!("{}: {e}", out.join("frontier.svg").display()))?;
    println!("{}", report.markdown());
    println!(
        "{} trials ({} run now, {} kept from trials.csv); trials.csv, summary.json, summary.md and frontier.svg in {}",
        run.total,
        run.ran,
        run.kept,
        out.display()
    );
    Ok(())
}

/// `frontier.svg`: per cell, the rate of inner steps with a true position
/// outside its cell (dot) and its 95 % interval (bar), against the mean
/// back-off of the tightened cell rows (the conservatism); one colour per
/// fleet, each dot labelled with the axes of its policy that the grid
/// varies, the labels of a fleet staggered so that dots at the same place
/// stay readable. Cells without both figures (no trial ran) are left out.
fn frontier(report: &CampaignReport, grid: &PolicyGrid, path: &Path) -> Result<(), Box<dyn Error>> {
    let varies = [
        grid.tightening.len() > 1,
        grid.infeasible.len() > 1,
        grid.disturbance.len() > 1,
    ];
    let label = |p: &Policy| {
        let parts: Vec<String> = p
            .names()
            .into_iter()
            .zip(varies)
            .filter_map(|(n, v)| v.then_some(n))
            .collect();
        if parts.is_empty() {
            p.to_string()
        } else {
            parts.join(" / ")
        }
    };
    let points: Vec<(usize, f64, f64, f64, f64, String)> = report
        .cells
        .iter()
        .filter_map(|c| {
            let m = &c.summary;
            let r = m.step_exit_rate?;
            Some((
                m.fleet,
                m.mean_backoff?,
                r.rate,
                r.lower,
                r.upper,
                label(&m.policy),
            ))
        })
        .collect();
    let (mut x0, mut x1) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    if !(x0.is_finite() && x1.is_finite()) {
        (x0, x1) = (0.0, 1.0);
    }
    let pad = 0.1 * (x1 - x0).max(1e-3);
    let y1 = points.iter().map(|p| p.4).fold(1e-6, f64::max) * 1.1;
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: exits against conservatism ({:.0} % intervals)",
                report.campaign,
                100.0 * report.confidence
            ),
            ("sans-serif", 18),
        )
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d((x0 - pad)..(x1 + 4.0 * pad), 0.0..y1)?;
    chart
        .configure_mesh()
        .x_desc("mean back-off of the tightened cell rows (m)")
        .y_desc("share of inner steps outside the cell")
        .y_label_formatter(&|y| format!("{y:.1e}"))
        .draw()?;
    let mut names: Vec<(usize, String)> = Vec::new();
    for c in &report.cells {
        if !names.iter().any(|(f, _)| *f == c.summary.fleet) {
            names.push((c.summary.fleet, c.fleet_name.clone()));
        }
    }
    for (i, (fleet, name)) in names.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let mine: Vec<_> = points.iter().filter(|p| p.0 == *fleet).collect();
        chart.draw_series(
            mine.iter()
                .map(|p| ErrorBar::new_vertical(p.1, p.3, p.2, p.4, colour.stroke_width(1), 8)),
        )?;
        chart
            .draw_series(
                mine.iter()
                    .map(|p| Circle::new((p.1, p.2), 4, colour.filled())),
            )?
            .label(name.as_str())
            .legend(move |(x, y)| Circle::new((x, y), 4, colour.filled()));
        chart.draw_series(mine.iter().enumerate().map(|(j, p)| {
            let dy = 12 * (j % 4) as i32 - 18;
            EmptyElement::at((p.1, p.2))
                + Text::new(
                    p.5.clone(),
                    (6, dy),
                    ("sans-serif", 11).into_font().color(&colour),
                )
        }))?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
