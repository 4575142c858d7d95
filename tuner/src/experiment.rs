//! Experiment files: TOML → `--set` overrides → [`ExperimentConfig`] → validated [`Experiment`].
//!
//! Validation happens once, in [`Experiment::load`]; only an [`Experiment`] can be simulated.
//! Every error is an [`InputError`] that names the file, the key and the value at fault.

use std::path::{Path, PathBuf};

use ehatune_objectives::{MetricsConfig, ObjectiveConfig};
use ehatune_sim::prelude::*;
use ehatune_sim::signal::parse_table;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::analysis::AnalysisConfig;
use crate::scenarios::ScenarioConfig;
use crate::search::SearchConfig;

/// Bad input: a missing or unreadable file, a syntax error, an unknown key, a wrong type or a
/// non-physical value. The CLI exits with code 2 for these.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum InputError {
    /// The file could not be read.
    #[error("cannot read experiment file {path}: {error}")]
    Read {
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
    /// A value out of its allowed range.
    #[error("{path}: {error}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The simulator's check.
        error: SimError,
    },
}

fn dot() -> String {
    ".".into()
}

/// The `[calibration]` table: the search's free parameters are experiment keys (e.g.
/// `"friction.static"`) and each candidate is scored by running the paper's experiments with
/// them ([`crate::paper::calibration_objective`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Folder of the paper's experiment files, relative to this file. Default `.`.
    #[serde(default = "dot")]
    pub experiments: String,
    /// Relative perturbation for a robust fit, e.g. 0.1: each candidate is also scored with
    /// every free parameter alone at (1 − p) and (1 + p) times its value and at every corner of
    /// the ±p box (1 + 2n + 2ⁿ paper runs; 25 for four parameters), and its objective is the
    /// worst (or mean, see `perturbation_stat`) of them, so a set that passes only on a knife
    /// edge loses to one that keeps passing when its parameters are off. Default 0 (nominal
    /// only).
    #[serde(default)]
    pub perturbation: f64,
    /// How the perturbed runs combine: `worst` (default) or `mean` (each perturbed set that
    /// fails a row costs 1/(number of sets)).
    #[serde(default)]
    pub perturbation_stat: PerturbationStat,
    /// Fixed overrides applied to every paper experiment before the free parameters, e.g.
    /// `["friction.model=lugre"]` to calibrate another friction model. Default none.
    #[serde(default)]
    pub sets: Vec<String>,
}

/// How a robust calibration combines its perturbed runs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PerturbationStat {
    /// The worst objective over the nominal and perturbed sets.
    #[default]
    Worst,
    /// The mean objective over them.
    Mean,
}

/// Force and flow disturbances.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbances {
    /// F_dis(t), N.
    pub force: SignalConfig,
    /// Q_dis(t), m³/s.
    pub flow: SignalConfig,
}

fn default_duration() -> f64 {
    3.0
}

/// An experiment file as written (all sections optional; defaults are the paper's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name used for the results folder; default the file's stem.
    #[serde(default)]
    pub name: Option<String>,
    /// One paragraph saying what the experiment shows.
    #[serde(default)]
    pub description: String,
    /// Episode length, s. Default 3.
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    /// Seed of everything random in the experiment. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// Plant parameters.
    #[serde(default)]
    pub plant: PlantParams,
    /// Friction.
    #[serde(default)]
    pub friction: FrictionParams,
    /// Encoder.
    #[serde(default)]
    pub encoder: EncoderParams,
    /// Controller.
    #[serde(default)]
    pub controller: ControllerConfig,
    /// Integration settings.
    #[serde(default)]
    pub numerics: Numerics,
    /// Desired position x_d(t), m.
    #[serde(default)]
    pub reference: SignalConfig,
    /// Disturbances.
    #[serde(default)]
    pub disturbance: Disturbances,
    /// Metric settings.
    #[serde(default)]
    pub metrics: MetricsConfig,
    /// Linear analysis and margin constraints.
    #[serde(default)]
    pub analysis: AnalysisConfig,
    /// Stochastic scenarios.
    #[serde(default)]
    pub scenarios: ScenarioConfig,
    /// The objective over scenarios and its constraints.
    #[serde(default)]
    pub objective: ObjectiveConfig,
    /// Free parameters, designs and optimizer for `sweep` and `tune`.
    #[serde(default)]
    pub search: SearchConfig,
    /// Present for a friction calibration against the paper.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationConfig>,
}

