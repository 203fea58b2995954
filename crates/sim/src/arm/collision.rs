//! Collision checking of a robot configuration against a static scene and against itself
//! (parry3d).
//!
//! - [`RobotCollider`]: the robot's collision geometry as parry shapes, built once from the
//!   model ([`Robot::collisions`]: boxes, spheres, capsules, cylinders; meshes as the convex
//!   hull of their vertices) with the list of link pairs to test for self-collision.
//!   Immutable, `Send + Sync`: share one across threads.
//! - [`StaticScene`]: named static obstacles (each one or more shapes in its own frame, at a
//!   pose), their parry shapes and bounding boxes built once.
//! - Queries take the link poses of one configuration ([`super::fk`] output, base frame):
//!   [`RobotCollider::in_collision`] (early exit), [`RobotCollider::in_scene_collision`],
//!   [`RobotCollider::in_self_collision`], [`RobotCollider::colliding_pairs`] and
//!   [`RobotCollider::min_distance`] (signed: negative is the penetration depth).
//!
//! Every query places the robot's shapes once (f64 pose to f32 through [`super::convert`]),
//! then runs a broad phase and calls the narrow test (`parry3d::query::intersection_test`,
//! `closest_points`, `contact`) only for the pairs it leaves. The collision tests skip a pair
//! whose padded bounding spheres are apart, then one whose padded boxes (each shape's own
//! box, turned with it) have a separating axis; the distances skip a pair whose axis-aligned
//! boxes are farther apart than the best distance so far. Touching counts as colliding. The
//! filters skip only pairs that are apart, so they change no right answer of the exact test.
//! A pair with a cylinder skips the turned boxes' test and takes the axis-aligned boxes'
//! instead: parry's `intersection_test` calls some cylinders intersecting a box that is
//! apart from them (a gripper finger 9 mm from the workshop sander's cap, by parry's own
//! `distance`; `parry_calls_a_cylinder_near_a_box_intersecting`), and the turned boxes would
//! overrule those answers, and so the plans. The planner keeps parry's answers for now (the
//! README's "What it does not do").
//!
//! Self-collision pairs. Two links are never tested against each other when
//! - one is the other's nearest ancestor that has collision geometry (adjacent links; frames
//!   without geometry in between, such as `flange` or `tool0`, are skipped),
//! - they are rigidly connected (only fixed joints between them),
//! - they are driven by the same `q` entry (a gripper's mimic fingers),
//! - they collide in every one of [`ALWAYS_SAMPLES`] seeded random configurations (shapes that
//!   overlap by construction, e.g. the spheres around a WAM's shoulder joints; this is the
//!   "always in collision" rule of MoveIt's setup assistant),
//! - or they are on the caller's allow-list ([`RobotCollider::with_allowed`]).
//!
//! Scene pairs. Links that never move (the root and everything fixed to it) are not tested
//! against the scene: the robot's base stands on the table, and its contact there is no
//! planning question.

use std::cell::{Cell, OnceCell};

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::query::{self, ClosestPoints};
use parry3d::shape::SharedShape;
use rand::Rng;
use skillplan_core::rng;

use super::convert;
use super::kinematics::fk_unchecked;
use super::model::{Robot, Shape};
use crate::error::{Error, Result};

/// Random configurations sampled to find link pairs that are in collision in all of them.
pub const ALWAYS_SAMPLES: usize = 256;

/// Second word of the random stream of those samples
/// (`rng::stream(0, ALLOW_STREAM, 0, 0)`).
pub const ALLOW_STREAM: u64 = (1 << 63) + 0x4143;

/// What a robot link is near or touching.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Body {
    /// Another link of the robot (self-collision).
    Link(usize),
    /// An obstacle of the scene (index into [`StaticScene::obstacles`]).
    Obstacle(usize),
}

/// The closest (or deepest) pair of a distance query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPair {
    /// The robot link.
    pub link: usize,
    /// What it is closest to.
    pub other: Body,
    /// The closest points (base frame): on the link, then on the other body. When they
    /// penetrate, the deepest points of the contact.
    pub points: [Point3<f64>; 2],
}

/// A static obstacle: one or more shapes in the obstacle's frame, at a pose in the base frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// A name for reports.
    pub name: String,
    /// The obstacle's frame in the robot's base frame.
    pub pose: Isometry3<f64>,
    /// Its shapes, each with its pose in the obstacle's frame.
    pub shapes: Vec<(Isometry3<f64>, Shape)>,
}

impl Obstacle {
    /// An obstacle of one shape centred on its frame.
    pub fn new(name: impl Into<String>, shape: Shape, pose: Isometry3<f64>) -> Obstacle {
        Obstacle {
            name: name.into(),
            pose,
            shapes: vec![(Isometry3::identity(), shape)],
        }
    }
}

#[derive(Clone)]
struct Part {
    obstacle: usize,
    pose: Pose,
    shape: SharedShape,
    aabb: Aabb,
    /// `aabb`'s corners in f64, for the spheres' test.
    bounds: (Point3<f64>, Point3<f64>),
    obb: Obb,
    /// Whether the shape is a cylinder (see [`Element::cylinder`]).
    cylinder: bool,
}

/// Static obstacles with their parry shapes and bounding boxes (built once; immutable).
#[derive(Clone)]
pub struct StaticScene {
    obstacles: Vec<Obstacle>,
    parts: Vec<Part>,
}

impl std::fmt::Debug for StaticScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StaticScene")
            .field("obstacles", &self.obstacles)
            .field("parts", &self.parts.len())
            .finish()
    }
}

