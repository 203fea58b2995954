//! The cross-entropy planner.
//!
//! One iteration for action `A_k` with goal `A_{k+1}` (see the method notes):
//! 1. draw `xi_j` from the surrogate `pi(xi | v)`, roll each out, and redraw rejected samples
//!    until `n_samples` are accepted; past the rejection budget, stop with
//!    [`Error::Infeasible`], which says how many were accepted and why the rest were not;
//! 2. score each accepted rollout: `l_j = agg_i log p(x_ij | A_k) + beta log p(x_goal_j | A_{k+1})`,
//!    where `agg` is the per-step mean ([`Weighting::MeanLogLikelihood`], the prototype's) or
//!    the log of the sum of likelihoods ([`Weighting::SumLikelihood`], the paper's text);
//! 3. normalise `w_j = exp(l_j - logsumexp(l))` (optionally over an elite fraction only);
//! 4. move the surrogate toward the weighted estimates with step size `alpha`, then add the
//!    decaying diagonal term `lambda_t diag(scale^2)`;
//! 5. record the cost `J_t = -(1/M) sum_j l_j` and stop after `n_iter` iterations or when
//!    `J` stops improving.
//!
//! Randomness: sample `j` of iteration `t` of action `a` is drawn from the stream
//! `(seed, a, t, j)` ([`crate::rng`]), and accepted samples are taken in index order, so the
//! result does not depend on how many threads evaluate rollouts.
//!
//! Two ways in: implement [`Problem`] (a rollout and its features; the planner evaluates the
//! skill models and runs rollouts in parallel with rayon) and call [`optimize`], or implement
//! [`Evaluator`] to score whole batches yourself (the Python bindings do this) and call
//! [`optimize_with`].
//!
//! ```
//! use nalgebra::{DMatrix, DVector};
//! use skillplan_core::cem::{optimize, CemConfig, Objective, Problem, Rejection, Surrogate};
//! use skillplan_core::gmm::GaussianMixture;
//! use skillplan_core::skill::{SkillModel, Standardizer};
//!
//! /// A point in the plane whose one feature vector is the point itself.
//! struct Point;
//! impl Problem for Point {
//!     type Rollout = [f64; 2];
//!     fn dim(&self) -> usize { 2 }
//!     fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
//!         // A wall at x = 1 that only the region y > 0 lets through.
//!         if (xi[0] - 1.0).abs() < 0.2 && xi[1] < 0.0 { return Err(Rejection::new("wall")); }
//!         Ok([xi[0], xi[1]])
//!     }
//!     fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) { out.extend(r); }
//! }
//! let expert = GaussianMixture::new(vec![1.0], vec![DVector::from_vec(vec![2.0, 0.5])],
//!     vec![DMatrix::identity(2, 2) * 0.05]).unwrap();
//! let skill = SkillModel::new("reach", vec!["x".into(), "y".into()],
//!     Standardizer { mean: vec![0.0; 2], scale: vec![1.0; 2] }, expert).unwrap();
//! let start = Surrogate::gaussian(DVector::zeros(2), DMatrix::identity(2, 2)).unwrap();
//! let cfg = CemConfig { n_iter: 15, ..CemConfig::default() };
//! let res = optimize(&Point, &Objective::new(&skill), start, &cfg).unwrap();
//! assert!((res.best[0] - 2.0).abs() < 0.2 && (res.best[1] - 0.5).abs() < 0.2);
//! ```

use std::borrow::Cow;
use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::gmm::{GaussianMixture, Rows};
use crate::linalg::logsumexp;
use crate::rng;
use crate::skill::SkillModel;

/// Why a rollout was rejected: a short, stable reason such as `"collision"`,
/// `"joint_limit"`, `"ik_failure"` or `"deep_tissue"`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Rejection {
    /// The reason.
    pub reason: Cow<'static, str>,
}

impl Rejection {
    /// A rejection for `reason`.
    pub fn new(reason: impl Into<Cow<'static, str>>) -> Self {
        Self {
            reason: reason.into(),
        }
    }
}

