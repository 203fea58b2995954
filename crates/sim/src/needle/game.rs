//! The game's physics tick, gate status, tissue damage, end of level and score.
//!
//! One tick (20 ms), as the game does it:
//! 1. the surface the tip is in: the *pre-move* tip's pixel, tested at its centre
//!    (`floor(x) + 0.5, floor(y) + 0.5`, [`pixel_centre`]) against every surface polygon
//!    with an even-odd crossing test (Android's `Region.contains` on a rasterised path); the
//!    last one in the level's list that contains it wins;
//! 2. commands adjusted: outside tissue |movement| is clipped to 75 px; in normal tissue the
//!    rotation is halved, and if |rotation / 2| > 0.01 the surface takes
//!    `100 (|rotation / 2| - 0.01)` damage and the rotation becomes `0.02 sign(rotation)`; in
//!    deep tissue nothing moves and the level fails;
//! 3. `w += rotation`, then the tip moves `movement (cos w, sin w)` along the *new*
//!    heading, then `w` is wrapped into `[0, 2 pi]`;
//! 4. every gate's status is updated with the new tip position, its pixel centre tested
//!    against the gate's and bars' rectangles the same way.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::level::{Level, P2};

/// Clip of |movement| outside tissue, pixels per tick.
pub const MAX_MOVEMENT: f64 = 75.0;
/// Milliseconds per tick.
pub const TICK_MS: f64 = 20.0;
/// The game's time limit, milliseconds.
pub const TIME_LIMIT_MS: f64 = 10_000.0;

/// The needle: tip position (screen pixels, y down) and heading `w`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Needle {
    /// Tip x.
    pub x: f64,
    /// Tip y (down).
    pub y: f64,
    /// Heading `w`.
    pub w: f64,
}

/// A gate's progress.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GateStatus {
    /// Not touched yet.
    #[default]
    Untouched,
    /// The tip is, or was, inside it while it was next.
    Entered,
    /// Entered and left without touching a bar: cleared.
    Passed,
    /// A bar was touched before it was passed: broken.
    Failed,
}

/// Which kind of surface the tip is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Medium {
    /// No tissue.
    Air,
    /// Normal tissue, with the surface's index.
    Tissue(usize),
    /// Deep tissue, with the surface's index.
    Deep(usize),
}

