//! Rapier execution: a scripted grasp and lift of the link holds it (with the reported
//! object-in-hand pose; the per-step trace behind its flag), a scripted place of the
//! link against a node face mates it, a fast sweep through a standing node knocks it over
//! (and the report says so); workcell placements are seeded and never overlap.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use skillplan::sim::arm::demo::{ObjectKind, SceneObject, Workcell, execute};
use skillplan::sim::arm::execute::{ExecuteConfig, Gripper, Touched};
use skillplan::sim::arm::{IkConfig, Robot, fk, ik, ur5_urdf_path};

const DT: f64 = 0.01;

fn ur5() -> Robot {
    Robot::from_urdf_file(ur5_urdf_path(), None).unwrap()
}

/// Grasp frame pointing down (z to -z) with the finger axis (y) along `dir` (horizontal).
fn down(p: [f64; 3], dir: Vector3<f64>) -> Isometry3<f64> {
    let y = dir.normalize();
    let z = -Vector3::z();
    let x = y.cross(&z);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// A scripted trajectory: straight-line moves of the grasp frame by IK, gripper commands.
struct Script<'a> {
    robot: &'a Robot,
    grasp: usize,
    q: Vec<f64>,
    pose: Isometry3<f64>,
    rows: Vec<f64>,
    grip: Vec<Gripper>,
    cmd: Gripper,
}

impl<'a> Script<'a> {
    fn new(robot: &'a Robot, start: Isometry3<f64>) -> Self {
        let grasp = robot.link("grasp_link").unwrap();
        let seed = vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0425];
        let q = ik(robot, grasp, &start, &seed, &IkConfig::default())
            .unwrap()
            .q;
        Script {
            robot,
            grasp,
            q,
            pose: start,
            rows: Vec::new(),
            grip: Vec::new(),
            cmd: Gripper::Open,
        }
    }

    fn push(&mut self) {
        self.rows.extend_from_slice(&self.q);
        self.grip.push(self.cmd);
    }

    fn move_to(&mut self, target: Isometry3<f64>, seconds: f64) {
        let n = (seconds / DT).round().max(1.0) as usize;
        let from = self.pose;
        for i in 1..=n {
            let p = from.lerp_slerp(&target, i as f64 / n as f64);
            self.q = ik(self.robot, self.grasp, &p, &self.q, &IkConfig::default())
                .unwrap()
                .q;
            self.push();
        }
        self.pose = target;
    }

    fn hold(&mut self, cmd: Gripper, seconds: f64) {
        self.cmd = cmd;
        for _ in 0..(seconds / DT).round() as usize {
            self.push();
        }
    }

    /// Turns joint `k` by `delta` over `seconds` (joint space).
    fn turn(&mut self, k: usize, delta: f64, seconds: f64) {
        let n = (seconds / DT).round().max(1.0) as usize;
        let q0 = self.q[k];
        for i in 1..=n {
            self.q[k] = q0 + delta * i as f64 / n as f64;
            self.push();
        }
        let mut poses = vec![Isometry3::identity(); self.robot.num_links()];
        fk(self.robot, &self.q, &mut poses).unwrap();
        self.pose = poses[self.grasp];
    }
}

const LINK_Z: f64 = 0.028; // the link's centre resting on its end discs

