//! The paper's experiments as a reference problem: the table of its numbers against ehatune's,
//! each row with its tolerance, and the calibration objective built on it.
//!
//! This is what `ehatune paper` reports and what a friction calibration minimises, so it runs
//! no figure, what-if or study: those are `crate::paper`, above the search.
//! The paper is Habibi et al., *Effect of controller in reducing steady-state error due to
//! flow and force disturbances in the EHA*; `docs/paper.md` summarises what ehatune uses of it.
//!
//! - [`table`]: the rows, one function per experiment;
//! - [`Runner`]: the paper's files with global overrides;
//! - [`measure_blows`]: a hammer blow measured as the paper measured it.

mod table;

use std::path::PathBuf;

use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::episode::Sample;
use serde::Serialize;

use crate::experiment::{Experiment, InputError};
use crate::simulate::simulate;

pub use table::{table, Table, Traces};

/// The experiment file every calibration override is checked against first.
pub const PROBE_FILE: &str = "p585.toml";

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// What is compared.
    pub what: String,
    /// Where in the paper.
    pub source: String,
    /// The paper's value.
    pub paper: String,
    /// ehatune's value.
    pub ehatune: String,
    /// The tolerance or band.
    pub tolerance: String,
    /// Whether ehatune is inside it.
    pub pass: bool,
}

/// One hammer blow, measured as the paper measured it: the peak change of the hydraulic force
/// A·ΔP from its value just before the blow, and the largest |position − target|, both within
/// 100 ms of the blow (or up to the next one); and the time back within the band.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Blow {
    /// When the blow starts, s.
    pub time_s: f64,
    /// Peak |A·ΔP − A·ΔP before the blow|, N.
    pub peak_hydraulic_force_n: f64,
    /// Peak |x − x_d| (true position), m.
    pub peak_displacement_m: f64,
    /// Time from the blow until the reading is back within the band for good (to the next
    /// blow or the end), s; `None` if it is not.
    pub recovery_s: Option<f64>,
}

/// Measures each disturbance event of an episode as a hammer blow (see [`Blow`]).
/// `recovery` is the metrics' per-event recovery time, in the same order as `events`.
pub fn measure_blows(
    samples: &[Sample],
    events: &[f64],
    recovery: &[Option<f64>],
    area_m2: f64,
) -> Vec<Blow> {
    events
        .iter()
        .enumerate()
        .map(|(j, &t0)| {
            let t1 = events
                .get(j + 1)
                .copied()
                .unwrap_or(f64::INFINITY)
                .min(t0 + 0.1);
            let base = samples
                .iter()
                .take_while(|x| x.t_s <= t0 + 1e-12)
                .last()
                .map_or(0.0, |x| x.dp_pa);
            let window = samples.iter().filter(|x| x.t_s > t0 && x.t_s <= t1);
            let (mut f, mut d) = (0.0_f64, 0.0_f64);
            for x in window {
                f = f.max(((x.dp_pa - base) * area_m2).abs());
                d = d.max((x.x_m - x.x_ref_m).abs());
            }
            Blow {
                time_s: t0,
                peak_hydraulic_force_n: f,
                peak_displacement_m: d,
                recovery_s: recovery.get(j).copied().flatten(),
            }
        })
        .collect()
}

/// The calibration objective of a paper table: one per failing row, plus a tenth of the
/// relative distance of the headline times to the paper's (NL-I 3.5 s, NL-P 1.5 s, hammer 1 s,
/// P 585 rise 0.3 s). Lower is better; a set passing every row scores below 0.4.
pub fn calibration_objective(t: &Table) -> f64 {
    let fails = t.rows.iter().filter(|x| !x.pass).count() as f64;
    let h = |k: &str| t.headline.get(k).copied().unwrap_or(0.0);
    let rel = |x: f64, target: f64| (x - target).abs() / target;
    fails
        + 0.1
            * (rel(h("nl_i_500_on_target_s"), 3.5)
                + rel(h("nl_p_on_target_s"), 1.5)
                + rel(h("hammer_recovery_mean_s"), 1.0)
                + rel(h("p585_rise_time_s"), 0.3))
}

/// Checks that a calibration's fixed overrides (`[calibration] sets`) apply to the paper's
/// experiments, naming `calibration.sets` in the error.
pub fn check_calibration_sets(exp: &Experiment) -> Result<(), InputError> {
    let (Some(dir), Some(c)) = (exp.calibration_dir(), &exp.config.calibration) else {
        return Ok(());
    };
    if c.sets.is_empty() {
        return Ok(());
    }
    let probe = dir.join(PROBE_FILE);
    match Experiment::load(&probe, &c.sets) {
        Ok(_) => Ok(()),
        Err(err) => Err(InputError::Key {
            path: exp.path.clone(),
            key: "calibration.sets".into(),
            message: format!("does not apply to {}: {err}", probe.display()),
        }),
    }
}

