//! Needle Master skills and planning: segmentation, features, learning from trials, the
//! planner and its baselines, as thin wrappers of [`skillplan_sim::needle::skills`] and
//! [`skillplan_sim::needle::plan`].
//!
//! Conventions as in [`crate::needle`]: screen pixels, y down; a trial is an `(n, 6)`
//! float64 array `[t_ms, x, y, w, movement, rotation]`; a demonstration set is a list of
//! `(NativeLevel, [trial, ...])`. Learning and planning run with the GIL released. Results
//! are plain data: the simulator's serde records converted to dicts, lists, floats and
//! `None`, trials as arrays.

use std::path::PathBuf;

use numpy::IntoPyArray;
use numpy::ndarray::Array2;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use skillplan_sim::needle::plan::{
    BarContact, Method, PlanConfig, Repair, SearchStart, check_library as sim_check_library,
    plan as sim_plan,
};
use skillplan_sim::needle::skills::{
    Action, BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, LearnConfig,
    builtin_demonstrations as sim_builtin, demo_steps, features_by_action, learn as sim_learn,
    pairs, segment,
};
use skillplan_sim::needle::{Level, Needle, Trial, World};
use skillplan_sim::record::needle::load_demonstrations_reporting;

use crate::errors::{detached_sim, sim_to_py};
use crate::needle::{PyLevel, trial_arg, trial_to_py};
use crate::skill::PySkillLibrary;

fn action_of(name: &str) -> PyResult<Action> {
    Action::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "unknown action {name:?}; the actions are {}",
            Action::ALL.map(Action::name).join(", ")
        ))
    })
}

fn method_of(name: &str) -> PyResult<Method> {
    [Method::Full, Method::NoGoals, Method::Naive]
        .into_iter()
        .find(|m| m.name() == name)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "unknown method {name:?}; the methods are full, no-goals, naive"
            ))
        })
}

/// A serde value as plain Python data (dict, list, str, int, float, bool, None).
fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => {
            if let Some(i) = n.as_u64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

fn ser_err(e: serde_json::Error) -> PyErr {
    PyValueError::new_err(format!("internal serialisation error: {e}"))
}

/// The action names, in chain order: APPROACH, PASS, CONNECT, EXIT, DONE.
#[pyfunction]
pub(crate) fn needle_actions() -> Vec<&'static str> {
    Action::ALL.map(Action::name).to_vec()
}

/// Feature names of `action`, in column order (with the deltas after the states when
/// `deltas`).
#[pyfunction]
#[pyo3(signature = (action, deltas=false))]
pub(crate) fn needle_feature_names(action: &str, deltas: bool) -> PyResult<Vec<String>> {
    Ok(action_of(action)?.feature_names_with(deltas))
}

/// The action chain of a level with `n_gates` gates: `(action, next, prev)` per step.
#[pyfunction]
pub(crate) fn needle_chain(n_gates: usize) -> Vec<(&'static str, Option<usize>, Option<usize>)> {
    skillplan_sim::needle::skills::chain(n_gates)
        .into_iter()
        .map(|s| (s.action.name(), s.next, s.prev))
        .collect()
}

/// Segments of a trial replayed in `level`: dicts `{action, next, prev, start, end}`.
///
/// `start` and `end` (exclusive) index the replayed steps: step `i < n` is the pre-move
/// state of trial row `i`, step `n` the state after the last row.
#[pyfunction]
#[pyo3(signature = (level, rows, min_len=2))]
pub(crate) fn needle_segment<'py>(
    py: Python<'py>,
    level: &PyLevel,
    rows: &Bound<'py, PyAny>,
    min_len: usize,
) -> PyResult<Bound<'py, PyList>> {
    let trial = trial_arg(rows, "rows")?;
    let lv = &level.inner;
    let kept = detached_sim(py, || {
        let world = World::new(lv.clone());
        Ok(segment(
            &demo_steps(&world, &trial),
            lv.gates.len(),
            min_len,
        ))
    })?;
    let out = PyList::empty(py);
    for seg in &kept {
        let d = PyDict::new(py);
        d.set_item("action", seg.action.name())?;
        d.set_item("next", seg.next)?;
        d.set_item("prev", seg.prev)?;
        d.set_item("start", seg.start)?;
        d.set_item("end", seg.start + seg.steps.len())?;
        out.append(d)?;
    }
    Ok(out)
}

