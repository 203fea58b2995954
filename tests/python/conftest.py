"""Shared data for the Python tests: seeded mixtures with known parameters."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest


def random_spd(rng: np.random.Generator, d: int, lo: float, hi: float) -> np.ndarray:
    """A random symmetric positive definite matrix with eigenvalues in [lo, hi]."""
    q, _ = np.linalg.qr(rng.standard_normal((d, d)))
    return (q * rng.uniform(lo, hi, d)) @ q.T


@dataclass
class Mixture:
    """Data drawn from a known mixture, with the true labels."""

    weights: np.ndarray  # (k,)
    means: np.ndarray  # (k, d)
    covariances: np.ndarray  # (k, d, d)
    X: np.ndarray  # (n, d)
    labels: np.ndarray  # (n,)


def draw_mixture(seed, n, weights, means, covariances) -> Mixture:
    rng = np.random.default_rng(seed)
    labels = rng.choice(len(weights), size=n, p=weights)
    X = np.empty((n, means.shape[1]))
    for c in range(len(weights)):
        idx = labels == c
        X[idx] = rng.multivariate_normal(means[c], covariances[c], size=idx.sum())
    return Mixture(np.asarray(weights), means, covariances, X, labels)


@pytest.fixture(scope="session")
def mixture12() -> Mixture:
    """n = 5000 samples of a 3-component mixture in 12 dimensions.

    Weights 0.4/0.35/0.25, component covariances with eigenvalues in [0.25, 1], means
    8 apart (8 standard deviations at least): the components do not overlap, so every
    error of an EM fit against the truth is sampling error.
    """
    rng = np.random.default_rng(20240611)
    d, k = 12, 3
    # Means at the corners of a scaled simplex: pairwise distance 8.
    means = 8.0 / np.sqrt(2.0) * np.eye(k, d)
    means = means @ np.linalg.qr(rng.standard_normal((d, d)))[0]
    covs = np.stack([random_spd(rng, d, 0.25, 1.0) for _ in range(k)])
    return draw_mixture(7, 5000, np.array([0.4, 0.35, 0.25]), means, covs)


@pytest.fixture(scope="session")
def overlapping() -> Mixture:
    """1000 samples of three overlapping 4-D components: EM needs many iterations."""
    rng = np.random.default_rng(99)
    d = 4
    means = rng.normal(0.0, 1.2, (3, d))
    covs = np.stack([random_spd(rng, d, 0.3, 1.5) for _ in range(3)])
    return draw_mixture(11, 1000, np.array([0.5, 0.3, 0.2]), means, covs)


# --- Shared real data (Needle Master human trials) -------------------------------------

_REPO = Path(__file__).resolve().parents[2]
NEEDLE_HUMAN = "needle-master/human-2015-10-19"


def needle_data_dir() -> Path:
    """The folder of the 13 levels and 40 human trials of ``../shared/data``.

    ``SKILLPLAN_DATA`` names the data root (default ``<repo>/../shared/data``). When the
    folder is absent the calling test is skipped with a visible reason, unless
    ``SKILLPLAN_DATA`` was set: then a missing folder is a failure.
    """
    root = os.environ.get("SKILLPLAN_DATA")
    base = Path(root) if root else _REPO.parent / "shared" / "data"
    d = base / NEEDLE_HUMAN
    if not d.is_dir():
        if root:
            pytest.fail(f"SKILLPLAN_DATA={root} is set but {d} does not exist")
        pytest.skip(
            f"shared Needle Master data not found at {d} (set SKILLPLAN_DATA to its root)"
        )
    return d


@pytest.fixture(scope="session")
def needle_data() -> Path:
    """The shared human-trial folder (see :func:`needle_data_dir`)."""
    return needle_data_dir()
