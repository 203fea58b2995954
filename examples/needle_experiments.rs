//! The Needle Master experiments behind the README's tables.
//!
//! `cargo run --release --example needle_experiments -- random 100` plans 100 random 2-gate
//! levels with 2 deep-tissue blobs with every method, with skills learned from the shared
//! human trials (levels 0-11) and from the built-in scripted demonstrations, and prints the
//! rates with 95% Wilson intervals. `... -- lolo` plans each real level 0-12 with skills
//! learned from the other levels' trials only. Both read the shared data from
//! `$SKILLPLAN_DATA` (default `../shared/data`). `... -- demo-seeds 16` plays the two
//! 10-level sets of the tests with skills from the built-in demonstrations of seeds 0-15.
//! `... -- filter 100` says how often the old demonstrator filter and the placement rule
//! accept a draw. `... -- deltas 100 7000` plans the 2-gate 2-blob levels of seeds
//! 7000-7099 with `full` and skills learned without and with the delta features (both
//! skill sources), and the real levels leave-one-level-out.

use std::path::PathBuf;
use std::time::Instant;

use skillplan::core::skill::SkillLibrary;
use skillplan::sim::needle::generate::{RandomLevelConfig, random_level, random_start};
use skillplan::sim::needle::plan::{Method, PlanConfig, plan};
use skillplan::sim::needle::skills::{
    BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, LearnConfig, builtin_demonstrations, learn,
    load_csv_demonstrations, pairs,
};
use skillplan::sim::needle::{Level, Needle, Trial, World};

/// How often the old demonstrator filter accepts a draw that passes the geometric rules
/// (off screen, overlaps), and how often the placement rule (no blob on a gate's approach)
/// does, over the first attempt of seeds `0..n` of the 2-gate, 2-blob distribution.
fn filter(n: u64) {
    use skillplan::sim::needle::generate::{checked_draw, demonstrator_solves};
    let old = RandomLevelConfig {
        n_obstacles: 2,
        solvable_by_demo: true,
        ..RandomLevelConfig::default()
    };
    let new = RandomLevelConfig {
        solvable_by_demo: false,
        ..old.clone()
    };
    let (mut valid, mut solved, mut placed) = (0, 0, 0);
    for seed in 0..n {
        for attempt in 0..old.max_attempts {
            if let Some(level) = checked_draw(&old, seed, attempt) {
                valid += 1;
                let start = random_start(level.width, level.height);
                solved += usize::from(demonstrator_solves(&level, start, seed));
                placed += usize::from(checked_draw(&new, seed, attempt).is_some());
                break;
            }
        }
    }
    println!(
        "of {valid} draws that pass the geometric rules (first per seed, seeds 0-{}): the \
         demonstrator solves {solved} ({:.1}%), the placement rule keeps {placed} ({:.1}%)",
        n - 1,
        100.0 * solved as f64 / valid as f64,
        100.0 * placed as f64 / valid as f64
    );
}

/// Plans `world` from the random start with `cfg` under plan seed `seed`: the result and
/// the seconds it took.
fn plan_seeded(
    world: &World,
    lib: &SkillLibrary,
    cfg: &PlanConfig,
    seed: u64,
) -> (skillplan::sim::needle::plan::PlanResult, f64) {
    let t0 = Instant::now();
    let cfg = PlanConfig {
        seed,
        ..cfg.clone()
    };
    let r = plan(world, random_start(1920.0, 1080.0), lib, &cfg).expect("plan");
    (r, t0.elapsed().as_secs_f64())
}

/// With `$SKILLPLAN_SAVE` set to a folder, writes a failed plan's level and trial there
/// (`NAME.txt`, `NAME.csv`) for a look with `skillplan needle show`.
fn save_failure(level: &Level, trial: &Trial, name: &str) {
    if let Some(dir) = std::env::var_os("SKILLPLAN_SAVE") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).expect("the SKILLPLAN_SAVE folder");
        level
            .save(dir.join(format!("{name}.txt")))
            .expect("level file");
        trial
            .save(dir.join(format!("{name}.csv")))
            .expect("trial file");
    }
}

fn data_dir() -> PathBuf {
    let root = std::env::var_os("SKILLPLAN_DATA")
        .map_or_else(|| PathBuf::from("../shared/data"), PathBuf::from);
    root.join("needle-master/human-2015-10-19")
}

