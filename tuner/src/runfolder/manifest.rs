//! `manifest.json`: what was run (the resolved experiment and its hash), by what (version,
//! commit, rustc, platform), how far it got (status, evaluations) and how fast.

use serde::{Deserialize, Serialize};

/// Which command made the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The design only.
    Sweep,
    /// The design, then the optimizer.
    Tune,
    /// A tune of experiment keys against measured traces.
    Fit,
}

impl Mode {
    /// The command's name.
    pub fn command(self) -> &'static str {
        match self {
            Mode::Sweep => "sweep",
            Mode::Tune => "tune",
            Mode::Fit => "fit",
        }
    }
}

/// How far a run got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Started, not finished (or killed).
    Running,
    /// Stopped by SIGINT/SIGTERM; resumable.
    Interrupted,
    /// Finished; best.json is final.
    Complete,
}

/// `manifest.json`. Written when the run starts, when it is interrupted and when it ends;
/// its keys are written in sorted order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `std::env::consts::ARCH`.
    pub arch: String,
    /// `sweep`, `tune` or `fit`.
    pub command: Mode,
    /// Episodes simulated by this process (not those replayed on resume).
    pub episodes: usize,
    /// Episodes per second of wall time.
    pub episodes_per_s: f64,
    /// Candidate evaluations on disk.
    pub evaluations: usize,
    /// The resolved experiment as JSON (for reading; `experiment_toml` is what is re-run).
    pub experiment: serde_json::Value,
    /// The file it came from.
    pub experiment_file: String,
    /// Its name.
    pub experiment_name: String,
    /// SHA-256 of `experiment_toml`.
    pub experiment_sha256: String,
    /// The resolved experiment as canonical TOML.
    pub experiment_toml: String,
    /// When the manifest was last written (UTC).
    pub finished_utc: String,
    /// The commit the binary was built from, if known.
    pub git_commit: Option<String>,
    /// Seed of the held-out scenarios.
    pub holdout_seed: u64,
    /// `std::env::consts::OS`.
    pub os: String,
    /// Rows on disk when a resume started.
    pub resumed_from_evaluations: Option<usize>,
    /// The compiler version.
    pub rustc: String,
    /// Scenarios per candidate.
    pub scenarios: usize,
    /// Scenario seed.
    pub seed: u64,
    /// When the run started (UTC).
    pub started_utc: String,
    /// How far it got.
    pub status: Status,
    /// Worker threads.
    pub threads: usize,
    /// `ehatune`.
    pub tool: String,
    /// ehatune's version.
    pub version: String,
    /// Wall time so far, s.
    pub wall_s: f64,
}
