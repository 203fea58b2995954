//! Full-covariance Gaussian mixtures in f64, fitted by expectation-maximisation.
//!
//! The vocabulary is scikit-learn's: [`GmmConfig`] holds `n_components`, `max_iter`, `tol`,
//! `reg_covar`, `n_init` and the seed; [`GaussianMixture`] is a fitted model with weights,
//! means and covariances, `score_samples`, `predict_proba`, `sample` and `bic`.
//!
//! The EM loop follows scikit-learn's step for step, so that started from the same
//! responsibilities both give the same per-iteration lower bounds: the M-step sets
//! `weights = n_k / n`, means, and covariances centred on the new means plus `reg_covar * I`;
//! the E-step is computed in log space with Cholesky factors; the lower bound of an iteration
//! is the mean log-likelihood under the parameters it started with; EM stops when the lower
//! bound changes by less than `tol`. Beyond scikit-learn: sample weights, and a component that
//! loses all its mass (or whose covariance cannot be factorised) is re-seeded on the
//! worst-explained point instead of aborting the fit.
//!
//! Data is passed as [`Rows`]: samples are rows, stored row-major, so each sample's features
//! are contiguous in the hot loops.
//!
//! ```
//! use skillplan_core::gmm::{GmmConfig, Rows};
//! // Two well separated clusters on a line.
//! let data: Vec<f64> = (0..200).map(|i| if i < 100 { i as f64 * 0.01 } else { 10.0 + i as f64 * 0.01 }).collect();
//! let x = Rows::new(&data, 1).unwrap();
//! let gmm = GmmConfig::new(2).seed(1).fit(&x, None).unwrap();
//! let mut means: Vec<f64> = gmm.means().iter().map(|m| m[0]).collect();
//! means.sort_by(f64::total_cmp);
//! assert!((means[0] - 0.495).abs() < 1e-6 && (means[1] - 11.495).abs() < 1e-6);
//! ```

use std::borrow::Cow;

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::linalg::{Prepared, center, gemm, logsumexp, with_scratch};
use crate::rng;

/// Rows per parallel work item. Fixed, so that sums are formed in the same order on any
/// number of threads.
const CHUNK: usize = 256;

/// Below this many rows, batch evaluation stays on the calling thread.
const PAR_MIN_ROWS: usize = 4096;

/// A row-major matrix of samples: `n_rows` samples of `n_cols` features each.
#[derive(Clone, Debug, PartialEq)]
pub struct Rows<'a> {
    data: Cow<'a, [f64]>,
    n_cols: usize,
}

impl<'a> Rows<'a> {
    /// Borrows `data` as rows of `n_cols` features.
    ///
    /// Fails when `n_cols` is zero or does not divide the length.
    pub fn new(data: &'a [f64], n_cols: usize) -> Result<Self> {
        Self::check(data.len(), n_cols)?;
        Ok(Self {
            data: Cow::Borrowed(data),
            n_cols,
        })
    }

    /// Takes ownership of `data` as rows of `n_cols` features.
    pub fn from_vec(data: Vec<f64>, n_cols: usize) -> Result<Rows<'static>> {
        Self::check(data.len(), n_cols)?;
        Ok(Rows {
            data: Cow::Owned(data),
            n_cols,
        })
    }

    fn check(len: usize, n_cols: usize) -> Result<()> {
        if n_cols == 0 {
            return Err(Error::Empty {
                what: "feature dimension",
            });
        }
        if len % n_cols != 0 {
            return Err(Error::Dimension {
                what: format!("data length {len} as rows of {n_cols} features (remainder)"),
                expected: 0,
                got: len % n_cols,
            });
        }
        Ok(())
    }

    /// Copies an `(n_samples, n_features)` nalgebra matrix.
    pub fn from_matrix(m: &DMatrix<f64>) -> Rows<'static> {
        let (n, d) = m.shape();
        let mut data = Vec::with_capacity(n * d);
        for i in 0..n {
            data.extend(m.row(i).iter());
        }
        Rows {
            data: Cow::Owned(data),
            n_cols: d.max(1),
        }
    }

    /// The `(n_samples, n_features)` nalgebra matrix.
    pub fn to_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.n_rows(), self.n_cols, &self.data)
    }

    /// Number of samples.
    pub fn n_rows(&self) -> usize {
        self.data.len() / self.n_cols
    }

    /// Number of features.
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Sample `i`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.n_cols..(i + 1) * self.n_cols]
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.data
    }

    /// The values, row-major, owned.
    pub fn into_vec(self) -> Vec<f64> {
        self.data.into_owned()
    }

    /// Fails on an empty matrix or a NaN/inf entry, naming `what`, the row and the column.
    pub fn check_finite(&self, what: &'static str) -> Result<()> {
        if self.n_rows() == 0 {
            return Err(Error::Empty { what });
        }
        if let Some(k) = crate::simd::first_non_finite(&self.data) {
            return Err(Error::NonFinite {
                what,
                row: k / self.n_cols,
                col: k % self.n_cols,
                value: self.data[k],
            });
        }
        Ok(())
    }
}

/// How EM starts.
#[derive(Clone, Debug, Default, PartialEq)]
#[non_exhaustive]
pub enum Init {
    /// k-means++ seeding refined by Lloyd's k-means iterations (until no assignment changes,
    /// at most 100), then each sample assigned wholly to its cluster: scikit-learn's
    /// default `"kmeans"`. Robust to clusters that k-means++ alone splits wrongly.
    #[default]
    KMeans,
    /// k-means++ seeding (greedy, `2 + ln k` candidates per centre, as scikit-learn), then
    /// each sample assigned wholly to its nearest seed: scikit-learn's `"k-means++"`.
    KMeansPlusPlus,
    /// Given responsibilities, `(n_samples, n_components)`, rows summing to one.
    Responsibilities(DMatrix<f64>),
}

/// Settings of an EM fit. Build with [`GmmConfig::new`] and the chained setters.
#[derive(Clone, Debug, PartialEq)]
pub struct GmmConfig {
    /// Number of mixture components `k`.
    pub n_components: usize,
    /// Iteration cap per restart.
    pub max_iter: usize,
    /// Convergence threshold on the change of the mean log-likelihood.
    pub tol: f64,
    /// Added to the diagonal of every covariance in every M-step.
    pub reg_covar: f64,
    /// Restarts; the one with the highest final lower bound is kept.
    pub n_init: usize,
    /// Seed of the initialisation streams.
    pub seed: u64,
    /// How each restart starts.
    pub init: Init,
}

