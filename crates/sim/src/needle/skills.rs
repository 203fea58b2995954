//! Needle Master skills: predicates, segmentation into actions, feature maps, learning.
//!
//! Predicates per step (from the game's own gate bookkeeping while a trial is replayed):
//! the tip is in a gate; some gate is behind (the next gate's index is above 0); gates
//! remain; the tip is past the right edge. They split a trial into the five actions:
//! DONE (past the edge), PASS (in a gate), APPROACH (no gate behind, gates remaining),
//! CONNECT (gates behind and remaining), EXIT (no gate remaining).
//!
//! Features of a step (its pre-move state and the commands of that tick), in the paper's
//! y-up convention: time in the action (ms), in-tissue flag, speed `|v|`, turn `|u|`; for
//! the gate the action heads for (APPROACH, PASS, CONNECT): offsets along the gate's
//! crossing direction (the gate normal pointing right) and along the gate, divided by the
//! gate's length `h`, the distance over `h`, and the wrapped heading difference to the
//! crossing direction; for the exit (EXIT, DONE): `W - x` and the wrapped heading. Which
//! groups an action uses is fixed by [`Action::feature_names`]; the names travel with the
//! learned models.
//!
//! The paper also gives CONNECT and EXIT the previous gate's four features. Neither uses
//! them here: in units of the gate's length they carry the training levels' geometry, not
//! the skill. With them CONNECT missed 7% of random-level gates (the real levels' gates
//! are large and close together, the random ones small and far apart: offsets 2-4
//! standard deviations outside the human data), and EXIT, whose `W - x` and
//! previous-gate offset sum to the same number on every training level of a gate, stopped
//! 290 px short of the edge on real level 4 and on level 8 (leave-one-level-out: 11 of 13
//! levels finished with them, 13 of 13 without, README).
//!
//! With deltas ([`LearnConfig::deltas`], the paper's "change in the above variables"), each
//! step also has the change over its tick of every state variable: the in-tissue flag and
//! every gate and exit feature, after the move minus before it (heading differences
//! wrapped), named `delta_<feature>`. Time always changes by one tick and the speed and
//! turn are rates already, so they have none. A library says by its feature names which
//! set it was learned with, and the planner computes that set.

use std::f64::consts::PI;
use std::path::Path;

use serde::{Deserialize, Serialize};
use skillplan_core::gmm::{GmmConfig, Rows};
use skillplan_core::skill::{SkillLibrary, SkillModel};

use super::game::{Game, Medium, Needle, World};
use super::level::{Gate, Level, wrap_pi};
use super::streams::TRAINING_STREAM;
use super::trial::Trial;
use crate::error::{Error, Result};

/// The five actions of a Needle Master task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Action {
    /// From the start to the first gate.
    Approach,
    /// Through a gate.
    Pass,
    /// From one gate to the next.
    Connect,
    /// From the last gate to the right edge.
    Exit,
    /// Past the right edge (the terminal model).
    Done,
}

impl Action {
    /// All actions.
    pub const ALL: [Action; 5] = [
        Action::Approach,
        Action::Pass,
        Action::Connect,
        Action::Exit,
        Action::Done,
    ];

