//! The integer-only step's Q format, chosen so nothing overflows.

use ehatune_sim::prelude::ControllerConfig;

use super::values::ExportValues;
use crate::error::{Remedy, UsageError};
pub use crate::runfolder::Fixed;

/// Fewest fractional bits the Q format may have.
const MIN_Q: i64 = 8;

impl Fixed {
    /// Chooses the Q format so that no value or product overflows and no gain rounds to 0;
    /// the error (a usage error: the DAC scale is the user's) names the value and the range
    /// of `--dac-scale` that works.
    pub fn new(v: &ExportValues) -> Result<Self, UsageError> {
        let f = &v.firmware;
        let dac = v.si.dac_scale_v_per_count;
        let max_gain = (f.kp_dac_per_count + f.switched_gain_dac_per_count)
            .max(f.kp_dac_per_count)
            .max(f.ki_dac_per_count_sample);
        // gains must fit in 31 bits: Q = min(24, 30 − bits of the integer part)
        let int_bits = (max_gain + 1.0).log2().ceil().max(0.0) as i64;
        let q = (30 - int_bits).min(24);
        if q < MIN_Q {
            // the gain in DAC counts scales as 1/dac: it must stay below 2^(30 − MIN_Q) − 1
            let safe = dac * max_gain / ((1u64 << (30 - MIN_Q)) as f64 - 1.0);
            return Err(UsageError::with(
                format!(
                    "fixed point: a gain of {max_gain:.4e} DAC counts per encoder count leaves only {q} fractional bits (need ≥ {MIN_Q})"
                ),
                Remedy::DacScaleAtLeast {
                    v_per_count: safe,
                    now: dac,
                },
            ));
        }
        let q = q as u32;
        let one = f64::from(1u32 << q);
        let sc = |x: f64| (x * one).round() as i64;
        // a gain in DAC counts rounds to 0 below half of 2^-q; it scales as 1/dac
        let vanishes = |name: &str, si: f64, dac_units: f64| -> Result<i64, UsageError> {
            let x = sc(dac_units);
            if si > 0.0 && x == 0 {
                let safe = dac * dac_units * 2.0 * one;
                return Err(UsageError::with(
                    format!(
                        "fixed point: the {name} ({dac_units:.3e} DAC counts per encoder count) rounds to 0 in Q{q}"
                    ),
                    Remedy::DacScaleAtMost {
                        v_per_count: safe,
                        now: dac,
                    },
                ));
            }
            Ok(x)
        };
        vanishes("coarse gain", v.si.kp_v_per_m, f.kp_dac_per_count)?;
        vanishes(
            "switched gain",
            v.si.switched_gain_v_per_m,
            f.switched_gain_dac_per_count,
        )?;
        let ki_q = vanishes(
            "integral gain per sample",
            v.si.ki_v_per_m_s,
            f.ki_dac_per_count_sample,
        )?;
        if f.blend_counts > 1e5 {
            return Err(UsageError::new(format!(
                "fixed point: a blend of {} counts would overflow the weight computation (at most 1e5 counts)",
                f.blend_counts
            )));
        }
        let limit = match (v.si.anti_windup_v, v.si.ki_v_per_m_s > 0.0) {
            (Some(aw), true) => (aw
                / (v.si.ki_v_per_m_s * v.si.sample_time_s * v.si.encoder_resolution_m))
                .floor() as i64,
            _ => 1i64 << 40,
        };
        Ok(Self {
            q,
            kp_q: sc(f.kp_dac_per_count),
            ks_q: sc(f.switched_gain_dac_per_count),
            ki_q,
            switch_threshold_counts_q: sc(v.si.switch_threshold_m / v.si.encoder_resolution_m),
            blend_counts_q: sc(f.blend_counts),
            integral_limit_counts: limit,
        })
    }

    /// The SI controller whose gains are what the Q format holds (for the re-simulation).
    pub fn as_controller(&self, v: &ExportValues) -> ControllerConfig {
        let s = &v.si;
        let back = |x: i64| {
            x as f64 / f64::from(1u32 << self.q) * s.dac_scale_v_per_count / s.encoder_resolution_m
        };
        ControllerConfig {
            kp: back(self.kp_q),
            switched_gain: back(self.ks_q),
            ki: back(self.ki_q) / s.sample_time_s,
            ..v.controller()
        }
    }
}
