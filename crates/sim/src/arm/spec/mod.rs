//! Manipulation tasks as data: one document (TOML or JSON, schema [`SCHEMA`]) that names the
//! robot, the objects, the predicates over the world, the skills and the chain of a task.
//!
//! A [`TaskSpec`] is plain data: what [`TaskSpec::load`] reads from a file is what
//! [`TaskSpec::from_json_str`] reads from a Python dict (through JSON), and what
//! [`TaskSpec::to_json_string`] writes back, unchanged. Reading checks the document against
//! the schema (unknown keys are errors) and then against itself and its robot
//! ([`TaskSpec::check`]): every object, predicate, skill and feature a part names must be
//! declared, every symmetry must be a group of rotations, the robot's frames and joints must
//! exist and the home configuration must have the robot's own length. Every error is an
//! [`Error::Spec`](crate::Error::Spec) naming the file and the key path at fault, e.g.
//! `assembly.toml: skills[2].features[2]: unknown object 'nod' (declared: link, node)`.
//!
//! Units are metres, radians, seconds and kilograms; poses are `{ xyz = [x, y, z], rpy =
//! [roll, pitch, yaw] }` (URDF's convention, `Rz(yaw) Ry(pitch) Rx(roll)`) or `{ xyz, quat =
//! [x, y, z, w] }` (ROS order), in the parent's frame: the robot's base frame for the world,
//! the object's frame for shapes, grasps and mates.
//!
//! The parts:
//! - [`RobotSpec`]: a URDF (a shipped `ur5` / `wam7` or a path relative to the document), its
//!   package root, the end frame the skills move, the gripper's joints with their open and
//!   closed values and its finger links, the home configuration and the end frame's start pose.
//! - [`SceneSpec`]: the table the objects rest on and the clearance of random placements.
//! - [`ObjectSpec`]: name, class, collision shapes (primitives or an STL/OBJ/DAE mesh), mass,
//!   friction, a symmetry group ([`SymmetrySpec`]), the reference grasp, mates
//!   ([`MateSpec`]: frames where another object's mate locks, with tolerances) and the range
//!   of random placements.
//! - [`PredicateSpec`]: declarative predicates over the world state (gripper closed, object
//!   held, two objects mated, the end frame near a grasp, an object lifted, above another,
//!   upright, a mate within a distance, conjunctions of these).
//! - [`SkillSpec`]: the object the skill is about, its features (from [`FEATURES`]), its
//!   gripper command, its trajectory parameterisation (waypoints, timing bounds), its
//!   declared effects and what counts as done.
//! - [`ChainSpec`]: the chain of skills, the segmentation rules (predicate patterns to skill
//!   labels, first match wins), the success condition and what counts as failure.
//!
//! ```
//! use skillplan_sim::arm::spec::TaskSpec;
//! let spec = TaskSpec::builtin("workshop").unwrap();
//! assert_eq!(spec.task.chain, ["APPROACH", "GRASP", "LIFT"]);
//! assert_eq!(spec.object("vise").unwrap().fixed, true);
//! ```

mod check;
mod geometry;
mod load;
mod symmetry;

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

pub use check::{Feature, Literal};
pub use geometry::{MateFrame, ObjectGeometry};
pub use symmetry::{NAMED_GROUPS, rotation_group};

/// The schema version this library reads and writes.
pub const SCHEMA: u32 = 1;

/// The feature vocabulary of [`SkillSpec::features`]: `time` (s since the skill began),
/// `gripper` (the command: 0 open, 1 closed), `speed` (the end frame's speed, m/s),
/// `end_in:<object>` (the end frame in the object's canonical frame: `dx, dy, dz, dist, qx,
/// qy, qz, qw`, the rotation taken from the object's reference grasp) and
/// `held_in:<object>` (the same eight for the held object's grasp frame).
pub const FEATURES: [&str; 5] = [
    "time",
    "gripper",
    "speed",
    "end_in:<object>",
    "held_in:<object>",
];

