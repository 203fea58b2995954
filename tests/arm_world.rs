//! The shipped tasks from their spec files alone: the demonstrator's recordings (through
//! the user's path) hold and mate where the demonstrator did; learned starts map a
//! demonstration onto its own end; the spec's scenes, stage and hand are the workcells'
//! the demonstrator scripts; a chain planned from the spec ends each skill with what it is
//! for; trials run in rapier succeed, are bit-identical on one and two threads, fail
//! honestly out of reach, and the broad start fails where the learned one succeeds.

use skillplan::core::skill::SkillLibrary;
use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::demo::{DemoConfig, Task, demonstrations, recordings};
use skillplan::sim::arm::world::run::{RunConfig, TrialRun, run_trial};
use skillplan::sim::arm::world::{
    LearnedStarts, Recording, SearchStart, TaskModel, learn, learn_starts,
};

/// A shipped task learned from four demonstrations (seed 11), as the README does it.
fn learned(task: Task) -> (TaskModel, RobotCollider, SkillLibrary, LearnedStarts) {
    let model = task.model().unwrap();
    let collider = RobotCollider::new(model.robot()).unwrap();
    let recs = recordings(task, &model, 4, 11).unwrap();
    let lib = learn(&model, &recs, &Default::default()).unwrap();
    let starts = learn_starts(&model, &recs, 3).unwrap();
    (model, collider, lib, starts)
}

fn trial(task: Task, seed: u64, cfg: &RunConfig) -> (TaskModel, TrialRun) {
    let (model, collider, lib, starts) = learned(task);
    let objects = model.random_scene(seed).unwrap();
    let run = run_trial(&model, &collider, &lib, &starts, objects, cfg).unwrap();
    (model, run)
}

#[test]
fn demonstrations_are_seeded_and_recorded_as_a_user_records() {
    // The demonstrator's arrays go through Recording::from_arrays, which infers the held
    // object from the fingers and the mates from the spec's tolerances: on every step it
    // holds and mates what the demonstrator's own world had (its replica), except within a
    // few steps of a change (the fingers reach the object a step or two apart). Same seed,
    // same recordings; each segments into the task's chain in order.
    for task in Task::ALL {
        let model = task.model().unwrap();
        let demos = demonstrations(task, &model, 3, 21, &DemoConfig::default()).unwrap();
        let again = demonstrations(task, &model, 1, 21, &DemoConfig::default()).unwrap();
        assert_eq!(demos[0].steps, again[0].steps);
        assert_ne!(demos[0].cell, demos[1].cell);
        for d in &demos {
            let rec = d.recording(&model).unwrap();
            assert_eq!(rec.len(), d.steps.len());
            let mut disagree = 0;
            for (i, step) in d.steps.iter().enumerate() {
                let held = rec.held[i].map(|h| h.0) == step.held.then_some(0);
                let mated = rec.mates[i].is_empty() != step.mated;
                if !(held && mated) {
                    disagree += 1;
                }
            }
            assert!(
                disagree <= 4,
                "{task:?}: {disagree} of {} steps disagree",
                d.steps.len()
            );
            let labels: Vec<String> = rec
                .segments(&model, 3)
                .unwrap()
                .into_iter()
                .map(|(l, _, _)| l)
                .collect();
            assert_eq!(labels, model.spec().task.chain, "{task:?}");
        }
    }
}

