//! Planning a task from its spec alone: each skill a [`Problem`] over pose waypoints, rolled
//! out in the spec's kinematic world ([`Replica`]), started where the demonstrations ended
//! ([`LearnedStarts`]), chained by core's [`run_chain`].
//!
//! Trajectory parameters of a skill with `W` waypoints (`d = 7 W`): `W` offsets of the end
//! frame from the skill's start pose, `(x, y, z, roll, pitch, yaw)` each (metres in the base
//! frame; the rotation applied in the base frame before the start orientation), then `W`
//! segment durations (clamped to the skill's `timing`). The end frame moves through the
//! waypoints, position linearly and orientation by slerp, in steps of
//! [`PlanConfig::dt`], each solved by IK from the previous configuration; a skill with
//! `close_after` then closes the gripper for that long at its last pose.
//!
//! Rejections: `ik_failure`, `joint_velocity` (a joint faster than its limit), `collision`
//! (the robot, its gripper fully open, against the table and the objects not held, or
//! against itself), `object_collision` (the held object deeper than
//! [`HELD_PENETRATION`] into the table or another
//! object, beyond how deep it starts), `effects` (the skill's declared effects do not hold at its end; with
//! [`PlanConfig::effects`]).

use nalgebra::{DMatrix, DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::bounding_volume::Aabb;
use parry3d::query;
use parry3d::shape::SharedShape;
use skillplan_core::cem::{Problem, Rejection, Surrogate};
use skillplan_core::skill::SkillLibrary;
use skillplan_core::task::{ActionProblem, ChainConfig, TaskResult, run_chain};

use super::config::{HELD_PENETRATION, PlanConfig, SearchStart};
use super::{
    LearnedStarts, Replica, ReplicaState, SkillModelSpec, StartDistribution, TaskModel, View,
};
use crate::arm::collision::{RobotCollider, StaticScene, padded_sphere, sphere_meets_box};
use crate::arm::convert;
use crate::arm::execute::Gripper;
use crate::arm::kinematics::{IkConfig, IkSolver, fk_unchecked, ik};
use crate::error::{Error, Result};

/// The state handed from skill to skill.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecState {
    /// Joint values.
    pub q: Vec<f64>,
    /// The last gripper command.
    pub gripper: Gripper,
    /// Objects, held object, mates, jaw.
    pub world: ReplicaState,
}

/// A rolled-out skill.
#[derive(Clone, Debug)]
pub struct SpecRollout {
    /// Joint values per step, row-major (`steps x dof`; step 0 is the start).
    pub q: Vec<f64>,
    /// Gripper command per step.
    pub gripper: Vec<Gripper>,
    /// The end frame per step.
    pub ee: Vec<Isometry3<f64>>,
    /// The world per step.
    pub world: WorldSteps,
}

/// The kinematic world of each step of a rollout, stored flat: a [`ReplicaState`] a step
/// would allocate three vectors a step, in every rollout the planner draws.
#[derive(Clone, Debug, Default)]
pub struct WorldSteps {
    objects: Vec<Isometry3<f64>>,
    jaw: Vec<f64>,
    held: Vec<Option<(usize, Isometry3<f64>)>>,
    mates: Vec<(usize, usize)>,
    /// Where each step's mates end in `mates`.
    mate_ends: Vec<usize>,
    /// Objects and gripper joints a step.
    widths: (usize, usize),
}

impl WorldSteps {
    /// Room for `steps` steps of worlds like `like`.
    fn with_capacity(steps: usize, like: &ReplicaState) -> Self {
        let widths = (like.objects.len(), like.jaw.len());
        WorldSteps {
            objects: Vec::with_capacity(steps * widths.0),
            jaw: Vec::with_capacity(steps * widths.1),
            held: Vec::with_capacity(steps),
            mates: Vec::with_capacity(steps * like.mates.len()),
            mate_ends: Vec::with_capacity(steps),
            widths,
        }
    }