    /// The name used in skill libraries.
    pub fn name(self) -> &'static str {
        match self {
            Action::Approach => "APPROACH",
            Action::Pass => "PASS",
            Action::Connect => "CONNECT",
            Action::Exit => "EXIT",
            Action::Done => "DONE",
        }
    }

    /// The action named `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// The gate behind an action heading for `next` on a level with `n_gates` gates: the
    /// last gate for EXIT and DONE, else the one before `next`.
    pub fn prev_gate(self, next: Option<usize>, n_gates: usize) -> Option<usize> {
        match self {
            Action::Exit | Action::Done => n_gates.checked_sub(1),
            _ => next.and_then(|g| g.checked_sub(1)),
        }
    }

    /// Whether the features include the next gate's group.
    pub fn uses_next_gate(self) -> bool {
        matches!(self, Action::Approach | Action::Pass | Action::Connect)
    }

    /// Whether the features include the exit group.
    pub fn uses_exit(self) -> bool {
        matches!(self, Action::Exit | Action::Done)
    }

    /// Feature names, in column order (without deltas: [`Action::feature_names_with`]).
    pub fn feature_names(self) -> Vec<String> {
        self.feature_names_with(false)
    }

    /// Feature names, in column order, with the deltas after the states when `deltas`
    /// (see the module docs).
    pub fn feature_names_with(self, deltas: bool) -> Vec<String> {
        let mut v: Vec<String> = ["time_ms", "in_tissue", "speed", "turn"]
            .map(String::from)
            .to_vec();
        let gate = |p: &str| ["dx", "dy", "dist", "dtheta"].map(|f| format!("{p}_{f}"));
        if self.uses_next_gate() {
            v.extend(gate("next"));
        }
        if self.uses_exit() {
            v.extend(["exit_dx".to_string(), "exit_theta".to_string()]);
        }
        if deltas {
            let changing: Vec<String> = v
                .iter()
                .filter(|n| !matches!(n.as_str(), "time_ms" | "speed" | "turn"))
                .map(|n| format!("delta_{n}"))
                .collect();
            v.extend(changing);
        }
        v
    }

    /// Number of features (without deltas).
    pub fn n_features(self) -> usize {
        self.n_features_with(false)
    }

    /// Number of features, with the deltas when `deltas`.
    pub fn n_features_with(self, deltas: bool) -> usize {
        let states = 2 + 4 * usize::from(self.uses_next_gate()) + 2 * usize::from(self.uses_exit());
        (2 + states) + if deltas { states - 1 } else { 0 }
    }

    /// Whether a skill of this action with features `names` was learned with deltas:
    /// `Some(false)` or `Some(true)` when they are this build's names without or with
    /// them, `None` when they are neither.
    pub fn uses_deltas(self, names: &[String]) -> Option<bool> {
        [false, true]
            .into_iter()
            .find(|&d| names == self.feature_names_with(d).as_slice())
    }
}

/// The chain for a level with `n_gates` gates: APPROACH, PASS, (CONNECT, PASS)*, EXIT,
/// each with the gate it heads for (`next`) and the one behind it (`prev`).
pub fn chain(n_gates: usize) -> Vec<Step> {
    if n_gates == 0 {
        return vec![Step {
            action: Action::Exit,
            next: None,
            prev: None,
        }];
    }
    let mut v = vec![Step {
        action: Action::Approach,
        next: Some(0),
        prev: None,
    }];
    for g in 0..n_gates {
        if g > 0 {
            v.push(Step {
                action: Action::Connect,
                next: Some(g),
                prev: Some(g - 1),
            });
        }
        v.push(Step {
            action: Action::Pass,
            next: Some(g),
            prev: g.checked_sub(1),
        });
    }
    v.push(Step {
        action: Action::Exit,
        next: None,
        prev: Some(n_gates - 1),
    });
    v
}

/// One action of a chain with the gates it is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Step {
    /// The action.
    pub action: Action,
    /// The gate it heads for or passes.
    pub next: Option<usize>,
    /// The gate behind it.
    pub prev: Option<usize>,
}

/// A gate's crossing frame: centre (y-up pixels), crossing direction, its angle, and the
/// gate length `h`.
///
/// The crossing direction is the gate normal pointing right for an upright slot (normal
/// within 60 degrees of the x axis), as on every random level; for a slot lying nearly flat
/// (real levels 8 and 11) it is the normal pointing away from where the needle comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GateFrame {
    centre: [f64; 2],
    normal: [f64; 2],
    normal_angle: f64,
    length: f64,
}

impl GateFrame {
    /// The frame of `gate` on a screen of height `height`, approached from the screen
    /// point `from`.
    pub fn new(gate: &Gate, height: f64, from: [f64; 2]) -> Self {
        let c = gate.centre();
        // The long axis in y-up coordinates: screen (cos w, sin w) flips its y.
        let e = [gate.angle.cos(), -gate.angle.sin()];
        let mut n = [-e[1], e[0]];
        let flip = if n[0].abs() >= 0.5 {
            n[0] < 0.0
        } else {
            let to = [c[0] - from[0], (height - c[1]) - (height - from[1])];
            n[0] * to[0] + n[1] * to[1] < 0.0
        };
        if flip {
            n = [-n[0], -n[1]];
        }
        Self {
            centre: [c[0], height - c[1]],
            normal: n,
            normal_angle: n[1].atan2(n[0]),
            length: gate.length(),
        }
    }

