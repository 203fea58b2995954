//! Arm skills: seeded demonstrations segment into the task's skills, object-frame features,
//! learning, planning APPROACH in a novel placement (and an honest failure out of reach),
//! and whole tasks: each skill planned from where the previous one ended, the trajectory
//! judged in rapier (workshop on three novel placements, assembly on two, bit-identical on
//! one and two rayon threads, an honest failed trial out of reach or in collision). The planner runs with
//! its default settings (60 samples, 8 iterations per skill); the whole file takes a few
//! seconds in the debug profile.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::plan::{
    ArmState, DemoEnds, PlanConfig, SearchStart, TaskConfig, TaskRun, default_start,
    placement_problem, plan_skill, run_task, start_state,
};
use skillplan::sim::arm::scene::{ObjectKind, Workcell};
use skillplan::sim::arm::skills::{
    ArmSkill, DemoConfig, LearnConfig, N_FEATURES, Task, demonstrate, demonstrations, is_near,
    learn, object_frame_features, segment, segment_features,
};
use skillplan::sim::arm::{IkConfig, fk, ik};
use std::f64::consts::PI;

fn skills_of(task: Task, d: &skillplan::sim::arm::skills::Demonstration) -> Vec<ArmSkill> {
    let _ = task;
    segment(d, 3).unwrap().iter().map(|s| s.skill).collect()
}

#[test]
fn demonstrations_are_seeded_and_segment_into_the_task() {
    for task in [Task::Workshop, Task::Assembly] {
        let robot = task.robot().unwrap();
        let a = demonstrate(task, &robot, 7, 0, &DemoConfig::default()).unwrap();
        let b = demonstrate(task, &robot, 7, 0, &DemoConfig::default()).unwrap();
        assert_eq!(a.steps, b.steps);
        assert_eq!(a.cell, b.cell);
        assert_ne!(
            demonstrate(task, &robot, 8, 0, &DemoConfig::default())
                .unwrap()
                .cell,
            a.cell
        );
        assert_eq!(skills_of(task, &a), task.skills());
        assert!(a.report.contacts.is_empty() && !a.report.knocked_over());
        match task {
            Task::Assembly => assert_eq!(a.report.mated, vec![(0, 1)]),
            Task::Workshop => assert_eq!(a.report.grasped, Some(0)),
        }
    }
}

