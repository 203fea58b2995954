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

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::query;
use parry3d::shape::SharedShape;
use skillplan_core::cem::{
    CemConfig, CemResult, IterationTrace, Objective, Problem, Rejection, Surrogate, optimize,
};

use skillplan_core::skill::SkillLibrary;
use skillplan_core::task::ActionProblem;

use super::collision::{RobotCollider, StaticScene};
use super::convert;
use super::execute::{ExecuteConfig, ExecutionReport, Gripper, execute};
use super::kinematics::{IkConfig, fk_link, fk_unchecked, ik};
use super::model::Robot;
use super::scene::{ObjectKind, SANDER_BODY, VISE_SIZE, Workcell};
use super::skills::{
    ArmSkill, DEMO_DT, DemoStep, Demonstration, LearnConfig, N_FEATURES, Replica, Task, WorldState,
    end_to_face, mate_check, mated_link_pose, mated_link_pose_on, nearest_grasp, node_side_faces,
    push_features, sander_above_vise, segment, segment_features, task_kinds,
};
use super::spec::TaskSpec;
use super::world::{LearnedStarts, Recording, TaskModel, learn_starts};
use crate::error::{Error, Result};

/// Waypoints per skill.
pub const WAYPOINTS: usize = 3;
/// Parameters per skill.
pub const DIM: usize = 7 * WAYPOINTS;

/// Deepest penetration (m) of a held object into the table or another object that is
/// not an `object_collision`.
pub const HELD_PENETRATION: f64 = 0.002;

/// Settings of the arm planner.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanConfig {
    /// The CEM settings.
    pub cem: CemConfig,
    /// Planning step (s).
    pub dt: f64,
    /// Shortest segment (s).
    pub min_segment: f64,
    /// Longest segment (s).
    pub max_segment: f64,
    /// GRASP's closing time at the end (s).
    pub close_time: f64,
    /// IK tolerance of a step (m; the angle tolerance is 10 times it, in rad).
    pub ik_tolerance: f64,
    /// Gain of the per-step IK's null-space pull toward mid-range (redundant arms only: it
    /// keeps the WAM's spare degree of freedom away from its limits).
    pub null_space_gain: f64,
    /// Reject (`no_grasp`, `no_mate`) GRASP samples that end without a grasp and PLACE
    /// samples whose link does not end within this margin of a mate (distance m, angle
    /// rad; tighter than the 5 mm / 0.05 rad lock so that rapier, whose held link may sit a
    /// little differently, locks too). `None` leaves the choice to the likelihood alone.
    pub effect_margin: Option<(f64, f64)>,
    /// GRASP's steps keep the robot this far (m) from the scene (rapier counts contacts
    /// closer than 1 mm; the fingers pass close to the table there).
    pub grasp_clearance: f64,
    /// PLACE's held link may run into the node it mates with (by default it is an obstacle
    /// like the others: rapier's node, pushed before the lock, would slide away; `run_task`
    /// falls back to this when PLACE is infeasible otherwise).
    pub place_node_free: bool,
    /// Where each skill's search starts ([`SearchStart`]).
    pub start: SearchStart,
    /// With a learned start: which of the equivalent frames of the skill's object it maps
    /// through (0: the nearest; [`run_task`] falls back to the next ones when a skill is
    /// infeasible).
    pub frame_rank: usize,
    /// Reject samples whose rollout misses the skill's declared effects (with a learned
    /// start, the spec's `effects`; otherwise [`PlanConfig::effect_margin`]'s two rules).
    pub effects: bool,
}

/// Where a skill's search starts.
#[derive(Clone, Debug, Default)]
pub enum SearchStart {
    /// Hand-computed geometry of the two built-in tasks ([`hint_waypoints`]): what the
    /// planner knew before skills were learned from data; kept as an ablation.
    #[default]
    Hint,
    /// From the demonstrations alone: where each skill's demonstrated segments ended, in
    /// the frame of its object, mapped into the scene, with their spread
    /// ([`LearnedStarts::map`]); the planner's diagonal term takes the same spread.
    Learned(Arc<(TaskModel, LearnedStarts)>),
    /// Stay at the skill's start pose, position spread `position` (m), angle spread `angle`
    /// (rad), segments of 0.5 s (spread 0.2 s): what the planner does knowing nothing.
    Broad {
        /// Position spread (m).
        position: f64,
        /// Angle spread (rad).
        angle: f64,
    },
}

impl PartialEq for SearchStart {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (SearchStart::Hint, SearchStart::Hint) => true,
            (SearchStart::Learned(a), SearchStart::Learned(b)) => Arc::ptr_eq(a, b),
            (
                SearchStart::Broad { position, angle },
                SearchStart::Broad {
                    position: p,
                    angle: a,
                },
            ) => position == p && angle == a,
            _ => false,
        }
    }
}

