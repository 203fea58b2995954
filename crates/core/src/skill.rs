//! Skill models: what an expert's features look like during one action.
//!
//! A [`SkillModel`] is an action name, the names of its features, a standardiser (per-feature
//! mean and scale, learned from the demonstrations) and a [`GaussianMixture`] over the
//! standardised features `z = (x - mean) / scale`. Its log-densities are those of `z`: the
//! Jacobian of the scaling is a constant per model, so it changes no planner weight.
//!
//! A [`SkillLibrary`] is a named set of skill models, saved as one versioned JSON document.
//!
//! ```
//! use skillplan_core::gmm::{GmmConfig, Rows};
//! use skillplan_core::skill::{SkillLibrary, SkillModel};
//! let data: Vec<f64> = (0..100).flat_map(|i| [i as f64 * 0.1, (i % 7) as f64]).collect();
//! let x = Rows::new(&data, 2).unwrap();
//! let reach = SkillModel::fit("reach", vec!["dist".into(), "speed".into()], &x, &GmmConfig::new(2)).unwrap();
//! let mut lib = SkillLibrary::new();
//! lib.insert(reach).unwrap();
//! let back = SkillLibrary::from_json_str(&lib.to_json_string()).unwrap();
//! let p = [3.0, 2.0];
//! assert_eq!(lib.get("reach").unwrap().log_pdf(&p).unwrap(), back.get("reach").unwrap().log_pdf(&p).unwrap());
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::gmm::{GaussianMixture, GmmConfig, Rows, check_finite_point};
use crate::linalg::with_scratch;

/// Per-feature affine standardisation `z = (x - mean) / scale`.
///
/// A feature that is constant in the training data gets scale 1: its spread in `z` is then
/// the mixture's covariance floor, so any deviation from the demonstrated value is costly.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Per-feature mean.
    pub mean: Vec<f64>,
    /// Per-feature scale (population standard deviation, or 1 for a constant feature).
    pub scale: Vec<f64>,
}

