//! The recursive safeguard (extension beyond the paper, `docs/safety.md`):
//! recursive feasibility in closed loop on the linear model, the shifted
//! plan's feasibility (the property Theorem 1 rests on), and the §4 run.

use ccmpc::experiment::{run, Scenario};
use ccmpc::ext_safeguard::{Safeguard, SafeguardCase};
use ccmpc::ext_tightening::Tightening;
use ccmpc::nalgebra::DVector;
use ccmpc::{
    CcmpcSettings, ConvexPolygon, DeploymentAgent, Fleet, PositionSetup, SelectedBackend,
    StepOutcome,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::common::geometry::{random_point, random_region};
use crate::common::proptest_config;

/// A fleet of §4 agents with the safeguard and `tightening` in `region`,
/// on clarabel (whose relaxed steps take the LP) or the active-set back end
/// (whose relaxed steps bisect).
fn fleet_on(
    region: &ConvexPolygon,
    n: usize,
    tightening: Tightening,
    active_set: bool,
) -> Fleet<SelectedBackend> {
    fleet_with_radius(region, n, tightening, active_set, 0.0)
}

/// [`fleet_on`] with the safety radius `r`.
fn fleet_with_radius(
    region: &ConvexPolygon,
    n: usize,
    tightening: Tightening,
    active_set: bool,
    r: f64,
) -> Fleet<SelectedBackend> {
    let setup = PositionSetup::paper_prediction().unwrap();
    let settings = CcmpcSettings::default()
        .with_tightening(tightening)
        .with_safeguard(Safeguard::Recursive, r);
    let backend = if active_set {
        SelectedBackend::ActiveSet(Box::default())
    } else {
        SelectedBackend::Clarabel(ccmpc::ClarabelBackend::default())
    };
    let ctrl = setup.controller_with_backend(settings, backend).unwrap();
    let agent = DeploymentAgent::new(ctrl, ccmpc::AgentPolicies::default()).unwrap();
    Fleet::new(region.clone(), vec![agent; n]).unwrap()
}

/// [`fleet_on`] clarabel.
fn fleet(region: &ConvexPolygon, n: usize, tightening: Tightening) -> Fleet<SelectedBackend> {
    fleet_on(region, n, tightening, false)
}

fn normal(rng: &mut ChaCha8Rng, n: usize) -> DVector<f64> {
    DVector::from_fn(n, |_, _| StandardNormal.sample(rng))
}

/// What a closed loop on the linear model recorded, round by round.
struct Loop {
    /// Per round, per agent: its safeguard case and `λ = κ_k / κ`.
    rounds: Vec<Vec<(SafeguardCase, f64)>>,
    /// Per round whose predecessor every agent solved with the full
    /// back-off: the largest violation, over the agents, of the round's
    /// full-back-off problem by the agent's previous plan shifted by one
    /// step and extended at rest (the candidate of Theorem 1), and of its
    /// terminal rest.
    shifted_violation: Vec<f64>,
}

/// `steps` rounds of `fleet` on the linear prediction model with the §4
/// noise (the plant is the controller's own model and observer: (A1) of
/// docs/safety.md), from the true states `x0` (estimates equal to them).
fn closed_loop(
    fleet: &mut Fleet<SelectedBackend>,
    x0: &[DVector<f64>],
    steps: usize,
    seed: u64,
) -> Loop {
    let setup = PositionSetup::paper_prediction().unwrap();
    let (model, obs) = (setup.plant.model(), setup.plant.observer());
    let chol_d = setup.plant.Sigma_delta().clone().cholesky().unwrap().l();
    let chol_g = setup.plant.Sigma_gamma().clone().cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x: Vec<DVector<f64>> = x0.to_vec();
    let mut x_hat = x.clone();
    let mu_d = DVector::zeros(4);
    let mut out = Loop {
        rounds: Vec::new(),
        shifted_violation: Vec::new(),
    };
    let mut prev_full: Option<Vec<DVector<f64>>> = None;
    for _ in 0..steps {
        // The nominal states the round will use (z(k) = x̂(0) at the start).
        let z: Vec<DVector<f64>> = fleet
            .agents()
            .iter()
            .zip(&x_hat)
            .map(|(a, xh)| a.nominal().map_or_else(|| xh.clone(), |n| n.z.clone()))
            .collect();
        let round = fleet.round(&x_hat, &mu_d).unwrap();
        let mut cases = Vec::new();
        let mut plans = Vec::new();
        let mut worst: f64 = 0.0;
        for (i, step) in round.steps.iter().enumerate() {
            let sg = step.report.safeguard.as_ref().unwrap_or_else(|| {
                panic!(
                    "agent {i}: no safeguard report, outcome {}",
                    step.report.outcome.label()
                )
            });
            cases.push((sg.case, sg.kappa / sg.kappa_full));
            plans.push(step.plan().map(|p| p.U.clone()));
            if let Some(prev) = &prev_full {
                let ctrl = fleet.agents()[i].controller();
                let g = ctrl.safeguard_model().unwrap();
                let (mN, m) = (prev[i].len(), 2);
                let mut V = DVector::zeros(mN);
                V.rows_mut(0, mN - m).copy_from(&prev[i].rows(m, mN - m));
                let Vp = &g.S * &z[i];
                // w by least squares (N has full column rank); the shifted
                // plan is one only if it is reproduced exactly.
                let NtN = g.N.transpose() * &g.N;
                let w = NtN
                    .cholesky()
                    .unwrap()
                    .solve(&(g.N.transpose() * (&V - &Vp)));
                // The shifted plan is at rest at the end: in S z + range N.
                worst = worst.max((&Vp + &g.N * &w - &V).amax());
                let qp = ctrl.last_qp();
                let excess = &qp.G * &w - &qp.h;
                worst = worst.max(excess.max());
            }
        }
        if prev_full.is_some() {
            out.shifted_violation.push(worst);
        }
        prev_full = cases
            .iter()
            .all(|c| c.0 == SafeguardCase::Full)
            .then(|| plans.iter().map(|p| p.clone().unwrap()).collect());
        out.rounds.push(cases);
        for (i, step) in round.steps.iter().enumerate() {
            let y = model.C() * &x[i] + &chol_g * normal(&mut rng, 2);
            x_hat[i] = obs.predict(model, &x_hat[i], &step.u, &y).unwrap();
            x[i] = model.A() * &x[i] + model.B() * &step.u + &chol_d * normal(&mut rng, 4);
        }
    }
    out
}

/// A random fleet in a random convex region: `n` agents at rest, at least
/// `gap` apart, with agent 1 placed `gap` from agent 0 where it fits; and,
/// with `moving`, agent 0 moving towards its nearest facet at the speed its
/// largest braking acceleration (80 % of `g tan(30°)`'s linearisation
/// `g u_max`) can stop in the distance left.
fn random_fleet(
    seed: u64,
    n: usize,
    vertices: usize,
    gap: f64,
    moving: bool,
) -> (ConvexPolygon, Vec<DVector<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    loop {
        let w = random_region(&mut rng, vertices);
        if w.area() < 8.0 * n as f64 {
            continue;
        }
        let mut pts: Vec<[f64; 2]> = Vec::new();
        let mut tries = 0;
        while pts.len() < n && tries < 10_000 {
            tries += 1;
            let p = if pts.len() == 1 {
                let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                [pts[0][0] + gap * a.cos(), pts[0][1] + gap * a.sin()]
            } else {
                random_point(&mut rng, &w, 0.3)
            };
            let fits = w.contains(p, -0.3)
                && pts
                    .iter()
                    .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= gap - 1e-9);
            if fits {
                pts.push(p);
            }
        }
        if pts.len() < n {
            continue;
        }
        let mut x0: Vec<DVector<f64>> = pts
            .iter()
            .map(|p| DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]))
            .collect();
        if moving {
            // The nearest facet of agent 0 and the distance to it.
            let p = pts[0];
            let (j, d) = w
                .normals()
                .iter()
                .zip(w.offsets())
                .map(|(h, o)| o - (h[0] * p[0] + h[1] * p[1]))
                .enumerate()
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
            let h = w.normals()[j];
            let a_max = 0.8 * 9.81 * std::f64::consts::FRAC_PI_6;
            let v = (2.0 * a_max * (d - 0.2).max(0.0)).sqrt().min(5.0);
            x0[0][1] = v * h[0];
            x0[0][3] = v * h[1];
        }
        return (w, x0);
    }
}

