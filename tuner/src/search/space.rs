//! The search space over the gain-scheduled controller family, and sweep designs.
//!
//! The experiment's `[search]` table names the free parameters of the general
//! [`ControllerKind::Scheduled`] controller with their bounds and scale; every other parameter
//! keeps its value from `[controller]` (converted to the scheduled family, so a `kind = "nl-p"`
//! base is 585 + 3000 V/m inside ±5 µm with no integral). Optimizers see a vector in the unit
//! cube; [`SearchSpace::decode`] is the one place it becomes a controller.

use ehatune_sim::prelude::{ControllerConfig, ControllerKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use crate::experiment::search::{Bound, Design, Free, SearchConfig};

/// The free parameters (in name order) over a fixed base controller.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchSpace {
    /// Names of the free parameters, sorted.
    pub names: Vec<String>,
    /// What each is.
    free: Vec<Free>,
    bounds: Vec<Bound>,
    base: ControllerConfig,
}

impl SearchSpace {
    /// The space of `cfg.free` around `base` (converted to the scheduled family).
    pub fn new(cfg: &SearchConfig, base: &ControllerConfig) -> Self {
        Self {
            names: cfg.free.keys().cloned().collect(),
            // a name that is neither was refused when the experiment was checked
            free: cfg.free.keys().filter_map(|n| Free::of(n)).collect(),
            bounds: cfg.free.values().cloned().collect(),
            base: base.as_scheduled(),
        }
    }

    /// Number of free parameters.
    pub fn dim(&self) -> usize {
        self.names.len()
    }

    /// The parameter values (SI) of a point of the unit cube (clamped into it; whole numbers
    /// for an integer key).
    pub fn values(&self, u: &[f64]) -> Vec<f64> {
        self.bounds.iter().zip(u).map(|(b, &x)| b.at(x)).collect()
    }

    /// The point of the unit cube of parameter values (the inverse of [`SearchSpace::values`]).
    pub fn unit(&self, values: &[f64]) -> Vec<f64> {
        (self.bounds.iter().zip(values))
            .map(|(b, &v)| b.unit(v))
            .collect()
    }

    /// The controller at a point of the unit cube.
    pub fn decode(&self, u: &[f64]) -> ControllerConfig {
        self.controller(&self.values(u))
    }

    /// The controller with the free parameters set to `values` (SI, in name order).
    pub fn controller(&self, values: &[f64]) -> ControllerConfig {
        let mut c = self.base.clone();
        for (free, &v) in self.free.iter().zip(values) {
            if let Free::Gain(g) = free {
                g.set(&mut c, v);
            }
        }
        c.kind = ControllerKind::Scheduled;
        c
    }

    /// `KEY=VALUE` overrides for the free parameters that are experiment keys.
    pub fn overrides(&self, values: &[f64]) -> Vec<String> {
        (self.free.iter().zip(values))
            .filter_map(|(f, v)| match f {
                Free::Key(k) => Some(format!("{k}={v}")),
                Free::Gain(_) => None,
            })
            .collect()
    }

