//! The report's text and tables, one function per section.

use ehatune_sim::prelude::Threshold;

use super::render::Block;
use super::Run;
use crate::analysis::robust::{describe_at, describe_sides, robust_margins};
use crate::distribute::Dist;
use crate::runfolder::{self, Summary};
use crate::words::{self, count, is_paper_rig, length, spelled};

fn f(v: f64, d: usize) -> String {
    format!("{v:.d$}")
}

fn opt(v: Option<f64>, d: usize, unit: &str) -> String {
    v.map(|x| format!("{x:.d$}{unit}"))
        .unwrap_or_else(|| "∞".into())
}

/// A number as JSON writes it (what the report showed when it read the JSON files).
fn json_num(x: f64) -> String {
    serde_json::Value::from(x).to_string()
}

/// The heading and the experiment's description.
pub fn title(run: &Run<'_>, doc: &mut Vec<Block>) {
    let c = &run.exp.config;
    doc.push(Block::H(1, format!("ehatune report: `{}`", run.exp.name)));
    if !c.description.is_empty() {
        doc.push(Block::P(c.description.clone()));
    }
}

/// The experiment in a paragraph: plant, scenarios, objective, constraints, search, effort.
pub fn experiment(run: &Run<'_>, doc: &mut Vec<Block>) {
    let c = &run.exp.config;
    let m = run.manifest;
    let seed = m.seed;
    let res = c.encoder.resolution;
    let vary: Vec<String> = c.scenarios.vary.keys().map(|k| format!("`{k}`")).collect();
    let terms: Vec<String> = c
        .objective
        .terms
        .iter()
        .map(|t| format!("{} × {} ({})", t.weight, t.metric, spelled(&t.stat)))
        .collect();
    doc.push(Block::H(2, "Experiment".into()));
    let p = &c.plant;
    let fr = &c.friction;
    let whose = if is_paper_rig(p, fr) {
        "the paper's EHA "
    } else {
        ""
    };
    let encoder = if res > 0.0 {
        format!("a {} encoder", length(res))
    } else {
        "an ideal (unquantised) encoder".into()
    };
    let ts = c.controller.sample_time;
    let delay = match c.controller.delay_samples {
        0 => String::new(),
        n => format!(", {} of computation delay", count(n, "sample")),
    };
    let optimizer = if c.search.free.is_empty() || m.command == crate::runfolder::Mode::Sweep {
        String::new()
    } else {
        format!(
            ", then {} ({} × {})",
            spelled(&c.search.optimizer),
            count(c.search.starts, "start"),
            count(c.search.iterations, "iteration")
        ) + &c.search.halving.as_ref().map_or(String::new(), |h| {
            let list = |v: Vec<String>| v.join(", ");
            format!(
                ", the starts raced by successive halving (after {} iterations, the best {} go on)",
                list(h.after.iter().map(|a| a.to_string()).collect()),
                list(h.keep.iter().map(|k| k.to_string()).collect())
            )
        })
    };
    let optimizer = match c.search.racing.as_ref().filter(|r| r.stages.len() > 1) {
        Some(r) => format!(
            "{optimizer}, {} raced over the scenarios in stages of {} (a candidate stops where a paired bootstrap is {} % sure it is worse than the best so far)",
            if r.design_only { "the design" } else { "every batch" },
            r.stages.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", "),
            r.confidence * 100.0
        ),
        None => optimizer,
    };
    doc.push(Block::P(format!(
        "Plant: {whose}M = {} kg, A = {:.3e} m², V₀ = {:.2e} m³, β = {:.2e} Pa, ±{} V; friction `{}` (F_c {} N, F_s {} N, B {} N·s/m); {encoder}; the controller at {} Hz (T_s = {} ms{delay}). \
         {} (seed {seed}; held-out set: seed {}) of {} s drawing {}. Objective: {}; constraints `{}`: GM ≥ {} dB and PM ≥ {}° ({} loop) at every gain of the schedule, \
         saturation ≤ {} of the time. Search: `{}` design of {} over {}{optimizer}. \
         The run made {} ({} episodes) {}.",
        p.mass, p.area, p.volume, p.bulk_modulus, p.u_max,
        spelled(&fr.model), fr.coulomb, fr.static_level, fr.viscous,
        (1.0 / ts).round(), ts * 1e3,
        count(c.scenarios.count, "scenario"), m.holdout_seed, c.duration_s,
        if vary.is_empty() { "nothing (every scenario nominal)".to_owned() } else { vary.join(", ") },
        terms.join(" + "), spelled(&c.objective.constraints), c.analysis.min_gain_margin_db, c.analysis.min_phase_margin_deg, c.analysis.margin_model.label(),
        c.objective.max_saturation_fraction, spelled(&c.search.design), count(c.search.candidates, "point"),
        c.search.free.keys().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", "),
        count(m.evaluations, "evaluation"), m.episodes, effort(m),
    )));
}

