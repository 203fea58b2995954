//! Recordings of a task spec ([`skillplan_sim::arm::world::Recording`]): from arrays, from
//! an MCAP log as ROS 2 records it ([`skillplan_sim::record::ros`]), written in that
//! layout, and learned from ([`skillplan_sim::arm::world::learn`]). Conversions only.
//!
//! Arrays: `time` `(n,)`, `q` `(n, dof)`, `gripper` `(n,)` bool (closed), `objects`
//! `(n, n_objects, 4, 4)` homogeneous transforms in the base frame.

use std::path::PathBuf;
use std::sync::Arc;

use numpy::ndarray::{Array1, Array2, Array3, Array4, s};
use numpy::prelude::*;
use numpy::{Ix1, Ix2, Ix3, Ix4};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use skillplan_sim::arm::execute::Gripper;
use skillplan_sim::arm::world::{
    LearnConfig, PlanConfig, Recording, SearchStart, TaskModel, learn, learn_starts,
};
use skillplan_sim::record::ros::{self, RosWriteOptions};

use crate::arm::{homogeneous, object_names, pose_from_view};
use crate::arm_spec::PyTaskSpec;
use crate::arrays;
use crate::errors::{detached_sim, sim_to_py};
use crate::skill::PySkillLibrary;

/// A recording with the compiled task it belongs to.
#[pyclass(module = "skillplan._native", name = "NativeRecording", frozen)]
#[derive(Debug)]
pub(crate) struct PyRecording {
    model: Arc<TaskModel>,
    rec: Recording,
}

pub(crate) fn compile(spec: &PyTaskSpec) -> PyResult<Arc<TaskModel>> {
    TaskModel::new(spec.spec.clone())
        .map(Arc::new)
        .map_err(sim_to_py)
}

fn shape_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("internal shape error: {e}"))
}

#[pymethods]
impl PyRecording {
    /// [`Recording::from_arrays`] (GIL released for the inference).
    #[staticmethod]
    #[pyo3(signature = (task, time, q, gripper, objects, labels=None))]
    fn from_arrays(
        py: Python<'_>,
        task: &PyTaskSpec,
        time: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        gripper: Vec<bool>,
        objects: &Bound<'_, PyAny>,
        labels: Option<Vec<String>>,
    ) -> PyResult<Self> {
        // The simulator checks the values and the lengths, naming the field and the step.
        let time = arrays::f64_array::<Ix1>(time, "time")?;
        let q = arrays::f64_array::<Ix2>(q, "q")?;
        let objects = arrays::f64_array::<Ix4>(objects, "objects")?;
        let model = compile(task)?;
        if objects.shape()[1] != model.objects().len() {
            return Err(PyValueError::new_err(format!(
                "objects must have shape (n, {}, 4, 4) (objects {}), got {:?}",
                model.objects().len(),
                object_names(&model),
                objects.shape()
            )));
        }
        let time = time.as_array().to_vec();
        let q: Vec<f64> = arrays::slice(&q, "q")?.to_vec();
        let gripper: Vec<Gripper> = gripper
            .into_iter()
            .map(|c| if c { Gripper::Close } else { Gripper::Open })
            .collect();
        let v = objects.as_array();
        let (n, m) = (v.shape()[0], v.shape()[1]);
        let mut poses = Vec::with_capacity(n * m);
        for i in 0..n {
            for o in 0..m {
                poses.push(pose_from_view(
                    v.slice(s![i, o, .., ..]),
                    &format!("objects[{i}, {o}]"),
                )?);
            }
        }
        let mdl = model.clone();
        let rec = detached_sim(py, move || {
            Recording::from_arrays(&mdl, &time, &q, &gripper, &poses, labels)
        })?;
        Ok(PyRecording { model, rec })
    }

    /// [`ros::read_recording`] (GIL released), with the user's `labels` if given.
    #[staticmethod]
    #[pyo3(signature = (task, path, labels=None))]
    fn from_mcap(
        py: Python<'_>,
        task: &PyTaskSpec,
        path: PathBuf,
        labels: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let model = compile(task)?;
        let mdl = model.clone();
        let rec = detached_sim(py, move || {
            let rec = ros::read_recording(&mdl, &path)?;
            match labels {
                Some(l) => rec.with_labels(&mdl, l),
                None => Ok(rec),
            }
        })?;
        Ok(PyRecording { model, rec })
    }

