//! Input errors: every one names the file, the key and the value at fault.

use std::path::{Path, PathBuf};

use ehatune_sim::prelude::SimError;
use thiserror::Error;

use super::ExperimentConfig;

/// Bad input: a missing or unreadable file, a syntax error, an unknown key, a wrong type or a
/// non-physical value. The CLI exits with code 2 for these.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum InputError {
    /// The file could not be read.
    #[error("cannot read {what} {path}: {error}")]
    Read {
        /// What the file is ("experiment file", "trace", ...).
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// Why (kept out of the error chain so it prints once).
        error: std::io::Error,
    },
    /// TOML syntax error (the message has line and column).
    #[error("{path}: TOML syntax error: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// The parser's message, with line and column.
        message: String,
    },
    /// A key with the wrong type, an unknown key, or a bad `--set`.
    #[error("{path}: key `{key}`: {message}")]
    Key {
        /// The file.
        path: PathBuf,
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A bad measured trace: the file, the line (1 = the header) and the column at fault.
    #[error("{path}: line {line}, column `{column}`: {message}")]
    Trace {
        /// The CSV file.
        path: PathBuf,
        /// Line of the file, 1-based (the header is line 1).
        line: u64,
        /// The column (as named in the file).
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A value out of its allowed range.
    #[error("{path}: {error}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The simulator's check.
        error: SimError,
    },
}

/// Deserialises a resolved TOML value into a configuration; errors name the key.
pub fn deserialize(value: toml::Value, path: &Path) -> Result<ExperimentConfig, InputError> {
    deserialize_table(value, path, "")
}

/// Deserialises a table of the experiment found at `prefix` (`"controller."`, or `""` for
/// the whole file); errors name the key with the prefix.
pub fn deserialize_table<T: serde::de::DeserializeOwned>(
    value: toml::Value,
    path: &Path,
    prefix: &str,
) -> Result<T, InputError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = match e.path().to_string() {
            p if p == "." => prefix.trim_end_matches('.').to_owned(),
            p => format!("{prefix}{p}"),
        };
        // toml's value deserializer appends "in `table`" lines; the key says that already
        let raw = e.inner().to_string();
        let lines: Vec<&str> = raw
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with("in `"))
            .collect();
        InputError::Key {
            path: path.to_owned(),
            key,
            message: suggest(&lines.join(" ")),
        }
    })
}

/// Adds "did you mean" to serde's unknown-field messages.
fn suggest(message: &str) -> String {
    let Some(rest) = message.strip_prefix("unknown field `") else {
        return message.to_owned();
    };
    let Some((bad, tail)) = rest.split_once('`') else {
        return message.to_owned();
    };
    let candidates: Vec<&str> = tail.split('`').skip(1).step_by(2).collect();
    let best = candidates
        .iter()
        .map(|c| (strsim::jaro_winkler(bad, c), *c))
        .max_by(|a, b| a.0.total_cmp(&b.0));
    match best {
        Some((score, c)) if score > 0.7 => format!("{message} (did you mean `{c}`?)"),
        _ => message.to_owned(),
    }
}