impl SearchStart {
    /// Learned from scripted demonstrations of a built-in task, through that task's spec
    /// (`assets/tasks/<task>.toml`) and segmented with segments of at least `min_len` steps.
    pub fn learned_from(task: Task, demos: &[Demonstration], min_len: usize) -> Result<Self> {
        let model = TaskModel::new(TaskSpec::builtin(task.name())?)?;
        let recs = demos
            .iter()
            .map(|d| Recording::from_demonstration(&model, d))
            .collect::<Result<Vec<_>>>()?;
        let starts = learn_starts(&model, &recs, min_len)?;
        Ok(SearchStart::Learned(Arc::new((model, starts))))
    }
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            cem: CemConfig {
                n_samples: 60,
                n_iter: 8,
                alpha: 0.7,
                max_rejections: 3000,
                diag_initial: 1.0,
                ..CemConfig::default()
            },
            dt: 0.05,
            min_segment: 0.1,
            max_segment: 2.5,
            close_time: 0.5,
            ik_tolerance: 1e-4,
            null_space_gain: 0.05,
            effect_margin: Some((0.0025, 0.025)),
            grasp_clearance: 0.0015,
            place_node_free: false,
            start: SearchStart::Hint,
            frame_rank: 0,
            effects: true,
        }
    }
}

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

/// A rolled-out skill trajectory.
#[derive(Clone, Debug)]
pub struct SkillRollout {
    /// Joint values per step, row-major (`steps x dof`; step 0 is the start).
    pub q: Vec<f64>,
    /// Gripper command per step.
    pub gripper: Vec<Gripper>,
    /// Grasp frame per step.
    pub ee: Vec<Isometry3<f64>>,
    /// Object poses per step.
    pub objects: Vec<Vec<Isometry3<f64>>>,
    /// Where it ends.
    pub end: ArmState,
}

impl SkillRollout {
    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.gripper.len()
    }
}

/// The planning problem of one skill.
#[derive(Debug)]
pub struct SkillProblem<'a> {
    robot: &'a Robot,
    collider: &'a RobotCollider,
    task: Task,
    skill: ArmSkill,
    goal: Option<ArmSkill>,
    start: ArmState,
    start_pose: Isometry3<f64>,
    scene: StaticScene,
    held_obstacles: Vec<(SharedShape, Isometry3<f64>, usize)>,
    held_shapes: Vec<(SharedShape, Isometry3<f64>)>,
    replica: Replica,
    grasp_link: usize,
    cfg: PlanConfig,
    init: Surrogate,
    scale: Vec<f64>,
}

fn shapes_of(kind: ObjectKind) -> Vec<(SharedShape, Isometry3<f64>)> {
    kind.shapes()
        .into_iter()
        .filter_map(|(local, s, _)| convert::shape(&s).map(|(sh, fix)| (sh, local * fix)))
        .collect()
}

impl<'a> SkillProblem<'a> {
    /// The problem of `skill` (goal `goal`) from `start` in `cell` (its objects' kinds; the
    /// poses are the state's).
    pub fn new(
        robot: &'a Robot,
        collider: &'a RobotCollider,
        task: Task,
        cell: &Workcell,
        skill: ArmSkill,
        goal: Option<ArmSkill>,
        start: ArmState,
        cfg: &PlanConfig,
    ) -> Result<SkillProblem<'a>> {
        let grasp_link = robot.link_index("grasp_link")?;
        let replica = Replica::new(task, robot)?;
        let mut current = cell.clone();
        for (o, p) in current.objects.iter_mut().zip(&start.world.objects) {
            o.pose = *p;
        }
        let held: Vec<usize> = if start.world.grasp.is_some() {
            vec![0]
        } else {
            vec![]
        };
        let scene = current.static_scene_without(&held)?;
        // What a held object may hit: the table and the other objects (PLACE: not the node).
        let mut held_obstacles = Vec::new();
        if start.world.grasp.is_some() {
            for (local, s) in &current.table.shapes {
                if let Some((sh, fix)) = convert::shape(s) {
                    held_obstacles.push((sh, current.table.pose * local * fix, usize::MAX));
                }
            }
            for (i, o) in current.objects.iter().enumerate().skip(1) {
                if skill == ArmSkill::Place && i == 1 && cfg.place_node_free {
                    continue;
                }
                for (sh, local) in shapes_of(o.kind) {
                    held_obstacles.push((sh, o.pose * local, i));
                }
            }
        }
        let held_shapes = shapes_of(task_kinds(task)[0]);
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        fk_unchecked(robot, &start.q, &mut poses);
        let start_pose = poses[grasp_link];
        let (init, scale) = match &cfg.start {
            SearchStart::Hint => {
                let face = if task == Task::Assembly && skill == ArmSkill::Align {
                    reachable_face(robot, collider, grasp_link, &scene, &start, &start_pose)
                } else {
                    None
                };
                let precise = hint_waypoints(task, skill, &start, &start_pose, face).1;
                (
                    initial_surrogate(task, skill, &start, &start_pose, face),
                    hint_scale(precise),
                )
            }
            SearchStart::Learned(learned) => {
                let (model, starts) = &**learned;
                let dist = starts
                    .map_ranked(
                        model,
                        skill.name(),
                        &start_pose,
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
                learned_surrogate(&dist, &start_pose, cfg)?
            }
            SearchStart::Broad { position, angle } => broad_surrogate(*position, *angle),
        };
        Ok(SkillProblem {
            robot,
            collider,
            task,
            skill,
            goal,
            start,
            start_pose,
            scene,
            held_obstacles,
            held_shapes,
            replica,
            grasp_link,
            cfg: cfg.clone(),
            init,
            scale,
        })
    }

