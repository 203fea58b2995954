//! Planning Needle Master levels with learned skills.
//!
//! Trajectory parameters of an action: `S` constant-command arcs, each `(rotation, speed,
//! duration)` in the game's units (rotation per tick, pixels per tick forward, ticks), so
//! `d = 3 S`. APPROACH, CONNECT and EXIT use 4 arcs (enough to turn toward a gate and line
//! up with its crossing direction); PASS uses 1 (a gate is crossed straight). A rollout
//! plays the arcs with the game's own tick from where the previous action left the game,
//! and is rejected when the tip enters deep tissue or a tissue surface's damage reaches
//! 100. The chain is APPROACH, PASS, (CONNECT, PASS)*, EXIT with DONE as EXIT's goal.
//!
//! Methods: `Full` (goal term, beta = 1), `NoGoals` (beta = 0), and `Naive` (no look-ahead:
//! each tick the command of a grid that the active skill likes best one step ahead).

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};
use skillplan_core::cem::{CemConfig, Problem, Rejection, Surrogate};
use skillplan_core::skill::{SkillLibrary, SkillModel};
use skillplan_core::task::{
    ActionProblem, Attempt, ChainConfig, ChainDriver, Verdict, run_chain_with,
};

use nalgebra::{DMatrix, DVector};

use super::game::{Game, GateStatus, Medium, Needle, Outcome, TICK_MS, World, step};
use super::skills::{Action, FeatureMap, Predicates, Step, StepState, chain};
use super::streams::{LAP_STREAM, RETRY_STREAM};
use super::trial::{Trial, TrialRow};
use crate::error::{Error, Result};

/// Which planner.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// CEM with the next action's model as goal term.
    #[default]
    Full,
    /// CEM without the goal term.
    NoGoals,
    /// No look-ahead: the most likely command of a grid, every tick.
    Naive,
}

impl Method {
    /// The CLI's name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Full => "full",
            Method::NoGoals => "no-goals",
            Method::Naive => "naive",
        }
    }
}

/// What a sample whose tip touches a gate's bar is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BarContact {
    /// A collision with the gate: rejected, as samples entering deep tissue are (ours; a
    /// plan then never breaks a gate).
    #[default]
    Reject,
    /// An outcome, as the paper scores it ("gates broken"): the sample is kept and the
    /// broken gate is what the likelihood makes of it.
    Score,
}

/// How a plan repairs a PASS that did not enter its gate (or an EXIT short of the edge)
/// within its [`PlanConfig::gate_retries`] (`n`); both are departures from the paper's
/// greedy chain, which `n = 0` is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Repair {
    /// Plan the action again together with the action before it, up to `2 n` times, each
    /// search wider; then one lap: the chain stops at a gate still missed and goes on
    /// from where the play stands, heading for that gate again.
    ///
    /// A PASS planned again from the state that it missed its gate from rarely enters it
    /// (the CONNECT left it where the gate cannot be turned into), so every retry moves
    /// that state; later laps seldom clear what the first did not, and a level re-plan
    /// ([`PlanConfig::retries`]) with fresh streams does better.
    #[default]
    Backtrack,
    /// The repair before: the action alone from the same state `n` times, then `n` times
    /// with the action before it, then up to `n` laps.
    InPlace,
}

impl Repair {
    /// Retries of the action alone from the same state, of the `2 gate_retries` of a lap.
    fn same_state(self, gate_retries: usize) -> usize {
        match self {
            Repair::Backtrack => 0,
            Repair::InPlace => gate_retries,
        }
    }

    /// Laps after the first.
    fn laps(self, gate_retries: usize) -> usize {
        match self {
            Repair::Backtrack => gate_retries.min(1),
            Repair::InPlace => gate_retries,
        }
    }
}

/// Where the search of an action that heads for a gate (APPROACH, CONNECT) starts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SearchStart {
    /// Straight ahead at 9 px a tick, for about the distance to the gate (hand-made; the
    /// default).
    #[default]
    Straight,
    /// Aimed at where the goal skill expects to begin ([`Aim`], learned): the arcs' mean
    /// follows the biarc from the start to that pose, its first arc in the first half of
    /// the arcs and its second in the rest. This is the start the method asks for (`v0`:
    /// where the skill goes, relative to what it is about, from the demonstrations).
    Aimed,
}

/// `name` (the CLI's, Python's and the sweeps' word for a rule) and `from_name` for a
/// rule enum of the plan's settings.
macro_rules! named_rule {
    ($ty:ident { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// The CLI's name.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name,)+
                }
            }

            #[doc = concat!("The rule of that name ([`", stringify!($ty), "::name`]).")]
            pub fn from_name(name: &str) -> Option<$ty> {
                [$($ty::$variant),+].into_iter().find(|r| r.name() == name)
            }
        }
    };
}

named_rule!(BarContact { Reject => "reject", Score => "score" });
named_rule!(Repair { Backtrack => "backtrack", InPlace => "in-place" });
named_rule!(SearchStart { Straight => "straight", Aimed => "aimed" });

/// Where a skill expects to begin, relative to the gate it is about: the mean of its model
/// at its first tick (`time_ms = 0`, [`SkillModel::condition`]), in the gate's crossing
/// frame ([`super::skills::GateFrame`]) per gate length, and its speed, px a tick. A PASS
/// learned from the shared trials begins at the gate's near side, lined up with it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aim {
    /// Along the crossing direction (negative before the gate's centre).
    pub along: f64,
    /// Across it.
    pub across: f64,
    /// Heading against the crossing direction, radians.
    pub dtheta: f64,
    /// Speed, px a tick.
    pub speed: f64,
}

