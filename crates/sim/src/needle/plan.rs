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

use serde::{Deserialize, Serialize};
use skillplan_core::cem::{CemConfig, Problem, Rejection, Surrogate};
use skillplan_core::skill::{SkillLibrary, SkillModel};
use skillplan_core::task::{ActionProblem, ChainConfig, run_chain};

use nalgebra::{DMatrix, DVector};

use super::game::{Game, GateStatus, Medium, Needle, Outcome, TICK_MS, World, step};
use super::skills::{Action, FeatureMap, Predicates, Step, chain};
use super::streams::RETRY_STREAM;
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

impl BarContact {
    /// The CLI's name.
    pub fn name(self) -> &'static str {
        match self {
            BarContact::Reject => "reject",
            BarContact::Score => "score",
        }
    }

    /// The rule of that name ([`BarContact::name`]).
    pub fn from_name(name: &str) -> Option<BarContact> {
        [BarContact::Reject, BarContact::Score]
            .into_iter()
            .find(|b| b.name() == name)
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
    /// When an action cannot be planned from where the previous one ended, plan the whole
    /// level again with fresh random streams, up to this many more times.
    pub retries: usize,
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
            retries: 2,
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
}

/// Everything the arcs of one action played.
#[derive(Clone, Debug)]
pub struct ArcRollout<'w> {
    /// The game after the action.
    pub game: Game<'w>,
    /// Per tick: pre-move needle, in tissue, movement, rotation.
    pub steps: Vec<(Needle, bool, f64, f64)>,
}

/// The planning problem of one action.
#[derive(Debug)]
pub struct ArcProblem<'w> {
    start: Game<'w>,
    map: FeatureMap,
    goal: Option<FeatureMap>,
    arcs: usize,
    max_arc_ticks: f64,
    reject_bar_contact: bool,
    init: Surrogate,
}

