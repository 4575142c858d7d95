//! Aggregation of episode metrics over a scenario set, the weighted objective and constraints.
//!
//! Undefined metrics become finite, flagged penalties before aggregation, so no NaN or
//! infinity reaches an optimizer: a settling or recovery time that never happened counts as
//! the episode's duration, a diverged episode counts as unsettled with the travel limit as its
//! error. The fractions `unsettled_rate`, `limit_cycle_rate` and `diverged_rate` say how often
//! that happened.

use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize};

use crate::metric::Metric;
use crate::metrics::EpisodeMetrics;

/// Statistics of one metric over the scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Arithmetic mean.
    pub mean: f64,
    /// Median (the mean of the two middle values for an even count).
    pub median: f64,
    /// The `percentile`-th percentile (nearest rank).
    pub p: f64,
    /// Largest value.
    pub worst: f64,
    /// Mean of the worst `1 − α` fraction (at least one value).
    pub cvar: f64,
}

/// Which statistic an objective term uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Stat {
    /// Mean.
    Mean,
    /// Median.
    Median,
    /// Percentile (the objective's `percentile`).
    P,
    /// Worst case.
    Worst,
    /// CVaR at the objective's `cvar_alpha`.
    Cvar,
}

impl Stat {
    /// Its name in files (`mean`, `median`, `p`, `worst`, `cvar`).
    pub const fn name(self) -> &'static str {
        match self {
            Stat::Mean => "mean",
            Stat::Median => "median",
            Stat::P => "p",
            Stat::Worst => "worst",
            Stat::Cvar => "cvar",
        }
    }
}

impl Stats {
    /// Statistics of `values` (finite), with percentile `pct` in (0, 100] and CVaR level `alpha`
    /// in [0, 1).
    pub fn of(values: &[f64], pct: f64, alpha: f64) -> Self {
        if values.is_empty() {
            return Self {
                mean: 0.0,
                median: 0.0,
                p: 0.0,
                worst: 0.0,
                cvar: 0.0,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        let rank = ((pct / 100.0) * n as f64).ceil().clamp(1.0, n as f64) as usize;
        let tail = ((1.0 - alpha) * n as f64).ceil().clamp(1.0, n as f64) as usize;
        let cvar = v[n - tail..].iter().sum::<f64>() / tail as f64;
        Self {
            mean,
            median,
            p: v[rank - 1],
            worst: v[n - 1],
            cvar,
        }
    }

    /// The chosen statistic.
    pub fn get(&self, s: Stat) -> f64 {
        match s {
            Stat::Mean => self.mean,
            Stat::Median => self.median,
            Stat::P => self.p,
            Stat::Worst => self.worst,
            Stat::Cvar => self.cvar,
        }
    }
}

/// A fraction of the scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rate {
    /// `unsettled_rate`: not settled (or diverged).
    Unsettled,
    /// `limit_cycle_rate`: with a limit cycle (or diverged).
    LimitCycle,
    /// `diverged_rate`: diverged.
    Diverged,
}

impl Rate {
    /// Every rate.
    pub const ALL: [Rate; 3] = [Rate::Unsettled, Rate::LimitCycle, Rate::Diverged];

    /// Its name in terms, columns and outputs.
    pub const fn name(self) -> &'static str {
        match self {
            Rate::Unsettled => "unsettled_rate",
            Rate::LimitCycle => "limit_cycle_rate",
            Rate::Diverged => "diverged_rate",
        }
    }
}

/// What an objective term weighs: a metric's statistic over the scenarios, or a rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Quantity {
    /// A statistic (the term's `stat`) of a metric.
    Metric(Metric),
    /// A fraction of the scenarios (the term's `stat` does not apply).
    Rate(Rate),
}

impl Quantity {
    /// Every quantity: the metrics, then the rates.
    pub fn all() -> impl Iterator<Item = Quantity> {
        (Metric::ALL.into_iter().map(Quantity::Metric)).chain(Rate::ALL.map(Quantity::Rate))
    }

