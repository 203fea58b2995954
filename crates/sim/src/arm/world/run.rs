//! A trial of a task from its spec alone: its chain planned skill by skill with core's
//! [`run_chain_with`], each skill's plan executed in rapier as soon as it is made, and the
//! next skill planned from what the physics shows (the objects where they came to rest,
//! the held object where the fingers left it, the locks that formed).
//!
//! The stage and the hand come from the spec ([`TaskModel::stage`], [`TaskModel::hand`]):
//! shapes, masses, friction, damping and mates of the objects, the finger links, gripper
//! joints, end frame and grasp tolerance of the robot. What counts as done, success and
//! failure is the spec's too: a skill is done when its `done` literals (else its `effects`)
//! hold in the physics after it; the trial succeeds when every skill was done, the task's
//! `success` literals hold at the end and, by the task's `failure`, the robot touched
//! nothing (`contacts`) and nothing was displaced or tipped beyond its thresholds.
//!
//! A scene that cannot be one (an object off the table, objects interpenetrating, the robot
//! touching the scene at its start: [`TaskModel::placement_problem`]) fails its trial at
//! once, `placement: ...`, before anything is planned.
//!
//! Fallbacks and retries, both driven by the same learned start: a skill whose search is
//! infeasible through the nearest equivalent frame of its object is planned through the
//! next ones (up to [`RunConfig::frame_fallbacks`]); with [`RunConfig::retries`], a plan
//! whose planned end misses the skill's `done` literals is planned again on fresh random
//! streams before anything is executed.

use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use skillplan_core::skill::SkillLibrary;
use skillplan_core::task::{Attempt, ChainConfig, ChainDriver, Verdict, run_chain_with};

use super::config::PlanConfig;
use super::plan::{SpecProblem, SpecRollout, SpecState};
use super::{LearnedStarts, Replica, ReplicaState, SkillModelSpec, TaskModel, View};
use crate::arm::collision::RobotCollider;
use crate::arm::execute::{
    ExecuteConfig, Execution, ExecutionReport, Gripper, Hand, Stage, StageObject,
};
use crate::arm::kinematics::fk_link;
use crate::error::{Error, Result};

/// Settings of [`run_trial`].
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// The planner.
    pub plan: PlanConfig,
    /// The physics (its `displacement_threshold` and `tip_threshold` are the spec's
    /// `task.failure`; its `substeps` are set from [`RunConfig::physics_dt`]).
    pub execute: ExecuteConfig,
    /// The physics step (s).
    pub physics_dt: f64,
    /// Times a plan that misses its skill's `done` literals is planned again (0: each skill
    /// once, as the paper plans).
    pub retries: usize,
    /// Further equivalent frames an infeasible skill is planned through.
    pub frame_fallbacks: usize,
    /// Plan each skill from the physics' state after the previous one (`false`: from the
    /// planner's own kinematic world, the whole trajectory run in the physics at the end).
    pub closed_loop: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            plan: PlanConfig::default(),
            execute: ExecuteConfig::default(),
            physics_dt: 0.0025,
            retries: 0,
            frame_fallbacks: 3,
            closed_loop: true,
        }
    }
}

/// One skill of a trial.
#[derive(Clone, Debug, PartialEq)]
pub struct SkillRun {
    /// The skill.
    pub name: String,
    /// Its goal term's skill.
    pub goal: Option<String>,
    /// Whether a trajectory was found (and executed).
    pub planned: bool,
    /// Whether its `done` literals held at the planned end.
    pub planned_done: bool,
    /// Whether they held in the physics after it.
    pub done: bool,
    /// Planner cost per iteration (of the executed plan).
    pub costs: Vec<f64>,
    /// Rejected samples by reason (of the executed plan).
    pub rejected: std::collections::BTreeMap<String, usize>,
    /// Wall-clock planning time, every attempt included.
    pub planning_time: Duration,
    /// Trajectory steps (without its start).
    pub steps: usize,
    /// Which plan was executed: `(retry, frame fallback)`.
    pub attempt: (usize, usize),
    /// Why it was not planned or not done.
    pub failure: Option<String>,
}

