//! A task run: the skills planned one after the other, the whole trajectory judged in
//! rapier.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use skillplan_core::cem::IterationTrace;
use skillplan_core::skill::SkillLibrary;

use super::checks::{placement_problem, skill_done};
use super::config::{PlanConfig, SearchStart};
use super::ends::DemoEnds;
use super::problem::{SkillPlan, SkillRollout, plan_skill};
use super::state::{ArmState, default_start, start_state};
use crate::arm::collision::RobotCollider;
use crate::arm::execute::{ExecuteConfig, ExecutionReport, Gripper, execute};
use crate::arm::kinematics::fk_link;
use crate::arm::model::Robot;
use crate::arm::scene::Workcell;
use crate::arm::skills::{
    ArmSkill, DEMO_DT, DemoStep, Demonstration, LearnConfig, Replica, Task, WorldState,
    sander_above_vise,
};
use crate::error::{Error, Result};

/// How many further equivalent frames an infeasible skill with a learned start is planned
/// through.
pub const FRAME_FALLBACKS: usize = 3;

/// Second word of the streams that seed a skill's retries.
const RETRY_STREAM: u64 = (1 << 63) + 0x5254;

/// Settings of [`run_task`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskConfig {
    /// The planner (its `cem.action_index` is set per skill).
    pub plan: PlanConfig,
    /// The grasp frame's start pose (IK from [`Task::ik_seed`]); `None` is
    /// [`default_start`].
    pub start: Option<Isometry3<f64>>,
    /// The rapier run of the whole trajectory (its `substeps` are scaled so that a physics
    /// step lasts as long as in the demonstrations).
    pub execute: ExecuteConfig,
    /// Demonstrated skill ends, for the per-skill errors.
    pub ends: Option<DemoEnds>,
    /// Do not look before GRASP (see [`run_task`]): plan on the replica's state alone.
    pub blind: bool,
    /// Times a skill is planned again, on fresh random streams, when its plan does not do
    /// its job ([`skill_done`]); an infeasible skill is not retried (its rejection budget
    /// already spoke). 0 (the default) plans each skill once, as the paper does.
    pub retries: usize,
    /// Do not feel the grasp after GRASP (see [`run_task`]): ALIGN and PLACE aim with the
    /// replica's grasp (and PLACE's link may run into its node).
    pub replica_grasp: bool,
}

impl TaskConfig {
    /// The default settings with what `demos` show: each skill's search starts where its
    /// demonstrated segments ended ([`SearchStart::Learned`]), and the per-skill errors are
    /// against those ends (segmented as `learn` segments them, so that they compare with
    /// what the skills were learned from). Errors: no demonstrations.
    pub fn from_demos(demos: &[Demonstration], learn: &LearnConfig) -> Result<Self> {
        let task = demos.first().map(|d| d.task).ok_or(Error::Invalid {
            field: "demonstrations",
            reason: "none given".into(),
        })?;
        let mut cfg = Self {
            ends: Some(DemoEnds::from_demos(demos, learn.min_len)?),
            ..Self::default()
        };
        cfg.plan.start = SearchStart::learned_from(task, demos, learn.min_len)?;
        Ok(cfg)
    }
}

/// One skill of a task run.
#[derive(Clone, Debug)]
pub struct SkillOutcome {
    /// The skill.
    pub skill: ArmSkill,
    /// Whether a trajectory was found.
    pub planned: bool,
    /// Whether its end state does what the skill is for (the replica's state; see
    /// [`skill_done`]).
    pub success: bool,
    /// End position error against the demonstrated end (m, skill's object frame).
    pub position_error: Option<f64>,
    /// End angle error against the demonstrated end (rad).
    pub angle_error: Option<f64>,
    /// Wall-clock planning time.
    pub planning_time: Duration,
    /// Cost per CEM iteration.
    pub costs: Vec<f64>,
    /// The planner's record per iteration (mean, rejections, and every sample when
    /// `cem.record_samples` is set); empty when not planned.
    pub trace: Vec<IterationTrace>,
    /// Rejections by reason.
    pub rejected: BTreeMap<String, usize>,
    /// Trajectory steps (without the start).
    pub steps: usize,
    /// The replica's state at its end and the grasp frame there (`None` if not planned).
    pub end: Option<(ArmState, Isometry3<f64>)>,
    /// Why it was not planned.
    pub failure: Option<String>,
}

