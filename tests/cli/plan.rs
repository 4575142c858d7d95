//! `ehatune plan`: the recording plan of the fit example, recorded from its hidden rig by
//! the references the plan wrote, and fitted back by the fit.toml it wrote.

use crate::{ehatune, root, TempDir};

fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("read")).expect("json")
}

#[test]
fn a_plan_is_recorded_from_its_references_and_fits_the_hidden_rig() {
    let d = TempDir::new("plan");
    std::fs::create_dir_all(d.join("data")).expect("dir");
    for f in ["rig.toml", "truth.toml", "fit.toml"] {
        std::fs::copy(root().join("experiments/fit").join(f), d.join(f)).expect("copy");
    }
    let plan = d.join("plan");
    let o = ehatune(&[
        "plan",
        d.join("fit.toml").to_str().expect("utf8"),
        "--closed-loop-only",
        "--out",
        plan.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    // (no recordings in this copy yet: no line for today's traces)
    assert!(
        text.contains("Cramér-Rao") && !text.contains("today's"),
        "{text}"
    );
    let p = json(&plan.join("plan.json"));
    let md = std::fs::read_to_string(plan.join("plan.md")).expect("plan.md");
    // a second plan into the same folder is refused (its data/ may hold recordings)
    let again = ehatune(&[
        "plan",
        d.join("fit.toml").to_str().expect("utf8"),
        "--out",
        plan.to_str().expect("utf8"),
    ]);
    assert_ne!(again.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&again.stderr).contains("not empty"));
    // a bare file name, run from its folder, plans the same
    let here = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args([
            "plan",
            "fit.toml",
            "--closed-loop-only",
            "--out",
            "plan-here",
        ])
        .current_dir(&*d)
        .output()
        .expect("runs");
    assert!(
        here.status.success(),
        "{}",
        String::from_utf8_lossy(&here.stderr)
    );
    assert_eq!(
        std::fs::read(d.join("plan-here/plan.json")).expect("json"),
        std::fs::read(plan.join("plan.json")).expect("json")
    );
    assert!(
        md.contains("## Record these") && md.contains("Identifies"),
        "{md}"
    );
    let chosen: Vec<usize> = serde_json::from_value(p["chosen"].clone()).expect("chosen");
    assert_eq!(chosen.len(), 3);
    // every predicted standard error is finite and positive: the plan identifies all four
    for v in p["plan_se_pct"].as_array().expect("se") {
        let v = v.as_f64().expect("finite");
        assert!(v > 0.0 && v < 10.0, "{v}");
    }
    // the rig plays each reference (the hidden truth stands in for it) into data/<name>.csv
    let truth = d.join("truth.toml");
    for (i, &c) in chosen.iter().enumerate() {
        let r = &p["recordings"][c];
        let name = r["name"].as_str().expect("name");
        assert_eq!(r["open_loop"], false, "{name}");
        let reference = std::fs::read_to_string(plan.join(format!("references/{name}.csv")))
            .expect("reference");
        assert!(reference.starts_with("t_s,x_ref_m\n"), "{name}");
        let table = d.join(format!("{name}-table.csv"));
        std::fs::write(&table, reference.replacen("t_s,x_ref_m", "t_s,value", 1)).expect("w");
        let duration = format!("duration_s={}", r["duration_s"]);
        let csv = format!("reference.csv={:?}", table.to_str().expect("utf8"));
        let seed = format!("seed={}", 11 + i);
        let trace = plan.join(format!("data/{name}.csv"));
        let o = ehatune(&[
            "simulate",
            truth.to_str().expect("utf8"),
            "--set",
            &duration,
            "--set",
            &csv,
            "--set",
            &seed,
            "--trace",
            trace.to_str().expect("utf8"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let run = d.join("run");
    let o = ehatune(&[
        "fit",
        plan.join("fit.toml").to_str().expect("utf8"),
        "--quiet",
        "--out",
        run.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let f = json(&run.join("fit.json"));
    for (key, truth, tol) in [
        ("friction.coulomb", 17.0, 0.10),
        ("friction.static", 38.0, 0.10),
        ("friction.viscous", 1100.0, 0.05),
        ("plant.bulk_modulus", 1.5e8, 0.02),
    ] {
        let p = (f["parameters"].as_array().expect("parameters").iter())
            .find(|p| p["name"] == key)
            .expect("parameter");
        let v = p["value"].as_f64().expect("value");
        assert!((v / truth - 1.0).abs() <= tol, "{key}: {v} vs {truth}");
    }
}

#[test]
fn a_plan_needs_a_fit_experiment_and_sane_options() {
    let exp = root().join("experiments/default.toml");
    let o = ehatune(&["plan", exp.to_str().expect("utf8")]);
    assert_ne!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stderr).contains("[fit]"));
    let fit = root().join("experiments/fit/fit.toml");
    // the example's own recordings are there: their bound is printed beside the plan's
    let o = ehatune(&["plan", fit.to_str().expect("utf8")]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("today's [fit] traces"));
    for (flag, says) in [
        ("--count=0", "count 0"),
        ("--pressure-noise-pa=-1", "above 0 Pa"),
    ] {
        let o = ehatune(&["plan", fit.to_str().expect("utf8"), flag]);
        assert_ne!(o.status.code(), Some(0));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{flag}: {err}");
    }
}

/// A plan made under overrides (another friction law, one more key freed) writes a fit.toml
/// that fits what it planned for: the overrides are in it, and it plans the same again.
#[test]
fn a_plan_made_with_overrides_writes_them_into_its_fit_toml() {
    let d = TempDir::new("plan-sets");
    let out = d.join("plan");
    let sets = [
        "--set",
        "friction.model=stick-slip",
        "--set",
        "fit.free.\"friction.stribeck_velocity\"={ low = 1e-4, high = 2e-2, scale = \"log\" }",
    ];
    let mut args = vec![
        "plan",
        "experiments/fit/fit.toml",
        "--count",
        "2",
        "--json",
        "--out",
        out.to_str().expect("utf8"),
    ];
    args.extend(sets);
    let o = ehatune(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let planned: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let text = std::fs::read_to_string(out.join("fit.toml")).expect("fit.toml");
    let t: toml::Table = text.parse().expect("TOML");
    assert_eq!(
        t["friction"]["model"].as_str(),
        Some("stick-slip"),
        "{text}"
    );
    let free = t["fit"]["free"].as_table().expect("[fit.free]");
    assert!(free.contains_key("friction.stribeck_velocity"), "{text}");
    // planned again from the written file alone: the same parameters, the same choice
    let o = ehatune(&[
        "plan",
        out.join("fit.toml").to_str().expect("utf8"),
        "--count",
        "2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    assert_eq!(again["parameters"], planned["parameters"]);
    assert_eq!(again["chosen"], planned["chosen"]);
}
