//! Task specs: the shipped files describe exactly the workcells the library builds in code
//! (shapes, masses, friction, mates, rest heights, robots, chains), a document survives a
//! JSON round trip unchanged, and every kind of bad input is an `Error::Spec` naming the key.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde_json::{Value, json};
use skillplan::sim::Error;
use skillplan::sim::arm::demo::{ObjectKind, Task};
use skillplan::sim::arm::spec::{ObjectGeometry, TaskSpec};

const TOL: f64 = 1e-12;

fn same_pose(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    (a.translation.vector - b.translation.vector).norm() < TOL
        && a.rotation.angle_to(&b.rotation) < 1e-7
}

fn geometry(spec: &TaskSpec, name: &str) -> ObjectGeometry {
    spec.object(name).unwrap().geometry(&spec.origin).unwrap()
}

#[test]
fn shipped_objects_are_the_workcells_objects() {
    for (task, names) in [
        (Task::Assembly, ["link", "node"]),
        (Task::Workshop, ["sander", "vise"]),
    ] {
        let spec = TaskSpec::builtin(task.name()).unwrap();
        for name in names {
            let kind = ObjectKind::from_name(name).unwrap();
            let g = geometry(&spec, name);
            let o = spec.object(name).unwrap();
            let want = kind.shapes();
            assert_eq!(g.shapes.len(), want.len(), "{name}");
            for ((pa, sa, fa), (pb, sb, fb)) in g.shapes.iter().zip(&want) {
                assert!(same_pose(pa, pb), "{name}: {pa} vs {pb}");
                assert_eq!(sa, sb, "{name}");
                assert_eq!(fa, fb, "{name}");
            }
            assert_eq!(o.fixed, !kind.is_dynamic(), "{name}");
            if kind.is_dynamic() {
                assert_eq!(o.mass, kind.mass(), "{name}");
            }
            assert!((g.rest_height() - kind.rest_height()).abs() < TOL, "{name}");
            assert!(
                (g.footprint_radius() - kind.footprint_radius()).abs() < TOL,
                "{name}: {} vs {}",
                g.footprint_radius(),
                kind.footprint_radius()
            );
            let mates = kind.mates();
            assert_eq!(g.mates.len(), mates.len(), "{name}");
            for (a, b) in g.mates.iter().zip(&mates) {
                assert_eq!(a.male, b.male, "{name} {}", a.name);
                assert!(same_pose(&a.frame, &b.frame), "{name} {}", a.name);
            }
        }
    }
}

#[test]
fn shipped_symmetries_are_the_objects_symmetries() {
    let spec = TaskSpec::builtin("assembly").unwrap();
    let link = geometry(&spec, "link").symmetry;
    // Quarter turns about the beam's axis, times the end-for-end flip.
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
    assert_eq!(link.len(), 8);
    for flip in [UnitQuaternion::identity(), rz] {
        for k in 0..4 {
            let r =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), k as f64 * FRAC_PI_2) * flip;
            assert!(link.iter().any(|s| s.angle_to(&r) < 1e-9), "{r:?}");
        }
    }
    assert_eq!(geometry(&spec, "node").symmetry.len(), 24);
    let workshop = TaskSpec::builtin("workshop").unwrap();
    for name in ["sander", "vise"] {
        let s = geometry(&workshop, name).symmetry;
        assert_eq!(s.len(), 2);
        assert!(s[1].angle_to(&rz) < 1e-12);
    }
}