impl Default for GmmConfig {
    fn default() -> Self {
        Self::new(1)
    }
}

impl GmmConfig {
    /// scikit-learn's defaults (`max_iter` 100, `tol` 1e-3, `reg_covar` 1e-6, one restart,
    /// k-means initialisation) and seed 0.
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            max_iter: 100,
            tol: 1e-3,
            reg_covar: 1e-6,
            n_init: 1,
            seed: 0,
            init: Init::KMeans,
        }
    }

    /// Sets the seed.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Sets the iteration cap.
    pub fn max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// Sets the convergence threshold.
    pub fn tol(mut self, tol: f64) -> Self {
        self.tol = tol;
        self
    }

    /// Sets the covariance floor.
    pub fn reg_covar(mut self, reg_covar: f64) -> Self {
        self.reg_covar = reg_covar;
        self
    }

    /// Sets the number of restarts.
    pub fn n_init(mut self, n_init: usize) -> Self {
        self.n_init = n_init;
        self
    }

    /// Sets the initialisation.
    pub fn init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }

    fn validate(&self) -> Result<()> {
        if self.n_components == 0 {
            return Err(Error::config("n_components", "must be at least 1"));
        }
        if self.n_init == 0 {
            return Err(Error::config("n_init", "must be at least 1"));
        }
        if !(self.tol >= 0.0 && self.tol.is_finite()) {
            return Err(Error::config(
                "tol",
                format!("must be finite and >= 0, got {}", self.tol),
            ));
        }
        if !(self.reg_covar >= 0.0 && self.reg_covar.is_finite()) {
            return Err(Error::config(
                "reg_covar",
                format!("must be finite and >= 0, got {}", self.reg_covar),
            ));
        }
        Ok(())
    }

    /// Fits a mixture to `x` (optionally weighted per sample) by EM.
    ///
    /// Errors: empty or non-finite data, fewer samples than components, bad weights,
    /// responsibilities of the wrong shape, or a covariance that stays singular.
    pub fn fit(&self, x: &Rows<'_>, sample_weight: Option<&[f64]>) -> Result<GaussianMixture> {
        self.validate()?;
        x.check_finite("data")?;
        let n = x.n_rows();
        let k = self.n_components;
        if n < k {
            return Err(Error::TooFewSamples {
                n_samples: n,
                n_components: k,
            });
        }
        let sw = check_weights(sample_weight, n)?;
        let mut best: Option<GaussianMixture> = None;
        let restarts = match self.init {
            Init::Responsibilities(_) => 1,
            Init::KMeans | Init::KMeansPlusPlus => self.n_init,
        };
        for restart in 0..restarts {
            let resp = match &self.init {
                Init::Responsibilities(r) => responsibilities_from(r, n, k)?,
                Init::KMeans | Init::KMeansPlusPlus => {
                    let mut rng = rng::stream(self.seed, rng::domain::GMM_INIT, restart as u64, 0);
                    let centres = kmeans_pp(x, sw.as_deref(), k, &mut rng);
                    let mut centres: Vec<Vec<f64>> =
                        centres.iter().map(|&i| x.row(i).to_vec()).collect();
                    if matches!(self.init, Init::KMeans) {
                        lloyd(x, sw.as_deref(), &mut centres, 100);
                    }
                    let mut resp = vec![0.0; n * k];
                    for (i, c) in assign(x, &centres).into_iter().enumerate() {
                        resp[i * k + c] = 1.0;
                    }
                    resp
                }
            };
            let fitted = self.run_em(x, sw.as_deref(), resp)?;
            let better = best
                .as_ref()
                .is_none_or(|b| fitted.fit.lower_bound > b.fit.lower_bound);
            if better {
                best = Some(fitted);
            }
        }
        Ok(best.expect("at least one restart"))
    }

    fn run_em(
        &self,
        x: &Rows<'_>,
        sw: Option<&[f64]>,
        mut resp: Vec<f64>,
    ) -> Result<GaussianMixture> {
        let mut reseeded = 0;
        let mut params = m_step(x, sw, &resp, self.n_components, self.reg_covar);
        let mut prepared = prepare_or_reseed(x, &mut params, self.reg_covar, &mut reseeded)?;
        let mut lower_bound = f64::NEG_INFINITY;
        let mut lower_bounds = Vec::new();
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=self.max_iter {
            n_iter = it;
            let prev = lower_bound;
            lower_bound = e_step(x, sw, &params.log_weights(), &prepared, &mut resp);
            lower_bounds.push(lower_bound);
            params = m_step(x, sw, &resp, self.n_components, self.reg_covar);
            prepared = prepare_or_reseed(x, &mut params, self.reg_covar, &mut reseeded)?;
            if (lower_bound - prev).abs() < self.tol {
                converged = true;
                break;
            }
        }
        let mut gmm = GaussianMixture::from_parts(params, prepared);
        gmm.fit = FitInfo {
            n_iter,
            converged,
            lower_bound,
            lower_bounds,
            reseeded,
        };
        Ok(gmm)
    }
}

/// Fails on a NaN or infinite entry of one point, naming `what` and the column.
pub(crate) fn check_finite_point(what: &'static str, x: &[f64]) -> Result<()> {
    match x.iter().position(|v| !v.is_finite()) {
        Some(j) => Err(Error::NonFinite {
            what,
            row: 0,
            col: j,
            value: x[j],
        }),
        None => Ok(()),
    }
}

fn check_weights(w: Option<&[f64]>, n: usize) -> Result<Option<Vec<f64>>> {
    let Some(w) = w else { return Ok(None) };
    if w.len() != n {
        return Err(Error::Dimension {
            what: "sample_weight length".into(),
            expected: n,
            got: w.len(),
        });
    }
    if let Some(i) = w.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(Error::config(
            "sample_weight",
            format!("entry {i} is {}; weights must be finite and >= 0", w[i]),
        ));
    }
    let total: f64 = w.iter().sum();
    if total <= 0.0 {
        return Err(Error::config("sample_weight", "weights sum to zero"));
    }
    Ok(Some(w.to_vec()))
}

