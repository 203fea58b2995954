//! MCAP logs ([`skillplan_sim::record`]): writing and reading needle demonstrations,
//! converting trial files, as thin wrappers. A trial is the `(n, 6)` float64 array of
//! [`crate::needle`].

use std::path::PathBuf;

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use skillplan_sim::record::needle as rn;

use crate::errors::detached_sim;
use crate::needle::{PyLevel, trial_from_py, trial_to_py};

fn stats_to_py<'py>(py: Python<'py>, s: &rn::WriteStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("messages", s.messages)?;
    d.set_item("steps", s.steps)?;
    d.set_item("bytes", s.bytes)?;
    Ok(d)
}

/// Writes a needle trial of `level` as an MCAP log (GIL released); `labels`, one action
/// name per row, override the predicates' labels. Returns `{messages, steps, bytes}`.
#[pyfunction]
#[pyo3(signature = (path, level, rows, labels=None))]
pub(crate) fn record_write_needle_trial<'py>(
    py: Python<'py>,
    path: PathBuf,
    level: &PyLevel,
    rows: PyReadonlyArray2<'_, f64>,
    labels: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    let trial = trial_from_py(&rows)?;
    let lv = &level.inner;
    let s = detached_sim(py, || {
        let mut w = skillplan_sim::record::LogWriter::create(&path)?;
        rn::write_trial(&mut w, lv, &trial, labels.as_deref())?;
        let messages = w.messages();
        w.finish()?;
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Ok(rn::WriteStats {
            messages,
            steps: trial.rows.len(),
            bytes,
        })
    })?;
    stats_to_py(py, &s)
}

/// Reads a needle demonstration from an MCAP log: `{level: NativeLevel, trial: (n, 6)
/// array, labels: [str], steps_expected: int or None, warning: str or None}` (the warning
/// says how much a damaged file lost).
#[pyfunction]
pub(crate) fn record_read_needle<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<Bound<'py, PyDict>> {
    let demo = detached_sim(py, || rn::read_trial(&path))?;
    let d = PyDict::new(py);
    d.set_item("warning", demo.warning(&path))?;
    d.set_item("trial", trial_to_py(py, &demo.trial)?)?;
    d.set_item("labels", &demo.labels)?;
    d.set_item("steps_expected", demo.steps_expected)?;
    d.set_item("level", Bound::new(py, PyLevel { inner: demo.level })?)?;
    Ok(d)
}

/// Converts a trial `.csv` to `.mcap` (needs `level`, the level file) or an `.mcap` to
/// `.csv` (writes the stored level to `level` if given). Returns `{steps, warning}`.
#[pyfunction]
#[pyo3(signature = (input, output, level=None))]
pub(crate) fn record_convert<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    level: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let c = detached_sim(py, || rn::convert(&input, &output, level.as_deref()))?;
    let d = PyDict::new(py);
    d.set_item("steps", c.steps)?;
    d.set_item("warning", c.warning)?;
    Ok(d)
}

/// Runs the scripted demonstrator for demonstration `index` of `task` from `seed` (the
/// same demonstration as `skillplan.arm.demonstrate(task, n, seed)[index]`) and writes it
/// as an MCAP log (GIL released). Returns `{messages, steps, bytes}`.
#[pyfunction]
#[pyo3(signature = (path, task, seed=0, index=0))]
pub(crate) fn record_write_arm_demonstration<'py>(
    py: Python<'py>,
    path: PathBuf,
    task: &str,
    seed: u64,
    index: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let task = crate::arm_tasks::task_of(task)?;
    let (messages, bytes, steps) = detached_sim(py, || {
        use skillplan_sim::arm::skills::{DemoConfig, demonstrate};
        let robot = task.robot()?;
        let demo = demonstrate(task, &robot, seed, index, &DemoConfig::default())?;
        let (m, b) = skillplan_sim::record::arm::save_demonstration(&path, &robot, &demo)?;
        Ok((m, b, demo.steps.len()))
    })?;
    let d = PyDict::new(py);
    d.set_item("messages", messages)?;
    d.set_item("steps", steps)?;
    d.set_item("bytes", bytes)?;
    Ok(d)
}

