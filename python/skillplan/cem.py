"""The cross-entropy planner, for systems of your own.

You supply a batch ``rollout``: called with samples ``X`` of shape ``(M, d)`` (trajectory
parameters ``xi``, one per row), it rolls each one out and returns how expert-like it is and
whether it is feasible. The planner draws from the surrogate ``pi(xi | v)``, redraws rejected
samples until ``n_samples`` are accepted (or the rejection budget runs out:
:class:`InfeasibleError`), weights them by ``l_j = agg_i log p(x_ij | A) + beta log
p(x_goal_j | A')``, and moves the surrogate toward the weighted samples with step size
``alpha`` and a decaying diagonal term.

What ``rollout(X)`` returns, either

- ``(log_lik, feasible)`` or ``(log_lik, goal_log_lik, feasible)``: ``log_lik`` of shape
  ``(M,)`` (one log-likelihood per sample) or ``(M, N)`` (per step, combined by
  ``weighting``); ``goal_log_lik`` of shape ``(M,)``; or, with ``skill=`` given,
- ``(features, feasible)`` or ``(features, goal_features, feasible)``: ``features`` of shape
  ``(M, N, n_features)`` or a sequence of ``M`` arrays ``(N_j, n_features)`` scored by
  ``skill``; ``goal_features`` of shape ``(M, n_goal_features)`` scored by ``goal=``.

``feasible`` has one entry per sample: ``True`` (accepted), ``False`` (rejected as
``"infeasible"``) or a string naming why it was rejected (``"collision"``...). Values of
rejected rows are ignored.

Example
-------
>>> import numpy as np
>>> from skillplan import cem
>>> target = np.array([2.0, 1.0])
>>> def rollout(X):
...     log_lik = -0.5 * ((X - target) ** 2).sum(axis=1) / 0.1
...     return log_lik, np.linalg.norm(X - [1.0, 0.5], axis=1) > 0.4
>>> res = cem.optimize(rollout, np.zeros(2), np.eye(2), n_iter=15, seed=1)
>>> bool(np.allclose(res.best, target, atol=0.1))
True
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence

import numpy as np

from . import _native
from ._checks import as_float_array
from ._gmm import GaussianMixture
from ._skill import SkillModel

__all__ = ["CemResult", "InfeasibleError", "optimize"]

InfeasibleError = _native.InfeasibleError


@dataclass(frozen=True)
class CemResult:
    """What the planner found for one action.

    Attributes
    ----------
    best : ndarray, shape (d,)
        The best accepted sample of all iterations.
    best_log_weight : float
        Its log-weight ``l``.
    mean : ndarray, shape (d,)
        The final surrogate's mean (the heaviest component's, for a mixture).
    mean_feasible : bool
        Whether that mean was accepted when rolled out.
    cov : ndarray of shape (d, d), or None
        The final Gaussian surrogate's covariance (None for a mixture surrogate).
    mixture : GaussianMixture or None
        The final mixture surrogate (None for a Gaussian one).
    costs : ndarray, shape (n_iterations,)
        The cost ``J_t = -(1/M) sum_j l_j`` of every iteration.
    trace : list of dict
        Per iteration: ``iteration``, ``cost``, ``accepted``, ``rejected`` (reason -> count),
        ``best_log_weight``, ``mean`` (after the update), ``lambda``, and ``samples`` (with
        ``record_samples=True``: ``xi`` (S, d), ``log_weight`` (S,) NaN where rejected,
        ``rejection`` list of reasons or None).
    rejected : dict
        Rejections by reason over the whole action.
    """

    best: np.ndarray
    best_log_weight: float
    mean: np.ndarray
    mean_feasible: bool
    cov: Optional[np.ndarray]
    mixture: Optional[GaussianMixture]
    costs: np.ndarray
    trace: List[Dict[str, Any]] = field(repr=False)
    rejected: Dict[str, int]


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.squeeze(m, axis) + np.log(np.sum(np.exp(a - m), axis=axis))


def _reasons(feasible, m: int) -> List[Optional[str]]:
    if isinstance(feasible, np.ndarray) and feasible.dtype == bool:
        flags: Sequence = feasible.tolist()
    else:
        flags = list(feasible)
    if len(flags) != m:
        raise ValueError(f"rollout returned {len(flags)} feasibility entries for {m} samples")
    out: List[Optional[str]] = []
    for j, f in enumerate(flags):
        if isinstance(f, str):
            if not f:
                raise ValueError(f"rollout: feasibility entry {j} is an empty reason")
            out.append(f)
        elif isinstance(f, (bool, np.bool_)):
            out.append(None if f else "infeasible")
        else:
            raise ValueError(
                f"rollout: feasibility entry {j} is {f!r}; use True, False or a reason string"
            )
    return out


def _per_sample(values, m: int, what: str) -> List[np.ndarray]:
    """Rows of a (M, ...) array or a sequence of M arrays, each as float64."""
    if isinstance(values, np.ndarray):
        if values.shape[:1] != (m,):
            raise ValueError(f"rollout returned {what} of shape {values.shape} for {m} samples")
        return [np.asarray(v, dtype=np.float64) for v in values]
    seq = list(values)
    if len(seq) != m:
        raise ValueError(f"rollout returned {len(seq)} {what} for {m} samples")
    return [np.asarray(v, dtype=np.float64) for v in seq]


def _evaluator(rollout: Callable, skill: Optional[SkillModel], goal: Optional[SkillModel]):
    def evaluate(X: np.ndarray):
        m = X.shape[0]
        ret = rollout(X)
        if not isinstance(ret, tuple) or len(ret) not in (2, 3):
            raise ValueError(
                "rollout must return (values, feasible) or (values, goal_values, feasible)"
            )
        values, feasible = ret[0], ret[-1]
        goal_values = ret[1] if len(ret) == 3 else None
        reasons = _reasons(feasible, m)
        ok = np.array([r is None for r in reasons], dtype=bool)
        mean = np.zeros(m)
        lse = np.zeros(m)
        gl = np.zeros(m)
        if skill is None:
            ll = np.asarray(values, dtype=np.float64)
            if ll.ndim == 1 and ll.shape[0] == m:
                mean, lse = ll.copy(), ll.copy()
            elif ll.ndim == 2 and ll.shape[0] == m:
                mean, lse = ll.mean(axis=1), _logsumexp(ll, axis=1)
            else:
                raise ValueError(
                    f"rollout returned log-likelihoods of shape {ll.shape}; expected ({m},) or ({m}, N)"
                )
        else:
            rows = _per_sample(values, m, "feature arrays")
            idx = np.flatnonzero(ok)
            if idx.size:
                chunks = [rows[j] for j in idx]
                for j, c in zip(idx, chunks):
                    if c.ndim != 2 or c.shape[0] == 0 or c.shape[1] != skill.n_features_in_:
                        raise ValueError(
                            f"rollout: features of sample {j} have shape {c.shape}; expected "
                            f"(N, {skill.n_features_in_}) with N >= 1 for skill {skill.action!r}"
                        )
                scores = skill.score_samples(np.concatenate(chunks))
                bounds = np.cumsum([0] + [c.shape[0] for c in chunks])
                for j, a, b in zip(idx, bounds[:-1], bounds[1:]):
                    s = scores[a:b]
                    mean[j] = s.mean()
                    lse[j] = _logsumexp(s, axis=0)
        if goal_values is not None:
            idx = np.flatnonzero(ok)
            if goal is None:
                g = np.asarray(goal_values, dtype=np.float64)
                if g.shape != (m,):
                    raise ValueError(
                        f"rollout returned goal log-likelihoods of shape {g.shape}; expected ({m},)"
                    )
                gl = g.copy()
            elif idx.size:
                gf = np.asarray(goal_values, dtype=np.float64)
                if gf.ndim != 2 or gf.shape != (m, goal.n_features_in_):
                    raise ValueError(
                        f"rollout returned goal features of shape {gf.shape}; expected "
                        f"({m}, {goal.n_features_in_}) for goal skill {goal.action!r}"
                    )
                gl[idx] = goal.score_samples(gf[idx])
        elif goal is not None:
            raise ValueError("a goal model was given but rollout returned no goal features")
        return mean, lse, gl, reasons

    return evaluate


def optimize(
    rollout: Callable,
    mean=None,
    cov=None,
    *,
    mixture: Optional[GaussianMixture] = None,
    skill: Optional[SkillModel] = None,
    goal: Optional[SkillModel] = None,
    n_samples: int = 100,
    n_iter: int = 10,
    alpha: float = 0.75,
    alpha_mean: Optional[float] = None,
    beta: float = 1.0,
    weighting: str = "mean_log_likelihood",
    elite_fraction: Optional[float] = None,
    diag_initial: float = 1.0,
    diag_decay: float = 10 ** -0.5,
    param_scale=None,
    max_rejections: int = 10_000,
    tol: Optional[float] = None,
    patience: int = 2,
    seed: int = 0,
    record_samples: bool = False,
) -> CemResult:
    """Plan one action with the cross-entropy method.

    Parameters
    ----------
    rollout : callable
        ``rollout(X)`` with ``X`` of shape ``(M, d)``; see the module documentation for
        what it returns.
    mean : array-like, shape (d,)
        Mean of the initial Gaussian surrogate.
    cov : array-like, shape (d, d)
        Its covariance (symmetric positive definite).
    mixture : GaussianMixture, optional
        A fitted mixture as the initial surrogate instead of ``mean``/``cov`` (updated by one
        weighted EM pass per iteration).
    skill, goal : SkillModel, optional
        Models that score the features ``rollout`` returns (``goal`` scores the final state
        under the next action).
    n_samples : int
        Accepted samples per iteration ``M``.
    n_iter : int
        Iteration cap.
    alpha : float in (0, 1]
        Step size of the covariance update (and of the mean unless ``alpha_mean``).
    beta : float >= 0
        Weight of the goal term (0: "no goals").
    weighting : {"mean_log_likelihood", "sum_likelihood"}
        Per-step combination: mean of log-likelihoods (prototype) or log of the summed
        likelihoods (the paper's text).
    elite_fraction : float in (0, 1], optional
        Update from the best ``ceil(rho M)`` samples only.
    diag_initial, diag_decay : float
        Diagonal term ``lambda_t = diag_initial * diag_decay**t`` added each iteration,
        times ``param_scale**2`` per parameter.
    param_scale : array-like, shape (d,), optional
        Scale of each parameter (finite) in the diagonal term.
    max_rejections : int
        Rejections allowed over the action before :class:`InfeasibleError`.
    tol, patience : float, int
        Stop when the cost has not improved by more than ``tol`` for ``patience`` iterations.
    seed : int
        Seed of the random streams; the same seed gives the same result.
    record_samples : bool
        Keep every sample in the trace.

    Returns
    -------
    CemResult

    Raises
    ------
    InfeasibleError
        (a ``ValueError``) when the rejection budget runs out.
    ValueError
        For bad settings, shapes, or values returned by ``rollout``. An exception raised
        by ``rollout`` itself propagates unchanged.
    """
    if weighting not in ("mean_log_likelihood", "sum_likelihood"):
        raise ValueError(
            f"weighting must be 'mean_log_likelihood' or 'sum_likelihood', got {weighting!r}"
        )
    if skill is not None and not isinstance(skill, SkillModel):
        raise ValueError("skill must be a skillplan.SkillModel")
    if goal is not None and not isinstance(goal, SkillModel):
        raise ValueError("goal must be a skillplan.SkillModel")
    config = dict(
        n_samples=int(n_samples),
        n_iter=int(n_iter),
        alpha=float(alpha),
        alpha_mean=None if alpha_mean is None else float(alpha_mean),
        beta=float(beta),
        weighting=str(weighting),
        elite_fraction=None if elite_fraction is None else float(elite_fraction),
        diag_initial=float(diag_initial),
        diag_decay=float(diag_decay),
        param_scale=None
        if param_scale is None
        else as_float_array(param_scale, "param_scale", 1).tolist(),
        max_rejections=int(max_rejections),
        tol=None if tol is None else float(tol),
        patience=int(patience),
        seed=int(seed),
        record_samples=bool(record_samples),
    )
    for k, v in config.items():
        if isinstance(v, float) and not np.isfinite(v):
            raise ValueError(f"{k} must be finite, got {v}")
        if isinstance(v, int) and not isinstance(v, bool) and v < 0:
            raise ValueError(f"{k} must be >= 0, got {v}")
    kwargs: Dict[str, Any] = {}
    if mixture is not None:
        if mean is not None or cov is not None:
            raise ValueError("give either mean and cov, or mixture, not both")
        if not isinstance(mixture, GaussianMixture):
            raise ValueError("mixture must be a fitted skillplan.GaussianMixture")
        kwargs["mixture"] = mixture._fitted()
        dim = mixture.n_features_in_
    else:
        if mean is None or cov is None:
            raise ValueError("give the initial surrogate: mean and cov, or mixture")
        m = as_float_array(mean, "mean", 1)
        c = as_float_array(cov, "cov", 2)
        if m.size == 0:
            raise ValueError(f"mean must be a non-empty 1-D array, got shape {m.shape}")
        if c.shape != (m.size, m.size):
            raise ValueError(
                f"cov must have shape ({m.size}, {m.size}) for a mean of length {m.size}, "
                f"got {c.shape}"
            )
        kwargs.update(mean=m, cov=c)
        dim = m.size
    raw = _native.cem_optimize(
        _evaluator(rollout, skill, goal), dim, json.dumps(config), **kwargs
    )
    mix = raw["mixture"]
    return CemResult(
        best=raw["best"],
        best_log_weight=float(raw["best_log_weight"]),
        mean=raw["mean"],
        mean_feasible=raw["mean_rejection"] is None,
        cov=raw["cov"],
        mixture=None if mix is None else GaussianMixture._from_native(mix),
        costs=np.array([t["cost"] for t in raw["trace"]]),
        trace=raw["trace"],
        rejected=dict(raw["rejected"]),
    )
