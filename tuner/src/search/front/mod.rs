//! The front of the objective against a margin (`[search] pareto`): what each decibel (or
//! degree) of robustness costs.
//!
//! **The search** is a constraint sweep (the ε-constraint method): after the search, the
//! problem's objective is scored under the experiment's constraints with the front's margin
//! replaced by each level in turn (`pareto_levels`), and Nelder-Mead minimises it for
//! `pareto_iterations` iterations per level. The levels at or below the experiment's own
//! constraint run first, downwards, the first from the search's best row and each from the
//! previous level's optimum; then the levels above it, upwards, again from the best row. The
//! rows are ordinary rows of evaluations.csv (stage `front`), scored there under the
//! experiment's own constraints, on the search's scenarios, unraced, so `export`, `verify`
//! and `compare` take any of them by `--candidate ROW`; a resumed run replays them and scores
//! them again for their margins. Deterministic on any thread count, as every stage.
//!
//! **The front** is the non-dominated set of the sweep's rows over the listed quantities
//! (the objective minimised, margins maximised, effort and peak ΔP minimised), among the rows
//! that meet every constraint but the front's margin; its knee is the point of the front of
//! the objective against the margin, within the levels swept, farthest below the chord
//! between its ends (both axes scaled to their range).

use argmin::core::{Executor, State};
use serde::{Deserialize, Serialize};

use super::optimizers::{unit, Started};
use super::problem::{BudgetReached, Problem, ProblemRef, Row, Stage};
use crate::eval::{baselines, evaluate_many, CandidateResult};
use crate::experiment::search::FrontQuantity;
use crate::experiment::Experiment;
use crate::scenarios::Scenario;

pub mod soak;
use ehatune_objectives::{Constraints, Metric, Stat};
use soak::soak;
pub use soak::Soaked;

/// One row of the front.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrontPoint {
    /// Its row in evaluations.csv.
    pub row: usize,
    /// The front's quantities, in `[search] pareto`'s order (a margin with no limit, e.g.
    /// no phase crossover, is +∞ and written as 1e300).
    pub quantities: Vec<f64>,
}

/// What one relaxation of the experiment's constraint on the front's margin buys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Relaxed {
    /// By how much the constraint is relaxed, in the margin's unit.
    pub by: f64,
    /// The level it is relaxed to.
    pub level: f64,
    /// The best objective on the front at that level (`None`: no front point reaches it).
    pub objective: Option<f64>,
    /// Its row.
    pub row: Option<usize>,
}

/// A baseline controller's place beside the front (same scenarios).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marked {
    /// Its name (as in the report's baselines).
    pub name: String,
    /// Its quantities, in the front's order.
    pub quantities: Vec<f64>,
    /// Whether it meets every constraint but the front's margin.
    pub feasible: bool,
}

/// `pareto.json`: the front and what it says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Front {
    /// The quantities, in order.
    pub quantities: Vec<FrontQuantity>,
    /// The levels the sweep constrained the margin to, in the order they ran.
    pub levels: Vec<f64>,
    /// The experiment's own constraint on that margin (`None`: it sets none).
    pub constraint: Option<f64>,
    /// Rows the sweep evaluated.
    pub evaluated: usize,
    /// Every row the sweep evaluated that meets every constraint but the front's margin:
    /// (row, objective, margin), for the plot's cloud.
    pub cloud: Vec<(usize, f64, f64)>,
    /// The non-dominated rows over all the quantities, by the margin, ascending.
    pub points: Vec<FrontPoint>,
    /// The front of the objective against the margin alone (what the plot draws and the knee
    /// is found on): (row, objective, margin), by the margin ascending.
    #[serde(default)]
    pub curve: Vec<(usize, f64, f64)>,
    /// The knee's row.
    pub knee: Option<usize>,
    /// Whether the constraint binds: a front point below it has a lower objective than the
    /// best at it.
    pub binding: bool,
    /// What relaxing the constraint by 1, 2 and 4 units buys.
    pub relaxed: Vec<Relaxed>,
    /// The experiment's own controller and the paper's, on the same scenarios.
    pub baselines: Vec<Marked>,
    /// The front scored again on fresh scenarios held on for the soak (absent where the
    /// run has no scenarios to soak).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub soaked: Option<Soaked>,
}

