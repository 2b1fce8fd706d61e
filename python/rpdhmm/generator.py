"""Maximum-likelihood trajectory generation (paper Appendix, eq. 17-24).

Given a Gaussian over the feature vector ``ξ_i = [x, Δ¹x, Δ²x]`` of every
feature frame ``i`` (mean ``μ_i``, precision ``P_i = Σ_i⁻¹``), the most likely
trajectory ``x`` (T, m) solves (eq. 24)::

    Wᵀ P W x = Wᵀ P μ

with ``W`` the delta-window operator (eq. 22, see :mod:`rpdhmm.delta`). Feature
frame ``i`` is position ``L' + i``, so ``T = F + 2L'``. The system is
block-banded (m x m blocks, bandwidth 2L'); it is assembled in band storage and
solved by a block Cholesky factorisation in O(T m³) time and O(T m²) memory,
so a million frames take a fraction of a second. The same factor gives the
trajectory covariance ``(Wᵀ P W)⁻¹`` (its diagonal blocks: uncertainty bands)
and samples from ``N(x̂, (Wᵀ P W)⁻¹)``.

Conventions of every function here:

- ``means``: (F, K·m), row ``i`` the mean of ``ξ`` at feature frame ``i``,
  column block ``k`` the k-th window (``[x, Δ¹x, Δ²x]`` for the paper's windows).
- ``precisions``: inverse covariances, decided by the number of dimensions:
  (F, K·m, K·m) for full symmetric positive definite blocks (rotated models
  need these), or (F, K·m) for diagonals (every entry > 0). Use
  :func:`precisions_from_covariances` to convert covariances.
- State-indexed input (:func:`mlpg_states`): N state means (N, K·m) and
  precisions (N, K·m, K·m) or (N, K·m), and ``state_index`` (F,) giving each
  feature frame's state (values in ``[0, N)``); nothing is copied per frame.
- ``windows``: a :class:`~rpdhmm.DeltaWindows` or a list of odd-length windows;
  ``None`` means the paper's (eq. 5-6).

Conditions (docs/constraints.md): :class:`ViaPoint` puts a position and/or a
velocity at a frame, hard (exact) or soft (with a covariance). Hard positions
are eliminated from the banded system (exact, at the cost of the
unconstrained solve); hard velocities are met by a Lagrange correction (one
banded solve each); soft ones add a Gaussian term. The whole trajectory
distribution is conditioned: :attr:`TrajectoryDistribution.mean`, its
covariance blocks and its samples.

A system that does not determine every position (e.g. delta windows without a
static one, or fewer feature frames than the windows need) raises
``ValueError`` instead of returning NaN.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Sequence
from typing import Any, Optional, Union

import numpy as np

from . import _core
from ._validation import as_array, check_positive_int, fail
from .delta import DeltaWindows, as_windows

__all__ = [
    "Obstacle",
    "TrajectoryDistribution",
    "ViaPoint",
    "mlpg",
    "mlpg_states",
    "precisions_from_covariances",
]

Windows = Optional[Union[DeltaWindows, Sequence[Sequence[float]]]]

_SOLVERS = ("banded", "cholmod")
#: A Cholesky pivot below this fraction of its diagonal entry: singular to
#: working precision (the same test as the compiled kernels').
SPD_PIVOT_TOLERANCE = 1e-12


def _check_means(means: Any, function: str, argument: str, windows: DeltaWindows, count: str):
    # Finiteness is checked by the compiled kernel in the same pass as the
    # assembly (an extra NumPy pass costs as much as the solve for long input).
    mu = as_array(means, function, argument, ndim=2, finite=False)
    K = windows.count
    rows, cols = mu.shape
    if rows < 1 or cols < K or cols % K:
        fail(function, argument,
             f"an ({count}, K·m) array with {count} >= 1, K = {K} windows and m >= 1",
             f"shape {mu.shape}")
    return mu


def _check_precisions(precisions: Any, function: str, argument: str, rows: int, km: int,
                      count: str) -> tuple[np.ndarray, bool]:
    p = as_array(precisions, function, argument, ndim=(2, 3), finite=False)
    if p.ndim == 3:
        if p.shape != (rows, km, km):
            fail(function, argument,
                 f"full precisions ({count}, K·m, K·m) = {(rows, km, km)} or diagonal "
                 f"precisions {(rows, km)}", f"shape {p.shape}")
        return p, False
    if p.shape != (rows, km):
        fail(function, argument,
             f"diagonal precisions ({count}, K·m) = {(rows, km)} or full precisions "
             f"{(rows, km, km)}", f"shape {p.shape}")
    return p, True


def _check_state_index(state_index: Any, function: str, num_states: int) -> np.ndarray:
    if isinstance(state_index, (str, bytes)):
        fail(function, "state_index", "a 1-D array of integers",
             f"{type(state_index).__name__}", TypeError)
    q = np.asarray(state_index)
    if q.dtype.kind not in "iu":
        fail(function, "state_index", "a 1-D array of integers",
             f"an array of dtype {q.dtype}", TypeError)
    if q.ndim != 1:
        fail(function, "state_index", "a 1-D array of integers", f"shape {q.shape}")
    if q.size == 0:
        fail(function, "state_index", "at least one feature frame", "an empty array")
    if q.min() < 0 or q.max() >= num_states:
        i = int(np.flatnonzero((q < 0) | (q >= num_states))[0])
        fail(function, "state_index", f"state indices in [0, {num_states})",
             f"{int(q[i])} at frame {i}")
    return np.ascontiguousarray(q, dtype=np.int64)


def _check_solver(solver: Any, function: str) -> str:
    if solver not in _SOLVERS:
        fail(function, "solver", "'banded' or 'cholmod'", repr(solver))
    if solver == "cholmod" and not _core.has_cholmod:
        fail(function, "solver", "'banded' (this build of rpdhmm has no CHOLMOD)", "'cholmod'")
    return solver


def _frames_input(means, precisions, windows, function):
    w = as_windows(windows)
    mu = _check_means(means, function, "means", w, "F")
    p, diagonal = _check_precisions(precisions, function, "precisions", mu.shape[0],
                                    mu.shape[1], "F")
    return w, mu, p, diagonal


def _states_input(state_means, state_precisions, state_index, windows, function):
    w = as_windows(windows)
    mu = _check_means(state_means, function, "state_means", w, "N")
    p, diagonal = _check_precisions(state_precisions, function, "state_precisions",
                                    mu.shape[0], mu.shape[1], "N")
    q = _check_state_index(state_index, function, mu.shape[0])
    return w, mu, p, q, diagonal


def mlpg(means: Any, precisions: Any, windows: Windows = None, *,
         solver: str = "banded") -> np.ndarray:
    """The maximum-likelihood trajectory of eq. 24 from per-frame Gaussians.

    Parameters
    ----------
    means : array (F, K·m)
        Mean of the feature vector at each feature frame (position ``L' + i``).
    precisions : array (F, K·m, K·m) or (F, K·m)
        Full precision blocks, or their diagonals.
    windows : DeltaWindows or list of windows, optional
        Delta windows (eq. 4); the paper's by default.
    solver : {"banded", "cholmod"}
        The block-banded Cholesky (O(T m³), default) or the general sparse
        CHOLMOD path (when built), which gives the same answer.

    Returns
    -------
    x : array (T, m), T = F + 2L'
    """
    _check_solver(solver, "mlpg")
    w, mu, p, diagonal = _frames_input(means, precisions, windows, "mlpg")
    if solver == "cholmod":
        return _core.cholmod_mlpg(w, mu, p, diagonal)
    return _core.mlpg(w, mu, p, diagonal)


def mlpg_states(state_means: Any, state_precisions: Any, state_index: Any,
                windows: Windows = None, *, solver: str = "banded") -> np.ndarray:
    """The maximum-likelihood trajectory of eq. 24 from HMM state Gaussians.

    Feature frame ``i`` uses state ``state_index[i]`` (the state sequence ``q``
    of eq. 9 expanded along the durations), so long trajectories need only the
    N state parameters.

    Parameters
    ----------
    state_means : array (N, K·m)
    state_precisions : array (N, K·m, K·m) or (N, K·m)
        Full precision blocks, or their diagonals.
    state_index : int array (F,)
        State of every feature frame, values in ``[0, N)``.
    windows : DeltaWindows or list of windows, optional
    solver : {"banded", "cholmod"}

    Returns
    -------
    x : array (T, m), T = F + 2L'
    """
    _check_solver(solver, "mlpg_states")
    w, mu, p, q, diagonal = _states_input(state_means, state_precisions, state_index, windows,
                                          "mlpg_states")
    if solver == "cholmod":
        return _core.cholmod_mlpg_states(w, mu, p, q, diagonal)
    return _core.mlpg_states(w, mu, p, q, diagonal)


@dataclasses.dataclass(frozen=True)
class ViaPoint:
    """A condition on the generated trajectory at one frame.

    ``time``: the frame index, 0 .. T-1; negative counts from the end (-1 is
    the last frame). ``position``: where the trajectory is at that frame;
    ``velocity``: its velocity there, per frame, as the velocity window
    (window 1, ``Δ¹x``) measures it; either may be ``None``, not both.
    ``covariance`` / ``velocity_covariance``: ``None`` for a hard (exact)
    condition, else a symmetric positive definite matrix (or a scalar
    variance, the same for every coordinate) for a soft one. ``frame``:
    ``"world"`` (default), or ``"verb"``, the verb's intrinsic frame, which
    :meth:`rpdhmm.VerbModel.generate` maps to the world (for a
    :class:`TrajectoryDistribution` there is no frame, and "verb" is refused).

    A vector of d coordinates addresses the first d coordinates of a
    position: a pose verb's via-points give its position (three), its
    orientation is left free.
    """

    time: int
    position: Any = None
    velocity: Any = None
    covariance: Any = None
    velocity_covariance: Any = None
    frame: str = "world"

    def __post_init__(self):
        fn = "ViaPoint"
        if isinstance(self.time, (bool, np.bool_)) or not isinstance(self.time,
                                                                     (int, np.integer)):
            fail(fn, "time", "an integer frame index (negative: from the end)",
                 repr(self.time), TypeError)
        object.__setattr__(self, "time", int(self.time))
        if self.frame not in VIA_FRAMES:
            fail(fn, "frame", f"one of {list(VIA_FRAMES)}", repr(self.frame))
        if self.position is None and self.velocity is None:
            fail(fn, "position", "a position, a velocity or both", "neither")
        for name, cov_name in (("position", "covariance"), ("velocity", "velocity_covariance")):
            v = getattr(self, name)
            if v is None:
                if getattr(self, cov_name) is not None:
                    fail(fn, cov_name, f"None (there is no {name})", "a covariance")
                continue
            a = as_array(v, fn, name, ndim=1)
            if not (1 <= a.shape[0] <= 6):
                fail(fn, name, "a vector of 1 to 6 coordinates", f"shape {a.shape}")
            a = a.copy()
            a.flags.writeable = False
            object.__setattr__(self, name, a)
            c = getattr(self, cov_name)
            if c is not None:
                c = _via_covariance(c, a.shape[0], cov_name)
                object.__setattr__(self, cov_name, c)
                p = np.linalg.inv(c)
                object.__setattr__(self, f"_{name}_precision", 0.5 * (p + p.T))


#: The frames a :class:`ViaPoint` may be given in.
VIA_FRAMES = ("world", "verb")


def _via_covariance(c: Any, d: int, argument: str) -> np.ndarray:
    fn = "ViaPoint"
    if isinstance(c, (int, float, np.integer, np.floating)) and not isinstance(c, bool):
        if not (math.isfinite(float(c)) and float(c) > 0):
            fail(fn, argument, "a variance > 0 or a positive definite matrix", repr(c))
        out = float(c) * np.eye(d)
    else:
        out = as_array(c, fn, argument, ndim=2)
        if out.shape != (d, d):
            fail(fn, argument, f"a ({d}, {d}) covariance", f"shape {out.shape}")
        if not np.allclose(out, out.T, rtol=0, atol=1e-12 * max(np.abs(out).max(), 1e-300)):
            fail(fn, argument, "a symmetric covariance", "an asymmetric matrix")
        if np.linalg.eigvalsh(out).min() <= 0:
            fail(fn, argument, "a positive definite covariance", "a matrix that is not")
        out = out.copy()
    out.flags.writeable = False
    return out


def _items(value: Any, cls: type, function: str, argument: str) -> list:
    """``value`` as a list of ``cls``: None (none), one, or an iterable of them."""
    if value is None:
        return []
    if isinstance(value, cls):
        return [value]
    try:
        items = list(value)
    except TypeError:
        article = "an" if cls.__name__[0] in "AEIOU" else "a"
        fail(function, argument, f"{article} {cls.__name__} or a list of them",
             type(value).__name__, TypeError)
    for i, v in enumerate(items):
        if not isinstance(v, cls):
            fail(function, argument, f"a list of rpdhmm.{cls.__name__}",
                 f"{type(v).__name__} at {i}", TypeError)
    return items


def _via_list(via: Any, function: str) -> list[ViaPoint]:
    return _items(via, ViaPoint, function, "via")


def conditions_arrays(via: Sequence[ViaPoint], T: int, m: int, windows: DeltaWindows,
                      function: str) -> dict[str, Any]:
    """The compiled conditions (keyword arguments of ``_core.TrajectorySystem``)
    for via-points in the trajectory's coordinates: a vector of d <= m
    entries addresses coordinates 0 .. d-1 of a position."""
    eq_i, eq_v, g_i, g_mu, g_p = [], [], [], [], []
    half = [windows.half_width(k) for k in range(min(2, windows.count))]
    for n, v in enumerate(via):
        t = v.time + T if v.time < 0 else v.time
        if not 0 <= t < T:
            fail(function, "via", f"frame indices in [-{T}, {T}) (the trajectory has "
                 f"{T} frames)", f"time {v.time} in via-point {n}")
        for k, vec, cov in ((0, v.position, v.covariance), (1, v.velocity, v.velocity_covariance)):
            if vec is None:
                continue
            if k >= windows.count:
                fail(function, "via", "windows with a velocity window (window 1) for a "
                     "velocity", f"{windows.count} window(s)")
            d_all = vec.shape[0]
            if d_all > m:
                what = "position" if k == 0 else "velocity"
                fail(function, "via", f"a {what} of at most {m} coordinates (the "
                     f"trajectory's dimension)", f"{d_all} in via-point {n}")
            L = half[k]
            if not L <= t < T - L:
                fail(function, "via", f"a velocity at a frame in [{L}, {T - L}) (the velocity "
                     f"window needs the frames around it)", f"time {v.time} in via-point {n}")
            if cov is None:
                eq_i += [(t, k, i) for i in range(d_all)]
                eq_v += vec.tolist()
            else:
                g_i.append((t, k))
                g_mu.append(vec)
                g_p.append(getattr(v, "_position_precision" if k == 0 else
                                   "_velocity_precision"))
    out: dict[str, Any] = {}
    if eq_i:
        out["eq_index"] = np.asarray(eq_i, dtype=np.int64)
        out["eq_value"] = np.asarray(eq_v, dtype=float)
    if g_i:
        mu = np.zeros((len(g_i), m))
        prec = np.zeros((len(g_i), m, m))
        for n, (vec, p) in enumerate(zip(g_mu, g_p)):
            mu[n, :len(vec)] = vec
            prec[n, :len(vec), :len(vec)] = p
        out["g_index"] = np.asarray(g_i, dtype=np.int64)
        out["g_mean"] = mu
        out["g_precision"] = prec
    return out


@dataclasses.dataclass(frozen=True)
class Obstacle:
    """A ball the generated trajectory keeps out of: ``center`` (d coordinates,
    the first d of a position: a pose verb's obstacles are in its position
    space) and ``radius`` > 0; ``name`` for messages."""

    center: Any
    radius: float
    name: str = ""

    def __post_init__(self):
        fn = "Obstacle"
        c = as_array(self.center, fn, "center", ndim=1)
        if not 1 <= c.shape[0] <= 6:
            fail(fn, "center", "a point of 1 to 6 coordinates", f"shape {c.shape}")
        c = c.copy()
        c.flags.writeable = False
        object.__setattr__(self, "center", c)
        r = self.radius
        if (isinstance(r, (bool, np.bool_)) or not isinstance(r, (int, float, np.integer,
                                                                   np.floating))
                or not (math.isfinite(float(r)) and float(r) > 0)):
            fail(fn, "radius", "a finite radius > 0", repr(r))
        object.__setattr__(self, "radius", float(r))


#: Most active-set rounds of a generation with obstacles.
MAX_CLEARANCE_ROUNDS = 200
#: How far the tangent points are extrapolated along the last move.
MOMENTUM = 2.0
#: The rounds stop when no frame moved more than this (relative to the
#: trajectory's largest coordinate).
CLEARANCE_TOLERANCE = 1e-9


def _obstacle_list(obstacles: Any, function: str, m: int) -> list[Obstacle]:
    items = _items(obstacles, Obstacle, function, "obstacles")
    for i, o in enumerate(items):
        if o.center.shape[0] > m:
            fail(function, "obstacles", f"obstacle centres of at most {m} coordinates",
                 f"{o.center.shape[0]} in obstacle {i}")
    return items


def _gradient(x, w, mu, p, q, diagonal, cond):
    """A x - b of eq. 24 with the soft conditions, Wᵀ P (W x - μ) + Hᵀ Pv (H x - y)."""
    xi = w.features(np.ascontiguousarray(x))
    e = xi - (mu[q] if q is not None else mu)
    if diagonal:
        r = e * (p[q] if q is not None else p)
    else:  # p: the per-frame precisions (F, K m, K m), gathered once by the caller
        r = np.einsum("fij,fj->fi", p, e)
    g = w.transpose_apply(np.ascontiguousarray(r))
    if "g_index" in cond:
        for (t, k), y, pv in zip(cond["g_index"], cond["g_mean"], cond["g_precision"]):
            win = w.windows[k]
            L = (len(win) - 1) // 2
            h = sum(c * x[t + tau] for tau, c in zip(range(-L, L + 1), win))
            for tau, c in zip(range(-L, L + 1), win):
                g[t + tau] += c * (pv @ (h - y))
    return g


def _normals(x, keys, obstacles, T, m, scale):
    """Unit normals n (len(keys), m) from each obstacle's centre to its held
    frames, the values r + n · c of their tangent half-spaces, the distances
    and the frames."""
    jj = np.array([j for j, _ in keys], dtype=np.int64)
    times = np.array([t for _, t in keys], dtype=np.int64)
    coef = np.zeros((len(keys), m))
    value = np.zeros(len(keys))
    rho = np.zeros(len(keys))
    for j, ob in enumerate(obstacles):
        sel = np.flatnonzero(jj == j)
        if not len(sel):
            continue
        d = ob.center.shape[0]
        ts = times[sel]
        v = x[ts, :d] - ob.center
        dist = np.linalg.norm(v, axis=1)
        for i in np.flatnonzero(dist < 1e-12 * scale):  # on the centre: leave across the path
            t = ts[i]
            step = x[min(t + 1, T - 1), :d] - x[max(t - 1, 0), :d]
            u = np.array([-step[1], step[0], *step[2:]]) if d > 1 else np.ones(1)
            v[i] = u if np.any(u) else np.eye(d)[0]
        coef[sel, :d] = v / np.linalg.norm(v, axis=1)[:, None]
        value[sel] = ob.radius + coef[sel, :d] @ ob.center
        rho[sel] = dist
    return coef, value, rho, times


def _multipliers(x, coef, times, w, mu, p, q, diagonal, cond):
    """λ with (A x - b)_t = Σ λ n over the conditions held at frame t."""
    g = _gradient(x, w, mu, p, q, diagonal, cond)
    lam = np.einsum("ni,ni->n", coef, g[times])  # unit normals
    uniq, counts = np.unique(times, return_counts=True)
    for t in uniq[counts > 1]:
        rows = np.flatnonzero(times == t)
        lam[rows] = np.linalg.lstsq(coef[rows].T, g[t], rcond=None)[0]
    return lam


def _keep_clear(make, cond, obstacles, T, m, w, mu, p, q, diagonal, function):
    """The most likely trajectory under the conditions ``cond`` whose every
    free frame keeps each obstacle's radius (docs/constraints.md).

    An active set of held frames: for a given set, the frames are held on
    their balls' surfaces by sequential quadratic programming, each step one
    banded solve with the tangent conditions n · (x_t - c) = r (eliminated in
    turned coordinates) and the balls' curvature weighted by the multipliers
    (Newton steps; plain tangent steps where a Newton step would leave the
    system indefinite or diverge). Then frames that entered a ball are
    added, and a held frame whose multiplier says the trajectory would
    rather leave the surface is released, until neither happens."""
    if not diagonal and q is not None:
        p = np.ascontiguousarray(p[q])  # per frame, once
    fixed = set()
    for t, k, _ in cond.get("eq_index", np.zeros((0, 3), np.int64)):
        if k == 0:
            fixed.add(int(t))
    sys = make(None)
    x = np.array(sys.mean)
    scale = max(1.0, float(np.abs(x).max()))
    active: set[tuple[int, int]] = set()
    warm: dict[tuple[int, int], float] = {}
    rounds = 0

    def violations(x):
        out = []
        for j, ob in enumerate(obstacles):
            d = ob.center.shape[0]
            dist = np.linalg.norm(x[:, :d] - ob.center, axis=1)
            for t in np.flatnonzero(dist < ob.radius * (1 - 1e-12)):
                t = int(t)
                if t in fixed:
                    what = f"obstacle {ob.name!r}" if ob.name else f"obstacle {j}"
                    fail(function, "obstacles", "obstacles clear of the fixed frames (the "
                         "start and the via-points)", f"frame {t} at {dist[t]:.6g} from "
                         f"{what} of radius {ob.radius:g}")
                if (j, t) not in active:
                    out.append((j, t))
        return out

    for _ in range(MAX_CLEARANCE_ROUNDS):
        active.update(violations(x))
        if not active:
            break
        keys = sorted(active)
        # hold the set: SQP steps until the trajectory stops moving (the
        # multipliers of frames held before carry over)
        lam = (np.array([warm.get(k, 0.0) for k in keys]) if warm else None)
        newton = True
        last, growing = math.inf, 0
        for _ in range(MAX_CLEARANCE_ROUNDS):
            rounds += 1
            coef, value, rho, times = _normals(x, keys, obstacles, T, m, scale)
            cand = None
            if newton and lam is not None:
                # -λ/ρ (I - n nᵀ) on each obstacle's coordinates (n is zero beyond them)
                dims = np.array([obstacles[j].center.shape[0] for j, _ in keys])
                eye = (np.arange(m)[None, :] < dims[:, None]).astype(float)
                wgt = np.divide(-lam, rho, out=np.zeros_like(rho), where=rho > 0)
                curv = wgt[:, None, None] * (eye[:, :, None] * np.eye(m)[None]
                                             - coef[:, :, None] * coef[:, None, :])
                try:
                    cand = make((times, coef, value, curv, x[times]))
                except ValueError:  # indefinite: a tangent step instead
                    cand = None
            sys = cand if cand is not None else make((times, coef, value, None, None))
            x_new = np.array(sys.mean)
            moved = float(np.abs(x_new - x).max())
            growing = growing + 1 if cand is not None and moved > last else 0
            if growing >= 3:  # Newton steps that keep growing: tangent ones from here
                newton = False
            last = moved
            x = x_new
            # the multipliers of the conditions just met (their normals)
            lam = _multipliers(x, coef, times, w, mu, p, q, diagonal, cond)
            if moved <= CLEARANCE_TOLERANCE * scale:
                break
        # then change the set: frames that entered a ball, or the most
        # negative multiplier
        if violations(x):
            warm = dict(zip(keys, lam))
            continue
        worst = int(np.argmin(lam))
        if lam[worst] >= -1e-9 * max(1.0, float(np.abs(lam).max())):
            break
        active.discard(keys[worst])
        warm = {k: lv for k, lv in zip(keys, lam) if k in active}
    else:
        fail(function, "obstacles", f"obstacles the trajectory can keep clear of within "
             f"{MAX_CLEARANCE_ROUNDS} changes of the held frames", "no convergence (the "
             "obstacles may leave no room between the fixed frames)")
    for j, ob in enumerate(obstacles):
        d = ob.center.shape[0]
        dist = np.linalg.norm(x[:, :d] - ob.center, axis=1)
        free = np.array([t not in fixed for t in range(T)])
        if np.any(dist[free] < ob.radius - 1e-6 * max(1.0, ob.radius)):
            fail(function, "obstacles", "obstacles the trajectory can keep clear of",
                 f"frames within the radius of obstacle {j} after {rounds} rounds")
    return sys, rounds


class TrajectoryDistribution:
    """The Gaussian over trajectories ``N(x̂, (Wᵀ P W)⁻¹)`` of eq. 24.

    Built once (one assembly and factorisation); :attr:`mean` is the
    maximum-likelihood trajectory, :meth:`covariance_blocks` the per-position
    covariances and :meth:`sample` draws whole trajectories. Create it with
    :meth:`from_frames` or :meth:`from_states`.
    """

    def __init__(self, system: _core.TrajectorySystem, windows: DeltaWindows):
        if not isinstance(system, _core.TrajectorySystem):
            fail("TrajectoryDistribution", "system", "an rpdhmm._core.TrajectorySystem (use "
                 "TrajectoryDistribution.from_frames or .from_states)",
                 type(system).__name__, TypeError)
        self._system = system
        self._windows = windows
        self._mean = system.mean
        self._mean.flags.writeable = False

    @classmethod
    def from_frames(cls, means: Any, precisions: Any, windows: Windows = None, *,
                    via: Any = None) -> TrajectoryDistribution:
        """From per-frame means (F, K·m) and precisions (F, K·m, K·m) or (F, K·m);
        ``via``: :class:`ViaPoint` conditions (in the trajectory's coordinates)."""
        w, mu, p, diagonal = _frames_input(means, precisions, windows, "mlpg")
        cond = _conditions(via, mu.shape[0] + 2 * w.max_half_width, mu.shape[1] // w.count,
                           w, "mlpg")
        return cls(_core.TrajectorySystem.from_frames(w, mu, p, diagonal, **cond), w)

    #: active-set rounds the obstacles took (0 without obstacles)
    clearance_rounds: int = 0

    @classmethod
    def from_states(cls, state_means: Any, state_precisions: Any, state_index: Any,
                    windows: Windows = None, *, via: Any = None, obstacles: Any = None,
                    prefix: Any = None) -> TrajectoryDistribution:
        """From N state means (N, K·m), precisions (N, K·m, K·m) or (N, K·m) and the
        state of every feature frame (F,); ``via``: :class:`ViaPoint` conditions
        (in the trajectory's coordinates); ``obstacles``: :class:`Obstacle` balls
        every frame not fixed by ``via`` keeps out of; ``prefix`` (k, d): the
        first d coordinates of frames 0 .. k-1 fixed, the part of a motion
        already executed (re-planning; docs/constraints.md)."""
        fn = "mlpg_states"
        w, mu, p, q, diagonal = _states_input(state_means, state_precisions, state_index,
                                              windows, fn)
        T, m = q.shape[0] + 2 * w.max_half_width, mu.shape[1] // w.count
        cond = _conditions(via, T, m, w, fn)
        if prefix is not None:
            cond = _with_prefix(cond, prefix, T, m, fn)
        obs = _obstacle_list(obstacles, fn, m)
        make = functools.partial(_make_system, _core.TrajectorySystem.from_states,
                                 (w, mu, p, q, diagonal), cond)
        if not obs:
            return cls(make(None), w)
        sys, rounds = _keep_clear(make, cond, obs, T, m, w, mu, p, q, diagonal, fn)
        out = cls(sys, w)
        out.clearance_rounds = rounds
        return out

    @property
    def mean(self) -> np.ndarray:
        """x̂ (T, m), the maximum-likelihood trajectory (read-only)."""
        return self._mean

    @property
    def num_positions(self) -> int:
        """T = F + 2L'."""
        return self._system.num_positions

    @property
    def dim(self) -> int:
        """m, the dimension of a position."""
        return self._system.dim

    @property
    def windows(self) -> DeltaWindows:
        return self._windows

    def covariance_blocks(self) -> np.ndarray:
        """(T, m, m): the diagonal blocks of ``(Wᵀ P W)⁻¹``, the covariance of each
        position (selected inverse of the banded factor, O(T m³))."""
        return self._system.covariance_blocks()

    def std(self) -> np.ndarray:
        """(T, m): the standard deviation of each coordinate of each position."""
        blocks = self.covariance_blocks()
        return np.sqrt(np.einsum("tii->ti", blocks))

    def sample(self, n: int = 1, seed: int | None = None) -> np.ndarray:
        """(n, T, m) trajectories drawn from ``N(x̂, (Wᵀ P W)⁻¹)``.

        With an integer ``seed`` (0 <= seed < 2**64) the draws are the same on
        every platform; ``None`` draws a fresh seed.
        """
        n = check_positive_int(n, "sample", "n", minimum=0)
        per_draw = 8 * self.num_positions * self.dim  # bytes of one (T, m) float64 trajectory
        most = _physical_memory() // max(per_draw, 1)
        if n > most:
            fail("sample", "n", f"at most {most} trajectories (n x {self.num_positions} x "
                 f"{self.dim} float64 values must fit in this machine's memory)", str(n)[:40])
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1, np.uint64)[0])
        elif isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
            fail("sample", "seed", "an integer in [0, 2**64) or None", repr(seed), TypeError)
        elif not 0 <= int(seed) < 2**64:
            fail("sample", "seed", "an integer in [0, 2**64) or None", str(seed))
        return self._system.sample(n, int(seed))

    def __repr__(self) -> str:
        return (f"TrajectoryDistribution(num_positions={self.num_positions}, dim={self.dim}, "
                f"windows={self._windows!r})")