impl Standardizer {
    /// Learns the mean and population standard deviation of each column.
    pub fn fit(x: &Rows<'_>) -> Result<Self> {
        x.check_finite("features")?;
        let (n, d) = (x.n_rows() as f64, x.n_cols());
        let mut mean = vec![0.0; d];
        for i in 0..x.n_rows() {
            for (m, v) in mean.iter_mut().zip(x.row(i)) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut var = vec![0.0; d];
        for i in 0..x.n_rows() {
            for ((s, v), m) in var.iter_mut().zip(x.row(i)).zip(&mean) {
                *s += (v - m) * (v - m);
            }
        }
        let scale = var
            .iter()
            .zip(&mean)
            .map(|(s, m)| {
                let sd = (s / n).sqrt();
                // Below rounding noise of the mean the column is constant.
                if sd > 1e-12 * (1.0 + m.abs()) {
                    sd
                } else {
                    1.0
                }
            })
            .collect();
        Ok(Self { mean, scale })
    }

    /// Raises each scale to at least `floor` (per feature): the resolution below which
    /// differences do not matter (a sensor's noise, a controller's precision). Without it, a
    /// feature the demonstrations held almost exactly still (a hand at rest while the
    /// gripper opens) makes every sub-millimetre deviation cost like a blunder.
    ///
    /// ```
    /// # use skillplan_core::skill::Standardizer;
    /// let s = Standardizer { mean: vec![0.0, 0.0], scale: vec![1e-7, 2.0] };
    /// assert_eq!(s.with_floor(&[1e-3, 1e-3]).unwrap().scale, vec![1e-3, 2.0]);
    /// ```
    pub fn with_floor(mut self, floor: &[f64]) -> Result<Self> {
        if floor.len() != self.scale.len() {
            return Err(Error::Dimension {
                what: "standardizer floor against features".into(),
                expected: self.scale.len(),
                got: floor.len(),
            });
        }
        if let Some(j) = floor.iter().position(|f| !(f.is_finite() && *f >= 0.0)) {
            return Err(Error::config(
                "standardizer floor",
                format!("entry {j} is {}; floors must be finite and >= 0", floor[j]),
            ));
        }
        for (s, f) in self.scale.iter_mut().zip(floor) {
            *s = s.max(*f);
        }
        Ok(self)
    }

    /// Number of features.
    pub fn n_features(&self) -> usize {
        self.mean.len()
    }

    /// The standardisation of the features `dims` alone, in that order.
    fn select(&self, dims: &[usize]) -> Standardizer {
        Standardizer {
            mean: dims.iter().map(|&k| self.mean[k]).collect(),
            scale: dims.iter().map(|&k| self.scale[k]).collect(),
        }
    }

    /// Writes the standardised `x` into `z`.
    #[inline]
    pub fn transform_into(&self, x: &[f64], z: &mut [f64]) {
        crate::linalg::standardize_into(&self.mean, &self.scale, x, z);
    }

    /// Standardises every row.
    pub fn transform(&self, x: &Rows<'_>) -> Rows<'static> {
        let d = self.n_features();
        let mut out = vec![0.0; x.as_slice().len()];
        for (i, o) in out.chunks_exact_mut(d).enumerate() {
            self.transform_into(x.row(i), o);
        }
        Rows::from_vec(out, d).expect("d >= 1")
    }

    fn validate(&self) -> Result<()> {
        if self.scale.len() != self.mean.len() {
            return Err(Error::Dimension {
                what: "standardizer scale length against mean".into(),
                expected: self.mean.len(),
                got: self.scale.len(),
            });
        }
        if let Some(j) = self.scale.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::config(
                "standardizer.scale",
                format!(
                    "entry {j} is {}; scales must be finite and > 0",
                    self.scale[j]
                ),
            ));
        }
        if let Some(j) = self.mean.iter().position(|m| !m.is_finite()) {
            return Err(Error::config(
                "standardizer.mean",
                format!("entry {j} is not finite"),
            ));
        }
        Ok(())
    }
}

/// The expert model of one action: `p_D(x | A)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SkillDocument", into = "SkillDocument")]
pub struct SkillModel {
    action: String,
    feature_names: Vec<String>,
    standardizer: Standardizer,
    gmm: GaussianMixture,
}

#[derive(Serialize, Deserialize)]
struct SkillDocument {
    action: String,
    feature_names: Vec<String>,
    standardizer: Standardizer,
    model: GaussianMixture,
}

impl TryFrom<SkillDocument> for SkillModel {
    type Error = Error;
    fn try_from(d: SkillDocument) -> Result<Self> {
        SkillModel::new(d.action, d.feature_names, d.standardizer, d.model)
    }
}

impl From<SkillModel> for SkillDocument {
    fn from(s: SkillModel) -> Self {
        SkillDocument {
            action: s.action,
            feature_names: s.feature_names,
            standardizer: s.standardizer,
            model: s.gmm,
        }
    }
}

impl SkillModel {
    /// Assembles a model; the three parts must agree on the number of features.
    pub fn new(
        action: impl Into<String>,
        feature_names: Vec<String>,
        standardizer: Standardizer,
        gmm: GaussianMixture,
    ) -> Result<Self> {
        let action = action.into();
        let d = gmm.n_features();
        standardizer.validate()?;
        for (what, got) in [
            ("feature_names", feature_names.len()),
            ("standardizer", standardizer.n_features()),
        ] {
            if got != d {
                return Err(Error::Dimension {
                    what: format!("skill {action:?}: {what} against the mixture's features"),
                    expected: d,
                    got,
                });
            }
        }
        Ok(Self {
            action,
            feature_names,
            standardizer,
            gmm,
        })
    }

