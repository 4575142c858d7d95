//! The `[search]` section: free parameters with their bounds, the design and the optimizer.

use std::collections::BTreeMap;

use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

pub use super::front::FrontQuantity;
pub use super::gain::Gain;
pub use super::stages::{Halving, Racing, Rerank};

/// Linear or logarithmic mapping of a bound.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Scale {
    /// `low + u·(high − low)`.
    #[default]
    Linear,
    /// `low·(high/low)^u` (needs low > 0).
    Log,
}

/// Bounds of one free parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Bound {
    /// Lower bound, SI unit of the parameter.
    pub low: f64,
    /// Upper bound.
    pub high: f64,
    /// Mapping from the unit interval. Default linear.
    #[serde(default)]
    pub scale: Scale,
    /// Whether the key takes whole numbers only (an integer key of the experiment, such as
    /// `plant.lag_samples`): set from the experiment when it is built, never written.
    #[serde(skip)]
    #[schemars(skip)]
    pub integer: bool,
}

/// Sweep design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Design {
    /// Full factorial, `grid_points` per parameter.
    Grid,
    /// Independent uniform points.
    Random,
    /// Latin hypercube.
    Lhs,
    /// Owen-scrambled Sobol sequence.
    Sobol,
}

/// The optimizer `tune` runs after its initial design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Optimizer {
    /// Nelder-Mead, multi-start from the best design points.
    NelderMead,
    /// Particle swarm (population evaluated in parallel).
    ParticleSwarm,
    /// Simulated annealing from the best design point.
    SimulatedAnnealing,
}

/// What a free parameter of a search is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Free {
    /// A gain of the scheduled controller (`kp`, ...).
    Gain(Gain),
    /// A key of the experiment by its dotted path (`friction.static`: a calibration or a
    /// fit), applied as an override.
    Key(String),
}

impl Free {
    /// The free parameter a `[search.free]` (or `[fit.free]`) name stands for: a dotted name is
    /// an experiment key, any other a gain (`None` if it is none).
    pub fn of(name: &str) -> Option<Free> {
        match name.contains('.') {
            true => Some(Free::Key(name.to_owned())),
            false => Gain::from_name(name).map(Free::Gain),
        }
    }
}

/// Names of the parameters that can be free, with their units.
pub const PARAMETERS: [(&str, &str); 8] = {
    let mut out = [("", ""); 8];
    let mut i = 0;
    while i < 8 {
        out[i] = (Gain::ALL[i].name(), Gain::ALL[i].unit());
        i += 1;
    }
    out
};

fn d_candidates() -> usize {
    256
}
fn d_grid() -> usize {
    5
}
fn d_starts() -> usize {
    3
}
fn d_iters() -> u64 {
    60
}
fn d_particles() -> usize {
    16
}