/// A task run: the skills planned from one another, the whole trajectory run in rapier.
#[derive(Clone, Debug)]
pub struct TaskRun {
    /// The task.
    pub task: Task,
    /// The skills attempted, in order (the run stops at the first that fails).
    pub skills: Vec<SkillOutcome>,
    /// Every skill succeeded and rapier agrees (assembly: the link mated to the node and
    /// released; workshop: the sander held above the vise; no robot-scene contact, nothing
    /// knocked over).
    pub success: bool,
    /// Robot-scene contact pairs in rapier.
    pub collisions: usize,
    /// Whether rapier knocked something over.
    pub knocked_over: bool,
    /// The rapier report (`None` when nothing was planned).
    pub report: Option<ExecutionReport>,
    /// The replica's state where the last planned skill ended.
    pub end: ArmState,
    /// Largest distance between the replica's and rapier's final object positions (m).
    pub replica_gap: Option<f64>,
    /// The whole trajectory, `steps x dof`, row-major.
    pub q: Vec<f64>,
    /// Gripper command per step.
    pub gripper: Vec<Gripper>,
    /// Sum of the skills' planning times.
    pub planning_time: Duration,
    /// The planned trajectory step by step as the planner's replica sees it (time, joints,
    /// grasp frame, gripper, objects, predicates), `plan.dt` apart: a demonstration's steps,
    /// so that a run is logged and inspected like one.
    pub steps: Vec<DemoStep>,
    /// The skill each step belongs to (the start counts to the first skill).
    pub labels: Vec<ArmSkill>,
}

impl TaskRun {
    /// The run as a demonstration of its task in `cell` (the workcell it ran in), with the
    /// rapier report when it was executed.
    pub fn demonstration(&self, cell: &Workcell) -> Demonstration {
        Demonstration {
            task: self.task,
            cell: cell.clone(),
            steps: self.steps.clone(),
            report: self.report.clone().unwrap_or_default(),
            attempts: 1,
        }
    }

    /// Number of skills that succeeded.
    pub fn skills_done(&self) -> usize {
        self.skills.iter().filter(|s| s.success).count()
    }
}

/// Plans `task`'s skills one after the other in `cell` from `cfg.start`: skill `k` from the
/// state skill `k - 1` left (the replica's), with skill `k + 1`'s model as the goal term
/// (`cem.action_index = k`); stops at the first skill that cannot be planned or does not do
/// its job ([`skill_done`]); then runs the whole trajectory in rapier ([`execute`]) to judge
/// the trial. Unless `cfg.blind`, GRASP is planned after a look at the world, as the
/// demonstrator does: the trajectory so far runs in rapier and the objects not held take
/// its poses (a resting link rolls a little on its end discs, which the replica does not
/// model). Unless `cfg.blind` or `cfg.replica_grasp`, the grasp is felt after GRASP: the
/// trajectory so far runs in rapier and the state takes its object poses and the held
/// link's pose in the hand ([`ExecutionReport::grasps`]; the closing fingers turn it a
/// little), so that ALIGN and PLACE aim with the real grasp; PLACE then keeps the link out
/// of the node too, within [`HELD_PENETRATION`](super::HELD_PENETRATION) (a sweep through it would push rapier's node
/// away before the lock; [`PlanConfig::place_node_free`] when infeasible otherwise). If
/// ALIGN or PLACE then cannot be planned, the trial is planned again with the replica's
/// grasp (`replica_grasp`; the planning times add up). Errors: a start pose IK cannot reach, a missing model; a placement out of
/// reach or in collision ([`placement_problem`]) is a failed trial, not an error.
pub fn run_task(
    task: Task,
    robot: &Robot,
    collider: &RobotCollider,
    cell: &Workcell,
    library: &SkillLibrary,
    cfg: &TaskConfig,
) -> Result<TaskRun> {
    let run = run_skills(task, robot, collider, cell, library, cfg)?;
    let stuck = run
        .skills
        .last()
        .is_some_and(|s| !s.planned && matches!(s.skill, ArmSkill::Align | ArmSkill::Place));
    if cfg.blind || cfg.replica_grasp || !stuck {
        return Ok(run);
    }
    // The felt grasp left no way to line the link up: plan with the replica's grasp.
    let mut numb = cfg.clone();
    numb.replica_grasp = true;
    numb.plan.place_node_free = true;
    let mut second = run_skills(task, robot, collider, cell, library, &numb)?;
    second.planning_time += run.planning_time;
    Ok(second)
}

/// The inputs of a task run, and the rapier settings its looks and its judgement share.
struct Run<'a> {
    task: Task,
    robot: &'a Robot,
    collider: &'a RobotCollider,
    cell: &'a Workcell,
    library: &'a SkillLibrary,
    cfg: &'a TaskConfig,
    /// `cfg.execute` with its `substeps` scaled so that a physics step lasts as long as in
    /// the demonstrations.
    ex: ExecuteConfig,
}

