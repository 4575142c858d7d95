//! Friction between the load and its rails.
//!
//! Four models, chosen by `friction.model`:
//!
//! - `none`: only the viscous term B·ẋ (the paper's linear analysis).
//! - `stick-slip`: Karnopp stick (velocity held at zero while the applied force stays below the
//!   static level) with a Stribeck slip curve
//!   `F = sgn(v)·(F_c + (F_s − F_c)·exp(−(v/v_s)²))`.
//! - `dwell-slip` (default): Karnopp stick whose static level rises with dwell time and whose
//!   excess over Coulomb decays with slip *distance* (frictional memory in space). While stuck
//!   the excess is `D(t_d) = D_0 + (F_s∞ − F_c − D_0)·t_d/(t_d + γ)`; while sliding the friction
//!   is `F_c + D` and `dD/dx = −D/D_c`. A micrometre breakaway therefore sees no drop from
//!   static to kinetic friction, while a long move ends at the Coulomb level. This is the model
//!   that reproduced the section-7 experiments (see `docs/friction.md`).
//!
//! Calibration of the defaults (F_s∞ 29.4 N, F_c 11.3 N, γ 2.50 ms, D_c 276 µm; capture
//! 7.5 µm/s and B 760 N·s/m kept): the output of `ehatune tune experiments/paper/calibrate.toml`,
//! a robust fit in which each candidate is scored by the worst paper-table objective over a
//! central composite design of ±10 % on the four parameters (25 paper runs), rounded to three
//! digits. With it K_i = 500 is on target at 3.11 s (paper ≈ 3.5 s), K_i = 1000 and 1500 hunt
//! ±1 µm (periods 6.95 s and 5.68 s), NL-P is on target at 1.29 s (paper ≈ 1.5 s), P 585 ends
//! 2 counts off, 8 of 8 one-micrometre steps land, and 13 of the table's 14 rows pass at every
//! point of the 3⁴ grid at ±10 %. It started from the set found by an earlier independent study (F_c 11.5 N,
//! F_s∞ 20.5 N, γ 6 ms, D_c 150 µm), whose K_i = 500 reaches the target at 2.3 s. The hammer
//! row (≈ 1 s recovery) is reproduced by no set tried, as that study also found: see the
//! hammer study in the `ehatune paper` report.
//!
//! LuGre cannot match section 7 (`ehatune paper --set friction.model=lugre`): with the
//! bristle stiffness that keeps presliding under a micrometre (σ0 = 1e8 N/m), the load creeps
//! whenever the applied force lies between the Coulomb and static levels, so the integrator
//! never builds the lead that makes the K_i = 1000/1500 limit cycles (none appear). Its own
//! calibration (`ehatune tune experiments/paper/calibrate-lugre.toml`: F_s, F_c, v_s and
//! σ0 ≥ 5e7 N/m free) ends at F_s 28.4 N, F_c 6.7 N, v_s 1.1 mm/s, σ0 2.0e8 N/m (presliding
//! at stiction 0.14 µm) with 12 of 14 rows: no integral limit cycles at any set, and the hammer
//! row missed on the blow size (A·ΔP peaks 53-67 N, because the creeping load gives way more
//! under the same blow) although its recoveries, 0.53-0.66 s, are the closest to the paper's
//! ≈ 1 s of any model: the creep that kills the cycles is what slows the return. At 0.8 or
//! 1.2 × its friction levels most blows never recover (the reading keeps creeping ±1 count).
//! - `lugre`: the LuGre bristle model (presliding), integrated with its own fine step.
//!
//! The viscous term B·ẋ (`friction.viscous`, the paper's B = 760 N·s/m) is part of the linear
//! plant for every model. A rail segment can scale the Coulomb and static levels (a damaged
//! section of rail, the paper's section 6 example).
//!
//! References: Karnopp (1985), Armstrong-Hélouvry (1991) for dwell-time stiction, Ruina (1983)
//! for slip-distance memory, Canudas de Wit et al. (1995) for LuGre.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, SimError};

/// Which friction law acts on the load.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FrictionModel {
    /// Viscous only.
    None,
    /// Karnopp stick + Stribeck slip.
    StickSlip,
    /// Karnopp stick with dwell-time stiction and slip-distance memory.
    DwellSlip,
    /// LuGre bristle model.
    Lugre,
}

/// A segment of rail with different friction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RailSegment {
    /// Where the segment starts, m.
    pub start: f64,
    /// Where it ends, m (must exceed `start`).
    pub end: f64,
    /// Factor on the Coulomb and static levels inside the segment (2 = twice the friction).
    pub factor: f64,
}

