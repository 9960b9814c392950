//! Coverage of the plans (10b) in the §4.4 scenario, on the linear 0.2 s
//! position model (18).
//!
//! A simple closed loop on the linear model, written here, around the
//! crate's per-agent step [`ccmpc::DeploymentAgent::control`]: four agents
//! start at `(±1, ±1)` with estimates drawn from the controller's own
//! `ε(0)` law, each in its quadrant cell (the §4 partition, fixed), whose
//! Chebyshev centre the agent finds at `(±5, ±5)` (checked at every step);
//! the true state follows (2) with `δ ∼ N(Φ μ_d, Σ_δ)`, the measurement
//! `y = C x + γ`, the estimate the predictor (3) with the controller's `L`;
//! the gust `μ_d = [0, 2, 0, 2]` acts for `12 s ≤ t < 20 s`. A step
//! without an optimum would be handled by the agent's default fallback
//! (the shifted last plan) and counted; the symmetric §4 case has none
//! (asserted).
//!
//! At sampled steps the plan `U*(k)` of agent 2 is replayed open loop
//! through (4)–(5) ([`ccmpc::verification::PlanReplay`]): how often every
//! `x̂(k+l)` stays in `V_{i,x}(k)` (the event (10b) promises with
//! probability `P`), per horizon step and jointly, and whether the replayed
//! mean and standard deviation of each constrained row `h_j x̂(k+l)` are
//! those the controller's (7), (15) and (17) assume.
//!
//! Judgements: exact one-sided binomial tests at false alarm `1e-6`;
//! moment checks at 5 standard errors (normal approximation; with 48 rows ×
//! 6 steps the chance of a false alarm is below `2e-4`).

use crate::common::section4::{
    default_moments, paper_controller, paper_setup, plan_replay, rectangle,
};
use crate::common::*;
use ccmpc::controller::{Ccmpc, StepOutcome};
use ccmpc::eq12_cell_constraint::{extend_cell, HorizonCell};
use ccmpc::eq15_disturbance_covariance::constant_mu_Delta;
use ccmpc::prop1_error_covariance::ErrorMoments;
use ccmpc::setup::PositionSetup;
use ccmpc::verification::{BinomialCount, Gaussian, ReplayInput};
use ccmpc::{AgentPolicies, ConvexPolygon, DeploymentAgent};
use nalgebra::{DMatrix, DVector};

const FALSE_ALARM: f64 = 1e-6;
const P: f64 = 0.999;

/// The §4.4 agents: start, quadrant cell and Chebyshev centre (by
/// symmetry, `proofs_tests/geometry_reference.rs`).
/// Start, cell `(H_W, θ)` and centre of one agent.
type Agent = ([f64; 2], (DMatrix<f64>, DVector<f64>), [f64; 2]);

fn agents() -> Vec<Agent> {
    [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]
        .into_iter()
        .map(|[sx, sy]: [f64; 2]| {
            let (x0, x1) = if sx > 0.0 { (0.0, 10.0) } else { (-10.0, 0.0) };
            let (y0, y1) = if sy > 0.0 { (0.0, 10.0) } else { (-10.0, 0.0) };
            ([sx, sy], rectangle(x0, x1, y0, y1), [5.0 * sx, 5.0 * sy])
        })
        .collect()
}

fn mu_d(t: f64) -> DVector<f64> {
    if (12.0..20.0).contains(&(t + 1e-9)) {
        DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0])
    } else {
        DVector::zeros(4)
    }
}

fn inside(H_W: &DMatrix<f64>, theta: &DVector<f64>, x: &DVector<f64>) -> bool {
    let pos = DVector::from_vec(vec![x[0], x[2]]);
    (H_W * pos - theta).iter().all(|v| *v <= 0.0)
}

/// What a closed-loop run counted, over all agents and steps.
#[derive(Debug, Default, Clone)]
struct LoopCounts {
    steps: u64,
    infeasible: u64,
    solver_failed: u64,
    /// `x(k+1) ∈ V(k)` for the true state.
    true_in_cell: BinomialCount,
    /// `x̂(k+1) ∈ V(k)` for the estimate.
    estimate_in_cell: BinomialCount,
    /// Largest distance of agent 2 from its centre in `[10, 12)` s, `[16,
    /// 20)` s and `[26, 30)` s.
    offsets: [f64; 3],
}

