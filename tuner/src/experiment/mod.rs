//! Experiment files: TOML → `--set` overrides → [`ExperimentConfig`] → validated [`Experiment`].
//!
//! Validation happens once, in [`Experiment::load`]; only an [`Experiment`] can be simulated.
//! Every error is an [`InputError`] that names the file, the key and the value at fault.
//!
//! - [`config`]: the file's top level and its own sections;
//! - [`analysis`], [`scenarios`], [`search`]: the `[analysis]`, `[scenarios]` and `[search]`
//!   sections;
//! - [`uncertain`]: the box of plant parameters the scenarios draw;
//! - [`overrides`]: `--set KEY=VALUE` on dotted keys;
//! - [`error`]: the input errors ([`InputError`]).

pub mod analysis;
pub mod checks;
pub mod config;
mod drawn;
pub mod error;
pub mod export;
mod external;
pub mod fit;
pub mod front;
pub mod gain;
mod includes;
pub mod inputs;
pub mod limits;
pub mod overrides;
mod ranges;
pub mod scenarios;
pub mod schema;
pub mod search;
mod soak;
pub mod stages;
mod syntax;
mod tables;
pub mod template;
pub mod uncertain;
pub mod verify;

use std::path::{Path, PathBuf};

use ehatune_sim::prelude::*;

pub use config::{CalibrationConfig, Disturbances, ExperimentConfig, PerturbationStat};
pub use drawn::Drawn;
pub use error::{deserialize, InputError};
pub use limits::{
    MAX_CANDIDATES, MAX_DESIGN_SAMPLES, MAX_MODE_STEP, MAX_SAMPLES_PER_EPISODE, MAX_SAMPLE_TIME_S,
    MAX_SCENARIOS, MIN_SAMPLE_TIME_S,
};
pub use overrides::{apply_set, apply_value};
pub use soak::{MAX_SOAK_S, MIN_SOAK_S};

use config::validate_metrics;
pub use inputs::absolute;
use ranges::{number_at, resolve_ranges};
use syntax::parse_toml;
use tables::parse_table;

/// A validated experiment with its CSV tables loaded.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The resolved configuration (defaults filled in, overrides applied).
    pub config: ExperimentConfig,
    /// The file it came from.
    pub path: PathBuf,
    /// Its name.
    pub name: String,
    /// The TOML table it was built from (overrides applied); scenarios are drawn on it.
    pub table: toml::Table,
    reference: Signal,
    force: Signal,
    flow: Signal,
    /// The box of plant parameters the scenarios draw (see [`uncertain`]); a scenario's
    /// variant is one plant, its own nominal.
    plant_box: uncertain::PlantBox,
    /// The CSV tables its signals read, by path: read once, shared by every scenario.
    tables: Tables,
    /// The files its `include`s read (canonical paths).
    includes: Vec<PathBuf>,
    /// The FMU that `plant.fmu` names, loaded once and shared by its scenarios.
    external: Option<ehatune_sim::episode::SharedPlant>,
}

/// Signal tables by the path they were read from.
type Tables = std::collections::BTreeMap<PathBuf, std::sync::Arc<[(f64, f64)]>>;

impl Experiment {
    /// Reads, overrides (`KEY=VALUE` strings) and validates an experiment file.
    pub fn load(path: &Path, sets: &[String]) -> Result<Self, InputError> {
        let text =
            crate::files::read_text(path, crate::files::MAX_TOML_BYTES).map_err(|error| {
                InputError::Read {
                    what: "experiment file",
                    path: path.to_owned(),
                    error,
                }
            })?;
        Self::from_str(&text, path, sets)
    }

