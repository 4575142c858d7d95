//! The default integration (exact ZOH linear part; one exact step per sample where friction is
//! constant, else friction held over 10 substeps of 0.1 ms) against a reference with 10× finer
//! substeps everywhere (`numerics.substeps=100`, `numerics.impulse_substeps=1000`,
//! `numerics.whole_sample_slide=false`), on every
//! paper experiment.
//!
//! Tolerance: settling time within 2 ms or 0.2 %, whichever is larger (the slow creep of an
//! integrator wind-up is a train of micro stick-slips whose stop detection shifts by up to a
//! substep each, and after a hammer blow the recovery is ill-conditioned: a 0.05 % change of
//! the blow's peak moves the reference's own recovery by ±2 ms), final encoder reading
//! identical (1 nm for an ideal encoder), and the true final
//! position within 0.2 µm. (Friction switching makes a stick-slip system sensitive at the
//! sub-micrometre level, so the comparison is on what the controller and the metrics see.)

use ehatune_tests::{load, metrics};
use ehatune_tuner::simulate::simulate;

const EXPERIMENTS: [&str; 8] = [
    "paper/p585.toml",
    "paper/pi.toml",
    "paper/nl-i.toml",
    "paper/nl-p.toml",
    "paper/micro-step.toml",
    "paper/hammer.toml",
    "paper/flow-disturbance.toml",
    "paper/force-disturbance.toml",
];

#[test]
fn default_substep_agrees_with_ten_times_finer() {
    for exp in EXPERIMENTS {
        let coarse = simulate(&load(exp, &[]), false).0;
        let fine = simulate(
            &load(
                exp,
                &[
                    "numerics.substeps=100",
                    "numerics.impulse_substeps=1000",
                    "numerics.whole_sample_slide=false",
                ],
            ),
            false,
        )
        .0;
        let (a, b) = (coarse.metrics.settling_time_s, fine.metrics.settling_time_s);
        match (a, b) {
            (Some(a), Some(b)) => {
                let tol = (2e-3_f64).max(2e-3 * b);
                assert!((a - b).abs() <= tol + 1e-9, "{exp}: settling {a} vs {b}")
            }
            (None, None) => {}
            _ => panic!("{exp}: settling {a:?} vs {b:?}"),
        }
        // identical counts with the 1 µm encoder; within 1 nm with an ideal one
        let d = (coarse.metrics.final_error_m - fine.metrics.final_error_m).abs();
        assert!(d <= 1e-9, "{exp}: final reading differs by {d}");
        assert!(
            (coarse.final_position_m - fine.final_position_m).abs() < 0.2e-6,
            "{exp}: {} vs {}",
            coarse.final_position_m,
            fine.final_position_m
        );
    }
}

#[test]
fn nl_i_limit_cycle_survives_a_finer_step() {
    let a = metrics("paper/nl-i.toml", &["controller.ki=1500"]);
    let b = metrics(
        "paper/nl-i.toml",
        &["controller.ki=1500", "numerics.substeps=100"],
    );
    assert!(a.limit_cycle && b.limit_cycle);
    let (pa, pb) = (
        a.limit_cycle_period_s.unwrap(),
        b.limit_cycle_period_s.unwrap(),
    );
    assert!((pa - pb).abs() / pb < 0.05, "{pa} vs {pb}");
}