    /// [`ros::save_recording`] (GIL released).
    #[pyo3(signature = (path, gripper_command=true, robot_links=true))]
    fn to_mcap(
        &self,
        py: Python<'_>,
        path: PathBuf,
        gripper_command: bool,
        robot_links: bool,
    ) -> PyResult<()> {
        let opts = RosWriteOptions {
            gripper_command,
            robot_links,
            ..RosWriteOptions::default()
        };
        detached_sim(py, || {
            ros::save_recording(&path, &self.model, &self.rec, &opts)
        })
    }

    /// The task's spec.
    #[getter]
    fn task(&self) -> PyTaskSpec {
        PyTaskSpec {
            spec: self.model.spec().clone(),
        }
    }

    fn __len__(&self) -> usize {
        self.rec.len()
    }

    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        Array1::from(self.rec.time.clone())
            .into_pyarray(py)
            .into_any()
    }

    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let dof = self.model.robot().dof();
        let flat: Vec<f64> = self.rec.q.iter().flatten().copied().collect();
        Ok(Array2::from_shape_vec((self.rec.len(), dof), flat)
            .map_err(shape_err)?
            .into_pyarray(py)
            .into_any())
    }

    #[getter]
    fn gripper<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let v: Vec<bool> = self
            .rec
            .gripper
            .iter()
            .map(|g| *g == Gripper::Close)
            .collect();
        Array1::from(v).into_pyarray(py).into_any()
    }

    #[getter]
    fn ee<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = self.rec.ee.iter().flat_map(homogeneous).collect();
        Ok(Array3::from_shape_vec((self.rec.len(), 4, 4), flat)
            .map_err(shape_err)?
            .into_pyarray(py)
            .into_any())
    }

    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let m = self.model.objects().len();
        let flat: Vec<f64> = self
            .rec
            .objects
            .iter()
            .flatten()
            .flat_map(homogeneous)
            .collect();
        Ok(Array4::from_shape_vec((self.rec.len(), m, 4, 4), flat)
            .map_err(shape_err)?
            .into_pyarray(py)
            .into_any())
    }

    /// The held object's index per step, -1 when none.
    #[getter]
    fn held<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        let v: Vec<i64> = self
            .rec
            .held
            .iter()
            .map(|h| h.map_or(-1, |(o, _)| o as i64))
            .collect();
        Array1::from(v).into_pyarray(py).into_any()
    }

    /// The held object's pose in the end frame per step, `(n, 4, 4)`, NaN when none.
    #[getter]
    fn held_pose<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let flat: Vec<f64> = self
            .rec
            .held
            .iter()
            .flat_map(|h| h.map_or([f64::NAN; 16], |(_, p)| homogeneous(&p)))
            .collect();
        Ok(Array3::from_shape_vec((self.rec.len(), 4, 4), flat)
            .map_err(shape_err)?
            .into_pyarray(py)
            .into_any())
    }

    /// The mated `(male, female)` object index pairs per step.
    #[getter]
    fn mated(&self) -> Vec<Vec<(usize, usize)>> {
        self.rec.mates.clone()
    }

    #[getter]
    fn labels(&self) -> Option<Vec<String>> {
        self.rec.labels.clone()
    }

    /// `[(skill, start, end)]` ([`Recording::segments`]).
    fn segments(&self, min_len: usize) -> PyResult<Vec<(String, usize, usize)>> {
        self.rec.segments(&self.model, min_len).map_err(sim_to_py)
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeRecording({:?}, {} steps)",
            self.model.spec().name,
            self.rec.len()
        )
    }
}

/// [`learn`] of `task` from `recordings` (GIL released): EM seeded by `seed`, `n_components`
/// per skill, segments shorter than `min_len` dropped. Errors: a recording of another task.
#[pyfunction]
#[pyo3(signature = (task, recordings, seed=0, n_components=3, min_len=3))]
fn learn_recordings(
    py: Python<'_>,
    task: &PyTaskSpec,
    recordings: &Bound<'_, PyList>,
    seed: u64,
    n_components: usize,
    min_len: usize,
) -> PyResult<PySkillLibrary> {
    let model = compile(task)?;
    let recs = recordings_of(&model, recordings)?;
    let cfg = LearnConfig {
        seed,
        n_components,
        min_len,
        ..LearnConfig::default()
    };
    detached_sim(py, || learn(&model, &recs, &cfg)).map(|inner| PySkillLibrary { inner })
}

