//! Arm kinematics benchmarks: FK of all links, FK + end-effector Jacobian, one link's FK, IK
//! of a random reachable pose, and IK along a path (each target a small step from the last,
//! as a skill's rollout asks for them) by `ik` and by a reused `IkSolver`, for the UR5 and the
//! 7-DOF WAM of `assets/robots/`.
//!
//! `cargo bench --bench arm` prints criterion's per-call figures, and before them a one-line
//! per-call estimate of each (a plain timing loop, for a quick look).
//! For comparison (robots.md): Pinocchio computes UR5 FK in about 0.44 us per call from Python
//! (FK + end-effector Jacobian 0.77 us).
//!
//! Results, 2026-12-13, AMD EPYC (2 vCPUs), release profile, criterion medians:
//!
//! | robot | fk (all links) | fk_link (ee) | jacobian (ee) | fk + jacobian | ik (random pose) |
//! |---|---|---|---|---|---|
//! | UR5 + gripper (15 links, 7 dof), `tool0` | 203 ns | 195 ns | 319 ns | 499 ns | 26.7 us |
//! | WAM7 + hand (14 links, 8 dof), `grasp_link` | 196 ns | 192 ns | 336 ns | 532 ns | 76.8 us |

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Matrix6xX};
use rand::Rng;
use skillplan::core::rng;
use skillplan::sim::arm::{
    IkConfig, IkSolver, Robot, fk, fk_link, ik, jacobian, ur5_urdf_path, wam7_urdf_path,
};

fn robots() -> Vec<(Robot, &'static str)> {
    vec![
        (
            Robot::from_urdf_file(ur5_urdf_path(), None).unwrap(),
            "tool0",
        ),
        (
            Robot::from_urdf_file(wam7_urdf_path(), None).unwrap(),
            "grasp_link",
        ),
    ]
}

fn random_q(robot: &Robot, seed: u64, i: u64) -> Vec<f64> {
    let mut r = rng::stream(seed, 0xbe, i, 0);
    robot
        .q_limits()
        .map(|l| l.lower + (l.upper - l.lower) * r.random::<f64>())
        .collect()
}

/// One IK call along a path: the target and the start, giving the joint values.
type Solve<'a> = dyn FnMut(&Isometry3<f64>, &[f64]) -> Vec<f64> + 'a;

/// Mean time of `f` over `n` calls (ns).
fn quick(n: u32, mut f: impl FnMut()) -> f64 {
    let t = Instant::now();
    for _ in 0..n {
        f();
    }
    t.elapsed().as_secs_f64() * 1e9 / n as f64
}

fn kinematics(c: &mut Criterion) {
    for (robot, ee) in robots() {
        let name = robot.name().to_string();
        let link = robot.link(ee).unwrap();
        let q = random_q(&robot, 1, 0);
        let mut out = vec![Isometry3::identity(); robot.num_links()];
        let mut j = Matrix6xX::zeros(robot.dof());
        let t_fk = quick(200_000, || fk(&robot, black_box(&q), &mut out).unwrap());
        let t_j = quick(200_000, || {
            fk(&robot, black_box(&q), &mut out).unwrap();
            jacobian(&robot, black_box(&q), link, &mut j).unwrap();
        });
        println!(
            "{name}: fk (all {} links) {t_fk:.0} ns/call; fk + jacobian({ee}) {t_j:.0} ns/call",
            robot.num_links()
        );
        let mut g = c.benchmark_group(format!("arm_{name}"));
        g.bench_function("fk_all_links", |b| {
            b.iter(|| fk(&robot, black_box(&q), &mut out).unwrap())
        });
        g.bench_function("fk_link_ee", |b| {
            b.iter(|| fk_link(&robot, black_box(&q), link).unwrap())
        });
        g.bench_function("jacobian_ee", |b| {
            b.iter(|| jacobian(&robot, black_box(&q), link, &mut j).unwrap())
        });
        g.bench_function("fk_all_plus_jacobian_ee", |b| {
            b.iter(|| {
                fk(&robot, black_box(&q), &mut out).unwrap();
                jacobian(&robot, black_box(&q), link, &mut j).unwrap()
            })
        });
        // IK: targets from FK of random in-limit configurations, start at mid-range.
        let targets: Vec<_> = (0..64)
            .map(|i| fk_link(&robot, &random_q(&robot, 2, i), link).unwrap())
            .collect();
        let q0 = robot.q_mid();
        let cfg = IkConfig::default();
        let t_ik = quick(64, || {
            for t in &targets {
                black_box(ik(&robot, link, t, &q0, &cfg).unwrap());
            }
        }) / targets.len() as f64;
        println!(
            "{name}: ik({ee}) of a random reachable pose {:.1} us/call",
            t_ik / 1e3
        );
        let mut k = 0;
        g.bench_function("ik_random_reachable_pose", |b| {
            b.iter(|| {
                k = (k + 1) % targets.len();
                ik(&robot, link, &targets[k], &q0, &cfg).unwrap()
            })
        });
        // A path: 100 steps of 1/100 of the way between two random configurations, with
        // the rollouts' settings (no restarts, 0.1 mm).
        let (a, b) = (random_q(&robot, 3, 0), random_q(&robot, 3, 1));
        let path: Vec<_> = (0..100)
            .map(|i| {
                let t = f64::from(i) / 100.0;
                let q: Vec<f64> = a
                    .iter()
                    .zip(&b)
                    .map(|(x, y)| x + 0.1 * t * (y - x))
                    .collect();
                fk_link(&robot, &q, link).unwrap()
            })
            .collect();
        let along = IkConfig {
            restarts: 0,
            max_iterations: 50,
            position_tolerance: 1e-4,
            angle_tolerance: 1e-3,
            ..IkConfig::default()
        };
        let follow = |solve: &mut Solve| {
            let mut q = a.clone();
            for t in &path {
                q = solve(t, &q);
            }
            q
        };
        let mut solver = IkSolver::new(&robot, link, along.clone()).unwrap();
        let by_ik = follow(&mut |t, q| ik(&robot, link, t, q, &along).unwrap().q);
        let by_solver = follow(&mut |t, q| solver.solve(t, q).unwrap().q);
        assert_eq!(by_ik, by_solver, "the solver answers as ik does");
        g.bench_function("ik_path_100_steps", |b| {
            b.iter(|| follow(&mut |t, q| ik(&robot, link, t, q, &along).unwrap().q))
        });
        g.bench_function("ik_solver_path_100_steps", |b| {
            b.iter(|| follow(&mut |t, q| solver.solve(t, q).unwrap().q))
        });
        g.finish();
    }
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
