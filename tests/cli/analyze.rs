use crate::{ehatune, json, num};

#[test]
fn analyze_p585_json_contract_and_paper_margins() {
    let v = json(&["analyze", "experiments/paper/p585.toml", "--json"]);
    assert!((num(&v, "/regions/0/continuous/gain_margin_db") - 25.8).abs() < 0.3);
    assert!((num(&v, "/regions/0/continuous/phase_margin_deg") - 88.3).abs() < 0.5);
    for key in [
        "gain_margin_db",
        "phase_margin_deg",
        "gain_crossover_rad_s",
        "phase_crossover_rad_s",
    ] {
        num(&v, &format!("/regions/0/sampled/{key}"));
        num(&v, &format!("/regions/0/continuous/{key}"));
    }
    assert_eq!(num(&v, "/regions/0/gain_v_per_m"), 585.0);
    assert!((num(&v, "/ess_per_unit_flow_m_per_m3_s") * 1e-7 - 24.9e-6).abs() < 0.05e-6);
    assert!((num(&v, "/ess_per_unit_force_m_per_n") * 1e3 - 74.5e-6).abs() < 0.1e-6);
    assert!((num(&v, "/linear_step/rise_time_s") - 0.267).abs() < 0.01);
    assert!(num(&v, "/linear_step/overshoot_pct") < 0.1);
    num(&v, "/linear_step/settling_time_s");
}

#[test]
fn analyze_with_set_kp_3585() {
    let v = json(&[
        "analyze",
        "experiments/paper/p585.toml",
        "--set",
        "controller.kp=3585",
        "--json",
    ]);
    assert!((num(&v, "/regions/0/continuous/gain_margin_db") - 10.06).abs() < 0.2);
    assert!((num(&v, "/regions/0/continuous/phase_margin_deg") - 75.5).abs() < 0.5);
}

#[test]
fn analyze_nl_p_has_two_regions_and_integral_gives_zero_static_error() {
    let v = json(&["analyze", "experiments/paper/nl-p.toml", "--json"]);
    assert_eq!(v["regions"].as_array().map(|a| a.len()), Some(2));
    assert_eq!(num(&v, "/regions/1/gain_v_per_m"), 3585.0);
    let v = json(&["analyze", "experiments/paper/pi.toml", "--json"]);
    assert_eq!(num(&v, "/ess_per_unit_flow_m_per_m3_s"), 0.0);
    assert_eq!(num(&v, "/ess_per_unit_force_m_per_n"), 0.0);
}

#[test]
fn analyze_table_is_readable() {
    let out = ehatune(&["analyze", "experiments/paper/nl-p.toml"]);
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        s.contains("3585.0") && s.contains("static error") && s.contains("rise"),
        "{s}"
    );
}
