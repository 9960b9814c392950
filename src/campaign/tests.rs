// The campaign file, the random fleets and one trial.

use std::path::Path;

use super::*;
use crate::experiment::error_chain;
use crate::geometry::ConvexPolygon;

const CAMPAIGN: &str = r#"
name = "test"
seed = 11
trials = 3
duration = 1.0

[[fleets]]
scenario = "scenarios/paper.toml"

[[fleets]]
random = { agents = [5, 8], sides = 6, diameter = 60.0, starts = "clustered" }

[grid]
tightening = ["paper", "bonferroni"]
infeasible = ["shift_previous_plan", "soften"]
"#;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn a_campaign_file_reads_and_resolves() {
    let c = Campaign::from_toml(CAMPAIGN).unwrap();
    assert_eq!((c.name.as_str(), c.seed, c.trials), ("test", 11, 3));
    assert_eq!(c.grid.cells().len(), 4);
    assert_eq!(c.grid.disturbance, vec![DisturbancePolicy::Paper]);
    let cells = c.grid.cells();
    assert_eq!(
        (cells[1].tightening, cells[1].infeasible),
        (Tightening::Paper, InfeasiblePolicy::Soften)
    );
    let fleets = c.fleet_sources(repo()).unwrap();
    match &fleets[0] {
        FleetSource::Scenario(s) => {
            assert_eq!(s.name, "paper-4.4");
            assert!((s.timing.duration - 1.0).abs() < 1e-15);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(fleets[1].name(), "random-6gon-5-8-clustered");
    // The controller overrides reach every fleet.
    let c = Campaign::from_toml(&CAMPAIGN.replace(
        "duration = 1.0",
        "duration = 1.0\nqp_backend = \"active_set\"\ncentre_lp = \"enumeration\"",
    ))
    .unwrap();
    for f in c.fleet_sources(repo()).unwrap() {
        let (FleetSource::Scenario(s) | FleetSource::Random { base: s, .. }) = &f;
        assert_eq!(
            (s.controller.qp_backend, s.controller.centre_lp),
            (QpBackendChoice::ActiveSet, CentreRoute::Enumeration)
        );
    }
}

// A random fleet's refusals and placements with computed and tiny values:
// `0.1 − 0.3` reads `-0.2`, `√2 · 10⁻⁹` reads `1.41421e-9`.
#[test]
fn random_fleet_messages_write_computed_and_tiny_numbers_as_a_person_does() {
    let f = RandomFleet {
        diameter: 0.1 - 0.3,
        ..random_fleet(Starts::Uniform)
    };
    assert_eq!(
        f.validate("fleets[1].random").unwrap_err().to_string(),
        "fleets[1].random.diameter = -0.2: expected a positive finite length in m"
    );
    let f = RandomFleet {
        min_separation: -2f64.sqrt() * 1e-9,
        ..random_fleet(Starts::Uniform)
    };
    assert_eq!(
        f.validate("fleets[1].random").unwrap_err().to_string(),
        "fleets[1].random.min_separation = -1.41421e-9: expected a positive finite length in m"
    );
}

#[test]
fn bad_campaigns_are_refused_by_field() {
    let cases = [
        (
            CAMPAIGN.replace("trials = 3", "trials = 0"),
            "trials = 0: expected",
        ),
        (
            CAMPAIGN.replace("agents = [5, 8]", "agents = [8, 5]"),
            "fleets[1].random.agents = [8, 5]: expected",
        ),
        (
            CAMPAIGN.replace("sides = 6", "sides = 2"),
            "fleets[1].random.sides = 2: expected at least 3 and at most 16 (a draw of s angles \
             keeps its gaps with probability 2^-(s-1))",
        ),
        (
            CAMPAIGN.replace("sides = 6", "sides = 17"),
            "fleets[1].random.sides = 17: expected at least 3 and at most 16",
        ),
        (
            CAMPAIGN.replace("sides = 6", "sides = 1000000000"),
            "fleets[1].random.sides = 1000000000: expected at least 3 and at most 16",
        ),
        (
            CAMPAIGN.replace(
                "tightening = [\"paper\", \"bonferroni\"]",
                "tightening = []",
            ),
            "grid.tightening = []: expected",
        ),
        (
            CAMPAIGN.replace("duration = 1.0", "duration = -1.0"),
            "duration = -1: expected",
        ),
        (
            CAMPAIGN.replace("seed = 11", "sed = 11"),
            "cannot read the campaign: ",
        ),
    ];
    for (text, start) in cases {
        let msg = error_chain(&Campaign::from_toml(&text).unwrap_err());
        assert!(msg.starts_with(start), "{msg}");
    }
    assert!(Campaign::from_toml(&CAMPAIGN.replace("sides = 6", "sides = 16")).is_ok());
    let missing = CAMPAIGN.replace("scenarios/paper.toml", "scenarios/none.toml");
    let msg = error_chain(
        &Campaign::from_toml(&missing)
            .unwrap()
            .fleet_sources(repo())
            .unwrap_err(),
    );
    assert!(
        msg.starts_with("fleets[0] = scenarios/none.toml: expected a scenario that can be run ("),
        "{msg}"
    );
    assert!(msg.contains("none.toml"), "{msg}");
}

fn random_fleet(starts: Starts) -> RandomFleet {
    RandomFleet {
        agents: [5, 12],
        sides: 7,
        diameter: 80.0,
        starts,
        min_separation: 2.0,
    }
}

// Regions: `sides` vertices on the circle, neighbours at least half the
// regular spacing apart; starts: inside by half the separation, pairwise
// at least the separation apart.
#[test]
fn random_fleets_keep_their_law() {
    let base = Scenario::default();
    let mut spread = [0.0; 2];
    for (s, starts) in [Starts::Uniform, Starts::Clustered].into_iter().enumerate() {
        let f = random_fleet(starts);
        let mut counts = std::collections::BTreeSet::new();
        for k in 0..60 {
            let mut rng = trial_rng(3, 0, k);
            let sc = f.scenario(&base, &mut rng).unwrap();
            let w = ConvexPolygon::from_vertices(sc.region.vertices.clone()).unwrap();
            assert_eq!(w.vertices().len(), 7);
            for v in w.vertices() {
                assert!((v[0].hypot(v[1]) - 40.0).abs() < 1e-9);
            }
            let n = sc.agents.len();
            assert!((5..=12).contains(&n));
            counts.insert(n);
            for (i, a) in sc.agents.iter().enumerate() {
                assert!(
                    w.contains(a.position, -1.0 + 1e-9),
                    "start {i} too near an edge"
                );
                assert!((a.altitude - base.agents[0].altitude).abs() < 1e-15);
                for b in &sc.agents[i + 1..] {
                    let d = (a.position[0] - b.position[0]).hypot(a.position[1] - b.position[1]);
                    assert!(d >= 2.0, "{d}");
                }
            }
            let c = sc.agents.iter().fold([0.0; 2], |c, a| {
                [
                    c[0] + a.position[0] / n as f64,
                    c[1] + a.position[1] / n as f64,
                ]
            });
            spread[s] += sc
                .agents
                .iter()
                .map(|a| (a.position[0] - c[0]).hypot(a.position[1] - c[1]))
                .sum::<f64>()
                / n as f64;
            assert!(sc.validate().is_ok());
        }
        assert!(counts.len() >= 6, "agent counts drawn: {counts:?}");
    }
    // Clustered starts lie closer to their mean than uniform ones.
    assert!(spread[1] < 0.5 * spread[0], "{spread:?}");
}

#[test]
fn a_fleet_that_cannot_be_placed_is_a_failed_trial_with_its_reason() {
    // 30 m computed (`30.000000000000004`), read back as `30`.
    let f = RandomFleet {
        min_separation: 3.0 * 0.1 * 100.0,
        ..random_fleet(Starts::Uniform)
    };
    let src = FleetSource::Random {
        base: Box::new(Scenario::default()),
        fleet: f,
    };
    let r = run_trial(1, 0, &src, PolicyGrid::default().cells()[0], 0);
    match &r.outcome {
        TrialOutcome::Failed(reason) => {
            assert!(
                reason.starts_with("cannot place the random fleet: start ")
                    && reason.ends_with(&format!(
                        ": no point 30 m from the others and inside the region in \
                         {PLACEMENT_ATTEMPTS} draws"
                    )),
                "{reason}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!((r.outer_steps, r.agent_inner_steps), (0, 0));
}

fn short_paper() -> FleetSource {
    let mut s = Scenario::default();
    s.timing.duration = 1.0;
    FleetSource::Scenario(Box::new(s))
}

// A trial depends on its `(seed, fleet, k)` only; every policy cell's
// trial `k` runs the same noise; its counts add up.
#[test]
fn a_trial_is_reproducible_and_its_counts_add_up() {
    let cells = PolicyGrid {
        tightening: vec![Tightening::Paper, Tightening::Bonferroni],
        ..PolicyGrid::default()
    }
    .cells();
    let src = short_paper();
    let strip = |mut r: TrialRecord| {
        (r.solve_us_p50, r.solve_us_p99) = (None, None);
        r
    };
    let a = strip(run_trial(5, 0, &src, cells[0], 2));
    assert_eq!(a, strip(run_trial(5, 0, &src, cells[0], 2)));
    let b = run_trial(5, 0, &src, cells[1], 2);
    assert_eq!(a.seed, b.seed, "common random numbers across cells");
    assert_ne!(a.seed, run_trial(5, 0, &src, cells[0], 3).seed);
    assert_eq!(a.outcome, TrialOutcome::Complete);
    assert_eq!(a.agents, 4);
    assert_eq!(a.outer_steps, 5);
    assert_eq!(a.agent_inner_steps, 4 * 1000);
    assert_eq!(a.optimal_steps + a.softened_steps + a.fallback_steps, 4 * 5);
    assert!(a.settled_distance.is_some_and(|d| d > 0.0));
    assert_eq!(a.gust_offset, None, "no gust within 1 s");
    // In §4.4 the paper's √α (of the whole stacked error) backs off more
    // than the Bonferroni quantile per row (about 2.0 m against 0.8 m).
    let (pa, pb) = (a.mean_backoff.unwrap(), b.mean_backoff.unwrap());
    assert!(pa > pb && pb > 0.0, "{pa} {pb}");
}

// A run that stops is a record of what it simulated, saying why.
#[test]
fn a_stopped_run_is_a_stopped_trial() {
    let mut s = Scenario::default();
    s.timing.duration = 2.0;
    s.quadrotor.angle_limit = 88f64.to_radians();
    s.controller.u_max_deg = 87.0;
    s.gust.start = 0.0;
    s.gust.end = 2.0;
    s.gust.mu_d = vec![0.0, 30.0, 0.0, 30.0];
    let r = run_trial(
        1,
        0,
        &FleetSource::Scenario(Box::new(s)),
        PolicyGrid::default().cells()[0],
        0,
    );
    match &r.outcome {
        TrialOutcome::Stopped(reason) => {
            assert!(reason.contains("thrust law undefined"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    assert!(r.outer_steps > 0 && r.outer_steps < 10);
    assert!(r.agent_inner_steps > 0 && r.agent_inner_steps < 4 * 2000);
}

// A fresh path in a temporary folder, removed on drop (also on panic).
pub(super) fn scratch(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let guard = tempfile::Builder::new()
        .prefix(&format!("ccmpc-campaign-{name}-"))
        .tempdir()
        .unwrap();
    let dir = guard.path().join(name);
    (guard, dir)
}

pub(super) fn tiny() -> (Campaign, Vec<FleetSource>) {
    let c = Campaign {
        name: "tiny".to_owned(),
        seed: 9,
        trials: 3,
        duration: Some(0.4),
        qp_backend: None,
        centre_lp: None,
        fleets: vec![
            FleetSpec::Scenario("scenarios/paper.toml".into()),
            FleetSpec::Random(RandomFleet {
                agents: [3, 5],
                sides: 5,
                diameter: 40.0,
                starts: Starts::Uniform,
                min_separation: 1.0,
            }),
        ],
        grid: PolicyGrid {
            tightening: vec![Tightening::Paper, Tightening::Bonferroni],
            ..PolicyGrid::default()
        },
    };
    c.validate().unwrap();
    let fleets = c.fleet_sources(repo()).unwrap();
    (c, fleets)
}

fn without_times(mut v: Vec<TrialRecord>) -> Vec<TrialRecord> {
    for r in &mut v {
        (r.solve_us_p50, r.solve_us_p99) = (None, None);
    }
    v
}

fn run_in(
    threads: usize,
    c: &Campaign,
    f: &[FleetSource],
    out: &Path,
    o: RunOptions,
) -> Vec<TrialRecord> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| {
            run_campaign(c, f, out, o, &|_, _| {}).unwrap();
        });
    let trials = o.trials.unwrap_or(c.trials);
    campaign_trials(&out.join("trials.csv"), c, f.len(), trials).unwrap()
}

// Every trial once, in (fleet, cell, trial) order; `trials.csv` reads back
// to the same records; 1 and 2 threads agree.
#[test]
fn a_campaign_runs_every_trial_once_on_any_thread_count() {
    let (c, f) = tiny();
    let ((_g1, d1), (_g2, d2)) = (scratch("t1"), scratch("t2"));
    let one = run_in(1, &c, &f, &d1, RunOptions::default());
    let two = run_in(2, &c, &f, &d2, RunOptions::default());
    assert_eq!(one.len(), 2 * 2 * 3);
    let keys: Vec<(usize, Tightening, usize)> = one
        .iter()
        .map(|r| (r.fleet, r.policy.tightening, r.trial))
        .collect();
    let mut sorted = keys.clone();
    sorted.sort_by_key(|&(f, t, k)| (f, t == Tightening::Bonferroni, k));
    assert_eq!(keys, sorted);
    assert_eq!(without_times(one.clone()), without_times(two));
    let mut read = read_trials(&d1.join("trials.csv")).unwrap();
    read.sort_by_key(|r| {
        (
            r.fleet,
            r.policy.tightening == Tightening::Bonferroni,
            r.trial,
        )
    });
    assert_eq!(read, one);
    assert!(one.iter().all(|r| r.outcome == TrialOutcome::Complete));
}

// A resumed campaign runs only what `trials.csv` lacks (trials 2, 3 and a
// cut row) and ends with the records of a campaign run at once.
#[test]
fn a_resumed_campaign_runs_only_the_missing_trials() {
    let (c, f) = tiny();
    let ((_g, d), (_gw, whole)) = (scratch("resume"), scratch("whole"));
    run_in(
        2,
        &c,
        &f,
        &d,
        RunOptions {
            trials: Some(2),
            resume: false,
            ..RunOptions::default()
        },
    );
    // Cut the last row in half, as a kill while writing would.
    let path = d.join("trials.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() - 10]).unwrap();
    let calls = std::sync::Mutex::new(Vec::new());
    let resumed = run_campaign(
        &c,
        &f,
        &d,
        RunOptions {
            trials: Some(4),
            resume: true,
            ..RunOptions::default()
        },
        &|done, total| calls.lock().unwrap().push((done, total)),
    )
    .unwrap();
    // 2 fleets × 2 cells × 4 trials; 8 rows were written, one was cut: the
    // first call reports the 7 kept, then one call per trial run (9).
    let mut calls = calls.into_inner().unwrap();
    assert_eq!(calls.len(), 1 + 9);
    assert_eq!(calls[0], (7, 16));
    calls.sort_unstable();
    assert_eq!(calls, (7..=16).map(|k| (k, 16)).collect::<Vec<_>>());
    let at_once = run_in(
        2,
        &c,
        &f,
        &whole,
        RunOptions {
            trials: Some(4),
            resume: false,
            ..RunOptions::default()
        },
    );
    assert_eq!((resumed.total, resumed.kept, resumed.ran), (16, 7, 9));
    let resumed = campaign_trials(&path, &c, f.len(), 4).unwrap();
    assert_eq!(without_times(resumed), without_times(at_once));
    // The streamed summaries of the resumed file (rows in finish order, a
    // cell's trials split over two runs) are those of the records in order.
    assert_eq!(
        summarise_trials(&path, &c, f.len(), 4).unwrap(),
        summarise(&campaign_trials(&path, &c, f.len(), 4).unwrap())
    );
    // Read with the first run's count, only its trials.
    assert_eq!(campaign_trials(&path, &c, f.len(), 2).unwrap().len(), 8);
    let msg =
        error_chain(&run_campaign(&c, &f, &d, RunOptions::default(), &|_, _| {}).unwrap_err());
    assert!(
        msg.starts_with(&format!("{}: already exists", path.display())),
        "{msg}"
    );
}

// The input map is an axis of the grid, the fastest: two maps double the
// cells, each cell's scenario carries its map, the exact tilt is named in
// the reports and the default one is not; `trials.csv` has its column.
#[test]
fn the_input_map_is_an_axis_of_the_grid() {
    let c = Campaign::from_toml(&CAMPAIGN.replace(
        "infeasible = [\"shift_previous_plan\", \"soften\"]",
        "infeasible = [\"shift_previous_plan\", \"soften\"]\ninput_map = [\"linear\", \"exact_tilt\"]",
    ))
    .unwrap();
    let cells = c.grid.cells();
    assert_eq!((cells.len(), c.grid.cell_count()), (8, 8));
    assert_eq!(
        cells
            .iter()
            .take(2)
            .map(|p| p.input_map)
            .collect::<Vec<_>>(),
        [InputMap::Linear, InputMap::ExactTilt]
    );
    let s = cells[1].apply(Scenario::default());
    assert_eq!(s.controller.input_map, InputMap::ExactTilt);
    assert_eq!(cells[0].to_string(), "paper / shift_previous_plan / paper");
    assert_eq!(
        cells[1].to_string(),
        "paper / shift_previous_plan / paper / input exact_tilt"
    );
    assert_eq!(
        Campaign::from_toml(CAMPAIGN).unwrap().grid.input_map,
        [InputMap::Linear]
    );
    assert!(TRIALS_HEADER.contains(",safeguard,input_map,trial,"));
    let err =
        Campaign::from_toml(&CAMPAIGN.replace("[grid]", "[grid]\ninput_map = []")).unwrap_err();
    assert!(err.to_string().contains("grid.input_map"), "{err}");
}

// Trial counts beyond the limits are refused before anything is listed
// (`trials = 100000000000000` aborted on an allocation of that many bytes).
#[test]
fn trial_counts_beyond_the_limits_are_refused() {
    let err = Campaign::from_toml(&CAMPAIGN.replace("trials = 3", "trials = 100000000000000"))
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "trials = 100000000000000: expected at least 1 and at most {MAX_TRIALS} trials per cell"
        )
    );
    // 4 cells × 2 fleets × 10⁶ trials is 8 · 10⁶, within the total; the
    // total bound itself, by the function.
    assert!(Campaign::from_toml(&CAMPAIGN.replace("trials = 3", "trials = 1000000")).is_ok());
    let err = check_trial_count(MAX_TRIALS, 101, 1).unwrap_err();
    assert!(
        err.to_string()
            .contains("at most 100000000 trials in all (101 cells × 1 fleets × trials)"),
        "{err}"
    );
    assert!(check_trial_count(MAX_TRIALS, 100, 1).is_ok());
    assert!(check_trial_count(usize::MAX, usize::MAX, usize::MAX).is_err());
}
