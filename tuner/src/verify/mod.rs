//! `ehatune verify RUN_DIR`: the sign-off of a tuned controller before it is flashed.
//!
//! 1. **Monte Carlo** on fresh scenarios (a seed other than the tuning's and the holdout's):
//!    rates of limit cycles, unsettled scenarios and constraint violations with Wilson
//!    intervals, settling-time median and p90 with bootstrap intervals.
//! 2. **Worst cases**: for one scenario's objective, its settling time and its limit-cycle
//!    amplitude, a compass search ([`worst`]) over the continuous scenario keys within their
//!    ranges, from the worst Monte Carlo scenarios; the worst is replayed as a trace.
//! 3. **Sensitivity**: Sobol indices ([`sobol`]) of one scenario's objective over every varied
//!    key (a choice key by its index), from Saltelli sampling.
//! 4. **Requirements** of `[verify]` checked against their intervals: pass, fail, or undecided
//!    at this sample size.
//!
//! Episodes run in parallel over rayon and are gathered in index order: the report does not
//! depend on the thread count. A cancellation stops it between batches
//! ([`Cancelled`](crate::context::Cancelled), exit 130 from the command line).

pub mod sobol;
pub mod stats;
pub mod worst;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use anyhow::Context as _;
use ehatune_objectives::EpisodeMetrics;
use ehatune_sim::prelude::ControllerConfig;
use rayon::prelude::*;

use crate::analysis::robust::robust_margins;
use crate::context::{Cancelled, Context};
use crate::distribute::Dist;
use crate::eval::{constraint_margins, evaluate, score_episodes, RegionMargins};
use crate::experiment::scenarios::Distribution;
use crate::experiment::Experiment;
use crate::plots::{self, Line};
use crate::runfolder::verify::{
    self as vfile, MonteCarlo, Requirement, Sensitivity, Verdict, VerifyMargins, VerifyReport,
    WorstTarget,
};
use crate::scenarios::{self, Scenario};
use crate::seeds::{self, Stream};
use crate::simulate::write_per_scenario;

/// Options of `verify`.
#[derive(Debug, Clone)]
pub struct VerifyOptions {
    /// Monte Carlo scenarios (default `[verify] scenarios`).
    pub scenarios: Option<usize>,
    /// Scenario seed (default the experiment's [`Stream::Verify`]).
    pub seed: Option<u64>,
    /// Output folder.
    pub out: PathBuf,
    /// The Monte Carlo episodes, already simulated (by `verify --shard` shards, merged): used
    /// instead of simulating them again.
    pub monte_carlo: Option<Vec<EpisodeMetrics>>,
}

/// What every step reads.
struct Ctx<'a> {
    exp: &'a Experiment,
    ctrl: &'a ControllerConfig,
    margins: Vec<RegionMargins>,
    ctx: Context<'a>,
    done: std::sync::atomic::AtomicU64,
}

impl Ctx<'_> {
    /// Episodes of the controller on `set`, in order; honours Ctrl-C.
    fn run(&self, set: &[Scenario]) -> anyhow::Result<Vec<EpisodeMetrics>> {
        // in an MPI run rank 0's signal stops every rank at the same batch
        if self.ctx.stop_requested() {
            return Err(Cancelled { resumable: None }.into());
        }
        let m = evaluate(self.ctx.dist, set, self.ctrl, &self.exp.config.metrics);
        let n = self.done.fetch_add(set.len() as u64, Ordering::SeqCst) + set.len() as u64;
        self.ctx.progress.position(n);
        Ok(m)
    }

    /// One scenario's objective (without the margin penalty).
    fn objective(&self, m: &EpisodeMetrics) -> f64 {
        score_episodes(self.exp, std::slice::from_ref(m), &self.margins)
            .0
            .raw
    }

    /// An episode's settling time for the quantiles: +∞ where it never settled (a limit on
    /// a quantile that reaches the unsettled scenarios cannot pass, however long it is).
    fn settling(&self, m: &EpisodeMetrics) -> f64 {
        match m.settling_time_s {
            Some(t) if !m.diverged => t,
            _ => f64::INFINITY,
        }
    }

    fn violated(&self, m: &EpisodeMetrics) -> bool {
        self.exp.constraints().episode_violated(m)
    }

    /// The figure a worst-case search maximises.
    fn target(&self, target: WorstTarget, m: &EpisodeMetrics) -> f64 {
        match target {
            WorstTarget::Objective => self.objective(m),
            // the search climbs towards the unsettled: the episode's length stands for them
            WorstTarget::SettlingTime => self.settling(m).min(self.exp.config.duration_s),
            WorstTarget::LimitCycleAmplitude => m.limit_cycle_amplitude_m,
        }
    }
}