    /// The y-up pose `(x, y, theta)` whose [`GateFrame::features`] are `along`, `across`
    /// (per gate length) and `dtheta`.
    pub fn pose(&self, along: f64, across: f64, dtheta: f64) -> [f64; 3] {
        let (n, h) = (self.normal, self.length);
        [
            self.centre[0] + h * (along * n[0] - across * n[1]),
            self.centre[1] + h * (along * n[1] + across * n[0]),
            wrap_pi(self.normal_angle + dtheta),
        ]
    }

    /// `(dx, dy, dist, dtheta)` of a y-up pose relative to the gate.
    pub fn features(&self, x: f64, y: f64, theta: f64) -> [f64; 4] {
        let (px, py) = (x - self.centre[0], y - self.centre[1]);
        let n = self.normal;
        let along = px * n[0] + py * n[1];
        let across = -px * n[1] + py * n[0];
        let h = self.length;
        [
            along / h,
            across / h,
            px.hypot(py) / h,
            wrap_pi(theta - self.normal_angle),
        ]
    }
}

/// Computes features for one action on one level.
#[derive(Clone, Debug)]
pub struct FeatureMap {
    action: Action,
    width: f64,
    height: f64,
    next: Option<GateFrame>,
    deltas: bool,
}

impl FeatureMap {
    /// The map of `action` heading for gate `next` of `level` (APPROACH, PASS and CONNECT
    /// need it; EXIT and DONE are about the edge alone). Fails when the action needs a gate
    /// that is not given or does not exist.
    pub fn new(level: &Level, action: Action, next: Option<usize>) -> Result<Self> {
        let next = if action.uses_next_gate() {
            let what = "next gate";
            let g = next.ok_or(Error::Invalid {
                field: what,
                reason: format!("{} needs a {what}", action.name()),
            })?;
            let gate = level.gates.get(g).ok_or(Error::Invalid {
                field: what,
                reason: format!(
                    "gate {g} does not exist (the level has {})",
                    level.gates.len()
                ),
            })?;
            let from = match g.checked_sub(1) {
                Some(p) => level.gates[p].centre(),
                None => {
                    let (x, y, _) = level.start();
                    [x, y]
                }
            };
            Some(GateFrame::new(gate, level.height, from))
        } else {
            None
        };
        Ok(Self {
            action,
            width: level.width,
            height: level.height,
            next,
            deltas: false,
        })
    }

    /// The frame of the gate the action heads for, if its features are about one.
    pub fn next_frame(&self) -> Option<&GateFrame> {
        self.next.as_ref()
    }

    /// The same map computing the deltas too when `deltas` (see the module docs).
    pub fn with_deltas(mut self, deltas: bool) -> Self {
        self.deltas = deltas;
        self
    }

    /// Whether the map computes the deltas.
    pub fn deltas(&self) -> bool {
        self.deltas
    }

    /// The action.
    pub fn action(&self) -> Action {
        self.action
    }

    /// The names of the columns [`FeatureMap::push`] writes.
    pub fn feature_names(&self) -> Vec<String> {
        self.action.feature_names_with(self.deltas)
    }

    /// Appends the features of a step: its pre-move state, the raw commands of its tick,
    /// the time since the action began and (with deltas) the change to the state after
    /// the move.
    pub fn push(&self, step: &StepState, time_ms: f64, out: &mut Vec<f64>) {
        let (mut before, mut angle) = ([0.0; STATE_MAX], [false; STATE_MAX]);
        let n = self.state(&step.before, step.before_in_tissue, &mut before, &mut angle);
        // Whole arrays, then the length cut: copies of a size known here are a few moves,
        // where a slice of `n` is a call to `memcpy` (a tenth of a plan's time once).
        let len = out.len() + 3 + n;
        out.extend_from_slice(&[time_ms, before[0], step.movement.abs(), step.rotation.abs()]);
        let tail: &[f64; STATE_MAX - 1] = before[1..].try_into().expect("STATE_MAX - 1");
        out.extend_from_slice(tail);
        out.truncate(len);
        if self.deltas {
            let mut after = [0.0; STATE_MAX];
            self.state(&step.after, step.after_in_tissue, &mut after, &mut angle);
            let d: [f64; STATE_MAX] = std::array::from_fn(|j| {
                let d = after[j] - before[j];
                if angle[j] { wrap_pi(d) } else { d }
            });
            out.extend_from_slice(&d);
            out.truncate(len + n);
        }
    }

