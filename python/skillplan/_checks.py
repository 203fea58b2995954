"""Argument checks shared by the whole package.

The native module takes C-contiguous float64 arrays of a fixed number of dimensions and
plain non-negative integers; everything a user may pass is converted or refused here, with a
``ValueError`` that names the argument.

Array arguments follow one policy (:func:`as_float_array`, :func:`as_bool_array`), as
scikit-learn's ``check_array`` does for its estimators:

- any array-like of real numbers is taken: a numpy array of an int, uint or float dtype in
  any memory layout (a strided view such as ``a[:, ::2]``, a Fortran-ordered array), a list,
  a tuple, nested sequences, an object with ``__array__``; it becomes a C-contiguous
  float64 array, copied only when it is not one already (an integer beyond 2**53, which
  float64 cannot hold exactly, is refused);
- bools, complex numbers, strings, objects and dates are refused, as are ragged sequences
  (a bool argument, the gripper commands, takes bools only);
- NaN and infinite values are refused;
- a wrong number of dimensions or a wrong size is refused.

Every refusal is a ``ValueError`` naming the argument. The native module itself is
stricter: it takes C-contiguous float64 numpy arrays only and copies nothing, refusing
anything else with a ``ValueError`` naming its argument; these functions make the arrays it
takes.
"""

from __future__ import annotations

import math
import numbers
from typing import Optional, Tuple, Union

import numpy as np

__all__ = ["NotFittedError"]

_U64_MAX = 2**64 - 1
# The largest integer magnitude float64 holds exactly (every integer up to it).
_EXACT_INT = 2**53


class NotFittedError(ValueError, AttributeError):
    """Raised when a model is used before it was fitted.

    Like scikit-learn's ``sklearn.exceptions.NotFittedError`` it subclasses both
    ``ValueError`` and ``AttributeError``, so ``hasattr(model, "means_")`` is ``False`` on an
    unfitted model.
    """


def _describe(kind: str) -> str:
    return {
        "b": "bool",
        "c": "complex",
        "U": "str",
        "S": "bytes",
        "O": "object",
        "M": "datetime",
        "m": "timedelta",
        "V": "structured",
    }.get(kind, kind)


def _ndim_text(ndim: Tuple[int, ...]) -> str:
    return " or ".join(f"{n}-D" for n in ndim)


def _check_ndim(arr: np.ndarray, what: str, ndim: Optional[Tuple[int, ...]]) -> None:
    if ndim is None or arr.ndim in ndim:
        return
    if what == "X" and ndim == (2,):
        hint = (
            "; use X.reshape(-1, 1) for one feature or X.reshape(1, -1) for one sample"
            if arr.ndim == 1
            else ""
        )
        raise ValueError(
            f"X must be a 2-D array of shape (n_samples, n_features), got a "
            f"{arr.ndim}-D array of shape {arr.shape}{hint}"
        )
    raise ValueError(
        f"{what} must be a {_ndim_text(ndim)} array, got a {arr.ndim}-D array of shape "
        f"{arr.shape}"
    )


def _fmt(v: float) -> str:
    # As the Rust core writes them, so that messages read the same from both sides.
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return repr(v)


def check_finite(arr: np.ndarray, what: str) -> None:
    """Refuses the first NaN or infinite entry of a float64 array, naming ``what`` and where
    it is (the core's wording: ``X has a non-finite value (NaN) at row 4, column 1``)."""
    bad = np.flatnonzero(~np.isfinite(arr))
    if not bad.size:
        return
    idx = tuple(int(i) for i in np.unravel_index(int(bad[0]), arr.shape))
    if len(idx) == 1:
        at = f"entry {idx[0]}"
    elif len(idx) == 2:
        at = f"row {idx[0]}, column {idx[1]}"
    else:
        at = f"index {list(idx)}"
    raise ValueError(f"{what} has a non-finite value ({_fmt(float(arr[idx]))}) at {at}")


def as_float_array(
    x, what: str, ndim: Union[int, Tuple[int, ...], None], *, finite: bool = True
) -> np.ndarray:
    """``x`` as a C-contiguous float64 array of ``ndim`` dimensions (an int, a tuple of the
    numbers allowed, or ``None`` when the caller checks the shape), by the policy of the
    module docstring. ``finite=False`` leaves the finiteness to a later check whose message
    names ``what`` in its own words (the native's or the core's)."""
    dims = (ndim,) if isinstance(ndim, int) else None if ndim is None else tuple(ndim)
    if isinstance(x, np.ndarray):
        arr = x
    else:
        try:
            arr = np.asarray(x)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{what} must be convertible to a float64 array: {e}") from e
    if arr.dtype.kind not in "iuf":
        if isinstance(x, np.ndarray):
            raise ValueError(
                f"{what} must be a float array (real numbers, taken as float64), got dtype "
                f"{arr.dtype}"
            )
        raise ValueError(
            f"{what} must be convertible to a float64 array: it holds "
            f"{_describe(arr.dtype.kind)} values, not real numbers"
        )
    _check_ndim(arr, what, dims)
    # Integers float64 cannot hold exactly would be changed silently by the conversion.
    if arr.dtype.kind in "iu" and arr.dtype.itemsize > 4 and arr.size:
        lo, hi = int(arr.min()), int(arr.max())
        if max(hi, -lo) > _EXACT_INT:
            big = hi if hi > -lo else lo
            raise ValueError(
                f"{what} holds the integer {big}, beyond 2**53 in magnitude, which "
                "float64 cannot hold exactly; convert it to float yourself if rounding is meant"
            )
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if finite:
        check_finite(arr, what)
    return arr


def as_bool_array(x, what: str, ndim: int = 1) -> np.ndarray:
    """``x`` as a C-contiguous bool array of ``ndim`` dimensions: a numpy array of dtype bool
    (any layout) or a sequence of bools."""
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be convertible to a bool array: {e}") from e
    if arr.dtype.kind != "b":
        raise ValueError(
            f"{what} must be a bool array, got "
            + (f"dtype {arr.dtype}" if isinstance(x, np.ndarray) else
               f"{_describe(arr.dtype.kind)} values")
        )
    _check_ndim(arr, what, (ndim,))
    return np.ascontiguousarray(arr)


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
