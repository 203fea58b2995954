//! Demonstrations as a ROS 2 user records them (`ros2 bag record -s mcap`), read into a
//! [`Recording`] of a task spec, and written in the same layout.
//!
//! | topic | type | what we read |
//! |---|---|---|
//! | `/joint_states` | `sensor_msgs/msg/JointState` | one step per message, at its header stamp: `position` mapped onto the robot's `q` by `name` (the gripper joints too) |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | object poses: a transform whose `child_frame_id` is an object's name in the spec |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | optional: a frame linked to the base frame (such as `world -> base_link`), and objects that never move |
//! | `/gripper/command` | `std_msgs/msg/Bool` | optional: the gripper command, `true` = closed |
//! | `/skill` | `std_msgs/msg/String` | optional: skill labels, each for the steps from its log time on (they take precedence over the spec's segmentation) |
//!
//! - Steps are the `/joint_states` messages, at their header stamps (the log time where a
//!   stamp is zero), time counted from the first. Every message names every joint of the
//!   robot's `q` ([`crate::arm::Robot::q_names`]: movable joints that are not mimics, the
//!   gripper joints included), in any order; names of the robot's mimic or fixed joints are
//!   ignored, any other name is an error (the log is of another robot). A driver that
//!   publishes the arm and the gripper in separate messages needs them merged first.
//! - Object poses: each object at each step is the latest transform of it at or before the
//!   step's stamp (`/tf` by header stamp; `/tf_static` counts from the start); before its
//!   first transform an object is where that transform puts it. A transform's parent must
//!   be the robot's base frame (its root link) or a frame that `/tf_static` links to it
//!   directly (either way round); quaternions within 1e-3 of unit length are normalised.
//!   Transforms of other frames (the robot's links from `robot_state_publisher`) are
//!   ignored.
//! - The gripper command: ROS 2 has no standard gripper command topic (`control_msgs`'
//!   `GripperCommand` is an action, whose goals a bag does not record as a topic), so we read
//!   `/gripper/command` (`std_msgs/msg/Bool`, `true` closed, by log time; open before its
//!   first message) when the log has it, and otherwise the jaw's motion
//!   ([`gripper_from_jaw`]: closing means closed, opening means open).
//! - What a user does not record (the held object, mated pairs) is inferred from the spec
//!   as [`Recording::from_arrays`] does.
//!
//! [`write_recording`] writes a recording in exactly this layout (plus `/robot_description`
//! and the robot's links on `/tf`, as `robot_state_publisher` would), so that a user sees
//! what is expected and the reader can be tested by round trip. It also writes what only a
//! viewer needs, which the reader ignores and does not require:
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/scene` | `visualization_msgs/msg/MarkerArray` | the table and every object's collision shapes in the base frame, namespaced by object name (`table` for the table): at the first step and whenever an object moved more than [`SCENE_MOVE`] m or [`SCENE_TURN`] rad since the last one (latched) |
//!
//! [`write_trial`] writes a trial of [`run_trial`] in the same layout (its recording:
//! [`trial_recording`]), plus `/planner/iteration` (`skillplan_msgs/msg/PlannerIteration`,
//! each CEM iteration's cost of each skill in order) and a metadata record `trial`.
//!
//! [`run_trial`]: crate::arm::world::run::run_trial

use std::io::{Seek, Write};
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::msgs::{
    BoolMsg, Color, Header, JointState, Marker, MarkerArray, PlannerIteration, StringMsg,
    TfMessage, Transform, TransformStamped, marker_type,
};
use super::{Durability, Log, LogWriter};
use crate::arm::execute::Gripper;
use crate::arm::kinematics::fk_unchecked;
use crate::arm::model::Shape;
use crate::arm::world::run::TrialRun;
use crate::arm::world::{Recording, TaskModel, gripper_from_jaw};
use crate::error::{Error, Result};

/// The joint state topic.
pub const JOINT_STATES: &str = "/joint_states";
/// The transform topic.
pub const TF: &str = "/tf";
/// The latched transform topic.
pub const TF_STATIC: &str = "/tf_static";
/// The gripper command topic (`std_msgs/msg/Bool`, `true` = closed).
pub const GRIPPER_COMMAND: &str = "/gripper/command";
/// The skill label topic (`std_msgs/msg/String`, the skill of the steps from its stamp on;
/// optional: a recording without it is segmented by the spec's predicates).
pub const SKILL: &str = "/skill";
/// The frame [`write_recording`] puts above the robot's base on `/tf_static`.
pub const WORLD: &str = "world";
/// The scene marker topic (`visualization_msgs/msg/MarkerArray`; for viewers, not read).
pub const SCENE: &str = "/scene";
/// The planner trace topic of [`write_trial`] (`skillplan_msgs/msg/PlannerIteration`).
pub const PLANNER_ITERATION: &str = "/planner/iteration";
/// The namespace of the table's markers on [`SCENE`].
pub const TABLE_NS: &str = "table";
/// How far (m) an object moves before [`SCENE`] is written again.
pub const SCENE_MOVE: f64 = 1e-3;
/// How far (rad) an object turns before [`SCENE`] is written again.
pub const SCENE_TURN: f64 = 0.01;

/// How far a quaternion's norm may be from 1 before it is an error.
const UNIT_TOLERANCE: f64 = 1e-3;

/// Options of [`write_recording`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RosWriteOptions {
    /// Stamp of the first step (ns; ROS stamps are wall-clock times).
    pub start_ns: u64,
    /// Write `/gripper/command` (else a reader derives the command from the jaw).
    pub gripper_command: bool,
    /// Write the robot's links on `/tf` (as `robot_state_publisher` does).
    pub robot_links: bool,
}

impl Default for RosWriteOptions {
    fn default() -> Self {
        RosWriteOptions {
            start_ns: 1_700_000_000_000_000_000,
            gripper_command: true,
            robot_links: true,
        }
    }
}

fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

fn tf_of(p: &Isometry3<f64>) -> Transform {
    let t = p.translation.vector;
    let q = p.rotation.coords;
    Transform {
        translation: [t.x, t.y, t.z],
        rotation: [q[0], q[1], q[2], q[3]],
    }
}

/// Colour of the table's markers.
const TABLE_COLOR: Color = [0.55, 0.4, 0.3, 1.0];
/// Colour of fixed objects' markers.
const FIXED_COLOR: Color = [0.45, 0.45, 0.5, 1.0];
/// Colours of movable objects' markers, by object index (cycled): the spec has no colours,
/// and neighbouring objects should not look alike.
const OBJECT_COLORS: [Color; 5] = [
    [0.9, 0.6, 0.1, 1.0],
    [0.2, 0.5, 0.9, 1.0],
    [0.3, 0.75, 0.3, 1.0],
    [0.9, 0.8, 0.1, 1.0],
    [0.6, 0.35, 0.8, 1.0],
];

/// Appends the markers of `shape` at `pose` (base frame) to `out`, numbered on from `id`
/// within `ns`. Boxes, cylinders and spheres are one primitive each; a capsule, which
/// `visualization_msgs` lacks, is its cylinder and the two spheres that cap it; a mesh is
/// a TRIANGLE_LIST of its triangles (in the shape's frame, scale 1; an empty mesh gives
/// nothing).
fn push_shape(
    out: &mut Vec<Marker>,
    header: &Header,
    ns: &str,
    id: &mut i32,
    pose: &Isometry3<f64>,
    shape: &Shape,
    color: Color,
) {
    let mut push = |kind: i32, pose: Isometry3<f64>, scale: [f64; 3], points: Vec<[f64; 3]>| {
        out.push(Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id: *id,
            kind,
            pose: tf_of(&pose),
            scale,
            color,
            points,
            ..Marker::default()
        });
        *id += 1;
    };
    match shape {
        Shape::Box { half_extents: h } => push(
            marker_type::CUBE,
            *pose,
            [2.0 * h.x, 2.0 * h.y, 2.0 * h.z],
            Vec::new(),
        ),
        Shape::Cylinder { radius, length } => push(
            marker_type::CYLINDER,
            *pose,
            [2.0 * radius, 2.0 * radius, *length],
            Vec::new(),
        ),
        Shape::Sphere { radius } => push(marker_type::SPHERE, *pose, [2.0 * radius; 3], Vec::new()),
        Shape::Capsule { radius, length } => {
            let d = 2.0 * radius;
            push(marker_type::CYLINDER, *pose, [d, d, *length], Vec::new());
            for z in [-0.5 * length, 0.5 * length] {
                let end = pose * Isometry3::translation(0.0, 0.0, z);
                push(marker_type::SPHERE, end, [d; 3], Vec::new());
            }
        }
        Shape::Mesh(m) => {
            let points: Vec<[f64; 3]> = m
                .triangles
                .iter()
                .flatten()
                .map(|&v| {
                    let p = m.vertices[v as usize];
                    [p.x, p.y, p.z]
                })
                .collect();
            if !points.is_empty() {
                push(marker_type::TRIANGLE_LIST, *pose, [1.0; 3], points);
            }
        }
    }
}

/// The [`SCENE`] message with `model`'s objects at `objects` (base frame, the spec's order)
/// at stamp `t_ns`: the table's shapes in namespace [`TABLE_NS`], each object's shapes in
/// the namespace of its name, all in the robot's base frame (so that they need no `/tf`
/// lookup of their own); ids count from 0 within a namespace, in shape order (see
/// [`write_recording`] for how shapes become markers).
pub fn scene_markers(model: &TaskModel, objects: &[Isometry3<f64>], t_ns: u64) -> MarkerArray {
    let header = Header::new(t_ns, model.robot().link_name(0));
    let mut markers = Vec::new();
    let table = model.table();
    let mut id = 0;
    for (p, shape) in &table.shapes {
        let pose = table.pose * p;
        push_shape(
            &mut markers,
            &header,
            TABLE_NS,
            &mut id,
            &pose,
            shape,
            TABLE_COLOR,
        );
    }
    for (o, (obj, at)) in model.objects().iter().zip(objects).enumerate() {
        let color = if obj.fixed {
            FIXED_COLOR
        } else {
            OBJECT_COLORS[o % OBJECT_COLORS.len()]
        };
        let mut id = 0;
        for (p, shape, _) in &obj.geometry.shapes {
            let pose = at * p;
            push_shape(
                &mut markers,
                &header,
                &obj.name,
                &mut id,
                &pose,
                shape,
                color,
            );
        }
    }
    MarkerArray { markers }
}

/// Whether `a` is more than [`SCENE_MOVE`] or [`SCENE_TURN`] away from `b`.
fn moved(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    (a.translation.vector - b.translation.vector).norm() > SCENE_MOVE
        || a.rotation.angle_to(&b.rotation) > SCENE_TURN
}

/// Writes `rec`, a recording of `model`'s task, on `w` in the layout of the module doc:
/// `/robot_description`, `/tf_static` (`world -> <base>`, and fixed objects that never move),
/// per step `/joint_states` and `/tf` (the objects in the base frame, and the robot's links
/// when `opts.robot_links`), and `/gripper/command` at the first step and at each change
/// when `opts.gripper_command`; `/scene` ([`scene_markers`]) at the first step and at each
/// step where an object is more than [`SCENE_MOVE`] or [`SCENE_TURN`] from where the last
/// `/scene` showed it.
///
/// Shapes as markers: boxes, cylinders and spheres as CUBE, CYLINDER and SPHERE; a capsule
/// as a CYLINDER and two SPHEREs; a mesh as a TRIANGLE_LIST (sent whole in every `/scene`
/// message, so a mesh's size counts once per step its object moves).
pub fn write_recording<W: Write + Seek>(
    w: &mut LogWriter<W>,
    model: &TaskModel,
    rec: &Recording,
    opts: &RosWriteOptions,
) -> Result<()> {
    let robot = model.robot();
    let base = robot.link_name(0).to_string();
    let names: Vec<String> = robot.q_names().map(String::from).collect();
    let objects = model.objects();
    let stamp = |i: usize| opts.start_ns + ns(rec.time[i] - rec.time[0]);
    let t0 = opts.start_ns;
    let still = |o: usize| rec.objects.iter().all(|p| p[o] == rec.objects[0][o]);
    let on_static: Vec<bool> = (0..objects.len())
        .map(|o| objects[o].fixed && !rec.is_empty() && still(o))
        .collect();
    w.add_topic::<StringMsg>("/robot_description", Durability::TransientLocal, &[])?;
    w.add_topic::<TfMessage>(TF_STATIC, Durability::TransientLocal, &[])?;
    w.add_topic::<JointState>(JOINT_STATES, Durability::Volatile, &[])?;
    w.add_topic::<TfMessage>(TF, Durability::Volatile, &[])?;
    if opts.gripper_command {
        w.add_topic::<BoolMsg>(GRIPPER_COMMAND, Durability::Volatile, &[])?;
    }
    if rec.labels.is_some() {
        w.add_topic::<StringMsg>(SKILL, Durability::Volatile, &[])?;
    }
    // Latched: a late subscriber (or Foxglove after a seek) needs only the last message,
    // which is why every message carries the whole scene, not just what moved.
    w.add_topic::<MarkerArray>(SCENE, Durability::TransientLocal, &[])?;
    w.write(
        "/robot_description",
        t0,
        &StringMsg {
            data: robot.urdf().to_string(),
        },
    )?;
    let mut statics = vec![TransformStamped {
        header: Header::new(t0, WORLD),
        child_frame_id: base.clone(),
        transform: Transform::default(),
    }];
    for (o, obj) in objects.iter().enumerate() {
        if on_static[o] {
            statics.push(TransformStamped {
                header: Header::new(t0, &base),
                child_frame_id: obj.name.clone(),
                transform: tf_of(&rec.objects[0][o]),
            });
        }
    }
    w.write(
        TF_STATIC,
        t0,
        &TfMessage {
            transforms: statics,
        },
    )?;
    let parents = robot.parents();
    let mut links = vec![Isometry3::identity(); robot.num_links()];
    // Where the last `/scene` showed the objects. The scene is written again only when
    // something moved, not at every step: measured on the workshop demonstration of seed 7
    // (783 steps, default options), the file is 285 258 bytes without `/scene`, 313 120
    // with it on change (297 messages) and 342 580 with it at every step. Both are cheap
    // for primitives, but on change costs half as much, and it bounds what a mesh (sent
    // whole in each message) or a scene of many still objects costs by how much moves;
    // what a viewer shows is never more than 1 mm / 0.01 rad off.
    let mut shown: Option<&[Isometry3<f64>]> = None;
    for i in 0..rec.len() {
        let t = stamp(i);
        if let Some(labels) = &rec.labels {
            if i == 0 || labels[i] != labels[i - 1] {
                w.write(
                    SKILL,
                    t,
                    &StringMsg {
                        data: labels[i].clone(),
                    },
                )?;
            }
        }
        if opts.gripper_command && (i == 0 || rec.gripper[i] != rec.gripper[i - 1]) {
            w.write(
                GRIPPER_COMMAND,
                t,
                &BoolMsg {
                    data: rec.gripper[i] == Gripper::Close,
                },
            )?;
        }
        w.write(
            JOINT_STATES,
            t,
            &JointState {
                header: Header::new(t, ""),
                name: names.clone(),
                position: rec.q[i].clone(),
                velocity: Vec::new(),
                effort: Vec::new(),
            },
        )?;
        let mut transforms = Vec::new();
        if opts.robot_links {
            fk_unchecked(robot, &rec.q[i], &mut links);
            for (l, p) in links.iter().enumerate() {
                let Some(par) = parents[l] else { continue };
                transforms.push(TransformStamped {
                    header: Header::new(t, robot.link_name(par)),
                    child_frame_id: robot.link_name(l).into(),
                    transform: tf_of(&links[par].inv_mul(p)),
                });
            }
        }
        for (o, obj) in objects.iter().enumerate() {
            if !on_static[o] {
                transforms.push(TransformStamped {
                    header: Header::new(t, &base),
                    child_frame_id: obj.name.clone(),
                    transform: tf_of(&rec.objects[i][o]),
                });
            }
        }
        w.write(TF, t, &TfMessage { transforms })?;
        let now = rec.objects[i].as_slice();
        if shown.is_none_or(|s| s.iter().zip(now).any(|(a, b)| moved(a, b))) {
            w.write(SCENE, t, &scene_markers(model, now, t))?;
            shown = Some(now);
        }
    }
    Ok(())
}

/// Creates the file `path` with [`write_recording`]'s log of `rec`.
pub fn save_recording(
    path: impl AsRef<Path>,
    model: &TaskModel,
    rec: &Recording,
    opts: &RosWriteOptions,
) -> Result<()> {
    let mut w = LogWriter::create(path)?;
    write_recording(&mut w, model, rec, opts)?;
    w.finish()?;
    Ok(())
}

/// A trial of [`run_trial`] as a recording of `model`'s task, as Python's
/// `TrialResult.recording` makes it: step `i` at `i * trial.dt`, the trial's joints and
/// gripper commands, the objects where the physics had them (the trial's scene at the start,
/// then [`ExecutionReport::trace`]), labelled with the skills that planned the steps.
/// Errors: [`Error::Invalid`] when the trial has no object trace (it must be run with
/// `ExecuteConfig::trace` on) or one of another length than its steps;
/// [`Recording::from_arrays`]'s checks.
///
/// [`run_trial`]: crate::arm::world::run::run_trial
/// [`ExecutionReport::trace`]: crate::arm::execute::ExecutionReport::trace
pub fn trial_recording(model: &TaskModel, trial: &TrialRun) -> Result<Recording> {
    let n = trial.gripper.len();
    let trace = &trial.report.trace;
    if trace.len() + 1 != n {
        let reason = if trace.is_empty() {
            format!(
                "trial of '{}' has {n} steps but no object poses per step: run it with the \
                 physics' trace on (RunConfig.execute.trace = true) to write it as a recording",
                trial.task
            )
        } else {
            format!(
                "trial of '{}' has {n} steps but {} traced object poses (expected {})",
                trial.task,
                trace.len(),
                n.saturating_sub(1)
            )
        };
        return Err(Error::Invalid {
            field: "trial.report.trace",
            reason,
        });
    }
    let time: Vec<f64> = (0..n).map(|i| i as f64 * trial.dt).collect();
    let objects: Vec<Isometry3<f64>> = std::iter::once(&trial.scene)
        .chain(trace)
        .flatten()
        .copied()
        .collect();
    Recording::from_arrays(
        model,
        &time,
        &trial.q,
        &trial.gripper,
        &objects,
        Some(trial.labels.clone()),
    )
}

/// Writes `trial`, a trial of `model`'s task, on `w`: its recording ([`trial_recording`]) as
/// [`write_recording`] writes one, then [`PLANNER_ITERATION`]: per skill in order, per CEM
/// iteration of its executed plan, a message with the skill's name (`action`), its index in
/// the trial (`action_index`), the iteration and its cost. A trial keeps only the cost of an
/// iteration, so the other fields (samples, rejections, mean) are zero or empty. Each
/// skill's iterations are spread evenly over the log time of the steps it planned (a skill
/// that planned none has them all at its start), so that a plot of the cost against log
/// time lines up with the motion. A metadata record `trial` gives the outcome (`task`,
/// `success`, `task_done`, `collisions`, `knocked_over`, `failure`). Errors: those of
/// [`trial_recording`] (before anything is written).
pub fn write_trial<W: Write + Seek>(
    w: &mut LogWriter<W>,
    model: &TaskModel,
    trial: &TrialRun,
    opts: &RosWriteOptions,
) -> Result<()> {
    let rec = trial_recording(model, trial)?;
    write_trial_recording(w, model, trial, &rec, opts)
}

fn write_trial_recording<W: Write + Seek>(
    w: &mut LogWriter<W>,
    model: &TaskModel,
    trial: &TrialRun,
    rec: &Recording,
    opts: &RosWriteOptions,
) -> Result<()> {
    write_recording(w, model, rec, opts)?;
    w.add_topic::<PlannerIteration>(PLANNER_ITERATION, Durability::Volatile, &[])?;
    let last = rec.len() - 1;
    let stamp = |i: usize| opts.start_ns + ns(rec.time[i.min(last)] - rec.time[0]);
    // Skill k planned the steps after `from` up to `from + steps` (step 0, the start, counts
    // to the first skill's label but was not planned).
    let mut from = 0;
    for (k, skill) in trial.skills.iter().enumerate() {
        let (a, b) = (stamp(from), stamp(from + skill.steps));
        let m = skill.costs.len() as u64;
        for (j, &cost) in skill.costs.iter().enumerate() {
            let t = a + (b - a) * j as u64 / m;
            w.write(
                PLANNER_ITERATION,
                t,
                &PlannerIteration {
                    action: skill.name.clone(),
                    action_index: k as u32,
                    iteration: j as u32,
                    cost,
                    ..PlannerIteration::default()
                },
            )?;
        }
        from += skill.steps;
    }
    w.metadata(
        "trial",
        &[
            ("task", trial.task.clone()),
            ("success", trial.success.to_string()),
            ("task_done", trial.task_done.to_string()),
            ("collisions", trial.collisions.to_string()),
            ("knocked_over", trial.knocked_over.to_string()),
            ("failure", trial.failure.clone().unwrap_or_default()),
        ],
    )
}

/// Creates the file `path` with [`write_trial`]'s log of `trial`; a trial that cannot be
/// written (no object trace) is an error before the file is created.
pub fn save_trial(
    path: impl AsRef<Path>,
    model: &TaskModel,
    trial: &TrialRun,
    opts: &RosWriteOptions,
) -> Result<()> {
    let rec = trial_recording(model, trial)?;
    let mut w = LogWriter::create(path)?;
    write_trial_recording(&mut w, model, trial, &rec, opts)?;
    w.finish()?;
    Ok(())
}

/// Reads the MCAP log `path`, recorded as the module doc says, as a recording of `model`'s
/// task. Errors: no `/joint_states` (naming the file and the topic), a topic of another type,
/// a joint of the robot missing from a message or a name the robot does not know, an object
/// of the spec never seen on `/tf` or `/tf_static`, a transform in a frame not linked to the
/// base, and [`Recording::from_arrays`]'s checks (naming the file; a step is a
/// `/joint_states` message).
pub fn read_recording(model: &TaskModel, path: impl AsRef<Path>) -> Result<Recording> {
    recording_from_log(model, &Log::read(path.as_ref())?)
}

/// [`read_recording`] of a log in memory.
pub fn recording_from_log(model: &TaskModel, log: &Log) -> Result<Recording> {
    let path = &log.path;
    let err = |m: String| Error::mcap(path, m);
    log.require::<JointState>(JOINT_STATES)?;
    let states = log.decode::<JointState>(JOINT_STATES)?;
    if states.is_empty() {
        return Err(err(format!("'{JOINT_STATES}' has no message")));
    }
    let robot = model.robot();
    let q_names: Vec<&str> = robot.q_names().collect();
    let dof = q_names.len();
    let stamp_of = |log_time: u64, h: &Header| {
        let s = h.stamp.nanos();
        if s == 0 { log_time } else { s }
    };
    // Joint values and stamps.
    let mut q = Vec::with_capacity(states.len() * dof);
    let mut stamps = Vec::with_capacity(states.len());
    let mut order: Option<(Vec<String>, Vec<Option<usize>>)> = None;
    for (i, (log_time, m)) in states.iter().enumerate() {
        if m.position.len() != m.name.len() {
            return Err(err(format!(
                "'{JOINT_STATES}' message {i}: {} names but {} positions",
                m.name.len(),
                m.position.len()
            )));
        }
        if order.as_ref().is_none_or(|(names, _)| *names != m.name) {
            order = Some((m.name.clone(), joint_map(model, &m.name, i, path)?));
        }
        let map = &order.as_ref().expect("set above").1;
        let mut row = vec![f64::NAN; dof];
        for (k, v) in map.iter().zip(&m.position) {
            if let Some(k) = k {
                row[*k] = *v;
            }
        }
        q.extend(row);
        stamps.push(stamp_of(*log_time, &m.header));
    }
    // Object poses.
    let base = robot.link_name(0);
    let statics: Vec<(u64, TransformStamped)> = log
        .decode::<TfMessage>(TF_STATIC)?
        .into_iter()
        .flat_map(|(_, m)| m.transforms.into_iter().map(|t| (0, t)))
        .collect();
    let dynamic: Vec<(u64, TransformStamped)> = log
        .decode::<TfMessage>(TF)?
        .into_iter()
        .flat_map(|(lt, m)| {
            m.transforms
                .into_iter()
                .map(move |t| (stamp_of(lt, &t.header), t))
        })
        .collect();
    let frame_in_base = |frame: &str| -> Option<Isometry3<f64>> {
        if frame == base {
            return Some(Isometry3::identity());
        }
        statics.iter().find_map(|(_, t)| {
            let p = iso(&t.transform)?;
            if t.header.frame_id == base && t.child_frame_id == frame {
                Some(p)
            } else if t.header.frame_id == frame && t.child_frame_id == base {
                Some(p.inverse())
            } else {
                None
            }
        })
    };
    let n_obj = model.objects().len();
    let mut tracks: Vec<Vec<(u64, Isometry3<f64>)>> = vec![Vec::new(); n_obj];
    for (topic, (t, tf)) in statics
        .iter()
        .map(|s| (TF_STATIC, s))
        .chain(dynamic.iter().map(|d| (TF, d)))
    {
        let Some(o) = model
            .objects()
            .iter()
            .position(|o| o.name == tf.child_frame_id)
        else {
            continue;
        };
        let parent = frame_in_base(&tf.header.frame_id).ok_or_else(|| {
            err(format!(
                "'{topic}' gives object '{}' in frame '{}', which is neither the base frame \
                 '{base}' nor linked to it by '{TF_STATIC}'",
                tf.child_frame_id, tf.header.frame_id
            ))
        })?;
        let pose = iso(&tf.transform).ok_or_else(|| {
            err(format!(
                "'{topic}': object '{}' at {} ns: {:?} is not a rotation quaternion",
                tf.child_frame_id, t, tf.transform.rotation
            ))
        })?;
        tracks[o].push((*t, parent * pose));
    }
    for (o, track) in tracks.iter_mut().enumerate() {
        if track.is_empty() {
            let mut seen: Vec<&str> = dynamic
                .iter()
                .chain(&statics)
                .map(|(_, t)| t.child_frame_id.as_str())
                .collect();
            seen.sort();
            seen.dedup();
            return Err(err(format!(
                "object '{}' of task '{}' never appears on '{TF}' or '{TF_STATIC}' (as a \
                 child_frame_id); frames seen: {}",
                model.objects()[o].name,
                model.spec().name,
                if seen.is_empty() {
                    "none".to_string()
                } else {
                    seen.join(", ")
                }
            )));
        }
        track.sort_by_key(|(t, _)| *t);
    }
    let mut objects = Vec::with_capacity(stamps.len() * n_obj);
    for &s in &stamps {
        for track in &tracks {
            let k = track.partition_point(|(t, _)| *t <= s);
            objects.push(track[k.saturating_sub(1)].1);
        }
    }
    // The gripper command.
    let gripper = if log.channel(GRIPPER_COMMAND).is_some() {
        log.require::<BoolMsg>(GRIPPER_COMMAND)?;
        let cmds = log.decode::<BoolMsg>(GRIPPER_COMMAND)?;
        stamps
            .iter()
            .map(|&s| {
                let k = cmds.partition_point(|(t, _)| *t <= s);
                match k.checked_sub(1).map(|k| cmds[k].1.data) {
                    Some(true) => Gripper::Close,
                    _ => Gripper::Open,
                }
            })
            .collect()
    } else {
        gripper_from_jaw(model, &q)?
    };
    // The labels, when the log has them: each step takes the last label at or before it.
    let labels = if log.channel(SKILL).is_some() {
        log.require::<StringMsg>(SKILL)?;
        let marks = log.decode::<StringMsg>(SKILL)?;
        let first = marks.first().map(|m| m.0);
        if first.is_none_or(|t| t > stamps[0]) {
            return Err(err(format!(
                "'{SKILL}' must label the first step ({} ns); its first message is {}",
                stamps[0],
                first.map_or("missing".to_string(), |t| format!("at {t} ns"))
            )));
        }
        Some(
            stamps
                .iter()
                .map(|&s| {
                    let k = marks.partition_point(|(t, _)| *t <= s);
                    marks[k - 1].1.data.clone()
                })
                .collect(),
        )
    } else {
        None
    };
    let t0 = stamps[0];
    let time: Vec<f64> = stamps
        .iter()
        .map(|&s| (s as i128 - t0 as i128) as f64 * 1e-9)
        .collect();
    Recording::from_arrays(model, &time, &q, &gripper, &objects, labels).map_err(|e| match e {
        Error::Recording { .. } => err(format!("'{JOINT_STATES}' (steps are its messages): {e}")),
        e => e,
    })
}

/// Where each name of a `/joint_states` message goes in `q` (`None`: a mimic or fixed joint
/// of the robot, ignored). Errors: a name the robot does not have, a joint of `q` missing.
fn joint_map(
    model: &TaskModel,
    names: &[String],
    index: usize,
    path: &Path,
) -> Result<Vec<Option<usize>>> {
    let robot = model.robot();
    let q_names: Vec<&str> = robot.q_names().collect();
    let mut map = Vec::with_capacity(names.len());
    for n in names {
        match q_names.iter().position(|q| q == n) {
            Some(k) => map.push(Some(k)),
            None if robot.joint(n).is_some() => map.push(None),
            None => {
                return Err(Error::mcap(
                    path,
                    format!(
                        "'{JOINT_STATES}' message {index} names joint '{n}', which robot '{}' \
                         does not have (its joints: {})",
                        robot.name(),
                        q_names.join(", ")
                    ),
                ));
            }
        }
    }
    let missing: Vec<&str> = q_names
        .iter()
        .enumerate()
        .filter(|(k, _)| !map.contains(&Some(*k)))
        .map(|(_, n)| *n)
        .collect();
    if !missing.is_empty() {
        return Err(Error::mcap(
            path,
            format!(
                "'{JOINT_STATES}' message {index} lacks joint(s) {} of robot '{}'",
                missing.join(", "),
                robot.name()
            ),
        ));
    }
    Ok(map)
}

/// A transform as an isometry; `None` when the quaternion is not within [`UNIT_TOLERANCE`]
/// of unit length (or not finite).
fn iso(t: &Transform) -> Option<Isometry3<f64>> {
    let [x, y, z, w] = t.rotation;
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    if !(n.is_finite() && (n - 1.0).abs() <= UNIT_TOLERANCE) {
        return None;
    }
    let r = if (n - 1.0).abs() <= 1e-12 {
        UnitQuaternion::new_unchecked(q)
    } else {
        UnitQuaternion::new_normalize(q)
    };
    let [a, b, c] = t.translation;
    Some(Isometry3::from_parts(Translation3::new(a, b, c), r))
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::{Point3, Vector3};

    use super::*;
    use crate::arm::mesh::Mesh;

    /// Capsules (which markers lack) become a cylinder and two capping spheres, meshes a
    /// triangle list in the shape's frame; ids count on within the namespace.
    #[test]
    fn capsules_and_meshes_become_markers() {
        let header = Header::new(5, "base_link");
        let pose = Isometry3::translation(1.0, 2.0, 3.0);
        let mut out = Vec::new();
        let mut id = 0;
        let capsule = Shape::Capsule {
            radius: 0.1,
            length: 0.4,
        };
        push_shape(&mut out, &header, "o", &mut id, &pose, &capsule, [1.0; 4]);
        let kinds: Vec<i32> = out.iter().map(|m| m.kind).collect();
        assert_eq!(
            kinds,
            [
                marker_type::CYLINDER,
                marker_type::SPHERE,
                marker_type::SPHERE
            ]
        );
        assert_eq!(out[0].scale, [0.2, 0.2, 0.4]);
        assert_eq!(out[1].pose.translation, [1.0, 2.0, 2.8]);
        assert_eq!(out[2].pose.translation, [1.0, 2.0, 3.2]);
        let mesh = Shape::Mesh(Arc::new(Mesh {
            source: "tri.stl".into(),
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(1.0, 0.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
            ],
            triangles: vec![[0, 2, 1]],
        }));
        push_shape(&mut out, &header, "o", &mut id, &pose, &mesh, [1.0; 4]);
        let m = out.last().unwrap();
        assert_eq!(
            (m.kind, m.id, m.scale),
            (marker_type::TRIANGLE_LIST, 3, [1.0; 3])
        );
        assert_eq!(
            m.points,
            [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]
        );
        let boxed = Shape::Box {
            half_extents: Vector3::new(0.1, 0.2, 0.3),
        };
        push_shape(&mut out, &header, "o", &mut id, &pose, &boxed, [1.0; 4]);
        assert_eq!(out.last().unwrap().scale, [0.2, 0.4, 0.6]);
        assert!(out.iter().all(|m| m.header == header && m.ns == "o"));
    }
}
