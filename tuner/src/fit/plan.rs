//! Which recordings would pin the fitted parameters down: a **recording plan**.
//!
//! On the nominal model (the experiment's own values of the `[fit.free]` keys), every
//! candidate recording (closed-loop steps of several sizes and ramps at two speeds with the
//! rig's controller, an open-loop voltage doublet) is simulated without noise, and its output
//! sensitivities to each free parameter are taken by central differences (±[`REL_STEP`]):
//! the encoder reading, and the hydraulic force A·ΔP where the rig records pressure. With the
//! reading's noise (the encoder's noise and its quantisation, resolution/√12) and the
//! pressure transducer's, they give each recording's **Fisher information** on the relative
//! parameters. The plan is the D-optimal choice of `count` recordings (the largest
//! determinant of the summed information, over every subset), and the Cramér-Rao bound
//! predicts each parameter's relative standard error for the plan and for the traces the
//! experiment fits today. The bound is a floor: a stick-slip fit's refits spread more (the
//! bootstrap's standard errors are the measured ones).

use std::collections::BTreeMap;
use std::path::Path;

use ehatune_sim::prelude::{Signal, SignalConfig};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use super::trace::Trace;
use super::Fit;
use crate::experiment::fit::{TraceMode, TraceSpec};
use crate::experiment::Experiment;

/// The relative step of the central differences.
pub const REL_STEP: f64 = 0.02;

/// What the plan assumes of the rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanOptions {
    /// Recordings to choose.
    pub count: usize,
    /// The pressure transducers' noise on ΔP, Pa (standard deviation); `None`: the rig records
    /// no pressure.
    pub pressure_noise_pa: Option<f64>,
    /// Offer the open-loop doublet (a rig whose drive can play a voltage).
    pub open_loop: bool,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self {
            count: 3,
            pressure_noise_pa: Some(1e4),
            open_loop: true,
        }
    }
}

/// One candidate recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// Its file name, without `.csv`.
    pub name: String,
    /// What the rig plays, in words.
    pub description: String,
    /// `closed-loop` (the reference) or `open-loop` (the command).
    pub open_loop: bool,
    /// Length, s.
    pub duration_s: f64,
    /// The largest travel the nominal model predicts, m.
    pub travel_m: f64,
    /// Its Fisher information on the relative parameters (row and column in the fit's order).
    pub information: Vec<Vec<f64>>,
    /// Its share of the plan's information on each parameter, % (0 when not chosen).
    pub share_pct: Vec<f64>,
    /// The parameter it informs most, by its share of that parameter's information.
    pub identifies: String,
}

/// The plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// The fitted keys, in the fit's order.
    pub parameters: Vec<String>,
    /// The nominal values the sensitivities are taken at.
    pub nominal: Vec<f64>,
    /// What the plan assumed.
    pub options: PlanOptions,
    /// Every candidate recording.
    pub recordings: Vec<Recording>,
    /// The chosen ones (indices into `recordings`).
    pub chosen: Vec<usize>,
    /// The predicted relative standard error of each parameter with the plan, %.
    pub plan_se_pct: Vec<f64>,
    /// The same for the experiment's own `[fit] traces` (`None` if it has no loadable ones).
    pub today_se_pct: Option<Vec<f64>>,
}

/// A candidate: its name, words, reference (closed loop) or command (open loop), length.
struct Candidate {
    name: String,
    description: String,
    reference: SignalConfig,
    command: Option<Vec<f64>>,
    duration_s: f64,
}

fn step(name: &str, size_m: f64, duration_s: f64) -> Candidate {
    Candidate {
        name: name.into(),
        description: format!(
            "a {} step at 0.1 s, closed loop, {duration_s} s",
            crate::words::length(size_m)
        ),
        reference: SignalConfig {
            steps: vec![ehatune_sim::signal::Step {
                time_s: 0.1,
                size: size_m,
            }],
            ..SignalConfig::default()
        },
        command: None,
        duration_s,
    }
}

fn ramp(name: &str, rate_m_s: f64, ramp_s: f64, duration_s: f64) -> Candidate {
    Candidate {
        name: name.into(),
        description: format!(
            "a {} mm/s ramp from 0.1 to {} s, then holding, closed loop, {duration_s} s",
            rate_m_s * 1e3,
            0.1 + ramp_s
        ),
        reference: SignalConfig {
            ramps: vec![ehatune_sim::signal::Ramp {
                start_s: 0.1,
                end_s: Some(0.1 + ramp_s),
                rate: rate_m_s,
            }],
            ..SignalConfig::default()
        },
        command: None,
        duration_s,
    }
}

