//! Demonstrations as data: a recording built from plain arrays (time, q, gripper command,
//! object poses) or from an MCAP log as a ROS 2 user records it says what the scripted
//! demonstrator's own recording says.
//!
//! The demonstrator knows when it grasped and mated (its kinematic replica's rules); a
//! user's arrays do not, so [`Recording::from_arrays`] infers both from the spec: the
//! physics' grasp rule (every finger within the grasp tolerance of the object, parry
//! distance, while the command is closed) and the mates' lock tolerances. The replica's
//! grasp rule is a different test (the jaw's opening against the object's half width, the
//! object centred across the jaw within 2 mm), so the two could see a grasp a step apart;
//! measured on 12 demonstrations of each task (seed 77: 12239 assembly steps, 9881
//! workshop steps) they agree on every step, and so do the mates and the segments, which
//! the tests therefore assert exactly. Where only the jaw's motion gives the gripper
//! command (a log without `/gripper/command`), the segments are asserted within 2 steps.

use std::path::PathBuf;

use nalgebra::{Isometry3, Quaternion, UnitQuaternion, Vector3};
use skillplan::sim::Error;
use skillplan::sim::arm::demo::{DemoConfig, Demonstration, Task, demonstrations};
use skillplan::sim::arm::execute::Gripper;
use skillplan::sim::arm::spec::TaskSpec;
use skillplan::sim::arm::world::{Recording, TaskModel, gripper_from_jaw};
use skillplan::sim::record::LogWriter;
use skillplan::sim::record::msgs::{
    Header, JointState, StringMsg, TfMessage, Transform, TransformStamped,
};
use skillplan::sim::record::ros::{self, RosWriteOptions};

struct Arrays {
    time: Vec<f64>,
    q: Vec<f64>,
    gripper: Vec<Gripper>,
    objects: Vec<Isometry3<f64>>,
}

/// What a user would have recorded of a scripted demonstration: no grasp or mate flags.
fn arrays(d: &Demonstration) -> Arrays {
    Arrays {
        time: d.steps.iter().map(|s| s.time).collect(),
        q: d.steps.iter().flat_map(|s| s.q.iter().copied()).collect(),
        gripper: d.steps.iter().map(|s| s.gripper).collect(),
        objects: d
            .steps
            .iter()
            .flat_map(|s| s.objects.iter().copied())
            .collect(),
    }
}

fn from_arrays(model: &TaskModel, a: &Arrays) -> skillplan::sim::Result<Recording> {
    Recording::from_arrays(model, &a.time, &a.q, &a.gripper, &a.objects, None)
}

/// The demonstrator's own view of its demonstration: object 0 held and objects 0 and 1
/// mated exactly while its replica says so.
fn demonstrators(model: &TaskModel, d: &Demonstration) -> Recording {
    let mut rec = from_arrays(model, &arrays(d)).unwrap();
    for (i, s) in d.steps.iter().enumerate() {
        rec.held[i] = s.held.then(|| (0, s.ee.inverse() * s.objects[0]));
        rec.mates[i] = if s.mated { vec![(0, 1)] } else { Vec::new() };
    }
    rec
}

fn model(task: Task) -> TaskModel {
    TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap()
}

/// Whether two segmentations have the same labels in the same order with bounds within
/// `slack` steps; the largest offset goes into `worst`.
fn close_segments(
    a: &[(String, usize, usize)],
    b: &[(String, usize, usize)],
    slack: usize,
    worst: &mut usize,
) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            let off = x.1.abs_diff(y.1).max(x.2.abs_diff(y.2));
            *worst = (*worst).max(off);
            x.0 == y.0 && off <= slack
        })
}

/// Steps where the recording's held object and mated pairs equal the demonstrator's flags.
fn agreement(rec: &Recording, d: &Demonstration) -> (usize, usize) {
    let mut held = 0;
    let mut mated = 0;
    for (i, s) in d.steps.iter().enumerate() {
        if rec.held[i].map(|h| h.0) == s.held.then_some(0) {
            held += 1;
        }
        let want: &[(usize, usize)] = if s.mated { &[(0, 1)] } else { &[] };
        if rec.mates[i] == want {
            mated += 1;
        }
    }
    (held, mated)
}

