//! Replaying recorded trials in the simulator.

use serde::{Deserialize, Serialize};

use super::game::{Game, Needle, Outcome, TICK_MS, World};
use super::trial::Trial;

/// What a replay found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    /// Ticks replayed (rows of the trial).
    pub steps: usize,
    /// Largest distance, in pixels, between a recorded state and the state the simulator
    /// reaches from the previous *recorded* state with its recorded commands.
    pub max_deviation_px: f64,
    /// Largest distance between a recorded state and the simulator's own trajectory played
    /// from the first row (drift accumulated over the whole trial).
    pub max_drift_px: f64,
    /// The outcome of the simulator's own play of the recorded commands.
    pub outcome: Outcome,
}

/// Replays `trial` in `world`: once from its first row with the recorded commands, and
/// independently one step at a time from each recorded state. A trial without rows plays
/// nothing: 0 steps, and the outcome of a needle left at the level's start.
pub fn replay(world: &World, trial: &Trial) -> ReplayReport {
    let rows = &trial.rows;
    if rows.is_empty() {
        let (x, y, w) = world.level.start();
        return ReplayReport {
            steps: 0,
            max_deviation_px: 0.0,
            max_drift_px: 0.0,
            outcome: Game::new(world, Needle { x, y, w }).outcome(0.0),
        };
    }
    let needle = |k: usize| Needle {
        x: rows[k].x,
        y: rows[k].y,
        w: rows[k].w,
    };
    let dist = |a: &Needle, b: &Needle| (a.x - b.x).hypot(a.y - b.y);
    let mut max_dev: f64 = 0.0;
    for k in 0..rows.len().saturating_sub(1) {
        let mut g = Game::new(world, needle(k));
        g.tick(rows[k].movement, rows[k].rotation);
        max_dev = max_dev.max(dist(&g.needle, &needle(k + 1)));
    }
    let mut game = Game::new(world, needle(0));
    let mut drift: f64 = 0.0;
    for (k, r) in rows.iter().enumerate() {
        drift = drift.max(dist(&game.needle, &needle(k)));
        game.tick(r.movement, r.rotation);
    }
    let elapsed = rows.last().map_or(0.0, |r| r.t_ms as f64 + TICK_MS);
    ReplayReport {
        steps: rows.len(),
        max_deviation_px: max_dev,
        max_drift_px: drift,
        outcome: game.outcome(elapsed),
    }
}
