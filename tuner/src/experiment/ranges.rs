//! Scenario ranges relative to the experiment's own values (`rel`) or widening a fit's
//! interval (`widen`), made absolute when the experiment is built.

use std::path::Path;

use super::scenarios::Distribution;
use super::{ExperimentConfig, InputError};

/// Fills the relative and fit-widened ranges of `[scenarios.vary]` from the values the
/// experiment (its files, their includes, the overrides, else the defaults) gives their keys.
pub(super) fn resolve_ranges(c: &mut ExperimentConfig, path: &Path) -> Result<(), InputError> {
    let relative = |d: &Distribution| match d {
        Distribution::Uniform { rel, widen, .. } => rel.is_some() || widen.is_some(),
        _ => false,
    };
    if !c.scenarios.vary.values().any(relative) {
        return Ok(());
    }
    let values = match toml::Value::try_from(&*c) {
        Ok(toml::Value::Table(t)) => t,
        _ => toml::Table::new(),
    };
    let fitted = c.fitted.clone();
    for (key, d) in c.scenarios.vary.iter_mut() {
        let v = number_at(&values, key);
        let f = fitted.get(key).map(|i| (i.low, i.high));
        d.resolve(v, f).map_err(|message| InputError::Key {
            path: path.to_owned(),
            key: format!("scenarios.vary.\"{key}\""),
            message,
        })?;
    }
    Ok(())
}

/// The value at dotted `key` of `table` (a leaf, not a table), if there is one.
pub(super) fn value_at<'a>(table: &'a toml::Table, key: &str) -> Option<&'a toml::Value> {
    let mut cur = table;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, p) in parts.iter().enumerate() {
        match cur.get(*p) {
            Some(toml::Value::Table(t)) if i + 1 < parts.len() => cur = t,
            Some(toml::Value::Table(_)) | None => return None,
            Some(v) => return (i + 1 == parts.len()).then_some(v),
        }
    }
    None
}

/// The number at dotted `key` of `table`, if there is one.
pub(super) fn number_at(table: &toml::Table, key: &str) -> Option<f64> {
    match value_at(table, key)? {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(x) => Some(*x as f64),
        _ => None,
    }
}