/// How the evaluations were made: in how long on how many threads, or over how many shards.
fn effort(m: &crate::runfolder::Manifest) -> String {
    match m.merged_shards {
        Some(n) => format!("in {} run apart and merged", count(n, "shard")),
        None => format!("in {:.1} s on {}", m.wall_s, count(m.threads, "thread")),
    }
}

/// The best gains with their firmware units.
pub fn best_controller(run: &Run<'_>, doc: &mut Vec<Block>) {
    let controller = &run.best.controller;
    let res = run.exp.config.encoder.resolution;
    doc.push(Block::H(2, "Best controller".into()));
    if !run.best.feasible {
        doc.push(Block::P(
            "**No candidate met the constraints.** The least violating one is shown.".into(),
        ));
    }
    for hit in run.exp.config.search.at_bounds(&run.best.parameters) {
        doc.push(Block::P(format!("**Warning:** {}.", hit.message())));
    }
    let counts = |m: f64| match Threshold::new(m, res).max_counts {
        Some(n) => format!("|e| ≤ {n} counts"),
        None => "ideal encoder".into(),
    };
    let rows = vec![
        vec![
            "coarse gain `kp`".into(),
            f(controller.kp, 1),
            "V/m".into(),
            format!("{:.6} V/count", controller.kp * res),
        ],
        vec![
            "switched gain `switched_gain`".into(),
            f(controller.switched_gain, 1),
            "V/m".into(),
            format!("{:.6} V/count", controller.switched_gain * res),
        ],
        vec![
            "switch threshold".into(),
            format!("{:.3}", controller.switch_threshold * 1e6),
            "µm".into(),
            counts(controller.switch_threshold),
        ],
        vec![
            "integral gain `ki`".into(),
            f(controller.ki, 1),
            "V/(m·s)".into(),
            format!("{:.6} V/(count·s)", controller.ki * res),
        ],
        vec![
            "integral threshold".into(),
            format!("{:.3}", controller.integral_threshold * 1e6),
            "µm".into(),
            counts(controller.integral_threshold),
        ],
        vec![
            "hysteresis / blend".into(),
            format!(
                "{:.3} / {:.3}",
                controller.hysteresis * 1e6,
                controller.blend * 1e6
            ),
            "µm".into(),
            String::new(),
        ],
        vec![
            "anti-windup".into(),
            controller
                .anti_windup
                .map(|a| f(a, 3))
                .unwrap_or_else(|| "none".into()),
            "V".into(),
            String::new(),
        ],
        vec![
            "sample time".into(),
            f(controller.sample_time * 1e3, 3),
            "ms".into(),
            String::new(),
        ],
    ];
    doc.push(Block::Table(
        vec![
            "parameter".into(),
            "value".into(),
            "unit".into(),
            "firmware".into(),
        ],
        rows,
    ));
}

