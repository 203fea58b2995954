//! The crate's one error type.

use std::collections::BTreeMap;
use std::path::PathBuf;

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in `skillplan-core`; each variant says what and where.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An input array has no rows (or no columns).
    #[error("{what} is empty")]
    Empty {
        /// Which input.
        what: &'static str,
    },
    /// An input value is NaN or infinite.
    #[error("{what} has a non-finite value ({value}) at row {row}, column {col}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Row (sample) index.
        row: usize,
        /// Column (feature) index.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// Two inputs disagree on a size.
    #[error("{what}: expected {expected}, got {got}")]
    Dimension {
        /// What was being matched.
        what: String,
        /// The size required.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// There are fewer samples than mixture components.
    #[error("{n_samples} samples cannot support {n_components} mixture components")]
    TooFewSamples {
        /// Samples given.
        n_samples: usize,
        /// Components asked for.
        n_components: usize,
    },
    /// A configuration value is out of its range.
    #[error("invalid {field}: {reason}")]
    Config {
        /// The field.
        field: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A covariance matrix could not be factorised even after the floor and re-seeding.
    #[error(
        "covariance of component {component} is not positive definite even with reg_covar {reg_covar:e}; scale the data or raise reg_covar"
    )]
    NotPositiveDefinite {
        /// Component index.
        component: usize,
        /// The covariance floor in force.
        reg_covar: f64,
    },
    /// Every sample of the planner was rejected until the rejection budget ran out.
    #[error("action {action}: infeasible: {accepted} samples accepted in iteration {iteration} before the rejection budget of {budget} ran out; rejected: {}", format_reasons(.rejected))]
    Infeasible {
        /// Action index in the task (0 for a single optimisation).
        action: usize,
        /// Iteration at which the budget ran out.
        iteration: usize,
        /// Samples accepted in that iteration.
        accepted: usize,
        /// The rejection budget.
        budget: usize,
        /// Rejections by reason, over the whole action.
        rejected: BTreeMap<String, usize>,
    },
    /// Every accepted sample had zero likelihood (log-weight minus infinity).
    #[error(
        "iteration {iteration}: every accepted sample has log-weight -inf; the skill gives no likelihood to any sample"
    )]
    ZeroLikelihood {
        /// Iteration index.
        iteration: usize,
    },
    /// A score supplied by a rollout is NaN or plus infinity.
    #[error("iteration {iteration}, sample {sample}: the rollout's log-likelihood is {value}")]
    BadScore {
        /// Iteration index.
        iteration: usize,
        /// Sample index within the iteration.
        sample: usize,
        /// The value.
        value: f64,
    },
    /// A named item is missing (an action in a library, a predicate in a rule...).
    #[error("{kind} {name:?} not found{}", if .available.is_empty() { String::new() } else { format!("; available: {}", .available.join(", ")) })]
    NotFound {
        /// What kind of thing.
        kind: &'static str,
        /// Its name.
        name: String,
        /// The names there are.
        available: Vec<String>,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A document could not be parsed.
    #[error("{}: line {line}, column {column}: {message}", .path.display())]
    Parse {
        /// The file (or `<string>`).
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A document has a format or version this build does not read.
    #[error("{}: {message}", .path.display())]
    Format {
        /// The file (or `<string>`).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// An action was planned and executed but did not do its job (a chain driver's
    /// verdict).
    #[error("action {action}: not done: {reason}")]
    Unfinished {
        /// The action.
        action: String,
        /// Why, in the driver's words.
        reason: String,
    },
    /// A problem-specific failure raised by user code (for example a Python rollout).
    #[error("{0}")]
    Problem(String),
}

fn format_reasons(r: &BTreeMap<String, usize>) -> String {
    if r.is_empty() {
        return "none".into();
    }
    r.iter()
        .map(|(k, v)| format!("{k}: {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl Error {
    pub(crate) fn config(field: &'static str, reason: impl Into<String>) -> Self {
        Error::Config {
            field,
            reason: reason.into(),
        }
    }
}