/// The trajectory of a run so far: joints (`steps x dof`), gripper commands, the replica's
/// steps and the skill of each.
struct Trajectory {
    q: Vec<f64>,
    gripper: Vec<Gripper>,
    steps: Vec<DemoStep>,
    labels: Vec<ArmSkill>,
}

fn run_skills(
    task: Task,
    robot: &Robot,
    collider: &RobotCollider,
    cell: &Workcell,
    library: &SkillLibrary,
    cfg: &TaskConfig,
) -> Result<TaskRun> {
    let grasp_link = robot.link_index("grasp_link")?;
    let start = cfg.start.unwrap_or_else(|| default_start(task));
    let mut state = start_state(robot, task, cell, &start)?;
    if let Some(why) = placement_problem(robot, collider, cell, &state.q)? {
        return Ok(TaskRun::placement_failure(task, state, &why));
    }
    let replica = Replica::new(task, robot)?;
    let mut traj = Trajectory::start(robot, task, &replica, &state, grasp_link)?;
    let run = Run::new(task, robot, collider, cell, library, cfg);
    let skills = task.skills();
    let mut outcomes = Vec::with_capacity(skills.len());
    let mut planning_time = Duration::ZERO;
    for (k, &skill) in skills.iter().enumerate() {
        let goal = skills.get(k + 1).copied();
        if skill == ArmSkill::Grasp && !cfg.blind && traj.gripper.len() > 1 {
            run.look(&traj, &mut state)?;
        }
        let (planned, elapsed) = run.plan_with_retries(k, skill, goal, &state)?;
        planning_time += elapsed;
        let (plan, success) = match planned {
            Ok(p) => p,
            Err(Error::Core(
                e @ (skillplan_core::Error::Infeasible { .. }
                | skillplan_core::Error::ZeroLikelihood { .. }),
            )) => {
                outcomes.push(SkillOutcome::unplanned(skill, elapsed, e.to_string()));
                break;
            }
            Err(e) => return Err(e),
        };
        let outcome = run.outcome(skill, &plan, success, elapsed);
        traj.append(&replica, &state.world, &plan.rollout, skill, cfg.plan.dt);
        outcomes.push(outcome);
        state = plan.rollout.end.clone();
        if !success {
            break;
        }
        if skill == ArmSkill::Grasp && !cfg.blind && !cfg.replica_grasp {
            run.feel_grasp(&traj, &mut state)?;
        }
    }
    run.judge(state, outcomes, traj, planning_time)
}

impl TaskRun {
    /// The run of a placement that cannot be a trial ([`placement_problem`] says `why`):
    /// the first skill not planned, nothing executed.
    fn placement_failure(task: Task, state: ArmState, why: &str) -> TaskRun {
        TaskRun {
            task,
            skills: vec![SkillOutcome::unplanned(
                task.skills()[0],
                Duration::ZERO,
                format!("placement: {why}"),
            )],
            success: false,
            collisions: 0,
            knocked_over: false,
            report: None,
            replica_gap: None,
            q: state.q.clone(),
            gripper: vec![state.gripper],
            end: state,
            planning_time: Duration::ZERO,
            steps: Vec::new(),
            labels: Vec::new(),
        }
    }
}

impl SkillOutcome {
    /// A skill that could not be planned (`failure` says why) after `planning_time`.
    fn unplanned(skill: ArmSkill, planning_time: Duration, failure: String) -> SkillOutcome {
        SkillOutcome {
            skill,
            planned: false,
            success: false,
            position_error: None,
            angle_error: None,
            planning_time,
            costs: Vec::new(),
            trace: Vec::new(),
            rejected: BTreeMap::new(),
            steps: 0,
            end: None,
            failure: Some(failure),
        }
    }
}

impl Trajectory {
    /// The start: the state's joints and gripper, one step at the grasp frame's pose there.
    fn start(
        robot: &Robot,
        task: Task,
        replica: &Replica,
        state: &ArmState,
        grasp_link: usize,
    ) -> Result<Trajectory> {
        let q = state.q.clone();
        let gripper = vec![state.gripper];
        let start_ee = fk_link(robot, &state.q, grasp_link)?;
        let steps = vec![DemoStep {
            time: 0.0,
            q: state.q.clone(),
            ee: start_ee,
            gripper: state.gripper,
            objects: state.world.objects.clone(),
            predicates: replica.predicates(&state.world, state.gripper, &start_ee),
        }];
        Ok(Trajectory {
            q,
            gripper,
            steps,
            labels: vec![task.skills()[0]],
        })
    }

