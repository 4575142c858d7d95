//! The front of the objective against a margin (`[search] pareto`): a constraint sweep after
//! the search, pareto.csv / pareto.json, the report's section, and any front row exported.

use super::{ehatune, TempDir, SMALL};

const FRONT: &str = "experiments/front.toml";

fn tune(out: &std::path::Path, threads: &str) -> std::process::Output {
    let mut args = vec![
        "tune",
        FRONT,
        "--quiet",
        "--threads",
        threads,
        "--out",
        out.to_str().expect("UTF-8"),
        "--set",
        "search.pareto_iterations=4",
        "--set",
        "search.pareto_levels=[6.0, 10.0, 14.0]",
        "--set",
        "search.rerank.scenarios=8",
    ];
    args.extend(SMALL);
    let o = ehatune(&args);
    assert!(o.status.success(), "{o:?}");
    o
}

#[test]
fn a_front_is_searched_written_reported_and_any_point_exported() {
    let tmp = TempDir::new("front");
    let (a, b) = (tmp.join("a"), tmp.join("b"));
    tune(&a, "1");
    tune(&b, "2");
    // the thread count changes no byte of the front or of the rows behind it
    for f in ["pareto.csv", "pareto.json", "evaluations.csv"] {
        let x = std::fs::read(a.join(f)).expect(f);
        assert_eq!(
            x,
            std::fs::read(b.join(f)).expect(f),
            "{f} differs between 1 and 2 threads"
        );
    }
    let csv = std::fs::read_to_string(a.join("pareto.csv")).expect("pareto.csv");
    let mut lines = csv.lines();
    let head = lines.next().expect("header");
    assert!(
        head.starts_with("row,") && head.ends_with(",objective,gain_margin_db,disk_gain_margin_db"),
        "{head}"
    );
    let points: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert!(
        points.len() >= 2,
        "a front of {} points:\n{csv}",
        points.len()
    );
    // non-dominated: by the margin ascending, no point is better in both objective and margins
    let n = points[0].len();
    for (i, p) in points.iter().enumerate() {
        for (j, q) in points.iter().enumerate() {
            let dominates = q[n - 3] <= p[n - 3]
                && q[n - 2] >= p[n - 2]
                && q[n - 1] >= p[n - 1]
                && (q[n - 3] < p[n - 3] || q[n - 2] > p[n - 2] || q[n - 1] > p[n - 1]);
            assert!(
                i == j || !dominates,
                "row {} dominates row {}:\n{csv}",
                q[0],
                p[0]
            );
        }
        // the disk gain margin never exceeds the classical one
        assert!(p[n - 1] <= p[n - 2] + 1e-9, "{p:?}");
    }
    // every front row is a row of evaluations.csv, of the sweep's stage
    let evals = std::fs::read_to_string(a.join("evaluations.csv")).expect("evaluations.csv");
    let stage_of = |row: usize| {
        evals
            .lines()
            .find(|l| l.split(',').next() == Some(&row.to_string()))
            .and_then(|l| l.split(',').nth(1).map(str::to_owned))
    };
    for p in &points {
        assert_eq!(
            stage_of(p[0] as usize).as_deref(),
            Some("front"),
            "row {}",
            p[0]
        );
    }
    let json = std::fs::read_to_string(a.join("pareto.json")).expect("pareto.json");
    let v: serde_json::Value = serde_json::from_str(&json).expect("JSON");
    assert_eq!(v["constraint"], 10.0);
    assert_eq!(v["levels"], serde_json::json!([10.0, 6.0, 14.0]));
    assert_eq!(v["relaxed"].as_array().map(Vec::len), Some(3));
    let names: Vec<&str> = v["baselines"]
        .as_array()
        .expect("baselines")
        .iter()
        .filter_map(|b| b["name"].as_str())
        .collect();
    assert!(names.contains(&"nl_p"), "{names:?}");
    let md = std::fs::read_to_string(a.join("report.md")).expect("report.md");
    assert!(md.contains("## The price of the margin"), "{md}");
    assert!(
        md.contains("**Held on for the soak:** the experiment asks gain_margin_db ≥ 10 dB"),
        "{md}"
    );
    assert!(
        md.contains("On the search's short episodes the same reads: the experiment asks"),
        "{md}"
    );
    // the front again on soaked scenarios, the run's result among its rows
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("best.json")).expect("best.json"))
            .expect("JSON");
    let soaked = &v["soaked"];
    assert_eq!(soaked["scenarios"], 8, "{soaked}");
    assert!(
        soaked["soak_s"].as_f64().expect("soak_s") >= 10.0,
        "{soaked}"
    );
    assert_eq!(soaked["result"], best["index"], "{soaked}");
    let scored = soaked["scored"].as_array().expect("scored");
    let result = scored
        .iter()
        .find(|p| p["row"] == best["index"])
        .expect("the run's result is scored on the soak");
    // on the re-ranking's scenarios and soak, the result scores what the re-ranking gave it
    let rerank = &best["rerank"];
    if rerank["soak_s"] == soaked["soak_s"] {
        let mine = (rerank["candidates"].as_array().expect("candidates"))
            .iter()
            .find(|c| c["index"] == best["index"])
            .expect("the result was re-ranked");
        if mine["feasible"] == true {
            assert_eq!(mine["rerank_objective"], result["objective"], "{soaked}");
        }
    }
    // the soaked curve: scored, feasible rows, the objective rising with the margin
    let curve = soaked["curve"].as_array().expect("curve");
    assert!(!curve.is_empty(), "{soaked}");
    for w in curve.windows(2) {
        assert!(
            w[1][1].as_f64() > w[0][1].as_f64() && w[1][2].as_f64() >= w[0][2].as_f64(),
            "{soaked}"
        );
    }
    for c in curve {
        let p = (scored.iter())
            .find(|p| p["row"] == c[0])
            .expect("a curve row is a scored row");
        assert_eq!(p["feasible"], true, "{p}");
    }
    assert!(a.join("front.svg").exists());
    // the front point with the lowest margin exported by its row (forced: it may be below the
    // experiment's 10 dB)
    let row = (points[0][0] as usize).to_string();
    let out = tmp.join("fw.json");
    let o = ehatune(&[
        "export",
        a.to_str().expect("UTF-8"),
        "--format",
        "json",
        "--candidate",
        &row,
        "--force",
        "--out",
        out.to_str().expect("UTF-8"),
    ]);
    assert!(o.status.success(), "{o:?}");
    let fw = std::fs::read_to_string(&out).expect("fw.json");
    assert!(fw.contains(&format!("\"candidate\": {row}")), "{fw}");
}

