//! The built-in tasks, their skills and the predicates of a step.

use skillplan_core::segment::{Rule, Segmenter};

use crate::arm::execute::Gripper;
use crate::arm::model::Robot;
use crate::arm::scene::Workcell;
use crate::error::Result;

/// The two tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Task {
    /// Link onto node, on the WAM.
    Assembly,
    /// Sander over the vise, on the UR5.
    Workshop,
}

/// The skills of both tasks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ArmSkill {
    /// To a pre-grasp pose above object 0.
    Approach,
    /// Down to the grasp pose and close.
    Grasp,
    /// Lift the link and line its end up with a node face.
    Align,
    /// Push the link's end onto the face (mate).
    Place,
    /// Open the gripper.
    Release,
    /// Retreat from the mated link.
    Disengage,
    /// Lift the sander and hold it above the vise.
    Lift,
}

impl ArmSkill {
    /// Every skill.
    pub const ALL: [ArmSkill; 7] = [
        ArmSkill::Approach,
        ArmSkill::Grasp,
        ArmSkill::Align,
        ArmSkill::Place,
        ArmSkill::Release,
        ArmSkill::Disengage,
        ArmSkill::Lift,
    ];

    /// The name in skill libraries.
    pub fn name(self) -> &'static str {
        match self {
            ArmSkill::Approach => "APPROACH",
            ArmSkill::Grasp => "GRASP",
            ArmSkill::Align => "ALIGN",
            ArmSkill::Place => "PLACE",
            ArmSkill::Release => "RELEASE",
            ArmSkill::Disengage => "DISENGAGE",
            ArmSkill::Lift => "LIFT",
        }
    }

    /// The skill named `s`.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == s)
    }

    /// Which object's frame the features are in: 0 (the skill's object) or 1 (the target).
    pub fn frame_object(self) -> usize {
        match self {
            ArmSkill::Align | ArmSkill::Place | ArmSkill::Lift => 1,
            _ => 0,
        }
    }

    /// The gripper command the skill starts with.
    pub fn start_gripper(self) -> Gripper {
        match self {
            ArmSkill::Approach | ArmSkill::Grasp | ArmSkill::Release | ArmSkill::Disengage => {
                Gripper::Open
            }
            ArmSkill::Align | ArmSkill::Place | ArmSkill::Lift => Gripper::Close,
        }
    }

    /// Feature names (column order) for a task: `time, gripper`, the grasp frame in the
    /// frame object's canonical frame (`<obj>_dx .. <obj>_qw`), `ee_speed`.
    pub fn feature_names(self, task: Task) -> Vec<String> {
        let obj = task.object_names()[self.frame_object()];
        let mut v = vec!["time".to_string(), "gripper".to_string()];
        v.extend(
            ["dx", "dy", "dz", "dist", "qx", "qy", "qz", "qw"]
                .iter()
                .map(|f| format!("{obj}_{f}")),
        );
        v.push("ee_speed".to_string());
        v
    }
}

/// Number of features of every arm skill.
pub const N_FEATURES: usize = 11;

impl Task {
    /// Its name (`assembly`, `workshop`), as the CLI, files and Python use it.
    pub fn name(self) -> &'static str {
        match self {
            Task::Assembly => "assembly",
            Task::Workshop => "workshop",
        }
    }

    /// The task of that name ([`Task::name`]).
    pub fn from_name(name: &str) -> Option<Task> {
        [Task::Assembly, Task::Workshop]
            .into_iter()
            .find(|t| t.name() == name)
    }

    /// The skills in order.
    pub fn skills(self) -> &'static [ArmSkill] {
        match self {
            Task::Assembly => &[
                ArmSkill::Approach,
                ArmSkill::Grasp,
                ArmSkill::Align,
                ArmSkill::Place,
                ArmSkill::Release,
                ArmSkill::Disengage,
            ],
            Task::Workshop => &[ArmSkill::Approach, ArmSkill::Grasp, ArmSkill::Lift],
        }
    }

    /// Names of object 0 and object 1.
    pub fn object_names(self) -> [&'static str; 2] {
        match self {
            Task::Assembly => ["link", "node"],
            Task::Workshop => ["sander", "vise"],
        }
    }

    /// The robot of the task (WAM for assembly, UR5 for the workshop).
    pub fn robot(self) -> Result<Robot> {
        match self {
            Task::Assembly => crate::arm::wam7(),
            Task::Workshop => crate::arm::ur5(),
        }
    }

    /// A random workcell of the task.
    pub fn random_cell(self, seed: u64) -> Result<Workcell> {
        match self {
            Task::Assembly => Workcell::random_assembly(seed),
            Task::Workshop => Workcell::random_workshop(seed),
        }
    }

    /// A joint configuration to seed IK of top-down poses above the table.
    pub fn ik_seed(self) -> Vec<f64> {
        match self {
            Task::Assembly => vec![0.0, 0.7, 0.0, 1.9, 0.0, 0.55, 0.0, 0.05],
            Task::Workshop => vec![0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0425],
        }
    }

    /// The predicate segmenter (module doc).
    pub fn segmenter(self, min_len: usize) -> Result<Segmenter> {
        let rules = match self {
            Task::Assembly => vec![
                Rule::new("DISENGAGE")
                    .when("mated", true)
                    .when("closed", false)
                    .when("jaw_open", true),
                Rule::new("RELEASE")
                    .when("mated", true)
                    .when("closed", false),
                Rule::new("PLACE").when("mated", true),
                Rule::new("PLACE")
                    .when("grasped", true)
                    .when("near_target", true),
                Rule::new("ALIGN")
                    .when("grasped", true)
                    .when("lifted", true),
                Rule::new("GRASP").when("closed", true),
                Rule::new("GRASP").when("near", true),
                Rule::new("APPROACH"),
            ],
            Task::Workshop => vec![
                Rule::new("LIFT").when("grasped", true).when("lifted", true),
                Rule::new("GRASP").when("closed", true),
                Rule::new("GRASP").when("near", true),
                Rule::new("APPROACH"),
            ],
        };
        Ok(Segmenter::new(&PREDICATES, rules, min_len)?)
    }
}

/// Names of the predicates, in [`Predicates::values`] order.
pub const PREDICATES: [&str; 7] = [
    "closed",
    "grasped",
    "mated",
    "near",
    "jaw_open",
    "lifted",
    "near_target",
];

/// Predicates of one step (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Predicates {
    /// Gripper command is close.
    pub closed: bool,
    /// Object 0 is held.
    pub grasped: bool,
    /// A link end is locked to a node face.
    pub mated: bool,
    /// The grasp frame is near object 0's grasp.
    pub near: bool,
    /// The fingers are fully open.
    pub jaw_open: bool,
    /// Object 0 is lifted off the table.
    pub lifted: bool,
    /// The held link's end is near a node face.
    pub near_target: bool,
}

impl Predicates {
    /// In [`PREDICATES`] order.
    pub fn values(&self) -> [bool; 7] {
        [
            self.closed,
            self.grasped,
            self.mated,
            self.near,
            self.jaw_open,
            self.lifted,
            self.near_target,
        ]
    }
}