impl Aim {
    /// The aim of `model`, or `None` for a skill that is about no gate (EXIT, DONE).
    pub fn of(model: &SkillModel) -> Result<Option<Aim>> {
        if !model.feature_names().iter().any(|n| n == "next_dx") {
            return Ok(None);
        }
        let first = model.condition(&[("time_ms", 0.0)])?;
        let mean = first.mean();
        let get = |f: &str| {
            first
                .feature_names()
                .iter()
                .position(|n| n == f)
                .map(|k| mean[k])
                .ok_or(Error::Invalid {
                    field: "skills",
                    reason: format!("skill {} has no feature {f}", model.action()),
                })
        };
        Ok(Some(Aim {
            along: get("next_dx")?,
            across: get("next_dy")?,
            dtheta: get("next_dtheta")?,
            speed: get("speed")?,
        }))
    }
}

/// Settings of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanConfig {
    /// The planner.
    pub method: Method,
    /// The CEM settings (`beta` is set by the method; `seed` by [`PlanConfig::seed`]).
    pub cem: CemConfig,
    /// Arcs of APPROACH, CONNECT and EXIT.
    pub arcs: usize,
    /// Arcs of PASS.
    pub pass_arcs: usize,
    /// Longest arc, ticks.
    pub max_arc_ticks: f64,
    /// Seed of the whole plan.
    pub seed: u64,
    /// Tick budget of the naive baseline.
    pub naive_max_ticks: usize,
    /// What a sample whose tip touches a gate's bar is ([`BarContact`]).
    pub bar_contact: BarContact,
    /// When an action cannot be planned from where the previous one ended, or the play
    /// misses a gate or the edge, plan the whole level again with fresh random streams, up
    /// to this many more times.
    pub retries: usize,
    /// Within one plan, a PASS that did not enter its gate (or broke it), or an EXIT that
    /// stopped short of the edge, is planned again up to twice this many times before the
    /// chain goes on, as [`PlanConfig::repair`] says. 0 is the paper's greedy chain.
    pub gate_retries: usize,
    /// How a missed gate is planned again within the plan.
    pub repair: Repair,
    /// Where the search of APPROACH and CONNECT starts.
    pub start: SearchStart,
    /// A PASS executes the likeliest of its samples that entered the gate, when any did,
    /// rather than the likeliest of all ([`Problem::achieves`]; on by default, a departure:
    /// the paper executes the likeliest of all, `false`). The samples' weights and the
    /// search are the same either way.
    pub prefer_entered: bool,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self {
            method: Method::Full,
            cem: CemConfig {
                // The paper drew 100; with 100 the tight turn into a first gate low and close
                // to the start was missed for 2 of 32 draws of demonstrations, with 200 for
                // none, at about 0.1 s a level.
                n_samples: 200,
                n_iter: 12,
                alpha: 0.75,
                max_rejections: 20_000,
                ..CemConfig::default()
            },
            arcs: 4,
            pass_arcs: 1,
            max_arc_ticks: 150.0,
            seed: 0,
            naive_max_ticks: 1500,
            bar_contact: BarContact::Reject,
            retries: 1,
            gate_retries: 3,
            repair: Repair::Backtrack,
            start: SearchStart::Straight,
            prefer_entered: true,
        }
    }
}

/// One executed action of a plan.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlannedAction {
    /// The action's name.
    pub action: String,
    /// First tick of the action in the plan.
    pub start_tick: usize,
    /// Ticks it took.
    pub ticks: usize,
    /// Cost per CEM iteration (empty for the naive baseline).
    pub costs: Vec<f64>,
    /// Rejected samples by reason.
    pub rejected: std::collections::BTreeMap<String, usize>,
    /// The planner's trace, one entry per CEM iteration (with every sample when
    /// `PlanConfig::cem.record_samples` is set); not part of the JSON.
    #[serde(skip)]
    pub trace: Vec<skillplan_core::cem::IterationTrace>,
}

/// A plan and what playing it did.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlanResult {
    /// The game's outcome.
    pub outcome: Outcome,
    /// The commands played, as a trial in the game's format.
    pub trial: Trial,
    /// The action active at every row of `trial`.
    pub labels: Vec<String>,
    /// Per-action records.
    pub actions: Vec<PlannedAction>,
    /// Why planning stopped early, if it did.
    pub failure: Option<String>,
    /// Plans tried (1 + retries used).
    pub attempts: usize,
    /// What planning the level took, over every plan tried ([`Tries`]).
    #[serde(default)]
    pub tries: Tries,
}

/// The planner's work on a level, the repairs' included: where its time went and which
/// repair cleared a gate ([`PlanConfig::gate_retries`], [`PlanConfig::retries`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tries {
    /// Actions planned and played in the simulator (one CEM run each): the chain's own and
    /// every one planned again, sent back, or played in a later lap or level plan.
    pub planned: usize,
    /// PASS plans played, by retry: entry `r` counts the PASSes planned as retry `r`
    /// ([`ArcProblem::retried`]; 0 a gate's first try, then up to `2 gate_retries` more,
    /// [`PlanConfig::repair`]'s; a lap's PASS goes on from the retries of the lap
    /// before).
    pub pass_tried: Vec<usize>,
    /// Of `pass_tried`, the ones that entered their gate.
    pub pass_entered: Vec<usize>,
}

impl Tries {
    /// Adds `other`'s counts to these.
    pub fn add(&mut self, other: &Tries) {
        self.planned += other.planned;
        for (mine, theirs) in [
            (&mut self.pass_tried, &other.pass_tried),
            (&mut self.pass_entered, &other.pass_entered),
        ] {
            if mine.len() < theirs.len() {
                mine.resize(theirs.len(), 0);
            }
            mine.iter_mut().zip(theirs).for_each(|(m, t)| *m += t);
        }
    }

    fn count_pass(&mut self, retry: usize, entered: bool) {
        if self.pass_tried.len() <= retry {
            self.pass_tried.resize(retry + 1, 0);
            self.pass_entered.resize(retry + 1, 0);
        }
        self.pass_tried[retry] += 1;
        self.pass_entered[retry] += usize::from(entered);
    }
}