#[test]
fn a_front_that_is_not_the_objective_against_a_second_quantity_is_refused() {
    for (set, why) in [
        (
            "search.pareto=[\"gain_margin_db\", \"objective\"]",
            "the objective against a second quantity",
        ),
        (
            "search.pareto=[\"objective\", \"objective\"]",
            "QUANTITY one of",
        ),
        // a term counts in the non-dominated set, but the sweep holds a margin or a limit
        (
            "search.pareto=[\"objective\", \"settling_time_s\"]",
            "later entries may also be the metrics and rates",
        ),
        (
            "search.pareto=[\"objective\", \"margin\"]",
            "unknown front quantity `margin`: one of objective, gain_margin_db",
        ),
        ("search.pareto_levels=[]", "non-empty"),
        (
            "search.pareto=[\"objective\", \"peak_dp\"]\nsearch.pareto_levels=[-1.0]",
            "positive levels",
        ),
    ] {
        let mut args = vec!["tune", FRONT, "--out", "/nonexistent/never"];
        for one in set.split('\n') {
            args.extend(["--set", one]);
        }
        let o = ehatune(&args);
        assert_eq!(o.status.code(), Some(2), "{set}: {o:?}");
        assert!(!std::path::Path::new("/nonexistent/never").exists());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("search.pareto") && err.contains(why),
            "{set}: {err}"
        );
    }
    // a limit has no default levels (the main job sets none)
    let o = ehatune(&[
        "tune",
        "experiments/default.toml",
        "--set",
        "search.pareto=[\"objective\", \"effort\"]",
        "--out",
        "/nonexistent/never",
    ]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("search.pareto_levels")
            && err.contains("a front over effort needs its levels"),
        "{err}"
    );
}

