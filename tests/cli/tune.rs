//! `sweep` and `tune`: results folder, determinism across thread counts, the best.json
//! contract, and the tuned controller against the paper's on held-out scenarios.

use std::path::Path;

use crate::{ehatune, num, SMALL};

fn tmp(name: &str) -> crate::TempDir {
    crate::TempDir::new(&format!("tune-{name}"))
}

fn run_ok(args: &[&str]) {
    let out = ehatune(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn read(dir: &Path, f: &str) -> String {
    std::fs::read_to_string(dir.join(f))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.join(f).display()))
}

fn small(cmd: &str, exp: &str, out: &Path, threads: &str, extra: &[&str]) {
    let mut args = vec![
        cmd,
        exp,
        "--quiet",
        "--threads",
        threads,
        "--out",
        out.to_str().expect("utf8"),
    ];
    args.extend(SMALL);
    args.extend(extra);
    run_ok(&args);
}

#[test]
fn sweep_is_byte_identical_on_one_and_two_threads() {
    let (a, b) = (tmp("sw1"), tmp("sw2"));
    small("sweep", "experiments/sweep.toml", &a, "1", &[]);
    small("sweep", "experiments/sweep.toml", &b, "2", &[]);
    for f in ["evaluations.csv", "best.json", "history.csv"] {
        assert_eq!(read(&a, f), read(&b, f), "{f}");
    }
    let csv = read(&a, "evaluations.csv");
    assert_eq!(csv.lines().count(), 25, "header + 24 candidates");
    assert!(csv.lines().next().is_some_and(
        |h| h.starts_with("index,stage,ki,kp,switch_threshold,switched_gain,objective,")
    ));
    let m: serde_json::Value =
        serde_json::from_str(&read(&a, "manifest.json")).expect("manifest JSON");
    assert_eq!(m["status"], "complete");
    assert_eq!(m["evaluations"], 24);
    assert!(m["experiment_sha256"]
        .as_str()
        .is_some_and(|s| s.len() == 64));
}

#[test]
fn tune_is_byte_identical_and_best_json_has_the_contract() {
    let (a, b) = (tmp("t1"), tmp("t2"));
    small("tune", "experiments/default.toml", &a, "1", &[]);
    small("tune", "experiments/default.toml", &b, "2", &[]);
    for f in ["evaluations.csv", "best.json", "history.csv"] {
        assert_eq!(read(&a, f), read(&b, f), "{f}");
    }
    let best: serde_json::Value = serde_json::from_str(&read(&a, "best.json")).expect("best JSON");
    for k in [
        "kp",
        "switched_gain",
        "switch_threshold",
        "ki",
        "integral_threshold",
    ] {
        num(&best, &format!("/parameters/{k}"));
    }
    for p in [
        "/objective",
        "/holdout_objective",
        "/baselines/p585/objective",
        "/baselines/p585/holdout_objective",
        "/baselines/nl_p/objective",
        "/baselines/nl_p/holdout_objective",
    ] {
        assert!(num(&best, p).is_finite(), "{p}");
    }
    assert_eq!(
        best["feasible"], true,
        "the reported best meets the constraints"
    );
    assert!(read(&a, "evaluations.csv").contains(",nelder-mead,"));
}

#[test]
fn particle_swarm_and_annealing_are_seeded_from_the_experiment() {
    for opt in ["particle-swarm", "simulated-annealing"] {
        let (a, b) = (tmp(&format!("{opt}1")), tmp(&format!("{opt}2")));
        let set = format!("search.optimizer={opt}");
        let extra = [
            "--set",
            set.as_str(),
            "--set",
            "search.particles=4",
            "--set",
            "search.iterations=3",
        ];
        small("tune", "experiments/default.toml", &a, "2", &extra);
        small("tune", "experiments/default.toml", &b, "1", &extra);
        assert_eq!(
            read(&a, "evaluations.csv"),
            read(&b, "evaluations.csv"),
            "{opt}"
        );
        let stage = if opt == "particle-swarm" {
            ",particle-swarm,"
        } else {
            ",annealing,"
        };
        assert!(read(&a, "evaluations.csv").contains(stage), "{opt}");
    }
}

#[test]
fn evaluation_budget_is_respected() {
    let a = tmp("budget");
    small(
        "tune",
        "experiments/default.toml",
        &a,
        "2",
        &["--set", "search.max_evaluations=30"],
    );
    assert_eq!(read(&a, "evaluations.csv").lines().count(), 31);
}

