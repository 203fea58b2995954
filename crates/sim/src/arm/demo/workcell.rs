//! The workcells: a table, the magnetic beam kit's link and node, a sander and a vise, with
//! their poses in the robot's base frame (metres, radians).
//!
//! Sizes, masses and friction of the link and the node are those of
//! `shared/docs/robots.md`; the sander and the vise have no public geometry, so we chose
//! sizes near the ones that document suggests:
//!
//! | object | geometry (object frame at its centre, z up) | mass | friction |
//! |---|---|---|---|
//! | table | box 1.2 x 1.0 x 0.04, top at z = [`TABLE_TOP`] | static | 0.6 |
//! | link (beam) | box 0.035 x 0.244 x 0.035 along y, end discs r 0.028, 6.35 mm thick, outer faces at y = +-0.122 | 0.2 | 0.7 (end faces 1.7) |
//! | node | cube 0.056 | 0.1 | 0.5 |
//! | sander | body box 0.15 x 0.10 x 0.10, vertical handle cylinder r 0.03, 0.10 long on top | 1.0 | 0.6 |
//! | vise | box 0.20 x 0.15 x 0.12 (bolted to the table: static) | static | 0.6 |
//!
//! Mates ([`Mate`]): the link's two male ends at `(0, +-0.122, 0)` with outward normals
//! `+-y`; the node's six female faces at `+-0.028` along each axis. Resting on the table an
//! object's centre is at `TABLE_TOP + rest height` ([`ObjectKind::rest_height`]): 0.028 for
//! the link (it lies on its discs) and the node, 0.05 for the sander, 0.06 for the vise.
//!
//! Random placements ([`Workcell::random`]): each object at a uniform `(x, y, yaw)` within its
//! [`Placement`] ranges, resting on the table; a draw whose objects' footprints (discs of
//! the objects' horizontal bounding radius plus [`CLEARANCE`]) overlap is thrown away whole and
//! the next attempt drawn from `rng::stream(seed, SCENE_STREAM, attempt, 0)`.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use skillplan_core::rng;

use crate::arm::collision::{Obstacle, StaticScene};
use crate::arm::execute::{
    ExecuteConfig, ExecutionReport, Gripper, Hand, Stage, StageObject, execute_stage,
};
use crate::arm::model::{Robot, Shape};
use crate::arm::spec::MateFrame;
use crate::arm::world::{MAX_ATTEMPTS, SCENE_STREAM};
use crate::error::{Error, Result};

/// Height of the table top in the robot's base frame (the robot stands on the table).
pub const TABLE_TOP: f64 = 0.0;
/// Table size (x, y, thickness).
pub const TABLE_SIZE: [f64; 3] = [1.2, 1.0, 0.04];
/// Centre of the table top in the base frame (x, y): in front of the robot.
pub const TABLE_CENTRE: [f64; 2] = [0.35, 0.0];
/// Friction of the table.
pub const TABLE_FRICTION: f64 = 0.6;

/// Link (beam) box: 0.035 x 0.244 x 0.035, along y.
pub const LINK_SIZE: [f64; 3] = [0.035, 0.244, 0.035];
/// Radius of the link's end discs.
pub const LINK_DISC_RADIUS: f64 = 0.028;
/// Thickness of the link's end discs.
pub const LINK_DISC_THICKNESS: f64 = 0.00635;
/// Distance of the link's male end faces from its centre (along y).
pub const LINK_END: f64 = 0.122;
/// Mass of the link.
pub const LINK_MASS: f64 = 0.2;
/// Friction of the link's beam.
pub const LINK_FRICTION: f64 = 0.7;
/// Friction of the link's end faces (discs).
pub const LINK_END_FRICTION: f64 = 1.7;
/// Node cube edge.
pub const NODE_SIZE: f64 = 0.056;
/// Mass of the node.
pub const NODE_MASS: f64 = 0.1;
/// Friction of the node.
pub const NODE_FRICTION: f64 = 0.5;
/// Sander body (x, y, z).
pub const SANDER_BODY: [f64; 3] = [0.15, 0.10, 0.10];
/// Sander handle: radius and length (vertical, on top of the body).
pub const SANDER_HANDLE: [f64; 2] = [0.03, 0.10];
/// Mass of the sander.
pub const SANDER_MASS: f64 = 1.0;
/// Friction of the sander.
pub const SANDER_FRICTION: f64 = 0.6;
/// Vise (x, y, z).
pub const VISE_SIZE: [f64; 3] = [0.20, 0.15, 0.12];
/// Friction of the vise.
pub const VISE_FRICTION: f64 = 0.6;
/// Gap kept between the footprints of randomly placed objects.
pub const CLEARANCE: f64 = 0.02;

