//! Levels: screen, gates and tissue, and the game's level file `environment_<L>.txt`.
//!
//! Coordinates, in one place:
//! - **screen** pixels, y pointing **down** (the game's; trial files and gate lines);
//! - **fractions** of the screen, y pointing **up** (`GatePos`);
//! - **y-up pixels** (`SurfaceY` lines: fraction times H, not flipped);
//! - the **paper** convention: y up, heading `theta = pi - w`, speed `v = -movement`,
//!   rotation `u = -rotation` ([`to_paper`], [`from_paper`]).
//!
//! Values are kept as the file states them, so that writing a level back gives the same
//! numbers; screen-space polygons are derived from them.

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, read_text, write_text};

/// A point in screen pixels (y down) or, where said, another convention.
pub type P2 = [f64; 2];

/// A gate: a rectangle the needle must cross, with a red bar at each end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Gate {
    /// Centre as fractions of the screen, y up.
    pub pos: P2,
    /// The game's angle `w` of the gate's long axis `e = (cos w, sin w)` (screen).
    pub angle: f64,
    /// The 4 corners of the gate rectangle, screen pixels.
    pub corners: [P2; 4],
    /// The 4 corners of the "top" bar (at the `+e` end), screen pixels.
    pub top: [P2; 4],
    /// The 4 corners of the "bottom" bar (at the `-e` end), screen pixels.
    pub bottom: [P2; 4],
}

impl Gate {
    /// A gate of scale `s` centred at `pos` (fractions, y up) with angle `w`, built as the
    /// game builds it on a `width x height` screen.
    pub fn new(pos: P2, angle: f64, scale: f64, width: f64, height: f64) -> Self {
        let c = [pos[0] * width, (1.0 - pos[1]) * height];
        let e = [angle.cos(), angle.sin()];
        // The corner order of the game's files: the first corner at +n of the first end.
        let n = [e[1], -e[0]];
        let a = 0.05 * height * scale;
        let b = 0.03 * height * scale;
        let bar = (height / 100.0).floor() * scale;
        let p = |t: f64, s: f64| [c[0] + t * e[0] + s * n[0], c[1] + t * e[1] + s * n[1]];
        let rect = |t0: f64, t1: f64| -> [P2; 4] { [p(t0, b), p(t1, b), p(t1, -b), p(t0, -b)] };
        Gate {
            pos,
            angle,
            corners: rect(a, -a),
            top: rect(a, a - bar),
            bottom: rect(-a, -a + bar),
        }
    }

    /// Centre in screen pixels.
    pub fn centre(&self) -> P2 {
        let s = self
            .corners
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
        [s[0] / 4.0, s[1] / 4.0]
    }

    /// The scale `s`: the long side is `0.1 H s`.
    pub fn scale(&self, height: f64) -> f64 {
        self.length() / (0.1 * height)
    }

    /// Length of the long side (along `e`), pixels.
    pub fn length(&self) -> f64 {
        let (s01, s12) = (
            dist(self.corners[0], self.corners[1]),
            dist(self.corners[1], self.corners[2]),
        );
        s01.max(s12)
    }

    /// Length of the short side, pixels.
    pub fn width(&self) -> f64 {
        let (s01, s12) = (
            dist(self.corners[0], self.corners[1]),
            dist(self.corners[1], self.corners[2]),
        );
        s01.min(s12)
    }
}

/// A tissue polygon.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Surface {
    /// Deep tissue (touching it fails the level) or normal tissue.
    pub deep: bool,
    /// Vertices as the file gives them: x in pixels, y in **y-up** pixels.
    pub vertices_up: Vec<P2>,
}

impl Surface {
    /// Vertices in screen pixels (y down) on a screen of height `height`.
    pub fn screen_polygon(&self, height: f64) -> Vec<P2> {
        self.vertices_up
            .iter()
            .map(|p| [p[0], height - p[1]])
            .collect()
    }
}

