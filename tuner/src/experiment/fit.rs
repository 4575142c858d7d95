//! The `[fit]` section: which experiment keys a fit identifies from measured traces, the
//! traces (and held-out ones), and the weights of the loss.
//!
//! ```toml
//! [fit]
//! traces = [
//!   { csv = "data/step-10mm.csv" },
//!   { csv = "data/step-20um.csv", set = { "controller.kind" = "nl-p" } },
//! ]
//! holdout = [{ csv = "data/hold.csv" }]
//! [fit.free]
//! "friction.coulomb" = { low = 2.0, high = 40.0 }
//! "plant.bulk_modulus" = { low = 5e7, high = 2e9, scale = "log" }
//! ```

use std::collections::BTreeMap;

use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

use super::search::{Bound, Scale};

/// The sections whose numeric keys a fit may identify.
pub const FITTABLE_SECTIONS: [&str; 4] = ["plant", "friction", "encoder", "disturbance"];

/// How a trace is replayed.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum TraceMode {
    /// The experiment's controller (with the trace's `set`) closes the loop on the simulated
    /// plant; the trace's `x_ref_m` is the reference.
    #[default]
    ClosedLoop,
    /// The recorded `u_v` (required) drives the plant sample by sample; no controller model
    /// is involved (its gains, delay and DAC need not match the firmware's).
    OpenLoop,
}

/// One measured trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TraceSpec {
    /// CSV file, relative to the experiment file: `t_s`, `x_ref_m`, `x_meas_m` required;
    /// `u_v`, `f_dis_n`, `q_dis_m3_s` optional; other columns ignored.
    pub csv: String,
    /// Overrides for this trace (the controller that ran on the rig), e.g.
    /// `{ "controller.kind" = "nl-p" }`.
    #[serde(default)]
    #[schemars(with = "BTreeMap<String, serde_json::Value>")]
    pub set: BTreeMap<String, toml::Value>,
    /// Column names of this file for the standard ones, e.g. `{ x_meas_m = "pos" }`.
    #[serde(default)]
    pub columns: BTreeMap<String, String>,
    /// `closed-loop` (default): the experiment's controller closes the loop; `open-loop`: the
    /// recorded command `u_v` drives the plant.
    #[serde(default)]
    pub mode: TraceMode,
}

fn one() -> f64 {
    1.0
}
fn fifth() -> f64 {
    0.2
}
fn half() -> f64 {
    0.5
}

/// Weights of the loss terms (each term is dimensionless; see `crate::fit::loss`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LossWeights {
    /// RMS reading error over the large-motion part, per encoder count. Default 1.
    #[serde(default = "one")]
    pub rms: f64,
    /// RMS hydraulic-force error A·ΔP (traces with `dp_pa`), per newton. Default 1.
    #[serde(default = "one")]
    pub force: f64,
    /// Rise-time difference, per 10 ms. Default 0.2.
    #[serde(default = "fifth")]
    pub rise: f64,
    /// Settling-time difference, per 10 ms. Default 0.2 (encoder noise moves a settling time
    /// by tens of milliseconds).
    #[serde(default = "fifth")]
    pub settling: f64,
    /// Final-offset difference, per encoder count. Default 0.5.
    #[serde(default = "half")]
    pub final_offset: f64,
    /// Limit-cycle amplitude difference, per encoder count. Default 0.5.
    #[serde(default = "half")]
    pub cycle: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            rms: 1.0,
            force: 1.0,
            rise: 0.2,
            settling: 0.2,
            final_offset: 0.5,
            cycle: 0.5,
        }
    }
}

