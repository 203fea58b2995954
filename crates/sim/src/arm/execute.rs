//! Execution of a planned joint trajectory in a rapier world, with grasping and magnetic
//! mating.
//!
//! An [`Execution`] builds a rapier3d world from a [`Stage`] (the table, the objects with
//! their shapes, masses, friction, damping and mates, each fixed or dynamic under gravity,
//! `-9.81` along the base frame's z) and one kinematic position-based body per robot link
//! with collision geometry, following the forward kinematics of the trajectory (poses
//! interpolated linearly, rotations by slerp, between trajectory steps over
//! [`ExecuteConfig::substeps`] physics steps). It runs step by step
//! ([`Execution::run`]), so that a planner can look at the world between skills
//! ([`Execution::observe`]). A task spec gives the stage and the hand
//! ([`crate::arm::world::TaskModel::stage`], [`crate::arm::world::TaskModel::hand`]).
//!
//! The jaw. The gripper joints ([`Hand::jaw`]) are not taken from the trajectory: the
//! per-step [`Gripper`] command moves each toward its open or closed value at the joint's
//! velocity limit. Closing stops when an object is grasped.
//!
//! The grasp model. While the command is [`Gripper::Close`], a movable object within
//! [`Hand::grasp_tolerance`] of every finger's shapes (parry distance) is grasped: it
//! becomes kinematic and follows the grasp frame rigidly (its pose relative to the gripper at
//! the moment of the grasp), and the jaw holds its width, until a [`Gripper::Open`] step
//! hands it back to the dynamics.
//!
//! Mating: a male mate frame of one object within its female partner's tolerances
//! ([`MateFrame`]: distance, normals opposed within the angle, turned about the normal
//! within the angle of a multiple of `2 pi / twist`) locks: a rapier fixed joint holds the
//! pair at the exact mate. Each mate frame locks once; locks are not released within a run.
//!
//! The report ([`ExecutionReport`]): robot-to-scene contacts per (link, body) pair with the
//! steps they lasted (rapier's narrow phase, active contacts only), not counting the fingers
//! against an object they grasp (or are closing on, or just released), the links fixed to the
//! robot's root against the table it stands on, nor a grasped object's own contacts; movable
//! objects displaced more than [`ExecuteConfig::displacement_threshold`] or tipped beyond
//! [`ExecuteConfig::tip_threshold`] (from their start) without having been grasped (nor
//! mated to a grasped object); the grasped object and the mated pairs at the end; the final
//! object poses; each grasp with the object's pose in the hand ([`GraspRecord`]: where
//! rapier's closing fingers left it, which a kinematic replica does not know); with
//! [`ExecuteConfig::trace`], every object's pose after each step.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use parry3d::query;
use rapier3d::prelude::{
    ActiveCollisionTypes, ColliderBuilder, ColliderHandle, FixedJointBuilder, Group,
    InteractionGroups, InteractionTestMode, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
    RigidBodyType,
};

use super::collision::Obstacle;
use super::convert;
use super::kinematics::fk_unchecked;
use super::model::{Robot, Shape};
use super::spec::MateFrame;
use crate::error::{Error, Result};

/// The gripper command of one trajectory step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gripper {
    /// Open the jaw (release any grasped object).
    Open,
    /// Close the jaw (grasp an object between the fingers).
    Close,
}

/// Settings of an [`Execution`] (and [`execute_stage`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ExecuteConfig {
    /// Physics steps per trajectory step.
    pub substeps: usize,
    /// An object that moved more than this (m) without being grasped is displaced.
    pub displacement_threshold: f64,
    /// An object whose up axis turned more than this (rad) without being grasped is tipped.
    pub tip_threshold: f64,
    /// Robot-to-scene contacts are counted when the shapes are closer than this (m).
    pub contact_tolerance: f64,
    /// Steps after a release during which finger contacts with the released object are
    /// not counted.
    pub release_grace_steps: usize,
    /// Record every object's pose after each trajectory step
    /// ([`ExecutionReport::trace`]).
    pub trace: bool,
}

impl Default for ExecuteConfig {
    fn default() -> Self {
        ExecuteConfig {
            substeps: 4,
            displacement_threshold: 0.02,
            tip_threshold: 30f64.to_radians(),
            release_grace_steps: 25,
            contact_tolerance: 1e-3,
            trace: false,
        }
    }
}

