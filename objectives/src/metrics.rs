//! Per-episode metrics, computed online from the samples of one episode.
//!
//! All metrics use what the controller and the user see: the encoder reading and the error
//! `e = x_ref − x_meas`. Definitions (T_s the sample time, t_step the time of the last change of
//! the reference, Δ its size):
//!
//! - **rise time**: from the first sample where the reading has moved 10 % of Δ from its value
//!   at t_step to the first where it has moved 90 %; `None` if it never gets there.
//! - **settling time**: time from t_step to the first sample after which `|e| ≤ band` holds to
//!   the end; `None` if that final stretch inside the band is shorter than the tail window
//!   (`tail_s`), so an oscillation that happens to be inside at the end does not count.
//! - **overshoot**: the largest excursion of the reading beyond the target, in the direction of
//!   the step, as % of |Δ| (0 if none; 0 when there is no step).
//! - **steady-state error**: mean and max of |e| over the tail window (the last `tail_s`).
//! - **IAE** `Σ|e|·T_s`, **ITAE** `Σ t·|e|·T_s`, **control effort** `Σ u²·T_s` (V²·s),
//!   peak |u|, fraction of samples in saturation, peak |ΔP|.
//! - **recovery time** per disturbance event at τ: the time from τ until |e| ≤ band holds up
//!   to the next event (or the end); `None` if it is outside the band at that point.
//! - **limit cycle**: in the cycle window (the last `cycle_window_s`), a *reversal* is a move
//!   of the reading of at least 2 counts (more than one encoder quantum; for an ideal encoder,
//!   of `cycle_min_amplitude_m`) back from its running extreme. A limit cycle is at least
//!   `min_reversals` reversals; its amplitude is the peak-to-peak of the reading in the window
//!   and its period twice the mean time between reversals. One-count flicker never counts.
//!   After a disturbance event, from the first sample outside the band until the reading has
//!   been back within it for `rebound_hold_s`, samples are not searched: the rebound of a hammer blow is a transient
//!   (the recovery time measures it), not a self-sustained cycle. A cycle that never comes
//!   within the band after an event is therefore not flagged as a cycle; its recovery time is
//!   `None` instead.
//! - **with a noisy encoder** (`encoder.noise` σ > 0, set by
//!   [`MetricsAccumulator::with_encoder_noise`]), what firmware could compute from the reading
//!   alone: the limit-cycle search follows the reading through a first-order low-pass filter of
//!   time constant `cycle_filter_s` (0.2 s), and a reversal must exceed ¾ count plus six
//!   standard deviations of the filtered noise (σ_f = σ_r·√(a/(2−a)), σ_r² = σ² + res²/12 the
//!   reading's noise, a = T_s/τ the filter gain; 0.75 µm + 0.17 µm for σ = 0.5 µm on a 1 µm
//!   encoder). A still load's flicker then never reverses, while a micrometre of stick-slip
//!   hunting still does; the amplitude is the filtered reading's peak-to-peak. Settling and
//!   recovery test the error filtered over `settle_filter_s` (10 ms) against the band: the
//!   noise no longer pushes a load resting inside the band out of it; a load within
//!   band − 4σ_r·√(a/(2−a)) of the target stays settled. Without noise nothing is filtered.

use ehatune_sim::episode::{Observer, Sample};
use serde::{Deserialize, Serialize};

/// Settings of the metrics, from the experiment's `[metrics]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Settling band ±band_m around the target, m. Default 1e-6. A step no larger than twice
    /// the band is judged against half the step instead, so that a load that never moves is
    /// not settled by standing still (a 1 µm step in a ±1 µm band must reach the target
    /// within ±0.5 µm).
    pub band_m: f64,
    /// Tail window for steady-state error, s. Default 1.
    pub tail_s: f64,
    /// Window at the end of the episode searched for a limit cycle, s. Default (absent): the
    /// soak of a soaked episode (see `soak_s`), else the last half of the episode. A cycle of
    /// a period up to a third of the window shows at least five reversals in it.
    pub cycle_window_s: Option<f64>,
    /// Reversals in the window that make a limit cycle. Default 3.
    pub min_reversals: u32,
    /// Smallest reversal with an ideal encoder, m. Default 2e-6.
    pub cycle_min_amplitude_m: f64,
    /// After a disturbance event drives the reading out of the band, how long it must stay
    /// back within the band before the limit-cycle search resumes, s. Default 0.05: longer
    /// than the oil column's rebound ringing (≈ 20 ms period), far shorter than stick-slip
    /// hunting (seconds).
    pub rebound_hold_s: f64,
    /// With a noisy encoder (`encoder.noise` > 0): time constant of the low-pass filter on
    /// the reading that the limit-cycle search follows, s. Default 0.2.
    pub cycle_filter_s: f64,
    /// With a noisy encoder: time constant of the low-pass filter on the error that settling
    /// and recovery test against the band, s. Default 0.01.
    pub settle_filter_s: f64,
    /// The soak, s: how much longer than `duration_s` the episodes that judge a result run
    /// (the best's summaries, the final re-ranking, the check after a tune, verify and the
    /// export check), so that slow stick-slip hunting and a creep out of the band after
    /// "settling" are seen; the search itself keeps `duration_s`. Default (absent): three
    /// times the slowest hunting period the controllers judged can produce,
    /// 4·F_s/(k_i·q·dF/du) with F_s the static friction, q an encoder count and dF/du the
    /// force per volt on a held load, within [20, 60] s (20 s without integral action). 0: no
    /// soak.
    pub soak_s: Option<f64>,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            band_m: 1e-6,
            tail_s: 1.0,
            cycle_window_s: None,
            min_reversals: 3,
            cycle_min_amplitude_m: 2e-6,
            rebound_hold_s: 0.05,
            cycle_filter_s: 0.2,
            settle_filter_s: 0.01,
            soak_s: None,
        }
    }
}