#[test]
fn learned_starts_map_a_demonstration_onto_its_own_end() {
    // Learned from three demonstrations and mapped into a fourth's scene. Mapped from the
    // end of a segment (the objects and the hand where they were then), the start is that
    // segment's own end up to the demonstrations' spread: exact where they agree (GRASP
    // ends with the same hold on the link every time). Mapped from where the segment
    // began, as the planner uses it, the skills that end at a precise pose land within
    // millimetres of where the demonstration ended (GRASP's segment ends as the lift
    // begins, up to 5 mm above the grasp).
    let task = Task::Assembly;
    let model = task.model().unwrap();
    let recs: Vec<Recording> = recordings(task, &model, 4, 9).unwrap();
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
fn the_spec_replica_steps_as_the_demonstrators() {
    use skillplan::sim::arm::demo::Replica as DemoReplica;
    use skillplan::sim::arm::world::Replica;
    // Driven by a demonstration's commands and joint values (and seeing the objects not in
    // hand where it recorded them), the spec's kinematic world grasps, carries and mates on
    // the same steps as the demonstrator's own replica, written for the two objects by
    // hand, and its jaw takes the same values.
    for task in Task::ALL {
        let model = task.model().unwrap();
        let coded = DemoReplica::new(task, &model).unwrap();
        let replica = Replica::new(&model).unwrap();
        for d in demonstrations(task, &model, 3, 31, &DemoConfig::default()).unwrap() {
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
                assert_eq!(
                    s.held.map(|h| h.0),
                    step.held.then_some(0),
                    "{task:?} step {i}"
                );
                assert_eq!(!s.mates.is_empty(), step.mated, "{task:?} step {i}");
                let k = coded.jaw_index();
                assert!((q[k] - step.q[k]).abs() < 1e-12, "{task:?} step {i}: jaw");
                if step.held {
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
    for task in Task::ALL {
        let model = task.model().unwrap();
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
    let mut spec = skillplan::sim::arm::spec::TaskSpec::builtin("workshop").unwrap();
    spec.objects[1].placement = None;
    let model = TaskModel::new(spec).unwrap();
    match model.random_scene(0) {
        Err(skillplan::sim::Error::Spec { key, .. }) => assert_eq!(key, "objects[1].placement"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_task_is_planned_from_its_spec_alone() {
    use skillplan::sim::arm::world::PlanConfig;
    use skillplan::sim::arm::world::plan::plan_chain;
    // The chain planned through core's run_chain from the compiled spec, the learned
    // models and the learned starts only (no built-in task code in the loop): every skill
    // is planned and ends with what the spec says it is for (its `done`, or its effects),
    // in the spec's kinematic world.
    for (task, seed) in [(Task::Workshop, 3001), (Task::Assembly, 3001)] {
        let (model, collider, lib, starts) = learned(task);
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
            assert!(
                model.holds(&done, &r.view(n)),
                "{task:?} {}: {done:?}",
                a.action
            );
        }
    }
}

#[test]
fn the_spec_stage_and_hand_are_the_workcells() {
    use skillplan::sim::arm::demo::WorkcellRules;
    use skillplan::sim::arm::execute::{Hand, Stage};
    // What the physics is built from, from the spec, equals what the demonstrator's
    // workcell gives: table, shapes, masses, friction, damping, fixed objects, mate frames with
    // their tolerances; and the hand: fingers, gripper joint with its open and closed
    // values, the grasp frame.
    for task in Task::ALL {
        let model = task.model().unwrap();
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
    // One trial per task (a dev seed) from the spec alone: every skill planned from where
    // rapier left the previous one, executed in rapier, the spec's success there. The
    // physics' report says the same as the spec's literals: the link locked to the node
    // and let go; the sander in the hand, over the vise.
    for (task, seed) in [(Task::Workshop, 3001), (Task::Assembly, 3002)] {
        let (model, collider, lib, starts) = learned(task);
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

#[test]
fn trials_are_identical_on_one_and_two_threads() {
    let (model, collider, lib, starts) = learned(Task::Workshop);
    let objects = model.random_scene(1003).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                run_trial(
                    &model,
                    &collider,
                    &lib,
                    &starts,
                    objects.clone(),
                    &RunConfig::default(),
                )
                .unwrap()
            })
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.q, b.q);
    assert_eq!(a.gripper, b.gripper);
    assert_eq!(a.report, b.report);
    for (x, y) in a.skills.iter().zip(&b.skills) {
        assert_eq!(x.costs, y.costs);
        assert_eq!(x.rejected, y.rejected);
    }
}

#[test]
fn a_task_out_of_reach_is_an_honest_failed_trial() {
    // The sander on the table's far corner, about 1.04 m from the UR5's shoulder (reach
    // 0.85 m): APPROACH cannot be planned through any of its frames; nothing is executed
    // beyond the start and the trial says why.
    let (model, collider, lib, starts) = learned(Task::Workshop);
    let objects = vec![
        model.resting(0, 0.93, -0.47, 0.0),
        model.resting(1, 0.45, 0.25, 0.0),
    ];
    let mut cfg = RunConfig::default();
    cfg.plan.cem.max_rejections = 400;
    let run = run_trial(&model, &collider, &lib, &starts, objects, &cfg).unwrap();
    assert!(!run.success && !run.task_done);
    assert_eq!(run.skills.len(), 1);
    assert!(!run.skills[0].planned && !run.skills[0].done);
    let why = run.failure.as_deref().unwrap();
    assert!(why.contains("APPROACH"), "{why}");
    assert_eq!(run.gripper.len(), 1);
}

#[test]
fn the_broad_start_fails_where_the_learned_start_succeeds() {
    // The ablation in small: a dev seed the learned start clears, with the same samples
    // and iterations started broad around the skill's start pose (0.15 m, 0.5 rad) instead.
    for (task, seed) in [(Task::Workshop, 3000), (Task::Assembly, 3001)] {
        let (_, learned_run) = trial(task, seed, &RunConfig::default());
        assert!(
            learned_run.success,
            "{task:?} {seed}: {:?}",
            learned_run.failure
        );
        let mut cfg = RunConfig::default();
        cfg.plan.start = SearchStart::BROAD;
        let (_, broad) = trial(task, seed, &cfg);
        assert!(!broad.success, "{task:?} {seed}: the broad start succeeded");
    }
}

#[test]
fn a_placement_in_collision_is_an_honest_failed_trial() {
    // The link lying through the node, then the node off the table's edge (x 0.35 +- 0.6):
    // not scenes; the trial fails at once with the reason, nothing planned or executed.
    let (model, collider, lib, starts) = learned(Task::Assembly);
    let cases = [
        (
            vec![
                model.resting(0, 0.45, 0.0, 0.0),
                model.resting(1, 0.45, 0.05, 0.0),
            ],
            "'link' and 'node' overlap",
        ),
        (
            vec![
                model.resting(0, 0.45, 0.0, 0.0),
                model.resting(1, 1.0, 0.2, 0.0),
            ],
            "'node' at (1.000, 0.200) is off the table",
        ),
    ];
    for (objects, want) in cases {
        let run = run_trial(
            &model,
            &collider,
            &lib,
            &starts,
            objects,
            &RunConfig::default(),
        )
        .unwrap();
        assert!(!run.success);
        assert_eq!(run.skills.len(), 1);
        assert!(!run.skills[0].planned);
        let why = run.failure.as_deref().unwrap();
        assert!(
            why.starts_with("placement: ") && why.contains(want),
            "{why}"
        );
        assert_eq!(run.gripper.len(), 1);
        assert_eq!(run.report.steps, 0);
    }
    // Touching is not overlapping: the random draws (footprints apart) are scenes.
    let replica = skillplan::sim::arm::world::Replica::new(&model).unwrap();
    for seed in [1000, 1001, 3000] {
        let objects = model.random_scene(seed).unwrap();
        let q = model.start_state(&replica, objects.clone()).unwrap().q;
        assert_eq!(
            model.placement_problem(&collider, &objects, &q).unwrap(),
            None
        );
    }
}