/// The recordings of `task` in a Python list, checked to be of that task.
fn recordings_of(model: &TaskModel, recordings: &Bound<'_, PyList>) -> PyResult<Vec<Recording>> {
    let mut recs = Vec::with_capacity(recordings.len());
    for (i, r) in recordings.iter().enumerate() {
        let r = r
            .cast::<PyRecording>()
            .map_err(|_| PyValueError::new_err(format!("recordings[{i}] is not a Recording")))?;
        let r = r.get();
        if r.model.spec() != model.spec() {
            return Err(PyValueError::new_err(format!(
                "recordings[{i}] is a recording of task '{}', not of '{}'",
                r.model.spec().name,
                model.spec().name
            )));
        }
        recs.push(r.rec.clone());
    }
    if recs.is_empty() {
        return Err(PyValueError::new_err("recordings: none given"));
    }
    Ok(recs)
}

/// [`plan_chain`](skillplan_sim::arm::world::plan::plan_chain): `task`'s chain planned on
/// the random scene of `seed` with `library`, each skill's search started where the skill's
/// segments of `recordings` ended (GIL released). Not executed in the physics. Returns
/// `{"task", "seed", "completed", "failure", "skills": [{"name", "goal", "costs", "q" (n, dof),
/// "gripper" (n,) bool, "ee" (n, 4, 4), "held", "done"}]}`.
#[pyfunction]
#[pyo3(signature = (task, library, recordings, seed, *, scene=None, n_samples=None,
    n_iter=None, alpha=None, beta=None, plan_seed=0, effects=true, start="learned"))]
#[allow(clippy::too_many_arguments)]
fn plan_task<'py>(
    py: Python<'py>,
    task: &PyTaskSpec,
    library: &PySkillLibrary,
    recordings: &Bound<'py, PyList>,
    seed: u64,
    scene: Option<&Bound<'py, PyAny>>,
    n_samples: Option<usize>,
    n_iter: Option<usize>,
    alpha: Option<f64>,
    beta: Option<f64>,
    plan_seed: u64,
    effects: bool,
    start: &str,
) -> PyResult<Bound<'py, PyDict>> {
    use skillplan_sim::arm::collision::RobotCollider;
    let model = compile(task)?;
    let recs = recordings_of(&model, recordings)?;
    let scene = scene_of(&model, scene)?;
    let cfg = plan_config(n_samples, n_iter, alpha, beta, plan_seed, effects, start)?;
    let lib = library.inner.clone();
    let run = detached_sim(py, || {
        let collider = RobotCollider::new(model.robot())?;
        let starts = learn_starts(&model, &recs, LearnConfig::default().min_len)?;
        let objects = match scene {
            Some(o) => o,
            None => model.random_scene(seed)?,
        };
        skillplan_sim::arm::world::plan::plan_chain(&model, &collider, &lib, &starts, objects, &cfg)
    })?;
    let out = PyDict::new(py);
    out.set_item("task", &model.spec().name)?;
    out.set_item("seed", seed)?;
    out.set_item("completed", run.completed())?;
    out.set_item(
        "failure",
        run.failure
            .as_ref()
            .map(|f| format!("{}: {}", f.action, f.error)),
    )?;
    let skills = PyList::empty(py);
    let dof = model.robot().dof();
    for a in &run.actions {
        let r = &a.rollout;
        let n = r.steps();
        let d = PyDict::new(py);
        d.set_item("name", &a.action)?;
        d.set_item("goal", a.goal.clone())?;
        d.set_item("costs", a.cem.costs())?;
        d.set_item(
            "q",
            Array2::from_shape_vec((n, dof), r.q.clone())
                .expect("steps x dof")
                .into_pyarray(py),
        )?;
        d.set_item(
            "gripper",
            r.gripper
                .iter()
                .map(|g| *g == Gripper::Close)
                .collect::<Vec<_>>(),
        )?;
        let flat: Vec<f64> = r.ee.iter().flat_map(homogeneous).collect();
        let ee = Array3::from_shape_vec((n, 4, 4), flat).expect("n x 4 x 4");
        d.set_item("ee", ee.into_pyarray(py))?;
        d.set_item(
            "held",
            r.world
                .held(n - 1)
                .map(|(h, _)| model.objects()[h].name.clone()),
        )?;
        let skill = model.skill(&a.action).map_err(sim_to_py)?;
        let done = skill
            .spec
            .done
            .clone()
            .unwrap_or(skill.spec.effects.clone());
        d.set_item("done", model.holds(&done, &r.view(n - 1)))?;
        skills.append(d)?;
    }
    out.set_item("skills", skills)?;
    Ok(out)
}