    /// The waypoint poses of `xi`.
    pub fn waypoints(&self, xi: &[f64]) -> Vec<Isometry3<f64>> {
        (0..WAYPOINTS)
            .map(|k| offset_pose(&self.start_pose, &xi[6 * k..6 * k + 6]))
            .collect()
    }

    fn held_collides(&self, object: &Isometry3<f64>) -> bool {
        self.held_shapes.iter().any(|(s, local)| {
            let p = convert::pose(&(object * local));
            self.held_obstacles.iter().any(|(o, op, _)| {
                // Touching within HELD_PENETRATION is allowed (a mated link's end disc rests
                // on the table).
                query::contact(&p, &**s, &convert::pose(op), &**o, 0.0)
                    .map(|c| c.is_some_and(|c| convert::real64(c.dist) < -HELD_PENETRATION))
                    .unwrap_or(false)
            })
        })
    }
}

fn offset_pose(start: &Isometry3<f64>, o: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(start.translation.vector + Vector3::new(o[0], o[1], o[2])),
        UnitQuaternion::from_euler_angles(o[3], o[4], o[5]) * start.rotation,
    )
}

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

/// A learned start distribution ([`LearnedStarts::map`]) as the planner's parameters: each
/// waypoint as an offset from the start pose (position, and the rotation's roll, pitch,
/// yaw; its rotation-vector covariance taken for theirs), each duration within the timing
/// bounds. The diagonal term's scale is the distribution's own spread.
fn learned_surrogate(
    dist: &super::world::StartDistribution,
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
    let mut mean = Vec::with_capacity(DIM);
    let mut cov = DMatrix::zeros(DIM, DIM);
    for (k, (wp, pc, rc)) in dist.waypoints.iter().enumerate() {
        let dp = wp.translation.vector - ee.translation.vector;
        let (r, p, y) = (wp.rotation * ee.rotation.inverse()).euler_angles();
        mean.extend([dp.x, dp.y, dp.z, r, p, y]);
        for a in 0..3 {
            for b in 0..3 {
                cov[(6 * k + a, 6 * k + b)] = pc[(a, b)];
                cov[(6 * k + 3 + a, 6 * k + 3 + b)] = rc[(a, b)];
            }
        }
    }
    for (k, (t, sd)) in dist.durations.iter().enumerate() {
        mean.push(t.clamp(cfg.min_segment, cfg.max_segment));
        cov[(6 * WAYPOINTS + k, 6 * WAYPOINTS + k)] = sd * sd;
    }
    let scale = (0..DIM).map(|i| cov[(i, i)].sqrt()).collect();
    Ok((Surrogate::gaussian(DVector::from_vec(mean), cov)?, scale))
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

impl Problem for SkillProblem<'_> {
    type Rollout = SkillRollout;

    fn dim(&self) -> usize {
        DIM
    }

    fn rollout(&self, xi: &[f64]) -> std::result::Result<SkillRollout, Rejection> {
        let robot = self.robot;
        let dof = robot.dof();
        let jaw_k = self.replica.jaw_index();
        let ik_cfg = IkConfig {
            restarts: 0,
            max_iterations: 50,
            position_tolerance: self.cfg.ik_tolerance,
            angle_tolerance: 10.0 * self.cfg.ik_tolerance,
            null_space_gain: self.cfg.null_space_gain,
            ..IkConfig::default()
        };
        let limits: Vec<_> = robot.q_limits().collect();
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        let mut state = self.start.clone();
        let mut out = SkillRollout {
            q: self.start.q.clone(),
            gripper: vec![self.start.gripper],
            ee: vec![self.start_pose],
            objects: vec![state.world.objects.clone()],
            end: self.start.clone(),
        };
        let motion_cmd = match self.skill {
            ArmSkill::Grasp => Gripper::Open,
            s => s.start_gripper(),
        };
        // The targets: motion steps, then GRASP's closing at the last pose.
        let wps = self.waypoints(xi);
        let mut targets: Vec<(Isometry3<f64>, Gripper)> = Vec::new();
        let mut from = self.start_pose;
        for (k, wp) in wps.iter().enumerate() {
            let t = xi[6 * WAYPOINTS + k].clamp(self.cfg.min_segment, self.cfg.max_segment);
            let n = (t / self.cfg.dt).round().max(1.0) as usize;
            for i in 1..=n {
                targets.push((from.lerp_slerp(wp, i as f64 / n as f64), motion_cmd));
            }
            from = *wp;
        }
        if self.skill == ArmSkill::Grasp {
            let n = (self.cfg.close_time / self.cfg.dt).round() as usize;
            targets.extend(std::iter::repeat_n((from, Gripper::Close), n));
        }
        let mut q = self.start.q.clone();
        let mut check = q.clone();
        for (target, cmd) in targets {
            let sol = ik(robot, self.grasp_link, &target, &q, &ik_cfg)
                .map_err(|_| Rejection::new("ik_failure"))?;
            for k in 0..dof {
                if k != jaw_k && (sol.q[k] - q[k]).abs() > limits[k].velocity * self.cfg.dt {
                    return Err(Rejection::new("joint_velocity"));
                }
            }
            q = sol.q;
            check.copy_from_slice(&q);
            check[jaw_k] = self.replica.jaw_open();
            fk_unchecked(robot, &check, &mut poses);
            if self.collider.in_collision(&poses, &self.scene)
                || (self.skill == ArmSkill::Grasp
                    && self.cfg.grasp_clearance > 0.0
                    && self.collider.min_scene_distance(&poses, &self.scene).0
                        < self.cfg.grasp_clearance)
            {
                return Err(Rejection::new("collision"));
            }
            let ee = poses[self.grasp_link];
            self.replica.step(&mut state.world, cmd, &ee, self.cfg.dt);
            if state.world.grasp.is_some()
                && self.start.world.grasp.is_some()
                && self.held_collides(&state.world.objects[0])
            {
                return Err(Rejection::new("object_collision"));
            }
            q[jaw_k] = state.world.jaw;
            state.q = q.clone();
            state.gripper = cmd;
            out.q.extend_from_slice(&q);
            out.gripper.push(cmd);
            out.ee.push(ee);
            out.objects.push(state.world.objects.clone());
        }
        if let (true, SearchStart::Learned(learned)) = (self.cfg.effects, &self.cfg.start) {
            let model = &learned.0;
            let spec = model
                .skill(self.skill.name())
                .map_err(|_| Rejection::new("effects"))?;
            let ee = *out.ee.last().expect("the start is a step");
            if !spec.spec.effects.is_empty()
                && !model.holds(&spec.spec.effects, &world_view(&state, &ee).view())
            {
                return Err(Rejection::new("effects"));
            }
        } else if let Some((d, a)) = self.cfg.effect_margin.filter(|_| self.cfg.effects) {
            let w = &state.world;
            match self.skill {
                ArmSkill::Grasp if w.grasp.is_none() => return Err(Rejection::new("no_grasp")),
                ArmSkill::Place
                    if self.task == Task::Assembly
                        && (w.grasp.is_none()
                            || mate_check(&w.objects[0], &w.objects[1], d, a).is_none()) =>
                {
                    return Err(Rejection::new("no_mate"));
                }
                _ => {}
            }
        }
        out.end = state;
        Ok(out)
    }

    fn step_features(&self, r: &SkillRollout, out: &mut Vec<f64>) {
        for i in 0..r.steps() {
            let speed = if i == 0 {
                0.0
            } else {
                (r.ee[i].translation.vector - r.ee[i - 1].translation.vector).norm() / self.cfg.dt
            };
            push_features(
                self.task,
                self.skill,
                i as f64 * self.cfg.dt,
                r.gripper[i],
                &r.ee[i],
                speed,
                &r.objects[i],
                out,
            );
        }
    }

    fn goal_features(&self, r: &SkillRollout, out: &mut Vec<f64>) {
        if let Some(g) = self.goal {
            let n = r.steps();
            let speed = if n < 2 {
                0.0
            } else {
                (r.ee[n - 1].translation.vector - r.ee[n - 2].translation.vector).norm()
                    / self.cfg.dt
            };
            push_features(
                self.task,
                g,
                0.0,
                g.start_gripper(),
                &r.ee[n - 1],
                speed,
                &r.objects[n - 1],
                out,
            );
        }
    }
}