/// A trial (module doc).
#[derive(Clone, Debug)]
pub struct TrialRun {
    /// The task's name.
    pub task: String,
    /// The object poses it started from.
    pub scene: Vec<Isometry3<f64>>,
    /// The skills attempted, in order (the trial stops at the first not done).
    pub skills: Vec<SkillRun>,
    /// The task done (module doc).
    pub success: bool,
    /// Whether the task's `success` literals held at the end.
    pub task_done: bool,
    /// Robot-to-scene contact pairs in the physics.
    pub collisions: usize,
    /// Whether an object was displaced or tipped without being handled.
    pub knocked_over: bool,
    /// The physics' report of the whole trajectory.
    pub report: ExecutionReport,
    /// The executed trajectory, `steps x dof` row-major (the start first).
    pub q: Vec<f64>,
    /// Gripper command per step.
    pub gripper: Vec<Gripper>,
    /// The end frame per step (the planned trajectory's).
    pub ee: Vec<Isometry3<f64>>,
    /// The skill of each step (the start counts to the first skill).
    pub labels: Vec<String>,
    /// The trajectory's step (s).
    pub dt: f64,
    /// Sum of the skills' planning times.
    pub planning_time: Duration,
    /// Why the trial failed, in words (`None` on success).
    pub failure: Option<String>,
}

impl TrialRun {
    /// Skills done in the physics.
    pub fn skills_done(&self) -> usize {
        self.skills.iter().filter(|s| s.done).count()
    }
}

impl SkillModelSpec {
    /// What the skill must leave true: its `done` literals, else its `effects`.
    pub fn done_literals(&self) -> &[String] {
        self.spec.done.as_deref().unwrap_or(&self.spec.effects)
    }
}

impl TaskModel {
    /// The physics' stage of the scene where the objects are at `objects`.
    pub fn stage(&self, objects: &[Isometry3<f64>]) -> Stage {
        let spec = self.spec();
        Stage {
            table: self.table(),
            table_friction: spec.scene.table_friction,
            objects: self
                .objects()
                .iter()
                .zip(&spec.objects)
                .zip(objects)
                .map(|((o, s), pose)| StageObject {
                    name: o.name.clone(),
                    pose: *pose,
                    shapes: o.geometry.shapes.clone(),
                    mass: s.mass,
                    fixed: o.fixed,
                    angular_damping: s.angular_damping,
                    mates: o.geometry.mates.clone(),
                })
                .collect(),
        }
    }

    /// The physics' hand: the spec's fingers, gripper joints and grasp tolerance, the end
    /// frame as the grasp frame.
    pub fn hand(&self) -> Result<Hand> {
        let g = &self.spec().robot.gripper;
        let fingers = g
            .fingers
            .iter()
            .map(|f| self.robot().link_index(f))
            .collect::<Result<_>>()?;
        Ok(Hand {
            fingers,
            jaw: self
                .gripper_q()
                .iter()
                .zip(g.open.iter().zip(&g.closed))
                .map(|(&k, (&o, &c))| (k, o, c))
                .collect(),
            grasp_frame: self.end_frame(),
            grasp_tolerance: g.grasp_tolerance,
        })
    }

    /// The physics' settings for this task: `base` with the failure thresholds of the
    /// spec's `task.failure`.
    pub fn execute_config(&self, base: &ExecuteConfig) -> ExecuteConfig {
        let f = &self.spec().task.failure;
        ExecuteConfig {
            displacement_threshold: f.displacement,
            tip_threshold: f.tilt,
            ..base.clone()
        }
    }
}