/// Verifies `ctrl` (row `candidate` of the run in `run_dir`) on `exp`; writes the verify
/// folder and returns its report.
pub fn verify(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    run_dir: &Path,
    candidate: usize,
    o: &VerifyOptions,
    ctx: Context<'_>,
) -> anyhow::Result<VerifyReport> {
    ctx.dist
        .section(|| verify_here(exp, ctrl, run_dir, candidate, o, ctx))
}

/// [`verify`], on every rank of an MPI run (rank 0 writes).
fn verify_here(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    run_dir: &Path,
    candidate: usize,
    o: &VerifyOptions,
    ctx: Context<'_>,
) -> anyhow::Result<VerifyReport> {
    let progress = ctx.progress;
    // every episode held on for the soak: hunting and creep after settling show
    let soak_s = exp.soak_for(std::slice::from_ref(ctrl));
    let exp = &exp.soaked(soak_s)?;
    let v = &exp.config.verify;
    let n = o.scenarios.unwrap_or(v.scenarios);
    let seed = o
        .seed
        .unwrap_or_else(|| seeds::seed(exp.config.seed, Stream::Verify));
    let cx = Ctx {
        exp,
        ctrl,
        margins: constraint_margins(ctx.dist, exp, ctrl).per_region(),
        ctx,
        done: 0.into(),
    };
    let keys: Vec<(&String, &Distribution)> = exp.config.scenarios.vary.iter().collect();
    let sens_n = v.sensitivity_samples;
    progress.start((n + sens_n * (keys.len() + 2) + 9 * 100 * v.worst_case_starts) as u64);
    // in an MPI run every rank computes, rank 0 alone writes
    let writes = ctx.writes();
    if writes {
        std::fs::create_dir_all(&o.out)
            .with_context(|| format!("cannot create {}", o.out.display()))?;
    }
    progress.stage("monte carlo");
    let (set, mc) = match &o.monte_carlo {
        Some(mc) => {
            let set = crate::run::scenario_shards::draw_range(exp, seed, 0, n)?;
            progress.position(mc.len() as u64);
            (set, mc.clone())
        }
        None => monte_carlo(&cx, seed, n)?,
    };
    // the summary, the worst-case searches, the sensitivity and the per-scenario table need
    // the Monte Carlo alone: side by side, one fills the other's waits (each its own numbers)
    progress.stage("worst, Sobol");
    let dist = ctx.dist;
    let ((mc_summary, worst_cases), (sensitivity, per_scenario)) = side_by_side(
        dist,
        || {
            side_by_side(
                dist,
                || summarise(&cx, &mc, seed, v.confidence, v.bootstrap),
                || worst::worst_cases(&cx, &set, &mc, v.worst_case_starts, &o.out),
            )
        },
        || {
            side_by_side(
                dist,
                || (!keys.is_empty()).then(|| sensitivity(&cx, &keys, seed, sens_n)),
                || match writes {
                    true => write_per_scenario(&o.out.join(vfile::PER_SCENARIO), &set, &mc),
                    false => Ok(()),
                },
            )
        },
    );
    let worst_cases = worst_cases?;
    let sensitivity = sensitivity.transpose()?;
    per_scenario?;
    progress.finish();
    let model = exp.config.analysis.margin_model;
    let m = robust_margins(ctx.dist, exp, ctrl, model).summary();
    let margins = VerifyMargins {
        margin_model: model.key().to_owned(),
        min_gain_margin_db: m.gain_margin_db,
        min_gain_margin_at: m.gain_margin_at,
        min_phase_margin_deg: m.phase_margin_deg,
        min_phase_margin_at: m.phase_margin_at,
        min_disk_gain_margin_db: m.disk_gain_margin_db,
        min_disk_phase_margin_deg: m.disk_phase_margin_deg,
        stable: Some(m.stable),
    };
    let requirements = requirements(exp, &mc_summary, &margins);
    let verdict = overall(&requirements);
    let report = VerifyReport {
        experiment: exp.name.clone(),
        run: run_dir.display().to_string(),
        candidate,
        confidence: v.confidence,
        monte_carlo: mc_summary,
        margins,
        worst_cases,
        sensitivity,
        requirements,
        verdict,
        soak_s,
    };
    if !writes {
        return Ok(report);
    }
    write_outputs(dist, &report, &o.out, exp.config.metrics.band_m)?;
    Ok(report)
}

