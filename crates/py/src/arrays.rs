//! numpy <-> core conversions. No numerics here: shapes and copies only.

use nalgebra::{DMatrix, DVector};
use numpy::ndarray::{Array2, Array3};
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skillplan_core::gmm::Rows;

use crate::errors::IntoPy;

/// Borrows a C-contiguous `(n_samples, n_features)` array as core rows.
pub(crate) fn rows<'a>(a: &'a PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Rows<'a>> {
    let d = a.shape()[1];
    let data = a
        .as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a C-contiguous array")))?;
    Rows::new(data, d).py_err()
}

/// Borrows a contiguous 1-D array.
pub(crate) fn slice1<'a>(a: &'a PyReadonlyArray1<'_, f64>, what: &str) -> PyResult<&'a [f64]> {
    a.as_slice()
        .map_err(|_| PyValueError::new_err(format!("{what} must be a contiguous array")))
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