    /// Its name.
    pub const fn name(self) -> &'static str {
        match self {
            Quantity::Metric(m) => m.name(),
            Quantity::Rate(r) => r.name(),
        }
    }
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl TryFrom<String> for Quantity {
    type Error = String;
    fn try_from(name: String) -> Result<Self, String> {
        Quantity::all().find(|q| q.name() == name).ok_or_else(|| {
            let all: Vec<&str> = Quantity::all().map(Quantity::name).collect();
            format!("unknown metric `{name}`: one of {}", all.join(", "))
        })
    }
}

impl From<Quantity> for String {
    fn from(q: Quantity) -> String {
        q.name().to_owned()
    }
}

impl schemars::JsonSchema for Quantity {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Quantity".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let names: Vec<&str> = Quantity::all().map(Quantity::name).collect();
        schemars::json_schema!({
            "type": "string",
            "enum": names,
            "description": "A metric (its statistic over the scenarios) or a rate (a fraction of the scenarios)."
        })
    }
}

/// The statistics of every metric, indexed by [`Metric`] (no names built, no map to search).
/// It serialises as an object keyed by the metrics' names in alphabetical order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricStats([Stats; 13]);

impl MetricStats {
    /// Statistics of `metric`.
    pub fn get(&self, metric: Metric) -> &Stats {
        &self.0[metric.index()]
    }

    /// Every metric and its statistics, in alphabetical order of the names.
    pub fn by_name(&self) -> impl Iterator<Item = (Metric, &Stats)> {
        Metric::BY_NAME.into_iter().map(|m| (m, self.get(m)))
    }
}

impl Serialize for MetricStats {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (m, st) in self.by_name() {
            map.serialize_entry(m.name(), st)?;
        }
        map.end()
    }
}

/// Metrics over a scenario set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregate {
    /// Number of scenarios.
    pub scenarios: usize,
    /// Per metric, its statistics.
    pub metrics: MetricStats,
    /// Fraction of scenarios not settled (or diverged).
    pub unsettled_rate: f64,
    /// Fraction with a limit cycle (or diverged).
    pub limit_cycle_rate: f64,
    /// Fraction that diverged.
    pub diverged_rate: f64,
}

impl Aggregate {
    /// Aggregates episodes (in scenario order) of `duration_s`, with penalties as documented.
    pub fn new(
        episodes: &[EpisodeMetrics],
        duration_s: f64,
        travel_m: f64,
        pct: f64,
        alpha: f64,
    ) -> Self {
        let n = episodes.len().max(1) as f64;
        let mut values = Vec::with_capacity(episodes.len());
        let metrics = MetricStats(Metric::ALL.map(|metric| {
            values.clear();
            values.extend(
                episodes
                    .iter()
                    .map(|m| metric.value(m, duration_s, travel_m)),
            );
            Stats::of(&values, pct, alpha)
        }));
        let count = |f: &dyn Fn(&EpisodeMetrics) -> bool| {
            episodes.iter().filter(|m| f(m)).count() as f64 / n
        };
        Self {
            scenarios: episodes.len(),
            metrics,
            unsettled_rate: count(&|m| m.diverged || m.settling_time_s.is_none()),
            limit_cycle_rate: count(&|m| m.diverged || m.limit_cycle),
            diverged_rate: count(&|m| m.diverged),
        }
    }

    /// [`Aggregate::new`] of the episodes `idx` picks (a bootstrap resampling), with the
    /// statistics of the metrics in `needed` alone: every other metric's are zero. The same
    /// numbers as `new` on the picked episodes for what a score reads (see
    /// [`ObjectiveConfig::metrics_read`]), without copying an episode or sorting the rest.
    pub fn of_picked(
        episodes: &[EpisodeMetrics],
        idx: &[usize],
        needed: &[Metric],
        duration_s: f64,
        travel_m: f64,
        pct: f64,
        alpha: f64,
    ) -> Self {
        let n = idx.len().max(1) as f64;
        let zero = Stats::of(&[], pct, alpha);
        let mut metrics = MetricStats([zero; 13]);
        let mut values = Vec::with_capacity(idx.len());
        for &metric in needed {
            values.clear();
            values.extend(
                idx.iter()
                    .map(|&j| metric.value(&episodes[j], duration_s, travel_m)),
            );
            metrics.0[metric.index()] = Stats::of(&values, pct, alpha);
        }
        let count = |f: &dyn Fn(&EpisodeMetrics) -> bool| {
            idx.iter().filter(|&&j| f(&episodes[j])).count() as f64 / n
        };
        Self {
            scenarios: idx.len(),
            metrics,
            unsettled_rate: count(&|m| m.diverged || m.settling_time_s.is_none()),
            limit_cycle_rate: count(&|m| m.diverged || m.limit_cycle),
            diverged_rate: count(&|m| m.diverged),
        }
    }

