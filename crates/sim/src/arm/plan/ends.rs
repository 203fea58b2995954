//! The demonstrated end of each skill, and an end state's errors against it.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};

use crate::arm::execute::Gripper;
use crate::arm::skills::{
    ArmSkill, Demonstration, N_FEATURES, Task, push_features, segment, segment_features,
};
use crate::error::Result;

/// The demonstrated end of each skill: the mean over demonstrations of the last step's
/// grasp frame in the skill's (canonical) object frame.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoEnds {
    ends: Vec<(ArmSkill, Vector3<f64>, UnitQuaternion<f64>)>,
}

impl DemoEnds {
    /// From demonstrations, segmented with segments of at least `min_len` steps.
    pub fn from_demos(demos: &[Demonstration], min_len: usize) -> Result<DemoEnds> {
        let mut acc: Vec<(ArmSkill, Vector3<f64>, nalgebra::Vector4<f64>, usize)> = Vec::new();
        for d in demos {
            for seg in segment(d, min_len)? {
                let f = segment_features(d, &seg);
                let last = &f[f.len() - N_FEATURES..];
                let p = Vector3::new(last[2], last[3], last[4]);
                let q = nalgebra::Vector4::new(last[6], last[7], last[8], last[9]);
                match acc.iter_mut().find(|a| a.0 == seg.skill) {
                    Some(a) => {
                        a.1 += p;
                        a.2 += if a.2.dot(&q) < 0.0 { -q } else { q };
                        a.3 += 1;
                    }
                    None => acc.push((seg.skill, p, q, 1)),
                }
            }
        }
        Ok(DemoEnds {
            ends: acc
                .into_iter()
                .map(|(s, p, q, n)| {
                    (
                        s,
                        p / n as f64,
                        UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(q)),
                    )
                })
                .collect(),
        })
    }

    /// The demonstrated end of `skill`: position and rotation from the reference grasp.
    pub fn get(&self, skill: ArmSkill) -> Option<(Vector3<f64>, UnitQuaternion<f64>)> {
        self.ends.iter().find(|e| e.0 == skill).map(|e| (e.1, e.2))
    }

    /// Position (m) and angle (rad) errors of an end state against `skill`'s demonstrated
    /// end, both in the skill's object frame.
    pub fn errors(
        &self,
        task: Task,
        skill: ArmSkill,
        ee: &Isometry3<f64>,
        objects: &[Isometry3<f64>],
    ) -> Option<(f64, f64)> {
        let (p, q) = self.get(skill)?;
        let mut f = Vec::with_capacity(N_FEATURES);
        push_features(task, skill, 0.0, Gripper::Open, ee, 0.0, objects, &mut f);
        let fp = Vector3::new(f[2], f[3], f[4]);
        let fq = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(f[9], f[6], f[7], f[8]));
        Some(((fp - p).norm(), fq.angle_to(&q)))
    }
}
