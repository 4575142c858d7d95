//! `ehatune export RUN_DIR`: the best (or any) candidate as firmware configuration.
//!
//! Every gain and threshold goes out in SI units and in firmware units (thresholds in encoder
//! counts, gains in DAC counts per encoder count for a DAC of `dac_scale` V per count), with the
//! sample time, saturation, anti-windup limit, a schema version, the experiment's hash, the run
//! id and a checksum of the values. `--format c` writes `ehatune_controller.h` (a `const`
//! struct and `#define`s) and `ehatune_controller.c` (init/step/reset, float or double by
//! macro, optionally an integer-only fixed-point step). Before writing, the values are rounded
//! to what the firmware holds (float32, and the Q format for fixed point) and the run's
//! scenario set is re-simulated with them; any metric or constraint that changes is reported
//! and saved in `export_check.json`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use ehatune_sim::prelude::{ControllerConfig, ControllerKind, Threshold};
use serde::{Deserialize, Serialize};

use crate::eval::{evaluate_many, CandidateResult};
use crate::report::load_run;
use crate::scenarios::draw_set;
use crate::search::SearchSpace;

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// C99 header and source.
    C,
    /// JSON.
    Json,
    /// TOML.
    Toml,
}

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
    /// FNV-1a 64 of the JSON of `si` and `firmware`, hex.
    pub checksum: String,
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
            checksum: String::new(),
        };
        v.checksum = v.compute_checksum();
        v
    }

    fn compute_checksum(&self) -> String {
        let text = format!(
            "{}{}",
            serde_json::to_string(&self.si).unwrap_or_default(),
            serde_json::to_string(&self.firmware).unwrap_or_default()
        );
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
        }
    }
}

/// The fixed-point representation: Q format and the integer constants.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

/// C literal of a double that parses back to exactly the same value.
fn lit(x: f64) -> String {
    if x.is_infinite() {
        if x > 0.0 {
            "HUGE_VAL".into()
        } else {
            "(-HUGE_VAL)".into()
        }
    } else {
        format!("{x:?}")
    }
}

