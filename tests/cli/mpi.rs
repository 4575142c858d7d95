//! `mpirun -n 2 ehatune tune` (a build with `--features mpi`) against the single-process run.
//!
//! The binary is `EHATUNE_MPI_BIN` (`.ci/run` builds it with `cargo build --release -p
//! ehatune-cli --features mpi --target-dir target/mpi`); without it, or without `mpirun`, the test says so
//! and passes, unless `EHATUNE_REQUIRE_MPI=1` (set by `.ci/run` when it has both).

use std::path::Path;
use std::process::Command;

use super::{ok, root, TempDir, SMALL};

/// The MPI build and `mpirun`, or why the test cannot run.
fn mpi_setup() -> Option<String> {
    let why = match std::env::var("EHATUNE_MPI_BIN") {
        Err(_) => "EHATUNE_MPI_BIN is not set (build with --features mpi)".to_owned(),
        Ok(b) if !Path::new(&b).is_file() => format!("EHATUNE_MPI_BIN={b} is not a file"),
        Ok(b) => match Command::new("mpirun").arg("--version").output() {
            Ok(o) if o.status.success() => return Some(b),
            _ => "no mpirun on the PATH".to_owned(),
        },
    };
    assert!(
        std::env::var("EHATUNE_REQUIRE_MPI").as_deref() != Ok("1"),
        "EHATUNE_REQUIRE_MPI=1 but {why}"
    );
    eprintln!("skipping the MPI test: {why}");
    None
}

fn mpirun(n: usize) -> Command {
    let mut c = Command::new("mpirun");
    // as root (a CI container) OpenMPI wants to be told; --oversubscribe lets 2 ranks run
    // on a machine that reports fewer slots
    if std::env::var("USER").as_deref() == Ok("root") || is_root() {
        c.arg("--allow-run-as-root");
    }
    c.args(["--oversubscribe", "-n", &n.to_string()]);
    c
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

#[test]
fn mpirun_two_ranks_tune_byte_identical_to_one_process() {
    let Some(bin) = mpi_setup() else {
        return;
    };
    let t = TempDir::new("mpi-tune");
    let run = |cmd: &mut Command, out: &Path, extra: &[&str], what: &str| {
        let o = cmd
            .args(["tune", "experiments/default.toml", "--quiet", "--out"])
            .arg(out)
            .args(SMALL)
            .args(extra)
            .current_dir(root())
            .output()
            .expect("runs");
        ok(&o, what);
        o
    };
    let one = t.join("one");
    let default_build = env!("CARGO_BIN_EXE_ehatune");
    run(&mut Command::new(default_build), &one, &[], "one process");
    let two = t.join("two");
    // two threads per rank (oversubscribed on 2 cores): each rank's own parallel loops run in
    // their own order, and the split work must still come out the same
    let o = run(
        mpirun(2).arg(&bin),
        &two,
        &["--threads", "2"],
        "mpirun -n 2",
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("mpi: 2 ranks"), "no traffic line: {stderr}");
    for f in ["evaluations.csv", "history.csv", "best.json"] {
        assert!(
            std::fs::read(one.join(f)).expect("one") == std::fs::read(two.join(f)).expect("two"),
            "{f} differs between one process and 2 MPI ranks"
        );
    }
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(two.join("manifest.json")).expect("manifest"))
            .expect("json");
    assert_eq!(m["status"], "complete");
    assert!(two.join("report.md").is_file() && two.join("firmware/controller.json").is_file());
    // only rank 0 printed the outcome
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.matches("best (row").count(), 1, "{stdout}");
    // verify on the ranks (its worst cases and sensitivity one after the other there, side by
    // side in one process) gives the one process's sign-off
    let verify = |cmd: &mut Command, dir: &Path, what: &str| {
        let o = cmd
            .args(["verify", "--scenarios", "256", "--quiet"])
            .arg(dir)
            .current_dir(root())
            .output()
            .expect("runs");
        // (exit 1 is a sign-off that fails or is undecided at this size: a sign-off all the same)
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{what}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = std::fs::read_to_string(dir.join("verify/verify.json")).expect("verify.json");
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
        v["run"] = serde_json::Value::Null;
        (
            v,
            std::fs::read(dir.join("verify/per-scenario.csv")).expect("csv"),
        )
    };
    let a = verify(
        &mut Command::new(default_build),
        &one,
        "verify, one process",
    );
    let b = verify(mpirun(2).arg(&bin), &two, "verify, mpirun -n 2");
    assert!(
        a.0 == b.0,
        "verify.json differs between one process and 2 MPI ranks"
    );
    assert!(
        a.1 == b.1,
        "per-scenario.csv differs between one process and 2 MPI ranks"
    );
    assert!(a.0["worst_cases"].as_array().is_some_and(|w| !w.is_empty()));
}
