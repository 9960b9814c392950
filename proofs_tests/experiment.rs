//! The §4.4 experiment end to end: the claims of the paper that reproduce
//! are asserted; those that do not are asserted as what is true, and
//! `docs/reproduction.md` puts the two side by side. Golden snapshots pin
//! the four trajectories every 0.2 s for the seeded noisy run and for a
//! noise-free run.

use std::sync::OnceLock;

use crate::common::golden;
use approx::assert_relative_eq;
use ccmpc::experiment::{
    run, write_csv, AppliedInput, QpBackendChoice, RunResult, Scenario, CSV_HEADER,
};
use ccmpc::qp::QpStatus;

fn noisy() -> &'static RunResult {
    static R: OnceLock<RunResult> = OnceLock::new();
    R.get_or_init(|| run(&Scenario::default()).expect("the §4.4 run completes"))
}

fn noise_free() -> &'static RunResult {
    static R: OnceLock<RunResult> = OnceLock::new();
    R.get_or_init(|| {
        let mut s = Scenario::default();
        s.noise.enabled = false;
        run(&s).expect("the noise-free run completes")
    })
}

/// The four trajectories every 0.2 s: positions to the millimetre and
/// velocities to the millimetre per second, with each QP's status.
///
/// Why a millimetre: the same run solved by the two independent QP back ends
/// (clarabel's interior point at 1e-8, the active-set method to rounding)
/// differs by at most about 1e-6 m over the 30 s (`back_ends_give_the_same_trajectories`
/// below, and `cargo run --release --example compare_backends`), so
/// floating-point differences between machines, which are far smaller than
/// a solver's tolerance, cannot move a value across a millimetre boundary
/// except by a rare coincidence; and a millimetre is far below every effect
/// the paper discusses (centimetre noise, decimetre offsets).
fn table(r: &RunResult) -> String {
    let mut out = String::from("t agent x vx y vy status\n");
    for row in &r.rows {
        out.push_str(&format!(
            "{:.1} {} {:.3} {:.3} {:.3} {:.3} {}\n",
            row.t,
            row.agent + 1,
            row.state[0],
            row.state[1],
            row.state[2],
            row.state[3],
            row.status
        ));
    }
    out
}

#[test]
fn golden_trajectories_of_the_seeded_noisy_run() {
    golden().bind(|| insta::assert_snapshot!("four_uav_noisy_seed2020", table(noisy())));
}

#[test]
fn golden_trajectories_of_the_noise_free_run() {
    golden().bind(|| insta::assert_snapshot!("four_uav_noise_free", table(noise_free())));
}

/// §4.4 by symmetry: at t = 0 the cells are the four quadrants, the centres
/// (±5, ±5) and the radii 5 m.
#[test]
fn the_start_is_the_four_quadrants() {
    for row in noisy().rows.iter().filter(|r| r.t == 0.0) {
        let s = Scenario::default().agents[row.agent].position;
        assert_relative_eq!(row.centre[0], 5.0 * s[0].signum(), epsilon = 1e-9);
        assert_relative_eq!(row.centre[1], 5.0 * s[1].signum(), epsilon = 1e-9);
        assert_relative_eq!(row.radius, 5.0, epsilon = 1e-9);
    }
}

/// "the distance between the real position of agent 2 and c₂ is close to
/// 0 m after 2 s": agent 2 (index 1) is within 0.4 m of its centre at
/// t = 2 s in both runs and first within 0.1 m by 3.3 s (the noise-free
/// response overshoots to 0.44 m at 2.4 s, see docs/reproduction.md).
#[test]
fn agent_2_reaches_its_centre_in_about_two_seconds() {
    for r in [noisy(), noise_free()] {
        let at2 = r
            .rows
            .iter()
            .find(|row| row.agent == 1 && (row.t - 2.0).abs() < 1e-9)
            .unwrap();
        let d = (at2.state[0] - at2.centre[0]).hypot(at2.state[2] - at2.centre[1]);
        assert!(d < 0.4, "distance at 2 s: {d}");
        let first = r.summary.per_agent[1].first_within_0_1.unwrap();
        assert!(first <= 3.3, "first within 0.1 m at {first} s");
    }
}

