//! The kinematic world a planner rolls out in, by the spec's rules: the gripper joints move
//! at their velocity limits toward the command's end, an object every finger touches while
//! closing is grasped and then follows the end frame, a male mate within its partner's lock
//! tolerances locks (locks do not release within a run).
//!
//! The same rules as a recording's inference ([`super::Recording::from_arrays`]), applied
//! step by step from a command and an end frame instead of read off recorded poses.

use nalgebra::Isometry3;

use super::TaskModel;
use super::infer::{Grasping, add_mates};
use crate::arm::execute::Gripper;
use crate::arm::kinematics::fk_unchecked;
use crate::error::Result;

/// The world's state along a rollout.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplicaState {
    /// Object poses (base frame), in the spec's order.
    pub objects: Vec<Isometry3<f64>>,
    /// The held object and its pose in the end frame.
    pub held: Option<(usize, Isometry3<f64>)>,
    /// Locked `(male, female)` pairs.
    pub mates: Vec<(usize, usize)>,
    /// The gripper joints' values, in the spec's order.
    pub jaw: Vec<f64>,
}

/// The spec's kinematic world (module doc).
#[derive(Clone, Debug)]
pub struct Replica {
    grasping: Grasping,
    /// Per gripper joint: its `q` index, open and closed values, velocity limit.
    joints: Vec<(usize, f64, f64, f64)>,
}

impl Replica {
    /// For `model`'s task. Errors: a finger link without collision shapes.
    pub fn new(model: &TaskModel) -> Result<Replica> {
        let robot = model.robot();
        let g = &model.spec().robot.gripper;
        let limits: Vec<_> = robot.q_limits().collect();
        let joints = model
            .gripper_q()
            .iter()
            .zip(g.open.iter().zip(&g.closed))
            .map(|(&k, (&open, &closed))| (k, open, closed, limits[k].velocity))
            .collect();
        Ok(Replica {
            grasping: Grasping::new(model)?,
            joints,
        })
    }

    /// The start of a trial: the objects at `objects`, the gripper open, nothing held or
    /// mated.
    pub fn start(&self, objects: Vec<Isometry3<f64>>) -> ReplicaState {
        ReplicaState {
            objects,
            held: None,
            mates: Vec::new(),
            jaw: self.joints.iter().map(|j| j.1).collect(),
        }
    }

    /// One step of `dt` seconds with command `cmd`, the arm at `q` (its gripper entries
    /// are overwritten with the jaw's new values) and the end frame at `ee`: the jaw moves,
    /// an open command lets go, a closing jaw that touches an object with every finger grasps
    /// it, the held object follows the end frame, new locks are made. (The robot's links are
    /// computed only for the grasp test, while the jaw closes on nothing.)
    pub fn step(
        &self,
        model: &TaskModel,
        s: &mut ReplicaState,
        cmd: Gripper,
        q: &mut [f64],
        ee: &Isometry3<f64>,
        dt: f64,
    ) {
        let moving = !(cmd == Gripper::Close && s.held.is_some());
        if cmd == Gripper::Open {
            s.held = None;
        }
        for (j, &(_, open, closed, v)) in s.jaw.iter_mut().zip(&self.joints) {
            let target = if cmd == Gripper::Open { open } else { closed };
            if moving {
                let step = (target - *j).clamp(-v * dt, v * dt);
                *j += step;
            }
        }
        for (&(k, ..), &j) in self.joints.iter().zip(&s.jaw) {
            q[k] = j;
        }
        if cmd == Gripper::Close && s.held.is_none() {
            let robot = model.robot();
            let mut links = vec![Isometry3::identity(); robot.num_links()];
            fk_unchecked(robot, q, &mut links);
            if let Some(o) = self.grasping.grasped(&links, &s.objects) {
                s.held = Some((o, ee.inverse() * s.objects[o]));
            }
        }
        if let Some((o, rel)) = s.held {
            s.objects[o] = ee * rel;
        }
        add_mates(model, &s.objects, &mut s.mates);
    }
}
