//! Valid files of every format the readers take: the seeds of the fuzz corpora
//! (`examples/fuzz_seeds.rs` writes them out) and of the stable property test's mutations.
//!
//! Where the shared Needle Master data is at hand (`data`: its `human-2015-10-19` folder),
//! its levels and trials are seeds, and so are an MCAP log and a skill library made from
//! them; the rest is generated, so nothing of the shared data is stored here.

#![allow(dead_code, unreachable_pub)]

use std::io::Cursor;
use std::path::Path;

use skillplan::core::gmm::{GaussianMixture, GmmConfig, Rows};
use skillplan::sim::arm::demo::{DemoConfig, Task, demonstrate};
use skillplan::sim::arm::spec::TaskSpec;
use skillplan::sim::arm::world::{Recording, TaskModel};
use skillplan::sim::needle::skills::{
    LearnConfig, builtin_demonstrations, learn, load_csv_demonstrations, pairs,
};
use skillplan::sim::needle::{Level, Trial, generate};
use skillplan::sim::record::{LogWriter, needle as rec_needle, ros};

/// The formats, by the names of their fuzz targets.
pub const TARGETS: [&str; 7] = [
    "level",
    "trial_csv",
    "urdf",
    "mcap",
    "skill_json",
    "gmm_json",
    "task_spec",
];

/// A one-triangle ASCII STL.
pub const TRIANGLE_STL: &str = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n\
vertex 0.1 0 0\nvertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n";

/// A two-triangle OBJ.
pub const QUAD_OBJ: &str = "v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nf 1 2 3\nf 1 3 4\n";

/// A one-triangle COLLADA document.
pub const TRIANGLE_DAE: &str = r##"<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
<asset><unit meter="0.01"/><up_axis>Z_UP</up_axis></asset>
<library_geometries><geometry id="g"><mesh>
<source id="p"><float_array id="pa" count="9">0 0 0 10 0 0 0 10 0</float_array>
<technique_common><accessor source="#pa" count="3" stride="3">
<param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
</accessor></technique_common></source>
<vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
<triangles count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>0 1 2</p></triangles>
</mesh></geometry></library_geometries>
<library_visual_scenes><visual_scene id="s"><node><instance_geometry url="#g"/></node>
</visual_scene></library_visual_scenes><scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"##;

/// A two-link arm whose second link is the mesh `mesh.<ext>` (the URDF target's layout:
/// document, NUL, mesh bytes).
fn mesh_robot(ext: &str, mesh: &str) -> Vec<u8> {
    let xml = format!(
        r#"<robot name="m"><link name="base"/>
<link name="arm"><collision><origin xyz="0 0 0.1"/><geometry><mesh filename="mesh.{ext}" scale="1 1 2"/></geometry></collision>
<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
<limit lower="-2" upper="2" velocity="1" effort="1"/></joint></robot>"#
    );
    let mut b = xml.into_bytes();
    b.push(0);
    b.extend_from_slice(mesh.as_bytes());
    b
}

/// A Needle Master log of `trial` on `level` (labels when given).
fn needle_log(level: &Level, trial: &Trial, labels: Option<&[String]>) -> Vec<u8> {
    let mut w = LogWriter::new(Cursor::new(Vec::new()), "seed.mcap").expect("a writer");
    rec_needle::write_trial(&mut w, level, trial, labels).expect("the trial is written");
    w.finish().expect("the log is finished").into_inner()
}