    /// Statistics of a metric.
    pub fn stats_of(&self, metric: Metric) -> &Stats {
        self.metrics.get(metric)
    }

    /// One statistic of a metric.
    pub fn stat(&self, metric: Metric, stat: Stat) -> f64 {
        self.stats_of(metric).get(stat)
    }

    /// A rate.
    pub fn rate(&self, rate: Rate) -> f64 {
        match rate {
            Rate::Unsettled => self.unsettled_rate,
            Rate::LimitCycle => self.limit_cycle_rate,
            Rate::Diverged => self.diverged_rate,
        }
    }

    /// A quantity: a metric's statistic, or a rate (`stat` ignored).
    pub fn value(&self, q: Quantity, stat: Stat) -> f64 {
        match q {
            Quantity::Metric(m) => self.stat(m, stat),
            Quantity::Rate(r) => self.rate(r),
        }
    }
}

/// One weighted term of the objective.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Term {
    /// A metric (one of [`Metric::ALL`]'s names) or a rate (of [`Rate::ALL`]).
    pub metric: Quantity,
    /// Statistic over scenarios (ignored for rates). Default `mean`.
    #[serde(default = "default_stat")]
    pub stat: Stat,
    /// Weight (the term's unit is the metric's unit; choose weights to make terms comparable).
    pub weight: f64,
}

fn default_stat() -> Stat {
    Stat::Mean
}

/// How constraint violations enter the scalar objective.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ConstraintMode {
    /// `J + penalty_weight · violation`.
    Penalty,
    /// Feasible candidates score `J`; infeasible ones `1e6 + violation`, so any feasible
    /// candidate beats any infeasible one and the least violating infeasible one is best.
    FeasibilityFirst,
}

/// The experiment's `[objective]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectiveConfig {
    /// Weighted terms. Default: settling time p90 + 3 s × limit-cycle rate.
    pub terms: Vec<Term>,
    /// Percentile used by `stat = "p"`. Default 90.
    pub percentile: f64,
    /// CVaR level α. Default 0.9 (the mean of the worst 10 %).
    pub cvar_alpha: f64,
    /// How constraints enter. Default `feasibility-first`.
    pub constraints: ConstraintMode,
    /// Weight of the violation in `penalty` mode. Default 10.
    pub penalty_weight: f64,
    /// Largest allowed saturation fraction (worst case over scenarios). Default 0.5.
    pub max_saturation_fraction: f64,
    /// Largest allowed |ΔP| (worst case), Pa. Absent = no limit.
    pub max_peak_dp_pa: Option<f64>,
}

impl Default for ObjectiveConfig {
    fn default() -> Self {
        Self {
            terms: vec![
                Term {
                    metric: Quantity::Metric(Metric::SettlingTime),
                    stat: Stat::P,
                    weight: 1.0,
                },
                Term {
                    metric: Quantity::Rate(Rate::LimitCycle),
                    stat: Stat::Mean,
                    weight: 3.0,
                },
            ],
            percentile: 90.0,
            cvar_alpha: 0.9,
            constraints: ConstraintMode::FeasibilityFirst,
            penalty_weight: 10.0,
            max_saturation_fraction: 0.5,
            max_peak_dp_pa: None,
        }
    }
}