/// The task files this library ships (`assets/tasks/<name>.toml`), built in.
pub const BUILTIN: [(&str, &str); 2] = [
    (
        "assembly",
        include_str!("../../../../../assets/tasks/assembly.toml"),
    ),
    (
        "workshop",
        include_str!("../../../../../assets/tasks/workshop.toml"),
    ),
];

/// A whole task (module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// Schema version: [`SCHEMA`].
    pub schema: u32,
    /// The task's name.
    pub name: String,
    /// A sentence for people.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// The robot.
    pub robot: RobotSpec,
    /// The table and random placements.
    #[serde(default)]
    pub scene: SceneSpec,
    /// The objects, in scene order.
    pub objects: Vec<ObjectSpec>,
    /// Predicates by name.
    pub predicates: BTreeMap<String, PredicateSpec>,
    /// The skills.
    pub skills: Vec<SkillSpec>,
    /// The chain, its segmentation, success and failure.
    pub task: ChainSpec,
    /// Where the document was read from (for errors and relative paths); not part of it.
    #[serde(skip)]
    pub origin: Origin,
}

/// Where a [`TaskSpec`] came from: its file (relative paths in it are resolved against the
/// file's folder) or a name such as `<dict>`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Origin {
    /// The file, or `<dict>` / `<string>` / `<builtin:NAME>`.
    pub path: PathBuf,
    /// The folder relative paths are resolved against.
    pub base: PathBuf,
}

/// A pose: `xyz` and one of `rpy` or `quat` (module doc).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseSpec {
    /// Translation (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy: Option<[f64; 3]>,
    /// Unit quaternion `[x, y, z, w]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quat: Option<[f64; 4]>,
}

/// The robot of a task.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// A shipped robot (`ur5`, `wam7`) or a URDF path (relative to the document's folder).
    pub urdf: String,
    /// Root of `package://` mesh paths (relative to the document's folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub package_root: Option<String>,
    /// The link whose frame the skills move and the features measure.
    pub end_frame: String,
    /// The gripper.
    pub gripper: GripperSpec,
    /// A configuration of the robot's own length: the seed of IK for the start pose.
    pub home: Vec<f64>,
    /// The end frame's pose at the start of a trial (IK from `home`); `home` itself when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<PoseSpec>,
}

/// A gripper: the joints its command drives and the links that grasp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperSpec {
    /// Joints the command drives (mimic joints follow by themselves).
    pub joints: Vec<String>,
    /// Their values when open.
    pub open: Vec<f64>,
    /// Their values when closed on nothing.
    pub closed: Vec<f64>,
    /// The finger links: an object within `grasp_tolerance` of all of them while closing
    /// is grasped.
    pub fingers: Vec<String>,
    /// Largest finger-to-object distance (m) of a grasp.
    #[serde(default = "default_grasp_tolerance")]
    pub grasp_tolerance: f64,
    /// Rotations of the end frame that leave the gripper unchanged (a two-finger gripper's
    /// half turn about its z axis: `{ group = "c2z" }`).
    #[serde(default)]
    pub symmetry: SymmetrySpec,
}

fn default_grasp_tolerance() -> f64 {
    0.002
}

/// The table and the random placements of a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// The table box (x, y, thickness; m).
    pub table_size: [f64; 3],
    /// Centre of the table top (x, y) in the base frame.
    pub table_centre: [f64; 2],
    /// Height of the table top in the base frame.
    pub table_top: f64,
    /// Friction of the table.
    pub table_friction: f64,
    /// Gap kept between the footprints of randomly placed objects (m).
    pub clearance: f64,
}

impl Default for SceneSpec {
    fn default() -> Self {
        SceneSpec {
            table_size: [1.2, 1.0, 0.04],
            table_centre: [0.35, 0.0],
            table_top: 0.0,
            table_friction: 0.6,
            clearance: 0.02,
        }
    }
}