    /// Appends the rollout `r` of `skill` (without its start, the previous end), started
    /// from `world`, replaying the replica along it for each step's predicates (the rollout
    /// keeps only the objects), `dt` apart.
    fn append(
        &mut self,
        replica: &Replica,
        world: &WorldState,
        r: &SkillRollout,
        skill: ArmSkill,
        dt: f64,
    ) {
        let n = r.steps();
        let dof = r.q.len() / n;
        self.q.extend_from_slice(&r.q[dof..]);
        self.gripper.extend_from_slice(&r.gripper[1..]);
        let mut w = world.clone();
        for i in 1..n {
            replica.step(&mut w, r.gripper[i], &r.ee[i], dt);
            self.steps.push(DemoStep {
                time: self.steps.len() as f64 * dt,
                q: r.q[i * dof..(i + 1) * dof].to_vec(),
                ee: r.ee[i],
                gripper: r.gripper[i],
                objects: r.objects[i].clone(),
                predicates: replica.predicates(&w, r.gripper[i], &r.ee[i]),
            });
            self.labels.push(skill);
        }
    }
}

/// Whether planning ran out of its rejection budget.
fn infeasible(planned: &Result<SkillPlan>) -> bool {
    matches!(
        planned,
        Err(Error::Core(skillplan_core::Error::Infeasible { .. }))
    )
}

