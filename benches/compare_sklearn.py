"""skillplan's GaussianMixture against scikit-learn's, in one run on the same data.

    python benches/compare_sklearn.py [--quick]

For (3000, 12) and (100000, 12) samples of a 3-component mixture it times

* the full fit with the same ``tol``, ``max_iter`` and ``reg_covar``, for each of
  ``init_params="k-means++"`` and ``"kmeans"`` (scikit-learn's default), averaged over
  random_state 0..39 at (3000, 12) and 0..4 at (100000, 12) (time per fit and mean EM
  iterations). The iteration counts are printed because the two libraries' k-means++ draw
  different seeds and start EM from different responsibilities (scikit-learn's starts each
  component from its seed point alone, ours assigns every sample to its nearest seed). At
  (3000, 12) one fit's count is the luck of its seeds (3 to 22 iterations over seeds 0-39,
  in both libraries), and over 40 seeds both average 5.6-5.7, where 5 seeds gave 4.4
  against 5.4: hence 40 seeds there;
* EM from the same start for a fixed number of iterations (``tol=0``), which compares the
  cost of an iteration with nothing else in the way;

and the batch log-density (``score_samples``) of 1e6 points under the same parameters, in
points per second. Times are the best of a few repeats (wall clock, all cores: the Rust core
uses rayon, scikit-learn uses numpy's BLAS threads), in ``--rounds`` rounds (default 3) that
alternate the two libraries. Speed-up = scikit-learn time / ours.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import numpy as np
import sklearn
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture as SkGMM
from sklearn.mixture._gaussian_mixture import _compute_precision_cholesky

import skillplan
from _machine import machine_line
from skillplan import GaussianMixture

K, D = 3, 12
TOL, MAX_ITER, REG = 1e-3, 100, 1e-6
FIXED_ITERS = 20
# Seeds of the full fits, per sample count (see the module doc).
SEEDS = {3000: 40, 100_000: 5}


def make_data(n: int, seed: int = 0) -> np.ndarray:
    """n samples of a 3-component mixture in 12-D: means 4 apart, random SPD covariances."""
    rng = np.random.default_rng(seed)
    means = rng.normal(0.0, 4.0 / np.sqrt(2 * D), (K, D)) * 2.0
    covs = []
    for _ in range(K):
        q, _ = np.linalg.qr(rng.standard_normal((D, D)))
        covs.append((q * rng.uniform(0.3, 1.5, D)) @ q.T)
    labels = rng.choice(K, size=n, p=[0.45, 0.35, 0.2])
    X = np.empty((n, D))
    for c in range(K):
        idx = labels == c
        X[idx] = rng.multivariate_normal(means[c], covs[c], size=idx.sum())
    return X


def best_time(fn, repeats: int):
    """(best wall time in seconds, result of the last call).

    First a pause: after a call, OpenBLAS's worker threads (scikit-learn) busy-wait for about
    0.1 s, and on a machine with few cores they would slow down whichever library is timed
    next (we measured skillplan 1.6x slower right after a scikit-learn fit on 2 cores). Then
    one untimed warm-up call, which wakes the library's own worker threads; then the
    repeats, back to back.
    """
    time.sleep(0.3)
    out = fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def paired(fa, fb, repeats: int, rounds: int):
    """(best time of fa, its last result, best time of fb, its last result), each the best of
    `rounds` alternating rounds of :func:`best_time`. A shared machine's speed drifts (this
    one's by a third within a minute): alternating makes a slow spell slow both libraries
    rather than whichever happened to run during it."""
    ta = tb = float("inf")
    for _ in range(rounds):
        t, oa = best_time(fa, repeats)
        ta = min(ta, t)
        t, ob = best_time(fb, repeats)
        tb = min(tb, t)
    return ta, oa, tb, ob


def initial_state(X: np.ndarray, seed: int = 1):
    """Random Dirichlet responsibilities and the M-step from them (both libraries' start)."""
    resp = np.random.default_rng(seed).dirichlet(np.ones(K), size=len(X))
    nk = resp.sum(axis=0)
    means = resp.T @ X / nk[:, None]
    covs = np.empty((K, D, D))
    for c in range(K):
        diff = X - means[c]
        covs[c] = (resp[:, c] * diff.T) @ diff / nk[c] + REG * np.eye(D)
    return resp, nk / len(X), means, covs


def fmt_row(cells, widths):
    return "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and 2e5 scored points")
    ap.add_argument(
        "--rounds", type=int, default=3, help="alternating rounds per comparison (default 3)"
    )
    args = ap.parse_args()
    warnings.simplefilter("ignore", ConvergenceWarning)
    rep_small, rep_big = (2, 1) if args.quick else (10, 3)
    rounds = 1 if args.quick else max(1, args.rounds)

    print(f"skillplan {skillplan.__version__}, scikit-learn {sklearn.__version__}, numpy {np.__version__}")
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs, "
        f"RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'unset')}, "
        f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}"
    )
    print(machine_line())
    print(f"k={K}, d={D}, tol={TOL}, max_iter={MAX_ITER}, reg_covar={REG}, full covariances")
    print(f"each time the best of {rounds} rounds alternating the two libraries\n")

    widths = [50, 10, 6, 12, 6, 9]
    header = ["task", "sklearn s", "iters", "skillplan s", "iters", "speed-up"]
    print(fmt_row(header, widths))
    print(fmt_row(["-" * w for w in widths], widths))
    results = {}
    for n in (3000, 100_000):
        X = make_data(n)
        rep = rep_small if n <= 10_000 else rep_big

        # Full fits: seeds 0..S-1, each timed as the best of `rep` (in alternating rounds);
        # mean time and iterations over the seeds (one seed alone is luck of the
        # initialisation).
        def fits(make_sk, make_us):
            tot_sk = tot_us = 0.0
            it_sk, it_us = [], []
            for seed in range(SEEDS[n]):
                t_a, m_a, t_b, m_b = paired(
                    lambda: make_sk(seed).fit(X), lambda: make_us(seed).fit(X), rep, rounds
                )
                tot_sk, tot_us = tot_sk + t_a, tot_us + t_b
                it_sk.append(m_a.n_iter_)
                it_us.append(m_b.n_iter_)
            k = SEEDS[n]
            return tot_sk / k, float(np.mean(it_sk)), tot_us / k, float(np.mean(it_us))

        common = dict(tol=TOL, max_iter=MAX_ITER, reg_covar=REG)
        t_sk, it_sk, t_us, it_us = fits(
            lambda s: SkGMM(K, init_params="k-means++", random_state=s, **common),
            lambda s: GaussianMixture(K, init_params="k-means++", random_state=s, **common),
        )
        t_sk_km, it_sk_km, t_us_km, it_us_km = fits(
            lambda s: SkGMM(K, init_params="kmeans", random_state=s, **common),
            lambda s: GaussianMixture(K, init_params="kmeans", random_state=s, **common),
        )
        print(fmt_row([f"fit ({n}, {D}), init 'k-means++'", f"{t_sk:.4f}", f"{it_sk:.1f}", f"{t_us:.4f}", f"{it_us:.1f}", f"{t_sk / t_us:.1f}x"], widths))
        print(fmt_row([f"fit ({n}, {D}), init 'kmeans'", f"{t_sk_km:.4f}", f"{it_sk_km:.1f}", f"{t_us_km:.4f}", f"{it_us_km:.1f}", f"{t_sk_km / t_us_km:.1f}x"], widths))
        print(fmt_row([f"fit ({n}, {D}), sklearn 'kmeans' / ours 'k-means++'", f"{t_sk_km:.4f}", f"{it_sk_km:.1f}", f"{t_us:.4f}", f"{it_us:.1f}", f"{t_sk_km / t_us:.1f}x"], widths))
        results[f"fit{n}"] = t_sk_km / t_us_km
        results[f"fitpp{n}"] = t_sk / t_us

        resp, w0, m0, c0 = initial_state(X)
        t_sk_fixed, _, t_us_fixed, _ = paired(
            lambda: SkGMM(
                K,
                tol=0.0,
                max_iter=FIXED_ITERS,
                reg_covar=REG,
                init_params="random_from_data",
                weights_init=w0,
                means_init=m0,
                precisions_init=np.linalg.inv(c0),
                random_state=0,
            ).fit(X),
            lambda: GaussianMixture(K, tol=0.0, max_iter=FIXED_ITERS, reg_covar=REG).fit(X, resp_init=resp),
            rep,
            rounds,
        )
        print(fmt_row([f"EM ({n}, {D}), same start, {FIXED_ITERS} iterations", f"{t_sk_fixed:.4f}", FIXED_ITERS, f"{t_us_fixed:.4f}", FIXED_ITERS, f"{t_sk_fixed / t_us_fixed:.1f}x"], widths))
        results[f"em{n}"] = t_sk_fixed / t_us_fixed

    # Batch log-density under the same parameters.
    n_score = 200_000 if args.quick else 1_000_000
    fitted = GaussianMixture(K, random_state=0).fit(make_data(3000))
    sk = SkGMM(K, covariance_type="full")
    sk.weights_, sk.means_, sk.covariances_ = fitted.weights_.copy(), fitted.means_.copy(), fitted.covariances_.copy()
    sk.precisions_cholesky_ = _compute_precision_cholesky(sk.covariances_, "full")
    sk.n_features_in_ = D
    Xs = make_data(n_score, seed=5)
    t_sk_s, a, t_us_s, b = paired(
        lambda: sk.score_samples(Xs), lambda: fitted.score_samples(Xs), rep_big, rounds
    )
    assert np.allclose(a, b, rtol=1e-10), "the two libraries disagree"
    print(fmt_row(["-" * w for w in widths], widths))
    widths2 = [50, 16, 16, 9]
    print(fmt_row(["score_samples", "sklearn pts/s", "skillplan pts/s", "speed-up"], widths2))
    print(fmt_row([f"{n_score:.0e} points, k={K}, d={D}", f"{n_score / t_sk_s:,.0f}", f"{n_score / t_us_s:,.0f}", f"{t_sk_s / t_us_s:.1f}x"], widths2))
    results["score"] = t_sk_s / t_us_s

    # The targets of the speed issue: a fit with the same init (each library's default
    # "kmeans", and "k-means++" as well) >= 8x, EM iterations from the same start and the
    # batch density >= 10x.
    targets = (
        ("fit3000", "fit (3000, 12), 'kmeans'", 8),
        ("fitpp3000", "fit (3000, 12), 'k-means++'", 8),
        ("fit100000", "fit (100000, 12), 'kmeans'", 8),
        ("fitpp100000", "fit (100000, 12), 'k-means++'", 8),
        ("em3000", f"EM (3000, 12), {FIXED_ITERS} it.", 10),
        ("em100000", f"EM (100000, 12), {FIXED_ITERS} it.", 10),
        ("score", "score_samples", 10),
    )
    print("\ntargets: fit >= 8x, EM iterations and score_samples >= 10x")
    for key, label, want in targets:
        print(f"  {label:<32} {results[key]:5.1f}x  (>= {want}x) {'met' if results[key] >= want else 'MISSED'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
