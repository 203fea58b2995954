//! One entry point per input format that users hand us, shared by the `cargo fuzz` targets
//! (`fuzz/fuzz_targets/*.rs`) and the stable property test (`tests/fuzz_readers.rs`).
//!
//! Each takes the raw bytes of a file and does what a user's run does with such a file:
//! read it and, when it is accepted, use it (replay a trial, evaluate a model, compute
//! forward kinematics and colliders). It returns `Ok(())` when the file was accepted and
//! `Err(message)` for a clean error; a panic, an abort or a hang is a finding.

#![allow(dead_code, unreachable_pub)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use skillplan::core::gmm::GaussianMixture;
use skillplan::core::skill::SkillLibrary;
use skillplan::sim::arm::spec::TaskSpec;
use skillplan::sim::arm::world::TaskModel;
use skillplan::sim::arm::{Robot, collision::RobotCollider, fk};
use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::{Level, Trial, TrialRow, World, generate};
use skillplan::sim::record::msgs::{self, RosMessage};
use skillplan::sim::record::{Log, needle as rec_needle, ros};

/// The name inputs are read under; every error should name it.
pub const ORIGIN: &str = "fuzz-input";

fn text(data: &[u8]) -> Result<&str, String> {
    std::str::from_utf8(data).map_err(|e| format!("{ORIGIN}: not UTF-8: {e}"))
}

/// A level file (`environment_<L>.txt`): parsed, then played for a few ticks.
pub fn level(data: &[u8]) -> Result<(), String> {
    let level = Level::parse(text(data)?, ORIGIN).map_err(|e| e.to_string())?;
    let (x, y, w) = level.start();
    let world = World::new(level);
    let trial = Trial {
        rows: (0..8)
            .map(|i| TrialRow {
                t_ms: 30 * i as i64,
                x: x + 9.0 * i as f64,
                y,
                w,
                movement: 9.0,
                rotation: 0.05,
            })
            .collect(),
    };
    let _ = replay(&world, &trial);
    Ok(())
}

/// A level of our own, so that trial files are replayed without the shared data.
fn trial_world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let cfg = generate::RandomLevelConfig::default();
        World::new(generate::random_level(&cfg, 1).expect("seed 1 draws a level"))
    })
}

/// A trial file (`trial_<L>_<ms>.csv`): parsed, then replayed on a level.
pub fn trial_csv(data: &[u8]) -> Result<(), String> {
    let trial = Trial::parse(text(data)?, ORIGIN).map_err(|e| e.to_string())?;
    let _ = replay(trial_world(), &trial);
    Ok(())
}

/// Where the URDF target writes its meshes (one folder per process).
fn mesh_dir() -> &'static Path {
    static D: OnceLock<PathBuf> = OnceLock::new();
    D.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("skillplan-fuzz-urdf-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("a scratch folder");
        d
    })
}

/// A URDF document with its meshes: the input is the URDF text, a NUL byte, then the bytes
/// of a mesh file, written as `mesh.stl`, `mesh.obj` and `mesh.dae` beside the document
/// (which may name any of them). The robot is loaded, its forward kinematics computed at
/// zero and at its limits' midpoints, and its colliders built.
pub fn urdf(data: &[u8]) -> Result<(), String> {
    let (xml, mesh) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let dir = mesh_dir();
    for ext in ["stl", "obj", "dae"] {
        std::fs::write(dir.join(format!("mesh.{ext}")), mesh).map_err(|e| e.to_string())?;
    }
    let robot = Robot::from_urdf_str(text(xml)?, dir, Some(dir)).map_err(|e| e.to_string())?;
    let mut poses = vec![Default::default(); robot.num_links()];
    fk(&robot, &vec![0.0; robot.dof()], &mut poses).map_err(|e| e.to_string())?;
    let mid: Vec<f64> = robot
        .q_limits()
        .map(|l| {
            let m = 0.5 * (l.lower + l.upper);
            if m.is_finite() { m } else { 0.0 }
        })
        .collect();
    fk(&robot, &mid, &mut poses).map_err(|e| e.to_string())?;
    RobotCollider::new(&robot).map_err(|e| e.to_string())?;
    Ok(())
}

/// The arm task whose recordings the MCAP target reads.
fn arm_model() -> &'static TaskModel {
    static M: OnceLock<TaskModel> = OnceLock::new();
    M.get_or_init(|| {
        TaskModel::new(TaskSpec::builtin("workshop").expect("the built-in spec"))
            .expect("the built-in model")
    })
}

