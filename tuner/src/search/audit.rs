//! A resumed run's rows on disk are replayed, not re-evaluated: their checksum chain says
//! they are whole, not that ehatune wrote them. So once the replay is over, the best
//! replayed row, the one that decides the result, is scored again exactly as it was the
//! first time (its row, stage and the rows before its batch, so racing and its seeds are
//! the same), and must give the objective on disk to the last bit. A merge of shards is
//! such a resume, so a shard edited and re-chained by hand is found too.

use super::problem::{poisoned, Problem};
use super::{Row, Stage};

/// The best row replayed from disk: what [`Problem::audit`] scores again.
#[derive(Debug, Clone)]
pub struct Replayed {
    index: usize,
    point: Vec<f64>,
    stage: Stage,
    batch_first: usize,
    objective: f64,
}

impl Problem<'_> {
    /// Notes row `index` (point `u` of the cube, proposed at `stage` in a batch starting at
    /// row `batch_first`), replayed with `objective`, if it is the best replayed so far.
    pub(super) fn note_replayed(
        &self,
        index: usize,
        u: &[f64],
        stage: Stage,
        batch_first: usize,
        objective: f64,
    ) -> anyhow::Result<()> {
        let mut best = self.replayed_best.lock().map_err(poisoned)?;
        if best.as_ref().is_none_or(|b| objective < b.objective) {
            *best = Some(Replayed {
                index,
                point: u.to_vec(),
                stage,
                batch_first,
                objective,
            });
        }
        Ok(())
    }

    /// Scores the best replayed row again; an error if its objective differs from the one on
    /// disk. Nothing to do for a run that replayed nothing.
    pub fn audit(&self) -> anyhow::Result<()> {
        let Some(r) = self.replayed_best.lock().map_err(poisoned)?.clone() else {
            return Ok(());
        };
        let before = self.rows_before(r.batch_first)?;
        let best_before = Row::best(&before).cloned();
        let (results, _) = self.score(
            std::slice::from_ref(&r.point),
            r.index,
            r.stage,
            best_before.as_ref(),
        )?;
        let now = results.first().map_or(f64::NAN, |x| x.objective);
        if now.to_bits() != r.objective.to_bits() {
            anyhow::bail!(
                "row {} of evaluations.csv holds objective {}, but the same candidate scores {now} when evaluated again: the rows on disk were edited (and their checksum chain re-made) or come from another build of ehatune; they cannot be trusted: start a new run",
                r.index,
                r.objective
            );
        }
        Ok(())
    }
}
