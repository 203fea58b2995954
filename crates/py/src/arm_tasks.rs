//! The arm tasks (assembly, workshop) as thin wrappers of [`skillplan_sim::arm::skills`] and
//! [`skillplan_sim::arm::plan`]: seeded demonstrations, learning a skill library from them,
//! and one trial of a task on a seeded novel placement.
//!
//! Demonstrations stay native ([`PyArmDemonstrations`], frozen) so that learning and the
//! per-skill errors (against the demonstrated skill ends) use them as they are; `data()`
//! gives them as plain data. Everything heavy (demonstrating, learning, planning and the
//! rapier run) releases the GIL. A trial is a plain `dict`:
//! `{"task", "seed", "success", "collisions", "knocked_over", "plan_seconds", "dt", "skills":
//! [{"name", "planned", "success", "position_error", "angle_error", "plan_seconds", "costs",
//! "rejected", "steps", "failure"}]}`, errors in metres and radians (`None` when the skill was
//! not planned); with `distances=True` each skill also has `"distance"`, the grasp frame's
//! distance (m) to the skill's frame object at each of its steps (against the object's pose
//! where the skill started: a skill's frame object rests while the skill runs).

use std::sync::{Arc, OnceLock};

use nalgebra::Isometry3;
use numpy::ndarray::{Array1, Array2, Array3, Array4};
use numpy::{IntoPyArray, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use skillplan_sim::arm::collision::RobotCollider;
use skillplan_sim::arm::execute::{ExecuteConfig, Gripper};
use skillplan_sim::arm::plan::{
    ArmState, PlanConfig, SearchStart, TaskConfig, TaskRun, default_start, plan_skill, run_task,
    skill_done, start_state as task_start,
};
use skillplan_sim::arm::scene::Workcell;
use skillplan_sim::arm::skills::{
    DemoConfig, Demonstration, LearnConfig, Task, WorldState, demonstrations, learn, segment,
    task_kinds,
};
use skillplan_sim::arm::{Robot, fk_link};

use crate::arm::{PyScene, homogeneous, pose_from_py, pose_from_view};
use crate::errors::detached_sim;
use crate::skill::PySkillLibrary;

pub(crate) fn task_of(name: &str) -> PyResult<Task> {
    Task::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "unknown task {name:?}: expected 'assembly' or 'workshop'"
        ))
    })
}

/// Seeded demonstrations of one task, with the task's robot (immutable).
#[pyclass(module = "skillplan._native", name = "NativeArmDemonstrations", frozen)]
pub(crate) struct PyArmDemonstrations {
    task: Task,
    seed: u64,
    robot: Arc<Robot>,
    collider: OnceLock<Arc<RobotCollider>>,
    learned: OnceLock<SearchStart>,
    pub(crate) demos: Arc<Vec<Demonstration>>,
}

impl PyArmDemonstrations {
    /// The search start named `start` (`hint`, `learned` from these demonstrations, `broad`).
    fn search_start(&self, py: Python<'_>, start: &str) -> PyResult<SearchStart> {
        match start {
            "hint" => Ok(SearchStart::Hint),
            "broad" => Ok(SearchStart::Broad {
                position: 0.15,
                angle: 0.5,
            }),
            "learned" => {
                if let Some(l) = self.learned.get() {
                    return Ok(l.clone());
                }
                let demos = self.demos.clone();
                let task = self.task;
                let l = detached_sim(py, || {
                    SearchStart::learned_from(task, &demos, LearnConfig::default().min_len)
                })?;
                Ok(self.learned.get_or_init(|| l).clone())
            }
            other => Err(PyValueError::new_err(format!(
                "search_start must be 'learned', 'hint' or 'broad', got {other:?}"
            ))),
        }
    }

    fn collider(&self, py: Python<'_>) -> PyResult<Arc<RobotCollider>> {
        if let Some(c) = self.collider.get() {
            return Ok(c.clone());
        }
        let robot = self.robot.clone();
        let c = Arc::new(detached_sim(py, || RobotCollider::new(&robot))?);
        Ok(self.collider.get_or_init(|| c).clone())
    }
}

#[pymethods]
impl PyArmDemonstrations {
    /// `n` demonstrations of `task` (`"assembly"` or `"workshop"`) from `seed` (GIL
    /// released).
    #[new]
    fn new(py: Python<'_>, task: &str, n: usize, seed: u64) -> PyResult<Self> {
        let task = task_of(task)?;
        if n == 0 {
            return Err(PyValueError::new_err("n must be at least 1"));
        }
        let (robot, demos) = detached_sim(py, || {
            let robot = task.robot()?;
            let demos = demonstrations(task, &robot, n, seed, &DemoConfig::default())?;
            Ok((robot, demos))
        })?;
        Ok(Self {
            task,
            seed,
            robot: Arc::new(robot),
            collider: OnceLock::new(),
            learned: OnceLock::new(),
            demos: Arc::new(demos),
        })
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> &'static str {
        Task::name(self.task)
    }

