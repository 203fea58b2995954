//! Forward kinematics, geometric Jacobians and damped-least-squares IK on a [`Robot`].
//!
//! All functions are pure: they read the immutable robot and write into buffers the caller
//! owns, so one robot serves any number of threads. Poses are in the root link's frame (the
//! "base frame"). `q` has [`Robot::dof`] entries, in the order of [`Robot::q_links`].
//!
//! - [`fk`] / [`fk_unchecked`]: every link's pose into a `&mut [Isometry3<f64>]` of
//!   [`Robot::num_links`] entries; no allocation.
//! - [`fk_link`]: one link's pose (walks its chain only); no allocation.
//! - [`jacobian`] / [`jacobian_at`]: the geometric Jacobian of a link frame (or of a point fixed
//!   in it) into a `6 x dof` matrix, linear rows first, then angular, both in the base frame;
//!   returns the link's pose as well. No allocation.
//! - [`ik`]: Levenberg-Marquardt style damped least squares with joint-limit clamping, a
//!   null-space pull toward mid-range for redundant chains, and seeded random restarts.
//! - [`fk_batch`]: one link's pose for many configurations, with rayon; the result does not
//!   depend on the thread count (each row is computed independently by [`fk_link`]).

use nalgebra::{
    Isometry3, Matrix6, Matrix6x2, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6,
};
use rand::Rng;
use rayon::prelude::*;

use super::model::{JointKind, Robot};
use crate::error::{Error, Result};

/// Second word of the IK restarts' random stream (`rng::stream(seed, IK_STREAM, restart, 0)`).
pub const IK_STREAM: u64 = (1 << 63) + 0x494b;

/// The transform of link `i` in its parent's frame at joint values `q`.
#[inline(always)]
fn local(robot: &Robot, i: usize, q: &[f64]) -> Isometry3<f64> {
    let o = &robot.joint_origins()[i];
    let Some(k) = robot.q_indices()[i] else {
        return *o;
    };
    let (m, c) = robot.mimics()[i];
    let v = m * q[k] + c;
    let axis = &robot.joint_axes()[i];
    match robot.joint_kinds()[i] {
        JointKind::Revolute | JointKind::Continuous => Isometry3::from_parts(
            o.translation,
            o.rotation * UnitQuaternion::from_axis_angle(axis, v),
        ),
        JointKind::Prismatic => Isometry3::from_parts(
            Translation3::from(o.translation.vector + o.rotation * (axis.into_inner() * v)),
            o.rotation,
        ),
        JointKind::Fixed => *o,
    }
}

fn check_q(robot: &Robot, q: &[f64]) -> Result<()> {
    if q.len() != robot.dof() {
        return Err(Error::Dimension {
            what: "q (joint values)",
            expected: robot.dof(),
            got: q.len(),
        });
    }
    if let Some(i) = q.iter().position(|v| !v.is_finite()) {
        return Err(Error::Invalid {
            field: "q (joint values)",
            reason: format!(
                "entry {i} ({}) is {}",
                robot.q_names().nth(i).unwrap_or("?"),
                q[i]
            ),
        });
    }
    Ok(())
}

fn check_link(robot: &Robot, link: usize) -> Result<()> {
    if link >= robot.num_links() {
        return Err(Error::UnknownName {
            robot: robot.name().to_string(),
            kind: "link",
            name: format!("#{link}"),
        });
    }
    Ok(())
}

/// Poses of all links in the base frame, into `out` (`robot.num_links()` entries).
///
/// Errors: [`Error::Dimension`] when `q` or `out` has the wrong length.
pub fn fk(robot: &Robot, q: &[f64], out: &mut [Isometry3<f64>]) -> Result<()> {
    check_q(robot, q)?;
    if out.len() != robot.num_links() {
        return Err(Error::Dimension {
            what: "FK output buffer (one pose per link)",
            expected: robot.num_links(),
            got: out.len(),
        });
    }
    fk_unchecked(robot, q, out);
    Ok(())
}

