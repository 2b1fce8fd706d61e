"""Orientations as unit quaternions, and their tangent space (SPEC §9).

A demonstration may carry an orientation per frame beside its position: a
unit quaternion ``q = (w, x, y, z)``, scalar first, rotating the object's
axes into the world's. Statistics of orientations are taken in a tangent
space: about a tangent point ``mu`` every orientation ``q`` becomes the
rotation vector ``v = Log(mu⁻¹ q)`` in R³ (axis times angle, radians), on
which the HMM's Gaussians and the delta windows work as on positions; a
generated ``v`` goes back by ``q = mu Exp(v)``, a unit quaternion by
construction.

``q`` and ``-q`` are the same rotation (the double cover). Before the map
every ``q`` is put in the hemisphere of ``mu`` (``q · mu >= 0``), so that
the rotation vectors of nearby orientations are near each other, and
``Log`` returns angles in [0, π]. The map is faithful while the rotations
stay within about 120° of ``mu``: near 180° two orientations close to each
other can map to rotation vectors of opposite directions. :func:`tangent_spread`
reports the largest angle from the tangent point, to check a data set
against that limit.

Orientations relative to a frame (:class:`rpdhmm.Frame`, rotation ``R``)
are ``R_rel = Rᵀ R_q``; for a mirrored frame (``det R = -1``, as C1 with
its x axis flipped) ``R_rel = Rᵀ R_q M`` with ``M = diag(-1, 1, 1)``, a
proper rotation, so that mirrored demonstrations stay consistent (SPEC §9).
Relative to the frame *and the start* (a verb that carries its object without
turning it to a goal, docs/orientation.md), ``R_rel = Rᵀ (R_q R_startᵀ) R``:
the turn since the start, in the frame's axes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import _describe, as_array, fail

__all__ = [
    "align_hemisphere",
    "angle_between",
    "as_quaternions",
    "exp_map",
    "from_matrix",
    "from_tangent",
    "inverse",
    "karcher_mean",
    "log_map",
    "multiply",
    "orientation_to_frame",
    "orientation_to_world",
    "tangent_spread",
    "to_matrix",
    "to_tangent",
]

#: |q| may differ from 1 by this much in the input before it is refused
UNIT_TOLERANCE = 1e-6
#: below this angle (radians) Exp and Log use their series
_SMALL = 1e-8
_MIRROR = np.diag([-1.0, 1.0, 1.0])


def as_quaternions(value: Any, function: str, argument: str = "q") -> np.ndarray:
    """``value`` as an (..., 4) float64 array of unit quaternions (w, x, y, z),
    renormalised; a quaternion whose norm is off 1 by more than
    :data:`UNIT_TOLERANCE` is refused."""
    q = as_array(value, function, argument)
    if q.ndim < 1 or q.shape[-1] != 4:
        fail(function, argument, "quaternions (w, x, y, z) along the last axis, shape (..., 4)",
             f"shape {q.shape}")
    norm = np.linalg.norm(q, axis=-1)
    off = np.abs(norm - 1.0)
    if q.size and off.max() > UNIT_TOLERANCE:
        i = np.unravel_index(int(np.argmax(off)), off.shape)
        fail(function, argument, f"unit quaternions (|q| within {UNIT_TOLERANCE:g} of 1)",
             f"|q| = {norm[i]:.9g} at index {tuple(int(k) for k in i)}")
    return q / norm[..., None]


def multiply(a: Any, b: Any) -> np.ndarray:
    """The Hamilton product ``a b`` (rotate by ``b``, then by ``a``); broadcasts."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def inverse(q: Any) -> np.ndarray:
    """The inverse of unit quaternions (their conjugates)."""
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def exp_map(v: Any) -> np.ndarray:
    """Rotation vectors (..., 3) -> unit quaternions (..., 4) with w >= 0."""
    v = np.asarray(v, dtype=float)
    theta = np.linalg.norm(v, axis=-1)
    half = 0.5 * theta
    small = theta < _SMALL
    # sin(θ/2)/θ, with its series 1/2 - θ²/48 where θ is tiny
    safe = np.where(small, 1.0, theta)
    k = np.where(small, 0.5 - theta * theta / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half)[..., None], k[..., None] * v], axis=-1)


def log_map(q: Any) -> np.ndarray:
    """Unit quaternions (..., 4) -> rotation vectors (..., 3), angle in [0, π]
    (``q`` and ``-q`` give the same vector)."""
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    w = np.clip(q[..., 0], -1.0, 1.0)
    xyz = q[..., 1:]
    s = np.linalg.norm(xyz, axis=-1)
    theta = 2.0 * np.arctan2(s, w)
    small = s < _SMALL
    safe = np.where(small, 1.0, s)
    # θ/sin(θ/2); as s -> 0 (w -> 1) it tends to 2 (+ s²/3)
    k = np.where(small, 2.0 + s * s / 3.0, theta / safe)
    return k[..., None] * xyz