/// What a robot link touched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Touched {
    /// The table.
    Table,
    /// Object `i` of the workcell.
    Object(usize),
}

/// One robot-to-scene contact pair over the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobotContact {
    /// The robot link.
    pub link: usize,
    /// What it touched.
    pub other: Touched,
    /// First trajectory step with an active contact.
    pub first_step: usize,
    /// Trajectory steps with an active contact.
    pub steps: usize,
}

/// One grasp of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspRecord {
    /// The trajectory step at which it was taken.
    pub step: usize,
    /// The grasped object.
    pub object: usize,
    /// The object's pose in the grasp frame ([`Hand::grasp_frame`]) while held: what the object follows rigidly until released.
    pub in_hand: Isometry3<f64>,
    /// The step at which it was released (`None`: held at the end).
    pub released: Option<usize>,
}

/// What happened in a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExecutionReport {
    /// Trajectory steps run.
    pub steps: usize,
    /// Robot-to-scene contact pairs (see the module doc for what is not counted), by link.
    pub contacts: Vec<RobotContact>,
    /// The links in those contacts (sorted, each once).
    pub contact_links: Vec<usize>,
    /// Objects displaced more than the threshold without being grasped.
    pub displaced: Vec<usize>,
    /// Objects tipped beyond the threshold without being grasped.
    pub tipped: Vec<usize>,
    /// Objects grasped at some time.
    pub ever_grasped: Vec<usize>,
    /// The object grasped at the end.
    pub grasped: Option<usize>,
    /// Locked (male object, female object) pairs at the end.
    pub mated: Vec<(usize, usize)>,
    /// Final object poses (base frame), in workcell order.
    pub final_poses: Vec<Isometry3<f64>>,
    /// Highest centre height (z) each object reached.
    pub max_height: Vec<f64>,
    /// Every grasp, in order, with the object's pose in the hand.
    pub grasps: Vec<GraspRecord>,
    /// With [`ExecuteConfig::trace`]: every object's pose (base frame) after each step,
    /// `steps` rows in workcell order; empty otherwise.
    pub trace: Vec<Vec<Isometry3<f64>>>,
}

impl ExecutionReport {
    /// Whether any object was knocked over (displaced or tipped without a grasp).
    pub fn knocked_over(&self) -> bool {
        !self.displaced.is_empty() || !self.tipped.is_empty()
    }

    /// Number of robot-to-scene contact pairs.
    pub fn contact_count(&self) -> usize {
        self.contacts.len()
    }
}

const USER_TABLE: u128 = 0;
const USER_OBJECT: u128 = 1 << 64;
const USER_LINK: u128 = 2 << 64;
const ROBOT: Group = Group::GROUP_1;
const WORLD: Group = Group::GROUP_2;

/// A movable or fixed object of a [`Stage`].
#[derive(Clone, Debug, PartialEq)]
pub struct StageObject {
    /// A name for errors.
    pub name: String,
    /// Its pose at the start (base frame).
    pub pose: Isometry3<f64>,
    /// Its shapes: pose in the object's frame, shape, friction.
    pub shapes: Vec<(Isometry3<f64>, Shape, f64)>,
    /// Mass (kg; spread over the shapes' volume).
    pub mass: f64,
    /// Bolted down (a fixed body; never grasped, never knocked over).
    pub fixed: bool,
    /// Angular damping (1/s): in place of the rolling resistance rapier does not model (a
    /// beam lying on round end discs is in neutral balance, and the contact solver's small
    /// lateral impulses would roll it across the table by itself).
    pub angular_damping: f64,
    /// Its mate frames.
    pub mates: Vec<MateFrame>,
}

/// What the robot works among: the table (fixed) and the objects.
#[derive(Clone, Debug, PartialEq)]
pub struct Stage {
    /// The table.
    pub table: Obstacle,
    /// The table's friction.
    pub table_friction: f64,
    /// The objects.
    pub objects: Vec<StageObject>,
}

