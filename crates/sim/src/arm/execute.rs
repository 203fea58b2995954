//! Execution of a planned joint trajectory in a rapier world, with grasping and magnetic
//! mating.
//!
//! [`execute`] builds a rapier3d world from a [`Workcell`]: the table and the vise fixed, the
//! other objects dynamic under gravity (`-9.81` along the base frame's z) with the masses and
//! friction of [`super::scene`], and one kinematic position-based body per robot link with
//! collision geometry, following the forward kinematics of the trajectory (poses interpolated
//! linearly, rotations by slerp, between trajectory steps over [`ExecuteConfig::substeps`]
//! physics steps).
//!
//! The jaw. The `q` entry that drives the robot's finger links (links named `*finger*` on a
//! movable joint) is not taken from the trajectory: the per-step [`Gripper`] command opens it
//! towards its upper limit or closes it towards its lower limit at the joint's velocity limit.
//! Closing stops when an object is grasped.
//!
//! The grasp model. While the command is [`Gripper::Close`], an object within
//! [`ExecuteConfig::grasp_tolerance`] of both fingers' shapes (parry distance) is grasped: it
//! becomes kinematic and follows the grasp frame rigidly (its pose relative to the gripper at
//! the moment of the grasp), and the jaw holds its width, until a [`Gripper::Open`] step
//! hands it back to the dynamics.
//!
//! Magnetic mating (the rule, not `robots.md`'s 0.5 mm): a link's male end within
//! [`ExecuteConfig::lock_distance`] (5 mm) of a node's female face, end face against face
//! (normals opposed within [`ExecuteConfig::lock_angle`], 0.05 rad) and turned about the face
//! normal within 0.05 rad of a multiple of 90 degrees (the 4-fold symmetry), locks: a rapier
//! fixed joint holds the link at the exact mate. Locks are not released within a run.
//!
//! The report ([`ExecutionReport`]): robot-to-scene contacts per (link, body) pair with the
//! steps they lasted (rapier's narrow phase, active contacts only), not counting the fingers
//! against an object they grasp (or are closing on, or just released), the links fixed to the
//! robot's root against the table it stands on, nor a grasped object's own contacts; objects
//! displaced more than [`ExecuteConfig::displacement_threshold`] or tipped beyond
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

use super::convert;
use super::kinematics::fk_unchecked;
use super::model::{JointLimits, Robot};
use super::scene::{ObjectKind, SceneObject, Workcell};
use crate::error::{Error, Result};

/// The gripper command of one trajectory step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gripper {
    /// Open the jaw (release any grasped object).
    Open,
    /// Close the jaw (grasp an object between the fingers).
    Close,
}

/// Settings of [`execute`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExecuteConfig {
    /// Physics steps per trajectory step.
    pub substeps: usize,
    /// An object within this distance (m) of both fingers while closing is grasped.
    pub grasp_tolerance: f64,
    /// A male end within this distance (m) of a female face locks.
    pub lock_distance: f64,
    /// ... if its normal is opposed within this angle, and its twist about the normal within
    /// this angle of a multiple of 90 degrees (rad).
    pub lock_angle: f64,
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
    /// Angular damping (1/s) of the link, in place of the rolling resistance rapier does
    /// not model: lying on its round end discs the link is in neutral balance, and without
    /// it the contact solver's small lateral impulses roll it across the table by itself
    /// (several centimetres a second at some yaws).
    pub rolling_damping: f64,
}

