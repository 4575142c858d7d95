//! What a fit adds to its run folder: `fitted.toml` (the fitted keys as an experiment fragment
//! to `include`) and `fit.json` (the intervals, and the loss of every trace and held-out trace).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::experiment::apply_value;
use crate::fit::loss::TraceLoss;
use crate::fit::sensitivity::FittedParameter;

/// One trace's result at the fitted values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceResult {
    /// The trace's file, as the experiment names it.
    pub csv: String,
    /// Its loss and features (`None`: the fitted values are invalid with its overrides).
    pub loss: Option<TraceLoss>,
}

/// `fit.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// The loss at the fitted values (sum over the traces).
    pub loss: f64,
    /// Every fitted parameter with its interval and identifiability.
    pub parameters: Vec<FittedParameter>,
    /// The fit's traces.
    pub traces: Vec<TraceResult>,
    /// The held-out traces (the fit's prediction check).
    pub holdout: Vec<TraceResult>,
}

/// Writes `fitted.toml`: the fitted keys as an experiment fragment, with a comment saying
/// where they come from.
pub fn write_fitted(path: &Path, summary: &FitSummary, source: &str) -> anyhow::Result<()> {
    let mut table = toml::Table::new();
    let mut intervals = toml::Table::new();
    for p in &summary.parameters {
        apply_value(&mut table, &p.name, toml::Value::Float(p.value))
            .map_err(|(k, m)| anyhow::anyhow!("fitted key {k}: {m}"))?;
        let mut i = toml::Table::new();
        i.insert("low".into(), toml::Value::Float(p.interval_low));
        i.insert("high".into(), toml::Value::Float(p.interval_high));
        intervals.insert(p.name.clone(), toml::Value::Table(i));
    }
    // the intervals, for ranges that widen them (`{ dist = "uniform", widen = 3.0 }`)
    table.insert("fitted".into(), toml::Value::Table(intervals));
    let mut text = format!(
        "# Fitted by `ehatune fit {source}` (loss {:.4}).\n# Use it from an experiment file: include = [\"<path to this file>\"]\n",
        summary.loss
    );
    for p in &summary.parameters {
        text.push_str(&format!("# {} = {}\n", p.name, p.describe()));
    }
    text.push('\n');
    text.push_str(&toml::to_string(&table)?);
    crate::files::write_atomic(path, text.as_bytes())
}
