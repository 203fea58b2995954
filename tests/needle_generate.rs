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

// --- Tissue levels -----------------------------------------------------------------------------

mod tissue {
    use std::f64::consts::PI;

    use skillplan::sim::Error;
    use skillplan::sim::needle::generate::{
        TissueLevelConfig, tissue_checked_draw, tissue_level, tissue_level_with_attempts,
    };
    use skillplan::sim::needle::{Gate, Level};

    type P = [f64; 2];

    // Geometry written afresh for the tests (even-odd crossing and segment tests, not the
    // generator's separating axes).

    /// Even-odd crossing test.
    fn inside(p: P, poly: &[P]) -> bool {
        let mut c = false;
        let mut j = poly.len() - 1;
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[j]);
            if (a[1] > p[1]) != (b[1] > p[1])
                && p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            {
                c = !c;
            }
            j = i;
        }
        c
    }

    fn point_segment(p: P, a: P, b: P) -> f64 {
        let ab = [b[0] - a[0], b[1] - a[1]];
        let t = (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1]))
            .clamp(0.0, 1.0);
        (p[0] - a[0] - t * ab[0]).hypot(p[1] - a[1] - t * ab[1])
    }

    fn orient(a: P, b: P, c: P) -> f64 {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    }

    fn segments_cross(a: P, b: P, c: P, d: P) -> bool {
        let (d1, d2) = (orient(a, b, c), orient(a, b, d));
        let (d3, d4) = (orient(c, d, a), orient(c, d, b));
        d1 * d2 <= 0.0 && d3 * d4 <= 0.0
    }

    fn edges(poly: &[P]) -> impl Iterator<Item = (P, P)> + '_ {
        (0..poly.len()).map(move |i| (poly[i], poly[(i + 1) % poly.len()]))
    }

    fn overlap(a: &[P], b: &[P]) -> bool {
        edges(a).any(|(p, q)| edges(b).any(|(r, s)| segments_cross(p, q, r, s)))
            || inside(a[0], b)
            || inside(b[0], a)
    }

    /// Distance between two polygons (0 when they overlap).
    fn distance(a: &[P], b: &[P]) -> f64 {
        if overlap(a, b) {
            return 0.0;
        }
        let one_way = |a: &[P], b: &[P]| {
            a.iter()
                .flat_map(|&p| edges(b).map(move |(r, s)| point_segment(p, r, s)))
                .fold(f64::INFINITY, f64::min)
        };
        one_way(a, b).min(one_way(b, a))
    }

    fn point_distance(p: P, poly: &[P]) -> f64 {
        if inside(p, poly) {
            return 0.0;
        }
        edges(poly)
            .map(|(r, s)| point_segment(p, r, s))
            .fold(f64::INFINITY, f64::min)
    }

    /// The gate's long axis `e`, from its angle.
    fn axis(g: &Gate) -> P {
        [g.angle.cos(), g.angle.sin()]
    }

    /// `|s| <= a` along the gate's axis, `|t| <= b` across it, about its centre.
    fn gate_box(g: &Gate, a: f64, b: f64) -> Vec<P> {
        let (c, e) = (g.centre(), axis(g));
        let n = [-e[1], e[0]];
        let p = |s: f64, t: f64| [c[0] + s * e[0] + t * n[0], c[1] + s * e[1] + t * n[1]];
        vec![p(-a, -b), p(a, -b), p(a, b), p(-a, b)]
    }

    /// The approach: half a gate length before and after the gate across it.
    fn approach(g: &Gate) -> Vec<P> {
        gate_box(g, g.length() / 2.0, g.width() / 2.0 + g.length() / 2.0)
    }

    fn screen(l: &Level, s: &skillplan::sim::needle::Surface) -> Vec<P> {
        s.screen_polygon(l.height)
    }

    const START: P = [150.0, 130.0];

    #[test]
    fn the_tests_geometry_is_right_on_known_shapes() {
        let square = |x: f64, y: f64, s: f64| vec![[x, y], [x + s, y], [x + s, y + s], [x, y + s]];
        let a = square(0.0, 0.0, 10.0);
        assert!(inside([5.0, 5.0], &a) && !inside([15.0, 5.0], &a));
        assert_eq!(distance(&a, &square(13.0, 14.0, 5.0)), 5.0);
        assert_eq!(distance(&a, &square(5.0, 5.0, 10.0)), 0.0);
        // One inside the other, no edges crossing.
        assert!(overlap(&a, &square(2.0, 2.0, 1.0)) && overlap(&square(2.0, 2.0, 1.0), &a));
        assert_eq!(point_distance([13.0, 14.0], &a), 5.0);
        assert_eq!(point_distance([3.0, 4.0], &a), 0.0);
        // An upright gate of scale 1 at the centre: 108 x 64.8 px, approach 172.8 px across.
        let g = Gate::new([0.5, 0.5], PI / 2.0, 1.0, 1920.0, 1080.0);
        let ap = approach(&g);
        let xs = ap.iter().map(|p| p[0]);
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
        assert!((lo - (960.0 - 86.4)).abs() < 1e-9 && (hi - (960.0 + 86.4)).abs() < 1e-9);
        assert!(overlap(&ap, &square(1040.0, 530.0, 5.0)));
        assert!(!overlap(&g.corners, &square(1040.0, 530.0, 5.0)));
    }

    #[test]
    fn tissue_levels_are_deterministic_and_differ_across_seeds() {
        let cfg = TissueLevelConfig::default();
        let a = tissue_level(&cfg, 7).unwrap();
        assert_eq!(a, tissue_level(&cfg, 7).unwrap());
        assert_ne!(a, tissue_level(&cfg, 8).unwrap());
        // A level is its seed's first draw that follows the rule; some seeds redraw.
        let mut redrawn = 0;
        for seed in 0..40 {
            let (level, n) = tissue_level_with_attempts(&cfg, seed).unwrap();
            assert_eq!(tissue_checked_draw(&cfg, seed, n - 1).unwrap(), Some(level));
            assert!((0..n - 1).all(|k| tissue_checked_draw(&cfg, seed, k).unwrap().is_none()));
            redrawn += usize::from(n > 1);
        }
        assert!(redrawn > 0 && redrawn < 40, "{redrawn}");
        // The random-level generator's stream is not reused.
        use skillplan::sim::needle::generate::{RandomLevelConfig, random_level};
        let paper = random_level(&RandomLevelConfig::default(), 7).unwrap();
        assert_ne!(paper.gates[0].pos, a.gates[0].pos);
    }

    #[test]
    fn tissue_levels_follow_the_placement_rule() {
        let cfg = TissueLevelConfig::default();
        let (w, h) = (1920.0, 1080.0);
        let mut gate_counts = [0usize; 7];
        let (mut bands, mut regions) = (0, 0);
        let (mut pink_counts, mut deep_counts) = ([0usize; 3], [0usize; 4]);
        let (mut lo_scale, mut hi_scale) = (f64::INFINITY, 0.0_f64);
        let (mut lo_tilt, mut hi_tilt) = (0.0_f64, 0.0_f64);
        for seed in 0..200 {
            let l = tissue_level(&cfg, seed).unwrap();
            let at = format!("seed {seed}");
            assert_eq!((l.width, l.height), (w, h));
            // The level file round-trips unchanged.
            let back = Level::parse(&l.to_text(), "<tissue>").unwrap();
            assert_eq!(back, l, "{at}");
            assert_eq!(back.to_text(), l.to_text(), "{at}");

            let n = l.gates.len();
            assert!((3..=6).contains(&n), "{at}: {n} gates");
            gate_counts[n] += 1;
            for (i, g) in l.gates.iter().enumerate() {
                // Left to right, each in its slot of the screen.
                let x = g.centre()[0];
                let slot = |v: f64| w * (0.15 + 0.75 * (i as f64 + 0.5 + v) / n as f64);
                assert!(
                    x >= slot(-0.15) - 1e-9 && x <= slot(0.15) + 1e-9,
                    "{at}: gate {i} x {x}"
                );
                let tilt = g.angle - PI / 2.0;
                assert!(tilt.abs() <= PI / 3.0, "{at}: gate {i} angle {}", g.angle);
                (lo_tilt, hi_tilt) = (lo_tilt.min(tilt), hi_tilt.max(tilt));
                let s = g.scale(h);
                assert!((1.0 - 1e-9..=2.0 + 1e-9).contains(&s), "{at}: scale {s}");
                (lo_scale, hi_scale) = (lo_scale.min(s), hi_scale.max(s));
                assert!((g.width() / g.length() - 0.6).abs() < 1e-9);
                for p in &g.corners {
                    assert!(
                        (0.0..=w).contains(&p[0]) && (0.0..=h).contains(&p[1]),
                        "{at}: gate {i} corner {p:?} off screen"
                    );
                }
                for (j, o) in l.gates[..i].iter().enumerate() {
                    let d = distance(&g.corners, &o.corners);
                    assert!(d > 40.0, "{at}: gates {j} and {i} are {d} px apart");
                }
            }

            // Pink first, then deep.
            let n_pink = l.surfaces.iter().take_while(|s| !s.deep).count();
            assert!(l.surfaces[n_pink..].iter().all(|s| s.deep), "{at}");
            let n_deep = l.surfaces.len() - n_pink;
            assert!((1..=2).contains(&n_pink), "{at}: {n_pink} pink");
            assert!((1..=3).contains(&n_deep), "{at}: {n_deep} deep");
            pink_counts[n_pink] += 1;
            deep_counts[n_deep] += 1;

            let mut holders: Vec<Vec<usize>> = Vec::new();
            for s in &l.surfaces[..n_pink] {
                let poly = screen(&l, s);
                let d = point_distance(START, &poly);
                assert!(d > 200.0, "{at}: pink {d} px from the start");
                let k = poly.len();
                if k == 4 {
                    // A band over the whole height, 150 to 400 px wide.
                    bands += 1;
                    let ys: Vec<f64> = s.vertices_up.iter().map(|p| p[1]).collect();
                    assert!(ys.iter().all(|&y| y == 0.0 || y == h), "{at}: {ys:?}");
                    let top = (poly[1][0] - poly[0][0]).abs();
                    assert!((150.0..=400.0).contains(&top), "{at}: band width {top}");
                } else {
                    assert!((6..=8).contains(&k), "{at}: region of {k} vertices");
                    regions += 1;
                }
                let held: Vec<usize> = (0..n)
                    .filter(|&i| l.gates[i].corners.iter().all(|&p| inside(p, &poly)))
                    .collect();
                assert!(!held.is_empty(), "{at}: a pink area holds no whole gate");
                holders.push(held);
            }
            if let [a, b] = &holders[..] {
                assert!(
                    a.iter().any(|i| b.iter().any(|j| i != j)),
                    "{at}: both pink areas hold only the same gate: {a:?} {b:?}"
                );
            }
            assert!(l.gates.iter().any(|g| {
                l.surfaces[..n_pink]
                    .iter()
                    .any(|s| inside(g.centre(), &screen(&l, s)))
            }));

            for s in &l.surfaces[n_pink..] {
                let blob = screen(&l, s);
                assert!((3..=6).contains(&blob.len()), "{at}");
                for p in &blob {
                    assert!(
                        (0.0..=w).contains(&p[0]) && (0.0..=h).contains(&p[1]),
                        "{at}: blob vertex {p:?} off screen"
                    );
                }
                let d = point_distance(START, &blob);
                assert!(d > 150.0, "{at}: blob {d} px from the start");
                for (i, g) in l.gates.iter().enumerate() {
                    assert!(!overlap(&blob, &g.corners), "{at}: blob on gate {i}");
                    assert!(!overlap(&blob, &approach(g)), "{at}: blob on approach {i}");
                }
                // Beside a gate: beyond a bar along its axis, within the largest gap plus
                // the blob's own size.
                let k = blob.len() as f64;
                let c = blob
                    .iter()
                    .fold([0.0, 0.0], |a, p| [a[0] + p[0] / k, a[1] + p[1] / k]);
                let size = blob
                    .iter()
                    .flat_map(|p| blob.iter().map(|q| (p[0] - q[0]).hypot(p[1] - q[1])))
                    .fold(0.0, f64::max);
                let beside = l.gates.iter().any(|g| {
                    let (gc, e) = (g.centre(), axis(g));
                    let along = (c[0] - gc[0]) * e[0] + (c[1] - gc[1]) * e[1];
                    let d = distance(&blob, &g.corners);
                    along.abs() > g.length() / 2.0 && (10.0 - 1e-6..=60.0 + size).contains(&d)
                });
                assert!(beside, "{at}: a blob is beside no gate");
            }
        }
        println!(
            "gate counts {gate_counts:?}, pink areas {pink_counts:?}, blobs {deep_counts:?}, \
             {bands} bands and {regions} regions, scales {lo_scale:.3}..{hi_scale:.3}, \
             tilts {lo_tilt:.3}..{hi_tilt:.3}"
        );
        assert!(gate_counts[3..].iter().all(|&c| c > 0), "{gate_counts:?}");
        assert!(pink_counts[1..].iter().all(|&c| c > 0), "{pink_counts:?}");
        assert!(deep_counts[1..].iter().all(|&c| c > 0), "{deep_counts:?}");
        assert!(bands > 0 && regions > 0);
        assert!(lo_scale < 1.05 && hi_scale > 1.95, "{lo_scale} {hi_scale}");
        assert!(lo_tilt < -0.9 && hi_tilt > 0.9, "{lo_tilt} {hi_tilt}");
    }

    #[test]
    fn tissue_level_settings_are_obeyed() {
        // Fixed count, angle and scale on another screen.
        let cfg = TissueLevelConfig {
            width: 1280.0,
            height: 720.0,
            min_gates: 4,
            max_gates: 4,
            max_angle: 0.0,
            min_scale: 1.5,
            max_scale: 1.5,
            ..TissueLevelConfig::default()
        };
        for seed in 0..20 {
            let l = tissue_level(&cfg, seed).unwrap();
            assert_eq!((l.width, l.height, l.gates.len()), (1280.0, 720.0, 4));
            for g in &l.gates {
                assert_eq!(g.angle, PI / 2.0);
                assert!((g.length() - 0.1 * 720.0 * 1.5).abs() < 1e-9);
            }
        }
        // One gate: one pink area and one blob, both about it.
        let one = TissueLevelConfig {
            min_gates: 1,
            max_gates: 1,
            ..TissueLevelConfig::default()
        };
        let l = tissue_level(&one, 3).unwrap();
        assert_eq!(l.gates.len(), 1);
        assert_eq!(
            l.surfaces.iter().map(|s| s.deep).collect::<Vec<_>>(),
            [false, true]
        );
    }

    #[test]
    fn bad_tissue_settings_name_the_field() {
        let d = TissueLevelConfig::default;
        let cases: Vec<(TissueLevelConfig, &str)> = vec![
            (TissueLevelConfig { width: -1.0, ..d() }, "width"),
            (
                TissueLevelConfig {
                    width: f64::NAN,
                    ..d()
                },
                "width",
            ),
            (TissueLevelConfig { height: 0.0, ..d() }, "height"),
            (
                TissueLevelConfig {
                    height: f64::INFINITY,
                    ..d()
                },
                "height",
            ),
            (
                TissueLevelConfig {
                    max_gates: 0,
                    min_gates: 0,
                    ..d()
                },
                "max_gates",
            ),
            (
                TissueLevelConfig {
                    min_gates: 0,
                    ..d()
                },
                "min_gates",
            ),
            (
                TissueLevelConfig {
                    min_gates: 7,
                    ..d()
                },
                "min_gates",
            ),
            (
                TissueLevelConfig {
                    max_angle: PI / 2.0,
                    ..d()
                },
                "max_angle",
            ),
            (
                TissueLevelConfig {
                    max_angle: -0.1,
                    ..d()
                },
                "max_angle",
            ),
            (
                TissueLevelConfig {
                    max_angle: f64::NAN,
                    ..d()
                },
                "max_angle",
            ),
            (
                TissueLevelConfig {
                    min_scale: 0.0,
                    ..d()
                },
                "min_scale",
            ),
            (
                TissueLevelConfig {
                    min_scale: f64::NAN,
                    ..d()
                },
                "min_scale",
            ),
            (
                TissueLevelConfig {
                    max_scale: 0.5,
                    ..d()
                },
                "max_scale",
            ),
            (
                TissueLevelConfig {
                    max_scale: f64::INFINITY,
                    ..d()
                },
                "max_scale",
            ),
            // Six gates of scale 6 (648 px long) cannot fit: every draw is rejected.
            (
                TissueLevelConfig {
                    min_gates: 6,
                    min_scale: 6.0,
                    max_scale: 6.0,
                    max_attempts: 5,
                    ..d()
                },
                "max_attempts",
            ),
            (
                TissueLevelConfig {
                    max_attempts: 0,
                    ..d()
                },
                "max_attempts",
            ),
        ];
        for (cfg, want) in cases {
            match tissue_level(&cfg, 1) {
                Err(Error::Invalid { field, reason }) => {
                    assert_eq!(field, format!("TissueLevelConfig::{want}"), "{reason}");
                }
                other => panic!("{cfg:?}: expected Invalid {want}, got {other:?}"),
            }
            if want != "max_attempts" {
                assert!(matches!(
                    tissue_checked_draw(&cfg, 1, 0),
                    Err(Error::Invalid { .. })
                ));
            }
        }
        let e = tissue_level(
            &TissueLevelConfig {
                min_gates: 6,
                min_scale: 6.0,
                max_scale: 6.0,
                max_attempts: 5,
                ..d()
            },
            1,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("5 attempts"), "{e}");
    }
}
