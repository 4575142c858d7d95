//! The open-loop episode: a recorded command drives the plant, no controller closes the loop.
//!
//! A fit replays a trace recorded with the loop open (a voltage pulse, a chirp) this way, and
//! may replay a closed-loop recording this way too: driven by the command the rig's controller
//! actually wrote, the replay no longer depends on how well the controller's model (its gains,
//! delay, DAC) matches the firmware.

use super::{sample_count, EpisodeSetup, Noise, Observer, Outcome, Sample};
use crate::plant::idx;

/// Runs one open-loop episode: sample k applies `u_v[k]` (V; the last value past the end),
/// clamped at the plant's ±u_max, over `[k·ts, (k+1)·ts)`. The encoder reads as in
/// [`super::run`] (noise from `setup.noise_seed`, quantised); `x_ref_m` is the setup's
/// reference, so metrics and losses read the samples as they read a closed-loop episode's.
pub fn run_open_loop<O: Observer>(
    setup: &EpisodeSetup,
    ts: f64,
    u_v: &[f64],
    obs: &mut O,
) -> Outcome {
    let plant = &setup.plant;
    let limit = plant.numerics().travel_limit;
    let u_max = plant.params().u_max;
    let enc = &setup.encoder;
    let mut st = plant.rest_state(setup.reference.initial());
    let mut noise = Noise::new(setup.noise_seed, enc.noise);
    let n = sample_count(setup.duration_s, ts);
    for k in 0..n {
        let t = k as f64 * ts;
        let x = st.s[idx::X];
        let x_seen = x + noise.next();
        let x_ref = setup.reference.value(t);
        let e = enc.error(x_ref, x_seen);
        let recorded = u_v.get(k).or(u_v.last()).copied().unwrap_or(0.0);
        let u = recorded.clamp(-u_max, u_max);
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
            saturated: recorded.abs() > u_max,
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

#[cfg(test)]
mod tests {
    use super::super::{run, Recorder};
    use super::*;
    use crate::controller::{ControllerConfig, ControllerKind, EncoderParams};
    use crate::friction::FrictionParams;
    use crate::params::PlantParams;
    use crate::plant::{Numerics, Plant};
    use crate::signal::{Signal, SignalConfig, Step};

    fn setup(noise: f64) -> EpisodeSetup {
        let reference = SignalConfig {
            steps: vec![Step {
                time_s: 0.05,
                size: 1e-3,
            }],
            ..SignalConfig::default()
        };
        EpisodeSetup {
            plant: Plant::new(
                &PlantParams::default(),
                &FrictionParams::default(),
                &Numerics::default(),
                1e-3,
            ),
            encoder: EncoderParams {
                resolution: 1e-6,
                noise,
            },
            reference: Signal::new(&reference, vec![]),
            force: Signal::new(&SignalConfig::default(), vec![]),
            flow: Signal::new(&SignalConfig::default(), vec![]),
            duration_s: 0.6,
            noise_seed: 5,
            external: None,
        }
    }

    /// Driven by the commands a closed loop wrote, the open-loop episode retraces that loop's
    /// samples bit for bit: the same plant steps, the same readings.
    #[test]
    fn the_closed_loops_own_commands_retrace_it() {
        for noise in [0.0, 3e-7] {
            let s = setup(noise);
            let c = ControllerConfig {
                kind: ControllerKind::P,
                kp: 800.0,
                ..ControllerConfig::default()
            };
            let mut closed = Recorder::default();
            run(&s, &c, &mut closed);
            let u: Vec<f64> = closed.samples.iter().map(|x| x.u_v).collect();
            let mut open = Recorder::default();
            let out = run_open_loop(&s, 1e-3, &u, &mut open);
            assert!(!out.diverged);
            assert_eq!(open.samples.len(), closed.samples.len());
            for (a, b) in open.samples.iter().zip(&closed.samples) {
                assert_eq!(a.x_m.to_bits(), b.x_m.to_bits(), "k {} noise {noise}", a.k);
                assert_eq!(a.x_meas_m.to_bits(), b.x_meas_m.to_bits(), "k {}", a.k);
                assert_eq!(a.dp_pa.to_bits(), b.dp_pa.to_bits(), "k {}", a.k);
            }
        }
    }

    /// A drive's lag (`plant.lag_samples`) is the same loop as the firmware's own delay
    /// (`controller.delay_samples`): bit for bit, and the two add.
    #[test]
    fn a_plant_lag_is_the_loop_of_a_controller_delay() {
        let c = |delay_samples| ControllerConfig {
            kind: ControllerKind::P,
            kp: 1500.0,
            delay_samples,
            ..ControllerConfig::default()
        };
        let with_lag = |lag_samples| {
            let mut s = setup(3e-7);
            let p = PlantParams {
                lag_samples,
                ..PlantParams::default()
            };
            s.plant = Plant::new(&p, &FrictionParams::default(), &Numerics::default(), 1e-3);
            s
        };
        let trace = |s: &EpisodeSetup, c: &ControllerConfig| {
            let mut r = Recorder::default();
            run(s, c, &mut r);
            r.samples
                .iter()
                .map(|x| x.x_m.to_bits())
                .collect::<Vec<_>>()
        };
        let (lagged, delayed) = (trace(&with_lag(2), &c(0)), trace(&with_lag(0), &c(2)));
        assert_eq!(lagged, delayed);
        assert_eq!(trace(&with_lag(1), &c(1)), delayed);
        assert_ne!(trace(&with_lag(0), &c(0)), delayed);
    }

    /// No command, no motion: a plant at rest stays at rest; a command beyond u_max is clamped.
    #[test]
    fn zero_command_holds_and_large_commands_clamp() {
        let s = setup(0.0);
        let mut r = Recorder::default();
        run_open_loop(&s, 1e-3, &[0.0], &mut r);
        assert!(r.samples.iter().all(|x| x.x_m == 0.0 && x.u_v == 0.0));
        let mut r = Recorder::default();
        run_open_loop(&s, 1e-3, &[1e3; 10], &mut r);
        let u_max = s.plant.params().u_max;
        assert!(r.samples.iter().all(|x| x.u_v == u_max && x.saturated));
        assert!(r.samples.last().is_some_and(|x| x.x_m > 0.0));
    }
}
