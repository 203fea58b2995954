//! A skill's feature map: the spec's feature list compiled to object indices.

use super::{SkillModelSpec, TaskModel, View};
use crate::arm::execute::Gripper;
use crate::arm::spec::{Feature, SkillSpec, TaskSpec};

/// A skill's features in column order.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMap {
    features: Vec<Feature>,
    objects: Vec<Option<usize>>,
    names: Vec<String>,
}

impl FeatureMap {
    pub(super) fn compile(spec: &TaskSpec, skill: &SkillSpec) -> FeatureMap {
        let features: Vec<Feature> = skill
            .features
            .iter()
            .map(|f| Feature::parse(f).expect("checked feature"))
            .collect();
        let objects = features
            .iter()
            .map(|f| f.object().map(|o| spec.object_index(o).expect("checked")))
            .collect();
        let names = features.iter().flat_map(Feature::columns).collect();
        FeatureMap {
            features,
            objects,
            names,
        }
    }

    /// The features.
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// Column names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of columns.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether there are no columns (never, for a checked spec).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    pub(super) fn push(
        &self,
        model: &TaskModel,
        skill: &SkillModelSpec,
        time: f64,
        speed: f64,
        v: &View<'_>,
        out: &mut Vec<f64>,
    ) {
        let sym = model.gripper_symmetry();
        for (f, o) in self.features.iter().zip(&self.objects) {
            match f {
                Feature::Time => out.push(time),
                Feature::Gripper => out.push(match v.gripper {
                    Gripper::Open => 0.0,
                    Gripper::Close => 1.0,
                }),
                Feature::Speed => out.push(speed),
                Feature::EndIn(_) => {
                    let o = o.expect("a pose feature has an object");
                    out.extend(
                        model.objects[o]
                            .frames
                            .pose_features(&v.objects[o], v.ee, sym),
                    );
                }
                Feature::HeldIn(_) => {
                    let o = o.expect("a pose feature has an object");
                    let h = skill.holds.expect("checked: held_in needs holds");
                    let held = model.objects[h]
                        .frames
                        .nearest_grasp(&v.objects[h], v.ee, sym);
                    out.extend(
                        model.objects[o]
                            .frames
                            .pose_features(&v.objects[o], &held, sym),
                    );
                }
            }
        }
    }
}
