//! The worst-case search: a compass (pattern) search that maximises one episode's figure over
//! the continuous scenario keys, within their ranges, from a Monte Carlo scenario.
//!
//! From the start point u ∈ [0, 1]^d (each key's fraction of its range) it probes u ± h along
//! every axis (clamped to the box), all 2d probes of a round in parallel and compared in order,
//! moves to the best that improves, and halves h when none does, from h = ¼ down to 1/64 of
//! every range. Deterministic; a local search, so it starts from the worst Monte Carlo
//! scenarios (the global exploration), and reports how far it got beyond them. Several
//! searches step side by side, one batch a round, each on the path it would take alone.

use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::path::Path;

use anyhow::Context as _;
use ehatune_objectives::EpisodeMetrics;
use rayon::prelude::*;

use super::{fraction, Ctx};
use crate::experiment::Experiment;
use crate::runfolder::verify::{WorstCase, WorstTarget};
use crate::scenarios::{self, Scenario};
use crate::simulate::{simulate_scenario, write_trace};

/// A batch of (search, point in [0, 1]^d) → their values, in order.
pub type BatchFn<'a> = dyn Fn(&[(usize, Vec<f64>)]) -> anyhow::Result<Vec<f64>> + 'a;

/// One compass search's state: where it is, its value, its step and its evaluations.
struct Search {
    x: Vec<f64>,
    fx: f64,
    h: f64,
    evals: usize,
}

impl Search {
    fn running(&self) -> bool {
        self.h >= 1.0 / 64.0 - 1e-12 && !self.x.is_empty()
    }

    /// The round's probes: x ± h along every axis, clamped, without x itself.
    fn probes(&self) -> Vec<Vec<f64>> {
        (0..self.x.len())
            .flat_map(|i| [-1.0, 1.0].map(|s| (i, s)))
            .map(|(i, s)| {
                let mut p = self.x.clone();
                p[i] = (p[i] + s * self.h).clamp(0.0, 1.0);
                p
            })
            .filter(|p| *p != self.x)
            .collect()
    }

    /// Moves to the best probe that improves (the first of equals), or halves the step.
    fn step(&mut self, mut probes: Vec<Vec<f64>>, values: &[f64]) {
        self.evals += probes.len();
        let best = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)));
        match best {
            Some((i, &v)) if v > self.fx => {
                self.x = probes.swap_remove(i);
                self.fx = v;
            }
            _ => self.h /= 2.0,
        }
    }
}

/// The best point found, its value and the number of evaluations of each search maximising
/// `f` from its start `(x0, f(x0))`. The searches step side by side: every round's probes of
/// all the searches still running are one batch (each search takes the path it would alone).
pub fn compass_searches(
    f: &BatchFn<'_>,
    starts: Vec<(Vec<f64>, f64)>,
) -> anyhow::Result<Vec<(Vec<f64>, f64, usize)>> {
    let mut searches: Vec<Search> = starts
        .into_iter()
        .map(|(x, fx)| Search {
            x,
            fx,
            h: 0.25,
            evals: 0,
        })
        .collect();
    loop {
        let round: Vec<(usize, Vec<Vec<f64>>)> = searches
            .iter()
            .enumerate()
            .filter(|(_, s)| s.running())
            .map(|(k, s)| (k, s.probes()))
            .collect();
        if round.is_empty() {
            break;
        }
        let batch: Vec<(usize, Vec<f64>)> = round
            .iter()
            .flat_map(|(k, ps)| ps.iter().map(|p| (*k, p.clone())))
            .collect();
        let values = f(&batch)?;
        let mut at = 0;
        for (k, probes) in round {
            let n = probes.len();
            searches[k].step(probes, &values[at..at + n]);
            at += n;
        }
    }
    Ok(searches.into_iter().map(|s| (s.x, s.fx, s.evals)).collect())
}

/// One worst-case search: what it maximises, from which Monte Carlo scenario, over which of
/// its draws (the continuous ones, by position).
struct WorstStart<'s> {
    target: WorstTarget,
    scenario: &'s Scenario,
    continuous: Vec<usize>,
}

impl WorstStart<'_> {
    /// The start's scenario with its continuous draws at `u` (fractions of their ranges).
    fn at(&self, exp: &Experiment, u: &[f64]) -> anyhow::Result<Scenario> {
        let vary = &exp.config.scenarios.vary;
        let mut draws = self.scenario.draws.clone();
        for (&j, &uj) in self.continuous.iter().zip(u) {
            let d = &vary[&draws[j].0];
            draws[j].1 = d.at(uj);
        }
        Ok(scenarios::with_values(
            exp,
            draws,
            self.scenario.setup.noise_seed,
            self.scenario.index,
        )?)
    }
}

