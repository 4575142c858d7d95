//! The report's final choice: the re-ranking of the search's best on soaked scenarios, its
//! further groups, and the polish around its winner.

use super::render::Block;
use super::verify::pct;
use super::Run;
use crate::runfolder::best::Polish;
use crate::runfolder::Best;

fn f(v: f64, d: usize) -> String {
    format!("{v:.d$}")
}

fn ci((lo, hi): (f64, f64)) -> String {
    format!("[{lo:.4}, {hi:.4}]")
}

/// The re-ranking's paragraphs and table, if the run re-ranked.
pub(super) fn section(doc: &mut Vec<Block>, run: &Run<'_>, b: &Best) {
    let Some(r) = &b.rerank else {
        return;
    };
    doc.push(Block::P(format!(
        "The final choice: the {} best candidates of the search (at least {} % of every range apart) scored again on {} fresh scenarios (seed {}); the best there is the result (row {}{}).",
        r.candidates.len(),
        run.exp.config.search.rerank.as_ref().map_or(0.0, |c| c.separation * 100.0),
        r.scenarios,
        r.seed,
        b.index,
        match r.polish.as_ref().is_some_and(|p| p.taken) {
            true => ", polished on the soak as below",
            false => "",
        }
    )));
    if r.rounds > 1 {
        let top = run.exp.config.search.rerank.as_ref().map_or(0, |c| c.top);
        let v = &run.exp.config.verify;
        doc.push(Block::P(format!(
            "The best of the first {top} hunted or did not settle in more of these soaked scenarios than the requirements allow (limit cycles {}, unsettled {}), so {} more group(s) of the search's next best were scored (`search.rerank.rounds`): its short episodes could not show that hunting.",
            pct(v.limit_cycle_rate.unwrap_or(0.0)),
            pct(v.unsettled_rate.unwrap_or(0.0)),
            r.rounds - 1
        )));
    }
    if let Some(c) = &r.confirmation {
        doc.push(Block::P(format!(
            "The winner met the requirements on these, so it was scored again with {} fresh soaked scenarios more (a few scenarios can place gains at the edge of the hunting on the safe side): over all {}, limit cycles {}, unsettled {}: {}.",
            c.scenarios - r.scenarios,
            c.scenarios,
            pct(c.limit_cycle_rate),
            pct(c.unsettled_rate),
            match c.met {
                true => "within half of what they allow, and each rate's 95 % interval within what it allows (what `verify` would pass on them), confirmed",
                false => "more than half of what they allow, or a rate's 95 % interval above it, so it was polished on all of them as below",
            }
        )));
    }
    if let Some(p) = &r.polish {
        doc.push(Block::P(polish_sentence(p, r.confirmation.is_some())));
    }
    let rows = r
        .candidates
        .iter()
        .map(|c| {
            vec![
                c.index.to_string(),
                f(c.objective, 4),
                format!(
                    "{}{}",
                    f(c.rerank_objective, 4),
                    if c.feasible { "" } else { " ✗" }
                ),
                ci(c.rerank_ci95),
                pct(c.limit_cycle_rate),
                pct(c.unsettled_rate),
            ]
        })
        .collect();
    doc.push(Block::Table(
        [
            "row",
            "objective (search)",
            "objective (re-ranking)",
            "95 % interval",
            "limit cycles",
            "unsettled",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

/// What the polish around the re-ranking's winner found (`search.rerank.polish`).
fn polish_sentence(p: &Polish, after_confirmation: bool) -> String {
    let verdict = match p.taken {
        true => "it meets the requirements there and is the result",
        false => "it does not meet the requirements there either, so the result is the re-ranking's winner: widen the ranges, relax `[verify]` or lengthen `duration_s`",
    };
    let confirmed = match p.confirmed_on {
        Some(n) => format!(
            " Meeting the aim there, it was scored on {} fresh soaked scenarios more (a compass search ends at the edge of the hunting, which a few scenarios place too far out), and searched on from there on all {n} where it missed the aim over them or a rate's 95 % interval rose above what is allowed; the rates below are over those {n}.",
            n - n / (1 + crate::run::CONFIRM_FACTOR)
        ),
        None => String::new(),
    };
    let why = match after_confirmation {
        true => "The winner missing them on the confirmation's scenarios,",
        false => "None of them met the requirements on these soaked scenarios, so",
    };
    format!(
        "{why} a compass search around row {} (`search.rerank.polish`) scored {} candidates on the same scenarios, the requirements as constraints (aiming at limit cycles {} and unsettled {}{}).{confirmed} Its best: objective {}{}, limit cycles {}, unsettled {}; {verdict}.",
        p.start,
        p.evaluations,
        pct(p.aim.0),
        pct(p.aim.1),
        match (p.bounded, after_confirmation) {
            (true, true) => ", and at 95 % intervals within what is allowed",
            _ => "",
        },
        f(p.rerank_objective, 4),
        if p.feasible { "" } else { " ✗" },
        pct(p.limit_cycle_rate),
        pct(p.unsettled_rate),
    )
}
