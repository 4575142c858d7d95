//! The report's "price of the margin": the front of the objective against a margin (or a
//! limit) from pareto.json, on the search's episodes and on soaked ones, in a plot, a
//! sentence and a table.

use super::render::Block;
use super::Run;
use crate::experiment::search::FrontQuantity;
use crate::runfolder;
use crate::search::front::{Front, Relaxed, Soaked};

/// The front of the objective against a margin (`[search] pareto`, from pareto.json): the
/// sweep's rows, the front on the search's episodes and on soaked ones, its knee, the run's
/// result and the baselines, and what the constraint costs.
pub fn margin_front(run: &Run<'_>, doc: &mut Vec<Block>) -> anyhow::Result<()> {
    let Some(front) = runfolder::read_front(run.dir)? else {
        return Ok(());
    };
    let q = front.quantities[1];
    let unit = q.unit();
    let axis = q.axis();
    let soaked = front.soaked.as_ref();
    let (clipped, cap) = plot(run, &front, &axis)?;
    doc.push(Block::H(
        2,
        match q {
            FrontQuantity::Effort => "The price of less control effort".into(),
            FrontQuantity::PeakDp => "The price of a lower peak pressure".into(),
            _ => "The price of the margin".into(),
        },
    ));
    let levels: Vec<String> = front.levels.iter().map(|l| format!("{l}")).collect();
    doc.push(Block::P(format!(
        "The front of the objective against {axis}: after the search, Nelder-Mead minimised the objective with {} {} {} {unit} in turn (each level from the previous one's optimum), on the search's scenarios. Dots: every row of that sweep that meets the other constraints; the black line: their front on the search's episodes (pareto.csv holds the rows non-dominated over all of the front's quantities).{} `export` and `verify` take any of these rows by its number (their candidate option), and `compare` as the run folder followed by `#ROW`.",
        if q.maximised() { "the margin" } else { q.name() },
        if q.maximised() { "at least" } else { "at most" },
        levels.join(", "),
        match soaked {
            Some(s) => format!(" The red line: the front again on {} fresh scenarios (the re-ranking's), every episode held on for a {} s soak, of the best distinct rows at each level and the run's result; marked on it: the knee, the run's result and the baselines on the same scenarios.", s.scenarios, s.soak_s),
            None => " Marked: the knee and the baselines on the same scenarios.".into(),
        }
    )));
    if let Some(own) = front.constraint {
        let short = price_sentence(q, own, &front.relaxed, front.binding, &front.curve);
        match soaked {
            Some(s) => {
                let long = price_sentence(q, own, &s.relaxed, s.binding, &s.curve);
                doc.push(Block::P(format!(
                    "**Held on for the soak:** {long} On the search's short episodes the same reads: {short} Where the two differ, the soaked figures are the ones to trust: slow hunting and creep only show after the search's episodes end."
                )));
            }
            None => doc.push(Block::P(crate::words::capitalised(&short))),
        }
    }
    doc.push(Block::Img(
        "front.svg".into(),
        format!(
            "The objective against {axis}: the sweep's rows and their fronts.{}",
            if clipped > 0 {
                format!(
                    " {clipped} soaked front point(s) above {cap:.2} are drawn on the top edge (the table below gives them)."
                )
            } else {
                String::new()
            }
        ),
    ));
    if let Some(s) = soaked {
        doc.push(soaked_table(run, &front, s));
    }
    Ok(())
}

/// front.svg: the sweep's rows, the front on the search's episodes and on the soak, the
/// knee, the run's result and the baselines. With how many soaked points it drew on the top
/// edge, above which objective.
fn plot(run: &Run<'_>, front: &Front, axis: &str) -> anyhow::Result<(usize, f64)> {
    let cloud: Vec<(f64, f64)> = front.cloud.iter().map(|c| (c.2, c.1)).collect();
    let xy =
        |c: &[(usize, f64, f64)]| -> Vec<(f64, f64)> { c.iter().map(|c| (c.2, c.1)).collect() };
    let mut fronts = vec![(
        "front on the search's episodes".to_owned(),
        xy(&front.curve),
    )];
    let soaked = front.soaked.as_ref();
    if let Some(s) = soaked {
        fronts.push((
            format!("front on {} soaked scenarios", s.scenarios),
            xy(&s.curve),
        ));
    }
    // the baselines, the knee and the run's result where the honest front puts them
    let (baselines, curve, knee) = match soaked {
        Some(s) => (&s.baselines, &s.curve, s.knee),
        None => (&front.baselines, &front.curve, front.knee),
    };
    let mut marks: Vec<(String, (f64, f64), usize)> = baselines
        .iter()
        .enumerate()
        .filter(|(_, b)| b.quantities[1].abs() < 1e299)
        .map(|(i, b)| (b.name.clone(), (b.quantities[1], b.quantities[0]), i + 1))
        .collect();
    let result = soaked.and_then(|s| {
        let row = s.result?;
        s.scored.iter().find(|p| p.row == row)
    });
    let knee = knee.and_then(|k| curve.iter().find(|c| c.0 == k));
    match knee {
        Some(k) if result.is_some_and(|r| r.row == k.0) => {
            marks.push((
                format!("knee: the run's result (row {})", k.0),
                (k.2, k.1),
                4,
            ));
        }
        _ => {
            if let Some(k) = knee {
                marks.push((format!("knee (row {})", k.0), (k.2, k.1), 0));
            }
            if let Some(r) = result {
                marks.push((
                    format!("the run's result (row {})", r.row),
                    (r.margin, r.objective),
                    4,
                ));
            }
        }
    }
    // a baseline far above the fronts (the paper's P 585) is drawn on the top edge, its
    // objective in its label, rather than flattening them; so is a soaked point far above
    // what the search's episodes gave (a margin that hunts on the soak: the table has it)
    let max = |pts: &mut dyn Iterator<Item = &(f64, f64)>| {
        pts.map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
    };
    let short = max(&mut cloud.iter().chain(&fronts[0].1));
    let top = max(&mut fronts
        .iter()
        .flat_map(|f| &f.1)
        .filter(|p| p.1 <= 3.0 * short.max(0.0)))
    .max(short);
    let cap = 1.25 * top;
    let mut clipped = 0;
    if top.is_finite() && top > 0.0 {
        for p in fronts.iter_mut().skip(1).flat_map(|f| f.1.iter_mut()) {
            if p.1 > cap {
                p.1 = cap;
                clipped += 1;
            }
        }
    }
    for m in &mut marks {
        if top.is_finite() && top > 0.0 && m.1 .1 > cap {
            m.0 = format!("{} (objective {:.1}, above)", m.0, m.1 .1);
            m.1 .1 = cap;
        }
    }
    crate::plots::scatter(
        &run.dir.join("front.svg"),
        &format!(
            "objective against {axis}: {} rows of the sweep",
            front.evaluated
        ),
        axis,
        "objective (weighted terms, no penalty)",
        &cloud,
        &[],
        &fronts,
        &marks,
    )?;
    Ok((clipped, cap))
}

