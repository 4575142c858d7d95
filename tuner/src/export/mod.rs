//! `ehatune export`: a run's best (or any) controller as firmware configuration.
//!
//! Before writing, the values are rounded to what the firmware holds (float32, and the Q
//! format of the integer-only step) and the run's scenarios re-simulated with them; what
//! changes is returned and saved in `export_check.json`.
//!
//! - [`values`]: the controller in SI and firmware units, with a checksum;
//! - [`fixed`]: the Q format;
//! - [`c`]: the C99 header and source from templates;
//! - [`check`]: the quantisation check.

pub mod c;
pub mod check;
pub mod fixed;
pub mod fmu;
pub mod fmu_plant;
pub mod values;
mod zip;

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use ehatune_objectives::aggregate::Violations;
use ehatune_sim::prelude::ControllerConfig;

pub use c::{header, source};
pub use fixed::Fixed;
pub use values::{ExportMargins, ExportValues, FirmwareValues, SiValues, SCHEMA_VERSION};

use crate::analysis::robust::robust_margins;
use crate::distribute::Dist;
use crate::error::{Remedy, UsageError};
use crate::eval::evaluate_many;
use crate::experiment::Experiment;
use crate::runfolder::{self as folder, evaluations, Check, CommandRange, ExportCheck, RunData};
use crate::scenarios::draw_set;
use crate::search::SearchSpace;

/// Fewest DAC counts the ±u_max command may span (8 bits).
pub const MIN_DAC_COUNTS: f64 = 127.0;
/// Most DAC counts it may span (31 bits).
pub const MAX_DAC_COUNTS: f64 = 2_147_483_647.0;

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// C99 header and source.
    C,
    /// JSON.
    Json,
    /// TOML.
    Toml,
    /// An FMI 2.0 Co-Simulation FMU of the controller (the same C, built here).
    Fmu,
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
    /// DAC scale, V per count; `None`: the experiment's `[export]` (full scale over the
    /// DAC's largest count; by default the plant's `u_max` on 16 bits).
    pub dac_scale: Option<f64>,
    /// Also generate the fixed-point step.
    pub fixed_point: bool,
    /// Export even if the candidate violates the constraints.
    pub force: bool,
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
    /// The firmware's command range against the plant's.
    pub command_range: CommandRange,
}

/// The firmware's command range against the plant's and the DAC's. The firmware clamps at the
/// plant's `u_max` (what the tune simulated) rounded down to a count, or at the DAC's full
/// scale when that is lower; any disagreement of more than one count between the three is a
/// warning.
fn command_range(
    v: &mut ExportValues,
    dac_max_counts: i64,
    bits: u32,
) -> Result<CommandRange, UsageError> {
    let dac = v.si.dac_scale_v_per_count;
    let mut warning = None;
    if v.firmware.u_max_dac > dac_max_counts {
        warning = Some(format!(
            "the plant's ±{} V needs ±{} DAC counts, beyond the {bits}-bit DAC's ±{dac_max_counts} (±{:.4} V): the firmware clamps there, below what the tune simulated; set plant.u_max to the DAC's range and tune again, or [export] dac_bits / dac_full_scale_v to the DAC you have",
            v.si.u_max_v,
            v.firmware.u_max_dac,
            dac_max_counts as f64 * dac
        ));
        v.firmware.u_max_dac = dac_max_counts;
        v.checksum = v.compute_checksum();
    } else if v.firmware.u_max_dac < dac_max_counts - 1 {
        warning = Some(format!(
            "the firmware uses ±{} of the {bits}-bit DAC's ±{dac_max_counts} counts (its full scale ±{:.4} V is above the plant's ±{} V): set [export] dac_full_scale_v to the DAC's real full scale if it is ±{} V",
            v.firmware.u_max_dac,
            dac_max_counts as f64 * dac,
            v.si.u_max_v,
            v.si.u_max_v
        ));
    }
    let r = CommandRange {
        firmware_dac_counts: v.firmware.u_max_dac,
        firmware_v: v.firmware.u_max_dac as f64 * dac,
        plant_v: v.si.u_max_v,
        dac_scale_v_per_count: dac,
        dac_max_counts: Some(dac_max_counts),
        warning,
    };
    let short = r.plant_v - r.firmware_v;
    if !(r.firmware_dac_counts > 0
        && short >= -1e-9 * r.plant_v
        && (short < dac || r.warning.is_some()))
    {
        return Err(UsageError::new(format!(
            "the firmware would clamp its command at ±{} DAC counts = ±{:.6} V, the plant at ±{} V: they must agree to one count ({dac:.3e} V)",
            r.firmware_dac_counts, r.firmware_v, r.plant_v
        )));
    }
    Ok(r)
}

