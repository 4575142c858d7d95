//! Friction calibration against the paper, run by `ehatune tune`.

use crate::ehatune;

/// The best set's `KEY=VALUE` overrides from best.json.
fn calibration_sets(best: &serde_json::Value) -> Vec<&str> {
    best["calibration_sets"]
        .as_array()
        .expect("sets")
        .iter()
        .filter_map(|v| v.as_str())
        .collect()
}

/// Runs `ehatune tune FILE --quiet --out <tmp> [--set S]...`, asserts success, and returns the
/// run folder and its best.json.
fn calibrate(file: &str, tag: &str, sets: &[&str]) -> (crate::TempDir, serde_json::Value) {
    let d = crate::TempDir::new(tag);
    let mut args = vec!["tune", file, "--quiet", "--out", d.to_str().expect("utf8")];
    for s in sets {
        args.extend(["--set", s]);
    }
    let out = ehatune(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("paper rows pass"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let best = serde_json::from_str(&std::fs::read_to_string(d.join("best.json")).expect("best"))
        .expect("json");
    (d, best)
}

#[test]
fn calibration_tune_searches_friction_and_writes_the_paper_report() {
    let (d, best) = calibrate(
        "experiments/paper/calibrate.toml",
        "cal",
        &[
            "search.candidates=16",
            "search.iterations=6",
            "search.starts=1",
            "calibration.perturbation=0",
        ],
    );
    let sets = calibration_sets(&best);
    assert_eq!(sets.len(), 4);
    assert!(sets.iter().all(|s| s.starts_with("friction.")), "{sets:?}");
    assert!(
        best["objective"].as_f64().is_some_and(|o| o < 4.0),
        "{best}"
    );
    assert!(d.join("paper/report.md").exists() && d.join("paper/fig11.svg").exists());
    let csv = std::fs::read_to_string(d.join("evaluations.csv")).expect("csv");
    assert!(csv
        .lines()
        .next()
        .is_some_and(|h| h.contains("friction.static")));
    // no controller to export from a calibration
    let out = ehatune(&["export", d.to_str().expect("utf8")]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn experiment_keys_are_free_only_in_a_calibration() {
    let out = ehatune(&[
        "sweep",
        "experiments/sweep.toml",
        "--set",
        "search.free.\"friction.static\"={ low = 18.0, high = 30.0 }",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("friction.static") && err.contains("calibration"),
        "{err}"
    );
}

/// The documented defaults are the calibration's output: `ehatune tune
/// experiments/paper/calibrate.toml` as shipped (the robust ±10 % fit, about a minute on two
/// cores) ends within 1 % of the default friction (the defaults are its values rounded to
/// three digits; the dwell time γ, to which the paper table is least sensitive, moves by
/// about 1 % between numerically equivalent runs).
#[test]
fn the_calibration_as_shipped_reproduces_the_default_friction() {
    let (d, best) = calibrate("experiments/paper/calibrate.toml", "cal-full", &[]);
    let found: std::collections::BTreeMap<&str, f64> = calibration_sets(&best)
        .into_iter()
        .filter_map(|s| s.split_once('='))
        .map(|(k, v)| (k, v.parse().expect("number")))
        .collect();
    let f = ehatune_sim::friction::FrictionParams::default();
    for (key, default) in [
        ("friction.static", f.static_level),
        ("friction.coulomb", f.coulomb),
        ("friction.dwell_time", f.dwell_time),
        ("friction.slip_distance", f.slip_distance),
    ] {
        let v = found[key];
        assert!(
            (v - default).abs() <= 0.01 * default,
            "{key}: calibration {v} vs default {default}: update the defaults (sim/src/friction.rs, README)"
        );
    }
    // the robust objective: every row but the hammer passes over the whole ±10 % design
    assert!(
        best["objective"].as_f64().is_some_and(|o| o < 2.0),
        "{best}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

/// `[calibration] sets` applies fixed overrides (here the LuGre model) to every paper
/// experiment before the free parameters, and they are part of the best set.
#[test]
fn lugre_calibration_applies_its_fixed_sets() {
    let (d, best) = calibrate(
        "experiments/paper/calibrate-lugre.toml",
        "cal-lugre",
        &["search.candidates=2", "search.iterations=1"],
    );
    let sets = calibration_sets(&best);
    assert_eq!(sets.first(), Some(&"friction.model=lugre"), "{sets:?}");
    assert_eq!(sets.len(), 5, "{sets:?}");
    let md = std::fs::read_to_string(d.join("paper/report.md")).expect("report");
    assert!(md.contains("with the friction `lugre`"), "{}", &md[..400]);
    let _ = std::fs::remove_dir_all(&d);
}