impl<'w> ArcProblem<'w> {
    /// The problem of `step` from `start`, with the goal action's map if any.
    pub fn new(start: Game<'w>, step: Step, goal: Option<Step>, cfg: &PlanConfig) -> Result<Self> {
        let level = &start.world().level;
        let map = FeatureMap::new(level, step.action, step.next, step.prev)?;
        let goal = goal
            .map(|g| FeatureMap::new(level, g.action, g.next, g.prev))
            .transpose()?;
        let arcs = if step.action == Action::Pass {
            cfg.pass_arcs
        } else {
            cfg.arcs
        };
        // Start the search at human-like speed, straight, for about the distance to cover.
        let n = &start.needle;
        let target = match step.next {
            Some(g) => level.gates[g].centre(),
            None => [level.width + 20.0, n.y],
        };
        let dist = (target[0] - n.x).hypot(target[1] - n.y);
        let speed = 9.0;
        let total = match step.action {
            Action::Pass => level.gates[step.next.unwrap_or(0)].width() / speed + 3.0,
            _ => dist / speed + 2.0,
        };
        let per = (total / arcs as f64).max(1.0);
        let mean: Vec<f64> = (0..arcs).flat_map(|_| [0.0, speed, per]).collect();
        // Wide enough that turning at the finger's limit (1/15) at half the speed (a tight
        // turn) is within reach of the first draws: a first gate far below the start
        // and close in x is only entered that way, and narrower draws found it for some
        // demonstration sets and not others.
        let sd: Vec<f64> = (0..arcs)
            .flat_map(|_| [0.05, 3.0, 0.5 * per + 2.0])
            .collect();
        let init = Surrogate::gaussian(
            DVector::from_vec(mean),
            DMatrix::from_diagonal(&DVector::from_iterator(3 * arcs, sd.iter().map(|s| s * s))),
        )?;
        Ok(Self {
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

    fn rollout(&self, xi: &[f64]) -> std::result::Result<ArcRollout<'w>, Rejection> {
        let mut game = self.start.clone();
        let mut steps = Vec::new();
        for (a, arc) in xi.chunks_exact(3).enumerate() {
            let (rotation, speed) = (arc[0], arc[1].max(0.0));
            let mut n = arc[2].clamp(0.0, self.max_arc_ticks).round() as usize;
            if a == 0 {
                n = n.max(1);
            }
            for _ in 0..n {
                if game.is_over() {
                    break;
                }
                let pre = game.needle;
                let t = game.tick(-speed, rotation);
                steps.push((pre, matches!(t.medium, Medium::Tissue(_)), -speed, rotation));
                if game.deep_tissue {
                    return Err(Rejection::new("deep_tissue"));
                }
                if game.failed() {
                    return Err(Rejection::new("tissue_damage"));
                }
                if self.reject_bar_contact
                    && game
                        .gates
                        .iter()
                        .zip(&self.start.gates)
                        .any(|(now, before)| {
                            *now == GateStatus::Failed && *before != GateStatus::Failed
                        })
                {
                    return Err(Rejection::new("gate_bar"));
                }
            }
        }
        if steps.is_empty() {
            // The action starts where the level is already over (an earlier action's plan
            // ran off the right edge past its gate): nothing to plan, every sample says so.
            return Err(Rejection::new("level_over"));
        }
        Ok(ArcRollout { game, steps })
    }

    fn step_features(&self, r: &ArcRollout<'w>, out: &mut Vec<f64>) {
        for (i, (n, tissue, mv, rot)) in r.steps.iter().enumerate() {
            self.map
                .push(n, *tissue, *mv, *rot, i as f64 * TICK_MS, out);
        }
    }

    fn goal_features(&self, r: &ArcRollout<'w>, out: &mut Vec<f64>) {
        if let (Some(g), Some(&(_, _, mv, rot))) = (&self.goal, r.steps.last()) {
            let n = r.game.needle;
            let tissue = matches!(r.game.world().medium(n.x, n.y), Medium::Tissue(_));
            g.push(&n, tissue, mv, rot, 0.0, out);
        }
    }
}

impl<'w> ActionProblem for ArcProblem<'w> {
    type State = Game<'w>;

    fn initial_surrogate(&self) -> Surrogate {
        self.init.clone()
    }

    fn end_state(&self, r: &ArcRollout<'w>) -> Game<'w> {
        r.game.clone()
    }

    /// Rotation, speed and duration of each arc.
    fn param_scale(&self) -> Option<Vec<f64>> {
        Some((0..self.arcs).flat_map(|_| [0.01, 1.0, 3.0]).collect())
    }
}

/// `library` with EXIT's model marginalised over everything but the previous gate's
/// features (what EXIT knows on a level without gates).
fn without_prev_gate(library: &SkillLibrary) -> Result<SkillLibrary> {
    let mut out = SkillLibrary::new();
    for m in library.skills() {
        if m.action() == Action::Exit.name() {
            let keep: Vec<&str> = m
                .feature_names()
                .iter()
                .map(String::as_str)
                .filter(|n| !n.starts_with("prev_"))
                .collect();
            out.insert(m.marginal(&keep)?)?;
        } else {
            out.insert(m.clone())?;
        }
    }
    Ok(out)
}

/// Checks that `library` has every action a level with `n_gates` gates needs.
pub fn check_library(library: &SkillLibrary, n_gates: usize) -> Result<()> {
    let mut needed: Vec<Action> = chain(n_gates).iter().map(|s| s.action).collect();
    needed.push(Action::Done);
    for a in needed {
        let m = library.get(a.name())?;
        if m.feature_names() != a.feature_names().as_slice() {
            return Err(Error::Invalid {
                field: "skills",
                reason: format!(
                    "skill {} has features {:?}; this build's {} features are {:?}",
                    a.name(),
                    m.feature_names(),
                    a.name(),
                    a.feature_names()
                ),
            });
        }
    }
    Ok(())
}

/// Plans `world`'s level from `start` with `library` and plays the plan.
pub fn plan(
    world: &World,
    start: Needle,
    library: &SkillLibrary,
    cfg: &PlanConfig,
) -> Result<PlanResult> {
    let n_gates = world.level.gates.len();
    check_library(library, n_gates)?;
    // Without gates the chain is EXIT alone, with DONE as its goal, and EXIT has no gate
    // behind it: it plans with its model's marginal over the other features.
    let gateless;
    let library = if n_gates == 0 {
        gateless = without_prev_gate(library)?;
        &gateless
    } else {
        library
    };
    let mut game = Game::new(world, start);
    game.update_gates();
    if cfg.method == Method::Naive {
        return naive(game, library, cfg);
    }
    let mut result = plan_chain(game.clone(), library, cfg, cfg.seed)?;
    for attempt in 1..=cfg.retries {
        if result.failure.is_none() {
            break;
        }
        // Fresh streams for the retry: the plan seed's own stream, drawn `attempt` words in.
        let seed = skillplan_core::rng::stream(cfg.seed, RETRY_STREAM, attempt as u64, 0);
        let seed = rand::Rng::random::<u64>(&mut { seed });
        let next = plan_chain(game.clone(), library, cfg, seed)?;
        // Keep the better play: more gates cleared, then finished, then the first.
        let rank = |r: &PlanResult| (r.outcome.gates_cleared, r.outcome.finished);
        if rank(&next) > rank(&result) || next.failure.is_none() {
            result = next;
        }
        result.attempts = attempt + 1;
    }
    Ok(result)
}

/// One pass of the CEM chain with streams from `seed`.
fn plan_chain<'w>(
    mut game: Game<'w>,
    library: &SkillLibrary,
    cfg: &PlanConfig,
    seed: u64,
) -> Result<PlanResult> {
    let n_gates = game.world().level.gates.len();
    let steps = chain(n_gates);
    let names: Vec<&str> = steps.iter().map(|s| s.action.name()).collect();
    let chain_cfg = ChainConfig {
        cem: CemConfig {
            beta: if cfg.method == Method::NoGoals {
                0.0
            } else {
                cfg.cem.beta
            },
            seed,
            ..cfg.cem.clone()
        },
        ..ChainConfig::default()
    };
    let done = Step {
        action: Action::Done,
        next: None,
        prev: n_gates.checked_sub(1),
    };
    let res = run_chain(
        library,
        &names,
        Some(Action::Done.name()),
        game.clone(),
        &chain_cfg,
        |k, _, _, state: &Game<'_>| {
            let goal = steps.get(k + 1).copied().or(Some(done));
            ArcProblem::new(state.clone(), steps[k], goal, cfg)
                .map_err(|e| skillplan_core::Error::Problem(e.to_string()))
        },
    )?;
    let mut rows = Vec::new();
    let mut labels = Vec::new();
    let mut actions = Vec::new();
    for a in &res.actions {
        let start_tick = rows.len();
        for (n, _, mv, rot) in &a.rollout.steps {
            rows.push(TrialRow {
                t_ms: (rows.len() as f64 * TICK_MS) as i64,
                x: n.x,
                y: n.y,
                w: n.w,
                movement: *mv,
                rotation: *rot,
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
    let failure = [
        res.failure
            .as_ref()
            .map(|f| format!("{}: {}", f.action, f.error)),
        (!missed.is_empty()).then(|| missed.join(", ")),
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
    })
}

/// The naive baseline: every tick, the command of a grid whose one-step-ahead features the
/// active skill (chosen by the predicates) likes best.
fn naive(mut game: Game<'_>, library: &SkillLibrary, cfg: &PlanConfig) -> Result<PlanResult> {
    let world = game.world();
    let level = &world.level;
    let n_gates = level.gates.len();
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
        let prev = a.prev_gate(next, n_gates);
        let map = FeatureMap::new(level, a, next, prev)?;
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
                map.push(
                    &n,
                    matches!(t.medium, Medium::Tissue(_)),
                    -speed,
                    rot,
                    (since + 1) as f64 * TICK_MS,
                    &mut buf,
                );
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
    })
}
