//! Needle Master planning against the paper's Table I.

mod common;

use skillplan::core::skill::SkillLibrary;
use skillplan::sim::needle::generate::{RandomLevelConfig, random_level, random_start};
use skillplan::sim::needle::plan::{Method, PlanConfig, check_library, plan};
use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::skills::{
    Action, BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, GateFrame, LearnConfig,
    builtin_demonstrations, chain, demo_steps, learn, load_csv_demonstrations, pairs, segment,
    segment_features,
};
use skillplan::sim::needle::{Gate, Level, Needle, Outcome, Trial, World};

#[derive(Debug, Default, PartialEq)]
struct Totals {
    entered: usize,
    cleared: usize,
    broken: usize,
    finished: usize,
    deep: usize,
}

fn run(
    lib: &SkillLibrary,
    method: Method,
    obstacles: usize,
    seeds: std::ops::Range<u64>,
    base: &PlanConfig,
) -> Totals {
    let mut t = Totals::default();
    for seed in seeds {
        let cfg = RandomLevelConfig {
            n_obstacles: obstacles,
            ..RandomLevelConfig::default()
        };
        let world = World::new(random_level(&cfg, seed).unwrap());
        let r = plan(
            &world,
            random_start(1920.0, 1080.0),
            lib,
            &PlanConfig {
                method,
                seed,
                ..base.clone()
            },
        )
        .unwrap();
        // The written trial, replayed, scores exactly what the plan reported.
        let back = Trial::parse(&r.trial.to_text(), "plan.csv").unwrap();
        assert_eq!(
            replay_outcome(&world, &back, &r.trial),
            r.outcome,
            "seed {seed} {method:?}"
        );
        let o = &r.outcome;
        t.entered += o.gates_entered;
        t.cleared += o.gates_cleared;
        t.broken += o.gates_broken;
        t.finished += usize::from(o.finished);
        t.deep += usize::from(o.deep_tissue);
    }
    println!("{method:?}, {obstacles} obstacles, seeds 0..10: {t:?}");
    t
}

/// The outcome of replaying a planned trial: its rows' commands played from its first row,
/// with the plan's own clock.
fn replay_outcome(world: &World, trial: &Trial, original: &Trial) -> Outcome {
    assert_eq!(trial, original);
    replay(world, trial).outcome
}

/// Full clears at least 19 of 20 gates, breaks at most 1, finishes every level and never
/// touches deep tissue, with and without obstacles; it beats naive on gates cleared and
/// no-goals on gates cleared or levels finished.
fn check_table(lib: &SkillLibrary, what: &str) {
    for obstacles in [0, 2] {
        let ours = PlanConfig::default();
        let full = run(lib, Method::Full, obstacles, 0..10, &ours);
        let naive = run(lib, Method::Naive, obstacles, 0..10, &ours);
        let ctx = format!("{what}, {obstacles} obstacles: full {full:?}, naive {naive:?}");
        assert!(full.cleared >= 19 && full.broken <= 1, "{ctx}");
        assert_eq!((full.finished, full.deep), (10, 0), "{ctx}");
        assert!(full.cleared > naive.cleared, "{ctx}");
        // Without the goal term the actions end where their own features like, not where
        // the next one can start: fewer gates, or as many and fewer levels finished. Shown
        // on the paper's greedy chain (our retries make up for much of it).
        let greedy = PlanConfig {
            retries: 0,
            gate_retries: 0,
            ..PlanConfig::default()
        };
        let full = run(lib, Method::Full, obstacles, 0..10, &greedy);
        let no_goals = run(lib, Method::NoGoals, obstacles, 0..10, &greedy);
        let ctx =
            format!("{what}, {obstacles} obstacles, greedy: full {full:?}, no-goals {no_goals:?}");
        assert!(full.cleared >= no_goals.cleared, "{ctx}");
        assert!(
            full.cleared > no_goals.cleared || full.finished > no_goals.finished,
            "{ctx}"
        );
    }
}

#[test]
fn skills_from_human_trials_beat_table_one() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    let data = load_csv_demonstrations(&dir, |l| l <= 11).unwrap();
    let demos = pairs(&data);
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    check_table(&lib, "human skills");
}

#[test]
fn skills_from_the_scripted_demonstrator_beat_table_one() {
    let data = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0).unwrap();
    let demos = pairs(&data);
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    check_table(&lib, "demonstrator skills");
}

