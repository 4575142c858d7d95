//! The paper's linear model: transfer functions, frequency response, margins, static errors.
//!
//! With friction `none` the plant is linear. The loop is `L(s) = C(s)·D_p·G_V(s)·G_H(s)`
//! (Fig. 4), with `C(s) = K_p + K_i/s`. The sampled-data loop is the exact ZOH discretisation
//! of the plant from motor voltage to position at T_s, with the backward-Euler controller
//! `C(z) = K_p + K_i·T_s·z/(z − 1)` (and `z⁻ⁿ` for a computation delay of n samples; e^(−s·n·T_s) in
//! the continuous loop).
//!
//! References: the paper's Eqs. 2-17; Franklin, Powell & Workman, *Digital Control of Dynamic
//! Systems*, for the ZOH equivalent.

use std::sync::{Arc, OnceLock};

use nalgebra::{Complex, DMatrix};
use serde::Serialize;

use crate::discretize::Discrete;
use crate::params::PlantParams;
use crate::plant::continuous_matrices;

mod scan;

use scan::margins_on;

type C64 = Complex<f64>;

/// Hydraulic constants of Eq. 7.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hydraulics {
    /// Hydraulic gain κ_h, m/m³ (per unit volume).
    pub kappa_h: f64,
    /// Undamped natural frequency ω_nh, rad/s.
    pub omega_nh_rad_s: f64,
    /// Damping ratio ζ_h.
    pub zeta_h: f64,
}

/// Gain and phase margins of one loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    /// Gain margin, dB; `None` when the phase never reaches −180° (infinite margin).
    pub gain_margin_db: Option<f64>,
    /// Phase margin, degrees; `None` when |L| never crosses 1.
    pub phase_margin_deg: Option<f64>,
    /// Frequency where |L| = 1, rad/s.
    pub gain_crossover_rad_s: Option<f64>,
    /// Frequency where the phase is −180°, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// How many times |L| crosses 1 on the grid: more than one means a resonance lifts |L|
    /// through 1 again, and the phase margin is the smallest over those crossings (at
    /// `gain_crossover_rad_s`).
    pub gain_crossovers: usize,
    /// The symmetric (skew 0) disk margin α = 1/max_ω |(S − T)/2| = min_ω 2|1 + L|/|1 − L|:
    /// the loop tolerates every simultaneous gain and phase change f with |(f − 1)/(f + 1)| <
    /// α/2 (Seiler, Packard & Gahinet, "An introduction to disk margins", 2020).
    pub disk_margin: f64,
    /// The gain change that disk allows, 20·log10((2 + α)/(2 − α)) dB; `None`: α ≥ 2 (any
    /// gain increase).
    pub disk_gain_margin_db: Option<f64>,
    /// The phase change it allows at unchanged gain, 2·atan(α/2), degrees.
    pub disk_phase_margin_deg: f64,
    /// Where |(S − T)/2| peaks, rad/s.
    pub disk_frequency_rad_s: Option<f64>,
    /// Whether the closed loop is stable (its poles: [`LinearModel::stable_continuous`],
    /// [`LinearModel::stable_sampled`], set by [`Margins::judged`]); `None` where not judged
    /// (a loop known only by its frequency response, a probe of a margin search).
    pub stable: Option<bool>,
}

impl Margins {
    /// The margins of a disk margin α found at `w` (rad/s), the classical ones unset.
    fn with_disk(alpha: f64, w: Option<f64>) -> Self {
        Margins {
            gain_margin_db: None,
            phase_margin_deg: None,
            gain_crossover_rad_s: None,
            phase_crossover_rad_s: None,
            gain_crossovers: 0,
            disk_margin: alpha,
            disk_gain_margin_db: (alpha < 2.0)
                .then(|| 20.0 * ((2.0 + alpha) / (2.0 - alpha)).log10()),
            disk_phase_margin_deg: (2.0 * (alpha / 2.0).atan()).to_degrees(),
            disk_frequency_rad_s: w,
            stable: None,
        }
    }
}

impl Margins {
    /// These margins with the stability verdict of their loop. An unstable loop has no disk
    /// margin (the disk theorem presumes a stable loop): α, its gain and its phase margin are
    /// 0 (read at face value, |S − T| of an unstable loop can suggest a positive one).
    pub fn judged(self, stable: bool) -> Self {
        if stable {
            return Margins {
                stable: Some(true),
                ..self
            };
        }
        Margins {
            stable: Some(false),
            disk_margin: 0.0,
            disk_gain_margin_db: Some(0.0),
            disk_phase_margin_deg: 0.0,
            ..self
        }
    }
}

