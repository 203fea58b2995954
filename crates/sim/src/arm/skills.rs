//! Arm skills: scripted noisy demonstrations, predicates, segmentation, features, learning.
//!
//! Two tasks ([`Task`]): the assembly task on the WAM (APPROACH, GRASP, ALIGN, PLACE,
//! RELEASE, DISENGAGE of the link, ALIGN and PLACE about the node) and the workshop task on
//! the UR5 (APPROACH, GRASP, LIFT of the sander, LIFT about the vise). In both workcells
//! object 0 is the skill's own object (link, sander) and object 1 the target (node, vise).
//!
//! Demonstrations ([`demonstrate`]): a scripted teleoperator moves the grasp frame toward
//! skill-specific goal poses relative to the objects, the way a person with a hand
//! controller would: minimum-jerk progress with a random speed, smooth noise (two random
//! sinusoids per axis) that fades as the target nears (so grasps and mates are precise),
//! hesitations (pauses part way), random via points (approach directions), random
//! pre-grasp heights and align distances, from random start poses (IK with restarts) and
//! random placements ([`Workcell::random_assembly`] / [`Workcell::random_workshop`]). Each
//! step is tracked by IK from the previous configuration. The whole trajectory then runs in
//! rapier ([`execute`]): a demonstration counts only if the physics agrees (assembly: the
//! link mated to the node and released, workshop: the sander held above the vise; no
//! robot-scene contact, nothing knocked over), otherwise it is redrawn (up to
//! [`DemoConfig::max_attempts`]).
//!
//! Per-step object poses and the grasp/mate predicates come from a kinematic replica of the
//! world that applies `execute`'s rules (the jaw's motion at its velocity limit, a grasp
//! when both fingers are within 2 mm of the object, the object following the grasp frame,
//! a mate within 5 mm and 0.05 rad); `execute` reports only the end of a run, so the
//! replica's end state is checked against rapier's (object positions within
//! [`DemoConfig::replica_tolerance`], same grasp and mates) and a demonstration that
//! disagrees is redrawn.
//!
//! Predicates ([`PREDICATES`]): `closed` (gripper command), `grasped` (object 0 held),
//! `mated` (a link end locked to a node face), `near` (the grasp frame within 2.5 cm of
//! object 0's grasp axis horizontally, at most 0.2 m above its grasp point and within
//! 0.3 rad of one of its symmetric top-down grasps), `jaw_open` (fingers fully open),
//! `lifted` (object 0 more than 5 mm above its resting height), `near_target` (a male end of
//! the held link within 3 cm of a node face; never for the workshop). Rules
//! ([`Task::segmenter`]), first match wins: assembly DISENGAGE = mated, open, jaw open;
//! RELEASE = mated, open; PLACE = mated, or grasped and near the target; ALIGN = grasped and
//! lifted; GRASP = closed, or near; APPROACH otherwise. Workshop: LIFT = grasped and lifted;
//! GRASP = closed, or near; APPROACH otherwise.
//!
//! Features ([`ArmSkill::feature_names`]) of a step: time in the skill (s), gripper command
//! (0 open, 1 closed), the grasp frame's pose in the (canonical) frame of the skill's object:
//! `dx, dy, dz` (m), `dist` (m), the quaternion `qx, qy, qz, qw` of its rotation *from the
//! object's reference top-down grasp* (so that a demonstrated grasp is near the identity and
//! the sign canonicalisation `qw >= 0` never flips inside the data), and the grasp frame's
//! speed (m/s, the per-step change that tells moving from hovering). APPROACH, GRASP,
//! RELEASE, DISENGAGE are about object 0; ALIGN, PLACE, LIFT about object 1, and there the
//! pose is not the grasp frame's but the held object's: its symmetric top-down grasp nearest
//! the grasp frame ([`nearest_grasp`], rigid with object 0), so that where the link's end
//! or the sander sits relative to the target does not depend on where the hand holds it.
//!
//! Symmetries ([`object_frame_features`]): the link's eight-way grasp symmetry (turns by
//! multiples of 90 degrees about its long axis, times the end-for-end flip), the node's 24
//! cube rotations (the face pointing up, then the horizontal face pointing toward the grasp
//! frame becomes +x), the sander's and the vise's 180-degree turn about z, and the
//! two-finger gripper's own 180-degree turn about its z axis. Of the candidate frames the
//! one whose relative rotation is closest to the reference grasp (largest trace) is used
//! (the node: its candidates are fixed by position first).

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use skillplan_core::gmm::{GmmConfig, Rows};
use skillplan_core::rng;
use skillplan_core::segment::{PredicateTable, Rule, Segmenter};
use skillplan_core::skill::{SkillLibrary, SkillModel};

use super::execute::{ExecuteConfig, ExecutionReport, Gripper, execute};
use super::kinematics::{IkConfig, fk_unchecked, ik};
use super::model::Robot;
use super::scene::{
    LINK_END, LINK_SIZE, NODE_SIZE, ObjectKind, SANDER_BODY, SANDER_HANDLE, TABLE_TOP, VISE_SIZE,
    Workcell,
};
use crate::error::{Error, Result};

/// Second word of the demonstrator's streams (`rng::stream(seed, DEMO_STREAM, demo, attempt)`).
pub const DEMO_STREAM: u64 = (1 << 63) + 0x4144;
/// Time of one demonstration step (s), also the execution step.
pub const DEMO_DT: f64 = 0.01;
/// Grasp point of the sander in its frame: on the handle's axis, 0.135 above the centre
/// (the palm, 0.025 above the grasp frame, clears the handle's top at 0.15).
pub const SANDER_GRASP_Z: f64 = 0.135;

/// The two tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Task {
    /// Link onto node, on the WAM.
    Assembly,
    /// Sander over the vise, on the UR5.
    Workshop,
}

/// The skills of both tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ArmSkill {
    /// To a pre-grasp pose above object 0.
    Approach,
    /// Down to the grasp pose and close.
    Grasp,
    /// Lift the link and line its end up with a node face.
    Align,
    /// Push the link's end onto the face (mate).
    Place,
    /// Open the gripper.
    Release,
    /// Retreat from the mated link.
    Disengage,
    /// Lift the sander and hold it above the vise.
    Lift,
}

impl ArmSkill {
    /// Every skill.
    pub const ALL: [ArmSkill; 7] = [
        ArmSkill::Approach,
        ArmSkill::Grasp,
        ArmSkill::Align,
        ArmSkill::Place,
        ArmSkill::Release,
        ArmSkill::Disengage,
        ArmSkill::Lift,
    ];