/// An open-loop doublet of ±`v` (+ for 50 ms from 0.1 s, − for the next 50 ms, then 0; 1 s)
/// at sample time `ts`.
fn doublet(name: &str, v: f64, ts: f64) -> Candidate {
    let n = (1.0 / ts).round() as usize;
    let command = (0..n)
        .map(|k| match k as f64 * ts {
            t if (0.1..0.15).contains(&t) => v,
            t if (0.15..0.2).contains(&t) => -v,
            _ => 0.0,
        })
        .collect();
    Candidate {
        name: name.into(),
        description: format!(
            "an open-loop voltage doublet: +{v} V for 50 ms from 0.1 s, then −{v} V for 50 ms, then 0; 1 s"
        ),
        reference: SignalConfig::default(),
        command: Some(command),
        duration_s: 1.0,
    }
}

/// The menu: steps of 10 mm, 1 mm and 50 µm and 20 µm, ramps at 2 and 10 mm/s, and (with
/// `open_loop`) open-loop doublets at three levels, ±`doublet_v` and half and twice it: the
/// load slides at three speeds, which is what separates Coulomb friction from a Stribeck
/// drop. At sample time `ts`.
fn menu(doublet_v: f64, ts: f64, open_loop: bool) -> Vec<Candidate> {
    let mut menu = vec![
        step("step-10mm", 0.01, 2.0),
        step("step-1mm", 1e-3, 1.5),
        step("step-50um", 50e-6, 1.5),
        step("step-20um", 20e-6, 1.5),
        ramp("ramp-2mm-s", 0.002, 1.0, 2.0),
        ramp("ramp-10mm-s", 0.01, 0.5, 1.5),
    ];
    if open_loop {
        menu.extend([
            doublet("doublet-open-loop", doublet_v, ts),
            doublet("doublet-small-open-loop", 0.5 * doublet_v, ts),
            doublet("doublet-large-open-loop", 2.0 * doublet_v, ts),
        ]);
    }
    menu
}

/// A trace of the candidate (its reference sampled, no measurement yet).
fn trace_of(c: &Candidate, ts: f64) -> Trace {
    let n = (c.duration_s / ts).round() as usize + 1;
    let t_s: Vec<f64> = (0..n).map(|k| k as f64 * ts).collect();
    let r = Signal::new(&c.reference, vec![]);
    Trace {
        path: format!("{}.csv", c.name).into(),
        spec: TraceSpec {
            csv: format!("data/{}.csv", c.name),
            set: BTreeMap::new(),
            columns: BTreeMap::new(),
            mode: match c.command {
                Some(_) => TraceMode::OpenLoop,
                None => TraceMode::ClosedLoop,
            },
        },
        x_ref_m: t_s.iter().map(|&t| r.value(t)).collect(),
        x_meas_m: vec![0.0; n],
        u_v: c.command.clone(),
        f_dis_n: None,
        q_dis_m3_s: None,
        dp_pa: None,
        t_s,
    }
}

/// The experiment's value of a dotted numeric key.
fn current(exp: &Experiment, key: &str) -> Option<f64> {
    let v = toml::Value::try_from(&exp.config).ok()?;
    let leaf = key.split('.').try_fold(&v, |v, k| v.get(k))?;
    leaf.as_float().or(leaf.as_integer().map(|i| i as f64))
}

/// The sensitivities of a trace's outputs at `values` (relative: ∂y/∂ln θ) stacked with the
/// noise's weights folded in, and the largest travel: rows are outputs × samples.
fn weighted_sensitivities(
    fit: &Fit,
    exp: &Experiment,
    values: &[f64],
    trace: &Trace,
    sigma_x_m: f64,
    sigma_f_n: Option<f64>,
) -> Option<(DMatrix<f64>, f64)> {
    let area = exp.config.plant.area;
    let base = fit.samples(exp, values, trace);
    let travel = base.iter().map(|s| s.x_m.abs()).fold(0.0, f64::max);
    let n = base.len();
    let outputs = if sigma_f_n.is_some() { 2 } else { 1 };
    let mut s = DMatrix::zeros(n * outputs, values.len());
    for j in 0..values.len() {
        let moved = |sign: f64| {
            let mut v = values.to_vec();
            v[j] *= 1.0 + sign * REL_STEP;
            fit.samples(exp, &v, trace)
        };
        let (up, down) = (moved(1.0), moved(-1.0));
        if up.len() != n || down.len() != n {
            return None;
        }
        for k in 0..n {
            let d = 2.0 * REL_STEP;
            s[(k, j)] = (up[k].x_m - down[k].x_m) / d / sigma_x_m;
            if let Some(sf) = sigma_f_n {
                s[(n + k, j)] = (up[k].dp_pa - down[k].dp_pa) * area / d / sf;
            }
        }
    }
    Some((s, travel))
}