    /// The seed they were drawn from.
    #[getter]
    fn seed(&self) -> u64 {
        self.seed
    }

    fn __len__(&self) -> usize {
        self.demos.len()
    }

    /// The demonstrations as plain data: per demonstration a dict `{"index", "attempts",
    /// "time" (n,), "q" (n, dof), "ee" (n, 4, 4), "gripper" (n,) bool (closed), "objects"
    /// (n, n_objects, 4, 4), "object_kinds", "segments": [{"name", "start", "end"}]}`.
    fn data<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let min_len = LearnConfig::default().min_len;
        let out = PyList::empty(py);
        for (i, d) in self.demos.iter().enumerate() {
            let n = d.steps.len();
            let dof = self.robot.dof();
            let n_obj = d.cell.objects.len();
            let mut q = Vec::with_capacity(n * dof);
            let mut ee = Vec::with_capacity(n * 16);
            let mut objects = Vec::with_capacity(n * n_obj * 16);
            for s in &d.steps {
                q.extend_from_slice(&s.q);
                ee.extend_from_slice(&homogeneous(&s.ee));
                for o in &s.objects {
                    objects.extend_from_slice(&homogeneous(o));
                }
            }
            let n_obj_steps = d.steps.first().map_or(0, |s| s.objects.len());
            let dict = PyDict::new(py);
            dict.set_item("index", i)?;
            dict.set_item("attempts", d.attempts)?;
            dict.set_item(
                "time",
                Array1::from_iter(d.steps.iter().map(|s| s.time)).into_pyarray(py),
            )?;
            dict.set_item(
                "q",
                Array2::from_shape_vec((n, dof), q)
                    .map_err(|e| PyValueError::new_err(e.to_string()))?
                    .into_pyarray(py),
            )?;
            dict.set_item(
                "ee",
                Array3::from_shape_vec((n, 4, 4), ee)
                    .map_err(|e| PyValueError::new_err(e.to_string()))?
                    .into_pyarray(py),
            )?;
            dict.set_item(
                "gripper",
                Array1::from_iter(d.steps.iter().map(|s| s.gripper == Gripper::Close))
                    .into_pyarray(py),
            )?;
            dict.set_item(
                "objects",
                Array4::from_shape_vec((n, n_obj_steps, 4, 4), objects)
                    .map_err(|e| PyValueError::new_err(e.to_string()))?
                    .into_pyarray(py),
            )?;
            let kinds: Vec<String> = d
                .cell
                .objects
                .iter()
                .map(|o| o.kind.name().to_string())
                .collect();
            dict.set_item("object_kinds", kinds)?;
            let segs = PyList::empty(py);
            for s in segment(d, min_len).map_err(crate::errors::sim_to_py)? {
                let sd = PyDict::new(py);
                sd.set_item("name", s.skill.name())?;
                sd.set_item("start", s.start)?;
                sd.set_item("end", s.end)?;
                segs.append(sd)?;
            }
            dict.set_item("segments", segs)?;
            out.append(dict)?;
        }
        Ok(out)
    }

    /// One skill model per skill of the task, EM seeded by `seed` (GIL released).
    fn learn(&self, py: Python<'_>, seed: u64) -> PyResult<PySkillLibrary> {
        let demos = self.demos.clone();
        let cfg = LearnConfig {
            seed,
            ..LearnConfig::default()
        };
        detached_sim(py, || learn(&demos, &cfg)).map(|inner| PySkillLibrary { inner })
    }

    /// One trial: the task's skills planned one after the other with `library` on the
    /// novel placement of `seed` (or on `scene`), the whole trajectory run in rapier; errors
    /// against these demonstrations' skill ends (GIL released). See the module doc for the
    /// dict. `n_samples`, `n_iter`, `alpha`, `beta` and `plan_seed` change the planner;
    /// `retries` re-plans a skill whose plan does not do its job up to that many times;
    /// `mcap` writes the run there as an MCAP log (`record::arm::save_run`, with the
    /// planner's samples; rapier's object trace and the samples are kept for it, which
    /// changes nothing of the run).
    #[pyo3(signature = (library, seed, *, scene=None, distances=false, n_samples=None,
        n_iter=None, alpha=None, beta=None, plan_seed=0, mcap=None, retries=0,
        search_start="learned", effects=true))]
    fn run_task<'py>(
        &self,
        py: Python<'py>,
        library: &PySkillLibrary,
        seed: u64,
        scene: Option<PyRef<'py, PyScene>>,
        distances: bool,
        n_samples: Option<usize>,
        n_iter: Option<usize>,
        alpha: Option<f64>,
        beta: Option<f64>,
        plan_seed: u64,
        mcap: Option<std::path::PathBuf>,
        retries: usize,
        search_start: &str,
        effects: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let collider = self.collider(py)?;
        let robot = self.robot.clone();
        let demos = self.demos.clone();
        let lib = library.inner.clone();
        let task = self.task;
        let mut plan = plan_config(n_samples, n_iter, alpha, beta, plan_seed)?;
        plan.start = self.search_start(py, search_start)?;
        plan.effects = effects;
        // The log carries every sample of every iteration (recording changes no draw).
        plan.cem.record_samples = mcap.is_some();
        let dt = plan.dt;
        let given = scene.map(|s| task_cell(task, &s.cell)).transpose()?;
        let (run, dist) = detached_sim(py, || {
            let cfg = TaskConfig {
                plan,
                execute: ExecuteConfig {
                    trace: mcap.is_some(),
                    ..ExecuteConfig::default()
                },
                retries,
                ..TaskConfig::from_demos(&demos, &LearnConfig::default())?
            };
            let cell = match given {
                Some(c) => c,
                None => task.random_cell(seed)?,
            };
            let run = run_task(task, &robot, &collider, &cell, &lib, &cfg)?;
            if let Some(path) = &mcap {
                skillplan_sim::record::arm::save_run(path, &robot, &cell, &run)?;
            }
            let dist = if distances {
                Some(skill_distances(&robot, &cell, &run)?)
            } else {
                None
            };
            Ok((run, dist))
        })?;
        let out = PyDict::new(py);
        out.set_item("task", Task::name(task))?;
        out.set_item("seed", seed)?;
        out.set_item("success", run.success)?;
        out.set_item("collisions", run.collisions)?;
        out.set_item("knocked_over", run.knocked_over)?;
        out.set_item("plan_seconds", run.planning_time.as_secs_f64())?;
        out.set_item("dt", dt)?;
        let skills = PyList::empty(py);
        for (k, s) in run.skills.iter().enumerate() {
            let d = PyDict::new(py);
            d.set_item("name", s.skill.name())?;
            d.set_item("planned", s.planned)?;
            d.set_item("success", s.success)?;
            d.set_item("position_error", s.position_error)?;
            d.set_item("angle_error", s.angle_error)?;
            d.set_item("plan_seconds", s.planning_time.as_secs_f64())?;
            d.set_item("costs", s.costs.clone())?;
            d.set_item("rejected", s.rejected.clone())?;
            d.set_item("steps", s.steps)?;
            d.set_item("failure", s.failure.clone())?;
            if let Some(dist) = &dist {
                d.set_item("distance", dist.get(k).cloned().unwrap_or_default())?;
            }
            skills.append(d)?;
        }
        out.set_item("skills", skills)?;
        Ok(out)
    }

    /// One skill planned with `library` (the next skill's model as goal unless `goal` is
    /// false) from `start` (the `end` of a previous plan: `(q, gripper_closed, objects,
    /// grasp, mated, jaw)`), or from the task's start pose with the gripper open, on the
    /// placement of `seed` (or `scene`). Not executed in rapier. GIL released. Returns
    /// `{"name", "goal", "success", "plan_seconds", "costs", "rejected", "dt", "q" (n, dof),
    /// "gripper" (n,) bool, "ee" (n, 4, 4), "objects" (n, n_objects, 4, 4), "end"}`, where
    /// `end` is the start tuple of the next skill.
    #[pyo3(signature = (library, skill, seed, *, scene=None, start=None, goal=true,
        n_samples=None, n_iter=None, alpha=None, beta=None, plan_seed=0,
        search_start="learned", effects=true))]
    fn plan_skill<'py>(
        &self,
        py: Python<'py>,
        library: &PySkillLibrary,
        skill: &str,
        seed: u64,
        scene: Option<PyRef<'py, PyScene>>,
        start: Option<StartArgs<'py>>,
        goal: bool,
        n_samples: Option<usize>,
        n_iter: Option<usize>,
        alpha: Option<f64>,
        beta: Option<f64>,
        plan_seed: u64,
        search_start: &str,
        effects: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let task = self.task;
        let skills = task.skills();
        let k = skills
            .iter()
            .position(|s| s.name() == skill)
            .ok_or_else(|| {
                PyValueError::new_err(format!(
                    "skill {skill:?} is not one of {}'s skills {:?}",
                    Task::name(task),
                    skills.iter().map(|s| s.name()).collect::<Vec<_>>()
                ))
            })?;
        let arm_skill = skills[k];
        let goal_skill = if goal {
            skills.get(k + 1).copied()
        } else {
            None
        };
        let mut pc = plan_config(n_samples, n_iter, alpha, beta, plan_seed)?;
        pc.start = self.search_start(py, search_start)?;
        pc.effects = effects;
        pc.cem.action_index = k as u64;
        let cell = match scene {
            Some(s) => task_cell(task, &s.cell)?,
            None => task.random_cell(seed).map_err(crate::errors::sim_to_py)?,
        };
        let robot = self.robot.clone();
        let start_state = match start {
            Some(a) => Some(a.state(&robot, &cell)?),
            None => None,
        };
        let collider = self.collider(py)?;
        let lib = library.inner.clone();
        let dof = robot.dof();
        let t = std::time::Instant::now();
        let (plan, success) = detached_sim(py, || {
            let state = match start_state {
                Some(s) => s,
                None => task_start(&robot, task, &cell, &default_start(task))?,
            };
            let plan = plan_skill(
                &robot, &collider, task, &cell, &lib, arm_skill, goal_skill, &state, &pc,
            )?;
            let r = &plan.rollout;
            let ee = r.ee[r.steps() - 1];
            let success = skill_done(task, &robot, &cell, arm_skill, &r.end, &ee)?;
            Ok((plan, success))
        })?;
        let seconds = t.elapsed().as_secs_f64();
        let r = &plan.rollout;
        let n = r.steps();
        let n_obj = cell.objects.len();
        let out = PyDict::new(py);
        out.set_item("name", arm_skill.name())?;
        out.set_item("goal", goal_skill.map(|g| g.name()))?;
        out.set_item("success", success)?;
        out.set_item("plan_seconds", seconds)?;
        out.set_item("costs", plan.cem.costs())?;
        out.set_item("rejected", plan.cem.rejected.clone())?;
        out.set_item("dt", pc.dt)?;
        out.set_item("q", array2(py, n, dof, r.q.clone())?)?;
        out.set_item(
            "gripper",
            Array1::from_iter(r.gripper.iter().map(|g| *g == Gripper::Close)).into_pyarray(py),
        )?;
        let ee: Vec<f64> = r.ee.iter().flat_map(homogeneous).collect();
        out.set_item("ee", array3(py, n, ee)?)?;
        let objects: Vec<f64> = r.objects.iter().flatten().flat_map(homogeneous).collect();
        out.set_item(
            "objects",
            Array4::from_shape_vec((n, n_obj, 4, 4), objects)
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py),
        )?;
        out.set_item("end", end_tuple(py, &r.end)?)?;
        Ok(out)
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeArmDemonstrations(task={:?}, n={}, seed={})",
            Task::name(self.task),
            self.demos.len(),
            self.seed
        )
    }
}