/// The experiment's `[search]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SearchConfig {
    /// Free parameters and their bounds, by name (see [`PARAMETERS`]).
    #[serde(default)]
    pub free: BTreeMap<String, Bound>,
    /// Sweep design (also `tune`'s initial design). Default `sobol`.
    #[serde(default = "d_design")]
    pub design: Design,
    /// Number of design points (not for `grid`). Default 256.
    #[serde(default = "d_candidates")]
    pub candidates: usize,
    /// Points per parameter for `grid`. Default 5.
    #[serde(default = "d_grid")]
    pub grid_points: usize,
    /// `tune`'s optimizer. Default `nelder-mead`.
    #[serde(default = "d_optimizer")]
    pub optimizer: Optimizer,
    /// Nelder-Mead starts (from the best design points). Default 3.
    #[serde(default = "d_starts")]
    pub starts: usize,
    /// Iterations per optimizer run. Default 60.
    #[serde(default = "d_iters")]
    pub iterations: u64,
    /// Particle-swarm population. Default 16.
    #[serde(default = "d_particles")]
    pub particles: usize,
    /// Stop `tune` after this many candidate evaluations (design included). Absent = no limit.
    #[serde(default)]
    pub max_evaluations: Option<usize>,
    /// Racing over scenarios: a candidate meets the scenarios in stages and stops at the
    /// first that shows it worse than the best so far. Absent = every candidate on every
    /// scenario.
    #[serde(default)]
    pub racing: Option<Racing>,
    /// `tune`'s final re-ranking: the leading candidates scored again on a fresh, larger
    /// scenario set, which picks the best. Absent = the best row is the best.
    #[serde(default)]
    pub rerank: Option<Rerank>,
    /// Successive halving over the Nelder-Mead starts: all start, and after each rung the
    /// best of them (by their best vertex) go on (the other optimizers have no starts and
    /// ignore it). Absent = every start runs all `iterations`.
    #[serde(default)]
    pub halving: Option<Halving>,
    /// `tune` also searches the front of the objective against a second quantity:
    /// `["objective", QUANTITY, ...]`, QUANTITY a margin (gain_margin_db, phase_margin_deg,
    /// disk_gain_margin_db, disk_phase_margin_deg: worst over the schedule and the uncertain
    /// plant, as the constraints read them; held at least each level) or a limit (effort:
    /// the mean control effort ∫u² dt; peak_dp: the worst peak |ΔP|; held at most each
    /// level). Later entries (those, or a metric or rate of the objective's terms such as
    /// settling_time_s or limit_cycle_rate, at its term's statistic) are recorded and count
    /// in the non-dominated set. A
    /// constraint sweep: after the search, Nelder-Mead minimises the objective with QUANTITY
    /// held to each of `pareto_levels` in turn, each level from the last one's optimum
    /// (relaxing the experiment's own constraint first, then tightening it), on the search's
    /// scenarios, unraced. The front is then scored again on the re-ranking's scenarios
    /// (`[search.rerank] scenarios`), every episode held on for the soak: the best 3
    /// distinct rows at each level and the run's result, so the price of each level is what
    /// slow hunting makes it. Absent = no front.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pareto: Option<Vec<FrontQuantity>>,
    /// The levels of the front's quantity the sweep holds it to, in its unit (dB or degrees
    /// for a margin; V²·s for effort and pascal for peak_dp). Default: 4, 6, 8, 10, 12, 14 dB for a gain margin; 30, 40,
    /// 50, 60, 70° for a phase margin; none for effort and peak_dp (required).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pareto_levels: Option<Vec<f64>>,
    /// Nelder-Mead iterations per level of the front's sweep. Default 30.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pareto_iterations: Option<u64>,
}

fn d_design() -> Design {
    Design::Sobol
}
fn d_optimizer() -> Optimizer {
    Optimizer::NelderMead
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            free: BTreeMap::new(),
            design: d_design(),
            candidates: d_candidates(),
            grid_points: d_grid(),
            optimizer: d_optimizer(),
            starts: d_starts(),
            iterations: d_iters(),
            particles: d_particles(),
            max_evaluations: None,
            racing: None,
            rerank: None,
            halving: None,
            pareto: None,
            pareto_levels: None,
            pareto_iterations: None,
        }
    }
}

/// The most points of a Sobol design (the scrambled generator's sample index is 16 bits).
pub const MAX_SOBOL_POINTS: usize = 1 << 16;

/// A best value at (within 1 % of the range of) one of its search bounds.
#[derive(Debug, Clone, PartialEq)]
pub struct AtBound {
    /// The free parameter.
    pub name: String,
    /// Its best value, SI.
    pub value: f64,
    /// `low` or `high`.
    pub side: &'static str,
    /// The bound, SI.
    pub bound: f64,
}

impl AtBound {
    /// One line for a user: what, where, and what to do.
    pub fn message(&self) -> String {
        format!(
            "the best `{}` = {:.4e} is at its {} bound {:.4e} (search.free.{}.{}): the optimum may lie beyond it; widen the range if the parameter can go further",
            self.name, self.value, self.side, self.bound, self.name, self.side
        )
    }
}

impl Bound {
    /// The value at `u` of the unit interval (clamped into it; a non-finite `u` is its middle).
    /// An integer key splits the interval evenly between the whole numbers `low ..= high`.
    pub fn at(&self, u: f64) -> f64 {
        let x = if u.is_finite() {
            u.clamp(0.0, 1.0)
        } else {
            0.5
        };
        if self.integer {
            let n = self.high - self.low + 1.0;
            return (self.low + (x * n).floor()).min(self.high);
        }
        match self.scale {
            Scale::Linear => self.low + x * (self.high - self.low),
            Scale::Log => self.low * (self.high / self.low).powf(x),
        }
    }

