//! Task specs ([`skillplan_sim::arm::spec::TaskSpec`]): read from files, from JSON (what the
//! Python layer makes of a dict), or the shipped ones; written back as JSON.

use std::path::PathBuf;

use pyo3::prelude::*;
use skillplan_sim::arm::spec::{Feature, TaskSpec};

use crate::errors::sim_to_py;

/// A checked task spec.
#[pyclass(module = "skillplan._native", name = "NativeTaskSpec", frozen)]
#[derive(Debug)]
pub(crate) struct PyTaskSpec {
    pub(crate) spec: TaskSpec,
}

#[pymethods]
impl PyTaskSpec {
    /// Reads a `.toml` or `.json` task file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        TaskSpec::load(&path)
            .map(|spec| PyTaskSpec { spec })
            .map_err(sim_to_py)
    }

    /// Reads a JSON document; `origin` names it in errors.
    #[staticmethod]
    fn from_json(text: &str, origin: &str) -> PyResult<Self> {
        TaskSpec::from_json_str(text, origin)
            .map(|spec| PyTaskSpec { spec })
            .map_err(sim_to_py)
    }

    /// A shipped task.
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        TaskSpec::builtin(name)
            .map(|spec| PyTaskSpec { spec })
            .map_err(sim_to_py)
    }

    /// The names of the shipped tasks.
    #[staticmethod]
    fn builtin_names() -> Vec<&'static str> {
        TaskSpec::builtin_names().collect()
    }

    /// The document as JSON.
    fn to_json(&self) -> String {
        self.spec.to_json_string()
    }

    #[getter]
    fn name(&self) -> &str {
        &self.spec.name
    }

    #[getter]
    fn path(&self) -> String {
        self.spec.path().display().to_string()
    }

    #[getter]
    fn chain(&self) -> Vec<String> {
        self.spec.task.chain.clone()
    }

    #[getter]
    fn object_names(&self) -> Vec<String> {
        self.spec.objects.iter().map(|o| o.name.clone()).collect()
    }

    #[getter]
    fn skill_names(&self) -> Vec<String> {
        self.spec.skills.iter().map(|s| s.name.clone()).collect()
    }

    #[getter]
    fn predicate_names(&self) -> Vec<String> {
        self.spec.predicates.keys().cloned().collect()
    }

    /// The feature columns of a skill.
    fn feature_names(&self, skill: &str) -> PyResult<Vec<String>> {
        let s = self.spec.skill(skill).ok_or_else(|| {
            pyo3::exceptions::PyValueError::new_err(format!(
                "{}: no skill '{skill}' (skills: {})",
                self.spec.path().display(),
                self.skill_names().join(", ")
            ))
        })?;
        Ok(s.features
            .iter()
            .flat_map(|f| Feature::parse(f).expect("checked").columns())
            .collect())
    }

    fn __repr__(&self) -> String {
        format!(
            "NativeTaskSpec({:?}, {} objects, chain {:?})",
            self.spec.name,
            self.spec.objects.len(),
            self.spec.task.chain
        )
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTaskSpec>()?;
    Ok(())
}
