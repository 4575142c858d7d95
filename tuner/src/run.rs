//! `ehatune sweep` and `ehatune tune`: the results folder and the search itself.
//!
//! A run writes `results/<experiment>/<run-id>/` (or `--out DIR`):
//! - `evaluations.csv`: one row per evaluated candidate, in evaluation order, written and
//!   flushed batch by batch as results come in; no wall-clock columns, so it is reproducible
//!   byte for byte;
//! - `history.csv`: the best objective after each evaluation batch;
//! - `best.json`: the best feasible candidate, its objective on the tuning scenarios and on a
//!   held-out set (same size, another seed), and the paper's P 585 and NL-P as baselines;
//! - `manifest.json`: the resolved experiment, its SHA-256, seeds, versions, threads, timings.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use argmin::core::{CostFunction, Executor};
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::ParticleSwarm;
use argmin::solver::simulatedannealing::{Anneal, SimulatedAnnealing};
use ehatune_sim::prelude::ControllerConfig;
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution as _, StandardNormal};
use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::eval::{evaluate_many, CandidateResult};
use crate::experiment::Experiment;
use crate::scenarios::{draw_set, Scenario};
use crate::search::{Optimizer, SearchSpace};

/// Options of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// The run folder; default `results/<experiment>/<utc-time>`.
    pub out: Option<PathBuf>,
    /// Hide progress bars.
    pub quiet: bool,
    /// Worker threads actually used (for the manifest).
    pub threads: usize,
    /// Continue the run in `out` (which must hold its manifest and evaluations.csv).
    pub resume: bool,
}

/// Which command runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The design only.
    Sweep,
    /// The design, then the optimizer.
    Tune,
}

/// Seed of the held-out scenario set.
pub fn holdout_seed(seed: u64) -> u64 {
    seed.wrapping_add(0x9E37_79B9_7F4A_7C15)
}

/// One logged evaluation (what best selection and reports need).
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Evaluation index.
    pub index: usize,
    /// Stage that proposed it.
    pub stage: &'static str,
    /// Free-parameter values, SI.
    pub values: Vec<f64>,
    /// Objective (the scalar the optimizers minimise).
    pub objective: f64,
    /// Whether the constraints hold.
    pub feasible: bool,
}

struct Log {
    csv: std::io::BufWriter<std::fs::File>,
    history: std::io::BufWriter<std::fs::File>,
    rows: Vec<Row>,
    best: f64,
    progress: ProgressBar,
}

/// The evaluation context shared by the design and the optimizers.
struct Search<'a> {
    exp: &'a Experiment,
    space: SearchSpace,
    scenarios: Vec<Scenario>,
    log: Mutex<Log>,
    budget: usize,
    stage: Mutex<&'static str>,
    anneal_rng: Mutex<ChaCha8Rng>,
    cache: Vec<CachedRow>,
    /// The paper's experiments, for a calibration search.
    calibration: Option<PathBuf>,
    /// Relative perturbation of a robust calibration and how its runs combine.
    perturbation: (f64, crate::experiment::PerturbationStat),
    /// Fixed overrides of a calibration, before the free parameters.
    fixed_sets: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
#[error("evaluation budget reached")]
struct BudgetReached;

/// The run was stopped by SIGINT or SIGTERM; what was finished is on disk.
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted after {evaluations} evaluations; continue with: ehatune {command} --resume {dir}"
)]
pub struct Interrupted {
    /// Evaluations on disk.
    pub evaluations: usize,
    /// `tune` or `sweep`.
    pub command: &'static str,
    /// The run folder.
    pub dir: String,
}

#[derive(Debug, thiserror::Error)]
#[error("stop requested")]
struct StopRequested;

/// Set by the SIGINT/SIGTERM handler; checked between evaluation batches (each well under a
/// second), so a run stops about a second after the signal.
pub static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Installs the SIGINT/SIGTERM handler (a second signal exits at once with code 130).
pub fn install_interrupt_handler() {
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nstopping after the current batch (press Ctrl-C again to abort now)...");
    });
}

/// A row already on disk, reused when a run is resumed.
#[derive(Debug, Clone, PartialEq)]
pub struct CachedRow {
    /// The parameter fields as written.
    pub values_text: Vec<String>,
    /// Objective.
    pub objective: f64,
    /// Feasibility.
    pub feasible: bool,
}

