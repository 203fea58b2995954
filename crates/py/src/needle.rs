//! The Needle Master game: levels, trials, replay, random levels and the scripted
//! demonstrator, as thin wrappers of [`skillplan_sim::needle`].
//!
//! Conventions at this boundary:
//! - every position is in screen pixels with **y down** (the game's own convention);
//! - a trial is a C-contiguous `(n, 6)` float64 array with columns
//!   `[t_ms, x, y, w, movement, rotation]` (`t_ms` must hold whole numbers);
//! - errors carry the simulator's `Display`, which names the file and line at fault.

use std::path::PathBuf;

use numpy::IntoPyArray;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{Ix2, PyArray1, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use skillplan_sim::needle::demo::{DemoConfig, demonstrate as sim_demonstrate};
use skillplan_sim::needle::generate::{
    RandomLevelConfig, TissueLevelConfig, random_level as sim_random_level,
    tissue_level as sim_tissue_level,
};
use skillplan_sim::needle::replay::replay as sim_replay;
use skillplan_sim::needle::{Level, Needle, Trial, TrialRow, World};

use crate::arrays;
use crate::errors::{detached_sim, sim_to_py};

/// A level of the game (immutable).
#[pyclass(module = "skillplan._native", name = "NativeLevel", frozen)]
#[derive(Debug, Clone)]
pub(crate) struct PyLevel {
    pub(crate) inner: Level,
}

fn shape_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("internal shape error: {e}"))
}

/// Quads `(n, 4, 2)` picked from each gate.
fn quads<'py>(
    py: Python<'py>,
    level: &Level,
    pick: impl Fn(&skillplan_sim::needle::Gate) -> [[f64; 2]; 4],
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let flat: Vec<f64> = level
        .gates
        .iter()
        .flat_map(|g| pick(g).into_iter().flatten())
        .collect();
    Ok(Array3::from_shape_vec((level.gates.len(), 4, 2), flat)
        .map_err(shape_err)?
        .into_pyarray(py))
}

fn points_to_py<'py>(py: Python<'py>, p: &[[f64; 2]]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = p.iter().flatten().copied().collect();
    Ok(Array2::from_shape_vec((p.len(), 2), flat)
        .map_err(shape_err)?
        .into_pyarray(py))
}

#[pymethods]
impl PyLevel {
    /// Reads a level file `environment_<L>.txt`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        detached_sim(py, || Level::load(&path)).map(|inner| Self { inner })
    }

    /// Parses the text of a level file; `path` names it in errors.
    #[staticmethod]
    #[pyo3(signature = (text, path=PathBuf::from("<string>")))]
    fn parse(text: &str, path: PathBuf) -> PyResult<Self> {
        Level::parse(text, &path)
            .map(|inner| Self { inner })
            .map_err(sim_to_py)
    }

    /// Screen width W, pixels.
    #[getter]
    fn width(&self) -> f64 {
        self.inner.width
    }

    /// Screen height H, pixels.
    #[getter]
    fn height(&self) -> f64 {
        self.inner.height
    }

    /// Number of gates.
    #[getter]
    fn n_gates(&self) -> usize {
        self.inner.gates.len()
    }

    /// Gate centres as fractions of the screen, y up, `(n, 2)` (the file's `GatePos`).
    #[getter]
    fn gate_pos<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p: Vec<[f64; 2]> = self.inner.gates.iter().map(|g| g.pos).collect();
        points_to_py(py, &p)
    }

    /// Gate centres in screen pixels (y down), `(n, 2)`.
    #[getter]
    fn gate_centres<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let p: Vec<[f64; 2]> = self.inner.gates.iter().map(|g| g.centre()).collect();
        points_to_py(py, &p)
    }

    /// Gate angles `w` (the game's convention), `(n,)`.
    #[getter]
    fn gate_angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let a: Vec<f64> = self.inner.gates.iter().map(|g| g.angle).collect();
        Array1::from(a).into_pyarray(py)
    }

    /// Gate scales `s` (long side `0.1 H s`), `(n,)`.
    #[getter]
    fn gate_scales<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let h = self.inner.height;
        let a: Vec<f64> = self.inner.gates.iter().map(|g| g.scale(h)).collect();
        Array1::from(a).into_pyarray(py)
    }

    /// Gate rectangles' corners, screen pixels, `(n, 4, 2)`.
    #[getter]
    fn gate_corners<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        quads(py, &self.inner, |g| g.corners)
    }

    /// Corners of the "top" bars, screen pixels, `(n, 4, 2)`.
    #[getter]
    fn gate_tops<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        quads(py, &self.inner, |g| g.top)
    }

    /// Corners of the "bottom" bars, screen pixels, `(n, 4, 2)`.
    #[getter]
    fn gate_bottoms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        quads(py, &self.inner, |g| g.bottom)
    }

    /// Tissue surfaces in list order: `(deep, polygon)` with the polygon `(k, 2)` in screen
    /// pixels, y down.
    #[getter]
    fn surfaces<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let h = self.inner.height;
        let list = PyList::empty(py);
        for s in &self.inner.surfaces {
            list.append((s.deep, points_to_py(py, &s.screen_polygon(h))?))?;
        }
        Ok(list)
    }

    /// The needle's start `(x, y, w)`, screen pixels.
    #[getter]
    fn start(&self) -> (f64, f64, f64) {
        self.inner.start()
    }

    /// The level file's text.
    fn to_text(&self) -> String {
        self.inner.to_text()
    }

    /// Writes the level file.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let level = &self.inner;
        detached_sim(py, || level.save(&path))
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeLevel(width={}, height={}, gates={}, surfaces={})",
            self.inner.width,
            self.inner.height,
            self.inner.gates.len(),
            self.inner.surfaces.len()
        )
    }
}

