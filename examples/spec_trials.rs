//! Trials of a task from its spec: learned from demonstrations, each skill planned and run
//! in rapier, the next planned from the physics.
//!
//! ```text
//! cargo run --release --example spec_trials -- [assembly|workshop] [TRIALS] [FIRST_SEED] [RETRIES] [closed|open]
//! ```

use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::skills::{DemoConfig, Task, demonstrations};
use skillplan::sim::arm::spec::TaskSpec;
use skillplan::sim::arm::world::run::{RunConfig, run_trial};
use skillplan::sim::arm::world::{Recording, TaskModel, learn, learn_starts};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("assembly", String::as_str);
    let trials: u64 = args.get(1).map_or(Ok(10), |s| s.parse())?;
    let first: u64 = args.get(2).map_or(Ok(1000), |s| s.parse())?;
    let retries: usize = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let closed = args.get(4).is_none_or(|s| s != "open");
    let task = Task::from_name(name).ok_or("task: assembly or workshop")?;
    let model = TaskModel::new(TaskSpec::builtin(name)?)?;
    let collider = RobotCollider::new(model.robot())?;
    let demos = demonstrations(task, model.robot(), 4, 11, &DemoConfig::default())?;
    let recs = demos
        .iter()
        .map(|d| Recording::from_demonstration(&model, d))
        .collect::<Result<Vec<_>, _>>()?;
    let lib = learn(&model, &recs, &Default::default())?;
    let starts = learn_starts(&model, &recs, 3)?;
    let cfg = RunConfig {
        retries,
        closed_loop: closed,
        ..RunConfig::default()
    };
    let mut ok = 0;
    let mut times = Vec::new();
    for seed in first..first + trials {
        let objects = model.random_scene(seed)?;
        let t = run_trial(&model, &collider, &lib, &starts, objects, &cfg)?;
        ok += t.success as usize;
        times.extend(t.skills.iter().map(|s| s.planning_time.as_secs_f64()));
        println!(
            "seed {seed}: {} skills done {}/{} plan {:.2} s contacts {} knocked {} {}",
            if t.success { "ok  " } else { "FAIL" },
            t.skills_done(),
            model.spec().task.chain.len(),
            t.planning_time.as_secs_f64(),
            t.collisions,
            t.knocked_over,
            t.failure.unwrap_or_default()
        );
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{name}: {ok}/{trials}; per-skill planning median {:.2} s",
        times.get(times.len() / 2).copied().unwrap_or(f64::NAN)
    );
    Ok(())
}