/// Checks Theorem 1 of docs/safety.md on one closed loop: from the first
/// round that no agent softened, no step is softened or fails; the fleet's
/// smallest `λ` never decreases; a round solved in full by every agent is
/// followed only by such rounds; and the previous plan shifted satisfies
/// every full-back-off row (to the solver's accuracy).
fn check_theorem_1(l: &Loop) -> Result<(), TestCaseError> {
    let first = l
        .rounds
        .iter()
        .position(|r| r.iter().all(|c| c.0 != SafeguardCase::Softened));
    let Some(first) = first else {
        return Err(TestCaseError::fail("every round has a softened step"));
    };
    let mut min_prev = 0.0;
    let mut all_full = false;
    for (k, r) in l.rounds.iter().enumerate().skip(first) {
        prop_assert!(
            r.iter().all(|c| c.0 != SafeguardCase::Softened),
            "round {k}: {r:?}"
        );
        let min = r.iter().map(|c| c.1).fold(f64::INFINITY, f64::min);
        prop_assert!(
            min >= min_prev - 1e-5,
            "round {k}: λ {min} after {min_prev}"
        );
        min_prev = min;
        let full = r.iter().all(|c| c.0 == SafeguardCase::Full);
        prop_assert!(
            full || !all_full,
            "round {k} relaxed after a round in full: {r:?}"
        );
        all_full |= full;
    }
    for (k, v) in l.shifted_violation.iter().enumerate() {
        prop_assert!(*v < 1e-6, "shifted plan {k}: violation {v:e}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(proptest_config(24, 0x5afe_0001))]

    /// Recursive feasibility on the linear model (Theorem 1): random fleets
    /// of 2 to 6 agents at rest in random convex regions, two of them 1 m
    /// apart, 25 rounds with the §4 noise, on either back end: the first
    /// round has a plan
    /// (agents at rest can always hold still without back-off), and
    /// Theorem 1's consequences hold (`check_theorem_1`).
    #[test]
    fn the_safeguarded_problem_stays_feasible_in_closed_loop(
        seed in any::<u64>(),
        n in 2usize..=6,
        vertices in 3usize..=8,
        bonferroni in any::<bool>(),
        active_set in any::<bool>(),
    ) {
        let (w, x0) = random_fleet(seed, n, vertices, 1.0, false);
        let tightening = if bonferroni { Tightening::Bonferroni } else { Tightening::Paper };
        let mut f = fleet_on(&w, n, tightening, active_set);
        let l = closed_loop(&mut f, &x0, 25, seed ^ 1);
        prop_assert!(l.rounds[0].iter().all(|c| c.0 != SafeguardCase::Softened), "{:?}", l.rounds[0]);
        check_theorem_1(&l)?;
    }

    /// The same with agent 0 moving towards its nearest facet as fast as
    /// 80 % of the input bound can stop it: the first round may need the
    /// back-off relaxed, never more.
    #[test]
    fn an_agent_braking_towards_a_facet_keeps_a_plan(
        seed in any::<u64>(),
        n in 1usize..=4,
        vertices in 3usize..=6,
    ) {
        let (w, x0) = random_fleet(seed, n, vertices, 2.0, true);
        let mut f = fleet(&w, n, Tightening::Bonferroni);
        let l = closed_loop(&mut f, &x0, 20, seed ^ 2);
        check_theorem_1(&l)?;
    }
}

/// The runs of the safeguarded scenario `guarded` and of `base` (the same
/// without it), after checking that every step of `guarded` applied the
/// optimum of a problem with one (solved in full or relaxed, no fallback or
/// softened step) and that no true position left its first-step cell at
/// any 1 ms step.
fn with_and_without(
    guarded: &Scenario,
    base: &Scenario,
) -> (ccmpc::experiment::Summary, ccmpc::experiment::Summary) {
    let with = run(guarded).unwrap().summary;
    let without = run(base).unwrap().summary;
    let fallbacks: usize = with
        .per_agent
        .iter()
        .map(|a| a.shifted_plan_steps + a.clipped_unconstrained_steps + a.softened_steps)
        .sum();
    assert_eq!(fallbacks, 0, "{:?}", with.status_counts);
    assert!(
        with.status_counts
            .keys()
            .all(|k| k == "solved" || k == "relaxed"),
        "{:?}",
        with.status_counts
    );
    assert_eq!(with.inner_steps_outside_cell, 0);
    (with, without)
}

/// The §4.4 run (nonlinear quadrotors, 1 ms observers, the gust) with
/// `tightening = "bonferroni"` and the safeguard
/// (`scenarios/paper_recursive.toml`): every step has a plan
/// (solved in full or relaxed, never a fallback), no true position leaves
/// its first-step cell of the plans at any 1 ms step, and the gust offset
/// is below that of the same run without the safeguard (docs/safety.md).
#[test]
fn the_section_4_run_with_the_safeguard_never_falls_back() {
    let toml = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper_recursive.toml"
    ))
    .unwrap();
    let guarded = Scenario::from_toml(&toml).unwrap();
    assert_eq!(guarded.controller.safeguard, Safeguard::Recursive);
    assert_eq!(guarded.controller.tightening, Tightening::Bonferroni);
    let mut base = guarded.clone();
    base.controller.safeguard = Safeguard::None;
    let (with, without) = with_and_without(&guarded, &base);
    for (a, b) in with.per_agent.iter().zip(&without.per_agent) {
        let (g, h) = (a.gust_offset_norm.unwrap(), b.gust_offset_norm.unwrap());
        assert!(
            g < h,
            "agent {}: gust offset {g} with the safeguard, {h} without",
            a.agent
        );
    }
}