#[test]
fn human_trials_segment_into_the_chain_of_their_level() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    for (level, trials) in load_csv_demonstrations(&dir, |_| true).unwrap() {
        let world = World::new(level.clone());
        for t in &trials {
            let out = replay(&world, t).outcome;
            let segs = segment(&demo_steps(&world, t), level.gates.len(), 2);
            let actions: Vec<Action> = segs.iter().map(|s| s.action).collect();
            // Only DONE may be shorter than the minimum length; a finished trial ends in DONE.
            assert!(
                segs.iter()
                    .all(|s| s.steps.len() >= 2 || s.action == Action::Done)
            );
            assert_eq!(
                actions.last() == Some(&Action::Done),
                out.finished,
                "{actions:?}"
            );
            // A trial that passed every gate in order shows the level's chain.
            if out.gates_cleared == level.gates.len() && out.finished && out.gates_broken == 0 {
                let want: Vec<Action> = chain(level.gates.len())
                    .iter()
                    .map(|s| s.action)
                    .chain([Action::Done])
                    .collect();
                assert_eq!(actions, want, "level with {} gates", level.gates.len());
            }
        }
    }
}

#[test]
fn gate_features_are_offsets_in_the_crossing_frame() {
    // An upright slot (game angle pi/2) centred at screen (576, 540), length 432.
    let gate = Gate::new([0.3, 0.5], std::f64::consts::FRAC_PI_2, 4.0, 1920.0, 1080.0);
    let f = GateFrame::new(&gate, 1080.0, [96.0, 108.0]);
    // At the centre heading right (y-up convention, theta = 0): all zero.
    let z = f.features(576.0, 540.0, 0.0);
    assert!(z.iter().all(|v| v.abs() < 1e-12), "{z:?}");
    // 43.2 px before the gate and 86.4 px above its centre (y up), heading 30 degrees up.
    let v = f.features(576.0 - 43.2, 540.0 + 86.4, std::f64::consts::FRAC_PI_6);
    let want = [
        -0.1,
        0.2,
        (0.01f64 + 0.04).sqrt(),
        std::f64::consts::FRAC_PI_6,
    ];
    for (a, b) in v.iter().zip(want) {
        assert!((a - b).abs() < 1e-9, "{v:?} vs {want:?}");
    }
    // A flat slot (angle 0.3 rad off horizontal) is crossed away from where the needle comes.
    let flat = Gate::new([0.5, 0.5], 0.3, 2.0, 1920.0, 1080.0);
    let from_above =
        GateFrame::new(&flat, 1080.0, [960.0, 100.0]).features(960.0, 540.0 + 50.0, 0.0);
    let from_below =
        GateFrame::new(&flat, 1080.0, [960.0, 1000.0]).features(960.0, 540.0 + 50.0, 0.0);
    assert!(
        from_above[0] < 0.0 && from_below[0] > 0.0,
        "{from_above:?} {from_below:?}"
    );
}

