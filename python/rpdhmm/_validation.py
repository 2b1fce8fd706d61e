"""Argument checks shared by the public API.

Every check raises ``ValueError`` (bad value or shape) or ``TypeError`` (not an
array of numbers) whose message names the argument, says what was expected and
what came, in the same form as the compiled kernels::

    rpdhmm.generate: argument 'means': expected shape (F, 6), got (F, 5)
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["as_array", "as_trajectory", "check_positive_int", "fail"]


def fail(function: str, argument: str, expected: str, got: str, exc: type = ValueError):
    """Raise ``exc`` with the library's standard message."""
    raise exc(f"rpdhmm.{function}: argument '{argument}': expected {expected}, got {got}")


def _describe(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"an array of dtype {value.dtype} and shape {value.shape}"
    return f"{type(value).__name__} {value!r}"[:200]


def as_array(
    value: Any,
    function: str,
    argument: str,
    ndim: int | tuple[int, ...] | None = None,
    finite: bool = True,
) -> np.ndarray:
    """``value`` as a C-ordered float64 array; bool, complex, object and string
    input is refused (``TypeError``), as are NaN and inf when ``finite``."""
    if isinstance(value, (str, bytes)):
        fail(function, argument, "an array of real numbers", _describe(value), TypeError)
    try:
        arr = np.asarray(value)
    except Exception as err:  # ragged lists and the like
        fail(function, argument, "an array of real numbers", f"{type(value).__name__} ({err})",
             TypeError)
    if arr.dtype == object or arr.dtype.kind not in "iuf":
        fail(function, argument, "an array of real numbers", _describe(arr), TypeError)
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if ndim is not None:
        dims = (ndim,) if isinstance(ndim, int) else ndim
        if arr.ndim not in dims:
            want = " or ".join(f"{d}-D" for d in dims)
            fail(function, argument, f"a {want} array", f"shape {arr.shape}")
    # A finite sum means every value is finite (NaN and inf propagate); only
    # when it is not (or overflows) is the array searched.
    if finite and arr.size and not math.isfinite(arr.sum()) and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        fail(function, argument, "finite values",
             f"{arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}")
    return arr


def as_trajectory(
    value: Any, function: str, argument: str = "x", m: int | None = None, min_frames: int = 1
) -> np.ndarray:
    """A (T, m) float64 trajectory with T >= ``min_frames`` (and the given m)."""
    x = as_array(value, function, argument, ndim=2)
    if m is not None and x.shape[1] != m:
        fail(function, argument, f"a (T, {m}) trajectory", f"shape {x.shape}")
    if x.shape[1] < 1:
        fail(function, argument, "a (T, m) trajectory with m >= 1", f"shape {x.shape}")
    if x.shape[0] < min_frames:
        fail(function, argument, f"at least {min_frames} frames", f"{x.shape[0]} (shape {x.shape})")
    return x


def check_positive_int(value: Any, function: str, argument: str, minimum: int = 1) -> int:
    """``value`` as an int >= ``minimum`` (bools and floats are refused)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        fail(function, argument, f"an integer >= {minimum}", _describe(value), TypeError)
    if value < minimum:
        fail(function, argument, f"an integer >= {minimum}", str(value))
    return int(value)
