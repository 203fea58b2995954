//! `NativeSkillModel` and `NativeSkillLibrary`: core skills and their library.

use std::path::PathBuf;

use numpy::{IntoPyArray, Ix1, Ix2, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use skillplan_core::gmm::GmmConfig;
use skillplan_core::skill::{SkillLibrary, SkillModel, Standardizer};

use crate::arrays;
use crate::errors::{about, detached, guarded};
use crate::gmm::{PyGaussianMixture, from_json, init_method, to_json};

/// A skill: action name, feature names, standardiser and mixture (immutable).
#[pyclass(module = "skillplan._native", name = "NativeSkillModel", frozen)]
#[derive(Debug, Clone)]
pub(crate) struct PySkillModel {
    inner: SkillModel,
}

fn config(
    n_components: usize,
    max_iter: usize,
    tol: f64,
    reg_covar: f64,
    n_init: usize,
    seed: u64,
    init: &str,
) -> PyResult<GmmConfig> {
    Ok(GmmConfig::new(n_components)
        .max_iter(max_iter)
        .tol(tol)
        .reg_covar(reg_covar)
        .n_init(n_init)
        .seed(seed)
        .init(init_method(init)?))
}

/// One column of `X` per feature name.
fn columns_match(rows: &skillplan_core::gmm::Rows<'_>, names: &[String]) -> PyResult<()> {
    if rows.n_cols() == names.len() {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "X: feature names against feature columns: expected {}, got {}",
            rows.n_cols(),
            names.len()
        )))
    }
}

#[pymethods]
impl PySkillModel {
    /// Assembles a skill from its parts: `mean` and `scale` `(d,)`, a fitted mixture over
    /// standardised features.
    #[new]
    fn new(
        action: String,
        feature_names: Vec<String>,
        mean: &Bound<'_, PyAny>,
        scale: &Bound<'_, PyAny>,
        gmm: &PyGaussianMixture,
    ) -> PyResult<Self> {
        // The core checks the values (finite, scales > 0) and the lengths, naming
        // standardizer.mean and standardizer.scale.
        let mean = arrays::f64_array::<Ix1>(mean, "mean")?;
        let scale = arrays::f64_array::<Ix1>(scale, "scale")?;
        let standardizer = Standardizer {
            mean: arrays::slice1(&mean, "mean")?.to_vec(),
            scale: arrays::slice1(&scale, "scale")?.to_vec(),
        };
        let g = gmm.inner.clone();
        guarded(|| SkillModel::new(action, feature_names, standardizer, g))
            .map(|inner| Self { inner })
    }

