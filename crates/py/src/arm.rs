//! Arm workcells: the robot model and its kinematics, collision checking against a task's
//! scene and rapier execution of a joint trajectory in it, as thin wrappers of
//! [`skillplan_sim::arm`].
//!
//! Conventions at this boundary:
//! - poses are `(4, 4)` homogeneous transforms (row-major numpy, base frame of the robot),
//!   FK of all links `(n_links, 4, 4)` in the model's topological link order;
//! - `q` is a C-contiguous float64 `(dof,)` array in the order of `q_names`; batches are
//!   `(m, dof)`, one configuration per row;
//! - a link is given by name (`str`) or by index (`int`);
//! - Jacobians are `(6, dof)`: linear velocity rows first, then angular, both in the base
//!   frame;
//! - `q` must be finite: a NaN or infinity is refused here with a `ValueError` naming the
//!   entry (the kinematics functions do not check it);
//! - array arguments are checked by [`crate::arrays::f64_array`]: float64 numpy arrays of
//!   the stated dimensions, C-contiguous (a strided `q` is refused, not copied), each error
//!   a `ValueError` naming the argument.
//!
//! Single FK / Jacobian calls keep the GIL (they take well under a microsecond, less than
//! releasing it costs); batches, IK, collision queries, building the collider and execution
//! release it. A panic (a bug) becomes `RuntimeError`.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use nalgebra::{Isometry3, Matrix3, Matrix6xX, Rotation3, Translation3, UnitQuaternion, Vector3};
use numpy::IntoPyArray;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::prelude::*;
use numpy::{Ix1, Ix2, Ix3, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use skillplan_sim::arm::collision::{Body, ClosestPair, RobotCollider, StaticScene};
use skillplan_sim::arm::execute::{ExecuteConfig, Gripper, Touched, execute_stage};
use skillplan_sim::arm::spec::SceneSpec;
use skillplan_sim::arm::world::TaskModel;
use skillplan_sim::arm::{
    IkConfig, IkSolution, IkSolver, Robot, fk_batch as sim_fk_batch, fk_link, fk_unchecked,
    ik as sim_ik, jacobian_at,
};

use crate::arm_spec::PyTaskSpec;
use crate::arrays;
use crate::errors::{detached_sim, guarded, sim_to_py};

fn shape_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("internal shape error: {e}"))
}

/// Runs `f` holding the GIL; a simulator error is mapped by [`sim_to_py`], a panic (a bug)
/// becomes `RuntimeError`.
fn guarded_sim<T>(f: impl FnOnce() -> skillplan_sim::Result<T>) -> PyResult<T> {
    guarded(|| Ok(f()))?.map_err(sim_to_py)
}

/// The start of `ik` and `ik_path`: `q0`, checked, or mid-range.
fn ik_start(robot: &Robot, q0: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<f64>> {
    Ok(match q0 {
        Some(q) => q_of(robot, q, "q0")?.as_array().to_vec(),
        None => robot.q_mid(),
    })
}

/// The IK settings from the keyword arguments of `ik` and `ik_path`, checked.
fn ik_config(
    max_iterations: Option<usize>,
    restarts: Option<usize>,
    position_tolerance: Option<f64>,
    angle_tolerance: Option<f64>,
    damping: Option<f64>,
    max_step: Option<f64>,
    null_space_gain: Option<f64>,
    point: Option<[f64; 3]>,
    seed: Option<u64>,
) -> PyResult<IkConfig> {
    let mut c = IkConfig::default();
    if let Some(v) = max_iterations {
        c.max_iterations = v;
    }
    if let Some(v) = restarts {
        c.restarts = v;
    }
    let positive = |v: Option<f64>, what: &str, strict: bool| -> PyResult<Option<f64>> {
        match v {
            Some(x) if !(x.is_finite() && (x > 0.0 || (!strict && x == 0.0))) => {
                Err(PyValueError::new_err(format!(
                    "{what} must be a finite number {} 0, got {x}",
                    if strict { ">" } else { ">=" }
                )))
            }
            _ => Ok(v),
        }
    };
    if let Some(v) = positive(position_tolerance, "position_tolerance", true)? {
        c.position_tolerance = v;
    }
    if let Some(v) = positive(angle_tolerance, "angle_tolerance", true)? {
        c.angle_tolerance = v;
    }
    if let Some(v) = positive(damping, "damping", true)? {
        c.damping = v;
    }
    if let Some(v) = positive(max_step, "max_step", true)? {
        c.max_step = v;
    }
    if let Some(v) = positive(null_space_gain, "null_space_gain", false)? {
        c.null_space_gain = v;
    }
    if let Some(p) = point {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "point must be finite, got {p:?}"
            )));
        }
        c.point = Vector3::from(p);
    }
    if let Some(s) = seed {
        c.seed = s;
    }
    Ok(c)
}

/// A link by name (`str`) or by index (`int`); a string is tried first, without building
/// an error on the way (this sits on the per-call path of FK and Jacobians).
fn link_of(robot: &Robot, link: &Bound<'_, PyAny>) -> PyResult<usize> {
    if let Ok(s) = link.cast::<PyString>() {
        return robot.link_index(&s.to_cow()?).map_err(sim_to_py);
    }
    let i: usize = link.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "link must be a link name (str) or a non-negative index (int), got {}",
            link.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    })?;
    if i < robot.num_links() {
        Ok(i)
    } else {
        Err(PyValueError::new_err(format!(
            "robot '{}' has no link #{i} (it has {} links)",
            robot.name(),
            robot.num_links()
        )))
    }
}

