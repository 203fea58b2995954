//! The kinematic replica of the world: `execute`'s rules for the jaw, the grasp, the
//! held object and the mate, step by step without physics.

use nalgebra::{Isometry3, Point3};

use super::frames::{end_to_face, grasp_point, hold_half_width, is_near, mate_check, rest_height};
use super::task::{Predicates, Task};
use crate::arm::execute::Gripper;
use crate::arm::model::Robot;
use crate::error::{Error, Result};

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
