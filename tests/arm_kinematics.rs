//! Arm model and kinematics: check values of shared/docs/robots.md, Jacobians against finite
//! differences, IK on random reachable poses, batch FK determinism, URDF error handling and
//! package:// mesh resolution.

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix6xX, Vector3};
use rand::Rng;
use skillplan::core::rng;
use skillplan::sim::Error;
use skillplan::sim::arm::{
    IkConfig, IkSolver, JointKind, Robot, Shape, fk, fk_batch, fk_link, ik, jacobian, jacobian_at,
    ur5_urdf_path, wam7_urdf_path,
};

fn ur5() -> Robot {
    Robot::from_urdf_file(ur5_urdf_path(), None).unwrap()
}

fn wam() -> Robot {
    Robot::from_urdf_file(wam7_urdf_path(), None).unwrap()
}

/// `q` with the arm joints given and the rest (the jaw) zero.
fn q_of(robot: &Robot, arm: &[f64]) -> Vec<f64> {
    let mut q = vec![0.0; robot.dof()];
    q[..arm.len()].copy_from_slice(arm);
    q
}

fn pose(robot: &Robot, q: &[f64], link: &str) -> Isometry3<f64> {
    let mut out = vec![Isometry3::identity(); robot.num_links()];
    fk(robot, q, &mut out).unwrap();
    out[robot.link(link).unwrap()]
}

fn assert_pose(t: &Isometry3<f64>, p: [f64; 3], r: Option<[[f64; 3]; 3]>, tol: f64) {
    let tp = t.translation.vector;
    for k in 0..3 {
        assert!((tp[k] - p[k]).abs() < tol, "position {tp:?} vs {p:?}");
    }
    if let Some(r) = r {
        let m = t.rotation.to_rotation_matrix().into_inner();
        let e = Matrix3::from_fn(|i, j| r[i][j]);
        assert!((m - e).amax() < tol, "rotation {m} vs {e}");
    }
}

/// A random configuration within the limits (the jaw too), stream `(seed, tag, i, 0)`.
fn random_q(robot: &Robot, seed: u64, i: u64) -> Vec<f64> {
    let mut r = rng::stream(seed, 0xa4, i, 0);
    robot
        .q_limits()
        .map(|l| l.lower + (l.upper - l.lower) * r.random::<f64>())
        .collect()
}

#[test]
fn robots_load_with_expected_structure() {
    let u = ur5();
    assert_eq!(u.dof(), 7);
    let names: Vec<&str> = u.q_names().collect();
    assert_eq!(
        names,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
            "left_finger_joint"
        ]
    );
    // Topological order: parents first.
    for (i, p) in u.parents().iter().enumerate() {
        match p {
            None => assert_eq!(i, 0),
            Some(p) => assert!(*p < i),
        }
    }
    assert_eq!(u.link_name(0), "base_link");
    let masses: Vec<f64> = ["shoulder_link", "upper_arm_link", "wrist_3_link"]
        .iter()
        .map(|n| u.inertials()[u.link(n).unwrap()].mass)
        .collect();
    assert_eq!(masses, [3.7, 8.393, 0.1879]);
    let elbow = u.joint("elbow_joint").unwrap();
    assert_eq!(u.joint_kinds()[elbow], JointKind::Revolute);
    assert_eq!(u.joint_limits()[elbow].lower, -PI);
    assert_eq!(u.joint_limits()[elbow].effort, 150.0);
    let upper = u.link("upper_arm_link").unwrap();
    match &u.link_collisions(upper)[0].shape {
        Shape::Cylinder { radius, length } => assert_eq!((*radius, *length), (0.06, 0.425)),
        s => panic!("upper arm shape {s:?}"),
    }
    // The right finger mimics the left one.
    let right = u.joint("right_finger_joint").unwrap();
    assert_eq!(u.q_indices()[right], Some(6));

    let w = wam();
    assert_eq!(w.dof(), 8);
    let l4 = w.q_limits().nth(3).unwrap();
    assert_eq!((l4.lower, l4.upper), (-0.9, 3.1));
    assert_eq!(w.inertials()[w.link("link1").unwrap()].mass, 8.3936);
    fn is_send_sync<T: Send + Sync>() {}
    is_send_sync::<Robot>();
}

