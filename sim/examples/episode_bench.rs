//! Single-core episode throughput: `cargo run --release -p ehatune-sim --example episode_bench [N]`.
//!
//! Runs N (default 2000) 3 s episodes of a 10 mm step with the default dwell-slip friction and
//! the 1 µm encoder, cycling through the paper's P 585 and NL-P controllers, and prints the
//! time per episode and per controller sample.

use std::time::Instant;

use ehatune_sim::prelude::*;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(2000);
    let reference = Signal::new(
        &SignalConfig {
            steps: vec![Step {
                time_s: 0.0,
                size: 0.01,
            }],
            ..Default::default()
        },
        vec![],
    );
    let mut setup = EpisodeSetup {
        plant: Plant::new(
            &PlantParams::default(),
            &FrictionParams::default(),
            &Numerics::default(),
            1e-3,
        ),
        encoder: EncoderParams::default(),
        reference,
        force: Signal::default(),
        flow: Signal::default(),
        duration_s: 3.0,
        noise_seed: 0,
    };
    let ctrls = [
        ControllerConfig::default(),
        ControllerConfig {
            kind: ControllerKind::NlP,
            ..Default::default()
        },
    ];
    for (label, model) in [
        ("dwell-slip", FrictionModel::DwellSlip),
        ("stick-slip", FrictionModel::StickSlip),
        ("none", FrictionModel::None),
    ] {
        let fr = FrictionParams {
            model,
            ..Default::default()
        };
        setup.plant = Plant::new(&PlantParams::default(), &fr, &Numerics::default(), 1e-3);
        let mut checksum = 0.0;
        for c in &ctrls {
            checksum += run(&setup, c, &mut ()).state.s[4]; // warm-up
        }
        let t0 = Instant::now();
        for i in 0..n {
            checksum += run(&setup, &ctrls[i % 2], &mut ()).state.s[4];
        }
        let dt = t0.elapsed().as_secs_f64();
        println!(
            "{label:>10}: {n} episodes in {dt:.3} s: {:.1} µs/episode, {:.0} episodes/s/core, {:.1} ns/sample (checksum {checksum:.6})",
            dt / n as f64 * 1e6,
            n as f64 / dt,
            dt / (n * 3001) as f64 * 1e9
        );
    }
}
