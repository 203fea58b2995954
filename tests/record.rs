//! MCAP logs: round trips of the shared human trials bit for bit, damaged and foreign files,
//! and logging that does not change a plan.

mod common;

use std::path::{Path, PathBuf};

use skillplan::sim::Error;
use skillplan::sim::needle::generate::{RandomLevelConfig, random_level, random_start};
use skillplan::sim::needle::plan::{PlanConfig, plan};
use skillplan::sim::needle::skills::{LearnConfig, builtin_demonstrations, learn, pairs};
use skillplan::sim::needle::{Level, Trial, World};
use skillplan::sim::record::msgs::{NeedleStep, PlannerIteration, PlannerSamples, StringMsg};
use skillplan::sim::record::needle::{read_trial, save_plan, save_trial};
use skillplan::sim::record::{Durability, Log, LogWriter};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("skillplan-record-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn assert_same_rows(a: &Trial, b: &Trial) {
    assert_eq!(a.rows.len(), b.rows.len());
    for (r, s) in a.rows.iter().zip(&b.rows) {
        assert_eq!(r.t_ms, s.t_ms);
        for (u, v) in [
            (r.x, s.x),
            (r.y, s.y),
            (r.w, s.w),
            (r.movement, s.movement),
            (r.rotation, s.rotation),
        ] {
            assert_eq!(u.to_bits(), v.to_bits());
        }
    }
}

/// The shared trials as (level, trial, trial path).
fn human_trials(dir: &Path) -> Vec<(Level, Trial, PathBuf)> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| Trial::level_of(p).is_some())
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|p| {
            let l = Trial::level_of(&p).unwrap();
            let level = Level::load(dir.join(format!("environment_{l}.txt"))).unwrap();
            (level, Trial::load(&p).unwrap(), p)
        })
        .collect()
}

#[test]
fn every_human_trial_round_trips_bit_for_bit() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    let trials = human_trials(&dir);
    assert_eq!(trials.len(), 40);
    for (level, trial, p) in &trials {
        let out = tmp(&format!(
            "{}.mcap",
            p.file_stem().unwrap().to_str().unwrap()
        ));
        let stats = save_trial(&out, level, trial).unwrap();
        assert_eq!(stats.steps, trial.rows.len());
        let back = read_trial(&out).unwrap();
        assert!(back.damage.is_none());
        assert_same_rows(trial, &back.trial);
        assert_eq!(&back.level, level);
        assert_eq!(back.labels.len(), trial.rows.len());
        assert_eq!(back.steps_expected, Some(trial.rows.len()));
        // And the CSV written from the MCAP is the CSV of the original rows.
        assert_eq!(back.trial.to_text(), trial.to_text());
        std::fs::remove_file(&out).unwrap();
    }
}

/// A demonstration of the built-in demonstrator, long enough for several chunks.
fn demo() -> (Level, Trial) {
    let mut data = builtin_demonstrations(3, 1, 5).unwrap();
    let (level, mut trials) = data.remove(2);
    (level, trials.remove(0))
}

/// Top-level records of an MCAP file: (offset, opcode, length).
fn records(b: &[u8]) -> Vec<(usize, u8, usize)> {
    let mut v = Vec::new();
    let mut pos = 8;
    while pos + 9 <= b.len() {
        let len = u64::from_le_bytes(b[pos + 1..pos + 9].try_into().unwrap()) as usize;
        v.push((pos, b[pos], len));
        pos += 9 + len;
    }
    v
}

