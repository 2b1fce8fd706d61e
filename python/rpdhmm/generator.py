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
import math
import os
import re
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

    With the banded solver the band storage (O(T m²) doubles) is kept on the calling
    thread for its next ``mlpg`` or ``mlpg_states`` call instead of being
    freed (not above 1 GiB; the kernel may reclaim it while it is unused).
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

    With the banded solver the band storage (O(T m²) doubles) is kept on the calling
    thread for its next ``mlpg`` or ``mlpg_states`` call instead of being
    freed (not above 1 GiB; the kernel may reclaim it while it is unused).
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
    eq_i: list[int] = []  # flat [position, window, coordinate] triples
    eq_v: list[float] = []
    soft = []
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
            d = vec.shape[0]
            if d > m:
                what = "position" if k == 0 else "velocity"
                fail(function, "via", f"a {what} of at most {m} coordinates (the "
                     f"trajectory's dimension)", f"{d} in via-point {n}")
            L = half[k]
            if not L <= t < T - L:
                fail(function, "via", f"a velocity at a frame in [{L}, {T - L}) (the velocity "
                     f"window needs the frames around it)", f"time {v.time} in via-point {n}")
            if cov is None:
                for i in range(d):
                    eq_i += (t, k, i)
                eq_v += vec.tolist()
            else:
                soft.append((t, k, vec, getattr(v, "_position_precision" if k == 0 else
                                                "_velocity_precision")))
    out: dict[str, Any] = {}
    if eq_i:  # flat lists convert to arrays faster than lists of tuples
        out["eq_index"] = np.array(eq_i, dtype=np.int64).reshape(-1, 3)
        out["eq_value"] = np.array(eq_v)
    if soft:
        mu = np.zeros((len(soft), m))
        prec = np.zeros((len(soft), m, m))
        for n, (_, _, vec, p) in enumerate(soft):
            d = len(vec)
            mu[n, :d] = vec
            prec[n, :d, :d] = p
        out["g_index"] = np.array([(t, k) for t, k, _, _ in soft], dtype=np.int64)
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


#: Most changes of the held set (and most steps while one set is held) of a
#: generation with obstacles.
MAX_CLEARANCE_ROUNDS = 200
#: A held set is kept until no frame moved more than this in a step
#: (relative to the trajectory's largest coordinate).
CLEARANCE_TOLERANCE = 1e-9


def _obstacle_list(obstacles: Any, function: str, m: int) -> list[Obstacle]:
    items = _items(obstacles, Obstacle, function, "obstacles")
    for i, o in enumerate(items):
        if o.center.shape[0] > m:
            fail(function, "obstacles", f"obstacle centres of at most {m} coordinates",
                 f"{o.center.shape[0]} in obstacle {i}")
    return items


def _keep_clear(keep, args, cond, obstacles, m):
    """C++ ``TrajectorySystem::keep_clear`` (docs/constraints.md) on ``args``
    with the conditions ``cond``: the system, its rounds and held frames.
    Messages name an obstacle by its name where it has one."""
    centers = np.zeros((len(obstacles), m))
    dims = np.empty(len(obstacles), dtype=np.int64)
    for j, ob in enumerate(obstacles):
        dims[j] = ob.center.shape[0]
        centers[j, :dims[j]] = ob.center
    radii = np.array([ob.radius for ob in obstacles])
    try:
        return keep(*args, centers, dims, radii, **cond, max_rounds=MAX_CLEARANCE_ROUNDS,
                    tolerance=CLEARANCE_TOLERANCE)
    except ValueError as err:
        def named(match):
            ob = obstacles[int(match.group(1))]
            return f"obstacle {ob.name!r}" if ob.name else match.group(0)

        raise ValueError(re.sub(r"obstacle (\d+)", named, str(err))) from None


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
                    via: Any = None, obstacles: Any = None) -> TrajectoryDistribution:
        """From per-frame means (F, K·m) and precisions (F, K·m, K·m) or (F, K·m);
        ``via``: :class:`ViaPoint` conditions (in the trajectory's coordinates);
        ``obstacles``: :class:`Obstacle` balls, as for :meth:`from_states`."""
        fn = "mlpg"
        w, mu, p, diagonal = _frames_input(means, precisions, windows, fn)
        m = mu.shape[1] // w.count
        cond = _conditions(via, mu.shape[0] + 2 * w.max_half_width, m, w, fn)
        obs = _obstacle_list(obstacles, fn, m)
        if not obs:
            return cls(_core.TrajectorySystem.from_frames(w, mu, p, diagonal, **cond), w)
        return cls._cleared(_core.TrajectorySystem.keep_clear_frames, (w, mu, p, diagonal),
                            cond, obs, m, w)

    #: banded solves the obstacles took (0 without obstacles)
    clearance_rounds: int = 0
    #: (h, 2) [obstacle, frame]: the frames held on an obstacle's surface
    clearance_held: np.ndarray = np.zeros((0, 2), dtype=np.int64)

    @classmethod
    def _cleared(cls, keep, args, cond, obs, m, w) -> TrajectoryDistribution:
        sys, rounds, held = _keep_clear(keep, args, cond, obs, m)
        out = cls(sys, w)
        out.clearance_rounds = int(rounds)
        held.flags.writeable = False
        out.clearance_held = held
        return out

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
        if not obs:
            return cls(_core.TrajectorySystem.from_states(w, mu, p, q, diagonal, **cond), w)
        return cls._cleared(_core.TrajectorySystem.keep_clear_states, (w, mu, p, q, diagonal),
                            cond, obs, m, w)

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
