"""Degenerate data gives finite fits; bad input raises ValueError naming the problem.

No input may reach a Rust panic: pyo3 would raise ``PanicException``, which derives from
``BaseException``, so ``pytest.raises(ValueError)`` would not catch it and the test would fail.
"""

from __future__ import annotations

import numpy as np
import pytest

from skillplan import GaussianMixture


def assert_finite_fit(gm, X):
    for a in (gm.weights_, gm.means_, gm.covariances_):
        assert np.all(np.isfinite(a))
    assert np.isclose(gm.weights_.sum(), 1.0)
    for S in gm.covariances_:
        assert np.linalg.eigvalsh(S).min() > 0
    assert np.all(np.isfinite(gm.score_samples(X)))
    assert np.all(np.isfinite(gm.lower_bounds_))


def test_duplicate_points():
    rng = np.random.default_rng(0)
    X = np.vstack([np.tile([1.0, 2.0, 3.0], (40, 1)), rng.normal(size=(10, 3))])
    assert_finite_fit(GaussianMixture(3, random_state=0).fit(X), X)
    same = np.tile([1.0, -1.0], (30, 1))  # every point identical
    gm = GaussianMixture(2, random_state=0).fit(same)
    assert_finite_fit(gm, same)
    # All spread comes from the floor: covariance reg_covar * I.
    np.testing.assert_allclose(gm.covariances_[0], 1e-6 * np.eye(2), rtol=1e-6)


def test_constant_feature():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(200, 4))
    X[:, 2] = 7.5
    gm = GaussianMixture(2, random_state=0).fit(X)
    assert_finite_fit(gm, X)
    np.testing.assert_allclose(gm.covariances_[:, 2, 2], 1e-6, rtol=1e-6)


def test_fewer_points_than_dimensions():
    X = np.random.default_rng(2).normal(size=(5, 12))
    gm = GaussianMixture(2, random_state=0).fit(X)
    assert_finite_fit(gm, X)


@pytest.mark.parametrize(
    "X, k, fragments",
    [
        (np.zeros((2, 3)), 3, ["2 samples cannot support 3 mixture components"]),
        (np.empty((0, 3)), 1, ["data is empty"]),
        (np.empty((4, 0)), 1, ["feature dimension is empty"]),
        (np.arange(10.0), 1, ["2-D array", "1-D", "reshape"]),
        (np.zeros((2, 2, 2)), 1, ["2-D array", "3-D"]),
        ([["a", "b"]], 1, ["convertible to a float64 array"]),
        ([[1.0, 2.0], [3.0]], 1, ["convertible to a float64 array"]),
    ],
)
def test_bad_data(X, k, fragments):
    with pytest.raises(ValueError) as e:
        GaussianMixture(k).fit(X)
    for f in fragments:
        assert f in str(e.value)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_data_names_the_entry(bad):
    X = np.random.default_rng(3).normal(size=(20, 3))
    X[4, 1] = bad
    with pytest.raises(ValueError, match=r"non-finite value \((NaN|inf|-inf)\) at row 4, column 1"):
        GaussianMixture(2).fit(X)
    gm = GaussianMixture(2).fit(np.nan_to_num(X, posinf=0.0, neginf=0.0))
    # Every query names the argument and the entry in the same words, whichever side scans.
    for query in (gm.score_samples, gm.score, gm.predict, gm.predict_proba, gm.bic):
        with pytest.raises(
            ValueError, match=r"^X has a non-finite value \((NaN|inf|-inf)\) at row 4, column 1$"
        ):
            query(X)


def test_dimension_mismatch_at_score_time():
    gm = GaussianMixture(2).fit(np.random.default_rng(4).normal(size=(50, 3)))
    for method in (gm.score_samples, gm.score, gm.predict, gm.predict_proba, gm.bic):
        with pytest.raises(ValueError, match="number of features: expected 3, got 2"):
            method(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="data is empty"):
        gm.score_samples(np.empty((0, 3)))
    with pytest.raises(ValueError, match="2-D array"):
        gm.score_samples(np.zeros(3))


@pytest.mark.parametrize(
    "w, fragment",
    [
        (np.ones(19), "sample_weight length: expected 20, got 19"),
        (-np.ones(20), "entry 0 is -1"),
        (np.zeros(20), "weights sum to zero"),
        (np.r_[np.ones(19), np.nan], "entry 19 is NaN"),
        (np.r_[np.ones(19), np.inf], "entry 19 is inf"),
        (np.ones((20, 1)), "sample_weight must be a 1-D array"),
    ],
)
def test_bad_sample_weights(w, fragment):
    X = np.random.default_rng(5).normal(size=(20, 2))
    with pytest.raises(ValueError) as e:
        GaussianMixture(2).fit(X, sample_weight=w)
    assert fragment in str(e.value)