#[test]
fn features_in_object_frames_match_hand_computation() {
    // A link at (0.5, 0.1) turned by 30 degrees; the grasp frame 0.1 above its centre,
    // 0.02 along the link's x, top down with the fingers along the link's x (the reference).
    let yaw = PI / 6.0;
    let link = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, 0.028),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let down = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw + PI / 2.0)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
    let p = link * nalgebra::Point3::new(0.02, 0.0, 0.1);
    let ee = Isometry3::from_parts(Translation3::from(p.coords), down);
    let f = object_frame_features(ObjectKind::Link, &link, &ee);
    let want = [0.02, 0.0, 0.1, 0.02f64.hypot(0.1), 0.0, 0.0, 0.0, 1.0];
    for (a, b) in f.iter().zip(want) {
        assert!((a - b).abs() < 1e-9, "{f:?} vs {want:?}");
    }
    // The gripper turned by 180 degrees about its z and the link's end-for-end flip are
    // the same grasp: same orientation features, and |dx| is kept.
    let flipped = ee * Isometry3::rotation(Vector3::z() * PI);
    let g = object_frame_features(ObjectKind::Link, &link, &flipped);
    assert!((g[0].abs() - 0.02).abs() < 1e-9 && (g[2] - 0.1).abs() < 1e-9);
    for k in 4..8 {
        assert!((g[k] - want[k]).abs() < 1e-9, "{g:?}");
    }
    // A node: the face toward the grasp frame is +x whatever the node's yaw.
    let node = Isometry3::from_parts(
        Translation3::new(0.4, 0.0, 0.028),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    let ee = Isometry3::from_parts(
        Translation3::new(0.4, -0.15, 0.05),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let f = object_frame_features(ObjectKind::Node, &node, &ee);
    assert!((f[0] - 0.15 * 0.3f64.cos()).abs() < 1e-9, "{f:?}");
    assert!((f[1].abs() - 0.15 * 0.3f64.sin()).abs() < 1e-9, "{f:?}");
    assert!((f[2] - 0.022).abs() < 1e-9 && f[7] >= 0.0);
}

#[test]
fn learning_gives_one_model_per_skill() {
    let task = Task::Workshop;
    let robot = task.robot().unwrap();
    let demos = demonstrations(task, &robot, 4, 3, &DemoConfig::default()).unwrap();
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    assert_eq!(lib.len(), task.skills().len());
    for &s in task.skills() {
        let m = lib.get(s.name()).unwrap();
        assert_eq!(m.feature_names(), s.feature_names(task).as_slice());
        assert_eq!(m.n_features(), N_FEATURES);
    }
    assert_eq!(lib.get("LIFT").unwrap().feature_names()[2], "vise_dx");
    // Same seed, same models.
    let again = learn(
        &demonstrations(task, &robot, 4, 3, &DemoConfig::default()).unwrap(),
        &LearnConfig::default(),
    )
    .unwrap();
    assert_eq!(lib.to_json_string(), again.to_json_string());
}

/// The demonstrated pre-grasp: the APPROACH segments' last features (link frame).
fn planned_approach(task: Task) {
    let robot = task.robot().unwrap();
    let collider = RobotCollider::new(&robot).unwrap();
    let demos = demonstrations(task, &robot, 4, 11, &DemoConfig::default()).unwrap();
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    let mut ends = Vec::new();
    for d in &demos {
        let s = segment(d, 3)
            .unwrap()
            .into_iter()
            .find(|s| s.skill == ArmSkill::Approach)
            .unwrap();
        let f = segment_features(d, &s);
        ends.push(f[f.len() - N_FEATURES..].to_vec());
    }
    // A novel placement and start.
    let cell = task.random_cell(12345).unwrap();
    let grasp = robot.link("grasp_link").unwrap();
    let start = Isometry3::from_parts(
        Translation3::new(0.35, 0.0, 0.38),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let q = ik(&robot, grasp, &start, &task.ik_seed(), &IkConfig::default())
        .unwrap()
        .q;
    let state = ArmState::new(&robot, task, &cell, q).unwrap();
    let cfg = PlanConfig::default();
    let t = std::time::Instant::now();
    let plan = plan_skill(
        &robot,
        &collider,
        task,
        &cell,
        &lib,
        ArmSkill::Approach,
        Some(ArmSkill::Grasp),
        &state,
        &cfg,
    )
    .unwrap();
    let elapsed = t.elapsed();
    let costs = plan.cem.costs();
    println!(
        "{task:?} APPROACH: {elapsed:?}, costs {costs:?}, rejected {:?}",
        plan.cem.rejected
    );
    assert!(costs.last().unwrap() < costs.first().unwrap(), "{costs:?}");
    // The end pose relative to the object against the demonstrated pre-grasps.
    let r = &plan.rollout;
    let n = r.steps();
    let kind = skillplan::sim::arm::skills::task_kinds(task)[0];
    let f = object_frame_features(kind, &r.objects[n - 1][0], &r.ee[n - 1]);
    let lo = |k: usize| ends.iter().map(|e| e[2 + k]).fold(f64::INFINITY, f64::min);
    let hi = |k: usize| {
        ends.iter()
            .map(|e| e[2 + k])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    println!(
        "end {f:?}; demo dx {}..{} dy {}..{} dz {}..{}",
        lo(0),
        hi(0),
        lo(1),
        hi(1),
        lo(2),
        hi(2)
    );
    // APPROACH ends where GRASP's `near` predicate starts to hold (the segmentation's
    // boundary): the plan must end there, and within 6 cm per axis of the demonstrated
    // APPROACH ends (their pre-grasp heights spread over 7 cm, and a segment ends as soon
    // as the grasp frame enters the 2.5 cm `near` cylinder, still descending).
    assert!(is_near(task, &r.objects[n - 1][0], &r.ee[n - 1]), "{f:?}");
    for k in 0..3 {
        assert!(
            f[k] > lo(k) - 0.06 && f[k] < hi(k) + 0.06,
            "axis {k}: {f:?}"
        );
    }
    // The accepted trajectory is collision free.
    let scene = cell.static_scene().unwrap();
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let dof = robot.dof();
    for i in 0..n {
        let mut q = r.q[i * dof..(i + 1) * dof].to_vec();
        q[dof - 1] = robot.q_limits().nth(dof - 1).unwrap().upper;
        fk(&robot, &q, &mut poses).unwrap();
        assert!(!collider.in_collision(&poses, &scene), "step {i}");
    }
}

#[test]
fn planning_approach_link_reaches_the_pre_grasp() {
    planned_approach(Task::Assembly);
}

#[test]
fn planning_approach_sander_reaches_the_pre_grasp() {
    planned_approach(Task::Workshop);
}

#[test]
fn out_of_reach_is_an_honest_failure() {
    let task = Task::Workshop;
    let robot = task.robot().unwrap();
    let collider = RobotCollider::new(&robot).unwrap();
    let demos = demonstrations(task, &robot, 3, 5, &DemoConfig::default()).unwrap();
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    let cell = Workcell::workshop([2.5, 0.0, 0.0], [0.45, 0.25, 0.0]);
    let grasp = robot.link("grasp_link").unwrap();
    let start = Isometry3::from_parts(
        Translation3::new(0.35, 0.0, 0.38),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let q = ik(&robot, grasp, &start, &task.ik_seed(), &IkConfig::default())
        .unwrap()
        .q;
    let state = ArmState::new(&robot, task, &cell, q).unwrap();
    let mut cfg = PlanConfig::default();
    cfg.cem.max_rejections = 400;
    let t = std::time::Instant::now();
    let r = plan_skill(
        &robot,
        &collider,
        task,
        &cell,
        &lib,
        ArmSkill::Grasp,
        None,
        &state,
        &cfg,
    );
    println!("{r:?} in {:?}", t.elapsed());
    assert!(matches!(
        r,
        Err(skillplan::sim::Error::Core(
            skillplan::core::Error::Infeasible { .. }
        ))
    ));
}

/// Demonstrations (4, seed 11, as the CLI learns from), the library and a task configuration with their ends.
fn learned(
    task: Task,
) -> (
    skillplan::sim::arm::Robot,
    RobotCollider,
    skillplan::core::skill::SkillLibrary,
    TaskConfig,
) {
    let robot = task.robot().unwrap();
    let collider = RobotCollider::new(&robot).unwrap();
    let demos = demonstrations(task, &robot, 4, 11, &DemoConfig::default()).unwrap();
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    let cfg = TaskConfig {
        ends: Some(DemoEnds::from_demos(&demos, 3).unwrap()),
        ..TaskConfig::default()
    };
    (robot, collider, lib, cfg)
}

fn show(seed: u64, run: &TaskRun) {
    for s in &run.skills {
        println!(
            "seed {seed} {:?}: success {} planned {} errors {:?} / {:?} in {:?}, rejected {:?} {:?}",
            s.skill,
            s.success,
            s.planned,
            s.position_error,
            s.angle_error,
            s.planning_time,
            s.rejected,
            s.failure
        );
    }
    println!(
        "seed {seed}: success {}, collisions {}, knocked over {}, replica gap {:?}",
        run.success, run.collisions, run.knocked_over, run.replica_gap
    );
}

/// Novel placements: `Task::random_cell(seed)` with seeds the demonstrations do not use
/// (theirs are drawn from the demonstrator's own streams).
fn task_succeeds(task: Task, seeds: &[u64]) {
    let (robot, collider, lib, cfg) = learned(task);
    for &seed in seeds {
        let cell = task.random_cell(seed).unwrap();
        let run = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
        show(seed, &run);
        assert_eq!(run.skills.len(), task.skills().len(), "seed {seed}");
        for s in &run.skills {
            assert!(s.success && s.planned, "seed {seed}: {:?}", s.skill);
            assert!(s.position_error.unwrap().is_finite());
        }
        assert!(run.success, "seed {seed}");
        assert_eq!(run.collisions, 0);
        assert!(!run.knocked_over);
        let rep = run.report.as_ref().unwrap();
        assert_eq!(rep.steps, run.gripper.len());
        // The run's steps, labelled by planned skill, with the replica's predicates: each
        // skill ends with what it is for.
        assert_eq!(run.steps.len(), run.gripper.len());
        assert_eq!(run.labels.len(), run.steps.len());
        let mut order = run.labels.clone();
        order.dedup();
        assert_eq!(order, task.skills(), "seed {seed}");
        for (k, st) in run.steps.iter().enumerate() {
            let last = run.labels.get(k + 1) != Some(&run.labels[k]);
            let p = &st.predicates;
            if last {
                match run.labels[k] {
                    ArmSkill::Approach => assert!(p.near, "seed {seed} step {k}"),
                    ArmSkill::Grasp | ArmSkill::Lift => assert!(p.grasped && p.closed),
                    ArmSkill::Place => assert!(p.mated && p.grasped),
                    ArmSkill::Release | ArmSkill::Disengage => assert!(p.mated && !p.grasped),
                    ArmSkill::Align => assert!(p.grasped && p.lifted && !p.mated),
                }
            }
            assert_eq!(st.q, run.q[k * robot.dof()..(k + 1) * robot.dof()]);
        }
        match task {
            Task::Assembly => assert_eq!(rep.mated, vec![(0, 1)]),
            Task::Workshop => {
                assert_eq!(rep.grasped, Some(0));
                assert!(skillplan::sim::arm::skills::sander_above_vise(
                    &cell,
                    &rep.final_poses[0]
                ));
            }
        }
    }
}

#[test]
fn workshop_task_succeeds_on_novel_placements() {
    task_succeeds(Task::Workshop, &[1003, 1004, 1005]);
}

#[test]
fn assembly_task_succeeds_on_novel_placements() {
    // 1015: the node face toward the link is on the robot's side, where the hand has no
    // room to line the link up; ALIGN aims for the next face the arm reaches.
    task_succeeds(Task::Assembly, &[1000, 1001, 1015]);
}

#[test]
fn task_runs_are_identical_on_one_and_two_threads() {
    let task = Task::Workshop;
    let (robot, collider, lib, cfg) = learned(task);
    let cell = task.random_cell(1003).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.q, b.q);
    assert_eq!(a.gripper, b.gripper);
    assert_eq!(a.report, b.report);
    assert_eq!(a.end, b.end);
    for (x, y) in a.skills.iter().zip(&b.skills) {
        assert_eq!(x.costs, y.costs);
        assert_eq!(x.rejected, y.rejected);
    }
}

#[test]
fn a_task_out_of_reach_is_an_honest_failed_trial() {
    let task = Task::Workshop;
    let (robot, collider, lib, mut cfg) = learned(task);
    cfg.plan.cem.max_rejections = 400;
    // On the table's far corner, about 1.04 m from the UR5's shoulder (reach 0.85 m).
    let cell = Workcell::workshop([0.93, -0.47, 0.0], [0.45, 0.25, 0.0]);
    let run = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
    show(0, &run);
    assert!(!run.success);
    assert_eq!(run.skills.len(), 1);
    assert!(!run.skills[0].planned && !run.skills[0].success);
    assert!(
        run.skills[0]
            .failure
            .as_deref()
            .unwrap()
            .contains("infeasible")
    );
    assert!(run.report.is_none());
}

#[test]
fn a_placement_in_collision_is_an_honest_failed_trial() {
    let task = Task::Assembly;
    let (robot, collider, lib, cfg) = learned(task);
    // The link lies through the node; then a node off the table's edge (x 0.35 +- 0.6).
    let cases = [
        (
            Workcell::assembly([0.45, 0.0, 0.0], [0.45, 0.05, 0.0]),
            "the link and the node overlap",
        ),
        (
            Workcell::assembly([0.45, 0.0, 0.0], [1.0, 0.2, 0.0]),
            "the node at (1.000, 0.200) is off the table",
        ),
    ];
    for (cell, want) in cases {
        let run = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
        assert!(!run.success);
        assert_eq!(run.skills.len(), 1);
        let s = &run.skills[0];
        assert!(!s.planned && !s.success);
        let why = s.failure.as_deref().unwrap();
        assert!(
            why.starts_with("placement: ") && why.contains(want),
            "{why}"
        );
        assert!(run.report.is_none());
    }
    // Touching is not overlapping: a placement as the random draws make it plans as usual.
    let cell = task.random_cell(1000).unwrap();
    let q = start_state(&robot, task, &cell, &default_start(task))
        .unwrap()
        .q;
    assert_eq!(
        placement_problem(&robot, &collider, &cell, &q).unwrap(),
        None
    );
}

#[test]
fn the_task_robots_are_built_in_and_keep_their_urdf_text() {
    // An installed library has no source tree: the task robots come from the URDF text
    // built into it, the same documents as assets/robots.
    use skillplan::sim::arm::{ur5_urdf_path, wam7_urdf_path};
    for (task, path) in [
        (Task::Workshop, ur5_urdf_path()),
        (Task::Assembly, wam7_urdf_path()),
    ] {
        let built_in = task.robot().unwrap();
        let from_file = skillplan::sim::arm::Robot::from_urdf_file(&path, None).unwrap();
        assert_eq!(built_in.urdf(), std::fs::read_to_string(&path).unwrap());
        assert_eq!(from_file.urdf(), built_in.urdf());
        assert_eq!(built_in.link_names(), from_file.link_names());
        let q = task.ik_seed();
        let (mut a, mut b) = (
            vec![Isometry3::identity(); built_in.num_links()],
            vec![Isometry3::identity(); from_file.num_links()],
        );
        fk(&built_in, &q, &mut a).unwrap();
        fk(&from_file, &q, &mut b).unwrap();
        assert_eq!(a, b);
    }
}

#[test]
fn a_skill_that_misses_its_job_is_planned_again_with_retries() {
    // Workshop seed 1038: APPROACH's plan ends 6 cm beside the grasp (not near); another
    // draw of the planner's streams ends near it.
    let task = Task::Workshop;
    let (robot, collider, lib, mut cfg) = learned(task);
    let cell = task.random_cell(1038).unwrap();
    let once = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
    assert!(!once.success && once.skills.len() == 1 && once.skills[0].planned);
    cfg.retries = 2;
    let again = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
    show(1038, &again);
    assert!(again.success);
    assert_ne!(
        again.skills[0].position_error,
        once.skills[0].position_error
    );
}

/// The search started where the demonstrations ended ([`SearchStart::Learned`]), not from
/// hand geometry: both tasks succeed on novel placements, and the same trials fail when the
/// learned start is replaced by a broad one around the skill's start pose.
fn learned_start_succeeds(task: Task, seeds: &[u64]) {
    let (robot, collider, lib, mut cfg) = learned(task);
    let demos = demonstrations(task, &robot, 4, 11, &DemoConfig::default()).unwrap();
    cfg.plan.start = SearchStart::learned_from(task, &demos, 3).unwrap();
    for &seed in seeds {
        let cell = task.random_cell(seed).unwrap();
        let run = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
        show(seed, &run);
        assert!(run.success, "{task:?} seed {seed}");
        assert_eq!(run.skills.len(), task.skills().len());
        assert_eq!(run.collisions, 0);
    }
    cfg.plan.start = SearchStart::Broad {
        position: 0.15,
        angle: 0.5,
    };
    let cell = task.random_cell(seeds[0]).unwrap();
    let run = run_task(task, &robot, &collider, &cell, &lib, &cfg).unwrap();
    show(seeds[0], &run);
    assert!(
        !run.success,
        "{task:?} seed {}: the broad start succeeded",
        seeds[0]
    );
}

#[test]
fn workshop_succeeds_with_the_learned_start() {
    learned_start_succeeds(Task::Workshop, &[3000, 3001, 3002]);
}

#[test]
fn assembly_succeeds_with_the_learned_start() {
    learned_start_succeeds(Task::Assembly, &[3000, 3001]);
}
