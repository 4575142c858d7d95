//! `compare`: several runs side by side (gains, objectives, margins, settling) and an overlay of
//! their nominal step responses.

use std::path::{Path, PathBuf};

use ehatune_sim::episode::{run as simulate_episode, Recorder};
use serde::Serialize;

use crate::experiment::Experiment;
use crate::plots::{self, Line};
use crate::runfolder::{self, Summary};
use crate::words::length;

/// One run of a comparison.
#[derive(Debug, Clone, Serialize)]
pub struct Compared {
    /// The run folder.
    pub dir: PathBuf,
    /// Its experiment's name.
    pub experiment: String,
    /// The command that made it (`tune`, `sweep`, ...).
    pub command: String,
    /// The row of its evaluations.csv compared (its best unless asked for another:
    /// `RUN_DIR#ROW`).
    pub candidate: usize,
    /// The best controller's free parameters, SI.
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// Objective, held-out objective, settling, margins of the best.
    pub summary: Summary,
    /// The percentile its summary's settling percentile is at.
    pub percentile: f64,
    /// The step the overlay shows, m.
    pub step_m: f64,
    /// The reference at the end of the step response, m.
    pub target_m: f64,
    /// The nominal step response: (t s, x m).
    #[serde(skip)]
    pub response: Vec<(f64, f64)>,
}

/// A run folder, or `RUN_DIR#ROW` for a row of it other than its best (a front point): the
/// folder and the row. A folder whose own name holds `#` is taken whole.
pub fn parse_run(arg: &Path) -> anyhow::Result<(PathBuf, Option<usize>)> {
    let text = arg.to_string_lossy();
    match text.rsplit_once('#') {
        Some((dir, row)) if !arg.exists() => {
            let n = row.parse::<usize>().map_err(|_| {
                crate::error::UsageError::new(format!(
                    "{text}: after `#` comes a row of the run's evaluations.csv (a whole number), not `{row}`"
                ))
            })?;
            Ok((PathBuf::from(dir), Some(n)))
        }
        _ => Ok((arg.to_path_buf(), None)),
    }
}

/// Loads every run (`RUN_DIR`, or `RUN_DIR#ROW` for one of its rows, see [`parse_run`]) and
/// simulates its controller on its nominal plant over a step (the experiment's own
/// reference if it steps, else the largest step its scenarios draw, else 10 mm). A row
/// asked for by number (the best's too) is scored on the run's tuning and held-out sets,
/// soaked, as its best.json scores the best.
pub fn compare(args: &[PathBuf]) -> anyhow::Result<Vec<Compared>> {
    let mut out = Vec::with_capacity(args.len());
    for arg in args {
        let (dir, row) = parse_run(arg)?;
        let dir = &dir;
        let data = runfolder::load(dir)?;
        if data.manifest.command == runfolder::Mode::Fit {
            return Err(crate::error::UsageError::new(format!(
                "{} is a fit run: compare takes runs that tuned a controller (tune, sweep)",
                dir.display()
            ))
            .into());
        }
        let exp = &data.exp;
        let c = &exp.config;
        let (candidate, parameters, controller, summary) = match row {
            Some(n) => {
                if !data.best.calibration_sets.is_empty() {
                    return Err(crate::error::UsageError::new(format!(
                        "{}: a calibration's rows are plants, not controllers; compare its best",
                        dir.display()
                    ))
                    .into());
                }
                let space = crate::search::SearchSpace::new(&c.search, &c.controller);
                let values = runfolder::evaluations::candidate_values(
                    &dir.join(runfolder::EVALUATIONS),
                    n,
                    &space.names,
                )?;
                let ctrl = space.controller(&values);
                let summary = crate::run::summary_of(
                    crate::distribute::Dist::LOCAL,
                    exp,
                    &ctrl,
                    c.scenarios.count,
                )?;
                let parameters = space.names.iter().cloned().zip(values).collect();
                (n, parameters, ctrl, summary)
            }
            None => (
                data.best.index,
                data.best.parameters.clone(),
                data.controller().clone(),
                data.best.summary.clone(),
            ),
        };
        let step_m = super::figures::representative_step_m(exp).unwrap_or(0.01);
        let mut cfg = c.clone();
        if !cfg.reference.steps.iter().any(|s| s.size != 0.0) {
            cfg.reference.steps = vec![ehatune_sim::prelude::Step {
                time_s: 0.0,
                size: step_m,
            }];
            cfg.disturbance = Default::default();
        }
        let step_exp = Experiment::from_config(cfg, &exp.path)?;
        let mut r = Recorder::default();
        simulate_episode(&step_exp.nominal_setup(), &controller, &mut r);
        out.push(Compared {
            dir: dir.clone(),
            experiment: exp.name.clone(),
            command: data.manifest.command.command().to_owned(),
            candidate,
            parameters,
            summary,
            percentile: c.objective.percentile,
            step_m,
            target_m: r.samples.last().map_or(0.0, |s| s.x_ref_m),
            response: r.samples.iter().map(|s| (s.t_s, s.x_m)).collect(),
        });
    }
    Ok(out)
}

/// The overlay of the runs' step responses, and a zoom to ±10 µm of each target.
pub fn plot(path: &Path, runs: &[Compared], labels: &[String]) -> anyhow::Result<()> {
    let same_step = runs.windows(2).all(|w| w[0].step_m == w[1].step_m);
    let panel = |zoom: bool| -> Vec<Line> {
        runs.iter()
            .zip(labels)
            .enumerate()
            .map(|(i, (r, label))| {
                let target = r.target_m;
                Line {
                    label: if same_step {
                        label.clone()
                    } else {
                        format!("{label} ({} step)", length(r.step_m))
                    },
                    points: r
                        .response
                        .iter()
                        .map(|&(t, x)| {
                            if zoom {
                                (t, (x - target) * 1e6)
                            } else {
                                (t, x * 1e3)
                            }
                        })
                        .collect(),
                    color: i,
                    steps: false,
                    dashed: false,
                }
            })
            .collect()
    };
    let title = if same_step {
        format!(
            "{} step on each run's nominal plant",
            length(runs.first().map_or(0.01, |r| r.step_m))
        )
    } else {
        "each run's step on its nominal plant".to_owned()
    };
    let p = [
        plots::Panel {
            title: "position".into(),
            y_label: "position (mm)".into(),
            lines: panel(false),
            y_range: None,
            guides: vec![],
        },
        plots::Panel {
            title: "zoom: ±10 µm around the target".into(),
            y_label: "position − target (µm)".into(),
            lines: panel(true),
            y_range: Some((-10.0, 10.0)),
            guides: vec![(1.0, "+1 µm".into()), (-1.0, "−1 µm".into())],
        },
    ];
    plots::panels(path, &title, "time (s)", &p)
}