/// "a static error appears while the system is perturbed. Without
/// perturbation, the agent converges back": every agent's mean offset over
/// the second half of the gust exceeds 0.3 m, and after the gust the
/// distance falls below half of it. The offset points *against* the wind
/// (`docs/errata.md#e14`; `docs/reproduction.md` explains why).
#[test]
fn a_static_offset_appears_during_the_gust_and_shrinks_after_it() {
    for r in [noisy(), noise_free()] {
        for a in &r.summary.per_agent {
            let off = a.gust_offset_norm.unwrap();
            assert!(off > 0.3, "agent {}: offset {off}", a.agent + 1);
            let rec = a.recovered_distance.unwrap();
            assert!(
                rec < 0.5 * off,
                "agent {}: {rec} after the gust vs {off} during it",
                a.agent + 1
            );
            let o = a.gust_offset.unwrap();
            assert!(
                o[0] + o[1] < 0.0,
                "agent {}: offset {o:?} is not against the wind (+x, +y)",
                a.agent + 1
            );
        }
    }
}

/// "‖ε₂(k)‖₂ < 6·10⁻³" does not reproduce (`docs/errata.md#e15`): with the stated
/// noise the 1 ms observer's error is of the order of the measurement noise.
/// What is true: its RMS equals the observer's own theoretical steady-state
/// value (Stein equation) within 5 %, and its maximum exceeds the paper's
/// bound. Without noise the bound holds.
#[test]
fn estimation_error_matches_the_observer_theory_not_the_papers_bound() {
    let s = &noisy().summary;
    let theory = s.fast_observer_theoretical_rms_error;
    for a in &s.per_agent {
        assert_relative_eq!(a.rms_estimation_error, theory, max_relative = 0.05);
        assert!(a.max_estimation_error > ccmpc::paper::ESTIMATION_ERROR_CLAIM);
    }
    for a in &noise_free().summary.per_agent {
        assert!(
            a.max_estimation_error < 6e-3,
            "noise-free error {}",
            a.max_estimation_error
        );
    }
}

/// Constraint (10b) is on the estimate; whether a *true* position leaves its
/// cell is separate (`docs/errata.md#e16`). In both runs it never does, and the
/// agents never come closer than 1.9 m.
#[test]
fn no_true_position_leaves_its_cell_and_agents_stay_apart() {
    for r in [noisy(), noise_free()] {
        assert_eq!(r.summary.inner_steps_outside_cell, 0);
        assert!(r.summary.min_inter_agent_distance > 1.9);
    }
}

/// Infeasible QPs happen (`docs/errata.md#e9`) and are counted, never hidden:
/// the count in the summary is the number of rows with that status, and
/// every such row applied a fallback, not an optimum.
#[test]
fn infeasible_steps_are_counted_and_handled() {
    for r in [noisy(), noise_free()] {
        let rows = r
            .rows
            .iter()
            .filter(|row| row.status.is_infeasible())
            .count();
        assert_eq!(r.summary.infeasible_steps, rows);
        for row in r.rows.iter().filter(|row| row.status != QpStatus::Solved) {
            assert_ne!(row.applied, AppliedInput::Optimal);
        }
    }
}

/// The centre route `centre_lp = "enumeration"` (an extension for speed)
/// against clarabel's LP, both on the active set, in closed loop. The
/// seeded §4.4 run: the same trajectories to `1e-8` m (measured `6.7e-11`)
/// and the same outcomes. The noise-free run is identical before the gust;
/// after it the four cells are nearly rectangular, the midpoint of their
/// segment of centres is ill-conditioned, and the `1e-12`-level difference
/// of the two routes' radii grows to `9.8e-5` m (measured): still below the
/// snapshots' millimetre, with the same outcomes
/// (`docs/performance.md#centre-route`).
#[test]
fn the_centre_routes_give_the_same_closed_loop() {
    let compare = |noise: bool, duration: f64| {
        let mut s = Scenario::default();
        s.noise.enabled = noise;
        s.timing.duration = duration;
        s.controller.qp_backend = QpBackendChoice::ActiveSet;
        let lp = run(&s).unwrap();
        s.controller.centre_lp = ccmpc::CentreRoute::Enumeration;
        let enumerated = run(&s).unwrap();
        assert_eq!(
            enumerated.summary.centre_lp,
            ccmpc::CentreRoute::Enumeration
        );
        let (mut before, mut after) = (0.0f64, 0.0f64);
        for (a, b) in lp.rows.iter().zip(&enumerated.rows) {
            let d = (a.state[0] - b.state[0])
                .abs()
                .max((a.state[2] - b.state[2]).abs());
            if a.t < s.gust.start {
                before = before.max(d);
            } else {
                after = after.max(d);
            }
            assert_eq!(a.label, b.label, "t = {}", a.t);
        }
        (before, after)
    };
    let (before, after) = compare(true, 30.0);
    assert!(before.max(after) <= 1e-8, "seeded: {before:e}, {after:e}");
    let (before, after) = compare(false, 16.0);
    assert!(before <= 1e-12, "noise-free before the gust: {before:e}");
    assert!(after < 1e-3, "noise-free after the gust: {after:e}");
}

