//! Margins over the uncertain plant: the linearised loop at every gain the schedule can apply,
//! for every plant the experiment's scenarios can draw, reduced to its worst gain and phase
//! margin and where they occur.
//!
//! **The box** ([`crate::experiment::uncertain`]): every `[scenarios.vary]` key with a
//! numeric range that changes the linear model (a plant parameter or `friction.viscous`) spans
//! one side: `uniform` its `[low, high]`; `normal` its truncation bounds, else mean ± 3σ;
//! `lognormal` median·e^(±3σ); a `choice` of numbers its smallest and largest.
//!
//! **The search.** The margins are evaluated at the nominal plant, at every corner of the box
//! and at three interior points (¼, ½, ¾) of every edge. Along an edge where an interior point
//! is lower than both its neighbours (a margin that is not monotone in that parameter), a
//! golden-section search in that bracket refines the minimum to 1 % of the edge. For the EHA
//! the margins fall monotonically with the mass and rise with the bulk modulus and damping (the
//! hydraulic natural frequency ω_nh = √(2β_eA²/(M·V_0)) sets the phase crossover), so the
//! minimum is at a corner and the edge points confirm it; the tests compare the search with a
//! dense grid over the box.

use std::collections::BTreeMap;

use ehatune_sim::linear::{LinearModel, Margins};
use ehatune_sim::prelude::ControllerConfig;
use rayon::prelude::*;
use serde::Serialize;

use super::MarginModel;
use crate::experiment::uncertain::{PlantBox, PlantPoint, UncertainParameter};
use crate::experiment::Experiment;

/// The worst value of one margin over the box, and the plant where it occurs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Worst {
    /// The margin (dB or degrees); `None` for a gain margin: infinite everywhere; for a phase
    /// margin: no gain crossover somewhere.
    pub value: Option<f64>,
    /// The box coordinates of that plant (empty: the nominal plant).
    pub at: BTreeMap<String, f64>,
}

/// The margins of one region of the schedule over the box.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RegionRobust {
    /// Proportional gain, V/m.
    pub gain_v_per_m: f64,
    /// Integral gain, V/(m·s).
    pub integral_gain_v_per_m_s: f64,
    /// Margins at the nominal plant (the margin model in use).
    pub nominal: Margins,
    /// Smallest gain margin over the box, dB.
    pub worst_gain_margin: Worst,
    /// Smallest phase margin over the box, degrees.
    pub worst_phase_margin: Worst,
}

/// Margins of a controller over the uncertain plant, for one margin model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustMargins {
    /// The loop the margins are of.
    pub margin_model: MarginModel,
    /// The box.
    pub parameters: Vec<UncertainParameter>,
    /// Plants evaluated per region (nominal, corners, edge points, refinements).
    pub plants_evaluated: usize,
    /// One entry per region, from large |error| to small.
    pub regions: Vec<RegionRobust>,
}

/// The order of a margin from worst to best: `None` is +∞ for a gain margin, −∞ for a phase
/// margin (no crossover is a failed constraint).
fn key(v: Option<f64>, gain: bool) -> f64 {
    match v {
        Some(x) => x,
        None if gain => f64::INFINITY,
        None => f64::NEG_INFINITY,
    }
}

/// The margins of `ctrl` under `model` over the uncertain plant of `exp`.
pub fn robust_margins(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    model: MarginModel,
) -> RobustMargins {
    let bx = exp.plant_box();
    let lin =
        |p: &PlantPoint| LinearModel::new(&p.plant, p.viscous, ctrl.sample_time, ctrl.delay_samples);
    let models: Vec<LinearModel> = bx.points.iter().map(lin).collect();
    let gains = ctrl.regions();
    let np = models.len();
    // every region at every plant, in parallel (a single candidate of a Nelder-Mead step
    // would leave cores idle) and gathered in order
    let all: Vec<Margins> = (0..gains.len() * np)
        .into_par_iter()
        .map(|k| model.margins(&models[k % np], gains[k / np].0, gains[k / np].1))
        .collect();
    let mut evaluated = np;
    let mut regions = Vec::new();
    for (r, &(kp, ki)) in gains.iter().enumerate() {
        let ms = &all[r * np..(r + 1) * np];
        let mut worst = |gain: bool| -> Worst {
            let get = |m: &Margins| {
                if gain {
                    m.gain_margin_db
                } else {
                    m.phase_margin_deg
                }
            };
            let mut best = (get(&ms[0]), &bx.points[0]);
            for (m, p) in ms.iter().zip(&bx.points) {
                if key(get(m), gain) < key(best.0, gain) {
                    best = (get(m), p);
                }
            }
            let mut refined: Option<(Option<f64>, PlantPoint)> = None;
            for e in &bx.edges {
                let v: Vec<f64> = e.points.iter().map(|&i| key(get(&ms[i]), gain)).collect();
                let Some(k) = (1..4).find(|&k| v[k] < v[k - 1] && v[k] < v[k + 1]) else {
                    continue;
                };
                let base = bx.points[e.points[0]].values.clone().unwrap_or_default();
                // inside a box whose corners are valid plants; a probe that is not is skipped
                let probe = |t: f64| -> Probe {
                    let mut vals = base.clone();
                    vals[e.axis] = bx.lerp(e.axis, t);
                    let p = PlantBox::plant_at(exp, &bx.parameters, &vals).ok()?;
                    let m = get(&model.margins(&lin(&p), kp, ki));
                    Some((key(m, gain), m, p))
                };
                let (found, n) = golden(probe, (k - 1) as f64 / 4.0, (k + 1) as f64 / 4.0);
                evaluated += n;
                let better = refined
                    .as_ref()
                    .map_or(key(best.0, gain), |r| key(r.0, gain));
                if let Some(found) = found.filter(|f| f.0 < better) {
                    refined = Some((found.1, found.2));
                }
            }
            let (value, at) = match &refined {
                Some((m, p)) if key(*m, gain) < key(best.0, gain) => (*m, p),
                _ => (best.0, best.1),
            };
            Worst {
                value,
                at: coordinates(bx, at),
            }
        };
        let gm = worst(true);
        let pm = worst(false);
        regions.push(RegionRobust {
            gain_v_per_m: kp,
            integral_gain_v_per_m_s: ki,
            nominal: ms[0],
            worst_gain_margin: gm,
            worst_phase_margin: pm,
        });
    }
    RobustMargins {
        margin_model: model,
        parameters: bx.parameters.clone(),
        plants_evaluated: evaluated,
        regions,
    }
}