/// Skills from the human trials of levels 0-11, the source of every experiment here.
fn human_skills() -> SkillLibrary {
    learn_from(&load_csv_demonstrations(&data_dir(), |l| l <= 11).expect("shared data"))
}

/// Skills from the built-in demonstrations of seed 0.
fn builtin_skills() -> SkillLibrary {
    learn_from(
        &builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0)
            .expect("demonstrations"),
    )
}

fn learn_from(data: &[(Level, Vec<Trial>)]) -> SkillLibrary {
    learn_with(data, false)
}

fn learn_with(data: &[(Level, Vec<Trial>)], deltas: bool) -> SkillLibrary {
    let cfg = LearnConfig {
        deltas,
        ..LearnConfig::default()
    };
    learn(&pairs(data), &cfg).expect("learning")
}

/// Wilson score interval for `k` successes in `n` trials, 95%.
fn wilson(k: usize, n: usize) -> (f64, f64) {
    let (k, n, z) = (k as f64, n as f64, 1.959_963_984_540_054);
    let p = k / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    (centre - half, centre + half)
}

fn rate(k: usize, n: usize) -> String {
    let (lo, hi) = wilson(k, n);
    format!(
        "{:5.1}% [{:4.1}, {:5.1}]",
        100.0 * k as f64 / n as f64,
        100.0 * lo,
        100.0 * hi
    )
}

/// What one method did on a set of random 2-gate levels.
#[derive(Default)]
struct Totals {
    cleared: usize,
    broken: usize,
    finished: usize,
    deep: usize,
    score: f64,
}

/// Plans the random levels of `seeds` (plan seed = level seed) with `n_obstacles` blobs,
/// `method` with the rest of `base`.
fn totals(
    lib: &SkillLibrary,
    method: Method,
    base: &PlanConfig,
    n_obstacles: usize,
    seeds: std::ops::Range<u64>,
) -> Totals {
    let mut t = Totals::default();
    for seed in seeds {
        let cfg = RandomLevelConfig {
            n_obstacles,
            ..RandomLevelConfig::default()
        };
        let world = World::new(random_level(&cfg, seed).expect("level"));
        let cfg = PlanConfig {
            method,
            ..base.clone()
        };
        let (r, _) = plan_seeded(&world, lib, &cfg, seed);
        t.cleared += r.outcome.gates_cleared;
        t.broken += r.outcome.gates_broken;
        t.finished += usize::from(r.outcome.finished);
        t.deep += usize::from(r.outcome.deep_tissue);
        t.score += r.outcome.score;
    }
    t
}

/// The 10-level sets (level seeds 0-9, with and without blobs) with skills learned from
/// the built-in demonstrations of each seed in `0..n`: how much the table depends on the
/// draw of demonstrations.
fn demo_seeds(n: u64, base: &PlanConfig) {
    println!(
        "gates cleared of 20 on level seeds 0-9, skills from the built-in demonstrations \
         ({BUILTIN_LEVELS} levels x {BUILTIN_TRIALS_PER_LEVEL}) of each seed"
    );
    println!(
        "{:>4} | {:>12} {:>8} | {:>12} {:>8}",
        "seed", "0 blobs full", "no-goals", "2 blobs full", "no-goals"
    );
    let (mut met, mut beat) = (0, 0);
    for seed in 0..n {
        let data = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, seed)
            .expect("demonstrations");
        let lib = learn_from(&data);
        let mut row = format!("{seed:>4} |");
        for n_obstacles in [0, 2] {
            let full = totals(&lib, Method::Full, base, n_obstacles, 0..10);
            let no_goals = totals(&lib, Method::NoGoals, base, n_obstacles, 0..10);
            met += usize::from(
                full.cleared >= 19 && full.broken <= 1 && full.finished == 10 && full.deep == 0,
            );
            beat += usize::from(full.cleared > no_goals.cleared);
            row += &format!(" {:>12} {:>8} |", full.cleared, no_goals.cleared);
        }
        println!("{}", row.trim_end_matches(" |"));
    }
    println!(
        "full met the targets (>= 19 cleared, <= 1 broken, 10 finished, no deep tissue) on \
         {met} of {} sets and cleared more gates than no-goals on {beat}",
        2 * n
    );
}

