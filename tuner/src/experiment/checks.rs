//! Set-up checks of a tuning experiment: what makes its scenarios ask the wrong questions.
//! Each is a [`Warning`]; the run puts them in the console, best.json and the report.

use serde::{Deserialize, Serialize};

use super::scenarios::Distribution;
use super::Experiment;

/// What a warning is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WarningKind {
    /// The value the experiment's files give a key lies outside the range its scenarios draw.
    OutOfRange,
    /// A reference step no larger than the settling band.
    StepWithinBand,
    /// Most of the design scored the same: the episodes cannot tell the candidates apart.
    FlatObjective,
    /// The result is no better than the experiment's own controller.
    NotBetterThanOwn,
    /// The DAC the episodes apply (`controller.dac_resolution_v`) is not the one the firmware
    /// writes (`[export]`).
    DacMismatch,
    /// The fit that wrote the included fitted values raised the model-mismatch alarm: the
    /// plant the tune runs on is not the rig.
    ModelMismatch,
}

impl WarningKind {
    /// Whether a run with this warning writes no firmware unless forced: the search found
    /// nothing to flash.
    pub fn refuses_firmware(self) -> bool {
        matches!(
            self,
            WarningKind::FlatObjective | WarningKind::NotBetterThanOwn | WarningKind::ModelMismatch
        )
    }
}

/// One set-up warning.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Warning {
    /// What it is about.
    pub kind: WarningKind,
    /// What it says.
    pub message: String,
}

impl Experiment {
    /// What in the experiment's set-up is suspect before anything runs: a nameplate or fitted
    /// value outside its scenario range; a step no larger than the band.
    pub fn setup_warnings(&self) -> Vec<Warning> {
        let mut out = vec![];
        if let Some(first) = self.config.fitted_mismatch.first() {
            out.push(Warning {
                kind: WarningKind::ModelMismatch,
                message: format!(
                    "the fit that wrote the included fitted values raised a MODEL MISMATCH ({} alarm(s); the first: {first}): the plant this tune runs on is not the rig, so neither are its results; fix the fit first (free `plant.lag_samples` or `plant.cross_port_leakage`, replay open loop, another `friction.model`, or free `friction.segment.*` or `plant.relief_pressure` where the rig has them)",
                    self.config.fitted_mismatch.len()
                ),
            });
        }
        let values = match toml::Value::try_from(&self.config) {
            Ok(toml::Value::Table(t)) => t,
            _ => toml::Table::new(),
        };
        for (key, d) in &self.config.scenarios.vary {
            let (Some((lo, hi)), Some(v)) = (d.range(), super::number_at(&values, key)) else {
                continue;
            };
            if !(lo..=hi).contains(&v) {
                out.push(Warning {
                    kind: WarningKind::OutOfRange,
                    message: format!(
                        "{key} = {v:e} (the value the experiment's files give it) lies outside the range its scenarios draw, {lo:e} .. {hi:e}: the tune runs on another plant than the rig; centre the range on it (e.g. {{ dist = \"uniform\", rel = 0.2 }})"
                    ),
                });
            }
        }
        let band = self.config.metrics.band_m;
        let mut sizes: Vec<f64> = self.config.reference.steps.iter().map(|s| s.size).collect();
        if let Some(Distribution::Choice { values }) =
            self.config.scenarios.vary.get("reference.steps")
        {
            for v in values {
                for s in v.as_array().into_iter().flatten() {
                    if let Some(x) = s.get("size").and_then(|x| x.as_float()) {
                        sizes.push(x);
                    }
                }
            }
        }
        if let Some(w) = self.dac_warning() {
            out.push(w);
        }
        if let Some(x) = sizes.iter().find(|x| **x != 0.0 && x.abs() <= band) {
            out.push(Warning {
                kind: WarningKind::StepWithinBand,
                message: format!(
                    "a reference step of {x:e} m is no larger than the settling band ±{band:e} m: it is judged within half its size (standing still does not settle it), but it says little about the controller; make the small steps a few bands long"
                ),
            });
        }
        out
    }
}

