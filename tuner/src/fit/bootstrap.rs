//! The fitted values' intervals at a stated confidence: a **parametric bootstrap**.
//!
//! The fit's loss is no likelihood (its features jump when encoder noise moves a settling
//! time by a sample), so no threshold on it has a confidence. What the bootstrap measures
//! instead is the question an interval answers: had the rig been recorded again, how far
//! would the fit have moved? Each replicate re-records every fitted trace from the fitted
//! model (the trace's reference, disturbances and controller; a fresh encoder-noise
//! realisation of its own seed stream, [`Stream::FitBootstrap`]), refits the values to those
//! recordings by Nelder-Mead from the fit (replaying them as the fit replays the rig's, with
//! the experiment's own noise seed), and keeps the refit. The spread of the refits gives each
//! value's standard error, a Student-t interval at the stated confidence on `replicates − 1`
//! degrees of freedom, and the correlation matrix. Replicates run in parallel (and across MPI
//! ranks), each refit on one worker: the result is the same on any thread count.
//!
//! What it does not see: a global search that stops in another valley than the truth's (the
//! refits start at the fit), and a rig the model class does not describe (the recordings are
//! re-made by the model; the mismatch alarm is for that).

use std::cell::Cell;

use argmin::core::{CostFunction, Error, Executor, State};
use argmin::solver::neldermead::NelderMead;
use ehatune_sim::episode::Recorder;
use serde::{Deserialize, Serialize};

use super::loss::measured_features;
use super::{Fit, INVALID_LOSS};
use crate::distribute::Dist;
use crate::experiment::fit::{IntervalConfig, TraceMode};
use crate::experiment::search::{Bound, Scale};
use crate::experiment::Experiment;
use crate::seeds::{self, Stream};

/// The first simplex's step of a refit, as a fraction of each value's search range (of its
/// logarithm for a log-scale bound).
pub const REFIT_STEP: f64 = 0.02;

/// What the bootstrap found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bootstrap {
    /// Refits that ran (a replicate whose re-recording or refit failed is left out).
    pub replicates: usize,
    /// The intervals' confidence.
    pub confidence: f64,
    /// The Student-t quantile the standard errors are multiplied by.
    pub t_quantile: f64,
    /// Each replicate's refitted values, in the fit's order.
    pub refits: Vec<Vec<f64>>,
    /// The standard error of each value (the refits' standard deviation).
    pub std_error: Vec<f64>,
    /// The mean of the refits minus the fit, per value: the bootstrap's estimate of the
    /// fit's bias.
    pub bias: Vec<f64>,
    /// The correlation of the refitted values, row and column in the fit's order.
    pub correlation: Vec<Vec<f64>>,
    /// Replays the bootstrap ran.
    pub replays: usize,
}

impl Fit {
    /// The fitted traces as the model at `values` records them again: each replayed (as the
    /// fit replays it: closed-loop, or driven by its command) with the noise stream of
    /// `replicate` and read back as a measurement (reading, and the pressure and command where
    /// the trace has them). `None` if the values are invalid for a trace.
    pub fn rerecorded(&self, exp: &Experiment, values: &[f64], replicate: usize) -> Option<Fit> {
        let mut traces = Vec::with_capacity(self.traces.len());
        let mut measured = Vec::with_capacity(self.traces.len());
        for (i, trace) in self.traces.iter().enumerate() {
            let (e, mut setup) = self.replay_setup(exp, values, trace)?;
            let stream = Stream::FitBootstrap {
                replicate,
                trace: i,
            };
            setup.noise_seed = seeds::seed(exp.config.seed, stream);
            let mut r = Recorder::default();
            Self::run_trace(&e, &setup, trace, &mut r);
            let mut t = trace.clone();
            let pick = |k: usize, f: fn(&ehatune_sim::episode::Sample) -> f64, old: f64| {
                r.samples.get(k).map_or(old, f)
            };
            for k in 0..t.len() {
                t.x_meas_m[k] = pick(k, |s| s.x_meas_m, t.x_meas_m[k]);
            }
            if let Some(dp) = &mut t.dp_pa {
                for (k, v) in dp.iter_mut().enumerate() {
                    *v = pick(k, |s| s.dp_pa, *v);
                }
            }
            // (an open-loop trace keeps the command that drove it)
            if let (Some(u), TraceMode::ClosedLoop) = (&mut t.u_v, t.spec.mode) {
                for (k, v) in u.iter_mut().enumerate() {
                    *v = pick(k, |s| s.u_v, *v);
                }
            }
            let c = &e.config;
            let ts = c.controller.sample_time;
            measured.push(measured_features(&t, &c.metrics, ts, &c.encoder));
            traces.push(t);
        }
        Some(Fit {
            names: self.names.clone(),
            bounds: self.bounds.clone(),
            traces,
            holdout: vec![],
            measured,
            measured_holdout: vec![],
            weights: self.weights.clone(),
        })
    }

