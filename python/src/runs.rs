//! `ehatune.tune`, `sweep`, `fit`, `verify` and `ehatune.Run`: run folders made and read.

use std::path::{Path, PathBuf};

use ehatune_tuner::context::Mode;
use ehatune_tuner::experiment::checks::Warning;
use ehatune_tuner::export::{ExportOptions, Format};
use ehatune_tuner::ops::{self, After, SearchOptions, Searched, Verified, VerifyRequest};
use ehatune_tuner::runfolder::{self, table};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert::{array, json, py_result, sets};
use crate::experiment::Experiment;
use crate::UsageError;

/// A search (or its resume) to its end; the run folder.
#[allow(clippy::too_many_arguments)]
fn search(
    py: Python<'_>,
    mode: Mode,
    path: Option<PathBuf>,
    out: Option<PathBuf>,
    set: Option<&Bound<'_, PyDict>>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    resume: Option<PathBuf>,
    force: bool,
) -> PyResult<String> {
    if path.is_none() && resume.is_none() {
        return Err(UsageError::new_err(
            "give the experiment file, or resume= a run folder",
        ));
    }
    let o = SearchOptions {
        mode,
        experiment: path,
        sets: sets(set)?,
        out,
        resume,
        shard: None,
        threads: threads.unwrap_or_else(rayon::current_num_threads),
        force,
    };
    let done = crate::long::run(py, threads, progress, |ctx| {
        ctx.cancel.arm();
        ops::search(&o, ctx)
    })?;
    let dir = match done {
        Searched::Finished(f) => {
            warn(py, &f.outcome.best.warnings, &f.after)?;
            f.outcome.dir
        }
        Searched::AlreadyComplete { dir, .. } => dir,
        Searched::Shard(s) => s.dir,
        Searched::Worker => return Err(crate::Error::new_err("an MPI worker writes no run")),
    };
    Ok(dir.display().to_string())
}

/// Each set-up warning of a finished run, and why no firmware was written, as a
/// `SetupWarning` (what the command line prints).
fn warn(py: Python<'_>, warnings: &[Warning], after: &After) -> PyResult<()> {
    let category = py.get_type::<crate::SetupWarning>();
    for w in warnings {
        PyErr::warn(
            py,
            &category,
            &std::ffi::CString::new(w.message.clone())?,
            1,
        )?;
    }
    if let After::Controller {
        refused: Some(why), ..
    } = after
    {
        let text = format!("no firmware was written: {why} (force=True writes it anyway)");
        PyErr::warn(py, &category, &std::ffi::CString::new(text)?, 1)?;
    }
    Ok(())
}

/// Tunes the controller of the experiment at `path` (as `ehatune tune`) and returns the run
/// folder (best.json, evaluations.csv, report.md, firmware/).
///
/// `out`: the run folder (default `results/<experiment>/<UTC time>`); `set`: overrides, a
/// dict of dotted keys; `threads`: worker threads (default all cores; no number depends on
/// it); `progress`: a callable `progress(stage, done, total)`; `resume`: a run folder to
/// continue (then `path` may be None); `force`: write the firmware even where a set-up
/// warning refuses it. Ctrl-C stops the run at its next batch and raises
/// `KeyboardInterrupt`; `resume=` the folder continues it.
#[pyfunction]
#[pyo3(signature = (path=None, out=None, set=None, threads=None, progress=None, resume=None, force=false))]
#[allow(clippy::too_many_arguments)]
pub fn tune(
    py: Python<'_>,
    path: Option<PathBuf>,
    out: Option<PathBuf>,
    set: Option<&Bound<'_, PyDict>>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    resume: Option<PathBuf>,
    force: bool,
) -> PyResult<String> {
    search(
        py,
        Mode::Tune,
        path,
        out,
        set,
        threads,
        progress,
        resume,
        force,
    )
}

/// Evaluates the experiment's design only (as `ehatune sweep`); arguments as `tune`'s.
#[pyfunction]
#[pyo3(signature = (path=None, out=None, set=None, threads=None, progress=None, resume=None, force=false))]
#[allow(clippy::too_many_arguments)]
pub fn sweep(
    py: Python<'_>,
    path: Option<PathBuf>,
    out: Option<PathBuf>,
    set: Option<&Bound<'_, PyDict>>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    resume: Option<PathBuf>,
    force: bool,
) -> PyResult<String> {
    search(
        py,
        Mode::Sweep,
        path,
        out,
        set,
        threads,
        progress,
        resume,
        force,
    )
}

/// Fits the experiment's `[fit.free]` keys to its measured traces (as `ehatune fit`) and
/// returns the run folder (fit.json, fitted.toml, report.md); arguments as `tune`'s.
#[pyfunction]
#[pyo3(signature = (path=None, out=None, set=None, threads=None, progress=None, resume=None))]
pub fn fit(
    py: Python<'_>,
    path: Option<PathBuf>,
    out: Option<PathBuf>,
    set: Option<&Bound<'_, PyDict>>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    resume: Option<PathBuf>,
) -> PyResult<String> {
    search(
        py,
        Mode::Fit,
        path,
        out,
        set,
        threads,
        progress,
        resume,
        false,
    )
}