/// The `[fit]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FitConfig {
    /// The keys to identify, by dotted path, with their bounds.
    pub free: BTreeMap<String, Bound>,
    /// The traces the loss is computed on.
    pub traces: Vec<TraceSpec>,
    /// Traces kept out of the fit, to check its predictions.
    #[serde(default)]
    pub holdout: Vec<TraceSpec>,
    /// Weights of the loss terms.
    #[serde(default)]
    pub loss: LossWeights,
    /// Relative sample-time tolerance of the traces' time column. Default 1e-3.
    #[serde(default = "default_tolerance")]
    pub time_tolerance: f64,
    /// Also write fitted.toml here (relative to this file), e.g. `fitted.toml` beside a
    /// tune.toml that includes it, so the next tune runs on the fit with no copying. Absent:
    /// only the run folder's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub write_fitted: Option<String>,
    /// The intervals: a parametric bootstrap of this many refits (0: the loss slices only).
    #[serde(default)]
    pub intervals: IntervalConfig,
    /// After the optimizer: scans along each key's whole range, to leave a local minimum.
    #[serde(default)]
    pub scan: ScanConfig,
}

/// `[fit.scan]`: after `[search]`'s optimizer, rounds of a scan along each free key's whole
/// range from the best point (the other keys held there, `points` values each), then a fresh
/// Nelder-Mead from the best point the scan found (or from the best, a restart, if it found
/// none lower); the rounds stop when one lowers the loss by less than 0.1 %. A loss with
/// thresholds (where a stretch of rail starts and ends, a relief valve, a whole-number lag)
/// has minima a simplex does not leave; the scan sees past them. Its rows are the `scan`
/// stage of evaluations.csv.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScanConfig {
    /// Values along each key per round (0: no scan). Default 24.
    #[serde(default = "default_scan_points")]
    pub points: usize,
    /// Most rounds. Default 6.
    #[serde(default = "default_scan_rounds")]
    pub rounds: usize,
}

impl ScanConfig {
    /// The most evaluations its rounds take in a space of `dim` keys, each round's
    /// Nelder-Mead to `iterations` (for a progress bar).
    pub fn planned(&self, dim: usize, iterations: usize) -> usize {
        if self.points == 0 {
            return 0;
        }
        self.rounds * (self.points * dim + iterations * 2 + dim + 1)
    }
}

impl Default for ScanConfig {
    fn default() -> Self {
        Self {
            points: default_scan_points(),
            rounds: default_scan_rounds(),
        }
    }
}

fn default_scan_points() -> usize {
    24
}

fn default_scan_rounds() -> usize {
    6
}

fn default_tolerance() -> f64 {
    1e-3
}

/// `[fit.intervals]`: how the intervals of the fitted values are found.
///
/// A **parametric bootstrap**: `replicates` times, every fitted trace is re-recorded from the
/// fitted model with a fresh encoder-noise realisation (as the rig would record it again),
/// the values are refitted to those recordings from the fit by Nelder-Mead, and the spread of
/// the refits gives each value's standard error, the interval at `confidence` (a Student-t
/// interval on `replicates − 1` degrees of freedom) and the correlation matrix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IntervalConfig {
    /// Refits of the bootstrap (0: no bootstrap; the intervals are the loss slices, at no
    /// stated confidence). Default 16.
    #[serde(default = "default_replicates")]
    pub replicates: usize,
    /// Confidence of the intervals. Default 0.95.
    #[serde(default = "default_confidence")]
    pub confidence: f64,
    /// Nelder-Mead iterations of each refit. Default 120.
    #[serde(default = "default_refit_iterations")]
    pub iterations: usize,
}

impl Default for IntervalConfig {
    fn default() -> Self {
        Self {
            replicates: default_replicates(),
            confidence: default_confidence(),
            iterations: default_refit_iterations(),
        }
    }
}

fn default_replicates() -> usize {
    16
}

fn default_confidence() -> f64 {
    0.95
}

fn default_refit_iterations() -> usize {
    120
}

