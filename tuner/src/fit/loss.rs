//! The fit's loss: how far a simulated replay of a trace is from the measurement.
//!
//! Once the load sticks, a sample-by-sample error is a poor loss: a stick-slip plant stops a
//! count or two to either side of the target depending on details no model reproduces exactly,
//! and a cycle a few milliseconds out of phase doubles the error of a near-perfect fit. So the
//! loss combines what a stick-slip plant can reproduce:
//! - the RMS reading error, in counts, over the **large-motion part** (samples where the
//!   measured reading is more than [`LARGE_MOTION_COUNTS`] from the reference; all samples if
//!   there are none), which carries the plant's speed, stiffness and sliding friction;
//! - features robust where exact trajectories are not: rise time and settling time into
//!   ±[`SETTLE_BAND_COUNTS`] (per 10 ms), the mean offset from the target over the last
//!   [`TAIL_FRACTION`] of the trace (per count) and the amplitude of a limit cycle of at least
//!   [`CYCLE_MIN_COUNTS`] (per count). The thresholds keep encoder noise (a reading that
//!   flickers by a count around a still load) out of the features.
//!
//! - with a `dp_pa` column, the RMS error of the hydraulic force A·ΔP in newtons. A
//!   hydrostatic actuator is stiff against force (the paper's 1000 N step moves the load
//!   74 µm), so the Coulomb level barely shows in positions; the pressure shows it directly.
//!
//! Each term has a weight (`[fit.loss]`, all 1 by default); the loss of a fit is the sum over
//! its traces.

use ehatune_objectives::{EpisodeMetrics, MetricsAccumulator, MetricsConfig};
use ehatune_sim::controller::EncoderParams;
use ehatune_sim::episode::{Observer, Sample};
use serde::{Deserialize, Serialize};

use super::trace::Trace;
use super::INVALID_LOSS;
use crate::experiment::fit::LossWeights;

/// Samples farther than this many counts from the reference are the large-motion part.
pub const LARGE_MOTION_COUNTS: f64 = 10.0;
/// Settling is into ±this many counts (or the experiment's band if wider): a reading that
/// flickers by a count with encoder noise is settled.
pub const SETTLE_BAND_COUNTS: f64 = 3.0;
/// A limit cycle counts only from this peak-to-peak amplitude, counts: a hunting load moves by
/// several counts, a noisy reading of a still one by one or two.
pub const CYCLE_MIN_COUNTS: f64 = 3.0;
/// The final offset is the mean reading − reference over this last fraction of the trace.
pub const TAIL_FRACTION: f64 = 0.1;

/// What the loss compares between measurement and simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Features {
    /// 10-90 % rise time, s (the trace's length if it never rises).
    pub rise_s: f64,
    /// Settling time into the band and staying, s (the trace's length if never).
    pub settling_s: f64,
    /// Reading − reference at the end, counts.
    pub final_offset_counts: f64,
    /// Peak-to-peak amplitude of a limit cycle, counts (0 if none).
    pub cycle_amplitude_counts: f64,
}

impl Features {
    fn of(m: &EpisodeMetrics, duration_s: f64, final_offset_m: f64, count_m: f64) -> Self {
        let amplitude = m.limit_cycle_amplitude_m / count_m;
        Self {
            rise_s: m.rise_time_s.unwrap_or(duration_s),
            settling_s: m.settling_time_s.unwrap_or(duration_s),
            final_offset_counts: final_offset_m / count_m,
            cycle_amplitude_counts: if m.limit_cycle && amplitude >= CYCLE_MIN_COUNTS - 1e-9 {
                amplitude
            } else {
                0.0
            },
        }
    }
}

/// The first sample of the tail the final offset is averaged over.
fn tail_start(n: usize) -> usize {
    let tail = ((n as f64 * TAIL_FRACTION) as usize).max(20).min(n);
    n - tail
}

/// The loss of one replay and its terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TraceLoss {
    /// The weighted sum.
    pub total: f64,
    /// RMS reading error over the large-motion part, counts.
    pub rms_counts: f64,
    /// RMS error of the hydraulic force A·ΔP, N (0 without a `dp_pa` column).
    pub rms_force_n: f64,
    /// The correlation of successive residuals of the reading (simulated − measured), over
    /// the whole trace: near 0 for residuals that are encoder noise, near 1 for a miss that
    /// is smooth at the sample rate, i.e. structure (absent in older fit.json: 0).
    #[serde(default)]
    pub residual_lag_correlation: f64,
    /// The simulation's features.
    pub simulated: Features,
    /// The measurement's features.
    pub measured: Features,
}

