//! Demonstrations as data: what a recording holds per step, and its segments.
//!
//! A recording comes from a user's data ([`Recording::from_arrays`]: time, joint values,
//! gripper command and object poses per step; an MCAP log as ROS 2 records it is read into
//! the same arrays by `record::ros`; the scripted demonstrator of [`crate::arm::demo`]
//! goes the same way). The end frame comes from forward kinematics, the
//! gripper joints' values from `q`, and what was not recorded is inferred from the spec
//! (the held object and the mated pairs; the rules are in [`Recording::from_arrays`]).
//! Labels given by the user take precedence over the spec's segmentation.

use nalgebra::Isometry3;

use super::infer::{Grasping, add_mates};
use super::{TaskModel, View};
use crate::arm::execute::Gripper;
use crate::arm::kinematics::fk_unchecked;
use crate::error::{Error, Result};

/// A recorded demonstration of a task: per step the time, the joint values, the gripper
/// command, the end frame and the object poses (in the spec's object order), and what the
/// world did: the held object with its pose in the end frame, and the mated
/// `(male, female)` pairs. Labels given by the user take precedence over segmentation.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// Time of each step (s), increasing.
    pub time: Vec<f64>,
    /// Joint values per step (the robot's `q` order).
    pub q: Vec<Vec<f64>>,
    /// Gripper command per step.
    pub gripper: Vec<Gripper>,
    /// The end frame per step (base frame).
    pub ee: Vec<Isometry3<f64>>,
    /// Object poses per step (base frame).
    pub objects: Vec<Vec<Isometry3<f64>>>,
    /// The held object per step, with its pose in the end frame.
    pub held: Vec<Option<(usize, Isometry3<f64>)>>,
    /// Mated pairs per step.
    pub mates: Vec<Vec<(usize, usize)>>,
    /// A skill name per step, if the user labelled the recording.
    pub labels: Option<Vec<String>>,
    jaw: Vec<Vec<f64>>,
}

impl Recording {
    /// A user's recording of `model`'s task: per step `time` (s, increasing), `q` (the
    /// robot's joint values, `steps x dof` row-major, in [`crate::arm::Robot::q_names`]
    /// order, the gripper joints included), the `gripper` command and the object poses
    /// (`steps x objects` row-major, in the spec's object order, base frame); `labels` (a
    /// skill name per step) if the user labelled it.
    ///
    /// The end frame comes from FK and the jaw from `q`; the rest is inferred from the spec:
    /// an object is held from the step the command is closed and every finger link of
    /// `robot.gripper.fingers` is within `robot.gripper.grasp_tolerance` of one of its
    /// shapes (parry distance; fixed objects are never held) until the command opens, its
    /// pose in the end frame taken at the step it was grasped; a pair is mated from the step
    /// a male mate of one is within its female partner's lock tolerances (`distance`,
    /// `angle`, `twist`) and stays mated.
    ///
    /// Errors ([`Error::Recording`], naming the field and the step): no steps, lengths that
    /// do not match `time` (a `q` whose length is not a multiple of the robot's dof says so),
    /// a value that is not finite, time that does not increase, an object rotation that is
    /// not a unit quaternion (within 1e-6), a label that is not a skill of the task.
    pub fn from_arrays(
        model: &TaskModel,
        time: &[f64],
        q: &[f64],
        gripper: &[Gripper],
        objects: &[Isometry3<f64>],
        labels: Option<Vec<String>>,
    ) -> Result<Recording> {
        check_arrays(model, time, q, gripper, objects)?;
        let robot = model.robot();
        let (n, dof, n_obj) = (time.len(), robot.dof(), model.objects().len());
        let grasping = Grasping::new(model)?;
        let mut links = vec![Isometry3::identity(); robot.num_links()];
        let mut rec = Recording {
            time: time.to_vec(),
            q: Vec::with_capacity(n),
            gripper: gripper.to_vec(),
            ee: Vec::with_capacity(n),
            objects: Vec::with_capacity(n),
            held: Vec::with_capacity(n),
            mates: Vec::with_capacity(n),
            labels: None,
            jaw: Vec::with_capacity(n),
        };
        let mut held: Option<(usize, Isometry3<f64>)> = None;
        let mut mates: Vec<(usize, usize)> = Vec::new();
        for i in 0..n {
            let qi = &q[i * dof..(i + 1) * dof];
            let objs = &objects[i * n_obj..(i + 1) * n_obj];
            fk_unchecked(robot, qi, &mut links);
            let ee = links[model.end_frame()];
            match gripper[i] {
                Gripper::Open => held = None,
                Gripper::Close if held.is_none() => {
                    held = grasping
                        .grasped(&links, objs)
                        .map(|o| (o, ee.inverse() * objs[o]));
                }
                Gripper::Close => {}
            }
            add_mates(model, objs, &mut mates);
            rec.q.push(qi.to_vec());
            rec.ee.push(ee);
            rec.objects.push(objs.to_vec());
            rec.held.push(held);
            rec.mates.push(mates.clone());
            rec.jaw
                .push(model.gripper_q().iter().map(|&k| qi[k]).collect());
        }
        match labels {
            Some(l) => rec.with_labels(model, l),
            None => Ok(rec),
        }
    }

