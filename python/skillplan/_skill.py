"""Skill models (standardiser + Gaussian mixture per action) and a versioned library of them."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from . import _native
from ._checks import as_float_array, check_int, check_nonneg_float, check_seed, readonly
from ._gmm import GaussianMixture

__all__ = ["SkillLibrary", "SkillModel", "Standardizer"]

#: The candidate numbers of components of ``SkillModel.fit(..., n_components="bic")``.
BIC_COMPONENTS = (1, 2, 3)


@dataclass(frozen=True)
class Standardizer:
    """Per-feature affine standardisation ``z = (x - mean) / scale``.

    Attributes
    ----------
    mean : ndarray, shape (n_features,)
        Per-feature mean of the training data (float64, finite: checked when made).
    scale : ndarray, shape (n_features,)
        Per-feature population standard deviation, or 1 for a feature that is constant in
        the training data.
    """

    mean: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        # Checked when made (float64, finite, one value per feature); whether the scales are
        # positive is the core's to say when a model is assembled from them.
        mean = as_float_array(self.mean, "mean", 1)
        scale = as_float_array(self.scale, "scale", 1)
        if mean.shape != scale.shape:
            raise ValueError(
                f"mean and scale must have one entry per feature: mean has {mean.size}, "
                f"scale has {scale.size}"
            )
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "scale", scale)

    def transform(self, X) -> np.ndarray:
        """Standardises ``X``.

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        Z : ndarray, shape (n_samples, n_features)
        """
        X = as_float_array(X, "X", 2)
        if X.shape[1] != self.mean.size:
            raise ValueError(
                f"X has {X.shape[1]} features, the standardizer {self.mean.size}"
            )
        return (X - self.mean) / self.scale


def _check_init(init_params) -> str:
    if init_params not in ("kmeans", "k-means++"):
        raise ValueError(f"init_params must be one of 'k-means++', 'kmeans', got {init_params!r}")
    return init_params


def _names(feature_names) -> list:
    if isinstance(feature_names, str):
        raise ValueError("feature_names must be a sequence of str, not a single str")
    names = list(feature_names)
    bad = [n for n in names if not isinstance(n, str)]
    if bad:
        raise ValueError(f"feature_names must all be str; got {bad[0]!r}")
    return names


class SkillModel:
    """The expert model of one action: ``p_D(x | A)``.

    An action name, the names of its features, a :class:`Standardizer` learned from the
    demonstrations and a :class:`GaussianMixture` over the standardised features
    ``z = (x - mean) / scale``. Log-densities are those of ``z`` (the Jacobian of the
    scaling is a constant per model, so it changes no planner weight).

    Build with :meth:`fit`, or :meth:`from_parts`; models are immutable.
    """

    __slots__ = ("_native",)

    def __init__(self, native: "_native.NativeSkillModel") -> None:
        if not isinstance(native, _native.NativeSkillModel):
            raise TypeError("use SkillModel.fit(...) or SkillModel.from_parts(...)")
        self._native = native

    @classmethod
    def fit(
        cls,
        action: str,
        feature_names: Sequence[str],
        X,
        n_components: Union[int, str] = 3,
        *,
        random_state: Optional[int] = None,
        reg_covar: float = 1e-6,
        tol: float = 1e-3,
        max_iter: int = 100,
        n_init: int = 1,
        init_params: str = "kmeans",
    ) -> "SkillModel":
        """Learns a skill from demonstration features.

        Parameters
        ----------
        action : str
            The action's name.
        feature_names : sequence of str, length n_features
            Names of the columns of ``X``.
        X : array-like, shape (n_samples, n_features)
            One row per demonstration step.
        n_components : int or "bic", default=3
            Number of mixture components, or ``"bic"`` to fit each ``k`` in 1, 2, 3 (capped
            at ``n_samples``) and keep the one with the lowest BIC on the standardised data.
        random_state : int or None, default=None
            Seed of the k-means++ initialisation (``None`` means 0).
        reg_covar, tol, max_iter, n_init
            As in :class:`GaussianMixture`.
        init_params : {"kmeans", "k-means++"}, default="kmeans"
            As in :class:`GaussianMixture`; the default is the Rust core's (and
            scikit-learn's), so a skill learned here equals one learned by the ``skillplan``
            command from the same data and seed.

        Returns
        -------
        SkillModel
        """
        if not isinstance(action, str):
            raise ValueError(f"action must be a str, got {action!r}")
        names = _names(feature_names)
        X = as_float_array(X, "X", 2)
        if X.shape[1] != len(names):
            raise ValueError(
                f"X: feature names against feature columns: expected {X.shape[1]}, got "
                f"{len(names)}"
            )
        kw = dict(
            max_iter=check_int(max_iter, "max_iter", 1),
            tol=check_nonneg_float(tol, "tol"),
            reg_covar=check_nonneg_float(reg_covar, "reg_covar"),
            n_init=check_int(n_init, "n_init", 1),
            seed=check_seed(random_state),
            init=_check_init(init_params),
        )
        if isinstance(n_components, str):
            if n_components != "bic":
                raise ValueError(f'n_components must be an int >= 1 or "bic", got {n_components!r}')
            native = _native.NativeSkillModel.fit_by_bic(
                action, names, X, list(BIC_COMPONENTS), **kw
            )
        else:
            k = check_int(n_components, "n_components", 1)
            native = _native.NativeSkillModel.fit(action, names, X, k, **kw)
        return cls(native)

    @classmethod
    def from_parts(
        cls,
        action: str,
        feature_names: Sequence[str],
        standardizer: Standardizer,
        gmm: GaussianMixture,
    ) -> "SkillModel":
        """Assembles a skill; the parts must agree on the number of features."""
        native = _native.NativeSkillModel(
            action,
            _names(feature_names),
            as_float_array(standardizer.mean, "standardizer.mean", 1),
            as_float_array(standardizer.scale, "standardizer.scale", 1),
            gmm._fitted(),
        )
        return cls(native)

    @property
    def action(self) -> str:
        """The action's name."""
        return self._native.action

    @property
    def feature_names(self) -> list:
        """Feature names, in column order."""
        return self._native.feature_names

    @property
    def n_features_in_(self) -> int:
        """Number of features."""
        return self._native.n_features

    @property
    def standardizer(self) -> Standardizer:
        """The standardiser (read-only ``mean`` and ``scale``, shape (n_features,))."""
        return Standardizer(readonly(self._native.mean), readonly(self._native.scale))

    @property
    def gmm(self) -> GaussianMixture:
        """The mixture over standardised features (a fitted :class:`GaussianMixture`)."""
        return GaussianMixture._from_native(self._native.gmm)

    def log_pdf(self, x) -> float:
        """Log-density of one feature vector in raw units.

        Parameters
        ----------
        x : array-like, shape (n_features,)

        Returns
        -------
        float
            ``log p(z)`` with ``z = (x - mean) / scale``.
        """
        return self._native.log_pdf(as_float_array(x, "x", 1))

    def score_samples(self, X) -> np.ndarray:
        """Log-density of each row of ``X`` (raw units).

        Parameters
        ----------
        X : array-like, shape (n_samples, n_features)

        Returns
        -------
        ndarray, shape (n_samples,)
        """
        return self._native.score_samples(as_float_array(X, "X", 2))

    def to_json(self) -> str:
        """The core's JSON document of this skill."""
        return self._native.to_json()

    @classmethod
    def from_json(cls, s: str) -> "SkillModel":
        """A skill from :meth:`to_json`'s document."""
        return cls(_native.NativeSkillModel.from_json(s))

    def __getstate__(self):
        return self.to_json()

    def __setstate__(self, state) -> None:
        self._native = _native.NativeSkillModel.from_json(state)

    def __repr__(self) -> str:
        return (
            f"SkillModel(action={self.action!r}, feature_names={self.feature_names!r}, "
            f"n_components={self._native.gmm.n_components})"
        )


