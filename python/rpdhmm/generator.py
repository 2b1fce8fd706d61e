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

A system that does not determine every position (e.g. delta windows without a
static one, or fewer feature frames than the windows need) raises
``ValueError`` instead of returning NaN.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, Optional, Union

import numpy as np

from . import _core
from ._validation import as_array, check_positive_int, fail
from .delta import DeltaWindows, as_windows

__all__ = [
    "TrajectoryDistribution",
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
    def from_frames(cls, means: Any, precisions: Any,
                    windows: Windows = None) -> TrajectoryDistribution:
        """From per-frame means (F, K·m) and precisions (F, K·m, K·m) or (F, K·m)."""
        w, mu, p, diagonal = _frames_input(means, precisions, windows, "mlpg")
        return cls(_core.TrajectorySystem.from_frames(w, mu, p, diagonal), w)

    @classmethod
    def from_states(cls, state_means: Any, state_precisions: Any, state_index: Any,
                    windows: Windows = None) -> TrajectoryDistribution:
        """From N state means (N, K·m), precisions (N, K·m, K·m) or (N, K·m) and the
        state of every feature frame (F,)."""
        w, mu, p, q, diagonal = _states_input(state_means, state_precisions, state_index,
                                              windows, "mlpg_states")
        return cls(_core.TrajectorySystem.from_states(w, mu, p, q, diagonal), w)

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
