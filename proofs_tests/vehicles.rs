//! Extension beyond the paper: the vehicles of a scenario run on their own
//! (`VehicleRun`), each computing its cell from its own estimate and its
//! neighbours', recorded by a `RunCollector`: in lockstep (every estimate of
//! step `k` known to every vehicle at step `k`) they are the in-process run
//! of `experiment::run`, to the bit.

use ccmpc::experiment::{
    run, ExperimentError, FineSample, RunCollector, RunFailure, RunResult, RunSink, Scenario,
    StepRow, Summary, VehicleFlight, VehicleRun,
};
use ccmpc::nalgebra::DVector;

/// A sink that keeps everything, as `run` does.
struct Keep {
    rows: Vec<StepRow>,
    fine: Vec<Vec<FineSample>>,
}

impl RunSink for Keep {
    fn row(&mut self, row: StepRow) -> std::io::Result<()> {
        self.rows.push(row);
        Ok(())
    }
    fn fine(&mut self, agent: usize, sample: FineSample) -> std::io::Result<()> {
        self.fine[agent].push(sample);
        Ok(())
    }
}

/// The scenario run as separate vehicles in lockstep: per outer step, every
/// vehicle's step from every other's estimate of that step, then every
/// vehicle's flight.
fn lockstep(s: &Scenario) -> (RunResult, Option<String>) {
    let n = s.agents.len();
    let mut vehicles: Vec<VehicleRun> = (0..n).map(|i| VehicleRun::new(s, i).unwrap()).collect();
    let mut keep = Keep {
        rows: Vec::new(),
        fine: vec![Vec::new(); n],
    };
    let mut collector = RunCollector::new(s, &mut keep).unwrap();
    let outer_steps = (s.timing.duration / s.timing.T_out).round() as usize;
    let mut failure: Option<Box<RunFailure>> = None;
    'run: for k in 0..outer_steps {
        let time = k as f64 * s.timing.T_out;
        let estimates: Vec<DVector<f64>> = vehicles.iter().map(|v| v.estimate().clone()).collect();
        let references: Vec<Vec<[f64; 2]>> = vehicles.iter().map(VehicleRun::reference).collect();
        let mut steps = Vec::with_capacity(n);
        for v in &mut vehicles {
            let others: Vec<(usize, &DVector<f64>)> = estimates
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != v.id())
                .collect();
            let refs: Vec<(usize, &[[f64; 2]])> = references
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != v.id())
                .map(|(j, r)| (j, r.as_slice()))
                .collect();
            match v.control_with_references(k, &others, &refs) {
                Ok(step) => steps.push(step),
                Err(f) => {
                    failure = Some(f);
                    break 'run;
                }
            }
        }
        if let Err(f) = collector.round(time, steps) {
            failure = Some(f);
            break;
        }
        let flights: Vec<VehicleFlight> = vehicles.iter_mut().map(|v| v.fly().unwrap()).collect();
        if let Err(f) = collector.flights(time, flights) {
            failure = Some(f);
            break;
        }
    }
    let alpha = vehicles[0].alpha();
    let ends = vehicles.iter().map(VehicleRun::end).collect();
    let (summary, stopped) = match collector.finish(alpha, ends, failure) {
        Ok(summary) => (summary, None),
        Err(ExperimentError::Stopped { partial, cause, .. }) => {
            (partial.summary, Some(cause.to_string()))
        }
        Err(e) => panic!("{e}"),
    };
    (
        RunResult {
            rows: keep.rows,
            fine: keep.fine,
            summary,
        },
        stopped,
    )
}

/// `run`'s result, with what stopped it.
fn in_process(s: &Scenario) -> (RunResult, Option<String>) {
    match run(s) {
        Ok(r) => (r, None),
        Err(ExperimentError::Stopped { partial, cause, .. }) => (*partial, Some(cause.to_string())),
        Err(e) => panic!("{e}"),
    }
}

