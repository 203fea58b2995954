//! Symmetry groups of objects and grippers: named, generated, or listed.

use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};

use super::SymmetrySpec;

/// The named groups: `identity`; `c2x`, `c2y`, `c2z` (a half turn about the axis);
/// `c4x`, `c4y`, `c4z` (quarter turns); `cube` (the 24 rotations of a cube).
pub const NAMED_GROUPS: [&str; 8] = ["identity", "c2x", "c2y", "c2z", "c4x", "c4y", "c4z", "cube"];

/// Largest group a spec may generate (the largest finite rotation group that is not
/// cyclic or dihedral has 60 elements).
const MAX_ORDER: usize = 1000;
/// Two rotations closer than this (rad) are the same element.
const SAME: f64 = 1e-9;
/// How far a listed matrix may be from a rotation (max entry of `R R^T - I`, `|det - 1|`).
const ROTATION_TOLERANCE: f64 = 1e-6;

fn turn(axis: Vector3<f64>, fold: u32) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(
        &Unit::new_normalize(axis),
        2.0 * std::f64::consts::PI / fold as f64,
    )
}

/// The closure of `generators` under composition, identity first, then in the order they are
/// reached (breadth first). `None` when it exceeds [`MAX_ORDER`] elements.
fn closure(generators: &[UnitQuaternion<f64>]) -> Option<Vec<UnitQuaternion<f64>>> {
    let mut group = vec![UnitQuaternion::identity()];
    let mut head = 0;
    while head < group.len() {
        let g = group[head];
        head += 1;
        for s in generators {
            let h = g * s;
            if !group.iter().any(|e| e.angle_to(&h) < SAME) {
                if group.len() >= MAX_ORDER {
                    return None;
                }
                group.push(h);
            }
        }
    }
    Some(group)
}

