//! The experiment file as written: [`ExperimentConfig`] and its own sections (the physics
//! sections are the `sim` crate's parameter structs).

use std::collections::BTreeMap;

use ehatune_objectives::{MetricsConfig, ObjectiveConfig};
use ehatune_sim::error::{non_negative, positive};
use ehatune_sim::prelude::*;
use serde::{Deserialize, Serialize};

use super::analysis::AnalysisConfig;
use super::fit::FitConfig;
use super::scenarios::ScenarioConfig;
use super::search::SearchConfig;

fn dot() -> String {
    ".".into()
}

/// The `[calibration]` table: the search's free parameters are experiment keys (e.g.
/// `"friction.static"`) and each candidate is scored by running the paper's experiments with
/// them (`reference::calibration_objective`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum PerturbationStat {
    /// The worst objective over the nominal and perturbed sets.
    #[default]
    Worst,
    /// The mean objective over them.
    Mean,
}

/// Force and flow disturbances.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Name used for the results folder and in the exported firmware: one folder name (up to
    /// 64 letters, digits, `.`, `_`, `-`); default the file's stem.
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
    /// The sign-off of `ehatune verify`: its sizes and requirements.
    #[serde(default)]
    pub verify: super::verify::VerifyConfig,
    /// `[export]`: the rig's DAC (firmware scaling).
    #[serde(
        default,
        skip_serializing_if = "super::export::ExportConfig::is_default"
    )]
    pub export: super::export::ExportConfig,
    /// Present for a friction calibration against the paper.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationConfig>,
    /// Present for a fit of plant and friction keys to measured traces (`ehatune fit`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<FitConfig>,
    /// The intervals of a fit, by dotted key (written into fitted.toml by `ehatune fit`; what
    /// `widen` ranges of `[scenarios.vary]` are built from).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub fitted: BTreeMap<String, FittedInterval>,
    /// The model-mismatch alarms of the fit that wrote the included fitted values (written into
    /// fitted.toml by `ehatune fit`): a tune on them says so and writes no firmware unless
    /// `--force`, since its plant is not the rig's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fitted_mismatch: Vec<String>,
}

/// The interval a fit gives one key.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FittedInterval {
    /// Lower end, SI.
    pub low: f64,
    /// Upper end, SI.
    pub high: f64,
}

pub(super) fn validate_metrics(m: &MetricsConfig) -> Result<(), SimError> {
    non_negative("metrics.band_m", m.band_m)?;
    positive("metrics.tail_s", m.tail_s)?;
    if let Some(w) = m.cycle_window_s {
        positive("metrics.cycle_window_s", w)?;
    }
    positive("metrics.cycle_min_amplitude_m", m.cycle_min_amplitude_m)?;
    if let Some(s) = m.soak_s {
        non_negative("metrics.soak_s", s)?;
        if s > 600.0 {
            return Err(SimError::invalid("metrics.soak_s", s, "at most 600 s"));
        }
    }
    non_negative("metrics.rebound_hold_s", m.rebound_hold_s)
}