/// What an object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectKind {
    /// The magnetic kit's beam.
    Link,
    /// The magnetic kit's cube.
    Node,
    /// The workshop's sander (body and handle).
    Sander,
    /// The workshop's vise (static).
    Vise,
}

impl ObjectKind {
    /// Every kind.
    pub const ALL: [ObjectKind; 4] = [
        ObjectKind::Link,
        ObjectKind::Node,
        ObjectKind::Sander,
        ObjectKind::Vise,
    ];

    /// Its lower-case name (`link`, `node`, `sander`, `vise`), as files and Python use it.
    pub fn name(self) -> &'static str {
        match self {
            ObjectKind::Link => "link",
            ObjectKind::Node => "node",
            ObjectKind::Sander => "sander",
            ObjectKind::Vise => "vise",
        }
    }

    /// The kind of that name ([`ObjectKind::name`]).
    pub fn from_name(name: &str) -> Option<ObjectKind> {
        ObjectKind::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Height of the centre above the table top when resting upright.
    pub fn rest_height(self) -> f64 {
        match self {
            ObjectKind::Link => LINK_DISC_RADIUS,
            ObjectKind::Node => 0.5 * NODE_SIZE,
            ObjectKind::Sander => 0.5 * SANDER_BODY[2],
            ObjectKind::Vise => 0.5 * VISE_SIZE[2],
        }
    }

    /// Radius of the object's footprint about its centre (horizontal bounding radius).
    pub fn footprint_radius(self) -> f64 {
        match self {
            ObjectKind::Link => LINK_END.hypot(LINK_DISC_RADIUS),
            ObjectKind::Node => 0.5 * NODE_SIZE * std::f64::consts::SQRT_2,
            ObjectKind::Sander => 0.5 * SANDER_BODY[0].hypot(SANDER_BODY[1]),
            ObjectKind::Vise => 0.5 * VISE_SIZE[0].hypot(VISE_SIZE[1]),
        }
    }

    /// Whether the object moves (dynamic in the physics world); the vise is bolted down.
    pub fn is_dynamic(self) -> bool {
        !matches!(self, ObjectKind::Vise)
    }

    /// Shapes in the object's frame, each with its friction.
    pub fn shapes(self) -> Vec<(Isometry3<f64>, Shape, f64)> {
        let half = |s: [f64; 3]| Vector3::new(0.5 * s[0], 0.5 * s[1], 0.5 * s[2]);
        match self {
            ObjectKind::Link => {
                let disc = |sign: f64| {
                    (
                        Isometry3::from_parts(
                            Translation3::new(
                                0.0,
                                sign * (LINK_END - 0.5 * LINK_DISC_THICKNESS),
                                0.0,
                            ),
                            UnitQuaternion::from_axis_angle(
                                &Vector3::x_axis(),
                                std::f64::consts::FRAC_PI_2,
                            ),
                        ),
                        Shape::Cylinder {
                            radius: LINK_DISC_RADIUS,
                            length: LINK_DISC_THICKNESS,
                        },
                        LINK_END_FRICTION,
                    )
                };
                vec![
                    (
                        Isometry3::identity(),
                        Shape::Box {
                            half_extents: half(LINK_SIZE),
                        },
                        LINK_FRICTION,
                    ),
                    disc(1.0),
                    disc(-1.0),
                ]
            }
            ObjectKind::Node => vec![(
                Isometry3::identity(),
                Shape::Box {
                    half_extents: Vector3::repeat(0.5 * NODE_SIZE),
                },
                NODE_FRICTION,
            )],
            ObjectKind::Sander => vec![
                (
                    Isometry3::identity(),
                    Shape::Box {
                        half_extents: half(SANDER_BODY),
                    },
                    SANDER_FRICTION,
                ),
                (
                    Isometry3::translation(0.0, 0.0, 0.5 * SANDER_BODY[2] + 0.5 * SANDER_HANDLE[1]),
                    Shape::Cylinder {
                        radius: SANDER_HANDLE[0],
                        length: SANDER_HANDLE[1],
                    },
                    SANDER_FRICTION,
                ),
            ],
            ObjectKind::Vise => vec![(
                Isometry3::identity(),
                Shape::Box {
                    half_extents: half(VISE_SIZE),
                },
                VISE_FRICTION,
            )],
        }
    }

    /// Mass (0 for the static vise).
    pub fn mass(self) -> f64 {
        match self {
            ObjectKind::Link => LINK_MASS,
            ObjectKind::Node => NODE_MASS,
            ObjectKind::Sander => SANDER_MASS,
            ObjectKind::Vise => 0.0,
        }
    }

    /// The mating frames in the object's frame (origin on the mating face, z along the
    /// face's outward normal): the link's two male ends, the node's six female faces; none
    /// for the sander and the vise.
    pub fn mates(self) -> Vec<Mate> {
        let frame = |p: Vector3<f64>, n: Vector3<f64>| {
            let rot = UnitQuaternion::rotation_between(&Vector3::z(), &n).unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            });
            Isometry3::from_parts(Translation3::from(p), rot)
        };
        match self {
            ObjectKind::Link => [1.0, -1.0]
                .iter()
                .map(|&s| Mate {
                    male: true,
                    frame: frame(
                        Vector3::new(0.0, s * LINK_END, 0.0),
                        Vector3::new(0.0, s, 0.0),
                    ),
                })
                .collect(),
            ObjectKind::Node => {
                let h = 0.5 * NODE_SIZE;
                (0..6)
                    .map(|k| {
                        let mut n = Vector3::zeros();
                        n[k / 2] = if k % 2 == 0 { 1.0 } else { -1.0 };
                        Mate {
                            male: false,
                            frame: frame(n * h, n),
                        }
                    })
                    .collect()
            }
            ObjectKind::Sander | ObjectKind::Vise => Vec::new(),
        }
    }
}