#[test]
fn a_file_cut_short_is_read_up_to_the_damage_with_a_warning() {
    let (level, trial) = demo();
    let p = tmp("cut.mcap");
    save_trial(&p, &level, &trial).unwrap();
    let full = std::fs::read(&p).unwrap();
    let chunks = records(&full).iter().filter(|r| r.1 == 0x06).count();
    assert!(chunks >= 3, "{chunks} chunks");
    let cut = tmp("cut-short.mcap");
    std::fs::write(&cut, &full[..full.len() * 6 / 10]).unwrap();
    let d = read_trial(&cut).unwrap();
    let damage = d.damage.as_ref().expect("damage reported");
    assert_eq!(damage.file_len, (full.len() * 6 / 10) as u64);
    assert!(damage.bytes_dropped > 0 && damage.messages_lost.is_none());
    assert!(damage.cause.contains("chunk"), "{}", damage.cause);
    let n = d.trial.rows.len();
    assert!(n > 0 && n < trial.rows.len(), "{n} of {}", trial.rows.len());
    assert_same_rows(
        &Trial {
            rows: trial.rows[..n].to_vec(),
        },
        &d.trial,
    );
    let w = d.warning(&cut).unwrap();
    assert!(
        w.contains(&format!("kept {n} of {} steps", trial.rows.len())),
        "{w}"
    );
    assert!(w.contains("cut-short.mcap"), "{w}");
    // Cut inside the magic: not MCAP at all.
    std::fs::write(&cut, &full[..5]).unwrap();
    let e = read_trial(&cut).unwrap_err();
    assert!(
        matches!(e, Error::Mcap { .. }) && e.to_string().contains("magic"),
        "{e}"
    );
}

#[test]
fn a_corrupted_chunk_fails_its_crc_and_what_precedes_it_is_kept() {
    let (level, trial) = demo();
    let p = tmp("crc.mcap");
    save_trial(&p, &level, &trial).unwrap();
    let mut b = std::fs::read(&p).unwrap();
    let total = Log::read(&p).unwrap().messages.len() as u64;
    let chunks: Vec<_> = records(&b).into_iter().filter(|r| r.1 == 0x06).collect();
    let (at, _, len) = chunks[1];
    // A byte near the end of the second chunk's compressed data.
    b[at + 9 + len - 20] ^= 0x55;
    std::fs::write(&p, &b).unwrap();
    let d = read_trial(&p).unwrap();
    let damage = d.damage.as_ref().expect("damage reported");
    assert_eq!(damage.offset, at as u64);
    assert!(damage.cause.contains("corrupted chunk"), "{}", damage.cause);
    // The summary is intact, so the count of lost messages is known exactly.
    assert!(damage.messages_lost.unwrap() > 0);
    assert_eq!(
        damage.messages_read as u64 + damage.messages_lost.unwrap(),
        total
    );
    let n = d.trial.rows.len();
    assert!(n > 0 && n < trial.rows.len());
    assert_same_rows(
        &Trial {
            rows: trial.rows[..n].to_vec(),
        },
        &d.trial,
    );
    assert!(d.warning(&p).unwrap().contains("messages lost"));
}

#[test]
fn an_unknown_schema_and_a_missing_channel_are_clear_errors() {
    let (level, _) = demo();
    // /needle/step with another message type.
    let p = tmp("schema.mcap");
    let mut w = LogWriter::create(&p).unwrap();
    w.add_topic::<StringMsg>("/needle/level", Durability::TransientLocal, &[])
        .unwrap();
    w.write(
        "/needle/level",
        0,
        &StringMsg {
            data: level.to_text(),
        },
    )
    .unwrap();
    w.write(
        "/needle/step",
        0,
        &StringMsg {
            data: "1,2,3".into(),
        },
    )
    .unwrap();
    w.finish().unwrap();
    let e = read_trial(&p).unwrap_err();
    assert!(matches!(e, Error::UnknownSchema { .. }), "{e}");
    let m = e.to_string();
    assert!(
        m.contains("schema.mcap")
            && m.contains("'/needle/step'")
            && m.contains("std_msgs/msg/String")
            && m.contains("skillplan_msgs/msg/NeedleStep"),
        "{m}"
    );
    // No /needle/level.
    let p = tmp("missing.mcap");
    let mut w = LogWriter::create(&p).unwrap();
    w.write("/needle/step", 0, &NeedleStep::default()).unwrap();
    w.finish().unwrap();
    let e = read_trial(&p).unwrap_err();
    assert!(matches!(e, Error::MissingChannel { .. }), "{e}");
    let m = e.to_string();
    assert!(
        m.contains("missing.mcap") && m.contains("'/needle/level'") && m.contains("/needle/step"),
        "{m}"
    );
    // A trial CSV is not MCAP.
    let p = tmp("trial_1_1.csv");
    std::fs::write(&p, "0,1,2,3,4,5\n").unwrap();
    let e = read_trial(&p).unwrap_err();
    assert!(e.to_string().contains("trial_1_1.csv") && e.to_string().contains("not an MCAP"));
}