/// Everything the arcs of one action played.
#[derive(Clone, Debug)]
pub struct ArcRollout<'w> {
    /// The game after the action, but for the path length of its steps, which
    /// [`ActionProblem::end_state`] adds (most rollouts are thrown away).
    pub game: Game<'w>,
    /// Per tick: the poses before and after it, whether each is in tissue, the commands.
    pub steps: Vec<StepState>,
}

/// The planning problem of one action.
#[derive(Debug)]
pub struct ArcProblem<'w> {
    /// The gate a PASS must enter for [`Problem::achieves`] ([`PlanConfig::prefer_entered`]).
    enters: Option<usize>,
    start: Game<'w>,
    map: FeatureMap,
    goal: Option<FeatureMap>,
    arcs: usize,
    max_arc_ticks: f64,
    reject_bar_contact: bool,
    init: Surrogate,
}

impl<'w> ArcProblem<'w> {
    /// The problem of `step` from `start`, with the goal action's map if any; the maps
    /// compute the deltas when `deltas` (as the library was learned).
    pub fn new(
        start: Game<'w>,
        step: Step,
        goal: Option<Step>,
        cfg: &PlanConfig,
        deltas: bool,
    ) -> Result<Self> {
        Self::retried(start, step, goal, cfg, deltas, 0, None)
    }

    /// [`ArcProblem::new`] for retry `retry` of the action ([`PlanConfig::gate_retries`]),
    /// for a different optimum than the plans before: slower first draws (speed
    /// `9 / (1 + min(retry, 4) / 2)` px a tick), their spread `1 + retry / 2` times as
    /// large, and more arcs, `(retry + 1) / 2` more (PASS: 1 more from the first retry on).
    /// With `aim` (the goal skill's, [`SearchStart::Aimed`]) an APPROACH or CONNECT starts
    /// on the biarc to the pose it names, else straight.
    pub fn retried(
        start: Game<'w>,
        step: Step,
        goal: Option<Step>,
        cfg: &PlanConfig,
        deltas: bool,
        retry: usize,
        aim: Option<&Aim>,
    ) -> Result<Self> {
        let widen = 1.0 + 0.5 * retry as f64;
        let level = &start.world().level;
        let map = FeatureMap::new(level, step.action, step.next)?.with_deltas(deltas);
        let goal = goal
            .map(|g| FeatureMap::new(level, g.action, g.next).map(|m| m.with_deltas(deltas)))
            .transpose()?;
        let arcs = if step.action == Action::Pass {
            cfg.pass_arcs + retry.min(1)
        } else {
            cfg.arcs + retry.div_ceil(2)
        };
        // Start the search at human-like speed, straight, for about the distance to cover.
        let n = &start.needle;
        let target = match step.next {
            Some(g) => level.gates[g].centre(),
            None => [level.width + 20.0, n.y],
        };
        let dist = (target[0] - n.x).hypot(target[1] - n.y);
        // Retries start slower too, for tighter turns at the same rotation (9, 6, 4.5, 3.6
        // and then 3 px a tick): crowded gates are missed at human speed, and a wider
        // search around it finds the same optimum again. Slower still makes the late laps'
        // rollouts long (the time of a level grows with its misses) for no more gates.
        let speed = 9.0 / (1.0 + 0.5 * retry.min(4) as f64);
        let total = match step.action {
            Action::Pass => level.gates[step.next.unwrap_or(0)].width() / speed + 3.0,
            _ => dist / speed + 2.0,
        };
        let per = (total / arcs as f64).max(1.0);
        let mut mean: Vec<f64> = (0..arcs).flat_map(|_| [0.0, speed, per]).collect();
        if let (Some(aim), Some(frame), Action::Approach | Action::Connect) =
            (aim, map.next_frame(), step.action)
        {
            let h = level.height;
            let [x, y, theta] = frame.pose(aim.along, aim.across, aim.dtheta);
            if let Some(pieces) = biarc([n.x, h - n.y, PI - n.w], [x, y, theta]) {
                aim_arcs(&mut mean, pieces, speed);
            }
        }
        // Wide enough that turning at the finger's limit (1/15) at half the speed (a tight
        // turn) is within reach of the first draws: a first gate far below the start
        // and close in x is only entered that way, and narrower draws found it for some
        // demonstration sets and not others.
        let sd: Vec<f64> = mean
            .chunks_exact(3)
            .flat_map(|arc| [0.05 * widen, 3.0 * widen, (0.5 * arc[2] + 2.0) * widen])
            .collect();
        let init = Surrogate::gaussian(
            DVector::from_vec(mean),
            DMatrix::from_diagonal(&DVector::from_iterator(3 * arcs, sd.iter().map(|s| s * s))),
        )?;
        Ok(Self {
            enters: step
                .next
                .filter(|_| cfg.prefer_entered && step.action == Action::Pass),
            start,
            map,
            goal,
            arcs,
            max_arc_ticks: cfg.max_arc_ticks,
            reject_bar_contact: cfg.bar_contact == BarContact::Reject,
            init,
        })
    }
}

impl<'w> Problem for ArcProblem<'w> {
    type Rollout = ArcRollout<'w>;

    fn dim(&self) -> usize {
        3 * self.arcs
    }

    fn achieves(&self, r: &ArcRollout<'w>) -> bool {
        self.enters
            .is_none_or(|g| matches!(r.game.gates[g], GateStatus::Entered | GateStatus::Passed))
    }

