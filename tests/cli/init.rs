//! `init`: a new user's experiment folder runs as written.

use super::{ehatune, TempDir, SMALL};

fn ok(args: &[&str]) -> String {
    let out = ehatune(args);
    assert!(out.status.success(), "{args:?}: {out:?}");
    String::from_utf8(out.stdout).expect("UTF-8")
}

/// The rig template's files run `analyze`, `simulate` and a small `tune` unchanged, and every
/// plant key is in rig.toml with its default.
#[test]
fn init_output_analyzes_simulates_and_tunes_unchanged() {
    let tmp = TempDir::new("init-rig");
    let dir = tmp.join("my-rig");
    let d = dir.to_str().expect("UTF-8 path");
    ok(&["init", d]);
    let rig = std::fs::read_to_string(dir.join("rig.toml")).expect("rig.toml");
    for key in [
        "mass = 20.0  # kg",
        "area = 5.05e-4  # m²",
        "bulk_modulus = 2.1e8  # Pa",
        "u_max = 10.0  # V",
        "resolution = 1e-6  # m",
        "sample_time = 0.001  # s",
        "kp = 585.0  # V/m",
        "# relief_pressure =",
    ] {
        assert!(rig.contains(key), "rig.toml lacks `{key}`:\n{rig}");
    }
    assert!(rig.starts_with("#:schema experiment.schema.json\n"));
    assert!(dir.join("experiment.schema.json").is_file());
    let rig_path = dir.join("rig.toml");
    let rig_path = rig_path.to_str().expect("UTF-8");
    let analysis = ok(&["analyze", rig_path]);
    assert!(analysis.contains("25.81"), "{analysis}"); // GM of P 585, dB
    let sim = ok(&["simulate", rig_path, "--json"]);
    let v: serde_json::Value = serde_json::from_str(&sim).expect("JSON");
    let rise = v["rise_time_s"].as_f64().expect("a 10 mm step rises");
    assert!((0.2..0.4).contains(&rise), "rise {rise} s");
    let tune = dir.join("tune.toml");
    let out = dir.join("run");
    let mut args = vec![
        "tune",
        tune.to_str().expect("UTF-8"),
        "--quiet",
        "--out",
        out.to_str().expect("UTF-8"),
    ];
    args.extend(SMALL);
    ok(&args);
    for f in ["best.json", "report.md", "firmware/ehatune_controller.h"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // fit names the trace the user has not recorded yet
    let fit = ehatune(&["fit", dir.join("fit.toml").to_str().expect("UTF-8")]);
    assert_eq!(fit.status.code(), Some(2), "{fit:?}");
    let err = String::from_utf8_lossy(&fit.stderr);
    assert!(
        err.contains("cannot read trace") && err.contains("step-10mm.csv"),
        "{err}"
    );
}

/// A folder that is not empty is refused and left as it was; the paper template analyzes.
#[test]
fn init_refuses_a_non_empty_folder() {
    let tmp = TempDir::new("init-refuse");
    let d = tmp.to_str().expect("UTF-8");
    ok(&["init", d, "--template", "paper"]);
    let before = std::fs::read_to_string(tmp.join("rig.toml")).expect("rig.toml");
    assert!(before.contains("paper's EHA"), "{before}");
    ok(&["analyze", tmp.join("tune.toml").to_str().expect("UTF-8")]);
    let again = ehatune(&["init", d]);
    assert_eq!(again.status.code(), Some(2), "{again:?}");
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("not empty") && err.contains(d), "{err}");
    assert_eq!(
        std::fs::read_to_string(tmp.join("rig.toml")).expect("rig.toml"),
        before
    );
}

/// The template on a heavy, sticky rig whose episodes are far too short: the design scores
/// one value, the tune says so, writes no firmware unless `--force`, and its ranges follow
/// the rig's values (no out-of-range warning for a 45 kg rig); a `rel` range and its
/// fitted.toml placeholder make the tune run with no edit.
#[test]
fn a_flat_search_writes_no_firmware_unless_forced() {
    let tmp = TempDir::new("init-flat");
    let dir = tmp.join("heavy");
    let d = dir.to_str().expect("UTF-8 path");
    ok(&["init", d]);
    let tune = dir.join("tune.toml");
    let tune = tune.to_str().expect("UTF-8");
    let sets = [
        "plant.mass=45",
        "plant.bulk_modulus=1.2e8",
        "friction.coulomb=25",
        "friction.static=45",
        "friction.viscous=2000",
        "duration_s=1.0",
        "search.candidates=64",
        "search.iterations=5",
        "search.starts=1",
        "verify.scenarios=64",
    ];
    let run = |out: &str, force: bool| {
        let out = dir.join(out);
        let mut args = vec![
            "tune",
            tune,
            "--quiet",
            "--out",
            out.to_str().expect("UTF-8"),
        ];
        for s in &sets {
            args.extend(["--set", s]);
        }
        if force {
            args.push("--force");
        }
        let o = ehatune(&args);
        assert!(o.status.success(), "{o:?}");
        (out, String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (out, err) = run("flat", false);
    assert!(
        err.contains("score the same objective") && err.contains("no firmware written"),
        "{err}"
    );
    assert!(
        !err.contains("outside the range"),
        "ranges follow the rig: {err}"
    );
    assert!(!out.join("firmware").exists(), "no firmware");
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).expect("best.json"))
            .expect("JSON");
    assert_eq!(best["warnings"][0]["kind"], "flat-objective", "{best}");
    assert!(best["soak_s"].as_f64().expect("a soak") >= 20.0);
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    assert!(
        report.contains("No firmware was written"),
        "the report says so"
    );
    let (forced, _) = run("forced", true);
    for f in ["firmware/ehatune_controller.h", "firmware/verification.txt"] {
        assert!(forced.join(f).is_file(), "{f} with --force");
    }
    let v = std::fs::read_to_string(forced.join("firmware/verification.txt")).expect("verdict");
    assert!(
        v.starts_with("FAIL") || v.starts_with("PASS") || v.starts_with("UNDECIDED"),
        "{v}"
    );
}
