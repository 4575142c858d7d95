//! `evaluations.csv`: one row per evaluated candidate, in evaluation order, written and
//! flushed batch by batch; no wall-clock columns, so it is reproducible byte for byte.
//!
//! Columns: `index`, `stage`, the free parameters by name (SI), then [`COLUMNS`]. Readers find
//! every column by name.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use ehatune_objectives::{Metric, Stat};

use crate::error::UsageError;
use crate::eval::CandidateResult;
use crate::search::{CachedRow, Row};

/// What a result column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    /// The objective the optimizers minimise.
    Objective,
    /// The weighted sum before constraint penalties.
    RawObjective,
    /// Whether the constraints hold.
    Feasible,
    /// Smallest gain margin over the regions, dB (empty = infinite).
    MinGainMarginDb,
    /// Smallest phase margin, degrees.
    MinPhaseMarginDeg,
    /// Fraction of scenarios with a limit cycle.
    LimitCycleRate,
    /// Fraction not settled.
    UnsettledRate,
    /// Fraction diverged.
    DivergedRate,
    /// A statistic of a metric over the scenarios.
    Stat(Metric, Stat),
}

/// The result columns, in file order.
pub const COLUMNS: [Column; 17] = [
    Column::Objective,
    Column::RawObjective,
    Column::Feasible,
    Column::MinGainMarginDb,
    Column::MinPhaseMarginDeg,
    Column::Stat(Metric::SettlingTime, Stat::Median),
    Column::Stat(Metric::SettlingTime, Stat::P),
    Column::Stat(Metric::SettlingTime, Stat::Worst),
    Column::LimitCycleRate,
    Column::UnsettledRate,
    Column::DivergedRate,
    Column::Stat(Metric::LimitCycleAmplitude, Stat::Worst),
    Column::Stat(Metric::MaxAbsErrorTail, Stat::Worst),
    Column::Stat(Metric::Overshoot, Stat::Worst),
    Column::Stat(Metric::RecoveryTime, Stat::Mean),
    Column::Stat(Metric::PeakU, Stat::Worst),
    Column::Stat(Metric::SaturationFraction, Stat::Worst),
];

impl Column {
    /// The column's name in the header.
    pub fn name(self) -> String {
        match self {
            Column::Objective => "objective".into(),
            Column::RawObjective => "raw_objective".into(),
            Column::Feasible => "feasible".into(),
            Column::MinGainMarginDb => "min_gain_margin_db".into(),
            Column::MinPhaseMarginDeg => "min_phase_margin_deg".into(),
            Column::LimitCycleRate => "limit_cycle_rate".into(),
            Column::UnsettledRate => "unsettled_rate".into(),
            Column::DivergedRate => "diverged_rate".into(),
            // the percentile column has always been called p90 (the default percentile; it
            // holds `objective.percentile`'s)
            Column::Stat(m, Stat::P) => format!("{}_p90", m.name()),
            Column::Stat(m, s) => format!("{}_{}", m.name(), s.name()),
        }
    }

    /// The field of `r` in this column (empty for an undefined value).
    pub fn field(self, r: &CandidateResult) -> String {
        let a = &r.aggregate;
        let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
        match self {
            Column::Objective => r.score.objective.to_string(),
            Column::RawObjective => r.score.raw.to_string(),
            Column::Feasible => r.score.feasible.to_string(),
            Column::MinGainMarginDb => opt(r.min_gain_margin_db),
            Column::MinPhaseMarginDeg => opt(r.min_phase_margin_deg),
            Column::LimitCycleRate => a.limit_cycle_rate.to_string(),
            Column::UnsettledRate => a.unsettled_rate.to_string(),
            Column::DivergedRate => a.diverged_rate.to_string(),
            Column::Stat(m, s) => opt(a.stat(m, s)),
        }
    }
}

/// The header line for free parameters `names`.
pub fn header(names: &[String]) -> String {
    let mut h = vec!["index".to_owned(), "stage".to_owned()];
    h.extend(names.iter().cloned());
    h.extend(COLUMNS.iter().map(|c| c.name()));
    h.join(",")
}

/// Writes rows as they come.
pub struct EvaluationsWriter {
    w: BufWriter<File>,
    path: PathBuf,
}

