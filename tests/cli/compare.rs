//! `compare`: runs side by side, and their overlaid step responses.

use super::{ehatune, TempDir, SMALL};

#[test]
fn compare_shows_two_runs_side_by_side() {
    let tmp = TempDir::new("compare");
    let (a, b) = (tmp.join("a"), tmp.join("b"));
    for (dir, seed) in [(&a, "seed=1"), (&b, "seed=2")] {
        let mut args = vec![
            "tune",
            "experiments/default.toml",
            "--quiet",
            "--set",
            seed,
            "--out",
        ];
        args.push(dir.to_str().expect("UTF-8"));
        args.extend(SMALL);
        let o = ehatune(&args);
        assert!(o.status.success(), "{o:?}");
    }
    let svg = tmp.join("cmp.svg");
    let (a_s, b_s) = (a.to_str().expect("UTF-8"), b.to_str().expect("UTF-8"));
    let out = ehatune(&["compare", a_s, b_s, "--plot", svg.to_str().expect("UTF-8")]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8_lossy(&out.stdout);
    for want in [
        "A: ",
        "B: ",
        "kp",
        "held-out objective",
        "min GM (dB)",
        "settling p90 (s)",
    ] {
        assert!(text.contains(want), "no `{want}` in:\n{text}");
    }
    // each run's best kp, as best.json has it
    for dir in [&a, &b] {
        let best: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("best.json")).expect("best"))
                .expect("JSON");
        let kp = best["parameters"]["kp"].as_f64().expect("kp");
        assert!(
            text.contains(&format!("{kp:.5e}")),
            "kp {kp} not shown:\n{text}"
        );
    }
    let plot = std::fs::read_to_string(&svg).expect("the plot");
    assert!(plot.contains("10 mm step") && plot.contains("position − target (µm)"));
    let json = ehatune(&["compare", a_s, b_s, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON");
    assert_eq!(v.as_array().map(Vec::len), Some(2));
    // one run, or a folder that is not a run: usage errors
    assert_eq!(ehatune(&["compare", a_s]).status.code(), Some(2));
    let not_run = ehatune(&["compare", a_s, tmp.to_str().expect("UTF-8")]);
    assert_eq!(not_run.status.code(), Some(2), "{not_run:?}");
    // the plot may not overwrite a file of a run
    let over = ehatune(&[
        "compare",
        a_s,
        b_s,
        "--plot",
        a.join("best.json").to_str().expect("UTF-8"),
    ]);
    assert_eq!(over.status.code(), Some(2), "{over:?}");
}

/// `RUN_DIR#ROW` compares a row of a run (a front point, say) instead of its best: scored on
/// the run's tuning and held-out scenarios, soaked, as best.json scores the best, so the
/// best's own row gives best.json's figures.
#[test]
fn compare_takes_any_row_of_a_run() {
    let tmp = TempDir::new("compare-row");
    let run = tmp.join("run");
    let mut args = vec![
        "tune",
        "experiments/default.toml",
        "--quiet",
        "--out",
        run.to_str().expect("UTF-8"),
    ];
    args.extend(SMALL);
    let o = ehatune(&args);
    assert!(o.status.success(), "{o:?}");
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("best.json")).expect("best"))
            .expect("JSON");
    let index = best["index"].as_u64().expect("index");
    let r = run.to_str().expect("UTF-8");
    let (at_best, other) = (format!("{r}#{index}"), format!("{r}#{}", (index + 1) % 20));
    let json = ehatune(&["compare", r, &at_best, &other, "--json"]);
    assert!(json.status.success(), "{json:?}");
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON");
    let runs = v.as_array().expect("runs");
    assert_eq!(runs.len(), 3);
    assert_eq!(runs[1]["candidate"], index);
    assert_eq!(runs[2]["candidate"], (index + 1) % 20);
    // the best's row scored again: best.json's figures, bit for bit (best.json alone has the
    // held-out interval)
    let (summary, again) = (&runs[0]["summary"], &runs[1]["summary"]);
    for key in [
        "objective",
        "holdout_objective",
        "raw_objective",
        "holdout_raw_objective",
        "feasible",
        "settling_time_s_median",
        "settling_time_s_percentile",
        "limit_cycle_rate",
        "unsettled_rate",
        "min_gain_margin_db",
        "min_phase_margin_deg",
        "stable",
    ] {
        assert_eq!(summary[key], again[key], "{key}: {summary} against {again}");
    }
    assert_eq!(summary, &best["summary"]);
    // another row is another controller, with its own gains and figures
    assert_ne!(runs[2]["parameters"], runs[0]["parameters"]);
    assert_ne!(
        runs[2]["summary"]["raw_objective"],
        summary["raw_objective"]
    );
    // a row that is not a number, or past the file's end: usage errors naming it
    for (bad, want) in [
        (format!("{r}#best"), "not `best`"),
        (format!("{r}#99999"), "99999"),
    ] {
        let o = ehatune(&["compare", r, &bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {o:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{bad}: {err}");
    }
}
