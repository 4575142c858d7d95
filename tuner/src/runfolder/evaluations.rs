//! `evaluations.csv`: one row per evaluated candidate, in evaluation order, written and
//! flushed batch by batch; no wall-clock columns, so it is reproducible byte for byte.
//!
//! Columns: `index`, `stage`, the free parameters by name (SI), then [`COLUMNS`], then
//! [`CHECKSUM`]. Readers find every column by name.
//!
//! # The checksum chain
//!
//! Each row ends with a checksum of the row's text and of the checksum before it (the first
//! row's "before" is that of the header line, chained from the experiment's SHA-256). An
//! edited, swapped or dropped row therefore breaks the chain at that row and every row after
//! it: resume, report, export and verify name the first such row instead of trusting it
//! ([`verify`], [`recover_rows`]). It guards against accidents and casual edits, not against
//! someone who recomputes the chain.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use ehatune_objectives::{Metric, Stat};
use sha2::{Digest, Sha256};

use crate::error::UsageError;
use crate::eval::CandidateResult;
use crate::search::{CachedRow, Row, Sketch};

/// What a result column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    /// The objective the optimizers minimise.
    Objective,
    /// The weighted sum before constraint penalties.
    RawObjective,
    /// Whether the constraints hold.
    Feasible,
    /// How many tuning scenarios the row met (the first N, the same for every row): fewer
    /// than the run's for a candidate raced out, whose objective is then an estimate (see
    /// `search::race`); empty for a row that no scenario scored.
    ScenariosMet,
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
pub const COLUMNS: [Column; 18] = [
    Column::Objective,
    Column::RawObjective,
    Column::Feasible,
    Column::ScenariosMet,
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
            Column::ScenariosMet => "scenarios_met".into(),
            Column::MinGainMarginDb => "min_gain_margin_db".into(),
            Column::MinPhaseMarginDeg => "min_phase_margin_deg".into(),
            Column::LimitCycleRate => "limit_cycle_rate".into(),
            Column::UnsettledRate => "unsettled_rate".into(),
            Column::DivergedRate => "diverged_rate".into(),
            // `objective.percentile`'s quantile (the manifest says which)
            Column::Stat(m, Stat::P) => format!("{}_percentile", m.name()),
            Column::Stat(m, s) => format!("{}_{}", m.name(), s.name()),
        }
    }

    /// The field of `r` in this column (empty for an undefined value, and for every
    /// measurement of a row that no scenario scored).
    pub fn field(self, r: &CandidateResult) -> String {
        let opt = |x: Option<f64>| x.map(|v| v.to_string()).unwrap_or_default();
        let m = r.measured.as_ref();
        let a = r.aggregate();
        match self {
            Column::Objective => r.objective.to_string(),
            Column::RawObjective => r.raw_objective.to_string(),
            Column::Feasible => r.feasible.to_string(),
            Column::ScenariosMet => a.map(|a| a.scenarios.to_string()).unwrap_or_default(),
            Column::MinGainMarginDb => opt(m.and_then(|m| m.min_gain_margin_db)),
            Column::MinPhaseMarginDeg => opt(m.and_then(|m| m.min_phase_margin_deg)),
            Column::LimitCycleRate => opt(a.map(|a| a.limit_cycle_rate)),
            Column::UnsettledRate => opt(a.map(|a| a.unsettled_rate)),
            Column::DivergedRate => opt(a.map(|a| a.diverged_rate)),
            Column::Stat(m, s) => opt(a.map(|a| a.stat(m, s))),
        }
    }
}

/// The last column: the row's link in the checksum chain (16 hex digits).
pub const CHECKSUM: &str = "row_checksum";

/// The header line for free parameters `names`.
pub fn header(names: &[String]) -> String {
    let mut h = vec!["index".to_owned(), "stage".to_owned()];
    h.extend(names.iter().cloned());
    h.extend(COLUMNS.iter().map(|c| c.name()));
    h.push(CHECKSUM.to_owned());
    h.join(",")
}