/// A caller's object poses `scene` `(n_objects, 4, 4)` for `model`'s task, checked, or
/// `None`.
fn scene_of(
    model: &TaskModel,
    scene: Option<&Bound<'_, PyAny>>,
) -> PyResult<Option<Vec<nalgebra::Isometry3<f64>>>> {
    let n_obj = model.objects().len();
    Ok(match scene {
        None => None,
        Some(a) => {
            let a = arrays::f64_array::<Ix3>(a, "scene")?;
            let a = a.as_array();
            if a.shape() != [n_obj, 4, 4] {
                return Err(PyValueError::new_err(format!(
                    "scene must be ({n_obj}, 4, 4) object poses (the task's objects: {}), got shape {:?}",
                    object_names(model),
                    a.shape()
                )));
            }
            Some(
                (0..n_obj)
                    .map(|i| pose_from_view(a.slice(s![i, .., ..]), &format!("scene[{i}]")))
                    .collect::<PyResult<Vec<_>>>()?,
            )
        }
    })
}

/// [`run_trial`](skillplan_sim::arm::world::run::run_trial): one trial of `task` on the
/// random scene of `seed` (or on `scene`, `(n_objects, 4, 4)`), each skill planned with
/// `library` from where the physics left the previous one, run in rapier (GIL released).
/// With `mcap`, the trial is written there ([`ros::save_trial`]: the recording, `/scene`, the
/// planner costs on `/planner/iteration`). Returns plain data; `skillplan.arm.run` makes it
/// typed.
#[pyfunction]
#[pyo3(signature = (task, library, recordings, seed, *, scene=None, n_samples=None,
    n_iter=None, alpha=None, beta=None, plan_seed=0, effects=true, retries=0,
    closed_loop=true, trace=false, start="learned", mcap=None))]
#[allow(clippy::too_many_arguments)]
fn run_trial<'py>(
    py: Python<'py>,
    task: &PyTaskSpec,
    library: &PySkillLibrary,
    recordings: &Bound<'py, PyList>,
    seed: u64,
    scene: Option<&Bound<'py, PyAny>>,
    n_samples: Option<usize>,
    n_iter: Option<usize>,
    alpha: Option<f64>,
    beta: Option<f64>,
    plan_seed: u64,
    effects: bool,
    retries: usize,
    closed_loop: bool,
    trace: bool,
    start: &str,
    mcap: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    use skillplan_sim::arm::collision::RobotCollider;
    use skillplan_sim::arm::world::run::{RunConfig, run_trial as sim_run_trial};
    let model = compile(task)?;
    let recs = recordings_of(&model, recordings)?;
    let n_obj = model.objects().len();
    let scene = scene_of(&model, scene)?;
    let mut cfg = RunConfig {
        plan: plan_config(n_samples, n_iter, alpha, beta, plan_seed, effects, start)?,
        retries,
        closed_loop,
        ..RunConfig::default()
    };
    cfg.execute.trace = trace || mcap.is_some();
    let lib = library.inner.clone();
    let run = detached_sim(py, || {
        let collider = RobotCollider::new(model.robot())?;
        let starts = learn_starts(&model, &recs, LearnConfig::default().min_len)?;
        let objects = match scene {
            Some(o) => o,
            None => model.random_scene(seed)?,
        };
        let run = sim_run_trial(&model, &collider, &lib, &starts, objects, &cfg)?;
        if let Some(path) = &mcap {
            ros::save_trial(path, &model, &run, &RosWriteOptions::default())?;
        }
        Ok(run)
    })?;
    let name = |i: usize| model.objects()[i].name.clone();
    let poses = |v: &[nalgebra::Isometry3<f64>]| {
        let flat: Vec<f64> = v.iter().flat_map(homogeneous).collect();
        Array3::from_shape_vec((v.len(), 4, 4), flat).expect("n x 4 x 4")
    };
    let out = PyDict::new(py);
    out.set_item("task", &run.task)?;
    out.set_item("seed", seed)?;
    out.set_item("success", run.success)?;
    out.set_item("task_done", run.task_done)?;
    out.set_item("collisions", run.collisions)?;
    out.set_item("knocked_over", run.knocked_over)?;
    out.set_item("failure", run.failure.clone())?;
    out.set_item("plan_seconds", run.planning_time.as_secs_f64())?;
    out.set_item("dt", run.dt)?;
    out.set_item("object_names", (0..n_obj).map(name).collect::<Vec<_>>())?;
    out.set_item("scene", poses(&run.scene).into_pyarray(py))?;
    out.set_item(
        "final_objects",
        poses(&run.report.final_poses).into_pyarray(py),
    )?;
    let n = run.gripper.len();
    let dof = model.robot().dof();
    out.set_item(
        "q",
        Array2::from_shape_vec((n, dof), run.q.clone())
            .expect("steps x dof")
            .into_pyarray(py),
    )?;
    out.set_item(
        "gripper",
        run.gripper
            .iter()
            .map(|g| *g == Gripper::Close)
            .collect::<Vec<_>>(),
    )?;
    out.set_item("ee", poses(&run.ee).into_pyarray(py))?;
    out.set_item("labels", run.labels.clone())?;
    out.set_item(
        "mated",
        run.report
            .mated
            .iter()
            .map(|&(a, b)| (name(a), name(b)))
            .collect::<Vec<_>>(),
    )?;
    out.set_item("held", run.report.grasped.map(name))?;
    if trace {
        // The start, then the physics' poses after every step.
        let mut rows = vec![run.scene.clone()];
        rows.extend(run.report.trace.iter().cloned());
        let flat: Vec<f64> = rows.iter().flatten().flat_map(homogeneous).collect();
        let a = Array4::from_shape_vec((rows.len(), n_obj, 4, 4), flat).expect("n x k x 4 x 4");
        out.set_item("objects", a.into_pyarray(py))?;
    }
    let skills = PyList::empty(py);
    for k in &run.skills {
        let d = PyDict::new(py);
        d.set_item("name", &k.name)?;
        d.set_item("goal", k.goal.clone())?;
        d.set_item("planned", k.planned)?;
        d.set_item("planned_done", k.planned_done)?;
        d.set_item("done", k.done)?;
        d.set_item("costs", k.costs.clone())?;
        d.set_item("rejected", k.rejected.clone())?;
        d.set_item("plan_seconds", k.planning_time.as_secs_f64())?;
        d.set_item("steps", k.steps)?;
        d.set_item("attempt", k.attempt)?;
        d.set_item("failure", k.failure.clone())?;
        skills.append(d)?;
    }
    out.set_item("skills", skills)?;
    Ok(out)
}

