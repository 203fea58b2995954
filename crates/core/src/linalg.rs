//! Small dense helpers shared by the mixture and the planner.

use nalgebra::DMatrix;

/// `ln(2 pi)`.
pub(crate) const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// `log(sum(exp(v)))`, exact for a single finite maximum and `-inf` when every entry is.
pub(crate) fn logsumexp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY || !m.is_finite() {
        return m;
    }
    // The maximum's own term is exp(0) = 1 exactly, and a term far below it is exactly 0
    // (`exp_or_zero`): skipping those calls changes no bit.
    m + v
        .iter()
        .map(|&x| if x == m { 1.0 } else { exp_or_zero(x - m) })
        .sum::<f64>()
        .ln()
}

/// Below this, `exp` is exactly +0: the smallest subnormal is e^-744.44, and e^-745.14 is
/// already nearer 0 than it.
const EXP_ZERO_BELOW: f64 = -746.0;

/// `t.exp()`, bit for bit, without the library's slow underflow path for very negative `t`
/// (a mixture component far from the point: a fifth of a needle plan's exp calls).
#[inline]
pub(crate) fn exp_or_zero(t: f64) -> f64 {
    if t < EXP_ZERO_BELOW { 0.0 } else { t.exp() }
}

/// A Gaussian prepared for fast evaluation: the mean and the lower-triangular precision
/// factor `P = L^-1` (covariance `L L^T`) stored **column-major**, so that `z = P (x - mu)`
/// is a sequence of contiguous axpy updates.
#[derive(Clone, Debug)]
pub(crate) struct Prepared {
    pub(crate) mean: Vec<f64>,
    pub(crate) prec: Vec<f64>,
    /// `log|P| - d/2 ln(2 pi)`.
    pub(crate) log_norm: f64,
}

impl Prepared {
    /// Factorises `cov`; `None` when it is not positive definite.
    pub(crate) fn new(mean: &[f64], cov: &DMatrix<f64>) -> Option<Self> {
        let d = mean.len();
        let chol = cov.clone().cholesky()?;
        let l = chol.l();
        let prec_m = l.solve_lower_triangular(&DMatrix::identity(d, d))?;
        let mut log_det = 0.0;
        for i in 0..d {
            let p = prec_m[(i, i)];
            if !(p.is_finite() && p > 0.0) {
                return None;
            }
            log_det += p.ln();
        }
        // nalgebra is column-major already: copy the lower triangle, zeros above.
        let mut prec = vec![0.0; d * d];
        for b in 0..d {
            for a in b..d {
                prec[b * d + a] = prec_m[(a, b)];
            }
        }
        if prec.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some(Self {
            mean: mean.to_vec(),
            prec,
            log_norm: log_det - 0.5 * d as f64 * LN_2PI,
        })
    }

    /// Log-density at `x`; `z` is scratch of length `d`.
    #[inline]
    pub(crate) fn log_pdf(&self, x: &[f64], z: &mut [f64]) -> f64 {
        let d = self.mean.len();
        z.fill(0.0);
        for b in 0..d {
            let db = x[b] - self.mean[b];
            let col = &self.prec[b * d + b..b * d + d];
            for (za, &p) in z[b..].iter_mut().zip(col) {
                *za += p * db;
            }
        }
        let ssq: f64 = z.iter().map(|v| v * v).sum();
        self.log_norm - 0.5 * ssq
    }
}

/// Runs `f` with a scratch buffer of length `d`, on the stack when it is small.
#[inline]
pub(crate) fn with_scratch<R>(d: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    if d <= 64 {
        let mut buf = [0.0; 64];
        f(&mut buf[..d])
    } else {
        let mut buf = vec![0.0; d];
        f(&mut buf)
    }
}