    /// Appends a step. Panics if `w` has other object or gripper joint counts than the
    /// first step.
    fn push(&mut self, w: &ReplicaState) {
        assert_eq!((w.objects.len(), w.jaw.len()), self.widths);
        self.objects.extend_from_slice(&w.objects);
        self.jaw.extend_from_slice(&w.jaw);
        self.held.push(w.held);
        self.mates.extend_from_slice(&w.mates);
        self.mate_ends.push(self.mates.len());
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.held.len()
    }

    /// Whether there are no steps.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// Step `i`'s object poses. Panics past the last step.
    pub fn objects(&self, i: usize) -> &[Isometry3<f64>] {
        &self.objects[i * self.widths.0..(i + 1) * self.widths.0]
    }

    /// Step `i`'s gripper joint values.
    pub fn jaw(&self, i: usize) -> &[f64] {
        &self.jaw[i * self.widths.1..(i + 1) * self.widths.1]
    }

    /// Step `i`'s held object and its pose in the end frame.
    pub fn held(&self, i: usize) -> Option<(usize, Isometry3<f64>)> {
        self.held[i]
    }

    /// Step `i`'s locked `(male, female)` pairs.
    pub fn mates(&self, i: usize) -> &[(usize, usize)] {
        let start = if i == 0 { 0 } else { self.mate_ends[i - 1] };
        &self.mates[start..self.mate_ends[i]]
    }

    /// Step `i`'s world as a [`ReplicaState`].
    pub fn state(&self, i: usize) -> ReplicaState {
        ReplicaState {
            objects: self.objects(i).to_vec(),
            held: self.held(i),
            mates: self.mates(i).to_vec(),
            jaw: self.jaw(i).to_vec(),
        }
    }
}

impl SpecRollout {
    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.gripper.len()
    }

    /// Step `i` as the predicates and features read it. Panics past the last step.
    pub fn view(&self, i: usize) -> View<'_> {
        let w = &self.world;
        View {
            ee: &self.ee[i],
            gripper: self.gripper[i],
            jaw: w.jaw(i),
            objects: w.objects(i),
            held: w.held(i),
            mates: w.mates(i),
        }
    }
}

impl StartDistribution {
    /// The distribution as planner parameters from the end frame at `ee` (module doc of
    /// [`crate::arm::world::plan`](self)), durations clamped to `timing`, with the
    /// diagonal term's scale: the distribution's own spread.
    pub fn surrogate(
        &self,
        ee: &Isometry3<f64>,
        timing: [f64; 2],
    ) -> Result<(Surrogate, Vec<f64>)> {
        let w = self.waypoints.len();
        let dim = 7 * w;
        let mut mean = Vec::with_capacity(dim);
        let mut cov = DMatrix::zeros(dim, dim);
        for (k, (wp, pc, rc)) in self.waypoints.iter().enumerate() {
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
        for (k, (t, sd)) in self.durations.iter().enumerate() {
            mean.push(t.clamp(timing[0], timing[1]));
            cov[(6 * w + k, 6 * w + k)] = sd * sd;
        }
        let scale = (0..dim).map(|i| cov[(i, i)].sqrt()).collect();
        Ok((Surrogate::gaussian(DVector::from_vec(mean), cov)?, scale))
    }
}

/// [`SearchStart::Broad`]: every waypoint at the start pose, segments of 0.5 s (spread
/// 0.2 s) clamped to `timing`.
fn broad_surrogate(
    waypoints: usize,
    position: f64,
    angle: f64,
    timing: [f64; 2],
) -> Result<(Surrogate, Vec<f64>)> {
    let mut mean = vec![0.0; 7 * waypoints];
    let mut sd = Vec::with_capacity(7 * waypoints);
    for _ in 0..waypoints {
        sd.extend([position, position, position, angle, angle, angle]);
    }
    for k in 0..waypoints {
        mean[6 * waypoints + k] = 0.5f64.clamp(timing[0], timing[1]);
        sd.push(0.2);
    }
    let var = DVector::from_iterator(sd.len(), sd.iter().map(|s| s * s));
    let init = Surrogate::gaussian(DVector::from_vec(mean), DMatrix::from_diagonal(&var))?;
    Ok((init, sd))
}

/// The planning problem of one skill of a spec (module doc).
#[derive(Debug)]
pub struct SpecProblem<'a> {
    model: &'a TaskModel,
    collider: &'a RobotCollider,
    replica: &'a Replica,
    skill: &'a SkillModelSpec,
    goal: Option<&'a SkillModelSpec>,
    start: SpecState,
    start_pose: Isometry3<f64>,
    scene: StaticScene,
    held_obstacles: Vec<(SharedShape, Isometry3<f64>)>,
    held_shapes: Vec<(SharedShape, Isometry3<f64>)>,
    /// The box of each of `held_obstacles` (parry's, at its f32 pose) and a
    /// [`padded_sphere`] of each of `held_shapes` (the object's frame): a held shape whose
    /// sphere does not reach into an obstacle's box is not in contact with it, and the pair
    /// is not asked of parry.
    held_obstacle_boxes: Vec<Aabb>,
    held_shape_spheres: Vec<(Point3<f64>, f64)>,
    /// Deepest penetration of the held object allowed: [`HELD_PENETRATION`] beyond where it
    /// starts (the physics may hand over an object pressed a little into the table).
    held_allowance: f64,
    cfg: PlanConfig,
    init: Surrogate,
    scale: Vec<f64>,
}