/// The robot's gripper as an [`Execution`] drives it.
#[derive(Clone, Debug, PartialEq)]
pub struct Hand {
    /// The finger links: an object within [`Hand::grasp_tolerance`] of all of them while
    /// closing is grasped.
    pub fingers: Vec<usize>,
    /// The gripper joints: `(q index, open value, closed value)`.
    pub jaw: Vec<(usize, f64, f64)>,
    /// The link a grasped object follows.
    pub grasp_frame: usize,
    /// Grasp distance (m).
    pub grasp_tolerance: f64,
}

/// A lock: `(male object, its mate frame, female object, its mate frame)`.
type Lock = (usize, usize, usize, usize);

/// Runs a whole trajectory on `stage`: `q` holds `steps x robot.dof()` joint values,
/// row-major (one row per step), `gripper` one command per step, `dt` the time of one step
/// (s). The world starts with the robot at `q`'s first row. Errors: [`Error::Dimension`]
/// for mismatched lengths, [`Error::CollisionShape`] for an unusable shape.
pub fn execute_stage(
    robot: &Robot,
    stage: &Stage,
    hand: Hand,
    q: &[f64],
    gripper: &[Gripper],
    dt: f64,
    config: &ExecuteConfig,
) -> Result<ExecutionReport> {
    let dof = robot.dof();
    if q.len() != gripper.len() * dof {
        return Err(Error::Dimension {
            what: "trajectory (steps x dof joint values, one gripper command per step)",
            expected: gripper.len() * dof,
            got: q.len(),
        });
    }
    if gripper.is_empty() {
        return Ok(ExecutionReport {
            final_poses: stage.objects.iter().map(|o| o.pose).collect(),
            max_height: stage.objects.iter().map(|o| o.pose.translation.z).collect(),
            ..ExecutionReport::default()
        });
    }
    let mut run = Execution::new(robot, stage, hand, &q[..dof], dt, config)?;
    run.run(q, gripper)?;
    Ok(run.report())
}

/// What an [`Execution`] shows of its world between steps.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// Object poses (base frame), in stage order.
    pub objects: Vec<Isometry3<f64>>,
    /// The held object and its pose in the grasp frame.
    pub held: Option<(usize, Isometry3<f64>)>,
    /// Locked `(male object, female object)` pairs.
    pub mates: Vec<(usize, usize)>,
    /// The gripper joints' values, in [`Hand::jaw`] order.
    pub jaw: Vec<f64>,
    /// The robot's joints at the last step (the jaw entries as the physics moved them).
    pub q: Vec<f64>,
}

/// A trajectory run in rapier step by step (module doc).
pub struct Execution<'a> {
    robot: &'a Robot,
    stage: &'a Stage,
    hand: Hand,
    root_fixed: Vec<bool>,
    physics: Physics,
    run: RunState,
    config: ExecuteConfig,
    dt: f64,
    substeps: usize,
    row: Vec<f64>,
    poses: Vec<Isometry3<f64>>,
    steps: usize,
}

impl std::fmt::Debug for Execution<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Execution")
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