def align_hemisphere(q: Any, reference: Any) -> np.ndarray:
    """``q`` with every quaternion whose dot product with ``reference`` is
    negative replaced by its negative (the same rotation)."""
    q = np.asarray(q, dtype=float)
    dot = np.sum(q * np.asarray(reference, dtype=float), axis=-1)
    return np.where(dot[..., None] < 0.0, -q, q)


def angle_between(a: Any, b: Any) -> np.ndarray:
    """The geodesic angle between rotations, ``2 acos |<a, b>|`` (radians, in
    [0, π])."""
    a = np.asarray(a, dtype=float)
    b = align_hemisphere(b, a)
    # on the unit sphere of R⁴ the arc between a and b is 2 atan2(|a - b|, |a + b|)
    # (exact near 0, where acos of the dot product loses half the digits);
    # the rotation angle is twice the arc
    return 4.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def karcher_mean(q: Any, *, max_iter: int = 50, tol: float = 1e-13,
                 function: str = "orientation.karcher_mean") -> np.ndarray:
    """The Karcher (intrinsic) mean of (N, 4) unit quaternions: the rotation
    minimising the sum of squared geodesic distances, by Gauss-Newton steps
    in the tangent space from the hemisphere-aligned chordal mean. Returns a
    unit quaternion with w >= 0."""
    q = as_quaternions(q, function, "q").reshape(-1, 4)
    if len(q) == 0:
        fail(function, "q", "at least one quaternion", "none")
    # the chordal mean: the principal eigenvector of sum q qᵀ (sign-free)
    _, vecs = np.linalg.eigh(q.T @ q)
    mu = vecs[:, -1]
    mu = mu if mu[0] >= 0.0 else -mu
    for _ in range(max_iter):
        step = log_map(multiply(inverse(mu), align_hemisphere(q, mu))).mean(axis=0)
        mu = multiply(mu, exp_map(step))
        mu /= np.linalg.norm(mu)
        if np.linalg.norm(step) < tol:
            break
    return mu if mu[0] >= 0.0 else -mu


def to_tangent(q: Any, mu: Any) -> np.ndarray:
    """Unit quaternions (..., 4) -> rotation vectors ``v = Log(mu⁻¹ q)`` (..., 3)
    about the tangent point ``mu``, each ``q`` put in ``mu``'s hemisphere first."""
    mu = np.asarray(mu, dtype=float)
    return log_map(multiply(inverse(mu), align_hemisphere(q, mu)))


def from_tangent(v: Any, mu: Any) -> np.ndarray:
    """The inverse of :func:`to_tangent`: ``q = mu Exp(v)``, unit quaternions
    (..., 4) in ``mu``'s hemisphere."""
    q = multiply(np.asarray(mu, dtype=float), exp_map(v))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def tangent_spread(q: Any, mu: Any) -> float:
    """The largest angle (radians) of ``q`` from the tangent point ``mu``: the
    tangent-space statistics are faithful below about 120° (2.09 rad)."""
    return float(np.max(angle_between(q, mu), initial=0.0))


def to_matrix(q: Any) -> np.ndarray:
    """Unit quaternions (..., 4) -> rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=-2)


def from_matrix(R: Any, function: str = "orientation.from_matrix") -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) with w >= 0
    (Shepperd's method: the largest of the four squared components first)."""
    R = as_array(R, function, "R")
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        fail(function, "R", "rotation matrices of shape (..., 3, 3)", f"shape {R.shape}")
    flat = R.reshape(-1, 3, 3)
    err = np.abs(np.einsum("nji,njk->nik", flat, flat) - np.eye(3)).max(axis=(1, 2)) \
        if len(flat) else np.zeros(0)
    det = np.linalg.det(flat) if len(flat) else np.zeros(0)
    bad = (err > 1e-6) | (det < 0.0)
    if bad.any():
        i = int(np.argmax(bad))
        fail(function, "R", "proper rotation matrices (RᵀR = I within 1e-6, det +1)",
             f"|RᵀR - I| = {err[i]:.3g}, det {det[i]:.6g} at index {i}")
    return _shepperd(flat).reshape(R.shape[:-2] + (4,))


