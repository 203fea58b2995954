//! Gaussian mixture EM against known answers.

mod common;

use common::{normal_rows, random_spd};
use nalgebra::{DMatrix, DVector};
use skillplan::core::Error;
use skillplan::core::gmm::{GaussianMixture, GmmConfig, Init, Rows};

fn truth_12d() -> GaussianMixture {
    let d = 12;
    let means = (0..3)
        .map(|c| {
            DVector::from_fn(
                d,
                |j, _| if j % 3 == c { 6.0 } else { 0.0 } - 2.0 * c as f64,
            )
        })
        .collect();
    let covs = (0..3).map(|c| random_spd(d, 10 + c)).collect();
    GaussianMixture::new(vec![0.5, 0.3, 0.2], means, covs).unwrap()
}

#[test]
fn recovers_a_known_three_component_mixture_in_12d() {
    let truth = truth_12d();
    let (x, _) = truth.sample(5000, 42);
    let fit = GmmConfig::new(3).n_init(3).seed(7).fit(&x, None).unwrap();
    assert!(fit.fit_info().converged);
    for c in 0..3 {
        // Match by nearest mean.
        let m = (0..3)
            .min_by(|&a, &b| {
                (&fit.means()[a] - &truth.means()[c])
                    .norm()
                    .total_cmp(&(&fit.means()[b] - &truth.means()[c]).norm())
            })
            .unwrap();
        // Sampling error with n_c >= 1000 points: weight sd <= 0.007, mean sd per
        // coordinate <= sqrt(2 / 1000) = 0.045, covariance relative error about
        // sqrt(2 d / n_c) / ... ~ 0.1 in Frobenius norm. Tolerances are about 3 sd.
        assert!(
            (fit.weights()[m] - truth.weights()[c]).abs() < 0.025,
            "weight {c}"
        );
        let dm = (&fit.means()[m] - &truth.means()[c]).amax();
        assert!(dm < 0.15, "mean {c}: max coordinate error {dm}");
        let rel = (&fit.covariances()[m] - &truth.covariances()[c]).norm()
            / truth.covariances()[c].norm();
        assert!(rel < 0.15, "covariance {c}: relative Frobenius error {rel}");
    }
}

#[test]
fn lower_bound_never_decreases() {
    // Overlapping clusters so that EM needs many iterations.
    let truth = GaussianMixture::new(
        vec![0.4, 0.35, 0.25],
        (0..3)
            .map(|c| DVector::from_element(4, c as f64 * 0.8))
            .collect(),
        (0..3).map(|c| random_spd(4, 20 + c)).collect(),
    )
    .unwrap();
    let (x, _) = truth.sample(3000, 1);
    let fit = GmmConfig::new(3)
        .tol(0.0)
        .max_iter(200)
        .seed(3)
        .fit(&x, None)
        .unwrap();
    let lb = &fit.fit_info().lower_bounds;
    assert!(lb.len() > 20, "only {} iterations", lb.len());
    for w in lb.windows(2) {
        assert!(
            w[1] >= w[0] - 1e-12 * w[0].abs(),
            "lower bound fell: {} -> {}",
            w[0],
            w[1]
        );
    }
}

#[test]
fn responsibilities_init_gives_the_m_step_of_those_responsibilities() {
    // One-hot responsibilities splitting the data by sign of the first feature: the first
    // parameters EM evaluates are the two halves' means and covariances.
    let x = normal_rows(400, 2, 5);
    let r = DMatrix::from_fn(400, 2, |i, c| {
        f64::from(u8::from((x.row(i)[0] > 0.0) == (c == 0)))
    });
    let fit = GmmConfig::new(2)
        .init(Init::Responsibilities(r))
        .max_iter(0)
        .reg_covar(0.0)
        .fit(&x, None)
        .unwrap();
    let pos: Vec<&[f64]> = (0..400).map(|i| x.row(i)).filter(|p| p[0] > 0.0).collect();
    let mean0: f64 = pos.iter().map(|p| p[0]).sum::<f64>() / pos.len() as f64;
    assert!((fit.means()[0][0] - mean0).abs() < 1e-12);
    assert!((fit.weights()[0] - pos.len() as f64 / 400.0).abs() < 1e-15);
}