impl<'a> Execution<'a> {
    /// The world of `stage` with the robot at `q0`, trajectory steps of `dt` s. Errors:
    /// [`Error::Dimension`] for a `q0` of the wrong length, [`Error::CollisionShape`] for an
    /// unusable shape.
    pub fn new(
        robot: &'a Robot,
        stage: &'a Stage,
        hand: Hand,
        q0: &[f64],
        dt: f64,
        config: &ExecuteConfig,
    ) -> Result<Execution<'a>> {
        if q0.len() != robot.dof() {
            return Err(Error::Dimension {
                what: "start configuration",
                expected: robot.dof(),
                got: q0.len(),
            });
        }
        let substeps = config.substeps.max(1);
        let mut physics = Physics::new(stage, dt / substeps as f64)?;
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        fk_unchecked(robot, q0, &mut poses);
        physics.insert_links(robot, &poses, &hand.fingers)?;
        Ok(Execution {
            robot,
            stage,
            root_fixed: root_fixed(robot),
            run: RunState::new(stage, &poses, hand.jaw.iter().map(|j| q0[j.0]).collect()),
            hand,
            physics,
            config: config.clone(),
            dt,
            substeps,
            row: q0.to_vec(),
            poses,
            steps: 0,
        })
    }

    /// Runs the steps of `q` (`steps x dof`, row-major) with one gripper command each.
    /// Errors: [`Error::Dimension`] for mismatched lengths.
    pub fn run(&mut self, q: &[f64], gripper: &[Gripper]) -> Result<()> {
        let dof = self.robot.dof();
        if q.len() != gripper.len() * dof {
            return Err(Error::Dimension {
                what: "trajectory (steps x dof joint values, one gripper command per step)",
                expected: gripper.len() * dof,
                got: q.len(),
            });
        }
        for (row, &cmd) in q.chunks_exact(dof).zip(gripper) {
            self.step(row, cmd);
        }
        Ok(())
    }

    fn step(&mut self, q: &[f64], cmd: Gripper) {
        let step = self.steps;
        let (jaw, held) = (self.run.jaw.clone(), self.run.grasped.is_some());
        self.row.copy_from_slice(q);
        for (j, (&(k, open, closed), value)) in self.hand.jaw.iter().zip(jaw).enumerate() {
            let v = self
                .robot
                .q_limits()
                .nth(k)
                .map_or(0.0, |l| l.velocity.max(0.0))
                * self.dt;
            let moved = match cmd {
                Gripper::Open => value + (open - value).clamp(-v, v),
                Gripper::Close if held => value,
                Gripper::Close => value + (closed - value).clamp(-v, v),
            };
            self.run.jaw[j] = moved;
            self.row[k] = moved;
        }
        if cmd == Gripper::Open {
            self.run.release(&mut self.physics, step);
        }
        fk_unchecked(self.robot, &self.row, &mut self.poses);
        self.physics.advance(
            &self.run.prev,
            &self.poses,
            self.run.grasped,
            self.hand.grasp_frame,
            self.substeps,
        );
        self.run.prev.copy_from_slice(&self.poses);
        for (i, h) in self.run.max_height.iter_mut().enumerate() {
            *h = h.max(self.physics.object_pose(i).translation.z);
        }
        if cmd == Gripper::Close && self.run.grasped.is_none() && !self.hand.fingers.is_empty() {
            let ee = self.poses[self.hand.grasp_frame];
            self.run
                .try_grasp(&mut self.physics, self.stage, &self.hand, &ee, step);
        }
        self.run.mate(&mut self.physics, self.stage);
        if self.config.trace {
            self.run.trace.push(
                (0..self.stage.objects.len())
                    .map(|i| self.physics.object_pose(i))
                    .collect(),
            );
        }
        self.run.count_contacts(
            &self.physics,
            &self.hand.fingers,
            &self.root_fixed,
            cmd,
            step,
            &self.config,
        );
        self.steps += 1;
    }

    /// The world now.
    pub fn observe(&self) -> Observation {
        Observation {
            objects: (0..self.stage.objects.len())
                .map(|i| self.physics.object_pose(i))
                .collect(),
            held: self.run.grasped,
            mates: self.run.locks.iter().map(|k| (k.0, k.2)).collect(),
            jaw: self.run.jaw.clone(),
            q: self.row.clone(),
        }
    }

    /// Trajectory steps run so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The report of the run so far.
    pub fn report(&self) -> ExecutionReport {
        self.run
            .report(&self.physics, self.stage, self.steps, &self.config)
    }
}

/// Which links are fixed to the root (they stand on the table).
fn root_fixed(robot: &Robot) -> Vec<bool> {
    let n = robot.num_links();
    let mut root_fixed = vec![false; n];
    for l in 0..n {
        root_fixed[l] = match robot.parents()[l] {
            None => true,
            Some(p) => root_fixed[p] && !robot.joint_kinds()[l].is_movable(),
        };
    }
    root_fixed
}

fn world_groups() -> InteractionGroups {
    InteractionGroups::new(WORLD, ROBOT | WORLD, InteractionTestMode::And)
}

fn robot_groups() -> InteractionGroups {
    InteractionGroups::new(ROBOT, WORLD, InteractionTestMode::And)
}

