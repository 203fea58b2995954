"""EM recovers known mixtures; the lower bound never decreases; fitted attributes."""

from __future__ import annotations

import numpy as np
import pytest

from skillplan import GaussianMixture, NotFittedError


def match_components(est_means: np.ndarray, true_means: np.ndarray) -> np.ndarray:
    """perm[c] = the estimated component nearest to true component c (must be a bijection)."""
    d2 = ((true_means[:, None, :] - est_means[None, :, :]) ** 2).sum(-1)
    perm = d2.argmin(axis=1)
    assert sorted(perm) == list(range(len(true_means))), f"no one-to-one match: {perm}"
    return perm


@pytest.mark.parametrize("init_params", ["k-means++", "kmeans"])
def test_em_recovers_a_known_mixture_in_12_dimensions(mixture12, init_params):
    m = mixture12
    n, d = m.X.shape
    gm = GaussianMixture(3, random_state=0, init_params=init_params).fit(m.X)
    assert gm.converged_
    perm = match_components(gm.means_, m.means)
    counts = np.bincount(m.labels, minlength=3)

    for c in range(3):
        e = perm[c]
        # The components are 8 standard deviations apart, so EM's posterior is the true label
        # for all but a negligible mass: the weights equal the label frequencies ...
        assert abs(gm.weights_[e] - counts[c] / n) < 1e-3
        # ... and differ from the true weights by sampling error only. The standard error of a
        # weight is sqrt(w (1 - w) / n) <= 0.0069 here, so 0.02 is about three of them.
        assert abs(gm.weights_[e] - m.weights[c]) < 0.02

        # Means: the standard error of coordinate j is sqrt(Sigma_jj / n_c) <= sqrt(1 / 1150)
        # = 0.03 (eigenvalues <= 1, n_c >= 1150), so 0.1 is more than 3 standard errors.
        assert np.max(np.abs(gm.means_[e] - m.means[c])) < 0.1

        # Covariances: for Gaussian data, E||S - Sigma||_F^2 = (||Sigma||_F^2 + tr(Sigma)^2) / n_c.
        # The Frobenius norm sums 144 squared errors, so it concentrates near its expectation:
        # allow twice the expected relative error (about 0.1 here).
        sigma = m.covariances[c]
        fro = np.linalg.norm(sigma)
        expected_rel = np.sqrt((fro**2 + np.trace(sigma) ** 2) / counts[c]) / fro
        rel = np.linalg.norm(gm.covariances_[e] - sigma) / fro
        assert rel < 2.0 * expected_rel, (c, rel, expected_rel)
        assert expected_rel < 0.15


def test_lower_bounds_never_decrease(mixture12, overlapping):
    for X, k in [(mixture12.X, 3), (overlapping.X, 3), (overlapping.X, 6)]:
        gm = GaussianMixture(k, tol=0.0, max_iter=150, random_state=3).fit(X)
        lb = np.array(gm.lower_bounds_)
        assert len(lb) == gm.n_iter_ == 150
        assert gm.n_reseeded_ == 0
        # Allow float rounding only: 1e-10 relative.
        drops = lb[:-1] - lb[1:]
        assert np.all(drops <= 1e-10 * np.abs(lb[:-1])), drops.max()
        assert gm.lower_bound_ == lb[-1]


def test_tol_stops_em_and_reports_convergence(overlapping):
    gm = GaussianMixture(3, tol=1e-3, max_iter=500, random_state=0).fit(overlapping.X)
    lb = gm.lower_bounds_
    assert gm.converged_ and len(lb) == gm.n_iter_ < 500
    assert abs(lb[-1] - lb[-2]) < 1e-3
    assert all(abs(b - a) >= 1e-3 for a, b in zip(lb[:-2], lb[1:-1]))

    capped = GaussianMixture(3, tol=0.0, max_iter=4, random_state=0).fit(overlapping.X)
    assert not capped.converged_ and capped.n_iter_ == 4


def test_n_init_keeps_the_best_restart(overlapping):
    single = [
        GaussianMixture(6, random_state=s, n_init=1).fit(overlapping.X).lower_bound_
        for s in range(3)
    ]
    best = GaussianMixture(6, random_state=0, n_init=3).fit(overlapping.X).lower_bound_
    # Restart r of seed 0 is its own stream, so the best of three is at least restart 0.
    assert best >= single[0]


