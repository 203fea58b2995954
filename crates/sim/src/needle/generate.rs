//! Random test levels: the paper's distribution, under a placement rule that depends on no
//! planner or demonstrator.
//!
//! A level has `n_gates` gates and `n_obstacles` deep-tissue blobs. Objects alternate gate,
//! blob, gate, ... from left to right while both kinds remain (the rest follow in order);
//! object `i` of `n` sits at `x = W (0.2 + 0.7 (i + 0.5 + u) / n)`, `u ~ U(-0.2, 0.2)`, and
//! `y ~ N(H/2, H/10)` (screen pixels). A gate's height (long side) is
//! `100 + N(0.1 H, 0.04 H)` pixels (at least 40), built by [`Gate::new`] with scale
//! `s = height / (0.1 H)` so its width is `0.6 height`; its angle is `pi/2 + N(0, 0.1)`
//! (a vertical slot). A blob is a convex polygon of 3 to 6 vertices (uniform) at evenly
//! spaced angles (random rotation, jitter of a tenth of the spacing) on a circle of radius
//! `N(0.05 H, 0.005 H)`.
//!
//! A draw is rejected when an object leaves the screen, two gates overlap, a gate overlaps
//! a blob, or a blob overlaps a gate's approach (the gate's rectangle stretched by half a
//! gate length on both sides along its crossing direction). With
//! [`RandomLevelConfig::solvable_by_demo`] the approach rule is replaced by the old filter:
//! the scripted demonstrator ([`super::demo::demonstrate`] with the default settings and
//! the level's seed, from [`random_start`]) must clear every gate and finish without
//! touching deep tissue (the training levels of the built-in demonstrations are drawn so).
//! Attempt `k` draws from the stream `rng::stream(seed, LEVEL_STREAM, k, 0)`.

use std::f64::consts::PI;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use skillplan_core::rng;

use super::demo::{DemoConfig, demonstrate};
use super::game::{Needle, World};
use super::level::{Gate, Level, P2, Surface};
use super::replay::replay;
use crate::error::{Error, Result};

/// Second word of the generator's random streams (`rng::stream(seed, LEVEL_STREAM, attempt, 0)`).
pub use super::streams::LEVEL_STREAM;

/// The paper's start state `(150, 950, -0.06)` (y up) on a 1920x1080 screen, in the game's
/// screen convention: `from_paper(150, 950, -0.06, 1080)` = `(150, 130, pi + 0.06)`.
pub const RANDOM_START: Needle = Needle {
    x: 150.0,
    y: 130.0,
    w: PI + 0.06,
};

/// The paper's start scaled to a `width x height` screen (equal to [`RANDOM_START`] on
/// 1920x1080).
pub fn random_start(width: f64, height: f64) -> Needle {
    let (x, y, w) = super::level::from_paper(
        150.0 * width / 1920.0,
        950.0 * height / 1080.0,
        -0.06,
        height,
    );
    Needle { x, y, w }
}

/// Settings of [`random_level`].
#[derive(Clone, Debug, PartialEq)]
pub struct RandomLevelConfig {
    /// Screen width, pixels.
    pub width: f64,
    /// Screen height, pixels.
    pub height: f64,
    /// Number of gates.
    pub n_gates: usize,
    /// Number of deep-tissue blobs.
    pub n_obstacles: usize,
    /// Draws tried before giving up.
    pub max_attempts: usize,
    /// Keep only draws the scripted demonstrator solves (the old filter: it favours skills
    /// learned from that demonstrator); otherwise a draw needs only the placement rule.
    pub solvable_by_demo: bool,
}

impl Default for RandomLevelConfig {
    fn default() -> Self {
        Self {
            width: 1920.0,
            height: 1080.0,
            n_gates: 2,
            n_obstacles: 0,
            max_attempts: 100,
            solvable_by_demo: false,
        }
    }
}

/// Which kind each object is, left to right: alternating gate/blob while both remain.
pub fn object_kinds(n_gates: usize, n_obstacles: usize) -> Vec<bool> {
    let (mut g, mut b) = (n_gates, n_obstacles);
    let mut out = Vec::with_capacity(g + b);
    let mut gate_turn = true;
    while g + b > 0 {
        if (gate_turn && g > 0) || b == 0 {
            out.push(true);
            g -= 1;
        } else {
            out.push(false);
            b -= 1;
        }
        gate_turn = !gate_turn;
    }
    out
}