/// A planning problem for one action, in the spirit of STOMP's task interface: the size of
/// the trajectory parameters, a rollout that either succeeds or says why it was rejected,
/// and the features of a rollout under the action's and the goal's feature maps.
///
/// `rollout` is called from several threads at once; it must be a pure function of `xi`.
pub trait Problem: Sync {
    /// What a rollout produces (a trajectory, an end state...).
    type Rollout: Send;

    /// Dimension `d` of the trajectory parameters `xi`.
    fn dim(&self) -> usize;

    /// Rolls `xi` out, or rejects it (collision, limits, failed tracking...).
    fn rollout(&self, xi: &[f64]) -> Result<Self::Rollout, Rejection>;

    /// Appends the features of every step under the action's feature map, row-major
    /// (`n_steps x n_features` of the action's skill model).
    fn step_features(&self, rollout: &Self::Rollout, out: &mut Vec<f64>);

    /// Appends the features of the final state under the goal's feature map. Only called
    /// when the objective has a goal model; the default appends nothing.
    fn goal_features(&self, rollout: &Self::Rollout, out: &mut Vec<f64>) {
        let _ = (rollout, out);
    }

    /// Whether the rollout does what the action is for (a gate entered, say). The plan's
    /// best sample ([`CemResult::best`]) is the likeliest of those that do, when any does;
    /// the weights of the update do not see it. The default says yes to every rollout,
    /// which leaves the best sample the likeliest of all.
    fn achieves(&self, rollout: &Self::Rollout) -> bool {
        let _ = rollout;
        true
    }
}

/// The expert models a plan is scored against.
#[derive(Clone, Copy, Debug)]
pub struct Objective<'a> {
    /// The action's skill model: `p_D(x | A_k)`.
    pub skill: &'a SkillModel,
    /// The next action's model, scoring the final state: `p_D(x_goal | A_{k+1})`.
    pub goal: Option<&'a SkillModel>,
}

impl<'a> Objective<'a> {
    /// An objective without goal term.
    pub fn new(skill: &'a SkillModel) -> Self {
        Self { skill, goal: None }
    }

    /// Adds the goal model.
    pub fn with_goal(mut self, goal: &'a SkillModel) -> Self {
        self.goal = Some(goal);
        self
    }
}

/// The log-likelihood terms of one accepted rollout.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// `(1/N) sum_i log p(x_i | A_k)`.
    pub mean_log_lik: f64,
    /// `log sum_i p(x_i | A_k)`.
    pub log_sum_lik: f64,
    /// `log p(x_goal | A_{k+1})`, 0 without a goal model.
    pub goal_log_lik: f64,
    /// Whether the rollout does what the action is for ([`Problem::achieves`]; true when
    /// the problem does not say).
    pub achieves: bool,
}

impl Score {
    /// A score from per-step log-likelihoods and the goal term.
    pub fn from_steps(step_log_liks: &[f64], goal_log_lik: f64) -> Self {
        let n = step_log_liks.len().max(1) as f64;
        Self {
            mean_log_lik: step_log_liks.iter().sum::<f64>() / n,
            log_sum_lik: logsumexp(step_log_liks),
            goal_log_lik,
            achieves: true,
        }
    }

    /// The log-weight `l_j` under `weighting` and goal weight `beta`.
    pub fn log_weight(&self, weighting: Weighting, beta: f64) -> f64 {
        let step = match weighting {
            Weighting::MeanLogLikelihood => self.mean_log_lik,
            Weighting::SumLikelihood => self.log_sum_lik,
        };
        if beta == 0.0 {
            step
        } else {
            step + beta * self.goal_log_lik
        }
    }
}

/// Scores whole batches of samples: the general entry to the planner.
pub trait Evaluator {
    /// Dimension of the samples.
    fn dim(&self) -> usize;

    /// Scores the rows of `samples` (`m x d`), pushing one entry per row to `out`.
    /// An `Err` return aborts the optimisation (a bug or a failure of user code, not a
    /// rejection).
    fn evaluate(
        &mut self,
        samples: &Rows<'_>,
        out: &mut Vec<std::result::Result<Score, Rejection>>,
    ) -> Result<()>;
}

/// How per-step likelihoods are combined into a sample's log-weight.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// Mean of per-step log-likelihoods (the 2016 prototype).
    #[default]
    MeanLogLikelihood,
    /// Log of the sum of per-step likelihoods (the paper's text), by log-sum-exp.
    SumLikelihood,
}