    /// Learns a skill with `n_components` components (GIL released).
    #[staticmethod]
    #[pyo3(signature = (action, feature_names, x, n_components, *, max_iter, tol, reg_covar, n_init, seed, init))]
    fn fit(
        py: Python<'_>,
        action: String,
        feature_names: Vec<String>,
        x: &Bound<'_, PyAny>,
        n_components: usize,
        max_iter: usize,
        tol: f64,
        reg_covar: f64,
        n_init: usize,
        seed: u64,
        init: &str,
    ) -> PyResult<Self> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows(&x, "X")?;
        columns_match(&rows, &feature_names)?;
        let cfg = config(n_components, max_iter, tol, reg_covar, n_init, seed, init)?;
        detached(py, || SkillModel::fit(action, feature_names, &rows, &cfg))
            .map(|inner| Self { inner })
    }

    /// Learns a skill with each number of components in `ks` and keeps the lowest BIC
    /// (GIL released).
    #[staticmethod]
    #[pyo3(signature = (action, feature_names, x, ks, *, max_iter, tol, reg_covar, n_init, seed, init))]
    fn fit_by_bic(
        py: Python<'_>,
        action: String,
        feature_names: Vec<String>,
        x: &Bound<'_, PyAny>,
        ks: Vec<usize>,
        max_iter: usize,
        tol: f64,
        reg_covar: f64,
        n_init: usize,
        seed: u64,
        init: &str,
    ) -> PyResult<Self> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows(&x, "X")?;
        columns_match(&rows, &feature_names)?;
        let cfg = config(1, max_iter, tol, reg_covar, n_init, seed, init)?;
        detached(py, || {
            SkillModel::fit_by_bic(action, feature_names, &rows, ks, &cfg)
        })
        .map(|inner| Self { inner })
    }

    /// The action's name.
    #[getter]
    fn action(&self) -> &str {
        self.inner.action()
    }

    /// Feature names in column order.
    #[getter]
    fn feature_names(&self) -> Vec<String> {
        self.inner.feature_names().to_vec()
    }

    /// Number of features `d`.
    #[getter]
    fn n_features(&self) -> usize {
        self.inner.n_features()
    }

    /// Standardiser mean, shape `(d,)`.
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.standardizer().mean.clone().into_pyarray(py)
    }

    /// Standardiser scale, shape `(d,)`.
    #[getter]
    fn scale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.standardizer().scale.clone().into_pyarray(py)
    }

    /// The mixture over standardised features (a copy).
    #[getter]
    fn gmm(&self) -> PyGaussianMixture {
        PyGaussianMixture {
            inner: self.inner.gmm().clone(),
        }
    }

    /// Log-density of one feature vector `(d,)` in raw units.
    fn log_pdf(&self, py: Python<'_>, x: &Bound<'_, PyAny>) -> PyResult<f64> {
        let x = arrays::f64_array::<Ix1>(x, "x")?;
        arrays::finite(&x, "x")?;
        let x = arrays::slice1(&x, "x")?;
        guarded(|| self.inner.log_pdf(x)).map_err(|e| about(py, "x", e))
    }

    /// Log-density of each row of `x` `(n, d)` in raw units, shape `(n,)` (GIL released).
    fn score_samples<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let x = arrays::f64_array::<Ix2>(x, "X")?;
        let rows = arrays::rows(&x, "X")?;
        let s = &self.inner;
        let out = detached(py, || s.score_samples(&rows)).map_err(|e| about(py, "X", e))?;
        Ok(out.into_pyarray(py))
    }

    /// The core's JSON document of the skill.
    fn to_json(&self) -> PyResult<String> {
        to_json(&self.inner, "skill")
    }

    /// Parses the core's JSON document of a skill.
    #[staticmethod]
    #[pyo3(signature = (s, path=None))]
    fn from_json(s: &str, path: Option<PathBuf>) -> PyResult<Self> {
        from_json(s, path).map(|inner| Self { inner })
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeSkillModel(action={:?}, n_features={}, n_components={})",
            self.inner.action(),
            self.inner.n_features(),
            self.inner.gmm().n_components()
        )
    }
}

/// A named set of skills, saved as one versioned JSON document.
#[pyclass(module = "skillplan._native", name = "NativeSkillLibrary")]
#[derive(Debug, Clone, Default)]
pub(crate) struct PySkillLibrary {
    pub(crate) inner: SkillLibrary,
}

#[pymethods]
impl PySkillLibrary {
    /// An empty library.
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// Adds a skill; its action must be new to the library.
    fn insert(&mut self, model: &PySkillModel) -> PyResult<()> {
        let m = model.inner.clone();
        guarded(|| self.inner.insert(m))
    }

    /// The skill of `action` (a copy); `ValueError` naming the actions there are if absent.
    fn get(&self, action: &str) -> PyResult<PySkillModel> {
        guarded(|| self.inner.get(action).cloned()).map(|inner| PySkillModel { inner })
    }

    /// Whether `action` is in the library.
    fn contains(&self, action: &str) -> bool {
        self.inner.actions().any(|a| a == action)
    }

    /// Action names in insertion order.
    fn actions(&self) -> Vec<String> {
        self.inner.actions().map(str::to_string).collect()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// The versioned JSON document.
    fn to_json(&self) -> String {
        self.inner.to_json_string()
    }

    /// Parses the versioned JSON document.
    #[staticmethod]
    fn from_json(s: &str) -> PyResult<Self> {
        guarded(|| SkillLibrary::from_json_str(s)).map(|inner| Self { inner })
    }

    /// Writes the document to `path`.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let lib = &self.inner;
        detached(py, || lib.save(&path))
    }

    /// Reads a library from `path`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        detached(py, || SkillLibrary::load(&path)).map(|inner| Self { inner })
    }

    fn __repr__(&self) -> String {
        format!("NativeSkillLibrary(actions={:?})", self.actions())
    }
}
