//! Learn two skills from demonstrations and plan them in a scene never seen.
//!
//! A point robot in the plane reaches an object around a round obstacle (APPROACH), then
//! moves onto it (PLACE). A scripted, noisy expert demonstrates the task in a few scenes;
//! the demonstrations are split into the two actions by the predicate "near the object",
//! a skill model (GMM over object-relative features) is learned per action, and the
//! cross-entropy planner chains both actions in a new scene, with PLACE's model as the goal
//! of APPROACH. Prints the cost curve of each action and where the robot ended.
//!
//! Run: `cargo run --release --example quickstart`

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use skillplan::core::cem::{CemConfig, Problem, Rejection, Surrogate};
use skillplan::core::gmm::{GmmConfig, Rows};
use skillplan::core::rng;
use skillplan::core::segment::{PredicateTable, Rule, Segmenter};
use skillplan::core::skill::{SkillLibrary, SkillModel};
use skillplan::core::task::{ActionProblem, ChainConfig, run_chain};

type P2 = [f64; 2];

#[derive(Clone, Copy, Debug)]
struct Scene {
    start: P2,
    object: P2,
    obstacle: P2,
    radius: f64,
}

const NEAR: f64 = 0.8;
const APPROACH_STEPS: usize = 30;
const PLACE_STEPS: usize = 8;

fn dist(a: P2, b: P2) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Scene {
    fn clearance(&self, p: P2) -> f64 {
        dist(p, self.obstacle) - self.radius
    }

    /// Per-step features of an action; `prev` gives the step's speed.
    fn features(&self, action: &str, s: f64, p: P2, prev: P2, out: &mut Vec<f64>) {
        let (dx, dy) = (p[0] - self.object[0], p[1] - self.object[1]);
        match action {
            "APPROACH" => out.extend([s, dx, dy, self.clearance(p)]),
            _ => out.extend([s, dx, dy, dist(p, prev)]),
        }
    }
}

/// A quadratic Bezier from `a` through control `c` to `b`, `n` steps after `a`.
fn bezier(a: P2, c: P2, b: P2, n: usize) -> Vec<P2> {
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let (u, v, w) = ((1.0 - t) * (1.0 - t), 2.0 * t * (1.0 - t), t * t);
            [
                u * a[0] + v * c[0] + w * b[0],
                u * a[1] + v * c[1] + w * b[1],
            ]
        })
        .collect()
}

/// A noisy expert: around the top of the obstacle to a point left of the object, then onto
/// it. Returns every visited point, starting at the start.
fn demonstrate(scene: &Scene, rng: &mut impl Rng) -> Vec<P2> {
    let noise = Normal::new(0.0, 0.03).unwrap();
    let over = [
        scene.obstacle[0],
        scene.obstacle[1] + 2.0 * scene.radius + 0.6,
    ];
    let pre = [
        scene.object[0] - 0.6,
        scene.object[1] + rng.random_range(-0.1..0.1),
    ];
    let mut path = vec![scene.start];
    let steps = rng.random_range(26..34);
    path.extend(bezier(scene.start, over, pre, steps));
    let end = path[path.len() - 1];
    path.extend(bezier(end, end, scene.object, rng.random_range(6..10)));
    for p in path.iter_mut().skip(1) {
        p[0] += noise.sample(rng);
        p[1] += noise.sample(rng);
    }
    path
}

fn random_scene(rng: &mut impl Rng, shift: f64) -> Scene {
    let object = [
        rng.random_range(6.0..8.0) + shift,
        rng.random_range(-1.0..1.0) + shift,
    ];
    Scene {
        start: [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)],
        object,
        obstacle: [
            object[0] / 2.0,
            object[1] / 2.0 + rng.random_range(-0.3..0.3),
        ],
        radius: rng.random_range(0.8..1.2),
    }
}

/// Learns APPROACH and PLACE from `n` demonstrations.
fn learn(n: usize, seed: u64) -> SkillLibrary {
    let seg = Segmenter::new(
        &["near"],
        vec![Rule::new("PLACE").when("near", true), Rule::new("APPROACH")],
        2,
    )
    .unwrap();
    let mut data: [(&str, Vec<f64>); 2] = [("APPROACH", vec![]), ("PLACE", vec![])];
    for d in 0..n {
        let mut r = rng::stream(seed, 100, d as u64, 0);
        let scene = random_scene(&mut r, 0.0);
        let path = demonstrate(&scene, &mut r);
        let near: Vec<bool> = path.iter().map(|&p| dist(p, scene.object) < NEAR).collect();
        for s in seg
            .segment(&PredicateTable::from_rows(1, &near).unwrap())
            .unwrap()
        {
            let buf = &mut data.iter_mut().find(|(a, _)| *a == s.label).unwrap().1;
            // Steps 1.. of a segment are scored, as in planning (the start is given).
            let len = (s.end - s.start - 1) as f64;
            for i in s.start + 1..s.end {
                let prog = (i - s.start) as f64 / len;
                scene.features(&s.label, prog, path[i], path[i - 1], buf);
            }
        }
    }
    let names = |a: &str| -> Vec<String> {
        let last = if a == "APPROACH" {
            "clearance"
        } else {
            "speed"
        };
        ["progress", "dx", "dy", last].map(str::to_string).to_vec()
    };
    let mut lib = SkillLibrary::new();
    for (a, v) in data {
        let x = Rows::from_vec(v, 4).unwrap();
        println!("{a}: {} demonstration steps", x.n_rows());
        let cfg = GmmConfig::new(3).n_init(3).seed(seed);
        lib.insert(SkillModel::fit_by_bic(a, names(a), &x, 1..=3, &cfg).unwrap())
            .unwrap();
    }
    lib
}

