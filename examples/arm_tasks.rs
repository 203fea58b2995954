//! Trials of the shipped arm tasks from their spec files: four scripted demonstrations
//! (seed 11) recorded as a user would, skills learned from them, then each trial planned
//! skill by skill on a novel seeded scene and run in rapier, the next skill planned from
//! what the physics shows.
//!
//! ```text
//! cargo run --release --example arm_tasks -- [assembly|workshop|both] [TRIALS] [FIRST_SEED] [OPTIONS]
//! ```
//! Options: `--beta B` (goal weight; 0 plans without the goal term), `--samples N`
//! (accepted samples per CEM iteration; default 60), `--no-effects`
//! (declared effects do not reject samples), `--broad` (the broad start instead of the
//! learned one), `--retries N`, `--open-loop`. Defaults: both tasks, 10 trials from seed
//! 1000, the paper's settings.
//!
//! ```text
//! cargo run --release --example arm_tasks -- ablations [TRIALS] [FIRST_SEED]
//! ```
//! The README's ablation table: both tasks with the learned start, then without the goal
//! term (beta = 0), without the declared effects, without both, with 30 samples a CEM
//! iteration rather than 60, and with the broad start (defaults: 20 trials from seed 1000).

use skillplan::core::skill::SkillLibrary;
use skillplan::sim::arm::collision::RobotCollider;
use skillplan::sim::arm::demo::{Task, recordings};
use skillplan::sim::arm::world::run::{RunConfig, TrialRun, run_trial};
use skillplan::sim::arm::world::{LearnedStarts, SearchStart, TaskModel, learn, learn_starts};

type Error = Box<dyn std::error::Error>;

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

/// A task learned from its demonstrations.
struct Learned {
    model: TaskModel,
    collider: RobotCollider,
    library: SkillLibrary,
    starts: LearnedStarts,
}

fn learned(task: Task) -> Result<Learned, Error> {
    let model = task.model()?;
    let recs = recordings(task, &model, 4, 11)?;
    Ok(Learned {
        collider: RobotCollider::new(model.robot())?,
        library: learn(&model, &recs, &Default::default())?,
        starts: learn_starts(&model, &recs, 3)?,
        model,
    })
}

/// Runs `trials` trials from seed `first`; prints each unless `quiet`. Returns them.
fn trials(
    l: &Learned,
    cfg: &RunConfig,
    trials: u64,
    first: u64,
    quiet: bool,
) -> Result<Vec<TrialRun>, Error> {
    let mut out = Vec::new();
    for seed in first..first + trials {
        let objects = l.model.random_scene(seed)?;
        let t = run_trial(&l.model, &l.collider, &l.library, &l.starts, objects, cfg)?;
        if !quiet {
            println!(
                "  seed {seed}: {} skills done {}/{} plan {:.2} s contacts {} knocked {} {}",
                if t.success { "ok  " } else { "FAIL" },
                t.skills_done(),
                l.model.spec().task.chain.len(),
                t.planning_time.as_secs_f64(),
                t.collisions,
                t.knocked_over,
                t.failure.clone().unwrap_or_default()
            );
        }
        out.push(t);
    }
    Ok(out)
}

/// `ok/n (median / 90th percentile planning time per skill)`.
fn summary(runs: &[TrialRun]) -> String {
    let ok = runs.iter().filter(|t| t.success).count();
    let times: Vec<f64> = runs
        .iter()
        .flat_map(|t| t.skills.iter().map(|s| s.planning_time.as_secs_f64()))
        .collect();
    format!(
        "{ok}/{} ({:.2} / {:.2} s)",
        runs.len(),
        median(times.clone()),
        percentile(times, 0.9)
    )
}

fn ablations(n: u64, first: u64) -> Result<(), Error> {
    let default = RunConfig::default().plan.cem.n_samples;
    // (name, beta, declared effects, start, accepted samples per iteration)
    let variants: [(&str, f64, bool, SearchStart, usize); 6] = [
        (
            "learned start (full)",
            1.0,
            true,
            SearchStart::Learned,
            default,
        ),
        (
            "learned, beta = 0",
            0.0,
            true,
            SearchStart::Learned,
            default,
        ),
        (
            "learned, declared effects off",
            1.0,
            false,
            SearchStart::Learned,
            default,
        ),
        (
            "learned, beta = 0 and effects off",
            0.0,
            false,
            SearchStart::Learned,
            default,
        ),
        ("learned, 30 samples", 1.0, true, SearchStart::Learned, 30),
        (
            "broad start (0.15 m, 0.5 rad)",
            1.0,
            true,
            SearchStart::BROAD,
            default,
        ),
    ];
    let mut rows: Vec<Vec<String>> = vec![Vec::new(); variants.len()];
    for task in Task::ALL {
        let l = learned(task)?;
        for (row, (name, beta, effects, start, samples)) in rows.iter_mut().zip(variants) {
            let mut cfg = RunConfig::default();
            cfg.plan.cem.n_samples = samples;
            cfg.plan.cem.beta = beta;
            cfg.plan.effects = effects;
            cfg.plan.start = start;
            let s = summary(&trials(&l, &cfg, n, first, true)?);
            eprintln!("{}: {name}: {s}", task.name());
            row.push(s);
        }
    }
    println!("seeds {first}-{}, retries 0", first + n - 1);
    println!("| configuration | assembly | workshop |");
    println!("|---|---|---|");
    for ((name, ..), row) in variants.iter().zip(rows) {
        println!("| {name} | {} |", row.join(" | "));
    }
    Ok(())
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (flags, pos): (Vec<&String>, Vec<&String>) = {
        let mut flags = Vec::new();
        let mut pos = Vec::new();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            if a == "--beta" || a == "--retries" || a == "--samples" {
                flags.push(a);
                flags.push(it.next().ok_or(format!("{a} needs a value"))?);
            } else if a.starts_with("--") {
                flags.push(a);
            } else {
                pos.push(a);
            }
        }
        (flags, pos)
    };
    let which = pos.first().map_or("both", |s| s.as_str());
    let n: u64 = pos
        .get(1)
        .map_or(Ok(if which == "ablations" { 20 } else { 10 }), |s| {
            s.parse()
        })?;
    let first: u64 = pos.get(2).map_or(Ok(1000), |s| s.parse())?;
    if which == "ablations" {
        return ablations(n, first);
    }
    let mut cfg = RunConfig::default();
    let mut i = 0;
    while i < flags.len() {
        match flags[i].as_str() {
            "--beta" => {
                i += 1;
                cfg.plan.cem.beta = flags[i].parse()?;
            }
            "--retries" => {
                i += 1;
                cfg.retries = flags[i].parse()?;
            }
            "--samples" => {
                i += 1;
                cfg.plan.cem.n_samples = flags[i].parse()?;
            }
            "--no-effects" => cfg.plan.effects = false,
            "--broad" => cfg.plan.start = SearchStart::BROAD,
            "--open-loop" => cfg.closed_loop = false,
            other => return Err(format!("unknown option {other}").into()),
        }
        i += 1;
    }
    let tasks = match which {
        "both" => Task::ALL.to_vec(),
        name => vec![Task::from_name(name)?],
    };
    for task in tasks {
        println!("{}:", task.name());
        let runs = trials(&learned(task)?, &cfg, n, first, false)?;
        println!("{}: {}", task.name(), summary(&runs));
    }
    Ok(())
}