impl EvaluationsWriter {
    /// A new file with its header.
    pub fn create(path: &Path, header: &str) -> anyhow::Result<Self> {
        let f = File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
        let mut w = BufWriter::new(f);
        writeln!(w, "{header}")?;
        let mut s = Self {
            w,
            path: path.to_owned(),
        };
        s.flush()?;
        Ok(s)
    }

    /// Appends to an existing file (after [`recover_rows`]).
    pub fn append(path: &Path) -> anyhow::Result<Self> {
        let f = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("cannot append to {}", path.display()))?;
        Ok(Self {
            w: BufWriter::new(f),
            path: path.to_owned(),
        })
    }

    /// One row: the search's row and its result.
    pub fn write(&mut self, row: &Row, r: &CandidateResult) -> anyhow::Result<()> {
        let mut f: Vec<String> = vec![row.index.to_string(), row.stage.to_owned()];
        f.extend(row.values.iter().map(|v| v.to_string()));
        f.extend(COLUMNS.iter().map(|c| c.field(r)));
        writeln!(self.w, "{}", f.join(","))
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// Flushes what was written.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.w
            .flush()
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

/// The rows of an evaluations.csv recovered for a resume.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// The whole rows, in order.
    pub rows: Vec<CachedRow>,
    /// Bytes of a torn last row that were cut off the file.
    pub discarded_bytes: usize,
}

/// Position of each of `names` in a header; the error names the file and the missing column.
fn positions(path: &Path, header: &[&str], names: &[&str]) -> anyhow::Result<Vec<usize>> {
    names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| anyhow::anyhow!("{}: no column `{n}` in the header", path.display()))
        })
        .collect()
}

/// Reads the whole rows of an evaluations.csv for resuming: a torn last line (no newline, or
/// the wrong number of fields) and anything after it are dropped, and the file is truncated
/// to the whole rows. The header must be the one this experiment writes (`expected`); columns
/// are found by name.
pub fn recover_rows(path: &Path, expected: &str, names: &[String]) -> anyhow::Result<Recovered> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    let mut lines = text.split_inclusive('\n');
    let Some(first) = lines.next() else {
        anyhow::bail!("{}: empty", path.display());
    };
    let header: Vec<&str> = first.trim_end_matches('\n').split(',').collect();
    check_header(path, &header, expected, first.ends_with('\n'))?;
    let mut keep = first.len();
    let param_names: Vec<&str> = names.iter().map(String::as_str).collect();
    let at = |n: &str| positions(path, &header, &[n]).map(|p| p[0]);
    let (i_index, i_objective, i_feasible) = (at("index")?, at("objective")?, at("feasible")?);
    let i_values = positions(path, &header, &param_names)?;
    let mut rows = vec![];
    for line in lines {
        if !line.ends_with('\n') {
            break; // torn by a kill mid-write
        }
        let f: Vec<&str> = line.trim_end_matches('\n').split(',').collect();
        if f.len() != header.len() || f[i_index] != rows.len().to_string() {
            break;
        }
        let Ok(objective) = f[i_objective].parse::<f64>() else {
            break;
        };
        rows.push(CachedRow {
            values_text: i_values.iter().map(|&i| f[i].to_string()).collect(),
            objective,
            feasible: f[i_feasible] == "true",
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
    }
    Ok(Recovered {
        rows,
        discarded_bytes: bytes.len() - keep,
    })
}

/// A resumed run appends rows in this version's layout, so the header on disk must be it;
/// the error says which columns differ.
fn check_header(path: &Path, header: &[&str], expected: &str, whole: bool) -> anyhow::Result<()> {
    let want: Vec<&str> = expected.split(',').collect();
    if header == want.as_slice() && whole {
        return Ok(());
    }
    let extra: Vec<&str> = header
        .iter()
        .filter(|h| !want.contains(h))
        .copied()
        .collect();
    let missing: Vec<&str> = want
        .iter()
        .filter(|w| !header.contains(w))
        .copied()
        .collect();
    let what = match (extra.is_empty(), missing.is_empty()) {
        (true, true) if whole => "the same columns in another order".to_owned(),
        (true, true) => "no whole header line".to_owned(),
        _ => {
            let mut parts = vec![];
            if !extra.is_empty() {
                parts.push(format!(
                    "columns this experiment does not write: `{}`",
                    extra.join("`, `")
                ));
            }
            if !missing.is_empty() {
                parts.push(format!("missing columns: `{}`", missing.join("`, `")));
            }
            parts.join("; ")
        }
    };
    anyhow::bail!(
        "{}: header `{}` does not match this experiment's ({what}); was the experiment or ehatune changed?",
        path.display(),
        header.join(",")
    )
}

/// The free-parameter values (SI) of row `n`, found by column name; a missing row is a usage
/// error (`--candidate`).
pub fn candidate_values(path: &Path, n: usize, names: &[String]) -> anyhow::Result<Vec<f64>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header: Vec<String> = r.headers()?.iter().map(String::from).collect();
    let row = r.records().nth(n).ok_or_else(|| {
        UsageError::new(format!(
            "--candidate {n}: {} has fewer rows",
            path.display()
        ))
    })??;
    names
        .iter()
        .map(|name| {
            let i = header
                .iter()
                .position(|h| h == name)
                .ok_or_else(|| anyhow::anyhow!("{}: no column {name}", path.display()))?;
            row[i]
                .parse::<f64>()
                .with_context(|| format!("{}: row {n}, {name}", path.display()))
        })
        .collect()
}