/// The two QP back ends give the same closed loop to 1e-5 m (measured
/// about 1e-6 m): the justification of the snapshots' millimetre.
#[test]
fn back_ends_give_the_same_trajectories() {
    let mut s = Scenario::default();
    s.noise.enabled = false;
    s.timing.duration = 16.0;
    s.controller.qp_backend = QpBackendChoice::ActiveSet;
    let other = run(&s).unwrap();
    for (a, b) in noise_free().rows.iter().zip(other.rows.iter()) {
        assert!(
            (a.state[0] - b.state[0]).abs() < 1e-5 && (a.state[2] - b.state[2]).abs() < 1e-5,
            "t = {}",
            a.t
        );
        assert_eq!(a.status, b.status);
    }
}

/// The seven-agent scenario runs to its end: every step of every agent is
/// recorded and every infeasible step is counted.
#[test]
fn the_seven_agent_hexagon_runs_to_its_end() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/hexagon7.toml"
    ))
    .unwrap();
    let s = Scenario::from_toml(&text).unwrap();
    let r = run(&s).unwrap();
    assert_eq!(r.rows.len(), 7 * 150);
    let infeasible = r
        .rows
        .iter()
        .filter(|row| row.status.is_infeasible())
        .count();
    assert_eq!(r.summary.infeasible_steps, infeasible);
    let total: usize = r.summary.status_counts.values().sum();
    assert_eq!(total, 7 * 150);
    assert_eq!(r.summary.inner_steps_outside_cell, 0);
}

/// The shipped `scenarios/paper.toml` is §4.4 exactly, i.e.
/// `Scenario::default()`.
#[test]
fn the_shipped_paper_scenario_is_the_default() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/paper.toml"))
            .unwrap();
    assert_eq!(Scenario::from_toml(&text).unwrap(), Scenario::default());
}

#[test]
fn the_csv_has_the_specified_header_and_one_row_per_agent_per_step() {
    let mut buf = Vec::new();
    write_csv(&noisy().rows, &mut buf).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,agent,x,vx,y,vy,z,x_hat,vx_hat,y_hat,vy_hat,cx,cy,radius,status,solve_us"
    );
    assert_eq!(CSV_HEADER.split(',').count(), 16);
    assert_eq!(lines.count(), 4 * 150);
}

/// The §4.4 run on the quadrotor over many seeds,
/// counting true positions outside their cells and infeasible QPs. Long:
/// `cargo test --release --test proofs experiment:: -- --ignored --nocapture`.
/// The chance constraint acts on the estimate (`docs/errata.md#e16`), so a true
/// position *can* leave its cell: on seeds 1000–1019 one run (seed 1017)
/// had 487 of its 120 000 agent-inner-steps outside (docs/verification.md).
/// The test asserts that every run completes and that the per-agent counts
/// add up; the counts are printed.
#[test]
#[ignore = "long: 20 full closed-loop runs"]
fn quadrotor_closed_loop_over_many_seeds() {
    let (mut outside, mut infeasible, mut steps, mut worst) = (0, 0, 0, 0.0_f64);
    for seed in 0..20 {
        let mut s = Scenario::default();
        s.noise.seed = 1000 + seed;
        s.controller.qp_backend = QpBackendChoice::ActiveSet;
        let r = run(&s).unwrap();
        let per_agent: usize = r
            .summary
            .per_agent
            .iter()
            .map(|a| a.inner_steps_outside_cell)
            .sum();
        assert_eq!(per_agent, r.summary.inner_steps_outside_cell);
        assert_eq!(r.rows.len(), 600);
        worst = r
            .summary
            .per_agent
            .iter()
            .map(|a| a.max_cell_violation)
            .fold(worst, f64::max);
        outside += r.summary.inner_steps_outside_cell;
        infeasible += r.summary.infeasible_steps;
        steps += r.rows.len();
        println!(
            "seed {}: infeasible {} of {}, inner steps outside a cell {}, min distance {:.3} m",
            s.noise.seed,
            r.summary.infeasible_steps,
            r.rows.len(),
            r.summary.inner_steps_outside_cell,
            r.summary.min_inter_agent_distance
        );
    }
    println!(
        "total: infeasible {infeasible} of {steps} QPs, agent-inner-steps outside a cell {outside} of {}, largest distance outside {worst:.4} m",
        20 * 4 * 30_000
    );
}

