//! The shipped task specs, compiled ([`TaskModel`]), say what the library's hand-written
//! assembly and workshop code says: on every step of seeded scripted demonstrations the
//! spec's predicates equal the hand-coded ones, the spec's segmentation rules give the same
//! segments, and the spec's feature maps give the same feature rows (to 1e-12), for both
//! tasks. This is the check that lets the per-task code go: the data carries the task.

use skillplan::sim::arm::skills::{
    DemoConfig, PREDICATES, Replica, Task, demonstrations, segment, segment_features,
};
use skillplan::sim::arm::spec::TaskSpec;
use skillplan::sim::arm::world::{Recording, TaskModel, View};

#[test]
fn spec_predicates_segments_and_features_equal_the_hand_coded_task() {
    for task in [Task::Assembly, Task::Workshop] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let robot = task.robot().unwrap();
        let demos = demonstrations(task, &robot, 3, 21, &DemoConfig::default()).unwrap();
        let names = model.predicate_names();
        let mut steps = 0;
        let mut switches = vec![0usize; PREDICATES.len()];
        for (k, d) in demos.iter().enumerate() {
            // The world each step records (jaw from q, object 0 held and objects 0 and 1
            // mated when the step says so), as the spec's predicates see it.
            let rec = Recording::from_demonstration(&model, d).unwrap();
            let mut rows = Vec::new();
            for i in 0..d.steps.len() {
                let values = model.predicates(&rec.view(i));
                let coded = d.steps[i].predicates.values();
                for (p, name) in PREDICATES.iter().enumerate() {
                    if let Some(j) = names.iter().position(|n| n == name) {
                        assert_eq!(
                            values[j],
                            coded[p],
                            "{task:?} demo {k} step {i}: predicate {name} (jaw {:?}, q {:?})",
                            rec.view(i).jaw,
                            d.steps[i].q
                        );
                        if i > 0 && coded[p] != d.steps[i - 1].predicates.values()[p] {
                            switches[p] += 1;
                        }
                    } else {
                        // The workshop spec does without predicates that never hold there.
                        assert!(!coded[p], "{task:?}: {name} holds but the spec lacks it");
                    }
                }
                rows.extend(values);
                steps += 1;
            }
            let ours = model.segment(&rows, 3).unwrap();
            let coded = segment(d, 3).unwrap();
            assert_eq!(ours.len(), coded.len(), "{task:?} demo {k}");
            for ((label, start, end), c) in ours.iter().zip(&coded) {
                assert_eq!(
                    (label.as_str(), *start, *end),
                    (c.skill.name(), c.start, c.end),
                    "{task:?} demo {k}"
                );
                let skill = model.skill(label).unwrap();
                let mut f = Vec::new();
                let t0 = d.steps[*start].time;
                for i in *start..*end {
                    let s = &d.steps[i];
                    let prev = &d.steps[i.saturating_sub(1)];
                    let dt = s.time - prev.time;
                    let speed = if dt > 0.0 {
                        (s.ee.translation.vector - prev.ee.translation.vector).norm() / dt
                    } else {
                        0.0
                    };
                    model.step_features(skill, s.time - t0, speed, &rec.view(i), &mut f);
                }
                let want = segment_features(d, c);
                assert_eq!(f.len(), want.len(), "{task:?} demo {k} {label}");
                for (n, (a, b)) in f.iter().zip(&want).enumerate() {
                    assert!(
                        (a - b).abs() < 1e-12,
                        "{task:?} demo {k} {label} value {n} (column {}): {a} vs {b}",
                        n % skill.features.len()
                    );
                }
            }
        }
        // The comparison saw the predicates change, not only constant values.
        assert!(steps > 1000, "{task:?}: {steps} steps");
        for (p, name) in PREDICATES.iter().enumerate() {
            if names.iter().any(|n| n == name) {
                assert!(
                    switches[p] >= demos.len(),
                    "{task:?}: {name} switched {} times",
                    switches[p]
                );
            }
        }
    }
}