fn random(n: usize, base: &PlanConfig) {
    let sources: Vec<(&str, SkillLibrary)> = vec![
        ("human trials, levels 0-11", human_skills()),
        ("scripted demonstrator", builtin_skills()),
    ];
    println!(
        "{n} random 2-gate levels with 2 deep-tissue blobs (level seeds 0..{n}); 95% Wilson intervals"
    );
    for (what, lib) in &sources {
        println!("\nskills from {what}:");
        println!(
            "{:<9} {:>24} {:>24} {:>24} {:>6} {:>9} {:>8}",
            "method",
            "gates cleared",
            "gates broken",
            "levels finished",
            "deep",
            "score",
            "s/level"
        );
        for method in [Method::Full, Method::NoGoals, Method::Naive] {
            let t0 = Instant::now();
            let t = totals(lib, method, base, 2, 0..n as u64);
            let secs = t0.elapsed().as_secs_f64() / n as f64;
            println!(
                "{:<9} {:>24} {:>24} {:>24} {:>6} {:>9.1} {:>8.3}",
                method.name(),
                rate(t.cleared, 2 * n),
                rate(t.broken, 2 * n),
                rate(t.finished, n),
                t.deep,
                t.score / n as f64,
                secs
            );
        }
    }
}

/// `full` with and without the delta features: random 2-gate 2-blob levels of seeds
/// `first..first + n` with both skill sources, and the real levels leave-one-level-out.
fn deltas(n: u64, first: u64, base: &PlanConfig) {
    let human = load_csv_demonstrations(&data_dir(), |l| l <= 11).expect("shared data");
    let builtin = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0)
        .expect("demonstrations");
    println!(
        "full on {n} random 2-gate levels with 2 blobs (seeds {first}-{}), {} gates",
        first + n - 1,
        2 * n
    );
    println!(
        "{:<24} {:<7} {:>8} {:>7} {:>9} {:>5} {:>8}",
        "skills", "deltas", "cleared", "broken", "finished", "deep", "s/level"
    );
    for (what, data) in [
        ("human, levels 0-11", &human),
        ("scripted demonstrator", &builtin),
    ] {
        for d in [false, true] {
            let lib = learn_with(data, d);
            let t0 = Instant::now();
            let t = totals(&lib, Method::Full, base, 2, first..first + n);
            println!(
                "{:<24} {:<7} {:>8} {:>7} {:>9} {:>5} {:>8.3}",
                what,
                if d { "with" } else { "without" },
                t.cleared,
                t.broken,
                t.finished,
                t.deep,
                t0.elapsed().as_secs_f64() / n as f64
            );
        }
    }
    let all = load_csv_demonstrations(&data_dir(), |_| true).expect("shared data");
    let n_gates: usize = all.iter().map(|(l, _)| l.gates.len()).sum();
    println!(
        "\nreal levels 0-{} leave-one-level-out ({n_gates} gates)",
        all.len() - 1
    );
    for d in [false, true] {
        let (mut cleared, mut finished, mut deep) = (0, 0, 0);
        for (i, (level, trials)) in all.iter().enumerate() {
            let others: Vec<(Level, Vec<Trial>)> = all
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, x)| x.clone())
                .collect();
            let r0 = trials[0].rows[0];
            let start = Needle {
                x: r0.x,
                y: r0.y,
                w: r0.w,
            };
            let r = plan(
                &World::new(level.clone()),
                start,
                &learn_with(&others, d),
                base,
            )
            .expect("plan");
            cleared += r.outcome.gates_cleared;
            finished += usize::from(r.outcome.finished);
            deep += usize::from(r.outcome.deep_tissue);
        }
        println!(
            "deltas {:<7}: {cleared} gates cleared, {finished} of {} finished, {deep} deep",
            if d { "with" } else { "without" },
            all.len()
        );
    }
}