fn responsibilities_from(r: &DMatrix<f64>, n: usize, k: usize) -> Result<Vec<f64>> {
    if r.nrows() != n || r.ncols() != k {
        return Err(Error::Dimension {
            what: format!(
                "initial responsibilities shape ({}, {}) against ({n}, {k})",
                r.nrows(),
                r.ncols()
            ),
            expected: n * k,
            got: r.len(),
        });
    }
    let mut out = vec![0.0; n * k];
    for i in 0..n {
        for c in 0..k {
            let v = r[(i, c)];
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::NonFinite {
                    what: "initial responsibilities (must be finite and >= 0)",
                    row: i,
                    col: c,
                    value: v,
                });
            }
            out[i * k + c] = v;
        }
        let s: f64 = out[i * k..(i + 1) * k].iter().sum();
        if (s - 1.0).abs() > 1e-6 {
            return Err(Error::config(
                "initial responsibilities",
                format!("row {i} sums to {s}, not 1"),
            ));
        }
    }
    Ok(out)
}

/// Greedy k-means++ seeding: the indices of `k` samples.
fn kmeans_pp(x: &Rows<'_>, sw: Option<&[f64]>, k: usize, rng: &mut rng::StreamRng) -> Vec<usize> {
    let n = x.n_rows();
    let w = |i: usize| sw.map_or(1.0, |s| s[i]);
    // Sample an index with probability proportional to p (falls back to uniform when p is 0).
    let pick = |p: &dyn Fn(usize) -> f64, total: f64, rng: &mut rng::StreamRng| -> usize {
        if total.is_nan() || total <= 0.0 {
            return rng.random_range(0..n);
        }
        let mut u = rng.random::<f64>() * total;
        for i in 0..n {
            u -= p(i);
            if u < 0.0 {
                return i;
            }
        }
        (0..n).rev().find(|&i| p(i) > 0.0).unwrap_or(n - 1)
    };
    let total_w: f64 = (0..n).map(w).sum();
    let first = pick(&w, total_w, rng);
    let mut centres = vec![first];
    let mut closest: Vec<f64> = (0..n).map(|i| dist2(x.row(i), x.row(first))).collect();
    let trials = 2 + (k as f64).ln() as usize;
    while centres.len() < k {
        let pot: f64 = (0..n).map(|i| w(i) * closest[i]).sum();
        let mut best: Option<(f64, usize, Vec<f64>)> = None;
        for _ in 0..trials {
            let cand = pick(&|i| w(i) * closest[i], pot, rng);
            let new: Vec<f64> = (0..n)
                .map(|i| closest[i].min(dist2(x.row(i), x.row(cand))))
                .collect();
            let p: f64 = (0..n).map(|i| w(i) * new[i]).sum();
            if best.as_ref().is_none_or(|b| p < b.0) {
                best = Some((p, cand, new));
            }
        }
        let (_, cand, new) = best.expect("at least two trials");
        centres.push(cand);
        closest = new;
    }
    centres
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

/// The nearest centre of every sample (ties to the lowest index).
fn assign(x: &Rows<'_>, centres: &[Vec<f64>]) -> Vec<usize> {
    (0..x.n_rows())
        .into_par_iter()
        .with_min_len(CHUNK)
        .map(|i| {
            let p = x.row(i);
            (0..centres.len())
                .min_by(|&a, &b| dist2(p, &centres[a]).total_cmp(&dist2(p, &centres[b])))
                .expect("k >= 1")
        })
        .collect()
}

/// Lloyd's iterations from `centres` until no assignment changes or `max_iter`; a centre
/// left without samples stays where it was.
fn lloyd(x: &Rows<'_>, sw: Option<&[f64]>, centres: &mut [Vec<f64>], max_iter: usize) {
    let (k, d) = (centres.len(), x.n_cols());
    let mut labels = assign(x, centres);
    for _ in 0..max_iter {
        let mut sum = vec![0.0; k * d];
        let mut mass = vec![0.0; k];
        for (i, &c) in labels.iter().enumerate() {
            let w = sw.map_or(1.0, |s| s[i]);
            mass[c] += w;
            for (s, v) in sum[c * d..(c + 1) * d].iter_mut().zip(x.row(i)) {
                *s += w * v;
            }
        }
        for c in 0..k {
            if mass[c] > 0.0 {
                for j in 0..d {
                    centres[c][j] = sum[c * d + j] / mass[c];
                }
            }
        }
        let new = assign(x, centres);
        if new == labels {
            break;
        }
        labels = new;
    }
}

/// Mixture parameters in the layout the loops use: means `k x d`, covariances `k` of `d x d`.
#[derive(Clone, Debug)]
struct Params {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covs: Vec<DMatrix<f64>>,
    /// Mass `n_k` of each component in the M-step that produced these parameters.
    mass: Vec<f64>,
}

impl Params {
    fn log_weights(&self) -> Vec<f64> {
        self.weights.iter().map(|w| w.ln()).collect()
    }
}

/// M-step from responsibilities (row-major `n x k`).
fn m_step(x: &Rows<'_>, sw: Option<&[f64]>, resp: &[f64], k: usize, reg: f64) -> Params {
    let d = x.n_cols();
    let n = x.n_rows();
    let w = |i: usize| sw.map_or(1.0, |s| s[i]);
    // Pass 1: masses and weighted sums, per chunk, then summed in chunk order.
    let partial: Vec<(Vec<f64>, Vec<f64>)> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|ch| {
            let mut nk = vec![0.0; k];
            let mut sx = vec![0.0; k * d];
            for i in ch * CHUNK..((ch + 1) * CHUNK).min(n) {
                let xi = x.row(i);
                for c in 0..k {
                    let r = resp[i * k + c] * w(i);
                    nk[c] += r;
                    for (s, &v) in sx[c * d..(c + 1) * d].iter_mut().zip(xi) {
                        *s += r * v;
                    }
                }
            }
            (nk, sx)
        })
        .collect();
    let mut nk = vec![0.0; k];
    let mut sx = vec![0.0; k * d];
    for (pn, ps) in &partial {
        add_into(&mut nk, pn);
        add_into(&mut sx, ps);
    }
    let total: f64 = match sw {
        Some(s) => s.iter().sum(),
        None => n as f64,
    };
    let means: Vec<Vec<f64>> = (0..k)
        .map(|c| sx[c * d..(c + 1) * d].iter().map(|s| s / nk[c]).collect())
        .collect();
    // Pass 2: covariances centred on the new means, one GEMM per chunk and component:
    // acc_c += (X - mu_c)^T diag(r_c) (X - mu_c).
    let partial: Vec<Vec<f64>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|ch| {
            let xs = chunk_rows(x, ch);
            let nb = xs.len() / d;
            let mut acc = vec![0.0; k * d * d];
            let mut diff = vec![0.0; nb * d];
            let mut rdiff = vec![0.0; nb * d];
            for c in 0..k {
                center(xs, &means[c], &mut diff);
                for (j, (rd, df)) in rdiff
                    .chunks_exact_mut(d)
                    .zip(diff.chunks_exact(d))
                    .enumerate()
                {
                    let i = ch * CHUNK + j;
                    let r = resp[i * k + c] * w(i);
                    for (a, b) in rd.iter_mut().zip(df) {
                        *a = r * b;
                    }
                }
                let a = &mut acc[c * d * d..(c + 1) * d * d];
                gemm(d, nb, d, &diff, (1, d), &rdiff, (d, 1), 1.0, a, (d, 1));
            }
            acc
        })
        .collect();
    let mut acc = vec![0.0; k * d * d];
    for p in &partial {
        add_into(&mut acc, p);
    }
    let covs = (0..k)
        .map(|c| {
            let mut m = DMatrix::from_row_slice(d, d, &acc[c * d * d..(c + 1) * d * d]) / nk[c];
            for i in 0..d {
                m[(i, i)] += reg;
            }
            // Exact symmetry, so that a saved model always loads (rounding leaves ulps).
            (&m + m.transpose()) * 0.5
        })
        .collect();
    Params {
        weights: nk.iter().map(|v| v / total).collect(),
        means,
        covs,
        mass: nk,
    }
}