/// A trial as an `(n, 6)` array.
pub(crate) fn trial_to_py<'py>(py: Python<'py>, t: &Trial) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = t
        .rows
        .iter()
        .flat_map(|r| [r.t_ms as f64, r.x, r.y, r.w, r.movement, r.rotation])
        .collect();
    Ok(Array2::from_shape_vec((t.rows.len(), 6), flat)
        .map_err(shape_err)?
        .into_pyarray(py))
}

/// The columns of a trial array.
const TRIAL_COLUMNS: [&str; 6] = ["t_ms", "x", "y", "w", "movement", "rotation"];

/// The trial array argument `what` (checked by [`arrays::f64_array`], then as
/// [`trial_from_py`] says).
pub(crate) fn trial_arg(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Trial> {
    trial_from_py(&arrays::f64_array::<Ix2>(obj, what)?, what)
}

/// An `(n, 6)` array as a trial; `t_ms` must be whole, every value finite, `n >= 1`. Errors
/// name the argument `what`.
pub(crate) fn trial_from_py(rows: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Trial> {
    let a = rows.as_array();
    if a.ncols() != 6 {
        return Err(PyValueError::new_err(format!(
            "{what}: trial rows must have 6 columns (t_ms, x, y, w, movement, rotation), \
             found {}",
            a.ncols()
        )));
    }
    if a.nrows() == 0 {
        return Err(PyValueError::new_err(format!(
            "{what}: the trial has no rows"
        )));
    }
    let mut out = Vec::with_capacity(a.nrows());
    for (i, r) in a.rows().into_iter().enumerate() {
        if let Some(j) = r.iter().position(|v| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "{what} row {i}: column {j} ({}) is not finite: {}",
                TRIAL_COLUMNS[j], r[j]
            )));
        }
        let t = r[0];
        if t.fract() != 0.0 || t.abs() > 9.0e15 {
            return Err(PyValueError::new_err(format!(
                "{what} row {i}: t_ms must be a whole number of milliseconds, found {t}"
            )));
        }
        out.push(TrialRow {
            t_ms: t as i64,
            x: r[1],
            y: r[2],
            w: r[3],
            movement: r[4],
            rotation: r[5],
        });
    }
    Ok(Trial { rows: out })
}

/// Reads a trial file as an `(n, 6)` array `[t_ms, x, y, w, movement, rotation]`.
#[pyfunction]
pub(crate) fn load_trial(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyArray2<f64>>> {
    let t = detached_sim(py, || Trial::load(&path))?;
    trial_to_py(py, &t)
}

/// Parses the text of a trial file; `path` names it in errors.
#[pyfunction]
#[pyo3(signature = (text, path=PathBuf::from("<string>")))]
pub(crate) fn parse_trial<'py>(
    py: Python<'py>,
    text: &str,
    path: PathBuf,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let t = Trial::parse(text, &path).map_err(sim_to_py)?;
    trial_to_py(py, &t)
}

/// Writes `(n, 6)` rows as a trial file (floats in shortest round-trip form).
#[pyfunction]
pub(crate) fn save_trial(py: Python<'_>, path: PathBuf, rows: &Bound<'_, PyAny>) -> PyResult<()> {
    let t = trial_arg(rows, "rows")?;
    detached_sim(py, || t.save(&path))
}

/// The text of a trial file for `(n, 6)` rows.
#[pyfunction]
pub(crate) fn trial_to_text(rows: &Bound<'_, PyAny>) -> PyResult<String> {
    Ok(trial_arg(rows, "rows")?.to_text())
}

/// The level number in a file name `trial_<L>_<ms>.csv`, or `None`.
#[pyfunction]
pub(crate) fn trial_level_of(path: PathBuf) -> Option<usize> {
    Trial::level_of(path)
}