    /// The total loss of the fitted traces at `values`, replayed one after another on this
    /// thread ([`INVALID_LOSS`] where a replay cannot run).
    fn loss_here(&self, exp: &Experiment, values: &[f64]) -> f64 {
        let mut sum = 0.0;
        for (t, m) in self.traces.iter().zip(&self.measured) {
            match self.replay(exp, values, t, m) {
                Some(l) => sum += l.total,
                None => return INVALID_LOSS,
            }
        }
        sum.min(INVALID_LOSS)
    }
}

/// A value from its refit coordinate: `z` ranges of its bound (of the log range for a log
/// scale) from the start. `None` outside the bounds. A whole-number key (a lag) stays at the
/// fit's value: the refits measure the spread of the continuous values given it.
fn value_at(start: f64, z: f64, b: &Bound) -> Option<f64> {
    if b.integer {
        return Some(start);
    }
    let v = match b.scale {
        Scale::Log => start * (z * (b.high / b.low).ln()).exp(),
        _ => start + z * (b.high - b.low),
    };
    (b.low..=b.high).contains(&v).then_some(v)
}

/// A refit's cost: the loss of the re-recorded traces, counting replays.
struct Refit<'a> {
    fit: &'a Fit,
    exp: &'a Experiment,
    start: &'a [f64],
    bounds: &'a [&'a Bound],
    replays: Cell<usize>,
}

impl Refit<'_> {
    fn values(&self, z: &[f64]) -> Option<Vec<f64>> {
        (self.start.iter().zip(z).zip(self.bounds))
            .map(|((&s, &z), b)| value_at(s, z, b))
            .collect()
    }
}

impl CostFunction for Refit<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, z: &Vec<f64>) -> Result<f64, Error> {
        let Some(v) = self.values(z) else {
            return Ok(INVALID_LOSS);
        };
        self.replays.set(self.replays.get() + self.fit.traces.len());
        Ok(self.fit.loss_here(self.exp, &v))
    }
}

/// Refits `fit`'s values by Nelder-Mead (`iterations` at most) from `start` moved by
/// [`REFIT_STEP`] of each range, up or down as `signs` says (bit j: parameter j down), so that
/// every refit has to find the minimum as the fit did rather than stay where it starts: the
/// values and the replays run. `None` if the solver fails.
fn refit(
    fit: &Fit,
    exp: &Experiment,
    start: &[f64],
    bounds: &[&Bound],
    iterations: usize,
    signs: u64,
) -> Option<(Vec<f64>, usize)> {
    let n = start.len();
    // a move that would leave the bounds goes the other way
    let step = |j: usize, z: f64, up: bool| {
        let s = if up { REFIT_STEP } else { -REFIT_STEP };
        match value_at(start[j], z + s, bounds[j]) {
            Some(_) => z + s,
            None => z - s,
        }
    };
    let z0: Vec<f64> = (0..n).map(|j| step(j, 0.0, signs >> j & 1 == 0)).collect();
    let z0: Vec<f64> = (z0.iter().enumerate())
        .map(|(j, &z)| match value_at(start[j], z, bounds[j]) {
            Some(_) => z,
            None => 0.0,
        })
        .collect();
    let mut simplex = vec![z0.clone()];
    for j in 0..n {
        let mut z = z0.clone();
        z[j] = step(j, z0[j], z0[j] <= 0.0);
        simplex.push(z);
    }
    let cost = Refit {
        fit,
        exp,
        start,
        bounds,
        replays: Cell::new(0),
    };
    let nm = NelderMead::new(simplex).with_sd_tolerance(1e-3).ok()?;
    let res = Executor::new(cost, nm)
        .configure(|s| s.max_iters(iterations as u64))
        .run()
        .ok()?;
    let z = res.state().get_best_param()?.clone();
    let cost = res.problem.problem.as_ref()?;
    Some((cost.values(&z)?, cost.replays.get()))
}