/// The rows of chunk `ch`, row-major.
fn chunk_rows<'x>(x: &'x Rows<'_>, ch: usize) -> &'x [f64] {
    let d = x.n_cols();
    let s = x.as_slice();
    &s[ch * CHUNK * d..((ch + 1) * CHUNK * d).min(s.len())]
}

/// `log w_c + log N(x_j; c)` for a block of rows, component-major (`k x nb`).
fn component_log_pdfs(xs: &[f64], d: usize, log_w: &[f64], comps: &[Prepared]) -> Vec<f64> {
    let nb = xs.len() / d;
    let mut lp = vec![0.0; comps.len() * nb];
    let mut diff = vec![0.0; nb * d];
    let mut z = vec![0.0; nb * d];
    for (c, comp) in comps.iter().enumerate() {
        let out = &mut lp[c * nb..(c + 1) * nb];
        comp.log_pdf_block(xs, out, &mut diff, &mut z);
        out.iter_mut().for_each(|v| *v += log_w[c]);
    }
    lp
}

fn add_into(acc: &mut [f64], v: &[f64]) {
    for (a, b) in acc.iter_mut().zip(v) {
        *a += b;
    }
}

/// E-step: fills `resp` (row-major `n x k`) and returns the (weighted) mean log-likelihood.
fn e_step(
    x: &Rows<'_>,
    sw: Option<&[f64]>,
    log_w: &[f64],
    comps: &[Prepared],
    resp: &mut [f64],
) -> f64 {
    let k = comps.len();
    let d = x.n_cols();
    let partial: Vec<f64> = resp
        .par_chunks_mut(CHUNK * k)
        .enumerate()
        .map(|(ch, rch)| {
            let xs = chunk_rows(x, ch);
            let nb = xs.len() / d;
            let lp = component_log_pdfs(xs, d, log_w, comps);
            let mut ll = 0.0;
            let mut v = vec![0.0; k];
            for (j, r) in rch.chunks_exact_mut(k).enumerate() {
                for c in 0..k {
                    v[c] = lp[c * nb + j];
                }
                // One exp per component: r_c = exp(v_c - max) / sum.
                let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let mut sum = 0.0;
                for c in 0..k {
                    r[c] = crate::linalg::exp_or_zero(v[c] - m);
                    sum += r[c];
                }
                r.iter_mut().for_each(|x| *x /= sum);
                ll += sw.map_or(1.0, |s| s[ch * CHUNK + j]) * (m + sum.ln());
            }
            ll
        })
        .collect();
    let total: f64 = match sw {
        Some(s) => s.iter().sum(),
        None => x.n_rows() as f64,
    };
    partial.iter().sum::<f64>() / total
}

/// Factorises every covariance; a component with no mass or a singular covariance is
/// re-seeded on the sample farthest from every healthy mean, with the data's diagonal
/// covariance.
fn prepare_or_reseed(
    x: &Rows<'_>,
    params: &mut Params,
    reg: f64,
    reseeded: &mut usize,
) -> Result<Vec<Prepared>> {
    let k = params.weights.len();
    let d = x.n_cols();
    let total_mass: f64 = params.mass.iter().sum();
    let mut prepared: Vec<Option<Prepared>> = (0..k)
        .map(|c| {
            let healthy = params.mass[c] > 1e-12 * total_mass
                && params.means[c].iter().all(|v| v.is_finite());
            if healthy {
                Prepared::new(&params.means[c], &params.covs[c])
            } else {
                None
            }
        })
        .collect();
    if prepared.iter().all(Option::is_some) {
        return Ok(prepared.into_iter().map(Option::unwrap).collect());
    }
    let n = x.n_rows();
    let mean_all: Vec<f64> = (0..d)
        .map(|j| (0..n).map(|i| x.row(i)[j]).sum::<f64>() / n as f64)
        .collect();
    let var_all: Vec<f64> = (0..d)
        .map(|j| {
            (0..n)
                .map(|i| (x.row(i)[j] - mean_all[j]) * (x.row(i)[j] - mean_all[j]))
                .sum::<f64>()
                / n as f64
        })
        .collect();
    for c in 0..k {
        if prepared[c].is_some() {
            continue;
        }
        *reseeded += 1;
        let healthy: Vec<usize> = (0..k).filter(|&o| prepared[o].is_some()).collect();
        let far = (0..n)
            .max_by(|&a, &b| {
                let da = nearest(x.row(a), &healthy, &params.means);
                let db = nearest(x.row(b), &healthy, &params.means);
                da.total_cmp(&db)
            })
            .expect("n >= 1");
        params.means[c] = x.row(far).to_vec();
        params.covs[c] =
            DMatrix::from_diagonal(&DVector::from_iterator(d, var_all.iter().map(|v| v + reg)));
        params.weights[c] = 1.0 / k as f64;
        let p =
            Prepared::new(&params.means[c], &params.covs[c]).ok_or(Error::NotPositiveDefinite {
                component: c,
                reg_covar: reg,
            })?;
        prepared[c] = Some(p);
    }
    let s: f64 = params.weights.iter().sum();
    params.weights.iter_mut().for_each(|w| *w /= s);
    Ok(prepared.into_iter().map(Option::unwrap).collect())
}