/// The planner with the caller's changes, each checked. `start`: `"learned"` (where the
/// demonstrations ended) or `"broad"` ([`SearchStart::BROAD`], the ablation).
fn plan_config(
    n_samples: Option<usize>,
    n_iter: Option<usize>,
    alpha: Option<f64>,
    beta: Option<f64>,
    seed: u64,
    effects: bool,
    start: &str,
) -> PyResult<PlanConfig> {
    let mut pc = PlanConfig::default();
    if let Some(n) = n_samples {
        if n < 2 {
            return Err(PyValueError::new_err(format!(
                "n_samples must be at least 2, got {n}"
            )));
        }
        pc.cem.n_samples = n;
    }
    if let Some(n) = n_iter {
        if n < 1 {
            return Err(PyValueError::new_err("n_iter must be at least 1, got 0"));
        }
        pc.cem.n_iter = n;
    }
    if let Some(a) = alpha {
        if !(a > 0.0 && a <= 1.0) {
            return Err(PyValueError::new_err(format!(
                "alpha must be in (0, 1], got {a}"
            )));
        }
        pc.cem.alpha = a;
    }
    if let Some(b) = beta {
        if !(b.is_finite() && b >= 0.0) {
            return Err(PyValueError::new_err(format!(
                "beta must be finite and >= 0, got {b}"
            )));
        }
        pc.cem.beta = b;
    }
    pc.start = match start {
        "learned" => SearchStart::Learned,
        "broad" => SearchStart::BROAD,
        other => {
            return Err(PyValueError::new_err(format!(
                "start must be 'learned' or 'broad', got {other:?}"
            )));
        }
    };
    pc.cem.seed = seed;
    pc.effects = effects;
    Ok(pc)
}

/// `n` scripted demonstrations of a shipped task (`assembly`, `workshop`) from `seed`, as
/// recordings of `task` (its spec), through the path a user's arrays take (GIL released).
#[pyfunction]
fn demonstration_recordings(
    py: Python<'_>,
    task: &PyTaskSpec,
    n: usize,
    seed: u64,
) -> PyResult<Vec<PyRecording>> {
    use skillplan_sim::arm::demo;
    let model = compile(task)?;
    let which = demo::Task::from_name(&model.spec().name).map_err(sim_to_py)?;
    let recs = detached_sim(py, || demo::recordings(which, &model, n, seed))?;
    Ok(recs
        .into_iter()
        .map(|rec| PyRecording {
            model: model.clone(),
            rec,
        })
        .collect())
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(demonstration_recordings, m)?)?;
    m.add_function(wrap_pyfunction!(run_trial, m)?)?;
    m.add_class::<PyRecording>()?;
    m.add_function(wrap_pyfunction!(learn_recordings, m)?)?;
    m.add_function(wrap_pyfunction!(plan_task, m)?)?;
    Ok(())
}