/// The sampling distribution `pi(xi | v)`.
#[derive(Clone, Debug, PartialEq)]
pub enum Surrogate {
    /// A Gaussian `N(mean, cov)`, updated in closed form.
    Gaussian {
        /// Mean.
        mean: DVector<f64>,
        /// Covariance (symmetric positive definite).
        cov: DMatrix<f64>,
    },
    /// A Gaussian mixture, updated by one weighted EM pass per iteration.
    Mixture(GaussianMixture),
}

impl Surrogate {
    /// A Gaussian surrogate; fails unless `cov` is `d x d`, finite and positive definite.
    pub fn gaussian(mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Self> {
        GaussianMixture::new(vec![1.0], vec![mean.clone()], vec![cov.clone()])?;
        Ok(Surrogate::Gaussian { mean, cov })
    }

    /// Dimension of the parameters.
    pub fn dim(&self) -> usize {
        match self {
            Surrogate::Gaussian { mean, .. } => mean.len(),
            Surrogate::Mixture(g) => g.n_features(),
        }
    }

    /// The point the surrogate stands for: the Gaussian's mean, or the heaviest
    /// component's mean of a mixture.
    pub fn mean(&self) -> DVector<f64> {
        match self {
            Surrogate::Gaussian { mean, .. } => mean.clone(),
            Surrogate::Mixture(g) => {
                let c = (0..g.n_components())
                    .max_by(|&a, &b| g.weights()[a].total_cmp(&g.weights()[b]))
                    .unwrap_or(0);
                g.means()[c].clone()
            }
        }
    }

    fn sampler(&self) -> Result<Sampler> {
        let comps: Vec<(f64, DVector<f64>, DMatrix<f64>)> = match self {
            Surrogate::Gaussian { mean, cov } => vec![(1.0, mean.clone(), cov.clone())],
            Surrogate::Mixture(g) => (0..g.n_components())
                .map(|c| {
                    (
                        g.weights()[c],
                        g.means()[c].clone(),
                        g.covariances()[c].clone(),
                    )
                })
                .collect(),
        };
        let mut out = Vec::with_capacity(comps.len());
        for (c, (w, m, cov)) in comps.into_iter().enumerate() {
            let l = cov
                .cholesky()
                .ok_or(Error::NotPositiveDefinite {
                    component: c,
                    reg_covar: 0.0,
                })?
                .l();
            out.push((w, m, l));
        }
        Ok(Sampler { comps: out })
    }
}

struct Sampler {
    comps: Vec<(f64, DVector<f64>, DMatrix<f64>)>,
}

impl Sampler {
    fn draw(&self, mut rng: rng::StreamRng, out: &mut [f64]) {
        let c = if self.comps.len() == 1 {
            0
        } else {
            let u: f64 = rand::Rng::random(&mut rng);
            let mut acc = 0.0;
            self.comps
                .iter()
                .position(|(w, ..)| {
                    acc += w;
                    u < acc
                })
                .unwrap_or(self.comps.len() - 1)
        };
        let (_, m, l) = &self.comps[c];
        let d = m.len();
        let z: Vec<f64> = (0..d).map(|_| StandardNormal.sample(&mut rng)).collect();
        for i in 0..d {
            out[i] = m[i] + (0..=i).map(|j| l[(i, j)] * z[j]).sum::<f64>();
        }
    }
}

/// Settings of the planner. The defaults are the 2016 prototype's: 100 accepted samples,
/// 10 iterations, alpha 0.75, beta 1, all samples weighted, `lambda_t = 10^(-t/2)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CemConfig {
    /// Accepted samples per iteration `M`.
    pub n_samples: usize,
    /// Iteration cap.
    pub n_iter: usize,
    /// Step size of the covariance update (and of the mean, unless `alpha_mean` is set).
    pub alpha: f64,
    /// Step size of the mean update; `None` uses `alpha` (the prototype replaced the mean,
    /// i.e. 1).
    pub alpha_mean: Option<f64>,
    /// Weight of the goal term; 0 is the paper's "No Goals".
    pub beta: f64,
    /// How per-step likelihoods combine.
    pub weighting: Weighting,
    /// Keep only the best `ceil(rho M)` samples in the update; `None` keeps all.
    pub elite_fraction: Option<f64>,
    /// Diagonal term at iteration 0, `lambda_0`.
    pub diag_initial: f64,
    /// Factor applied to the diagonal term each iteration: `lambda_t = lambda_0 decay^t`.
    pub diag_decay: f64,
    /// Per-parameter scale of the diagonal term (`lambda_t diag(scale^2)`); `None` is 1.
    pub param_scale: Option<Vec<f64>>,
    /// Rejections allowed over the whole action before it is declared infeasible.
    pub max_rejections: usize,
    /// Stop early when the cost has not improved by more than this for `patience`
    /// iterations; `None` runs all `n_iter`.
    pub tol: Option<f64>,
    /// Iterations without improvement tolerated when `tol` is set.
    pub patience: usize,
    /// Seed of the random streams.
    pub seed: u64,
    /// Action index: the second word of the random streams.
    pub action_index: u64,
    /// Record every sample of every iteration in the trace (parameters, log-weight or
    /// rejection reason).
    pub record_samples: bool,
}