/// A level of the game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Level {
    /// Screen width W, pixels.
    pub width: f64,
    /// Screen height H, pixels.
    pub height: f64,
    /// Gates, in the order they must be taken.
    pub gates: Vec<Gate>,
    /// Tissue surfaces; where they overlap, the later one wins.
    pub surfaces: Vec<Surface>,
}

fn dist(a: P2, b: P2) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_pi(a: f64) -> f64 {
    // fmod is exact and returns `a` itself when |a| < 2 pi, as a heading nearly always is:
    // the call (a slow software fmod, per step of every rollout's features) is skipped then.
    let mut a = if a.abs() < 2.0 * PI {
        a
    } else {
        a % (2.0 * PI)
    };
    if a <= -PI {
        a += 2.0 * PI;
    } else if a > PI {
        a -= 2.0 * PI;
    }
    a
}

/// Screen state `(x, y_down, w)` to the paper's `(x, y_up, theta)` on a screen of height `h`.
pub fn to_paper(x: f64, y: f64, w: f64, h: f64) -> (f64, f64, f64) {
    (x, h - y, wrap_pi(PI - w))
}

/// The paper's `(x, y_up, theta)` to the screen state `(x, y_down, w)`, `w` in `[0, 2 pi)`.
pub fn from_paper(x: f64, y_up: f64, theta: f64, h: f64) -> (f64, f64, f64) {
    (x, h - y_up, (PI - theta).rem_euclid(2.0 * PI))
}

/// A line-oriented reader that names the file and line of every complaint.
struct Lines<'a> {
    path: &'a Path,
    lines: Vec<(usize, &'a str)>,
    at: usize,
}

