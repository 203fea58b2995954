//! Helpers shared by the integration tests.
#![allow(dead_code, unreachable_pub)]

use nalgebra::{DMatrix, DVector};
use rand_distr::{Distribution, StandardNormal};
use skillplan::core::gmm::{GaussianMixture, Rows};
use skillplan::core::rng;
use skillplan::core::skill::{SkillModel, Standardizer};

/// A skill whose density is one Gaussian `N(mean, sd^2 I)` over raw features.
pub fn gaussian_skill(name: &str, mean: &[f64], sd: f64) -> SkillModel {
    let d = mean.len();
    let gmm = GaussianMixture::new(
        vec![1.0],
        vec![DVector::from_column_slice(mean)],
        vec![DMatrix::identity(d, d) * (sd * sd)],
    )
    .unwrap();
    SkillModel::new(
        name,
        (0..d).map(|i| format!("f{i}")).collect(),
        Standardizer {
            mean: vec![0.0; d],
            scale: vec![1.0; d],
        },
        gmm,
    )
    .unwrap()
}

/// A random symmetric positive definite `d x d` matrix with eigenvalues in about [0.3, 2].
pub fn random_spd(d: usize, seed: u64) -> DMatrix<f64> {
    let mut r = rng::stream(seed, 9, 0, 0);
    let a = DMatrix::<f64>::from_fn(d, d, |_, _| StandardNormal.sample(&mut r));
    let q = a.qr().q();
    let eig = DVector::from_fn(d, |i, _| 0.3 + 1.7 * i as f64 / (d - 1).max(1) as f64);
    &q * DMatrix::from_diagonal(&eig) * q.transpose()
}

/// Standard normal rows.
pub fn normal_rows(n: usize, d: usize, seed: u64) -> Rows<'static> {
    let mut r = rng::stream(seed, 8, 0, 0);
    Rows::from_vec(
        (0..n * d).map(|_| StandardNormal.sample(&mut r)).collect(),
        d,
    )
    .unwrap()
}

/// The shared Needle Master data folder: `$SKILLPLAN_DATA/needle-master/human-2015-10-19`,
/// `SKILLPLAN_DATA` defaulting to `../shared/data` beside the repository. When it is absent
/// (and `SKILLPLAN_DATA` is not set), prints a visible skip line and returns `None`; when
/// `SKILLPLAN_DATA` is set, its absence is a failure.
pub fn needle_data() -> Option<std::path::PathBuf> {
    let root = std::env::var_os("SKILLPLAN_DATA").map(std::path::PathBuf::from);
    let explicit = root.is_some();
    let root = root
        .unwrap_or_else(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let dir = root.join("needle-master/human-2015-10-19");
    if dir.is_dir() {
        return Some(dir);
    }
    assert!(
        !explicit,
        "SKILLPLAN_DATA is set but {} does not exist",
        dir.display()
    );
    eprintln!(
        "SKIPPED: shared Needle Master data not found at {} (set SKILLPLAN_DATA)",
        dir.display()
    );
    None
}