/// Reads the whole rows of an evaluations.csv for resuming: a torn last line (no newline, or
/// the wrong number of fields) and anything after it are dropped, and the file is truncated
/// to the whole rows.
pub fn recover_rows(path: &Path, header: &str, dim: usize) -> anyhow::Result<Vec<CachedRow>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    let fields = header.split(',').count();
    let mut keep = 0usize;
    let mut rows = vec![];
    let mut lines = text.split_inclusive('\n');
    match lines.next() {
        Some(h) if h.trim_end_matches('\n') == header && h.ends_with('\n') => keep += h.len(),
        Some(h) => anyhow::bail!(
            "{}: header `{}` does not match this experiment's; was the experiment changed?",
            path.display(),
            h.trim_end()
        ),
        None => anyhow::bail!("{}: empty", path.display()),
    }
    for line in lines {
        if !line.ends_with('\n') {
            break; // torn by a kill mid-write
        }
        let f: Vec<&str> = line.trim_end_matches('\n').split(',').collect();
        if f.len() != fields || f[0] != rows.len().to_string() {
            break;
        }
        let Ok(objective) = f[2 + dim].parse::<f64>() else {
            break;
        };
        rows.push(CachedRow {
            values_text: f[2..2 + dim].iter().map(|x| x.to_string()).collect(),
            objective,
            feasible: f[4 + dim] == "true",
        });
        keep += line.len();
    }
    if keep < bytes.len() {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        f.set_len(keep as u64)
            .with_context(|| format!("cannot truncate {}", path.display()))?;
        eprintln!(
            "resume: discarded {} bytes of a torn last row of {}",
            bytes.len() - keep,
            path.display()
        );
    }
    Ok(rows)
}

impl Search<'_> {
    fn evaluated(&self) -> usize {
        self.log.lock().map(|l| l.rows.len()).unwrap_or(usize::MAX)
    }

    /// Evaluates points of the unit cube as one batch; logs and returns their objectives.
    fn batch(&self, points: &[Vec<f64>]) -> anyhow::Result<Vec<f64>> {
        let done = self.evaluated();
        if done >= self.budget {
            return Err(BudgetReached.into());
        }
        let points = &points[..points.len().min(self.budget - done)];
        // rows already on disk (a resumed run) are replayed, not re-evaluated
        let cached = self.cache.len().saturating_sub(done).min(points.len());
        if cached < points.len() && INTERRUPTED.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(StopRequested.into());
        }
        let ctrls: Vec<ControllerConfig> = points[cached..]
            .iter()
            .map(|u| self.space.decode(u))
            .collect();
        let results = match &self.calibration {
            None => evaluate_many(self.exp, &ctrls, &self.scenarios),
            Some(dir) => calibrate_many(
                dir,
                &self.space,
                &points[cached..],
                self.perturbation,
                &self.fixed_sets,
            ),
        };
        let stage = *self.stage.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
        let mut log = self.log.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
        let mut out = Vec::with_capacity(points.len());
        for (k, u) in points.iter().enumerate() {
            let index = log.rows.len();
            let values = self.space.values(u);
            let (objective, feasible) = if k < cached {
                let c = &self.cache[index];
                let text: Vec<String> = values.iter().map(|v| v.to_string()).collect();
                if text != c.values_text {
                    anyhow::bail!(
                        "resume: row {index} of evaluations.csv is not the candidate the search proposes now ({:?} vs {:?}); was the experiment or ehatune changed?",
                        c.values_text,
                        text
                    );
                }
                (c.objective, c.feasible)
            } else {
                let r = &results[k - cached];
                write_row(&mut log.csv, index, stage, &values, r)?;
                (r.score.objective, r.score.feasible)
            };
            out.push(objective);
            if objective < log.best {
                log.best = objective;
            }
            log.rows.push(Row {
                index,
                stage,
                values,
                objective,
                feasible,
            });
        }
        let (n, best) = (log.rows.len(), log.best);
        writeln!(log.history, "{n},{stage},{best}")?;
        log.csv.flush()?;
        log.history.flush()?;
        log.progress.set_position(n as u64);
        if out.len() < points.len() {
            return Err(BudgetReached.into());
        }
        Ok(out)
    }
}