/// A front tune stopped by SIGINT inside the sweep and resumed ends byte for byte as the
/// uninterrupted one: the sweep's rows replay from the run folder and the levels go on.
/// A front over a limit (the worst peak ΔP, held at most each level): the sweep relaxes the
/// experiment's own limit upwards, then tightens it, and the front trades a lower objective
/// for a higher peak pressure.
#[test]
fn a_front_over_the_peak_pressure_holds_it_at_most_each_level() {
    let tmp = TempDir::new("front-dp");
    let out = tmp.join("run");
    let mut args = vec![
        "tune",
        FRONT,
        "--quiet",
        "--out",
        out.to_str().expect("UTF-8"),
        "--set",
        "search.pareto=[\"objective\", \"peak_dp\", \"settling_time_s\"]",
        "--set",
        "search.pareto_levels=[4e5, 6e5, 9e5]",
        "--set",
        "objective.max_peak_dp_pa=6e5",
        "--set",
        "search.pareto_iterations=4",
        "--set",
        "search.rerank.scenarios=8",
    ];
    args.extend(SMALL);
    let o = ehatune(&args);
    assert!(o.status.success(), "{o:?}");
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("pareto.json")).expect("pareto.json"),
    )
    .expect("JSON");
    // relaxing 6e5 Pa upwards first, then tightening below it
    assert_eq!(v["levels"], serde_json::json!([6e5, 9e5, 4e5]), "{v}");
    assert_eq!(v["constraint"], 6e5);
    // relaxing a limit raises it by 10, 20 and 40 %
    let levels: Vec<f64> = (v["relaxed"].as_array().expect("relaxed"))
        .iter()
        .filter_map(|r| r["level"].as_f64())
        .collect();
    assert_eq!(levels.len(), 3, "{v}");
    for (l, want) in levels.iter().zip([6.6e5, 7.2e5, 8.4e5]) {
        assert!((l - want).abs() < 1e-6, "{levels:?}");
    }
    // the curve: a higher peak pressure buys a lower objective, never the other way
    let curve = v["curve"].as_array().expect("curve");
    assert!(!curve.is_empty(), "{v}");
    for w in curve.windows(2) {
        let (o0, o1) = (w[0][1].as_f64(), w[1][1].as_f64());
        let (q0, q1) = (w[0][2].as_f64(), w[1][2].as_f64());
        assert!(q1 >= q0 && o1 < o0, "{curve:?}");
    }
    // a term of the objective as a third quantity: its column, and no front point beaten in
    // all three (the objective, the peak pressure and the mean settling time, all minimised)
    let csv = std::fs::read_to_string(out.join("pareto.csv")).expect("pareto.csv");
    let mut lines = csv.lines();
    let head = lines.next().expect("header");
    assert!(
        head.ends_with(",objective,peak_dp,settling_time_s"),
        "{head}"
    );
    let pts: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect();
    assert!(!pts.is_empty(), "{csv}");
    let n = pts[0].len();
    for p in &pts {
        for q in &pts {
            let no_worse = (n - 3..n).all(|k| q[k] <= p[k]);
            let better = (n - 3..n).any(|k| q[k] < p[k]);
            assert!(
                !(no_worse && better),
                "row {} dominates row {}:\n{csv}",
                q[0],
                p[0]
            );
        }
    }
    let md = std::fs::read_to_string(out.join("report.md")).expect("report.md");
    assert!(md.contains("## The price of a lower peak pressure"), "{md}");
    assert!(
        md.contains("peak_dp at most 600000, 900000, 400000 Pa"),
        "{md}"
    );
    assert!(
        md.contains("the experiment asks peak_dp ≤ 600000 Pa"),
        "{md}"
    );
}

#[test]
fn an_interrupted_front_resumes_to_the_same_front() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let tmp = TempDir::new("front-resume");
    let args = |out: &std::path::Path| -> Vec<String> {
        let mut a: Vec<String> = ["tune", FRONT, "--quiet", "--threads", "2", "--out"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        a.push(out.to_str().expect("UTF-8").into());
        for kv in [
            "scenarios.count=16",
            "search.candidates=24",
            "search.iterations=8",
            "search.starts=1",
            "search.pareto_iterations=40",
            "search.pareto_levels=[4.0, 6.0, 8.0, 10.0, 12.0, 14.0]",
            "search.rerank.scenarios=8",
        ] {
            a.extend(["--set".into(), kv.into()]);
        }
        a
    };
    let rows = |dir: &std::path::Path| -> Vec<String> {
        std::fs::read_to_string(dir.join("evaluations.csv"))
            .map(|t| t.lines().skip(1).map(String::from).collect())
            .unwrap_or_default()
    };
    let a = tmp.join("a");
    let o = ehatune(&args(&a).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(o.status.success(), "{o:?}");
    let all = rows(&a);
    let search = all.iter().filter(|r| !r.contains(",front,")).count();
    assert!(
        all.len() > search + 200,
        "{} rows, {search} before the front",
        all.len()
    );
    // stopped a hundred rows into the sweep
    let b = tmp.join("b");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(args(&b))
        .current_dir(super::root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("ehatune starts");
    let t0 = Instant::now();
    while rows(&b).len() < search + 100 && t0.elapsed() < Duration::from_secs(60) {
        assert!(
            child.try_wait().ok().flatten().is_none(),
            "ended before the sweep"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(ok.success());
    let out = child.wait_with_output().expect("exits");
    assert_eq!(out.status.code(), Some(130), "{out:?}");
    let kept = rows(&b).len();
    assert!(
        kept > search && kept < all.len(),
        "stopped inside the sweep: {kept} rows of {}",
        all.len()
    );
    let o = ehatune(&["tune", "--resume", b.to_str().expect("UTF-8"), "--quiet"]);
    assert!(o.status.success(), "{o:?}");
    for f in ["evaluations.csv", "pareto.csv", "pareto.json", "best.json"] {
        assert!(
            std::fs::read(a.join(f)).expect(f) == std::fs::read(b.join(f)).expect(f),
            "{f} differs between the uninterrupted and the resumed run"
        );
    }
}
