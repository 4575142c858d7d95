//! `manifest.json`: what was run (the resolved experiment and its hash), by what (version,
//! commit, rustc, platform), how far it got (status, evaluations) and how fast.

use serde::{Deserialize, Serialize};

pub use crate::context::Mode;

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
    /// `objective.percentile`: the quantile that the `settling_time_s_percentile` column of
    /// evaluations.csv and best.json's summaries hold (absent before it was recorded: 90).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub percentile: Option<f64>,
    /// What scored the candidates: `scenarios`, `paper-table` (a calibration) or `traces` (a
    /// fit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scoring: Option<crate::search::Scoring>,
    /// Rows on disk when a resume started.
    pub resumed_from_evaluations: Option<usize>,
    /// For a shard of a sweep: which part of the design it evaluates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<Shard>,
    /// For a shard of `simulate` or `verify`: the SHA-256 of its episodes.csv.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub episodes_sha256: Option<String>,
    /// For a shard of `verify`: the run folder and the candidate it verifies (`None`: the
    /// best, as best.json holds it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verifies: Option<(String, Option<usize>)>,
    /// For a shard of `verify`: the SHA-256 of the controller it verifies (its JSON), so a
    /// merge cannot join shards of two controllers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verified_controller_sha256: Option<String>,
    /// The data files the experiment read (signal tables, `[fit]` traces) with their SHA-256:
    /// the resolved TOML names them but does not hold them, so resume, verify, report and
    /// reproduce check that they are unchanged.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inputs: Vec<InputFile>,
    /// For a run merged from shards: how many.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merged_shards: Option<usize>,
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

/// A data file a run read: its absolute path and SHA-256.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputFile {
    /// Absolute path.
    pub path: String,
    /// SHA-256 of its bytes, hex.
    pub sha256: String,
}

/// Shard `index` of `count`: the design rows `first..end` of the whole sweep (its own
/// evaluations.csv numbers them from 0). `ehatune merge` puts the shards back together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K, from 0.
    pub index: usize,
    /// N, the number of shards.
    pub count: usize,
    /// The first design row of this shard (of the whole sweep).
    pub first: usize,
    /// One past its last.
    pub end: usize,
}

impl Shard {
    /// Shard `index` of `count` of a design of `rows` rows: the contiguous rows
    /// `⌊index·rows/count⌋ .. ⌊(index+1)·rows/count⌋`, so any count works and the shards
    /// differ in size by at most one row.
    pub fn of(index: usize, count: usize, rows: usize) -> Self {
        let at = |k: usize| (k as u128 * rows as u128 / count.max(1) as u128) as usize;
        Self {
            index,
            count,
            first: at(index),
            end: at(index + 1),
        }
    }

    /// Its rows.
    pub fn len(&self) -> usize {
        self.end - self.first
    }

    /// Whether it has none (more shards than design rows).
    pub fn is_empty(&self) -> bool {
        self.end == self.first
    }
}

#[cfg(test)]
mod tests {
    use super::Shard;

    #[test]
    fn shards_cover_the_design_once_in_order_for_any_count() {
        for rows in [0, 1, 7, 64, 1000, 4096] {
            for count in 1..=9 {
                let mut next = 0;
                for k in 0..count {
                    let s = Shard::of(k, count, rows);
                    assert_eq!(s.first, next, "rows {rows}, shard {k}/{count}");
                    assert!(s.len() <= rows / count + 1);
                    next = s.end;
                }
                assert_eq!(next, rows);
            }
        }
    }
}