/// The rapier world of a run and the handles of its bodies.
struct Physics {
    world: PhysicsWorld,
    /// Object bodies, in workcell order.
    bodies: Vec<RigidBodyHandle>,
    /// Each object's colliders.
    object_colliders: Vec<Vec<ColliderHandle>>,
    /// Each link's kinematic body (`None`: no collision geometry).
    link_bodies: Vec<Option<RigidBodyHandle>>,
    /// The fingers' colliders, with their link.
    finger_colliders: Vec<(usize, ColliderHandle)>,
}

impl Physics {
    /// The world of `stage` under gravity, physics steps of `step` s: the table, then the
    /// objects.
    fn new(stage: &Stage, step: f64) -> Result<Physics> {
        let mut world = PhysicsWorld::new();
        world.gravity = convert::vector(&Vector3::new(0.0, 0.0, -9.81));
        world.integration_parameters.dt = convert::real(step);
        let mut physics = Physics {
            world,
            bodies: Vec::with_capacity(stage.objects.len()),
            object_colliders: Vec::new(),
            link_bodies: Vec::new(),
            finger_colliders: Vec::new(),
        };
        physics.insert_table(stage)?;
        for (i, o) in stage.objects.iter().enumerate() {
            physics.insert_object(i, o)?;
        }
        Ok(physics)
    }

    fn insert_table(&mut self, stage: &Stage) -> Result<()> {
        let table = self.world.insert_body(RigidBodyBuilder::fixed());
        for (local, shape) in &stage.table.shapes {
            let (s, fix) = convert::shape(shape).ok_or_else(|| Error::CollisionShape {
                owner: stage.table.name.clone(),
                shape: format!("{shape:?}"),
            })?;
            self.world.insert_collider(
                ColliderBuilder::new(s)
                    .position(convert::pose(&(stage.table.pose * local * fix)))
                    .friction(convert::real(stage.table_friction))
                    .collision_groups(world_groups())
                    .user_data(USER_TABLE),
                Some(table),
            );
        }
        Ok(())
    }