fn coordinates(bx: &PlantBox, p: &PlantPoint) -> BTreeMap<String, f64> {
    p.values
        .iter()
        .flat_map(|v| bx.parameters.iter().zip(v))
        .map(|(q, v)| (q.key.clone(), *v))
        .collect()
}

type Probe = Option<(f64, Option<f64>, PlantPoint)>;

/// Golden-section search for the minimum of a probe's first value on t ∈ [a, b] (edge
/// fractions), to 1 % of the edge: the lowest probe and the number of plants built.
fn golden(f: impl Fn(f64) -> Probe, mut a: f64, mut b: f64) -> (Probe, usize) {
    let r = (5f64.sqrt() - 1.0) / 2.0;
    let score = |p: &Probe| p.as_ref().map_or(f64::INFINITY, |p| p.0);
    let mut c = b - r * (b - a);
    let mut d = a + r * (b - a);
    let mut pc = f(c);
    let mut pd = f(d);
    let mut n = 2;
    while b - a > 0.01 {
        if score(&pc) < score(&pd) {
            b = d;
            d = c;
            pd = pc;
            c = b - r * (b - a);
            pc = f(c);
        } else {
            a = c;
            c = d;
            pc = pd;
            d = a + r * (b - a);
            pd = f(d);
        }
        n += 1;
    }
    (if score(&pc) < score(&pd) { pc } else { pd }, n)
}

impl RobustMargins {
    /// (worst GM dB, worst PM deg) per region: what the constraints check.
    pub fn per_region(&self) -> Vec<(Option<f64>, Option<f64>)> {
        self.regions
            .iter()
            .map(|r| (r.worst_gain_margin.value, r.worst_phase_margin.value))
            .collect()
    }

    /// The smallest gain margin over regions and plants, with its region index (`None`:
    /// infinite everywhere).
    pub fn min_gain_margin(&self) -> Option<(usize, &Worst)> {
        self.regions
            .iter()
            .enumerate()
            .filter(|(_, r)| r.worst_gain_margin.value.is_some())
            .min_by(|a, b| {
                key(a.1.worst_gain_margin.value, true)
                    .total_cmp(&key(b.1.worst_gain_margin.value, true))
            })
            .map(|(i, r)| (i, &r.worst_gain_margin))
    }

    /// The smallest phase margin over regions and plants, with its region index.
    pub fn min_phase_margin(&self) -> Option<(usize, &Worst)> {
        self.regions
            .iter()
            .enumerate()
            .min_by(|a, b| {
                key(a.1.worst_phase_margin.value, false)
                    .total_cmp(&key(b.1.worst_phase_margin.value, false))
            })
            .map(|(i, r)| (i, &r.worst_phase_margin))
    }
}

/// The linear model of `ctrl` on the plant of the box at `at` (empty: the nominal plant).
pub fn linear_model_at(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    at: &BTreeMap<String, f64>,
) -> Option<LinearModel> {
    let bx = exp.plant_box();
    let p = if at.is_empty() {
        bx.points[0].clone()
    } else {
        let values: Option<Vec<f64>> = bx.parameters.iter().map(|q| at.get(&q.key).copied()).collect();
        PlantBox::plant_at(exp, &bx.parameters, &values?).ok()?
    };
    Some(LinearModel::new(&p.plant, p.viscous, ctrl.sample_time, ctrl.delay_samples))
}

/// "at mass 25 kg, bulk_modulus 1.68e8" style description of a box point.
pub fn describe_at(at: &BTreeMap<String, f64>) -> String {
    if at.is_empty() {
        return "nominal plant".into();
    }
    at.iter()
        .map(|(k, v)| format!("{k} = {}", short(*v)))
        .collect::<Vec<_>>()
        .join(", ")
}


/// A number short and exact enough for prose: 25, 19.75, 1.68e8, 2.5e-6.
pub fn short(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e5).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}