/// Exports a run's best (or `candidate`) controller.
pub fn export(dir: &Path, o: &ExportOptions) -> anyhow::Result<ExportOutcome> {
    // locked before reading, so a run still being written is named as such; an export to a
    // folder of its own only reads the run (which may be read-only)
    let lock = folder::lock_run_for(dir, o.out.as_deref(), "an export")?;
    let data = folder::load(dir)?;
    if data.manifest.command == folder::Mode::Fit {
        return Err(UsageError::new(format!(
            "{} is a fit run: its result is fitted.toml (a plant, not a controller); tune on it and export that run",
            dir.display()
        ))
        .into());
    }
    let dac_config = &data.exp.config.export;
    let dac_scale = o
        .dac_scale
        .unwrap_or_else(|| dac_config.dac_scale_v_per_count(data.exp.config.plant.u_max));
    let what = if o.dac_scale.is_some() {
        "the DAC scale"
    } else {
        "the DAC scale of [export] (dac_full_scale_v / (2^(dac_bits-1) - 1))"
    };
    check_exportable(dir, &data.exp, dac_scale, what)?;
    let (index, ctrl) = candidate(dir, &data, o.candidate)?;
    let mut v = values(dir, &data, &ctrl, index, dac_scale);
    let range = command_range(&mut v, dac_config.dac_max_counts(), dac_config.dac_bits)?;
    let fixed = if o.fixed_point {
        Some(Fixed::new(&v)?)
    } else {
        None
    };
    let checks = quantisation_checks(&data, &ctrl, &v, fixed.as_ref(), (index, &range), o.force)?;
    let files = write_files(dir, o, &v, fixed.as_ref(), &data.exp.input_files())?;
    let check = ExportCheck {
        candidate: index,
        checks,
        fixed_point: fixed,
        command_range: Some(range.clone()),
    };
    // the check goes where the firmware went: the run folder, or an --out folder of C
    let check_dir = match (&o.out, o.format) {
        (None, _) => Some(dir.to_owned()),
        (Some(out), Format::C) => Some(out.clone()),
        (Some(_), _) => None,
    };
    if let Some(d) = check_dir {
        crate::files::write_atomic(
            &d.join(folder::EXPORT_CHECK),
            (serde_json::to_string_pretty(&serde_json::to_value(&check)?)? + "\n").as_bytes(),
        )?;
    }
    drop(lock);
    Ok(ExportOutcome {
        files,
        values: v,
        checks: check.checks,
        command_range: range,
    })
}