/// The square of the balanced disk margin at one frequency: 4|1 + L|²/|1 − L|² (+∞ where
/// L = 1; 4 where L is not finite: |L| → ∞, an integrator at ω → 0, gives (1 + L)/(1 − L) →
/// −1). Squares, so that the grid needs no square root.
fn disk_alpha_sq(l: C64) -> f64 {
    if !l.re.is_finite() || !l.im.is_finite() {
        return 4.0;
    }
    let d = (C64::from(1.0) - l).norm_sqr();
    if d == 0.0 {
        f64::INFINITY
    } else {
        4.0 * (C64::from(1.0) + l).norm_sqr() / d
    }
}

/// Metrics of a linear step response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepMetrics {
    /// 10-90 % rise time, s.
    pub rise_time_s: Option<f64>,
    /// Time after which the response stays within ±2 % of the final value, s.
    pub settling_time_s: Option<f64>,
    /// Peak beyond the target as % of the step.
    pub overshoot_pct: f64,
}

/// The linearised EHA (friction `none`, viscous B kept).
#[derive(Debug, Clone)]
pub struct LinearModel {
    p: PlantParams,
    viscous: f64,
    ts: f64,
    delay_samples: u32,
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    /// Φ, Γ_u of the plant from u to x at T_s.
    disc: Discrete<5, 3>,
    /// κ_h, ω_nh, ζ_h (what `g_h` needs at every frequency).
    hyd: Hydraulics,
    /// The plant's part of the continuous loop on the margin grid (computed once, for the
    /// margins of every gain).
    continuous: OnceLock<Arc<Response>>,
    /// The plant's part of the sampled-data loop on its margin grid.
    sampled: OnceLock<Arc<Response>>,
}

/// The grid `margins_*` search (1500 log-spaced frequencies) and the gain-independent factors
/// of the loop at each, in the order the loop multiplies them, so a loop built from them is
/// bit for bit the loop computed from scratch.
struct Response {
    /// Frequencies, rad/s.
    ws: Vec<f64>,
    /// Continuous: [G_V(jω), G_H(jω), e^(−jωnT_s)]; sampled: [z, P_zoh(z), z⁻ⁿ].
    at: Vec<[C64; 3]>,
}

impl std::fmt::Debug for Response {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Response({} frequencies)", self.ws.len())
    }
}

/// The margin search grid: `MARGIN_GRID` log-spaced frequencies from `w0` to `w1`.
fn log_grid(w0: f64, w1: f64) -> Vec<f64> {
    (0..MARGIN_GRID)
        .map(|i| w0 * (w1 / w0).powf(i as f64 / (MARGIN_GRID - 1) as f64))
        .collect()
}

/// How far inside the stability boundary a pole must lie to count as stable: relative to 1
/// for the sampled loop (|z| < 1 − 1e-9), to the largest pole for the continuous one. An
/// exact integrator left open (zero gain) computes as a pole within rounding of the boundary.
const MARGINAL: f64 = 1e-9;

/// Frequencies of the margin search grid.
const MARGIN_GRID: usize = 1500;
/// The continuous loop's margin grid, rad/s.
const CONTINUOUS_GRID: (f64, f64) = (1e-3, 1e5);

impl LinearModel {
    /// The linear model for plant `p`, viscous coefficient `viscous` (N·s/m), sample time `ts`,
    /// with the controller's `delay_samples` (the plant's `lag_samples` adds to it).
    pub fn new(p: &PlantParams, viscous: f64, ts: f64, delay_samples: u32) -> Self {
        let delay_samples = delay_samples + p.lag_samples;
        let (a, b, _) = continuous_matrices(p, viscous);
        let disc = Discrete::new(&a, &b, ts);
        Self {
            hyd: hydraulics(p, viscous),
            p: p.clone(),
            viscous,
            ts,
            delay_samples,
            a,
            b,
            disc,
            continuous: OnceLock::new(),
            sampled: OnceLock::new(),
        }
    }

    /// κ_h, ω_nh, ζ_h of Eq. 7.
    pub fn hydraulics(&self) -> Hydraulics {
        self.hyd
    }

    /// G_V(s), rad/s per V (Eq. 2).
    pub fn g_v(&self, s: C64) -> C64 {
        let [b1, b0] = self.p.motor_num;
        let [a2, a1, a0] = self.p.motor_den;
        (s * b1 + b0) / (s * s * a2 + s * a1 + a0)
    }

