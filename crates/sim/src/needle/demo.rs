//! A scripted demonstrator: a simulated finger that plays any level like a person.
//!
//! The commands are formed as the game forms them from finger motion: the finger moves
//! `d` pixels at an angle `a` to the needle, and the game sends `movement = -d` (forward is
//! negative) and `rotation = sin(a) / 15`, so `|rotation| <= 1/15` always.
//!
//! Steering is pure pursuit: for the next gate the finger follows the line through the
//! gate's centre along its crossing direction (the gate normal pointing right, toward +x;
//! for gates whose normal is nearly vertical, the normal pointing away from where the
//! needle comes from). When the needle is not behind the gate far enough to line up, it
//! first aims at an approach point `approach_px` before the centre. After the last gate it
//! heads off the right edge. Each tick the intended command is checked by a short
//! closed-loop look-ahead in the game itself: if that would touch deep tissue, a bar of a
//! gate not yet passed, or leave the screen, the finger instead holds the safest constant
//! turn closest to its intention (it steers around). Inside normal tissue the rotation is
//! kept at `|rotation| <= tissue_rotation` (< 0.02, so the halved rotation does no damage).
//!
//! Human-like variation, all from the stream `rng::stream(seed, DEMO_STREAM, 0, 0)`: a
//! per-trial base speed and pursuit look-ahead, a slow sinusoidal and random-walk change of
//! speed, slowing down in sharp turns, noise on the finger angle, and occasional
//! corrections (a short over-steer the pursuit then takes back).

use std::f64::consts::PI;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use skillplan_core::rng;

use super::game::{Game, GateStatus, Medium, Needle, TICK_MS, World};
use super::level::{Level, P2};
use super::trial::{Trial, TrialRow};

/// Second word of the demonstrator's random stream (`rng::stream(seed, DEMO_STREAM, 0, 0)`).
pub const DEMO_STREAM: u64 = skillplan_core::rng::domain::NEEDLE_DEMO;

/// The largest rotation a finger produces, `1/15` rad per tick.
pub const MAX_FINGER_ROTATION: f64 = 1.0 / 15.0;

/// Settings of the demonstrator.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoConfig {
    /// Range of the per-trial base speed, pixels per tick (drawn uniformly).
    pub speed: (f64, f64),
    /// Limits of the speed at any tick, pixels per tick.
    pub speed_limits: (f64, f64),
    /// Relative amplitude of the slow speed variation within a trial.
    pub speed_wobble: f64,
    /// Pure-pursuit look-ahead, pixels (scaled per trial by a factor in 0.85..1.15).
    pub lookahead_px: f64,
    /// Distance before a gate's centre at which the needle lines up, pixels.
    pub approach_px: f64,
    /// Standard deviation of the finger-angle noise, radians.
    pub angle_noise: f64,
    /// Probability per tick of starting a correction (a short over-steer).
    pub correction_rate: f64,
    /// Largest |rotation| inside normal tissue (below 0.02 so that no damage is done).
    pub tissue_rotation: f64,
    /// Ticks of the safety look-ahead.
    pub safety_ticks: usize,
    /// Step budget: the trial stops after this many ticks.
    pub max_ticks: usize,
    /// Range of the first row's time, milliseconds.
    pub start_ms: (i64, i64),
}

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            speed: (7.0, 10.5),
            speed_limits: (5.0, 12.0),
            speed_wobble: 0.12,
            lookahead_px: 170.0,
            approach_px: 230.0,
            angle_noise: 0.04,
            correction_rate: 0.01,
            tissue_rotation: 0.0195,
            safety_ticks: 40,
            max_ticks: 2000,
            start_ms: (500, 1000),
        }
    }
}

fn wrap(a: f64) -> f64 {
    super::level::wrap_pi(a)
}

/// How the pilot approaches its current gate.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Aim at the approach point before the gate.
    Approach,
    /// Follow the crossing line through the gate's centre.
    Line,
}

/// The deterministic part of the finger: pure pursuit through the gates and off the edge.
#[derive(Clone, Debug)]
struct Pilot {
    lookahead: f64,
    tissue_rotation: f64,
    /// The gate being steered for and the mode for it.
    target: Option<(usize, Mode)>,
    /// Crossing directions, one per gate (screen, unit).
    normals: Vec<P2>,
    /// Approach distances, one per gate: `approach_px`, or more so that the approach point
    /// lies outside normal tissue (where the needle turns slowly).
    approaches: Vec<f64>,
}