/// Per skill, the grasp frame's distance to the skill's frame object at each of its steps:
/// FK of the trajectory against the object's pose where the skill started (the replica's
/// state the previous skill left, the workcell's for the first); a skill's frame object is
/// never the one it carries, so it rests while the skill runs.
fn skill_distances(
    robot: &Robot,
    cell: &Workcell,
    run: &TaskRun,
) -> skillplan_sim::Result<Vec<Vec<f64>>> {
    let dof = robot.dof();
    let grasp = robot.link_index("grasp_link")?;
    let n_rows = run.q.len() / dof.max(1);
    let mut out = Vec::with_capacity(run.skills.len());
    let mut row = 1usize;
    let mut objects: Vec<Isometry3<f64>> = cell.objects.iter().map(|o| o.pose).collect();
    for s in &run.skills {
        let obj = s.skill.frame_object();
        let mut d = Vec::with_capacity(s.steps);
        if let Some(p) = objects.get(obj) {
            for i in row..(row + s.steps).min(n_rows) {
                let ee = fk_link(robot, &run.q[i * dof..(i + 1) * dof], grasp)?;
                d.push((ee.translation.vector - p.translation.vector).norm());
            }
        }
        row += s.steps;
        if let Some((state, _)) = &s.end {
            objects.clone_from(&state.world.objects);
        }
        out.push(d);
    }
    Ok(out)
}