    /// The model of the features named `features` alone (in that order): the marginal of
    /// its mixture ([`GaussianMixture::marginal`]) with their standardisation, for a
    /// situation where the others do not exist (a level without the gate a feature is
    /// about). Errors: a name the model does not have, a repeated name, no names.
    pub fn marginal(&self, features: &[&str]) -> Result<SkillModel> {
        let dims = self.dims(features)?;
        SkillModel::new(
            self.action.clone(),
            features.iter().map(|f| f.to_string()).collect(),
            self.standardizer.select(&dims),
            self.gmm.marginal(&dims)?,
        )
    }

    /// The model of the other features when the features named in `given` have those
    /// values (feature units): the conditional of its mixture
    /// ([`GaussianMixture::condition`]) with the others' standardisation, the others in
    /// their order. What a skill expects of the rest of a state it is in at a known time,
    /// say. Errors: as [`SkillModel::marginal`], a value that is not finite, every feature
    /// given.
    ///
    /// ```
    /// # use skillplan_core::{gmm::{GmmConfig, Rows}, skill::SkillModel};
    /// // y = 2 x exactly (up to the covariance floor): given x = 0.5, y is about 1.
    /// let data: Vec<f64> = (0..50).flat_map(|i| [i as f64 / 49.0, 2.0 * i as f64 / 49.0]).collect();
    /// let x = Rows::from_vec(data, 2).unwrap();
    /// let m = SkillModel::fit("line", vec!["x".into(), "y".into()], &x, &GmmConfig::new(1)).unwrap();
    /// let y = m.condition(&[("x", 0.5)]).unwrap();
    /// assert_eq!(y.feature_names(), ["y"]);
    /// assert!((y.mean()[0] - 1.0).abs() < 1e-3);
    /// ```
    pub fn condition(&self, given: &[(&str, f64)]) -> Result<SkillModel> {
        let names: Vec<&str> = given.iter().map(|(n, _)| *n).collect();
        let dims = self.dims(&names)?;
        let z: Vec<f64> = dims
            .iter()
            .zip(given)
            .map(|(&k, (_, v))| (v - self.standardizer.mean[k]) / self.standardizer.scale[k])
            .collect();
        let rest: Vec<usize> = (0..self.n_features())
            .filter(|k| !dims.contains(k))
            .collect();
        let gmm = self.gmm.condition(&dims, &z)?;
        SkillModel::new(
            self.action.clone(),
            rest.iter()
                .map(|&k| self.feature_names[k].clone())
                .collect(),
            self.standardizer.select(&rest),
            gmm,
        )
    }

    /// The model's mean in feature units (the mixture's mean, unstandardised).
    pub fn mean(&self) -> Vec<f64> {
        let z = self.gmm.mean();
        z.iter()
            .zip(self.standardizer.mean.iter().zip(&self.standardizer.scale))
            .map(|(z, (m, s))| m + s * z)
            .collect()
    }

    /// The indices of the features named `features`.
    fn dims(&self, features: &[&str]) -> Result<Vec<usize>> {
        features
            .iter()
            .map(|f| {
                self.feature_names
                    .iter()
                    .position(|n| n == f)
                    .ok_or_else(|| {
                        Error::config(
                            "features",
                            format!(
                                "skill {:?} has no feature {f:?} (it has {})",
                                self.action,
                                self.feature_names.join(", ")
                            ),
                        )
                    })
            })
            .collect()
    }

    /// Learns a skill from demonstration features (one row per step).
    pub fn fit(
        action: impl Into<String>,
        feature_names: Vec<String>,
        x: &Rows<'_>,
        config: &GmmConfig,
    ) -> Result<Self> {
        Self::fit_with_floor(action, feature_names, x, &vec![0.0; x.n_cols()], config)
    }

