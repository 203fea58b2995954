//! Demonstrations as data: what a recording holds per step, and its segments.

use nalgebra::Isometry3;

use super::{TaskModel, View};
use crate::arm::execute::Gripper;
use crate::arm::skills::Demonstration;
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
    /// A scripted demonstration ([`crate::arm::skills::demonstrate`]) as a recording of
    /// `model`'s task: object 0 held while the demonstration says so (its pose in the end
    /// frame taken from the step), objects 0 and 1 mated while it says so.
    pub fn from_demonstration(model: &TaskModel, d: &Demonstration) -> Result<Recording> {
        if d.steps.is_empty() {
            return Err(Error::Invalid {
                field: "demonstration",
                reason: "no steps".into(),
            });
        }
        let n_objects = model.objects().len();
        if d.steps[0].objects.len() != n_objects {
            return Err(Error::Invalid {
                field: "demonstration",
                reason: format!(
                    "{} objects per step, the task has {n_objects}",
                    d.steps[0].objects.len()
                ),
            });
        }
        let g = model.gripper_q();
        Ok(Recording {
            time: d.steps.iter().map(|s| s.time).collect(),
            q: d.steps.iter().map(|s| s.q.clone()).collect(),
            gripper: d.steps.iter().map(|s| s.gripper).collect(),
            ee: d.steps.iter().map(|s| s.ee).collect(),
            objects: d.steps.iter().map(|s| s.objects.clone()).collect(),
            held: d
                .steps
                .iter()
                .map(|s| {
                    s.predicates
                        .grasped
                        .then(|| (0, s.ee.inverse() * s.objects[0]))
                })
                .collect(),
            mates: d
                .steps
                .iter()
                .map(|s| {
                    if s.predicates.mated {
                        vec![(0, 1)]
                    } else {
                        Vec::new()
                    }
                })
                .collect(),
            labels: None,
            jaw: d
                .steps
                .iter()
                .map(|s| g.iter().map(|&k| s.q[k]).collect())
                .collect(),
        })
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