impl Pilot {
    fn new(level: &Level, start: Needle, lookahead: f64, approach: f64, tissue: f64) -> Self {
        let mut from = [start.x, start.y];
        let normals: Vec<P2> = level
            .gates
            .iter()
            .map(|g| {
                let c = g.centre();
                let mut n = [g.angle.sin(), -g.angle.cos()];
                if n[0].abs() >= 0.5 {
                    if n[0] < 0.0 {
                        n = [-n[0], -n[1]];
                    }
                } else if (c[0] - from[0]) * n[0] + (c[1] - from[1]) * n[1] < 0.0 {
                    n = [-n[0], -n[1]];
                }
                from = c;
                n
            })
            .collect();
        let world = World::new(level.clone());
        let approaches = level
            .gates
            .iter()
            .zip(&normals)
            .map(|(g, n)| {
                let c = g.centre();
                let at = |t: f64| world.medium(c[0] - t * n[0], c[1] - t * n[1]);
                let mut t = approach;
                while matches!(at(t), Medium::Tissue(_)) && t < 3.0 * approach {
                    t += 10.0;
                }
                if matches!(at(t), Medium::Tissue(_)) {
                    approach
                } else if t > approach {
                    t + 40.0
                } else {
                    t
                }
            })
            .collect();
        Self {
            lookahead,
            tissue_rotation: tissue,
            target: None,
            normals,
            approaches,
        }
    }

    /// The largest |rotation| the finger uses in `medium`.
    fn limit(&self, medium: Medium) -> f64 {
        match medium {
            Medium::Tissue(_) => self.tissue_rotation,
            _ => MAX_FINGER_ROTATION,
        }
    }

    /// The intended rotation at speed `v` (before limits and noise).
    fn desired(&mut self, game: &Game<'_>, v: f64) -> f64 {
        let level = &game.world().level;
        let p = [game.needle.x, game.needle.y];
        let phi = game.needle.w + PI;
        let target = match game.next_gate() {
            Some(i) => {
                let g = &level.gates[i];
                let c = g.centre();
                let n = self.normals[i];
                let m = [-n[1], n[0]];
                let d = [p[0] - c[0], p[1] - c[1]];
                let s = d[0] * n[0] + d[1] * n[1];
                let e = d[0] * m[0] + d[1] * m[1];
                let b = 0.5 * g.width();
                let aligned = phi.cos() * n[0] + phi.sin() * n[1];
                let status = game.gates[i];
                let approach = self.approaches[i];
                let k = match game.world().medium(p[0], p[1]) {
                    Medium::Tissue(_) => 3.0,
                    _ => 1.0,
                };
                let lined_up = s <= -(k * e.abs() + b) && aligned > 0.0;
                let mode = match self.target {
                    Some((j, mode)) if j == i => match mode {
                        Mode::Approach => {
                            let a = [c[0] - approach * n[0], c[1] - approach * n[1]];
                            let near =
                                (p[0] - a[0]).hypot(p[1] - a[1]) < 0.3 * approach && aligned > 0.5;
                            if lined_up || near {
                                Mode::Line
                            } else {
                                Mode::Approach
                            }
                        }
                        Mode::Line if s > b + 5.0 && status == GateStatus::Untouched => {
                            Mode::Approach
                        }
                        Mode::Line => Mode::Line,
                    },
                    _ if lined_up || status == GateStatus::Entered => Mode::Line,
                    _ => Mode::Approach,
                };
                self.target = Some((i, mode));
                match mode {
                    Mode::Approach => [c[0] - approach * n[0], c[1] - approach * n[1]],
                    Mode::Line => {
                        let l = self.lookahead.min((e.abs() + 0.5 * s.abs()).max(90.0));
                        let sc = s + l;
                        [c[0] + sc * n[0], c[1] + sc * n[1]]
                    }
                }
            }
            None => {
                self.target = None;
                let h = level.height;
                [p[0] + self.lookahead, p[1].clamp(0.12 * h, 0.88 * h)]
            }
        };
        let (dx, dy) = (target[0] - p[0], target[1] - p[1]);
        let ld = dx.hypot(dy).max(1e-9);
        let alpha = wrap(dy.atan2(dx) - phi);
        if alpha.abs() > PI / 2.0 {
            return MAX_FINGER_ROTATION * alpha.signum();
        }
        2.0 * v * alpha.sin() / ld
    }
}

/// Whether a look-ahead state is acceptable: no deep tissue, no bar of a gate not passed,
/// on screen (leaving on the right is fine).
fn violation(game: &Game<'_>, failed_before: usize) -> bool {
    let l = &game.world().level;
    let n = &game.needle;
    game.failed()
        || game
            .gates
            .iter()
            .filter(|s| **s == GateStatus::Failed)
            .count()
            > failed_before
        || n.y < 0.0
        || n.y > l.height
        || n.x < 0.0
}