#[test]
fn logging_a_plan_and_its_samples_does_not_change_it_and_the_trace_reads_back() {
    let data = builtin_demonstrations(6, 2, 3).unwrap();
    let demos = pairs(&data);
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    let world = World::new(random_level(&RandomLevelConfig::default(), 4).unwrap());
    let mut cfg = PlanConfig {
        seed: 9,
        ..PlanConfig::default()
    };
    cfg.cem.n_iter = 4;
    cfg.cem.n_samples = 40;
    let start = random_start(1920.0, 1080.0);
    let plain = plan(&world, start, &lib, &cfg).unwrap();
    cfg.cem.record_samples = true;
    let traced = plan(&world, start, &lib, &cfg).unwrap();
    assert_same_rows(&plain.trial, &traced.trial);
    assert_eq!(plain.outcome, traced.outcome);
    assert_eq!(plain.labels, traced.labels);
    let p = tmp("plan.mcap");
    save_plan(&p, &world.level, &traced).unwrap();
    let back = read_trial(&p).unwrap();
    assert_same_rows(&traced.trial, &back.trial);
    assert_eq!(back.labels, traced.labels);
    let log = Log::read(&p).unwrap();
    let its = log
        .decode::<PlannerIteration>("/planner/iteration")
        .unwrap();
    let samples = log.decode::<PlannerSamples>("/planner/samples").unwrap();
    let traces: Vec<_> = traced
        .actions
        .iter()
        .flat_map(|a| a.trace.iter().map(move |t| (a, t)))
        .collect();
    assert_eq!(its.len(), traces.len());
    assert_eq!(samples.len(), traces.len());
    for ((_, it), ((_, s), (a, t))) in its.iter().zip(samples.iter().zip(&traces)) {
        assert_eq!(it.action, a.action);
        assert_eq!(it.cost.to_bits(), t.cost.to_bits());
        assert_eq!(it.mean, t.mean);
        assert_eq!(it.accepted as usize, t.accepted);
        let recs = t.samples.as_ref().unwrap();
        assert_eq!(s.accepted.len(), recs.len());
        assert_eq!(s.params.len(), recs.len() * s.dim as usize);
        for (k, r) in recs.iter().enumerate() {
            assert_eq!(s.accepted[k], r.rejection.is_none());
            assert_eq!(
                &s.params[k * s.dim as usize..(k + 1) * s.dim as usize],
                r.xi.as_slice()
            );
            match r.log_weight {
                Some(lw) => assert_eq!(s.log_weights[k].to_bits(), lw.to_bits()),
                None => assert!(s.log_weights[k].is_nan()),
            }
        }
    }
    // Iterations are 20 ms apart on the log's clock.
    assert_eq!(its[1].0 - its[0].0, 20_000_000);
}

