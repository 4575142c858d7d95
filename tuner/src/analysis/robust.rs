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
//! the gain margin falls with the mass and the oil volume and rises with the bulk modulus and
//! the area (the hydraulic natural frequency ω_nh = √(2β_eA²/(M·V_0)) sets the phase
//! crossover); against the viscous coefficient it rises and then falls (a peak near twice the
//! paper's B). Monotone or single-peaked, the minimum is at a corner; the edge points catch a
//! dip. The tests compare the search with a dense grid over the box and a fine scan along a
//! single-peaked edge.

use std::collections::BTreeMap;

use ehatune_sim::linear::{LinearModel, Margins};
use ehatune_sim::prelude::ControllerConfig;
use serde::Serialize;

use super::{MarginModel, RegionMargins};
use crate::distribute::Dist;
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
    /// Smallest symmetric disk gain margin over the box (nominal, corners, edge points, refined
    /// along an edge where it dips inside as the classical margins are), dB.
    pub worst_disk_gain_margin: Worst,
    /// Smallest symmetric disk phase margin over the box (found as the disk gain margin),
    /// degrees.
    pub worst_disk_phase_margin: Worst,
    /// The most times |L| crosses 1 at any plant evaluated: above 1, a resonance lifts |L|
    /// through 1 again and the worst phase margin may be read at that crossing.
    pub max_gain_crossovers: usize,
    /// Whether the closed loop is stable at every plant evaluated.
    pub stable: bool,
    /// The first plant evaluated where it is not (absent when stable everywhere).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unstable_at: Option<BTreeMap<String, f64>>,
}