/// The set-up checks and which episodes saw the soak.
pub fn checks(run: &Run<'_>, doc: &mut Vec<Block>) {
    let b = &run.best;
    if b.soak_s.is_none() && b.warnings.is_empty() {
        return;
    }
    doc.push(Block::H(2, "Set-up checks".into()));
    if let Some(soak) = b.soak_s {
        let rerank = b
            .rerank
            .as_ref()
            .map(|r| format!(", the final re-ranking ({} s)", r.soak_s))
            .unwrap_or_default();
        doc.push(Block::P(format!(
            "The search's rows ran episodes of {} s. The summaries below (tuning and held-out sets, every controller){rerank}, the check the tune ended with and the export's check ran every scenario {soak} s longer (the soak, `metrics.soak_s`), so that slow stick-slip hunting and a creep out of the band after settling count: a scenario that leaves the band in the soak is unsettled, one that hunts there is a limit cycle.",
            run.exp.config.duration_s
        )));
    }
    if b.warnings.is_empty() {
        doc.push(Block::P("No set-up warning.".into()));
    }
    for w in &b.warnings {
        let refused = if w.kind.refuses_firmware() {
            " **No firmware was written from this run** (unless forced)."
        } else {
            ""
        };
        doc.push(Block::P(format!("⚠ {}.{refused}", w.message)));
    }
}

