//! Checks of a trial: whether a placement can be one, whether a skill did its job.

use nalgebra::Isometry3;
use parry3d::query;

use super::problem::shapes_of;
use super::state::ArmState;
use crate::arm::collision::{Body, RobotCollider};
use crate::arm::convert;
use crate::arm::kinematics::fk_unchecked;
use crate::arm::model::Robot;
use crate::arm::scene::{TABLE_SIZE, Workcell};
use crate::arm::skills::{ArmSkill, Replica, Task, end_to_face, sander_above_vise};
use crate::error::Result;

/// Deepest overlap (m) of two objects, or of the robot's start pose with the scene, that a
/// placement may have: touching is fine, interpenetrating bodies are not a scene.
pub const PLACEMENT_PENETRATION: f64 = 0.001;

/// Why a placement cannot be a trial, if it cannot: an object whose centre is off the
/// table, two objects that interpenetrate (deeper than [`PLACEMENT_PENETRATION`]), or the
/// robot at its start configuration `q` touching the scene. An unreachable placement is
/// not caught here; the planner finds it out within its rejection budget.
pub fn placement_problem(
    robot: &Robot,
    collider: &RobotCollider,
    cell: &Workcell,
    q: &[f64],
) -> Result<Option<String>> {
    let table = &cell.table.pose.translation;
    for o in &cell.objects {
        let c = o.pose.translation.vector;
        let dx = (c.x - table.x).abs() - 0.5 * TABLE_SIZE[0];
        let dy = (c.y - table.y).abs() - 0.5 * TABLE_SIZE[1];
        if dx > 0.0 || dy > 0.0 {
            return Ok(Some(format!(
                "the {} at ({:.3}, {:.3}) is off the table",
                o.name, c.x, c.y
            )));
        }
    }
    for (i, a) in cell.objects.iter().enumerate() {
        for b in &cell.objects[i + 1..] {
            for (sa, la) in shapes_of(a.kind) {
                for (sb, lb) in shapes_of(b.kind) {
                    let c = query::contact(
                        &convert::pose(&(a.pose * la)),
                        &*sa,
                        &convert::pose(&(b.pose * lb)),
                        &*sb,
                        0.0,
                    )
                    .ok()
                    .flatten();
                    if let Some(c) = c.filter(|c| convert::real64(c.dist) < -PLACEMENT_PENETRATION)
                    {
                        return Ok(Some(format!(
                            "the {} and the {} overlap by {:.1} mm",
                            a.name,
                            b.name,
                            -1e3 * convert::real64(c.dist)
                        )));
                    }
                }
            }
        }
    }
    let scene = cell.static_scene()?;
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    fk_unchecked(robot, q, &mut poses);
    if let Some((link, body)) = collider.colliding_pairs(&poses, &scene).first() {
        let other = match body {
            Body::Obstacle(k) => scene
                .obstacles()
                .get(*k)
                .map(|o| o.name.clone())
                .unwrap_or_default(),
            Body::Link(l) => robot.link_name(*l).to_string(),
        };
        return Ok(Some(format!(
            "the robot's start pose touches the {other} (link {})",
            robot.link_name(*link)
        )));
    }
    Ok(None)
}

/// Whether `skill` did its job, judged on the replica's end state with the grasp frame at
/// `ee`: APPROACH `near`; GRASP grasped; ALIGN grasped, lifted and a link end within 15 cm
/// of a node face; PLACE mated and held; RELEASE mated and let go; DISENGAGE mated, jaw open
/// and the grasp frame 5 cm above the link; LIFT held with the sander above the vise.
pub fn skill_done(
    task: Task,
    robot: &Robot,
    cell: &Workcell,
    skill: ArmSkill,
    end: &ArmState,
    ee: &Isometry3<f64>,
) -> Result<bool> {
    let replica = Replica::new(task, robot)?;
    let w = &end.world;
    let p = replica.predicates(w, end.gripper, ee);
    Ok(match skill {
        ArmSkill::Approach => p.near,
        ArmSkill::Grasp => p.grasped,
        ArmSkill::Align => {
            p.grasped && p.lifted && !p.mated && end_to_face(&w.objects[0], &w.objects[1]) < 0.15
        }
        ArmSkill::Place => p.mated && p.grasped,
        ArmSkill::Release => p.mated && !p.grasped,
        ArmSkill::Disengage => {
            p.mated
                && !p.grasped
                && p.jaw_open
                && ee.translation.z > w.objects[0].translation.z + 0.05
        }
        ArmSkill::Lift => p.grasped && sander_above_vise(cell, &w.objects[0]),
    })
}
