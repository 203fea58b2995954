//! What a user's recording does not say, inferred from the spec: which object the gripper
//! holds, and which objects are mated.
//!
//! - Held: from the step the gripper command is closed and every finger link
//!   (`robot.gripper.fingers`) is within `robot.gripper.grasp_tolerance` of one of the
//!   object's shapes (parry distance, the physics' own grasp rule), until the command opens.
//!   Fixed objects are never held; of several candidates the first in the spec's order wins.
//! - Mated: a male mate of one object within its female partner's lock tolerances (the
//!   female mate's `distance`, `angle` and `twist`) mates the pair from that step on (locks
//!   do not release within a run).

use nalgebra::Isometry3;
use parry3d::query;
use parry3d::shape::SharedShape;

use super::TaskModel;
use super::predicates::mate_within;
use crate::arm::convert;
use crate::error::{Error, Result};

/// Parry shapes with their poses in their owner's frame (the extra cylinder turn included).
type Parts = Vec<(SharedShape, Isometry3<f64>)>;

/// The grasp test of a task: the finger links' shapes and the movable objects' shapes.
#[derive(Clone)]
pub(super) struct Grasping {
    /// Per finger: its link and its shapes in the link frame.
    fingers: Vec<(usize, Parts)>,
    /// Per object: its shapes in its frame, `None` for fixed objects.
    objects: Vec<Option<Parts>>,
    tolerance: f64,
}

impl std::fmt::Debug for Grasping {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Grasping")
            .field(
                "fingers",
                &self.fingers.iter().map(|f| f.0).collect::<Vec<_>>(),
            )
            .field("tolerance", &self.tolerance)
            .finish_non_exhaustive()
    }
}

fn parts<'a>(
    owner: &str,
    shapes: impl Iterator<Item = (&'a Isometry3<f64>, &'a crate::arm::model::Shape)>,
) -> Result<Parts> {
    shapes
        .map(|(origin, s)| {
            let (shape, fix) = convert::shape(s).ok_or_else(|| Error::CollisionShape {
                owner: owner.to_string(),
                shape: format!("{s:?}"),
            })?;
            Ok((shape, origin * fix))
        })
        .collect()
}

impl Grasping {
    /// The fingers and objects of `model`. Errors: a finger link without collision shapes
    /// (no grasp could be seen), a shape parry cannot build.
    pub(super) fn new(model: &TaskModel) -> Result<Grasping> {
        let robot = model.robot();
        let spec = model.spec();
        let mut fingers = Vec::new();
        for (i, name) in spec.robot.gripper.fingers.iter().enumerate() {
            let link = robot.link_index(name)?;
            let c = robot.link_collisions(link);
            if c.is_empty() {
                return Err(Error::Spec {
                    path: spec.path().to_path_buf(),
                    key: format!("robot.gripper.fingers[{i}]"),
                    message: format!(
                        "link '{name}' has no collision shapes, so a grasp cannot be inferred"
                    ),
                });
            }
            fingers.push((link, parts(name, c.iter().map(|c| (&c.origin, &c.shape)))?));
        }
        let objects = model
            .objects()
            .iter()
            .map(|o| {
                if o.fixed {
                    return Ok(None);
                }
                parts(&o.name, o.geometry.shapes.iter().map(|(p, s, _)| (p, s))).map(Some)
            })
            .collect::<Result<_>>()?;
        Ok(Grasping {
            fingers,
            objects,
            tolerance: spec.robot.gripper.grasp_tolerance,
        })
    }

    /// The first movable object every finger is within the grasp tolerance of, with the
    /// robot's links at `links` and the objects at `objects` (base frame).
    pub(super) fn grasped(
        &self,
        links: &[Isometry3<f64>],
        objects: &[Isometry3<f64>],
    ) -> Option<usize> {
        self.objects.iter().enumerate().find_map(|(o, shapes)| {
            let shapes = shapes.as_ref()?;
            let near = |(link, finger): &(usize, Parts)| {
                finger.iter().any(|(fs, fp)| {
                    let fpose = convert::pose(&(links[*link] * fp));
                    shapes.iter().any(|(os, op)| {
                        let opose = convert::pose(&(objects[o] * op));
                        query::distance(&fpose, &**fs, &opose, &**os)
                            .is_ok_and(|d| convert::real64(d.distance) <= self.tolerance)
                    })
                })
            };
            self.fingers.iter().all(near).then_some(o)
        })
    }
}