    /// The point of the unit interval of value `v` (the inverse of [`Bound::at`]; the middle of
    /// its share for an integer key).
    pub fn unit(&self, v: f64) -> f64 {
        if self.integer {
            return (v.round() - self.low + 0.5) / (self.high - self.low + 1.0);
        }
        self.position(v)
    }

    /// `v` as the experiment's TOML takes it: a whole number for an integer key.
    pub fn toml(&self, v: f64) -> toml::Value {
        match self.integer {
            true => toml::Value::Integer(v.round() as i64),
            false => toml::Value::Float(v),
        }
    }

    /// Where `x` lies in the range, 0 at `low` and 1 at `high` (in the scale's own terms).
    pub fn position(&self, x: f64) -> f64 {
        match self.scale {
            Scale::Linear => (x - self.low) / (self.high - self.low),
            Scale::Log => (x / self.low).ln() / (self.high / self.low).ln(),
        }
    }
}

impl SearchConfig {
    /// The best values that are within 1 % of the range from a bound, in name order.
    pub fn at_bounds(&self, best: &BTreeMap<String, f64>) -> Vec<AtBound> {
        let mut out = vec![];
        for (name, b) in &self.free {
            let Some(&x) = best.get(name) else { continue };
            // a whole-number key at a low bound of 0 (no lag) is at no limit
            if b.integer && b.low == 0.0 && x == 0.0 {
                continue;
            }
            let u = b.position(x);
            let (side, bound) = if u <= 0.01 {
                ("low", b.low)
            } else if u >= 0.99 {
                ("high", b.high)
            } else {
                continue;
            };
            out.push(AtBound {
                name: name.clone(),
                value: x,
                side,
                bound,
            });
        }
        out
    }

    /// Checks names and bounds; errors name `search.<key>`.
    pub fn validate(&self) -> Result<(), SimError> {
        super::front::validate(self)?;
        if self.design == Design::Sobol && self.candidates > MAX_SOBOL_POINTS {
            return Err(SimError::invalid(
                "search.candidates",
                self.candidates,
                format!(
                    "a sobol design holds at most {MAX_SOBOL_POINTS} points (its generator's limit); use design = \"lhs\" or \"random\" for more"
                ),
            ));
        }
        for (name, b) in &self.free {
            let key = format!("search.free.{name}");
            // a dotted name is a key of the experiment (calibration); checked by the experiment
            if Free::of(name).is_none() {
                let names: Vec<&str> = PARAMETERS.iter().map(|p| p.0).collect();
                return Err(SimError::invalid(
                    key,
                    name,
                    format!("not a controller parameter; one of {}", names.join(", ")),
                ));
            }
            if !(b.low.is_finite() && b.high.is_finite() && b.low < b.high) {
                return Err(SimError::invalid(
                    format!("{key}.high"),
                    b.high,
                    format!("bounds must be finite with low < high (low = {})", b.low),
                ));
            }
            if b.low < 0.0 {
                return Err(SimError::invalid(
                    format!("{key}.low"),
                    b.low,
                    "controller parameters are >= 0",
                ));
            }
            if b.scale == Scale::Log && b.low <= 0.0 {
                return Err(SimError::invalid(
                    format!("{key}.low"),
                    b.low,
                    "a log-scale bound needs low > 0",
                ));
            }
        }
        if self.max_evaluations == Some(0) {
            return Err(SimError::invalid(
                "search.max_evaluations",
                0,
                "must be >= 1 (leave it out for no budget)",
            ));
        }
        if self.candidates == 0 {
            return Err(SimError::invalid("search.candidates", 0, "must be >= 1"));
        }
        if self.grid_points < 2 {
            return Err(SimError::invalid(
                "search.grid_points",
                self.grid_points,
                "must be >= 2",
            ));
        }
        if self.particles < 2 {
            return Err(SimError::invalid(
                "search.particles",
                self.particles,
                "must be >= 2",
            ));
        }
        if self.starts == 0 {
            return Err(SimError::invalid("search.starts", 0, "must be >= 1"));
        }
        if let Some(r) = &self.racing {
            let st = &r.stages;
            if st.is_empty() || st[0] < 2 || st.windows(2).any(|w| w[0] >= w[1]) || st.len() > 64 {
                return Err(SimError::invalid(
                    "search.racing.stages",
                    format!("{st:?}"),
                    "must be at most 64 increasing scenario counts, the first >= 2 (e.g. [16, 64])",
                ));
            }
            if !(0.5..=0.9999).contains(&r.confidence) {
                return Err(SimError::invalid(
                    "search.racing.confidence",
                    r.confidence,
                    "must be 0.5-0.9999",
                ));
            }
            if !(20..=100_000).contains(&r.resamples) {
                return Err(SimError::invalid(
                    "search.racing.resamples",
                    r.resamples,
                    "must be 20-100000",
                ));
            }
        }
        if let Some(h) = &self.halving {
            self.check_halving(h)?;
        }
        if let Some(r) = &self.rerank {
            Self::check_rerank(r)?;
        }
        Ok(())
    }

