//! A scenario's episode from its draws ([`Experiment::drawn`]).
//!
//! [`Experiment::variant`] applies the draws to the experiment's TOML table and builds a whole
//! experiment from it: a clone of the table, a deserialisation of every section, and a
//! serialisation of the result. A scenario needs only its episode, so where the draws touch
//! only the sections an episode is built from (`plant`, `friction`, `encoder`, `numerics`,
//! `reference`, `disturbance`), those sections alone are taken from the table, drawn and
//! deserialised, and the rest borrowed from the experiment: the same episode, bit for bit (a
//! test compares the two ways on every experiment of the repository).

use std::borrow::Cow;
use std::path::Path;

use ehatune_sim::prelude::*;

use super::config::{Disturbances, ExperimentConfig};
use super::error::deserialize_table;
use super::{apply_value, reference_step_time, relabel, Experiment, InputError};

/// The sections of an experiment an episode is built from.
pub(super) struct Sections<'a> {
    pub plant: Cow<'a, PlantParams>,
    pub friction: Cow<'a, FrictionParams>,
    pub encoder: Cow<'a, EncoderParams>,
    pub controller: &'a ControllerConfig,
    pub numerics: Cow<'a, Numerics>,
    pub reference: Cow<'a, SignalConfig>,
    pub disturbance: Cow<'a, Disturbances>,
}

impl<'a> Sections<'a> {
    /// The sections of `c`, borrowed.
    pub fn of(c: &'a ExperimentConfig) -> Self {
        Self {
            plant: Cow::Borrowed(&c.plant),
            friction: Cow::Borrowed(&c.friction),
            encoder: Cow::Borrowed(&c.encoder),
            controller: &c.controller,
            numerics: Cow::Borrowed(&c.numerics),
            reference: Cow::Borrowed(&c.reference),
            disturbance: Cow::Borrowed(&c.disturbance),
        }
    }
}

/// The checks of the sections an episode is built from, in the order the whole file's
/// checks make them.
pub(super) fn check_episode(s: &Sections<'_>) -> Result<(), SimError> {
    s.plant.validate()?;
    s.friction.validate()?;
    s.encoder.validate()?;
    s.controller.validate()?;
    let (delay, lag) = (s.controller.delay_samples, s.plant.lag_samples);
    let most = ehatune_sim::controller::MAX_DELAY_SAMPLES;
    if delay + lag > most {
        return Err(SimError::invalid(
            "plant.lag_samples",
            lag,
            format!("with controller.delay_samples = {delay}, the loop's delay must be at most {most} samples"),
        ));
    }
    s.numerics.validate()?;
    s.reference.validate("reference")?;
    s.disturbance.force.validate("disturbance.force")?;
    s.disturbance.flow.validate("disturbance.flow")
}

/// A draw of either friction level that puts the static level below the Coulomb level is a
/// rail without a breakaway peak: static = Coulomb (independent ±20 % ranges cross wherever
/// the rig's static level is within 1.5× its Coulomb level). True where it applied.
pub(super) fn static_at_least_coulomb(
    draws: &[(String, toml::Value)],
    f: &mut Cow<'_, FrictionParams>,
) -> bool {
    let levels_drawn = draws
        .iter()
        .any(|(k, _)| k == "friction.static" || k == "friction.coulomb");
    if levels_drawn && f.static_level < f.coulomb {
        let f = f.to_mut();
        f.static_level = f.coulomb;
        return true;
    }
    false
}

/// What a scenario simulates: its episode and the times its metrics measure from.
#[derive(Debug, Clone)]
pub struct Drawn {
    /// The episode (its noise seed the experiment's).
    pub setup: EpisodeSetup,
    /// Time of the last reference change, s.
    pub step_time_s: f64,
    /// How far the reference moves over the episode, m.
    pub step_m: f64,
    /// Disturbance event times, s (sorted).
    pub events: Vec<f64>,
}

impl Drawn {
    fn of(e: &Experiment) -> Self {
        Self {
            setup: e.nominal_setup(),
            step_time_s: e.step_time_s(),
            step_m: e.reference_move_m(),
            events: e.event_times(),
        }
    }
}

