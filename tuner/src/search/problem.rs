//! The search problem every optimizer drives: points of the unit cube in, objectives out,
//! every batch evaluated through [`crate::eval`] and reported to an [`Observer`].

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use argmin::core::CostFunction;
use argmin::solver::simulatedannealing::Anneal;
use ehatune_sim::prelude::ControllerConfig;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, StandardNormal};

use super::calibration::{calibrate_many, Calibration};
use super::race::{self, Incumbent};
use super::space::SearchSpace;
use crate::context::{Cancelled, Context};
use crate::eval::{evaluate_many, rank, CandidateResult};
use crate::experiment::Experiment;
use crate::fit::Fit;
use crate::scenarios::Scenario;

/// One logged evaluation (what best selection and reports need).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Evaluation index.
    pub index: usize,
    /// Stage that proposed it.
    pub stage: &'static str,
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
}

crate::wire_struct!(CachedRow {
    values_text,
    objective,
    feasible,
});

/// What the problem tells its owner as it goes (the run writes the run folder and moves the
/// progress bar from these).
pub trait Observer: Send {
    /// A candidate evaluated now (not replayed from disk), in index order.
    fn evaluated(&mut self, row: &Row, result: &CandidateResult) -> anyhow::Result<()>;
    /// The end of a batch: evaluations so far, the stage, the best objective so far.
    fn batch_done(&mut self, evaluations: usize, stage: &str, best: f64) -> anyhow::Result<()>;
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
    ctx: Context<'a>,
    /// The free parameters.
    pub space: SearchSpace,
    /// The tuning scenarios.
    pub scenarios: Vec<Scenario>,
    log: Mutex<Log<'a>>,
    /// Candidate evaluations allowed, design included.
    pub budget: usize,
    stage: Mutex<&'static str>,
    anneal_rng: Mutex<ChaCha8Rng>,
    cache: Vec<CachedRow>,
    calibration: Option<Calibration>,
    fit: Option<Fit>,
    /// Racing: the incumbent of the batches so far (rebuilt when the best row changes).
    incumbent: Mutex<Option<Incumbent>>,
    /// Episodes this process ran for the rows (not for the final scoring).
    episodes: AtomicUsize,
}

fn poisoned<T>(_: T) -> anyhow::Error {
    anyhow::anyhow!("a worker thread panicked")
}