#[test]
fn a_library_without_an_action_is_a_clear_error() {
    let data = builtin_demonstrations(6, 2, 3).unwrap();
    let demos = pairs(&data);
    let lib = learn(&demos, &LearnConfig::default()).unwrap();
    let mut partial = SkillLibrary::new();
    for s in lib.skills().iter().filter(|s| s.action() != "CONNECT") {
        partial.insert(s.clone()).unwrap();
    }
    let world = World::new(random_level(&RandomLevelConfig::default(), 1).unwrap());
    let e = plan(
        &world,
        random_start(1920.0, 1080.0),
        &partial,
        &PlanConfig::default(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("CONNECT"), "{e}");
}

#[test]
fn a_level_without_gates_is_planned_with_exit_alone() {
    // Real level 0 has no gate: the chain is EXIT with DONE as its goal (EXIT is about the
    // edge alone). Skills from the other levels' human trials; planned from the human
    // start, as every human did, it finishes.
    let Some(dir) = common::needle_data() else {
        return;
    };
    let data = load_csv_demonstrations(&dir, |l| l != 0).unwrap();
    let lib = learn(&pairs(&data), &LearnConfig::default()).unwrap();
    let level = Level::load(dir.join("environment_0.txt")).unwrap();
    assert!(level.gates.is_empty());
    let world = World::new(level);
    let human = load_csv_demonstrations(&dir, |l| l == 0).unwrap();
    let r0 = &human[0].1[0].rows[0];
    let start = Needle {
        x: r0.x,
        y: r0.y,
        w: r0.w,
    };
    for method in [Method::Full, Method::Naive] {
        let cfg = PlanConfig {
            method,
            ..PlanConfig::default()
        };
        let r = plan(&world, start, &lib, &cfg).unwrap();
        assert!(!r.outcome.deep_tissue, "{method:?}: {:?}", r.outcome);
        assert!(r.labels.iter().all(|l| l == "EXIT"), "{method:?}");
        // The naive baseline need not finish (measured: it does not); CEM does.
        if method == Method::Full {
            assert!(r.outcome.finished && r.failure.is_none(), "{:?}", r.outcome);
        }
    }
    // An empty level of the paper's screen plans the same way.
    let empty = World::new(Level::empty(1920.0, 1080.0));
    let r = plan(
        &empty,
        random_start(1920.0, 1080.0),
        &lib,
        &PlanConfig::default(),
    )
    .unwrap();
    assert!(r.outcome.finished);
}

#[test]
fn a_gate_the_plan_misses_is_reported_and_tried_again() {
    // Without the goal term, without retries and with the paper's PASS (the likeliest
    // sample played) some action ends beside its gate (seeds 0-9 with 2 blobs, built-in
    // skills): the result names the gate instead of a silent skip. With the default retries the level is planned again and the best play kept,
    // never fewer gates.
    let data = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0).unwrap();
    let lib = learn(&pairs(&data), &LearnConfig::default()).unwrap();
    let mut missed = 0;
    for seed in 0..10 {
        let cfg = RandomLevelConfig {
            n_obstacles: 2,
            ..RandomLevelConfig::default()
        };
        let world = World::new(random_level(&cfg, seed).unwrap());
        let once = PlanConfig {
            method: Method::NoGoals,
            seed,
            retries: 0,
            prefer_entered: false,
            ..PlanConfig::default()
        };
        let r = plan(&world, random_start(1920.0, 1080.0), &lib, &once).unwrap();
        if r.outcome.gates_cleared < 2 {
            missed += 1;
            let why = r.failure.as_deref().unwrap_or_default();
            assert!(why.contains("gate"), "seed {seed}: {why:?}");
            let again = plan(
                &world,
                random_start(1920.0, 1080.0),
                &lib,
                &PlanConfig { retries: 2, ..once },
            )
            .unwrap();
            assert!(again.attempts > 1, "seed {seed}");
            assert!(
                again.outcome.gates_cleared >= r.outcome.gates_cleared,
                "seed {seed}"
            );
        }
    }
    assert!(missed > 0, "no-goals cleared every gate on its first try");
}

#[test]
fn tries_count_every_action_planned_and_each_pass_by_retry() {
    // The greedy chain plays every action once: as many planned as played, every PASS a
    // first try. The repairs plan more than they play, and a level planned again adds its
    // second plan's work to the first's (the first plan is the same as without retries).
    let data = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0).unwrap();
    let lib = learn(&pairs(&data), &LearnConfig::default()).unwrap();
    let mut repaired = 0;
    for seed in 0..10 {
        let cfg = RandomLevelConfig {
            n_obstacles: 2,
            ..RandomLevelConfig::default()
        };
        let world = World::new(random_level(&cfg, seed).unwrap());
        let start = random_start(1920.0, 1080.0);
        let greedy = PlanConfig {
            method: Method::NoGoals,
            seed,
            retries: 0,
            gate_retries: 0,
            ..PlanConfig::default()
        };
        let r = plan(&world, start, &lib, &greedy).unwrap();
        let passes = r.actions.iter().filter(|a| a.action == "PASS").count();
        assert_eq!(r.tries.planned, r.actions.len(), "seed {seed}");
        assert_eq!(r.tries.pass_tried, vec![passes], "seed {seed}");
        assert!(r.tries.pass_entered[0] <= passes, "seed {seed}");
        let missed = passes - r.tries.pass_entered[0];
        let clean = r.failure.is_none();

        let repairs = PlanConfig {
            gate_retries: 3,
            ..greedy.clone()
        };
        let r = plan(&world, start, &lib, &repairs).unwrap();
        let t = &r.tries;
        assert_eq!(t.pass_tried.len(), t.pass_entered.len(), "seed {seed}");
        assert!(
            t.pass_tried
                .iter()
                .zip(&t.pass_entered)
                .all(|(n, e)| e <= n)
        );
        if missed > 0 {
            repaired += 1;
            // The greedy chain's first PASS miss is planned again: a PASS at retry 1.
            assert!(t.planned > r.actions.len(), "seed {seed}: {t:?}");
            assert!(t.pass_tried.len() > 1, "seed {seed}: {t:?}");
        } else if clean {
            // Nothing to repair: the same plan.
            assert_eq!(t.planned, r.actions.len(), "seed {seed}: {t:?}");
        }

        let again = plan(
            &world,
            start,
            &lib,
            &PlanConfig {
                retries: 2,
                ..repairs
            },
        )
        .unwrap();
        if again.attempts == 1 {
            assert_eq!(&again.tries, t, "seed {seed}");
        } else {
            assert!(again.tries.planned > t.planned, "seed {seed}");
        }
    }
    assert!(repaired > 0, "no-goals entered every gate on its first try");
}