    fn rollout(&self, xi: &[f64]) -> std::result::Result<ArcRollout<'w>, Rejection> {
        let mut game = self.start.clone();
        let ticks = |a: usize, arc: &[f64]| {
            let n = arc[2].clamp(0.0, self.max_arc_ticks).round() as usize;
            if a == 0 { n.max(1) } else { n }
        };
        let mut steps = Vec::with_capacity(
            xi.chunks_exact(3)
                .enumerate()
                .map(|(a, arc)| ticks(a, arc))
                .sum(),
        );
        for (a, arc) in xi.chunks_exact(3).enumerate() {
            let (rotation, speed) = (arc[0], arc[1].max(0.0));
            let n = ticks(a, arc);
            for _ in 0..n {
                if game.is_over() {
                    break;
                }
                let pre = game.needle;
                let t = game.tick_without_path(-speed, rotation);
                if let Some(last) = steps.last_mut() {
                    // The tick's medium is that of its pre-move tip: the last one's after.
                    let last: &mut StepState = last;
                    last.after_in_tissue = matches!(t.medium, Medium::Tissue(_));
                }
                steps.push(StepState {
                    before: pre,
                    before_in_tissue: matches!(t.medium, Medium::Tissue(_)),
                    movement: -speed,
                    rotation,
                    after: game.needle,
                    after_in_tissue: false,
                });
                if game.deep_tissue {
                    return Err(Rejection::new("deep_tissue"));
                }
                if game.failed() {
                    return Err(Rejection::new("tissue_damage"));
                }
                if self.reject_bar_contact && t.broke_gate {
                    return Err(Rejection::new("gate_bar"));
                }
            }
        }
        if steps.is_empty() {
            // The action starts where the level is already over (an earlier action's plan
            // ran off the right edge past its gate): nothing to plan, every sample says so.
            return Err(Rejection::new("level_over"));
        }
        if self.map.deltas()
            && let Some(last) = steps.last_mut()
        {
            last.after_in_tissue = in_tissue(game.world(), &last.after);
        }
        Ok(ArcRollout { game, steps })
    }

    fn step_features(&self, r: &ArcRollout<'w>, out: &mut Vec<f64>) {
        for (i, s) in r.steps.iter().enumerate() {
            self.map.push(s, i as f64 * TICK_MS, out);
        }
    }

    fn goal_features(&self, r: &ArcRollout<'w>, out: &mut Vec<f64>) {
        if let (Some(g), Some(last)) = (&self.goal, r.steps.last()) {
            g.push(
                &goal_step(r.game.world(), r.game.needle, last, g.deltas()),
                0.0,
                out,
            );
        }
    }
}

impl<'w> ActionProblem for ArcProblem<'w> {
    type State = Game<'w>;

    fn initial_surrogate(&self) -> Surrogate {
        self.init.clone()
    }