#[test]
fn learning_through_the_spec_equals_the_built_in_learning() {
    use skillplan::sim::arm::skills::{LearnConfig, learn};
    use skillplan::sim::arm::world::{Recording, learn as learn_spec};
    for task in [Task::Workshop, Task::Assembly] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let robot = task.robot().unwrap();
        let demos = demonstrations(task, &robot, 3, 4, &DemoConfig::default()).unwrap();
        let recs: Vec<Recording> = demos
            .iter()
            .map(|d| Recording::from_demonstration(&model, d).unwrap())
            .collect();
        let cfg = LearnConfig::default();
        let ours = learn_spec(&model, &recs, &cfg).unwrap();
        let coded = learn(&demos, &cfg).unwrap();
        let a: serde_json::Value = serde_json::from_str(&ours.to_json_string()).unwrap();
        let b: serde_json::Value = serde_json::from_str(&coded.to_json_string()).unwrap();
        let mut worst = 0.0f64;
        assert!(
            close(&a, &b, &mut worst),
            "{task:?}: the libraries differ in shape"
        );
        // The features agree to 1e-12 (not to the bit: the spec's rotations are parsed
        // numbers, the code's are computed), and EM carries that into the fitted values.
        assert!(worst < 1e-6, "{task:?}: largest difference {worst}");
    }
}

/// Whether two JSON values have the same shape and strings; the largest difference of their
/// numbers (relative to 1 + |b|) goes into `worst`.
fn close(a: &serde_json::Value, b: &serde_json::Value, worst: &mut f64) -> bool {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            *worst = worst.max((x - y).abs() / (1.0 + y.abs()));
            true
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| close(x, y, worst))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| close(v, w, worst)))
        }
        _ => a == b,
    }
}

