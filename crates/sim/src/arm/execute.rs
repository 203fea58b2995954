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
use super::model::Robot;
use super::scene::{ObjectKind, Workcell};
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
    let n = robot.num_links();
    let substeps = config.substeps.max(1);

    // The jaw.
    let fingers: Vec<usize> = (0..n)
        .filter(|&l| robot.link_name(l).contains("finger") && robot.q_indices()[l].is_some())
        .collect();
    let jaw = fingers.first().and_then(|&l| robot.q_indices()[l]);
    let jaw_limits = jaw.map(|k| robot.q_limits().nth(k).expect("q index within dof"));
    let grasp_link = robot
        .link("grasp_link")
        .or(fingers.first().and_then(|&f| robot.parents()[f]));

    // Links fixed to the root (they stand on the table).
    let mut root_fixed = vec![false; n];
    for l in 0..n {
        root_fixed[l] = match robot.parents()[l] {
            None => true,
            Some(p) => root_fixed[p] && !robot.joint_kinds()[l].is_movable(),
        };
    }

    let mut world = PhysicsWorld::new();
    world.gravity = convert::vector(&Vector3::new(0.0, 0.0, -9.81));
    world.integration_parameters.dt = convert::real(dt / substeps as f64);
    let world_groups = InteractionGroups::new(WORLD, ROBOT | WORLD, InteractionTestMode::And);
    let robot_groups = InteractionGroups::new(ROBOT, WORLD, InteractionTestMode::And);

    // Table.
    let table = world.insert_body(RigidBodyBuilder::fixed());
    for (local, shape) in &cell.table.shapes {
        let (s, fix) = convert::shape(shape).ok_or_else(|| Error::CollisionShape {
            owner: cell.table.name.clone(),
            shape: format!("{shape:?}"),
        })?;
        world.insert_collider(
            ColliderBuilder::new(s)
                .position(convert::pose(&(cell.table.pose * local * fix)))
                .friction(convert::real(super::scene::TABLE_FRICTION))
                .collision_groups(world_groups)
                .user_data(USER_TABLE),
            Some(table),
        );
    }

    // Objects.
    let mut bodies: Vec<RigidBodyHandle> = Vec::with_capacity(cell.objects.len());
    let mut object_colliders: Vec<Vec<ColliderHandle>> = Vec::new();
    for (i, o) in cell.objects.iter().enumerate() {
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
                        .collision_groups(world_groups)
                        .user_data(USER_OBJECT | i as u128),
                    Some(body),
                ),
            );
        }
        bodies.push(body);
        object_colliders.push(handles);
    }

    // Trajectory poses.
    let mut jaw_value = jaw.map(|k| q[k]).unwrap_or(0.0);
    let mut row = q[..dof.min(q.len())].to_vec();
    let mut poses = vec![Isometry3::identity(); n];
    if steps > 0 {
        if let Some(k) = jaw {
            row[k] = jaw_value;
        }
        fk_unchecked(robot, &row, &mut poses);
    }

    // Robot links.
    let mut link_bodies: Vec<Option<RigidBodyHandle>> = vec![None; n];
    let mut finger_colliders: Vec<(usize, ColliderHandle)> = Vec::new();
    for l in 0..n {
        let cs = robot.link_collisions(l);
        if cs.is_empty() {
            continue;
        }
        let body = world.insert_body(
            RigidBodyBuilder::kinematic_position_based().pose(convert::pose(&poses[l])),
        );
        for c in cs {
            let (s, fix) = convert::shape(&c.shape).ok_or_else(|| Error::CollisionShape {
                owner: robot.link_name(l).to_string(),
                shape: format!("{:?}", c.shape),
            })?;
            let h = world.insert_collider(
                ColliderBuilder::new(s)
                    .position(convert::pose(&(c.origin * fix)))
                    .friction(1.0)
                    .collision_groups(robot_groups)
                    .active_collision_types(
                        ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
                    )
                    .user_data(USER_LINK | l as u128),
                Some(body),
            );
            if fingers.contains(&l) {
                finger_colliders.push((l, h));
            }
        }
        link_bodies[l] = Some(body);
    }

    let start: Vec<Isometry3<f64>> = cell.objects.iter().map(|o| o.pose).collect();
    let mut max_height: Vec<f64> = start.iter().map(|p| p.translation.z).collect();
    let mut grasped: Option<(usize, Isometry3<f64>)> = None;
    let mut ever_grasped: Vec<usize> = Vec::new();
    let mut grasps: Vec<GraspRecord> = Vec::new();
    let mut trace: Vec<Vec<Isometry3<f64>>> = Vec::new();
    let mut released_at: Vec<Option<usize>> = vec![None; cell.objects.len()];
    let mut locks: Vec<Lock> = Vec::new();
    let mut contacts: BTreeMap<(usize, Touched), (usize, usize)> = BTreeMap::new();
    let mut prev = poses.clone();

    for step in 0..steps {
        let cmd = gripper[step];
        row.copy_from_slice(&q[step * dof..(step + 1) * dof]);
        // Jaw motion.
        if let (Some(k), Some(lim)) = (jaw, jaw_limits) {
            let v = lim.velocity.max(0.0) * dt;
            jaw_value = match cmd {
                Gripper::Open => (jaw_value + v).min(lim.upper),
                Gripper::Close if grasped.is_some() => jaw_value,
                Gripper::Close => (jaw_value - v).max(lim.lower),
            };
            row[k] = jaw_value;
        }
        if cmd == Gripper::Open {
            if let Some((obj, _)) = grasped.take() {
                world.bodies[bodies[obj]].set_body_type(RigidBodyType::Dynamic, true);
                released_at[obj] = Some(step);
                if let Some(g) = grasps.last_mut() {
                    g.released = Some(step);
                }
            }
        }
        fk_unchecked(robot, &row, &mut poses);
        for sub in 1..=substeps {
            let t = sub as f64 / substeps as f64;
            for l in 0..n {
                if let Some(b) = link_bodies[l] {
                    let p = prev[l].lerp_slerp(&poses[l], t);
                    world.bodies[b].set_next_kinematic_position(convert::pose(&p));
                }
            }
            if let (Some((obj, rel)), Some(g)) = (grasped, grasp_link) {
                let p = prev[g].lerp_slerp(&poses[g], t) * rel;
                world.bodies[bodies[obj]].set_next_kinematic_position(convert::pose(&p));
            }
            world.step();
        }
        prev.copy_from_slice(&poses);

        let object_pose =
            |world: &PhysicsWorld, i: usize| convert::isometry(world.bodies[bodies[i]].position());
        for (i, h) in max_height.iter_mut().enumerate() {
            *h = h.max(object_pose(&world, i).translation.z);
        }

        // Grasp.
        if cmd == Gripper::Close && grasped.is_none() && fingers.len() >= 2 {
            if let Some(g) = grasp_link {
                for (i, o) in cell.objects.iter().enumerate() {
                    if !o.kind.is_dynamic() {
                        continue;
                    }
                    let near = |finger: usize| {
                        finger_colliders
                            .iter()
                            .filter(|(l, _)| *l == finger)
                            .any(|(_, fh)| {
                                let fc = &world.colliders[*fh];
                                object_colliders[i].iter().any(|oh| {
                                    let oc = &world.colliders[*oh];
                                    query::distance(
                                        fc.position(),
                                        fc.shape(),
                                        oc.position(),
                                        oc.shape(),
                                    )
                                    .map(|d| convert::real64(d.distance) <= config.grasp_tolerance)
                                    .unwrap_or(false)
                                })
                            })
                    };
                    if near(fingers[0]) && near(fingers[1]) {
                        let rel = poses[g].inverse() * object_pose(&world, i);
                        world.bodies[bodies[i]]
                            .set_body_type(RigidBodyType::KinematicPositionBased, true);
                        grasped = Some((i, rel));
                        grasps.push(GraspRecord {
                            step,
                            object: i,
                            in_hand: rel,
                            released: None,
                        });
                        if !ever_grasped.contains(&i) {
                            ever_grasped.push(i);
                        }
                        break;
                    }
                }
            }
        }

        // Magnetic mating.
        for (li, lo) in cell.objects.iter().enumerate() {
            if lo.kind != ObjectKind::Link || locks.iter().filter(|k| k.link_obj == li).count() >= 2
            {
                continue;
            }
            let lp = object_pose(&world, li);
            for (ni, no) in cell.objects.iter().enumerate() {
                if no.kind != ObjectKind::Node
                    || locks.iter().any(|k| k.link_obj == li && k.node_obj == ni)
                {
                    continue;
                }
                let np = object_pose(&world, ni);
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
                            world.insert_impulse_joint(bodies[ni], bodies[li], joint);
                            locks.push(Lock {
                                link_obj: li,
                                node_obj: ni,
                            });
                            break 'found;
                        }
                    }
                }
            }
        }

        if config.trace {
            trace.push(
                (0..cell.objects.len())
                    .map(|i| object_pose(&world, i))
                    .collect(),
            );
        }

        // Contacts.
        let grasped_obj = grasped.map(|(o, _)| o);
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
            let u1 = world.colliders[pair.collider1].user_data;
            let u2 = world.colliders[pair.collider2].user_data;
            let (link, other) = match (u1 >> 64, u2 >> 64) {
                (2, 0) | (2, 1) => (u1, u2),
                (0, 2) | (1, 2) => (u2, u1),
                _ => continue,
            };
            let link = (link & u64::MAX as u128) as usize;
            let other = if other >> 64 == 1 {
                Touched::Object((other & u64::MAX as u128) as usize)
            } else {
                Touched::Table
            };
            if let Touched::Object(o) = other {
                if grasped_obj == Some(o) {
                    continue;
                }
                let recent = released_at[o].is_some_and(|s| step < s + config.release_grace_steps);
                if fingers.contains(&link) && (cmd == Gripper::Close || recent) {
                    continue;
                }
            } else if root_fixed[link] {
                continue;
            }
            let e = contacts.entry((link, other)).or_insert((step, 0));
            e.1 += 1;
        }
    }

    // Report.
    let final_poses: Vec<Isometry3<f64>> = (0..cell.objects.len())
        .map(|i| convert::isometry(world.bodies[bodies[i]].position()))
        .collect();
    let handled = |i: usize| {
        ever_grasped.contains(&i)
            || locks
                .iter()
                .any(|k| k.node_obj == i && ever_grasped.contains(&k.link_obj))
    };
    let mut displaced = Vec::new();
    let mut tipped = Vec::new();
    for (i, o) in cell.objects.iter().enumerate() {
        if !o.kind.is_dynamic() || handled(i) {
            continue;
        }
        let moved = (final_poses[i].translation.vector - start[i].translation.vector).norm();
        if moved > config.displacement_threshold {
            displaced.push(i);
        }
        let up0 = start[i].rotation * Vector3::z();
        let up1 = final_poses[i].rotation * Vector3::z();
        if up0.angle(&up1) > config.tip_threshold {
            tipped.push(i);
        }
    }
    let contacts: Vec<RobotContact> = contacts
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
    Ok(ExecutionReport {
        steps,
        contacts,
        contact_links,
        displaced,
        tipped,
        ever_grasped,
        grasped: grasped.map(|(o, _)| o),
        mated: locks.iter().map(|k| (k.link_obj, k.node_obj)).collect(),
        final_poses,
        max_height,
        grasps,
        trace,
    })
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
