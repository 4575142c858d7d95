//! `ehatune analyze`: the linear model of an experiment, its margins at every gain the
//! controller can apply, static errors and the linear step response.

mod many;
pub mod robust;

pub use many::robust_margins_many;

use ehatune_sim::linear::{Hydraulics, LinearModel, Margins, StepMetrics};
use serde::Serialize;

use ehatune_sim::prelude::ControllerConfig;

pub use ehatune_objectives::RegionMargins;

pub use crate::experiment::analysis::{AnalysisConfig, MarginModel};
use crate::experiment::{Experiment, ExperimentConfig};

/// The linear loop at one gain the controller can apply.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Region {
    /// Proportional gain in this region, V/m.
    pub gain_v_per_m: f64,
    /// Integral gain acting in this region, V/(m·s).
    pub integral_gain_v_per_m_s: f64,
    /// Margins of the continuous loop.
    pub continuous: Margins,
    /// Margins of the sampled-data loop (ZOH at T_s).
    pub sampled: Margins,
    /// Whether this region meets the experiment's margin constraints.
    pub meets_constraints: bool,
}

/// Everything `analyze` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Analysis {
    /// Experiment name.
    pub experiment: String,
    /// κ_h, ω_nh, ζ_h (Eq. 7).
    pub hydraulics: Hydraulics,
    /// Oil-column stiffness 2β_eA²/V_0, N/m.
    pub hydraulic_stiffness_n_per_m: f64,
    /// One entry per gain the controller can apply, from large |error| to small.
    pub regions: Vec<Region>,
    /// Static error per unit flow-disturbance step at the innermost region (0 with integral
    /// action), m per m³/s.
    pub ess_per_unit_flow_m_per_m3_s: f64,
    /// Static error per unit force-disturbance step at the innermost region, m per N.
    pub ess_per_unit_force_m_per_n: f64,
    /// The continuous linear loop (outermost region's gains) on the experiment's reference
    /// step: 10-90 % rise, 2 % settling, overshoot.
    pub linear_step: StepMetrics,
    /// Size of that step, m.
    pub linear_step_size_m: f64,
    /// The margins over the uncertain plant the scenarios draw (absent when no scenario
    /// varies the linear plant).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<robust::RobustMargins>,
    /// Whether every region meets the margin constraints, at every plant of the box.
    pub margins_ok: bool,
    /// The constraints checked.
    pub constraints: AnalysisConfig,
}

/// Margins of one region under the constraint model.
pub fn check(cfg: &AnalysisConfig, c: &Margins, s: &Margins) -> bool {
    meets(cfg, &of_margins(cfg.margin_model.select(c, s)))
}

/// What the constraints read of one loop's margins (a loop whose poles are not known counts
/// as stable: its margins decide).
pub fn of_margins(m: &Margins) -> RegionMargins {
    RegionMargins {
        gain_margin_db: m.gain_margin_db,
        phase_margin_deg: m.phase_margin_deg,
        disk_gain_margin_db: m.disk_gain_margin_db,
        disk_phase_margin_deg: m.disk_phase_margin_deg,
        stable: m.stable != Some(false),
    }
}

/// Whether one region's margins meet the constraints: a gain margin (`None` = infinite) and a
/// phase margin (`None` = no crossover) at least the minimum, the disk margins where
/// required, and a stable loop. A NaN margin never meets a requirement.
pub fn meets(cfg: &AnalysisConfig, m: &RegionMargins) -> bool {
    m.stable
        && m.gain_margin_db.is_none_or(|g| g >= cfg.min_gain_margin_db)
        && m.phase_margin_deg
            .is_some_and(|p| p >= cfg.min_phase_margin_deg)
        && cfg
            .min_disk_gain_margin_db
            .is_none_or(|min| m.disk_gain_margin_db.is_none_or(|g| g >= min))
        && cfg
            .min_disk_phase_margin_deg
            .is_none_or(|min| m.disk_phase_margin_deg >= min)
}

