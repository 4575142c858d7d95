//! The nonlinear EHA plant advanced over one controller sample.
//!
//! State `[z1, z2, ΔP, v, x]`: the motor/pump block G_V(s) of Eq. 2 in controllable canonical
//! form (pump speed ω_p = β0·z1 + β1·z2), the pressure differential of Eq. 3 and the load of
//! Eq. 5. The linear part (including the viscous term B·ẋ) is discretised exactly (ZOH); the
//! friction enters as a force held over each substep.
//!
//! Per sample, [`Plant::advance`] does, in order:
//! 1. if the load is stuck and the disturbances are constant over the sample, one exact step of
//!    the three-state stuck system (v = 0, x fixed) and a breakaway check at its end; if the
//!    load stays stuck that is the whole sample;
//! 2. if the load slides with a friction force that cannot change over the sample (no
//!    Stribeck term left, constant disturbances) one exact step of the sliding system; a
//!    dwell-slip excess that decays by at most 0.5 N over the sample is held at its value at
//!    the sample's mid-distance (a predictor step, then the step); kept if the velocity keeps its sign and stays above the capture velocity
//!    and the rail factor and relief valve are unaffected (then it is as exact as substeps);
//! 3. otherwise `numerics.substeps` substeps, each either a stuck step (with breakaway check) or
//!    a sliding step (friction held, then a stop check: a sign change of v, or |v| below the
//!    capture velocity, with the applied force below the static level, sticks the load);
//!    in a sample over which a half-sine impulse acts, `numerics.impulse_substeps` substeps
//!    instead (a 1-2 ms hammer blow changes the force within the sample).
//!
//! LuGre has no stick phase; it runs `numerics.lugre_substeps` sliding substeps with the bristle
//! state advanced exactly for the velocity at the start of each.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::discretize::Discrete;
use crate::error::SimError;
use crate::friction::{self, FrictionParams, FrictionState};
use crate::params::PlantParams;
use crate::signal::Signal;

/// Numerical settings, separate from physics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Numerics {
    /// Substeps per controller sample while sliding or near breakaway. Default 10 (0.1 ms).
    pub substeps: u32,
    /// Substeps per sample over which a half-sine impulse (a hammer blow) acts. Default 100
    /// (10 µs): a 1-2 ms blow then has 100-200 substeps.
    pub impulse_substeps: u32,
    /// Substeps per sample for the LuGre model. Default 100 (10 µs).
    pub lugre_substeps: u32,
    /// |x| beyond which an episode counts as diverged, m. Default 0.17 (the encoder's travel).
    pub travel_limit: f64,
    /// Take a sliding sample in one exact step when the friction cannot change over it
    /// (step 2 of [`Plant::advance`]). Default true; false forces substeps (reference runs).
    pub whole_sample_slide: bool,
}

impl Default for Numerics {
    fn default() -> Self {
        Self {
            substeps: 10,
            impulse_substeps: 100,
            lugre_substeps: 100,
            travel_limit: 0.17,
            whole_sample_slide: true,
        }
    }
}

impl Numerics {
    /// Checks the values; errors name `numerics.<field>`.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(1..=10_000).contains(&self.substeps) {
            return Err(SimError::invalid(
                "numerics.substeps",
                self.substeps,
                "must be 1..=10000",
            ));
        }
        if !(1..=100_000).contains(&self.impulse_substeps) {
            return Err(SimError::invalid(
                "numerics.impulse_substeps",
                self.impulse_substeps,
                "must be 1..=100000",
            ));
        }
        if !(1..=100_000).contains(&self.lugre_substeps) {
            return Err(SimError::invalid(
                "numerics.lugre_substeps",
                self.lugre_substeps,
                "must be 1..=100000",
            ));
        }
        crate::error::positive("numerics.travel_limit", self.travel_limit)
    }
}

