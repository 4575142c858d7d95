//! The paper's controllers, evaluated beside every tuned one.

use ehatune_sim::prelude::{ControllerConfig, ControllerKind};

use crate::experiment::Experiment;

/// The paper's controllers with the experiment's sample time and delay.
pub fn baselines(exp: &Experiment) -> Vec<(&'static str, ControllerConfig)> {
    let c = &exp.config.controller;
    let base = ControllerConfig {
        sample_time: c.sample_time,
        delay_samples: c.delay_samples,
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