/// Everything measured on one episode. `None` (JSON null) where a metric is undefined.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// 10-90 % rise time, s.
    pub rise_time_s: Option<f64>,
    /// Settling time into ±band (staying to the end), s.
    pub settling_time_s: Option<f64>,
    /// Overshoot, % of the step.
    pub overshoot_pct: f64,
    /// Error at the last sample (target − reading), m.
    pub final_error_m: f64,
    /// Mean |e| over the tail, m.
    pub mean_abs_error_tail_m: f64,
    /// Max |e| over the tail, m.
    pub max_abs_error_tail_m: f64,
    /// ∫|e| dt, m·s.
    pub iae_m_s: f64,
    /// ∫t·|e| dt, m·s².
    pub itae_m_s2: f64,
    /// ∫u² dt, V²·s.
    pub control_effort_v2_s: f64,
    /// max |u|, V.
    pub peak_u_v: f64,
    /// Fraction of samples with the command clipped.
    pub saturation_fraction: f64,
    /// max |ΔP|, Pa.
    pub peak_dp_pa: f64,
    /// Recovery time per disturbance event, s.
    pub recovery_times_s: Vec<Option<f64>>,
    /// The longest recovery (None if any never recovered or there are no events).
    pub recovery_time_s: Option<f64>,
    /// Whether a limit cycle was detected.
    pub limit_cycle: bool,
    /// Peak-to-peak of the reading in the cycle window, m (0 without a cycle).
    pub limit_cycle_amplitude_m: f64,
    /// Period of the cycle, s.
    pub limit_cycle_period_s: Option<f64>,
    /// Reversals in the cycle window.
    pub reversals: u32,
    /// True if the episode diverged (stopped early).
    pub diverged: bool,
}

/// At most this many disturbance events are tracked per episode (no allocation per episode).
pub const MAX_EVENTS: usize = 16;

/// Online accumulator of [`EpisodeMetrics`]; an [`Observer`] of the episode.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    cfg: MetricsConfig,
    ts: f64,
    duration_s: f64,
    step_time_s: f64,
    quantum: f64,
    events: [f64; MAX_EVENTS],
    n_events: usize,
    // state
    x_start: Option<f64>,
    target: f64,
    delta: f64,
    /// The band settling is judged against: `band_m`, or half a smaller step
    /// ([`MetricsAccumulator::with_step`]).
    band: f64,
    t10: Option<f64>,
    t90: Option<f64>,
    last_outside: Option<f64>,
    last_t: f64,
    last_e: f64,
    peak_over: f64,
    tail_sum: f64,
    tail_n: u64,
    tail_max: f64,
    iae: f64,
    itae: f64,
    effort: f64,
    peak_u: f64,
    sat: u64,
    n: u64,
    peak_dp: f64,
    ev_last_outside: [Option<f64>; MAX_EVENTS],
    ev_end_outside: [bool; MAX_EVENTS],
    // limit cycle
    dir: i8,
    extreme: f64,
    win_min: f64,
    win_max: f64,
    reversals: u32,
    first_rev: f64,
    last_rev: f64,
    /// Index of the next event not yet reached.
    next_event: usize,
    /// An event happened and the reading has not left the band since.
    armed: bool,
    /// The reading left the band after an event and is not back yet.
    recovering: bool,
    /// While recovering, since when the reading has been within the band.
    back_since: Option<f64>,
    /// Noisy encoder: the filters' gains (0 = no filter) and states.
    noise: NoiseFilters,
    /// The last sample ran the limit-cycle search.
    cycled: bool,
}

/// The low-pass filters a noisy reading goes through before the band and cycle tests, and the
/// cycle hysteresis they allow (see the module documentation).
#[derive(Debug, Clone, Copy, Default)]
struct NoiseFilters {
    /// Gain of the cycle filter per sample (0: no filter).
    a_cycle: f64,
    /// Gain of the settling filter per sample.
    a_settle: f64,
    /// Filtered reading, m.
    x: Option<f64>,
    /// Filtered error, m.
    e: Option<f64>,
}

impl MetricsAccumulator {
    /// A fresh accumulator for an episode of `duration_s` at sample time `ts` whose last
    /// reference change is at `step_time_s`, with disturbance events at `events` (the first
    /// [`MAX_EVENTS`] are tracked), and an encoder of resolution `resolution` (0 = ideal).
    pub fn new(
        cfg: &MetricsConfig,
        ts: f64,
        duration_s: f64,
        step_time_s: f64,
        events: &[f64],
        resolution: f64,
    ) -> Self {
        let mut ev = [f64::INFINITY; MAX_EVENTS];
        let n_events = events.len().min(MAX_EVENTS);
        ev[..n_events].copy_from_slice(&events[..n_events]);
        Self {
            cfg: cfg.clone(),
            ts,
            duration_s,
            step_time_s,
            quantum: if resolution > 0.0 {
                2.0 * resolution * (1.0 - 1e-9)
            } else {
                cfg.cycle_min_amplitude_m
            },
            events: ev,
            n_events,
            x_start: None,
            target: 0.0,
            delta: 0.0,
            band: cfg.band_m,
            t10: None,
            t90: None,
            last_outside: None,
            last_t: 0.0,
            last_e: 0.0,
            peak_over: 0.0,
            tail_sum: 0.0,
            tail_n: 0,
            tail_max: 0.0,
            iae: 0.0,
            itae: 0.0,
            effort: 0.0,
            peak_u: 0.0,
            sat: 0,
            n: 0,
            peak_dp: 0.0,
            ev_last_outside: [None; MAX_EVENTS],
            ev_end_outside: [false; MAX_EVENTS],
            dir: 0,
            extreme: 0.0,
            win_min: f64::INFINITY,
            win_max: f64::NEG_INFINITY,
            reversals: 0,
            first_rev: 0.0,
            last_rev: 0.0,
            next_event: 0,
            armed: false,
            recovering: false,
            back_since: None,
            noise: NoiseFilters::default(),
            cycled: false,
        }
    }