impl ObjectiveConfig {
    /// Checks names and ranges; the error is (key, value, allowed).
    pub fn validate(&self) -> Result<(), (String, String, String)> {
        if self.terms.is_empty() {
            return Err((
                "objective.terms".into(),
                "[]".into(),
                "needs at least one term".into(),
            ));
        }
        for (i, t) in self.terms.iter().enumerate() {
            if !t.weight.is_finite() {
                return Err((
                    format!("objective.terms[{i}].weight"),
                    t.weight.to_string(),
                    "a finite number".into(),
                ));
            }
        }
        if !(self.percentile > 0.0 && self.percentile <= 100.0) {
            return Err((
                "objective.percentile".into(),
                self.percentile.to_string(),
                "in (0, 100]".into(),
            ));
        }
        if !(self.cvar_alpha >= 0.0 && self.cvar_alpha < 1.0) {
            return Err((
                "objective.cvar_alpha".into(),
                self.cvar_alpha.to_string(),
                "in [0, 1)".into(),
            ));
        }
        if !(self.penalty_weight.is_finite() && self.penalty_weight >= 0.0) {
            return Err((
                "objective.penalty_weight".into(),
                self.penalty_weight.to_string(),
                "a finite number >= 0".into(),
            ));
        }
        if !(self.max_saturation_fraction.is_finite()
            && (0.0..=1.0).contains(&self.max_saturation_fraction))
        {
            return Err((
                "objective.max_saturation_fraction".into(),
                self.max_saturation_fraction.to_string(),
                "in [0, 1]".into(),
            ));
        }
        if let Some(p) = self.max_peak_dp_pa {
            if !(p.is_finite() && p > 0.0) {
                return Err((
                    "objective.max_peak_dp_pa".into(),
                    p.to_string(),
                    "a finite number > 0".into(),
                ));
            }
        }
        Ok(())
    }

    /// The metrics whose statistics [`score`] reads with this objective: its terms' and the
    /// two the constraints check (saturation, peak pressure), each once.
    pub fn metrics_read(&self) -> Vec<Metric> {
        let mut out = vec![Metric::SaturationFraction, Metric::PeakDp];
        for t in &self.terms {
            if let Quantity::Metric(m) = t.metric {
                if !out.contains(&m) {
                    out.push(m);
                }
            }
        }
        out
    }

    /// The weighted sum of terms (finite).
    pub fn raw(&self, a: &Aggregate) -> f64 {
        self.terms
            .iter()
            .map(|t| t.weight * a.value(t.metric, t.stat))
            .sum()
    }
}

/// The worst shortfall of each margin constraint, given per-region margins.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violations {
    /// Gain margin shortfall below the minimum, dB (0 if met).
    pub gain_margin_db: f64,
    /// Phase margin shortfall, degrees (0 if met).
    pub phase_margin_deg: f64,
    /// Saturation fraction above the limit (0 if met).
    pub saturation_fraction: f64,
    /// Peak pressure above the limit, as a fraction of the limit (0 if met).
    pub peak_dp: f64,
    /// Disk gain margin shortfall, dB (0 if met or not required).
    pub disk_gain_margin_db: f64,
    /// Disk phase margin shortfall, degrees (0 if met or not required).
    pub disk_phase_margin_deg: f64,
    /// Regions whose closed loop is unstable at some plant of the box (infeasible whatever
    /// their margins read).
    pub unstable_regions: f64,
    /// Mean control effort above its limit, as a fraction of the limit (0 if met or no
    /// limit; only a front over the effort sets one).
    #[serde(skip_serializing_if = "is_zero")]
    pub control_effort: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Violations {
    /// One normalised number: GM/10 dB + PM/60° + saturation + pressure fraction + disk
    /// GM/10 dB + disk PM/60° + unstable regions + effort fraction.
    pub fn total(&self) -> f64 {
        self.gain_margin_db / 10.0
            + self.phase_margin_deg / 60.0
            + self.saturation_fraction
            + self.peak_dp
            + self.disk_gain_margin_db / 10.0
            + self.disk_phase_margin_deg / 60.0
            + self.unstable_regions
            + self.control_effort
    }

    /// True when every constraint holds.
    pub fn feasible(&self) -> bool {
        self.total() <= 0.0
    }
}

