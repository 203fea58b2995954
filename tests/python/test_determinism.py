"""Same seed, same bits (on any number of threads); sampling draws from the model."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from skillplan import GaussianMixture


@pytest.mark.parametrize("init_params", ["k-means++", "kmeans"])
def test_same_random_state_same_fit(overlapping, init_params):
    X = overlapping.X
    a = GaussianMixture(4, random_state=12, n_init=2, init_params=init_params).fit(X)
    b = GaussianMixture(4, random_state=12, n_init=2, init_params=init_params).fit(X)
    assert a.to_json() == b.to_json()
    assert a.means_.tobytes() == b.means_.tobytes()
    # None means seed 0.
    kw = dict(init_params=init_params)
    assert GaussianMixture(4, **kw).fit(X).to_json() == GaussianMixture(4, random_state=0, **kw).fit(X).to_json()
    # Another seed starts elsewhere (k-means++ picks other seeds).
    c = GaussianMixture(4, random_state=13, n_init=2, **kw).fit(X)
    assert c.lower_bounds_[0] != a.lower_bounds_[0]


def test_same_seed_same_draws(overlapping):
    gm = GaussianMixture(3, random_state=5).fit(overlapping.X)
    X1, l1 = gm.sample(1000)
    X2, l2 = gm.sample(1000)
    assert X1.tobytes() == X2.tobytes() and np.array_equal(l1, l2)
    assert X1.shape == (1000, 4) and l1.shape == (1000,) and l1.dtype == np.int64
    X3, _ = gm.set_params(random_state=6).sample(1000)
    assert not np.array_equal(X1, X3)
    # A shorter draw is a prefix of a longer one from the same stream.
    X4, l4 = gm.set_params(random_state=5).sample(10)
    assert X4.tobytes() == X1[:10].tobytes() and np.array_equal(l4, l1[:10])


def test_sample_statistics_match_the_model(mixture12):
    m = mixture12
    gm = GaussianMixture.from_parameters(m.weights, m.means, m.covariances)
    gm.set_params(random_state=2024)
    n = 200_000
    X, labels = gm.sample(n)
    counts = np.bincount(labels, minlength=3)
    # Component frequencies: binomial standard error sqrt(w (1 - w) / n); allow 5 of them.
    se_w = np.sqrt(m.weights * (1 - m.weights) / n)
    assert np.all(np.abs(counts / n - m.weights) < 5 * se_w)
    for c in range(3):
        Xc = X[labels == c]
        nc = len(Xc)
        S = m.covariances[c]
        # Mean of coordinate j: standard error sqrt(S_jj / n_c).
        se_mu = np.sqrt(np.diag(S) / nc)
        assert np.all(np.abs(Xc.mean(axis=0) - m.means[c]) < 5 * se_mu)
        # Covariance entry (i, j) of Gaussian data: standard error
        # sqrt((S_ii S_jj + S_ij^2) / n_c). 5 standard errors over 78 distinct entries
        # leaves a false-alarm chance below 1e-4 (and the draw is seeded anyway).
        se_cov = np.sqrt((np.outer(np.diag(S), np.diag(S)) + S**2) / nc)
        emp = np.cov(Xc, rowvar=False, bias=True)
        assert np.all(np.abs(emp - S) < 5 * se_cov)
    # The mixture's overall mean.
    overall = m.weights @ m.means
    total_cov = sum(
        w * (S + np.outer(mu - overall, mu - overall))
        for w, mu, S in zip(m.weights, m.means, m.covariances)
    )
    assert np.all(np.abs(X.mean(axis=0) - overall) < 5 * np.sqrt(np.diag(total_cov) / n))


_SCRIPT = textwrap.dedent(
    """
    import hashlib, sys
    import numpy as np
    from skillplan import GaussianMixture
    X = np.random.default_rng(1).normal(size=(20000, 6))
    X[:7000] += 3.0
    gm = GaussianMixture(3, random_state=9, n_init=2, init_params="kmeans").fit(X)
    s = gm.score_samples(X).tobytes() + gm.predict_proba(X).tobytes() + gm.sample(5000)[0].tobytes()
    print(hashlib.sha256(gm.to_json().encode() + s).hexdigest())
    """
)


def test_results_do_not_depend_on_the_thread_count():
    digests = set()
    for threads in ("1", "2", "3"):
        env = {**os.environ, "RAYON_NUM_THREADS": threads}
        out = subprocess.run(
            [sys.executable, "-c", _SCRIPT], env=env, capture_output=True, text=True, check=True
        )
        digests.add(out.stdout.strip())
    assert len(digests) == 1, digests