fn parts(
    shapes: &[(Isometry3<f64>, crate::arm::model::Shape, f64)],
    at: &Isometry3<f64>,
) -> Vec<(SharedShape, Isometry3<f64>)> {
    shapes
        .iter()
        .filter_map(|(local, s, _)| convert::shape(s).map(|(sh, fix)| (sh, at * local * fix)))
        .collect()
}

impl<'a> SpecProblem<'a> {
    /// The problem of `skill` (with `goal`'s model as goal) from `start`, its search
    /// started as `cfg.start` says: from `starts` through the `rank`-th equivalent frame of
    /// its object, or broad (where `rank` plays no part).
    /// Errors: a skill without a learned start, a rank past its object's frames.
    pub fn new(
        model: &'a TaskModel,
        collider: &'a RobotCollider,
        replica: &'a Replica,
        starts: &LearnedStarts,
        skill: &'a SkillModelSpec,
        goal: Option<&'a SkillModelSpec>,
        start: SpecState,
        rank: usize,
        cfg: &PlanConfig,
    ) -> Result<SpecProblem<'a>> {
        let robot = model.robot();
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        fk_unchecked(robot, &start.q, &mut poses);
        let start_pose = poses[model.end_frame()];
        let objects = &start.world.objects;
        let held = start.world.held.map(|h| h.0);
        let scene = model.static_scene(objects, held.as_slice())?;
        let mut held_obstacles = Vec::new();
        let mut held_shapes = Vec::new();
        if let Some(h) = held {
            let table = model.table();
            for (local, s) in &table.shapes {
                if let Some((sh, fix)) = convert::shape(s) {
                    held_obstacles.push((sh, table.pose * local * fix));
                }
            }
            for (i, o) in model.objects().iter().enumerate() {
                if i != h {
                    held_obstacles.extend(parts(&o.geometry.shapes, &objects[i]));
                }
            }
            held_shapes = parts(&model.objects()[h].geometry.shapes, &Isometry3::identity());
        }
        let (init, scale) = match cfg.start {
            SearchStart::Learned => starts
                .map_ranked(model, &skill.spec.name, &start_pose, objects, rank)?
                .ok_or_else(|| Error::Invalid {
                    field: "frame_rank",
                    reason: format!(
                        "{}'s object has no equivalent frame of rank {rank}",
                        skill.spec.name
                    ),
                })?
                .surrogate(&start_pose, skill.spec.timing)?,
            SearchStart::Broad { position, angle } => {
                broad_surrogate(skill.spec.waypoints, position, angle, skill.spec.timing)?
            }
        };