    /// Object `i`: dynamic (with its damping) or fixed, its shapes with the density that
    /// gives its mass.
    fn insert_object(&mut self, i: usize, o: &StageObject) -> Result<()> {
        let world = &mut self.world;
        let builder = if o.fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
                .ccd_enabled(true)
                .angular_damping(convert::real(o.angular_damping))
        };
        let body = world.insert_body(builder.pose(convert::pose(&o.pose)));
        let shapes: Vec<_> = o
            .shapes
            .iter()
            .map(|(local, shape, friction)| {
                convert::shape(shape)
                    .map(|(s, fix)| (s, local * fix, *friction))
                    .ok_or_else(|| Error::CollisionShape {
                        owner: o.name.clone(),
                        shape: format!("{shape:?}"),
                    })
            })
            .collect::<Result<_>>()?;
        let volume: f64 = shapes
            .iter()
            .map(|(s, _, _)| convert::real64(s.mass_properties(1.0).mass()))
            .sum();
        let density = if !o.fixed && volume > 0.0 {
            o.mass / volume
        } else {
            1000.0
        };
        let mut handles = Vec::new();
        for (s, local, friction) in shapes {
            handles.push(
                world.insert_collider(
                    ColliderBuilder::new(s)
                        .position(convert::pose(&local))
                        .density(convert::real(density))
                        .friction(convert::real(friction))
                        .collision_groups(world_groups())
                        .user_data(USER_OBJECT | i as u128),
                    Some(body),
                ),
            );
        }
        self.bodies.push(body);
        self.object_colliders.push(handles);
        Ok(())
    }

    /// One kinematic position-based body per link with collision geometry, at `poses`.
    fn insert_links(
        &mut self,
        robot: &Robot,
        poses: &[Isometry3<f64>],
        fingers: &[usize],
    ) -> Result<()> {
        let n = robot.num_links();
        self.link_bodies = vec![None; n];
        for l in 0..n {
            let cs = robot.link_collisions(l);
            if cs.is_empty() {
                continue;
            }
            let body = self.world.insert_body(
                RigidBodyBuilder::kinematic_position_based().pose(convert::pose(&poses[l])),
            );
            for c in cs {
                let (s, fix) = convert::shape(&c.shape).ok_or_else(|| Error::CollisionShape {
                    owner: robot.link_name(l).to_string(),
                    shape: format!("{:?}", c.shape),
                })?;
                let h = self.world.insert_collider(
                    ColliderBuilder::new(s)
                        .position(convert::pose(&(c.origin * fix)))
                        .friction(1.0)
                        .collision_groups(robot_groups())
                        .active_collision_types(
                            ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
                        )
                        .user_data(USER_LINK | l as u128),
                    Some(body),
                );
                if fingers.contains(&l) {
                    self.finger_colliders.push((l, h));
                }
            }
            self.link_bodies[l] = Some(body);
        }
        Ok(())
    }

    /// Object `i`'s pose.
    fn object_pose(&self, i: usize) -> Isometry3<f64> {
        convert::isometry(self.world.bodies[self.bodies[i]].position())
    }

    /// One trajectory step over `substeps` physics steps: the links (and the grasped object
    /// with the grasp frame `grasp_link`) from `prev` to `poses`, interpolated.
    fn advance(
        &mut self,
        prev: &[Isometry3<f64>],
        poses: &[Isometry3<f64>],
        grasped: Option<(usize, Isometry3<f64>)>,
        grasp_link: usize,
        substeps: usize,
    ) {
        for sub in 1..=substeps {
            let t = sub as f64 / substeps as f64;
            for l in 0..poses.len() {
                if let Some(b) = self.link_bodies[l] {
                    let p = prev[l].lerp_slerp(&poses[l], t);
                    self.world.bodies[b].set_next_kinematic_position(convert::pose(&p));
                }
            }
            if let Some((obj, rel)) = grasped {
                let g = grasp_link;
                let p = prev[g].lerp_slerp(&poses[g], t) * rel;
                self.world.bodies[self.bodies[obj]].set_next_kinematic_position(convert::pose(&p));
            }
            self.world.step();
        }
    }

    /// Whether a collider of `finger` is within `tolerance` of object `i`.
    fn finger_near(&self, finger: usize, i: usize, tolerance: f64) -> bool {
        self.finger_colliders
            .iter()
            .filter(|(l, _)| *l == finger)
            .any(|(_, fh)| {
                let fc = &self.world.colliders[*fh];
                self.object_colliders[i].iter().any(|oh| {
                    let oc = &self.world.colliders[*oh];
                    query::distance(fc.position(), fc.shape(), oc.position(), oc.shape())
                        .map(|d| convert::real64(d.distance) <= tolerance)
                        .unwrap_or(false)
                })
            })
    }
}

/// What a run keeps from step to step.
struct RunState {
    /// Object poses at the start.
    start: Vec<Isometry3<f64>>,
    /// Link poses at the previous step.
    prev: Vec<Isometry3<f64>>,
    max_height: Vec<f64>,
    /// The held object and its pose in the grasp frame.
    grasped: Option<(usize, Isometry3<f64>)>,
    ever_grasped: Vec<usize>,
    grasps: Vec<GraspRecord>,
    trace: Vec<Vec<Isometry3<f64>>>,
    released_at: Vec<Option<usize>>,
    locks: Vec<Lock>,
    /// The gripper joints' values.
    jaw: Vec<f64>,
    /// (first step, steps) of each (link, touched) contact pair.
    contacts: BTreeMap<(usize, Touched), (usize, usize)>,
}

impl RunState {
    fn new(stage: &Stage, poses: &[Isometry3<f64>], jaw: Vec<f64>) -> RunState {
        let start: Vec<Isometry3<f64>> = stage.objects.iter().map(|o| o.pose).collect();
        RunState {
            max_height: start.iter().map(|p| p.translation.z).collect(),
            start,
            prev: poses.to_vec(),
            grasped: None,
            ever_grasped: Vec::new(),
            grasps: Vec::new(),
            trace: Vec::new(),
            released_at: vec![None; stage.objects.len()],
            locks: Vec::new(),
            jaw,
            contacts: BTreeMap::new(),
        }
    }

    /// An open command hands a grasped object back to the dynamics.
    fn release(&mut self, physics: &mut Physics, step: usize) {
        if let Some((obj, _)) = self.grasped.take() {
            physics.world.bodies[physics.bodies[obj]].set_body_type(RigidBodyType::Dynamic, true);
            self.released_at[obj] = Some(step);
            if let Some(g) = self.grasps.last_mut() {
                g.released = Some(step);
            }
        }
    }