fn nearest(p: &[f64], which: &[usize], means: &[Vec<f64>]) -> f64 {
    which
        .iter()
        .map(|&c| {
            p.iter()
                .zip(&means[c])
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
        })
        .fold(f64::INFINITY, f64::min)
}

/// What the fit did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FitInfo {
    /// EM iterations of the kept restart.
    pub n_iter: usize,
    /// Whether the kept restart met `tol` before `max_iter`.
    pub converged: bool,
    /// Final lower bound (mean log-likelihood at the start of the last iteration); minus
    /// infinity when no iteration ran (saved as `null`).
    #[serde(with = "neg_inf_as_null")]
    pub lower_bound: f64,
    /// Lower bound of every iteration of the kept restart.
    pub lower_bounds: Vec<f64>,
    /// Components re-seeded during the fit.
    pub reseeded: usize,
}

/// JSON has no infinities: minus infinity is written as `null`.
mod neg_inf_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub(super) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NEG_INFINITY))
    }
}

/// A fitted Gaussian mixture: `p(x) = sum_c w_c N(x; mu_c, Sigma_c)`.
///
/// Construct by [`GmmConfig::fit`], [`GaussianMixture::new`] or deserialisation (JSON:
/// `{"weights": [...], "means": [[...]], "covariances": [[[...]]]}`, plus the fit record).
/// The Cholesky factors are derived on construction, so a saved and loaded model gives
/// bit-identical log-densities.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "GmmDocument", into = "GmmDocument")]
pub struct GaussianMixture {
    weights: Vec<f64>,
    means: Vec<DVector<f64>>,
    covariances: Vec<DMatrix<f64>>,
    fit: FitInfo,
    log_weights: Vec<f64>,
    comps: Vec<Prepared>,
}

impl PartialEq for GaussianMixture {
    fn eq(&self, o: &Self) -> bool {
        self.weights == o.weights
            && self.means == o.means
            && self.covariances == o.covariances
            && self.fit == o.fit
    }
}

#[derive(Serialize, Deserialize)]
struct GmmDocument {
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
    #[serde(default)]
    fit: FitInfo,
}

impl TryFrom<GmmDocument> for GaussianMixture {
    type Error = Error;
    fn try_from(doc: GmmDocument) -> Result<Self> {
        let d = doc.means.first().map_or(0, Vec::len);
        let mut covs = Vec::with_capacity(doc.covariances.len());
        for (c, rows) in doc.covariances.iter().enumerate() {
            if rows.len() != d || rows.iter().any(|r| r.len() != d) {
                return Err(Error::Dimension {
                    what: format!("covariances[{c}] must be {d} x {d}"),
                    expected: d,
                    got: rows.len(),
                });
            }
            covs.push(DMatrix::from_fn(d, d, |i, j| rows[i][j]));
        }
        let means = doc
            .means
            .iter()
            .map(|m| DVector::from_column_slice(m))
            .collect();
        let mut g = GaussianMixture::new(doc.weights, means, covs)?;
        g.fit = doc.fit;
        Ok(g)
    }
}

impl From<GaussianMixture> for GmmDocument {
    fn from(g: GaussianMixture) -> Self {
        let d = g.n_features();
        GmmDocument {
            weights: g.weights,
            means: g
                .means
                .iter()
                .map(|m| m.iter().copied().collect())
                .collect(),
            covariances: g
                .covariances
                .iter()
                .map(|c| (0..d).map(|i| c.row(i).iter().copied().collect()).collect())
                .collect(),
            fit: g.fit,
        }
    }
}

impl GaussianMixture {
    /// A mixture from its parameters.
    ///
    /// Errors: no components, shapes that disagree, weights that are negative, non-finite or
    /// do not sum to one (within 1e-9), covariances that are not symmetric positive definite.
    pub fn new(
        weights: Vec<f64>,
        means: Vec<DVector<f64>>,
        covariances: Vec<DMatrix<f64>>,
    ) -> Result<Self> {
        let k = weights.len();
        if k == 0 {
            return Err(Error::Empty {
                what: "mixture weights",
            });
        }
        for (what, got) in [("means", means.len()), ("covariances", covariances.len())] {
            if got != k {
                return Err(Error::Dimension {
                    what: format!("number of {what} against weights"),
                    expected: k,
                    got,
                });
            }
        }
        let d = means[0].len();
        if d == 0 {
            return Err(Error::Empty {
                what: "mixture mean",
            });
        }
        if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(Error::config(
                "weights",
                format!("weight {i} is {}", weights[i]),
            ));
        }
        let s: f64 = weights.iter().sum();
        if (s - 1.0).abs() > 1e-9 {
            return Err(Error::config(
                "weights",
                format!("weights sum to {s}, not 1"),
            ));
        }
        for c in 0..k {
            if means[c].len() != d {
                return Err(Error::Dimension {
                    what: format!("means[{c}] length"),
                    expected: d,
                    got: means[c].len(),
                });
            }
            if covariances[c].shape() != (d, d) {
                return Err(Error::Dimension {
                    what: format!("covariances[{c}] size"),
                    expected: d,
                    got: covariances[c].nrows(),
                });
            }
            if means[c]
                .iter()
                .chain(covariances[c].iter())
                .any(|v| !v.is_finite())
            {
                return Err(Error::config(
                    "parameters",
                    format!("component {c} has a non-finite value"),
                ));
            }
            let cv = &covariances[c];
            let asym = (0..d)
                .flat_map(|i| (0..d).map(move |j| (i, j)))
                .any(|(i, j)| (cv[(i, j)] - cv[(j, i)]).abs() > 1e-12 * (1.0 + cv[(i, j)].abs()));
            if asym {
                return Err(Error::config(
                    "covariances",
                    format!("covariances[{c}] is not symmetric"),
                ));
            }
        }
        let comps = (0..k)
            .map(|c| {
                Prepared::new(means[c].as_slice(), &covariances[c]).ok_or(
                    Error::NotPositiveDefinite {
                        component: c,
                        reg_covar: 0.0,
                    },
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            log_weights: weights.iter().map(|w| w.ln()).collect(),
            weights,
            means,
            covariances,
            fit: FitInfo::default(),
            comps,
        })
    }

    fn from_parts(p: Params, comps: Vec<Prepared>) -> Self {
        Self {
            log_weights: p.log_weights(),
            weights: p.weights,
            means: p.means.into_iter().map(DVector::from_vec).collect(),
            covariances: p.covs,
            fit: FitInfo::default(),
            comps,
        }
    }