impl CostFunction for Search<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.batch(std::slice::from_ref(p))?[0])
    }

    fn bulk_cost<P>(&self, params: &[P]) -> Result<Vec<f64>, argmin::core::Error>
    where
        P: std::borrow::Borrow<Vec<f64>> + argmin::core::SyncAlias,
    {
        let pts: Vec<Vec<f64>> = params.iter().map(|p| p.borrow().clone()).collect();
        self.batch(&pts)
    }
}

impl Anneal for Search<'_> {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    type Float = f64;

    fn anneal(&self, p: &Vec<f64>, extent: f64) -> Result<Vec<f64>, argmin::core::Error> {
        let mut rng = self
            .anneal_rng
            .lock()
            .map_err(|_| anyhow::anyhow!("poisoned"))?;
        // the temperature falls from 1; steps shrink with it, kept inside the cube
        let scale = 0.15 * extent.clamp(0.05, 1.0);
        Ok(p.iter()
            .map(|x| {
                let z: f64 = StandardNormal.sample(&mut *rng);
                (x + scale * z).clamp(0.0, 1.0)
            })
            .collect())
    }
}

fn opt(x: Option<f64>) -> String {
    x.map(|v| v.to_string()).unwrap_or_default()
}

fn csv_header(names: &[String]) -> String {
    let mut h = vec!["index".to_owned(), "stage".to_owned()];
    h.extend(names.iter().cloned());
    h.extend(
        [
            "objective",
            "raw_objective",
            "feasible",
            "min_gain_margin_db",
            "min_phase_margin_deg",
            "settling_time_s_median",
            "settling_time_s_p90",
            "settling_time_s_worst",
            "limit_cycle_rate",
            "unsettled_rate",
            "diverged_rate",
            "limit_cycle_amplitude_m_worst",
            "max_abs_error_tail_m_worst",
            "overshoot_pct_worst",
            "recovery_time_s_mean",
            "peak_u_v_worst",
            "saturation_fraction_worst",
        ]
        .map(String::from),
    );
    h.join(",")
}

fn write_row(
    w: &mut impl Write,
    index: usize,
    stage: &str,
    values: &[f64],
    r: &CandidateResult,
) -> std::io::Result<()> {
    let a = &r.aggregate;
    let st = |n: &str| a.stats(n).copied();
    let s = st("settling_time_s");
    let mut f: Vec<String> = vec![index.to_string(), stage.to_owned()];
    f.extend(values.iter().map(|v| v.to_string()));
    f.extend([
        r.score.objective.to_string(),
        r.score.raw.to_string(),
        r.score.feasible.to_string(),
        opt(r.min_gain_margin_db),
        opt(r.min_phase_margin_deg),
        opt(s.map(|s| s.median)),
        opt(s.map(|s| s.p)),
        opt(s.map(|s| s.worst)),
        a.limit_cycle_rate.to_string(),
        a.unsettled_rate.to_string(),
        a.diverged_rate.to_string(),
        opt(st("limit_cycle_amplitude_m").map(|s| s.worst)),
        opt(st("max_abs_error_tail_m").map(|s| s.worst)),
        opt(st("overshoot_pct").map(|s| s.worst)),
        opt(st("recovery_time_s").map(|s| s.mean)),
        opt(st("peak_u_v").map(|s| s.worst)),
        opt(st("saturation_fraction").map(|s| s.worst)),
    ]);
    writeln!(w, "{}", f.join(","))
}

/// Summary of one controller on the tuning and held-out sets.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Summary {
    /// Objective on the tuning scenarios.
    pub objective: f64,
    /// Objective on the held-out scenarios.
    pub holdout_objective: f64,
    /// Whether the constraints hold.
    pub feasible: bool,
    /// Settling time median over the tuning scenarios, s (penalised: duration if unsettled).
    pub settling_time_s_median: f64,
    /// Settling time p90, s.
    pub settling_time_s_p90: f64,
    /// Fraction of tuning scenarios with a limit cycle.
    pub limit_cycle_rate: f64,
    /// Fraction not settled.
    pub unsettled_rate: f64,
    /// Smallest gain margin over the controller's regions, dB.
    pub min_gain_margin_db: Option<f64>,
    /// Smallest phase margin, degrees.
    pub min_phase_margin_deg: Option<f64>,
}