/// Replays `(n, 6)` rows in `level` (GIL released): a dict with `steps`,
/// `max_deviation_px`, `max_drift_px` and the outcome's fields.
#[pyfunction]
pub(crate) fn replay<'py>(
    py: Python<'py>,
    level: &PyLevel,
    rows: &Bound<'_, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let trial = trial_arg(rows, "rows")?;
    let lv = level.inner.clone();
    let r = detached_sim(py, move || {
        let world = World::new(lv);
        Ok(sim_replay(&world, &trial))
    })?;
    let d = PyDict::new(py);
    d.set_item("steps", r.steps)?;
    d.set_item("max_deviation_px", r.max_deviation_px)?;
    d.set_item("max_drift_px", r.max_drift_px)?;
    let o = &r.outcome;
    d.set_item("gates_entered", o.gates_entered)?;
    d.set_item("gates_cleared", o.gates_cleared)?;
    d.set_item("gates_broken", o.gates_broken)?;
    d.set_item("finished", o.finished)?;
    d.set_item("deep_tissue", o.deep_tissue)?;
    d.set_item("damage", o.damage)?;
    d.set_item("score", o.score)?;
    Ok(d)
}

/// A random level of the paper's test distribution under the placement rule (with
/// `solvable_by_demo`, only levels the scripted demonstrator solves), GIL released;
/// `ValueError` after `max_attempts` rejected draws.
#[pyfunction]
#[pyo3(signature = (seed, n_gates=2, n_obstacles=0, width=1920.0, height=1080.0,
    max_attempts=100, solvable_by_demo=false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn random_level(
    py: Python<'_>,
    seed: u64,
    n_gates: usize,
    n_obstacles: usize,
    width: f64,
    height: f64,
    max_attempts: usize,
    solvable_by_demo: bool,
) -> PyResult<PyLevel> {
    let cfg = RandomLevelConfig {
        width,
        height,
        n_gates,
        n_obstacles,
        max_attempts,
        solvable_by_demo,
    };
    detached_sim(py, || sim_random_level(&cfg, seed)).map(|inner| PyLevel { inner })
}

/// A random tissue level (`skillplan_sim::needle::generate`, "Tissue levels"): 3 to 6 tilted
/// gates of scales 1 to 2, pink tissue around some, deep tissue beside some, redrawn until it
/// follows the placement rule, GIL released; `ValueError` for bad arguments (naming the
/// field) and after `max_attempts` rejected draws.
#[pyfunction]
#[pyo3(signature = (seed, min_gates=3, max_gates=6, width=1920.0, height=1080.0,
    max_attempts=200))]
pub(crate) fn tissue_level(
    py: Python<'_>,
    seed: u64,
    min_gates: usize,
    max_gates: usize,
    width: f64,
    height: f64,
    max_attempts: usize,
) -> PyResult<PyLevel> {
    let cfg = TissueLevelConfig {
        width,
        height,
        min_gates,
        max_gates,
        max_attempts,
        ..TissueLevelConfig::default()
    };
    detached_sim(py, || sim_tissue_level(&cfg, seed)).map(|inner| PyLevel { inner })
}

/// The paper's start state `(x, y, w)` on a `width x height` screen (screen pixels, y
/// down), the start random levels are checked from.
#[pyfunction]
#[pyo3(signature = (width=1920.0, height=1080.0))]
pub(crate) fn random_start(width: f64, height: f64) -> (f64, f64, f64) {
    let n = skillplan_sim::needle::generate::random_start(width, height);
    (n.x, n.y, n.w)
}

/// A scripted human-like demonstration of `level` from `start` (`(x, y, w)`, default the
/// level's own start) with the default demonstrator settings, as `(n, 6)` trial rows (GIL
/// released).
#[pyfunction]
#[pyo3(signature = (level, seed, start=None))]
pub(crate) fn demonstrate<'py>(
    py: Python<'py>,
    level: &PyLevel,
    seed: u64,
    start: Option<(f64, f64, f64)>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (x, y, w) = start.unwrap_or_else(|| level.inner.start());
    if ![x, y, w].iter().all(|v| v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "start must be finite, found ({x}, {y}, {w})"
        )));
    }
    let lv = &level.inner;
    let t = detached_sim(py, || {
        Ok(sim_demonstrate(
            lv,
            Needle { x, y, w },
            &DemoConfig::default(),
            seed,
        ))
    })?;
    trial_to_py(py, &t)
}

/// Registers this module's classes and functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLevel>()?;
    m.add_function(wrap_pyfunction!(load_trial, m)?)?;
    m.add_function(wrap_pyfunction!(parse_trial, m)?)?;
    m.add_function(wrap_pyfunction!(save_trial, m)?)?;
    m.add_function(wrap_pyfunction!(trial_to_text, m)?)?;
    m.add_function(wrap_pyfunction!(trial_level_of, m)?)?;
    m.add_function(wrap_pyfunction!(replay, m)?)?;
    m.add_function(wrap_pyfunction!(random_level, m)?)?;
    m.add_function(wrap_pyfunction!(tissue_level, m)?)?;
    m.add_function(wrap_pyfunction!(random_start, m)?)?;
    m.add_function(wrap_pyfunction!(demonstrate, m)?)?;
    Ok(())
}