/// Longer chains on the paper's distribution: `n` levels of seeds `first..first + n` for
/// each gate count of `gates`, with 0 and 2 blobs, `full` with skills from the human
/// trials (levels 0-11): gates cleared, levels finished, seconds per level, actions planned
/// per level (the repairs' included) and the share of first PASS tries that missed their
/// gate; with `SKILLPLAN_VERBOSE` set, also each PASS retry's share of gates entered.
fn chains(gates: &[usize], n: u64, first: u64, cfg: &PlanConfig) {
    let lib = human_skills();
    println!(
        "full, skills from the human trials (levels 0-11), level seeds {first}-{}",
        first + n - 1
    );
    println!(
        "{:>5} {:>5} {:>22} {:>22} {:>6} {:>8} {:>8} {:>8} {:>11}",
        "gates",
        "blobs",
        "gates cleared",
        "levels finished",
        "deep",
        "s/level",
        "s/gate",
        "planned",
        "1st missed"
    );
    for &g in gates {
        'blobs: for blobs in [0, 2] {
            let (mut cleared, mut finished, mut deep, mut secs) = (0, 0, 0, 0.0);
            let mut tries = skillplan::sim::needle::plan::Tries::default();
            let mut failures = Vec::new();
            for seed in first..first + n {
                // Long chains crowd the screen: 8 gates and 2 blobs pass the placement rule
                // in 0.26% of draws (a draw takes microseconds), 10 and 2 in none of 20000.
                let level_cfg = RandomLevelConfig {
                    n_gates: g,
                    n_obstacles: blobs,
                    max_attempts: 100_000,
                    ..RandomLevelConfig::default()
                };
                let Ok(level) = random_level(&level_cfg, seed) else {
                    println!(
                        "{g:>5} {blobs:>5}   no level passes the placement rule (seed {seed})"
                    );
                    continue 'blobs;
                };
                let world = World::new(level);
                let (r, s) = plan_seeded(&world, &lib, cfg, seed);
                if std::env::var_os("SKILLPLAN_VERBOSE").is_some() {
                    eprintln!(
                        "{g} gates, {blobs} blobs, seed {seed}: {} cleared, {s:.3} s, {} actions \
                         played, {} attempts",
                        r.outcome.gates_cleared,
                        r.actions.len(),
                        r.attempts
                    );
                }
                secs += s;
                tries.add(&r.tries);
                cleared += r.outcome.gates_cleared;
                finished += usize::from(r.outcome.finished);
                deep += usize::from(r.outcome.deep_tissue);
                if let Some(f) = r.failure {
                    failures.push(format!("{seed}: {f}"));
                    save_failure(&world.level, &r.trial, &format!("chain{g}_{blobs}_{seed}"));
                }
            }
            let first = tries.pass_tried.first().copied().unwrap_or(0);
            let first_missed = first - tries.pass_entered.first().copied().unwrap_or(0);
            println!(
                "{:>5} {:>5} {:>22} {:>22} {:>6} {:>8.3} {:>8.3} {:>8.1} {:>10.1}%",
                g,
                blobs,
                rate(cleared, g * n as usize),
                rate(finished, n as usize),
                deep,
                secs / n as f64,
                secs / (n as f64 * g as f64),
                tries.planned as f64 / n as f64,
                100.0 * first_missed as f64 / first.max(1) as f64
            );
            if std::env::var_os("SKILLPLAN_VERBOSE").is_some() {
                println!("      {}", pass_retries(&tries));
                for f in failures {
                    println!("      {f}");
                }
            }
        }
    }
}

/// `PASS entered by retry: 0: entered/tried, 1: ...` of `tries`.
fn pass_retries(tries: &skillplan::sim::needle::plan::Tries) -> String {
    let by_retry: Vec<String> = tries
        .pass_tried
        .iter()
        .zip(&tries.pass_entered)
        .enumerate()
        .map(|(r, (t, e))| format!("{r}: {e}/{t}"))
        .collect();
    format!("PASS entered by retry: {}", by_retry.join(", "))
}