/// A controller to load back: a run folder's best (or row `candidate` of its
/// evaluations.csv), or a file `export --format json|toml` wrote (its checksum must match).
pub fn load_controller(path: &Path, candidate: Option<usize>) -> anyhow::Result<ControllerConfig> {
    if path.is_dir() {
        let data = folder::load(path)?;
        if data.manifest.command == folder::Mode::Fit {
            return Err(UsageError::new(format!(
                "{} is a fit run: it holds a plant (fitted.toml), not a controller",
                path.display()
            ))
            .into());
        }
        return Ok(self::candidate(path, &data, candidate)?.1);
    }
    if candidate.is_some() {
        return Err(UsageError::new(format!(
            "{}: a candidate row picks a controller of a run folder, not of a controller file",
            path.display()
        ))
        .into());
    }
    let text = crate::files::read_text(path, crate::files::MAX_TOML_BYTES).map_err(|error| {
        crate::experiment::InputError::Read {
            what: "controller file",
            path: path.to_owned(),
            error,
        }
    })?;
    let bad = |m: String| UsageError::new(format!("{}: {m}", path.display()));
    let v: ExportValues = match path.extension().and_then(|e| e.to_str()) {
        Some("json") => serde_json::from_str(&text)
            .map_err(|e| bad(format!("not an ehatune controller export: {e}")))?,
        Some("toml") => toml::from_str(&text)
            .map_err(|e| bad(format!("not an ehatune controller export: {e}")))?,
        _ => {
            return Err(bad(
                "a controller is a run folder or a .json/.toml file of an export".into(),
            )
            .into())
        }
    };
    if !v.verify() {
        return Err(bad(format!(
            "its checksum {} does not match its values (edited by hand?); export it again",
            v.checksum
        ))
        .into());
    }
    Ok(v.controller())
}

/// Refuses what cannot be exported: a calibration, an ideal encoder, a bad DAC scale.
fn check_exportable(
    dir: &Path,
    exp: &Experiment,
    dac_scale: f64,
    what: &str,
) -> Result<(), UsageError> {
    if exp.config.calibration.is_some() {
        return Err(UsageError::new(format!(
            "{} is a friction calibration run: it has no controller to export",
            dir.display()
        )));
    }
    if exp.config.encoder.resolution <= 0.0 {
        return Err(UsageError::new(
            "export needs a quantising encoder (encoder.resolution > 0): firmware works in counts",
        ));
    }
    if !(dac_scale.is_finite() && dac_scale > 0.0) {
        return Err(UsageError::new(format!(
            "{what} {dac_scale}: must be a finite number of volts per DAC count > 0"
        )));
    }
    // the command range ±u_max must span 8 to 31 bits of DAC counts: fewer rounds the
    // command (and small gains) to nothing, more overflows the firmware's integers
    let u_max = exp.config.plant.u_max;
    let counts = (u_max / dac_scale).floor();
    let (lo, hi) = (u_max / MAX_DAC_COUNTS, u_max / MIN_DAC_COUNTS);
    if !(MIN_DAC_COUNTS..=MAX_DAC_COUNTS).contains(&counts) {
        return Err(UsageError::new(format!(
            "{what} {dac_scale}: the ±{u_max} V command would be {counts:.0} DAC counts; a scale between {lo:.3e} and {hi:.3e} V per count gives {MIN_DAC_COUNTS:.0} to {MAX_DAC_COUNTS:.0} counts (8 to 31 bits)"
        )));
    }
    Ok(())
}

/// The row to export and its controller: the best, or row `n` of evaluations.csv.
fn candidate(
    dir: &Path,
    data: &RunData,
    n: Option<usize>,
) -> anyhow::Result<(usize, ControllerConfig)> {
    let Some(n) = n else {
        return Ok((data.best.index, data.controller().clone()));
    };
    let c = &data.exp.config;
    let space = SearchSpace::new(&c.search, &c.controller);
    let values = evaluations::candidate_values(&dir.join(folder::EVALUATIONS), n, &space.names)?;
    Ok((n, space.controller(&values)))
}

/// The export values of `ctrl`, stamped with the run.
fn values(
    dir: &Path,
    data: &RunData,
    ctrl: &ControllerConfig,
    index: usize,
    dac_scale: f64,
) -> ExportValues {
    let run_id = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let sha = &data.manifest.experiment_sha256;
    stamped(&data.exp, ctrl, (sha, &run_id, index), dac_scale)
}

