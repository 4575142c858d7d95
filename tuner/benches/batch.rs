//! The standard batch: 64 gain-scheduled candidates × 16 friction scenarios of a 3 s 10 mm step.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use ehatune_tuner::bench::{all, workload};

fn batch(c: &mut Criterion) {
    let Ok((exp, sc, cs)) = workload(64, 16, 3.0) else {
        return;
    };
    let mut g = c.benchmark_group("batch");
    g.sample_size(10);
    g.bench_function("64 candidates x 16 scenarios", |b| {
        b.iter(|| all(&exp, &sc, &cs).len())
    });
    g.finish();
}

criterion_group!(benches, batch);
criterion_main!(benches);