/// The experiment's constraint on the front's quantity `q` (`None`: it sets none).
pub fn constraint_of(exp: &Experiment, q: FrontQuantity) -> Option<f64> {
    let a = &exp.config.analysis;
    match q {
        FrontQuantity::GainMarginDb => Some(a.min_gain_margin_db),
        FrontQuantity::PhaseMarginDeg => Some(a.min_phase_margin_deg),
        FrontQuantity::DiskGainMarginDb => a.min_disk_gain_margin_db,
        FrontQuantity::DiskPhaseMarginDeg => a.min_disk_phase_margin_deg,
        FrontQuantity::PeakDp => exp.config.objective.max_peak_dp_pa,
        FrontQuantity::Objective | FrontQuantity::Effort | FrontQuantity::Term(_) => None,
    }
}

/// The experiment's constraints with the front's quantity `q` held to `level` (a margin at
/// least it, the effort or peak ΔP at most it; `None`: not limited at all).
fn at_level(exp: &Experiment, q: FrontQuantity, level: Option<f64>) -> Constraints {
    let mut c = exp.constraints();
    let off = f64::NEG_INFINITY;
    match q {
        FrontQuantity::GainMarginDb => c.min_gain_margin_db = level.unwrap_or(off),
        FrontQuantity::PhaseMarginDeg => c.min_phase_margin_deg = level.unwrap_or(off),
        FrontQuantity::DiskGainMarginDb => c.min_disk_gain_margin_db = level,
        FrontQuantity::DiskPhaseMarginDeg => c.min_disk_phase_margin_deg = level,
        FrontQuantity::PeakDp => c.max_peak_dp_pa = level,
        FrontQuantity::Effort => c.max_control_effort_v2_s = level,
        FrontQuantity::Objective | FrontQuantity::Term(_) => {}
    }
    c
}

/// Whether value `x` of the front's quantity `q` meets `level` (a margin at least it, the
/// effort or peak ΔP at most it).
fn meets(q: FrontQuantity, x: f64, level: f64) -> bool {
    if q.maximised() {
        x >= level
    } else {
        x <= level
    }
}

/// The levels in the order the sweep runs them: first those the experiment's own constraint
/// `own` meets, from it outwards (relaxing it: a margin downwards, a limit upwards), then
/// the rest, tightening from `own` (all from the loosest when the experiment sets none).
fn order(levels: &[f64], own: Option<f64>, q: FrontQuantity) -> (Vec<f64>, Vec<f64>) {
    let mut l: Vec<f64> = levels.to_vec();
    l.sort_by(f64::total_cmp);
    l.dedup();
    if !q.maximised() {
        l.reverse();
    }
    // `l` runs from the loosest level to the tightest
    let relaxes = |x: f64| own.is_some_and(|o| meets(q, o, x));
    let relax: Vec<f64> = l.iter().rev().copied().filter(|&x| relaxes(x)).collect();
    let tighten: Vec<f64> = l.iter().copied().filter(|&x| !relaxes(x)).collect();
    (relax, tighten)
}

/// Runs the sweep on `problem` from `best` (the search's best row). Ends normally on the
/// budget; passes a stop up.
pub fn sweep(problem: &Problem<'_>, best: &Row) -> anyhow::Result<()> {
    let exp = problem.experiment();
    let s = &exp.config.search;
    let Some(qs) = &s.pareto else {
        return Ok(());
    };
    let q = qs[1];
    let levels = s
        .pareto_levels
        .clone()
        .unwrap_or_else(|| q.default_levels());
    let iterations = s.pareto_iterations.unwrap_or(DEFAULT_ITERATIONS);
    let (down, up) = order(&levels, constraint_of(exp, q), q);
    problem.set_stage(Stage::Front);
    let u_best = unit(&problem.space, &best.values);
    let result = (|| {
        for run in [down, up] {
            let mut u = u_best.clone();
            for level in run {
                let constraints = at_level(exp, q, Some(level));
                problem.set_level(Some(constraints));
                if let Some(d) = design_start(problem, q, level, &u, &constraints)? {
                    u = d;
                }
                let r = Executor::new(ProblemRef(problem), Started::new(&u)?)
                    .configure(|st| st.max_iters(iterations))
                    .run();
                match r {
                    Ok(res) => {
                        if let Some(p) = res.state().get_best_param() {
                            u.clone_from(p);
                        }
                    }
                    Err(e) if e.is::<BudgetReached>() => return Ok(()),
                    Err(e) => return Err(e),
                }
            }
        }
        Ok(())
    })();
    problem.set_level(None);
    result
}