/// The §4.4 run under `disturbance = "estimated"` (`scenarios/paper_estimated.toml`,
/// the paper's tightening) with the safeguard, which takes the estimate's
/// `d̂` for the disturbance mean (`docs/safety.md#under-estimated`): every
/// step solved in full or relaxed, no true position outside its first-step
/// cell at any 1 ms step, and every agent's gust offset below 0.2 m (the
/// paper's own is 0.57–0.70 m, docs/reproduction.md) and at most 0.05 m
/// above that of the same run without the safeguard.
#[test]
fn the_section_4_run_under_estimated_with_the_safeguard_never_falls_back() {
    let toml = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/paper_estimated.toml"
    ))
    .unwrap();
    let base = Scenario::from_toml(&toml).unwrap();
    let mut guarded = base.clone();
    guarded.controller.safeguard = Safeguard::Recursive;
    let (with, without) = with_and_without(&guarded, &base);
    for (a, b) in with.per_agent.iter().zip(&without.per_agent) {
        let (g, h) = (a.gust_offset_norm.unwrap(), b.gust_offset_norm.unwrap());
        assert!(
            g < 0.2 && g < h + 0.05,
            "agent {}: gust offset {g} with the safeguard, {h} without",
            a.agent
        );
    }
}

/// The default scenario has no safeguard, and its steps report none.
#[test]
fn the_default_run_has_no_safeguard() {
    assert_eq!(Scenario::default().controller.safeguard, Safeguard::None);
    assert_eq!(CcmpcSettings::default().safeguard, Safeguard::None);
    let mut agent = DeploymentAgent::paper().unwrap();
    let cell = ConvexPolygon::rectangle(0.0, 10.0, -10.0, 0.0).unwrap();
    let step = agent
        .control(
            &DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]),
            &cell,
            &DVector::zeros(4),
        )
        .unwrap();
    assert!(step.report.safeguard.is_none() && step.safe_cell.is_none());
    assert!(matches!(step.report.outcome, StepOutcome::Optimal(_)));
    // A step of the safeguard asked of a controller without it is refused,
    // in words.
    let e = agent
        .control_recursive(
            &DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]),
            &cell,
            &cell,
            &vec![Vec::new(); 10],
            1,
            &DVector::zeros(4),
        )
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("needs a controller with safeguard = \"recursive\""),
        "{e}"
    );
}

