//! A scripted demonstrator: a simulated finger that plays any level like a person.
//!
//! The commands are formed as the game forms them from finger motion: the finger moves
//! `d` pixels at an angle `a` to the needle, and the game sends `movement = -d` (forward is
//! negative) and `rotation = sin(a) / 15`, so `|rotation| <= 1/15` always.
//!
//! Steering plans the approach the way a person turns in early: for the next gate the
//! finger aims for an entry pose some distance before the gate's centre, heading along its
//! crossing direction (the gate normal pointing right, toward +x; for gates whose normal is
//! nearly vertical, the normal pointing away from where the needle comes from). Each tick
//! it plans the shortest Dubins path there (turn, straight, turn) with a turning radius of
//! `speed / (share * limit)`, refusing paths that turn more than 1.2 pi in all (loops),
//! and follows it by pure pursuit. It tries the longest entry distance first (`approach_px`,
//! or more so that the entry lies outside normal tissue), then shorter ones, and a gentle
//! share of the rotation limit (0.75) before the full limit; when no clean path exists at
//! the current speed it slows down (down to `speed_limits.0`) until one does. Too close for
//! any plan but facing the gate, it pursues the crossing line directly; a loop is flown
//! only when the needle faces away or has passed the gate without entering it. Past the
//! entry it follows the crossing line through the gate's centre; after the last gate it
//! heads off the right edge. Each tick the intended command is checked by a short
//! closed-loop look-ahead in the game itself: if that would touch deep tissue, a bar of a
//! gate not yet passed, or leave the screen, the finger instead holds the safest constant
//! turn closest to its intention (it steers around). Inside normal tissue the rotation is
//! kept at `|rotation| <= tissue_rotation` (< 0.02, so the halved rotation does no damage).
//!
//! Human-like variation, all from the stream `rng::stream(seed, DEMO_STREAM, 0, 0)`: a
//! per-trial base speed and pursuit look-ahead, a slow sinusoidal and random-walk change of
//! speed, slowing down for tight approaches and in sharp turns (speed changes by at most
//! 0.6 px/tick down and 0.25 px/tick up per tick), noise on the finger angle, and occasional
//! corrections (a short over-steer the pursuit then takes back).

use std::f64::consts::PI;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use skillplan_core::rng;

use super::game::{Game, GateStatus, Medium, Needle, TICK_MS, World};
use super::level::{Level, P2};
use super::trial::{Trial, TrialRow};

/// Second word of the demonstrator's random stream (`rng::stream(seed, DEMO_STREAM, 0, 0)`).
pub use super::streams::DEMO_STREAM;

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
            speed_limits: (3.0, 12.0),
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

/// A pose for planning: screen position and heading `phi` (direction of motion, the game's
/// `w + pi`; a positive rotation increases it).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Pose {
    p: P2,
    phi: f64,
}

/// One piece of a Dubins path: turn with heading increasing (`1`), straight (`0`), or turn
/// with heading decreasing (`-1`).
type Piece = (i8, f64);

/// A Dubins path of radius `r`: three pieces, arc lengths in radians and the straight in
/// pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Dubins {
    r: f64,
    pieces: [Piece; 3],
}

fn mod2pi(a: f64) -> f64 {
    a.rem_euclid(2.0 * PI)
}

