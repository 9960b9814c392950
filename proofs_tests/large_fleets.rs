//! Large fleets (an extension beyond the paper's four agents): the grid
//! fleet, the streamed run and its sinks, the shipped settings.

use std::io;

use ccmpc::experiment::{
    error_chain, run, run_with, write_csv, CsvSink, ExperimentError, FineSample, QpBackendChoice,
    RunSink, Scenario, StepRow, GRID_JITTER, GRID_SPACING,
};
use ccmpc::CentreRoute;

/// `with_grid` as its docs say, by hand: the square of side `10 k`, agent
/// `k i + j` within 2 m of `(5 + 10 i, 5 + 10 j)` along each axis, the
/// jitter seeded (the same seed, the same fleet; another seed, another),
/// every other field kept.
#[test]
fn the_grid_fleet_is_the_documented_one() {
    let k = 7;
    let base = Scenario::default();
    let s = base.clone().with_grid(k, 5).unwrap();
    let side = GRID_SPACING * k as f64;
    assert_eq!(
        s.region.vertices,
        vec![[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]]
    );
    assert_eq!(s.agents.len(), k * k);
    let mut jitters = Vec::new();
    for (a, start) in s.agents.iter().enumerate() {
        let centre = [
            GRID_SPACING * ((a / k) as f64 + 0.5),
            GRID_SPACING * ((a % k) as f64 + 0.5),
        ];
        for (p, c) in start.position.iter().zip(centre) {
            let j = p - c;
            assert!(j.abs() <= GRID_JITTER, "agent {a}: jitter {j}");
            jitters.push(j);
        }
        assert_eq!(
            (start.velocity, start.altitude),
            (base.agents[0].velocity, base.agents[0].altitude)
        );
    }
    // The jitter uses its range (not a constant or a one-sided draw).
    let (lo, hi) = jitters
        .iter()
        .fold((0.0f64, 0.0f64), |(l, h), &j| (l.min(j), h.max(j)));
    assert!(
        lo < -0.5 * GRID_JITTER && hi > 0.5 * GRID_JITTER,
        "{lo} {hi}"
    );
    assert_eq!(s, base.clone().with_grid(k, 5).unwrap());
    assert_ne!(s.agents, base.clone().with_grid(k, 6).unwrap().agents);
    let (mut rest, mut expected) = (s.clone(), base.clone());
    rest.region = expected.region.clone();
    rest.agents = expected.agents.clone();
    expected.name = rest.name.clone();
    assert_eq!(rest, expected);
    for bad in [0, 200_000] {
        let msg = error_chain(&base.clone().with_grid(bad, 5).unwrap_err());
        assert!(msg.starts_with(&format!("grid = {bad}: expected")), "{msg}");
    }
}

/// The shipped `scenarios/large_fleet.toml` is §4.4 with the active set
/// and the enumeration's centres (and its name) only.
#[test]
fn the_large_fleet_settings_change_only_the_back_end_and_the_centre_route() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/large_fleet.toml"
    ))
    .unwrap();
    let s = Scenario::from_toml(&text).unwrap();
    let mut expected = Scenario {
        name: s.name.clone(),
        ..Scenario::default()
    };
    expected.controller.qp_backend = QpBackendChoice::ActiveSet;
    expected.controller.centre_lp = CentreRoute::Enumeration;
    assert_eq!(s, expected);
}

/// A short §4.4 run with a gust inside it (so that every summary window is
/// met).
fn short_gusty() -> Scenario {
    let mut s = Scenario::default();
    s.timing.duration = 3.0;
    s.gust.start = 1.0;
    s.gust.end = 2.0;
    s
}

/// The CSV without its wall-time column (`solve_us`, the last).
fn without_timing(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_owned())
        .collect()
}