/// The §4 fleet on the linear model with `bonferroni`: every round is
/// solved in full, so the shifted-plan check of Theorem 1 runs at every
/// round after the first (the property test above is not vacuous), and the
/// shifted plan meets every row to the solver's accuracy.
#[test]
fn the_shifted_plan_meets_every_row_of_the_next_step() {
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let x0: Vec<DVector<f64>> = [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]]
        .iter()
        .map(|p| DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]))
        .collect();
    let mut f = fleet(&w, 4, Tightening::Bonferroni);
    let l = closed_loop(&mut f, &x0, 30, 2020);
    assert!(l
        .rounds
        .iter()
        .flatten()
        .all(|c| c.0 == SafeguardCase::Full));
    assert_eq!(l.shifted_violation.len(), 29);
    let worst = l.shifted_violation.iter().copied().fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst:e}");
}

/// The corollary of docs/safety.md: two agents 8 m apart in a 10 m square,
/// whose Chebyshev centres `(±2.5, 0)` are 5 m apart, with the safety
/// radius `r = 2.9` (`2 r = 5.8` m: the radius binds before they reach
/// their centres), 40 rounds on the linear model with noise: no step is
/// softened, the agents close in (to below 7 m), and their true positions
/// are at least `2 r` apart at every sample (without the radius the same
/// run comes to 5.57 m).
#[test]
fn a_safety_radius_keeps_the_agents_apart() {
    let w = ConvexPolygon::rectangle(-5.0, 5.0, -5.0, 5.0).unwrap();
    let x0: Vec<DVector<f64>> = [[-4.0, 0.0], [4.0, 0.0]]
        .iter()
        .map(|p| DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]))
        .collect();
    let r = 2.9;
    let mut f = fleet_with_radius(&w, 2, Tightening::Bonferroni, false, r);
    let setup = PositionSetup::paper_prediction().unwrap();
    let (model, obs) = (setup.plant.model(), setup.plant.observer());
    let chol_d = setup.plant.Sigma_delta().clone().cholesky().unwrap().l();
    let chol_g = setup.plant.Sigma_gamma().clone().cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (mut x, mut x_hat) = (x0.clone(), x0);
    let mut closest = f64::INFINITY;
    for k in 0..40 {
        let round = f.round(&x_hat, &DVector::zeros(4)).unwrap();
        for step in &round.steps {
            let sg = step.report.safeguard.as_ref().unwrap();
            assert_ne!(sg.case, SafeguardCase::Softened, "round {k}");
        }
        for (i, step) in round.steps.iter().enumerate() {
            let y = model.C() * &x[i] + &chol_g * normal(&mut rng, 2);
            x_hat[i] = obs.predict(model, &x_hat[i], &step.u, &y).unwrap();
            x[i] = model.A() * &x[i] + model.B() * &step.u + &chol_d * normal(&mut rng, 4);
        }
        closest = closest.min((x[0][0] - x[1][0]).hypot(x[0][2] - x[1][2]));
    }
    assert!(closest >= 2.0 * r && closest < 7.0, "{closest}");
}

