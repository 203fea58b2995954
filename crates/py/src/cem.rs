//! The cross-entropy planner driven by a Python callable.
//!
//! The Python layer (`skillplan.cem`) turns the user's rollout into a canonical batch
//! evaluator: called with an `(M, d)` float64 array it returns
//! `(mean_log_lik, log_sum_lik, goal_log_lik, rejections)`, three `(M,)` float64 arrays and
//! a list of `M` entries that are `None` (accepted) or a reason string (rejected). This
//! module only converts; the planner is the core's [`optimize_with`].

use nalgebra::{DMatrix, DVector};
use numpy::{Ix1, Ix2, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use skillplan_core::Error;
use skillplan_core::cem::{
    CemConfig, CemResult, Evaluator, Rejection, Score, Surrogate, optimize_with,
};
use skillplan_core::gmm::Rows;

use crate::arrays;
use crate::errors::to_py;
use crate::gmm::PyGaussianMixture;

/// Calls the canonical Python evaluator; keeps the first Python exception so that it can
/// be re-raised unchanged.
struct PyEvaluator<'py> {
    py: Python<'py>,
    evaluate: Bound<'py, PyAny>,
    dim: usize,
    error: Option<PyErr>,
}

impl PyEvaluator<'_> {
    fn call(&self, samples: &Rows<'_>) -> PyResult<Vec<Result<Score, Rejection>>> {
        let m = samples.n_rows();
        let x = PyArray1::from_slice(self.py, samples.as_slice()).reshape([m, self.dim])?;
        let ret = self.evaluate.call1((x,))?;
        let (mean, lse, goal, rej): (
            PyReadonlyArray1<'_, f64>,
            PyReadonlyArray1<'_, f64>,
            PyReadonlyArray1<'_, f64>,
            Bound<'_, PyList>,
        ) = ret.extract()?;
        let (mean, lse, goal) = (mean.as_array(), lse.as_array(), goal.as_array());
        if [mean.len(), lse.len(), goal.len(), rej.len()] != [m; 4] {
            return Err(PyValueError::new_err(format!(
                "the evaluator returned arrays of lengths {}, {}, {}, {} for {m} samples",
                mean.len(),
                lse.len(),
                goal.len(),
                rej.len()
            )));
        }
        let mut out = Vec::with_capacity(m);
        for (j, r) in rej.iter().enumerate() {
            if r.is_none() {
                out.push(Ok(Score {
                    mean_log_lik: mean[j],
                    log_sum_lik: lse[j],
                    goal_log_lik: goal[j],
                    achieves: true,
                }));
            } else {
                out.push(Err(Rejection::new(r.extract::<String>()?)));
            }
        }
        Ok(out)
    }
}

impl Evaluator for PyEvaluator<'_> {
    fn dim(&self) -> usize {
        self.dim
    }

    fn evaluate(
        &mut self,
        samples: &Rows<'_>,
        out: &mut Vec<Result<Score, Rejection>>,
    ) -> skillplan_core::Result<()> {
        match self.call(samples) {
            Ok(v) => {
                out.extend(v);
                Ok(())
            }
            Err(e) => {
                let msg = e.to_string();
                self.error = Some(e);
                Err(Error::Problem(msg))
            }
        }
    }
}

