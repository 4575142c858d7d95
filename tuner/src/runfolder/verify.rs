//! `verify/verify.json`: the sign-off of a run's controller before it is flashed.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// The folder `ehatune verify` writes into by default, inside the run folder.
pub const VERIFY_DIR: &str = "verify";
/// Its summary.
pub const VERIFY: &str = "verify.json";
/// One row per Monte Carlo scenario.
pub const PER_SCENARIO: &str = "per-scenario.csv";

/// A rate with its Wilson interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// Scenarios where it happened.
    pub count: usize,
    /// Scenarios.
    pub n: usize,
    /// count / n.
    pub rate: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end.
    pub high: f64,
}

/// An estimate with its interval. A settling time of scenarios that never settle is +∞
/// (`"inf"` in the JSON): a quantile that reaches them is beyond anything the episodes saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The estimate.
    #[serde(with = "unbounded")]
    pub value: f64,
    /// Lower end of the interval.
    #[serde(with = "unbounded")]
    pub low: f64,
    /// Upper end.
    #[serde(with = "unbounded")]
    pub high: f64,
}

impl Interval {
    /// `value [low … high]` with `digits` decimals and `unit`; an end beyond every settled
    /// episode reads "unsettled".
    pub fn text(&self, digits: usize, unit: &str) -> String {
        format!(
            "{} [{} … {}]",
            figure(self.value, digits, unit),
            figure(self.low, digits, unit),
            figure(self.high, digits, unit)
        )
    }
}

/// `x` with `digits` decimals and `unit`, or "unsettled" / "∞" where it is infinite.
pub fn figure(x: f64, digits: usize, unit: &str) -> String {
    match (x.is_finite(), unit.is_empty()) {
        (true, true) => format!("{x:.digits$}"),
        (true, false) => format!("{x:.digits$} {unit}"),
        (false, false) if unit == "s" => "unsettled".into(),
        (false, _) => if x > 0.0 { "∞" } else { "−∞" }.into(),
    }
}

/// Serde for a figure that may be infinite: a JSON number, or `"inf"` / `"-inf"` (JSON has
/// no infinity, and a `null` would not say which).
pub mod unbounded {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `x`: a number, or "inf" / "-inf".
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        match *x {
            x if x.is_finite() => s.serialize_f64(x),
            x if x > 0.0 => s.serialize_str("inf"),
            x if x < 0.0 => s.serialize_str("-inf"),
            _ => s.serialize_str("nan"),
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Figure {
        Number(f64),
        Word(String),
    }

    /// Reads a number, or "inf" / "-inf".
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        match Figure::deserialize(d)? {
            Figure::Number(x) => Ok(x),
            Figure::Word(w) => match w.as_str() {
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                "nan" => Ok(f64::NAN),
                other => Err(serde::de::Error::custom(format!(
                    "`{other}` is not a number (nor \"inf\" or \"-inf\")"
                ))),
            },
        }
    }
}

/// The Monte Carlo figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarlo {
    /// Scenario seed (neither the tuning's nor the holdout's).
    pub seed: u64,
    /// Scenarios.
    pub scenarios: usize,
    /// Fraction with a limit cycle.
    pub limit_cycle: Rate,
    /// Fraction that never settles into the band.
    pub unsettled: Rate,
    /// Fraction beyond the saturation or pressure limits of `[objective]`, or diverged.
    pub violation: Rate,
    /// Median settling time, s (unsettled = the episode length), bootstrap interval.
    pub settling_p50_s: Interval,
    /// p90 of the settling time, s.
    pub settling_p90_s: Interval,
    /// The experiment's objective on this set.
    pub objective: f64,
}

/// What a worst-case search maximises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WorstTarget {
    /// One scenario's objective (without the margin penalty).
    #[serde(rename = "objective")]
    Objective,
    /// Its settling time, s (unsettled: the episode's duration).
    #[serde(rename = "settling_time_s")]
    SettlingTime,
    /// Its limit-cycle amplitude, m.
    #[serde(rename = "limit_cycle_amplitude_m")]
    LimitCycleAmplitude,
}

impl WorstTarget {
    /// Every target, in the order verify searches them.
    pub const ALL: [WorstTarget; 3] = [
        WorstTarget::Objective,
        WorstTarget::SettlingTime,
        WorstTarget::LimitCycleAmplitude,
    ];

    /// Its name (in verify.json and the trace's file name).
    pub const fn name(self) -> &'static str {
        match self {
            WorstTarget::Objective => "objective",
            WorstTarget::SettlingTime => "settling_time_s",
            WorstTarget::LimitCycleAmplitude => "limit_cycle_amplitude_m",
        }
    }
}