#[test]
fn grasp_and_lift_the_link() {
    let robot = ur5();
    let cell = Workcell::assembly([0.45, 0.15, 0.0], [0.45, -0.25, 0.0]);
    let link = cell.object("link").unwrap();
    let across = Vector3::x(); // the beam runs along y: fingers along x
    let mut s = Script::new(&robot, down([0.45, 0.15, 0.20], across));
    s.hold(Gripper::Open, 0.3);
    s.move_to(down([0.45, 0.15, LINK_Z], across), 1.0);
    s.hold(Gripper::Close, 0.5);
    s.move_to(down([0.45, 0.15, 0.25], across), 1.0);
    s.hold(Gripper::Close, 0.5);
    let report = execute(
        &robot,
        &cell,
        &s.rows,
        &s.grip,
        DT,
        &ExecuteConfig::default(),
    )
    .unwrap();
    println!("{report:#?}");
    assert_eq!(report.grasped, Some(link));
    let z = report.final_poses[link].translation.z;
    assert!(z - LINK_Z > 0.10, "lifted to {z}");
    assert!(report.max_height[link] - LINK_Z > 0.10);
    assert!(report.mated.is_empty());
    assert!(!report.knocked_over(), "{report:?}");
    assert!(report.contacts.is_empty(), "{:?}", report.contacts);
    // One grasp, held to the end: the link follows the grasp frame rigidly with the
    // recorded object-in-hand pose (about 1 cm of the grasp frame, the hand top down on it).
    assert_eq!(report.grasps.len(), 1);
    let g = report.grasps[0];
    assert_eq!((g.object, g.released), (link, None));
    assert!(g.step >= 130 && g.step < 180, "grasped at step {}", g.step);
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    let last = &s.rows[s.rows.len() - robot.dof()..];
    fk(&robot, last, &mut poses).unwrap();
    let held = poses[robot.link("grasp_link").unwrap()] * g.in_hand;
    let gap = (held.translation.vector - report.final_poses[link].translation.vector).norm();
    assert!(gap < 1e-4, "held {gap} m from the recorded grasp");
    assert!(held.rotation.angle_to(&report.final_poses[link].rotation) < 1e-4);
    assert!(
        g.in_hand.translation.vector.norm() < 0.01,
        "{:?}",
        g.in_hand
    );
    // No trace unless asked for; with it, one row per step ending at the final poses.
    assert!(report.trace.is_empty());
    let traced = execute(
        &robot,
        &cell,
        &s.rows,
        &s.grip,
        DT,
        &ExecuteConfig {
            trace: true,
            ..ExecuteConfig::default()
        },
    )
    .unwrap();
    assert_eq!(traced.trace.len(), traced.steps);
    assert_eq!(traced.trace.last().unwrap(), &traced.final_poses);
    assert_eq!(traced.grasps, report.grasps);
}

#[test]
fn place_the_link_on_a_node_face_mates_it() {
    let robot = ur5();
    let cell = Workcell::assembly([0.45, 0.15, 0.0], [0.45, -0.2, 0.0]);
    let (link, node) = (cell.object("link").unwrap(), cell.object("node").unwrap());
    let across = Vector3::x();
    // The node's +y face is at y = -0.2 + 0.028; the link's -y end 0.122 from its centre.
    let mate_y = -0.2 + 0.028 + 0.122;
    let mut s = Script::new(&robot, down([0.45, 0.15, 0.20], across));
    s.hold(Gripper::Open, 0.3);
    s.move_to(down([0.45, 0.15, LINK_Z], across), 1.0);
    s.hold(Gripper::Close, 0.5);
    s.move_to(down([0.45, 0.15, 0.10], across), 0.7);
    s.move_to(down([0.45, mate_y + 0.01, 0.10], across), 1.0);
    s.move_to(down([0.45, mate_y + 0.01, LINK_Z + 0.001], across), 0.7);
    s.move_to(down([0.45, mate_y - 0.001, LINK_Z + 0.001], across), 0.6);
    s.hold(Gripper::Open, 0.5);
    s.move_to(down([0.45, mate_y, 0.2], across), 0.7);
    s.hold(Gripper::Open, 0.5);
    let report = execute(
        &robot,
        &cell,
        &s.rows,
        &s.grip,
        DT,
        &ExecuteConfig::default(),
    )
    .unwrap();
    println!("{report:#?}");
    assert_eq!(report.mated, vec![(link, node)]);
    assert_eq!(report.grasped, None);
    assert_eq!(report.grasps.len(), 1);
    assert!(
        report.grasps[0]
            .released
            .is_some_and(|r| r > report.grasps[0].step)
    );
    // Link and node end face to face, 0.150 centre to centre.
    let d =
        report.final_poses[link].translation.vector - report.final_poses[node].translation.vector;
    assert!((d.norm() - 0.150).abs() < 0.005, "centres {d:?}");
    assert!(!report.knocked_over(), "{report:?}");
    assert!(report.contacts.is_empty(), "{:?}", report.contacts);
}