/// A plan worth replaying: agent, step, the controller's inputs.
struct Sampled {
    k: usize,
    x_hat: DVector<f64>,
    U: DVector<f64>,
    prev: ErrorMoments,
    mu_d: DVector<f64>,
}

/// One closed-loop run of `steps` steps of 0.2 s from `seed`; plans of
/// agent 2 at the steps in `sample_at` are returned for replay.
fn closed_loop(
    setup: &PositionSetup,
    seed: u64,
    steps: usize,
    sample_at: &[usize],
) -> (LoopCounts, Vec<Sampled>) {
    let mut r = rng(seed);
    let (A, B, C) = (
        setup.plant.model().A(),
        setup.plant.model().B(),
        setup.plant.model().C(),
    );
    let delta = Gaussian::new(DVector::zeros(4), setup.plant.Sigma_delta()).unwrap();
    let gamma = Gaussian::new(DVector::zeros(2), setup.plant.Sigma_gamma()).unwrap();
    let mut counts = LoopCounts::default();
    let mut sampled = Vec::new();
    for (i, (start, (H_W, theta), centre)) in agents().into_iter().enumerate() {
        let mut agent =
            DeploymentAgent::new(paper_controller(setup), AgentPolicies::default()).unwrap();
        let cell = ConvexPolygon::from_halfplanes(&H_W, &theta).unwrap();
        let x_start = DVector::from_vec(vec![start[0], 0.0, start[1], 0.0]);
        // moments_prev at k = 0 is the default Σ_ε(−1) = Σ_δ; ε(0) is drawn
        // from the law the controller then assumes for it.
        assert_eq!(agent.moments(), &default_moments(setup));
        let eps0 = agent
            .controller()
            .advance_moments(agent.moments(), &DVector::zeros(4))
            .unwrap();
        let mut x = x_start.clone();
        let mut x_hat = &x
            - Gaussian::new(eps0.mu_eps().clone(), eps0.Sigma_eps())
                .unwrap()
                .sample(&mut r);
        for k in 0..steps {
            let t = 0.2 * k as f64;
            let md = mu_d(t);
            let prev = agent.moments().clone();
            let step = agent.control(&x_hat, &cell, &md).unwrap();
            let c = step.centre.centre;
            assert!((c[0] - centre[0]).abs() < 1e-9 && (c[1] - centre[1]).abs() < 1e-9);
            counts.steps += 1;
            match &step.report.outcome {
                StepOutcome::Optimal(plan) => {
                    if i == 1 && sample_at.contains(&k) {
                        sampled.push(Sampled {
                            k,
                            x_hat: x_hat.clone(),
                            U: plan.U.clone(),
                            prev,
                            mu_d: md.clone(),
                        });
                    }
                }
                StepOutcome::Infeasible { .. } => counts.infeasible += 1,
                StepOutcome::SolverFailed { .. } => counts.solver_failed += 1,
                StepOutcome::Softened { .. } | StepOutcome::Relaxed { .. } => {
                    unreachable!("the §4 controller neither softens nor relaxes")
                }
            }
            let u = step.u;
            let y = C * &x + gamma.sample(&mut r);
            x_hat = setup
                .plant
                .observer()
                .predict(setup.plant.model(), &x_hat, &u, &y)
                .unwrap();
            x = A * &x + B * &u + delta.sample(&mut r) + setup.plant.model().Phi() * &md;
            counts.true_in_cell.record(inside(&H_W, &theta, &x));
            counts.estimate_in_cell.record(inside(&H_W, &theta, &x_hat));
            if i == 1 {
                let d = ((x[0] - centre[0]).powi(2) + (x[2] - centre[1]).powi(2)).sqrt();
                let t1 = t + 0.2;
                for (w, (a, b)) in [(10.0, 12.0), (16.0, 20.0), (26.0, 30.0)]
                    .iter()
                    .enumerate()
                {
                    if t1 >= *a && t1 < *b {
                        counts.offsets[w] = counts.offsets[w].max(d);
                    }
                }
            }
        }
    }
    (counts, sampled)
}