/// The recordings a fit experiment's `[fit.free]` keys are best identified from (as `ehatune
/// plan --json`): the D-optimal `count` of the candidate menu and their Cramér-Rao standard
/// errors. `pressure_noise_pa`: the ΔP transducers' noise (None: the rig records no pressure);
/// `open_loop`: offer the open-loop doublet; `out`: a new folder for the references, fit.toml,
/// plan.md and plan.json.
#[pyfunction]
#[pyo3(signature = (path, set=None, count=3, pressure_noise_pa=Some(1e4), open_loop=true, out=None))]
pub fn plan<'py>(
    py: Python<'py>,
    path: PathBuf,
    set: Option<&Bound<'py, PyDict>>,
    count: usize,
    pressure_noise_pa: Option<f64>,
    open_loop: bool,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyAny>> {
    let src = ops::Source {
        experiment: path,
        sets: sets(set)?,
        controller: None,
        candidate: None,
    };
    let opts = ops::PlanOptions {
        count,
        pressure_noise_pa,
        open_loop,
    };
    let p = py_result(py, py.detach(|| ops::plan(&src, &opts, out.as_deref())))?;
    json(py, &p)
}

/// Verifies a tune's controller (as `ehatune verify`): a Monte Carlo of `scenarios`
/// (default `[verify] scenarios`) fresh scenarios of `seed`, a worst-case search and the
/// requirements; returns the verify folder (verify.json). `candidate`: a row of
/// evaluations.csv instead of the best; `out` default `RUN/verify`.
#[pyfunction]
#[pyo3(signature = (run, scenarios=None, seed=None, candidate=None, out=None, threads=None, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn verify(
    py: Python<'_>,
    run: PathBuf,
    scenarios: Option<usize>,
    seed: Option<u64>,
    candidate: Option<usize>,
    out: Option<PathBuf>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let r = VerifyRequest {
        run,
        candidate,
        scenarios,
        seed,
        out,
        shard: None,
        threads: threads.unwrap_or_else(rayon::current_num_threads),
    };
    let done = crate::long::run(py, threads, progress, |ctx| ops::verify(&r, ctx))?;
    match done {
        Verified::Report { dir, .. } | Verified::Shard { dir, .. } => Ok(dir.display().to_string()),
        Verified::Worker => Err(crate::Error::new_err(
            "an MPI worker writes no verification",
        )),
    }
}

/// A run folder a tune, sweep or fit wrote, read back (and checked: its manifest, inputs and
/// the checksum chain of evaluations.csv).
#[pyclass(module = "ehatune", frozen)]
pub struct Run {
    dir: PathBuf,
    data: runfolder::RunData,
}

#[pymethods]
impl Run {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Run> {
        let data = py_result(py, runfolder::load(&path))?;
        Ok(Run { dir: path, data })
    }

    /// The run folder.
    #[getter]
    fn path(&self) -> PathBuf {
        self.dir.clone()
    }

    /// best.json: the best candidate's controller, objective, summaries and baselines.
    #[getter]
    fn best<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json(py, &self.data.best)
    }

    /// manifest.json: the command, versions, seeds, the resolved experiment, the inputs.
    #[getter]
    fn manifest<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json(py, &self.data.manifest)
    }

    /// The experiment the run ran (rebuilt from its manifest).
    #[getter]
    fn experiment(&self) -> Experiment {
        Experiment {
            inner: self.data.exp.clone(),
            sets: vec![],
        }
    }

    /// evaluations.csv, one entry per column (numbers as float arrays, `feasible` as a bool
    /// array, `stage` and the checksum as lists of str): a pandas DataFrame when pandas is
    /// installed, else a dict.
    #[getter]
    fn evaluations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let cols = py_result(
            py,
            table::evaluations(&self.dir.join(runfolder::EVALUATIONS)),
        )?;
        let d = PyDict::new(py);
        for (name, v) in cols {
            match v {
                table::Values::Numbers(x) => d.set_item(name, array(py, &x))?,
                table::Values::Flags(f) => d.set_item(name, PyArray1::from_vec(py, f))?,
                table::Values::Text(t) => d.set_item(name, PyList::new(py, t)?)?,
            }
        }
        match py.import("pandas") {
            Ok(pd) => pd.call_method1("DataFrame", (d,)),
            Err(_) => Ok(d.into_any()),
        }
    }

    /// Exports the best (or row `candidate`) to firmware configuration, as `ehatune export`:
    /// `format` "c" (a folder with the header and source), "json", "toml" or "fmu" (an FMI 2.0
    /// Co-Simulation FMU, built with the system's C compiler); `out` default
    /// `RUN/firmware/`; `force` exports a candidate that violates the constraints. Returns
    /// the folder (C) or file written.
    #[pyo3(signature = (format="c", candidate=None, out=None, force=false, fixed_point=false))]
    fn export(
        &self,
        py: Python<'_>,
        format: &str,
        candidate: Option<usize>,
        out: Option<PathBuf>,
        force: bool,
        fixed_point: bool,
    ) -> PyResult<String> {
        let format = match format {
            "c" => Format::C,
            "json" => Format::Json,
            "toml" => Format::Toml,
            "fmu" => Format::Fmu,
            other => {
                return Err(UsageError::new_err(format!(
                    "format {other:?}: one of \"c\", \"json\", \"toml\", \"fmu\""
                )))
            }
        };
        let o = ExportOptions {
            format,
            out,
            candidate,
            dac_scale: None,
            fixed_point,
            force,
        };
        let dir = &self.dir;
        let done = py_result(py, py.detach(|| ops::export(dir, &o)))?;
        let first = done.files.first().cloned().unwrap_or_default();
        let shown: &Path = match format {
            Format::C => first.parent().unwrap_or(&first),
            _ => &first,
        };
        Ok(shown.display().to_string())
    }

    fn __repr__(&self) -> String {
        format!(
            "Run(path={:?}, command={:?}, evaluations={})",
            self.dir.display().to_string(),
            self.data.manifest.command.command(),
            self.data.manifest.evaluations
        )
    }
}
