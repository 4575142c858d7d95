//! The report's verify section, from `verify/verify.json` when `ehatune verify` has run.

use super::render::Block;
use crate::analysis::robust::describe_at;
use crate::runfolder::verify::{self as vfile, Rate, VerifyReport};

pub(super) fn pct(x: f64) -> String {
    format!("{:.2} %", 100.0 * x)
}

fn rate_row(name: &str, r: &Rate) -> Vec<String> {
    vec![
        name.into(),
        format!("{} ({} of {})", pct(r.rate), r.count, r.n),
        format!("{} … {}", pct(r.low), pct(r.high)),
    ]
}

/// The table of `[verify]`'s requirements with their verdicts.
fn requirements(r: &VerifyReport, doc: &mut Vec<Block>) {
    let fig = |x: f64| vfile::figure(x, 4, "");
    doc.push(Block::Table(
        ["requirement", "limit", "estimate", "interval", "verdict"]
            .map(String::from)
            .to_vec(),
        r.requirements
            .iter()
            .map(|x| {
                vec![
                    format!("`{}`", x.key),
                    format!("{} {}", x.relation, x.limit),
                    fig(x.estimate),
                    format!("{} … {}", fig(x.low), fig(x.high)),
                    format!("{:?}", x.verdict).to_lowercase(),
                ]
            })
            .collect(),
    ));
}

/// The sign-off: Monte Carlo, requirements, worst cases, sensitivity. `best` is the run's
/// result: a verify of another candidate is headed as such, so its verdict is not read as
/// the result's.
pub fn section(r: &VerifyReport, best: usize, doc: &mut Vec<Block>) {
    let m = &r.monte_carlo;
    let whose = match r.candidate == best {
        true => String::new(),
        false => format!(" of candidate {} (not the result, row {best})", r.candidate),
    };
    doc.push(Block::H(
        2,
        format!(
            "Verification{whose}: {}",
            format!("{:?}", r.verdict).to_lowercase()
        ),
    ));
    doc.push(Block::P(format!(
        "`ehatune verify` on candidate {}: {} fresh scenarios (seed {}, neither the tuning nor the held-out set), {:.0} % intervals (Wilson for rates, bootstrap for the settling quantiles). Margins ({} loop) are the worst over the uncertain plant: GM {} dB at {}, PM {}° at {}.",
        r.candidate,
        m.scenarios,
        m.seed,
        100.0 * r.confidence,
        r.margins.margin_model,
        r.margins.min_gain_margin_db.map_or("∞".into(), |x| format!("{x:.2}")),
        describe_at(&r.margins.min_gain_margin_at),
        r.margins.min_phase_margin_deg.map_or("—".into(), |x| format!("{x:.2}")),
        describe_at(&r.margins.min_phase_margin_at),
    )));
    let q = |name: &str, i: &crate::runfolder::verify::Interval| {
        vec![
            name.into(),
            vfile::figure(i.value, 3, "s"),
            format!(
                "{} … {}",
                vfile::figure(i.low, 3, "s"),
                vfile::figure(i.high, 3, "s")
            ),
        ]
    };
    doc.push(Block::Table(
        ["figure", "estimate", "interval"]
            .map(String::from)
            .to_vec(),
        vec![
            rate_row("limit cycle", &m.limit_cycle),
            rate_row("unsettled", &m.unsettled),
            rate_row("saturation, pressure or divergence", &m.violation),
            q("settling median", &m.settling_p50_s),
            q("settling p90", &m.settling_p90_s),
        ],
    ));
    requirements(r, doc);
    doc.push(Block::P("Worst cases: a compass search over the continuous scenario keys within their ranges, from the worst Monte Carlo scenarios; each is replayed as a trace in the verify folder.".into()));
    doc.push(Block::Table(
        [
            "maximised",
            "found",
            "Monte Carlo worst",
            "probes",
            "scenario",
        ]
        .map(String::from)
        .to_vec(),
        r.worst_cases
            .iter()
            .map(|w| {
                vec![
                    format!("`{}`", w.target),
                    format!("{:.4e}", w.value),
                    format!("{:.4e}", w.monte_carlo_worst),
                    w.episodes.to_string(),
                    w.values
                        .iter()
                        .filter(|(_, v)| v.len() < 40)
                        .map(|(k, v)| format!("{k} = {v}"))
                        .collect::<Vec<_>>()
                        .join("; "),
                ]
            })
            .collect(),
    ));
    doc.push(Block::Img(
        "verify/worst.svg".into(),
        "Position error (reading) of each worst case found, zoomed to ±20 µm; dashed: the settling band.".into(),
    ));
    if let Some(s) = &r.sensitivity {
        doc.push(Block::Table(
            ["key", "first order S_i", "total S_Ti"]
                .map(String::from)
                .to_vec(),
            s.keys
                .iter()
                .enumerate()
                .map(|(i, k)| {
                    vec![
                        format!("`{k}`"),
                        format!("{:.3}", s.first_order[i]),
                        format!("{:.3}", s.total[i]),
                    ]
                })
                .collect(),
        ));
        doc.push(Block::Img(
            "verify/sensitivity.svg".into(),
            format!("Sobol indices of one scenario's objective over each varied key (Saltelli sampling, N = {}): the share of its variance each key explains alone (first order) and with its interactions (total).", s.samples),
        ));
    }
}