/// The outcome of an attempt, as the CLI's JSON reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Gates the tip entered while they were next.
    pub gates_entered: usize,
    /// Gates passed.
    pub gates_cleared: usize,
    /// Gates broken (a bar touched).
    pub gates_broken: usize,
    /// Whether the tip left the screen on the right.
    pub finished: bool,
    /// Whether the tip touched deep tissue.
    pub deep_tissue: bool,
    /// Total tissue damage.
    pub damage: f64,
    /// The game's score.
    pub score: f64,
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(p: P2, poly: &[P2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// An axis-aligned box around a polygon, one pixel wider on every side: a point outside
/// it is outside the polygon whatever the rounding of the crossing test, so the test can
/// be skipped (most ticks are far from most gates and surfaces).
#[derive(Clone, Copy, Debug)]
struct Bounds {
    min: P2,
    max: P2,
}

impl Bounds {
    fn of<'a>(points: impl IntoIterator<Item = &'a P2>) -> Self {
        let mut b = Bounds {
            min: [f64::INFINITY; 2],
            max: [f64::NEG_INFINITY; 2],
        };
        for p in points {
            for k in 0..2 {
                b.min[k] = b.min[k].min(p[k] - 1.0);
                b.max[k] = b.max[k].max(p[k] + 1.0);
            }
        }
        b
    }

    fn contains(&self, p: P2) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
}

/// A polygon's even-odd test at pixel centres, answered per pixel row: for each row whose
/// centre line crosses the polygon's bounds, the sorted x of the edges
/// [`point_in_polygon`] counts on that line, each computed by its formula. A centre
/// `(x, row + 0.5)` is inside when an odd number of them lie right of `x`, which is the
/// test's answer bit for bit, in a binary search instead of a walk over every edge.
#[derive(Clone, Debug)]
struct RowCrossings {
    /// The first row's index (`floor` of its centre's y).
    first: f64,
    /// Per row, where its crossings start in `xs`; one more entry ends the last row.
    starts: Vec<usize>,
    xs: Vec<f64>,
}

impl RowCrossings {
    /// Rows beyond this many are left to the polygon test (a surface reaching far off
    /// the screen would cost memory for rows no tip reaches).
    const MAX_ROWS: f64 = 65_536.0;
    /// Nor a table of more crossings than this (a polygon of many long edges).
    const MAX_CROSSINGS: usize = 1 << 20;

    fn of(poly: &[P2], b: &Bounds) -> Option<Self> {
        let (first, last) = (b.min[1].floor(), b.max[1].floor());
        // Infinite or NaN bounds fail the range test too.
        if poly.len() < 3
            || (last - first).partial_cmp(&Self::MAX_ROWS) != Some(std::cmp::Ordering::Less)
        {
            return None;
        }
        let rows = (last - first) as usize + 1;
        let n = poly.len();
        // The rows an edge may cross: its y-range and one more row each side (the test's
        // own condition then decides each row), edge by edge rather than every edge on
        // every row.
        let span = |a: P2, b: P2| {
            let (lo, hi) = (a[1].min(b[1]), a[1].max(b[1]));
            let s = ((lo - 0.5 - first).floor() - 1.0).max(0.0) as usize;
            let e = ((hi - 0.5 - first).ceil() + 1.0).min((rows - 1) as f64) as usize;
            s..e + 1
        };
        let edges = || (0..n).map(|i| (poly[i], poly[(i + n - 1) % n]));
        if edges().map(|(a, b)| span(a, b).len()).sum::<usize>() > Self::MAX_CROSSINGS {
            return None;
        }
        let mut hits: Vec<(usize, f64)> = Vec::new();
        for (a, b) in edges() {
            for r in span(a, b) {
                let py = first + r as f64 + 0.5;
                if (a[1] > py) != (b[1] > py) {
                    hits.push((r, (b[0] - a[0]) * (py - a[1]) / (b[1] - a[1]) + a[0]));
                }
            }
        }
        if hits.iter().any(|h| h.1.is_nan()) {
            return None;
        }
        hits.sort_by(|h, g| h.0.cmp(&g.0).then(h.1.total_cmp(&g.1)));
        let mut starts = vec![0; rows + 1];
        for &(r, _) in &hits {
            starts[r + 1] += 1;
        }
        for r in 0..rows {
            starts[r + 1] += starts[r];
        }
        let xs = hits.into_iter().map(|h| h.1).collect();
        Some(Self { first, starts, xs })
    }

    /// The test at pixel centre `p`, or `None` off the rows (then no pixel centre).
    fn contains(&self, p: P2) -> Option<bool> {
        let r = p[1] - 0.5 - self.first;
        if !(0.0..(self.starts.len() - 1) as f64).contains(&r) || r.fract() != 0.0 {
            return None;
        }
        let r = r as usize;
        let xs = &self.xs[self.starts[r]..self.starts[r + 1]];
        let right = xs.len() - xs.partition_point(|&x| x <= p[0]);
        Some(right % 2 == 1)
    }
}

/// A surface prepared for the tick: screen polygon, bounds and row crossings.
#[derive(Clone, Debug)]
struct PreparedSurface {
    deep: bool,
    poly: Vec<P2>,
    bounds: Bounds,
    rows: Option<RowCrossings>,
}

impl PreparedSurface {
    /// The even-odd test at pixel centre `p`.
    fn contains_centre(&self, p: P2) -> bool {
        self.bounds.contains(p)
            && self
                .rows
                .as_ref()
                .and_then(|r| r.contains(p))
                .unwrap_or_else(|| point_in_polygon(p, &self.poly))
    }

    /// The even-odd test at any point.
    fn contains(&self, p: P2) -> bool {
        self.bounds.contains(p) && point_in_polygon(p, &self.poly)
    }
}

/// A level prepared for fast ticks: polygons in screen space with their bounds. The
/// simulator reads surfaces and gates from here, so `level` is not to be changed after
/// [`World::new`].
#[derive(Clone, Debug)]
pub struct World {
    /// The level.
    pub level: Level,
    surfaces: Vec<PreparedSurface>,
    /// Per gate: the bounds of its rectangle and both bars.
    gate_bounds: Vec<Bounds>,
}

impl World {
    /// Prepares `level`.
    pub fn new(level: Level) -> Self {
        let surfaces = level
            .surfaces
            .iter()
            .map(|s| {
                let poly = s.screen_polygon(level.height);
                let bounds = Bounds::of(&poly);
                let rows = RowCrossings::of(&poly, &bounds);
                PreparedSurface {
                    deep: s.deep,
                    poly,
                    bounds,
                    rows,
                }
            })
            .collect();
        let gate_bounds = level
            .gates
            .iter()
            .map(|g| Bounds::of(g.corners.iter().chain(&g.top).chain(&g.bottom)))
            .collect();
        Self {
            level,
            surfaces,
            gate_bounds,
        }
    }

    /// The medium at the tip, tested as the game does: the centre of the tip's pixel
    /// ([`pixel_centre`]), the last containing surface winning.
    pub fn medium(&self, x: f64, y: f64) -> Medium {
        let p = pixel_centre(x, y);
        for (i, s) in self.surfaces.iter().enumerate().rev() {
            if s.contains_centre(p) {
                return if s.deep {
                    Medium::Deep(i)
                } else {
                    Medium::Tissue(i)
                };
            }
        }
        Medium::Air
    }

    /// Whether `p` lies in deep tissue (exact point, no truncation).
    pub fn in_deep_tissue(&self, p: P2) -> bool {
        self.surfaces
            .iter()
            .rev()
            .find(|s| s.contains(p))
            .is_some_and(|s| s.deep)
    }
}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    /// The medium at the pre-move tip.
    pub medium: Medium,
    /// Movement after adjustment.
    pub movement: f64,
    /// Rotation after adjustment.
    pub rotation: f64,
    /// Damage taken this tick.
    pub damage: f64,
    /// Whether the tick broke a gate ([`Game::update_gates`]; [`step`] leaves it `false`).
    pub broke_gate: bool,
}

