//! Helpers shared by the library-level tests (the tests themselves are in `main.rs`).

use std::path::PathBuf;

use ehatune_objectives::EpisodeMetrics;
use ehatune_tuner::simulate::simulate;
use ehatune_tuner::Experiment;

/// Path of a file under the repository's `experiments/`.
pub fn experiment_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../experiments")
        .join(rel)
}

/// Loads an experiment with overrides.
pub fn load(rel: &str, sets: &[&str]) -> Experiment {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    match Experiment::load(&experiment_path(rel), &sets) {
        Ok(e) => e,
        Err(e) => panic!("{rel}: {e}"),
    }
}

/// Nominal-episode metrics of an experiment with overrides.
pub fn metrics(rel: &str, sets: &[&str]) -> EpisodeMetrics {
    simulate(&load(rel, sets), false).0.metrics
}