/// The export values of `ctrl` on `exp`, stamped with the experiment's SHA-256, the run and
/// the row (`("", 0)` for an experiment's own controller), with its robust margins.
pub fn stamped(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    (sha, run_id, index): (&str, &str, usize),
    dac_scale: f64,
) -> ExportValues {
    let c = &exp.config;
    let mut v = ExportValues::new(ctrl, c.plant.u_max, c.encoder.resolution, dac_scale);
    v.experiment = exp.name.clone();
    v.experiment_sha256 = sha.to_owned();
    v.run_id = run_id.to_owned();
    v.candidate = index;
    let model = c.analysis.margin_model;
    let m = robust_margins(Dist::LOCAL, exp, ctrl, model).summary();
    v.margins = Some(ExportMargins {
        margin_model: model.key().to_owned(),
        min_gain_margin_db: m.gain_margin_db,
        min_gain_margin_at: m.gain_margin_at,
        min_phase_margin_deg: m.phase_margin_deg,
        min_phase_margin_at: m.phase_margin_at,
        required_gain_margin_db: c.analysis.min_gain_margin_db,
        required_phase_margin_deg: c.analysis.min_phase_margin_deg,
        min_disk_gain_margin_db: m.disk_gain_margin_db,
        min_disk_phase_margin_deg: m.disk_phase_margin_deg,
        stable: Some(m.stable),
    });
    v.checksum = v.compute_checksum();
    v
}

/// `ctrl` with every value rounded to float32.
fn as_float32(ctrl: &ControllerConfig) -> ControllerConfig {
    let f32c = |x: f64| x as f32 as f64;
    ControllerConfig {
        kp: f32c(ctrl.kp),
        ki: f32c(ctrl.ki),
        switched_gain: f32c(ctrl.switched_gain),
        switch_threshold: f32c(ctrl.switch_threshold),
        integral_threshold: f32c(ctrl.integral_threshold),
        hysteresis: f32c(ctrl.hysteresis),
        blend: f32c(ctrl.blend),
        anti_windup: ctrl.anti_windup.map(f32c),
        ..ctrl.clone()
    }
}

/// Re-simulates the run's scenarios, held on for the soak, with the tuned and float32
/// controllers, and with the firmware's whole-count outputs: `ehatune_step_dac` (the double
/// step rounded to DAC counts) and, with `fixed`, `ehatune_step_fixed`, both clamped to the
/// DAC's range (`range`) as the firmware clamps them. Refuses (unless `force`) a candidate
/// that violates the constraints.
fn quantisation_checks(
    data: &RunData,
    ctrl: &ControllerConfig,
    v: &ExportValues,
    fixed: Option<&Fixed>,
    (index, range): (usize, &CommandRange),
    force: bool,
) -> anyhow::Result<Vec<Check>> {
    let exp = &data
        .exp
        .soaked(data.exp.soak_for(std::slice::from_ref(ctrl)))?;
    let c = &exp.config;
    let res = c.encoder.resolution;
    let scenarios = draw_set(exp, data.manifest.seed, c.scenarios.count)?;
    let results = evaluate_many(
        Dist::LOCAL,
        exp,
        &[ctrl.clone(), as_float32(ctrl)],
        &scenarios,
    );
    if let (false, Some(m)) = (results[0].feasible, &results[0].measured) {
        if !force {
            return Err(UsageError::with(
                format!(
                    "candidate {index} violates the constraints ({})",
                    violation_text(exp, &m.violations)
                ),
                Remedy::Force,
            )
            .into());
        }
    }
    // the firmware's whole-count steps write DAC counts, clamped at the DAC's range where it
    // is narrower than the plant's; the drive limit stays what the tune simulated
    let dac = Some(v.si.dac_scale_v_per_count);
    let mut counted = vec![ControllerConfig {
        dac_resolution_v: dac,
        ..ctrl.clone()
    }];
    if let Some(x) = fixed {
        counted.push(ControllerConfig {
            dac_resolution_v: dac,
            max_pump_speed_rad_s: ctrl.max_pump_speed_rad_s,
            ..x.as_controller(v)
        });
    }
    let narrower = range.firmware_v < range.plant_v;
    let dac_exp = match narrower {
        true => {
            let draws = [(
                "plant.u_max".to_owned(),
                toml::Value::Float(range.firmware_v),
            )];
            let e = exp.variant(&draws, 0)?;
            let set = draw_set(&e, data.manifest.seed, c.scenarios.count)?;
            Some((e, set))
        }
        false => None,
    };
    let (e, set) = dac_exp.as_ref().map_or((exp, &scenarios), |(e, s)| (e, s));
    let on_counts = evaluate_many(Dist::LOCAL, e, &counted, set);
    let mut checks = vec![
        check::compare("float32", &results[0], &results[1], res),
        check::compare("DAC counts", &results[0], &on_counts[0], res),
    ];
    if let Some(x) = fixed {
        checks.push(check::compare(
            &format!("Q{}", x.q),
            &results[0],
            &on_counts[1],
            res,
        ));
    }
    Ok(checks)
}