/// [`fk`] without the length checks: panics (index out of bounds) if `q` is shorter than
/// `robot.dof()` or `out` shorter than `robot.num_links()`.
#[inline]
pub fn fk_unchecked(robot: &Robot, q: &[f64], out: &mut [Isometry3<f64>]) {
    let parents = robot.parents();
    for i in 0..parents.len() {
        let l = local(robot, i, q);
        out[i] = match parents[i] {
            Some(p) => out[p] * l,
            None => l,
        };
    }
}

/// Pose of one link in the base frame (only its chain is computed).
pub fn fk_link(robot: &Robot, q: &[f64], link: usize) -> Result<Isometry3<f64>> {
    check_q(robot, q)?;
    check_link(robot, link)?;
    Ok(fk_link_unchecked(robot, q, link))
}

fn fk_link_unchecked(robot: &Robot, q: &[f64], link: usize) -> Isometry3<f64> {
    let parents = robot.parents();
    let mut t = local(robot, link, q);
    let mut j = link;
    while let Some(p) = parents[j] {
        t = local(robot, p, q) * t;
        j = p;
    }
    t
}

/// Geometric Jacobian of link `link`'s frame origin; see [`jacobian_at`].
pub fn jacobian(
    robot: &Robot,
    q: &[f64],
    link: usize,
    out: &mut Matrix6xX<f64>,
) -> Result<Isometry3<f64>> {
    jacobian_at(robot, q, link, &Vector3::zeros(), out)
}

/// Geometric Jacobian of the point `point` (in link `link`'s frame) into `out` (6 x dof):
/// rows 0-2 the point's linear velocity, rows 3-5 the link's angular velocity, both in the
/// base frame, per unit of each `q` entry (columns of joints off the chain are zero; a mimic
/// joint adds `multiplier` times its column to the joint it follows). Returns the link's pose
/// (of its frame, not of the point).
///
/// Errors: [`Error::Dimension`] for a wrong `q` length or a matrix that is not 6 x dof;
/// [`Error::UnknownName`] for a link index out of range.
pub fn jacobian_at(
    robot: &Robot,
    q: &[f64],
    link: usize,
    point: &Vector3<f64>,
    out: &mut Matrix6xX<f64>,
) -> Result<Isometry3<f64>> {
    check_q(robot, q)?;
    check_link(robot, link)?;
    if out.ncols() != robot.dof() {
        return Err(Error::Dimension {
            what: "Jacobian columns (6 x dof)",
            expected: robot.dof(),
            got: out.ncols(),
        });
    }
    Ok(jacobian_unchecked(robot, q, link, point, out, None))
}

/// Walks the chain from the root to `link` with the compositions [`fk_unchecked`] makes, so
/// that each pose is FK's bit for bit. Joint `j`'s axis `z_j` and origin `o_j` in the base
/// frame give its column: `m (z_j x (p - o_j), z_j)` for a revolute joint, `(m z_j, 0)` for a
/// prismatic one (`m` the mimic multiplier, `p` the point in the base frame). `p` is known only
/// at the tip, so the linear rows gather `-m z_j x o_j` on the way and get `w x p` (`w` the
/// column's angular rows) at the end. `poses` (one per link), if given, gets each chain link's
/// pose, for an FK at the same `q` to reuse.
fn jacobian_unchecked(
    robot: &Robot,
    q: &[f64],
    link: usize,
    point: &Vector3<f64>,
    out: &mut Matrix6xX<f64>,
    mut poses: Option<&mut [Isometry3<f64>]>,
) -> Isometry3<f64> {
    out.fill(0.0);
    let kinds = robot.joint_kinds();
    let axes = robot.joint_axes();
    let qi = robot.q_indices();
    let mimics = robot.mimics();
    let mut t = Isometry3::identity();
    for (n, &i) in robot.chain(link).iter().enumerate() {
        let l = local(robot, i, q);
        t = if n == 0 { l } else { t * l };
        if let Some(rec) = poses.as_deref_mut() {
            rec[i] = t;
        }
        let Some(k) = qi[i] else {
            continue;
        };
        let m = mimics[i].0;
        let z = t.rotation * axes[i].into_inner() * m;
        let mut col = out.column_mut(k);
        if kinds[i] == JointKind::Prismatic {
            col[0] += z.x;
            col[1] += z.y;
            col[2] += z.z;
        } else {
            let v = z.cross(&t.translation.vector);
            col[0] -= v.x;
            col[1] -= v.y;
            col[2] -= v.z;
            col[3] += z.x;
            col[4] += z.y;
            col[5] += z.z;
        }
    }
    let p = t * nalgebra::Point3::from(*point);
    for mut col in out.column_iter_mut() {
        let v = Vector3::new(col[3], col[4], col[5]).cross(&p.coords);
        col[0] += v.x;
        col[1] += v.y;
        col[2] += v.z;
    }
    t
}