impl ActionProblem for SkillProblem<'_> {
    type State = ArmState;

    fn initial_surrogate(&self) -> Surrogate {
        self.init.clone()
    }

    fn end_state(&self, r: &SkillRollout) -> ArmState {
        r.end.clone()
    }

    /// The search start's own scale ([`SearchStart`]).
    fn param_scale(&self) -> Option<Vec<f64>> {
        Some(self.scale.clone())
    }
}

/// An arm state as the task spec's predicates see it (object 0 the held one, objects 0 and 1
/// the mated pair: the built-in tasks' order).
struct StateView<'a> {
    state: &'a ArmState,
    ee: Isometry3<f64>,
    jaw: [f64; 1],
    mates: Vec<(usize, usize)>,
}

fn world_view<'a>(state: &'a ArmState, ee: &Isometry3<f64>) -> StateView<'a> {
    StateView {
        state,
        ee: *ee,
        jaw: [state.world.jaw],
        mates: if state.world.mated {
            vec![(0, 1)]
        } else {
            Vec::new()
        },
    }
}

impl StateView<'_> {
    fn view(&self) -> super::world::View<'_> {
        super::world::View {
            ee: &self.ee,
            gripper: self.state.gripper,
            jaw: &self.jaw,
            objects: &self.state.world.objects,
            held: self.state.world.grasp.map(|g| (0, g)),
            mates: &self.mates,
        }
    }
}

/// A planned skill.
#[derive(Debug)]
pub struct SkillPlan {
    /// The planner's record (costs per iteration, rejections).
    pub cem: CemResult,
    /// The best accepted sample's rollout.
    pub rollout: SkillRollout,
}

