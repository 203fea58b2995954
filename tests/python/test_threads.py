"""Heavy calls release the GIL, so other Python threads keep running meanwhile."""

from __future__ import annotations

import threading
import time

import numpy as np

from skillplan import GaussianMixture


def largest_stall(work) -> tuple:
    """Runs ``work`` in a thread while this thread ticks; returns (longest gap between two
    ticks, duration of the work), in seconds."""
    done = threading.Event()
    span = {}

    def run():
        t0 = time.perf_counter()
        work()
        span["t"] = time.perf_counter() - t0
        done.set()

    t = threading.Thread(target=run)
    last = time.perf_counter()
    worst = 0.0
    t.start()
    while not done.is_set():
        now = time.perf_counter()
        worst = max(worst, now - last)
        last = now
    t.join()
    return worst, span["t"]


def test_fit_and_score_release_the_gil():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(200_000, 12))
    gm = GaussianMixture(3, tol=0.0, max_iter=25, random_state=0)
    stall, took = largest_stall(lambda: gm.fit(X))
    # Holding the GIL through the fit would stop this thread for the whole fit.
    assert took > 0.1, took
    assert stall < 0.5 * took, (stall, took)

    big = np.repeat(X, 4, axis=0)
    stall, took = largest_stall(lambda: [(gm.score_samples(big), gm.predict_proba(big)) for _ in range(3)])
    assert took > 0.1, took
    assert stall < 0.5 * took, (stall, took)