    /// Grasps the first movable object every finger is near, the grasp frame at `ee`.
    fn try_grasp(
        &mut self,
        physics: &mut Physics,
        stage: &Stage,
        hand: &Hand,
        ee: &Isometry3<f64>,
        step: usize,
    ) {
        for (i, o) in stage.objects.iter().enumerate() {
            if o.fixed {
                continue;
            }
            if hand
                .fingers
                .iter()
                .all(|&f| physics.finger_near(f, i, hand.grasp_tolerance))
            {
                let rel = ee.inverse() * physics.object_pose(i);
                physics.world.bodies[physics.bodies[i]]
                    .set_body_type(RigidBodyType::KinematicPositionBased, true);
                self.grasped = Some((i, rel));
                self.grasps.push(GraspRecord {
                    step,
                    object: i,
                    in_hand: rel,
                    released: None,
                });
                if !self.ever_grasped.contains(&i) {
                    self.ever_grasped.push(i);
                }
                break;
            }
        }
    }

    /// Mating: locks each male mate frame within its female partner's tolerances (each
    /// frame once, each pair of objects once).
    fn mate(&mut self, physics: &mut Physics, stage: &Stage) {
        for (a, male) in stage.objects.iter().enumerate() {
            for (ma, m) in male.mates.iter().enumerate() {
                if !m.male || self.locks.iter().any(|k| k.0 == a && k.1 == ma) {
                    continue;
                }
                let mw = physics.object_pose(a) * m.frame;
                'found: for (b, female) in stage.objects.iter().enumerate() {
                    if a == b || self.locks.iter().any(|k| k.0 == a && k.2 == b) {
                        continue;
                    }
                    for (fb, f) in female.mates.iter().enumerate() {
                        if f.male || self.locks.iter().any(|k| k.2 == b && k.3 == fb) {
                            continue;
                        }
                        let fw = physics.object_pose(b) * f.frame;
                        if let Some(snap) = mate_snap(&mw, &fw, f) {
                            // The male frame in the female object's frame, exactly on the mate.
                            let joint = FixedJointBuilder::new()
                                .local_frame1(convert::pose(&(f.frame * snap)))
                                .local_frame2(convert::pose(&m.frame))
                                .contacts_enabled(false);
                            physics.world.insert_impulse_joint(
                                physics.bodies[b],
                                physics.bodies[a],
                                joint,
                            );
                            self.locks.push((a, ma, b, fb));
                            break 'found;
                        }
                    }
                }
            }
        }
    }

    /// Counts this step's robot-to-scene contacts (module doc: what is not counted).
    fn count_contacts(
        &mut self,
        physics: &Physics,
        fingers: &[usize],
        root_fixed: &[bool],
        cmd: Gripper,
        step: usize,
        config: &ExecuteConfig,
    ) {
        let world = &physics.world;
        let grasped_obj = self.grasped.map(|(o, _)| o);
        for pair in world.contact_pairs() {
            // Touching: rapier's narrow phase names the candidate pairs (it also keeps
            // predicted and recycled contacts a few mm apart); parry's distance at the current
            // poses decides.
            if pair.manifolds().is_empty() {
                continue;
            }
            let (c1, c2) = (
                &world.colliders[pair.collider1],
                &world.colliders[pair.collider2],
            );
            let touching = query::distance(c1.position(), c1.shape(), c2.position(), c2.shape())
                .map(|d| convert::real64(d.distance) <= config.contact_tolerance)
                .unwrap_or(false);
            if !touching {
                continue;
            }
            let Some((link, other)) = robot_pair(c1.user_data, c2.user_data) else {
                continue;
            };
            if let Touched::Object(o) = other {
                if grasped_obj == Some(o) {
                    continue;
                }
                let recent =
                    self.released_at[o].is_some_and(|s| step < s + config.release_grace_steps);
                if fingers.contains(&link) && (cmd == Gripper::Close || recent) {
                    continue;
                }
            } else if root_fixed[link] {
                continue;
            }
            let e = self.contacts.entry((link, other)).or_insert((step, 0));
            e.1 += 1;
        }
    }

    /// The report at the end of `steps` steps.
    fn report(
        &self,
        physics: &Physics,
        stage: &Stage,
        steps: usize,
        config: &ExecuteConfig,
    ) -> ExecutionReport {
        let final_poses: Vec<Isometry3<f64>> = (0..stage.objects.len())
            .map(|i| physics.object_pose(i))
            .collect();
        let (displaced, tipped) = self.knocked(stage, &final_poses, config);
        let contacts: Vec<RobotContact> = self
            .contacts
            .iter()
            .map(|(&(link, other), &(first_step, steps))| RobotContact {
                link,
                other,
                first_step,
                steps,
            })
            .collect();
        let mut contact_links: Vec<usize> = contacts.iter().map(|c| c.link).collect();
        contact_links.sort_unstable();
        contact_links.dedup();
        ExecutionReport {
            steps,
            contacts,
            contact_links,
            displaced,
            tipped,
            ever_grasped: self.ever_grasped.clone(),
            grasped: self.grasped.map(|(o, _)| o),
            mated: self.locks.iter().map(|k| (k.0, k.2)).collect(),
            final_poses,
            max_height: self.max_height.clone(),
            grasps: self.grasps.clone(),
            trace: self.trace.clone(),
        }
    }

    /// The movable objects displaced and tipped at `final_poses` without having been
    /// handled (grasped, or mated to a grasped object).
    fn knocked(
        &self,
        stage: &Stage,
        final_poses: &[Isometry3<f64>],
        config: &ExecuteConfig,
    ) -> (Vec<usize>, Vec<usize>) {
        let handled = |i: usize| {
            self.ever_grasped.contains(&i)
                || self.locks.iter().any(|k| {
                    (k.2 == i && self.ever_grasped.contains(&k.0))
                        || (k.0 == i && self.ever_grasped.contains(&k.2))
                })
        };
        let mut displaced = Vec::new();
        let mut tipped = Vec::new();
        for (i, o) in stage.objects.iter().enumerate() {
            if o.fixed || handled(i) {
                continue;
            }
            let moved =
                (final_poses[i].translation.vector - self.start[i].translation.vector).norm();
            if moved > config.displacement_threshold {
                displaced.push(i);
            }
            let up0 = self.start[i].rotation * Vector3::z();
            let up1 = final_poses[i].rotation * Vector3::z();
            if up0.angle(&up1) > config.tip_threshold {
                tipped.push(i);
            }
        }
        (displaced, tipped)
    }
}