/// Settings of [`ik`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkConfig {
    /// Iteration cap per attempt (each iteration is one Jacobian evaluation).
    pub max_iterations: usize,
    /// Random restarts after the first attempt from `q0` (uniform within the limits,
    /// `[-pi, pi]` for unbounded joints).
    pub restarts: usize,
    /// Converged when the position error is below this (m)...
    pub position_tolerance: f64,
    /// ... and the angle error below this (rad).
    pub angle_tolerance: f64,
    /// Initial damping lambda (adapted: halved after a step that lowers the error,
    /// multiplied by 10 after one that does not).
    pub damping: f64,
    /// Largest change of one joint in one step (rad or m).
    pub max_step: f64,
    /// Gain of the null-space pull toward mid-range (used only when more than 6 joints move
    /// the link); 0 turns it off.
    pub null_space_gain: f64,
    /// The point of the link frame to bring to the target position (link frame).
    pub point: Vector3<f64>,
    /// Seed of the restarts' random stream.
    pub seed: u64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            max_iterations: 100,
            restarts: 20,
            position_tolerance: 1e-6,
            angle_tolerance: 1e-6,
            damping: 1e-2,
            max_step: 0.5,
            null_space_gain: 0.1,
            point: Vector3::zeros(),
            seed: 0,
        }
    }
}

/// A configuration that reaches the target.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values (within limits; entries off the link's chain keep their `q0` values,
    /// clamped).
    pub q: Vec<f64>,
    /// Distance of the point from the target position (m).
    pub position_error: f64,
    /// Angle of the rotation from the link's orientation to the target's (rad).
    pub angle_error: f64,
    /// Iterations over all attempts.
    pub iterations: usize,
    /// Restarts used (0: the first attempt from `q0` converged).
    pub restarts: usize,
}

