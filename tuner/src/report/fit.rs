//! The report of a fit run: per trace, the measured and the simulated reading (whole trace,
//! and zoomed to ±10 counts around the final target) with the residual; the fitted parameters
//! with their intervals and identifiability; the held-out check; convergence.

use std::path::Path;

use super::figures;
use super::render::Block;
use super::Run;
use crate::fit::loss::TraceLoss;
use crate::fit::trace::Trace;
use crate::fit::Fit;
use crate::plots::{self, Line};
use crate::runfolder::fit::{FitSummary, TraceResult};
use crate::runfolder::{self, RunData};

fn e4(x: f64) -> String {
    format!("{x:.4e}")
}

/// The blocks of a fit report (plots written into `dir`).
pub fn blocks(dir: &Path, data: &RunData, run: &Run<'_>) -> anyhow::Result<Vec<Block>> {
    let exp = &data.exp;
    let summary = runfolder::fit_summary(dir)?;
    let fit = Fit::load(exp)?.ok_or_else(|| anyhow::anyhow!("{}: not a fit run", dir.display()))?;
    let mut doc = vec![Block::H(1, format!("ehatune fit: `{}`", exp.name))];
    if !exp.config.description.is_empty() {
        doc.push(Block::P(exp.config.description.clone()));
    }
    doc.push(Block::P(format!(
        "{} traces fitted, {} held out; {} candidates evaluated ({} replays) in {:.1} s on {}. Loss at the fit: {:.4} (the sum over the traces of the weighted RMS reading and force errors and feature differences).",
        fit.traces.len(),
        fit.holdout.len(),
        data.manifest.evaluations,
        data.manifest.episodes,
        data.manifest.wall_s,
        crate::words::count(data.manifest.threads, "thread"),
        summary.loss
    )));
    if !summary.mismatch.is_empty() {
        doc.push(Block::H(2, "Model mismatch".into()));
        doc.push(Block::P(format!(
            "The recordings show what the model class cannot produce, so the values below are the best of a model that does not describe the rig; tune on them only knowing that. Signs: {}",
            summary.mismatch.join(" ")
        )));
    }
    parameters(&summary, &mut doc);
    doc.push(Block::H(2, "Traces".into()));
    traces_table(&summary.traces, &mut doc);
    doc.push(Block::H(2, "Held-out traces".into()));
    if summary.holdout.is_empty() {
        doc.push(Block::P("None: add `holdout = [...]` to `[fit]` to check the fit's predictions on traces it did not see.".into()));
    } else {
        traces_table(&summary.holdout, &mut doc);
    }
    let values: Vec<f64> = summary.parameters.iter().map(|p| p.value).collect();
    doc.push(Block::H(2, "Measured against simulated".into()));
    for (i, t) in fit.traces.iter().chain(&fit.holdout).enumerate() {
        let held = i >= fit.traces.len();
        trace_plots(dir, data, &fit, &values, t, i, held, &mut doc)?;
    }
    figures::convergence(run, &mut doc)?;
    Ok(doc)
}

