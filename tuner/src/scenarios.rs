//! Stochastic scenarios: one draw of everything uncertain in an experiment.
//!
//! The experiment's `[scenarios]` table gives a `count` and, under `[scenarios.vary]`, a
//! distribution for any key of the experiment by its dotted path (the same paths as `--set`):
//!
//! ```toml
//! [scenarios]
//! count = 32
//! [scenarios.vary]
//! "friction.coulomb" = { dist = "uniform", low = 9.04, high = 13.56 }
//! "friction.static" = { dist = "normal", mean = 20.5, std = 2.0, low = 16.0, high = 25.0 }
//! "plant.bulk_modulus" = { dist = "lognormal", median = 2.1e8, sigma = 0.15 }
//! "plant.mass" = { dist = "choice", values = [20.0, 40.0] }
//! "reference.steps" = { dist = "choice", values = [[{ time_s = 0.0, size = 0.01 }], [{ time_s = 0.0, size = 1e-6 }]] }
//! ```
//!
//! Scenario `i` of an experiment with seed `s` is drawn from the ChaCha8 stream `i` of key `s`
//! alone (keys in sorted order), so the set is the same whatever the thread count or the order
//! in which scenarios are built or evaluated.

use ehatune_sim::episode::EpisodeSetup;
use rayon::prelude::*;

use crate::experiment::{Experiment, InputError};

/// One drawn scenario, ready to simulate with any controller.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Its index in the set.
    pub index: usize,
    /// The values drawn, by key (sorted).
    pub draws: Vec<(String, toml::Value)>,
    /// The episode setup (plant, encoder, signals) of this draw.
    pub setup: EpisodeSetup,
    /// Time of the last reference change, s.
    pub step_time_s: f64,
    /// How far the reference moves over the episode, m.
    pub step_m: f64,
    /// Disturbance event times, s.
    pub events: Vec<f64>,
}

/// Draws scenario `index` of `exp` with seed `seed`: from (seed, index) alone.
pub fn draw(exp: &Experiment, seed: u64, index: usize) -> Result<Scenario, InputError> {
    let (draws, noise_seed) = exp.config.scenarios.draw_values(seed, index);
    with_values(exp, draws, noise_seed, index)
}

/// The scenario of `exp` with the given values of its varied keys and encoder-noise seed.
pub fn with_values(
    exp: &Experiment,
    draws: Vec<(String, toml::Value)>,
    noise_seed: u64,
    index: usize,
) -> Result<Scenario, InputError> {
    let d = exp.drawn(&draws, index)?;
    let mut setup = d.setup;
    setup.noise_seed = noise_seed;
    Ok(Scenario {
        index,
        draws,
        setup,
        step_time_s: d.step_time_s,
        step_m: d.step_m,
        events: d.events,
    })
}

/// Draws scenarios `0..count` (in index order).
pub fn draw_set(exp: &Experiment, seed: u64, count: usize) -> Result<Vec<Scenario>, InputError> {
    draw_range(exp, seed, 0..count)
}

