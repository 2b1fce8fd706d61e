"""Evaluation measures of the paper (Sec. VI).

The generation error (eq. 16) compares a generated trajectory with a
demonstrated one of possibly different length: the generated one is resampled
(linearly, on normalised time) to the demonstration's T frames and the mean
Euclidean distance per frame is returned.
"""

from __future__ import annotations

import numpy as np

from . import limits
from ._validation import as_trajectory, fail

__all__ = ["generation_error", "resample"]


def resample(x: np.ndarray, n_frames: int) -> np.ndarray:
    """Resample a (T, m) trajectory to ``n_frames`` frames by linear
    interpolation on normalised time ``t / (T - 1)``.

    The result holds at most :data:`rpdhmm.limits.MAX_ARRAY_ELEMENTS` numbers
    (``n_frames * m``); a larger request is refused before anything is
    allocated."""
    x = as_trajectory(x, "resample", "x")
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 1:
        fail("resample", "n_frames", "an integer >= 1", repr(n_frames))
    m = x.shape[1]
    if int(n_frames) * m > limits.MAX_ARRAY_ELEMENTS:
        fail("resample", "n_frames",
             f"at most {limits.MAX_ARRAY_ELEMENTS // m} frames for m = {m} (what fits in "
             f"rpdhmm.limits.MAX_ARRAY_ELEMENTS = {limits.MAX_ARRAY_ELEMENTS} numbers, "
             f"{limits.MAX_ARRAY_ELEMENTS * 8 // 2**20} MiB)", str(n_frames))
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
