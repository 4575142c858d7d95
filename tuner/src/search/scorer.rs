//! What scores a candidate, chosen once when a run starts ([`Scorer::of`]) and recorded in
//! its manifest ([`Scoring`]): its episodes on the tuning scenarios (raced over them with
//! `[search.racing]`), the paper table run with its experiment keys (a friction
//! calibration), or the loss of replays of measured traces (a fit). The [`Problem`](super::Problem)
//! keeps the log, the budget, the cache of a resumed run and the stage; it asks its scorer
//! for every batch and never asks which one it has.

use std::sync::Mutex;

use ehatune_sim::prelude::ControllerConfig;
use serde::{Deserialize, Serialize};

use super::calibration::{calibrate_many, Calibration};
use super::problem::{Row, Stage};
use super::race::{self, Incumbent};
use super::space::SearchSpace;
use crate::context::Mode;
use crate::distribute::Dist;
use crate::eval::{evaluate_many, CandidateResult};
use crate::experiment::search::Racing;
use crate::experiment::Experiment;
use crate::fit::Fit;
use crate::scenarios::Scenario;

/// Which scorer a run used (the manifest's `scoring`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scoring {
    /// Episodes on the tuning scenarios.
    Scenarios,
    /// The paper table (a friction calibration).
    PaperTable,
    /// Replays of measured traces (a fit).
    Traces,
}

/// Scoring on the tuning scenarios, raced over them when `[search.racing]` has stages.
pub struct Scenarios {
    /// The tuning scenarios.
    pub set: Vec<Scenario>,
    /// The racing (only when it has more than one stage: one stage races nothing).
    racing: Option<Racing>,
    /// The incumbent of the batches so far (rebuilt when the best row changes).
    incumbent: Mutex<Option<Incumbent>>,
}

/// The scorer of a run.
pub enum Scorer {
    /// Episodes on the tuning scenarios.
    Scenarios(Scenarios),
    /// The paper table run with the candidate's experiment keys.
    PaperTable(Calibration),
    /// The loss of replays of the measured traces.
    Traces(Fit),
}

/// One batch, as the problem hands it to its scorer.
pub struct Batch<'b> {
    /// Where its episodes run.
    pub dist: Dist<'b>,
    /// The experiment.
    pub exp: &'b Experiment,
    /// The search space.
    pub space: &'b SearchSpace,
    /// The candidates, points of the unit cube.
    pub points: &'b [Vec<f64>],
    /// The row of the first.
    pub first_row: usize,
    /// The stage that proposed them.
    pub stage: Stage,
    /// The best of the rows before the batch.
    pub best_before: Option<&'b Row>,
}

fn poisoned<T>(_: T) -> anyhow::Error {
    anyhow::anyhow!("a worker thread panicked")
}

impl Scorer {
    /// The scorer of a `mode` run of `exp` on the tuning `scenarios`: a fit's traces (loaded
    /// and checked now, before anything is written), an experiment with a `[calibration]`
    /// section's paper table, or else the scenarios.
    pub fn of(exp: &Experiment, mode: Mode, scenarios: Vec<Scenario>) -> anyhow::Result<Self> {
        if mode == Mode::Fit {
            if let Some(fit) = Fit::load(exp)? {
                return Ok(Scorer::Traces(fit));
            }
        }
        if let Some(cal) = Calibration::of(exp) {
            return Ok(Scorer::PaperTable(cal));
        }
        let racing = (exp.config.search.racing.clone()).filter(|r| r.stages.len() > 1);
        Ok(Scorer::Scenarios(Scenarios {
            set: scenarios,
            racing,
            incumbent: Mutex::new(None),
        }))
    }

    /// Which it is.
    pub fn scoring(&self) -> Scoring {
        match self {
            Scorer::Scenarios(_) => Scoring::Scenarios,
            Scorer::PaperTable(_) => Scoring::PaperTable,
            Scorer::Traces(_) => Scoring::Traces,
        }
    }

    /// Episodes each candidate takes, when that is fixed (not raced): its scenarios or its
    /// traces (none for the paper table, whose runs are not episodes of the experiment).
    pub fn per_candidate(&self) -> Option<usize> {
        match self {
            Scorer::Scenarios(s) if s.racing.is_some() => None,
            Scorer::Scenarios(s) => Some(s.set.len()),
            Scorer::PaperTable(_) => Some(0),
            Scorer::Traces(f) => Some(f.traces.len()),
        }
    }

    /// Whether a candidate scored at `stage` scores the same whatever its batch, its row and
    /// the rows before it (it is not raced there).
    pub fn scores_alone(&self, stage: Stage) -> bool {
        match self {
            Scorer::Scenarios(s) => s.racing_at(stage).is_none(),
            Scorer::PaperTable(_) | Scorer::Traces(_) => true,
        }
    }

    /// The candidates of `b` scored, in order, and the episodes that took.
    pub fn score(&self, b: &Batch<'_>) -> anyhow::Result<(Vec<CandidateResult>, usize)> {
        match self {
            Scorer::Scenarios(s) => s.score(b),
            Scorer::PaperTable(cal) => Ok((calibrate_many(b.dist, cal, b.space, b.points), 0)),
            Scorer::Traces(fit) => {
                let values: Vec<Vec<f64>> = b.points.iter().map(|u| b.space.values(u)).collect();
                let ctrls = b.points.iter().map(|u| b.space.decode(u)).collect();
                let n = values.len() * fit.traces.len();
                Ok((fit.evaluate(b.dist, b.exp, &values, ctrls), n))
            }
        }
    }
}

impl Scenarios {
    fn score(&self, b: &Batch<'_>) -> anyhow::Result<(Vec<CandidateResult>, usize)> {
        let ctrls: Vec<ControllerConfig> = b.points.iter().map(|u| b.space.decode(u)).collect();
        let Some(racing) = self.racing_at(b.stage) else {
            let n = ctrls.len() * self.set.len();
            return Ok((evaluate_many(b.dist, b.exp, &ctrls, &self.set), n));
        };
        let mut inc = self.incumbent.lock().map_err(poisoned)?;
        let rebuilt = self.refresh(&mut inc, b, racing);
        let (results, n) = race::evaluate(
            b.dist,
            b.exp,
            racing,
            &ctrls,
            &self.set,
            inc.as_ref(),
            b.first_row,
        );
        Ok((results, n + rebuilt))
    }

    /// The racing of candidates that `stage` proposes, if they are raced.
    fn racing_at(&self, stage: Stage) -> Option<&Racing> {
        (self.racing.as_ref()).filter(|r| !r.design_only || stage == Stage::Design)
    }

    /// Makes `inc` the incumbent of the rows before the batch (the best of them, re-scored
    /// from its row's values, so a resumed run gets the same one); returns the episodes that
    /// took.
    fn refresh(&self, inc: &mut Option<Incumbent>, b: &Batch<'_>, racing: &Racing) -> usize {
        let Some(best) = b.best_before else {
            return 0;
        };
        if inc.as_ref().is_some_and(|i| i.index == best.index) {
            return 0;
        }
        let upto = racing.stages.last().copied().unwrap_or(self.set.len());
        let ctrl = b.space.controller(&best.values);
        *inc = Some(Incumbent::of(
            b.dist,
            b.exp,
            best.index,
            best.objective,
            &ctrl,
            &self.set[..upto],
        ));
        upto
    }
}