fn row(what: &str, source: &str, paper: &str, ehatune: String, tolerance: &str, pass: bool) -> Row {
    Row {
        what: what.into(),
        source: source.into(),
        paper: paper.into(),
        ehatune,
        tolerance: tolerance.into(),
        pass,
    }
}

/// Micrometres with two decimals.
pub fn us(x: f64) -> String {
    format!("{:.2} µm", x * 1e6)
}

/// Seconds with three decimals, or "never".
pub fn secs(x: Option<f64>) -> String {
    x.map(|t| format!("{t:.3} s"))
        .unwrap_or_else(|| "never".into())
}

/// Loads and runs the paper's experiment files with global overrides.
pub struct Runner {
    /// Folder of the paper's experiment files.
    pub dir: PathBuf,
    /// Overrides applied to every file (friction keys skip the linear-plant ones).
    pub global: Vec<String>,
}

impl Runner {
    /// Loads a paper experiment with the global overrides, then `sets`. The two linear-plant
    /// experiments (their file says `friction.model = "none"`: the paper's Eqs. 11 and 15) do
    /// not take `friction.*` overrides, so a friction calibration leaves them frictionless.
    pub fn load(&self, file: &str, sets: &[&str]) -> anyhow::Result<Experiment> {
        let path = self.dir.join(file);
        let frictionless = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| t.parse::<toml::Table>().ok())
            .and_then(|t| {
                t.get("friction")?
                    .get("model")?
                    .as_str()
                    .map(|m| m == "none")
            })
            .unwrap_or(false);
        let mut all: Vec<String> = self
            .global
            .iter()
            .filter(|s| !(frictionless && s.trim_start().starts_with("friction.")))
            .cloned()
            .collect();
        all.extend(sets.iter().map(|s| s.to_string()));
        Ok(Experiment::load(&path, &all)?)
    }

    /// The nominal episode of `file` with `sets`: its metrics and every sample.
    pub fn run(&self, file: &str, sets: &[&str]) -> anyhow::Result<(EpisodeMetrics, Vec<Sample>)> {
        let (r, s) = simulate(&self.load(file, sets)?, true);
        Ok((r.metrics, s))
    }

    /// `hammer.toml` with `sets`, its blows measured.
    pub fn hammer(&self, sets: &[&str]) -> anyhow::Result<(Vec<Blow>, Vec<Sample>)> {
        let e = self.load("hammer.toml", sets)?;
        let (r, s) = simulate(&e, true);
        let blows = measure_blows(
            &s,
            &e.event_times(),
            &r.metrics.recovery_times_s,
            e.config.plant.area,
        );
        Ok((blows, s))
    }
}

/// One value per blow, joined with "/".
pub fn joined(blows: &[Blow], f: impl Fn(&Blow) -> String) -> String {
    blows.iter().map(f).collect::<Vec<_>>().join("/")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_s: f64, x_m: f64, dp_pa: f64) -> Sample {
        Sample {
            k: (t_s * 1e3).round() as usize,
            t_s,
            x_m,
            x_meas_m: x_m,
            error_m: -x_m,
            dp_pa,
            ..Sample::default()
        }
    }

    #[test]
    fn blows_are_measured_from_the_pressure_before_each_and_within_its_window() {
        // 1 ms samples, ΔP 1e4 Pa at rest; blow 1 at 0.1 s adds a 6e4 Pa spike and moves the
        // load 20 µm; blow 2 at 0.15 s takes ΔP 2e4 Pa down and the load 3 µm back
        let area = 5e-4;
        let mut s = vec![];
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            let (x, dp) = match k {
                101..=104 => (20e-6, 7e4),
                151..=152 => (-3e-6, -1e4),
                300 => (50e-6, 9e5), // after blow 2's 100 ms window: not counted
                _ => (0.0, 1e4),
            };
            s.push(sample(t, x, dp));
        }
        let b = measure_blows(&s, &[0.1, 0.15], &[Some(0.2), None], area);
        assert_eq!(b.len(), 2);
        // window of blow 1 ends at blow 2
        assert!(
            (b[0].peak_hydraulic_force_n - 6e4 * area).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b[0].peak_displacement_m - 20e-6).abs() < 1e-15);
        assert_eq!(b[0].recovery_s, Some(0.2));
        assert!(
            (b[1].peak_hydraulic_force_n - 2e4 * area).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b[1].peak_displacement_m - 3e-6).abs() < 1e-15);
        assert_eq!(b[1].recovery_s, None);
    }
}
