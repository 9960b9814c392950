//! The whole §4.4 simulation (30 s, four agents, 1 ms inner loops, CCMPC at
//! 0.2 s), with each QP back end (and the active set with the enumeration's
//! Chebyshev centres, no clarabel call), in one criterion group so that the
//! ratios can be read (`RAYON_NUM_THREADS=1` for one core); and a fleet-size axis (4, 64, 1 024 agents on a jittered
//! 10 m grid, 2 s simulated, the active-set back end and the enumeration's
//! centres), whose throughput in
//! agents per second should stay flat if a run costs linear time in the
//! number of agents: `cargo bench --bench whole_run`.

use std::time::Duration;

use ccmpc::experiment::{run, QpBackendChoice, Scenario};
use ccmpc::CentreRoute;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn whole_run(c: &mut Criterion) {
    let mut group = c.benchmark_group("whole_run_4_4");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(8));
    for (name, backend, centre) in [
        ("clarabel", QpBackendChoice::Clarabel, CentreRoute::Clarabel),
        (
            "active_set",
            QpBackendChoice::ActiveSet,
            CentreRoute::Clarabel,
        ),
        (
            "active_set_enumeration",
            QpBackendChoice::ActiveSet,
            CentreRoute::Enumeration,
        ),
    ] {
        let mut s = Scenario::default();
        s.controller.qp_backend = backend;
        s.controller.centre_lp = centre;
        group.bench_with_input(BenchmarkId::from_parameter(name), &s, |b, s| {
            b.iter(|| run(s).expect("the §4.4 run completes"))
        });
    }
    group.finish();
}

/// `k × k` agents on a jittered 10 m grid (`Scenario::with_grid` with the
/// §4.4 seed), the §4.4 settings otherwise, 2 s simulated, the active-set back end
/// and the enumeration's Chebyshev centres (no clarabel in a step).
fn grid_fleet(k: usize) -> Scenario {
    let s = Scenario::default();
    let seed = s.noise.seed;
    let mut s = s
        .with_grid(k, seed)
        .expect("a grid within the admitted coordinates");
    s.name = format!("grid-{}", k * k);
    s.timing.duration = 2.0;
    s.controller.qp_backend = QpBackendChoice::ActiveSet;
    s.controller.centre_lp = CentreRoute::Enumeration;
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
