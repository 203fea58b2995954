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
//!
//! One file per concept: `task` (the tasks, skills, predicates), `frames` (object frames
//! and symmetries, grasps, mates), `replica` (the kinematic replica), `demo` and `teleop`
//! (the scripted demonstrator), `learn` (segmentation, features, learning).
//!
//! [`Workcell::random_assembly`]: crate::arm::scene::Workcell::random_assembly
//! [`Workcell::random_workshop`]: crate::arm::scene::Workcell::random_workshop
//! [`execute`]: crate::arm::execute::execute

mod demo;
mod frames;
mod learn;
mod replica;
mod task;
mod teleop;

pub use demo::{
    DEMO_DT, DEMO_STREAM, DemoConfig, DemoStep, Demonstration, demonstrate, demonstrations,
};
pub use frames::{
    SANDER_GRASP_Z, canonical_frame, end_to_face, grasp_point, gripper_value, hold_half_width,
    is_near, mate_check, mated_link_pose, mated_link_pose_on, nearest_grasp, node_side_faces,
    object_frame_features, push_features, reference_grasp, sander_above_vise, task_kinds,
};
pub use learn::{DemoSegment, FEATURE_RESOLUTION, LearnConfig, learn, segment, segment_features};
pub use replica::{Replica, WorldState};
pub use task::{ArmSkill, N_FEATURES, PREDICATES, Predicates, Task};
