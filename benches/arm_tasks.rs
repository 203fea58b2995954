//! Planning time of the shipped arm tasks from their spec files, per skill and per whole
//! trial, with the planner that meets the success targets (the defaults: 60 samples, 8
//! iterations per skill, the learned start) on the novel placements of seeds 1000.. (skills
//! from 4 scripted demonstrations, seed 11, recorded as a user would, as the CLI learns
//! them).
//!
//! `cargo bench --bench arm_tasks [-- TRIALS] [--samples N]` (default 20 trials per task,
//! the planner's 60 accepted samples per CEM iteration) prints, per
//! skill, the median, 90th percentile and largest planning time (every attempt of the
//! skill, fallbacks included) and the rollouts per second (accepted and rejected samples,
//! each an IK-per-step trajectory with collision checks); per task the median planning
//! time of a whole trial and the trials that succeeded. Planning only: the rapier steps
//! between skills are not timed.
//!
//! Results: see the README's benchmark table.

use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::demo::{Task, recordings};
use skillplan::sim::arm::world::run::{RunConfig, run_trial};
use skillplan::sim::arm::world::{learn, learn_starts};

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `cargo bench` passes `--bench`; the first plain number is the trial count.
    let (mut trials, mut samples): (Option<u64>, Option<usize>) = (None, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--samples" {
            let n = args.next().and_then(|v| v.parse().ok());
            samples = Some(n.ok_or("--samples needs a count")?);
        } else if trials.is_none() {
            trials = a.parse().ok();
        }
    }
    let trials = trials.unwrap_or(20);
    for task in [Task::Workshop, Task::Assembly] {
        let model = task.model()?;
        let collider = RobotCollider::new(model.robot())?;
        let recs = recordings(task, &model, 4, 11)?;
        let lib = learn(&model, &recs, &Default::default())?;
        let starts = learn_starts(&model, &recs, 3)?;
        let mut cfg = RunConfig::default();
        if let Some(n) = samples {
            cfg.plan.cem.n_samples = n;
        }
        let per_iter = cfg.plan.cem.n_samples;
        let skills = &model.spec().task.chain;
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); skills.len()];
        let mut rollouts = vec![0usize; skills.len()];
        let mut task_times = Vec::new();
        let mut ok = 0;
        for seed in 1000..1000 + trials {
            let objects = model.random_scene(seed)?;
            let run = run_trial(&model, &collider, &lib, &starts, objects, &cfg)?;
            ok += usize::from(run.success);
            task_times.push(run.planning_time.as_secs_f64());
            for (k, s) in run.skills.iter().enumerate() {
                times[k].push(s.planning_time.as_secs_f64());
                rollouts[k] += s.costs.len() * per_iter + s.rejected.values().sum::<usize>();
            }
        }
        println!(
            "{}: {trials} trials, {per_iter} samples an iteration, {ok} succeeded; whole trial planning median {:.3} s, 90% {:.3} s",
            task.name(),
            quantile(&mut task_times.clone(), 0.5),
            quantile(&mut task_times, 0.9)
        );
        for (k, skill) in skills.iter().enumerate() {
            let t = &mut times[k];
            if t.is_empty() {
                continue;
            }
            let total: f64 = t.iter().sum();
            println!(
                "  {:<10} planned {:>3}x: median {:.3} s, 90% {:.3} s, max {:.3} s; {:.0} rollouts/s",
                skill,
                t.len(),
                quantile(t, 0.5),
                quantile(t, 0.9),
                quantile(t, 1.0),
                rollouts[k] as f64 / total
            );
        }
    }
    Ok(())
}