    /// As [`Experiment::load`], from the file's text (`path` names it in errors and anchors
    /// relative CSV paths).
    pub fn from_str(text: &str, path: &Path, sets: &[String]) -> Result<Self, InputError> {
        let table = parse_toml(text, path)?;
        let mut inc = includes::Includes::new(path);
        let mut table = includes::resolve(table, path, &mut inc)?;
        let included: Vec<PathBuf> = inc.files().cloned().collect();
        for s in sets {
            apply_set(&mut table, s).map_err(|(key, message)| InputError::Key {
                path: path.to_owned(),
                key,
                message,
            })?;
        }
        let config = deserialize(toml::Value::Table(table.clone()), path)?;
        if let Some((key, _)) = (config.scenarios.vary.iter()).find(|(_, d)| d.overdetermined()) {
            return Err(InputError::Key {
                path: path.to_owned(),
                key: format!("scenarios.vary.\"{key}\""),
                message: "give low and high, or rel / widen, not both".into(),
            });
        }
        let mut e = Self::build(config, path, &Tables::new())?;
        e.table = table;
        e.includes = included;
        e.external = external::open(&e)?;
        e.validate_scenarios(path)?;
        e.plant_box = uncertain::PlantBox::new(&e)?;
        limits::check_substep(&e)?;
        Ok(e)
    }

    /// Validates a configuration (`path` names it in errors and anchors relative CSV paths).
    pub fn from_config(config: ExperimentConfig, path: &Path) -> Result<Self, InputError> {
        let mut e = Self::build(config, path, &Tables::new())?;
        e.external = external::open(&e)?;
        e.plant_box = uncertain::PlantBox::new(&e)?;
        limits::check_substep(&e)?;
        Ok(e)
    }

