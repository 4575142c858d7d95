//! The discrete outer-loop position controllers and the encoder they read.
//!
//! The controller runs at `controller.sample_time` (1 ms) and sees only the encoder: with a
//! quantising encoder the error is a whole number of counts and every threshold compares counts,
//! as firmware does (`|e| < 5 µm` with a 1 µm encoder means `|e| ≤ 4` counts), so no float
//! rounding can flip a comparison at a boundary.
//!
//! The paper's four controllers have dedicated implementations ([`Controller::P`],
//! [`Controller::Pi`], [`Controller::NlIntegral`], [`Controller::NlProportional`]); the tuner's
//! general family is [`Controller::Scheduled`], which contains each as a special case.
//! The integrator is backward Euler, `I_k = I_{k−1} + T_s·e_k`, used in the same sample.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, SimError};

/// The optical linear encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderParams {
    /// Resolution, m (one count). 0 = ideal (unquantised). Default 1e-6.
    pub resolution: f64,
    /// Standard deviation of Gaussian noise added to the position before quantisation, m.
    /// Default 0.
    pub noise: f64,
}

impl Default for EncoderParams {
    fn default() -> Self {
        Self {
            resolution: 1e-6,
            noise: 0.0,
        }
    }
}

impl EncoderParams {
    /// Checks the values; errors name `encoder.<field>`.
    pub fn validate(&self) -> Result<(), SimError> {
        non_negative("encoder.resolution", self.resolution)?;
        non_negative("encoder.noise", self.noise)
    }

    /// Counts of a position (round to nearest, halves away from zero). With an ideal
    /// encoder, 0.
    #[inline]
    pub fn counts(&self, x_m: f64) -> i64 {
        if self.resolution > 0.0 {
            round_to_i64(x_m / self.resolution)
        } else {
            0
        }
    }

    /// The error as the controller sees it, from the target and the true (noisy) position.
    #[inline]
    pub fn error(&self, target_m: f64, x_m: f64) -> ErrorSample {
        if self.resolution > 0.0 {
            let c = self.counts(target_m) - self.counts(x_m);
            ErrorSample {
                counts: c,
                m: c as f64 * self.resolution,
            }
        } else {
            ErrorSample {
                counts: 0,
                m: target_m - x_m,
            }
        }
    }

    /// [`EncoderParams::error`] for a target already in counts (`counts(target_m)`, which
    /// stays the same while the target does), or in metres for an ideal encoder.
    #[inline]
    pub fn error_to(&self, target_counts: i64, target_m: f64, x_m: f64) -> ErrorSample {
        if self.resolution > 0.0 {
            let c = target_counts - self.counts(x_m);
            ErrorSample {
                counts: c,
                m: c as f64 * self.resolution,
            }
        } else {
            self.error(target_m, x_m)
        }
    }

    /// The measured position, m (quantised when the encoder quantises).
    #[inline]
    pub fn measure(&self, x_m: f64) -> f64 {
        if self.resolution > 0.0 {
            self.counts(x_m) as f64 * self.resolution
        } else {
            x_m
        }
    }
}

/// `y.round() as i64` without a libm call (baseline x86-64 has no rounding instruction):
/// truncate, then adjust by the exact fractional part. Identical to `f64::round` for
/// |y| < 2⁵², which positions in counts always are.
#[inline(always)]
pub fn round_to_i64(y: f64) -> i64 {
    let t = y as i64;
    let frac = y - t as f64;
    if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    }
}

/// One controller input: the error in counts and in metres (`counts × resolution`, or the
/// unquantised error for an ideal encoder).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSample {
    /// Error in encoder counts (0 with an ideal encoder).
    pub counts: i64,
    /// Error in metres.
    pub m: f64,
}

/// "|e| < threshold", decided in counts when the encoder quantises.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Threshold {
    /// The threshold, m (may be infinite: always inside).
    pub m: f64,
    /// Largest |error| in counts that is inside; `None` for an ideal encoder.
    pub max_counts: Option<i64>,
}