impl Dubins {
    /// Every Dubins word (LSL, RSR, LSR, RSL, RLR, LRL) from `a` to `b` with radius `r`
    /// that exists.
    fn words(a: Pose, b: Pose, r: f64) -> Vec<Dubins> {
        let (dx, dy) = (b.p[0] - a.p[0], b.p[1] - a.p[1]);
        let d = dx.hypot(dy) / r;
        let theta = if d > 0.0 { dy.atan2(dx) } else { 0.0 };
        let alpha = mod2pi(a.phi - theta);
        let beta = mod2pi(b.phi - theta);
        let (sa, ca, sb, cb) = (alpha.sin(), alpha.cos(), beta.sin(), beta.cos());
        let cab = (alpha - beta).cos();
        let dd = d * d;
        let mut out = Vec::with_capacity(6);
        let mut push = |k: [i8; 3], t: f64, p: f64, q: f64| {
            if t.is_finite() && p.is_finite() && q.is_finite() {
                out.push(Dubins {
                    r,
                    pieces: [
                        (k[0], t),
                        (k[1], if k[1] == 0 { p * r } else { p }),
                        (k[2], q),
                    ],
                });
            }
        };
        // LSL
        let psq = 2.0 + dd - 2.0 * cab + 2.0 * d * (sa - sb);
        if psq >= 0.0 {
            let t1 = (cb - ca).atan2(d + sa - sb);
            push([1, 0, 1], mod2pi(t1 - alpha), psq.sqrt(), mod2pi(beta - t1));
        }
        // RSR
        let psq = 2.0 + dd - 2.0 * cab + 2.0 * d * (sb - sa);
        if psq >= 0.0 {
            let t1 = (ca - cb).atan2(d - sa + sb);
            push(
                [-1, 0, -1],
                mod2pi(alpha - t1),
                psq.sqrt(),
                mod2pi(t1 - beta),
            );
        }
        // LSR
        let psq = -2.0 + dd + 2.0 * cab + 2.0 * d * (sa + sb);
        if psq >= 0.0 {
            let p = psq.sqrt();
            let t0 = (-ca - cb).atan2(d + sa + sb) - (-2.0_f64).atan2(p);
            push([1, 0, -1], mod2pi(t0 - alpha), p, mod2pi(t0 - beta));
        }
        // RSL
        let psq = -2.0 + dd + 2.0 * cab - 2.0 * d * (sa + sb);
        if psq >= 0.0 {
            let p = psq.sqrt();
            let t0 = (ca + cb).atan2(d - sa - sb) - 2.0_f64.atan2(p);
            push([-1, 0, 1], mod2pi(alpha - t0), p, mod2pi(beta - t0));
        }
        // RLR
        let c = (6.0 - dd + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
        if c.abs() <= 1.0 {
            let p = mod2pi(2.0 * PI - c.acos());
            let t = mod2pi(alpha - (ca - cb).atan2(d - sa + sb) + p / 2.0);
            push([-1, 1, -1], t, p, mod2pi(alpha - beta - t + p));
        }
        // LRL
        let c = (6.0 - dd + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
        if c.abs() <= 1.0 {
            let p = mod2pi(2.0 * PI - c.acos());
            let t = mod2pi(-alpha - (ca - cb).atan2(d + sa - sb) + p / 2.0);
            push([1, -1, 1], t, p, mod2pi(beta - alpha - t + p));
        }
        out
    }

    /// Total turning, radians.
    fn turn(&self) -> f64 {
        self.pieces
            .iter()
            .filter(|(k, _)| *k != 0)
            .map(|(_, l)| l)
            .sum()
    }

    /// Length in pixels.
    fn length(&self) -> f64 {
        self.pieces
            .iter()
            .map(|&(k, l)| if k == 0 { l } else { l * self.r })
            .sum()
    }

    /// Whether the middle piece is an arc (CCC words).
    fn ccc(&self) -> bool {
        self.pieces[1].0 != 0
    }

    /// The pose `s` pixels along the path from `a`; beyond its end, straight on.
    fn at(&self, a: Pose, s: f64) -> Pose {
        let mut pose = a;
        let mut left = s.max(0.0);
        for &(k, l) in &self.pieces {
            let len = if k == 0 { l } else { l * self.r };
            let step = left.min(len);
            pose = advance(pose, k, step, self.r);
            left -= step;
            if left <= 0.0 {
                return pose;
            }
        }
        advance(pose, 0, left, self.r)
    }
}

/// `pose` moved `s` pixels straight (`k = 0`) or along an arc of radius `r` turning with
/// heading increasing (`k = 1`) or decreasing (`k = -1`).
fn advance(pose: Pose, k: i8, s: f64, r: f64) -> Pose {
    let (x, y, phi) = (pose.p[0], pose.p[1], pose.phi);
    if k == 0 {
        return Pose {
            p: [x + s * phi.cos(), y + s * phi.sin()],
            phi,
        };
    }
    let k = f64::from(k);
    let phi2 = phi + k * s / r;
    Pose {
        p: [
            x + k * r * (phi2.sin() - phi.sin()),
            y - k * r * (phi2.cos() - phi.cos()),
        ],
        phi: phi2,
    }
}

/// How the pilot approaches its current gate.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    /// Follow a planned path (a Dubins path) to an entry pose before the gate.
    Approach,
    /// Follow the crossing line through the gate's centre.
    Line,
}

/// Shares of the rotation limit the approach is planned with, gentlest first: the finger
/// keeps a margin for noise and corrections and uses the full limit only when it must.
const PLAN_SHARES: [f64; 3] = [0.75, 0.87, 1.0];

/// The largest total turn of an acceptable approach, radians: no loops.
const MAX_PLAN_TURN: f64 = 1.2 * PI;

/// The geometry of the needle relative to a gate: signed distance `s` along the crossing
/// direction from the centre, lateral offset `e`, alignment `cos` of heading to the
/// crossing direction.
struct Rel {
    s: f64,
    e: f64,
    aligned: f64,
}

/// The deterministic part of the finger: planned approaches, pure pursuit through the
/// gates and off the edge.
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

