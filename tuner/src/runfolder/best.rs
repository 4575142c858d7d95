//! `best.json`: the best candidate, its scores and the baselines'.

use std::collections::BTreeMap;

use ehatune_sim::prelude::ControllerConfig;
use serde::{Deserialize, Serialize};

/// Summary of one controller on the tuning and held-out sets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Summary {
    /// Objective on the tuning scenarios.
    pub objective: f64,
    /// Objective on the held-out scenarios.
    pub holdout_objective: f64,
    /// Whether the constraints hold.
    pub feasible: bool,
    /// The objective before any constraint penalty, on the tuning scenarios.
    #[serde(default)]
    pub raw_objective: f64,
    /// The objective before any constraint penalty, on the held-out scenarios.
    #[serde(default)]
    pub holdout_raw_objective: f64,
    /// Settling time median over the tuning scenarios, s (penalised: duration if unsettled);
    /// `None` (null) for a candidate that no scenario scored (a calibration, a fit).
    pub settling_time_s_median: Option<f64>,
    /// Settling time at `objective.percentile` (the manifest's `percentile`), s.
    #[serde(alias = "settling_time_s_p90")]
    pub settling_time_s_percentile: Option<f64>,
    /// Fraction of tuning scenarios with a limit cycle.
    pub limit_cycle_rate: Option<f64>,
    /// Fraction not settled.
    pub unsettled_rate: Option<f64>,
    /// Smallest gain margin over the controller's regions and the uncertain plant, under the
    /// experiment's margin model, dB (`None`: infinite).
    pub min_gain_margin_db: Option<f64>,
    /// Smallest phase margin over the regions and the uncertain plant, degrees.
    pub min_phase_margin_deg: Option<f64>,
    /// Where the smallest gain margin occurs: the uncertain plant parameters (empty: the
    /// nominal plant).
    #[serde(default)]
    pub min_gain_margin_at: BTreeMap<String, f64>,
    /// Where the smallest phase margin occurs.
    #[serde(default)]
    pub min_phase_margin_at: BTreeMap<String, f64>,
    /// Smallest symmetric disk gain margin over the regions and the plants evaluated, dB.
    #[serde(default)]
    pub min_disk_gain_margin_db: Option<f64>,
    /// Smallest symmetric disk phase margin, degrees.
    #[serde(default)]
    pub min_disk_phase_margin_deg: Option<f64>,
    /// Whether every region's closed loop is stable at every plant evaluated (`None`: not
    /// measured, e.g. a calibration).
    #[serde(default)]
    pub stable: Option<bool>,
    /// A 95 % bootstrap interval of the held-out objective (resampling the held-out
    /// scenarios).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub holdout_objective_ci95: Option<(f64, f64)>,
}

/// The held-out objective of the best minus a baseline's, on the same scenarios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    /// The difference of the objectives.
    pub difference: f64,
    /// Its 95 % paired-bootstrap interval (each resampling takes the same scenarios for
    /// both): wholly below 0 means the best is better with 95 % confidence.
    pub ci95: (f64, f64),
    /// The difference of the objectives before constraint penalties (what the scenarios
    /// say, whatever the margins).
    #[serde(default)]
    pub raw_difference: f64,
    /// Its 95 % paired-bootstrap interval.
    #[serde(default)]
    pub raw_ci95: (f64, f64),
}

/// `tune`'s final re-ranking (`[search.rerank]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rerank {
    /// Size of the fresh scenario set.
    pub scenarios: usize,
    /// The soak of its episodes, s.
    #[serde(default)]
    pub soak_s: f64,
    /// Its seed.
    pub seed: u64,
    /// The candidates re-scored, best row first.
    pub candidates: Vec<Reranked>,
    /// The groups of `top` re-scored: more than one when the best of the first hunted or
    /// failed to settle beyond what `[verify]` allows (`search.rerank.rounds`).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub rounds: usize,
    /// The winner scored again with 4 times as many fresh soaked scenarios more, when it met
    /// the requirements on these and `search.rerank.polish` is on: a few scenarios can place
    /// gains at the edge of the hunting on the safe side.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confirmation: Option<Confirmation>,
    /// The polish around the winner (`search.rerank.polish`), when no re-ranked row met the
    /// requirements (or the winner missed them in its confirmation: the polish then runs on
    /// the confirmation's scenarios).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polish: Option<Polish>,
}