class SkillLibrary(Mapping):
    """A named set of skill models: a read-mostly mapping from action name to
    :class:`SkillModel`, in insertion order.

    Saved as one versioned JSON document
    ``{"format": "skillplan.skill-library", "version": 1, "skills": [...]}``.

    Parameters
    ----------
    models : iterable of SkillModel, optional
        Added in order with :meth:`add`.
    """

    #: The document version this build reads and writes.
    VERSION = _native.LIBRARY_VERSION

    def __init__(self, models: Iterable[SkillModel] = ()) -> None:
        self._native = _native.NativeSkillLibrary()
        for m in models:
            self.add(m)

    @classmethod
    def _wrap(cls, native: "_native.NativeSkillLibrary") -> "SkillLibrary":
        lib = cls.__new__(cls)
        lib._native = native
        return lib

    def add(self, model: SkillModel) -> None:
        """Adds ``model``; ``ValueError`` if its action is already in the library."""
        if not isinstance(model, SkillModel):
            raise TypeError(f"expected a SkillModel, got {type(model).__name__}")
        self._native.insert(model._native)

    def __getitem__(self, action: str) -> SkillModel:
        if not isinstance(action, str) or not self._native.contains(action):
            raise KeyError(f"skill {action!r} not found; available: {', '.join(self) or 'none'}")
        return SkillModel(self._native.get(action))

    def __contains__(self, action: object) -> bool:
        return isinstance(action, str) and self._native.contains(action)

    def __iter__(self) -> Iterator[str]:
        return iter(self._native.actions())

    def __len__(self) -> int:
        return len(self._native)

    def to_json(self) -> str:
        """The versioned JSON document."""
        return self._native.to_json()

    @classmethod
    def from_json(cls, s: str) -> "SkillLibrary":
        """A library from :meth:`to_json`'s document.

        Raises ``ValueError`` naming the line and column of malformed JSON, or saying what is
        wrong with the format tag, the version or a skill.
        """
        return cls._wrap(_native.NativeSkillLibrary.from_json(s))

    def save(self, path) -> None:
        """Writes the document to ``path``; ``OSError`` if it cannot be written."""
        self._native.save(os.fspath(path))

    @classmethod
    def load(cls, path) -> "SkillLibrary":
        """Reads a library from ``path``.

        Raises ``FileNotFoundError``/``OSError`` when the file cannot be read and
        ``ValueError`` (naming the file, and the line for malformed JSON) when it is not a
        library this build reads (another format tag or version, or an invalid skill).
        """
        return cls._wrap(_native.NativeSkillLibrary.load(os.fspath(path)))

    def __getstate__(self):
        return self.to_json()

    def __setstate__(self, state) -> None:
        self._native = _native.NativeSkillLibrary.from_json(state)

    def __repr__(self) -> str:
        return f"SkillLibrary({list(self)!r})"
