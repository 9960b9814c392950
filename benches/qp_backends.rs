//! Both QP back ends on a random MPC-sized QP (`n = 20`, `m = 80`), cold
//! and warm, in one criterion group so that their ratio can be read.
//!
//! The instance: `P = AᵀA/n + 0.1 I`, `G` Gaussian, `h = G x₀ + s` with
//! slacks in `(0, 1)` (so `x₀` is interior); a cycle of 16 linear terms
//! `q_k` on a circle of radius 5 imitates the slowly moving MPC problem.
//! Each bench iteration solves the next `q_k` of the cycle.
//!
//! - `clarabel`: the interior-point reference (no warm start exists).
//! - `active_set/cold`: warm start off, Hessian factor cached.
//! - `active_set/cold_refactor`: a fresh back end per solve (factor of `P`
//!   and its positive-definiteness certificate included).
//! - `active_set/warm`: warm start on, Hessian factor cached.

#![allow(non_snake_case)]

use std::hint::black_box;
use std::time::Duration;

use ccmpc::qp::active_set::{ActiveSetBackend, ActiveSetSettings};
use ccmpc::qp::{ClarabelBackend, DenseQp, QpBackend};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn instances(n: usize, m: usize, cycle: usize, seed: u64) -> Vec<DenseQp> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut normal = || -> f64 { rng.sample(StandardNormal) };
    let A = DMatrix::from_fn(n, n, |_, _| normal());
    let P = A.transpose() * &A / n as f64 + DMatrix::identity(n, n) * 0.1;
    let P = (&P + P.transpose()) * 0.5;
    let x0 = DVector::from_fn(n, |_, _| normal());
    let G = DMatrix::from_fn(m, n, |_, _| normal());
    let a = DVector::from_fn(n, |_, _| 5.0 * normal());
    let b = DVector::from_fn(n, |_, _| 5.0 * normal());
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 1);
    let s = DVector::from_fn(m, |_, _| rng.random::<f64>());
    let h = &G * &x0 + s;
    (0..cycle)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / cycle as f64;
            DenseQp {
                P: P.clone(),
                q: &a * t.cos() + &b * t.sin(),
                G: G.clone(),
                h: h.clone(),
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let qps = instances(20, 80, 16, 42);
    let mut group = c.benchmark_group("qp_n20_m80");
    group
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));

    let mut k = 0;
    let mut clarabel = ClarabelBackend::default();
    group.bench_function("clarabel", |bch| {
        bch.iter(|| {
            k = (k + 1) % qps.len();
            black_box(clarabel.solve(&qps[k]).map(|s| s.status))
        })
    });

    let mut cold = ActiveSetBackend::default();
    let cold_settings = ActiveSetSettings::default().with_warm_start(false);
    if let Ok(b) = ActiveSetBackend::new(cold_settings.clone()) {
        cold = b;
    }
    group.bench_function("active_set/cold", |bch| {
        bch.iter(|| {
            k = (k + 1) % qps.len();
            black_box(cold.solve(&qps[k]).map(|s| s.status))
        })
    });

    group.bench_function("active_set/cold_refactor", |bch| {
        bch.iter(|| {
            k = (k + 1) % qps.len();
            let fresh = ActiveSetBackend::new(cold_settings.clone());
            black_box(fresh.and_then(|mut b| b.solve(&qps[k])).map(|s| s.status))
        })
    });

    let mut warm = ActiveSetBackend::default();
    group.bench_function("active_set/warm", |bch| {
        bch.iter(|| {
            k = (k + 1) % qps.len();
            black_box(warm.solve(&qps[k]).map(|s| s.status))
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