fn summary(t: &CandidateResult, h: &CandidateResult) -> Summary {
    let s = t.aggregate.stats("settling_time_s").copied();
    Summary {
        objective: t.score.objective,
        holdout_objective: h.score.objective,
        feasible: t.score.feasible,
        settling_time_s_median: s.map(|s| s.median).unwrap_or(0.0),
        settling_time_s_p90: s.map(|s| s.p).unwrap_or(0.0),
        limit_cycle_rate: t.aggregate.limit_cycle_rate,
        unsettled_rate: t.aggregate.unsettled_rate,
        min_gain_margin_db: t.min_gain_margin_db,
        min_phase_margin_deg: t.min_phase_margin_deg,
    }
}

/// `best.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Best {
    /// Experiment name.
    pub experiment: String,
    /// Row of `evaluations.csv`.
    pub index: usize,
    /// Stage that found it.
    pub stage: String,
    /// Free parameters by name, SI.
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// The full controller, as `[controller]` of an experiment file.
    pub controller: ControllerConfig,
    /// Objective on the tuning scenarios.
    pub objective: f64,
    /// Objective on the held-out scenarios.
    pub holdout_objective: f64,
    /// False when no candidate met the constraints (this is then the least bad one).
    pub feasible: bool,
    /// Details on the tuning and held-out sets.
    pub summary: Summary,
    /// The paper's controllers on the same scenarios: `p585` and `nl_p`.
    pub baselines: std::collections::BTreeMap<String, Summary>,
    /// For a calibration: the best parameters as `--set` overrides of the paper experiments.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub calibration_sets: Vec<String>,
}

/// A calibration row as a candidate result (no scenarios were run for it).
fn calibration_result(ctrl: &ControllerConfig, row: &Row) -> CandidateResult {
    CandidateResult {
        controller: ctrl.clone(),
        score: calibration_score(row.objective, row.feasible),
        aggregate: ehatune_objectives::Aggregate::new(&[], 1.0, 1.0, 90.0, 0.9),
        min_gain_margin_db: None,
        min_phase_margin_deg: None,
    }
}

fn calibration_score(objective: f64, feasible: bool) -> ehatune_objectives::Score {
    ehatune_objectives::Score {
        objective,
        raw: objective,
        feasible,
        violations: ehatune_objectives::aggregate::Violations {
            gain_margin_db: 0.0,
            phase_margin_deg: 0.0,
            saturation_fraction: 0.0,
            peak_dp: 0.0,
        },
    }
}

/// Scores calibration candidates (points of the unit cube) by running the paper's experiments
/// with their overrides, in parallel over candidates. A set the experiments reject (e.g.
/// static below Coulomb friction) is infeasible with a finite penalty. With a perturbation
/// p > 0 the objective is the mean (or worst) over a central composite design around the
/// set: the set itself, each free parameter alone at (1 ± p) times its value, and every corner
/// of the ±p box (1 + 2n + 2ⁿ paper runs).
fn calibrate_many(
    dir: &Path,
    space: &SearchSpace,
    points: &[Vec<f64>],
    perturbation: (f64, crate::experiment::PerturbationStat),
    fixed_sets: &[String],
) -> Vec<CandidateResult> {
    use rayon::prelude::*;
    points
        .par_iter()
        .map(|u| {
            let (objective, feasible) =
                calibration_objective(dir, space, u, perturbation, fixed_sets);
            CandidateResult {
                controller: space.decode(u),
                score: calibration_score(objective, feasible),
                aggregate: ehatune_objectives::Aggregate::new(&[], 1.0, 1.0, 90.0, 0.9),
                min_gain_margin_db: None,
                min_phase_margin_deg: None,
            }
        })
        .collect()
}