impl<'a> Run<'a> {
    fn new(
        task: Task,
        robot: &'a Robot,
        collider: &'a RobotCollider,
        cell: &'a Workcell,
        library: &'a SkillLibrary,
        cfg: &'a TaskConfig,
    ) -> Run<'a> {
        let per = (cfg.plan.dt / DEMO_DT).round().max(1.0) as usize;
        let ex = ExecuteConfig {
            substeps: cfg.execute.substeps.max(1) * per,
            ..cfg.execute.clone()
        };
        Run {
            task,
            robot,
            collider,
            cell,
            library,
            cfg,
            ex,
        }
    }

    /// The trajectory so far in rapier.
    fn execute(&self, traj: &Trajectory) -> Result<ExecutionReport> {
        execute(
            self.robot,
            self.cell,
            &traj.q,
            &traj.gripper,
            self.cfg.plan.dt,
            &self.ex,
        )
    }

    /// Look, as the demonstrator does: a resting link may roll a little on its end discs,
    /// which the replica does not model; the objects not held take rapier's poses.
    fn look(&self, traj: &Trajectory, state: &mut ArmState) -> Result<()> {
        let seen = self.execute(traj)?;
        for (i, p) in seen.final_poses.iter().enumerate() {
            if !(i == 0 && state.world.grasp.is_some()) {
                state.world.objects[i] = *p;
            }
        }
        Ok(())
    }

    /// Feel the grasp: rapier's closing fingers may push the object a little before it is
    /// held; the skills after aim with the object where rapier holds it.
    fn feel_grasp(&self, traj: &Trajectory, state: &mut ArmState) -> Result<()> {
        let felt = self.execute(traj)?;
        if let Some(g) = felt
            .grasps
            .last()
            .filter(|g| g.object == 0 && g.released.is_none())
        {
            state.world.grasp = Some(g.in_hand);
            state.world.objects.clone_from(&felt.final_poses);
        }
        Ok(())
    }

    /// Plans skill `k` (`skill`, goal `goal`) from `state`. A plan that does not do the
    /// skill's job is tried again on fresh streams (up to `cfg.retries` times): another
    /// draw often does; more iterations of one do not. Returns the plan (or why there is
    /// none) with whether it did its job, and the time spent. Errors: [`skill_done`]'s.
    fn plan_with_retries(
        &self,
        k: usize,
        skill: ArmSkill,
        goal: Option<ArmSkill>,
        state: &ArmState,
    ) -> Result<(Result<(SkillPlan, bool)>, Duration)> {
        let cfg = self.cfg;
        let mut elapsed = Duration::ZERO;
        let mut attempt = 0;
        let planned = loop {
            let mut pc = cfg.plan.clone();
            pc.cem.action_index = k as u64;
            if attempt > 0 {
                let mut r =
                    skillplan_core::rng::stream(cfg.plan.cem.seed, RETRY_STREAM, attempt, 0);
                pc.cem.seed = rand::Rng::random::<u64>(&mut r);
            }
            let t = Instant::now();
            let planned = self.plan_with_fallbacks(skill, goal, state, pc);
            elapsed += t.elapsed();
            let done = match &planned {
                Ok(p) => {
                    let r = &p.rollout;
                    Some(skill_done(
                        self.task,
                        self.robot,
                        self.cell,
                        skill,
                        &r.end,
                        &r.ee[r.steps() - 1],
                    )?)
                }
                Err(_) => None,
            };
            if done != Some(false) || attempt >= cfg.retries as u64 {
                break planned.map(|p| (p, done == Some(true)));
            }
            attempt += 1;
        };
        Ok((planned, elapsed))
    }

    /// Plans `skill` with `pc`; if that is infeasible, PLACE again with its node free
    /// ([`PlanConfig::place_node_free`]), and with a learned start again through the next
    /// equivalent frames of its object (the same learned distribution, mapped onto another
    /// face of a cube, say), up to [`FRAME_FALLBACKS`] of them.
    fn plan_with_fallbacks(
        &self,
        skill: ArmSkill,
        goal: Option<ArmSkill>,
        state: &ArmState,
        mut pc: PlanConfig,
    ) -> Result<SkillPlan> {
        let plan = |pc: &PlanConfig| {
            plan_skill(
                self.robot,
                self.collider,
                self.task,
                self.cell,
                self.library,
                skill,
                goal,
                state,
                pc,
            )
        };
        let mut planned = plan(&pc);
        if skill == ArmSkill::Place && !pc.place_node_free && infeasible(&planned) {
            pc.place_node_free = true;
            planned = plan(&pc);
        }
        let mut rank = 1;
        while rank <= FRAME_FALLBACKS
            && matches!(pc.start, SearchStart::Learned(_))
            && infeasible(&planned)
        {
            pc.frame_rank = rank;
            match plan(&pc) {
                Err(Error::Invalid {
                    field: "frame_rank",
                    ..
                }) => break,
                other => planned = other,
            }
            rank += 1;
        }
        planned
    }

    /// The outcome of a planned skill, with its end's errors against the demonstrated end.
    fn outcome(
        &self,
        skill: ArmSkill,
        plan: &SkillPlan,
        success: bool,
        elapsed: Duration,
    ) -> SkillOutcome {
        let r = &plan.rollout;
        let n = r.steps();
        let ee = r.ee[n - 1];
        let errors = self
            .cfg
            .ends
            .as_ref()
            .and_then(|e| e.errors(self.task, skill, &ee, &r.objects[n - 1]));
        SkillOutcome {
            skill,
            planned: true,
            success,
            position_error: errors.map(|e| e.0),
            angle_error: errors.map(|e| e.1),
            planning_time: elapsed,
            costs: plan.cem.costs(),
            trace: plan.cem.trace.clone(),
            rejected: plan.cem.rejected.clone(),
            steps: n - 1,
            end: Some((r.end.clone(), ee)),
            failure: None,
        }
    }

    /// The judgement: the whole trajectory in rapier (if anything was planned), the task
    /// done there without contacts or anything knocked over, and every skill done.
    fn judge(
        &self,
        state: ArmState,
        outcomes: Vec<SkillOutcome>,
        traj: Trajectory,
        planning_time: Duration,
    ) -> Result<TaskRun> {
        let all_done =
            outcomes.len() == self.task.skills().len() && outcomes.iter().all(|o| o.success);
        let report = if traj.gripper.len() > 1 {
            Some(self.execute(&traj)?)
        } else {
            None
        };
        let (collisions, knocked_over, done) = match &report {
            Some(rep) => {
                let done = match self.task {
                    Task::Assembly => rep.mated == vec![(0, 1)] && rep.grasped.is_none(),
                    Task::Workshop => {
                        rep.grasped == Some(0) && sander_above_vise(self.cell, &rep.final_poses[0])
                    }
                };
                (rep.contact_count(), rep.knocked_over(), done)
            }
            None => (0, false, false),
        };
        let replica_gap = report.as_ref().map(|rep| {
            rep.final_poses
                .iter()
                .zip(&state.world.objects)
                .map(|(a, b)| (a.translation.vector - b.translation.vector).norm())
                .fold(0.0, f64::max)
        });
        Ok(TaskRun {
            task: self.task,
            skills: outcomes,
            end: state,
            replica_gap,
            success: all_done && done && collisions == 0 && !knocked_over,
            collisions,
            knocked_over,
            report,
            q: traj.q,
            gripper: traj.gripper,
            planning_time,
            steps: traj.steps,
            labels: traj.labels,
        })
    }
}