    /// G_H(s) = X/(D_p·ω_p + Q_dis), m per m³/s (Eq. 7).
    pub fn g_h(&self, s: C64) -> C64 {
        let h = self.hyd;
        let w2 = h.omega_nh_rad_s * h.omega_nh_rad_s;
        C64::from(h.kappa_h * w2) / (s * (s * s + s * (2.0 * h.zeta_h * h.omega_nh_rad_s) + w2))
    }

    /// Pressure per net flow, Pa per m³/s (Eq. 4).
    pub fn g_pressure(&self, s: C64) -> C64 {
        C64::from(1.0)
            / (s * (self.p.volume / (2.0 * self.p.bulk_modulus)) + self.p.leakage_total())
    }

    /// Load velocity per net force, m/s per N (Eq. 6).
    pub fn g_load(&self, s: C64) -> C64 {
        C64::from(1.0) / (s * self.p.mass + self.viscous)
    }

    /// The controller C(s) = kp + ki/s.
    fn c_s(s: C64, kp: f64, ki: f64) -> C64 {
        if ki > 0.0 {
            C64::from(kp) + C64::from(ki) / s
        } else {
            C64::from(kp)
        }
    }

    /// Open loop L(s) = C(s)·D_p·G_V(s)·G_H(s), times e^(−s·n·T_s) with a delay of n samples.
    pub fn loop_continuous(&self, s: C64, kp: f64, ki: f64) -> C64 {
        self.loop_continuous_of(s, kp, ki, self.continuous_factors(s))
    }

    /// The gain-independent factors of the continuous loop at `s`.
    fn continuous_factors(&self, s: C64) -> [C64; 3] {
        let delay = if self.delay_samples == 0 {
            C64::from(1.0)
        } else {
            (-s * (f64::from(self.delay_samples) * self.ts)).exp()
        };
        [self.g_v(s), self.g_h(s), delay]
    }

    /// The continuous loop at `s` from its factors there.
    #[inline]
    fn loop_continuous_of(&self, s: C64, kp: f64, ki: f64, [gv, gh, delay]: [C64; 3]) -> C64 {
        let l = Self::c_s(s, kp, ki) * self.p.displacement * gv * gh;
        if self.delay_samples == 0 {
            l
        } else {
            l * delay
        }
    }

    /// X/Q_dis (Eq. 9), m per m³/s.
    pub fn x_per_flow(&self, s: C64, kp: f64, ki: f64) -> C64 {
        self.g_h(s) / (C64::from(1.0) + self.loop_continuous(s, kp, ki))
    }

    /// X/F_dis (Eq. 13), m per N.
    pub fn x_per_force(&self, s: C64, kp: f64, ki: f64) -> C64 {
        let a = self.p.area;
        let dg = Self::c_s(s, kp, ki) * self.p.displacement * self.g_v(s);
        C64::from(1.0)
            / (C64::from(1.0) / (self.g_load(s) / s) + (dg + s * a) * a * self.g_pressure(s))
    }

    /// Sampled-data open loop at frequency ω (rad/s): C(z)·P_zoh(z) (· z⁻¹ with a delay).
    pub fn loop_sampled(&self, w: f64, kp: f64, ki: f64) -> C64 {
        self.loop_sampled_of(kp, ki, self.sampled_factors(w))
    }

