//! Demonstrations: the recorded steps, the demonstrator's settings, and a demonstration
//! drawn until rapier agrees with it.

use nalgebra::Isometry3;
use rand::Rng;
use skillplan_core::rng;

use super::geometry::sander_above_vise;
use super::replica::WorldState;
use super::task::Task;
use super::teleop::{Retry, Teleop, script};
use super::workcell::Workcell;
use crate::arm::execute::{ExecuteConfig, ExecutionReport, Gripper, execute_stage};
use crate::arm::model::Robot;
use crate::arm::world::TaskModel;
use crate::error::{Error, Result};

/// Second word of the demonstrator's streams (`rng::stream(seed, DEMO_STREAM, demo, attempt)`).
pub const DEMO_STREAM: u64 = (1 << 63) + 0x4144;
/// Time of one demonstration step (s), also the execution step.
pub const DEMO_DT: f64 = 0.01;

/// One recorded step.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoStep {
    /// Time since the start (s).
    pub time: f64,
    /// Joint values (the jaw entry is the replica's jaw).
    pub q: Vec<f64>,
    /// Grasp frame pose (base frame).
    pub ee: Isometry3<f64>,
    /// Gripper command.
    pub gripper: Gripper,
    /// Object poses (the replica's).
    pub objects: Vec<Isometry3<f64>>,
    /// Object 0 held (the replica's grasp).
    pub held: bool,
    /// Object 0 mated to object 1.
    pub mated: bool,
}

/// A demonstration of a whole task.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// The task.
    pub task: Task,
    /// The workcell at the start.
    pub cell: Workcell,
    /// The steps, `DEMO_DT` apart.
    pub steps: Vec<DemoStep>,
    /// What rapier made of it.
    pub report: ExecutionReport,
    /// Attempts drawn before this one succeeded (1 = the first).
    pub attempts: usize,
}

/// Settings of the demonstrator.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoConfig {
    /// Amplitude of the position noise far from a target (m).
    pub noise: f64,
    /// Amplitude of the orientation noise far from a target (rad).
    pub angle_noise: f64,
    /// Probability of a hesitation in a move.
    pub hesitation: f64,
    /// Attempts per demonstration before giving up.
    pub max_attempts: usize,
    /// Largest gap between the replica's and rapier's final object positions (m).
    pub replica_tolerance: f64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        DemoConfig {
            noise: 0.02,
            angle_noise: 0.08,
            hesitation: 0.4,
            max_attempts: 8,
            replica_tolerance: 0.01,
        }
    }
}

/// Demonstration `index` of `task` (its spec compiled as `model`) from `seed` (module
/// doc): a random workcell and start, scripted noisy teleoperation, execution in rapier on
/// the spec's stage. Deterministic in `(seed, index)`. Errors: [`Error::Invalid`] when
/// `cfg.max_attempts` attempts all failed.
pub fn demonstrate(
    task: Task,
    model: &TaskModel,
    seed: u64,
    index: usize,
    cfg: &DemoConfig,
) -> Result<Demonstration> {
    let mut last = String::new();
    for attempt in 0..cfg.max_attempts {
        let mut r = rng::stream(seed, DEMO_STREAM, index as u64, attempt as u64);
        let cell_seed: u64 = r.random();
        let cell = task.random_cell(cell_seed)?;
        match attempt_demo(task, model, &cell, r, cfg) {
            Ok((steps, report)) => {
                return Ok(Demonstration {
                    task,
                    cell,
                    steps,
                    report,
                    attempts: attempt + 1,
                });
            }
            Err(Retry(why)) => last = why,
        }
    }
    Err(Error::Invalid {
        field: "demonstration",
        reason: format!(
            "{task:?} demonstration {index}: {} attempts failed (last: {last})",
            cfg.max_attempts
        ),
    })
}

/// `n` demonstrations of `task` (indices `0..n`) from `seed`.
pub fn demonstrations(
    task: Task,
    model: &TaskModel,
    n: usize,
    seed: u64,
    cfg: &DemoConfig,
) -> Result<Vec<Demonstration>> {
    (0..n)
        .map(|i| demonstrate(task, model, seed, i, cfg))
        .collect()
}

/// Runs `steps` in rapier on `model`'s stage with the objects of `cell`.
pub(super) fn run_in_physics(
    model: &TaskModel,
    cell: &Workcell,
    steps: &[DemoStep],
) -> Result<ExecutionReport> {
    let robot: &Robot = model.robot();
    let mut rows = Vec::with_capacity(steps.len() * robot.dof());
    for s in steps {
        rows.extend_from_slice(&s.q);
    }
    let grip: Vec<Gripper> = steps.iter().map(|s| s.gripper).collect();
    let poses: Vec<Isometry3<f64>> = cell.objects.iter().map(|o| o.pose).collect();
    execute_stage(
        robot,
        &model.stage(&poses),
        model.hand()?,
        &rows,
        &grip,
        DEMO_DT,
        &model.execute_config(&ExecuteConfig::default()),
    )
}

/// One attempt: a random start, the script, the run in rapier and its checks.
fn attempt_demo(
    task: Task,
    model: &TaskModel,
    cell: &Workcell,
    r: rng::StreamRng,
    cfg: &DemoConfig,
) -> std::result::Result<(Vec<DemoStep>, ExecutionReport), Retry> {
    let mut t = Teleop::start(task, model, cell, r, cfg)?;
    script(&mut t)?;
    let report = run_in_physics(model, cell, &t.steps).map_err(|e| Retry(e.to_string()))?;
    check_outcome(task, cell, &t.state, &report, cfg)?;
    Ok((t.steps, report))
}
fn check_outcome(
    task: Task,
    cell: &Workcell,
    replica: &WorldState,
    report: &ExecutionReport,
    cfg: &DemoConfig,
) -> std::result::Result<(), Retry> {
    if !report.contacts.is_empty() {
        return Err(Retry(format!("robot-scene contacts {:?}", report.contacts)));
    }
    if report.knocked_over() {
        return Err(Retry("knocked over".into()));
    }
    for (i, p) in report.final_poses.iter().enumerate() {
        let d = (p.translation.vector - replica.objects[i].translation.vector).norm();
        if d > cfg.replica_tolerance {
            return Err(Retry(format!("replica off by {d} for object {i}")));
        }
    }
    let ok = match task {
        Task::Assembly => report.mated == vec![(0, 1)] && report.grasped.is_none() && replica.mated,
        Task::Workshop => {
            report.grasped == Some(0) && sander_above_vise(cell, &report.final_poses[0])
        }
    };
    if !ok {
        return Err(Retry(format!(
            "task not done: mated {:?}, grasped {:?}, replica mated {}, poses {:?} vs {:?}",
            report.mated, report.grasped, replica.mated, report.final_poses, replica.objects
        )));
    }
    Ok(())
}