/// Ticks a candidate survives (up to `ticks`), holding a constant rotation `r`, or
/// following the pilot when `r` is `None`.
fn horizon(game: &Game<'_>, pilot: &Pilot, v: f64, r: Option<f64>, ticks: usize) -> usize {
    let mut g = game.clone();
    let mut p = pilot.clone();
    let failed_before = g.gates.iter().filter(|s| **s == GateStatus::Failed).count();
    for k in 0..ticks {
        let medium = g.world().medium(g.needle.x, g.needle.y);
        let lim = p.limit(medium);
        let rot = match r {
            Some(r) => r,
            None => p.desired(&g, v),
        }
        .clamp(-lim, lim);
        g.tick(-v, rot);
        if violation(&g, failed_before) {
            return k;
        }
        if g.finished() {
            return ticks;
        }
    }
    ticks
}

/// A human-like trial of `level` from `start`; see the module docs. Rows are the game's
/// trial rows (pre-move state and raw commands), `t_ms` starting in `cfg.start_ms` and
/// advancing 20 ms per tick; the last row is the state before the final move. The trial
/// stops when the tip leaves the right edge, the level fails, or after `cfg.max_ticks`.
pub fn demonstrate(level: &Level, start: Needle, cfg: &DemoConfig, seed: u64) -> Trial {
    let world = World::new(level.clone());
    let mut r = rng::stream(seed, DEMO_STREAM, 0, 0);
    let unit = |r: &mut rng::StreamRng| -> f64 { r.random::<f64>() };
    let (s0, s1) = cfg.speed;
    let base = s0 + (s1 - s0) * unit(&mut r);
    let look = cfg.lookahead_px * (0.85 + 0.3 * unit(&mut r));
    let period = 60.0 + 120.0 * unit(&mut r);
    let phase = 2.0 * PI * unit(&mut r);
    let t0 = if cfg.start_ms.1 > cfg.start_ms.0 {
        r.random_range(cfg.start_ms.0..=cfg.start_ms.1)
    } else {
        cfg.start_ms.0
    };
    let noise = Normal::new(0.0, cfg.angle_noise.max(0.0)).expect("finite sd");
    let mut pilot = Pilot::new(level, start, look, cfg.approach_px, cfg.tissue_rotation);
    let mut game = Game::new(&world, start);
    let mut rows = Vec::new();
    let mut walk = 0.0_f64;
    let mut bias = 0.0_f64;
    let mut bias_ticks = 0usize;
    let n_cand = 9;
    for k in 0..cfg.max_ticks {
        // Speed: base, slow wave, random walk; slower in sharp turns.
        walk = 0.97 * walk + 0.03 * Normal::new(0.0, 1.0).expect("sd").sample(&mut r);
        let mut v = base
            * (1.0 + cfg.speed_wobble * (2.0 * PI * k as f64 / period + phase).sin() + 0.1 * walk);
        let medium = world.medium(game.needle.x, game.needle.y);
        let lim = pilot.limit(medium);
        let mut probe = pilot.clone();
        let want = probe.desired(&game, v);
        let sharp = (want.abs() / lim).min(1.0);
        v *= 1.0 - 0.35 * sharp;
        v = v.clamp(cfg.speed_limits.0, cfg.speed_limits.1);
        let want = pilot.desired(&game, v);
        let safe = horizon(&game, &pilot, v, None, cfg.safety_ticks) == cfg.safety_ticks;
        let mut rot = want.clamp(-lim, lim);
        if !safe {
            // Steer around: the constant turn that survives longest, nearest the intention.
            let mut best = (0usize, f64::INFINITY, rot);
            for j in 0..n_cand {
                let c = lim * (2.0 * j as f64 / (n_cand - 1) as f64 - 1.0);
                let h = horizon(&game, &pilot, v, Some(c), cfg.safety_ticks);
                let d = (c - want).abs();
                if h > best.0 || (h == best.0 && d < best.1) {
                    best = (h, d, c);
                }
            }
            rot = best.2;
        }
        // The finger: angle a with sin(a) = 15 rotation, plus noise and corrections.
        if bias_ticks == 0 && safe && unit(&mut r) < cfg.correction_rate {
            bias_ticks = r.random_range(4..=10);
            bias = (0.1 + 0.2 * unit(&mut r)) * if unit(&mut r) < 0.5 { -1.0 } else { 1.0 };
        }
        let mut a = (rot / MAX_FINGER_ROTATION).clamp(-1.0, 1.0).asin();
        a += noise.sample(&mut r);
        if bias_ticks > 0 {
            bias_ticks -= 1;
            if safe {
                a += bias;
            }
        }
        let rotation = (a.clamp(-PI / 2.0, PI / 2.0).sin() * MAX_FINGER_ROTATION).clamp(-lim, lim);
        let movement = -(v * (1.0 + 0.03 * noise.sample(&mut r)))
            .clamp(cfg.speed_limits.0, cfg.speed_limits.1);
        rows.push(TrialRow {
            t_ms: t0 + (k as f64 * TICK_MS) as i64,
            x: game.needle.x,
            y: game.needle.y,
            w: game.needle.w,
            movement,
            rotation,
        });
        game.tick(movement, rotation);
        if game.is_over() {
            break;
        }
    }
    Trial { rows }
}
