//! Reliability, round three: each defect of a red-team pass over fit, include, merge,
//! verify, init, export, locks and shards, reproduced as it was reported. Each test failed
//! before its fix.

use std::path::{Path, PathBuf};

use super::{ehatune, ok, TempDir};

/// A sweep experiment that runs in about a second: a P controller on a 10 mm step, 8
/// scenarios of friction, 6 s episodes, and `extra` appended.
fn tiny(dir: &Path, name: &str, extra: &str) -> PathBuf {
    std::fs::create_dir_all(dir).expect("dir");
    let p = dir.join(format!("{name}.toml"));
    let text = format!(
        "duration_s = 6.0\nseed = 5\n{extra}\n[controller]\nkind = \"p\"\nkp = 585.0\n\
         [search]\ndesign = \"sobol\"\ncandidates = 4\n[search.free]\nkp = {{ low = 400.0, high = 800.0 }}\n\
         [scenarios]\ncount = 8\n[scenarios.vary]\n\"friction.coulomb\" = {{ dist = \"uniform\", low = 9.0, high = 13.0 }}\n"
    );
    std::fs::write(&p, text).expect("write");
    p
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8")
}

/// Exit code and stderr.
fn run(args: &[&str]) -> (Option<i32>, String) {
    let o = ehatune(args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_lock_file_that_is_a_link_is_refused_and_its_target_untouched() {
    let t = TempDir::new("rt-lock");
    let exp = tiny(&t, "lock", "");
    let r = t.join("run");
    ok(
        &ehatune(&["sweep", s(&exp), "--quiet", "--out", s(&r)]),
        "sweep",
    );
    let victim = t.join("victim");
    std::fs::write(&victim, "precious\n").expect("victim");
    let lock = r.join(".lock");
    std::fs::remove_file(&lock).expect("rm lock");
    std::os::unix::fs::symlink(&victim, &lock).expect("link");
    let (code, err) = run(&["report", s(&r)]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("symbolic link"), "{err}");
    assert_eq!(
        std::fs::read_to_string(&victim).expect("read"),
        "precious\n"
    );
}

#[test]
fn a_controller_that_never_settles_fails_a_settling_requirement_however_long() {
    let t = TempDir::new("rt-unsettled");
    // kp 2-4 V/m cannot move 10 mm against 9-13 N of friction: nothing settles
    let exp = tiny(
        &t,
        "unsettled",
        "[reference]\nsteps = [{ time_s = 0.0, size = 0.01 }]\n[verify]\nsettling_p90_s = 1000.0\nscenarios = 64\nbootstrap = 100\nsensitivity_samples = 16\nworst_case_starts = 1",
    );
    let r = t.join("run");
    let sets = [
        "--set",
        "search.free.kp.low=2",
        "--set",
        "search.free.kp.high=4",
    ];
    let mut args = vec!["sweep", s(&exp), "--quiet", "--force", "--out", s(&r)];
    args.extend(sets);
    let o = ehatune(&args);
    assert!(
        o.status.code() == Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = ehatune(&["verify", s(&r)]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(
        out.contains("settling_p90_s") && out.contains("unsettled"),
        "{out}"
    );
    assert!(out.contains("verdict: FAIL"), "{out}");
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(r.join("verify/verify.json")).expect("verify.json"),
    )
    .expect("json");
    assert_eq!(v["monte_carlo"]["settling_p90_s"]["value"], "inf");
    // the report reads it back
    ok(&ehatune(&["report", s(&r)]), "report");
}

#[test]
fn outputs_never_replace_an_included_file_or_a_table_the_experiment_reads() {
    let t = TempDir::new("rt-inputs");
    std::fs::create_dir_all(&*t).expect("dir");
    std::fs::write(t.join("rig.toml"), "[plant]\nmass = 20.0\n").expect("rig");
    std::fs::write(t.join("ref.csv"), "t_s,value\n0,0\n0.1,0.005\n").expect("csv");
    let exp = tiny(
        &t,
        "inputs",
        "include = [\"rig.toml\"]\n[reference]\ncsv = \"ref.csv\"",
    );
    for (flag, target) in [("--trace", "rig.toml"), ("--plot", "ref.csv")] {
        let out = t.join(target);
        let (code, err) = run(&["simulate", s(&exp), flag, s(&out)]);
        assert_eq!(code, Some(2), "{flag}: {err}");
        assert!(err.contains("is an input"), "{err}");
    }
    assert_eq!(
        std::fs::read_to_string(t.join("rig.toml")).expect("rig"),
        "[plant]\nmass = 20.0\n"
    );
}

#[test]
fn a_table_edited_under_a_run_is_found_and_a_run_read_elsewhere_reads_its_own_files() {
    let t = TempDir::new("rt-identity");
    std::fs::create_dir_all(t.join("elsewhere")).expect("dir");
    std::fs::write(t.join("ref.csv"), "t_s,value\n0,0\n0.1,0.005\n").expect("csv");
    std::fs::write(t.join("elsewhere/ref.csv"), "t_s,value\n0,0\n0.1,0.009\n").expect("csv");
    let exp = tiny(&t, "identity", "[reference]\ncsv = \"ref.csv\"");
    let r = t.join("run");
    ok(
        &ehatune(&["sweep", s(&exp), "--quiet", "--out", s(&r)]),
        "sweep",
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(r.join("manifest.json")).expect("m"))
            .expect("json");
    assert!(Path::new(m["experiment_file"].as_str().expect("file")).is_absolute());
    assert_eq!(
        m["inputs"].as_array().map(Vec::len),
        Some(1),
        "{}",
        m["inputs"]
    );
    // read from another folder with a file of the same relative name: the run's own is read
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(["report", s(&r)])
        .current_dir(t.join("elsewhere"))
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // the table edited: every reader refuses, naming it
    std::fs::write(t.join("ref.csv"), "t_s,value\n0,0\n0.1,0.006\n").expect("csv");
    for args in [
        vec!["report", s(&r)],
        vec!["sweep", "--resume", s(&r)],
        vec!["verify", s(&r), "--scenarios", "16"],
        vec!["reproduce", s(&r)],
    ] {
        let (code, err) = run(&args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains("ref.csv") && err.contains("has changed"),
            "{err}"
        );
    }
}

#[test]
fn verify_refuses_stale_seeds_and_sizes_no_machine_holds() {
    let t = TempDir::new("rt-verify-sizes");
    let exp = tiny(&t, "sizes", "");
    let r = t.join("run");
    ok(
        &ehatune(&["sweep", s(&exp), "--quiet", "--out", s(&r)]),
        "sweep",
    );
    for (args, needle) in [
        (vec!["--seed", "5"], "tuning scenarios"),
        (vec!["--scenarios", "18446744073709551615"], "16 to 1000000"),
        (vec!["--scenarios", "100000000"], "16 to 1000000"),
        (
            vec!["--shard", "0/2", "--scenarios", "10000000000000000"],
            "16 to 1000000",
        ),
    ] {
        let mut a = vec!["verify", s(&r)];
        a.extend(args);
        let (code, err) = run(&a);
        assert_eq!(code, Some(2), "{a:?}: {err}");
        assert!(err.contains(needle), "{a:?}: {err}");
    }
    for (set, needle) in [
        ("verify.scenarios=10000000000", "verify.scenarios"),
        ("verify.bootstrap=1000000000000", "verify.bootstrap"),
    ] {
        let (code, err) = run(&["analyze", s(&exp), "--set", set]);
        assert_eq!(code, Some(2), "{set}: {err}");
        assert!(err.contains(needle), "{err}");
    }
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(["sweep", s(&exp), "--shard", "auto", "--out"])
        .arg(t.join("shard"))
        .env("SLURM_ARRAY_TASK_ID", "0")
        .env("SLURM_ARRAY_TASK_COUNT", "99999999999")
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("SLURM_ARRAY_TASK_COUNT"), "{err}");
}

#[test]
fn names_stay_one_folder_and_out_of_generated_code() {
    let t = TempDir::new("rt-names");
    for name in ["x */\\n#define ehatune_injected 1", "../../x", "/tmp/abs"] {
        let exp = tiny(&t, "named", &format!("name = \"{name}\""));
        let (code, err) = run(&["analyze", s(&exp)]);
        assert_eq!(code, Some(2), "{name}: {err}");
        assert!(
            err.contains("`name`") && err.contains("one folder name"),
            "{err}"
        );
    }
}

#[test]
fn include_trees_chains_and_deep_keys_are_bounded() {
    let t = TempDir::new("rt-includes");
    std::fs::create_dir_all(&*t).expect("dir");
    // seven files, each including the next 20 times: read once each, not 20^6 times
    std::fs::write(t.join("f6.toml"), "[plant]\nmass = 21.0\n").expect("w");
    for i in (0..6).rev() {
        let list = vec![format!("\"f{}.toml\"", i + 1); 20].join(", ");
        std::fs::write(
            t.join(format!("f{i}.toml")),
            format!("include = [{list}]\n"),
        )
        .expect("w");
    }
    let exp = tiny(&t, "fan", "include = [\"f0.toml\"]");
    let (code, err) = run(&["analyze", s(&exp), "--json"]);
    // 20 × 6 = 120 entries, under the cap
    assert_eq!(code, Some(0), "{err}");
    // a chain of 40 files
    for i in 0..40 {
        std::fs::write(
            t.join(format!("c{i}.toml")),
            format!("include = [\"c{}.toml\"]\n", i + 1),
        )
        .expect("w");
    }
    std::fs::write(t.join("c40.toml"), "seed = 1\n").expect("w");
    let exp = tiny(&t, "chain", "include = [\"c0.toml\"]");
    let (code, err) = run(&["analyze", s(&exp)]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("nested deeper than 32"), "{err}");
    // a 30,000-segment key
    let key = format!("a{}=1", ".a".repeat(30_000));
    let exp = tiny(&t, "deep", "");
    let (code, err) = run(&["analyze", s(&exp), "--set", &key]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("at most 16 deep") && err.len() < 600, "{err}");
    // a file that is not text is named, never quoted
    let exp = tiny(&t, "environ", "include = [\"/proc/self/environ\"]");
    let (code, err) = run(&["analyze", s(&exp)]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("not a TOML text file") && !err.contains("PATH="),
        "{err}"
    );
}

#[test]
fn a_fit_with_a_mistyped_set_or_a_mismatched_sample_time_is_refused_at_load() {
    let t = TempDir::new("rt-fit");
    let src = super::root().join("experiments/fit");
    std::fs::create_dir_all(t.join("data")).expect("dir");
    for f in [
        "rig.toml",
        "data/step-10mm.csv",
        "data/ramp-5mm-s.csv",
        "data/step-20um.csv",
        "data/hold-5mm.csv",
    ] {
        std::fs::copy(src.join(f), t.join(f)).expect("copy");
    }
    let fit = std::fs::read_to_string(src.join("fit.toml")).expect("fit.toml");
    for (from, to, needle) in [
        (
            "\"controller.kind\" = \"nl-p\"",
            "\"controller.kindd\" = \"nl-p\"",
            "fit.traces[2].set",
        ),
        (
            "{ csv = \"data/step-10mm.csv\" }",
            "{ csv = \"data/step-10mm.csv\", set = { \"controller.sample_time\" = 5e-4 } }",
            "sample time 0.0005",
        ),
    ] {
        assert!(fit.contains(from));
        let p = t.join("bad-fit.toml");
        std::fs::write(&p, fit.replace(from, to)).expect("w");
        let out = t.join("never");
        let (code, err) = run(&["fit", s(&p), "--quiet", "--out", s(&out)]);
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains(needle), "{needle}: {err}");
        assert!(!out.exists(), "a refused fit wrote {}", out.display());
    }
}

/// Run with a read-only bind mount of the run folder (a user namespace: no privilege
/// needed where the kernel allows them); skipped, saying so, where it does not.
#[test]
fn a_read_only_run_folder_exports_and_verifies_elsewhere() {
    let t = TempDir::new("rt-readonly");
    let exp = tiny(&t, "ro", "[verify]\nscenarios = 16\nbootstrap = 100\nsensitivity_samples = 16\nworst_case_starts = 1");
    let r = t.join("run");
    ok(
        &ehatune(&["sweep", s(&exp), "--quiet", "--out", s(&r)]),
        "sweep",
    );
    std::fs::remove_file(r.join(".lock")).expect("no lock yet");
    let ro = t.join("ro");
    std::fs::create_dir_all(&ro).expect("dir");
    let bin = env!("CARGO_BIN_EXE_ehatune");
    let script = format!(
        "mount --bind {run} {ro} && mount -o remount,ro,bind {ro} && ! touch {ro}/x 2>/dev/null && \
         {bin} export {ro} --format json --out {out}/c.json && {bin} verify {ro} --out {out}/v --quiet; echo rc=$?",
        run = r.display(),
        ro = ro.display(),
        out = t.display()
    );
    let o = std::process::Command::new("unshare")
        .args(["-rm", "sh", "-c", &script])
        .output();
    let Ok(o) = o else {
        eprintln!("unshare is not available: the read-only case is not exercised here");
        return;
    };
    let text =
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr);
    if text.contains("mount:") || text.contains("unshare:") {
        eprintln!("no user namespaces here ({text}): the read-only case is not exercised");
        return;
    }
    // verify's exit code is its verdict (0 pass, 1 fail or undecided): not a refusal (2)
    assert!(text.contains("rc=0") || text.contains("rc=1"), "{text}");
    assert!(!text.contains("cannot open the lock"), "{text}");
    assert!(
        t.join("c.json").is_file() && t.join("v/verify.json").is_file(),
        "{text}"
    );
}
