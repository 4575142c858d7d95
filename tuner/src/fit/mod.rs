//! Fitting what a rig's nameplate does not say (friction, effective bulk modulus, damping,
//! leakage) to measured traces.
//!
//! Each trace is replayed closed-loop on the experiment's plant with the candidate's values:
//! the trace's `x_ref_m` is the reference, the experiment's `[controller]` with the trace's
//! `set` closes the loop, recorded `f_dis_n`/`q_dis_m3_s` act as disturbances, and the
//! simulated encoder reading is compared with `x_meas_m` ([`loss`]). A fit is a search like a
//! tune (the same problem, designs, optimizers, run folder): only the evaluator differs.
//!
//! - [`trace`]: reading and checking measured CSV traces;
//! - [`loss`]: the loss and its features;
//! - [`Fit`]: the loaded traces and the evaluator;
//! - [`sensitivity`]: the interval and identifiability of each fitted parameter.

pub mod bootstrap;
pub mod loss;
pub mod plan;
pub mod sensitivity;
pub mod trace;

use ehatune_sim::episode::{run, run_open_loop, EpisodeSetup, Observer, Outcome, Recorder, Sample};
use ehatune_sim::prelude::{Signal, SignalConfig};

use crate::distribute::Dist;
use crate::eval::CandidateResult;
use crate::experiment::fit::{FitConfig, LossWeights, TraceMode};
use crate::experiment::search::Bound;
use crate::experiment::{Experiment, InputError};
use loss::{measured_features, Features, ReplayObserver, TraceLoss};
use trace::Trace;

/// The traces of a fit experiment, loaded and checked, with their measured features.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The fitted keys, in the order of the search space.
    pub names: Vec<String>,
    /// Their search bounds (an integer key's values are whole numbers), in the same order.
    pub bounds: Vec<Bound>,
    /// Traces the loss is computed on.
    pub traces: Vec<Trace>,
    /// Held-out traces.
    pub holdout: Vec<Trace>,
    measured: Vec<Features>,
    measured_holdout: Vec<Features>,
    weights: LossWeights,
}

/// The loss of a replay that diverged or could not run (values invalid for the plant): a
/// fit whose best loss reaches it fitted nothing.
pub const INVALID_LOSS: f64 = 1e6;

/// What is wrong with a trace's `set`, without the scenario wording of [`Experiment::variant`]'s
/// errors (a trace is no scenario).
fn set_message(e: &InputError) -> String {
    let scenario = " (in scenario 0 drawn from [scenarios.vary])";
    match e {
        InputError::Key { key, message, .. } if key == "scenarios.vary" => message
            .trim_start_matches("scenario 0 draws an invalid value: ")
            .to_owned(),
        InputError::Key { key, message, .. } => {
            let key = key.trim_start_matches("scenarios.vary.");
            let message = message.strip_suffix(scenario).unwrap_or(message);
            format!("`{}`: {message}", key.trim_matches('"'))
        }
        other => other.to_string(),
    }
}

/// The `[fit]` section of `exp` (a fit experiment has one).
pub fn config(exp: &Experiment) -> Option<&FitConfig> {
    exp.config.fit.as_ref()
}

impl Fit {
    /// Loads the traces of `exp`'s `[fit]` section (`None` if it has none); every bad trace
    /// is an [`InputError`] naming the file, line and column.
    pub fn load(exp: &Experiment) -> Result<Option<Fit>, InputError> {
        let Some(cfg) = config(exp) else {
            return Ok(None);
        };
        let c = &exp.config;
        let dir = exp.path.parent().unwrap_or(std::path::Path::new("."));
        // each trace's `set` applied and validated now (a typo is an input error, not a fit
        // whose every replay is invalid), and its samples checked at the sample time of the
        // controller it ran with
        let read = |specs: &[crate::experiment::fit::TraceSpec],
                    section: &str|
         -> Result<Vec<(Trace, f64)>, InputError> {
            (specs.iter().enumerate())
                .map(|(i, s)| {
                    let draws: Vec<(String, toml::Value)> =
                        s.set.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
                    let v = exp.variant(&draws, 0).map_err(|e| InputError::Key {
                        path: exp.path.clone(),
                        key: format!("fit.{section}[{i}].set"),
                        message: format!("({}) {}", s.csv, set_message(&e)),
                    })?;
                    let ts = v.config.controller.sample_time;
                    Ok((trace::read(dir, s, ts, cfg.time_tolerance)?, ts))
                })
                .collect()
        };
        let traces = read(&cfg.traces, "traces")?;
        let holdout = read(&cfg.holdout, "holdout")?;
        let feats = |ts_: &[(Trace, f64)]| -> Vec<Features> {
            ts_.iter()
                .map(|(t, ts)| measured_features(t, &c.metrics, *ts, &c.encoder))
                .collect()
        };
        let (measured, measured_holdout) = (feats(&traces), feats(&holdout));
        let traces: Vec<Trace> = traces.into_iter().map(|t| t.0).collect();
        let holdout: Vec<Trace> = holdout.into_iter().map(|t| t.0).collect();
        Ok(Some(Fit {
            names: cfg.free.keys().cloned().collect(),
            bounds: cfg.free.values().cloned().collect(),
            measured,
            measured_holdout,
            traces,
            holdout,
            weights: cfg.loss.clone(),
        }))
    }

