//! Random test levels (the paper's distribution) and the scripted demonstrator.

mod common;

use std::f64::consts::PI;

use skillplan::sim::needle::demo::{DemoConfig, MAX_FINGER_ROTATION, demonstrate};
use skillplan::sim::needle::generate::{
    RANDOM_START, RandomLevelConfig, object_kinds, random_level, random_level_with_attempts,
    random_start, raw_draws,
};
use skillplan::sim::needle::level::from_paper;
use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::{Level, Needle, Trial, World};

fn cfg(n_obstacles: usize) -> RandomLevelConfig {
    RandomLevelConfig {
        n_obstacles,
        ..RandomLevelConfig::default()
    }
}

/// Checks every row property of a demonstrator trial and returns its replayed outcome.
fn check_trial(level: &Level, trial: &Trial) -> skillplan::sim::needle::Outcome {
    assert!(!trial.rows.is_empty());
    let t0 = trial.rows[0].t_ms;
    assert!((500..=1000).contains(&t0), "t0 {t0}");
    for (k, r) in trial.rows.iter().enumerate() {
        assert_eq!(r.t_ms, t0 + 20 * k as i64);
        assert!(
            r.rotation.abs() <= MAX_FINGER_ROTATION,
            "rotation {}",
            r.rotation
        );
        assert!(
            (-12.0..=-3.0).contains(&r.movement),
            "movement {}",
            r.movement
        );
    }
    let rep = replay(&World::new(level.clone()), trial);
    assert_eq!(rep.max_deviation_px, 0.0);
    assert_eq!(rep.max_drift_px, 0.0);
    rep.outcome
}

#[test]
fn random_start_is_the_papers_start() {
    let (x, y, w) = from_paper(150.0, 950.0, -0.06, 1080.0);
    assert_eq!((RANDOM_START.x, RANDOM_START.y), (x, y));
    assert!((RANDOM_START.w - w).abs() < 1e-12);
    let s = random_start(1920.0, 1080.0);
    assert_eq!((s.x, s.y), (x, y));
    assert!((s.w - w).abs() < 1e-12);
}

