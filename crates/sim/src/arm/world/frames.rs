//! Object frames under symmetry: the equivalent frame a feature is measured in, and the
//! grasp of an object nearest the end frame.

use nalgebra::{Isometry3, Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::arm::spec::FrameChoice;

/// What the frame functions need of an object: its symmetry, its reference grasp and how
/// its frame is chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectFrames {
    /// Rotations that leave the object unchanged, identity first.
    pub symmetry: Vec<UnitQuaternion<f64>>,
    /// The reference grasp in the object's frame (identity when it declares none).
    pub grasp: Isometry3<f64>,
    /// How a feature picks one of the equivalent frames.
    pub choose: FrameChoice,
}

fn rot_from_columns(x: Vector3<f64>, y: Vector3<f64>, z: Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

fn closeness(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    // The trace of `a^-1 b`'s rotation matrix, from -1 (half a turn apart) to 3 (the same):
    // `4 w^2 - 1` for the unit quaternion `a^-1 b`, whose scalar part `w` is the 4D dot
    // product of `a` and `b`. Four products in place of a quaternion product; and since
    // `dot(a, f^-1 b) = dot(f a, b)`, a candidate frame `f` costs one product for all the
    // variants it is scored against (`best_variant`).
    let w = a.coords.dot(&b.coords);
    4.0 * w * w - 1.0
}

/// The rotation of each gripper variant of `ee`: that of `ee * g`, bit for bit (formed once
/// for all the candidate frames it is scored against).
fn turned(ee: &Isometry3<f64>, gripper: &[UnitQuaternion<f64>]) -> Vec<UnitQuaternion<f64>> {
    gripper.iter().map(|g| ee.rotation * g).collect()
}

impl ObjectFrames {
    /// The object's canonical frame for a measured frame `ee` (both in the base frame) and
    /// the gripper-symmetric variant of `ee` to measure: `(object frame, measured frame)`.
    /// Of the candidates (the object's equivalent frames, or the one [`FrameChoice::FaceToward`]
    /// picks, times `gripper`'s variants of `ee`), the pair whose relative rotation is
    /// closest to the reference grasp wins.
    pub fn canonical(
        &self,
        object: &Isometry3<f64>,
        ee: &Isometry3<f64>,
        gripper: &[UnitQuaternion<f64>],
    ) -> (Isometry3<f64>, Isometry3<f64>) {
        // One pass, first best wins: this runs for every step of every rollout, so the
        // candidates are formed one at a time and the gripper's variants on the stack.
        let mut stack = [UnitQuaternion::identity(); 8];
        let heap: Vec<UnitQuaternion<f64>>;
        let turned: &[UnitQuaternion<f64>] = if gripper.len() <= stack.len() {
            for (t, g) in stack.iter_mut().zip(gripper) {
                *t = ee.rotation * g;
            }
            &stack[..gripper.len()]
        } else {
            heap = turned(ee, gripper);
            &heap
        };
        let mut best: Option<(f64, Isometry3<f64>, Isometry3<f64>)> = None;
        let mut consider = |f: &Isometry3<f64>| {
            let b = self.best_variant(f, ee, gripper, turned);
            if best.as_ref().is_none_or(|(s, _, _)| b.0 > *s + 1e-12) {
                best = Some(b);
            }
        };
        match self.choose {
            FrameChoice::NearestRotation => {
                for s in &self.symmetry {
                    consider(&Isometry3::from_parts(
                        object.translation,
                        object.rotation * s,
                    ));
                }
            }
            FrameChoice::FaceToward => consider(&faces_toward(object, ee)[0]),
        }
        let (_, f, e) = best.expect("at least one candidate");
        (f, e)
    }

    /// The `rank`-th nearest of the object's equivalent frames (0: [`ObjectFrames::canonical`]),
    /// each with its best gripper variant of `ee`; `None` past the last. For
    /// [`FrameChoice::FaceToward`] the candidates are the horizontal axes as x, the one
    /// pointing most toward `ee` first.
    pub fn ranked(
        &self,
        object: &Isometry3<f64>,
        ee: &Isometry3<f64>,
        gripper: &[UnitQuaternion<f64>],
        rank: usize,
    ) -> Option<(Isometry3<f64>, Isometry3<f64>)> {
        if rank == 0 {
            return Some(self.canonical(object, ee, gripper));
        }
        let turned = turned(ee, gripper);
        let mut scored: Vec<(f64, Isometry3<f64>, Isometry3<f64>)> = self
            .candidates(object, ee)
            .iter()
            .map(|f| self.best_variant(f, ee, gripper, &turned))
            .collect();
        if self.choose == FrameChoice::NearestRotation {
            // Best first, by the first-best rule of `canonical` (scores within 1e-12 keep
            // the group's order); FaceToward's frames keep their own order.
            let mut rest = scored;
            scored = Vec::with_capacity(rest.len());
            while !rest.is_empty() {
                let mut bi = 0;
                for (k, c) in rest.iter().enumerate() {
                    if c.0 > rest[bi].0 + 1e-12 {
                        bi = k;
                    }
                }
                scored.push(rest.remove(bi));
            }
        }
        scored.get(rank).map(|(_, f, e)| (*f, *e))
    }

    /// The object's equivalent frames at `object` (for [`FrameChoice::FaceToward`], ordered by
    /// how much their x points toward `ee`).
    fn candidates(&self, object: &Isometry3<f64>, ee: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
        match self.choose {
            FrameChoice::NearestRotation => self
                .symmetry
                .iter()
                .map(|s| Isometry3::from_parts(object.translation, object.rotation * s))
                .collect(),
            FrameChoice::FaceToward => faces_toward(object, ee),
        }
    }

    /// The gripper variant of `ee` whose rotation from the frame `f` is closest to the
    /// reference grasp: `(closeness, f, variant)`. `turned` is [`turned`]`(ee, gripper)`.
    fn best_variant(
        &self,
        f: &Isometry3<f64>,
        ee: &Isometry3<f64>,
        gripper: &[UnitQuaternion<f64>],
        turned: &[UnitQuaternion<f64>],
    ) -> (f64, Isometry3<f64>, Isometry3<f64>) {
        // Scored by the rotation alone (the grasp's closeness to `f^-1 r`, which is `f
        // grasp`'s to `r`); the winner's whole pose formed once.
        let grasp_in_base = f.rotation * self.grasp.rotation;
        let mut best: Option<(f64, &UnitQuaternion<f64>)> = None;
        for (g, r) in gripper.iter().zip(turned) {
            let score = closeness(&grasp_in_base, r);
            if best.is_none_or(|(b, _)| score > b + 1e-12) {
                best = Some((score, g));
            }
        }
        let (score, g) = best.expect("the gripper group has the identity");
        (
            score,
            *f,
            ee * Isometry3::from_parts(Default::default(), *g),
        )
    }

    /// `dx, dy, dz, dist, qx, qy, qz, qw` of `ee` in the object's canonical frame, the
    /// rotation taken from the reference grasp, `qw >= 0`.
    pub fn pose_features(
        &self,
        object: &Isometry3<f64>,
        ee: &Isometry3<f64>,
        gripper: &[UnitQuaternion<f64>],
    ) -> [f64; 8] {
        let (f, e) = self.canonical(object, ee, gripper);
        let rel = f.inverse() * e;
        let p = rel.translation.vector;
        let q = self.grasp.rotation.inverse() * rel.rotation;
        let mut c = q.coords; // (x, y, z, w)
        if c.w < 0.0 {
            c = -c;
        }
        [p.x, p.y, p.z, p.norm(), c.x, c.y, c.z, c.w]
    }

    /// The grasp of the object at `object` nearest `ee` in rotation: the reference grasp
    /// under the object's symmetries that keep its up axis (turns about the vertical keep a
    /// top-down grasp top down), times the gripper's.
    pub fn nearest_grasp(
        &self,
        object: &Isometry3<f64>,
        ee: &Isometry3<f64>,
        gripper: &[UnitQuaternion<f64>],
    ) -> Isometry3<f64> {
        let mut best: Option<(f64, Isometry3<f64>)> = None;
        let p = object * nalgebra::Point3::from(self.grasp.translation.vector);
        for s in self
            .symmetry
            .iter()
            .filter(|s| (*s * Vector3::z() - Vector3::z()).norm() < 1e-9)
        {
            for g in gripper {
                let r = object.rotation * s * self.grasp.rotation * g;
                let score = closeness(&r, &ee.rotation);
                if best.as_ref().is_none_or(|(b, _)| score > *b + 1e-12) {
                    best = Some((score, Isometry3::from_parts(p.coords.into(), r)));
                }
            }
        }
        best.expect("the identity keeps the up axis").1
    }
}

/// [`FrameChoice::FaceToward`]: the object axis nearest the world's up is z and a horizontal
/// axis is x; the four frames, the one whose x points most toward `ee` first.
fn faces_toward(object: &Isometry3<f64>, ee: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
    let axes: Vec<Vector3<f64>> = (0..6)
        .map(|k| {
            let mut a = Vector3::zeros();
            a[k / 2] = if k % 2 == 0 { 1.0 } else { -1.0 };
            object.rotation * a
        })
        .collect();
    let up = *axes
        .iter()
        .max_by(|a, b| a.z.total_cmp(&b.z))
        .expect("six axes");
    let mut to = ee.translation.vector - object.translation.vector;
    to -= up * up.dot(&to);
    if to.norm() < 1e-9 {
        to = axes[0] - up * up.dot(&axes[0]);
    }
    let mut xs: Vec<Vector3<f64>> = axes
        .iter()
        .filter(|a| a.dot(&up).abs() < 0.5)
        .copied()
        .collect();
    // Ties go to the later axis, as `max_by` (which keeps the last maximum) chose before.
    xs.reverse();
    xs.sort_by(|a, b| b.dot(&to).total_cmp(&a.dot(&to)));
    xs.iter()
        .map(|x| Isometry3::from_parts(object.translation, rot_from_columns(*x, up.cross(x), up)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn random_quat(rng: &mut impl Rng) -> UnitQuaternion<f64> {
        let v: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[0], v[1], v[2], v[3]))
    }

    #[test]
    fn closeness_is_the_rotation_matrix_trace() {
        let mut rng = skillplan_core::rng::stream(7, 0, 0, 0);
        let mut cases: Vec<(UnitQuaternion<f64>, UnitQuaternion<f64>)> = (0..20_000)
            .map(|_| (random_quat(&mut rng), random_quat(&mut rng)))
            .collect();
        // Exact symmetries too: a quarter turn, a half turn, the identity.
        let z = nalgebra::Vector3::z_axis();
        for a in [0.0, std::f64::consts::FRAC_PI_2, std::f64::consts::PI] {
            let r = UnitQuaternion::from_axis_angle(&z, a);
            cases.push((r, UnitQuaternion::identity()));
            cases.push((r, r));
        }
        for (a, b) in cases {
            let want = (a.inverse() * b).to_rotation_matrix().matrix().trace();
            // Well inside the 1e-12 by which a candidate must beat the best so far.
            assert!((closeness(&a, &b) - want).abs() < 1e-14, "{a:?} {b:?}");
        }
    }

    #[test]
    fn a_frame_scores_its_variants_as_the_grasp_against_them_in_the_frame() {
        // best_variant scores `closeness(f grasp, r)` for `closeness(grasp, f^-1 r)`.
        let mut rng = skillplan_core::rng::stream(7, 1, 0, 0);
        for _ in 0..20_000 {
            let (f, grasp, r) = (
                random_quat(&mut rng),
                random_quat(&mut rng),
                random_quat(&mut rng),
            );
            let direct = closeness(&grasp, &(f.inverse() * r));
            assert!((closeness(&(f * grasp), &r) - direct).abs() < 1e-14);
        }
    }
}