/// For seeded scripted demonstrations of both tasks, the recording built from the raw
/// arrays segments exactly as the demonstrator's own recording does, and the inferred held
/// object and mated pairs agree with the demonstrator's flags on every step (measured: all
/// 12239 assembly and 9881 workshop steps), the held object's pose in the end frame within
/// a millimetre of the demonstrator's.
#[test]
fn arrays_give_the_demonstrators_segments_and_grasps() {
    for task in [Task::Assembly, Task::Workshop] {
        let model = model(task);
        let demos = demonstrations(task, &model, 12, 77, &DemoConfig::default()).unwrap();
        let (mut steps, mut held_ok, mut mated_ok, mut worst, mut exact) = (0, 0, 0, 0, 0);
        let mut grasps = 0;
        for (k, d) in demos.iter().enumerate() {
            let ours = from_arrays(&model, &arrays(d)).unwrap();
            let theirs = demonstrators(&model, d);
            assert_eq!(ours.len(), theirs.len());
            for i in 0..ours.len() {
                assert!(
                    (ours.ee[i].translation.vector - theirs.ee[i].translation.vector).norm()
                        < 1e-12
                );
                assert!(ours.ee[i].rotation.angle_to(&theirs.ee[i].rotation) < 1e-9);
                if let (Some((a, pa)), Some((b, pb))) = (ours.held[i], theirs.held[i]) {
                    assert_eq!(a, b);
                    let off = (pa.translation.vector - pb.translation.vector).norm();
                    assert!(off < 1e-3, "{task:?} demo {k} step {i}: held {off} m off");
                    grasps += 1;
                }
            }
            let a = ours.segments(&model, 3).unwrap();
            let b = theirs.segments(&model, 3).unwrap();
            assert!(
                close_segments(&a, &b, 2, &mut worst),
                "{task:?} demo {k}:\n ours   {a:?}\n theirs {b:?}"
            );
            if a == b {
                exact += 1;
            }
            let (h, m) = agreement(&ours, d);
            held_ok += h;
            mated_ok += m;
            steps += d.steps.len();
        }
        eprintln!(
            "{task:?}: held agrees on {held_ok}/{steps} steps, mated on {mated_ok}/{steps}; \
             segments identical in {exact}/{} demos, bounds at most {worst} steps apart",
            demos.len()
        );
        assert!(grasps > 100, "{task:?}: {grasps} held steps compared");
        assert_eq!(
            exact,
            demos.len(),
            "{task:?}: segments differ (at most {worst} steps)"
        );
        assert_eq!(held_ok, steps, "{task:?}: held");
        assert_eq!(mated_ok, steps, "{task:?}: mated");
    }
}

fn err_text(r: skillplan::sim::Result<Recording>) -> (String, Option<usize>, String) {
    match r {
        Err(Error::Recording {
            field,
            step,
            message,
        }) => (field.to_string(), step, message),
        other => panic!("expected a recording error, got {other:?}"),
    }
}

