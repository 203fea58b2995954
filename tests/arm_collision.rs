//! Collision answers on known cases: the UR5's fingers against a table (down: in collision,
//! up: clear, distance to the pads by hand), the WAM folded onto itself (elbow at 3.1 rad: the
//! wrist sphere inside the upper-arm capsule, checked with our own point-segment distance) and
//! a clear configuration, a sphere at a known distance from the WAM's forearm capsule, and the
//! broad phase agreeing with the exhaustive answers on random configurations.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use skillplan::core::rng;
use skillplan::sim::arm::collision::{Body, Obstacle, RobotCollider, StaticScene};
use skillplan::sim::arm::{IkConfig, Robot, Shape, fk, ik, ur5_urdf_path, wam7_urdf_path};

fn ur5() -> Robot {
    Robot::from_urdf_file(ur5_urdf_path(), None).unwrap()
}

fn wam() -> Robot {
    Robot::from_urdf_file(wam7_urdf_path(), None).unwrap()
}

fn poses(robot: &Robot, q: &[f64]) -> Vec<Isometry3<f64>> {
    let mut out = vec![Isometry3::identity(); robot.num_links()];
    fk(robot, q, &mut out).unwrap();
    out
}

/// A table in front of the robot (x from 0.3 to 0.8) whose top is the plane z = 0 of the
/// base frame.
fn table() -> StaticScene {
    StaticScene::new(vec![Obstacle::new(
        "table",
        Shape::Box {
            half_extents: Vector3::new(0.25, 0.4, 0.02),
        },
        Isometry3::translation(0.55, 0.0, -0.02),
    )])
    .unwrap()
}

/// UR5 configuration putting the grasp frame at `(x, y, z)` pointing down (z axis to -z).
fn ur5_down(robot: &Robot, x: f64, y: f64, z: f64) -> Vec<f64> {
    let target = Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    );
    let mut q0 = vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0];
    q0[6] = 0.0425; // jaw open
    let sol = ik(
        robot,
        robot.link("grasp_link").unwrap(),
        &target,
        &q0,
        &IkConfig::default(),
    )
    .unwrap();
    sol.q
}

#[test]
fn ur5_fingers_against_the_table() {
    let robot = ur5();
    let c = RobotCollider::new(&robot).unwrap();
    let scene = table();
    let left = robot.link("left_finger").unwrap();
    let right = robot.link("right_finger").unwrap();

    // Down: grasp frame at the table top; the pads reach 0.025 below it.
    let down = poses(&robot, &ur5_down(&robot, 0.45, 0.1, 0.0));
    assert!(c.in_collision(&down, &scene));
    assert!(c.in_scene_collision(&down, &scene));
    let pairs = c.colliding_pairs(&down, &scene);
    assert!(pairs.contains(&(left, Body::Obstacle(0))), "{pairs:?}");
    assert!(pairs.contains(&(right, Body::Obstacle(0))), "{pairs:?}");
    let (d, pair) = c.min_distance(&down, &scene);
    assert!((d + 0.025).abs() < 1e-4, "penetration {d}");
    assert!(pair.link == left || pair.link == right);

    // Up: 0.2 above; the pads' lower faces are 0.175 above the table.
    let up = poses(&robot, &ur5_down(&robot, 0.45, 0.1, 0.2));
    assert!(!c.in_collision(&up, &scene));
    assert!(c.colliding_pairs(&up, &scene).is_empty());
    assert!(c.min_distance(&up, &scene).0 > 0.0);
    let (d, pair) = c.min_scene_distance(&up, &scene);
    assert!((d - 0.175).abs() < 1e-5, "distance {d} {pair:?} {up:?}");
    assert!(pair.link == left || pair.link == right);
    assert_eq!(pair.other, Body::Obstacle(0));
    assert!(pair.points[1].z.abs() < 1e-5 && (pair.points[0].z - 0.175).abs() < 1e-5);
}

fn point_segment(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

#[test]
fn wam_folded_onto_itself() {
    let robot = wam();
    let c = RobotCollider::new(&robot).unwrap();
    let empty = StaticScene::empty();
    let link3 = robot.link("link3").unwrap();
    let link6 = robot.link("link6").unwrap();
    assert!(!c.is_allowed(link3, link6));

    // Elbow (joint 4) at 3.1 rad folds the forearm back along the upper arm.
    let mut q = vec![0.0; robot.dof()];
    q[3] = 3.1;
    let p = poses(&robot, &q);
    // By hand: the wrist sphere (link6, r 0.05 at its origin) against the upper-arm capsule
    // (link3: r 0.06, centre (0.0225, 0, 0.275), tilted 0.0816 rad about y, 0.55 between
    // the hemisphere centres).
    let axis = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.081636342) * Vector3::z();
    let centre = Point3::new(0.0225, 0.0, 0.275);
    let a = p[link3] * (centre - axis * 0.275);
    let b = p[link3] * (centre + axis * 0.275);
    let wrist = p[link6] * Point3::origin();
    let gap = point_segment(&wrist, &a, &b) - 0.06 - 0.05;
    assert!(gap < -0.01, "hand-computed gap {gap}");
    assert!(c.in_self_collision(&p));
    assert!(c.in_collision(&p, &empty));
    let pairs = c.colliding_pairs(&p, &empty);
    assert!(pairs.contains(&(link3, Body::Link(link6))), "{pairs:?}");
    let (d, _) = c.min_distance(&p, &empty);
    assert!(
        d <= gap + 1e-4,
        "min distance {d} vs the sphere-capsule gap {gap}"
    );

    // 2.8 rad: folded but clear; straight up: clear.
    q[3] = 2.8;
    let p = poses(&robot, &q);
    assert!(!c.in_self_collision(&p));
    assert!(c.min_distance(&p, &empty).0 > 0.0);
    let p = poses(&robot, &vec![0.0; robot.dof()]);
    assert!(!c.in_collision(&p, &empty));
    // Straight up, the wrist sphere (r 0.05 at 0.91 - 0.06) is 0.01 below the palm.
    let (d, pair) = c.min_self_distance(&p);
    assert!((d - 0.01).abs() < 1e-5, "{d} {pair:?}");
}

