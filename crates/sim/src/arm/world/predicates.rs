//! Predicates compiled from a spec and evaluated on a [`View`].

use nalgebra::{Isometry3, Point3, Vector3};

use super::{TaskModel, View};
use crate::arm::execute::Gripper;
use crate::arm::spec::{GripperState, Literal, PredicateSpec, TaskSpec};

/// A compiled predicate ([`PredicateSpec`] with objects as indices).
#[derive(Clone, Debug, PartialEq)]
pub enum Predicate {
    /// The command is this one.
    Gripper(Gripper),
    /// Every gripper joint within 1 mm (or mrad) of its value at this end, or past it:
    /// `(value at this end, value at the other end)` per joint.
    Jaw(Vec<(f64, f64)>),
    /// This object is held.
    Holding(usize),
    /// `(male, female)` are mated.
    Mated(usize, usize),
    /// The end frame near one of the object's grasps.
    NearGrasp {
        /// Object.
        object: usize,
        /// Largest horizontal distance.
        horizontal: f64,
        /// Height range above the grasp point.
        height: [f64; 2],
        /// Largest angle.
        angle: f64,
    },
    /// The object's centre above this height.
    Lifted {
        /// Object.
        object: usize,
        /// Height its centre must exceed.
        height: f64,
    },
    /// `object` over `base`.
    Above {
        /// Upper object.
        object: usize,
        /// Lower object.
        base: usize,
        /// Gap.
        margin: f64,
    },
    /// Tilt within a bound.
    Upright {
        /// Object.
        object: usize,
        /// Largest tilt.
        tilt: f64,
    },
    /// A male mate of `object` near a female mate of `other`.
    MateNear {
        /// Object with male mates.
        object: usize,
        /// Object with female mates.
        other: usize,
        /// Largest distance.
        distance: f64,
        /// Only faces with horizontal normals.
        horizontal: bool,
    },
    /// A male mate of `object` within the lock rule's tolerances of a female mate of `other`.
    MateReady {
        /// Object with male mates.
        object: usize,
        /// Object with female mates.
        other: usize,
        /// Largest distance.
        distance: f64,
        /// Largest angle.
        angle: f64,
    },
    /// The end frame above the object's centre.
    EndAbove {
        /// Object.
        object: usize,
        /// Height above its centre.
        margin: f64,
    },
    /// A conjunction of literals `(predicate index, value)`.
    All(Vec<(usize, bool)>),
}

/// Within this of a gripper value is "at" it (m or rad).
const JAW_TOLERANCE: f64 = 1e-3;

impl Predicate {
    pub(super) fn compile(spec: &TaskSpec, names: &[String], p: &PredicateSpec) -> Predicate {
        let obj = |n: &str| spec.object_index(n).expect("checked object");
        let g = &spec.robot.gripper;
        match p {
            PredicateSpec::Gripper(s) => Predicate::Gripper(match s {
                GripperState::Open => Gripper::Open,
                GripperState::Closed => Gripper::Close,
            }),
            PredicateSpec::Jaw(s) => {
                let (this, other) = match s {
                    GripperState::Open => (&g.open, &g.closed),
                    GripperState::Closed => (&g.closed, &g.open),
                };
                Predicate::Jaw(this.iter().copied().zip(other.iter().copied()).collect())
            }
            PredicateSpec::Holding(o) => Predicate::Holding(obj(o)),
            PredicateSpec::Mated([a, b]) => Predicate::Mated(obj(a), obj(b)),
            PredicateSpec::NearGrasp(n) => Predicate::NearGrasp {
                object: obj(&n.object),
                horizontal: n.horizontal,
                height: n.height,
                angle: n.angle,
            },
            PredicateSpec::Lifted(l) => {
                let o = obj(&l.object);
                let rest = spec.objects[o]
                    .geometry(&spec.origin)
                    .expect("checked")
                    .rest_height();
                Predicate::Lifted {
                    object: o,
                    height: spec.scene.table_top + rest + l.margin,
                }
            }
            PredicateSpec::Above(a) => Predicate::Above {
                object: obj(&a.object),
                base: obj(&a.base),
                margin: a.margin,
            },
            PredicateSpec::Upright(u) => Predicate::Upright {
                object: obj(&u.object),
                tilt: u.tilt,
            },
            PredicateSpec::MateNear(m) => Predicate::MateNear {
                object: obj(&m.object),
                other: obj(&m.other),
                distance: m.distance,
                horizontal: m.horizontal,
            },
            PredicateSpec::MateReady(m) => Predicate::MateReady {
                object: obj(&m.object),
                other: obj(&m.other),
                distance: m.distance,
                angle: m.angle,
            },
            PredicateSpec::EndAbove(e) => Predicate::EndAbove {
                object: obj(&e.object),
                margin: e.margin,
            },
            PredicateSpec::All(ls) => Predicate::All(
                ls.iter()
                    .map(|l| {
                        let lit = Literal::parse(l);
                        let i = names
                            .iter()
                            .position(|n| *n == lit.predicate)
                            .expect("checked literal");
                        (i, lit.value)
                    })
                    .collect(),
            ),
        }
    }
}