/// Writes arm steps given as arrays (GIL released): `objects` `[(name, kind)]` with kinds
/// `link|node|sander|vise`, `time` `(n,)`, `q` `(n, dof)`, `ee` `(n, 7)`,
/// `gripper_closed` `(n,)` bool, `object_poses` `(n, k, 7)` (poses `[x, y, z, qx, qy, qz,
/// qw]`, the workcell's start is row 0), `predicates` `(n, 7)` bool or None (a run),
/// `labels` per step or None (from the predicates' segmentation). Returns `{messages,
/// steps, bytes}`.
#[pyfunction]
#[pyo3(signature = (path, task, objects, time, q, ee, gripper_closed, object_poses, predicates=None, labels=None))]
pub(crate) fn record_write_arm_steps<'py>(
    py: Python<'py>,
    path: PathBuf,
    task: &str,
    objects: Vec<(String, String)>,
    time: numpy::PyReadonlyArray1<'_, f64>,
    q: PyReadonlyArray2<'_, f64>,
    ee: PyReadonlyArray2<'_, f64>,
    gripper_closed: numpy::PyReadonlyArray1<'_, bool>,
    object_poses: numpy::PyReadonlyArray3<'_, f64>,
    predicates: Option<numpy::PyReadonlyArray2<'_, bool>>,
    labels: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
    use pyo3::exceptions::PyValueError;
    use skillplan_sim::arm::execute::Gripper;
    use skillplan_sim::arm::scene::{ObjectKind, SceneObject, Workcell};
    use skillplan_sim::arm::skills::{DemoStep, Predicates};
    let task = crate::arm_tasks::task_of(task)?;
    let (time, q, ee, gr, op) = (
        time.as_array(),
        q.as_array(),
        ee.as_array(),
        gripper_closed.as_array(),
        object_poses.as_array(),
    );
    let n = time.len();
    let k = objects.len();
    let bad = |what: String| PyValueError::new_err(format!("{}: {what}", path.display()));
    if q.nrows() != n || ee.shape() != [n, 7] || gr.len() != n || op.shape() != [n, k, 7] {
        return Err(bad(format!(
            "shapes: time ({n},), q {:?}, ee {:?} (want ({n}, 7)), gripper_closed {:?}, object_poses {:?} (want ({n}, {k}, 7))",
            q.shape(),
            ee.shape(),
            gr.shape(),
            op.shape()
        )));
    }
    if n == 0 {
        return Err(bad("no steps".into()));
    }
    let pr = predicates.as_ref().map(|p| p.as_array().to_owned());
    if let Some(p) = &pr
        && p.shape() != [n, 7]
    {
        return Err(bad(format!("predicates {:?}, want ({n}, 7)", p.shape())));
    }
    if let Some(l) = &labels
        && l.len() != n
    {
        return Err(bad(format!("{} labels for {n} steps", l.len())));
    }
    let pose = |v: &[f64]| {
        Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), {
            // Unit quaternions keep their bits; others are normalised.
            let qn = Quaternion::new(v[6], v[3], v[4], v[5]);
            if (qn.norm() - 1.0).abs() < 1e-12 {
                UnitQuaternion::new_unchecked(qn)
            } else {
                UnitQuaternion::new_normalize(qn)
            }
        })
    };
    let mut objs = Vec::with_capacity(k);
    for (i, (name, kind)) in objects.iter().enumerate() {
        let kind = match kind.as_str() {
            "link" => ObjectKind::Link,
            "node" => ObjectKind::Node,
            "sander" => ObjectKind::Sander,
            "vise" => ObjectKind::Vise,
            _ => return Err(bad(format!("object {name}: unknown kind {kind:?}"))),
        };
        let v: Vec<f64> = op.slice(numpy::ndarray::s![0, i, ..]).to_vec();
        objs.push(SceneObject {
            name: name.clone(),
            kind,
            pose: pose(&v),
        });
    }
    let cell = Workcell::new(objs);
    let mut steps = Vec::with_capacity(n);
    for s in 0..n {
        let p = pr.as_ref().map(|p| p.row(s).to_vec());
        let p = p.unwrap_or_else(|| vec![false; 7]);
        steps.push(DemoStep {
            time: time[s],
            q: q.row(s).to_vec(),
            ee: pose(&ee.row(s).to_vec()),
            gripper: if gr[s] { Gripper::Close } else { Gripper::Open },
            objects: (0..k)
                .map(|i| pose(&op.slice(numpy::ndarray::s![s, i, ..]).to_vec()))
                .collect(),
            predicates: Predicates {
                closed: p[0],
                grasped: p[1],
                mated: p[2],
                near: p[3],
                jaw_open: p[4],
                lifted: p[5],
                near_target: p[6],
            },
        });
    }
    let with_predicates = pr.is_some();
    let r = detached_sim(py, || {
        use skillplan_sim::record::arm as ra;
        let robot = task.robot()?;
        if steps[0].q.len() != robot.dof() {
            return Err(skillplan_sim::Error::Dimension {
                what: "q columns",
                expected: robot.dof(),
                got: steps[0].q.len(),
            });
        }
        let labels = match &labels {
            Some(l) => ra::labels_from_names(l),
            None if with_predicates => ra::step_labels(task, &steps)?,
            None => vec![None; steps.len()],
        };
        let urdf = robot.urdf();
        let mut w = skillplan_sim::record::LogWriter::create(&path)?;
        ra::write_steps(
            &mut w,
            &robot,
            urdf,
            task,
            &cell,
            &steps,
            &labels,
            with_predicates,
        )?;
        let m = w.messages();
        w.finish()?;
        let b = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Ok((m, b))
    })?;
    let d = PyDict::new(py);
    d.set_item("messages", r.0)?;
    d.set_item("steps", n)?;
    d.set_item("bytes", r.1)?;
    Ok(d)
}