#[test]
fn ur5_tool0_check_values() {
    let u = ur5();
    let r = [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]];
    let t = pose(&u, &q_of(&u, &[0.0; 6]), "tool0");
    assert_pose(&t, [0.81725, 0.19145, -0.005491], Some(r), 1e-6);
    let q = q_of(&u, &[0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0]);
    let t = pose(&u, &q, "tool0");
    // robots.md rounds z to 1.00106; the exact sum d1 + |a2| + |a3| + d5 is 1.001059.
    assert_pose(&t, [0.0, 0.19145, 1.001059], None, 1e-6);
    assert!((t.translation.z - 1.00106).abs() < 1.5e-6);
    // fk_link agrees with fk.
    let tl = fk_link(&u, &q, u.link("tool0").unwrap()).unwrap();
    assert!((tl.to_homogeneous() - t.to_homogeneous()).amax() < 1e-12);
    // The controller's base frame has x and y negated.
    let b = pose(&u, &q_of(&u, &[0.0; 6]), "base");
    let tb = b.inverse() * pose(&u, &q_of(&u, &[0.0; 6]), "tool0");
    assert_pose(&tb, [-0.81725, -0.19145, -0.005491], None, 1e-9);
}

#[test]
fn wam_flange_check_values_in_dh_base() {
    let w = wam();
    let rel = |q: &[f64]| {
        let q = q_of(&w, q);
        pose(&w, &q, "dh_base").inverse() * pose(&w, &q, "flange")
    };
    let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    assert_pose(&rel(&[0.0; 7]), [0.0, 0.0, 0.91], Some(id), 1e-6);
    let r = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];
    let t = rel(&[0.0, 0.0, 0.0, FRAC_PI_2, 0.0, 0.0, 0.0]);
    assert_pose(&t, [0.405, 0.0, 0.595], Some(r), 1e-6);
    // dh_base is 0.346 above the mount.
    let d = pose(&w, &q_of(&w, &[0.0; 7]), "dh_base");
    assert_pose(&d, [0.0, 0.0, 0.346], Some(id), 1e-12);
    // grasp_link 0.12 beyond the flange.
    let g = pose(&w, &q_of(&w, &[0.0; 7]), "grasp_link");
    assert_pose(&g, [0.0, 0.0, 0.346 + 0.91 + 0.12], Some(id), 1e-9);
}

#[test]
fn wrong_sizes_are_typed_errors() {
    let u = ur5();
    let mut out = vec![Isometry3::identity(); u.num_links()];
    let e = fk(&u, &[0.0; 6], &mut out).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Dimension {
                expected: 7,
                got: 6,
                ..
            }
        ),
        "{e}"
    );
    let e = fk(&u, &[0.0; 7], &mut out[1..]).unwrap_err();
    assert!(matches!(e, Error::Dimension { .. }), "{e}");
    let mut j = Matrix6xX::zeros(6);
    let e = jacobian(&u, &[0.0; 7], 3, &mut j).unwrap_err();
    assert!(matches!(e, Error::Dimension { .. }), "{e}");
    let mut j = Matrix6xX::zeros(7);
    let e = jacobian(&u, &[0.0; 7], 999, &mut j).unwrap_err();
    assert!(matches!(e, Error::UnknownName { .. }), "{e}");
    assert!(matches!(
        u.link_index("nope"),
        Err(Error::UnknownName { .. })
    ));
    let e = fk_batch(&u, &[0.0; 13], 3).unwrap_err();
    assert!(matches!(e, Error::Dimension { .. }), "{e}");
}

