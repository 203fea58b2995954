//! Core benchmarks: EM fit, batch log-density, one planner iteration.
//!
//! `cargo bench --bench core` prints criterion's figures; the points-per-second of the batch
//! log-density is printed as a throughput.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};
use skillplan::core::cem::{CemConfig, Objective, Problem, Rejection, Surrogate, optimize};
use skillplan::core::gmm::{GaussianMixture, GmmConfig, Rows};
use skillplan::core::rng;
use skillplan::core::skill::{SkillModel, Standardizer};

/// `n` points of 12 features from three well separated Gaussians.
fn mixture_data(n: usize, seed: u64) -> Rows<'static> {
    let d = 12;
    let mut r = rng::stream(seed, 0, 0, 0);
    let mut v = Vec::with_capacity(n * d);
    for i in 0..n {
        let c = (i % 3) as f64;
        for j in 0..d {
            let z: f64 = StandardNormal.sample(&mut r);
            v.push(1.5 * c * if j % 2 == 0 { 1.0 } else { -1.0 } + (1.0 + 0.3 * c) * z);
        }
    }
    Rows::from_vec(v, d).unwrap()
}

fn em_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("em_fit_k3");
    g.sample_size(10);
    for n in [3000, 100_000] {
        let x = mixture_data(n, 1);
        let cfg = GmmConfig::new(3).seed(0);
        let fitted = cfg.fit(&x, None).unwrap();
        println!("em_fit ({n}, 12): {} iterations", fitted.fit_info().n_iter);
        g.bench_function(format!("({n}, 12)"), |b| {
            b.iter(|| cfg.fit(black_box(&x), None).unwrap())
        });
    }
    g.finish();
}

fn log_density(c: &mut Criterion) {
    let x = mixture_data(1_000_000, 2);
    let gmm = GmmConfig::new(3).fit(&mixture_data(3000, 3), None).unwrap();
    let mut g = c.benchmark_group("score_samples_k3_d12");
    g.sample_size(10);
    g.throughput(Throughput::Elements(1_000_000));
    g.bench_function("1e6 points", |b| {
        b.iter(|| gmm.score_samples(black_box(&x)).unwrap())
    });
    g.finish();
}

/// The analytic problem of the tests: a 2D point reaching a target past a disc obstacle,
/// with a 20-step straight-line rollout whose steps are scored.
struct Reach;
impl Problem for Reach {
    type Rollout = [f64; 2];
    fn dim(&self) -> usize {
        2
    }
    fn rollout(&self, xi: &[f64]) -> Result<[f64; 2], Rejection> {
        if (xi[0] - 2.0).hypot(xi[1]) < 1.0 {
            return Err(Rejection::new("obstacle"));
        }
        Ok([xi[0], xi[1]])
    }
    fn step_features(&self, r: &[f64; 2], out: &mut Vec<f64>) {
        for i in 1..=20 {
            let s = i as f64 / 20.0;
            out.extend([s * r[0], s * r[1], s]);
        }
    }
}

fn cem_iteration(c: &mut Criterion) {
    let gmm = GaussianMixture::new(
        vec![1.0],
        vec![DVector::from_vec(vec![2.0, 1.0, 0.5])],
        vec![DMatrix::identity(3, 3)],
    )
    .unwrap();
    let skill = SkillModel::new(
        "reach",
        vec!["x".into(), "y".into(), "s".into()],
        Standardizer {
            mean: vec![0.0; 3],
            scale: vec![1.0; 3],
        },
        gmm,
    )
    .unwrap();
    let cfg = CemConfig {
        n_iter: 1,
        ..CemConfig::default()
    };
    let init = Surrogate::gaussian(DVector::zeros(2), DMatrix::identity(2, 2) * 4.0).unwrap();
    c.bench_function("cem_one_iteration_100_samples", |b| {
        b.iter(|| optimize(&Reach, &Objective::new(&skill), init.clone(), &cfg).unwrap())
    });
}

criterion_group!(benches, em_fit, log_density, cem_iteration);
criterion_main!(benches);
