//! A run's data files: the signal tables, fit traces and plant FMU its experiment names. The resolved
//! TOML in the manifest holds the experiment whole except these, so their SHA-256 is
//! recorded beside it and checked whenever the run is read back (resume, verify, report,
//! reproduce, export, merge): a file edited under a run is an error that names it, never a
//! run that silently mixes two versions.

use std::path::Path;

use sha2::{Digest, Sha256};

use super::manifest::{InputFile, Manifest};
use crate::error::UsageError;
use crate::experiment::Experiment;

/// The SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The SHA-256 of the file at `path`, its bytes as they are (a table, a trace, a plant FMU;
/// read up to the FMU cap, the largest input there is).
fn file_sha256(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let cap = ehatune_fmi::MAX_FMU_BYTES;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(cap + 1)
        .read_to_end(&mut bytes)?;
    if bytes.len() as u64 > cap {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than {cap} bytes"),
        ));
    }
    Ok(sha256_hex(&bytes))
}

/// Each data file of `exp` with its SHA-256, in path order.
pub fn hashes(exp: &Experiment) -> anyhow::Result<Vec<InputFile>> {
    exp.data_files()
        .into_iter()
        .map(|p| {
            let sha256 = file_sha256(&p).map_err(|e| {
                UsageError::new(format!(
                    "cannot read {}, an input of the experiment: {e}",
                    p.display()
                ))
            })?;
            Ok(InputFile {
                path: p.display().to_string(),
                sha256,
            })
        })
        .collect()
}

/// A usage error naming the first data file of the run in `dir` that is missing or whose
/// content differs from what the run read.
pub fn check(dir: &Path, m: &Manifest) -> anyhow::Result<()> {
    for f in &m.inputs {
        let now = file_sha256(Path::new(&f.path));
        let why = match now {
            Ok(s) if s == f.sha256 => continue,
            Ok(s) => format!(
                "has changed since the run read it (sha256 {} then, {} now)",
                &f.sha256[..12.min(f.sha256.len())],
                &s[..12]
            ),
            Err(e) => format!("cannot be read ({e})"),
        };
        return Err(UsageError::new(format!(
            "{}, an input of the run in {}, {why}: its results belong to the file as it was; restore it, or start a new run",
            f.path,
            dir.display()
        ))
        .into());
    }
    Ok(())
}