/// One collision shape of an object: exactly one of `box`, `cylinder`, `capsule`, `sphere`,
/// `mesh`, at a pose (`xyz` and `rpy` or `quat`) in the object's frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeSpec {
    /// A box of this size (x, y, z; full edge lengths), centred.
    #[serde(default, rename = "box", skip_serializing_if = "Option::is_none")]
    pub cuboid: Option<[f64; 3]>,
    /// A cylinder `[radius, length]` along z, centred.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cylinder: Option<[f64; 2]>,
    /// A capsule `[radius, length]` along z (length between the hemisphere centres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capsule: Option<[f64; 2]>,
    /// A sphere of this radius.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sphere: Option<f64>,
    /// An STL, OBJ or COLLADA file (relative to the document's folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<String>,
    /// Scale of the mesh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<[f64; 3]>,
    /// Position of the shape's frame in the object's frame.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Its rotation as roll, pitch, yaw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy: Option<[f64; 3]>,
    /// Its rotation as a unit quaternion `[x, y, z, w]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quat: Option<[f64; 4]>,
    /// Friction of this shape (the object's when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
}

/// A symmetry group: one of a named group ([`NAMED_GROUPS`]), generators (each a turn by
/// `360 / fold` degrees about an axis; the group is everything they generate) or an explicit
/// list of rotation matrices (rows), which must be a group. Empty: the identity alone.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SymmetrySpec {
    /// A named group.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// Generators.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generators: Option<Vec<GeneratorSpec>>,
    /// Rotation matrices, row by row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotations: Option<Vec<[[f64; 3]; 3]>>,
    /// How a frame is picked among the equivalent ones ([`FrameChoice`]).
    #[serde(default)]
    pub choose: FrameChoice,
}

/// A turn about `axis` by `360 / fold` degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorSpec {
    /// The axis (object frame; need not be unit length).
    pub axis: [f64; 3],
    /// The order of the turn (2: half turn, 4: quarter turn).
    pub fold: u32,
}

/// How features pick one of an object's equivalent frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameChoice {
    /// The frame whose rotation from the measured frame is closest to the object's
    /// reference grasp.
    #[default]
    NearestRotation,
    /// The object axis nearest the world's up is z, then the horizontal axis pointing most
    /// toward the measured frame's position is x (a cube approached from one side).
    FaceToward,
}

/// A mate: a frame of the object (origin on the face, z out of it) where another object's
/// mate of the opposite role locks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MateSpec {
    /// Its name.
    pub name: String,
    /// `male` or `female`: a male mate locks to a female one.
    pub role: MateRole,
    /// Position of the face frame (z out of the face) in the object's frame.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Its rotation as roll, pitch, yaw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rpy: Option<[f64; 3]>,
    /// Its rotation as a unit quaternion `[x, y, z, w]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quat: Option<[f64; 4]>,
    /// The lock holds at turns about the face normal by multiples of `360 / twist` degrees.
    #[serde(default = "one")]
    pub twist: u32,
    /// Largest distance between the two face origins that locks (m).
    #[serde(default = "default_lock_distance")]
    pub distance: f64,
    /// Largest angle (normals opposed, twist) that locks (rad).
    #[serde(default = "default_lock_angle")]
    pub angle: f64,
}

fn one() -> u32 {
    1
}
fn default_lock_distance() -> f64 {
    0.005
}
fn default_lock_angle() -> f64 {
    0.05
}

/// The role of a mate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MateRole {
    /// Locks to a female mate.
    Male,
    /// Takes a male mate.
    Female,
}

/// Ranges of a random placement on the table: uniform `x`, `y` (base frame) and `yaw`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementSpec {
    /// Range of x.
    pub x: [f64; 2],
    /// Range of y.
    pub y: [f64; 2],
    /// Range of the turn about z.
    pub yaw: [f64; 2],
}

