//! The polish (`search.rerank.polish`): when no re-ranked row meets the `[verify]`
//! requirements on the soak, a compass search around the re-ranking's winner on the same
//! soaked scenarios, with the requirements as constraints.
//!
//! The search's episodes are short, so the rows it ranks first can all hunt slowly (an
//! integral a little too strong for the softest plant of the box); the re-ranking can only
//! choose among them. A step or two down in the integral gain, or across in its threshold,
//! often stops the hunting at a small cost in settling, and only soaked episodes show it.

use std::collections::BTreeMap;

use crate::eval::{evaluate_many, CandidateResult};
use crate::experiment::Experiment;
use crate::runfolder::best::Polish;
use crate::scenarios::Scenario;
use crate::search::{Problem, Row};

/// The first step on the search cube (a fraction of every parameter's range, on its scale).
const FIRST_STEP: f64 = 0.08;
/// The step below which the search ends.
const LAST_STEP: f64 = 0.005;
/// Objective added per unit of rate above the aim: a requirement outweighs any settling
/// time the objective can give.
const RATE_PENALTY: f64 = 1.0e3;

/// What the polish found: its report and the episodes it ran.
pub(super) struct Polished {
    pub report: Polish,
    pub episodes: usize,
}

/// The requirements' rates, the aim, and the cost of a result against them.
#[derive(Clone, Copy)]
pub(super) struct Requirements {
    allowed: (f64, f64),
    aim: (f64, f64),
    /// `[verify] confidence`.
    confidence: f64,
    /// Whether a rate meets the aim only when the upper end of its interval (at
    /// `confidence`, over the scenarios it was measured on) is within what is allowed too:
    /// what `verify` calls a pass on those scenarios. Set on a confirmation's scenarios,
    /// where a rate just under half the allowed one is a few episodes, and the compass
    /// search, choosing among many, finds the candidates those few happen to spare.
    bounded: bool,
}

impl Requirements {
    /// The aim for what `[verify]` allows: half of each rate.
    pub(super) fn new(allowed: (f64, f64), confidence: f64) -> Self {
        Requirements {
            allowed,
            aim: (0.5 * allowed.0, 0.5 * allowed.1),
            confidence,
            bounded: false,
        }
    }

    /// The same, with every rate's interval within what is allowed as well.
    pub(super) fn bounded(self) -> Self {
        Requirements {
            bounded: true,
            ..self
        }
    }

    pub(super) fn rates(r: &CandidateResult) -> (f64, f64) {
        r.measured.as_ref().map_or((0.0, 0.0), |m| {
            (m.aggregate.limit_cycle_rate, m.aggregate.unsettled_rate)
        })
    }

    /// How far `r`'s rates are above the aim (0 within it).
    fn excess(&self, r: &CandidateResult) -> f64 {
        let n = r.measured.as_ref().map_or(0, |m| m.aggregate.scenarios);
        self.excess_of(Self::rates(r), n)
    }

    /// How far the rates `(limit cycles, unsettled)` measured on `n` scenarios are above
    /// the aim.
    fn excess_of(&self, (lc, un): (f64, f64), n: usize) -> f64 {
        let mut excess = (lc - self.aim.0).max(0.0) + (un - self.aim.1).max(0.0);
        if self.bounded {
            // (a requirement of 0 no finite count can show: its point rate is the aim)
            for (rate, allowed) in [(lc, self.allowed.0), (un, self.allowed.1)] {
                if allowed > 0.0 && n > 0 {
                    let k = (rate * n as f64).round() as usize;
                    let high = crate::stats::wilson(k, n, self.confidence).1;
                    excess += (high - allowed).max(0.0);
                }
            }
        }
        excess
    }

    /// The objective, feasibility first, plus the rates' excess over the aim.
    fn cost(&self, r: &CandidateResult) -> (bool, f64) {
        (r.feasible, r.objective + RATE_PENALTY * self.excess(r))
    }

    /// Whether `r` is feasible with its rates within the aim.
    pub(super) fn within_aim(&self, r: &CandidateResult) -> bool {
        r.feasible && self.excess(r) == 0.0
    }

    fn met(&self, r: &CandidateResult) -> bool {
        let (lc, un) = Self::rates(r);
        r.feasible && lc <= self.allowed.0 && un <= self.allowed.1
    }
}

/// Fresh scenarios the result is confirmed on, per scenario the compass search ran on.
pub const CONFIRM_FACTOR: usize = 4;

