//! The planner's settings and where a skill's search starts.

use std::sync::Arc;

use skillplan_core::cem::CemConfig;

use crate::arm::skills::{Demonstration, Task};
use crate::arm::spec::TaskSpec;
use crate::arm::world::{LearnedStarts, Recording, TaskModel, learn_starts};
use crate::error::Result;

/// Settings of the arm planner.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanConfig {
    /// The CEM settings.
    pub cem: CemConfig,
    /// Planning step (s).
    pub dt: f64,
    /// Shortest segment (s).
    pub min_segment: f64,
    /// Longest segment (s).
    pub max_segment: f64,
    /// GRASP's closing time at the end (s).
    pub close_time: f64,
    /// IK tolerance of a step (m; the angle tolerance is 10 times it, in rad).
    pub ik_tolerance: f64,
    /// Gain of the per-step IK's null-space pull toward mid-range (redundant arms only: it
    /// keeps the WAM's spare degree of freedom away from its limits).
    pub null_space_gain: f64,
    /// Reject (`no_grasp`, `no_mate`) GRASP samples that end without a grasp and PLACE
    /// samples whose link does not end within this margin of a mate (distance m, angle
    /// rad; tighter than the 5 mm / 0.05 rad lock so that rapier, whose held link may sit a
    /// little differently, locks too). `None` leaves the choice to the likelihood alone.
    pub effect_margin: Option<(f64, f64)>,
    /// GRASP's steps keep the robot this far (m) from the scene (rapier counts contacts
    /// closer than 1 mm; the fingers pass close to the table there).
    pub grasp_clearance: f64,
    /// PLACE's held link may run into the node it mates with (by default it is an obstacle
    /// like the others: rapier's node, pushed before the lock, would slide away; `run_task`
    /// falls back to this when PLACE is infeasible otherwise).
    pub place_node_free: bool,
    /// Where each skill's search starts ([`SearchStart`]).
    pub start: SearchStart,
    /// With a learned start: which of the equivalent frames of the skill's object it maps
    /// through (0: the nearest; [`run_task`](super::run_task) falls back to the next ones when a skill is
    /// infeasible).
    pub frame_rank: usize,
    /// Reject samples whose rollout misses the skill's declared effects (with a learned
    /// start, the spec's `effects`; otherwise [`PlanConfig::effect_margin`]'s two rules).
    pub effects: bool,
}

/// Where a skill's search starts.
#[derive(Clone, Debug, Default)]
pub enum SearchStart {
    /// Hand-computed geometry of the two built-in tasks (`hint_waypoints`): what the
    /// planner knew before skills were learned from data; kept as an ablation.
    #[default]
    Hint,
    /// From the demonstrations alone: where each skill's demonstrated segments ended, in
    /// the frame of its object, mapped into the scene, with their spread
    /// ([`LearnedStarts::map`]); the planner's diagonal term takes the same spread.
    Learned(Arc<(TaskModel, LearnedStarts)>),
    /// Stay at the skill's start pose, position spread `position` (m), angle spread `angle`
    /// (rad), segments of 0.5 s (spread 0.2 s): what the planner does knowing nothing.
    Broad {
        /// Position spread (m).
        position: f64,
        /// Angle spread (rad).
        angle: f64,
    },
}

impl PartialEq for SearchStart {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (SearchStart::Hint, SearchStart::Hint) => true,
            (SearchStart::Learned(a), SearchStart::Learned(b)) => Arc::ptr_eq(a, b),
            (
                SearchStart::Broad { position, angle },
                SearchStart::Broad {
                    position: p,
                    angle: a,
                },
            ) => position == p && angle == a,
            _ => false,
        }
    }
}

impl SearchStart {
    /// Learned from scripted demonstrations of a built-in task, through that task's spec
    /// (`assets/tasks/<task>.toml`) and segmented with segments of at least `min_len` steps.
    pub fn learned_from(task: Task, demos: &[Demonstration], min_len: usize) -> Result<Self> {
        let model = TaskModel::new(TaskSpec::builtin(task.name())?)?;
        let recs = demos
            .iter()
            .map(|d| Recording::from_demonstration(&model, d))
            .collect::<Result<Vec<_>>>()?;
        let starts = learn_starts(&model, &recs, min_len)?;
        Ok(SearchStart::Learned(Arc::new((model, starts))))
    }
}

impl Default for PlanConfig {
    fn default() -> Self {
        PlanConfig {
            cem: CemConfig {
                n_samples: 60,
                n_iter: 8,
                alpha: 0.7,
                max_rejections: 3000,
                diag_initial: 1.0,
                ..CemConfig::default()
            },
            dt: 0.05,
            min_segment: 0.1,
            max_segment: 2.5,
            close_time: 0.5,
            ik_tolerance: 1e-4,
            null_space_gain: 0.05,
            effect_margin: Some((0.0025, 0.025)),
            grasp_clearance: 0.0015,
            place_node_free: false,
            start: SearchStart::Hint,
            frame_rank: 0,
            effects: true,
        }
    }
}
