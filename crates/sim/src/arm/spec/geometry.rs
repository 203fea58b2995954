//! What an object spec describes, as the simulator's types: shapes with their friction,
//! mate frames, the symmetry group, the reference grasp, the extents it rests on.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::symmetry::rotation_group;
use super::{MateRole, ObjectSpec, Origin, PoseSpec, ShapeSpec};
use crate::arm::model::Shape;

/// A problem below an object: the key below it and what is wrong.
pub(crate) type Fault = (String, String);

/// How far a quaternion's norm may be from 1 before it is an error rather than rounding.
const UNIT_TOLERANCE: f64 = 1e-6;

impl PoseSpec {
    /// The pose as an isometry. Errors: both `rpy` and `quat`, a quaternion that is not of
    /// unit length (within 1e-6), a value that is not finite.
    pub fn isometry(&self) -> std::result::Result<Isometry3<f64>, Fault> {
        if self.xyz.iter().any(|v| !v.is_finite()) {
            return Err(("xyz".into(), format!("{:?} is not finite", self.xyz)));
        }
        let rotation = match (self.rpy, self.quat) {
            (Some(_), Some(_)) => {
                return Err(("quat".into(), "give rpy or quat, not both".into()));
            }
            (Some(r), None) => {
                if r.iter().any(|v| !v.is_finite()) {
                    return Err(("rpy".into(), format!("{r:?} is not finite")));
                }
                UnitQuaternion::from_euler_angles(r[0], r[1], r[2])
            }
            (None, Some(q)) => {
                let q = Quaternion::new(q[3], q[0], q[1], q[2]);
                let n = q.norm();
                if !(n.is_finite() && (n - 1.0).abs() <= UNIT_TOLERANCE) {
                    return Err((
                        "quat".into(),
                        format!("[x, y, z, w] must have unit length (its length is {n})"),
                    ));
                }
                UnitQuaternion::from_quaternion(q)
            }
            (None, None) => UnitQuaternion::identity(),
        };
        Ok(Isometry3::from_parts(
            Translation3::from(Vector3::from(self.xyz)),
            rotation,
        ))
    }
}

/// A mate of an object, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct MateFrame {
    /// Its name.
    pub name: String,
    /// Male (locks to a female mate) or female.
    pub male: bool,
    /// The face frame in the object's frame (origin on the face, z out of it).
    pub frame: Isometry3<f64>,
    /// Turns about the normal by multiples of `2 pi / twist` lock.
    pub twist: u32,
    /// Largest distance that locks (m).
    pub distance: f64,
    /// Largest angle that locks (rad).
    pub angle: f64,
}

/// An object spec resolved into the simulator's types.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectGeometry {
    /// Shapes in the object's frame, each with its friction.
    pub shapes: Vec<(Isometry3<f64>, Shape, f64)>,
    /// Mates.
    pub mates: Vec<MateFrame>,
    /// Rotations that leave it unchanged (object frame), identity first.
    pub symmetry: Vec<UnitQuaternion<f64>>,
    /// The reference grasp (end frame in the object's frame), if it has one.
    pub grasp: Option<Isometry3<f64>>,
    /// Lower and upper corners of its shapes' bounding box in its own frame.
    pub extent: (Point3<f64>, Point3<f64>),
}

impl ObjectGeometry {
    /// Height of its centre above the surface it rests upright on (its frame's depth below
    /// the centre).
    pub fn rest_height(&self) -> f64 {
        -self.extent.0.z
    }

    /// Height of its top above its centre.
    pub fn top_height(&self) -> f64 {
        self.extent.1.z
    }

    /// Radius of its footprint about its centre: the farthest corner of its bounding box
    /// from its z axis.
    pub fn footprint_radius(&self) -> f64 {
        let (lo, hi) = self.extent;
        let x = lo.x.abs().max(hi.x.abs());
        let y = lo.y.abs().max(hi.y.abs());
        x.hypot(y)
    }
}

fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

fn shape_of(s: &ShapeSpec, origin: &Origin, object: &str) -> std::result::Result<Shape, Fault> {
    let kinds = [
        s.cuboid.is_some(),
        s.cylinder.is_some(),
        s.capsule.is_some(),
        s.sphere.is_some(),
        s.mesh.is_some(),
    ];
    match kinds.iter().filter(|&&k| k).count() {
        1 => {}
        0 => {
            return Err((
                String::new(),
                "give one of box, cylinder, capsule, sphere, mesh".into(),
            ));
        }
        _ => {
            return Err((
                String::new(),
                "give only one of box, cylinder, capsule, sphere, mesh".into(),
            ));
        }
    }
    if s.scale.is_some() && s.mesh.is_none() {
        return Err(("scale".into(), "only a mesh has a scale".into()));
    }
    if let Some(b) = s.cuboid {
        if !b.iter().all(|&v| positive(v)) {
            return Err(("box".into(), format!("{b:?}: sizes must be positive")));
        }
        return Ok(Shape::Box {
            half_extents: Vector3::from(b) * 0.5,
        });
    }
    if let Some([radius, length]) = s.cylinder {
        if !(positive(radius) && positive(length)) {
            return Err((
                "cylinder".into(),
                format!("[{radius}, {length}]: radius and length must be positive"),
            ));
        }
        return Ok(Shape::Cylinder { radius, length });
    }
    if let Some([radius, length]) = s.capsule {
        if !(positive(radius) && length.is_finite() && length >= 0.0) {
            return Err((
                "capsule".into(),
                format!("[{radius}, {length}]: radius must be positive, length not negative"),
            ));
        }
        return Ok(Shape::Capsule { radius, length });
    }
    if let Some(radius) = s.sphere {
        if !positive(radius) {
            return Err(("sphere".into(), format!("{radius}: must be positive")));
        }
        return Ok(Shape::Sphere { radius });
    }
    let filename = s.mesh.as_deref().expect("one kind is given");
    let scale = s.scale.unwrap_or([1.0; 3]);
    if !scale.iter().all(|&v| positive(v)) {
        return Err((
            "scale".into(),
            format!("{scale:?}: factors must be positive"),
        ));
    }
    let file = std::path::Path::new(filename);
    let resolved = if file.is_absolute() {
        file.to_path_buf()
    } else {
        origin.base.join(file)
    };
    let site = crate::arm::mesh::MeshSite {
        urdf: &origin.path,
        link: object,
    };
    crate::arm::mesh::load_mesh(site, filename, &resolved, scale)
        .map(|m| Shape::Mesh(std::sync::Arc::new(m)))
        .map_err(|e| ("mesh".into(), e.to_string()))
}

