//! The two shipped tasks the demonstrator scripts.

use crate::arm::model::Robot;
use crate::arm::spec::TaskSpec;
use crate::arm::world::TaskModel;
use crate::error::{Error, Result};

use super::workcell::Workcell;

/// The tasks the demonstrator knows (their specs: `assets/tasks/<name>.toml`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Task {
    /// Link onto node, on the WAM.
    Assembly,
    /// Sander over the vise, on the UR5.
    Workshop,
}

impl Task {
    /// Both.
    pub const ALL: [Task; 2] = [Task::Assembly, Task::Workshop];

    /// Its name (`assembly`, `workshop`): its spec's `task.name`.
    pub fn name(self) -> &'static str {
        match self {
            Task::Assembly => "assembly",
            Task::Workshop => "workshop",
        }
    }

    /// The task of that name ([`Task::name`]). Errors: a task the demonstrator does not
    /// know (a user's task needs the user's own recordings).
    pub fn from_name(name: &str) -> Result<Task> {
        Task::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| Error::Invalid {
                field: "task",
                reason: format!(
                    "the scripted demonstrator knows the tasks assembly and workshop, not \
                     {name:?}; record demonstrations of your own task instead"
                ),
            })
    }

    /// Its spec, compiled.
    pub fn model(self) -> Result<TaskModel> {
        TaskModel::new(TaskSpec::builtin(self.name())?)
    }

    /// Names of object 0 and object 1 (the spec's order).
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
}
