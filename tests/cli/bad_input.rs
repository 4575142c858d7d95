//! Every bad-input class exits 2 with a message naming the file, key and value.

use crate::ehatune;

/// `text` as file `name` in a temp folder of its own; the folder goes with the result.
fn write(name: &str, text: &str) -> (crate::TempDir, std::path::PathBuf) {
    let dir = crate::TempDir::new(&format!("bad-{name}"));
    std::fs::create_dir_all(&*dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    (dir, p)
}

fn fails_with(args: &[&str], needles: &[&str]) {
    let out = ehatune(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn missing_file() {
    fails_with(
        &["simulate", "experiments/nope.toml"],
        &["experiments/nope.toml", "cannot read"],
    );
}

#[test]
fn toml_syntax_error_names_line() {
    let (_dir, p) = write("syntax.toml", "[plant]\nmass = = 3\n");
    fails_with(
        &["analyze", p.to_str().expect("utf8")],
        &["syntax.toml", "line 2"],
    );
}

#[test]
fn unknown_key_with_suggestion() {
    let (_dir, p) = write("unknown.toml", "[controller]\nkpp = 3\n");
    fails_with(
        &["simulate", p.to_str().expect("utf8")],
        &["unknown.toml", "controller.kpp", "did you mean `kp`"],
    );
    fails_with(
        &[
            "simulate",
            "experiments/paper/p585.toml",
            "--set",
            "plant.mas=3",
        ],
        &["p585.toml", "plant.mas", "`mass`"],
    );
}

#[test]
fn wrong_type() {
    fails_with(
        &[
            "simulate",
            "experiments/paper/p585.toml",
            "--set",
            "plant.mass=heavy",
        ],
        &["plant.mass", "heavy"],
    );
    fails_with(
        &[
            "simulate",
            "experiments/paper/p585.toml",
            "--set",
            "friction.model=sticky",
        ],
        &["friction.model", "sticky"],
    );
}

#[test]
fn non_physical_values() {
    fails_with(
        &[
            "analyze",
            "experiments/paper/p585.toml",
            "--set",
            "plant.mass=-20",
        ],
        &["p585.toml", "plant.mass", "-20"],
    );
    fails_with(
        &[
            "analyze",
            "experiments/paper/p585.toml",
            "--set",
            "plant.bulk_modulus=0",
        ],
        &["plant.bulk_modulus", "0"],
    );
    fails_with(
        &[
            "analyze",
            "experiments/paper/p585.toml",
            "--set",
            "plant.leakage=-1e-15",
        ],
        &["plant.leakage"],
    );
    fails_with(
        &[
            "analyze",
            "experiments/paper/p585.toml",
            "--set",
            "plant.area=nan",
        ],
        &["plant.area", "NaN"],
    );
    fails_with(
        &[
            "analyze",
            "experiments/paper/p585.toml",
            "--set",
            "encoder.resolution=-1e-6",
        ],
        &["encoder.resolution"],
    );
    fails_with(
        &[
            "tune",
            "experiments/paper/calibrate.toml",
            "--set",
            "calibration.perturbation=0.7",
        ],
        &[
            "calibrate.toml",
            "calibration.perturbation",
            "0.7",
            "[0, 0.5)",
        ],
    );
    fails_with(
        &[
            "tune",
            "experiments/paper/calibrate.toml",
            "--set",
            "calibration.perturbation_stat=median",
        ],
        &["perturbation_stat", "median", "worst"],
    );
    // fixed calibration overrides must apply to the paper's experiments
    fails_with(
        &[
            "tune",
            "experiments/paper/calibrate-lugre.toml",
            "--set",
            "calibration.sets=[\"friction.model=sticky\"]",
        ],
        &["calibration.sets", "sticky", "p585.toml"],
    );
}

#[test]
fn malformed_set_and_usage() {
    fails_with(
        &[
            "simulate",
            "experiments/paper/p585.toml",
            "--set",
            "controller.kp",
        ],
        &["KEY=VALUE"],
    );
    let out = ehatune(&["simulate"]);
    assert_eq!(out.status.code(), Some(2));
    let out = ehatune(&["frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn search_bounds_are_checked_and_nothing_is_written() {
    let before = std::fs::read_dir(crate::root().join("results/sweep"))
        .map(|d| d.count())
        .unwrap_or(0);
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--set",
            "search.free.kp={ low = 1200.0, high = 300.0 }",
        ],
        &["sweep.toml", "search.free.kp", "low < high"],
    );
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--set",
            "search.free.switch_threshold={ low = 0.0, high = 2e-5, scale = \"log\" }",
        ],
        &["search.free.switch_threshold", "log-scale", "low > 0"],
    );
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--set",
            "scenarios.count=0",
        ],
        &["scenarios.count"],
    );
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--set",
            "controller.sample_time=0",
        ],
        &["controller.sample_time"],
    );
    fails_with(
        &[
            "tune",
            "experiments/default.toml",
            "--set",
            "plant.mass=nan",
        ],
        &["plant.mass", "NaN"],
    );
    let after = std::fs::read_dir(crate::root().join("results/sweep"))
        .map(|d| d.count())
        .unwrap_or(0);
    assert_eq!(before, after, "no results folder for an invalid experiment");
}

