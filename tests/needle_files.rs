//! Needle Master level and trial files: round trips and malformed files.

mod common;

use skillplan::sim::Error;
use skillplan::sim::needle::game::{Game, GateStatus, Needle, World};
use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::{Gate, Level, Surface, Trial, TrialRow};
use std::f64::consts::PI;

const LEVEL: &str = "Dimensions: 1920,1080
Gates: 1
GatePos: 0.3,0.5,1.5707963267948966
GateX: 705.6,705.6,446.4,446.4
GateY: 756.0,324.0,324.0,756.0
TopX: 705.6,705.6,446.4,446.4
TopY: 756.0,716.0,716.0,756.0
BottomX: 705.6,705.6,446.4,446.4
BottomY: 324.0,364.0,364.0,324.0
Surfaces: 1
IsDeepTissue: false
SurfaceX: 1000.0,1400.0,1400.0,1000.0
SurfaceY: 100.0,100.0,900.0,900.0
";

fn parse_err(text: &str) -> (usize, String) {
    match Level::parse(text, "bad_level.txt") {
        Err(Error::Parse {
            line,
            message,
            path,
        }) => {
            assert_eq!(path.to_str(), Some("bad_level.txt"));
            (line, message)
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn level_text_round_trips_and_shared_levels_reparse_to_the_same_data() {
    let l = Level::parse(LEVEL, "x").unwrap();
    assert_eq!(Level::parse(&l.to_text(), "y").unwrap(), l);
    assert_eq!(l.to_text(), LEVEL);
    if let Some(dir) = common::needle_data() {
        for i in 0..13 {
            let l = Level::load(dir.join(format!("environment_{i}.txt"))).unwrap();
            assert_eq!(Level::parse(&l.to_text(), "again").unwrap(), l, "level {i}");
        }
    }
}

#[test]
fn malformed_levels_name_the_line() {
    let replace = |from: &str, to: &str| LEVEL.replacen(from, to, 1);
    let cases = [
        (
            replace("Gates: 1", "Gates: 2"),
            10,
            "expected a \"GatePos\" line",
        ),
        (
            replace("GateX: 705.6,705.6,446.4,446.4", "GateX: 705.6,705.6,446.4"),
            4,
            "expected 4 values, found 3",
        ),
        (
            replace("TopY: 756.0,716.0", "TopY: 756.0,abc"),
            7,
            "not a number: \"abc\"",
        ),
        (
            replace(
                "GateY: 756.0,324.0,324.0,756.0",
                "GateY: 756.0,324.0,324.0,700.0",
            ),
            4,
            "not a rectangle",
        ),
        (
            replace(
                "SurfaceY: 100.0,100.0,900.0,900.0",
                "SurfaceY: 100.0,100.0,900.0",
            ),
            12,
            "4 x values but 3 y values",
        ),
        (
            replace("IsDeepTissue: false", "IsDeepTissue: maybe"),
            11,
            "true or false",
        ),
        (format!("{LEVEL}Surfaces: 0\n"), 14, "unexpected extra line"),
        (
            LEVEL.lines().take(12).collect::<Vec<_>>().join("\n"),
            12,
            "file ends where a \"SurfaceY\" line",
        ),
        (
            replace("Dimensions: 1920,1080", "Dimension: 1920,1080"),
            1,
            "expected a \"Dimensions\" line",
        ),
    ];
    for (text, line, msg) in cases {
        let (l, m) = parse_err(&text);
        assert_eq!(l, line, "{m}");
        assert!(m.contains(msg), "{m:?} lacks {msg:?}");
    }
    let e = Level::load("no/such/environment_99.txt").unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("environment_99.txt"));
}

#[test]
fn trials_round_trip_bit_for_bit_and_malformed_trials_name_the_line() {
    let t = Trial {
        rows: vec![
            TrialRow {
                t_ms: 973,
                x: 96.0,
                y: 108.0,
                w: PI,
                movement: -2.9907836914062496,
                rotation: 0.034299202333199004,
            },
            TrialRow {
                t_ms: 994,
                x: 98.98902,
                y: 108.10256,
                w: 3.175891855922992,
                movement: -1e-300,
                rotation: -0.0,
            },
        ],
    };
    let back = Trial::parse(&t.to_text(), "t.csv").unwrap();
    let bits = |t: &Trial| {
        t.rows
            .iter()
            .flat_map(|r| [r.x, r.y, r.w, r.movement, r.rotation])
            .map(f64::to_bits)
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&back), bits(&t));
    for (text, line, msg) in [
        ("", 0, "no rows"),
        ("1,2,3,4,5\n", 1, "expected 6 fields"),
        ("1,2,3,4,5,6\n2,2,x,4,5,6\n", 2, "y is not a number"),
        ("1.5,2,3,4,5,6\n", 1, "t_ms is not a whole number"),
        ("1,2,3,4,5,inf\n", 1, "rotation is not finite"),
    ] {
        match Trial::parse(text, "trial_1_2.csv") {
            Err(Error::Parse {
                line: l, message, ..
            }) => {
                assert_eq!(l, line, "{message}");
                assert!(message.contains(msg), "{message:?} lacks {msg:?}");
            }
            other => panic!("expected a parse error for {text:?}, got {other:?}"),
        }
    }
    assert_eq!(Trial::level_of("dir/trial_10_1445267284640.csv"), Some(10));
    assert_eq!(Trial::level_of("dir/environment_10.txt"), None);
}

#[test]
fn tissue_halves_rotation_and_takes_the_0_02_rule_damage() {
    let level = Level::parse(LEVEL, "x").unwrap();
    let world = World::new(level);
    // Inside the tissue square (x 1000..1400, screen y 180..980), heading right.
    let mut g = Game::new(
        &world,
        Needle {
            x: 1100.0,
            y: 500.0,
            w: PI,
        },
    );
    let t = g.tick(-100.0, 0.05);
    // Not clipped to 75 in tissue; rotation halved to 0.025 > 0.01: damage 100 (0.025 - 0.01)
    // = 1.5, rotation set to 0.02.
    assert_eq!(t.movement, -100.0);
    assert!((t.rotation - 0.02).abs() < 1e-15 && (t.damage - 1.5).abs() < 1e-12);
    assert!((g.needle.w - (PI + 0.02)).abs() < 1e-15);
    assert!((g.needle.x - (1100.0 - 100.0 * (PI + 0.02).cos())).abs() < 1e-9);
    // Small rotations are only halved; outside tissue movement is clipped to 75.
    let t = g.tick(-10.0, 0.015);
    assert!((t.rotation - 0.0075).abs() < 1e-15 && t.damage == 0.0);
    let mut g = Game::new(
        &world,
        Needle {
            x: 100.0,
            y: 100.0,
            w: PI,
        },
    );
    let t = g.tick(-100.0, 0.0);
    assert_eq!(t.movement, -75.0);
    assert!((g.needle.x - 175.0).abs() < 1e-9);
}

#[test]
fn gates_are_entered_passed_or_broken_as_the_rules_say() {
    let world = World::new(Level::parse(LEVEL, "x").unwrap());
    // Straight through the middle of the gate (y = 540): entered, then passed.
    let mut g = Game::new(
        &world,
        Needle {
            x: 300.0,
            y: 540.0,
            w: PI,
        },
    );
    for _ in 0..60 {
        g.tick(-10.0, 0.0);
    }
    assert_eq!(g.gates, vec![GateStatus::Passed]);
    // Through the "top" bar (screen y 716..756): broken, never passed.
    let mut g = Game::new(
        &world,
        Needle {
            x: 300.0,
            y: 740.0,
            w: PI,
        },
    );
    for _ in 0..40 {
        g.tick(-10.0, 0.0);
    }
    assert_eq!(g.gates, vec![GateStatus::Failed]);
    let o = g.outcome(1000.0);
    // The bar test comes first, so the gate was never entered.
    assert_eq!(
        (o.gates_entered, o.gates_cleared, o.gates_broken),
        (0, 0, 1)
    );
    // A gate built by the game's geometry equals the one in the file.
    let built = Gate::new([0.3, 0.5], PI / 2.0, 4.0, 1920.0, 1080.0);
    assert!(
        built
            .corners
            .iter()
            .flatten()
            .zip(world.level.gates[0].corners.iter().flatten())
            .all(|(a, b)| (a - b).abs() < 1e-9)
    );
    let _ = Surface {
        deep: false,
        vertices_up: vec![],
    };
}

#[test]
fn hand_derived_outcomes_of_real_trials() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    let run = |level: usize, name: &str| {
        let world = World::new(Level::load(dir.join(format!("environment_{level}.txt"))).unwrap());
        let trial = Trial::load(dir.join(name)).unwrap();
        (replay(&world, &trial), trial)
    };
    // Level 0 has no gates: gate score 1000; score = 1000 - 50 * path + time score.
    let (r, t) = run(0, "trial_0_1445267197347.csv");
    let rows = &t.rows;
    let mut path = 0.0;
    for k in 1..rows.len() {
        path += ((rows[k].x - rows[k - 1].x) / 1920.0).hypot((rows[k].y - rows[k - 1].y) / 1080.0);
    }
    // The final move of the last row, along its new heading.
    let last = rows[rows.len() - 1];
    let w = last.w + last.rotation;
    path += (last.movement.clamp(-75.0, 75.0) * w.cos() / 1920.0)
        .hypot(last.movement.clamp(-75.0, 75.0) * w.sin() / 1080.0);
    let elapsed = last.t_ms as f64 + 20.0;
    let time = if elapsed < 5000.0 {
        1000.0
    } else {
        1000.0 * (10000.0 - elapsed) / 5000.0
    };
    let want = 1000.0 - 50.0 * path + time;
    assert!(
        (r.outcome.score - want).abs() < 1e-4,
        "{:?} vs {want} (path {path}, elapsed {elapsed})",
        r.outcome
    );
    assert!(r.outcome.finished && r.outcome.gates_entered == 0 && r.outcome.damage == 0.0);
    // Level 10's gate spans screen y 588.6..858.6 at x 879..1041; this trial's tip stays
    // near y 350 there: the gate is never entered, and the level still finishes.
    let (r, t) = run(10, "trial_10_1445267377876.csv");
    let near: Vec<f64> = t
        .rows
        .iter()
        .filter(|r| r.x > 879.0 && r.x < 1041.0)
        .map(|r| r.y)
        .collect();
    assert!(!near.is_empty() && near.iter().all(|&y| y < 588.6));
    assert_eq!(
        (
            r.outcome.gates_entered,
            r.outcome.gates_cleared,
            r.outcome.finished
        ),
        (0, 0, true)
    );
    // Level 12: this (only) trial hits the second gate's bar and stops short of the edge.
    let (r, _) = run(12, "trial_12_1445267298761.csv");
    assert_eq!(
        (
            r.outcome.gates_cleared,
            r.outcome.gates_broken,
            r.outcome.finished
        ),
        (0, 1, false)
    );
    assert!(r.outcome.damage > 0.0);
}