/// The plots and verify.json of `report` into `out`, side by side.
fn write_outputs(
    dist: Dist<'_>,
    report: &VerifyReport,
    out: &Path,
    band_m: f64,
) -> anyhow::Result<()> {
    let (worst, (sens, json)) = side_by_side(
        dist,
        || plot_worst(report, out, band_m),
        || {
            side_by_side(
                dist,
                || {
                    report
                        .sensitivity
                        .as_ref()
                        .map(|s| plot_sensitivity(s, out))
                },
                || vfile::write(out, report),
            )
        },
    );
    worst?;
    sens.transpose()?;
    json
}

/// `a` and `b` side by side on this process's threads; one after the other in a run split
/// across MPI ranks, whose collectives every rank must make in the same order.
fn side_by_side<A: Send, B: Send>(
    dist: Dist<'_>,
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if dist.splits() {
        (a(), b())
    } else {
        rayon::join(a, b)
    }
}

/// The Monte Carlo set and its episodes, in batches of 512 (Ctrl-C between them).
fn monte_carlo(
    cx: &Ctx<'_>,
    seed: u64,
    n: usize,
) -> anyhow::Result<(Vec<Scenario>, Vec<EpisodeMetrics>)> {
    let mut set = Vec::with_capacity(n);
    let mut mc = Vec::with_capacity(n);
    for start in (0..n).step_by(512) {
        let batch: Vec<Scenario> = (start..(start + 512).min(n))
            .into_par_iter()
            .map(|i| scenarios::draw(cx.exp, seed, i))
            .collect::<Result<_, _>>()?;
        mc.extend(cx.run(&batch)?);
        set.extend(batch);
    }
    Ok((set, mc))
}

fn summarise(
    cx: &Ctx<'_>,
    mc: &[EpisodeMetrics],
    seed: u64,
    conf: f64,
    resamples: usize,
) -> MonteCarlo {
    let n = mc.len();
    let count = |f: &dyn Fn(&EpisodeMetrics) -> bool| mc.iter().filter(|m| f(m)).count();
    let settle: Vec<f64> = mc.iter().map(|m| cx.settling(m)).collect();
    let agg = score_episodes(cx.exp, mc, &cx.margins);
    let quantile = |pct: u8| {
        let stream = seeds::seed(seed, Stream::Quantile(pct));
        stats::bootstrap_quantile(&settle, f64::from(pct), conf, resamples, stream)
    };
    let (settling_p50_s, settling_p90_s) = rayon::join(|| quantile(50), || quantile(90));
    MonteCarlo {
        seed,
        scenarios: n,
        limit_cycle: stats::wilson(count(&|m| m.limit_cycle), n, conf),
        unsettled: stats::wilson(
            count(&|m| m.settling_time_s.is_none() || m.diverged),
            n,
            conf,
        ),
        violation: stats::wilson(count(&|m| cx.violated(m)), n, conf),
        settling_p50_s,
        settling_p90_s,
        objective: agg.0.raw,
    }
}

/// Fraction of `d`'s range at value `v` (0 for a choice, which the search keeps).
fn fraction(d: &Distribution, v: &toml::Value) -> f64 {
    let x = v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    match (d.range(), x) {
        (Some((lo, hi)), Some(x)) if hi > lo => ((x - lo) / (hi - lo)).clamp(0.0, 1.0),
        _ => 0.0,
    }
}