/// The linearised EHA of an experiment's nominal plant for controller `ctrl` (its sample time
/// and delay).
pub fn linear_model(c: &ExperimentConfig, ctrl: &ControllerConfig) -> LinearModel {
    LinearModel::new(
        &c.plant,
        c.friction.viscous,
        ctrl.sample_time,
        ctrl.delay_samples,
    )
}

/// The linear loop at every gain `ctrl` can apply, on the experiment's nominal plant.
pub fn regions(c: &ExperimentConfig, ctrl: &ControllerConfig) -> Vec<Region> {
    let lin = linear_model(c, ctrl);
    ctrl.regions()
        .into_iter()
        .map(|(kp, ki)| {
            let cm = MarginModel::Continuous.judged(&lin, kp, ki);
            let sm = MarginModel::Sampled.judged(&lin, kp, ki);
            Region {
                gain_v_per_m: kp,
                integral_gain_v_per_m_s: ki,
                meets_constraints: check(&c.analysis, &cm, &sm),
                continuous: cm,
                sampled: sm,
            }
        })
        .collect()
}

/// Analyses an experiment's linear model.
pub fn analyze(exp: &Experiment) -> Analysis {
    let c = &exp.config;
    let lin = linear_model(c, &c.controller);
    let regions = regions(c, &c.controller);
    let inner = regions
        .last()
        .map(|r| (r.gain_v_per_m, r.integral_gain_v_per_m_s))
        .unwrap_or((c.controller.kp, 0.0));
    let outer = regions
        .first()
        .map(|r| (r.gain_v_per_m, r.integral_gain_v_per_m_s))
        .unwrap_or(inner);
    let size = {
        let r = &c.reference;
        let s: f64 = r.steps.iter().map(|s| s.size).sum();
        if s != 0.0 {
            s
        } else {
            0.01
        }
    };
    let robust = exp.plant_box().is_uncertain().then(|| {
        robust::robust_margins(
            crate::distribute::Dist::LOCAL,
            exp,
            &c.controller,
            c.analysis.margin_model,
        )
    });
    let margins_ok = match &robust {
        Some(r) => r.per_region().iter().all(|m| meets(&c.analysis, m)),
        None => regions.iter().all(|r| r.meets_constraints),
    };
    let dt = 1e-4;
    let y = lin.step_response(outer.0, outer.1, size, c.duration_s.max(1.0), dt);
    Analysis {
        experiment: exp.name.clone(),
        hydraulics: lin.hydraulics(),
        hydraulic_stiffness_n_per_m: c.plant.hydraulic_stiffness(),
        robust,
        margins_ok,
        ess_per_unit_flow_m_per_m3_s: lin.ess_per_unit_flow(inner.0, inner.1),
        ess_per_unit_force_m_per_n: lin.ess_per_unit_force(inner.0, inner.1),
        linear_step: ehatune_sim::linear::step_metrics(&y, dt, size),
        linear_step_size_m: size,
        regions,
        constraints: c.analysis.clone(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A NaN margin (a degenerate loop) never meets a requirement; no gain margin at all (the
    /// phase never crosses −180°) meets any.
    #[test]
    fn nan_margins_are_never_ok() {
        let cfg = AnalysisConfig::default();
        let m = RegionMargins::classical;
        assert!(!meets(&cfg, &m(Some(f64::NAN), Some(80.0))));
        assert!(!meets(&cfg, &m(Some(20.0), Some(f64::NAN))));
        assert!(!meets(&cfg, &m(None, None)));
        assert!(meets(&cfg, &m(None, Some(80.0))));
        assert!(meets(&cfg, &m(Some(20.0), Some(80.0))));
        let unstable = RegionMargins {
            stable: false,
            ..m(Some(20.0), Some(80.0))
        };
        assert!(!meets(&cfg, &unstable));
    }
}
