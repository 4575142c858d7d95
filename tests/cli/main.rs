//! End-to-end tests of the `ehatune` binary: output contracts, exit codes and error messages.

mod analyze;
mod bad_input;
mod bench;
mod browser;
mod calibrate;
mod compare;
mod export;
mod faults;
mod fit;
mod fit_noise;
mod fit_scan;
mod fmu;
mod fmu_plant;
mod front;
mod init;
mod keys;
mod mpi;
mod paper;
mod plan;
mod polish;
mod python;
mod racing;
mod red_team;
mod rig;
mod robust;
mod scenarios;
mod shards;
mod simulate;
mod tune;
mod verify;

use std::path::PathBuf;
use std::process::{Command, Output};

/// `--set` arguments that shrink the default tune to a few seconds (4 scenarios, 24 design
/// points, one short Nelder-Mead start).
pub const SMALL: [&str; 8] = [
    "--set",
    "scenarios.count=4",
    "--set",
    "search.candidates=24",
    "--set",
    "search.iterations=8",
    "--set",
    "search.starts=1",
];

/// A small complete tune of experiments/default.toml ([`SMALL`]) into `dir`.
pub fn small_tune(dir: &std::path::Path) {
    let mut args = vec![
        "tune",
        "experiments/default.toml",
        "--quiet",
        "--out",
        dir.to_str().expect("utf8"),
    ];
    args.extend(SMALL);
    let out = ehatune(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Asserts that a command exited 0, showing its output otherwise.
pub fn ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs the binary from the repository root.
pub fn ehatune(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ehatune"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the ehatune binary runs")
}

/// A folder under the system temp folder for one test, removed with everything in it when
/// dropped (so `cargo test` leaves nothing behind).
pub struct TempDir(PathBuf);

impl TempDir {
    /// `ehatune-<pid>-<name>` under the temp folder, empty.
    pub fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("ehatune-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        Self(d)
    }
}

impl std::ops::Deref for TempDir {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for TempDir {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Stdout parsed as JSON, asserting exit 0.
pub fn json(args: &[&str]) -> serde_json::Value {
    let out = ehatune(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON on stdout")
}

/// Number at a JSON pointer.
pub fn num(v: &serde_json::Value, ptr: &str) -> f64 {
    v.pointer(ptr)
        .and_then(|x| x.as_f64())
        .unwrap_or_else(|| panic!("{ptr} missing in {v}"))
}
