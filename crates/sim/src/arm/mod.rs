//! Arm workcells: the robot model and its kinematics.
//!
//! - [`model`]: [`Robot`], a URDF file (urdf-rs) flattened into immutable arrays in
//!   topological order: parents, joint origins, axes, types, limits, `q` indices, masses and
//!   collision geometry as plain f64 shapes; what a third-party file bends is read and
//!   recorded in [`Robot::warnings`].
//! - [`mesh`]: collision mesh paths and files (STL, OBJ, COLLADA).
//! - [`kinematics`]: pure functions on a `&Robot`: [`fk`], [`fk_link`], [`jacobian`],
//!   [`jacobian_at`], [`ik`], [`fk_batch`].
//! - [`collision`] (parry): a robot against a static scene and itself; [`execute`]
//!   (rapier): a trajectory run with grasping by contact and mates that lock.
//! - [`spec`]: a task as data (robot, objects, predicates, skills, chain), loaded from TOML
//!   or JSON and checked; [`world`]: the spec compiled against its robot, recordings,
//!   learning, the planner, trials run in the physics.
//! - [`demo`]: the scripted demonstrator of the two shipped tasks, a data generator.
//!
//! Our robots ship in `assets/robots/` (see [`ur5_urdf_path`], [`wam7_urdf_path`]): a UR5 with
//! a parallel-jaw gripper and a 7-DOF Barrett WAM with a simple two-finger hand, primitives
//! only. Both name their gripping frame `grasp_link`.
//!
//! ```
//! use skillplan_sim::arm::{Robot, fk, ur5_urdf_path};
//! let robot = Robot::from_urdf_file(ur5_urdf_path(), None).unwrap();
//! let mut poses = vec![nalgebra::Isometry3::identity(); robot.num_links()];
//! fk(&robot, &vec![0.0; robot.dof()], &mut poses).unwrap();
//! let tool0 = poses[robot.link("tool0").unwrap()];
//! assert!((tool0.translation.x - 0.81725).abs() < 1e-9);
//! ```

pub mod kinematics;
pub mod mesh;
pub mod model;
mod urdf_text;

pub use kinematics::{
    IkConfig, IkSolution, IkSolver, fk, fk_batch, fk_link, fk_unchecked, ik, jacobian, jacobian_at,
};
pub use model::{Collision, Inertial, JointKind, JointLimits, Mesh, Robot, Shape};

use std::path::PathBuf;

/// The folder of our robot descriptions (`assets/robots` of the source tree).
pub fn robots_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots")
}

/// `assets/robots/ur5.urdf`: UR5 (ROS layout, `tool0`) with a parallel-jaw gripper.
pub fn ur5_urdf_path() -> PathBuf {
    robots_dir().join("ur5.urdf")
}

/// `assets/robots/wam7.urdf`: 7-DOF Barrett WAM (Spong DH) with a two-finger hand.
pub fn wam7_urdf_path() -> PathBuf {
    robots_dir().join("wam7.urdf")
}

/// The text of `assets/robots/ur5.urdf`, built in: an installed library needs no source tree.
pub const UR5_URDF: &str = include_str!("../../../../assets/robots/ur5.urdf");
/// The text of `assets/robots/wam7.urdf`, built in.
pub const WAM7_URDF: &str = include_str!("../../../../assets/robots/wam7.urdf");

/// The shipped UR5 with its gripper, from the built-in URDF text.
pub fn ur5() -> crate::Result<Robot> {
    Robot::from_urdf_str(UR5_URDF, robots_dir(), None)
}

/// The shipped 7-DOF WAM with its hand, from the built-in URDF text.
pub fn wam7() -> crate::Result<Robot> {
    Robot::from_urdf_str(WAM7_URDF, robots_dir(), None)
}

pub mod collision;
pub mod convert;
pub mod demo;
pub mod execute;
pub mod spec;
pub mod world;
