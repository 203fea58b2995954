"""Full-covariance Gaussian mixture in scikit-learn's vocabulary, fitted by the Rust core."""

from __future__ import annotations

import os
from typing import Any, Optional, Tuple

import numpy as np

from . import _native
from ._checks import (
    NotFittedError,
    as_float_array,
    check_int,
    check_nonneg_float,
    check_seed,
    readonly,
)

__all__ = ["GaussianMixture"]

_INIT_PARAMS = ("k-means++", "kmeans")
_PARAM_NAMES = (
    "n_components",
    "tol",
    "reg_covar",
    "max_iter",
    "n_init",
    "random_state",
    "init_params",
)


def _query_rows(X) -> np.ndarray:
    """``X`` for a query of a fitted model. Its finiteness is left to the native call, which
    refuses a NaN or infinity in the same words as :func:`as_float_array` in a fraction of
    numpy's pass (numpy's check was a tenth of scoring a large batch)."""
    return as_float_array(X, "X", 2, finite=False)


class GaussianMixture:
    """Full-covariance Gaussian mixture fitted by expectation-maximisation.

    ``p(x) = sum_c weights_[c] * N(x; means_[c], covariances_[c])``.

    The names follow :class:`sklearn.mixture.GaussianMixture` with
    ``covariance_type="full"``; the EM loop follows scikit-learn's step for step, so that
    started from the same responsibilities both give the same per-iteration lower bounds.
    The work is done in Rust (f64, log-space E-step with Cholesky factors, parallel over
    samples with results that do not depend on the thread count) with the GIL released.

    Parameters
    ----------
    n_components : int, default=1
        Number of mixture components ``k``.
    tol : float, default=1e-3
        EM stops when the lower bound (mean log-likelihood) changes by less than ``tol``.
    reg_covar : float, default=1e-6
        Added to the diagonal of every covariance in every M-step, so that degenerate data
        (duplicate points, constant features, fewer points than dimensions) still gives
        positive definite covariances.
    max_iter : int, default=100
        Iteration cap per restart (at least 1).
    n_init : int, default=1
        Number of k-means++ restarts; the one with the highest final lower bound is kept.
        Ignored when ``fit`` is given ``resp_init``.
    random_state : int or None, default=None
        Seed of the k-means++ initialisation and of :meth:`sample`. ``None`` means seed 0,
        so that an unseeded fit is still reproducible; an int must be in ``[0, 2**64)``.
        numpy ``RandomState``/``Generator`` objects are not accepted.
    init_params : {"k-means++", "kmeans"}, default="kmeans"
        How each restart starts. Both seed ``k`` centres by greedy k-means++ (``2 + ln k``
        candidates per centre, as scikit-learn). ``"k-means++"`` then assigns every sample
        wholly to its nearest seed; ``"kmeans"`` (scikit-learn's default) first refines the
        seeds by Lloyd's k-means iterations, which costs a little more and is robust to seeds
        that split a cluster. (scikit-learn's ``"k-means++"`` instead starts each component
        from its seed point alone, so iteration counts differ from ours.)

    Attributes
    ----------
    weights_ : ndarray, shape (n_components,)
    means_ : ndarray, shape (n_components, n_features)
    covariances_ : ndarray, shape (n_components, n_features, n_features)
    precisions_cholesky_ : ndarray, shape (n_components, n_features, n_features)
        Upper-triangular ``U`` with ``inv(covariances_[c]) = U @ U.T`` (scikit-learn's
        convention).
    n_iter_ : int
        EM iterations of the kept restart.
    converged_ : bool
        Whether the kept restart met ``tol`` within ``max_iter``.
    lower_bound_ : float
        Lower bound (mean log-likelihood) of the last iteration.
    lower_bounds_ : list of float
        Lower bound of every iteration of the kept restart.
    n_features_in_ : int
        Number of features seen during ``fit``.
    n_reseeded_ : int
        Components re-seeded during the fit after losing all mass (not in scikit-learn).

    The fitted attributes are read-only arrays: the fitted model is immutable.
    Using a fitted attribute or method before ``fit`` raises :class:`NotFittedError`.

    Examples
    --------
    >>> import numpy as np
    >>> from skillplan import GaussianMixture
    >>> rng = np.random.default_rng(0)
    >>> X = np.vstack([rng.normal(-5, 1, (100, 2)), rng.normal(5, 1, (100, 2))])
    >>> gm = GaussianMixture(2, random_state=0).fit(X)
    >>> np.sort(gm.means_[:, 0]).round(0)
    array([-5.,  5.])
    """

    def __init__(
        self,
        n_components: int = 1,
        *,
        tol: float = 1e-3,
        reg_covar: float = 1e-6,
        max_iter: int = 100,
        n_init: int = 1,
        random_state: Optional[int] = None,
        init_params: str = "kmeans",
    ) -> None:
        self.n_components = n_components
        self.tol = tol
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.n_init = n_init
        self.random_state = random_state
        self.init_params = init_params
        self._native: Optional[_native.NativeGaussianMixture] = None
        self._cache: dict = {}

    # ------------------------------------------------------------------ parameters
    def get_params(self, deep: bool = True) -> dict:
        """The constructor parameters, as a dict (scikit-learn's estimator protocol)."""
        return {name: getattr(self, name) for name in _PARAM_NAMES}

    def set_params(self, **params: Any) -> "GaussianMixture":
        """Sets constructor parameters; they take effect at the next ``fit``."""
        for name, value in params.items():
            if name not in _PARAM_NAMES:
                raise ValueError(
                    f"invalid parameter {name!r} for GaussianMixture; valid: {', '.join(_PARAM_NAMES)}"
                )
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        defaults = GaussianMixture().get_params()
        args = [
            f"{k}={v!r}"
            for k, v in self.get_params().items()
            if k == "n_components" or v != defaults[k]
        ]
        return f"GaussianMixture({', '.join(args)})"

    def _checked_params(self) -> dict:
        if not isinstance(self.init_params, str) or self.init_params not in _INIT_PARAMS:
            raise ValueError(
                f"init_params must be one of {', '.join(map(repr, _INIT_PARAMS))}, "
                f"got {self.init_params!r}"
            )
        return dict(
            n_components=check_int(self.n_components, "n_components", 1),
            tol=check_nonneg_float(self.tol, "tol"),
            reg_covar=check_nonneg_float(self.reg_covar, "reg_covar"),
            max_iter=check_int(self.max_iter, "max_iter", 1),
            n_init=check_int(self.n_init, "n_init", 1),
            seed=check_seed(self.random_state),
            init=self.init_params,
        )

    # ------------------------------------------------------------------ fitting
    def fit(self, X, y=None, sample_weight=None, *, resp_init=None) -> "GaussianMixture":
        """Estimates the parameters by EM.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)
            Training data, one sample per row; finite values only.
        y : ignored
            For scikit-learn's API.
        sample_weight : array-like, shape (n_samples,), optional
            Non-negative weight of each sample (weight 2 is the same as the sample appearing
            twice). Not in scikit-learn.
        resp_init : array-like, shape (n_samples, n_components), optional
            Initial responsibilities (rows of non-negative numbers summing to one). EM then
            starts with an M-step from them instead of k-means++ seeding, and ``n_init`` is
            ignored.

        Returns
        -------
        self : GaussianMixture
        """
        p = self._checked_params()
        X = as_float_array(X, "X", 2)
        # The core checks the weights' values, naming sample_weight.
        sw = (
            None
            if sample_weight is None
            else as_float_array(sample_weight, "sample_weight", 1, finite=False)
        )
        resp = None
        if resp_init is not None:
            resp = _check_resp(resp_init, X.shape[0], p["n_components"])
        native = _native.NativeGaussianMixture.fit(
            X,
            p["n_components"],
            max_iter=p["max_iter"],
            tol=p["tol"],
            reg_covar=p["reg_covar"],
            n_init=p["n_init"],
            seed=p["seed"],
            init=p["init"],
            sample_weight=sw,
            resp_init=resp,
        )
        self._set_native(native)
        return self

    def fit_predict(self, X, y=None, sample_weight=None, *, resp_init=None) -> np.ndarray:
        """Fits (as :meth:`fit`) and returns the most probable component of each sample.

        Returns
        -------
        labels : ndarray of int64, shape (n_samples,)
        """
        self.fit(X, y, sample_weight, resp_init=resp_init)
        return self.predict(X)

    def _set_native(self, native: "_native.NativeGaussianMixture") -> None:
        self._native = native
        self._cache = {}

    @classmethod
    def _from_native(cls, native: "_native.NativeGaussianMixture") -> "GaussianMixture":
        gm = cls(native.n_components)
        gm._set_native(native)
        return gm

    @classmethod
    def from_parameters(cls, weights, means, covariances) -> "GaussianMixture":
        """A fitted mixture from given parameters.

        Parameters
        ----------
        weights : array-like, shape (n_components,)
            Non-negative, summing to one (within 1e-9).
        means : array-like, shape (n_components, n_features)
        covariances : array-like, shape (n_components, n_features, n_features)
            Symmetric positive definite.

        Returns
        -------
        GaussianMixture
            ``n_iter_`` is 0 and ``lower_bounds_`` is empty.
        """
        # The native checks the values and sizes, naming the argument (and the component).
        native = _native.NativeGaussianMixture(
            as_float_array(weights, "weights", 1, finite=False),
            as_float_array(means, "means", 2, finite=False),
            as_float_array(covariances, "covariances", 3, finite=False),
        )
        return cls._from_native(native)

    def __sklearn_is_fitted__(self) -> bool:
        return self._native is not None

    def _fitted(self) -> "_native.NativeGaussianMixture":
        if self._native is None:
            raise NotFittedError(
                "This GaussianMixture instance is not fitted yet. Call 'fit' with "
                "appropriate arguments before using this estimator."
            )
        return self._native

    def _cached(self, name: str, make):
        native = self._fitted()
        if name not in self._cache:
            self._cache[name] = make(native)
        return self._cache[name]

    # ------------------------------------------------------------------ fitted attributes
    @property
    def weights_(self) -> np.ndarray:
        return self._cached("weights", lambda n: readonly(n.weights))

    @property
    def means_(self) -> np.ndarray:
        return self._cached("means", lambda n: readonly(n.means))

    @property
    def covariances_(self) -> np.ndarray:
        return self._cached("covariances", lambda n: readonly(n.covariances))

    @property
    def precisions_cholesky_(self) -> np.ndarray:
        def make(n):
            chol = np.linalg.cholesky(n.covariances)
            return readonly(np.ascontiguousarray(np.swapaxes(np.linalg.inv(chol), 1, 2)))

        return self._cached("precisions_cholesky", make)

    @property
    def n_iter_(self) -> int:
        return self._fitted().n_iter

    @property
    def converged_(self) -> bool:
        return self._fitted().converged

    @property
    def lower_bound_(self) -> float:
        return self._fitted().lower_bound

    @property
    def lower_bounds_(self) -> list:
        return list(self._fitted().lower_bounds)

    @property
    def n_features_in_(self) -> int:
        return self._fitted().n_features

    @property
    def n_reseeded_(self) -> int:
        return self._fitted().reseeded

    # ------------------------------------------------------------------ inference
    def score_samples(self, X) -> np.ndarray:
        """Log-density of each sample.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        log_prob : ndarray, shape (n_samples,)
            ``log p(x_i)``.
        """
        native = self._fitted()
        return native.score_samples(_query_rows(X))

    def score(self, X, y=None) -> float:
        """Mean log-density of the samples.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        float
        """
        native = self._fitted()
        return native.score(_query_rows(X))

    def predict_proba(self, X) -> np.ndarray:
        """Posterior probability of each component for each sample.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        resp : ndarray, shape (n_samples, n_components)
            Rows sum to one.
        """
        native = self._fitted()
        return native.predict_proba(_query_rows(X))

    def predict(self, X) -> np.ndarray:
        """Most probable component of each sample.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        labels : ndarray of int64, shape (n_samples,)
        """
        native = self._fitted()
        return native.predict(_query_rows(X))

    def sample(self, n_samples: int = 1) -> Tuple[np.ndarray, np.ndarray]:
        """Draws samples from the fitted mixture.

        The draws come from the stream named by ``random_state`` (``None`` is 0): like
        scikit-learn with an int ``random_state``, repeated calls give the same draws.

        Parameters
        ----------
        n_samples : int, default=1

        Returns
        -------
        X : ndarray, shape (n_samples, n_features)
        labels : ndarray of int64, shape (n_samples,)
            The component each sample was drawn from.
        """
        native = self._fitted()
        n = check_int(n_samples, "n_samples", 1)
        return native.sample(n, check_seed(self.random_state))

    def _n_parameters(self) -> int:
        """Number of free parameters: ``k d + k d (d + 1) / 2 + k - 1``."""
        return self._fitted().n_parameters

    def bic(self, X) -> float:
        """Bayesian information criterion on ``X`` (lower is better).

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        float
            ``-2 sum_i log p(x_i) + n_parameters * ln(n_samples)``.
        """
        native = self._fitted()
        return native.bic(_query_rows(X))

    def aic(self, X) -> float:
        """Akaike information criterion on ``X`` (lower is better).

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        float
            ``-2 sum_i log p(x_i) + 2 n_parameters``.
        """
        X = as_float_array(X, "X", 2)
        return -2.0 * self.score(X) * X.shape[0] + 2.0 * self._n_parameters()

    # ------------------------------------------------------------------ persistence
    def to_json(self) -> str:
        """The core's JSON document of the fitted model.

        ``{"weights": [...], "means": [[...]], "covariances": [[[...]]], "fit": {...}}``;
        floats are written so that they read back bit-identically.
        """
        return self._fitted().to_json()

    @classmethod
    def from_json(cls, s: str, *, path: Optional[str] = None) -> "GaussianMixture":
        """A fitted model from :meth:`to_json`'s document.

        Raises ``ValueError`` naming the line and column of a malformed document (and
        ``path``, if given) or the parameter that is invalid.
        """
        return cls._from_native(_native.NativeGaussianMixture.from_json(s, path))

    def save(self, path) -> None:
        """Writes :meth:`to_json` to ``path`` (UTF-8)."""
        text = self.to_json()
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)

    @classmethod
    def load(cls, path) -> "GaussianMixture":
        """Reads a model written by :meth:`save`.

        Raises ``FileNotFoundError``/``OSError`` when the file cannot be read and
        ``ValueError`` (naming the file, line and column) when it is not a valid model.
        """
        with open(path, encoding="utf-8") as f:
            text = f.read()
        return cls.from_json(text, path=os.fspath(path))

    def __getstate__(self) -> dict:
        state = self.get_params()
        state["model"] = None if self._native is None else self._native.to_json()
        return state

    def __setstate__(self, state: dict) -> None:
        model = state.pop("model", None)
        self.__init__(**state)
        if model is not None:
            self._set_native(_native.NativeGaussianMixture.from_json(model))


def _check_resp(resp_init, n_samples: int, n_components: int) -> np.ndarray:
    resp = as_float_array(resp_init, "resp_init", 2)
    if resp.shape != (n_samples, n_components):
        raise ValueError(
            f"resp_init has shape {resp.shape}; expected (n_samples, n_components) = "
            f"({n_samples}, {n_components})"
        )
    # Non-finite or negative entries are reported by the core, with their position.
    if np.all(np.isfinite(resp)) and np.all(resp >= 0):
        sums = resp.sum(axis=1)
        bad = np.flatnonzero(np.abs(sums - 1.0) > 1e-6)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"resp_init rows must sum to 1; row {i} sums to {float(sums[i])} "
                f"({bad.size} rows are off)"
            )
    return resp