#[test]
fn delta_features_are_the_change_of_the_state_over_the_tick() {
    // Every human trial, every segment: step i's delta of each state variable is the state
    // at step i + 1 minus the state at step i (steps follow one another inside a
    // segment), heading differences wrapped; the state columns are the features without
    // deltas, unchanged.
    let Some(dir) = common::needle_data() else {
        return;
    };
    let mut checked = 0;
    for (level, trials) in load_csv_demonstrations(&dir, |_| true).unwrap() {
        let world = World::new(level.clone());
        for t in &trials {
            for seg in segment(&demo_steps(&world, t), level.gates.len(), 2) {
                if !seg.has_objects() {
                    continue;
                }
                let a = seg.action;
                let plain = segment_features(&level, &seg, false).unwrap();
                let with = segment_features(&level, &seg, true).unwrap();
                let (n, m) = (a.n_features(), a.n_features_with(true));
                let names = a.feature_names_with(true);
                assert_eq!(names.len(), m);
                assert_eq!(plain.len() / n, with.len() / m);
                let rows = plain.len() / n;
                // State columns other than time, speed and turn: the ones with a delta.
                let states: Vec<usize> = (0..n).filter(|&j| ![0, 2, 3].contains(&j)).collect();
                assert_eq!(m, n + states.len());
                for i in 0..rows {
                    assert_eq!(&with[i * m..i * m + n], &plain[i * n..(i + 1) * n]);
                    if i + 1 == rows {
                        continue;
                    }
                    for (k, &j) in states.iter().enumerate() {
                        assert_eq!(names[n + k], format!("delta_{}", names[j]));
                        let mut want = plain[(i + 1) * n + j] - plain[i * n + j];
                        if names[j].ends_with("theta") {
                            want = skillplan::sim::needle::level::wrap_pi(want);
                        }
                        let got = with[i * m + n + k];
                        assert!(
                            (got - want).abs() < 1e-9,
                            "{}: {got} vs {want}",
                            names[n + k]
                        );
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(checked > 10_000, "{checked}");
}

#[test]
fn a_library_with_deltas_plans_with_them_and_mixed_ones_are_refused() {
    let data = builtin_demonstrations(BUILTIN_LEVELS, BUILTIN_TRIALS_PER_LEVEL, 0).unwrap();
    let cfg = LearnConfig {
        deltas: true,
        ..LearnConfig::default()
    };
    let lib = learn(&pairs(&data), &cfg).unwrap();
    assert_eq!(
        lib.get("CONNECT").unwrap().feature_names(),
        Action::Connect.feature_names_with(true).as_slice()
    );
    assert!(check_library(&lib, 2).unwrap());
    // Planned with the deltas the library has: it plays the level as the skills say.
    let world = World::new(random_level(&RandomLevelConfig::default(), 3).unwrap());
    let r = plan(
        &world,
        random_start(1920.0, 1080.0),
        &lib,
        &PlanConfig::default(),
    )
    .unwrap();
    assert_eq!(r.outcome.gates_cleared, 2, "{:?}", r.failure);
    // One skill without them: refused, naming both feature sets.
    let plain = learn(&pairs(&data), &LearnConfig::default()).unwrap();
    assert!(!check_library(&plain, 2).unwrap());
    let mut mixed = SkillLibrary::new();
    for s in lib.skills() {
        let s = if s.action() == "EXIT" {
            plain.get("EXIT").unwrap().clone()
        } else {
            s.clone()
        };
        mixed.insert(s).unwrap();
    }
    let e = plan(
        &world,
        random_start(1920.0, 1080.0),
        &mixed,
        &PlanConfig::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("deltas") && e.to_string().contains("EXIT"),
        "{e}"
    );
}
