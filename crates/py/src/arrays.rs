//! numpy <-> core conversions and the checks every array argument passes. No numerics here:
//! shapes, checks and copies only.
//!
//! An array argument is taken as `&Bound<PyAny>` and checked by [`f64_array`] (or
//! [`f64_array_mut`] for an output buffer) rather than extracted as a `PyReadonlyArray`:
//! pyo3's extraction raises `TypeError` without the argument's name, while these raise
//! `ValueError` naming it. The policy: a numpy array (nothing else) of dtype float64 in
//! native byte order, of the expected number of dimensions and C-contiguous; nothing is
//! cast or copied behind the caller's back. Finiteness is checked by [`finite`] (or by the
//! core, where its message names the argument) and sizes by each caller, which knows them.

use nalgebra::{DMatrix, DVector};
use numpy::ndarray::{Array2, Array3, Dimension};
use numpy::prelude::*;
use numpy::{
    PyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArray3, PyUntypedArray,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skillplan_core::gmm::Rows;

use crate::errors::IntoPy;

/// The dtype, dimension and layout checks shared by [`f64_array`] and [`f64_array_mut`].
pub(crate) fn checked_f64<'a, 'py, D: Dimension>(
    obj: &'a Bound<'py, PyAny>,
    what: &str,
) -> PyResult<&'a Bound<'py, PyArray<f64, D>>> {
    let py = obj.py();
    let arr = obj.cast::<PyUntypedArray>().map_err(|_| {
        let ty = obj
            .get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_else(|_| "?".into());
        PyValueError::new_err(format!(
            "{what} must be a numpy array of dtype float64, got {ty}"
        ))
    })?;
    let dt = arr.dtype();
    if !dt.is_equiv_to(&numpy::dtype::<f64>(py)) {
        return Err(PyValueError::new_err(format!(
            "{what} must be a float array (dtype float64), got dtype {dt}"
        )));
    }
    if let Some(n) = D::NDIM.filter(|&n| n != arr.ndim()) {
        return Err(PyValueError::new_err(format!(
            "{what} must be a {n}-D array, got a {}-D array of shape {:?}",
            arr.ndim(),
            arr.shape()
        )));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{what} must be a C-contiguous array (a strided view such as a[:, ::2] or a \
             Fortran-ordered array is not; numpy.ascontiguousarray copies one)"
        )));
    }
    // SAFETY: `obj` is a numpy array (the cast above) of dtype float64 and of `D`'s
    // dimensions (both checked above): what `cast::<PyArray<f64, D>>` would check again.
    Ok(unsafe { obj.cast_unchecked::<PyArray<f64, D>>() })
}

/// `obj` as a float64 array of `D`'s dimensions, checked as the module docs say.
pub(crate) fn f64_array<'py, D: Dimension>(
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<PyReadonlyArray<'py, f64, D>> {
    checked_f64::<D>(obj, what)?
        .try_readonly()
        .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// An optional array argument: `None` stays `None`.
pub(crate) fn f64_array_opt<'py, D: Dimension>(
    obj: Option<&Bound<'py, PyAny>>,
    what: &str,
) -> PyResult<Option<PyReadonlyArray<'py, f64, D>>> {
    obj.map(|o| f64_array(o, what)).transpose()
}

/// Fails on the first NaN or infinite entry, naming `what` and where it is (the core's
/// wording: `X has a non-finite value (NaN) at row 4, column 1`).
pub(crate) fn finite<D: Dimension>(a: &PyReadonlyArray<'_, f64, D>, what: &str) -> PyResult<()> {
    let v = a.as_array();
    let first = match v.as_slice() {
        Some(s) => skillplan_core::simd::first_non_finite(s).map(|k| (k, s[k])),
        None => v.iter().copied().enumerate().find(|(_, x)| !x.is_finite()),
    };
    let Some((k, x)) = first else {
        return Ok(());
    };
    // The logical (row-major) index of the k-th element.
    let mut idx = vec![0; v.ndim()];
    let mut rest = k;
    for (i, &n) in v.shape().iter().enumerate().rev() {
        idx[i] = rest % n;
        rest /= n;
    }
    let at = match idx.as_slice() {
        [i] => format!("entry {i}"),
        [r, c] => format!("row {r}, column {c}"),
        more => format!("index {more:?}"),
    };
    Err(PyValueError::new_err(format!(
        "{what} has a non-finite value ({x}) at {at}"
    )))
}