/// The harder tissue levels of seeds `first..first + n` (3-6 tilted gates of different
/// sizes, pink tissue around gates, deep tissue beside them), `full` with skills from the
/// human trials (levels 0-11), as `cfg` sets it up: gates cleared and broken, levels
/// finished, deep tissue, time per level (and per gate count).
fn tissue(n: u64, first: u64, cfg: &PlanConfig, builtin: bool) {
    use skillplan::sim::needle::generate::{TissueLevelConfig, tissue_level};
    let lib = if builtin {
        builtin_skills()
    } else {
        human_skills()
    };
    let (mut gates, mut cleared, mut broken, mut finished, mut deep) = (0, 0, 0, 0, 0);
    let mut by_count: std::collections::BTreeMap<usize, (usize, usize, usize, f64)> =
        Default::default();
    let mut failures = Vec::new();
    let mut tries = skillplan::sim::needle::plan::Tries::default();
    for seed in first..first + n {
        let level = tissue_level(&TissueLevelConfig::default(), seed).expect("level");
        let world = World::new(level);
        let (r, secs) = plan_seeded(&world, &lib, cfg, seed);
        let g = world.level.gates.len();
        let o = &r.outcome;
        tries.add(&r.tries);
        if std::env::var_os("SKILLPLAN_VERBOSE").is_some() {
            eprintln!(
                "seed {seed}: {g} gates, {} cleared, {:.3} s, {} actions played, {} attempts",
                o.gates_cleared,
                secs,
                r.actions.len(),
                r.attempts
            );
        }
        gates += g;
        cleared += o.gates_cleared;
        broken += o.gates_broken;
        finished += usize::from(o.finished);
        deep += usize::from(o.deep_tissue);
        let e = by_count.entry(g).or_default();
        *e = (
            e.0 + 1,
            e.1 + o.gates_cleared,
            e.2 + usize::from(o.finished),
            e.3 + secs,
        );
        if let Some(f) = r.failure {
            failures.push(format!("{seed} ({g} gates): {f}"));
            save_failure(&world.level, &r.trial, &format!("tissue_{seed}"));
        }
    }
    println!(
        "full on {n} tissue levels (seeds {first}-{}), skills from {}",
        first + n - 1,
        if builtin {
            "the scripted demonstrator"
        } else {
            "the human trials (levels 0-11)"
        }
    );
    println!(
        "gates cleared {} ({cleared}/{gates}), broken {broken}, levels finished {}, deep \
         tissue {deep}",
        rate(cleared, gates),
        rate(finished, n as usize)
    );
    println!(
        "{:>5} {:>7} {:>9} {:>9} {:>8}",
        "gates", "levels", "cleared", "finished", "s/level"
    );
    for (g, (levels, c, f, secs)) in by_count {
        println!(
            "{g:>5} {levels:>7} {:>8.1}% {f:>9} {:>8.3}",
            100.0 * c as f64 / (g * levels) as f64,
            secs / levels as f64
        );
    }
    if std::env::var_os("SKILLPLAN_VERBOSE").is_some() {
        println!(
            "actions planned per level {:.1}; {}",
            tries.planned as f64 / n as f64,
            pass_retries(&tries)
        );
        for f in failures {
            println!("  {f}");
        }
    }
}