/// Whether a male frame `m` locks to a female frame `f` (both in the base frame) within
/// `distance` and `angle`, with the face's `twist`-fold symmetry about its normal.
pub fn mate_within(
    m: &Isometry3<f64>,
    f: &Isometry3<f64>,
    twist: u32,
    distance: f64,
    angle: f64,
) -> bool {
    // The frames' distance is the relative translation's length; with a margin far past
    // the rounding of either way of computing it, a pair clearly apart is answered without
    // the relative pose (most pairs, most steps).
    let gap = (m.translation.vector - f.translation.vector).norm();
    gap <= distance * (1.0 + 1e-9) + 1e-12 && mate_by_relative_pose(m, f, twist, distance, angle)
}

/// [`mate_within`] from the frames' relative pose alone.
fn mate_by_relative_pose(
    m: &Isometry3<f64>,
    f: &Isometry3<f64>,
    twist: u32,
    distance: f64,
    angle: f64,
) -> bool {
    let rel = f.inverse() * m;
    if rel.translation.vector.norm() > distance {
        return false;
    }
    let zm = rel.rotation * Vector3::z();
    if zm.angle(&-Vector3::z()) > angle {
        return false;
    }
    let xm = rel.rotation * Vector3::x();
    let t = xm.y.atan2(xm.x);
    let step = 2.0 * std::f64::consts::PI / twist as f64;
    let k = (t / step).round();
    (t - k * step).abs() <= angle
}

