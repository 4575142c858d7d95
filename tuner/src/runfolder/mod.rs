//! The run folder, `results/<experiment>/<run-id>/`: the only code that reads or writes its
//! files. Everyone else asks this module, through typed structs.
//!
//! - `manifest.json` ([`Manifest`]): the resolved experiment, its SHA-256, seeds, versions,
//!   threads, timings, status;
//! - `evaluations.csv` ([`evaluations`]): one row per evaluated candidate, columns by name;
//! - `history.csv` ([`history`]): the best objective after each batch;
//! - `best.json` ([`Best`]): the best candidate, its objective on the tuning and held-out
//!   scenarios, and the paper's controllers as baselines;
//! - `export_check.json` ([`ExportCheck`]): what the firmware rounding changed;
//! - for a fit, `fit.json` ([`fit::FitSummary`]) and `fitted.toml`.
//!
//! JSON files are written to a temporary file and renamed, so a kill never leaves half a file.

pub mod best;
pub mod episodes;
pub mod evaluations;
pub mod export_check;
pub mod fit;
pub mod history;
pub mod inputs;
pub mod lock;
pub mod manifest;
pub mod shards;
pub mod table;
pub mod verify;

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use ehatune_sim::prelude::ControllerConfig;
use serde::de::DeserializeOwned;
use serde::Serialize;

pub use best::{Best, Summary};
pub use export_check::{Change, Check, CommandRange, ExportCheck, Fixed};
pub use manifest::{InputFile, Manifest, Mode, Shard, Status};
pub use shards::MAX_SHARDS;

use crate::error::{Remedy, UsageError};
use crate::experiment::Experiment;

/// The files of a run folder.
pub const MANIFEST: &str = "manifest.json";
/// See [`MANIFEST`].
pub const BEST: &str = "best.json";
/// See [`MANIFEST`].
pub const EVALUATIONS: &str = "evaluations.csv";
/// See [`MANIFEST`].
pub const HISTORY: &str = "history.csv";
/// See [`MANIFEST`].
pub const EXPORT_CHECK: &str = "export_check.json";
/// A fit's intervals and per-trace losses.
pub const FIT: &str = "fit.json";
/// The front of the objective against a margin (`[search] pareto`), with what it says.
pub const PARETO_JSON: &str = "pareto.json";
/// The front, one line per non-dominated row.
pub const PARETO_CSV: &str = "pareto.csv";
/// A fit's result as an experiment fragment.
pub const FITTED: &str = "fitted.toml";

/// A run read back from its folder.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The experiment, rebuilt from the manifest's resolved TOML.
    pub exp: Experiment,
    /// The manifest.
    pub manifest: Manifest,
    /// best.json.
    pub best: Best,
}

impl RunData {
    /// The best controller.
    pub fn controller(&self) -> &ControllerConfig {
        &self.best.controller
    }
}

/// A run's pareto.json (`None`: the run searched no front).
pub fn read_front(dir: &Path) -> anyhow::Result<Option<crate::search::front::Front>> {
    let path = dir.join(PARETO_JSON);
    if !path.exists() {
        return Ok(None);
    }
    read_json(&path).map(Some)
}

fn read_json<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = crate::files::read_text(path, MAX_JSON_BYTES)
        .with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "{} is not valid JSON of an ehatune run folder (hand-edited, or from another version?)",
            path.display()
        )
    })
}

/// A usage error unless `dir` is a run folder (it has a manifest).
pub fn require_run_folder(dir: &Path) -> anyhow::Result<()> {
    if !dir.join(MANIFEST).is_file() {
        return Err(UsageError::new(format!(
            "{} is not a run folder (no {MANIFEST}): pass a folder that sweep, tune or fit wrote",
            dir.display()
        ))
        .into());
    }
    Ok(())
}

/// Locks run folder `dir` for `what` (a command that writes there), after checking it is one.
pub fn lock_run(dir: &Path, what: &str) -> anyhow::Result<lock::RunLock> {
    require_run_folder(dir)?;
    lock::RunLock::acquire(dir, what)
}

/// Locks run folder `dir` for `what`, a command that writes to `out` (`None`: into `dir`):
/// as a writer when `out` is inside `dir`, else as a reader, which a read-only folder
/// (an archive, a shared results folder) lets it be ([`lock::RunLock::acquire_reader`]).
pub fn lock_run_for(dir: &Path, out: Option<&Path>, what: &str) -> anyhow::Result<lock::RunLock> {
    require_run_folder(dir)?;
    let inside = |o: &Path| {
        let absolute = |p: &Path| {
            p.canonicalize()
                .or_else(|_| std::path::absolute(p))
                .unwrap_or_else(|_| p.to_owned())
        };
        let (d, mut o) = (absolute(dir), absolute(o));
        // an output not made yet: its nearest existing folder decides
        while !o.exists() {
            match o.parent() {
                Some(p) => o = p.to_owned(),
                None => break,
            }
        }
        absolute(&o).starts_with(d)
    };
    match out {
        Some(o) if !inside(o) => lock::RunLock::acquire_reader(dir, what),
        _ => lock::RunLock::acquire(dir, what),
    }
}

