//! Many candidates scored on one scenario set: what a binding's optimizer (Optuna, scipy)
//! asks of ehatune instead of one `simulate --scenarios N` process per trial.
//!
//! Each candidate is scored exactly as `simulate --scenarios N --seed S` scores the
//! experiment's controller (the same scenarios, episodes, margins and score), so the numbers
//! agree bit for bit; the candidates × scenarios episodes are one parallel job, gathered in
//! index order, so the thread count never changes a number.

use ehatune_sim::prelude::{ControllerConfig, ControllerKind};
use serde::Serialize;

use crate::distribute::Dist;
use crate::error::UsageError;
use crate::eval::CandidateResult;
use crate::experiment::search::{Free, Scale};
use crate::experiment::{Experiment, InputError};
use crate::search::SearchSpace;

/// One free parameter of the experiment's `[search.free]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FreeParameter {
    /// Its name (a gain, or a dotted experiment key).
    pub name: String,
    /// Lower bound, SI.
    pub low: f64,
    /// Upper bound, SI.
    pub high: f64,
    /// How the search maps the unit interval onto it.
    pub scale: Scale,
    /// Its unit, for a gain.
    pub unit: Option<&'static str>,
    /// Whether it is a gain of the controller (a candidate can set it) rather than an
    /// experiment key (a calibration's or a fit's).
    pub gain: bool,
}

/// The experiment's free parameters, in the order of `[search.free]` (by name), which is the
/// order of a candidate's values in [`candidate_at`].
pub fn free(e: &Experiment) -> Vec<FreeParameter> {
    (e.config.search.free.iter())
        .map(|(name, b)| {
            let gain = match Free::of(name) {
                Some(Free::Gain(g)) => Some(g),
                _ => None,
            };
            FreeParameter {
                name: name.clone(),
                low: b.low,
                high: b.high,
                scale: b.scale,
                unit: gain.map(|g| g.unit()),
                gain: gain.is_some(),
            }
        })
        .collect()
}

/// The candidate with the free parameters at `values` (SI, in [`free`]'s order) over the
/// experiment's `[controller]` in the scheduled family: the controller a tune evaluates for
/// the row with these values.
pub fn candidate_at(e: &Experiment, values: &[f64]) -> anyhow::Result<ControllerConfig> {
    let names: Vec<&String> = e.config.search.free.keys().collect();
    if values.len() != names.len() {
        return Err(UsageError::new(format!(
            "a candidate of {} values: the experiment has {} free parameters ({})",
            values.len(),
            names.len(),
            list(&names)
        ))
        .into());
    }
    if let Some(k) = names.iter().find(|n| n.contains('.')) {
        return Err(InputError::Key {
            path: e.path.clone(),
            key: format!("search.free.{k}"),
            message: "an experiment key, not a gain: a candidate sets controller gains; \
                      set experiment keys when loading the experiment"
                .into(),
        }
        .into());
    }
    if let Some((n, v)) = names.iter().zip(values).find(|(_, v)| !v.is_finite()) {
        return Err(
            UsageError::new(format!("candidate value {n} = {v}: not a finite number")).into(),
        );
    }
    let c = SearchSpace::new(&e.config.search, &e.config.controller).controller(values);
    checked(e, c)
}

/// The candidate with controller keys `keys` (`(key, TOML value)`, e.g. `("kp", "600.0")`)
/// set on the experiment's `[controller]` in the scheduled family, as a tune's candidates
/// are (a `kind` key among them chooses another family). Keys are checked as `controller.*`
/// overrides are: an unknown key or a wrong type is an input error naming it.
pub fn candidate_with(
    e: &Experiment,
    keys: &[(String, String)],
) -> anyhow::Result<ControllerConfig> {
    let mut base = e.config.controller.as_scheduled();
    base.kind = ControllerKind::Scheduled;
    let sets: Vec<String> = (keys.iter())
        .map(|(k, v)| format!("controller.{k}={v}"))
        .collect();
    let refs: Vec<&String> = sets.iter().collect();
    let c = super::overridden(base, &refs, &e.path)?;
    checked(e, c)
}

/// `c` if it is a controller the simulator takes.
fn checked(e: &Experiment, c: ControllerConfig) -> anyhow::Result<ControllerConfig> {
    c.validate().map_err(|error| InputError::Invalid {
        path: e.path.clone(),
        error,
    })?;
    Ok(c)
}

fn list(names: &[&String]) -> String {
    match names.is_empty() {
        true => "none".into(),
        false => names
            .iter()
            .map(|s| s.as_str())
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// Candidates scored on one scenario set.
#[derive(Debug, Clone)]
pub struct Evaluated {
    /// The scenario seed.
    pub seed: u64,
    /// How many scenarios each candidate ran.
    pub scenarios: usize,
    /// One result per candidate, in candidate order.
    pub results: Vec<CandidateResult>,
}

/// Scores every controller of `ctrls` on the same `scenarios` scenarios (default the
/// experiment's `scenarios.count`) of `seed` (default the experiment's), each as
/// `simulate --scenarios N --seed S` scores one; runs on the caller's thread pool.
pub fn evaluate(
    e: &Experiment,
    ctrls: &[ControllerConfig],
    scenarios: Option<usize>,
    seed: Option<u64>,
) -> anyhow::Result<Evaluated> {
    let n = scenarios.unwrap_or(e.config.scenarios.count);
    super::check_count(n)?;
    let seed = seed.unwrap_or(e.config.seed);
    let set = crate::scenarios::draw_set(e, seed, n)?;
    Ok(Evaluated {
        seed,
        scenarios: n,
        results: crate::eval::evaluate_many(Dist::LOCAL, e, ctrls, &set),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn default_experiment() -> Experiment {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/default.toml");
        Experiment::load(&p, &["scenarios.count=4".into()]).expect("default experiment")
    }

    #[test]
    fn a_candidate_scores_as_simulate_scores_the_same_controller() {
        let e = default_experiment();
        let values: Vec<f64> = free(&e).iter().map(|f| 0.5 * (f.low + f.high)).collect();
        let c = candidate_at(&e, &values).expect("candidate");
        let by_keys: Vec<(String, String)> = (free(&e).iter().zip(&values))
            .map(|(f, v)| (f.name.clone(), format!("{v:?}")))
            .collect();
        assert_eq!(candidate_with(&e, &by_keys).expect("keys"), c);
        let got = evaluate(&e, std::slice::from_ref(&c), Some(4), Some(7)).expect("evaluate");
        let alone = e.clone().with_controller(c).expect("controller");
        let set = crate::scenarios::draw_set(&alone, 7, 4).expect("scenarios");
        let want = crate::simulate::simulate_scenarios(&alone, &set, 7);
        assert_eq!(got.results[0].objective.to_bits(), want.objective.to_bits());
        assert_eq!(got.results[0].aggregate(), Some(&want.aggregate));
    }

    #[test]
    fn a_wrong_candidate_is_refused_with_its_name() {
        let e = default_experiment();
        let short = candidate_at(&e, &[1.0]).expect_err("one value");
        assert!(short.to_string().contains("5 free parameters"), "{short}");
        let bad = candidate_with(&e, &[("kpp".into(), "1.0".into())]).expect_err("unknown key");
        assert!(bad.to_string().contains("kpp"), "{bad}");
        let nan = candidate_at(&e, &[f64::NAN, 0.0, 1e-5, 0.0, 2e-6]).expect_err("NaN");
        assert!(nan.to_string().contains("not a finite number"), "{nan}");
    }
}
