//! The closed-loop episode: controller samples at T_s, plant integrated between them.
//!
//! [`run`] is the hot loop. It allocates nothing: the setup is built once per scenario, the
//! controller state lives on the stack, and per-sample results go to an [`Observer`]
//! (monomorphised, so a metric accumulator costs what its arithmetic costs). Given the same
//! setup and controller it is bit-for-bit deterministic.

use crate::controller::{ControllerConfig, EncoderParams};
use crate::plant::{idx, Plant, PlantState};
use crate::signal::Signal;

/// Everything one episode needs except the controller: plant, encoder, reference, disturbances.
#[derive(Debug, Clone)]
pub struct EpisodeSetup {
    /// The plant with its discretisations.
    pub plant: Plant,
    /// The encoder.
    pub encoder: EncoderParams,
    /// Desired position x_d(t), m.
    pub reference: Signal,
    /// Force disturbance F_dis(t), N.
    pub force: Signal,
    /// Flow disturbance Q_dis(t), m³/s.
    pub flow: Signal,
    /// Episode length, s.
    pub duration_s: f64,
    /// Seed of the encoder noise (unused when the noise is 0).
    pub noise_seed: u64,
}

/// One controller sample as the outside world sees it. The plant values are those at `t_s`,
/// before the sample's output acts; `u_v` is the voltage applied over `[t_s, t_s + T_s)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Sample index.
    pub k: usize,
    /// Time, s.
    pub t_s: f64,
    /// Desired position, m.
    pub x_ref_m: f64,
    /// True load position, m.
    pub x_m: f64,
    /// Encoder reading, m.
    pub x_meas_m: f64,
    /// Error the controller sees (target − reading), m.
    pub error_m: f64,
    /// Error in counts (0 with an ideal encoder).
    pub error_counts: i64,
    /// Load velocity, m/s.
    pub v_m_s: f64,
    /// Pressure differential, Pa.
    pub dp_pa: f64,
    /// Applied motor voltage (saturated), V.
    pub u_v: f64,
    /// Whether the command was clipped by the saturation.
    pub saturated: bool,
    /// Pump speed, rad/s.
    pub w_p_rad_s: f64,
    /// Friction force (excluding viscous), N.
    pub f_friction_n: f64,
    /// Force disturbance, N.
    pub f_dis_n: f64,
    /// Flow disturbance, m³/s.
    pub q_dis_m3_s: f64,
    /// Whether the load is stuck.
    pub stuck: bool,
}

/// Receives every sample of an episode.
pub trait Observer {
    /// Called once per controller sample, in time order.
    fn sample(&mut self, s: &Sample);
}

/// Ignores every sample.
impl Observer for () {
    #[inline(always)]
    fn sample(&mut self, _: &Sample) {}
}

/// Keeps every sample (for traces and plots; allocates, so not for tuning).
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    /// The samples, in time order.
    pub samples: Vec<Sample>,
}

impl Observer for Recorder {
    fn sample(&mut self, s: &Sample) {
        self.samples.push(*s);
    }
}

impl<A: Observer, B: Observer> Observer for (A, B) {
    #[inline(always)]
    fn sample(&mut self, s: &Sample) {
        self.0.sample(s);
        self.1.sample(s);
    }
}

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// True if the state became non-finite or left the travel; the episode stopped there.
    pub diverged: bool,
    /// Samples delivered to the observer.
    pub samples: usize,
    /// The final plant state.
    pub state: PlantState,
}

/// Number of samples of an episode of `duration_s` at `ts` (t = 0 to t = duration inclusive).
pub fn sample_count(duration_s: f64, ts: f64) -> usize {
    (duration_s / ts).round() as usize + 1
}

/// The ring of delayed outputs (`controller.delay_samples` ≤ this, checked by validation).
const MAX_DELAY: usize = crate::controller::MAX_DELAY_SAMPLES as usize;

/// Runs one closed-loop episode with `controller`, reporting each sample to `obs`.
pub fn run<O: Observer>(
    setup: &EpisodeSetup,
    controller: &ControllerConfig,
    obs: &mut O,
) -> Outcome {
    let plant = &setup.plant;
    let ts = controller.sample_time;
    let u_max = controller.command_limit_v(plant.params().u_max, plant.params().motor_gain());
    let dac = controller.dac_resolution_v;
    let limit = plant.numerics().travel_limit;
    let enc = &setup.encoder;
    let mut ctrl = controller.build(enc.resolution);
    let mut st = plant.rest_state(setup.reference.initial());
    let mut noise = Noise::new(setup.noise_seed, enc.noise);
    let n = sample_count(setup.duration_s, ts);
    let delay = (controller.delay_samples as usize).min(MAX_DELAY);
    let mut held = [0.0f64; MAX_DELAY];
    for k in 0..n {
        let t = k as f64 * ts;
        let x = st.s[idx::X];
        let x_seen = x + noise.next();
        let x_ref = setup.reference.value(t);
        let e = enc.error(x_ref, x_seen);
        let cmd = ctrl.step(e);
        let mut u_new = cmd.clamp(-u_max, u_max);
        if let Some(q) = dac {
            // the DAC writes whole counts, never beyond the limit
            u_new = ((u_new / q).round() * q).clamp(-u_max, u_max);
        }
        // a delay of d samples: the output of sample k waits in slot k mod d until k + d
        let u = match delay {
            0 => u_new,
            d => {
                let slot = k % d;
                std::mem::replace(&mut held[slot], u_new)
            }
        };
        obs.sample(&Sample {
            k,
            t_s: t,
            x_ref_m: x_ref,
            x_m: x,
            x_meas_m: enc.measure(x_seen),
            error_m: e.m,
            error_counts: e.counts,
            v_m_s: st.s[idx::V],
            dp_pa: st.s[idx::DP],
            u_v: u,
            saturated: cmd.abs() > u_max,
            w_p_rad_s: plant.pump_speed(&st),
            f_friction_n: st.f_friction_n,
            f_dis_n: setup.force.value(t),
            q_dis_m3_s: setup.flow.value(t),
            stuck: st.friction.stuck,
        });
        if k + 1 == n {
            break;
        }
        plant.advance(&mut st, u, t, &setup.force, &setup.flow);
        let xs = st.s[idx::X];
        if !(xs.is_finite() && xs.abs() <= limit && st.s[idx::DP].is_finite()) {
            return Outcome {
                diverged: true,
                samples: k + 1,
                state: st,
            };
        }
    }
    Outcome {
        diverged: false,
        samples: n,
        state: st,
    }
}

/// Gaussian noise from a SplitMix64 stream (Box-Muller); zero and free when `std` is 0.
struct Noise {
    state: u64,
    std: f64,
}

impl Noise {
    fn new(seed: u64, std: f64) -> Self {
        Self {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            std,
        }
    }

    #[inline]
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    #[inline]
    fn next(&mut self) -> f64 {
        if self.std == 0.0 {
            return 0.0;
        }
        let u1 = ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
        let u2 = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        self.std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}