/// The configuration argument `what`, checked: a float64 `(dof,)` array, every entry
/// finite.
fn q_of<'py>(
    robot: &Robot,
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<PyReadonlyArray1<'py, f64>> {
    let arr = arrays::f64_array::<Ix1>(obj, what)?;
    check_q(robot, arrays::slice1(&arr, what)?, what)?;
    Ok(arr)
}

/// Runs `f` on `obj` read as a configuration of `robot` (checked as [`q_of`] does), without
/// numpy's borrow bookkeeping: the single-configuration calls (FK, a Jacobian) take about a
/// microsecond, and the bookkeeping cost as much. `f` must not run Python code.
fn with_q<R>(
    robot: &Robot,
    obj: &Bound<'_, PyAny>,
    what: &str,
    f: impl FnOnce(&[f64]) -> PyResult<R>,
) -> PyResult<R> {
    let arr = arrays::checked_f64::<Ix1>(obj, what)?;
    // SAFETY: `arr` is a C-contiguous float64 array (checked); the GIL is held and no
    // Python code runs while the slice lives (`f` runs none), so nothing can change or free
    // the data meanwhile.
    let q = unsafe { arr.as_slice() }
        .map_err(|_| PyValueError::new_err(format!("{what} must be a C-contiguous array")))?;
    check_q(robot, q, what)?;
    f(q)
}

/// A configuration of `robot`'s length, finite, or a `ValueError` naming `what`.
fn check_q(robot: &Robot, q: &[f64], what: &str) -> PyResult<()> {
    if q.len() != robot.dof() {
        return Err(PyValueError::new_err(format!(
            "{what} must have {} entries (robot '{}': {}), got {}",
            robot.dof(),
            robot.name(),
            robot.q_names().collect::<Vec<_>>().join(", "),
            q.len()
        )));
    }
    check_finite(q, what, robot.dof())
}

/// The first non-finite entry of a flat `(rows, d)` buffer as a `ValueError`.
fn check_finite(v: &[f64], what: &str, d: usize) -> PyResult<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        let at = if v.len() == d {
            format!("entry {i}")
        } else {
            format!("row {}, entry {}", i / d, i % d)
        };
        return Err(PyValueError::new_err(format!(
            "{what} must be finite: {at} is {}",
            v[i]
        )));
    }
    Ok(())
}

/// The batch argument `what`, checked: a float64 `(m, dof)` array, every entry finite.
fn qs_of<'py>(
    robot: &Robot,
    obj: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<PyReadonlyArray2<'py, f64>> {
    let qs = arrays::f64_array::<Ix2>(obj, what)?;
    let cols = qs.shape()[1];
    if cols != robot.dof() {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (n, {}) for robot '{}' ({}), got {:?}",
            robot.dof(),
            robot.name(),
            robot.q_names().collect::<Vec<_>>().join(", "),
            qs.shape()
        )));
    }
    check_finite(arrays::slice(&qs, what)?, what, robot.dof().max(1))?;
    Ok(qs)
}

/// Row-major 4x4 of an isometry.
pub(crate) fn homogeneous(iso: &Isometry3<f64>) -> [f64; 16] {
    let m = iso.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[4 * r + c] = m[(r, c)];
        }
    }
    out
}

fn poses_to_py<'py>(
    py: Python<'py>,
    poses: &[Isometry3<f64>],
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    // Written in place into a fresh numpy array (no intermediate Vec, no capsule owner).
    let arr = PyArray3::<f64>::zeros(py, [poses.len(), 4, 4], false);
    // SAFETY: the array was just made here and nothing else refers to it yet.
    let out = unsafe { arr.as_slice_mut() }.map_err(shape_err)?;
    for (chunk, p) in out.chunks_exact_mut(16).zip(poses) {
        chunk.copy_from_slice(&homogeneous(p));
    }
    Ok(arr)
}

fn pose_to_py<'py>(py: Python<'py>, pose: &Isometry3<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let arr = PyArray2::<f64>::zeros(py, [4, 4], false);
    arr.readwrite()
        .as_slice_mut()
        .map_err(shape_err)?
        .copy_from_slice(&homogeneous(pose));
    Ok(arr)
}

/// A `(4, 4)` homogeneous transform as an isometry: finite, last row `(0, 0, 0, 1)`, a
/// rotation block orthonormal within 1e-6 with determinant +1.
pub(crate) fn pose_from_py(a: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Isometry3<f64>> {
    pose_from_view(a.as_array(), what)
}

/// A (4, 4) homogeneous transform as an isometry, checked (finite, last row, orthonormal
/// rotation).
pub(crate) fn pose_from_view(
    v: numpy::ndarray::ArrayView2<'_, f64>,
    what: &str,
) -> PyResult<Isometry3<f64>> {
    if v.shape() != [4, 4] {
        return Err(PyValueError::new_err(format!(
            "{what} must be a (4, 4) homogeneous transform, got shape {:?}",
            v.shape()
        )));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{what} must be finite, found {x}"
        )));
    }
    let last = [v[(3, 0)], v[(3, 1)], v[(3, 2)], v[(3, 3)]];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(PyValueError::new_err(format!(
            "{what}: the last row of a homogeneous transform must be (0, 0, 0, 1), got {last:?}"
        )));
    }
    let r = Matrix3::from_fn(|i, j| v[(i, j)]);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    if err > 1e-6 || r.determinant() < 0.0 {
        return Err(PyValueError::new_err(format!(
            "{what}: the rotation block must be orthonormal with determinant +1 \
             (|R^T R - I| = {err:.2e}, det = {:.6})",
            r.determinant()
        )));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    Ok(Isometry3::from_parts(
        Translation3::new(v[(0, 3)], v[(1, 3)], v[(2, 3)]),
        rot,
    ))
}