impl Threshold {
    /// A threshold of `m` metres for an encoder of resolution `resolution` (0 = ideal).
    pub fn new(m: f64, resolution: f64) -> Self {
        let max_counts = if resolution > 0.0 && m.is_finite() {
            let n = m / resolution;
            // |e| < m  ⇔  |counts| ≤ ceil(n) − 1, computed with a guard so 5e-6/1e-6 is 5
            Some((n - 1e-9).ceil() as i64 - 1)
        } else {
            None
        };
        Self { m, max_counts }
    }

    /// Whether `|e| < threshold`.
    #[inline]
    pub fn inside(&self, e: &ErrorSample) -> bool {
        match self.max_counts {
            Some(n) => e.counts.abs() <= n,
            None => e.m.abs() < self.m,
        }
    }
}

/// Which controller law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Proportional, gain `kp`.
    P,
    /// Proportional-integral, `kp + ki/s`.
    Pi,
    /// Nonlinear integral (Fig. 10): `kp`, integrator input zero unless `|e| < integral_threshold`.
    NlI,
    /// Nonlinear proportional (Fig. 13): `kp`, plus `switched_gain` when `|e| < switch_threshold`.
    NlP,
    /// The general gain-scheduled family: all of the above plus hysteresis, blend, anti-windup.
    Scheduled,
}

/// The longest computation/transport delay an episode models, samples (its outputs wait in a
/// fixed ring on the stack, so the episode still allocates nothing).
pub const MAX_DELAY_SAMPLES: u32 = 32;

/// Controller parameters. Fields a kind does not use are ignored by it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// The law. Default `p`.
    pub kind: ControllerKind,
    /// Coarse (always-on) proportional gain, V/m. Default 585.
    pub kp: f64,
    /// Integral gain, V/(m·s). Default 0.
    pub ki: f64,
    /// Gain added inside `switch_threshold`, V/m (`nl-p`, `scheduled`). Default 3000.
    pub switched_gain: f64,
    /// |error| below which the switched gain acts, m. Default 5e-6.
    pub switch_threshold: f64,
    /// |error| below which the integrator integrates, m (`nl-i`, `scheduled`; `pi` integrates
    /// always). Default 5e-6.
    pub integral_threshold: f64,
    /// Hysteresis on leaving the switched region, m (`scheduled`): the switched gain stays on
    /// until |e| ≥ switch_threshold + hysteresis. Default 0.
    pub hysteresis: f64,
    /// Width of a linear blend of the switched gain from full (below the threshold) to none
    /// (at threshold + blend), m (`scheduled`). Default 0 (hard switch).
    pub blend: f64,
    /// Limit on the integral term |ki·I|, V (`scheduled`). Absent = no limit.
    pub anti_windup: Option<f64>,
    /// Sample time T_s, s. Default 1e-3.
    pub sample_time: f64,
    /// Computation/transport delay in samples: 0 applies the output of sample k over
    /// [t_k, t_k+1), n over [t_k+n, t_k+n+1). At most [`MAX_DELAY_SAMPLES`]. Default 0.
    pub delay_samples: u32,
    /// Quantisation of the command by the DAC, V: the applied voltage is rounded to a multiple
    /// of this (one DAC count, e.g. 10/32767). Absent = a continuous command.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dac_resolution_v: Option<f64>,
    /// The drive's pump-speed limit, rad/s: the command is clamped to ±max_pump_speed_rad_s/κ_v
    /// (κ_v = G_V(0), the motor gain), as a speed-limited servo drive does. Absent = none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_pump_speed_rad_s: Option<f64>,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            kind: ControllerKind::P,
            kp: 585.0,
            ki: 0.0,
            switched_gain: 3000.0,
            switch_threshold: 5e-6,
            integral_threshold: 5e-6,
            hysteresis: 0.0,
            blend: 0.0,
            anti_windup: None,
            sample_time: 1e-3,
            delay_samples: 0,
            dac_resolution_v: None,
            max_pump_speed_rad_s: None,
        }
    }
}

