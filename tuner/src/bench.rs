//! `ehatune bench`: episode throughput on the standard workload, and the accuracy of the fast
//! path against a reference run of the same episodes.
//!
//! Workload (issue defaults): N random gain-scheduled candidates (coarse gain 300-1200 V/m,
//! switched gain 0-5000 V/m, threshold 2-20 µm, gated integral gain 0-2000 V/(m·s)) × S friction
//! scenarios (static, Coulomb and Stribeck ±20 % around the defaults), each a 10 mm step of T
//! seconds with the default friction model and the 1 µm encoder.

use std::path::Path;
use std::time::Instant;

use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::prelude::{ControllerConfig, ControllerKind, FrictionParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::distribute::Dist;
use crate::experiment::Experiment;
use crate::scenarios::{draw_set, Scenario};

/// Accuracy of the default integration against the reference on the same episodes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Accuracy {
    /// How the reference was integrated.
    pub reference: String,
    /// Episodes compared.
    pub episodes: usize,
    /// Fraction whose settling time agrees within 2 ms (both unsettled counts as agreeing).
    pub settling_within_2ms_fraction: f64,
    /// Fraction whose final encoder reading is identical.
    pub final_reading_identical_fraction: f64,
    /// Largest settling-time difference among episodes settled in both, s.
    pub max_settling_difference_s: f64,
}

/// What `bench` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// Episodes timed.
    pub episodes: usize,
    /// Candidates × scenarios.
    pub candidates: usize,
    /// Scenarios.
    pub scenarios: usize,
    /// Episode length, s.
    pub duration_s: f64,
    /// Wall time of the median timed pass, s.
    pub wall_s: f64,
    /// Timed passes (repeated for at least 2 s).
    pub passes: usize,
    /// Episodes per second.
    pub episodes_per_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// Episodes per second per thread.
    pub episodes_per_s_per_thread: f64,
    /// Controller samples per second per thread.
    pub samples_per_s_per_thread: f64,
    /// The accuracy comparison (absent with `--no-accuracy`).
    pub accuracy: Option<Accuracy>,
    /// What was timed, for another evaluator to run the same episodes
    /// (`examples/python/throughput.py`).
    pub workload: Workload,
}

/// The benchmark's episodes: its experiment and candidates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Workload {
    /// The experiment file, TOML (its `seed` draws the scenarios).
    pub experiment_toml: String,
    /// The gain-scheduled candidates' free gains, in order (the rest is the default
    /// controller's).
    pub candidates: Vec<BenchCandidate>,
}

/// One candidate of the workload: its gains in SI.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchCandidate {
    /// Coarse gain, V/m.
    pub kp: f64,
    /// Switched (fine) gain, V/m.
    pub switched_gain: f64,
    /// Switching threshold, m.
    pub switch_threshold: f64,
    /// Gated integral gain, V/(m·s).
    pub ki: f64,
}

fn workload_text(scenarios: usize, duration: f64, numerics: &str) -> String {
    let f = FrictionParams::default();
    let u = |x: f64| {
        format!(
            "{{ dist = \"uniform\", low = {}, high = {} }}",
            0.8 * x,
            1.2 * x
        )
    };
    format!(
        "duration_s = {duration}\nseed = 1\n[reference]\nsteps = [{{ time_s = 0.0, size = 0.01 }}]\n{numerics}\n[scenarios]\ncount = {scenarios}\n[scenarios.vary]\n\"friction.static\" = {}\n\"friction.coulomb\" = {}\n\"friction.stribeck_velocity\" = {}\n",
        u(f.static_level),
        u(f.coulomb),
        u(f.stribeck_velocity)
    )
}

/// The standard candidates, deterministic.
pub fn candidates(n: usize) -> Vec<ControllerConfig> {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    (0..n)
        .map(|_| ControllerConfig {
            kind: ControllerKind::Scheduled,
            kp: rng.gen_range(300.0..1200.0),
            switched_gain: rng.gen_range(0.0..5000.0),
            switch_threshold: rng.gen_range(2e-6..20e-6),
            ki: rng.gen_range(0.0..2000.0),
            ..Default::default()
        })
        .collect()
}

/// The standard workload: its experiment, scenarios and candidates.
pub fn workload(
    n: usize,
    s: usize,
    duration: f64,
) -> anyhow::Result<(Experiment, Vec<Scenario>, Vec<ControllerConfig>)> {
    let exp = Experiment::from_str(
        &workload_text(s, duration, ""),
        Path::new("bench.toml"),
        &[],
    )?;
    let sc = draw_set(&exp, 1, s)?;
    Ok((exp, sc, candidates(n)))
}

