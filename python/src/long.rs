//! Long operations from Python: on a thread of their own with the interpreter released, a
//! `progress` callable told how far they are, and Ctrl-C (or an exception in `progress`)
//! asking them to stop at their next check.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use ehatune_tuner::context::{Cancel, Context, Progress};
use ehatune_tuner::distribute::Dist;
use pyo3::prelude::*;

use crate::convert::error;
use crate::UsageError;

/// A pool of `threads` workers, or `None` for rayon's default (RAYON_NUM_THREADS, else every
/// core). Pools are kept for the life of the module, one per thread count: a fresh pool's
/// threads would start cold on every call (≈ 30 ms of an `evaluate` of 1,000 episodes).
pub fn pool(threads: Option<usize>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    static POOLS: Mutex<Vec<(usize, Arc<rayon::ThreadPool>)>> = Mutex::new(Vec::new());
    let Some(n) = threads else {
        return Ok(None);
    };
    if n == 0 {
        return Err(UsageError::new_err(
            "threads: a whole number ≥ 1 (or None for all cores)",
        ));
    }
    let mut pools = POOLS
        .lock()
        .map_err(|_| UsageError::new_err("threads: the pools are poisoned"))?;
    if let Some((_, p)) = pools.iter().find(|(k, _)| *k == n) {
        return Ok(Some(p.clone()));
    }
    let p = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map(Arc::new)
        .map_err(|e| UsageError::new_err(format!("threads = {n}: {e}")))?;
    pools.push((n, p.clone()));
    Ok(Some(p))
}

/// Tells a Python callable `progress(stage, done, total)` how far the operation is.
struct PyProgress<'a> {
    callback: Option<&'a Py<PyAny>>,
    cancel: &'a Cancel,
    state: Mutex<(String, u64, u64)>,
    raised: Mutex<Option<PyErr>>,
}

impl PyProgress<'_> {
    fn tell(&self) {
        let Some(cb) = self.callback else {
            return;
        };
        let (stage, done, total) = match self.state.lock() {
            Ok(s) => s.clone(),
            Err(_) => return,
        };
        Python::attach(|py| {
            if let Err(e) = cb.call1(py, (stage, done, total)) {
                if let Ok(mut r) = self.raised.lock() {
                    r.get_or_insert(e);
                }
                self.cancel.request();
            }
        });
    }

    fn update(&self, f: impl FnOnce(&mut (String, u64, u64))) {
        if let Ok(mut s) = self.state.lock() {
            f(&mut s);
        }
        self.tell();
    }
}

impl Progress for PyProgress<'_> {
    fn start(&self, total: u64) {
        self.update(|s| s.2 = total);
    }
    // (a stage or phase begins at 0: positions never go back within one)
    fn stage(&self, name: &str) {
        self.update(|s| {
            s.0 = name.to_owned();
            s.1 = 0;
        });
    }
    fn phase(&self, name: &str, total: u64, _exact: bool) {
        self.update(|s| {
            s.0 = name.to_owned();
            s.1 = 0;
            s.2 = total;
        });
    }
    fn position(&self, done: u64) {
        self.update(|s| s.1 = done);
    }
}

/// Runs `op` on a thread of its own (in a pool of `threads`) while this thread waits with
/// the interpreter released, checking for Ctrl-C every 50 ms. An interrupt asks the
/// operation to stop and, once it has (leaving its run folder resumable), raises
/// `KeyboardInterrupt` with where it resumes; an exception raised by `progress` stops it
/// the same way and is raised instead.
pub fn run<T: Send>(
    py: Python<'_>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    op: impl FnOnce(Context<'_>) -> anyhow::Result<T> + Send,
) -> PyResult<T> {
    let pool = pool(threads)?;
    let cancel = Cancel::new();
    let watcher = PyProgress {
        callback: progress.as_ref(),
        cancel: &cancel,
        state: Mutex::new((String::new(), 0, 0)),
        raised: Mutex::new(None),
    };
    let mut interrupt: Option<PyErr> = None;
    let result = std::thread::scope(|s| {
        let work = s.spawn(|| {
            let ctx = Context {
                cancel: &cancel,
                dist: Dist::LOCAL,
                progress: &watcher,
            };
            match &pool {
                Some(p) => p.install(|| op(ctx)),
                None => op(ctx),
            }
        });
        while !work.is_finished() {
            py.detach(|| std::thread::sleep(Duration::from_millis(50)));
            if interrupt.is_none() {
                if let Err(e) = py.check_signals() {
                    cancel.request();
                    interrupt = Some(e);
                }
            }
        }
        // a Ctrl-C that came in the last poll's interval, as the operation finished
        if interrupt.is_none() {
            if let Err(e) = py.check_signals() {
                interrupt = Some(e);
            }
        }
        work.join()
    });
    let result = match result {
        Ok(r) => r,
        Err(_) => return Err(crate::Error::new_err("the operation panicked")),
    };
    if let Some(raised) = watcher.raised.lock().ok().and_then(|mut r| r.take()) {
        return Err(raised);
    }
    match (result, interrupt) {
        // stopped by the interrupt: the library's words say where it resumes
        (Err(e), _) => Err(error(py, e)),
        // it ended before it saw the interrupt: what it wrote is complete, and Ctrl-C still
        // raises KeyboardInterrupt
        (Ok(_), Some(interrupt)) => Err(interrupt),
        (Ok(v), None) => Ok(v),
    }
}
