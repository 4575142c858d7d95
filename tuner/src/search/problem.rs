//! The search problem every optimizer drives: points of the unit cube in, objectives out,
//! every batch evaluated through [`crate::eval`] and reported to an [`Observer`].

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use argmin::core::CostFunction;
use argmin::solver::simulatedannealing::Anneal;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, StandardNormal};

use super::scorer::{Batch, Scorer};
use super::space::SearchSpace;
use crate::context::{Cancelled, Context};
use crate::eval::{rank, CandidateResult};
use crate::experiment::search::Optimizer;
use crate::experiment::Experiment;

/// What proposed a row: the design, or an optimizer (the `stage` column of evaluations.csv).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// The `[search]` design.
    Design,
    /// Nelder-Mead.
    NelderMead,
    /// Particle swarm.
    ParticleSwarm,
    /// Simulated annealing.
    Annealing,
    /// The front's constraint sweep (`[search] pareto`).
    Front,
    /// A fit's scan along each key from the best point ([`super::scan`]).
    Scan,
}

impl Stage {
    /// Its name, in evaluations.csv, history.csv, best.json, the report and the progress bar.
    pub const fn name(self) -> &'static str {
        match self {
            Stage::Design => "design",
            Stage::NelderMead => "nelder-mead",
            Stage::ParticleSwarm => "particle-swarm",
            Stage::Annealing => "annealing",
            Stage::Front => "front",
            Stage::Scan => "scan",
        }
    }

    /// The stage an optimizer's rows belong to.
    pub const fn of(optimizer: Optimizer) -> Stage {
        match optimizer {
            Optimizer::NelderMead => Stage::NelderMead,
            Optimizer::ParticleSwarm => Stage::ParticleSwarm,
            Optimizer::SimulatedAnnealing => Stage::Annealing,
        }
    }
}

/// One logged evaluation (what best selection and reports need).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Evaluation index.
    pub index: usize,
    /// Stage that proposed it.
    pub stage: Stage,
    /// Free-parameter values, SI.
    pub values: Vec<f64>,
    /// Objective (the scalar the optimizers minimise).
    pub objective: f64,
    /// Whether the constraints hold.
    pub feasible: bool,
}

impl Row {
    /// The best of `rows` (feasible first, then the lowest objective; the first of equals).
    pub fn best(rows: &[Row]) -> Option<&Row> {
        rows.iter()
            .min_by(|a, b| rank((a.feasible, a.objective), (b.feasible, b.objective)))
    }
}

/// A row already on disk, replayed (not re-evaluated) when a run is resumed.
#[derive(Debug, Clone, PartialEq)]
pub struct CachedRow {
    /// The parameter fields as written.
    pub values_text: Vec<String>,
    /// Objective.
    pub objective: f64,
    /// Feasibility.
    pub feasible: bool,
    /// What the row measured, as written (`None`: no scenario scored it).
    pub sketch: Option<Sketch>,
}

crate::wire_struct!(CachedRow {
    values_text,
    objective,
    feasible,
    sketch,
});

/// The few measurements of a row that choosing where a later stage starts needs (the front's
/// sweep): the same numbers whether the row was evaluated now or replayed from
/// evaluations.csv (whose text round-trips every f64).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sketch {
    /// The objective without penalties.
    pub raw_objective: f64,
    /// Worst gain margin, dB (`None`: infinite).
    pub gain_margin_db: Option<f64>,
    /// Worst phase margin, degrees (`None`: no crossover).
    pub phase_margin_deg: Option<f64>,
    /// Scenarios it met (fewer than the set: raced out).
    pub scenarios: usize,
}

crate::wire_struct!(Sketch {
    raw_objective,
    gain_margin_db,
    phase_margin_deg,
    scenarios,
});

impl Sketch {
    /// The sketch of a scored candidate (`None`: no scenario scored it).
    pub fn of(r: &CandidateResult) -> Option<Self> {
        let m = r.measured.as_ref()?;
        Some(Sketch {
            raw_objective: r.raw_objective,
            gain_margin_db: m.min_gain_margin_db,
            phase_margin_deg: m.min_phase_margin_deg,
            scenarios: m.aggregate.scenarios,
        })
    }
}