    /// The name in skill libraries.
    pub fn name(self) -> &'static str {
        match self {
            ArmSkill::Approach => "APPROACH",
            ArmSkill::Grasp => "GRASP",
            ArmSkill::Align => "ALIGN",
            ArmSkill::Place => "PLACE",
            ArmSkill::Release => "RELEASE",
            ArmSkill::Disengage => "DISENGAGE",
            ArmSkill::Lift => "LIFT",
        }
    }

    /// The skill named `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// Which object's frame the features are in: 0 (the skill's object) or 1 (the target).
    pub fn frame_object(self) -> usize {
        match self {
            ArmSkill::Align | ArmSkill::Place | ArmSkill::Lift => 1,
            _ => 0,
        }
    }

    /// The gripper command the skill starts with.
    pub fn start_gripper(self) -> Gripper {
        match self {
            ArmSkill::Approach | ArmSkill::Grasp | ArmSkill::Release | ArmSkill::Disengage => {
                Gripper::Open
            }
            ArmSkill::Align | ArmSkill::Place | ArmSkill::Lift => Gripper::Close,
        }
    }

    /// Feature names (column order) for a task: `time, gripper`, the grasp frame in the
    /// frame object's canonical frame (`<obj>_dx .. <obj>_qw`), `ee_speed`.
    pub fn feature_names(self, task: Task) -> Vec<String> {
        let obj = task.object_names()[self.frame_object()];
        let mut v = vec!["time".to_string(), "gripper".to_string()];
        v.extend(
            ["dx", "dy", "dz", "dist", "qx", "qy", "qz", "qw"]
                .iter()
                .map(|f| format!("{obj}_{f}")),
        );
        v.push("ee_speed".to_string());
        v
    }
}

/// Number of features of every arm skill.
pub const N_FEATURES: usize = 11;

impl Task {
    /// Its name (`assembly`, `workshop`), as the CLI, files and Python use it.
    pub fn name(self) -> &'static str {
        match self {
            Task::Assembly => "assembly",
            Task::Workshop => "workshop",
        }
    }

    /// The task of that name ([`Task::name`]).
    pub fn from_name(name: &str) -> Option<Task> {
        [Task::Assembly, Task::Workshop]
            .into_iter()
            .find(|t| t.name() == name)
    }

    /// The skills in order.
    pub fn skills(self) -> &'static [ArmSkill] {
        match self {
            Task::Assembly => &[
                ArmSkill::Approach,
                ArmSkill::Grasp,
                ArmSkill::Align,
                ArmSkill::Place,
                ArmSkill::Release,
                ArmSkill::Disengage,
            ],
            Task::Workshop => &[ArmSkill::Approach, ArmSkill::Grasp, ArmSkill::Lift],
        }
    }

    /// Names of object 0 and object 1.
    pub fn object_names(self) -> [&'static str; 2] {
        match self {
            Task::Assembly => ["link", "node"],
            Task::Workshop => ["sander", "vise"],
        }
    }

    /// The robot of the task (WAM for assembly, UR5 for the workshop).
    pub fn robot(self) -> Result<Robot> {
        match self {
            Task::Assembly => super::wam7(),
            Task::Workshop => super::ur5(),
        }
    }

    /// A random workcell of the task.
    pub fn random_cell(self, seed: u64) -> Result<Workcell> {
        match self {
            Task::Assembly => Workcell::random_assembly(seed),
            Task::Workshop => Workcell::random_workshop(seed),
        }
    }

    /// A joint configuration to seed IK of top-down poses above the table.
    pub fn ik_seed(self) -> Vec<f64> {
        match self {
            Task::Assembly => vec![0.0, 0.7, 0.0, 1.9, 0.0, 0.55, 0.0, 0.05],
            Task::Workshop => vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0425],
        }
    }

    /// The predicate segmenter (module doc).
    pub fn segmenter(self, min_len: usize) -> Result<Segmenter> {
        let rules = match self {
            Task::Assembly => vec![
                Rule::new("DISENGAGE")
                    .when("mated", true)
                    .when("closed", false)
                    .when("jaw_open", true),
                Rule::new("RELEASE")
                    .when("mated", true)
                    .when("closed", false),
                Rule::new("PLACE").when("mated", true),
                Rule::new("PLACE")
                    .when("grasped", true)
                    .when("near_target", true),
                Rule::new("ALIGN")
                    .when("grasped", true)
                    .when("lifted", true),
                Rule::new("GRASP").when("closed", true),
                Rule::new("GRASP").when("near", true),
                Rule::new("APPROACH"),
            ],
            Task::Workshop => vec![
                Rule::new("LIFT").when("grasped", true).when("lifted", true),
                Rule::new("GRASP").when("closed", true),
                Rule::new("GRASP").when("near", true),
                Rule::new("APPROACH"),
            ],
        };
        Ok(Segmenter::new(&PREDICATES, rules, min_len)?)
    }
}

/// Names of the predicates, in [`Predicates::values`] order.
pub const PREDICATES: [&str; 7] = [
    "closed",
    "grasped",
    "mated",
    "near",
    "jaw_open",
    "lifted",
    "near_target",
];

/// Predicates of one step (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Predicates {
    /// Gripper command is close.
    pub closed: bool,
    /// Object 0 is held.
    pub grasped: bool,
    /// A link end is locked to a node face.
    pub mated: bool,
    /// The grasp frame is near object 0's grasp.
    pub near: bool,
    /// The fingers are fully open.
    pub jaw_open: bool,
    /// Object 0 is lifted off the table.
    pub lifted: bool,
    /// The held link's end is near a node face.
    pub near_target: bool,
}

impl Predicates {
    /// In [`PREDICATES`] order.
    pub fn values(&self) -> [bool; 7] {
        [
            self.closed,
            self.grasped,
            self.mated,
            self.near,
            self.jaw_open,
            self.lifted,
            self.near_target,
        ]
    }
}

// ---------------------------------------------------------------------------------------
// Object frames and symmetries.

fn rot_from_columns(x: Vector3<f64>, y: Vector3<f64>, z: Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The reference grasp of an object kind, in its canonical frame: top down (grasp z along
/// the object's -z), the fingers closing along the object's x (node: along y, across the
/// link that lies along the node's +x).
pub fn reference_grasp(kind: ObjectKind) -> UnitQuaternion<f64> {
    match kind {
        ObjectKind::Node => rot_from_columns(-Vector3::x(), Vector3::y(), -Vector3::z()),
        _ => rot_from_columns(Vector3::y(), Vector3::x(), -Vector3::z()),
    }
}

/// Rotations (in the object's frame) that leave the object's shape unchanged and are used
/// to canonicalise its frame (module doc; the node's come from [`canonical_frame`]).
fn symmetries(kind: ObjectKind) -> Vec<UnitQuaternion<f64>> {
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    match kind {
        ObjectKind::Link => {
            let mut v = Vec::with_capacity(8);
            for flip in [UnitQuaternion::identity(), rz] {
                for k in 0..4 {
                    v.push(
                        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), k as f64 * FRAC_PI_2)
                            * flip,
                    );
                }
            }
            v
        }
        ObjectKind::Sander | ObjectKind::Vise => vec![UnitQuaternion::identity(), rz],
        ObjectKind::Node => vec![UnitQuaternion::identity()],
    }
}