/// The rotations of a symmetry spec (object frame), identity first. Errors give the key
/// below the spec (`generators[1].fold`, `rotations[0]`, ...) and what is wrong.
pub fn rotation_group(
    spec: &SymmetrySpec,
) -> std::result::Result<Vec<UnitQuaternion<f64>>, (String, String)> {
    let given = [
        spec.group.is_some(),
        spec.generators.is_some(),
        spec.rotations.is_some(),
    ]
    .iter()
    .filter(|&&b| b)
    .count();
    if given > 1 {
        return Err((
            String::new(),
            "give one of group, generators, rotations".into(),
        ));
    }
    if let Some(name) = &spec.group {
        let (axis, fold) = match name.as_str() {
            "identity" => return Ok(vec![UnitQuaternion::identity()]),
            "c2x" => (Vector3::x(), 2),
            "c2y" => (Vector3::y(), 2),
            "c2z" => (Vector3::z(), 2),
            "c4x" => (Vector3::x(), 4),
            "c4y" => (Vector3::y(), 4),
            "c4z" => (Vector3::z(), 4),
            "cube" => {
                return Ok(closure(&[turn(Vector3::x(), 4), turn(Vector3::y(), 4)])
                    .expect("the cube group is finite"));
            }
            other => {
                return Err((
                    "group".into(),
                    format!(
                        "unknown group '{other}' (named groups: {})",
                        NAMED_GROUPS.join(", ")
                    ),
                ));
            }
        };
        return Ok(closure(&[turn(axis, fold)]).expect("a cyclic group is finite"));
    }
    if let Some(gens) = &spec.generators {
        let mut turns = Vec::with_capacity(gens.len());
        for (i, g) in gens.iter().enumerate() {
            let norm = Vector3::from(g.axis).norm();
            if !(norm.is_finite() && norm > 1e-9) {
                return Err((
                    format!("generators[{i}].axis"),
                    format!("{:?} is not an axis (zero or not finite)", g.axis),
                ));
            }
            if g.fold == 0 {
                return Err((format!("generators[{i}].fold"), "must be at least 1".into()));
            }
            turns.push(turn(Vector3::from(g.axis), g.fold));
        }
        return closure(&turns).ok_or_else(|| {
            (
                "generators".into(),
                format!("these turns generate more than {MAX_ORDER} rotations: not a finite group"),
            )
        });
    }
    if let Some(rows) = &spec.rotations {
        let mut rots = Vec::with_capacity(rows.len());
        for (i, r) in rows.iter().enumerate() {
            let m = Matrix3::from_fn(|a, b| r[a][b]);
            let ortho = (m * m.transpose() - Matrix3::identity()).abs().max();
            let det = m.determinant();
            if !(ortho <= ROTATION_TOLERANCE && (det - 1.0).abs() <= ROTATION_TOLERANCE) {
                return Err((
                    format!("rotations[{i}]"),
                    format!(
                        "not a rotation: R R^T differs from the identity by {ortho:.3e} and det R = {det:.6}"
                    ),
                ));
            }
            rots.push(UnitQuaternion::from_rotation_matrix(
                &Rotation3::from_matrix_unchecked(m),
            ));
        }
        if rots.is_empty() {
            return Ok(vec![UnitQuaternion::identity()]);
        }
        for (i, a) in rots.iter().enumerate() {
            for (j, b) in rots.iter().enumerate() {
                let ab = a * b;
                if !rots.iter().any(|e| e.angle_to(&ab) < 1e-6) {
                    return Err((
                        "rotations".into(),
                        format!("not a group: rotations[{i}] * rotations[{j}] is not in the list"),
                    ));
                }
            }
        }
        // Identity first, as for the other forms.
        if let Some(k) = rots.iter().position(|e| e.angle() < 1e-6) {
            rots.swap(0, k);
        }
        return Ok(rots);
    }
    Ok(vec![UnitQuaternion::identity()])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::spec::GeneratorSpec;

    fn named(n: &str) -> SymmetrySpec {
        SymmetrySpec {
            group: Some(n.into()),
            ..SymmetrySpec::default()
        }
    }

    #[test]
    fn orders_of_named_and_generated_groups() {
        assert_eq!(rotation_group(&named("cube")).unwrap().len(), 24);
        assert_eq!(rotation_group(&named("c4y")).unwrap().len(), 4);
        assert_eq!(rotation_group(&named("c2z")).unwrap().len(), 2);
        assert_eq!(rotation_group(&SymmetrySpec::default()).unwrap().len(), 1);
        // The dihedral group of order 8: quarter turns about y and a half turn about z.
        let d4 = SymmetrySpec {
            generators: Some(vec![
                GeneratorSpec {
                    axis: [0.0, 1.0, 0.0],
                    fold: 4,
                },
                GeneratorSpec {
                    axis: [0.0, 0.0, 2.0],
                    fold: 2,
                },
            ]),
            ..SymmetrySpec::default()
        };
        let g = rotation_group(&d4).unwrap();
        assert_eq!(g.len(), 8);
        assert!(g[0].angle() < 1e-12);
        // Closed: every product is an element.
        for a in &g {
            for b in &g {
                assert!(g.iter().any(|e| e.angle_to(&(a * b)) < 1e-9));
            }
        }
    }

    #[test]
    fn non_rotations_and_non_groups_are_refused() {
        let mirror = SymmetrySpec {
            rotations: Some(vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]]),
            ..SymmetrySpec::default()
        };
        let (key, msg) = rotation_group(&mirror).unwrap_err();
        assert_eq!(key, "rotations[0]");
        assert!(msg.contains("not a rotation"), "{msg}");
        let half = SymmetrySpec {
            rotations: Some(vec![[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]]),
            ..SymmetrySpec::default()
        };
        let (key, msg) = rotation_group(&half).unwrap_err();
        assert_eq!(key, "rotations");
        assert!(msg.contains("not a group"), "{msg}");
        // Two turns about axes 1 rad apart generate a dense (infinite) group.
        let dense = SymmetrySpec {
            generators: Some(vec![
                GeneratorSpec {
                    axis: [1.0, 0.0, 0.0],
                    fold: 5,
                },
                GeneratorSpec {
                    axis: [1.0, 1.5574, 0.0],
                    fold: 7,
                },
            ]),
            ..SymmetrySpec::default()
        };
        assert_eq!(rotation_group(&dense).unwrap_err().0, "generators");
        assert_eq!(rotation_group(&named("d8")).unwrap_err().0, "group");
    }
}