impl<'a> Lines<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        let lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty())
            .collect();
        Self { path, lines, at: 0 }
    }

    fn err(&self, line: usize, message: impl Into<String>) -> Error {
        Error::Parse {
            path: self.path.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// The next line, which must be `key: values`; returns its number and the values.
    fn field(&mut self, key: &str) -> Result<(usize, &'a str)> {
        let Some(&(n, l)) = self.lines.get(self.at) else {
            let last = self.lines.last().map_or(0, |l| l.0);
            return Err(self.err(last, format!("file ends where a {key:?} line was expected")));
        };
        self.at += 1;
        let Some((k, v)) = l.split_once(':') else {
            return Err(self.err(n, format!("expected \"{key}: ...\", found {l:?}")));
        };
        if k.trim() != key {
            return Err(self.err(n, format!("expected a {key:?} line, found {:?}", k.trim())));
        }
        Ok((n, v.trim()))
    }

    fn numbers(&mut self, key: &str, count: Option<usize>) -> Result<(usize, Vec<f64>)> {
        let (n, v) = self.field(key)?;
        let mut out = Vec::new();
        for (i, s) in v.split(',').enumerate() {
            let s = s.trim();
            let x: f64 = s.parse().map_err(|_| {
                self.err(n, format!("{key}: value {} is not a number: {s:?}", i + 1))
            })?;
            if !x.is_finite() {
                return Err(self.err(n, format!("{key}: value {} is not finite: {s:?}", i + 1)));
            }
            out.push(x);
        }
        if let Some(c) = count
            && out.len() != c
        {
            return Err(self.err(
                n,
                format!("{key}: expected {c} values, found {}", out.len()),
            ));
        }
        Ok((n, out))
    }

    fn count(&mut self, key: &str) -> Result<usize> {
        let (n, v) = self.field(key)?;
        v.parse()
            .map_err(|_| self.err(n, format!("{key}: expected a whole number, found {v:?}")))
    }

    fn quad(&mut self, kx: &str, ky: &str) -> Result<(usize, [P2; 4])> {
        let (n, xs) = self.numbers(kx, Some(4))?;
        let (_, ys) = self.numbers(ky, Some(4))?;
        Ok((n, [0, 1, 2, 3].map(|i| [xs[i], ys[i]])))
    }

    fn finish(&self) -> Result<()> {
        if let Some(&(n, l)) = self.lines.get(self.at) {
            return Err(self.err(n, format!("unexpected extra line {l:?}")));
        }
        Ok(())
    }
}

/// Fails unless the 4 corners form a rectangle (within 1e-3 of its size).
fn check_rectangle(q: &[P2; 4], what: &str, lines: &Lines<'_>, line: usize) -> Result<()> {
    let side = |i: usize| [q[(i + 1) % 4][0] - q[i][0], q[(i + 1) % 4][1] - q[i][1]];
    let size = dist(q[0], q[2]).max(1e-9);
    let tol = 1e-3 * size;
    for i in 0..4 {
        let (a, b) = (side(i), side((i + 1) % 4));
        let dot = (a[0] * b[0] + a[1] * b[1]) / size;
        let opposite = side((i + 2) % 4);
        if dot.abs() > tol || (a[0] + opposite[0]).abs() > tol || (a[1] + opposite[1]).abs() > tol {
            return Err(lines.err(
                line,
                format!("{what}: the 4 corners are not a rectangle: {q:?}"),
            ));
        }
    }
    if dist(q[0], q[1]) < 1e-9 || dist(q[1], q[2]) < 1e-9 {
        return Err(lines.err(line, format!("{what}: the rectangle has no area: {q:?}")));
    }
    Ok(())
}

impl Level {
    /// An empty level (no gates, no tissue) on a `width x height` screen.
    pub fn empty(width: f64, height: f64) -> Self {
        Self {
            width,
            height,
            gates: Vec::new(),
            surfaces: Vec::new(),
        }
    }

    /// Parses the text of a level file; `path` names it in errors.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let mut l = Lines::new(path, text);
        let (n, dims) = l.numbers("Dimensions", Some(2))?;
        if dims.iter().any(|&d| d <= 0.0) {
            return Err(l.err(n, format!("Dimensions must be positive, found {dims:?}")));
        }
        let mut level = Level::empty(dims[0], dims[1]);
        let n_gates = l.count("Gates")?;
        for g in 0..n_gates {
            let (_, pos) = l.numbers("GatePos", Some(3))?;
            let (n, corners) = l.quad("GateX", "GateY")?;
            check_rectangle(&corners, &format!("gate {g}"), &l, n)?;
            let (n, top) = l.quad("TopX", "TopY")?;
            check_rectangle(&top, &format!("gate {g} top bar"), &l, n)?;
            let (n, bottom) = l.quad("BottomX", "BottomY")?;
            check_rectangle(&bottom, &format!("gate {g} bottom bar"), &l, n)?;
            level.gates.push(Gate {
                pos: [pos[0], pos[1]],
                angle: pos[2],
                corners,
                top,
                bottom,
            });
        }
        let n_surfaces = l.count("Surfaces")?;
        for s in 0..n_surfaces {
            let (n, v) = l.field("IsDeepTissue")?;
            let deep = match v {
                "true" => true,
                "false" => false,
                _ => {
                    return Err(l.err(
                        n,
                        format!("IsDeepTissue must be true or false, found {v:?}"),
                    ));
                }
            };
            let (n, xs) = l.numbers("SurfaceX", None)?;
            let (_, ys) = l.numbers("SurfaceY", None)?;
            if xs.len() != ys.len() {
                return Err(l.err(
                    n,
                    format!(
                        "surface {s}: {} x values but {} y values",
                        xs.len(),
                        ys.len()
                    ),
                ));
            }
            if xs.len() < 3 {
                return Err(l.err(
                    n,
                    format!(
                        "surface {s}: a polygon needs 3 vertices, found {}",
                        xs.len()
                    ),
                ));
            }
            level.surfaces.push(Surface {
                deep,
                vertices_up: xs.iter().zip(&ys).map(|(&x, &y)| [x, y]).collect(),
            });
        }
        l.finish()?;
        Ok(level)
    }

    /// Reads `environment_<L>.txt`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::parse(&read_text(path)?, path)
    }

    /// The level file's text.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let join = |v: &mut dyn Iterator<Item = f64>| {
            v.map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",")
        };
        let _ = writeln!(s, "Dimensions: {},{}", self.width, self.height);
        let _ = writeln!(s, "Gates: {}", self.gates.len());
        for g in &self.gates {
            let _ = writeln!(s, "GatePos: {:?},{:?},{:?}", g.pos[0], g.pos[1], g.angle);
            for (k, q) in [("Gate", &g.corners), ("Top", &g.top), ("Bottom", &g.bottom)] {
                let _ = writeln!(s, "{k}X: {}", join(&mut q.iter().map(|p| p[0])));
                let _ = writeln!(s, "{k}Y: {}", join(&mut q.iter().map(|p| p[1])));
            }
        }
        let _ = writeln!(s, "Surfaces: {}", self.surfaces.len());
        for f in &self.surfaces {
            let _ = writeln!(s, "IsDeepTissue: {}", f.deep);
            let _ = writeln!(
                s,
                "SurfaceX: {}",
                join(&mut f.vertices_up.iter().map(|p| p[0]))
            );
            let _ = writeln!(
                s,
                "SurfaceY: {}",
                join(&mut f.vertices_up.iter().map(|p| p[1]))
            );
        }
        s
    }

    /// Writes the level file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        write_text(path.as_ref(), &self.to_text())
    }

    /// The needle's start: pixel `(0.05 W, 0.1 H)` (fractions (0.05, 0.90), y up), heading
    /// right (`w = pi`).
    pub fn start(&self) -> (f64, f64, f64) {
        (0.05 * self.width, 0.1 * self.height, PI)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_pi_is_the_fmod_formula_bit_for_bit() {
        let fmod_formula = |a: f64| {
            let mut a = a % (2.0 * PI);
            if a <= -PI {
                a += 2.0 * PI;
            } else if a > PI {
                a -= 2.0 * PI;
            }
            a
        };
        let tau = 2.0 * PI;
        let mut cases = vec![0.0, -0.0, PI, -PI, tau, -tau, 1e300, -1e300, f64::INFINITY];
        for b in [tau, -tau, 2.0 * tau] {
            let mut x = b;
            for _ in 0..64 {
                cases.extend([x, -x]);
                x = f64::from_bits(x.to_bits() - 1); // every value just below the boundary
            }
        }
        cases.extend((0..20_000).map(|i| -40.0 + i as f64 * 0.004));
        for a in cases {
            assert_eq!(wrap_pi(a).to_bits(), fmod_formula(a).to_bits(), "a = {a:e}");
        }
        assert!(wrap_pi(f64::NAN).is_nan());
    }

    #[test]
    fn gate_built_like_the_game_matches_a_recorded_gate() {
        // Level 5's first gate: GatePos 0.3,0.5,pi/2, scale 4 on 1920x1080.
        let g = Gate::new([0.3, 0.5], PI / 2.0, 4.0, 1920.0, 1080.0);
        let want = [
            [705.6, 756.0],
            [705.6, 324.0],
            [446.4, 324.0],
            [446.4, 756.0],
        ];
        for (p, q) in g.corners.iter().zip(&want) {
            assert!(
                (p[0] - q[0]).abs() < 1e-9 && (p[1] - q[1]).abs() < 1e-9,
                "{p:?} vs {q:?}"
            );
        }
        assert!((g.top[1][1] - 716.0).abs() < 1e-9 && (g.bottom[1][1] - 364.0).abs() < 1e-9);
        assert!((g.scale(1080.0) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn paper_convention_round_trips() {
        let (x, y, t) = to_paper(96.0, 108.0, PI, 1080.0);
        assert_eq!((x, y), (96.0, 972.0));
        assert!(t.abs() < 1e-15);
        let (_, y2, w2) = from_paper(x, y, t, 1080.0);
        assert_eq!(y2, 108.0);
        assert!((w2 - PI).abs() < 1e-15);
    }
}