/// The canonical frame of an object for a grasp frame at `ee` (both in the base frame) and
/// the gripper's symmetric variant of `ee`: returns `(object frame, grasp frame)`.
pub fn canonical_frame(
    kind: ObjectKind,
    object: &Isometry3<f64>,
    ee: &Isometry3<f64>,
) -> (Isometry3<f64>, Isometry3<f64>) {
    let base_frames: Vec<Isometry3<f64>> = match kind {
        ObjectKind::Node => {
            // Up: the cube axis nearest world z; x: the horizontal axis toward the grasp frame.
            let axes: Vec<Vector3<f64>> = (0..6)
                .map(|k| {
                    let mut a = Vector3::zeros();
                    a[k / 2] = if k % 2 == 0 { 1.0 } else { -1.0 };
                    object.rotation * a
                })
                .collect();
            let up = *axes
                .iter()
                .max_by(|a, b| a.z.total_cmp(&b.z))
                .expect("six axes");
            let mut to = ee.translation.vector - object.translation.vector;
            to -= up * up.dot(&to);
            if to.norm() < 1e-9 {
                to = axes[0] - up * up.dot(&axes[0]);
            }
            let x = *axes
                .iter()
                .filter(|a| a.dot(&up).abs() < 0.5)
                .max_by(|a, b| a.dot(&to).total_cmp(&b.dot(&to)))
                .expect("four horizontal axes");
            vec![Isometry3::from_parts(
                object.translation,
                rot_from_columns(x, up.cross(&x), up),
            )]
        }
        _ => symmetries(kind)
            .into_iter()
            .map(|s| Isometry3::from_parts(object.translation, object.rotation * s))
            .collect(),
    };
    let reference = reference_grasp(kind);
    let flip = Isometry3::rotation(Vector3::z() * PI);
    let mut best: Option<(f64, Isometry3<f64>, Isometry3<f64>)> = None;
    for f in &base_frames {
        for g in [Isometry3::identity(), flip] {
            let e = ee * g;
            let rel = f.rotation.inverse() * e.rotation;
            let score = (reference.inverse() * rel)
                .to_rotation_matrix()
                .matrix()
                .trace();
            if best.as_ref().is_none_or(|(b, _, _)| score > *b + 1e-12) {
                best = Some((score, *f, e));
            }
        }
    }
    let (_, f, e) = best.expect("at least one candidate");
    (f, e)
}

/// `dx, dy, dz, dist, qx, qy, qz, qw` of the grasp frame `ee` in the canonical frame of an
/// object of kind `kind` at `object` (module doc); `qw >= 0`.
pub fn object_frame_features(
    kind: ObjectKind,
    object: &Isometry3<f64>,
    ee: &Isometry3<f64>,
) -> [f64; 8] {
    let (f, e) = canonical_frame(kind, object, ee);
    let rel = f.inverse() * e;
    let p = rel.translation.vector;
    let q = reference_grasp(kind).inverse() * rel.rotation;
    let mut c = q.coords; // (x, y, z, w)
    if c.w < 0.0 {
        c = -c;
    }
    [p.x, p.y, p.z, p.norm(), c.x, c.y, c.z, c.w]
}

/// The features of one step of skill `skill` (`N_FEATURES` values appended to `out`).
pub fn push_features(
    task: Task,
    skill: ArmSkill,
    time: f64,
    gripper: Gripper,
    ee: &Isometry3<f64>,
    speed: f64,
    objects: &[Isometry3<f64>],
    out: &mut Vec<f64>,
) {
    let i = skill.frame_object();
    let kind = task_kinds(task)[i];
    out.push(time);
    out.push(gripper_value(gripper));
    if i == 0 {
        out.extend(object_frame_features(kind, &objects[0], ee));
    } else {
        // The held object's pose, as the grasp of it nearest the grasp frame.
        let held = nearest_grasp(task, &objects[0], ee);
        out.extend(object_frame_features(kind, &objects[1], &held));
    }
    out.push(speed);
}

/// 0 for open, 1 for closed.
pub fn gripper_value(g: Gripper) -> f64 {
    match g {
        Gripper::Open => 0.0,
        Gripper::Close => 1.0,
    }
}

/// Kinds of object 0 and object 1 of a task.
pub fn task_kinds(task: Task) -> [ObjectKind; 2] {
    match task {
        Task::Assembly => [ObjectKind::Link, ObjectKind::Node],
        Task::Workshop => [ObjectKind::Sander, ObjectKind::Vise],
    }
}

/// Half the width the jaw holds object 0 at (link: half its side, sander: the handle's
/// radius).
pub fn hold_half_width(task: Task) -> f64 {
    match task {
        Task::Assembly => 0.5 * LINK_SIZE[0],
        Task::Workshop => SANDER_HANDLE[0],
    }
}

/// Grasp point of object 0 in its frame.
pub fn grasp_point(task: Task) -> Vector3<f64> {
    match task {
        Task::Assembly => Vector3::zeros(),
        Task::Workshop => Vector3::new(0.0, 0.0, SANDER_GRASP_Z),
    }
}

/// The symmetric top-down grasp of object 0 (at `object`) nearest the orientation of `ee`.
pub fn nearest_grasp(task: Task, object: &Isometry3<f64>, ee: &Isometry3<f64>) -> Isometry3<f64> {
    let kind = task_kinds(task)[0];
    // Only turns about the vertical keep a top-down grasp top down: use the yaw-symmetric
    // candidates of the object's frame.
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    let reference = reference_grasp(kind);
    let mut best: Option<(f64, Isometry3<f64>)> = None;
    for s in [UnitQuaternion::identity(), rz] {
        for g in [UnitQuaternion::identity(), rz] {
            let r = object.rotation * s * reference * g;
            let score = (r.inverse() * ee.rotation)
                .to_rotation_matrix()
                .matrix()
                .trace();
            if best.as_ref().is_none_or(|(b, _)| score > *b + 1e-12) {
                let p = object * Point3::from(grasp_point(task));
                best = Some((
                    score,
                    Isometry3::from_parts(Translation3::from(p.coords), r),
                ));
            }
        }
    }
    best.expect("candidates").1
}