/// Sizes and rates that would fake a result or exhaust the machine are refused at once,
/// before anything is allocated or written.
#[test]
fn degenerate_sample_times_and_huge_sizes_are_refused_at_once() {
    let t0 = std::time::Instant::now();
    for ts in ["1e-19", "1e-12", "0.5"] {
        let set = format!("controller.sample_time={ts}");
        fails_with(
            &[
                "simulate",
                "experiments/paper/p585.toml",
                "--set",
                &set,
                "--json",
            ],
            &["controller.sample_time", "must be in [0.00001, 0.1] s"],
        );
        let d = crate::TempDir::new(&format!("bad-ts-{ts}"));
        fails_with(
            &[
                "sweep",
                "experiments/sweep.toml",
                "--set",
                &set,
                "--out",
                d.to_str().expect("utf8"),
            ],
            &["controller.sample_time"],
        );
        assert!(!d.exists(), "no run folder for an invalid experiment");
    }
    // a long sample time needs substeps short against the oil column's ≈ 300 rad/s mode
    fails_with(
        &[
            "simulate",
            "experiments/paper/p585.toml",
            "--set",
            "controller.sample_time=0.05",
        ],
        &[
            "numerics.substeps",
            "fastest mode of 296.4 rad/s",
            "numerics.substeps ≥ 15",
        ],
    );
    let ok = ehatune(&[
        "simulate",
        "experiments/paper/p585.toml",
        "--set",
        "controller.sample_time=0.05",
        "--set",
        "numerics.substeps=15",
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    // over the uncertain box: the lightest, stiffest plant is the fastest
    fails_with(
        &[
            "analyze",
            "experiments/default.toml",
            "--set",
            "controller.sample_time=0.05",
            "--set",
            "numerics.substeps=15",
        ],
        &["numerics.substeps ≥ 18", "plant.mass = 1.8000e1"],
    );
    fails_with(
        &[
            "simulate",
            "experiments/paper/p585.toml",
            "--set",
            "duration_s=3600",
            "--set",
            "controller.sample_time=1e-5",
        ],
        &["duration_s", "samples"],
    );
    let d = crate::TempDir::new("bad-huge");
    fails_with(
        &[
            "tune",
            "experiments/default.toml",
            "--set",
            "search.candidates=1000000000000",
            "--out",
            d.to_str().expect("utf8"),
        ],
        &["search.candidates", "1000000000000", "at most"],
    );
    fails_with(
        &[
            "tune",
            "experiments/default.toml",
            "--set",
            "search.candidates=9000000",
            "--set",
            "search.design=lhs",
            "--set",
            "scenarios.count=100000",
            "--out",
            d.to_str().expect("utf8"),
        ],
        &["search.candidates", "controller samples"],
    );
    // a Sobol design past its generator's 2^16 points would repeat (release) or panic (debug)
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--set",
            "search.candidates=65537",
            "--out",
            d.to_str().expect("utf8"),
        ],
        &["search.candidates", "65537", "sobol", "lhs"],
    );
    fails_with(
        &["bench", "--candidates", "1000000000000"],
        &["--candidates", "at most"],
    );
    fails_with(
        &[
            "simulate",
            "experiments/default.toml",
            "--scenarios",
            "1000000000000",
        ],
        &["--scenarios"],
    );
    // --threads beyond 256 is capped with a warning, not a stack overflow
    let capped = ehatune(&[
        "simulate",
        "experiments/default.toml",
        "--scenarios",
        "4",
        "--threads",
        "100000",
    ]);
    assert!(capped.status.success(), "{capped:?}");
    let err = String::from_utf8_lossy(&capped.stderr);
    assert!(err.contains("--threads 100000 capped at 256"), "{err}");
    assert!(
        t0.elapsed().as_secs() < 30,
        "refused at once, not after allocating"
    );
}

/// `RAYON_NUM_THREADS` beyond the cap is capped with a warning, not a stack overflow.
#[test]
fn a_huge_rayon_num_threads_is_capped() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .current_dir(crate::root())
        .env("RAYON_NUM_THREADS", "100000")
        .args(["simulate", "experiments/default.toml", "--scenarios", "4"])
        .output()
        .expect("run");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("capped at 256"));
}