    /// The marginal mixture of the features `dims` (in that order): the same weights, each
    /// component's mean and covariance restricted to them (the closed form of integrating
    /// the other features out). Errors: no dims, a dim past the features, a repeated dim.
    ///
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use skillplan_core::gmm::GaussianMixture;
    /// let cov = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]);
    /// let g = GaussianMixture::new(vec![1.0], vec![DVector::from_vec(vec![1.0, 2.0])], vec![cov])
    ///     .unwrap();
    /// let m = g.marginal(&[1]).unwrap();
    /// // N(2, 2) at 2: -ln(sqrt(2 pi 2)).
    /// let want = -0.5 * (2.0 * std::f64::consts::PI * 2.0).ln();
    /// assert!((m.log_pdf(&[2.0]).unwrap() - want).abs() < 1e-12);
    /// ```
    pub fn marginal(&self, dims: &[usize]) -> Result<GaussianMixture> {
        let d = self.n_features();
        if dims.is_empty() {
            return Err(Error::Empty {
                what: "marginal dimensions",
            });
        }
        for (i, &k) in dims.iter().enumerate() {
            if k >= d {
                return Err(Error::Dimension {
                    what: "marginal dimension".into(),
                    expected: d,
                    got: k,
                });
            }
            if dims[..i].contains(&k) {
                return Err(Error::config(
                    "dims",
                    format!("dimension {k} appears twice in the marginal"),
                ));
            }
        }
        let means = self
            .means()
            .iter()
            .map(|m| DVector::from_iterator(dims.len(), dims.iter().map(|&k| m[k])))
            .collect();
        let covs = self
            .covariances()
            .iter()
            .map(|c| DMatrix::from_fn(dims.len(), dims.len(), |a, b| c[(dims[a], dims[b])]))
            .collect();
        GaussianMixture::new(self.weights().to_vec(), means, covs)
    }

    /// Number of components.
    pub fn n_components(&self) -> usize {
        self.weights.len()
    }

    /// Number of features.
    pub fn n_features(&self) -> usize {
        self.means[0].len()
    }

    /// Mixture weights.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Component means.
    pub fn means(&self) -> &[DVector<f64>] {
        &self.means
    }

    /// Component covariances.
    pub fn covariances(&self) -> &[DMatrix<f64>] {
        &self.covariances
    }

    /// What the fit did (default for a model built from parameters).
    pub fn fit_info(&self) -> &FitInfo {
        &self.fit
    }

    fn check_dim(&self, d: usize) -> Result<()> {
        if d != self.n_features() {
            return Err(Error::Dimension {
                what: "number of features".into(),
                expected: self.n_features(),
                got: d,
            });
        }
        Ok(())
    }

    /// Log-density of one point, checked.
    pub fn log_pdf(&self, x: &[f64]) -> Result<f64> {
        self.check_dim(x.len())?;
        check_finite_point("point", x)?;
        Ok(self.log_pdf_unchecked(x))
    }

    /// Log-density of one point whose length and finiteness the caller guarantees (the
    /// planner's hot path). A wrong length panics; a NaN gives NaN.
    #[inline]
    pub fn log_pdf_unchecked(&self, x: &[f64]) -> f64 {
        with_scratch(self.n_features(), |z| {
            self.view(None).log_pdf_scalar(x, &mut [], z)
        })
    }

    /// Log-densities of the rows of `x` (row-major, `n_features` columns; a partial last
    /// row is ignored) appended to `out`: the planner's per-step path, vectorised across
    /// rows and bit-identical to [`GaussianMixture::log_pdf_unchecked`] on each row (see
    /// [`crate::simd`]).
    ///
    /// ```
    /// use skillplan_core::gmm::{GaussianMixture, GmmConfig, Rows};
    /// let x = Rows::from_vec((0..40).map(|i| (i as f64 * 0.37).sin()).collect(), 2)?;
    /// let gmm = GmmConfig::new(2).seed(1).fit(&x, None)?;
    /// let mut out = Vec::new();
    /// gmm.log_pdf_rows_unchecked(x.as_slice(), &mut out);
    /// for (i, v) in out.iter().enumerate() {
    ///     assert_eq!(v.to_bits(), gmm.log_pdf_unchecked(x.row(i)).to_bits());
    /// }
    /// # Ok::<(), skillplan_core::Error>(())
    /// ```
    pub fn log_pdf_rows_unchecked(&self, x: &[f64], out: &mut Vec<f64>) {
        self.log_pdf_rows_with(None, x, out);
    }

    /// [`GaussianMixture::log_pdf_rows_unchecked`] of `(x - mean) / scale`.
    pub(crate) fn log_pdf_rows_with(
        &self,
        standardize: Option<(&[f64], &[f64])>,
        x: &[f64],
        out: &mut Vec<f64>,
    ) {
        let n = x.len() / self.n_features();
        let at = out.len();
        out.resize(at + n, 0.0);
        crate::linalg::mixture_log_pdf_rows(
            crate::simd::Isa::active(),
            self.view(standardize),
            &x[..n * self.n_features()],
            &mut out[at..],
        );
    }