/// Whether `ee` is near object 0's grasp (module doc).
pub fn is_near(task: Task, object: &Isometry3<f64>, ee: &Isometry3<f64>) -> bool {
    let g = nearest_grasp(task, object, ee);
    let d = ee.translation.vector - g.translation.vector;
    let horizontal = d.xy().norm();
    let angle = g.rotation.angle_to(&ee.rotation);
    horizontal < 0.025 && d.z > -0.01 && d.z < 0.2 && angle < 0.3
}

fn rest_height(task: Task) -> f64 {
    TABLE_TOP + task_kinds(task)[0].rest_height()
}

/// A male end of a link at `link` within `dist` of a node face at `node`, normals opposed
/// within `angle` and twist within `angle` of a multiple of 90 degrees: the link's pose
/// frame in the base frame snapped to the mate, if any.
pub fn mate_check(
    link: &Isometry3<f64>,
    node: &Isometry3<f64>,
    dist: f64,
    angle: f64,
) -> Option<Isometry3<f64>> {
    for male in ObjectKind::Link.mates() {
        let m = link * male.frame;
        for face in ObjectKind::Node.mates() {
            let f = node * face.frame;
            let rel = f.inverse() * m;
            if rel.translation.vector.norm() > dist {
                continue;
            }
            let zm = rel.rotation * Vector3::z();
            if zm.angle(&-Vector3::z()) > angle {
                continue;
            }
            let xm = rel.rotation * Vector3::x();
            let twist = xm.y.atan2(xm.x);
            let k = (twist / FRAC_PI_2).round();
            if (twist - k * FRAC_PI_2).abs() > angle {
                continue;
            }
            let snapped = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k * FRAC_PI_2)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
            // Link pose with its male frame exactly at f * snapped.
            return Some(
                f * Isometry3::from_parts(Translation3::identity(), snapped) * male.frame.inverse(),
            );
        }
    }
    None
}

/// Distance of the nearest male end of the link to the nearest horizontal node face centre.
pub fn end_to_face(link: &Isometry3<f64>, node: &Isometry3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    for male in ObjectKind::Link.mates() {
        let m = link * male.frame;
        for face in ObjectKind::Node.mates() {
            let f = node * face.frame;
            let n = f.rotation * Vector3::z();
            if n.z.abs() > 0.5 {
                continue;
            }
            best = best.min((m.translation.vector - f.translation.vector).norm());
        }
    }
    best
}

/// Where a link at `link` lies when mated to the node at `node` the way the demonstrator
/// does it: on the horizontal node face toward the link, level on the table, with the end
/// that needs the least turn about z. Returns the mated link pose and the face's outward
/// normal (base frame).
pub fn mated_link_pose(
    link: &Isometry3<f64>,
    node: &Isometry3<f64>,
) -> (Isometry3<f64>, Vector3<f64>) {
    let n = node_side_faces(link, node)[0];
    (mated_link_pose_on(link, node, &n), n)
}

/// The outward normals (base frame) of the node's four horizontal faces, the one most
/// toward the link first, then in decreasing order of that.
pub fn node_side_faces(link: &Isometry3<f64>, node: &Isometry3<f64>) -> [Vector3<f64>; 4] {
    let to_link = (link.translation.vector - node.translation.vector).xy();
    let mut faces =
        [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()].map(|a| node.rotation * a);
    faces.sort_by(|a, b| b.xy().dot(&to_link).total_cmp(&a.xy().dot(&to_link)));
    faces
}

/// Where a link at `link` lies when mated to the node at `node` on the horizontal face with
/// outward normal `n`: level on the table, with the end that needs the least turn about z.
pub fn mated_link_pose_on(
    link: &Isometry3<f64>,
    node: &Isometry3<f64>,
    n: &Vector3<f64>,
) -> Isometry3<f64> {
    let n = *n;
    let axis = link.rotation * Vector3::y();
    let (mut best_delta, mut best_abs) = (0.0, f64::INFINITY);
    for e in [axis, -axis] {
        let delta = (e.x * -n.y - e.y * -n.x).atan2(e.x * -n.x + e.y * -n.y);
        if delta.abs() < best_abs {
            best_abs = delta.abs();
            best_delta = delta;
        }
    }
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), best_delta);
    let mut y = turn * axis;
    y.z = 0.0;
    let y = y.normalize();
    let z = Vector3::z();
    let centre = node.translation.vector + n * (0.5 * NODE_SIZE + LINK_END);
    Isometry3::from_parts(
        Translation3::new(
            centre.x,
            centre.y,
            TABLE_TOP + ObjectKind::Link.rest_height(),
        ),
        rot_from_columns(y.cross(&z), y, z),
    )
}

// ---------------------------------------------------------------------------------------
// The kinematic replica of the world (execute's rules).

/// Object state along a demonstration or a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldState {
    /// Object poses (base frame), in workcell order.
    pub objects: Vec<Isometry3<f64>>,
    /// Object 0's pose in the grasp frame while held.
    pub grasp: Option<Isometry3<f64>>,
    /// Whether a link end is locked to a node face.
    pub mated: bool,
    /// The jaw's opening (the finger joint's value).
    pub jaw: f64,
}

/// The replica: jaw motion, grasp, follow, mate (module doc).
#[derive(Clone, Debug)]
pub struct Replica {
    task: Task,
    jaw_limits: (f64, f64, f64),
    jaw_index: usize,
}

impl Replica {
    /// For `task` on `robot`. Errors: a robot without a finger joint.
    pub fn new(task: Task, robot: &Robot) -> Result<Replica> {
        let finger = (0..robot.num_links())
            .find(|&l| robot.link_name(l).contains("finger") && robot.q_indices()[l].is_some())
            .ok_or(Error::Invalid {
                field: "robot",
                reason: "no finger joint".into(),
            })?;
        let k = robot.q_indices()[finger].expect("movable");
        let lim = robot.q_limits().nth(k).expect("q index");
        Ok(Replica {
            task,
            jaw_limits: (lim.lower, lim.upper, lim.velocity),
            jaw_index: k,
        })
    }

    /// The `q` index of the jaw.
    pub fn jaw_index(&self) -> usize {
        self.jaw_index
    }

    /// The fully open jaw.
    pub fn jaw_open(&self) -> f64 {
        self.jaw_limits.1
    }