fn corners(shape: &Shape) -> Vec<Point3<f64>> {
    let boxed = |h: Vector3<f64>| {
        (0..8)
            .map(|k| {
                Point3::new(
                    if k & 1 == 0 { -h.x } else { h.x },
                    if k & 2 == 0 { -h.y } else { h.y },
                    if k & 4 == 0 { -h.z } else { h.z },
                )
            })
            .collect()
    };
    match shape {
        Shape::Box { half_extents } => boxed(*half_extents),
        Shape::Cylinder { radius, length } => boxed(Vector3::new(*radius, *radius, 0.5 * length)),
        Shape::Capsule { radius, length } => {
            boxed(Vector3::new(*radius, *radius, 0.5 * length + radius))
        }
        Shape::Sphere { radius } => boxed(Vector3::repeat(*radius)),
        Shape::Mesh(m) => m.vertices.clone(),
    }
}

impl ObjectSpec {
    /// The object in the simulator's types; mesh files are read relative to `origin`'s
    /// folder. Errors give the key below the object.
    pub fn geometry(&self, origin: &Origin) -> std::result::Result<ObjectGeometry, Fault> {
        if self.shapes.is_empty() {
            return Err(("shapes".into(), "an object needs at least one shape".into()));
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return Err(("friction".into(), format!("{} must be >= 0", self.friction)));
        }
        if !self.fixed && !positive(self.mass) {
            return Err((
                "mass".into(),
                format!("{} must be positive (or the object fixed)", self.mass),
            ));
        }
        if !(self.angular_damping.is_finite() && self.angular_damping >= 0.0) {
            return Err((
                "angular_damping".into(),
                format!("{} must be >= 0", self.angular_damping),
            ));
        }
        let mut shapes = Vec::with_capacity(self.shapes.len());
        let mut lo = Point3::from(Vector3::repeat(f64::INFINITY));
        let mut hi = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
        for (i, s) in self.shapes.iter().enumerate() {
            let at = |(k, m): Fault| {
                let key = if k.is_empty() {
                    format!("shapes[{i}]")
                } else {
                    format!("shapes[{i}].{k}")
                };
                (key, m)
            };
            let shape = shape_of(s, origin, &self.name).map_err(at)?;
            let pose = s.pose().isometry().map_err(at)?;
            let friction = s.friction.unwrap_or(self.friction);
            if !(friction.is_finite() && friction >= 0.0) {
                return Err((
                    format!("shapes[{i}].friction"),
                    format!("{friction} must be >= 0"),
                ));
            }
            for c in corners(&shape) {
                let p = pose * c;
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
            shapes.push((pose, shape, friction));
        }
        let symmetry = rotation_group(&self.symmetry).map_err(|(k, m)| {
            let key = if k.is_empty() {
                "symmetry".to_string()
            } else {
                format!("symmetry.{k}")
            };
            (key, m)
        })?;
        let grasp = self
            .grasp
            .as_ref()
            .map(|g| g.isometry().map_err(|(k, m)| (format!("grasp.{k}"), m)))
            .transpose()?;
        if let Some(w) = self.grasp_width {
            if !positive(w) {
                return Err(("grasp_width".into(), format!("{w} must be positive")));
            }
        }
        let mut mates = Vec::with_capacity(self.mates.len());
        for (i, m) in self.mates.iter().enumerate() {
            let frame = m
                .pose()
                .isometry()
                .map_err(|(k, msg)| (format!("mates[{i}].{k}"), msg))?;
            if m.twist == 0 {
                return Err((format!("mates[{i}].twist"), "must be at least 1".into()));
            }
            if !positive(m.distance) {
                return Err((
                    format!("mates[{i}].distance"),
                    format!("{} must be positive", m.distance),
                ));
            }
            if !positive(m.angle) {
                return Err((
                    format!("mates[{i}].angle"),
                    format!("{} must be positive", m.angle),
                ));
            }
            if self.mates[..i].iter().any(|o| o.name == m.name) {
                return Err((
                    format!("mates[{i}].name"),
                    format!("a second mate named '{}'", m.name),
                ));
            }
            mates.push(MateFrame {
                name: m.name.clone(),
                male: m.role == MateRole::Male,
                frame,
                twist: m.twist,
                distance: m.distance,
                angle: m.angle,
            });
        }
        if let Some(p) = &self.placement {
            for (key, r) in [("x", p.x), ("y", p.y), ("yaw", p.yaw)] {
                if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                    return Err((
                        format!("placement.{key}"),
                        format!("{r:?} is not a range [low, high]"),
                    ));
                }
            }
        }
        Ok(ObjectGeometry {
            shapes,
            mates,
            symmetry,
            grasp,
            extent: (lo, hi),
        })
    }
}
