//! Nelder-Mead's starts side by side. Nelder-Mead runs its starts one after the other (with
//! halving, a rung's; without, all of them as one rung), each asking for one candidate at a
//! time, so a batch is one candidate's episodes: too few to keep many cores (or ranks) busy.
//! Before a rung runs, [`score_rung_ahead`] works out every
//! candidate its starts will ask for and scores them together, round by round: each round
//! replays every start from where the rung begins with the costs known so far, up to the
//! first candidate it does not know, and scores the unknown ones of all starts as one batch.
//! The rung then runs start after start as before, each batch taking its results from those
//! scored ahead: the same rows in the same order, the same history and episode count, byte
//! for byte. A candidate's result may be worked out ahead only where it depends on nothing
//! but the candidate ([`Problem::scores_alone`]: no racing at the stage, no front level).

use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::sync::Mutex;

use argmin::core::{CostFunction, Error, Executor};

use super::optimizers::{goes_on, rung_state, Started, Strand};
use super::problem::{poisoned, Problem, Stage};
use crate::eval::CandidateResult;

/// Results scored ahead, by the bits of their point of the unit cube, with the episodes each
/// took.
pub(super) type Ahead = HashMap<Vec<u64>, (CandidateResult, usize)>;

/// The key of a point of the unit cube: its coordinates' bits.
fn bits(u: &[f64]) -> Vec<u64> {
    u.iter().map(|x| x.to_bits()).collect()
}

impl Problem<'_> {
    /// The results of `points` if some were scored ahead: those taken from there, the rest
    /// scored now (a candidate that scores alone scores the same in a batch of its own);
    /// `None` if none was.
    pub(super) fn taken_ahead(
        &self,
        points: &[Vec<f64>],
        first_row: usize,
        stage: Stage,
    ) -> anyhow::Result<Option<Vec<CandidateResult>>> {
        let known: Vec<Option<(CandidateResult, usize)>> = {
            let ahead = self.ahead.lock().map_err(poisoned)?;
            if ahead.is_empty() || !self.scores_alone(stage) {
                return Ok(None);
            }
            points
                .iter()
                .map(|u| ahead.get(&bits(u)).cloned())
                .collect()
        };
        if known.iter().all(Option::is_none) {
            return Ok(None);
        }
        let rest: Vec<Vec<f64>> = (points.iter().zip(&known))
            .filter(|(_, k)| k.is_none())
            .map(|(u, _)| u.clone())
            .collect();
        let mut scored = match rest.is_empty() {
            true => vec![],
            false => self.evaluate_now(&rest, first_row, stage)?,
        }
        .into_iter();
        let mut episodes = 0;
        let mut out = Vec::with_capacity(points.len());
        for k in known {
            match k {
                Some((r, n)) => {
                    episodes += n;
                    out.push(r);
                }
                None => out.push(scored.next().ok_or_else(|| {
                    anyhow::anyhow!("the scorer returned fewer results than candidates")
                })?),
            }
        }
        self.episodes.fetch_add(episodes, Ordering::SeqCst);
        Ok(Some(out))
    }

    /// Whether a candidate scored at `stage` scores the same in any batch and at any row (no
    /// racing there, no front level): its result can be worked out ahead of the batch that
    /// asks for it.
    pub(super) fn scores_alone(&self, stage: Stage) -> bool {
        let level = self
            .level
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        level.is_none() && self.scorer.scores_alone(stage)
    }

    /// The objectives of `points` at the current stage, scored now as one batch (points
    /// scored ahead before are not scored again) and kept for the batches that will ask for
    /// them: the rows, the history and the budget stay theirs. Only where
    /// [`Problem::scores_alone`] holds.
    pub(super) fn score_ahead(&self, points: &[Vec<f64>]) -> anyhow::Result<Vec<f64>> {
        let stage = *self.stage.lock().map_err(poisoned)?;
        anyhow::ensure!(
            self.scores_alone(stage),
            "candidates of the {} stage cannot be scored ahead",
            stage.name()
        );
        let mut fresh: Vec<Vec<f64>> = vec![];
        {
            let ahead = self.ahead.lock().map_err(poisoned)?;
            for u in points {
                let k = bits(u);
                if !ahead.contains_key(&k) && !fresh.iter().any(|f| bits(f) == k) {
                    fresh.push(u.clone());
                }
            }
        }
        if !fresh.is_empty() {
            let (results, n) = self.score(&fresh, self.evaluated(), stage, None)?;
            let each = n / fresh.len();
            let mut ahead = self.ahead.lock().map_err(poisoned)?;
            for (u, r) in fresh.iter().zip(results) {
                ahead.insert(bits(u), (r, each));
            }
        }
        let ahead = self.ahead.lock().map_err(poisoned)?;
        points
            .iter()
            .map(|u| {
                (ahead.get(&bits(u)).map(|(r, _)| r.objective))
                    .ok_or_else(|| anyhow::anyhow!("a candidate scored ahead went missing"))
            })
            .collect()
    }

    /// Forgets the results scored ahead.
    pub(super) fn forget_ahead(&self) {
        self.ahead
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clear();
    }
}