    /// One step: the jaw moves by the command, object 0 is grasped or follows `ee`,
    /// released objects stay, a link end near a node face locks.
    pub fn step(&self, s: &mut WorldState, cmd: Gripper, ee: &Isometry3<f64>, dt: f64) {
        let (lo, hi, v) = self.jaw_limits;
        match cmd {
            Gripper::Open => {
                s.jaw = (s.jaw + v * dt).min(hi);
                s.grasp = None;
            }
            Gripper::Close if s.grasp.is_some() => {}
            Gripper::Close => s.jaw = (s.jaw - v * dt).max(lo),
        }
        if let Some(rel) = s.grasp {
            s.objects[0] = ee * rel;
        } else if cmd == Gripper::Close && !s.mated {
            let half = hold_half_width(self.task);
            let g = s.objects[0] * Point3::from(grasp_point(self.task));
            let local = ee.inverse() * g;
            // Both fingers within 2 mm: the object is centred between them (across the
            // jaw) within the finger pads' extent.
            if s.jaw - half <= 0.002 + 1e-12
                && local.y.abs() < 0.002
                && local.x.abs() < 0.011
                && local.z.abs() < 0.02
            {
                s.grasp = Some(ee.inverse() * s.objects[0]);
            }
        }
        if self.task == Task::Assembly && !s.mated {
            if let Some(snapped) = mate_check(&s.objects[0], &s.objects[1], 0.005, 0.05) {
                s.mated = true;
                if s.grasp.is_none() {
                    s.objects[0] = snapped;
                }
            }
        }
    }

    /// The predicates of a state with the grasp frame at `ee` and command `cmd`.
    pub fn predicates(&self, s: &WorldState, cmd: Gripper, ee: &Isometry3<f64>) -> Predicates {
        Predicates {
            closed: cmd == Gripper::Close,
            grasped: s.grasp.is_some(),
            mated: s.mated,
            near: is_near(self.task, &s.objects[0], ee),
            jaw_open: s.jaw >= self.jaw_limits.1 - 1e-3,
            lifted: s.objects[0].translation.z > rest_height(self.task) + 0.005,
            near_target: self.task == Task::Assembly
                && s.grasp.is_some()
                && end_to_face(&s.objects[0], &s.objects[1]) < 0.03,
        }
    }
}

// ---------------------------------------------------------------------------------------
// Demonstrations.

/// One recorded step.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoStep {
    /// Time since the start (s).
    pub time: f64,
    /// Joint values (the jaw entry is the replica's jaw).
    pub q: Vec<f64>,
    /// Grasp frame pose (base frame).
    pub ee: Isometry3<f64>,
    /// Gripper command.
    pub gripper: Gripper,
    /// Object poses (the replica's).
    pub objects: Vec<Isometry3<f64>>,
    /// Predicates.
    pub predicates: Predicates,
}

/// A demonstration of a whole task.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// The task.
    pub task: Task,
    /// The workcell at the start.
    pub cell: Workcell,
    /// The steps, `DEMO_DT` apart.
    pub steps: Vec<DemoStep>,
    /// What rapier made of it.
    pub report: ExecutionReport,
    /// Attempts drawn before this one succeeded (1 = the first).
    pub attempts: usize,
}

/// Settings of the demonstrator.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoConfig {
    /// Amplitude of the position noise far from a target (m).
    pub noise: f64,
    /// Amplitude of the orientation noise far from a target (rad).
    pub angle_noise: f64,
    /// Probability of a hesitation in a move.
    pub hesitation: f64,
    /// Attempts per demonstration before giving up.
    pub max_attempts: usize,
    /// Largest gap between the replica's and rapier's final object positions (m).
    pub replica_tolerance: f64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            noise: 0.02,
            angle_noise: 0.08,
            hesitation: 0.4,
            max_attempts: 8,
            replica_tolerance: 0.01,
        }
    }
}

struct Teleop<'a> {
    task: Task,
    cell: &'a Workcell,
    robot: &'a Robot,
    grasp_link: usize,
    replica: Replica,
    cfg: &'a DemoConfig,
    rng: rng::StreamRng,
    q: Vec<f64>,
    pose: Isometry3<f64>,
    state: WorldState,
    cmd: Gripper,
    steps: Vec<DemoStep>,
    poses: Vec<Isometry3<f64>>,
    ik: IkConfig,
}

/// A failed attempt (redrawn).
#[derive(Debug)]
struct Retry(String);

impl<'a> Teleop<'a> {
    fn record(&mut self) {
        let predicates = self.replica.predicates(&self.state, self.cmd, &self.pose);
        self.steps.push(DemoStep {
            time: self.steps.len() as f64 * DEMO_DT,
            q: self.q.clone(),
            ee: self.pose,
            gripper: self.cmd,
            objects: self.state.objects.clone(),
            predicates,
        });
    }

    /// Tracks `target` by IK from the current configuration and steps the replica.
    fn go(&mut self, target: &Isometry3<f64>) -> std::result::Result<(), Retry> {
        let sol = ik(self.robot, self.grasp_link, target, &self.q, &self.ik)
            .map_err(|e| Retry(format!("ik: {e}")))?;
        let mut q = sol.q;
        q[self.replica.jaw_index] = self.state.jaw;
        let limits: Vec<_> = self.robot.q_limits().collect();
        for (k, l) in limits.iter().enumerate() {
            if k != self.replica.jaw_index && (q[k] - self.q[k]).abs() > l.velocity * DEMO_DT * 1.5
            {
                return Err(Retry(format!("joint {k} too fast")));
            }
        }
        self.q = q;
        fk_unchecked(self.robot, &self.q, &mut self.poses);
        self.pose = self.poses[self.grasp_link];
        self.replica
            .step(&mut self.state, self.cmd, &self.pose, DEMO_DT);
        self.q[self.replica.jaw_index] = self.state.jaw;
        self.record();
        Ok(())
    }

    /// Looks at the world: runs the trajectory so far in rapier and takes the poses of the
    /// objects not held from it (a person sees where things are).
    fn observe(&mut self) -> std::result::Result<(), Retry> {
        let mut rows = Vec::with_capacity(self.steps.len() * self.q.len());
        for s in &self.steps {
            rows.extend_from_slice(&s.q);
        }
        let grip: Vec<Gripper> = self.steps.iter().map(|s| s.gripper).collect();
        let report = execute(
            self.robot,
            self.cell,
            &rows,
            &grip,
            DEMO_DT,
            &ExecuteConfig::default(),
        )
        .map_err(|e| Retry(e.to_string()))?;
        for (i, p) in report.final_poses.iter().enumerate() {
            if !(i == 0 && self.state.grasp.is_some()) {
                self.state.objects[i] = *p;
            }
        }
        Ok(())
    }

    fn hold_r(&mut self, cmd: Gripper, lo: f64, hi: f64) -> std::result::Result<(), Retry> {
        let seconds = self.rng.random_range(lo..hi);
        self.hold(cmd, seconds)
    }

    fn hold(&mut self, cmd: Gripper, seconds: f64) -> std::result::Result<(), Retry> {
        self.cmd = cmd;
        let target = self.pose;
        for _ in 0..(seconds / DEMO_DT).round() as usize {
            self.go(&target)?;
        }
        Ok(())
    }