    /// Writes the state variables of a pose (in-tissue flag, gate groups, exit group) into
    /// `out`, marking the heading differences in `angle`; returns how many.
    fn state(
        &self,
        n: &Needle,
        in_tissue: bool,
        out: &mut [f64; STATE_MAX],
        angle: &mut [bool; STATE_MAX],
    ) -> usize {
        let (x, y, theta) = (n.x, self.height - n.y, wrap_pi(PI - n.w));
        out[0] = f64::from(u8::from(in_tissue));
        let mut k = 1;
        if let Some(g) = &self.next {
            out[k..k + 4].copy_from_slice(&g.features(x, y, theta));
            angle[k + 3] = true;
            k += 4;
        }
        if self.action.uses_exit() {
            out[k] = self.width - x;
            out[k + 1] = theta;
            angle[k + 1] = true;
            k += 2;
        }
        k
    }
}

/// Most state variables of any action: the in-tissue flag, two gate groups, the exit.
const STATE_MAX: usize = 11;

/// One tick as the features see it: the pose before and after the move, whether each is
/// in normal tissue, and the raw commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepState {
    /// Pre-move needle.
    pub before: Needle,
    /// Whether the pre-move tip is in normal tissue.
    pub before_in_tissue: bool,
    /// Raw movement command of the tick.
    pub movement: f64,
    /// Raw rotation command of the tick.
    pub rotation: f64,
    /// The needle after the move.
    pub after: Needle,
    /// Whether the tip after the move is in normal tissue.
    pub after_in_tissue: bool,
}

/// Predicates of one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Predicates {
    /// The tip is inside some gate.
    pub in_gate: bool,
    /// The next gate's index is above 0 (a gate is behind).
    pub has_prev: bool,
    /// Some gate is neither passed nor failed.
    pub remaining: bool,
    /// The tip is past the right edge.
    pub past_edge: bool,
}

impl Predicates {
    /// The action these predicates select.
    pub fn action(self) -> Action {
        if self.past_edge {
            Action::Done
        } else if self.in_gate {
            Action::Pass
        } else if !self.remaining {
            Action::Exit
        } else if self.has_prev {
            Action::Connect
        } else {
            Action::Approach
        }
    }

    /// The predicates of a game's current state.
    pub fn of(game: &Game<'_>) -> Self {
        let p = [game.needle.x, game.needle.y];
        let next = game.next_gate();
        Self {
            in_gate: game
                .world()
                .level
                .gates
                .iter()
                .any(|g| super::game::in_quad(p, &g.corners)),
            has_prev: next.is_none_or(|i| i > 0) && !game.gates.is_empty(),
            remaining: next.is_some(),
            past_edge: game.finished(),
        }
    }
}

/// A replayed step of a demonstration.
#[derive(Clone, Copy, Debug)]
pub struct DemoStep {
    /// Pre-move needle.
    pub needle: Needle,
    /// Raw commands of the tick.
    pub movement: f64,
    /// Raw rotation of the tick.
    pub rotation: f64,
    /// Whether the tip was in normal tissue.
    pub in_tissue: bool,
    /// The needle after the move.
    pub after: Needle,
    /// Whether the tip after the move is in normal tissue.
    pub after_in_tissue: bool,
    /// Predicates of the pre-move state.
    pub predicates: Predicates,
    /// Index of the next gate, before the move.
    pub next_gate: Option<usize>,
}

impl DemoStep {
    /// The tick as the features see it.
    pub fn state(&self) -> StepState {
        StepState {
            before: self.needle,
            before_in_tissue: self.in_tissue,
            movement: self.movement,
            rotation: self.rotation,
            after: self.after,
            after_in_tissue: self.after_in_tissue,
        }
    }
}

/// Replays a trial in the simulator and records every step, plus the final state past the
/// last move (its commands repeated, as the finger was still moving; its `after` is one
/// more such tick).
pub fn demo_steps(world: &World, trial: &Trial) -> Vec<DemoStep> {
    let Some(first) = trial.rows.first() else {
        return Vec::new();
    };
    let mut game = Game::new(
        world,
        Needle {
            x: first.x,
            y: first.y,
            w: first.w,
        },
    );
    game.update_gates();
    let mut out = Vec::with_capacity(trial.rows.len() + 1);
    let in_tissue = |n: &Needle| matches!(world.medium(n.x, n.y), Medium::Tissue(_));
    let mut record = |g: &mut Game<'_>, movement: f64, rotation: f64| {
        let (needle, predicates, next_gate) = (g.needle, Predicates::of(g), g.next_gate());
        g.tick(movement, rotation);
        out.push(DemoStep {
            needle,
            movement,
            rotation,
            in_tissue: in_tissue(&needle),
            after: g.needle,
            after_in_tissue: in_tissue(&g.needle),
            predicates,
            next_gate,
        });
    };
    for r in &trial.rows {
        record(&mut game, r.movement, r.rotation);
    }
    let last = trial.rows[trial.rows.len() - 1];
    record(&mut game, last.movement, last.rotation);
    out
}