/// Draws the scenarios of `indices` (in index order; built on the caller's threads, each from
/// its index alone). An error is the first scenario's in index order that has one.
pub fn draw_range(
    exp: &Experiment,
    seed: u64,
    indices: std::ops::Range<usize>,
) -> Result<Vec<Scenario>, InputError> {
    let each: Vec<Result<Scenario, InputError>> = indices
        .into_par_iter()
        .map(|i| draw(exp, seed, i))
        .collect();
    each.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const TEXT: &str = r#"
seed = 7
[reference]
steps = [{ time_s = 0.0, size = 0.01 }]
[scenarios]
count = 8
[scenarios.vary]
"friction.coulomb" = { dist = "uniform", low = 9.0, high = 14.0 }
"friction.static" = { dist = "normal", mean = 20.5, std = 2.0, low = 16.0, high = 25.0 }
"plant.bulk_modulus" = { dist = "lognormal", median = 2.1e8, sigma = 0.2 }
"plant.mass" = { dist = "choice", values = [20.0, 40.0] }
"#;

    fn exp(text: &str) -> Experiment {
        Experiment::from_str(text, Path::new("s.toml"), &[]).unwrap()
    }

    fn key(s: &[Scenario]) -> Vec<String> {
        s.iter().map(|x| format!("{:?}", x.draws)).collect()
    }

    /// Scenarios are built side by side, and a set with bad draws reports the first of them in
    /// index order, as drawing one after the other would.
    #[test]
    fn a_set_reports_its_first_bad_draw_by_index() {
        // (loading checks scenario 0 alone, which draws no blow here)
        let text = "seed = 1\n[scenarios.vary]\n\"disturbance.force.impulses\" = { dist = \"choice\", values = [[], [{ time_s = 1.0, peak = 200.0, duration_s = -0.002 }]] }\n";
        let e = exp(text);
        let one_by_one: Vec<Result<Scenario, InputError>> =
            (0..64).map(|i| draw(&e, 9, i)).collect();
        let first = one_by_one
            .iter()
            .position(Result::is_err)
            .expect("a bad draw in 64");
        assert!(one_by_one[first..].iter().filter(|r| r.is_err()).count() >= 2);
        let err = draw_set(&e, 9, 64).expect_err("a bad draw").to_string();
        assert!(err.contains(&format!("scenario {first} ")), "{err}");
        let good = draw_set(&e, 9, first).expect("the draws before it are good");
        assert_eq!(
            key(&good),
            key(&(0..first)
                .map(|i| draw(&e, 9, i).expect("good"))
                .collect::<Vec<_>>())
        );
    }

    #[test]
    fn same_seed_same_set_other_seed_other_set() {
        let e = exp(TEXT);
        for seed in [0u64, 1, 7, u64::MAX] {
            let a = draw_set(&e, seed, 8).unwrap();
            let b = draw_set(&e, seed, 8).unwrap();
            assert_eq!(key(&a), key(&b));
            let c = draw_set(&e, seed.wrapping_add(1), 8).unwrap();
            assert_ne!(key(&a), key(&c));
        }
    }

    #[test]
    fn scenario_depends_on_its_index_only() {
        let e = exp(TEXT);
        let set = draw_set(&e, 3, 8).unwrap();
        for i in (0..8).rev() {
            assert_eq!(
                format!("{:?}", draw(&e, 3, i).unwrap().draws),
                format!("{:?}", set[i].draws)
            );
        }
    }

    #[test]
    fn draws_respect_bounds_and_reach_the_plant() {
        let e = exp(TEXT);
        for s in draw_set(&e, 11, 64).unwrap() {
            let fr = s.setup.plant.friction();
            assert!((9.0..=14.0).contains(&fr.coulomb));
            assert!((16.0..=25.0).contains(&fr.static_level));
            let m = s.setup.plant.params().mass;
            assert!(m == 20.0 || m == 40.0);
        }
    }

    #[test]
    fn a_static_level_drawn_below_the_coulomb_level_is_taken_equal_to_it() {
        // a rig with little stiction (static 1.2× Coulomb): ±20 % ranges cross
        let t = "seed = 7\n[friction]\ncoulomb = 10.0\nstatic = 12.0\n\
                 [scenarios]\ncount = 64\n[scenarios.vary]\n\
                 \"friction.coulomb\" = { dist = \"uniform\", rel = 0.2 }\n\
                 \"friction.static\" = { dist = \"uniform\", rel = 0.2 }\n";
        let e = exp(t);
        let (mut equal, mut above) = (0, 0);
        for s in draw_set(&e, 5, 64).unwrap() {
            let fr = s.setup.plant.friction();
            let drawn = |k: &str| {
                let v = &s.draws.iter().find(|(d, _)| d == k).unwrap().1;
                v.as_float().unwrap()
            };
            let (c, st) = (drawn("friction.coulomb"), drawn("friction.static"));
            assert_eq!(fr.coulomb, c);
            if st < c {
                assert_eq!(fr.static_level, c);
                equal += 1;
            } else {
                assert_eq!(fr.static_level, st);
                above += 1;
            }
        }
        assert!(equal > 0 && above > 0, "{equal} taken equal, {above} above");
        // fixed levels the wrong way round are still an error
        let t = "[friction]\ncoulomb = 10.0\nstatic = 8.0\n";
        let e = Experiment::from_str(t, Path::new("s.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("friction.static") && e.contains("coulomb"),
            "{e}"
        );
    }

    #[test]
    fn bad_distribution_and_bad_key_are_named() {
        let t = TEXT.replace("low = 9.0, high = 14.0", "low = 14.0, high = 9.0");
        let e = Experiment::from_str(&t, Path::new("s.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("friction.coulomb") && e.contains("low <= high"),
            "{e}"
        );
        let t = TEXT.replace("\"plant.mass\"", "\"plant.masss\"");
        let e = Experiment::from_str(&t, Path::new("s.toml"), &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("masss"), "{e}");
    }
}
