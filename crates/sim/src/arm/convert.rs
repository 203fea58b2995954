//! The one f32 boundary of the arm world: f64 nalgebra (kinematics, scene, reports) to and
//! from the f32 glam types of parry3d 0.31 / rapier3d 0.36 (`glamx::Pose3`, `glam::Vec3`,
//! `glam::Quat`, glam 0.33).
//!
//! Everything that crosses into parry or rapier goes through these functions; no other module
//! of `arm` casts to `f32`. The conversions are written out field by field (a few ns per pose;
//! no `convert-glam033` feature needed): a pose is its translation and its unit quaternion,
//! each component rounded to the nearest `f32`. Shapes: our URDF primitives become parry shapes
//! with the same extents; parry's cylinder runs along its y axis, URDF's along z, so
//! [`shape`] returns the extra local rotation that puts the parry cylinder on z.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Vector};
use parry3d::shape::SharedShape;

use super::model::Shape;

/// An f64 pose as a parry/rapier pose (f32).
#[inline]
pub fn pose(iso: &Isometry3<f64>) -> Pose {
    let t = &iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        glam_quat(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// A parry/rapier pose (f32) as an f64 pose (the quaternion renormalised in f64).
#[inline]
pub fn isometry(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}

/// An f64 vector as a parry vector.
#[inline]
pub fn vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// An f64 point as a parry vector (parry 0.31 has no separate point type).
#[inline]
pub fn point(p: &Point3<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

/// A parry vector as an f64 vector.
#[inline]
pub fn vector3(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// A parry vector as an f64 point.
#[inline]
pub fn point3(v: Vector) -> Point3<f64> {
    Point3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// An f64 length as parry's scalar.
#[inline]
pub fn real(x: f64) -> f32 {
    x as f32
}

/// Parry's scalar as f64.
#[inline]
pub fn real64(x: f32) -> f64 {
    x as f64
}

#[inline]
fn glam_quat(x: f32, y: f32, z: f32, w: f32) -> parry3d::math::Rotation {
    parry3d::math::Rotation::from_xyzw(x, y, z, w).normalize()
}

/// A model shape as a parry shape, with the rotation (shape frame to parry shape frame) to
/// compose after the collision origin: identity except for cylinders (parry's run along y,
/// ours along z: a quarter turn about x). A mesh becomes the convex hull of its vertices;
/// `None` when the hull is degenerate (fewer than 4 non-coplanar vertices) or an extent is not
/// finite and positive.
pub fn shape(s: &Shape) -> Option<(SharedShape, Isometry3<f64>)> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    let id = Isometry3::identity();
    match s {
        Shape::Box { half_extents: h } => (ok(h.x) && ok(h.y) && ok(h.z))
            .then(|| (SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32), id)),
        Shape::Sphere { radius } => ok(*radius).then(|| (SharedShape::ball(*radius as f32), id)),
        Shape::Capsule { radius, length } => (ok(*radius) && length.is_finite() && *length >= 0.0)
            .then(|| {
                (
                    SharedShape::capsule_z(0.5 * *length as f32, *radius as f32),
                    id,
                )
            }),
        Shape::Cylinder { radius, length } => (ok(*radius) && ok(*length)).then(|| {
            (
                SharedShape::cylinder(0.5 * *length as f32, *radius as f32),
                Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
            )
        }),
        Shape::Mesh(mesh) => {
            let pts: Vec<Vector> = mesh.vertices.iter().map(point).collect();
            SharedShape::convex_hull(&pts).map(|s| (s, id))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_round_trip() {
        let iso = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.4, 0.5, -0.6));
        let back = isometry(&pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        // Same action on a point.
        let p = Point3::new(0.3, 0.2, -0.1);
        let a = iso * p;
        let b = pose(&iso) * point(&p);
        assert!((point3(b) - a).norm() < 1e-6);
    }

    #[test]
    fn cylinder_runs_along_z() {
        let (s, fix) = shape(&Shape::Cylinder {
            radius: 0.1,
            length: 1.0,
        })
        .unwrap();
        let aabb = s.compute_aabb(&pose(&fix));
        assert!((aabb.maxs.z - 0.5).abs() < 1e-6 && (aabb.maxs.y - 0.1).abs() < 1e-6);
    }
}