/// A validated experiment with its CSV tables loaded.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The resolved configuration (defaults filled in, overrides applied).
    pub config: ExperimentConfig,
    /// The file it came from.
    pub path: PathBuf,
    /// Its name.
    pub name: String,
    /// The TOML table it was built from (overrides applied); scenarios are drawn on it.
    pub table: toml::Table,
    reference: Signal,
    force: Signal,
    flow: Signal,
}

impl Experiment {
    /// Reads, overrides (`KEY=VALUE` strings) and validates an experiment file.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, InputError> {
        let text = std::fs::read_to_string(path).map_err(|error| InputError::Read {
            path: path.to_owned(),
            error,
        })?;
        Self::from_str(&text, path, sets)
    }

    /// As [`Experiment::load`], from the file's text (`path` names it in errors and anchors
    /// relative CSV paths).
    pub fn from_str(text: &str, path: &Path, sets: &[String]) -> Result<Self, InputError> {
        let mut table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| InputError::Syntax {
                    path: path.to_owned(),
                    message: e.to_string().trim().to_owned(),
                })?;
        for s in sets {
            apply_set(&mut table, s).map_err(|(key, message)| InputError::Key {
                path: path.to_owned(),
                key,
                message,
            })?;
        }
        let config = deserialize(toml::Value::Table(table.clone()), path)?;
        let mut e = Self::from_config(config, path)?;
        e.table = table;
        crate::scenarios::validate(&e, path)?;
        if let (Some(dir), Some(c)) = (e.calibration_dir(), &e.config.calibration) {
            // the fixed overrides must apply to the paper's experiments
            if !c.sets.is_empty() {
                let probe = dir.join("p585.toml");
                if let Err(err) = Self::load(&probe, &c.sets) {
                    return Err(InputError::Key {
                        path: path.to_owned(),
                        key: "calibration.sets".into(),
                        message: format!("does not apply to {}: {err}", probe.display()),
                    });
                }
            }
        }
        Ok(e)
    }

    /// Validates a configuration (`path` names it in errors and anchors relative CSV paths).
    pub fn from_config(config: ExperimentConfig, path: &Path) -> Result<Self, InputError> {
        let invalid = |error| InputError::Invalid {
            path: path.to_owned(),
            error,
        };
        let c = &config;
        if !(c.duration_s.is_finite() && c.duration_s > 0.0 && c.duration_s <= 3600.0) {
            return Err(invalid(SimError::invalid(
                "duration_s",
                c.duration_s,
                "must be in (0, 3600] s",
            )));
        }
        c.plant.validate().map_err(invalid)?;
        c.friction.validate().map_err(invalid)?;
        c.encoder.validate().map_err(invalid)?;
        c.controller.validate().map_err(invalid)?;
        c.numerics.validate().map_err(invalid)?;
        c.reference.validate("reference").map_err(invalid)?;
        c.disturbance
            .force
            .validate("disturbance.force")
            .map_err(invalid)?;
        c.disturbance
            .flow
            .validate("disturbance.flow")
            .map_err(invalid)?;
        validate_metrics(&c.metrics).map_err(invalid)?;
        c.analysis.validate().map_err(invalid)?;
        c.search.validate().map_err(invalid)?;
        if let Some(cal) = &c.calibration {
            if !(cal.perturbation.is_finite() && (0.0..0.5).contains(&cal.perturbation)) {
                return Err(invalid(SimError::invalid(
                    "calibration.perturbation",
                    cal.perturbation,
                    "must be a fraction in [0, 0.5), e.g. 0.1 for ±10 %",
                )));
            }
        }
        for name in c.search.free.keys() {
            if name.contains('.') != c.calibration.is_some() {
                let allowed = if c.calibration.is_some() {
                    "a calibration ([calibration]) searches experiment keys such as \"friction.static\", not controller parameters"
                } else {
                    "experiment keys can be free only in a calibration experiment (add [calibration])"
                };
                return Err(invalid(SimError::invalid(
                    format!("search.free.\"{name}\""),
                    name,
                    allowed,
                )));
            }
        }
        c.objective
            .validate()
            .map_err(|(key, value, allowed)| invalid(SimError::invalid(key, value, allowed)))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let load = |sig: &SignalConfig, key: &str| -> Result<Signal, InputError> {
            let table = match &sig.csv {
                None => vec![],
                Some(f) => {
                    let p = dir.join(f);
                    let text = std::fs::read_to_string(&p).map_err(|e| {
                        invalid(SimError::invalid(
                            format!("{key}.csv"),
                            p.display(),
                            format!("cannot read: {e}"),
                        ))
                    })?;
                    parse_table(&text, &format!("{key}.csv ({})", p.display())).map_err(invalid)?
                }
            };
            Ok(Signal::new(sig, table))
        };
        let reference = load(&c.reference, "reference")?;
        let force = load(&c.disturbance.force, "disturbance.force")?;
        let flow = load(&c.disturbance.flow, "disturbance.flow")?;
        let name = config.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "experiment".into())
        });
        let table = match toml::Value::try_from(&config) {
            Ok(toml::Value::Table(t)) => t,
            _ => toml::Table::new(),
        };
        Ok(Self {
            config,
            path: path.to_owned(),
            name,
            table,
            reference,
            force,
            flow,
        })
    }

    /// The nominal episode setup (no randomness).
    pub fn nominal_setup(&self) -> EpisodeSetup {
        let c = &self.config;
        EpisodeSetup {
            plant: Plant::new(&c.plant, &c.friction, &c.numerics, c.controller.sample_time),
            encoder: c.encoder.clone(),
            reference: self.reference.clone(),
            force: self.force.clone(),
            flow: self.flow.clone(),
            duration_s: c.duration_s,
            noise_seed: c.seed,
        }
    }

    /// Time of the last change of the reference (metrics measure settling from it), s.
    pub fn step_time_s(&self) -> f64 {
        reference_step_time(&self.config.reference)
    }

    /// The relative perturbation of a robust calibration (0 = nominal only) and how the
    /// perturbed runs combine.
    pub fn calibration_perturbation(&self) -> (f64, PerturbationStat) {
        self.config
            .calibration
            .as_ref()
            .map_or((0.0, PerturbationStat::Worst), |c| {
                (c.perturbation, c.perturbation_stat)
            })
    }

    /// The fixed overrides of a calibration (`[calibration] sets`).
    pub fn calibration_fixed_sets(&self) -> Vec<String> {
        self.config
            .calibration
            .as_ref()
            .map_or_else(Vec::new, |c| c.sets.clone())
    }

    /// The folder of the paper's experiments for a calibration experiment.
    pub fn calibration_dir(&self) -> Option<PathBuf> {
        let c = self.config.calibration.as_ref()?;
        Some(
            self.path
                .parent()
                .unwrap_or(Path::new("."))
                .join(&c.experiments),
        )
    }

    /// Disturbance event times (steps, impulse starts, ramp starts of force and flow), sorted.
    pub fn event_times(&self) -> Vec<f64> {
        let mut t = self.force.event_times();
        t.extend(self.flow.event_times());
        t.sort_by(f64::total_cmp);
        t.dedup();
        t
    }
}

