//! Interruption and recovery: SIGINT, SIGTERM and SIGKILL mid-run, a torn last row, and
//! resuming to byte-identical results.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::{ehatune, root};

fn tmp(name: &str) -> crate::TempDir {
    crate::TempDir::new(&format!("robust-{name}"))
}

const SWEEP: [&str; 4] = [
    "--set",
    "search.candidates=3000",
    "--set",
    "scenarios.count=8",
];

/// `sweep experiments/sweep.toml` of the standard size into `dir`.
fn sweep_args(dir: &Path) -> Vec<String> {
    let mut a: Vec<String> = ["sweep", "experiments/sweep.toml", "--quiet", "--out"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    a.push(dir.to_str().expect("utf8").to_owned());
    a.extend(SWEEP.iter().map(|s| s.to_string()));
    a
}

fn spawn(args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(args)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("ehatune starts")
}

fn rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("evaluations.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// Waits until at least `n` rows are on disk (or the process ended).
fn wait_rows(child: &mut Child, dir: &Path, n: usize) {
    let t0 = Instant::now();
    while rows(dir) < n && t0.elapsed() < Duration::from_secs(60) {
        if child.try_wait().ok().flatten().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(ok.success());
}

fn reference(name: &str) -> crate::TempDir {
    let d = tmp(&format!("reference-{name}"));
    let args = sweep_args(&d);
    let out = ehatune(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    d
}

fn same(a: &Path, b: &Path) {
    for f in ["evaluations.csv", "best.json"] {
        let x = std::fs::read(a.join(f)).expect("read");
        let y = std::fs::read(b.join(f)).expect("read");
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

fn resume(cmd: &str, dir: &Path) {
    let out = ehatune(&[cmd, "--resume", dir.to_str().expect("utf8"), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `tune experiments/default.toml --quiet [flags] --out DIR --set KV...`.
fn tune_args(dir: &Path, flags: &[&str], sets: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = ["tune", "experiments/default.toml", "--quiet"]
        .iter()
        .chain(flags)
        .map(|s| s.to_string())
        .collect();
    a.extend(["--out".to_owned(), dir.to_str().expect("utf8").to_owned()]);
    for kv in sets {
        a.extend(["--set".to_owned(), kv.to_string()]);
    }
    a
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).expect("manifest"))
        .expect("json")
}

#[test]
fn sigint_stops_within_a_second_and_resume_matches_an_uninterrupted_run() {
    let r = reference("sigint");
    for sig in ["-INT", "-TERM"] {
        let d = tmp(&format!("sig{sig}"));
        let args = sweep_args(&d);
        let mut child = spawn(&args);
        wait_rows(&mut child, &d, 200);
        signal(&child, sig);
        let t0 = Instant::now();
        let out = child.wait_with_output().expect("exits");
        assert!(
            t0.elapsed() < Duration::from_secs(2),
            "stopped in {:?}",
            t0.elapsed()
        );
        assert_eq!(
            out.status.code(),
            Some(130),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));
        let m = manifest(&d);
        assert_eq!(m["status"], "interrupted");
        let n = m["evaluations"].as_u64().expect("count") as usize;
        assert_eq!(n, rows(&d), "manifest counts the rows on disk");
        assert!(n < 3000, "it stopped early ({n})");
        resume("sweep", &d);
        assert_eq!(manifest(&d)["status"], "complete");
        same(&r, &d);
    }
}

#[test]
fn sigkill_leaves_a_folder_that_resume_recovers() {
    let r = reference("sigkill");
    let d = tmp("kill");
    let args = sweep_args(&d);
    let mut child = spawn(&args);
    wait_rows(&mut child, &d, 300);
    signal(&child, "-KILL");
    let _ = child.wait();
    assert_eq!(
        manifest(&d)["status"],
        "running",
        "the manifest is written at the start"
    );
    resume("sweep", &d);
    same(&r, &d);
}

#[test]
fn a_torn_last_row_is_discarded_on_resume() {
    let r = reference("torn");
    let d = tmp("torn");
    let args = sweep_args(&d);
    let mut child = spawn(&args);
    wait_rows(&mut child, &d, 200);
    signal(&child, "-KILL");
    let _ = child.wait();
    // keep 150 whole rows and half of the next one, as a kill mid-write leaves it
    let text = std::fs::read_to_string(d.join("evaluations.csv")).expect("csv");
    let lines: Vec<&str> = text.lines().collect();
    let mut torn = lines[..151].join("\n");
    torn.push('\n');
    torn.push_str(&lines[151][..lines[151].len() / 2]);
    std::fs::write(d.join("evaluations.csv"), torn).expect("write");
    let out = ehatune(&["sweep", "--resume", d.to_str().expect("utf8"), "--quiet"]);
    assert!(out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("torn"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    same(&r, &d);
}

#[test]
fn an_interrupted_tune_resumes_to_the_same_result() {
    let tune_args = |dir: &Path| {
        tune_args(
            dir,
            &[],
            &[
                "scenarios.count=16",
                "search.candidates=256",
                "search.iterations=150",
                "search.starts=3",
            ],
        )
    };
    let a = tmp("tune-ref");
    assert!(
        ehatune(&tune_args(&a).iter().map(String::as_str).collect::<Vec<_>>())
            .status
            .success()
    );
    let d = tmp("tune-int");
    let args = tune_args(&d);
    let mut child = spawn(&args);
    wait_rows(&mut child, &d, 300); // into the Nelder-Mead stage
    signal(&child, "-INT");
    let out = child.wait_with_output().expect("exits");
    assert_eq!(
        out.status.code(),
        Some(130),
        "interrupted: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(rows(&d) >= 256, "stopped inside the optimizer stage");
    resume("tune", &d);
    same(&a, &d);
    assert_eq!(
        std::fs::read(a.join("history.csv")).ok(),
        std::fs::read(d.join("history.csv")).ok()
    );
}

/// Resume appends rows in this version's layout and finds its columns by name: an
/// evaluations.csv whose header has a column this ehatune does not write (an old or edited
/// run) is refused with the column named, not silently misread.
#[test]
fn resume_refuses_a_header_with_a_foreign_column() {
    let d = tmp("header");
    let out = ehatune(&[
        "sweep",
        "experiments/sweep.toml",
        "--quiet",
        "--out",
        d.to_str().expect("utf8"),
        "--set",
        "search.candidates=16",
        "--set",
        "scenarios.count=2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // as if interrupted, with a column inserted after `stage` in the header and every row
    let m = std::fs::read_to_string(d.join("manifest.json")).expect("manifest");
    std::fs::write(
        d.join("manifest.json"),
        m.replace("\"status\": \"complete\"", "\"status\": \"interrupted\""),
    )
    .expect("write");
    let csv = std::fs::read_to_string(d.join("evaluations.csv")).expect("csv");
    let edited: String = csv
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let (a, b) = l
                .split_once(",design,")
                .or_else(|| l.split_once(",stage,"))
                .expect("a stage field");
            let mid = if i == 0 {
                ",stage,wall_ms,"
            } else {
                ",design,12,"
            };
            format!("{a}{mid}{b}\n")
        })
        .collect();
    std::fs::write(d.join("evaluations.csv"), &edited).expect("write");
    let out = ehatune(&["sweep", "--resume", d.to_str().expect("utf8"), "--quiet"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("does not match") && err.contains("`wall_ms`"),
        "the error names the foreign column: {err}"
    );
    // nothing was appended to or cut from the file
    assert_eq!(
        std::fs::read_to_string(d.join("evaluations.csv")).expect("csv"),
        edited
    );
}

/// Ctrl-C inside Nelder-Mead (many short starts, so the signal lands mid-solver, where argmin
/// unwraps a cost error) ends like Ctrl-C in the design: exit 130, an "interrupted" manifest,
/// and a resume identical to an uninterrupted run. It used to panic (exit 101). A rung's
/// candidates are scored side by side before its rows are written (then in a burst), so the
/// signal is sent once the design's 64 rows are out (it lands while the first rung is scored)
/// and once the first rung's rows are (while the second is).
#[test]
fn sigint_inside_nelder_mead_is_an_interruption_not_a_panic() {
    let args = |dir: &Path| {
        tune_args(
            dir,
            &["--threads", "1"],
            &[
                "scenarios.count=8",
                "search.candidates=64",
                "search.starts=60",
                "search.iterations=4",
                "search.halving={after=[2], keep=[30]}",
            ],
        )
    };
    let r = tmp("nm-ref");
    let out = ehatune(&args(&r).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (i, after) in [64, 65].into_iter().enumerate() {
        let d = tmp(&format!("nm-int{i}"));
        let mut child = spawn(&args(&d));
        wait_rows(&mut child, &d, after);
        signal(&child, "-INT");
        let out = child.wait_with_output().expect("exits");
        assert_eq!(
            out.status.code(),
            Some(130),
            "interrupted inside Nelder-Mead: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(manifest(&d)["status"], "interrupted");
        resume("tune", &d);
        same(&r, &d);
    }
}

/// While a process holds a run folder, every command that would write there is refused with
/// exit 2 naming the folder and the holder's pid; once it lets go they work again.
#[test]
fn a_run_folder_in_use_is_refused_by_resume_report_export_and_verify() {
    let d = tmp("locked");
    let mut args = tune_args(&d, &[], &[]);
    args.extend(crate::SMALL.iter().map(|s| s.to_string()));
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    assert!(ehatune(&a).status.success());
    let lock = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(d.join(".lock"))
        .expect("the run left its lock file");
    lock.try_lock().expect("nobody holds it after the run");
    // as if interrupted: a resume would write the folder
    let m = d.join("manifest.json");
    let text = std::fs::read_to_string(&m).expect("manifest");
    std::fs::write(
        &m,
        text.replace("\"status\": \"complete\"", "\"status\": \"interrupted\""),
    )
    .expect("manifest");
    // and still being written: no best.json yet
    let best = d.join("best.json");
    std::fs::rename(&best, d.join("best.json.away")).expect("move");
    let run = d.to_str().expect("utf8");
    for cmd in [
        vec!["tune", "--resume", run, "--quiet"],
        vec!["report", run],
        vec!["export", run, "--format", "json"],
        vec!["verify", run, "--scenarios", "16", "--quiet"],
    ] {
        let o = ehatune(&cmd);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(
            err.contains("in use") && err.contains(run),
            "{cmd:?}: {err}"
        );
    }
    lock.unlock().expect("unlock");
    std::fs::rename(d.join("best.json.away"), &best).expect("move back");
    assert!(ehatune(&["report", run]).status.success());
    // an export may not land on a file of the run
    for f in ["evaluations.csv", "manifest.json", "best.json"] {
        let target = d.join(f);
        let before = std::fs::read(&target).expect("run file");
        let o = ehatune(&[
            "export",
            run,
            "--format",
            "json",
            "--out",
            target.to_str().expect("utf8"),
        ]);
        assert_eq!(o.status.code(), Some(2), "{f}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("would overwrite"));
        assert_eq!(
            std::fs::read(&target).expect("run file"),
            before,
            "{f} untouched"
        );
    }
}

/// A run folder whose best.json or manifest was edited by hand is refused, naming the file.
#[test]
fn an_edited_best_json_or_manifest_is_refused() {
    let d = tmp("edited");
    let mut args = tune_args(&d, &[], &[]);
    args.extend(crate::SMALL.iter().map(|s| s.to_string()));
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    assert!(ehatune(&a).status.success());
    let run = d.to_str().expect("utf8");
    let best = d.join("best.json");
    let text = std::fs::read_to_string(&best).expect("best");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let kp = v["parameters"]["kp"].as_f64().expect("kp");
    let edited = text.replacen(
        &format!("\"kp\": {kp}"),
        &format!("\"kp\": {}", kp * 2.0),
        1,
    );
    assert_ne!(edited, text);
    std::fs::write(&best, &edited).expect("edit");
    for cmd in [vec!["export", run, "--format", "json"], vec!["report", run]] {
        let o = ehatune(&cmd);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(
            err.contains("best.json") && err.contains("does not match row"),
            "{err}"
        );
    }
    std::fs::write(&best, &text).expect("restore");
    let m = d.join("manifest.json");
    let mt = std::fs::read_to_string(&m).expect("manifest");
    std::fs::write(&m, mt.replacen("duration_s = 5.0", "duration_s = 4.0", 1)).expect("edit");
    let o = ehatune(&["report", run]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("experiment_sha256"), "{err}");
}

/// A raced tune (`experiments/racing.toml`, smaller) stopped by SIGINT inside the optimizer
/// and resumed ends byte for byte as the uninterrupted one: the incumbent each batch races
/// against is rebuilt from the rows on disk.
#[test]
fn an_interrupted_raced_tune_resumes_to_the_same_result() {
    interrupt_and_resume("race", "experiments/racing.toml", &["search.starts=3"]);
}

/// The same for halved Nelder-Mead starts (`experiments/default.toml`): the rungs replay
/// from the rows on disk.
#[test]
fn an_interrupted_halved_tune_resumes_to_the_same_result() {
    interrupt_and_resume(
        "halve",
        "experiments/default.toml",
        &[
            "search.starts=6",
            "search.halving={after=[3, 6], keep=[4, 2]}",
        ],
    );
}

fn interrupt_and_resume(name: &str, exp: &str, sets: &[&str]) {
    let args = |dir: &Path| {
        let mut all = vec![
            "scenarios.count=16",
            "search.racing.stages=[4, 16]",
            "search.rerank.scenarios=16",
            "search.candidates=256",
            "search.iterations=150",
        ];
        all.extend(sets);
        let mut a = tune_args(dir, &[], &all);
        a[1] = exp.into();
        a
    };
    let a = tmp(&format!("{name}-ref"));
    let out = ehatune(&args(&a).iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let d = tmp(&format!("{name}-int"));
    let mut child = spawn(&args(&d));
    wait_rows(&mut child, &d, 300);
    signal(&child, "-INT");
    let out = child.wait_with_output().expect("exits");
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(rows(&d) >= 256, "stopped inside the optimizer stage");
    resume("tune", &d);
    same(&a, &d);
}