fn jacobian_to_py<'py>(py: Python<'py>, j: &Matrix6xX<f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = j.ncols();
    let arr = PyArray2::<f64>::zeros(py, [6, n], false);
    // SAFETY: the array was just made here and nothing else refers to it yet.
    let out = unsafe { arr.as_slice_mut() }.map_err(shape_err)?;
    for r in 0..6 {
        for c in 0..n {
            out[r * n + c] = j[(r, c)];
        }
    }
    Ok(arr)
}

/// A robot model loaded from URDF (immutable). Its collision geometry (parry shapes and
/// the self-collision pairs) is built on first use by a collision query.
#[pyclass(module = "skillplan._native", name = "NativeRobot", frozen)]
#[derive(Debug)]
pub(crate) struct PyRobot {
    inner: Arc<Robot>,
    collider: OnceLock<Arc<RobotCollider>>,
}

impl PyRobot {
    fn new(robot: Robot) -> Self {
        PyRobot {
            inner: Arc::new(robot),
            collider: OnceLock::new(),
        }
    }

    /// The collider, built (GIL released) on first use.
    fn collider(&self, py: Python<'_>) -> PyResult<Arc<RobotCollider>> {
        if let Some(c) = self.collider.get() {
            return Ok(c.clone());
        }
        let robot = self.inner.clone();
        let c = Arc::new(detached_sim(py, move || RobotCollider::new(&robot))?);
        Ok(self.collider.get_or_init(|| c).clone())
    }
}

#[pymethods]
impl PyRobot {
    /// Loads a URDF file; `package://pkg/...` meshes resolve to `<package_root>/pkg/...`.
    #[staticmethod]
    #[pyo3(signature = (path, package_root=None))]
    fn from_urdf_file(
        py: Python<'_>,
        path: PathBuf,
        package_root: Option<PathBuf>,
    ) -> PyResult<Self> {
        detached_sim(py, || Robot::from_urdf_file(&path, package_root.as_deref())).map(Self::new)
    }

    /// One of the shipped robots, `"ur5"` or `"wam7"`, from the URDF text built into the
    /// extension (an installed package needs no source tree).
    #[staticmethod]
    fn shipped(py: Python<'_>, name: &str) -> PyResult<Self> {
        let xml = match name {
            "ur5" => skillplan_sim::arm::UR5_URDF,
            "wam7" => skillplan_sim::arm::WAM7_URDF,
            other => {
                return Err(PyValueError::new_err(format!(
                    "no shipped robot {other:?}; there are \"ur5\" and \"wam7\""
                )));
            }
        };
        detached_sim(py, move || {
            Robot::from_urdf_str(xml, skillplan_sim::arm::robots_dir(), None)
        })
        .map(Self::new)
    }

    /// Parses a URDF document; relative mesh paths resolve against `base_dir`. Errors name
    /// the document `<string>`.
    #[staticmethod]
    #[pyo3(signature = (xml, base_dir=PathBuf::from("."), package_root=None))]
    fn from_urdf_str(
        py: Python<'_>,
        xml: &str,
        base_dir: PathBuf,
        package_root: Option<PathBuf>,
    ) -> PyResult<Self> {
        let xml = xml.to_string();
        detached_sim(py, move || {
            Robot::from_urdf_str(&xml, &base_dir, package_root.as_deref())
        })
        .map(Self::new)
    }

    /// The robot's name (URDF `<robot name>`).
    #[getter]
    fn name(&self) -> &str {
        self.inner.name()
    }

    /// The file it was loaded from (`<string>` for a string).
    #[getter]
    fn source(&self) -> PathBuf {
        self.inner.source().to_path_buf()
    }

