//! A task spec compiled against its robot: names resolved to indices, shapes and symmetry
//! groups built, predicates and features ready to evaluate on a world state.
//!
//! [`TaskModel::new`] checks the spec ([`TaskSpec::check`]) and compiles it. A world state
//! is seen through a [`View`]: the end frame, the gripper command and the jaw, the object
//! poses, the held object (with its pose in the end frame) and the mated pairs. The same
//! definitions are evaluated on demonstrations, on planner rollouts and on the physics'
//! end state ([`TaskModel::predicates`], [`TaskModel::step_features`]).
//!
//! ```
//! use skillplan_sim::arm::spec::TaskSpec;
//! use skillplan_sim::arm::world::TaskModel;
//! let model = TaskModel::new(TaskSpec::builtin("assembly").unwrap()).unwrap();
//! assert_eq!(model.feature_names("PLACE").unwrap()[2], "node_dx");
//! ```

pub mod config;
mod features;
mod frames;
mod infer;
mod learn;
pub mod plan;
mod predicates;
mod recording;
mod replica;
pub mod run;
mod scene;

use nalgebra::{Isometry3, UnitQuaternion};

pub use config::{HELD_PENETRATION, PlanConfig, SearchStart};
pub use features::FeatureMap;
pub use frames::ObjectFrames;
pub use infer::{JAW_HYSTERESIS, gripper_from_jaw};
pub use learn::{
    LearnConfig, LearnedStarts, START_FLOOR, SkillStart, StartDistribution, Via,
    feature_resolution, learn, learn_starts, segment_features,
};
pub use predicates::{Predicate, mate_within};
pub use recording::Recording;
pub use replica::{Replica, ReplicaState};
pub use scene::{MAX_ATTEMPTS, PLACEMENT_PENETRATION, SCENE_STREAM};

use crate::arm::execute::Gripper;
use crate::arm::model::Robot;
use crate::arm::spec::{Feature, ObjectGeometry, SkillSpec, TaskSpec, rotation_group};
use crate::error::{Error, Result};
use skillplan_core::segment::{PredicateTable, Rule, Segmenter};

/// One step of a world, as predicates and features see it.
#[derive(Clone, Copy, Debug)]
pub struct View<'a> {
    /// The end frame (base frame).
    pub ee: &'a Isometry3<f64>,
    /// The gripper command.
    pub gripper: Gripper,
    /// The gripper joints' values, in the spec's order.
    pub jaw: &'a [f64],
    /// Object poses, in the spec's order.
    pub objects: &'a [Isometry3<f64>],
    /// The held object and its pose in the end frame.
    pub held: Option<(usize, Isometry3<f64>)>,
    /// Mated `(male object, female object)` pairs.
    pub mates: &'a [(usize, usize)],
}

/// A compiled object.
#[derive(Clone, Debug)]
pub struct ObjectModel {
    /// Its name.
    pub name: String,
    /// Shapes, mates, symmetry, extents.
    pub geometry: ObjectGeometry,
    /// Frames under symmetry.
    pub frames: ObjectFrames,
    /// Bolted down.
    pub fixed: bool,
}

/// A compiled skill.
#[derive(Clone, Debug)]
pub struct SkillModelSpec {
    /// The spec.
    pub spec: SkillSpec,
    /// The object that parameterises it.
    pub object: usize,
    /// The object it carries.
    pub holds: Option<usize>,
    /// Its features.
    pub features: FeatureMap,
}

/// A task spec compiled against its robot (module doc).
#[derive(Clone, Debug)]
pub struct TaskModel {
    spec: TaskSpec,
    robot: Robot,
    end_frame: usize,
    gripper_q: Vec<usize>,
    gripper_symmetry: Vec<UnitQuaternion<f64>>,
    objects: Vec<ObjectModel>,
    predicate_names: Vec<String>,
    predicates: Vec<Predicate>,
    skills: Vec<SkillModelSpec>,
}

impl TaskModel {
    /// Checks and compiles `spec`.
    pub fn new(spec: TaskSpec) -> Result<TaskModel> {
        let robot = spec.check()?;
        let end_frame = robot.link_index(&spec.robot.end_frame)?;
        let q_names: Vec<&str> = robot.q_names().collect();
        let gripper_q = spec
            .robot
            .gripper
            .joints
            .iter()
            .map(|j| q_names.iter().position(|n| n == j).expect("checked"))
            .collect();
        let gripper_symmetry =
            rotation_group(&spec.robot.gripper.symmetry).expect("checked symmetry");
        let objects = spec
            .objects
            .iter()
            .map(|o| {
                let geometry = o.geometry(&spec.origin).expect("checked object");
                ObjectModel {
                    name: o.name.clone(),
                    frames: ObjectFrames {
                        symmetry: geometry.symmetry.clone(),
                        grasp: geometry.grasp.unwrap_or_else(Isometry3::identity),
                        choose: o.symmetry.choose,
                    },
                    geometry,
                    fixed: o.fixed,
                }
            })
            .collect();
        let predicate_names: Vec<String> = spec.predicates.keys().cloned().collect();
        let predicates = spec
            .predicates
            .values()
            .map(|p| Predicate::compile(&spec, &predicate_names, p))
            .collect();
        let skills = spec
            .skills
            .iter()
            .map(|s| SkillModelSpec {
                spec: s.clone(),
                object: spec.object_index(&s.object).expect("checked"),
                holds: s
                    .holds
                    .as_ref()
                    .map(|h| spec.object_index(h).expect("checked")),
                features: FeatureMap::compile(&spec, s),
            })
            .collect();
        Ok(TaskModel {
            spec,
            robot,
            end_frame,
            gripper_q,
            gripper_symmetry,
            objects,
            predicate_names,
            predicates,
            skills,
        })
    }

