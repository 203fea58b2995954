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
    /// Where it ended (the driver's state, for [`run_chain_with`]).
    pub end_state: S,
    /// Which plan of the action this is: `(retry, fallback)` ([`Attempt`]); `(0, 0)` the
    /// first.
    pub attempt: (usize, usize),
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

/// Which attempt at an action a [`ChainDriver`] is asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Attempt<'a> {
    /// The action's index in the chain.
    pub index: usize,
    /// Its name.
    pub action: &'a str,
    /// The goal model's name (the next action, or the terminal goal).
    pub goal: Option<&'a str>,
    /// Earlier plans of this action that the driver sent back ([`Verdict::Retry`]); each
    /// retry draws on fresh random streams.
    pub retry: usize,
    /// Earlier problems of this action, within this retry, that were infeasible (a driver
    /// may offer another formulation, e.g. another equivalent frame of an object).
    pub fallback: usize,
}

/// What a [`ChainDriver`] makes of an executed action.
#[derive(Clone, Debug, PartialEq)]
pub enum Verdict<S> {
    /// Go on from this state: the planned end, or what an executor observed there.
    Continue(S),
    /// Plan the action again, on fresh random streams.
    Retry,
    /// Plan the previous action again on fresh random streams (its [`Attempt::retry`] one
    /// up), then this one from where that leaves: for a plan that failed because of the
    /// state it started from. On the first action, the same as [`Verdict::Retry`].
    Backtrack,
    /// End the run: the action was planned and executed but did not do its job.
    Stop(String),
}

/// The caller's side of [`run_chain_with`]: builds each action's problem and judges what
/// its plan did (executing it in a simulator, say, and observing the state there).
pub trait ChainDriver {
    /// The problem type of every action.
    type Problem: ActionProblem;

    /// The problem of `at` from `state`; `Ok(None)` when there is no further fallback
    /// (asked only with `at.fallback > 0`).
    fn problem(
        &mut self,
        at: Attempt<'_>,
        state: &<Self::Problem as ActionProblem>::State,
    ) -> Result<Option<Self::Problem>>;

    /// The verdict on the plan of `at`: `rollout` the executed trajectory's, `planned_end`
    /// the state the problem says it leaves.
    fn executed(
        &mut self,
        at: Attempt<'_>,
        problem: &Self::Problem,
        rollout: &<Self::Problem as Problem>::Rollout,
        planned_end: <Self::Problem as ActionProblem>::State,
    ) -> Result<Verdict<<Self::Problem as ActionProblem>::State>>;

    /// Whether to plan the previous action again (as [`Verdict::Backtrack`] does) when `at`
    /// cannot be planned from where it left (`error`, after every fallback), rather than
    /// end the run with that failure. Asked only when there is a previous action. The
    /// default never does.
    fn backtrack_infeasible(&mut self, at: Attempt<'_>, error: &Error) -> bool {
        let _ = (at, error);
        false
    }
}

/// The record of a [`run_chain_with`] run of driver `D`.
pub type DriverResult<D> = TaskResult<
    <<D as ChainDriver>::Problem as ActionProblem>::State,
    <<D as ChainDriver>::Problem as Problem>::Rollout,
>;

/// Second word of the streams that seed an action's retries.
const RETRY_STREAM: u64 = (1 << 63) + 0x5254;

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
    make_problem: F,
) -> Result<TaskResult<P::State, P::Rollout>>
where
    P: ActionProblem,
    F: FnMut(usize, &str, Option<&str>, &P::State) -> Result<P>,
{
    struct Open<P, F>(F, std::marker::PhantomData<P>);
    impl<P, F> ChainDriver for Open<P, F>
    where
        P: ActionProblem,
        F: FnMut(usize, &str, Option<&str>, &P::State) -> Result<P>,
    {
        type Problem = P;
        fn problem(&mut self, at: Attempt<'_>, state: &P::State) -> Result<Option<P>> {
            if at.fallback > 0 {
                return Ok(None);
            }
            (self.0)(at.index, at.action, at.goal, state).map(Some)
        }
        fn executed(
            &mut self,
            _: Attempt<'_>,
            _: &P,
            _: &P::Rollout,
            end: P::State,
        ) -> Result<Verdict<P::State>> {
            Ok(Verdict::Continue(end))
        }
    }
    run_chain_with(
        library,
        actions,
        terminal_goal,
        start,
        config,
        &mut Open(make_problem, std::marker::PhantomData),
    )
}