impl Default for ExecuteConfig {
    fn default() -> Self {
        ExecuteConfig {
            substeps: 4,
            grasp_tolerance: 0.002,
            lock_distance: 0.005,
            lock_angle: 0.05,
            displacement_threshold: 0.02,
            tip_threshold: 30f64.to_radians(),
            release_grace_steps: 25,
            contact_tolerance: 1e-3,
            trace: false,
            rolling_damping: 50.0,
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
    /// The object's pose in the grasp frame (the `grasp_link`'s frame, or the fingers'
    /// parent's) while held: what the object follows rigidly until released.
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
    /// Locked (link object, node object) pairs at the end.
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

struct Lock {
    link_obj: usize,
    node_obj: usize,
}

/// Runs a trajectory: `q` holds `steps x robot.dof()` joint values, row-major (one row per
/// step), `gripper` one command per step, `dt` the time of one step (s). The world starts
/// from `cell` with the robot at `q`'s first row. Errors: [`Error::Dimension`] for
/// mismatched lengths, [`Error::CollisionShape`] for an unusable shape.
pub fn execute(
    robot: &Robot,
    cell: &Workcell,
    q: &[f64],
    gripper: &[Gripper],
    dt: f64,
    config: &ExecuteConfig,
) -> Result<ExecutionReport> {
    let dof = robot.dof();
    let steps = gripper.len();
    if q.len() != steps * dof {
        return Err(Error::Dimension {
            what: "trajectory (steps x dof joint values, one gripper command per step)",
            expected: steps * dof,
            got: q.len(),
        });
    }
    let substeps = config.substeps.max(1);
    let hand = Hand::of(robot);
    let root_fixed = root_fixed(robot);
    let mut physics = Physics::new(cell, dt / substeps as f64, config)?;

    // Trajectory poses.
    let mut jaw_value = hand.jaw.map(|k| q[k]).unwrap_or(0.0);
    let mut row = q[..dof.min(q.len())].to_vec();
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    if steps > 0 {
        if let Some(k) = hand.jaw {
            row[k] = jaw_value;
        }
        fk_unchecked(robot, &row, &mut poses);
    }
    physics.insert_links(robot, &poses, &hand.fingers)?;

    let mut run = RunState::new(cell, &poses);
    for step in 0..steps {
        let cmd = gripper[step];
        row.copy_from_slice(&q[step * dof..(step + 1) * dof]);
        if let (Some(k), Some(lim)) = (hand.jaw, hand.jaw_limits) {
            jaw_value = jaw_motion(jaw_value, &lim, cmd, run.grasped.is_some(), dt);
            row[k] = jaw_value;
        }
        if cmd == Gripper::Open {
            run.release(&mut physics, step);
        }
        fk_unchecked(robot, &row, &mut poses);
        physics.advance(&run.prev, &poses, run.grasped, hand.grasp_link, substeps);
        run.prev.copy_from_slice(&poses);
        for (i, h) in run.max_height.iter_mut().enumerate() {
            *h = h.max(physics.object_pose(i).translation.z);
        }
        if cmd == Gripper::Close && run.grasped.is_none() && hand.fingers.len() >= 2 {
            if let Some(g) = hand.grasp_link {
                run.try_grasp(&mut physics, cell, &hand.fingers, &poses[g], step, config);
            }
        }
        run.mate(&mut physics, cell, config);
        if config.trace {
            run.trace.push(
                (0..cell.objects.len())
                    .map(|i| physics.object_pose(i))
                    .collect(),
            );
        }
        run.count_contacts(&physics, &hand.fingers, &root_fixed, cmd, step, config);
    }
    Ok(run.report(&physics, cell, steps, config))
}

/// The robot's gripper as `execute` drives it: the finger links (named `*finger*`, on a
/// movable joint), the `q` entry that drives them, its limits, and the frame a grasped
/// object follows (`grasp_link`, else the first finger's parent).
struct Hand {
    fingers: Vec<usize>,
    jaw: Option<usize>,
    jaw_limits: Option<JointLimits>,
    grasp_link: Option<usize>,
}

impl Hand {
    fn of(robot: &Robot) -> Hand {
        let fingers: Vec<usize> = (0..robot.num_links())
            .filter(|&l| robot.link_name(l).contains("finger") && robot.q_indices()[l].is_some())
            .collect();
        let jaw = fingers.first().and_then(|&l| robot.q_indices()[l]);
        let jaw_limits = jaw.map(|k| robot.q_limits().nth(k).expect("q index within dof"));
        let grasp_link = robot
            .link("grasp_link")
            .or(fingers.first().and_then(|&f| robot.parents()[f]));
        Hand {
            fingers,
            jaw,
            jaw_limits,
            grasp_link,
        }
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

/// The jaw's opening after one step of `cmd`: toward its upper limit (open) or its lower
/// limit (close, unless an object is held) at the joint's velocity limit.
fn jaw_motion(jaw: f64, lim: &JointLimits, cmd: Gripper, holding: bool, dt: f64) -> f64 {
    let v = lim.velocity.max(0.0) * dt;
    match cmd {
        Gripper::Open => (jaw + v).min(lim.upper),
        Gripper::Close if holding => jaw,
        Gripper::Close => (jaw - v).max(lim.lower),
    }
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
    /// The world of `cell` under gravity, physics steps of `step` s: the table, then the
    /// objects.
    fn new(cell: &Workcell, step: f64, config: &ExecuteConfig) -> Result<Physics> {
        let mut world = PhysicsWorld::new();
        world.gravity = convert::vector(&Vector3::new(0.0, 0.0, -9.81));
        world.integration_parameters.dt = convert::real(step);
        let mut physics = Physics {
            world,
            bodies: Vec::with_capacity(cell.objects.len()),
            object_colliders: Vec::new(),
            link_bodies: Vec::new(),
            finger_colliders: Vec::new(),
        };
        physics.insert_table(cell)?;
        for (i, o) in cell.objects.iter().enumerate() {
            physics.insert_object(i, o, config)?;
        }
        Ok(physics)
    }

    fn insert_table(&mut self, cell: &Workcell) -> Result<()> {
        let table = self.world.insert_body(RigidBodyBuilder::fixed());
        for (local, shape) in &cell.table.shapes {
            let (s, fix) = convert::shape(shape).ok_or_else(|| Error::CollisionShape {
                owner: cell.table.name.clone(),
                shape: format!("{shape:?}"),
            })?;
            self.world.insert_collider(
                ColliderBuilder::new(s)
                    .position(convert::pose(&(cell.table.pose * local * fix)))
                    .friction(convert::real(super::scene::TABLE_FRICTION))
                    .collision_groups(world_groups())
                    .user_data(USER_TABLE),
                Some(table),
            );
        }
        Ok(())
    }

    /// Object `i`: dynamic (the link with its rolling damping) or fixed, its shapes with the
    /// density that gives its mass.
    fn insert_object(&mut self, i: usize, o: &SceneObject, config: &ExecuteConfig) -> Result<()> {
        let world = &mut self.world;
        let builder = if o.kind.is_dynamic() {
            let rolls = o.kind == ObjectKind::Link;
            RigidBodyBuilder::dynamic()
                .ccd_enabled(true)
                .angular_damping(convert::real(if rolls {
                    config.rolling_damping
                } else {
                    0.0
                }))
        } else {
            RigidBodyBuilder::fixed()
        };
        let body = world.insert_body(builder.pose(convert::pose(&o.pose)));
        let shapes: Vec<_> = o
            .kind
            .shapes()
            .into_iter()
            .map(|(local, shape, friction)| {
                convert::shape(&shape)
                    .map(|(s, fix)| (s, local * fix, friction))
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
        let density = if o.kind.is_dynamic() && volume > 0.0 {
            o.kind.mass() / volume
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
        grasp_link: Option<usize>,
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
            if let (Some((obj, rel)), Some(g)) = (grasped, grasp_link) {
                let p = prev[g].lerp_slerp(&poses[g], t) * rel;
                self.world.bodies[self.bodies[obj]].set_next_kinematic_position(convert::pose(&p));
            }
            self.world.step();
        }
    }

    /// Whether a collider of `finger` is within the grasp tolerance of object `i`.
    fn finger_near(&self, finger: usize, i: usize, config: &ExecuteConfig) -> bool {
        self.finger_colliders
            .iter()
            .filter(|(l, _)| *l == finger)
            .any(|(_, fh)| {
                let fc = &self.world.colliders[*fh];
                self.object_colliders[i].iter().any(|oh| {
                    let oc = &self.world.colliders[*oh];
                    query::distance(fc.position(), fc.shape(), oc.position(), oc.shape())
                        .map(|d| convert::real64(d.distance) <= config.grasp_tolerance)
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
    /// (first step, steps) of each (link, touched) contact pair.
    contacts: BTreeMap<(usize, Touched), (usize, usize)>,
}

impl RunState {
    fn new(cell: &Workcell, poses: &[Isometry3<f64>]) -> RunState {
        let start: Vec<Isometry3<f64>> = cell.objects.iter().map(|o| o.pose).collect();
        RunState {
            max_height: start.iter().map(|p| p.translation.z).collect(),
            start,
            prev: poses.to_vec(),
            grasped: None,
            ever_grasped: Vec::new(),
            grasps: Vec::new(),
            trace: Vec::new(),
            released_at: vec![None; cell.objects.len()],
            locks: Vec::new(),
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

    /// Grasps the first dynamic object both fingers are near, the grasp frame at `ee`.
    fn try_grasp(
        &mut self,
        physics: &mut Physics,
        cell: &Workcell,
        fingers: &[usize],
        ee: &Isometry3<f64>,
        step: usize,
        config: &ExecuteConfig,
    ) {
        for (i, o) in cell.objects.iter().enumerate() {
            if !o.kind.is_dynamic() {
                continue;
            }
            if physics.finger_near(fingers[0], i, config)
                && physics.finger_near(fingers[1], i, config)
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

    /// Magnetic mating: locks each link end that mates a node face (at most two locks per
    /// link, one per node).
    fn mate(&mut self, physics: &mut Physics, cell: &Workcell, config: &ExecuteConfig) {
        for (li, lo) in cell.objects.iter().enumerate() {
            if lo.kind != ObjectKind::Link
                || self.locks.iter().filter(|k| k.link_obj == li).count() >= 2
            {
                continue;
            }
            let lp = physics.object_pose(li);
            for (ni, no) in cell.objects.iter().enumerate() {
                if no.kind != ObjectKind::Node
                    || self
                        .locks
                        .iter()
                        .any(|k| k.link_obj == li && k.node_obj == ni)
                {
                    continue;
                }
                let np = physics.object_pose(ni);
                'found: for male in lo.kind.mates() {
                    let mw = lp * male.frame;
                    for face in no.kind.mates() {
                        let fw = np * face.frame;
                        if let Some(snap) = mate_snap(&mw, &fw, config) {
                            // Link's male frame in the node frame, exactly on the face.
                            let frame1 = face.frame * snap;
                            let joint = FixedJointBuilder::new()
                                .local_frame1(convert::pose(&frame1))
                                .local_frame2(convert::pose(&male.frame))
                                .contacts_enabled(false);
                            physics.world.insert_impulse_joint(
                                physics.bodies[ni],
                                physics.bodies[li],
                                joint,
                            );
                            self.locks.push(Lock {
                                link_obj: li,
                                node_obj: ni,
                            });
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
        self,
        physics: &Physics,
        cell: &Workcell,
        steps: usize,
        config: &ExecuteConfig,
    ) -> ExecutionReport {
        let final_poses: Vec<Isometry3<f64>> = (0..cell.objects.len())
            .map(|i| physics.object_pose(i))
            .collect();
        let (displaced, tipped) = self.knocked(cell, &final_poses, config);
        let contacts: Vec<RobotContact> = self
            .contacts
            .into_iter()
            .map(|((link, other), (first_step, steps))| RobotContact {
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
            ever_grasped: self.ever_grasped,
            grasped: self.grasped.map(|(o, _)| o),
            mated: self
                .locks
                .iter()
                .map(|k| (k.link_obj, k.node_obj))
                .collect(),
            final_poses,
            max_height: self.max_height,
            grasps: self.grasps,
            trace: self.trace,
        }
    }

    /// The dynamic objects displaced and tipped at `final_poses` without having been
    /// handled (grasped, or mated to a grasped link).
    fn knocked(
        &self,
        cell: &Workcell,
        final_poses: &[Isometry3<f64>],
        config: &ExecuteConfig,
    ) -> (Vec<usize>, Vec<usize>) {
        let handled = |i: usize| {
            self.ever_grasped.contains(&i)
                || self
                    .locks
                    .iter()
                    .any(|k| k.node_obj == i && self.ever_grasped.contains(&k.link_obj))
        };
        let mut displaced = Vec::new();
        let mut tipped = Vec::new();
        for (i, o) in cell.objects.iter().enumerate() {
            if !o.kind.is_dynamic() || handled(i) {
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

/// If the male frame `m` mates the female frame `f` (both in the base frame), the male
/// frame's pose in the face frame snapped to the exact mate: flipped about x (normals
/// opposed) and turned by a multiple of 90 degrees about the normal.
fn mate_snap(
    m: &Isometry3<f64>,
    f: &Isometry3<f64>,
    config: &ExecuteConfig,
) -> Option<Isometry3<f64>> {
    let rel = f.inverse() * m;
    if rel.translation.vector.norm() > config.lock_distance {
        return None;
    }
    let zm = rel.rotation * Vector3::z();
    if zm.angle(&-Vector3::z()) > config.lock_angle {
        return None;
    }
    // Twist of the male x axis about the face normal.
    let xm = rel.rotation * Vector3::x();
    let twist = xm.y.atan2(xm.x);
    let quarter = std::f64::consts::FRAC_PI_2;
    let k = (twist / quarter).round();
    if (twist - k * quarter).abs() > config.lock_angle {
        return None;
    }
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    // A flip about x keeps x, so the twist is read before the flip; rotate about the face
    // normal by the snapped angle, then flip.
    let snapped = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k * quarter) * flip;
    Some(Isometry3::from_parts(
        nalgebra::Translation3::identity(),
        snapped,
    ))
}
