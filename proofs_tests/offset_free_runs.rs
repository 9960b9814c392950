//! Extension beyond the paper (`ccmpc::ext_offset_free`) in closed loop:
//! the §4.4 gust under each disturbance policy, saturated targets, the
//! scenario file's spelling and the shipped scenarios, and a plan of the
//! estimated controller replayed through its own model.

use super::offset_free::estimated_controller;
use ccmpc::experiment::{run, RunResult, Scenario};
use ccmpc::ext_input_map::InputMap;
use ccmpc::ext_offset_free::DisturbancePolicy;
use ccmpc::{AgentPolicies, ConvexPolygon, DeploymentAgent, PositionSetup};
use nalgebra::DVector;

/// The §4.4 run under `policy`, noise-free, with the gust held to the end
/// when `long` (60 s).
fn gust_run(policy: DisturbancePolicy, long: bool) -> RunResult {
    gust_run_of(policy, long, 2.0)
}

/// [`gust_run`] with the gust's acceleration `a` along x and y.
fn gust_run_of(policy: DisturbancePolicy, long: bool, a: f64) -> RunResult {
    let mut s = Scenario::default();
    s.noise.enabled = false;
    s.controller.disturbance = policy;
    s.gust.mu_d = vec![0.0, a, 0.0, a];
    if long {
        s.timing.duration = 60.0;
        s.gust.end = 60.0;
    }
    run(&s).unwrap()
}

/// Largest over agents of ‖mean(position − centre)‖ over `[from, to)`.
fn max_offset(r: &RunResult, from: f64, to: f64) -> f64 {
    (0..r.summary.agents)
        .map(|i| {
            let sel: Vec<_> = r
                .rows
                .iter()
                .filter(|row| row.agent == i && row.t >= from - 1e-9 && row.t < to - 1e-9)
                .collect();
            let n = sel.len() as f64;
            let dx = sel.iter().map(|r| r.state[0] - r.centre[0]).sum::<f64>() / n;
            let dy = sel.iter().map(|r| r.state[2] - r.centre[1]).sum::<f64>() / n;
            dx.hypot(dy)
        })
        .fold(0.0, f64::max)
}

/// The nonlinear §4.4 run (noise-free): what is true, `docs/offset_free.md`
/// beside the targets. `feedforward` cuts the paper's 0.57–0.70 m
/// to at most 0.1 m but leaves the model error of the linearisation (the
/// quadrotor needs `tan θ = μ_d / g`, the model gives `θ = μ_d / g`), which
/// stays while the gust lasts (the 60 s gust's offset over 50–60 s) and
/// scales as the cube of the gust, as `g (tan θ − θ) ≈ g θ³ / 3` does
/// (halving the gust divides it by about 8, where a linear cause would
/// halve it); `estimated` estimates that error too, and its stationary
/// offset is below 1 mm, while over 17–20 s it is still the fleet's
/// transient (one agent alone, whose centre does not move, is within
/// 0.01 m over 17–20 s).
#[test]
fn the_gust_offset_under_each_policy() {
    let paper = max_offset(&gust_run(DisturbancePolicy::Paper, false), 16.0, 20.0);
    let ff = gust_run(DisturbancePolicy::Feedforward, false);
    assert!(max_offset(&ff, 16.0, 20.0) < 0.11 && paper > 0.5, "{paper}");
    assert_eq!(ff.summary.infeasible_steps, 0);
    let ff_long = max_offset(&gust_run(DisturbancePolicy::Feedforward, true), 50.0, 60.0);
    assert!(ff_long > 0.02, "the linearisation error stays: {ff_long}");
    let half = max_offset(
        &gust_run_of(DisturbancePolicy::Feedforward, true, 1.0),
        50.0,
        60.0,
    );
    let ratio = half / ff_long;
    assert!((0.1..0.17).contains(&ratio), "cubic scaling: ratio {ratio}");
    let est = gust_run(DisturbancePolicy::Estimated, false);
    assert!(max_offset(&est, 17.0, 20.0) < 0.04);
    assert_eq!(est.summary.infeasible_steps, 0);
    let est_long = max_offset(&gust_run(DisturbancePolicy::Estimated, true), 50.0, 60.0);
    assert!(est_long < 1e-3, "stationary offset {est_long}");
    // One agent alone: its cell is W and its centre does not move, so the
    // 17–20 s window sees the estimator and not the fleet.
    let mut s = Scenario::default();
    s.noise.enabled = false;
    s.controller.disturbance = DisturbancePolicy::Estimated;
    s.agents.truncate(1);
    let alone = max_offset(&run(&s).unwrap(), 17.0, 20.0);
    assert!(alone <= 0.01, "one agent: {alone}");
}