    /// [`Experiment::from_config`] with the nominal plant as its only plant; a table already
    /// in `read` (a scenario's parent's) is not read again.
    fn build(mut config: ExperimentConfig, path: &Path, read: &Tables) -> Result<Self, InputError> {
        let invalid = |error| InputError::Invalid {
            path: path.to_owned(),
            error,
        };
        resolve_ranges(&mut config, path)?;
        check(&config).map_err(invalid)?;
        // racing stages past the scenarios stop at them (`--set scenarios.count=16` on a file
        // raced in stages of 8, 32 and 64 races in 8 and 16)
        if let Some(r) = &mut config.search.racing {
            let count = config.scenarios.count;
            r.stages = r.stages.iter().map(|&n| n.min(count)).collect();
            r.stages.dedup();
        }
        let c = &config;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut tables = Tables::new();
        let mut load = |sig: &SignalConfig, key: &str| -> Result<Signal, InputError> {
            let Some(f) = &sig.csv else {
                return Ok(Signal::new(sig, vec![]));
            };
            let p = dir.join(f);
            if let Some(t) = read.get(&p).or_else(|| tables.get(&p)) {
                let t = t.clone();
                tables.insert(p, t.clone());
                return Ok(Signal::new(sig, t));
            }
            let text = crate::files::read_text(&p, crate::files::MAX_CSV_BYTES).map_err(|e| {
                invalid(SimError::invalid(
                    format!("{key}.csv"),
                    p.display(),
                    format!("cannot read: {e}"),
                ))
            })?;
            let table: std::sync::Arc<[(f64, f64)]> =
                parse_table(&text, &format!("{key}.csv ({})", p.display()))
                    .map_err(invalid)?
                    .into();
            tables.insert(p, table.clone());
            Ok(Signal::new(sig, table))
        };
        let reference = load(&c.reference, "reference")?;
        let force = load(&c.disturbance.force, "disturbance.force")?;
        let flow = load(&c.disturbance.flow, "disturbance.flow")?;
        let name = config.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map(|s| limits::default_name(&s.to_string_lossy()))
                .unwrap_or_else(|| "experiment".into())
        });
        let table = match toml::Value::try_from(&config) {
            Ok(toml::Value::Table(t)) => t,
            _ => toml::Table::new(),
        };
        let mut config = config;
        fit::mark_free_keys(&mut config, &table, path)?;
        Ok(Self {
            path: path.to_owned(),
            name,
            table,
            reference,
            force,
            flow,
            plant_box: uncertain::PlantBox::nominal(&config),
            tables,
            includes: vec![],
            external: None,
            config,
        })
    }

    /// The box of plant parameters the scenarios draw, over which margins must hold.
    pub fn plant_box(&self) -> &uncertain::PlantBox {
        &self.plant_box
    }

    /// The constraints a candidate must meet: the margins of `[analysis]`, the scenario limits
    /// of `[objective]`.
    pub fn constraints(&self) -> ehatune_objectives::Constraints {
        let (a, o) = (&self.config.analysis, &self.config.objective);
        ehatune_objectives::Constraints {
            min_gain_margin_db: a.min_gain_margin_db,
            min_phase_margin_deg: a.min_phase_margin_deg,
            min_disk_gain_margin_db: a.min_disk_gain_margin_db,
            min_disk_phase_margin_deg: a.min_disk_phase_margin_deg,
            max_saturation_fraction: o.max_saturation_fraction,
            max_peak_dp_pa: o.max_peak_dp_pa,
            max_control_effort_v2_s: None,
        }
    }

    /// The experiment with `ctrl` as its `[controller]` (checked), e.g. a tuned one loaded
    /// back from a run or an export.
    pub fn with_controller(mut self, ctrl: ControllerConfig) -> Result<Self, InputError> {
        ctrl.validate().map_err(|error| InputError::Invalid {
            path: self.path.clone(),
            error,
        })?;
        if let Ok(v) = toml::Value::try_from(&ctrl) {
            self.table.insert("controller".into(), v);
        }
        self.config.controller = ctrl;
        Ok(self)
    }

    /// The FMU plant (`plant.fmu`) its episodes step, if it names one.
    pub fn external_plant(&self) -> Option<&ehatune_sim::episode::SharedPlant> {
        self.external.as_ref()
    }

    /// The nominal episode setup (no randomness).
    pub fn nominal_setup(&self) -> EpisodeSetup {
        let c = &self.config;
        EpisodeSetup {
            plant: Plant::new(&c.plant, &c.friction, &c.numerics, c.controller.sample_time),
            encoder: c.encoder.clone(),
            reference: self.reference.clone(),
            force: self.force.clone(),
            flow: self.flow.clone(),
            duration_s: c.duration_s,
            noise_seed: c.seed,
            external: self.external.clone(),
        }
    }

    /// Time of the last change of the reference (metrics measure settling from it), s.
    pub fn step_time_s(&self) -> f64 {
        reference_step_time(&self.config.reference)
    }

    /// How far the reference moves over the episode, m (what a step no larger than the
    /// settling band is judged by).
    pub fn reference_move_m(&self) -> f64 {
        self.reference.value(self.config.duration_s) - self.reference.initial()
    }

    /// The relative perturbation of a robust calibration (0 = nominal only) and how the
    /// perturbed runs combine.
    pub fn calibration_perturbation(&self) -> (f64, PerturbationStat) {
        self.config
            .calibration
            .as_ref()
            .map_or((0.0, PerturbationStat::Worst), |c| {
                (c.perturbation, c.perturbation_stat)
            })
    }

    /// The fixed overrides of a calibration (`[calibration] sets`).
    pub fn calibration_fixed_sets(&self) -> Vec<String> {
        self.config
            .calibration
            .as_ref()
            .map_or_else(Vec::new, |c| c.sets.clone())
    }

    /// The folder of the paper's experiments for a calibration experiment.
    pub fn calibration_dir(&self) -> Option<PathBuf> {
        let c = self.config.calibration.as_ref()?;
        Some(
            self.path
                .parent()
                .unwrap_or(Path::new("."))
                .join(&c.experiments),
        )
    }

    /// Disturbance event times (steps, impulse starts, ramp starts of force and flow), sorted.
    pub fn event_times(&self) -> Vec<f64> {
        drawn::event_times(&self.force, &self.flow)
    }

    /// The experiment with `draws` (dotted key, value) applied to its table: one scenario of
    /// it, validated. Errors say which scenario drew what.
    pub fn variant(
        &self,
        draws: &[(String, toml::Value)],
        index: usize,
    ) -> Result<Experiment, InputError> {
        let mut table = self.table.clone();
        for (key, v) in draws {
            apply_value(&mut table, key, v.clone()).map_err(|(k, message)| InputError::Key {
                path: self.path.clone(),
                key: format!("scenarios.vary.\"{k}\""),
                message,
            })?;
        }
        let mut config = deserialize(toml::Value::Table(table.clone()), &self.path)
            .map_err(|e| relabel(e, index))?;
        let mut f = std::borrow::Cow::Borrowed(&config.friction);
        if drawn::static_at_least_coulomb(draws, &mut f) {
            let coulomb = f.coulomb;
            config.friction.static_level = coulomb;
            apply_value(&mut table, "friction.static", toml::Value::Float(coulomb)).map_err(
                |(k, message)| InputError::Key {
                    path: self.path.clone(),
                    key: k,
                    message,
                },
            )?;
        }
        let mut e =
            Experiment::build(config, &self.path, &self.tables).map_err(|e| relabel(e, index))?;
        e.table = table;
        e.includes = self.includes.clone();
        e.external = self.external.clone();
        Ok(e)
    }

    /// Checks the `[scenarios]` section: its parameters, and that the first draw applies.
    fn validate_scenarios(&self, path: &Path) -> Result<(), InputError> {
        let bad = |key: String, message: String| InputError::Key {
            path: path.to_owned(),
            key,
            message,
        };
        let s = &self.config.scenarios;
        if s.count == 0 {
            return Err(bad(
                "scenarios.count".into(),
                "0: needs at least one scenario".into(),
            ));
        }
        for (k, d) in &s.vary {
            d.check()
                .map_err(|m| bad(format!("scenarios.vary.\"{k}\""), m))?;
        }
        let (draws, _) = s.draw_values(self.config.seed, 0);
        self.variant(&draws, 0)
            .map(|_| ())
            .map_err(|e| scenarios::whole_number_hint(e, &s.vary))
    }
}