impl Prepared {
    /// Log-densities of a block of `nb` points (row-major `nb x d` in `x`) into `out`.
    /// `diff` and `z` are scratch of at least `nb * d`. One GEMM `Z = (X - mu) P^T` does the
    /// work, which is several times faster than point-by-point triangular products.
    pub(crate) fn log_pdf_block(
        &self,
        x: &[f64],
        out: &mut [f64],
        diff: &mut [f64],
        z: &mut [f64],
    ) {
        let d = self.mean.len();
        let nb = out.len();
        center(x, &self.mean, &mut diff[..nb * d]);
        // P^T as row-major is P column-major: `prec` as stored.
        gemm(
            nb,
            d,
            d,
            &diff[..nb * d],
            (d, 1),
            &self.prec,
            (d, 1),
            0.0,
            &mut z[..nb * d],
            (d, 1),
        );
        for (o, zj) in out.iter_mut().zip(z.chunks_exact(d)) {
            *o = self.log_norm - 0.5 * zj.iter().map(|v| v * v).sum::<f64>();
        }
    }
}

/// `diff[j] = x[j] - mean` for every row `j`.
#[inline]
pub(crate) fn center(x: &[f64], mean: &[f64], diff: &mut [f64]) {
    for (dj, xj) in diff
        .chunks_exact_mut(mean.len())
        .zip(x.chunks_exact(mean.len()))
    {
        for ((t, &v), &m) in dj.iter_mut().zip(xj).zip(mean) {
            *t = v - m;
        }
    }
}

/// `C = A B + beta C` for an `m x k` A, `k x n` B and `m x n` C, each given with its
/// (row, column) strides.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f64],
    (rsa, csa): (usize, usize),
    b: &[f64],
    (rsb, csb): (usize, usize),
    beta: f64,
    c: &mut [f64],
    (rsc, csc): (usize, usize),
) {
    let last = |r: usize, c: usize, rs: usize, cs: usize| (r - 1) * rs + (c - 1) * cs;
    if m == 0 || n == 0 {
        return;
    }
    assert!(k == 0 || (last(m, k, rsa, csa) < a.len() && last(k, n, rsb, csb) < b.len()));
    assert!(last(m, n, rsc, csc) < c.len());
    // SAFETY: the asserts above keep every index matrixmultiply forms inside the slices;
    // `c` is borrowed mutably and so does not alias `a` or `b`.
    unsafe {
        matrixmultiply::dgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            rsa as isize,
            csa as isize,
            b.as_ptr(),
            rsb as isize,
            csb as isize,
            beta,
            c.as_mut_ptr(),
            rsc as isize,
            csc as isize,
        );
    }
}

/// A mixture prepared for evaluation, borrowed: components, log-weights, and the
/// standardiser `(mean, scale)` its inputs go through first, if any.
#[derive(Clone, Copy)]
pub(crate) struct MixtureView<'a> {
    pub(crate) comps: &'a [Prepared],
    pub(crate) log_weights: &'a [f64],
    pub(crate) standardize: Option<(&'a [f64], &'a [f64])>,
}

/// Largest dimension and component count the lane kernel keeps on the stack.
const LANE_MAX: usize = 32;

/// Whether the lane kernels take points of dimension `d` and `k` components.
pub(crate) fn lanes_fit(d: usize, k: usize) -> bool {
    d <= LANE_MAX && k <= LANE_MAX
}

/// `z = (x - mean) / scale`, entry by entry: a skill's standardiser.
#[inline]
pub(crate) fn standardize_into(mean: &[f64], scale: &[f64], x: &[f64], z: &mut [f64]) {
    for (((zi, xi), m), s) in z.iter_mut().zip(x).zip(mean).zip(scale) {
        *zi = (xi - m) / s;
    }
}