/// A cost function that knows only the costs scored so far: a point it does not know ends
/// the solver's run, noted in `wanted`.
struct Known<'k> {
    costs: &'k HashMap<Vec<u64>, f64>,
    wanted: &'k Mutex<Vec<Vec<f64>>>,
}

impl CostFunction for Known<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Vec<f64>) -> Result<f64, Error> {
        if let Some(c) = self.costs.get(&bits(p)) {
            return Ok(*c);
        }
        self.wanted.lock().map_err(poisoned)?.push(p.clone());
        Err(anyhow::anyhow!("not scored yet"))
    }
}

/// Scores ahead every candidate the starts `alive` of `strands` will ask for in a rung of
/// `iterations` (see the module's documentation). Nothing is scored ahead where a result
/// depends on its batch, while a resumed run replays rows from disk, or past the budget; a
/// stop ends it early (the rung's own batches then stop where they would have).
pub(super) fn score_rung_ahead(
    problem: &Problem<'_>,
    strands: &[Strand],
    alive: &[usize],
    iterations: u64,
) -> anyhow::Result<()> {
    if !problem.scores_alone(Stage::NelderMead) || problem.cached() > problem.evaluated() {
        return Ok(());
    }
    let room = problem.budget.saturating_sub(problem.evaluated());
    let mut costs: HashMap<Vec<u64>, f64> = HashMap::new();
    let mut open: Vec<usize> = (alive.iter().copied())
        .filter(|&i| goes_on(&strands[i].1, iterations))
        .collect();
    while !open.is_empty() && costs.len() < room {
        let mut wanted = vec![];
        open.retain(|&i| match unknown(&strands[i], iterations, &costs) {
            Some(w) => {
                wanted.extend(w);
                true
            }
            None => false,
        });
        if wanted.is_empty() || problem.ctx.stop_requested() {
            break;
        }
        let objectives = problem.score_ahead(&wanted)?;
        for (u, c) in wanted.iter().zip(objectives) {
            costs.insert(bits(u), c);
        }
    }
    Ok(())
}