/// What the force and flow disturbances do over one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Held {
    /// Constant at these values (force N, flow m³/s) throughout, substeps included: the
    /// episode loop's quiet stretches ([`Signal::quiet_until`]).
    Quiet(f64, f64),
    /// `constant_on` holds for both; these are their values at the sample's start (substeps
    /// still read the signals).
    Constant(f64, f64),
    /// At least one changes within the sample.
    Varying,
}

/// The largest change of the dwell-slip excess over one sample that a whole-sample slide
/// takes (with the mid-sample friction); a faster-decaying excess is substepped. N.
const DWELL_SLIDE_MAX_CHANGE_N: f64 = 0.5;

/// Index names for the state vector.
pub mod idx {
    /// Motor state 1.
    pub const Z1: usize = 0;
    /// Motor state 2.
    pub const Z2: usize = 1;
    /// Pressure differential ΔP, Pa.
    pub const DP: usize = 2;
    /// Load velocity, m/s.
    pub const V: usize = 3;
    /// Load position, m.
    pub const X: usize = 4;
}

/// The state of the plant and its friction contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// `[z1, z2, ΔP (Pa), v (m/s), x (m)]`.
    pub s: [f64; 5],
    /// Friction memory.
    pub friction: FrictionState,
    /// Friction force acting at the end of the last step, N (excluding viscous; while stuck,
    /// the force that holds the load).
    pub f_friction_n: f64,
}

/// The plant with its precomputed discretisations (immutable; share it between episodes).
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    friction: FrictionParams,
    numerics: Numerics,
    ts: f64,
    /// Motor output coefficients: ω_p = beta[0]·z1 + beta[1]·z2.
    beta: [f64; 2],
    slip: Discrete<5, 3>,
    slip_sample: Discrete<5, 3>,
    fine: Option<Discrete<5, 3>>,
    stick_sample: Discrete<3, 2>,
    stick_sub: Discrete<3, 2>,
    /// Sliding and stuck substeps of `numerics.impulse_substeps` per sample.
    slip_impulse: Discrete<5, 3>,
    stick_impulse: Discrete<3, 2>,
}

/// Continuous matrices (A, B) of the sliding plant with inputs `[u, Q_dis, F]`, and of the
/// stuck plant with inputs `[u, Q_dis]`.
pub fn continuous_matrices(
    p: &PlantParams,
    viscous: f64,
) -> (DMatrix<f64>, DMatrix<f64>, [f64; 2]) {
    let [a2, a1, a0] = p.motor_den;
    let [b1, b0] = p.motor_num;
    let (al1, al0) = (a1 / a2, a0 / a2);
    let beta = [b0 / a2, b1 / a2];
    let ch = 2.0 * p.bulk_modulus / p.volume;
    let kl = p.leakage_total();
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(5, 5, &[
        0.0, 1.0, 0.0, 0.0, 0.0,
        -al0, -al1, 0.0, 0.0, 0.0,
        ch * p.displacement * beta[0], ch * p.displacement * beta[1], -ch * kl, -ch * p.area, 0.0,
        0.0, 0.0, p.area / p.mass, -viscous / p.mass, 0.0,
        0.0, 0.0, 0.0, 1.0, 0.0,
    ]);
    #[rustfmt::skip]
    let b = DMatrix::from_row_slice(5, 3, &[
        0.0, 0.0, 0.0,
        1.0, 0.0, 0.0,
        0.0, ch, 0.0,
        0.0, 0.0, 1.0 / p.mass,
        0.0, 0.0, 0.0,
    ]);
    (a, b, beta)
}