    /// For an encoder whose reading carries Gaussian noise of `std_m` (m, 0 = none): the
    /// limit-cycle search follows the reading low-pass filtered over `cycle_filter_s`, with a
    /// hysteresis of ¾ count plus 6 standard deviations of the filtered noise; settling and
    /// recovery test the error filtered over `settle_filter_s` against the band.
    pub fn with_encoder_noise(mut self, std_m: f64, resolution: f64) -> Self {
        if std_m.is_nan() || std_m <= 0.0 {
            return self;
        }
        let gain = |tau: f64| (self.ts / tau.max(self.ts)).min(1.0);
        let a = gain(self.cfg.cycle_filter_s);
        // reading noise: the Gaussian part plus the quantisation it dithers (res²/12); an
        // exponential filter of gain a keeps a/(2 − a) of its variance
        let sigma = (std_m * std_m + resolution * resolution / 12.0).sqrt();
        let sigma_f = sigma * (a / (2.0 - a)).sqrt();
        let base = if resolution > 0.0 {
            0.75 * resolution
        } else {
            0.5 * self.cfg.cycle_min_amplitude_m
        };
        self.quantum = base + 6.0 * sigma_f;
        self.noise = NoiseFilters {
            a_cycle: a,
            a_settle: gain(self.cfg.settle_filter_s),
            x: None,
            e: None,
        };
        self
    }

    /// For an episode whose reference moves by `step_m` in all (m): a step no larger than
    /// twice the band is settled only within half of it (see [`MetricsConfig::band_m`]).
    pub fn with_step(mut self, step_m: f64) -> Self {
        if step_m.is_finite() && step_m != 0.0 {
            self.band = self.cfg.band_m.min(0.5 * step_m.abs());
        }
        self
    }

    fn cycle_start(&self) -> f64 {
        let w = self.cfg.cycle_window_s.unwrap_or(0.5 * self.duration_s);
        self.duration_s - w
    }

    /// Closes the episode: `diverged` says whether it stopped early.
    pub fn finish(&self, diverged: bool) -> EpisodeMetrics {
        let settling = match self.last_outside {
            None => Some(0.0),
            Some(t) if t + self.ts <= self.last_t - self.cfg.tail_s.min(self.last_t) + 1e-9 => {
                Some((t + self.ts - self.step_time_s).max(0.0))
            }
            _ => None,
        };
        let mut rec = Vec::with_capacity(self.n_events);
        for j in 0..self.n_events {
            let r = if self.ev_end_outside[j] || self.events[j] > self.last_t {
                None
            } else {
                Some(match self.ev_last_outside[j] {
                    None => 0.0,
                    Some(t) => t + self.ts - self.events[j],
                })
            };
            rec.push(r);
        }
        let recovery = if rec.is_empty() || rec.iter().any(Option::is_none) {
            None
        } else {
            rec.iter().flatten().copied().reduce(f64::max)
        };
        let lc = self.reversals >= self.cfg.min_reversals.max(1);
        let period = (self.reversals >= 2)
            .then(|| 2.0 * (self.last_rev - self.first_rev) / (self.reversals - 1) as f64);
        let n = self.n.max(1) as f64;
        EpisodeMetrics {
            rise_time_s: match (self.t10, self.t90) {
                (Some(a), Some(b)) => Some(b - a),
                _ => None,
            },
            settling_time_s: if diverged { None } else { settling },
            overshoot_pct: if self.delta != 0.0 {
                100.0 * self.peak_over / self.delta.abs()
            } else {
                0.0
            },
            final_error_m: self.last_e,
            mean_abs_error_tail_m: if self.tail_n > 0 {
                self.tail_sum / self.tail_n as f64
            } else {
                0.0
            },
            max_abs_error_tail_m: self.tail_max,
            iae_m_s: self.iae,
            itae_m_s2: self.itae,
            control_effort_v2_s: self.effort,
            peak_u_v: self.peak_u,
            saturation_fraction: self.sat as f64 / n,
            peak_dp_pa: self.peak_dp,
            recovery_times_s: rec,
            recovery_time_s: if diverged { None } else { recovery },
            limit_cycle: lc,
            limit_cycle_amplitude_m: if lc { self.win_max - self.win_min } else { 0.0 },
            limit_cycle_period_s: if lc { period } else { None },
            reversals: self.reversals,
            diverged,
        }
    }
}

impl Observer for MetricsAccumulator {
    #[inline(always)]
    fn sample(&mut self, s: &Sample) {
        let t = s.t_s;
        let e = s.error_m;
        let f = &mut self.noise;
        let (e_band, x_cycle) = if f.a_cycle > 0.0 {
            let ef = f.e.map_or(e, |y| y + f.a_settle * (e - y));
            let xf = f.x.map_or(s.x_meas_m, |y| y + f.a_cycle * (s.x_meas_m - y));
            f.e = Some(ef);
            f.x = Some(xf);
            (ef, xf)
        } else {
            (e, s.x_meas_m)
        };
        let outside = e_band.abs() > self.band * (1.0 + 1e-9);
        self.last_t = t;
        self.last_e = e;
        self.n += 1;
        self.band_and_cycles(s, outside, x_cycle, true);
    }

    /// A sample with the reading, error and target of the one before.
    #[inline(always)]
    fn sample_same_reading(&mut self, s: &Sample) {
        // the noise filters move even when the reading does not
        if self.noise.a_cycle > 0.0 {
            return self.sample(s);
        }
        let outside = s.error_m.abs() > self.band * (1.0 + 1e-9);
        self.last_t = s.t_s;
        self.last_e = s.error_m;
        self.n += 1;
        self.band_and_cycles(s, outside, s.x_meas_m, false);
    }

    /// Without a noisy encoder (whose filters move every sample) a hold needs nothing per
    /// sample but the sums.
    fn takes_holds(&self) -> bool {
        self.noise.a_cycle == 0.0
    }

