//! Where a skill's search starts: the hint geometry of the built-in tasks, a learned start
//! distribution, or a broad one around the start pose.

use nalgebra::{DMatrix, DVector, Isometry3, Translation3, Vector3};
use skillplan_core::cem::Surrogate;

use super::config::{PlanConfig, SearchStart};
use super::problem::{DIM, WAYPOINTS};
use super::state::ArmState;
use crate::arm::collision::{RobotCollider, StaticScene};
use crate::arm::kinematics::{IkConfig, fk_unchecked, ik};
use crate::arm::model::Robot;
use crate::arm::scene::{SANDER_BODY, VISE_SIZE};
use crate::arm::skills::{
    ArmSkill, Task, mated_link_pose, mated_link_pose_on, nearest_grasp, node_side_faces,
};
use crate::error::{Error, Result};

fn raised(p: &Isometry3<f64>, h: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p.translation.vector + Vector3::new(0.0, 0.0, h)),
        p.rotation,
    )
}

/// Hint waypoints of a skill from `start` (grasp frame at `ee`): the geometry the skill is
/// about, not the learned model (the model scores the samples). APPROACH: 11 cm above the
/// nearest grasp; GRASP: down to it; ALIGN: lift 8 cm, over to 6.5 cm out from the node
/// face toward the link (the held link turned to line up, 2.7 cm up), down to it; PLACE:
/// slide onto the face; RELEASE: stay; DISENGAGE: 12 cm up; LIFT: 23 cm up, over the vise
/// (the sander's bottom 6 cm above its top). Also whether the last waypoint must be precise.
fn hint_waypoints(
    task: Task,
    skill: ArmSkill,
    start: &ArmState,
    ee: &Isometry3<f64>,
    face: Option<Vector3<f64>>,
) -> ([Isometry3<f64>; WAYPOINTS], bool) {
    let objects = &start.world.objects;
    let rel = start
        .world
        .grasp
        .unwrap_or_else(|| ee.inverse() * objects[0]);
    let thirds = |target: Isometry3<f64>| {
        [
            ee.lerp_slerp(&target, 1.0 / 3.0),
            ee.lerp_slerp(&target, 2.0 / 3.0),
            target,
        ]
    };
    match (task, skill) {
        (_, ArmSkill::Approach) => (
            thirds(raised(&nearest_grasp(task, &objects[0], ee), 0.11)),
            false,
        ),
        (_, ArmSkill::Grasp) => {
            let g = nearest_grasp(task, &objects[0], ee);
            let above = raised(&g, 0.03);
            ([ee.lerp_slerp(&above, 0.5), above, g], true)
        }
        (Task::Assembly, ArmSkill::Align) => {
            let n = face.unwrap_or_else(|| node_side_faces(&objects[0], &objects[1])[0]);
            let align = align_pose(&objects[0], &objects[1], &n) * rel.inverse();
            ([raised(ee, 0.08), raised(&align, 0.05), align], false)
        }
        (Task::Assembly, ArmSkill::Place) => {
            let (mated, n) = mated_link_pose(&objects[0], &objects[1]);
            let place = Isometry3::from_parts(
                Translation3::from(
                    mated.translation.vector - n * 0.001 + Vector3::new(0.0, 0.0, 0.001),
                ),
                mated.rotation,
            ) * rel.inverse();
            (thirds(place), true)
        }
        (_, ArmSkill::Release) => ([*ee; WAYPOINTS], false),
        (_, ArmSkill::Disengage) => (
            [raised(ee, 0.04), raised(ee, 0.08), raised(ee, 0.12)],
            false,
        ),
        (Task::Workshop, ArmSkill::Lift) => {
            let vise = objects[1];
            let top = vise.translation.z + 0.5 * VISE_SIZE[2];
            let sander = Isometry3::from_parts(
                Translation3::new(
                    vise.translation.x,
                    vise.translation.y,
                    top + 0.5 * SANDER_BODY[2] + 0.06,
                ),
                objects[0].rotation,
            );
            let target = sander * rel.inverse();
            ([raised(ee, 0.23), raised(&target, 0.03), target], false)
        }
        // A skill of the other task: up and over object 1.
        _ => (
            thirds(Isometry3::from_parts(
                Translation3::from(objects[1].translation.vector + Vector3::new(0.0, 0.0, 0.2)),
                ee.rotation,
            )),
            false,
        ),
    }
}

