//! `[search] pareto`: the quantities of the front `tune` searches after its search, and
//! their checks.

use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

use super::search::SearchConfig;

/// A quantity of the front (`[search] pareto`): each is minimised (the objective, effort,
/// peak ΔP) or maximised (the margins).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrontQuantity {
    /// The objective without penalties (the weighted terms).
    Objective,
    /// Worst gain margin, dB.
    GainMarginDb,
    /// Worst phase margin, degrees.
    PhaseMarginDeg,
    /// Worst symmetric disk gain margin, dB.
    DiskGainMarginDb,
    /// Worst symmetric disk phase margin, degrees.
    DiskPhaseMarginDeg,
    /// Mean control effort ∫u² dt, V²·s.
    Effort,
    /// Worst peak |ΔP| over the scenarios, Pa.
    PeakDp,
}

impl FrontQuantity {
    /// Its name in files.
    pub const fn name(self) -> &'static str {
        match self {
            FrontQuantity::Objective => "objective",
            FrontQuantity::GainMarginDb => "gain_margin_db",
            FrontQuantity::PhaseMarginDeg => "phase_margin_deg",
            FrontQuantity::DiskGainMarginDb => "disk_gain_margin_db",
            FrontQuantity::DiskPhaseMarginDeg => "disk_phase_margin_deg",
            FrontQuantity::Effort => "effort",
            FrontQuantity::PeakDp => "peak_dp",
        }
    }

    /// Whether more is better.
    pub const fn maximised(self) -> bool {
        matches!(
            self,
            FrontQuantity::GainMarginDb
                | FrontQuantity::PhaseMarginDeg
                | FrontQuantity::DiskGainMarginDb
                | FrontQuantity::DiskPhaseMarginDeg
        )
    }

    /// Its unit, for prose and axes.
    pub const fn unit(self) -> &'static str {
        match self {
            FrontQuantity::Objective => "",
            FrontQuantity::GainMarginDb | FrontQuantity::DiskGainMarginDb => "dB",
            FrontQuantity::PhaseMarginDeg | FrontQuantity::DiskPhaseMarginDeg => "°",
            FrontQuantity::Effort => "V²·s",
            FrontQuantity::PeakDp => "Pa",
        }
    }

    /// How an axis names it: "worst gain margin (dB)", "mean control effort (V²·s)".
    pub fn axis(self) -> String {
        match self {
            FrontQuantity::Objective => "objective".into(),
            FrontQuantity::Effort => "mean control effort (V²·s)".into(),
            FrontQuantity::PeakDp => "worst peak ΔP (Pa)".into(),
            q => format!(
                "worst {} ({})",
                q.name()
                    .trim_end_matches("_db")
                    .trim_end_matches("_deg")
                    .replace('_', " "),
                q.unit()
            ),
        }
    }

    /// How a constraint on it reads: "≥" for a margin, "≤" for a limit.
    pub const fn relation(self) -> &'static str {
        if self.maximised() {
            "≥"
        } else {
            "≤"
        }
    }

    /// The default levels of a sweep over this margin.
    pub fn default_levels(self) -> Vec<f64> {
        match self {
            FrontQuantity::PhaseMarginDeg | FrontQuantity::DiskPhaseMarginDeg => {
                vec![30.0, 40.0, 50.0, 60.0, 70.0]
            }
            _ => vec![4.0, 6.0, 8.0, 10.0, 12.0, 14.0],
        }
    }
}

/// `[search] pareto`: the objective first, then the margin the sweep constrains.
pub fn validate(s: &SearchConfig) -> Result<(), SimError> {
    let Some(q) = &s.pareto else {
        return Ok(());
    };
    let names = |q: &[FrontQuantity]| -> String {
        q.iter().map(|q| q.name()).collect::<Vec<_>>().join(", ")
    };
    if q.first() != Some(&FrontQuantity::Objective)
        || q.len() < 2
        || q[1] == FrontQuantity::Objective
    {
        return Err(SimError::invalid(
            "search.pareto",
            format!("[{}]", names(q)),
            "the front is searched as the objective against a second quantity: [\"objective\", QUANTITY, ...] with QUANTITY one of gain_margin_db, phase_margin_deg, disk_gain_margin_db, disk_phase_margin_deg (held at least each level), effort, peak_dp (held at most each level)",
        ));
    }
    let limit = !q[1].maximised();
    match &s.pareto_levels {
        Some(levels)
            if levels.is_empty()
                || levels
                    .iter()
                    .any(|l| !l.is_finite() || (limit && *l <= 0.0)) =>
        {
            return Err(SimError::invalid(
                "search.pareto_levels",
                format!("{levels:?}"),
                if limit {
                    "a non-empty list of positive levels of the front's limit"
                } else {
                    "a non-empty list of finite levels of the front's margin"
                },
            ));
        }
        None if limit => {
            return Err(SimError::invalid(
                "search.pareto_levels",
                "(unset)",
                format!(
                    "a front over {} needs its levels (in {}): it has no default",
                    q[1].name(),
                    q[1].unit()
                ),
            ));
        }
        _ => {}
    }
    if s.pareto_iterations == Some(0) {
        return Err(SimError::invalid(
            "search.pareto_iterations",
            0,
            "at least 1 (Nelder-Mead iterations per level)",
        ));
    }
    Ok(())
}
