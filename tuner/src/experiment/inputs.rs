//! The files an experiment was read from: what no output may replace, and what a run
//! records the SHA-256 of.

use std::path::{Path, PathBuf};

use super::Experiment;

/// `p` as an absolute path: canonical where it exists, else joined to the working folder.
pub fn absolute(p: &Path) -> PathBuf {
    p.canonicalize()
        .or_else(|_| std::path::absolute(p))
        .unwrap_or_else(|_| p.to_owned())
}

impl Experiment {
    /// The data files the experiment reads, whose content its resolved TOML names but does
    /// not hold: its signal tables, its `[fit]` traces and its plant FMU, as absolute paths. A run records
    /// each one's SHA-256, so a file edited under a run is found.
    pub fn data_files(&self) -> Vec<PathBuf> {
        let dir = self.path.parent().unwrap_or(Path::new("."));
        let traces = (self.config.fit.iter())
            .flat_map(|f| f.traces.iter().chain(&f.holdout))
            .map(|t| dir.join(&t.csv));
        let fmu = (self.config.plant.fmu.iter()).map(|f| super::external::fmu_path(self, f));
        let mut v: Vec<PathBuf> = (self.tables.keys().cloned())
            .chain(traces)
            .chain(fmu)
            .map(|p| absolute(&p))
            .collect();
        v.sort();
        v.dedup();
        v
    }

    /// Every file the experiment was read from: the file itself, its includes and its
    /// [`data_files`](Self::data_files), as absolute paths. No output may replace one.
    pub fn input_files(&self) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::iter::once(absolute(&self.path))
            .chain(self.includes.iter().cloned())
            .chain(self.data_files())
            .collect();
        v.sort();
        v.dedup();
        v
    }
}