/// ALIGN's target: the held link 6.5 cm out from the node face `n` and 2.7 cm up, lined up
/// for PLACE.
fn align_pose(link: &Isometry3<f64>, node: &Isometry3<f64>, n: &Vector3<f64>) -> Isometry3<f64> {
    let mated = mated_link_pose_on(link, node, n);
    Isometry3::from_parts(
        Translation3::from(mated.translation.vector + n * 0.065 + Vector3::new(0.0, 0.0, 0.027)),
        mated.rotation,
    )
}

/// The node face ALIGN aims for: of the four, the first toward the link
/// ([`node_side_faces`]) whose ALIGN pose the arm reaches (IK from the start) without
/// touching the scene or itself; `None` if none is (the nearest face then). The skill model
/// does not mind which face (its features are symmetric under the node's rotations); the
/// arm does: a face on the robot's side can leave no room for the hand.
fn reachable_face(
    robot: &Robot,
    collider: &RobotCollider,
    grasp_link: usize,
    scene: &StaticScene,
    start: &ArmState,
    ee: &Isometry3<f64>,
) -> Option<Vector3<f64>> {
    let objects = &start.world.objects;
    let rel = start
        .world
        .grasp
        .unwrap_or_else(|| ee.inverse() * objects[0]);
    let cfg = IkConfig {
        restarts: 4,
        ..IkConfig::default()
    };
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    node_side_faces(&objects[0], &objects[1])
        .into_iter()
        .find(|n| {
            let target = align_pose(&objects[0], &objects[1], n) * rel.inverse();
            ik(robot, grasp_link, &target, &start.q, &cfg).is_ok_and(|sol| {
                fk_unchecked(robot, &sol.q, &mut poses);
                !collider.in_collision(&poses, scene)
            })
        })
}

/// Where the search starts: the hint waypoints ([`hint_waypoints`]) as offsets from the
/// start pose, with segment durations for about 0.15 m/s and 0.6 rad/s (at least 0.3 s;
/// RELEASE 0.2 s each, the jaw opening); position spread 2 cm (2 mm at a precise last
/// waypoint), angle spread 0.08 rad (a precise skill: 0.02, its last waypoint 0.01), durations
/// 0.2 s.
fn initial_surrogate(
    task: Task,
    skill: ArmSkill,
    start: &ArmState,
    ee: &Isometry3<f64>,
    face: Option<Vector3<f64>>,
) -> Surrogate {
    let (wps, precise) = hint_waypoints(task, skill, start, ee, face);
    let mut mean = Vec::with_capacity(DIM);
    let mut var = Vec::with_capacity(DIM);
    let mut durations = Vec::with_capacity(WAYPOINTS);
    let mut from = *ee;
    for (k, wp) in wps.iter().enumerate() {
        let dp = wp.translation.vector - ee.translation.vector;
        let (r, p, y) = (wp.rotation * ee.rotation.inverse()).euler_angles();
        mean.extend([dp.x, dp.y, dp.z, r, p, y]);
        let (sp, sa) = match (precise, k == WAYPOINTS - 1) {
            (true, true) => (0.002f64, 0.01f64),
            (true, false) => (0.02, 0.02),
            _ => (0.02, 0.08),
        };
        var.extend([sp * sp, sp * sp, sp * sp, sa * sa, sa * sa, sa * sa]);
        let d = (wp.translation.vector - from.translation.vector).norm();
        let a = wp.rotation.angle_to(&from.rotation);
        durations.push(if skill == ArmSkill::Release {
            0.2
        } else {
            (d / 0.15).max(a / 0.6).max(0.3)
        });
        from = *wp;
    }
    for t in durations {
        mean.push(t);
        var.push(0.2 * 0.2);
    }
    Surrogate::gaussian(
        DVector::from_vec(mean),
        DMatrix::from_diagonal(&DVector::from_vec(var)),
    )
    .expect("a positive diagonal")
}