/// The re-ranking's winner on its scenarios and fresh ones after them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confirmation {
    /// Scenarios in all (the re-ranking's first).
    pub scenarios: usize,
    /// The winner's fraction of them with a limit cycle.
    pub limit_cycle_rate: f64,
    /// Its fraction that did not settle, or left the band in the soak.
    pub unsettled_rate: f64,
    /// Whether its rates over them all are within half of what `[verify]` allows (the
    /// polish's aim), and the upper end of each rate's interval (at `[verify] confidence`)
    /// within what it allows.
    pub met: bool,
}

/// The compass search around the re-ranking's winner on its soaked scenarios, with the
/// `[verify]` requirements as constraints (`search.rerank.polish`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polish {
    /// The row it started from (the re-ranking's winner).
    pub start: usize,
    /// Candidates it scored.
    pub evaluations: usize,
    /// The limit-cycle and unsettled rates it aimed at (half of what `[verify]` allows).
    pub aim: (f64, f64),
    /// Whether it aimed, on the scenarios of a confirmation, at every rate's interval (at
    /// `[verify] confidence`) within what `[verify]` allows as well.
    #[serde(default)]
    pub bounded: bool,
    /// Its best candidate's free parameters by name, SI.
    pub parameters: BTreeMap<String, f64>,
    /// That candidate's objective on the re-ranking scenarios.
    pub rerank_objective: f64,
    /// Whether the constraints hold there.
    pub feasible: bool,
    /// Its fraction of those scenarios with a limit cycle.
    pub limit_cycle_rate: f64,
    /// Its fraction that did not settle, or left the band in the soak.
    pub unsettled_rate: f64,
    /// Whether it meets the requirements there (and so is the result).
    pub taken: bool,
    /// The scenarios the rates above are over, when a result that met the aim was confirmed
    /// on more of them (the re-ranking's and the fresh ones after them); absent: the
    /// re-ranking's alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub confirmed_on: Option<usize>,
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

/// One re-scored candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reranked {
    /// Row of `evaluations.csv`.
    pub index: usize,
    /// The objective its row holds.
    pub objective: f64,
    /// Its objective on the re-ranking scenarios.
    pub rerank_objective: f64,
    /// A 95 % bootstrap interval of that.
    pub rerank_ci95: (f64, f64),
    /// Whether the constraints hold there.
    pub feasible: bool,
    /// The fraction of the re-ranking scenarios with a limit cycle (soaked).
    #[serde(default)]
    pub limit_cycle_rate: f64,
    /// The fraction that did not settle, or left the band in the soak.
    #[serde(default)]
    pub unsettled_rate: f64,
}

/// `best.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Best {
    /// Experiment name.
    pub experiment: String,
    /// Row of `evaluations.csv`.
    pub index: usize,
    /// Stage that found it.
    pub stage: String,
    /// Free parameters by name, SI.
    pub parameters: BTreeMap<String, f64>,
    /// The full controller, as `[controller]` of an experiment file.
    pub controller: ControllerConfig,
    /// Objective on the tuning scenarios.
    pub objective: f64,
    /// Objective on the held-out scenarios.
    pub holdout_objective: f64,
    /// False when no candidate met the constraints (this is then the least bad one).
    pub feasible: bool,
    /// Details on the tuning and held-out sets.
    pub summary: Summary,
    /// The paper's controllers on the same scenarios: `p585` and `nl_p`.
    pub baselines: BTreeMap<String, Summary>,
    /// For a calibration: the best parameters as `--set` overrides of the paper experiments.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibration_sets: Vec<String>,
    /// The best's held-out objective minus each baseline's, with intervals.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub holdout_differences: BTreeMap<String, Difference>,
    /// The final re-ranking that chose the best, if the experiment asks for one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rerank: Option<Rerank>,
    /// The soak of the episodes behind `summary`, `baselines` and `holdout_*`, s: they ran
    /// this much longer than the search's (`metrics.soak_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soak_s: Option<f64>,
    /// What in the set-up or the search is suspect (a value outside its range, a flat
    /// objective, a result no better than the rig's own controller).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<crate::experiment::checks::Warning>,
}

impl Best {
    /// Why no firmware should be written from this result, if a warning says so.
    pub fn refuses_firmware(&self) -> Option<&crate::experiment::checks::Warning> {
        self.warnings.iter().find(|w| w.kind.refuses_firmware())
    }
}

impl Best {
    /// The summary of `name`: `tuned` (the best) or a baseline (`p585`, `nl_p`).
    pub fn summary_of(&self, name: &str) -> Option<&Summary> {
        if name == "tuned" {
            Some(&self.summary)
        } else {
            self.baselines.get(name)
        }
    }
}
