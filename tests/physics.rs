//! Physical invariants of the simulator.

use ehatune_sim::linear::LinearModel;
use ehatune_sim::prelude::*;

fn setup(friction: FrictionParams, force: SignalConfig) -> EpisodeSetup {
    EpisodeSetup {
        plant: Plant::new(
            &PlantParams::default(),
            &friction,
            &Numerics::default(),
            1e-3,
        ),
        encoder: EncoderParams {
            resolution: 0.0,
            noise: 0.0,
        },
        reference: Signal::default(),
        force: Signal::new(&force, vec![]),
        flow: Signal::default(),
        duration_s: 2.0,
        noise_seed: 0,
        external: None,
    }
}

fn zero_gain() -> ControllerConfig {
    ControllerConfig {
        kp: 0.0,
        ..Default::default()
    }
}

fn force_step(size: f64) -> SignalConfig {
    SignalConfig {
        steps: vec![Step { time_s: 0.1, size }],
        ..Default::default()
    }
}

#[test]
fn zero_gain_load_holds_below_stiction_and_moves_above() {
    for model in [FrictionModel::StickSlip, FrictionModel::DwellSlip] {
        let fr = FrictionParams {
            model,
            ..Default::default()
        };
        let below = run(
            &setup(fr.clone(), force_step(0.9 * fr.static_level)),
            &zero_gain(),
            &mut (),
        );
        assert_eq!(
            below.state.s[4], 0.0,
            "{model:?}: the load must not move at all"
        );
        let above = run(
            &setup(fr.clone(), force_step(1.1 * fr.static_level)),
            &zero_gain(),
            &mut (),
        );
        assert!(above.state.s[4] > 1e-6, "{model:?}: {}", above.state.s[4]);
    }
}

#[test]
fn zero_gain_never_moves_the_load_without_disturbance() {
    for model in [
        FrictionModel::None,
        FrictionModel::StickSlip,
        FrictionModel::DwellSlip,
        FrictionModel::Lugre,
    ] {
        let fr = FrictionParams {
            model,
            ..Default::default()
        };
        let s = EpisodeSetup {
            reference: Signal::step(0.0, 0.01),
            ..setup(fr, SignalConfig::default())
        };
        let out = run(&s, &zero_gain(), &mut ());
        assert_eq!(out.state.s[4], 0.0, "{model:?}");
    }
}

#[test]
fn friction_dissipates_energy_load_comes_to_rest() {
    // a 30 N pulse then nothing: with friction the load stops and stays stuck
    let fr = FrictionParams::default();
    let pulse = SignalConfig {
        impulses: vec![Impulse {
            time_s: 0.1,
            peak: 60.0,
            duration_s: 0.05,
        }],
        ..Default::default()
    };
    let mut rec = Recorder::default();
    let out = run(&setup(fr, pulse), &zero_gain(), &mut rec);
    assert!(out.state.s[4] > 0.0);
    assert!(out.state.friction.stuck);
    let last = rec
        .samples
        .iter()
        .rev()
        .take(500)
        .map(|s| s.x_m)
        .collect::<Vec<_>>();
    assert!(
        last.iter().all(|&x| x == last[0]),
        "at rest over the last 0.5 s"
    );
}

#[test]
fn lugre_presliding_deflection_is_well_under_a_micrometre() {
    // below the Coulomb level LuGre only deflects its bristles (F/σ0 ≈ 0.08 µm here); between
    // Coulomb and static it creeps, the known LuGre drift (docs/friction.md)
    let fr = FrictionParams {
        model: FrictionModel::Lugre,
        ..Default::default()
    };
    let out = run(
        &setup(fr.clone(), force_step(0.7 * fr.coulomb)),
        &zero_gain(),
        &mut (),
    );
    let x = out.state.s[4];
    assert!(x > 0.0 && x < 0.3e-6, "presliding {x}");
}

