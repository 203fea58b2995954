//! Needle Master benchmarks: simulator ticks per second, replay of the shared trials, the
//! demonstrator, the random level generator, and planning with `full`: one 2-gate level with
//! 2 blobs (built-in skills), and one 6-gate tissue level (`generate::tissue_level`) with
//! skills from the shared human trials of levels 0-11 (when the shared data is there) and
//! with the built-in ones.
//!
//! `cargo bench --bench needle`; the tick rate is printed by criterion as a throughput
//! (elements = ticks). The replay benchmark prints a skip line when the shared data is
//! absent.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use skillplan::sim::needle::demo::{DemoConfig, demonstrate};
use skillplan::sim::needle::generate::{
    RANDOM_START, RandomLevelConfig, TissueLevelConfig, random_level, tissue_gate_count,
    tissue_level as random_tissue_level,
};
use skillplan::sim::needle::plan::{PlanConfig, plan};
use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::skills::{
    BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, LearnConfig, builtin_demonstrations, learn,
    load_csv_demonstrations, pairs,
};
use skillplan::sim::needle::{Game, Gate, Level, Needle, Surface, Trial, World};

const ROLLOUT_TICKS: u64 = 3000;

/// A 1920x1080 level with a band of normal tissue, a deep-tissue blob and 2 gates.
fn tissue_level() -> Level {
    let (w, h) = (1920.0, 1080.0);
    let mut l = Level::empty(w, h);
    l.gates.push(Gate::new(
        [0.35, 0.5],
        std::f64::consts::FRAC_PI_2,
        2.0,
        w,
        h,
    ));
    l.gates.push(Gate::new([0.7, 0.45], 1.6, 2.0, w, h));
    l.surfaces.push(Surface {
        deep: false,
        vertices_up: vec![
            [480.0, 0.0],
            [480.0, 1080.0],
            [1100.0, 1080.0],
            [1100.0, 0.0],
        ],
    });
    l.surfaces.push(Surface {
        deep: true,
        vertices_up: vec![
            [1500.0, 900.0],
            [1560.0, 960.0],
            [1500.0, 1020.0],
            [1440.0, 960.0],
        ],
    });
    l
}

fn ticks(c: &mut Criterion) {
    let world = World::new(tissue_level());
    let start = Needle {
        x: 960.0,
        y: 700.0,
        w: std::f64::consts::PI,
    };
    let mut g = c.benchmark_group("needle_tick");
    g.throughput(Throughput::Elements(ROLLOUT_TICKS));
    g.bench_function("rollout_3000_ticks", |b| {
        b.iter(|| {
            let mut game = Game::new(black_box(&world), start);
            for k in 0..ROLLOUT_TICKS {
                let rot = 0.03 * ((k as f64) * 0.01).sin();
                game.tick(black_box(-6.0), black_box(rot));
            }
            black_box(game.outcome(ROLLOUT_TICKS as f64 * 20.0))
        })
    });
    g.finish();
}

