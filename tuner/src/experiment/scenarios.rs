//! The `[scenarios]` section: how many scenarios, and a distribution per dotted key. The values
//! of scenario `i` of seed `s` are drawn here from (s, i) alone; `crate::scenarios` turns them
//! into episode setups.

use std::collections::BTreeMap;

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, LogNormal, Normal};
use serde::{Deserialize, Serialize};

/// A distribution of one key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "dist", rename_all = "lowercase", deny_unknown_fields)]
pub enum Distribution {
    /// Uniform on [low, high]; or around the value the experiment's files give the key (a
    /// rig.toml's nameplate, a fitted.toml's fit): `rel = 0.2` for ±20 % of it, `widen = 3.0`
    /// for three times the fit's interval on each side (`[fitted]`, written by `ehatune fit`),
    /// both for the wider of the two.
    Uniform {
        /// Lower bound (absent: from `rel` or `widen`).
        #[serde(default = "unset", skip_serializing_if = "is_unset")]
        low: f64,
        /// Upper bound (absent: from `rel` or `widen`).
        #[serde(default = "unset", skip_serializing_if = "is_unset")]
        high: f64,
        /// Half-width relative to the key's value, e.g. 0.2 for ±20 %.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rel: Option<f64>,
        /// Multiple of the fit's interval (`[fitted]`) on each side of the key's value.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        widen: Option<f64>,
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
        #[schemars(with = "Vec<serde_json::Value>")]
        values: Vec<toml::Value>,
    },
}

fn default_count() -> usize {
    16
}

fn unset() -> f64 {
    f64::NAN
}

fn is_unset(x: &f64) -> bool {
    x.is_nan()
}