/// The count the loss measures in: the encoder resolution, or 1 µm for an ideal encoder.
pub fn count_m(resolution_m: f64) -> f64 {
    if resolution_m > 0.0 {
        resolution_m
    } else {
        1e-6
    }
}

/// The time of the trace's last reference change, s.
pub fn step_time_s(trace: &Trace) -> f64 {
    let r = &trace.x_ref_m;
    (1..r.len())
        .rev()
        .find(|&i| r[i] != r[i - 1])
        .map_or(0.0, |i| trace.t_s[i])
}

/// The metrics accumulator for a trace of sample time `ts` (settling into at least
/// [`SETTLE_BAND_COUNTS`]) read by `encoder`: with reading noise, the limit-cycle search follows the filtered reading
/// with the noise's hysteresis, as the episodes' metrics do, so that a load creeping towards
/// its target under a flickering reading is no cycle (settling tests the unfiltered error).
fn accumulator(
    trace: &Trace,
    cfg: &MetricsConfig,
    ts: f64,
    encoder: &EncoderParams,
) -> MetricsAccumulator {
    let resolution_m = encoder.resolution;
    // cycles are looked for over the second half of the hold after the last reference change
    // (the catch-up at the end of a ramp is not one)
    let hold_s = 0.5 * (trace.duration_s() - step_time_s(trace));
    let cfg = MetricsConfig {
        band_m: cfg.band_m.max(SETTLE_BAND_COUNTS * count_m(resolution_m)),
        cycle_window_s: Some(cfg.cycle_window_s.unwrap_or(hold_s).min(hold_s).max(ts)),
        // settling needs no filter: its band of SETTLE_BAND_COUNTS keeps a flickering
        // reading settled, where a filtered error near the band would leave it by chance
        settle_filter_s: 0.0,
        ..cfg.clone()
    };
    MetricsAccumulator::new(
        &cfg,
        ts,
        trace.duration_s(),
        step_time_s(trace),
        &[],
        resolution_m,
    )
    .with_encoder_noise(encoder.noise, resolution_m)
}

/// The measurement's features, read by `encoder`.
pub fn measured_features(
    trace: &Trace,
    cfg: &MetricsConfig,
    ts: f64,
    encoder: &EncoderParams,
) -> Features {
    let mut acc = accumulator(trace, cfg, ts, encoder);
    let c = count_m(encoder.resolution);
    for k in 0..trace.len() {
        let e = trace.x_ref_m[k] - trace.x_meas_m[k];
        let s = Sample {
            k,
            t_s: trace.t_s[k],
            x_ref_m: trace.x_ref_m[k],
            x_m: trace.x_meas_m[k],
            x_meas_m: trace.x_meas_m[k],
            error_m: e,
            error_counts: (e / c).round() as i64,
            u_v: trace.u_v.as_ref().map_or(0.0, |u| u[k]),
            ..Sample::default()
        };
        acc.sample(&s);
    }
    let n = trace.len();
    let t0 = tail_start(n);
    let offset = (t0..n)
        .map(|k| trace.x_meas_m[k] - trace.x_ref_m[k])
        .sum::<f64>()
        / (n - t0).max(1) as f64;
    Features::of(&acc.finish(false), trace.duration_s(), offset, c)
}

/// Watches a simulated replay of a trace and compares it online (no trajectory is kept).
pub struct ReplayObserver<'a> {
    trace: &'a Trace,
    /// The residual of the sample before.
    previous: Option<f64>,
    sum_lag: f64,
    count_m: f64,
    sum_sq: f64,
    n_large: usize,
    sum_sq_all: f64,
    n_all: usize,
    tail_from: usize,
    tail_sum_m: f64,
    tail_n: usize,
    area_m2: f64,
    force_sum_sq: f64,
    acc: MetricsAccumulator,
}

impl<'a> ReplayObserver<'a> {
    /// An observer of a replay of `trace` read by `encoder` on a piston of `area_m2` (for
    /// the force term).
    pub fn new(
        trace: &'a Trace,
        cfg: &MetricsConfig,
        ts: f64,
        encoder: &EncoderParams,
        area_m2: f64,
    ) -> Self {
        Self {
            trace,
            previous: None,
            sum_lag: 0.0,
            count_m: count_m(encoder.resolution),
            sum_sq: 0.0,
            n_large: 0,
            sum_sq_all: 0.0,
            n_all: 0,
            tail_from: tail_start(trace.len()),
            tail_sum_m: 0.0,
            tail_n: 0,
            area_m2,
            force_sum_sq: 0.0,
            acc: accumulator(trace, cfg, ts, encoder),
        }
    }

