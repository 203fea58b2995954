//! `NativeGaussianMixture`: a fitted core [`GaussianMixture`].

use std::path::PathBuf;

use numpy::prelude::*;
use numpy::{Ix1, Ix2, Ix3, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skillplan_core::Error;
use skillplan_core::gmm::{GaussianMixture, GmmConfig, Init};

use crate::arrays;
use crate::errors::{detached, detached_on_rows, guarded};

/// A fitted full-covariance Gaussian mixture (immutable).
#[pyclass(module = "skillplan._native", name = "NativeGaussianMixture", frozen)]
#[derive(Debug, Clone)]
pub(crate) struct PyGaussianMixture {
    pub(crate) inner: GaussianMixture,
}

/// A core value as its JSON document.
pub(crate) fn to_json<T: serde::Serialize>(value: &T, what: &str) -> PyResult<String> {
    serde_json::to_string(value).map_err(|e| {
        pyo3::exceptions::PyValueError::new_err(format!("cannot serialise the {what}: {e}"))
    })
}

/// A core value from its JSON document; errors name `path` (default `<string>`), line and
/// column.
pub(crate) fn from_json<T: serde::de::DeserializeOwned>(
    s: &str,
    path: Option<PathBuf>,
) -> PyResult<T> {
    guarded(|| {
        serde_json::from_str::<T>(s).map_err(|e| Error::Parse {
            path: path.unwrap_or_else(|| PathBuf::from("<string>")),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })
    })
}

/// Samples `(n, d)` and the component of each `(n,)`.
type Draws<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<i64>>);

/// The core's initialisation named as scikit-learn's `init_params`.
pub(crate) fn init_method(name: &str) -> PyResult<Init> {
    match name {
        "kmeans" => Ok(Init::KMeans),
        "k-means++" => Ok(Init::KMeansPlusPlus),
        other => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "init_params must be 'kmeans' or 'k-means++', got {other:?}"
        ))),
    }
}

#[pymethods]
impl PyGaussianMixture {
    /// A mixture from its parameters: weights `(k,)`, means `(k, d)`, covariances `(k, d, d)`.
    /// The core checks the values and the numbers of components, naming the argument; the
    /// finiteness of means and covariances and their agreement on `d` are checked here, so
    /// that those errors name theirs too.
    #[new]
    fn new(
        weights: &Bound<'_, PyAny>,
        means: &Bound<'_, PyAny>,
        covariances: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let weights = arrays::f64_array::<Ix1>(weights, "weights")?;
        let means = arrays::f64_array::<Ix2>(means, "means")?;
        let covariances = arrays::f64_array::<Ix3>(covariances, "covariances")?;
        for (what, v) in [
            ("means", means.as_array().into_dyn()),
            ("covariances", covariances.as_array().into_dyn()),
        ] {
            if let Some((c, x)) = v
                .outer_iter()
                .enumerate()
                .find_map(|(c, comp)| comp.iter().find(|x| !x.is_finite()).map(|x| (c, *x)))
            {
                return Err(PyValueError::new_err(format!(
                    "{what}: component {c} has a non-finite value ({x})"
                )));
            }
        }
        let d = means.shape()[1];
        let cs = &covariances.shape()[1..];
        if means.shape()[0] > 0 && covariances.shape()[0] > 0 && cs != [d, d] {
            let got = if cs[0] != d { cs[0] } else { cs[1] };
            return Err(PyValueError::new_err(format!(
                "covariances[0] size: expected {d}, got {got} (covariances must be (k, d, d) \
                 for means of shape (k, d) = {:?})",
                means.shape()
            )));
        }
        let w = arrays::slice1(&weights, "weights")?.to_vec();
        let m = arrays::vectors(&means);
        let c = arrays::matrices(&covariances);
        guarded(|| GaussianMixture::new(w, m, c)).map(|inner| Self { inner })
    }

    /// Fits by EM (GIL released). `init` is `"kmeans"` or `"k-means++"`; `resp_init`
    /// `(n, k)` replaces it.
    #[staticmethod]
    #[pyo3(signature = (x, n_components, *, max_iter, tol, reg_covar, n_init, seed, init, sample_weight=None, resp_init=None))]
    fn fit(
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        n_components: usize,
        max_iter: usize,
        tol: f64,
        reg_covar: f64,
        n_init: usize,
        seed: u64,
        init: &str,
        sample_weight: Option<&Bound<'_, PyAny>>,
        resp_init: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows(&x, "X")?;
        // The core checks the weights' length and values, naming sample_weight.
        let sample_weight = arrays::f64_array_opt::<Ix1>(sample_weight, "sample_weight")?;
        let sw = match &sample_weight {
            Some(a) => Some(arrays::slice1(a, "sample_weight")?),
            None => None,
        };
        let resp_init = arrays::f64_array_opt::<Ix2>(resp_init, "resp_init")?;
        let init = match &resp_init {
            Some(r) => {
                arrays::finite(r, "resp_init")?;
                if r.shape() != [rows.n_rows(), n_components] {
                    return Err(PyValueError::new_err(format!(
                        "resp_init must have shape (n_samples, n_components) = ({}, {n_components}), got {:?}",
                        rows.n_rows(),
                        r.shape()
                    )));
                }
                Init::Responsibilities(arrays::matrix(r))
            }
            None => init_method(init)?,
        };
        let cfg = GmmConfig::new(n_components)
            .max_iter(max_iter)
            .tol(tol)
            .reg_covar(reg_covar)
            .n_init(n_init)
            .seed(seed)
            .init(init);
        detached(py, || cfg.fit(&rows, sw)).map(|inner| Self { inner })
    }