def _make_system(build, args, cond, lin):
    if lin is None:
        return build(*args, **cond)
    extra = {} if lin[3] is None else {"lin_curvature": lin[3], "lin_center": lin[4]}
    return build(*args, **cond, lin_position=lin[0], lin_coef=lin[1], lin_value=lin[2], **extra)


def _conditions(via: Any, T: int, m: int, w: DeltaWindows, function: str) -> dict[str, Any]:
    items = _via_list(via, function)
    for n, v in enumerate(items):
        if v.frame != "world":
            fail(function, "via", "via-points in the trajectory's coordinates (frame "
                 "'world'; 'verb' is for VerbModel.generate)", f"frame {v.frame!r} in "
                 f"via-point {n}")
    return conditions_arrays(items, T, m, w, function)


def _with_prefix(cond: dict[str, Any], prefix: Any, T: int, m: int,
                 function: str) -> dict[str, Any]:
    """``cond`` with the first d coordinates of frames 0 .. k-1 fixed to
    ``prefix`` (k, d)."""
    x = as_array(prefix, function, "prefix", ndim=2)
    k, d = x.shape
    if not (1 <= k <= T and 1 <= d <= m):
        fail(function, "prefix", f"(k, d) positions with 1 <= k <= {T} and 1 <= d <= {m}",
             f"shape {x.shape}")
    idx = np.empty((k * d, 3), dtype=np.int64)
    idx[:, 0] = np.repeat(np.arange(k), d)
    idx[:, 1] = 0
    idx[:, 2] = np.tile(np.arange(d), k)
    out = dict(cond)
    if "eq_index" in cond:
        fixed = {(int(t), int(i)) for t, kk, i in cond["eq_index"] if kk == 0}
        clash = [(t, i) for t, i in fixed if t < k and i < d]
        if clash:
            fail(function, "prefix", "via-points after the executed prefix",
                 f"a position at frame {clash[0][0]}, which the prefix fixes")
        out["eq_index"] = np.vstack([cond["eq_index"], idx])
        out["eq_value"] = np.concatenate([cond["eq_value"], x.ravel()])
    else:
        out["eq_index"] = idx
        out["eq_value"] = x.ravel().copy()
    return out


