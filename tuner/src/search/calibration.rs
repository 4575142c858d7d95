//! A friction calibration as a search problem: each candidate is a set of experiment keys
//! (e.g. `friction.static`), scored by the paper table run with them
//! ([`crate::reference::calibration_objective`]), optionally robustly over a ±p design.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::space::SearchSpace;
use crate::distribute::Dist;
use crate::eval::CandidateResult;
use crate::experiment::{Experiment, PerturbationStat};

/// What a calibration experiment's `[calibration]` section asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The paper's experiment files.
    pub dir: PathBuf,
    /// Relative perturbation of a robust calibration and how its runs combine.
    pub perturbation: (f64, PerturbationStat),
    /// Fixed overrides, before the free parameters.
    pub fixed_sets: Vec<String>,
}

impl Calibration {
    /// The calibration of `exp`, if it is one.
    pub fn of(exp: &Experiment) -> Option<Self> {
        Some(Self {
            dir: exp.calibration_dir()?,
            perturbation: exp.calibration_perturbation(),
            fixed_sets: exp.calibration_fixed_sets(),
        })
    }
}

/// Scores calibration candidates (points of the unit cube) by running the paper's experiments
/// with their overrides, in parallel over candidates. A set the experiments reject (e.g.
/// static below Coulomb friction) is infeasible with a finite penalty. With a perturbation
/// p > 0 the objective is the mean (or worst) over a central composite design around the
/// set: the set itself, each free parameter alone at (1 ± p) times its value, and every corner
/// of the ±p box (1 + 2n + 2ⁿ paper runs).
pub fn calibrate_many(
    dist: Dist<'_>,
    cal: &Calibration,
    space: &SearchSpace,
    points: &[Vec<f64>],
) -> Vec<CandidateResult> {
    // split across the ranks of an MPI run (the paper runs inside each are then local)
    let scores = dist.map(points.len(), |i| {
        calibration_objective(
            &cal.dir,
            space,
            &points[i],
            cal.perturbation,
            &cal.fixed_sets,
        )
    });
    points
        .iter()
        .zip(scores)
        .map(|(u, (objective, feasible))| {
            CandidateResult::unmeasured(space.decode(u), objective, feasible)
        })
        .collect()
}

/// The (robust) calibration objective of one point and whether every set of it was valid.
pub fn calibration_objective(
    dir: &Path,
    space: &SearchSpace,
    u: &[f64],
    (perturbation, stat): (f64, PerturbationStat),
    fixed_sets: &[String],
) -> (f64, bool) {
    let nominal = space.values(u);
    let mut sets = vec![nominal.clone()];
    if perturbation > 0.0 {
        let n = nominal.len();
        // a central composite design: each parameter alone at 1 ± p, then every corner
        for i in 0..n {
            for f in [1.0 - perturbation, 1.0 + perturbation] {
                let mut v = nominal.clone();
                v[i] *= f;
                sets.push(v);
            }
        }
        for corner in 0..(1_usize << n.min(12)) {
            let v = nominal
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    x * if corner >> i & 1 == 1 {
                        1.0 + perturbation
                    } else {
                        1.0 - perturbation
                    }
                })
                .collect();
            sets.push(v);
        }
    }
    let n = sets.len() as f64;
    // in parallel (a Nelder-Mead step scores one point at a time); gathered in order
    let objectives: Vec<Option<f64>> = sets
        .par_iter()
        .map(|v| {
            let mut all = fixed_sets.to_vec();
            all.extend(space.overrides(v));
            crate::reference::table(dir, &all)
                .ok()
                .map(|t| crate::reference::calibration_objective(&t))
        })
        .collect();
    let (mut worst, mut sum) = (0.0_f64, 0.0);
    for o in objectives {
        let Some(o) = o else {
            return (1e6, false);
        };
        worst = worst.max(o);
        sum += o;
    }
    match stat {
        PerturbationStat::Mean => (sum / n, true),
        PerturbationStat::Worst => (worst, true),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The robust calibration objective: the worst over the ±p design is at least the nominal
    /// objective and at least the mean; p = 0 is the nominal paper objective itself.
    #[test]
    fn robust_calibration_objective_bounds_the_nominal_one() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/paper");
        let exp = Experiment::load(&root.join("calibrate.toml"), &[]).expect("calibrate.toml");
        let space = SearchSpace::new(&exp.config.search, &exp.config.controller);
        let u = vec![0.5; space.dim()];
        let (nominal, ok) =
            calibration_objective(&root, &space, &u, (0.0, PerturbationStat::Worst), &[]);
        assert!(ok);
        let direct = crate::reference::calibration_objective(
            &crate::reference::table(&root, &space.overrides(&space.values(&u))).expect("paper"),
        );
        assert_eq!(nominal, direct);
        let (worst, _) =
            calibration_objective(&root, &space, &u, (0.1, PerturbationStat::Worst), &[]);
        let (mean, _) =
            calibration_objective(&root, &space, &u, (0.1, PerturbationStat::Mean), &[]);
        assert!(
            worst >= nominal && worst >= mean,
            "{nominal} {mean} {worst}"
        );
        assert!(mean > 0.0);
    }
}