fn lolo(cfg: &PlanConfig) {
    let all = load_csv_demonstrations(&data_dir(), |_| true).expect("shared data");
    println!(
        "leave-one-level-out: each real level planned with skills learned from the other levels' trials"
    );
    println!(
        "{:<6} {:>6} {:>8} {:>8} {:>7} {:>9} {:>5} {:>8}",
        "level", "gates", "cleared", "broken", "finished", "deep", "score", "s"
    );
    for (i, (level, trials)) in all.iter().enumerate() {
        let others: Vec<(Level, Vec<Trial>)> = all
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, d)| d.clone())
            .collect();
        let lib = learn_from(&others);
        let first = trials[0].rows[0];
        let start = Needle {
            x: first.x,
            y: first.y,
            w: first.w,
        };
        let world = World::new(level.clone());
        let t0 = Instant::now();
        match plan(&world, start, &lib, cfg) {
            Ok(r) => {
                let o = r.outcome;
                println!(
                    "{:<6} {:>6} {:>8} {:>8} {:>7} {:>9} {:>5.0} {:>8.3}",
                    i,
                    level.gates.len(),
                    o.gates_cleared,
                    o.gates_broken,
                    o.finished,
                    o.deep_tissue,
                    o.score,
                    t0.elapsed().as_secs_f64()
                );
                if let Some(f) = r.failure {
                    println!("       {f}");
                }
            }
            Err(e) => println!("{:<6} {:>6}  not planned: {e}", i, level.gates.len()),
        }
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().collect();
    // Planner settings anywhere on the line (every command but filter): `--retries K`, `--gate-retries K`,
    // `--beta B`, `--arcs A`, `--pass-arcs P`, `--samples N`, `--iterations N`, `--no-prefer-entered` (the paper's PASS).
    let mut cfg = PlanConfig::default();
    let mut take = |flag: &str| -> Option<String> {
        let i = args.iter().position(|a| a == flag)?;
        let v = args
            .get(i + 1)
            .cloned()
            .unwrap_or_else(|| panic!("{flag} needs a value"));
        args.drain(i..i + 2);
        Some(v)
    };
    let num = |v: String| -> f64 { v.parse().expect("a number") };
    let builtin = match take("--skills").as_deref() {
        None | Some("human") => false,
        Some("builtin") => true,
        Some(s) => panic!("--skills is human or builtin, not {s}"),
    };
    if let Some(v) = take("--search-start") {
        cfg.start = skillplan::sim::needle::plan::SearchStart::from_name(&v)
            .unwrap_or_else(|| panic!("--search-start is straight or aimed, not {v}"));
    }
    if let Some(v) = take("--repair") {
        cfg.repair = skillplan::sim::needle::plan::Repair::from_name(&v)
            .unwrap_or_else(|| panic!("--repair is backtrack or in-place, not {v}"));
    }
    if let Some(v) = take("--gate-retries") {
        cfg.gate_retries = num(v) as usize;
    }
    if let Some(v) = take("--retries") {
        cfg.retries = num(v) as usize;
    }
    if let Some(v) = take("--beta") {
        cfg.cem.beta = num(v);
    }
    if let Some(v) = take("--arcs") {
        cfg.arcs = num(v) as usize;
    }
    if let Some(v) = take("--pass-arcs") {
        cfg.pass_arcs = num(v) as usize;
    }
    if let Some(v) = take("--samples") {
        cfg.cem.n_samples = num(v) as usize;
    }
    if let Some(v) = take("--max-rejections") {
        cfg.cem.max_rejections = num(v) as usize;
    }
    if let Some(v) = take("--iterations") {
        cfg.cem.n_iter = num(v) as usize;
    }
    if let Some(i) = args.iter().position(|a| a == "--no-prefer-entered") {
        args.remove(i);
        cfg.prefer_entered = false;
    }
    match args.get(1).map(String::as_str) {
        Some("random") => random(
            args.get(2)
                .map_or(100, |s| s.parse().expect("a number of levels")),
            &cfg,
        ),
        Some("lolo") => lolo(&cfg),
        Some("tissue") => tissue(
            args.get(2)
                .map_or(100, |s| s.parse().expect("a number of levels")),
            args.get(3)
                .map_or(5000, |s| s.parse().expect("a first seed")),
            &cfg,
            builtin,
        ),
        Some("chains") => {
            let gates: Vec<usize> = args.get(2).map_or(vec![2, 4, 6, 8, 10], |s| {
                s.split(',')
                    .map(|g| g.parse().expect("gate counts"))
                    .collect()
            });
            chains(
                &gates,
                args.get(3)
                    .map_or(20, |s| s.parse().expect("a number of levels")),
                args.get(4).map_or(0, |s| s.parse().expect("a first seed")),
                &cfg,
            )
        }
        Some("deltas") => deltas(
            args.get(2)
                .map_or(100, |s| s.parse().expect("a number of levels")),
            args.get(3)
                .map_or(7000, |s| s.parse().expect("a first seed")),
            &cfg,
        ),
        Some("filter") => filter(
            args.get(2)
                .map_or(100, |s| s.parse().expect("a number of seeds")),
        ),
        Some("demo-seeds") => demo_seeds(
            args.get(2)
                .map_or(16, |s| s.parse().expect("a number of seeds")),
            &cfg,
        ),
        _ => eprintln!(
            "usage: needle_experiments [--retries K] [--gate-retries K] [--repair backtrack|in-place] [--search-start straight|aimed] [--beta B] [--arcs A] [--pass-arcs P] \
                   [--samples N] [--iterations N] [--max-rejections N] [--no-prefer-entered] [--skills human|builtin (tissue)] random [N] | lolo | demo-seeds [N] | filter [N] | \
                   deltas [N] [FIRST] | chains [G,G,..] [N] [FIRST] | tissue [N] [FIRST]"
        ),
    }
}