/// Where the sweep starts at `level`: the best row of the search so far (by the sketch its
/// evaluations.csv line keeps: met every scenario, its raw objective, worst GM and PM) that
/// meets the level and the experiment's other margin, when it scores lower there than `from`
/// (the previous level's optimum, scored under this level from its result); `None`: stay at
/// `from`. A sweep walking only from one optimum misses a region of the space it does not
/// lead to. Only for GM and PM (the sketch holds no disk margin).
fn design_start(
    problem: &Problem<'_>,
    q: FrontQuantity,
    level: f64,
    from: &[f64],
    constraints: &Constraints,
) -> anyhow::Result<Option<Vec<f64>>> {
    let exp = problem.experiment();
    let super::Scorer::Scenarios(s) = &problem.scorer else {
        return Ok(None);
    };
    let full = s.set.len();
    let a = &exp.config.analysis;
    let meets = |k: &super::Sketch| {
        let gm = |min: f64| k.gain_margin_db.is_none_or(|g| g >= min);
        let pm = |min: f64| k.phase_margin_deg.is_some_and(|p| p >= min);
        match q {
            FrontQuantity::GainMarginDb => gm(level) && pm(a.min_phase_margin_deg),
            FrontQuantity::PhaseMarginDeg => pm(level) && gm(a.min_gain_margin_db),
            _ => false,
        }
    };
    let rows = problem.rows()?;
    let sketches = problem.sketches()?;
    let Some((i, k)) = sketches
        .iter()
        .enumerate()
        .filter_map(|(i, k)| k.map(|k| (i, k)))
        .filter(|(_, k)| k.scenarios == full && meets(k))
        .min_by(|a, b| a.1.raw_objective.total_cmp(&b.1.raw_objective))
    else {
        return Ok(None);
    };
    let here = problem.space.values(from);
    let front = problem.front_rows()?;
    let from_cost = front
        .iter()
        .find(|(r, _)| rows.get(*r).is_some_and(|row| row.values == here))
        .map_or(f64::INFINITY, |(_, r)| problem.rescored(r, constraints));
    Ok((k.raw_objective < from_cost).then(|| unit(&problem.space, &rows[i].values)))
}

/// Nelder-Mead iterations per level by default.
pub const DEFAULT_ITERATIONS: u64 = 30;

/// A candidate's value of `q` on `exp` (margins: +∞ where infinite; a term's metric at its
/// term's statistic, the mean where no term names it; `None`: not measured).
pub fn quantity(exp: &Experiment, r: &CandidateResult, q: FrontQuantity) -> Option<f64> {
    let m = r.measured.as_ref()?;
    let inf = |v: Option<f64>| v.unwrap_or(f64::INFINITY);
    Some(match q {
        FrontQuantity::Objective => r.raw_objective,
        FrontQuantity::GainMarginDb => inf(m.min_gain_margin_db),
        FrontQuantity::PhaseMarginDeg => m.min_phase_margin_deg.unwrap_or(-180.0),
        FrontQuantity::DiskGainMarginDb => inf(m.margins.summary().disk_gain_margin_db),
        FrontQuantity::DiskPhaseMarginDeg => m
            .margins
            .summary()
            .disk_phase_margin_deg
            .unwrap_or(f64::NEG_INFINITY),
        FrontQuantity::Effort => m.aggregate.stat(Metric::ControlEffort, Stat::Mean),
        FrontQuantity::PeakDp => m.aggregate.stat(Metric::PeakDp, Stat::Worst),
        FrontQuantity::Term(t) => {
            let terms = &exp.config.objective.terms;
            let stat = (terms.iter().find(|x| x.metric == t)).map_or(Stat::Mean, |x| x.stat);
            m.aggregate.value(t, stat)
        }
    })
}

/// Whether `a` dominates `b` (at least as good in every quantity, better in one).
fn dominates(a: &[f64], b: &[f64], qs: &[FrontQuantity]) -> bool {
    let better = |x: f64, y: f64, q: FrontQuantity| if q.maximised() { x > y } else { x < y };
    let mut strictly = false;
    for ((&x, &y), &q) in a.iter().zip(b).zip(qs) {
        if better(y, x, q) {
            return false;
        }
        strictly |= better(x, y, q);
    }
    strictly
}

/// The indices of the non-dominated points of `pts` (each its quantities), in input order; of
/// equal points the first.
pub fn non_dominated(pts: &[Vec<f64>], qs: &[FrontQuantity]) -> Vec<usize> {
    (0..pts.len())
        .filter(|&i| {
            !pts.iter()
                .enumerate()
                .any(|(j, p)| dominates(p, &pts[i], qs) || (j < i && p == &pts[i]))
        })
        .collect()
}