#[test]
fn learned_starts_map_a_demonstration_onto_its_own_end() {
    use skillplan::sim::arm::world::{Recording, learn_starts};
    // Learned from three demonstrations and mapped into a fourth's scene. Mapped from the
    // end of a segment (the objects and the hand where they were then), the start is that
    // segment's own end up to the demonstrations' spread: exact where they agree (GRASP
    // ends with the same hold on the link every time). Mapped from where the segment
    // began, as the planner uses it, the skills that end at a precise pose land within
    // millimetres of where the demonstration ended (GRASP's segment ends as the lift
    // begins, up to 5 mm above the grasp).
    let task = Task::Assembly;
    let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
    let robot = task.robot().unwrap();
    let demos = demonstrations(task, &robot, 4, 9, &DemoConfig::default()).unwrap();
    let recs: Vec<Recording> = demos
        .iter()
        .map(|d| Recording::from_demonstration(&model, d).unwrap())
        .collect();
    let starts = learn_starts(&model, &recs[..3], 3).unwrap();
    assert_eq!(starts.skills.len(), 6);
    let held_out = &recs[3];
    let end_of = |label: &str, from: usize| {
        starts
            .map(&model, label, &held_out.ee[from], &held_out.objects[from])
            .unwrap()
            .waypoints
            .last()
            .unwrap()
            .0
    };
    for (label, start, end) in held_out.segments(&model, 3).unwrap() {
        let s = starts.get(&label).unwrap();
        assert_eq!(s.count, 3, "{label}");
        let actual = held_out.ee[end - 1];
        let off = |p: &nalgebra::Isometry3<f64>| {
            (
                (p.translation.vector - actual.translation.vector).norm(),
                p.rotation.angle_to(&actual.rotation),
            )
        };
        let spread = s.end_std[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
        let turn = s.end_std[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
        let (e, a) = off(&end_of(&label, end - 1));
        assert!(
            e <= 1e-9 + 4.0 * spread,
            "{label}: {e} m off, spread {spread}"
        );
        assert!(
            a <= 1e-9 + 4.0 * turn,
            "{label}: {a} rad off, spread {turn}"
        );
        let (e, a) = off(&end_of(&label, start));
        match label.as_str() {
            "GRASP" => assert!(e < 0.006 && a < 0.1, "{label}: {e} m, {a} rad off"),
            "PLACE" => assert!(e < 0.006 && a < 0.05, "{label}: {e} m, {a} rad off"),
            _ => {}
        }
    }
}

#[test]
fn the_spec_replica_steps_as_the_built_in_one() {
    use skillplan::sim::arm::world::Replica as SpecReplica;
    // Driven by a demonstration's commands and joint values (and seeing the objects not in
    // hand where it recorded them), the spec's kinematic world grasps, carries and mates on
    // the same steps as the built-in replica that recorded it, and its jaw takes the same
    // values.
    for task in [Task::Assembly, Task::Workshop] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let robot = task.robot().unwrap();
        let coded = Replica::new(task, &robot).unwrap();
        let replica = SpecReplica::new(&model).unwrap();
        for d in demonstrations(task, &robot, 3, 31, &DemoConfig::default()).unwrap() {
            let mut s = replica.start(d.steps[0].objects.clone());
            for (i, step) in d.steps.iter().enumerate().skip(1) {
                // Objects not in hand are where the recording saw them (the demonstrator
                // looks before it grasps: a resting link may have rolled a little).
                for o in 0..s.objects.len() {
                    if s.held.map(|h| h.0) != Some(o) {
                        s.objects[o] = d.steps[i - 1].objects[o];
                    }
                }
                let mut q = step.q.clone();
                replica.step(&model, &mut s, step.gripper, &mut q, &step.ee, 0.01);
                let p = &step.predicates;
                assert_eq!(
                    s.held.map(|h| h.0),
                    p.grasped.then_some(0),
                    "{task:?} step {i}"
                );
                assert_eq!(!s.mates.is_empty(), p.mated, "{task:?} step {i}");
                let k = coded.jaw_index();
                assert!((q[k] - step.q[k]).abs() < 1e-12, "{task:?} step {i}: jaw");
                if p.grasped {
                    let held = s.objects[0].translation.vector;
                    let rec = step.objects[0].translation.vector;
                    assert!((held - rec).norm() < 1e-9, "{task:?} step {i}: held object");
                }
            }
        }
    }
}

#[test]
fn spec_scenes_are_the_workcells() {
    // Random placements drawn from the spec's ranges are the built-in workcells' placements
    // (the same streams and rule), and the spec's obstacles are the workcell's.
    for task in [Task::Assembly, Task::Workshop] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        for seed in [0, 7, 1000, 1019, 3005] {
            let ours = model.random_scene(seed).unwrap();
            let cell = task.random_cell(seed).unwrap();
            assert_eq!(ours.len(), cell.objects.len());
            for (a, b) in ours.iter().zip(&cell.objects) {
                assert!((a.translation.vector - b.pose.translation.vector).norm() < 1e-12);
                assert!(a.rotation.angle_to(&b.pose.rotation) < 1e-12);
            }
            let scene = model.static_scene(&ours, &[]).unwrap();
            let theirs = cell.static_scene().unwrap();
            assert_eq!(scene.obstacles().len(), theirs.obstacles().len());
            for (a, b) in scene.obstacles().iter().zip(theirs.obstacles()) {
                assert_eq!(a.name, b.name);
                assert!((a.pose.translation.vector - b.pose.translation.vector).norm() < 1e-12);
                assert_eq!(a.shapes.len(), b.shapes.len());
                for ((pa, sa), (pb, sb)) in a.shapes.iter().zip(&b.shapes) {
                    assert_eq!(sa, sb);
                    assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-12);
                    assert!(pa.rotation.angle_to(&pb.rotation) < 1e-7);
                }
            }
        }
    }
    // A spec without placements says which object lacks one.
    let mut spec = TaskSpec::builtin("workshop").unwrap();
    spec.objects[1].placement = None;
    let model = TaskModel::new(spec).unwrap();
    match model.random_scene(0) {
        Err(skillplan::sim::Error::Spec { key, .. }) => assert_eq!(key, "objects[1].placement"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_task_is_planned_from_its_spec_alone() {
    use skillplan::sim::arm::collision::RobotCollider;
    use skillplan::sim::arm::plan::PlanConfig;
    use skillplan::sim::arm::world::plan::plan_chain;
    use skillplan::sim::arm::world::{Recording, learn as learn_spec, learn_starts};
    // The chain planned through core's run_chain from the compiled spec, the learned
    // models and the learned starts only (no built-in task code in the loop): every skill
    // is planned and ends with what the spec says it is for (its `done`, or its effects),
    // in the spec's kinematic world. (The physics' judgement is still the built-in code's.)
    for (task, seed) in [(Task::Workshop, 3001), (Task::Assembly, 3001)] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let robot = model.robot().clone();
        let collider = RobotCollider::new(&robot).unwrap();
        let demos = demonstrations(task, &robot, 4, 11, &DemoConfig::default()).unwrap();
        let recs: Vec<Recording> = demos
            .iter()
            .map(|d| Recording::from_demonstration(&model, d).unwrap())
            .collect();
        let lib = learn_spec(&model, &recs, &Default::default()).unwrap();
        let starts = learn_starts(&model, &recs, 3).unwrap();
        let objects = model.random_scene(seed).unwrap();
        let run = plan_chain(
            &model,
            &collider,
            &lib,
            &starts,
            objects,
            &PlanConfig::default(),
        )
        .unwrap();
        assert!(run.failure.is_none(), "{task:?}: {:?}", run.failure);
        assert_eq!(run.actions.len(), model.spec().task.chain.len());
        for a in &run.actions {
            let skill = model.skill(&a.action).unwrap();
            let done = skill
                .spec
                .done
                .clone()
                .unwrap_or(skill.spec.effects.clone());
            let r = &a.rollout;
            let n = r.steps() - 1;
            let w = &r.world[n];
            let view = View {
                ee: &r.ee[n],
                gripper: r.gripper[n],
                jaw: &w.jaw,
                objects: &w.objects,
                held: w.held,
                mates: &w.mates,
            };
            assert!(model.holds(&done, &view), "{task:?} {}: {done:?}", a.action);
        }
    }
}

#[test]
fn the_spec_stage_and_hand_are_the_workcells() {
    use skillplan::sim::arm::execute::{Hand, Stage, WorkcellRules};
    // What the physics is built from, from the spec, equals what the built-in workcell
    // gives: table, shapes, masses, friction, damping, fixed objects, mate frames with
    // their tolerances; and the hand: fingers, gripper joint with its open and closed
    // values, the grasp frame.
    for task in [Task::Assembly, Task::Workshop] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let cell = task.random_cell(1000).unwrap();
        let poses: Vec<_> = cell.objects.iter().map(|o| o.pose).collect();
        let ours = model.stage(&poses);
        let theirs = Stage::of_workcell(&cell, &WorkcellRules::default());
        assert_eq!(ours.table_friction, theirs.table_friction);
        assert_eq!(ours.table.shapes, theirs.table.shapes);
        assert_eq!(ours.objects.len(), theirs.objects.len());
        for (a, b) in ours.objects.iter().zip(&theirs.objects) {
            assert_eq!(a.pose, b.pose);
            assert_eq!((a.mass, a.fixed), (b.mass, b.fixed), "{}", a.name);
            assert_eq!(a.angular_damping, b.angular_damping, "{}", a.name);
            assert_eq!(a.shapes.len(), b.shapes.len());
            for ((pa, sa, fa), (pb, sb, fb)) in a.shapes.iter().zip(&b.shapes) {
                assert_eq!((sa, fa), (sb, fb), "{}", a.name);
                assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-12);
                assert!(pa.rotation.angle_to(&pb.rotation) < 1e-7);
            }
            assert_eq!(a.mates.len(), b.mates.len(), "{}", a.name);
            for (ma, mb) in a.mates.iter().zip(&b.mates) {
                assert_eq!(ma.male, mb.male);
                assert_eq!(
                    (ma.twist, ma.distance, ma.angle),
                    (mb.twist, mb.distance, mb.angle)
                );
                assert!((ma.frame.translation.vector - mb.frame.translation.vector).norm() < 1e-12);
                // The same face normal (a frame's twist about it is the mate's symmetry).
                let z = nalgebra::Vector3::z();
                assert!((ma.frame.rotation * z - mb.frame.rotation * z).norm() < 1e-9);
            }
        }
        let hand = model.hand().unwrap();
        let builtin = Hand::by_names(model.robot(), model.spec().robot.gripper.grasp_tolerance);
        assert_eq!(hand.fingers, builtin.fingers);
        assert_eq!(hand.grasp_frame, builtin.grasp_frame);
        assert_eq!(hand.jaw, builtin.jaw);
    }
}