    fn end_state(&self, r: &ArcRollout<'w>) -> Game<'w> {
        let mut game = r.game.clone();
        for s in &r.steps {
            game.add_path(s.before, s.after);
        }
        game
    }

    /// Rotation, speed and duration of each arc.
    fn param_scale(&self) -> Option<Vec<f64>> {
        Some((0..self.arcs).flat_map(|_| [0.01, 1.0, 3.0]).collect())
    }
}

/// The two arcs of the biarc from the y-up pose `from` to the pose `to` (headings the
/// direction of motion), each as its turn (radians, counter-clockwise positive) and its
/// length: the biarc whose two tangent segments are equally long, the usual choice.
/// `None` when no such biarc runs forward to `to` (degenerate or non-finite).
fn biarc(from: [f64; 3], to: [f64; 3]) -> Option<[(f64, f64); 2]> {
    let (t0, t1) = ([from[2].cos(), from[2].sin()], [to[2].cos(), to[2].sin()]);
    let v = [to[0] - from[0], to[1] - from[1]];
    let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
    let vt = dot(v, [t0[0] + t1[0], t0[1] + t1[1]]);
    let vv = dot(v, v);
    let c = 1.0 - dot(t0, t1);
    // The tangent segments' length d solves 2 (1 - t0.t1) d^2 + 2 v.(t0 + t1) d - v.v = 0.
    let d = if c < 1e-9 {
        vv / (4.0 * dot(v, t1))
    } else {
        (-vt + (vt * vt + 2.0 * c * vv).sqrt()) / (2.0 * c)
    };
    if !(d.is_finite() && d > 0.0) {
        return None;
    }
    let joint = [
        0.5 * (from[0] + d * t0[0] + to[0] - d * t1[0]),
        0.5 * (from[1] + d * t0[1] + to[1] - d * t1[1]),
    ];
    // The arc from `a` heading `t` through `b`: it turns twice the chord's angle to `t`.
    let arc = |a: [f64; 2], t: [f64; 2], b: [f64; 2]| {
        let ch = [b[0] - a[0], b[1] - a[1]];
        let turn = 2.0 * (t[0] * ch[1] - t[1] * ch[0]).atan2(dot(t, ch));
        let chord = ch[0].hypot(ch[1]);
        let half = 0.5 * turn;
        let length = if half.abs() < 1e-9 {
            chord
        } else {
            chord * half / half.sin()
        };
        (turn, length)
    };
    let first = arc([from[0], from[1]], t0, joint);
    let tm = from[2] + first.0;
    let second = arc(joint, [tm.cos(), tm.sin()], [to[0], to[1]]);
    [first, second]
        .iter()
        .all(|(t, l)| t.is_finite() && l.is_finite())
        .then_some([first, second])
}

/// Sets the arcs of `mean` (rotation, speed, duration each) to the biarc `pieces` at
/// `speed`: the first half of the arcs (the odd one included) follow the first arc, the
/// rest the second. The game turns the needle's angle `w` by the rotation each tick, and
/// the y-up heading is `pi - w`: a counter-clockwise turn is a negative rotation.
fn aim_arcs(mean: &mut [f64], pieces: [(f64, f64); 2], speed: f64) {
    let arcs = mean.len() / 3;
    let split = arcs.div_ceil(2);
    for (a, arc) in mean.chunks_exact_mut(3).enumerate() {
        let ((turn, length), share) = if a < split {
            (pieces[0], split)
        } else {
            (pieces[1], arcs - split)
        };
        let ticks = (length / speed).max(1.0);
        arc[0] = -turn / ticks;
        arc[1] = speed;
        arc[2] = ticks / share as f64;
    }
}

fn in_tissue(world: &World, n: &Needle) -> bool {
    matches!(world.medium(n.x, n.y), Medium::Tissue(_))
}

/// The goal action's view of where an action ended: the final needle with the action's
/// last commands, and (only when the goal map has deltas) one more tick of them.
fn goal_step(world: &World, n: Needle, last: &StepState, deltas: bool) -> StepState {
    let mut after = n;
    if deltas {
        step(world, &mut after, last.movement, last.rotation);
    }
    StepState {
        before: n,
        before_in_tissue: in_tissue(world, &n),
        movement: last.movement,
        rotation: last.rotation,
        after,
        after_in_tissue: deltas && in_tissue(world, &after),
    }
}

/// Checks that `library` has every action a level with `n_gates` gates needs, all learned
/// with this build's features, with deltas or all without; returns whether with.
pub fn check_library(library: &SkillLibrary, n_gates: usize) -> Result<bool> {
    let mut needed: Vec<Action> = chain(n_gates).iter().map(|s| s.action).collect();
    needed.push(Action::Done);
    let mut found: Option<(Action, bool)> = None;
    for a in needed {
        let m = library.get(a.name())?;
        let Some(deltas) = a.uses_deltas(m.feature_names()) else {
            return Err(Error::Invalid {
                field: "skills",
                reason: format!(
                    "skill {} has features {:?}; this build's {} features are {:?} (or with \
                     deltas {:?})",
                    a.name(),
                    m.feature_names(),
                    a.name(),
                    a.feature_names(),
                    a.feature_names_with(true)
                ),
            });
        };
        match found {
            Some((b, d)) if d != deltas => {
                let with = |d: bool| if d { "with" } else { "without" };
                return Err(Error::Invalid {
                    field: "skills",
                    reason: format!(
                        "skill {} was learned {} deltas and {} {}: one library has one \
                         feature set",
                        b.name(),
                        with(d),
                        a.name(),
                        with(deltas)
                    ),
                });
            }
            _ => found = Some((a, deltas)),
        }
    }
    Ok(found.is_some_and(|(_, d)| d))
}

/// Plans `world`'s level from `start` with `library` and plays the plan.
pub fn plan(
    world: &World,
    start: Needle,
    library: &SkillLibrary,
    cfg: &PlanConfig,
) -> Result<PlanResult> {
    let n_gates = world.level.gates.len();
    let deltas = check_library(library, n_gates)?;
    // Without gates the chain is EXIT alone, with DONE as its goal.
    let mut game = Game::new(world, start);
    game.update_gates();
    if cfg.method == Method::Naive {
        return naive(game, library, cfg, deltas);
    }
    let mut result = plan_chain(game.clone(), library, cfg, cfg.seed, deltas)?;
    let mut tries = result.tries.clone();
    for attempt in 1..=cfg.retries {
        if result.failure.is_none() {
            break;
        }
        // Fresh streams for the retry: the plan seed's own stream, drawn `attempt` words in.
        let seed = skillplan_core::rng::stream(cfg.seed, RETRY_STREAM, attempt as u64, 0);
        let seed = rand::Rng::random::<u64>(&mut { seed });
        let next = plan_chain(game.clone(), library, cfg, seed, deltas)?;
        tries.add(&next.tries);
        // Keep the better play: more gates cleared, then finished, then the first.
        let rank = |r: &PlanResult| (r.outcome.gates_cleared, r.outcome.finished);
        if rank(&next) > rank(&result) || next.failure.is_none() {
            result = next;
        }
        result.attempts = attempt + 1;
    }
    result.tries = tries;
    Ok(result)
}

/// The chain from a play that has cleared the gates before `next`: heading for `next`
/// (APPROACH when it is the first, else CONNECT), then as [`chain`] goes on.
fn chain_from(next: usize, n_gates: usize) -> Vec<Step> {
    let full = chain(n_gates);
    if next == 0 {
        return full;
    }
    // CONNECT to `next` is the full chain's step 2 next - 1 (APPROACH, PASS, then a
    // CONNECT, PASS pair per gate).
    full[2 * next..].to_vec()
}

/// One pass of the CEM chain with streams from `seed`.
fn plan_chain<'w>(
    mut game: Game<'w>,
    library: &SkillLibrary,
    cfg: &PlanConfig,
    seed: u64,
    deltas: bool,
) -> Result<PlanResult> {
    let n_gates = game.world().level.gates.len();
    let done = Step {
        action: Action::Done,
        next: None,
        prev: n_gates.checked_sub(1),
    };
    // Laps: when a gate is still missed after its retries (or an action cannot be planned
    // at all), the chain stops there and goes on from where the play stands, heading for
    // that gate again (CONNECT to it, around if need be), as often as the repair says.
    let laps = cfg.repair.laps(cfg.gate_retries);
    // Where each action's skill expects to begin (by `Action as usize`), for the searches
    // of the actions before them.
    let aims: Vec<Option<Aim>> = match cfg.start {
        SearchStart::Aimed => Action::ALL
            .iter()
            .map(|a| Aim::of(library.get(a.name())?))
            .collect::<Result<_>>()?,
        SearchStart::Straight => vec![None; Action::ALL.len()],
    };
    let mut start = game.clone();
    let mut steps = chain(n_gates);
    let mut played = Vec::new();
    let mut failure = None;
    let mut tries = Tries::default();
    for lap in 0..=laps {
        let names: Vec<&str> = steps.iter().map(|s| s.action.name()).collect();
        let lap_seed = if lap == 0 {
            seed
        } else {
            let s = skillplan_core::rng::stream(seed, LAP_STREAM, lap as u64, 0);
            rand::Rng::random::<u64>(&mut { s })
        };
        let chain_cfg = ChainConfig {
            cem: CemConfig {
                beta: if cfg.method == Method::NoGoals {
                    0.0
                } else {
                    cfg.cem.beta
                },
                seed: lap_seed,
                ..cfg.cem.clone()
            },
            ..ChainConfig::default()
        };
        let last_lap = lap == laps;
        let mut driver = GateDriver {
            steps: &steps,
            aims: &aims,
            done,
            cfg,
            deltas,
            stop_on_miss: !last_lap,
            lap,
            tries: &mut tries,
            world: std::marker::PhantomData,
        };
        let res = run_chain_with(
            library,
            &names,
            Some(Action::Done.name()),
            start.clone(),
            &chain_cfg,
            &mut driver,
        )?;
        let end = res
            .actions
            .last()
            .map_or_else(|| start.clone(), |a| a.end_state.clone());
        played.extend(res.actions);
        failure = res.failure;
        match (&failure, end.next_gate()) {
            (Some(_), Some(g)) if !last_lap && !end.is_over() => {
                steps = chain_from(g, n_gates);
                start = end;
            }
            _ => break,
        }
    }
    let res = skillplan_core::task::TaskResult {
        actions: played,
        failure,
    };
    let mut rows = Vec::new();
    let mut labels = Vec::new();
    let mut actions = Vec::new();
    for a in &res.actions {
        let start_tick = rows.len();
        for s in &a.rollout.steps {
            rows.push(TrialRow {
                t_ms: (rows.len() as f64 * TICK_MS) as i64,
                x: s.before.x,
                y: s.before.y,
                w: s.before.w,
                movement: s.movement,
                rotation: s.rotation,
            });
            labels.push(a.action.clone());
        }
        actions.push(PlannedAction {
            action: a.action.clone(),
            start_tick,
            ticks: rows.len() - start_tick,
            costs: a.cem.costs(),
            rejected: a.cem.rejected.clone(),
            trace: a.cem.trace.clone(),
        });
        game = a.end_state.clone();
    }
    // A gate the played plan did not clear is a failure too, never a silent skip: it says
    // which gate and how, and makes `plan` try the level again.
    let missed: Vec<String> = game
        .gates
        .iter()
        .enumerate()
        .filter(|(_, g)| **g != GateStatus::Passed)
        .map(|(i, g)| match g {
            GateStatus::Failed => format!("gate {i} broken"),
            _ => format!("gate {i} not reached"),
        })
        .collect();
    // So is a play that stops short of the right edge with every action planned.
    let short = res.failure.is_none() && missed.is_empty() && !game.finished();
    let failure = [
        res.failure
            .as_ref()
            .map(|f| format!("{}: {}", f.action, f.error)),
        (!missed.is_empty()).then(|| missed.join(", ")),
        short.then(|| "the right edge not reached".to_string()),
    ]
    .into_iter()
    .flatten()
    .reduce(|a, b| format!("{a}; {b}"));
    Ok(PlanResult {
        outcome: game.outcome(rows.len() as f64 * TICK_MS),
        trial: Trial { rows },
        labels,
        actions,
        failure,
        attempts: 1,
        tries,
    })
}