/// The knee of a 2-D front (x = margin, y = objective, sorted by x): the point farthest from
/// the chord between the ends, both axes scaled to their range.
pub fn knee(xy: &[(f64, f64)]) -> Option<usize> {
    if xy.len() < 3 {
        return None;
    }
    let (x0, y0) = xy[0];
    let (x1, y1) = xy[xy.len() - 1];
    let (sx, sy) = ((x1 - x0).abs().max(1e-12), (y1 - y0).abs().max(1e-12));
    let (dx, dy) = ((x1 - x0) / sx, (y1 - y0) / sy);
    let len = (dx * dx + dy * dy).sqrt();
    (1..xy.len() - 1)
        .map(|i| {
            let (px, py) = ((xy[i].0 - x0) / sx, (xy[i].1 - y0) / sy);
            // below the chord (a lower objective than the chord at that margin) is positive
            (
                i,
                (px * dy - py * dx) / len * if dx >= 0.0 { 1.0 } else { -1.0 },
            )
        })
        .filter(|p| p.1 > 0.0)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// The 2-D front of `points` (sorted by the front's quantity `q`): a point stays when no
/// point that meets its value of `q` has a lower objective. (row, objective, quantity), by
/// the quantity ascending.
fn curve(points: &[FrontPoint], q: FrontQuantity) -> Vec<(usize, f64, f64)> {
    let mut out = vec![];
    let mut low = f64::INFINITY;
    let mut keep = |p: &FrontPoint| {
        if p.quantities[0] < low {
            low = p.quantities[0];
            out.push((p.row, p.quantities[0], p.quantities[1]));
        }
    };
    if q.maximised() {
        points.iter().rev().for_each(&mut keep);
        out.reverse();
    } else {
        points.iter().for_each(&mut keep);
    }
    out
}

/// The levels worth asking about when the constraint `own` on `q` is relaxed, each with by
/// how much, in the quantity's unit: a margin by 1, 2 and 4 dB (5, 10, 20°), a limit by 10,
/// 20 and 40 %.
fn relaxations(q: FrontQuantity, own: f64) -> [(f64, f64); 3] {
    let by = match q {
        FrontQuantity::PhaseMarginDeg | FrontQuantity::DiskPhaseMarginDeg => [5.0, 10.0, 20.0],
        FrontQuantity::PeakDp | FrontQuantity::Effort => [0.1, 0.2, 0.4].map(|f| f * own.abs()),
        _ => [1.0, 2.0, 4.0],
    };
    by.map(|b| (b, if q.maximised() { own - b } else { own + b }))
}

/// The front of `problem`'s sweep (`None` without `[search] pareto`), with the baselines
/// scored on the search's scenarios, and the front again on soaked scenarios with the run's
/// result (`result`, best.json's row) among its rows; with the episodes that took.
pub fn summarise(
    problem: &Problem<'_>,
    result: Option<usize>,
) -> anyhow::Result<Option<(Front, usize)>> {
    let exp = problem.experiment();
    let s = &exp.config.search;
    let Some(qs) = &s.pareto else {
        return Ok(None);
    };
    let q = qs[1];
    let others = at_level(exp, q, None);
    let ok = |r: &CandidateResult| {
        r.measured.as_ref().is_some_and(|m| {
            others
                .violations(&m.margins.per_region(), &m.aggregate)
                .feasible()
        })
    };
    let rows = problem.front_rows()?;
    let mut cloud = vec![];
    let mut cand: Vec<(usize, Vec<f64>)> = vec![];
    for (row, r) in &rows {
        if !ok(r) {
            continue;
        }
        let Some(v) = qs
            .iter()
            .map(|&k| quantity(exp, r, k))
            .collect::<Option<Vec<f64>>>()
        else {
            continue;
        };
        let v: Vec<f64> = v.into_iter().map(finite).collect();
        cloud.push((*row, v[0], v[1]));
        cand.push((*row, v));
    }
    let points = front_points(&cand, qs);
    let curve = curve(&points, q);
    let swept = s
        .pareto_levels
        .clone()
        .unwrap_or_else(|| q.default_levels());
    let knee = knee_within(&curve, &swept);
    let own = constraint_of(exp, q);
    let (relaxed, binding) = price(&points, q, own);
    let marked = mark_baselines(problem, qs, &ok, None)?;
    let (down, up) = order(&swept, own, q);
    let mut front = Front {
        quantities: qs.clone(),
        levels: down.into_iter().chain(up).collect(),
        constraint: own,
        evaluated: rows.len(),
        cloud,
        points,
        curve,
        knee,
        binding,
        relaxed,
        baselines: marked,
        soaked: None,
    };
    let mut episodes = 0;
    if let super::Scorer::Scenarios(_) = &problem.scorer {
        let (soaked, n) = soak(problem, &front, result, &ok)?;
        front.soaked = Some(soaked);
        episodes = n;
    }
    Ok(Some((front, episodes)))
}

/// The non-dominated points of `cand` (row, quantities) over `qs`, by the margin ascending.
fn front_points(cand: &[(usize, Vec<f64>)], qs: &[FrontQuantity]) -> Vec<FrontPoint> {
    let vals: Vec<Vec<f64>> = cand.iter().map(|c| c.1.clone()).collect();
    let mut points: Vec<FrontPoint> = non_dominated(&vals, qs)
        .into_iter()
        .map(|i| FrontPoint {
            row: cand[i].0,
            quantities: cand[i].1.clone(),
        })
        .collect();
    points.sort_by(|a, b| {
        a.quantities[1]
            .total_cmp(&b.quantities[1])
            .then(a.row.cmp(&b.row))
    });
    points
}

/// The knee of `curve` within the levels swept: beyond them the front's ends are whatever
/// the sweep passed on its way (a cliff there would pull the chord, and the knee, to the end).
fn knee_within(curve: &[(usize, f64, f64)], swept: &[f64]) -> Option<usize> {
    let (lo, hi) = swept
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    let inside: Vec<&(usize, f64, f64)> = curve.iter().filter(|c| c.2 >= lo && c.2 <= hi).collect();
    let xy: Vec<(f64, f64)> = inside.iter().map(|c| (c.2, c.1)).collect();
    knee(&xy).map(|i| inside[i].0)
}

/// What relaxing the experiment's constraint `own` on margin `q` buys on the front `points`
/// (objective first, the margin second), and whether the constraint binds: a point below it
/// scores lower than the best at it.
fn price(points: &[FrontPoint], q: FrontQuantity, own: Option<f64>) -> (Vec<Relaxed>, bool) {
    let best_at = |level: f64| {
        points
            .iter()
            .filter(|p| meets(q, p.quantities[1], level))
            .min_by(|a, b| a.quantities[0].total_cmp(&b.quantities[0]))
    };
    let relaxed: Vec<Relaxed> = match own {
        Some(l) => relaxations(q, l)
            .into_iter()
            .map(|(by, level)| {
                let p = best_at(level);
                Relaxed {
                    by,
                    level,
                    objective: p.map(|p| p.quantities[0]),
                    row: p.map(|p| p.row),
                }
            })
            .collect(),
        None => vec![],
    };
    let binding = own.is_some_and(|l| {
        let at = best_at(l).map_or(f64::INFINITY, |p| p.quantities[0]);
        points
            .iter()
            .any(|p| !meets(q, p.quantities[1], l) && p.quantities[0] < at)
    });
    (relaxed, binding)
}

/// `pareto.csv`: `row`, the free parameters (SI), then each quantity; one line per front
/// point, by the margin ascending.
pub fn csv(front: &Front, space: &super::SearchSpace, rows: &[Row]) -> String {
    let mut out = String::from("row");
    for n in &space.names {
        out.push(',');
        out.push_str(n);
    }
    for q in &front.quantities {
        out.push(',');
        out.push_str(q.name());
    }
    out.push('\n');
    for p in &front.points {
        out.push_str(&p.row.to_string());
        if let Some(r) = rows.get(p.row) {
            for v in &r.values {
                out.push(',');
                out.push_str(&v.to_string());
            }
        }
        for v in &p.quantities {
            out.push(',');
            out.push_str(&v.to_string());
        }
        out.push('\n');
    }
    out
}

/// +∞ and −∞ as ±1e300 (JSON has no infinity).
fn finite(v: f64) -> f64 {
    v.clamp(-1e300, 1e300)
}

/// The experiment's own controller and the paper's on the search's scenarios (or on `on`:
/// an experiment and its scenarios).
fn mark_baselines(
    problem: &Problem<'_>,
    qs: &[FrontQuantity],
    ok: &dyn Fn(&CandidateResult) -> bool,
    on: Option<(&Experiment, &[Scenario])>,
) -> anyhow::Result<Vec<Marked>> {
    let super::Scorer::Scenarios(s) = &problem.scorer else {
        return Ok(vec![]);
    };
    let (exp, set) = on.unwrap_or((problem.experiment(), &s.set));
    let base = baselines(exp);
    let ctrls: Vec<_> = base.iter().map(|b| b.1.clone()).collect();
    let results = evaluate_many(problem.dist(), exp, &ctrls, set);
    Ok(base
        .iter()
        .zip(&results)
        .filter_map(|((name, _), r)| {
            let v: Option<Vec<f64>> = (qs.iter())
                .map(|&k| quantity(exp, r, k).map(finite))
                .collect();
            Some(Marked {
                name: (*name).to_owned(),
                quantities: v?,
                feasible: ok(r),
            })
        })
        .collect())
}

#[cfg(test)]
mod tests;