/// A mating face of an object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mate {
    /// A link's male end (true) or a node's female face (false).
    pub male: bool,
    /// The face's frame in the object's frame: origin at the face centre, z out of the face.
    pub frame: Isometry3<f64>,
}

/// An object of the workcell at a pose.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Name for reports (`"link"`, `"node"`, `"node2"`, ...).
    pub name: String,
    /// What it is.
    pub kind: ObjectKind,
    /// Its frame (centre) in the base frame.
    pub pose: Isometry3<f64>,
}

impl SceneObject {
    /// An object resting upright on the table at `(x, y)` turned by `yaw` about z.
    pub fn resting(name: impl Into<String>, kind: ObjectKind, x: f64, y: f64, yaw: f64) -> Self {
        SceneObject {
            name: name.into(),
            kind,
            pose: Isometry3::from_parts(
                Translation3::new(x, y, TABLE_TOP + kind.rest_height()),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            ),
        }
    }

    /// The object as a static obstacle (for collision checking).
    pub fn obstacle(&self) -> Obstacle {
        Obstacle {
            name: self.name.clone(),
            pose: self.pose,
            shapes: self
                .kind
                .shapes()
                .into_iter()
                .map(|(p, s, _)| (p, s))
                .collect(),
        }
    }
}

/// Ranges of a random placement: uniform `x`, `y` (base frame) and `yaw`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Range of x.
    pub x: (f64, f64),
    /// Range of y.
    pub y: (f64, f64),
    /// Range of the rotation about z.
    pub yaw: (f64, f64),
}

/// A table and objects on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Workcell {
    /// The table (a static box with its top at [`TABLE_TOP`]).
    pub table: Obstacle,
    /// The objects.
    pub objects: Vec<SceneObject>,
}

/// The table as an obstacle.
pub fn table() -> Obstacle {
    Obstacle::new(
        "table",
        Shape::Box {
            half_extents: Vector3::new(
                0.5 * TABLE_SIZE[0],
                0.5 * TABLE_SIZE[1],
                0.5 * TABLE_SIZE[2],
            ),
        },
        Isometry3::translation(
            TABLE_CENTRE[0],
            TABLE_CENTRE[1],
            TABLE_TOP - 0.5 * TABLE_SIZE[2],
        ),
    )
}

impl Workcell {
    /// A table with these objects.
    pub fn new(objects: Vec<SceneObject>) -> Workcell {
        Workcell {
            table: table(),
            objects,
        }
    }

    /// The assembly cell: a link lying at `link` and a node standing at `node` (each
    /// `(x, y, yaw)` on the table).
    pub fn assembly(link: [f64; 3], node: [f64; 3]) -> Workcell {
        Workcell::new(vec![
            SceneObject::resting("link", ObjectKind::Link, link[0], link[1], link[2]),
            SceneObject::resting("node", ObjectKind::Node, node[0], node[1], node[2]),
        ])
    }