/// A labelled run of demonstration steps.
#[derive(Clone, Debug)]
pub struct DemoSegment {
    /// The action.
    pub action: Action,
    /// The gate it heads for (the next gate at its first step).
    pub next: Option<usize>,
    /// The gate behind (the one before `next`, or the last gate for EXIT).
    pub prev: Option<usize>,
    /// Index of its first step among the replayed steps.
    pub start: usize,
    /// Its steps.
    pub steps: Vec<DemoStep>,
}

impl DemoSegment {
    /// Whether the segment has every object its action's features are about (a gate to
    /// head for, for APPROACH, PASS and CONNECT).
    pub fn has_objects(&self) -> bool {
        !(self.action.uses_next_gate() && self.next.is_none())
    }
}

/// Splits replayed steps into action segments; runs shorter than `min_len` are dropped,
/// except DONE, which a recording only reaches at its very end.
pub fn segment(steps: &[DemoStep], n_gates: usize, min_len: usize) -> Vec<DemoSegment> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=steps.len() {
        let a = steps[start].predicates.action();
        if i < steps.len() && steps[i].predicates.action() == a {
            continue;
        }
        if i - start >= min_len || a == Action::Done {
            let next = steps[start].next_gate;
            let prev = a.prev_gate(next, n_gates);
            out.push(DemoSegment {
                action: a,
                next,
                prev,
                start,
                steps: steps[start..i].to_vec(),
            });
        }
        start = i;
    }
    out
}

/// The features of every step of a segment, with the deltas when `deltas`.
pub fn segment_features(level: &Level, seg: &DemoSegment, deltas: bool) -> Result<Vec<f64>> {
    let map = FeatureMap::new(level, seg.action, seg.next)?.with_deltas(deltas);
    let mut out = Vec::with_capacity(seg.steps.len() * seg.action.n_features_with(deltas));
    for (i, s) in seg.steps.iter().enumerate() {
        map.push(&s.state(), i as f64 * super::game::TICK_MS, &mut out);
    }
    Ok(out)
}

/// The features of one demonstration as learning uses them, per action (indexed by
/// `Action as usize`, row-major; with the deltas when `deltas`): segments lacking an object
/// their action is about are left out.
pub fn features_by_action(
    level: &Level,
    trial: &Trial,
    min_len: usize,
    deltas: bool,
) -> Result<Vec<Vec<f64>>> {
    let world = World::new(level.clone());
    let steps = demo_steps(&world, trial);
    let mut data: Vec<Vec<f64>> = vec![Vec::new(); Action::ALL.len()];
    for seg in segment(&steps, level.gates.len(), min_len) {
        if seg.has_objects() {
            data[seg.action as usize].extend(segment_features(level, &seg, deltas)?);
        }
    }
    Ok(data)
}

/// Options of [`learn`].
#[derive(Clone, Debug, PartialEq)]
pub struct LearnConfig {
    /// Components per skill; `None` picks k in 1..=3 by BIC.
    pub n_components: Option<usize>,
    /// Restarts of EM.
    pub n_init: usize,
    /// Covariance floor in standardised units.
    pub reg_covar: f64,
    /// Minimum segment length (DONE excepted).
    pub min_len: usize,
    /// Seed of EM's initialisation.
    pub seed: u64,
    /// Add the paper's "change in the above variables" to the features (see the module
    /// docs); the planner follows the library's feature names.
    pub deltas: bool,
}

impl Default for LearnConfig {
    fn default() -> Self {
        Self {
            n_components: Some(3),
            n_init: 3,
            reg_covar: 1e-5,
            min_len: 2,
            seed: 0,
            deltas: false,
        }
    }
}