/// The top-level sections [`Experiment::drawn`] draws without the whole round trip.
const EPISODE_SECTIONS: [&str; 6] = [
    "plant",
    "friction",
    "encoder",
    "numerics",
    "reference",
    "disturbance",
];

impl Experiment {
    /// The episode of one scenario: the experiment with `draws` (dotted key, value) applied,
    /// as [`Experiment::variant`] gives it, validated. Errors say which scenario drew what.
    pub fn drawn(
        &self,
        draws: &[(String, toml::Value)],
        index: usize,
    ) -> Result<Drawn, InputError> {
        match self.drawn_sections(draws, index) {
            Some(d) => d,
            None => self.variant(draws, index).map(|e| Drawn::of(&e)),
        }
    }

    /// [`Experiment::drawn`] from the drawn sections alone; `None` where a draw touches
    /// anything else (the whole round trip then).
    fn drawn_sections(
        &self,
        draws: &[(String, toml::Value)],
        index: usize,
    ) -> Option<Result<Drawn, InputError>> {
        if self.external.is_some() {
            return None;
        }
        // each drawn section's table, the draws applied to it
        let mut tables: Vec<(&str, toml::Table)> = Vec::with_capacity(4);
        for (key, v) in draws {
            let head = key.split_once('.').map(|(h, _)| h)?;
            if !EPISODE_SECTIONS.contains(&head) || key.contains(['"', '[']) {
                return None;
            }
            let at = match tables.iter().position(|(h, _)| *h == head) {
                Some(at) => at,
                None => {
                    let section = (self.table.get(head).cloned())
                        .unwrap_or_else(|| toml::Value::Table(toml::Table::new()));
                    tables.push((head, toml::Table::from_iter([(head.to_owned(), section)])));
                    tables.len() - 1
                }
            };
            if let Err((k, message)) = apply_value(&mut tables[at].1, key, v.clone()) {
                return Some(Err(InputError::Key {
                    path: self.path.clone(),
                    key: format!("scenarios.vary.\"{k}\""),
                    message,
                }));
            }
        }
        let mut s = Sections::of(&self.config);
        let path = &self.path;
        for (head, mut t) in tables {
            let v = t.remove(head)?;
            let prefix = format!("{head}.");
            let r = match head {
                "plant" => deserialize_table(v, path, &prefix).map(|x| s.plant = Cow::Owned(x)),
                "friction" => {
                    deserialize_table(v, path, &prefix).map(|x| s.friction = Cow::Owned(x))
                }
                "encoder" => deserialize_table(v, path, &prefix).map(|x| s.encoder = Cow::Owned(x)),
                "numerics" => {
                    deserialize_table(v, path, &prefix).map(|x| s.numerics = Cow::Owned(x))
                }
                "reference" => {
                    deserialize_table(v, path, &prefix).map(|x| s.reference = Cow::Owned(x))
                }
                "disturbance" => {
                    deserialize_table(v, path, &prefix).map(|x| s.disturbance = Cow::Owned(x))
                }
                _ => return None,
            };
            if let Err(e) = r {
                return Some(Err(relabel(e, index)));
            }
        }
        static_at_least_coulomb(draws, &mut s.friction);
        if let Err(error) = check_episode(&s) {
            let e = InputError::Invalid {
                path: path.clone(),
                error,
            };
            return Some(Err(relabel(e, index)));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let signal = |sig: &SignalConfig| match &sig.csv {
            None => Some(Signal::new(sig, vec![])),
            Some(f) => self
                .tables
                .get(&dir.join(f))
                .map(|t| Signal::new(sig, t.clone())),
        };
        let reference = signal(&s.reference)?;
        let force = signal(&s.disturbance.force)?;
        let flow = signal(&s.disturbance.flow)?;
        let c = &self.config;
        let setup = EpisodeSetup {
            plant: Plant::new(&s.plant, &s.friction, &s.numerics, s.controller.sample_time),
            encoder: s.encoder.into_owned(),
            reference,
            force,
            flow,
            duration_s: c.duration_s,
            noise_seed: c.seed,
            external: None,
        };
        Some(Ok(Drawn {
            step_time_s: reference_step_time(&s.reference),
            step_m: setup.reference.value(c.duration_s) - setup.reference.initial(),
            events: event_times(&setup.force, &setup.flow),
            setup,
        }))
    }
}

/// Disturbance event times of a force and a flow signal, sorted, once each.
pub(super) fn event_times(force: &Signal, flow: &Signal) -> Vec<f64> {
    let mut t = force.event_times();
    t.extend(flow.event_times());
    t.sort_by(f64::total_cmp);
    t.dedup();
    t
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;

    fn by_round_trip(e: &Experiment, draws: &[(String, toml::Value)], i: usize) -> String {
        match e.variant(draws, i) {
            Ok(v) => format!("{:?}", Drawn::of(&v)),
            Err(err) => format!("error: {err}"),
        }
    }

    fn by_sections(e: &Experiment, draws: &[(String, toml::Value)], i: usize) -> String {
        match e.drawn(draws, i) {
            Ok(d) => format!("{d:?}"),
            Err(err) => format!("error: {err}"),
        }
    }

    fn experiment_files(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("experiments/ is readable") {
            let p = entry.expect("an entry").path();
            if p.is_dir() {
                experiment_files(&p, out);
            } else if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
    }

    /// Every experiment of the repository that loads, its first scenarios drawn both ways
    /// (Debug prints every f64 so that it reads back exactly: equal text is equal bits), and
    /// the main job soaked with a controller of its own as `verify` draws it.
    #[test]
    fn the_drawn_sections_give_the_round_trips_episode_bit_for_bit() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments");
        let mut files = vec![];
        experiment_files(&root, &mut files);
        files.sort();
        let (mut varied, mut fast) = (0, 0);
        for f in &files {
            let Ok(e) = Experiment::load(f, &[]) else {
                continue;
            };
            let mut es = vec![e.clone()];
            if f.ends_with("default.toml") {
                let ctrl = ControllerConfig {
                    kind: ControllerKind::Scheduled,
                    kp: 1234.5,
                    switched_gain: 2500.25,
                    ki: 700.125,
                    ..e.config.controller.clone()
                };
                let tuned = e.clone().with_controller(ctrl).expect("valid gains");
                es.push(tuned.soaked(20.0).expect("a soak"));
            }
            for e in &es {
                varied += usize::from(!e.config.scenarios.vary.is_empty());
                for i in 0..12 {
                    let (draws, _) = e.config.scenarios.draw_values(e.config.seed, i);
                    fast += usize::from(e.drawn_sections(&draws, i).is_some());
                    assert_eq!(
                        by_sections(e, &draws, i),
                        by_round_trip(e, &draws, i),
                        "{} scenario {i}",
                        f.display()
                    );
                }
            }
        }
        assert!(
            varied >= 6 && fast >= 12 * 30,
            "{varied} varied, {fast} fast"
        );
    }

    /// A drawn value the episode's checks refuse, or of the wrong type, is the same error
    /// either way, naming the scenario.
    #[test]
    fn a_bad_draw_is_the_same_error_either_way() {
        let text =
            "[scenarios.vary]\n\"plant.mass\" = { dist = \"uniform\", low = 18.0, high = 22.0 }\n";
        let e = Experiment::from_str(text, Path::new("x.toml"), &[]).expect("valid");
        for (key, v) in [
            ("plant.mass", toml::Value::Float(-1.0)),
            ("friction.coulomb", toml::Value::String("ten".into())),
            ("friction.static", toml::Value::Float(1.0)),
            ("plant.lag_samples", toml::Value::Integer(40)),
            ("reference.steps", toml::Value::Integer(3)),
        ] {
            let draws = vec![(key.to_owned(), v)];
            assert!(e.drawn_sections(&draws, 3).is_some(), "{key}");
            let (a, b) = (by_sections(&e, &draws, 3), by_round_trip(&e, &draws, 3));
            assert_eq!(a, b, "{key}");
            if key != "friction.static" {
                assert!(a.starts_with("error") && a.contains("scenario 3"), "{a}");
            }
        }
        let other = vec![("metrics.band_m".to_owned(), toml::Value::Float(2e-6))];
        assert!(e.drawn_sections(&other, 0).is_none());
    }
}