#[test]
fn fast_sweep_knocks_a_node_over() {
    let robot = ur5();
    let start: [f64; 3] = [0.45, 0.25, 0.04];
    let r = start[0].hypot(start[1]);
    let cell = Workcell::new(vec![SceneObject::resting(
        "node",
        ObjectKind::Node,
        r,
        0.0,
        0.0,
    )]);
    let node = 0;
    // Fingers along the sweep (a finger leads).
    let theta = start[1].atan2(start[0]);
    let tangent = Vector3::new(theta.sin(), -theta.cos(), 0.0);
    let mut s = Script::new(&robot, down(start, tangent));
    s.hold(Gripper::Open, 0.2);
    s.turn(0, -1.0, 0.25); // 4 rad/s about the base
    s.hold(Gripper::Open, 1.5);
    let report = execute(
        &robot,
        &cell,
        &s.rows,
        &s.grip,
        DT,
        &ExecuteConfig::default(),
    )
    .unwrap();
    println!("{report:#?}");
    assert!(report.knocked_over());
    assert!(report.displaced.contains(&node) || report.tipped.contains(&node));
    assert!(
        report
            .contacts
            .iter()
            .any(|c| c.other == Touched::Object(node))
    );
    assert!(!report.contact_links.is_empty());
    assert!(report.ever_grasped.is_empty());
    let _ = PI;
}

#[test]
fn random_placements_are_seeded_and_apart() {
    for seed in 0..20 {
        let a = Workcell::random_assembly(seed).unwrap();
        assert_eq!(a, Workcell::random_assembly(seed).unwrap());
        let w = Workcell::random_workshop(seed).unwrap();
        for cell in [&a, &w] {
            for (i, o) in cell.objects.iter().enumerate() {
                assert!((o.pose.translation.z - o.kind.rest_height()).abs() < 1e-12);
                for p in &cell.objects[i + 1..] {
                    let d = (o.pose.translation.vector - p.pose.translation.vector)
                        .xy()
                        .norm();
                    assert!(d > o.kind.footprint_radius() + p.kind.footprint_radius());
                }
            }
            // Resting objects do not overlap the table or each other.
            let scene = cell.static_scene().unwrap();
            assert_eq!(scene.obstacles().len(), cell.objects.len() + 1);
        }
    }
    assert_ne!(
        Workcell::random_assembly(1).unwrap(),
        Workcell::random_assembly(2).unwrap()
    );
}

#[test]
fn a_link_left_alone_stays_where_it_lies() {
    // On its round end discs the link is in neutral balance; without rolling resistance
    // rapier's contact impulses rolled it off the table at yaws near 1.4 rad.
    let robot = ur5();
    let q = [0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0425];
    let steps = 500; // 5 s
    let rows: Vec<f64> = (0..steps).flat_map(|_| q.iter().copied()).collect();
    let grip = vec![Gripper::Open; steps];
    for k in 0..8 {
        let yaw = k as f64 * PI / 8.0;
        let cell = Workcell::new(vec![SceneObject::resting(
            "link",
            ObjectKind::Link,
            0.39,
            0.24,
            yaw,
        )]);
        let report = execute(&robot, &cell, &rows, &grip, DT, &ExecuteConfig::default()).unwrap();
        let moved = (report.final_poses[0].translation.vector
            - cell.objects[0].pose.translation.vector)
            .norm();
        assert!(moved < 0.005, "yaw {yaw:.2}: moved {moved:.4} m");
        assert!(!report.knocked_over(), "yaw {yaw:.2}: {report:?}");
    }
}