/// Splits a dotted key at dots outside double quotes (`scenarios.vary."plant.mass"`).
fn split_key(key: &str) -> Option<Vec<String>> {
    let mut parts = vec![String::new()];
    let mut quoted = false;
    for ch in key.chars() {
        match ch {
            '"' => {
                quoted = !quoted;
                parts.last_mut()?.push(ch);
            }
            '.' if !quoted => parts.push(String::new()),
            _ => parts.last_mut()?.push(ch),
        }
    }
    (!quoted).then_some(parts)
}

/// Deserialises a resolved TOML value into a configuration; errors name the key.
pub fn deserialize(value: toml::Value, path: &Path) -> Result<ExperimentConfig, InputError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let key = e.path().to_string();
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

/// Time of the last reference change of a reference signal configuration, s.
pub fn reference_step_time(r: &SignalConfig) -> f64 {
    let steps = r.steps.iter().filter(|s| s.size != 0.0).map(|s| s.time_s);
    let ramps = r.ramps.iter().map(|r| r.end_s.unwrap_or(r.start_s));
    steps.chain(ramps).fold(0.0, f64::max)
}

fn validate_metrics(m: &MetricsConfig) -> Result<(), SimError> {
    if !(m.band_m.is_finite() && m.band_m >= 0.0) {
        return Err(SimError::invalid(
            "metrics.band_m",
            m.band_m,
            "must be a finite number >= 0",
        ));
    }
    if !(m.tail_s.is_finite() && m.tail_s > 0.0) {
        return Err(SimError::invalid(
            "metrics.tail_s",
            m.tail_s,
            "must be a finite number > 0",
        ));
    }
    if let Some(w) = m.cycle_window_s {
        if !(w.is_finite() && w > 0.0) {
            return Err(SimError::invalid(
                "metrics.cycle_window_s",
                w,
                "must be a finite number > 0",
            ));
        }
    }
    if !(m.cycle_min_amplitude_m.is_finite() && m.cycle_min_amplitude_m > 0.0) {
        return Err(SimError::invalid(
            "metrics.cycle_min_amplitude_m",
            m.cycle_min_amplitude_m,
            "must be > 0",
        ));
    }
    if !(m.rebound_hold_s.is_finite() && m.rebound_hold_s >= 0.0) {
        return Err(SimError::invalid(
            "metrics.rebound_hold_s",
            m.rebound_hold_s,
            "must be a finite number >= 0",
        ));
    }
    Ok(())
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

/// Applies one `KEY=VALUE` override to a TOML table. The value is read as TOML (number, bool,
/// array, inline table) and otherwise taken as a string. Keys are dotted; `steps[0]` indexes
/// an array.
pub fn apply_set(table: &mut toml::Table, set: &str) -> Result<(), (String, String)> {
    let Some((key, raw)) = set.split_once('=') else {
        return Err((
            set.to_owned(),
            "--set takes KEY=VALUE, e.g. --set controller.kp=3585".into(),
        ));
    };
    let key = key.trim();
    let raw = raw.trim();
    let value = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.to_owned()),
    };
    apply_value(table, key, value)
}

