//! The run folder's lock: one process at a time writes a run folder.
//!
//! `RUN_DIR/.lock` holds an exclusive advisory lock (`flock` on Unix, `LockFileEx` on Windows,
//! through `std::fs::File::try_lock`) for as long as a command writes there, and the holder's
//! pid as text. The operating system releases it when the process ends, however it ends, so a
//! killed run never leaves a stale lock. A lock file that is a symbolic link or anything but a
//! regular file is refused, never opened for writing (a link to another file would have its
//! target truncated). A command that only reads a run folder it cannot write (an archive, a
//! read-only share) checks that no writer holds the lock and reads without taking it.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::Path;

use anyhow::Context as _;

use crate::error::UsageError;

/// The lock file's name inside a run folder.
pub const LOCK: &str = ".lock";

/// An exclusive lock on a run folder, released on drop (none for a reader of a folder it
/// cannot write).
#[derive(Debug)]
pub struct RunLock {
    _file: Option<File>,
}

/// Refuses a lock path that exists and is not a regular file (a symbolic link, a FIFO, a
/// folder).
fn refuse_special(path: &Path) -> anyhow::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(UsageError::new(format!(
            "{} is a symbolic link: ehatune writes its lock file only as a regular file of the run folder; remove the link",
            path.display()
        ))
        .into()),
        Ok(m) if !m.is_file() => Err(UsageError::new(format!(
            "{} is not a regular file: remove it so that ehatune can lock the run folder",
            path.display()
        ))
        .into()),
        _ => Ok(()),
    }
}

/// Whether the opened `f` is the regular file at `path` now (not a link swapped in since the
/// check).
fn same_file(f: &File, path: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt as _;
        match (f.metadata(), std::fs::symlink_metadata(path)) {
            (Ok(a), Ok(b)) => {
                a.is_file() && b.is_file() && a.dev() == b.dev() && a.ino() == b.ino()
            }
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = (f, path);
        std::fs::symlink_metadata(path).is_ok_and(|m| m.is_file())
    }
}

/// The usage error of a folder whose lock another process holds.
fn in_use(dir: &Path, path: &Path, what: &str) -> anyhow::Error {
    let pid = crate::files::read_text(path, 64).unwrap_or_default();
    let pid = pid.trim();
    UsageError::new(format!(
        "run folder {} is in use by another ehatune process (pid {}); {what} would corrupt it: wait for that process to end, or choose another folder",
        dir.display(),
        if pid.is_empty() { "unknown" } else { pid }
    ))
    .into()
}

impl RunLock {
    /// Locks `dir` for `what` (the command), or fails with a usage error naming the folder and
    /// the pid of the process that holds it.
    pub fn acquire(dir: &Path, what: &str) -> anyhow::Result<Self> {
        let path = dir.join(LOCK);
        refuse_special(&path)?;
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))?;
        Self::hold(&mut f, dir, &path, what, true)?;
        Ok(Self { _file: Some(f) })
    }

    /// Locks `dir` for `what`, a command that only reads it: as [`RunLock::acquire`] where the
    /// folder can be written; where it cannot (read-only), an existing lock file is locked
    /// through a read-only handle (so a writer still running is named), and a folder without
    /// one is read as it is (no writer can hold a lock that does not exist).
    pub fn acquire_reader(dir: &Path, what: &str) -> anyhow::Result<Self> {
        let path = dir.join(LOCK);
        refuse_special(&path)?;
        let writable = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path);
        let (mut f, write) = match writable {
            Ok(f) => (f, true),
            Err(e) if read_only(&e) => match File::open(&path) {
                Ok(f) => (f, false),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    return Ok(Self { _file: None })
                }
                Err(e) => {
                    return Err(e)
                        .with_context(|| format!("cannot open the lock file {}", path.display()))
                }
            },
            Err(e) => {
                return Err(e)
                    .with_context(|| format!("cannot open the lock file {}", path.display()))
            }
        };
        Self::hold(&mut f, dir, &path, what, write)?;
        Ok(Self { _file: Some(f) })
    }

    /// Takes the lock on the opened `f` and, if `write`, puts this process's pid in it.
    fn hold(f: &mut File, dir: &Path, path: &Path, what: &str, write: bool) -> anyhow::Result<()> {
        if !same_file(f, path) {
            return Err(UsageError::new(format!(
                "{} changed while it was opened (replaced by a link?): remove it and run again",
                path.display()
            ))
            .into());
        }
        match f.try_lock() {
            Ok(()) if write => f
                .set_len(0)
                .and_then(|()| write!(f, "{}", std::process::id()))
                .with_context(|| format!("cannot write {}", path.display())),
            Ok(()) => Ok(()),
            Err(TryLockError::WouldBlock) => Err(in_use(dir, path, what)),
            Err(TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("cannot lock {}", path.display()))
            }
        }
    }
}

/// Whether `e` says the folder cannot be written (permissions, a read-only file system).
fn read_only(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::PermissionDenied
        || e.kind() == std::io::ErrorKind::ReadOnlyFilesystem
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_until_the_first_is_dropped() {
        let dir = std::env::temp_dir().join(format!("ehatune-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let a = RunLock::acquire(&dir, "tune").expect("first");
        let e = RunLock::acquire(&dir, "a resume")
            .expect_err("second")
            .to_string();
        assert!(
            e.contains("in use") && e.contains(&std::process::id().to_string()),
            "{e}"
        );
        drop(a);
        let b = RunLock::acquire(&dir, "tune");
        assert!(b.is_ok());
        drop(b);
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
