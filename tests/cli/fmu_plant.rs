//! `plant.fmu`: a user's FMU as the plant. ehatune's own plant FMU steps every episode bit
//! for bit as the plant itself does; a hand-written FMU (examples/fmu-plant/, a model
//! ehatune did not write, with its own variable names) is tuned, verified and exported; what
//! an FMU plant cannot do, or an FMU that cannot be connected, is refused by key.

use super::{ehatune, json, ok, root, TempDir};
use std::path::Path;

/// The experiment `text` written to `dir/name`.
fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write the experiment");
    p.to_str().expect("utf8").to_owned()
}

/// The paper's NL-P on 16 scenarios of steps, load steps and a leak (no plant draws).
fn scenarios_of(include: &str) -> String {
    format!(
        r#"include = ["{include}"]
duration_s = 4.0
[scenarios]
count = 16
[scenarios.vary]
"reference.steps" = {{ dist = "choice", values = [[{{ time_s = 0.0, size = 0.01 }}], [{{ time_s = 0.0, size = -0.003 }}], [{{ time_s = 0.5, size = 5e-6 }}]] }}
"disturbance.force.steps" = {{ dist = "choice", values = [[], [{{ time_s = 2.5, size = 40.0 }}]] }}
"disturbance.flow.steps" = {{ dist = "choice", values = [[], [{{ time_s = 2.0, size = -2e-8 }}]] }}
"#
    )
}

/// The JSON of `simulate` without the experiment's name.
fn metrics(args: &[&str]) -> serde_json::Value {
    let mut v = json(args);
    if let Some(o) = v.as_object_mut() {
        o.remove("experiment");
    }
    v
}

#[test]
fn ehatunes_own_plant_fmu_steps_every_episode_bit_for_bit_as_the_plant_does() {
    let dir = TempDir::new("fmu-plant-roundtrip");
    std::fs::create_dir_all(&*dir).expect("dir");
    let paper = root().join("experiments/paper/nl-p.toml");
    let native = write(
        &dir,
        "native.toml",
        &scenarios_of(paper.to_str().expect("utf8")),
    );
    let fmu = dir.join("plant.fmu");
    let f = fmu.to_str().expect("utf8");
    ok(
        &ehatune(&["fmu", &native, "--plant", "--out", f]),
        "plant FMU",
    );
    let stepped = write(
        &dir,
        "fmu.toml",
        "include = [\"native.toml\"]\n[plant]\nfmu = \"plant.fmu\"\n",
    );
    // every metric of every scenario, on 1 and 2 threads
    let n = metrics(&["simulate", &native, "--scenarios", "16", "--json"]);
    let a = metrics(&[
        "simulate",
        &stepped,
        "--scenarios",
        "16",
        "--json",
        "--threads",
        "1",
    ]);
    let b = metrics(&[
        "simulate",
        &stepped,
        "--scenarios",
        "16",
        "--json",
        "--threads",
        "2",
    ]);
    assert_eq!(a, n, "the FMU's scenarios differ from the plant's");
    assert_eq!(a, b, "the thread count changed a number");
    assert!(
        super::num(&n, "/aggregate/metrics/settling_time_s/mean") > 0.0,
        "{n}"
    );
    // the nominal trace, sample for sample, but for what an FMU does not give
    let (tn, tf) = (dir.join("n.csv"), dir.join("f.csv"));
    for (exp, t) in [(&native, &tn), (&stepped, &tf)] {
        ok(
            &ehatune(&["simulate", exp, "--trace", t.to_str().expect("utf8")]),
            "trace",
        );
    }
    let read = |p: &Path| std::fs::read_to_string(p).expect("trace");
    let (n, f) = (read(&tn), read(&tf));
    let (nl, fl): (Vec<&str>, Vec<&str>) = (n.lines().collect(), f.lines().collect());
    assert_eq!(nl.len(), fl.len());
    assert!(nl.len() > 4000, "{} samples", nl.len());
    let header: Vec<&str> = nl[0].split(',').collect();
    for (i, (x, y)) in nl.iter().zip(&fl).enumerate().skip(1) {
        for ((h, u), v) in header.iter().zip(x.split(',')).zip(y.split(',')) {
            match *h {
                "w_p_rad_s" | "f_friction_n" => assert_eq!(v, "NaN", "line {i}: {h}"),
                _ => assert_eq!(u, v, "line {i}: {h}"),
            }
        }
    }
    // the FMU is an input of a run: a tune records its hash, and an edited FMU is found
    let run = dir.join("run");
    let r = run.to_str().expect("utf8");
    let tune = ehatune(&[
        "tune",
        &stepped,
        "--quiet",
        "--out",
        r,
        "--set",
        "search.candidates=8",
        "--set",
        "search.iterations=3",
        "--set",
        "search.free.kp={ low = 300.0, high = 3000.0 }",
    ]);
    ok(&tune, "tune on the FMU plant");
    let manifest = std::fs::read_to_string(run.join("manifest.json")).expect("manifest");
    assert!(
        manifest.contains("plant.fmu"),
        "the FMU is not among the run's inputs"
    );
    let mut bytes = std::fs::read(&fmu).expect("fmu");
    bytes.push(0);
    std::fs::write(&fmu, bytes).expect("edit the FMU");
    let refused = ehatune(&["verify", r, "--scenarios", "16"]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("has changed since the run read it"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
}

/// Builds examples/fmu-plant's hand-written FMU into `dir/hand_eha.fmu` and copies
/// experiments/fmu/hand-eha.toml beside it; the experiment's path.
fn hand_written(dir: &Path) -> String {
    std::fs::create_dir_all(dir).expect("dir");
    let fmu = dir.join("hand_eha.fmu");
    let build = std::process::Command::new("bash")
        .arg(root().join("examples/fmu-plant/build.sh"))
        .arg(&fmu)
        .output()
        .expect("bash runs");
    ok(&build, "examples/fmu-plant/build.sh");
    let text = std::fs::read_to_string(root().join("experiments/fmu/hand-eha.toml"))
        .expect("experiments/fmu/hand-eha.toml");
    write(dir, "hand-eha.toml", &text)
}

#[test]
fn a_hand_written_fmu_is_tuned_verified_and_exported_as_the_plant() {
    let dir = TempDir::new("fmu-plant-hand");
    let exp = hand_written(&dir);
    // a 5 µm step: NL-P settles on the FMU's friction, P 585 stays short of the target
    let step = [
        "--set",
        "reference.steps=[{time_s=0.5,size=5e-6}]",
        "--set",
        "duration_s=6",
    ];
    let mut nlp = vec!["simulate", exp.as_str(), "--json"];
    nlp.extend(step);
    let v = json(&nlp);
    let settled = v["settling_time_s"].as_f64();
    assert!(settled.is_some_and(|t| t < 1.0), "{v}");
    assert_eq!(v["limit_cycle"], serde_json::json!(false), "{v}");
    let run = dir.join("run");
    let r = run.to_str().expect("utf8");
    let tune = ehatune(&[
        "tune",
        &exp,
        "--quiet",
        "--out",
        r,
        "--set",
        "scenarios.count=8",
        "--set",
        "search.candidates=16",
        "--set",
        "search.iterations=6",
        "--set",
        "search.rerank.scenarios=16",
    ]);
    ok(&tune, "tune on the hand-written FMU");
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("best.json")).expect("best"))
            .expect("best.json");
    assert!(
        best.pointer("/feasible") == Some(&serde_json::json!(true)),
        "{best}"
    );
    let verify = ehatune(&["verify", r, "--scenarios", "32"]);
    assert!(
        matches!(verify.status.code(), Some(0 | 1)),
        "{}",
        String::from_utf8_lossy(&verify.stderr)
    );
    assert!(run.join("verify").join("verify.json").is_file());
    ok(&ehatune(&["export", r, "--format", "json"]), "export");
    // an experiment in another folder that includes it: the FMU is beside the included file
    std::fs::create_dir_all(dir.join("sub")).expect("sub");
    let inc = write(
        &dir.join("sub"),
        "inc.toml",
        "include = [\"../hand-eha.toml\"]\n",
    );
    ok(
        &ehatune(&["simulate", &inc, "--json"]),
        "an including experiment elsewhere",
    );
    // the tuned gains replayed on the FMU from the run folder
    let again = ehatune(&["simulate", &exp, "--controller", r, "--json"]);
    ok(&again, "simulate --controller RUN");
}

