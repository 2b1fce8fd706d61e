"""Evaluation measures of the paper (Sec. VI) and of pose verbs (SPEC §9).

The generation error (eq. 16) compares a generated trajectory with a
demonstrated one of possibly different length: the generated one is resampled
(linearly, on normalised time) to the demonstration's T frames and the mean
Euclidean distance per frame is returned.

The orientation error of a pose verb compares generated orientations with
demonstrated ones by the same rule: the generated unit quaternions are
resampled to the demonstration's T frames on normalised time, by slerp (the
geodesic counterpart of the linear interpolation), and the mean geodesic angle
``2 acos |<q_t, q̂_t>|`` per frame is returned in degrees (``q`` and ``-q``
are the same rotation and are 0° apart).

The start hook (:func:`start_hook`) measures how a generated trajectory
leaves its start: the largest distance of its first frames from the ray
that leads from the start to where it is once it has covered a fraction of
its largest distance from the start (a motion that first goes the wrong way
and then turns shows it as a hook).
"""

from __future__ import annotations

import numpy as np

from . import limits
from ._validation import as_array, as_trajectory, fail

__all__ = ["generation_error", "orientation_error", "resample", "resample_orientations",
           "start_hook"]


def resample(x: np.ndarray, n_frames: int) -> np.ndarray:
    """Resample a (T, m) trajectory to ``n_frames`` frames by linear
    interpolation on normalised time ``t / (T - 1)``.

    The result holds at most :data:`rpdhmm.limits.MAX_ARRAY_ELEMENTS` numbers
    (``n_frames * m``); a larger request is refused before anything is
    allocated."""
    x = as_trajectory(x, "resample", "x")
    _check_frames("resample", n_frames, x.shape[1])
    T = x.shape[0]
    if T == n_frames:
        return x.copy()
    if T == 1:
        return np.repeat(x, n_frames, axis=0)
    src = np.linspace(0.0, 1.0, T)
    dst = np.linspace(0.0, 1.0, n_frames)
    return np.stack([np.interp(dst, src, x[:, d]) for d in range(x.shape[1])], axis=1)


def generation_error(demonstrated: np.ndarray, generated: np.ndarray) -> float:
    """Generation error D (eq. 16): ``(1/T) Σ_t |x_t - x̂_t|`` after resampling
    the generated trajectory to the demonstration's T frames."""
    demo = as_trajectory(demonstrated, "generation_error", "demonstrated")
    gen = as_trajectory(generated, "generation_error", "generated", m=demo.shape[1])
    gen = resample(gen, demo.shape[0])
    return float(np.mean(np.linalg.norm(demo - gen, axis=1)))


def start_hook(x: np.ndarray, start: np.ndarray | None = None, reach: float = 0.1) -> float:
    """The largest deviation from the start direction over the first frames.

    ``start``: the trajector's position (default: the first frame). The start
    direction u points from ``start`` to the first frame that is at least
    ``reach`` (0 < reach <= 1) of the trajectory's largest distance from it;
    over the frames up to there, the deviation of a frame is its distance
    from the ray ``start + s u, s >= 0`` (the whole distance to ``start`` for
    a frame behind it)."""
    fn = "start_hook"
    x = as_trajectory(x, fn, "x")
    x0 = x[0] if start is None else as_array(start, fn, "start", ndim=1)
    if x0.shape != (x.shape[1],):
        fail(fn, "start", f"a point of shape ({x.shape[1]},)", f"shape {x0.shape}")
    if not (isinstance(reach, (int, float)) and 0 < reach <= 1):
        fail(fn, "reach", "a fraction in (0, 1]", repr(reach))
    rel = x - x0
    d = np.linalg.norm(rel, axis=1)
    if d.max() == 0:
        return 0.0
    k = int(np.argmax(d >= reach * d.max()))
    u = rel[k] / d[k]
    s = rel[:k + 1] @ u
    perp = np.linalg.norm(rel[:k + 1] - np.outer(s, u), axis=1)
    return float(np.max(np.where(s < 0, d[:k + 1], perp)))


