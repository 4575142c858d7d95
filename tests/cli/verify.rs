//! `verify`: the sign-off's figures, its determinism, its verdicts and exit codes, and its
//! section of the run's report.

use std::path::Path;

use crate::{ehatune, num, SMALL};

/// A small tune whose `[verify]` is small too, with extra `--set`s.
fn tuned(name: &str, sets: &[&str]) -> crate::TempDir {
    let d = crate::TempDir::new(&format!("verify-{name}"));
    let mut args = vec!["tune", "experiments/default.toml", "--quiet", "--out"];
    let out = d.to_str().expect("utf8").to_owned();
    args.push(&out);
    args.extend(SMALL);
    let mut owned = vec![
        "verify.sensitivity_samples=32".to_owned(),
        "verify.bootstrap=200".to_owned(),
        "verify.worst_case_starts=1".to_owned(),
    ];
    owned.extend(sets.iter().map(|s| s.to_string()));
    for s in &owned {
        args.extend(["--set", s.as_str()]);
    }
    let o = ehatune(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    d
}

fn verify(run: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["verify", run.to_str().expect("utf8"), "--quiet"];
    if !extra.contains(&"--scenarios") {
        args.extend(["--scenarios", "256"]);
    }
    args.extend(extra);
    ehatune(&args)
}

fn report(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("verify.json")).expect("verify.json"))
        .expect("json")
}