/// The largest JSON file of a run folder, bytes (128 MiB): a manifest holds the resolved
/// experiment twice (as JSON and as TOML), so an experiment at the 16 MiB input cap fits.
/// [`write_json`] refuses to write a larger one.
pub const MAX_JSON_BYTES: u64 = 128 << 20;

/// Reads a run folder's manifest and rebuilds its experiment (no best.json needed).
pub fn load_manifest(dir: &Path) -> anyhow::Result<(Experiment, Manifest)> {
    require_run_folder(dir)?;
    let manifest: Manifest = read_json(&dir.join(MANIFEST))?;
    let sha = inputs::sha256_hex(manifest.experiment_toml.as_bytes());
    if sha != manifest.experiment_sha256 {
        return Err(UsageError::new(format!(
            "{}: its experiment_toml does not match its experiment_sha256 (edited by hand?); the run cannot be trusted",
            dir.join(MANIFEST).display()
        ))
        .into());
    }
    // the data files first: the experiment reads them again, and must read what the run did
    inputs::check(dir, &manifest)?;
    let exp = Experiment::from_str(
        &manifest.experiment_toml,
        Path::new(&manifest.experiment_file),
        &[],
    )?;
    Ok((exp, manifest))
}

/// Reads a run folder back: the experiment from the manifest, and best.json.
pub fn load(dir: &Path) -> anyhow::Result<RunData> {
    let (exp, manifest) = load_manifest(dir)?;
    if let Some(s) = manifest.shard {
        return Err(UsageError::with(
            format!(
                "{} is shard {}/{} of a `{}`, not a whole run",
                dir.display(),
                s.index,
                s.count,
                manifest.command.command(),
            ),
            Remedy::Merge { count: s.count },
        )
        .into());
    }
    let best: Best = read_json(&dir.join(BEST))?;
    evaluations::verify(&dir.join(EVALUATIONS), &manifest.experiment_sha256)?;
    check_best(dir, &best)?;
    Ok(RunData {
        exp,
        manifest,
        best,
    })
}

/// fit.json of a fit run.
pub fn fit_summary(dir: &Path) -> anyhow::Result<fit::FitSummary> {
    read_json(&dir.join(FIT))
}

/// export_check.json, if the run has one that reads.
pub fn export_check(dir: &Path) -> Option<ExportCheck> {
    read_json(&dir.join(EXPORT_CHECK)).ok()
}

/// Writes `v` as pretty JSON (and a newline) to a temporary file and renames it into place.
pub fn write_json(path: &Path, v: &impl Serialize) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(v)?;
    text.push('\n');
    // what cannot be read back is not written: a run folder no command could open
    if text.len() as u64 > MAX_JSON_BYTES {
        return Err(UsageError::new(format!(
            "{} would be {} MiB, over the {} MiB a run folder's JSON is read back with: the experiment is too large (put long signals in CSV tables, `reference.csv`)",
            path.display(),
            text.len() >> 20,
            MAX_JSON_BYTES >> 20
        ))
        .into());
    }
    crate::files::write_atomic(path, text.as_bytes())
}

/// Writes `v` as [`write_json`] does, with every object's keys in sorted order.
pub fn write_json_sorted(path: &Path, v: &impl Serialize) -> anyhow::Result<()> {
    write_json(path, &serde_json::to_value(v)?)
}

/// Canonical TOML of the resolved experiment and its SHA-256.
pub fn resolved(exp: &Experiment) -> (String, String) {
    let text = toml::to_string(&exp.config).unwrap_or_default();
    let hash = inputs::sha256_hex(text.as_bytes());
    (text, hash)
}

/// The SHA-256 of a controller (of its JSON): what a verify shard records of the controller
/// it verified.
pub fn controller_sha256(c: &ControllerConfig) -> String {
    inputs::sha256_hex(serde_json::to_string(c).unwrap_or_default().as_bytes())
}

/// The commit the binary was built from (when built from a git checkout).
pub fn git_commit() -> Option<String> {
    let c = env!("EHATUNE_GIT_COMMIT");
    (!c.is_empty()).then(|| c.to_owned())
}