/// log det of a symmetric positive semi-definite matrix (−∞ when singular).
fn log_det(m: &DMatrix<f64>) -> f64 {
    match m.clone().cholesky() {
        Some(c) => 2.0 * c.l().diagonal().iter().map(|d| d.ln()).sum::<f64>(),
        None => f64::NEG_INFINITY,
    }
}

/// The Cramér-Rao relative standard errors, % (∞ where the information is singular).
fn se_pct(info: &DMatrix<f64>) -> Vec<f64> {
    let p = info.nrows();
    match info.clone().try_inverse() {
        Some(inv) if log_det(info).is_finite() => (0..p)
            .map(|j| 100.0 * inv[(j, j)].max(0.0).sqrt())
            .collect(),
        _ => vec![f64::INFINITY; p],
    }
}

/// Every subset of `0..n` of size `k`, in lexicographic order.
fn subsets(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = vec![];
    let mut pick: Vec<usize> = (0..k).collect();
    if k == 0 || k > n {
        return out;
    }
    loop {
        out.push(pick.clone());
        let Some(i) = (0..k).rev().find(|&i| pick[i] < n - k + i) else {
            return out;
        };
        pick[i] += 1;
        for j in i + 1..k {
            pick[j] = pick[j - 1] + 1;
        }
    }
}

/// The plan for the fit experiment `exp` (with a `[fit]` section).
pub fn plan(exp: &Experiment, opts: &PlanOptions) -> anyhow::Result<Plan> {
    let cfg = exp.config.fit.as_ref().ok_or_else(|| {
        anyhow::anyhow!(
            "{} has no [fit] section: a plan is for the keys a fit identifies ([fit.free])",
            exp.path.display()
        )
    })?;
    // (a whole-number key, a lag, has no derivative: the plan holds it at its value)
    let free: Vec<(&String, &crate::experiment::search::Bound)> =
        cfg.free.iter().filter(|(_, b)| !b.integer).collect();
    let names: Vec<String> = free.iter().map(|(k, _)| (*k).clone()).collect();
    let nominal = (names.iter())
        .map(|k| {
            current(exp, k).ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: `{k}` has no numeric value to plan around",
                    exp.path.display()
                )
            })
        })
        .collect::<anyhow::Result<Vec<f64>>>()?;
    // the nominal model, recorded without noise (the noise enters as the weights)
    let quiet = exp.variant(&[("encoder.noise".into(), toml::Value::Float(0.0))], 0)?;
    let enc = &exp.config.encoder;
    let sigma_x = (enc.noise.powi(2) + enc.resolution.powi(2) / 12.0)
        .sqrt()
        .max(1e-9);
    let fit = Fit {
        names: names.clone(),
        bounds: free.iter().map(|(_, b)| (*b).clone()).collect(),
        traces: vec![],
        holdout: vec![],
        measured: vec![],
        measured_holdout: vec![],
        weights: cfg.loss.clone(),
    };
    let ts = exp.config.controller.sample_time;
    let u_max = exp.config.plant.u_max;
    let info_of = |t: &Trace| -> Option<(DMatrix<f64>, f64)> {
        let (s, travel) = weighted_sensitivities(
            &fit,
            &quiet,
            &nominal,
            t,
            sigma_x,
            opts.pressure_noise_pa.map(|p| p * exp.config.plant.area),
        )?;
        Some((s.transpose() * s, travel))
    };
    let candidates = menu(0.2 * u_max, ts, opts.open_loop);
    let mut infos = vec![];
    for c in &candidates {
        let (i, travel) = info_of(&trace_of(c, ts)).ok_or_else(|| {
            anyhow::anyhow!("the nominal model cannot replay the candidate `{}`", c.name)
        })?;
        infos.push((i, travel));
    }
    let p = names.len();
    let count = opts.count.clamp(1, candidates.len());
    let sum = |set: &[usize]| {
        set.iter()
            .fold(DMatrix::zeros(p, p), |a, &i| a + &infos[i].0)
    };
    let mut chosen = vec![];
    let mut best = f64::NEG_INFINITY;
    for set in subsets(candidates.len(), count) {
        let d = log_det(&sum(&set));
        if d > best {
            (best, chosen) = (d, set);
        }
    }
    let total = sum(&chosen);
    let today = Fit::load(exp).ok().flatten().and_then(|f| {
        let mut acc = DMatrix::zeros(p, p);
        for t in &f.traces {
            acc += info_of(t)?.0;
        }
        Some(se_pct(&acc))
    });
    let recordings = (candidates.iter().zip(&infos).enumerate())
        .map(|(i, (c, (info, travel)))| {
            let share: Vec<f64> = (0..p)
                .map(|j| match chosen.contains(&i) && total[(j, j)] > 0.0 {
                    true => 100.0 * info[(j, j)] / total[(j, j)],
                    false => 0.0,
                })
                .collect();
            // the parameter this recording informs most, relative to all candidates
            let all: Vec<f64> = (0..p)
                .map(|j| info[(j, j)] / infos.iter().map(|x| x.0[(j, j)]).sum::<f64>().max(1e-300))
                .collect();
            let top = (0..p)
                .max_by(|&a, &b| all[a].total_cmp(&all[b]))
                .unwrap_or(0);
            Recording {
                name: c.name.clone(),
                description: c.description.clone(),
                open_loop: c.command.is_some(),
                duration_s: c.duration_s,
                travel_m: *travel,
                information: (0..p)
                    .map(|j| (0..p).map(|k| info[(j, k)]).collect())
                    .collect(),
                share_pct: share,
                identifies: names[top].clone(),
            }
        })
        .collect();
    Ok(Plan {
        parameters: names,
        nominal,
        options: opts.clone(),
        recordings,
        chosen,
        plan_se_pct: se_pct(&total),
        today_se_pct: today,
    })
}

