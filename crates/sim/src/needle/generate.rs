//! Random test levels under placement rules that depend on no planner or demonstrator: the
//! paper's distribution ([`random_level`]) and harder "tissue levels" ([`tissue_level`]).
//!
//! # The paper's distribution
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
//!
//! # Tissue levels
//!
//! [`tissue_level`] draws harder levels, like the later levels of the real game: 3 to 6
//! gates of different sizes tilted up to 60 degrees, pink (normal) tissue around some of
//! them and deep tissue beside them. Below, `W x H` is the screen, `U(a, b)` is uniform on
//! an interval, `U{a..=b}` uniform on whole numbers, `N(m, sd)` normal, lengths are screen
//! pixels (y down; the pixel constants do not scale with the screen), and `min_gates`,
//! `max_gates`, `max_angle`, `min_scale`, `max_scale` are the fields of
//! [`TissueLevelConfig`] (defaults 3, 6, 60 degrees, 1, 2). One draw takes, in this order:
//!
//! 1. **Gates.** The level's gate count `n ~ U{min_gates..=max_gates}` is drawn once per
//!    seed, from `rng::stream(seed, TISSUE_LEVEL_STREAM, 0, 1)`, and kept by every attempt
//!    (so the counts stay uniform however crowded a count is). Then gate `i = 0..n` draws
//!    `u ~ U(-0.15, 0.15)`, its centre `x = W (0.15 + 0.75 (i + 0.5 + u) / n)` and
//!    `y ~ N(H/2, H/6)`, its game angle `w = pi/2 + U(-max_angle, max_angle)` and its scale
//!    `s ~ U(min_scale, max_scale)`, and is built by [`Gate::new`] (long side `L = 0.1 H s`
//!    along `e = (cos w, sin w)`, short side `0.6 L`). The gates are listed (and must be
//!    taken) in this order, which is left to right: the centres' spacing varies by at most
//!    30 % of `0.75 W / n`.
//! 2. **Pink tissue** (normal, `deep = false`). `m ~ U{1..=min(2, n)}` areas, each around one
//!    of `m` distinct gates chosen by a partial Fisher-Yates shuffle of `0..n` (for
//!    `j = 0..m`: swap slot `j` with slot `U{j..=n-1}`; area `j` takes slot `j`). Then each
//!    area in turn is a *band* with probability 1/2, else a *region*:
//!    - a band draws its width `b ~ U(150, 400)`, its slant `phi ~ U(-0.2, 0.2)` rad and an
//!      offset `o ~ U(0, 1)`. It is the quadrilateral `x_l <= x - (y - y_c) tan(phi) <=
//!      x_l + b`, `0 <= y <= H`: the whole screen height, `b` wide horizontally, its sides
//!      tilted by `phi` from vertical, with `y_c` the gate centre's `y`. With `q` the value
//!      of `x - (y - y_c) tan(phi)` at the gate's corners, `x_l = min q - o (b - (max q -
//!      min q))`: the gate sits at a uniform place across the band when the band is wider
//!      than the gate (otherwise it sticks out and the rule below rejects the draw);
//!    - a region draws `k ~ U{6..=8}` vertices, its radius `R = L U(0.8, 1.3)` (`L` its
//!      gate's long side; the gate's half-diagonal is `0.583 L`), and its centre: the gate's
//!      centre moved by `U(0, 0.05 L)` in the direction `U(0, 2 pi)`; then its vertices as
//!      a blob's (below). Its edges are at least `R cos(0.2 pi) >= 0.647 L` from its centre
//!      (vertex gaps are at most 1.2 times `2 pi / 6`), more than the gate's half-diagonal
//!      plus the offset (`0.633 L`), so a region always contains its gate.
//! 3. **Deep tissue.** `d ~ U{1..=min(3, n)}` blobs, each beside one of `d` distinct gates
//!    (chosen as for pink). Then each blob in turn draws the end of its gate it lies beyond
//!    (the top bar's `+e` end or the bottom bar's `-e` end, probability 1/2 each), a gap
//!    `g ~ U(10, 60)`, `k ~ U{3..=6}` vertices and a radius `r ~ N(0.05 H, 0.005 H)` (at
//!    least 1); its centre is on the gate's long axis, `L/2 + g + r` from the gate's centre,
//!    so the blob lies beyond that bar and at least `g` from the gate's rectangle; then its
//!    vertices.
//!
//! The vertices of a region or blob of `k` vertices, centre `c` and radius `r`: a rotation
//! `U(0, 2 pi)`, then for each vertex `j = 0..k` a jitter `U(-0.1, 0.1)`; vertex `j` is on
//! the circle at angle `rotation + (2 pi / k) (j + jitter)` (the paper's blobs, so convex).
//! The level's surfaces are the pink areas in the order drawn, then the blobs: deep tissue
//! comes last and so wins where it overlaps pink tissue (the last containing surface wins).
//!
//! The placement rule, the only reason to reject a draw, with `S` the start point
//! [`random_start`]`(W, H)` (`(150, 130)` on 1920x1080, 58 px from the game's own start):
//! - every gate's corners lie on the screen (`0 <= x <= W`, `0 <= y <= H`);
//! - no two gates' rectangles, each grown by [`TISSUE_GATE_MARGIN`] = 20 px on every side,
//!   overlap (so gates are more than 40 px apart);
//! - each pink area contains its gate's whole rectangle and is more than
//!   [`TISSUE_PINK_START_CLEARANCE`] = 200 px from `S`;
//! - each blob lies on the screen, overlaps no gate's rectangle and no gate's approach (the
//!   paper's rule above) and is more than [`TISSUE_DEEP_START_CLEARANCE`] = 150 px from `S`.
//!
//! Pink areas may cover other gates, each other and blobs; blobs may overlap each other.
//! Nothing checks that a level can be solved. Attempt `k` draws from the stream
//! `rng::stream(seed, TISSUE_LEVEL_STREAM, k, 0)`; the level is the first draw that follows
//! the rule.
//!
//! Acceptance (measured once on 1920x1080 with the default settings over seeds `0..200`,
//! with the count drawn per attempt): 58.5 % of draws follow the rule, and no seed needed
//! more than 8 (the default `max_attempts` is 200). The rule rejects crowded draws more
//! often: with `n` fixed the first draws pass 74.5 % (3 gates), 73.5 % (4), 57 % (5) and
//! 43 % (6) of the time; a count drawn per attempt would have given 3, 4, 5, 6 gates 60,
//! 65, 48, 27 times in 200 instead of about 50 each, hence the count per seed.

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
/// Second word of the tissue levels' streams
/// (`rng::stream(seed, TISSUE_LEVEL_STREAM, attempt, 0)`).
pub use super::streams::TISSUE_LEVEL_STREAM;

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
    let f = GateFrame::of(g);
    f.rect(0.5 * f.len, 0.5 * f.wid + 0.5 * f.len)
}

