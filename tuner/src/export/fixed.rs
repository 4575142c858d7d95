//! The integer-only step's Q format, chosen so nothing overflows.

use ehatune_sim::prelude::ControllerConfig;

use super::values::ExportValues;
pub use crate::runfolder::Fixed;

impl Fixed {
    /// Chooses the Q format so that no value or product overflows; errors say which would.
    pub fn new(v: &ExportValues) -> anyhow::Result<Self> {
        let f = &v.firmware;
        let max_gain = (f.kp_dac_per_count + f.switched_gain_dac_per_count)
            .max(f.kp_dac_per_count)
            .max(f.ki_dac_per_count_sample);
        // gains must fit in 31 bits: Q = min(24, 30 − bits of the integer part)
        let int_bits = (max_gain + 1.0).log2().ceil().max(0.0) as i64;
        let q = (30 - int_bits).min(24);
        if q < 8 {
            anyhow::bail!("fixed point: a gain of {max_gain:.1} DAC counts per encoder count leaves only {q} fractional bits (need ≥ 8); use a coarser --dac-scale");
        }
        let q = q as u32;
        let sc = |x: f64| (x * f64::from(1u32 << q)).round() as i64;
        let ki_q = sc(f.ki_dac_per_count_sample);
        if v.si.ki_v_per_m_s > 0.0 && ki_q == 0 {
            anyhow::bail!(
                "fixed point: the integral gain {} DAC counts per count·sample rounds to 0 in Q{q}",
                f.ki_dac_per_count_sample
            );
        }
        if f.blend_counts > 1e5 {
            anyhow::bail!(
                "fixed point: a blend of {} counts would overflow the weight computation",
                f.blend_counts
            );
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
