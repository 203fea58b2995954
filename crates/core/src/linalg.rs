//! Small dense helpers shared by the mixture and the planner.

use nalgebra::DMatrix;
use rayon::prelude::*;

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
pub(crate) const LANE_MAX: usize = 32;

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

/// Rows in blocks of [`LANES`](crate::simd::LANES), each block column by column, one row per
/// lane (`[block * d + column][lane]`); past the last row the last row is repeated, as
/// [`load_lanes`] does. Made once for data that the lane kernels read many times (EM's
/// iterations), so that each pass skips the transposition.
pub(crate) struct Lanes {
    data: Vec<LaneBlock>,
    d: usize,
}

/// One column of a block of lanes, on its own cache line: a vector load of it never
/// straddles two (a `Vec<[f64; 8]>` is only 16-byte aligned, and that cost more than
/// the transposition saved).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct LaneBlock([f64; crate::simd::LANES]);

const _: () = assert!(std::mem::size_of::<LaneBlock>() == 8 * crate::simd::LANES);

impl Lanes {
    /// The rows of `x` (row-major, `d` columns, `d <=` [`LANE_MAX`]) in lanes.
    pub(crate) fn new(x: &[f64], d: usize) -> Self {
        const L: usize = crate::simd::LANES;
        assert!((1..=LANE_MAX).contains(&d) && x.len() % d == 0);
        let n = x.len() / d;
        let mut data = vec![LaneBlock([0.0; L]); n.div_ceil(L) * d];
        // In parallel: a copy, the same whatever the threads, and otherwise the one serial
        // pass of a fit on two cores.
        data.par_chunks_mut(d)
            .enumerate()
            .with_min_len(64)
            .for_each_init(
                || [[0.0f64; L]; LANE_MAX],
                |z0, (b, block)| {
                    load_lanes(x, d, n, b * L, None, z0);
                    for (to, from) in block.iter_mut().zip(&z0[..d]) {
                        to.0 = *from;
                    }
                },
            );
        Self { data, d }
    }

    /// The blocks of the rows `chunk * rows..`, `rows` a multiple of the lanes.
    pub(crate) fn chunk_of(&self, chunk: usize, rows: usize) -> &[[f64; crate::simd::LANES]] {
        let w = rows / crate::simd::LANES * self.d;
        let blocks =
            &self.data[(chunk * w).min(self.data.len())..((chunk + 1) * w).min(self.data.len())];
        // SAFETY: `LaneBlock` is `repr(C)` around one `[f64; LANES]` of 64 bytes, so its
        // size is that array's and a slice of them is a slice of the arrays.
        unsafe { std::slice::from_raw_parts(blocks.as_ptr().cast(), blocks.len()) }
    }
}