/// What the problem tells its owner as it goes (the run writes the run folder and moves the
/// progress bar from these).
pub trait Observer: Send {
    /// A candidate evaluated now (not replayed from disk), in index order.
    fn evaluated(&mut self, row: &Row, result: &CandidateResult) -> anyhow::Result<()>;
    /// The end of a batch: evaluations so far, the stage, the best objective so far.
    fn batch_done(&mut self, evaluations: usize, stage: Stage, best: f64) -> anyhow::Result<()>;
}

/// The evaluation budget (`search.max_evaluations`) is spent.
#[derive(Debug, thiserror::Error)]
#[error("evaluation budget reached")]
pub struct BudgetReached;

struct Log<'o> {
    rows: Vec<Row>,
    best: f64,
    observer: Box<dyn Observer + 'o>,
}

/// The evaluation context shared by the design and the optimizers.
pub struct Problem<'a> {
    exp: &'a Experiment,
    pub(super) ctx: Context<'a>,
    /// The free parameters.
    pub space: SearchSpace,
    /// What scores its candidates.
    pub scorer: Scorer,
    log: Mutex<Log<'a>>,
    /// Candidate evaluations allowed, design included.
    pub budget: usize,
    pub(super) stage: Mutex<Stage>,
    anneal_rng: Mutex<ChaCha8Rng>,
    cache: Vec<CachedRow>,
    /// Episodes this process ran for the rows (not for the final scoring).
    pub(super) episodes: AtomicUsize,
    /// While set (the front's sweep), the constraints `batch` scores its objectives under
    /// (the rows keep the experiment's own), and every row's full result is kept.
    pub(super) level: Mutex<Option<ehatune_objectives::Constraints>>,
    /// The rows evaluated under a level, with their results.
    front: Mutex<Vec<(usize, CandidateResult)>>,
    /// Every row's sketch, in row order (evaluated or replayed).
    sketches: Mutex<Vec<Option<Sketch>>>,
    /// The best row replayed from disk so far, to score again once the replay is over
    /// ([`Problem::audit`]).
    pub(super) replayed_best: Mutex<Option<super::audit::Replayed>>,
    /// Results scored ahead of the batches that will ask for them ([`Problem::score_ahead`]).
    pub(super) ahead: Mutex<super::ahead::Ahead>,
}

pub(super) fn poisoned<T>(_: T) -> anyhow::Error {
    anyhow::anyhow!("a worker thread panicked")
}