/// The bootstrap of `fit` at its best values `best` (bounds in the fit's order).
pub fn bootstrap(
    dist: Dist<'_>,
    fit: &Fit,
    exp: &Experiment,
    best: &[f64],
    bounds: &[&Bound],
    cfg: &IntervalConfig,
) -> Option<Bootstrap> {
    if cfg.replicates < 2 {
        return None;
    }
    let runs: Vec<Option<(Vec<f64>, usize)>> = dist.map(cfg.replicates, |b| {
        let again = fit.rerecorded(exp, best, b)?;
        let stream = Stream::FitBootstrap {
            replicate: b,
            trace: usize::from(u16::MAX),
        };
        let signs = seeds::seed(exp.config.seed, stream);
        refit(&again, exp, best, bounds, cfg.iterations, signs)
    });
    let replays =
        runs.iter().flatten().map(|r| r.1).sum::<usize>() + cfg.replicates * fit.traces.len();
    let refits: Vec<Vec<f64>> = runs.into_iter().flatten().map(|r| r.0).collect();
    let m = refits.len();
    if m < 2 {
        return None;
    }
    let n = best.len();
    let mean: Vec<f64> = (0..n)
        .map(|j| refits.iter().map(|r| r[j]).sum::<f64>() / m as f64)
        .collect();
    let cov = |j: usize, k: usize| {
        refits
            .iter()
            .map(|r| (r[j] - mean[j]) * (r[k] - mean[k]))
            .sum::<f64>()
            / (m - 1) as f64
    };
    let std_error: Vec<f64> = (0..n).map(|j| cov(j, j).sqrt()).collect();
    let correlation = (0..n)
        .map(|j| {
            (0..n)
                .map(|k| match (j == k, std_error[j] * std_error[k]) {
                    (true, _) => 1.0,
                    (false, s) if s > 0.0 => (cov(j, k) / s).clamp(-1.0, 1.0),
                    _ => 0.0,
                })
                .collect()
        })
        .collect();
    Some(Bootstrap {
        replicates: m,
        confidence: cfg.confidence,
        t_quantile: crate::stats::t_of(cfg.confidence, m - 1),
        bias: (0..n).map(|j| mean[j] - best[j]).collect(),
        refits,
        std_error,
        correlation,
        replays,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refit_coordinates_stay_inside_the_bounds() {
        let lin = Bound {
            low: 5.0,
            high: 40.0,
            scale: Scale::Linear,
            integer: false,
        };
        assert_eq!(value_at(10.0, 0.0, &lin), Some(10.0));
        assert_eq!(value_at(10.0, 0.1, &lin), Some(13.5));
        assert_eq!(value_at(10.0, -0.2, &lin), None);
        let log = Bound {
            low: 1e8,
            high: 1e9,
            scale: Scale::Log,
            integer: false,
        };
        let v = value_at(2e8, 0.5, &log).unwrap_or(f64::NAN);
        assert!((v / (2e8 * 10f64.sqrt()) - 1.0).abs() < 1e-12, "{v}");
        assert_eq!(value_at(5e8, 0.5, &log), None);
    }
}