impl Default for CemConfig {
    fn default() -> Self {
        Self {
            n_samples: 100,
            n_iter: 10,
            alpha: 0.75,
            alpha_mean: None,
            beta: 1.0,
            weighting: Weighting::MeanLogLikelihood,
            elite_fraction: None,
            diag_initial: 1.0,
            // 10^(-1/2), by the correctly rounded sqrt so that no build's pow() differs.
            diag_decay: 10f64.sqrt().recip(),
            param_scale: None,
            max_rejections: 10_000,
            tol: None,
            patience: 2,
            seed: 0,
            action_index: 0,
            record_samples: false,
        }
    }
}

impl CemConfig {
    fn validate(&self, d: usize) -> Result<()> {
        let unit = |v: f64| v > 0.0 && v <= 1.0;
        if self.n_samples < 2 {
            return Err(Error::config("n_samples", "must be at least 2"));
        }
        if self.n_iter == 0 {
            return Err(Error::config("n_iter", "must be at least 1"));
        }
        if !unit(self.alpha) {
            return Err(Error::config(
                "alpha",
                format!("must be in (0, 1], got {}", self.alpha),
            ));
        }
        if let Some(a) = self.alpha_mean
            && !unit(a)
        {
            return Err(Error::config(
                "alpha_mean",
                format!("must be in (0, 1], got {a}"),
            ));
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(Error::config(
                "beta",
                format!("must be finite and >= 0, got {}", self.beta),
            ));
        }
        if let Some(r) = self.elite_fraction
            && !unit(r)
        {
            return Err(Error::config(
                "elite_fraction",
                format!("must be in (0, 1], got {r}"),
            ));
        }
        if !(self.diag_initial.is_finite() && self.diag_initial >= 0.0) {
            return Err(Error::config("diag_initial", "must be finite and >= 0"));
        }
        if !(self.diag_decay.is_finite() && self.diag_decay >= 0.0) {
            return Err(Error::config("diag_decay", "must be finite and >= 0"));
        }
        if let Some(s) = &self.param_scale {
            if s.len() != d {
                return Err(Error::Dimension {
                    what: "param_scale length".into(),
                    expected: d,
                    got: s.len(),
                });
            }
            if s.iter().any(|v| !v.is_finite()) {
                return Err(Error::config("param_scale", "must be finite"));
            }
        }
        if self.max_rejections == 0 {
            return Err(Error::config("max_rejections", "must be at least 1"));
        }
        if let Some(t) = self.tol
            && !(t.is_finite() && t >= 0.0)
        {
            return Err(Error::config("tol", "must be finite and >= 0"));
        }
        Ok(())
    }
}

/// One sample as the trace records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Its parameters.
    pub xi: Vec<f64>,
    /// Its log-weight when accepted.
    pub log_weight: Option<f64>,
    /// Its rejection reason when rejected.
    pub rejection: Option<String>,
}

