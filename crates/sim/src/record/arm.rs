//! Arm demonstrations as MCAP logs.
//!
//! Topics (metres and radians; the robot's root link is the base frame, `world` above it):
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/robot_description` | `std_msgs/msg/String` | the robot's URDF text (latched) |
//! | `/arm/task` | `std_msgs/msg/String` | task and workcell objects (kind, exact pose), one per line (latched) |
//! | `/arm/step` | `skillplan_msgs/msg/ArmStep` | each step's exact values: time, q, grasp frame, gripper, object poses, predicates |
//! | `/joint_states` | `sensor_msgs/msg/JointState` | joint names and positions |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | every link in its parent (from FK), the grasp frame `ee` and every object in the base |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `world -> <root link>`, `<root link> -> table` |
//! | `/scene` | `visualization_msgs/msg/MarkerArray` | table and object shapes, each in its own frame (latched) |
//! | `/skill` | `std_msgs/msg/String` | the skill segmentation assigns to the step (`NONE` in dropped short runs) |
//! | `/features` | `skillplan_msgs/msg/Features` | the step's features under that skill |
//!
//! A step at time `t` seconds is logged at `t` (nanoseconds, rounded). Executed task runs
//! ([`write_run`], [`save_run`]) use the same topics plus `/planner/iteration` (each
//! skill's planner trace) and `/planner/samples` (with `CemConfig::record_samples`), each step
//! labelled with the skill that planned it.

use std::io::{Seek, Write};
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::msgs::{
    ArmStep, Color, Features, Header, JointState, Marker, MarkerArray, StringMsg, TfMessage,
    Transform, TransformStamped, marker_type,
};
use super::{Damage, Durability, Log, LogWriter};
use crate::arm::collision::Obstacle;
use crate::arm::execute::Gripper;
use crate::arm::model::{Robot, Shape};
use crate::arm::scene::{ObjectKind, SceneObject, Workcell};
use crate::arm::skills::{
    ArmSkill, DemoStep, Demonstration, PREDICATES, Predicates, Task, push_features, segment,
};
use crate::error::{Error, Result};

/// The frame above the robot.
pub const WORLD: &str = "world";
/// The grasp frame's name in `/tf`.
pub const EE_FRAME: &str = "ee";
/// Topic of the exact steps.
pub const STEP_TOPIC: &str = "/arm/step";
/// Topic of the task and workcell.
pub const TASK_TOPIC: &str = "/arm/task";

fn iso_to_tf(p: &Isometry3<f64>) -> Transform {
    let t = p.translation.vector;
    let q = p.rotation.coords; // [i, j, k, w]
    Transform {
        translation: [t.x, t.y, t.z],
        rotation: [q[0], q[1], q[2], q[3]],
    }
}

fn iso_to_vec(p: &Isometry3<f64>, out: &mut Vec<f64>) {
    let t = iso_to_tf(p);
    out.extend(t.translation);
    out.extend(t.rotation);
}

fn iso_from(v: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::new_unchecked(Quaternion::new(v[6], v[3], v[4], v[5])),
    )
}

/// The `/arm/task` text: `task <name>`, then `object <name> <kind> x y z qx qy qz qw` per
/// object (floats in shortest round-trip form).
pub fn task_text(task: Task, cell: &Workcell) -> String {
    let mut s = format!("task {}\n", Task::name(task));
    for o in &cell.objects {
        let mut v = Vec::new();
        iso_to_vec(&o.pose, &mut v);
        let nums: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
        s.push_str(&format!(
            "object {} {} {}\n",
            o.name,
            ObjectKind::name(o.kind),
            nums.join(" ")
        ));
    }
    s
}

fn parse_task_text(text: &str, path: &Path) -> Result<(Task, Workcell)> {
    let err = |line: usize, message: String| Error::Parse {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut task = None;
    let mut objects = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let f: Vec<&str> = l.split_whitespace().collect();
        match f.as_slice() {
            [] => {}
            ["task", "assembly"] => task = Some(Task::Assembly),
            ["task", "workshop"] => task = Some(Task::Workshop),
            ["object", name, kind, nums @ ..] if nums.len() == 7 => {
                let kind = ObjectKind::from_name(kind)
                    .ok_or_else(|| err(i + 1, format!("unknown object kind {kind:?}")))?;
                let v = nums
                    .iter()
                    .map(|n| n.parse::<f64>())
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .map_err(|_| err(i + 1, "object pose is not 7 numbers".into()))?;
                objects.push(SceneObject {
                    name: name.to_string(),
                    kind,
                    pose: iso_from(&v),
                });
            }
            _ => return Err(err(i + 1, format!("unexpected line {l:?}"))),
        }
    }
    let task = task.ok_or_else(|| err(0, "no 'task assembly|workshop' line".into()))?;
    Ok((task, Workcell::new(objects)))
}

fn shape_marker(
    frame: &str,
    ns: &str,
    id: i32,
    pose: &Isometry3<f64>,
    shape: &Shape,
    color: Color,
) -> Option<Marker> {
    let (kind, scale) = match shape {
        Shape::Box { half_extents: h } => (marker_type::CUBE, [2.0 * h.x, 2.0 * h.y, 2.0 * h.z]),
        Shape::Cylinder { radius, length } => {
            (marker_type::CYLINDER, [2.0 * radius, 2.0 * radius, *length])
        }
        Shape::Sphere { radius } => (marker_type::SPHERE, [2.0 * radius; 3]),
        Shape::Capsule { radius, length } => (
            marker_type::CYLINDER,
            [2.0 * radius, 2.0 * radius, length + 2.0 * radius],
        ),
        Shape::Mesh(_) => return None,
    };
    Some(Marker {
        header: Header::new(0, frame),
        ns: ns.into(),
        id,
        kind,
        pose: iso_to_tf(pose),
        scale,
        color,
        ..Marker::default()
    })
}

fn object_color(k: ObjectKind) -> Color {
    match k {
        ObjectKind::Link => [0.9, 0.6, 0.1, 1.0],
        ObjectKind::Node => [0.2, 0.5, 0.9, 1.0],
        ObjectKind::Sander => [0.9, 0.8, 0.1, 1.0],
        ObjectKind::Vise => [0.4, 0.4, 0.45, 1.0],
    }
}

/// The workcell's markers: the table in the base frame `base`, each object's shapes in
/// the object's own frame (so they follow `/tf`).
pub fn scene_markers(cell: &Workcell, base: &str) -> MarkerArray {
    let mut markers = Vec::new();
    let table: &Obstacle = &cell.table;
    for (k, (p, s)) in table.shapes.iter().enumerate() {
        if let Some(m) = shape_marker(
            base,
            "table",
            k as i32,
            &(table.pose * p),
            s,
            [0.55, 0.4, 0.3, 1.0],
        ) {
            markers.push(m);
        }
    }
    for (i, o) in cell.objects.iter().enumerate() {
        for (k, (p, s, _)) in o.kind.shapes().iter().enumerate() {
            if let Some(m) = shape_marker(
                &o.name,
                &o.name,
                (i * 16 + k) as i32,
                p,
                s,
                object_color(o.kind),
            ) {
                markers.push(m);
            }
        }
    }
    MarkerArray { markers }
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// Per step, the skill segmentation assigns (`None` in dropped short runs) and the index
/// of its segment's first step: [`segment`]'s rules over the steps' predicates.
pub fn step_labels(task: Task, steps: &[DemoStep]) -> Result<Vec<Option<(ArmSkill, usize)>>> {
    let seg = task.segmenter(2)?;
    let values: Vec<bool> = steps.iter().flat_map(|s| s.predicates.values()).collect();
    let table = skillplan_core::segment::PredicateTable::from_rows(PREDICATES.len(), &values)?;
    let mut out = vec![None; steps.len()];
    let mut prev: Option<(ArmSkill, usize, usize)> = None;
    for s in seg.segment(&table)? {
        let Some(skill) = ArmSkill::from_name(&s.label) else {
            continue;
        };
        // Touching runs of one skill are one segment (as `segment` merges them).
        let start = match prev {
            Some((p, st, end)) if p == skill && end == s.start => st,
            _ => s.start,
        };
        for l in out.iter_mut().take(s.end).skip(s.start) {
            *l = Some((skill, start));
        }
        prev = Some((skill, start, s.end));
    }
    Ok(out)
}

/// Per step, the skill of `names` (`"NONE"` or an unknown name: none) and the first step
/// of its run.
pub fn labels_from_names(names: &[String]) -> Vec<Option<(ArmSkill, usize)>> {
    let mut out = Vec::with_capacity(names.len());
    let mut start = 0;
    for (k, n) in names.iter().enumerate() {
        if k == 0 || names[k - 1] != *n {
            start = k;
        }
        out.push(ArmSkill::from_name(n).map(|s| (s, start)));
    }
    out
}

fn labels(demo: &Demonstration) -> Result<Vec<Option<(ArmSkill, usize)>>> {
    let l = step_labels(demo.task, &demo.steps)?;
    debug_assert_eq!(
        segment(demo, 2)?
            .iter()
            .map(|s| (s.skill, s.start))
            .collect::<Vec<_>>(),
        {
            let mut v: Vec<(ArmSkill, usize)> = l.iter().flatten().copied().collect();
            v.dedup();
            v
        }
    );
    Ok(l)
}

/// Writes an arm demonstration on `w` (module table); `urdf` is the robot's URDF text.
pub fn write_demonstration<W: Write + Seek>(
    w: &mut LogWriter<W>,
    robot: &Robot,
    urdf: &str,
    demo: &Demonstration,
) -> Result<()> {
    let labels = labels(demo)?;
    write_steps(
        w,
        robot,
        urdf,
        demo.task,
        &demo.cell,
        &demo.steps,
        &labels,
        true,
    )
}

/// Writes arm steps of `task` in `cell` on `w` (the module's topics): `labels` per step
/// (see [`step_labels`], [`labels_from_names`]) set `/skill` and `/features`;
/// `predicates` says whether the steps' predicates are data (demonstrations) or not
/// (runs: `ArmStep.predicates` is then empty).
pub fn write_steps<W: Write + Seek>(
    w: &mut LogWriter<W>,
    robot: &Robot,
    urdf: &str,
    task: Task,
    cell: &Workcell,
    steps: &[DemoStep],
    labels: &[Option<(ArmSkill, usize)>],
    predicates: bool,
) -> Result<()> {
    let root = robot.link_name(0).to_string();
    let names: Vec<String> = robot.q_names().map(String::from).collect();
    let t0 = steps.first().map_or(0, |s| ns(s.time));
    w.add_topic::<StringMsg>("/robot_description", Durability::TransientLocal, &[])?;
    w.add_topic::<StringMsg>(TASK_TOPIC, Durability::TransientLocal, &[])?;
    w.add_topic::<ArmStep>(
        STEP_TOPIC,
        Durability::Volatile,
        &[
            ("steps", steps.len().to_string()),
            (
                "predicates",
                if predicates {
                    PREDICATES.join(",")
                } else {
                    String::new()
                },
            ),
            ("robot", robot.name().to_string()),
        ],
    )?;
    w.add_topic::<TfMessage>("/tf_static", Durability::TransientLocal, &[])?;
    w.add_topic::<MarkerArray>("/scene", Durability::TransientLocal, &[])?;
    w.write("/robot_description", t0, &StringMsg { data: urdf.into() })?;
    w.write(
        TASK_TOPIC,
        t0,
        &StringMsg {
            data: task_text(task, cell),
        },
    )?;
    w.write(
        "/tf_static",
        t0,
        &TfMessage {
            transforms: vec![
                TransformStamped {
                    header: Header::new(t0, WORLD),
                    child_frame_id: root.clone(),
                    transform: Transform::default(),
                },
                TransformStamped {
                    header: Header::new(t0, &root),
                    child_frame_id: "table".into(),
                    transform: iso_to_tf(&cell.table.pose),
                },
            ],
        },
    )?;
    let mut scene = scene_markers(cell, &root);
    for m in &mut scene.markers {
        m.header.stamp = super::msgs::Time::from_nanos(t0);
    }
    w.write("/scene", t0, &scene)?;
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let parents = robot.parents();
    let mut feats = Vec::new();
    for (k, s) in steps.iter().enumerate() {
        let t = ns(s.time);
        let mut ee = Vec::with_capacity(7);
        iso_to_vec(&s.ee, &mut ee);
        let mut objects = Vec::with_capacity(7 * s.objects.len());
        for o in &s.objects {
            iso_to_vec(o, &mut objects);
        }
        w.write(
            STEP_TOPIC,
            t,
            &ArmStep {
                index: k as u32,
                time: s.time,
                q: s.q.clone(),
                ee,
                gripper_closed: s.gripper == Gripper::Close,
                objects,
                predicates: if predicates {
                    s.predicates.values().to_vec()
                } else {
                    Vec::new()
                },
            },
        )?;
        w.write(
            "/joint_states",
            t,
            &JointState {
                header: Header::new(t, ""),
                name: names.clone(),
                position: s.q.clone(),
                velocity: Vec::new(),
                effort: Vec::new(),
            },
        )?;
        crate::arm::fk(robot, &s.q, &mut poses)?;
        let mut transforms = Vec::with_capacity(poses.len() + 1 + s.objects.len());
        for (i, p) in poses.iter().enumerate() {
            let Some(par) = parents[i] else { continue };
            transforms.push(TransformStamped {
                header: Header::new(t, robot.link_name(par)),
                child_frame_id: robot.link_name(i).into(),
                transform: iso_to_tf(&(poses[par].inv_mul(p))),
            });
        }
        transforms.push(TransformStamped {
            header: Header::new(t, &root),
            child_frame_id: EE_FRAME.into(),
            transform: iso_to_tf(&(poses[0].inv_mul(&s.ee))),
        });
        for (o, p) in cell.objects.iter().zip(&s.objects) {
            transforms.push(TransformStamped {
                header: Header::new(t, &root),
                child_frame_id: o.name.clone(),
                transform: iso_to_tf(&(poses[0].inv_mul(p))),
            });
        }
        w.write("/tf", t, &TfMessage { transforms })?;
        let (skill, names, values) = match labels.get(k).copied().flatten() {
            Some((skill, start)) => {
                let prev = &steps[k.saturating_sub(1).max(start)];
                let dt = s.time - prev.time;
                let speed = if dt > 0.0 {
                    (s.ee.translation.vector - prev.ee.translation.vector).norm() / dt
                } else {
                    0.0
                };
                feats.clear();
                push_features(
                    task,
                    skill,
                    s.time - steps[start].time,
                    s.gripper,
                    &s.ee,
                    speed,
                    &s.objects,
                    &mut feats,
                );
                (skill.name(), skill.feature_names(task), feats.clone())
            }
            None => ("NONE", Vec::new(), Vec::new()),
        };
        w.write("/skill", t, &StringMsg { data: skill.into() })?;
        w.write(
            "/features",
            t,
            &Features {
                action: skill.into(),
                names,
                values,
            },
        )?;
    }
    Ok(())
}

/// Writes an executed task run on `w`: its planned steps ([`TaskRun::steps`]: joints,
/// grasp frame, gripper, the replica's predicates), each labelled with the skill that
/// planned it, with object poses from rapier's trace when `run.report` has one
/// (`ExecuteConfig::trace`; else the replica's), and each skill's planner trace
/// (`/planner/iteration`: cost, mean, rejections per iteration; `/planner/samples` when the
/// run recorded them, `CemConfig::record_samples`). The run's outcome goes into a metadata record `task_run`
/// (`success`, `collisions`, `knocked_over`).
///
/// [`TaskRun::steps`]: crate::arm::plan::TaskRun::steps
pub fn write_run<W: Write + Seek>(
    w: &mut LogWriter<W>,
    robot: &Robot,
    urdf: &str,
    cell: &Workcell,
    run: &crate::arm::plan::TaskRun,
) -> Result<()> {
    let n = run.steps.len();
    let objects_agree = run
        .steps
        .iter()
        .all(|s| s.objects.len() == cell.objects.len());
    if run.labels.len() != n || !objects_agree {
        return Err(Error::Invalid {
            field: "task run",
            reason: format!(
                "{n} steps, {} labels, {} objects in the cell",
                run.labels.len(),
                cell.objects.len()
            ),
        });
    }
    let trace = run
        .report
        .as_ref()
        .map(|r| &r.trace)
        .filter(|t| t.len() == n);
    let steps: Vec<DemoStep> = run
        .steps
        .iter()
        .enumerate()
        .map(|(k, s)| DemoStep {
            objects: trace.map_or_else(|| s.objects.clone(), |t| t[k].clone()),
            ..s.clone()
        })
        .collect();
    // Each step's skill with the step its skill started at (the features' time origin).
    let mut labels = Vec::with_capacity(n);
    let mut start = 0;
    for (k, l) in run.labels.iter().enumerate() {
        if k > 0 && run.labels[k - 1] != *l {
            start = k;
        }
        labels.push(Some((*l, start)));
    }
    write_steps(w, robot, urdf, run.task, cell, &steps, &labels, true)?;
    let trace: Vec<(&str, &[skillplan_core::cem::IterationTrace])> = run
        .skills
        .iter()
        .map(|s| (s.skill.name(), s.trace.as_slice()))
        .collect();
    super::needle::write_trace(w, &trace, 0)?;
    w.metadata(
        "task_run",
        &[
            ("success", run.success.to_string()),
            ("collisions", run.collisions.to_string()),
            ("knocked_over", run.knocked_over.to_string()),
        ],
    )
}

/// Writes an executed task run to the file `path` (see [`write_run`]), with the robot's
/// URDF text ([`Robot::urdf`]). Returns `(messages, bytes)`.
pub fn save_run(
    path: impl AsRef<Path>,
    robot: &Robot,
    cell: &Workcell,
    run: &crate::arm::plan::TaskRun,
) -> Result<(u64, u64)> {
    let path = path.as_ref();
    let urdf = robot.urdf();
    let mut w = LogWriter::create(path)?;
    write_run(&mut w, robot, urdf, cell, run)?;
    let n = w.messages();
    w.finish()?;
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok((n, bytes))
}

/// Writes an arm demonstration to the file `path`, with the robot's URDF text
/// ([`Robot::urdf`]). Returns `(messages, bytes)`.
pub fn save_demonstration(
    path: impl AsRef<Path>,
    robot: &Robot,
    demo: &Demonstration,
) -> Result<(u64, u64)> {
    let path = path.as_ref();
    let urdf = robot.urdf();
    let mut w = LogWriter::create(path)?;
    write_demonstration(&mut w, robot, urdf, demo)?;
    let n = w.messages();
    w.finish()?;
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok((n, bytes))
}

/// An arm demonstration read back from a log.
#[derive(Clone, Debug)]
pub struct ArmDemo {
    /// The task.
    pub task: Task,
    /// The workcell at the start.
    pub cell: Workcell,
    /// The steps, bit for bit.
    pub steps: Vec<DemoStep>,
    /// The URDF text of `/robot_description`.
    pub urdf: String,
    /// The skill per step (`/skill`).
    pub labels: Vec<String>,
    /// Set when the file was damaged.
    pub damage: Option<Damage>,
}

/// Reads an arm demonstration written by [`save_demonstration`]. Errors as
/// [`super::needle::read_trial`]'s: missing `/arm/step`, `/arm/task` or
/// `/robot_description`, other schemas, undecodable messages.
pub fn read_demonstration(path: impl AsRef<Path>) -> Result<ArmDemo> {
    let log = Log::read(path.as_ref())?;
    let p = &log.path;
    let ch = log.require::<ArmStep>(STEP_TOPIC)?;
    let order: Vec<String> = ch
        .metadata
        .get("predicates")
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_default();
    let has_predicates = !(order.len() == 1 && order[0].is_empty());
    if has_predicates && order != PREDICATES {
        return Err(Error::mcap(
            p,
            format!("'{STEP_TOPIC}' has predicates {order:?}; this build's are {PREDICATES:?}"),
        ));
    }
    log.require::<StringMsg>(TASK_TOPIC)?;
    log.require::<StringMsg>("/robot_description")?;
    let first = |topic: &str| -> Result<String> {
        log.decode::<StringMsg>(topic)?
            .into_iter()
            .next()
            .map(|(_, s)| s.data)
            .ok_or_else(|| Error::mcap(p, format!("channel '{topic}' has no message")))
    };
    let (task, cell) = parse_task_text(&first(TASK_TOPIC)?, &p.join(TASK_TOPIC))?;
    let urdf = first("/robot_description")?;
    let mut steps = Vec::new();
    for (i, (_, s)) in log.decode::<ArmStep>(STEP_TOPIC)?.into_iter().enumerate() {
        let bad = |m: String| Error::Decode {
            path: p.clone(),
            topic: STEP_TOPIC.into(),
            schema: "skillplan_msgs/msg/ArmStep".into(),
            index: i,
            message: m,
        };
        let n_pred = if has_predicates { 7 } else { 0 };
        if s.ee.len() != 7
            || s.objects.len() != 7 * cell.objects.len()
            || s.predicates.len() != n_pred
        {
            return Err(bad(format!(
                "{} ee values, {} object values for {} objects, {} predicates",
                s.ee.len(),
                s.objects.len(),
                cell.objects.len(),
                s.predicates.len()
            )));
        }
        let v = if has_predicates {
            s.predicates.clone()
        } else {
            vec![false; 7]
        };
        steps.push(DemoStep {
            time: s.time,
            q: s.q,
            ee: iso_from(&s.ee),
            gripper: if s.gripper_closed {
                Gripper::Close
            } else {
                Gripper::Open
            },
            objects: s.objects.chunks_exact(7).map(iso_from).collect(),
            predicates: Predicates {
                closed: v[0],
                grasped: v[1],
                mated: v[2],
                near: v[3],
                jaw_open: v[4],
                lifted: v[5],
                near_target: v[6],
            },
        });
    }
    let labels = match log.channel("/skill") {
        Some(_) => log
            .decode::<StringMsg>("/skill")?
            .into_iter()
            .map(|(_, s)| s.data)
            .collect(),
        None => Vec::new(),
    };
    Ok(ArmDemo {
        task,
        cell,
        steps,
        urdf,
        labels,
        damage: log.damage.clone(),
    })
}