    /// What loading tolerated rather than read exactly, one sentence each (empty for a
    /// document read as written).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings().to_vec()
    }

    /// Degrees of freedom (the length of `q`).
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// Number of links.
    #[getter]
    fn num_links(&self) -> usize {
        self.inner.num_links()
    }

    /// Link names in topological order (the rows of `fk`).
    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.inner.link_names().to_vec()
    }

    /// Parent link index of each link (`None` for the root).
    #[getter]
    fn parents(&self) -> Vec<Option<usize>> {
        self.inner.parents().to_vec()
    }

    /// Name of the joint above each link (`None` for the root).
    #[getter]
    fn link_joint_names(&self) -> Vec<Option<String>> {
        self.inner.joint_names().to_vec()
    }

    /// Names of the joints driven by the entries of `q`, in order.
    #[getter]
    fn q_names(&self) -> Vec<String> {
        self.inner.q_names().map(str::to_string).collect()
    }

    /// For each link, `(q index or None, multiplier, offset)`: its joint value is
    /// `multiplier * q[index] + offset` (mimic joints; `(i, 1, 0)` otherwise).
    #[getter]
    fn link_q(&self) -> Vec<(Option<usize>, f64, f64)> {
        self.inner
            .q_indices()
            .iter()
            .zip(self.inner.mimics())
            .map(|(k, (m, c))| (*k, *m, *c))
            .collect()
    }

    /// Lower position limits of the `q` entries (`-inf` for continuous joints).
    #[getter]
    fn lower<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self.inner.q_limits().map(|l| l.lower).collect();
        Array1::from(v).into_pyarray(py)
    }

    /// Upper position limits of the `q` entries (`inf` for continuous joints).
    #[getter]
    fn upper<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self.inner.q_limits().map(|l| l.upper).collect();
        Array1::from(v).into_pyarray(py)
    }

    /// Velocity limits of the `q` entries.
    #[getter]
    fn velocity_limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let v: Vec<f64> = self.inner.q_limits().map(|l| l.velocity).collect();
        Array1::from(v).into_pyarray(py)
    }

    /// Index of a link by name (`ValueError` for an unknown name).
    fn link_index(&self, name: &str) -> PyResult<usize> {
        self.inner.link_index(name).map_err(sim_to_py)
    }

    /// Poses of all links `(num_links, 4, 4)`.
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let robot = &*self.inner;
        let out = with_q(robot, q, "q", |q| {
            let mut out = vec![Isometry3::identity(); robot.num_links()];
            guarded(|| {
                fk_unchecked(robot, q, &mut out);
                Ok(())
            })?;
            Ok(out)
        })?;
        poses_to_py(py, &out)
    }

    /// Poses of every link written into `out` `(n_links, 4, 4)`, C-contiguous float64: no
    /// allocation, like Pinocchio's `forwardKinematics` filling its `Data`.
    fn fk_into(&self, q: &Bound<'_, PyAny>, out: &Bound<'_, PyAny>) -> PyResult<()> {
        let robot = &*self.inner;
        // The hot single call (a microsecond of work): the same checks as every array
        // argument, but no borrow bookkeeping, which costs as much as the kinematics.
        let oa = arrays::checked_f64::<Ix3>(out, "out")?;
        let n = robot.num_links();
        if oa.shape() != [n, 4, 4] {
            return Err(PyValueError::new_err(format!(
                "out must have shape ({n}, 4, 4), got {:?}",
                oa.shape()
            )));
        }
        if !arrays::is_writeable(oa) {
            return Err(PyValueError::new_err("out must be a writeable array"));
        }
        // The poses are computed before `out` is written, so `q` may even lie in `out`.
        let poses = with_q(robot, q, "q", |q| {
            let mut poses = vec![Isometry3::identity(); n];
            guarded(|| {
                fk_unchecked(robot, q, &mut poses);
                Ok(())
            })?;
            Ok(poses)
        })?;
        // SAFETY: `oa` is a writeable C-contiguous float64 array of n x 4 x 4 (checked), the
        // GIL is held, and no other reference into it exists during this call.
        let dst = unsafe { oa.as_slice_mut() }
            .map_err(|_| PyValueError::new_err("out must be a C-contiguous array"))?;
        for (chunk, p) in dst.chunks_exact_mut(16).zip(&poses) {
            chunk.copy_from_slice(&homogeneous(p));
        }
        Ok(())
    }

    /// Pose of one link `(4, 4)` (only its chain is computed).
    fn fk_link<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let robot = &*self.inner;
        let q = q_of(robot, q, "q")?;
        let q = arrays::slice1(&q, "q")?;
        let link = link_of(robot, link)?;
        let pose = guarded_sim(|| fk_link(robot, q, link))?;
        pose_to_py(py, &pose)
    }

    /// Geometric Jacobian `(6, dof)` of `point` (link frame, default its origin) of `link`:
    /// linear rows first, then angular, base frame.
    #[pyo3(signature = (q, link, point=None))]
    fn jacobian<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        link: &Bound<'_, PyAny>,
        point: Option<[f64; 3]>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let robot = &*self.inner;
        let link = link_of(robot, link)?;
        let p = point.unwrap_or([0.0; 3]);
        if !p.iter().all(|v| v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "point must be finite, got {p:?}"
            )));
        }
        let j = with_q(robot, q, "q", |q| {
            let mut j = Matrix6xX::zeros(robot.dof());
            guarded_sim(|| jacobian_at(robot, q, link, &Vector3::from(p), &mut j))?;
            Ok(j)
        })?;
        jacobian_to_py(py, &j)
    }

    /// Damped-least-squares IK of `link` to `target` `(4, 4)` from `q0` (default mid-range),
    /// GIL released. A dict `{q, position_error, angle_error, iterations, restarts}`;
    /// `ValueError` when no attempt converges.
    #[pyo3(signature = (link, target, q0=None, *, max_iterations=None, restarts=None,
        position_tolerance=None, angle_tolerance=None, damping=None, max_step=None,
        null_space_gain=None, point=None, seed=None))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        link: &Bound<'_, PyAny>,
        target: &Bound<'_, PyAny>,
        q0: Option<&Bound<'_, PyAny>>,
        max_iterations: Option<usize>,
        restarts: Option<usize>,
        position_tolerance: Option<f64>,
        angle_tolerance: Option<f64>,
        damping: Option<f64>,
        max_step: Option<f64>,
        null_space_gain: Option<f64>,
        point: Option<[f64; 3]>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let robot = self.inner.clone();
        let link = link_of(&robot, link)?;
        let target = pose_from_py(&arrays::f64_array::<Ix2>(target, "target")?, "target")?;
        let q0 = ik_start(&robot, q0)?;
        let c = ik_config(
            max_iterations,
            restarts,
            position_tolerance,
            angle_tolerance,
            damping,
            max_step,
            null_space_gain,
            point,
            seed,
        )?;
        let sol = detached_sim(py, move || sim_ik(&robot, link, &target, &q0, &c))?;
        let d = PyDict::new(py);
        d.set_item("q", Array1::from(sol.q).into_pyarray(py))?;
        d.set_item("position_error", sol.position_error)?;
        d.set_item("angle_error", sol.angle_error)?;
        d.set_item("iterations", sol.iterations)?;
        d.set_item("restarts", sol.restarts)?;
        Ok(d)
    }

    /// IK along a path: each of `targets` `(n, 4, 4)` solved from the last one's solution
    /// (the first from `q0`, default mid-range), with one solver that starts each step from
    /// the Jacobian the last one ended with; every step's answer is the one `ik` gives from
    /// the same start, bit for bit. GIL released. A dict `{q (n, dof), position_error (n,),
    /// angle_error (n,), iterations (n,), restarts (n,)}`; `ValueError` naming the first step
    /// no attempt converges for.
    #[pyo3(signature = (link, targets, q0=None, *, max_iterations=None, restarts=None,
        position_tolerance=None, angle_tolerance=None, damping=None, max_step=None,
        null_space_gain=None, point=None, seed=None))]
    fn ik_path<'py>(
        &self,
        py: Python<'py>,
        link: &Bound<'_, PyAny>,
        targets: &Bound<'_, PyAny>,
        q0: Option<&Bound<'_, PyAny>>,
        max_iterations: Option<usize>,
        restarts: Option<usize>,
        position_tolerance: Option<f64>,
        angle_tolerance: Option<f64>,
        damping: Option<f64>,
        max_step: Option<f64>,
        null_space_gain: Option<f64>,
        point: Option<[f64; 3]>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let robot = self.inner.clone();
        let link = link_of(&robot, link)?;
        let t = arrays::f64_array::<Ix3>(targets, "targets")?;
        let t = t.as_array();
        if t.shape()[1..] != [4, 4] {
            return Err(PyValueError::new_err(format!(
                "targets must have shape (n, 4, 4), got shape {:?}",
                t.shape()
            )));
        }
        let poses = t
            .outer_iter()
            .enumerate()
            .map(|(i, m)| pose_from_view(m, &format!("targets[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        let q0 = ik_start(&robot, q0)?;
        let c = ik_config(
            max_iterations,
            restarts,
            position_tolerance,
            angle_tolerance,
            damping,
            max_step,
            null_space_gain,
            point,
            seed,
        )?;
        let dof = robot.dof();
        let n = poses.len();
        // The outer result: a bad argument or a bug; the inner one: the step that failed.
        let solved = detached_sim(py, move || {
            let mut solver = IkSolver::new(&robot, link, c)?;
            let mut q = q0;
            let mut out = Vec::with_capacity(n);
            for (i, target) in poses.iter().enumerate() {
                match solver.solve(target, &q) {
                    Ok(sol) => {
                        q.clone_from(&sol.q);
                        out.push(sol);
                    }
                    Err(e) => return Ok(Err((i, e))),
                }
            }
            Ok(Ok(out))
        })?;
        let sols = solved
            .map_err(|(i, e)| crate::errors::about(py, &format!("targets[{i}]"), sim_to_py(e)))?;
        let qs = Array2::from_shape_vec((n, dof), sols.iter().flat_map(|s| s.q.clone()).collect())
            .map_err(shape_err)?;
        let d = PyDict::new(py);
        d.set_item("q", qs.into_pyarray(py))?;
        let errors =
            |f: fn(&IkSolution) -> f64| Array1::from_iter(sols.iter().map(f)).into_pyarray(py);
        let counts = |f: fn(&IkSolution) -> usize| {
            Array1::from_iter(sols.iter().map(|s| f(s) as i64)).into_pyarray(py)
        };
        d.set_item("position_error", errors(|s| s.position_error))?;
        d.set_item("angle_error", errors(|s| s.angle_error))?;
        d.set_item("iterations", counts(|s| s.iterations))?;
        d.set_item("restarts", counts(|s| s.restarts))?;
        Ok(d)
    }

    /// Pose of `link` for each row of `qs` `(m, dof)` -> `(m, 4, 4)`, in parallel (rayon)
    /// with the GIL released.
    fn fk_batch<'py>(
        &self,
        py: Python<'py>,
        qs: &Bound<'py, PyAny>,
        link: &Bound<'_, PyAny>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let robot = &*self.inner;
        let qs = qs_of(robot, qs, "qs")?;
        let link = link_of(robot, link)?;
        let m = qs.shape()[0];
        let flat = arrays::slice(&qs, "qs")?;
        if m == 0 {
            return poses_to_py(py, &[]);
        }
        let out = detached_sim(py, || {
            let poses = sim_fk_batch(robot, flat, link)?;
            Ok(poses.iter().flat_map(homogeneous).collect::<Vec<f64>>())
        })?;
        Ok(Array3::from_shape_vec((m, 4, 4), out)
            .map_err(shape_err)?
            .into_pyarray(py))
    }

    /// The link pairs tested for self-collision (indices, `a < b`); builds the collider.
    fn self_collision_pairs(&self, py: Python<'_>) -> PyResult<Vec<(usize, usize)>> {
        Ok(self.collider(py)?.self_link_pairs())
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeRobot(name={:?}, dof={}, links={})",
            self.inner.name(),
            self.inner.dof(),
            self.inner.num_links()
        )
    }
}

