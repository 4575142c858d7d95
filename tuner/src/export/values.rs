//! The exported values: the controller in SI and in firmware units, with a checksum.

use ehatune_sim::prelude::{ControllerConfig, ControllerKind, Threshold};
use serde::{Deserialize, Serialize};

/// Schema version of the exported values.
pub const SCHEMA_VERSION: u32 = 1;

/// The controller in SI units (what ehatune simulated).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiValues {
    /// Coarse gain, V/m.
    pub kp_v_per_m: f64,
    /// Switched gain added inside the switch threshold, V/m.
    pub switched_gain_v_per_m: f64,
    /// Switch threshold (|e| below it), m.
    pub switch_threshold_m: f64,
    /// Hysteresis on leaving the switched region, m.
    pub hysteresis_m: f64,
    /// Blend width, m.
    pub blend_m: f64,
    /// Integral gain, V/(m·s).
    pub ki_v_per_m_s: f64,
    /// Integrator gate (|e| below it), m.
    pub integral_threshold_m: f64,
    /// Anti-windup limit on |ki·I|, V (absent = none).
    pub anti_windup_v: Option<f64>,
    /// Output saturation, V.
    pub u_max_v: f64,
    /// Sample time, s.
    pub sample_time_s: f64,
    /// Computation delay, samples.
    pub delay_samples: u32,
    /// Encoder resolution, m per count.
    pub encoder_resolution_m: f64,
    /// DAC scale, V per DAC count.
    pub dac_scale_v_per_count: f64,
}

/// The controller in firmware units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirmwareValues {
    /// Coarse gain, DAC counts per encoder count.
    pub kp_dac_per_count: f64,
    /// Switched gain, DAC counts per encoder count.
    pub switched_gain_dac_per_count: f64,
    /// The switched gain acts while |e| ≤ this many counts.
    pub switch_max_counts: i64,
    /// With hysteresis, it stays on while |e| ≤ this many counts.
    pub leave_max_counts: i64,
    /// Blend width, counts.
    pub blend_counts: f64,
    /// The integrator integrates while |e| ≤ this many counts.
    pub integral_max_counts: i64,
    /// Integral gain per sample, DAC counts per (count · sample).
    pub ki_dac_per_count_sample: f64,
    /// Output saturation, DAC counts.
    pub u_max_dac: i64,
}

/// Everything an export carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportValues {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Experiment name.
    pub experiment: String,
    /// SHA-256 of the resolved experiment.
    pub experiment_sha256: String,
    /// Run folder name.
    pub run_id: String,
    /// Row of evaluations.csv.
    pub candidate: usize,
    /// SI values.
    pub si: SiValues,
    /// Firmware-unit values.
    pub firmware: FirmwareValues,
    /// The margins these gains were verified to have (absent in exports before they were
    /// recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margins: Option<ExportMargins>,
    /// FNV-1a 64 of the JSON of `si`, `firmware` and `margins` (when present), hex.
    pub checksum: String,
}

/// The margins of the exported controller: the worst over its schedule's regions and the
/// experiment's uncertain plant, under its margin model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportMargins {
    /// `continuous` or `sampled`.
    pub margin_model: String,
    /// Smallest gain margin, dB (`None`: infinite).
    pub min_gain_margin_db: Option<f64>,
    /// The plant where it occurs (empty: the nominal plant).
    pub min_gain_margin_at: std::collections::BTreeMap<String, f64>,
    /// Smallest phase margin, degrees.
    pub min_phase_margin_deg: Option<f64>,
    /// The plant where it occurs.
    pub min_phase_margin_at: std::collections::BTreeMap<String, f64>,
    /// The constraint on the gain margin, dB.
    pub required_gain_margin_db: f64,
    /// The constraint on the phase margin, degrees.
    pub required_phase_margin_deg: f64,
    /// Smallest symmetric disk gain margin, dB (`None`: infinite).
    #[serde(default)]
    pub min_disk_gain_margin_db: Option<f64>,
    /// Smallest symmetric disk phase margin, degrees.
    #[serde(default)]
    pub min_disk_phase_margin_deg: Option<f64>,
    /// Whether the closed loop is stable at every region and plant evaluated.
    #[serde(default)]
    pub stable: Option<bool>,
}

fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl ExportValues {
    /// The values of a controller for an encoder of `res` m and a DAC of `dac` V per count.
    pub fn new(c: &ControllerConfig, u_max: f64, res: f64, dac: f64) -> Self {
        let sc = c.as_scheduled();
        let counts = |m: f64| Threshold::new(m, res).max_counts.unwrap_or(i64::MAX);
        let si = SiValues {
            kp_v_per_m: sc.kp,
            switched_gain_v_per_m: sc.switched_gain,
            switch_threshold_m: sc.switch_threshold,
            hysteresis_m: sc.hysteresis,
            blend_m: sc.blend,
            ki_v_per_m_s: sc.ki,
            integral_threshold_m: sc.integral_threshold,
            anti_windup_v: sc.anti_windup,
            u_max_v: u_max,
            sample_time_s: sc.sample_time,
            delay_samples: sc.delay_samples,
            encoder_resolution_m: res,
            dac_scale_v_per_count: dac,
        };
        let firmware = FirmwareValues {
            kp_dac_per_count: sc.kp * res / dac,
            switched_gain_dac_per_count: sc.switched_gain * res / dac,
            switch_max_counts: counts(sc.switch_threshold),
            leave_max_counts: counts(sc.switch_threshold + sc.hysteresis),
            blend_counts: sc.blend / res,
            integral_max_counts: counts(sc.integral_threshold),
            ki_dac_per_count_sample: sc.ki * sc.sample_time * res / dac,
            u_max_dac: (u_max / dac).floor() as i64,
        };
        let mut v = Self {
            schema_version: SCHEMA_VERSION,
            experiment: String::new(),
            experiment_sha256: String::new(),
            run_id: String::new(),
            candidate: 0,
            si,
            firmware,
            margins: None,
            checksum: String::new(),
        };
        v.checksum = v.compute_checksum();
        v
    }

    /// The checksum of the current values.
    pub fn compute_checksum(&self) -> String {
        let mut text = format!(
            "{}{}",
            serde_json::to_string(&self.si).unwrap_or_default(),
            serde_json::to_string(&self.firmware).unwrap_or_default()
        );
        if let Some(m) = &self.margins {
            text += &serde_json::to_string(m).unwrap_or_default();
        }
        format!("{:016x}", fnv1a64(text.as_bytes()))
    }

    /// Whether the checksum matches the values.
    pub fn verify(&self) -> bool {
        self.checksum == self.compute_checksum()
    }

    /// The controller these values describe (the scheduled family).
    pub fn controller(&self) -> ControllerConfig {
        let s = &self.si;
        ControllerConfig {
            kind: ControllerKind::Scheduled,
            kp: s.kp_v_per_m,
            ki: s.ki_v_per_m_s,
            switched_gain: s.switched_gain_v_per_m,
            switch_threshold: s.switch_threshold_m,
            integral_threshold: s.integral_threshold_m,
            hysteresis: s.hysteresis_m,
            blend: s.blend_m,
            anti_windup: s.anti_windup_v,
            sample_time: s.sample_time_s,
            delay_samples: s.delay_samples,
            // the firmware writes its command as computed; the rig's DAC and drive are the plant's
            dac_resolution_v: None,
            max_pump_speed_rad_s: None,
        }
    }
}