fn shared_data() -> Option<PathBuf> {
    let root = std::env::var_os("SKILLPLAN_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let dir = root.join("needle-master/human-2015-10-19");
    dir.is_dir().then_some(dir)
}

fn replay_shared(c: &mut Criterion) {
    let Some(dir) = shared_data() else {
        println!(
            "SKIPPED: replay_40_trials: shared Needle Master data not found (set SKILLPLAN_DATA)"
        );
        return;
    };
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    paths.sort();
    let cases: Vec<(World, Trial)> = paths
        .iter()
        .map(|p| {
            let l = Trial::level_of(p).unwrap();
            let level = Level::load(dir.join(format!("environment_{l}.txt"))).unwrap();
            (World::new(level), Trial::load(p).unwrap())
        })
        .collect();
    let rows: usize = cases.iter().map(|(_, t)| t.rows.len()).sum();
    println!("replay: {} trials, {rows} rows", cases.len());
    let mut g = c.benchmark_group("needle_replay");
    g.throughput(Throughput::Elements(cases.len() as u64));
    g.bench_function(format!("all_{}_trials", cases.len()), |b| {
        b.iter(|| {
            for (w, t) in &cases {
                black_box(replay(w, t));
            }
        })
    });
    g.finish();
}

fn demo_and_generate(c: &mut Criterion) {
    let level = random_level(
        &RandomLevelConfig {
            n_obstacles: 2,
            ..Default::default()
        },
        1,
    )
    .unwrap();
    let mut g = c.benchmark_group("needle_demo");
    g.sample_size(20);
    g.bench_function("demonstrate_random_level", |b| {
        b.iter(|| demonstrate(black_box(&level), RANDOM_START, &DemoConfig::default(), 3))
    });
    let cfg = RandomLevelConfig {
        n_obstacles: 2,
        ..Default::default()
    };
    // Outside the closure: criterion calls it once per sample.
    let mut seed = 0;
    g.bench_function("random_level_2_gates_2_blobs", |b| {
        b.iter(|| {
            seed += 1;
            random_level(&cfg, seed).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, ticks, replay_shared, demo_and_generate, plan_level);
criterion_main!(benches);

/// Planning by the full method: the 10 random 2-gate levels with 2 blobs of seeds 0-9, skills
/// learned from the built-in demonstrations, and the first five 6-gate tissue levels from
/// seed 0, with the human and the built-in skills. One iteration plans every level of its set
/// (criterion's throughput is levels per second; the time per level is the iteration's over
/// the count); each level's time and outcome is printed first, and the samples rolled out per
/// second.
fn plan_level(c: &mut Criterion) {
    let data = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0)
        .expect("demonstrations");
    let lib = learn(&pairs(&data), &LearnConfig::default()).expect("skills");
    let cfg = RandomLevelConfig {
        n_obstacles: 2,
        ..RandomLevelConfig::default()
    };
    let two: Vec<(u64, World)> = (0..10)
        .map(|s| (s, World::new(random_level(&cfg, s).expect("level"))))
        .collect();
    // Rollouts per plan: accepted samples, rejected ones and the final mean of every action.
    let pc = PlanConfig::default();
    let t0 = std::time::Instant::now();
    let mut rollouts = 0;
    for (seed, w) in &two {
        for a in &plan_seeded(w, &lib, *seed).actions {
            rollouts += a.costs.len() * pc.cem.n_samples + a.rejected.values().sum::<usize>() + 1;
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "plan_level: {rollouts} rollouts for 10 levels in {secs:.2} s: {:.0} samples rolled out per second",
        rollouts as f64 / secs
    );
    let mut g = c.benchmark_group("needle_plan");
    g.sample_size(10);
    bench_set(&mut g, "full_2_gates_2_blobs_10_levels", &lib, &two);
    // Six-gate tissue levels: the first seeds from 0 whose level has 6 gates.
    let tissue_cfg = TissueLevelConfig::default();
    let six: Vec<(u64, World)> = (0..)
        .filter(|&s| tissue_gate_count(&tissue_cfg, s) == 6)
        .take(5)
        .map(|s| {
            let level = random_tissue_level(&tissue_cfg, s).expect("level");
            (s, World::new(level))
        })
        .collect();
    // The human skills are what the tissue experiment plans with (the built-in
    // demonstrations never meet pink tissue).
    match shared_data() {
        Some(dir) => {
            let data = load_csv_demonstrations(&dir, |l| l <= 11).expect("shared trials");
            let human = learn(&pairs(&data), &LearnConfig::default()).expect("skills");
            bench_set(
                &mut g,
                "full_6_gate_tissue_5_levels_human_skills",
                &human,
                &six,
            );
        }
        None => println!(
            "SKIPPED: full_6_gate_tissue_5_levels_human_skills: shared Needle Master data not found \
             (set SKILLPLAN_DATA)"
        ),
    }
    bench_set(
        &mut g,
        "full_6_gate_tissue_5_levels_builtin_skills",
        &lib,
        &six,
    );
    g.finish();
}

/// `full` with the default settings on `w` from the random start, plan seed `seed`.
fn plan_seeded(
    w: &World,
    lib: &skillplan::core::skill::SkillLibrary,
    seed: u64,
) -> skillplan::sim::needle::plan::PlanResult {
    let cfg = PlanConfig {
        seed,
        ..PlanConfig::default()
    };
    plan(w, RANDOM_START, lib, &cfg).expect("plan")
}

/// Prints each level's outcome and time, then benches planning the whole set (throughput:
/// levels per second).
fn bench_set(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    lib: &skillplan::core::skill::SkillLibrary,
    set: &[(u64, World)],
) {
    for (seed, w) in set {
        let t0 = std::time::Instant::now();
        let r = plan_seeded(w, lib, *seed);
        println!(
            "{name}: seed {seed}: {} of {} gates cleared in {:.3} s ({} plans of the level)",
            r.outcome.gates_cleared,
            w.level.gates.len(),
            t0.elapsed().as_secs_f64(),
            r.attempts
        );
    }
    g.throughput(Throughput::Elements(set.len() as u64));
    g.bench_function(name, |b| {
        b.iter(|| {
            for (seed, w) in set {
                black_box(plan_seeded(w, lib, *seed));
            }
        })
    });
}