#[test]
fn convert_turns_csv_into_mcap_and_back_losing_nothing() {
    use skillplan::sim::record::needle::convert;
    let (level, trial) = demo();
    let (csv, lv, mcap) = (
        tmp("trial_2_5.csv"),
        tmp("environment_2.txt"),
        tmp("trial_2_5.mcap"),
    );
    trial.save(&csv).unwrap();
    level.save(&lv).unwrap();
    let e = convert(&csv, &mcap, None).unwrap_err();
    assert!(e.to_string().contains("--level"), "{e}");
    assert_eq!(
        convert(&csv, &mcap, Some(&lv)).unwrap().steps,
        trial.rows.len()
    );
    let (csv2, lv2) = (tmp("back.csv"), tmp("back_level.txt"));
    let c = convert(&mcap, &csv2, Some(&lv2)).unwrap();
    assert!(c.warning.is_none());
    assert_eq!(std::fs::read(&csv).unwrap(), std::fs::read(&csv2).unwrap());
    assert_eq!(Level::load(&lv2).unwrap(), level);
    let e = convert(&csv, &csv2, None).unwrap_err();
    assert!(e.to_string().contains(".mcap"), "{e}");
    // The learner reads a folder of MCAP demonstrations like one of CSVs.
    use skillplan::sim::record::needle::load_demonstrations;
    let dir = tmp("mcap-demos");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(&mcap, dir.join("trial_2_5.mcap")).unwrap();
    save_trial(dir.join("other.mcap"), &level, &trial).unwrap();
    let demos = load_demonstrations(&dir, |l| l == 2).unwrap();
    assert_eq!(demos.len(), 2);
    assert_eq!(demos[0].0, level);
    assert_same_rows(&demos[0].1[0], &trial);
    assert!(load_demonstrations(&dir, |l| l == 3).unwrap().len() == 1);
}

#[test]
fn a_schema_in_another_encoding_is_an_unknown_schema() {
    // A foreign writer: /needle/step as JSON schema and JSON messages.
    let p = tmp("json.mcap");
    let f = std::io::BufWriter::new(std::fs::File::create(&p).unwrap());
    let mut w = mcap::Writer::new(f).unwrap();
    let sid = w
        .add_schema("skillplan_msgs/msg/NeedleStep", "jsonschema", b"{}")
        .unwrap();
    let cid = w
        .add_channel(sid, "/needle/step", "json", &Default::default())
        .unwrap();
    let h = mcap::records::MessageHeader {
        channel_id: cid,
        sequence: 0,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&h, b"{}").unwrap();
    w.finish().unwrap();
    drop(w);
    let e = read_trial(&p).unwrap_err();
    assert!(matches!(e, Error::UnknownSchema { .. }), "{e}");
    let m = e.to_string();
    assert!(
        m.contains("json.mcap") && m.contains("schema encoding 'jsonschema'"),
        "{m}"
    );
}

/// Whether two poses agree to `tol` in every translation and quaternion coordinate.
fn same_pose(a: &nalgebra::Isometry3<f64>, b: &nalgebra::Isometry3<f64>, tol: f64) -> bool {
    let d = (a.translation.vector - b.translation.vector).amax();
    let q = (a.rotation.coords - b.rotation.coords).amax();
    d <= tol && q <= tol
}

/// A pose of a marker or a transform as an isometry.
fn iso_of(t: &skillplan::sim::record::msgs::Transform) -> nalgebra::Isometry3<f64> {
    let [x, y, z, w] = t.rotation;
    let [a, b, c] = t.translation;
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(a, b, c),
        nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, x, y, z)),
    )
}