    /// `[search.rerank]`: at least one candidate, a separation below 1, 1-64 rounds.
    fn check_rerank(r: &Rerank) -> Result<(), SimError> {
        if r.top == 0 {
            return Err(SimError::invalid("search.rerank.top", 0, "must be >= 1"));
        }
        if !(0.0..1.0).contains(&r.separation) {
            return Err(SimError::invalid(
                "search.rerank.separation",
                r.separation,
                "must be a fraction of the ranges in [0, 1)",
            ));
        }
        if !(1..=64).contains(&r.rounds) {
            return Err(SimError::invalid(
                "search.rerank.rounds",
                r.rounds,
                "must be 1-64",
            ));
        }
        if r.polish > 10_000 {
            return Err(SimError::invalid(
                "search.rerank.polish",
                r.polish,
                "must be at most 10000 candidates (0: no polish)",
            ));
        }
        if r.scenarios < 2 {
            return Err(SimError::invalid(
                "search.rerank.scenarios",
                r.scenarios,
                "must be >= 2",
            ));
        }
        Ok(())
    }

    /// `[search.halving]`: increasing rungs, non-increasing counts.
    fn check_halving(&self, h: &Halving) -> Result<(), SimError> {
        let a = &h.after;
        if a.first() == Some(&0) || a.windows(2).any(|w| w[0] >= w[1]) {
            return Err(SimError::invalid(
                "search.halving.after",
                format!("{a:?}"),
                "must be increasing iteration counts, the first >= 1 (e.g. [10, 20])",
            ));
        }
        let k = &h.keep;
        if k.len() != a.len() {
            return Err(SimError::invalid(
                "search.halving.keep",
                format!("{k:?}"),
                format!(
                    "needs one count per rung of search.halving.after ({})",
                    a.len()
                ),
            ));
        }
        if k.contains(&0) || k.windows(2).any(|w| w[0] < w[1]) {
            return Err(SimError::invalid(
                "search.halving.keep",
                format!("{k:?}"),
                "must be non-increasing counts of starts, each >= 1 (e.g. [4, 2])",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_within_one_percent_of_a_bound_are_named() {
        let mut c = SearchConfig::default();
        c.free.insert(
            "kp".into(),
            Bound {
                low: 100.0,
                high: 1100.0,
                scale: Scale::Linear,
                integer: false,
            },
        );
        c.free.insert(
            "switch_threshold".into(),
            Bound {
                low: 1e-6,
                high: 1e-4,
                scale: Scale::Log,
                integer: false,
            },
        );
        let best = |kp: f64, thr: f64| {
            BTreeMap::from([("kp".to_owned(), kp), ("switch_threshold".to_owned(), thr)])
        };
        assert!(c.at_bounds(&best(600.0, 1e-5)).is_empty());
        let hits = c.at_bounds(&best(1095.0, 1.04e-6));
        assert_eq!(hits.len(), 2);
        assert_eq!((hits[0].name.as_str(), hits[0].side), ("kp", "high"));
        assert_eq!(
            (hits[1].name.as_str(), hits[1].side),
            ("switch_threshold", "low")
        );
        assert!(hits[0].message().contains("search.free.kp.high"));
        // 1.1e-6 is 2 % of the log range above 1e-6
        assert!(c.at_bounds(&best(600.0, 1.1e-6)).is_empty());
    }
}