/// Plans `skill` from `start` with `goal`'s model as the goal term (if any). Errors:
/// [`Error::Core`] with [`skillplan_core::Error::Infeasible`] when the rejection budget runs
/// out (a placement out of reach, a start in collision), a missing model.
pub fn plan_skill(
    robot: &Robot,
    collider: &RobotCollider,
    task: Task,
    cell: &Workcell,
    library: &SkillLibrary,
    skill: ArmSkill,
    goal: Option<ArmSkill>,
    start: &ArmState,
    cfg: &PlanConfig,
) -> Result<SkillPlan> {
    let problem = SkillProblem::new(robot, collider, task, cell, skill, goal, start.clone(), cfg)?;
    let model = library.get(skill.name())?;
    let mut objective = Objective::new(model);
    let goal_model = goal.map(|g| library.get(g.name())).transpose()?;
    if let Some(g) = goal_model {
        objective = objective.with_goal(g);
    }
    let cem_cfg = CemConfig {
        param_scale: problem.param_scale(),
        ..cfg.cem.clone()
    };
    let cem = optimize(&problem, &objective, problem.initial_surrogate(), &cem_cfg)?;
    let rollout = problem.rollout(&cem.best).map_err(|r| Error::Invalid {
        field: "rollout",
        reason: format!("the best sample was rejected on re-rollout ({})", r.reason),
    })?;
    Ok(SkillPlan { cem, rollout })
}

// ---------------------------------------------------------------------------------------
// Tasks: skill after skill.

/// The demonstrated end of each skill: the mean over demonstrations of the last step's
/// grasp frame in the skill's (canonical) object frame.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoEnds {
    ends: Vec<(ArmSkill, Vector3<f64>, UnitQuaternion<f64>)>,
}

impl DemoEnds {
    /// From demonstrations, segmented with segments of at least `min_len` steps.
    pub fn from_demos(demos: &[Demonstration], min_len: usize) -> Result<DemoEnds> {
        let mut acc: Vec<(ArmSkill, Vector3<f64>, nalgebra::Vector4<f64>, usize)> = Vec::new();
        for d in demos {
            for seg in segment(d, min_len)? {
                let f = segment_features(d, &seg);
                let last = &f[f.len() - N_FEATURES..];
                let p = Vector3::new(last[2], last[3], last[4]);
                let q = nalgebra::Vector4::new(last[6], last[7], last[8], last[9]);
                match acc.iter_mut().find(|a| a.0 == seg.skill) {
                    Some(a) => {
                        a.1 += p;
                        a.2 += if a.2.dot(&q) < 0.0 { -q } else { q };
                        a.3 += 1;
                    }
                    None => acc.push((seg.skill, p, q, 1)),
                }
            }
        }
        Ok(DemoEnds {
            ends: acc
                .into_iter()
                .map(|(s, p, q, n)| {
                    (
                        s,
                        p / n as f64,
                        UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q)),
                    )
                })
                .collect(),
        })
    }

    /// The demonstrated end of `skill`: position and rotation from the reference grasp.
    pub fn get(&self, skill: ArmSkill) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
        self.ends.iter().find(|e| e.0 == skill).map(|e| (e.1, e.2))
    }

    /// Position (m) and angle (rad) errors of an end state against `skill`'s demonstrated
    /// end, both in the skill's object frame.
    pub fn errors(
        &self,
        task: Task,
        skill: ArmSkill,
        ee: &Isometry3<f64>,
        objects: &[Isometry3<f64>],
    ) -> Option<(f64, f64)> {
        let (p, q) = self.get(skill)?;
        let mut f = Vec::with_capacity(N_FEATURES);
        push_features(task, skill, 0.0, Gripper::Open, ee, 0.0, objects, &mut f);
        let fp = Vector3::new(f[2], f[3], f[4]);
        let fq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(f[9], f[6], f[7], f[8]));
        Some(((fp - p).norm(), fq.angle_to(&q)))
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

/// How many further equivalent frames an infeasible skill with a learned start is planned
/// through.
pub const FRAME_FALLBACKS: usize = 3;

/// Second word of the streams that seed a skill's retries.
const RETRY_STREAM: u64 = (1 << 63) + 0x5254;

/// Settings of [`run_task`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskConfig {
    /// The planner (its `cem.action_index` is set per skill).
    pub plan: PlanConfig,
    /// The grasp frame's start pose (IK from [`Task::ik_seed`]); `None` is
    /// [`default_start`].
    pub start: Option<Isometry3<f64>>,
    /// The rapier run of the whole trajectory (its `substeps` are scaled so that a physics
    /// step lasts as long as in the demonstrations).
    pub execute: ExecuteConfig,
    /// Demonstrated skill ends, for the per-skill errors.
    pub ends: Option<DemoEnds>,
    /// Do not look before GRASP (see [`run_task`]): plan on the replica's state alone.
    pub blind: bool,
    /// Times a skill is planned again, on fresh random streams, when its plan does not do
    /// its job ([`skill_done`]); an infeasible skill is not retried (its rejection budget
    /// already spoke). 0 (the default) plans each skill once, as the paper does.
    pub retries: usize,
    /// Do not feel the grasp after GRASP (see [`run_task`]): ALIGN and PLACE aim with the
    /// replica's grasp (and PLACE's link may run into its node).
    pub replica_grasp: bool,
}

