//! `simulate --scenarios`: aggregates, objective, determinism across thread counts.

use std::process::Command;

use crate::{ehatune, json, num, root};

const EXP: &str = "experiments/robustness-nl-p.toml";

#[test]
fn scenario_json_is_byte_identical_across_thread_counts() {
    let one = ehatune(&[
        "simulate",
        EXP,
        "--scenarios",
        "24",
        "--threads",
        "1",
        "--json",
    ]);
    let two = ehatune(&[
        "simulate",
        EXP,
        "--scenarios",
        "24",
        "--threads",
        "2",
        "--json",
    ]);
    assert!(one.status.success() && two.status.success());
    assert_eq!(one.stdout, two.stdout);
    let env = Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(["simulate", EXP, "--scenarios", "24", "--json"])
        .env("RAYON_NUM_THREADS", "2")
        .current_dir(root())
        .output()
        .expect("runs");
    assert_eq!(one.stdout, env.stdout);
}

#[test]
fn scenario_json_has_aggregates_rates_and_objective() {
    let v = json(&["simulate", EXP, "--scenarios", "8", "--json"]);
    for stat in ["mean", "median", "p", "worst", "cvar"] {
        num(&v, &format!("/aggregate/metrics/settling_time_s/{stat}"));
    }
    for r in ["unsettled_rate", "limit_cycle_rate", "diverged_rate"] {
        num(&v, &format!("/aggregate/{r}"));
    }
    assert_eq!(num(&v, "/aggregate/scenarios"), 8.0);
    assert!(num(&v, "/objective").is_finite());
    assert!(v
        .pointer("/score/feasible")
        .and_then(|b| b.as_bool())
        .is_some());
}

#[test]
fn another_seed_gives_another_set() {
    let a = ehatune(&["simulate", EXP, "--scenarios", "8", "--seed", "1", "--json"]);
    let b = ehatune(&["simulate", EXP, "--scenarios", "8", "--seed", "2", "--json"]);
    assert_ne!(a.stdout, b.stdout);
}

#[test]
fn nominal_json_has_limit_cycle_and_recovery_keys() {
    let v = json(&[
        "simulate",
        "experiments/paper/nl-i.toml",
        "--set",
        "controller.ki=1500",
        "--json",
    ]);
    assert_eq!(v["limit_cycle"].as_bool(), Some(true));
    assert!(num(&v, "/limit_cycle_amplitude_m") >= 2e-6);
    num(&v, "/limit_cycle_period_s");
    let v = json(&["simulate", "experiments/paper/nl-p.toml", "--json"]);
    assert_eq!(v["limit_cycle"].as_bool(), Some(false));
    let v = json(&["simulate", "experiments/paper/hammer.toml", "--json"]);
    assert_eq!(v["recovery_times_s"].as_array().map(|a| a.len()), Some(3));
    num(&v, "/recovery_time_s");
}

#[test]
fn analyze_reports_margin_constraints() {
    let v = json(&["analyze", "experiments/paper/nl-p.toml", "--json"]);
    assert_eq!(v["margins_ok"].as_bool(), Some(true));
    let v = json(&[
        "analyze",
        "experiments/paper/p585.toml",
        "--set",
        "controller.kp=6000",
        "--json",
    ]);
    assert_eq!(v["margins_ok"].as_bool(), Some(false));
}

#[test]
fn bad_scenario_input_exits_2() {
    let out = ehatune(&["simulate", EXP, "--set", "scenarios.count=0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("scenarios.count"));
    let out = ehatune(&[
        "simulate",
        EXP,
        "--set",
        "scenarios.vary.\"plant.mass\"={ dist = \"uniform\", low = 5.0, high = 1.0 }",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("plant.mass") && err.contains("low <= high"),
        "{err}"
    );
    let out = ehatune(&["simulate", EXP, "--scenarios", "0"]);
    assert_eq!(out.status.code(), Some(2));
}