fn finite3(v: [f64; 3], what: &str) -> PyResult<[f64; 3]> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!(
            "{what} must be finite (x, y, yaw), got {v:?}"
        )))
    }
}

/// Entry `i` of [`PyScene::from_task`]'s `poses` for `model`'s object `i`: a `(4, 4)` pose
/// (a numpy array), or `(x, y, yaw)` resting upright on the table ([`TaskModel::resting`]).
fn placed(model: &TaskModel, i: usize, p: &Bound<'_, PyAny>) -> PyResult<Isometry3<f64>> {
    let name = &model.objects()[i].name;
    if p.cast::<numpy::PyUntypedArray>().is_ok() {
        let a = arrays::f64_array::<Ix2>(p, &format!("poses[{i}]"))?;
        return pose_from_py(&a, &format!("poses[{i}]: the pose of '{name}'"));
    }
    let (x, y, yaw): (f64, f64, f64) = p.extract().map_err(|_| {
        PyValueError::new_err(format!(
            "poses[{i}]: the pose of '{name}' must be a (4, 4) float64 array or (x, y, yaw), \
             got {}",
            p.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    })?;
    let v = finite3(
        [x, y, yaw],
        &format!("poses[{i}]: the placement of '{name}'"),
    )?;
    Ok(model.resting(i, v[0], v[1], v[2]))
}

/// Where a scene's objects come from: nowhere (the table alone, `Scene.empty()`), or a task
/// spec with object poses (the spec's table, shapes, physics and hand).
#[derive(Debug)]
enum SceneSource {
    /// The table of this scene spec, no objects.
    Table(SceneSpec),
    Task {
        model: Arc<TaskModel>,
        poses: Vec<Isometry3<f64>>,
    },
}

/// A scene: the table and objects on it, with its static collision scene (obstacle 0 the
/// table, then the objects in order).
#[pyclass(module = "skillplan._native", name = "NativeScene", frozen)]
#[derive(Debug)]
pub(crate) struct PyScene {
    source: SceneSource,
    scene: StaticScene,
}

impl PyScene {
    fn of_task(model: Arc<TaskModel>, poses: Vec<Isometry3<f64>>) -> PyResult<Self> {
        let scene = guarded_sim(|| model.static_scene(&poses, &[]))?;
        Ok(PyScene {
            source: SceneSource::Task { model, poses },
            scene,
        })
    }

    fn obstacle_name(&self, i: usize) -> String {
        self.scene
            .obstacles()
            .get(i)
            .map(|o| o.name.clone())
            .unwrap_or_else(|| format!("#{i}"))
    }

    /// `(name, class, pose)` of each object.
    fn object_list(&self) -> Vec<(String, String, Isometry3<f64>)> {
        match &self.source {
            SceneSource::Table(_) => Vec::new(),
            SceneSource::Task { model, poses } => model
                .spec()
                .objects
                .iter()
                .zip(poses)
                .map(|(o, p)| (o.name.clone(), o.class.clone(), *p))
                .collect(),
        }
    }
}

/// The task's object names, comma-separated, for error messages.
pub(crate) fn object_names(model: &TaskModel) -> String {
    model
        .objects()
        .iter()
        .map(|o| o.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

#[pymethods]
impl PyScene {
    /// The table alone: the task spec format's default table (`[scene]` of a spec that
    /// gives none: 1.2 x 1.0 x 0.04, top at z = 0, centred at x = 0.35).
    #[staticmethod]
    fn empty() -> PyResult<Self> {
        let spec = SceneSpec::default();
        let scene = guarded_sim(|| StaticScene::new(vec![spec.table()]))?;
        Ok(PyScene {
            source: SceneSource::Table(spec),
            scene,
        })
    }

    /// The scene of `task` (its table and objects, their shapes, physics and mates from the
    /// spec) with each object, in the spec's order, at a `(4, 4)` pose (a float64 array) or
    /// resting upright on the table at `(x, y, yaw)`.
    #[staticmethod]
    fn from_task(task: &PyTaskSpec, poses: Vec<Bound<'_, PyAny>>) -> PyResult<Self> {
        let model = crate::arm_recording::compile(task)?;
        let n = model.objects().len();
        if poses.len() != n {
            return Err(PyValueError::new_err(format!(
                "poses must be ({n}, 4, 4) poses or ({n}, 3) (x, y, yaw) placements (the \
                 task's objects: {}), got {} object(s)",
                object_names(&model),
                poses.len()
            )));
        }
        let poses = poses
            .iter()
            .enumerate()
            .map(|(i, p)| placed(&model, i, p))
            .collect::<PyResult<Vec<_>>>()?;
        Self::of_task(model, poses)
    }

    /// The random scene of `task` for `seed`: each object at a uniform `(x, y, yaw)` of its
    /// spec's `placement` ranges, resting on the table, footprints apart by the scene's
    /// clearance (`TaskModel::random_scene`; the scene of a trial of that seed).
    #[staticmethod]
    fn random(task: &PyTaskSpec, seed: u64) -> PyResult<Self> {
        let model = crate::arm_recording::compile(task)?;
        let poses = guarded_sim(|| model.random_scene(seed))?;
        Self::of_task(model, poses)
    }

    /// The objects: `[(name, class, pose (4, 4)), ...]`.
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let list = PyList::empty(py);
        for (name, kind, pose) in self.object_list() {
            list.append((name, kind, pose_to_py(py, &pose)?))?;
        }
        Ok(list)
    }

    /// Names of the collision obstacles: `table`, then the objects.
    #[getter]
    fn obstacle_names(&self) -> Vec<String> {
        self.scene
            .obstacles()
            .iter()
            .map(|o| o.name.clone())
            .collect()
    }

    /// The name of the task whose scene this is (`None` for the table alone).
    #[getter]
    fn task(&self) -> Option<String> {
        match &self.source {
            SceneSource::Table(_) => None,
            SceneSource::Task { model, .. } => Some(model.spec().name.clone()),
        }
    }

    /// The table's pose `(4, 4)` (its box's centre) and size `(x, y, thickness)`.
    #[getter]
    fn table<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyArray2<f64>>, [f64; 3])> {
        let spec = match &self.source {
            SceneSource::Table(spec) => spec,
            SceneSource::Task { model, .. } => &model.spec().scene,
        };
        Ok((pose_to_py(py, &spec.table().pose)?, spec.table_size))
    }

    fn __repr__(&self) -> String {
        let names: Vec<String> = self.object_list().into_iter().map(|o| o.0).collect();
        format!("NativeScene(objects=[{}])", names.join(", "))
    }
}

fn scene_or_empty(scene: Option<&PyScene>) -> StaticScene {
    scene.map_or_else(StaticScene::empty, |s| s.scene.clone())
}

fn poses_at(robot: &Robot, q: &[f64]) -> Vec<Isometry3<f64>> {
    let mut out = vec![Isometry3::identity(); robot.num_links()];
    fk_unchecked(robot, q, &mut out);
    out
}

fn body_name(robot: &Robot, scene: Option<&PyScene>, b: Body) -> (&'static str, String) {
    match b {
        Body::Link(l) => ("link", robot.link_name(l).to_string()),
        Body::Obstacle(o) => (
            "obstacle",
            scene.map_or_else(|| format!("#{o}"), |s| s.obstacle_name(o)),
        ),
    }
}

/// Whether the robot at `q` touches the scene (or itself); `scene=None` checks
/// self-collision only. GIL released.
#[pyfunction]
#[pyo3(signature = (robot, q, scene=None))]
pub(crate) fn in_collision(
    py: Python<'_>,
    robot: &PyRobot,
    q: &Bound<'_, PyAny>,
    scene: Option<&PyScene>,
) -> PyResult<bool> {
    let collider = robot.collider(py)?;
    let r = &*robot.inner;
    let q = q_of(r, q, "q")?;
    let q = arrays::slice1(&q, "q")?;
    let s = scene.map(|s| &s.scene);
    detached_sim(py, || {
        let poses = poses_at(r, q);
        Ok(match s {
            Some(s) => collider.in_collision(&poses, s),
            None => collider.in_self_collision(&poses),
        })
    })
}

/// Every colliding pair at `q`: `[(link name, other name, "obstacle" | "link"), ...]`
/// (links against obstacles first, then link pairs). GIL released.
#[pyfunction]
#[pyo3(signature = (robot, q, scene=None))]
pub(crate) fn colliding_pairs(
    py: Python<'_>,
    robot: &PyRobot,
    q: &Bound<'_, PyAny>,
    scene: Option<&PyScene>,
) -> PyResult<Vec<(String, String, &'static str)>> {
    let collider = robot.collider(py)?;
    let r = &*robot.inner;
    let q = q_of(r, q, "q")?;
    let q = arrays::slice1(&q, "q")?;
    let s = scene_or_empty(scene);
    let pairs = detached_sim(py, || Ok(collider.colliding_pairs(&poses_at(r, q), &s)))?;
    Ok(pairs
        .into_iter()
        .map(|(l, b)| {
            let (kind, name) = body_name(r, scene, b);
            (r.link_name(l).to_string(), name, kind)
        })
        .collect())
}

fn pair_to_py<'py>(
    py: Python<'py>,
    robot: &Robot,
    scene: Option<&PyScene>,
    pair: &ClosestPair,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (kind, name) = body_name(robot, scene, pair.other);
    d.set_item("link", robot.link_name(pair.link))?;
    d.set_item("other", name)?;
    d.set_item("other_kind", kind)?;
    let flat: Vec<f64> = pair.points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    d.set_item(
        "points",
        Array2::from_shape_vec((2, 3), flat)
            .map_err(shape_err)?
            .into_pyarray(py),
    )?;
    Ok(d)
}

/// The smallest signed distance at `q` between a moving link and the scene or between two
/// links tested for self-collision (negative: penetration depth), with the pair `{link,
/// other, other_kind, points (2, 3)}` (`which`: `"all"`, `"scene"` or `"self"`). GIL
/// released.
#[pyfunction]
#[pyo3(signature = (robot, q, scene=None, which="all"))]
pub(crate) fn distance<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    q: &Bound<'_, PyAny>,
    scene: Option<&PyScene>,
    which: &str,
) -> PyResult<(f64, Bound<'py, PyDict>)> {
    let collider = robot.collider(py)?;
    let r = &*robot.inner;
    let q = q_of(r, q, "q")?;
    let q = arrays::slice1(&q, "q")?;
    let s = scene_or_empty(scene);
    let which = match which {
        "all" => 0,
        "scene" => 1,
        "self" => 2,
        _ => {
            return Err(PyValueError::new_err(format!(
                "which must be 'all', 'scene' or 'self', got '{which}'"
            )));
        }
    };
    let (d, pair) = detached_sim(py, || {
        let poses = poses_at(r, q);
        Ok(match which {
            0 => collider.min_distance(&poses, &s),
            1 => collider.min_scene_distance(&poses, &s),
            _ => collider.min_self_distance(&poses),
        })
    })?;
    Ok((d, pair_to_py(py, r, scene, &pair)?))
}

