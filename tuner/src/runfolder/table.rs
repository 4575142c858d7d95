//! A run's `evaluations.csv` (and any candidate's results) as typed columns: numbers, flags
//! and text, one value per row, for a binding that hands them over as arrays rather than
//! parse the file itself.

use std::path::Path;

use anyhow::Context as _;
use ehatune_objectives::{Metric, Stat};

use super::evaluations::{Column, CHECKSUM, COLUMNS};
use crate::eval::CandidateResult;

/// One column's values.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    /// Numbers (an empty field is NaN; an infinite gain margin is +∞).
    Numbers(Vec<f64>),
    /// `true`/`false`.
    Flags(Vec<bool>),
    /// Anything else (`stage`, the checksum).
    Text(Vec<String>),
}

/// The result columns a binding reports for a candidate: evaluations.csv's, then the mean of
/// every metric that is not among them.
pub fn result_columns() -> Vec<Column> {
    let mut c = COLUMNS.to_vec();
    for m in Metric::ALL {
        let mean = Column::Stat(m, Stat::Mean);
        if !c.contains(&mean) {
            c.push(mean);
        }
    }
    c
}

/// Column `c` of `r` as a number: an undefined value (a row no scenario scored) is NaN, an
/// infinite gain margin +∞, feasibility 1 or 0.
pub fn number(c: Column, r: &CandidateResult) -> f64 {
    let m = r.measured.as_ref();
    let a = r.aggregate();
    let or_nan = |x: Option<f64>| x.unwrap_or(f64::NAN);
    match c {
        Column::Objective => r.objective,
        Column::RawObjective => r.raw_objective,
        Column::Feasible => f64::from(u8::from(r.feasible)),
        Column::ScenariosMet => or_nan(a.map(|a| a.scenarios as f64)),
        Column::MinGainMarginDb => match m {
            Some(m) => m.min_gain_margin_db.unwrap_or(f64::INFINITY),
            None => f64::NAN,
        },
        Column::MinPhaseMarginDeg => or_nan(m.and_then(|m| m.min_phase_margin_deg)),
        Column::LimitCycleRate => or_nan(a.map(|a| a.limit_cycle_rate)),
        Column::UnsettledRate => or_nan(a.map(|a| a.unsettled_rate)),
        Column::DivergedRate => or_nan(a.map(|a| a.diverged_rate)),
        Column::Stat(s, st) => or_nan(a.map(|a| a.stat(s, st))),
    }
}

/// Every column of the evaluations.csv at `path`, by its header name, in file order.
pub fn evaluations(path: &Path) -> anyhow::Result<Vec<(String, Values)>> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header: Vec<String> = reader.headers()?.iter().map(String::from).collect();
    let mut fields: Vec<Vec<String>> = vec![Vec::new(); header.len()];
    for rec in reader.records() {
        let rec = rec.with_context(|| format!("cannot read {}", path.display()))?;
        for (col, f) in fields.iter_mut().zip(rec.iter()) {
            col.push(f.to_owned());
        }
    }
    Ok(header
        .into_iter()
        .zip(fields)
        .map(|(name, f)| {
            let v = typed(&name, f);
            (name, v)
        })
        .collect())
}

/// A column's fields as the type they hold.
fn typed(name: &str, fields: Vec<String>) -> Values {
    if name == CHECKSUM || name == "stage" {
        return Values::Text(fields);
    }
    if name == Column::Feasible.name() {
        if let Some(flags) = fields.iter().map(|f| f.parse::<bool>().ok()).collect() {
            return Values::Flags(flags);
        }
    }
    let empty = match name == Column::MinGainMarginDb.name() {
        true => f64::INFINITY,
        false => f64::NAN,
    };
    let numbers: Option<Vec<f64>> = (fields.iter())
        .map(|f| match f.is_empty() {
            true => Some(empty),
            false => f.parse::<f64>().ok(),
        })
        .collect();
    match numbers {
        Some(n) => Values::Numbers(n),
        None => Values::Text(fields),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_come_back_typed_and_an_empty_gain_margin_is_infinite() {
        let p = std::env::temp_dir().join(format!("ehatune-table-{}.csv", std::process::id()));
        let text = "index,stage,kp,objective,feasible,min_gain_margin_db,row_checksum\n\
                    0,design,300,1.5,true,,00ff\n1,nelder-mead,400.5,2,false,12.5,a1b2\n";
        std::fs::write(&p, text).expect("write");
        let t = evaluations(&p).expect("read");
        std::fs::remove_file(&p).ok();
        let get = |n: &str| t.iter().find(|(k, _)| k == n).map(|(_, v)| v.clone());
        assert_eq!(get("kp"), Some(Values::Numbers(vec![300.0, 400.5])));
        assert_eq!(get("feasible"), Some(Values::Flags(vec![true, false])));
        assert_eq!(
            get("min_gain_margin_db"),
            Some(Values::Numbers(vec![f64::INFINITY, 12.5]))
        );
        assert_eq!(
            get("stage"),
            Some(Values::Text(vec!["design".into(), "nelder-mead".into()]))
        );
        assert_eq!(
            get(CHECKSUM).map(|v| matches!(v, Values::Text(_))),
            Some(true)
        );
    }

    #[test]
    fn result_columns_hold_every_metric_mean_once() {
        let c = result_columns();
        for m in Metric::ALL {
            let n = c
                .iter()
                .filter(|x| **x == Column::Stat(m, Stat::Mean))
                .count();
            assert_eq!(n, 1, "{}", m.name());
        }
        assert_eq!(&c[..COLUMNS.len()], &COLUMNS[..]);
    }
}
