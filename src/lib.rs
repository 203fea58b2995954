#![doc = include_str!("../README.md")]

pub use skillplan_core as core;
pub use skillplan_core::prelude;
pub use skillplan_sim as sim;