/// The (robust) calibration objective of one point and whether every set of it was valid.
pub fn calibration_objective(
    dir: &Path,
    space: &SearchSpace,
    u: &[f64],
    (perturbation, stat): (f64, crate::experiment::PerturbationStat),
    fixed_sets: &[String],
) -> (f64, bool) {
    let nominal = space.values(u);
    let mut sets = vec![nominal.clone()];
    if perturbation > 0.0 {
        let n = nominal.len();
        // a central composite design: each parameter alone at 1 ± p, then every corner
        for i in 0..n {
            for f in [1.0 - perturbation, 1.0 + perturbation] {
                let mut v = nominal.clone();
                v[i] *= f;
                sets.push(v);
            }
        }
        for corner in 0..(1_usize << n.min(12)) {
            let v = nominal
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    x * if corner >> i & 1 == 1 {
                        1.0 + perturbation
                    } else {
                        1.0 - perturbation
                    }
                })
                .collect();
            sets.push(v);
        }
    }
    use rayon::prelude::*;
    let n = sets.len() as f64;
    // in parallel (a Nelder-Mead step scores one point at a time); gathered in order
    let objectives: Vec<Option<f64>> = sets
        .par_iter()
        .map(|v| {
            let mut all = fixed_sets.to_vec();
            all.extend(space.overrides(v));
            crate::reference::table(dir, &all)
                .ok()
                .map(|t| crate::reference::calibration_objective(&t))
        })
        .collect();
    let (mut worst, mut sum) = (0.0_f64, 0.0);
    for o in objectives {
        let Some(o) = o else {
            return (1e6, false);
        };
        worst = worst.max(o);
        sum += o;
    }
    match stat {
        crate::experiment::PerturbationStat::Mean => (sum / n, true),
        crate::experiment::PerturbationStat::Worst => (worst, true),
    }
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The run folder.
    pub dir: PathBuf,
    /// `best.json`'s content.
    pub best: Best,
    /// Every evaluation.
    pub rows: Vec<Row>,
    /// Candidates evaluated.
    pub evaluations: usize,
    /// Wall time, s.
    pub wall_s: f64,
}

fn utc_stamp(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // civil-from-days (Howard Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn run_dir(exp: &Experiment, out: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    let dir = match out {
        Some(d) => d.clone(),
        None => {
            let stamp: String = utc_stamp(std::time::SystemTime::now())
                .chars()
                .filter(|c| c.is_ascii_digit() || *c == 'T')
                .collect();
            let base = Path::new("results").join(&exp.name);
            let mut d = base.join(&stamp);
            let mut k = 2;
            while d.exists() {
                d = base.join(format!("{stamp}-{k}"));
                k += 1;
            }
            d
        }
    };
    if dir.exists()
        && std::fs::read_dir(&dir)
            .map(|mut r| r.next().is_some())
            .unwrap_or(true)
    {
        return Err(crate::error::UsageError::new(format!(
            "run folder {} already exists and is not empty; choose another --out",
            dir.display()
        ))
        .into());
    }
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create run folder {}", dir.display()))?;
    Ok(dir)
}