/// Moves `n` by one tick of the commands, as the game does (steps 1-3 of the module docs).
pub fn step(world: &World, n: &mut Needle, movement: f64, rotation: f64) -> Tick {
    let medium = world.medium(n.x, n.y);
    let (mut mv, mut rot, mut damage) = (movement, rotation, 0.0);
    match medium {
        Medium::Air => mv = mv.clamp(-MAX_MOVEMENT, MAX_MOVEMENT),
        Medium::Tissue(_) => {
            rot /= 2.0;
            if rot.abs() > 0.01 {
                damage = 100.0 * (rot.abs() - 0.01);
                rot = 0.02 * rot.signum();
            }
        }
        Medium::Deep(_) => {
            mv = 0.0;
            rot = 0.0;
        }
    }
    n.w += rot;
    n.x += mv * n.w.cos();
    n.y += mv * n.w.sin();
    if n.w > 2.0 * PI {
        n.w -= 2.0 * PI;
    } else if n.w < 0.0 {
        n.w += 2.0 * PI;
    }
    Tick {
        medium,
        movement: mv,
        rotation: rot,
        damage,
        broke_gate: false,
    }
}

/// The centre of the pixel a tip at `(x, y)` is in: the point the game tests against
/// surfaces, gates and bars (`floor`, not truncation: a tip left of or above the screen is
/// in a negative pixel).
pub fn pixel_centre(x: f64, y: f64) -> P2 {
    [floor(x) + 0.5, floor(y) + 0.5]
}

/// `x.floor()`, exactly (but for the sign of a zero, which `+ 0.5` erases), without the
/// library call that baseline x86-64 makes for it (SSE2 has no rounding instruction): a
/// truncating conversion, one down for negative non-integers.
#[inline]
fn floor(x: f64) -> f64 {
    // Beyond 2^52 every f64 is an integer; NaN and infinities fail the test too.
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t > x { t - 1.0 } else { t }
    } else {
        x.floor()
    }
}

/// Whether a tip at `p` is inside the rectangle given by 4 corners in order, as the game
/// decides it: its pixel centre ([`pixel_centre`]) by the even-odd rule.
pub fn in_quad(p: P2, q: &[P2; 4]) -> bool {
    point_in_polygon(pixel_centre(p[0], p[1]), q)
}

/// A game in progress: the needle, gate statuses, damage, path length and time.
#[derive(Clone, Debug)]
pub struct Game<'w> {
    world: &'w World,
    /// The needle.
    pub needle: Needle,
    /// Status of each gate.
    pub gates: Vec<GateStatus>,
    /// Whether each gate was ever entered while it was next (a gate broken on the way out
    /// was entered too).
    pub entered: Vec<bool>,
    /// Damage per surface.
    pub damage: Vec<f64>,
    /// Whether deep tissue was touched.
    pub deep_tissue: bool,
    /// Tip path length in screen fractions (x/W, y/H).
    pub path_length: f64,
    /// Ticks played.
    pub ticks: usize,
}

