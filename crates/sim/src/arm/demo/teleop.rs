//! The scripted teleoperator: noisy minimum-jerk moves of the grasp frame, tracked by IK,
//! through the task's script.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use skillplan_core::rng;

use super::geometry::{mated_link_pose, nearest_grasp};
use super::replica::{Replica, WorldState};
use super::script::{DEMO_DT, DemoConfig, DemoStep, run_in_physics};
use super::task::Task;
use super::workcell::{SANDER_BODY, VISE_SIZE, Workcell};
use crate::arm::execute::Gripper;
use crate::arm::kinematics::{IkConfig, fk_unchecked, ik};
use crate::arm::model::Robot;
use crate::arm::world::TaskModel;
use crate::error::Error;

/// The teleoperator's hand, the world as it believes it and the steps so far.
pub(super) struct Teleop<'a> {
    task: Task,
    cell: &'a Workcell,
    model: &'a TaskModel,
    robot: &'a Robot,
    grasp_link: usize,
    replica: Replica,
    cfg: &'a DemoConfig,
    rng: rng::StreamRng,
    q: Vec<f64>,
    pose: Isometry3<f64>,
    /// The replica's world.
    pub(super) state: WorldState,
    cmd: Gripper,
    /// The recorded steps.
    pub(super) steps: Vec<DemoStep>,
    poses: Vec<Isometry3<f64>>,
    ik: IkConfig,
}

/// A failed attempt (redrawn).
#[derive(Debug)]
pub(super) struct Retry(pub(super) String);