    /// The spec.
    pub fn spec(&self) -> &TaskSpec {
        &self.spec
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// The end frame's link.
    pub fn end_frame(&self) -> usize {
        self.end_frame
    }

    /// The `q` entries the gripper drives.
    pub fn gripper_q(&self) -> &[usize] {
        &self.gripper_q
    }

    /// The gripper's symmetry (end frame rotations), identity first.
    pub fn gripper_symmetry(&self) -> &[UnitQuaternion<f64>] {
        &self.gripper_symmetry
    }

    /// The objects, in scene order.
    pub fn objects(&self) -> &[ObjectModel] {
        &self.objects
    }

    /// Predicate names, in the order of [`TaskModel::predicates`].
    pub fn predicate_names(&self) -> &[String] {
        &self.predicate_names
    }

    /// The compiled skills, as declared.
    pub fn skills(&self) -> &[SkillModelSpec] {
        &self.skills
    }

    /// The skill of that name, or [`Error::Invalid`] listing the skills.
    pub fn skill(&self, name: &str) -> Result<&SkillModelSpec> {
        self.skills
            .iter()
            .find(|s| s.spec.name == name)
            .ok_or_else(|| Error::Invalid {
                field: "skill",
                reason: format!(
                    "task '{}' has no skill '{name}' (skills: {})",
                    self.spec.name,
                    self.skills
                        .iter()
                        .map(|s| s.spec.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })
    }

    /// The feature columns of a skill.
    pub fn feature_names(&self, skill: &str) -> Result<Vec<String>> {
        Ok(self.skill(skill)?.features.names().to_vec())
    }

    /// Every predicate's value at `view`, in [`TaskModel::predicate_names`] order.
    pub fn predicates(&self, view: &View<'_>) -> Vec<bool> {
        let mut cache = vec![None; self.predicates.len()];
        (0..self.predicates.len())
            .map(|i| predicates::eval(self, i, view, &mut cache))
            .collect()
    }

    /// The value of a literal list (all must hold) at `view`.
    pub fn holds(&self, literals: &[String], view: &View<'_>) -> bool {
        let values = self.predicates(view);
        literals.iter().all(|l| {
            let lit = crate::arm::spec::Literal::parse(l);
            let i = self
                .predicate_names
                .iter()
                .position(|n| *n == lit.predicate)
                .expect("checked literal");
            values[i] == lit.value
        })
    }

    /// The features of one step of `skill`: `time` since the skill began, the end frame's
    /// `speed`; appended to `out` in column order.
    pub fn step_features(
        &self,
        skill: &SkillModelSpec,
        time: f64,
        speed: f64,
        view: &View<'_>,
        out: &mut Vec<f64>,
    ) {
        skill.features.push(self, skill, time, speed, view, out);
    }

    /// The segmenter of the spec's rules (first match wins), dropping runs shorter than
    /// `min_len` steps.
    pub fn segmenter(&self, min_len: usize) -> Result<Segmenter> {
        let names: Vec<&str> = self.predicate_names.iter().map(String::as_str).collect();
        let rules = self
            .spec
            .task
            .segmentation
            .iter()
            .map(|r| {
                r.when.iter().fold(Rule::new(r.skill.clone()), |rule, l| {
                    let lit = crate::arm::spec::Literal::parse(l);
                    rule.when(lit.predicate, lit.value)
                })
            })
            .collect();
        Ok(Segmenter::new(&names, rules, min_len)?)
    }

    /// Labelled runs `(skill, start, end)` (end exclusive) of a demonstration whose
    /// predicates per step are the rows of `values` ([`TaskModel::predicates`] order); runs
    /// of one skill that touch (several rules give the same label) are merged.
    pub fn segment(&self, values: &[bool], min_len: usize) -> Result<Vec<(String, usize, usize)>> {
        let table = PredicateTable::from_rows(self.predicate_names.len(), values)?;
        let mut out: Vec<(String, usize, usize)> = Vec::new();
        for s in self.segmenter(min_len)?.segment(&table)? {
            match out.last_mut() {
                Some(last) if last.0 == s.label && last.2 == s.start => last.2 = s.end,
                _ => out.push((s.label, s.start, s.end)),
            }
        }
        Ok(out)
    }

    /// Whether every `Feature` of the skill can be computed without a held object.
    pub fn needs_held(&self, skill: &SkillModelSpec) -> bool {
        skill
            .features
            .features()
            .iter()
            .any(|f| matches!(f, Feature::HeldIn(_)))
    }
}