/// The checksum of `text` after the checksum `before`: the first 8 bytes of
/// SHA-256(`before` ␊ `text`), in hex.
fn link(before: &str, text: &str) -> String {
    let mut h = Sha256::new();
    h.update(before.as_bytes());
    h.update(b"\n");
    h.update(text.as_bytes());
    h.finalize()[..8]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Writes rows as they come.
pub struct EvaluationsWriter {
    w: BufWriter<File>,
    path: PathBuf,
    /// The checksum of the last line written.
    before: String,
}

impl EvaluationsWriter {
    /// A new file with its header; the chain starts from the experiment's SHA-256.
    pub fn create(path: &Path, header: &str, experiment_sha256: &str) -> anyhow::Result<Self> {
        let f = File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
        let mut w = BufWriter::new(f);
        writeln!(w, "{header}")?;
        let mut s = Self {
            w,
            path: path.to_owned(),
            before: link(experiment_sha256, header),
        };
        s.flush()?;
        Ok(s)
    }

    /// Appends to an existing file after [`recover_rows`], continuing its chain.
    pub fn append(path: &Path, recovered: &Recovered) -> anyhow::Result<Self> {
        let f = std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("cannot append to {}", path.display()))?;
        Ok(Self {
            w: BufWriter::new(f),
            path: path.to_owned(),
            before: recovered.last_checksum.clone(),
        })
    }

    /// One row from its text (every field but the checksum), chained on.
    pub fn write_text(&mut self, text: &str) -> anyhow::Result<()> {
        self.before = link(&self.before, text);
        writeln!(self.w, "{text},{}", self.before)
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// One row: the search's row and its result.
    pub fn write(&mut self, row: &Row, r: &CandidateResult) -> anyhow::Result<()> {
        let mut f: Vec<String> = vec![row.index.to_string(), row.stage.name().to_owned()];
        f.extend(row.values.iter().map(|v| v.to_string()));
        f.extend(COLUMNS.iter().map(|c| c.field(r)));
        self.write_text(&f.join(","))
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
    /// The checksum of the last whole line (the header's when there are no rows).
    pub last_checksum: String,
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

/// The error for whole row `i` (file line `line_no`) that is not what was written.
fn bad_row(path: &Path, i: usize, line_no: usize, why: &str) -> anyhow::Error {
    UsageError::new(format!(
        "{}: row {i} (line {line_no}) {why}: the file was edited or corrupted after it was written. \
         The {i} rows before it are intact: move the run folder aside and start again, or keep \
         only the first {} lines of the file to resume from them",
        path.display(),
        line_no - 1
    ))
    .into()
}

/// Checks a whole line (without its newline) as row `i` following checksum `before`; returns
/// its fields and its checksum.
fn check_line<'a>(
    path: &Path,
    columns: usize,
    i_index: usize,
    (i, line_no): (usize, usize),
    line: &'a str,
    before: &str,
) -> anyhow::Result<(Vec<&'a str>, String)> {
    let f: Vec<&str> = line.split(',').collect();
    if f.len() != columns {
        let why = format!("has {} fields, not {columns}", f.len());
        return Err(bad_row(path, i, line_no, &why));
    }
    if f[i_index] != i.to_string() {
        let shown = ehatune_sim::error::cut(f[i_index].to_owned());
        let why = format!("has index `{shown}` where {i} belongs");
        return Err(bad_row(path, i, line_no, &why));
    }
    let (text, sum) = line.rsplit_once(',').unwrap_or((line, ""));
    let want = link(before, text);
    if sum != want {
        return Err(bad_row(path, i, line_no, "does not match its checksum"));
    }
    Ok((f, want))
}

/// Reads the whole rows of an evaluations.csv for resuming. A torn last line (no newline: a
/// kill or a full disk mid-write) is cut off the file; any other row that is not what was
/// written (wrong fields, index or checksum) is an error naming it, wherever it is. The
/// header must be the one this experiment writes (`expected`); columns are found by name.
pub fn recover_rows(
    path: &Path,
    expected: &str,
    names: &[String],
    experiment_sha256: &str,
) -> anyhow::Result<Recovered> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let text = String::from_utf8_lossy(&bytes);
    let mut lines = text.split_inclusive('\n');
    let Some(first) = lines.next() else {
        anyhow::bail!("{}: empty", path.display());
    };
    let header_line = first.trim_end_matches('\n');
    let header: Vec<&str> = header_line.split(',').collect();
    check_header(path, &header, expected, first.ends_with('\n'))?;
    let mut keep = first.len();
    let param_names: Vec<&str> = names.iter().map(String::as_str).collect();
    let at = |n: &str| positions(path, &header, &[n]).map(|p| p[0]);
    let (i_index, i_objective, i_feasible) = (at("index")?, at("objective")?, at("feasible")?);
    let (i_raw, i_met) = (at("raw_objective")?, at("scenarios_met")?);
    let (i_gm, i_pm) = (at("min_gain_margin_db")?, at("min_phase_margin_deg")?);
    let i_values = positions(path, &header, &param_names)?;
    let mut before = link(experiment_sha256, header_line);
    let mut rows = vec![];
    for line in lines {
        if !line.ends_with('\n') {
            break; // torn by a kill mid-write: always the last line
        }
        let at = (rows.len(), rows.len() + 2);
        let body = line.trim_end_matches('\n');
        let (f, sum) = check_line(path, header.len(), i_index, at, body, &before)?;
        let Ok(objective) = f[i_objective].parse::<f64>() else {
            return Err(bad_row(
                path,
                at.0,
                at.1,
                "has an objective that is not a number",
            ));
        };
        let num = |i: usize| f[i].parse::<f64>().ok();
        // a row no scenario scored has empty measurement fields
        let sketch = match (num(i_raw), f[i_met].parse::<usize>().ok()) {
            (Some(raw_objective), Some(scenarios)) => Some(Sketch {
                raw_objective,
                gain_margin_db: num(i_gm),
                phase_margin_deg: num(i_pm),
                scenarios,
            }),
            _ => None,
        };
        rows.push(CachedRow {
            values_text: i_values.iter().map(|&i| f[i].to_string()).collect(),
            objective,
            feasible: f[i_feasible] == "true",
            sketch,
        });
        before = sum;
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
        last_checksum: before,
    })
}