/// Replays the sampled plans and judges them; returns the joint counts.
fn replay_and_judge(setup: &PositionSetup, sampled: &[Sampled], samples: usize, seed: u64) {
    let replay = plan_replay(setup);
    let ctrl: Ccmpc = paper_controller(setup);
    let (H_W, theta) = agents()[1].1.clone();
    let H = extend_cell(&H_W, setup.plant.model().layout()).unwrap();
    let cell = HorizonCell::new(H, theta.clone(), 10).unwrap();
    let pred = ctrl.prediction();
    let M = cell.disturbance_map(&pred.G_eps, &pred.G_gamma).unwrap();
    let sqrt_alpha = ctrl.alpha().sqrt();
    for (j, s) in sampled.iter().enumerate() {
        // ε(k) as the controller assumes it: one step of Proposition 1 from
        // moments_prev with the step's μ_d (constant over the horizon).
        let eps = ctrl.advance_moments(&s.prev, &s.mu_d).unwrap();
        let mu_delta = ctrl.mu_delta(&s.mu_d).unwrap();
        let mut g = rng(seed + j as u64);
        let cov = replay
            .coverage(
                &ReplayInput {
                    x_hat: &s.x_hat,
                    U: &s.U,
                    H_W: &H_W,
                    theta: &theta,
                    eps: &eps,
                    mu_delta: &mu_delta,
                },
                samples,
                &mut g,
            )
            .unwrap();
        // The controller's moments of the rows h_j x̂(k+l).
        let sigma = ctrl.disturbance().sigma_Xi(s.prev.Sigma_eps()).unwrap();
        let mu_Xi = ctrl
            .disturbance()
            .mu_Xi(s.prev.mu_eps(), &constant_mu_Delta(&mu_delta, 10))
            .unwrap();
        let nominal = cell
            .apply(&DMatrix::from_column_slice(
                40,
                1,
                (&pred.F * &s.x_hat + &pred.G_u * &s.U).as_slice(),
            ))
            .unwrap();
        let mean = DVector::from_column_slice(nominal.as_slice()) + &M * &mu_Xi;
        let sd = DVector::from_fn(M.nrows(), |l, _| {
            (M.row(l) * &sigma * M.row(l).transpose())[(0, 0)].sqrt()
        });
        let N = samples as f64;
        let mut min_slack_sd = f64::INFINITY;
        for l in 0..M.nrows() {
            let se_mean = sd[l] / N.sqrt();
            assert!(
                (cov.row_mean[l] - mean[l]).abs() <= 5.0 * se_mean,
                "k = {}, row {l}: replayed mean {} vs (7)+(15) {}",
                s.k,
                cov.row_mean[l],
                mean[l]
            );
            // sd of a sample sd ≈ σ/√(2N) for Gaussian data.
            assert!(
                (cov.row_std[l] - sd[l]).abs() <= 5.0 * sd[l] / (2.0 * N).sqrt(),
                "k = {}, row {l}: replayed sd {} vs √(M Σ_Ξ Mᵀ) {}",
                s.k,
                cov.row_std[l],
                sd[l]
            );
            min_slack_sd = min_slack_sd.min((theta[l % 4] - mean[l]) / sd[l]);
        }
        // The QP enforced θ − mean ≥ √α σ on every row (up to its tolerance).
        assert!(
            min_slack_sd >= sqrt_alpha * (1.0 - 1e-6),
            "k = {}: {min_slack_sd}",
            s.k
        );
        assert!(cov.estimate_joint.p_value_at_least(P).unwrap() >= FALSE_ALARM);
        let per_step: Vec<String> = cov
            .estimate_per_step
            .iter()
            .map(|c| format!("{}", c.hits))
            .collect();
        eprintln!(
            "k = {:3} (t = {:4.1} s): x̂ joint {}/{}, true joint {}/{}, per step [{}], \
             smallest slack {min_slack_sd:.2} σ (√α = {sqrt_alpha:.2})",
            s.k,
            0.2 * s.k as f64,
            cov.estimate_joint.hits,
            cov.estimate_joint.trials,
            cov.true_joint.hits,
            cov.true_joint.trials,
            per_step.join(", ")
        );
    }
}

