//! The kinematic replica of the world: `execute`'s rules for the jaw, the grasp, the
//! held object and the mate, step by step without physics.

use nalgebra::{Isometry3, Point3};

use super::geometry::{grasp_point, hold_half_width, mate_check};
use super::task::Task;
use crate::arm::execute::Gripper;
use crate::arm::world::TaskModel;
use crate::error::{Error, Result};

/// Object state along a demonstration.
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
    /// For `task` compiled as `model`: the jaw is the spec's first gripper joint.
    pub fn new(task: Task, model: &TaskModel) -> Result<Replica> {
        let k = *model.gripper_q().first().ok_or(Error::Invalid {
            field: "robot.gripper.joints",
            reason: "no gripper joint".into(),
        })?;
        let lim = model.robot().q_limits().nth(k).expect("q index");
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
}
