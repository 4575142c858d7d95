//! The `[analysis]` section: which loop the margin constraints are checked on, and their
//! limits. [`MarginModel::select`] is the one place a margin model picks its margins.

use ehatune_sim::error::finite;
use ehatune_sim::linear::{LinearModel, Margins};
use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

/// Which loop the margin constraints are checked on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum MarginModel {
    /// The continuous loop L(jω) (as the paper's MATLAB analysis).
    Continuous,
    /// The sampled-data loop with ZOH at T_s.
    Sampled,
}

/// The experiment's `[analysis]` table: margin constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisConfig {
    /// Loop the constraints apply to. Default `continuous`.
    pub margin_model: MarginModel,
    /// Minimum gain margin at every region, dB. Default 10 (the paper's "acceptable").
    pub min_gain_margin_db: f64,
    /// Minimum phase margin at every region, degrees. Default 60.
    pub min_phase_margin_deg: f64,
    /// Minimum symmetric (skew 0) disk gain margin at every region, worst over the uncertain
    /// plant, dB: the gain change the loop survives while its phase changes too. Unset: not
    /// required. A disk margin never exceeds the classical one (6 dB of disk gain margin
    /// allows ±37° of disk phase at once).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_disk_gain_margin_db: Option<f64>,
    /// Minimum symmetric disk phase margin at every region, degrees. Unset: not required.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_disk_phase_margin_deg: Option<f64>,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            margin_model: MarginModel::Continuous,
            min_gain_margin_db: 10.0,
            min_phase_margin_deg: 60.0,
            min_disk_gain_margin_db: None,
            min_disk_phase_margin_deg: None,
        }
    }
}

impl AnalysisConfig {
    /// Checks the values; errors name `analysis.<field>`.
    pub fn validate(&self) -> Result<(), SimError> {
        finite("analysis.min_gain_margin_db", self.min_gain_margin_db)?;
        if let Some(v) = self.min_disk_gain_margin_db {
            finite("analysis.min_disk_gain_margin_db", v)?;
        }
        if let Some(v) = self.min_disk_phase_margin_deg {
            finite("analysis.min_disk_phase_margin_deg", v)?;
        }
        finite("analysis.min_phase_margin_deg", self.min_phase_margin_deg)
    }
}

impl MarginModel {
    /// Its name in files: `continuous` or `sampled`.
    pub fn key(self) -> &'static str {
        match self {
            MarginModel::Continuous => "continuous",
            MarginModel::Sampled => "sampled",
        }
    }

    /// Its name in prose: "continuous" or "sampled-data (ZOH)".
    pub fn label(self) -> &'static str {
        match self {
            MarginModel::Continuous => "continuous",
            MarginModel::Sampled => "sampled-data (ZOH)",
        }
    }

    /// The margins this model constrains: the continuous or the sampled-data (ZOH) ones.
    pub fn select<'a>(self, continuous: &'a Margins, sampled: &'a Margins) -> &'a Margins {
        match self {
            MarginModel::Continuous => continuous,
            MarginModel::Sampled => sampled,
        }
    }

    /// [`MarginModel::margins`] with the stability verdict of this model's closed loop (its
    /// poles).
    pub fn judged(self, lin: &LinearModel, kp: f64, ki: f64) -> Margins {
        let stable = match self {
            MarginModel::Continuous => lin.stable_continuous(kp, ki),
            MarginModel::Sampled => lin.stable_sampled(kp, ki),
        };
        self.margins(lin, kp, ki).judged(stable)
    }

    /// The classical margins alone (GM, PM; disk fields NaN) of this model's loop: what a
    /// search along the box's edges reads.
    pub fn classical(self, lin: &LinearModel, kp: f64, ki: f64) -> Margins {
        match self {
            MarginModel::Continuous => lin.classical_margins_continuous(kp, ki),
            MarginModel::Sampled => lin.classical_margins_sampled(kp, ki),
        }
    }

    /// The margins this model constrains at gains (`kp` V/m, `ki` V/(m·s)), computing only
    /// those.
    pub fn margins(self, lin: &LinearModel, kp: f64, ki: f64) -> Margins {
        match self {
            MarginModel::Continuous => lin.margins_continuous(kp, ki),
            MarginModel::Sampled => lin.margins_sampled(kp, ki),
        }
    }
}