/// One agent on the linear model (its own observer, (A1)), driven by
/// `Ccmpc::step_recursive` towards `target` in `W = [−10, 10]²` under the
/// constant mean `mu_d`, for `steps` steps from rest at the origin: per
/// step, the true position minus the nominal one, the mean the controller
/// tracks for it (`μ_e + b`, its `d`), and the true position.
fn single_agent(
    tightening: Tightening,
    P: f64,
    (start, target): ([f64; 2], [f64; 2]),
    mu_d: &DVector<f64>,
    steps: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<([f64; 2], [f64; 2], [f64; 2])> {
    use ccmpc::controller::RecursiveInput;
    use ccmpc::eq10_problem::ObjectivePoint;
    use ccmpc::ext_safeguard::{BiasModel, NominalState};
    let setup = PositionSetup::paper_prediction().unwrap();
    let settings = CcmpcSettings::default()
        .with_tightening(tightening)
        .with_probability(P)
        .with_safeguard(Safeguard::Recursive, 0.0);
    let mut ctrl = setup.controller(settings).unwrap();
    let plant = setup.plant.clone();
    let (model, obs) = (plant.model(), plant.observer());
    let chol_d = plant.Sigma_delta().clone().cholesky().unwrap().l();
    let chol_g = plant.Sigma_gamma().clone().cholesky().unwrap().l();
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let bias = BiasModel {
        Phi: obs.A_L().clone(),
        b_ss: plant.steady_state_bias_map().unwrap() * mu_d,
    };
    let objective = ObjectivePoint {
        x0: DVector::from_vec(vec![target[0], 0.0, target[1], 0.0]),
        u0: DVector::zeros(2),
    };
    let moments = plant.initial_moments().unwrap();
    let mut x = DVector::from_vec(vec![start[0], 0.0, start[1], 0.0]);
    let mut x_hat = x.clone();
    let mut nominal = NominalState::start(&x_hat);
    let mut reference = vec![start; 10];
    let none = vec![Vec::new(); 10];
    let mut out = Vec::with_capacity(steps);
    for _ in 0..steps {
        let report = ctrl
            .step_recursive(&RecursiveInput {
                x_hat: &x_hat,
                nominal: &nominal,
                region: &w,
                reference: &reference,
                neighbours: &none,
                n_agents: 1,
                objective: &objective,
                mu_d,
                bias: &bias,
                moments_prev: &moments,
            })
            .unwrap();
        let sg = report.safeguard.clone().unwrap();
        assert!(!sg.input_clipped);
        let u = report.outcome.plan().unwrap().u.clone();
        let y = model.C() * &x + &chol_g * normal(rng, 2);
        x_hat = obs.predict(model, &x_hat, &u, &y).unwrap();
        x = model.A() * &x + model.B() * &u + model.Phi() * mu_d + &chol_d * normal(rng, 4);
        nominal = sg.next;
        reference = sg.reference_next;
        let d = &nominal.mu_e + &nominal.bias;
        out.push((
            [x[0] - nominal.z[0], x[2] - nominal.z[2]],
            [d[0], d[2]],
            [x[0], x[2]],
        ));
    }
    out
}

/// The mean the safeguard tracks for the true position's deviation from the
/// nominal one, `μ_e + b`, is that deviation's mean in closed loop under a
/// constant gust (`μ_d = (0, 2, 0, 2)` from the start; Monte Carlo over 400
/// runs of 20 steps, each with its own decisions: the mean does not depend
/// on them; tolerance 4 standard errors of `σ̄ / √400`).
#[test]
fn the_tracked_mean_is_the_deviation_s_mean_under_a_gust() {
    let mu_d = DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let runs = 400;
    let mut sum = vec![[0.0; 2]; 20];
    let mut tracked = Vec::new();
    for _ in 0..runs {
        let r = single_agent(
            Tightening::Bonferroni,
            0.999,
            ([0.0, 0.0], [3.0, -2.0]),
            &mu_d,
            20,
            &mut rng,
        );
        for (k, (dev, _, _)) in r.iter().enumerate() {
            sum[k][0] += dev[0];
            sum[k][1] += dev[1];
        }
        tracked = r.iter().map(|t| t.1).collect();
    }
    let tol = 4.0 * 0.165 / (runs as f64).sqrt();
    for (k, s) in sum.iter().enumerate() {
        for c in 0..2 {
            let mean = s[c] / runs as f64;
            assert!(
                (mean - tracked[k][c]).abs() < tol,
                "step {k}: {mean} against {}",
                tracked[k][c]
            );
        }
    }
    // The gust moves the mean (the test is not of a zero mean).
    assert!(tracked[19][0].abs() > 10.0 * tol, "{:?}", tracked[19]);
}

/// Theorem 2 in closed loop: with the per-row policy at `P = 0.9`
/// (`κ = Φ⁻¹(0.9) = 1.2816`) and a target beyond the facet `x ≤ 10`, the
/// nominal plan rides the tightened facet, and the true position crosses
/// the facet with the probability `1 − P` the row was tightened for (the
/// deviation's covariance has converged to `P̄` by step 25): 500 runs,
/// 0.1 ± 3.3 standard errors (`√(0.09/500) = 0.0134`).
#[test]
fn a_binding_row_is_violated_with_its_risk_in_closed_loop() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let runs = 500;
    let mut out = 0;
    for _ in 0..runs {
        let r = single_agent(
            Tightening::Individual,
            0.9,
            ([9.0, 0.0], [14.0, 0.0]),
            &DVector::zeros(4),
            25,
            &mut rng,
        );
        out += usize::from(r[24].2[0] > 10.0);
    }
    let rate = out as f64 / runs as f64;
    assert!((rate - 0.1).abs() < 0.045, "{rate}");
}