/// Central finite differences of the point's position and of the frame's rotation.
fn fd_jacobian(robot: &Robot, q: &[f64], link: usize, point: &Vector3<f64>) -> Matrix6xX<f64> {
    let h = 1e-6;
    let mut j = Matrix6xX::zeros(robot.dof());
    for k in 0..robot.dof() {
        let mut qp = q.to_vec();
        let mut qm = q.to_vec();
        qp[k] += h;
        qm[k] -= h;
        let tp = fk_link(robot, &qp, link).unwrap();
        let tm = fk_link(robot, &qm, link).unwrap();
        let dp =
            (tp * nalgebra::Point3::from(*point) - tm * nalgebra::Point3::from(*point)) / (2.0 * h);
        let w = (tp.rotation * tm.rotation.inverse()).scaled_axis() / (2.0 * h);
        for r in 0..3 {
            j[(r, k)] = dp[r];
            j[(r + 3, k)] = w[r];
        }
    }
    j
}

#[test]
fn jacobians_match_finite_differences() {
    for (robot, links) in [
        (
            ur5(),
            ["tool0", "grasp_link", "left_finger", "forearm_link"],
        ),
        (wam(), ["flange", "grasp_link", "right_finger", "link4"]),
    ] {
        let mut worst: f64 = 0.0;
        for i in 0..50 {
            let q = random_q(&robot, 11, i);
            for name in links {
                let link = robot.link(name).unwrap();
                for point in [Vector3::zeros(), Vector3::new(0.03, -0.02, 0.1)] {
                    let mut j = Matrix6xX::zeros(robot.dof());
                    let t = jacobian_at(&robot, &q, link, &point, &mut j).unwrap();
                    let t_fk = fk_link(&robot, &q, link).unwrap();
                    assert!((t.to_homogeneous() - t_fk.to_homogeneous()).amax() < 1e-12);
                    let fd = fd_jacobian(&robot, &q, link, &point);
                    let err = (&j - &fd).amax();
                    worst = worst.max(err);
                    assert!(
                        err < 1e-6,
                        "{} {name} q={q:?}: {err}\n{j}\n{fd}",
                        robot.name()
                    );
                }
            }
        }
        eprintln!(
            "{}: max |J - J_fd| over 50 random q = {worst:.2e}",
            robot.name()
        );
    }
}

#[test]
fn ik_reaches_100_random_reachable_poses() {
    for (robot, link_name, seed) in [(ur5(), "tool0", 21), (wam(), "grasp_link", 22)] {
        let link = robot.link(link_name).unwrap();
        let config = IkConfig {
            seed: 5,
            ..IkConfig::default()
        };
        let q0 = robot.q_mid();
        let (mut ok, mut max_p, mut max_a, mut iters, mut restarts) = (0, 0.0f64, 0.0f64, 0, 0);
        for i in 0..100 {
            let q_true = random_q(&robot, seed, i);
            let target = fk_link(&robot, &q_true, link).unwrap();
            match ik(&robot, link, &target, &q0, &config) {
                Ok(sol) => {
                    // Independent check of the reported errors and the limits.
                    let t = fk_link(&robot, &sol.q, link).unwrap();
                    let pe = (t.translation.vector - target.translation.vector).norm();
                    let ae = t.rotation.angle_to(&target.rotation);
                    assert!((pe - sol.position_error).abs() < 1e-9);
                    for (v, l) in sol.q.iter().zip(robot.q_limits()) {
                        assert!(*v >= l.lower && *v <= l.upper, "{v} outside {l:?}");
                    }
                    if pe < 1e-4 && ae < 1e-3 {
                        ok += 1;
                    }
                    max_p = max_p.max(pe);
                    max_a = max_a.max(ae);
                    iters += sol.iterations;
                    restarts += sol.restarts;
                }
                Err(e) => eprintln!("{} pose {i}: {e}", robot.name()),
            }
        }
        eprintln!(
            "{} IK to {link_name}: {ok}/100 reached; max position error {max_p:.2e} m, \
             max angle error {max_a:.2e} rad; {:.1} iterations and {:.2} restarts on average",
            robot.name(),
            iters as f64 / 100.0,
            restarts as f64 / 100.0
        );
        assert_eq!(ok, 100, "{}", robot.name());
    }
}