/// What one iteration did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationTrace {
    /// Iteration index `t`.
    pub iteration: usize,
    /// `J_t = -(1/M) sum_j l_j`.
    pub cost: f64,
    /// Samples accepted (`M`).
    pub accepted: usize,
    /// Rejections by reason in this iteration.
    pub rejected: BTreeMap<String, usize>,
    /// Highest log-weight of this iteration.
    pub best_log_weight: f64,
    /// Surrogate mean after the update.
    pub mean: Vec<f64>,
    /// Diagonal term added in this iteration.
    pub lambda: f64,
    /// Every sample drawn, when `record_samples` is set.
    pub samples: Option<Vec<SampleRecord>>,
}

/// The planner's answer for one action.
#[derive(Clone, Debug, PartialEq)]
pub struct CemResult {
    /// The best accepted sample of all iterations: the one of the highest log-weight of
    /// those whose rollout achieves the action ([`Problem::achieves`]), when any does.
    pub best: Vec<f64>,
    /// Its log-weight.
    pub best_log_weight: f64,
    /// Its score terms.
    pub best_score: Score,
    /// The final surrogate.
    pub surrogate: Surrogate,
    /// The final surrogate's mean and its evaluation (a rejection when infeasible).
    pub mean: Vec<f64>,
    /// Score of the final mean, or why it was rejected.
    pub mean_score: std::result::Result<Score, Rejection>,
    /// One entry per iteration run.
    pub trace: Vec<IterationTrace>,
    /// Rejections by reason over the whole action.
    pub rejected: BTreeMap<String, usize>,
}

impl CemResult {
    /// The cost curve `J_t`.
    pub fn costs(&self) -> Vec<f64> {
        self.trace.iter().map(|t| t.cost).collect()
    }
}

/// Plans one action of `problem` against `objective`, starting from `init`; rollouts run
/// in parallel on rayon's current pool.
pub fn optimize<P: Problem>(
    problem: &P,
    objective: &Objective<'_>,
    init: Surrogate,
    config: &CemConfig,
) -> Result<CemResult> {
    let mut ev = ProblemEvaluator {
        problem,
        objective: *objective,
        use_goal: config.beta != 0.0,
    };
    optimize_with(&mut ev, init, config)
}

struct ProblemEvaluator<'a, P> {
    problem: &'a P,
    objective: Objective<'a>,
    use_goal: bool,
}

impl<P: Problem> ProblemEvaluator<'_, P> {
    fn score_one(
        &self,
        xi: &[f64],
        steps: &mut Vec<f64>,
        lls: &mut Vec<f64>,
    ) -> Result<std::result::Result<Score, Rejection>> {
        let r = match self.problem.rollout(xi) {
            Ok(r) => r,
            Err(rej) => return Ok(Err(rej)),
        };
        let achieves = self.problem.achieves(&r);
        let skill = self.objective.skill;
        let nf = skill.n_features();
        steps.clear();
        self.problem.step_features(&r, steps);
        if steps.is_empty() || steps.len() % nf != 0 {
            return Err(Error::Problem(format!(
                "rollout produced {} step feature values: not a positive multiple of skill {:?}'s {nf} features",
                steps.len(),
                skill.action()
            )));
        }
        lls.clear();
        skill.log_pdf_rows_unchecked(steps, lls);
        let goal = match (self.objective.goal, self.use_goal) {
            (Some(g), true) => {
                steps.clear();
                self.problem.goal_features(&r, steps);
                if steps.len() != g.n_features() {
                    return Err(Error::Problem(format!(
                        "rollout produced {} goal feature values; goal skill {:?} has {}",
                        steps.len(),
                        g.action(),
                        g.n_features()
                    )));
                }
                g.log_pdf_unchecked(steps)
            }
            _ => 0.0,
        };
        Ok(Ok(Score {
            achieves,
            ..Score::from_steps(lls, goal)
        }))
    }
}

impl<P: Problem> Evaluator for ProblemEvaluator<'_, P> {
    fn dim(&self) -> usize {
        self.problem.dim()
    }

    fn evaluate(
        &mut self,
        samples: &Rows<'_>,
        out: &mut Vec<std::result::Result<Score, Rejection>>,
    ) -> Result<()> {
        let this = &*self;
        let res: Vec<Result<std::result::Result<Score, Rejection>>> = (0..samples.n_rows())
            .into_par_iter()
            .map_init(
                || (Vec::new(), Vec::new()),
                |(steps, lls), i| this.score_one(samples.row(i), steps, lls),
            )
            .collect();
        for r in res {
            out.push(r?);
        }
        Ok(())
    }
}