/// The two runs' results, bit for bit but for the wall-clock fields
/// (`solve_us`, `wall_time_s`), and the same stop.
fn assert_same(s: &Scenario) -> Summary {
    let (mut a, stop_a) = in_process(s);
    let (mut b, stop_b) = lockstep(s);
    assert_eq!(stop_a, stop_b);
    for r in [&mut a, &mut b] {
        r.rows.iter_mut().for_each(|row| row.solve_us = 0.0);
        r.summary.wall_time_s = 0.0;
    }
    assert_eq!(a.rows.len(), b.rows.len());
    for (x, y) in a.rows.iter().zip(&b.rows) {
        assert_eq!(
            format!("{x:?}"),
            format!("{y:?}"),
            "t = {}, agent {}",
            x.t,
            x.agent
        );
    }
    assert_eq!(format!("{:?}", a.fine), format!("{:?}", b.fine));
    assert_eq!(format!("{:?}", a.summary), format!("{:?}", b.summary));
    a.summary
}

/// The seeded §4.4 run through the gust (to 13 s), and the paper's data
/// with the disturbance estimated (extension: six states per estimate).
#[test]
fn vehicles_in_lockstep_are_the_in_process_run() {
    let mut s = Scenario::default();
    s.timing.duration = 13.0;
    let summary = assert_same(&s);
    assert_eq!(summary.outer_steps, 65);
    assert!(summary.stopped.is_none());
    let mut e = Scenario::default();
    e.timing.duration = 2.0;
    e.controller.disturbance = ccmpc::ext_offset_free::DisturbancePolicy::Estimated;
    assert_same(&e);
    // Extension: the recursive safeguard, whose vehicles share their
    // references too, through the start of the gust.
    let mut g = Scenario::default();
    g.timing.duration = 13.0;
    g.controller.tightening = ccmpc::ext_tightening::Tightening::Bonferroni;
    g.controller.safeguard = ccmpc::ext_safeguard::Safeguard::Recursive;
    let summary = assert_same(&g);
    assert_eq!(summary.status_counts.get("solved"), Some(&(65 * 4)));
}

/// The seven-agent hexagon (infeasible steps and their fallbacks), a fleet
/// blown out of `W` whose estimates tie at a corner (the tie-break rule of
/// the partition), and a run that stops (a gust no tilt can hold): each the
/// same in lockstep as in one process, stop included.
#[test]
fn vehicles_in_lockstep_agree_through_ties_fallbacks_and_a_stop() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/hexagon7.toml"
    ))
    .unwrap();
    let mut hexagon = Scenario::from_toml(&text).unwrap();
    hexagon.timing.duration = 4.0;
    assert_same(&hexagon);

    let mut blown = Scenario::default();
    blown.noise.enabled = false;
    blown.timing.duration = 16.0;
    blown.gust.start = 0.0;
    blown.gust.end = 16.0;
    blown.gust.mu_d = vec![0.0, 6.0, 0.0, 6.0];
    let summary = assert_same(&blown);
    assert!(summary.rounds_with_ties > 0);

    let summary = assert_same(&crate::common::tilting());
    assert!(summary.stopped.is_some());
}

