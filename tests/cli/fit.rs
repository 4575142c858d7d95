//! `ehatune fit`: traces generated at known values (a rig unlike the paper's, with encoder
//! noise) are fitted back, the fit predicts a held-out trace, and every bad input is refused
//! with exit 2 before anything is written.

use std::path::Path;

use crate::{ehatune, root, TempDir};

/// The example's files in a temp folder, with its traces regenerated there from truth.toml
/// exactly as experiments/fit/make-data.sh does.
fn example(name: &str) -> TempDir {
    example_of(name, &[])
}

/// [`example_of`] a rig of Coulomb and static friction `fc`, `fs` (N), viscous friction `b`
/// (N·s/m) and bulk modulus `beta` (Pa).
pub(crate) fn example_drawn(name: &str, (fc, fs, b, beta): (f64, f64, f64, f64)) -> TempDir {
    let sets = [
        format!("friction.coulomb={fc}"),
        format!("friction.static={fs}"),
        format!("friction.viscous={b}"),
        format!("plant.bulk_modulus={beta}"),
    ];
    example_of(name, &sets.iter().map(String::as_str).collect::<Vec<_>>())
}

/// [`example`] with `truth` (`--set`s) applied to the hidden rig of every trace: a rig the
/// fit's model class may not describe.
pub(crate) fn example_of(name: &str, truth_sets: &[&str]) -> TempDir {
    let d = TempDir::new(name);
    std::fs::create_dir_all(d.join("data")).expect("dir");
    for f in ["rig.toml", "truth.toml", "fit.toml"] {
        std::fs::copy(root().join("experiments/fit").join(f), d.join(f)).expect("copy");
    }
    let truth = d.join("truth.toml");
    let sim = |sets: &[&str], out: &str| {
        let mut args = vec!["simulate", truth.to_str().expect("utf8")];
        for s in sets.iter().chain(truth_sets) {
            args.extend(["--set", s]);
        }
        let trace = d.join("data").join(out);
        args.extend(["--trace", trace.to_str().expect("utf8")]);
        let o = ehatune(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    sim(
        &[
            "duration_s=2.0",
            "reference.steps=[{ time_s = 0.1, size = 0.01 }]",
            "seed=1",
        ],
        "step-10mm.csv",
    );
    sim(
        &[
            "duration_s=1.5",
            "reference.steps=[{ time_s = 0.1, size = 2e-5 }]",
            "seed=2",
            "controller.kind=nl-p",
            "controller.switched_gain=2500",
            "controller.switch_threshold=5e-6",
        ],
        "step-20um.csv",
    );
    sim(
        &[
            "duration_s=2.0",
            "reference.ramps=[{ start_s = 0.1, end_s = 1.1, rate = 0.005 }]",
            "seed=4",
        ],
        "ramp-5mm-s.csv",
    );
    sim(
        &[
            "duration_s=2.0",
            "reference.steps=[{ time_s = 0.1, size = 0.005 }]",
            "seed=3",
        ],
        "hold-5mm.csv",
    );
    d
}

pub(crate) fn fit(dir: &Path, out: &Path, sets: &[&str]) -> std::process::Output {
    let mut args = vec![
        "fit".to_owned(),
        dir.join("fit.toml").to_str().expect("utf8").to_owned(),
        "--quiet".into(),
        "--out".into(),
        out.to_str().expect("utf8").to_owned(),
    ];
    for s in sets {
        args.extend(["--set".to_owned(), s.to_string()]);
    }
    ehatune(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

pub(crate) fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json")
}

#[test]
fn fit_recovers_the_hidden_rig_and_predicts_a_held_out_trace() {
    let d = example("fit-recover");
    let out = d.join("run");
    let o = fit(&d, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // no scenario scored a fit's rows: their measurement columns are empty, not zeros
    let evals = std::fs::read_to_string(out.join("evaluations.csv")).expect("evaluations");
    let header: Vec<&str> = evals.lines().next().expect("header").split(',').collect();
    for row in evals.lines().skip(1).take(5) {
        let f: Vec<&str> = row.split(',').collect();
        for col in [
            "scenarios_met",
            "settling_time_s_median",
            "limit_cycle_rate",
        ] {
            let i = header.iter().position(|h| *h == col).expect(col);
            assert_eq!(f[i], "", "{col} of a fit row: {row}");
        }
        let i = header
            .iter()
            .position(|h| *h == "objective")
            .expect("objective");
        assert!(f[i].parse::<f64>().is_ok(), "{row}");
    }
    let f = json(&out.join("fit.json"));
    // the model describes this rig: no mismatch alarm
    assert!(f.get("mismatch").is_none(), "{}", f["mismatch"]);
    assert!(!String::from_utf8_lossy(&o.stdout).contains("MODEL MISMATCH"));
    // the hidden values of truth.toml, and the tolerance each is recovered to
    for (key, truth, tol) in [
        ("friction.coulomb", 17.0, 0.10),
        ("friction.static", 38.0, 0.10),
        ("friction.viscous", 1100.0, 0.05),
        ("plant.bulk_modulus", 1.5e8, 0.02),
    ] {
        let p = f["parameters"]
            .as_array()
            .expect("parameters")
            .iter()
            .find(|p| p["name"] == key)
            .unwrap_or_else(|| panic!("{key} in fit.json"));
        let v = p["value"].as_f64().expect("value");
        assert!(
            (v / truth - 1.0).abs() <= tol,
            "{key}: fitted {v}, truth {truth} (±{:.0} %)",
            tol * 100.0
        );
        let (lo, hi) = (
            p["interval_low"].as_f64().expect("lo"),
            p["interval_high"].as_f64().expect("hi"),
        );
        assert!(lo <= v && v <= hi, "{key}: {lo} <= {v} <= {hi}");
        // never a zero width: at worst the finest move probed, and said so
        assert!(hi > lo, "{key}: a zero-width interval {lo} .. {hi}");
        // the bootstrap's 95 % interval holds the truth, and the slice is kept beside it
        assert_eq!(p["confidence"].as_f64(), Some(0.95), "{key}");
        assert!(
            lo <= truth && truth <= hi,
            "{key}: truth {truth} outside {lo} .. {hi}"
        );
        assert!(p["std_error"].as_f64().is_some_and(|se| se > 0.0), "{key}");
        assert!(p["slice_low"].as_f64().is_some() && p["slice_high"].as_f64().is_some());
    }
    // the refits' correlation matrix: symmetric, unit diagonal, entries in [-1, 1]
    let b = &f["bootstrap"];
    assert_eq!(b["replicates"].as_u64(), Some(16), "{b}");
    assert_eq!(b["refits"].as_array().map(Vec::len), Some(16));
    let c: Vec<Vec<f64>> = serde_json::from_value(b["correlation"].clone()).expect("matrix");
    assert_eq!(c.len(), 4);
    for (j, row) in c.iter().enumerate() {
        assert_eq!(row[j], 1.0);
        for (k, r) in row.iter().enumerate() {
            assert_eq!(*r, c[k][j]);
            assert!(r.abs() <= 1.0);
        }
    }
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    assert!(report.contains("### Correlations") && report.contains("95 % confidence"));
    // the held-out 5 mm step: settling within 20 ms, final reading within 1 count
    let h = &f["holdout"][0]["loss"];
    let (s_sim, s_meas) = (
        h["simulated"]["settling_s"].as_f64().expect("s"),
        h["measured"]["settling_s"].as_f64().expect("m"),
    );
    assert!(
        (s_sim - s_meas).abs() <= 0.020,
        "held-out settling {s_sim} vs {s_meas}"
    );
    let (f_sim, f_meas) = (
        h["simulated"]["final_offset_counts"].as_f64().expect("f"),
        h["measured"]["final_offset_counts"].as_f64().expect("f"),
    );
    assert!(
        (f_sim - f_meas).abs() <= 1.0,
        "held-out final offset {f_sim} vs {f_meas} counts"
    );
    // fitted.toml is an experiment fragment an experiment can include
    std::fs::copy(out.join("fitted.toml"), d.join("fitted.toml")).expect("copy");
    std::fs::write(
        d.join("uses-fit.toml"),
        "include = [\"rig.toml\", \"fitted.toml\"]\n",
    )
    .expect("w");
    let a = ehatune(&[
        "analyze",
        d.join("uses-fit.toml").to_str().expect("utf8"),
        "--json",
    ]);
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    // it says which friction law its values are of, and that law wins over the files before
    // it: a rig.toml that names another runs the fitted one
    let fitted = std::fs::read_to_string(out.join("fitted.toml")).expect("fitted");
    assert!(fitted.contains("\nmodel = \"dwell-slip\"\n"), "{fitted}");
    let simulate = |rig: &str| {
        let exp = d.join(format!("with-{rig}"));
        let text = format!("include = [\"{rig}\", \"fitted.toml\"]\n");
        std::fs::write(&exp, text).expect("w");
        let mut v = crate::json(&["simulate", exp.to_str().expect("utf8"), "--json"]);
        v.as_object_mut().expect("object").remove("experiment");
        v
    };
    let stick = "stick-slip.toml";
    let text = "include = [\"rig.toml\"]\n[friction]\nmodel = \"stick-slip\"\n";
    std::fs::write(d.join(stick), text).expect("w");
    let plain = simulate("rig.toml");
    assert!(plain.get("settling_time_s").is_some(), "{plain}");
    assert_eq!(plain, simulate(stick), "the fitted law was not the one run");
    // and without it the other law runs (the check can fail)
    let bare = d.join("bare.toml");
    std::fs::write(&bare, "include = [\"stick-slip.toml\"]\n").expect("w");
    let mut other = crate::json(&["simulate", bare.to_str().expect("utf8"), "--json"]);
    other.as_object_mut().expect("object").remove("experiment");
    assert_ne!(plain, other);
    // the run folder reproduces like a tune's
    let r = ehatune(&[
        "reproduce",
        out.to_str().expect("utf8"),
        "--out",
        d.join("again").to_str().expect("utf8"),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(out.join("report.md").exists() && out.join("fit_trace0_zoom.svg").exists());
}

/// A smaller version of `scripts/coverage.py`: four rigs drawn at random inside the
/// example's bounds (its seed-1 draws 1, 4, 5 and 16), recorded as make-data.sh records, fitted:
/// the 95 % intervals hold at least 15 of the 16 true values, and the bootstrap does not buy
/// that by inflating them (every half-width under 25 %; the fits are within a few %). Refits
/// that start at the fit (no start move) held 13 of these 16 in that script's run.
#[test]
fn the_intervals_hold_the_truth_of_rigs_drawn_at_random() {
    let rigs = [
        (18.8996, 34.7637, 1606.97, 1.99472e8),
        (13.032769, 31.725993, 2514.298913, 1.02714239610416e8),
        (8.55981, 16.689, 2690.11, 1.39617e8),
        (16.243466, 29.672817, 1243.376663, 1.97684506673897e8),
    ];
    let (mut held, mut n) = (0, 0);
    let mut misses = vec![];
    for (i, (fc, fs, b, beta)) in rigs.into_iter().enumerate() {
        let d = example_drawn(&format!("fit-coverage-{i}"), (fc, fs, b, beta));
        let out = d.join("run");
        let o = fit(&d, &out, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let f = json(&out.join("fit.json"));
        for (key, truth) in [
            ("friction.coulomb", fc),
            ("friction.static", fs),
            ("friction.viscous", b),
            ("plant.bulk_modulus", beta),
        ] {
            let p = (f["parameters"].as_array().expect("parameters").iter())
                .find(|p| p["name"] == key)
                .expect("parameter");
            let (v, lo, hi) = (
                p["value"].as_f64().expect("value"),
                p["interval_low"].as_f64().expect("lo"),
                p["interval_high"].as_f64().expect("hi"),
            );
            n += 1;
            if lo <= truth && truth <= hi {
                held += 1;
            } else {
                misses.push(format!(
                    "rig {i} {key}: truth {truth}, fit {v}, {lo} .. {hi}"
                ));
            }
            let half = 0.5 * (hi - lo) / v;
            assert!(half < 0.25, "rig {i} {key}: ±{:.0} %", 100.0 * half);
        }
    }
    assert!(held >= 15, "{held} of {n} held: {misses:?}");
}

/// Open-loop replay: driven by the command the rig's controller wrote, the fit needs no model
/// of that controller. With the experiment's controller wrong (kp 500 V/m against the rig's
/// 800), the closed-loop fit cannot reproduce the recordings (the mismatch alarm), the
/// open-loop fit is the same as with the right controller, to the last bit, and recovers the
/// hidden rig.
#[test]
fn open_loop_traces_identify_the_plant_without_the_controller_model() {
    let d = example("fit-open-loop");
    let open = [
        "fit.traces=[{ csv = \"data/step-10mm.csv\", mode = \"open-loop\" }, { csv = \"data/ramp-5mm-s.csv\", mode = \"open-loop\" }, { csv = \"data/step-20um.csv\", mode = \"open-loop\" }]",
        "fit.holdout=[{ csv = \"data/hold-5mm.csv\", mode = \"open-loop\" }]",
        "fit.intervals.replicates=4",
    ];
    let wrong = [&open[..], &["controller.kp=500"]].concat();
    let (right_dir, wrong_dir) = (d.join("right"), d.join("wrong"));
    for (out, sets) in [(&right_dir, &open[..]), (&wrong_dir, &wrong[..])] {
        let o = fit(&d, out, sets);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (right, wrong) = (
        json(&right_dir.join("fit.json")),
        json(&wrong_dir.join("fit.json")),
    );
    assert_eq!(right["parameters"], wrong["parameters"]);
    assert_eq!(right["loss"], wrong["loss"]);
    assert!(right.get("mismatch").is_none(), "{}", right["mismatch"]);
    for (key, truth, tol) in [
        ("friction.coulomb", 17.0, 0.05),
        ("friction.static", 38.0, 0.05),
        ("friction.viscous", 1100.0, 0.02),
        ("plant.bulk_modulus", 1.5e8, 0.01),
    ] {
        let p = (right["parameters"].as_array().expect("parameters").iter())
            .find(|p| p["name"] == key)
            .expect("parameter");
        let v = p["value"].as_f64().expect("value");
        assert!((v / truth - 1.0).abs() <= tol, "{key}: {v} vs {truth}");
    }
    // the same recordings replayed closed-loop through the wrong controller: no fit
    let closed = d.join("closed");
    let o = fit(
        &d,
        &closed,
        &["controller.kp=500", "fit.intervals.replicates=0"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("MODEL MISMATCH"));
    let c = json(&closed.join("fit.json"));
    // the alarm says what would help: these traces carry their command
    let hint = c["mismatch"].as_array().expect("mismatch").iter();
    assert!(
        hint.filter_map(|m| m.as_str())
            .any(|m| m.contains("mode = \"open-loop\"")),
        "{}",
        c["mismatch"]
    );
    assert!(c["loss"].as_f64().expect("loss") > 100.0 * right["loss"].as_f64().expect("loss"));
}

/// A rig whose drive lags its controller by a sample (a transport delay its nameplate does not
/// give): with `plant.lag_samples` free the fit finds the lag, fits the rest as on the rig
/// without one and raises no alarm; fitted.toml writes the lag as a whole number, and an
/// experiment that includes it analyses as the loop with that delay.
#[test]
fn a_lag_the_nameplate_does_not_give_is_fitted_as_a_whole_number_of_samples() {
    let d = example_of("fit-lag", &["controller.delay_samples=1"]);
    let out = d.join("run");
    let o = fit(
        &d,
        &out,
        &[
            "fit.free.\"plant.lag_samples\"={ low = 0, high = 3 }",
            "fit.intervals.replicates=4",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = json(&out.join("fit.json"));
    assert!(f.get("mismatch").is_none(), "{}", f["mismatch"]);
    let params = f["parameters"].as_array().expect("parameters");
    let lag = (params.iter())
        .find(|p| p["name"] == "plant.lag_samples")
        .expect("lag");
    assert_eq!(lag["value"].as_f64(), Some(1.0), "{lag}");
    assert_eq!(lag["integer"].as_bool(), Some(true), "{lag}");
    // every other whole number replays worse: the interval is the lag alone
    assert_eq!(lag["interval_low"].as_f64(), Some(1.0), "{lag}");
    assert_eq!(lag["interval_high"].as_f64(), Some(1.0), "{lag}");
    for (key, truth, tol) in [
        ("friction.coulomb", 17.0, 0.08),
        ("friction.static", 38.0, 0.05),
        ("friction.viscous", 1100.0, 0.03),
        ("plant.bulk_modulus", 1.5e8, 0.02),
    ] {
        let p = params.iter().find(|p| p["name"] == key).expect("parameter");
        let v = p["value"].as_f64().expect("value");
        assert!((v / truth - 1.0).abs() <= tol, "{key}: {v} vs {truth}");
    }
    let fitted = std::fs::read_to_string(out.join("fitted.toml")).expect("fitted");
    assert!(fitted.contains("\nlag_samples = 1\n"), "{fitted}");
    // included, the lag is the loop's: the margins of a one-sample delay
    std::fs::copy(out.join("fitted.toml"), d.join("fitted.toml")).expect("copy");
    std::fs::write(
        d.join("with-fit.toml"),
        "include = [\"rig.toml\", \"fitted.toml\"]\n",
    )
    .expect("write");
    let gm = |exp: &str, sets: &[&str]| {
        let mut args = vec!["analyze", exp, "--json"];
        for s in sets {
            args.extend(["--set", s]);
        }
        let o = ehatune(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        v["regions"][0]["continuous"]["gain_margin_db"].clone()
    };
    let with_fit = d.join("with-fit.toml");
    let with_fit = with_fit.to_str().expect("utf8");
    let lagged = gm(with_fit, &[]);
    let delayed = gm(
        with_fit,
        &["plant.lag_samples=0", "controller.delay_samples=1"],
    );
    let none = gm(with_fit, &["plant.lag_samples=0"]);
    assert!(lagged.is_number(), "{lagged}");
    assert_eq!(lagged, delayed);
    assert_ne!(lagged, none);
}

/// Recordings of a rig with LuGre friction (bristle dynamics the fit's Karnopp-Stribeck
/// model cannot produce) fit to a loss several times the matched rig's, with residuals
/// that are smooth, not noise: the console, fit.json, fitted.toml and the report say so.
#[test]
fn a_rig_the_model_class_cannot_describe_raises_the_mismatch_alarm() {
    let d = example_of("fit-mismatch", &["friction.model=lugre"]);
    let out = d.join("run");
    let o = fit(&d, &out, &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("MODEL MISMATCH"), "{stdout}");
    let f = json(&out.join("fit.json"));
    let alarms = f["mismatch"].as_array().expect("mismatch");
    assert!(!alarms.is_empty());
    let fitted = std::fs::read_to_string(out.join("fitted.toml")).expect("fitted");
    assert!(fitted.contains("# MODEL MISMATCH"), "{fitted}");
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    assert!(report.contains("## Model mismatch"), "{report}");
    // a tune on that model says so and writes no firmware unless forced
    std::fs::copy(out.join("fitted.toml"), d.join("fitted.toml")).expect("copy");
    std::fs::write(
        d.join("tune.toml"),
        "include = [\"rig.toml\", \"fitted.toml\"]\nduration_s = 1.0\n\
         [metrics]\nsoak_s = 1.0\n[verify]\nscenarios = 16\n[scenarios]\ncount = 4\n\
         [search]\ncandidates = 8\nstarts = 1\niterations = 2\n\
         [search.free]\nkp = { low = 300.0, high = 1500.0 }\n",
    )
    .expect("write");
    let tune = |out: &Path, force: bool| {
        let (t, o) = (d.join("tune.toml"), out.to_str().expect("utf8"));
        let mut args = vec!["tune", t.to_str().expect("utf8"), "--quiet", "--out", o];
        if force {
            args.push("--force");
        }
        let o = ehatune(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let refused = d.join("tune");
    let err = tune(&refused, false);
    assert!(
        err.contains("MODEL MISMATCH") && err.contains("no firmware written"),
        "{err}"
    );
    assert!(!refused.join("firmware").exists());
    let best = json(&refused.join("best.json"));
    let kinds: Vec<&str> = (best["warnings"].as_array().expect("warnings").iter())
        .filter_map(|w| w["kind"].as_str())
        .collect();
    assert!(kinds.contains(&"model-mismatch"), "{kinds:?}");
    let forced = d.join("forced");
    tune(&forced, true);
    assert!(forced.join("firmware/controller.json").is_file());
    // the traces it fires on: residuals above 3 counts, successive ones correlated above 0.8
    for t in f["traces"].as_array().expect("traces") {
        let l = &t["loss"];
        let (rms, rho) = (
            l["rms_counts"].as_f64().expect("rms"),
            l["residual_lag_correlation"].as_f64().expect("rho"),
        );
        let named = alarms.iter().any(|a| {
            a.as_str()
                .is_some_and(|a| a.starts_with(t["csv"].as_str().expect("csv")))
        });
        assert_eq!(named, rms > 3.0 && rho > 0.8, "{t}");
    }
}

#[test]
fn bad_fit_inputs_exit_2_naming_the_fault_and_write_nothing() {
    let d = example("fit-bad");
    let good = std::fs::read_to_string(d.join("data/step-10mm.csv")).expect("csv");
    let mut lines: Vec<String> = good.lines().map(String::from).collect();
    let mut nan = lines.clone();
    nan[5] = nan[5].replacen(",0,", ",NaN,", 1);
    std::fs::write(d.join("data/nan.csv"), nan.join("\n") + "\n").expect("w");
    lines.remove(7);
    std::fs::write(d.join("data/gap.csv"), lines.join("\n") + "\n").expect("w");
    std::fs::write(d.join("data/nocol.csv"), "t_s,x_ref_m\n0,0\n0.001,0\n").expect("w");
    std::fs::write(
        d.join("data/nocommand.csv"),
        "t_s,x_ref_m,x_meas_m\n0,0,0\n0.001,0,0\n",
    )
    .expect("w");
    let cases: [(&str, &str); 9] = [
        ("fit.traces=[{ csv = \"data/missing.csv\" }]", "missing.csv"),
        ("fit.traces=[{ csv = \"data/nan.csv\" }]", "line 6"),
        ("fit.traces=[{ csv = \"data/gap.csv\" }]", "sample time"),
        ("fit.traces=[{ csv = \"data/nocol.csv\" }]", "`x_meas_m`"),
        ("fit.traces=[]", "fit.traces"),
        (
            "fit.traces=[{ csv = \"data/nocommand.csv\", mode = \"open-loop\" }]",
            "`u_v`",
        ),
        (
            "fit.free.\"friction.model\"={ low = 1.0, high = 2.0 }",
            "friction.model",
        ),
        (
            "fit.free.\"controller.kp\"={ low = 1.0, high = 2.0 }",
            "controller.kp",
        ),
        (
            "fit.free.\"plant.lag_samples\"={ low = 0, high = 1.5 }",
            "takes whole numbers",
        ),
    ];
    for (i, (set, says)) in cases.iter().enumerate() {
        let out = d.join(format!("run{i}"));
        let o = fit(&d, &out, &[set]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(says), "{set}: the error names {says}: {err}");
        assert!(!out.exists(), "{set}: nothing written");
    }
    // an experiment without [fit]
    let o = ehatune(&[
        "fit",
        "experiments/default.toml",
        "--out",
        d.join("nofit").to_str().expect("utf8"),
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("[fit]"));
    assert!(!d.join("nofit").exists());
}

/// Recordings whose reading flickers a count back and forth, fitted by a model whose encoder
/// has no noise, raise the alarm naming `encoder.noise`; a noiseless rig's recordings do not.
#[test]
fn a_flickering_reading_fitted_without_encoder_noise_raises_the_alarm() {
    let noise_alarm = |f: &serde_json::Value| -> Vec<String> {
        let alarms = f["mismatch"].as_array().map_or(vec![], |a| a.clone());
        (alarms.iter().filter_map(|a| a.as_str()))
            .filter(|a| a.contains("`encoder.noise` is 0"))
            .map(str::to_owned)
            .collect()
    };
    // the example rig's 0.3 µm of noise, left out of the model
    let d = example("fit-noise");
    let out = d.join("run");
    let o = fit(&d, &out, &["encoder.noise=0.0"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = noise_alarm(&json(&out.join("fit.json")));
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(
        said[0].contains("4 of the 4 recordings flicker"),
        "{}",
        said[0]
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("MODEL MISMATCH"));
    // the same rig without the noise, fitted the same way: no such alarm
    let quiet = example_of("fit-no-noise", &["encoder.noise=0.0"]);
    let out = quiet.join("run");
    let o = fit(&quiet, &out, &["encoder.noise=0.0"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(noise_alarm(&json(&out.join("fit.json"))).is_empty());
}