#[test]
fn shipped_robots_and_chains_are_the_tasks() {
    let chains: [(Task, &[&str]); 2] = [
        (
            Task::Assembly,
            &[
                "APPROACH",
                "GRASP",
                "ALIGN",
                "PLACE",
                "RELEASE",
                "DISENGAGE",
            ],
        ),
        (Task::Workshop, &["APPROACH", "GRASP", "LIFT"]),
    ];
    for (task, chain) in chains {
        let spec = TaskSpec::builtin(task.name()).unwrap();
        let robot = spec.check().unwrap();
        assert_eq!(robot.name(), task.robot().unwrap().name());
        assert_eq!(spec.robot.home, task.ik_seed());
        assert_eq!(spec.task.chain, chain);
        // The gripper joint is the jaw: its open value is its upper limit.
        let k = robot
            .q_names()
            .position(|n| n == spec.robot.gripper.joints[0])
            .unwrap();
        let lim = robot.q_limits().nth(k).unwrap();
        assert_eq!(spec.robot.gripper.open[0], lim.upper);
        assert_eq!(spec.robot.gripper.closed[0], lim.lower);
        // Every skill's features: time, gripper, the end frame (or the held object) in its
        // object's frame (8 columns), speed.
        for name in chain {
            let skill = spec.skill(name).unwrap();
            let cols: Vec<String> = skill
                .features
                .iter()
                .flat_map(|f| {
                    skillplan::sim::arm::spec::Feature::parse(f)
                        .unwrap()
                        .columns()
                })
                .collect();
            assert_eq!(cols.len(), 11, "{name}");
            assert_eq!(
                (cols[0].as_str(), cols[10].as_str()),
                ("time", "ee_speed"),
                "{name}"
            );
        }
    }
}

#[test]
fn json_round_trip_is_exact() {
    for name in TaskSpec::builtin_names() {
        let spec = TaskSpec::builtin(name).unwrap();
        let back = TaskSpec::from_json_str(&spec.to_json_string(), "<dict>").unwrap();
        let strip = |s: &TaskSpec| {
            let mut s = s.clone();
            s.origin = Default::default();
            s
        };
        assert_eq!(strip(&back), strip(&spec), "{name}");
        assert_eq!(back.path().to_str(), Some("<dict>"));
    }
}

/// The assembly spec as JSON data, changed by `edit`, read back: the error's key and message.
fn spec_error(edit: impl FnOnce(&mut Value)) -> (String, String) {
    let mut v: Value =
        serde_json::from_str(&TaskSpec::builtin("assembly").unwrap().to_json_string()).unwrap();
    edit(&mut v);
    match TaskSpec::from_json_str(&v.to_string(), "my_task.json") {
        Err(Error::Spec { path, key, message }) => {
            assert_eq!(path.to_str(), Some("my_task.json"));
            (key, message)
        }
        other => panic!("expected a spec error, got {other:?}"),
    }
}