    /// The gain-independent factors of the sampled-data loop at ω: z, P_zoh(z), z⁻ⁿ.
    fn sampled_factors(&self, w: f64) -> [C64; 3] {
        let z = C64::from_polar(1.0, w * self.ts);
        let n = 5;
        let mut m = DMatrix::<C64>::zeros(n, n);
        let mut g = DMatrix::<C64>::zeros(n, 1);
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] = C64::from(-self.disc.phi[i][j]);
            }
            m[(i, i)] += z;
            g[(i, 0)] = C64::from(self.disc.gamma[i][0]);
        }
        let x = m
            .lu()
            .solve(&g)
            .map(|v| v[(4, 0)])
            .unwrap_or(C64::new(f64::INFINITY, 0.0));
        let d = match self.delay_samples {
            0 => C64::from(1.0),
            1 => C64::from(1.0) / z,
            n => C64::from(1.0) / z.powu(n),
        };
        [z, x, d]
    }

    /// The sampled-data loop from its factors at one frequency.
    #[inline]
    fn loop_sampled_of(&self, kp: f64, ki: f64, [z, x, d]: [C64; 3]) -> C64 {
        let c = C64::from(kp) + C64::from(ki * self.ts) * z / (z - 1.0);
        c * x * d
    }

    /// Margins of the continuous loop with gains (kp, ki), the disk margin included.
    pub fn margins_continuous(&self, kp: f64, ki: f64) -> Margins {
        self.continuous_margins(kp, ki, true)
    }

    /// The classical margins alone (GM, PM, crossovers) of the continuous loop: the disk
    /// fields are NaN (`disk_margin`, `disk_phase_margin_deg`) and `None`. For a search that
    /// reads only GM or PM.
    pub fn classical_margins_continuous(&self, kp: f64, ki: f64) -> Margins {
        self.continuous_margins(kp, ki, false)
    }

    /// The classical margins alone of the sampled-data loop (see
    /// [`LinearModel::classical_margins_continuous`]).
    pub fn classical_margins_sampled(&self, kp: f64, ki: f64) -> Margins {
        self.sampled_margins(kp, ki, false)
    }

    fn continuous_margins(&self, kp: f64, ki: f64, disk: bool) -> Margins {
        let r = self.continuous.get_or_init(|| {
            let ws = log_grid(CONTINUOUS_GRID.0, CONTINUOUS_GRID.1);
            let at = ws
                .iter()
                .map(|&w| self.continuous_factors(C64::new(0.0, w)))
                .collect();
            Arc::new(Response { ws, at })
        });
        margins_on(
            &r.ws,
            |i| self.loop_continuous_of(C64::new(0.0, r.ws[i]), kp, ki, r.at[i]),
            |w| self.loop_continuous(C64::new(0.0, w), kp, ki),
            disk,
        )
    }

    /// Margins of the sampled-data loop with gains (kp, ki), up to the Nyquist frequency, the
    /// disk margin included.
    pub fn margins_sampled(&self, kp: f64, ki: f64) -> Margins {
        self.sampled_margins(kp, ki, true)
    }

    fn sampled_margins(&self, kp: f64, ki: f64, disk: bool) -> Margins {
        let r = self.sampled.get_or_init(|| {
            let nyq = std::f64::consts::PI / self.ts;
            let ws = log_grid(1e-3, nyq * (1.0 - 1e-9));
            let at = ws.iter().map(|&w| self.sampled_factors(w)).collect();
            Arc::new(Response { ws, at })
        });
        margins_on(
            &r.ws,
            |i| self.loop_sampled_of(kp, ki, r.at[i]),
            |w| self.loop_sampled(w, kp, ki),
            disk,
        )
    }

    /// The closed-loop poles of the sampled-data loop with gains (kp, ki): the ZOH plant at
    /// T_s, the backward-Euler integrator (when ki > 0) and the delay's samples, fed back from
    /// the position. Stable when every pole lies inside the unit circle.
    pub fn poles_sampled(&self, kp: f64, ki: f64) -> Vec<C64> {
        let integ = ki > 0.0;
        let nd = self.delay_samples as usize;
        let n = 5 + usize::from(integ) + nd;
        let mut a = DMatrix::<f64>::zeros(n, n);
        let phi = &self.disc.phi;
        let g: Vec<f64> = (0..5).map(|i| self.disc.gamma[i][0]).collect();
        // u_k = −(kp + ki·T_s)·x_k + ki·I_(k−1); I_k = I_(k−1) − T_s·x_k
        let mut u = vec![0.0; n];
        u[4] = -(kp + ki * self.ts);
        if integ {
            u[5] = ki;
        }
        for i in 0..5 {
            for j in 0..5 {
                a[(i, j)] = phi[i][j];
            }
        }
        if nd == 0 {
            for i in 0..5 {
                for j in 0..n {
                    a[(i, j)] += g[i] * u[j];
                }
            }
        } else {
            let first = 5 + usize::from(integ);
            for i in 0..5 {
                a[(i, first + nd - 1)] += g[i];
            }
            for j in 0..n {
                a[(first, j)] = u[j];
            }
            for k in 1..nd {
                a[(first + k, first + k - 1)] = 1.0;
            }
        }
        if integ {
            a[(5, 4)] = -self.ts;
            a[(5, 5)] = 1.0;
        }
        a.complex_eigenvalues().iter().copied().collect()
    }

    /// Whether the sampled-data closed loop is stable (every pole inside the unit circle by
    /// more than [`MARGINAL`]; a pole on it, e.g. zero gain leaving the position's
    /// integrator, is not).
    pub fn stable_sampled(&self, kp: f64, ki: f64) -> bool {
        self.poles_sampled(kp, ki)
            .iter()
            .all(|p| p.norm() < 1.0 - MARGINAL)
    }

    /// The closed-loop poles of the continuous loop with gains (kp, ki), rad/s; `None` with a
    /// computation delay (e^(−s·n·T_s) has no finite set of poles: the sampled loop, where the
    /// delay is exact, decides).
    pub fn poles_continuous(&self, kp: f64, ki: f64) -> Option<Vec<C64>> {
        if self.delay_samples > 0 {
            return None;
        }
        let integ = ki > 0.0;
        let n = 5 + usize::from(integ);
        let mut a = DMatrix::<f64>::zeros(n, n);
        a.view_mut((0, 0), (5, 5)).copy_from(&self.a);
        for i in 0..5 {
            a[(i, 4)] -= self.b[(i, 0)] * kp;
            if integ {
                a[(i, 5)] += self.b[(i, 0)] * ki;
            }
        }
        if integ {
            a[(5, 4)] = -1.0;
        }
        Some(a.complex_eigenvalues().iter().copied().collect())
    }

    /// Whether the continuous closed loop is stable (every pole in the open left half-plane);
    /// with a delay, the sampled loop's verdict.
    pub fn stable_continuous(&self, kp: f64, ki: f64) -> bool {
        match self.poles_continuous(kp, ki) {
            Some(p) => {
                let scale = p.iter().map(|p| p.norm()).fold(1.0, f64::max);
                p.iter().all(|p| p.re < -MARGINAL * scale)
            }
            None => self.stable_sampled(kp, ki),
        }
    }

    /// Static position error per unit step of flow disturbance, m per m³/s (Eq. 10); 0 with
    /// integral action.
    pub fn ess_per_unit_flow(&self, kp: f64, ki: f64) -> f64 {
        if ki > 0.0 {
            0.0
        } else {
            1.0 / (self.p.displacement * self.p.motor_gain() * kp)
        }
    }

    /// Static position error per unit step of force disturbance, m per N (Eq. 14); 0 with
    /// integral action.
    pub fn ess_per_unit_force(&self, kp: f64, ki: f64) -> f64 {
        if ki > 0.0 {
            0.0
        } else {
            2.0 * self.p.leakage_total()
                / (2.0 * self.p.area * self.p.displacement * self.p.motor_gain() * kp)
        }
    }

    /// Response of the continuous closed loop (gains kp, ki) to a step of `size_m`, sampled
    /// every `dt` s for `duration_s`: positions in m.
    pub fn step_response(
        &self,
        kp: f64,
        ki: f64,
        size_m: f64,
        duration_s: f64,
        dt: f64,
    ) -> Vec<f64> {
        // states [z1, z2, ΔP, v, x, ∫e]; u = kp·(r − x) + ki·∫e
        let n = 6;
        let mut a = DMatrix::<f64>::zeros(n, n);
        a.view_mut((0, 0), (5, 5)).copy_from(&self.a);
        let bu = self.b.column(0).into_owned();
        for i in 0..5 {
            a[(i, 4)] -= bu[i] * kp;
            a[(i, 5)] += bu[i] * ki;
        }
        a[(5, 4)] = -1.0;
        let mut b = DMatrix::<f64>::zeros(n, 1);
        for i in 0..5 {
            b[(i, 0)] = bu[i] * kp;
        }
        b[(5, 0)] = 1.0;
        let d = Discrete::<6, 1>::new(&a, &b, dt);
        let steps = (duration_s / dt).round() as usize;
        let mut x = [0.0; 6];
        let mut out = Vec::with_capacity(steps + 1);
        out.push(0.0);
        for _ in 0..steps {
            x = d.apply(&x, &[size_m]);
            out.push(x[4]);
        }
        out
    }
}