impl TaskConfig {
    /// The default settings with what `demos` show: each skill's search starts where its
    /// demonstrated segments ended ([`SearchStart::Learned`]), and the per-skill errors are
    /// against those ends (segmented as `learn` segments them, so that they compare with
    /// what the skills were learned from). Errors: no demonstrations.
    pub fn from_demos(demos: &[Demonstration], learn: &LearnConfig) -> Result<Self> {
        let task = demos.first().map(|d| d.task).ok_or(Error::Invalid {
            field: "demonstrations",
            reason: "none given".into(),
        })?;
        let mut cfg = Self {
            ends: Some(DemoEnds::from_demos(demos, learn.min_len)?),
            ..Self::default()
        };
        cfg.plan.start = SearchStart::learned_from(task, demos, learn.min_len)?;
        Ok(cfg)
    }
}

/// One skill of a task run.
#[derive(Clone, Debug)]
pub struct SkillOutcome {
    /// The skill.
    pub skill: ArmSkill,
    /// Whether a trajectory was found.
    pub planned: bool,
    /// Whether its end state does what the skill is for (the replica's state; see
    /// [`skill_done`]).
    pub success: bool,
    /// End position error against the demonstrated end (m, skill's object frame).
    pub position_error: Option<f64>,
    /// End angle error against the demonstrated end (rad).
    pub angle_error: Option<f64>,
    /// Wall-clock planning time.
    pub planning_time: Duration,
    /// Cost per CEM iteration.
    pub costs: Vec<f64>,
    /// The planner's record per iteration (mean, rejections, and every sample when
    /// `cem.record_samples` is set); empty when not planned.
    pub trace: Vec<IterationTrace>,
    /// Rejections by reason.
    pub rejected: BTreeMap<String, usize>,
    /// Trajectory steps (without the start).
    pub steps: usize,
    /// The replica's state at its end and the grasp frame there (`None` if not planned).
    pub end: Option<(ArmState, Isometry3<f64>)>,
    /// Why it was not planned.
    pub failure: Option<String>,
}

/// A task run: the skills planned from one another, the whole trajectory run in rapier.
#[derive(Clone, Debug)]
pub struct TaskRun {
    /// The task.
    pub task: Task,
    /// The skills attempted, in order (the run stops at the first that fails).
    pub skills: Vec<SkillOutcome>,
    /// Every skill succeeded and rapier agrees (assembly: the link mated to the node and
    /// released; workshop: the sander held above the vise; no robot-scene contact, nothing
    /// knocked over).
    pub success: bool,
    /// Robot-scene contact pairs in rapier.
    pub collisions: usize,
    /// Whether rapier knocked something over.
    pub knocked_over: bool,
    /// The rapier report (`None` when nothing was planned).
    pub report: Option<ExecutionReport>,
    /// The replica's state where the last planned skill ended.
    pub end: ArmState,
    /// Largest distance between the replica's and rapier's final object positions (m).
    pub replica_gap: Option<f64>,
    /// The whole trajectory, `steps x dof`, row-major.
    pub q: Vec<f64>,
    /// Gripper command per step.
    pub gripper: Vec<Gripper>,
    /// Sum of the skills' planning times.
    pub planning_time: Duration,
    /// The planned trajectory step by step as the planner's replica sees it (time, joints,
    /// grasp frame, gripper, objects, predicates), `plan.dt` apart: a demonstration's steps,
    /// so that a run is logged and inspected like one.
    pub steps: Vec<DemoStep>,
    /// The skill each step belongs to (the start counts to the first skill).
    pub labels: Vec<ArmSkill>,
}

impl TaskRun {
    /// The run as a demonstration of its task in `cell` (the workcell it ran in), with the
    /// rapier report when it was executed.
    pub fn demonstration(&self, cell: &Workcell) -> Demonstration {
        Demonstration {
            task: self.task,
            cell: cell.clone(),
            steps: self.steps.clone(),
            report: self.report.clone().unwrap_or_default(),
            attempts: 1,
        }
    }

    /// Number of skills that succeeded.
    pub fn skills_done(&self) -> usize {
        self.skills.iter().filter(|s| s.success).count()
    }
}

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
        let dx = (c.x - table.x).abs() - 0.5 * super::scene::TABLE_SIZE[0];
        let dy = (c.y - table.y).abs() - 0.5 * super::scene::TABLE_SIZE[1];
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
            super::collision::Body::Obstacle(k) => scene
                .obstacles()
                .get(*k)
                .map(|o| o.name.clone())
                .unwrap_or_default(),
            super::collision::Body::Link(l) => robot.link_name(*l).to_string(),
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