/// No output may overwrite an input of the same command.
#[test]
fn an_output_over_an_input_is_refused() {
    let (_d, exp) = write(
        "x.toml",
        &std::fs::read_to_string(crate::root().join("experiments/paper/p585.toml")).expect("p585"),
    );
    let before = std::fs::read_to_string(&exp).expect("x.toml");
    let e = exp.to_str().expect("utf8");
    fails_with(&["simulate", e, "--trace", e], &["--trace", "is an input"]);
    fails_with(
        &["simulate", e, "--scenarios", "2", "--per-scenario", e],
        &["--per-scenario", "is an input"],
    );
    assert_eq!(std::fs::read_to_string(&exp).expect("x.toml"), before);
}

/// Out-of-range numbers are named as such and long values are cut; a folder that is not a run
/// is a usage error; a zero budget is refused before a run folder exists.
#[test]
fn long_values_missing_runs_and_a_zero_budget_are_usage_errors() {
    let n = format!("plant.mass={}", "9".repeat(309));
    let out = ehatune(&["simulate", "experiments/paper/p585.toml", "--set", &n]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains("out of range") && err.contains("(309 characters)"),
        "{err}"
    );
    assert!(err.len() < 400, "the value is cut: {} bytes", err.len());
    let empty = crate::TempDir::new("bad-empty-run");
    std::fs::create_dir_all(&*empty).expect("dir");
    for dir in ["no/such/run", empty.to_str().expect("utf8")] {
        for cmd in ["report", "export", "reproduce", "verify"] {
            fails_with(&[cmd, dir], &["is not a run folder"]);
        }
    }
    // --out through a regular file
    let f = crate::TempDir::new("bad-out-file");
    std::fs::create_dir_all(&*f).expect("dir");
    std::fs::write(f.join("plain"), "x").expect("file");
    let under = f.join("plain/run");
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--out",
            under.to_str().expect("utf8"),
        ],
        &["is a file, not a folder"],
    );
    let d = crate::TempDir::new("bad-budget");
    fails_with(
        &[
            "sweep",
            "experiments/sweep.toml",
            "--set",
            "search.max_evaluations=0",
            "--out",
            d.to_str().expect("utf8"),
        ],
        &["search.max_evaluations"],
    );
    assert!(!d.exists(), "no run folder");
}

/// `sweep OTHER.toml --resume RUN` names the mismatch instead of ignoring OTHER.toml.
#[test]
fn resume_with_another_experiment_is_refused() {
    let d = crate::TempDir::new("bad-resume-other");
    let run = d.to_str().expect("utf8");
    let out = ehatune(&[
        "sweep",
        "experiments/sweep.toml",
        "--quiet",
        "--out",
        run,
        "--set",
        "scenarios.count=2",
        "--set",
        "search.candidates=8",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    fails_with(
        &["sweep", "experiments/default.toml", "--resume", run],
        &[
            // the manifest holds the experiment file's absolute path
            "was run from /",
            "experiments/sweep.toml, not experiments/default.toml",
        ],
    );
    assert!(
        ehatune(&["sweep", "experiments/sweep.toml", "--resume", run])
            .status
            .success()
    );
}

/// A signal CSV is checked like a fit trace: the header, increasing times, finite values;
/// exit 2 naming the experiment, the key, the file, the line and the column.
#[test]
fn signal_csv_names_file_line_and_column() {
    let tmp = super::TempDir::new("signal-csv");
    std::fs::create_dir_all(&*tmp).expect("temp folder");
    let csv = tmp.join("ref.csv");
    let exp = tmp.join("exp.toml");
    std::fs::write(
        &exp,
        format!("[reference]\ncsv = {:?}\n", csv.to_str().expect("UTF-8")),
    )
    .expect("write");
    for (text, want) in [
        ("time,x\n0,0\n", "line 1: header `time,x`"),
        (
            "t_s,value\n0,0\n0.5,1e-3\n0.4,2e-3\n",
            "line 4, column t_s: 0.4",
        ),
        ("t_s,value\n0,0\n1,nan\n", "line 3, column value: `nan`"),
        ("t_s,value\n", "needs at least one data row"),
    ] {
        std::fs::write(&csv, text).expect("write");
        let out = super::ehatune(&["simulate", exp.to_str().expect("UTF-8")]);
        assert_eq!(out.status.code(), Some(2), "{text:?}: {out:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(want) && err.contains("reference.csv") && err.contains("ref.csv"),
            "{text:?}: {err}"
        );
    }
    std::fs::write(&csv, "t_s,value\n0,0\n0.1,1e-3\n").expect("write");
    let ok = super::ehatune(&["simulate", exp.to_str().expect("UTF-8")]);
    assert!(ok.status.success(), "{ok:?}");
}
