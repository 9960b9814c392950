//! The whole §4.4 simulation (30 s, four agents, 1 ms inner loops, CCMPC at
//! 0.2 s), with each QP back end, in one criterion group so that the ratio
//! can be read: `cargo bench --bench whole_run`.

use std::time::Duration;

use ccmpc::experiment::{run, QpBackendChoice, Scenario};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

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

criterion_group!(benches, whole_run);
criterion_main!(benches);