/// Learns one skill per action from `(level, trial)` demonstrations.
///
/// A segment that lacks the gate its action's features are about is left out of that
/// action's data. Fails when an action
/// has no training step, naming it.
pub fn learn(demos: &[(&Level, &Trial)], cfg: &LearnConfig) -> Result<SkillLibrary> {
    let mut data: Vec<Vec<f64>> = vec![Vec::new(); Action::ALL.len()];
    for (level, trial) in demos {
        for (all, new) in
            data.iter_mut()
                .zip(features_by_action(level, trial, cfg.min_len, cfg.deltas)?)
        {
            all.extend(new);
        }
    }
    let mut lib = SkillLibrary::new();
    for a in Action::ALL {
        let v = std::mem::take(&mut data[a as usize]);
        if v.is_empty() {
            return Err(Error::Invalid {
                field: "demonstrations",
                reason: format!("no step of action {} in the demonstrations", a.name()),
            });
        }
        let x = Rows::from_vec(v, a.n_features_with(cfg.deltas))?;
        let names = a.feature_names_with(cfg.deltas);
        let gmm = GmmConfig::new(cfg.n_components.unwrap_or(1))
            .n_init(cfg.n_init)
            .reg_covar(cfg.reg_covar)
            .seed(cfg.seed);
        let model = match cfg.n_components {
            Some(k) => SkillModel::fit(
                a.name(),
                names,
                &x,
                &GmmConfig {
                    n_components: k.min(x.n_rows()),
                    ..gmm
                },
            )?,
            None => SkillModel::fit_by_bic(a.name(), names, &x, 1..=3, &gmm)?,
        };
        lib.insert(model)?;
    }
    Ok(lib)
}

/// Demonstrations grouped by level (as [`load_demonstrations_with`],
/// [`load_csv_demonstrations`], [`builtin_demonstrations`] and, with the `record` feature,
/// `record::needle::load_demonstrations` give them) as the `(level, trial)` pairs [`learn`]
/// takes.
pub fn pairs(data: &[(Level, Vec<Trial>)]) -> Vec<(&Level, &Trial)> {
    data.iter()
        .flat_map(|(l, ts)| ts.iter().map(move |t| (l, t)))
        .collect()
}

// The needle knows MCAP demonstrations only by their file name: reading one is the record
// side's business (`record::needle` depends on the needle, never the reverse), so the loader
// takes the reader as a callback. `record::needle::load_demonstrations` passes its own.