#[test]
fn rail_segment_with_more_friction_holds_the_load_longer() {
    let plain = FrictionParams::default();
    let damaged = FrictionParams {
        segment: Some(RailSegment {
            start: -1.0,
            end: 1.0,
            factor: 1.6,
        }),
        ..Default::default()
    };
    // 1.3× the static level: breaks away on plain rail, not on 1.6× friction
    let f = force_step(1.3 * FrictionParams::default().static_level);
    assert!(run(&setup(plain, f.clone()), &zero_gain(), &mut ()).state.s[4] > 1e-6);
    assert_eq!(
        run(&setup(damaged, f), &zero_gain(), &mut ()).state.s[4],
        0.0
    );
}

#[test]
fn relief_valve_caps_pressure() {
    let p = PlantParams {
        relief_pressure: Some(1e6),
        ..Default::default()
    };
    let s = EpisodeSetup {
        plant: Plant::new(&p, &FrictionParams::default(), &Numerics::default(), 1e-3),
        force: Signal::new(&force_step(5000.0), vec![]),
        ..setup(FrictionParams::default(), SignalConfig::default())
    };
    let mut rec = Recorder::default();
    run(&s, &ControllerConfig::default(), &mut rec);
    let peak = rec
        .samples
        .iter()
        .map(|s| s.dp_pa.abs())
        .fold(0.0, f64::max);
    assert!(peak <= 1e6 + 1e-6, "{peak}");
}

#[test]
fn episodes_are_bitwise_deterministic() {
    let s = setup(FrictionParams::default(), force_step(30.0));
    let mut a = Recorder::default();
    let mut b = Recorder::default();
    run(&s, &ControllerConfig::default(), &mut a);
    run(&s, &ControllerConfig::default(), &mut b);
    assert!(a
        .samples
        .iter()
        .zip(&b.samples)
        .all(|(x, y)| x.x_m.to_bits() == y.x_m.to_bits()));
}

#[test]
fn runaway_episode_stops_early_and_is_a_finite_flagged_penalty() {
    use ehatune_objectives::{Aggregate, Metric, MetricsAccumulator, MetricsConfig};
    // 50 kN pushes the uncontrolled load through the leakage (v = ξF/A² ≈ 29 mm/s) past the
    // 0.17 m travel within the episode
    let s = EpisodeSetup {
        duration_s: 10.0,
        ..setup(
            FrictionParams {
                model: FrictionModel::None,
                ..Default::default()
            },
            force_step(50_000.0),
        )
    };
    let mut acc = MetricsAccumulator::new(&MetricsConfig::default(), 1e-3, 10.0, 0.0, &[0.1], 0.0);
    let out = run(&s, &zero_gain(), &mut acc);
    assert!(out.diverged, "{:?}", out.state);
    assert!(
        out.samples < 10_001,
        "stopped early at sample {}",
        out.samples
    );
    let m = acc.finish(out.diverged);
    assert!(m.diverged && m.settling_time_s.is_none());
    let a = Aggregate::new(&[m], 10.0, 0.17, 90.0, 0.9);
    assert_eq!(a.diverged_rate, 1.0);
    assert!(a
        .metrics
        .by_name()
        .all(|(_, st)| st.mean.is_finite() && st.worst.is_finite()));
    assert_eq!(a.stats_of(Metric::SettlingTime).worst, 10.0);
}

#[test]
fn paper_controllers_are_special_cases_of_the_scheduled_family() {
    use ehatune_sim::controller::ControllerKind::*;
    let reference = Signal::step(0.0, 0.01);
    let flow = Signal::step(3.0, 1e-8);
    let s = EpisodeSetup {
        reference,
        flow,
        duration_s: 6.0,
        encoder: EncoderParams::default(),
        ..setup(FrictionParams::default(), SignalConfig::default())
    };
    for (kind, ki) in [(P, 0.0), (Pi, 500.0), (NlI, 1500.0), (NlP, 0.0)] {
        let dedicated = ControllerConfig {
            kind,
            ki,
            ..Default::default()
        };
        let general = dedicated.as_scheduled();
        assert_eq!(general.kind, Scheduled);
        let (mut a, mut b) = (Recorder::default(), Recorder::default());
        run(&s, &dedicated, &mut a);
        run(&s, &general, &mut b);
        assert_eq!(a.samples.len(), b.samples.len());
        for (x, y) in a.samples.iter().zip(&b.samples) {
            assert_eq!(
                x.u_v.to_bits(),
                y.u_v.to_bits(),
                "{kind:?} at t = {}",
                x.t_s
            );
            assert_eq!(
                x.x_m.to_bits(),
                y.x_m.to_bits(),
                "{kind:?} at t = {}",
                x.t_s
            );
        }
    }
}