/// The reused solver (its kept Jacobian, its buffers) answers every call as `ik` does, bit
/// for bit: along paths it follows, after jumps, failures and restarts, and with the jaw's
/// entries of the start changed between calls (off the chain: the kept Jacobian holds).
#[test]
fn ik_solver_answers_as_ik_along_paths_and_after_failures() {
    for (robot, link_name, seed) in [(ur5(), "tool0", 31), (wam(), "grasp_link", 32)] {
        let link = robot.link(link_name).unwrap();
        let chain = robot.chain_mask(link);
        for config in [
            IkConfig {
                restarts: 0,
                max_iterations: 50,
                position_tolerance: 1e-4,
                angle_tolerance: 1e-3,
                ..IkConfig::default()
            },
            IkConfig {
                restarts: 3,
                max_iterations: 20,
                seed: 9,
                ..IkConfig::default()
            },
        ] {
            let mut solver = IkSolver::new(&robot, link, config.clone()).unwrap();
            let mut q = robot.q_mid();
            let (mut same, mut reused, mut failed) = (0, 0, 0);
            for i in 0..60u64 {
                let a = random_q(&robot, seed, i / 10);
                let b = random_q(&robot, seed + 100, i / 10);
                // Ten small steps from a toward b, then a jump to the next pair; every
                // seventh target is out of reach.
                let t = (i % 10) as f64 / 200.0;
                let along: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + t * (y - x)).collect();
                let mut target = fk_link(&robot, &along, link).unwrap();
                if i % 7 == 6 {
                    target.translation.vector.x += 5.0;
                }
                let from_last = i % 10 != 0;
                if !from_last {
                    q = a.clone();
                }
                if i % 3 == 1 {
                    // Move an entry off the chain (the jaw), if the robot has one.
                    if let Some(k) = chain.iter().position(|m| !m) {
                        let l = robot.q_limits().nth(k).unwrap();
                        q[k] = l.lower + 0.3 * (l.upper - l.lower);
                    }
                }
                let expected = ik(&robot, link, &target, &q, &config);
                let got = solver.solve(&target, &q);
                match (&expected, &got) {
                    (Ok(e), Ok(g)) => {
                        assert_eq!(e, g, "{} call {i}", robot.name());
                        for (x, y) in e.q.iter().zip(&g.q) {
                            assert_eq!(x.to_bits(), y.to_bits(), "{} call {i}", robot.name());
                        }
                        reused += usize::from(from_last);
                        q = g.q.clone();
                    }
                    (Err(e), Err(g)) => {
                        assert_eq!(e.to_string(), g.to_string(), "{} call {i}", robot.name());
                        failed += 1;
                    }
                    _ => panic!("{} call {i}: ik {expected:?}, solver {got:?}", robot.name()),
                }
                // The FK from the last solve's joint transforms is the FK, bit for bit: at
                // the solution (or the start, after a failure), with the jaw moved, and
                // with a chain joint moved.
                let mut at = got.as_ref().map_or(q.clone(), |g| g.q.clone());
                for change in 0..3 {
                    if change == 1 {
                        if let Some(k) = chain.iter().position(|m| !m) {
                            at[k] += 0.01;
                        }
                    } else if change == 2 {
                        let k = chain.iter().position(|&m| m).unwrap();
                        at[k] += 1e-9;
                    }
                    let (mut want, mut fast) = (
                        vec![Isometry3::identity(); robot.num_links()],
                        vec![Isometry3::identity(); robot.num_links()],
                    );
                    fk(&robot, &at, &mut want).unwrap();
                    solver.fk_from_last(&at, &mut fast);
                    for (w, f) in want.iter().zip(&fast) {
                        let bits = |p: &Isometry3<f64>| {
                            let (t, r) = (p.translation.vector, p.rotation.coords);
                            [t.x, t.y, t.z, r.x, r.y, r.z, r.w].map(f64::to_bits)
                        };
                        assert_eq!(
                            bits(w),
                            bits(f),
                            "{} call {i}, change {change}",
                            robot.name()
                        );
                    }
                }
                same += 1;
            }
            assert_eq!(same, 60);
            assert!(
                failed >= 8 && reused >= 30,
                "{failed} failed, {reused} along a path"
            );
        }
    }
}

