//! The worlds of skillplan: the Needle Master game and arm workcells.
//!
//! Each world implements [`skillplan_core::cem::Problem`] for its actions.
//!
//! - [`needle`]: the Needle Master game, faithful enough to replay recorded human trials.
//! - [`arm`]: arm workcells (WAM assembly, UR5 workshop).
//! - [`record`]: MCAP logs (ROS 2 messages) of demonstrations, plans and planner traces.

pub mod arm;
pub mod error;
pub mod needle;
pub mod record;

pub use error::{Error, Result};
pub use skillplan_core as core;