/// A scripted workshop demonstration written in the ROS 2 layout reads back as itself, and
/// its `/scene` shows the table and the spec's objects where the first step has them, in
/// the base frame; `/scene` is written again only when an object moved (so far fewer times
/// than there are steps, and the last one within 1 mm of the last step), and a reader does
/// not need it.
#[test]
fn an_arm_demonstration_round_trips_with_its_scene() {
    use skillplan::sim::arm::demo::{Task, recordings};
    use skillplan::sim::record::msgs::{JointState, MarkerArray};
    use skillplan::sim::record::ros::{
        JOINT_STATES, RosWriteOptions, SCENE, SCENE_MOVE, TABLE_NS, read_recording,
        recording_from_log, save_recording,
    };
    let model = Task::Workshop.model().unwrap();
    let recs = recordings(Task::Workshop, &model, 1, 7).unwrap();
    let rec = &recs[0];
    let p = tmp("arm-demo.mcap");
    save_recording(&p, &model, rec, &RosWriteOptions::default()).unwrap();
    let back = read_recording(&model, &p).unwrap();
    assert_eq!(back.len(), rec.len());
    for i in 0..rec.len() {
        assert!((back.time[i] - rec.time[i]).abs() < 1e-9, "step {i}");
        for (a, b) in back.q[i].iter().zip(&rec.q[i]) {
            assert!((a - b).abs() <= 1e-9, "step {i}: q {a} != {b}");
        }
        for (a, b) in back.objects[i].iter().zip(&rec.objects[i]) {
            assert!(same_pose(a, b, 1e-9), "step {i}: {a} != {b}");
        }
    }
    assert_eq!(back.gripper, rec.gripper);
    assert_eq!(back.labels, rec.labels);

    let log = Log::read(&p).unwrap();
    let base = model.robot().link_name(0);
    let scene = log.decode::<MarkerArray>(SCENE).unwrap();
    eprintln!(
        "workshop demonstration (seed 7): {} steps, {} /scene messages, {} bytes",
        rec.len(),
        scene.len(),
        std::fs::metadata(&p).unwrap().len()
    );
    let first_step = log.decode::<JointState>(JOINT_STATES).unwrap()[0].0;
    assert_eq!(scene[0].0, first_step);
    let mut namespaces: Vec<&str> = scene[0].1.markers.iter().map(|m| m.ns.as_str()).collect();
    namespaces.dedup();
    let mut expected: Vec<&str> = vec![TABLE_NS];
    expected.extend(model.objects().iter().map(|o| o.name.as_str()));
    assert_eq!(namespaces, expected);
    let table = model.table();
    for m in &scene[0].1.markers {
        assert_eq!(m.header.frame_id, base);
        // The workshop has no capsules: a marker's id is its shape's index.
        let k = m.id as usize;
        let want = if m.ns == TABLE_NS {
            table.pose * table.shapes[k].0
        } else {
            let o = model.objects().iter().position(|o| o.name == m.ns).unwrap();
            rec.objects[0][o] * model.objects()[o].geometry.shapes[k].0
        };
        assert!(same_pose(&iso_of(&m.pose), &want, 1e-12), "{} {k}", m.ns);
        if m.ns != TABLE_NS && k == 0 {
            // The first shape of each workshop object sits at the object's own frame.
            let o = model.objects().iter().position(|o| o.name == m.ns).unwrap();
            assert!(same_pose(&iso_of(&m.pose), &rec.objects[0][o], 1e-12));
        }
    }
    assert!(
        scene.len() > 1 && scene.len() < rec.len() / 2,
        "{} scene messages for {} steps",
        scene.len(),
        rec.len()
    );
    let last = &scene.last().unwrap().1;
    for (o, obj) in model.objects().iter().enumerate() {
        let m = last.markers.iter().find(|m| m.ns == obj.name && m.id == 0);
        let end = rec.objects.last().unwrap()[o].translation.vector;
        let shown = iso_of(&m.unwrap().pose).translation.vector;
        assert!((shown - end).norm() <= SCENE_MOVE + 1e-12, "{}", obj.name);
    }
    // Without /scene the log reads the same.
    let mut bare = log.clone();
    let ci = bare.channels.iter().position(|c| c.topic == SCENE).unwrap();
    bare.messages.retain(|m| m.channel != ci);
    bare.channels[ci].topic = "/unrelated".into();
    assert_eq!(recording_from_log(&model, &bare).unwrap(), back);
    std::fs::remove_file(&p).unwrap();
}