/// Sets the value at a dotted key (`a.b[2].c`), creating tables on the way.
pub fn apply_value(
    table: &mut toml::Table,
    key: &str,
    value: toml::Value,
) -> Result<(), (String, String)> {
    let bad = |m: &str| (key.to_owned(), m.to_owned());
    let parts = split_key(key).ok_or_else(|| bad("unbalanced quotes in key"))?;
    if parts.iter().any(|p| p.is_empty()) {
        return Err(bad("empty key segment"));
    }
    let mut cur = table;
    for (i, part) in parts.iter().enumerate() {
        let part = part.as_str();
        let (name, index) = match part.split_once('[').filter(|_| !part.starts_with('"')) {
            Some((n, rest)) => {
                let ix = rest
                    .strip_suffix(']')
                    .and_then(|r| r.parse::<usize>().ok())
                    .ok_or_else(|| bad("bad array index"))?;
                (n, Some(ix))
            }
            None => (part.trim_matches('"'), None),
        };
        let last = i + 1 == parts.len();
        match index {
            None if last => {
                cur.insert(name.to_owned(), value);
                return Ok(());
            }
            None => {
                let entry = cur
                    .entry(name.to_owned())
                    .or_insert_with(|| toml::Value::Table(Default::default()));
                cur = entry
                    .as_table_mut()
                    .ok_or_else(|| bad(&format!("`{name}` is not a table")))?;
            }
            Some(ix) => {
                let arr = cur
                    .get_mut(name)
                    .and_then(|v| v.as_array_mut())
                    .ok_or_else(|| bad(&format!("`{name}` is not an array in the file")))?;
                let len = arr.len();
                let slot = arr
                    .get_mut(ix)
                    .ok_or_else(|| bad(&format!("index {ix} out of range (length {len})")))?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                cur = slot
                    .as_table_mut()
                    .ok_or_else(|| bad(&format!("`{name}[{ix}]` is not a table")))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str, sets: &[&str]) -> Result<Experiment, InputError> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Experiment::from_str(text, Path::new("x.toml"), &sets)
    }

    #[test]
    fn set_overrides_nested_keys_and_indices() {
        let e = load(
            "[reference]\nsteps = [{ time_s = 0.0, size = 0.01 }]\n",
            &[
                "controller.kp=3585",
                "friction.model=none",
                "reference.steps[0].size=2e-6",
            ],
        )
        .unwrap();
        assert_eq!(e.config.controller.kp, 3585.0);
        assert_eq!(e.config.friction.model, FrictionModel::None);
        assert_eq!(e.config.reference.steps[0].size, 2e-6);
    }

    #[test]
    fn quoted_key_segments_keep_their_dots() {
        let e = load(
            "[scenarios.vary]\n\"plant.mass\" = { dist = \"choice\", values = [20.0] }\n",
            &["scenarios.vary.\"plant.mass\"={ dist = \"choice\", values = [40.0] }"],
        )
        .unwrap();
        assert_eq!(e.config.scenarios.vary.len(), 1);
        assert!(format!("{:?}", e.config.scenarios.vary["plant.mass"]).contains("40"));
    }

    #[test]
    fn unknown_key_is_named_with_suggestion() {
        let e = load("[plant]\nmasss = 20\n", &[]).unwrap_err().to_string();
        assert!(
            e.contains("plant.masss") && e.contains("did you mean `mass`"),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_and_nonphysical_values_name_key() {
        let e = load("[plant]\nmass = \"heavy\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("plant.mass"), "{e}");
        let e = load("[plant]\nmass = -1\n", &[]).unwrap_err().to_string();
        assert!(e.contains("plant.mass") && e.contains("-1"), "{e}");
        let e = load("[plant]\nmass = nan\n", &[]).unwrap_err().to_string();
        assert!(e.contains("plant.mass") && e.contains("NaN"), "{e}");
    }

    #[test]
    fn syntax_error_has_line() {
        let e = load("[plant\nmass = 1\n", &[]).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }

    /// Arbitrary text as an experiment file and as `--set` values: always an error or an
    /// experiment, never a panic.
    #[test]
    fn fuzzed_files_and_sets_never_panic() {
        const PIECES: [&str; 34] = [
            "[plant]",
            "[friction]",
            "[controller]",
            "[scenarios]",
            "[scenarios.vary]",
            "[search.free]",
            "[reference]",
            "mass",
            "kp",
            "model",
            "count",
            "steps",
            "\"plant.mass\"",
            " = ",
            "=",
            "-1",
            "0",
            "1e309",
            "nan",
            "inf",
            "\"stick-slip\"",
            "\"x\"",
            "{",
            "}",
            "[",
            "]",
            ",",
            ".",
            "\n",
            "{ dist = \"uniform\", low = 2.0, high = 1.0 }",
            "[{ time_s = 0.0, size = 0.01 }]",
            "{ low = 0.0, high = 1.0, scale = \"log\" }",
            "\u{1F4A5}",
            "\"",
        ];
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..3000 {
            let n = (next() % 24) as usize;
            let text: String = (0..n)
                .map(|_| PIECES[(next() % PIECES.len() as u64) as usize])
                .collect();
            let _ = Experiment::from_str(&text, Path::new("fuzz.toml"), &[]);
            let key: String = (0..(next() % 4))
                .map(|_| PIECES[(next() % PIECES.len() as u64) as usize])
                .collect();
            let val: String = (0..(next() % 4))
                .map(|_| PIECES[(next() % PIECES.len() as u64) as usize])
                .collect();
            let sets = vec![
                format!("{key}={val}"),
                format!("controller.{key}"),
                format!("scenarios.vary.{val}={val}"),
            ];
            let _ = Experiment::from_str(
                "[reference]\nsteps = [{ time_s = 0.0, size = 0.01 }]\n",
                Path::new("fuzz.toml"),
                &sets,
            );
        }
    }
}