/// A gate's rectangle in its own frame: centre, unit vectors along (`e`, from corner 0 to
/// corner 1) and across (`n`, from corner 1 to corner 2) it, long and short side.
struct GateFrame {
    c: P2,
    e: P2,
    n: P2,
    len: f64,
    wid: f64,
}

impl GateFrame {
    fn of(g: &Gate) -> Self {
        let c = g.centre();
        let [p0, p1, p2, _] = g.corners;
        // Corners go around the rectangle: p0 -> p1 along the gate, p1 -> p2 across it.
        let along = [p1[0] - p0[0], p1[1] - p0[1]];
        let across = [p2[0] - p1[0], p2[1] - p1[1]];
        let len = along[0].hypot(along[1]);
        let wid = across[0].hypot(across[1]);
        let e = [along[0] / len, along[1] / len];
        let n = [across[0] / wid, across[1] / wid];
        Self { c, e, n, len, wid }
    }

    /// The rectangle `|s| <= a` along, `|t| <= b` across, about the centre.
    fn rect(&self, a: f64, b: f64) -> [P2; 4] {
        let (c, e, n) = (self.c, self.e, self.n);
        let p = |s: f64, t: f64| [c[0] + s * e[0] + t * n[0], c[1] + s * e[1] + t * n[1]];
        [p(-a, -b), p(a, -b), p(a, b), p(-a, b)]
    }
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

// --- Tissue levels (see the module docs) ----------------------------------------------------

/// How far every side of a gate's rectangle is pushed out before two gates of a tissue level
/// are tested for overlap, pixels.
pub const TISSUE_GATE_MARGIN: f64 = 20.0;

/// Pink tissue of a tissue level is more than this far from [`random_start`], pixels.
pub const TISSUE_PINK_START_CLEARANCE: f64 = 200.0;

/// Deep tissue of a tissue level is more than this far from [`random_start`], pixels.
pub const TISSUE_DEEP_START_CLEARANCE: f64 = 150.0;

/// Settings of [`tissue_level`] (the distribution is in the module docs, "Tissue levels").
#[derive(Clone, Debug, PartialEq)]
pub struct TissueLevelConfig {
    /// Screen width, pixels.
    pub width: f64,
    /// Screen height, pixels.
    pub height: f64,
    /// Fewest gates (at least 1).
    pub min_gates: usize,
    /// Most gates (at least `min_gates`).
    pub max_gates: usize,
    /// Largest tilt of a gate from upright (game angle `pi/2`), radians, in `[0, pi/2)`.
    pub max_angle: f64,
    /// Smallest gate scale `s` (long side `0.1 H s`, as [`Gate::new`]), positive.
    pub min_scale: f64,
    /// Largest gate scale, at least `min_scale`.
    pub max_scale: f64,
    /// Draws tried before giving up.
    pub max_attempts: usize,
}

impl Default for TissueLevelConfig {
    fn default() -> Self {
        Self {
            width: 1920.0,
            height: 1080.0,
            min_gates: 3,
            max_gates: 6,
            max_angle: PI / 3.0,
            min_scale: 1.0,
            max_scale: 2.0,
            max_attempts: 200,
        }
    }
}

impl TissueLevelConfig {
    /// `Error::Invalid` naming the first field out of range.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &'static str, reason: String| Err(Error::Invalid { field, reason });
        for (field, v) in [
            ("TissueLevelConfig::width", self.width),
            ("TissueLevelConfig::height", self.height),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be positive and finite, found {v}"));
            }
        }
        if self.max_gates == 0 {
            return bad("TissueLevelConfig::max_gates", "must be at least 1".into());
        }
        if self.min_gates == 0 || self.min_gates > self.max_gates {
            return bad(
                "TissueLevelConfig::min_gates",
                format!(
                    "must be in 1..={} (max_gates), found {}",
                    self.max_gates, self.min_gates
                ),
            );
        }
        if !(self.max_angle >= 0.0 && self.max_angle < PI / 2.0) {
            return bad(
                "TissueLevelConfig::max_angle",
                format!("must be in [0, pi/2) radians, found {}", self.max_angle),
            );
        }
        if !(self.min_scale.is_finite() && self.min_scale > 0.0) {
            return bad(
                "TissueLevelConfig::min_scale",
                format!("must be positive and finite, found {}", self.min_scale),
            );
        }
        if !(self.max_scale.is_finite() && self.max_scale >= self.min_scale) {
            return bad(
                "TissueLevelConfig::max_scale",
                format!(
                    "must be finite and at least min_scale {}, found {}",
                    self.min_scale, self.max_scale
                ),
            );
        }
        Ok(())
    }
}