fn write_json(path: &Path, v: &impl Serialize) -> anyhow::Result<()> {
    let tmp = path.with_extension("json.tmp");
    let mut text = serde_json::to_string_pretty(v)?;
    text.push('\n');
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Canonical TOML of the resolved experiment and its SHA-256.
pub fn resolved(exp: &Experiment) -> (String, String) {
    let text = toml::to_string(&exp.config).unwrap_or_default();
    let hash = Sha256::digest(text.as_bytes());
    (text, hash.iter().map(|b| format!("{b:02x}")).collect())
}

/// Runs a sweep or a tune of a validated experiment.
pub fn run(exp: &Experiment, mode: Mode, opts: &RunOptions) -> anyhow::Result<Outcome> {
    crate::reference::check_calibration_sets(exp)?;
    let started = std::time::SystemTime::now();
    let t0 = Instant::now();
    let c = &exp.config;
    let seed = c.seed;
    let n_s = c.scenarios.count;
    let scenarios = draw_set(exp, seed, n_s)?;
    let holdout = draw_set(exp, holdout_seed(seed), n_s)?;
    let space = SearchSpace::new(&c.search, &c.controller);
    let design = space.design(&c.search, seed);
    let dir = if opts.resume {
        opts.out
            .clone()
            .ok_or_else(|| anyhow::anyhow!("resume needs the run folder"))?
    } else {
        run_dir(exp, &opts.out)?
    };
    let planned = design.len()
        + match (mode, c.search.optimizer) {
            (Mode::Sweep, _) => 0,
            (Mode::Tune, Optimizer::NelderMead) => {
                c.search.starts * (c.search.iterations as usize * 2 + space.dim() + 1)
            }
            (Mode::Tune, Optimizer::ParticleSwarm) => {
                c.search.particles * (c.search.iterations as usize + 1)
            }
            (Mode::Tune, Optimizer::SimulatedAnnealing) => c.search.iterations as usize + 1,
        };
    let budget = c.search.max_evaluations.unwrap_or(usize::MAX);
    let progress = if opts.quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        ProgressBar::hidden()
    } else {
        let p = ProgressBar::new(planned.min(budget) as u64);
        p.set_style(
            ProgressStyle::with_template(
                "{msg:>12} [{bar:32}] {pos}/{len} candidates · {per_sec} · ETA {eta}",
            )
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        p
    };
    let header = csv_header(&space.names);
    let csv_path = dir.join("evaluations.csv");
    let cache = if opts.resume {
        recover_rows(&csv_path, &header, space.dim())?
    } else {
        vec![]
    };
    let mut csv = if opts.resume {
        let f = std::fs::OpenOptions::new().append(true).open(&csv_path);
        std::io::BufWriter::new(
            f.with_context(|| format!("cannot append to {}", csv_path.display()))?,
        )
    } else {
        let f = std::fs::File::create(&csv_path)
            .with_context(|| format!("cannot write {}", csv_path.display()))?;
        let mut w = std::io::BufWriter::new(f);
        writeln!(w, "{header}")?;
        w
    };
    csv.flush()
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    let hist_path = dir.join("history.csv");
    let mut history = std::io::BufWriter::new(
        std::fs::File::create(&hist_path)
            .with_context(|| format!("cannot write {}", hist_path.display()))?,
    );
    writeln!(history, "evaluations,stage,best_objective")?;
    let (toml_text, sha) = resolved(exp);
    let resumed_from = opts.resume.then_some(cache.len());
    let manifest = |status: &str, evaluations: usize, episodes: usize| {
        let wall_s = t0.elapsed().as_secs_f64();
        serde_json::json!({
            "tool": "ehatune",
            "version": env!("CARGO_PKG_VERSION"),
            "git_commit": git_commit(),
            "rustc": env!("EHATUNE_RUSTC_VERSION"),
            "command": mode,
            "status": status,
            "experiment_name": exp.name,
            "experiment_file": exp.path.display().to_string(),
            "experiment_sha256": sha,
            "experiment": exp.config,
            "experiment_toml": toml_text,
            "seed": seed,
            "holdout_seed": holdout_seed(seed),
            "scenarios": n_s,
            "evaluations": evaluations,
            "resumed_from_evaluations": resumed_from,
            "episodes": episodes,
            "threads": opts.threads,
            "os": std::env::consts::OS,
            "arch": std::env::consts::ARCH,
            "started_utc": utc_stamp(started),
            "finished_utc": utc_stamp(std::time::SystemTime::now()),
            "wall_s": wall_s,
            "episodes_per_s": episodes as f64 / wall_s.max(1e-9),
        })
    };
    write_json(
        &dir.join("manifest.json"),
        &manifest("running", cache.len(), 0),
    )?;
    let search = Search {
        exp,
        space,
        scenarios,
        log: Mutex::new(Log {
            csv,
            history,
            rows: vec![],
            best: f64::INFINITY,
            progress: progress.clone(),
        }),
        budget,
        stage: Mutex::new("design"),
        anneal_rng: Mutex::new(ChaCha8Rng::seed_from_u64(seed ^ 0x00A1_1EA1)),
        cache,
        calibration: exp.calibration_dir(),
        perturbation: exp.calibration_perturbation(),
        fixed_sets: exp.calibration_fixed_sets(),
    };
    progress.set_message("design");
    let searched = (|| -> anyhow::Result<()> {
        for chunk in design.chunks(64) {
            match search.batch(chunk) {
                Ok(_) => {}
                Err(e) if e.is::<BudgetReached>() => break,
                Err(e) => return Err(e),
            }
        }
        if mode == Mode::Tune && search.space.dim() > 0 && search.evaluated() < budget {
            optimize(&search, seed)?;
        }
        Ok(())
    })();
    if let Err(e) = searched {
        progress.finish_and_clear();
        if e.is::<StopRequested>() {
            let n = search.evaluated();
            let fresh = n.saturating_sub(search.cache.len());
            if let Ok(mut log) = search.log.lock() {
                log.csv.flush()?;
                log.history.flush()?;
            }
            write_json(
                &dir.join("manifest.json"),
                &manifest("interrupted", n, fresh * n_s),
            )?;
            let command = if mode == Mode::Tune { "tune" } else { "sweep" };
            return Err(Interrupted {
                evaluations: n,
                command,
                dir: dir.display().to_string(),
            }
            .into());
        }
        return Err(e);
    }
    progress.finish_and_clear();
    let log = search
        .log
        .into_inner()
        .map_err(|_| anyhow::anyhow!("poisoned"))?;
    let rows = log.rows;
    let best_row = rows
        .iter()
        .filter(|r| r.feasible)
        .min_by(|a, b| a.objective.total_cmp(&b.objective))
        .or_else(|| {
            rows.iter()
                .min_by(|a, b| a.objective.total_cmp(&b.objective))
        })
        .ok_or_else(|| anyhow::anyhow!("no candidate was evaluated"))?;
    // the best and the baselines on both sets
    let best_ctrl = search.space.controller(&best_row.values);
    let parameters = search
        .space
        .names
        .iter()
        .cloned()
        .zip(best_row.values.iter().copied())
        .collect();
    let mut best = Best {
        experiment: exp.name.clone(),
        index: best_row.index,
        stage: best_row.stage.to_owned(),
        parameters,
        controller: best_ctrl.clone(),
        objective: best_row.objective,
        holdout_objective: best_row.objective,
        feasible: best_row.feasible,
        summary: Summary::default(),
        baselines: Default::default(),
        calibration_sets: vec![],
    };
    let mut extra_episodes = 0;
    if search.calibration.is_some() {
        // a calibration has no controller to compare: the objective is the paper table's
        let r = calibration_result(&best_ctrl, best_row);
        best.summary = summary(&r, &r);
        best.calibration_sets = search.fixed_sets.clone();
        best.calibration_sets
            .extend(search.space.overrides(&best_row.values));
    } else {
        let mut ctrls = vec![best_ctrl];
        let bl = crate::eval::baselines(exp);
        ctrls.extend(bl.iter().map(|b| b.1.clone()));
        let on_tuning = evaluate_many(exp, &ctrls, &search.scenarios);
        let on_holdout = evaluate_many(exp, &ctrls, &holdout);
        best.holdout_objective = on_holdout[0].score.objective;
        best.summary = summary(&on_tuning[0], &on_holdout[0]);
        best.baselines = bl
            .iter()
            .enumerate()
            .map(|(i, b)| {
                (
                    b.0.to_owned(),
                    summary(&on_tuning[i + 1], &on_holdout[i + 1]),
                )
            })
            .collect();
        extra_episodes = 2 * ctrls.len() * n_s;
    }
    write_json(&dir.join("best.json"), &best)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let episodes = rows.len() * n_s + extra_episodes;
    write_json(
        &dir.join("manifest.json"),
        &manifest("complete", rows.len(), episodes),
    )?;
    Ok(Outcome {
        dir,
        best,
        evaluations: rows.len(),
        rows,
        wall_s,
    })
}

/// The commit the binary was built from (when built from a git checkout).
fn git_commit() -> Option<String> {
    let c = env!("EHATUNE_GIT_COMMIT");
    (!c.is_empty()).then(|| c.to_owned())
}

fn optimize(search: &Search<'_>, seed: u64) -> anyhow::Result<()> {
    let cfg = &search.exp.config.search;
    let d = search.space.dim();
    let finish = |r: Result<(), argmin::core::Error>| match r {
        Err(e) if e.is::<BudgetReached>() => Ok(()),
        other => other,
    };
    match cfg.optimizer {
        Optimizer::NelderMead => {
            if let Ok(mut s) = search.stage.lock() {
                *s = "nelder-mead";
            }
            // starts: the best design points, feasible first, distinct
            let mut order: Vec<(bool, f64, Vec<f64>)> = {
                let log = search.log.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
                log.rows
                    .iter()
                    .map(|r| (!r.feasible, r.objective, unit(&search.space, &r.values)))
                    .collect()
            };
            order.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
            order.dedup_by(|a, b| a.2 == b.2);
            for (_, _, u0) in order.into_iter().take(cfg.starts) {
                let simplex = simplex(&u0, 0.1);
                let solver = NelderMead::new(simplex).with_sd_tolerance(1e-6)?;
                let r = Executor::new(SearchRef(search), solver)
                    .configure(|s| s.max_iters(cfg.iterations))
                    .run()
                    .map(|_| ());
                finish(r)?;
                if search.evaluated() >= search.budget {
                    break;
                }
            }
        }
        Optimizer::ParticleSwarm => {
            if let Ok(mut s) = search.stage.lock() {
                *s = "particle-swarm";
            }
            let solver = ParticleSwarm::new((vec![0.0; d], vec![1.0; d]), cfg.particles)
                .with_rng_generator(ChaCha8Rng::seed_from_u64(seed));
            let r = Executor::new(SearchRef(search), solver)
                .configure(|s| s.max_iters(cfg.iterations))
                .run()
                .map(|_| ());
            finish(r)?;
        }
        Optimizer::SimulatedAnnealing => {
            if let Ok(mut s) = search.stage.lock() {
                *s = "annealing";
            }
            let u0 = {
                let log = search.log.lock().map_err(|_| anyhow::anyhow!("poisoned"))?;
                log.rows
                    .iter()
                    .min_by(|a, b| {
                        (!a.feasible, a.objective)
                            .partial_cmp(&(!b.feasible, b.objective))
                            .unwrap_or(std::cmp::Ordering::Equal)
                    })
                    .map(|r| unit(&search.space, &r.values))
                    .unwrap_or_else(|| vec![0.5; d])
            };
            let solver =
                SimulatedAnnealing::new_with_rng(1.0, ChaCha8Rng::seed_from_u64(seed ^ 0x5A))?;
            let r = Executor::new(SearchRef(search), solver)
                .configure(|s| s.param(u0).max_iters(cfg.iterations))
                .run()
                .map(|_| ());
            finish(r)?;
        }
    }
    Ok(())
}

/// The unit-cube point of SI values (inverse of the decode mapping).
fn unit(space: &SearchSpace, values: &[f64]) -> Vec<f64> {
    // bisection on each coordinate keeps this exact for linear and log scales alike
    (0..values.len())
        .map(|j| {
            let (mut lo, mut hi) = (0.0f64, 1.0f64);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let mut u = vec![0.0; values.len()];
                u[j] = mid;
                if space.values(&u)[j] < values[j] {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        })
        .collect()
}

fn simplex(u0: &[f64], step: f64) -> Vec<Vec<f64>> {
    let mut s = vec![u0.to_vec()];
    for j in 0..u0.len() {
        let mut p = u0.to_vec();
        p[j] = if p[j] + step <= 1.0 {
            p[j] + step
        } else {
            p[j] - step
        };
        s.push(p);
    }
    s
}

/// argmin takes its problem by value; this forwards to the shared search.
struct SearchRef<'a, 'b>(&'a Search<'b>);

impl CostFunction for SearchRef<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, p: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.0.cost(p)
    }
    fn bulk_cost<P>(&self, params: &[P]) -> Result<Vec<f64>, argmin::core::Error>
    where
        P: std::borrow::Borrow<Vec<f64>> + argmin::core::SyncAlias,
    {
        self.0.bulk_cost(params)
    }
}

