//! The Needle Master game: levels, trials, the physics tick, gates, damage and score.
//!
//! Everything here follows the game's own conventions (screen pixels, y down, heading `w`);
//! [`level::to_paper`] and [`level::from_paper`] convert to the paper's y-up convention.

pub mod demo;
pub mod game;
pub mod generate;
pub mod level;
pub mod plan;
pub mod replay;
pub mod skills;
pub mod streams;
pub mod trial;

pub use game::{Game, GateStatus, Medium, Needle, Outcome, World};
pub use level::{Gate, Level, Surface};
pub use trial::{Trial, TrialRow};