/// Plans `task`'s skills one after the other in `cell` from `cfg.start`: skill `k` from the
/// state skill `k - 1` left (the replica's), with skill `k + 1`'s model as the goal term
/// (`cem.action_index = k`); stops at the first skill that cannot be planned or does not do
/// its job ([`skill_done`]); then runs the whole trajectory in rapier ([`execute`]) to judge
/// the trial. Unless `cfg.blind`, GRASP is planned after a look at the world, as the
/// demonstrator does: the trajectory so far runs in rapier and the objects not held take
/// its poses (a resting link rolls a little on its end discs, which the replica does not
/// model). Unless `cfg.blind` or `cfg.replica_grasp`, the grasp is felt after GRASP: the
/// trajectory so far runs in rapier and the state takes its object poses and the held
/// link's pose in the hand ([`ExecutionReport::grasps`]; the closing fingers turn it a
/// little), so that ALIGN and PLACE aim with the real grasp; PLACE then keeps the link out
/// of the node too, within [`HELD_PENETRATION`] (a sweep through it would push rapier's node
/// away before the lock; [`PlanConfig::place_node_free`] when infeasible otherwise). If
/// ALIGN or PLACE then cannot be planned, the trial is planned again with the replica's
/// grasp (`replica_grasp`; the planning times add up). Errors: a start pose IK cannot reach, a missing model; a placement out of
/// reach or in collision ([`placement_problem`]) is a failed trial, not an error.
pub fn run_task(
    task: Task,
    robot: &Robot,
    collider: &RobotCollider,
    cell: &Workcell,
    library: &SkillLibrary,
    cfg: &TaskConfig,
) -> Result<TaskRun> {
    let run = run_skills(task, robot, collider, cell, library, cfg)?;
    let stuck = run
        .skills
        .last()
        .is_some_and(|s| !s.planned && matches!(s.skill, ArmSkill::Align | ArmSkill::Place));
    if cfg.blind || cfg.replica_grasp || !stuck {
        return Ok(run);
    }
    // The felt grasp left no way to line the link up: plan with the replica's grasp.
    let mut numb = cfg.clone();
    numb.replica_grasp = true;
    numb.plan.place_node_free = true;
    let mut second = run_skills(task, robot, collider, cell, library, &numb)?;
    second.planning_time += run.planning_time;
    Ok(second)
}