/// Streamed to a `CsvSink`, a run writes the file `write_csv` writes of
/// the collected rows (to the wall-time column), and the same summary.
#[test]
fn a_streamed_run_writes_the_collected_run() {
    let s = short_gusty();
    let kept = run(&s).unwrap();
    let mut csv = CsvSink::new(Vec::new()).unwrap();
    let mut summary = run_with(&s, &mut csv).unwrap();
    let streamed = String::from_utf8(csv.finish().unwrap()).unwrap();
    let mut collected = Vec::new();
    write_csv(&kept.rows, &mut collected).unwrap();
    let collected = String::from_utf8(collected).unwrap();
    assert_eq!(without_timing(&streamed), without_timing(&collected));
    assert_eq!(streamed.lines().count(), 1 + 15 * 4);
    let mut want = kept.summary.clone();
    (summary.wall_time_s, want.wall_time_s) = (0.0, 0.0);
    assert!(want
        .per_agent
        .iter()
        .all(|a| a.gust_offset.is_some() && a.recovered_distance.is_some()));
    assert_eq!(summary, want);
}

/// Counts what it is given and fails at a chosen row.
struct Counting {
    rows: Vec<(f64, usize)>,
    fine: Vec<(usize, f64)>,
    fail_at_row: Option<usize>,
}

impl RunSink for Counting {
    fn row(&mut self, row: StepRow) -> io::Result<()> {
        if Some(self.rows.len()) == self.fail_at_row {
            return Err(io::Error::other("the disk is full"));
        }
        self.rows.push((row.t, row.agent));
        Ok(())
    }
    fn fine(&mut self, agent: usize, sample: FineSample) -> io::Result<()> {
        self.fine.push((agent, sample.t));
        Ok(())
    }
}

/// The order the sink's docs promise: each outer step's rows agent by
/// agent, then that step's samples agent by agent, in time order.
#[test]
fn a_sink_gets_rows_then_samples_in_order() {
    let mut s = Scenario::default();
    s.timing.duration = 0.6;
    let mut sink = Counting {
        rows: Vec::new(),
        fine: Vec::new(),
        fail_at_row: None,
    };
    run_with(&s, &mut sink).unwrap();
    let expected: Vec<(f64, usize)> = (0..3)
        .flat_map(|k| (0..4).map(move |a| (k as f64 * 0.2, a)))
        .collect();
    assert_eq!(sink.rows.len(), expected.len());
    for (got, want) in sink.rows.iter().zip(&expected) {
        assert!(
            (got.0 - want.0).abs() < 1e-12 && got.1 == want.1,
            "{got:?} {want:?}"
        );
    }
    // 20 samples (every 10 ms) per agent per outer step, agent by agent.
    assert_eq!(sink.fine.len(), 3 * 4 * 20);
    for (n, &(agent, t)) in sink.fine.iter().enumerate() {
        let (step, within) = (n / 80, n % 80);
        assert_eq!(agent, within / 20);
        let expected_t = 0.2 * step as f64 + 0.01 * (within % 20 + 1) as f64;
        assert!(
            (t - expected_t).abs() < 1e-9,
            "sample {n}: t = {t}, not {expected_t}"
        );
    }
}

/// A sink that fails stops the run: `Stopped` with `Output` as its cause,
/// the sink's message in the chain, and a summary of what was computed.
#[test]
fn a_failing_sink_stops_the_run_and_keeps_the_summary() {
    let mut s = Scenario::default();
    s.timing.duration = 2.0;
    let mut sink = Counting {
        rows: Vec::new(),
        fine: Vec::new(),
        fail_at_row: Some(9),
    };
    let err = run_with(&s, &mut sink).unwrap_err();
    let msg = error_chain(&err);
    assert!(
        msg.contains("writing the run's output at t = 0.4 s: the disk is full"),
        "{msg}"
    );
    let ExperimentError::Stopped { partial, cause, .. } = err else {
        panic!("not a stop: {msg}");
    };
    assert!(matches!(*cause, ExperimentError::Output { .. }));
    assert!(partial.rows.is_empty() && partial.fine.is_empty());
    let stop = partial
        .summary
        .stopped
        .as_ref()
        .expect("the summary says why");
    assert!((stop.t - 0.4).abs() < 1e-12 && stop.reason.contains("the disk is full"));
    // The sink took the rows of steps 0 and 1 and agent 0's of step 2; the
    // summary counts every row computed, agent 1's refused one included.
    assert_eq!(sink.rows.len(), 9);
    assert_eq!(
        partial.summary.per_agent[0]
            .status_counts
            .values()
            .sum::<usize>(),
        3
    );
    assert_eq!(
        partial.summary.per_agent[1]
            .status_counts
            .values()
            .sum::<usize>(),
        3
    );
}