impl std::fmt::Display for WorstTarget {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// The worst scenario found for one target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstCase {
    /// What was maximised.
    pub target: WorstTarget,
    /// Its value at the worst scenario found.
    pub value: f64,
    /// The worst value among the Monte Carlo scenarios (where the search started).
    pub monte_carlo_worst: f64,
    /// The scenario's values by key (inline TOML).
    pub values: BTreeMap<String, String>,
    /// Probes the searches from the `worst_case_starts` scenarios evaluated (a probe another
    /// search or an earlier step already met reuses its episode).
    pub episodes: usize,
    /// Its trace, in the verify folder.
    pub trace: String,
}

/// Sobol indices of one target over the varied keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    /// The target (one scenario's objective).
    pub target: String,
    /// Base samples N (N·(d+2) episodes).
    pub samples: usize,
    /// The keys, as in `[scenarios.vary]`.
    pub keys: Vec<String>,
    /// First-order index per key.
    pub first_order: Vec<f64>,
    /// Total index per key.
    pub total: Vec<f64>,
}

/// Pass, fail, or not decided at this sample size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// The whole interval meets the requirement.
    Pass,
    /// The whole interval misses it.
    Fail,
    /// The interval straddles it: more scenarios would decide.
    Undecided,
}

/// One requirement of `[verify]` checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Requirement {
    /// Its key in `[verify]`.
    pub key: String,
    /// `<=` (a rate or time at most) or `>=` (a margin at least).
    pub relation: String,
    /// The required value.
    pub limit: f64,
    /// The estimate.
    #[serde(with = "unbounded")]
    pub estimate: f64,
    /// Its interval (equal to the estimate for the margins, which are computed, not sampled).
    #[serde(with = "unbounded")]
    pub low: f64,
    /// Upper end.
    #[serde(with = "unbounded")]
    pub high: f64,
    /// The verdict.
    pub verdict: Verdict,
}

impl Requirement {
    /// One line of a console listing: key, relation, limit, estimate and interval, verdict.
    pub fn line(&self) -> String {
        let unit = if self.key.ends_with("_s") { "s" } else { "" };
        let i = Interval {
            value: self.estimate,
            low: self.low,
            high: self.high,
        };
        format!(
            "{:<18} {} {:<10} estimate {}  {}",
            self.key,
            self.relation,
            self.limit,
            i.text(4, unit),
            format!("{:?}", self.verdict).to_uppercase()
        )
    }
}

/// Margins of the controller over the uncertain plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerifyMargins {
    /// `continuous` or `sampled`.
    pub margin_model: String,
    /// Smallest gain margin, dB (None: infinite).
    pub min_gain_margin_db: Option<f64>,
    /// Where.
    pub min_gain_margin_at: BTreeMap<String, f64>,
    /// Smallest phase margin, degrees.
    pub min_phase_margin_deg: Option<f64>,
    /// Where.
    pub min_phase_margin_at: BTreeMap<String, f64>,
    /// Smallest symmetric disk gain margin, dB (`None`: infinite).
    #[serde(default)]
    pub min_disk_gain_margin_db: Option<f64>,
    /// Smallest symmetric disk phase margin, degrees.
    #[serde(default)]
    pub min_disk_phase_margin_deg: Option<f64>,
    /// Whether the closed loop is stable at every region and plant evaluated.
    #[serde(default)]
    pub stable: Option<bool>,
}

/// `verify.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VerifyReport {
    /// Experiment name.
    pub experiment: String,
    /// The run folder verified.
    pub run: String,
    /// Row of evaluations.csv of the controller verified.
    pub candidate: usize,
    /// Confidence level of the intervals.
    pub confidence: f64,
    /// The Monte Carlo.
    pub monte_carlo: MonteCarlo,
    /// Margins.
    pub margins: VerifyMargins,
    /// Worst cases found.
    pub worst_cases: Vec<WorstCase>,
    /// Sensitivity.
    pub sensitivity: Option<Sensitivity>,
    /// Requirements checked.
    pub requirements: Vec<Requirement>,
    /// Pass when every requirement passes; fail when one fails; else undecided.
    pub verdict: Verdict,
    /// How much longer than the experiment's `duration_s` every episode ran (the soak), s.
    #[serde(default)]
    pub soak_s: f64,
}

/// Writes `verify.json` into `dir`.
pub fn write(dir: &Path, r: &VerifyReport) -> anyhow::Result<()> {
    super::write_json(&dir.join(VERIFY), r)
}

/// Reads the `verify/verify.json` of a run folder, if it has one.
pub fn read(run_dir: &Path) -> anyhow::Result<Option<VerifyReport>> {
    let p = run_dir.join(VERIFY_DIR).join(VERIFY);
    if !p.exists() {
        return Ok(None);
    }
    super::read_json(&p).map(Some)
}
