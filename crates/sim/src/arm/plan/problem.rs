//! The planning problem of one skill: its rollout through the waypoints, the rejections,
//! the features (module doc of [`super`]), and [`plan_skill`].

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::query;
use parry3d::shape::SharedShape;
use skillplan_core::cem::{
    CemConfig, CemResult, Objective, Problem, Rejection, Surrogate, optimize,
};
use skillplan_core::skill::SkillLibrary;
use skillplan_core::task::ActionProblem;

use super::config::{PlanConfig, SearchStart};
use super::start::search_start;
use super::state::ArmState;
use crate::arm::collision::{RobotCollider, StaticScene};
use crate::arm::convert;
use crate::arm::execute::Gripper;
use crate::arm::kinematics::{IkConfig, fk_unchecked, ik};
use crate::arm::model::Robot;
use crate::arm::scene::{ObjectKind, Workcell};
use crate::arm::skills::{ArmSkill, Replica, Task, mate_check, push_features, task_kinds};
use crate::error::{Error, Result};

/// Waypoints per skill.
pub const WAYPOINTS: usize = 3;
/// Parameters per skill.
pub const DIM: usize = 7 * WAYPOINTS;

/// Deepest penetration (m) of a held object into the table or another object that is
/// not an `object_collision`.
pub const HELD_PENETRATION: f64 = 0.002;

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

pub(super) fn shapes_of(kind: ObjectKind) -> Vec<(SharedShape, Isometry3<f64>)> {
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
        let (init, scale) = search_start(
            robot,
            collider,
            task,
            skill,
            grasp_link,
            &scene,
            &start,
            &start_pose,
            cfg,
        )?;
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

    /// The grasp-frame targets of `xi`, one per step with its gripper command: the motion
    /// through the waypoints, then GRASP's closing at the last pose.
    fn targets(&self, xi: &[f64]) -> Vec<(Isometry3<f64>, Gripper)> {
        let motion_cmd = match self.skill {
            ArmSkill::Grasp => Gripper::Open,
            s => s.start_gripper(),
        };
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
        targets
    }

    /// Whether a rollout that ends in `state` with the grasp frame at `ee` has the skill's
    /// effects: with a learned start the spec's `effects`, otherwise
    /// [`PlanConfig::effect_margin`]'s two rules (none when `cfg.effects` is off).
    fn check_effects(
        &self,
        state: &ArmState,
        ee: &Isometry3<f64>,
    ) -> std::result::Result<(), Rejection> {
        if let (true, SearchStart::Learned(learned)) = (self.cfg.effects, &self.cfg.start) {
            let model = &learned.0;
            let spec = model
                .skill(self.skill.name())
                .map_err(|_| Rejection::new("effects"))?;
            if !spec.spec.effects.is_empty()
                && !model.holds(&spec.spec.effects, &world_view(state, ee).view())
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
        Ok(())
    }
}

fn offset_pose(start: &Isometry3<f64>, o: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(start.translation.vector + Vector3::new(o[0], o[1], o[2])),
        UnitQuaternion::from_euler_angles(o[3], o[4], o[5]) * start.rotation,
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
        let targets = self.targets(xi);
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
        self.check_effects(&state, out.ee.last().expect("the start is a step"))?;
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
    fn view(&self) -> crate::arm::world::View<'_> {
        crate::arm::world::View {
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