/// A workshop trial run from the learned skills, saved with its planner trace, reads back
/// with the trial's joints, commands and labels and the physics' object poses;
/// `/planner/iteration` holds every skill's costs in order. A trial run without the
/// physics' trace is a clear error, and no file is written.
#[test]
fn an_arm_trial_is_logged_with_its_skills_and_costs() {
    use skillplan::sim::arm::collision::RobotCollider;
    use skillplan::sim::arm::demo::{Task, recordings};
    use skillplan::sim::arm::world::run::{RunConfig, run_trial};
    use skillplan::sim::arm::world::{learn, learn_starts};
    use skillplan::sim::record::ros::{
        PLANNER_ITERATION, RosWriteOptions, read_recording, save_trial,
    };
    let task = Task::Workshop;
    let model = task.model().unwrap();
    let collider = RobotCollider::new(model.robot()).unwrap();
    let recs = recordings(task, &model, 4, 11).unwrap();
    let lib = learn(&model, &recs, &Default::default()).unwrap();
    let starts = learn_starts(&model, &recs, 3).unwrap();
    let objects = model.random_scene(3001).unwrap();
    let mut cfg = RunConfig::default();
    cfg.execute.trace = true;
    let t = std::time::Instant::now();
    let trial = run_trial(&model, &collider, &lib, &starts, objects.clone(), &cfg).unwrap();
    eprintln!(
        "trial: success {}, {} skills, {} steps, {:.1} s",
        trial.success,
        trial.skills.len(),
        trial.gripper.len(),
        t.elapsed().as_secs_f64()
    );
    let p = tmp("arm-trial.mcap");
    save_trial(&p, &model, &trial, &RosWriteOptions::default()).unwrap();
    eprintln!("trial log: {} bytes", std::fs::metadata(&p).unwrap().len());
    let back = read_recording(&model, &p).unwrap();
    let dof = model.robot().dof();
    let n = trial.gripper.len();
    assert_eq!(back.len(), n);
    for i in 0..n {
        assert_eq!(back.q[i], trial.q[i * dof..(i + 1) * dof], "step {i}");
        assert!(
            (back.time[i] - i as f64 * trial.dt).abs() < 1e-9,
            "step {i}"
        );
    }
    assert_eq!(back.gripper, trial.gripper);
    assert_eq!(back.labels.as_ref(), Some(&trial.labels));
    for (a, b) in back.objects[0].iter().zip(&trial.scene) {
        assert!(same_pose(a, b, 1e-9));
    }
    for (a, b) in back.objects[n - 1]
        .iter()
        .zip(trial.report.trace.last().unwrap())
    {
        assert!(same_pose(a, b, 1e-9));
    }
    let log = Log::read(&p).unwrap();
    let its = log.decode::<PlannerIteration>(PLANNER_ITERATION).unwrap();
    let costs: Vec<f64> = trial.skills.iter().flat_map(|s| s.costs.clone()).collect();
    assert!(!costs.is_empty());
    assert_eq!(its.iter().map(|(_, m)| m.cost).collect::<Vec<_>>(), costs);
    let names: Vec<&str> = trial
        .skills
        .iter()
        .flat_map(|s| s.costs.iter().map(move |_| s.name.as_str()))
        .collect();
    assert_eq!(
        its.iter()
            .map(|(_, m)| m.action.as_str())
            .collect::<Vec<_>>(),
        names
    );
    assert!(its.windows(2).all(|w| w[0].0 <= w[1].0));
    assert_eq!(
        log.metadata("trial").unwrap()["success"],
        trial.success.to_string()
    );

    // The same trial without the physics' trace.
    cfg.execute.trace = false;
    let plain = run_trial(&model, &collider, &lib, &starts, objects, &cfg).unwrap();
    assert_eq!(plain.q, trial.q);
    assert!(plain.report.trace.is_empty());
    let p = tmp("arm-trial-untraced.mcap");
    let e = save_trial(&p, &model, &plain, &RosWriteOptions::default()).unwrap_err();
    assert!(
        matches!(e, Error::Invalid { .. }) && e.to_string().contains("trace"),
        "{e}"
    );
    assert!(!p.exists());
}

