//! The paper's numbers (the table in docs/paper.md) that the linear model and the frictionless
//! simulation must reproduce. Tolerances are stated per assertion.

use ehatune_tests::{load, metrics};
use ehatune_tuner::analysis::analyze;

#[test]
fn margins_at_585_and_3585_match_section_7_3() {
    // the paper's model evaluated exactly; the paper rounds to 26 dB / 88° and 10 dB / 76°
    let a = analyze(&load("paper/p585.toml", &[]));
    let c = &a.regions[0].continuous;
    assert!((c.gain_margin_db.unwrap() - 25.8).abs() < 0.3, "{c:?}");
    assert!((c.phase_margin_deg.unwrap() - 88.3).abs() < 0.5, "{c:?}");
    let a = analyze(&load("paper/p585.toml", &["controller.kp=3585"]));
    let c = &a.regions[0].continuous;
    assert!((c.gain_margin_db.unwrap() - 10.06).abs() < 0.2, "{c:?}");
    assert!((c.phase_margin_deg.unwrap() - 75.5).abs() < 0.5, "{c:?}");
}

#[test]
fn nl_p_has_both_paper_regions() {
    let a = analyze(&load("paper/nl-p.toml", &[]));
    let g: Vec<f64> = a.regions.iter().map(|r| r.gain_v_per_m).collect();
    assert_eq!(g, vec![585.0, 3585.0]);
    assert!(a.margins_ok, "GM ≥ 10 dB and PM ≥ 60° hold at both gains");
}

#[test]
fn static_errors_analytic_eq_11_and_15() {
    let a = analyze(&load("paper/p585.toml", &[]));
    assert!((a.ess_per_unit_flow_m_per_m3_s * 1e-7 - 24.9e-6).abs() < 0.05e-6);
    assert!((a.ess_per_unit_force_m_per_n * 1000.0 - 74.5e-6).abs() < 0.1e-6);
    let a = analyze(&load("paper/pi.toml", &[]));
    assert_eq!(a.ess_per_unit_flow_m_per_m3_s, 0.0);
    assert_eq!(a.ess_per_unit_force_m_per_n, 0.0);
}

#[test]
fn static_errors_simulated_without_friction_within_1_pct() {
    let f = metrics(
        "paper/flow-disturbance.toml",
        &["friction.model=none", "encoder.resolution=0"],
    );
    assert!(
        (f.final_error_m.abs() / 24.9e-6 - 1.0).abs() < 0.01,
        "{}",
        f.final_error_m
    );
    let f = metrics(
        "paper/force-disturbance.toml",
        &["friction.model=none", "encoder.resolution=0"],
    );
    assert!(
        (f.final_error_m.abs() / 74.5e-6 - 1.0).abs() < 0.01,
        "{}",
        f.final_error_m
    );
}

#[test]
fn pi_removes_both_static_errors_in_simulation() {
    for exp in [
        "paper/flow-disturbance.toml",
        "paper/force-disturbance.toml",
    ] {
        let m = metrics(
            exp,
            &["controller.kind=pi", "controller.ki=500", "duration_s=15"],
        );
        assert!(m.final_error_m.abs() < 0.1e-6, "{exp}: {}", m.final_error_m);
    }
}

#[test]
fn linear_10_mm_step_eq_17_is_critically_damped() {
    let a = analyze(&load("paper/p585.toml", &[]));
    let s = a.linear_step;
    assert!((s.rise_time_s.unwrap() - 0.267).abs() < 0.01, "{s:?}");
    assert!(s.overshoot_pct < 0.1, "{s:?}");
}
