//! Stochastic scenarios: one draw of everything uncertain in an experiment.
//!
//! The experiment's `[scenarios]` table gives a `count` and, under `[scenarios.vary]`, a
//! distribution for any key of the experiment by its dotted path (the same paths as `--set`):
//!
//! ```toml
//! [scenarios]
//! count = 32
//! [scenarios.vary]
//! "friction.coulomb" = { dist = "uniform", low = 9.04, high = 13.56 }
//! "friction.static" = { dist = "normal", mean = 20.5, std = 2.0, low = 16.0, high = 25.0 }
//! "plant.bulk_modulus" = { dist = "lognormal", median = 2.1e8, sigma = 0.15 }
//! "plant.mass" = { dist = "choice", values = [20.0, 40.0] }
//! "reference.steps" = { dist = "choice", values = [[{ time_s = 0.0, size = 0.01 }], [{ time_s = 0.0, size = 1e-6 }]] }
//! ```
//!
//! Scenario `i` of an experiment with seed `s` is drawn from the ChaCha8 stream `i` of key `s`
//! alone (keys in sorted order), so the set is the same whatever the thread count or the order
//! in which scenarios are built or evaluated.

use std::collections::BTreeMap;
use std::path::Path;

use ehatune_sim::episode::EpisodeSetup;
use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, LogNormal, Normal};
use serde::{Deserialize, Serialize};

use crate::experiment::{apply_value, Experiment, ExperimentConfig, InputError};

/// A distribution of one key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "lowercase", deny_unknown_fields)]
pub enum Distribution {
    /// Uniform on [low, high].
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// Normal, optionally truncated to [low, high] (by rejection).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
        /// Optional lower truncation.
        #[serde(default)]
        low: Option<f64>,
        /// Optional upper truncation.
        #[serde(default)]
        high: Option<f64>,
    },
    /// Log-normal with the given median and σ of the log.
    Lognormal {
        /// Median (e^μ).
        median: f64,
        /// σ of ln(x).
        sigma: f64,
    },
    /// One of a list of values (any TOML value: numbers, arrays, tables), equally likely.
    Choice {
        /// The values.
        values: Vec<toml::Value>,
    },
}

fn default_count() -> usize {
    16
}

/// The experiment's `[scenarios]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Number of scenarios. Default 16.
    #[serde(default = "default_count")]
    pub count: usize,
    /// Distribution per dotted key.
    #[serde(default)]
    pub vary: BTreeMap<String, Distribution>,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            count: default_count(),
            vary: BTreeMap::new(),
        }
    }
}

impl Distribution {
    /// Checks the parameters; the error is (what is wrong).
    pub fn check(&self) -> Result<(), String> {
        let fin = |x: f64| x.is_finite();
        match self {
            Distribution::Uniform { low, high } if !(fin(*low) && fin(*high) && low <= high) => {
                Err(format!(
                    "uniform needs finite low <= high (got {low}, {high})"
                ))
            }
            Distribution::Normal {
                mean,
                std,
                low,
                high,
            } => {
                if !(fin(*mean) && fin(*std) && *std >= 0.0) {
                    return Err(format!(
                        "normal needs a finite mean and std >= 0 (got {mean}, {std})"
                    ));
                }
                if low.iter().chain(high.iter()).any(|b| !b.is_finite()) {
                    return Err("normal truncation bounds must be finite".into());
                }
                if let (Some(l), Some(h)) = (low, high) {
                    if l >= h || *mean < *l || *mean > *h {
                        return Err(format!(
                            "normal truncation needs low < high around the mean (got {l}, {h})"
                        ));
                    }
                }
                Ok(())
            }
            Distribution::Lognormal { median, sigma }
                if !(fin(*median) && *median > 0.0 && fin(*sigma) && *sigma >= 0.0) =>
            {
                Err(format!(
                    "lognormal needs median > 0 and sigma >= 0 (got {median}, {sigma})"
                ))
            }
            Distribution::Choice { values } if values.is_empty() => {
                Err("choice needs at least one value".into())
            }
            _ => Ok(()),
        }
    }

    fn draw(&self, rng: &mut ChaCha8Rng) -> toml::Value {
        let f = match self {
            Distribution::Uniform { low, high } => low + (high - low) * rng.gen::<f64>(),
            Distribution::Normal {
                mean,
                std,
                low,
                high,
            } => {
                let n = Normal::new(*mean, *std)
                    .unwrap_or_else(|_| Normal::new(*mean, 0.0).expect("std 0 is valid"));
                let (lo, hi) = (
                    low.unwrap_or(f64::NEG_INFINITY),
                    high.unwrap_or(f64::INFINITY),
                );
                let mut x = n.sample(rng);
                for _ in 0..1000 {
                    if (lo..=hi).contains(&x) {
                        break;
                    }
                    x = n.sample(rng);
                }
                x.clamp(lo, hi)
            }
            Distribution::Lognormal { median, sigma } => LogNormal::new(median.ln(), *sigma)
                .map(|d| d.sample(rng))
                .unwrap_or(*median),
            Distribution::Choice { values } => {
                return values[rng.gen_range(0..values.len())].clone()
            }
        };
        toml::Value::Float(f)
    }
}

/// One drawn scenario, ready to simulate with any controller.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Its index in the set.
    pub index: usize,
    /// The values drawn, by key (sorted).
    pub draws: Vec<(String, toml::Value)>,
    /// The episode setup (plant, encoder, signals) of this draw.
    pub setup: EpisodeSetup,
    /// Time of the last reference change, s.
    pub step_time_s: f64,
    /// Disturbance event times, s.
    pub events: Vec<f64>,
}