#[test]
fn sphere_near_the_wam_forearm() {
    let robot = wam();
    let c = RobotCollider::new(&robot).unwrap();
    let link5 = robot.link("link5").unwrap();
    let q = [0.3, 0.6, -0.2, 1.2, 0.4, -0.3, 0.5, 0.02];
    let p = poses(&robot, &q);
    // The forearm capsule: r 0.045, centre (0, 0, 0.15) of link5, along its z.
    let centre = p[link5] * Point3::new(0.0, 0.0, 0.15);
    let side = p[link5].rotation * Vector3::y();
    for (offset, radius) in [(0.12, 0.03), (0.09, 0.02), (0.06, 0.04)] {
        let ball = Obstacle::new(
            "ball",
            Shape::Sphere { radius },
            Isometry3::from_parts(
                Translation3::from(centre + side * offset),
                UnitQuaternion::identity(),
            ),
        );
        let scene = StaticScene::new(vec![ball]).unwrap();
        let (d, pair) = c.min_scene_distance(&p, &scene);
        let expected = offset - 0.045 - radius;
        assert!(
            (d - expected).abs() < 1e-5,
            "offset {offset}: {d} vs {expected} {pair:?}"
        );
        assert_eq!(
            (pair.link, pair.other),
            (link5, Body::Obstacle(0)),
            "{d} {expected}"
        );
        if expected > 0.0 {
            assert!(((pair.points[1] - pair.points[0]).norm() - expected).abs() < 1e-5);
            assert!(((pair.points[0] - centre).norm() - 0.045).abs() < 1e-5);
        }
        assert_eq!(c.in_collision(&p, &scene), expected <= 0.0);
    }
}

#[test]
fn broad_phase_agrees_with_exhaustive_answers() {
    for robot in [ur5(), wam()] {
        let c = RobotCollider::new(&robot).unwrap();
        let scene = StaticScene::new(vec![
            Obstacle::new(
                "table",
                Shape::Box {
                    half_extents: Vector3::new(0.8, 0.8, 0.02),
                },
                Isometry3::translation(0.3, 0.0, -0.02),
            ),
            Obstacle::new(
                "post",
                Shape::Cylinder {
                    radius: 0.05,
                    length: 0.6,
                },
                Isometry3::translation(0.45, -0.2, 0.3),
            ),
        ])
        .unwrap();
        let limits: Vec<_> = robot.q_limits().collect();
        let mut r = rng::stream(7, 1, 0, 0);
        let (mut hits, mut clear) = (0, 0);
        for _ in 0..400 {
            let q: Vec<f64> = limits
                .iter()
                .map(|l| r.random_range(l.lower.max(-PI)..=l.upper.min(PI)))
                .collect();
            let p = poses(&robot, &q);
            let any = c.in_collision(&p, &scene);
            let pairs = c.colliding_pairs(&p, &scene);
            assert_eq!(any, !pairs.is_empty());
            let (d, _) = c.min_distance(&p, &scene);
            if any {
                hits += 1;
                assert!(d <= 1e-5, "colliding but distance {d}");
            } else {
                clear += 1;
                assert!(d > -1e-5, "clear but distance {d}");
            }
        }
        assert!(
            hits > 20 && clear > 20,
            "{}: {hits} hits, {clear} clear",
            robot.name()
        );
    }
}

#[test]
fn allow_list() {
    let robot = ur5();
    let c = RobotCollider::new(&robot).unwrap();
    let l = |n: &str| robot.link(n).unwrap();
    // Adjacent through frames without geometry (wrist_3 -> flange -> tool0 -> gripper_base).
    assert!(c.is_allowed(l("wrist_3_link"), l("gripper_base")));
    assert!(c.is_allowed(l("left_finger"), l("gripper_base")));
    assert!(c.is_allowed(l("left_finger"), l("right_finger")));
    assert!(!c.is_allowed(l("forearm_link"), l("gripper_base")));
    let c2 = RobotCollider::with_allowed(&robot, &[("forearm_link", "gripper_base")]).unwrap();
    assert!(c2.is_allowed(l("forearm_link"), l("gripper_base")));
    assert!(RobotCollider::with_allowed(&robot, &[("nope", "base_link")]).is_err());
}