def _physical_memory() -> int:
    """Bytes of physical memory (a generous fallback where it is not known)."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return 2**40


def precisions_from_covariances(covariances: Any) -> np.ndarray:
    """Precisions (inverse covariances) for :func:`mlpg` / :func:`mlpg_states`.

    ``covariances`` (S, d, d) full symmetric positive definite blocks (inverted
    through their Cholesky factors) or (S, d) diagonals (every entry > 0); the
    result has the same shape.
    """
    function = "precisions_from_covariances"
    c = as_array(covariances, function, "covariances", ndim=(2, 3))
    if c.ndim == 2:
        bad = np.argwhere(~(c > 0))
        if bad.size:
            i, j = (int(v) for v in bad[0])
            fail(function, "covariances", "diagonal variances > 0", f"{c[i, j]} at ({i}, {j})")
        return 1.0 / c
    if c.shape[1] != c.shape[2] or c.shape[1] == 0:
        fail(function, "covariances", "(S, d, d) square blocks or (S, d) diagonals",
             f"shape {c.shape}")
    scale = np.max(np.abs(c), axis=(1, 2), keepdims=True)
    asym = np.abs(c - np.swapaxes(c, 1, 2)) > 1e-10 * scale
    if np.any(asym):
        s = int(np.argwhere(asym.any(axis=(1, 2)))[0][0])
        fail(function, "covariances", "symmetric blocks", f"block {s} that is not symmetric")
    try:
        chol = np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        for s in range(c.shape[0]):
            try:
                np.linalg.cholesky(c[s])
            except np.linalg.LinAlgError:
                fail(function, "covariances", "positive definite blocks",
                     f"block {s}, which is not positive definite")
        raise
    # The kernels' test (cpp/src/spd.hpp): every pivot above 1e-12 of its
    # diagonal entry, so that a block singular to working precision is refused
    # whatever its last bits are.
    pivots = np.diagonal(chol, axis1=1, axis2=2) ** 2
    weak = ~(pivots > SPD_PIVOT_TOLERANCE * np.diagonal(c, axis1=1, axis2=2))
    if np.any(weak):
        s = int(np.argwhere(weak.any(axis=1))[0][0])
        fail(function, "covariances", "positive definite blocks",
             f"block {s}, which is not positive definite to working precision")
    eye = np.broadcast_to(np.eye(c.shape[1]), c.shape)
    linv = np.linalg.solve(chol, eye)
    p = np.swapaxes(linv, 1, 2) @ linv
    return 0.5 * (p + np.swapaxes(p, 1, 2))