/// A safeguarded step whose back end stops without an answer (the active
/// set limited to one iteration) falls back without a plan to the clipped
/// unconstrained optimum, and the nominal state restarts from the estimate
/// advanced with the input applied: `z(k + 1) = A x̂(k) + B u(k)`, with a
/// reference of `N_p` points.
#[test]
fn a_failed_back_end_restarts_the_nominal_state() {
    use ccmpc::qp::active_set::{ActiveSetBackend, ActiveSetSettings};
    use ccmpc::AppliedInput;
    let setup = PositionSetup::paper_prediction().unwrap();
    let settings = CcmpcSettings::default()
        .with_tightening(Tightening::Bonferroni)
        .with_safeguard(Safeguard::Recursive, 0.0);
    let backend =
        ActiveSetBackend::new(ActiveSetSettings::default().with_max_iterations(1)).unwrap();
    let ctrl = setup.controller_with_backend(settings, backend).unwrap();
    let mut agent = DeploymentAgent::new(ctrl, ccmpc::AgentPolicies::default()).unwrap();
    let cell = ConvexPolygon::rectangle(0.0, 10.0, -10.0, 0.0).unwrap();
    let x_hat = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);
    let step = agent.control(&x_hat, &cell, &DVector::zeros(4)).unwrap();
    assert!(
        matches!(step.report.outcome, StepOutcome::SolverFailed { .. }),
        "{}",
        step.report.outcome.label()
    );
    assert_eq!(step.applied, AppliedInput::ClippedUnconstrained);
    let model = setup.plant.model();
    let z = model.A() * &x_hat + model.B() * &step.u;
    let nominal = agent.nominal().unwrap();
    assert!(
        (&nominal.z - &z).amax() < 1e-15,
        "{} against {z}",
        nominal.z
    );
    assert_eq!(agent.reference(&x_hat).unwrap().len(), 10);
}