fn relabel(e: InputError, index: usize) -> InputError {
    match e {
        InputError::Key { path, key, message } => InputError::Key {
            path,
            key,
            message: format!("{message} (in scenario {index} drawn from [scenarios.vary])"),
        },
        InputError::Invalid { path, error } => InputError::Key {
            path,
            key: "scenarios.vary".into(),
            message: format!("scenario {index} draws an invalid value: {error}"),
        },
        other => other,
    }
}

/// Time of the last reference change of a reference signal configuration, s.
pub fn reference_step_time(r: &SignalConfig) -> f64 {
    let steps = r.steps.iter().filter(|s| s.size != 0.0).map(|s| s.time_s);
    let ramps = r.ramps.iter().map(|r| r.end_s.unwrap_or(r.start_s));
    steps.chain(ramps).fold(0.0, f64::max)
}

/// The checks of a resolved configuration that need no file: ranges, sizes, and the keys
/// that exclude each other.
fn check(c: &ExperimentConfig) -> Result<(), SimError> {
    if !(c.duration_s.is_finite() && c.duration_s > 0.0 && c.duration_s <= 3600.0) {
        return Err(SimError::invalid(
            "duration_s",
            c.duration_s,
            "must be in (0, 3600] s",
        ));
    }
    limits::check_sizes(c)?;
    drawn::check_episode(&drawn::Sections::of(c))?;
    validate_metrics(&c.metrics)?;
    c.analysis.validate()?;
    c.verify.validate()?;
    c.export.validate()?;
    c.search.validate()?;
    if let Some(cal) = &c.calibration {
        if !(cal.perturbation.is_finite() && (0.0..0.5).contains(&cal.perturbation)) {
            return Err(SimError::invalid(
                "calibration.perturbation",
                cal.perturbation,
                "must be a fraction in [0, 0.5), e.g. 0.1 for ±10 %",
            ));
        }
    }
    if let Some(fit) = &c.fit {
        fit.validate()?;
        if c.calibration.is_some() {
            return Err(SimError::invalid(
                "fit",
                "[fit] and [calibration]",
                "an experiment is a fit to traces or a calibration to the paper, not both",
            ));
        }
    }
    for name in c.search.free.keys() {
        if name.contains('.') != c.calibration.is_some() {
            let allowed = if c.calibration.is_some() {
                "a calibration ([calibration]) searches experiment keys such as \"friction.static\", not controller parameters"
            } else {
                "experiment keys can be free only in a calibration experiment (add [calibration])"
            };
            return Err(SimError::invalid(
                format!("search.free.\"{name}\""),
                name,
                allowed,
            ));
        }
    }
    c.objective
        .validate()
        .map_err(|(key, value, allowed)| SimError::invalid(key, value, allowed))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str, sets: &[&str]) -> Result<Experiment, InputError> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Experiment::from_str(text, Path::new("x.toml"), &sets)
    }

    #[test]
    fn set_overrides_nested_keys_and_indices() {
        let e = load(
            "[reference]\nsteps = [{ time_s = 0.0, size = 0.01 }]\n",
            &[
                "controller.kp=3585",
                "friction.model=none",
                "reference.steps[0].size=2e-6",
            ],
        )
        .unwrap();
        assert_eq!(e.config.controller.kp, 3585.0);
        assert_eq!(e.config.friction.model, FrictionModel::None);
        assert_eq!(e.config.reference.steps[0].size, 2e-6);
    }

    #[test]
    fn quoted_key_segments_keep_their_dots() {
        let e = load(
            "[scenarios.vary]\n\"plant.mass\" = { dist = \"choice\", values = [20.0] }\n",
            &["scenarios.vary.\"plant.mass\"={ dist = \"choice\", values = [40.0] }"],
        )
        .unwrap();
        assert_eq!(e.config.scenarios.vary.len(), 1);
        assert!(format!("{:?}", e.config.scenarios.vary["plant.mass"]).contains("40"));
    }

    #[test]
    fn unknown_key_is_named_with_suggestion() {
        let e = load("[plant]\nmasss = 20\n", &[]).unwrap_err().to_string();
        assert!(
            e.contains("plant.masss") && e.contains("did you mean `mass`"),
            "{e}"
        );
    }

    #[test]
    fn wrong_type_and_nonphysical_values_name_key() {
        let e = load("[plant]\nmass = \"heavy\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("plant.mass"), "{e}");
        let e = load("[plant]\nmass = -1\n", &[]).unwrap_err().to_string();
        assert!(e.contains("plant.mass") && e.contains("-1"), "{e}");
        let e = load("[plant]\nmass = nan\n", &[]).unwrap_err().to_string();
        assert!(e.contains("plant.mass") && e.contains("NaN"), "{e}");
    }

    #[test]
    fn syntax_error_has_line() {
        let e = load("[plant\nmass = 1\n", &[]).unwrap_err().to_string();
        assert!(e.contains("line 1"), "{e}");
    }

    /// Arbitrary text as an experiment file and as `--set` values: always an error or an
    /// experiment, never a panic.
    #[test]
    fn fuzzed_files_and_sets_never_panic() {
        const PIECES: [&str; 34] = [
            "[plant]",
            "[friction]",
            "[controller]",
            "[scenarios]",
            "[scenarios.vary]",
            "[search.free]",
            "[reference]",
            "mass",
            "kp",
            "model",
            "count",
            "steps",
            "\"plant.mass\"",
            " = ",
            "=",
            "-1",
            "0",
            "1e309",
            "nan",
            "inf",
            "\"stick-slip\"",
            "\"x\"",
            "{",
            "}",
            "[",
            "]",
            ",",
            ".",
            "\n",
            "{ dist = \"uniform\", low = 2.0, high = 1.0 }",
            "[{ time_s = 0.0, size = 0.01 }]",
            "{ low = 0.0, high = 1.0, scale = \"log\" }",
            "\u{1F4A5}",
            "\"",
        ];
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for _ in 0..3000 {
            let n = (next() % 24) as usize;
            let text: String = (0..n)
                .map(|_| PIECES[(next() % PIECES.len() as u64) as usize])
                .collect();
            let _ = Experiment::from_str(&text, Path::new("fuzz.toml"), &[]);
            let key: String = (0..(next() % 4))
                .map(|_| PIECES[(next() % PIECES.len() as u64) as usize])
                .collect();
            let val: String = (0..(next() % 4))
                .map(|_| PIECES[(next() % PIECES.len() as u64) as usize])
                .collect();
            let sets = vec![
                format!("{key}={val}"),
                format!("controller.{key}"),
                format!("scenarios.vary.{val}={val}"),
            ];
            let _ = Experiment::from_str(
                "[reference]\nsteps = [{ time_s = 0.0, size = 0.01 }]\n",
                Path::new("fuzz.toml"),
                &sets,
            );
        }
    }
}
