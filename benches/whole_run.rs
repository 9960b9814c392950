//! The whole §4.4 simulation (30 s, four agents, 1 ms inner loops, CCMPC at
//! 0.2 s), with each QP back end, in one criterion group so that the ratio
//! can be read; and a fleet-size axis (4, 64, 1 024 agents on a jittered
//! 10 m grid, 2 s simulated, the active-set back end), whose throughput in
//! agents per second should stay flat if a run costs linear time in the
//! number of agents: `cargo bench --bench whole_run`.

use std::time::Duration;

use ccmpc::experiment::{run, AgentStart, QpBackendChoice, Region, Scenario};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};

fn whole_run(c: &mut Criterion) {
    let mut group = c.benchmark_group("whole_run_4_4");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    for (name, backend) in [
        ("clarabel", QpBackendChoice::Clarabel),
        ("active_set", QpBackendChoice::ActiveSet),
    ] {
        let mut s = Scenario::default();
        s.controller.qp_backend = backend;
        group.bench_with_input(BenchmarkId::from_parameter(name), &s, |b, s| {
            b.iter(|| run(s).expect("the §4.4 run completes"))
        });
    }
    group.finish();
}

/// `k × k` agents at the centres of a 10 m grid over `[0, 10k]²`, each moved
/// by up to 2 m along each axis (seeded), the §4.4 settings otherwise, 2 s
/// simulated, the active-set back end.
fn grid_fleet(k: usize) -> Scenario {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let side = 10.0 * k as f64;
    let mut s = Scenario::default();
    s.name = format!("grid-{}", k * k);
    s.region = Region {
        vertices: vec![[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]],
    };
    s.agents = (0..k * k)
        .map(|a| {
            let (i, j) = ((a / k) as f64, (a % k) as f64);
            let mut jitter = || 4.0 * (rng.random::<f64>() - 0.5);
            AgentStart {
                position: [5.0 + 10.0 * i + jitter(), 5.0 + 10.0 * j + jitter()],
                ..s.agents[0]
            }
        })
        .collect();
    s.timing.duration = 2.0;
    s.controller.qp_backend = QpBackendChoice::ActiveSet;
    s
}

fn fleet_size(c: &mut Criterion) {
    let mut group = c.benchmark_group("whole_run_fleet_size");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    for k in [2, 8, 32] {
        let s = grid_fleet(k);
        group.throughput(Throughput::Elements((k * k) as u64));
        group.bench_with_input(BenchmarkId::from_parameter(k * k), &s, |b, s| {
            b.iter(|| run(s).expect("the grid run completes"))
        });
    }
    group.finish();
}

criterion_group!(benches, whole_run, fleet_size);
criterion_main!(benches);