impl StaticScene {
    /// Builds the parry shapes of the obstacles. Errors: [`Error::CollisionShape`] for a
    /// degenerate shape.
    pub fn new(obstacles: Vec<Obstacle>) -> Result<StaticScene> {
        let mut parts = Vec::new();
        for (i, o) in obstacles.iter().enumerate() {
            for (local, s) in &o.shapes {
                let (shape, fix) = convert::shape(s).ok_or_else(|| Error::CollisionShape {
                    owner: o.name.clone(),
                    shape: format!("{s:?}"),
                })?;
                let at = o.pose * local * fix;
                let pose = convert::pose(&at);
                let aabb = shape.compute_aabb(&pose);
                let obb = Obb::placed(&Isometry3::identity(), &padded_box(&shape, &at));
                parts.push(Part {
                    obstacle: i,
                    pose,
                    cylinder: shape.as_cylinder().is_some(),
                    shape,
                    obb,
                    bounds: bounds(&aabb),
                    aabb,
                });
            }
        }
        Ok(StaticScene { obstacles, parts })
    }

    /// An empty scene (self-collision only).
    pub fn empty() -> StaticScene {
        StaticScene {
            obstacles: Vec::new(),
            parts: Vec::new(),
        }
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }
}

#[derive(Clone)]
struct Element {
    link: usize,
    local: Pose,
    shape: SharedShape,
    /// A sphere around the shape in the link frame (centre, radius), the radius padded well
    /// past f32 rounding: a pair whose spheres are apart cannot touch, so neither its f32
    /// poses, its boxes nor its exact test are computed (the answer is the same; most pairs
    /// are far apart).
    bound: (Point3<f64>, f64),
    /// A box around the shape in the link frame, padded as the sphere is: its frame (centre
    /// and axes) and half extents. A pair whose boxes are apart by a separating axis cannot
    /// touch, so neither its world boxes nor its exact test are computed.
    obb: (Isometry3<f64>, Vector3<f64>),
    /// Whether the shape is a cylinder, whose pairs skip the box test (module doc).
    cylinder: bool,
}

/// A box around `shape` placed at `at` (the frame of its centre and axes, half extents),
/// padded as [`padded_sphere`] is: parry's local box of the shape, in the shape's frame.
fn padded_box(shape: &SharedShape, at: &Isometry3<f64>) -> (Isometry3<f64>, Vector3<f64>) {
    let b = shape.compute_local_aabb();
    let (lo, hi) = (convert::point3(b.mins), convert::point3(b.maxs));
    let centre = nalgebra::center(&lo, &hi);
    let half = (hi - lo) * 0.5;
    (
        at * nalgebra::Translation3::from(centre.coords),
        half.map(|h| h * (1.0 + 1e-5) + SPHERE_PAD),
    )
}

/// A placed box: centre, axes (the columns) and half extents.
#[derive(Clone, Copy)]
struct Obb {
    centre: Point3<f64>,
    axes: Matrix3<f64>,
    half: Vector3<f64>,
}

impl Obb {
    fn placed(at: &Isometry3<f64>, (local, half): &(Isometry3<f64>, Vector3<f64>)) -> Obb {
        let frame = at * local;
        Obb {
            centre: frame.translation.vector.into(),
            axes: *frame.rotation.to_rotation_matrix().matrix(),
            half: *half,
        }
    }

    /// Whether an axis separates the two boxes (the 15 axes of the separating axis test:
    /// each box's 3 axes and their 9 cross products). Conservative: a tolerance of 1e-9
    /// on the axes' products keeps near-parallel edges from a false separation.
    fn apart(&self, other: &Obb) -> bool {
        let (a, b) = (&self.half, &other.half);
        let r = self.axes.transpose() * other.axes;
        let t = self.axes.transpose() * (other.centre - self.centre);
        let abs = r.map(|v| v.abs() + 1e-9);
        for i in 0..3 {
            let rb = b.x * abs[(i, 0)] + b.y * abs[(i, 1)] + b.z * abs[(i, 2)];
            if t[i].abs() > a[i] + rb {
                return true;
            }
        }
        for j in 0..3 {
            let ra = a.x * abs[(0, j)] + a.y * abs[(1, j)] + a.z * abs[(2, j)];
            let tj = t.x * r[(0, j)] + t.y * r[(1, j)] + t.z * r[(2, j)];
            if tj.abs() > ra + b[j] {
                return true;
            }
        }
        for i in 0..3 {
            let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
            for j in 0..3 {
                let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
                let ra = a[i1] * abs[(i2, j)] + a[i2] * abs[(i1, j)];
                let rb = b[j1] * abs[(i, j2)] + b[j2] * abs[(i, j1)];
                let tl = t[i2] * r[(i1, j)] - t[i1] * r[(i2, j)];
                if tl.abs() > ra + rb {
                    return true;
                }
            }
        }
        false
    }
}

/// Padding of the bounding spheres (m), far beyond parry's f32 tolerances.
const SPHERE_PAD: f64 = 1e-4;

/// A sphere around `shape` placed at `at` (centre, radius), padded well past f32 rounding:
/// a body that does not reach into it cannot touch the shape in any parry query.
pub(crate) fn padded_sphere(shape: &SharedShape, at: &Isometry3<f64>) -> (Point3<f64>, f64) {
    let b = shape.compute_local_bounding_sphere();
    (
        at * convert::point3(b.center),
        f64::from(b.radius) * (1.0 + 1e-5) + SPHERE_PAD,
    )
}