    /// The samples `from..to` of a hold, `s` repeated (its ΔP the hold's largest): taken in
    /// stretches where nothing but the sums moves, each sum added to sample by sample in order (so bit for bit what the
    /// samples one by one give), the rest (a crossing of the tail or cycle window, a recovery
    /// in progress) one by one.
    fn hold(&mut self, s: &Sample, from: usize, to: usize, ts: f64) {
        let at = |k: usize| Sample {
            k,
            t_s: k as f64 * ts,
            ..*s
        };
        if self.noise.a_cycle > 0.0 || ts != self.ts {
            for k in from..to {
                self.sample_same_reading(&at(k));
            }
            return;
        }
        let outside = s.error_m.abs() > self.band * (1.0 + 1e-9);
        let mut k = from;
        while k < to {
            let n = self.steady_run(k, to, ts, outside);
            if n == 0 {
                self.sample_same_reading(&at(k));
                k += 1;
            } else {
                self.held_run(s, k, k + n, ts, outside);
                k += n;
            }
        }
    }
}

impl MetricsAccumulator {
    /// The part of a sample after the noise filters: `outside` the band, `x_cycle` the
    /// reading the cycle search follows. With `moved` false the reading, error and target are
    /// those of the sample before, which then did all that depends on them alone (where the
    /// reading stands against the step; the cycle search, if it ran): that is skipped, and
    /// would change nothing.
    #[inline(always)]
    fn band_and_cycles(&mut self, s: &Sample, outside: bool, x_cycle: f64, moved: bool) {
        let t = s.t_s;
        let ae = s.error_m.abs();
        if moved || self.x_start.is_none() {
            self.against_step(s, t, outside);
        } else if outside {
            self.last_outside = Some(t);
        }
        if t >= self.duration_s - self.cfg.tail_s - 1e-12 {
            self.tail_sum += ae;
            self.tail_n += 1;
            self.tail_max = self.tail_max.max(ae);
        }
        self.iae += ae * self.ts;
        self.itae += t * ae * self.ts;
        self.effort += s.u_v * s.u_v * self.ts;
        self.peak_u = self.peak_u.max(s.u_v.abs());
        self.sat += s.saturated as u64;
        self.peak_dp = self.peak_dp.max(s.dp_pa.abs());
        for j in 0..self.n_events {
            let start = self.events[j];
            let end = if j + 1 < self.n_events {
                self.events[j + 1]
            } else {
                f64::INFINITY
            };
            if t >= start && t < end {
                if outside {
                    self.ev_last_outside[j] = Some(t);
                }
                self.ev_end_outside[j] = outside;
            }
        }
        while self.next_event < self.n_events && t >= self.events[self.next_event] {
            self.next_event += 1;
            self.armed = true;
        }
        if self.armed && outside {
            self.armed = false;
            self.recovering = true;
        }
        // whether the sample before ran the cycle search
        let was = std::mem::replace(&mut self.cycled, false);
        if self.recovering {
            if outside {
                self.back_since = None;
                return;
            }
            let since = *self.back_since.get_or_insert(t);
            if t - since < self.cfg.rebound_hold_s - 1e-12 {
                return;
            }
            // back within the band for good: the search restarts its direction from here
            self.recovering = false;
            self.back_since = None;
            self.dir = 0;
        }
        if t >= self.cycle_start() - 1e-12 {
            self.cycled = true;
            if moved || !was {
                self.follow_cycle(t, x_cycle);
            }
        }
    }

    /// How many samples from `k` (up to `to`) a hold can take at once: none while anything
    /// but the sums would change on the way (the step not yet on, an event due, a recovery
    /// that may end, the tail or the cycle window starting); else up to the next such point.
    fn steady_run(&self, k: usize, to: usize, ts: f64, outside: bool) -> usize {
        let t = |i: usize| i as f64 * ts;
        let t0 = t(k);
        if self.x_start.is_none() || t0 < self.step_time_s - 1e-12 {
            return 0;
        }
        if self.next_event < self.n_events || (self.recovering && !outside) {
            // an event still ahead, or a recovery whose hold may end: one by one
            if self.next_event < self.n_events && self.events[self.next_event] <= t(to - 1) {
                return 0;
            }
            if self.recovering && !outside {
                return 0;
            }
        }
        if self.armed && outside {
            return 0;
        }
        let cycle = self.cycle_start() - 1e-12;
        let searching = !(self.recovering && outside);
        if searching && t0 >= cycle && !self.cycled {
            return 0;
        }
        // the stretch ends where the tail or the cycle window starts
        // (the first sample at or after the nearer of the two ahead: t(i) rises with i, so it
        // is found from an estimate, as the sample by sample scan would find it)
        let tail = self.duration_s - self.cfg.tail_s - 1e-12;
        let mut ahead = f64::INFINITY;
        if t0 < tail {
            ahead = tail;
        }
        if searching && t0 < cycle {
            ahead = ahead.min(cycle);
        }
        let mut end = ((ahead / ts).ceil().max(0.0) as usize).clamp(k, to);
        while end > k && t(end - 1) >= ahead {
            end -= 1;
        }
        while end < to && t(end) < ahead {
            end += 1;
        }
        // every sample of the run in the same event window
        for j in 0..self.n_events {
            let inside = |ti: f64| {
                let end_j = if j + 1 < self.n_events {
                    self.events[j + 1]
                } else {
                    f64::INFINITY
                };
                ti >= self.events[j] && ti < end_j
            };
            if end > k && inside(t0) != inside(t(end - 1)) {
                return 0;
            }
        }
        end - k
    }

