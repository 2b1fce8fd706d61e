"""Timing: joint speeds of a sampled trajectory against the velocity limits.

The generated trajectories have the demonstrations' 30 frame/s timing
(Sugiura et al., IROS 2011, Sec. II-B); :func:`check_velocity` slows one down
uniformly when a joint would exceed its limit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _checks as check

__all__ = ["DEFAULT_FPS", "VelocityCheck", "check_velocity"]

#: Frame rate of the paper's recordings and generated trajectories (Sec. II-B).
DEFAULT_FPS = 30.0


@dataclass(frozen=True)
class VelocityCheck:
    """Joint speeds of a sampled trajectory against the limits.

    Velocities are the finite differences between consecutive samples, i.e.
    the speeds of the piecewise-linear joint path through them.

    Attributes:
        times: (T,) sample times [s] after scaling (``factor`` x nominal).
        velocities: (T-1, nq) segment velocities [rad/s] after scaling.
        limits: (nq,) the speed limits used [rad/s].
        peak_ratio: max over joints and segments of |qdot| / limit at the
            nominal frame rate (> 1: the limits were exceeded).
        factor: time stretch applied (1: none); the scaled trajectory peaks at
            ``margin`` x the limit.
    """

    times: np.ndarray
    velocities: np.ndarray
    limits: np.ndarray
    peak_ratio: float
    factor: float

    @property
    def exceeded(self) -> bool:
        """True when the nominal timing violated a limit."""
        return self.peak_ratio > 1.0


def check_velocity(
    q: Any,
    velocity_limits: Any,
    *,
    fps: float = DEFAULT_FPS,
    margin: float = 1.0,
) -> VelocityCheck:
    """Check joint speeds at ``fps`` and slow the trajectory down if needed.

    The generated trajectory has the demonstrations' 30 frame/s timing
    (Sec. II-B). When a joint would exceed ``margin`` x its limit, every
    sample time is multiplied by one factor (uniform time scaling, the path
    is unchanged) so that the fastest joint runs exactly at ``margin`` x its
    limit.

    Args:
        q: (T, nq) joint positions.
        velocity_limits: (nq,) or a number [rad/s] (e.g. ``robot.velocity_limits``).
        fps: nominal sample rate [1/s].
        margin: fraction of the limits to use, in (0, 1].
    """
    function = "robot.check_velocity"
    q = check.float_array(q, function, "q")
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] < 1:
        check.reject(function, "q", "shape (T, nq) with T >= 1", f"shape {q.shape}")
    check.finite(q, function, "q")
    limits = check.limits(velocity_limits, function, "velocity_limits", q.shape[1])
    fps, margin = _rate(fps, margin, function, "margin")
    dt = 1.0 / fps
    qdot = np.diff(q, axis=0) / dt
    peak = float((np.abs(qdot) / limits).max()) if len(qdot) else 0.0
    factor = max(1.0, peak / margin)
    times = np.arange(len(q)) * dt * factor
    return VelocityCheck(times, qdot / factor, limits, peak, factor)


def _rate(fps: Any, margin: Any, function: str, margin_name: str) -> tuple[float, float]:
    """The checked sample rate and velocity margin of a timing."""
    fps = check.positive(fps, function, "fps")
    margin = check.positive(margin, function, margin_name)
    if margin > 1:
        check.reject(function, margin_name, "a value in (0, 1]", repr(margin))
    return fps, margin