crate::simd::multiversion! {
    /// Log-densities of the mixture at the rows of `x` (row-major, `out.len()` rows),
    /// bit-identical to [`MixtureView::log_pdf_scalar`] row by row.
    pub(crate) fn mixture_log_pdf_rows(m: MixtureView<'_>, x: &[f64], out: &mut [f64]) = mixture_log_pdf_rows_kernel;
}

impl MixtureView<'_> {
    /// The log-density at one point: the standardiser, then per component
    /// `log w + log N`, then [`logsumexp`] over them (one component: no log-sum-exp).
    #[inline]
    pub(crate) fn log_pdf_scalar(&self, x: &[f64], z0: &mut [f64], z: &mut [f64]) -> f64 {
        let x = match self.standardize {
            Some((mean, scale)) => {
                standardize_into(mean, scale, x, z0);
                &*z0
            }
            None => x,
        };
        let k = self.comps.len();
        if k == 1 {
            return self.log_weights[0] + self.comps[0].log_pdf(x, z);
        }
        let mut lp = [0.0; 64];
        if k <= 64 {
            for c in 0..k {
                lp[c] = self.log_weights[c] + self.comps[c].log_pdf(x, z);
            }
            logsumexp(&lp[..k])
        } else {
            let v: Vec<f64> = (0..k)
                .map(|c| self.log_weights[c] + self.comps[c].log_pdf(x, z))
                .collect();
            logsumexp(&v)
        }
    }
}

/// [`mixture_log_pdf_rows`]: [`LANES`](crate::simd::LANES) rows at a time, one row per lane, each
/// lane doing the scalar code's operations in its order (so no lane sums across rows and
/// no multiply-add is fused); the last block repeats its last row in the spare lanes.
#[inline(always)]
fn mixture_log_pdf_rows_kernel(m: MixtureView<'_>, x: &[f64], out: &mut [f64]) {
    const L: usize = crate::simd::LANES;
    let n = out.len();
    let k = m.comps.len();
    let d = m.comps.first().map_or(0, |c| c.mean.len());
    if n == 0 {
        return;
    }
    if !lanes_fit(d, k) {
        let (mut z0, mut z) = (vec![0.0; d], vec![0.0; d]);
        for (o, row) in out.iter_mut().zip(x.chunks_exact(d)) {
            *o = m.log_pdf_scalar(row, &mut z0, &mut z);
        }
        return;
    }
    let mut z0 = [[0.0f64; L]; LANE_MAX];
    let mut db = [[0.0f64; L]; LANE_MAX];
    let mut lp = [[0.0f64; L]; LANE_MAX];
    for start in (0..n).step_by(L) {
        for l in 0..L {
            let r = (start + l).min(n - 1);
            let row = &x[r * d..r * d + d];
            match m.standardize {
                Some((mean, scale)) => {
                    for i in 0..d {
                        z0[i][l] = (row[i] - mean[i]) / scale[i];
                    }
                }
                None => {
                    for i in 0..d {
                        z0[i][l] = row[i];
                    }
                }
            }
        }
        for (c, comp) in m.comps.iter().enumerate() {
            for b in 0..d {
                let mb = comp.mean[b];
                for l in 0..L {
                    db[b][l] = z0[b][l] - mb;
                }
            }
            // Row a of z = P (x - mu), summed over b in the scalar code's order, in a
            // register rather than through memory.
            let mut ssq = [0.0; L];
            for a in 0..d {
                let mut za = [0.0; L];
                for (b, dbb) in db[..=a].iter().enumerate() {
                    let p = comp.prec[b * d + a];
                    for l in 0..L {
                        za[l] += p * dbb[l];
                    }
                }
                for l in 0..L {
                    ssq[l] += za[l] * za[l];
                }
            }
            for l in 0..L {
                lp[c][l] = m.log_weights[c] + (comp.log_norm - 0.5 * ssq[l]);
            }
        }
        for l in 0..(n - start).min(L) {
            out[start + l] = if k == 1 {
                lp[0][l]
            } else {
                let mut v = [0.0; LANE_MAX];
                for c in 0..k {
                    v[c] = lp[c][l];
                }
                logsumexp(&v[..k])
            };
        }
    }
}