/// Reads the level and trial files of a data folder (`environment_<L>.txt`,
/// `trial_<L>_<ms>.csv`) and the MCAP demonstrations in it (`*.mcap`, any case) for the
/// levels `keep` accepts, each MCAP file through `read_mcap` (which gives its level and
/// trial).
///
/// With the crate's `record` feature, `record::needle::load_demonstrations` (and
/// `load_demonstrations_reporting`) call this with the MCAP reader of `record::needle`;
/// [`load_csv_demonstrations`] calls it with a reader that refuses MCAP files.
///
/// An MCAP file carries its own level. One named `trial_<L>_<ms>.mcap` counts as level `L`
/// for `keep` and joins the trials of `environment_<L>.txt` when its level is the same; any
/// other `.mcap` file is always read, as a level of its own. Levels come in level-number
/// order, then the other MCAP files by name. Fails when the folder holds no demonstration of
/// the levels asked.
pub fn load_demonstrations_with(
    dir: &Path,
    keep: impl Fn(usize) -> bool,
    read_mcap: &mut dyn FnMut(&Path) -> Result<(Level, Trial)>,
) -> Result<Vec<(Level, Vec<Trial>)>> {
    let entries = std::fs::read_dir(dir).map_err(|source| Error::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut by_level: std::collections::BTreeMap<usize, Vec<std::path::PathBuf>> =
        Default::default();
    let mut mcaps: Vec<(Option<usize>, std::path::PathBuf)> = Vec::new();
    for e in entries {
        let p = e
            .map_err(|source| Error::Io {
                path: dir.to_path_buf(),
                source,
            })?
            .path();
        let level = Trial::level_of(&p);
        if is_mcap(&p) {
            if level.is_none_or(&keep) {
                mcaps.push((level, p));
            }
        } else if p.extension().is_some_and(|e| e == "csv")
            && let Some(l) = level
            && keep(l)
        {
            by_level.entry(l).or_default().push(p);
        }
    }
    let mut out: Vec<(Option<usize>, Level, Vec<Trial>)> = Vec::new();
    for (l, mut paths) in by_level {
        paths.sort();
        let level = Level::load(dir.join(format!("environment_{l}.txt")))?;
        let trials = paths.iter().map(Trial::load).collect::<Result<Vec<_>>>()?;
        out.push((Some(l), level, trials));
    }
    mcaps.sort_by(|a, b| a.1.cmp(&b.1));
    for (l, p) in mcaps {
        let (level, trial) = read_mcap(&p)?;
        match out
            .iter_mut()
            .find(|(n, lv, _)| l.is_some() && *n == l && *lv == level)
        {
            Some((_, _, ts)) => ts.push(trial),
            None => {
                let at = out
                    .iter()
                    .position(|(n, _, _)| match (l, n) {
                        (Some(l), Some(n)) => *n > l,
                        (Some(_), None) => true,
                        (None, _) => false,
                    })
                    .unwrap_or(out.len());
                out.insert(at, (l, level, vec![trial]));
            }
        }
    }
    if out.is_empty() {
        return Err(Error::Invalid {
            field: "data folder",
            reason: format!(
                "{} holds no trial_<L>_<ms>.csv or .mcap files for the levels asked",
                dir.display()
            ),
        });
    }
    Ok(out.into_iter().map(|(_, l, t)| (l, t)).collect())
}

/// [`load_demonstrations_with`] without an MCAP reader: the level and trial files of a data
/// folder; an MCAP file among those asked is an error naming it (read such a folder with
/// `record::needle::load_demonstrations`, which needs the crate's `record` feature).
pub fn load_csv_demonstrations(
    dir: &Path,
    keep: impl Fn(usize) -> bool,
) -> Result<Vec<(Level, Vec<Trial>)>> {
    load_demonstrations_with(dir, keep, &mut |path| {
        Err(Error::Parse {
            path: path.to_path_buf(),
            line: 0,
            message: "an MCAP demonstration: load_csv_demonstrations reads level and trial files \
                      only; record::needle::load_demonstrations (skillplan-sim's `record` \
                      feature) reads MCAP ones too"
                .into(),
        })
    })
}

/// Whether `path` names an MCAP file (extension `.mcap`, any case; the same test as
/// `record::is_mcap`).
fn is_mcap(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// Training levels of the default built-in demonstrations (see [`builtin_demonstrations`]).
///
/// As many trials as the shared human data has (40), each on a level of its own: what the
/// skills must cover is the variety of gate placements. At 100 samples per iteration,
/// with 12 levels of 3 trials `full` cleared 96-100% of the gates of 100 test levels over
/// eight demonstration seeds (the misses on first gates low and close to the start), with
/// 40 levels of one 98-100%.
pub const BUILTIN_LEVELS: usize = 40;

/// Trials per level of the default built-in demonstrations.
pub const BUILTIN_TRIALS_PER_LEVEL: usize = 1;

/// Built-in demonstrations: the scripted demonstrator's trials on `n_levels` random
/// training levels (1 to 3 gates, 0 to 2 deep-tissue blobs), `per_level` trials each, all
/// from the seed `seed`. No shared data is needed.
pub fn builtin_demonstrations(
    n_levels: usize,
    per_level: usize,
    seed: u64,
) -> Result<Vec<(Level, Vec<Trial>)>> {
    use super::demo::{DemoConfig, demonstrate};
    use super::generate::{RandomLevelConfig, random_level, random_start};
    let mut out = Vec::with_capacity(n_levels);
    for i in 0..n_levels {
        // Cycle through gate and blob counts so that every action has data.
        // A demonstration is one that succeeded: training levels are those it solves.
        let cfg = RandomLevelConfig {
            n_gates: 1 + i % 3,
            n_obstacles: (i / 3) % 3,
            solvable_by_demo: true,
            ..RandomLevelConfig::default()
        };
        let level_seed = skillplan_core::rng::stream(seed, TRAINING_STREAM, i as u64, 0);
        let level = random_level(&cfg, rand::Rng::random::<u64>(&mut { level_seed }))?;
        let start = random_start(level.width, level.height);
        let trials = (0..per_level)
            .map(|j| {
                demonstrate(
                    &level,
                    start,
                    &DemoConfig::default(),
                    seed ^ ((i * per_level + j) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                )
            })
            .collect();
        out.push((level, trials));
    }
    Ok(out)
}