/// A delay of n samples applies the first command at sample n (the load at rest until then),
/// and the sampled-data phase margin shrinks as the delay grows.
#[test]
fn a_delay_of_n_samples_shifts_the_command_by_n() {
    let mut s = setup(FrictionParams::default(), SignalConfig::default());
    s.reference = Signal::new(
        &SignalConfig {
            steps: vec![Step {
                time_s: 0.0,
                size: 1e-3,
            }],
            ..Default::default()
        },
        vec![],
    );
    let trace = |delay: u32| {
        let c = ControllerConfig {
            delay_samples: delay,
            ..Default::default()
        };
        c.validate().expect("a valid delay");
        let mut r = Recorder::default();
        run(&s, &c, &mut r);
        r.samples
    };
    let u0 = trace(0)[0].u_v;
    assert!(u0 > 0.5, "first command {u0} V");
    for n in [1usize, 2, 5, 32] {
        let t = trace(n as u32);
        assert!(
            t[..n].iter().all(|x| x.u_v == 0.0),
            "delay {n}: moved early"
        );
        assert_eq!(t[n].u_v, u0, "delay {n}");
    }
    let too_long = ControllerConfig {
        delay_samples: MAX_DELAY_SAMPLES + 1,
        ..Default::default()
    };
    assert!(too_long.validate().is_err());
    let pm = |n: u32| {
        LinearModel::new(&PlantParams::default(), 760.0, 1e-3, n)
            .margins_sampled(585.0, 0.0)
            .phase_margin_deg
            .expect("a phase crossover")
    };
    let cont = |n: u32| {
        LinearModel::new(&PlantParams::default(), 760.0, 1e-3, n)
            .margins_continuous(585.0, 0.0)
            .phase_margin_deg
            .expect("a phase crossover")
    };
    assert!(
        pm(0) > pm(1) && pm(1) > pm(4),
        "{} {} {}",
        pm(0),
        pm(1),
        pm(4)
    );
    assert!(cont(0) > cont(4), "{} {}", cont(0), cont(4));
}

/// The DAC writes whole counts; a speed-limited drive caps the command at ω_max/κ_v.
#[test]
fn dac_quantisation_and_the_drive_speed_limit_shape_the_command() {
    let mut s = setup(FrictionParams::default(), SignalConfig::default());
    s.reference = Signal::new(
        &SignalConfig {
            steps: vec![Step {
                time_s: 0.0,
                size: 1e-2,
            }],
            ..Default::default()
        },
        vec![],
    );
    let trace = |c: ControllerConfig| {
        c.validate().expect("valid");
        let mut r = Recorder::default();
        run(&s, &c, &mut r);
        r.samples
    };
    let q = 10.0 / 255.0;
    let t = trace(ControllerConfig {
        dac_resolution_v: Some(q),
        ..Default::default()
    });
    assert!(t.iter().any(|x| x.u_v != 0.0));
    for x in &t {
        let counts = x.u_v / q;
        assert!(
            (counts - counts.round()).abs() < 1e-9,
            "{} V is not a whole count",
            x.u_v
        );
    }
    // 20.275 rad/s at κ_v = 40.55 rad/s/V: the command stays within ±0.5 V
    let t = trace(ControllerConfig {
        max_pump_speed_rad_s: Some(20.275),
        ..Default::default()
    });
    let peak = t.iter().map(|x| x.u_v.abs()).fold(0.0, f64::max);
    assert!((peak - 0.5).abs() < 1e-12, "peak {peak} V");
    assert!(t[0].saturated);
    let bad = ControllerConfig {
        dac_resolution_v: Some(0.0),
        ..Default::default()
    };
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("controller.dac_resolution_v"));
}
