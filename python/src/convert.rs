//! Between Rust and Python: errors, JSON documents, override values, arrays.

use ehatune_tuner::context::Cancelled;
use ehatune_tuner::error::UsageError as RustUsage;
use ehatune_tuner::experiment::InputError as RustInput;
use numpy::{PyArray1, ToPyArray};
use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

use crate::{Error, InputError, UsageError};

/// The Python exception for an error of the library: `KeyboardInterrupt` for a stopped
/// operation, `InputError` (with `key` and `file`) for a bad experiment, `UsageError` for a
/// bad argument, `Error` for the rest; the message is the command line's.
pub fn error(py: Python<'_>, e: anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    if e.chain().any(|c| c.downcast_ref::<Cancelled>().is_some()) {
        return PyKeyboardInterrupt::new_err(message);
    }
    if let Some(input) = e.chain().find_map(|c| c.downcast_ref::<RustInput>()) {
        let (file, key) = match input {
            RustInput::Read { path, .. }
            | RustInput::Syntax { path, .. }
            | RustInput::Invalid { path, .. } => (Some(path), None),
            RustInput::Key { path, key, .. } => (Some(path), Some(key.clone())),
            RustInput::Trace { path, column, .. } => (Some(path), Some(column.clone())),
            _ => (None, None),
        };
        let err = InputError::new_err(message.clone());
        let v = err.value(py);
        let file = file.map(|p| p.display().to_string());
        // attributes on a fresh exception object cannot fail but for memory
        let _ = v.setattr("message", message);
        let _ = v.setattr("key", key);
        let _ = v.setattr("file", file);
        return err;
    }
    if e.chain().any(|c| c.downcast_ref::<RustUsage>().is_some()) {
        return UsageError::new_err(message);
    }
    Error::new_err(message)
}

/// `r` with the library's errors as Python exceptions.
pub fn py_result<T>(py: Python<'_>, r: anyhow::Result<T>) -> PyResult<T> {
    r.map_err(|e| error(py, e))
}

/// A JSON document (what `--json` prints) as Python objects (`json.loads`).
pub fn json<'py>(py: Python<'py>, v: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v).map_err(|e| Error::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A Python value as the TOML literal of an override (`KEY=VALUE`'s VALUE).
pub fn toml_literal(key: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Ok(v.extract::<bool>()?.to_string());
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(v.extract::<i64>()?.to_string());
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(float_literal(v.extract::<f64>()?));
    }
    if v.is_instance_of::<PyString>() {
        let s: String = v.extract()?;
        return serde_json::to_string(&s).map_err(|e| Error::new_err(e.to_string()));
    }
    // numpy scalars and anything else a float() takes
    if let Ok(x) = v.call_method0("__float__").and_then(|f| f.extract::<f64>()) {
        return Ok(float_literal(x));
    }
    Err(UsageError::new_err(format!(
        "{key} = {}: give a number, a bool or a string",
        v.repr().map(|r| r.to_string()).unwrap_or_default()
    )))
}

/// `x` as a TOML float that reads back to the same bits.
fn float_literal(x: f64) -> String {
    match x {
        x if x.is_nan() => "nan".into(),
        x if x == f64::INFINITY => "inf".into(),
        x if x == f64::NEG_INFINITY => "-inf".into(),
        // Debug is the shortest text that reads back exactly, always with a point or exponent
        x => format!("{x:?}"),
    }
}

/// `{key: value}` overrides (dotted keys) as `KEY=VALUE` strings.
pub fn sets(set: Option<&Bound<'_, PyDict>>) -> PyResult<Vec<String>> {
    let Some(d) = set else {
        return Ok(vec![]);
    };
    let mut out = Vec::with_capacity(d.len());
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| UsageError::new_err("set: keys are dotted experiment keys (str)"))?;
        out.push(format!("{key}={}", toml_literal(&key, &v)?));
    }
    Ok(out)
}

/// A numpy array of `v`.
pub fn array<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    v.to_pyarray(py)
}