    /// As [`SkillModel::fit`], with the standardiser's scales raised to at least `floor`
    /// ([`Standardizer::with_floor`]).
    pub fn fit_with_floor(
        action: impl Into<String>,
        feature_names: Vec<String>,
        x: &Rows<'_>,
        floor: &[f64],
        config: &GmmConfig,
    ) -> Result<Self> {
        let action = action.into();
        if feature_names.len() != x.n_cols() {
            return Err(Error::Dimension {
                what: format!("skill {action:?}: feature names against feature columns"),
                expected: x.n_cols(),
                got: feature_names.len(),
            });
        }
        let standardizer = Standardizer::fit(x)?.with_floor(floor)?;
        let gmm = config.fit(&standardizer.transform(x), None)?;
        Self::new(action, feature_names, standardizer, gmm)
    }

    /// Learns with each `k` in `ks` (capped at the number of rows) and keeps the lowest BIC.
    pub fn fit_by_bic(
        action: impl Into<String>,
        feature_names: Vec<String>,
        x: &Rows<'_>,
        ks: impl IntoIterator<Item = usize>,
        config: &GmmConfig,
    ) -> Result<Self> {
        let action = action.into();
        let mut best: Option<(f64, SkillModel)> = None;
        for k in ks {
            if k > x.n_rows() {
                continue;
            }
            let cfg = GmmConfig {
                n_components: k,
                ..config.clone()
            };
            let m = Self::fit(action.clone(), feature_names.clone(), x, &cfg)?;
            let bic = m.gmm.bic(&m.standardizer.transform(x))?;
            if best.as_ref().is_none_or(|(b, _)| bic < *b) {
                best = Some((bic, m));
            }
        }
        best.map(|(_, m)| m).ok_or(Error::TooFewSamples {
            n_samples: x.n_rows(),
            n_components: 1,
        })
    }

    /// The action's name.
    pub fn action(&self) -> &str {
        &self.action
    }

    /// The feature names, in column order.
    pub fn feature_names(&self) -> &[String] {
        &self.feature_names
    }

    /// Number of features.
    pub fn n_features(&self) -> usize {
        self.feature_names.len()
    }

    /// The standardiser.
    pub fn standardizer(&self) -> &Standardizer {
        &self.standardizer
    }

    /// The mixture over standardised features.
    pub fn gmm(&self) -> &GaussianMixture {
        &self.gmm
    }

    /// Log-density of one feature vector (raw units), checked.
    pub fn log_pdf(&self, x: &[f64]) -> Result<f64> {
        if x.len() != self.n_features() {
            return Err(Error::Dimension {
                what: format!("skill {:?}: number of features", self.action),
                expected: self.n_features(),
                got: x.len(),
            });
        }
        check_finite_point("features", x)?;
        Ok(self.log_pdf_unchecked(x))
    }

    /// Log-density of one feature vector whose length the caller guarantees (hot path).
    #[inline]
    pub fn log_pdf_unchecked(&self, x: &[f64]) -> f64 {
        with_scratch(x.len(), |z0| {
            with_scratch(x.len(), |z| {
                self.gmm.view(self.standardize()).log_pdf_scalar(x, z0, z)
            })
        })
    }

    /// Log-densities of the rows of `x` (row-major, `n_features` columns) appended to
    /// `out`, bit-identical to [`SkillModel::log_pdf_unchecked`] row by row and vectorised
    /// across rows (the planner scores every step of a rollout this way).
    pub fn log_pdf_rows_unchecked(&self, x: &[f64], out: &mut Vec<f64>) {
        self.gmm.log_pdf_rows_with(self.standardize(), x, out);
    }

    fn standardize(&self) -> Option<(&[f64], &[f64])> {
        Some((&self.standardizer.mean, &self.standardizer.scale))
    }

    /// Log-density of every row.
    pub fn score_samples(&self, x: &Rows<'_>) -> Result<Vec<f64>> {
        if x.n_cols() != self.n_features() {
            return Err(Error::Dimension {
                what: format!("skill {:?}: number of features", self.action),
                expected: self.n_features(),
                got: x.n_cols(),
            });
        }
        self.gmm.score_samples(&self.standardizer.transform(x))
    }
}

