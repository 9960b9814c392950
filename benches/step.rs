//! One agent's CCMPC step on the §4 data, part by part and whole, and the
//! step for several horizons.
//!
//! The parts are those of a control step of agent 2 of §4.4 (at `(1, −1)`,
//! the other agents at `(±1, ±1)`): its Voronoi cell (6), the Chebyshev
//! centre (clarabel route and exact fast route), the moment update of
//! Proposition 1 with `Σ_Ξ` (15)–(16) and its certificate (Proposition 2),
//! the tightening (17) by the dense and the block route, the QP assembly
//! and the QP solve alone; then the whole step of an agent
//! ([`DeploymentAgent::control`] on its cell: centre, objective, CCMPC step,
//! moment update) with converged moments (the cached covariance, the usual
//! case) and with a new `Σ_ε(k−1)` at every step.
//!
//! Generic over [`QpBackend`]: `backends()` lists the back ends compared
//! (both of the crate's, [`SelectedBackend::both`]).
#![allow(non_snake_case)]

use std::hint::black_box;
use std::time::Duration;

use ccmpc::controller::StepInput;
use ccmpc::eq06_voronoi_cell::{voronoi_cell, VoronoiCell};
use ccmpc::eq10_problem::ObjectivePoint;
use ccmpc::eq12_cell_constraint::{extend_cell, HorizonCell};
use ccmpc::eq15_disturbance_covariance::constant_mu_Delta;
use ccmpc::eq17_closed_form_bound::{block_bound, closed_form_bound, PositionRows};
use ccmpc::geometry::chebyshev::chebyshev_centre_fast;
use ccmpc::geometry::chebyshev_centre;
use ccmpc::nalgebra::DVector;
use ccmpc::prop1_error_covariance::ErrorMoments;
use ccmpc::prop2_positive_definite::certify_sigma_Xi;
use ccmpc::qp::DenseQp;
use ccmpc::{
    AgentPolicies, Ccmpc, CcmpcSettings, CentreRoute, ConvexPolygon, DeploymentAgent,
    PositionSetup, QpBackend, SelectedBackend,
};
use criterion::measurement::WallTime;
use criterion::{
    criterion_group, criterion_main, BatchSize, BenchmarkGroup, BenchmarkId, Criterion,
};

/// The §4.4 start.
const AGENTS: [[f64; 2]; 4] = ccmpc::paper::STARTS;
/// Agent 2 of the paper (index 1).
const AGENT: usize = 1;

/// The back ends compared.
fn backends() -> Vec<(&'static str, SelectedBackend)> {
    SelectedBackend::both()
}

fn region() -> ConvexPolygon {
    ConvexPolygon::rectangle(-10.0, 10.0, -10.0, 10.0).expect("W of §4.4")
}

/// The moments after `k` steps of Proposition 1 from `Σ_ε(0) = Σ_δ`; with
/// `k = 200` they have converged to their fixed point in floating point
/// (`converged_moments` checks that the next step changes nothing).
fn moments_after<B: QpBackend>(ctrl: &Ccmpc<B>, k: usize) -> ErrorMoments {
    let mu_d = DVector::zeros(4);
    let mut m = ctrl.plant().initial_moments().expect("Σ_δ ≻ 0");
    for _ in 0..k {
        m = ctrl.advance_moments(&m, &mu_d).expect("Proposition 1");
    }
    m
}

fn converged_moments<B: QpBackend>(ctrl: &Ccmpc<B>) -> ErrorMoments {
    let m = moments_after(ctrl, 200);
    let next = ctrl
        .advance_moments(&m, &DVector::zeros(4))
        .expect("Proposition 1");
    assert!(
        next.Sigma_eps() == m.Sigma_eps(),
        "Σ_ε has not reached its floating-point fixed point in 200 steps"
    );
    m
}

/// The cell, then one [`DeploymentAgent::control`]: what one agent does
/// per control period. The agent's moments are reset to `moments` first.
fn whole_step<B: QpBackend>(
    agent: &mut DeploymentAgent<B>,
    w: &ConvexPolygon,
    x_hat: &DVector<f64>,
    moments: ErrorMoments,
    mu_d: &DVector<f64>,
) {
    let cell = voronoi_cell(w, &AGENTS, AGENT).expect("cell");
    agent.set_moments(moments).expect("moments");
    black_box(agent.control(x_hat, &cell.polygon, mu_d).expect("step"));
}