fn run_skills(
    task: Task,
    robot: &Robot,
    collider: &RobotCollider,
    cell: &Workcell,
    library: &SkillLibrary,
    cfg: &TaskConfig,
) -> Result<TaskRun> {
    let grasp_link = robot.link_index("grasp_link")?;
    let start = cfg.start.unwrap_or_else(|| default_start(task));
    let mut state = start_state(robot, task, cell, &start)?;
    if let Some(why) = placement_problem(robot, collider, cell, &state.q)? {
        return Ok(TaskRun {
            task,
            skills: vec![SkillOutcome {
                skill: task.skills()[0],
                planned: false,
                success: false,
                position_error: None,
                angle_error: None,
                planning_time: Duration::ZERO,
                costs: Vec::new(),
                trace: Vec::new(),
                rejected: BTreeMap::new(),
                steps: 0,
                end: None,
                failure: Some(format!("placement: {why}")),
            }],
            success: false,
            collisions: 0,
            knocked_over: false,
            report: None,
            replica_gap: None,
            q: state.q.clone(),
            gripper: vec![state.gripper],
            end: state,
            planning_time: Duration::ZERO,
            steps: Vec::new(),
            labels: Vec::new(),
        });
    }
    let dof = robot.dof();
    let mut q_all = state.q.clone();
    let mut gripper_all = vec![state.gripper];
    let replica = Replica::new(task, robot)?;
    let start_ee = fk_link(robot, &state.q, grasp_link)?;
    let mut steps_all = vec![DemoStep {
        time: 0.0,
        q: state.q.clone(),
        ee: start_ee,
        gripper: state.gripper,
        objects: state.world.objects.clone(),
        predicates: replica.predicates(&state.world, state.gripper, &start_ee),
    }];
    let mut labels_all = vec![task.skills()[0]];
    let skills = task.skills();
    let mut outcomes = Vec::with_capacity(skills.len());
    let mut planning_time = Duration::ZERO;
    let per = (cfg.plan.dt / DEMO_DT).round().max(1.0) as usize;
    let ex = ExecuteConfig {
        substeps: cfg.execute.substeps.max(1) * per,
        ..cfg.execute.clone()
    };
    for (k, &skill) in skills.iter().enumerate() {
        let goal = skills.get(k + 1).copied();
        if skill == ArmSkill::Grasp && !cfg.blind && gripper_all.len() > 1 {
            // Look, as the demonstrator does: a resting link may roll a little on its end
            // discs, which the replica does not model.
            let seen = execute(robot, cell, &q_all, &gripper_all, cfg.plan.dt, &ex)?;
            for (i, p) in seen.final_poses.iter().enumerate() {
                if !(i == 0 && state.world.grasp.is_some()) {
                    state.world.objects[i] = *p;
                }
            }
        }
        // A plan that does not do the skill's job is tried again on fresh streams (up to
        // `cfg.retries` times): another draw often does; more iterations of one do not.
        let mut elapsed = Duration::ZERO;
        let mut attempt = 0;
        let planned = loop {
            let mut pc = cfg.plan.clone();
            pc.cem.action_index = k as u64;
            if attempt > 0 {
                let mut r =
                    skillplan_core::rng::stream(cfg.plan.cem.seed, RETRY_STREAM, attempt, 0);
                pc.cem.seed = rand::Rng::random::<u64>(&mut r);
            }
            let t = Instant::now();
            let mut planned = plan_skill(
                robot, collider, task, cell, library, skill, goal, &state, &pc,
            );
            if skill == ArmSkill::Place
                && !pc.place_node_free
                && matches!(
                    planned,
                    Err(Error::Core(skillplan_core::Error::Infeasible { .. }))
                )
            {
                pc.place_node_free = true;
                planned = plan_skill(
                    robot, collider, task, cell, library, skill, goal, &state, &pc,
                );
            }
            // With a learned start, an infeasible skill is planned again through the next
            // equivalent frames of its object (the same learned distribution, mapped onto
            // another face of a cube, say).
            let mut rank = 1;
            while rank <= FRAME_FALLBACKS
                && matches!(pc.start, SearchStart::Learned(_))
                && matches!(
                    planned,
                    Err(Error::Core(skillplan_core::Error::Infeasible { .. }))
                )
            {
                pc.frame_rank = rank;
                match plan_skill(
                    robot, collider, task, cell, library, skill, goal, &state, &pc,
                ) {
                    Err(Error::Invalid {
                        field: "frame_rank",
                        ..
                    }) => break,
                    other => planned = other,
                }
                rank += 1;
            }
            elapsed += t.elapsed();
            let done = match &planned {
                Ok(p) => {
                    let r = &p.rollout;
                    Some(skill_done(
                        task,
                        robot,
                        cell,
                        skill,
                        &r.end,
                        &r.ee[r.steps() - 1],
                    )?)
                }
                Err(_) => None,
            };
            if done != Some(false) || attempt >= cfg.retries as u64 {
                break planned.map(|p| (p, done == Some(true)));
            }
            attempt += 1;
        };
        planning_time += elapsed;
        let (plan, success) = match planned {
            Ok(p) => p,
            Err(Error::Core(
                e @ (skillplan_core::Error::Infeasible { .. }
                | skillplan_core::Error::ZeroLikelihood { .. }),
            )) => {
                outcomes.push(SkillOutcome {
                    skill,
                    planned: false,
                    success: false,
                    position_error: None,
                    angle_error: None,
                    planning_time: elapsed,
                    costs: Vec::new(),
                    trace: Vec::new(),
                    rejected: BTreeMap::new(),
                    steps: 0,
                    end: None,
                    failure: Some(e.to_string()),
                });
                break;
            }
            Err(e) => return Err(e),
        };
        let r = &plan.rollout;
        let n = r.steps();
        let ee = r.ee[n - 1];
        let errors = cfg
            .ends
            .as_ref()
            .and_then(|e| e.errors(task, skill, &ee, &r.objects[n - 1]));
        q_all.extend_from_slice(&r.q[dof..]);
        gripper_all.extend_from_slice(&r.gripper[1..]);
        // Replay the replica along the plan for each step's predicates (the rollout keeps
        // only the objects).
        let mut w = state.world.clone();
        for i in 1..n {
            replica.step(&mut w, r.gripper[i], &r.ee[i], cfg.plan.dt);
            steps_all.push(DemoStep {
                time: steps_all.len() as f64 * cfg.plan.dt,
                q: r.q[i * dof..(i + 1) * dof].to_vec(),
                ee: r.ee[i],
                gripper: r.gripper[i],
                objects: r.objects[i].clone(),
                predicates: replica.predicates(&w, r.gripper[i], &r.ee[i]),
            });
            labels_all.push(skill);
        }
        outcomes.push(SkillOutcome {
            skill,
            planned: true,
            success,
            position_error: errors.map(|e| e.0),
            angle_error: errors.map(|e| e.1),
            planning_time: elapsed,
            costs: plan.cem.costs(),
            trace: plan.cem.trace.clone(),
            rejected: plan.cem.rejected.clone(),
            steps: n - 1,
            end: Some((r.end.clone(), ee)),
            failure: None,
        });
        state = r.end.clone();
        if !success {
            break;
        }
        if skill == ArmSkill::Grasp && !cfg.blind && !cfg.replica_grasp {
            // Feel the grasp: rapier's closing fingers may push the object a little before
            // it is held; the skills after aim with the object where rapier holds it.
            let felt = execute(robot, cell, &q_all, &gripper_all, cfg.plan.dt, &ex)?;
            if let Some(g) = felt
                .grasps
                .last()
                .filter(|g| g.object == 0 && g.released.is_none())
            {
                state.world.grasp = Some(g.in_hand);
                state.world.objects.clone_from(&felt.final_poses);
            }
        }
    }
    let all_done = outcomes.len() == skills.len() && outcomes.iter().all(|o| o.success);
    let report = if gripper_all.len() > 1 {
        Some(execute(
            robot,
            cell,
            &q_all,
            &gripper_all,
            cfg.plan.dt,
            &ex,
        )?)
    } else {
        None
    };
    let (collisions, knocked_over, done) = match &report {
        Some(rep) => {
            let done = match task {
                Task::Assembly => rep.mated == vec![(0, 1)] && rep.grasped.is_none(),
                Task::Workshop => {
                    rep.grasped == Some(0) && sander_above_vise(cell, &rep.final_poses[0])
                }
            };
            (rep.contact_count(), rep.knocked_over(), done)
        }
        None => (0, false, false),
    };
    let replica_gap = report.as_ref().map(|rep| {
        rep.final_poses
            .iter()
            .zip(&state.world.objects)
            .map(|(a, b)| (a.translation.vector - b.translation.vector).norm())
            .fold(0.0, f64::max)
    });
    Ok(TaskRun {
        task,
        skills: outcomes,
        end: state,
        replica_gap,
        success: all_done && done && collisions == 0 && !knocked_over,
        collisions,
        knocked_over,
        report,
        q: q_all,
        gripper: gripper_all,
        planning_time,
        steps: steps_all,
        labels: labels_all,
    })
}