#[test]
fn a_used_run_folder_is_refused_and_no_free_parameters_is_an_input_error() {
    let a = tmp("used");
    small("sweep", "experiments/sweep.toml", &a, "2", &[]);
    let out = ehatune(&[
        "sweep",
        "experiments/sweep.toml",
        "--quiet",
        "--out",
        a.to_str().expect("utf8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("already exists"));
    let out = ehatune(&[
        "tune",
        "experiments/paper/p585.toml",
        "--quiet",
        "--out",
        tmp("nofree").to_str().expect("utf8"),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("search.free"));
    assert!(!tmp("nofree").exists(), "nothing written for invalid input");
}

#[test]
fn default_tune_beats_the_papers_nl_p_on_held_out_scenarios() {
    let a = tmp("default");
    run_ok(&[
        "tune",
        "experiments/default.toml",
        "--quiet",
        "--out",
        a.to_str().expect("utf8"),
    ]);
    let best: serde_json::Value = serde_json::from_str(&read(&a, "best.json")).expect("best JSON");
    let tuned = num(&best, "/holdout_objective");
    let nl_p = num(&best, "/baselines/nl_p/holdout_objective");
    assert!(
        tuned < nl_p,
        "tuned {tuned} vs NL-P {nl_p} on the held-out set"
    );
    assert!(num(&best, "/objective") < num(&best, "/baselines/nl_p/objective"));
}

#[test]
fn report_is_written_and_reproduce_detects_an_edited_row() {
    let a = tmp("repro");
    small("tune", "experiments/default.toml", &a, "2", &[]);
    let md = read(&a, "report.md");
    for svg in [
        "step.svg",
        "step_zoom.svg",
        "settling.svg",
        "convergence.svg",
        "pareto.svg",
        "bode_mag.svg",
        "bode_phase.svg",
    ] {
        assert!(
            md.contains(&format!("]({svg})")),
            "report.md references {svg}"
        );
        assert!(read(&a, svg).contains("<svg"), "{svg} is an SVG");
    }
    assert!(
        md.contains("V/count") && md.contains("counts"),
        "gains in firmware units"
    );
    let html = read(&a, "report.html");
    assert!(
        html.contains("<svg") && !html.contains("src=\""),
        "SVGs are inlined"
    );

    let out = ehatune(&[
        "reproduce",
        a.to_str().expect("utf8"),
        "--out",
        tmp("repro-again").to_str().expect("utf8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("byte-identical"));

    // tamper with row 3 and reproduce again: its checksum names the row before anything
    // is re-run (exit 2)
    let csv = read(&a, "evaluations.csv");
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    lines[4] = lines[4].replacen(",design,", ",design,9", 1);
    std::fs::write(a.join("evaluations.csv"), lines.join("\n") + "\n").expect("write");
    let out = ehatune(&[
        "reproduce",
        a.to_str().expect("utf8"),
        "--out",
        tmp("repro-3").to_str().expect("utf8"),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("evaluations.csv: row 3 (line 5) does not match its checksum"),
        "{err}"
    );
}

/// The console, best.json, report.md and the firmware export state the same margins: the
/// worst over the schedule and the uncertain plant; `analyze` at that plant gives it again.
#[test]
fn console_best_json_report_and_export_agree_on_the_margins() {
    let d = tmp("margins");
    let mut args = vec!["tune", "experiments/default.toml", "--threads", "2"];
    let out_dir = d.to_str().expect("utf8").to_owned();
    args.extend(["--out", &out_dir]);
    args.extend(SMALL);
    let out = ehatune(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let console = String::from_utf8_lossy(&out.stdout).into_owned();
    let best: serde_json::Value = serde_json::from_str(&read(&d, "best.json")).expect("best");
    let gm = num(&best, "/summary/min_gain_margin_db");
    let pm = num(&best, "/summary/min_phase_margin_deg");
    assert!(
        gm >= 10.0 && pm >= 60.0,
        "a feasible best meets the robust constraint: {gm} {pm}"
    );
    let at = &best["summary"]["min_gain_margin_at"];
    let mass = num(at, "/plant.mass");
    let beta = num(at, "/plant.bulk_modulus");
    assert_eq!(
        (mass, beta),
        (25.0, 1.68e8),
        "the heaviest, softest plant has the smallest gain margin"
    );
    // console: the tuned row's GM and PM columns
    let row = console
        .lines()
        .find(|l| l.trim_start().starts_with("tuned "))
        .expect("tuned row");
    let cols: Vec<&str> = row.split_whitespace().collect();
    let n = cols.len();
    assert_eq!(cols[n - 2], format!("{gm:.1}"), "{row}");
    assert_eq!(cols[n - 1], format!("{pm:.1}"), "{row}");
    assert!(console.contains("worst over the schedule's regions and the uncertain plant"));
    // report: the tuned row of the comparison table, and the margins table's worst values
    let report = read(&d, "report.md");
    let trow = report
        .lines()
        .find(|l| l.starts_with("| tuned |"))
        .expect("report row");
    let cells: Vec<&str> = trow.split('|').map(str::trim).collect();
    // … GM, PM, disk GM / PM, stable, then the empty cell after the last `|`
    let n = cells.len();
    assert_eq!(cells[n - 5], format!("{gm:.1}"), "{trow}");
    assert_eq!(cells[n - 4], format!("{pm:.1}"), "{trow}");
    assert_eq!(cells[n - 2], "yes", "stable: {trow}");
    let disk: Vec<f64> = cells[n - 3]
        .split(" / ")
        .map(|v| v.parse().expect("disk margins"))
        .collect();
    // a disk margin varies gain and phase together: never above the classical margins
    assert!(disk[0] < gm && disk[1] < pm, "{trow}");
    assert!(
        report.contains(&format!("| {gm:.2} |")),
        "margins table has {gm:.2}"
    );
    // export: JSON and the C header
    let j: serde_json::Value =
        serde_json::from_str(&read(&d, "firmware/controller.json")).expect("export");
    assert_eq!(num(&j, "/margins/min_gain_margin_db"), gm);
    assert_eq!(num(&j, "/margins/min_phase_margin_deg"), pm);
    let h = read(&d, "firmware/ehatune_controller.h");
    assert!(
        h.contains(&format!("#define EHATUNE_MIN_GAIN_MARGIN_DB {gm:?}")),
        "{h}"
    );
    // analyze at that plant: its nominal margin there is the worst the run reported
    let a = crate::json(&[
        "analyze",
        "experiments/default.toml",
        "--controller",
        &out_dir,
        "--set",
        "plant.mass=25",
        "--set",
        "plant.bulk_modulus=1.68e8",
        "--json",
    ]);
    let worst_nominal = a["regions"]
        .as_array()
        .expect("regions")
        .iter()
        .map(|r| num(r, "/continuous/gain_margin_db"))
        .fold(f64::INFINITY, f64::min);
    assert_eq!(worst_nominal, gm);
}
