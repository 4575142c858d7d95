//! A fit's way out of a local minimum: after the optimizer, rounds of a scan along each free
//! key's whole range from the best point so far (the other keys held there), then a fresh
//! Nelder-Mead simplex from the best point the scan found, while a round still lowers the
//! loss.
//!
//! A fit's loss is rough where the model has thresholds (where a stretch of rail starts and
//! ends, a relief valve's pressure, a whole-number lag): a simplex that straddles one shrinks
//! onto the side it started on, and more iterations only converge it there. One key at a
//! time over its whole range sees the other side; the fresh simplex then moves the rest with
//! it.

use super::optimizers::{nelder_mead_from, unit};
use super::problem::{BudgetReached, Problem, Row, Stage};
use crate::experiment::fit::ScanConfig;

/// A round counts only if it lowers the best loss by more than this fraction of it.
const GAIN: f64 = 1e-3;

/// The scan's points along key `d` from `at`: `points` evenly spaced mid-cells of the unit
/// interval, the other coordinates as in `at`.
fn along(at: &[f64], d: usize, points: usize) -> Vec<Vec<f64>> {
    (0..points)
        .map(|k| {
            let mut u = at.to_vec();
            u[d] = (k as f64 + 0.5) / points as f64;
            u
        })
        .collect()
}

/// The best row so far as a unit-cube point, with its loss.
fn best(problem: &Problem<'_>) -> anyhow::Result<Option<(Vec<f64>, f64)>> {
    let rows = problem.rows()?;
    Ok(Row::best(&rows).map(|r| (unit(&problem.space, &r.values), r.objective)))
}

/// Runs the scan's rounds (see the module); ends normally on the budget.
pub fn escape(problem: &Problem<'_>, cfg: &ScanConfig) -> anyhow::Result<()> {
    match rounds(problem, cfg) {
        Err(e) if e.is::<BudgetReached>() => Ok(()),
        r => r,
    }
}

fn rounds(problem: &Problem<'_>, cfg: &ScanConfig) -> anyhow::Result<()> {
    let d = problem.space.dim();
    if cfg.points == 0 || d == 0 {
        return Ok(());
    }
    for _ in 0..cfg.rounds {
        let Some((at, before)) = best(problem)? else {
            return Ok(());
        };
        problem.set_stage(Stage::Scan);
        let points: Vec<Vec<f64>> = (0..d).flat_map(|j| along(&at, j, cfg.points)).collect();
        let losses = problem.batch(&points)?;
        // the scan's best (the first of equals), or the best point itself when the scan
        // found nothing lower: a fresh simplex there is a restart
        let from = (losses.iter().enumerate())
            .filter(|(_, l)| **l < before)
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(at, |(i, _)| points[i].clone());
        nelder_mead_from(problem, from)?;
        let after = best(problem)?.map_or(before, |b| b.1);
        if after >= before - GAIN * before.abs() {
            return Ok(());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scan_covers_each_key_s_range_in_mid_cells_and_holds_the_others() {
        let pts = along(&[0.3, 0.7], 1, 4);
        let got: Vec<f64> = pts.iter().map(|u| u[1]).collect();
        assert_eq!(got, vec![0.125, 0.375, 0.625, 0.875]);
        assert!(pts.iter().all(|u| u[0] == 0.3));
    }
}