/// `U(lo, hi)` (`lo` when the interval is empty).
fn uniform(r: &mut rng::StreamRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * r.random::<f64>()
}

/// `m` distinct indices of `0..n` by a partial Fisher-Yates shuffle.
fn pick_distinct(r: &mut rng::StreamRng, n: usize, m: usize) -> Vec<usize> {
    let mut slots: Vec<usize> = (0..n).collect();
    for j in 0..m.min(n) {
        let k = r.random_range(j..n);
        slots.swap(j, k);
    }
    slots.truncate(m.min(n));
    slots
}

/// `k` vertices on the circle of radius `rad` about `c`: a random rotation, then a jitter of
/// a tenth of the spacing per vertex (the paper's blobs).
fn circle_polygon(r: &mut rng::StreamRng, c: P2, rad: f64, k: usize) -> Vec<P2> {
    let rot = uniform(r, 0.0, 2.0 * PI);
    let step = 2.0 * PI / k as f64;
    (0..k)
        .map(|j| {
            let t = rot + step * (j as f64 + uniform(r, -0.1, 0.1));
            [c[0] + rad * t.cos(), c[1] + rad * t.sin()]
        })
        .collect()
}

/// Whether `p` lies in the convex polygon `poly` (boundary included; either orientation).
fn in_convex(p: P2, poly: &[P2]) -> bool {
    let (mut pos, mut neg) = (false, false);
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        pos |= cross > 0.0;
        neg |= cross < 0.0;
    }
    !(pos && neg)
}