/// Runs the planner. Exactly one of (`mean`, `cov`) and `mixture` gives the initial
/// surrogate; `config` is the core `CemConfig` as JSON (unknown fields are errors).
/// Returns a dict of plain values (see `skillplan.cem.CemResult`).
#[pyfunction]
#[pyo3(signature = (evaluate, dim, config, *, mean=None, cov=None, mixture=None))]
pub(crate) fn cem_optimize<'py>(
    py: Python<'py>,
    evaluate: Bound<'py, PyAny>,
    dim: usize,
    config: &str,
    mean: Option<&Bound<'py, PyAny>>,
    cov: Option<&Bound<'py, PyAny>>,
    mixture: Option<PyRef<'py, PyGaussianMixture>>,
) -> PyResult<Bound<'py, PyDict>> {
    let config: CemConfig = serde_json::from_str(config)
        .map_err(|e| PyValueError::new_err(format!("planner settings: {e}")))?;
    let mean = arrays::f64_array_opt::<Ix1>(mean, "mean")?;
    let cov = arrays::f64_array_opt::<Ix2>(cov, "cov")?;
    let init = match (mean, cov, mixture) {
        (Some(m), Some(c), None) => {
            arrays::finite(&m, "mean")?;
            arrays::finite(&c, "cov")?;
            let m = DVector::from_column_slice(arrays::slice1(&m, "mean")?);
            let c = arrays::matrix(&c);
            if c.shape() != (m.len(), m.len()) {
                return Err(PyValueError::new_err(format!(
                    "cov must have shape ({0}, {0}) for a mean of length {0}, got {1:?}",
                    m.len(),
                    c.shape()
                )));
            }
            Surrogate::gaussian(m, c).map_err(to_py)?
        }
        (None, None, Some(g)) => Surrogate::Mixture(g.inner.clone()),
        _ => {
            return Err(PyValueError::new_err(
                "give either mean and cov, or mixture, as the initial surrogate",
            ));
        }
    };
    let mut ev = PyEvaluator {
        py,
        evaluate,
        dim,
        error: None,
    };
    match optimize_with(&mut ev, init, &config) {
        Ok(res) => result_to_py(py, res),
        Err(e) => Err(ev.error.take().unwrap_or_else(|| to_py(e))),
    }
}

fn vec_to_py<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

fn result_to_py(py: Python<'_>, r: CemResult) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("best", vec_to_py(py, &r.best))?;
    d.set_item("best_log_weight", r.best_log_weight)?;
    d.set_item("best_score", score_to_py(py, &r.best_score)?)?;
    d.set_item("mean", vec_to_py(py, &r.mean))?;
    match &r.mean_score {
        Ok(s) => {
            d.set_item("mean_score", score_to_py(py, s)?)?;
            d.set_item("mean_rejection", py.None())?;
        }
        Err(rej) => {
            d.set_item("mean_score", py.None())?;
            d.set_item("mean_rejection", rej.reason.as_ref())?;
        }
    }
    match &r.surrogate {
        Surrogate::Gaussian { cov, .. } => {
            d.set_item("cov", matrix_to_py(py, cov)?)?;
            d.set_item("mixture", py.None())?;
        }
        Surrogate::Mixture(g) => {
            d.set_item("cov", py.None())?;
            d.set_item("mixture", PyGaussianMixture { inner: g.clone() })?;
        }
    }
    d.set_item("rejected", r.rejected.clone())?;
    let trace = PyList::empty(py);
    for t in &r.trace {
        let e = PyDict::new(py);
        e.set_item("iteration", t.iteration)?;
        e.set_item("cost", t.cost)?;
        e.set_item("accepted", t.accepted)?;
        e.set_item("rejected", t.rejected.clone())?;
        e.set_item("best_log_weight", t.best_log_weight)?;
        e.set_item("mean", vec_to_py(py, &t.mean))?;
        e.set_item("lambda", t.lambda)?;
        if let Some(samples) = &t.samples {
            let n = samples.len();
            let dim = r.best.len();
            let xi: Vec<f64> = samples.iter().flat_map(|s| s.xi.iter().copied()).collect();
            let lw: Vec<f64> = samples
                .iter()
                .map(|s| s.log_weight.unwrap_or(f64::NAN))
                .collect();
            let reasons: Vec<Option<String>> =
                samples.iter().map(|s| s.rejection.clone()).collect();
            let s = PyDict::new(py);
            s.set_item("xi", vec_to_py(py, &xi).reshape([n, dim])?)?;
            s.set_item("log_weight", vec_to_py(py, &lw))?;
            s.set_item("rejection", reasons)?;
            e.set_item("samples", s)?;
        } else {
            e.set_item("samples", py.None())?;
        }
        trace.append(e)?;
    }
    d.set_item("trace", trace)?;
    Ok(d)
}

fn score_to_py<'py>(py: Python<'py>, s: &Score) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mean_log_lik", s.mean_log_lik)?;
    d.set_item("log_sum_lik", s.log_sum_lik)?;
    d.set_item("goal_log_lik", s.goal_log_lik)?;
    Ok(d)
}

fn matrix_to_py<'py>(py: Python<'py>, m: &DMatrix<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (r, c) = m.shape();
    let flat: Vec<f64> = (0..r)
        .flat_map(|i| (0..c).map(move |j| m[(i, j)]))
        .collect();
    vec_to_py(py, &flat).reshape([r, c])
}
