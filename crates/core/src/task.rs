//! Chaining actions into a task.
//!
//! Action `A_k` is planned from the state where `A_{k-1}` ended, with `A_{k+1}`'s model as
//! the goal term (the last action takes an optional terminal model, e.g. Needle Master's
//! DONE); the chosen trajectory is rolled out and its end state handed on. Each action gets
//! its own random streams (`action_index = k`), so an action's plan does not depend on how
//! many draws the earlier ones needed.

use serde::{Deserialize, Serialize};

use crate::cem::{CemConfig, CemResult, Objective, Problem, Surrogate, optimize};
use crate::error::{Error, Result};
use crate::skill::SkillLibrary;

/// A [`Problem`] that knows where to start its search and what state its rollout leaves.
pub trait ActionProblem: Problem {
    /// The state handed from one action to the next.
    type State: Clone;

    /// The surrogate the search starts from.
    fn initial_surrogate(&self) -> Surrogate;

    /// The state at the end of a rollout.
    fn end_state(&self, rollout: &Self::Rollout) -> Self::State;

    /// Per-parameter scale of the planner's diagonal term for this action (overrides the
    /// chain's `param_scale`, whose length fits only one parameter dimension).
    fn param_scale(&self) -> Option<Vec<f64>> {
        None
    }
}

/// Which trajectory of an action is executed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Execute {
    /// The best accepted sample seen (what the calibration runs used).
    #[default]
    Best,
    /// The final surrogate mean when it is feasible, else the best sample.
    Mean,
}

/// Settings of a task run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChainConfig {
    /// The planner's settings (its `action_index` is set per action).
    pub cem: CemConfig,
    /// Which trajectory is executed.
    pub execute: Execute,
}

/// One planned and executed action.
#[derive(Debug)]
pub struct ActionResult<S, R> {
    /// Action name.
    pub action: String,
    /// Goal model used, if any.
    pub goal: Option<String>,
    /// The planner's record.
    pub cem: CemResult,
    /// The executed parameters.
    pub xi: Vec<f64>,
    /// The executed rollout.
    pub rollout: R,
    /// Where it ended.
    pub end_state: S,
}

/// An action that could not be planned.
#[derive(Debug)]
pub struct ActionFailure {
    /// Its index in the chain.
    pub index: usize,
    /// Its name.
    pub action: String,
    /// Why (typically [`Error::Infeasible`]).
    pub error: Error,
}

/// The record of a task run: the actions planned, in order, and the failure that ended it
/// early, if one did.
#[derive(Debug)]
pub struct TaskResult<S, R> {
    /// Planned and executed actions.
    pub actions: Vec<ActionResult<S, R>>,
    /// The action that failed, if any; later actions were not attempted.
    pub failure: Option<ActionFailure>,
}

impl<S, R> TaskResult<S, R> {
    /// Whether every action was planned.
    pub fn completed(&self) -> bool {
        self.failure.is_none()
    }
}

/// Plans and executes `actions` in order from `start`.
///
/// `make_problem(k, action, goal, state)` builds the problem of action `k` from the state
/// its predecessor left. Every action (and `terminal_goal`) must be in `library`: a missing
/// one is an error before anything is planned. An action that cannot be planned ends the
/// run with an honest [`TaskResult::failure`]; an error of `make_problem` or of a rollout's
/// features is returned as `Err`.
pub fn run_chain<P, F>(
    library: &SkillLibrary,
    actions: &[&str],
    terminal_goal: Option<&str>,
    start: P::State,
    config: &ChainConfig,
    mut make_problem: F,
) -> Result<TaskResult<P::State, P::Rollout>>
where
    P: ActionProblem,
    F: FnMut(usize, &str, Option<&str>, &P::State) -> Result<P>,
{
    for a in actions.iter().chain(terminal_goal.iter()) {
        library.get(a)?;
    }
    let mut state = start;
    let mut done = Vec::with_capacity(actions.len());
    for (k, &action) in actions.iter().enumerate() {
        let goal = actions.get(k + 1).copied().or(terminal_goal);
        let problem = make_problem(k, action, goal, &state)?;
        let mut objective = Objective::new(library.get(action)?);
        if let Some(g) = goal {
            objective = objective.with_goal(library.get(g)?);
        }
        let cem_cfg = CemConfig {
            action_index: k as u64,
            param_scale: problem
                .param_scale()
                .or_else(|| config.cem.param_scale.clone()),
            ..config.cem.clone()
        };
        let cem = match optimize(&problem, &objective, problem.initial_surrogate(), &cem_cfg) {
            Ok(c) => c,
            Err(e @ (Error::Infeasible { .. } | Error::ZeroLikelihood { .. })) => {
                return Ok(TaskResult {
                    actions: done,
                    failure: Some(ActionFailure {
                        index: k,
                        action: action.to_string(),
                        error: e,
                    }),
                });
            }
            Err(e) => return Err(e),
        };
        let xi = match (config.execute, &cem.mean_score) {
            (Execute::Mean, Ok(_)) => cem.mean.clone(),
            _ => cem.best.clone(),
        };
        let rollout = problem.rollout(&xi).map_err(|r| {
            Error::Problem(format!(
                "action {action}: the executed parameters were accepted once but rejected on re-rollout ({}); rollouts must be deterministic",
                r.reason
            ))
        })?;
        state = problem.end_state(&rollout);
        done.push(ActionResult {
            action: action.to_string(),
            goal: goal.map(str::to_string),
            cem,
            xi,
            rollout,
            end_state: state.clone(),
        });
    }
    Ok(TaskResult {
        actions: done,
        failure: None,
    })
}
