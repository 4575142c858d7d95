//! The closed-loop episode: controller samples at T_s, plant integrated between them.
//!
//! [`run`] is the hot loop. It allocates nothing: the setup is built once per scenario, the
//! controller state lives on the stack, and per-sample results go to an [`Observer`]
//! (monomorphised, so a metric accumulator costs what its arithmetic costs). Given the same
//! setup and controller it is bit-for-bit deterministic.

use crate::controller::{Controller, ControllerConfig, EncoderParams, ErrorSample, SameError};
use crate::plant::{idx, Held, Plant, PlantState};
use crate::signal::{Signal, QUIET_GUARD_S};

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
    /// A plant outside the simulator that steps in place of `plant` (an FMU): `plant` then
    /// gives only the travel and command limits. `None`: the simulator's own plant.
    pub external: Option<SharedPlant>,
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

    /// Called instead of [`Observer::sample`] for a sample whose target, reading and error
    /// are bit for bit those of the one before (a stuck load read by a noiseless encoder):
    /// an observer may skip the work that depends on those alone. The default does not.
    #[inline(always)]
    fn sample_same_reading(&mut self, s: &Sample) {
        self.sample(s);
    }

    /// Whether this observer takes a stuck run's samples as a hold ([`Observer::hold`]):
    /// it needs of them no more than what repeats and the largest |ΔP|. An observer that
    /// keeps every sample (a trace) does not.
    #[inline(always)]
    fn takes_holds(&self) -> bool {
        false
    }

    /// The samples `from..to` of a hold (only for an observer that [takes
    /// holds](Observer::takes_holds)): a stuck load whose command, reading and error repeat,
    /// each sample `s` but for its index `k`, its time `k as f64 * ts` and its plant readings
    /// (pressure, pump speed, friction force), whose largest |ΔP| is `s.dp_pa`. It must give
    /// what the samples one by one would (the default takes them one by one).
    #[inline(always)]
    fn hold(&mut self, s: &Sample, from: usize, to: usize, ts: f64) {
        for k in from..to {
            self.sample_same_reading(&Sample {
                k,
                t_s: k as f64 * ts,
                ..*s
            });
        }
    }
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

    #[inline(always)]
    fn sample_same_reading(&mut self, s: &Sample) {
        self.0.sample_same_reading(s);
        self.1.sample_same_reading(s);
    }

    #[inline(always)]
    fn takes_holds(&self) -> bool {
        self.0.takes_holds() && self.1.takes_holds()
    }

    #[inline(always)]
    fn hold(&mut self, s: &Sample, from: usize, to: usize, ts: f64) {
        self.0.hold(s, from, to, ts);
        self.1.hold(s, from, to, ts);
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

/// The ring of delayed outputs (`controller.delay_samples` + `plant.lag_samples` ≤ this, checked
/// by validation).
const MAX_DELAY: usize = crate::controller::MAX_DELAY_SAMPLES as usize;

mod external;
mod open_loop;
pub use external::{ExternalPlant, ExternalStep, Reading, SharedPlant};
pub use open_loop::run_open_loop;

/// Runs one closed-loop episode with `controller`, reporting each sample to `obs`.
pub fn run<O: Observer>(
    setup: &EpisodeSetup,
    controller: &ControllerConfig,
    obs: &mut O,
) -> Outcome {
    if let Some(p) = &setup.external {
        return external::run_external(setup, controller, p.as_ref(), obs);
    }
    let plant = &setup.plant;
    let ts = controller.sample_time;
    let limit = plant.numerics().travel_limit;
    let enc = &setup.encoder;
    let cx = Context {
        setup,
        ts,
        u_max: controller.command_limit_v(plant.params().u_max, plant.params().motor_gain()),
        dac: controller.dac_resolution_v,
        delay: (controller.delay_samples + plant.params().lag_samples).min(MAX_DELAY as u32)
            as usize,
    };
    let mut ctrl = controller.build(enc.resolution);
    let mut st = plant.rest_state(setup.reference.initial());
    let mut sig = Sampling {
        noise: Noise::new(setup.noise_seed, enc.noise),
        held: [0.0f64; MAX_DELAY],
        quiet: Quiet::default(),
        last: None,
        before: None,
        target: (setup.reference.initial().to_bits() ^ 1, 0i64),
    };
    let n = sample_count(setup.duration_s, ts);
    // a stuck load with a noiseless encoder reads the same every sample: such stretches go
    // through `StuckRun`, the same arithmetic with less around it
    let lean = enc.noise == 0.0 && cx.delay == 0;
    let mut k = 0;
    while k < n {
        // the sample's output, and the quiet values of the signals if it is in a stretch
        let mut taken: Option<(f64, Option<Values>)> = None;
        if lean && st.friction.stuck {
            let quiet = &sig.quiet;
            if let (Some(end_s), Some((a, b, e, m))) =
                (quiet.stretch_end(k as f64 * ts, ts), sig.last)
            {
                let x_seen = st.s[idx::X] + 0.0;
                let (x_ref, f, q) = quiet.values;
                if a == x_ref.to_bits() && b == x_seen.to_bits() {
                    let run = StuckRun {
                        setup,
                        ts,
                        u_max: cx.u_max,
                        dac: cx.dac,
                        n,
                        end_s,
                        x_ref,
                        f,
                        q,
                        e,
                        x_meas: m,
                    };
                    match run.go(k, &mut ctrl, &mut st, obs) {
                        StuckEnd::Take(next) if next > k => {
                            k = next;
                            continue;
                        }
                        StuckEnd::Take(_) => {}
                        StuckEnd::Advance(at, u) => {
                            k = at;
                            taken = Some((u, Some(quiet.values)));
                        }
                        StuckEnd::Done => break,
                    }
                }
            }
        }
        let (u, signals) = match taken {
            Some(taken) => taken,
            None => {
                let out = sig.sample(&cx, k, &st, &mut ctrl, obs);
                if k + 1 == n {
                    break;
                }
                out
            }
        };
        let t = k as f64 * ts;
        k += 1;
        // most samples of a tuning episode are stuck ones in a quiet stretch: those first
        if let Some((_, f, q)) = signals {
            if !plant.stay_stuck(&mut st, u, f, q) {
                plant.advance_held(&mut st, u, t, Held::Quiet(f, q), &setup.force, &setup.flow);
            }
        } else {
            plant.advance(&mut st, u, t, &setup.force, &setup.flow);
        }
        let xs = st.s[idx::X];
        if !(xs.is_finite() && xs.abs() <= limit && st.s[idx::DP].is_finite()) {
            return Outcome {
                diverged: true,
                samples: k,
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

/// What stays the same over an episode of [`run`].
struct Context<'a> {
    setup: &'a EpisodeSetup,
    ts: f64,
    /// The command limit, V.
    u_max: f64,
    /// The DAC's step, V (`None`: a continuous command).
    dac: Option<f64>,
    /// Output delay, samples.
    delay: usize,
}

/// What [`run`]'s general sample keeps from one sample to the next.
struct Sampling {
    noise: Noise,
    /// Outputs waiting out the delay, one slot per sample of it.
    held: [f64; MAX_DELAY],
    quiet: Quiet,
    /// The reading and error of the last sample (bits of the target and the seen position),
    /// reused while target and position repeat.
    last: Option<(u64, u64, ErrorSample, f64)>,
    /// The reading of the last sample reported (a stuck run's are the same): bits of target,
    /// reading and error, error counts.
    before: Option<(u64, u64, u64, i64)>,
    /// The target in counts: (bits of the target, its counts).
    target: (u64, i64),
}

impl Sampling {
    /// Sample `k` in general: read, control, report; the command to apply and the quiet
    /// values of the signals if the sample is in a quiet stretch.
    #[inline(always)]
    fn sample<O: Observer>(
        &mut self,
        cx: &Context<'_>,
        k: usize,
        st: &PlantState,
        ctrl: &mut Controller,
        obs: &mut O,
    ) -> (f64, Option<Values>) {
        let (setup, enc) = (cx.setup, &cx.setup.encoder);
        let t = k as f64 * cx.ts;
        let x = st.s[idx::X];
        let x_seen = x + self.noise.next();
        let signals = self.quiet.at(setup, t, cx.ts);
        let x_ref = match signals {
            Some((x_ref, ..)) => x_ref,
            None => setup.reference.value(t),
        };
        let (e, x_meas) = match self.last {
            Some((a, b, e, m)) if a == x_ref.to_bits() && b == x_seen.to_bits() => (e, m),
            _ => {
                if self.target.0 != x_ref.to_bits() {
                    self.target = (x_ref.to_bits(), enc.counts(x_ref));
                }
                let e = enc.error_to(self.target.1, x_ref, x_seen);
                let m = enc.measure(x_seen);
                self.last = Some((x_ref.to_bits(), x_seen.to_bits(), e, m));
                (e, m)
            }
        };
        let cmd = ctrl.step(e);
        let mut u_new = cmd.clamp(-cx.u_max, cx.u_max);
        if let Some(q) = cx.dac {
            // the DAC writes whole counts, never beyond the limit
            u_new = ((u_new / q).round() * q).clamp(-cx.u_max, cx.u_max);
        }
        // a delay of d samples: the output of sample k waits in slot k mod d until k + d
        let u = match cx.delay {
            0 => u_new,
            d => {
                let slot = k % d;
                std::mem::replace(&mut self.held[slot], u_new)
            }
        };
        let (f_dis, q_dis) = match signals {
            Some((_, f, q)) => (f, q),
            None => (setup.force.value(t), setup.flow.value(t)),
        };
        let sample = Sample {
            k,
            t_s: t,
            x_ref_m: x_ref,
            x_m: x,
            x_meas_m: x_meas,
            error_m: e.m,
            error_counts: e.counts,
            v_m_s: st.s[idx::V],
            dp_pa: st.s[idx::DP],
            u_v: u,
            saturated: cmd.abs() > cx.u_max,
            w_p_rad_s: setup.plant.pump_speed(st),
            f_friction_n: st.f_friction_n,
            f_dis_n: f_dis,
            q_dis_m3_s: q_dis,
            stuck: st.friction.stuck,
        };
        // (the target, reading and error of the sample before, bits and counts)
        let reading = (x_ref.to_bits(), x_meas.to_bits(), e.m.to_bits(), e.counts);
        if self.before == Some(reading) {
            obs.sample_same_reading(&sample);
        } else {
            obs.sample(&sample);
        }
        self.before = Some(reading);
        (u, signals)
    }
}

/// A stretch of samples over which the load is stuck, the reference and disturbances are
/// quiet and the reading repeats (a noiseless encoder, no output delay): [`run`]'s sample with
/// everything that cannot change taken out, bit for bit the same.
struct StuckRun<'a> {
    setup: &'a EpisodeSetup,
    ts: f64,
    u_max: f64,
    dac: Option<f64>,
    n: usize,
    /// End of the quiet stretch ([`Quiet::stretch_end`]), s.
    end_s: f64,
    x_ref: f64,
    f: f64,
    q: f64,
    e: ErrorSample,
    x_meas: f64,
}

impl StuckRun<'_> {
    /// Samples from `k0` while the load stays stuck.
    #[inline(never)]
    fn go<O: Observer>(
        &self,
        k0: usize,
        ctrl: &mut Controller,
        outer: &mut PlantState,
        obs: &mut O,
    ) -> StuckEnd {
        let (ts, u_max) = (self.ts, self.u_max);
        let plant = &self.setup.plant;
        // the state in a local (registers), handed back at every end of the run
        let mut here = *outer;
        let st = &mut here;
        // a force below this stays stuck without its level computed (`stay_stuck_lean`)
        let mut floor_n = f64::NEG_INFINITY;
        let mut lean = false;
        let mut law = ctrl.same_error(self.e);
        let mut end = |st: &mut PlantState, lean: bool, law: &SameError, how: StuckEnd| {
            if lean {
                plant.settle_excess(st);
            }
            ctrl.resume(law);
            *outer = *st;
            how
        };
        let holds = obs.takes_holds();
        let mut k = k0;
        while k < self.n {
            let t = k as f64 * ts;
            if t + ts + QUIET_GUARD_S >= self.end_s {
                return end(st, lean, &law, StuckEnd::Take(k));
            }
            let integral = law.integral_bits();
            let cmd = law.step();
            let mut u = cmd.clamp(-u_max, u_max);
            if let Some(q) = self.dac {
                u = ((u / q).round() * q).clamp(-u_max, u_max);
            }
            // (the run starts where the sample before read the same: `run` checks)
            let sample = Sample {
                k,
                t_s: t,
                x_ref_m: self.x_ref,
                x_m: st.s[idx::X],
                x_meas_m: self.x_meas,
                error_m: self.e.m,
                error_counts: self.e.counts,
                v_m_s: st.s[idx::V],
                dp_pa: st.s[idx::DP],
                u_v: u,
                saturated: cmd.abs() > u_max,
                w_p_rad_s: plant.pump_speed(st),
                f_friction_n: st.f_friction_n,
                f_dis_n: self.f,
                q_dis_m3_s: self.q,
                stuck: true,
            };
            obs.sample_same_reading(&sample);
            if k + 1 == self.n {
                return end(st, lean, &law, StuckEnd::Done);
            }
            // (staying stuck leaves the position and a finite pressure)
            if !plant.stay_stuck_lean(st, u, self.f, self.q, &mut floor_n) {
                return end(st, lean, &law, StuckEnd::Advance(k, u));
            }
            lean = true;
            k += 1;
            // a frozen law (its integral gated out, or no error to integrate) repeats this
            // command: an observer that takes holds is handed the samples to the end of the
            // stretch at once, the plant still stepped sample by sample
            if holds && integral == law.integral_bits() && integral == law_after_step(&law) {
                match self.hold_from(k, st, u, &sample, &mut floor_n, obs) {
                    HoldEnd::Until(next) => k = next,
                    HoldEnd::Done => return end(st, lean, &law, StuckEnd::Done),
                    HoldEnd::Breaks(at) => return end(st, lean, &law, StuckEnd::Advance(at, u)),
                }
            }
        }
        end(st, lean, &law, StuckEnd::Done)
    }
}

/// Where a hold ended.
enum HoldEnd {
    /// Before sample `k` (the stretch ends there): the general loop of the run goes on.
    Until(usize),
    /// After the episode's last sample.
    Done,
    /// Sample `k` was held, and the load breaks away in it.
    Breaks(usize),
}

impl StuckRun<'_> {
    /// Samples from `k` with the command `u` of `sample` (a frozen law): the plant stepped
    /// as [`StuckRun::go`] steps it, the samples handed to `obs` as one hold, to the end of
    /// the quiet stretch, the episode, or a breakaway.
    #[inline(never)]
    fn hold_from<O: Observer>(
        &self,
        k: usize,
        st: &mut PlantState,
        u: f64,
        sample: &Sample,
        floor_n: &mut f64,
        obs: &mut O,
    ) -> HoldEnd {
        let plant = &self.setup.plant;
        let (n, ts) = (self.n, self.ts);
        // sample j ends the hold (the stretch's guard) from the first j ≥ k with
        // j·ts + ts + guard ≥ end (increasing in j: found from an estimate)
        let guard = |j: usize| (j as f64 * ts) + ts + QUIET_GUARD_S >= self.end_s;
        let mut until = (((self.end_s - ts - QUIET_GUARD_S) / ts).max(0.0) as usize)
            .max(k)
            .min(n);
        while until > k && guard(until - 1) {
            until -= 1;
        }
        while until < n && !guard(until) {
            until += 1;
        }
        // samples k.. report the state and step it, but the episode's last only reports it
        let steps = until.min(n.saturating_sub(1)).saturating_sub(k);
        let mut peak_dp = 0.0f64;
        let taken = plant.hold_stuck(st, (u, self.f, self.q), floor_n, steps, &mut peak_dp);
        let mut j = k + taken;
        let held = if taken < steps {
            // sample j was held, and the load breaks away in it
            j += 1;
            HoldEnd::Breaks(j - 1)
        } else if j >= n {
            HoldEnd::Done
        } else if until < n && j == until {
            HoldEnd::Until(j)
        } else {
            // the episode's last sample
            peak_dp = peak_dp.max(st.s[idx::DP].abs());
            j += 1;
            HoldEnd::Done
        };
        if j > k {
            let s = Sample {
                dp_pa: peak_dp,
                ..*sample
            };
            obs.hold(&s, k, j, self.ts);
        }
        held
    }
}

/// The integral a frozen law keeps after one more step (bits): a law whose integral moves is
/// no fixed point.
#[inline(always)]
fn law_after_step(law: &SameError) -> u64 {
    let mut next = *law;
    next.step();
    next.integral_bits()
}

/// Where a [`StuckRun`] ended.
enum StuckEnd {
    /// At sample `k`, not yet taken: the general loop takes it.
    Take(usize),
    /// Sample `k` taken and reported with output `u`; the load breaks away in it, so the
    /// plant's general step remains.
    Advance(usize, f64),
    /// After the episode's last sample.
    Done,
}

/// Reference (m), force (N) and flow (m³/s) at a sample.
type Values = (f64, f64, f64);

/// Where the reference and both disturbances are quiet ([`Signal::quiet_until`]), with their
/// values there: the episode reads them once per quiet stretch, not every sample.
#[derive(Default)]
struct Quiet {
    /// Sample times below this minus a sample and the guard are quiet, s (0: look again).
    end_s: f64,
    /// Reference, force and flow in the stretch.
    values: Values,
}

impl Quiet {
    /// The three signals' values if the sample `[t, t + ts)` lies in a quiet stretch.
    #[inline(always)]
    fn at(&mut self, setup: &EpisodeSetup, t: f64, ts: f64) -> Option<Values> {
        if t + ts + QUIET_GUARD_S < self.end_s {
            return Some(self.values);
        }
        self.look(setup, t, ts)
    }

    /// The end of the quiet stretch the sample `[t, t + ts)` lies in (looked up before, by
    /// [`Quiet::at`]), if it does.
    #[inline(always)]
    fn stretch_end(&self, t: f64, ts: f64) -> Option<f64> {
        (t + ts + QUIET_GUARD_S < self.end_s).then_some(self.end_s)
    }

    /// Past the end of the stretch: where the next one ends, if this sample starts one.
    #[inline(never)]
    fn look(&mut self, setup: &EpisodeSetup, t: f64, ts: f64) -> Option<Values> {
        self.end_s = setup
            .reference
            .quiet_until(t)
            .min(setup.force.quiet_until(t))
            .min(setup.flow.quiet_until(t));
        if t + ts + QUIET_GUARD_S < self.end_s {
            self.values = (
                setup.reference.value(t),
                setup.force.value(t),
                setup.flow.value(t),
            );
            return Some(self.values);
        }
        None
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{ControllerKind, EncoderParams};
    use crate::friction::{FrictionModel, FrictionParams};
    use crate::params::PlantParams;
    use crate::plant::Numerics;
    use crate::signal::{Impulse, Ramp, SignalConfig, Step};

    /// The episode loop as it was before quiet stretches and stuck runs: every sample asks
    /// the signals and the plant's general step.
    fn reference_loop(
        setup: &EpisodeSetup,
        controller: &ControllerConfig,
    ) -> (Vec<Sample>, Outcome) {
        let plant = &setup.plant;
        let ts = controller.sample_time;
        let u_max = controller.command_limit_v(plant.params().u_max, plant.params().motor_gain());
        let enc = &setup.encoder;
        let mut ctrl = controller.build(enc.resolution);
        let mut st = plant.rest_state(setup.reference.initial());
        let mut noise = Noise::new(setup.noise_seed, enc.noise);
        let n = sample_count(setup.duration_s, ts);
        let d = (controller.delay_samples + plant.params().lag_samples) as usize;
        let mut held = [0.0f64; MAX_DELAY];
        let mut out = vec![];
        for k in 0..n {
            let t = k as f64 * ts;
            let x = st.s[idx::X];
            let x_seen = x + noise.next();
            let x_ref = setup.reference.value(t);
            let e = enc.error(x_ref, x_seen);
            let cmd = ctrl.step(e);
            let mut u_new = cmd.clamp(-u_max, u_max);
            if let Some(q) = controller.dac_resolution_v {
                u_new = ((u_new / q).round() * q).clamp(-u_max, u_max);
            }
            let u = if d == 0 {
                u_new
            } else {
                std::mem::replace(&mut held[k % d], u_new)
            };
            out.push(Sample {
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
            let limit = plant.numerics().travel_limit;
            if !(xs.is_finite() && xs.abs() <= limit && st.s[idx::DP].is_finite()) {
                let o = Outcome {
                    diverged: true,
                    samples: k + 1,
                    state: st,
                };
                return (out, o);
            }
        }
        let o = Outcome {
            diverged: false,
            samples: n,
            state: st,
        };
        (out, o)
    }

    fn signal(cfg: SignalConfig) -> Signal {
        Signal::new(&cfg, vec![])
    }

    /// Bit for bit the reference loop, on episodes that exercise every way a sample is taken:
    /// stuck runs, steps, ramps and impulses in the reference and disturbances, a noisy
    /// encoder, an output delay, a DAC, stick-slip, LuGre and no friction.
    #[test]
    fn quiet_stretches_and_stuck_runs_change_no_bit() {
        let steps = |v: &[(f64, f64)]| {
            v.iter()
                .map(|&(time_s, size)| Step { time_s, size })
                .collect()
        };
        let references = [
            signal(SignalConfig {
                steps: steps(&[(0.0, 0.01)]),
                ..Default::default()
            }),
            signal(SignalConfig {
                initial: -0.0,
                steps: steps(&[(0.1, 2e-3), (0.4, -1e-3), (0.4, 0.0), (0.7005, 5e-6)]),
                ramps: vec![Ramp {
                    start_s: 0.55,
                    end_s: Some(0.6),
                    rate: 0.01,
                }],
                ..Default::default()
            }),
        ];
        let forces = [
            Signal::constant(0.0),
            signal(SignalConfig {
                steps: steps(&[(0.3, 40.0)]),
                impulses: vec![Impulse {
                    time_s: 0.5,
                    peak: 40.0,
                    duration_s: 1.5e-3,
                }],
                ramps: vec![Ramp {
                    start_s: 0.8,
                    end_s: None,
                    rate: -20.0,
                }],
                ..Default::default()
            }),
        ];
        let flows = [
            Signal::constant(0.0),
            signal(SignalConfig {
                steps: steps(&[(0.65, 2e-8)]),
                ..Default::default()
            }),
        ];
        let frictions = [
            FrictionParams::default(),
            FrictionParams {
                model: FrictionModel::StickSlip,
                ..Default::default()
            },
            FrictionParams {
                model: FrictionModel::Lugre,
                ..Default::default()
            },
            FrictionParams {
                model: FrictionModel::None,
                ..Default::default()
            },
        ];
        let controllers = [
            ControllerConfig {
                kind: ControllerKind::Scheduled,
                kp: 600.0,
                switched_gain: 3000.0,
                switch_threshold: 8e-6,
                ki: 900.0,
                ..Default::default()
            },
            // an integrator that winds up while stuck: hunting by a few counts
            ControllerConfig {
                kind: ControllerKind::Scheduled,
                kp: 1200.0,
                switched_gain: 5000.0,
                switch_threshold: 20e-6,
                ki: 40000.0,
                integral_threshold: 50e-6,
                ..Default::default()
            },
            ControllerConfig {
                kind: ControllerKind::Pi,
                kp: 500.0,
                ki: 300.0,
                ..Default::default()
            },
            ControllerConfig {
                kind: ControllerKind::NlI,
                kp: 500.0,
                ki: 3000.0,
                integral_threshold: 6e-6,
                ..Default::default()
            },
            ControllerConfig {
                kind: ControllerKind::NlP,
                kp: 400.0,
                switched_gain: 2000.0,
                switch_threshold: 4e-6,
                ..Default::default()
            },
            ControllerConfig {
                kind: ControllerKind::Scheduled,
                kp: 600.0,
                switched_gain: 2500.0,
                switch_threshold: 5e-6,
                hysteresis: 3e-6,
                ki: 1500.0,
                ..Default::default()
            },
            ControllerConfig {
                kind: ControllerKind::Scheduled,
                kp: 600.0,
                switched_gain: 2500.0,
                switch_threshold: 5e-6,
                blend: 4e-6,
                ki: 1500.0,
                ..Default::default()
            },
            ControllerConfig {
                delay_samples: 2,
                dac_resolution_v: Some(10.0 / 32768.0),
                ..Default::default()
            },
        ];
        let mut cases = 0;
        for (i, friction) in frictions.iter().enumerate() {
            let plant = Plant::new(
                &PlantParams::default(),
                friction,
                &Numerics::default(),
                1e-3,
            );
            for (j, reference) in references.iter().enumerate() {
                for (force, flow) in forces.iter().zip(&flows) {
                    for noise in [0.0, 0.3e-6] {
                        let setup = EpisodeSetup {
                            plant: plant.clone(),
                            encoder: EncoderParams {
                                noise,
                                ..Default::default()
                            },
                            reference: reference.clone(),
                            force: force.clone(),
                            flow: flow.clone(),
                            duration_s: if i == 2 { 0.3 } else { 1.0 },
                            noise_seed: 7,
                            external: None,
                        };
                        for c in &controllers {
                            let (want, want_out) = reference_loop(&setup, c);
                            let mut rec = Recorder::default();
                            let got_out = run(&setup, c, &mut rec);
                            assert_eq!(got_out, want_out, "case {i} {j} {noise}");
                            assert_eq!(rec.samples.len(), want.len());
                            for (a, b) in rec.samples.iter().zip(&want) {
                                // compare bits: NaN-free, and −0 ≠ +0
                                assert_eq!(format!("{a:?}"), format!("{b:?}"), "case {i} {j}");
                            }
                            cases += 1;
                        }
                    }
                }
            }
        }
        assert_eq!(cases, 256);
    }
}
