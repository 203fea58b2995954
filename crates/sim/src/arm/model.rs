//! The robot model: a URDF file flattened into immutable arrays.
//!
//! [`Robot`] keeps one entry per link, in topological order (every parent before its
//! children; link 0 is the root). Entry `i > 0` also describes the joint whose child is link
//! `i`: its origin in the parent link's frame, its axis (a unit vector in the joint frame, which
//! is the child link's frame at zero displacement), its type and limits, and the index into
//! the configuration `q` that drives it. There are no locks and no interior mutability: share
//! one `Robot` (or an `Arc<Robot>`) across rayon threads and call the pure functions of
//! [`super::kinematics`].
//!
//! Loading is done on urdf-rs (plain URDF, no xacro). `package://pkg/rest` mesh paths are
//! resolved as `<package_root>/pkg/rest` without ROS; relative paths against the URDF file's
//! folder; `file://` paths as absolute paths. Only *collision* geometry is kept (visual
//! elements are ignored, so a missing visual mesh is no error). Collision meshes in STL, OBJ
//! or COLLADA are read and their vertices and triangles kept (f64, scale applied; see
//! [`super::mesh`]); other mesh formats are an error naming the mesh.
//!
//! Supported joint types: revolute, continuous, prismatic, fixed; `<mimic>` on a revolute,
//! continuous or prismatic joint of another movable, non-mimic joint (value =
//! `multiplier * q[j] + offset`). Floating, planar and spherical joints are rejected.
//!
//! Third-party files often bend the format in ways other URDF readers (urdfdom, and so
//! Pinocchio) accept. These are read, and each is recorded in [`Robot::warnings`]; nothing
//! else is changed silently:
//! - a revolute or prismatic joint without `<limit>`, or with an all-zero one (urdf-rs
//!   cannot tell the two apart): unbounded position limits (velocity and effort 0);
//! - a movable joint whose limits are `lower == upper`: kept as written, with a warning that
//!   the joint cannot move within its limits;
//! - a `<mimic>` of a joint the document does not have: the mimic is ignored and the joint
//!   is an independent entry of `q` (Pinocchio's default build reads no `<mimic>` at all, so
//!   it is independent there too; with `mimic=True` Pinocchio refuses the file);
//! - a `package:///pkg/...` mesh path (three slashes): read as `package://pkg/...`;
//! - a `<texture/>` without `filename` (urdf-rs refuses the document): cut out before
//!   parsing (textures are visual only).

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

pub use super::mesh::{Mesh, resolve_mesh_path};
use super::mesh::{MeshSite, load_mesh};
use crate::error::{Error, Result};

/// The kind of the joint above a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// No joint (the root link) or a fixed joint.
    Fixed,
    /// Rotation about the axis, within limits.
    Revolute,
    /// Rotation about the axis, unlimited (limits are `-inf..inf`).
    Continuous,
    /// Translation along the axis, within limits.
    Prismatic,
}

impl JointKind {
    /// Whether the joint moves (is driven by an entry of `q`).
    pub fn is_movable(self) -> bool {
        !matches!(self, JointKind::Fixed)
    }
}

/// Joint limits (radians or metres; rad/s or m/s; N m or N). Fixed joints have all zeros;
/// continuous joints have infinite position limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lower position limit.
    pub lower: f64,
    /// Upper position limit.
    pub upper: f64,
    /// Velocity limit.
    pub velocity: f64,
    /// Effort limit.
    pub effort: f64,
}

impl JointLimits {
    const NONE: JointLimits = JointLimits {
        lower: 0.0,
        upper: 0.0,
        velocity: 0.0,
        effort: 0.0,
    };

    /// Whether both position limits are finite.
    pub fn is_bounded(&self) -> bool {
        self.lower.is_finite() && self.upper.is_finite()
    }
}