/// What a vehicle or a collector is handed that does not fit the fleet is
/// refused by a message that names it, and changes nothing.
#[test]
fn a_vehicle_refuses_neighbours_and_rounds_that_do_not_fit() {
    let s = Scenario::default();
    let err = VehicleRun::new(&s, 4).unwrap_err();
    assert_eq!(
        err.to_string(),
        "agent 4: the scenario has 4 agents, 0 to 3"
    );
    let mut v = VehicleRun::new(&s, 1).unwrap();
    let others: Vec<VehicleRun> = [0, 2, 3].map(|i| VehicleRun::new(&s, i).unwrap()).into();
    let x: Vec<DVector<f64>> = others.iter().map(|o| o.estimate().clone()).collect();
    let own = v.estimate().clone();
    let nan = DVector::from_vec(vec![f64::NAN, 0.0, 0.0, 0.0]);
    type Neighbours<'a> = Vec<(usize, &'a DVector<f64>)>;
    let cases: [(Neighbours, &str); 4] = [
        (
            vec![(0, &x[0]), (1, &own)],
            "agent 1 at t = 0.2 s: a neighbour's estimate of agent 1, which is this vehicle",
        ),
        (
            vec![(0, &x[0]), (0, &x[0])],
            "agent 1 at t = 0.2 s: a neighbour's estimate of agent 0, twice",
        ),
        (
            vec![(7, &x[0])],
            "agent 1 at t = 0.2 s: a neighbour's estimate of agent 7, not an agent of the fleet of 4",
        ),
        (
            vec![(2, &nan)],
            "at t = 0.2 s: agent 2: ",
        ),
    ];
    for (neighbours, message) in cases {
        let f = v.control(1, &neighbours).unwrap_err();
        assert!(f.error.to_string().starts_with(message), "{}", f.error);
        assert_eq!((f.t, f.agent), (0.2, None));
    }
    // The time of step 3, `3 · 0.2 = 0.6000000000000001`, reads `0.6`.
    let f = v.control(3, &[(0, &x[0]), (1, &own)]).unwrap_err();
    assert_eq!(
        f.error.to_string(),
        "agent 1 at t = 0.6 s: a neighbour's estimate of agent 1, which is this vehicle"
    );
    // Under the safeguard a neighbour's reference holds one finite point per
    // horizon step, or the step is refused.
    let mut safe = s.clone();
    safe.controller.safeguard = ccmpc::ext_safeguard::Safeguard::Recursive;
    let mut g = VehicleRun::new(&safe, 1).unwrap();
    let all: Vec<(usize, &DVector<f64>)> = [0, 2, 3].into_iter().zip(&x).collect();
    let short = vec![[0.0, 0.0]; 3];
    let mut bad = vec![[0.0, 0.0]; 10];
    bad[4][1] = f64::INFINITY;
    for (reference, message) in [
        (&short, "a reference of 3 points, expected 10 finite ones"),
        (&bad, "a reference of 10 points, expected 10 finite ones"),
    ] {
        let f = g
            .control_with_references(1, &all, &[(2, reference.as_slice())])
            .unwrap_err();
        assert_eq!(
            f.error.to_string(),
            format!(
                "agent 1 at t = 0.2 s: a neighbour's estimate of agent 2, {message} (one per horizon step)"
            )
        );
    }
    // Nothing was changed: no round to fly.
    let f = g.fly().unwrap_err();
    assert!(
        f.error.to_string().contains("no round to fly"),
        "{}",
        f.error
    );
    let f = v.fly().unwrap_err();
    assert_eq!(
        f.error.to_string(),
        "agent 1: no round to fly (a flight follows one control step)"
    );
    assert_eq!(f.agent, Some(1));
    // A collector takes a round's steps and flights one per agent in order.
    let mut keep = Keep {
        rows: Vec::new(),
        fine: vec![Vec::new(); 4],
    };
    let mut collector = RunCollector::new(&s, &mut keep).unwrap();
    let neighbours: Vec<(usize, &DVector<f64>)> = [0, 2, 3].into_iter().zip(&x).collect();
    let step = v.control(0, &neighbours).unwrap();
    let f = collector.round(0.0, vec![step]).unwrap_err();
    assert_eq!(
        f.error.to_string(),
        "the round at t = 0 s of 4 agents needs their 4 steps in agent order; \
         got the steps of the agents [1]"
    );
    let flight = v.fly().unwrap();
    assert_eq!(flight.path.len(), 200);
    assert!(flight.failure.is_none());
    let f = collector.flights(0.0, vec![flight]).unwrap_err();
    assert_eq!(
        f.error.to_string(),
        "the inner steps after t = 0 s of 4 agents need their 4 flights in agent order; \
         got the flights of the agents [1]"
    );
    let err = collector
        .finish(v.alpha(), vec![v.end()], None)
        .unwrap_err();
    assert_eq!(
        err.to_string(),
        "the end of a run of 4 agents needs the ends of its 4 vehicles; got 1"
    );
    assert!(keep.rows.is_empty() && keep.fine.iter().all(Vec::is_empty));
}