/// The seeds of `target`, named.
pub fn seeds(target: &str, data: Option<&Path>) -> Vec<(String, Vec<u8>)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let root = if root.join("assets").is_dir() {
        root.to_path_buf()
    } else {
        root.join("..")
    };
    let shared = data.map(|d| load_csv_demonstrations(d, |_| true).expect("the shared data reads"));
    let gen_level =
        generate::random_level(&generate::RandomLevelConfig::default(), 3).expect("a level");
    let tissue =
        generate::tissue_level(&generate::TissueLevelConfig::default(), 4).expect("a tissue level");
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    match target {
        "level" => {
            out.push(("random_3.txt".into(), gen_level.to_text().into_bytes()));
            out.push(("tissue_4.txt".into(), tissue.to_text().into_bytes()));
            for (i, (l, _)) in shared.iter().flatten().enumerate() {
                out.push((format!("shared_{i}.txt"), l.to_text().into_bytes()));
            }
        }
        "trial_csv" => {
            for (i, (_, ts)) in shared.iter().flatten().enumerate() {
                for (k, t) in ts.iter().enumerate() {
                    out.push((format!("shared_{i}_{k}.csv"), t.to_text().into_bytes()));
                }
            }
            let demos = builtin_demonstrations(2, 1, 5).expect("built-in demonstrations");
            for (i, (_, ts)) in demos.iter().enumerate() {
                out.push((format!("builtin_{i}.csv"), ts[0].to_text().into_bytes()));
            }
        }
        "urdf" => {
            for name in ["ur5", "wam7"] {
                let mut b = std::fs::read(root.join(format!("assets/robots/{name}.urdf")))
                    .expect("a shipped robot");
                b.push(0);
                out.push((format!("{name}.urdf"), b));
            }
            out.push(("mesh_stl.urdf".into(), mesh_robot("stl", TRIANGLE_STL)));
            out.push(("mesh_obj.urdf".into(), mesh_robot("obj", QUAD_OBJ)));
            out.push(("mesh_dae.urdf".into(), mesh_robot("dae", TRIANGLE_DAE)));
        }
        "mcap" => {
            let demos = builtin_demonstrations(1, 1, 5).expect("built-in demonstrations");
            let (l, ts) = &demos[0];
            out.push(("builtin.mcap".into(), needle_log(l, &ts[0], None)));
            if let Some((l, ts)) = shared.iter().flatten().find(|(_, ts)| !ts.is_empty()) {
                let labels: Vec<String> = (0..ts[0].rows.len())
                    .map(|i| {
                        if i < ts[0].rows.len() / 2 {
                            "PASS"
                        } else {
                            "EXIT"
                        }
                        .into()
                    })
                    .collect();
                out.push(("shared.mcap".into(), needle_log(l, &ts[0], Some(&labels))));
            }
            out.push(("arm.mcap".into(), arm_log()));
        }
        "skill_json" => {
            let demos = match &shared {
                Some(s) => s.clone(),
                None => builtin_demonstrations(6, 1, 5).expect("built-in demonstrations"),
            };
            let lib = learn(&pairs(&demos), &LearnConfig::default()).expect("skills learn");
            out.push(("skills.json".into(), lib.to_json_string().into_bytes()));
        }
        "gmm_json" => {
            for (d, k) in [(1, 1), (2, 3), (4, 2)] {
                let x: Vec<f64> = (0..60 * d)
                    .map(|i| ((i * 7919) % 101) as f64 / 17.0 + (i % d) as f64)
                    .collect();
                let rows = Rows::from_vec(x, d).expect("rows");
                let g: GaussianMixture = GmmConfig::new(k).seed(1).fit(&rows, None).expect("a fit");
                out.push((
                    format!("gmm_{d}d_{k}.json"),
                    serde_json::to_vec(&g).expect("a GMM serialises"),
                ));
            }
        }
        "task_spec" => {
            for name in ["assembly", "workshop"] {
                let text = std::fs::read(root.join(format!("assets/tasks/{name}.toml")))
                    .expect("a shipped task");
                out.push((format!("{name}.toml"), text));
                let spec = TaskSpec::builtin(name).expect("a shipped task");
                out.push((
                    format!("{name}.json"),
                    serde_json::to_vec_pretty(&spec).expect("a spec serialises"),
                ));
            }
        }
        other => panic!("no fuzz target '{other}'"),
    }
    out
}

/// An arm recording of the first steps of a workshop demonstration, as ROS 2 records it.
fn arm_log() -> Vec<u8> {
    let model =
        TaskModel::new(TaskSpec::builtin("workshop").expect("a shipped task")).expect("the model");
    let d =
        demonstrate(Task::Workshop, &model, 5, 0, &DemoConfig::default()).expect("a demonstration");
    let steps = &d.steps[..d.steps.len().min(30)];
    let time: Vec<f64> = steps.iter().map(|s| s.time).collect();
    let q: Vec<f64> = steps.iter().flat_map(|s| s.q.iter().copied()).collect();
    let gripper: Vec<_> = steps.iter().map(|s| s.gripper).collect();
    let objects: Vec<_> = steps
        .iter()
        .flat_map(|s| s.objects.iter().copied())
        .collect();
    let rec =
        Recording::from_arrays(&model, &time, &q, &gripper, &objects, None).expect("the recording");
    let mut w = LogWriter::new(Cursor::new(Vec::new()), "arm.mcap").expect("a writer");
    ros::write_recording(&mut w, &model, &rec, &ros::RosWriteOptions::default())
        .expect("the recording is written");
    w.finish().expect("the log is finished").into_inner()
}