/// A collision shape in its own frame (f64; the collision layer turns these into parry
/// shapes).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A box centred on the origin; `half_extents` are half the URDF `size`.
    Box {
        /// Half the edge lengths along x, y, z.
        half_extents: Vector3<f64>,
    },
    /// A cylinder centred on the origin along z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length along z.
        length: f64,
    },
    /// A capsule centred on the origin along z (URDF convention: `length` is the cylindrical
    /// part between the two hemisphere centres).
    Capsule {
        /// Radius.
        radius: f64,
        /// Distance between the two hemisphere centres.
        length: f64,
    },
    /// A sphere centred on the origin.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A triangle mesh (shared: cloning a robot does not copy vertices).
    Mesh(Arc<Mesh>),
}

/// One collision element of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Collision {
    /// The link it belongs to (index).
    pub link: usize,
    /// The element's `name` attribute, if any.
    pub name: Option<String>,
    /// The shape's frame in the link frame.
    pub origin: Isometry3<f64>,
    /// The shape.
    pub shape: Shape,
}

/// Mass properties of a link (URDF `<inertial>`; zero mass when absent).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertial {
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass frame in the link frame.
    pub origin: Isometry3<f64>,
    /// Inertia tensor about the centre of mass, in the inertial frame (kg m^2).
    pub inertia: Matrix3<f64>,
}

/// A robot: a tree of links flattened into arrays in topological order (see the module doc).
///
/// Immutable after loading, `Send + Sync`; `Clone` is cheap apart from the name strings
/// (meshes are shared).
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    source: PathBuf,
    urdf: std::sync::Arc<str>,
    link_names: Vec<String>,
    parents: Vec<Option<usize>>,
    joint_names: Vec<Option<String>>,
    kinds: Vec<JointKind>,
    origins: Vec<Isometry3<f64>>,
    axes: Vec<Unit<Vector3<f64>>>,
    limits: Vec<JointLimits>,
    q_index: Vec<Option<usize>>,
    mimic: Vec<(f64, f64)>,
    /// For each `q` entry, the link whose joint it drives directly.
    q_links: Vec<usize>,
    inertials: Vec<Inertial>,
    collisions: Vec<Collision>,
    collision_ranges: Vec<Range<usize>>,
    /// Each link's chain from the root, root first (`chain_offsets[i]..chain_offsets[i + 1]`
    /// of `chain_flat`), so that a Jacobian walks it without allocating.
    chain_flat: Vec<usize>,
    chain_offsets: Vec<usize>,
    link_lookup: HashMap<String, usize>,
    joint_lookup: HashMap<String, usize>,
    warnings: Vec<String>,
}

/// An URDF `<origin>` as an isometry (rpy = fixed-axis roll about x, pitch about y, yaw
/// about z, i.e. `Rz(yaw) Ry(pitch) Rx(roll)`).
pub fn pose_to_isometry(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [r, p, w] = pose.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, w),
    )
}

impl Robot {
    /// Loads a URDF file. Relative mesh paths are resolved against the file's folder,
    /// `package://pkg/...` against `package_root` (`<root>/pkg/...`); a `package://` mesh
    /// without a root is an [`Error::Mesh`].
    pub fn from_urdf_file(path: impl AsRef<Path>, package_root: Option<&Path>) -> Result<Robot> {
        let path = path.as_ref();
        let xml = crate::error::read_text(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::load(&xml, path, base, package_root)
    }

    /// Loads a URDF document from a string; relative mesh paths are resolved against
    /// `base_dir`, `package://` ones against `package_root`. Errors name the file as
    /// `<string>`.
    pub fn from_urdf_str(
        xml: &str,
        base_dir: impl AsRef<Path>,
        package_root: Option<&Path>,
    ) -> Result<Robot> {
        Self::load(xml, Path::new("<string>"), base_dir.as_ref(), package_root)
    }

    fn load(xml: &str, path: &Path, base: &Path, package_root: Option<&Path>) -> Result<Robot> {
        let mut warnings = Vec::new();
        let urdf = match parse_urdf(xml, path) {
            Ok(u) => u,
            Err(e) => {
                // A second try without the elements urdf-rs refuses but the model never uses;
                // if that fails too, urdf-rs's first error stands.
                let Some((cut, notes)) = super::urdf_text::without_refused_elements(xml) else {
                    return Err(e);
                };
                let u = parse_urdf(&cut, path).map_err(|_| e)?;
                warnings.extend(notes);
                u
            }
        };
        let mut robot = build(&urdf, path, base, package_root, &mut warnings)?;
        robot.urdf = xml.into();
        robot.warnings = warnings;
        Ok(robot)
    }

    /// What was tolerated rather than read exactly while loading (see the module doc), one
    /// sentence each naming the joint, link or mesh; empty for a document read as written.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The URDF document it was built from, as given (for `/robot_description` in logs).
    pub fn urdf(&self) -> &str {
        &self.urdf
    }

    /// The robot's name (URDF `<robot name>`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The file it was loaded from (`<string>` for a string).
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// Number of links (the length of an FK output buffer).
    pub fn num_links(&self) -> usize {
        self.link_names.len()
    }

    /// Degrees of freedom: the length of `q` (movable joints that are not mimics), in
    /// topological order of their child links.
    pub fn dof(&self) -> usize {
        self.q_links.len()
    }

    /// Link names in topological order.
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }

    /// Name of link `i`.
    pub fn link_name(&self, link: usize) -> &str {
        &self.link_names[link]
    }

    /// Index of a link by name.
    pub fn link(&self, name: &str) -> Option<usize> {
        self.link_lookup.get(name).copied()
    }

    /// Index of a link by name, or [`Error::UnknownName`].
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.link(name).ok_or_else(|| Error::UnknownName {
            robot: self.name.clone(),
            kind: "link",
            name: name.to_string(),
        })
    }

    /// The link whose parent joint has this name (the joint's index in the per-link arrays).
    pub fn joint(&self, name: &str) -> Option<usize> {
        self.joint_lookup.get(name).copied()
    }

    /// The `q` index driving the named joint (`None` for a fixed joint or an unknown name;
    /// a mimic joint gives the index of the joint it follows).
    pub fn joint_q_index(&self, name: &str) -> Option<usize> {
        self.joint(name).and_then(|l| self.q_index[l])
    }

    /// Parent link of each link (`None` for the root, link 0).
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// Name of the joint above each link (`None` for the root).
    pub fn joint_names(&self) -> &[Option<String>] {
        &self.joint_names
    }

    /// Type of the joint above each link ([`JointKind::Fixed`] for the root).
    pub fn joint_kinds(&self) -> &[JointKind] {
        &self.kinds
    }

    /// Origin of the joint above each link, in the parent link's frame (identity for the
    /// root).
    pub fn joint_origins(&self) -> &[Isometry3<f64>] {
        &self.origins
    }

    /// Axis of the joint above each link (unit; in the joint frame).
    pub fn joint_axes(&self) -> &[Unit<Vector3<f64>>] {
        &self.axes
    }

    /// Limits of the joint above each link.
    pub fn joint_limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// For each link, the `q` index driving its joint (`None` if fixed).
    pub fn q_indices(&self) -> &[Option<usize>] {
        &self.q_index
    }

    /// For each link, `(multiplier, offset)` of its joint value in `q[q_index]` (`(1, 0)`
    /// except for mimic joints).
    pub fn mimics(&self) -> &[(f64, f64)] {
        &self.mimic
    }

    /// For each `q` entry, the link whose joint it drives (not counting mimics).
    pub fn q_links(&self) -> &[usize] {
        &self.q_links
    }

    /// Limits of each `q` entry.
    pub fn q_limits(&self) -> impl ExactSizeIterator<Item = JointLimits> + '_ {
        self.q_links.iter().map(|&l| self.limits[l])
    }

    /// Name of the joint driven by each `q` entry.
    pub fn q_names(&self) -> impl ExactSizeIterator<Item = &str> + '_ {
        self.q_links
            .iter()
            .map(|&l| self.joint_names[l].as_deref().unwrap_or(""))
    }

    /// Mass properties of each link.
    pub fn inertials(&self) -> &[Inertial] {
        &self.inertials
    }

    /// Mass of each link.
    pub fn masses(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.inertials.iter().map(|i| i.mass)
    }

    /// All collision elements, grouped by link in link order.
    pub fn collisions(&self) -> &[Collision] {
        &self.collisions
    }

    /// The collision elements of one link.
    pub fn link_collisions(&self, link: usize) -> &[Collision] {
        &self.collisions[self.collision_ranges[link].clone()]
    }

    /// Whether `link` is `ancestor` or lies below it.
    pub fn is_descendant(&self, link: usize, ancestor: usize) -> bool {
        let mut l = Some(link);
        while let Some(i) = l {
            if i == ancestor {
                return true;
            }
            l = self.parents[i];
        }
        false
    }

    /// For each `q` entry, whether it moves `link` (its joint, or a joint mimicking it, lies
    /// on the path from the root to `link`).
    pub fn chain_mask(&self, link: usize) -> Vec<bool> {
        let mut mask = vec![false; self.dof()];
        for (i, on) in self.chain_links(link).into_iter().enumerate() {
            if let (true, Some(k)) = (on, self.q_index[i]) {
                mask[k] = true;
            }
        }
        mask
    }

    /// Which links are on the chain from the root to `link` (`link` included), one entry
    /// per link.
    pub fn chain_links(&self, link: usize) -> Vec<bool> {
        let mut on = vec![false; self.num_links()];
        for &i in self.chain(link) {
            on[i] = true;
        }
        on
    }

    /// The links from the root to `link` (both included), root first.
    ///
    /// Panics if `link` is out of range.
    pub fn chain(&self, link: usize) -> &[usize] {
        &self.chain_flat[self.chain_offsets[link]..self.chain_offsets[link + 1]]
    }

    /// The middle of each `q` entry's range (0 for unbounded entries).
    pub fn q_mid(&self) -> Vec<f64> {
        self.q_limits()
            .map(|l| {
                if l.is_bounded() {
                    0.5 * (l.lower + l.upper)
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// urdf-rs at one boundary: its error text plus the file; a panic inside it (not seen on
/// our inputs, but its XML layer is old) becomes an error too.
fn parse_urdf(xml: &str, path: &Path) -> Result<urdf_rs::Robot> {
    let parsed = std::panic::catch_unwind(|| urdf_rs::read_from_string(xml));
    match parsed {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(Error::Urdf {
            path: path.to_path_buf(),
            message: e.to_string(),
        }),
        Err(_) => Err(Error::Urdf {
            path: path.to_path_buf(),
            message: "the URDF parser panicked on this document".to_string(),
        }),
    }
}

fn build(
    urdf: &urdf_rs::Robot,
    path: &Path,
    base: &Path,
    package_root: Option<&Path>,
    warnings: &mut Vec<String>,
) -> Result<Robot> {
    if urdf.links.is_empty() {
        let robot = if urdf.name.is_empty() {
            "<robot> (which has no name either)".to_string()
        } else {
            format!("robot '{}'", urdf.name)
        };
        return Err(Error::Urdf {
            path: path.to_path_buf(),
            message: format!("{robot} has no <link>"),
        });
    }
    let names = Names::of(urdf, path)?;
    let (parent_joint, children) = joint_tree(urdf, &names.links, path)?;
    let order = topological_order(urdf, &names.links, &parent_joint, &children, path)?;
    let mut new_index = vec![0usize; urdf.links.len()];
    for (k, &l) in order.iter().enumerate() {
        new_index[l] = k;
    }
    let joints = Joints::of(
        urdf,
        &order,
        &new_index,
        &names,
        &parent_joint,
        path,
        warnings,
    )?;
    let (inertials, collisions, collision_ranges) =
        link_geometry(urdf, &order, path, base, package_root, warnings)?;

    let link_names: Vec<String> = order.iter().map(|&l| urdf.links[l].name.clone()).collect();
    let link_lookup = link_names
        .iter()
        .enumerate()
        .map(|(i, s)| (s.clone(), i))
        .collect();
    let joint_lookup = joints
        .names
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.as_ref().map(|s| (s.clone(), i)))
        .collect();
    let (chain_flat, chain_offsets) = chains(&joints.parents);
    Ok(Robot {
        name: urdf.name.clone(),
        source: path.to_path_buf(),
        urdf: "".into(),
        link_names,
        parents: joints.parents,
        joint_names: joints.names,
        kinds: joints.kinds,
        origins: joints.origins,
        axes: joints.axes,
        limits: joints.limits,
        q_index: joints.q_index,
        mimic: joints.mimic,
        q_links: joints.q_links,
        inertials,
        collisions,
        collision_ranges,
        chain_flat,
        chain_offsets,
        link_lookup,
        joint_lookup,
        warnings: Vec::new(),
    })
}

/// Every link's chain from the root (root first), flattened, and where each one starts.
fn chains(parents: &[Option<usize>]) -> (Vec<usize>, Vec<usize>) {
    let mut flat = Vec::new();
    let mut offsets = vec![0];
    for i in 0..parents.len() {
        let start = flat.len();
        let mut l = Some(i);
        while let Some(j) = l {
            flat.push(j);
            l = parents[j];
        }
        flat[start..].reverse();
        offsets.push(flat.len());
    }
    (flat, offsets)
}

/// The URDF indices of the links and of the joints by name. Errors: a name used twice.
struct Names<'u> {
    links: HashMap<&'u str, usize>,
    joints: HashMap<&'u str, usize>,
}

impl<'u> Names<'u> {
    fn of(urdf: &'u urdf_rs::Robot, path: &Path) -> Result<Names<'u>> {
        let mut links: HashMap<&str, usize> = HashMap::new();
        for (i, l) in urdf.links.iter().enumerate() {
            if links.insert(l.name.as_str(), i).is_some() {
                return Err(Error::DuplicateName {
                    path: path.to_path_buf(),
                    kind: "link",
                    name: l.name.clone(),
                });
            }
        }
        let mut joints: HashMap<&str, usize> = HashMap::new();
        for (j, joint) in urdf.joints.iter().enumerate() {
            if joints.insert(joint.name.as_str(), j).is_some() {
                return Err(Error::DuplicateName {
                    path: path.to_path_buf(),
                    kind: "joint",
                    name: joint.name.clone(),
                });
            }
        }
        Ok(Names { links, joints })
    }
}

/// The parent joint of each link and each link's child joints (URDF indices).
type JointTree = (Vec<Option<usize>>, Vec<Vec<usize>>);

/// The parent joint of each link (URDF link index) and each link's child joints. Errors:
/// a joint naming an unknown link, a link with two parents.
fn joint_tree(
    urdf: &urdf_rs::Robot,
    by_name: &HashMap<&str, usize>,
    path: &Path,
) -> Result<JointTree> {
    let p = || path.to_path_buf();
    let n = urdf.links.len();
    let mut parent_joint: Vec<Option<usize>> = vec![None; n];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (j, joint) in urdf.joints.iter().enumerate() {
        let find = |name: &str, role: &'static str| {
            by_name
                .get(name)
                .copied()
                .ok_or_else(|| Error::UnknownLink {
                    path: p(),
                    joint: joint.name.clone(),
                    role,
                    link: name.to_string(),
                })
        };
        let parent = find(&joint.parent.link, "parent")?;
        let child = find(&joint.child.link, "child")?;
        if let Some(other) = parent_joint[child] {
            return Err(Error::SeveralParents {
                path: p(),
                link: joint.child.link.clone(),
                joints: vec![urdf.joints[other].name.clone(), joint.name.clone()],
            });
        }
        parent_joint[child] = Some(j);
        children[parent].push(j);
    }
    Ok((parent_joint, children))
}

/// The URDF link indices in topological order from the root (breadth first, children in
/// document order). Errors: a cycle, several roots.
fn topological_order(
    urdf: &urdf_rs::Robot,
    by_name: &HashMap<&str, usize>,
    parent_joint: &[Option<usize>],
    children: &[Vec<usize>],
    path: &Path,
) -> Result<Vec<usize>> {
    let n = urdf.links.len();
    let roots: Vec<usize> = (0..n).filter(|&i| parent_joint[i].is_none()).collect();
    let mut order: Vec<usize> = Vec::with_capacity(n);
    let mut seen = vec![false; n];
    for &r in &roots {
        order.push(r);
        seen[r] = true;
    }
    let mut head = 0;
    while head < order.len() {
        let l = order[head];
        head += 1;
        for &j in &children[l] {
            let c = by_name[urdf.joints[j].child.link.as_str()];
            if !seen[c] {
                seen[c] = true;
                order.push(c);
            }
        }
    }
    if order.len() < n {
        return Err(Error::KinematicCycle {
            path: path.to_path_buf(),
            links: (0..n)
                .filter(|&i| !seen[i])
                .map(|i| urdf.links[i].name.clone())
                .collect(),
        });
    }
    if roots.len() > 1 {
        return Err(Error::SeveralRoots {
            path: path.to_path_buf(),
            roots: roots.iter().map(|&i| urdf.links[i].name.clone()).collect(),
        });
    }
    Ok(order)
}

/// The per-link joint arrays of [`Robot`], in topological order.
struct Joints {
    parents: Vec<Option<usize>>,
    names: Vec<Option<String>>,
    kinds: Vec<JointKind>,
    origins: Vec<Isometry3<f64>>,
    axes: Vec<Unit<Vector3<f64>>>,
    limits: Vec<JointLimits>,
    q_index: Vec<Option<usize>>,
    mimic: Vec<(f64, f64)>,
    q_links: Vec<usize>,
}

impl Joints {
    /// Each link's parent joint (the root: a fixed joint at the identity); the independent
    /// movable joints get `q` indices in order, then the mimics take their target's.
    fn of(
        urdf: &urdf_rs::Robot,
        order: &[usize],
        new_index: &[usize],
        names: &Names<'_>,
        parent_joint: &[Option<usize>],
        path: &Path,
        warnings: &mut Vec<String>,
    ) -> Result<Joints> {
        let n = order.len();
        let mut js = Joints {
            parents: Vec::with_capacity(n),
            names: Vec::with_capacity(n),
            kinds: Vec::with_capacity(n),
            origins: Vec::with_capacity(n),
            axes: Vec::with_capacity(n),
            limits: Vec::with_capacity(n),
            q_index: vec![None; n],
            mimic: vec![(1.0, 0.0); n],
            q_links: Vec::new(),
        };
        let mut mimics_pending: Vec<(usize, &urdf_rs::Joint, &urdf_rs::Mimic)> = Vec::new();
        for (k, &l) in order.iter().enumerate() {
            let Some(j) = parent_joint[l] else {
                js.parents.push(None);
                js.names.push(None);
                js.kinds.push(JointKind::Fixed);
                js.origins.push(Isometry3::identity());
                js.axes.push(Vector3::z_axis());
                js.limits.push(JointLimits::NONE);
                continue;
            };
            let joint = &urdf.joints[j];
            js.parents
                .push(Some(new_index[names.links[joint.parent.link.as_str()]]));
            js.names.push(Some(joint.name.clone()));
            js.origins.push(pose_to_isometry(&joint.origin));
            let kind = joint_kind(joint, path)?;
            js.kinds.push(kind);
            js.axes.push(joint_axis(joint, kind, path)?);
            js.limits.push(joint_limits(joint, kind, path, warnings)?);
            if kind.is_movable() {
                let known = |m: &&urdf_rs::Mimic| names.joints.contains_key(m.joint.as_str());
                if let Some(m) = joint.mimic.as_ref().filter(|m| !known(m)) {
                    warnings.push(format!(
                        "joint '{}' mimics '{}', which the document does not have: the mimic \
                         is ignored and the joint is independent",
                        joint.name, m.joint
                    ));
                }
                if let Some(m) = joint.mimic.as_ref().filter(known) {
                    mimics_pending.push((k, joint, m));
                } else {
                    js.q_index[k] = Some(js.q_links.len());
                    js.q_links.push(k);
                }
            }
        }
        // Only the independent joints have a `q` index so far.
        let independent = js.q_index.clone();
        for (k, joint, m) in mimics_pending {
            let tj = names.joints[m.joint.as_str()];
            let t = new_index[names.links[urdf.joints[tj].child.link.as_str()]];
            let Some(qi) = independent[t] else {
                return Err(Error::UnsupportedJoint {
                    path: path.to_path_buf(),
                    joint: joint.name.clone(),
                    what: format!("mimics '{}', which is fixed or itself a mimic", m.joint),
                });
            };
            js.q_index[k] = Some(qi);
            js.mimic[k] = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
        }
        Ok(js)
    }
}

/// The kind of a joint. Errors: floating, planar and spherical joints.
fn joint_kind(joint: &urdf_rs::Joint, path: &Path) -> Result<JointKind> {
    let unsupported = |what: &str| Error::UnsupportedJoint {
        path: path.to_path_buf(),
        joint: joint.name.clone(),
        what: what.to_string(),
    };
    Ok(match joint.joint_type {
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        urdf_rs::JointType::Revolute => JointKind::Revolute,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        urdf_rs::JointType::Prismatic => JointKind::Prismatic,
        urdf_rs::JointType::Floating => return Err(unsupported("floating joints")),
        urdf_rs::JointType::Planar => return Err(unsupported("planar joints")),
        urdf_rs::JointType::Spherical => return Err(unsupported("spherical joints")),
    })
}

/// The unit axis of a movable joint (`z` for a fixed one). Errors: a zero or non-finite
/// axis on a movable joint.
fn joint_axis(joint: &urdf_rs::Joint, kind: JointKind, path: &Path) -> Result<Unit<Vector3<f64>>> {
    let a = joint.axis.xyz.0;
    let v = Vector3::new(a[0], a[1], a[2]);
    let norm = v.norm();
    if !kind.is_movable() {
        return Ok(Vector3::z_axis());
    }
    if !(norm.is_finite() && norm > 1e-12) {
        return Err(Error::ZeroAxis {
            path: path.to_path_buf(),
            joint: joint.name.clone(),
            axis: a,
        });
    }
    Ok(Unit::new_unchecked(v / norm))
}

/// The links' inertials, their collisions, and each link's range of those.
type LinkGeometry = (Vec<Inertial>, Vec<Collision>, Vec<Range<usize>>);

/// The inertials and collision geometry of the links in `order`, with each link's range
/// of collisions; one warning for all mesh paths read the same tolerant way (a file has
/// hundreds).
fn link_geometry(
    urdf: &urdf_rs::Robot,
    order: &[usize],
    path: &Path,
    base: &Path,
    package_root: Option<&Path>,
    warnings: &mut Vec<String>,
) -> Result<LinkGeometry> {
    let n = order.len();
    let mut inertials = Vec::with_capacity(n);
    let mut collisions = Vec::new();
    let mut collision_ranges = Vec::with_capacity(n);
    let mut mesh_notes = Vec::new();
    for (k, &l) in order.iter().enumerate() {
        let link = &urdf.links[l];
        let i = &link.inertial;
        let t = &i.inertia;
        inertials.push(Inertial {
            mass: i.mass.value,
            origin: pose_to_isometry(&i.origin),
            inertia: Matrix3::new(
                t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
            ),
        });
        let start = collisions.len();
        for c in &link.collision {
            let shape = shape_of(
                &c.geometry,
                &link.name,
                path,
                base,
                package_root,
                &mut mesh_notes,
            )?;
            collisions.push(Collision {
                link: k,
                name: c.name.clone(),
                origin: pose_to_isometry(&c.origin),
                shape,
            });
        }
        collision_ranges.push(start..collisions.len());
    }
    match mesh_notes.len() {
        0 => {}
        1 => warnings.push(format!("collision mesh {}", mesh_notes[0])),
        k => warnings.push(format!(
            "{k} collision mesh paths have three slashes after 'package:' and are read as \
             package://pkg/...; the first: {}",
            mesh_notes[0]
        )),
    }
    Ok((inertials, collisions, collision_ranges))
}

/// The limits of a joint of `kind`. urdf-rs gives all zeros for a missing `<limit>` (URDF
/// 1.0/1.1 and 1.2 alike), so a revolute or prismatic joint with an all-zero one is taken as
/// unbounded, with a warning; a zero range (`lower == upper`) is kept, with a warning.
fn joint_limits(
    joint: &urdf_rs::Joint,
    kind: JointKind,
    path: &Path,
    warnings: &mut Vec<String>,
) -> Result<JointLimits> {
    let lim = &joint.limit;
    let kind_name = match kind {
        JointKind::Fixed => return Ok(JointLimits::NONE),
        JointKind::Continuous => {
            return Ok(JointLimits {
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
                velocity: lim.velocity,
                effort: lim.effort,
            });
        }
        JointKind::Revolute => "revolute",
        JointKind::Prismatic => "prismatic",
    };
    let all_zero = lim.lower == 0.0 && lim.upper == 0.0 && lim.velocity == 0.0 && lim.effort == 0.0;
    if all_zero {
        warnings.push(format!(
            "{kind_name} joint '{}' has no <limit> (or an all-zero one): its position is taken \
             as unbounded",
            joint.name
        ));
        return Ok(JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: 0.0,
            effort: 0.0,
        });
    }
    if lim.lower.is_nan() || lim.upper.is_nan() || lim.lower > lim.upper {
        return Err(Error::Urdf {
            path: path.to_path_buf(),
            message: format!(
                "joint '{}': lower limit {} above upper limit {}",
                joint.name, lim.lower, lim.upper
            ),
        });
    }
    if lim.lower == lim.upper {
        warnings.push(format!(
            "{kind_name} joint '{}' has the position range {}..{} (a <limit> without lower and \
             upper reads as 0..0): it cannot move within its limits",
            joint.name, lim.lower, lim.upper
        ));
    }
    Ok(JointLimits {
        lower: lim.lower,
        upper: lim.upper,
        velocity: lim.velocity,
        effort: lim.effort,
    })
}

/// The shape of a collision element of `link`; a mesh path read with a tolerance adds its
/// note to `mesh_notes`.
fn shape_of(
    g: &urdf_rs::Geometry,
    link: &str,
    path: &Path,
    base: &Path,
    package_root: Option<&Path>,
    mesh_notes: &mut Vec<String>,
) -> Result<Shape> {
    let bad = |what: String| Error::Urdf {
        path: path.to_path_buf(),
        message: format!("link '{link}': {what}"),
    };
    let positive = |v: f64| v.is_finite() && v > 0.0;
    Ok(match g {
        urdf_rs::Geometry::Box { size } => {
            let s = size.0;
            if !s.iter().all(|&v| positive(v)) {
                return Err(bad(format!("box size {s:?} must be positive")));
            }
            Shape::Box {
                half_extents: Vector3::new(s[0], s[1], s[2]) * 0.5,
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => {
            if !(positive(*radius) && positive(*length)) {
                return Err(bad(format!(
                    "cylinder radius {radius} and length {length} must be positive"
                )));
            }
            Shape::Cylinder {
                radius: *radius,
                length: *length,
            }
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            if !(positive(*radius) && length.is_finite() && *length >= 0.0) {
                return Err(bad(format!(
                    "capsule radius {radius} must be positive and length {length} not negative"
                )));
            }
            Shape::Capsule {
                radius: *radius,
                length: *length,
            }
        }
        urdf_rs::Geometry::Sphere { radius } => {
            if !positive(*radius) {
                return Err(bad(format!("sphere radius {radius} must be positive")));
            }
            Shape::Sphere { radius: *radius }
        }
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = scale.map(|s| s.0).unwrap_or([1.0; 3]);
            let (resolved, note) =
                resolve_mesh_path(filename, base, package_root).map_err(|message| Error::Mesh {
                    path: path.to_path_buf(),
                    link: link.to_string(),
                    filename: filename.clone(),
                    resolved: PathBuf::from(filename),
                    message,
                })?;
            mesh_notes.extend(note);
            let site = MeshSite { urdf: path, link };
            Shape::Mesh(Arc::new(load_mesh(site, filename, &resolved, scale)?))
        }
    })
}