/// `ehatune_controller.h`.
pub fn header(v: &ExportValues, fixed: Option<&Fixed>) -> String {
    let s = &v.si;
    let f = &v.firmware;
    let lim = match s.anti_windup_v {
        Some(a) if s.ki_v_per_m_s > 0.0 => a / s.ki_v_per_m_s,
        _ => f64::INFINITY,
    };
    let mut h = format!(
        r#"/* ehatune_controller.h: gain-scheduled EHA position controller exported by ehatune.
 * Experiment "{exp}" (sha256 {sha}), run "{run}", candidate {cand}, schema {schema}.
 * Checksum of the values (FNV-1a 64 over their JSON): {sum}.
 *
 *   u = (kp + switched_gain·w(e))·e + ki·I,   saturated to ±u_max
 *   w = 1 while |e| <= SWITCH_MAX_COUNTS (off again beyond LEAVE_MAX_COUNTS; or a linear
 *       blend over BLEND), I += T_s·e while |e| <= INTEGRAL_MAX_COUNTS, |ki·I| <= anti-windup.
 * Call ehatune_step() once per sample (T_s = {ts} s) with the encoder reading and the target,
 * in counts; apply the output {delay}.
 */
#ifndef EHATUNE_CONTROLLER_H
#define EHATUNE_CONTROLLER_H

#include <math.h>
#include <stdint.h>

#ifdef EHATUNE_USE_FLOAT
typedef float ehatune_real_t;
#else
typedef double ehatune_real_t;
#endif

#define EHATUNE_SCHEMA_VERSION {schema}
#define EHATUNE_CHECKSUM "{sum}"
#define EHATUNE_EXPERIMENT_SHA256 "{sha}"
#define EHATUNE_DELAY_SAMPLES {ds}

/* SI units */
#define EHATUNE_KP_V_PER_M {kp}
#define EHATUNE_SWITCHED_GAIN_V_PER_M {ks}
#define EHATUNE_SWITCH_THRESHOLD_M {st}
#define EHATUNE_HYSTERESIS_M {hy}
#define EHATUNE_BLEND_M {bl}
#define EHATUNE_KI_V_PER_M_S {ki}
#define EHATUNE_INTEGRAL_THRESHOLD_M {it}
#define EHATUNE_INTEGRAL_LIMIT_M_S {lim}
#define EHATUNE_U_MAX_V {umax}
#define EHATUNE_SAMPLE_TIME_S {ts}
#define EHATUNE_ENCODER_RESOLUTION_M {res}
#define EHATUNE_DAC_SCALE_V_PER_COUNT {dac}

/* firmware units: encoder counts, DAC counts */
#define EHATUNE_KP_DAC_PER_COUNT {kpd}
#define EHATUNE_SWITCHED_GAIN_DAC_PER_COUNT {ksd}
#define EHATUNE_SWITCH_MAX_COUNTS {smc}L
#define EHATUNE_LEAVE_MAX_COUNTS {lmc}L
#define EHATUNE_BLEND_COUNTS {blc}
#define EHATUNE_INTEGRAL_MAX_COUNTS {imc}L
#define EHATUNE_KI_DAC_PER_COUNT_SAMPLE {kid}
#define EHATUNE_U_MAX_DAC {umd}L

typedef struct {{
    ehatune_real_t kp_v_per_m, switched_gain_v_per_m, switch_threshold_m, blend_m;
    ehatune_real_t ki_v_per_m_s, integral_limit_m_s, sample_time_s, resolution_m;
    ehatune_real_t u_max_v, dac_scale_v_per_count;
    long switch_max_counts, leave_max_counts, integral_max_counts;
}} ehatune_params_t;

static const ehatune_params_t EHATUNE_PARAMS = {{
    {kp}, {ks}, {st}, {bl},
    {ki}, {lim}, {ts}, {res},
    {umax}, {dac},
    {smc}L, {lmc}L, {imc}L,
}};
"#,
        exp = v.experiment,
        sha = v.experiment_sha256,
        run = v.run_id,
        cand = v.candidate,
        schema = v.schema_version,
        sum = v.checksum,
        ts = lit(s.sample_time_s),
        delay = if s.delay_samples == 1 {
            "from the next sample on (one-sample delay)"
        } else {
            "at once, held until the next sample"
        },
        ds = s.delay_samples,
        kp = lit(s.kp_v_per_m),
        ks = lit(s.switched_gain_v_per_m),
        st = lit(s.switch_threshold_m),
        hy = lit(s.hysteresis_m),
        bl = lit(s.blend_m),
        ki = lit(s.ki_v_per_m_s),
        it = lit(s.integral_threshold_m),
        lim = lit(lim),
        umax = lit(s.u_max_v),
        res = lit(s.encoder_resolution_m),
        dac = lit(s.dac_scale_v_per_count),
        kpd = lit(f.kp_dac_per_count),
        ksd = lit(f.switched_gain_dac_per_count),
        smc = f.switch_max_counts,
        lmc = f.leave_max_counts,
        blc = lit(f.blend_counts),
        imc = f.integral_max_counts,
        kid = lit(f.ki_dac_per_count_sample),
        umd = f.u_max_dac,
    );
    match fixed {
        Some(x) => {
            h.push_str(&format!(
                "\n/* fixed point: Q{q} */\n#define EHATUNE_HAS_FIXED 1\n#define EHATUNE_Q {q}\n#define EHATUNE_ONE_Q ((int64_t)1 << EHATUNE_Q)\n#define EHATUNE_KP_Q ((int64_t){kp})\n#define EHATUNE_KS_Q ((int64_t){ks})\n#define EHATUNE_KI_Q ((int64_t){ki})\n#define EHATUNE_SWITCH_THRESHOLD_COUNTS_Q ((int64_t){st})\n#define EHATUNE_BLEND_COUNTS_Q ((int64_t){bl})\n#define EHATUNE_INTEGRAL_LIMIT_COUNTS ((int64_t){il})\n#define EHATUNE_HAS_BLEND {hb}\n",
                q = x.q,
                kp = x.kp_q,
                ks = x.ks_q,
                ki = x.ki_q,
                st = x.switch_threshold_counts_q,
                bl = x.blend_counts_q,
                il = x.integral_limit_counts,
                hb = i32::from(x.blend_counts_q > 0)
            ));
        }
        None => h.push_str("\n#define EHATUNE_HAS_FIXED 0\n"),
    }
    h.push_str(
        r#"
typedef struct {
    int fine;
    ehatune_real_t integral;
#if EHATUNE_HAS_FIXED
    int64_t integral_counts;
#endif
} ehatune_state_t;

void ehatune_init(ehatune_state_t *s);
void ehatune_reset(ehatune_state_t *s);
/* Motor voltage for this sample, V. */
ehatune_real_t ehatune_step(ehatune_state_t *s, long measured_counts, long target_counts);
/* The same in DAC counts (rounded to nearest). */
long ehatune_step_dac(ehatune_state_t *s, long measured_counts, long target_counts);
#if EHATUNE_HAS_FIXED
/* Integer-only step, DAC counts. */
long ehatune_step_fixed(ehatune_state_t *s, long measured_counts, long target_counts);
#endif

#endif /* EHATUNE_CONTROLLER_H */
"#,
    );
    h
}