/// The smallest margins of a controller over its regions and the uncertain plant.
#[derive(Debug, Clone, PartialEq)]
pub struct MarginSummary {
    /// Smallest gain margin, dB (`None`: infinite).
    pub gain_margin_db: Option<f64>,
    /// Where it occurs.
    pub gain_margin_at: BTreeMap<String, f64>,
    /// Smallest phase margin, degrees.
    pub phase_margin_deg: Option<f64>,
    /// Where it occurs.
    pub phase_margin_at: BTreeMap<String, f64>,
    /// Smallest symmetric disk gain margin, dB (`None`: infinite).
    pub disk_gain_margin_db: Option<f64>,
    /// Smallest symmetric disk phase margin, degrees.
    pub disk_phase_margin_deg: Option<f64>,
    /// Whether every region's closed loop is stable at every plant evaluated.
    pub stable: bool,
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
pub(super) fn key(v: Option<f64>, gain: bool) -> f64 {
    match v {
        Some(x) => x,
        None if gain => f64::INFINITY,
        None => f64::NEG_INFINITY,
    }
}

/// The margins of `ctrl` under `model` over the uncertain plant of `exp` (see
/// [`super::many::robust_margins_many`], which computes those of many controllers at once).
pub fn robust_margins(
    dist: Dist<'_>,
    exp: &Experiment,
    ctrl: &ControllerConfig,
    model: MarginModel,
) -> RobustMargins {
    let mut all = super::many::robust_margins_many(dist, exp, std::slice::from_ref(ctrl), model);
    all.remove(0)
}

impl RegionRobust {
    /// One region at gains (`kp`, `ki`) from its margins `ms` at the box's points and its
    /// worst gain, phase, disk gain and disk phase margins; stable if it is at every point.
    pub(super) fn of_grid(
        bx: &PlantBox,
        ms: &[Margins],
        kp: f64,
        ki: f64,
        [gm, pm, dgm, dpm]: [Worst; 4],
    ) -> Self {
        let unstable_at = ms
            .iter()
            .zip(&bx.points)
            .find(|(m, _)| m.stable == Some(false))
            .map(|(_, p)| coordinates(bx, p));
        RegionRobust {
            gain_v_per_m: kp,
            integral_gain_v_per_m_s: ki,
            nominal: ms[0],
            worst_gain_margin: gm,
            worst_phase_margin: pm,
            worst_disk_gain_margin: dgm,
            worst_disk_phase_margin: dpm,
            max_gain_crossovers: ms.iter().map(|m| m.gain_crossovers).max().unwrap_or(0),
            stable: unstable_at.is_none(),
            unstable_at,
        }
    }
}

/// The box coordinates of a point of it (empty: the nominal plant).
pub(super) fn coordinates(bx: &PlantBox, p: &PlantPoint) -> BTreeMap<String, f64> {
    p.values
        .iter()
        .flat_map(|v| bx.parameters.iter().zip(v))
        .map(|(q, v)| (q.key.clone(), *v))
        .collect()
}

impl RobustMargins {
    /// The worst margins per region and whether each is stable everywhere: what the
    /// constraints check.
    pub fn per_region(&self) -> Vec<RegionMargins> {
        self.regions
            .iter()
            .map(|r| RegionMargins {
                gain_margin_db: r.worst_gain_margin.value,
                phase_margin_deg: r.worst_phase_margin.value,
                disk_gain_margin_db: r.worst_disk_gain_margin.value,
                disk_phase_margin_deg: r.worst_disk_phase_margin.value.unwrap_or(f64::NEG_INFINITY),
                stable: r.stable,
            })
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

    /// The smallest gain and phase margins and where they occur (empty maps: nominal plant).
    pub fn summary(&self) -> MarginSummary {
        let gm = self.min_gain_margin();
        let pm = self.min_phase_margin();
        MarginSummary {
            gain_margin_db: gm.and_then(|w| w.1.value),
            gain_margin_at: gm.map(|w| w.1.at.clone()).unwrap_or_default(),
            phase_margin_deg: pm.and_then(|w| w.1.value),
            phase_margin_at: pm.map(|w| w.1.at.clone()).unwrap_or_default(),
            disk_gain_margin_db: self
                .regions
                .iter()
                .filter_map(|r| r.worst_disk_gain_margin.value)
                .reduce(f64::min),
            disk_phase_margin_deg: self
                .regions
                .iter()
                .filter_map(|r| r.worst_disk_phase_margin.value)
                .reduce(f64::min),
            stable: self.regions.iter().all(|r| r.stable),
        }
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
        let values: Option<Vec<f64>> = bx
            .parameters
            .iter()
            .map(|q| at.get(&q.key).copied())
            .collect();
        PlantBox::plant_at(exp, &bx.parameters, &values?).ok()?
    };
    Some(LinearModel::new(
        &p.plant,
        p.viscous,
        ctrl.sample_time,
        ctrl.delay_samples,
    ))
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

/// The sides of the uncertain-plant box in prose: "plant.mass 18…25, plant.bulk_modulus …".
pub fn describe_sides(sides: &[UncertainParameter]) -> String {
    sides
        .iter()
        .map(|p| format!("{} {}…{}", p.key, short(p.low), short(p.high)))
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn default_exp(sets: &[&str]) -> Experiment {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Experiment::load(Path::new("../experiments/default.toml"), &sets).expect("default.toml")
    }

    fn tuned(exp: &Experiment) -> ControllerConfig {
        let mut c = exp.config.controller.clone();
        c.kp = 2600.0;
        c.switched_gain = 700.0;
        c.switch_threshold = 1.4e-5;
        c.ki = 1900.0;
        c.integral_threshold = 3e-6;
        c
    }

    #[test]
    fn the_box_is_the_linear_plant_keys_of_the_scenarios() {
        let e = default_exp(&[]);
        let keys: Vec<&str> = e
            .plant_box()
            .parameters
            .iter()
            .map(|p| p.key.as_str())
            .collect();
        // friction levels, references and disturbances do not change the linear model
        assert_eq!(keys, ["plant.bulk_modulus", "plant.mass"]);
        let b = e.plant_box();
        assert_eq!(
            b.points.len(),
            1 + 4 + 4 * 3,
            "nominal, corners, 3 points per edge"
        );
        let e = default_exp(&["scenarios.vary={}"]);
        assert!(!e.plant_box().is_uncertain());
    }

    /// A key of whole numbers varied as a choice of integers (a loop delay the rig may have):
    /// the box's points between two values are the plant at the nearest, and the margins find
    /// the longest lag the worst.
    #[test]
    fn a_lag_varied_as_a_choice_of_integers_is_a_side_of_the_box() {
        let e = default_exp(&[
            "scenarios.vary.\"plant.lag_samples\"={ dist = \"choice\", values = [0, 5] }",
        ]);
        let b = e.plant_box();
        let side = b
            .parameters
            .iter()
            .position(|p| p.key == "plant.lag_samples");
        let side = side.expect("the lag is a side of the box");
        assert!(b.parameters[side].integer);
        let lags: Vec<u32> = b.points.iter().map(|p| p.plant.lag_samples).collect();
        assert!(
            lags.contains(&0) && lags.contains(&5) && lags.contains(&1),
            "{lags:?}"
        );
        for p in &b.points[1..] {
            let at = p.values.as_ref().expect("coordinates")[side];
            assert_eq!(
                f64::from(p.plant.lag_samples),
                at,
                "a point's coordinate is its lag"
            );
        }
        let r = robust_margins(Dist::LOCAL, &e, &e.config.controller, MarginModel::Sampled);
        let s = r.summary();
        let at = &s.gain_margin_at;
        assert_eq!(at.get("plant.lag_samples"), Some(&5.0), "{at:?}");
    }

    #[test]
    fn the_search_finds_the_minimum_of_a_dense_grid() {
        let e = default_exp(&[]);
        let c = tuned(&e);
        for model in [MarginModel::Continuous, MarginModel::Sampled] {
            let r = robust_margins(Dist::LOCAL, &e, &c, model);
            for (ri, g) in r.regions.iter().enumerate() {
                let (kp, ki) = (g.gain_v_per_m, g.integral_gain_v_per_m_s);
                let (mut gm, mut pm) = (f64::INFINITY, f64::INFINITY);
                let n = 13;
                for i in 0..n {
                    for j in 0..n {
                        let m = 18.0 + 7.0 * i as f64 / (n - 1) as f64;
                        let b = 1.68e8 + 0.84e8 * j as f64 / (n - 1) as f64;
                        let mut p = e.config.plant.clone();
                        p.mass = m;
                        p.bulk_modulus = b;
                        let lin = LinearModel::new(
                            &p,
                            e.config.friction.viscous,
                            c.sample_time,
                            c.delay_samples,
                        );
                        let x = model.margins(&lin, kp, ki);
                        gm = gm.min(x.gain_margin_db.unwrap_or(f64::INFINITY));
                        pm = pm.min(x.phase_margin_deg.unwrap_or(f64::NEG_INFINITY));
                    }
                }
                let wg = g.worst_gain_margin.value.expect("finite GM");
                let wp = g.worst_phase_margin.value.expect("a crossover");
                assert!(
                    wg <= gm + 1e-9 && wg > gm - 0.05,
                    "{model:?} region {ri}: GM {wg} vs grid {gm}"
                );
                assert!(
                    wp <= pm + 1e-9 && wp > pm - 0.05,
                    "{model:?} region {ri}: PM {wp} vs grid {pm}"
                );
                // the worst nominal margin is never better than the box's worst
                assert!(wg <= g.nominal.gain_margin_db.expect("GM"));
            }
            let (_, w) = r.min_gain_margin().expect("a gain margin");
            assert_eq!(w.at.get("plant.mass"), Some(&25.0), "heaviest");
            assert_eq!(w.at.get("plant.bulk_modulus"), Some(&1.68e8), "softest");
        }
    }

    #[test]
    fn without_uncertainty_the_margins_are_the_nominal_ones() {
        let e = default_exp(&["scenarios.vary={}"]);
        let c = tuned(&e);
        let r = robust_margins(Dist::LOCAL, &e, &c, MarginModel::Continuous);
        let lin = crate::analysis::linear_model(&e.config, &c);
        for g in &r.regions {
            let m = lin.margins_continuous(g.gain_v_per_m, g.integral_gain_v_per_m_s);
            assert_eq!(g.worst_gain_margin.value, m.gain_margin_db);
            assert_eq!(g.worst_phase_margin.value, m.phase_margin_deg);
            assert!(g.worst_gain_margin.at.is_empty());
        }
        assert_eq!(r.plants_evaluated, 1);
    }

    #[test]
    fn the_box_models_kept_between_candidates_change_no_margin() {
        // one experiment asked for two sample times / delays in turn: each candidate's margins
        // are those of a fresh experiment (a clone keeps no models)
        let e = default_exp(&[]);
        let a = tuned(&e);
        let mut b = tuned(&e);
        b.sample_time = 2e-3;
        b.delay_samples = 1;
        b.kp = 900.0;
        let first = [a.clone(), b.clone(), a.clone(), b.clone()]
            .map(|c| robust_margins(Dist::LOCAL, &e, &c, MarginModel::Continuous));
        assert_eq!(first[0], first[2]);
        assert_eq!(first[1], first[3]);
        assert_ne!(first[0], first[1]);
        assert_eq!(
            robust_margins(Dist::LOCAL, &e.clone(), &b, MarginModel::Continuous),
            first[1]
        );
        assert_eq!(
            robust_margins(Dist::LOCAL, &e.clone(), &a, MarginModel::Sampled),
            { robust_margins(Dist::LOCAL, &e, &a, MarginModel::Sampled) }
        );
    }

    #[test]
    fn many_controllers_at_once_have_each_ones_margins() {
        // a box where the margins dip along an edge (refined), controllers of other sample
        // times and delays among them
        let e = default_exp(&[
            "scenarios.vary={ \"plant.mass\" = { dist = \"uniform\", low = 4.0, high = 100.0 }, \"plant.bulk_modulus\" = { dist = \"uniform\", low = 1.68e8, high = 2.52e8 } }",
        ]);
        let mut a = tuned(&e);
        a.kp = 3000.0;
        let mut b = tuned(&e);
        b.sample_time = 2e-3;
        b.delay_samples = 1;
        b.kp = 900.0;
        let mut c = e.config.controller.clone();
        c.kp = 585.0;
        let ctrls = [a.clone(), b, c, a];
        for model in [MarginModel::Continuous, MarginModel::Sampled] {
            let many = super::super::many::robust_margins_many(Dist::LOCAL, &e, &ctrls, model);
            let refined: usize = many
                .iter()
                .map(|m| m.plants_evaluated - e.plant_box().points.len())
                .sum();
            assert!(refined > 0, "{model:?}: no edge refined");
            for (m, ctrl) in many.iter().zip(&ctrls) {
                assert_eq!(*m, robust_margins(Dist::LOCAL, &e, ctrl, model));
            }
            assert_eq!(many[0], many[3]);
        }
    }

    #[test]
    fn the_worst_disk_margins_over_an_edge_agree_with_a_fine_scan() {
        let e = default_exp(&[
            "scenarios.vary={ \"plant.mass\" = { dist = \"uniform\", low = 4.0, high = 100.0 } }",
        ]);
        let mut c = tuned(&e);
        c.kp = 3000.0;
        let r = robust_margins(Dist::LOCAL, &e, &c, MarginModel::Continuous);
        for g in &r.regions {
            let (kp, ki) = (g.gain_v_per_m, g.integral_gain_v_per_m_s);
            let (mut dgm, mut dpm, mut grid) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
            for i in 0..=400 {
                let mass = 4.0 + 96.0 * i as f64 / 400.0;
                let mut p = e.config.plant.clone();
                p.mass = mass;
                let lin = LinearModel::new(&p, e.config.friction.viscous, c.sample_time, 0);
                let m = MarginModel::Continuous.judged(&lin, kp, ki);
                dgm = dgm.min(m.disk_gain_margin_db.unwrap_or(f64::INFINITY));
                dpm = dpm.min(m.disk_phase_margin_deg);
                if i % 100 == 0 {
                    grid = grid.min(m.disk_gain_margin_db.unwrap_or(f64::INFINITY));
                }
            }
            let wg = g.worst_disk_gain_margin.value.unwrap_or(f64::INFINITY);
            let wp = g
                .worst_disk_phase_margin
                .value
                .expect("a disk phase margin");
            assert!((wg - dgm).abs() < 0.01, "disk GM {wg} vs scan {dgm}");
            assert!((wp - dpm).abs() < 0.05, "disk PM {wp} vs scan {dpm}");
            // never above what the grid's own points give
            assert!(wg <= grid, "{wg} above the grid's {grid}");
        }
    }

    #[test]
    fn golden_section_finds_an_interior_minimum_to_one_percent() {
        let mins = [0.3, 0.37, 0.49];
        let brackets = [(0.25, 0.5); 3];
        let found = super::super::many::golden_all(
            &brackets,
            |asks| {
                asks.iter()
                    .map(|&(i, t)| Some((t - mins[i]) * (t - mins[i])))
                    .collect()
            },
            |p: &Option<f64>| p.unwrap_or(f64::INFINITY),
        );
        for ((_, t, n), t0) in found.iter().zip(mins) {
            assert!((t - t0).abs() < 0.01, "{t} vs {t0}");
            assert!(*n < 12, "{n} probes");
        }
        // no valid probe: nothing found
        let found = super::super::many::golden_all(
            &[(0.0, 0.5)],
            |asks| vec![None::<f64>; asks.len()],
            |p| p.unwrap_or(f64::INFINITY),
        );
        assert!(found[0].0.is_none());
    }

    #[test]
    fn a_margin_that_is_not_monotone_along_an_edge_is_still_found() {
        // the gain margin rises and then falls with the viscous coefficient (damping lifts the
        // resonance, then slows the loop): along that edge the search agrees with a fine scan
        let e = default_exp(&[
            "scenarios.vary={ \"friction.viscous\" = { dist = \"uniform\", low = 380.0, high = 2280.0 } }",
        ]);
        let c = tuned(&e);
        let r = robust_margins(Dist::LOCAL, &e, &c, MarginModel::Continuous);
        assert_eq!(r.parameters.len(), 1);
        for g in &r.regions {
            let (kp, ki) = (g.gain_v_per_m, g.integral_gain_v_per_m_s);
            let (mut gm, mut pm) = (f64::INFINITY, f64::INFINITY);
            for i in 0..=200 {
                let b = 380.0 + 1900.0 * i as f64 / 200.0;
                let lin = LinearModel::new(&e.config.plant, b, c.sample_time, c.delay_samples);
                let m = lin.margins_continuous(kp, ki);
                gm = gm.min(m.gain_margin_db.expect("GM"));
                pm = pm.min(m.phase_margin_deg.expect("PM"));
            }
            let (wg, wp) = (
                g.worst_gain_margin.value.expect("GM"),
                g.worst_phase_margin.value.expect("PM"),
            );
            assert!((wg - gm).abs() < 0.01, "GM {wg} vs scan {gm}");
            assert!((wp - pm).abs() < 0.01, "PM {wp} vs scan {pm}");
        }
    }
}

crate::wire_struct!(Margins {
    gain_margin_db,
    phase_margin_deg,
    gain_crossover_rad_s,
    phase_crossover_rad_s,
    gain_crossovers,
    disk_margin,
    disk_gain_margin_db,
    disk_phase_margin_deg,
    disk_frequency_rad_s,
    stable,
});
