//! Episodes of a plant the simulator does not integrate: an [`ExternalPlant`] (a user's
//! FMI Co-Simulation FMU, say) advanced one controller sample at a time with its inputs held.
//!
//! The controller, the encoder, the delay and the observer are [`super::run`]'s own, sample
//! for sample: only the plant's step is the external one. Given a plant that steps the same
//! way, an episode is bit-for-bit the one [`super::run`] gives.

use std::fmt;
use std::sync::Arc;

use super::{sample_count, Context, EpisodeSetup, Noise, Observer, Outcome, Quiet, Sampling};
use crate::controller::ControllerConfig;
use crate::plant::{idx, PlantState};

/// What an external plant reports after a step: the load's position and velocity and the
/// pressure differential.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Load position, m.
    pub x_m: f64,
    /// Load velocity, m/s (NaN when the plant does not say).
    pub v_m_s: f64,
    /// Pressure differential, Pa (NaN when the plant does not say).
    pub dp_pa: f64,
}

/// One episode's instance of an external plant.
pub trait ExternalStep {
    /// The plant's outputs now.
    fn reading(&self) -> Reading;

    /// Holds the motor voltage `u_v` (V), force disturbance `f_dis_n` (N) and flow
    /// disturbance `q_dis_m3_s` (m³/s) over one sample from `t_s` and advances to its end.
    fn step(&mut self, t_s: f64, u_v: f64, f_dis_n: f64, q_dis_m3_s: f64) -> Result<(), String>;
}

/// A plant outside the simulator that episodes can run on. Shared by every episode of an
/// experiment (and every thread): each episode gets an instance of its own.
pub trait ExternalPlant: Send + Sync + fmt::Debug {
    /// Runs `body` on a fresh instance at rest at `x0_m` (m), stepped every `ts_s` (s). An
    /// error says why no instance could be made.
    fn episode(
        &self,
        x0_m: f64,
        ts_s: f64,
        body: &mut dyn FnMut(&mut dyn ExternalStep),
    ) -> Result<(), String>;

    /// The first error an instance's step gave, if any did (an episode whose step fails
    /// ends as diverged; this says why).
    fn first_error(&self) -> Option<String>;
}

/// An external plant as an episode setup holds it.
pub type SharedPlant = Arc<dyn ExternalPlant>;

/// [`super::run`] with the plant stepped by `plant` (the setup's own plant gives only the
/// travel limit and the command limit).
pub(super) fn run_external<O: Observer>(
    setup: &EpisodeSetup,
    controller: &ControllerConfig,
    plant: &dyn ExternalPlant,
    obs: &mut O,
) -> Outcome {
    let own = &setup.plant;
    let ts = controller.sample_time;
    let cx = Context {
        setup,
        ts,
        u_max: controller.command_limit_v(own.params().u_max, own.params().motor_gain()),
        dac: controller.dac_resolution_v,
        // the external plant models its own lags: only the firmware's delay is the loop's
        delay: (controller.delay_samples as usize).min(super::MAX_DELAY),
    };
    let limit = own.numerics().travel_limit;
    let x0 = setup.reference.initial();
    let n = sample_count(setup.duration_s, ts);
    // the readings the plant does not give are NaN in the samples; it is never stuck
    let mut st = PlantState {
        s: [f64::NAN; 5],
        ..own.rest_state(x0)
    };
    st.friction.stuck = false;
    st.f_friction_n = f64::NAN;
    let mut out = Outcome {
        diverged: true,
        samples: 0,
        state: st,
    };
    let mut body = |p: &mut dyn ExternalStep| {
        let mut ctrl = controller.build(setup.encoder.resolution);
        let mut sig = Sampling {
            noise: Noise::new(setup.noise_seed, setup.encoder.noise),
            held: [0.0f64; super::MAX_DELAY],
            quiet: Quiet::default(),
            last: None,
            before: None,
            target: (x0.to_bits() ^ 1, 0i64),
        };
        let mut st = st;
        let read = |st: &mut PlantState, r: Reading| {
            st.s[idx::X] = r.x_m;
            st.s[idx::V] = r.v_m_s;
            st.s[idx::DP] = r.dp_pa;
        };
        read(&mut st, p.reading());
        for k in 0..n {
            let (u, signals) = sig.sample(&cx, k, &st, &mut ctrl, obs);
            if k + 1 == n {
                break;
            }
            let t = k as f64 * ts;
            let (f, q) = match signals {
                Some((_, f, q)) => (f, q),
                None => (setup.force.value(t), setup.flow.value(t)),
            };
            let stepped = p.step(t, u, f, q);
            read(&mut st, p.reading());
            let x = st.s[idx::X];
            if stepped.is_err()
                || !(x.is_finite() && x.abs() <= limit && !st.s[idx::DP].is_infinite())
            {
                out = Outcome {
                    diverged: true,
                    samples: k + 1,
                    state: st,
                };
                return;
            }
        }
        out = Outcome {
            diverged: false,
            samples: n,
            state: st,
        };
    };
    // an instance that cannot be made leaves the episode diverged at its first sample
    let _ = plant.episode(x0, ts, &mut body);
    out
}