/// Distance from `p` to the convex polygon `poly` (0 inside).
fn distance_to_convex(p: P2, poly: &[P2]) -> f64 {
    if in_convex(p, poly) {
        return 0.0;
    }
    (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let l2 = ab[0] * ab[0] + ab[1] * ab[1];
            let t = if l2 > 0.0 {
                (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p[0] - a[0] - t * ab[0]).hypot(p[1] - a[1] - t * ab[1])
        })
        .fold(f64::INFINITY, f64::min)
}

/// A pink band around gate `g` (module docs, step 2).
fn band(r: &mut rng::StreamRng, g: &Gate, h: f64) -> Vec<P2> {
    let b = uniform(r, 150.0, 400.0);
    let phi = uniform(r, -0.2, 0.2);
    let o = uniform(r, 0.0, 1.0);
    let yc = g.centre()[1];
    let t = phi.tan();
    let q = |p: &P2| p[0] - (p[1] - yc) * t;
    let (q0, q1) = g
        .corners
        .iter()
        .map(q)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
            (lo.min(x), hi.max(x))
        });
    let xl = q0 - o * (b - (q1 - q0));
    let x_at = |s: f64, y: f64| xl + s + (y - yc) * t;
    vec![
        [x_at(0.0, 0.0), 0.0],
        [x_at(b, 0.0), 0.0],
        [x_at(b, h), h],
        [x_at(0.0, h), h],
    ]
}

/// A pink region around gate `g` (module docs, step 2).
fn region(r: &mut rng::StreamRng, g: &Gate) -> Vec<P2> {
    let k = r.random_range(6..=8usize);
    let len = g.length();
    let rad = len * uniform(r, 0.8, 1.3);
    let off = uniform(r, 0.0, 0.05 * len);
    let dir = uniform(r, 0.0, 2.0 * PI);
    let c = g.centre();
    circle_polygon(r, [c[0] + off * dir.cos(), c[1] + off * dir.sin()], rad, k)
}

/// One draw of the tissue distribution; `None` when it breaks the placement rule.
fn tissue_draw(cfg: &TissueLevelConfig, n: usize, r: &mut rng::StreamRng) -> Option<Level> {
    let (w, h) = (cfg.width, cfg.height);
    let y_dist = Normal::new(h / 2.0, h / 6.0).ok()?;
    let radius_dist = Normal::new(0.05 * h, 0.005 * h).ok()?;
    let mut level = Level::empty(w, h);
    for i in 0..n {
        let u = uniform(r, -0.15, 0.15);
        let x = w * (0.15 + 0.75 * (i as f64 + 0.5 + u) / n as f64);
        let y = y_dist.sample(r);
        let angle = PI / 2.0 + uniform(r, -cfg.max_angle, cfg.max_angle);
        let s = uniform(r, cfg.min_scale, cfg.max_scale);
        level
            .gates
            .push(Gate::new([x / w, 1.0 - y / h], angle, s, w, h));
    }
    let m = r.random_range(1..=n.min(2));
    let mut pink: Vec<(usize, Vec<P2>)> = Vec::with_capacity(m);
    for j in pick_distinct(r, n, m) {
        let g = &level.gates[j];
        let poly = if r.random_bool(0.5) {
            band(r, g, h)
        } else {
            region(r, g)
        };
        pink.push((j, poly));
    }
    let d = r.random_range(1..=n.min(3));
    let mut deep: Vec<Vec<P2>> = Vec::with_capacity(d);
    for j in pick_distinct(r, n, d) {
        let g = &level.gates[j];
        let side = if r.random_bool(0.5) { 1.0 } else { -1.0 };
        let gap = uniform(r, 10.0, 60.0);
        let k = r.random_range(3..=6usize);
        let rad = radius_dist.sample(r).max(1.0);
        let c = g.centre();
        let along = side * (0.5 * g.length() + gap + rad);
        let e = [g.angle.cos(), g.angle.sin()];
        deep.push(circle_polygon(
            r,
            [c[0] + along * e[0], c[1] + along * e[1]],
            rad,
            k,
        ));
    }

    // The placement rule.
    let start = random_start(w, h);
    let start = [start.x, start.y];
    let grown: Vec<[P2; 4]> = level
        .gates
        .iter()
        .map(|g| {
            let f = GateFrame::of(g);
            f.rect(
                0.5 * f.len + TISSUE_GATE_MARGIN,
                0.5 * f.wid + TISSUE_GATE_MARGIN,
            )
        })
        .collect();
    for (i, g) in level.gates.iter().enumerate() {
        if !on_screen(&g.corners, w, h) || grown[..i].iter().any(|o| convex_overlap(o, &grown[i])) {
            return None;
        }
    }
    for (j, poly) in &pink {
        if !level.gates[*j].corners.iter().all(|&p| in_convex(p, poly))
            || distance_to_convex(start, poly) <= TISSUE_PINK_START_CLEARANCE
        {
            return None;
        }
    }
    for blob in &deep {
        if !on_screen(blob, w, h)
            || distance_to_convex(start, blob) <= TISSUE_DEEP_START_CLEARANCE
            || level
                .gates
                .iter()
                .any(|g| convex_overlap(blob, &g.corners) || convex_overlap(blob, &approach(g)))
        {
            return None;
        }
    }
    let surface = |deep: bool, poly: Vec<P2>| Surface {
        deep,
        vertices_up: poly.into_iter().map(|p| [p[0], h - p[1]]).collect(),
    };
    level.surfaces = pink
        .into_iter()
        .map(|(_, p)| surface(false, p))
        .chain(deep.into_iter().map(|p| surface(true, p)))
        .collect();
    Some(level)
}