    /// The recording with the user's `labels` (a skill name of `model`'s task per step),
    /// which then take precedence over segmentation. Errors ([`Error::Recording`]): another
    /// length than the recording's, a name that is not one of the task's skills.
    pub fn with_labels(mut self, model: &TaskModel, labels: Vec<String>) -> Result<Recording> {
        if labels.len() != self.len() {
            return Err(bad(
                "labels",
                None,
                format!("{} labels for {} steps", labels.len(), self.len()),
            ));
        }
        for (i, l) in labels.iter().enumerate() {
            if model.skill(l).is_err() {
                return Err(bad(
                    "labels",
                    Some(i),
                    format!(
                        "'{l}' is not a skill of task '{}' ({})",
                        model.spec().name,
                        skill_list(model)
                    ),
                ));
            }
        }
        self.labels = Some(labels);
        Ok(self)
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether it has no steps.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Step `i` as predicates and features see it.
    pub fn view(&self, i: usize) -> View<'_> {
        View {
            ee: &self.ee[i],
            gripper: self.gripper[i],
            jaw: &self.jaw[i],
            objects: &self.objects[i],
            held: self.held[i],
            mates: &self.mates[i],
        }
    }

    /// The end frame's speed at step `i` (m/s): from the step before (0 at the first).
    pub fn speed(&self, i: usize) -> f64 {
        let prev = i.saturating_sub(1);
        let dt = self.time[i] - self.time[prev];
        if dt > 0.0 {
            (self.ee[i].translation.vector - self.ee[prev].translation.vector).norm() / dt
        } else {
            0.0
        }
    }

    /// Labelled runs `(skill, start, end)`: the user's labels if given, else the spec's
    /// segmentation of the predicates; runs shorter than `min_len` steps are dropped.
    pub fn segments(
        &self,
        model: &TaskModel,
        min_len: usize,
    ) -> Result<Vec<(String, usize, usize)>> {
        if let Some(labels) = &self.labels {
            let mut out: Vec<(String, usize, usize)> = Vec::new();
            for (i, l) in labels.iter().enumerate() {
                match out.last_mut() {
                    Some(last) if last.0 == *l => last.2 = i + 1,
                    _ => out.push((l.clone(), i, i + 1)),
                }
            }
            out.retain(|s| s.2 - s.1 >= min_len);
            return Ok(out);
        }
        let mut rows = Vec::with_capacity(self.len() * model.predicate_names().len());
        for i in 0..self.len() {
            rows.extend(model.predicates(&self.view(i)));
        }
        model.segment(&rows, min_len)
    }
}

fn bad(field: &'static str, step: Option<usize>, message: impl Into<String>) -> Error {
    Error::Recording {
        field,
        step,
        message: message.into(),
    }
}

fn skill_list(model: &TaskModel) -> String {
    let names: Vec<&str> = model
        .skills()
        .iter()
        .map(|s| s.spec.name.as_str())
        .collect();
    format!("skills: {}", names.join(", "))
}

/// How far an object rotation's quaternion norm may be from 1.
const UNIT_TOLERANCE: f64 = 1e-6;

/// The checks of [`Recording::from_arrays`] (its doc).
fn check_arrays(
    model: &TaskModel,
    time: &[f64],
    q: &[f64],
    gripper: &[Gripper],
    objects: &[Isometry3<f64>],
) -> Result<()> {
    let robot = model.robot();
    let n = time.len();
    let dof = robot.dof();
    let names: Vec<&str> = robot.q_names().collect();
    let object_names: Vec<&str> = model.objects().iter().map(|o| o.name.as_str()).collect();
    let n_obj = object_names.len();
    if n == 0 {
        return Err(bad("time", None, "no steps"));
    }
    if q.len() != n * dof {
        let message = if dof > 0 && q.len() % dof == 0 {
            format!("{} rows for {n} steps of time", q.len() / dof)
        } else {
            format!(
                "{} values are not rows of robot '{}''s {dof} joints ({})",
                q.len(),
                robot.name(),
                names.join(", ")
            )
        };
        return Err(bad("q", None, message));
    }
    if gripper.len() != n {
        return Err(bad(
            "gripper",
            None,
            format!("{} commands for {n} steps of time", gripper.len()),
        ));
    }
    if objects.len() != n * n_obj {
        return Err(bad(
            "objects",
            None,
            format!(
                "{} poses are not {n} steps x {n_obj} objects ({})",
                objects.len(),
                object_names.join(", ")
            ),
        ));
    }
    for (i, &t) in time.iter().enumerate() {
        if !t.is_finite() {
            return Err(bad("time", Some(i), format!("{t} is not finite")));
        }
        if i > 0 && t <= time[i - 1] {
            return Err(bad(
                "time",
                Some(i),
                format!(
                    "{t} does not increase (step {} is at {})",
                    i - 1,
                    time[i - 1]
                ),
            ));
        }
    }
    for (k, &v) in q.iter().enumerate() {
        if !v.is_finite() {
            return Err(bad(
                "q",
                Some(k / dof),
                format!("joint '{}' is {v}", names[k % dof]),
            ));
        }
    }
    for (k, p) in objects.iter().enumerate() {
        let name = object_names[k % n_obj];
        let t = p.translation.vector;
        let r = p.rotation.coords;
        if t.iter().chain(r.iter()).any(|v| !v.is_finite()) {
            return Err(bad(
                "objects",
                Some(k / n_obj),
                format!(
                    "object '{name}': pose {:?} {:?} is not finite",
                    t.as_slice(),
                    r.as_slice()
                ),
            ));
        }
        let norm = r.norm();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(bad(
                "objects",
                Some(k / n_obj),
                format!("object '{name}': rotation quaternion has length {norm}, not 1"),
            ));
        }
    }
    Ok(())
}