/// An object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Its name (unique).
    pub name: String,
    /// What kind of thing it is (free text: `beam`, `cube`, ...).
    pub class: String,
    /// Collision shapes.
    pub shapes: Vec<ShapeSpec>,
    /// Mass (kg); ignored for a fixed object.
    #[serde(default)]
    pub mass: f64,
    /// Friction of its shapes (each may override it).
    pub friction: f64,
    /// Bolted down (a static body).
    #[serde(default)]
    pub fixed: bool,
    /// Angular damping (1/s): stands in for the rolling resistance the physics does not
    /// model, for objects resting on round parts.
    #[serde(default)]
    pub angular_damping: f64,
    /// Rotations that leave it unchanged.
    #[serde(default)]
    pub symmetry: SymmetrySpec,
    /// The end frame's pose in the object's frame when it is held the reference way.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp: Option<PoseSpec>,
    /// Half the width across the fingers at the reference grasp (m): the jaw stops there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp_width: Option<f64>,
    /// Mates.
    #[serde(default)]
    pub mates: Vec<MateSpec>,
    /// Random placements (absent: the object must be placed by hand).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub placement: Option<PlacementSpec>,
}

/// A predicate over the world state (module doc); each is one of these.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum PredicateSpec {
    /// The gripper command is this one (`open` or `closed`).
    Gripper(GripperState),
    /// The jaw is fully at this end (`open` or `closed`).
    Jaw(GripperState),
    /// This object is held.
    Holding(String),
    /// These two objects are mated.
    Mated([String; 2]),
    /// The end frame is near one of the object's grasps.
    NearGrasp(NearGraspSpec),
    /// The object's centre is more than `margin` above where it rests.
    Lifted(LiftedSpec),
    /// `object` is over `base`: its centre within `base`'s footprint, its lowest point above
    /// `base`'s highest by at least `margin`.
    Above(AboveSpec),
    /// The object's up axis is within `tilt` of the world's up.
    Upright(UprightSpec),
    /// A mate of `object` is within `distance` of a mate of `other` (face centres; only
    /// faces whose normals are horizontal within 60 degrees when `horizontal`).
    MateNear(MateNearSpec),
    /// A male mate of `object` is within `distance` and `angle` of a female mate of `other`
    /// (the lock's rule, with these tolerances).
    MateReady(MateReadySpec),
    /// The end frame is more than `margin` above the object's centre.
    EndAbove(EndAboveSpec),
    /// All of these literals hold (a literal is a predicate's name, `!name` for its negation).
    All(Vec<String>),
}

/// `open` or `closed`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperState {
    /// Open.
    Open,
    /// Closed.
    Closed,
}

/// [`PredicateSpec::NearGrasp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NearGraspSpec {
    /// The object.
    pub object: String,
    /// Largest horizontal distance (m) from the grasp point.
    pub horizontal: f64,
    /// Range of the height (m) above the grasp point.
    pub height: [f64; 2],
    /// Largest angle (rad) from the nearest equivalent grasp.
    pub angle: f64,
}

/// [`PredicateSpec::Lifted`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiftedSpec {
    /// The object.
    pub object: String,
    /// Height (m) above its resting height.
    pub margin: f64,
}

/// [`PredicateSpec::Above`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AboveSpec {
    /// The upper object.
    pub object: String,
    /// The lower one.
    pub base: String,
    /// Gap (m) between them.
    #[serde(default)]
    pub margin: f64,
}

/// [`PredicateSpec::Upright`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UprightSpec {
    /// The object.
    pub object: String,
    /// Largest tilt (rad).
    pub tilt: f64,
}

/// [`PredicateSpec::MateNear`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MateNearSpec {
    /// The object whose mates are measured.
    pub object: String,
    /// The object whose mates they are measured to.
    pub other: String,
    /// Largest distance (m).
    pub distance: f64,
    /// Only `other`'s faces with a horizontal normal count.
    #[serde(default)]
    pub horizontal: bool,
}

/// [`PredicateSpec::MateReady`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MateReadySpec {
    /// The object with the male mates.
    pub object: String,
    /// The object with the female mates.
    pub other: String,
    /// Largest distance (m).
    pub distance: f64,
    /// Largest angle (rad).
    pub angle: f64,
}