#[test]
fn degenerate_data_is_handled_by_the_covariance_floor() {
    // Duplicate points.
    let dup = Rows::from_vec([1.0, 2.0, 3.0].repeat(50), 3).unwrap();
    let g = GmmConfig::new(2).fit(&dup, None).unwrap();
    let lp = g.log_pdf(&[1.0, 2.0, 3.0]).unwrap();
    // Every component collapses onto the point with covariance reg_covar I (1e-6):
    // log N(mu; mu, 1e-6 I) in 3D = -1.5 ln(2 pi 1e-6).
    let expected = -1.5 * (2.0 * std::f64::consts::PI * 1e-6).ln();
    assert!((lp - expected).abs() < 1e-6, "{lp} vs {expected}");
    // A constant feature.
    let mut v = normal_rows(200, 3, 1).into_vec();
    v.chunks_exact_mut(3).for_each(|r| r[1] = 4.0);
    let g = GmmConfig::new(2)
        .fit(&Rows::from_vec(v, 3).unwrap(), None)
        .unwrap();
    assert!(
        g.covariances()
            .iter()
            .all(|c| (c[(1, 1)] - 1e-6).abs() < 1e-12)
    );
    // Fewer points than dimensions.
    let g = GmmConfig::new(2).fit(&normal_rows(5, 12, 2), None).unwrap();
    assert!(g.score(&normal_rows(5, 12, 2)).unwrap().is_finite());
}

#[test]
fn bad_input_gives_typed_errors() {
    let cfg = GmmConfig::new(3);
    let e = cfg.fit(&normal_rows(2, 4, 1), None).unwrap_err();
    assert!(
        matches!(
            e,
            Error::TooFewSamples {
                n_samples: 2,
                n_components: 3
            }
        ),
        "{e}"
    );
    let mut v = normal_rows(10, 2, 1).into_vec();
    v[7] = f64::NAN;
    let e = cfg
        .fit(&Rows::from_vec(v.clone(), 2).unwrap(), None)
        .unwrap_err();
    assert!(matches!(e, Error::NonFinite { row: 3, col: 1, .. }), "{e}");
    assert!(e.to_string().contains("row 3, column 1"));
    v[7] = f64::INFINITY;
    assert!(matches!(
        cfg.fit(&Rows::from_vec(v, 2).unwrap(), None),
        Err(Error::NonFinite { .. })
    ));
    let e = cfg
        .fit(&Rows::from_vec(vec![], 2).unwrap(), None)
        .unwrap_err();
    assert!(matches!(e, Error::Empty { .. }), "{e}");
    assert!(matches!(
        Rows::new(&[1.0, 2.0, 3.0], 2),
        Err(Error::Dimension { .. })
    ));
    let g = GmmConfig::new(1).fit(&normal_rows(10, 2, 1), None).unwrap();
    let e = g.score_samples(&normal_rows(3, 3, 1)).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Dimension {
                expected: 2,
                got: 3,
                ..
            }
        ),
        "{e}"
    );
    let e = GmmConfig::new(1)
        .fit(&normal_rows(10, 2, 1), Some(&[1.0; 9]))
        .unwrap_err();
    assert!(e.to_string().contains("sample_weight"), "{e}");
    let e = GmmConfig::new(1)
        .fit(&normal_rows(10, 2, 1), Some(&[-1.0; 10]))
        .unwrap_err();
    assert!(e.to_string().contains("sample_weight"), "{e}");
    let e = GmmConfig::new(0)
        .fit(&normal_rows(10, 2, 1), None)
        .unwrap_err();
    assert!(e.to_string().contains("n_components"), "{e}");
    let e = GaussianMixture::new(
        vec![0.5, 0.6],
        vec![DVector::zeros(1); 2],
        vec![DMatrix::identity(1, 1); 2],
    )
    .unwrap_err();
    assert!(e.to_string().contains("sum to"), "{e}");
    let e = GaussianMixture::new(
        vec![1.0],
        vec![DVector::zeros(2)],
        vec![DMatrix::zeros(2, 2)],
    )
    .unwrap_err();
    assert!(
        matches!(e, Error::NotPositiveDefinite { component: 0, .. }),
        "{e}"
    );
}

