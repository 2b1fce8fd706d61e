"""Argument checks of the robot package, built on :mod:`rpdhmm._validation`.

An argument error reads as everywhere in the library::

    rpdhmm.robot.solve_ik: argument 'position': expected shape (3,), got shape (2,)

``where`` is the function (``"robot.solve_ik"``) or, for the fields of a file,
an :class:`InFile`; a field error then reads ``<file>: field '<key>':
expected ..., got ...`` and is always a ``ValueError``. The robot's own checks
(rotation matrices, joint limit vectors, counts) live here too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Union

import numpy as np

from .._validation import _describe, as_array, fail

__all__ = [
    "InFile",
    "count",
    "describe",
    "finite",
    "float_array",
    "limits",
    "nonnegative",
    "orientations",
    "points",
    "positive",
    "reject",
    "rotation",
    "vector",
]

describe = _describe


class InFile:
    """Checks of the fields of a file (``path``): errors name the file and field."""

    __slots__ = ("path",)

    def __init__(self, path: str) -> None:
        self.path = str(path)


Where = Union[str, InFile]


def reject(where: Where, argument: str | None, expected: str, got: str,
           exc: type = ValueError):
    """Raise the error for ``argument`` of ``where`` (see the module docstring)."""
    if isinstance(where, InFile):
        field = f"field '{argument}': " if argument else ""
        raise ValueError(f"{where.path}: {field}expected {expected}, got {got}")
    fail(where, argument, expected, got, exc)


def _object_numbers(value: Any) -> np.ndarray | None:
    """``value`` as float64 when numpy holds it as an object array of Python
    ints and floats only (integers beyond the int64 range); None when it holds
    anything else. OverflowError for an integer beyond the float range."""
    try:
        arr = np.asarray(value)
    except Exception:  # ragged lists and the like
        return None
    if arr.dtype != object or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in arr.flat
    ):
        return None
    return np.asarray(arr, dtype=float)


def float_array(value: Any, where: Where, argument: str) -> np.ndarray:
    """``value`` as a float64 array (:func:`rpdhmm._validation.as_array`; NaN
    and inf are left to :func:`finite`). Integers beyond the int64 range are
    numbers too; beyond the float range they are a ``ValueError``."""
    try:
        arr = as_array(value, where if isinstance(where, str) else "robot", argument,
                       finite=False)
    except TypeError:
        try:
            numbers = _object_numbers(value)
        except OverflowError:
            reject(where, argument, "finite values", "an integer beyond the float range")
        if numbers is not None:
            return numbers
        if isinstance(where, str):
            raise
        reject(where, argument, "an array of real numbers", describe(value))
        raise  # not reached: reject raises
    # as_array gives a number as shape (1,); its shape is () (limits take one
    # number for every joint, and a shape error says what came)
    return arr.reshape(()) if arr.shape == (1,) and np.ndim(value) == 0 else arr


def finite(arr: np.ndarray, where: Where, argument: str | None) -> None:
    """Refuse NaN and inf, naming the first one's index."""
    if not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        reject(where, argument, "finite values",
               f"{arr[tuple(bad)]} at index {tuple(int(i) for i in bad)}")


def vector(value: Any, where: Where, argument: str, size: int) -> np.ndarray:
    """A finite float vector of shape ``(size,)``."""
    arr = float_array(value, where, argument)
    if arr.shape != (size,):
        reject(where, argument, f"shape ({size},)", f"shape {arr.shape}")
    finite(arr, where, argument)
    return arr


def points(value: Any, where: Where, argument: str, dims: Sequence[int]) -> np.ndarray:
    """Finite points of shape (T, d), d in ``dims``, T >= 1."""
    arr = float_array(value, where, argument)
    if arr.ndim != 2 or arr.shape[1] not in dims or arr.shape[0] < 1:
        want = " or ".join(f"(T, {d})" for d in dims)
        reject(where, argument, f"shape {want} with T >= 1", f"shape {arr.shape}")
    finite(arr, where, argument)
    return arr