    /// A noisy minimum-jerk move to `target` over about `seconds`, noise scaled by `noise`
    /// (1 = the configured amplitude), maybe with a hesitation.
    fn move_to(
        &mut self,
        target: Isometry3<f64>,
        seconds: f64,
        noise: f64,
    ) -> std::result::Result<(), Retry> {
        let speed = self.rng.random_range(0.75..1.35);
        let n = ((seconds * speed) / DEMO_DT).round().max(2.0) as usize;
        let hesitate = if self.rng.random::<f64>() < self.cfg.hesitation {
            Some((
                self.rng.random_range(0.25..0.7),
                (self.rng.random_range(0.1..0.35) / DEMO_DT) as usize,
            ))
        } else {
            None
        };
        let mut waves = [[0.0; 3]; 6];
        for w in &mut waves {
            *w = [
                self.rng.random_range(0.4..1.4),
                self.rng.random_range(0.0..2.0 * PI),
                self.rng.random_range(0.5..1.0),
            ];
        }
        let from = self.pose;
        let mut t = 0.0;
        let mut i = 0usize;
        let mut paused = 0usize;
        while i < n {
            let tau = i as f64 / n as f64;
            if let Some((at, len)) = hesitate {
                if tau >= at && paused < len {
                    paused += 1;
                    t += DEMO_DT;
                    let p = self.noisy(&from, &target, tau, t, &waves, noise);
                    self.go(&p)?;
                    continue;
                }
            }
            i += 1;
            t += DEMO_DT;
            let tau = i as f64 / n as f64;
            let p = self.noisy(&from, &target, tau, t, &waves, noise);
            self.go(&p)?;
        }
        self.pose_target_reached(&target)
    }

    fn pose_target_reached(&mut self, target: &Isometry3<f64>) -> std::result::Result<(), Retry> {
        let e = (self.pose.translation.vector - target.translation.vector).norm();
        if e > 1e-3 {
            return Err(Retry(format!("missed a target by {e}")));
        }
        Ok(())
    }

    fn noisy(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        tau: f64,
        t: f64,
        waves: &[[f64; 3]; 6],
        noise: f64,
    ) -> Isometry3<f64> {
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let base = from.lerp_slerp(to, s);
        // Noise fades toward the target (and is absent at the very start).
        let fade = (1.0 - s) * (4.0 * tau).min(1.0);
        let w = |k: usize| waves[k][2] * (2.0 * PI * waves[k][0] * t + waves[k][1]).sin();
        let dp = Vector3::new(w(0), w(1), w(2)) * (self.cfg.noise * noise * fade);
        let dr = Vector3::new(w(3), w(4), w(5)) * (self.cfg.angle_noise * noise * fade);
        Isometry3::from_parts(
            Translation3::from(base.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dr) * base.rotation,
        )
    }
}

fn top_down(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    )
}

/// Demonstration `index` of `task` from `seed` (module doc): a random workcell and start,
/// scripted noisy teleoperation, execution in rapier. Deterministic in `(seed, index)`.
/// Errors: [`Error::Invalid`] when `cfg.max_attempts` attempts all failed.
pub fn demonstrate(
    task: Task,
    robot: &Robot,
    seed: u64,
    index: usize,
    cfg: &DemoConfig,
) -> Result<Demonstration> {
    let mut last = String::new();
    for attempt in 0..cfg.max_attempts {
        let mut r = rng::stream(seed, DEMO_STREAM, index as u64, attempt as u64);
        let cell_seed: u64 = r.random();
        let cell = task.random_cell(cell_seed)?;
        match attempt_demo(task, robot, &cell, r, cfg) {
            Ok((steps, report)) => {
                return Ok(Demonstration {
                    task,
                    cell,
                    steps,
                    report,
                    attempts: attempt + 1,
                });
            }
            Err(Retry(why)) => last = why,
        }
    }
    Err(Error::Invalid {
        field: "demonstration",
        reason: format!(
            "{task:?} demonstration {index}: {} attempts failed (last: {last})",
            cfg.max_attempts
        ),
    })
}

/// `n` demonstrations of `task` (indices `0..n`) from `seed`.
pub fn demonstrations(
    task: Task,
    robot: &Robot,
    n: usize,
    seed: u64,
    cfg: &DemoConfig,
) -> Result<Vec<Demonstration>> {
    (0..n)
        .map(|i| demonstrate(task, robot, seed, i, cfg))
        .collect()
}

fn attempt_demo(
    task: Task,
    robot: &Robot,
    cell: &Workcell,
    mut r: rng::StreamRng,
    cfg: &DemoConfig,
) -> std::result::Result<(Vec<DemoStep>, ExecutionReport), Retry> {
    let err = |e: Error| Retry(e.to_string());
    let grasp_link = robot.link_index("grasp_link").map_err(err)?;
    let replica = Replica::new(task, robot).map_err(err)?;
    // Start pose: above the table, roughly top down.
    let start_p = match task {
        Task::Assembly => Vector3::new(
            r.random_range(0.25..0.45),
            r.random_range(-0.25..0.25),
            r.random_range(0.30..0.42),
        ),
        Task::Workshop => Vector3::new(
            r.random_range(0.30..0.50),
            r.random_range(-0.2..0.2),
            r.random_range(0.30..0.42),
        ),
    };
    let tilt = Vector3::new(r.random_range(-0.2..0.2), r.random_range(-0.2..0.2), 0.0);
    let start = {
        let td = top_down(start_p, r.random_range(-1.0..1.0));
        Isometry3::from_parts(
            td.translation,
            UnitQuaternion::from_scaled_axis(tilt) * td.rotation,
        )
    };
    let ik_start = IkConfig {
        restarts: 30,
        seed: r.random(),
        ..IkConfig::default()
    };
    // From the seed first (an elbow-up, wrist-down arm), restarts only if that fails.
    let q0 = ik(
        robot,
        grasp_link,
        &start,
        &task.ik_seed(),
        &IkConfig {
            restarts: 0,
            null_space_gain: 0.0,
            ..ik_start.clone()
        },
    )
    .or_else(|_| ik(robot, grasp_link, &start, &task.ik_seed(), &ik_start))
    .map_err(err)?
    .q;
    let mut state = WorldState {
        objects: cell.objects.iter().map(|o| o.pose).collect(),
        grasp: None,
        mated: false,
        jaw: replica.jaw_open(),
    };
    let mut q = q0;
    q[replica.jaw_index()] = state.jaw;
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    fk_unchecked(robot, &q, &mut poses);
    state.jaw = replica.jaw_open();
    let mut t = Teleop {
        task,
        cell,
        robot,
        grasp_link,
        replica,
        cfg,
        rng: r,
        pose: poses[grasp_link],
        q,
        state,
        cmd: Gripper::Open,
        steps: Vec::new(),
        poses,
        ik: IkConfig {
            restarts: 0,
            max_iterations: 100,
            position_tolerance: 2e-5,
            angle_tolerance: 2e-4,
            null_space_gain: 0.0,
            ..IkConfig::default()
        },
    };
    t.record();
    script(&mut t)?;
    // Execute in rapier.
    let dof = robot.dof();
    let mut rows = Vec::with_capacity(t.steps.len() * dof);
    for s in &t.steps {
        rows.extend_from_slice(&s.q);
    }
    let grip: Vec<Gripper> = t.steps.iter().map(|s| s.gripper).collect();
    let report = execute(
        robot,
        cell,
        &rows,
        &grip,
        DEMO_DT,
        &ExecuteConfig::default(),
    )
    .map_err(err)?;
    check_outcome(task, cell, &t.state, &report, cfg)?;
    Ok((t.steps, report))
}

