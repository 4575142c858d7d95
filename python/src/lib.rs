//! `ehatune._ehatune`: the Python face of ehatune's library.
//!
//! Every function here turns Python arguments into the options of one function of
//! `ehatune_tuner::ops` and its result into Python objects (dicts, numpy arrays); none adds
//! logic of its own, so the numbers are those of the command line, bit for bit. Long
//! operations run with the interpreter released; Ctrl-C stops them at their next check and
//! raises `KeyboardInterrupt`, leaving a run folder that resumes.

mod convert;
mod experiment;
mod long;
mod runs;

use pyo3::prelude::*;

pyo3::create_exception!(
    _ehatune,
    Error,
    pyo3::exceptions::PyException,
    "Anything ehatune refuses or fails at; the message is the command line's."
);
pyo3::create_exception!(
    _ehatune,
    InputError,
    Error,
    "A bad experiment file, key or value: `message`, `key` (dotted, or None), `file` (or None), as the command line names them."
);
pyo3::create_exception!(
    _ehatune,
    UsageError,
    Error,
    "A bad argument or a run folder that cannot be used for what was asked."
);

pyo3::create_exception!(
    _ehatune,
    SetupWarning,
    pyo3::exceptions::PyUserWarning,
    "What a run found suspect in its set-up or result (a flat objective, no better than the rig's own controller, a fitted value outside the scenario ranges), and why no firmware was written; the command line prints the same."
);

/// The extension module.
#[pymodule]
fn _ehatune(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("UsageError", py.get_type::<UsageError>())?;
    m.add("SetupWarning", py.get_type::<SetupWarning>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<experiment::Experiment>()?;
    m.add_class::<runs::Run>()?;
    m.add_function(wrap_pyfunction!(experiment::load, m)?)?;
    m.add_function(wrap_pyfunction!(runs::tune, m)?)?;
    m.add_function(wrap_pyfunction!(runs::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(runs::fit, m)?)?;
    m.add_function(wrap_pyfunction!(runs::verify, m)?)?;
    m.add_function(wrap_pyfunction!(runs::plan, m)?)?;
    Ok(())
}