/// Sobol indices of one scenario's objective over every varied key.
fn sensitivity(
    cx: &Ctx<'_>,
    keys: &[(&String, &Distribution)],
    seed: u64,
    n: usize,
) -> anyhow::Result<Sensitivity> {
    let d = keys.len();
    let pts = sobol::points(d, n, (seed & 0xffff_ffff) as u32);
    let mut f = Vec::with_capacity(pts.len());
    for (c, chunk) in pts.chunks(512).enumerate() {
        let batch = chunk
            .par_iter()
            .enumerate()
            .map(|(r, u)| {
                let row = (c * 512 + r) % n;
                let draws = keys
                    .iter()
                    .zip(u)
                    .map(|((k, dist), &x)| ((*k).clone(), dist.at(x)))
                    .collect();
                let noise = cx.exp.config.scenarios.draw_values(seed, row).1;
                scenarios::with_values(cx.exp, draws, noise, row)
            })
            .collect::<Result<Vec<_>, _>>()?;
        f.extend(cx.run(&batch)?.iter().map(|m| cx.objective(m)));
    }
    let (first, total) = sobol::indices(&f, d);
    Ok(Sensitivity {
        target: "objective".into(),
        samples: n,
        keys: keys.iter().map(|k| k.0.clone()).collect(),
        first_order: first,
        total,
    })
}

/// `[verify]`'s requirements against the figures.
fn requirements(exp: &Experiment, mc: &MonteCarlo, m: &VerifyMargins) -> Vec<Requirement> {
    let v = &exp.config.verify;
    let mut out = vec![];
    let mut at_most = |key: &str, limit: Option<f64>, est: f64, lo: f64, hi: f64| {
        if let Some(limit) = limit {
            let verdict = if hi <= limit {
                Verdict::Pass
            } else if lo > limit {
                Verdict::Fail
            } else {
                Verdict::Undecided
            };
            out.push(Requirement {
                key: key.into(),
                relation: "<=".into(),
                limit,
                estimate: est,
                low: lo,
                high: hi,
                verdict,
            });
        }
    };
    let q = |i: &vfile::Interval| (i.value, i.low, i.high);
    let r = |x: &vfile::Rate| (x.rate, x.low, x.high);
    for (key, limit, (e, lo, hi)) in [
        ("settling_p90_s", v.settling_p90_s, q(&mc.settling_p90_s)),
        ("settling_p50_s", v.settling_p50_s, q(&mc.settling_p50_s)),
        ("limit_cycle_rate", v.limit_cycle_rate, r(&mc.limit_cycle)),
        ("unsettled_rate", v.unsettled_rate, r(&mc.unsettled)),
        ("violation_rate", v.violation_rate, r(&mc.violation)),
    ] {
        at_most(key, limit, e, lo, hi);
    }
    let a = &exp.config.analysis;
    let disk = [
        a.min_disk_gain_margin_db.map(|l| {
            let v = m.min_disk_gain_margin_db.unwrap_or(f64::INFINITY);
            ("disk_gain_margin_db", l, v)
        }),
        a.min_disk_phase_margin_deg.map(|l| {
            let v = m.min_disk_phase_margin_deg.unwrap_or(f64::NEG_INFINITY);
            ("disk_phase_margin_deg", l, v)
        }),
    ];
    // stable: 1 when every region's closed loop is, at every plant evaluated
    let stable = (
        "stable",
        1.0,
        if m.stable == Some(false) { 0.0 } else { 1.0 },
    );
    for (key, limit, value) in [
        (
            "gain_margin_db",
            v.gain_margin_db.unwrap_or(a.min_gain_margin_db),
            m.min_gain_margin_db.unwrap_or(f64::INFINITY),
        ),
        (
            "phase_margin_deg",
            v.phase_margin_deg.unwrap_or(a.min_phase_margin_deg),
            m.min_phase_margin_deg.unwrap_or(f64::NEG_INFINITY),
        ),
    ]
    .into_iter()
    .chain(disk.into_iter().flatten())
    .chain([stable])
    {
        out.push(Requirement {
            key: key.into(),
            relation: ">=".into(),
            limit,
            estimate: value,
            low: value,
            high: value,
            verdict: if value >= limit {
                Verdict::Pass
            } else {
                Verdict::Fail
            },
        });
    }
    out
}