/// The format tag of a saved library.
pub const LIBRARY_FORMAT: &str = "skillplan.skill-library";
/// The library document version this build writes and reads.
pub const LIBRARY_VERSION: u32 = 1;

/// A named set of skill models, saved as one versioned JSON document:
/// `{"format": "skillplan.skill-library", "version": 1, "skills": [...]}`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkillLibrary {
    skills: Vec<SkillModel>,
}

impl SkillLibrary {
    /// An empty library.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a model; its action name must be new to the library.
    pub fn insert(&mut self, model: SkillModel) -> Result<()> {
        if self.skills.iter().any(|s| s.action == model.action) {
            return Err(Error::config(
                "skills",
                format!("action {:?} is already in the library", model.action),
            ));
        }
        self.skills.push(model);
        Ok(())
    }

    /// The model of `action`.
    pub fn get(&self, action: &str) -> Result<&SkillModel> {
        self.skills
            .iter()
            .find(|s| s.action == action)
            .ok_or_else(|| Error::NotFound {
                kind: "skill",
                name: action.to_string(),
                available: self.actions().map(str::to_string).collect(),
            })
    }

    /// Action names, in insertion order.
    pub fn actions(&self) -> impl Iterator<Item = &str> {
        self.skills.iter().map(|s| s.action.as_str())
    }

    /// All models, in insertion order.
    pub fn skills(&self) -> &[SkillModel] {
        &self.skills
    }

    /// Number of models.
    pub fn len(&self) -> usize {
        self.skills.len()
    }

    /// Whether there is no model.
    pub fn is_empty(&self) -> bool {
        self.skills.is_empty()
    }

    /// The JSON document.
    pub fn to_json_string(&self) -> String {
        let doc = serde_json::json!({
            "format": LIBRARY_FORMAT,
            "version": LIBRARY_VERSION,
            "skills": self.skills,
        });
        serde_json::to_string_pretty(&doc).expect("skill models always serialise")
    }

    /// Parses a JSON document.
    pub fn from_json_str(s: &str) -> Result<Self> {
        Self::parse(s, Path::new("<string>"))
    }

    /// Writes the library to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json_string()).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads a library from `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let s = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&s, path)
    }

    fn parse(s: &str, path: &Path) -> Result<Self> {
        let format_err = |message: String| Error::Format {
            path: PathBuf::from(path),
            message,
        };
        let v: serde_json::Value = serde_json::from_str(s).map_err(|e| Error::Parse {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        let format = v.get("format").and_then(|f| f.as_str());
        if format != Some(LIBRARY_FORMAT) {
            return Err(format_err(format!(
                "not a skill library: field \"format\" is {}, expected {LIBRARY_FORMAT:?}",
                format.map_or("missing".to_string(), |f| format!("{f:?}"))
            )));
        }
        match v.get("version").and_then(|f| f.as_u64()) {
            Some(ver) if ver == u64::from(LIBRARY_VERSION) => {}
            Some(ver) => {
                return Err(format_err(format!(
                    "skill library version {ver}; this build reads version {LIBRARY_VERSION}"
                )));
            }
            None => {
                return Err(format_err(
                    "field \"version\" is missing or not an integer".into(),
                ));
            }
        }
        let skills = v
            .get("skills")
            .and_then(|s| s.as_array())
            .ok_or_else(|| format_err("field \"skills\" is missing or not a list".into()))?;
        let mut lib = SkillLibrary::new();
        for (i, s) in skills.iter().enumerate() {
            let m: SkillModel = serde_json::from_value(s.clone())
                .map_err(|e| format_err(format!("skills[{i}]: {e}")))?;
            lib.insert(m)
                .map_err(|e| format_err(format!("skills[{i}]: {e}")))?;
        }
        Ok(lib)
    }
}