/// `ehatune_controller.c`.
pub fn source(v: &ExportValues, fixed: Option<&Fixed>) -> String {
    include_str!("export/controller.c.in")
        .replace("@EXPERIMENT@", &v.experiment)
        .replace("@RUN@", &v.run_id)
        .replace("@CHECKSUM@", &v.checksum)
        .replace(
            "@Q@",
            &fixed.map(|f| f.q.to_string()).unwrap_or_else(|| "n".into()),
        )
}

/// Options of `export`.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// Format.
    pub format: Format,
    /// Output file (json, toml) or folder (c); default RUN_DIR/firmware/.
    pub out: Option<PathBuf>,
    /// A row of evaluations.csv instead of the best.
    pub candidate: Option<usize>,
    /// DAC scale, V per count.
    pub dac_scale: f64,
    /// Also generate the fixed-point step.
    pub fixed_point: bool,
    /// Export even if the candidate violates the constraints.
    pub force: bool,
}

/// One metric before and after rounding.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Change {
    /// Metric.
    pub metric: String,
    /// As tuned.
    pub tuned: f64,
    /// As the firmware holds it.
    pub exported: f64,
}

/// The quantisation check of one representation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// `float32` or `Q<n>`.
    pub representation: String,
    /// Metrics, constraints or threshold counts that changed by more than 1e-6 relative.
    pub changes: Vec<Change>,
    /// Metrics that differ only by rounding noise (≤ 1e-6 relative).
    pub negligible: usize,
}

fn compare(name: &str, a: &CandidateResult, b: &CandidateResult, res: f64) -> Check {
    let mut changes = vec![];
    let mut negligible = 0;
    let mut push = |m: &str, x: f64, y: f64| {
        if x.to_bits() != y.to_bits() {
            if (x - y).abs() <= 1e-6 * x.abs().max(y.abs()) {
                negligible += 1;
            } else {
                changes.push(Change {
                    metric: m.into(),
                    tuned: x,
                    exported: y,
                });
            }
        }
    };
    let counts = |m: f64| Threshold::new(m, res).max_counts.unwrap_or(i64::MAX) as f64;
    let (p, q) = (&a.controller, &b.controller);
    push(
        "switch threshold (counts)",
        counts(p.switch_threshold),
        counts(q.switch_threshold),
    );
    push(
        "leave threshold (counts)",
        counts(p.switch_threshold + p.hysteresis),
        counts(q.switch_threshold + q.hysteresis),
    );
    push(
        "integral threshold (counts)",
        counts(p.integral_threshold),
        counts(q.integral_threshold),
    );
    push("objective", a.score.objective, b.score.objective);
    push(
        "feasible",
        f64::from(u8::from(a.score.feasible)),
        f64::from(u8::from(b.score.feasible)),
    );
    push(
        "limit_cycle_rate",
        a.aggregate.limit_cycle_rate,
        b.aggregate.limit_cycle_rate,
    );
    push(
        "unsettled_rate",
        a.aggregate.unsettled_rate,
        b.aggregate.unsettled_rate,
    );
    for (k, s) in &a.aggregate.metrics {
        if let Some(t) = b.aggregate.metrics.get(k) {
            push(&format!("{k} (mean)"), s.mean, t.mean);
            push(&format!("{k} (worst)"), s.worst, t.worst);
        }
    }
    Check {
        representation: name.into(),
        changes,
        negligible,
    }
}