/// The diagonal term's scale of the hint start: positions 1 cm, angles 0.03 rad (the last
/// waypoint of GRASP and PLACE: 1 mm, 0.01 rad), durations 0.1 s.
fn hint_scale(precise: bool) -> Vec<f64> {
    let mut v = Vec::with_capacity(DIM);
    for k in 0..WAYPOINTS {
        if precise && k == WAYPOINTS - 1 {
            v.extend([0.001, 0.001, 0.001, 0.01, 0.01, 0.01]);
        } else {
            v.extend([0.01, 0.01, 0.01, 0.03, 0.03, 0.03]);
        }
    }
    v.extend([0.1; WAYPOINTS]);
    v
}

/// A learned start distribution ([`LearnedStarts::map`](crate::arm::world::LearnedStarts::map)) as the planner's parameters: each
/// waypoint as an offset from the start pose (position, and the rotation's roll, pitch,
/// yaw; its rotation-vector covariance taken for theirs), each duration within the timing
/// bounds. The diagonal term's scale is the distribution's own spread.
fn learned_surrogate(
    dist: &crate::arm::world::StartDistribution,
    ee: &Isometry3<f64>,
    cfg: &PlanConfig,
) -> Result<(Surrogate, Vec<f64>)> {
    if dist.waypoints.len() != WAYPOINTS {
        return Err(Error::Invalid {
            field: "waypoints",
            reason: format!(
                "the planner moves through {WAYPOINTS} waypoints, the skill has {}",
                dist.waypoints.len()
            ),
        });
    }
    dist.surrogate(ee, [cfg.min_segment, cfg.max_segment])
}

/// [`SearchStart::Broad`]: every waypoint at the start pose.
fn broad_surrogate(position: f64, angle: f64) -> (Surrogate, Vec<f64>) {
    let mut mean = vec![0.0; DIM];
    let mut sd = Vec::with_capacity(DIM);
    for _ in 0..WAYPOINTS {
        sd.extend([position, position, position, angle, angle, angle]);
    }
    for k in 0..WAYPOINTS {
        mean[6 * WAYPOINTS + k] = 0.5;
        sd.push(0.2);
    }
    let var = DVector::from_iterator(DIM, sd.iter().map(|s| s * s));
    (
        Surrogate::gaussian(DVector::from_vec(mean), DMatrix::from_diagonal(&var))
            .expect("a positive diagonal"),
        sd,
    )
}

/// The search start of `skill` from `start` (grasp frame at `start_pose`) as `cfg.start`
/// says ([`SearchStart`]): the initial surrogate and the diagonal term's scale. Errors: a
/// learned start without an equivalent frame of rank `cfg.frame_rank`, or with another
/// number of waypoints.
pub(super) fn search_start(
    robot: &Robot,
    collider: &RobotCollider,
    task: Task,
    skill: ArmSkill,
    grasp_link: usize,
    scene: &StaticScene,
    start: &ArmState,
    start_pose: &Isometry3<f64>,
    cfg: &PlanConfig,
) -> Result<(Surrogate, Vec<f64>)> {
    Ok(match &cfg.start {
        SearchStart::Hint => {
            let face = if task == Task::Assembly && skill == ArmSkill::Align {
                reachable_face(robot, collider, grasp_link, scene, start, start_pose)
            } else {
                None
            };
            let precise = hint_waypoints(task, skill, start, start_pose, face).1;
            (
                initial_surrogate(task, skill, start, start_pose, face),
                hint_scale(precise),
            )
        }
        SearchStart::Learned(learned) => {
            let (model, starts) = &**learned;
            let dist = starts
                .map_ranked(
                    model,
                    skill.name(),
                    start_pose,
                    &start.world.objects,
                    cfg.frame_rank,
                )?
                .ok_or_else(|| Error::Invalid {
                    field: "frame_rank",
                    reason: format!(
                        "{}'s object has no equivalent frame of rank {}",
                        skill.name(),
                        cfg.frame_rank
                    ),
                })?;
            learned_surrogate(&dist, start_pose, cfg)?
        }
        SearchStart::Broad { position, angle } => broad_surrogate(*position, *angle),
    })
}
