//! `plant.fmu`: a user's FMI Co-Simulation FMU as the plant every episode steps. Loaded once
//! per experiment (its scenarios share it); what an FMU plant cannot do is refused here, by
//! key, rather than run with a part of the experiment silently left out.

use std::path::Path;
use std::sync::Arc;

use ehatune_sim::episode::SharedPlant;

use super::{Experiment, InputError};

/// The FMU plant `plant.fmu` names (relative to the experiment file), loaded and checked
/// against the rest of the experiment; `None` without one.
pub(super) fn open(e: &Experiment) -> Result<Option<SharedPlant>, InputError> {
    let bad = |key: &str, message: String| InputError::Key {
        path: e.path.clone(),
        key: key.into(),
        message,
    };
    let c = &e.config;
    let Some(file) = &c.plant.fmu else {
        if !c.plant.fmu_ports.is_empty() {
            return Err(bad(
                "plant.fmu_ports",
                "names an FMU's variables, but `plant.fmu` names no FMU".into(),
            ));
        }
        return Ok(None);
    };
    if let Some(role) = (c.plant.fmu_ports.keys()).find(|k| !ehatune_fmi::roles().any(|r| r == *k))
    {
        return Err(bad(
            &format!("plant.fmu_ports.{role}"),
            format!(
                "not a role an FMU variable can play; the roles are {}",
                ehatune_fmi::roles().collect::<Vec<_>>().join(", ")
            ),
        ));
    }
    let fmu = fmu_path(e, file);
    let plant = ehatune_fmi::FmuPlant::open(&fmu, &c.plant.fmu_ports)
        .map_err(|m| bad("plant.fmu", format!("{}: {m}", fmu.display())))?;
    let of_fmu = |what: &str| format!("the FMU plant {} {what}", fmu.display());
    // what the episodes would leave out
    let drawn = |prefix: &str| (c.scenarios.vary.keys()).find(|k| k.starts_with(prefix));
    if let Some(k) = drawn("plant.").or_else(|| drawn("friction.")) {
        return Err(bad(
            &format!("scenarios.vary.\"{k}\""),
            of_fmu("steps with its own parameters: a drawn plant or friction value would reach only the margins' linear model, not the episodes (vary the disturbances, the reference or the encoder, or give the FMU's variants as separate experiments)"),
        ));
    }
    if c.fit.is_some() {
        return Err(bad(
            "fit",
            of_fmu("has no plant.* or friction.* values a fit could move: fit ehatune's own plant to the recordings instead"),
        ));
    }
    let moves = |s: &ehatune_sim::signal::Signal, prefix: &str| {
        !(s.constant_on(0.0, c.duration_s) && s.value(0.0) == 0.0) || drawn(prefix).is_some()
    };
    for (signal, key, role) in [
        (&e.force, "disturbance.force", "f_dis_n"),
        (&e.flow, "disturbance.flow", "q_dis_m3_s"),
    ] {
        if moves(signal, key) && !plant.has(role) {
            return Err(bad(
                key,
                of_fmu(&format!(
                    "has no input {role} (name it with `plant.fmu_ports.{role}`)"
                )),
            ));
        }
    }
    if e.reference.initial() != 0.0 && !plant.has("x0_m") {
        return Err(bad(
            "reference",
            of_fmu(&format!(
                "has no parameter x0_m to start at the reference's initial {} m (name it with `plant.fmu_ports.x0_m`, or start the reference at 0)",
                e.reference.initial()
            )),
        ));
    }
    if c.objective.max_peak_dp_pa.is_some() && !plant.has("dp_pa") {
        return Err(bad(
            "objective.max_peak_dp_pa",
            of_fmu("gives no output dp_pa to limit (name it with `plant.fmu_ports.dp_pa`)"),
        ));
    }
    Ok(Some(Arc::new(plant)))
}

/// Where `plant.fmu = file` is: relative to the experiment file.
pub(super) fn fmu_path(e: &Experiment, file: &str) -> std::path::PathBuf {
    e.path.parent().unwrap_or(Path::new(".")).join(file)
}