#[test]
fn fmus_that_cannot_be_the_plant_and_what_an_fmu_plant_cannot_do_are_refused_by_key() {
    let dir = TempDir::new("fmu-plant-refused");
    let exp = hand_written(&dir);
    let text = std::fs::read_to_string(&exp).expect("experiment");
    let fails = |name: &str, text: &str, args: &[&str], want: &[&str]| {
        let p = write(&dir, name, text);
        let mut a = args.to_vec();
        a.push(&p);
        let out = ehatune(&a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        for w in want {
            assert!(err.contains(w), "{name}: no {w:?} in {err}");
        }
    };
    let sim = ["simulate"];
    // the file: missing, not a ZIP
    fails(
        "missing.toml",
        &text.replace("hand_eha.fmu", "none.fmu"),
        &sim,
        &["plant.fmu", "none.fmu", "cannot read"],
    );
    std::fs::write(dir.join("text.fmu"), "not a zip").expect("write");
    fails(
        "notzip.toml",
        &text.replace("hand_eha.fmu", "text.fmu"),
        &sim,
        &["plant.fmu", "text.fmu", "not a ZIP"],
    );
    // its variables: a name the FMU lacks, a role that is not one, the default names absent
    fails(
        "port.toml",
        &text.replace("\"position\"", "\"pos\""),
        &sim,
        &["plant.fmu", "\"pos\"", "x_m"],
    );
    fails(
        "role.toml",
        &text.replace("x0_m =", "x_zero ="),
        &sim,
        &["plant.fmu_ports.x_zero", "u_v"],
    );
    let no_ports: String = text
        .lines()
        .filter(|l| !l.starts_with("fmu_ports"))
        .collect::<Vec<_>>()
        .join("\n");
    fails(
        "noports.toml",
        &no_ports,
        &sim,
        &["\"u_v\"", "plant.fmu_ports.u_v"],
    );
    // what the episodes would leave out
    let drawn = format!(
        "{text}\n[scenarios.vary.\"plant.mass\"]\ndist = \"uniform\"\nlow = 25.0\nhigh = 35.0\n"
    );
    fails(
        "drawn.toml",
        &drawn,
        &sim,
        &["scenarios.vary.\"plant.mass\"", "own parameters"],
    );
    let leak = text
        .replace("\"disturbance.force.steps\"", "\"disturbance.flow.steps\"")
        .replace("40.0", "2e-8");
    fails(
        "leak.toml",
        &leak,
        &sim,
        &["disturbance.flow", "q_dis_m3_s"],
    );
    fails(
        "command.toml",
        &text,
        &["simulate", "--command", "x.csv"],
        &["open-loop command", "plant.fmu"],
    );
    fails(
        "plant.toml",
        &text,
        &["fmu", "--plant", "--out", "/dev/null/x.fmu"],
        &["FMU", "already"],
    );
}
