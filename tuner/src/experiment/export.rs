//! The experiment's `[export]` table: the rig's DAC, which sets the firmware's scaling.

use ehatune_sim::prelude::SimError;
use serde::{Deserialize, Serialize};

/// The DAC the firmware writes the command to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ExportConfig {
    /// Resolution of the (signed) DAC, bits: it spans ±(2^(bits−1) − 1) counts. Default 16.
    pub dac_bits: u32,
    /// The voltage at the DAC's full scale (±), V. Default: the plant's `u_max`.
    pub dac_full_scale_v: Option<f64>,
}

impl Default for ExportConfig {
    fn default() -> Self {
        Self {
            dac_bits: 16,
            dac_full_scale_v: None,
        }
    }
}

impl ExportConfig {
    /// True when nothing is set (the table is then left out of a resolved experiment).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks the values; errors name `export.<field>`.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(8..=32).contains(&self.dac_bits) {
            return Err(SimError::invalid(
                "export.dac_bits",
                self.dac_bits,
                "must be 8 to 32 bits",
            ));
        }
        if let Some(v) = self.dac_full_scale_v {
            if !(v.is_finite() && v > 0.0 && v <= 1e3) {
                return Err(SimError::invalid(
                    "export.dac_full_scale_v",
                    v,
                    "must be a voltage in (0, 1000] V",
                ));
            }
        }
        Ok(())
    }

    /// The largest count of the DAC (±).
    pub fn dac_max_counts(&self) -> i64 {
        (1i64 << (self.dac_bits - 1)) - 1
    }

    /// Volts per DAC count: the full scale (default `u_max_v`) over the largest count.
    pub fn dac_scale_v_per_count(&self, u_max_v: f64) -> f64 {
        self.dac_full_scale_v.unwrap_or(u_max_v) / self.dac_max_counts() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scale_puts_the_plants_limit_at_full_scale() {
        let e = ExportConfig::default();
        assert_eq!(e.dac_max_counts(), 32767);
        assert_eq!((5.0 / e.dac_scale_v_per_count(5.0)).round(), 32767.0);
        assert_eq!(e.dac_scale_v_per_count(10.0), 10.0 / 32767.0);
    }

    #[test]
    fn bad_bits_and_voltages_are_named() {
        for bad in [
            ExportConfig {
                dac_bits: 4,
                ..Default::default()
            },
            ExportConfig {
                dac_bits: 40,
                ..Default::default()
            },
            ExportConfig {
                dac_full_scale_v: Some(0.0),
                ..Default::default()
            },
            ExportConfig {
                dac_full_scale_v: Some(f64::NAN),
                ..Default::default()
            },
        ] {
            let e = bad.validate().expect_err("refused").to_string();
            assert!(e.contains("export."), "{e}");
        }
    }
}