/// Plans with a batch [`Evaluator`], starting from `init`.
pub fn optimize_with<E: Evaluator + ?Sized>(
    evaluator: &mut E,
    init: Surrogate,
    config: &CemConfig,
) -> Result<CemResult> {
    let d = evaluator.dim();
    if init.dim() != d {
        return Err(Error::Dimension {
            what: "initial surrogate dimension against the problem's".into(),
            expected: d,
            got: init.dim(),
        });
    }
    config.validate(d)?;
    let mut surrogate = init;
    let mut trace = Vec::with_capacity(config.n_iter);
    let mut draws = Draws::new(config, d);
    let mut best: Option<(f64, Vec<f64>, Score)> = None;
    let mut best_cost = f64::INFINITY;
    let mut stall = 0;
    for t in 0..config.n_iter {
        let it = draws.accepted_samples(evaluator, &surrogate.sampler()?, t)?;
        let m = it.scores.len();
        let cost = -it.log_weights.iter().sum::<f64>() / m as f64;
        let top = it
            .log_weights
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if top == f64::NEG_INFINITY {
            return Err(Error::ZeroLikelihood { iteration: t });
        }
        // The likeliest sample, of those that achieve the action (with a likelihood) when
        // any does.
        let achieves = |i: usize| it.scores[i].achieves && it.log_weights[i] > f64::NEG_INFINITY;
        let (j, best_lw) = it
            .log_weights
            .iter()
            .copied()
            .enumerate()
            .max_by(|a, b| achieves(a.0).cmp(&achieves(b.0)).then(a.1.total_cmp(&b.1)))
            .expect("m >= 2");
        // The best of all iterations: one that achieves over one that does not, then the
        // likelier (the iteration's `j` has a likelihood, so its `achieves` is its score's).
        let a = it.scores[j].achieves;
        if best
            .as_ref()
            .is_none_or(|b| (a && !b.2.achieves) || (a == b.2.achieves && best_lw > b.0))
        {
            best = Some((best_lw, it.xs[j * d..(j + 1) * d].to_vec(), it.scores[j]));
        }
        let weights = normalised_weights(&it.log_weights, config.elite_fraction);
        // Repeated products, not powi, whose precision differs between builds.
        let lambda = (0..t).fold(config.diag_initial, |l, _| l * config.diag_decay);
        surrogate = update(&surrogate, &Rows::new(&it.xs, d)?, &weights, config, lambda)?;
        trace.push(IterationTrace {
            iteration: t,
            cost,
            accepted: m,
            rejected: it.rejected,
            best_log_weight: top,
            mean: surrogate.mean().iter().copied().collect(),
            lambda,
            samples: it.records,
        });
        if let Some(tol) = config.tol {
            if cost < best_cost - tol {
                best_cost = cost;
                stall = 0;
            } else {
                stall += 1;
                if stall >= config.patience {
                    break;
                }
            }
        }
    }
    let mean: Vec<f64> = surrogate.mean().iter().copied().collect();
    let mut evals = Vec::with_capacity(1);
    evaluator.evaluate(&Rows::new(&mean, d)?, &mut evals)?;
    let mean_score = evals
        .pop()
        .ok_or_else(|| Error::Problem("evaluator returned no result for the mean".into()))?;
    let (best_log_weight, best, best_score) = best.expect("at least one iteration");
    Ok(CemResult {
        best,
        best_log_weight,
        best_score,
        surrogate,
        mean,
        mean_score,
        trace,
        rejected: draws.rejected_total,
    })
}

/// The accepted samples of one iteration.
struct Iteration {
    /// Row-major `M x d`.
    xs: Vec<f64>,
    scores: Vec<Score>,
    log_weights: Vec<f64>,
    rejected: BTreeMap<String, usize>,
    records: Option<Vec<SampleRecord>>,
}

/// Draw-reject-redraw bookkeeping over one action.
struct Draws<'c> {
    config: &'c CemConfig,
    d: usize,
    rejected_total: BTreeMap<String, usize>,
    n_rejected: usize,
    /// Samples looked at and accepted so far in this iteration, to size its next batch.
    n_taken: usize,
    n_taken_ok: usize,
    /// The acceptance rate of the last iteration, to size the first batch of the next.
    last_rate: Option<f64>,
}