    pub(crate) fn view<'a>(
        &'a self,
        standardize: Option<(&'a [f64], &'a [f64])>,
    ) -> crate::linalg::MixtureView<'a> {
        crate::linalg::MixtureView {
            comps: &self.comps,
            log_weights: &self.log_weights,
            standardize,
        }
    }

    /// Log-density of every sample (scikit-learn's `score_samples`); parallel for large
    /// batches, with the same bits as serial evaluation. Up to 32 features and components
    /// each row's value is also bit for bit [`GaussianMixture::log_pdf`]'s, on every
    /// instruction set (the lane kernel of [`crate::simd`]); beyond, GEMM blocks.
    pub fn score_samples(&self, x: &Rows<'_>) -> Result<Vec<f64>> {
        self.check_dim(x.n_cols())?;
        x.check_finite("data")?;
        let n = x.n_rows();
        let k = self.n_components();
        let d = self.n_features();
        let mut out = vec![0.0; n];
        if crate::linalg::lanes_fit(d, k) {
            let isa = crate::simd::Isa::active();
            let view = self.view(None);
            let block = |(ch, o): (usize, &mut [f64])| {
                crate::linalg::mixture_log_pdf_rows(isa, view, chunk_rows(x, ch), o);
            };
            if n < PAR_MIN_ROWS {
                out.chunks_mut(CHUNK).enumerate().for_each(block);
            } else {
                out.par_chunks_mut(CHUNK).enumerate().for_each(block);
            }
            return Ok(out);
        }
        let block = |(ch, o): (usize, &mut [f64])| {
            let lp = component_log_pdfs(chunk_rows(x, ch), d, &self.log_weights, &self.comps);
            let nb = o.len();
            let mut v = vec![0.0; k];
            for (j, oj) in o.iter_mut().enumerate() {
                for c in 0..k {
                    v[c] = lp[c * nb + j];
                }
                *oj = logsumexp(&v);
            }
        };
        if n < PAR_MIN_ROWS {
            out.chunks_mut(CHUNK).enumerate().for_each(block);
        } else {
            out.par_chunks_mut(CHUNK).enumerate().for_each(block);
        }
        Ok(out)
    }

    /// Mean log-likelihood of the samples (scikit-learn's `score`).
    pub fn score(&self, x: &Rows<'_>) -> Result<f64> {
        let s = self.score_samples(x)?;
        Ok(s.iter().sum::<f64>() / s.len() as f64)
    }

    /// Posterior probability of each component for each sample, row-major `n x k`.
    pub fn predict_proba(&self, x: &Rows<'_>) -> Result<Rows<'static>> {
        self.check_dim(x.n_cols())?;
        x.check_finite("data")?;
        let k = self.n_components();
        let n = x.n_rows();
        let mut out = vec![0.0; n * k];
        out.par_chunks_mut(CHUNK * k)
            .enumerate()
            .for_each(|(ch, o)| {
                let lp = component_log_pdfs(
                    chunk_rows(x, ch),
                    self.n_features(),
                    &self.log_weights,
                    &self.comps,
                );
                let nb = o.len() / k;
                for (j, r) in o.chunks_exact_mut(k).enumerate() {
                    for c in 0..k {
                        r[c] = lp[c * nb + j];
                    }
                    let lse = logsumexp(r);
                    r.iter_mut().for_each(|v| *v = (*v - lse).exp());
                }
            });
        Rows::from_vec(out, k)
    }

    /// Most probable component of each sample.
    pub fn predict(&self, x: &Rows<'_>) -> Result<Vec<usize>> {
        let p = self.predict_proba(x)?;
        Ok((0..p.n_rows())
            .map(|i| {
                let r = p.row(i);
                (0..r.len())
                    .max_by(|&a, &b| r[a].total_cmp(&r[b]))
                    .unwrap_or(0)
            })
            .collect())
    }

    /// Draws `n` samples with the stream `seed`; returns them (row-major `n x d`) with the
    /// component each came from.
    pub fn sample(&self, n: usize, seed: u64) -> (Rows<'static>, Vec<usize>) {
        let mut rng = rng::stream(seed, rng::domain::GMM_SAMPLE, 0, 0);
        let d = self.n_features();
        let chols: Vec<DMatrix<f64>> = self
            .covariances
            .iter()
            .map(|c| {
                c.clone()
                    .cholesky()
                    .map(|ch| ch.l())
                    .expect("checked positive definite")
            })
            .collect();
        let mut data = Vec::with_capacity(n * d);
        let mut labels = Vec::with_capacity(n);
        for _ in 0..n {
            let c = self.draw_component(&mut rng);
            let z = DVector::from_fn(d, |_, _| StandardNormal.sample(&mut rng));
            let x = &self.means[c] + &chols[c] * z;
            data.extend(x.iter());
            labels.push(c);
        }
        (Rows::from_vec(data, d).expect("d >= 1"), labels)
    }

    pub(crate) fn draw_component(&self, rng: &mut impl Rng) -> usize {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        for (c, w) in self.weights.iter().enumerate() {
            acc += w;
            if u < acc {
                return c;
            }
        }
        self.weights.len() - 1
    }

    /// Number of free parameters: `k d + k d (d + 1) / 2 + k - 1`.
    pub fn n_parameters(&self) -> usize {
        let (k, d) = (self.n_components(), self.n_features());
        k * d + k * d * (d + 1) / 2 + k - 1
    }

    /// Bayesian information criterion on `x` (lower is better).
    pub fn bic(&self, x: &Rows<'_>) -> Result<f64> {
        let s = self.score_samples(x)?;
        let n = s.len() as f64;
        Ok(-2.0 * s.iter().sum::<f64>() + self.n_parameters() as f64 * n.ln())
    }

    /// One weighted EM pass from this model: responsibilities under the current parameters,
    /// then the M-step with sample weights `w` (the mixture surrogate's update).
    pub fn weighted_em_step(&self, x: &Rows<'_>, w: &[f64], reg_covar: f64) -> Result<Self> {
        self.check_dim(x.n_cols())?;
        x.check_finite("samples")?;
        let sw = check_weights(Some(w), x.n_rows())?;
        let k = self.n_components();
        let mut resp = vec![0.0; x.n_rows() * k];
        e_step(x, sw.as_deref(), &self.log_weights, &self.comps, &mut resp);
        let mut params = m_step(x, sw.as_deref(), &resp, k, reg_covar);
        let mut reseeded = 0;
        let prepared = prepare_or_reseed(x, &mut params, reg_covar, &mut reseeded)?;
        Ok(Self::from_parts(params, prepared))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_blobs(n: usize) -> Rows<'static> {
        let mut rng = rng::stream(3, 0, 0, 0);
        let mut v = Vec::new();
        for i in 0..n {
            let c = if i % 2 == 0 { -5.0 } else { 5.0 };
            let a: f64 = StandardNormal.sample(&mut rng);
            let b: f64 = StandardNormal.sample(&mut rng);
            v.extend([c + a, 0.5 * b]);
        }
        Rows::from_vec(v, 2).unwrap()
    }

    /// A mixture of `k` random full-covariance components in `d` dimensions.
    fn random_mixture(k: usize, d: usize, seed: u64) -> GaussianMixture {
        let mut rng = rng::stream(seed, 1, 0, 0);
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        let weights: Vec<f64> = (0..k).map(|c| 1.0 + c as f64).collect();
        let total: f64 = weights.iter().sum();
        let means = (0..k)
            .map(|_| DVector::from_fn(d, |_, _| 2.0 * normal()))
            .collect();
        let covs = (0..k)
            .map(|_| {
                let a = DMatrix::from_fn(d, d, |_, _| normal());
                &a * a.transpose() + DMatrix::identity(d, d) * 0.1
            })
            .collect();
        GaussianMixture::new(weights.iter().map(|w| w / total).collect(), means, covs).unwrap()
    }

    #[test]
    fn exp_or_zero_is_exp_bit_for_bit() {
        // Densely through the underflow range (subnormal results from -708.4, zero below
        // -745.14) and the threshold, and the special values.
        let mut t = -800.0;
        while t < -700.0 {
            assert_eq!(
                crate::linalg::exp_or_zero(t).to_bits(),
                t.exp().to_bits(),
                "t = {t}"
            );
            t += 0.001;
        }
        for t in [
            f64::NEG_INFINITY,
            -746.0,
            -745.9999,
            -745.1332,
            -745.1333,
            -1e300,
            0.0,
            1.0,
            709.0,
        ] {
            assert_eq!(
                crate::linalg::exp_or_zero(t).to_bits(),
                t.exp().to_bits(),
                "t = {t}"
            );
        }
        assert!(crate::linalg::exp_or_zero(f64::NAN).is_nan());
    }

    #[test]
    fn row_kernels_give_the_scalar_bits_on_every_instruction_set() {
        // Dimensions below and above the lane kernel's stack limit, row counts that do and
        // do not fill the last block of lanes, points far out (a density of 0: -inf) too.
        for (k, d) in [(1, 1), (3, 5), (3, 12), (2, 31), (40, 3), (2, 33)] {
            let g = random_mixture(k, d, (k * 100 + d) as u64);
            let mut rng = rng::stream(7, d as u64, k as u64, 0);
            for n in [0, 1, 7, 8, 9, 23] {
                let mut x: Vec<f64> = (0..n * d)
                    .map(|_| 3.0 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
                    .collect();
                if n > 2 {
                    x[d] = 1e200;
                }
                let mean: Vec<f64> = (0..d).map(|i| 0.1 * i as f64).collect();
                let scale: Vec<f64> = (0..d).map(|i| 0.5 + 0.25 * i as f64).collect();
                for standardize in [None, Some((&mean[..], &scale[..]))] {
                    let view = g.view(standardize);
                    let (mut z0, mut z) = (vec![0.0; d], vec![0.0; d]);
                    let want: Vec<u64> = x
                        .chunks_exact(d)
                        .map(|r| view.log_pdf_scalar(r, &mut z0, &mut z).to_bits())
                        .collect();
                    for isa in crate::simd::Isa::available() {
                        let mut out = vec![f64::NAN; n];
                        crate::linalg::mixture_log_pdf_rows(isa, view, &x, &mut out);
                        let got: Vec<u64> = out.iter().map(|v| v.to_bits()).collect();
                        assert_eq!(got, want, "k {k}, d {d}, n {n}, {}", isa.name());
                    }
                }
            }
        }
    }

    #[test]
    fn score_samples_is_log_pdf_row_by_row() {
        // Serial and parallel sizes, dimensions on both sides of the lane kernel's limit
        // (beyond it the GEMM blocks agree to rounding only).
        for (k, d, n) in [(3, 12, 1000), (3, 12, 20_000), (2, 40, 300)] {
            let g = random_mixture(k, d, 11);
            let mut rng = rng::stream(2, 0, 0, 0);
            let x: Vec<f64> = (0..n * d)
                .map(|_| 2.0 * Distribution::<f64>::sample(&StandardNormal, &mut rng))
                .collect();
            let rows = Rows::new(&x, d).unwrap();
            let got = g.score_samples(&rows).unwrap();
            for (i, v) in got.iter().enumerate() {
                let want = g.log_pdf(rows.row(i)).unwrap();
                if d <= 32 {
                    assert_eq!(v.to_bits(), want.to_bits(), "k {k}, d {d}, row {i}");
                } else {
                    assert!((v - want).abs() <= 1e-9 * want.abs().max(1.0), "row {i}");
                }
            }
        }
    }

    #[test]
    fn scalar_mixture_density_is_the_sum_over_components() {
        // The reference the lane kernel is held to, against nalgebra's own algebra.
        let g = random_mixture(3, 4, 5);
        let x = [0.3, -1.0, 2.0, 0.5];
        let xv = DVector::from_row_slice(&x);
        let p: f64 = (0..3)
            .map(|c| {
                let cov = &g.covariances()[c];
                let diff = &xv - &g.means()[c];
                let q = (diff.transpose() * cov.clone().try_inverse().unwrap() * &diff)[0];
                g.weights()[c] * (-0.5 * q).exp()
                    / ((2.0 * std::f64::consts::PI).powi(4) * cov.determinant()).sqrt()
            })
            .sum();
        let lp = g.log_pdf(&x).unwrap();
        assert!((lp - p.ln()).abs() < 1e-10, "{lp} vs {}", p.ln());
    }

    #[test]
    fn single_gaussian_matches_closed_form() {
        // k = 1: EM's answer is the sample mean and the biased sample covariance + reg.
        let x = two_blobs(400);
        let g = GmmConfig::new(1).reg_covar(0.0).fit(&x, None).unwrap();
        let m = x.to_matrix();
        let mean = m.row_mean();
        let centred = DMatrix::from_fn(400, 2, |i, j| m[(i, j)] - mean[j]);
        let cov = centred.transpose() * &centred / 400.0;
        for j in 0..2 {
            assert!((g.means()[0][j] - mean[j]).abs() < 1e-12);
            for l in 0..2 {
                assert!((g.covariances()[0][(j, l)] - cov[(j, l)]).abs() < 1e-10);
            }
        }
        // Closed-form log-density of a 2D Gaussian at its mean.
        let det = cov.determinant();
        let at_mean = -(2.0 * std::f64::consts::PI).ln() - 0.5 * det.ln();
        let lp = g.log_pdf(&[mean[0], mean[1]]).unwrap();
        assert!((lp - at_mean).abs() < 1e-12, "{lp} vs {at_mean}");
    }

    #[test]
    fn sample_weights_equal_repetition() {
        // Weight 2 on a sample is the same as the sample appearing twice.
        let x = two_blobs(60);
        let mut rep = x.as_slice().to_vec();
        rep.extend_from_slice(&x.as_slice()[..20]);
        let rep = Rows::from_vec(rep, 2).unwrap();
        let mut w = vec![1.0; 60];
        w[..10].iter_mut().for_each(|v| *v = 2.0);
        let cfg = GmmConfig::new(1);
        let a = cfg.fit(&x, Some(&w)).unwrap();
        let b = cfg.fit(&rep, None).unwrap();
        assert!((&a.means()[0] - &b.means()[0]).norm() < 1e-12);
        assert!((&a.covariances()[0] - &b.covariances()[0]).norm() < 1e-12);
    }
}