def test_fitted_attributes_and_inference(overlapping):
    X = overlapping.X
    gm = GaussianMixture(3, random_state=1)
    assert not hasattr(gm, "means_")
    assert gm.fit(X) is gm
    k, d = 3, X.shape[1]
    assert gm.weights_.shape == (k,) and gm.means_.shape == (k, d)
    assert gm.covariances_.shape == (k, d, d) and gm.n_features_in_ == d
    assert np.isclose(gm.weights_.sum(), 1.0, rtol=0, atol=1e-12)
    with pytest.raises(ValueError):
        gm.means_[0, 0] = 1.0  # read-only: the fitted model is immutable

    # precisions_cholesky_ is scikit-learn's: inv(Sigma_c) = U U^T, U upper triangular.
    for U, S in zip(gm.precisions_cholesky_, gm.covariances_):
        assert np.allclose(np.tril(U, -1), 0.0)
        assert np.allclose(U @ U.T @ S, np.eye(d), atol=1e-9)

    proba = gm.predict_proba(X)
    assert proba.shape == (len(X), k)
    assert np.allclose(proba.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    labels = gm.predict(X)
    assert labels.dtype == np.int64 and np.array_equal(labels, proba.argmax(axis=1))
    assert np.array_equal(GaussianMixture(3, random_state=1).fit_predict(X), labels)

    s = gm.score_samples(X)
    assert s.shape == (len(X),)
    assert np.isclose(gm.score(X), s.mean(), rtol=1e-13)
    # Direct evaluation of log sum_c w_c N(x; mu_c, Sigma_c).
    dens = np.zeros(len(X))
    for w, mu, S in zip(gm.weights_, gm.means_, gm.covariances_):
        diff = X - mu
        q = np.einsum("ij,ij->i", diff @ np.linalg.inv(S), diff)
        dens += w * np.exp(-0.5 * q) / np.sqrt(np.linalg.det(2 * np.pi * S))
    assert np.allclose(s, np.log(dens), rtol=1e-10, atol=0)

    n_par = k * d + k * d * (d + 1) // 2 + k - 1
    assert gm._n_parameters() == n_par
    n = len(X)
    assert np.isclose(gm.bic(X), -2 * s.sum() + n_par * np.log(n), rtol=1e-12)
    assert np.isclose(gm.aic(X), -2 * s.sum() + 2 * n_par, rtol=1e-12)


def test_accepts_any_array_like(overlapping):
    X = overlapping.X
    ref = GaussianMixture(2, random_state=0).fit(X)
    for variant in (X.tolist(), np.asfortranarray(X), tuple(map(tuple, X))):
        gm = GaussianMixture(2, random_state=0).fit(variant)
        assert np.array_equal(gm.means_, ref.means_)
    # Non-contiguous views, float32 and int input are converted.
    wide = np.repeat(X, 2, axis=1)[:, ::2]
    assert np.array_equal(GaussianMixture(2, random_state=0).fit(wide).means_, ref.means_)
    assert np.allclose(
        ref.score_samples(X.astype(np.float32)), ref.score_samples(X), rtol=1e-5
    )
    ints = np.round(X * 10).astype(np.int64)
    assert np.all(np.isfinite(GaussianMixture(2).fit(ints).score_samples(ints)))


def test_sample_weights_equal_repetition(overlapping):
    X = overlapping.X[:300]
    w = np.ones(len(X))
    w[:40] = 2.0
    Xrep = np.vstack([X, X[:40]])
    resp = np.full((len(X), 2), 0.5)
    resp[:150] = [0.9, 0.1]
    a = GaussianMixture(2, tol=0, max_iter=20).fit(X, sample_weight=w, resp_init=resp)
    b = GaussianMixture(2, tol=0, max_iter=20).fit(Xrep, resp_init=np.vstack([resp, resp[:40]]))
    assert np.allclose(a.means_, b.means_, rtol=1e-10)
    assert np.allclose(a.covariances_, b.covariances_, rtol=1e-9)
    assert np.allclose(a.weights_, b.weights_, rtol=1e-10)


def test_unfitted_use_raises_not_fitted_error():
    gm = GaussianMixture(2)
    X = np.zeros((3, 2))
    for call in (
        lambda: gm.score_samples(X),
        lambda: gm.predict(X),
        lambda: gm.predict_proba(X),
        lambda: gm.sample(2),
        lambda: gm.bic(X),
        lambda: gm.to_json(),
        lambda: gm.weights_,
        lambda: gm.lower_bounds_,
    ):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()
    assert issubclass(NotFittedError, ValueError)
    assert issubclass(NotFittedError, AttributeError)


def test_params_protocol():
    gm = GaussianMixture(4, reg_covar=1e-3, random_state=5)
    p = gm.get_params()
    assert p == dict(
        n_components=4,
        tol=1e-3,
        reg_covar=1e-3,
        max_iter=100,
        n_init=1,
        random_state=5,
        init_params="kmeans",
    )
    assert GaussianMixture(**p).get_params() == p
    assert gm.set_params(n_components=2) is gm and gm.n_components == 2
    with pytest.raises(ValueError, match="invalid parameter 'bogus'"):
        gm.set_params(bogus=1)
    assert repr(gm) == "GaussianMixture(n_components=2, reg_covar=0.001, random_state=5)"