/// The share of the expected draws a batch takes: the `need`-th acceptance is expected
/// after `need / rate` draws, and every draw past it is rolled out for nothing, so a batch
/// stops short of it and a second, smaller one finishes (on the arm tasks, 7% of the
/// rollouts wasted against 18% with whole batches, at 1.5 times the batches).
const BATCH_SHARE: f64 = 0.7;

impl<'c> Draws<'c> {
    fn new(config: &'c CemConfig, d: usize) -> Self {
        Self {
            config,
            d,
            rejected_total: BTreeMap::new(),
            n_rejected: 0,
            n_taken: 0,
            n_taken_ok: 0,
            last_rate: None,
        }
    }

    /// Draws samples `0, 1, 2, ...` of iteration `t` from their own streams and takes them
    /// in index order until `M` are accepted. Batches are sized by the acceptance rate of
    /// this iteration so far (of the last one for its first batch; the surrogate, and with
    /// it the rate, moves from iteration to iteration); which samples count does not depend
    /// on that guess, only how many rollouts are wasted past the `M`-th acceptance.
    fn accepted_samples<E: Evaluator + ?Sized>(
        &mut self,
        evaluator: &mut E,
        sampler: &Sampler,
        t: usize,
    ) -> Result<Iteration> {
        let (cfg, d, m) = (self.config, self.d, self.config.n_samples);
        let mut it = Iteration {
            xs: Vec::with_capacity(m * d),
            scores: Vec::with_capacity(m),
            log_weights: Vec::with_capacity(m),
            rejected: BTreeMap::new(),
            records: cfg.record_samples.then(Vec::new),
        };
        let mut evals = Vec::new();
        let mut next = 0usize;
        (self.n_taken, self.n_taken_ok) = (0, 0);
        while it.scores.len() < m {
            let need = m - it.scores.len();
            let rate = if self.n_taken > 0 {
                self.n_taken_ok as f64 / self.n_taken as f64
            } else {
                self.last_rate.unwrap_or(1.0)
            };
            let expected = need as f64 / rate.max(0.05);
            let batch = ((BATCH_SHARE * expected).ceil() as usize).clamp(need, 20 * m);
            let mut batch_x = vec![0.0; batch * d];
            for (b, row) in batch_x.chunks_exact_mut(d).enumerate() {
                let s = rng::stream(cfg.seed, cfg.action_index, t as u64, (next + b) as u64);
                sampler.draw(s, row);
            }
            let rows = Rows::new(&batch_x, d)?;
            evals.clear();
            evaluator.evaluate(&rows, &mut evals)?;
            if evals.len() != batch {
                return Err(Error::Problem(format!(
                    "evaluator returned {} results for {batch} samples",
                    evals.len()
                )));
            }
            for (b, e) in evals.drain(..).enumerate() {
                if it.scores.len() == m {
                    break;
                }
                self.take(&mut it, rows.row(b), e, t, next + b)?;
            }
            next += batch;
        }
        self.last_rate = Some(m as f64 / self.n_taken as f64);
        Ok(it)
    }

    fn take(
        &mut self,
        it: &mut Iteration,
        xi: &[f64],
        e: std::result::Result<Score, Rejection>,
        t: usize,
        sample: usize,
    ) -> Result<()> {
        let cfg = self.config;
        self.n_taken += 1;
        let (log_weight, rejection) = match e {
            Ok(s) => {
                let lw = s.log_weight(cfg.weighting, cfg.beta);
                if lw.is_nan() || lw == f64::INFINITY {
                    return Err(Error::BadScore {
                        iteration: t,
                        sample,
                        value: lw,
                    });
                }
                self.n_taken_ok += 1;
                it.xs.extend_from_slice(xi);
                it.scores.push(s);
                it.log_weights.push(lw);
                (Some(lw), None)
            }
            Err(rej) => {
                let reason = rej.reason.into_owned();
                *it.rejected.entry(reason.clone()).or_default() += 1;
                *self.rejected_total.entry(reason.clone()).or_default() += 1;
                self.n_rejected += 1;
                (None, Some(reason))
            }
        };
        if let Some(r) = it.records.as_mut() {
            r.push(SampleRecord {
                xi: xi.to_vec(),
                log_weight,
                rejection,
            });
        }
        if self.n_rejected >= cfg.max_rejections {
            return Err(Error::Infeasible {
                action: cfg.action_index as usize,
                iteration: t,
                accepted: it.scores.len(),
                budget: cfg.max_rejections,
                rejected: std::mem::take(&mut self.rejected_total),
            });
        }
        Ok(())
    }
}

