//! The run folder's lock: one process at a time writes a run folder.
//!
//! `RUN_DIR/.lock` holds an exclusive advisory lock (`flock` on Unix, `LockFileEx` on Windows,
//! through `std::fs::File::try_lock`) for as long as a command writes there, and the holder's
//! pid as text. The operating system releases it when the process ends, however it ends, so a
//! killed run never leaves a stale lock.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::Path;

use anyhow::Context as _;

use crate::error::UsageError;

/// The lock file's name inside a run folder.
pub const LOCK: &str = ".lock";

/// An exclusive lock on a run folder, released on drop.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Locks `dir` for `what` (the command), or fails with a usage error naming the folder and
    /// the pid of the process that holds it.
    pub fn acquire(dir: &Path, what: &str) -> anyhow::Result<Self> {
        let path = dir.join(LOCK);
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))?;
        match f.try_lock() {
            Ok(()) => {
                f.set_len(0)
                    .and_then(|()| write!(f, "{}", std::process::id()))
                    .with_context(|| format!("cannot write {}", path.display()))?;
                Ok(Self { _file: f })
            }
            Err(TryLockError::WouldBlock) => {
                let pid = std::fs::read_to_string(&path).unwrap_or_default();
                let pid = pid.trim();
                Err(UsageError::new(format!(
                    "run folder {} is in use by another ehatune process (pid {}); {what} would corrupt it: wait for that process to end, or choose another folder",
                    dir.display(),
                    if pid.is_empty() { "unknown" } else { pid }
                ))
                .into())
            }
            Err(TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("cannot lock {}", path.display()))
            }
        }
    }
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