/// The experiment's `[scenarios]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Number of scenarios. Default 16.
    #[serde(default = "default_count")]
    pub count: usize,
    /// Distribution per dotted key: `dist` names it, its fields follow (`"plant.mass" = { dist = "uniform", low = 18.0, high = 25.0 }`).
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
            Distribution::Uniform { low, high, .. } if low.is_nan() || high.is_nan() => Err(
                "uniform needs low and high, or rel (relative to the key's value), or widen (of the fit's interval)".into(),
            ),
            Distribution::Uniform { low, high, .. } if !(fin(*low) && fin(*high) && low <= high) => {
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

    /// Whether a uniform range is given twice (bounds and `rel` or `widen`).
    pub fn overdetermined(&self) -> bool {
        matches!(self, Distribution::Uniform { low, high, rel, widen }
            if (rel.is_some() || widen.is_some()) && !(low.is_nan() && high.is_nan()))
    }

    /// Fills a relative (`rel`) or fit-widened (`widen`) uniform range from the key's
    /// `value` and, for `widen`, the fit's interval `fitted` of it; the error says what is
    /// missing or wrong.
    pub fn resolve(
        &mut self,
        value: Option<f64>,
        fitted: Option<(f64, f64)>,
    ) -> Result<(), String> {
        let Distribution::Uniform {
            low,
            high,
            rel,
            widen,
        } = self
        else {
            return Ok(());
        };
        if rel.is_none() && widen.is_none() || !(low.is_nan() || high.is_nan()) {
            // an absolute range, or one resolved already (a scenario's variant of it)
            return Ok(());
        }
        let v = value.ok_or("rel and widen need a numeric value of the key in the experiment")?;
        let (mut lo, mut hi) = (v, v);
        if let Some(r) = *rel {
            if !(r.is_finite() && r > 0.0 && r < 1.0) {
                return Err(format!("rel must be in (0, 1) (got {r})"));
            }
            lo = lo.min(v - r * v.abs());
            hi = hi.max(v + r * v.abs());
        }
        if let Some(w) = *widen {
            if !(w.is_finite() && w > 0.0) {
                return Err(format!("widen must be a number > 0 (got {w})"));
            }
            let (a, b) = fitted.ok_or(
                "widen needs the fit's interval of the key: include the fitted.toml `ehatune fit` wrote (its [fitted] table)",
            )?;
            lo = lo.min(v - w * (v - a).max(0.0));
            hi = hi.max(v + w * (b - v).max(0.0));
        }
        // resolved: an absolute range from here on (what the manifest records and a resume
        // or a reproduction reads back)
        (*low, *high, *rel, *widen) = (lo, hi, None, None);
        Ok(())
    }

    /// The numeric range this distribution draws from: `uniform` its bounds, `normal` its
    /// truncation bounds or else mean ± 3σ, `lognormal` median·e^(±3σ), a `choice` of numbers
    /// its smallest and largest; `None` for a choice of non-numbers.
    pub fn range(&self) -> Option<(f64, f64)> {
        match self {
            Distribution::Uniform { low, high, .. } => Some((*low, *high)),
            Distribution::Normal {
                mean,
                std,
                low,
                high,
            } => Some((
                low.unwrap_or(mean - 3.0 * std),
                high.unwrap_or(mean + 3.0 * std),
            )),
            Distribution::Lognormal { median, sigma } => {
                Some((median * (-3.0 * sigma).exp(), median * (3.0 * sigma).exp()))
            }
            Distribution::Choice { values } => {
                let xs: Option<Vec<f64>> = values
                    .iter()
                    .map(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                    .collect();
                let xs = xs?;
                let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                lo.is_finite().then_some((lo, hi))
            }
        }
    }

    /// The value at fraction `u` ∈ [0, 1] of this distribution's support: a choice's
    /// ⌊u·n⌋-th value, else `u` of the way across [`Distribution::range`]. What the worst-case
    /// search and the sensitivity analysis move over.
    pub fn at(&self, u: f64) -> toml::Value {
        let u = u.clamp(0.0, 1.0);
        if let Distribution::Choice { values } = self {
            let i = ((u * values.len() as f64) as usize).min(values.len() - 1);
            return values[i].clone();
        }
        let (lo, hi) = self.range().unwrap_or((0.0, 0.0));
        toml::Value::Float(lo + u * (hi - lo))
    }

    /// Whether this is a choice among listed values (a discrete key).
    pub fn is_choice(&self) -> bool {
        matches!(self, Distribution::Choice { .. })
    }

    /// One draw of this distribution.
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> toml::Value {
        let f = match self {
            Distribution::Uniform { low, high, .. } => low + (high - low) * rng.gen::<f64>(),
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

impl ScenarioConfig {
    /// The values of scenario `index` of seed `seed` (keys in sorted order) and its noise seed:
    /// from the ChaCha8 stream `index` of key `seed` alone.
    pub fn draw_values(&self, seed: u64, index: usize) -> (Vec<(String, toml::Value)>, u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index as u64);
        let draws = self
            .vary
            .iter()
            .map(|(key, dist)| (key.clone(), dist.draw(&mut rng)))
            .collect();
        (draws, rng.next_u64())
    }
}

/// `e` with a hint where a continuous distribution drew a fraction for a whole-number key
/// (`plant.lag_samples`, `controller.delay_samples`): such a key is varied as a choice.
pub(super) fn whole_number_hint(
    e: super::InputError,
    vary: &BTreeMap<String, Distribution>,
) -> super::InputError {
    let super::InputError::Key { path, key, message } = e else {
        return e;
    };
    let whole = [
        "expected u32",
        "expected u64",
        "expected usize",
        "expected i64",
    ];
    let continuous = (vary.get(&key)).is_some_and(|d| !matches!(d, Distribution::Choice { .. }));
    let message = if continuous && whole.iter().any(|w| message.contains(w)) {
        format!(
            "{message}; a whole-number key is varied as a choice of integers, e.g. \
             `\"{key}\" = {{ dist = \"choice\", values = [0, 1, 2] }}`"
        )
    } else {
        message
    };
    super::InputError::Key { path, key, message }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::experiment::Experiment;

    fn load_error(vary: &str) -> String {
        let text = format!("duration_s = 1.0\n[scenarios]\ncount = 4\n[scenarios.vary]\n{vary}\n");
        match Experiment::from_str(&text, Path::new("x.toml"), &[]) {
            Ok(_) => "loaded".into(),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_fraction_drawn_for_a_whole_number_key_suggests_a_choice() {
        let e = load_error("\"plant.lag_samples\" = { dist = \"uniform\", low = 0.0, high = 3.0 }");
        assert!(
            e.contains("plant.lag_samples") && e.contains("expected u32"),
            "{e}"
        );
        assert!(
            e.contains("varied as a choice of integers")
                && e.contains("\"plant.lag_samples\" = { dist = \"choice\""),
            "{e}"
        );
        // a choice of integers loads; a bad value of a real key gets no such hint
        let ok = load_error("\"plant.lag_samples\" = { dist = \"choice\", values = [0, 2] }");
        assert_eq!(ok, "loaded");
        let neg = load_error("\"plant.mass\" = { dist = \"uniform\", low = -2.0, high = -1.0 }");
        assert!(
            neg.contains("plant.mass") && !neg.contains("choice"),
            "{neg}"
        );
    }
}
