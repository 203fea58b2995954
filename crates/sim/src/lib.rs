//! The worlds of skillplan: the Needle Master game and arm workcells.
//!
//! Each world implements [`skillplan_core::cem::Problem`] for its actions.
//!
//! - [`needle`]: the Needle Master game, faithful enough to replay recorded human trials.
//! - [`arm`]: arm workcells (WAM assembly, UR5 workshop).
//! - [`record`]: MCAP logs (ROS 2 messages) of demonstrations, plans and planner traces.
//!
//! Each world is a cargo feature of the same name (`needle`, `arm`, `record`; all on by
//! default). `needle` alone compiles the game without rapier, parry, urdf-rs or mcap;
//! `record` reads and writes the logs of whichever of `needle` and `arm` are on.

#[cfg(feature = "arm")]
pub mod arm;
pub mod error;
#[cfg(feature = "needle")]
pub mod needle;
#[cfg(feature = "record")]
pub mod record;

pub use error::{Error, Result};
pub use skillplan_core as core;