/// Separating-axis test for two convex polygons (touching counts as overlapping).
fn convex_overlap(a: &[P2], b: &[P2]) -> bool {
    for poly in [a, b] {
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let axis = [q[1] - p[1], p[0] - q[0]];
            let proj = |s: &[P2]| {
                s.iter()
                    .map(|v| v[0] * axis[0] + v[1] * axis[1])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    })
            };
            let (a0, a1) = proj(a);
            let (b0, b1) = proj(b);
            if a1 < b0 || b1 < a0 {
                return false;
            }
        }
    }
    true
}

/// A gate's approach: its rectangle stretched along the crossing direction by half a gate
/// length on each side, the corridor a needle crosses it through. (Half a length keeps
/// 91.5% of the draws that pass the other rules, about as many as the old demonstrator
/// filter's 96.5%; a whole length keeps 36.5%, emptying the space between the gates:
/// `needle_experiments -- filter 200`.)
fn approach(g: &Gate) -> [P2; 4] {
    let c = g.centre();
    let [p0, p1, p2, _] = g.corners;
    // Corners go around the rectangle: p0 -> p1 along the gate, p1 -> p2 across it.
    let along = [p1[0] - p0[0], p1[1] - p0[1]];
    let across = [p2[0] - p1[0], p2[1] - p1[1]];
    let len = along[0].hypot(along[1]);
    let wid = across[0].hypot(across[1]);
    let e = [along[0] / len, along[1] / len];
    let n = [across[0] / wid, across[1] / wid];
    let (a, b) = (0.5 * len, 0.5 * wid + 0.5 * len);
    let p = |s: f64, t: f64| [c[0] + s * e[0] + t * n[0], c[1] + s * e[1] + t * n[1]];
    [p(-a, -b), p(a, -b), p(a, b), p(-a, b)]
}

fn on_screen(poly: &[P2], w: f64, h: f64) -> bool {
    poly.iter()
        .all(|p| p[0] >= 0.0 && p[0] <= w && p[1] >= 0.0 && p[1] <= h)
}

/// One draw of the distribution (no solvability check); with `check`, `None` if it breaks
/// a geometric rule (off screen or overlapping).
fn draw(cfg: &RandomLevelConfig, r: &mut rng::StreamRng, check: bool) -> Option<Level> {
    let (w, h) = (cfg.width, cfg.height);
    let kinds = object_kinds(cfg.n_gates, cfg.n_obstacles);
    let n = kinds.len();
    let y_dist = Normal::new(h / 2.0, h / 10.0).ok()?;
    let height_dist = Normal::new(0.1 * h, 0.04 * h).ok()?;
    let angle_dist = Normal::new(0.0, 0.1).ok()?;
    let radius_dist = Normal::new(0.05 * h, 0.005 * h).ok()?;
    let mut level = Level::empty(w, h);
    let mut blobs: Vec<Vec<P2>> = Vec::new();
    for (i, &is_gate) in kinds.iter().enumerate() {
        let u: f64 = r.random_range(-0.2..0.2);
        let x = w * (0.2 + 0.7 * (i as f64 + 0.5 + u) / n as f64);
        let y = y_dist.sample(r);
        if is_gate {
            let gh = (100.0 + height_dist.sample(r)).max(40.0);
            let angle = PI / 2.0 + angle_dist.sample(r);
            let g = Gate::new([x / w, 1.0 - y / h], angle, gh / (0.1 * h), w, h);
            level.gates.push(g);
        } else {
            let k = r.random_range(3..=6usize);
            let rad = radius_dist.sample(r).max(1.0);
            let rot = r.random_range(0.0..2.0 * PI);
            let step = 2.0 * PI / k as f64;
            let poly: Vec<P2> = (0..k)
                .map(|j| {
                    let t = rot + step * (j as f64 + r.random_range(-0.1..0.1));
                    [x + rad * t.cos(), y + rad * t.sin()]
                })
                .collect();
            blobs.push(poly);
        }
    }
    for (i, g) in level.gates.iter().enumerate() {
        if !check {
            break;
        }
        if !on_screen(&g.corners, w, h) {
            return None;
        }
        if level.gates[..i]
            .iter()
            .any(|o| convex_overlap(&o.corners, &g.corners))
        {
            return None;
        }
        if blobs.iter().any(|b| convex_overlap(b, &g.corners)) {
            return None;
        }
        if !cfg.solvable_by_demo && blobs.iter().any(|b| convex_overlap(b, &approach(g))) {
            return None;
        }
    }
    if check && blobs.iter().any(|b| !on_screen(b, w, h)) {
        return None;
    }
    level.surfaces = blobs
        .into_iter()
        .map(|b| Surface {
            deep: true,
            vertices_up: b.into_iter().map(|p| [p[0], h - p[1]]).collect(),
        })
        .collect();
    Some(level)
}