/// Builds each action's problem and sends back a PASS that did not take its gate, or an
/// EXIT that stopped short of the edge ([`PlanConfig::gate_retries`]).
struct GateDriver<'a, 'w> {
    steps: &'a [Step],
    /// Each action's [`Aim`] (by `Action as usize`) under [`SearchStart::Aimed`].
    aims: &'a [Option<Aim>],
    done: Step,
    cfg: &'a PlanConfig,
    deltas: bool,
    /// Stop the chain at a gate still missed after its retries (another lap follows)
    /// rather than go on.
    stop_on_miss: bool,
    /// Which lap this is: a lap's first two actions (back to the missed gate, through it)
    /// start as the retries after the last lap's would.
    lap: usize,
    tries: &'a mut Tries,
    world: std::marker::PhantomData<&'w World>,
}

impl GateDriver<'_, '_> {
    /// The retry `at`'s search is planned as ([`ArcProblem::retried`]): a lap's first two
    /// actions go on from the retries of the lap before.
    fn search_retry(&self, at: Attempt<'_>) -> usize {
        if at.index < 2 {
            at.retry + 2 * self.cfg.gate_retries * self.lap
        } else {
            at.retry
        }
    }
}

impl<'w> ChainDriver for GateDriver<'_, 'w> {
    type Problem = ArcProblem<'w>;

    fn problem(
        &mut self,
        at: Attempt<'_>,
        state: &Game<'w>,
    ) -> skillplan_core::Result<Option<ArcProblem<'w>>> {
        if at.fallback > 0 {
            return Ok(None);
        }
        let goal = self.steps.get(at.index + 1).copied().or(Some(self.done));
        let step = self.steps[at.index];
        ArcProblem::retried(
            state.clone(),
            step,
            goal,
            self.cfg,
            self.deltas,
            self.search_retry(at),
            goal.and_then(|g| self.aims[g.action as usize].as_ref()),
        )
        .map(Some)
        .map_err(|e| skillplan_core::Error::Problem(e.to_string()))
    }

    fn executed(
        &mut self,
        at: Attempt<'_>,
        _: &ArcProblem<'w>,
        _: &ArcRollout<'w>,
        end: Game<'w>,
    ) -> skillplan_core::Result<Verdict<Game<'w>>> {
        let step = self.steps[at.index];
        let missed = match (step.action, step.next) {
            (Action::Pass, Some(g)) => {
                !matches!(end.gates[g], GateStatus::Entered | GateStatus::Passed)
            }
            (Action::Exit, _) => !end.finished(),
            _ => false,
        };
        self.tries.planned += 1;
        if step.action == Action::Pass {
            self.tries.count_pass(self.search_retry(at), !missed);
        }
        let n = self.cfg.gate_retries;
        Ok(if !missed {
            Verdict::Continue(end)
        } else if at.retry >= 2 * n {
            match step.next {
                Some(g) if self.stop_on_miss && step.action == Action::Pass => {
                    Verdict::Stop(format!("gate {g} missed"))
                }
                _ => Verdict::Continue(end),
            }
        } else if at.retry < self.cfg.repair.same_state(n) || at.index == 0 {
            Verdict::Retry
        } else {
            Verdict::Backtrack
        })
    }

    /// An action that cannot be planned from where the previous one left (every sample
    /// runs into deep tissue, say) sends that one back, as often as a missed gate does.
    fn backtrack_infeasible(&mut self, at: Attempt<'_>, _: &skillplan_core::Error) -> bool {
        at.retry < 2 * self.cfg.gate_retries
    }
}