/// Every bad input is a typed error naming the field (and the step where one is at fault).
#[test]
fn bad_arrays_are_errors_naming_field_and_step() {
    let task = Task::Workshop;
    let model = model(task);
    let robot = task.robot().unwrap();
    let d = &demonstrations(task, &model, 1, 3, &DemoConfig::default()).unwrap()[0];
    let good = arrays(d);
    let dof = robot.dof();
    let n = good.time.len();
    let run = |f: &dyn Fn(&mut Arrays)| {
        let mut a = Arrays {
            time: good.time.clone(),
            q: good.q.clone(),
            gripper: good.gripper.clone(),
            objects: good.objects.clone(),
        };
        f(&mut a);
        err_text(from_arrays(&model, &a))
    };
    let (f, s, m) = run(&|a| a.time.clear());
    assert_eq!((f.as_str(), s), ("time", None), "{m}");
    let (f, _, m) = run(&|a| a.time.pop().map(|_| ()).unwrap());
    assert_eq!(f, "q", "{m}");
    assert!(m.contains(&format!("{n} rows for {} steps", n - 1)), "{m}");
    let (f, _, m) = run(&|a| a.q.truncate(n * dof - 1));
    assert_eq!(f, "q");
    assert!(
        m.contains("robot 'ur5'") && m.contains(&format!("{dof} joints")),
        "{m}"
    );
    let (f, _, m) = run(&|a| a.gripper.truncate(3));
    assert_eq!(f, "gripper", "{m}");
    let (f, _, m) = run(&|a| a.objects.truncate(5));
    assert_eq!(f, "objects");
    assert!(m.contains("sander, vise"), "{m}");
    let (f, s, m) = run(&|a| a.time[7] = f64::NAN);
    assert_eq!((f.as_str(), s), ("time", Some(7)), "{m}");
    let (f, s, m) = run(&|a| a.time[9] = a.time[8]);
    assert_eq!((f.as_str(), s), ("time", Some(9)), "{m}");
    assert!(m.contains("does not increase"), "{m}");
    let (f, s, m) = run(&|a| a.q[4 * dof + 2] = f64::INFINITY);
    assert_eq!((f.as_str(), s), ("q", Some(4)), "{m}");
    assert!(m.contains("elbow_joint"), "{m}");
    let (f, s, m) = run(&|a| a.objects[2 * 6 + 1].translation.vector.x = f64::NAN);
    assert_eq!((f.as_str(), s), ("objects", Some(6)), "{m}");
    assert!(m.contains("'vise'"), "{m}");
    let (f, s, m) = run(&|a| {
        a.objects[2 * 5] = Isometry3::from_parts(
            a.objects[10].translation,
            UnitQuaternion::new_unchecked(Quaternion::new(1.0, 0.1, 0.0, 0.0)),
        )
    });
    assert_eq!((f.as_str(), s), ("objects", Some(5)), "{m}");
    assert!(m.contains("'sander'") && m.contains("length"), "{m}");
    // Labels: their length, and skills of the task only.
    let mut labels = vec!["APPROACH".to_string(); n];
    let (f, s, m) = err_text(Recording::from_arrays(
        &model,
        &good.time,
        &good.q,
        &good.gripper,
        &good.objects,
        Some(labels[1..].to_vec()),
    ));
    assert_eq!((f.as_str(), s), ("labels", None), "{m}");
    labels[11] = "PLACE".into();
    let (f, s, m) = err_text(Recording::from_arrays(
        &model,
        &good.time,
        &good.q,
        &good.gripper,
        &good.objects,
        Some(labels.clone()),
    ));
    assert_eq!((f.as_str(), s), ("labels", Some(11)), "{m}");
    assert!(
        m.contains("'PLACE'") && m.contains("APPROACH, GRASP, LIFT"),
        "{m}"
    );
    // The message names it all.
    let e = from_arrays(
        &model,
        &Arrays {
            time: vec![0.0, 0.01, 0.005],
            q: good.q[..3 * dof].to_vec(),
            gripper: good.gripper[..3].to_vec(),
            objects: good.objects[..6].to_vec(),
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("recording: time at step 2: "), "{e}");
}

/// The user's labels take precedence over the spec's segmentation.
#[test]
fn user_labels_take_precedence() {
    let task = Task::Workshop;
    let model = model(task);
    let d = &demonstrations(task, &model, 1, 3, &DemoConfig::default()).unwrap()[0];
    let a = arrays(d);
    let n = a.time.len();
    let labels: Vec<String> = (0..n)
        .map(|i| if i < n / 2 { "GRASP" } else { "LIFT" }.to_string())
        .collect();
    let rec = Recording::from_arrays(&model, &a.time, &a.q, &a.gripper, &a.objects, Some(labels))
        .unwrap();
    assert_eq!(
        rec.segments(&model, 3).unwrap(),
        vec![("GRASP".into(), 0, n / 2), ("LIFT".into(), n / 2, n)]
    );
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("skillplan-arm-recording-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A recording written in the ROS 2 layout (`/joint_states`, objects on `/tf`, fixed ones
/// on `/tf_static`, `/gripper/command`) reads back as the same recording: the same joint
/// values and poses bit for bit, time to a nanosecond, the same commands, held objects,
/// mates and segments. Without `/gripper/command` the command read from the jaw's motion
/// agrees on at least 99% of the steps (measured: every step of 2 demonstrations per task;
/// a close command given to a jaw that cannot move would be missed) and the segments stay
/// within 2 steps (measured: identical).
#[test]
fn ros_layout_round_trips() {
    for task in [Task::Assembly, Task::Workshop] {
        let model = model(task);
        let demos = demonstrations(task, &model, 2, 5, &DemoConfig::default()).unwrap();
        let (mut steps, mut same_cmd, mut worst) = (0, 0, 0);
        for (k, d) in demos.iter().enumerate() {
            let rec = from_arrays(&model, &arrays(d)).unwrap();
            let path = tmp(&format!("{}_{k}.mcap", task.name()));
            ros::save_recording(&path, &model, &rec, &RosWriteOptions::default()).unwrap();
            let back = ros::read_recording(&model, &path).unwrap();
            assert_eq!(back.len(), rec.len());
            for i in 0..rec.len() {
                assert!((back.time[i] - rec.time[i]).abs() < 1e-9, "step {i}");
            }
            assert_eq!(back.q, rec.q);
            assert_eq!(back.objects, rec.objects);
            assert_eq!(back.gripper, rec.gripper);
            assert_eq!(back.held, rec.held);
            assert_eq!(back.mates, rec.mates);
            assert_eq!(
                back.segments(&model, 3).unwrap(),
                rec.segments(&model, 3).unwrap()
            );
            // Without the command topic (nor the robot's links on /tf).
            let opts = RosWriteOptions {
                gripper_command: false,
                robot_links: false,
                ..RosWriteOptions::default()
            };
            ros::save_recording(&path, &model, &rec, &opts).unwrap();
            let derived = ros::read_recording(&model, &path).unwrap();
            same_cmd += derived
                .gripper
                .iter()
                .zip(&rec.gripper)
                .filter(|(a, b)| a == b)
                .count();
            steps += rec.len();
            let a = derived.segments(&model, 3).unwrap();
            let b = rec.segments(&model, 3).unwrap();
            assert!(
                close_segments(&a, &b, 2, &mut worst),
                "{task:?} demo {k}: from the jaw {a:?}\n with the command {b:?}"
            );
            std::fs::remove_file(&path).unwrap();
        }
        eprintln!(
            "{task:?}: the command read from the jaw agrees on {same_cmd}/{steps} steps; \
             segments at most {worst} steps apart"
        );
        assert!(same_cmd * 100 >= steps * 99, "{task:?}: {same_cmd}/{steps}");
    }
}

/// The jaw's motion gives the command: closing is closed, opening is open, a still jaw
/// keeps the last command, noise below the hysteresis changes nothing.
#[test]
fn gripper_command_from_the_jaw() {
    let model = model(Task::Workshop);
    let dof = model.robot().dof();
    let jaw = model.gripper_q()[0];
    let values = [
        0.0425, 0.0425, 0.0424, 0.0415, 0.0405, 0.0300, 0.0300, 0.0302, 0.0310, 0.0320, 0.0320,
    ];
    let mut q = vec![0.0; values.len() * dof];
    for (i, v) in values.iter().enumerate() {
        q[i * dof + jaw] = *v;
    }
    let o = Gripper::Open;
    let c = Gripper::Close;
    assert_eq!(
        gripper_from_jaw(&model, &q).unwrap(),
        [o, o, o, c, c, c, c, c, o, o, o]
    );
}

fn write_log(path: &PathBuf, f: impl FnOnce(&mut LogWriter<std::io::BufWriter<std::fs::File>>)) {
    let mut w = LogWriter::create(path).unwrap();
    f(&mut w);
    w.finish().unwrap();
}

fn tf(parent: &str, child: &str, t: u64, p: [f64; 3]) -> TransformStamped {
    TransformStamped {
        header: Header::new(t, parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: p,
            rotation: [0.0, 0.0, 0.0, 1.0],
        },
    }
}

fn joint_state(model: &TaskModel, t: u64, names: Vec<String>) -> JointState {
    let n = names.len();
    let _ = model;
    JointState {
        header: Header::new(t, ""),
        name: names,
        position: vec![0.1; n],
        velocity: Vec::new(),
        effort: Vec::new(),
    }
}

/// What a user's log may lack or get wrong is an error naming the file and the topic, the
/// joint or the object; objects may be given in a frame `/tf_static` links to the base
/// (here `world`, shifted), and stay where their latest transform put them.
#[test]
fn ros_logs_errors_and_frames() {
    let model = model(Task::Workshop);
    let robot = model.robot();
    let names: Vec<String> = robot.q_names().map(String::from).collect();
    let base = robot.link_name(0).to_string();
    let path = tmp("user.mcap");

    // No /joint_states.
    write_log(&path, |w| {
        w.write(
            TF,
            0,
            &TfMessage {
                transforms: vec![tf(&base, "sander", 1, [0.4, 0.0, 0.05])],
            },
        )
        .unwrap()
    });
    let e = ros::read_recording(&model, &path).unwrap_err();
    assert!(matches!(e, Error::MissingChannel { .. }), "{e}");
    let m = e.to_string();
    assert!(
        m.contains("user.mcap") && m.contains("'/joint_states'"),
        "{m}"
    );

    // A joint the robot does not have, and one it lacks.
    let mut extra = names.clone();
    extra.push("gantry_joint".into());
    write_log(&path, |w| {
        w.write(JS, 5, &joint_state(&model, 5, extra)).unwrap()
    });
    let m = ros::read_recording(&model, &path).unwrap_err().to_string();
    assert!(
        m.contains("'gantry_joint'") && m.contains("robot 'ur5'"),
        "{m}"
    );
    write_log(&path, |w| {
        w.write(JS, 5, &joint_state(&model, 5, names[1..].to_vec()))
            .unwrap()
    });
    let m = ros::read_recording(&model, &path).unwrap_err().to_string();
    assert!(m.contains(&format!("lacks joint(s) {}", names[0])), "{m}");

    // An object never seen, then one in an unknown frame.
    let steps = |w: &mut LogWriter<_>, objs: &[TransformStamped]| {
        for k in 0..4u64 {
            let t = 1_000 + k * 10_000_000;
            w.write(JS, t, &joint_state(&model, t, names.clone()))
                .unwrap();
            if k == 1 {
                w.write(
                    TF,
                    t,
                    &TfMessage {
                        transforms: objs.to_vec(),
                    },
                )
                .unwrap();
            }
        }
    };
    write_log(&path, |w| {
        steps(w, &[tf(&base, "sander", 10_001_000, [0.4, 0.0, 0.05])])
    });
    let m = ros::read_recording(&model, &path).unwrap_err().to_string();
    assert!(
        m.contains("object 'vise'") && m.contains("frames seen: sander"),
        "{m}"
    );
    write_log(&path, |w| {
        steps(
            w,
            &[
                tf(&base, "sander", 10_001_000, [0.4, 0.0, 0.05]),
                tf("camera", "vise", 10_001_000, [0.4, 0.3, 0.06]),
            ],
        )
    });
    let m = ros::read_recording(&model, &path).unwrap_err().to_string();
    assert!(
        m.contains("'camera'") && m.contains(&format!("base frame '{base}'")),
        "{m}"
    );

    // A quaternion that is not a rotation, and a command topic of another type.
    let mut skew = tf(&base, "vise", 10_001_000, [0.4, 0.3, 0.06]);
    skew.transform.rotation = [0.0, 0.0, 0.0, 2.0];
    write_log(&path, |w| {
        steps(
            w,
            &[
                tf(&base, "sander", 10_001_000, [0.4, 0.0, 0.05]),
                skew.clone(),
            ],
        )
    });
    let m = ros::read_recording(&model, &path).unwrap_err().to_string();
    assert!(
        m.contains("object 'vise'") && m.contains("not a rotation"),
        "{m}"
    );
    write_log(&path, |w| {
        w.write(
            ros::GRIPPER_COMMAND,
            0,
            &StringMsg {
                data: "close".into(),
            },
        )
        .unwrap();
        steps(
            w,
            &[
                tf(&base, "sander", 10_001_000, [0.4, 0.0, 0.05]),
                tf(&base, "vise", 10_001_000, [0.4, 0.3, 0.06]),
            ],
        );
    });
    let e = ros::read_recording(&model, &path).unwrap_err();
    assert!(matches!(e, Error::UnknownSchema { .. }), "{e}");
    assert!(e.to_string().contains("std_msgs/msg/Bool"), "{e}");

    // `world` above the base, shifted by 1 m in x: objects given in `world` land in the base.
    write_log(&path, |w| {
        w.write(
            TF_STATIC,
            0,
            &TfMessage {
                transforms: vec![tf("world", &base, 0, [1.0, 0.0, 0.0])],
            },
        )
        .unwrap();
        steps(
            w,
            &[
                tf("world", "sander", 10_001_000, [1.4, 0.0, 0.05]),
                tf(&base, "vise", 10_001_000, [0.4, 0.3, 0.06]),
            ],
        );
    });
    let rec = ros::read_recording(&model, &path).unwrap();
    assert_eq!(rec.len(), 4);
    assert!((rec.time[3] - 0.03).abs() < 1e-12);
    for i in 0..4 {
        // Before its first transform an object is where that transform puts it.
        assert!(
            (rec.objects[i][0].translation.vector - Vector3::new(0.4, 0.0, 0.05)).norm() < 1e-12
        );
        assert!(
            (rec.objects[i][1].translation.vector - Vector3::new(0.4, 0.3, 0.06)).norm() < 1e-12
        );
        assert_eq!(rec.q[i], vec![0.1; names.len()]);
    }
    std::fs::remove_file(&path).unwrap();
}

const JS: &str = ros::JOINT_STATES;
const TF: &str = ros::TF;
const TF_STATIC: &str = ros::TF_STATIC;

/// With the physics as the user's tracker (rapier's object poses after each step, not the
/// demonstrator's replica: the fingers push the object as they close, a mated link settles
/// on its face), the inferred grasp is rapier's own (the same finger rule on the same
/// poses; asserted on 99% of the steps, measured on all 4064 assembly and 3346 workshop
/// steps of 4 demonstrations each), the mates at the end are rapier's, and the segments stay
/// within 2 steps of the demonstrator's (measured: at most 1 step, where the physics' pose
/// crosses a predicate's threshold a step before or after the replica's).
#[test]
fn physics_poses_give_the_physics_grasp_and_the_demonstrators_segments() {
    use skillplan::sim::arm::demo::{DEMO_DT, execute};
    use skillplan::sim::arm::execute::ExecuteConfig;
    for task in [Task::Assembly, Task::Workshop] {
        let model = model(task);
        let robot = task.robot().unwrap();
        let demos = demonstrations(task, &model, 4, 21, &DemoConfig::default()).unwrap();
        let (mut steps, mut held_ok, mut worst) = (0, 0, 0);
        for (k, d) in demos.iter().enumerate() {
            let mut a = arrays(d);
            let cfg = ExecuteConfig {
                trace: true,
                ..ExecuteConfig::default()
            };
            let report = execute(&robot, &d.cell, &a.q, &a.gripper, DEMO_DT, &cfg).unwrap();
            a.objects = report.trace.iter().flatten().copied().collect();
            let rec = from_arrays(&model, &a).unwrap();
            for i in 0..rec.len() {
                let physics = report
                    .grasps
                    .iter()
                    .find(|g| g.step <= i && g.released.is_none_or(|r| i < r))
                    .map(|g| g.object);
                if rec.held[i].map(|h| h.0) == physics {
                    held_ok += 1;
                }
            }
            steps += rec.len();
            assert_eq!(
                rec.mates.last().unwrap(),
                &report.mated,
                "{task:?} demo {k}"
            );
            let theirs = demonstrators(&model, d);
            let a = rec.segments(&model, 3).unwrap();
            let b = theirs.segments(&model, 3).unwrap();
            assert!(
                close_segments(&a, &b, 2, &mut worst),
                "{task:?} demo {k}:\n physics {a:?}\n replica {b:?}"
            );
        }
        eprintln!(
            "{task:?} (rapier poses): held agrees with rapier's grasps on {held_ok}/{steps} \
             steps; segments at most {worst} steps from the demonstrator's"
        );
        assert!(held_ok * 100 >= steps * 99, "{task:?}: {held_ok}/{steps}");
    }
}