#[test]
fn trials_run_from_the_spec_in_the_physics() {
    use skillplan::sim::arm::collision::RobotCollider;
    use skillplan::sim::arm::world::run::{RunConfig, run_trial};
    use skillplan::sim::arm::world::{learn as learn_spec, learn_starts};
    // One trial per task (a dev seed) from the spec alone: every skill planned from where
    // rapier left the previous one, executed in rapier, the spec's success there. The
    // physics' report says the same as the spec's literals: the link locked to the node
    // and let go; the sander in the hand, over the vise.
    for (task, seed) in [(Task::Workshop, 3001), (Task::Assembly, 3002)] {
        let model = TaskModel::new(TaskSpec::builtin(task.name()).unwrap()).unwrap();
        let collider = RobotCollider::new(model.robot()).unwrap();
        let demos = demonstrations(task, model.robot(), 4, 11, &DemoConfig::default()).unwrap();
        let recs: Vec<Recording> = demos
            .iter()
            .map(|d| Recording::from_demonstration(&model, d).unwrap())
            .collect();
        let lib = learn_spec(&model, &recs, &Default::default()).unwrap();
        let starts = learn_starts(&model, &recs, 3).unwrap();
        let objects = model.random_scene(seed).unwrap();
        let cfg = RunConfig::default();
        let run = run_trial(&model, &collider, &lib, &starts, objects.clone(), &cfg).unwrap();
        assert!(run.success, "{task:?}: {:?}", run.failure);
        assert_eq!(run.skills.len(), model.spec().task.chain.len());
        assert!(run.skills.iter().all(|s| s.planned && s.done));
        assert_eq!(run.collisions, 0);
        let dof = model.robot().dof();
        assert_eq!(run.q.len(), run.gripper.len() * dof);
        assert_eq!(run.labels.len(), run.gripper.len());
        let rep = &run.report;
        match task {
            Task::Assembly => {
                assert_eq!(rep.mated, vec![(0, 1)]);
                assert_eq!(rep.grasped, None);
            }
            Task::Workshop => {
                assert_eq!(rep.grasped, Some(0));
                let sander = rep.final_poses[0].translation.vector;
                let vise = rep.final_poses[1].translation.vector;
                assert!(sander.z > vise.z + 0.05, "{sander:?} over {vise:?}");
                assert!((sander.xy() - vise.xy()).norm() < 0.1);
            }
        }
        // Open loop (plans in the planner's own world only) runs the same chain; the same
        // seeds give the same plans for its first skill (nothing was observed yet).
        let open = run_trial(
            &model,
            &collider,
            &lib,
            &starts,
            objects,
            &RunConfig {
                closed_loop: false,
                ..cfg.clone()
            },
        )
        .unwrap();
        let n0 = run.skills[0].steps + 1;
        assert_eq!(run.q[..n0 * dof], open.q[..n0 * dof]);
    }
}