impl<'a> Teleop<'a> {
    /// The teleoperator at a random start pose above the table, roughly top down (IK from
    /// the task's seed, with restarts only if that fails), the gripper open, the objects of
    /// `cell` where they rest; the first step recorded.
    pub(super) fn start(
        task: Task,
        model: &'a TaskModel,
        cell: &'a Workcell,
        mut r: rng::StreamRng,
        cfg: &'a DemoConfig,
    ) -> std::result::Result<Teleop<'a>, Retry> {
        let err = |e: Error| Retry(e.to_string());
        let robot = model.robot();
        let grasp_link = model.end_frame();
        let replica = Replica::new(task, model).map_err(err)?;
        let start = random_start_pose(task, &mut r);
        let ik_start = IkConfig {
            restarts: 30,
            seed: r.random(),
            ..IkConfig::default()
        };
        // From the seed first (an elbow-up, wrist-down arm), restarts only if that fails.
        let q0 = ik(
            robot,
            grasp_link,
            &start,
            &task.ik_seed(),
            &IkConfig {
                restarts: 0,
                null_space_gain: 0.0,
                ..ik_start.clone()
            },
        )
        .or_else(|_| ik(robot, grasp_link, &start, &task.ik_seed(), &ik_start))
        .map_err(err)?
        .q;
        let mut state = WorldState {
            objects: cell.objects.iter().map(|o| o.pose).collect(),
            grasp: None,
            mated: false,
            jaw: replica.jaw_open(),
        };
        let mut q = q0;
        q[replica.jaw_index()] = state.jaw;
        let mut poses = vec![Isometry3::identity(); robot.num_links()];
        fk_unchecked(robot, &q, &mut poses);
        state.jaw = replica.jaw_open();
        let mut t = Teleop {
            task,
            cell,
            model,
            robot,
            grasp_link,
            replica,
            cfg,
            rng: r,
            pose: poses[grasp_link],
            q,
            state,
            cmd: Gripper::Open,
            steps: Vec::new(),
            poses,
            ik: IkConfig {
                restarts: 0,
                max_iterations: 100,
                position_tolerance: 2e-5,
                angle_tolerance: 2e-4,
                null_space_gain: 0.0,
                ..IkConfig::default()
            },
        };
        t.record();
        Ok(t)
    }

    fn record(&mut self) {
        self.steps.push(DemoStep {
            time: self.steps.len() as f64 * DEMO_DT,
            q: self.q.clone(),
            ee: self.pose,
            gripper: self.cmd,
            objects: self.state.objects.clone(),
            held: self.state.grasp.is_some(),
            mated: self.state.mated,
        });
    }

    /// Tracks `target` by IK from the current configuration and steps the replica.
    fn go(&mut self, target: &Isometry3<f64>) -> std::result::Result<(), Retry> {
        let sol = ik(self.robot, self.grasp_link, target, &self.q, &self.ik)
            .map_err(|e| Retry(format!("ik: {e}")))?;
        let mut q = sol.q;
        q[self.replica.jaw_index()] = self.state.jaw;
        let limits: Vec<_> = self.robot.q_limits().collect();
        for (k, l) in limits.iter().enumerate() {
            if k != self.replica.jaw_index()
                && (q[k] - self.q[k]).abs() > l.velocity * DEMO_DT * 1.5
            {
                return Err(Retry(format!("joint {k} too fast")));
            }
        }
        self.q = q;
        fk_unchecked(self.robot, &self.q, &mut self.poses);
        self.pose = self.poses[self.grasp_link];
        self.replica
            .step(&mut self.state, self.cmd, &self.pose, DEMO_DT);
        self.q[self.replica.jaw_index()] = self.state.jaw;
        self.record();
        Ok(())
    }

    /// Looks at the world: runs the trajectory so far in rapier and takes the poses of the
    /// objects not held from it (a person sees where things are).
    fn observe(&mut self) -> std::result::Result<(), Retry> {
        let report =
            run_in_physics(self.model, self.cell, &self.steps).map_err(|e| Retry(e.to_string()))?;
        for (i, p) in report.final_poses.iter().enumerate() {
            if !(i == 0 && self.state.grasp.is_some()) {
                self.state.objects[i] = *p;
            }
        }
        Ok(())
    }

    fn hold_r(&mut self, cmd: Gripper, lo: f64, hi: f64) -> std::result::Result<(), Retry> {
        let seconds = self.rng.random_range(lo..hi);
        self.hold(cmd, seconds)
    }

    fn hold(&mut self, cmd: Gripper, seconds: f64) -> std::result::Result<(), Retry> {
        self.cmd = cmd;
        let target = self.pose;
        for _ in 0..(seconds / DEMO_DT).round() as usize {
            self.go(&target)?;
        }
        Ok(())
    }

    /// A noisy minimum-jerk move to `target` over about `seconds`, noise scaled by `noise`
    /// (1 = the configured amplitude), maybe with a hesitation.
    fn move_to(
        &mut self,
        target: Isometry3<f64>,
        seconds: f64,
        noise: f64,
    ) -> std::result::Result<(), Retry> {
        let speed = self.rng.random_range(0.75..1.35);
        let n = ((seconds * speed) / DEMO_DT).round().max(2.0) as usize;
        let hesitate = if self.rng.random::<f64>() < self.cfg.hesitation {
            Some((
                self.rng.random_range(0.25..0.7),
                (self.rng.random_range(0.1..0.35) / DEMO_DT) as usize,
            ))
        } else {
            None
        };
        let mut waves = [[0.0; 3]; 6];
        for w in &mut waves {
            *w = [
                self.rng.random_range(0.4..1.4),
                self.rng.random_range(0.0..2.0 * PI),
                self.rng.random_range(0.5..1.0),
            ];
        }
        let from = self.pose;
        let mut t = 0.0;
        let mut i = 0usize;
        let mut paused = 0usize;
        while i < n {
            let tau = i as f64 / n as f64;
            if let Some((at, len)) = hesitate {
                if tau >= at && paused < len {
                    paused += 1;
                    t += DEMO_DT;
                    let p = self.noisy(&from, &target, tau, t, &waves, noise);
                    self.go(&p)?;
                    continue;
                }
            }
            i += 1;
            t += DEMO_DT;
            let tau = i as f64 / n as f64;
            let p = self.noisy(&from, &target, tau, t, &waves, noise);
            self.go(&p)?;
        }
        self.pose_target_reached(&target)
    }

    fn pose_target_reached(&mut self, target: &Isometry3<f64>) -> std::result::Result<(), Retry> {
        let e = (self.pose.translation.vector - target.translation.vector).norm();
        if e > 1e-3 {
            return Err(Retry(format!("missed a target by {e}")));
        }
        Ok(())
    }

    fn noisy(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        tau: f64,
        t: f64,
        waves: &[[f64; 3]; 6],
        noise: f64,
    ) -> Isometry3<f64> {
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let base = from.lerp_slerp(to, s);
        // Noise fades toward the target (and is absent at the very start).
        let fade = (1.0 - s) * (4.0 * tau).min(1.0);
        let w = |k: usize| waves[k][2] * (2.0 * PI * waves[k][0] * t + waves[k][1]).sin();
        let dp = Vector3::new(w(0), w(1), w(2)) * (self.cfg.noise * noise * fade);
        let dr = Vector3::new(w(3), w(4), w(5)) * (self.cfg.angle_noise * noise * fade);
        Isometry3::from_parts(
            Translation3::from(base.translation.vector + dp),
            UnitQuaternion::from_scaled_axis(dr) * base.rotation,
        )
    }
}

