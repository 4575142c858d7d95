//! One 3 s closed-loop episode (10 mm step, 1 µm encoder) per friction model and controller.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use ehatune_sim::prelude::*;

fn setup(model: FrictionModel) -> EpisodeSetup {
    let fr = FrictionParams {
        model,
        ..Default::default()
    };
    EpisodeSetup {
        plant: Plant::new(&PlantParams::default(), &fr, &Numerics::default(), 1e-3),
        encoder: EncoderParams::default(),
        reference: Signal::step(0.0, 0.01),
        force: Signal::default(),
        flow: Signal::default(),
        duration_s: 3.0,
        noise_seed: 0,
        external: None,
    }
}

fn episodes(c: &mut Criterion) {
    let nlp = ControllerConfig {
        kind: ControllerKind::NlP,
        ..Default::default()
    };
    for (name, model) in [
        ("dwell-slip", FrictionModel::DwellSlip),
        ("stick-slip", FrictionModel::StickSlip),
        ("none", FrictionModel::None),
    ] {
        let s = setup(model);
        c.bench_function(&format!("episode 3 s, {name}, nl-p"), |b| {
            b.iter(|| run(&s, &nlp, &mut ()).state.s[4])
        });
    }
}

criterion_group!(benches, episodes);
criterion_main!(benches);