/// Runs one trial of `model`'s task in the scene of `objects` (module doc). Errors: a start
/// pose IK cannot reach, a skill missing from `library`, an unusable shape; a skill that
/// cannot be planned or is not done is a failed trial, not an error.
pub fn run_trial(
    model: &TaskModel,
    collider: &RobotCollider,
    library: &SkillLibrary,
    starts: &LearnedStarts,
    objects: Vec<Isometry3<f64>>,
    cfg: &RunConfig,
) -> Result<TrialRun> {
    let replica = Replica::new(model)?;
    let start = model.start_state(&replica, objects.clone())?;
    let stage = model.stage(&objects);
    let mut ex = model.execute_config(&cfg.execute);
    ex.substeps = (cfg.plan.dt / cfg.physics_dt).round().max(1.0) as usize;
    let execution = Execution::new(
        model.robot(),
        &stage,
        model.hand()?,
        &start.q,
        cfg.plan.dt,
        &ex,
    )?;
    let chain: Vec<&str> = model.spec().task.chain.iter().map(String::as_str).collect();
    let start_ee = fk_link(model.robot(), &start.q, model.end_frame())?;
    if let Some(why) = model.placement_problem(collider, &objects, &start.q)? {
        // Not a scene: nothing is planned or executed, the first skill says why.
        let failure = format!("placement: {why}");
        let first = chain.first().map_or(String::new(), |s| s.to_string());
        return Ok(TrialRun {
            task: model.spec().name.clone(),
            skills: vec![SkillRun {
                name: first.clone(),
                goal: chain.get(1).map(|s| s.to_string()),
                planned: false,
                planned_done: false,
                done: false,
                costs: Vec::new(),
                rejected: Default::default(),
                planning_time: Duration::ZERO,
                steps: 0,
                attempt: (0, 0),
                failure: Some(failure.clone()),
            }],
            success: false,
            task_done: false,
            collisions: 0,
            knocked_over: false,
            report: execution.report(),
            q: start.q.clone(),
            gripper: vec![start.gripper],
            ee: vec![start_ee],
            labels: vec![first],
            dt: cfg.plan.dt,
            planning_time: Duration::ZERO,
            failure: Some(failure),
            scene: objects,
        });
    }
    let mut driver = Driver {
        model,
        collider,
        replica: &replica,
        starts,
        cfg,
        execution,
        began: None,
        error: None,
        runs: Vec::new(),
        q: start.q.clone(),
        gripper: vec![start.gripper],
        ee: vec![start_ee],
        labels: vec![chain.first().map_or(String::new(), |s| s.to_string())],
    };
    let config = ChainConfig {
        cem: cfg.plan.cem.clone(),
        ..ChainConfig::default()
    };
    let result = run_chain_with(library, &chain, None, start, &config, &mut driver);
    if let Some(e) = driver.error.take() {
        return Err(e);
    }
    let result = result?;
    let mut runs = std::mem::take(&mut driver.runs);
    for (run, a) in runs.iter_mut().zip(&result.actions) {
        run.costs = a.cem.costs();
        run.rejected = a.cem.rejected.clone();
    }
    let mut failure = None;
    if let Some(f) = &result.failure {
        failure = Some(format!("{}: {}", f.action, f.error));
        if f.index == runs.len() {
            // Never planned: the planner's time on it is still spent.
            runs.push(SkillRun {
                name: f.action.clone(),
                goal: chain.get(f.index + 1).map(|s| s.to_string()),
                planned: false,
                planned_done: false,
                done: false,
                costs: Vec::new(),
                rejected: match &f.error {
                    skillplan_core::Error::Infeasible { rejected, .. } => rejected.clone(),
                    _ => Default::default(),
                },
                planning_time: driver.began.map_or(Duration::ZERO, |t| t.elapsed()),
                steps: 0,
                attempt: (0, 0),
                failure: Some(f.error.to_string()),
            });
        }
    }
    if !cfg.closed_loop {
        // Open loop: the whole trajectory in a fresh world.
        let mut fresh = Execution::new(
            model.robot(),
            &stage,
            model.hand()?,
            &driver.q[..model.robot().dof()],
            cfg.plan.dt,
            &ex,
        )?;
        fresh.run(&driver.q[model.robot().dof()..], &driver.gripper[1..])?;
        driver.execution = fresh;
    }
    let report = driver.execution.report();
    let seen = driver.execution.observe();
    let end_ee = fk_link(model.robot(), &seen.q, model.end_frame())?;
    let view = View {
        ee: &end_ee,
        gripper: *driver.gripper.last().expect("start step"),
        jaw: &seen.jaw,
        objects: &seen.objects,
        held: seen.held,
        mates: &seen.mates,
    };
    let task_done = model.holds(&model.spec().task.success, &view);
    let collisions = if model.spec().task.failure.contacts {
        report.contact_count()
    } else {
        0
    };
    let knocked_over = report.knocked_over();
    let all_done = runs.len() == chain.len() && runs.iter().all(|r| r.done);
    let success = all_done && task_done && collisions == 0 && !knocked_over;
    if !success && failure.is_none() {
        failure = Some(
            [
                (!all_done).then(|| "a skill was not done".to_string()),
                (!task_done).then(|| {
                    format!(
                        "the task's success ({}) does not hold at the end",
                        model.spec().task.success.join(", ")
                    )
                }),
                (collisions > 0).then(|| format!("{collisions} robot-scene contacts")),
                knocked_over.then(|| "an object was knocked over".to_string()),
            ]
            .into_iter()
            .flatten()
            .collect::<Vec<_>>()
            .join("; "),
        );
    }
    let planning_time = runs.iter().map(|r| r.planning_time).sum();
    Ok(TrialRun {
        task: model.spec().name.clone(),
        scene: objects,
        skills: runs,
        success,
        task_done,
        collisions,
        knocked_over,
        report,
        q: driver.q,
        gripper: driver.gripper,
        ee: driver.ee,
        labels: driver.labels,
        dt: cfg.plan.dt,
        planning_time,
        failure,
    })
}