def _shepperd(flat: np.ndarray) -> np.ndarray:
    """:func:`from_matrix` of (n, 3, 3) matrices known to be rotations (no checks)."""
    m00, m11, m22 = flat[:, 0, 0], flat[:, 1, 1], flat[:, 2, 2]
    cand = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22,
                     1 - m00 - m11 + m22], axis=-1)
    pick = np.argmax(cand, axis=-1)
    r = 0.5 * np.sqrt(np.maximum(cand[np.arange(len(flat)), pick], 0.0))
    s = 0.25 / r
    M = flat
    d21, d02, d10 = ((M[:, 2, 1] - M[:, 1, 2]) * s, (M[:, 0, 2] - M[:, 2, 0]) * s,
                     (M[:, 1, 0] - M[:, 0, 1]) * s)
    a01, a02, a12 = ((M[:, 0, 1] + M[:, 1, 0]) * s, (M[:, 0, 2] + M[:, 2, 0]) * s,
                     (M[:, 1, 2] + M[:, 2, 1]) * s)
    # the four branches, each row taking the one of its largest component
    branches = np.stack([np.stack([r, d21, d02, d10], axis=-1),
                         np.stack([d21, r, a01, a02], axis=-1),
                         np.stack([d02, a01, r, a12], axis=-1),
                         np.stack([d10, a02, a12, r], axis=-1)])
    out = branches[pick, np.arange(len(flat))]
    out = np.where(out[:, :1] < 0.0, -out, out)
    out /= np.linalg.norm(out, axis=-1, keepdims=True)
    return out


def _frame_rotation(frame: Any, function: str) -> tuple[np.ndarray, bool]:
    R = getattr(frame, "R", None)
    if R is None:
        fail(function, "frame", "an rpdhmm.Frame (with a rotation R)", _describe(frame),
             TypeError)
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        fail(function, "frame", "a 3-D frame (R of shape (3, 3))", f"R of shape {R.shape}")
    return R, bool(np.linalg.det(R) < 0.0)


def _rotated(q: Any, frame: Any, function: str, to_frame: bool, start: Any = None
             ) -> np.ndarray:
    q = as_quaternions(q, function)
    R, mirrored = _frame_rotation(frame, function)
    Q = to_matrix(q)
    if start is not None:
        s = as_quaternions(start, function, "start")
        if s.shape != (4,):
            fail(function, "start", "one unit quaternion (4,)", f"shape {s.shape}")
        S = to_matrix(s)
        # the turn since the start in the world, Δ = R_q R_startᵀ, seen in the
        # frame's axes: Rᵀ Δ R (a proper rotation for a mirrored frame too)
        out = (np.einsum("ji,...jk,lk,lm->...im", R, Q, S, R) if to_frame
               else np.einsum("ij,...jk,lk,lm->...im", R, Q, R, S))
        return from_matrix(out, function)
    out = np.einsum("ji,...jk->...ik" if to_frame else "ij,...jk->...ik", R, Q)
    if mirrored:
        out = out @ _MIRROR
    return from_matrix(out, function)


def _frame_relative(Q: np.ndarray, R: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
    """:func:`orientation_to_frame` from checked parts: ``Q = to_matrix(q)``
    (..., 3, 3), the frame's rotation ``R`` and ``S = to_matrix(start)`` or
    None; the same values, without the checks of the public function."""
    if S is not None:
        out = np.einsum("ji,...jk,lk,lm->...im", R, Q, S, R)
    else:
        out = np.einsum("ji,...jk->...ik", R, Q)
        if np.linalg.det(R) < 0.0:
            out = out @ _MIRROR
    out = np.ascontiguousarray(out)
    return _shepperd(out.reshape(-1, 3, 3)).reshape(out.shape[:-2] + (4,))


def orientation_to_frame(q: Any, frame: Any, start: Any = None) -> np.ndarray:
    """World orientations (..., 4) -> orientations relative to ``frame``:
    ``R_rel = Rᵀ R_q``, or ``Rᵀ R_q M`` for a mirrored frame (module docstring).

    With ``start`` (one unit quaternion, the trajector's orientation at the
    start) the result is the turn since the start seen in the frame's axes,
    ``R_rel = Rᵀ (R_q R_startᵀ) R``: the identity at the start whatever the
    object's orientation then, and a turn about the frame's vertical stays
    one about its vertical (for a mirrored frame, the mirrored turn)."""
    return _rotated(q, frame, "orientation_to_frame", to_frame=True, start=start)


def orientation_to_world(q: Any, frame: Any, start: Any = None) -> np.ndarray:
    """The inverse of :func:`orientation_to_frame`: ``R_q = R R_rel`` (times
    ``M`` for a mirrored frame); with ``start``, ``R_q = R R_rel Rᵀ R_start``."""
    return _rotated(q, frame, "orientation_to_world", to_frame=False, start=start)