@pytest.mark.parametrize(
    "resp, fragment",
    [
        (np.full((20, 3), 1 / 3), "resp_init has shape (20, 3); expected (n_samples, n_components) = (20, 2)"),
        (np.full((19, 2), 0.5), "resp_init has shape (19, 2)"),
        (np.full(20, 0.5), "resp_init must be a 2-D array"),
        (np.full((20, 2), 0.7), "resp_init rows must sum to 1; row 0 sums to 1.4"),
        (np.tile([1.5, -0.5], (20, 1)), "initial responsibilities (must be finite and >= 0)"),
        (np.tile([np.nan, 0.5], (20, 1)), "non-finite value (NaN) at row 0, column 0"),
    ],
)
def test_bad_resp_init(resp, fragment):
    X = np.random.default_rng(6).normal(size=(20, 2))
    with pytest.raises(ValueError) as e:
        GaussianMixture(2).fit(X, resp_init=resp)
    assert fragment in str(e.value)


@pytest.mark.parametrize(
    "params, fragment",
    [
        (dict(n_components=0), "n_components must be an int >= 1, got 0"),
        (dict(n_components=-2), "n_components must be an int >= 1, got -2"),
        (dict(n_components=2.5), "n_components must be an int >= 1, got 2.5"),
        (dict(n_components=True), "n_components must be an int"),
        (dict(n_init=0), "n_init must be an int >= 1"),
        (dict(max_iter=0), "max_iter must be an int >= 1"),
        (dict(tol=-1.0), "tol must be a finite float >= 0, got -1.0"),
        (dict(tol=np.nan), "tol must be a finite float >= 0"),
        (dict(reg_covar=-1e-6), "reg_covar must be a finite float >= 0"),
        (dict(reg_covar="big"), "reg_covar must be a finite float >= 0, got 'big'"),
        (dict(random_state=-1), "random_state must be in [0, 2**64), got -1"),
        (dict(random_state=2**64), "random_state must be in [0, 2**64)"),
        (dict(random_state=np.random.RandomState(0)), "random_state must be None or an int seed"),
        (dict(init_params="random"), "init_params must be one of 'k-means++', 'kmeans', got 'random'"),
        (dict(init_params=None), "init_params must be one of"),
    ],
)
def test_bad_parameters(params, fragment):
    X = np.random.default_rng(7).normal(size=(20, 2))
    gm = GaussianMixture(**{"n_components": 2, **params})
    with pytest.raises(ValueError) as e:
        gm.fit(X)
    assert fragment in str(e.value)


def test_numpy_integer_parameters_are_accepted():
    X = np.random.default_rng(8).normal(size=(20, 2))
    gm = GaussianMixture(np.int64(2), max_iter=np.int32(10), random_state=np.uint64(2**63)).fit(X)
    assert gm.weights_.shape == (2,)


def test_bad_sample_request():
    gm = GaussianMixture(1).fit(np.random.default_rng(9).normal(size=(20, 2)))
    for n, fragment in [(0, "got 0"), (-3, "got -3"), (1.5, "got 1.5")]:
        with pytest.raises(ValueError, match=f"n_samples must be an int >= 1, {fragment}"):
            gm.sample(n)


@pytest.mark.parametrize(
    "weights, means, covs, fragment",
    [
        ([0.5, 0.6], np.zeros((2, 2)), np.stack([np.eye(2)] * 2), "weights sum to 1.1, not 1"),
        ([1.5, -0.5], np.zeros((2, 2)), np.stack([np.eye(2)] * 2), "weight 1 is -0.5"),
        ([1.0], np.zeros((1, 2)), np.array([[[1.0, 2.0], [2.0, 1.0]]]), "not positive definite"),
        ([1.0], np.zeros((1, 2)), np.array([[[1.0, 0.5], [0.0, 1.0]]]), "not symmetric"),
        ([0.5, 0.5], np.zeros((1, 2)), np.stack([np.eye(2)] * 2), "number of means against weights"),
        ([1.0], np.zeros((1, 2)), np.eye(3)[None], "covariances[0] size: expected 2, got 3"),
        ([1.0], np.zeros((1, 2)), np.ones((1, 2, 3)), "covariances[0] size"),
        ([], np.zeros((0, 2)), np.zeros((0, 2, 2)), "mixture weights is empty"),
        ([1.0], np.zeros((1, 2)), np.eye(2), "covariances must be a 3-D array"),
        ([1.0], np.array([[np.nan, 0.0]]), np.eye(2)[None], "component 0 has a non-finite value"),
    ],
)
def test_bad_parameters_for_from_parameters(weights, means, covs, fragment):
    with pytest.raises(ValueError) as e:
        GaussianMixture.from_parameters(weights, means, covs)
    assert fragment in str(e.value)