/// The magnitude of the plant's fastest mode, rad/s: the largest |λ| of the sliding plant's
/// continuous A matrix (the oil column's resonance for the paper's EHA, ≈ 300 rad/s). A
/// substep with friction held must be short against it.
pub fn fastest_mode_rad_s(p: &PlantParams, viscous: f64) -> f64 {
    let (a, _, _) = continuous_matrices(p, viscous);
    a.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

impl Plant {
    /// Precomputes the discretisations for sample time `ts` (validated parameters).
    pub fn new(
        params: &PlantParams,
        friction: &FrictionParams,
        numerics: &Numerics,
        ts: f64,
    ) -> Self {
        let (a, b, beta) = continuous_matrices(params, friction.viscous);
        let h = ts / numerics.substeps as f64;
        let hi = ts / numerics.impulse_substeps.max(numerics.substeps) as f64;
        let a3 = a.view((0, 0), (3, 3)).into_owned();
        let b3 = b.view((0, 0), (3, 2)).into_owned();
        let fine = (friction.model.needs_fine_substeps())
            .then(|| Discrete::new(&a, &b, ts / numerics.lugre_substeps as f64));
        Self {
            params: params.clone(),
            friction: friction.clone(),
            numerics: numerics.clone(),
            ts,
            beta,
            slip: Discrete::new(&a, &b, h),
            slip_sample: Discrete::new(&a, &b, ts),
            fine,
            stick_sample: Discrete::new(&a3, &b3, ts),
            stick_sub: Discrete::new(&a3, &b3, h),
            slip_impulse: Discrete::new(&a, &b, hi),
            stick_impulse: Discrete::new(&a3, &b3, hi),
        }
    }

    /// Plant parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Friction parameters.
    pub fn friction(&self) -> &FrictionParams {
        &self.friction
    }

    /// Numerical settings.
    pub fn numerics(&self) -> &Numerics {
        &self.numerics
    }

    /// The load at rest at position `x0_m`, pressures balanced, friction fully aged.
    pub fn rest_state(&self, x0_m: f64) -> PlantState {
        PlantState {
            s: [0.0, 0.0, 0.0, 0.0, x0_m],
            friction: FrictionState::at_rest(&self.friction),
            f_friction_n: 0.0,
        }
    }

    /// Pump speed ω_p of a state, rad/s.
    #[inline]
    pub fn pump_speed(&self, st: &PlantState) -> f64 {
        self.beta[0] * st.s[idx::Z1] + self.beta[1] * st.s[idx::Z2]
    }

    /// Advances the plant over one sample `[t0, t0 + T_s)` with motor voltage `u` held.
    #[inline]
    pub fn advance(&self, st: &mut PlantState, u: f64, t0: f64, force: &Signal, flow: &Signal) {
        let t1 = t0 + self.ts;
        let held = if force.constant_on(t0, t1) && flow.constant_on(t0, t1) {
            Held::Constant(force.value(t0), flow.value(t0))
        } else {
            Held::Varying
        };
        self.advance_held(st, u, t0, held, force, flow);
    }

    /// [`Plant::advance`] told what the disturbances do over the sample (the episode loop
    /// knows it from [`Signal::quiet_until`] without asking the signals every sample).
    #[inline(always)]
    pub fn advance_held(
        &self,
        st: &mut PlantState,
        u: f64,
        t0: f64,
        held: Held,
        force: &Signal,
        flow: &Signal,
    ) {
        if self.friction.model.needs_fine_substeps() {
            self.advance_lugre(st, u, t0, force, flow);
            return;
        }
        let constant = match held {
            Held::Quiet(f, q) | Held::Constant(f, q) => Some((f, q)),
            Held::Varying => None,
        };
        if let Some((f, q)) = constant {
            if self.stay_stuck(st, u, f, q) {
                return;
            }
        }
        if let (true, false, Some((f, q))) = (
            self.numerics.whole_sample_slide,
            st.friction.stuck,
            constant,
        ) {
            if self.slide_whole_sample(st, u, f, q) {
                return;
            }
        }
        let t1 = t0 + self.ts;
        // a blow changes the force within the sample: finer substeps there
        let blow = constant.is_none() && (force.impulse_on(t0, t1) || flow.impulse_on(t0, t1));
        let (n, slip, stick) = if blow {
            (
                self.numerics.impulse_substeps.max(self.numerics.substeps),
                &self.slip_impulse,
                &self.stick_impulse,
            )
        } else {
            (self.numerics.substeps, &self.slip, &self.stick_sub)
        };
        let h = self.ts / n as f64;
        for j in 0..n {
            let (f, q) = match held {
                Held::Quiet(f, q) => (f, q),
                Held::Constant(..) | Held::Varying => {
                    let tm = t0 + (j as f64 + 0.5) * h;
                    (force.value(tm), flow.value(tm))
                }
            };
            self.substep(st, u, q, f, h, slip, stick);
        }
    }

    /// Step 1 of [`Plant::advance`]: true if the stuck load stays stuck over the whole sample
    /// (then the sample is done), with force `f` and flow `q` constant over it. False (and
    /// `st` untouched) if it breaks away or is not stuck; then [`Plant::advance_held`] does the
    /// sample. The episode loop calls this first: most samples of a tuning episode are stuck.
    #[inline(always)]
    pub fn stay_stuck(&self, st: &mut PlantState, u: f64, f: f64, q: f64) -> bool {
        // the lean step with no level passed yet computes it, then the excess it leaves
        let mut no_level_yet = f64::NEG_INFINITY;
        let stays = self.stay_stuck_lean(st, u, f, q, &mut no_level_yet);
        if stays {
            self.settle_excess(st);
        }
        stays
    }

    /// [`Plant::stay_stuck`] without the dwell-slip excess, for a run of stuck samples: the
    /// breakaway level only grows with the dwell while the excess grows, so a force below
    /// `floor_n` (a level already passed, a little lowered against rounding) stays stuck
    /// without computing it. `st.friction.excess_n` is left as it was; [`Plant::settle_excess`]
    /// sets it to what the samples would have left once the run is over.
    #[inline(always)]
    pub fn stay_stuck_lean(
        &self,
        st: &mut PlantState,
        u: f64,
        f: f64,
        q: f64,
        floor_n: &mut f64,
    ) -> bool {
        if !st.friction.stuck || self.friction.model.needs_fine_substeps() {
            return false;
        }
        let mut s3 = self
            .stick_sample
            .apply(&[st.s[0], st.s[1], st.s[2]], &[u, q]);
        s3[2] = self.relieve(s3[2]);
        let dwell = st.friction.dwell_s + self.ts;
        let fa = self.params.area * s3[2] + f;
        if !(fa.abs() <= *floor_n || self.holds_above_floor(st, fa, dwell, floor_n)) {
            return false;
        }
        st.s[..3].copy_from_slice(&s3);
        st.friction.dwell_s = dwell;
        st.f_friction_n = fa;
        true
    }

    /// Whether a stuck load held by force `fa_n` (above `floor_n`, or not a number) after a
    /// dwell of `dwell_s` stays stuck: the force within the breakaway level (a force that is
    /// not a number breaks away, as in [`Plant::stay_stuck`]). Once the dwell-slip excess is
    /// full the level no longer grows: `floor_n` becomes it, a little lowered against rounding.
    #[inline(always)]
    fn holds_above_floor(
        &self,
        st: &PlantState,
        fa_n: f64,
        dwell_s: f64,
        floor_n: &mut f64,
    ) -> bool {
        let excess = friction::dwell_excess(&self.friction, st.friction.excess_at_stick_n, dwell_s);
        let level = self.static_level(excess, st.s[idx::X]);
        let stays = fa_n.abs() <= level;
        if stays && self.friction.full_excess() >= st.friction.excess_at_stick_n {
            *floor_n = level * (1.0 - 1e-9);
        }
        stays
    }

    /// Up to `samples` steps of [`Plant::stay_stuck_lean`] under one command, force and
    /// flow (a hold): the state kept in registers and the command's and flow's part of the
    /// step worked out once, bit for bit the steps one by one. Before each step `peak_dp_pa`
    /// takes the largest |ΔP| of the state it starts from. Returns the steps taken: fewer
    /// than `samples` if the load breaks away in the next one (which leaves `st` as it was).
    pub fn hold_stuck(
        &self,
        st: &mut PlantState,
        (u, f, q): (f64, f64, f64),
        floor_n: &mut f64,
        samples: usize,
        peak_dp_pa: &mut f64,
    ) -> usize {
        if samples == 0 {
            return 0;
        }
        if !st.friction.stuck || self.friction.model.needs_fine_substeps() {
            *peak_dp_pa = peak_dp_pa.max(st.s[idx::DP].abs());
            return 0;
        }
        let (phi, g) = (&self.stick_sample.phi, &self.stick_sample.gamma);
        // (`Discrete::apply` adds these products last, in this order)
        let w = [
            [g[0][0] * u, g[0][1] * q],
            [g[1][0] * u, g[1][1] * q],
            [g[2][0] * u, g[2][1] * q],
        ];
        let row = |i: usize, x: &[f64; 3]| {
            let mut acc = 0.0;
            acc += phi[i][0] * x[0];
            acc += phi[i][1] * x[1];
            acc += phi[i][2] * x[2];
            acc += w[i][0];
            acc + w[i][1]
        };
        let mut x = [st.s[0], st.s[1], st.s[2]];
        let (mut dwell, mut fa_last, mut floor) = (st.friction.dwell_s, st.f_friction_n, *floor_n);
        let mut peak = *peak_dp_pa;
        let mut taken = 0;
        while taken < samples {
            peak = peak.max(x[2].abs());
            let next = [row(0, &x), row(1, &x), self.relieve(row(2, &x))];
            let dw = dwell + self.ts;
            let fa = self.params.area * next[2] + f;
            if !(fa.abs() <= floor || self.holds_above_floor(st, fa, dw, &mut floor)) {
                break;
            }
            // a fixed point of the step, its force under the floor: every step left is this
            // one again, but for the dwell (added to step by step, as the steps would)
            // (the pressure, the slowest to settle, compared first: mostly the only test)
            let fixed = next[2] == x[2]
                && fa.abs() <= floor
                && next.map(f64::to_bits) == x.map(f64::to_bits);
            x = next;
            dwell = dw;
            fa_last = fa;
            taken += 1;
            if fixed && taken < samples {
                peak = peak.max(x[2].abs());
                while taken < samples {
                    dwell += self.ts;
                    taken += 1;
                }
            }
        }
        st.s[..3].copy_from_slice(&x);
        st.friction.dwell_s = dwell;
        st.f_friction_n = fa_last;
        *floor_n = floor;
        *peak_dp_pa = peak;
        taken
    }

    /// The dwell-slip excess that whole stuck samples up to the current dwell leave (after
    /// [`Plant::stay_stuck_lean`]).
    #[inline]
    pub fn settle_excess(&self, st: &mut PlantState) {
        st.friction.excess_n = friction::dwell_excess(
            &self.friction,
            st.friction.excess_at_stick_n,
            st.friction.dwell_s,
        );
    }

    /// Step 2 of [`Plant::advance`]: true if the sample was taken in one exact step.
    #[inline(always)]
    fn slide_whole_sample(&self, st: &mut PlantState, u: f64, f: f64, q: f64) -> bool {
        // friction changes by less than this over the sample, N
        const EPS_N: f64 = 1e-3;
        let fp = &self.friction;
        let v0 = st.s[idx::V];
        // a decaying dwell-slip excess is taken with its mid-sample value (below)
        let constant_friction = fp.constant_while_sliding(v0);
        if v0 == 0.0 && !fp.model.is_viscous_only() || !constant_friction {
            return false;
        }
        let x0 = st.s[idx::X];
        let sgn = v0.signum();
        let ff = if fp.model.is_viscous_only() {
            0.0
        } else {
            sgn * friction::slip_level(fp, &st.friction, v0) * fp.factor_at(x0)
        };
        let mut s = self.slip_sample.apply(&st.s, &[u, q, f - ff]);
        let mut ff = ff;
        if fp.model.has_slip_memory() && st.friction.excess_n >= EPS_N {
            // The excess decays with slip distance: redo the step with the friction at the
            // sample's mid-distance (second order). Only while it changes little over the
            // sample; otherwise substeps.
            let dx = (s[idx::X] - x0).abs();
            let d = st.friction.excess_n;
            // 1 − e^(−y) ≤ y, so the exponential only decides when d·y exceeds the limit
            // (the same answer for any excess below 10⁶ N)
            let y = dx / fp.slip_distance;
            if d * y > DWELL_SLIDE_MAX_CHANGE_N && d * (1.0 - (-y).exp()) > DWELL_SLIDE_MAX_CHANGE_N
            {
                return false;
            }
            let mid = d * (-0.5 * dx / fp.slip_distance).exp();
            ff = sgn * (fp.coulomb + mid) * fp.factor_at(x0);
            s = self.slip_sample.apply(&st.s, &[u, q, f - ff]);
        }
        let v1 = s[idx::V];
        let keeps_sliding = fp.model.is_viscous_only()
            || (v1 * sgn > 2.0 * fp.capture_velocity
                && fp.factor_at(s[idx::X]) == fp.factor_at(x0)
                && fp.constant_while_sliding(v1));
        let relief_ok = self
            .params
            .relief_pressure
            .is_none_or(|p| s[idx::DP].abs() <= p);
        if !(keeps_sliding && relief_ok && s.iter().all(|x| x.is_finite())) {
            return false;
        }
        if fp.model.has_slip_memory() {
            st.friction.excess_n *= (-(s[idx::X] - x0).abs() / fp.slip_distance).exp();
        }
        st.s = s;
        st.f_friction_n = ff;
        true
    }

    #[inline]
    fn relieve(&self, dp: f64) -> f64 {
        match self.params.relief_pressure {
            Some(p) => dp.clamp(-p, p),
            None => dp,
        }
    }

    /// Breakaway level for a given excess, with the rail factor at `x`.
    #[inline]
    fn static_level(&self, excess: f64, x: f64) -> f64 {
        self.friction.breakaway_level(excess) * self.friction.factor_at(x)
    }

    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn substep(
        &self,
        st: &mut PlantState,
        u: f64,
        q: f64,
        f: f64,
        h: f64,
        slip: &Discrete<5, 3>,
        stick: &Discrete<3, 2>,
    ) {
        let fp = &self.friction;
        let area = self.params.area;
        if fp.model.is_viscous_only() {
            st.s = slip.apply(&st.s, &[u, q, f]);
            st.s[idx::DP] = self.relieve(st.s[idx::DP]);
            st.f_friction_n = 0.0;
            return;
        }
        if st.friction.stuck {
            let mut s3 = stick.apply(&[st.s[0], st.s[1], st.s[2]], &[u, q]);
            s3[2] = self.relieve(s3[2]);
            st.s[..3].copy_from_slice(&s3);
            st.friction.dwell_s += h;
            if fp.model.has_slip_memory() {
                st.friction.excess_n =
                    friction::dwell_excess(fp, st.friction.excess_at_stick_n, st.friction.dwell_s);
            }
            let fa = area * s3[2] + f;
            if fa.abs() > self.static_level(st.friction.excess_n, st.s[idx::X]) {
                st.friction.stuck = false;
            }
            st.f_friction_n = fa;
            return;
        }
        let v0 = st.s[idx::V];
        let x0 = st.s[idx::X];
        let fa0 = area * st.s[idx::DP] + f;
        let sgn = if v0 != 0.0 { v0.signum() } else { fa0.signum() };
        let level = friction::slip_level(fp, &st.friction, v0) * fp.factor_at(x0);
        let ff = sgn * level;
        let mut s = slip.apply(&st.s, &[u, q, f - ff]);
        s[idx::DP] = self.relieve(s[idx::DP]);
        if fp.model.has_slip_memory() {
            st.friction.excess_n *= (-(s[idx::X] - x0).abs() / fp.slip_distance).exp();
        }
        let v1 = s[idx::V];
        if v1 * sgn <= 0.0 || v1.abs() < fp.capture_velocity {
            let fa1 = area * s[idx::DP] + f;
            if fa1.abs() <= self.static_level(st.friction.excess_n, s[idx::X]) {
                s[idx::V] = 0.0;
                st.friction.stuck = true;
                st.friction.dwell_s = 0.0;
                st.friction.excess_at_stick_n = st.friction.excess_n;
                st.s = s;
                st.f_friction_n = fa1;
                return;
            }
        }
        st.s = s;
        st.f_friction_n = ff;
    }

    fn advance_lugre(&self, st: &mut PlantState, u: f64, t0: f64, force: &Signal, flow: &Signal) {
        let fp = &self.friction;
        let Some(fine) = &self.fine else { return };
        let n = self.numerics.lugre_substeps;
        let h = self.ts / n as f64;
        let (s0, s1) = (fp.lugre_stiffness, fp.lugre_damping);
        for j in 0..n {
            let tm = t0 + (j as f64 + 0.5) * h;
            let v = st.s[idx::V];
            let g = friction::slip_level(fp, &st.friction, v) * fp.factor_at(st.s[idx::X]);
            let z = st.friction.bristle_m;
            // dz/dt = v − (σ0|v|/g)·z, solved exactly for v held over the substep
            let a = if g > 0.0 { s0 * v.abs() / g } else { 0.0 };
            let z1 = if a * h > 1e-12 {
                let zs = v / a;
                zs + (z - zs) * (-a * h).exp()
            } else {
                z + v * h
            };
            let ff = s0 * z1 + s1 * (z1 - z) / h;
            st.friction.bristle_m = z1;
            st.s = fine.apply(&st.s, &[u, flow.value(tm), force.value(tm) - ff]);
            st.s[idx::DP] = self.relieve(st.s[idx::DP]);
            st.f_friction_n = ff;
        }
        st.friction.stuck = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's plant: the fastest mode is the oil column's (≈ 296 rad/s, faster than the
    /// motor's 131.5 rad/s); a lighter load makes it faster, a softer oil slower.
    #[test]
    fn the_fastest_mode_is_the_oil_column() {
        let p = PlantParams::default();
        let b = FrictionParams::default().viscous;
        let w = fastest_mode_rad_s(&p, b);
        assert!((w - 296.4).abs() < 0.5, "{w}");
        let light = PlantParams {
            mass: p.mass / 2.0,
            ..p.clone()
        };
        assert!(fastest_mode_rad_s(&light, b) > w * 1.3);
        let soft = PlantParams {
            bulk_modulus: p.bulk_modulus / 4.0,
            ..p.clone()
        };
        assert!(fastest_mode_rad_s(&soft, b) < w * 0.6);
    }

    /// A stuck load under one command: a 40 s hold (long enough for the motor and the oil to
    /// reach a fixed point of the step, which the hold then jumps over) leaves bit for bit what
    /// the steps one by one leave, and so does a hold that ends before the fixed point.
    #[test]
    fn a_hold_over_its_fixed_point_is_bit_for_bit_the_steps() {
        let plant = Plant::new(
            &PlantParams::default(),
            &FrictionParams::default(),
            &Numerics::default(),
            1e-3,
        );
        // a command small enough that the leakage's equilibrium stays under breakaway
        let (u, f, q) = (1e-3, 0.0, 0.0);
        let mut start = plant.rest_state(1e-3);
        start.friction.stuck = true;
        for samples in [200, 40_000] {
            let (mut a, mut floor_a, mut peak_a) = (start, 0.0, 0.0);
            let taken = plant.hold_stuck(&mut a, (u, f, q), &mut floor_a, samples, &mut peak_a);
            assert_eq!(taken, samples, "the load stays stuck");
            let (mut b, mut floor_b, mut peak_b) = (start, 0.0, 0.0);
            let mut fixed_from = None;
            for k in 0..samples {
                peak_b = f64::max(peak_b, b.s[idx::DP].abs());
                let before = b.s;
                assert!(
                    plant.stay_stuck_lean(&mut b, u, f, q, &mut floor_b),
                    "step {k}"
                );
                if b.s.map(f64::to_bits) == before.map(f64::to_bits) {
                    fixed_from.get_or_insert(k);
                }
            }
            let bits = |st: &PlantState| {
                (
                    st.s.map(f64::to_bits),
                    st.friction.dwell_s.to_bits(),
                    st.f_friction_n.to_bits(),
                )
            };
            assert_eq!(bits(&a), bits(&b), "{samples} samples");
            assert_eq!(
                (floor_a.to_bits(), peak_a.to_bits()),
                (floor_b.to_bits(), peak_b.to_bits())
            );
            // the long hold passed a fixed point early on, the short one none
            match samples {
                200 => assert_eq!(fixed_from, None),
                _ => assert!(fixed_from.is_some_and(|k| k < 30_000), "{fixed_from:?}"),
            }
        }
    }

    /// A dwell-slip slide whose excess decays slowly is taken in whole samples with the
    /// mid-sample friction: over 50 ms of sliding it agrees with the default 0.1 ms substeps to
    /// nanometres, and with 1000 substeps per sample as well as they do; the excess it leaves
    /// agrees to 1 mN.
    #[test]
    fn whole_sample_dwell_slip_slide_matches_fine_substeps() {
        let params = PlantParams::default();
        let friction = FrictionParams::default();
        let fast = Plant::new(&params, &friction, &Numerics::default(), 1e-3);
        let fine = Plant::new(
            &params,
            &friction,
            &Numerics {
                substeps: 1000,
                whole_sample_slide: false,
                ..Numerics::default()
            },
            1e-3,
        );
        // sliding at 5 mm/s with the pressure that drives it, 10 N of excess left
        let mut a = fast.rest_state(0.0);
        a.friction.stuck = false;
        a.friction.excess_n = 10.0;
        a.s[idx::V] = 5e-3;
        a.s[idx::DP] = (friction.coulomb + 10.0 + friction.viscous * 5e-3) / params.area;
        let mut b = a;
        let (force, flow) = (Signal::constant(0.0), Signal::constant(0.0));
        let u = 5e-3 / (params.motor_num[1] * params.displacement / params.area);
        for k in 0..50 {
            let t = k as f64 * 1e-3;
            fast.advance(&mut a, u, t, &force, &flow);
            fine.advance(&mut b, u, t, &force, &flow);
        }
        // the 0.1 ms substeps, for scale
        let sub = Plant::new(
            &params,
            &friction,
            &Numerics {
                whole_sample_slide: false,
                ..Numerics::default()
            },
            1e-3,
        );
        let mut c = fast.rest_state(0.0);
        c.friction = b.friction;
        c.friction.excess_n = 10.0;
        c.s = [
            0.0,
            0.0,
            (friction.coulomb + 10.0 + friction.viscous * 5e-3) / params.area,
            5e-3,
            0.0,
        ];
        for k in 0..50 {
            sub.advance(&mut c, u, k as f64 * 1e-3, &force, &flow);
        }
        assert!(!a.friction.stuck && !b.friction.stuck && !c.friction.stuck);
        // ≈ 241 µm of slide: the whole-sample step is as close to the fine reference as the
        // default substeps are (both ≈ 8 nm, from holding friction over 0.1 ms) and within
        // 2 nm of the substeps
        let (whole, sub10, reference) = (a.s[idx::X], c.s[idx::X], b.s[idx::X]);
        assert!(
            (whole - reference).abs() <= 1.5 * (sub10 - reference).abs() + 1e-9,
            "whole {whole} substeps {sub10} fine {reference}"
        );
        assert!(
            (whole - sub10).abs() < 2e-9,
            "whole {whole} substeps {sub10}"
        );
        assert!((a.friction.excess_n - b.friction.excess_n).abs() < 1e-3);
        assert!(
            a.friction.excess_n < 10.0 * 0.5,
            "the excess decayed over ≈ 250 µm"
        );
    }
}
