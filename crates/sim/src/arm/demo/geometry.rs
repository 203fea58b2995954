//! The demonstrator's geometry: top-down grasps of object 0, where a link lies mated to
//! the node, the sander over the vise.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::task::Task;
use super::workcell::{
    LINK_END, LINK_SIZE, NODE_SIZE, ObjectKind, SANDER_BODY, SANDER_HANDLE, TABLE_TOP, VISE_SIZE,
    Workcell,
};

/// Grasp point of the sander in its frame: on the handle's axis, 0.135 above the centre
/// (the palm, 0.025 above the grasp frame, clears the handle's top at 0.15).
pub const SANDER_GRASP_Z: f64 = 0.135;

fn rot_from_columns(x: Vector3<f64>, y: Vector3<f64>, z: Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The reference grasp of an object kind, in its canonical frame: top down (grasp z along
/// the object's -z), the fingers closing along the object's x (node: along y, across the
/// link that lies along the node's +x).
pub(super) fn reference_grasp(kind: ObjectKind) -> UnitQuaternion<f64> {
    match kind {
        ObjectKind::Node => rot_from_columns(-Vector3::x(), Vector3::y(), -Vector3::z()),
        _ => rot_from_columns(Vector3::y(), Vector3::x(), -Vector3::z()),
    }
}

/// Kinds of object 0 and object 1 of a task.
pub(super) fn task_kinds(task: Task) -> [ObjectKind; 2] {
    match task {
        Task::Assembly => [ObjectKind::Link, ObjectKind::Node],
        Task::Workshop => [ObjectKind::Sander, ObjectKind::Vise],
    }
}

/// Half the width the jaw holds object 0 at (link: half its side, sander: the handle's
/// radius).
pub(super) fn hold_half_width(task: Task) -> f64 {
    match task {
        Task::Assembly => 0.5 * LINK_SIZE[0],
        Task::Workshop => SANDER_HANDLE[0],
    }
}

/// Grasp point of object 0 in its frame.
pub(super) fn grasp_point(task: Task) -> Vector3<f64> {
    match task {
        Task::Assembly => Vector3::zeros(),
        Task::Workshop => Vector3::new(0.0, 0.0, SANDER_GRASP_Z),
    }
}

/// The symmetric top-down grasp of object 0 (at `object`) nearest the orientation of `ee`.
pub fn nearest_grasp(task: Task, object: &Isometry3<f64>, ee: &Isometry3<f64>) -> Isometry3<f64> {
    let kind = task_kinds(task)[0];
    // Only turns about the vertical keep a top-down grasp top down: use the yaw-symmetric
    // candidates of the object's frame.
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    let reference = reference_grasp(kind);
    let mut best: Option<(f64, Isometry3<f64>)> = None;
    for s in [UnitQuaternion::identity(), rz] {
        for g in [UnitQuaternion::identity(), rz] {
            let r = object.rotation * s * reference * g;
            let score = (r.inverse() * ee.rotation)
                .to_rotation_matrix()
                .matrix()
                .trace();
            if best.as_ref().is_none_or(|(b, _)| score > *b + 1e-12) {
                let p = object * Point3::from(grasp_point(task));
                best = Some((
                    score,
                    Isometry3::from_parts(Translation3::from(p.coords), r),
                ));
            }
        }
    }
    best.expect("candidates").1
}

/// A male end of a link at `link` within `dist` of a node face at `node`, normals opposed
/// within `angle` and twist within `angle` of a multiple of 90 degrees: the link's pose
/// frame in the base frame snapped to the mate, if any.
pub fn mate_check(
    link: &Isometry3<f64>,
    node: &Isometry3<f64>,
    dist: f64,
    angle: f64,
) -> Option<Isometry3<f64>> {
    for male in ObjectKind::Link.mates() {
        let m = link * male.frame;
        for face in ObjectKind::Node.mates() {
            let f = node * face.frame;
            let rel = f.inverse() * m;
            if rel.translation.vector.norm() > dist {
                continue;
            }
            let zm = rel.rotation * Vector3::z();
            if zm.angle(&-Vector3::z()) > angle {
                continue;
            }
            let xm = rel.rotation * Vector3::x();
            let twist = xm.y.atan2(xm.x);
            let k = (twist / FRAC_PI_2).round();
            if (twist - k * FRAC_PI_2).abs() > angle {
                continue;
            }
            let snapped = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k * FRAC_PI_2)
                * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
            // Link pose with its male frame exactly at f * snapped.
            return Some(
                f * Isometry3::from_parts(Translation3::identity(), snapped) * male.frame.inverse(),
            );
        }
    }
    None
}

/// Where a link at `link` lies when mated to the node at `node` the way the demonstrator
/// does it: on the horizontal node face toward the link, level on the table, with the end
/// that needs the least turn about z. Returns the mated link pose and the face's outward
/// normal (base frame).
pub fn mated_link_pose(
    link: &Isometry3<f64>,
    node: &Isometry3<f64>,
) -> (Isometry3<f64>, Vector3<f64>) {
    let n = node_side_faces(link, node)[0];
    (mated_link_pose_on(link, node, &n), n)
}

/// The outward normals (base frame) of the node's four horizontal faces, the one most
/// toward the link first, then in decreasing order of that.
pub(super) fn node_side_faces(link: &Isometry3<f64>, node: &Isometry3<f64>) -> [Vector3<f64>; 4] {
    let to_link = (link.translation.vector - node.translation.vector).xy();
    let mut faces =
        [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()].map(|a| node.rotation * a);
    faces.sort_by(|a, b| b.xy().dot(&to_link).total_cmp(&a.xy().dot(&to_link)));
    faces
}

/// Where a link at `link` lies when mated to the node at `node` on the horizontal face with
/// outward normal `n`: level on the table, with the end that needs the least turn about z.
pub(super) fn mated_link_pose_on(
    link: &Isometry3<f64>,
    node: &Isometry3<f64>,
    n: &Vector3<f64>,
) -> Isometry3<f64> {
    let n = *n;
    let axis = link.rotation * Vector3::y();
    let (mut best_delta, mut best_abs) = (0.0, f64::INFINITY);
    for e in [axis, -axis] {
        let delta = (e.x * -n.y - e.y * -n.x).atan2(e.x * -n.x + e.y * -n.y);
        if delta.abs() < best_abs {
            best_abs = delta.abs();
            best_delta = delta;
        }
    }
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), best_delta);
    let mut y = turn * axis;
    y.z = 0.0;
    let y = y.normalize();
    let z = Vector3::z();
    let centre = node.translation.vector + n * (0.5 * NODE_SIZE + LINK_END);
    Isometry3::from_parts(
        Translation3::new(
            centre.x,
            centre.y,
            TABLE_TOP + ObjectKind::Link.rest_height(),
        ),
        rot_from_columns(y.cross(&z), y, z),
    )
}

/// Whether the sander at `sander` is held above the vise of `cell` (object 1): its centre
/// over the vise's top face and its bottom above it.
pub(super) fn sander_above_vise(cell: &Workcell, sander: &Isometry3<f64>) -> bool {
    let vise = &cell.objects[1].pose;
    let local = vise.inverse() * Point3::from(sander.translation.vector);
    local.x.abs() < 0.5 * VISE_SIZE[0]
        && local.y.abs() < 0.5 * VISE_SIZE[1]
        && sander.translation.z - 0.5 * SANDER_BODY[2] > vise.translation.z + 0.5 * VISE_SIZE[2]
}