/// Adds to `mates` every `(male object, female object)` pair not yet in it that locks with
/// the objects at `objects`: a male mate of the one within the female mate's tolerances.
pub(super) fn add_mates(
    model: &TaskModel,
    objects: &[Isometry3<f64>],
    mates: &mut Vec<(usize, usize)>,
) {
    let all = model.objects();
    for (a, male) in all.iter().enumerate() {
        for (b, female) in all.iter().enumerate() {
            if a == b || mates.contains(&(a, b)) {
                continue;
            }
            let locks = male.geometry.mates.iter().filter(|m| m.male).any(|m| {
                let mw = objects[a] * m.frame;
                female.geometry.mates.iter().filter(|f| !f.male).any(|f| {
                    mate_within(&mw, &(objects[b] * f.frame), f.twist, f.distance, f.angle)
                })
            });
            if locks {
                mates.push((a, b));
            }
        }
    }
}

/// How far (m or rad, averaged over the gripper joints) the jaw must move back from its
/// furthest point toward one end before [`gripper_from_jaw`] reads a new command.
pub const JAW_HYSTERESIS: f64 = 5e-4;

/// The gripper command of each step read from the gripper joints' motion, for recordings
/// that lack it: the jaw closing means the command is closed, opening means open, still
/// means unchanged. `q` holds the robot's joint values per step (`steps x dof` row-major).
/// The jaw's closure is the mean over the gripper joints of how far each is from its open
/// value toward its closed one (the spec's `robot.gripper.open` / `closed`); the command
/// turns closed once the closure has risen [`JAW_HYSTERESIS`] above its lowest point since
/// the last change, and open once it has fallen that much below its highest. The first
/// step is closed when the jaw is nearer its closed end than its open one. A jaw closing at
/// more than `JAW_HYSTERESIS` per step is read on the step it starts moving. Errors
/// ([`Error::Recording`]): a `q` whose length is not a multiple of the robot's dof.
pub fn gripper_from_jaw(model: &TaskModel, q: &[f64]) -> Result<Vec<crate::arm::execute::Gripper>> {
    use crate::arm::execute::Gripper;
    let dof = model.robot().dof();
    if dof == 0 || q.len() % dof != 0 {
        return Err(Error::Recording {
            field: "q",
            step: None,
            message: format!("{} values are not rows of {dof} joints", q.len()),
        });
    }
    let g = &model.spec().robot.gripper;
    let joints = model.gripper_q();
    let closure = |row: &[f64]| {
        joints
            .iter()
            .zip(g.open.iter().zip(&g.closed))
            .map(|(&k, (&open, &closed))| (row[k] - open) * (closed - open).signum())
            .sum::<f64>()
            / joints.len().max(1) as f64
    };
    let stroke = g
        .open
        .iter()
        .zip(&g.closed)
        .map(|(o, c)| (c - o).abs())
        .sum::<f64>()
        / joints.len().max(1) as f64;
    let mut out = Vec::with_capacity(q.len() / dof);
    let mut rows = q.chunks_exact(dof);
    let Some(first) = rows.next() else {
        return Ok(out);
    };
    let c0 = closure(first);
    let mut cmd = if c0 > 0.5 * stroke {
        Gripper::Close
    } else {
        Gripper::Open
    };
    let (mut lo, mut hi) = (c0, c0);
    out.push(cmd);
    for row in rows {
        let c = closure(row);
        lo = lo.min(c);
        hi = hi.max(c);
        match cmd {
            Gripper::Open if c - lo > JAW_HYSTERESIS => {
                cmd = Gripper::Close;
                hi = c;
            }
            Gripper::Close if hi - c > JAW_HYSTERESIS => {
                cmd = Gripper::Open;
                lo = c;
            }
            _ => {}
        }
        out.push(cmd);
    }
    Ok(out)
}