/// Checks the checksum chain of a finished or interrupted run's evaluations.csv (a torn last
/// line is ignored); returns the number of whole rows. Reads line by line, so a large sweep
/// stays small in memory.
pub fn verify(path: &Path, experiment_sha256: &str) -> anyhow::Result<usize> {
    for_each_checked_row(path, experiment_sha256, |_, _| Ok(()))
}

/// Calls `f(header, row)` for each whole row of an evaluations.csv after checking it against
/// the chain (the row's text without its checksum; a torn last line is ignored), in order;
/// returns the number of rows. [`verify`] and `ehatune merge` read through it.
pub fn for_each_checked_row(
    path: &Path,
    experiment_sha256: &str,
    mut each: impl FnMut(&str, &str) -> anyhow::Result<()>,
) -> anyhow::Result<usize> {
    use std::io::BufRead;
    let f = File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut r = std::io::BufReader::new(f);
    let mut buf = Vec::new();
    let read = |r: &mut std::io::BufReader<File>, buf: &mut Vec<u8>| {
        buf.clear();
        r.read_until(b'\n', buf)
            .with_context(|| format!("cannot read {}", path.display()))
    };
    read(&mut r, &mut buf)?;
    let header_line = String::from_utf8_lossy(&buf)
        .trim_end_matches('\n')
        .to_owned();
    let header: Vec<&str> = header_line.split(',').collect();
    if header.last() != Some(&CHECKSUM) {
        return Err(UsageError::new(format!(
            "{}: no `{CHECKSUM}` column (written by an older ehatune, or edited): its rows cannot be checked",
            path.display()
        ))
        .into());
    }
    let i_index = positions(path, &header, &["index"])?[0];
    let mut before = link(experiment_sha256, &header_line);
    let mut n = 0;
    while read(&mut r, &mut buf)? > 0 {
        if buf.last() != Some(&b'\n') {
            break;
        }
        let line = String::from_utf8_lossy(&buf[..buf.len() - 1]).into_owned();
        before = check_line(path, header.len(), i_index, (n, n + 2), &line, &before)?.1;
        each(
            &header_line,
            line.rsplit_once(',').map_or(&line[..], |(t, _)| t),
        )?;
        n += 1;
    }
    Ok(n)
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
    let row = r
        .records()
        .nth(n)
        .ok_or_else(|| UsageError::new(format!("row {n}: {} has fewer rows", path.display())))??;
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
        let r0 = row(0, "500", "2.5", "true");
        let r1 = row(1, "600", "1.5", "false");
        let (c0, c1) = chained(&h, &r0, &r1);
        let whole = format!("{h}\n{r0},{c0}\n{r1},{c1}\n");
        let text = format!("{whole}2,design,70");
        let p = file("torn", &text);
        let r = recover_rows(&p, &h, &names, SHA).expect("recovers");
        assert_eq!(r.rows.len(), 2);
        assert_eq!(r.rows[1].values_text, vec!["600".to_owned()]);
        assert_eq!((r.rows[0].objective, r.rows[0].feasible), (2.5, true));
        assert_eq!((r.rows[1].objective, r.rows[1].feasible), (1.5, false));
        assert_eq!(r.discarded_bytes, "2,design,70".len());
        assert_eq!(r.last_checksum, c1);
        assert_eq!(std::fs::read_to_string(&p).expect("read"), whole);
        assert_eq!(verify(&p, SHA).expect("intact"), 2);
        let _ = std::fs::remove_file(&p);
    }

    const SHA: &str = "00ff";

    /// The checksums of two rows after header `h`.
    fn chained(h: &str, r0: &str, r1: &str) -> (String, String) {
        let c0 = link(&link(SHA, h), r0);
        let c1 = link(&c0, r1);
        (c0, c1)
    }

    #[test]
    fn an_edited_middle_row_is_named_and_nothing_is_cut() {
        let names = vec!["kp".to_owned()];
        let h = header(&names);
        let n = COLUMNS.len();
        let row = |i: usize, obj: &str| {
            let mut f = vec![i.to_string(), "design".into(), "500".into(), obj.into()];
            f.extend((1..n).map(|_| "0".to_owned()));
            f.join(",")
        };
        let (r0, r1) = (row(0, "2.5"), row(1, "1.5"));
        let (c0, c1) = chained(&h, &r0, &r1);
        let r2 = row(2, "3.0");
        let c2 = link(&c1, &r2);
        // row 1's objective lowered by hand; rows 0 and 2 untouched
        let text = format!(
            "{h}\n{r0},{c0}\n{},{c1}\n{r2},{c2}\n",
            r1.replace(",1.5,", ",0.1,")
        );
        let p = file("edited", &text);
        for e in [
            recover_rows(&p, &h, &names, SHA).expect_err("refused"),
            verify(&p, SHA).expect_err("refused"),
        ] {
            let e = e.to_string();
            assert!(
                e.contains("row 1 (line 3) does not match its checksum")
                    && e.contains("keep only the first 2 lines"),
                "{e}"
            );
        }
        assert_eq!(std::fs::read_to_string(&p).expect("read"), text);
        // the same file read against another experiment's hash fails at row 0
        let e = verify(&p, "another").expect_err("refused").to_string();
        assert!(e.contains("row 0 (line 2)"), "{e}");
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
        let e = recover_rows(&p, &h, &names, SHA)
            .expect_err("refused")
            .to_string();
        assert!(
            e.contains("`wall_ms`") && e.contains("does not match"),
            "{e}"
        );
        let p2 = file("missing", &format!("{}\n", h.replace(",feasible", "")));
        let e = recover_rows(&p2, &h, &names, SHA)
            .expect_err("refused")
            .to_string();
        assert!(e.contains("missing columns: `feasible`"), "{e}");
        let _ = std::fs::remove_file(&p);
        let _ = std::fs::remove_file(&p2);
    }
}
