//! `ehatune.Experiment`: an experiment file loaded and checked, to simulate, evaluate and
//! analyse.

use std::path::PathBuf;

use ehatune_sim::prelude::ControllerConfig;
use ehatune_tuner::experiment::Experiment as RustExperiment;
use ehatune_tuner::ops;
use ehatune_tuner::runfolder::evaluations::Column;
use ehatune_tuner::runfolder::table;
use numpy::{PyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySequence};

use crate::convert::{array, json, py_result, sets, toml_literal};
use crate::long::pool;
use crate::UsageError;

/// An experiment, loaded and checked as the command line loads one (with its overrides).
#[pyclass(module = "ehatune", frozen)]
pub struct Experiment {
    pub(crate) inner: RustExperiment,
    pub(crate) sets: Vec<String>,
}

/// Loads the experiment file at `path`; `set` is a dict of dotted keys to values, as
/// `--set KEY=VALUE`. Raises `InputError` (with `key` and `file`) for a bad file.
#[pyfunction]
#[pyo3(signature = (path, set=None))]
pub fn load(
    py: Python<'_>,
    path: PathBuf,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<Experiment> {
    let sets = sets(set)?;
    let inner = py_result(py, RustExperiment::load(&path, &sets).map_err(Into::into))?;
    Ok(Experiment { inner, sets })
}

#[pymethods]
impl Experiment {
    /// An experiment from TOML text; includes and tables are found relative to `base_dir`
    /// (default the current folder).
    #[staticmethod]
    #[pyo3(signature = (text, base_dir=None, set=None))]
    fn from_toml(
        py: Python<'_>,
        text: &str,
        base_dir: Option<PathBuf>,
        set: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Experiment> {
        let sets = sets(set)?;
        let path = base_dir.unwrap_or_default().join("experiment.toml");
        let inner = py_result(
            py,
            RustExperiment::from_str(text, &path, &sets).map_err(Into::into),
        )?;
        Ok(Experiment { inner, sets })
    }

    /// The experiment's name.
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }

    /// The experiment file.
    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path.clone()
    }

    /// The free parameters of `[search.free]` in the order a candidate array gives them: a
    /// list of dicts with `name`, `low`, `high` (SI), `scale` ("linear" or "log"), `unit` and
    /// `gain` (False for an experiment key, which a candidate cannot set).
    #[getter]
    fn free<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json(py, &ops::free(&self.inner))
    }

    /// The experiment's `[controller]`, as a dict of its keys.
    #[getter]
    fn controller<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json(py, &self.inner.config.controller)
    }

    /// One episode, as `simulate --json` reports it, with `"trace"`: a dict of numpy arrays
    /// named as the `--trace` CSV's columns (`t_s`, `x_ref_m`, `x_m`, `x_meas_m`, ...).
    ///
    /// `controller`: None (the experiment's), a run folder or a controller file an export
    /// wrote, or a dict of controller keys set on the experiment's controller (as a tune's
    /// candidates are). `scenario`: replay that scenario of `seed` (default the
    /// experiment's) instead of the nominal episode; then `"scenario"` and `"draws"` (the
    /// values drawn for it, by key) are in the result too. A diverged episode is reported, not
    /// raised: see `metrics["diverged"]`.
    #[pyo3(signature = (controller=None, scenario=None, seed=None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        controller: Option<&Bound<'py, PyAny>>,
        scenario: Option<usize>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let e = self.with(py, controller)?;
        let sim = py.detach(|| ops::simulate_experiment(e, scenario, seed, true));
        let sim = py_result(py, sim)?;
        let out = json(py, &sim.report)?;
        let trace = PyDict::new(py);
        for (name, values) in ehatune_tuner::simulate::trace_columns(&sim.samples) {
            trace.set_item(name, array(py, &values))?;
        }
        out.set_item("trace", trace)?;
        if let Some(sc) = &sim.scenario {
            out.set_item("scenario", sc.index)?;
            let draws = PyDict::new(py);
            for (k, v) in &sc.draws {
                draws.set_item(k, json(py, v)?)?;
            }
            out.set_item("draws", draws)?;
        }
        Ok(out)
    }

    /// Scores many candidates on the same scenarios, each exactly as
    /// `ehatune simulate --scenarios N --seed S --json` scores that controller.
    ///
    /// `candidates`: a 2-D array (or list of lists) of the free parameters in `free`'s
    /// order, or a list of dicts of controller keys (`{"kp": 800.0, ...}`), each set on the
    /// experiment's controller in the scheduled family as a tune's candidates are.
    /// `scenarios` (default the experiment's `scenarios.count`), `seed` (default the
    /// experiment's), `threads` (default all cores; the numbers do not depend on it).
    ///
    /// Returns a dict of numpy arrays, one value per candidate: the columns of a run's
    /// evaluations.csv (`objective`, `raw_objective`, `feasible` (bool),
    /// `min_gain_margin_db` (+inf when infinite), `min_phase_margin_deg`, rates, settling
    /// statistics, ...) and every metric's mean (`<metric>_mean`).
    #[pyo3(signature = (candidates, scenarios=None, seed=None, threads=None))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        candidates: &Bound<'py, PyAny>,
        scenarios: Option<usize>,
        seed: Option<u64>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let ctrls = self.candidates(py, candidates)?;
        let e = &self.inner;
        let pool = pool(threads)?;
        let got = py.detach(|| match &pool {
            Some(p) => p.install(|| ops::evaluate(e, &ctrls, scenarios, seed)),
            None => ops::evaluate(e, &ctrls, scenarios, seed),
        });
        let got = py_result(py, got)?;
        let out = PyDict::new(py);
        for c in table::result_columns() {
            let v: Vec<f64> = got.results.iter().map(|r| table::number(c, r)).collect();
            match c {
                Column::Feasible => {
                    let flags: Vec<bool> = v.iter().map(|x| *x != 0.0).collect();
                    out.set_item(c.name(), PyArray1::from_vec(py, flags))?
                }
                _ => out.set_item(c.name(), array(py, &v))?,
            }
        }
        Ok(out)
    }

    /// The linear analysis of the controller (the `analyze --json` document): transfer
    /// functions, margins at every gain of the schedule, static errors. `controller` as in
    /// `simulate`.
    #[pyo3(signature = (controller=None))]
    fn analyze<'py>(
        &self,
        py: Python<'py>,
        controller: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let e = self.with(py, controller)?;
        let a = py.detach(|| ehatune_tuner::analysis::analyze(&e));
        json(py, &a)
    }

    fn __repr__(&self) -> String {
        format!(
            "Experiment(name={:?}, path={:?}, free={})",
            self.inner.name,
            self.inner.path.display().to_string(),
            self.inner.config.search.free.len()
        )
    }
}