/// The step input of agent 2 in `cell`.
fn input<'a>(
    x_hat: &'a DVector<f64>,
    cell: &'a VoronoiCell,
    objective: &'a ObjectivePoint,
    mu_d: &'a DVector<f64>,
    moments: &'a ErrorMoments,
) -> StepInput<'a> {
    StepInput {
        x_hat,
        H_W: &cell.H_W,
        theta: &cell.theta,
        objective,
        mu_d,
        moments_prev: moments,
    }
}

/// The QP of one step of `input`, and a copy of the back end to solve it
/// alone.
fn step_qp<B: QpBackend + Clone>(ctrl: &mut Ccmpc<B>, input: &StepInput<'_>) -> (DenseQp, B) {
    let _ = ctrl.step(input).expect("step");
    (ctrl.last_qp().clone(), ctrl.backend().clone())
}

/// The parts of agent 2's step, then its whole step, for each back end.
fn parts(c: &mut Criterion) {
    let setup = PositionSetup::paper_prediction().expect("§4 data");
    for (name, backend) in backends() {
        // Owned here (not borrowed) so that the measured closures below and
        // in `whole_step_parts` capture them exactly as values.
        let w = region();
        let x_hat = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);
        let mut ctrl = setup
            .controller_with_backend(CcmpcSettings::default(), backend)
            .expect("controller");
        let moments = converged_moments(&ctrl);
        let cell = voronoi_cell(&w, &AGENTS, AGENT).expect("cell");
        let mut g = c.benchmark_group(format!("step_parts/{name}"));
        g.bench_function("cell", |b| {
            b.iter(|| voronoi_cell(black_box(&w), &AGENTS, AGENT))
        });
        chebyshev_parts(&mut g, &cell);
        let mu_d = DVector::zeros(4);
        g.bench_function("moments_update", |b| {
            b.iter(|| ctrl.advance_moments(black_box(&moments), &mu_d))
        });
        tightening_parts(&mut g, &setup, &ctrl, &cell, &moments, &mu_d);
        qp_parts(&mut g, &mut ctrl, &x_hat, &cell, &moments, &mu_d);
        whole_step_parts(&mut g, &ctrl, w, x_hat, &moments, mu_d);
        g.finish();
    }
}

/// The Chebyshev centre of `cell`, by clarabel and by the exact fast route.
fn chebyshev_parts(g: &mut BenchmarkGroup<'_, WallTime>, cell: &VoronoiCell) {
    g.bench_function("chebyshev_clarabel", |b| {
        b.iter(|| chebyshev_centre(black_box(&cell.H_W), &cell.theta))
    });
    g.bench_function("chebyshev_fast", |b| {
        b.iter(|| chebyshev_centre_fast(black_box(&cell.H_W), &cell.theta))
    });
}

/// `Σ_Ξ` (15)–(16) with its certificate (Proposition 2), then the
/// tightening (17) by the dense and the block route.
fn tightening_parts(
    g: &mut BenchmarkGroup<'_, WallTime>,
    setup: &PositionSetup,
    ctrl: &Ccmpc<SelectedBackend>,
    cell: &VoronoiCell,
    moments: &ErrorMoments,
    mu_d: &DVector<f64>,
) {
    let dist = ctrl.disturbance().clone();
    let pred = ctrl.prediction().clone();
    let rows =
        PositionRows::new(&pred.G_eps, &pred.G_gamma, setup.plant.model().layout()).expect("rows");
    g.bench_function("sigma_Xi_certified_blocks", |b| {
        b.iter(|| {
            let S = dist.sigma_Xi(black_box(moments.Sigma_eps())).expect("Σ_Ξ");
            let cert = certify_sigma_Xi(&S).expect("Proposition 2");
            (cert.min_eigenvalue, rows.covariances(&S).expect("blocks"))
        })
    });
    // The tightening (17), dense and by blocks, from the same Σ_Ξ, μ_Ξ.
    let Sigma_Xi = dist.sigma_Xi(moments.Sigma_eps()).expect("Σ_Ξ");
    let mu_Delta = constant_mu_Delta(&ctrl.mu_delta(mu_d).expect("μ_δ"), 10);
    let mu_Xi = dist.mu_Xi(moments.mu_eps(), &mu_Delta).expect("μ_Ξ");
    let alpha = ctrl.alpha();
    let layout = setup.plant.model().layout();
    // Dense (17) given M, and with M built from the cell; blocks given
    // P_l and m_l (derived once per covariance update), and the means
    // m_l alone (per step).
    let H = extend_cell(&cell.H_W, layout).expect("H_i");
    let hc = HorizonCell::new(H, cell.theta.clone(), 10).expect("cell");
    let M = hc.disturbance_map(&pred.G_eps, &pred.G_gamma).expect("M");
    g.bench_function("tightening_dense", |b| {
        b.iter(|| closed_form_bound(black_box(&M), &Sigma_Xi, &mu_Xi, alpha))
    });
    g.bench_function("tightening_dense_with_M", |b| {
        b.iter(|| {
            let H = extend_cell(black_box(&cell.H_W), layout).expect("H_i");
            let hc = HorizonCell::new(H, cell.theta.clone(), 10).expect("cell");
            let M = hc.disturbance_map(&pred.G_eps, &pred.G_gamma).expect("M");
            closed_form_bound(&M, &Sigma_Xi, &mu_Xi, alpha)
        })
    });
    let P = rows.covariances(&Sigma_Xi).expect("blocks");
    let means = rows.means(&mu_Xi).expect("means");
    g.bench_function("tightening_blocks", |b| {
        b.iter(|| block_bound(black_box(&cell.H_W), &P, &means, alpha))
    });
    g.bench_function("position_means", |b| {
        b.iter(|| rows.means(black_box(&mu_Xi)))
    });
}