impl<'w> Game<'w> {
    /// A new game with the needle at `needle`.
    pub fn new(world: &'w World, needle: Needle) -> Self {
        Self {
            world,
            needle,
            gates: vec![GateStatus::Untouched; world.level.gates.len()],
            entered: vec![false; world.level.gates.len()],
            damage: vec![0.0; world.level.surfaces.len()],
            deep_tissue: false,
            path_length: 0.0,
            ticks: 0,
        }
    }

    /// The world played in.
    pub fn world(&self) -> &'w World {
        self.world
    }

    /// Index of the first gate neither passed nor failed.
    pub fn next_gate(&self) -> Option<usize> {
        self.gates
            .iter()
            .position(|s| !matches!(s, GateStatus::Passed | GateStatus::Failed))
    }

    /// Whether the level is over: finished (off the right edge), deep tissue, or a surface
    /// with damage 100.
    pub fn is_over(&self) -> bool {
        self.finished() || self.failed()
    }

    /// Whether the tip left the screen on the right.
    pub fn finished(&self) -> bool {
        self.needle.x > self.world.level.width
    }

    /// Whether the level failed.
    pub fn failed(&self) -> bool {
        self.deep_tissue || self.damage.iter().any(|&d| d >= 100.0)
    }

    /// Plays one tick of raw commands.
    pub fn tick(&mut self, movement: f64, rotation: f64) -> Tick {
        let before = self.needle;
        let t = self.tick_without_path(movement, rotation);
        self.add_path(before, self.needle);
        t
    }

    /// [`Game::tick`] but for the path length, for rollouts that add it later to the
    /// plays they keep ([`Game::add_path`], tick by tick: the same sum): its `hypot` is a
    /// tenth of a planner's rollout.
    pub fn tick_without_path(&mut self, movement: f64, rotation: f64) -> Tick {
        let mut t = step(self.world, &mut self.needle, movement, rotation);
        match t.medium {
            Medium::Tissue(i) => self.damage[i] += t.damage,
            Medium::Deep(_) => self.deep_tissue = true,
            Medium::Air => {}
        }
        self.ticks += 1;
        t.broke_gate = self.update_gates();
        t
    }

    /// Adds the move of one tick from `before` to `after` to the path length.
    pub fn add_path(&mut self, before: Needle, after: Needle) {
        let (w, h) = (self.world.level.width, self.world.level.height);
        self.path_length += ((after.x - before.x) / w).hypot((after.y - before.y) / h);
    }

    /// Updates every gate with the tip where it is now; returns whether a gate broke.
    pub fn update_gates(&mut self) -> bool {
        let p = pixel_centre(self.needle.x, self.needle.y);
        let next = self.next_gate();
        let gates = &self.world.level.gates;
        let mut broke = false;
        for (i, (g, b)) in gates.iter().zip(&self.world.gate_bounds).enumerate() {
            let s = &mut self.gates[i];
            let near = b.contains(p);
            if near
                && *s != GateStatus::Passed
                && (point_in_polygon(p, &g.top) || point_in_polygon(p, &g.bottom))
            {
                broke |= *s != GateStatus::Failed;
                *s = GateStatus::Failed;
            } else if near && point_in_polygon(p, &g.corners) {
                if next == Some(i) && *s == GateStatus::Untouched {
                    *s = GateStatus::Entered;
                    self.entered[i] = true;
                }
            } else if *s == GateStatus::Entered {
                *s = GateStatus::Passed;
            }
        }
        broke
    }

    /// The outcome so far, with the game's score for `elapsed_ms` of play.
    pub fn outcome(&self, elapsed_ms: f64) -> Outcome {
        let n = self.gates.len();
        let count = |f: &dyn Fn(&GateStatus) -> bool| self.gates.iter().filter(|s| f(s)).count();
        let passed = count(&|s| *s == GateStatus::Passed);
        let failed = count(&|s| *s == GateStatus::Failed);
        let entered = self.entered.iter().filter(|&&e| e).count();
        // `+ 0.0` turns the empty sum -0.0 into 0.0.
        let damage: f64 = self.damage.iter().sum::<f64>() + 0.0;
        let gate_score = if n == 0 {
            1000.0
        } else {
            1000.0 * passed as f64 / n as f64
        };
        let remaining = (TIME_LIMIT_MS - elapsed_ms).max(0.0);
        let time_score = if remaining > 5000.0 {
            1000.0
        } else {
            1000.0 * remaining / 5000.0
        };
        let score = gate_score - 50.0 * self.path_length - 4.0 * damage + time_score
            - if self.deep_tissue { 1000.0 } else { 0.0 };
        Outcome {
            gates_entered: entered,
            gates_cleared: passed,
            gates_broken: failed,
            finished: self.finished(),
            deep_tissue: self.deep_tissue,
            damage,
            score,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The medium by the module docs' rule, each surface's polygon tested in full.
    fn medium_by_polygons(world: &World, x: f64, y: f64) -> Medium {
        let p = pixel_centre(x, y);
        for (i, s) in world.level.surfaces.iter().enumerate().rev() {
            if point_in_polygon(p, &s.screen_polygon(world.level.height)) {
                return if s.deep {
                    Medium::Deep(i)
                } else {
                    Medium::Tissue(i)
                };
            }
        }
        Medium::Air
    }

    #[test]
    fn row_crossings_give_the_polygon_test() {
        use crate::needle::generate::{TissueLevelConfig, tissue_level};
        use rand::Rng;
        let mut rng = skillplan_core::rng::stream(7, 0, 0, 0);
        let mut tested = 0;
        for seed in 0..12 {
            let level = tissue_level(&TissueLevelConfig::default(), seed).unwrap();
            let world = World::new(level);
            assert!(world.surfaces.iter().all(|s| s.rows.is_some()));
            let (w, h) = (world.level.width, world.level.height);
            // Points on every edge (a crossing at the pixel centre itself, or a vertex on
            // the row's centre line) and around them, then anywhere on and off the screen.
            let mut points = Vec::new();
            for s in &world.level.surfaces {
                let poly = s.screen_polygon(h);
                for (k, a) in poly.iter().enumerate() {
                    let b = poly[(k + 1) % poly.len()];
                    for t in 0..=40 {
                        let t = f64::from(t) / 40.0;
                        let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
                        for (dx, dy) in
                            [(0.0, 0.0), (0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (1.0, -1.0)]
                        {
                            points.push((x + dx, y + dy));
                            points.push(((x + dx).floor() + 0.5, (y + dy).floor() + 0.5));
                        }
                    }
                }
            }
            for _ in 0..20_000 {
                points.push((
                    rng.random_range(-50.0..w + 50.0),
                    rng.random_range(-50.0..h + 50.0),
                ));
            }
            for (x, y) in points {
                assert_eq!(
                    world.medium(x, y),
                    medium_by_polygons(&world, x, y),
                    "seed {seed} at ({x}, {y})"
                );
                tested += 1;
            }
        }
        assert!(tested > 240_000);
    }

    /// The module docs' gate rule, every gate's polygons tested at every tick.
    fn update_every_gate(game: &mut Game<'_>) {
        let p = pixel_centre(game.needle.x, game.needle.y);
        let next = game.next_gate();
        for (i, g) in game.world.level.gates.iter().enumerate() {
            let s = &mut game.gates[i];
            if *s != GateStatus::Passed
                && (point_in_polygon(p, &g.top) || point_in_polygon(p, &g.bottom))
            {
                *s = GateStatus::Failed;
            } else if point_in_polygon(p, &g.corners) {
                if next == Some(i) && *s == GateStatus::Untouched {
                    *s = GateStatus::Entered;
                    game.entered[i] = true;
                }
            } else if *s == GateStatus::Entered {
                *s = GateStatus::Passed;
            }
        }
    }

    /// Random walks through crowded levels (10 gates, some touching) and levels with
    /// turned gates, from gate corners: a tick (which skips the gates whose bounds do not
    /// hold the tip) gives every status the rule gives, and says when it broke a gate.
    #[test]
    fn a_tick_updates_the_gates_by_the_rule_and_tells_when_it_broke_one() {
        use crate::needle::generate::{
            RandomLevelConfig, TissueLevelConfig, random_level, tissue_level,
        };
        use rand::Rng;
        let mut rng = skillplan_core::rng::stream(11, 0, 0, 0);
        let (mut ticks, mut passed, mut broken) = (0, 0, 0);
        for seed in 0..16 {
            let level = if seed % 2 == 0 {
                let cfg = RandomLevelConfig {
                    n_gates: 10,
                    max_attempts: 100_000,
                    ..RandomLevelConfig::default()
                };
                random_level(&cfg, seed).unwrap()
            } else {
                tissue_level(&TissueLevelConfig::default(), seed).unwrap()
            };
            let world = World::new(level);
            let corners: Vec<P2> = world
                .level
                .gates
                .iter()
                .flat_map(|g| g.corners.iter().chain(&g.top).chain(&g.bottom).copied())
                .collect();
            let n = world.level.gates.len();
            for walk in 0..40 {
                // From a corner of a gate (12 points each) that is next: the gates before
                // it passed, as in a play.
                let (start, next) = if walk % 2 == 0 {
                    let k = rng.random_range(0..corners.len());
                    let c = corners[k];
                    let w = rng.random_range(0.0..2.0 * PI);
                    (
                        Needle {
                            x: c[0],
                            y: c[1],
                            w,
                        },
                        k / 12,
                    )
                } else {
                    let needle = Needle {
                        x: rng.random_range(0.0..world.level.width),
                        y: rng.random_range(0.0..world.level.height),
                        w: rng.random_range(0.0..2.0 * PI),
                    };
                    (needle, rng.random_range(0..n))
                };
                let mut fast = Game::new(&world, start);
                fast.gates[..next].fill(GateStatus::Passed);
                let mut full = fast.clone();
                let count = |g: &Game<'_>, status| g.gates.iter().filter(|s| **s == status).count();
                for _ in 0..300 {
                    let (mv, rot) = (rng.random_range(0.0..12.0), rng.random_range(-0.2..0.2));
                    let before = count(&fast, GateStatus::Failed);
                    let t = fast.tick_without_path(mv, rot);
                    step(&world, &mut full.needle, mv, rot);
                    update_every_gate(&mut full);
                    assert_eq!(fast.needle, full.needle);
                    assert_eq!(fast.gates, full.gates, "seed {seed}, walk {walk}");
                    assert_eq!(fast.entered, full.entered);
                    assert_eq!(t.broke_gate, count(&fast, GateStatus::Failed) > before);
                    broken += usize::from(t.broke_gate);
                    ticks += 1;
                }
                passed += count(&fast, GateStatus::Passed) - next;
            }
        }
        // The walks did go through gates and break them.
        assert!(
            ticks == 16 * 40 * 300 && passed > 20 && broken > 100,
            "{passed} {broken}"
        );
    }

    #[test]
    fn a_surface_past_the_row_limit_keeps_the_polygon_test() {
        let mut level = Level::empty(1920.0, 1080.0);
        level.surfaces.push(super::super::level::Surface {
            deep: false,
            vertices_up: vec![[100.0, -1e6], [200.0, -1e6], [200.0, 500.0], [100.0, 500.0]],
        });
        let world = World::new(level);
        assert!(world.surfaces[0].rows.is_none());
        assert_eq!(world.medium(150.0, 1080.0 - 400.0), Medium::Tissue(0));
        assert_eq!(world.medium(250.0, 1080.0 - 400.0), Medium::Air);
        assert_eq!(world.medium(150.0, 1080.0 - 600.0), Medium::Air);
    }

    /// A polygon of many long edges (a fuzzed level had one: building its rows took more
    /// than a second) gets no table, and the same answers by the polygon test.
    #[test]
    fn a_polygon_past_the_crossing_limit_keeps_the_polygon_test() {
        let mut level = Level::empty(1920.0, 1080.0);
        // A zigzag of 1200 teeth between y = 0 and y = 1000 (up), closed along the bottom:
        // every tooth's edges cross about 1000 rows, 2.4 million crossings in all.
        let mut v: Vec<P2> = (0..=2400)
            .map(|i| [f64::from(i) * 0.5, if i % 2 == 0 { 0.0 } else { 1000.0 }])
            .collect();
        v.push([1200.0, -10.0]);
        v.push([0.0, -10.0]);
        level.surfaces.push(super::super::level::Surface {
            deep: false,
            vertices_up: v,
        });
        let world = World::new(level);
        assert!(world.surfaces[0].rows.is_none());
        for (x, y) in [
            (100.25, 1075.0),
            (100.75, 1075.0),
            (600.1, 500.0),
            (1500.0, 500.0),
        ] {
            assert_eq!(
                world.medium(x, y),
                medium_by_polygons(&world, x, y),
                "({x}, {y})"
            );
        }
    }

    #[test]
    fn floor_is_the_library_floor() {
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            f64::EPSILON,
            -f64::EPSILON,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_497.0,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        // Integers of the screen and their neighbours one ulp either side.
        for i in -3000..3000 {
            let v = i as f64;
            xs.extend([v, v.next_up(), v.next_down(), v + 0.5]);
        }
        for x in xs {
            // `+ 0.5` as the pixel centre adds: the sign of a zero is the one difference.
            assert_eq!(floor(x) + 0.5, x.floor() + 0.5, "floor({x:e})");
        }
        assert!(floor(f64::NAN).is_nan());
    }
}