#[test]
fn folder_loader_takes_the_mcap_reader_as_a_callback() {
    // The needle reads level and trial files; MCAP files go to the reader it is given (the
    // needle never depends on `record`: `record::needle::load_demonstrations` passes its
    // own reader, see tests/record.rs).
    use skillplan::sim::needle::skills::{load_csv_demonstrations, load_demonstrations_with};
    let dir = std::env::temp_dir().join(format!("skillplan-needle-folder-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let level = Level::parse(LEVEL, "l.txt").unwrap();
    level.save(dir.join("environment_3.txt")).unwrap();
    let row = |t_ms, x| TrialRow {
        t_ms,
        x,
        y: 200.0,
        w: PI,
        movement: -3.0,
        rotation: 0.0,
    };
    let trial = Trial {
        rows: vec![row(0, 100.0), row(20, 103.0)],
    };
    trial.save(dir.join("trial_3_1.csv")).unwrap();
    let csv = load_csv_demonstrations(&dir, |_| true).unwrap();
    assert_eq!(csv.len(), 1);
    assert_eq!(csv[0].0, level);
    assert_eq!(csv[0].1[0].to_text(), trial.to_text());

    // An MCAP file of level 3 joins level 3 when its level is the same; the other one
    // comes last, as a level of its own.
    std::fs::write(dir.join("trial_3_2.MCAP"), b"not read by the needle").unwrap();
    std::fs::write(dir.join("other.mcap"), b"not read by the needle").unwrap();
    let mut asked = Vec::new();
    let mut other = level.clone();
    other.width = 1000.0;
    let got = load_demonstrations_with(&dir, |l| l == 3, &mut |p| {
        asked.push(p.file_name().unwrap().to_string_lossy().into_owned());
        let lv = if p.ends_with("other.mcap") {
            other.clone()
        } else {
            level.clone()
        };
        Ok((lv, trial.clone()))
    })
    .unwrap();
    assert_eq!(asked, ["other.mcap", "trial_3_2.MCAP"]);
    assert_eq!(got.len(), 2);
    assert_eq!((got[0].0 == level, got[0].1.len()), (true, 2));
    assert_eq!((got[1].0 == other, got[1].1.len()), (true, 1));
    // A level `keep` refuses leaves its MCAP file unread.
    let mut n = 0;
    load_demonstrations_with(&dir, |l| l == 4, &mut |_| {
        n += 1;
        Ok((other.clone(), trial.clone()))
    })
    .unwrap();
    assert_eq!(n, 1);

    // Without a reader an MCAP file is an error naming it.
    match load_csv_demonstrations(&dir, |_| true) {
        Err(Error::Parse { path, message, .. }) => {
            assert!(
                path.extension().unwrap().eq_ignore_ascii_case("mcap"),
                "{path:?}"
            );
            assert!(
                message.contains("record::needle::load_demonstrations"),
                "{message}"
            );
        }
        other => panic!("expected an error naming the MCAP file, got {other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