/// Fail if any fails, else undecided if any is, else pass.
fn overall(rs: &[Requirement]) -> Verdict {
    if rs.iter().any(|r| r.verdict == Verdict::Fail) {
        Verdict::Fail
    } else if rs.iter().any(|r| r.verdict == Verdict::Undecided) {
        Verdict::Undecided
    } else {
        Verdict::Pass
    }
}

/// `worst.svg`: the error of each worst case's trace, µm against s.
fn plot_worst(r: &VerifyReport, out: &Path, band_m: f64) -> anyhow::Result<()> {
    let mut lines = vec![];
    for (i, w) in r.worst_cases.iter().enumerate() {
        let text = std::fs::read_to_string(out.join(&w.trace))?;
        let points: Vec<(f64, f64)> = text
            .lines()
            .skip(1)
            .filter_map(|l| {
                let c: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
                (c.len() > 3).then(|| (c[0], (c[1] - c[3]) * 1e6))
            })
            .collect();
        lines.push(Line {
            label: format!("worst {}", w.target),
            points,
            color: i,
            steps: true,
            dashed: false,
        });
    }
    plots::lines(
        &out.join("worst.svg"),
        "worst cases found: position error (reading) over time",
        "t (s)",
        "x_ref − x_meas (µm)",
        &lines,
        Some((-20.0, 20.0)),
        &vec![
            (band_m * 1e6, format!("+{} µm band", band_m * 1e6)),
            (-band_m * 1e6, format!("−{} µm", band_m * 1e6)),
        ],
        false,
    )
}

/// `sensitivity.svg`: first-order and total Sobol indices per key.
fn plot_sensitivity(s: &Sensitivity, out: &Path) -> anyhow::Result<()> {
    let names: Vec<String> = s
        .keys
        .iter()
        .map(|k| {
            k.rsplit('.')
                .take(2)
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect::<Vec<_>>()
                .join(".")
        })
        .collect();
    plots::bars(
        &out.join("sensitivity.svg"),
        "what drives the objective: Sobol indices per scenario key",
        "index (share of the variance)",
        &names,
        &[
            ("first order S_i".into(), s.first_order.clone()),
            ("total S_Ti".into(), s.total.clone()),
        ],
        (0.0, 1.0),
    )
}

/// The worst-case values of one report by key, for printing.
pub fn describe(values: &BTreeMap<String, String>) -> Vec<String> {
    values.iter().map(|(k, v)| format!("{k} = {v}")).collect()
}

/// Runs shard `(k, count)` of the Monte Carlo of `verify` into the shard folder `out`: the
/// episodes of its scenarios (by index), for `ehatune merge` to join and finish (worst cases,
/// sensitivity, requirements) as the whole verify would.
pub fn monte_carlo_shard(
    exp: &Experiment,
    ctrl: &ControllerConfig,
    (run_dir, candidate): (&Path, Option<usize>),
    o: &VerifyOptions,
    (k, count): (usize, usize),
    threads: usize,
) -> anyhow::Result<(PathBuf, crate::runfolder::Shard)> {
    use crate::run::scenario_shards::{draw_range, write_episodes_shard, EpisodesShard};
    let started = (std::time::SystemTime::now(), std::time::Instant::now());
    // the episodes of the soaked experiment (as the whole verify runs them); the shard names
    // the run's own experiment
    let soaked = &exp.soaked(exp.soak_for(std::slice::from_ref(ctrl)))?;
    let n = o.scenarios.unwrap_or(exp.config.verify.scenarios);
    let seed = o
        .seed
        .unwrap_or_else(|| seeds::seed(exp.config.seed, Stream::Verify));
    let shard = crate::runfolder::Shard::of(k, count, n);
    let set = draw_range(soaked, seed, shard.first, shard.end)?;
    let episodes = evaluate(Dist::LOCAL, &set, ctrl, &soaked.config.metrics);
    let what = EpisodesShard {
        exp,
        mode: crate::runfolder::Mode::Verify,
        seed,
        total: n,
        // the run by its absolute path: a merge started elsewhere finds the same run
        verifies: Some((
            crate::experiment::absolute(run_dir).display().to_string(),
            candidate,
        )),
        verified_controller_sha256: Some(crate::runfolder::controller_sha256(ctrl)),
        threads,
    };
    let dir = write_episodes_shard(&what, shard, &o.out, &episodes, started)?;
    Ok((dir, shard))
}