impl Anneal for SearchRef<'_, '_> {
    type Param = Vec<f64>;
    type Output = Vec<f64>;
    type Float = f64;
    fn anneal(&self, p: &Vec<f64>, extent: f64) -> Result<Vec<f64>, argmin::core::Error> {
        self.0.anneal(p, extent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::PerturbationStat;

    /// The robust calibration objective: the worst over the ±p design is at least the nominal
    /// objective and at least the mean; p = 0 is the nominal paper objective itself.
    #[test]
    fn robust_calibration_objective_bounds_the_nominal_one() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../experiments/paper");
        let exp = Experiment::load(&root.join("calibrate.toml"), &[]).expect("calibrate.toml");
        let space = SearchSpace::new(&exp.config.search, &exp.config.controller);
        let u = vec![0.5; space.dim()];
        let (nominal, ok) =
            calibration_objective(&root, &space, &u, (0.0, PerturbationStat::Worst), &[]);
        assert!(ok);
        let direct = crate::reference::calibration_objective(
            &crate::reference::table(&root, &space.overrides(&space.values(&u)))
                .expect("paper"),
        );
        assert_eq!(nominal, direct);
        let (worst, _) =
            calibration_objective(&root, &space, &u, (0.1, PerturbationStat::Worst), &[]);
        let (mean, _) =
            calibration_objective(&root, &space, &u, (0.1, PerturbationStat::Mean), &[]);
        assert!(
            worst >= nominal && worst >= mean,
            "{nominal} {mean} {worst}"
        );
        assert!(mean > 0.0);
    }
}
