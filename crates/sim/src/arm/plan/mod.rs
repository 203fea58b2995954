//! Planning arm skills with learned models.
//!
//! Trajectory parameters of a skill (`d = 21`): three grasp-frame pose offsets from the
//! skill's start pose, `(x, y, z, roll, pitch, yaw)` each (metres in the base frame; the
//! rotation `R(roll, pitch, yaw)` applied in the base frame before the start orientation),
//! then three segment durations (s, clamped to [`PlanConfig::min_segment`]..
//! [`PlanConfig::max_segment`]). The grasp frame moves start -> waypoint 1 -> 2 -> 3,
//! position linearly and orientation by slerp, in steps of [`PlanConfig::dt`]; each step is
//! solved by IK from the previous configuration (no restarts, so the arm moves
//! continuously). GRASP then closes the gripper for [`PlanConfig::close_time`] at the last
//! pose. Object state along the rollout follows the kinematic replica of
//! [`super::skills::Replica`] (grasp, follow, mate).
//!
//! Rejections: `ik_failure` (a step IK cannot reach), `joint_velocity` (a joint faster than
//! its velocity limit: the limit violation the IK's clamping to position limits leaves),
//! `collision` (the robot against the table and the objects not held, or against itself;
//! checked with the jaw fully open, the widest it gets; GRASP also keeps
//! [`PlanConfig::grasp_clearance`] from the scene), `object_collision` (a held object
//! more than [`HELD_PENETRATION`] into the table or the other objects; PLACE's node too
//! unless [`PlanConfig::place_node_free`]), and,
//! with [`PlanConfig::effect_margin`], `no_grasp` (GRASP ends without a grasp) and
//! `no_mate` (PLACE ends without its link within the margin of a mate).
//!
//! Features: each step under the skill's map ([`super::skills::push_features`]), the final
//! state under the goal skill's map (time 0, the goal's starting gripper command).
//!
//! One file per concept: `config` (the settings, where a search starts), `state` (the state
//! handed from skill to skill, a task's start), `problem` (a skill's problem, its rollout,
//! [`plan_skill`]), `start` (the hint geometry, learned and broad starts), `ends` (the
//! demonstrated ends), `checks` (placements, a skill's job), `task` ([`run_task`]).

mod checks;
mod config;
mod ends;
mod problem;
mod start;
mod state;
mod task;

pub use checks::{PLACEMENT_PENETRATION, placement_problem, skill_done};
pub use config::{PlanConfig, SearchStart};
pub use ends::DemoEnds;
pub use problem::{
    DIM, HELD_PENETRATION, SkillPlan, SkillProblem, SkillRollout, WAYPOINTS, plan_skill,
};
pub use state::{ArmState, default_start, start_state};
pub use task::{FRAME_FALLBACKS, SkillOutcome, TaskConfig, TaskRun, run_task};