#[test]
fn ik_unreachable_target_is_a_typed_error() {
    let u = ur5();
    let link = u.link("tool0").unwrap();
    let target = Isometry3::translation(3.0, 0.0, 0.0);
    let config = IkConfig {
        restarts: 2,
        max_iterations: 50,
        ..IkConfig::default()
    };
    let e = ik(&u, link, &target, &u.q_mid(), &config).unwrap_err();
    match &e {
        Error::IkNotConverged {
            link,
            position_error,
            ..
        } => {
            assert_eq!(link, "tool0");
            assert!(*position_error > 1.0);
        }
        e => panic!("{e}"),
    }
    assert!(e.to_string().contains("tool0"), "{e}");
}

#[test]
fn batch_fk_is_bit_identical_to_sequential_on_1_and_2_threads() {
    for robot in [ur5(), wam()] {
        let link = robot.link("grasp_link").unwrap();
        let n = 257;
        let qs: Vec<f64> = (0..n).flat_map(|i| random_q(&robot, 3, i)).collect();
        let seq: Vec<Isometry3<f64>> = qs
            .chunks(robot.dof())
            .map(|q| fk_link(&robot, q, link).unwrap())
            .collect();
        let bits = |v: &[Isometry3<f64>]| -> Vec<u64> {
            v.iter()
                .flat_map(|t| {
                    t.to_homogeneous()
                        .iter()
                        .map(|x| x.to_bits())
                        .collect::<Vec<_>>()
                })
                .collect()
        };
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let batch = pool.install(|| fk_batch(&robot, &qs, link)).unwrap();
            assert_eq!(batch.len(), n as usize);
            assert_eq!(bits(&batch), bits(&seq), "{threads} threads");
        }
    }
}

// ---- URDF errors ----

fn two_links(joint: &str) -> String {
    format!(
        r#"<robot name="r">
  <link name="a"/>
  <link name="b"/>
  {joint}
</robot>"#
    )
}

fn load(xml: &str) -> Result<Robot, Error> {
    let r = std::panic::catch_unwind(|| Robot::from_urdf_str(xml, ".", None));
    r.expect("loading must not panic")
}

fn expect_err(xml: &str) -> Error {
    match load(xml) {
        Ok(_) => panic!("loaded:\n{xml}"),
        Err(e) => e,
    }
}

#[test]
fn unknown_parent_and_child_links() {
    let e = expect_err(&two_links(
        r#"<joint name="j" type="fixed"><parent link="zz"/><child link="b"/></joint>"#,
    ));
    assert!(
        matches!(&e, Error::UnknownLink { joint, role: "parent", link, .. } if joint == "j" && link == "zz"),
        "{e}"
    );
    assert!(e.to_string().contains("'zz'") && e.to_string().contains("'j'"));
    let e = expect_err(&two_links(
        r#"<joint name="j" type="fixed"><parent link="a"/><child link="yy"/></joint>"#,
    ));
    assert!(
        matches!(&e, Error::UnknownLink { role: "child", link, .. } if link == "yy"),
        "{e}"
    );
    assert!(e.to_string().contains("'yy'"), "{e}");
}

