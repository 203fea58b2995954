//! Skill models and the cross-entropy planner of skillplan.
//!
//! This crate is pure math: it knows nothing of needles or arms.
//!
//! - [`gmm`]: full-covariance Gaussian mixtures fitted by EM.
//! - [`skill`]: a skill model (feature names, standardiser, mixture) and a library of them.
//! - [`segment`]: per-step predicate values to labelled segments.
//! - [`cem`]: the cross-entropy planner with draw-reject-redraw sampling and a goal term.
//! - [`task`]: chains actions, each planned from where the last one ended.
//! - [`simd`]: the instruction set the kernels run with (they give the same bits on every one).
//! - [`rng`]: counter-based random streams, so that parallel runs are bit-identical to serial ones.
//!
//! Notation follows the method: features `x`, standardised features `z`, trajectory
//! parameters `xi`, surrogate `pi(xi | v)`, log-weight `l_j`, step size `alpha`, goal weight `beta`.

pub mod cem;
pub mod error;
pub mod gmm;
mod linalg;
pub mod rng;
pub mod segment;
pub mod simd;
pub mod skill;
pub mod task;

pub use error::{Error, Result};

/// The items most programs need.
pub mod prelude {

    pub use crate::cem::{
        CemConfig, CemResult, Objective, Problem, Rejection, Surrogate, Weighting,
    };
    pub use crate::error::{Error, Result};
    pub use crate::gmm::{GaussianMixture, GmmConfig, Rows};
    pub use crate::skill::{SkillLibrary, SkillModel};
    pub use crate::task::{
        ActionProblem, Attempt, ChainConfig, ChainDriver, Verdict, run_chain, run_chain_with,
    };
}
