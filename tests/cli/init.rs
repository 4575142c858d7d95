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
