//! Faults after the fact: a run folder whose rows were edited, a run killed between its last
//! evaluation and its report or firmware, inputs that never end, output that cannot be
//! written.

use std::path::Path;

use crate::{ehatune, root};

use crate::small_tune;

fn tmp(name: &str) -> crate::TempDir {
    crate::TempDir::new(&format!("faults-{name}"))
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Sets the manifest's status, as a kill leaves it.
fn set_status(d: &Path, status: &str) {
    let p = d.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).expect("manifest")).expect("json");
    m["status"] = serde_json::Value::String(status.into());
    std::fs::write(&p, serde_json::to_string_pretty(&m).expect("json")).expect("write");
}

/// A middle row of evaluations.csv with a better objective typed in is found and named by
/// resume, report, export and verify, wherever it is; the file is left as it was.
#[test]
fn an_edited_middle_row_is_named_by_every_reader() {
    let d = tmp("edited-row");
    small_tune(&d);
    let path = d.join("evaluations.csv");
    let text = std::fs::read_to_string(&path).expect("csv");
    let header: Vec<&str> = text.lines().next().expect("header").split(',').collect();
    let i_obj = header
        .iter()
        .position(|h| *h == "objective")
        .expect("column");
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    // row 10 (line 12): its objective becomes 0.001, better than any real candidate
    let mut f: Vec<String> = lines[11].split(',').map(str::to_owned).collect();
    f[i_obj] = "0.001".into();
    lines[11] = f.join(",");
    let edited = lines.join("\n") + "\n";
    std::fs::write(&path, &edited).expect("edit");
    let run = d.to_str().expect("utf8");
    let checks: [&[&str]; 3] = [
        &["report", run],
        &["export", run, "--format", "json"],
        &["verify", run, "--scenarios", "16"],
    ];
    for args in checks {
        let o = ehatune(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(
            e.contains("row 10 (line 12) does not match its checksum")
                && e.contains("evaluations.csv"),
            "{args:?}: {e}"
        );
    }
    set_status(&d, "interrupted");
    let o = ehatune(&["tune", "--resume", run, "--quiet"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("row 10 (line 12)") && !e.contains("torn"), "{e}");
    assert!(e.contains("keep only the first 11 lines"), "{e}");
    assert_eq!(
        std::fs::read_to_string(&path).expect("csv"),
        edited,
        "resume must not cut the rows after the bad one"
    );
}

/// A run killed after its last evaluation but before its report and firmware: resume writes
/// them, the same files an uninterrupted run writes.
#[test]
fn a_run_killed_before_its_report_and_firmware_gets_them_on_resume() {
    let d = tmp("finish");
    small_tune(&d);
    let files = [
        "report.md",
        "firmware/ehatune_controller.h",
        "firmware/ehatune_controller.c",
        "firmware/controller.json",
    ];
    let before: Vec<Vec<u8>> = files
        .iter()
        .map(|f| std::fs::read(d.join(f)).expect("written by tune"))
        .collect();
    std::fs::remove_file(d.join("report.md")).expect("rm");
    std::fs::remove_file(d.join("report.html")).expect("rm");
    std::fs::remove_dir_all(d.join("firmware")).expect("rm");
    let run = d.to_str().expect("utf8");
    let o = ehatune(&["tune", "--resume", run, "--quiet"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        out.contains("has no firmware or report: writing them"),
        "{out}"
    );
    for (f, b) in files.iter().zip(&before) {
        let now = std::fs::read(d.join(f)).unwrap_or_else(|_| panic!("{f} rewritten"));
        assert!(&now == b, "{f} differs from the uninterrupted run's");
    }
    assert!(d.join("report.html").is_file());
    // and now there is nothing left to do
    let o = ehatune(&["tune", "--resume", run, "--quiet"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("nothing to resume"));
}

/// A signal table that never ends (`/dev/zero`) is refused after at most the cap, naming the
/// key and the file.
#[cfg(unix)]
#[test]
fn a_signal_file_that_never_ends_is_refused() {
    let d = tmp("devzero");
    std::fs::create_dir_all(&*d).expect("dir");
    let exp = d.join("zero.toml");
    let base = root().join("experiments/paper/p585.toml");
    std::fs::write(
        &exp,
        format!(
            "include = [{:?}]\n[disturbance.force]\ncsv = \"/dev/zero\"\n",
            base.display().to_string()
        ),
    )
    .expect("write");
    let o = ehatune(&["simulate", exp.to_str().expect("utf8")]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("disturbance.force.csv") && e.contains("/dev/zero") && e.contains("larger than"),
        "{e}"
    );
}

/// `--json` into a full disk is a failure (exit 1 naming stdout), not a silent success.
#[cfg(target_os = "linux")]
#[test]
fn json_to_a_full_disk_fails() {
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(["analyze", "experiments/paper/p585.toml", "--json"])
        .current_dir(root())
        .stdout(full)
        .output()
        .expect("runs");
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("stdout"), "{e}");
}

/// SIGTERM while a 10-million-candidate design is being built (before any run folder) ends
/// the process at once with 130 and writes nothing.
#[cfg(unix)]
#[test]
fn a_signal_during_setup_ends_the_run_at_once() {
    let d = tmp("setup-signal");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args([
            "sweep",
            "experiments/sweep.toml",
            "--quiet",
            "--set",
            "search.candidates=10000000",
            "--set",
            "search.design=random",
            "--set",
            "scenarios.count=1",
            "--set",
            "duration_s=0.1",
            "--out",
            d.to_str().expect("utf8"),
        ])
        .current_dir(root())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("starts");
    std::thread::sleep(std::time::Duration::from_millis(400));
    let t0 = std::time::Instant::now();
    let ok = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(ok.success());
    let out = child.wait_with_output().expect("ends");
    let e = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{e}");
    assert!(t0.elapsed().as_secs_f64() < 2.0, "took {:?}", t0.elapsed());
    assert!(e.contains("interrupted before anything was written"), "{e}");
    assert!(!d.exists(), "no run folder");
}