#[test]
fn bad_input_names_the_key() {
    type Edit = Box<dyn FnOnce(&mut Value)>;
    let cases: Vec<(&str, Edit, &str, &str)> = vec![
        (
            "unknown key",
            Box::new(|v| v["objects"][0]["colour"] = json!("red")),
            "objects[0].colour",
            "unknown field `colour`",
        ),
        (
            "unknown top-level key",
            Box::new(|v| v["extra"] = json!(1)),
            "extra",
            "unknown field `extra`",
        ),
        (
            "wrong type",
            Box::new(|v| v["objects"][1]["mass"] = json!("heavy")),
            "objects[1].mass",
            "expected f64",
        ),
        (
            "schema",
            Box::new(|v| v["schema"] = json!(2)),
            "schema",
            "reads 1",
        ),
        (
            "a skill naming an undeclared object",
            Box::new(|v| v["skills"][2]["object"] = json!("nod")),
            "skills[2].object",
            "unknown object 'nod' (declared: link, node)",
        ),
        (
            "an undeclared feature",
            Box::new(|v| v["skills"][0]["features"][1] = json!("grip")),
            "skills[0].features[1]",
            "unknown feature 'grip'",
        ),
        (
            "a feature in an undeclared object's frame",
            Box::new(|v| v["skills"][0]["features"][2] = json!("end_in:cube")),
            "skills[0].features[2]",
            "unknown object 'cube'",
        ),
        (
            "a symmetry that is not a rotation",
            Box::new(|v| {
                v["objects"][1]["symmetry"] =
                    json!({"rotations": [[[1, 0, 0], [0, 1, 0], [0, 0, -1]]]})
            }),
            "objects[1].symmetry.rotations[0]",
            "not a rotation",
        ),
        (
            "a chain whose first skill cannot start",
            Box::new(|v| {
                v["task"]["chain"] = json!(["ALIGN", "PLACE"]);
                v["task"]["segmentation"] = json!([{"skill": "ALIGN"}]);
            }),
            "task.chain[0]",
            "cannot start a trial: it requires 'grasped'",
        ),
        (
            "a home of the wrong length",
            Box::new(|v| v["robot"]["home"] = json!([0.0, 0.7, 0.0, 1.9, 0.0, 0.55, 0.0])),
            "robot.home",
            "7 values for robot",
        ),
        (
            "a home outside the limits",
            Box::new(|v| v["robot"]["home"][7] = json!(0.3)),
            "robot.home[7]",
            "outside the limits",
        ),
        (
            "NaN-like value (a string) in a pose",
            Box::new(|v| v["robot"]["start"]["xyz"] = json!([0.4, 0.0])),
            "robot.start.xyz",
            "invalid length 2",
        ),
        (
            "a quaternion that is not unit",
            Box::new(|v| v["objects"][0]["grasp"]["quat"] = json!([1.0, 1.0, 0.0, 0.0])),
            "objects[0].grasp.quat",
            "unit length",
        ),
        (
            "an unknown end frame",
            Box::new(|v| v["robot"]["end_frame"] = json!("tool9")),
            "robot.end_frame",
            "no link 'tool9'",
        ),
        (
            "an unknown gripper joint",
            Box::new(|v| v["robot"]["gripper"]["joints"][0] = json!("jaw")),
            "robot.gripper.joints[0]",
            "not a driven joint",
        ),
        (
            "a segmentation rule naming an undeclared predicate",
            Box::new(|v| v["task"]["segmentation"][0]["when"][0] = json!("matted")),
            "task.segmentation[0].when[0]",
            "unknown predicate 'matted'",
        ),
        (
            "a predicate on an undeclared object",
            Box::new(|v| v["predicates"]["grasped"] = json!({"holding": "beam"})),
            "predicates.grasped.holding",
            "unknown object 'beam'",
        ),
        (
            "mating objects without mates",
            Box::new(|v| v["predicates"]["mated"] = json!({"mated": ["node", "link"]})),
            "predicates.mated.mated",
            "'node' has no male mate",
        ),
        (
            "a conjunction that refers to itself",
            Box::new(|v| v["predicates"]["near_target"] = json!({"all": ["near_target"]})),
            "predicates.near_target.all",
            "refers to itself",
        ),
        (
            "an unknown predicate kind",
            Box::new(|v| v["predicates"]["closed"] = json!({"squeezed": true})),
            "predicates.closed",
            "unknown variant `squeezed`",
        ),
        (
            "a shape of two kinds",
            Box::new(|v| v["objects"][1]["shapes"][0]["sphere"] = json!(0.02)),
            "objects[1].shapes[0]",
            "only one of",
        ),
        (
            "a negative size",
            Box::new(|v| v["objects"][1]["shapes"][0]["box"] = json!([0.056, -0.056, 0.056])),
            "objects[1].shapes[0].box",
            "must be positive",
        ),
        (
            "a duplicate object",
            Box::new(|v| v["objects"][1]["name"] = json!("link")),
            "objects[1].name",
            "a second object named 'link'",
        ),
        (
            "a chain naming an undeclared skill",
            Box::new(|v| v["task"]["chain"][1] = json!("GRAB")),
            "task.chain[1]",
            "unknown skill 'GRAB'",
        ),
        (
            "held_in with an open gripper",
            Box::new(|v| v["skills"][2]["gripper"] = json!("open")),
            "skills[2].features[2]",
            "must be closed",
        ),
        (
            "a placement range upside down",
            Box::new(|v| v["objects"][0]["placement"]["x"] = json!([0.6, 0.3])),
            "objects[0].placement.x",
            "not a range",
        ),
    ];
    for (what, edit, key, message) in cases {
        let (k, m) = spec_error(edit);
        assert_eq!(k, key, "{what}: {m}");
        assert!(m.contains(message), "{what}: '{m}' lacks '{message}'");
    }
}

