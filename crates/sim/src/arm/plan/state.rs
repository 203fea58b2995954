//! The state handed from skill to skill, and where a task starts.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::arm::execute::Gripper;
use crate::arm::kinematics::{IkConfig, ik};
use crate::arm::model::Robot;
use crate::arm::scene::Workcell;
use crate::arm::skills::{Replica, Task, WorldState};
use crate::error::Result;

/// The state handed from skill to skill.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmState {
    /// Joint values.
    pub q: Vec<f64>,
    /// The last gripper command.
    pub gripper: Gripper,
    /// Objects, grasp, mate, jaw.
    pub world: WorldState,
}

impl ArmState {
    /// At `q` with the gripper open and the objects of `cell` resting where they are.
    pub fn new(robot: &Robot, task: Task, cell: &Workcell, q: Vec<f64>) -> Result<ArmState> {
        let replica = Replica::new(task, robot)?;
        let mut q = q;
        q[replica.jaw_index()] = replica.jaw_open();
        Ok(ArmState {
            q,
            gripper: Gripper::Open,
            world: WorldState {
                objects: cell.objects.iter().map(|o| o.pose).collect(),
                grasp: None,
                mated: false,
                jaw: replica.jaw_open(),
            },
        })
    }
}

/// The default start of a task: top down above the table's front (assembly: 0.4 m out,
/// 0.36 m up, the hand turned as at the WAM's IK seed; workshop: 0.35 m out, 0.38 m up).
pub fn default_start(task: Task) -> Isometry3<f64> {
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    match task {
        Task::Assembly => Isometry3::from_parts(
            Translation3::new(0.4, 0.0, 0.36),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI) * down,
        ),
        Task::Workshop => Isometry3::from_parts(Translation3::new(0.35, 0.0, 0.38), down),
    }
}

/// The state a task starts from: the arm at the grasp-frame pose `start` (IK from
/// [`Task::ik_seed`], straight down the seed's branch first, then with restarts), the
/// gripper open, the objects of `cell` where they rest. Errors: a pose IK cannot reach.
pub fn start_state(
    robot: &Robot,
    task: Task,
    cell: &Workcell,
    start: &Isometry3<f64>,
) -> Result<ArmState> {
    let grasp_link = robot.link_index("grasp_link")?;
    let direct = IkConfig {
        restarts: 0,
        null_space_gain: 0.0,
        ..IkConfig::default()
    };
    let q = ik(robot, grasp_link, start, &task.ik_seed(), &direct)
        .or_else(|_| {
            let retried = IkConfig {
                restarts: 30,
                ..IkConfig::default()
            };
            ik(robot, grasp_link, start, &task.ik_seed(), &retried)
        })?
        .q;
    ArmState::new(robot, task, cell, q)
}