/// Plans one action: APPROACH bends through a control point to an end point (4
/// parameters); PLACE goes straight to an end point (2 parameters). Both relative to the
/// state the action starts from.
struct Plan {
    scene: Scene,
    action: String,
    from: P2,
}

impl Problem for Plan {
    type Rollout = Vec<P2>;
    fn dim(&self) -> usize {
        if self.action == "APPROACH" { 4 } else { 2 }
    }
    fn rollout(&self, xi: &[f64]) -> Result<Vec<P2>, Rejection> {
        let f = self.from;
        let mut path = vec![f];
        if self.action == "APPROACH" {
            let c = [f[0] + xi[0], f[1] + xi[1]];
            let e = [f[0] + xi[2], f[1] + xi[3]];
            path.extend(bezier(f, c, e, APPROACH_STEPS));
        } else {
            let e = [f[0] + xi[0], f[1] + xi[1]];
            path.extend(bezier(f, f, e, PLACE_STEPS));
        }
        if path.iter().any(|&p| self.scene.clearance(p) < 0.0) {
            return Err(Rejection::new("collision"));
        }
        Ok(path)
    }
    fn step_features(&self, path: &Vec<P2>, out: &mut Vec<f64>) {
        let n = path.len() - 1;
        for i in 1..=n {
            self.scene
                .features(&self.action, i as f64 / n as f64, path[i], path[i - 1], out);
        }
    }
    fn goal_features(&self, path: &Vec<P2>, out: &mut Vec<f64>) {
        // The next action's features at its first step: progress 0, no motion yet.
        let p = path[path.len() - 1];
        self.scene.features("PLACE", 0.0, p, p, out);
    }
}

impl ActionProblem for Plan {
    type State = P2;
    fn initial_surrogate(&self) -> Surrogate {
        let d = self.dim();
        let mean = if self.action == "APPROACH" {
            let to = [
                self.scene.object[0] - self.from[0],
                self.scene.object[1] - self.from[1],
            ];
            DVector::from_vec(vec![to[0] / 2.0, to[1] / 2.0, to[0], to[1]])
        } else {
            DVector::zeros(2)
        };
        Surrogate::gaussian(mean, DMatrix::identity(d, d) * 2.0).unwrap()
    }
    fn end_state(&self, path: &Vec<P2>) -> P2 {
        path[path.len() - 1]
    }
}

fn main() {
    let lib = learn(8, 1);
    let mut r = rng::stream(7, 200, 0, 0);
    // A scene outside the demonstrated placements.
    let scene = random_scene(&mut r, 1.0);
    println!(
        "new scene: object at ({:.2}, {:.2}), obstacle at ({:.2}, {:.2}) radius {:.2}",
        scene.object[0], scene.object[1], scene.obstacle[0], scene.obstacle[1], scene.radius
    );
    let cfg = ChainConfig {
        cem: CemConfig {
            n_iter: 15,
            seed: 3,
            ..CemConfig::default()
        },
        ..ChainConfig::default()
    };
    let res = run_chain(
        &lib,
        &["APPROACH", "PLACE"],
        None,
        scene.start,
        &cfg,
        |_, a, _, s| {
            Ok(Plan {
                scene,
                action: a.to_string(),
                from: *s,
            })
        },
    )
    .unwrap();
    for a in &res.actions {
        let costs: Vec<String> = a.cem.costs().iter().map(|c| format!("{c:.2}")).collect();
        let rejected: usize = a.cem.rejected.values().sum();
        println!("{:>8} cost per iteration: {}", a.action, costs.join(" "));
        println!(
            "{:>8} rejected samples: {rejected}; ends at ({:.2}, {:.2})",
            "", a.end_state[0], a.end_state[1]
        );
    }
    match &res.failure {
        None => {
            let end = res.actions.last().unwrap().end_state;
            let min_clear = res
                .actions
                .iter()
                .flat_map(|a| a.rollout.iter())
                .map(|&p| scene.clearance(p))
                .fold(f64::INFINITY, f64::min);
            println!(
                "final distance to the object: {:.3}; smallest clearance to the obstacle: {min_clear:.3}",
                dist(end, scene.object)
            );
        }
        Some(f) => println!("action {} failed: {}", f.action, f.error),
    }
}