/// `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // civil-from-days (Howard Hinnant)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Creates the run folder: `out`, or `results/<name>/<UTC time>` (with `-2`, `-3`, ... if
/// taken). An existing non-empty folder is a usage error.
pub fn create(name: &str, out: &Option<PathBuf>) -> anyhow::Result<PathBuf> {
    let dir = match out {
        Some(d) => d.clone(),
        None => {
            let stamp: String = utc_stamp(std::time::SystemTime::now())
                .chars()
                .filter(|c| c.is_ascii_digit() || *c == 'T')
                .collect();
            let base = Path::new("results").join(name);
            let mut d = base.join(&stamp);
            let mut k = 2;
            while d.exists() {
                d = base.join(format!("{stamp}-{k}"));
                k += 1;
            }
            d
        }
    };
    if dir.exists()
        && std::fs::read_dir(&dir)
            .map(|mut r| r.next().is_some())
            .unwrap_or(true)
    {
        return Err(UsageError::with(
            format!(
                "run folder {} already exists and is not empty",
                dir.display()
            ),
            Remedy::OtherOutput,
        )
        .into());
    }
    // a path through a regular file is the user's to fix (exit 2), not a failure
    if let Some(file) = dir.ancestors().find(|a| a.is_file()) {
        return Err(UsageError::with(
            format!(
                "cannot create run folder {}: {} is a file, not a folder",
                dir.display(),
                file.display()
            ),
            Remedy::OtherOutput,
        )
        .into());
    }
    std::fs::create_dir_all(&dir)
        .with_context(|| format!("cannot create run folder {}", dir.display()))?;
    Ok(dir)
}

/// The first line where `a`'s and `b`'s evaluations.csv or best.json differ, described with
/// both paths (what `reproduce` reports), or `None` when both are byte-identical.
pub fn first_difference(a: &Path, b: &Path) -> anyhow::Result<Option<String>> {
    for f in [EVALUATIONS, BEST] {
        let x = std::fs::read_to_string(a.join(f))
            .with_context(|| format!("cannot read {}", a.join(f).display()))?;
        let y = std::fs::read_to_string(b.join(f))
            .with_context(|| format!("cannot read {}", b.join(f).display()))?;
        if x == y {
            continue;
        }
        let (i, (lx, ly)) = x
            .lines()
            .chain(std::iter::repeat(""))
            .zip(y.lines().chain(std::iter::repeat("")))
            .enumerate()
            .find(|(_, (p, q))| p != q)
            .unwrap_or((0, ("", "")));
        let what = if f == EVALUATIONS {
            format!("row {}", i.saturating_sub(1))
        } else {
            format!("line {}", i + 1)
        };
        return Ok(Some(format!(
            "{f} differs at {what} (line {} of the file)\n  {}: {lx}\n  {}: {ly}",
            i + 1,
            a.join(f).display(),
            b.join(f).display()
        )));
    }
    Ok(None)
}

/// Rows of a run's evaluations.csv (0 if unreadable).
pub fn evaluation_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join(EVALUATIONS))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// best.json must be the row of evaluations.csv it names: its parameters and objective; or,
/// polished on the soak (`search.rerank.polish`), the polish's best that started there.
fn check_best(dir: &Path, best: &Best) -> anyhow::Result<()> {
    let names: Vec<String> = best.parameters.keys().cloned().collect();
    let path = dir.join(EVALUATIONS);
    let polished = (best.rerank.as_ref().and_then(|r| r.polish.as_ref())).filter(|p| p.taken);
    let values = match polished {
        Some(p) if p.start == best.index && evaluation_rows(dir) > best.index => {
            let same = p.parameters == best.parameters;
            return match same {
                true => Ok(()),
                false => Err(UsageError::new(format!(
                    "{}: its parameters are not those its polish found (edited by hand?); the run cannot be trusted",
                    dir.join(BEST).display()
                ))
                .into()),
            };
        }
        _ => evaluations::candidate_values(&path, best.index, &names)?,
    };
    let mut objective = None;
    let mut row = 0usize;
    evaluations::for_each_row(&path, &["objective"], |c| {
        if row == best.index {
            objective = c[0].and_then(|x| x.parse::<f64>().ok());
        }
        row += 1;
    })?;
    // equal to 1e-12 relative: a sweep's best.json and its row can differ in the last bit
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs());
    let same = names
        .iter()
        .zip(&values)
        .all(|(n, v)| best.parameters.get(n).is_some_and(|b| close(*b, *v)))
        && objective.is_some_and(|o| close(o, best.objective));
    if !same {
        return Err(UsageError::new(format!(
            "{}: it does not match row {} of {} (edited by hand?); the run cannot be trusted",
            dir.join(BEST).display(),
            best.index,
            path.display()
        ))
        .into());
    }
    Ok(())
}
