//! The front scored again on soaked scenarios: the search's episodes are too short to show
//! slow hunting, so the price they give a margin is too low.

use serde::{Deserialize, Serialize};

use super::{
    curve, finite, front_points, knee_within, mark_baselines, meets, price, quantity, relaxations,
    Front, Marked, Relaxed,
};
use crate::eval::{evaluate_many, CandidateResult};
use crate::experiment::search::FrontQuantity;
use crate::scenarios::draw_set;
use crate::search::Problem;
use crate::seeds::{self, Stream};

/// One row of the front scored on the soaked scenarios.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakedPoint {
    /// Its row in evaluations.csv.
    pub row: usize,
    /// Its objective there (weighted terms, no penalty).
    pub objective: f64,
    /// Its front margin (as on the front: the margins do not depend on the scenarios).
    pub margin: f64,
    /// Whether it meets every constraint but the front's margin there.
    pub feasible: bool,
    /// Share of those scenarios in which it hunts.
    pub limit_cycle_rate: f64,
    /// Share of those scenarios in which it does not settle (or leaves the band again).
    pub unsettled_rate: f64,
}

/// The front on soaked scenarios: the search's episodes are too short to show slow hunting
/// and creep, so the objective they give understates what a margin costs. The best few
/// distinct rows of the sweep at each level of interest (the levels swept and the
/// experiment's own constraint relaxed by 1, 2 and 4 units), and the run's result, are scored
/// on the re-ranking's scenarios (its count and seed), every episode held on for the soak.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Soaked {
    /// Scenarios each row was scored on.
    pub scenarios: usize,
    /// The soak every episode was held on for, s.
    pub soak_s: f64,
    /// The seed the scenarios were drawn with.
    pub seed: u64,
    /// Every row scored, by the margin ascending.
    pub scored: Vec<SoakedPoint>,
    /// The front of the soaked objective against the margin: (row, objective, margin), by
    /// the margin ascending.
    pub curve: Vec<(usize, f64, f64)>,
    /// The knee's row (within the levels swept).
    pub knee: Option<usize>,
    /// Whether the constraint binds on the soaked scenarios.
    pub binding: bool,
    /// What relaxing the constraint by 1, 2 and 4 units buys there.
    pub relaxed: Vec<Relaxed>,
    /// The run's result (best.json's row), scored with them.
    pub result: Option<usize>,
    /// The experiment's own controller and the paper's on the same soaked scenarios.
    pub baselines: Vec<Marked>,
}

/// The best distinct rows of the sweep scored per level of interest on the soaked scenarios.
const SOAKED_PER_LEVEL: usize = 3;

/// The rows of `front`'s cloud worth soaking: at each level of interest, the
/// `SOAKED_PER_LEVEL` best (by the search's objective) that meet it and lie the re-ranking's
/// separation apart; with `result`. In row order.
fn worth_soaking(
    problem: &Problem<'_>,
    front: &Front,
    result: Option<usize>,
    separation: f64,
) -> anyhow::Result<Vec<usize>> {
    let q = front.quantities[1];
    let mut levels: Vec<f64> = front.levels.clone();
    if let Some(l) = front.constraint {
        levels.push(l);
        levels.extend(relaxations(q, l).iter().map(|r| r.1));
    }
    let rows = problem.rows()?;
    let unit = |row: usize| rows.get(row).map(|r| problem.space.unit(&r.values));
    let mut by_objective: Vec<&(usize, f64, f64)> = front.cloud.iter().collect();
    by_objective.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
    let mut chosen: Vec<usize> = result.into_iter().collect();
    for level in levels {
        let mut here: Vec<Vec<f64>> = vec![];
        for c in by_objective.iter().filter(|c| meets(q, c.2, level)) {
            let Some(u) = unit(c.0) else { continue };
            let apart = |v: &Vec<f64>| {
                u.iter()
                    .zip(v)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
                    > separation
            };
            if here.iter().all(apart) {
                here.push(u);
                if !chosen.contains(&c.0) {
                    chosen.push(c.0);
                }
                if here.len() == SOAKED_PER_LEVEL {
                    break;
                }
            }
        }
    }
    chosen.sort_unstable();
    Ok(chosen)
}

/// The front scored again on soaked scenarios (see [`Soaked`]), with the episodes it took.
pub(super) fn soak(
    problem: &Problem<'_>,
    front: &Front,
    result: Option<usize>,
    ok: &dyn Fn(&CandidateResult) -> bool,
) -> anyhow::Result<(Soaked, usize)> {
    let base = problem.experiment();
    let cfg = base.config.search.rerank.clone().unwrap_or_default();
    let picked = worth_soaking(problem, front, result, cfg.separation)?;
    let rows = problem.rows()?;
    let ctrls: Vec<_> = picked
        .iter()
        .filter_map(|&r| rows.get(r))
        .map(|r| problem.space.controller(&r.values))
        .collect();
    let soak_s = base.soak_for(&ctrls);
    let exp = &base.soaked(soak_s)?;
    let seed = seeds::seed(exp.config.seed, Stream::Rerank);
    let scenarios = draw_set(exp, seed, cfg.scenarios)?;
    let results = evaluate_many(problem.dist(), exp, &ctrls, &scenarios);
    let q = front.quantities[1];
    let mut scored: Vec<SoakedPoint> = picked
        .iter()
        .zip(&results)
        .filter_map(|(&row, r)| {
            let m = r.measured.as_ref()?;
            Some(SoakedPoint {
                row,
                objective: r.raw_objective,
                margin: finite(quantity(exp, r, q)?),
                feasible: ok(r),
                limit_cycle_rate: m.aggregate.limit_cycle_rate,
                unsettled_rate: m.aggregate.unsettled_rate,
            })
        })
        .collect();
    scored.sort_by(|a, b| a.margin.total_cmp(&b.margin).then(a.row.cmp(&b.row)));
    let two = [FrontQuantity::Objective, q];
    let cand: Vec<(usize, Vec<f64>)> = scored
        .iter()
        .filter(|p| p.feasible)
        .map(|p| (p.row, vec![p.objective, p.margin]))
        .collect();
    let points = front_points(&cand, &two);
    let curve = curve(&points, q);
    let swept = (base.config.search.pareto_levels.clone()).unwrap_or_else(|| q.default_levels());
    let (relaxed, binding) = price(&points, q, front.constraint);
    let marked = mark_baselines(problem, &front.quantities, ok, Some((exp, &scenarios)))?;
    let episodes = (ctrls.len() + marked.len()) * scenarios.len();
    Ok((
        Soaked {
            scenarios: scenarios.len(),
            soak_s,
            seed,
            knee: knee_within(&curve, &swept),
            scored,
            curve,
            binding,
            relaxed,
            result,
            baselines: marked,
        },
        episodes,
    ))
}