/// The area of a polygon (shoelace).
fn area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    0.5 * (0..n)
        .map(|i| p[i][0] * p[(i + 1) % n][1] - p[(i + 1) % n][0] * p[i][1])
        .sum::<f64>()
}

/// Extension: agent 2 of the seeded §4.4 run lost at 2 s
/// (`RunCollector::lose`), the three others partitioning `W` among
/// themselves from then on. Before the loss the rows are `run`'s; from it
/// on, agent 2 has no rows and the three cells of each round tile the
/// 400 m² square (their areas sum to it, as four would only with agent 2's);
/// the summary names agent 2 and the time; losing it twice, losing the
/// last agent, taking a round with its step and bringing back an agent
/// that is there are refused by message.
#[test]
fn a_lost_agent_leaves_the_rounds_and_the_summary_names_it() {
    let mut s = Scenario::default();
    s.timing.duration = 4.0;
    let (reference, _) = in_process(&s);
    let n = 4;
    let mut vehicles: Vec<VehicleRun> = (0..n).map(|i| VehicleRun::new(&s, i).unwrap()).collect();
    let mut keep = Keep {
        rows: Vec::new(),
        fine: vec![Vec::new(); n],
    };
    let mut collector = RunCollector::new(&s, &mut keep).unwrap();
    for k in 0..20 {
        let time = k as f64 * s.timing.T_out;
        if k == 10 {
            collector.lose(2, time).unwrap();
            let e = collector.lose(2, time).unwrap_err();
            assert_eq!(
                e.to_string(),
                "agent 2 lost at t = 2 s: it was lost already"
            );
            let e = collector.rejoin(1, time).unwrap_err();
            assert_eq!(
                e.to_string(),
                "agent 1 back at t = 2 s: it is not a lost agent of the run"
            );
            let e = collector.lose(9, time).unwrap_err();
            assert_eq!(
                e.to_string(),
                "agent 9 lost at t = 2 s: the scenario has 4 agents, 0 to 3"
            );
            let e = collector.lose(9, 3.0 * s.timing.T_out).unwrap_err();
            assert_eq!(
                e.to_string(),
                "agent 9 lost at t = 0.6 s: the scenario has 4 agents, 0 to 3"
            );
        }
        let present: Vec<usize> = (0..n).filter(|&i| k < 10 || i != 2).collect();
        let estimates: Vec<DVector<f64>> = vehicles.iter().map(|v| v.estimate().clone()).collect();
        let mut steps = Vec::new();
        for &i in &present {
            let others: Vec<(usize, &DVector<f64>)> = present
                .iter()
                .filter(|&&j| j != i)
                .map(|&j| (j, &estimates[j]))
                .collect();
            steps.push(vehicles[i].control(k, &others).unwrap());
        }
        if k == 10 {
            // With agent 2's step as well: refused, nothing recorded.
            let mut v2 = VehicleRun::new(&s, 2).unwrap();
            let others: Vec<(usize, &DVector<f64>)> =
                [0, 1, 3].iter().map(|&j| (j, &estimates[j])).collect();
            let mut with_2: Vec<_> = steps.clone();
            with_2.insert(2, v2.control(k, &others).unwrap());
            let f = collector.round(time, with_2).unwrap_err();
            assert_eq!(
                f.error.to_string(),
                "the round at t = 2 s of 4 agents needs the steps of the agents present, \
                 [0, 1, 3], in order; got the steps of the agents [0, 1, 2, 3]"
            );
        }
        collector.round(time, steps).unwrap();
        let flights: Vec<VehicleFlight> = present
            .iter()
            .map(|&i| vehicles[i].fly().unwrap())
            .collect();
        collector.flights(time, flights).unwrap();
    }
    let alpha = vehicles[0].alpha();
    let ends = vehicles.iter().map(VehicleRun::end).collect();
    let summary = collector.finish(alpha, ends, None).unwrap();
    assert_eq!(
        summary.lost,
        [ccmpc::experiment::LostAgent {
            agent: 2,
            t: 2.0,
            rejoined: None
        }]
    );
    assert_eq!(summary.outer_steps, 20);
    assert_eq!(summary.inner_steps, 20 * 200);
    let rows: Vec<usize> = summary
        .per_agent
        .iter()
        .map(|a| a.status_counts.values().sum())
        .collect();
    assert_eq!(rows, [20, 20, 10, 20]);
    // Before the loss, `run`'s rows, to the bit.
    let strip = |r: &StepRow| {
        let mut r = r.clone();
        r.solve_us = 0.0;
        format!("{r:?}")
    };
    for (a, b) in keep.rows.iter().zip(&reference.rows).take(40) {
        assert_eq!(strip(a), strip(b));
    }
    // Agent 0, a neighbour of agent 2, has another cell at once.
    assert_ne!(keep.rows[40].cell, reference.rows[40].cell);
    // From it on, three cells that tile W.
    assert_eq!(keep.rows.len(), 40 + 10 * 3);
    for round in keep.rows[40..].chunks(3) {
        assert_eq!(round.iter().map(|r| r.agent).collect::<Vec<_>>(), [0, 1, 3]);
        let total: f64 = round.iter().map(|r| area(&r.cell)).sum();
        assert!((total - 400.0).abs() < 1e-9 * 400.0, "{total}");
    }
    // And with four generators, the four cells tile it, three do not.
    for round in keep.rows[..40].chunks(4) {
        let total: f64 = round.iter().map(|r| area(&r.cell)).sum();
        assert!((total - 400.0).abs() < 1e-9 * 400.0, "{total}");
        let three: f64 = round
            .iter()
            .filter(|r| r.agent != 2)
            .map(|r| area(&r.cell))
            .sum();
        assert!(three < 399.0, "{three}");
    }
    // The summary's JSON names the loss; a run without one has no `lost`.
    let json = serde_json::to_string(&summary).unwrap();
    assert!(
        json.contains(r#""lost":[{"agent":2,"t":2.0,"rejoined":null}]"#),
        "{json}"
    );
    assert!(!serde_json::to_string(&reference.summary)
        .unwrap()
        .contains("lost"));
}

/// The last agent present cannot be lost, and a lost agent can come back
/// (`RunCollector::rejoin`), the summary keeping both times.
#[test]
fn the_last_agent_stays_and_a_lost_one_comes_back() {
    let mut s = Scenario::default();
    s.agents.truncate(2);
    let mut keep = Keep {
        rows: Vec::new(),
        fine: vec![Vec::new(); 2],
    };
    let mut collector = RunCollector::new(&s, &mut keep).unwrap();
    collector.lose(0, 1.0).unwrap();
    let e = collector.lose(1, 1.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "agent 1 lost at t = 1 s: it is the last agent of the run"
    );
    collector.rejoin(0, 1.4).unwrap();
    let e = collector.rejoin(0, 1.6).unwrap_err();
    assert_eq!(
        e.to_string(),
        "agent 0 back at t = 1.6 s: it is not a lost agent of the run"
    );
    collector.lose(1, 2.0).unwrap();
    let ends = (0..2)
        .map(|i| VehicleRun::new(&s, i).unwrap().end())
        .collect();
    let summary = collector.finish(99.0, ends, None).unwrap();
    assert_eq!(
        summary.lost,
        [
            ccmpc::experiment::LostAgent {
                agent: 0,
                t: 1.0,
                rejoined: Some(1.4)
            },
            ccmpc::experiment::LostAgent {
                agent: 1,
                t: 2.0,
                rejoined: None
            }
        ]
    );
}
