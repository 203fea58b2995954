//! The planner's settings and where a skill's search starts.

use skillplan_core::cem::CemConfig;

/// Deepest penetration (m) of a held object into the table or another object, beyond how
/// deep it starts, that is not an `object_collision`.
pub const HELD_PENETRATION: f64 = 0.002;

/// Settings of the arm planner ([`super::plan`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PlanConfig {
    /// The CEM settings.
    pub cem: CemConfig,
    /// Planning step (s).
    pub dt: f64,
    /// IK tolerance of a step (m; the angle tolerance is 10 times it, in rad).
    pub ik_tolerance: f64,
    /// Gain of the per-step IK's null-space pull toward mid-range (redundant arms only: it
    /// keeps a 7-DOF arm's spare degree of freedom away from its limits).
    pub null_space_gain: f64,
    /// Where each skill's search starts ([`SearchStart`]).
    pub start: SearchStart,
    /// Reject samples whose rollout misses the skill's declared `effects` (an ablation
    /// switch: `false` leaves the choice to the likelihood alone).
    pub effects: bool,
}

/// Where a skill's search starts.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum SearchStart {
    /// From the demonstrations alone: where each skill's demonstrated segments ended, in
    /// the frame of its object, mapped into the scene, with their spread
    /// ([`super::LearnedStarts::map`]); the planner's diagonal term takes the same spread.
    #[default]
    Learned,
    /// Every waypoint at the skill's start pose, position spread `position` (m), angle
    /// spread `angle` (rad), segments of 0.5 s (spread 0.2 s) clamped to the skill's
    /// timing: what the planner does knowing nothing of where a skill ends (an ablation).
    Broad {
        /// Position spread (m).
        position: f64,
        /// Angle spread (rad).
        angle: f64,
    },
}

impl SearchStart {
    /// The broad start of the ablations: 0.15 m and 0.5 rad.
    pub const BROAD: SearchStart = SearchStart::Broad {
        position: 0.15,
        angle: 0.5,
    };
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
            ik_tolerance: 1e-4,
            null_space_gain: 0.05,
            start: SearchStart::Learned,
            effects: true,
        }
    }
}