#[test]
fn cycles_and_several_roots() {
    let e = expect_err(
        r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint>
        <joint name="ca" type="fixed"><parent link="c"/><child link="a"/></joint></robot>"#,
    );
    assert!(
        matches!(&e, Error::KinematicCycle { links, .. } if links.len() == 3),
        "{e}"
    );
    assert!(e.to_string().contains("a, b, c"), "{e}");
    // A cycle hanging below a root.
    let e = expect_err(
        r#"<robot name="r"><link name="root"/><link name="b"/><link name="c"/>
        <joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint>
        <joint name="cb" type="fixed"><parent link="c"/><child link="b"/></joint></robot>"#,
    );
    assert!(matches!(&e, Error::KinematicCycle { .. }), "{e}");
    assert!(e.to_string().contains("b, c"), "{e}");
    let e = expect_err(&two_links(""));
    assert!(
        matches!(&e, Error::SeveralRoots { roots, .. } if roots == &["a", "b"]),
        "{e}"
    );
    assert!(e.to_string().contains("a, b"), "{e}");
    // A link that is the child of two joints.
    let e = expect_err(
        r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>
        <joint name="cb" type="fixed"><parent link="c"/><child link="b"/></joint></robot>"#,
    );
    assert!(
        matches!(&e, Error::SeveralParents { link, .. } if link == "b"),
        "{e}"
    );
}

