//! `[search.halving]`, `[search.racing]` and `[search.rerank]`: how a tune spends its
//! episodes across its candidates, and how it makes its final choice.

use serde::{Deserialize, Serialize};

/// `[search.halving]`: Nelder-Mead's starts raced against each other. Every start runs
/// `after[0]` iterations; the `keep[0]` with the best vertex go on to `after[1]`, and so on;
/// the last `keep` run to `iterations`. A start that goes on continues its own simplex, so
/// it follows the path it would without halving.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Halving {
    /// Iterations per start at each rung, increasing (a rung at or past
    /// `search.iterations` is never reached; none, `[]`, runs every start to the end, one
    /// after the other, as without halving).
    pub after: Vec<u64>,
    /// Starts that go on after each rung, non-increasing, at least 1 (at most all of them:
    /// more than `search.starts` keeps every start).
    pub keep: Vec<usize>,
}

/// `[search.racing]`: successive stages over the tuning scenarios (common random numbers:
/// every candidate meets the same scenarios in the same order).
///
/// A candidate is scored on the first `stages[0]` scenarios, then the first `stages[1]`, ...
/// After each stage but the last it is compared with the incumbent (the best row of the
/// batches before its own, scored on the same scenarios): a paired bootstrap over those
/// scenarios (`resamples` resamplings with replacement, the same for both) counts how often
/// the candidate ranks no worse; below `1 − confidence` of the resamplings it is raced out.
/// Its row then holds the incumbent's objective plus its difference to the incumbent on the
/// scenarios it met (never below the incumbent's). Deterministic: the resamplings are seeded
/// by the experiment's seed, the row and the stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Racing {
    /// Scenarios of each stage, increasing (a stage past `scenarios.count` stops at it; a
    /// candidate that wins every stage is scored on the last's; a single stage races nothing).
    pub stages: Vec<usize>,
    /// How sure the bootstrap must be that a candidate is worse to race it out, 0.5-0.9999.
    /// Default 0.95.
    #[serde(default = "d_confidence")]
    pub confidence: f64,
    /// Bootstrap resamplings per comparison, 20-100000. Default 200.
    #[serde(default = "d_resamples")]
    pub resamples: usize,
    /// Race only the design's candidates; the optimizer's then meet every scenario, so each
    /// of its steps compares full scores, as without racing. Default false (every batch).
    #[serde(default)]
    pub design_only: bool,
}

fn d_confidence() -> f64 {
    0.95
}
fn d_resamples() -> usize {
    200
}

/// `[search.rerank]`: the final choice of `tune`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Rerank {
    /// How many of the best rows (distinct candidates) are scored again. Default 8.
    #[serde(default = "d_top")]
    pub top: usize,
    /// Size of the fresh scenario set they are scored on (drawn like the tuning set, with its
    /// own seed). Default 256.
    #[serde(default = "d_rerank_scenarios")]
    pub scenarios: usize,
    /// How far apart the candidates must be, as a fraction of every free parameter's range
    /// (the largest over the parameters, on their search scale): an optimizer's last steps
    /// are one candidate, not several. Default 0.02.
    #[serde(default = "d_separation")]
    pub separation: f64,
    /// At most how many groups of `top` are re-ranked: while the best so far hunts or fails
    /// to settle in more of the re-ranking scenarios than `[verify]` allows
    /// (`limit_cycle_rate`, `unsettled_rate`; without them, in any), the next `top` distinct
    /// rows are scored too, since the search's short episodes cannot show slow hunting and
    /// the rows it ranks first may all hunt (1: `top` rows only). Default 4.
    #[serde(default = "d_rounds")]
    pub rounds: usize,
    /// When no re-ranked row meets the `[verify]` requirements on the soak (limit cycles and
    /// unsettled within `limit_cycle_rate` and `unsettled_rate`, with half of each as the
    /// aim; without them, none at all), at most this many candidates of a compass search
    /// around the re-ranking's winner, scored on the same soaked scenarios with the
    /// requirements as constraints: the search's short episodes cannot show the slow
    /// hunting a slightly gentler integral stops. A best that meets the aim, and a winner
    /// of the re-ranking that meets the requirements, is scored again with 4 times as many
    /// fresh soaked scenarios more, and where it misses the aim over them all, or a rate's
    /// interval there (at `[verify] confidence`) reaches above what is allowed, half as many
    /// candidates more search on from it on them all, aiming at both. Its best is the result
    /// if it meets them (0: no polish, no confirmation). Default 0; `ehatune init` writes 64.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub polish: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn d_rounds() -> usize {
    4
}

impl Default for Rerank {
    fn default() -> Self {
        Self {
            top: d_top(),
            scenarios: d_rerank_scenarios(),
            separation: d_separation(),
            rounds: d_rounds(),
            polish: 0,
        }
    }
}

fn d_separation() -> f64 {
    0.02
}

fn d_top() -> usize {
    8
}
fn d_rerank_scenarios() -> usize {
    256
}