/// Every candidate on every scenario (parallel over episodes, in index order).
pub fn all(exp: &Experiment, sc: &[Scenario], cs: &[ControllerConfig]) -> Vec<EpisodeMetrics> {
    crate::eval::episodes(Dist::LOCAL, cs, sc, &exp.config.metrics)
}

/// Runs the benchmark on the current rayon pool.
pub fn bench(n: usize, s: usize, duration: f64, accuracy: bool) -> anyhow::Result<BenchReport> {
    let (exp, sc, cs) = workload(n, s, duration)?;
    let _warm = all(&exp, &sc, &cs);
    // repeat the timed pass for at least 2 s (and 3 times); report the median pass
    let mut times = vec![];
    let mut fast = vec![];
    let start = Instant::now();
    while times.len() < 3 || start.elapsed().as_secs_f64() < 2.0 {
        let t0 = Instant::now();
        fast = all(&exp, &sc, &cs);
        times.push(t0.elapsed().as_secs_f64());
        if times.len() >= 1000 {
            break;
        }
    }
    times.sort_by(f64::total_cmp);
    let wall = times[times.len() / 2];
    let passes = times.len();
    let threads = rayon::current_num_threads();
    let episodes = fast.len();
    let samples = ehatune_sim::episode::sample_count(duration, 1e-3) as f64;
    let acc = if accuracy {
        let text = workload_text(
            s,
            duration,
            "[numerics]\nsubsteps = 100\nimpulse_substeps = 1000\nwhole_sample_slide = false\n",
        );
        let rexp = Experiment::from_str(&text, Path::new("bench-reference.toml"), &[])?;
        let rsc = draw_set(&rexp, 1, s)?;
        let reference = all(&rexp, &rsc, &cs);
        let mut within = 0;
        let mut same = 0;
        let mut max_d = 0.0f64;
        for (a, b) in fast.iter().zip(&reference) {
            match (a.settling_time_s, b.settling_time_s) {
                (Some(x), Some(y)) => {
                    max_d = max_d.max((x - y).abs());
                    within += usize::from((x - y).abs() <= 2e-3 + 1e-9);
                }
                (None, None) => within += 1,
                _ => {}
            }
            same += usize::from(a.final_error_m == b.final_error_m);
        }
        Some(Accuracy {
            reference: "the same episodes with 10x finer substeps (numerics.substeps = 100) and no whole-sample sliding steps".into(),
            episodes,
            settling_within_2ms_fraction: within as f64 / episodes as f64,
            final_reading_identical_fraction: same as f64 / episodes as f64,
            max_settling_difference_s: max_d,
        })
    } else {
        None
    };
    Ok(BenchReport {
        episodes,
        candidates: n,
        scenarios: s,
        duration_s: duration,
        wall_s: wall,
        passes,
        episodes_per_s: episodes as f64 / wall,
        threads,
        episodes_per_s_per_thread: episodes as f64 / wall / threads as f64,
        samples_per_s_per_thread: episodes as f64 * samples / wall / threads as f64,
        accuracy: acc,
        workload: Workload {
            experiment_toml: workload_text(s, duration, ""),
            candidates: (cs.iter())
                .map(|c| BenchCandidate {
                    kp: c.kp,
                    switched_gain: c.switched_gain,
                    switch_threshold: c.switch_threshold,
                    ki: c.ki,
                })
                .collect(),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reported_workload_is_the_episodes_bench_times() {
        let r = bench(3, 2, 0.5, false).expect("bench");
        let w = &r.workload;
        assert_eq!(w.candidates.len(), 3);
        // the experiment and candidates as another evaluator would take them from the JSON
        let e = Experiment::from_str(&w.experiment_toml, Path::new("bench.toml"), &[])
            .expect("the workload's experiment loads");
        let ctrls: Vec<ControllerConfig> = (w.candidates.iter())
            .map(|c| {
                let keys = [
                    ("kp", c.kp),
                    ("switched_gain", c.switched_gain),
                    ("switch_threshold", c.switch_threshold),
                    ("ki", c.ki),
                ]
                .map(|(k, v)| (k.to_string(), format!("{v:?}")));
                crate::ops::candidate_with(&e, &keys).expect("candidate")
            })
            .collect();
        let (exp, sc, cs) = workload(3, 2, 0.5).expect("workload");
        assert_eq!(ctrls, cs);
        let theirs = crate::ops::evaluate(&e, &ctrls, Some(2), None).expect("evaluate");
        let ours = all(&exp, &sc, &cs);
        for (k, c) in theirs.results.iter().enumerate() {
            let episodes = &ours[2 * k..2 * k + 2];
            let again = crate::eval::score_episodes(&exp, episodes, &[]).1;
            assert_eq!(c.aggregate(), Some(&again), "candidate {k}");
        }
    }
}
