//! `export_check.json`: what rounding the exported controller to the firmware's
//! representations changed on the run's scenarios.

use serde::{Deserialize, Serialize};

/// `export_check.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportCheck {
    /// The exported row of evaluations.csv.
    pub candidate: usize,
    /// One check per representation (float32, then the Q format).
    pub checks: Vec<Check>,
    /// The fixed-point format, when generated.
    pub fixed_point: Option<Fixed>,
    /// The firmware's command range against the plant's.
    #[serde(default)]
    pub command_range: Option<CommandRange>,
}

/// The command range the firmware clamps to, against the plant's voltage limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandRange {
    /// The firmware's limit, DAC counts (±).
    pub firmware_dac_counts: i64,
    /// The same in volts: counts × the DAC scale.
    pub firmware_v: f64,
    /// The plant's voltage limit the tune simulated (±`plant.u_max`), V.
    pub plant_v: f64,
    /// One DAC count, V.
    pub dac_scale_v_per_count: f64,
    /// The DAC's largest count (±), from `[export] dac_bits`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dac_max_counts: Option<i64>,
    /// Where the command range, the plant's and the DAC's disagree by more than one count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// One metric before and after rounding.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// Metric.
    pub metric: String,
    /// As tuned.
    pub tuned: f64,
    /// As the firmware holds it.
    pub exported: f64,
}

/// The quantisation check of one representation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// `float32` or `Q<n>`.
    pub representation: String,
    /// Metrics, constraints or threshold counts that changed by more than 1e-6 relative.
    pub changes: Vec<Change>,
    /// Metrics that differ only by rounding noise (≤ 1e-6 relative).
    pub negligible: usize,
}

/// The fixed-point representation: Q format and the integer constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fixed {
    /// Fractional bits.
    pub q: u32,
    /// Coarse gain, Q.
    pub kp_q: i64,
    /// Switched gain, Q.
    pub ks_q: i64,
    /// Integral gain per sample, Q.
    pub ki_q: i64,
    /// Switch threshold in counts, Q.
    pub switch_threshold_counts_q: i64,
    /// Blend width in counts, Q.
    pub blend_counts_q: i64,
    /// Integrator limit, counts·samples.
    pub integral_limit_counts: i64,
}