impl ControllerConfig {
    /// Checks every value; errors name `controller.<field>`.
    pub fn validate(&self) -> Result<(), SimError> {
        non_negative("controller.kp", self.kp)?;
        non_negative("controller.ki", self.ki)?;
        non_negative("controller.switched_gain", self.switched_gain)?;
        non_negative("controller.switch_threshold", self.switch_threshold)?;
        non_negative("controller.integral_threshold", self.integral_threshold)?;
        non_negative("controller.hysteresis", self.hysteresis)?;
        non_negative("controller.blend", self.blend)?;
        if self.hysteresis > 0.0 && self.blend > 0.0 {
            return Err(SimError::invalid(
                "controller.blend",
                self.blend,
                "hysteresis and blend cannot both be set; set one to 0",
            ));
        }
        if let Some(a) = self.anti_windup {
            positive("controller.anti_windup", a)?;
        }
        positive("controller.sample_time", self.sample_time)?;
        if let Some(q) = self.dac_resolution_v {
            positive("controller.dac_resolution_v", q)?;
        }
        if let Some(w) = self.max_pump_speed_rad_s {
            positive("controller.max_pump_speed_rad_s", w)?;
        }
        if self.delay_samples > MAX_DELAY_SAMPLES {
            return Err(SimError::invalid(
                "controller.delay_samples",
                self.delay_samples,
                format!("must be 0 to {MAX_DELAY_SAMPLES} samples"),
            ));
        }
        Ok(())
    }

    /// The (proportional gain, integral gain) pairs the law can apply, from large |error| to
    /// small, without repeats. These are the linear loops whose margins must hold.
    pub fn regions(&self) -> Vec<(f64, f64)> {
        let (kp, ks, ki) = (self.kp, self.switched_gain, self.ki);
        let mut r: Vec<(f64, f64)> = match self.kind {
            ControllerKind::P => vec![(kp, 0.0)],
            ControllerKind::Pi => vec![(kp, ki)],
            ControllerKind::NlI => vec![(kp, 0.0), (kp, ki)],
            ControllerKind::NlP => vec![(kp, 0.0), (kp + ks, 0.0)],
            ControllerKind::Scheduled => {
                // evaluate at |e| just above, between and below the thresholds
                let mut edges = [self.switch_threshold, self.integral_threshold];
                edges.sort_by(f64::total_cmp);
                let probes = [f64::INFINITY, edges[1] * 0.999_999, edges[0] * 0.999_999];
                probes
                    .iter()
                    .map(|&e| {
                        let g = if e < self.switch_threshold {
                            kp + ks
                        } else {
                            kp
                        };
                        let i = if e < self.integral_threshold { ki } else { 0.0 };
                        (g, i)
                    })
                    .collect()
            }
        };
        r.dedup();
        r
    }

    /// The command limit, V: ±u_max, or less when the drive's speed limit reaches first
    /// (`max_pump_speed_rad_s / motor_gain`).
    pub fn command_limit_v(&self, u_max: f64, motor_gain_rad_s_per_v: f64) -> f64 {
        match self.max_pump_speed_rad_s {
            Some(w) if motor_gain_rad_s_per_v > 0.0 => u_max.min(w / motor_gain_rad_s_per_v),
            _ => u_max,
        }
    }

    /// The same law written as the general [`ControllerKind::Scheduled`] family (the paper's
    /// four controllers are special cases of it; episodes are identical).
    pub fn as_scheduled(&self) -> ControllerConfig {
        let mut c = self.clone();
        c.kind = ControllerKind::Scheduled;
        match self.kind {
            ControllerKind::P => {
                c.switched_gain = 0.0;
                c.ki = 0.0;
            }
            ControllerKind::Pi => {
                c.switched_gain = 0.0;
                c.integral_threshold = f64::INFINITY;
            }
            ControllerKind::NlI => c.switched_gain = 0.0,
            ControllerKind::NlP => c.ki = 0.0,
            ControllerKind::Scheduled => {}
        }
        if self.kind != ControllerKind::Scheduled {
            c.hysteresis = 0.0;
            c.blend = 0.0;
            c.anti_windup = None;
        }
        c
    }

