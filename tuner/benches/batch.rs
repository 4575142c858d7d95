//! The standard batch: 64 gain-scheduled candidates × 16 friction scenarios of a 3 s 10 mm step;
//! and the margin constraints of 16 candidates over the main job's uncertain plant.
#![allow(missing_docs)]

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use ehatune_tuner::bench::{all, candidates, workload};
use ehatune_tuner::constraint_margins;
use ehatune_tuner::distribute::Dist;
use ehatune_tuner::experiment::Experiment;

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

/// What a tune computes for every candidate besides its episodes: the margins of each region
/// of the schedule over the uncertain plant (corners, edges, golden-section refinements).
fn margins(c: &mut Criterion) {
    let Ok(exp) = Experiment::load(Path::new("../experiments/default.toml"), &[]) else {
        return;
    };
    let cs = candidates(16);
    let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(1).build() else {
        return;
    };
    let mut g = c.benchmark_group("margins");
    g.sample_size(10);
    g.bench_function(
        "16 candidates over default.toml's plant box, 1 thread",
        |b| {
            b.iter(|| {
                pool.install(|| {
                    cs.iter()
                        .map(|c| constraint_margins(Dist::LOCAL, &exp, c).plants_evaluated)
                        .sum::<usize>()
                })
            })
        },
    );
    g.finish();
}

criterion_group!(benches, batch, margins);
criterion_main!(benches);
