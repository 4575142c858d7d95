//! `episodes.csv` of a `simulate` or `verify` shard: each scenario's episode metrics, exactly
//! (every number as the 16 hex digits of its bits, so the merge computes with the very values
//! the shard did). Header `scenario,metrics`; one row per scenario of the shard, in order. Its
//! SHA-256 is in the shard's manifest, which the merge checks.

use std::path::Path;

use anyhow::Context as _;
use ehatune_objectives::EpisodeMetrics;
use sha2::{Digest, Sha256};

use crate::distribute::Wire;
use crate::error::UsageError;

/// The file's name in a shard folder.
pub const EPISODES: &str = "episodes.csv";

const HEADER: &str = "scenario,metrics";

/// SHA-256 of `bytes`, in hex.
pub fn sha256(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Writes the episodes of scenarios `first..` to `path` (atomically); returns its SHA-256.
pub fn write(path: &Path, first: usize, episodes: &[EpisodeMetrics]) -> anyhow::Result<String> {
    let mut text = format!("{HEADER}\n");
    let mut words = Vec::new();
    for (i, m) in episodes.iter().enumerate() {
        words.clear();
        m.put(&mut words);
        let hex: Vec<String> = words
            .iter()
            .map(|w| format!("{:016x}", w.to_bits()))
            .collect();
        text.push_str(&format!("{},{}\n", first + i, hex.join(" ")));
    }
    crate::files::write_atomic(path, text.as_bytes())?;
    Ok(sha256(text.as_bytes()))
}

/// Reads the episodes of scenarios `first..first + n` back from `path`, after checking the
/// file against `sha256` (from the manifest).
pub fn read(
    path: &Path,
    sha256_hex: &str,
    first: usize,
    n: usize,
) -> anyhow::Result<Vec<EpisodeMetrics>> {
    let bad = |why: String| -> anyhow::Error {
        UsageError::new(format!("{}: {why}", path.display())).into()
    };
    // a million scenarios of ~25 words of 17 bytes: ~0.4 GiB
    let text = crate::files::read_text(path, 4 << 30)
        .with_context(|| format!("cannot read {}", path.display()))?;
    if sha256(text.as_bytes()) != sha256_hex {
        return Err(bad(
            "does not match the SHA-256 in its manifest (edited or corrupted after it was written): run the shard again".into(),
        ));
    }
    let mut lines = text.lines();
    if lines.next() != Some(HEADER) {
        return Err(bad(format!("its header is not `{HEADER}`")));
    }
    let mut out = Vec::with_capacity(n);
    for (k, line) in lines.enumerate() {
        let (index, data) = line.split_once(',').unwrap_or((line, ""));
        if index != (first + k).to_string() {
            return Err(bad(format!("line {} is not scenario {}", k + 2, first + k)));
        }
        let words: Result<Vec<f64>, _> = data
            .split(' ')
            .map(|w| u64::from_str_radix(w, 16).map(f64::from_bits))
            .collect();
        let mut it = words
            .map_err(|_| bad(format!("line {} is not hex words", k + 2)))?
            .into_iter();
        let m = EpisodeMetrics::take(&mut it)
            .filter(|_| it.next().is_none())
            .ok_or_else(|| bad(format!("line {} does not decode", k + 2)))?;
        out.push(m);
    }
    if out.len() != n {
        return Err(bad(format!("{} scenarios, not the shard's {n}", out.len())));
    }
    Ok(out)
}