#[test]
fn toml_errors_give_the_line() {
    let text = skillplan::sim::arm::spec::BUILTIN[1]
        .1
        .replace("fixed = true", "fixed = true\ncolour = \"grey\"");
    match TaskSpec::from_toml_str(&text, "workshop.toml") {
        Err(Error::Spec { key, message, .. }) => {
            assert_eq!(key, "objects[1].colour");
            assert!(message.contains("unknown field `colour`"), "{message}");
            let line = 1 + text.lines().position(|l| l.starts_with("colour")).unwrap();
            assert!(message.contains(&format!("line {line}")), "{message}");
        }
        other => panic!("{other:?}"),
    }
    let broken = "schema = 1\nname = \"x\n";
    match TaskSpec::from_toml_str(broken, "x.toml") {
        Err(Error::Spec { message, .. }) => {
            assert!(
                message.contains("invalid TOML") && message.contains("line 2"),
                "{message}"
            )
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn files_load_by_extension_and_resolve_relative_urdfs() {
    let dir = std::env::temp_dir().join(format!("skillplan-spec-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::write(dir.join("robots/arm.urdf"), skillplan::sim::arm::UR5_URDF).unwrap();
    let text = skillplan::sim::arm::spec::BUILTIN[1]
        .1
        .replace("urdf = \"ur5\"", "urdf = \"robots/arm.urdf\"");
    std::fs::write(dir.join("task.toml"), &text).unwrap();
    let spec = TaskSpec::load(dir.join("task.toml")).unwrap();
    assert_eq!(spec.robot_model().unwrap().dof(), 7);
    std::fs::write(dir.join("task.json"), spec.to_json_string()).unwrap();
    assert_eq!(
        TaskSpec::load(dir.join("task.json")).unwrap().name,
        "workshop"
    );
    std::fs::write(dir.join("task.yaml"), "name: x").unwrap();
    assert!(matches!(
        TaskSpec::load(dir.join("task.yaml")),
        Err(Error::Spec { .. })
    ));
    assert!(matches!(
        TaskSpec::load(dir.join("missing.toml")),
        Err(Error::Io { .. })
    ));
    let bad = text.replace("robots/arm.urdf", "robots/none.urdf");
    std::fs::write(dir.join("bad.toml"), bad).unwrap();
    match TaskSpec::load(dir.join("bad.toml")) {
        Err(Error::Spec { key, message, .. }) => {
            assert_eq!(key, "robot.urdf");
            assert!(message.contains("none.urdf"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mesh_shapes_are_read_relative_to_the_file() {
    // A tetrahedron as an ASCII STL beside the task file, scaled by 2: its corners give the
    // object's extent (rest height, footprint); a missing mesh names the key.
    let dir = std::env::temp_dir().join(format!("skillplan-mesh-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("meshes")).unwrap();
    let facet = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        format!(
            "facet normal 0 0 0\n outer loop\n  vertex {} {} {}\n  vertex {} {} {}\n  vertex {} {} {}\n endloop\nendfacet\n",
            a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2]
        )
    };
    let (o, x, y, z) = (
        [0.0, 0.0, -0.01],
        [0.03, 0.0, -0.01],
        [0.0, 0.02, -0.01],
        [0.0, 0.0, 0.02],
    );
    let stl = format!(
        "solid t\n{}{}{}{}endsolid t\n",
        facet(o, y, x),
        facet(o, x, z),
        facet(o, z, y),
        facet(x, y, z)
    );
    std::fs::write(dir.join("meshes/tetra.stl"), stl).unwrap();
    let mut v: Value =
        serde_json::from_str(&TaskSpec::builtin("workshop").unwrap().to_json_string()).unwrap();
    v["objects"][1]["shapes"] = json!([{"mesh": "meshes/tetra.stl", "scale": [2.0, 2.0, 2.0]}]);
    std::fs::write(dir.join("task.json"), v.to_string()).unwrap();
    let spec = TaskSpec::load(dir.join("task.json")).unwrap();
    let g = geometry(&spec, "vise");
    assert!(matches!(&g.shapes[0].1, skillplan::sim::arm::Shape::Mesh(m) if m.vertices.len() == 4));
    // Mesh files hold f32 coordinates.
    assert!((g.rest_height() - 0.02).abs() < 1e-6, "{}", g.rest_height());
    assert!((g.top_height() - 0.04).abs() < 1e-6);
    assert!((g.footprint_radius() - 0.06f64.hypot(0.04)).abs() < 1e-6);
    v["objects"][1]["shapes"] = json!([{"mesh": "meshes/none.stl"}]);
    std::fs::write(dir.join("bad.json"), v.to_string()).unwrap();
    match TaskSpec::load(dir.join("bad.json")) {
        Err(Error::Spec { key, message, .. }) => {
            assert_eq!(key, "objects[1].shapes[0].mesh");
            assert!(message.contains("none.stl"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