    fn rel(&self, game: &Game<'_>, i: usize) -> Rel {
        let c = game.world().level.gates[i].centre();
        let n = self.normals[i];
        let m = [-n[1], n[0]];
        let d = [game.needle.x - c[0], game.needle.y - c[1]];
        let phi = game.needle.w + PI;
        Rel {
            s: d[0] * n[0] + d[1] * n[1],
            e: d[0] * m[0] + d[1] * m[1],
            aligned: phi.cos() * n[0] + phi.sin() * n[1],
        }
    }

    /// Entry distances before gate `i`'s centre the approach may aim for, longest first:
    /// only those still ahead of the needle.
    fn entries(&self, game: &Game<'_>, i: usize, s: f64) -> Vec<f64> {
        let g = &game.world().level.gates[i];
        let a = self.approaches[i];
        let short = 0.5 * g.width() + 40.0;
        let mut out = vec![a, (0.6 * a).max(short), short];
        out.dedup_by(|x, y| (*x - *y).abs() < 1.0);
        out.retain(|d| s < -d - 5.0);
        out
    }

    /// Updates and returns the gate steered for and the mode.
    fn mode(&mut self, game: &Game<'_>) -> Option<(usize, Mode)> {
        let Some(i) = game.next_gate() else {
            self.target = None;
            return None;
        };
        let g = &game.world().level.gates[i];
        let b = 0.5 * g.width();
        let r = self.rel(game, i);
        let status = game.gates[i];
        let can_line = r.s <= b + 5.0 && r.aligned > 0.3 && self.entries(game, i, r.s).is_empty();
        let mode = match self.target {
            _ if status == GateStatus::Entered => Mode::Line,
            Some((j, Mode::Line)) if j == i => {
                if r.s > b + 5.0 && status == GateStatus::Untouched {
                    Mode::Approach
                } else {
                    Mode::Line
                }
            }
            _ if can_line => Mode::Line,
            _ => Mode::Approach,
        };
        self.target = Some((i, mode));
        self.target
    }

    /// The planned approach to gate `i` at speed `v` with rotation limit `lim`, trying the
    /// given shares of the limit: the start pose and path, or `None` if no acceptable path
    /// (no loop) exists.
    fn plan(
        &self,
        game: &Game<'_>,
        i: usize,
        v: f64,
        lim: f64,
        shares: &[f64],
    ) -> Option<(Pose, Dubins)> {
        let c = game.world().level.gates[i].centre();
        let n = self.normals[i];
        let from = Pose {
            p: [game.needle.x, game.needle.y],
            phi: game.needle.w + PI,
        };
        let s = self.rel(game, i).s;
        let entries = self.entries(game, i, s);
        for &share in shares {
            let r = v / (share * lim);
            for &d in &entries {
                let to = Pose {
                    p: [c[0] - d * n[0], c[1] - d * n[1]],
                    phi: n[1].atan2(n[0]),
                };
                let best = Dubins::words(from, to, r)
                    .into_iter()
                    .filter(|w| !w.ccc() && w.turn() <= MAX_PLAN_TURN)
                    .min_by(|a, b| a.length().total_cmp(&b.length()));
                if let Some(w) = best {
                    return Some((from, w));
                }
            }
        }
        None
    }

