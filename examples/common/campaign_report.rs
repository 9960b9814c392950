//! The summary (`summary.json`, `summary.md`) and the figure
//! (`frontier.svg`) of a campaign's `trials.csv`, as the `campaign` example
//! writes them after a run or a merge; included by the tests that compare
//! a merged campaign with a single run.

use std::error::Error;
use std::path::Path;

use ccmpc::campaign::{
    summarise_trials, Campaign, CampaignReport, FleetSource, Policy, PolicyGrid,
};
use plotters::prelude::*;

/// `summary.json`, `summary.md` and `frontier.svg` of `out/trials.csv`.
pub fn report(
    campaign: &Campaign,
    fleets: &[FleetSource],
    out: &Path,
    trials: usize,
) -> Result<CampaignReport, Box<dyn Error>> {
    let summaries = summarise_trials(&out.join("trials.csv"), campaign, fleets.len(), trials)?;
    let report = CampaignReport::new(campaign, fleets, summaries)?;
    report.write(out)?;
    frontier(&report, &campaign.grid, &out.join("frontier.svg"))
        .map_err(|e| format!("{}: {e}", out.join("frontier.svg").display()))?;
    Ok(report)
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