/// `w_j = exp(l_j - logsumexp(l))` over all samples, or over the best `ceil(rho M)`.
pub fn normalised_weights(log_weights: &[f64], elite_fraction: Option<f64>) -> Vec<f64> {
    let m = log_weights.len();
    let keep: Vec<bool> = match elite_fraction {
        None => vec![true; m],
        Some(rho) => {
            let n_elite = ((rho * m as f64).ceil() as usize).clamp(1, m);
            let mut order: Vec<usize> = (0..m).collect();
            order.sort_by(|&a, &b| log_weights[b].total_cmp(&log_weights[a]).then(a.cmp(&b)));
            let mut k = vec![false; m];
            order[..n_elite].iter().for_each(|&i| k[i] = true);
            k
        }
    };
    let kept: Vec<f64> = (0..m)
        .filter(|&i| keep[i])
        .map(|i| log_weights[i])
        .collect();
    let lse = logsumexp(&kept);
    (0..m)
        .map(|i| {
            if keep[i] {
                (log_weights[i] - lse).exp()
            } else {
                0.0
            }
        })
        .collect()
}

fn update(
    s: &Surrogate,
    xs: &Rows<'_>,
    w: &[f64],
    config: &CemConfig,
    lambda: f64,
) -> Result<Surrogate> {
    let d = xs.n_cols();
    let a = config.alpha;
    let am = config.alpha_mean.unwrap_or(a);
    let diag = |i: usize| lambda * config.param_scale.as_ref().map_or(1.0, |s| s[i] * s[i]);
    let blend =
        |mean: &DVector<f64>, cov: &DMatrix<f64>, mu_s: &DVector<f64>, sig_s: &DMatrix<f64>| {
            let mean = mean * (1.0 - am) + mu_s * am;
            let mut cov = cov * (1.0 - a) + sig_s * a;
            for i in 0..d {
                cov[(i, i)] += diag(i);
            }
            // Keep exact symmetry for the Cholesky factorisation.
            let cov = (&cov + cov.transpose()) * 0.5;
            (mean, cov)
        };
    match s {
        Surrogate::Gaussian { mean, cov } => {
            let mut mu_s = DVector::zeros(d);
            for (j, &wj) in w.iter().enumerate() {
                mu_s += DVector::from_column_slice(xs.row(j)) * wj;
            }
            let mut sig_s = DMatrix::zeros(d, d);
            for (j, &wj) in w.iter().enumerate() {
                if wj == 0.0 {
                    continue;
                }
                let diff = DVector::from_column_slice(xs.row(j)) - &mu_s;
                sig_s.ger(wj, &diff, &diff, 1.0);
            }
            let (mean, cov) = blend(mean, cov, &mu_s, &sig_s);
            Surrogate::gaussian(mean, cov)
        }
        Surrogate::Mixture(g) => {
            let star = g.weighted_em_step(xs, w, 1e-12)?;
            let k = g.n_components();
            let mut weights = Vec::with_capacity(k);
            let mut means = Vec::with_capacity(k);
            let mut covs = Vec::with_capacity(k);
            for c in 0..k {
                let (m, cv) = blend(
                    &g.means()[c],
                    &g.covariances()[c],
                    &star.means()[c],
                    &star.covariances()[c],
                );
                weights.push((1.0 - a) * g.weights()[c] + a * star.weights()[c]);
                means.push(m);
                covs.push(cv);
            }
            let s: f64 = weights.iter().sum();
            weights.iter_mut().for_each(|v| *v /= s);
            Ok(Surrogate::Mixture(GaussianMixture::new(
                weights, means, covs,
            )?))
        }
    }
}