/// Borrows a checked `(n_samples, n_features)` array as core rows without the finite scan,
/// for a core call that scans them itself (one pass over them instead of two, and without the
/// GIL); [`crate::errors::detached_on_rows`] gives its error the words of [`rows`].
pub(crate) fn rows_scanned_by_core<'a>(
    a: &'a PyReadonlyArray2<'_, f64>,
    what: &str,
) -> PyResult<Rows<'a>> {
    Rows::new(slice(a, what)?, a.shape()[1]).py_err()
}

/// Borrows a checked `(n_samples, n_features)` array as core rows, refusing NaN and inf.
pub(crate) fn rows<'a>(a: &'a PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Rows<'a>> {
    finite(a, what)?;
    let d = a.shape()[1];
    Rows::new(slice(a, what)?, d).py_err()
}

/// The values of a checked (hence C-contiguous) array, in order.
pub(crate) fn slice<'a, D: Dimension>(
    a: &'a PyReadonlyArray<'_, f64, D>,
    what: &str,
) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a C-contiguous array")))
}

/// Borrows a checked 1-D array.
pub(crate) fn slice1<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    slice(a, what)
}

/// Copies a 2-D array into an nalgebra matrix of the same shape.
pub(crate) fn matrix(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let v = a.as_array();
    DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[(i, j)])
}

/// Copies each row of a 2-D array into a vector.
pub(crate) fn vectors(a: &PyReadonlyArray2<'_, f64>) -> Vec<DVector<f64>> {
    a.as_array()
        .rows()
        .into_iter()
        .map(|r| DVector::from_iterator(r.len(), r.iter().copied()))
        .collect()
}

/// Copies each `(d, d)` slab of a 3-D array into a matrix.
pub(crate) fn matrices(a: &PyReadonlyArray3<'_, f64>) -> Vec<DMatrix<f64>> {
    let v = a.as_array();
    let (k, r, c) = v.dim();
    (0..k)
        .map(|m| DMatrix::from_fn(r, c, |i, j| v[(m, i, j)]))
        .collect()
}

fn shape_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("internal shape error: {e}"))
}

/// Rows as an `(n_rows, n_cols)` array (moves the data).
pub(crate) fn rows_to_py<'py>(
    py: Python<'py>,
    r: Rows<'static>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (n, d) = (r.n_rows(), r.n_cols());
    Ok(Array2::from_shape_vec((n, d), r.into_vec())
        .map_err(shape_err)?
        .into_pyarray(py))
}

/// Vectors of equal length as a `(len, d)` array.
pub(crate) fn vectors_to_py<'py>(
    py: Python<'py>,
    v: &[DVector<f64>],
    d: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flat_map(|m| m.iter().copied()).collect();
    Ok(Array2::from_shape_vec((v.len(), d), flat)
        .map_err(shape_err)?
        .into_pyarray(py))
}

/// Square matrices as a `(len, d, d)` array.
pub(crate) fn matrices_to_py<'py>(
    py: Python<'py>,
    m: &[DMatrix<f64>],
    d: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat: Vec<f64> = m
        .iter()
        .flat_map(|c| (0..d).flat_map(move |i| (0..d).map(move |j| c[(i, j)])))
        .collect();
    Ok(Array3::from_shape_vec((m.len(), d, d), flat)
        .map_err(shape_err)?
        .into_pyarray(py))
}

/// Component indices as an int64 array.
pub(crate) fn labels_to_py(py: Python<'_>, l: Vec<usize>) -> Bound<'_, PyArray1<i64>> {
    l.into_iter()
        .map(|c| c as i64)
        .collect::<Vec<_>>()
        .into_pyarray(py)
}

/// Whether numpy lets `a` be written (not a read-only view or buffer).
pub(crate) fn is_writeable<D: Dimension>(a: &Bound<'_, PyArray<f64, D>>) -> bool {
    use numpy::PyUntypedArrayMethods;
    // SAFETY: `as_array_ptr` points at the live array object this bound reference holds.
    let flags =
        unsafe { (*numpy::npyffi::objects::_PyArray_GET_ITEM_DATA(a.as_array_ptr())).flags };
    flags & numpy::npyffi::flags::NPY_ARRAY_WRITEABLE != 0
}