/// A tissue level (module docs, "Tissue levels"), deterministic in `seed`, and how many
/// draws it took. `Error::Invalid` naming the field for a bad `cfg`, and naming
/// `max_attempts` when that many draws all broke the placement rule.
pub fn tissue_level_with_attempts(cfg: &TissueLevelConfig, seed: u64) -> Result<(Level, usize)> {
    cfg.validate()?;
    let n = tissue_gate_count(cfg, seed);
    for attempt in 0..cfg.max_attempts {
        let mut r = rng::stream(seed, TISSUE_LEVEL_STREAM, attempt as u64, 0);
        if let Some(level) = tissue_draw(cfg, n, &mut r) {
            return Ok((level, attempt + 1));
        }
    }
    Err(Error::Invalid {
        field: "TissueLevelConfig::max_attempts",
        reason: format!(
            "no tissue level with {}..={} gates of scale {}..={} on {} x {} in {} attempts \
             (seed {seed})",
            cfg.min_gates,
            cfg.max_gates,
            cfg.min_scale,
            cfg.max_scale,
            cfg.width,
            cfg.height,
            cfg.max_attempts
        ),
    })
}

/// A tissue level (module docs, "Tissue levels"): 3 to 6 tilted gates of different sizes
/// with pink tissue around some and deep tissue beside some, deterministic in `seed`.
/// `Error::Invalid` naming the field for a bad `cfg` or after `max_attempts` rejected draws.
pub fn tissue_level(cfg: &TissueLevelConfig, seed: u64) -> Result<Level> {
    tissue_level_with_attempts(cfg, seed).map(|(l, _)| l)
}

/// Draw `attempt` of `seed` under the tissue levels' placement rule: what [`tissue_level`]
/// tries as its attempt `attempt`; `Ok(None)` when the draw breaks the rule.
pub fn tissue_checked_draw(
    cfg: &TissueLevelConfig,
    seed: u64,
    attempt: usize,
) -> Result<Option<Level>> {
    cfg.validate()?;
    let mut r = rng::stream(seed, TISSUE_LEVEL_STREAM, attempt as u64, 0);
    Ok(tissue_draw(cfg, tissue_gate_count(cfg, seed), &mut r))
}

/// The gate count of the tissue levels of `seed` (module docs, "Tissue levels", step 1).
pub fn tissue_gate_count(cfg: &TissueLevelConfig, seed: u64) -> usize {
    rng::stream(seed, TISSUE_LEVEL_STREAM, 0, 1).random_range(cfg.min_gates..=cfg.max_gates)
}
