//! The worlds of skillplan: the Needle Master game and arm workcells.
//!
//! Each world implements [`skillplan_core::cem::Problem`] for its actions. The Needle Master
//! game and the arm workcell arrive in their own modules.

pub use skillplan_core as core;
