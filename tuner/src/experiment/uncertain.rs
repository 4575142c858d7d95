//! The uncertain plant of an experiment: the box of linear-plant parameters its scenarios
//! draw, and the plants of that box at which margins are evaluated.
//!
//! Every `[scenarios.vary]` key with a numeric range ([`Distribution::range`]) that changes
//! the linear model (a plant parameter or `friction.viscous`) spans one side of the box. A key
//! whose ends leave the linear model unchanged (friction levels, disturbances, references) is
//! not a side. The evaluation points are the nominal plant, every corner, and three interior
//! points (¼, ½, ¾) of every edge; `crate::analysis::robust` searches the margins over them.

use std::sync::{Arc, Mutex};

use super::scenarios::Distribution;
use super::{Experiment, ExperimentConfig, InputError};
use ehatune_sim::linear::LinearModel;
use ehatune_sim::prelude::PlantParams;
use serde::Serialize;

/// One side of the uncertain-plant box.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UncertainParameter {
    /// Its dotted key.
    pub key: String,
    /// Lowest value the scenarios draw.
    pub low: f64,
    /// Highest value the scenarios draw.
    pub high: f64,
    /// Whether the key takes whole numbers (a choice of integers, e.g. `plant.lag_samples`):
    /// a point of the box between two of them is the plant at the nearest.
    #[serde(skip)]
    pub integer: bool,
}

/// One plant of the box: its coordinates and its linear-model parameters.
#[derive(Debug, Clone)]
pub struct PlantPoint {
    /// Value of each box side (`None` for the nominal plant).
    pub values: Option<Vec<f64>>,
    /// The plant.
    pub plant: PlantParams,
    /// Its viscous friction coefficient B, N·s/m.
    pub viscous: f64,
}

impl PlantPoint {
    /// The linear model of this plant with sample time `ts` (s) and `delay_samples`.
    pub fn model(&self, ts: f64, delay_samples: u32) -> LinearModel {
        LinearModel::new(&self.plant, self.viscous, ts, delay_samples)
    }
}

/// An edge of the box: two corners differing in `axis`, and its interior points.
#[derive(Debug, Clone)]
pub struct Edge {
    /// The side along which the edge runs.
    pub axis: usize,
    /// Point indices at t = 0, ¼, ½, ¾, 1 along the edge.
    pub points: [usize; 5],
}

/// The box of plant parameters the scenarios draw.
#[derive(Debug, Clone)]
pub struct PlantBox {
    /// The sides of the box (empty: the plant is not uncertain).
    pub parameters: Vec<UncertainParameter>,
    /// Nominal plant first, then the 2^d corners, then the edge-interior points.
    pub points: Vec<PlantPoint>,
    /// The d·2^(d−1) edges.
    pub edges: Vec<Edge>,
    /// The linear models of the points, per sample time and delay.
    models: ModelCache,
}

/// The linear models of a box's points for each (sample time, delay) asked for, built once:
/// a model keeps its frequency response on the margin grid, so every candidate's margins
/// reuse it. A clone starts empty.
#[derive(Default)]
struct ModelCache(Mutex<Vec<(ModelKey, Arc<Vec<LinearModel>>)>>);

/// How many (sample time, delay) model sets a box keeps (≈ 1.3 MB each with their responses).
const MAX_KEPT_MODEL_SETS: usize = 8;

/// (sample time's bits, delay in samples).
type ModelKey = (u64, u32);

impl Clone for ModelCache {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for ModelCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ModelCache")
    }
}

impl PlantBox {
    /// The box of a plant that is not uncertain: its nominal plant alone.
    pub fn nominal(c: &ExperimentConfig) -> Self {
        Self {
            parameters: Vec::new(),
            points: vec![PlantPoint {
                values: None,
                plant: c.plant.clone(),
                viscous: c.friction.viscous,
            }],
            edges: Vec::new(),
            models: ModelCache::default(),
        }
    }

    /// The linear models of the points (in order) for sample time `ts` (s) and a delay of
    /// `delay_samples`, built on the first call for that pair.
    pub fn models(&self, ts: f64, delay_samples: u32) -> Arc<Vec<LinearModel>> {
        let key = (ts.to_bits(), delay_samples);
        let build = || {
            let models = self.points.iter().map(|p| p.model(ts, delay_samples));
            Arc::new(models.collect::<Vec<_>>())
        };
        let Ok(mut cache) = self.models.0.lock() else {
            return build();
        };
        if let Some((_, m)) = cache.iter().find(|(k, _)| *k == key) {
            return m.clone();
        }
        let m = build();
        // a tune asks for one pair; many pairs (a caller varying the sample time) are built
        // each time rather than kept without bound
        if cache.len() < MAX_KEPT_MODEL_SETS {
            cache.push((key, m.clone()));
        }
        m
    }

