//! The polish around the re-ranking's winner (`search.rerank.polish`): when no re-ranked row
//! meets `[verify]` on the soak, a compass search on the same soaked scenarios finds gains
//! that do, and they are what best.json, the report, `verify` and `export` take.

use std::path::Path;

use crate::{ehatune, num, ok};

/// The main job cut down so that its one re-ranked row hunts on the soak: a design of 8
/// points with barely any switched gain and a wide integral gain, the best row alone re-ranked
/// (on 32 scenarios, held 20 s past the episode).
fn tune(dir: &Path, polish: &str, threads: &str) -> serde_json::Value {
    tune_ki(dir, polish, threads, "3000.0")
}

/// [`tune`] with the integral gain's range up to `ki_high`.
fn tune_ki(dir: &Path, polish: &str, threads: &str, ki_high: &str) -> serde_json::Value {
    let rerank = format!("search.rerank={{top=1, scenarios=32, rounds=1, polish={polish}}}");
    let ki = format!("search.free.ki={{low=0.0, high={ki_high}}}");
    let out = ehatune(&[
        "tune",
        "experiments/default.toml",
        "--quiet",
        "--force",
        "--threads",
        threads,
        "--out",
        dir.to_str().expect("utf8"),
        "--set",
        "search.iterations=0",
        "--set",
        "search.candidates=8",
        "--set",
        "search.racing={stages=[8,16], design_only=true}",
        "--set",
        "scenarios.count=16",
        "--set",
        &rerank,
        "--set",
        &ki,
        "--set",
        "search.free.switched_gain={low=0.0, high=100.0}",
        "--set",
        "search.free.integral_threshold={low=4e-6, high=5e-6}",
        "--set",
        "metrics.soak_s=20",
    ]);
    ok(&out, "tune");
    let text = std::fs::read_to_string(dir.join("best.json")).expect("best.json");
    serde_json::from_str(&text).expect("JSON")
}

#[test]
fn a_rerank_that_hunts_is_polished_on_the_soak_into_gains_that_meet_verify() {
    let (plain, polished) = (
        crate::TempDir::new("polish-off"),
        crate::TempDir::new("polish-on"),
    );
    // without the polish, the one re-ranked row hunts beyond what [verify] allows (1 %)
    let off = tune(&plain, "0", "2");
    let rr = &off["rerank"];
    assert!(rr.get("polish").is_none(), "{rr}");
    let start = &rr["candidates"][0];
    assert!(
        num(start, "/limit_cycle_rate") + num(start, "/unsettled_rate") > 0.01,
        "{start}"
    );
    assert_eq!(off["index"], start["index"]);
    // with it: a compass search from that row, within its budget, on the same scenarios
    let on = tune(&polished, "16", "2");
    let p = &on["rerank"]["polish"];
    assert_eq!(p["start"], start["index"], "{p}");
    assert_eq!(on["index"], start["index"]);
    // (16, and 8 more where the fresh scenarios it is confirmed on show it hunting)
    assert!(num(p, "/evaluations") <= 24.0, "{p}");
    assert_eq!(num(p, "/confirmed_on"), 160.0, "{p}");
    // (on the 160, its rates' intervals aimed within what is allowed too)
    assert_eq!(p["bounded"], true, "{p}");
    assert_eq!(p["taken"], true, "{p}");
    assert!(num(p, "/limit_cycle_rate") <= 0.01, "{p}");
    assert!(num(p, "/unsettled_rate") <= 0.01, "{p}");
    assert_eq!(on["parameters"], p["parameters"]);
    assert_ne!(on["parameters"], off["parameters"]);
    assert!(
        on["stage"]
            .as_str()
            .is_some_and(|s| s.ends_with("polished on the soak")),
        "{}",
        on["stage"]
    );
    // the same rows (but their checksums, which chain the experiment's hash): the polish
    // adds none
    let rows = |d: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(d.join("evaluations.csv")).expect("csv");
        let cut = |l: &str| l.rsplit_once(',').map_or(l, |(a, _)| a).to_owned();
        text.lines().map(cut).collect()
    };
    assert!(rows(&plain) == rows(&polished), "the rows differ");
    // the report says so; verify and export take the polished gains
    let report = std::fs::read_to_string(polished.join("report.md")).expect("report");
    assert!(report.contains("a compass search around row"), "{report}");
    let dir = polished.to_str().expect("utf8");
    let ki = num(&on, "/parameters/ki");
    // (a verdict, whichever: 64 scenarios cannot show 1 % with confidence)
    let v = ehatune(&["verify", dir, "--scenarios", "64", "--quiet"]);
    assert!(matches!(v.status.code(), Some(0 | 1)), "{v:?}");
    // of the polished gains, not the start row's (which hunts there)
    let cycles = |out: &std::process::Output| -> String {
        let said = String::from_utf8_lossy(&out.stdout).into_owned();
        let line = said
            .lines()
            .find(|l| l.trim_start().starts_with("limit cycle"));
        line.expect("a limit-cycle line").to_owned()
    };
    let row = start["index"].to_string();
    let other = polished.join("verify-start");
    let other = other.to_str().expect("utf8");
    let s = ehatune(&[
        "verify",
        dir,
        "--candidate",
        &row,
        "--scenarios",
        "64",
        "--out",
        other,
        "--quiet",
    ]);
    assert!(matches!(s.status.code(), Some(0 | 1)), "{s:?}");
    assert!(cycles(&v).contains("(0 of 64)"), "{}", cycles(&v));
    assert!(!cycles(&s).contains("(0 of 64)"), "{}", cycles(&s));
    let path = polished.join("c.json");
    let path = path.to_str().expect("utf8");
    let e = ehatune(&["export", dir, "--format", "json", "--out", path]);
    ok(&e, "export");
    let text = std::fs::read_to_string(path).expect("export");
    let v: ehatune_tuner::export::ExportValues = serde_json::from_str(&text).expect("schema");
    assert_eq!(v.controller().ki, ki);
    // best.json edited by hand no longer passes as the polish's
    let path = polished.join("best.json");
    let text = std::fs::read_to_string(&path).expect("best.json");
    let edited = text.replacen(&format!("\"ki\": {ki}"), "\"ki\": 1.0", 1);
    assert_ne!(edited, text);
    std::fs::write(&path, edited).expect("write");
    let v = ehatune(&["verify", dir, "--scenarios", "64", "--quiet"]);
    assert_eq!(v.status.code(), Some(2));
    let err = String::from_utf8_lossy(&v.stderr);
    assert!(err.contains("not those its polish found"), "{err}");
}