    /// The workshop cell: a sander at `sander` beside a vise at `vise` (`(x, y, yaw)`).
    pub fn workshop(sander: [f64; 3], vise: [f64; 3]) -> Workcell {
        Workcell::new(vec![
            SceneObject::resting(
                "sander",
                ObjectKind::Sander,
                sander[0],
                sander[1],
                sander[2],
            ),
            SceneObject::resting("vise", ObjectKind::Vise, vise[0], vise[1], vise[2]),
        ])
    }

    /// Objects of the given kinds (named by kind, numbered from the second of a kind on) at
    /// random non-overlapping placements (module doc). Errors: [`Error::Placement`] when
    /// [`MAX_ATTEMPTS`] draws all overlap.
    pub fn random(seed: u64, objects: &[(ObjectKind, Placement)]) -> Result<Workcell> {
        let names = names(objects.iter().map(|(k, _)| *k));
        for attempt in 0..MAX_ATTEMPTS {
            let mut r = rng::stream(seed, SCENE_STREAM, attempt, 0);
            let mut placed: Vec<SceneObject> = Vec::with_capacity(objects.len());
            let mut ok = true;
            for ((kind, p), name) in objects.iter().zip(&names) {
                let x = uniform(&mut r, p.x);
                let y = uniform(&mut r, p.y);
                let yaw = uniform(&mut r, p.yaw);
                let o = SceneObject::resting(name.clone(), *kind, x, y, yaw);
                if placed.iter().any(|q| overlap(q, &o)) {
                    ok = false;
                    break;
                }
                placed.push(o);
            }
            if ok {
                return Ok(Workcell::new(placed));
            }
        }
        Err(Error::Placement {
            objects: names,
            attempts: MAX_ATTEMPTS,
        })
    }

    /// A random assembly cell: link and node anywhere in `x` 0.3..0.6, `y` -0.3..0.3, any yaw.
    pub fn random_assembly(seed: u64) -> Result<Workcell> {
        let p = Placement {
            x: (0.3, 0.6),
            y: (-0.3, 0.3),
            yaw: (-std::f64::consts::PI, std::f64::consts::PI),
        };
        Workcell::random(seed, &[(ObjectKind::Link, p), (ObjectKind::Node, p)])
    }

    /// A random workshop cell: the sander in `x` 0.35..0.55, `y` -0.3..0, the vise in `x`
    /// 0.35..0.55, `y` 0.1..0.35, yaw within +-0.5.
    pub fn random_workshop(seed: u64) -> Result<Workcell> {
        Workcell::random(
            seed,
            &[
                (
                    ObjectKind::Sander,
                    Placement {
                        x: (0.35, 0.55),
                        y: (-0.3, 0.0),
                        yaw: (-0.5, 0.5),
                    },
                ),
                (
                    ObjectKind::Vise,
                    Placement {
                        x: (0.35, 0.55),
                        y: (0.1, 0.35),
                        yaw: (-0.5, 0.5),
                    },
                ),
            ],
        )
    }

    /// Index of the first object with this name.
    pub fn object(&self, name: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.name == name)
    }

    /// The table and every object except those in `skip` (e.g. a grasped one) as a static
    /// scene for collision checking. Obstacle 0 is the table; then the objects in order.
    pub fn static_scene_without(&self, skip: &[usize]) -> Result<StaticScene> {
        let mut obstacles = vec![self.table.clone()];
        obstacles.extend(
            self.objects
                .iter()
                .enumerate()
                .filter(|(i, _)| !skip.contains(i))
                .map(|(_, o)| o.obstacle()),
        );
        StaticScene::new(obstacles)
    }

    /// The table and all objects as a static scene (obstacle 0 the table, then object `i`
    /// as obstacle `i + 1`).
    pub fn static_scene(&self) -> Result<StaticScene> {
        self.static_scene_without(&[])
    }

    /// The mating frames of object `i` in the base frame.
    pub fn mate_frames(&self, i: usize) -> Vec<(bool, Isometry3<f64>)> {
        let o = &self.objects[i];
        o.kind
            .mates()
            .into_iter()
            .map(|m| (m.male, o.pose * m.frame))
            .collect()
    }
}