/// Whether the demonstrator (default settings, `seed`) solves `level` from `start`:
/// every gate cleared, finished, no deep tissue.
pub fn demonstrator_solves(level: &Level, start: Needle, seed: u64) -> bool {
    let trial = demonstrate(level, start, &DemoConfig::default(), seed);
    let o = replay(&World::new(level.clone()), &trial).outcome;
    o.gates_cleared == level.gates.len() && o.finished && !o.deep_tissue
}

/// A random level of the paper's test distribution (see the module docs), deterministic in
/// `seed`. Also returns how many draws were made.
pub fn random_level_with_attempts(cfg: &RandomLevelConfig, seed: u64) -> Result<(Level, usize)> {
    if !(cfg.width > 0.0 && cfg.height > 0.0 && cfg.width.is_finite() && cfg.height.is_finite()) {
        return Err(Error::Invalid {
            field: "RandomLevelConfig::width/height",
            reason: format!("must be positive, found {} x {}", cfg.width, cfg.height),
        });
    }
    let start = random_start(cfg.width, cfg.height);
    for attempt in 0..cfg.max_attempts {
        let mut r = rng::stream(seed, LEVEL_STREAM, attempt as u64, 0);
        if let Some(level) = draw(cfg, &mut r, true)
            && (!cfg.solvable_by_demo || demonstrator_solves(&level, start, seed))
        {
            return Ok((level, attempt + 1));
        }
    }
    Err(Error::Invalid {
        field: "RandomLevelConfig::max_attempts",
        reason: format!(
            "no level with {} gates and {} obstacles on {} x {} in {} attempts (seed {seed})",
            cfg.n_gates, cfg.n_obstacles, cfg.width, cfg.height, cfg.max_attempts
        ),
    })
}

/// A random level of the paper's test distribution (see the module docs), deterministic in
/// `seed`; `Error::Invalid` after `max_attempts` rejected draws.
pub fn random_level(cfg: &RandomLevelConfig, seed: u64) -> Result<Level> {
    random_level_with_attempts(cfg, seed).map(|(l, _)| l)
}

/// Draw `attempt` of `seed` under `cfg`'s geometric rules (the placement rule, or without
/// `solvable_by_demo` the approach rule too), before any demonstrator check: what
/// [`random_level`] tries as its attempt `attempt`. `None` when the draw breaks a rule.
pub fn checked_draw(cfg: &RandomLevelConfig, seed: u64, attempt: usize) -> Option<Level> {
    let mut r = rng::stream(seed, LEVEL_STREAM, attempt as u64, 0);
    draw(cfg, &mut r, true)
}

/// The raw draws of the distribution, without any check: `count` levels' worth of gates
/// and blobs, for inspecting the distribution itself. Draw `k` uses the stream
/// `rng::stream(seed, LEVEL_STREAM, k, 1)`; draws that leave the screen or overlap are kept.
pub fn raw_draws(cfg: &RandomLevelConfig, seed: u64, count: usize) -> Vec<Level> {
    (0..count)
        .filter_map(|k| {
            let mut r = rng::stream(seed, LEVEL_STREAM, k as u64, 1);
            draw(cfg, &mut r, false)
        })
        .collect()
}
