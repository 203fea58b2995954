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
//! The E-step (densities, responsibilities and the M-step's sums in one pass), the
//! covariance scatter and the k-means distances are lane kernels compiled for each
//! instruction set ([`crate::simd`]), with every sum in a fixed order: a fit is the same, bit
//! for bit, on every instruction set and thread count up to 32 features and 32 components.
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
use crate::linalg::{Prepared, logsumexp, with_scratch};
use crate::rng;

/// Rows per parallel work item. Fixed, so that sums are formed in the same order on any
/// number of threads.
const CHUNK: usize = 256;
const _: () = assert!(
    CHUNK % crate::simd::LANES == 0,
    "a chunk is whole blocks of lanes"
);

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
    /// each sample assigned wholly to its nearest seed (scikit-learn's `"k-means++"` starts
    /// each component from its seed point alone).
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
        // On a worker of the pool, so that EM's many short parallel loops do not each
        // hand their work to the pool and wait (a fifth of a small fit's time).
        rayon::scope(|_| self.fit_here(x, sample_weight))
    }

    fn fit_here(&self, x: &Rows<'_>, sample_weight: Option<&[f64]>) -> Result<GaussianMixture> {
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
        let xp = FitRows::new(x);
        for restart in 0..restarts {
            let resp = match &self.init {
                Init::Responsibilities(r) => responsibilities_from(r, n, k)?,
                Init::KMeans | Init::KMeansPlusPlus => {
                    let mut rng = rng::stream(self.seed, rng::domain::GMM_INIT, restart as u64, 0);
                    let centres = kmeans_pp(x, &xp, sw.as_deref(), k, &mut rng);
                    let mut centres: Vec<Vec<f64>> =
                        centres.iter().map(|&i| x.row(i).to_vec()).collect();
                    if matches!(self.init, Init::KMeans) {
                        lloyd(x, &xp, sw.as_deref(), &mut centres, 100);
                    }
                    let mut resp = vec![0.0; n * k];
                    for (i, c) in assign(x, &xp, &centres).into_iter().enumerate() {
                        resp[i * k + c] = 1.0;
                    }
                    resp
                }
            };
            let fitted = self.run_em(x, &xp, sw.as_deref(), resp)?;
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
        xp: &FitRows,
        sw: Option<&[f64]>,
        mut resp: Vec<f64>,
    ) -> Result<GaussianMixture> {
        let mut reseeded = 0;
        let mut params = m_step(x, xp, sw, &resp, self.n_components, self.reg_covar);
        let mut prepared = prepare_or_reseed(x, &mut params, self.reg_covar, &mut reseeded)?;
        let mut lower_bound = f64::NEG_INFINITY;
        let mut lower_bounds = Vec::new();
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=self.max_iter {
            n_iter = it;
            let prev = lower_bound;
            let mom;
            (lower_bound, mom) = e_step(x, xp, sw, &params.log_weights(), &prepared, &mut resp);
            lower_bounds.push(lower_bound);
            params = m_step_with(x, xp, sw, &resp, mom, self.reg_covar);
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
fn kmeans_pp(
    x: &Rows<'_>,
    xp: &FitRows,
    sw: Option<&[f64]>,
    k: usize,
    rng: &mut rng::StreamRng,
) -> Vec<usize> {
    let n = x.n_rows();
    let first_p: Vec<f64> = potentials(n, sw, None).collect();
    let first = pick_proportional(&first_p, first_p.iter().sum(), rng);
    let mut centres = vec![first];
    let mut closest = nearest_centres(x, xp, x.row(first)).1;
    let trials = 2 + (k as f64).ln() as usize;
    while centres.len() < k {
        let p: Vec<f64> = potentials(n, sw, Some(&closest)).collect();
        let pot: f64 = p.iter().sum();
        let mut best: Option<(f64, usize, Vec<f64>)> = None;
        for _ in 0..trials {
            let cand = pick_proportional(&p, pot, rng);
            let mut new = nearest_centres(x, xp, x.row(cand)).1;
            new.iter_mut()
                .zip(&closest)
                .for_each(|(v, &c)| *v = c.min(*v));
            let pot_new: f64 = potentials(n, sw, Some(&new)).sum();
            if best.as_ref().is_none_or(|b| pot_new < b.0) {
                best = Some((pot_new, cand, new));
            }
        }
        let (_, cand, new) = best.expect("at least two trials");
        centres.push(cand);
        closest = new;
    }
    centres
}

/// The k-means++ potential of each of `n` samples: its weight (`sw`, 1 without) times its
/// squared distance to the nearest centre (`d2`; the weight alone without).
fn potentials<'a>(
    n: usize,
    sw: Option<&'a [f64]>,
    d2: Option<&'a [f64]>,
) -> impl Iterator<Item = f64> + 'a {
    (0..n).map(move |i| {
        let w = sw.map_or(1.0, |s| s[i]);
        d2.map_or(w, |d2| w * d2[i])
    })
}

/// An index drawn with probability proportional to `p` (whose sum is `total`); uniform
/// when `total` is 0 or NaN.
fn pick_proportional(p: &[f64], total: f64, rng: &mut rng::StreamRng) -> usize {
    let n = p.len();
    if total.is_nan() || total <= 0.0 {
        return rng.random_range(0..n);
    }
    let mut u = rng.random::<f64>() * total;
    for (i, &pi) in p.iter().enumerate() {
        u -= pi;
        if u < 0.0 {
            return i;
        }
    }
    (0..n).rev().find(|&i| p[i] > 0.0).unwrap_or(n - 1)
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum()
}

/// The nearest of `centres` (row-major `k x d`) to every sample, ties to the lowest
/// index, and the squared distance to it.
fn nearest_centres(x: &Rows<'_>, xp: &FitRows, centres: &[f64]) -> (Vec<usize>, Vec<f64>) {
    let (n, d) = (x.n_rows(), x.n_cols());
    let mut which = vec![0; n];
    let mut dist = vec![0.0; n];
    if let Some(lanes) = &xp.lanes {
        let isa = crate::simd::Isa::active();
        which
            .par_chunks_mut(CHUNK)
            .zip(dist.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(ch, (w, dd))| {
                crate::linalg::nearest_centre_rows(
                    isa,
                    centres,
                    d,
                    lanes.chunk_of(ch, CHUNK),
                    w,
                    dd,
                );
            });
        return (which, dist);
    }
    which
        .par_iter_mut()
        .zip(dist.par_iter_mut())
        .enumerate()
        .with_min_len(CHUNK)
        .for_each(|(i, (w, dd))| {
            let p = x.row(i);
            let mut best = (0, dist2(p, &centres[..d]));
            for (c, centre) in centres.chunks_exact(d).enumerate().skip(1) {
                let dc = dist2(p, centre);
                if dc.total_cmp(&best.1).is_lt() {
                    best = (c, dc);
                }
            }
            (*w, *dd) = best;
        });
    (which, dist)
}

/// The nearest centre of every sample (ties to the lowest index).
fn assign(x: &Rows<'_>, xp: &FitRows, centres: &[Vec<f64>]) -> Vec<usize> {
    nearest_centres(x, xp, &centres.concat()).0
}

/// Lloyd's iterations from `centres` until no assignment changes or `max_iter`; a centre
/// left without samples stays where it was.
fn lloyd(
    x: &Rows<'_>,
    xp: &FitRows,
    sw: Option<&[f64]>,
    centres: &mut [Vec<f64>],
    max_iter: usize,
) {
    let (k, d) = (centres.len(), x.n_cols());
    let mut labels = assign(x, xp, centres);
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
        let new = assign(x, xp, centres);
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

/// What the M-step needs of the responsibilities besides themselves: each component's
/// mass `n_k` and the weighted sum of the samples (`k x d`), added up per chunk and then
/// over the chunks in order.
struct Moments {
    mass: Vec<f64>,
    sums: Vec<f64>,
}

impl Moments {
    fn zero(k: usize, d: usize) -> Self {
        Self {
            mass: vec![0.0; k],
            sums: vec![0.0; k * d],
        }
    }

    fn add(&mut self, o: &Moments) {
        add_into(&mut self.mass, &o.mass);
        add_into(&mut self.sums, &o.sums);
    }
}

/// [`Moments`] of given responsibilities (row-major `n x k`).
fn moments(x: &Rows<'_>, sw: Option<&[f64]>, resp: &[f64], k: usize) -> Moments {
    let (n, d) = (x.n_rows(), x.n_cols());
    let partial: Vec<Moments> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|ch| {
            let mut m = Moments::zero(k, d);
            let xs = chunk_rows(x, ch);
            let rch = &resp[ch * CHUNK * k..ch * CHUNK * k + xs.len() / d * k];
            for (j, (xi, ri)) in xs.chunks_exact(d).zip(rch.chunks_exact(k)).enumerate() {
                let wi = sw.map_or(1.0, |s| s[ch * CHUNK + j]);
                for ((c, &rc), sxc) in ri.iter().enumerate().zip(m.sums.chunks_exact_mut(d)) {
                    let r = rc * wi;
                    m.mass[c] += r;
                    for (s, &v) in sxc.iter_mut().zip(xi) {
                        *s += r * v;
                    }
                }
            }
            m
        })
        .collect();
    let mut total = Moments::zero(k, d);
    partial.iter().for_each(|p| total.add(p));
    total
}

/// M-step from responsibilities (row-major `n x k`).
fn m_step(
    x: &Rows<'_>,
    xp: &FitRows,
    sw: Option<&[f64]>,
    resp: &[f64],
    k: usize,
    reg: f64,
) -> Params {
    m_step_with(x, xp, sw, resp, moments(x, sw, resp, k), reg)
}

/// The samples in the layouts the kernels read, made once per fit: each row padded with
/// zeros to a multiple of [`crate::linalg::SCATTER_PAD`] (the covariance scatter and the
/// M-step's sums), and in lanes (the E-step's densities and the k-means distances) when
/// the dimension fits the lane kernels.
struct FitRows {
    data: Vec<f64>,
    dp: usize,
    lanes: Option<crate::linalg::Lanes>,
}

impl FitRows {
    fn new(x: &Rows<'_>) -> Self {
        let d = x.n_cols();
        let dp = d.next_multiple_of(crate::linalg::SCATTER_PAD);
        let mut data = vec![0.0; x.n_rows() * dp];
        for (p, row) in data.chunks_exact_mut(dp).zip(x.as_slice().chunks_exact(d)) {
            p[..d].copy_from_slice(row);
        }
        let lanes =
            (d <= crate::linalg::LANE_MAX).then(|| crate::linalg::Lanes::new(x.as_slice(), d));
        Self { data, dp, lanes }
    }

    /// The rows of chunk `ch`.
    fn chunk(&self, ch: usize) -> &[f64] {
        let w = CHUNK * self.dp;
        &self.data[ch * w..((ch + 1) * w).min(self.data.len())]
    }
}

/// M-step from responsibilities and their [`Moments`].
fn m_step_with(
    x: &Rows<'_>,
    xp: &FitRows,
    sw: Option<&[f64]>,
    resp: &[f64],
    mom: Moments,
    reg: f64,
) -> Params {
    let d = x.n_cols();
    let n = x.n_rows();
    let k = mom.mass.len();
    let Moments { mass: nk, sums: sx } = mom;
    let total: f64 = match sw {
        Some(s) => s.iter().sum(),
        None => n as f64,
    };
    let means: Vec<Vec<f64>> = (0..k)
        .map(|c| sx[c * d..(c + 1) * d].iter().map(|s| s / nk[c]).collect())
        .collect();
    // Pass 2: covariances centred on the new means, per chunk and component
    // acc_c += (X - mu_c)^T diag(r_c) (X - mu_c), its upper triangle; rows padded to a
    // whole lane of columns with zeros.
    let dp = xp.dp;
    let isa = crate::simd::Isa::active();
    let partial: Vec<Vec<f64>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        // Scratch per job rather than per chunk: the kernel overwrites what it reads.
        .map_init(
            || vec![0.0; 2 * CHUNK * dp],
            |scratch, ch| {
                let xs = xp.chunk(ch);
                let nb = xs.len() / dp;
                let mut acc = vec![0.0; k * d * d];
                let mut mu = vec![0.0; dp];
                let mut r = vec![0.0; nb];
                let rch = &resp[ch * CHUNK * k..(ch * CHUNK + nb) * k];
                for c in 0..k {
                    mu[..d].copy_from_slice(&means[c]);
                    for (j, rj) in r.iter_mut().enumerate() {
                        *rj = match sw {
                            Some(s) => rch[j * k + c] * s[ch * CHUNK + j],
                            None => rch[j * k + c],
                        };
                    }
                    let a = &mut acc[c * d * d..(c + 1) * d * d];
                    crate::linalg::scatter_upper(isa, d, dp, xs, &mu, &r, a, scratch);
                }
                acc
            },
        )
        .collect();
    let mut acc = vec![0.0; k * d * d];
    for p in &partial {
        add_into(&mut acc, p);
    }
    let covs = (0..k)
        .map(|c| {
            let acc = &acc[c * d * d..(c + 1) * d * d];
            // The upper triangle mirrored: exactly symmetric, so a saved model always loads.
            DMatrix::from_fn(d, d, |a, b| {
                let v = acc[a.min(b) * d + a.max(b)] / nk[c];
                if a == b { v + reg } else { v }
            })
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
    if crate::linalg::lanes_fit(d, comps.len()) {
        let isa = crate::simd::Isa::active();
        crate::linalg::component_log_pdf_rows(isa, comps, log_w, xs, &mut lp);
        return lp;
    }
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

/// E-step: fills `resp` (row-major `n x k`) and returns the (weighted) mean log-likelihood
/// and the responsibilities' [`Moments`].
fn e_step(
    x: &Rows<'_>,
    xp: &FitRows,
    sw: Option<&[f64]>,
    log_w: &[f64],
    comps: &[Prepared],
    resp: &mut [f64],
) -> (f64, Moments) {
    let k = comps.len();
    let d = x.n_cols();
    let total: f64 = match sw {
        Some(s) => s.iter().sum(),
        None => x.n_rows() as f64,
    };
    if let (true, Some(lanes)) = (crate::linalg::lanes_fit(d, k), &xp.lanes) {
        let isa = crate::simd::Isa::active();
        let partial: Vec<(f64, Moments)> = resp
            .par_chunks_mut(CHUNK * k)
            .enumerate()
            .map(|(ch, rch)| {
                let xs = xp.chunk(ch);
                let w = sw.map(|s| &s[ch * CHUNK..ch * CHUNK + xs.len() / xp.dp]);
                let mut m = Moments::zero(k, d);
                let ll = crate::linalg::e_step_rows(
                    isa,
                    comps,
                    log_w,
                    lanes.chunk_of(ch, CHUNK),
                    xs,
                    xp.dp,
                    w,
                    rch,
                    &mut m.mass,
                    &mut m.sums,
                );
                (ll, m)
            })
            .collect();
        let mut mom = Moments::zero(k, d);
        let mut ll = 0.0;
        for (pl, pm) in &partial {
            ll += pl;
            mom.add(pm);
        }
        return (ll / total, mom);
    }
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
    let mom = moments(x, sw, resp, k);
    (partial.iter().sum::<f64>() / total, mom)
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

    /// The mixture of the other features given the features `dims` at `values`: each
    /// component's conditional Gaussian (`mu_a + S_ab S_bb^-1 (x_b - mu_b)`,
    /// `S_aa - S_ab S_bb^-1 S_ba`), weighted by its weight times its marginal density at
    /// `values` (Gaussian mixture regression). The other features keep their order.
    /// Errors: as [`GaussianMixture::marginal`], `values` not as long as `dims` or not
    /// finite, every feature given.
    ///
    /// ```
    /// use nalgebra::{DMatrix, DVector};
    /// use skillplan_core::gmm::GaussianMixture;
    /// let cov = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]);
    /// let g = GaussianMixture::new(vec![1.0], vec![DVector::from_vec(vec![1.0, 2.0])], vec![cov])
    ///     .unwrap();
    /// // x0 | x1 = 3: mean 1 + (1 / 2) (3 - 2) = 1.5, variance 4 - 1 / 2 = 3.5.
    /// let c = g.condition(&[1], &[3.0]).unwrap();
    /// assert!((c.means()[0][0] - 1.5).abs() < 1e-12);
    /// assert!((c.covariances()[0][(0, 0)] - 3.5).abs() < 1e-12);
    /// ```
    pub fn condition(&self, dims: &[usize], values: &[f64]) -> Result<GaussianMixture> {
        let given = self.marginal(dims)?;
        if values.len() != dims.len() {
            return Err(Error::Dimension {
                what: "conditioning values against dimensions".into(),
                expected: dims.len(),
                got: values.len(),
            });
        }
        check_finite_point("conditioning values", values)?;
        let rest: Vec<usize> = (0..self.n_features())
            .filter(|k| !dims.contains(k))
            .collect();
        if rest.is_empty() {
            return Err(Error::config(
                "dims",
                "every feature is given: nothing is left to condition",
            ));
        }
        let (na, nb) = (rest.len(), dims.len());
        // log w_c + log N(values; mu_b, S_bb), one row.
        let log_w = component_log_pdfs(values, nb, &given.log_weights, &given.comps);
        let mut means = Vec::with_capacity(self.n_components());
        let mut covs = Vec::with_capacity(self.n_components());
        for (c, (m, s)) in self.means.iter().zip(&self.covariances).enumerate() {
            let sab = DMatrix::from_fn(na, nb, |i, j| s[(rest[i], dims[j])]);
            let saa = DMatrix::from_fn(na, na, |i, j| s[(rest[i], rest[j])]);
            let diff = DVector::from_iterator(nb, dims.iter().zip(values).map(|(&k, v)| v - m[k]));
            // S_bb is a principal block of a positive definite matrix: positive definite.
            let chol = given.covariances[c].clone().cholesky().ok_or_else(|| {
                Error::config(
                    "covariances",
                    format!("component {c}'s block is not positive definite"),
                )
            })?;
            let gain = chol.solve(&sab.transpose()).transpose();
            means.push(DVector::from_iterator(na, rest.iter().map(|&k| m[k])) + &gain * &diff);
            let cov = saa - &gain * sab.transpose();
            covs.push((&cov + cov.transpose()) * 0.5);
        }
        let total = logsumexp(&log_w);
        let weights = log_w.iter().map(|l| (l - total).exp()).collect();
        GaussianMixture::new(weights, means, covs)
    }

    /// The mixture's mean, `sum_c w_c mu_c`.
    pub fn mean(&self) -> DVector<f64> {
        self.weights
            .iter()
            .zip(&self.means)
            .fold(DVector::zeros(self.n_features()), |acc, (w, m)| {
                acc + m * *w
            })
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
        let xp = FitRows::new(x);
        let (_, mom) = e_step(
            x,
            &xp,
            sw.as_deref(),
            &self.log_weights,
            &self.comps,
            &mut resp,
        );
        let mut params = m_step_with(x, &xp, sw.as_deref(), &resp, mom, reg_covar);
        let mut reseeded = 0;
        let prepared = prepare_or_reseed(x, &mut params, reg_covar, &mut reseeded)?;
        Ok(Self::from_parts(params, prepared))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_conditional_is_the_joint_over_the_marginal() {
        // p(x_a | x_b) = p(x_a, x_b) / p(x_b), with the given features 0 and 2 of 3.
        let cov = |v: [f64; 9]| DMatrix::from_row_slice(3, 3, &v);
        let g = GaussianMixture::new(
            vec![0.3, 0.7],
            vec![
                DVector::from_vec(vec![0.0, 1.0, -1.0]),
                DVector::from_vec(vec![2.0, -1.0, 0.5]),
            ],
            vec![
                cov([2.0, 0.5, 0.3, 0.5, 1.0, -0.2, 0.3, -0.2, 1.5]),
                cov([1.0, -0.4, 0.1, -0.4, 0.8, 0.3, 0.1, 0.3, 0.6]),
            ],
        )
        .unwrap();
        let (dims, xb) = ([0, 2], [1.2, -0.3]);
        let c = g.condition(&dims, &xb).unwrap();
        assert_eq!(c.n_features(), 1);
        let marginal = g.marginal(&dims).unwrap().log_pdf(&xb).unwrap();
        for xa in [-2.0, 0.0, 0.7, 3.0] {
            let joint = g.log_pdf(&[xb[0], xa, xb[1]]).unwrap();
            let got = c.log_pdf(&[xa]).unwrap();
            assert!(
                (got - (joint - marginal)).abs() < 1e-12,
                "{got} vs {}",
                joint - marginal
            );
        }
        assert!(g.condition(&[0, 1, 2], &[0.0; 3]).is_err());
        assert!(g.condition(&[0], &[0.0, 1.0]).is_err());
        assert!(g.condition(&[0], &[f64::NAN]).is_err());
    }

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
    fn lane_exp_is_within_two_ulp_of_exp() {
        let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
        let mut worst = 0;
        let mut t = -746.0;
        while t <= 0.0 {
            let mut lanes = [0.0; crate::simd::LANES];
            for (l, v) in lanes.iter_mut().enumerate() {
                *v = t - 1e-4 * l as f64;
            }
            let want: Vec<f64> = lanes.iter().map(|v| v.exp()).collect();
            crate::linalg::exp_nonpositive_lanes(&mut lanes);
            for (got, want) in lanes.iter().zip(&want) {
                // Subnormal results (below e^-708) keep fewer bits; compare them absolutely.
                if *want < f64::MIN_POSITIVE {
                    assert!((got - want).abs() <= 2.0 * 5e-324, "{got} vs {want}");
                } else {
                    worst = worst.max(ulps(*got, *want));
                }
            }
            t += 0.00731;
        }
        assert!(worst <= 2, "worst {worst} ulp");
        let mut edges = [
            0.0,
            -0.0,
            -746.5,
            -1e300,
            f64::NEG_INFINITY,
            -1e-300,
            -745.0,
            -1.0,
        ];
        crate::linalg::exp_nonpositive_lanes(&mut edges);
        assert_eq!(&edges[..5], &[1.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(edges[5], 1.0);
        assert!(edges[6] > 0.0 && edges[6] < 1e-323);
        assert!(ulps(edges[7], (-1.0f64).exp()) <= 2);
        let mut nan = [f64::NAN; crate::simd::LANES];
        crate::linalg::exp_nonpositive_lanes(&mut nan);
        assert!(nan.iter().all(|v| v.is_nan()));
    }

    /// Rows of a mixture in `d` dimensions, with a far-out point, and a mixture to score them.
    fn em_case(k: usize, d: usize, n: usize) -> (GaussianMixture, Vec<f64>, Vec<f64>) {
        let g = random_mixture(k, d, (k * 1000 + d) as u64);
        let mut rng = rng::stream(11, d as u64, k as u64, n as u64);
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        let mut x: Vec<f64> = (0..n * d).map(|_| 3.0 * normal()).collect();
        if n > 2 {
            x[d] = 40.0;
        }
        let w: Vec<f64> = (0..n).map(|i| 0.5 + (i % 3) as f64).collect();
        (g, x, w)
    }

    #[test]
    fn em_kernels_give_the_same_bits_on_every_instruction_set() {
        // The E-step (responsibilities, masses, sums, log-likelihood), the covariance
        // scatter and the k-means assignment, on every set this CPU has, against the
        // baseline; the scatter and the assignment also against their plain loops.
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        for (k, d) in [(1, 1), (3, 5), (3, 12), (2, 31), (5, 17)] {
            for n in [1, 7, 8, 9, 23, 300] {
                let (g, x, w) = em_case(k, d, n);
                let dp = d.next_multiple_of(crate::linalg::SCATTER_PAD);
                let mut xp = vec![0.0; n * dp];
                for (p, row) in xp.chunks_exact_mut(dp).zip(x.chunks_exact(d)) {
                    p[..d].copy_from_slice(row);
                }
                let lanes = crate::linalg::Lanes::new(&x, d);
                let lanes = lanes.chunk_of(0, n.next_multiple_of(crate::simd::LANES));
                let run_e = |isa| {
                    let (mut resp, mut mass, mut sums) =
                        (vec![0.0; n * k], vec![0.0; k], vec![0.0; k * d]);
                    let ll = crate::linalg::e_step_rows(
                        isa,
                        &g.comps,
                        &g.log_weights,
                        lanes,
                        &xp,
                        dp,
                        Some(&w),
                        &mut resp,
                        &mut mass,
                        &mut sums,
                    );
                    (ll.to_bits(), bits(&resp), bits(&mass), bits(&sums))
                };
                let mut mu = vec![0.0; dp];
                mu[..d].copy_from_slice(g.comps[0].mean.as_slice());
                let run_s = |isa| {
                    let mut acc = vec![0.0; d * d];
                    let mut scratch = vec![0.0; 2 * n * dp];
                    crate::linalg::scatter_upper(isa, d, dp, &xp, &mu, &w, &mut acc, &mut scratch);
                    bits(&acc)
                };
                let centres: Vec<f64> = x[..d.min(x.len())]
                    .iter()
                    .chain(g.comps.iter().flat_map(|c| c.mean.iter()))
                    .copied()
                    .collect();
                let run_c = |isa| {
                    let (mut which, mut dist) = (vec![0; n], vec![0.0; n]);
                    crate::linalg::nearest_centre_rows(
                        isa, &centres, d, lanes, &mut which, &mut dist,
                    );
                    (which, bits(&dist))
                };
                let base = crate::simd::Isa::Baseline;
                let (e0, s0, c0) = (run_e(base), run_s(base), run_c(base));
                for isa in crate::simd::Isa::available() {
                    let what = format!("k {k}, d {d}, n {n}, {}", isa.name());
                    assert_eq!(run_e(isa), e0, "E-step, {what}");
                    assert_eq!(run_s(isa), s0, "scatter, {what}");
                    assert_eq!(run_c(isa), c0, "nearest centre, {what}");
                }
                // The scatter is the plain sum over the rows in order, bit for bit.
                let mut want = vec![0.0; d * d];
                for a in 0..d {
                    for b in a..d {
                        let mut t = 0.0;
                        for (row, &r) in x.chunks_exact(d).zip(&w) {
                            t += (r * (row[a] - mu[a])) * (row[b] - mu[b]);
                        }
                        want[a * d + b] = t;
                    }
                }
                assert_eq!(
                    s0,
                    bits(&want),
                    "scatter against its loop, k {k}, d {d}, n {n}"
                );
                // The masses and sums are the plain sums over the rows in order of the
                // weighted responsibilities, bit for bit.
                let (mut want_mass, mut want_sums) = (vec![0.0; k], vec![0.0; k * d]);
                for (j, row) in x.chunks_exact(d).enumerate() {
                    for c in 0..k {
                        let r = f64::from_bits(e0.1[j * k + c]) * w[j];
                        want_mass[c] += r;
                        for (s, &v) in want_sums[c * d..(c + 1) * d].iter_mut().zip(row) {
                            *s += r * v;
                        }
                    }
                }
                assert_eq!(e0.2, bits(&want_mass), "masses, k {k}, d {d}, n {n}");
                assert_eq!(e0.3, bits(&want_sums), "sums, k {k}, d {d}, n {n}");
                // The assignment is the first nearest by `dist2`, bit for bit.
                for (i, row) in x.chunks_exact(d).enumerate() {
                    let dists: Vec<f64> = centres.chunks_exact(d).map(|c| dist2(row, c)).collect();
                    let best = (0..dists.len())
                        .min_by(|&a, &b| dists[a].total_cmp(&dists[b]))
                        .unwrap();
                    assert_eq!((c0.0[i], c0.1[i]), (best, dists[best].to_bits()), "row {i}");
                }
                // The E-step agrees with the scalar density and libm to rounding.
                let (ll, resp, mass, _) = e0;
                let mut want_ll = 0.0;
                let mut want_mass = vec![0.0; k];
                let mut z = vec![0.0; d];
                for (j, row) in x.chunks_exact(d).enumerate() {
                    let lp: Vec<f64> = (0..k)
                        .map(|c| g.log_weights[c] + g.comps[c].log_pdf(row, &mut z))
                        .collect();
                    let lse = logsumexp(&lp);
                    want_ll += w[j] * lse;
                    for c in 0..k {
                        let r = (lp[c] - lse).exp();
                        let got = f64::from_bits(resp[j * k + c]);
                        // The reference's own error grows with |lse| (its rounding).
                        let tol = 4.0 * f64::EPSILON * (1.0 + lse.abs());
                        assert!((got - r).abs() <= tol, "resp {got} vs {r}");
                        want_mass[c] += w[j] * r;
                    }
                }
                let ll = f64::from_bits(ll);
                assert!(
                    (ll - want_ll).abs() <= 1e-12 * want_ll.abs().max(1.0),
                    "{ll} vs {want_ll}"
                );
                for (got, want) in mass.iter().zip(&want_mass) {
                    let got = f64::from_bits(*got);
                    assert!(
                        (got - want).abs() <= 1e-12 * want.max(1.0),
                        "{got} vs {want}"
                    );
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