/// Runs a trajectory `(steps, dof)` with per-step gripper commands (`True`: close) in the
/// rapier world of a task's `scene` (the stage and the hand from its spec), `dt` seconds per
/// step (GIL released). A dict: see `skillplan.arm.execute`.
#[pyfunction]
#[pyo3(signature = (robot, scene, trajectory, close, dt, *, substeps=None,
    grasp_tolerance=None, displacement_threshold=None, tip_threshold=None,
    contact_tolerance=None, release_grace_steps=None))]
pub(crate) fn execute<'py>(
    py: Python<'py>,
    robot: &PyRobot,
    scene: &PyScene,
    trajectory: &Bound<'_, PyAny>,
    close: Vec<bool>,
    dt: f64,
    substeps: Option<usize>,
    grasp_tolerance: Option<f64>,
    displacement_threshold: Option<f64>,
    tip_threshold: Option<f64>,
    contact_tolerance: Option<f64>,
    release_grace_steps: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let r = &*robot.inner;
    let trajectory = qs_of(r, trajectory, "trajectory")?;
    let steps = trajectory.shape()[0];
    let q = arrays::slice(&trajectory, "trajectory")?;
    if close.len() != steps {
        return Err(PyValueError::new_err(format!(
            "gripper must have one command per trajectory step ({steps}), got {}",
            close.len()
        )));
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(PyValueError::new_err(format!(
            "dt must be a finite number > 0, got {dt}"
        )));
    }
    let nonneg = |v: Option<f64>, what: &str| -> PyResult<Option<f64>> {
        match v {
            Some(x) if !(x.is_finite() && x >= 0.0) => Err(PyValueError::new_err(format!(
                "{what} must be a finite number >= 0, got {x}"
            ))),
            _ => Ok(v),
        }
    };
    if substeps == Some(0) {
        return Err(PyValueError::new_err("substeps must be >= 1, got 0"));
    }
    let grasp_tolerance = nonneg(grasp_tolerance, "grasp_tolerance")?;
    let displacement_threshold = nonneg(displacement_threshold, "displacement_threshold")?;
    let tip_threshold = nonneg(tip_threshold, "tip_threshold")?;
    let contact_tolerance = nonneg(contact_tolerance, "contact_tolerance")?;
    let (model, poses) = match &scene.source {
        SceneSource::Table(_) => {
            return Err(PyValueError::new_err(
                "the table alone (Scene.empty()) has no task to take the hand and the objects' \
                 physics from: execute in a task's scene (Scene.from_task or Scene.random)",
            ));
        }
        SceneSource::Task { model, poses } => (model, poses),
    };
    if model.robot().urdf() != r.urdf() {
        return Err(PyValueError::new_err(format!(
            "the scene is task '{}''s, whose robot is '{}', not '{}'",
            model.spec().name,
            model.robot().name(),
            r.name()
        )));
    }
    // The spec says how its objects lock and roll, which links grasp and (task.failure)
    // the displacement and tilt that count; the keywords given override the latter.
    let mut hand = model.hand().map_err(sim_to_py)?;
    if let Some(t) = grasp_tolerance {
        hand.grasp_tolerance = t;
    }
    let mut c = model.execute_config(&ExecuteConfig::default());
    if let Some(v) = substeps {
        c.substeps = v;
    }
    if let Some(v) = displacement_threshold {
        c.displacement_threshold = v;
    }
    if let Some(v) = tip_threshold {
        c.tip_threshold = v;
    }
    if let Some(v) = contact_tolerance {
        c.contact_tolerance = v;
    }
    if let Some(v) = release_grace_steps {
        c.release_grace_steps = v;
    }
    let grip: Vec<Gripper> = close
        .iter()
        .map(|&c| if c { Gripper::Close } else { Gripper::Open })
        .collect();
    let stage = model.stage(poses);
    let rep = detached_sim(py, || execute_stage(r, &stage, hand, q, &grip, dt, &c))?;

    let objects = scene.object_list();
    let obj = |i: usize| {
        objects
            .get(i)
            .map(|o| o.0.clone())
            .unwrap_or_else(|| format!("#{i}"))
    };
    let names = |v: &[usize]| v.iter().map(|&i| obj(i)).collect::<Vec<_>>();
    let d = PyDict::new(py);
    d.set_item("steps", rep.steps)?;
    let contacts = PyList::empty(py);
    for ct in &rep.contacts {
        let e = PyDict::new(py);
        e.set_item("link", r.link_name(ct.link))?;
        e.set_item(
            "other",
            match ct.other {
                Touched::Table => "table".to_string(),
                Touched::Object(i) => obj(i),
            },
        )?;
        e.set_item("first_step", ct.first_step)?;
        e.set_item("steps", ct.steps)?;
        contacts.append(e)?;
    }
    d.set_item("contacts", contacts)?;
    d.set_item("collisions", rep.contact_count())?;
    d.set_item(
        "contact_links",
        rep.contact_links
            .iter()
            .map(|&l| r.link_name(l).to_string())
            .collect::<Vec<_>>(),
    )?;
    d.set_item("displaced", names(&rep.displaced))?;
    d.set_item("tipped", names(&rep.tipped))?;
    d.set_item("knocked_over", rep.knocked_over())?;
    d.set_item("ever_grasped", names(&rep.ever_grasped))?;
    d.set_item("grasped", rep.grasped.map(obj))?;
    d.set_item(
        "mated",
        rep.mated
            .iter()
            .map(|&(a, b)| (obj(a), obj(b)))
            .collect::<Vec<_>>(),
    )?;
    d.set_item(
        "object_names",
        objects.iter().map(|o| o.0.clone()).collect::<Vec<_>>(),
    )?;
    d.set_item("final_poses", poses_to_py(py, &rep.final_poses)?)?;
    d.set_item(
        "max_height",
        Array1::from(rep.max_height.clone()).into_pyarray(py),
    )?;
    Ok(d)
}

/// The folder of the shipped robot descriptions (`assets/robots` of the source tree the
/// extension was built from).
#[pyfunction]
pub(crate) fn robots_dir() -> PathBuf {
    skillplan_sim::arm::robots_dir()
}

/// Registers this module's classes and functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyRobot>()?;
    m.add_class::<PyScene>()?;
    m.add_function(wrap_pyfunction!(in_collision, m)?)?;
    m.add_function(wrap_pyfunction!(colliding_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(distance, m)?)?;
    m.add_function(wrap_pyfunction!(execute, m)?)?;
    m.add_function(wrap_pyfunction!(robots_dir, m)?)?;
    Ok(())
}
