"""Argument checks shared by the estimators.

The native module takes C-contiguous float64 arrays of a fixed number of dimensions and
plain non-negative integers; everything a user may pass is converted or refused here, with a
``ValueError`` that names the argument.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["NotFittedError"]

_U64_MAX = 2**64 - 1


class NotFittedError(ValueError, AttributeError):
    """Raised when a model is used before it was fitted.

    Like scikit-learn's ``sklearn.exceptions.NotFittedError`` it subclasses both
    ``ValueError`` and ``AttributeError``, so ``hasattr(model, "means_")`` is ``False`` on an
    unfitted model.
    """


def as_float_array(x, what: str, ndim: int) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of exactly ``ndim`` dimensions."""
    try:
        arr = np.asarray(x, dtype=np.float64, order="C")
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be convertible to a float64 array: {e}") from e
    if arr.ndim != ndim:
        if ndim == 2:
            hint = (
                "; use X.reshape(-1, 1) for one feature or X.reshape(1, -1) for one sample"
                if arr.ndim == 1
                else ""
            )
            raise ValueError(
                f"{what} must be a 2-D array of shape (n_samples, n_features), got a "
                f"{arr.ndim}-D array of shape {arr.shape}{hint}"
            )
        raise ValueError(
            f"{what} must be a {ndim}-D array, got a {arr.ndim}-D array of shape {arr.shape}"
        )
    return arr


def check_int(value, what: str, minimum: int) -> int:
    """``value`` as a Python int ``>= minimum`` (bool refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{what} must be an int >= {minimum}, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{what} must be an int >= {minimum}, got {value}")
    return value


def check_nonneg_float(value, what: str) -> float:
    """``value`` as a finite float ``>= 0``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{what} must be a finite float >= 0, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{what} must be a finite float >= 0, got {value}")
    return value


def check_flag(value, what: str) -> bool:
    """``value`` as a bool (``True``/``False`` or a numpy bool, not 0/1 or a string)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{what} must be True or False, got {value!r}")
    return bool(value)


def check_seed(random_state) -> int:
    """The stream seed of ``random_state``: ``None`` is seed 0, else an int in [0, 2**64)."""
    if random_state is None:
        return 0
    if isinstance(random_state, bool) or not isinstance(random_state, numbers.Integral):
        raise ValueError(
            "random_state must be None or an int seed in [0, 2**64); "
            f"got {type(random_state).__name__} (numpy RandomState/Generator objects are "
            "not supported: every draw comes from a counter-based stream named by the seed)"
        )
    seed = int(random_state)
    if not 0 <= seed <= _U64_MAX:
        raise ValueError(f"random_state must be in [0, 2**64), got {seed}")
    return seed


def readonly(a: np.ndarray) -> np.ndarray:
    """``a`` marked read-only (fitted attributes are views of an immutable model)."""
    a.flags.writeable = False
    return a