fn check_outcome(
    task: Task,
    cell: &Workcell,
    replica: &WorldState,
    report: &ExecutionReport,
    cfg: &DemoConfig,
) -> std::result::Result<(), Retry> {
    if !report.contacts.is_empty() {
        return Err(Retry(format!("robot-scene contacts {:?}", report.contacts)));
    }
    if report.knocked_over() {
        return Err(Retry("knocked over".into()));
    }
    for (i, p) in report.final_poses.iter().enumerate() {
        let d = (p.translation.vector - replica.objects[i].translation.vector).norm();
        if d > cfg.replica_tolerance {
            return Err(Retry(format!("replica off by {d} for object {i}")));
        }
    }
    let ok = match task {
        Task::Assembly => report.mated == vec![(0, 1)] && report.grasped.is_none() && replica.mated,
        Task::Workshop => {
            report.grasped == Some(0) && sander_above_vise(cell, &report.final_poses[0])
        }
    };
    if !ok {
        return Err(Retry(format!(
            "task not done: mated {:?}, grasped {:?}, replica mated {}, poses {:?} vs {:?}",
            report.mated, report.grasped, replica.mated, report.final_poses, replica.objects
        )));
    }
    Ok(())
}

/// Whether the sander at `sander` is held above the vise of `cell` (object 1): its centre
/// over the vise's top face and its bottom above it.
pub fn sander_above_vise(cell: &Workcell, sander: &Isometry3<f64>) -> bool {
    let vise = &cell.objects[1].pose;
    let local = vise.inverse() * Point3::from(sander.translation.vector);
    local.x.abs() < 0.5 * VISE_SIZE[0]
        && local.y.abs() < 0.5 * VISE_SIZE[1]
        && sander.translation.z - 0.5 * SANDER_BODY[2] > vise.translation.z + 0.5 * VISE_SIZE[2]
}

/// The scripted task (module doc).
fn script(t: &mut Teleop<'_>) -> std::result::Result<(), Retry> {
    let obj = t.state.objects[0];
    let grasp = nearest_grasp(t.task, &obj, &t.pose);
    // APPROACH: maybe via a side point, to a pre-grasp above the object.
    let h = t.rng.random_range(0.08..0.15);
    let jitter = Vector3::new(
        t.rng.random_range(-0.006..0.006),
        t.rng.random_range(-0.006..0.006),
        0.0,
    );
    let pre = Isometry3::from_parts(
        Translation3::from(grasp.translation.vector + Vector3::new(0.0, 0.0, h) + jitter),
        grasp.rotation,
    );
    t.hold_r(Gripper::Open, 0.05, 0.3)?;
    if t.rng.random::<f64>() < 0.6 {
        let mid = t.pose.lerp_slerp(&pre, 0.5);
        let side = Vector3::new(
            t.rng.random_range(-0.1..0.1),
            t.rng.random_range(-0.1..0.1),
            t.rng.random_range(0.0..0.08),
        );
        let via = Isometry3::from_parts(
            Translation3::from(mid.translation.vector + side),
            mid.rotation,
        );
        let d = (via.translation.vector - t.pose.translation.vector).norm();
        t.move_to(via, 0.5 + 2.0 * d, 1.0)?;
    }
    let d = (pre.translation.vector - t.pose.translation.vector).norm();
    t.move_to(pre, 0.6 + 2.5 * d, 1.0)?;
    t.hold_r(Gripper::Open, 0.1, 0.4)?;
    // GRASP: look again, down, close, hold.
    t.observe()?;
    let grasp = nearest_grasp(t.task, &t.state.objects[0], &t.pose);
    let down = 0.8 + 3.0 * h;
    t.move_to(grasp, down, 0.3)?;
    t.hold_r(Gripper::Open, 0.05, 0.2)?;
    t.hold_r(Gripper::Close, 0.45, 0.7)?;
    if t.state.grasp.is_none() {
        return Err(Retry("no grasp".into()));
    }
    match t.task {
        Task::Assembly => script_assembly(t),
        Task::Workshop => script_workshop(t),
    }
}

fn script_assembly(t: &mut Teleop<'_>) -> std::result::Result<(), Retry> {
    let link = t.state.objects[0];
    let node = t.state.objects[1];
    let rel = t.pose.inverse() * link; // link in the grasp frame
    // The node face toward the link, and the link level on it with the end that needs the
    // least turn.
    let (mated, n) = mated_link_pose(&link, &node);
    let shift = |l: &Isometry3<f64>, out: f64, up: f64| {
        Isometry3::from_parts(
            Translation3::from(l.translation.vector + n * out + Vector3::new(0.0, 0.0, up)),
            l.rotation,
        )
    };
    // ALIGN: lift, then over to the face, lined up.
    let lift = t.rng.random_range(0.06..0.11);
    let lifted = shift(&t.pose, 0.0, lift);
    t.move_to(lifted, 0.6 + 3.0 * lift, 0.4)?;
    let align_out = t.rng.random_range(0.05..0.08);
    let align = shift(&mated, align_out, t.rng.random_range(0.02..0.035)) * rel.inverse();
    let d = (align.translation.vector - t.pose.translation.vector).norm();
    t.move_to(align, 0.8 + 2.5 * d, 1.0)?;
    t.hold_r(Gripper::Close, 0.1, 0.4)?;
    // PLACE: slide onto the face (1 mm past it), hold.
    let place = shift(&mated, -0.001, 0.001) * rel.inverse();
    let secs = t.rng.random_range(0.8..1.2);
    t.move_to(place, secs, 0.15)?;
    t.hold_r(Gripper::Close, 0.15, 0.3)?;
    if !t.state.mated {
        return Err(Retry("no mate".into()));
    }
    // RELEASE: open and wait for the jaw.
    t.hold_r(Gripper::Open, 0.40, 0.55)?;
    // DISENGAGE: up and back.
    let up = t.rng.random_range(0.10..0.15);
    let away = Isometry3::from_parts(
        Translation3::from(t.pose.translation.vector + Vector3::new(0.0, 0.0, up)),
        t.pose.rotation,
    );
    t.move_to(away, 0.7 + 3.0 * up, 0.5)?;
    t.hold_r(Gripper::Open, 0.1, 0.3)?;
    Ok(())
}