/// The scenario file's spelling, and the default: the paper.
#[test]
fn the_disturbance_policy_is_read_from_the_scenario() {
    let s = Scenario::from_toml("[controller]\ndisturbance = \"estimated\"\n").unwrap();
    assert_eq!(s.controller.disturbance, DisturbancePolicy::Estimated);
    assert_eq!(
        s.controller.settings().disturbance,
        DisturbancePolicy::Estimated
    );
    assert_eq!(
        Scenario::default().controller.disturbance,
        DisturbancePolicy::Paper
    );
    let err = Scenario::from_toml("[controller]\ndisturbance = \"guess\"\n").unwrap_err();
    assert!(err.to_string().contains("unknown variant `guess`"), "{err}");
}

/// The exact tilt (`input_map = "exact_tilt"`,
/// `docs/offset_free.md#the-exact-tilt`) makes (18) exact at rest, so a
/// known gust held to 60 s leaves no stationary offset (50–60 s): below
/// 1 mm for the paper's 2 m/s² and for 5 m/s² (a 27° tilt), where the
/// linear map leaves 0.1 m and more (`the_gust_offset_under_each_policy`);
/// `estimated` too. Over 16–20 s what remains is the transient of the
/// gust's onset (the rate-limited attitude lags the step, the fleet is
/// displaced a few centimetres, its cells and centres relax over seconds):
/// 0.012 m measured for the paper's gust, above the 0.01 m once targeted.
#[test]
fn the_exact_tilt_leaves_no_stationary_offset() {
    let run_of = |policy, a: f64, long: bool| {
        let mut s = Scenario::default();
        s.noise.enabled = false;
        s.controller.disturbance = policy;
        s.controller.input_map = InputMap::ExactTilt;
        s.gust.mu_d = vec![0.0, a, 0.0, a];
        if long {
            s.timing.duration = 60.0;
            s.gust.end = 60.0;
        }
        run(&s).unwrap()
    };
    for a in [2.0, 5.0] {
        let r = run_of(DisturbancePolicy::Feedforward, a, true);
        let stationary = max_offset(&r, 50.0, 60.0);
        assert!(stationary < 1e-3, "gust {a} m/s²: {stationary} m");
        assert_eq!(r.summary.infeasible_steps, 0, "gust {a} m/s²");
    }
    let transient = max_offset(
        &run_of(DisturbancePolicy::Feedforward, 2.0, false),
        16.0,
        20.0,
    );
    assert!((0.005..0.02).contains(&transient), "16–20 s: {transient} m");
    let est = max_offset(&run_of(DisturbancePolicy::Estimated, 2.0, true), 50.0, 60.0);
    assert!(est < 1e-3, "estimated: {est} m");
}

/// The input map is read from the scenario (`"linear"` by default, the
/// paper's), and under `"exact_tilt"` the input bound (10c) is `tan 30°`,
/// the image of the 30° tilt bound (the inscribed box).
#[test]
fn the_input_map_is_read_from_the_scenario() {
    let s = Scenario::from_toml("[controller]\ninput_map = \"exact_tilt\"\n").unwrap();
    assert_eq!(s.controller.input_map, InputMap::ExactTilt);
    let tan30 = 1.0 / 3.0_f64.sqrt();
    assert!(s
        .controller
        .settings()
        .u_max
        .iter()
        .all(|b| (b - tan30).abs() < 1e-15));
    let default = Scenario::default().controller;
    assert_eq!(default.input_map, InputMap::Linear);
    assert!(default
        .settings()
        .u_max
        .iter()
        .all(|b| b.to_bits() == 30.0_f64.to_radians().to_bits()));
    let err = Scenario::from_toml("[controller]\ninput_map = \"cubic\"\n").unwrap_err();
    assert!(err.to_string().contains("unknown variant `cubic`"), "{err}");
}

