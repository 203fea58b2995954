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
//! checked with the jaw fully open, the widest it gets), `object_collision` (a held object
//! against the table or the other objects; PLACE may touch the node it mates with).
//!
//! Features: each step under the skill's map ([`super::skills::push_features`]), the final
//! state under the goal skill's map (time 0, the goal's starting gripper command).

use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::query;
use parry3d::shape::SharedShape;
use skillplan_core::cem::{
    CemConfig, CemResult, Objective, Problem, Rejection, Surrogate, optimize,
};
use skillplan_core::skill::SkillLibrary;
use skillplan_core::task::ActionProblem;

use super::collision::{RobotCollider, StaticScene};
use super::convert;
use super::execute::Gripper;
use super::kinematics::{IkConfig, fk_unchecked, ik};
use super::model::Robot;
use super::scene::{ObjectKind, Workcell};
use super::skills::{
    ArmSkill, Replica, Task, WorldState, nearest_grasp, push_features, task_kinds,
};
use crate::error::{Error, Result};

/// Waypoints per skill.
pub const WAYPOINTS: usize = 3;
/// Parameters per skill.
pub const DIM: usize = 7 * WAYPOINTS;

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
                if skill == ArmSkill::Place && i == 1 {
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
        let init = initial_surrogate(task, skill, &start, &start_pose);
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
                query::intersection_test(&p, &**s, &convert::pose(op), &**o)
                    .map(|r| r.intersecting)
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

/// Where the search starts: the last waypoint at a hint pose for the skill, the others on
/// the way, at about 0.2 m/s.
fn initial_surrogate(
    task: Task,
    skill: ArmSkill,
    start: &ArmState,
    ee: &Isometry3<f64>,
) -> Surrogate {
    let objects = &start.world.objects;
    let up = |p: &Isometry3<f64>, h: f64| {
        Isometry3::from_parts(
            Translation3::from(p.translation.vector + Vector3::new(0.0, 0.0, h)),
            p.rotation,
        )
    };
    let target = match skill {
        ArmSkill::Approach => up(&nearest_grasp(task, &objects[0], ee), 0.11),
        ArmSkill::Grasp => nearest_grasp(task, &objects[0], ee),
        ArmSkill::Align | ArmSkill::Lift => Isometry3::from_parts(
            Translation3::from(objects[1].translation.vector + Vector3::new(0.0, 0.0, 0.2)),
            ee.rotation,
        ),
        ArmSkill::Place => up(ee, -0.02),
        ArmSkill::Release => *ee,
        ArmSkill::Disengage => up(ee, 0.12),
    };
    let dp = target.translation.vector - ee.translation.vector;
    let (r, p, y) = (target.rotation * ee.rotation.inverse()).euler_angles();
    let per = (dp.norm() / 0.2 / WAYPOINTS as f64).max(0.25);
    let mut mean = Vec::with_capacity(DIM);
    let mut var = Vec::with_capacity(DIM);
    for k in 0..WAYPOINTS {
        let f = (k + 1) as f64 / WAYPOINTS as f64;
        mean.extend([dp.x * f, dp.y * f, dp.z * f, r * f, p * f, y * f]);
        var.extend([0.03f64, 0.03, 0.03, 0.1, 0.1, 0.1].map(|s| s * s));
    }
    for _ in 0..WAYPOINTS {
        mean.push(per);
        var.push(0.3 * 0.3);
    }
    Surrogate::gaussian(
        DVector::from_vec(mean),
        DMatrix::from_diagonal(&DVector::from_vec(var)),
    )
    .expect("a positive diagonal")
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
            null_space_gain: 0.0,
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
            if self.collider.in_collision(&poses, &self.scene) {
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

    /// Positions 1 cm, angles 0.03 rad, durations 0.1 s.
    fn param_scale(&self) -> Option<Vec<f64>> {
        let mut v = Vec::with_capacity(DIM);
        for _ in 0..WAYPOINTS {
            v.extend([0.01, 0.01, 0.01, 0.03, 0.03, 0.03]);
        }
        v.extend([0.1; WAYPOINTS]);
        Some(v)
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