    /// The loss, once the replay is over.
    pub fn finish(&self, diverged: bool, measured: &Features, w: &LossWeights) -> TraceLoss {
        let rms_counts = if self.n_large > 0 {
            (self.sum_sq / self.n_large as f64).sqrt()
        } else {
            (self.sum_sq_all / self.n_all.max(1) as f64).sqrt()
        };
        let d = self.trace.duration_s();
        let offset = self.tail_sum_m / self.tail_n.max(1) as f64;
        let rms_force_n = if self.trace.dp_pa.is_some() {
            (self.force_sum_sq / self.n_all.max(1) as f64).sqrt()
        } else {
            0.0
        };
        let simulated = Features::of(&self.acc.finish(diverged), d, offset, self.count_m);
        let residual_lag_correlation = match self.sum_sq_all > 0.0 {
            true => self.sum_lag / self.sum_sq_all,
            false => 0.0,
        };
        TraceLoss {
            total: total(w, rms_counts, rms_force_n, measured, &simulated, diverged),
            rms_counts,
            rms_force_n,
            residual_lag_correlation,
            simulated,
            measured: *measured,
        }
    }
}

impl Observer for ReplayObserver<'_> {
    #[inline]
    fn sample(&mut self, s: &Sample) {
        self.acc.sample(s);
        let Some(&meas) = self.trace.x_meas_m.get(s.k) else {
            return;
        };
        let d = (s.x_meas_m - meas) / self.count_m;
        self.sum_sq_all += d * d;
        if let Some(p) = self.previous {
            self.sum_lag += d * p;
        }
        self.previous = Some(d);
        self.n_all += 1;
        if let Some(dp) = &self.trace.dp_pa {
            let f = (s.dp_pa - dp[s.k]) * self.area_m2;
            self.force_sum_sq += f * f;
        }
        if (self.trace.x_ref_m[s.k] - meas).abs() > LARGE_MOTION_COUNTS * self.count_m {
            self.sum_sq += d * d;
            self.n_large += 1;
        }
        if s.k >= self.tail_from {
            self.tail_sum_m += s.x_meas_m - s.x_ref_m;
            self.tail_n += 1;
        }
    }
}