/// The table of the rows scored on the soak: their margin, both objectives, how often they
/// hunt or fail to settle, and whether they are on the soaked front.
fn soaked_table(run: &Run<'_>, front: &Front, s: &Soaked) -> Block {
    let q = front.quantities[1];
    let unit = q.unit();
    let search: std::collections::BTreeMap<usize, f64> =
        front.cloud.iter().map(|c| (c.0, c.1)).collect();
    let on: Vec<usize> = s.curve.iter().map(|c| c.0).collect();
    let pct = |x: f64| format!("{:.1} %", 100.0 * x);
    let rows: Vec<Vec<String>> = s
        .scored
        .iter()
        .map(|p| {
            vec![
                format!(
                    "{}{}",
                    p.row,
                    if Some(p.row) == s.result {
                        " (result)"
                    } else {
                        ""
                    }
                ),
                format!("{:.2}", p.margin),
                (search.get(&p.row).copied())
                    .or((p.row == run.best.index).then_some(run.best.objective))
                    .map_or("–".into(), |o| format!("{o:.4}")),
                format!("{:.4}", p.objective),
                pct(p.limit_cycle_rate),
                pct(p.unsettled_rate),
                if !p.feasible {
                    "infeasible".into()
                } else if on.contains(&p.row) {
                    "yes".into()
                } else {
                    "dominated".into()
                },
            ]
        })
        .collect();
    Block::Table(
        vec![
            "row".into(),
            format!("{} ({unit})", q.name()),
            "objective (search)".into(),
            format!("objective (soaked, {} s)", s.soak_s),
            "limit cycles".into(),
            "unsettled".into(),
            "on the soaked front".into(),
        ],
        rows,
    )
}

/// A level as prose gives it: to 6 decimals at most, trailing zeros dropped (2.2, not
/// 2.2000000000000002).
fn number(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    s.to_owned()
}

/// What the front says the constraint `own` on margin `q` costs: the best point meeting it,
/// whether it binds, and what relaxing it buys.
fn price_sentence(
    q: FrontQuantity,
    own: f64,
    relaxed: &[Relaxed],
    binding: bool,
    curve: &[(usize, f64, f64)],
) -> String {
    let unit = q.unit();
    let rel = q.relation();
    let Some(at) = (curve.iter())
        .filter(|c| {
            if q.maximised() {
                c.2 >= own
            } else {
                c.2 <= own
            }
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return format!(
            "the experiment asks {} {rel} {own} {unit}: no front point meets it.",
            q.name()
        );
    };
    let buys: Vec<String> = relaxed
        .iter()
        .map(|r| match (r.objective, r.row) {
            (Some(o), Some(row)) => format!(
                "to {} {unit}: {o:.4} (row {row}, {:+.1} %)",
                number(r.level),
                (o / at.1 - 1.0) * 100.0
            ),
            _ => format!("to {} {unit}: no front point", number(r.level)),
        })
        .collect();
    format!(
        "the experiment asks {} {rel} {} {unit}: the best front point meeting it scores {:.4} (row {}). {} Relaxing it {}.",
        q.name(),
        number(own),
        at.1,
        at.0,
        match (binding, q.maximised()) {
            (true, true) => "The constraint binds: front points below it score lower.",
            (true, false) => "The constraint binds: front points above it score lower.",
            (false, true) => "The constraint does not bind: no front point below it scores lower.",
            (false, false) => "The constraint does not bind: no front point above it scores lower.",
        },
        buys.join("; ")
    )
}