/// The robot link and what it touched of a collider pair (by their user data), if it is a
/// robot-to-scene pair.
fn robot_pair(u1: u128, u2: u128) -> Option<(usize, Touched)> {
    let (link, other) = match (u1 >> 64, u2 >> 64) {
        (2, 0) | (2, 1) => (u1, u2),
        (0, 2) | (1, 2) => (u2, u1),
        _ => return None,
    };
    let link = (link & u64::MAX as u128) as usize;
    let other = if other >> 64 == 1 {
        Touched::Object((other & u64::MAX as u128) as usize)
    } else {
        Touched::Table
    };
    Some((link, other))
}

/// If the male frame `m` mates the female frame `f` (both in the base frame; `f`'s
/// tolerances), the male frame's pose in the female frame snapped to the exact mate:
/// flipped about x (normals opposed) and turned by a multiple of `2 pi / twist` about the
/// normal.
fn mate_snap(m: &Isometry3<f64>, f: &Isometry3<f64>, mate: &MateFrame) -> Option<Isometry3<f64>> {
    if !crate::arm::world::mate_within(m, f, mate.twist, mate.distance, mate.angle) {
        return None;
    }
    let rel = f.inverse() * m;
    // Twist of the male x axis about the face normal.
    let xm = rel.rotation * Vector3::x();
    let step = 2.0 * std::f64::consts::PI / mate.twist.max(1) as f64;
    let k = (xm.y.atan2(xm.x) / step).round();
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    // A flip about x keeps x, so the twist is read before the flip; rotate about the face
    // normal by the snapped angle, then flip.
    let snapped = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k * step) * flip;
    Some(Isometry3::from_parts(
        nalgebra::Translation3::identity(),
        snapped,
    ))
}
