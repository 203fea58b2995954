//! Runs trials of the arm tasks: demonstrations, learning, then each skill planned from the
//! end of the previous one in novel seeded placements, the whole trajectory run in rapier.
//!
//! ```text
//! cargo run --release --example arm_tasks -- [TRIALS] [FIRST_SEED] [DEMOS] [workshop|assembly|both] [BETA] [RETRIES] [learned|hint|broad] [effects|no-effects]
//! ```
//! Defaults: 10 trials, seeds 1000.., 4 demonstrations (seed 11), both tasks, goal weight 1
//! (0 plans without the goal term), no retries, the learned start, declared effects on.
//!
//! ```text
//! cargo run --release --example arm_tasks -- ablations [TRIALS] [FIRST_SEED]
//! ```
//! The README's ablation table: both tasks with the learned start, then without the goal
//! term (beta = 0), without the declared effects, without both, with the broad start and
//! with the hand-computed hint start (defaults: 20 trials from seed 1000).

use std::time::Duration;

use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::plan::{SearchStart, TaskConfig, TaskRun, run_task};
use skillplan::sim::arm::skills::{DemoConfig, LearnConfig, Task, demonstrations, learn};

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

/// One configuration of the ablation table: its name, the goal weight, effects, start.
type Variant = (&'static str, f64, bool, &'static str);

