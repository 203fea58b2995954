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
//! what is expected and the reader can be tested by round trip.

use std::io::{Seek, Write};
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::msgs::{BoolMsg, Header, JointState, StringMsg, TfMessage, Transform, TransformStamped};
use super::{Durability, Log, LogWriter};
use crate::arm::execute::Gripper;
use crate::arm::kinematics::fk_unchecked;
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

/// Writes `rec`, a recording of `model`'s task, on `w` in the layout of the module doc:
/// `/robot_description`, `/tf_static` (`world -> <base>`, and fixed objects that never move),
/// per step `/joint_states` and `/tf` (the objects in the base frame, and the robot's links
/// when `opts.robot_links`), and `/gripper/command` at the first step and at each change
/// when `opts.gripper_command`.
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