/// The scored candidate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    /// The scalar the optimizers minimise.
    pub objective: f64,
    /// The weighted sum of terms alone.
    pub raw: f64,
    /// Whether every constraint holds.
    pub feasible: bool,
    /// The violations.
    pub violations: Violations,
}

/// What the constraints read of one region of the schedule: its margins, the worst over the
/// uncertain plant, and whether its closed loop is stable at every plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RegionMargins {
    /// Gain margin, dB (`None`: infinite).
    pub gain_margin_db: Option<f64>,
    /// Phase margin, degrees (`None`: |L| never crosses 1).
    pub phase_margin_deg: Option<f64>,
    /// Symmetric disk gain margin, dB (`None`: infinite).
    pub disk_gain_margin_db: Option<f64>,
    /// Symmetric disk phase margin, degrees.
    pub disk_phase_margin_deg: f64,
    /// Whether the closed loop is stable.
    pub stable: bool,
}

impl RegionMargins {
    /// A stable region with classical margins `gm` dB and `pm` degrees and disk margins no
    /// constraint asks for (tests, and loops known only by GM/PM).
    pub fn classical(gm: Option<f64>, pm: Option<f64>) -> Self {
        RegionMargins {
            gain_margin_db: gm,
            phase_margin_deg: pm,
            disk_gain_margin_db: None,
            disk_phase_margin_deg: 90.0,
            stable: true,
        }
    }
}

/// The constraints a candidate must meet, with their thresholds in one place (the file keeps
/// the margins under `[analysis]`, the scenario limits under `[objective]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constraints {
    /// Smallest gain margin at every region of the schedule, dB.
    pub min_gain_margin_db: f64,
    /// Smallest phase margin at every region, degrees.
    pub min_phase_margin_deg: f64,
    /// Smallest symmetric disk gain margin at every region, dB (`None`: not required).
    pub min_disk_gain_margin_db: Option<f64>,
    /// Smallest symmetric disk phase margin at every region, degrees (`None`: not required).
    pub min_disk_phase_margin_deg: Option<f64>,
    /// Largest saturation fraction of any scenario.
    pub max_saturation_fraction: f64,
    /// Largest |ΔP| of any scenario, Pa (`None`: no limit).
    pub max_peak_dp_pa: Option<f64>,
    /// Largest mean control effort ∫u² dt over the scenarios, V²·s (`None`: no limit).
    pub max_control_effort_v2_s: Option<f64>,
}

impl Constraints {
    /// The worst shortfall of each constraint: margins per region (gain margin dB or None =
    /// ∞, phase margin deg or None = no crossover), the scenario limits from the aggregate's
    /// worst case.
    pub fn violations(&self, margins: &[RegionMargins], a: &Aggregate) -> Violations {
        let mut gm = 0.0f64;
        let mut pm = 0.0f64;
        let (mut dgm, mut dpm, mut unstable) = (0.0f64, 0.0f64, 0.0f64);
        for m in margins {
            if let Some(g) = m.gain_margin_db {
                gm = gm.max(self.min_gain_margin_db - g);
            }
            // no gain crossover means no phase margin to speak of: count it as missing fully
            pm = pm.max(self.min_phase_margin_deg - m.phase_margin_deg.unwrap_or(-180.0));
            if let (Some(min), Some(g)) = (self.min_disk_gain_margin_db, m.disk_gain_margin_db) {
                dgm = dgm.max(min - g);
            }
            if let Some(min) = self.min_disk_phase_margin_deg {
                dpm = dpm.max(min - m.disk_phase_margin_deg);
            }
            if !m.stable {
                unstable += 1.0;
            }
        }
        let sat = a.stat(Metric::SaturationFraction, Stat::Worst);
        let dp = a.stat(Metric::PeakDp, Stat::Worst);
        Violations {
            gain_margin_db: gm.clamp(0.0, 1e3),
            phase_margin_deg: pm.clamp(0.0, 1e3),
            saturation_fraction: (sat - self.max_saturation_fraction).max(0.0),
            peak_dp: self
                .max_peak_dp_pa
                .map(|lim| ((dp - lim) / lim).max(0.0))
                .unwrap_or(0.0),
            disk_gain_margin_db: dgm.clamp(0.0, 1e3),
            disk_phase_margin_deg: dpm.clamp(0.0, 1e3),
            unstable_regions: unstable,
            control_effort: self
                .max_control_effort_v2_s
                .map(|lim| ((a.stat(Metric::ControlEffort, Stat::Mean) - lim) / lim).max(0.0))
                .unwrap_or(0.0),
        }
    }