/// The fitted values with bounds, intervals and warnings, and the bootstrap's correlations.
fn parameters(s: &FitSummary, doc: &mut Vec<Block>) {
    doc.push(Block::H(2, "Fitted parameters".into()));
    let slice = "the values that keep the loss within 25 % (+0.1) of the fit's when the parameter alone moves (a slice through the optimum: what the traces tell apart, at no stated confidence)";
    doc.push(Block::P(match &s.bootstrap {
        Some(b) => format!(
            "Interval: {:.0} % confidence, the fit ± {:.3} standard errors (Student t on {} degrees of freedom). The standard errors are the spread of a parametric bootstrap: {} times, every fitted trace was recorded again from the fitted model with fresh encoder noise and the values refitted ({} replays); where the slice is flat, the interval spans at least the slice. Slice: {slice}. `fitted.toml` holds the values as an experiment fragment to `include`.",
            100.0 * b.confidence,
            b.t_quantile,
            b.replicates - 1,
            b.replicates,
            b.replays
        ),
        None => format!("Interval: {slice}; `[fit.intervals] replicates = 0` turned the bootstrap off. `fitted.toml` holds the values as an experiment fragment to `include`."),
    }));
    let range = |lo: f64, hi: f64, narrower: Option<f64>| {
        format!(
            "{} .. {}{}",
            e4(lo),
            e4(hi),
            narrower
                .map(|x| format!(" (narrower than ±{x} %)"))
                .unwrap_or_default()
        )
    };
    let rows = s
        .parameters
        .iter()
        .map(|p| {
            let slice = match (p.slice_low, p.slice_high) {
                (Some(lo), Some(hi)) => range(lo, hi, None),
                _ => "(the interval)".into(),
            };
            // a whole-number key (a lag): its interval is the values that replay as well
            if p.integer {
                return vec![
                    format!("`{}`", p.name),
                    format!("{}", p.value),
                    format!("{} .. {} (whole numbers)", p.interval_low, p.interval_high),
                    "—".into(),
                    "(the interval)".into(),
                    format!("{} .. {}", p.low, p.high),
                    p.warning.clone().unwrap_or_else(|| "identified".into()),
                ];
            }
            vec![
                format!("`{}`", p.name),
                e4(p.value),
                match p.unidentified && p.std_error.is_some() {
                    // the loss is flat there: the interval spans at least the slice
                    true => format!(
                        "{} (at least the slice)",
                        range(p.interval_low, p.interval_high, None)
                    ),
                    false => range(p.interval_low, p.interval_high, p.narrower_than_pct),
                },
                p.std_error.map_or("—".into(), |se| {
                    format!("{} ({:.1} %)", e4(se), 100.0 * se / p.value.abs())
                }),
                slice,
                format!("{} .. {}", e4(p.low), e4(p.high)),
                p.warning.clone().unwrap_or_else(|| "identified".into()),
            ]
        })
        .collect();
    doc.push(Block::Table(
        [
            "key",
            "fitted",
            "interval",
            "standard error",
            "slice",
            "search bounds",
            "identifiability",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
    if let Some(b) = &s.bootstrap {
        correlations(s, b, doc);
    }
}

/// The correlation matrix of the bootstrap's refits, and the pairs that trade off.
fn correlations(s: &FitSummary, b: &crate::fit::bootstrap::Bootstrap, doc: &mut Vec<Block>) {
    doc.push(Block::H(3, "Correlations".into()));
    // (a whole-number key, a lag, is held by the refits: it has no correlation to show)
    let kept: Vec<usize> = (0..s.parameters.len())
        .filter(|&j| !s.parameters[j].integer)
        .collect();
    let names: Vec<String> = kept.iter().map(|&j| s.parameters[j].name.clone()).collect();
    let correlation: Vec<Vec<f64>> = (kept.iter())
        .filter_map(|&j| b.correlation.get(j))
        .map(|row| kept.iter().filter_map(|&k| row.get(k).copied()).collect())
        .collect();
    let mut strong = vec![];
    for (j, row) in correlation.iter().enumerate() {
        for (k, r) in row.iter().enumerate().skip(j + 1) {
            if r.abs() >= 0.7 {
                strong.push(format!("`{}` and `{}` ({r:+.2})", names[j], names[k]));
            }
        }
    }
    doc.push(Block::P(if strong.is_empty() {
        "Of the bootstrap's refits; no pair correlates beyond ±0.7, so each interval can be read on its own.".into()
    } else {
        format!(
            "Of the bootstrap's refits. Strongly correlated: {}: the traces fix a combination of the two better than either, so their intervals are not independent (moving one within its interval moves the other).",
            strong.join(", ")
        )
    }));
    let mut header = vec![String::new()];
    header.extend(names.iter().map(|n| format!("`{n}`")));
    let rows = (names.iter().zip(&correlation))
        .map(|(n, row)| {
            let mut r = vec![format!("`{n}`")];
            r.extend(row.iter().map(|c| format!("{c:+.2}")));
            r
        })
        .collect();
    doc.push(Block::Table(header, rows));
}

/// One row per trace: loss terms and features, simulated against measured.
fn traces_table(traces: &[TraceResult], doc: &mut Vec<Block>) {
    let cell = |l: &Option<TraceLoss>, f: &dyn Fn(&TraceLoss) -> String| {
        l.as_ref().map_or_else(|| "invalid".to_owned(), f)
    };
    let rows = traces
        .iter()
        .map(|t| {
            vec![
                format!("`{}`", t.csv),
                cell(&t.loss, &|l| format!("{:.3}", l.total)),
                cell(&t.loss, &|l| format!("{:.2}", l.rms_counts)),
                cell(&t.loss, &|l| format!("{:.2}", l.residual_lag_correlation)),
                cell(&t.loss, &|l| format!("{:.2}", l.rms_force_n)),
                cell(&t.loss, &|l| {
                    format!("{:.3} / {:.3}", l.simulated.rise_s, l.measured.rise_s)
                }),
                cell(&t.loss, &|l| {
                    format!(
                        "{:.3} / {:.3}",
                        l.simulated.settling_s, l.measured.settling_s
                    )
                }),
                cell(&t.loss, &|l| {
                    format!(
                        "{:+.1} / {:+.1}",
                        l.simulated.final_offset_counts, l.measured.final_offset_counts
                    )
                }),
            ]
        })
        .collect();
    doc.push(Block::Table(
        [
            "trace",
            "loss",
            "RMS reading error (counts)",
            "correlation of successive residuals",
            "RMS A·ΔP error (N)",
            "rise (s) sim / meas",
            "settling ±3 counts (s) sim / meas",
            "final offset (counts) sim / meas",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// The trace's plots: whole, zoomed around the final target, and the residual.
#[allow(clippy::too_many_arguments)]
fn trace_plots(
    dir: &Path,
    data: &RunData,
    fit: &Fit,
    values: &[f64],
    t: &Trace,
    i: usize,
    held: bool,
    doc: &mut Vec<Block>,
) -> anyhow::Result<()> {
    let sim = fit.samples(&data.exp, values, t);
    let count = crate::fit::loss::count_m(data.exp.config.encoder.resolution);
    let target = t.x_ref_m.last().copied().unwrap_or(0.0);
    let name = format!("{}{}", t.spec.csv, if held { " (held out)" } else { "" });
    let meas = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        (0..t.len()).map(|k| (t.t_s[k], f(k))).collect()
    };
    let simp = |f: &dyn Fn(&ehatune_sim::episode::Sample) -> f64| -> Vec<(f64, f64)> {
        sim.iter().map(|s| (s.t_s, f(s))).collect()
    };
    let line = |label: &str, points, color, steps, dashed| Line {
        label: label.to_owned(),
        points,
        color,
        steps,
        dashed,
    };
    let whole = vec![
        line("reference", meas(&|k| t.x_ref_m[k] * 1e3), 3, true, true),
        line(
            "measured reading",
            meas(&|k| t.x_meas_m[k] * 1e3),
            0,
            true,
            false,
        ),
        line(
            "simulated reading",
            simp(&|s| s.x_meas_m * 1e3),
            1,
            true,
            true,
        ),
    ];
    let f_whole = format!("fit_trace{i}.svg");
    plots::lines(
        &dir.join(&f_whole),
        &format!("{name}: measured and simulated at the fitted values"),
        "time (s)",
        "position (mm)",
        &whole,
        None,
        &vec![],
        false,
    )?;
    let zoom = vec![
        line(
            "measured reading",
            meas(&|k| (t.x_meas_m[k] - target) / count),
            0,
            true,
            false,
        ),
        line(
            "simulated reading",
            simp(&|s| (s.x_meas_m - target) / count),
            1,
            true,
            true,
        ),
        line(
            "residual (simulated − measured)",
            sim.iter()
                .filter_map(|s| {
                    t.x_meas_m
                        .get(s.k)
                        .map(|m| (s.t_s, (s.x_meas_m - m) / count))
                })
                .collect(),
            2,
            false,
            false,
        ),
    ];
    let f_zoom = format!("fit_trace{i}_zoom.svg");
    plots::lines(
        &dir.join(&f_zoom),
        &format!("{name}: ±10 counts around the final target, and the residual"),
        "time (s)",
        "reading − final target (counts)",
        &zoom,
        Some((-10.0, 10.0)),
        &vec![(0.0, String::new())],
        false,
    )?;
    doc.push(Block::Img(f_whole, format!("`{}`: the measured encoder reading, the simulated one at the fitted values and the reference.", t.spec.csv)));
    doc.push(Block::Img(f_zoom, format!("`{}` zoomed to ±10 counts of the final target, with the residual (simulated − measured reading).", t.spec.csv)));
    Ok(())
}