/// The promise of (10b) on the nonlinear run itself: at sampled outer steps of
/// the seeded §4.4 run before the gust (`2 ≤ t < 12` s, where `μ_ε = 0`
/// and `Σ_ε` has converged to its Stein fixed point), the plan `U*(k)` is
/// replayed open loop through the prediction model (5) over 2000 draws of
/// `ε(k)`, `δ`, `γ` (`verification::PlanReplay`), and every predicted
/// estimate `x̂(k+l)`, `l = 1 … N_p`, must stay in the cell the plan was
/// made for, jointly, with frequency at least `P = 0.999`: judged by the
/// one-sided binomial test at false-alarm rate 1e-6 (so a pass is not
/// luck, and a false failure has probability below 1e-6 per sampled step).
#[test]
fn plans_of_the_nonlinear_run_keep_their_promise_in_the_prediction_model() {
    use crate::common::section4::{paper_setup, plan_replay};
    use ccmpc::geometry::ConvexPolygon;
    use ccmpc::prop1_error_covariance::ErrorMoments;
    use ccmpc::verification::ReplayInput;
    use nalgebra::DVector;
    use rand::SeedableRng;

    let setup = paper_setup();
    let replay = plan_replay(&setup);
    let Sigma_eps = setup.plant.steady_state_error_covariance().unwrap();
    let eps = ErrorMoments::new(Sigma_eps, DVector::zeros(4)).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(44);
    let mut replayed = 0;
    for row in noisy()
        .rows
        .iter()
        .filter(|r| r.t >= 2.0 && r.t < 12.0)
        .step_by(7)
    {
        let Some(plan) = &row.plan else { continue };
        let (H_W, theta) = ConvexPolygon::from_vertices(row.cell.clone())
            .unwrap()
            .halfplanes();
        let input = ReplayInput {
            x_hat: &DVector::from_column_slice(&row.x_hat),
            U: &DVector::from_column_slice(plan),
            H_W: &H_W,
            theta: &theta,
            eps: &eps,
            mu_delta: &DVector::zeros(4),
        };
        let c = replay.coverage(&input, 2000, &mut rng).unwrap();
        let p = c.estimate_joint.p_value_at_least(0.999).unwrap();
        assert!(
            p > 1e-6,
            "t = {}, agent {}: {}/{} joint, p = {p:e}",
            row.t,
            row.agent + 1,
            c.estimate_joint.hits,
            c.estimate_joint.trials
        );
        replayed += 1;
    }
    assert!(replayed >= 20, "only {replayed} plans replayed");
}

/// The vehicles' inner loops run in parallel between two rounds (each
/// draws from its own stream of the seeded generator) and the rounds' agents
/// too: a noisy seven-agent run on one thread and on two gives the same
/// rows and summary, bit for bit, apart from the wall times.
#[test]
fn results_do_not_depend_on_the_thread_count() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/hexagon7.toml"
    ))
    .unwrap();
    let mut s = Scenario::from_toml(&text).unwrap();
    s.timing.duration = 2.0;
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut r = pool.install(|| run(&s)).unwrap();
        r.summary.wall_time_s = 0.0;
        for row in &mut r.rows {
            row.solve_us = 0.0;
        }
        r
    };
    let (one, two) = (on(1), on(2));
    assert_eq!(one.rows, two.rows);
    assert_eq!(one.fine, two.fine);
    assert_eq!(
        serde_json::to_string(&one.summary).unwrap(),
        serde_json::to_string(&two.summary).unwrap()
    );
    assert!(one.summary.min_inter_agent_distance.is_finite());
}
