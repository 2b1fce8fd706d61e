"""Delta windows and features (paper eq. 3-6, 22).

A feature frame stacks the position and its delta parameters,
``xi_t = [x_t, Δ¹x_t, Δ²x_t]`` with ``Δᵏx_t = Σ_τ wᵏ(τ) x_{t+τ}`` (eq. 4); the
paper's windows are ``(1)``, ``(-1/2, 0, 1/2)`` and ``(1/4, -1/2, 1/4)``
(eq. 5-6). Features exist only where every window fits inside the sequence:
frames ``L' .. T-1-L'`` (0-based) with ``L' = max_k L(k)`` (eq. 19-21), in
training and generation alike.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import _core
from ._validation import as_trajectory, fail

__all__ = ["DeltaWindows", "STANDARD_WINDOWS", "as_windows", "features"]

DeltaWindows = _core.DeltaWindows

#: The paper's windows (eq. 5-6).
STANDARD_WINDOWS: tuple[tuple[float, ...], ...] = ((1.0,), (-0.5, 0.0, 0.5), (0.25, -0.5, 0.25))


def as_windows(windows: DeltaWindows | Sequence[Sequence[float]] | None) -> DeltaWindows:
    """A :class:`DeltaWindows` from a list of windows (``None``: the paper's)."""
    if windows is None:
        return DeltaWindows.standard()
    if isinstance(windows, DeltaWindows):
        return windows
    try:
        lists = [[float(c) for c in w] for w in windows]
    except TypeError:
        fail("DeltaWindows", "windows", "a list of lists of coefficients",
             f"{type(windows).__name__}", TypeError)
    return DeltaWindows(lists)


def features(x: np.ndarray, windows: DeltaWindows | Sequence[Sequence[float]] | None = None):
    """Features ``ξ = W x`` of a (T, m) trajectory: an array (T - 2L', K·m) whose
    row i is frame ``L' + i`` and whose column block k holds ``Δᵏx`` (eq. 3-4)."""
    w = as_windows(windows)
    x = as_trajectory(x, "features", "x", min_frames=2 * w.max_half_width + 1)
    return w.features(x)