impl FitConfig {
    /// Checks names, bounds and weights; errors name `fit.<key>`. That each free key is a
    /// numeric key of the experiment is checked by the experiment.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.free.is_empty() {
            return Err(SimError::invalid(
                "fit.free",
                "{}",
                "no free keys: add e.g. \"friction.coulomb\" = { low = 2.0, high = 40.0 }",
            ));
        }
        for (name, b) in &self.free {
            let key = format!("fit.free.\"{name}\"");
            let section = name.split('.').next().unwrap_or("");
            if !FITTABLE_SECTIONS.contains(&section) || !name.contains('.') {
                return Err(SimError::invalid(
                    key,
                    name,
                    format!(
                        "a fit identifies keys of the sections {}",
                        FITTABLE_SECTIONS.join(", ")
                    ),
                ));
            }
            if !(b.low.is_finite() && b.high.is_finite() && b.low < b.high) {
                return Err(SimError::invalid(
                    format!("{key}.high"),
                    b.high,
                    format!("bounds must be finite with low < high (low = {})", b.low),
                ));
            }
            if b.scale == Scale::Log && b.low <= 0.0 {
                return Err(SimError::invalid(
                    format!("{key}.low"),
                    b.low,
                    "a log-scale bound needs low > 0",
                ));
            }
        }
        let iv = &self.intervals;
        if iv.replicates == 1 {
            return Err(SimError::invalid(
                "fit.intervals.replicates",
                iv.replicates,
                "a spread needs at least 2 refits (0 turns the bootstrap off)",
            ));
        }
        if !(iv.confidence > 0.0 && iv.confidence < 1.0) {
            return Err(SimError::invalid(
                "fit.intervals.confidence",
                iv.confidence,
                "a confidence between 0 and 1, e.g. 0.95",
            ));
        }
        if iv.replicates > 0 && iv.iterations == 0 {
            return Err(SimError::invalid(
                "fit.intervals.iterations",
                iv.iterations,
                "a refit needs at least 1 iteration",
            ));
        }
        if self.traces.is_empty() {
            return Err(SimError::invalid(
                "fit.traces",
                "[]",
                "needs at least one trace, e.g. [{ csv = \"data/step.csv\" }]",
            ));
        }
        let w = &self.loss;
        for (k, v) in [
            ("rms", w.rms),
            ("force", w.force),
            ("rise", w.rise),
            ("settling", w.settling),
            ("final_offset", w.final_offset),
            ("cycle", w.cycle),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(
                    format!("fit.loss.{k}"),
                    v,
                    "must be a finite weight >= 0",
                ));
            }
        }
        if !(self.time_tolerance.is_finite()
            && self.time_tolerance > 0.0
            && self.time_tolerance < 0.5)
        {
            return Err(SimError::invalid(
                "fit.time_tolerance",
                self.time_tolerance,
                "must be a fraction of the sample time in (0, 0.5)",
            ));
        }
        Ok(())
    }
}
/// Checks that each `[fit.free]` key is a numeric key of the experiment (its resolved `table`)
/// and marks the whole-number ones (`plant.lag_samples`), in `[search.free]` too: a search
/// gives them whole numbers. Errors name the key in `path`.
pub(super) fn mark_free_keys(
    config: &mut super::config::ExperimentConfig,
    table: &toml::Table,
    path: &std::path::Path,
) -> Result<(), super::InputError> {
    use super::InputError;
    if let Some(fit) = &mut config.fit {
        for (key, b) in fit.free.iter_mut() {
            if super::ranges::number_at(table, key).is_none() {
                return Err(InputError::Key {
                    path: path.to_owned(),
                    key: format!("fit.free.\"{key}\""),
                    message: format!("`{key}` is not a numeric key of the experiment"),
                });
            }
            b.integer = is_integer_at(table, key);
            if b.integer && (b.low.fract() != 0.0 || b.high.fract() != 0.0 || b.low < 0.0) {
                return Err(InputError::Key {
                    path: path.to_owned(),
                    key: format!("fit.free.\"{key}\""),
                    message: format!(
                        "`{key}` takes whole numbers: its bounds must be too (low = {}, high = {})",
                        b.low, b.high
                    ),
                });
            }
        }
    }
    for (key, b) in config.search.free.iter_mut() {
        b.integer = key.contains('.') && is_integer_at(table, key);
    }
    Ok(())
}

/// Whether the dotted `key` of `table` holds a whole number (an integer key of the format).
fn is_integer_at(table: &toml::Table, key: &str) -> bool {
    matches!(
        super::ranges::value_at(table, key),
        Some(toml::Value::Integer(_))
    )
}