/// [`PredicateSpec::EndAbove`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndAboveSpec {
    /// The object.
    pub object: String,
    /// Height (m) above its centre.
    pub margin: f64,
}

/// A skill (module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkillSpec {
    /// Its name (the label of its segments and its model in a skill library).
    pub name: String,
    /// The object that parameterises it: its frame is where the search starts.
    pub object: String,
    /// The gripper command while it moves.
    pub gripper: GripperState,
    /// After the motion, close the gripper and hold for this long (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub close_after: Option<f64>,
    /// The object it carries (what `held_in` features measure), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub holds: Option<String>,
    /// Features, in column order ([`FEATURES`]).
    pub features: Vec<String>,
    /// Pose waypoints of the trajectory.
    #[serde(default = "default_waypoints")]
    pub waypoints: usize,
    /// Bounds of each segment's duration (s).
    #[serde(default = "default_timing")]
    pub timing: [f64; 2],
    /// Literals that must hold at its start.
    #[serde(default)]
    pub requires: Vec<String>,
    /// Declared effects: literals that must hold at its end; a sample whose rollout misses
    /// them is rejected (when effects are switched on).
    #[serde(default)]
    pub effects: Vec<String>,
    /// Literals that say the skill did its job (its effects when absent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub done: Option<Vec<String>>,
}

fn default_waypoints() -> usize {
    3
}
fn default_timing() -> [f64; 2] {
    [0.1, 2.5]
}

/// One segmentation rule: a step whose predicates match every literal of `when` belongs to
/// `skill` (rules are tried in order; an empty `when` matches every step).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RuleSpec {
    /// The label.
    pub skill: String,
    /// Literals.
    #[serde(default)]
    pub when: Vec<String>,
}

/// What fails a trial besides a missed success condition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureSpec {
    /// A robot-scene contact in the physics fails the trial.
    #[serde(default = "yes")]
    pub contacts: bool,
    /// An object moved farther than this (m) without being handled is knocked over.
    #[serde(default = "default_displacement")]
    pub displacement: f64,
    /// An object tipped more than this (rad) without being handled is knocked over.
    #[serde(default = "default_tilt")]
    pub tilt: f64,
}

fn yes() -> bool {
    true
}
fn default_displacement() -> f64 {
    0.02
}
fn default_tilt() -> f64 {
    30f64.to_radians()
}

impl Default for FailureSpec {
    fn default() -> Self {
        FailureSpec {
            contacts: true,
            displacement: default_displacement(),
            tilt: default_tilt(),
        }
    }
}

/// The task proper: chain, segmentation, success, failure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    /// Skill names in order.
    pub chain: Vec<String>,
    /// Segmentation rules, first match wins.
    pub segmentation: Vec<RuleSpec>,
    /// Literals that must hold at the end of a trial (in the physics).
    pub success: Vec<String>,
    /// What fails a trial.
    #[serde(default)]
    pub failure: FailureSpec,
}

impl TaskSpec {
    /// The object of that name.
    pub fn object(&self, name: &str) -> Option<&ObjectSpec> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// The index of the object of that name (scene order).
    pub fn object_index(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// The skill of that name.
    pub fn skill(&self, name: &str) -> Option<&SkillSpec> {
        self.skills.iter().find(|s| s.name == name)
    }

    /// The names of the shipped task files ([`BUILTIN`]).
    pub fn builtin_names() -> impl Iterator<Item = &'static str> {
        BUILTIN.iter().map(|(n, _)| *n)
    }
}

/// `pose()` for the parts whose pose keys (`xyz`, `rpy`, `quat`) sit beside their own.
macro_rules! inline_pose {
    ($($t:ty),*) => {$(
        impl $t {
            /// Its pose.
            pub fn pose(&self) -> PoseSpec {
                PoseSpec {
                    xyz: self.xyz,
                    rpy: self.rpy,
                    quat: self.quat,
                }
            }
        }
    )*};
}

inline_pose!(ShapeSpec, MateSpec);
