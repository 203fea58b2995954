//! URDF files as third parties write them: what is tolerated (read, with a warning on the
//! model) and what stays an error. Small inline documents; the whole example-robot-data
//! collection is compared with Pinocchio in `tests/python/test_arm_thirdparty.py`.

use std::path::PathBuf;

use skillplan::sim::Error;
use skillplan::sim::arm::{JointKind, Robot, Shape};

fn load(xml: &str) -> Robot {
    Robot::from_urdf_str(xml, ".", None).unwrap_or_else(|e| panic!("{e}"))
}

fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("skillplan_urdf3p_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Two links `a -> b` joined by `joint` (a `<joint>` element's text).
fn two_links(joint: &str) -> String {
    format!(r#"<robot name="r"><link name="a"/><link name="b"/>{joint}</robot>"#)
}

#[test]
fn documents_read_as_written_have_no_warnings() {
    let r = load(&two_links(
        r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/>
           <limit lower="-1" upper="1" velocity="2" effort="3"/></joint>"#,
    ));
    assert!(r.warnings().is_empty(), "{:?}", r.warnings());
    let ur5 = Robot::from_urdf_file(skillplan::sim::arm::ur5_urdf_path(), None).unwrap();
    assert!(ur5.warnings().is_empty(), "{:?}", ur5.warnings());
}

#[test]
fn a_joint_without_limits_is_unbounded_with_a_warning() {
    for (kind, limit) in [
        ("revolute", ""),
        ("prismatic", ""),
        (
            "revolute",
            r#"<limit lower="0" upper="0" velocity="0" effort="0"/>"#,
        ),
    ] {
        let r = load(&two_links(&format!(
            r#"<joint name="j1" type="{kind}"><parent link="a"/><child link="b"/>
               <axis xyz="0 0 1"/>{limit}</joint>"#
        )));
        assert_eq!(r.dof(), 1);
        let l = r.q_limits().next().unwrap();
        assert_eq!(
            (l.lower, l.upper),
            (f64::NEG_INFINITY, f64::INFINITY),
            "{kind}"
        );
        assert!(!l.is_bounded());
        assert_eq!(r.warnings().len(), 1, "{:?}", r.warnings());
        let w = &r.warnings()[0];
        assert!(w.contains(&format!("{kind} joint 'j1'")), "{w}");
        assert!(w.contains("unbounded"), "{w}");
        assert_eq!(r.q_mid(), vec![0.0]);
    }
}

#[test]
fn a_zero_position_range_is_kept_with_a_warning() {
    // urdf-rs reads a <limit> without lower and upper as 0..0, as the URDF spec says.
    let r = load(&two_links(
        r#"<joint name="wheel" type="revolute"><parent link="a"/><child link="b"/>
           <limit effort="35" velocity="20"/></joint>"#,
    ));
    let l = r.q_limits().next().unwrap();
    assert_eq!(
        (l.lower, l.upper, l.velocity, l.effort),
        (0.0, 0.0, 20.0, 35.0)
    );
    assert_eq!(r.warnings().len(), 1, "{:?}", r.warnings());
    assert!(r.warnings()[0].contains("'wheel'"), "{:?}", r.warnings());
    assert!(
        r.warnings()[0].contains("cannot move"),
        "{:?}",
        r.warnings()
    );
}

#[test]
fn a_mimic_of_an_unknown_joint_is_ignored_with_a_warning() {
    let r = load(
        r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
        <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
          <limit lower="-1" upper="1" velocity="1" effort="1"/>
          <mimic joint="nowhere" multiplier="2"/></joint>
        <joint name="j2" type="revolute"><parent link="b"/><child link="c"/>
          <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
        <joint name="j3" type="revolute"><parent link="c"/><child link="d"/>
          <limit lower="-1" upper="1" velocity="1" effort="1"/>
          <mimic joint="j1" multiplier="0.5"/></joint></robot>"#,
    );
    // j1 is independent and keeps its place in q; j3 still follows it.
    assert_eq!(r.q_names().collect::<Vec<_>>(), ["j1", "j2"]);
    assert_eq!(r.mimics()[r.joint("j1").unwrap()], (1.0, 0.0));
    assert_eq!(r.joint_q_index("j3"), Some(0));
    assert_eq!(r.mimics()[r.joint("j3").unwrap()], (0.5, 0.0));
    assert_eq!(r.warnings().len(), 1, "{:?}", r.warnings());
    let w = &r.warnings()[0];
    assert!(
        w.contains("'j1'") && w.contains("'nowhere'") && w.contains("ignored"),
        "{w}"
    );
    // A mimic of a fixed joint is still an error.
    let e = Robot::from_urdf_str(
        r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="f" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="m" type="continuous"><parent link="b"/><child link="c"/>
          <mimic joint="f"/></joint></robot>"#,
        ".",
        None,
    )
    .unwrap_err();
    assert!(
        matches!(&e, Error::UnsupportedJoint { joint, .. } if joint == "m"),
        "{e}"
    );
}

const TRIANGLE_STL: &str = "solid t
facet normal 0 0 1
  outer loop
    vertex 0 0 0
    vertex 1 0 0
    vertex 0 1 0
  endloop
endfacet
endsolid t
";

fn mesh_robot(filenames: &[&str]) -> String {
    let collisions: String = filenames
        .iter()
        .map(|f| {
            format!(
                r#"<collision><geometry><mesh filename="{f}" scale="2 2 2"/></geometry></collision>"#
            )
        })
        .collect();
    format!(r#"<robot name="m"><link name="a">{collisions}</link></robot>"#)
}

#[test]
fn package_paths_with_three_slashes_are_read_with_a_warning() {
    let root = scratch_dir("three_slashes");
    let meshes = root.join("pkg").join("meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    std::fs::write(meshes.join("tri.stl"), TRIANGLE_STL).unwrap();
    let r = Robot::from_urdf_str(
        &mesh_robot(&["package:///pkg/meshes/tri.stl"]),
        "/nonexistent",
        Some(&root),
    )
    .unwrap();
    let Shape::Mesh(m) = &r.collisions()[0].shape else {
        panic!("{:?}", r.collisions()[0].shape)
    };
    assert_eq!(m.source, meshes.join("tri.stl"));
    assert_eq!(r.warnings().len(), 1, "{:?}", r.warnings());
    let w = &r.warnings()[0];
    assert!(w.contains("package:///pkg/meshes/tri.stl"), "{w}");
    assert!(w.contains("package://pkg/meshes/tri.stl"), "{w}");
    // Many such paths make one warning.
    let r = Robot::from_urdf_str(
        &mesh_robot(&["package:///pkg/meshes/tri.stl"; 3]),
        "/nonexistent",
        Some(&root),
    )
    .unwrap();
    assert_eq!(r.collisions().len(), 3);
    assert_eq!(r.warnings().len(), 1, "{:?}", r.warnings());
    assert!(
        r.warnings()[0].starts_with("3 collision mesh paths"),
        "{:?}",
        r.warnings()
    );
}

/// One triangle in millimetres (`<unit meter="0.001">`), Z up, under a node without a
/// transform (mesh-loader 0.1 composes nested node transforms child-first, so a translated
/// node under the unit scale would not be scaled; no file of example-robot-data has one).
const TRIANGLE_DAE: &str = r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="millimeter" meter="0.001"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="tri" name="tri">
      <mesh>
        <source id="tri-pos">
          <float_array id="tri-pos-array" count="9">0 0 0 1000 0 0 0 500 0</float_array>
          <technique_common>
            <accessor source="#tri-pos-array" count="3" stride="3">
              <param name="X" type="float"/><param name="Y" type="float"/>
              <param name="Z" type="float"/>
            </accessor>
          </technique_common>
        </source>
        <vertices id="tri-vtx"><input semantic="POSITION" source="#tri-pos"/></vertices>
        <triangles count="1"><input semantic="VERTEX" source="#tri-vtx" offset="0"/>
          <p>0 1 2</p></triangles>
      </mesh>
    </geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="scene">
      <node id="n"><instance_geometry url="#tri"/></node>
    </visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#scene"/></scene>
</COLLADA>
"##;

#[test]
fn collada_meshes_are_read_with_unit_transforms_and_scale() {
    let dir = scratch_dir("collada");
    // The extension is matched without case, as ROS packages write both.
    std::fs::write(dir.join("tri.DAE"), TRIANGLE_DAE).unwrap();
    let r = Robot::from_urdf_str(&mesh_robot(&["tri.DAE"]), &dir, None).unwrap();
    assert!(r.warnings().is_empty(), "{:?}", r.warnings());
    let Shape::Mesh(m) = &r.collisions()[0].shape else {
        panic!("{:?}", r.collisions()[0].shape)
    };
    assert_eq!((m.vertices.len(), m.triangles.len()), (3, 1));
    // mm -> m, then the URDF scale 2.
    let mut v: Vec<[f64; 3]> = m.vertices.iter().map(|p| [p.x, p.y, p.z]).collect();
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let want = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]];
    for (got, want) in v.iter().zip(want) {
        for k in 0..3 {
            assert!((got[k] - want[k]).abs() < 1e-6, "{v:?}");
        }
    }
    // A broken COLLADA file is an error naming the mesh.
    std::fs::write(dir.join("bad.dae"), "<COLLADA><library_geometries>").unwrap();
    let e = Robot::from_urdf_str(&mesh_robot(&["bad.dae"]), &dir, None).unwrap_err();
    assert!(
        matches!(&e, Error::Mesh { link, filename, .. } if link == "a" && filename == "bad.dae"),
        "{e}"
    );
    // Formats no reader knows stay an error.
    std::fs::write(dir.join("x.mesh"), "ogre").unwrap();
    let e = Robot::from_urdf_str(&mesh_robot(&["x.mesh"]), &dir, None).unwrap_err();
    assert!(
        e.to_string().contains("unsupported mesh format 'mesh'"),
        "{e}"
    );
}

#[test]
fn stl_vertices_are_shared_and_scaled() {
    let dir = scratch_dir("stl_shared");
    let two = TRIANGLE_STL.replace(
        "endsolid t",
        "facet normal 0 0 1\n outer loop\n vertex 1 0 0\n vertex 1 1 0\n vertex 0 1 0\n \
         endloop\nendfacet\nendsolid t",
    );
    std::fs::write(dir.join("quad.stl"), two).unwrap();
    let r = Robot::from_urdf_str(&mesh_robot(&["quad.stl"]), &dir, None).unwrap();
    let Shape::Mesh(m) = &r.collisions()[0].shape else {
        panic!()
    };
    assert_eq!((m.vertices.len(), m.triangles.len()), (4, 2));
    assert!(m.vertices.iter().any(|p| p.x == 2.0 && p.y == 2.0));
}

#[test]
fn textures_without_a_filename_are_ignored_with_a_warning() {
    let r = load(
        r#"<robot name="r"><link name="a"><visual><geometry><box size="1 1 1"/></geometry>
        <material name="m"><color rgba="1 0 0 1"/><texture /></material></visual></link>
        <link name="b"/><joint name="j" type="continuous"><parent link="a"/><child link="b"/>
        </joint></robot>"#,
    );
    assert_eq!(r.dof(), 1);
    assert_eq!(r.joint_kinds()[1], JointKind::Continuous);
    assert_eq!(r.warnings().len(), 1, "{:?}", r.warnings());
    assert!(r.warnings()[0].contains("<texture>"), "{:?}", r.warnings());
    // The URDF kept is the one given.
    assert!(r.urdf().contains("<texture />"));
}

#[test]
fn a_document_without_links_is_an_error() {
    for xml in [
        r#"<robot xmlns:xacro="http://wiki.ros.org/xacro"></robot>"#,
        r#"<robot name="empty"/>"#,
    ] {
        let e = Robot::from_urdf_str(xml, ".", None).unwrap_err();
        assert!(matches!(&e, Error::Urdf { .. }), "{e}");
        assert!(e.to_string().contains("has no <link>"), "{e}");
    }
}

#[test]
fn binary_stl_whose_header_says_solid_is_read_as_binary() {
    let dir = scratch_dir("binary_solid");
    let mut b = Vec::new();
    b.extend_from_slice(&[b' '; 80]);
    b[..16].copy_from_slice(b"solid exported  ");
    b.extend_from_slice(&1u32.to_le_bytes());
    for v in [
        [0.0f32, 0.0, 1.0],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
    ] {
        for x in v {
            b.extend_from_slice(&x.to_le_bytes());
        }
    }
    b.extend_from_slice(&[0, 0]);
    std::fs::write(dir.join("tri.stl"), &b).unwrap();
    let r = Robot::from_urdf_str(&mesh_robot(&["tri.stl"]), &dir, None).unwrap();
    let Shape::Mesh(m) = &r.collisions()[0].shape else {
        panic!()
    };
    assert_eq!((m.vertices.len(), m.triangles.len()), (3, 1));
    assert!(m.vertices.iter().any(|p| p.x == 2.0));
}
