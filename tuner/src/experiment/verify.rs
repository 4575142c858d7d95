//! The `[verify]` section: the size of `ehatune verify`'s sign-off and the requirements it
//! checks.

use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

/// The most bootstrap resamples `[verify] bootstrap` takes.
pub const MAX_BOOTSTRAP: usize = 100_000;
/// The most worst-case searches `[verify] worst_case_starts` takes.
pub const MAX_WORST_CASE_STARTS: usize = 100;

/// The experiment's `[verify]` table. Every requirement is optional; the margins default to the
/// `[analysis]` constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct VerifyConfig {
    /// Monte Carlo scenarios (fresh: a seed other than tuning's and the holdout's; at most
    /// 1000000); the check a tune ends with takes the first 1024 of them, and all where
    /// those leave the verdict undecided. Default 4096.
    pub scenarios: usize,
    /// Confidence level of every interval. Default 0.95.
    pub confidence: f64,
    /// Bootstrap resamples for the settling-time quantiles (at most 100000). Default 1000.
    pub bootstrap: usize,
    /// Base samples of the Sobol sensitivity analysis (it simulates N·(d+2) episodes for d
    /// varied keys). Default 256.
    pub sensitivity_samples: usize,
    /// Worst Monte Carlo scenarios each worst-case search starts from. Default 3.
    pub worst_case_starts: usize,
    /// Required p90 of the settling time, s (a scenario that never settles counts as +∞, so
    /// a quantile that reaches the unsettled scenarios fails however long the limit).
    pub settling_p90_s: Option<f64>,
    /// Required median settling time, s.
    pub settling_p50_s: Option<f64>,
    /// Largest acceptable fraction of scenarios with a limit cycle.
    pub limit_cycle_rate: Option<f64>,
    /// Largest acceptable fraction of scenarios that do not settle.
    pub unsettled_rate: Option<f64>,
    /// Largest acceptable fraction of scenarios beyond the `[objective]` saturation or
    /// pressure limits, or diverged.
    pub violation_rate: Option<f64>,
    /// Required gain margin over the schedule and the uncertain plant, dB. Default: the
    /// `[analysis]` constraint.
    pub gain_margin_db: Option<f64>,
    /// Required phase margin, degrees. Default: the `[analysis]` constraint.
    pub phase_margin_deg: Option<f64>,
}

impl Default for VerifyConfig {
    fn default() -> Self {
        Self {
            scenarios: 4096,
            confidence: 0.95,
            bootstrap: 1000,
            sensitivity_samples: 256,
            worst_case_starts: 3,
            settling_p90_s: None,
            settling_p50_s: None,
            limit_cycle_rate: None,
            unsettled_rate: None,
            violation_rate: None,
            gain_margin_db: None,
            phase_margin_deg: None,
        }
    }
}

impl VerifyConfig {
    /// Checks the values; errors name `verify.<field>`.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.scenarios < 16 {
            return Err(SimError::invalid(
                "verify.scenarios",
                self.scenarios,
                "must be at least 16",
            ));
        }
        if !(self.confidence > 0.5 && self.confidence < 1.0) {
            return Err(SimError::invalid(
                "verify.confidence",
                self.confidence,
                "must be in (0.5, 1), e.g. 0.95",
            ));
        }
        if self.scenarios > super::limits::MAX_SCENARIOS {
            return Err(SimError::invalid(
                "verify.scenarios",
                self.scenarios,
                format!("at most {}", super::limits::MAX_SCENARIOS),
            ));
        }
        if self.bootstrap > MAX_BOOTSTRAP {
            return Err(SimError::invalid(
                "verify.bootstrap",
                self.bootstrap,
                format!("at most {MAX_BOOTSTRAP} (a 95 % interval needs about 1000)"),
            ));
        }
        if self.worst_case_starts > MAX_WORST_CASE_STARTS {
            return Err(SimError::invalid(
                "verify.worst_case_starts",
                self.worst_case_starts,
                format!("at most {MAX_WORST_CASE_STARTS}"),
            ));
        }
        if self.bootstrap < 100 {
            return Err(SimError::invalid(
                "verify.bootstrap",
                self.bootstrap,
                "must be at least 100",
            ));
        }
        if self.sensitivity_samples > super::search::MAX_SOBOL_POINTS {
            return Err(SimError::invalid(
                "verify.sensitivity_samples",
                self.sensitivity_samples,
                format!(
                    "at most {} (the Sobol generator's limit)",
                    super::search::MAX_SOBOL_POINTS
                ),
            ));
        }
        if self.sensitivity_samples < 16 {
            return Err(SimError::invalid(
                "verify.sensitivity_samples",
                self.sensitivity_samples,
                "must be at least 16",
            ));
        }
        let rates = [
            ("verify.limit_cycle_rate", self.limit_cycle_rate),
            ("verify.unsettled_rate", self.unsettled_rate),
            ("verify.violation_rate", self.violation_rate),
        ];
        for (k, v) in rates {
            if let Some(x) = v.filter(|x| !(0.0..=1.0).contains(x)) {
                return Err(SimError::invalid(k, x, "must be a fraction in [0, 1]"));
            }
        }
        let times = [
            ("verify.settling_p90_s", self.settling_p90_s),
            ("verify.settling_p50_s", self.settling_p50_s),
        ];
        for (k, v) in times {
            if let Some(x) = v.filter(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(SimError::invalid(k, x, "must be a time >= 0 s"));
            }
        }
        for (k, v) in [
            ("verify.gain_margin_db", self.gain_margin_db),
            ("verify.phase_margin_deg", self.phase_margin_deg),
        ] {
            if let Some(x) = v.filter(|x| !x.is_finite()) {
                return Err(SimError::invalid(k, x, "must be finite"));
            }
        }
        Ok(())
    }
}