/// The naive baseline: every tick, the command of a grid whose one-step-ahead features the
/// active skill (chosen by the predicates) likes best.
fn naive(
    mut game: Game<'_>,
    library: &SkillLibrary,
    cfg: &PlanConfig,
    deltas: bool,
) -> Result<PlanResult> {
    let world = game.world();
    let level = &world.level;
    let rotations: Vec<f64> = (-6..=6).map(|i| i as f64 / 90.0).collect();
    let speeds = [4.0, 6.0, 8.0, 10.0, 12.0];
    let mut rows = Vec::new();
    let mut labels = Vec::new();
    let mut actions: Vec<PlannedAction> = Vec::new();
    let mut current: Option<(Action, Option<usize>)> = None;
    let mut since = 0usize;
    let mut buf = Vec::new();
    while !game.is_over() && rows.len() < cfg.naive_max_ticks {
        let next = game.next_gate();
        // The predicates' action, unless it lacks its object (in a gate after the last one
        // was passed: that is the exit).
        let a = match Predicates::of(&game).action() {
            Action::Pass | Action::Approach | Action::Connect if next.is_none() => Action::Exit,
            Action::Done => Action::Exit,
            a => a,
        };
        if current != Some((a, next)) {
            current = Some((a, next));
            since = 0;
            actions.push(PlannedAction {
                action: a.name().into(),
                start_tick: rows.len(),
                ticks: 0,
                costs: vec![],
                rejected: Default::default(),
                trace: Vec::new(),
            });
        }
        let map = FeatureMap::new(level, a, next)?.with_deltas(deltas);
        let skill: &SkillModel = library.get(a.name())?;
        let mut best = (f64::NEG_INFINITY, 0.0, 8.0);
        for &rot in &rotations {
            for &speed in &speeds {
                let mut n = game.needle;
                let t = step(world, &mut n, -speed, rot);
                if world.in_deep_tissue([n.x, n.y]) {
                    continue;
                }
                buf.clear();
                // The state one tick ahead, with the medium the tick was played in.
                let mut ahead = goal_step(
                    world,
                    n,
                    &StepState {
                        before: n,
                        before_in_tissue: false,
                        movement: -speed,
                        rotation: rot,
                        after: n,
                        after_in_tissue: false,
                    },
                    deltas,
                );
                ahead.before_in_tissue = matches!(t.medium, Medium::Tissue(_));
                map.push(&ahead, (since + 1) as f64 * TICK_MS, &mut buf);
                let ll = skill.log_pdf_unchecked(&buf);
                if ll > best.0 {
                    best = (ll, rot, speed);
                }
            }
        }
        let pre = game.needle;
        game.tick(-best.2, best.1);
        rows.push(TrialRow {
            t_ms: (rows.len() as f64 * TICK_MS) as i64,
            x: pre.x,
            y: pre.y,
            w: pre.w,
            movement: -best.2,
            rotation: best.1,
        });
        labels.push(a.name().to_string());
        if let Some(last) = actions.last_mut() {
            last.ticks += 1;
        }
        since += 1;
    }
    Ok(PlanResult {
        outcome: game.outcome(rows.len() as f64 * TICK_MS),
        trial: Trial { rows },
        labels,
        actions,
        failure: None,
        attempts: 1,
        tries: Tries::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::needle::generate::{RandomLevelConfig, random_level, random_start};
    use crate::needle::level::{Level, wrap_pi};

    #[test]
    fn the_aimed_arcs_end_at_the_aimed_pose() {
        // Played tick by tick in the game (all air), the biarc's arcs end where they aim:
        // the signs of the turns, the y flip and the split into arcs all hold.
        let world = World::new(Level::empty(1920.0, 1080.0));
        let h = world.level.height;
        for (from, to, arcs) in [
            ([300.0, 500.0, 0.3], [900.0, 300.0, -0.5], 4),
            ([800.0, 400.0, 0.0], [840.0, 700.0, 0.0], 5),
            ([100.0, 900.0, -1.0], [400.0, 850.0, 1.2], 6),
        ] {
            let pieces = biarc(from, to).unwrap();
            let mut mean = vec![0.0; 3 * arcs];
            aim_arcs(&mut mean, pieces, 3.0);
            let mut n = Needle {
                x: from[0],
                y: h - from[1],
                w: PI - from[2],
            };
            for arc in mean.chunks_exact(3) {
                assert!(arc[2] < 150.0, "{arc:?}");
                // Whole ticks, with the turn of the ticks the rounding dropped or added.
                let ticks = arc[2].round();
                let rotation = arc[0] * arc[2] / ticks;
                for _ in 0..ticks as usize {
                    step(&world, &mut n, -arc[1], rotation);
                }
            }
            let (x, y, theta) = (n.x, h - n.y, wrap_pi(PI - n.w));
            assert!(
                (x - to[0]).hypot(y - to[1]) < 4.0,
                "{from:?} -> {to:?}: at {x}, {y}"
            );
            assert!(
                wrap_pi(theta - to[2]).abs() < 0.02,
                "{from:?} -> {to:?}: heading {theta}"
            );
        }
        // With the headings parallel, nothing runs forward to a pose behind the start
        // (the next gate above the last one and behind it in x needs a loop).
        assert!(biarc([800.0, 400.0, 0.0], [760.0, 700.0, 0.0]).is_none());
    }

    #[test]
    fn a_skill_aims_at_its_mean_at_its_first_tick() {
        // One Gaussian with time correlated to the along offset: given time 0, along is
        // its mean shifted by cov / var (0 - mean time) = 0.5 / 4 (0 - 2) = -0.25.
        let names = Action::Pass.feature_names();
        let d = names.len();
        let mut mean = DVector::from_element(d, 0.0);
        let mut cov = DMatrix::identity(d, d);
        let k = |f: &str| names.iter().position(|n| n == f).unwrap();
        let (t, along) = (k("time_ms"), k("next_dx"));
        mean[t] = 2.0;
        mean[along] = -0.1;
        mean[k("next_dy")] = 0.2;
        mean[k("next_dtheta")] = -0.05;
        mean[k("speed")] = 8.0;
        cov[(t, t)] = 4.0;
        cov[(t, along)] = 0.5;
        cov[(along, t)] = 0.5;
        let gmm =
            skillplan_core::gmm::GaussianMixture::new(vec![1.0], vec![mean], vec![cov]).unwrap();
        let standardizer = skillplan_core::skill::Standardizer {
            mean: vec![0.0; d],
            scale: vec![1.0; d],
        };
        let model = SkillModel::new("PASS", names.clone(), standardizer, gmm).unwrap();
        let aim = Aim::of(&model).unwrap().unwrap();
        assert!((aim.along - (-0.1 - 0.25)).abs() < 1e-12, "{aim:?}");
        assert!((aim.across - 0.2).abs() < 1e-12 && (aim.dtheta + 0.05).abs() < 1e-12);
        assert!((aim.speed - 8.0).abs() < 1e-12);
        let exit = model.marginal(&["time_ms", "speed"]).unwrap();
        assert_eq!(Aim::of(&exit).unwrap(), None);
    }

    /// The verdict on action `index` of the chain of `n_gates` gates (a PASS or an EXIT)
    /// that did not do its job from the random start, at retry `retry` of a lap that
    /// stops at a missed gate when `stop_on_miss`.
    fn verdict_on_miss(
        repair: Repair,
        n_gates: usize,
        index: usize,
        retry: usize,
        stop_on_miss: bool,
    ) -> String {
        let world = World::new(random_level(&RandomLevelConfig::default(), 3).unwrap());
        let game = Game::new(&world, random_start(world.level.width, world.level.height));
        let cfg = PlanConfig {
            repair,
            ..PlanConfig::default()
        };
        let steps = chain(n_gates);
        let step = steps[index];
        let problem = ArcProblem::new(
            game.clone(),
            step,
            steps.get(index + 1).copied(),
            &cfg,
            false,
        )
        .unwrap();
        // One slow straight tick: nowhere near the gate, nor the edge.
        let xi: Vec<f64> = (0..problem.dim() / 3)
            .flat_map(|_| [0.0, 1.0, 1.0])
            .collect();
        let rollout = problem.rollout(&xi).unwrap();
        let mut tries = Tries::default();
        let mut driver = GateDriver {
            steps: &steps,
            aims: &[None; 5],
            done: Step {
                action: Action::Done,
                next: None,
                prev: n_gates.checked_sub(1),
            },
            cfg: &cfg,
            deltas: false,
            stop_on_miss,
            lap: 0,
            tries: &mut tries,
            world: std::marker::PhantomData,
        };
        let at = Attempt {
            index,
            action: step.action.name(),
            goal: None,
            retry,
            fallback: 0,
        };
        match driver.executed(at, &problem, &rollout, game).unwrap() {
            Verdict::Continue(_) => "continue".into(),
            Verdict::Retry => "retry".into(),
            Verdict::Backtrack => "backtrack".into(),
            Verdict::Stop(why) => why,
        }
    }

    #[test]
    fn a_missed_pass_is_planned_again_as_the_repair_says() {
        // Default 3 retries: 6 plans again a lap, then the lap stops at the gate (the next
        // lap heads back for it) or, in the last lap, the chain goes on.
        let n = PlanConfig::default().gate_retries;
        assert_eq!(n, 3);
        let seq = |repair, stop| -> Vec<String> {
            (0..=2 * n)
                .map(|r| verdict_on_miss(repair, 2, 1, r, stop))
                .collect()
        };
        let b = |k: usize, v: &str| vec![v.to_string(); k];
        let backtrack = [b(6, "backtrack"), b(1, "gate 0 missed")].concat();
        assert_eq!(seq(Repair::Backtrack, true), backtrack);
        let in_place = [b(3, "retry"), b(3, "backtrack"), b(1, "gate 0 missed")].concat();
        assert_eq!(seq(Repair::InPlace, true), in_place);
        assert_eq!(seq(Repair::InPlace, false)[6], "continue");
        // An EXIT short of the edge as the first action has nothing before it: planned
        // again alone, with either repair.
        for r in [Repair::Backtrack, Repair::InPlace] {
            assert_eq!(verdict_on_miss(r, 0, 0, 0, true), "retry");
            assert_eq!(verdict_on_miss(r, 0, 0, 5, true), "retry");
            assert_eq!(verdict_on_miss(r, 0, 0, 6, true), "continue");
        }
        // Laps after the first: one for backtrack, n in place, none for the greedy chain.
        assert_eq!(Repair::Backtrack.laps(3), 1);
        assert_eq!(Repair::Backtrack.laps(0), 0);
        assert_eq!(Repair::InPlace.laps(3), 3);
        assert_eq!(Repair::InPlace.laps(0), 0);
        for r in [Repair::Backtrack, Repair::InPlace] {
            assert_eq!(Repair::from_name(r.name()), Some(r));
        }
        assert_eq!(Repair::from_name("around"), None);
    }
}