/// A compass search from `start` on `scenarios` of the soaked `exp`, at most `budget`
/// candidates (and half as many more after a confirmation that misses): every parameter one step up and down, as one batch; the best of them if it is
/// better, else half the step. `allowed` holds the limit-cycle and unsettled rates
/// `[verify]` allows; the search aims at half of each.
///
/// A compass search that meets the aim ends at the edge of the hunting region, which a few
/// scenarios place too far out: its result is confirmed on [`CONFIRM_FACTOR`] times as many
/// more (the next indices of `seed`'s stream), and where it misses the aim over them all, or
/// the upper end of a rate's interval there is above what is allowed, the search goes on
/// from there, on them all, for half the budget again, aiming at both.
pub(super) fn polish(
    problem: &Problem<'_>,
    exp: &Experiment,
    (seed, scenarios, confirm): (u64, &[Scenario], bool),
    start: &Row,
    req: Requirements,
    budget: usize,
) -> anyhow::Result<Polished> {
    let space = &problem.space;
    let score = |pts: &[Vec<f64>], set: &[Scenario]| -> Vec<CandidateResult> {
        let ctrls: Vec<_> = pts.iter().map(|u| space.decode(u)).collect();
        evaluate_many(problem.dist(), exp, &ctrls, set)
    };
    let mut set = scenarios.to_vec();
    let mut x = space.unit(&start.values);
    let mut best = score(std::slice::from_ref(&x), &set).remove(0);
    let (mut evaluations, mut episodes) = (1, set.len());
    let compass = |req: Requirements,
                   x: &mut Vec<f64>,
                   best: &mut CandidateResult,
                   set: &[Scenario],
                   first: f64,
                   budget: usize| {
        let mut step = first;
        let mut used = 0;
        // (like the re-ranking, not cut short by a stop: its result must not depend on when)
        while step >= LAST_STEP && used < budget {
            let mut pts = neighbours(x, step);
            pts.truncate(budget - used);
            let results = score(&pts, set);
            used += pts.len();
            let mut moved = false;
            for (p, r) in pts.into_iter().zip(results) {
                if crate::eval::rank(req.cost(&r), req.cost(best)) == std::cmp::Ordering::Less {
                    (*x, *best, moved) = (p, r, true);
                }
            }
            if !moved {
                step *= 0.5;
            }
        }
        used
    };
    let used = compass(
        req,
        &mut x,
        &mut best,
        &set,
        FIRST_STEP,
        budget.saturating_sub(1),
    );
    evaluations += used;
    episodes += used * set.len();
    let (mut confirmed_on, mut bounded) = (None, req.bounded);
    if confirm && req.met(&best) {
        // (the same candidate on more scenarios: not one more evaluation)
        (set, best) = confirmation(problem, exp, seed, &set, &space.decode(&x))?;
        episodes += set.len();
        confirmed_on = Some(set.len());
        let strict = req.bounded();
        bounded = true;
        if !strict.within_aim(&best) {
            let used = compass(
                strict,
                &mut x,
                &mut best,
                &set,
                0.5 * FIRST_STEP,
                budget / 2,
            );
            evaluations += used;
            episodes += used * set.len();
        }
    }
    let values = space.values(&x);
    let (limit_cycle_rate, unsettled_rate) = Requirements::rates(&best);
    let parameters: BTreeMap<String, f64> = space
        .names
        .iter()
        .cloned()
        .zip(values.iter().copied())
        .collect();
    Ok(Polished {
        report: Polish {
            start: start.index,
            evaluations,
            aim: req.aim,
            bounded,
            parameters,
            rerank_objective: best.objective,
            feasible: best.feasible,
            limit_cycle_rate,
            unsettled_rate,
            taken: req.met(&best),
            confirmed_on,
        },
        episodes,
    })
}

/// `set` and [`CONFIRM_FACTOR`] times as many fresh scenarios after it (the next indices of
/// `seed`'s stream), with `ctrl` scored on them all.
pub(super) fn confirmation(
    problem: &Problem<'_>,
    exp: &Experiment,
    seed: u64,
    set: &[Scenario],
    ctrl: &ehatune_sim::prelude::ControllerConfig,
) -> anyhow::Result<(Vec<Scenario>, CandidateResult)> {
    let n = set.len();
    let mut all = set.to_vec();
    all.extend(crate::scenarios::draw_range(
        exp,
        seed,
        n..n + CONFIRM_FACTOR * n,
    )?);
    let r = evaluate_many(problem.dist(), exp, std::slice::from_ref(ctrl), &all).remove(0);
    Ok((all, r))
}

/// The points one `step` up and down along each axis of the unit cube from `x`, clamped into
/// it; those that clamping leaves at `x` are left out.
fn neighbours(x: &[f64], step: f64) -> Vec<Vec<f64>> {
    let mut pts = vec![];
    for i in 0..x.len() {
        for s in [-step, step] {
            let mut p = x.to_vec();
            p[i] = (x[i] + s).clamp(0.0, 1.0);
            if p[i] != x[i] {
                pts.push(p);
            }
        }
    }
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step along every axis, up and down, kept inside the cube; none at a clamped edge.
    #[test]
    fn a_bounded_aim_also_wants_each_rate_s_interval_within_what_is_allowed() {
        let req = Requirements::new((0.01, 0.01), 0.95);
        // 3 of 640 unsettled: under half the 1 % allowed, its interval reaching 1.4 %
        let three = (0.0, 3.0 / 640.0);
        assert_eq!(req.excess_of(three, 640), 0.0);
        let high = crate::stats::wilson(3, 640, 0.95).1;
        assert!(high > 0.01);
        let bounded = req.bounded();
        assert!((bounded.excess_of(three, 640) - (high - 0.01)).abs() < 1e-15);
        // none of 640: the interval ends at 0.6 %, within the 1 %
        assert_eq!(bounded.excess_of((0.0, 0.0), 640), 0.0);
        // none of 128 cannot show 1 %: the bound still asks for more
        assert!(bounded.excess_of((0.0, 0.0), 128) > 0.0);
        // a rate above half of what is allowed is an excess either way
        assert!(req.excess_of((0.0, 0.006), 4096) > 0.0);
        // an allowed rate of 0 keeps its point aim, which no bound could reach
        let zero = Requirements::new((0.0, 0.01), 0.95).bounded();
        assert_eq!(zero.excess_of((0.0, 0.0), 640), 0.0);
    }

    #[test]
    fn the_neighbours_step_along_every_axis_inside_the_cube() {
        let pts = neighbours(&[0.5, 1.0, 0.0], 0.1);
        assert_eq!(
            pts,
            vec![
                vec![0.4, 1.0, 0.0],
                vec![0.6, 1.0, 0.0],
                vec![0.5, 0.9, 0.0],
                vec![0.5, 1.0, 0.1],
            ]
        );
    }
}