    /// Whether one episode breaks a scenario limit (or diverged): the per-scenario reading of
    /// the limits [`Constraints::violations`] applies to the worst scenario.
    pub fn episode_violated(&self, m: &EpisodeMetrics) -> bool {
        m.diverged
            || m.saturation_fraction > self.max_saturation_fraction
            || self.max_peak_dp_pa.is_some_and(|p| m.peak_dp_pa > p)
    }
}

/// Scores an aggregate under the objective and its constraints.
pub fn score(cfg: &ObjectiveConfig, a: &Aggregate, v: Violations) -> Score {
    let raw = cfg.raw(a);
    let total = v.total();
    let feasible = v.feasible();
    let objective = match cfg.constraints {
        ConstraintMode::Penalty => raw + cfg.penalty_weight * total,
        ConstraintMode::FeasibilityFirst => {
            if feasible {
                raw
            } else {
                1e6 + total
            }
        }
    };
    Score {
        objective: if objective.is_finite() {
            objective
        } else {
            1e12
        },
        raw,
        feasible,
        violations: v,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_known_values() {
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        let s = Stats::of(&v, 90.0, 0.8);
        assert_eq!(s.mean, 5.5);
        assert_eq!(s.median, 5.5);
        assert_eq!(s.p, 9.0);
        assert_eq!(s.worst, 10.0);
        assert_eq!(s.cvar, 9.5);
    }

    fn ep(settle: Option<f64>, lc: bool, diverged: bool) -> EpisodeMetrics {
        EpisodeMetrics {
            rise_time_s: Some(0.3),
            settling_time_s: settle,
            overshoot_pct: 0.0,
            final_error_m: 0.0,
            mean_abs_error_tail_m: 0.0,
            max_abs_error_tail_m: 0.0,
            iae_m_s: f64::NAN,
            itae_m_s2: 0.0,
            control_effort_v2_s: 0.0,
            peak_u_v: 0.0,
            saturation_fraction: 0.0,
            peak_dp_pa: 0.0,
            recovery_times_s: vec![],
            recovery_time_s: None,
            limit_cycle: lc,
            limit_cycle_amplitude_m: 0.0,
            limit_cycle_period_s: None,
            reversals: 0,
            diverged,
        }
    }

    #[test]
    fn undefined_and_diverged_become_finite_flagged_penalties() {
        let a = Aggregate::new(
            &[
                ep(Some(1.0), false, false),
                ep(None, true, false),
                ep(None, false, true),
            ],
            3.0,
            0.17,
            90.0,
            0.9,
        );
        let s = a.stats_of(Metric::SettlingTime);
        assert_eq!(s.worst, 3.0);
        assert!((s.mean - 7.0 / 3.0).abs() < 1e-12);
        assert!((a.unsettled_rate - 2.0 / 3.0).abs() < 1e-12);
        assert!((a.limit_cycle_rate - 2.0 / 3.0).abs() < 1e-12);
        assert!((a.diverged_rate - 1.0 / 3.0).abs() < 1e-12);
        for (_, st) in a.metrics.by_name() {
            assert!(st.mean.is_finite() && st.worst.is_finite() && st.cvar.is_finite());
        }
    }

    #[test]
    fn penalty_and_feasibility_first_rank_as_documented() {
        let a = Aggregate::new(&[ep(Some(1.0), false, false)], 3.0, 0.17, 90.0, 0.9);
        let mut cfg = ObjectiveConfig::default();
        let limits = Constraints {
            min_gain_margin_db: 10.0,
            min_phase_margin_deg: 60.0,
            min_disk_gain_margin_db: None,
            min_disk_phase_margin_deg: None,
            max_saturation_fraction: cfg.max_saturation_fraction,
            max_peak_dp_pa: None,
            max_control_effort_v2_s: None,
        };
        let ok = limits.violations(&[RegionMargins::classical(Some(20.0), Some(80.0))], &a);
        let bad = limits.violations(&[RegionMargins::classical(Some(5.0), Some(80.0))], &a);
        assert!(ok.feasible() && !bad.feasible());
        assert_eq!(bad.gain_margin_db, 5.0);
        // an unstable loop is infeasible whatever its margins read
        let unstable = RegionMargins {
            stable: false,
            ..RegionMargins::classical(Some(20.0), Some(80.0))
        };
        let v = limits.violations(&[unstable], &a);
        assert!(!v.feasible() && v.unstable_regions == 1.0 && v.gain_margin_db == 0.0);
        // disk margins bind only when required
        let thin = RegionMargins {
            disk_gain_margin_db: Some(4.0),
            disk_phase_margin_deg: 30.0,
            ..RegionMargins::classical(Some(20.0), Some(80.0))
        };
        assert!(limits.violations(&[thin], &a).feasible());
        let disk = Constraints {
            min_disk_gain_margin_db: Some(6.0),
            min_disk_phase_margin_deg: Some(35.0),
            ..limits
        };
        let v = disk.violations(&[thin], &a);
        assert_eq!((v.disk_gain_margin_db, v.disk_phase_margin_deg), (2.0, 5.0));
        assert!(!v.feasible());
        // an effort limit (a front over the effort) binds on the mean effort, as a fraction
        let busy = EpisodeMetrics {
            control_effort_v2_s: 3.0,
            ..ep(Some(1.0), false, false)
        };
        let b = Aggregate::new(&[busy.clone(), busy], 3.0, 0.17, 90.0, 0.9);
        let effort = |lim: f64| Constraints {
            max_control_effort_v2_s: Some(lim),
            ..limits
        };
        let good = [RegionMargins::classical(Some(20.0), Some(80.0))];
        assert!(effort(3.0).violations(&good, &b).feasible());
        let v = effort(2.0).violations(&good, &b);
        assert_eq!(v.control_effort, 0.5);
        assert!(!v.feasible());
        let s_ok = score(&cfg, &a, ok.clone());
        let s_bad = score(&cfg, &a, bad.clone());
        assert_eq!(s_ok.objective, 1.0);
        assert!((s_bad.objective - (1e6 + 0.5)).abs() < 1e-9);
        cfg.constraints = ConstraintMode::Penalty;
        assert!((score(&cfg, &a, bad).objective - (1.0 + 10.0 * 0.5)).abs() < 1e-12);
        assert_eq!(score(&cfg, &a, ok).objective, 1.0);
    }

    #[test]
    fn unknown_metric_is_rejected_with_choices() {
        let e = Quantity::try_from("settle".to_owned()).unwrap_err();
        assert!(
            e.contains("`settle`") && e.contains("settling_time_s"),
            "{e}"
        );
        assert!(e.contains("limit_cycle_rate"), "{e}");
        for q in Quantity::all() {
            assert_eq!(Quantity::try_from(q.name().to_owned()), Ok(q));
        }
    }

    #[test]
    fn metric_stats_serialise_by_name_in_alphabetical_order() {
        let a = Aggregate::new(&[ep(Some(1.0), false, false)], 3.0, 0.17, 90.0, 0.9);
        let json = serde_json::to_string(&a.metrics).unwrap();
        let keys: Vec<&str> = Metric::BY_NAME.iter().map(|m| m.name()).collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        assert_eq!(keys, sorted);
        let at: Vec<usize> = keys
            .iter()
            .map(|k| json.find(&format!("\"{k}\"")).unwrap())
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{json}");
        assert_eq!(a.stats_of(Metric::SettlingTime).worst, 1.0);
    }
}
