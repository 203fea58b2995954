"""Agreement with scikit-learn's GaussianMixture (covariance_type="full").

Started from the same responsibilities, our EM and scikit-learn's take the same steps: the
M-step from the responsibilities first, then per iteration the E-step (whose mean
log-likelihood is the lower bound) and the M-step. scikit-learn's own loop is driven through
its private but long-stable methods ``_initialize(X, resp)``, ``_e_step`` and ``_m_step``
(checked against scikit-learn 1.9).
"""

from __future__ import annotations

import numpy as np
import pytest

sklearn_mixture = pytest.importorskip("sklearn.mixture")
from sklearn.cluster import KMeans  # noqa: E402
from sklearn.mixture._gaussian_mixture import (  # noqa: E402
    _compute_precision_cholesky,
    _estimate_gaussian_parameters,
)

from skillplan import GaussianMixture  # noqa: E402

REG = 1e-6


def sklearn_em(X, resp, n_iter, reg_covar=REG):
    """scikit-learn's EM from ``resp``: its lower bound per iteration, and the model."""
    sk = sklearn_mixture.GaussianMixture(
        n_components=resp.shape[1], reg_covar=reg_covar, covariance_type="full"
    )
    sk._initialize(X, resp)
    lower_bounds = []
    for _ in range(n_iter):
        log_prob_norm, log_resp = sk._e_step(X)
        sk._m_step(X, log_resp)
        lower_bounds.append(float(log_prob_norm))
    return np.array(lower_bounds), sk


def dirichlet_resp(n, k, seed):
    return np.random.default_rng(seed).dirichlet(np.ones(k), size=n)


def kmeans_resp(X, k, seed):
    labels = KMeans(k, n_init=1, random_state=seed).fit(X).labels_
    return np.eye(k)[labels]


@pytest.mark.parametrize("init", ["dirichlet", "kmeans"])
@pytest.mark.parametrize("k", [2, 3, 5])
def test_per_iteration_lower_bounds_match_sklearn(overlapping, init, k):
    X = overlapping.X
    resp = dirichlet_resp(len(X), k, seed=k) if init == "dirichlet" else kmeans_resp(X, k, seed=k)
    n_iter = 40
    expected, sk = sklearn_em(X, resp, n_iter)
    gm = GaussianMixture(k, tol=0.0, max_iter=n_iter, reg_covar=REG).fit(X, resp_init=resp)
    ours = np.array(gm.lower_bounds_)
    assert len(ours) == n_iter and gm.n_iter_ == n_iter
    # The loop must do real work, or the comparison proves little.
    assert expected[-1] - expected[0] > 1e-2
    np.testing.assert_allclose(ours, expected, rtol=1e-8, atol=0)
    # After the same number of M-steps the parameters are the same.
    np.testing.assert_allclose(gm.weights_, sk.weights_, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(gm.means_, sk.means_, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(gm.covariances_, sk.covariances_, rtol=1e-8, atol=1e-10)


def test_12_dimensional_lower_bounds_match_sklearn(mixture12):
    X = mixture12.X[:2000]
    resp = dirichlet_resp(len(X), 3, seed=5)
    expected, sk = sklearn_em(X, resp, 25)
    gm = GaussianMixture(3, tol=0.0, max_iter=25).fit(X, resp_init=resp)
    np.testing.assert_allclose(gm.lower_bounds_, expected, rtol=1e-8, atol=0)
    np.testing.assert_allclose(gm.means_, sk.means_, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(gm.covariances_, sk.covariances_, rtol=1e-8, atol=1e-10)


def test_converged_fit_matches_sklearn_fit_from_the_same_start(overlapping):
    """scikit-learn's public ``fit``, started from our first M-step's parameters, stops at the
    same iteration with the same parameters as our ``fit(resp_init=...)``."""
    X = overlapping.X
    k = 3
    resp = dirichlet_resp(len(X), k, seed=42)
    nk, means0, covs0 = _estimate_gaussian_parameters(X, resp, REG, "full")
    sk = sklearn_mixture.GaussianMixture(
        n_components=k,
        covariance_type="full",
        reg_covar=REG,
        tol=1e-3,
        max_iter=300,
        weights_init=nk / nk.sum(),
        means_init=means0,
        precisions_init=np.linalg.inv(covs0),
    ).fit(X)
    gm = GaussianMixture(k, tol=1e-3, max_iter=300, reg_covar=REG).fit(X, resp_init=resp)
    assert sk.converged_ and gm.converged_
    assert gm.n_iter_ == sk.n_iter_ > 5
    np.testing.assert_allclose(gm.lower_bound_, sk.lower_bound_, rtol=1e-8)
    np.testing.assert_allclose(gm.lower_bounds_, sk.lower_bounds_, rtol=1e-8)
    np.testing.assert_allclose(gm.weights_, sk.weights_, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(gm.means_, sk.means_, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(gm.covariances_, sk.covariances_, rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(gm.predict(X), sk.predict(X))


def sklearn_with(weights, means, covs):
    sk = sklearn_mixture.GaussianMixture(n_components=len(weights), covariance_type="full")
    sk.weights_, sk.means_, sk.covariances_ = weights, means, covs
    sk.precisions_cholesky_ = _compute_precision_cholesky(covs, "full")
    sk.n_features_in_ = means.shape[1]
    return sk


def test_same_parameters_give_sklearns_densities(mixture12):
    m = mixture12
    ours = GaussianMixture.from_parameters(m.weights, m.means, m.covariances)
    sk = sklearn_with(m.weights, m.means, m.covariances)
    # Points near the data and far from it (log-densities from about -10 to -10^4).
    rng = np.random.default_rng(0)
    X = np.vstack([m.X[:3000], rng.normal(0, 30, (1000, 12))])
    a, b = ours.score_samples(X), sk.score_samples(X)
    assert a.min() < -1e3
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=0)
    np.testing.assert_allclose(ours.predict_proba(m.X), sk.predict_proba(m.X), rtol=0, atol=1e-10)
    np.testing.assert_allclose(ours.bic(m.X), sk.bic(m.X), rtol=1e-10)
    np.testing.assert_allclose(ours.aic(m.X), sk.aic(m.X), rtol=1e-10)
    np.testing.assert_allclose(ours.precisions_cholesky_, sk.precisions_cholesky_, rtol=1e-9, atol=1e-12)


def test_fitted_model_scores_like_sklearn(overlapping):
    X = overlapping.X
    gm = GaussianMixture(3, random_state=0).fit(X)
    sk = sklearn_with(gm.weights_.copy(), gm.means_.copy(), gm.covariances_.copy())
    np.testing.assert_allclose(gm.score_samples(X), sk.score_samples(X), rtol=1e-10, atol=0)
    np.testing.assert_allclose(gm.score(X), sk.score(X), rtol=1e-10)