#[test]
fn random_levels_are_deterministic_and_differ_across_seeds() {
    for obstacles in [0, 2] {
        let a = random_level(&cfg(obstacles), 7).unwrap();
        let b = random_level(&cfg(obstacles), 7).unwrap();
        let c = random_level(&cfg(obstacles), 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(a.gates.len(), 2);
        assert_eq!(a.surfaces.len(), obstacles);
        // The level file round-trips.
        assert_eq!(Level::parse(&a.to_text(), "<random>").unwrap(), a);
    }
}

#[test]
fn object_kinds_alternate() {
    assert_eq!(object_kinds(2, 2), [true, false, true, false]);
    assert_eq!(object_kinds(3, 1), [true, false, true, true]);
    assert_eq!(object_kinds(1, 3), [true, false, false, false]);
    assert_eq!(object_kinds(2, 0), [true, true]);
}

#[test]
fn gate_and_blob_statistics_match_the_distribution() {
    let (w, h) = (1920.0, 1080.0);
    let draws = raw_draws(&cfg(2), 3, 250);
    let mut heights = Vec::new();
    let mut angles = Vec::new();
    let mut ys = Vec::new();
    let mut radii = Vec::new();
    for l in &draws {
        assert_eq!(l.gates.len(), 2);
        assert_eq!(l.surfaces.len(), 2);
        // Alternation left to right: gate, blob, gate, blob.
        let gx: Vec<f64> = l.gates.iter().map(|g| g.centre()[0]).collect();
        let bx: Vec<f64> = l
            .surfaces
            .iter()
            .map(|s| s.vertices_up.iter().map(|p| p[0]).sum::<f64>() / s.vertices_up.len() as f64)
            .collect();
        assert!(
            gx[0] < bx[0] && bx[0] < gx[1] && gx[1] < bx[1],
            "{gx:?} {bx:?}"
        );
        for g in &l.gates {
            heights.push(g.length());
            assert!((g.width() / g.length() - 0.6).abs() < 1e-9);
            angles.push(g.angle - PI / 2.0);
            ys.push(g.centre()[1]);
        }
        for s in &l.surfaces {
            assert!(s.deep);
            assert!((3..=6).contains(&s.vertices_up.len()));
            let n = s.vertices_up.len() as f64;
            let c = s
                .vertices_up
                .iter()
                .fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
            // Radius: vertices lie on the circle about the drawn centre; the vertex mean is
            // near it, so use the mean vertex distance from it (biased a little low).
            radii.push(
                s.vertices_up
                    .iter()
                    .map(|p| (p[0] - c[0]).hypot(p[1] - c[1]))
                    .sum::<f64>()
                    / n,
            );
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let sd = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    };
    let n = heights.len() as f64;
    assert_eq!(heights.len(), 500);
    println!(
        "gate height mean {:.1} sd {:.1}; angle sd {:.4}; y mean {:.1} sd {:.1}; blob radius mean {:.1}",
        mean(&heights),
        sd(&heights),
        sd(&angles),
        mean(&ys),
        sd(&ys),
        mean(&radii)
    );
    let se = 0.04 * h / n.sqrt();
    assert!((mean(&heights) - (100.0 + 0.1 * h)).abs() < 4.0 * se);
    assert!((sd(&heights) / (0.04 * h) - 1.0).abs() < 0.15);
    assert!(mean(&angles).abs() < 4.0 * 0.1 / n.sqrt());
    assert!((sd(&angles) / 0.1 - 1.0).abs() < 0.15);
    assert!((mean(&ys) - h / 2.0).abs() < 4.0 * (h / 10.0) / n.sqrt());
    assert!((sd(&ys) / (h / 10.0) - 1.0).abs() < 0.15);
    // Regular-ish polygons: the vertex mean sits near the drawn centre, so the mean
    // distance is close to the drawn radius N(0.05 H, 0.005 H).
    assert!((mean(&radii) - 0.05 * h).abs() < 4.0, "{}", mean(&radii));
    let _ = w;
}

#[test]
fn with_the_old_filter_every_random_level_is_solved_by_the_demonstrator() {
    let mut attempts = [0usize; 2];
    let mut other_seed_ok = [0usize; 2];
    for (oi, obstacles) in [0, 2].into_iter().enumerate() {
        for seed in 0..50 {
            let old = RandomLevelConfig {
                solvable_by_demo: true,
                ..cfg(obstacles)
            };
            let (level, n) = random_level_with_attempts(&old, seed).unwrap();
            attempts[oi] += n;
            // Kept on screen, gates apart.
            for g in &level.gates {
                for p in &g.corners {
                    assert!((0.0..=1920.0).contains(&p[0]) && (0.0..=1080.0).contains(&p[1]));
                }
            }
            let trial = demonstrate(&level, RANDOM_START, &DemoConfig::default(), seed);
            let o = check_trial(&level, &trial);
            assert_eq!(
                o.gates_cleared, 2,
                "seed {seed} obstacles {obstacles}: {o:?}"
            );
            assert!(o.finished && !o.deep_tissue, "seed {seed}: {o:?}");
            // The demonstrator with another seed (not guaranteed).
            let t2 = demonstrate(&level, RANDOM_START, &DemoConfig::default(), seed + 1000);
            let o2 = check_trial(&level, &t2);
            if o2.gates_cleared == 2 && o2.finished && !o2.deep_tissue {
                other_seed_ok[oi] += 1;
            }
        }
    }
    println!(
        "draws per accepted level: {:.2} without blobs, {:.2} with 2 blobs; \
         solved with another demonstrator seed: {}/50, {}/50",
        attempts[0] as f64 / 50.0,
        attempts[1] as f64 / 50.0,
        other_seed_ok[0],
        other_seed_ok[1]
    );
}

#[test]
fn impossible_requests_fail_with_a_message() {
    let c = RandomLevelConfig {
        n_gates: 2,
        n_obstacles: 40,
        max_attempts: 3,
        ..RandomLevelConfig::default()
    };
    let e = random_level(&c, 1).unwrap_err().to_string();
    assert!(e.contains("3 attempts"), "{e}");
}

#[test]
fn demonstrator_on_the_real_levels_clears_most_gates() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    let (mut gates, mut cleared, mut finished, mut runs, mut loops) = (0, 0, 0, 0, 0);
    for l in 0..12 {
        let level = Level::load(dir.join(format!("environment_{l}.txt"))).unwrap();
        let mut starts: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| Trial::level_of(p) == Some(l))
            .collect();
        starts.sort();
        let start = match starts.first() {
            Some(p) => {
                let r = Trial::load(p).unwrap().rows[0];
                Needle {
                    x: r.x,
                    y: r.y,
                    w: r.w,
                }
            }
            None => {
                let (x, y, w) = level.start();
                Needle { x, y, w }
            }
        };
        let mut level_cleared = 0;
        for seed in 0..10 {
            let trial = demonstrate(&level, start, &DemoConfig::default(), seed);
            let o = check_trial(&level, &trial);
            assert!(o.damage == 0.0, "level {l} seed {seed}: {o:?}");
            let (turn, crossings) = loop_measures(&level, &trial);
            if turn > 1.5 * PI || crossings > 0 {
                loops += 1;
                println!("level {l} seed {seed}: turn {turn:.2} rad, {crossings} crossings");
            }
            gates += level.gates.len();
            cleared += o.gates_cleared;
            level_cleared += o.gates_cleared;
            finished += usize::from(o.finished);
            runs += 1;
        }
        println!(
            "level {l}: {level_cleared}/{} gates cleared over 10 trials",
            10 * level.gates.len()
        );
    }
    let rate = cleared as f64 / gates as f64;
    println!(
        "real levels 0-11: {cleared}/{gates} gates cleared ({:.1} %), {finished}/{runs} finished, \
         {loops} loop or cross their path",
        100.0 * rate
    );
    assert!(rate >= 0.95, "gate-clear rate {rate}");
}