    /// The design's points in the unit cube, in order; deterministic in `seed`.
    pub fn design(&self, cfg: &SearchConfig, seed: u64) -> Vec<Vec<f64>> {
        let d = self.dim();
        if d == 0 {
            return vec![vec![]];
        }
        let n = cfg.candidates;
        match cfg.design {
            Design::Grid => {
                let k = cfg.grid_points;
                let total = k.saturating_pow(d as u32).min(10_000_000);
                (0..total)
                    .map(|mut i| {
                        (0..d)
                            .map(|_| {
                                let j = i % k;
                                i /= k;
                                j as f64 / (k - 1) as f64
                            })
                            .collect()
                    })
                    .collect()
            }
            Design::Random => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                (0..n)
                    .map(|_| (0..d).map(|_| rng.gen::<f64>()).collect())
                    .collect()
            }
            Design::Lhs => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut cols: Vec<Vec<f64>> = Vec::with_capacity(d);
                for _ in 0..d {
                    let mut perm: Vec<usize> = (0..n).collect();
                    for i in (1..n).rev() {
                        perm.swap(i, rng.gen_range(0..=i));
                    }
                    cols.push(
                        perm.iter()
                            .map(|&p| (p as f64 + rng.gen::<f64>()) / n as f64)
                            .collect(),
                    );
                }
                (0..n)
                    .map(|i| cols.iter().map(|c| c[i]).collect())
                    .collect()
            }
            Design::Sobol => {
                let s = (seed ^ (seed >> 32)) as u32;
                (0..n)
                    .map(|i| {
                        (0..d)
                            .map(|j| f64::from(sobol_burley::sample(i as u32, j as u32, s)))
                            .collect()
                    })
                    .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::search::Scale;
    use std::collections::BTreeMap;

    fn cfg() -> SearchConfig {
        let mut free = BTreeMap::new();
        free.insert(
            "kp".into(),
            Bound {
                low: 300.0,
                high: 1200.0,
                scale: Scale::Linear,
                integer: false,
            },
        );
        free.insert(
            "switch_threshold".into(),
            Bound {
                low: 2e-6,
                high: 2e-5,
                scale: Scale::Log,
                integer: false,
            },
        );
        SearchConfig {
            free,
            candidates: 64,
            ..Default::default()
        }
    }

    #[test]
    fn decode_maps_linear_and_log_bounds() {
        let s = SearchSpace::new(&cfg(), &ControllerConfig::default());
        assert_eq!(s.names, vec!["kp", "switch_threshold"]);
        let v = s.values(&[0.5, 0.5]);
        assert!((v[0] - 750.0).abs() < 1e-9);
        assert!((v[1] - (2e-6f64 * 2e-5).sqrt()).abs() < 1e-15);
        let c = s.decode(&[2.0, -1.0]);
        assert_eq!((c.kp, c.switch_threshold), (1200.0, 2e-6));
        assert_eq!(c.kind, ControllerKind::Scheduled);
        assert_eq!(c.switched_gain, 0.0, "base P has no switched gain");
    }

    #[test]
    fn designs_fill_the_cube_deterministically() {
        let s = SearchSpace::new(&cfg(), &ControllerConfig::default());
        for design in [Design::Random, Design::Lhs, Design::Sobol] {
            let c = SearchConfig { design, ..cfg() };
            let a = s.design(&c, 5);
            assert_eq!(a, s.design(&c, 5));
            assert_eq!(a.len(), 64);
            assert!(a.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
            // every tenth of each axis is visited
            for j in 0..2 {
                for b in 0..10 {
                    assert!(
                        a.iter().any(|p| (p[j] * 10.0).floor() as usize == b),
                        "{design:?}"
                    );
                }
            }
        }
        let g = s.design(
            &SearchConfig {
                design: Design::Grid,
                grid_points: 3,
                ..cfg()
            },
            0,
        );
        assert_eq!(g.len(), 9);
        assert_eq!(g[4], vec![0.5, 0.5]);
    }

    #[test]
    fn bad_bounds_are_named() {
        let mut c = cfg();
        c.free.insert(
            "ki".into(),
            Bound {
                low: 10.0,
                high: 1.0,
                scale: Scale::Linear,
                integer: false,
            },
        );
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("search.free.ki"));
        let mut c = cfg();
        c.free.insert(
            "blend".into(),
            Bound {
                low: 0.0,
                high: 1e-6,
                scale: Scale::Log,
                integer: false,
            },
        );
        assert!(c.validate().unwrap_err().to_string().contains("log-scale"));
        let mut c = cfg();
        c.free.insert(
            "gain".into(),
            Bound {
                low: 0.0,
                high: 1.0,
                scale: Scale::Linear,
                integer: false,
            },
        );
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .contains("search.free.gain"));
    }

    /// An integer key splits the unit interval evenly between its whole numbers, and a value's
    /// point maps back to it.
    #[test]
    fn an_integer_key_takes_whole_numbers_in_equal_shares() {
        let b = Bound {
            low: 0.0,
            high: 3.0,
            scale: Scale::Linear,
            integer: true,
        };
        let at: Vec<f64> = [0.0, 0.24, 0.26, 0.5, 0.74, 0.76, 1.0, 7.0, f64::NAN]
            .iter()
            .map(|&u| b.at(u))
            .collect();
        assert_eq!(at, [0.0, 0.0, 1.0, 2.0, 2.0, 3.0, 3.0, 3.0, 2.0]);
        for v in [0.0, 1.0, 2.0, 3.0] {
            assert_eq!(b.at(b.unit(v)), v);
        }
        assert_eq!(b.toml(2.0), toml::Value::Integer(2));
        let c = Bound {
            integer: false,
            ..b
        };
        assert_eq!(c.at(0.5), 1.5);
        assert_eq!(c.toml(1.5), toml::Value::Float(1.5));
    }
}