    /// Number of components `k`.
    #[getter]
    fn n_components(&self) -> usize {
        self.inner.n_components()
    }

    /// Number of features `d`.
    #[getter]
    fn n_features(&self) -> usize {
        self.inner.n_features()
    }

    /// Weights, shape `(k,)`.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.weights().to_vec().into_pyarray(py)
    }

    /// Means, shape `(k, d)`.
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        arrays::vectors_to_py(py, self.inner.means(), self.inner.n_features())
    }

    /// Covariances, shape `(k, d, d)`.
    #[getter]
    fn covariances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        arrays::matrices_to_py(py, self.inner.covariances(), self.inner.n_features())
    }

    /// EM iterations of the kept restart (0 for a model built from parameters).
    #[getter]
    fn n_iter(&self) -> usize {
        self.inner.fit_info().n_iter
    }

    /// Whether the kept restart met `tol`.
    #[getter]
    fn converged(&self) -> bool {
        self.inner.fit_info().converged
    }

    /// Final lower bound (mean log-likelihood).
    #[getter]
    fn lower_bound(&self) -> f64 {
        self.inner.fit_info().lower_bound
    }

    /// Lower bound of every iteration.
    #[getter]
    fn lower_bounds(&self) -> Vec<f64> {
        self.inner.fit_info().lower_bounds.clone()
    }

    /// Components re-seeded during the fit.
    #[getter]
    fn reseeded(&self) -> usize {
        self.inner.fit_info().reseeded
    }

    /// Number of free parameters.
    #[getter]
    fn n_parameters(&self) -> usize {
        self.inner.n_parameters()
    }

    /// Log-density of each row of `x` `(n, d)`, shape `(n,)` (GIL released).
    fn score_samples<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows_scanned_by_core(&x, "X")?;
        let g = &self.inner;
        let s = detached_on_rows(py, "X", || g.score_samples(&rows))?;
        Ok(s.into_pyarray(py))
    }

    /// Mean log-density of the rows of `x` (GIL released).
    fn score(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows_scanned_by_core(&x, "X")?;
        let g = &self.inner;
        detached_on_rows(py, "X", || g.score(&rows))
    }

    /// Posterior of each component, shape `(n, k)` (GIL released).
    fn predict_proba<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows_scanned_by_core(&x, "X")?;
        let g = &self.inner;
        let p = detached_on_rows(py, "X", || g.predict_proba(&rows))?;
        arrays::rows_to_py(py, p)
    }

    /// Most probable component of each row, shape `(n,)` (GIL released).
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows_scanned_by_core(&x, "X")?;
        let g = &self.inner;
        let l = detached_on_rows(py, "X", || g.predict(&rows))?;
        Ok(arrays::labels_to_py(py, l))
    }

    /// `n` draws `(n, d)` and their components `(n,)`, from the stream `seed` (GIL released).
    fn sample<'py>(&self, py: Python<'py>, n: usize, seed: u64) -> PyResult<Draws<'py>> {
        let g = &self.inner;
        let (x, l) = detached(py, || Ok(g.sample(n, seed)))?;
        Ok((arrays::rows_to_py(py, x)?, arrays::labels_to_py(py, l)))
    }

    /// Bayesian information criterion on `x` (GIL released).
    fn bic(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows_scanned_by_core(&x, "X")?;
        let g = &self.inner;
        detached_on_rows(py, "X", || g.bic(&rows))
    }

    /// The core's JSON document of the mixture.
    fn to_json(&self) -> PyResult<String> {
        to_json(&self.inner, "mixture")
    }

    /// Parses the core's JSON document; errors name `path` (default `<string>`), line and column.
    #[staticmethod]
    #[pyo3(signature = (s, path=None))]
    fn from_json(s: &str, path: Option<PathBuf>) -> PyResult<Self> {
        from_json(s, path).map(|inner| Self { inner })
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeGaussianMixture(n_components={}, n_features={})",
            self.inner.n_components(),
            self.inner.n_features()
        )
    }
}
