//! Core errors to Python exceptions, and the GIL-free call that never lets a panic through.
//!
//! | core error | Python exception |
//! | --- | --- |
//! | `Io` | `OSError` built from `(errno, message, filename)`, so Python picks the subclass (`FileNotFoundError`, `PermissionError`, ...); `FileNotFoundError` whenever the kind is `NotFound` |
//! | `Problem` (a failure raised by user code) | `RuntimeError` |
//! | `Infeasible` (the planner's rejection budget ran out) | `InfeasibleError`, a `ValueError` |
//! | everything else (empty, non-finite, dimension, too few samples, config, not positive definite, infeasible, zero likelihood, bad score, not found, parse, format) | `ValueError` |
//!
//! The message is always the core error's `Display`.
//!
//! Simulator errors ([`skillplan_sim::Error`], see [`sim_to_py`]): `Io` becomes `OSError`
//! exactly as the core's (`FileNotFoundError` for a missing file); `Core` is mapped as the
//! core error it wraps; everything else (`Parse`, naming file and line; `Invalid`) is
//! `ValueError`. The message is the simulator error's `Display`.

use std::panic::{AssertUnwindSafe, catch_unwind};

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use skillplan_core::Error;

pyo3::create_exception!(
    _native,
    InfeasibleError,
    PyValueError,
    "The planner's rejection budget ran out: too few samples were feasible."
);

/// Converts a core error to the Python exception of the table above.
pub(crate) fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Io { path, source } => io_to_py(&path, &source, msg),
        Error::Problem(_) => PyRuntimeError::new_err(msg),
        Error::Infeasible { .. } => InfeasibleError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

fn io_to_py(path: &std::path::Path, source: &std::io::Error, msg: String) -> PyErr {
    if source.kind() == std::io::ErrorKind::NotFound {
        PyFileNotFoundError::new_err((
            source.raw_os_error().unwrap_or(2),
            msg,
            path.display().to_string(),
        ))
    } else if let Some(errno) = source.raw_os_error() {
        PyOSError::new_err((errno, msg, path.display().to_string()))
    } else {
        PyOSError::new_err(msg)
    }
}

/// Converts a simulator error to a Python exception (see the module docs).
pub(crate) fn sim_to_py(e: skillplan_sim::Error) -> PyErr {
    let msg = e.to_string();
    match e {
        skillplan_sim::Error::Io { path, source } => io_to_py(&path, &source, msg),
        skillplan_sim::Error::Core(core) => to_py(core),
        _ => PyValueError::new_err(msg),
    }
}

/// Extension for core results.
pub(crate) trait IntoPy<T> {
    /// The result with the error converted by [`to_py`].
    fn py_err(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for skillplan_core::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}

/// Runs `f` with the GIL released; a panic (a bug) becomes `RuntimeError`.
pub(crate) fn detached<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> skillplan_core::Result<T> + Send,
    T: Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(panic_to_py)?
        .py_err()
}

/// Runs `f` (a simulator call) with the GIL released; a panic (a bug) becomes
/// `RuntimeError`.
pub(crate) fn detached_sim<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> skillplan_sim::Result<T> + Send,
    T: Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(panic_to_py)?
        .map_err(sim_to_py)
}

/// Runs `f` holding the GIL; a panic (a bug) becomes `RuntimeError`.
pub(crate) fn guarded<T>(f: impl FnOnce() -> skillplan_core::Result<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f))
        .map_err(panic_to_py)?
        .py_err()
}

/// `e` with `what: ` before its message when it is a plain `ValueError`: a core error about
/// the one array argument `what` of a call (a feature count, an empty array) then names it.
pub(crate) fn about(py: Python<'_>, what: &str, e: PyErr) -> PyErr {
    if e.get_type(py).is(py.get_type::<PyValueError>()) {
        PyValueError::new_err(format!("{what}: {}", e.value(py)))
    } else {
        e
    }
}

/// [`detached`] for a core call on the rows of the array argument `what` that scans them
/// itself ([`crate::arrays::rows_scanned_by_core`]): its error names `what` as [`about`]
/// does, and a non-finite entry in the words of [`crate::arrays::rows`]' own scan ("X has a
/// non-finite value (NaN) at row 4, column 1"; the core calls any data "data").
pub(crate) fn detached_on_rows<T, F>(py: Python<'_>, what: &'static str, f: F) -> PyResult<T>
where
    F: FnOnce() -> skillplan_core::Result<T> + Send,
    T: Send,
{
    py.detach(|| catch_unwind(AssertUnwindSafe(f)))
        .map_err(panic_to_py)?
        .map_err(|e| match e {
            Error::NonFinite {
                row, col, value, ..
            } => to_py(Error::NonFinite {
                what,
                row,
                col,
                value,
            }),
            e => about(py, what, to_py(e)),
        })
}

fn panic_to_py(payload: Box<dyn std::any::Any + Send>) -> PyErr {
    let what = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into());
    PyRuntimeError::new_err(format!(
        "internal error in skillplan (please report it): {what}"
    ))
}
