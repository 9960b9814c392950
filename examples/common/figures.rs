//! The figures of a run of a scenario, as the `four_uav` example draws them
//! (`fig2.svg`, `fig3.svg`), from the rows and samples a run streams: shared
//! by that example and by the `fleet` binary of `distributed/` (each
//! includes this file with `#[path]`), so that the two draw the same
//! figures from the same rows. Not part of the library (which has no
//! plotting dependency).

use std::error::Error;
use std::path::Path;

use ccmpc::experiment::{CsvSink, FineSample, RunSink, Scenario, StepRow};
use plotters::prelude::*;

/// Beyond this many agents `fig2.svg` draws paths as polylines and the
/// `four_uav`'s printed summary lists only its first agents (`PRINTED_AGENTS`).
pub const LARGE_FLEET: usize = 32;

/// The time of Fig. 2, s (the partition at the last outer step at or
/// before it).
pub const T_FIG: f64 = 9.8 + 1e-9;

/// Fig. 2's picture, in pixels.
pub const FIG2_PX: u32 = 800;

/// Where the run's rows and samples go: `trajectory.csv`, and what the
/// figures draw.
pub struct Recorder<W: std::io::Write> {
    /// `trajectory.csv`.
    pub csv: CsvSink<W>,
    /// What the figures draw.
    pub figures: Figures,
}

impl<W: std::io::Write> RunSink for Recorder<W> {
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
pub struct Figures {
    large: bool,
    /// Fig. 2's pixel in metres: a large fleet's paths keep a point only
    /// once it is a pixel away from the last one kept.
    pixel: f64,
    markers: Vec<Marker>,
    paths: Vec<Vec<(f64, f64)>>,
    t_last: f64,
    cells: Vec<Vec<[f64; 2]>>,
    /// The agent of Fig. 3 (agent 2 of the paper, index 1).
    pub fig3_agent: usize,
    /// Its 10 ms samples.
    pub fig3: Vec<FineSample>,
}

impl Figures {
    /// Nothing kept yet, for a run of `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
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

    /// One row of the run.
    pub fn row(&mut self, row: &StepRow) {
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
pub fn extent(scenario: &Scenario) -> ((f64, f64), (f64, f64)) {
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

/// Fig. 2: the partition at the last outer step at or before 9.8 s, with
/// the true (blue) and estimated (red) positions and the centres (black)
/// every 0.2 s up to then; the start positions as filled red discs. For a
/// large fleet, each agent's true path up to then as one blue polyline
/// instead of the markers.
pub fn fig2(f: &Figures, scenario: &Scenario, path: &Path) -> Result<(), Box<dyn Error>> {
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
pub fn fig3(f: &Figures, path: &Path) -> Result<(), Box<dyn Error>> {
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