/// What a violation is, in words.
fn violation_text(exp: &Experiment, viol: &Violations) -> String {
    let a = &exp.config.analysis;
    let mut why = vec![];
    if viol.gain_margin_db > 0.0 {
        why.push(format!(
            "gain margin {:.2} dB short of {} dB",
            viol.gain_margin_db, a.min_gain_margin_db
        ));
    }
    if viol.phase_margin_deg > 0.0 {
        why.push(format!(
            "phase margin {:.2}° short of {}°",
            viol.phase_margin_deg, a.min_phase_margin_deg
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
    if viol.control_effort > 0.0 {
        why.push(format!(
            "control effort {:.1} % over the limit",
            viol.control_effort * 100.0
        ));
    }
    why.join(", ")
}

/// Writes the export in its format; returns the files.
fn write_files(
    dir: &Path,
    o: &ExportOptions,
    v: &ExportValues,
    fixed: Option<&Fixed>,
    inputs: &[PathBuf],
) -> anyhow::Result<Vec<PathBuf>> {
    let fw = dir.join("firmware");
    // no export replaces a file the run's experiment reads (rig.toml, a table, a trace)
    let refuse = |p: &Path| -> anyhow::Result<()> {
        let a = crate::experiment::absolute(p);
        match inputs.iter().find(|i| **i == a) {
            Some(i) => Err(UsageError::new(format!(
                "{} is an input of the run's experiment ({}); export to another path",
                p.display(),
                i.display()
            ))
            .into()),
            None => Ok(()),
        }
    };
    let write = |p: &Path, text: String| {
        refuse(p)?;
        crate::files::write_atomic(p, text.as_bytes())
    };
    if o.format == Format::C {
        let out = o.out.clone().unwrap_or(fw);
        std::fs::create_dir_all(&out)
            .with_context(|| format!("cannot create {}", out.display()))?;
        let h = out.join("ehatune_controller.h");
        let s = out.join("ehatune_controller.c");
        refuse(&h)?;
        refuse(&s)?;
        crate::files::write_all_atomic(&[
            (&h, header(v, fixed).as_bytes()),
            (&s, source(v, fixed).as_bytes()),
        ])?;
        return Ok(vec![h, s]);
    }
    if o.format == Format::Fmu {
        let out =
            (o.out.clone()).unwrap_or_else(|| fw.join(format!("{}.fmu", fmu::MODEL_IDENTIFIER)));
        refuse(&out)?;
        let bytes = fmu::build(v, fixed)?;
        if let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
        }
        crate::files::write_atomic(&out, &bytes)?;
        return Ok(vec![out]);
    }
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
        std::fs::create_dir_all(p).with_context(|| format!("cannot create {}", p.display()))?;
    }
    let text = if o.format == Format::Json {
        serde_json::to_string_pretty(v)? + "\n"
    } else {
        toml::to_string(v)?
    };
    write(&out, text)?;
    Ok(vec![out])
}

#[cfg(test)]
mod tests;