        let mut problem = SpecProblem {
            model,
            collider,
            replica,
            skill,
            goal,
            start,
            start_pose,
            scene,
            held_obstacle_boxes: held_obstacles
                .iter()
                .map(|(s, at)| s.compute_aabb(&convert::pose(at)))
                .collect(),
            held_shape_spheres: held_shapes
                .iter()
                .map(|(s, at)| padded_sphere(s, at))
                .collect(),
            held_obstacles,
            held_shapes,
            held_allowance: HELD_PENETRATION,
            cfg: cfg.clone(),
            init,
            scale,
        };
        if let Some(h) = held {
            let at = problem.start.world.objects[h];
            problem.held_allowance += problem.held_depth(&at);
        }
        Ok(problem)
    }

    fn waypoints(&self) -> usize {
        self.skill.spec.waypoints
    }

    /// The held object's deepest penetration (m) into the table or another object, at
    /// `object`.
    fn held_depth(&self, object: &Isometry3<f64>) -> f64 {
        let mut depth = 0.0f64;
        for (s, local) in &self.held_shapes {
            let p = convert::pose(&(object * local));
            for (o, op) in &self.held_obstacles {
                if let Ok(Some(c)) = query::contact(&p, &**s, &convert::pose(op), &**o, 0.0) {
                    depth = depth.max(-convert::real64(c.dist));
                }
            }
        }
        depth
    }

    fn held_collides(&self, object: &Isometry3<f64>) -> bool {
        let shapes = self.held_shapes.iter().zip(&self.held_shape_spheres);
        shapes.into_iter().any(|((s, local), (c, r))| {
            let sphere = (object * c, *r);
            let mut p = None;
            let obstacles = self.held_obstacles.iter().zip(&self.held_obstacle_boxes);
            obstacles.into_iter().any(|((o, op), bound)| {
                if !sphere_meets_box(&sphere, bound) {
                    return false;
                }
                let p = p.get_or_insert_with(|| convert::pose(&(object * local)));
                query::contact(p, &**s, &convert::pose(op), &**o, 0.0).is_ok_and(|c| {
                    c.is_some_and(|c| -convert::real64(c.dist) > self.held_allowance)
                })
            })
        })
    }

    /// The end-frame targets of `xi`, with the gripper command of each step.
    fn targets(&self, xi: &[f64]) -> Vec<(Isometry3<f64>, Gripper)> {
        let w = self.waypoints();
        let cmd = match self.skill.spec.gripper {
            crate::arm::spec::GripperState::Open => Gripper::Open,
            crate::arm::spec::GripperState::Closed => Gripper::Close,
        };
        let [lo, hi] = self.skill.spec.timing;
        let mut out = Vec::new();
        let mut from = self.start_pose;
        for k in 0..w {
            let o = &xi[6 * k..6 * k + 6];
            let wp = Isometry3::from_parts(
                Translation3::from(
                    self.start_pose.translation.vector + Vector3::new(o[0], o[1], o[2]),
                ),
                UnitQuaternion::from_euler_angles(o[3], o[4], o[5]) * self.start_pose.rotation,
            );
            let t = xi[6 * w + k].clamp(lo, hi);
            let n = (t / self.cfg.dt).round().max(1.0) as usize;
            for i in 1..=n {
                out.push((from.lerp_slerp(&wp, i as f64 / n as f64), cmd));
            }
            from = wp;
        }
        if let Some(c) = self.skill.spec.close_after {
            let n = (c / self.cfg.dt).round() as usize;
            out.extend(std::iter::repeat_n((from, Gripper::Close), n));
        }
        out
    }
}