    /// Builds the runnable controller for an encoder of `resolution` m.
    pub fn build(&self, resolution: f64) -> Controller {
        let ts = self.sample_time;
        let sw = Threshold::new(self.switch_threshold, resolution);
        let it = Threshold::new(self.integral_threshold, resolution);
        match self.kind {
            ControllerKind::P => Controller::P { kp: self.kp },
            ControllerKind::Pi => Controller::Pi {
                kp: self.kp,
                ki: self.ki,
                ts,
                integral: 0.0,
            },
            ControllerKind::NlI => Controller::NlIntegral {
                kp: self.kp,
                ki: self.ki,
                ts,
                gate: it,
                integral: 0.0,
            },
            ControllerKind::NlP => Controller::NlProportional {
                kp: self.kp,
                ks: self.switched_gain,
                gate: sw,
            },
            ControllerKind::Scheduled => Controller::Scheduled(Scheduled {
                kp: self.kp,
                ks: self.switched_gain,
                ki: self.ki,
                ts,
                switch: sw,
                leave: Threshold::new(self.switch_threshold + self.hysteresis, resolution),
                blend_m: self.blend,
                gate: it,
                integral_limit: match self.anti_windup {
                    Some(a) if self.ki > 0.0 => a / self.ki,
                    _ => f64::INFINITY,
                },
                fine: false,
                integral: 0.0,
            }),
        }
    }
}

/// The general gain-scheduled controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Scheduled {
    kp: f64,
    ks: f64,
    ki: f64,
    ts: f64,
    switch: Threshold,
    leave: Threshold,
    blend_m: f64,
    gate: Threshold,
    integral_limit: f64,
    fine: bool,
    integral: f64,
}

/// A runnable controller with its state.
#[derive(Debug, Clone, PartialEq)]
pub enum Controller {
    /// `u = kp·e`.
    P {
        /// V/m.
        kp: f64,
    },
    /// `u = kp·e + ki·I`, `I += T_s·e`.
    Pi {
        /// V/m.
        kp: f64,
        /// V/(m·s).
        ki: f64,
        /// s.
        ts: f64,
        /// ∫e dt, m·s.
        integral: f64,
    },
    /// `u = kp·e + ki·I`, `I += T_s·e` only while `|e| <` gate.
    NlIntegral {
        /// V/m.
        kp: f64,
        /// V/(m·s).
        ki: f64,
        /// s.
        ts: f64,
        /// Integrator gate.
        gate: Threshold,
        /// ∫e dt, m·s.
        integral: f64,
    },
    /// `u = (kp + ks·[|e| < gate])·e`.
    NlProportional {
        /// V/m.
        kp: f64,
        /// V/m.
        ks: f64,
        /// Switch threshold.
        gate: Threshold,
    },
    /// The general family.
    Scheduled(Scheduled),
}

impl Controller {
    /// One controller sample: the command voltage for this error (before saturation).
    #[inline(always)]
    pub fn step(&mut self, e: ErrorSample) -> f64 {
        match self {
            Controller::P { kp } => *kp * e.m,
            Controller::Pi {
                kp,
                ki,
                ts,
                integral,
            } => {
                *integral += *ts * e.m;
                *kp * e.m + *ki * *integral
            }
            Controller::NlIntegral {
                kp,
                ki,
                ts,
                gate,
                integral,
            } => {
                if gate.inside(&e) {
                    *integral += *ts * e.m;
                }
                *kp * e.m + *ki * *integral
            }
            Controller::NlProportional { kp, ks, gate } => {
                let g = if gate.inside(&e) { *kp + *ks } else { *kp };
                g * e.m
            }
            Controller::Scheduled(s) => s.step(e),
        }
    }
}