/// Streams the rows, giving `f` the fields of `columns` (by name; `None` where the column is
/// absent or the row short), so a 100,000-row sweep stays small in memory. Returns the row
/// count.
pub fn for_each_row(
    path: &Path,
    columns: &[&str],
    mut f: impl FnMut(&[Option<&str>]),
) -> anyhow::Result<usize> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header: Vec<String> = reader.headers()?.iter().map(String::from).collect();
    let pos: Vec<Option<usize>> = columns
        .iter()
        .map(|c| header.iter().position(|h| h == c))
        .collect();
    let mut n = 0;
    let mut rec = csv::StringRecord::new();
    while reader.read_record(&mut rec)? {
        n += 1;
        let fields: Vec<Option<&str>> = pos.iter().map(|p| p.and_then(|i| rec.get(i))).collect();
        f(&fields);
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("ehatune-eval-{}-{name}", std::process::id()));
        std::fs::write(&p, text).expect("write");
        p
    }

    #[test]
    fn recovered_rows_are_read_by_column_name_and_a_torn_row_is_cut() {
        let names = vec!["kp".to_owned()];
        let h = header(&names);
        let n = COLUMNS.len();
        let row = |i: usize, kp: &str, obj: &str, feasible: &str| {
            let mut f = vec![
                i.to_string(),
                "design".into(),
                kp.into(),
                obj.into(),
                "0".into(),
            ];
            f.push(feasible.into());
            f.extend((3..n).map(|_| "0".to_owned()));
            f.join(",")
        };
        let whole = format!(
            "{h}\n{}\n{}\n",
            row(0, "500", "2.5", "true"),
            row(1, "600", "1.5", "false")
        );
        let text = format!("{whole}2,design,70");
        let p = file("torn", &text);
        let r = recover_rows(&p, &h, &names).expect("recovers");
        assert_eq!(r.rows.len(), 2);
        assert_eq!(r.rows[1].values_text, vec!["600".to_owned()]);
        assert_eq!((r.rows[0].objective, r.rows[0].feasible), (2.5, true));
        assert_eq!((r.rows[1].objective, r.rows[1].feasible), (1.5, false));
        assert_eq!(r.discarded_bytes, "2,design,70".len());
        assert_eq!(std::fs::read_to_string(&p).expect("read"), whole);
        let _ = std::fs::remove_file(&p);
    }

    #[test]
    fn a_header_with_other_columns_is_refused_with_them_named() {
        let names = vec!["kp".to_owned()];
        let h = header(&names);
        let p = file(
            "foreign",
            &format!("{}\n", h.replace("stage,", "stage,wall_ms,")),
        );
        let e = recover_rows(&p, &h, &names)
            .expect_err("refused")
            .to_string();
        assert!(
            e.contains("`wall_ms`") && e.contains("does not match"),
            "{e}"
        );
        let p2 = file("missing", &format!("{}\n", h.replace(",feasible", "")));
        let e = recover_rows(&p2, &h, &names)
            .expect_err("refused")
            .to_string();
        assert!(e.contains("missing columns: `feasible`"), "{e}");
        let _ = std::fs::remove_file(&p);
        let _ = std::fs::remove_file(&p2);
    }
}
