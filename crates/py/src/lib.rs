//! Python bindings of skillplan: the module `skillplan._native`.
//!
//! Thin wrappers only: every method converts numpy arrays to the core's types, calls the
//! core with the GIL released for anything that loops over samples, and converts the answer
//! back. The Pythonic API (scikit-learn vocabulary, argument checking, docstrings) lives in
//! the pure-Python package `skillplan`.
//!
//! Array arguments are checked by [`arrays::f64_array`]: a numpy array of dtype float64,
//! C-contiguous, of the stated number of dimensions, then its sizes and (for inputs) its
//! finiteness. Anything else (a list, another dtype, a strided view, a NaN) is refused with
//! a `ValueError` naming the argument, never a `TypeError`, and nothing is cast or copied;
//! the Python layer converts user input first. While the GIL is released the input arrays are
//! read without a copy, so another Python thread must not write to them meanwhile (the same
//! contract as numpy's own GIL-free loops).
//!
//! Errors: every core [`Error`](skillplan_core::Error) becomes a Python exception (see
//! [`errors`]); a Rust panic, which would be a bug, is caught and raised as `RuntimeError`
//! so that no `PanicException` reaches Python.

use pyo3::prelude::*;

mod arm;
mod arm_recording;
mod arm_spec;
mod arrays;
mod cem;
mod errors;
mod gmm;
mod needle;
mod plan;
mod record;
mod skill;

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<gmm::PyGaussianMixture>()?;
    m.add_class::<skill::PySkillModel>()?;
    m.add_class::<skill::PySkillLibrary>()?;
    m.add_function(wrap_pyfunction!(cem::cem_optimize, m)?)?;
    needle::register(m)?;
    arm::register(m)?;
    arm_spec::register(m)?;
    arm_recording::register(m)?;
    plan::register(m)?;
    record::register(m)?;
    m.add(
        "InfeasibleError",
        m.py().get_type::<errors::InfeasibleError>(),
    )?;
    m.add("LIBRARY_FORMAT", skillplan_core::skill::LIBRARY_FORMAT)?;
    m.add("LIBRARY_VERSION", skillplan_core::skill::LIBRARY_VERSION)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    // The instruction set of the vectorised kernels (capped by SKILLPLAN_SIMD), as the
    // benchmarks print it beside their figures.
    m.add("SIMD", skillplan_core::simd::Isa::active().name())?;
    Ok(())
}
