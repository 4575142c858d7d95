//! The documented ranges an experiment's sizes and numerics must be in (docs/limits.md),
//! checked before anything is allocated.

use ehatune_sim::prelude::SimError;

use super::config::ExperimentConfig;
use super::{Experiment, InputError};

/// Shortest controller sample time accepted, s (100 kHz): below it the zero-order-hold
/// discretisation of the plant loses its digits.
pub const MIN_SAMPLE_TIME_S: f64 = 1e-5;
/// Longest, s (10 Hz): far below the oil column's resonance the loop is meaningless.
pub const MAX_SAMPLE_TIME_S: f64 = 0.1;
/// Longest integration substep against the plant's fastest mode: ω_max · h ≤ 1 (at least
/// 2π ≈ 6.3 substeps per period of the fastest mode, so no reversal of the load is missed).
pub const MAX_MODE_STEP: f64 = 1.0;
/// Most controller samples in one episode (duration / sample time).
pub const MAX_SAMPLES_PER_EPISODE: f64 = 1e7;
/// Most scenarios in a set.
pub const MAX_SCENARIOS: usize = 1_000_000;
/// Most design candidates.
pub const MAX_CANDIDATES: usize = 10_000_000;
/// Most controller samples a design may simulate (candidates × scenarios × samples): about a
/// day of one core.
pub const MAX_DESIGN_SAMPLES: f64 = 1e13;

/// The sizes of an experiment against the documented ranges, before anything is allocated.
pub fn check_sizes(c: &ExperimentConfig) -> Result<(), SimError> {
    let ts = c.controller.sample_time;
    if !(MIN_SAMPLE_TIME_S..=MAX_SAMPLE_TIME_S).contains(&ts) {
        return Err(SimError::invalid(
            "controller.sample_time",
            ts,
            format!("must be in [{MIN_SAMPLE_TIME_S}, {MAX_SAMPLE_TIME_S}] s"),
        ));
    }
    let samples = c.duration_s / ts;
    if samples > MAX_SAMPLES_PER_EPISODE {
        return Err(SimError::invalid(
            "duration_s",
            c.duration_s,
            format!(
                "gives {samples:.3e} samples of {ts} s per episode; at most {MAX_SAMPLES_PER_EPISODE:e}"
            ),
        ));
    }
    if let Some(name) = &c.name {
        check_name(name)?;
    }
    if c.scenarios.count > MAX_SCENARIOS {
        return Err(SimError::invalid(
            "scenarios.count",
            c.scenarios.count,
            format!("at most {MAX_SCENARIOS}"),
        ));
    }
    if c.search.candidates > MAX_CANDIDATES {
        return Err(SimError::invalid(
            "search.candidates",
            c.search.candidates,
            format!("at most {MAX_CANDIDATES}"),
        ));
    }
    let work = c.search.candidates as f64 * c.scenarios.count as f64 * samples;
    if work > MAX_DESIGN_SAMPLES {
        return Err(SimError::invalid(
            "search.candidates",
            c.search.candidates,
            format!(
                "× {} scenarios × {samples:.0} samples = {work:.2e} controller samples; at most {MAX_DESIGN_SAMPLES:e} (about a day of one core)",
                c.scenarios.count
            ),
        ));
    }
    Ok(())
}

/// The integration substep (sample time / substeps, with friction held over it) against
/// the fastest mode of every plant of the uncertain box: ω·h must be at most
/// [`MAX_MODE_STEP`], else a reversal of the load can fall between two substeps.
pub fn check_substep(e: &Experiment) -> Result<(), InputError> {
    let c = &e.config;
    if e.external_plant().is_some() {
        // an FMU plant integrates itself: ehatune's substeps step nothing
        return Ok(());
    }
    let (key, n) = if c.friction.model.needs_fine_substeps() {
        ("numerics.lugre_substeps", c.numerics.lugre_substeps)
    } else {
        ("numerics.substeps", c.numerics.substeps)
    };
    let h = c.controller.sample_time / f64::from(n);
    let (w, at) = e
        .plant_box
        .points
        .iter()
        .map(|p| {
            (
                ehatune_sim::plant::fastest_mode_rad_s(&p.plant, p.viscous),
                p,
            )
        })
        .fold(
            (0.0, None),
            |best, (w, p)| {
                if w > best.0 {
                    (w, Some(p))
                } else {
                    best
                }
            },
        );
    if w * h <= MAX_MODE_STEP {
        return Ok(());
    }
    let need = (w * c.controller.sample_time / MAX_MODE_STEP).ceil();
    let where_ = match at.and_then(|p| p.values.as_ref()) {
        Some(v) => format!(
            " (at {})",
            e.plant_box
                .parameters
                .iter()
                .zip(v)
                .map(|(p, x)| format!("{} = {x:.4e}", p.key))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        None => String::new(),
    };
    Err(InputError::Key {
        path: e.path.clone(),
        key: key.into(),
        message: format!(
            "{n} substeps of controller.sample_time = {} s are {h:.3e} s each, too long for the plant's fastest mode of {w:.1} rad/s{where_}: ω·h = {:.2} > {MAX_MODE_STEP}; use {key} ≥ {need} or a shorter sample time",
            c.controller.sample_time,
            w * h
        ),
    })
}

/// The longest experiment name, characters.
pub const MAX_NAME_CHARS: usize = 64;

/// An experiment's `name` names a folder under `results/` and appears in generated firmware:
/// one path component of letters, digits, `.`, `_` and `-`, starting with a letter or digit.
pub fn check_name(name: &str) -> Result<(), SimError> {
    let ok = name.chars().count() <= MAX_NAME_CHARS
        && name.starts_with(|c: char| c.is_ascii_alphanumeric())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        return Ok(());
    }
    Err(SimError::invalid(
        "name",
        format!("{:?}", ehatune_sim::error::cut(name.to_owned())),
        format!("must be one folder name: up to {MAX_NAME_CHARS} letters, digits, '.', '_' or '-', starting with a letter or digit (it names the folder under results/ and appears in the exported firmware)"),
    ))
}

/// The name of an experiment without `name`: its file's stem, with any character
/// [`check_name`] refuses made `-`.
pub fn default_name(stem: &str) -> String {
    let s: String = stem
        .chars()
        .take(MAX_NAME_CHARS)
        .map(
            |c| match c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                true => c,
                false => '-',
            },
        )
        .collect();
    match s.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        true => s,
        false => format!("x{s}"),
    }
}