/// Per-action features of a trial replayed in `level`, as learning sees them: a dict
/// action -> `(n, d)` array (every action present, possibly with 0 rows). Segments lacking
/// a gate their action's features are about are left out, as in learning.
#[pyfunction]
#[pyo3(signature = (level, rows, min_len=2, deltas=false))]
pub(crate) fn needle_features<'py>(
    py: Python<'py>,
    level: &PyLevel,
    rows: &Bound<'py, PyAny>,
    min_len: usize,
    deltas: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let trial = trial_arg(rows, "rows")?;
    let lv = &level.inner;
    let data = detached_sim(py, || features_by_action(lv, &trial, min_len, deltas))?;
    let d = PyDict::new(py);
    for (a, v) in Action::ALL.into_iter().zip(data) {
        let nf = a.n_features_with(deltas);
        let arr = Array2::from_shape_vec((v.len() / nf, nf), v)
            .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
        d.set_item(a.name(), arr.into_pyarray(py))?;
    }
    Ok(d)
}

type Demos = Vec<(Level, Vec<Trial>)>;

fn demos_to_py<'py>(py: Python<'py>, demos: &Demos) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for (level, trials) in demos {
        let ts = PyList::empty(py);
        for t in trials {
            ts.append(trial_to_py(py, t)?)?;
        }
        out.append((
            Bound::new(
                py,
                PyLevel {
                    inner: level.clone(),
                },
            )?,
            ts,
        ))?;
    }
    Ok(out)
}

/// Reads the levels and trials of a data folder (`environment_<L>.txt`,
/// `trial_<L>_<ms>.csv`, `*.mcap`), only levels in `levels` if given (a damaged MCAP file
/// is read up to the damage with a `UserWarning` saying how much was lost): a list of
/// `(NativeLevel, [trial, ...])` in level order.
#[pyfunction]
#[pyo3(signature = (dir, levels=None))]
pub(crate) fn needle_load_demonstrations<'py>(
    py: Python<'py>,
    dir: PathBuf,
    levels: Option<Vec<usize>>,
) -> PyResult<Bound<'py, PyList>> {
    let (demos, warnings) = detached_sim(py, || {
        let mut warnings = Vec::new();
        let d = load_demonstrations_reporting(
            &dir,
            |l| levels.as_ref().is_none_or(|v| v.contains(&l)),
            &mut |w| warnings.push(w),
        )?;
        Ok((d, warnings))
    })?;
    for w in warnings {
        let msg = std::ffi::CString::new(w.replace('\0', " ")).unwrap_or_default();
        PyErr::warn(
            py,
            &py.get_type::<pyo3::exceptions::PyUserWarning>(),
            &msg,
            1,
        )?;
    }
    demos_to_py(py, &demos)
}

/// The scripted demonstrator's trials on `n_levels` random training levels, `per_level`
/// each, from `seed` (the built-in data): a list of `(NativeLevel, [trial, ...])`.
#[pyfunction]
#[pyo3(signature = (n_levels=BUILTIN_LEVELS, per_level=BUILTIN_TRIALS_PER_LEVEL, seed=0))]
pub(crate) fn needle_builtin_demonstrations<'py>(
    py: Python<'py>,
    n_levels: usize,
    per_level: usize,
    seed: u64,
) -> PyResult<Bound<'py, PyList>> {
    let demos = detached_sim(py, || sim_builtin(n_levels, per_level, seed))?;
    demos_to_py(py, &demos)
}

/// Learns one skill per action from `(NativeLevel, [trial, ...])` demonstrations (GIL
/// released); `n_components=None` picks k in 1..=3 by BIC.
#[pyfunction]
#[pyo3(signature = (demos, n_components=Some(3), n_init=3, reg_covar=1e-5, min_len=2, seed=0,
    deltas=false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn needle_learn(
    py: Python<'_>,
    demos: Vec<(PyRef<'_, PyLevel>, Vec<Bound<'_, PyAny>>)>,
    n_components: Option<usize>,
    n_init: usize,
    reg_covar: f64,
    min_len: usize,
    seed: u64,
    deltas: bool,
) -> PyResult<PySkillLibrary> {
    let mut owned: Demos = Vec::with_capacity(demos.len());
    for (i, (level, trials)) in demos.iter().enumerate() {
        let ts = trials
            .iter()
            .enumerate()
            .map(|(j, t)| trial_arg(t, &format!("demos[{i}] trial {j}")))
            .collect::<PyResult<Vec<_>>>()?;
        owned.push((level.inner.clone(), ts));
    }
    let cfg = LearnConfig {
        n_components,
        n_init,
        reg_covar,
        min_len,
        seed,
        deltas,
    };
    detached_sim(py, || sim_learn(&pairs(&owned), &cfg)).map(|inner| PySkillLibrary { inner })
}

/// Checks that `skills` has every action a level with `n_gates` gates needs, with this
/// build's feature names (all with deltas or all without); `ValueError` naming the first
/// one missing or different. Returns whether the library has the deltas.
#[pyfunction]
pub(crate) fn needle_check_library(skills: &PySkillLibrary, n_gates: usize) -> PyResult<bool> {
    sim_check_library(&skills.inner, n_gates).map_err(sim_to_py)
}