/// [`run_chain`] with a driver that judges each plan: it may continue from another state
/// than the planned end (what an executor observed), send the action back to be planned
/// again on fresh random streams ([`Verdict::Retry`]; the driver keeps count through
/// [`Attempt::retry`] and must stop asking), send the previous action back
/// ([`Verdict::Backtrack`]: the same count, kept per action across backtracking), or stop
/// the run ([`Verdict::Stop`], recorded as an [`Error::Unfinished`] failure after the
/// action). An infeasible problem is offered to the driver again as a fallback
/// ([`Attempt::fallback`]) until it has none; the first infeasibility is the failure told.
pub fn run_chain_with<D: ChainDriver>(
    library: &SkillLibrary,
    actions: &[&str],
    terminal_goal: Option<&str>,
    start: <D::Problem as ActionProblem>::State,
    config: &ChainConfig,
    driver: &mut D,
) -> Result<DriverResult<D>> {
    for a in actions.iter().chain(terminal_goal.iter()) {
        library.get(a)?;
    }
    let mut done: Vec<ActionResult<_, _>> = Vec::with_capacity(actions.len());
    // Retries of each action so far: kept when a later action sends it back, so that its
    // streams are fresh every time and the driver's count only grows.
    let mut retries = vec![0usize; actions.len()];
    let mut k = 0;
    while k < actions.len() {
        let action = actions[k];
        let goal = actions.get(k + 1).copied().or(terminal_goal);
        let mut objective = Objective::new(library.get(action)?);
        if let Some(g) = goal {
            objective = objective.with_goal(library.get(g)?);
        }
        let state = done.last().map_or(&start, |d| &d.end_state).clone();
        let mut at = Attempt {
            index: k,
            action,
            goal,
            retry: retries[k],
            fallback: 0,
        };
        let failure = |error| ActionFailure {
            index: k,
            action: action.to_string(),
            error,
        };
        let (problem, cem) = match plan_action(driver, &objective, &state, &mut at, config)? {
            Ok(planned) => planned,
            Err(e) if k > 0 && driver.backtrack_infeasible(at, &e) => {
                retries[k] += 1;
                done.pop();
                k -= 1;
                retries[k] += 1;
                continue;
            }
            Err(e) => {
                return Ok(TaskResult {
                    actions: done,
                    failure: Some(failure(e)),
                });
            }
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
        let planned_end = problem.end_state(&rollout);
        let verdict = driver.executed(at, &problem, &rollout, planned_end.clone())?;
        let end_state = match &verdict {
            Verdict::Retry => {
                retries[k] += 1;
                continue;
            }
            Verdict::Backtrack => {
                retries[k] += 1;
                if k > 0 {
                    done.pop();
                    k -= 1;
                    retries[k] += 1;
                }
                continue;
            }
            Verdict::Continue(s) => s.clone(),
            Verdict::Stop(_) => planned_end,
        };
        done.push(ActionResult {
            action: action.to_string(),
            goal: goal.map(str::to_string),
            cem,
            xi,
            rollout,
            end_state,
            attempt: (at.retry, at.fallback),
        });
        if let Verdict::Stop(reason) = verdict {
            return Ok(TaskResult {
                actions: done,
                failure: Some(failure(Error::Unfinished {
                    action: action.to_string(),
                    reason,
                })),
            });
        }
        k += 1;
    }
    Ok(TaskResult {
        actions: done,
        failure: None,
    })
}

/// Plans the action of `at` (its retry fixed; `at.fallback` left at the formulation that
/// was feasible): `Ok(Err(e))` when it cannot be planned (`e` the first infeasibility, or
/// zero likelihood).
#[allow(clippy::type_complexity)]
fn plan_action<D: ChainDriver>(
    driver: &mut D,
    objective: &Objective<'_>,
    state: &<D::Problem as ActionProblem>::State,
    at: &mut Attempt<'_>,
    config: &ChainConfig,
) -> Result<std::result::Result<(D::Problem, CemResult), Error>> {
    let mut seed = config.cem.seed;
    if at.retry > 0 {
        let mut r = crate::rng::stream(seed, RETRY_STREAM, at.retry as u64, 0);
        seed = rand::Rng::random::<u64>(&mut r);
    }
    let mut first = None;
    at.fallback = 0;
    loop {
        let Some(problem) = driver.problem(*at, state)? else {
            return match first {
                Some(e) => Ok(Err(e)),
                None => Err(Error::Problem(format!(
                    "action {}: the driver gave no problem",
                    at.action
                ))),
            };
        };
        let cem_cfg = CemConfig {
            action_index: at.index as u64,
            seed,
            param_scale: problem
                .param_scale()
                .or_else(|| config.cem.param_scale.clone()),
            ..config.cem.clone()
        };
        match optimize(&problem, objective, problem.initial_surrogate(), &cem_cfg) {
            Ok(c) => return Ok(Ok((problem, c))),
            Err(e @ Error::Infeasible { .. }) => {
                first.get_or_insert(e);
                at.fallback += 1;
            }
            Err(e @ Error::ZeroLikelihood { .. }) => return Ok(Err(first.unwrap_or(e))),
            Err(e) => return Err(e),
        }
    }
}