#[test]
fn json_round_trip_is_bit_exact() {
    let truth = truth_12d();
    let (x, _) = truth.sample(2000, 3);
    let g = GmmConfig::new(3).fit(&x, None).unwrap();
    let s = serde_json::to_string(&g).unwrap();
    let back: GaussianMixture = serde_json::from_str(&s).unwrap();
    assert_eq!(g, back);
    let a = g.score_samples(&x).unwrap();
    let b = back.score_samples(&x).unwrap();
    assert!(a.iter().zip(&b).all(|(p, q)| p.to_bits() == q.to_bits()));
    assert_eq!(
        g.log_pdf(x.row(0)).unwrap().to_bits(),
        back.log_pdf(x.row(0)).unwrap().to_bits()
    );
}

#[test]
fn fit_is_identical_on_one_and_two_threads() {
    let (x, _) = truth_12d().sample(20_000, 4);
    let fit = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| GmmConfig::new(3).seed(2).fit(&x, None).unwrap())
    };
    let (a, b) = (fit(1), fit(2));
    assert_eq!(a, b);
    let (sa, sb) = (a.score_samples(&x).unwrap(), b.score_samples(&x).unwrap());
    assert!(sa.iter().zip(&sb).all(|(p, q)| p.to_bits() == q.to_bits()));
}

#[test]
fn posterior_bic_and_batch_agree_with_definitions() {
    let truth = truth_12d();
    let (x, _) = truth.sample(500, 5);
    let p = truth.predict_proba(&x).unwrap();
    let labels = truth.predict(&x).unwrap();
    let s = truth.score_samples(&x).unwrap();
    for i in 0..x.n_rows() {
        let row = p.row(i);
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let arg = (0..3).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
        assert_eq!(labels[i], arg);
        // Batch (GEMM) and single-point paths agree.
        assert!((s[i] - truth.log_pdf(x.row(i)).unwrap()).abs() < 1e-9 * s[i].abs().max(1.0));
    }
    let n_params = 3 * 12 + 3 * 12 * 13 / 2 + 2;
    let bic = -2.0 * s.iter().sum::<f64>() + n_params as f64 * 500f64.ln();
    assert!((truth.bic(&x).unwrap() - bic).abs() < 1e-9 * bic.abs());
}

#[test]
fn samples_have_the_model_moments() {
    let cov = random_spd(3, 3);
    let mean = DVector::from_vec(vec![1.0, -2.0, 0.5]);
    let g = GaussianMixture::new(vec![1.0], vec![mean.clone()], vec![cov.clone()]).unwrap();
    let (x, _) = g.sample(100_000, 9);
    let m = x.to_matrix();
    let emp_mean = m.row_mean().transpose();
    // Standard error of a mean with variance <= 2 over 1e5 samples: 0.0045.
    assert!((&emp_mean - &mean).amax() < 0.02);
    let c = DMatrix::from_fn(100_000, 3, |i, j| m[(i, j)] - emp_mean[j]);
    let emp_cov = c.transpose() * &c / 100_000.0;
    assert!((&emp_cov - &cov).amax() < 0.04);
    assert_eq!(g.sample(10, 1), g.sample(10, 1));
}

#[test]
fn a_component_without_mass_is_reseeded_and_the_fit_recovers() {
    // Two clusters, but the initial responsibilities give everything to component 0 and
    // nothing to component 1: its mean is undefined, so EM re-seeds it on the sample
    // farthest from component 0 and then separates the clusters.
    let v: Vec<f64> = normal_rows(400, 2, 6)
        .into_vec()
        .chunks_exact(2)
        .enumerate()
        .flat_map(|(i, r)| [if i % 2 == 0 { -6.0 } else { 6.0 } + 0.5 * r[0], 0.5 * r[1]])
        .collect();
    let x = Rows::from_vec(v, 2).unwrap();
    let r = DMatrix::from_fn(400, 2, |_, c| if c == 0 { 1.0 } else { 0.0 });
    let fit = GmmConfig::new(2)
        .init(Init::Responsibilities(r))
        .fit(&x, None)
        .unwrap();
    assert!(fit.fit_info().reseeded >= 1);
    let mut m: Vec<f64> = fit.means().iter().map(|m| m[0]).collect();
    m.sort_by(f64::total_cmp);
    assert!(
        (m[0] + 6.0).abs() < 0.1 && (m[1] - 6.0).abs() < 0.1,
        "{m:?}"
    );
    assert!(fit.weights().iter().all(|w| (w - 0.5).abs() < 0.01));
}