/// An MCAP log: read (up to any damage), then read as a Needle Master demonstration and
/// as an arm recording, and every channel of a known message type decoded.
pub fn mcap(data: &[u8]) -> Result<(), String> {
    let log = Log::from_bytes(data, ORIGIN).map_err(|e| e.to_string())?;
    if let Some(d) = &log.damage {
        let _ = d.to_string();
    }
    let needle = rec_needle::demo_from_log(&log).map(|_| ());
    let arm = ros::recording_from_log(arm_model(), &log).map(|_| ());
    for c in &log.channels {
        decode_known(&log, &c.topic, &c.schema_name);
    }
    needle.or(arm).map_err(|e| e.to_string())
}

/// A skill library (`skills.json`): parsed, checked as a Needle Master library, and each
/// model evaluated at zero and at its means.
pub fn skill_json(data: &[u8]) -> Result<(), String> {
    let lib = SkillLibrary::from_json_str(text(data)?).map_err(|e| e.to_string())?;
    let _ = skillplan::sim::needle::plan::check_library(&lib, 2);
    for m in lib.skills() {
        m.log_pdf(&vec![0.0; m.n_features()])
            .map_err(|e| e.to_string())?;
        for mean in m.gmm().means() {
            let _ = m.log_pdf(mean.as_slice());
        }
    }
    Ok(())
}

/// A Gaussian mixture (`GaussianMixture.to_json`): parsed, evaluated and sampled.
pub fn gmm_json(data: &[u8]) -> Result<(), String> {
    let g: GaussianMixture =
        serde_json::from_str(text(data)?).map_err(|e| format!("{ORIGIN}: {e}"))?;
    g.log_pdf(&vec![0.0; g.n_features()])
        .map_err(|e| e.to_string())?;
    let (x, _) = g.sample(4, 7);
    g.score_samples(&x).map_err(|e| e.to_string())?;
    Ok(())
}

/// An arm task spec, TOML when it parses as UTF-8 and starts with no `{`, else JSON: read,
/// checked and compiled into a model.
pub fn task_spec(data: &[u8]) -> Result<(), String> {
    let s = text(data)?;
    let spec = if s.trim_start().starts_with('{') {
        TaskSpec::from_json_str(s, ORIGIN)
    } else {
        TaskSpec::from_toml_str(s, ORIGIN)
    }
    .map_err(|e| e.to_string())?;
    TaskModel::new(spec).map_err(|e| e.to_string())?;
    Ok(())
}

/// Decodes a channel whose schema is one of our message types.
fn decode_known(log: &Log, topic: &str, schema: &str) {
    fn go<M: RosMessage>(log: &Log, topic: &str, schema: &str) {
        if schema == M::TYPE {
            let _ = log.decode::<M>(topic);
        }
    }
    go::<msgs::StringMsg>(log, topic, schema);
    go::<msgs::BoolMsg>(log, topic, schema);
    go::<msgs::JointState>(log, topic, schema);
    go::<msgs::TfMessage>(log, topic, schema);
    go::<msgs::Marker>(log, topic, schema);
    go::<msgs::MarkerArray>(log, topic, schema);
    go::<msgs::NeedleStep>(log, topic, schema);
    go::<msgs::Features>(log, topic, schema);
    go::<msgs::PlannerIteration>(log, topic, schema);
    go::<msgs::PlannerSamples>(log, topic, schema);
    go::<msgs::ArmStep>(log, topic, schema);
}

thread_local! {
    static LAST_PANIC: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// libFuzzer's panic hook aborts on any panic, even one the reader catches; ours catch the
/// panics of third-party mesh parsers and turn them into errors, as a user's run does. So
/// the fuzz targets replace that hook by one that only keeps the message, and count as a
/// finding only a panic that escapes the reader ([`unless_a_panic_escapes`]).
pub fn panics_are_caught_by_the_reader() {
    std::panic::set_hook(Box::new(|info| {
        LAST_PANIC.with(|m| *m.borrow_mut() = info.to_string());
    }));
}

/// Runs `read`, aborting (a finding) with the panic's message if a panic escapes it.
pub fn unless_a_panic_escapes(read: impl FnOnce() -> Result<(), String>) {
    if std::panic::catch_unwind(std::panic::AssertUnwindSafe(read)).is_err() {
        LAST_PANIC.with(|m| eprintln!("a panic escaped the reader: {}", m.borrow()));
        std::process::abort();
    }
}