fn names(kinds: impl Iterator<Item = ObjectKind>) -> Vec<String> {
    let mut seen: Vec<ObjectKind> = Vec::new();
    kinds
        .map(|k| {
            let n = seen.iter().filter(|&&s| s == k).count();
            seen.push(k);
            let base = match k {
                ObjectKind::Link => "link",
                ObjectKind::Node => "node",
                ObjectKind::Sander => "sander",
                ObjectKind::Vise => "vise",
            };
            if n == 0 {
                base.to_string()
            } else {
                format!("{base}{}", n + 1)
            }
        })
        .collect()
}

fn uniform(r: &mut impl Rng, (lo, hi): (f64, f64)) -> f64 {
    if hi > lo { r.random_range(lo..hi) } else { lo }
}

fn overlap(a: &SceneObject, b: &SceneObject) -> bool {
    let pa = Point3::from(a.pose.translation.vector);
    let pb = Point3::from(b.pose.translation.vector);
    let d = (pa.xy() - pb.xy()).norm();
    d < a.kind.footprint_radius() + b.kind.footprint_radius() + CLEARANCE
}

impl Hand {
    /// The built-in robots' gripper: the links named `*finger*` on a movable joint, the
    /// joint of the first of them opening to its upper limit, the grasp frame `grasp_link`
    /// (else the first finger's parent).
    pub fn by_names(robot: &Robot, grasp_tolerance: f64) -> Hand {
        let fingers: Vec<usize> = (0..robot.num_links())
            .filter(|&l| robot.link_name(l).contains("finger") && robot.q_indices()[l].is_some())
            .collect();
        let jaw = fingers
            .first()
            .and_then(|&l| robot.q_indices()[l])
            .map(|k| {
                let lim = robot.q_limits().nth(k).expect("q index within dof");
                (k, lim.upper, lim.lower)
            })
            .into_iter()
            .collect();
        let grasp_frame = robot
            .link("grasp_link")
            .or(fingers.first().and_then(|&f| robot.parents()[f]))
            .unwrap_or(0);
        Hand {
            fingers,
            jaw,
            grasp_frame,
            grasp_tolerance,
        }
    }
}

/// How a built-in [`Workcell`] becomes a [`Stage`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorkcellRules {
    /// A link end within this distance (m) of a node face locks...
    pub lock_distance: f64,
    /// ... with normals opposed within this angle and its twist within this angle of a
    /// quarter turn (rad).
    pub lock_angle: f64,
    /// The link's angular damping (1/s; [`StageObject::angular_damping`]).
    pub rolling_damping: f64,
}

impl Default for WorkcellRules {
    fn default() -> Self {
        WorkcellRules {
            lock_distance: 0.005,
            lock_angle: 0.05,
            rolling_damping: 50.0,
        }
    }
}

impl Stage {
    /// The stage of a built-in workcell: the vise fixed, the link rolling-damped, the link's
    /// ends locking to the node's faces by `rules`.
    pub fn of_workcell(cell: &Workcell, rules: &WorkcellRules) -> Stage {
        let objects = cell
            .objects
            .iter()
            .map(|o| StageObject {
                name: o.name.clone(),
                pose: o.pose,
                shapes: o.kind.shapes(),
                mass: o.kind.mass(),
                fixed: !o.kind.is_dynamic(),
                angular_damping: if o.kind == ObjectKind::Link {
                    rules.rolling_damping
                } else {
                    0.0
                },
                mates: o
                    .kind
                    .mates()
                    .into_iter()
                    .enumerate()
                    .map(|(i, m)| MateFrame {
                        name: format!("{i}"),
                        male: m.male,
                        frame: m.frame,
                        twist: 4,
                        distance: rules.lock_distance,
                        angle: rules.lock_angle,
                    })
                    .collect(),
            })
            .collect();
        Stage {
            table: cell.table.clone(),
            table_friction: TABLE_FRICTION,
            objects,
        }
    }
}

/// Runs a trajectory in a built-in workcell ([`Stage::of_workcell`] with the default
/// rules, [`Hand::by_names`] with a 2 mm grasp tolerance); see [`execute_stage`].
pub fn execute(
    robot: &Robot,
    cell: &Workcell,
    q: &[f64],
    gripper: &[Gripper],
    dt: f64,
    config: &ExecuteConfig,
) -> Result<ExecutionReport> {
    let stage = Stage::of_workcell(cell, &WorkcellRules::default());
    execute_stage(
        robot,
        &stage,
        Hand::by_names(robot, 0.002),
        q,
        gripper,
        dt,
        config,
    )
}