/// Friction parameters. Fields a model does not use are ignored by it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionParams {
    /// The friction law. Default `dwell-slip`.
    pub model: FrictionModel,
    /// Viscous coefficient B, N·s/m. Default 760 (paper). Used by every model.
    pub viscous: f64,
    /// Coulomb (kinetic) level F_c, N. Default 11.3 (calibrated: see the module docs).
    pub coulomb: f64,
    /// Static level, N: F_s for `stick-slip` and `lugre`, the long-dwell limit F_s∞ for
    /// `dwell-slip`; at least `coulomb` (a scenario whose draws put it below takes it equal
    /// to `coulomb`). Default 29.4 (calibrated to the paper's section 7: see the module docs).
    #[serde(rename = "static")]
    pub static_level: f64,
    /// Stribeck velocity v_s, m/s (`stick-slip`, `lugre`). Default 1e-3.
    pub stribeck_velocity: f64,
    /// Dwell time constant γ, s (`dwell-slip`): half of the static excess is regained after
    /// this dwell. Default 2.5e-3 (calibrated).
    pub dwell_time: f64,
    /// Slip-weakening distance D_c, m (`dwell-slip`). Default 276e-6 (calibrated).
    pub slip_distance: f64,
    /// Stick-capture velocity, m/s: a sliding load slower than this whose applied force is
    /// below the static level sticks (`stick-slip`, `dwell-slip`). A sign change of the
    /// velocity within a step always counts as reaching zero. Default 7.5e-6.
    pub capture_velocity: f64,
    /// LuGre bristle stiffness σ0, N/m. Default 1e8: the deflection at stiction,
    /// F_s/σ0 ≈ 0.2 µm, stays well under the 1 µm encoder count.
    pub lugre_stiffness: f64,
    /// LuGre bristle damping σ1, N·s/m. Default 9e4 (≈ critical damping of the bristle
    /// spring with the 20 kg load, 2·√(σ0·M)).
    pub lugre_damping: f64,
    /// Optional rail segment with scaled friction.
    pub segment: Option<RailSegment>,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            model: FrictionModel::DwellSlip,
            viscous: 760.0,
            coulomb: 11.3,
            static_level: 29.4,
            stribeck_velocity: 1e-3,
            dwell_time: 2.5e-3,
            slip_distance: 276e-6,
            capture_velocity: 7.5e-6,
            lugre_stiffness: 1e8,
            lugre_damping: 9.0e4,
            segment: None,
        }
    }
}

/// What the plant's integrator needs to know of each model; the plant asks these questions
/// and never matches on the model itself, so a new model is added here.
impl FrictionModel {
    /// Viscous damping only: no stick phase, no Coulomb level.
    pub fn is_viscous_only(self) -> bool {
        self == FrictionModel::None
    }

    /// The model has a state that evolves within a sample (LuGre's bristles), so every
    /// sample is integrated in `numerics.lugre_substeps` fine substeps.
    pub fn needs_fine_substeps(self) -> bool {
        self == FrictionModel::Lugre
    }

    /// A stiction excess that builds while stuck and decays with slip distance (dwell-slip).
    pub fn has_slip_memory(self) -> bool {
        self == FrictionModel::DwellSlip
    }
}

impl FrictionParams {
    /// Whether the sliding friction level is constant (to within 1 mN) at velocity `v`, m/s,
    /// so a whole sample can be one exact step. Dwell-slip's decaying excess is taken at its
    /// mid-sample value by the caller.
    pub fn constant_while_sliding(&self, v: f64) -> bool {
        match self.model {
            FrictionModel::None | FrictionModel::DwellSlip => true,
            // Stribeck term (F_s − F_c)·exp(−(v/v_s)²) < 1 mN beyond 4 v_s for F_s − F_c < 8 kN
            FrictionModel::StickSlip => (v / self.stribeck_velocity).abs() > 4.0,
            FrictionModel::Lugre => false,
        }
    }

    /// The excess over Coulomb that a long dwell reaches, N.
    #[inline]
    pub fn full_excess(&self) -> f64 {
        (self.static_level - self.coulomb).max(0.0)
    }

    /// The force a stuck load must exceed to break away, N (before the rail factor), given
    /// the dwell-slip excess `excess_n`.
    pub fn breakaway_level(&self, excess_n: f64) -> f64 {
        match self.model {
            FrictionModel::DwellSlip => self.coulomb + excess_n,
            FrictionModel::StickSlip | FrictionModel::Lugre => self.static_level,
            FrictionModel::None => 0.0,
        }
    }