/// κ_h, ω_nh, ζ_h of Eq. 7 for plant `p` with viscous coefficient `viscous`.
fn hydraulics(p: &PlantParams, viscous: f64) -> Hydraulics {
    let k2 = 2.0 * p.leakage_total(); // 2ξ + L
    let (a, b, m, v0, be) = (p.area, viscous, p.mass, p.volume, p.bulk_modulus);
    let kappa_h = 2.0 * a / (2.0 * a * a + k2 * b);
    let w = ((2.0 * be * a * a + k2 * be * b) / (m * v0)).sqrt();
    let zeta = b / (2.0 * m * w) + k2 * be / (2.0 * v0 * w);
    Hydraulics {
        kappa_h,
        omega_nh_rad_s: w,
        zeta_h: zeta,
    }
}

/// Rise (10-90 %), 2 % settling and overshoot of a step response `y` (sampled every `dt`)
/// towards `target`.
pub fn step_metrics(y: &[f64], dt: f64, target: f64) -> StepMetrics {
    let cross = |frac: f64| {
        y.iter()
            .position(|&v| v / target >= frac)
            .map(|i| i as f64 * dt)
    };
    let rise = match (cross(0.1), cross(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let band = 0.02 * target.abs();
    let settle = match y.iter().rposition(|&v| (v - target).abs() > band) {
        None => Some(0.0),
        Some(i) if i + 1 < y.len() => Some((i + 1) as f64 * dt),
        _ => None,
    };
    let peak = y
        .iter()
        .map(|&v| v / target)
        .fold(f64::NEG_INFINITY, f64::max);
    StepMetrics {
        rise_time_s: rise,
        settling_time_s: settle,
        overshoot_pct: ((peak - 1.0) * 100.0).max(0.0),
    }
}

/// Margins of a loop given as ω → L(jω), searched on a log grid from `w0` to `w1` and refined
/// by bisection. Where several crossings exist the smallest margin is reported.
pub fn margins(l: impl Fn(f64) -> C64, w0: f64, w1: f64) -> Margins {
    let ws = log_grid(w0, w1);
    margins_on(&ws, |i| l(ws[i]), &l, true)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> LinearModel {
        LinearModel::new(&PlantParams::default(), 760.0, 1e-3, 0)
    }

    /// The margin search as it was before the loop's factors were kept per model: from
    /// scratch at every frequency, ln|L| for the gain crossings, 80 halvings.
    fn margins_from_scratch(l: impl Fn(f64) -> C64, w0: f64, w1: f64) -> Margins {
        const N: usize = 1500;
        let bisect80 = |f: &dyn Fn(f64) -> f64, mut lo: f64, mut hi: f64| {
            let flo = f(lo);
            for _ in 0..80 {
                let mid = (lo * hi).sqrt();
                if (f(mid) > 0.0) == (flo > 0.0) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (lo * hi).sqrt()
        };
        let ws: Vec<f64> = (0..N)
            .map(|i| w0 * (w1 / w0).powf(i as f64 / (N - 1) as f64))
            .collect();
        let (mut ph, mut mag, mut prev) = (vec![], vec![], 0.0);
        for (i, &w) in ws.iter().enumerate() {
            let v = l(w);
            let a = scan::unwrap(v.arg(), if i == 0 { v.arg() } else { prev });
            prev = a;
            ph.push(a);
            mag.push(v.norm().ln());
        }
        let phase_at = |w: f64, near: f64| scan::unwrap(l(w).arg(), near);
        let vals: Vec<C64> = ws.iter().map(|&w| l(w)).collect();
        let mut out = scan::disk_margin_on(&ws, &vals, &l);
        let pi = std::f64::consts::PI;
        for i in 1..N {
            if mag[i - 1].signum() != mag[i].signum()
                && mag[i - 1].is_finite()
                && mag[i].is_finite()
            {
                out.gain_crossovers += 1;
                let w = bisect80(&|w| l(w).norm().ln(), ws[i - 1], ws[i]);
                let pm = (phase_at(w, ph[i - 1]) + pi).rem_euclid(2.0 * pi);
                let pm = if pm > pi { pm - 2.0 * pi } else { pm }.to_degrees();
                if out.phase_margin_deg.is_none_or(|m| pm < m) {
                    out.phase_margin_deg = Some(pm);
                    out.gain_crossover_rad_s = Some(w);
                }
            }
            let k0 = ((ph[i - 1] + pi) / (2.0 * pi)).floor();
            let k1 = ((ph[i] + pi) / (2.0 * pi)).floor();
            if k0 != k1 {
                let target = k0.max(k1) * 2.0 * pi - pi;
                let near = ph[i - 1];
                let w = bisect80(&|w| phase_at(w, near) - target, ws[i - 1], ws[i]);
                let gm = -20.0 * l(w).norm().log10();
                if out.gain_margin_db.is_none_or(|m| gm < m) {
                    out.gain_margin_db = Some(gm);
                    out.phase_crossover_rad_s = Some(w);
                }
            }
        }
        out
    }

    fn bits(m: &Margins) -> [Option<u64>; 4] {
        [
            m.gain_margin_db.map(f64::to_bits),
            m.phase_margin_deg.map(f64::to_bits),
            m.gain_crossover_rad_s.map(f64::to_bits),
            m.phase_crossover_rad_s.map(f64::to_bits),
        ]
    }

    #[test]
    fn kept_factors_and_early_bisection_change_no_margin_bit() {
        // plants, sample times, delays and gains from stable to unstable loops; the same
        // model asked for many gains (its kept factors reused) and the sampled loop too
        let mut checked = 0;
        for (mass, bulk) in [(20.0, 2.1e8), (25.0, 1.68e8), (18.0, 2.52e8)] {
            let p = PlantParams {
                mass,
                bulk_modulus: bulk,
                ..PlantParams::default()
            };
            for (ts, delay) in [(1e-3, 0), (1e-3, 1), (5e-4, 3)] {
                let m = LinearModel::new(&p, 760.0, ts, delay);
                for kp in [50.0, 585.0, 2000.0, 3585.0, 9000.0, 40000.0] {
                    for ki in [0.0, 300.0, 1900.0, 20000.0] {
                        let c = margins_from_scratch(
                            |w| m.loop_continuous(C64::new(0.0, w), kp, ki),
                            1e-3,
                            1e5,
                        );
                        assert_eq!(bits(&m.margins_continuous(kp, ki)), bits(&c), "{kp} {ki}");
                        let nyq = std::f64::consts::PI / ts;
                        let s = margins_from_scratch(
                            |w| m.loop_sampled(w, kp, ki),
                            1e-3,
                            nyq * (1.0 - 1e-9),
                        );
                        assert_eq!(bits(&m.margins_sampled(kp, ki)), bits(&s), "{kp} {ki}");
                        checked += usize::from(c.gain_margin_db.is_some());
                    }
                }
            }
        }
        assert!(
            checked > 50,
            "too few loops with a phase crossover: {checked}"
        );
    }

    #[test]
    fn paper_margins_kp_585_and_3585() {
        let m = model();
        let a = m.margins_continuous(585.0, 0.0);
        let gm = a.gain_margin_db.unwrap();
        let pm = a.phase_margin_deg.unwrap();
        assert!((gm - 25.8).abs() < 0.3, "{gm}");
        assert!((pm - 88.3).abs() < 0.5, "{pm}");
        let b = m.margins_continuous(3585.0, 0.0);
        assert!((b.gain_margin_db.unwrap() - 10.06).abs() < 0.2, "{b:?}");
        assert!((b.phase_margin_deg.unwrap() - 75.5).abs() < 0.5, "{b:?}");
    }

    /// The symmetric disk margins of the paper's loop against python-control 0.10.2's
    /// `disk_margins` on a state-space model built from the paper's equations (printed by
    /// scripts/disk-margins.py): α, DGM (dB), DPM (degrees), continuous and sampled.
    #[test]
    fn disk_margins_match_python_control() {
        let m = model();
        let cases = [
            (585.0, false, 1.752100, 23.6000, 82.4400),
            (585.0, true, 1.761736, 23.9666, 82.7516),
            (3585.0, false, 0.889022, 8.3009, 47.9313),
            (3585.0, true, 0.948910, 8.9604, 50.7645),
        ];
        for (kp, sampled, alpha, dgm, dpm) in cases {
            let d = if sampled {
                m.margins_sampled(kp, 0.0)
            } else {
                m.margins_continuous(kp, 0.0)
            };
            let what = format!("P {kp} sampled {sampled}: {d:?}");
            assert!((d.disk_margin - alpha).abs() < 1e-3, "{what}");
            assert!(
                (d.disk_gain_margin_db.unwrap() - dgm).abs() < 0.02,
                "{what}"
            );
            assert!((d.disk_phase_margin_deg - dpm).abs() < 0.05, "{what}");
            // a disk varies gain and phase together: never more than the classical margins
            assert!(
                d.disk_gain_margin_db.unwrap() < d.gain_margin_db.unwrap(),
                "{what}"
            );
            assert!(
                d.disk_phase_margin_deg < d.phase_margin_deg.unwrap(),
                "{what}"
            );
            assert_eq!(d.gain_crossovers, 1, "{what}");
        }
    }

    /// The stability verdict agrees with the gain margin on a loop with one crossing: a
    /// proportional gain below the margin is stable, above it unstable, in both loops; a
    /// zero gain leaves the position's integrator (not asymptotically stable).
    #[test]
    fn stable_exactly_while_the_gain_margin_is_positive() {
        let m = model();
        for sampled in [false, true] {
            let at = |kp: f64| {
                if sampled {
                    m.margins_sampled(kp, 0.0).judged(m.stable_sampled(kp, 0.0))
                } else {
                    m.margins_continuous(kp, 0.0)
                        .judged(m.stable_continuous(kp, 0.0))
                }
            };
            let limit = 585.0 * 10f64.powf(at(585.0).gain_margin_db.unwrap() / 20.0);
            for f in [0.1, 0.5, 0.9, 0.99, 1.01, 1.1, 2.0, 5.0] {
                let g = at(limit * f);
                assert_eq!(g.stable, Some(f < 1.0), "sampled {sampled} × {f}: {g:?}");
                // an unstable loop has no disk margin
                assert_eq!(g.disk_margin > 0.0, f < 1.0, "× {f}: {g:?}");
                assert_eq!(g.gain_margin_db.unwrap() > 0.0, f < 1.0, "× {f}");
            }
            assert_eq!(at(0.0).stable, Some(false));
            // PI with a modest integral gain stays stable; a huge one is not
            assert!(if sampled {
                m.stable_sampled(585.0, 500.0)
            } else {
                m.stable_continuous(585.0, 500.0)
            });
            assert!(!m.stable_sampled(585.0, 5e6) && !m.stable_continuous(585.0, 5e6));
        }
        // a one-sample delay: the sampled loop (exact) judges both
        let d = LinearModel::new(&PlantParams::default(), 760.0, 1e-3, 1);
        assert!(d.poles_continuous(585.0, 0.0).is_none());
        assert_eq!(
            d.stable_continuous(585.0, 0.0),
            d.stable_sampled(585.0, 0.0)
        );
        assert!(d.stable_sampled(585.0, 0.0));
        assert_eq!(d.poles_sampled(585.0, 0.0).len(), 6);
    }

    #[test]
    fn static_errors_match_eq_11_and_15() {
        let m = model();
        assert!((m.ess_per_unit_flow(585.0, 0.0) * 1e-7 - 24.9e-6).abs() < 0.05e-6);
        assert!((m.ess_per_unit_force(585.0, 0.0) * 1000.0 - 74.5e-6).abs() < 0.1e-6);
        // and agree with the closed-loop transfer functions at s → 0
        let s = C64::new(0.0, 1e-7);
        assert!(
            (m.x_per_flow(s, 585.0, 0.0).norm() / m.ess_per_unit_flow(585.0, 0.0) - 1.0).abs()
                < 1e-4
        );
        assert!(
            (m.x_per_force(s, 585.0, 0.0).norm() / m.ess_per_unit_force(585.0, 0.0) - 1.0).abs()
                < 1e-4
        );
        let ratio = m.x_per_flow(s, 585.0, 500.0).norm() / m.x_per_flow(s, 585.0, 0.0).norm();
        assert!(ratio < 1e-6, "{ratio}");
    }

    #[test]
    fn eq7_constants_agree_with_block_diagram() {
        let m = model();
        let s = C64::new(0.3, 17.0);
        let gh_blocks = m.g_pressure(s) * m.p.area * m.g_load(s)
            / s
            / (C64::from(1.0) + m.g_pressure(s) * m.p.area * m.g_load(s) * m.p.area);
        assert!((gh_blocks - m.g_h(s)).norm() / m.g_h(s).norm() < 1e-10);
        let h = m.hydraulics();
        assert!((h.omega_nh_rad_s - 296.3).abs() < 1.0, "{h:?}");
    }

    #[test]
    fn linear_step_is_critically_damped_with_paper_rise() {
        let m = model();
        let y = m.step_response(585.0, 0.0, 0.01, 3.0, 1e-4);
        let s = step_metrics(&y, 1e-4, 0.01);
        assert!((s.rise_time_s.unwrap() - 0.267).abs() < 0.01, "{s:?}");
        assert!(s.overshoot_pct < 0.1, "{s:?}");
    }

    #[test]
    fn zoh_adds_half_a_sample_of_phase_lag() {
        let m = model();
        for w in [10.0, 50.0, 100.0] {
            let c = m.loop_continuous(C64::new(0.0, w), 585.0, 0.0);
            let d = m.loop_sampled(w, 585.0, 0.0);
            let lag = (c / d).arg();
            assert!((lag - w * 1e-3 / 2.0).abs() < 0.01 * w * 1e-3, "{w}: {lag}");
            assert!((d.norm() / c.norm() - 1.0).abs() < 0.01);
        }
        // the lag moves the phase crossover down; |L| has a dip there, so GM barely changes
        let c = m.margins_continuous(585.0, 0.0);
        let d = m.margins_sampled(585.0, 0.0);
        assert!(d.phase_crossover_rad_s.unwrap() < c.phase_crossover_rad_s.unwrap());
        assert!((d.gain_margin_db.unwrap() - c.gain_margin_db.unwrap()).abs() < 1.0);
    }
}