/// The planner with the caller's changes, each checked.
pub(crate) fn plan_config(
    n_samples: Option<usize>,
    n_iter: Option<usize>,
    alpha: Option<f64>,
    beta: Option<f64>,
    seed: u64,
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
    pc.cem.seed = seed;
    Ok(pc)
}

/// A caller's scene as the task's cell: its first two objects must be the task's.
fn task_cell(task: Task, cell: &Workcell) -> PyResult<Workcell> {
    let want = task_kinds(task);
    let got: Vec<_> = cell.objects.iter().map(|o| o.kind).collect();
    if got.len() < 2 || got[..2] != want {
        return Err(PyValueError::new_err(format!(
            "scene: {} needs a {:?} and a {:?} as its first two objects, got {got:?}",
            Task::name(task),
            want[0],
            want[1]
        )));
    }
    Ok(cell.clone())
}

fn array2(py: Python<'_>, n: usize, m: usize, v: Vec<f64>) -> PyResult<Bound<'_, PyAny>> {
    Ok(Array2::from_shape_vec((n, m), v)
        .map_err(|e| PyValueError::new_err(e.to_string()))?
        .into_pyarray(py)
        .into_any())
}

fn array3(py: Python<'_>, n: usize, v: Vec<f64>) -> PyResult<Bound<'_, PyAny>> {
    Ok(Array3::from_shape_vec((n, 4, 4), v)
        .map_err(|e| PyValueError::new_err(e.to_string()))?
        .into_pyarray(py)
        .into_any())
}

/// A skill's start as Python gives it back: `(q, gripper_closed, objects (n, 4, 4), grasp
/// (4, 4) or None, mated, jaw)`.
#[derive(FromPyObject)]
struct StartArgs<'py>(
    Vec<f64>,
    bool,
    PyReadonlyArray3<'py, f64>,
    Option<PyReadonlyArray2<'py, f64>>,
    bool,
    f64,
);

impl StartArgs<'_> {
    fn state(&self, robot: &Robot, cell: &Workcell) -> PyResult<ArmState> {
        let StartArgs(q, closed, objects, grasp, mated, jaw) = self;
        if q.len() != robot.dof() || q.iter().any(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "start: q must be {} finite joint values, got {}",
                robot.dof(),
                q.len()
            )));
        }
        let o = objects.as_array();
        if o.shape() != [cell.objects.len(), 4, 4] {
            return Err(PyValueError::new_err(format!(
                "start: objects must have shape ({}, 4, 4), got {:?}",
                cell.objects.len(),
                o.shape()
            )));
        }
        let mut poses = Vec::with_capacity(cell.objects.len());
        for i in 0..cell.objects.len() {
            poses.push(pose_from_view(
                o.index_axis(numpy::ndarray::Axis(0), i),
                &format!("start: objects[{i}]"),
            )?);
        }
        let grasp = grasp
            .as_ref()
            .map(|g| pose_from_py(g, "start: grasp"))
            .transpose()?;
        if !jaw.is_finite() {
            return Err(PyValueError::new_err(format!(
                "start: jaw must be finite, got {jaw}"
            )));
        }
        Ok(ArmState {
            q: q.clone(),
            gripper: if *closed {
                Gripper::Close
            } else {
                Gripper::Open
            },
            world: WorldState {
                objects: poses,
                grasp,
                mated: *mated,
                jaw: *jaw,
            },
        })
    }
}

fn end_tuple<'py>(py: Python<'py>, end: &ArmState) -> PyResult<Bound<'py, PyAny>> {
    let n = end.world.objects.len();
    let objects: Vec<f64> = end.world.objects.iter().flat_map(homogeneous).collect();
    let objects = array3(py, n, objects)?;
    let grasp = match &end.world.grasp {
        Some(g) => Some(
            Array2::from_shape_vec((4, 4), homogeneous(g).to_vec())
                .map_err(|e| PyValueError::new_err(e.to_string()))?
                .into_pyarray(py),
        ),
        None => None,
    };
    Ok((
        end.q.clone(),
        end.gripper == Gripper::Close,
        objects,
        grasp,
        end.world.mated,
        end.world.jaw,
    )
        .into_pyobject(py)?
        .into_any())
}

/// The skills of `task`, in order.
#[pyfunction]
fn arm_task_skills(task: &str) -> PyResult<Vec<&'static str>> {
    Ok(task_of(task)?.skills().iter().map(|s| s.name()).collect())
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyArmDemonstrations>()?;
    m.add_function(wrap_pyfunction!(arm_task_skills, m)?)?;
    Ok(())
}