/// The candidates strand `s` asks for next in a rung of `iterations` that `costs` does not
/// know; `None` once it runs through the rung on known costs alone (or ends in an error its
/// own run will meet).
fn unknown(s: &Strand, iterations: u64, costs: &HashMap<Vec<u64>, f64>) -> Option<Vec<Vec<f64>>> {
    let (Some(nm), state) = s else {
        return None;
    };
    // a fresh start scores its first simplex vertex by vertex: all of them at once here
    if state.is_none() {
        let missing: Vec<Vec<f64>> = (nm.vertices().iter())
            .filter(|v| !costs.contains_key(&bits(v)))
            .cloned()
            .collect();
        if !missing.is_empty() {
            return Some(missing);
        }
    }
    let wanted = Mutex::new(vec![]);
    let known = Known {
        costs,
        wanted: &wanted,
    };
    let before = state.clone();
    let stopped = Executor::new(known, Started::clone(nm))
        .configure(|fresh| rung_state(before, fresh, iterations))
        .run()
        .is_err();
    let wanted = wanted.into_inner().unwrap_or_default();
    (stopped && !wanted.is_empty()).then_some(wanted)
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::{Arc, Mutex};

    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::super::optimizers::{nelder_mead, Started};
    use super::super::problem::{Observer, Problem, Row, Stage};
    use super::super::scorer::Scorer;
    use super::super::space::SearchSpace;
    use super::score_rung_ahead;
    use crate::context::{Cancel, Context, Mode};
    use crate::eval::CandidateResult;
    use crate::experiment::Experiment;
    use crate::scenarios::draw_set;
    use crate::seeds::{self, Stream};

    /// Every row (index, stage, values' and objective's bits) and batch end, as written.
    #[derive(Clone, Default)]
    struct Written(Arc<Mutex<Vec<String>>>);

    impl Observer for Written {
        fn evaluated(&mut self, row: &Row, r: &CandidateResult) -> anyhow::Result<()> {
            let values: Vec<u64> = row.values.iter().map(|v| v.to_bits()).collect();
            let line = format!(
                "{} {:?} {values:?} {} {}",
                row.index,
                row.stage,
                r.objective.to_bits(),
                r.feasible
            );
            self.0.lock().expect("lock").push(line);
            Ok(())
        }
        fn batch_done(&mut self, n: usize, stage: Stage, best: f64) -> anyhow::Result<()> {
            let line = format!("batch {n} {stage:?} {}", best.to_bits());
            self.0.lock().expect("lock").push(line);
            Ok(())
        }
    }

    /// A small tune: short episodes, four starts halved after 3 and 6 iterations.
    fn experiment(racing: &str) -> Experiment {
        let text = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/default.toml"),
        )
        .expect("the main job's experiment");
        let sets: Vec<String> = [
            "duration_s=1.5",
            "scenarios.count=8",
            "search.candidates=32",
            "search.starts=4",
            "search.iterations=12",
            "search.halving={after=[3, 6], keep=[2, 1]}",
            racing,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        Experiment::from_str(&text, Path::new("default.toml"), &sets).expect("valid")
    }

    /// The design of `exp` scored on a fresh problem whose rows go to `written`.
    fn designed<'a>(exp: &'a Experiment, cancel: &'a Cancel, written: &Written) -> Problem<'a> {
        let seed = exp.config.seed;
        let n = exp.config.scenarios.count;
        let scenarios = draw_set(exp, seeds::seed(seed, Stream::Tuning), n).expect("scenarios");
        let cfg = &exp.config.search;
        let space = SearchSpace::new(cfg, &exp.config.controller);
        let design = space.design(cfg, seed);
        let scorer = Scorer::of(exp, Mode::Tune, scenarios).expect("scorer");
        let problem = Problem::new(
            exp,
            Context::local(cancel),
            space,
            scorer,
            usize::MAX,
            vec![],
            ChaCha8Rng::seed_from_u64(1),
            Box::new(written.clone()),
        );
        for chunk in design.chunks(64) {
            problem.batch(chunk).expect("design");
        }
        problem
    }

    /// Halving with its rungs scored side by side writes what it writes one start after the
    /// other: every row, objective and batch end, bit for bit, and the same episode count.
    #[test]
    fn starts_scored_side_by_side_write_the_rows_of_starts_one_after_the_other() {
        let exp = experiment("search.racing={stages=[4, 8], design_only=true}");
        let cancel = Cancel::new();
        let mut runs = vec![];
        for ahead in [false, true] {
            let written = Written::default();
            let problem = designed(&exp, &cancel, &written);
            nelder_mead(&problem, ahead).expect("search");
            let lines = written.0.lock().expect("lock").clone();
            runs.push((lines, problem.episodes_run()));
        }
        let (one_by_one, side_by_side) = (&runs[0], &runs[1]);
        let rows =
            |r: &(Vec<String>, usize)| r.0.iter().filter(|l| !l.starts_with("batch")).count();
        assert!(rows(one_by_one) > 32 + 4 * 6, "{} rows", rows(one_by_one));
        assert_eq!(one_by_one, side_by_side);
    }

    /// A rung's first round scores every start's first simplex at once; where the stage races
    /// its candidates against the best so far nothing is scored ahead.
    #[test]
    fn a_rung_scores_its_starts_first_simplices_together_unless_raced() {
        for (racing, ahead) in [
            ("search.racing={stages=[4, 8], design_only=true}", true),
            ("search.racing={stages=[4, 8], design_only=false}", false),
        ] {
            let exp = experiment(racing);
            let cancel = Cancel::new();
            let problem = designed(&exp, &cancel, &Written::default());
            problem.set_stage(Stage::NelderMead);
            let starts: Vec<_> = (0..4)
                .map(|i| {
                    let u0 = vec![0.2 + 0.1 * i as f64; problem.space.dim()];
                    (Some(Started::new(&u0).expect("simplex")), None)
                })
                .collect();
            let before = problem.episodes_run();
            score_rung_ahead(&problem, &starts, &[0, 1, 2, 3], 3).expect("ahead");
            let scored = problem.ahead.lock().expect("lock").len();
            let vertices = 4 * (problem.space.dim() + 1);
            match ahead {
                true => assert!(scored > vertices, "{scored} scored ahead"),
                false => assert_eq!(scored, 0),
            }
            // nothing scored ahead is counted until a batch takes it
            assert_eq!(problem.episodes_run(), before);
            assert_eq!(problem.evaluated(), 32);
        }
    }
}