fn judge_loop(c: &LoopCounts) {
    eprintln!(
        "{} agent-steps: {} infeasible, {} solver failures; true x(k+1) in V(k): {}/{}; \
         estimate: {}/{}; agent 2 max offset from centre [10, 12) s: {:.3} m, gust [16, 20) s: {:.3} m, \
         after [26, 30) s: {:.3} m",
        c.steps,
        c.infeasible,
        c.solver_failed,
        c.true_in_cell.hits,
        c.true_in_cell.trials,
        c.estimate_in_cell.hits,
        c.estimate_in_cell.trials,
        c.offsets[0],
        c.offsets[1],
        c.offsets[2]
    );
    assert_eq!(c.solver_failed, 0);
    // The symmetric §4 configuration is feasible (docs/errata.md#e9).
    assert_eq!(c.infeasible, 0);
    assert!(c.estimate_in_cell.p_value_at_least(P).unwrap() >= FALSE_ALARM);
    assert!(c.true_in_cell.p_value_at_least(P).unwrap() >= FALSE_ALARM);
    // The gust leaves a static offset (§4.4) that vanishes after it.
    assert!(c.offsets[1] > c.offsets[0] && c.offsets[1] > c.offsets[2]);
}

/// Two seeds of the 30 s scenario (150 steps, four agents), and six plans
/// of agent 2 replayed over 2000 draws each: before the motion settles
/// (0, 1 s), settled (6 s), at the gust's onset (12 s), in it (16 s) and
/// after it (24 s).
#[test]
fn plans_and_closed_loop_of_the_section_4_scenario() {
    let setup = paper_setup();
    let sample_at = [0, 5, 30, 60, 80, 120];
    let mut total = LoopCounts::default();
    for seed in [1, 2] {
        let (c, sampled) = closed_loop(&setup, seed, 150, if seed == 1 { &sample_at } else { &[] });
        if seed == 1 {
            assert_eq!(sampled.len(), sample_at.len());
            replay_and_judge(&setup, &sampled, 2000, 500);
        }
        total.steps += c.steps;
        total.infeasible += c.infeasible;
        total.solver_failed += c.solver_failed;
        for (dst, src) in [
            (&mut total.true_in_cell, c.true_in_cell),
            (&mut total.estimate_in_cell, c.estimate_in_cell),
        ] {
            dst.hits += src.hits;
            dst.trials += src.trials;
        }
        for w in 0..3 {
            total.offsets[w] = total.offsets[w].max(c.offsets[w]);
        }
    }
    judge_loop(&total);
}

/// The long run: 100 seeds of the 30 s scenario, and the six plans of
/// seed 1 replayed over 50 000 draws each. Run with
/// `cargo test --release --test proofs verify_plans:: -- --ignored --nocapture`.
#[test]
#[ignore = "long Monte Carlo; see docs/verification.md"]
fn plans_and_closed_loop_over_many_seeds() {
    let setup = paper_setup();
    let sample_at = [0, 5, 30, 60, 80, 120];
    let mut total = LoopCounts::default();
    for seed in 1..=100 {
        let (c, sampled) = closed_loop(&setup, seed, 150, if seed == 1 { &sample_at } else { &[] });
        if seed == 1 {
            replay_and_judge(&setup, &sampled, 50_000, 9000);
        }
        total.steps += c.steps;
        total.infeasible += c.infeasible;
        total.solver_failed += c.solver_failed;
        total.true_in_cell.hits += c.true_in_cell.hits;
        total.true_in_cell.trials += c.true_in_cell.trials;
        total.estimate_in_cell.hits += c.estimate_in_cell.hits;
        total.estimate_in_cell.trials += c.estimate_in_cell.trials;
        for w in 0..3 {
            total.offsets[w] = total.offsets[w].max(c.offsets[w]);
        }
    }
    judge_loop(&total);
}