/// The CCMPC step towards a fixed objective, and the solve alone of its
/// assembled QP.
fn qp_parts(
    g: &mut BenchmarkGroup<'_, WallTime>,
    ctrl: &mut Ccmpc<SelectedBackend>,
    x_hat: &DVector<f64>,
    cell: &VoronoiCell,
    moments: &ErrorMoments,
    mu_d: &DVector<f64>,
) {
    // The assembled QP of this step, then its solve alone.
    let objective = ObjectivePoint {
        x0: DVector::from_vec(vec![5.0, 0.0, -5.0, 0.0]),
        u0: DVector::zeros(2),
    };
    let input = input(x_hat, cell, &objective, mu_d, moments);
    let (qp, mut solver) = step_qp(ctrl, &input);
    g.bench_function("qp_solve", |b| b.iter(|| solver.solve(black_box(&qp))));
    g.bench_function("ccmpc_step", |b| b.iter(|| ctrl.step(black_box(&input))));
}

/// The whole step of an agent with converged moments (default and
/// enumeration centre route), then with a new `Σ_ε(k−1)` at every step.
fn whole_step_parts(
    g: &mut BenchmarkGroup<'_, WallTime>,
    ctrl: &Ccmpc<SelectedBackend>,
    w: ConvexPolygon,
    x_hat: DVector<f64>,
    moments: &ErrorMoments,
    mu_d: DVector<f64>,
) {
    // The whole step with converged moments: they are a fixed point, so
    // the covariance cache hits at every step.
    let mut agent = DeploymentAgent::new(ctrl.clone(), Default::default()).expect("agent");
    // The moments are reset before every step, their copy made outside
    // the timing (`iter_batched`): a closed loop advances them in place.
    g.bench_function("whole_step_converged", |b| {
        b.iter_batched(
            || moments.clone(),
            |m| whole_step(&mut agent, &w, &x_hat, m, &mu_d),
            BatchSize::SmallInput,
        )
    });
    // The same with the Chebyshev centre by enumeration (`CentreRoute::
    // Enumeration`, the large-fleet setting): no clarabel call with the
    // active-set back end, the whole step against `qp_solve`.
    let policies = AgentPolicies {
        centre: CentreRoute::Enumeration,
        ..AgentPolicies::default()
    };
    let mut fast_agent = DeploymentAgent::new(ctrl.clone(), policies).expect("agent");
    g.bench_function("whole_step_converged_enumeration", |b| {
        b.iter_batched(
            || moments.clone(),
            |m| whole_step(&mut fast_agent, &w, &x_hat, m, &mu_d),
            BatchSize::SmallInput,
        )
    });
    // A new Σ_ε(k−1) at every step (the transient of Proposition 1):
    // two covariances that differ by a factor 1 + 1e-12, alternated, so
    // that the cache never hits.
    let fresh = moments_after(ctrl, 3);
    let other = ErrorMoments::new(fresh.Sigma_eps() * (1.0 + 1e-12), fresh.mu_eps().clone())
        .expect("Σ_ε ≻ 0");
    let pair = [fresh, other];
    let mut k = 0usize;
    g.bench_function("whole_step_new_covariance", |b| {
        b.iter_batched(
            || {
                k += 1;
                pair[k % 2].clone()
            },
            |m| whole_step(&mut agent, &w, &x_hat, m, &mu_d),
            BatchSize::SmallInput,
        )
    });
}