/// The worst scenario for each target: compass searches from the `starts` worst Monte Carlo
/// scenarios over the continuous keys, all of them side by side (one batch of episodes a
/// round); each target's worst is replayed into `worst-<target>.csv`.
pub(super) fn worst_cases(
    cx: &Ctx<'_>,
    set: &[Scenario],
    mc: &[EpisodeMetrics],
    starts: usize,
    out: &Path,
) -> anyhow::Result<Vec<WorstCase>> {
    let vary = &cx.exp.config.scenarios.vary;
    let mut plan = Vec::new();
    let mut from = Vec::new();
    let mut mc_worst = Vec::new();
    for target in WorstTarget::ALL {
        let mut order: Vec<(usize, f64)> = mc
            .iter()
            .enumerate()
            .map(|(i, m)| (i, cx.target(target, m)))
            .collect();
        order.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        mc_worst.push(order.first().map_or(0.0, |x| x.1));
        for &(i, f0) in order.iter().take(starts.max(1)) {
            let scenario = &set[i];
            let continuous: Vec<usize> = scenario
                .draws
                .iter()
                .enumerate()
                .filter(|(_, (k, _))| vary.get(k).is_some_and(|d| !d.is_choice()))
                .map(|(j, _)| j)
                .collect();
            let u0 = continuous
                .iter()
                .map(|&j| fraction(&vary[&scenario.draws[j].0], &scenario.draws[j].1))
                .collect();
            plan.push(WorstStart {
                target,
                scenario,
                continuous,
            });
            from.push((u0, f0));
        }
    }
    // a probe met before (by a search from the same scenario, or a step back) is not run again
    let met = RefCell::new(HashMap::<(usize, Vec<u64>), EpisodeMetrics>::new());
    let f = |batch: &[(usize, Vec<f64>)]| -> anyhow::Result<Vec<f64>> {
        let keys: Vec<(usize, Vec<u64>)> = batch
            .iter()
            .map(|(k, u)| {
                (
                    plan[*k].scenario.index,
                    u.iter().map(|x| x.to_bits()).collect(),
                )
            })
            .collect();
        let fresh: Vec<usize> = {
            let met = met.borrow();
            let mut seen = HashSet::new();
            (0..batch.len())
                .filter(|&i| !met.contains_key(&keys[i]) && seen.insert(&keys[i]))
                .collect()
        };
        let scenarios = fresh
            .par_iter()
            .map(|&i| plan[batch[i].0].at(cx.exp, &batch[i].1))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut met = met.borrow_mut();
        for (&i, m) in fresh.iter().zip(cx.run(&scenarios)?) {
            met.insert(keys[i].clone(), m);
        }
        Ok(batch
            .iter()
            .zip(&keys)
            .map(|((k, _), key)| cx.target(plan[*k].target, &met[key]))
            .collect())
    };
    let found = compass_searches(&f, from)?;
    let exp = cx.exp.clone().with_controller(cx.ctrl.clone())?;
    // each target's worst, replayed as a trace (the three side by side)
    let cases = WorstTarget::ALL
        .into_par_iter()
        .zip(mc_worst)
        .map(|(target, monte_carlo_worst)| -> anyhow::Result<WorstCase> {
            let mut best: Option<(f64, Scenario)> = None;
            let mut episodes = 0;
            for (start, (u, v, n)) in plan.iter().zip(&found) {
                if start.target != target {
                    continue;
                }
                episodes += n;
                if best.as_ref().is_none_or(|b| *v > b.0) {
                    best = Some((*v, start.at(cx.exp, u)?));
                }
            }
            let (value, sc) = best.context("no Monte Carlo scenario to start from")?;
            let (_, samples) = simulate_scenario(&exp, &sc);
            let trace = format!("worst-{target}.csv");
            if cx.ctx.writes() {
                write_trace(&out.join(&trace), &samples)?;
            }
            Ok(WorstCase {
                target,
                value,
                monte_carlo_worst,
                values: sc
                    .draws
                    .iter()
                    .map(|(k, v)| (k.clone(), v.to_string()))
                    .collect(),
                episodes,
                trace,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(cases)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Search 0 climbs a monotone function, search 1 an interior peak.
    fn value(k: usize, p: &[f64]) -> f64 {
        match k {
            0 => p[0] - p[1],
            _ => -((p[0] - 0.3).powi(2) + (p[1] - 0.8).powi(2)),
        }
    }

    #[test]
    fn finds_the_corner_of_a_monotone_function_and_an_interior_peak() {
        let f = |ps: &[(usize, Vec<f64>)]| -> anyhow::Result<Vec<f64>> {
            Ok(ps.iter().map(|(k, p)| value(*k, p)).collect())
        };
        let found = compass_searches(&f, vec![(vec![0.5, 0.5], 0.0), (vec![0.5, 0.5], -0.13)])
            .expect("search");
        assert_eq!(found[0].0, vec![1.0, 0.0]);
        assert_eq!(found[0].1, 1.0);
        let (x, _, n) = &found[1];
        assert!(
            (x[0] - 0.3).abs() <= 1.0 / 64.0 && (x[1] - 0.8).abs() <= 1.0 / 64.0,
            "{x:?}"
        );
        assert!(*n < 200, "{n}");
    }

    #[test]
    fn searches_side_by_side_take_the_paths_they_take_alone() {
        let batches = std::cell::RefCell::new(Vec::new());
        let f = |ps: &[(usize, Vec<f64>)]| -> anyhow::Result<Vec<f64>> {
            batches.borrow_mut().push(ps.len());
            Ok(ps.iter().map(|(k, p)| value(*k, p)).collect())
        };
        let starts = vec![(vec![0.5, 0.5], 0.0), (vec![0.1, 0.9], -0.05)];
        let together = compass_searches(&f, starts.clone()).expect("together");
        let rounds_together = batches.borrow().len();
        let mut rounds_alone = Vec::new();
        for (k, start) in starts.into_iter().enumerate() {
            // alone: search k's function under index 0
            let calls = std::cell::Cell::new(0);
            let g = |ps: &[(usize, Vec<f64>)]| -> anyhow::Result<Vec<f64>> {
                calls.set(calls.get() + 1);
                Ok(ps.iter().map(|(_, p)| value(k, p)).collect())
            };
            let alone = compass_searches(&g, vec![start]).expect("alone");
            assert_eq!(alone[0], together[k], "search {k}");
            rounds_alone.push(calls.get());
        }
        // one batch a round of the longest search, the first ones holding both searches' probes
        assert_eq!(Some(&rounds_together), rounds_alone.iter().max());
        assert!(batches.borrow()[0] > 4, "{:?}", batches.borrow());
    }
}
