//! One control round of a whole fleet: the Voronoi cells of all agents
//! (Delaunay route, clipped in parallel), every Chebyshev centre, and one
//! CCMPC step and moment update per agent, agents in parallel (rayon).
//!
//! Fleets of 4, 16, 64, 256 and 1024 agents on a jittered square grid
//! (seeded), one agent per 10 m × 10 m, so that every cell is about the
//! size of a §4.4 quadrant and the tightened QP is feasible (NOTES.md item
//! 9); the square grows with the fleet. Each agent has its own controller
//! (a clone sharing the constant data) and converged moments. The round is
//! also timed on a one-thread rayon pool to show that it uses every core.
#![allow(non_snake_case)]

use std::hint::black_box;
use std::time::Duration;

use ccmpc::controller::{Ccmpc, CcmpcSettings, StepInput, StepOutcome};
use ccmpc::eq06_voronoi_cell::{voronoi_cells_par, VoronoiCell};
use ccmpc::eq10_problem::ObjectivePoint;
use ccmpc::geometry::chebyshev::chebyshev_centre_fast;
use ccmpc::geometry::ConvexPolygon;
use ccmpc::paper::PositionSetup;
use ccmpc::prop1_error_covariance::ErrorMoments;
use ccmpc::qp::{QpBackend, SelectedBackend};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::DVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Side of the square each agent gets, m (a §4.4 quadrant).
const SPACING: f64 = 10.0;
/// Seed of the grid jitter.
const SEED: u64 = 6;

/// The back ends compared.
fn backends() -> Vec<(&'static str, SelectedBackend)> {
    SelectedBackend::both()
}

struct Agent<B: QpBackend> {
    ctrl: Ccmpc<B>,
    x_hat: DVector<f64>,
    moments: ErrorMoments,
}

/// `k × k` agents, one per `SPACING`² square, jittered by up to ±1 m.
fn fleet(k: usize) -> (ConvexPolygon, Vec<[f64; 2]>) {
    let half = 0.5 * SPACING * k as f64;
    let w = ConvexPolygon::rectangle(-half, half, -half, half).expect("square");
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let pos = (0..k * k)
        .map(|a| {
            let (i, j) = (a % k, a / k);
            [
                -half + SPACING * (i as f64 + 0.5) + rng.random_range(-1.0..1.0),
                -half + SPACING * (j as f64 + 0.5) + rng.random_range(-1.0..1.0),
            ]
        })
        .collect();
    (w, pos)
}

/// One round; returns how many agents got an optimal plan.
fn round<B: QpBackend + Send>(
    w: &ConvexPolygon,
    positions: &[[f64; 2]],
    agents: &mut [Agent<B>],
) -> usize {
    let cells: Vec<VoronoiCell> = voronoi_cells_par(w, positions).expect("cells");
    let mu_d = DVector::zeros(4);
    agents
        .par_iter_mut()
        .zip(cells.par_iter())
        .map(|(a, cell)| {
            let c = chebyshev_centre_fast(&cell.H_W, &cell.theta).expect("centre");
            let objective = ObjectivePoint {
                x0: DVector::from_vec(vec![c.centre[0], 0.0, c.centre[1], 0.0]),
                u0: DVector::zeros(2),
            };
            let report = a
                .ctrl
                .step(&StepInput {
                    x_hat: &a.x_hat,
                    H_W: &cell.H_W,
                    theta: &cell.theta,
                    objective: &objective,
                    mu_d: &mu_d,
                    moments_prev: &a.moments,
                })
                .expect("step");
            a.moments = a.ctrl.advance_moments(&a.moments, &mu_d).expect("moments");
            usize::from(matches!(report.outcome, StepOutcome::Optimal(_)))
        })
        .sum()
}

fn agents<B: QpBackend + Clone>(ctrl: &Ccmpc<B>, positions: &[[f64; 2]]) -> Vec<Agent<B>> {
    let setup = PositionSetup::paper_prediction().expect("§4 data");
    let mut m = ErrorMoments::with_default_initial(&setup.Sigma_delta).expect("Σ_δ ≻ 0");
    for _ in 0..200 {
        m = ctrl
            .advance_moments(&m, &DVector::zeros(4))
            .expect("moments");
    }
    positions
        .iter()
        .map(|p| Agent {
            ctrl: ctrl.clone(),
            x_hat: DVector::from_vec(vec![p[0], 0.0, p[1], 0.0]),
            moments: m.clone(),
        })
        .collect()
}

fn fleet_round(c: &mut Criterion) {
    let setup = PositionSetup::paper_prediction().expect("§4 data");
    for (name, backend) in backends() {
        let ctrl = Ccmpc::with_backend(
            &setup.model,
            &setup.observer,
            &setup.Sigma_delta,
            &setup.Sigma_gamma,
            CcmpcSettings::default(),
            backend,
        )
        .expect("controller");
        let mut g = c.benchmark_group(format!("fleet_round/{name}"));
        g.sample_size(10);
        for k in [2usize, 4, 8, 16, 32] {
            let n = k * k;
            let (w, pos) = fleet(k);
            let mut fleet_agents = agents(&ctrl, &pos);
            let feasible = round(&w, &pos, &mut fleet_agents);
            eprintln!("fleet of {n}: {feasible} of {n} steps optimal");
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::new("all_cores", n), &n, |b, _| {
                b.iter(|| round(black_box(&w), &pos, &mut fleet_agents))
            });
            if n == 256 {
                let one = rayon::ThreadPoolBuilder::new()
                    .num_threads(1)
                    .build()
                    .expect("pool");
                g.bench_with_input(BenchmarkId::new("one_thread", n), &n, |b, _| {
                    b.iter(|| one.install(|| round(black_box(&w), &pos, &mut fleet_agents)))
                });
            }
        }
        g.finish();
    }
}

fn short() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
}

criterion_group! {
    name = benches;
    config = short();
    targets = fleet_round
}
criterion_main!(benches);