pub(super) fn eval(model: &TaskModel, i: usize, v: &View<'_>, cache: &mut [Option<bool>]) -> bool {
    if let Some(b) = cache[i] {
        return b;
    }
    let objects = &model.objects;
    let pose = |o: usize| &v.objects[o];
    let value = match &model.predicates[i] {
        Predicate::Gripper(g) => v.gripper == *g,
        Predicate::Jaw(ends) => v.jaw.iter().zip(ends).all(|(&j, &(this, other))| {
            if this >= other {
                j >= this - JAW_TOLERANCE
            } else {
                j <= this + JAW_TOLERANCE
            }
        }),
        Predicate::Holding(o) => v.held.is_some_and(|(h, _)| h == *o),
        Predicate::Mated(a, b) => v.mates.contains(&(*a, *b)),
        Predicate::NearGrasp {
            object,
            horizontal,
            height,
            angle,
        } => {
            let g =
                objects[*object]
                    .frames
                    .nearest_grasp(pose(*object), v.ee, &model.gripper_symmetry);
            let d = v.ee.translation.vector - g.translation.vector;
            d.xy().norm() < *horizontal
                && d.z > height[0]
                && d.z < height[1]
                && g.rotation.angle_to(&v.ee.rotation) < *angle
        }
        Predicate::Lifted { object, height } => pose(*object).translation.z > *height,
        Predicate::Above {
            object,
            base,
            margin,
        } => {
            let b = pose(*base);
            let o = pose(*object);
            let (lo, hi) = objects[*base].geometry.extent;
            let local = b.inverse() * Point3::from(o.translation.vector);
            local.x > lo.x
                && local.x < hi.x
                && local.y > lo.y
                && local.y < hi.y
                && o.translation.z - objects[*object].geometry.rest_height()
                    > b.translation.z + objects[*base].geometry.top_height() + margin
        }
        Predicate::Upright { object, tilt } => {
            (pose(*object).rotation * Vector3::z()).angle(&Vector3::z()) <= *tilt
        }
        Predicate::MateNear {
            object,
            other,
            distance,
            horizontal,
        } => {
            let mut best = f64::INFINITY;
            for m in objects[*object].geometry.mates.iter().filter(|m| m.male) {
                let mw = pose(*object) * m.frame;
                for f in objects[*other].geometry.mates.iter().filter(|f| !f.male) {
                    let fw = pose(*other) * f.frame;
                    if *horizontal && (fw.rotation * Vector3::z()).z.abs() > 0.5 {
                        continue;
                    }
                    best = best.min((mw.translation.vector - fw.translation.vector).norm());
                }
            }
            best < *distance
        }
        Predicate::MateReady {
            object,
            other,
            distance,
            angle,
        } => objects[*object]
            .geometry
            .mates
            .iter()
            .filter(|m| m.male)
            .any(|m| {
                let mw = pose(*object) * m.frame;
                objects[*other]
                    .geometry
                    .mates
                    .iter()
                    .filter(|f| !f.male)
                    .any(|f| {
                        mate_within(&mw, &(pose(*other) * f.frame), f.twist, *distance, *angle)
                    })
            }),
        Predicate::EndAbove { object, margin } => {
            v.ee.translation.z > pose(*object).translation.z + margin
        }
        Predicate::All(ls) => {
            let ls = ls.clone();
            ls.iter().all(|&(j, want)| eval(model, j, v, cache) == want)
        }
    };
    cache[i] = Some(value);
    value
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::Rng;

    #[test]
    fn mate_within_answers_as_the_relative_pose_does_at_every_distance() {
        // Female frames anywhere, male frames at distances around the limit (many within a
        // few ulp of it), turned so that some lock and some do not.
        let mut rng = skillplan_core::rng::stream(3, 0, 0, 0);
        let limit = 0.01;
        let mut locked = [0usize; 2];
        for i in 0..100_000 {
            let f = Isometry3::from_parts(
                Translation3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(0.0..1.0),
                ),
                UnitQuaternion::from_euler_angles(
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-3.0..3.0),
                ),
            );
            let dir = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let r = match i % 3 {
                0 => limit * (1.0 + rng.random_range(-1e-12..1e-12)),
                1 => rng.random_range(0.0..2.0 * limit),
                _ => rng.random_range(0.0..1.0),
            };
            let quarter = f64::from(rng.random_range(0..4u8)) * std::f64::consts::FRAC_PI_2;
            let flip = UnitQuaternion::from_euler_angles(
                std::f64::consts::PI + rng.random_range(-0.04..0.04),
                rng.random_range(-0.04..0.04),
                quarter + rng.random_range(-0.08..0.08),
            );
            let m = Isometry3::from_parts(
                Translation3::from(f.translation.vector + dir * r),
                f.rotation * flip,
            );
            let want = mate_by_relative_pose(&m, &f, 4, limit, 0.05);
            assert_eq!(mate_within(&m, &f, 4, limit, 0.05), want, "case {i}");
            locked[usize::from(want)] += 1;
        }
        assert!(locked[0] > 1000 && locked[1] > 1000, "{locked:?}");
    }
}