/// A random start pose of the grasp frame: above the table, roughly top down.
fn random_start_pose(task: Task, r: &mut rng::StreamRng) -> Isometry3<f64> {
    let start_p = match task {
        Task::Assembly => Vector3::new(
            r.random_range(0.25..0.45),
            r.random_range(-0.25..0.25),
            r.random_range(0.30..0.42),
        ),
        Task::Workshop => Vector3::new(
            r.random_range(0.30..0.50),
            r.random_range(-0.2..0.2),
            r.random_range(0.30..0.42),
        ),
    };
    let tilt = Vector3::new(r.random_range(-0.2..0.2), r.random_range(-0.2..0.2), 0.0);
    let td = top_down(start_p, r.random_range(-1.0..1.0));
    Isometry3::from_parts(
        td.translation,
        UnitQuaternion::from_scaled_axis(tilt) * td.rotation,
    )
}

fn top_down(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI),
    )
}

/// The scripted task (module doc).
pub(super) fn script(t: &mut Teleop<'_>) -> std::result::Result<(), Retry> {
    let obj = t.state.objects[0];
    let grasp = nearest_grasp(t.task, &obj, &t.pose);
    // APPROACH: maybe via a side point, to a pre-grasp above the object.
    let h = t.rng.random_range(0.08..0.15);
    let jitter = Vector3::new(
        t.rng.random_range(-0.006..0.006),
        t.rng.random_range(-0.006..0.006),
        0.0,
    );
    let pre = Isometry3::from_parts(
        Translation3::from(grasp.translation.vector + Vector3::new(0.0, 0.0, h) + jitter),
        grasp.rotation,
    );
    t.hold_r(Gripper::Open, 0.05, 0.3)?;
    if t.rng.random::<f64>() < 0.6 {
        let mid = t.pose.lerp_slerp(&pre, 0.5);
        let side = Vector3::new(
            t.rng.random_range(-0.1..0.1),
            t.rng.random_range(-0.1..0.1),
            t.rng.random_range(0.0..0.08),
        );
        let via = Isometry3::from_parts(
            Translation3::from(mid.translation.vector + side),
            mid.rotation,
        );
        let d = (via.translation.vector - t.pose.translation.vector).norm();
        t.move_to(via, 0.5 + 2.0 * d, 1.0)?;
    }
    let d = (pre.translation.vector - t.pose.translation.vector).norm();
    t.move_to(pre, 0.6 + 2.5 * d, 1.0)?;
    t.hold_r(Gripper::Open, 0.1, 0.4)?;
    // GRASP: look again, down, close, hold.
    t.observe()?;
    let grasp = nearest_grasp(t.task, &t.state.objects[0], &t.pose);
    let down = 0.8 + 3.0 * h;
    t.move_to(grasp, down, 0.3)?;
    t.hold_r(Gripper::Open, 0.05, 0.2)?;
    t.hold_r(Gripper::Close, 0.45, 0.7)?;
    if t.state.grasp.is_none() {
        return Err(Retry("no grasp".into()));
    }
    match t.task {
        Task::Assembly => script_assembly(t),
        Task::Workshop => script_workshop(t),
    }
}

