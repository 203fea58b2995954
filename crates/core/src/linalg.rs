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
    m + v.iter().map(|&x| (x - m).exp()).sum::<f64>().ln()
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