fn script_workshop(t: &mut Teleop<'_>) -> std::result::Result<(), Retry> {
    let vise = t.state.objects[1];
    let sander = t.state.objects[0];
    let rel = t.pose.inverse() * sander;
    let lift = t.rng.random_range(0.20..0.26);
    let lifted = Isometry3::from_parts(
        Translation3::from(t.pose.translation.vector + Vector3::new(0.0, 0.0, lift)),
        t.pose.rotation,
    );
    t.move_to(lifted, 0.8 + 3.0 * lift, 0.4)?;
    // Over the vise: the sander's bottom 4-8 cm above the vise's top.
    let top = vise.translation.z + 0.5 * VISE_SIZE[2];
    let z = top + 0.5 * SANDER_BODY[2] + t.rng.random_range(0.04..0.08);
    let xy = vise.translation.vector.xy()
        + nalgebra::Vector2::new(
            t.rng.random_range(-0.015..0.015),
            t.rng.random_range(-0.015..0.015),
        );
    let target_sander = Isometry3::from_parts(Translation3::new(xy.x, xy.y, z), sander.rotation);
    let target = target_sander * rel.inverse();
    let d = (target.translation.vector - t.pose.translation.vector).norm();
    t.move_to(target, 0.8 + 2.5 * d, 1.0)?;
    t.hold_r(Gripper::Close, 0.2, 0.4)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Segmentation, features, learning.

/// A labelled run of a demonstration's steps.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSegment {
    /// The skill.
    pub skill: ArmSkill,
    /// First step (inclusive).
    pub start: usize,
    /// Last step (exclusive).
    pub end: usize,
}

/// Splits a demonstration by its predicates (module doc); runs shorter than `min_len`
/// steps are dropped.
pub fn segment(demo: &Demonstration, min_len: usize) -> Result<Vec<DemoSegment>> {
    let seg = demo.task.segmenter(min_len)?;
    let values: Vec<bool> = demo
        .steps
        .iter()
        .flat_map(|s| s.predicates.values())
        .collect();
    let table = PredicateTable::from_rows(PREDICATES.len(), &values)?;
    // Several rules give the same label: merge touching runs of one skill.
    let mut out: Vec<DemoSegment> = Vec::new();
    for s in seg.segment(&table)? {
        let skill = ArmSkill::from_name(&s.label).expect("rules use skill names");
        match out.last_mut() {
            Some(last) if last.skill == skill && last.end == s.start => last.end = s.end,
            _ => out.push(DemoSegment {
                skill,
                start: s.start,
                end: s.end,
            }),
        }
    }
    Ok(out)
}

/// Features of every step of a segment, row-major (`N_FEATURES` columns).
pub fn segment_features(demo: &Demonstration, seg: &DemoSegment) -> Vec<f64> {
    let mut out = Vec::with_capacity((seg.end - seg.start) * N_FEATURES);
    let t0 = demo.steps[seg.start].time;
    for i in seg.start..seg.end {
        let s = &demo.steps[i];
        let prev = &demo.steps[i.saturating_sub(1)];
        let dt = s.time - prev.time;
        let speed = if dt > 0.0 {
            (s.ee.translation.vector - prev.ee.translation.vector).norm() / dt
        } else {
            0.0
        };
        push_features(
            demo.task,
            seg.skill,
            s.time - t0,
            s.gripper,
            &s.ee,
            speed,
            &s.objects,
            &mut out,
        );
    }
    out
}

/// Options of [`learn`].
#[derive(Clone, Debug, PartialEq)]
pub struct LearnConfig {
    /// Components per skill.
    pub n_components: usize,
    /// EM restarts.
    pub n_init: usize,
    /// Covariance floor (standardised units).
    pub reg_covar: f64,
    /// Shortest segment kept (steps).
    pub min_len: usize,
    /// Seed of EM.
    pub seed: u64,
    /// Smallest standardiser scale per feature ([`FEATURE_RESOLUTION`] by default).
    pub resolution: [f64; N_FEATURES],
}

/// The resolution of each arm feature, the smallest spread a skill model gives it: a
/// planning step in time (s), the gripper command as it is, 2 mm in position, 0.01 in a
/// quaternion component (about 1 degree), 1 cm/s in speed. The demonstrator holds still
/// while the gripper opens and its hand is exactly where the IK put it, so without a floor
/// RELEASE's spreads are micrometres and every plan costs 1e18.
pub const FEATURE_RESOLUTION: [f64; N_FEATURES] = [
    0.05, 0.0, 0.001, 0.001, 0.001, 0.001, 0.002, 0.002, 0.002, 0.002, 0.005,
];

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            n_components: 3,
            n_init: 2,
            reg_covar: 1e-3,
            min_len: 3,
            seed: 0,
            resolution: FEATURE_RESOLUTION,
        }
    }
}

/// One skill model per skill of the demonstrations' task. Errors: demonstrations of
/// different tasks, or a skill without any step.
pub fn learn(demos: &[Demonstration], cfg: &LearnConfig) -> Result<SkillLibrary> {
    let task = demos.first().map(|d| d.task).ok_or(Error::Invalid {
        field: "demonstrations",
        reason: "none given".into(),
    })?;
    let mut data: Vec<Vec<f64>> = vec![Vec::new(); ArmSkill::ALL.len()];
    for d in demos {
        if d.task != task {
            return Err(Error::Invalid {
                field: "demonstrations",
                reason: "demonstrations of different tasks".into(),
            });
        }
        for s in segment(d, cfg.min_len)? {
            data[s.skill as usize].extend(segment_features(d, &s));
        }
    }
    let mut lib = SkillLibrary::new();
    for &skill in task.skills() {
        let v = std::mem::take(&mut data[skill as usize]);
        if v.is_empty() {
            return Err(Error::Invalid {
                field: "demonstrations",
                reason: format!("no step of {} in the demonstrations", skill.name()),
            });
        }
        let x = Rows::from_vec(v, N_FEATURES)?;
        let gmm = GmmConfig::new(cfg.n_components.min(x.n_rows()))
            .n_init(cfg.n_init)
            .reg_covar(cfg.reg_covar)
            .seed(cfg.seed);
        lib.insert(SkillModel::fit_with_floor(
            skill.name(),
            skill.feature_names(task),
            &x,
            &cfg.resolution,
            &gmm,
        )?)?;
    }
    Ok(lib)
}