#[test]
fn verify_reports_intervals_worst_cases_and_sensitivity_and_passes() {
    // a small tune's controller, held on for the soak, settles late after a leak: the settling
    // limit is the main job's scaled to the soaked episodes' length
    let run = tuned("pass", &["verify.settling_p90_s=20"]);
    // 1024 scenarios: enough for a Wilson upper bound under the 1 % rate limits
    let o = verify(&run, &["--threads", "2", "--scenarios", "1024"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("verdict: PASS"), "{stdout}");
    let dir = run.join("verify");
    let v = report(&dir);
    assert_eq!(num(&v, "/monte_carlo/scenarios"), 1024.0);
    for rate in ["limit_cycle", "unsettled", "violation"] {
        let (lo, r, hi) = (
            num(&v, &format!("/monte_carlo/{rate}/low")),
            num(&v, &format!("/monte_carlo/{rate}/rate")),
            num(&v, &format!("/monte_carlo/{rate}/high")),
        );
        assert!(lo <= r && r <= hi && hi > 0.0, "{rate}: {lo} {r} {hi}");
    }
    let p90 = &v["monte_carlo"]["settling_p90_s"];
    assert!(num(p90, "/low") <= num(p90, "/value") && num(p90, "/value") <= num(p90, "/high"));
    let worst = v["worst_cases"].as_array().expect("worst cases");
    assert_eq!(worst.len(), 3);
    for w in worst {
        assert!(num(w, "/value") >= num(w, "/monte_carlo_worst"), "{w}");
        // the console names a worst case's trace, or says that nothing cycles
        let target = w["target"].as_str().expect("target");
        let line = match (target, num(w, "/value")) {
            ("limit_cycle_amplitude_m", 0.0) => "none: no Monte Carlo scenario cycles",
            _ => w["trace"].as_str().expect("trace"),
        };
        assert!(stdout.contains(line), "{target}: {line} in {stdout}");
        let trace = dir.join(w["trace"].as_str().expect("trace"));
        assert!(
            std::fs::read_to_string(trace)
                .expect("trace")
                .lines()
                .count()
                > 1000
        );
    }
    let s = &v["sensitivity"];
    let total: f64 = s["total"]
        .as_array()
        .expect("total")
        .iter()
        .filter_map(|x| x.as_f64())
        .sum();
    assert!(
        total > 0.5,
        "the varied keys explain the variance: Σ S_T = {total}"
    );
    for f in ["per-scenario.csv", "worst.svg", "sensitivity.svg"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let reqs: Vec<&str> = v["requirements"]
        .as_array()
        .expect("requirements")
        .iter()
        .filter_map(|r| r["key"].as_str())
        .collect();
    for k in [
        "settling_p90_s",
        "limit_cycle_rate",
        "gain_margin_db",
        "phase_margin_deg",
    ] {
        assert!(reqs.contains(&k), "{k} in {reqs:?}");
    }
    let md = std::fs::read_to_string(run.join("report.md")).expect("report");
    assert!(md.contains("## Verification: pass") && md.contains("verify/sensitivity.svg"));
    // the thread count changes nothing
    let other = crate::TempDir::new("verify-t1");
    let o1 = verify(
        &run,
        &[
            "--threads",
            "1",
            "--scenarios",
            "1024",
            "--out",
            other.to_str().expect("utf8"),
        ],
    );
    assert!(
        o1.status.success(),
        "{}",
        String::from_utf8_lossy(&o1.stderr)
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("verify.json")).expect("a"),
        std::fs::read_to_string(other.join("verify.json")).expect("b")
    );
}

#[test]
fn a_requirement_missed_fails_with_exit_1_and_an_undecided_one_says_so() {
    let run = tuned("fail", &["verify.settling_p90_s=0.05"]);
    let o = verify(&run, &[]);
    assert_eq!(o.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("settling_p90_s") && stdout.contains("FAIL"),
        "{stdout}"
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("verification fail"));
    // a rate limit of 0.5 % cannot be shown with 256 scenarios and no event (Wilson upper
    // bound 1.5 %), nor refuted
    let run = tuned("undecided", &["verify.limit_cycle_rate=0.005"]);
    let o = verify(&run, &[]);
    assert_eq!(o.status.code(), Some(1));
    let v = report(&run.join("verify"));
    let r = v["requirements"]
        .as_array()
        .expect("requirements")
        .iter()
        .find(|r| r["key"] == "limit_cycle_rate")
        .expect("limit_cycle_rate")
        .clone();
    assert_eq!(r["verdict"], "undecided", "{r}");
    assert_eq!(v["verdict"], "undecided");
}

#[test]
fn verify_refuses_what_it_cannot_sign_off() {
    let o = ehatune(&["verify", "no/such/run"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let run = tuned("bad", &[]);
    let o = verify(&run, &["--scenarios", "3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--scenarios"));
}

#[test]
fn a_tune_whose_check_is_undecided_checks_again_on_the_verify_scenarios() {
    let rate = |v: &serde_json::Value| {
        (
            num(v, "/monte_carlo/limit_cycle/rate"),
            num(v, "/monte_carlo/limit_cycle/high"),
        )
    };
    // the check on 1024 scenarios (all `[verify]` asks): its limit-cycle rate and upper bound
    let first = tuned(
        "check-1024",
        &["verify.settling_p90_s=20", "verify.scenarios=1024"],
    );
    let v = report(&first.join("verify"));
    assert_eq!(num(&v, "/monte_carlo/scenarios"), 1024.0);
    let (r, high) = rate(&v);
    // a limit between the estimate and its upper bound cannot be shown on those 1024, nor
    // refuted: the tune goes on to the 1536 `[verify]` asks for (the 1024 first among them)
    let limit = format!("verify.limit_cycle_rate={}", 0.5 * (r + high));
    let run = tuned(
        "check-1536",
        &["verify.settling_p90_s=20", "verify.scenarios=1536", &limit],
    );
    let v = report(&run.join("verify"));
    assert_eq!(num(&v, "/monte_carlo/scenarios"), 1536.0, "{v}");
    let (_, high_all) = rate(&v);
    assert!(high_all < high, "{high_all} !< {high}");
    if v["verdict"] != "fail" {
        let text = std::fs::read_to_string(run.join("firmware").join("verification.txt"))
            .expect("verification.txt");
        assert!(text.contains("on 1536 fresh scenarios"), "{text}");
    }
}