/// Reads an arm demonstration: `{task, urdf, objects: [(name, kind)], time (n,), q (n,
/// dof), ee (n, 7), gripper_closed (n,) bool, object_poses (n, k, 7), predicates (n, 7)
/// bool, predicate_names, labels, warning}`; poses are `[x, y, z, qx, qy, qz, qw]` in the
/// base frame.
#[pyfunction]
pub(crate) fn record_read_arm<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    use numpy::IntoPyArray;
    use numpy::ndarray::{Array1, Array2, Array3};
    let demo = detached_sim(py, || skillplan_sim::record::arm::read_demonstration(&path))?;
    let shape = |e: numpy::ndarray::ShapeError| {
        pyo3::exceptions::PyValueError::new_err(format!("{}: {e}", path.display()))
    };
    let n = demo.steps.len();
    let dof = demo.steps.first().map_or(0, |s| s.q.len());
    let k = demo.cell.objects.len();
    let pose = |p: &nalgebra::Isometry3<f64>| {
        let t = p.translation.vector;
        let q = p.rotation.coords;
        [t.x, t.y, t.z, q[0], q[1], q[2], q[3]]
    };
    let d = PyDict::new(py);
    d.set_item(
        "task",
        match demo.task {
            skillplan_sim::arm::skills::Task::Assembly => "assembly",
            skillplan_sim::arm::skills::Task::Workshop => "workshop",
        },
    )?;
    d.set_item("urdf", &demo.urdf)?;
    let objs: Vec<(String, String)> = demo
        .cell
        .objects
        .iter()
        .map(|o| (o.name.clone(), o.kind.name().to_string()))
        .collect();
    d.set_item("objects", objs)?;
    d.set_item(
        "time",
        Array1::from_iter(demo.steps.iter().map(|s| s.time)).into_pyarray(py),
    )?;
    let q: Vec<f64> = demo
        .steps
        .iter()
        .flat_map(|s| s.q.iter().copied())
        .collect();
    d.set_item(
        "q",
        Array2::from_shape_vec((n, dof), q)
            .map_err(shape)?
            .into_pyarray(py),
    )?;
    let ee: Vec<f64> = demo.steps.iter().flat_map(|s| pose(&s.ee)).collect();
    d.set_item(
        "ee",
        Array2::from_shape_vec((n, 7), ee)
            .map_err(shape)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "gripper_closed",
        Array1::from_iter(
            demo.steps
                .iter()
                .map(|s| s.gripper == skillplan_sim::arm::execute::Gripper::Close),
        )
        .into_pyarray(py),
    )?;
    let op: Vec<f64> = demo
        .steps
        .iter()
        .flat_map(|s| s.objects.iter().flat_map(pose))
        .collect();
    d.set_item(
        "object_poses",
        Array3::from_shape_vec((n, k, 7), op)
            .map_err(shape)?
            .into_pyarray(py),
    )?;
    let pr: Vec<bool> = demo
        .steps
        .iter()
        .flat_map(|s| s.predicates.values())
        .collect();
    d.set_item(
        "predicates",
        Array2::from_shape_vec((n, 7), pr)
            .map_err(shape)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "predicate_names",
        skillplan_sim::arm::skills::PREDICATES.to_vec(),
    )?;
    d.set_item("labels", &demo.labels)?;
    d.set_item(
        "warning",
        demo.damage
            .as_ref()
            .map(|dm| format!("{}: {dm}", path.display())),
    )?;
    Ok(d)
}

/// The channels of an MCAP log: `{channels: [(topic, schema, schema_encoding,
/// message_encoding, n_messages)], profile, warning}`.
#[pyfunction]
pub(crate) fn record_channels<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let log = detached_sim(py, || skillplan_sim::record::Log::read(&path))?;
    let mut counts = vec![0usize; log.channels.len()];
    for m in &log.messages {
        counts[m.channel] += 1;
    }
    let ch: Vec<(String, String, String, String, usize)> = log
        .channels
        .iter()
        .zip(counts)
        .map(|(c, n)| {
            (
                c.topic.clone(),
                c.schema_name.clone(),
                c.schema_encoding.clone(),
                c.message_encoding.clone(),
                n,
            )
        })
        .collect();
    let d = PyDict::new(py);
    d.set_item("channels", ch)?;
    d.set_item("profile", &log.profile)?;
    d.set_item(
        "warning",
        log.damage
            .as_ref()
            .map(|dm| format!("{}: {dm}", path.display())),
    )?;
    Ok(d)
}

/// Registers this module's functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(record_write_needle_trial, m)?)?;
    m.add_function(wrap_pyfunction!(record_read_needle, m)?)?;
    m.add_function(wrap_pyfunction!(record_convert, m)?)?;
    m.add_function(wrap_pyfunction!(record_write_arm_demonstration, m)?)?;
    m.add_function(wrap_pyfunction!(record_read_arm, m)?)?;
    m.add_function(wrap_pyfunction!(record_write_arm_steps, m)?)?;
    m.add_function(wrap_pyfunction!(record_channels, m)?)?;
    Ok(())
}