/// Draws scenario `index` of `exp` with seed `seed`: from (seed, index) alone.
pub fn draw(exp: &Experiment, seed: u64, index: usize) -> Result<Scenario, InputError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    let mut table = exp.table.clone();
    let mut draws = Vec::with_capacity(exp.config.scenarios.vary.len());
    for (key, dist) in &exp.config.scenarios.vary {
        let v = dist.draw(&mut rng);
        apply_value(&mut table, key, v.clone()).map_err(|(k, message)| InputError::Key {
            path: exp.path.clone(),
            key: format!("scenarios.vary.\"{k}\""),
            message,
        })?;
        draws.push((key.clone(), v));
    }
    let noise_seed = rng.next_u64();
    let config: ExperimentConfig =
        crate::experiment::deserialize(toml::Value::Table(table.clone()), &exp.path)
            .map_err(|e| relabel(e, index))?;
    let mut e = Experiment::from_config(config, &exp.path).map_err(|e| relabel(e, index))?;
    e.table = table;
    let mut setup = e.nominal_setup();
    setup.noise_seed = noise_seed;
    Ok(Scenario {
        index,
        draws,
        setup,
        step_time_s: e.step_time_s(),
        events: e.event_times(),
    })
}

fn relabel(e: InputError, index: usize) -> InputError {
    match e {
        InputError::Key { path, key, message } => InputError::Key {
            path,
            key,
            message: format!("{message} (in scenario {index} drawn from [scenarios.vary])"),
        },
        InputError::Invalid { path, error } => InputError::Key {
            path,
            key: "scenarios.vary".into(),
            message: format!("scenario {index} draws an invalid value: {error}"),
        },
        other => other,
    }
}

/// Draws scenarios `0..count` (in index order).
pub fn draw_set(exp: &Experiment, seed: u64, count: usize) -> Result<Vec<Scenario>, InputError> {
    (0..count).map(|i| draw(exp, seed, i)).collect()
}

/// Validates the `[scenarios]` table of a loaded experiment: parameters and that draws apply.
pub fn validate(exp: &Experiment, path: &Path) -> Result<(), InputError> {
    let bad = |key: String, message: String| InputError::Key {
        path: path.to_owned(),
        key,
        message,
    };
    if exp.config.scenarios.count == 0 {
        return Err(bad(
            "scenarios.count".into(),
            "0: needs at least one scenario".into(),
        ));
    }
    for (k, d) in &exp.config.scenarios.vary {
        d.check()
            .map_err(|m| bad(format!("scenarios.vary.\"{k}\""), m))?;
    }
    draw(exp, exp.config.seed, 0).map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"
seed = 7
[reference]
steps = [{ time_s = 0.0, size = 0.01 }]
[scenarios]
count = 8
[scenarios.vary]
"friction.coulomb" = { dist = "uniform", low = 9.0, high = 14.0 }
"friction.static" = { dist = "normal", mean = 20.5, std = 2.0, low = 16.0, high = 25.0 }
"plant.bulk_modulus" = { dist = "lognormal", median = 2.1e8, sigma = 0.2 }
"plant.mass" = { dist = "choice", values = [20.0, 40.0] }
"#;

    fn exp(text: &str) -> Experiment {
        Experiment::from_str(text, Path::new("s.toml"), &[]).unwrap()
    }

    fn key(s: &[Scenario]) -> Vec<String> {
        s.iter().map(|x| format!("{:?}", x.draws)).collect()
    }

    #[test]
    fn same_seed_same_set_other_seed_other_set() {
        let e = exp(TEXT);
        for seed in [0u64, 1, 7, u64::MAX] {
            let a = draw_set(&e, seed, 8).unwrap();
            let b = draw_set(&e, seed, 8).unwrap();
            assert_eq!(key(&a), key(&b));
            let c = draw_set(&e, seed.wrapping_add(1), 8).unwrap();
            assert_ne!(key(&a), key(&c));
        }
    }

    #[test]
    fn scenario_depends_on_its_index_only() {
        let e = exp(TEXT);
        let set = draw_set(&e, 3, 8).unwrap();
        for i in (0..8).rev() {
            assert_eq!(
                format!("{:?}", draw(&e, 3, i).unwrap().draws),
                format!("{:?}", set[i].draws)
            );
        }
    }

    #[test]
    fn draws_respect_bounds_and_reach_the_plant() {
        let e = exp(TEXT);
        for s in draw_set(&e, 11, 64).unwrap() {
            let fr = s.setup.plant.friction();
            assert!((9.0..=14.0).contains(&fr.coulomb));
            assert!((16.0..=25.0).contains(&fr.static_level));
            let m = s.setup.plant.params().mass;
            assert!(m == 20.0 || m == 40.0);
        }
    }

    #[test]
    fn bad_distribution_and_bad_key_are_named() {
        let t = TEXT.replace("low = 9.0, high = 14.0", "low = 14.0, high = 9.0");
        let e = Experiment::from_str(&t, Path::new("s.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("friction.coulomb") && e.contains("low <= high"),
            "{e}"
        );
        let t = TEXT.replace("\"plant.mass\"", "\"plant.masss\"");
        let e = Experiment::from_str(&t, Path::new("s.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("masss"), "{e}");
    }
}
