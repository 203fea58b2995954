//! Replay of the shared real Needle Master trials.

mod common;

use skillplan::sim::needle::replay::replay;
use skillplan::sim::needle::{Level, Trial, World};

#[test]
fn every_human_trial_replays_step_by_step_within_a_thousandth_of_a_pixel() {
    let Some(dir) = common::needle_data() else {
        return;
    };
    let mut trials: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .collect();
    trials.sort();
    assert_eq!(trials.len(), 40);
    for path in &trials {
        let l = Trial::level_of(path).unwrap();
        let world = World::new(Level::load(dir.join(format!("environment_{l}.txt"))).unwrap());
        let trial = Trial::load(path).unwrap();
        let r = replay(&world, &trial);
        println!(
            "{} steps {} dev {:.2e} drift {:.2e} {:?}",
            path.file_name().unwrap().to_string_lossy(),
            r.steps,
            r.max_deviation_px,
            r.max_drift_px,
            r.outcome
        );
        assert!(
            r.max_deviation_px < 1e-3,
            "{}: {}",
            path.display(),
            r.max_deviation_px
        );
    }
}

fn level(l: usize) -> Option<World> {
    let dir = common::needle_data()?;
    Some(World::new(
        Level::load(dir.join(format!("environment_{l}.txt"))).unwrap(),
    ))
}

/// Level 6 (shared): one tissue surface below a zigzag through screen points (960, 270) and
/// (1440, 810), and one upright gate with corners at x 862.8 and 1057.2, y 378 and 702 (its
/// bars: y 378-408 and 672-702).
#[test]
fn tips_within_a_pixel_of_an_edge_are_decided_at_the_pixel_centre() {
    use skillplan::sim::needle::game::{GateStatus, Medium, Needle};
    let Some(world) = level(6) else {
        return;
    };
    // The edge from (960, 270) to (1440, 810): y = 270 + 1.125 (x - 960), tissue below it.
    // A tip at (1200.1, 540.9) is below the edge (540.11 there) but its pixel's centre
    // (1200.5, 540.5) is above (540.56): air, as the game has it. At (1200.1, 541.2) the
    // centre (1200.5, 541.5) is below: tissue.
    assert_eq!(world.medium(1200.1, 540.9), Medium::Air);
    assert_eq!(world.medium(1200.1, 541.2), Medium::Tissue(0));
    // Pixels are floored, not truncated: a tip left of the screen at x = -0.4 is in pixel
    // -1 (centre -0.5), outside the tissue, which starts at x = 0.
    assert_eq!(world.medium(-0.4, 1000.0), Medium::Air);
    assert_eq!(world.medium(0.4, 1000.0), Medium::Tissue(0));
    let status = |x: f64, y: f64| {
        let mut g = skillplan::sim::needle::Game::new(&world, Needle { x, y, w: 3.0 });
        g.update_gates();
        g.gates[0]
    };
    // x = 862.9 is inside the gate's edge at 862.8, its pixel centre 862.5 is not.
    assert_eq!(status(862.9, 540.0), GateStatus::Untouched);
    assert_eq!(status(863.0, 540.0), GateStatus::Entered);
    assert_eq!(status(1057.1, 540.0), GateStatus::Untouched);
    assert_eq!(status(1056.9, 540.0), GateStatus::Entered);
    // The top bar ends at y = 702: a tip at 701.8 (centre 701.5) breaks the gate, one at
    // 702.1 (centre 702.5) touches nothing.
    assert_eq!(status(960.0, 701.8), GateStatus::Failed);
    assert_eq!(status(960.0, 702.1), GateStatus::Untouched);
}

#[test]
fn a_gate_entered_and_then_broken_counts_as_entered() {
    use skillplan::sim::needle::game::{GateStatus, Needle};
    let Some(world) = level(6) else {
        return;
    };
    // The tip inside level 6's gate while it is next, then in its top bar (the gate lies
    // in tissue, where the game would turn the needle slowly: the tip is placed).
    let mut g = skillplan::sim::needle::Game::new(
        &world,
        Needle {
            x: 880.0,
            y: 600.0,
            w: std::f64::consts::PI,
        },
    );
    g.update_gates();
    assert_eq!(g.gates[0], GateStatus::Entered);
    g.needle.y = 690.0;
    g.update_gates();
    assert_eq!(g.gates[0], GateStatus::Failed);
    let o = g.outcome(0.0);
    assert_eq!(
        (o.gates_entered, o.gates_cleared, o.gates_broken),
        (1, 0, 1)
    );
}

#[test]
fn a_trial_whose_last_move_leaves_the_screen_is_finished() {
    // The recorded files go on for a few rows past the right edge. Cut each finished one
    // before the first row past the edge: its last row is then a pre-move state whose
    // command carries the tip past W, as when the game stops writing, and the level is
    // finished; one row shorter, it is not.
    let Some(dir) = common::needle_data() else {
        return;
    };
    let mut cut = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "csv") {
            continue;
        }
        let l = Trial::level_of(&path).unwrap();
        let world = level(l).unwrap();
        let trial = Trial::load(&path).unwrap();
        if !replay(&world, &trial).outcome.finished {
            continue;
        }
        let k = trial
            .rows
            .iter()
            .position(|r| r.x > world.level.width)
            .unwrap();
        let short = Trial {
            rows: trial.rows[..k].to_vec(),
        };
        assert!(short.rows.last().unwrap().x <= world.level.width);
        assert!(
            replay(&world, &short).outcome.finished,
            "{}",
            path.display()
        );
        let shorter = Trial {
            rows: trial.rows[..k - 1].to_vec(),
        };
        assert!(
            !replay(&world, &shorter).outcome.finished,
            "{}",
            path.display()
        );
        cut += 1;
    }
    assert!(cut >= 30, "{cut} finished trials");
}

#[test]
fn the_next_gate_is_the_one_before_the_tick() {
    use skillplan::sim::needle::game::{GateStatus, Needle};
    use skillplan::sim::needle::level::Gate;
    // As the game's frame does it: NEXT is fixed before the gates are updated. Two upright
    // gates side by side (x 927.6-992.4 and 1023.6-1088.4, no tissue); the tip inside the
    // first, then one move to x = 1050: the first is passed, the second was not next
    // during that tick and is not entered yet; one more tick inside it enters it.
    let mut level = Level::empty(1920.0, 1080.0);
    for fx in [0.5, 0.55] {
        level.gates.push(Gate::new(
            [fx, 0.5],
            std::f64::consts::FRAC_PI_2,
            1.0,
            1920.0,
            1080.0,
        ));
    }
    let world = World::new(level);
    let mut g = skillplan::sim::needle::Game::new(
        &world,
        Needle {
            x: 960.0,
            y: 540.0,
            w: std::f64::consts::PI,
        },
    );
    g.update_gates();
    assert_eq!(g.gates, [GateStatus::Entered, GateStatus::Untouched]);
    g.tick(-90.0, 0.0);
    assert_eq!(g.gates, [GateStatus::Passed, GateStatus::Untouched]);
    g.tick(-10.0, 0.0);
    assert_eq!(g.gates, [GateStatus::Passed, GateStatus::Entered]);
    g.tick(-60.0, 0.0);
    assert_eq!(g.gates, [GateStatus::Passed, GateStatus::Passed]);
    let o = g.outcome(0.0);
    assert_eq!((o.gates_entered, o.gates_cleared), (2, 2));
}