#[test]
fn joint_definition_errors() {
    // A revolute or prismatic joint without <limit> is unbounded, with a warning (see
    // tests/arm_thirdparty.rs); lower above upper is an error.
    let e = expect_err(&two_links(
        r#"<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
           <axis xyz="0 0 1"/><limit lower="1" upper="-1" velocity="1" effort="1"/></joint>"#,
    ));
    assert!(matches!(&e, Error::Urdf { .. }), "{e}");
    assert!(e.to_string().contains("'j1'"), "{e}");
    // A continuous joint needs no limits.
    let r = load(&two_links(
        r#"<joint name="j" type="continuous"><parent link="a"/><child link="b"/>
           <axis xyz="0 0 2"/></joint>"#,
    ))
    .unwrap();
    assert_eq!(r.dof(), 1);
    assert_eq!(r.joint_axes()[1].into_inner(), Vector3::z());
    let e = expect_err(&two_links(
        r#"<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
           <axis xyz="0 0 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#,
    ));
    assert!(
        matches!(&e, Error::ZeroAxis { joint, .. } if joint == "j2"),
        "{e}"
    );
    assert!(e.to_string().contains("'j2'"), "{e}");
    let e = expect_err(&two_links(
        r#"<joint name="fl" type="floating"><parent link="a"/><child link="b"/></joint>"#,
    ));
    assert!(
        matches!(&e, Error::UnsupportedJoint { joint, .. } if joint == "fl"),
        "{e}"
    );
    let e =
        expect_err(r#"<robot name="r"><link name="a"/><link name="b"/><link name="a"/></robot>"#);
    assert!(
        matches!(&e, Error::DuplicateName { kind: "link", .. }),
        "{e}"
    );
}

#[test]
fn unreadable_xml_names_the_file() {
    for bad in [
        r#"<robot name="r"><link name="a"></robot>"#,
        "not xml at all",
        r#"<robot name="r"><link name="a"/><joint name="j" type="fixed"><parent link="a"/></joint></robot>"#,
        r#"<robot name="r"><link name="a"><collision><geometry><box size="1 2"/></geometry></collision></link></robot>"#,
        "",
    ] {
        let e = expect_err(bad);
        assert!(matches!(&e, Error::Urdf { .. }), "{bad}: {e}");
        assert!(e.to_string().starts_with("<string>: invalid URDF"), "{e}");
    }
    let dir = scratch_dir("bad_xml");
    let file = dir.join("broken.urdf");
    std::fs::write(&file, r#"<robot name="r"><link name="a"></robot>"#).unwrap();
    let e = Robot::from_urdf_file(&file, None).unwrap_err();
    assert!(matches!(&e, Error::Urdf { .. }), "{e}");
    assert!(e.to_string().contains("broken.urdf"), "{e}");
    let e = Robot::from_urdf_file(dir.join("absent.urdf"), None).unwrap_err();
    assert!(matches!(&e, Error::Io { .. }), "{e}");
}

#[test]
fn truncated_documents_never_panic() {
    let text = std::fs::read_to_string(ur5_urdf_path()).unwrap();
    let mut cut = 0;
    while cut < text.len() {
        if text.is_char_boundary(cut) {
            match load(&text[..cut]) {
                Ok(_) => {}
                Err(e) => assert!(!e.to_string().contains("panicked"), "{cut}: {e}"),
            }
        }
        cut += 61;
    }
}

// ---- meshes ----

fn scratch_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("skillplan_arm_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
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

fn mesh_robot(filename: &str) -> String {
    format!(
        r#"<robot name="m"><link name="a"><collision><origin xyz="0 0 0.5"/>
        <geometry><mesh filename="{filename}" scale="2 2 2"/></geometry></collision></link></robot>"#
    )
}

#[test]
fn missing_mesh_names_the_mesh() {
    let dir = scratch_dir("missing_mesh");
    let e = Robot::from_urdf_str(&mesh_robot("meshes/gone.stl"), &dir, None).unwrap_err();
    assert!(
        matches!(&e, Error::Mesh { link, filename, .. } if link == "a" && filename == "meshes/gone.stl"),
        "{e}"
    );
    assert!(e.to_string().contains("gone.stl"), "{e}");
    // package:// without a root.
    let e = Robot::from_urdf_str(&mesh_robot("package://p/x.stl"), &dir, None).unwrap_err();
    assert!(matches!(&e, Error::Mesh { .. }), "{e}");
    assert!(e.to_string().contains("package root"), "{e}");
    // A COLLADA file without geometry.
    std::fs::write(dir.join("x.dae"), "<COLLADA/>").unwrap();
    let e = Robot::from_urdf_str(&mesh_robot("x.dae"), &dir, None).unwrap_err();
    assert!(matches!(&e, Error::Mesh { .. }), "{e}");
    // Unsupported format.
    std::fs::write(dir.join("x.ply"), "ply").unwrap();
    let e = Robot::from_urdf_str(&mesh_robot("x.ply"), &dir, None).unwrap_err();
    assert!(matches!(&e, Error::Mesh { .. }), "{e}");
}

#[test]
fn package_paths_resolve_against_the_given_root() {
    let root = scratch_dir("pkg_root");
    let meshes = root.join("my_robot").join("meshes");
    std::fs::create_dir_all(&meshes).unwrap();
    std::fs::write(meshes.join("tri.stl"), TRIANGLE_STL).unwrap();
    std::fs::write(
        meshes.join("quad.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n",
    )
    .unwrap();
    let r = Robot::from_urdf_str(
        &mesh_robot("package://my_robot/meshes/tri.stl"),
        "/nonexistent",
        Some(&root),
    )
    .unwrap();
    let c = &r.collisions()[0];
    assert_eq!(c.origin.translation.vector, Vector3::new(0.0, 0.0, 0.5));
    let Shape::Mesh(m) = &c.shape else {
        panic!("{:?}", c.shape)
    };
    assert_eq!(m.vertices.len(), 3);
    assert_eq!(m.triangles.len(), 1);
    assert!(m.vertices.iter().any(|v| v.x == 2.0), "scale applied");
    assert_eq!(m.source, meshes.join("tri.stl"));
    // OBJ from a file next to the URDF (relative path), quad triangulated.
    let urdf = root.join("my_robot").join("robot.urdf");
    std::fs::write(&urdf, mesh_robot("meshes/quad.obj")).unwrap();
    let r = Robot::from_urdf_file(&urdf, None).unwrap();
    let Shape::Mesh(m) = &r.collisions()[0].shape else {
        panic!()
    };
    assert_eq!((m.vertices.len(), m.triangles.len()), (4, 2));
    let _: &Path = r.source();
}

#[test]
fn non_finite_joint_values_are_refused_by_name() {
    let robot =
        skillplan::sim::arm::Robot::from_urdf_file(skillplan::sim::arm::ur5_urdf_path(), None)
            .unwrap();
    let mut q = vec![0.0; robot.dof()];
    q[2] = f64::NAN;
    let mut out = vec![nalgebra::Isometry3::identity(); robot.num_links()];
    let e = skillplan::sim::arm::fk(&robot, &q, &mut out).unwrap_err();
    assert!(
        e.to_string().contains("entry 2 (elbow_joint) is NaN"),
        "{e}"
    );
}