/// The polish gives the same gains, bit for bit, on one thread as on two.
#[test]
fn the_polish_does_not_depend_on_the_thread_count() {
    let (one, two) = (
        crate::TempDir::new("polish-1"),
        crate::TempDir::new("polish-2"),
    );
    let (a, b) = (tune(&one, "16", "1"), tune(&two, "16", "2"));
    assert_eq!(a["rerank"]["polish"], b["rerank"]["polish"]);
    assert_eq!(a["controller"], b["controller"]);
    assert_eq!(a["summary"], b["summary"]);
}

/// A re-ranking winner that meets `[verify]` on its 32 scenarios is scored again on 128 fresh
/// ones more before it is the result; where it misses there (its rates above half of what is
/// allowed, or their intervals above it) it is polished, on all 160.
#[test]
fn a_rerank_winner_that_meets_verify_is_confirmed_on_fresh_scenarios() {
    let dir = crate::TempDir::new("polish-confirm");
    // (a gentle integral: the winner does not hunt on the re-ranking's 32)
    let b = tune_ki(&dir, "16", "2", "300.0");
    let rr = &b["rerank"];
    let start = &rr["candidates"][0];
    assert!(
        num(start, "/limit_cycle_rate") + num(start, "/unsettled_rate") <= 0.01,
        "{start}"
    );
    let c = &rr["confirmation"];
    assert_eq!(num(c, "/scenarios"), 160.0, "{rr}");
    // no count of 160 shows 1 % with 95 % confidence (none of them: up to 2.3 %), so the
    // winner is polished on all 160, aiming at that as well as at half the rates
    assert_eq!(c["met"], false, "{rr}");
    let p = &rr["polish"];
    assert!(p.get("confirmed_on").is_none(), "{p}");
    assert_eq!(p["bounded"], true, "{p}");
    assert!(num(p, "/evaluations") <= 8.0, "{p}");
    assert_eq!(p["start"], start["index"], "{p}");
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report");
    assert!(report.contains("fresh soaked scenarios more"), "{report}");
}