/// Plans `level` from `start` (`(x, y, w)`, screen pixels) with `skills` and plays the plan
/// (GIL released). Returns a dict: `outcome` (dict), `trial` (`(n, 6)` array), `labels`
/// (action per row), `actions` (dicts `action, start_tick, ticks, costs, rejected`),
/// `failure` (str or None), `attempts`, `tries` (dict: `planned`, `pass_tried`,
/// `pass_entered`).
///
/// With `mcap`, the plan (trajectory, labels, and the planner's trace with every sample)
/// is also written to that MCAP file; recording the samples does not change the plan.
#[pyfunction]
#[pyo3(signature = (level, skills, start, method="full", seed=0, retries=None, mcap=None,
    bar_contact="reject", gate_retries=None, repair="backtrack",
    search_start="straight", prefer_entered=true))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn needle_plan<'py>(
    py: Python<'py>,
    level: &PyLevel,
    skills: &PySkillLibrary,
    start: (f64, f64, f64),
    method: &str,
    seed: u64,
    retries: Option<usize>,
    mcap: Option<PathBuf>,
    bar_contact: &str,
    gate_retries: Option<usize>,
    repair: &str,
    search_start: &str,
    prefer_entered: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let (x, y, w) = start;
    let repair = Repair::from_name(repair).ok_or_else(|| {
        PyValueError::new_err(format!(
            "repair must be 'backtrack' or 'in-place', got {repair:?}"
        ))
    })?;
    let start_rule = SearchStart::from_name(search_start).ok_or_else(|| {
        PyValueError::new_err(format!(
            "search_start must be 'straight' or 'aimed', got {search_start:?}"
        ))
    })?;
    let bar_contact = BarContact::from_name(bar_contact).ok_or_else(|| {
        PyValueError::new_err(format!(
            "bar_contact must be 'reject' or 'score', got {bar_contact:?}"
        ))
    })?;
    if ![x, y, w].iter().all(|v| v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "start must be finite, found ({x}, {y}, {w})"
        )));
    }
    let defaults = PlanConfig::default();
    let mut cfg = PlanConfig {
        method: method_of(method)?,
        seed,
        retries: retries.unwrap_or(defaults.retries),
        gate_retries: gate_retries.unwrap_or(defaults.gate_retries),
        repair,
        start: start_rule,
        bar_contact,
        prefer_entered,
        ..defaults
    };
    cfg.cem.record_samples = mcap.is_some();
    let lv = &level.inner;
    let lib = &skills.inner;
    let r = detached_sim(py, || {
        let world = World::new(lv.clone());
        let r = sim_plan(&world, Needle { x, y, w }, lib, &cfg)?;
        if let Some(p) = &mcap {
            skillplan_sim::record::needle::save_plan(p, lv, &r)?;
        }
        Ok(r)
    })?;
    let d = PyDict::new(py);
    d.set_item(
        "outcome",
        json_to_py(py, &serde_json::to_value(&r.outcome).map_err(ser_err)?)?,
    )?;
    d.set_item("trial", trial_to_py(py, &r.trial)?)?;
    d.set_item("labels", &r.labels)?;
    d.set_item(
        "actions",
        json_to_py(py, &serde_json::to_value(&r.actions).map_err(ser_err)?)?,
    )?;
    d.set_item("failure", &r.failure)?;
    d.set_item("attempts", r.attempts)?;
    d.set_item(
        "tries",
        json_to_py(py, &serde_json::to_value(&r.tries).map_err(ser_err)?)?,
    )?;
    Ok(d)
}

/// Registers this module's functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(needle_actions, m)?)?;
    m.add_function(wrap_pyfunction!(needle_feature_names, m)?)?;
    m.add_function(wrap_pyfunction!(needle_chain, m)?)?;
    m.add_function(wrap_pyfunction!(needle_segment, m)?)?;
    m.add_function(wrap_pyfunction!(needle_features, m)?)?;
    m.add_function(wrap_pyfunction!(needle_load_demonstrations, m)?)?;
    m.add_function(wrap_pyfunction!(needle_builtin_demonstrations, m)?)?;
    m.add("NEEDLE_BUILTIN_LEVELS", BUILTIN_LEVELS)?;
    m.add("NEEDLE_BUILTIN_TRIALS_PER_LEVEL", BUILTIN_TRIALS_PER_LEVEL)?;
    m.add_function(wrap_pyfunction!(needle_learn, m)?)?;
    m.add_function(wrap_pyfunction!(needle_check_library, m)?)?;
    m.add_function(wrap_pyfunction!(needle_plan, m)?)?;
    Ok(())
}