/// A small log written by the `mcap` crate itself: channels `a` then `b`, one message on each
/// (in that order), chunked or not, compressed or not.
fn two_channel_log(chunks: bool, zstd: bool) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .use_chunks(chunks)
        .compression(zstd.then_some(mcap::Compression::Zstd))
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    let meta = std::collections::BTreeMap::new();
    for (seq, topic) in ["a", "b"].into_iter().enumerate() {
        let id = w.add_channel(0, topic, "cdr", &meta).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: seq as u32,
            log_time: seq as u64,
            publish_time: seq as u64,
        };
        w.write_to_known_channel(&header, &[0, 1, 0, 0, seq as u8])
            .unwrap();
        if chunks {
            w.flush().unwrap(); // one chunk per channel and message
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// Every length a file declares is checked against what the file holds before anything is
/// allocated: a huge string length in a channel record, a chunk declaring a huge uncompressed
/// size, and a huge record length inside an uncompressed chunk are each a damage at the
/// record that declares them (what precedes it is kept), never an allocation of that size
/// (the `mcap` crate's own record parser reserves a string's declared length; a chunk's
/// declared size used to reach an allocation of 1.3e18 bytes).
#[test]
fn declared_lengths_beyond_the_file_are_damage_not_allocations() {
    // A string length: the second channel's topic claims 4 GiB.
    let mut b = two_channel_log(false, false);
    let chans: Vec<_> = records(&b).into_iter().filter(|r| r.1 == 0x04).collect();
    assert!(
        chans.len() >= 2,
        "the data section and the summary list the channels"
    );
    let at = chans[1].0;
    b[at + 9 + 4..at + 9 + 8].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let log = Log::from_bytes(&b, "string.mcap").unwrap();
    let d = log.damage.as_ref().expect("damage reported");
    assert_eq!(d.offset, at as u64);
    assert!(d.cause.contains("string"), "{}", d.cause);
    assert_eq!((log.channels.len(), log.messages.len()), (1, 1));
    assert_eq!(log.channels[0].topic, "a");

    // A chunk's uncompressed size: the second chunk claims 2^60 bytes.
    let mut b = two_channel_log(true, true);
    let chunks: Vec<_> = records(&b).into_iter().filter(|r| r.1 == 0x06).collect();
    assert_eq!(chunks.len(), 2);
    let at = chunks[1].0;
    b[at + 9 + 16..at + 9 + 24].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let log = Log::from_bytes(&b, "chunk.mcap").unwrap();
    let d = log.damage.as_ref().expect("damage reported");
    assert_eq!(d.offset, at as u64);
    assert!(d.cause.contains("declares"), "{}", d.cause);
    assert_eq!((log.channels.len(), log.messages.len()), (1, 1));
    // The summary is intact: one message lost.
    assert_eq!(d.messages_lost, Some(1));

    // A record inside an uncompressed chunk (its CRC cleared, so nothing checks the bytes)
    // claims 2^62 bytes.
    let mut b = two_channel_log(true, false);
    let chunks: Vec<_> = records(&b).into_iter().filter(|r| r.1 == 0x06).collect();
    let at = chunks[1].0;
    let body = at + 9;
    b[body + 24..body + 28].copy_from_slice(&0u32.to_le_bytes());
    // Chunk body: start, end, uncompressed size, CRC, compression "" (4), compressed size.
    let first = body + 8 + 8 + 8 + 4 + 4 + 8;
    assert_eq!(b[first], 0x04, "the chunk starts with its channel record");
    b[first + 1..first + 9].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let log = Log::from_bytes(&b, "inner.mcap").unwrap();
    let d = log.damage.as_ref().expect("damage reported");
    assert_eq!(d.offset, at as u64);
    assert!(d.cause.contains("corrupted chunk"), "{}", d.cause);
    assert_eq!((log.channels.len(), log.messages.len()), (1, 1));

    // The same damage in the first record: nothing to keep, an error naming the file.
    let mut b = two_channel_log(false, false);
    let at = records(&b).into_iter().find(|r| r.1 == 0x04).unwrap().0;
    b[at + 9 + 4..at + 9 + 8].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
    let e = Log::from_bytes(&b, "first.mcap").unwrap_err();
    assert!(
        e.to_string().contains("first.mcap") && e.to_string().contains("before any channel"),
        "{e}"
    );
}