    /// Samples `a..b` of a hold in a steady run ([`MetricsAccumulator::steady_run`]): what
    /// `band_and_cycles` would do to each, the sums in sample order.
    fn held_run(&mut self, s: &Sample, a: usize, b: usize, ts: f64, outside: bool) {
        let t = |i: usize| i as f64 * ts;
        let last = t(b - 1);
        let ae = s.error_m.abs();
        self.last_t = last;
        self.last_e = s.error_m;
        self.n += (b - a) as u64;
        if outside {
            self.last_outside = Some(last);
        }
        // each sum added to sample by sample, the sums side by side in one loop (independent
        // chains of additions: the loop takes about as long as one)
        let (d, e) = (ae * self.ts, s.u_v * s.u_v * self.ts);
        let (mut iae, mut itae, mut effort) = (self.iae, self.itae, self.effort);
        let in_tail = t(a) >= self.duration_s - self.cfg.tail_s - 1e-12;
        let mut tail_sum = self.tail_sum;
        for i in a..b {
            iae += d;
            itae += t(i) * ae * self.ts;
            effort += e;
            if in_tail {
                tail_sum += ae;
            }
        }
        if in_tail {
            self.tail_sum = tail_sum;
            self.tail_n += (b - a) as u64;
            self.tail_max = self.tail_max.max(ae);
        }
        (self.iae, self.itae, self.effort) = (iae, itae, effort);
        self.peak_u = self.peak_u.max(s.u_v.abs());
        self.sat += (b - a) as u64 * s.saturated as u64;
        self.peak_dp = self.peak_dp.max(s.dp_pa.abs());
        for j in 0..self.n_events {
            let end = if j + 1 < self.n_events {
                self.events[j + 1]
            } else {
                f64::INFINITY
            };
            if t(a) >= self.events[j] && t(a) < end {
                if outside {
                    self.ev_last_outside[j] = Some(last);
                }
                self.ev_end_outside[j] = outside;
            }
        }
        if self.recovering {
            // (outside: a steady run of a recovery has the reading out of the band)
            self.back_since = None;
            self.cycled = false;
            return;
        }
        self.cycled = t(a) >= self.cycle_start() - 1e-12;
    }

    /// Settling and rise against the step, once the step is on.
    #[inline(always)]
    fn against_step(&mut self, s: &Sample, t: f64, outside: bool) {
        if t >= self.step_time_s - 1e-12 {
            let x0 = *self.x_start.get_or_insert(s.x_meas_m);
            if self.delta == 0.0 && s.x_ref_m != x0 {
                self.target = s.x_ref_m;
                self.delta = s.x_ref_m - x0;
            }
            if self.delta != 0.0 {
                if self.t90.is_none() {
                    // (t90 comes after t10)
                    let moved = (s.x_meas_m - x0) / self.delta;
                    if self.t10.is_none() && moved >= 0.1 {
                        self.t10 = Some(t);
                    }
                    if moved >= 0.9 {
                        self.t90 = Some(t);
                    }
                }
                let over = (s.x_meas_m - self.target) * self.delta.signum();
                self.peak_over = self.peak_over.max(over);
            }
            if outside {
                self.last_outside = Some(t);
            }
        } else if outside {
            self.last_outside = Some(t);
        }
    }