/// The box of `shape` at `pose`: parry's, except a cylinder's in closed form (its extent
/// along each world axis is `h |a_i| + r sqrt(1 - a_i^2)` for the direction `a` of its
/// axis, widened by 1e-5 of itself and 10 um, far past parry's f32 rounding) rather than
/// from six support-point searches. The box only filters pairs before the exact test, so a
/// box a hair larger changes no answer.
fn world_aabb(shape: &SharedShape, pose: &Pose) -> Aabb {
    if let Some(c) = shape.as_cylinder() {
        let a = pose.rotation * Vector::Y;
        let extent = |ai: f32| {
            (c.half_height * ai.abs() + c.radius * (1.0 - ai * ai).max(0.0).sqrt()) * (1.0 + 1e-5)
                + 1e-5
        };
        let half = Vector::new(extent(a.x), extent(a.y), extent(a.z));
        return Aabb::new(pose.translation - half, pose.translation + half);
    }
    shape.compute_aabb(pose)
}

/// Whether a [`padded_sphere`] reaches into a box.
pub(crate) fn sphere_meets_box(sphere: &(Point3<f64>, f64), aabb: &Aabb) -> bool {
    sphere_meets_bounds(sphere, &bounds(aabb))
}

/// A box's corners in f64.
fn bounds(aabb: &Aabb) -> (Point3<f64>, Point3<f64>) {
    (convert::point3(aabb.mins), convert::point3(aabb.maxs))
}

/// [`sphere_meets_box`] of a box's corners in f64.
fn sphere_meets_bounds((c, r): &(Point3<f64>, f64), (lo, hi): &(Point3<f64>, Point3<f64>)) -> bool {
    let mut gap2 = 0.0;
    for k in 0..3 {
        let g = (lo[k] - c[k]).max(c[k] - hi[k]).max(0.0);
        gap2 += g * g;
    }
    gap2 <= r * r
}

/// A robot's collision geometry as parry shapes, with the self-collision pairs to test (see
/// the module doc). Immutable, `Send + Sync`.
#[derive(Clone)]
pub struct RobotCollider {
    num_links: usize,
    elements: Vec<Element>,
    /// Element pairs to test for self-collision (`a < b`).
    self_pairs: Vec<(u32, u32)>,
    /// Whether each element takes part in scene tests (its link moves).
    scene_tested: Vec<bool>,
    /// `allowed[a * n + b]`: links `a` and `b` are not tested against each other.
    allowed: Vec<bool>,
}

impl std::fmt::Debug for RobotCollider {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotCollider")
            .field("num_links", &self.num_links)
            .field("elements", &self.elements.len())
            .field("self_pairs", &self.self_pairs.len())
            .finish()
    }
}

/// The robot's shapes placed at one configuration: per element its bounding sphere's
/// centre, and its f32 pose and bounding box when first asked for.
struct Placed<'c> {
    collider: &'c RobotCollider,
    links: &'c [Isometry3<f64>],
    buf: PlacedBuffers,
}

/// A placement's per-element data (sphere centres; poses and boxes formed when first
/// needed), its buffers kept per thread between placements.
#[derive(Default)]
struct PlacedBuffers {
    centres: Vec<Point3<f64>>,
    poses: Vec<OnceCell<Pose>>,
    aabbs: Vec<OnceCell<Aabb>>,
    obbs: Vec<OnceCell<Obb>>,
}

thread_local! {
    static SPARE: Cell<Option<PlacedBuffers>> = const { Cell::new(None) };
}

impl Drop for Placed<'_> {
    fn drop(&mut self) {
        let b = std::mem::take(&mut self.buf);
        SPARE.with(|s| s.set(Some(b)));
    }
}

impl Placed<'_> {
    fn pose(&self, e: usize) -> &Pose {
        self.buf.poses[e].get_or_init(|| {
            let el = &self.collider.elements[e];
            convert::pose(&self.links[el.link]) * el.local
        })
    }

    fn aabb(&self, e: usize) -> &Aabb {
        self.buf.aabbs[e].get_or_init(|| world_aabb(&self.collider.elements[e].shape, self.pose(e)))
    }

    fn obb(&self, e: usize) -> &Obb {
        self.buf.obbs[e].get_or_init(|| {
            let el = &self.collider.elements[e];
            Obb::placed(&self.links[el.link], &el.obb)
        })
    }

    /// Whether elements `a` and `b` may touch, by their spheres.
    fn spheres_meet(&self, a: usize, b: usize) -> bool {
        let els = &self.collider.elements;
        let r = els[a].bound.1 + els[b].bound.1;
        (self.buf.centres[a] - self.buf.centres[b]).norm_squared() <= r * r
    }

    /// Whether element `e` may touch a body inside `aabb`, by its sphere.
    fn sphere_meets(&self, e: usize, part: &Part) -> bool {
        sphere_meets_bounds(
            &(self.buf.centres[e], self.collider.elements[e].bound.1),
            &part.bounds,
        )
    }
}

impl RobotCollider {
    /// Builds the collider with the default allow-list (module doc). Errors:
    /// [`Error::CollisionShape`] for a degenerate shape (e.g. a flat mesh).
    pub fn new(robot: &Robot) -> Result<RobotCollider> {
        Self::with_allowed(robot, &[])
    }

