//! `history.csv`: the best objective after each evaluation batch (`evaluations,stage,
//! best_objective`), rewritten from the start on resume.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context as _;

/// Writes history.csv line by line.
pub struct HistoryWriter {
    w: BufWriter<File>,
    path: PathBuf,
}

impl HistoryWriter {
    /// A new file with its header.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let f = File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
        let mut s = Self {
            w: BufWriter::new(f),
            path: path.to_owned(),
        };
        writeln!(s.w, "evaluations,stage,best_objective")?;
        Ok(s)
    }

    /// One batch's line, flushed.
    pub fn line(&mut self, evaluations: usize, stage: &str, best: f64) -> anyhow::Result<()> {
        writeln!(self.w, "{evaluations},{stage},{best}")
            .and_then(|_| self.w.flush())
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

/// (evaluations, best objective) per line; unreadable fields are skipped.
pub fn read(path: &Path) -> anyhow::Result<Vec<(f64, f64)>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header: Vec<String> = r.headers()?.iter().map(String::from).collect();
    let pos = |n: &str| header.iter().position(|h| h == n);
    let (ie, ib) = (pos("evaluations"), pos("best_objective"));
    let mut out = vec![];
    for rec in r.records() {
        let rec = rec?;
        let get = |i: Option<usize>| {
            i.and_then(|i| rec.get(i))
                .and_then(|s| s.parse::<f64>().ok())
        };
        if let (Some(e), Some(b)) = (get(ie), get(ib)) {
            out.push((e, b));
        }
    }
    Ok(out)
}