/// The weighted sum of the terms (a diverged replay costs [`INVALID_LOSS`]).
pub fn total(
    w: &LossWeights,
    rms_counts: f64,
    rms_force_n: f64,
    m: &Features,
    s: &Features,
    diverged: bool,
) -> f64 {
    if diverged || !(rms_counts.is_finite() && rms_force_n.is_finite()) {
        return INVALID_LOSS;
    }
    let t = w.rms * rms_counts
        + w.force * rms_force_n
        + w.rise * (s.rise_s - m.rise_s).abs() / 0.01
        + w.settling * (s.settling_s - m.settling_s).abs() / 0.01
        + w.final_offset * (s.final_offset_counts - m.final_offset_counts).abs()
        + w.cycle * (s.cycle_amplitude_counts - m.cycle_amplitude_counts).abs();
    t.min(INVALID_LOSS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::fit::TraceSpec;

    /// A first-order approach to a 1 mm step read by a 1 µm encoder, with time constant `tau`
    /// and final offset `offset` counts.
    fn trace(tau: f64, offset: f64) -> Trace {
        let n = 1001;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let x_ref = vec![1e-3; n];
        let x_meas = t
            .iter()
            .map(|t| ((1e-3 * (1.0 - (-t / tau).exp()) + offset * 1e-6) / 1e-6).round() * 1e-6)
            .collect();
        Trace {
            path: "synthetic.csv".into(),
            spec: TraceSpec {
                csv: "synthetic.csv".into(),
                set: Default::default(),
                columns: Default::default(),
                mode: Default::default(),
            },
            t_s: t,
            x_ref_m: x_ref,
            x_meas_m: x_meas,
            u_v: None,
            f_dis_n: None,
            q_dis_m3_s: None,
            dp_pa: None,
        }
    }

    fn replay(sim: &Trace, measured: &Trace) -> TraceLoss {
        let cfg = MetricsConfig::default();
        let enc = EncoderParams::default();
        let m = measured_features(measured, &cfg, 1e-3, &enc);
        let mut obs = ReplayObserver::new(measured, &cfg, 1e-3, &enc, 5e-4);
        for k in 0..sim.len() {
            let e = sim.x_ref_m[k] - sim.x_meas_m[k];
            obs.sample(&Sample {
                k,
                t_s: sim.t_s[k],
                x_ref_m: sim.x_ref_m[k],
                x_m: sim.x_meas_m[k],
                x_meas_m: sim.x_meas_m[k],
                error_m: e,
                error_counts: (e / 1e-6).round() as i64,
                ..Sample::default()
            });
        }
        obs.finish(false, &m, &LossWeights::default())
    }

    #[test]
    fn a_perfect_replay_costs_nothing() {
        let t = trace(0.05, 0.0);
        let l = replay(&t, &t);
        assert_eq!(l.total, 0.0, "{l:?}");
        assert_eq!(l.rms_counts, 0.0);
    }

    #[test]
    fn the_loss_grows_with_the_mismatch_and_sees_the_offset() {
        let m = trace(0.05, 0.0);
        let near = replay(&trace(0.055, 0.0), &m);
        let far = replay(&trace(0.08, 0.0), &m);
        assert!(
            0.0 < near.total && near.total < far.total,
            "{near:?} {far:?}"
        );
        assert!(far.simulated.rise_s > far.measured.rise_s);
        // two counts off at the end: the offset term says 2, the RMS barely moves
        let off = replay(&trace(0.05, 2.0), &m);
        assert!(
            (off.simulated.final_offset_counts - 2.0).abs() < 1e-9,
            "{off:?}"
        );
        assert!(off.rms_counts <= 2.0 + 1e-9);
        assert!(off.total >= 2.0);
    }

    /// A 1 mm step whose load creeps the last counts to its target through the cycle window
    /// (8 µm to 0.2 µm over 1.05-2 s), read by a 1 µm encoder with 0.3 µm of noise.
    fn creeping() -> Trace {
        let mut t = trace(0.05, 0.0);
        let n = 2001;
        t.t_s = (0..n).map(|k| k as f64 * 1e-3).collect();
        t.x_ref_m = (0..n).map(|k| if k < 100 { 0.0 } else { 1e-3 }).collect();
        // xorshift and Box-Muller: a fixed noise realisation
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut uniform = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        t.x_meas_m = (t.t_s.iter().zip(&t.x_ref_m))
            .map(|(&ts, &r)| {
                let e = match ts < 0.1 {
                    true => 0.0,
                    false => 1e-3 * (-(ts - 0.1) / 0.05).exp() + 8e-6 * (-(ts - 1.05) / 0.25).exp(),
                };
                let g = (-2.0 * (1.0 - uniform()).ln()).sqrt()
                    * (std::f64::consts::TAU * uniform()).cos();
                ((r - e + 0.3e-6 * g) / 1e-6).round() * 1e-6
            })
            .collect();
        t
    }

    #[test]
    fn a_creep_under_a_flickering_reading_is_no_limit_cycle() {
        let cfg = MetricsConfig::default();
        let t = creeping();
        // taken as a noiseless reading, the flicker on the creep reverses often enough to
        // look like hunting of the creep's size
        let raw = measured_features(&t, &cfg, 1e-3, &EncoderParams::default());
        assert!(raw.cycle_amplitude_counts >= CYCLE_MIN_COUNTS, "{raw:?}");
        // with the encoder's noise the cycle search follows the filtered reading: no cycle,
        // and settling into ±3 counts is the unfiltered reading's, as without noise
        let noisy = EncoderParams {
            resolution: 1e-6,
            noise: 0.3e-6,
        };
        let f = measured_features(&t, &cfg, 1e-3, &noisy);
        assert_eq!(f.cycle_amplitude_counts, 0.0, "{f:?}");
        assert_eq!(f.settling_s, raw.settling_s);
        assert_eq!(f.rise_s, raw.rise_s);
    }

    #[test]
    fn a_diverged_replay_is_a_finite_penalty() {
        let w = LossWeights::default();
        let f = Features {
            rise_s: 0.1,
            settling_s: 0.2,
            final_offset_counts: 0.0,
            cycle_amplitude_counts: 0.0,
        };
        assert_eq!(total(&w, 1.0, 0.0, &f, &f, true), 1e6);
        assert_eq!(total(&w, f64::NAN, 0.0, &f, &f, false), 1e6);
    }
}

crate::wire_struct!(Features {
    rise_s,
    settling_s,
    final_offset_counts,
    cycle_amplitude_counts,
});

crate::wire_struct!(TraceLoss {
    total,
    rms_counts,
    rms_force_n,
    residual_lag_correlation,
    simulated,
    measured,
});