fn horizons(c: &mut Criterion) {
    let setup = PositionSetup::paper_prediction().expect("§4 data");
    let w = region();
    let x_hat = DVector::from_vec(vec![1.0, 0.0, -1.0, 0.0]);
    let cell = voronoi_cell(&w, &AGENTS, AGENT).expect("cell");
    let mu_d = DVector::zeros(4);
    let objective = ObjectivePoint {
        x0: DVector::from_vec(vec![5.0, 0.0, -5.0, 0.0]),
        u0: DVector::zeros(2),
    };
    for (name, backend) in backends() {
        let mut g = c.benchmark_group(format!("step_horizon/{name}"));
        for N_p in [5usize, 10, 20, 40] {
            let mut ctrl = setup
                .controller_with_backend(
                    CcmpcSettings::default().with_horizon(N_p),
                    backend.clone(),
                )
                .expect("controller");
            let moments = converged_moments(&ctrl);
            let input = input(&x_hat, &cell, &objective, &mu_d, &moments);
            let (qp, mut solver) = step_qp(&mut ctrl, &input);
            g.bench_with_input(BenchmarkId::new("ccmpc_step", N_p), &N_p, |b, _| {
                b.iter(|| ctrl.step(black_box(&input)))
            });
            g.bench_with_input(BenchmarkId::new("qp_solve", N_p), &N_p, |b, _| {
                b.iter(|| solver.solve(black_box(&qp)))
            });
        }
        g.finish();
    }
}

/// Extension beyond the paper: one round of the §4.4 fleet (every agent's
/// whole step) with `tightening = "bonferroni"`, without and with the
/// recursive safeguard (docs/safety.md), after 25 rounds on the prediction
/// model so that the plans and moments have settled; the fleet is cloned
/// before each round, outside the timing.
fn safeguard(c: &mut Criterion) {
    use ccmpc::ext_safeguard::Safeguard;
    use ccmpc::ext_tightening::Tightening;
    use ccmpc::Fleet;
    let setup = PositionSetup::paper_prediction().unwrap();
    for (name, backend) in backends() {
        let mut g = c.benchmark_group(format!("step_safeguard/{name}"));
        for (label, sg) in [
            ("none", Safeguard::None),
            ("recursive", Safeguard::Recursive),
        ] {
            let settings = CcmpcSettings::default()
                .with_tightening(Tightening::Bonferroni)
                .with_safeguard(sg, 0.0);
            let ctrl = setup
                .controller_with_backend(settings, backend.clone())
                .unwrap();
            let agent = DeploymentAgent::new(ctrl, AgentPolicies::default()).unwrap();
            let mut fleet = Fleet::new(region(), vec![agent; 4]).unwrap();
            let mu_d = DVector::zeros(4);
            let mut x: Vec<DVector<f64>> = AGENTS
                .iter()
                .map(|p| DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]))
                .collect();
            let model = setup.plant.model();
            for _ in 0..25 {
                let round = fleet.round(&x, &mu_d).unwrap();
                for (xi, step) in x.iter_mut().zip(&round.steps) {
                    *xi = model.A() * &*xi + model.B() * &step.u;
                }
            }
            g.bench_function(label, |b| {
                b.iter_batched(
                    || fleet.clone(),
                    |mut f| f.round(black_box(&x), &mu_d).unwrap(),
                    BatchSize::SmallInput,
                );
            });
            // The QP of agent 1's last step alone (for the safeguard: the
            // reduced problem with the full back-off), warm-started as in
            // the loop.
            let qp = fleet.agents()[1].controller().last_qp().clone();
            let mut solver = fleet.agents()[1].controller().backend().clone();
            g.bench_function(format!("{label}_qp_alone"), |b| {
                b.iter(|| solver.solve(black_box(&qp)).unwrap());
            });
        }
        g.finish();
    }
}

fn short() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1))
        .sample_size(20)
}

criterion_group! {
    name = benches;
    config = short();
    targets = parts, horizons, safeguard
}
criterion_main!(benches);