def _check_frames(function: str, n_frames: object, m: int) -> None:
    """``n_frames`` is an integer >= 1 and ``n_frames * m`` numbers fit in
    :data:`rpdhmm.limits.MAX_ARRAY_ELEMENTS`."""
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        fail(function, "n_frames", "an integer >= 1", repr(n_frames))
    if int(n_frames) * m > limits.MAX_ARRAY_ELEMENTS:
        fail(function, "n_frames",
             f"at most {limits.MAX_ARRAY_ELEMENTS // m} frames for m = {m} (what fits in "
             f"rpdhmm.limits.MAX_ARRAY_ELEMENTS = {limits.MAX_ARRAY_ELEMENTS} numbers, "
             f"{limits.MAX_ARRAY_ELEMENTS * 8 // 2**20} MiB)", str(n_frames))


def _orientations(value: object, function: str, argument: str) -> np.ndarray:
    """(T, 4) unit quaternions (w, x, y, z), T >= 1, renormalised
    (:func:`rpdhmm.orientation.as_quaternions`: |q| within
    :data:`rpdhmm.orientation.UNIT_TOLERANCE` of 1)."""
    from .orientation import as_quaternions

    q = as_array(value, function, argument, ndim=2)
    if q.shape[1] != 4:
        fail(function, argument, "(T, 4) unit quaternions (w, x, y, z), scalar first",
             f"shape {q.shape}")
    if q.shape[0] < 1:
        fail(function, argument, "at least 1 frame", f"0 (shape {q.shape})")
    return as_quaternions(q, function, argument)


def resample_orientations(q: np.ndarray, n_frames: int) -> np.ndarray:
    """Resample (T, 4) unit quaternions (w, x, y, z) to ``n_frames`` frames on
    normalised time ``t / (T - 1)``, as :func:`resample` does positions: by
    slerp between the neighbouring samples, along the shorter arc (``q`` and
    ``-q`` are the same rotation). The result is unit-norm; at the samples'
    own times it is the (renormalised) samples, up to the sign."""
    q = _orientations(q, "resample_orientations", "q")
    _check_frames("resample_orientations", n_frames, 4)
    return _slerp_resample(q, int(n_frames))


def _slerp_resample(q: np.ndarray, n_frames: int) -> np.ndarray:
    """:func:`resample_orientations` of checked unit quaternions."""
    from .orientation import exp_map, inverse, log_map, multiply

    T = q.shape[0]
    if T == n_frames:
        return q.copy()
    if T == 1:
        return np.repeat(q, n_frames, axis=0)
    s = np.linspace(0.0, 1.0, n_frames) * (T - 1)
    i = np.minimum(np.floor(s).astype(int), T - 2)
    f = (s - i)[:, None]
    step = log_map(multiply(inverse(q[i]), q[i + 1]))  # the shorter arc, angle in [0, π]
    return multiply(q[i], exp_map(f * step))


def orientation_error(demonstrated: np.ndarray, generated: np.ndarray) -> float:
    """Orientation error of a pose verb (SPEC §9): the mean geodesic angle
    ``(1/T) Σ_t 2 acos |<q_t, q̂_t>|`` in degrees between the demonstrated
    orientations q_1..q_T and the generated ones, after resampling the
    generated to the demonstration's T frames (:func:`resample_orientations`:
    normalised time, as eq. 16's D, :func:`generation_error`). Both are (T, 4)
    unit quaternions (w, x, y, z), scalar first; the lengths may differ."""
    from .orientation import angle_between

    demo = _orientations(demonstrated, "orientation_error", "demonstrated")
    gen = _slerp_resample(_orientations(generated, "orientation_error", "generated"),
                          demo.shape[0])
    return float(np.degrees(np.mean(angle_between(demo, gen))))