impl<'a> Problem<'a> {
    /// A problem over `space` on `scenarios`, replaying `cache` (rows on disk) first.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        exp: &'a Experiment,
        ctx: Context<'a>,
        space: SearchSpace,
        scenarios: Vec<Scenario>,
        budget: usize,
        cache: Vec<CachedRow>,
        anneal_rng: ChaCha8Rng,
        observer: Box<dyn Observer + 'a>,
    ) -> Self {
        Self {
            exp,
            ctx,
            space,
            scenarios,
            log: Mutex::new(Log {
                rows: vec![],
                best: f64::INFINITY,
                observer,
            }),
            budget,
            stage: Mutex::new("design"),
            anneal_rng: Mutex::new(anneal_rng),
            cache,
            calibration: Calibration::of(exp),
            fit: None,
            incumbent: Mutex::new(None),
            episodes: AtomicUsize::new(0),
        }
    }

    /// The same problem scoring candidates by their loss on measured traces.
    pub fn with_fit(mut self, fit: Fit) -> Self {
        self.fit = Some(fit);
        self
    }

    /// The fit, for a fit problem.
    pub fn fit(&self) -> Option<&Fit> {
        self.fit.as_ref()
    }

    /// The experiment.
    pub fn experiment(&self) -> &Experiment {
        self.exp
    }

    /// Where the problem's episodes run.
    pub fn dist(&self) -> crate::distribute::Dist<'a> {
        self.ctx.dist
    }

    /// Whether this is a friction calibration (candidates scored by the paper table).
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    /// Rows replayed from disk.
    pub fn cached(&self) -> usize {
        self.cache.len()
    }

    /// Candidates evaluated (or replayed) so far.
    pub fn evaluated(&self) -> usize {
        self.log.lock().map(|l| l.rows.len()).unwrap_or(usize::MAX)
    }

    /// Names the stage that proposes the next batches (`design`, `nelder-mead`, ...).
    pub fn set_stage(&self, stage: &'static str) {
        if let Ok(mut s) = self.stage.lock() {
            *s = stage;
        }
    }

    /// A copy of the rows so far.
    pub fn rows(&self) -> anyhow::Result<Vec<Row>> {
        Ok(self.log.lock().map_err(poisoned)?.rows.clone())
    }

    /// The rows, when the search is over.
    pub fn into_rows(self) -> anyhow::Result<Vec<Row>> {
        Ok(self.log.into_inner().map_err(poisoned)?.rows)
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
        let results = self.evaluate(&points[cached..], done + cached)?;
        let stage = *self.stage.lock().map_err(poisoned)?;
        let mut log = self.log.lock().map_err(poisoned)?;
        let mut out = Vec::with_capacity(points.len());
        for (k, u) in points.iter().enumerate() {
            let index = log.rows.len();
            let values = self.space.values(u);
            let row = if k < cached {
                let (objective, feasible) = self.replay(index, &values)?;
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
                    objective: r.score.objective,
                    feasible: r.score.feasible,
                };
                log.observer.evaluated(&row, r)?;
                row
            };
            out.push(row.objective);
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

    /// The candidates of `points` (rows from `first_row` on) scored: on the scenarios (raced,
    /// with `[search.racing]`), by the paper table for a calibration, or by the loss on
    /// measured traces for a fit.
    fn evaluate(
        &self,
        points: &[Vec<f64>],
        first_row: usize,
    ) -> anyhow::Result<Vec<CandidateResult>> {
        if let Some(fit) = &self.fit {
            let values: Vec<Vec<f64>> = points.iter().map(|u| self.space.values(u)).collect();
            let ctrls = points.iter().map(|u| self.space.decode(u)).collect();
            return Ok(fit.evaluate(self.ctx.dist, self.exp, &values, ctrls));
        }
        let Some(cal) = &self.calibration else {
            let ctrls: Vec<ControllerConfig> =
                points.iter().map(|u| self.space.decode(u)).collect();
            let stage = *self.stage.lock().map_err(poisoned)?;
            let racing = (self.exp.config.search.racing.as_ref())
                .filter(|r| r.stages.len() > 1 && (!r.design_only || stage == "design"));
            let Some(racing) = racing else {
                let n = ctrls.len() * self.scenarios.len();
                self.episodes.fetch_add(n, Ordering::SeqCst);
                return Ok(evaluate_many(
                    self.ctx.dist,
                    self.exp,
                    &ctrls,
                    &self.scenarios,
                ));
            };
            let mut inc = self.incumbent.lock().map_err(poisoned)?;
            self.refresh_incumbent(&mut inc, first_row)?;
            let (results, n) = race::evaluate(
                self.ctx.dist,
                self.exp,
                racing,
                &ctrls,
                &self.scenarios,
                inc.as_ref(),
                first_row,
            );
            self.episodes.fetch_add(n, Ordering::SeqCst);
            return Ok(results);
        };
        Ok(calibrate_many(self.ctx.dist, cal, &self.space, points))
    }

    /// Makes `inc` the incumbent of the rows before this batch (the best of them, re-scored
    /// from its row's values, so a resumed run gets the same one).
    fn refresh_incumbent(
        &self,
        inc: &mut Option<Incumbent>,
        first_row: usize,
    ) -> anyhow::Result<()> {
        let log = self.log.lock().map_err(poisoned)?;
        // the rows before the batch (a resumed run's cached rows of this batch excepted)
        let before = log.rows.len().min(first_row);
        let Some(best) = Row::best(&log.rows[..before]) else {
            return Ok(());
        };
        if inc.as_ref().is_some_and(|i| i.index == best.index) {
            return Ok(());
        }
        let stages = self
            .exp
            .config
            .search
            .racing
            .as_ref()
            .map(|r| r.stages.clone());
        let upto = stages
            .and_then(|s| s.last().copied())
            .unwrap_or(self.scenarios.len());
        let ctrl = self.space.controller(&best.values);
        let (index, objective) = (best.index, best.objective);
        drop(log);
        *inc = Some(Incumbent::of(
            self.ctx.dist,
            self.exp,
            index,
            objective,
            &ctrl,
            &self.scenarios[..upto],
        ));
        self.episodes.fetch_add(upto, Ordering::SeqCst);
        Ok(())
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
