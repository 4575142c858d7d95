//! The fit-specific parts of a run: its search space comes from `[fit] free` (its traces,
//! the scorer, are loaded before the run folder is made), and it ends with `fitted.toml` and
//! `fit.json`.

use std::path::Path;

use crate::error::UsageError;
use crate::experiment::fit::TraceMode;
use crate::experiment::search::SearchConfig;
use crate::experiment::Experiment;
use crate::fit::bootstrap::bootstrap;
use crate::fit::sensitivity::{slices, with_bootstrap};
use crate::runfolder::fit::{write_fitted, FitSummary, TraceResult};
use crate::runfolder::{self as folder, Mode};
use crate::search::{Problem, Row, Scorer};

/// The search settings of a run: a fit searches `[fit] free` with the `[search]` design and
/// optimizer.
pub fn search_config(exp: &Experiment, mode: Mode) -> Result<SearchConfig, UsageError> {
    let c = &exp.config;
    if mode != Mode::Fit {
        return Ok(c.search.clone());
    }
    let fit = c.fit.as_ref().ok_or_else(|| {
        UsageError::new(format!(
            "{} has no [fit] section: `ehatune fit` needs the keys to fit and the traces (see experiments/fit/)",
            exp.path.display()
        ))
    })?;
    Ok(SearchConfig {
        free: fit.free.clone(),
        ..c.search.clone()
    })
}

/// What the mismatch alarm adds when closed-loop traces carry their command.
pub const OPEN_LOOP_HINT: &str = "if the rig's controller is not exactly the experiment's (a lag, a filter, other gains or sample time), replay the traces open loop: `mode = \"open-loop\"` on each trace drives the model with the recorded `u_v`, so the fit no longer needs a model of the controller";

/// For a fit: the intervals, the per-trace and held-out losses at the best row, `fit.json`
/// and `fitted.toml` in `dir` (`None`: an MPI rank that writes nothing, but computes its
/// share). Returns the replays it ran.
pub fn finish(problem: &Problem<'_>, best_row: &Row, dir: Option<&Path>) -> anyhow::Result<usize> {
    let Scorer::Traces(fit) = &problem.scorer else {
        return Ok(0);
    };
    let exp = problem.experiment();
    let Some(cfg) = exp.config.fit.as_ref() else {
        return Ok(0);
    };
    if best_row.objective >= crate::fit::INVALID_LOSS {
        return Err(UsageError::new(format!(
            "{}: the fit found no candidate that replays every trace (best loss {:e}: a replay diverged or the values were invalid everywhere); no fitted.toml is written: check each trace's `set`, its columns and units, and the [fit.free] bounds",
            exp.path.display(),
            best_row.objective
        ))
        .into());
    }
    let bounds: Vec<_> = fit.bounds.iter().collect();
    let best = &best_row.values;
    let mut parameters = slices(problem.dist(), fit, exp, best, &bounds, best_row.objective);
    let boot = bootstrap(problem.dist(), fit, exp, best, &bounds, &cfg.intervals);
    if let Some(b) = &boot {
        with_bootstrap(&mut parameters, b);
    }
    let per = |holdout: bool| -> Vec<TraceResult> {
        let specs = if holdout { &cfg.holdout } else { &cfg.traces };
        let losses = fit.losses(problem.dist(), exp, std::slice::from_ref(best), holdout);
        specs
            .iter()
            .zip(losses.into_iter().next().unwrap_or_default())
            .map(|(s, loss)| TraceResult {
                csv: s.csv.clone(),
                loss,
            })
            .collect()
    };
    let (traces, holdout) = (per(false), per(true));
    let mut mismatch = crate::runfolder::fit::mismatch(&traces, &holdout);
    // a closed-loop replay trusts the controller model: say what takes it out of the fit
    let closed_with_command = (fit.traces.iter().chain(&fit.holdout))
        .any(|t| t.spec.mode == TraceMode::ClosedLoop && t.u_v.is_some());
    if !mismatch.is_empty() && closed_with_command {
        mismatch.push(OPEN_LOOP_HINT.to_owned());
    }
    // (a noise the model lacks: not a matter of the controller model)
    let readings = (cfg.traces.iter().chain(&cfg.holdout))
        .zip(fit.traces.iter().chain(&fit.holdout))
        .map(|(s, t)| (s.csv.as_str(), t.x_meas_m.as_slice()));
    mismatch.extend(crate::runfolder::fit::noise_alarm(
        readings,
        exp.config.encoder.noise,
    ));
    let summary = FitSummary {
        loss: best_row.objective,
        parameters,
        mismatch,
        bootstrap: boot,
        traces,
        holdout,
    };
    if let Some(dir) = dir {
        folder::write_json(&dir.join(folder::FIT), &summary)?;
        let source = exp.path.display().to_string();
        let model = toml::Value::try_from(exp.config.friction.model)?;
        write_fitted(&dir.join(folder::FITTED), &summary, &source, model.clone())?;
        if let Some(to) = &cfg.write_fitted {
            let beside = exp.path.parent().unwrap_or(Path::new(".")).join(to);
            write_fitted(&beside, &summary, &source, model)?;
        }
    }
    let n = fit.traces.len() + fit.holdout.len();
    let booted = summary.bootstrap.as_ref().map_or(0, |b| b.replays);
    Ok(n * (1 + 2 * crate::fit::sensitivity::STEPS.len() * fit.names.len()) + booted)
}