/// [`Controller::step`] for a run of samples that all see the same error (a stuck load read
/// by a noiseless encoder): what depends on the error alone is worked out once, the rest is
/// the same arithmetic, so every output is bit for bit what `step` gives. From
/// [`Controller::same_error`]; [`Controller::resume`] hands the state back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SameError {
    /// The proportional part, V.
    p: f64,
    /// Integral gain, V/(m·s); `None`: the law has no integral term.
    ki: Option<f64>,
    /// T_s·e, m·s, added to the integral each sample while `integrates`.
    dt_e: f64,
    integrates: bool,
    /// Anti-windup clamp of the integral, m·s (`None`: unclamped).
    limit: Option<f64>,
    integral: f64,
    /// The scheduled law's switching state after a sample with this error.
    fine: bool,
    /// Samples taken.
    taken: bool,
}

impl SameError {
    /// The bits of the integral (what a step may change).
    #[inline(always)]
    pub fn integral_bits(&self) -> u64 {
        self.integral.to_bits()
    }

    /// The next sample's command, V (before saturation).
    #[inline(always)]
    pub fn step(&mut self) -> f64 {
        self.taken = true;
        let Some(ki) = self.ki else {
            return self.p;
        };
        if self.integrates {
            let i = self.integral + self.dt_e;
            self.integral = match self.limit {
                Some(l) => i.clamp(-l, l),
                None => i,
            };
        }
        self.p + ki * self.integral
    }
}

impl Controller {
    /// The law for a run of samples with error `e` (see [`SameError`]).
    pub fn same_error(&self, e: ErrorSample) -> SameError {
        let plain = |p: f64| SameError {
            p,
            ki: None,
            dt_e: 0.0,
            integrates: false,
            limit: None,
            integral: 0.0,
            fine: false,
            taken: false,
        };
        match self {
            Controller::P { kp } => plain(*kp * e.m),
            Controller::NlProportional { kp, ks, gate } => {
                let g = if gate.inside(&e) { *kp + *ks } else { *kp };
                plain(g * e.m)
            }
            Controller::Pi {
                kp,
                ki,
                ts,
                integral,
            } => SameError {
                ki: Some(*ki),
                dt_e: *ts * e.m,
                integrates: true,
                integral: *integral,
                ..plain(*kp * e.m)
            },
            Controller::NlIntegral {
                kp,
                ki,
                ts,
                gate,
                integral,
            } => SameError {
                ki: Some(*ki),
                dt_e: *ts * e.m,
                integrates: gate.inside(&e),
                integral: *integral,
                ..plain(*kp * e.m)
            },
            Controller::Scheduled(s) => {
                // the same update as `step`'s; a second one with the same error changes nothing
                let mut fine = s.fine;
                let w = s.weight(&e, &mut fine);
                SameError {
                    ki: Some(s.ki),
                    dt_e: s.ts * e.m,
                    integrates: s.gate.inside(&e),
                    limit: Some(s.integral_limit),
                    integral: s.integral,
                    fine,
                    ..plain((s.kp + s.ks * w) * e.m)
                }
            }
        }
    }

    /// Takes back the state a [`SameError`] run left (nothing if it took no sample).
    pub fn resume(&mut self, law: &SameError) {
        if !law.taken {
            return;
        }
        match self {
            Controller::P { .. } | Controller::NlProportional { .. } => {}
            Controller::Pi { integral, .. } | Controller::NlIntegral { integral, .. } => {
                *integral = law.integral
            }
            Controller::Scheduled(s) => {
                s.integral = law.integral;
                s.fine = law.fine;
            }
        }
    }
}

impl Scheduled {
    /// The weight of the switched gain for error `e` (1 inside the switch, a blend ramp or
    /// the hysteresis flag `fine` outside), updating `fine`.
    #[inline(always)]
    fn weight(&self, e: &ErrorSample, fine: &mut bool) -> f64 {
        if self.blend_m > 0.0 {
            let a = e.m.abs();
            if self.switch.inside(e) {
                1.0
            } else {
                ((self.switch.m + self.blend_m - a) / self.blend_m).clamp(0.0, 1.0)
            }
        } else {
            if self.switch.inside(e) {
                *fine = true;
            } else if !self.leave.inside(e) {
                *fine = false;
            }
            if *fine {
                1.0
            } else {
                0.0
            }
        }
    }