fn pose_error(
    target: &Isometry3<f64>,
    pose: &Isometry3<f64>,
    point: &Vector3<f64>,
) -> Vector6<f64> {
    let p = pose * nalgebra::Point3::from(*point);
    let dp = target.translation.vector - p.coords;
    let dr = (target.rotation * pose.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn norms(e: &Vector6<f64>) -> (f64, f64) {
    (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
}

/// Damped-least-squares inverse kinematics: joint values that bring `link`'s frame (or
/// `config.point` in it) to `target` (base frame), starting from `q0` and then from seeded
/// random restarts.
///
/// Each iteration solves `(J J^T + lambda^2 I) y = e`, steps `dq = J^T y` (capped at
/// `max_step` per joint), plus for a redundant chain the projection `(I - J^+ J) z` of a pull
/// `z` toward mid-range, clamps to the limits and keeps the step only if the error
/// `|e_p|^2 + |e_R|^2` falls (Levenberg-Marquardt damping). Only joints on the link's chain
/// move. For many targets in a row (a path), [`IkSolver`] gives the same answers faster.
///
/// Errors: [`Error::Dimension`] / [`Error::UnknownName`] for bad arguments,
/// [`Error::IkNotConverged`] (with the best errors reached) when no attempt converges.
pub fn ik(
    robot: &Robot,
    link: usize,
    target: &Isometry3<f64>,
    q0: &[f64],
    config: &IkConfig,
) -> Result<IkSolution> {
    IkSolver::new(robot, link, config.clone())?.solve(target, q0)
}

/// [`ik`] for one link and configuration, reused across calls: its buffers are kept, and a
/// call that starts where the last one ended (the usual case along a path) starts from the
/// Jacobian it ended with rather than computing it again. Every answer is bit for bit the
/// one [`ik`] gives.
///
/// ```
/// use skillplan_sim::arm::{IkConfig, IkSolver, Robot, fk_link, ik, ur5_urdf_path};
///
/// let robot = Robot::from_urdf_file(ur5_urdf_path(), None).unwrap();
/// let tool = robot.link("tool0").unwrap();
/// let config = IkConfig { restarts: 0, ..IkConfig::default() };
/// let mut solver = IkSolver::new(&robot, tool, config.clone()).unwrap();
/// let mut q = robot.q_mid();
/// for k in 0..5 {
///     // A path: the first joint turned a little further each time.
///     let mut along = robot.q_mid();
///     along[0] += 0.02 * k as f64;
///     let target = fk_link(&robot, &along, tool).unwrap();
///     let sol = solver.solve(&target, &q).unwrap();
///     assert_eq!(sol, ik(&robot, tool, &target, &q, &config).unwrap());
///     q = sol.q;
/// }
/// ```
#[derive(Debug, Clone)]
pub struct IkSolver<'r> {
    robot: &'r Robot,
    link: usize,
    config: IkConfig,
    mask: Vec<bool>,
    chain_dof: usize,
    /// Whether each link is on the chain from the root to `link`.
    chain_links: Vec<bool>,
    limits: Vec<super::model::JointLimits>,
    mid: Vec<f64>,
    ws: Workspace,
    /// Where the last call ended (its joint values and, once there was one, its pose);
    /// `ws.j` is the Jacobian there.
    last_q: Vec<f64>,
    last_pose: Option<Isometry3<f64>>,
}

impl<'r> IkSolver<'r> {
    /// A solver of `link`'s IK on `robot` with `config`.
    ///
    /// Errors: [`Error::UnknownName`] for a link index out of range.
    pub fn new(robot: &'r Robot, link: usize, config: IkConfig) -> Result<Self> {
        check_link(robot, link)?;
        let n = robot.dof();
        let mask = robot.chain_mask(link);
        let chain_dof = mask.iter().filter(|&&m| m).count();
        Ok(Self {
            robot,
            link,
            config,
            mask,
            chain_dof,
            limits: robot.q_limits().collect(),
            mid: robot.q_mid(),
            chain_links: robot.chain_links(link),
            ws: Workspace {
                j: Matrix6xX::zeros(n),
                j_trial: Matrix6xX::zeros(n),
                poses: vec![Isometry3::identity(); robot.num_links()],
                poses_trial: vec![Isometry3::identity(); robot.num_links()],
                dq: vec![0.0; n],
                q_trial: vec![0.0; n],
                z: vec![0.0; n],
                free: vec![false; n],
            },
            last_q: vec![0.0; n],
            last_pose: None,
        })
    }

    /// [`ik`] of `target` from `q0`.
    ///
    /// Errors: [`Error::Dimension`] for a bad `q0`, [`Error::IkNotConverged`] as [`ik`].
    pub fn solve(&mut self, target: &Isometry3<f64>, q0: &[f64]) -> Result<IkSolution> {
        let robot = self.robot;
        check_q(robot, q0)?;
        let n = robot.dof();
        let config = &self.config;
        let limits = &self.limits;
        let clamp = |q: &mut [f64]| {
            for (v, l) in q.iter_mut().zip(limits) {
                *v = v.clamp(l.lower, l.upper);
            }
        };
        let mut total = 0;
        let mut best = (f64::INFINITY, f64::INFINITY);
        let mut q = q0.to_vec();
        clamp(&mut q);
        for attempt in 0..=config.restarts {
            if attempt > 0 {
                let mut rng =
                    skillplan_core::rng::stream(config.seed, IK_STREAM, attempt as u64, 0);
                for k in 0..n {
                    q[k] = q0[k];
                    if self.mask[k] {
                        let l = limits[k];
                        let (lo, hi) = if l.is_bounded() {
                            (l.lower, l.upper)
                        } else {
                            (-std::f64::consts::PI, std::f64::consts::PI)
                        };
                        q[k] = lo + (hi - lo) * rng.random::<f64>();
                    }
                }
                clamp(&mut q);
            }
            // The Jacobian reads only the chain's entries of q: where they are the last
            // call's end, bit for bit, so is its Jacobian (kept in `ws.j`).
            let known = self.last_pose.filter(|_| {
                (0..n).all(|k| !self.mask[k] || self.last_q[k].to_bits() == q[k].to_bits())
            });
            let pose = match known {
                Some(p) => p,
                None => jacobian_unchecked(
                    robot,
                    &q,
                    self.link,
                    &config.point,
                    &mut self.ws.j,
                    Some(&mut self.ws.poses),
                ),
            };
            let (ok, iters, err, pose) = attempt_ik(
                robot,
                self.link,
                target,
                &mut q,
                pose,
                config,
                &self.mask,
                self.chain_dof,
                limits,
                &self.mid,
                &mut self.ws,
            );
            self.last_q.copy_from_slice(&q);
            self.last_pose = Some(pose);
            total += iters;
            let (pe, ae) = norms(&err);
            if pe * pe + ae * ae < best.0 * best.0 + best.1 * best.1 {
                best = (pe, ae);
            }
            if ok {
                return Ok(IkSolution {
                    q,
                    position_error: pe,
                    angle_error: ae,
                    iterations: total,
                    restarts: attempt,
                });
            }
        }
        Err(Error::IkNotConverged {
            link: robot.link_name(self.link).to_string(),
            iterations: total,
            restarts: config.restarts,
            position_error: best.0,
            angle_error: best.1,
        })
    }

    /// [`fk_unchecked`] at `q` (every link's pose into `out`), bit for bit, reusing the
    /// chain's poses where the last [`IkSolver::solve`] ended when `q` has its joint values
    /// on the chain (a rollout's FK of the configuration it just solved for then forms only
    /// the links off the chain, such as a gripper's fingers).
    ///
    /// Panics if `q` or `out` do not fit the robot.
    pub fn fk_from_last(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        let robot = self.robot;
        let parents = robot.parents();
        assert!(q.len() == robot.dof() && out.len() == parents.len());
        let known = self.last_pose.is_some()
            && (0..q.len()).all(|k| !self.mask[k] || q[k].to_bits() == self.last_q[k].to_bits());
        for i in 0..parents.len() {
            out[i] = if known && self.chain_links[i] {
                self.ws.poses[i]
            } else {
                let l = local(robot, i, q);
                match parents[i] {
                    Some(p) => out[p] * l,
                    None => l,
                }
            };
        }
    }
}

#[derive(Debug, Clone)]
struct Workspace {
    j: Matrix6xX<f64>,
    j_trial: Matrix6xX<f64>,
    /// The chain links' poses where `j` and `j_trial` were formed.
    poses: Vec<Isometry3<f64>>,
    poses_trial: Vec<Isometry3<f64>>,
    dq: Vec<f64>,
    q_trial: Vec<f64>,
    z: Vec<f64>,
    free: Vec<bool>,
}

/// One damped-least-squares descent from `q` (updated in place), whose pose is `pose` and
/// Jacobian `ws.j`. Returns (converged, iterations, final error, final pose); `ws.j` is then
/// the Jacobian at the final `q`.
fn attempt_ik(
    robot: &Robot,
    link: usize,
    target: &Isometry3<f64>,
    q: &mut [f64],
    mut pose: Isometry3<f64>,
    config: &IkConfig,
    mask: &[bool],
    chain_dof: usize,
    limits: &[super::model::JointLimits],
    mid: &[f64],
    ws: &mut Workspace,
) -> (bool, usize, Vector6<f64>, Isometry3<f64>) {
    let n = q.len();
    let point = &config.point;
    let mut e = pose_error(target, &pose, point);
    let mut cost = e.norm_squared();
    let mut lambda = config.damping;
    let mut use_null = true;
    let converged = |e: &Vector6<f64>| {
        let (pe, ae) = norms(e);
        pe < config.position_tolerance && ae < config.angle_tolerance
    };
    for it in 0..config.max_iterations {
        if converged(&e) {
            return (true, it, e, pose);
        }
        // Joints at a limit that the step would push further out are dropped (active set),
        // and the step recomputed without them.
        ws.free.copy_from_slice(mask);
        let null = use_null && chain_dof > 6 && config.null_space_gain > 0.0;
        for _pass in 0..4 {
            let column = |k: usize| -> Vector6<f64> { ws.j.fixed_view::<6, 1>(0, k).into_owned() };
            let mut jjt = Matrix6::<f64>::zeros();
            for k in (0..n).filter(|&k| ws.free[k]) {
                let c = column(k);
                jjt += c * c.transpose();
            }
            for d in 0..6 {
                jjt[(d, d)] += lambda * lambda;
            }
            let Some(chol) = jjt.cholesky() else {
                ws.dq.fill(0.0);
                break;
            };
            // The step's right-hand side e and, for a redundant chain, J z with z toward
            // mid-range (scaled by the range), solved together: dq = J^T y plus the
            // projection z - J^T (J J^T + l^2)^-1 J z.
            let mut jz = Vector6::zeros();
            if null {
                for k in 0..n {
                    let l = limits[k];
                    ws.z[k] = 0.0;
                    if ws.free[k] && l.is_bounded() && l.upper > l.lower {
                        ws.z[k] = config.null_space_gain * (mid[k] - q[k]) / (l.upper - l.lower);
                        jz += column(k) * ws.z[k];
                    }
                }
            }
            let mut rhs = Matrix6x2::from_columns(&[e, jz]);
            chol.solve_mut(&mut rhs);
            let (y, yz) = (rhs.column(0), rhs.column(1));
            for k in 0..n {
                ws.dq[k] = if ws.free[k] {
                    let c = column(k);
                    let d = c.dot(&y);
                    if null { d + (ws.z[k] - c.dot(&yz)) } else { d }
                } else {
                    0.0
                };
            }
            let mut changed = false;
            for k in 0..n {
                let l = limits[k];
                if ws.free[k]
                    && ((q[k] <= l.lower && ws.dq[k] < 0.0) || (q[k] >= l.upper && ws.dq[k] > 0.0))
                {
                    ws.free[k] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let big = ws.dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let s = if big > config.max_step {
            config.max_step / big
        } else {
            1.0
        };
        for k in 0..n {
            let l = limits[k];
            ws.q_trial[k] = (q[k] + s * ws.dq[k]).clamp(l.lower, l.upper);
        }
        let pose_t = jacobian_unchecked(
            robot,
            &ws.q_trial,
            link,
            point,
            &mut ws.j_trial,
            Some(&mut ws.poses_trial),
        );
        let e_t = pose_error(target, &pose_t, point);
        let cost_t = e_t.norm_squared();
        if cost_t < cost {
            q.copy_from_slice(&ws.q_trial);
            std::mem::swap(&mut ws.j, &mut ws.j_trial);
            std::mem::swap(&mut ws.poses, &mut ws.poses_trial);
            e = e_t;
            pose = pose_t;
            cost = cost_t;
            lambda = (lambda * 0.5).max(1e-9);
            use_null = true;
        } else {
            // Retry with more damping and without the null-space pull.
            lambda *= 10.0;
            use_null = false;
            if lambda > 1e6 {
                return (false, it + 1, e, pose);
            }
        }
    }
    (converged(&e), config.max_iterations, e, pose)
}

/// Pose of `link` for each row of `qs` (row-major, `n x dof`), computed in parallel with
/// rayon; row `i` of the result is exactly [`fk_link`] of row `i`, whatever the thread count.
///
/// Errors: [`Error::Dimension`] when `qs.len()` is not a multiple of `robot.dof()`;
/// [`Error::UnknownName`] for a link index out of range.
pub fn fk_batch(robot: &Robot, qs: &[f64], link: usize) -> Result<Vec<Isometry3<f64>>> {
    check_link(robot, link)?;
    let d = robot.dof();
    if d == 0 {
        return Err(Error::Dimension {
            what: "robot degrees of freedom for a batch",
            expected: 1,
            got: 0,
        });
    }
    if qs.len() % d != 0 {
        return Err(Error::Dimension {
            what: "batch length (a multiple of dof)",
            expected: (qs.len() / d + 1) * d,
            got: qs.len(),
        });
    }
    Ok(qs
        .par_chunks_exact(d)
        .map(|q| fk_link_unchecked(robot, q, link))
        .collect())
}