/// The chain driver of a trial: problems through the learned start (and its fallback
/// frames), plans executed in the physics as they come.
struct Driver<'a> {
    model: &'a TaskModel,
    collider: &'a RobotCollider,
    replica: &'a Replica,
    starts: &'a LearnedStarts,
    cfg: &'a RunConfig,
    execution: Execution<'a>,
    /// When the current skill's first problem was asked for.
    began: Option<Instant>,
    /// An error of ours that run_chain reports only as text.
    error: Option<Error>,
    runs: Vec<SkillRun>,
    q: Vec<f64>,
    gripper: Vec<Gripper>,
    ee: Vec<Isometry3<f64>>,
    labels: Vec<String>,
}

fn core_error(e: &Error) -> skillplan_core::Error {
    skillplan_core::Error::Problem(e.to_string())
}

impl<'a> ChainDriver for Driver<'a> {
    type Problem = SpecProblem<'a>;

    fn problem(
        &mut self,
        at: Attempt<'_>,
        state: &SpecState,
    ) -> skillplan_core::Result<Option<SpecProblem<'a>>> {
        if at.retry == 0 && at.fallback == 0 {
            self.began = Some(Instant::now());
        }
        if at.fallback > self.cfg.frame_fallbacks {
            return Ok(None);
        }
        let model = self.model;
        let get = |name: &str| model.skill(name);
        let made = get(at.action).and_then(|skill| {
            let goal = at.goal.map(get).transpose()?;
            SpecProblem::new(
                model,
                self.collider,
                self.replica,
                self.starts,
                skill,
                goal,
                state.clone(),
                at.fallback,
                &self.cfg.plan,
            )
        });
        match made {
            Ok(p) => Ok(Some(p)),
            Err(Error::Invalid {
                field: "frame_rank",
                ..
            }) if at.fallback > 0 => Ok(None),
            Err(e) => {
                let c = core_error(&e);
                self.error = Some(e);
                Err(c)
            }
        }
    }

    fn executed(
        &mut self,
        at: Attempt<'_>,
        _: &SpecProblem<'a>,
        rollout: &SpecRollout,
        planned_end: SpecState,
    ) -> skillplan_core::Result<Verdict<SpecState>> {
        let model = self.model;
        let skill = model.skill(at.action).map_err(|e| core_error(&e))?;
        let n = rollout.steps();
        let literals = skill.done_literals();
        let end_view = |ee, s: &SpecState| {
            model.holds(
                literals,
                &View {
                    ee,
                    gripper: s.gripper,
                    jaw: &s.world.jaw,
                    objects: &s.world.objects,
                    held: s.world.held,
                    mates: &s.world.mates,
                },
            )
        };
        let planned_done = end_view(&rollout.ee[n - 1], &planned_end);
        if !planned_done && at.retry < self.cfg.retries {
            return Ok(Verdict::Retry);
        }
        let planning_time = self.began.map_or(Duration::ZERO, |t| t.elapsed());
        let dof = model.robot().dof();
        self.q.extend_from_slice(&rollout.q[dof..]);
        self.gripper.extend_from_slice(&rollout.gripper[1..]);
        self.ee.extend_from_slice(&rollout.ee[1..]);
        self.labels
            .extend(std::iter::repeat_n(at.action.to_string(), n - 1));
        let (state, done) = if self.cfg.closed_loop {
            let run = self.execution.run(&rollout.q[dof..], &rollout.gripper[1..]);
            if let Err(e) = run {
                let c = core_error(&e);
                self.error = Some(e);
                return Err(c);
            }
            let seen = self.execution.observe();
            let state = SpecState {
                q: seen.q,
                gripper: rollout.gripper[n - 1],
                world: ReplicaState {
                    objects: seen.objects,
                    held: seen.held,
                    mates: seen.mates,
                    jaw: seen.jaw,
                },
            };
            let ee =
                fk_link(model.robot(), &state.q, model.end_frame()).map_err(|e| core_error(&e))?;
            let done = end_view(&ee, &state);
            (state, done)
        } else {
            (planned_end, planned_done)
        };
        self.runs.push(SkillRun {
            name: at.action.to_string(),
            goal: at.goal.map(str::to_string),
            planned: true,
            planned_done,
            done,
            costs: Vec::new(),
            rejected: Default::default(),
            planning_time,
            steps: n - 1,
            attempt: (at.retry, at.fallback),
            failure: None,
        });
        if done {
            return Ok(Verdict::Continue(state));
        }
        let why = format!(
            "{} ({}) does not hold {}",
            if skill.spec.done.is_some() {
                "done"
            } else {
                "effects"
            },
            literals.join(", "),
            if self.cfg.closed_loop {
                "in the physics after it"
            } else {
                "at its planned end"
            }
        );
        self.runs.last_mut().expect("pushed").failure = Some(why.clone());
        Ok(Verdict::Stop(why))
    }
}