/// Rows `start..start + L` of `x` (row-major, `n` rows of `d`) into lanes, standardised if
/// `standardize` is given; past the last row the last row is repeated.
#[inline(always)]
fn load_lanes(
    x: &[f64],
    d: usize,
    n: usize,
    start: usize,
    standardize: Option<(&[f64], &[f64])>,
    z0: &mut [[f64; crate::simd::LANES]; LANE_MAX],
) {
    for l in 0..crate::simd::LANES {
        let r = (start + l).min(n - 1);
        let row = &x[r * d..r * d + d];
        match standardize {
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
}

/// `lp[c][l] = log w_c + log N(z0[.][l]; c)` for every component: per lane the scalar
/// [`Prepared::log_pdf`]'s operations in its order. `db` is scratch (kept by the caller,
/// so that it is not cleared for every block of lanes).
#[inline(always)]
fn lanes_component_log_pdfs(
    comps: &[Prepared],
    log_weights: &[f64],
    d: usize,
    z0: &[[f64; crate::simd::LANES]],
    lp: &mut [[f64; crate::simd::LANES]; LANE_MAX],
    db: &mut [[f64; crate::simd::LANES]; LANE_MAX],
) {
    let z0 = &z0[..d];
    const L: usize = crate::simd::LANES;
    for (c, comp) in comps.iter().enumerate() {
        for b in 0..d {
            let mb = comp.mean[b];
            for l in 0..L {
                db[b][l] = z0[b][l] - mb;
            }
        }
        // Row a of z = P (x - mu), summed over b in the scalar code's order, in registers
        // rather than through memory; four rows at a time, so that four independent sums
        // are in flight instead of one chain of dependent adds.
        let mut ssq = [0.0; L];
        let mut a0 = 0;
        while a0 + Z_ROWS <= d {
            let mut z = [[0.0; L]; Z_ROWS];
            for (b, dbb) in db[..=a0].iter().enumerate() {
                let col = &comp.prec[b * d + a0..b * d + a0 + Z_ROWS];
                for t in 0..Z_ROWS {
                    for l in 0..L {
                        z[t][l] += col[t] * dbb[l];
                    }
                }
            }
            for b in a0 + 1..a0 + Z_ROWS {
                for t in b - a0..Z_ROWS {
                    let p = comp.prec[b * d + a0 + t];
                    for l in 0..L {
                        z[t][l] += p * db[b][l];
                    }
                }
            }
            for zt in &z {
                for l in 0..L {
                    ssq[l] += zt[l] * zt[l];
                }
            }
            a0 += Z_ROWS;
        }
        for a in a0..d {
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
            lp[c][l] = log_weights[c] + (comp.log_norm - 0.5 * ssq[l]);
        }
    }
}

/// Rows of `z = P (x - mu)` the lane kernel sums at once.
const Z_ROWS: usize = 4;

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
    let mut lp = [[0.0f64; L]; LANE_MAX];
    let mut db = [[0.0f64; L]; LANE_MAX];
    for start in (0..n).step_by(L) {
        load_lanes(x, d, n, start, m.standardize, &mut z0);
        lanes_component_log_pdfs(m.comps, m.log_weights, d, &z0, &mut lp, &mut db);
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

crate::simd::multiversion! {
    /// `lp[c * n + j] = log w_c + log N(x_j; c)` for the `n` rows of `x` (row-major),
    /// component-major; each value bit for bit the scalar `log_w[c] + Prepared::log_pdf`.
    /// Needs [`lanes_fit`].
    pub(crate) fn component_log_pdf_rows(comps: &[Prepared], log_w: &[f64], x: &[f64], lp: &mut [f64]) = component_log_pdf_rows_kernel;
}

#[inline(always)]
fn component_log_pdf_rows_kernel(comps: &[Prepared], log_w: &[f64], x: &[f64], lp: &mut [f64]) {
    const L: usize = crate::simd::LANES;
    let k = comps.len();
    let d = comps.first().map_or(0, |c| c.mean.len());
    let n = lp.len() / k.max(1);
    if n == 0 {
        return;
    }
    debug_assert!(lanes_fit(d, k));
    let mut z0 = [[0.0f64; L]; LANE_MAX];
    let mut lanes = [[0.0f64; L]; LANE_MAX];
    let mut db = [[0.0f64; L]; LANE_MAX];
    for start in (0..n).step_by(L) {
        load_lanes(x, d, n, start, None, &mut z0);
        lanes_component_log_pdfs(comps, log_w, d, &z0, &mut lanes, &mut db);
        for c in 0..k {
            for l in 0..(n - start).min(L) {
                lp[c * n + start + l] = lanes[c][l];
            }
        }
    }
}

/// `acc[a * d + b] += sum_j r_j (x_j - mu)_a (x_j - mu)_b` for `a <= b < d`: the upper
/// triangle of a component's weighted scatter, for rows `x` of stride `dp` (a multiple of
/// [`SCATTER_PAD`], at least `d`, the padding zero) and `mu` padded alike.
/// `scratch` holds at least `2 x.len()` values. Each entry is summed over the rows in
/// order, with separate multiplies and adds, whatever the tiling: the bits are the same
/// on every instruction set.
pub(crate) fn scatter_upper(
    isa: crate::simd::Isa,
    d: usize,
    dp: usize,
    x: &[f64],
    mu: &[f64],
    r: &[f64],
    acc: &mut [f64],
    scratch: &mut [f64],
) {
    // With AVX2 or AVX-512, a padded row of up to 8 or 12 columns keeps the whole upper
    // triangle's sums in 12 or 24 of the set's 16 or 32 registers over all the rows, and
    // nothing is written to scratch. Otherwise, tiles of 8 output rows keep 8 sums in
    // flight in 8 registers with AVX-512; narrower sets have half the registers, so 4.
    // SAFETY: an `Isa` other than the baseline comes from `Isa::available`, which found
    // the features on this CPU.
    #[cfg(target_arch = "x86_64")]
    if unsafe { resident::scatter(isa, d, dp, x, mu, r, acc) } {
        return;
    }
    match isa {
        crate::simd::Isa::Avx512 => scatter_upper_8(isa, d, dp, x, mu, r, acc, scratch),
        _ => scatter_upper_4(isa, d, dp, x, mu, r, acc, scratch),
    }
}

/// The covariance scatter with every sum in a register, for rows of up to 12 padded
/// columns. Written with the instruction set's 4-lane intrinsics: left to itself, the
/// compiler packs pairs of tiles into 8-lane registers and spends more on shuffling them
/// than on the products.
#[cfg(target_arch = "x86_64")]
mod resident {
    use std::arch::x86_64::*;

    use super::SCATTER_PAD as H;
    use crate::simd::Isa;

    /// [`super::scatter_upper`] for `dp` of 4, 8 (AVX2 or AVX-512) or 12 (AVX-512); false,
    /// and nothing done, for any other set or width.
    ///
    /// # Safety
    /// The CPU has `isa`'s features.
    pub(super) unsafe fn scatter(
        isa: Isa,
        d: usize,
        dp: usize,
        x: &[f64],
        mu: &[f64],
        r: &[f64],
        acc: &mut [f64],
    ) -> bool {
        // SAFETY (each call): the caller's promise, and the shapes are checked inside.
        unsafe {
            match (isa, dp) {
                (Isa::Avx512, 12) => avx512::<3, 6>(d, x, mu, r, acc),
                (Isa::Avx512, 8) => avx512::<2, 3>(d, x, mu, r, acc),
                (Isa::Avx512, 4) => avx512::<1, 1>(d, x, mu, r, acc),
                (Isa::Avx2, 8) => avx2::<2, 3>(d, x, mu, r, acc),
                (Isa::Avx2, 4) => avx2::<1, 1>(d, x, mu, r, acc),
                _ => return false,
            }
        }
        true
    }

    #[target_feature(enable = "avx512f,avx512vl")]
    unsafe fn avx512<const G: usize, const T: usize>(
        d: usize,
        x: &[f64],
        mu: &[f64],
        r: &[f64],
        acc: &mut [f64],
    ) {
        // SAFETY: AVX-512 VL has every AVX2 instruction, with 32 registers.
        unsafe { tiles::<G, T>(d, x, mu, r, acc) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn avx2<const G: usize, const T: usize>(
        d: usize,
        x: &[f64],
        mu: &[f64],
        r: &[f64],
        acc: &mut [f64],
    ) {
        // SAFETY: compiled for AVX2, which the caller's CPU has.
        unsafe { tiles::<G, T>(d, x, mu, r, acc) }
    }

    /// `G` groups of [`H`] columns; `T = G (G + 1) / 2` tiles of `H` rows by a group, on
    /// and above the diagonal, in order (row group `gi`, column group `gj >= gi`). Each
    /// entry is the sum over the rows in order of `(r_j (x_a - mu_a)) (x_b - mu_b)`, a
    /// multiply then an add, as in [`super::scatter_tiles`].
    #[inline(always)]
    unsafe fn tiles<const G: usize, const T: usize>(
        d: usize,
        x: &[f64],
        mu: &[f64],
        r: &[f64],
        acc: &mut [f64],
    ) {
        let dp = G * H;
        assert!(H == 4 && T == G * (G + 1) / 2 && d <= dp);
        assert!(x.len() == r.len() * dp && mu.len() == dp && acc.len() == d * d);
        // SAFETY: the loads read `dp` values of `mu` and of each row of `x`, and the
        // stores write the local arrays, in bounds by the asserts above.
        unsafe {
            let m: [__m256d; G] = std::array::from_fn(|g| _mm256_loadu_pd(mu.as_ptr().add(g * H)));
            let mut t = [[_mm256_setzero_pd(); H]; T];
            for (xj, &rj) in x.chunks_exact(dp).zip(r) {
                let rv = _mm256_set1_pd(rj);
                let mut v = [_mm256_setzero_pd(); G];
                // The weighted row through memory, read back one value per broadcast.
                let mut s = [[0.0f64; H]; G];
                for g in 0..G {
                    v[g] = _mm256_sub_pd(_mm256_loadu_pd(xj.as_ptr().add(g * H)), m[g]);
                    _mm256_storeu_pd(s[g].as_mut_ptr(), _mm256_mul_pd(rv, v[g]));
                }
                let mut tile = 0;
                for gi in 0..G {
                    for gj in gi..G {
                        for i in 0..H {
                            let sa = _mm256_set1_pd(s[gi][i]);
                            t[tile][i] = _mm256_add_pd(t[tile][i], _mm256_mul_pd(sa, v[gj]));
                        }
                        tile += 1;
                    }
                }
            }
            let mut tile = 0;
            for gi in 0..G {
                for gj in gi..G {
                    for i in 0..H {
                        let a = gi * H + i;
                        let mut row = [0.0f64; H];
                        _mm256_storeu_pd(row.as_mut_ptr(), t[tile][i]);
                        for (l, &tl) in row.iter().enumerate() {
                            let b = gj * H + l;
                            if a < d && b >= a && b < d {
                                acc[a * d + b] += tl;
                            }
                        }
                    }
                    tile += 1;
                }
            }
        }
    }
}

crate::simd::multiversion! {
    fn scatter_upper_8(d: usize, dp: usize, x: &[f64], mu: &[f64], r: &[f64], acc: &mut [f64], scratch: &mut [f64]) = scatter_tiles::<8>;
}

crate::simd::multiversion! {
    fn scatter_upper_4(d: usize, dp: usize, x: &[f64], mu: &[f64], r: &[f64], acc: &mut [f64], scratch: &mut [f64]) = scatter_tiles::<4>;
}

/// Row padding [`scatter_upper`] takes: half a lane, so that 12 features are padded to 12,
/// not 16 (a third of the products saved).
pub(crate) const SCATTER_PAD: usize = crate::simd::LANES / 2;

/// [`scatter_upper`] in tiles of `R` output rows by a lane of columns (half a lane for the
/// last columns when that is all they fill), each tile's accumulators in registers over
/// all the rows. The centred rows and their weighted copies are formed first, half a lane
/// at a time, into a scratch buffer of the chunk.
#[inline(always)]
fn scatter_tiles<const R: usize>(
    d: usize,
    dp: usize,
    x: &[f64],
    mu: &[f64],
    r: &[f64],
    acc: &mut [f64],
    scratch: &mut [f64],
) {
    const H: usize = SCATTER_PAD;
    debug_assert!(dp % H == 0 && dp >= d && x.len() == r.len() * dp && R % H == 0);
    debug_assert!(acc.len() == d * d && mu.len() == dp);
    let (v, s) = scratch[..2 * x.len()].split_at_mut(x.len());
    for (((vj, sj), xj), &rj) in v
        .chunks_exact_mut(dp)
        .zip(s.chunks_exact_mut(dp))
        .zip(x.chunks_exact(dp))
        .zip(r)
    {
        for b0 in (0..dp).step_by(H) {
            let xl: &[f64; H] = xj[b0..b0 + H].try_into().expect("half a lane");
            let ml: &[f64; H] = mu[b0..b0 + H].try_into().expect("half a lane");
            // In registers first: stored and read back, the lanes went one by one.
            let mut vl = [0.0f64; H];
            let mut sl = [0.0f64; H];
            for l in 0..H {
                vl[l] = xl[l] - ml[l];
                sl[l] = rj * vl[l];
            }
            vj[b0..b0 + H].copy_from_slice(&vl);
            sj[b0..b0 + H].copy_from_slice(&sl);
        }
    }
    // The last rows in a narrower tile when they fill at most half of one. A tile of R
    // rows at a0 fits the padded row: dp - a0 is a multiple of H and more than H.
    let mut a0 = 0;
    while a0 < d {
        if R > H && d - a0 <= H {
            scatter_rows::<H>(a0, d, dp, s, v, acc);
            a0 += H;
        } else {
            scatter_rows::<R>(a0, d, dp, s, v, acc);
            a0 += R;
        }
    }
}

/// Output rows `a0..a0 + R` of [`scatter_tiles`], from the diagonal on (tiles wholly below
/// it are skipped): a lane of columns at a time, half a lane for the last columns when
/// that is all they fill.
#[inline(always)]
fn scatter_rows<const R: usize>(
    a0: usize,
    d: usize,
    dp: usize,
    s: &[f64],
    v: &[f64],
    acc: &mut [f64],
) {
    const L: usize = crate::simd::LANES;
    let mut b0 = a0;
    while b0 < dp {
        if dp - b0 >= L {
            scatter_tile::<R, L>(a0, b0, d, dp, s, v, acc);
            b0 += L;
        } else {
            scatter_tile::<R, SCATTER_PAD>(a0, b0, d, dp, s, v, acc);
            b0 += SCATTER_PAD;
        }
    }
}

/// Output rows `a0..a0 + R` by columns `b0..b0 + W` of [`scatter_tiles`]: each entry the
/// sum over the rows in order.
#[inline(always)]
fn scatter_tile<const R: usize, const W: usize>(
    a0: usize,
    b0: usize,
    d: usize,
    dp: usize,
    s: &[f64],
    v: &[f64],
    acc: &mut [f64],
) {
    let mut t = [[0.0f64; W]; R];
    for (sj, vj) in s.chunks_exact(dp).zip(v.chunks_exact(dp)) {
        let vl: &[f64; W] = vj[b0..b0 + W].try_into().expect("a tile of columns");
        let sr: &[f64; R] = sj[a0..a0 + R].try_into().expect("a tile of rows");
        for i in 0..R {
            for l in 0..W {
                t[i][l] += sr[i] * vl[l];
            }
        }
    }
    for (i, ti) in t.iter().enumerate() {
        let a = a0 + i;
        if a >= d {
            break;
        }
        for (l, &tl) in ti.iter().enumerate() {
            let b = b0 + l;
            if b >= a && b < d {
                acc[a * d + b] += tl;
            }
        }
    }
}

crate::simd::multiversion! {
    /// EM's E-step over the rows of `x` (row-major, `dp` apart, padded with zeros as for
    /// [`scatter_upper`]; the same rows in [`Lanes`] in `lanes`): the responsibilities into
    /// `resp` (row-major `n x k`), with each row's weighted responsibilities added to `mass`
    /// (`k`) and to `sums` (`k x d`, the weighted sums of the rows) for the M-step; returns
    /// the sum over the rows of `w_j log p(x_j)`. Lanes of rows as in the density kernel, the
    /// masses and sums added row by row in order and the log-likelihood per lane, summed
    /// over the lanes in order at the end: the bits are the same on every instruction
    /// set. Needs [`lanes_fit`].
    pub(crate) fn e_step_rows(comps: &[Prepared], log_w: &[f64], lanes: &[[f64; crate::simd::LANES]], x: &[f64], dp: usize, w: Option<&[f64]>, resp: &mut [f64], mass: &mut [f64], sums: &mut [f64]) -> f64 = e_step_rows_kernel;
}

#[inline(always)]
fn e_step_rows_kernel(
    comps: &[Prepared],
    log_w: &[f64],
    lanes: &[[f64; crate::simd::LANES]],
    x: &[f64],
    dp: usize,
    w: Option<&[f64]>,
    resp: &mut [f64],
    mass: &mut [f64],
    sums: &mut [f64],
) -> f64 {
    const L: usize = crate::simd::LANES;
    let k = comps.len();
    let d = comps.first().map_or(0, |c| c.mean.len());
    let n = resp.len() / k.max(1);
    debug_assert!(lanes_fit(d, k) && x.len() == n * dp && sums.len() == k * d);
    debug_assert!(dp % SCATTER_PAD == 0 && dp >= d && dp <= LANE_MAX);
    assert_eq!(lanes.len(), n.div_ceil(L) * d, "the rows in lanes");
    let mut lp = [[0.0f64; L]; LANE_MAX];
    let mut db = [[0.0f64; L]; LANE_MAX];
    let mut ll = [0.0f64; L];
    for (start, z0) in (0..n).step_by(L).zip(lanes.chunks_exact(d.max(1))) {
        lanes_component_log_pdfs(comps, log_w, d, z0, &mut lp, &mut db);
        let mut wl = [0.0f64; L];
        for l in 0..(n - start).min(L) {
            wl[l] = w.map_or(1.0, |w| w[start + l]);
        }
        let mut m = [f64::NEG_INFINITY; L];
        for lpc in &lp[..k] {
            for l in 0..L {
                m[l] = m[l].max(lpc[l]);
            }
        }
        // r_c = exp(lp_c - max) / sum; the maximum's own term is 1.
        let mut sum = [0.0f64; L];
        for lpc in lp[..k].iter_mut() {
            for l in 0..L {
                lpc[l] -= m[l];
            }
            exp_nonpositive_lanes(lpc);
            for l in 0..L {
                sum[l] += lpc[l];
            }
        }
        for l in 0..L {
            ll[l] += wl[l] * (m[l] + sum[l].ln());
        }
        for (c, rc) in lp[..k].iter_mut().enumerate() {
            for l in 0..L {
                rc[l] /= sum[l];
            }
            for l in 0..(n - start).min(L) {
                resp[(start + l) * k + c] = rc[l];
            }
        }
        let m = (n - start).min(L);
        let rows = &x[start * dp..(start + m) * dp];
        match dp / SCATTER_PAD {
            1 => block_sums::<1>(d, rows, &lp, &wl, mass, sums),
            2 => block_sums::<2>(d, rows, &lp, &wl, mass, sums),
            3 => block_sums::<3>(d, rows, &lp, &wl, mass, sums),
            4 => block_sums::<4>(d, rows, &lp, &wl, mass, sums),
            5 => block_sums::<5>(d, rows, &lp, &wl, mass, sums),
            6 => block_sums::<6>(d, rows, &lp, &wl, mass, sums),
            7 => block_sums::<7>(d, rows, &lp, &wl, mass, sums),
            _ => block_sums::<8>(d, rows, &lp, &wl, mass, sums),
        }
    }
    ll.iter().sum()
}

/// The M-step's masses and sums for a block of at most a lane of `rows` (`G` groups of
/// [`SCATTER_PAD`] columns each) whose weighted responsibilities are `lp[c][l] * wl[l]`:
/// per component, each sum over the rows in order, vectorised over the columns and held
/// in registers over the block rather than added in memory row after row.
#[inline(always)]
fn block_sums<const G: usize>(
    d: usize,
    rows: &[f64],
    lp: &[[f64; crate::simd::LANES]; LANE_MAX],
    wl: &[f64; crate::simd::LANES],
    mass: &mut [f64],
    sums: &mut [f64],
) {
    const H: usize = SCATTER_PAD;
    let dp = G * H;
    debug_assert!(d <= dp && rows.len() % dp == 0 && rows.len() <= crate::simd::LANES * dp);
    for (c, (mc, sc)) in mass.iter_mut().zip(sums.chunks_exact_mut(d)).enumerate() {
        let mut a = [[0.0f64; H]; G];
        for (i, &s) in sc.iter().enumerate() {
            a[i / H][i % H] = s;
        }
        let mut mass_c = *mc;
        for (l, row) in rows.chunks_exact(dp).enumerate() {
            let r = lp[c][l] * wl[l];
            mass_c += r;
            for g in 0..G {
                for q in 0..H {
                    a[g][q] += r * row[g * H + q];
                }
            }
        }
        *mc = mass_c;
        for (i, s) in sc.iter_mut().enumerate() {
            *s = a[i / H][i % H];
        }
    }
}

/// `exp(t)` for `t <= 0`, lane by lane, without a library call, so that it vectorises:
/// within 2 ulp of `f64::exp` (tested), exactly 1 at 0 and exactly 0 below -746. Only
/// adds, multiplies and integer operations on the bits, none fused, so the bits are the
/// same on every instruction set. For EM's responsibilities, where libm's scalar `exp`
/// was a third of an E-step.
#[inline(always)]
pub(crate) fn exp_nonpositive_lanes(t: &mut [f64; crate::simd::LANES]) {
    // ln 2 split (fdlibm's) so that k * LN2_HI is exact for |k| < 2^11.
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    const LOG2_E: f64 = std::f64::consts::LOG2_E;
    // Adding 1.5 * 2^52 rounds to an integer (ties to even) held in the low mantissa bits.
    const SHIFTER: f64 = 6_755_399_441_055_744.0;
    for v in t.iter_mut() {
        // A select rather than `max`, so that a NaN stays a NaN.
        let x = if *v < EXP_ZERO_BELOW {
            EXP_ZERO_BELOW
        } else {
            *v
        };
        let shifted = x * LOG2_E + SHIFTER;
        let kf = shifted - SHIFTER;
        let k = shifted.to_bits().wrapping_sub(SHIFTER.to_bits()) as i64;
        let r = (x - kf * LN2_HI) - kf * LN2_LO;
        // exp(r) on |r| <= ln2 / 2: Taylor to r^13 (truncation below 1e-17), Horner.
        let mut p = 1.0 / 6_227_020_800.0;
        for c in [
            1.0 / 479_001_600.0,
            1.0 / 39_916_800.0,
            1.0 / 3_628_800.0,
            1.0 / 362_880.0,
            1.0 / 40_320.0,
            1.0 / 5_040.0,
            1.0 / 720.0,
            1.0 / 120.0,
            1.0 / 24.0,
            1.0 / 6.0,
            0.5,
            1.0,
            1.0,
        ] {
            p = p * r + c;
        }
        // 2^k in two normal halves, since k reaches -1077 (a subnormal result).
        let k1 = k >> 1;
        let k2 = k - k1;
        let s1 = f64::from_bits(((k1 + 1023) as u64) << 52);
        let s2 = f64::from_bits(((k2 + 1023) as u64) << 52);
        let e = p * s1 * s2;
        *v = if *v < EXP_ZERO_BELOW { 0.0 } else { e };
    }
}

crate::simd::multiversion! {
    /// For each of the `out.len()` rows in `lanes` ([`Lanes`], `d` columns) the index of
    /// the nearest of the `centres` (row-major `k x d`) in squared Euclidean distance,
    /// ties to the lowest index, into `out`; `dist` gets that distance. Each distance is
    /// the scalar sum `sum_j (x_j - c_j)^2` in column order, one row per lane.
    pub(crate) fn nearest_centre_rows(centres: &[f64], d: usize, lanes: &[[f64; crate::simd::LANES]], out: &mut [usize], dist: &mut [f64]) = nearest_centre_rows_kernel;
}

#[inline(always)]
fn nearest_centre_rows_kernel(
    centres: &[f64],
    d: usize,
    lanes: &[[f64; crate::simd::LANES]],
    out: &mut [usize],
    dist: &mut [f64],
) {
    const L: usize = crate::simd::LANES;
    let n = out.len();
    debug_assert!(d <= LANE_MAX && dist.len() == n);
    if n == 0 || d == 0 {
        out.fill(0);
        dist.fill(0.0);
        return;
    }
    assert_eq!(lanes.len(), n.div_ceil(L) * d, "the rows in lanes");
    for (start, z0) in (0..n).step_by(L).zip(lanes.chunks_exact(d)) {
        let mut best = [f64::INFINITY; L];
        let mut which = [0usize; L];
        for (c, centre) in centres.chunks_exact(d).enumerate() {
            let mut s = [0.0f64; L];
            for (zb, &cb) in z0[..d].iter().zip(centre) {
                for l in 0..L {
                    let t = zb[l] - cb;
                    s[l] += t * t;
                }
            }
            for l in 0..L {
                if s[l] < best[l] || c == 0 {
                    best[l] = s[l];
                    which[l] = c;
                }
            }
        }
        let m = (n - start).min(L);
        out[start..start + m].copy_from_slice(&which[..m]);
        dist[start..start + m].copy_from_slice(&best[..m]);
    }
}