/// Writes what the rig must play (`references/<name>.csv`: `t_s,x_ref_m` closed loop,
/// `t_s,u_v` open loop, for every chosen recording) and `fit.toml`, the experiment with
/// `[fit] traces` reading the recordings back from `data/<name>.csv` (and the `--set`
/// overrides `sets` the plan was made with written into it: the fit must free what the plan
/// planned for, under the same law), into `dir`.
pub fn write(plan: &Plan, exp: &Experiment, sets: &[String], dir: &Path) -> anyhow::Result<()> {
    let ts = exp.config.controller.sample_time;
    let u_max = exp.config.plant.u_max;
    let candidates = menu(0.2 * u_max, ts, plan.options.open_loop);
    for sub in ["references", "data"] {
        std::fs::create_dir_all(dir.join(sub))
            .map_err(|e| anyhow::anyhow!("cannot make {}: {e}", dir.join(sub).display()))?;
    }
    let mut traces = vec![];
    for &i in &plan.chosen {
        let c = &candidates[i];
        let t = trace_of(c, ts);
        let mut csv = String::new();
        match &t.u_v {
            Some(u) => {
                csv.push_str("t_s,u_v\n");
                for (t, u) in t.t_s.iter().zip(u) {
                    csv.push_str(&format!("{t},{u}\n"));
                }
            }
            None => {
                csv.push_str("t_s,x_ref_m\n");
                for (t, x) in t.t_s.iter().zip(&t.x_ref_m) {
                    csv.push_str(&format!("{t},{x}\n"));
                }
            }
        }
        crate::files::write_atomic(
            &dir.join("references").join(format!("{}.csv", c.name)),
            csv.as_bytes(),
        )?;
        let mut spec = toml::Table::new();
        spec.insert(
            "csv".into(),
            toml::Value::String(format!("data/{}.csv", c.name)),
        );
        if c.command.is_some() {
            spec.insert("mode".into(), toml::Value::String("open-loop".into()));
        }
        traces.push(toml::Value::Table(spec));
    }
    // the experiment file as written (its includes made absolute), the traces replaced
    let text = std::fs::read_to_string(&exp.path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", exp.path.display()))?;
    let mut table: toml::Table = text.parse()?;
    let parent = (exp.path.parent()).filter(|p| !p.as_os_str().is_empty());
    let parent = parent.unwrap_or(Path::new("."));
    let base = parent
        .canonicalize()
        .map_err(|e| anyhow::anyhow!("cannot resolve {}: {e}", parent.display()))?;
    if let Some(toml::Value::Array(inc)) = table.get_mut("include") {
        for v in inc.iter_mut() {
            if let toml::Value::String(s) = v {
                *s = base.join(&*s).display().to_string();
            }
        }
    }
    for set in sets {
        crate::experiment::overrides::apply_set(&mut table, set)
            .map_err(|(key, why)| anyhow::anyhow!("the override of `{key}`: {why}"))?;
    }
    if let Some(toml::Value::Table(fit)) = table.get_mut("fit") {
        fit.insert("traces".into(), toml::Value::Array(traces));
        fit.remove("holdout");
        fit.remove("write_fitted");
    }
    let head = format!(
        "# The recording plan of `ehatune plan {}`: record each references/<name>.csv on the rig\n# (closed loop with the rig's controller; open loop: play u_v) and save it as data/<name>.csv\n# with the columns t_s, x_ref_m, x_meas_m, u_v{}; then `ehatune fit fit.toml`.\n\n",
        exp.path.display(),
        if plan.options.pressure_noise_pa.is_some() { ", dp_pa" } else { "" }
    );
    let body = toml::to_string(&table)?;
    crate::files::write_atomic(&dir.join("fit.toml"), format!("{head}{body}").as_bytes())?;
    crate::files::write_atomic(&dir.join("plan.md"), markdown(plan, exp).as_bytes())
}

/// `plan.md`: what to record, what each recording identifies, the predicted standard errors.
fn markdown(plan: &Plan, exp: &Experiment) -> String {
    let short = |k: &str| k.rsplit('.').next().unwrap_or(k).to_owned();
    let mut md = format!(
        "# Recording plan for `{}`\n\nAround the experiment's values {}; noise: the encoder's ({:e} m, resolution {:e} m){}.\n\n## Record these\n\n",
        exp.path.display(),
        (plan.parameters.iter().zip(&plan.nominal))
            .map(|(k, v)| format!("`{k}` = {v:.4e}"))
            .collect::<Vec<_>>()
            .join(", "),
        exp.config.encoder.noise,
        exp.config.encoder.resolution,
        plan.options
            .pressure_noise_pa
            .map_or(", no pressure recorded".into(), |p| format!(" and the pressure transducers' ({p:e} Pa on ΔP)"))
    );
    for &i in &plan.chosen {
        let r = &plan.recordings[i];
        let top = (plan.parameters.iter().zip(&r.share_pct))
            .filter(|(_, s)| **s >= 25.0)
            .map(|(k, s)| format!("{} ({s:.0} % of its information)", short(k)))
            .collect::<Vec<_>>();
        md.push_str(&format!(
            "- **{}**: {}; travels {:.3} mm. Play `references/{}.csv`, save `data/{}.csv`. Identifies {}.\n",
            r.name,
            r.description,
            r.travel_m * 1e3,
            r.name,
            r.name,
            if top.is_empty() { "nothing alone (it adds to the others)".into() } else { top.join(", ") }
        ));
    }
    md.push_str("\n## Predicted standard errors\n\nThe Cramér-Rao bound of the linearised model, relative: a floor to compare plans by (a stick-slip fit spreads more; the fit's bootstrap measures it).\n\n| | ");
    md.push_str(
        &plan
            .parameters
            .iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(" | "),
    );
    md.push_str(" |\n|---|");
    md.push_str(&"---|".repeat(plan.parameters.len()));
    let row = |name: &str, v: &[f64]| {
        let cells: Vec<String> = v
            .iter()
            .map(|x| {
                if x.is_finite() {
                    format!("{x:.2} %")
                } else {
                    "not identified".into()
                }
            })
            .collect();
        format!("\n| {name} | {} |", cells.join(" | "))
    };
    md.push_str(&row("this plan", &plan.plan_se_pct));
    if let Some(t) = &plan.today_se_pct {
        md.push_str(&row("the experiment's traces today", t));
    }
    md.push_str("\n\n## Every candidate\n\n| recording | chosen | travel mm | informs most |\n|---|---|---|---|\n");
    for (i, r) in plan.recordings.iter().enumerate() {
        md.push_str(&format!(
            "| {} | {} | {:.3} | `{}` |\n",
            r.name,
            if plan.chosen.contains(&i) { "yes" } else { "" },
            r.travel_m * 1e3,
            r.identifies
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_are_every_combination_once() {
        let s = subsets(5, 3);
        assert_eq!(s.len(), 10);
        assert_eq!(s[0], vec![0, 1, 2]);
        assert_eq!(s[9], vec![2, 3, 4]);
        assert!(subsets(3, 4).is_empty());
        assert_eq!(subsets(4, 1).len(), 4);
    }

    #[test]
    fn the_bound_of_a_diagonal_information_is_one_over_its_root() {
        let i = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e4, 1e2]));
        let se = se_pct(&i);
        assert!(
            (se[0] - 1.0).abs() < 1e-12 && (se[1] - 10.0).abs() < 1e-12,
            "{se:?}"
        );
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        assert!(se_pct(&singular).iter().all(|s| s.is_infinite()));
    }
}
