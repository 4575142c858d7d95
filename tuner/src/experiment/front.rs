//! `[search] pareto`: the quantities of the front `tune` searches after its search, and
//! their checks.

use ehatune_objectives::aggregate::Quantity;
use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

use super::search::SearchConfig;

/// A quantity of the front (`[search] pareto`): each is minimised (the objective, effort,
/// peak ΔP, a term) or maximised (the margins).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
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
    /// A metric or rate of the objective's terms (by its name: `settling_time_s`,
    /// `limit_cycle_rate`, ...), at its term's statistic (the mean where no term names it).
    Term(Quantity),
}

impl FrontQuantity {
    /// The quantities with names of their own, in order.
    pub const NAMED: [FrontQuantity; 7] = [
        FrontQuantity::Objective,
        FrontQuantity::GainMarginDb,
        FrontQuantity::PhaseMarginDeg,
        FrontQuantity::DiskGainMarginDb,
        FrontQuantity::DiskPhaseMarginDeg,
        FrontQuantity::Effort,
        FrontQuantity::PeakDp,
    ];

    /// Every name a file may give, the named quantities then the terms' metrics and rates.
    pub fn names() -> Vec<&'static str> {
        (Self::NAMED.iter().map(|q| q.name()))
            .chain(Quantity::all().map(Quantity::name))
            .collect()
    }
}

impl TryFrom<String> for FrontQuantity {
    type Error = String;
    fn try_from(name: String) -> Result<Self, String> {
        (Self::NAMED.into_iter())
            .find(|q| q.name() == name)
            .or_else(|| {
                Quantity::try_from(name.clone())
                    .ok()
                    .map(FrontQuantity::Term)
            })
            .ok_or_else(|| {
                format!(
                    "unknown front quantity `{name}`: one of {}",
                    Self::names().join(", ")
                )
            })
    }
}

impl From<FrontQuantity> for String {
    fn from(q: FrontQuantity) -> String {
        q.name().to_owned()
    }
}

impl schemars::JsonSchema for FrontQuantity {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "FrontQuantity".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "type": "string",
            "enum": Self::names(),
            "description": "A quantity of the front: the objective, a worst margin (gain_margin_db, phase_margin_deg, disk_gain_margin_db, disk_phase_margin_deg), the mean control effort (effort), the worst peak ΔP (peak_dp), or a metric or rate of the objective's terms."
        })
    }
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
            FrontQuantity::Term(q) => q.name(),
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
            FrontQuantity::Term(_) => "",
        }
    }

    /// How an axis names it: "worst gain margin (dB)", "mean control effort (V²·s)".
    pub fn axis(self) -> String {
        match self {
            FrontQuantity::Objective => "objective".into(),
            FrontQuantity::Effort => "mean control effort (V²·s)".into(),
            FrontQuantity::PeakDp => "worst peak ΔP (Pa)".into(),
            FrontQuantity::Term(q) => q.name().into(),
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
        || matches!(q[1], FrontQuantity::Objective | FrontQuantity::Term(_))
    {
        return Err(SimError::invalid(
            "search.pareto",
            format!("[{}]", names(q)),
            "the front is searched as the objective against a second quantity: [\"objective\", QUANTITY, ...] with QUANTITY one of gain_margin_db, phase_margin_deg, disk_gain_margin_db, disk_phase_margin_deg (held at least each level), effort, peak_dp (held at most each level); later entries may also be the metrics and rates of the objective's terms (settling_time_s, limit_cycle_rate, ...), which count in the non-dominated set",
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
