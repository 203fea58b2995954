//! Arm world benches: a full collision check of one WAM configuration against the assembly
//! workcell (table, link, node; self-collision included) and a 5-second rapier execution of
//! the UR5 (printed once, then measured).

use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Isometry3;
use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::demo::{Workcell, execute};
use skillplan::sim::arm::execute::{ExecuteConfig, Gripper};
use skillplan::sim::arm::{Robot, fk, ur5_urdf_path, wam7_urdf_path};

fn collision(c: &mut Criterion) {
    let robot = Robot::from_urdf_file(wam7_urdf_path(), None).unwrap();
    let collider = RobotCollider::new(&robot).unwrap();
    let cell = Workcell::assembly([0.45, 0.15, 0.3], [0.45, -0.2, 0.0]);
    let scene = cell.static_scene().unwrap();
    let q = [0.3, 0.6, -0.2, 1.2, 0.4, -0.3, 0.5, 0.03];
    let mut poses = vec![Isometry3::identity(); robot.num_links()];
    fk(&robot, &q, &mut poses).unwrap();
    assert!(!collider.in_collision(&poses, &scene));
    c.bench_function("wam collision check, assembly cell (clear)", |b| {
        b.iter(|| collider.in_collision(std::hint::black_box(&poses), &scene))
    });
    c.bench_function("wam fk + collision check, assembly cell", |b| {
        b.iter(|| {
            fk(&robot, std::hint::black_box(&q), &mut poses).unwrap();
            collider.in_collision(&poses, &scene)
        })
    });
    c.bench_function("wam min distance, assembly cell", |b| {
        b.iter(|| collider.min_distance(std::hint::black_box(&poses), &scene))
    });
}

fn rapier(c: &mut Criterion) {
    let robot = Robot::from_urdf_file(ur5_urdf_path(), None).unwrap();
    let cell = Workcell::assembly([0.45, 0.15, 0.0], [0.45, -0.2, 0.0]);
    let dt = 0.01;
    let steps = 500; // 5 s
    let mut q = Vec::with_capacity(steps * robot.dof());
    for i in 0..steps {
        let t = i as f64 * dt;
        q.extend_from_slice(&[
            0.3 * (t * 0.8).sin(),
            -1.2 + 0.2 * t.sin(),
            1.5,
            -1.9,
            -1.57,
            0.0,
            0.0425,
        ]);
    }
    let grip = vec![Gripper::Open; steps];
    let config = ExecuteConfig::default();
    let t0 = Instant::now();
    let report = execute(&robot, &cell, &q, &grip, dt, &config).unwrap();
    println!(
        "rapier 5 s execution (UR5, assembly cell, {} substeps): {:.1} ms, {} contact pairs",
        config.substeps,
        t0.elapsed().as_secs_f64() * 1e3,
        report.contact_count()
    );
    let mut g = c.benchmark_group("rapier");
    g.sample_size(10);
    g.bench_function("ur5 5 s execution, assembly cell", |b| {
        b.iter(|| execute(&robot, &cell, &q, &grip, dt, &config).unwrap())
    });
    g.finish();
}

criterion_group!(benches, collision, rapier);
criterion_main!(benches);