/// What `export` did.
#[derive(Debug, Clone)]
pub struct ExportOutcome {
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The values.
    pub values: ExportValues,
    /// Quantisation checks.
    pub checks: Vec<Check>,
}

/// Exports a run's best (or `candidate`) controller.
pub fn export(dir: &Path, o: &ExportOptions) -> anyhow::Result<ExportOutcome> {
    let data = load_run(dir)?;
    let exp = &data.exp;
    if exp.config.calibration.is_some() {
        return Err(crate::error::UsageError::new(format!(
            "{} is a friction calibration run: it has no controller to export",
            dir.display()
        ))
        .into());
    }
    let c = &exp.config;
    let res = c.encoder.resolution;
    if res <= 0.0 {
        return Err(crate::error::UsageError::new(
            "export needs a quantising encoder (encoder.resolution > 0): firmware works in counts",
        )
        .into());
    }
    if !(o.dac_scale.is_finite() && o.dac_scale > 0.0) {
        return Err(crate::error::UsageError::new(format!(
            "--dac-scale {}: must be a finite number of volts per DAC count > 0",
            o.dac_scale
        ))
        .into());
    }
    let (index, ctrl) = match o.candidate {
        None => (
            data.best["index"].as_u64().unwrap_or(0) as usize,
            data.controller.clone(),
        ),
        Some(n) => {
            let path = dir.join("evaluations.csv");
            let mut r = csv::Reader::from_path(&path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            let header: Vec<String> = r.headers()?.iter().map(String::from).collect();
            let row = r.records().nth(n).ok_or_else(|| {
                crate::error::UsageError::new(format!(
                    "--candidate {n}: {} has fewer rows",
                    path.display()
                ))
            })??;
            let space = SearchSpace::new(&c.search, &c.controller);
            let values: Vec<f64> = space
                .names
                .iter()
                .map(|name| {
                    let i = header
                        .iter()
                        .position(|h| h == name)
                        .ok_or_else(|| anyhow::anyhow!("{}: no column {name}", path.display()))?;
                    row[i]
                        .parse::<f64>()
                        .with_context(|| format!("{}: row {n}, {name}", path.display()))
                })
                .collect::<anyhow::Result<_>>()?;
            (n, space.controller(&values))
        }
    };
    let scenarios = draw_set(
        exp,
        data.manifest["seed"].as_u64().unwrap_or(c.seed),
        c.scenarios.count,
    )?;
    let mut v = ExportValues::new(&ctrl, c.plant.u_max, res, o.dac_scale);
    v.experiment = exp.name.clone();
    v.experiment_sha256 = data.manifest["experiment_sha256"]
        .as_str()
        .unwrap_or("")
        .to_owned();
    v.run_id = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    v.candidate = index;
    v.checksum = v.compute_checksum();
    let fixed = if o.fixed_point {
        Some(Fixed::new(&v)?)
    } else {
        None
    };
    let f32c = |x: f64| x as f32 as f64;
    let c32 = ControllerConfig {
        kp: f32c(ctrl.kp),
        ki: f32c(ctrl.ki),
        switched_gain: f32c(ctrl.switched_gain),
        switch_threshold: f32c(ctrl.switch_threshold),
        integral_threshold: f32c(ctrl.integral_threshold),
        hysteresis: f32c(ctrl.hysteresis),
        blend: f32c(ctrl.blend),
        anti_windup: ctrl.anti_windup.map(f32c),
        ..ctrl.clone()
    };
    let mut ctrls = vec![ctrl.clone(), c32];
    if let Some(x) = &fixed {
        ctrls.push(x.as_controller(&v));
    }
    let results = evaluate_many(exp, &ctrls, &scenarios);
    if !results[0].score.feasible && !o.force {
        let viol = &results[0].score.violations;
        let mut why = vec![];
        if viol.gain_margin_db > 0.0 {
            why.push(format!(
                "gain margin {:.2} dB short of {} dB",
                viol.gain_margin_db, c.analysis.min_gain_margin_db
            ));
        }
        if viol.phase_margin_deg > 0.0 {
            why.push(format!(
                "phase margin {:.2}° short of {}°",
                viol.phase_margin_deg, c.analysis.min_phase_margin_deg
            ));
        }
        if viol.saturation_fraction > 0.0 {
            why.push(format!(
                "saturated {:.3} of the time over the limit",
                viol.saturation_fraction
            ));
        }
        if viol.peak_dp > 0.0 {
            why.push(format!(
                "peak pressure {:.1} % over the limit",
                viol.peak_dp * 100.0
            ));
        }
        return Err(crate::error::UsageError::new(format!(
            "candidate {index} violates the constraints ({}); pass --force to export it anyway",
            why.join(", ")
        ))
        .into());
    }
    let mut checks = vec![compare("float32", &results[0], &results[1], res)];
    if let Some(x) = &fixed {
        checks.push(compare(&format!("Q{}", x.q), &results[0], &results[2], res));
    }
    let fw = dir.join("firmware");
    let mut files = vec![];
    match o.format {
        Format::C => {
            let out = o.out.clone().unwrap_or(fw);
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create {}", out.display()))?;
            let h = out.join("ehatune_controller.h");
            let s = out.join("ehatune_controller.c");
            std::fs::write(&h, header(&v, fixed.as_ref()))
                .with_context(|| format!("cannot write {}", h.display()))?;
            std::fs::write(&s, source(&v, fixed.as_ref()))
                .with_context(|| format!("cannot write {}", s.display()))?;
            files.extend([h, s]);
        }
        Format::Json | Format::Toml => {
            let ext = if o.format == Format::Json {
                "json"
            } else {
                "toml"
            };
            let out = o
                .out
                .clone()
                .unwrap_or_else(|| fw.join(format!("controller.{ext}")));
            if let Some(p) = out.parent() {
                std::fs::create_dir_all(p)
                    .with_context(|| format!("cannot create {}", p.display()))?;
            }
            let text = if o.format == Format::Json {
                serde_json::to_string_pretty(&v)? + "\n"
            } else {
                toml::to_string(&v)?
            };
            std::fs::write(&out, text)
                .with_context(|| format!("cannot write {}", out.display()))?;
            files.push(out);
        }
    }
    let check_path = dir.join("export_check.json");
    std::fs::write(
        &check_path,
        serde_json::to_string_pretty(
            &serde_json::json!({ "candidate": index, "checks": checks, "fixed_point": fixed }),
        )? + "\n",
    )
    .with_context(|| format!("cannot write {}", check_path.display()))?;
    Ok(ExportOutcome {
        files,
        values: v,
        checks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_gives_the_same_controller() {
        let c = ControllerConfig {
            kind: ControllerKind::Scheduled,
            kp: 1234.567,
            ki: 987.6,
            anti_windup: Some(0.75),
            hysteresis: 1.5e-6,
            ..Default::default()
        };
        let v = ExportValues::new(&c, 10.0, 1e-6, 10.0 / 32767.0);
        let back: ExportValues = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
        assert!(back.verify());
        assert_eq!(back.controller(), c);
        let mut tampered = back.clone();
        tampered.si.kp_v_per_m += 1.0;
        assert!(!tampered.verify());
    }

    #[test]
    fn firmware_units_and_literals() {
        let c = ControllerConfig {
            kind: ControllerKind::NlP,
            ..Default::default()
        };
        let v = ExportValues::new(&c, 10.0, 1e-6, 1e-3);
        assert_eq!(v.firmware.switch_max_counts, 4);
        assert!((v.firmware.kp_dac_per_count - 0.585).abs() < 1e-12);
        assert_eq!(lit(585.0), "585.0");
        assert_eq!(lit(5e-6).parse::<f64>().unwrap(), 5e-6);
        let f = Fixed::new(&v).unwrap();
        assert!(f.q >= 8 && f.q <= 24);
    }

    #[test]
    fn fixed_point_refuses_what_would_overflow() {
        let c = ControllerConfig {
            kp: 1e9,
            ..Default::default()
        };
        let v = ExportValues::new(&c, 10.0, 1e-6, 1e-9);
        let e = Fixed::new(&v).unwrap_err().to_string();
        assert!(e.contains("fractional bits"), "{e}");
    }
}
