//! The scripted demonstrator of the two shipped tasks: a data generator, nothing more.
//!
//! It stands in for a person with a hand controller and produces what a user records:
//! time, joints, gripper command and object poses per step, turned into a
//! [`Recording`] by the same [`Recording::from_arrays`] a user's arrays go through
//! (held objects and mates inferred from the spec). Nothing downstream (segmentation,
//! learning, planning, execution) knows it; it is the only arm code that knows a link, a
//! node, a sander or a vise.
//!
//! The assembly ([`Task::Assembly`], on the WAM) puts the link's end onto a node face:
//! APPROACH, GRASP, ALIGN, PLACE, RELEASE, DISENGAGE; the workshop ([`Task::Workshop`], on
//! the UR5) lifts the sander over the vise: APPROACH, GRASP, LIFT. The teleoperator
//! ([`demonstrate`]) moves the grasp frame toward goal poses relative to the objects:
//! minimum-jerk progress with a random speed, smooth noise (two random sinusoids per
//! axis) that fades as the target nears (so grasps and mates are precise), hesitations,
//! random via points, pre-grasp heights and align distances, from random start poses (IK
//! with restarts) and random placements ([`Workcell::random_assembly`] /
//! [`Workcell::random_workshop`]: the spec's placement ranges and streams). Each step is
//! tracked by IK from the previous configuration. The whole trajectory then runs in
//! rapier on the spec's stage and hand: a demonstration counts only if the physics agrees
//! (assembly: the link mated to the node and released, workshop: the sander held above
//! the vise; no robot-scene contact, nothing knocked over), otherwise it is redrawn (up to
//! [`DemoConfig::max_attempts`]).
//!
//! While scripting, the teleoperator believes a kinematic [`Replica`] of the world
//! (grasp when both fingers are within 2 mm of the object, the object following the grasp
//! frame, a mate within 5 mm and 0.05 rad), and looks at the physics before it grasps;
//! the replica's end state is checked against rapier's (object positions within
//! [`DemoConfig::replica_tolerance`]).
//!
//! [`Workcell`] also serves the Python collision and execution helpers: the shipped
//! objects by kind ([`ObjectKind`]) and [`execute`], a trajectory run in one of them.
//!
//! ```no_run
//! use skillplan_sim::arm::demo::{Task, recordings};
//! let model = Task::Assembly.model().unwrap();
//! let recs = recordings(Task::Assembly, &model, 4, 11).unwrap();
//! assert_eq!(recs.len(), 4);
//! ```

mod geometry;
mod replica;
mod script;
mod task;
mod teleop;
mod workcell;

pub use geometry::{SANDER_GRASP_Z, mate_check, mated_link_pose, nearest_grasp};
pub use replica::{Replica, WorldState};
pub use script::{
    DEMO_DT, DEMO_STREAM, DemoConfig, DemoStep, Demonstration, demonstrate, demonstrations,
};
pub use task::Task;
pub use workcell::*;

use crate::arm::world::{Recording, TaskModel};
use crate::error::Result;

impl Demonstration {
    /// The demonstration as a recording of `model`'s task, through the user's path
    /// ([`Recording::from_arrays`]): time, joints, gripper and object poses per step.
    pub fn recording(&self, model: &TaskModel) -> Result<Recording> {
        let time: Vec<f64> = self.steps.iter().map(|s| s.time).collect();
        let q: Vec<f64> = self
            .steps
            .iter()
            .flat_map(|s| s.q.iter().copied())
            .collect();
        let gripper: Vec<_> = self.steps.iter().map(|s| s.gripper).collect();
        let objects: Vec<_> = self
            .steps
            .iter()
            .flat_map(|s| s.objects.iter().copied())
            .collect();
        Recording::from_arrays(model, &time, &q, &gripper, &objects, None)
    }
}

/// `n` scripted demonstrations of `task` (compiled as `model`) from `seed`, as recordings.
pub fn recordings(task: Task, model: &TaskModel, n: usize, seed: u64) -> Result<Vec<Recording>> {
    demonstrations(task, model, n, seed, &DemoConfig::default())?
        .iter()
        .map(|d| d.recording(model))
        .collect()
}