#[test]
fn responsibilities_must_be_rows_of_probabilities_and_unrun_fits_still_save() {
    let x = normal_rows(50, 2, 1);
    let r = DMatrix::from_element(50, 2, 0.7);
    let e = GmmConfig::new(2)
        .init(Init::Responsibilities(r))
        .fit(&x, None)
        .unwrap_err();
    assert!(e.to_string().contains("row 0 sums to 1.4"), "{e}");
    // No iteration run: the lower bound is -inf, written as null, read back as -inf.
    let r = DMatrix::from_fn(50, 2, |i, c| f64::from(u8::from(i % 2 == c)));
    let g = GmmConfig::new(2)
        .init(Init::Responsibilities(r))
        .max_iter(0)
        .fit(&x, None)
        .unwrap();
    assert_eq!(g.fit_info().lower_bound, f64::NEG_INFINITY);
    let s = serde_json::to_string(&g).unwrap();
    assert!(s.contains("\"lower_bound\":null"), "{s}");
    let back: GaussianMixture = serde_json::from_str(&s).unwrap();
    assert_eq!(back.fit_info().lower_bound, f64::NEG_INFINITY);
    assert_eq!(g, back);
}

#[test]
fn a_marginal_mixture_is_the_closed_form_over_the_kept_features() {
    // Two correlated 3-D components; the marginal over (x2, x0) against the 2-D normal
    // density written out by hand: -ln(2 pi) - ln(det)/2 - q/2.
    let c0 = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.5, 0.3, 1.0, 0.2, 0.5, 0.2, 1.5]);
    let c1 = DMatrix::from_row_slice(3, 3, &[1.0, -0.2, 0.1, -0.2, 0.8, 0.0, 0.1, 0.0, 0.6]);
    let m0 = DVector::from_vec(vec![0.0, 1.0, -1.0]);
    let m1 = DVector::from_vec(vec![2.0, -1.0, 0.5]);
    let g = GaussianMixture::new(
        vec![0.3, 0.7],
        vec![m0.clone(), m1.clone()],
        vec![c0.clone(), c1.clone()],
    )
    .unwrap();
    let m = g.marginal(&[2, 0]).unwrap();
    let n2 = |x: [f64; 2], mu: &DVector<f64>, c: &DMatrix<f64>| {
        let (a, b, d) = (c[(2, 2)], c[(2, 0)], c[(0, 0)]);
        let det = a * d - b * b;
        let (u, v) = (x[0] - mu[2], x[1] - mu[0]);
        let q = (d * u * u - 2.0 * b * u * v + a * v * v) / det;
        (-(2.0 * std::f64::consts::PI).ln() - 0.5 * det.ln() - 0.5 * q).exp()
    };
    for x in [[0.0, 0.0], [-1.0, 1.5], [0.7, 2.2]] {
        let want = (0.3 * n2(x, &m0, &c0) + 0.7 * n2(x, &m1, &c1)).ln();
        assert!((m.log_pdf(&x).unwrap() - want).abs() < 1e-12);
    }
    // Keeping every feature in order is the mixture itself.
    let all = g.marginal(&[0, 1, 2]).unwrap();
    assert!(
        (all.log_pdf(&[0.1, 0.2, 0.3]).unwrap() - g.log_pdf(&[0.1, 0.2, 0.3]).unwrap()).abs()
            < 1e-12
    );
    assert!(g.marginal(&[]).is_err());
    assert!(g.marginal(&[3]).is_err());
    assert!(g.marginal(&[1, 1]).is_err());
}