impl<'a> Problem<'a> {
    /// A problem over `space` scored by `scorer`, replaying `cache` (rows on disk) first.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        exp: &'a Experiment,
        ctx: Context<'a>,
        space: SearchSpace,
        scorer: Scorer,
        budget: usize,
        cache: Vec<CachedRow>,
        anneal_rng: ChaCha8Rng,
        observer: Box<dyn Observer + 'a>,
    ) -> Self {
        Self {
            exp,
            ctx,
            space,
            scorer,
            log: Mutex::new(Log {
                rows: vec![],
                best: f64::INFINITY,
                observer,
            }),
            budget,
            stage: Mutex::new(Stage::Design),
            anneal_rng: Mutex::new(anneal_rng),
            cache,
            episodes: AtomicUsize::new(0),
            level: Mutex::new(None),
            front: Mutex::new(vec![]),
            sketches: Mutex::new(vec![]),
            replayed_best: Mutex::new(None),
            ahead: Mutex::new(HashMap::new()),
        }
    }

    /// Scores the objectives `batch` returns under `level` instead of the experiment's
    /// constraints (the front's sweep), or again under the experiment's (`None`).
    pub fn set_level(&self, level: Option<ehatune_objectives::Constraints>) {
        *self
            .level
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = level;
    }

    /// Every row's sketch so far, in row order.
    pub fn sketches(&self) -> anyhow::Result<Vec<Option<Sketch>>> {
        Ok(self.sketches.lock().map_err(poisoned)?.clone())
    }

    /// The rows evaluated under a level and their results, in row order.
    pub fn front_rows(&self) -> anyhow::Result<Vec<(usize, CandidateResult)>> {
        Ok(self.front.lock().map_err(poisoned)?.clone())
    }

    /// The experiment.
    pub fn experiment(&self) -> &Experiment {
        self.exp
    }

    /// Where the problem's episodes run.
    pub fn dist(&self) -> crate::distribute::Dist<'a> {
        self.ctx.dist
    }

    /// Rows replayed from disk.
    pub fn cached(&self) -> usize {
        self.cache.len()
    }

    /// Candidates evaluated (or replayed) so far.
    pub fn evaluated(&self) -> usize {
        // a count stays a count if a worker panicked holding the lock
        let log = self
            .log
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        log.rows.len()
    }

    /// Names the stage that proposes the next batches.
    pub fn set_stage(&self, stage: Stage) {
        let mut s = self
            .stage
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        *s = stage;
    }

    /// A copy of the rows so far.
    pub fn rows(&self) -> anyhow::Result<Vec<Row>> {
        Ok(self.log.lock().map_err(poisoned)?.rows.clone())
    }

    /// Evaluates points of the unit cube as one batch; logs and returns their objectives.
    pub fn batch(&self, points: &[Vec<f64>]) -> anyhow::Result<Vec<f64>> {
        let done = self.evaluated();
        if done >= self.budget {
            return Err(BudgetReached.into());
        }
        let points = &points[..points.len().min(self.budget - done)];
        // rows already on disk (a resumed run) are replayed, not re-evaluated
        let cached = self.cache.len().saturating_sub(done).min(points.len());
        // every rank of an MPI run stops at the same batch: rank 0's signal decides
        if cached < points.len() && self.ctx.stop_requested() {
            return Err(Cancelled { resumable: None }.into());
        }
        let stage = *self.stage.lock().map_err(poisoned)?;
        let level = *self.level.lock().map_err(poisoned)?;
        // under a level every candidate's result is needed (a replayed row's too: the file
        // keeps its objective, not its margins), so replayed rows are scored again
        let cached_results = match level {
            Some(_) if cached > 0 => self.evaluate(&points[..cached], done, stage)?,
            _ => vec![],
        };
        let results = match cached < points.len() {
            true => self.evaluate(&points[cached..], done + cached, stage)?,
            false => vec![],
        };
        let mut log = self.log.lock().map_err(poisoned)?;
        let mut out = Vec::with_capacity(points.len());
        for (k, u) in points.iter().enumerate() {
            let index = log.rows.len();
            let values = self.space.values(u);
            let row = if k < cached {
                let (objective, feasible) = self.replay(index, &values)?;
                self.note_replayed(index, u, stage, done, objective)?;
                Row {
                    index,
                    stage,
                    values,
                    objective,
                    feasible,
                }
            } else {
                let r = &results[k - cached];
                let row = Row {
                    index,
                    stage,
                    values,
                    objective: r.objective,
                    feasible: r.feasible,
                };
                log.observer.evaluated(&row, r)?;
                row
            };
            let sketch = if k < cached {
                self.cache[index].sketch
            } else {
                results.get(k - cached).and_then(Sketch::of)
            };
            self.sketches.lock().map_err(poisoned)?.push(sketch);
            match (
                &level,
                if k < cached {
                    cached_results.get(k)
                } else {
                    results.get(k - cached)
                },
            ) {
                (Some(l), Some(r)) => {
                    out.push(self.rescored(r, l));
                    self.front
                        .lock()
                        .map_err(poisoned)?
                        .push((index, r.clone()));
                }
                _ => out.push(row.objective),
            }
            if row.objective < log.best {
                log.best = row.objective;
            }
            log.rows.push(row);
        }
        let (n, best) = (log.rows.len(), log.best);
        log.observer.batch_done(n, stage, best)?;
        if out.len() < points.len() {
            return Err(BudgetReached.into());
        }
        Ok(out)
    }

    /// The scorer's results for `points` (rows from `first_row` on), raced against `best_before`.
    pub(super) fn score(
        &self,
        points: &[Vec<f64>],
        first_row: usize,
        stage: Stage,
        best_before: Option<&Row>,
    ) -> anyhow::Result<(Vec<CandidateResult>, usize)> {
        self.scorer.score(&Batch {
            dist: self.ctx.dist,
            exp: self.exp,
            space: &self.space,
            points,
            first_row,
            stage,
            best_before,
        })
    }

    /// The rows so far (a copy) up to `end`.
    pub(super) fn rows_before(&self, end: usize) -> anyhow::Result<Vec<Row>> {
        let log = self.log.lock().map_err(poisoned)?;
        Ok(log.rows[..end.min(log.rows.len())].to_vec())
    }

    /// The candidates of `points` (rows from `first_row` on) scored by the problem's scorer,
    /// or taken from those it scored ahead ([`Problem::score_ahead`]).
    fn evaluate(
        &self,
        points: &[Vec<f64>],
        first_row: usize,
        stage: Stage,
    ) -> anyhow::Result<Vec<CandidateResult>> {
        match self.taken_ahead(points, first_row, stage)? {
            Some(results) => Ok(results),
            None => self.evaluate_now(points, first_row, stage),
        }
    }

    /// The candidates of `points` (rows from `first_row` on) scored by the problem's scorer.
    pub(super) fn evaluate_now(
        &self,
        points: &[Vec<f64>],
        first_row: usize,
        stage: Stage,
    ) -> anyhow::Result<Vec<CandidateResult>> {
        // the best of the rows before the batch (a resumed run's cached rows of this batch
        // excepted), for a scorer that races against it
        let best_before = {
            let log = self.log.lock().map_err(poisoned)?;
            let before = log.rows.len().min(first_row);
            Row::best(&log.rows[..before]).cloned()
        };
        let (results, n) = self.score(points, first_row, stage, best_before.as_ref())?;
        self.episodes.fetch_add(n, Ordering::SeqCst);
        Ok(results)
    }

    /// A result's objective under constraints `level` (its raw objective and measurements
    /// are those of the experiment; only the thresholds differ).
    pub(crate) fn rescored(
        &self,
        r: &CandidateResult,
        level: &ehatune_objectives::Constraints,
    ) -> f64 {
        let Some(m) = &r.measured else {
            return r.objective;
        };
        let v = level.violations(&m.margins.per_region(), &m.aggregate);
        ehatune_objectives::aggregate::score(&self.exp.config.objective, &m.aggregate, v).objective
    }

    /// Episodes this process ran for the rows (the final scoring excepted; a resumed run's
    /// replayed rows are not counted).
    pub fn episodes_run(&self) -> usize {
        self.episodes.load(Ordering::SeqCst)
    }

    /// The objective and feasibility of row `index` on disk, after checking that it is the
    /// candidate the search proposes now.
    fn replay(&self, index: usize, values: &[f64]) -> anyhow::Result<(f64, bool)> {
        let c = &self.cache[index];
        let text: Vec<String> = values.iter().map(|v| v.to_string()).collect();
        if text != c.values_text {
            anyhow::bail!(
                "resume: row {index} of evaluations.csv is not the candidate the search proposes now ({:?} vs {:?}); was the experiment or ehatune changed?",
                c.values_text,
                text
            );
        }
        Ok((c.objective, c.feasible))
    }

    /// A Gaussian step of the annealing neighbourhood, kept inside the cube.
    fn anneal_step(&self, p: &[f64], extent: f64) -> anyhow::Result<Vec<f64>> {
        let mut rng = self.anneal_rng.lock().map_err(poisoned)?;
        // the temperature falls from 1; steps shrink with it, kept inside the cube
        let scale = 0.15 * extent.clamp(0.05, 1.0);
        Ok(p.iter()
            .map(|x| {
                let z: f64 = StandardNormal.sample(&mut *rng);
                (x + scale * z).clamp(0.0, 1.0)
            })
            .collect())
    }
}

/// argmin takes its problem by value; this forwards to the shared problem. A spent budget
/// ([`BudgetReached`]) or a stop ([`Cancelled`]) reaches the solver as the error of `cost`,
/// which ends its run with that error (the optimizer tells the two apart).
pub struct ProblemRef<'p, 'a>(pub &'p Problem<'a>);

impl CostFunction for ProblemRef<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.0.batch(std::slice::from_ref(p))?[0])
    }

    fn bulk_cost<P>(&self, params: &[P]) -> Result<Vec<f64>, argmin::core::Error>
    where
        P: std::borrow::Borrow<Vec<f64>> + argmin::core::SyncAlias,
    {
        let pts: Vec<Vec<f64>> = params.iter().map(|p| p.borrow().clone()).collect();
        self.0.batch(&pts)
    }
}

impl Anneal for ProblemRef<'_, '_> {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    type Float = f64;

    fn anneal(&self, p: &Vec<f64>, extent: f64) -> Result<Vec<f64>, argmin::core::Error> {
        self.0.anneal_step(p, extent)
    }
}