def rotation(value: Any, where: Where, argument: str) -> np.ndarray:
    """A 3x3 rotation matrix (R^T R = I within 1e-6, det +1), re-orthonormalised."""
    arr = float_array(value, where, argument)
    if arr.shape != (3, 3):
        reject(where, argument, "a 3x3 rotation matrix", f"shape {arr.shape}")
    finite(arr, where, argument)
    err = np.abs(arr.T @ arr - np.eye(3)).max()
    if err > 1e-6 or np.linalg.det(arr) < 0:
        reject(where, argument, "a rotation matrix (R^T R = I within 1e-6, det +1)",
               f"|R^T R - I|max = {err:.3g}, det = {np.linalg.det(arr):.6g}")
    # re-orthonormalise so that tolerances below 1e-6 rad stay meaningful
    u, _, vt = np.linalg.svd(arr)
    return u @ vt


def _number(value: Any, where: Where, argument: str, expected: str, what: str) -> float:
    """``value`` as a finite float; ``what`` is the type refused, ``expected``
    the value refused (TypeError / ValueError)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        reject(where, argument, what, describe(value), TypeError)
    try:
        v = float(value)
    except OverflowError:
        reject(where, argument, expected, "an integer beyond the float range")
    if not np.isfinite(v):
        reject(where, argument, expected, repr(value))
    return v


def positive(value: Any, where: Where, argument: str, *, integer: bool = False) -> float:
    """A positive finite number (a whole one with ``integer``)."""
    expected = "a positive finite number"
    if _number(value, where, argument, expected, "a positive number") <= 0:
        reject(where, argument, expected, repr(value))
    if integer and int(value) != value:
        reject(where, argument, "a positive integer", repr(value), TypeError)
    return float(value)


def nonnegative(value: Any, where: Where, argument: str) -> float:
    """A finite number >= 0."""
    expected = "a finite number >= 0"
    if _number(value, where, argument, expected, "a number >= 0") < 0:
        reject(where, argument, expected, repr(value))
    return float(value)


def count(value: Any, where: Where, argument: str) -> int:
    """An integer >= 0 (bools and floats are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        reject(where, argument, "an integer >= 0", repr(value))
    return int(value)


def limits(value: Any, where: Where, argument: str, nq: int) -> np.ndarray:
    """Positive per-joint limits: one number for every joint or ``nq`` of them."""
    arr = float_array(value, where, argument)
    if arr.ndim == 0:
        arr = np.full(nq, float(arr))
    if arr.shape != (nq,):
        reject(where, argument, f"a number or shape ({nq},)", f"shape {arr.shape}")
    finite(arr, where, argument)
    if np.any(arr <= 0):
        reject(where, argument, "positive values", str(arr.tolist()))
    return arr


def orientations(value: Any, where: str, argument: str, t_len: int) -> np.ndarray:
    """A 3x3 rotation (returned as by :func:`rotation`) or one orientation per
    waypoint: (T, 4) unit quaternions (w, x, y, z) or (T, 3, 3) rotation
    matrices, ``T == t_len``, returned as (T, 3, 3) re-orthonormalised
    rotations. A quaternion and the matrix :func:`rpdhmm.orientation.to_matrix`
    makes of it give the same bits; so do ``q`` and ``-q``."""
    from .. import orientation as quat

    arr = float_array(value, where, argument)
    if arr.shape == (3, 3):
        return rotation(value, where, argument)
    if not (arr.ndim == 2 and arr.shape[1] == 4) and not (arr.ndim == 3
                                                          and arr.shape[1:] == (3, 3)):
        reject(where, argument, "a 3x3 rotation, (T, 4) unit quaternions (w, x, y, z) or "
               "(T, 3, 3) rotation matrices", f"shape {arr.shape}")
    if arr.shape[0] != t_len:
        reject(where, argument, f"one orientation per waypoint ({t_len})",
               f"{arr.shape[0]} (shape {arr.shape})")
    finite(arr, where, argument)
    if arr.ndim == 2:
        arr = quat.to_matrix(quat.as_quaternions(arr, where, argument))
    err = np.abs(np.einsum("tji,tjk->tik", arr, arr) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(arr)
    bad = (err > 1e-6) | (det < 0.0)
    if bad.any():
        t = int(np.argmax(bad))
        reject(where, argument, "rotation matrices (R^T R = I within 1e-6, det +1)",
               f"|R^T R - I|max = {err[t]:.3g}, det = {det[t]:.6g} at waypoint {t}")
    # re-orthonormalised as a single rotation is (tolerances below 1e-6 rad)
    u, _, vt = np.linalg.svd(arr)
    return u @ vt