impl Problem for SpecProblem<'_> {
    type Rollout = SpecRollout;

    fn dim(&self) -> usize {
        7 * self.waypoints()
    }

    fn rollout(&self, xi: &[f64]) -> std::result::Result<SpecRollout, Rejection> {
        let model = self.model;
        let robot = model.robot();
        let dof = robot.dof();
        let gripper_q = model.gripper_q();
        let open = &model.spec().robot.gripper.open;
        let ik_cfg = IkConfig {
            restarts: 0,
            max_iterations: 50,
            position_tolerance: self.cfg.ik_tolerance,
            angle_tolerance: 10.0 * self.cfg.ik_tolerance,
            null_space_gain: self.cfg.null_space_gain,
            ..IkConfig::default()
        };
        let mut solver = IkSolver::new(robot, model.end_frame(), ik_cfg)
            .map_err(|_| Rejection::new("ik_failure"))?;
        let limits: Vec<_> = robot.q_limits().collect();
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        let mut world = self.start.world.clone();
        let targets = self.targets(xi);
        let steps = targets.len() + 1;
        let mut out = SpecRollout {
            q: Vec::with_capacity(steps * dof),
            gripper: Vec::with_capacity(steps),
            ee: Vec::with_capacity(steps),
            world: WorldSteps::with_capacity(steps, &world),
        };
        out.q.extend_from_slice(&self.start.q);
        out.gripper.push(self.start.gripper);
        out.ee.push(self.start_pose);
        out.world.push(&world);
        let mut q = self.start.q.clone();
        let mut check = q.clone();
        for (target, cmd) in targets {
            let sol = solver
                .solve(&target, &q)
                .map_err(|_| Rejection::new("ik_failure"))?;
            for k in 0..dof {
                if !gripper_q.contains(&k)
                    && (sol.q[k] - q[k]).abs() > limits[k].velocity * self.cfg.dt
                {
                    return Err(Rejection::new("joint_velocity"));
                }
            }
            q = sol.q;
            // The jaw at its widest for the collision check.
            check.copy_from_slice(&q);
            for (&k, &v) in gripper_q.iter().zip(open) {
                check[k] = v;
            }
            // The arm's joint transforms are the ones the IK just formed.
            solver.fk_from_last(&check, &mut poses);
            if self.collider.in_collision(&poses, &self.scene) {
                return Err(Rejection::new("collision"));
            }
            let ee = poses[model.end_frame()];
            self.replica
                .step(model, &mut world, cmd, &mut q, &ee, self.cfg.dt);
            if let Some((h, _)) = world.held {
                if self.start.world.held.is_some() && self.held_collides(&world.objects[h]) {
                    return Err(Rejection::new("object_collision"));
                }
            }
            out.q.extend_from_slice(&q);
            out.gripper.push(cmd);
            out.ee.push(ee);
            out.world.push(&world);
        }
        let effects = &self.skill.spec.effects;
        if self.cfg.effects
            && !effects.is_empty()
            && !model.holds(effects, &out.view(out.steps() - 1))
        {
            return Err(Rejection::new("effects"));
        }
        Ok(out)
    }

    fn step_features(&self, r: &SpecRollout, out: &mut Vec<f64>) {
        for i in 0..r.steps() {
            let speed = if i == 0 {
                0.0
            } else {
                (r.ee[i].translation.vector - r.ee[i - 1].translation.vector).norm() / self.cfg.dt
            };
            self.model
                .step_features(self.skill, i as f64 * self.cfg.dt, speed, &r.view(i), out);
        }
    }

    fn goal_features(&self, r: &SpecRollout, out: &mut Vec<f64>) {
        if let Some(g) = self.goal {
            let n = r.steps();
            let speed = if n < 2 {
                0.0
            } else {
                (r.ee[n - 1].translation.vector - r.ee[n - 2].translation.vector).norm()
                    / self.cfg.dt
            };
            let mut v = r.view(n - 1);
            v.gripper = match g.spec.gripper {
                crate::arm::spec::GripperState::Open => Gripper::Open,
                crate::arm::spec::GripperState::Closed => Gripper::Close,
            };
            self.model.step_features(g, 0.0, speed, &v, out);
        }
    }
}