    /// Checks every value; errors name the key (`friction.<field>`).
    pub fn validate(&self) -> Result<(), SimError> {
        non_negative("friction.viscous", self.viscous)?;
        non_negative("friction.coulomb", self.coulomb)?;
        non_negative("friction.static", self.static_level)?;
        if self.model != FrictionModel::None && self.static_level < self.coulomb {
            return Err(SimError::invalid(
                "friction.static",
                self.static_level,
                format!("must be >= friction.coulomb ({})", self.coulomb),
            ));
        }
        positive("friction.stribeck_velocity", self.stribeck_velocity)?;
        positive("friction.dwell_time", self.dwell_time)?;
        positive("friction.slip_distance", self.slip_distance)?;
        non_negative("friction.capture_velocity", self.capture_velocity)?;
        positive("friction.lugre_stiffness", self.lugre_stiffness)?;
        non_negative("friction.lugre_damping", self.lugre_damping)?;
        if let Some(s) = &self.segment {
            crate::error::finite("friction.segment.start", s.start)?;
            crate::error::finite("friction.segment.end", s.end)?;
            if s.end <= s.start {
                return Err(SimError::invalid(
                    "friction.segment.end",
                    s.end,
                    format!("must exceed friction.segment.start ({})", s.start),
                ));
            }
            non_negative("friction.segment.factor", s.factor)?;
        }
        Ok(())
    }

    /// Factor on the friction levels at position `x_m`.
    #[inline]
    pub fn factor_at(&self, x_m: f64) -> f64 {
        match &self.segment {
            Some(s) if x_m >= s.start && x_m < s.end => s.factor,
            _ => 1.0,
        }
    }
}

/// The memory of the friction contact, advanced by the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionState {
    /// True while the load is stuck (velocity held at zero).
    pub stuck: bool,
    /// Dwell time since the load last stuck, s.
    pub dwell_s: f64,
    /// Static excess over Coulomb left at the last re-stick (D_0), N.
    pub excess_at_stick_n: f64,
    /// Current excess over Coulomb (D), N: grows while stuck, decays with slip distance.
    pub excess_n: f64,
    /// LuGre bristle deflection z, m.
    pub bristle_m: f64,
}

impl FrictionState {
    /// The state of a load that has rested long on its rails.
    pub fn at_rest(p: &FrictionParams) -> Self {
        let full = (p.static_level - p.coulomb).max(0.0);
        let stuck = matches!(p.model, FrictionModel::StickSlip | FrictionModel::DwellSlip);
        Self {
            stuck,
            dwell_s: 1e9,
            excess_at_stick_n: full,
            excess_n: full,
            bristle_m: 0.0,
        }
    }
}

/// Excess over Coulomb after dwelling `dwell_s` (dwell-slip law).
#[inline]
pub fn dwell_excess(p: &FrictionParams, d0: f64, dwell_s: f64) -> f64 {
    let full = p.full_excess();
    d0 + (full - d0) * dwell_s / (dwell_s + p.dwell_time)
}

/// Static (breakaway) level at the current state, N, before the rail factor.
#[inline]
pub fn static_level(p: &FrictionParams, s: &FrictionState) -> f64 {
    match p.model {
        FrictionModel::None => 0.0,
        FrictionModel::StickSlip | FrictionModel::Lugre => p.static_level,
        FrictionModel::DwellSlip => p.coulomb + s.excess_n,
    }
}

/// Magnitude of the sliding friction at velocity `v`, N, before the rail factor.
#[inline]
pub fn slip_level(p: &FrictionParams, s: &FrictionState, v: f64) -> f64 {
    match p.model {
        FrictionModel::None => 0.0,
        FrictionModel::StickSlip | FrictionModel::Lugre => {
            let r = v / p.stribeck_velocity;
            p.coulomb + (p.static_level - p.coulomb) * (-r * r).exp()
        }
        FrictionModel::DwellSlip => p.coulomb + s.excess_n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dwell_law_rises_from_d0_to_full_excess() {
        let p = FrictionParams::default();
        let full = p.static_level - p.coulomb;
        assert!((dwell_excess(&p, 1.0, 0.0) - 1.0).abs() < 1e-12);
        let half = dwell_excess(&p, 0.0, p.dwell_time);
        assert!((half - 0.5 * full).abs() < 1e-12);
        assert!((dwell_excess(&p, 0.0, 1e6) - full).abs() < 1e-6);
    }

    #[test]
    fn stribeck_curve_falls_from_static_to_coulomb() {
        let p = FrictionParams {
            model: FrictionModel::StickSlip,
            ..Default::default()
        };
        let s = FrictionState::at_rest(&p);
        assert!((slip_level(&p, &s, 0.0) - p.static_level).abs() < 1e-12);
        assert!((slip_level(&p, &s, 1.0) - p.coulomb).abs() < 1e-9);
    }

    #[test]
    fn segment_factor_applies_inside_only() {
        let p = FrictionParams {
            segment: Some(RailSegment {
                start: 0.01,
                end: 0.02,
                factor: 3.0,
            }),
            ..Default::default()
        };
        assert_eq!(p.factor_at(0.0), 1.0);
        assert_eq!(p.factor_at(0.015), 3.0);
        assert_eq!(p.factor_at(0.02), 1.0);
    }

    #[test]
    fn static_below_coulomb_is_rejected() {
        let p = FrictionParams {
            static_level: 5.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("friction.static"), "{e}");
    }
}