    /// The path taken when no acceptable approach exists: the least turning one to the
    /// farthest entry at the full limit (it may loop: then a loop is needed).
    fn fallback(&self, game: &Game<'_>, i: usize, v: f64, lim: f64) -> (Pose, Dubins) {
        let c = game.world().level.gates[i].centre();
        let n = self.normals[i];
        let from = Pose {
            p: [game.needle.x, game.needle.y],
            phi: game.needle.w + PI,
        };
        let d = self.approaches[i];
        let to = Pose {
            p: [c[0] - d * n[0], c[1] - d * n[1]],
            phi: n[1].atan2(n[0]),
        };
        let w = Dubins::words(from, to, v / lim)
            .into_iter()
            .min_by(|a, b| {
                (a.turn(), a.length())
                    .partial_cmp(&(b.turn(), b.length()))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .expect("LSL or RSR always exists");
        (from, w)
    }

    /// The highest speed up to `v` (down to `min`) at which the approach to the current gate
    /// can be planned with the gentlest share of the limit.
    fn speed_cap(&self, game: &Game<'_>, v: f64, min: f64) -> f64 {
        let mut p = self.clone();
        let Some((i, Mode::Approach)) = p.mode(game) else {
            return v;
        };
        let lim = p.limit(game.world().medium(game.needle.x, game.needle.y));
        let mut u = v;
        loop {
            if p.plan(game, i, u, lim, &PLAN_SHARES[..1]).is_some() {
                return u;
            }
            if u <= min {
                return min;
            }
            u = (0.9 * u).max(min);
        }
    }

    /// The pure-pursuit point on gate `i`'s crossing line.
    fn line_target(&self, game: &Game<'_>, i: usize) -> P2 {
        let c = game.world().level.gates[i].centre();
        let n = self.normals[i];
        let r = self.rel(game, i);
        let l = self.lookahead.min((r.e.abs() + 0.5 * r.s.abs()).max(90.0));
        let sc = r.s + l;
        [c[0] + sc * n[0], c[1] + sc * n[1]]
    }

    /// The intended rotation at speed `v` (before limits and noise).
    fn desired(&mut self, game: &Game<'_>, v: f64) -> f64 {
        let level = &game.world().level;
        let p = [game.needle.x, game.needle.y];
        let phi = game.needle.w + PI;
        let target = match self.mode(game) {
            Some((i, Mode::Approach)) => {
                let lim = self.limit(game.world().medium(p[0], p[1]));
                let r = self.rel(game, i);
                match self.plan(game, i, v, lim, &PLAN_SHARES) {
                    Some((from, w)) => w.at(from, (0.4 * w.r).clamp(30.0, 100.0)).p,
                    // Too close to plan a clean entry but facing the gate: line up directly.
                    None if r.aligned > 0.3 && r.s <= 0.5 * level.gates[i].width() => {
                        self.line_target(game, i)
                    }
                    None => {
                        let (from, w) = self.fallback(game, i, v, lim);
                        w.at(from, (0.4 * w.r).clamp(30.0, 100.0)).p
                    }
                }
            }
            Some((i, Mode::Line)) => self.line_target(game, i),
            None => {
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
    let mut speed: Option<f64> = None;
    let n_cand = 9;
    for k in 0..cfg.max_ticks {
        // Speed: base, slow wave, random walk; slower in sharp turns.
        walk = 0.97 * walk + 0.03 * Normal::new(0.0, 1.0).expect("sd").sample(&mut r);
        let mut v = base
            * (1.0 + cfg.speed_wobble * (2.0 * PI * k as f64 / period + phase).sin() + 0.1 * walk);
        let medium = world.medium(game.needle.x, game.needle.y);
        let lim = pilot.limit(medium);
        // Slow down when the approach needs a tighter turn than this speed allows, and
        // (a little) in sharp turns; ease back up.
        v = v.min(pilot.speed_cap(&game, v, cfg.speed_limits.0));
        let mut probe = pilot.clone();
        let want = probe.desired(&game, v);
        let sharp = (want.abs() / lim).min(1.0);
        v *= 1.0 - 0.2 * sharp;
        if let Some(prev) = speed {
            v = v.clamp(prev - 0.6, prev + 0.25);
        }
        v = v.clamp(cfg.speed_limits.0, cfg.speed_limits.1);
        speed = Some(v);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dubins_words_end_at_the_goal() {
        let mut r = rng::stream(1, 99, 0, 0);
        let mut kinds = std::collections::BTreeSet::new();
        for _ in 0..500 {
            let mut u = || r.random::<f64>();
            let a = Pose {
                p: [400.0 * u(), 400.0 * u()],
                phi: 2.0 * PI * u() - PI,
            };
            let b = Pose {
                p: [400.0 * u(), 400.0 * u()],
                phi: 2.0 * PI * u() - PI,
            };
            let rad = 20.0 + 150.0 * u();
            let words = Dubins::words(a, b, rad);
            assert!(words.len() >= 2);
            for w in words {
                let e = w.at(a, w.length());
                assert!((e.p[0] - b.p[0]).hypot(e.p[1] - b.p[1]) < 1e-6, "{w:?}");
                assert!(wrap(e.phi - b.phi).abs() < 1e-6, "{w:?}");
                kinds.insert(w.pieces.map(|p| p.0));
            }
        }
        assert_eq!(kinds.len(), 6, "{kinds:?}");
    }

    #[test]
    fn the_shortest_word_is_no_loop_when_there_is_room() {
        let a = Pose {
            p: [0.0, 0.0],
            phi: 0.0,
        };
        let b = Pose {
            p: [600.0, 400.0],
            phi: 0.0,
        };
        let w = Dubins::words(a, b, 150.0)
            .into_iter()
            .min_by(|x, y| x.length().total_cmp(&y.length()))
            .unwrap();
        assert_eq!(w.pieces.map(|p| p.0), [1, 0, -1]);
        assert!(w.turn() < PI);
    }
}