    /// The box of `exp`'s scenarios and its evaluation points. An end of a range that gives an
    /// invalid plant is an error naming the key.
    pub fn new(exp: &Experiment) -> Result<Self, InputError> {
        let mut b = Self::nominal(&exp.config);
        let nominal = b.points[0].clone();
        for (k, d) in &exp.config.scenarios.vary {
            let Some((low, high)) = Distribution::range(d) else {
                continue;
            };
            if low >= high {
                continue;
            }
            let integer = matches!(d, Distribution::Choice { values }
                if values.iter().all(|v| v.as_integer().is_some()));
            let p = UncertainParameter {
                key: k.clone(),
                low,
                high,
                integer,
            };
            let one = std::slice::from_ref(&p);
            let lo = Self::plant_at(exp, one, &[low])?;
            let hi = Self::plant_at(exp, one, &[high])?;
            let same = |q: &PlantPoint| q.plant == nominal.plant && q.viscous == nominal.viscous;
            if !(same(&lo) && same(&hi)) {
                b.parameters.push(p);
            }
        }
        let d = b.parameters.len();
        if d == 0 {
            return Ok(b);
        }
        for c in 0..(1usize << d) {
            let v = b.corner_values(c);
            b.points.push(Self::plant_at(exp, &b.parameters, &v)?);
        }
        for c in 0..(1usize << d) {
            for axis in (0..d).filter(|j| c >> j & 1 == 0) {
                let mut pts = [1 + c, 0, 0, 0, 1 + (c | 1 << axis)];
                for (k, t) in [0.25, 0.5, 0.75].into_iter().enumerate() {
                    let mut v = b.corner_values(c);
                    v[axis] = b.lerp(axis, t);
                    b.points.push(Self::plant_at(exp, &b.parameters, &v)?);
                    pts[k + 1] = b.points.len() - 1;
                }
                b.edges.push(Edge { axis, points: pts });
            }
        }
        Ok(b)
    }

    /// Whether the plant is uncertain at all (a box with at least one side).
    pub fn is_uncertain(&self) -> bool {
        !self.parameters.is_empty()
    }

    /// Side `j` at fraction `t` of its range.
    pub fn lerp(&self, j: usize, t: f64) -> f64 {
        let p = &self.parameters[j];
        p.low + t * (p.high - p.low)
    }

    /// The coordinates of corner `c` (bit j set: side j at its high end).
    fn corner_values(&self, c: usize) -> Vec<f64> {
        self.parameters
            .iter()
            .enumerate()
            .map(|(j, p)| if c >> j & 1 == 1 { p.high } else { p.low })
            .collect()
    }

    /// The plant of `exp` with `params` set to `values`.
    pub fn plant_at(
        exp: &Experiment,
        params: &[UncertainParameter],
        values: &[f64],
    ) -> Result<PlantPoint, InputError> {
        // (a key of whole numbers at the nearest)
        let whole = |p: &UncertainParameter, v: f64| p.integer && v.abs() < 9.0e15;
        let values: &[f64] = &(params.iter().zip(values))
            .map(|(p, &v)| if whole(p, v) { v.round() } else { v })
            .collect::<Vec<_>>();
        let draws: Vec<(String, toml::Value)> = params
            .iter()
            .zip(values)
            .map(|(p, &v)| {
                let v = match whole(p, v) {
                    true => toml::Value::Integer(v as i64),
                    false => toml::Value::Float(v),
                };
                (p.key.clone(), v)
            })
            .collect();
        let e = exp.variant(&draws, 0).map_err(|e| InputError::Key {
            path: exp.path.clone(),
            key: params
                .iter()
                .map(|p| format!("scenarios.vary.\"{}\"", p.key))
                .collect::<Vec<_>>()
                .join(", "),
            message: format!("the plant at the end of its range ({values:?}) is invalid: {e}"),
        })?;
        Ok(PlantPoint {
            values: Some(values.to_vec()),
            plant: e.config.plant,
            viscous: e.config.friction.viscous,
        })
    }
}