    #[inline(always)]
    fn step(&mut self, e: ErrorSample) -> f64 {
        let mut fine = self.fine;
        let w = self.weight(&e, &mut fine);
        self.fine = fine;
        if self.gate.inside(&e) {
            self.integral =
                (self.integral + self.ts * e.m).clamp(-self.integral_limit, self.integral_limit);
        }
        (self.kp + self.ks * w) * e.m + self.ki * self.integral
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(c: i64) -> ErrorSample {
        ErrorSample {
            counts: c,
            m: c as f64 * 1e-6,
        }
    }

    #[test]
    fn fast_rounding_matches_f64_round() {
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        for i in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let y = match i % 3 {
                0 => (x >> 11) as f64 / (1u64 << 53) as f64 * 4e5 - 2e5,
                1 => (x % 20_001) as f64 / 2.0 - 5000.0, // exact halves
                _ => f64::from_bits(0.5f64.to_bits() + (x % 5)) - (x % 7) as f64,
            };
            assert_eq!(round_to_i64(y), y.round() as i64, "{y}");
        }
    }

    #[test]
    fn five_micrometre_threshold_is_four_counts() {
        let t = Threshold::new(5e-6, 1e-6);
        assert_eq!(t.max_counts, Some(4));
        assert!(t.inside(&err(4)) && t.inside(&err(-4)));
        assert!(!t.inside(&err(5)) && !t.inside(&err(-5)));
        assert_eq!(Threshold::new(4.5e-6, 1e-6).max_counts, Some(4));
        assert_eq!(Threshold::new(0.0, 1e-6).max_counts, Some(-1));
    }

    #[test]
    fn nl_p_switches_gain_inside_threshold() {
        let mut c = ControllerConfig {
            kind: ControllerKind::NlP,
            ..Default::default()
        }
        .build(1e-6);
        assert!((c.step(err(4)) - 3585.0 * 4e-6).abs() < 1e-12);
        assert!((c.step(err(5)) - 585.0 * 5e-6).abs() < 1e-12);
    }

    #[test]
    fn hysteresis_holds_fine_gain_until_leave_threshold() {
        let cfg = ControllerConfig {
            kind: ControllerKind::Scheduled,
            hysteresis: 3e-6,
            ..Default::default()
        };
        let mut c = cfg.build(1e-6);
        assert!((c.step(err(6)) - 585.0 * 6e-6).abs() < 1e-12); // not yet entered
        c.step(err(2)); // enter
        assert!((c.step(err(6)) - 3585.0 * 6e-6).abs() < 1e-12); // still fine: 6 < 8
        assert!((c.step(err(8)) - 585.0 * 8e-6).abs() < 1e-12); // left
    }

    #[test]
    fn anti_windup_limits_integral_term() {
        let cfg = ControllerConfig {
            kind: ControllerKind::Scheduled,
            kp: 0.0,
            switched_gain: 0.0,
            ki: 1000.0,
            integral_threshold: 1.0,
            anti_windup: Some(0.5),
            ..Default::default()
        };
        let mut c = cfg.build(1e-6);
        let mut u = 0.0;
        for _ in 0..100_000 {
            u = c.step(err(100));
        }
        assert!((u - 0.5).abs() < 1e-9, "{u}");
    }

    #[test]
    fn regions_of_the_paper_controllers() {
        let nlp = ControllerConfig {
            kind: ControllerKind::NlP,
            ..Default::default()
        };
        assert_eq!(nlp.regions(), vec![(585.0, 0.0), (3585.0, 0.0)]);
        let nli = ControllerConfig {
            kind: ControllerKind::NlI,
            ki: 500.0,
            ..Default::default()
        };
        assert_eq!(nli.regions(), vec![(585.0, 0.0), (585.0, 500.0)]);
        let sch = ControllerConfig {
            kind: ControllerKind::Scheduled,
            ki: 100.0,
            integral_threshold: 2e-6,
            ..Default::default()
        };
        assert_eq!(
            sch.regions(),
            vec![(585.0, 0.0), (3585.0, 0.0), (3585.0, 100.0)]
        );
    }
}