    /// Builds the collider with extra link pairs (by name) never to test against each other.
    /// Errors: [`Error::UnknownName`] for a name the robot lacks, [`Error::CollisionShape`].
    pub fn with_allowed(robot: &Robot, extra: &[(&str, &str)]) -> Result<RobotCollider> {
        let n = robot.num_links();
        let mut elements = Vec::new();
        for c in robot.collisions() {
            let (shape, fix) = convert::shape(&c.shape).ok_or_else(|| Error::CollisionShape {
                owner: robot.link_name(c.link).to_string(),
                shape: format!("{:?}", c.shape),
            })?;
            let at = c.origin * fix;
            let local = convert::pose(&at);
            let bound = padded_sphere(&shape, &at);
            let obb = padded_box(&shape, &at);
            let cylinder = shape.as_cylinder().is_some();
            elements.push(Element {
                cylinder,
                link: c.link,
                local,
                shape,
                bound,
                obb,
            });
        }
        let has_geometry: Vec<bool> = (0..n)
            .map(|l| !robot.link_collisions(l).is_empty())
            .collect();
        let parents = robot.parents();
        let kinds = robot.joint_kinds();
        // Rigid groups: a link joined to its parent by a fixed joint shares its group.
        let mut group = vec![0usize; n];
        for l in 0..n {
            group[l] = match parents[l] {
                Some(p) if !kinds[l].is_movable() => group[p],
                _ => l,
            };
        }
        let mut allowed = vec![false; n * n];
        let mut allow = |a: usize, b: usize| {
            allowed[a * n + b] = true;
            allowed[b * n + a] = true;
        };
        for l in 0..n {
            allow(l, l);
            // Nearest ancestor with geometry.
            let mut a = parents[l];
            while let Some(p) = a {
                if has_geometry[p] {
                    allow(l, p);
                    break;
                }
                a = parents[p];
            }
            for m in 0..n {
                if group[l] == group[m] {
                    allow(l, m);
                }
                let (ql, qm) = (robot.q_indices()[l], robot.q_indices()[m]);
                if ql.is_some() && ql == qm {
                    allow(l, m);
                }
            }
        }
        for (a, b) in extra {
            let (a, b) = (robot.link_index(a)?, robot.link_index(b)?);
            allow(a, b);
        }
        let scene_tested = elements.iter().map(|e| group[e.link] != group[0]).collect();
        let mut collider = RobotCollider {
            num_links: n,
            elements,
            self_pairs: Vec::new(),
            scene_tested,
            allowed,
        };
        collider.rebuild_pairs();
        collider.allow_always_colliding(robot);
        Ok(collider)
    }

    fn rebuild_pairs(&mut self) {
        let n = self.num_links;
        self.self_pairs.clear();
        for a in 0..self.elements.len() {
            for b in a + 1..self.elements.len() {
                let (la, lb) = (self.elements[a].link, self.elements[b].link);
                if !self.allowed[la * n + lb] {
                    self.self_pairs.push((a as u32, b as u32));
                }
            }
        }
    }

    /// Allows the link pairs that collide in every one of [`ALWAYS_SAMPLES`] random
    /// configurations (uniform within the limits, `[-pi, pi]` for unbounded joints).
    fn allow_always_colliding(&mut self, robot: &Robot) {
        if self.self_pairs.is_empty() {
            return;
        }
        let n = self.num_links;
        let mut always = vec![true; n * n];
        let mut candidate = vec![false; n * n];
        for &(a, b) in &self.self_pairs {
            let (la, lb) = (
                self.elements[a as usize].link,
                self.elements[b as usize].link,
            );
            candidate[la * n + lb] = true;
        }
        let limits: Vec<_> = robot.q_limits().collect();
        let mut r = rng::stream(0, ALLOW_STREAM, 0, 0);
        let mut q = vec![0.0; robot.dof()];
        let mut poses = vec![Isometry3::identity(); n];
        for _ in 0..ALWAYS_SAMPLES {
            for (v, l) in q.iter_mut().zip(&limits) {
                let (lo, hi) = if l.is_bounded() {
                    (l.lower, l.upper)
                } else {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                };
                *v = if hi > lo { r.random_range(lo..=hi) } else { lo };
            }
            fk_unchecked(robot, &q, &mut poses);
            let placed = self.place(&poses);
            let mut hit = vec![false; n * n];
            for &(a, b) in &self.self_pairs {
                let (a, b) = (a as usize, b as usize);
                let (la, lb) = (self.elements[a].link, self.elements[b].link);
                if !hit[la * n + lb] && self.pair_intersects(&placed, a, b) {
                    hit[la * n + lb] = true;
                }
            }
            for i in 0..n * n {
                always[i] &= hit[i] || !candidate[i];
            }
        }
        let mut changed = false;
        for la in 0..n {
            for lb in 0..n {
                if candidate[la * n + lb] && always[la * n + lb] {
                    self.allowed[la * n + lb] = true;
                    self.allowed[lb * n + la] = true;
                    changed = true;
                }
            }
        }
        if changed {
            self.rebuild_pairs();
        }
    }

    /// Number of links the collider expects poses for.
    pub fn num_links(&self) -> usize {
        self.num_links
    }

    /// Whether links `a` and `b` are never tested against each other.
    pub fn is_allowed(&self, a: usize, b: usize) -> bool {
        self.allowed[a * self.num_links + b]
    }