    /// The limit-cycle search: reversals of the reading by at least the quantum.
    #[inline(always)]
    fn follow_cycle(&mut self, t: f64, x_cycle: f64) {
        let x = x_cycle;
        self.win_min = self.win_min.min(x);
        self.win_max = self.win_max.max(x);
        if self.dir == 0 {
            if x - self.win_min >= self.quantum {
                self.dir = 1;
                self.extreme = x;
            } else if self.win_max - x >= self.quantum {
                self.dir = -1;
                self.extreme = x;
            }
        } else {
            let d = self.dir as f64;
            if (x - self.extreme) * d > 0.0 {
                self.extreme = x;
            } else if (self.extreme - x) * d >= self.quantum {
                if self.reversals == 0 {
                    self.first_rev = t;
                }
                self.reversals += 1;
                self.last_rev = t;
                self.dir = -self.dir;
                self.extreme = x;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whole episodes through `run`, whose stuck runs and repeated readings take the lean
    /// calls, against an observer that only has `sample`: the same metrics, bit for bit.
    #[test]
    fn episodes_lean_and_plain_agree() {
        use ehatune_sim::prelude::*;
        struct Plain(MetricsAccumulator);
        impl Observer for Plain {
            fn sample(&mut self, s: &Sample) {
                self.0.sample(s);
            }
        }
        let setup = |friction: FrictionParams, force: Signal| EpisodeSetup {
            plant: ehatune_sim::plant::Plant::new(
                &ehatune_sim::params::PlantParams::default(),
                &friction,
                &ehatune_sim::plant::Numerics::default(),
                TS,
            ),
            encoder: EncoderParams::default(),
            reference: Signal::step(0.0, 0.01),
            force,
            flow: Signal::constant(0.0),
            duration_s: 3.0,
            noise_seed: 1,
            external: None,
        };
        let mut n = 0;
        for friction in [
            FrictionParams::default(),
            FrictionParams {
                model: FrictionModel::StickSlip,
                ..Default::default()
            },
        ] {
            for force in [Signal::constant(0.0), Signal::step(1.5, 35.0)] {
                let sc = setup(friction.clone(), force);
                for (kp, ks, ki) in [
                    (300.0, 0.0, 0.0),
                    (700.0, 4000.0, 1500.0),
                    (1200.0, 5000.0, 0.0),
                ] {
                    let c = ControllerConfig {
                        kind: ControllerKind::Scheduled,
                        kp,
                        switched_gain: ks,
                        switch_threshold: 10e-6,
                        ki,
                        ..Default::default()
                    };
                    let events = sc.force.event_times();
                    let cfg = MetricsConfig::default();
                    let make = || MetricsAccumulator::new(&cfg, TS, 3.0, 0.0, &events, RES);
                    let (mut lean, mut plain) = (make(), Plain(make()));
                    let a = run(&sc, &c, &mut lean);
                    let b = run(&sc, &c, &mut plain);
                    let (a, b) = (lean.finish(a.diverged), plain.0.finish(b.diverged));
                    assert_eq!(format!("{a:?}"), format!("{b:?}"));
                    n += 1;
                }
            }
        }
        assert_eq!(n, 12);
    }

    /// Soak-long episodes, where a stuck load sits at a fixed point of the loop for most of
    /// the samples and the episode takes them as holds: every metric bit for bit what the
    /// samples one by one give (a plain observer), and most samples held.
    #[test]
    fn holds_change_no_metric() {
        use ehatune_sim::prelude::*;
        struct Plain(MetricsAccumulator);
        impl Observer for Plain {
            fn sample(&mut self, s: &Sample) {
                self.0.sample(s);
            }
        }
        /// The accumulator, counting the samples it is handed as holds.
        struct Counted(MetricsAccumulator, usize);
        impl Observer for Counted {
            fn sample(&mut self, s: &Sample) {
                self.0.sample(s);
            }
            fn sample_same_reading(&mut self, s: &Sample) {
                self.0.sample_same_reading(s);
            }
            fn takes_holds(&self) -> bool {
                self.0.takes_holds()
            }
            fn hold(&mut self, s: &Sample, from: usize, to: usize, ts: f64) {
                self.1 += to - from;
                self.0.hold(s, from, to, ts);
            }
        }
        let (mut held, mut total, mut n) = (0, 0, 0);
        for duration in [3.0, 25.0] {
            for (step_t, step) in [(0.0, 0.01), (0.5, 3e-6), (0.0, -2e-3)] {
                for force in [
                    Signal::constant(0.0),
                    Signal::step(1.5, 35.0),
                    Signal::new(
                        &SignalConfig {
                            impulses: vec![Impulse {
                                time_s: 1.0,
                                peak: 200.0,
                                duration_s: 0.002,
                            }],
                            ..Default::default()
                        },
                        vec![],
                    ),
                ] {
                    let sc = EpisodeSetup {
                        plant: ehatune_sim::plant::Plant::new(
                            &ehatune_sim::params::PlantParams::default(),
                            &FrictionParams::default(),
                            &ehatune_sim::plant::Numerics::default(),
                            TS,
                        ),
                        encoder: EncoderParams::default(),
                        reference: Signal::step(step_t, step),
                        force,
                        flow: Signal::constant(0.0),
                        duration_s: duration,
                        noise_seed: 1,
                        external: None,
                    };
                    for (kp, ks, ki, gate) in [
                        (585.0, 0.0, 0.0, 5e-6),
                        (585.0, 3000.0, 0.0, 5e-6),
                        (700.0, 4000.0, 1500.0, 3e-6),
                        (1200.0, 800.0, 500.0, 2e-6),
                    ] {
                        let c = ControllerConfig {
                            kind: ControllerKind::Scheduled,
                            kp,
                            switched_gain: ks,
                            switch_threshold: 10e-6,
                            ki,
                            integral_threshold: gate,
                            ..Default::default()
                        };
                        let events = sc.force.event_times();
                        let cfg = MetricsConfig {
                            cycle_window_s: Some(duration / 2.0),
                            ..Default::default()
                        };
                        let make = || {
                            MetricsAccumulator::new(&cfg, TS, duration, step_t, &events, RES)
                                .with_step(step)
                        };
                        let (mut lean, mut plain) = (Counted(make(), 0), Plain(make()));
                        let a = run(&sc, &c, &mut lean);
                        let b = run(&sc, &c, &mut plain);
                        let (x, y) = (lean.0.finish(a.diverged), plain.0.finish(b.diverged));
                        assert_eq!(format!("{x:?}"), format!("{y:?}"), "{c:?} {duration}");
                        assert_eq!(a.state.s, b.state.s);
                        held += lean.1;
                        total += a.samples;
                        n += 1;
                    }
                }
            }
        }
        assert_eq!(n, 72);
        assert!(held * 2 > total, "{held} of {total} samples held");
    }

    /// Readings that stand still for a while, step by a count or two, and stand again (a
    /// load that sticks, hunts and settles), with an event and noise filters or not: the
    /// repeated samples given to `sample_same_reading` leave every metric bit for bit as
    /// `sample` does.
    #[test]
    fn same_reading_samples_change_no_metric() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (mut checked, mut settled, mut cycles) = (0, 0, 0);
        for case in 0..200 {
            let duration = 2.5;
            let events: &[f64] = if case % 3 == 0 { &[0.7] } else { &[] };
            let cfg = MetricsConfig::default();
            let make = || {
                let a = MetricsAccumulator::new(&cfg, TS, duration, 0.05, events, RES);
                if case % 5 == 0 {
                    a.with_encoder_noise(0.2e-6, RES)
                } else {
                    a
                }
            };
            let (mut plain, mut lean) = (make(), make());
            let n = (duration / TS).round() as usize + 1;
            let (mut counts, mut target) = (0i64, 0i64);
            let mut prev: Option<(i64, i64)> = None;
            for k in 0..n {
                let t = k as f64 * TS;
                if k == 50 {
                    target = 10_000;
                }
                let r = next();
                // mostly still; sometimes a move toward the target, sometimes a count back
                if r % 23 == 0 && counts < target - 3 {
                    counts += ((target - counts) / 3).clamp(1, 4000);
                } else if r % 61 == 0 && k > 300 {
                    // hunting about the target: out of the band at times, then (in most
                    // cases) inside
                    let late = if case % 2 == 0 { 0.8 } else { 2.0 };
                    let spread = if t < late { 9 } else { 3 };
                    counts = target + ((r >> 8) % spread) as i64 - spread as i64 / 2;
                }
                let s = Sample {
                    k,
                    t_s: t,
                    x_ref_m: target as f64 * RES,
                    x_m: counts as f64 * RES,
                    x_meas_m: counts as f64 * RES,
                    error_m: (target - counts) as f64 * RES,
                    error_counts: target - counts,
                    u_v: (r % 1000) as f64 * 1e-3,
                    dp_pa: (r % 777) as f64,
                    ..Default::default()
                };
                plain.sample(&s);
                if prev == Some((counts, target)) {
                    lean.sample_same_reading(&s);
                    checked += 1;
                } else {
                    lean.sample(&s);
                }
                prev = Some((counts, target));
            }
            let (a, b) = (plain.finish(false), lean.finish(false));
            settled += usize::from(a.settling_time_s.is_some());
            cycles += usize::from(a.limit_cycle);
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "case {case}");
        }
        assert!(checked > 200 * 1500, "{checked}");
        // the cases settle and cycle both ways
        assert!((20..180).contains(&settled), "{settled}");
        assert!((20..180).contains(&cycles), "{cycles}");
    }

    const TS: f64 = 1e-3;
    const RES: f64 = 1e-6;

    /// Feeds a synthetic measured position x(t) (quantised to 1 µm) with target `target`.
    fn feed(
        duration: f64,
        target: impl Fn(f64) -> f64,
        x: impl Fn(f64) -> f64,
        events: &[f64],
    ) -> EpisodeMetrics {
        let cfg = MetricsConfig::default();
        let mut acc = MetricsAccumulator::new(&cfg, TS, duration, 0.0, events, RES);
        let n = (duration / TS).round() as usize + 1;
        for k in 0..n {
            let t = k as f64 * TS;
            let c = (x(t) / RES).round();
            let tc = (target(t) / RES).round();
            acc.sample(&Sample {
                k,
                t_s: t,
                x_ref_m: target(t),
                x_m: x(t),
                x_meas_m: c * RES,
                error_m: (tc - c) * RES,
                error_counts: (tc - c) as i64,
                u_v: 1.0,
                ..Sample::default()
            });
        }
        acc.finish(false)
    }

    #[test]
    fn sine_is_a_limit_cycle_with_its_amplitude_and_period() {
        let m = feed(
            10.0,
            |_| 0.0,
            |t| 3e-6 * (std::f64::consts::TAU * t / 0.8).sin(),
            &[],
        );
        assert!(m.limit_cycle);
        assert!((m.limit_cycle_amplitude_m - 6e-6).abs() < 1e-9, "{m:?}");
        assert!(
            (m.limit_cycle_period_s.unwrap() - 0.8).abs() < 0.01,
            "{m:?}"
        );
        assert_eq!(
            m.settling_time_s, None,
            "inside the band at the very end is not settled"
        );
    }

    #[test]
    fn decaying_sine_settles_and_is_no_limit_cycle() {
        let m = feed(
            10.0,
            |_| 0.0,
            |t| 50e-6 * (-t / 0.3).exp() * (std::f64::consts::TAU * t / 0.5).cos(),
            &[],
        );
        assert!(!m.limit_cycle, "{m:?}");
        let s = m.settling_time_s.unwrap();
        assert!(s > 0.5 && s < 2.0, "{s}");
    }

    /// A hammer blow's rebound in the cycle window: 20 µm ringing at 50 Hz that decays in
    /// ≈ 30 ms after an event at 7 s. It reverses many times, but it is the recovery
    /// transient, not a cycle; without the event the same trace counts as one.
    #[test]
    fn rebound_after_a_disturbance_event_is_no_limit_cycle() {
        let ring = |t: f64| {
            if t < 7.0 {
                0.0
            } else {
                let tau = t - 7.0;
                20e-6 * (-tau / 0.01).exp() * (std::f64::consts::TAU * 50.0 * tau).sin()
            }
        };
        let m = feed(10.0, |_| 0.0, ring, &[7.0]);
        assert!(!m.limit_cycle, "{m:?}");
        assert_eq!(m.limit_cycle_amplitude_m, 0.0, "{m:?}");
        let r = m.recovery_times_s[0].unwrap();
        assert!(r > 0.01 && r < 0.1, "{m:?}");
        let without_event = feed(10.0, |_| 0.0, ring, &[]);
        assert!(without_event.limit_cycle, "{without_event:?}");
    }

    /// A cycle that starts after a disturbance and keeps passing through the band is found.
    #[test]
    fn cycle_after_a_disturbance_event_is_still_found() {
        let x = |t: f64| {
            if t < 3.0 {
                0.0
            } else {
                3e-6 * (std::f64::consts::TAU * (t - 3.0) / 0.8).sin()
            }
        };
        let m = feed(10.0, |_| 0.0, x, &[3.0]);
        assert!(m.limit_cycle, "{m:?}");
        assert!(
            (m.limit_cycle_period_s.unwrap() - 0.8).abs() < 0.01,
            "{m:?}"
        );
    }

    #[test]
    fn stick_slip_sawtooth_is_a_limit_cycle() {
        // stuck at −1 µm, slips to +1 µm, stuck, slips back: period 4 s, ±1 µm
        let saw = |t: f64| {
            if (t / 2.0).floor() as i64 % 2 == 0 {
                -1e-6
            } else {
                1e-6
            }
        };
        let m = feed(20.0, |_| 0.0, saw, &[]);
        assert!(m.limit_cycle, "{m:?}");
        assert!((m.limit_cycle_amplitude_m - 2e-6).abs() < 1e-9);
        assert!(
            (m.limit_cycle_period_s.unwrap() - 4.0).abs() < 0.01,
            "{m:?}"
        );
        assert_eq!(m.max_abs_error_tail_m, 1e-6);
    }

    /// Gaussian noise of `std` m from a SplitMix64 stream (Box-Muller).
    fn gaussian(seed: u64, std: f64) -> impl FnMut() -> f64 {
        let mut st = seed;
        let mut next = move || {
            st = st.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = st;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        move || {
            let (u, v) = (next().max(1e-300), next());
            std * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    /// As `feed`, with target 0 and a reading of x(t) plus Gaussian noise, quantised.
    fn feed_noisy(duration: f64, x: impl Fn(f64) -> f64, std: f64, seed: u64) -> EpisodeMetrics {
        let cfg = MetricsConfig::default();
        let mut acc =
            MetricsAccumulator::new(&cfg, TS, duration, 0.0, &[], RES).with_encoder_noise(std, RES);
        let mut noise = gaussian(seed, std);
        let n = (duration / TS).round() as usize + 1;
        for k in 0..n {
            let t = k as f64 * TS;
            let c = ((x(t) + noise()) / RES).round();
            acc.sample(&Sample {
                k,
                t_s: t,
                x_m: x(t),
                x_meas_m: c * RES,
                error_m: -c * RES,
                error_counts: -c as i64,
                u_v: 1.0,
                ..Sample::default()
            });
        }
        acc.finish(false)
    }

    #[test]
    fn a_motionless_load_behind_a_noisy_encoder_is_no_cycle_and_settles() {
        for std in [1e-7, 3e-7, 5e-7] {
            for (seed, x0) in [(1, 0.0), (2, 0.3e-6), (3, -0.4e-6), (4, 0.5e-6)] {
                let m = feed_noisy(10.0, |_| x0, std, seed);
                assert!(!m.limit_cycle, "σ {std}, x {x0}: {m:?}");
                assert!(
                    m.reversals < 3,
                    "σ {std}, x {x0}: {} reversals",
                    m.reversals
                );
                assert_eq!(m.settling_time_s, Some(0.0), "σ {std}, x {x0}: {m:?}");
            }
        }
        // the same reading without the noise model flickers into a cycle (the old behaviour)
        let cfg = MetricsConfig::default();
        let mut acc = MetricsAccumulator::new(&cfg, TS, 10.0, 0.0, &[], RES);
        let mut noise = gaussian(9, 5e-7);
        for k in 0..10_001 {
            let c = (noise() / RES).round();
            acc.sample(&Sample {
                k,
                t_s: k as f64 * TS,
                x_meas_m: c * RES,
                error_m: -c * RES,
                ..Sample::default()
            });
        }
        assert!(
            acc.finish(false).limit_cycle,
            "2-count hysteresis alone is fooled"
        );
    }

    /// Stick-slip hunting as the nonlinear-integral controllers show it: the load sticks for
    /// half a period, then slips by about a micrometre to the other side.
    fn hunting(t: f64, period: f64, pp: f64) -> f64 {
        let ph = (t / period).fract();
        let slip = 0.05;
        let s = |p: f64| (p / slip).clamp(0.0, 1.0);
        0.5 * pp * (1.0 - 2.0 * s(ph) + 2.0 * s(ph - 0.5))
    }

    #[test]
    fn stick_slip_hunting_behind_a_noisy_encoder_is_a_cycle_with_its_period() {
        for (period, pp) in [(6.95, 1.08e-6), (5.7, 1.4e-6), (0.8, 3e-6)] {
            for std in [0.0, 3e-7, 5e-7] {
                let m = feed_noisy(4.0 * period, |t| hunting(t, period, pp), std, 7);
                assert!(m.limit_cycle, "period {period}, σ {std}: {m:?}");
                let p = m.limit_cycle_period_s.expect("a period");
                assert!(
                    (p / period - 1.0).abs() < 0.1,
                    "period {period}, σ {std}: {p}"
                );
            }
        }
    }

    #[test]
    fn constant_offset_is_steady_error_not_a_cycle() {
        let m = feed(3.0, |_| 0.0, |_| 2e-6, &[]);
        assert!(!m.limit_cycle);
        assert_eq!(m.reversals, 0);
        assert!((m.mean_abs_error_tail_m - 2e-6).abs() < 1e-15);
        assert!((m.final_error_m + 2e-6).abs() < 1e-15);
        assert_eq!(m.settling_time_s, None);
    }

    #[test]
    fn one_count_flicker_is_not_a_limit_cycle() {
        let m = feed(
            10.0,
            |_| 0.0,
            |t| {
                if (t / 0.01).floor() as i64 % 2 == 0 {
                    0.0
                } else {
                    1e-6
                }
            },
            &[],
        );
        assert!(!m.limit_cycle);
        assert_eq!(m.reversals, 0);
        assert_eq!(m.settling_time_s, Some(0.0), "inside ±1 µm throughout");
    }

    #[test]
    fn step_response_rise_overshoot_and_settling() {
        // first-order approach to 10 mm with τ = 0.1 s, plus a 2 % bump at 0.5 s
        let x = |t: f64| {
            0.01 * (1.0 - (-t / 0.1).exp()) + if (0.5..0.6).contains(&t) { 2e-4 } else { 0.0 }
        };
        let m = feed(3.0, |_| 0.01, x, &[]);
        let rise = m.rise_time_s.unwrap();
        assert!((rise - 0.1 * (0.9f64 / 0.1).ln()).abs() < 2e-3, "{rise}");
        assert!(m.overshoot_pct > 1.0 && m.overshoot_pct < 3.0, "{m:?}");
        // within one count needs x ≥ 9998.5 µm: t ≥ τ·ln(10 mm / 1.5 µm) ≈ 0.881 s
        assert!((m.settling_time_s.unwrap() - 0.881).abs() < 2e-3, "{m:?}");
    }

    #[test]
    fn recovery_time_per_event() {
        // knocked 20 µm off at 1 s and 3 s, decaying with τ = 0.1 s
        let x = |t: f64| {
            let bump = |t0: f64| {
                if t >= t0 {
                    20e-6 * (-(t - t0) / 0.1).exp()
                } else {
                    0.0
                }
            };
            bump(1.0) + bump(3.0)
        };
        let m = feed(5.0, |_| 0.0, x, &[1.0, 3.0]);
        assert_eq!(m.recovery_times_s.len(), 2);
        for r in &m.recovery_times_s {
            // 20 µm·e^{−t/τ} rounds to ≤ 1 count once it is below 1.5 µm: τ·ln(20/1.5) ≈ 0.259 s
            assert!((r.unwrap() - 0.259).abs() < 3e-3, "{m:?}");
        }
        assert_eq!(
            m.recovery_time_s,
            Some(
                m.recovery_times_s[0]
                    .unwrap()
                    .max(m.recovery_times_s[1].unwrap())
            )
        );
    }
}