/// Loop measures of a trial: the largest |accumulated heading change| (the sum of the
/// rotations the game actually applied, after any halving in tissue) within one stretch
/// between consecutive gates (start to first gate, gate to gate, last gate to the end), and
/// the number of self-intersections of the tip path (pairs of non-adjacent segments of the
/// polyline through the rows' tips and the final tip that cross).
fn loop_measures(level: &Level, trial: &Trial) -> (f64, usize) {
    let world = World::new(level.clone());
    let r0 = trial.rows[0];
    let mut game = skillplan::sim::needle::Game::new(
        &world,
        Needle {
            x: r0.x,
            y: r0.y,
            w: r0.w,
        },
    );
    let mut pts = vec![[r0.x, r0.y]];
    let (mut turn, mut worst) = (0.0_f64, 0.0_f64);
    let mut next = game.next_gate();
    for r in &trial.rows {
        let t = game.tick(r.movement, r.rotation);
        turn += t.rotation;
        worst = worst.max(turn.abs());
        if game.next_gate() != next {
            next = game.next_gate();
            turn = 0.0;
        }
        pts.push([game.needle.x, game.needle.y]);
    }
    pts.dedup();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut crossings = 0;
    for i in 0..pts.len().saturating_sub(1) {
        let (p, q) = (pts[i], pts[i + 1]);
        for j in i + 2..pts.len() - 1 {
            let (a, b) = (pts[j], pts[j + 1]);
            let (d1, d2) = (cross(p, q, a), cross(p, q, b));
            let (d3, d4) = (cross(a, b, p), cross(a, b, q));
            if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
                crossings += 1;
            }
        }
    }
    (worst, crossings)
}

#[test]
fn demonstrator_does_not_loop() {
    // The case that used to loop: a first gate close to the start and below it.
    let level = random_level(&cfg(2), 3).unwrap();
    let trial = demonstrate(&level, RANDOM_START, &DemoConfig::default(), 3);
    let (turn, crossings) = loop_measures(&level, &trial);
    println!("seed 3 with 2 blobs: largest turn {turn:.2} rad, {crossings} self-intersections");
    // The old pure-pursuit demonstrator turned 6.66 rad here and crossed its path once.
    assert!(turn < 1.5 * PI && crossings == 0, "{turn} {crossings}");
    let (mut looped, mut crossed, mut worst) = (0, 0, 0.0_f64);
    for obstacles in [0, 2] {
        for seed in 0..50 {
            let level = random_level(&cfg(obstacles), seed).unwrap();
            for s in [seed, seed + 1000] {
                let trial = demonstrate(&level, RANDOM_START, &DemoConfig::default(), s);
                let (turn, crossings) = loop_measures(&level, &trial);
                worst = worst.max(turn);
                if turn > 1.5 * PI {
                    looped += 1;
                    println!("obstacles {obstacles} level {seed} demo seed {s}: turn {turn:.2}");
                }
                if crossings > 0 {
                    crossed += 1;
                    println!(
                        "obstacles {obstacles} level {seed} demo seed {s}: {crossings} crossings"
                    );
                }
            }
        }
    }
    println!(
        "200 trials on 100 random levels: {looped} turn more than 1.5 pi between gates, \
         {crossed} cross their own path; largest turn {worst:.2} rad"
    );
    assert_eq!((looped, crossed), (0, 0));
}

#[test]
fn by_default_levels_follow_the_placement_rule_alone() {
    use skillplan::sim::needle::generate::{checked_draw, demonstrator_solves};
    // A default level is its seed's first draw that passes the placement rule, whether the
    // demonstrator solves it or not: some it does not (the old filter would have redrawn
    // them), and the old filter's level differs there.
    let mut unsolved = 0;
    for seed in 0..60 {
        let (level, n) = random_level_with_attempts(&cfg(2), seed).unwrap();
        assert_eq!(checked_draw(&cfg(2), seed, n - 1), Some(level.clone()));
        assert!((0..n - 1).all(|k| checked_draw(&cfg(2), seed, k).is_none()));
        if !demonstrator_solves(&level, RANDOM_START, seed) {
            unsolved += 1;
            let old = RandomLevelConfig {
                solvable_by_demo: true,
                ..cfg(2)
            };
            assert_ne!(random_level(&old, seed).unwrap(), level);
        }
    }
    assert!(
        unsolved > 0,
        "every default level was demonstrator-solvable"
    );
}