fn script_assembly(t: &mut Teleop<'_>) -> std::result::Result<(), Retry> {
    let link = t.state.objects[0];
    let node = t.state.objects[1];
    let rel = t.pose.inverse() * link; // link in the grasp frame
    // The node face toward the link, and the link level on it with the end that needs the
    // least turn.
    let (mated, n) = mated_link_pose(&link, &node);
    let shift = |l: &Isometry3<f64>, out: f64, up: f64| {
        Isometry3::from_parts(
            Translation3::from(l.translation.vector + n * out + Vector3::new(0.0, 0.0, up)),
            l.rotation,
        )
    };
    // ALIGN: lift, then over to the face, lined up.
    let lift = t.rng.random_range(0.06..0.11);
    let lifted = shift(&t.pose, 0.0, lift);
    t.move_to(lifted, 0.6 + 3.0 * lift, 0.4)?;
    let align_out = t.rng.random_range(0.05..0.08);
    let align = shift(&mated, align_out, t.rng.random_range(0.02..0.035)) * rel.inverse();
    let d = (align.translation.vector - t.pose.translation.vector).norm();
    t.move_to(align, 0.8 + 2.5 * d, 1.0)?;
    t.hold_r(Gripper::Close, 0.1, 0.4)?;
    // PLACE: slide onto the face (1 mm past it), hold.
    let place = shift(&mated, -0.001, 0.001) * rel.inverse();
    let secs = t.rng.random_range(0.8..1.2);
    t.move_to(place, secs, 0.15)?;
    t.hold_r(Gripper::Close, 0.15, 0.3)?;
    if !t.state.mated {
        return Err(Retry("no mate".into()));
    }
    // RELEASE: open and wait for the jaw.
    t.hold_r(Gripper::Open, 0.40, 0.55)?;
    // DISENGAGE: up and back.
    let up = t.rng.random_range(0.10..0.15);
    let away = Isometry3::from_parts(
        Translation3::from(t.pose.translation.vector + Vector3::new(0.0, 0.0, up)),
        t.pose.rotation,
    );
    t.move_to(away, 0.7 + 3.0 * up, 0.5)?;
    t.hold_r(Gripper::Open, 0.1, 0.3)?;
    Ok(())
}

fn script_workshop(t: &mut Teleop<'_>) -> std::result::Result<(), Retry> {
    let vise = t.state.objects[1];
    let sander = t.state.objects[0];
    let rel = t.pose.inverse() * sander;
    let lift = t.rng.random_range(0.20..0.26);
    let lifted = Isometry3::from_parts(
        Translation3::from(t.pose.translation.vector + Vector3::new(0.0, 0.0, lift)),
        t.pose.rotation,
    );
    t.move_to(lifted, 0.8 + 3.0 * lift, 0.4)?;
    // Over the vise: the sander's bottom 4-8 cm above the vise's top.
    let top = vise.translation.z + 0.5 * VISE_SIZE[2];
    let z = top + 0.5 * SANDER_BODY[2] + t.rng.random_range(0.04..0.08);
    let xy = vise.translation.vector.xy()
        + nalgebra::Vector2::new(
            t.rng.random_range(-0.015..0.015),
            t.rng.random_range(-0.015..0.015),
        );
    let target_sander = Isometry3::from_parts(Translation3::new(xy.x, xy.y, z), sander.rotation);
    let target = target_sander * rel.inverse();
    let d = (target.translation.vector - t.pose.translation.vector).norm();
    t.move_to(target, 0.8 + 2.5 * d, 1.0)?;
    t.hold_r(Gripper::Close, 0.2, 0.4)?;
    Ok(())
}