/// One EM step in textbook arithmetic (a Cholesky solve per row, no GEMM blocks, no lanes):
/// the reference the optimised step is held to. Returns weights, means, covariances.
fn reference_em_step(
    g: &GaussianMixture,
    x: &Rows<'_>,
    reg: f64,
) -> (Vec<f64>, Vec<DVector<f64>>, Vec<DMatrix<f64>>) {
    let (n, d, k) = (x.n_rows(), x.n_cols(), g.n_components());
    let mut resp = DMatrix::<f64>::zeros(n, k);
    let chols: Vec<_> = g
        .covariances()
        .iter()
        .map(|c| c.clone().cholesky().unwrap())
        .collect();
    for i in 0..n {
        let xi = DVector::from_row_slice(x.row(i));
        let lp: Vec<f64> = (0..k)
            .map(|c| {
                let l = chols[c].l();
                let y = l.solve_lower_triangular(&(&xi - &g.means()[c])).unwrap();
                let log_det: f64 = 2.0 * (0..d).map(|j| l[(j, j)].ln()).sum::<f64>();
                g.weights()[c].ln()
                    - 0.5
                        * (d as f64 * (2.0 * std::f64::consts::PI).ln()
                            + log_det
                            + y.norm_squared())
            })
            .collect();
        let m = lp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let total: f64 = lp.iter().map(|v| (v - m).exp()).sum();
        for c in 0..k {
            resp[(i, c)] = (lp[c] - m).exp() / total;
        }
    }
    let mut weights = Vec::new();
    let mut means = Vec::new();
    let mut covs = Vec::new();
    for c in 0..k {
        let nk: f64 = resp.column(c).sum();
        let mut mu = DVector::zeros(d);
        for i in 0..n {
            mu += DVector::from_row_slice(x.row(i)) * resp[(i, c)];
        }
        mu /= nk;
        let mut cov = DMatrix::zeros(d, d);
        for i in 0..n {
            let e = DVector::from_row_slice(x.row(i)) - &mu;
            cov += &e * e.transpose() * resp[(i, c)];
        }
        cov /= nk;
        for j in 0..d {
            cov[(j, j)] += reg;
        }
        weights.push(nk / n as f64);
        means.push(mu);
        covs.push(cov);
    }
    (weights, means, covs)
}

/// Largest difference of two mixtures' parameters, relative to each parameter's scale (1
/// for weights, the data's spread for means, the covariance's largest entry).
fn parameter_gap(
    g: &GaussianMixture,
    (w, m, c): &(Vec<f64>, Vec<DVector<f64>>, Vec<DMatrix<f64>>),
) -> f64 {
    let mut gap: f64 = 0.0;
    for k in 0..w.len() {
        gap = gap.max((g.weights()[k] - w[k]).abs());
        gap = gap.max((&g.means()[k] - &m[k]).amax() / 10.0);
        gap = gap.max((&g.covariances()[k] - &c[k]).amax() / c[k].amax());
    }
    gap
}

/// EM's bits depend on the GEMM kernel matrixmultiply picks for the CPU (FMA and AVX-512
/// where present): this bounds the difference. Every kernel is held to textbook arithmetic,
/// so two CPUs differ by at most twice the bound. The README quotes the figures.
#[test]
fn em_steps_agree_with_textbook_arithmetic_within_the_stated_bound() {
    let truth = truth_12d();
    let (x, _) = truth.sample(5000, 3);
    let reg = 1e-6;
    let w = vec![1.0; x.n_rows()];
    // Start away from the optimum, so that the steps move: the truth with its means shifted.
    let start = GaussianMixture::new(
        truth.weights().to_vec(),
        truth.means().iter().map(|m| m.add_scalar(0.5)).collect(),
        truth.covariances().to_vec(),
    )
    .unwrap();
    // One step from the same start.
    let one = start.weighted_em_step(&x, &w, reg).unwrap();
    let gap1 = parameter_gap(&one, &reference_em_step(&start, &x, reg));
    // Twenty steps, each side from its own previous result.
    let (mut ours, mut theirs) = (start.clone(), start.clone());
    for _ in 0..20 {
        let next = reference_em_step(&theirs, &x, reg);
        theirs = GaussianMixture::new(next.0, next.1, next.2).unwrap();
        ours = ours.weighted_em_step(&x, &w, reg).unwrap();
    }
    let (tw, tm, tc) = (
        theirs.weights().to_vec(),
        theirs.means().to_vec(),
        theirs.covariances().to_vec(),
    );
    let gap20 = parameter_gap(&ours, &(tw, tm, tc));
    println!("EM against textbook arithmetic: one step {gap1:.2e}, twenty steps {gap20:.2e}");
    // Measured here (AVX-512 kernels): 1.2e-15 after one step and after twenty.
    assert!(gap1 < 1e-13, "one step: {gap1:e}");
    assert!(gap20 < 1e-13, "twenty steps: {gap20:e}");
}
