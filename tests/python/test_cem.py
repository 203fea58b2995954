"""skillplan.cem.optimize on analytic problems with known optima."""

import numpy as np
import pytest

import skillplan
from skillplan import cem

TARGET = np.array([3.0, 1.0])
DISC, RADIUS = np.array([1.5, 0.5]), 0.8


def inside(X):
    return np.linalg.norm(X - DISC, axis=1) < RADIUS


def gaussian_log_lik(X, mean, var):
    d = X.shape[1]
    return -0.5 * (((X - mean) ** 2).sum(axis=1) / var + d * np.log(2 * np.pi * var))


def reach(X):
    return gaussian_log_lik(X, TARGET, 0.25), ["obstacle" if h else True for h in inside(X)]


def test_converges_past_an_obstacle_and_never_accepts_inside_it():
    res = cem.optimize(reach, np.zeros(2), np.eye(2), n_iter=20, seed=3, record_samples=True)
    np.testing.assert_allclose(res.best, TARGET, atol=0.05)
    np.testing.assert_allclose(res.mean, TARGET, atol=0.05)
    assert res.mean_feasible
    assert res.costs[0] > res.costs[-1] + 1.0
    # J falls toward ln(2 pi 0.25), the cost of a sample exactly at the target.
    assert np.log(2 * np.pi * 0.25) - 0.02 < res.costs[-1] < np.log(2 * np.pi * 0.25) + 0.15
    assert res.rejected["obstacle"] > 0
    for t in res.trace:
        s = t["samples"]
        accepted = ~np.isnan(s["log_weight"])
        assert accepted.sum() == 100 == t["accepted"]
        np.testing.assert_array_equal(accepted, ~inside(s["xi"]))
        assert all((r == "obstacle") == (not a) for r, a in zip(s["rejection"], accepted))
        assert sum(t["rejected"].values()) == (~accepted).sum()


def test_same_seed_same_plan_other_seed_other_plan():
    a = cem.optimize(reach, np.zeros(2), np.eye(2), seed=5)
    b = cem.optimize(reach, np.zeros(2), np.eye(2), seed=5)
    c = cem.optimize(reach, np.zeros(2), np.eye(2), seed=6)
    assert a.best.tobytes() == b.best.tobytes()
    assert a.costs.tobytes() == b.costs.tobytes()
    assert a.best.tobytes() != c.best.tobytes()


def test_features_scored_by_a_learned_skill():
    # Demonstrations: 10-step straight lines from the origin to points near (2, -1);
    # features per step are (progress, x, y).
    rng = np.random.default_rng(0)
    s = np.linspace(0.1, 1.0, 10)
    demos = []
    for _ in range(30):
        end = np.array([2.0, -1.0]) + 0.05 * rng.normal(size=2)
        demos.append(np.column_stack([s, s * end[0], s * end[1]]))
    skill = skillplan.SkillModel.fit("line", ["s", "x", "y"], np.concatenate(demos), 1)

    def rollout(X):
        feats = np.stack([np.column_stack([s, s * x[0], s * x[1]]) for x in X])
        return feats, np.ones(len(X), dtype=bool)

    res = cem.optimize(rollout, np.zeros(2), np.eye(2), skill=skill, n_iter=15, seed=1)
    np.testing.assert_allclose(res.best, [2.0, -1.0], atol=0.05)
    # Per-sample feature arrays of different lengths are accepted too.
    def ragged(X):
        feats = [np.column_stack([s[: 5 + j % 5], (s * x[0])[: 5 + j % 5], (s * x[1])[: 5 + j % 5]])
                 for j, x in enumerate(X)]
        return feats, np.ones(len(X), dtype=bool)

    res = cem.optimize(ragged, np.zeros(2), np.eye(2), skill=skill, n_iter=15, seed=1)
    np.testing.assert_allclose(res.best, [2.0, -1.0], atol=0.1)


def test_goal_term_pulls_the_end_state():
    # Action: displacement ~ N((2, 0), I); goal: position ~ N((2, 1.5), 0.01 I).
    # l = -|x - (2,0)|^2/2 - beta |x - (2,1.5)|^2 / 0.02 peaks at y = 1.5 * 100 / 101.
    def rollout(X):
        return gaussian_log_lik(X, [2.0, 0.0], 1.0), gaussian_log_lik(X, [2.0, 1.5], 0.01), np.ones(len(X), bool)

    full = cem.optimize(rollout, np.zeros(2), np.eye(2), n_samples=200, n_iter=20, seed=5)
    free = cem.optimize(rollout, np.zeros(2), np.eye(2), n_samples=200, n_iter=20, seed=5, beta=0.0)
    np.testing.assert_allclose(full.best, [2.0, 150 / 101], atol=0.03)
    np.testing.assert_allclose(free.best, [2.0, 0.0], atol=0.1)


def test_mixture_surrogate_finds_both_modes():
    def rollout(X):
        a = gaussian_log_lik(X, [-2.0, 0.0], 0.1)
        b = gaussian_log_lik(X, [2.0, 0.0], 0.1)
        return np.logaddexp(a, b) + np.log(0.5), np.ones(len(X), bool)

    init = skillplan.GaussianMixture.from_parameters(
        [0.5, 0.5], [[-0.5, 0.5], [0.5, -0.5]], [2 * np.eye(2), 2 * np.eye(2)]
    )
    res = cem.optimize(rollout, mixture=init, n_samples=200, n_iter=15)
    xs = np.sort(res.mixture.means_[:, 0])
    np.testing.assert_allclose(xs, [-2.0, 2.0], atol=0.3)
    assert res.cov is None


def test_all_infeasible_raises_inside_the_budget():
    calls = []

    def blocked(X):
        calls.append(len(X))
        return np.zeros(len(X)), ["collision"] * len(X)

    with pytest.raises(cem.InfeasibleError, match="rejection budget of 300") as e:
        cem.optimize(blocked, np.zeros(2), np.eye(2), max_rejections=300)
    assert isinstance(e.value, ValueError)
    assert "collision: 300" in str(e.value)
    assert sum(calls) <= 300 + 20 * 100


def test_errors_of_the_rollout_and_of_the_settings():
    class Boom(Exception):
        pass

    def raises(X):
        raise Boom("from user code")

    with pytest.raises(Boom, match="from user code"):
        cem.optimize(raises, np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="shape"):
        cem.optimize(lambda X: (np.zeros(3), np.ones(len(X), bool)), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="feasibility entries"):
        cem.optimize(lambda X: (np.zeros(len(X)), [True]), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="must return"):
        cem.optimize(lambda X: np.zeros(len(X)), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="log-likelihood is NaN"):
        cem.optimize(lambda X: (np.full(len(X), np.nan), np.ones(len(X), bool)), np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match="alpha"):
        cem.optimize(reach, np.zeros(2), np.eye(2), alpha=1.5)
    with pytest.raises(ValueError, match="weighting"):
        cem.optimize(reach, np.zeros(2), np.eye(2), weighting="best")
    with pytest.raises(ValueError, match="cov must have shape"):
        cem.optimize(reach, np.zeros(2), np.eye(3))
    with pytest.raises(ValueError, match="positive definite"):
        cem.optimize(reach, np.zeros(2), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="initial surrogate"):
        cem.optimize(reach)