impl Experiment {
    /// A DAC the episodes apply that is not the firmware's: `controller.dac_resolution_v` more
    /// than 1 % from a count of `[export]`'s DAC, or unset while `[export]` names a DAC.
    fn dac_warning(&self) -> Option<Warning> {
        let c = &self.config;
        let count = c.export.dac_scale_v_per_count(c.plant.u_max);
        let dac = format!(
            "the firmware's DAC ([export]: {} bits, ±{} V) steps {count:e} V per count",
            c.export.dac_bits,
            c.export.dac_full_scale_v.unwrap_or(c.plant.u_max)
        );
        let message = match c.controller.dac_resolution_v {
            Some(q) if (q / count - 1.0).abs() > 0.01 => format!(
                "controller.dac_resolution_v = {q:e} V is what the episodes apply, but {dac}: the tune judges another command than the firmware writes; set controller.dac_resolution_v = {count:e}, or [export] to the DAC the rig has"
            ),
            None if !c.export.is_default() => format!(
                "{dac}, but the episodes apply a continuous command (controller.dac_resolution_v is not set): a gain that holds with a smooth command can hunt by one count; set controller.dac_resolution_v = {count:e}"
            ),
            _ => return None,
        };
        Some(Warning {
            kind: WarningKind::DacMismatch,
            message,
        })
    }
}

/// Whether most of `objectives` (a design's feasible rows', where it has at least three) tie
/// with the best of them: the share of those equal to the lowest (to 1e-9 relative) when it is
/// above half, else `None`. A plateau of equally bad points (every one unsettled) beside a
/// few that settle is no flat objective: the search can tell the good ones apart.
pub fn flat_share(objectives: &[f64]) -> Option<f64> {
    if objectives.len() < 3 {
        return None;
    }
    let low = objectives.iter().copied().fold(f64::INFINITY, f64::min);
    let tied = objectives
        .iter()
        .filter(|&&x| (x - low).abs() <= 1e-9 * low.abs().max(1e-12))
        .count();
    let share = tied as f64 / objectives.len() as f64;
    (share > 0.5).then_some(share)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    #[test]
    fn a_value_outside_its_range_and_a_step_in_the_band_are_named() {
        let e = Experiment::from_str(
            "[plant]\nmass = 45.0\n[reference]\nsteps = [{ time_s = 0.0, size = 1e-6 }]\n[scenarios.vary]\n\"plant.mass\" = { dist = \"uniform\", low = 18.0, high = 22.0 }\n",
            Path::new("x.toml"),
            &[],
        )
        .expect("valid");
        let w = e.setup_warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(
            w[0].message.contains("plant.mass") && w[0].message.contains("4.5e1"),
            "{w:?}"
        );
        assert_eq!(w[1].kind, WarningKind::StepWithinBand);
        let fine = Experiment::from_str(
            "[plant]\nmass = 45.0\n[scenarios.vary]\n\"plant.mass\" = { dist = \"uniform\", rel = 0.1 }\n",
            Path::new("x.toml"),
            &[],
        )
        .expect("valid");
        assert!(fine.setup_warnings().is_empty());
    }

    #[test]
    fn a_dac_the_episodes_apply_that_is_not_the_firmwares_is_named() {
        let load = |text: &str| {
            Experiment::from_str(text, Path::new("x.toml"), &[])
                .expect("valid")
                .setup_warnings()
        };
        // one count of a 16-bit ±10 V DAC: what init's rig.toml writes
        let count = 10.0 / 32767.0;
        assert!(load(&format!("[controller]\ndac_resolution_v = {count:e}\n")).is_empty());
        assert!(load("").is_empty(), "no DAC anywhere: nothing to compare");
        let w = load("[controller]\ndac_resolution_v = 1e-3\n");
        assert_eq!(w.len(), 1, "{w:?}");
        assert_eq!(w[0].kind, WarningKind::DacMismatch);
        assert!(w[0].message.contains("3.0518"), "{}", w[0].message);
        // a 12-bit DAC named in [export] while the episodes apply a smooth command
        let w = load("[export]\ndac_bits = 12\n");
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].message.contains("12 bits") && w[0].message.contains("continuous"),
            "{}",
            w[0].message
        );
        assert!(!WarningKind::DacMismatch.refuses_firmware());
    }

    #[test]
    fn a_flat_design_is_one_mostly_repeated_best_value() {
        // 60 points tied at the best value 5, 40 worse ones
        let mut v = vec![5.0; 60];
        v.extend((6..46).map(f64::from));
        assert_eq!(flat_share(&v), Some(0.6));
        // 60 points tied at a bad value (every scenario unsettled) and 40 that do better: the
        // search can tell the good ones apart
        let mut v = vec![41.0; 60];
        v.extend((0..40).map(f64::from));
        assert_eq!(flat_share(&v), None);
        assert_eq!(
            flat_share(&(0..100).map(f64::from).collect::<Vec<_>>()),
            None
        );
    }
}
