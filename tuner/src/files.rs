//! Reading inputs with a size cap and writing outputs atomically.
//!
//! Every output a command writes whole (reports, SVG plots, firmware, traces, JSON) goes to a
//! temporary file beside its destination and is renamed into place, so a fault (disk full, a
//! kill) leaves the old file or none, never a truncated one; the folder is synced after the
//! rename, so a power loss does not undo it. A destination that exists and is not a regular
//! file (`/dev/null`, `/dev/stdout`, a FIFO a reader waits on) is written directly, never
//! replaced. Inputs are read up to a cap, so a file that never ends (`/dev/zero`) is an error,
//! not an unbounded allocation.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use anyhow::Context as _;

/// The largest experiment or controller file read, bytes (16 MiB).
pub const MAX_TOML_BYTES: u64 = 16 << 20;

/// The largest CSV input read (signal tables, measured traces), bytes (256 MiB: an hour of
/// 1 kHz samples with ten columns fits).
pub const MAX_CSV_BYTES: u64 = 256 << 20;

/// `bytes` as the user reads it.
fn size(bytes: u64) -> String {
    if bytes >= 1 << 20 {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{bytes} bytes")
    }
}

/// The text of `path`, read up to `cap` bytes: a longer file (or one that never ends, like
/// `/dev/zero`) is an `InvalidData` error after reading `cap + 1` bytes at most, as is one
/// that is not UTF-8.
pub fn read_text(path: &Path, cap: u64) -> std::io::Result<String> {
    let f = std::fs::File::open(path)?;
    let mut bytes = Vec::new();
    f.take(cap + 1).read_to_end(&mut bytes)?;
    let invalid = |m: String| std::io::Error::new(std::io::ErrorKind::InvalidData, m);
    if bytes.len() as u64 > cap {
        return Err(invalid(format!(
            "larger than {} (the limit for this kind of input)",
            size(cap)
        )));
    }
    String::from_utf8(bytes).map_err(|_| invalid("not UTF-8 text".into()))
}

/// The temporary file `path` is written to before the rename: hidden, beside it (the same
/// file system), and with this process's id so two writers never share one.
fn temporary(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file and a rename; on failure the temporary
/// file is removed and the error names `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_all_atomic(&[(path, bytes)])
}

/// Whether `path` exists and is something other than a regular file (a device, a FIFO, a
/// folder): then it is written in place, not replaced by a rename.
fn special(path: &Path) -> bool {
    std::fs::metadata(path).is_ok_and(|m| !m.is_file())
}

/// Syncs the folder of `path`, so the rename into it survives a power loss (where the
/// platform can sync a folder; elsewhere the rename is as durable as the system makes it).
fn sync_folder(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Writes several files as one step: every temporary file is written and synced first, and
/// only then are they renamed into place, so a fault while writing them (disk full, a
/// refused folder) leaves none of the destinations changed (a firmware header never appears
/// next to a stale source). The renames follow one by one: a crash between two of them
/// leaves the earlier destinations new and the later ones old, each of them whole, and the
/// unrenamed temporary files behind (hidden, named after the process). Destinations that are
/// not regular files ([`special`]) are written in place, after the others are renamed.
pub fn write_all_atomic(files: &[(&Path, &[u8])]) -> anyhow::Result<()> {
    let (direct, files): (Vec<_>, Vec<_>) = files.iter().partition(|(p, _)| special(p));
    let mut written: Vec<(PathBuf, &Path)> = Vec::with_capacity(files.len());
    let cleanup = |w: &[(PathBuf, &Path)]| {
        for (t, _) in w {
            let _ = std::fs::remove_file(t);
        }
    };
    for (path, bytes) in files {
        let tmp = temporary(path);
        let res = (|| -> std::io::Result<()> {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()
        })();
        written.push((tmp, path));
        if let Err(e) = res {
            cleanup(&written);
            return Err(e).with_context(|| format!("cannot write {}", path.display()));
        }
    }
    for (i, (tmp, path)) in written.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            cleanup(&written[i..]);
            return Err(e).with_context(|| format!("cannot write {}", path.display()));
        }
        sync_folder(path);
    }
    for (path, bytes) in direct {
        std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .and_then(|mut f| f.write_all(bytes))
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ehatune-files-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    #[test]
    fn atomic_write_replaces_the_file_and_leaves_no_temporary() {
        let d = dir("atomic");
        let p = d.join("a.txt");
        write_atomic(&p, b"old").expect("write");
        write_atomic(&p, b"new").expect("write");
        assert_eq!(std::fs::read(&p).expect("read"), b"new");
        let names: Vec<_> = std::fs::read_dir(&d).expect("ls").collect();
        assert_eq!(names.len(), 1, "{names:?}");
        std::fs::remove_dir_all(&d).expect("clean");
    }

    #[test]
    fn a_failed_write_changes_none_of_the_files() {
        let d = dir("group");
        let a = d.join("a.h");
        std::fs::write(&a, "old").expect("write");
        // the second destination's folder does not exist, so its temporary file fails
        let b = d.join("missing/b.c");
        let e = write_all_atomic(&[(&a, b"new"), (&b, b"new")]).expect_err("must fail");
        assert!(e.to_string().contains("b.c"), "{e}");
        assert_eq!(std::fs::read(&a).expect("read"), b"old");
        let names: Vec<_> = std::fs::read_dir(&d).expect("ls").collect();
        assert_eq!(names.len(), 1, "{names:?}");
        std::fs::remove_dir_all(&d).expect("clean");
    }

    /// A regression: as root, `--trace /dev/null` turned /dev/null into a regular file.
    #[cfg(unix)]
    #[test]
    fn a_special_file_is_written_not_replaced() {
        use std::os::unix::fs::FileTypeExt;
        write_atomic(Path::new("/dev/null"), b"gone").expect("writes /dev/null");
        let m = std::fs::metadata("/dev/null").expect("exists");
        assert!(
            m.file_type().is_char_device(),
            "/dev/null is still a device"
        );
        let d = dir("special");
        let e = write_atomic(&d, b"x").expect_err("a folder cannot be written");
        assert!(e.to_string().contains("cannot write"), "{e}");
        assert!(d.is_dir());
        std::fs::remove_dir_all(&d).expect("clean");
    }

    #[test]
    fn reading_stops_at_the_cap() {
        let d = dir("cap");
        let p = d.join("big.csv");
        std::fs::write(&p, vec![b'x'; 1025]).expect("write");
        let e = read_text(&p, 1024).expect_err("too large");
        assert!(e.to_string().contains("larger than 1024 bytes"), "{e}");
        assert_eq!(read_text(&p, 1025).expect("fits").len(), 1025);
        #[cfg(unix)]
        let e = read_text(Path::new("/dev/zero"), 1 << 20).expect_err("never ends");
        assert!(e.to_string().contains("larger than 1 MiB"), "{e}");
        std::fs::remove_dir_all(&d).expect("clean");
    }
}