/// The tuned controller against the paper's on the same scenarios.
pub fn against_baselines(run: &Run<'_>, doc: &mut Vec<Block>) {
    let c = &run.exp.config;
    let summary = |name: &str| run.best.summary_of(name).cloned().unwrap_or_default();
    let mut rows = vec![];
    for (i, (name, _)) in run.ctrls.iter().enumerate() {
        let worst = run.per[i]
            .iter()
            .map(|m| {
                if m.diverged {
                    f64::INFINITY
                } else {
                    m.max_abs_error_tail_m
                }
            })
            .fold(0.0, f64::max);
        let s: Summary = summary(name);
        let obj = |x: f64, raw: f64| {
            if s.feasible {
                f(x, 4)
            } else {
                format!("✗ {}", f(raw, 4))
            }
        };
        rows.push(vec![
            name.clone(),
            obj(s.objective, s.raw_objective),
            obj(s.holdout_objective, s.holdout_raw_objective),
            s.settling_time_s_median.map_or("–".into(), |x| f(x, 4)),
            s.settling_time_s_percentile.map_or("–".into(), |x| f(x, 4)),
            s.limit_cycle_rate
                .map_or("–".into(), |x| format!("{:.1} %", x * 100.0)),
            format!("{:.1}", worst * 1e6),
            opt(s.min_gain_margin_db, 1, ""),
            opt(s.min_phase_margin_deg, 1, ""),
            format!(
                "{} / {}",
                s.min_disk_gain_margin_db.map_or("∞".into(), |x| f(x, 1)),
                opt(s.min_disk_phase_margin_deg, 1, "")
            ),
            match s.stable {
                Some(true) => "yes".into(),
                Some(false) => "**no**".into(),
                None => "–".into(),
            },
        ]);
    }
    doc.push(Block::H(2, "Against the baselines".into()));
    let who: Vec<String> = run
        .ctrls
        .iter()
        .skip(1)
        .map(|(name, k)| {
            let whose = if name == crate::eval::OWN_BASELINE {
                "the experiment's own `[controller]`"
            } else {
                "the paper's"
            };
            format!("`{name}` is {whose} ({})", words::controller(k))
        })
        .collect();
    doc.push(Block::P(format!("Each controller on the same {} (and the objective on the held-out set): {}, at this experiment's sample time. Settling is into ±{} and staying; unsettled scenarios count as the episode length. ✗: violates the constraints (its objective is shown without the penalty). {}", count(c.scenarios.count, "tuning scenario"), who.join("; "), length(c.metrics.band_m), margins_what(run))));
    doc.push(Block::Table(
        [
            "controller",
            "objective",
            "held-out",
            "settling p50 (s)",
            &format!("settling p{} (s)", c.objective.percentile),
            "limit cycles",
            "worst tail error (µm)",
            "min GM (dB)",
            "min PM (°)",
            "disk GM (dB) / PM (°)",
            "stable",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
    intervals(run, doc);
}

/// The held-out objectives' intervals, the best against each baseline with one, and the
/// final re-ranking (when best.json has them).
fn intervals(run: &Run<'_>, doc: &mut Vec<Block>) {
    let b = run.best;
    let ci = |c: (f64, f64)| format!("[{}, {}]", f(c.0, 4), f(c.1, 4));
    let mut who = vec![];
    if let Some(c) = b.summary.holdout_objective_ci95 {
        who.push(format!("tuned {} {}", f(b.holdout_objective, 4), ci(c)));
    }
    for (name, s) in &b.baselines {
        if !s.feasible {
            // its objective is the penalty: say so, as the table does
            who.push(format!(
                "`{name}` ✗ (violates the constraints; {} before the penalty)",
                f(s.holdout_raw_objective, 4)
            ));
        } else if let Some(c) = s.holdout_objective_ci95 {
            who.push(format!("`{name}` {} {}", f(s.holdout_objective, 4), ci(c)));
        }
    }
    if who.is_empty() {
        return;
    }
    let n = run.exp.config.scenarios.count;
    let mut text = format!(
        "Held-out objectives with their 95 % interval (bootstrap over the {n} held-out scenarios): {}.",
        who.join("; ")
    );
    let diffs: Vec<String> = b
        .holdout_differences
        .iter()
        .map(|(name, d)| {
            let verdict = if d.raw_ci95.1 < 0.0 {
                "better with 95 % confidence"
            } else if d.raw_ci95.0 > 0.0 {
                "worse with 95 % confidence"
            } else {
                "not distinguishable on these scenarios"
            };
            format!(
                "`{name}` {} {}: {verdict}",
                f(d.raw_difference, 4),
                ci(d.raw_ci95)
            )
        })
        .collect();
    if !diffs.is_empty() {
        text.push_str(&format!(
            " Tuned minus each baseline on the same held-out scenarios (paired bootstrap, objectives before constraint penalties): {}.",
            diffs.join("; ")
        ));
    }
    doc.push(Block::P(text));
    super::rerank::section(doc, run, b);
}

/// What the margin columns are: the loop and the plants they are the worst over.
pub fn margins_what(run: &Run<'_>) -> String {
    let c = &run.exp.config;
    let b = run.exp.plant_box();
    let model = c.analysis.margin_model.label();
    if !b.is_uncertain() {
        return format!(
            "Margins: the smallest over the schedule's regions, {model} loop, nominal plant."
        );
    }
    format!(
        "Margins: the worst over the schedule's regions and over the uncertain plant the scenarios draw ({}), {model} loop: what the constraints check.",
        describe_sides(&b.parameters)
    )
}

/// Margins of every region of the tuned schedule under the margin model: at the nominal
/// plant and the worst over the uncertain plant, with where.
pub fn margins(run: &Run<'_>, doc: &mut Vec<Block>) {
    let c = &run.exp.config;
    let r = robust_margins(
        Dist::LOCAL,
        run.exp,
        &run.best.controller,
        c.analysis.margin_model,
    );
    let mrows: Vec<Vec<String>> = r
        .regions
        .iter()
        .map(|g| {
            vec![
                f(g.gain_v_per_m, 1),
                f(g.integral_gain_v_per_m_s, 1),
                opt(g.nominal.gain_margin_db, 2, ""),
                opt(g.nominal.phase_margin_deg, 2, ""),
                opt(g.worst_gain_margin.value, 2, ""),
                describe_at(&g.worst_gain_margin.at),
                opt(g.worst_phase_margin.value, 2, ""),
                describe_at(&g.worst_phase_margin.at),
                g.worst_disk_gain_margin
                    .value
                    .map_or("∞".into(), |x| f(x, 2)),
                opt(g.worst_disk_phase_margin.value, 2, ""),
                match &g.unstable_at {
                    None => "yes".into(),
                    Some(at) => format!("**no**, at {}", describe_at(at)),
                },
            ]
        })
        .collect();
    let resonant: Vec<String> = r
        .regions
        .iter()
        .filter(|g| g.max_gain_crossovers > 1)
        .map(|g| {
            format!(
                "K_p {} V/m ({} crossings)",
                f(g.gain_v_per_m, 1),
                g.max_gain_crossovers
            )
        })
        .collect();
    let resonant = if resonant.is_empty() {
        String::new()
    } else {
        format!(
            " |L| crosses 1 more than once somewhere in the box for {} (the oil-column resonance lifts it through 1 again): the worst PM is the smallest over those crossings.",
            resonant.join(", ")
        )
    };
    doc.push(Block::P(format!(
        "Margins of every region of the tuned schedule, {} loop, at the nominal plant and the worst over {} plants of the uncertain-plant box per region (corners, edge points, refinements); constraints GM ≥ {} dB, PM ≥ {}°, and a stable closed loop. The disk margins (symmetric, skew 0: gain and phase varied together) are the worst over the nominal plant, the corners and the edge points; \"stable\" is the verdict of the closed-loop poles at every plant evaluated.{resonant}",
        c.analysis.margin_model.label(),
        r.plants_evaluated,
        c.analysis.min_gain_margin_db,
        c.analysis.min_phase_margin_deg
    )));
    doc.push(Block::Table(
        [
            "K_p (V/m)",
            "K_i (V/(m·s))",
            "GM nominal (dB)",
            "PM nominal (°)",
            "worst GM (dB)",
            "at",
            "worst PM (°)",
            "at",
            "worst disk GM (dB)",
            "worst disk PM (°)",
            "stable",
        ]
        .map(String::from)
        .to_vec(),
        mrows,
    ));
}

/// What rounding the exported controller changed (when the run was exported).
pub fn firmware(run: &Run<'_>, doc: &mut Vec<Block>) {
    let Some(check) = runfolder::export_check(run.dir) else {
        return;
    };
    doc.push(Block::H(2, "Firmware export".into()));
    doc.push(Block::P(format!(
        "`firmware/` holds the exported controller (candidate {}). Before writing, its values were rounded to what the firmware holds and the {} tuning scenarios re-simulated:",
        check.candidate, run.exp.config.scenarios.count
    )));
    if let Some(r) = &check.command_range {
        let dac = r
            .dac_max_counts
            .map(|m| format!(" (the DAC spans ±{m})"))
            .unwrap_or_default();
        doc.push(Block::P(format!(
            "Command range: the firmware clamps at ±{} counts{dac} × {:.4e} V per count = ±{:.4} V; the plant's limit is ±{} V.{}",
            r.firmware_dac_counts,
            r.dac_scale_v_per_count,
            r.firmware_v,
            r.plant_v,
            r.warning
                .as_deref()
                .map(|w| format!(" **Warning:** {w}."))
                .unwrap_or_default()
        )));
    }
    let mut rows = vec![];
    for ch in &check.checks {
        let changes = ch.changes.len();
        let detail: Vec<String> = ch
            .changes
            .iter()
            .take(4)
            .map(|x| {
                format!(
                    "{}: {} → {}",
                    x.metric,
                    json_num(x.tuned),
                    json_num(x.exported)
                )
            })
            .collect();
        rows.push(vec![
            ch.representation.clone(),
            if changes == 0 {
                "none".to_owned()
            } else {
                format!("{changes}: {}", detail.join("; "))
            },
            ch.negligible.to_string(),
        ]);
    }
    doc.push(Block::Table(
        [
            "representation",
            "metrics, constraints or threshold counts that change",
            "rounding-noise differences (≤ 1e-6 rel.)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// How to reproduce the run.
pub fn reproduce(run: &Run<'_>, doc: &mut Vec<Block>) {
    let m = run.manifest;
    doc.push(Block::H(2, "Reproduce".into()));
    doc.push(Block::P(format!(
        "Experiment SHA-256 `{}`, ehatune {} (commit {}). `ehatune reproduce {}` re-runs this manifest and checks that evaluations.csv and best.json come out byte for byte.",
        m.experiment_sha256,
        m.version,
        m.git_commit.as_deref().unwrap_or("unknown"),
        run.dir.display()
    )));
}