/// Under `disturbance = "estimated"` the mean the safeguard tracks for the
/// true position's deviation from the nominal one, `μ_e + b` with the
/// estimate's `d̂` for the disturbance (certainty equivalence), is that
/// deviation once `d̂` has settled: one agent on the linear model with its
/// own augmented observer (A1; `Q_d = 100`, so that `d̂` settles within the
/// run), no noise, a constant acceleration of 2 m/s² on each axis from the
/// start that the controller is not told of (`μ_d = 0`), 120 steps (24 s)
/// towards the centre of `W`: equal to 1e-6 at the end (measured 1.5e-8 of
/// 0.84 m), apart in the first steps. The deviation itself is large (the
/// feedback holds the agent against the gust off its nominal state), so
/// the test is not of a zero mean.
#[test]
fn under_estimated_the_tracked_mean_is_the_deviation_once_the_estimate_settles() {
    use ccmpc::eq03_observer::LqeWeights;
    use ccmpc::ext_offset_free::{augmented_settings, augmented_setup, planar_acceleration};
    use ccmpc::nalgebra::DMatrix;
    let base = PositionSetup::paper_prediction().unwrap();
    let (b_dc, c_d) = planar_acceleration();
    let aug = augmented_setup(
        &base,
        &LqeWeights::paper_prediction(),
        (&b_dc, &c_d),
        &(DMatrix::identity(2, 2) * 100.0),
        &(DMatrix::identity(2, 2) * 1e-6),
    )
    .unwrap();
    let settings = augmented_settings(
        CcmpcSettings::default()
            .with_tightening(Tightening::Bonferroni)
            .with_safeguard(Safeguard::Recursive, 0.0),
        2,
    );
    let ctrl = aug
        .controller_with_backend(settings, SelectedBackend::ActiveSet(Box::default()))
        .unwrap();
    let mut agent = DeploymentAgent::new(ctrl, ccmpc::AgentPolicies::default())
        .unwrap()
        .with_disturbance_states(2)
        .unwrap();
    let truth = base.plant.model().clone();
    let (model_a, obs_a) = (aug.plant.model().clone(), aug.plant.observer().clone());
    let w = ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).unwrap();
    let none = vec![Vec::new(); 10];
    let gust = truth.Phi() * DVector::from_vec(vec![0.0, 2.0, 0.0, 2.0]);
    let mut x = DVector::from_vec(vec![-4.0, 0.0, 3.0, 0.0]);
    let mut x_hat = DVector::zeros(6);
    x_hat.rows_mut(0, 4).copy_from(&x);
    let mut gap = Vec::new();
    for _ in 0..120 {
        let step = agent
            .control_recursive(&x_hat, &w, &w, &none, 1, &DVector::zeros(6))
            .unwrap();
        assert!(step.report.outcome.plan().is_some(), "{:?}", step.applied);
        let y = truth.C() * &x;
        x_hat = obs_a.predict(&model_a, &x_hat, &step.u, &y).unwrap();
        x = truth.A() * &x + truth.B() * &step.u + &gust;
        let n = agent.nominal().unwrap();
        let dev = [x[0] - n.z[0], x[2] - n.z[2]];
        let tracked = [n.mu_e[0] + n.bias[0], n.mu_e[2] + n.bias[2]];
        gap.push((dev, tracked));
    }
    let (dev, tracked) = gap[119];
    assert!(dev[0].abs() > 0.05 && dev[1].abs() > 0.05, "{dev:?}");
    for c in 0..2 {
        assert!(
            (dev[c] - tracked[c]).abs() < 1e-6 * (1.0 + dev[c].abs()),
            "axis {c}: deviation {} against the tracked {}",
            dev[c],
            tracked[c]
        );
    }
    // In the first steps, before d̂ has caught the gust, the two differ:
    // the certainty-equivalent mean lags (docs/safety.md#under-estimated).
    let (dev, tracked) = gap[2];
    assert!((dev[0] - tracked[0]).abs() > 1e-3, "{dev:?} {tracked:?}");
}
