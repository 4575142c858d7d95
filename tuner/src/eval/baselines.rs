//! The controllers every tuned one is compared with: the experiment's own `[controller]` (the
//! one the rig runs today) and the paper's P 585 and NL-P.

use ehatune_sim::prelude::{ControllerConfig, ControllerKind};

use crate::experiment::Experiment;

/// The name of the experiment's own controller among the baselines.
pub const OWN: &str = "controller";

/// The experiment's `[controller]` (named [`OWN`], unless it is one of the paper's two) and
/// the paper's controllers with the experiment's sample time and delay.
pub fn baselines(exp: &Experiment) -> Vec<(&'static str, ControllerConfig)> {
    let mut out = paper(exp);
    let own = &exp.config.controller;
    if out.iter().all(|(_, c)| c != own) {
        out.insert(0, (OWN, own.clone()));
    }
    out
}

/// The paper's controllers with the experiment's sample time and delay.
fn paper(exp: &Experiment) -> Vec<(&'static str, ControllerConfig)> {
    let c = &exp.config.controller;
    let base = ControllerConfig {
        sample_time: c.sample_time,
        delay_samples: c.delay_samples,
        dac_resolution_v: c.dac_resolution_v,
        max_pump_speed_rad_s: c.max_pump_speed_rad_s,
        ..Default::default()
    };
    vec![
        (
            "p585",
            ControllerConfig {
                kind: ControllerKind::P,
                kp: 585.0,
                ..base.clone()
            },
        ),
        (
            "nl_p",
            ControllerConfig {
                kind: ControllerKind::NlP,
                kp: 585.0,
                switched_gain: 3000.0,
                switch_threshold: 5e-6,
                ..base
            },
        ),
    ]
}