fn ablations(trials: u64, first: u64) -> Result<(), Box<dyn std::error::Error>> {
    let variants: [Variant; 6] = [
        ("learned start (full)", 1.0, true, "learned"),
        ("learned, beta = 0", 0.0, true, "learned"),
        ("learned, declared effects off", 1.0, false, "learned"),
        ("learned, beta = 0 and effects off", 0.0, false, "learned"),
        ("broad start (0.15 m, 0.5 rad)", 1.0, true, "broad"),
        ("hint start (hand geometry)", 1.0, true, "hint"),
    ];
    let mut rows: Vec<(String, Vec<String>)> = variants
        .iter()
        .map(|v| (v.0.to_string(), Vec::new()))
        .collect();
    for task in [Task::Assembly, Task::Workshop] {
        let robot = task.robot()?;
        let collider = RobotCollider::new(&robot)?;
        let demos = demonstrations(task, &robot, 4, 11, &DemoConfig::default())?;
        let lib = learn(&demos, &LearnConfig::default())?;
        let learned = SearchStart::learned_from(task, &demos, LearnConfig::default().min_len)?;
        for (row, (name, beta, effects, start)) in rows.iter_mut().zip(&variants) {
            let mut cfg = TaskConfig::from_demos(&demos, &LearnConfig::default())?;
            cfg.plan.cem.beta = *beta;
            cfg.plan.effects = *effects;
            cfg.plan.start = match *start {
                "learned" => learned.clone(),
                "broad" => SearchStart::Broad {
                    position: 0.15,
                    angle: 0.5,
                },
                _ => SearchStart::Hint,
            };
            let mut ok = 0;
            let mut per_skill = Vec::new();
            for seed in first..first + trials {
                let cell = task.random_cell(seed)?;
                let run = run_task(task, &robot, &collider, &cell, &lib, &cfg)?;
                ok += usize::from(run.success);
                per_skill.extend(run.skills.iter().map(|s| s.planning_time.as_secs_f64()));
            }
            eprintln!("{task:?} / {name}: {ok}/{trials}");
            row.1.push(format!(
                "{ok}/{trials} ({:.2} / {:.2} s)",
                median(per_skill.clone()),
                percentile(per_skill, 0.9)
            ));
        }
    }
    println!(
        "| seeds {first}-{} | assembly | workshop |\n|---|---|---|",
        first + trials - 1
    );
    for (name, cells) in rows {
        println!("| {name} | {} |", cells.join(" | "));
    }
    println!("(successes; median / 90th percentile planning time per skill)");
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("ablations") {
        let trials = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(20);
        let first = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(1000);
        return ablations(trials, first);
    }
    let trials: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(10);
    let first: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1000);
    let n_demos: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(4);
    let which = args.get(4).map(String::as_str).unwrap_or("both");
    // Goal weight: 1 plans each skill with the next skill's model as goal, 0 without.
    let beta: f64 = args.get(5).map(|s| s.parse()).transpose()?.unwrap_or(1.0);
    // Re-plans of a skill whose plan does not do its job.
    let retries: usize = args.get(6).map(|s| s.parse()).transpose()?.unwrap_or(0);
    // Where each skill's search starts.
    let start = args.get(7).map(String::as_str).unwrap_or("learned");
    // Whether samples that miss a skill's declared effects are rejected.
    let effects = args.get(8).map(String::as_str) != Some("no-effects");
    let tasks: Vec<Task> = match which {
        "workshop" => vec![Task::Workshop],
        "assembly" => vec![Task::Assembly],
        _ => vec![Task::Workshop, Task::Assembly],
    };
    for task in tasks {
        let robot = task.robot()?;
        let collider = RobotCollider::new(&robot)?;
        let demos = demonstrations(task, &robot, n_demos, 11, &DemoConfig::default())?;
        let lib = learn(&demos, &LearnConfig::default())?;
        let mut cfg = TaskConfig::from_demos(&demos, &LearnConfig::default())?;
        cfg.plan.cem.beta = beta;
        cfg.retries = retries;
        cfg.plan.start = match start {
            "learned" => SearchStart::learned_from(task, &demos, LearnConfig::default().min_len)?,
            "broad" => SearchStart::Broad {
                position: 0.15,
                angle: 0.5,
            },
            _ => SearchStart::Hint,
        };
        if let (Ok(_), SearchStart::Learned(l)) = (std::env::var("SHOW_STARTS"), &cfg.plan.start) {
            for s in &l.1.skills {
                println!("{s:?}");
            }
        }
        cfg.plan.effects = effects;
        println!(
            "== {task:?}: {n_demos} demonstrations, seeds {first}..{}, {start} start, effects {}",
            first + trials,
            if effects { "on" } else { "off" }
        );
        let mut runs: Vec<TaskRun> = Vec::new();
        for seed in first..first + trials {
            let cell = task.random_cell(seed)?;
            let run = run_task(task, &robot, &collider, &cell, &lib, &cfg)?;
            let skills: Vec<String> = run
                .skills
                .iter()
                .map(|s| {
                    format!(
                        "{}:{}{}",
                        s.skill.name(),
                        if s.success { "ok" } else { "FAIL" },
                        match (s.position_error, s.angle_error) {
                            (Some(p), Some(a)) => format!("({:.1}mm,{:.3}rad)", 1e3 * p, a),
                            _ => s
                                .failure
                                .as_deref()
                                .map(|f| format!("({f})"))
                                .unwrap_or_default(),
                        }
                    )
                })
                .collect();
            println!(
                "seed {seed}: {} in {:.2?}; collisions {}, knocked over {}; {}",
                if run.success { "SUCCESS" } else { "failure" },
                run.planning_time,
                run.collisions,
                run.knocked_over,
                skills.join(" ")
            );
            if !run.success {
                if let Some(r) = &run.report {
                    println!(
                        "    rapier: mated {:?}, grasped {:?}, contacts {:?}, replica gap {:.1} mm",
                        r.mated,
                        r.grasped,
                        r.contacts,
                        1e3 * run.replica_gap.unwrap_or(f64::NAN)
                    );
                    if std::env::var("VERBOSE").is_ok() {
                        println!(
                            "    rapier poses {:?}\n    replica {:?}",
                            r.final_poses, run.end.world.objects
                        );
                    }
                }
                if let Some(s) = run.skills.last() {
                    println!(
                        "    last skill rejected {:?}, costs {:?}",
                        s.rejected, s.costs
                    );
                }
            }
            runs.push(run);
        }
        let n = runs.len() as f64;
        println!("-- {task:?} summary over {} trials", runs.len());
        for (k, skill) in task.skills().iter().enumerate() {
            let done: Vec<_> = runs.iter().filter_map(|r| r.skills.get(k)).collect();
            let ok = done.iter().filter(|s| s.success).count();
            let ms = |f: &dyn Fn(&&skillplan::sim::arm::plan::SkillOutcome) -> Option<f64>| {
                median(done.iter().filter_map(f).collect())
            };
            println!(
                "{:<10} attempted {:>3}, succeeded {:>3} ({:>5.1}% of trials); median pos err {:>6.1} mm, angle err {:.3} rad, planning {:.2} s",
                skill.name(),
                done.len(),
                ok,
                100.0 * ok as f64 / n,
                1e3 * ms(&|s| s.position_error),
                ms(&|s| s.angle_error),
                ms(&|s| Some(s.planning_time.as_secs_f64())),
            );
        }
        let succ = runs.iter().filter(|r| r.success).count();
        let t: Vec<f64> = runs.iter().map(|r| r.planning_time.as_secs_f64()).collect();
        let total: Duration = runs.iter().map(|r| r.planning_time).sum();
        println!(
            "TASK {task:?}: {succ}/{} succeeded ({:.0}%), collisions in {} trials, knocked over in {}; median planning {:.2} s per task (total {:.1?})",
            runs.len(),
            100.0 * succ as f64 / n,
            runs.iter().filter(|r| r.collisions > 0).count(),
            runs.iter().filter(|r| r.knocked_over).count(),
            median(t),
            total
        );
    }
    Ok(())
}