impl ActionProblem for SpecProblem<'_> {
    type State = SpecState;

    fn initial_surrogate(&self) -> Surrogate {
        self.init.clone()
    }

    fn end_state(&self, r: &SpecRollout) -> SpecState {
        let n = r.steps();
        SpecState {
            q: r.q[(n - 1) * self.model.robot().dof()..].to_vec(),
            gripper: r.gripper[n - 1],
            world: r.world.state(n - 1),
        }
    }

    fn param_scale(&self) -> Option<Vec<f64>> {
        Some(self.scale.clone())
    }
}

impl TaskModel {
    /// The state a trial starts from: the end frame at the spec's start pose (IK from the
    /// home configuration; the home configuration itself when the spec gives no start pose),
    /// the gripper open, the objects at `objects`. Errors: a start pose IK cannot reach.
    pub fn start_state(
        &self,
        replica: &Replica,
        objects: Vec<Isometry3<f64>>,
    ) -> Result<SpecState> {
        let spec = self.spec();
        let mut q = spec.robot.home.clone();
        if let Some(p) = &spec.robot.start {
            let pose = p.isometry().map_err(|(k, m)| Error::Spec {
                path: spec.path().to_path_buf(),
                key: format!("robot.start.{k}"),
                message: m,
            })?;
            let direct = IkConfig {
                restarts: 0,
                null_space_gain: 0.0,
                ..IkConfig::default()
            };
            q = ik(self.robot(), self.end_frame(), &pose, &q, &direct)
                .or_else(|_| {
                    let retried = IkConfig {
                        restarts: 30,
                        ..IkConfig::default()
                    };
                    ik(
                        self.robot(),
                        self.end_frame(),
                        &pose,
                        &spec.robot.home,
                        &retried,
                    )
                })?
                .q;
        }
        let world = replica.start(objects);
        for (&k, &v) in self.gripper_q().iter().zip(&world.jaw) {
            q[k] = v;
        }
        Ok(SpecState {
            q,
            gripper: Gripper::Open,
            world,
        })
    }
}

/// Plans the spec's chain in the scene of `objects` from its start state with core's
/// [`run_chain`]: each skill from where the previous one ended, the next skill's model as
/// its goal, its search started from `starts`. Not executed in the physics: the result's
/// rollouts are the spec's kinematic world. An infeasible skill ends the run with an
/// honest [`TaskResult::failure`].
pub fn plan_chain(
    model: &TaskModel,
    collider: &RobotCollider,
    library: &SkillLibrary,
    starts: &LearnedStarts,
    objects: Vec<Isometry3<f64>>,
    cfg: &PlanConfig,
) -> Result<TaskResult<SpecState, SpecRollout>> {
    let replica = Replica::new(model)?;
    let start = model.start_state(&replica, objects)?;
    let chain: Vec<&str> = model.spec().task.chain.iter().map(String::as_str).collect();
    let config = ChainConfig {
        cem: cfg.cem.clone(),
        ..ChainConfig::default()
    };
    let mut error = None;
    let result = run_chain(
        library,
        &chain,
        None,
        start,
        &config,
        |_, action, goal, state: &SpecState| {
            let skill = model
                .skill(action)
                .map_err(|e| skillplan_core::Error::Problem(e.to_string()))?;
            let goal = goal
                .map(|g| model.skill(g))
                .transpose()
                .map_err(|e| skillplan_core::Error::Problem(e.to_string()))?;
            SpecProblem::new(
                model,
                collider,
                &replica,
                starts,
                skill,
                goal,
                state.clone(),
                0,
                cfg,
            )
            .map_err(|e| {
                let message = e.to_string();
                error = Some(e);
                skillplan_core::Error::Problem(message)
            })
        },
    );
    match (result, error) {
        (Err(_), Some(e)) => Err(e),
        (r, _) => Ok(r?),
    }
}