/// A gust beyond the input bound (6 m/s² needs a tilt of 0.55 rad, the
/// bound is 30° = 0.52 rad): every step of it has a saturated target, and
/// the summary counts them; the paper's policy counts none.
#[test]
fn saturated_targets_are_counted() {
    let mut s = Scenario::default();
    s.noise.enabled = false;
    s.timing.duration = 13.0;
    s.gust.mu_d = vec![0.0, 6.0, 0.0, 0.0];
    s.controller.disturbance = DisturbancePolicy::Feedforward;
    let r = match run(&s) {
        Ok(r) => r,
        Err(ccmpc::experiment::ExperimentError::Stopped { partial, .. }) => *partial,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(r.summary.disturbance, DisturbancePolicy::Feedforward);
    for a in &r.summary.per_agent {
        // Outer steps at 12.0, 12.2, …, 12.8 s.
        assert_eq!(a.outer_steps_target_saturated, 5, "agent {}", a.agent + 1);
    }
    let paper = gust_run(DisturbancePolicy::Paper, false);
    assert!(paper
        .summary
        .per_agent
        .iter()
        .all(|a| a.outer_steps_target_saturated == 0));
}

/// The shipped scenarios of the extension are §4.4 with only the
/// disturbance policy (and the name) changed; the estimated one writes out
/// the defaults of its modelling choices.
#[test]
fn the_shipped_offset_free_scenarios_are_section_4_4_with_one_change() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/");
    for (file, policy) in [
        ("paper_feedforward.toml", DisturbancePolicy::Feedforward),
        ("paper_estimated.toml", DisturbancePolicy::Estimated),
    ] {
        let text = std::fs::read_to_string(format!("{dir}{file}")).unwrap();
        let mut s = Scenario::from_toml(&text).unwrap();
        assert_eq!(s.controller.disturbance, policy, "{file}");
        let mut expected = Scenario::default();
        expected.controller.disturbance = policy;
        s.name = expected.name.clone();
        assert_eq!(s, expected, "{file}");
    }
    // The exact tilt's: feedforward and the input map, nothing else.
    let text = std::fs::read_to_string(format!("{dir}paper_exact_tilt.toml")).unwrap();
    let mut s = Scenario::from_toml(&text).unwrap();
    let mut expected = Scenario::default();
    expected.controller.disturbance = DisturbancePolicy::Feedforward;
    expected.controller.input_map = InputMap::ExactTilt;
    s.name = expected.name.clone();
    assert_eq!(s, expected);
}

/// The chance constraint of `estimated` in its own model: a plan of the
/// augmented controller for an agent pushed towards a facet by an estimated
/// gust, with a tightened cell row (nearly) active, replayed open loop
/// through the augmented
/// error and estimate dynamics (`verification::PlanReplay`, which uses none
/// of the stacked matrices), keeps every predicted estimate in the cell in
/// at least the fraction `P` of the draws (exact one-sided binomial test at
/// false alarm 1e-6).
#[test]
fn plans_of_the_estimated_controller_keep_their_promise() {
    use rand::SeedableRng;
    let (aug, ctrl) = estimated_controller(&PositionSetup::paper_prediction().unwrap());
    let mut agent = DeploymentAgent::new(ctrl, AgentPolicies::default())
        .unwrap()
        .with_disturbance_states(2)
        .unwrap();
    let cell = ConvexPolygon::rectangle(0.0, 10.0, 0.0, 10.0).unwrap();
    // Near x = 10, moving towards it, with an estimated push along +x.
    // Towards x = 10 at 1.8 m/s with an estimated push of 2 m/s² along
    // +x: the fastest approach (on a grid of starts) whose QP is feasible.
    let x_hat = DVector::from_vec(vec![8.0, 1.8, 5.0, 0.0, 2.0, 0.0]);
    let step = agent.control(&x_hat, &cell, &DVector::zeros(6)).unwrap();
    let plan = step.plan().expect("the step is solved").U.clone();
    let qp = agent.controller().last_qp();
    let rows = step.report.tightening.len();
    let slack = qp.h.rows(0, rows) - qp.G.rows(0, rows) * &plan;
    // A tightened row within 2 cm of active: on this grid the QP goes from
    // slack to infeasible without an exactly active row.
    assert!(
        slack.min() < 0.02,
        "a cell row must be nearly active: {}",
        slack.min()
    );
    let (H_W, theta) = cell.halfplanes();
    let input = ccmpc::verification::ReplayInput {
        x_hat: &x_hat,
        U: &plan,
        H_W: &H_W,
        theta: &theta,
        eps: agent.moments(),
        mu_delta: &DVector::zeros(6),
    };
    let replay = ccmpc::verification::PlanReplay::new(&aug.plant).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let cov = replay.coverage(&input, 4000, &mut rng).unwrap();
    let p = cov.estimate_joint.p_value_at_least(0.999).unwrap();
    println!(
        "estimated plan replay: {} of 4000 draws left the cell (estimate), {} (true state); smallest slack {:.4} m",
        cov.estimate_joint.misses(),
        cov.true_joint.misses(),
        slack.min()
    );
    assert!(
        p > 1e-6,
        "{} misses of 4000 (p = {p})",
        cov.estimate_joint.misses()
    );
}