impl Experiment {
    /// The experiment with `controller` (None, a path, or a dict of controller keys).
    fn with(
        &self,
        py: Python<'_>,
        controller: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<RustExperiment> {
        let e = self.inner.clone();
        let Some(c) = controller.filter(|c| !c.is_none()) else {
            return Ok(e);
        };
        if let Ok(d) = c.cast::<PyDict>() {
            let ctrl = self.keyed(py, d)?;
            return py_result(py, e.with_controller(ctrl).map_err(Into::into));
        }
        let path: PathBuf = c.extract().map_err(|_| {
            UsageError::new_err(
                "controller: give a run folder or controller file (str or os.PathLike), or a dict of controller keys",
            )
        })?;
        py_result(py, ops::with_controller_file(e, &self.sets, &path, None))
    }

    /// A candidate from a dict of controller keys.
    fn keyed(&self, py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<ControllerConfig> {
        let mut keys = Vec::with_capacity(d.len());
        for (k, v) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| UsageError::new_err("a candidate's keys are controller keys (str)"))?;
            let lit = toml_literal(&key, &v)?;
            keys.push((key, lit));
        }
        py_result(py, ops::candidate_with(&self.inner, &keys))
    }

    /// The controllers of `candidates` (a 2-D array, a list of rows, or a list of dicts).
    fn candidates(&self, py: Python<'_>, c: &Bound<'_, PyAny>) -> PyResult<Vec<ControllerConfig>> {
        if c.cast::<PyDict>().is_ok() {
            return Err(UsageError::new_err(
                "candidates: give a list of dicts (or a 2-D array), not one dict",
            ));
        }
        if let Ok(a) = c.extract::<PyReadonlyArray2<'_, f64>>() {
            let a = a.as_array();
            return (a.rows().into_iter())
                .map(|row| {
                    let v: Vec<f64> = row.iter().copied().collect();
                    py_result(py, ops::candidate_at(&self.inner, &v))
                })
                .collect();
        }
        let seq = c.cast::<PySequence>().map_err(|_| {
            UsageError::new_err("candidates: give a 2-D array, a list of rows or a list of dicts")
        })?;
        let mut out = Vec::new();
        for item in seq.try_iter()? {
            let item = item?;
            if let Ok(d) = item.cast::<PyDict>() {
                out.push(self.keyed(py, d)?);
                continue;
            }
            let v: Vec<f64> = item.extract().map_err(|_| {
                UsageError::new_err(format!(
                    "candidate {}: give a dict of controller keys or a row of {} numbers",
                    out.len(),
                    self.inner.config.search.free.len()
                ))
            })?;
            out.push(py_result(py, ops::candidate_at(&self.inner, &v))?);
        }
        if out.is_empty() {
            return Err(UsageError::new_err("candidates: none given"));
        }
        Ok(out)
    }
}