    /// The link pairs tested for self-collision (`a < b`, each once).
    pub fn self_link_pairs(&self) -> Vec<(usize, usize)> {
        let mut v: Vec<(usize, usize)> = self
            .self_pairs
            .iter()
            .map(|&(a, b)| {
                let (la, lb) = (
                    self.elements[a as usize].link,
                    self.elements[b as usize].link,
                );
                (la.min(lb), la.max(lb))
            })
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    fn place<'a>(&'a self, poses: &'a [Isometry3<f64>]) -> Placed<'a> {
        assert_eq!(
            poses.len(),
            self.num_links,
            "one pose per link (fk output) expected"
        );
        let n = self.elements.len();
        // The buffers of this thread's last placement, when it is over (a rollout checks
        // every step: no allocation a check).
        let mut b = SPARE.with(Cell::take).unwrap_or_default();
        b.centres.clear();
        b.centres
            .extend(self.elements.iter().map(|e| poses[e.link] * e.bound.0));
        b.poses.clear();
        b.poses.resize_with(n, OnceCell::new);
        b.aabbs.clear();
        b.aabbs.resize_with(n, OnceCell::new);
        b.obbs.clear();
        b.obbs.resize_with(n, OnceCell::new);
        Placed {
            collider: self,
            links: poses,
            buf: b,
        }
    }

    fn pair_intersects(&self, placed: &Placed, a: usize, b: usize) -> bool {
        let (ea, eb) = (&self.elements[a], &self.elements[b]);
        placed.spheres_meet(a, b)
            && if ea.cylinder || eb.cylinder {
                placed.aabb(a).intersects(placed.aabb(b))
            } else {
                !placed.obb(a).apart(placed.obb(b))
            }
            && query::intersection_test(
                placed.pose(a),
                &*self.elements[a].shape,
                placed.pose(b),
                &*self.elements[b].shape,
            )
            .map(|r| r.intersecting)
            .unwrap_or(false)
    }

    fn scene_intersects(&self, placed: &Placed, e: usize, part: &Part) -> bool {
        placed.sphere_meets(e, part)
            && if self.elements[e].cylinder || part.cylinder {
                placed.aabb(e).intersects(&part.aabb)
            } else {
                !placed.obb(e).apart(&part.obb)
            }
            && query::intersection_test(
                placed.pose(e),
                &*self.elements[e].shape,
                &part.pose,
                &*part.shape,
            )
            .map(|r| r.intersecting)
            .unwrap_or(false)
    }

    /// Whether the configuration (link poses from [`super::fk`]) touches the scene or itself.
    /// Stops at the first colliding pair.
    ///
    /// Panics if `poses` does not have one entry per link.
    pub fn in_collision(&self, poses: &[Isometry3<f64>], scene: &StaticScene) -> bool {
        let placed = self.place(poses);
        self.scene_hit(&placed, scene) || self.self_hit(&placed)
    }

    /// Whether a moving link touches a scene obstacle.
    pub fn in_scene_collision(&self, poses: &[Isometry3<f64>], scene: &StaticScene) -> bool {
        let placed = self.place(poses);
        self.scene_hit(&placed, scene)
    }

    /// Whether two links that are not allowed to touch do.
    pub fn in_self_collision(&self, poses: &[Isometry3<f64>]) -> bool {
        let placed = self.place(poses);
        self.self_hit(&placed)
    }

    fn scene_hit(&self, placed: &Placed, scene: &StaticScene) -> bool {
        (0..self.elements.len()).any(|e| {
            self.scene_tested[e]
                && scene
                    .parts
                    .iter()
                    .any(|p| self.scene_intersects(placed, e, p))
        })
    }

    fn self_hit(&self, placed: &Placed) -> bool {
        self.self_pairs
            .iter()
            .any(|&(a, b)| self.pair_intersects(placed, a as usize, b as usize))
    }

    /// Every colliding (link, body) pair, each once: links against obstacles, then link
    /// pairs (with the lower link index first).
    pub fn colliding_pairs(
        &self,
        poses: &[Isometry3<f64>],
        scene: &StaticScene,
    ) -> Vec<(usize, Body)> {
        let placed = self.place(poses);
        let mut out = Vec::new();
        for e in 0..self.elements.len() {
            if !self.scene_tested[e] {
                continue;
            }
            for p in &scene.parts {
                let pair = (self.elements[e].link, Body::Obstacle(p.obstacle));
                if !out.contains(&pair) && self.scene_intersects(&placed, e, p) {
                    out.push(pair);
                }
            }
        }
        for &(a, b) in &self.self_pairs {
            let (la, lb) = (
                self.elements[a as usize].link,
                self.elements[b as usize].link,
            );
            let pair = (la.min(lb), Body::Link(la.max(lb)));
            if !out.contains(&pair) && self.pair_intersects(&placed, a as usize, b as usize) {
                out.push(pair);
            }
        }
        out
    }

    /// The smallest signed distance between a moving link and a scene obstacle, or between
    /// two links tested for self-collision, with the pair and its closest points (base
    /// frame). Negative: the penetration depth of the deepest pair. With nothing to test,
    /// `f64::INFINITY` and a pair with NaN points.
    pub fn min_distance(
        &self,
        poses: &[Isometry3<f64>],
        scene: &StaticScene,
    ) -> (f64, ClosestPair) {
        self.distance(poses, Some(scene), true)
    }

    /// [`Self::min_distance`] over the link-obstacle pairs only.
    pub fn min_scene_distance(
        &self,
        poses: &[Isometry3<f64>],
        scene: &StaticScene,
    ) -> (f64, ClosestPair) {
        self.distance(poses, Some(scene), false)
    }

    /// [`Self::min_distance`] over the self-collision pairs only.
    pub fn min_self_distance(&self, poses: &[Isometry3<f64>]) -> (f64, ClosestPair) {
        self.distance(poses, None, true)
    }

    fn distance(
        &self,
        poses: &[Isometry3<f64>],
        scene: Option<&StaticScene>,
        with_self: bool,
    ) -> (f64, ClosestPair) {
        let placed = self.place(poses);
        let no_parts: &[Part] = &[];
        let parts = scene.map_or(no_parts, |s| &s.parts);
        let mut best = f64::INFINITY;
        let nan = Point3::new(f64::NAN, f64::NAN, f64::NAN);
        let mut pair = ClosestPair {
            link: 0,
            other: Body::Link(0),
            points: [nan, nan],
        };
        let mut consider = |pa: &Pose,
                            sa: &SharedShape,
                            aa: &Aabb,
                            pb: &Pose,
                            sb: &SharedShape,
                            ab: &Aabb,
                            link: usize,
                            other: Body,
                            best: &mut f64| {
            let gap = aabb_gap(aa, ab);
            if gap > 0.0 && gap >= *best {
                return;
            }
            let found = if *best <= 0.0 {
                // Only a deeper penetration can win now.
                Ok(ClosestPoints::Intersecting)
            } else if best.is_finite() {
                query::closest_points(pa, &**sa, pb, &**sb, convert::real(*best))
            } else {
                query::closest_points(pa, &**sa, pb, &**sb, f32::MAX)
            };
            match found {
                Ok(ClosestPoints::WithinMargin(p1, p2)) => {
                    let (p1, p2) = (convert::point3(p1), convert::point3(p2));
                    let d = (p2 - p1).norm();
                    if d < *best {
                        *best = d;
                        pair = ClosestPair {
                            link,
                            other,
                            points: [p1, p2],
                        };
                    }
                }
                Ok(ClosestPoints::Intersecting) => {
                    if let Ok(Some(c)) = query::contact(pa, &**sa, pb, &**sb, 0.0) {
                        let d = convert::real64(c.dist).min(0.0);
                        if d < *best {
                            *best = d;
                            pair = ClosestPair {
                                link,
                                other,
                                points: [convert::point3(c.point1), convert::point3(c.point2)],
                            };
                        }
                    } else if 0.0 < *best {
                        *best = 0.0;
                        let c = convert::point3(pa.translation);
                        pair = ClosestPair {
                            link,
                            other,
                            points: [c, c],
                        };
                    }
                }
                _ => {}
            }
        };
        for (e, el) in self.elements.iter().enumerate() {
            if !self.scene_tested[e] {
                continue;
            }
            for p in parts {
                consider(
                    placed.pose(e),
                    &el.shape,
                    placed.aabb(e),
                    &p.pose,
                    &p.shape,
                    &p.aabb,
                    el.link,
                    Body::Obstacle(p.obstacle),
                    &mut best,
                );
            }
        }
        let self_pairs: &[(u32, u32)] = if with_self { &self.self_pairs } else { &[] };
        for &(a, b) in self_pairs {
            let (a, b) = (a as usize, b as usize);
            consider(
                placed.pose(a),
                &self.elements[a].shape,
                placed.aabb(a),
                placed.pose(b),
                &self.elements[b].shape,
                placed.aabb(b),
                self.elements[a].link,
                Body::Link(self.elements[b].link),
                &mut best,
            );
        }
        (best, pair)
    }
}

/// Euclidean gap between two boxes (0 when they overlap), f64.
fn aabb_gap(a: &Aabb, b: &Aabb) -> f64 {
    let g = (a.mins - b.maxs)
        .max(b.mins - a.maxs)
        .max(parry3d::math::Vector::ZERO);
    convert::real64(g.length())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn collider_is_send_sync() {
        assert_send_sync::<RobotCollider>();
        assert_send_sync::<StaticScene>();
    }

    /// The bounding spheres and boxes only skip pairs that parry's exact test finds apart:
    /// every pair of every configuration gets the answer of the exact test alone (no sphere,
    /// no box), touching pairs included; the spheres skip most pairs, and the boxes many of
    /// the rest.
    #[test]
    fn sphere_filter_keeps_every_exact_answer() {
        use crate::arm::{fk, ur5_urdf_path, wam7_urdf_path};
        use nalgebra::{Translation3, UnitQuaternion, Vector3};
        let exact = |pa: &Pose, sa: &SharedShape, pb: &Pose, sb: &SharedShape| {
            query::intersection_test(pa, &**sa, pb, &**sb).is_ok_and(|r| r.intersecting)
        };
        for (path, seed) in [(ur5_urdf_path(), 1), (wam7_urdf_path(), 2)] {
            let robot = Robot::from_urdf_file(path, None).unwrap();
            let collider = RobotCollider::new(&robot).unwrap();
            let block = |name: &str, x: f64, y: f64, z: f64, h: f64| {
                Obstacle::new(
                    name,
                    Shape::Box {
                        half_extents: Vector3::new(h, h, h),
                    },
                    Isometry3::from_parts(
                        Translation3::new(x, y, z),
                        UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
                    ),
                )
            };
            let scene = StaticScene::new(vec![
                block("near", 0.4, 0.1, 0.3, 0.12),
                block("above", 0.0, 0.3, 0.7, 0.2),
                block("beside", -0.35, -0.3, 0.2, 0.1),
            ])
            .unwrap();
            let mut rng = skillplan_core::rng::stream(seed, 0, 0, 0);
            let mut poses = vec![Isometry3::identity(); robot.num_links()];
            let (mut pairs, mut touching, mut skipped, mut boxed) = (0, 0, 0, 0);
            for _ in 0..400 {
                let q: Vec<f64> = robot
                    .q_limits()
                    .map(|l| {
                        l.lower.max(-3.2)
                            + (l.upper.min(3.2) - l.lower.max(-3.2)) * rng.random::<f64>()
                    })
                    .collect();
                fk(&robot, &q, &mut poses).unwrap();
                let placed = collider.place(&poses);
                for &(a, b) in &collider.self_pairs {
                    let (a, b) = (a as usize, b as usize);
                    let (ea, eb) = (&collider.elements[a], &collider.elements[b]);
                    let want = exact(placed.pose(a), &ea.shape, placed.pose(b), &eb.shape);
                    assert_eq!(collider.pair_intersects(&placed, a, b), want);
                    skipped += usize::from(!placed.spheres_meet(a, b));
                    boxed += usize::from(
                        placed.spheres_meet(a, b) && placed.obb(a).apart(placed.obb(b)),
                    );
                    touching += usize::from(want);
                    pairs += 1;
                }
                for e in 0..collider.elements.len() {
                    if !collider.scene_tested[e] {
                        continue;
                    }
                    for part in &scene.parts {
                        let el = &collider.elements[e];
                        let want = exact(placed.pose(e), &el.shape, &part.pose, &part.shape);
                        assert_eq!(collider.scene_intersects(&placed, e, part), want);
                        let near = placed.sphere_meets(e, part);
                        skipped += usize::from(!near);
                        boxed += usize::from(near && placed.obb(e).apart(&part.obb));
                        touching += usize::from(want);
                        pairs += 1;
                    }
                }
            }
            eprintln!(
                "{}: {pairs} pairs, {touching} touching, {skipped} skipped by their spheres, \
                 {boxed} by their boxes",
                robot.name()
            );
            assert!(touching > 50, "{touching} of {pairs} pairs touch");
            assert!(skipped * 2 > pairs, "{skipped} of {pairs} pairs skipped");
            let near = pairs - skipped;
            assert!(
                boxed * 5 > near - touching,
                "{boxed} of {near} near pairs boxed"
            );
        }
    }

    /// A cylinder's box in closed form holds parry's support-point box, and is no more
    /// than a hair larger; other shapes get parry's box.
    #[test]
    fn cylinder_boxes_hold_parrys() {
        use nalgebra::{Translation3, UnitQuaternion};
        let mut rng = skillplan_core::rng::stream(5, 0, 0, 0);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        for i in 0..5000 {
            let shape = SharedShape::cylinder(u(0.001, 0.5) as f32, u(0.001, 0.3) as f32);
            // Axis-aligned turns as well as random ones.
            let rot = if i % 10 == 0 {
                UnitQuaternion::from_euler_angles(
                    std::f64::consts::FRAC_PI_2 * f64::from(i / 10 % 4),
                    0.0,
                    0.0,
                )
            } else {
                UnitQuaternion::from_euler_angles(u(-3.2, 3.2), u(-3.2, 3.2), u(-3.2, 3.2))
            };
            let pose = convert::pose(&Isometry3::from_parts(
                Translation3::new(u(-2.0, 2.0), u(-2.0, 2.0), u(-2.0, 2.0)),
                rot,
            ));
            let (ours, parrys) = (world_aabb(&shape, &pose), shape.compute_aabb(&pose));
            assert!(ours.contains(&parrys), "case {i}: {ours:?} vs {parrys:?}");
            let grown = parrys.loosened(1e-4);
            assert!(grown.contains(&ours), "case {i}: {ours:?} vs {parrys:?}");
        }
        let cube = SharedShape::cuboid(0.1, 0.2, 0.3);
        let pose = convert::pose(&Isometry3::translation(0.1, 0.2, 0.3));
        assert_eq!(world_aabb(&cube, &pose), cube.compute_aabb(&pose));
    }

    /// The box filter is right on both counts it rests on. The separating axis test agrees
    /// with parry's box-box test on random pairs of boxes (up to the tolerance, 1e-9, on
    /// touching ones), and is tight: a unit cube and one turned 45 degrees about z, side by
    /// side along x, touch at a centre distance of `1/2 + sqrt(2)/2`. And each shape lies in
    /// its padded box: its support point in every direction of a sphere's grid is inside.
    #[test]
    fn boxes_apart_by_an_axis_hold_shapes_apart() {
        use nalgebra::{Translation3, UnitQuaternion};
        let unpadded = |half: Vector3<f64>, at: &Isometry3<f64>| Obb {
            centre: at.translation.vector.into(),
            axes: *at.rotation.to_rotation_matrix().matrix(),
            half,
        };
        let turned = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_4);
        let side_by_side = |d: f64| {
            let at = Isometry3::from_parts(Translation3::new(d, 0.0, 0.0), turned);
            let h = Vector3::repeat(0.5);
            unpadded(h, &Isometry3::identity()).apart(&unpadded(h, &at))
        };
        let touch = 0.5 + std::f64::consts::FRAC_1_SQRT_2;
        assert!(side_by_side(touch + 1e-6) && !side_by_side(touch - 1e-6));
        let mut rng = skillplan_core::rng::stream(8, 0, 0, 0);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        let at = |u: &mut dyn FnMut(f64, f64) -> f64| {
            Isometry3::from_parts(
                Translation3::new(u(-0.15, 0.15), u(-0.15, 0.15), u(-0.15, 0.15)),
                UnitQuaternion::from_euler_angles(u(-3.2, 3.2), u(-3.2, 3.2), u(-3.2, 3.2)),
            )
        };
        let (mut apart, mut overlapping) = (0, 0);
        for i in 0..20_000 {
            let (ha, hb) = (
                Vector3::new(u(0.01, 0.1), u(0.01, 0.1), u(0.01, 0.1)),
                Vector3::new(u(0.01, 0.1), u(0.01, 0.1), u(0.01, 0.1)),
            );
            let (pa, pb) = (at(&mut u), at(&mut u));
            let cuboid = |h: &Vector3<f64>| SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32);
            let (ca, cb) = (cuboid(&ha), cuboid(&hb));
            let (qa, qb) = (convert::pose(&pa), convert::pose(&pb));
            let distance = query::distance(&qa, &*ca, &qb, &*cb).unwrap().distance;
            let ours = unpadded(ha, &pa).apart(&unpadded(hb, &pb));
            if distance > 1e-5 {
                assert!(ours, "case {i}: {distance} apart");
                apart += 1;
            } else if distance == 0.0 {
                let hit = query::intersection_test(&qa, &*ca, &qb, &*cb).unwrap();
                assert!(hit.intersecting && !ours, "case {i}");
                overlapping += 1;
            }
        }
        assert!(
            apart > 2000 && overlapping > 2000,
            "{apart} apart, {overlapping} overlapping"
        );
        // Each shape within its padded box (the shapes of robots and scenes).
        let shapes = [
            SharedShape::cuboid(0.03, 0.05, 0.02),
            SharedShape::cylinder(0.1, 0.04),
            SharedShape::capsule_z(0.08, 0.03),
            SharedShape::ball(0.05),
            SharedShape::convex_hull(&[
                Vector::new(0.0, 0.0, 0.0),
                Vector::new(0.1, 0.02, 0.0),
                Vector::new(0.03, 0.12, 0.01),
                Vector::new(0.02, 0.01, 0.09),
                Vector::new(-0.04, 0.05, 0.03),
            ])
            .unwrap(),
        ];
        for shape in &shapes {
            let local = at(&mut u);
            let (frame, half) = padded_box(shape, &local);
            for k in 0..400 {
                let (theta, phi) = (
                    std::f64::consts::PI * (k / 20) as f64 / 19.0,
                    0.33 * k as f64,
                );
                let dir = Vector3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                );
                let support = shape.as_support_map().expect("a convex shape");
                let p = local * convert::point3(support.local_support_point(convert::vector(&dir)));
                let inside = frame.inverse() * p;
                for a in 0..3 {
                    assert!(
                        inside[a].abs() <= half[a],
                        "{shape:?}: {dir:?} gives {inside:?}"
                    );
                }
            }
        }
    }

    /// Why a pair with a cylinder keeps the axis-aligned boxes: a workshop gripper finger
    /// (a box) and the sander (a cylinder) in a rollout of seed 1003. Every corner of the
    /// finger is above the sander's cap (in the cylinder's frame, whose axis is y), so they
    /// are apart, and the turned boxes say so; parry's `intersection_test` and `distance`
    /// call them intersecting. When parry answers right, the box test can take cylinders.
    #[test]
    fn parry_calls_a_cylinder_near_a_box_intersecting() {
        use nalgebra::{Quaternion, Translation3, UnitQuaternion};
        let iso = |q: [f64; 4], t: [f64; 3]| {
            Isometry3::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])),
            )
        };
        let finger = SharedShape::cuboid(0.011, 0.004, 0.025);
        let at_finger = iso(
            [
                -0.779_211_780_832_851_8,
                0.626_712_768_236_522_3,
                -0.004_094_369_973_700_377,
                -0.006_583_530_597_563_798_6,
            ],
            [
                0.400_572_985_410_690_3,
                -0.137_654_513_120_651_25,
                0.226_376_816_630_363_46,
            ],
        );
        let sander = SharedShape::cylinder(0.05, 0.03);
        let at_sander = iso(
            [
                0.701_925_154_632_849,
                0.085_442_818_230_451_18,
                0.085_442_520_207_228_94,
                0.701_926_048_702_515_7,
            ],
            [
                0.370_098_352_432_251,
                -0.154_781_654_477_119_45,
                0.149_942_547_082_901,
            ],
        );
        let h = Vector3::new(0.011, 0.004, 0.025);
        for k in 0..8 {
            let corner = Point3::new(
                if k & 1 == 0 { -h.x } else { h.x },
                if k & 2 == 0 { -h.y } else { h.y },
                if k & 4 == 0 { -h.z } else { h.z },
            );
            let in_sander = at_sander.inverse() * (at_finger * corner);
            assert!(in_sander.y > 0.05 + 1e-3, "corner {k}: {in_sander:?}");
        }
        let boxes = |s: &SharedShape, at: &Isometry3<f64>| {
            Obb::placed(at, &padded_box(s, &Isometry3::identity()))
        };
        assert!(boxes(&finger, &at_finger).apart(&boxes(&sander, &at_sander)));
        let (pf, ps) = (convert::pose(&at_finger), convert::pose(&at_sander));
        let parry = query::intersection_test(&pf, &*finger, &ps, &*sander).unwrap();
        assert!(
            parry.intersecting,
            "parry answers right now: let cylinders take the turned boxes' test"
        );
    }

    /// A shape whose padded sphere does not reach into another's box is never in contact
    /// with it for parry (the held object's filter).
    #[test]
    fn shapes_apart_by_sphere_and_box_have_no_contact() {
        use nalgebra::{Translation3, UnitQuaternion};
        let mut rng = skillplan_core::rng::stream(6, 0, 0, 0);
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        let (mut apart, mut near) = (0, 0);
        for i in 0..20_000 {
            let shape = |k: usize, u: &mut dyn FnMut(f64, f64) -> f64| match k % 3 {
                0 => SharedShape::cuboid(
                    u(0.01, 0.1) as f32,
                    u(0.01, 0.1) as f32,
                    u(0.01, 0.1) as f32,
                ),
                1 => SharedShape::cylinder(u(0.01, 0.1) as f32, u(0.01, 0.1) as f32),
                _ => SharedShape::ball(u(0.01, 0.1) as f32),
            };
            let (a, b) = (shape(i, &mut u), shape(i / 3, &mut u));
            let at = |u: &mut dyn FnMut(f64, f64) -> f64| {
                Isometry3::from_parts(
                    Translation3::new(u(-0.2, 0.2), u(-0.2, 0.2), u(-0.2, 0.2)),
                    UnitQuaternion::from_euler_angles(u(-3.2, 3.2), u(-3.2, 3.2), u(-3.2, 3.2)),
                )
            };
            let (pa, pb) = (at(&mut u), at(&mut u));
            let contact = query::contact(&convert::pose(&pa), &*a, &convert::pose(&pb), &*b, 0.0)
                .unwrap()
                .is_some();
            let b_box = b.compute_aabb(&convert::pose(&pb));
            if sphere_meets_box(&padded_sphere(&a, &pa), &b_box) {
                near += usize::from(contact);
            } else {
                assert!(!contact, "case {i}");
                apart += 1;
            }
        }
        assert!(
            apart > 1000 && near > 1000,
            "{apart} apart, {near} in contact"
        );
    }
}