    /// The experiment of one replay: `exp` with the fitted `values` and the trace's overrides,
    /// and the episode setup that replays `trace` on it. `None` if the values are invalid for
    /// the experiment (e.g. static below Coulomb friction).
    fn replay_setup(
        &self,
        exp: &Experiment,
        values: &[f64],
        trace: &Trace,
    ) -> Option<(Experiment, ehatune_sim::episode::EpisodeSetup)> {
        let mut draws: Vec<(String, toml::Value)> = self
            .names
            .iter()
            .zip(&self.bounds)
            .zip(values)
            .map(|((n, b), v)| (n.clone(), b.toml(*v)))
            .collect();
        draws.extend(trace.spec.set.iter().map(|(k, v)| (k.clone(), v.clone())));
        let e = exp.variant(&draws, 0).ok()?;
        let mut setup = e.nominal_setup();
        let none = SignalConfig::default();
        setup.reference = Signal::new(&none, trace.table(&trace.x_ref_m));
        if let Some(f) = &trace.f_dis_n {
            setup.force = Signal::new(&none, trace.table(f));
        }
        if let Some(q) = &trace.q_dis_m3_s {
            setup.flow = Signal::new(&none, trace.table(q));
        }
        setup.duration_s = trace.duration_s();
        Some((e, setup))
    }

    /// Runs the replay `setup` of `trace` on `e`: closed-loop with `e`'s controller, or driven
    /// by the recorded command for an open-loop trace.
    fn run_trace<O: Observer>(
        e: &Experiment,
        setup: &EpisodeSetup,
        trace: &Trace,
        obs: &mut O,
    ) -> Outcome {
        let c = &e.config.controller;
        match (trace.spec.mode, &trace.u_v) {
            (TraceMode::OpenLoop, Some(u)) => run_open_loop(setup, c.sample_time, u, obs),
            _ => run(setup, c, obs),
        }
    }

    /// The loss of replaying `trace` (with measured features `measured`) at `values`.
    pub fn replay(
        &self,
        exp: &Experiment,
        values: &[f64],
        trace: &Trace,
        measured: &Features,
    ) -> Option<TraceLoss> {
        let (e, setup) = self.replay_setup(exp, values, trace)?;
        let c = &e.config;
        let mut obs = ReplayObserver::new(
            trace,
            &c.metrics,
            c.controller.sample_time,
            &c.encoder,
            c.plant.area,
        );
        let out = Self::run_trace(&e, &setup, trace, &mut obs);
        Some(obs.finish(out.diverged, measured, &self.weights))
    }

    /// Every sample of a replay of `trace` at `values` (for plots).
    pub fn samples(&self, exp: &Experiment, values: &[f64], trace: &Trace) -> Vec<Sample> {
        let Some((e, setup)) = self.replay_setup(exp, values, trace) else {
            return vec![];
        };
        let mut r = Recorder::default();
        Self::run_trace(&e, &setup, trace, &mut r);
        r.samples
    }

    /// The losses of each trace at each of `candidates` (SI values), `holdout` or not: in
    /// parallel over candidates × traces, gathered in order. `None` marks invalid values.
    pub fn losses(
        &self,
        dist: Dist<'_>,
        exp: &Experiment,
        candidates: &[Vec<f64>],
        holdout: bool,
    ) -> Vec<Vec<Option<TraceLoss>>> {
        let (traces, measured) = if holdout {
            (&self.holdout, &self.measured_holdout)
        } else {
            (&self.traces, &self.measured)
        };
        let nt = traces.len();
        // in parallel, and in an MPI run across the ranks
        let flat: Vec<Option<TraceLoss>> = dist.map(candidates.len() * nt, |k| {
            self.replay(exp, &candidates[k / nt], &traces[k % nt], &measured[k % nt])
        });
        flat.chunks(nt.max(1)).map(<[_]>::to_vec).collect()
    }

    /// The total loss of each candidate ([`INVALID_LOSS`] and infeasible where its values are invalid).
    pub fn objectives(
        &self,
        dist: Dist<'_>,
        exp: &Experiment,
        candidates: &[Vec<f64>],
    ) -> Vec<(f64, bool)> {
        self.losses(dist, exp, candidates, false)
            .iter()
            .map(|per| {
                if per.iter().any(Option::is_none) {
                    return (INVALID_LOSS, false);
                }
                (per.iter().flatten().map(|l| l.total).sum(), true)
            })
            .collect()
    }

    /// Candidates as search results (the objective is the loss; no scenarios were run).
    pub fn evaluate(
        &self,
        dist: Dist<'_>,
        exp: &Experiment,
        candidates: &[Vec<f64>],
        controllers: Vec<ehatune_sim::prelude::ControllerConfig>,
    ) -> Vec<CandidateResult> {
        self.objectives(dist, exp, candidates)
            .into_iter()
            .zip(controllers)
            .map(|((objective, feasible), controller)| {
                CandidateResult::unmeasured(controller, objective, feasible)
            })
            .collect()
    }
}
