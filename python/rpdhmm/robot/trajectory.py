"""The whole pipeline and its outputs: :func:`plan_trajectory` turns a
generated image trajectory into a timed :class:`JointTrajectory`, which saves
to CSV and NPZ (the plots are :func:`rpdhmm.plotting.plot_joints` and
:func:`rpdhmm.plotting.plot_tool_path`)."""

from __future__ import annotations

import io
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._inputs import InputFileError, read_npz, read_text
from .._io import atomic_write
from . import _checks as check
from .arm import Robot
from .calibration import Calibration, default_calibration
from .ik import IKOptions, IKStatus, _check_robot, _PerWaypoint, _settings, _solve_path
from .timing import DEFAULT_FPS, _rate, check_velocity

__all__ = [
    "JointTrajectory",
    "load_trajectory_csv",
    "load_trajectory_npz",
    "plan_trajectory",
    "save_trajectory_csv",
    "save_trajectory_npz",
]


@dataclass(frozen=True)
class JointTrajectory(_PerWaypoint):
    """A timed joint trajectory that executes an image-plane trajectory.

    Attributes:
        robot_name, joint_names: which robot and joints the columns are.
        times: (T,) [s], after any slow-down (``time_scale``).
        q: (T, nq) joint positions [rad] (always inside ``lower``/``upper``).
        targets: (T, 3) target tool positions [m]; ``tool_positions`` the
            reached ones (forward kinematics of ``q``).
        status, position_error, orientation_error, iterations: per-waypoint
            IK outcome (see :class:`TrajectoryIK`).
        lower, upper, velocity_limits: the robot's limits.
        time_scale: the slow-down factor from :func:`check_velocity` (1: none).
        peak_velocity_ratio: max |qdot| / limit at the nominal frame rate.
    """

    robot_name: str
    joint_names: tuple[str, ...]
    times: np.ndarray
    q: np.ndarray
    targets: np.ndarray
    tool_positions: np.ndarray
    status: tuple[IKStatus, ...]
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    time_scale: float
    peak_velocity_ratio: float

    @property
    def within_limits(self) -> bool:
        return bool(np.all(self.q >= self.lower) and np.all(self.q <= self.upper))

    def velocities(self) -> np.ndarray:
        """(T-1, nq) segment velocities [rad/s] at ``times``."""
        return np.diff(self.q, axis=0) / np.diff(self.times)[:, None]


def plan_trajectory(
    robot: Robot,
    points: Any,
    calibration: Calibration | None = None,
    *,
    fps: float = DEFAULT_FPS,
    orientation: Any = "down",
    q_start: Any = None,
    options: IKOptions | None = None,
    velocity_margin: float = 1.0,
) -> JointTrajectory:
    """Turn a generated image trajectory into a timed joint trajectory.

    ``points`` is a generated trajectory x_1..x_T (SPEC §6, shape (T, 2) in
    pixels or (T, 3)) sampled at ``fps``; it is mapped to the robot with
    ``calibration`` (default :func:`default_calibration`), solved with
    :func:`solve_ik_trajectory` and timed with :func:`check_velocity`.
    Unreachable waypoints are flagged in ``status``; nothing is dropped.
    """
    function = "robot.plan_trajectory"
    cal = default_calibration() if calibration is None else calibration
    if not isinstance(cal, Calibration):
        check.reject(function, "calibration", "a Calibration", check.describe(cal), TypeError)
    targets = cal.to_robot(check.points(points, function, "points", (2, 3)))
    _check_robot(robot, function)
    r_target, opt, _, q_init = _settings(function, robot, orientation, options, None,
                                         ("q_start", q_start))
    fps, velocity_margin = _rate(fps, velocity_margin, function, "velocity_margin")
    ik = _solve_path(robot, targets, r_target, q_init, opt, 16, 0)
    timing = check_velocity(ik.q, robot.velocity_limits, fps=fps, margin=velocity_margin)
    tool = np.array([robot.tool_position(q) for q in ik.q])
    return JointTrajectory(
        robot_name=robot.name,
        joint_names=robot.joint_names,
        times=timing.times,
        q=ik.q,
        targets=ik.targets,
        tool_positions=tool,
        status=ik.status,
        position_error=ik.position_error,
        orientation_error=ik.orientation_error,
        iterations=ik.iterations,
        lower=robot.lower.copy(),
        upper=robot.upper.copy(),
        velocity_limits=robot.velocity_limits.copy(),
        time_scale=timing.factor,
        peak_velocity_ratio=timing.peak_ratio,
    )


def _check_traj(traj: Any, function: str) -> JointTrajectory:
    if not isinstance(traj, JointTrajectory):
        check.reject(function, "traj", "a JointTrajectory", check.describe(traj), TypeError)
    return traj


def save_trajectory_csv(traj: JointTrajectory, path: str | Path) -> None:
    """Write ``time`` and one column per joint (header = joint names), %.17g."""
    traj = _check_traj(traj, "robot.save_trajectory_csv")
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        _write_trajectory_csv_to(fh, traj)


def _write_trajectory_csv_to(fh, traj: JointTrajectory) -> None:
    """Write what :func:`save_trajectory_csv` writes to the open text file
    ``fh`` (``rpdhmm execute -o -`` writes standard output)."""
    traj = _check_traj(traj, "robot.save_trajectory_csv")
    header = ",".join(("time", *tuple(traj.joint_names)))
    table = np.column_stack([traj.times, traj.q])
    np.savetxt(fh, table, delimiter=",", header=header, comments="", fmt="%.17g")


def load_trajectory_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """Read a CSV written by :func:`save_trajectory_csv`: ``(times, q, joint_names)``.

    The path must be a regular file of at most :data:`rpdhmm.limits.MAX_INPUT_BYTES`."""
    path = Path(path)
    try:
        text = read_text(path, "joint trajectory CSV")
    except IsADirectoryError:
        raise ValueError(f"{path}: expected a joint trajectory CSV file, got a directory") \
            from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: expected a UTF-8 CSV file, got undecodable bytes ({exc})") \
            from None
    header = text.split("\n", 1)[0].strip().split(",")
    if len(header) < 2 or header[0] != "time":
        raise ValueError(f"{path}: expected a header 'time,<joint>,...', got "
                         f"{','.join(header)[:80]!r}")
    try:
        table = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path}: expected {len(header)} numeric columns per row ({exc})") from exc
    if table.shape[1] != len(header):
        raise ValueError(f"{path}: expected {len(header)} columns, got {table.shape[1]}")
    check.finite(table, check.InFile(path), None)
    return table[:, 0].copy(), table[:, 1:].copy(), tuple(header[1:])


_NPZ_ARRAYS = (
    "times",
    "q",
    "targets",
    "tool_positions",
    "position_error",
    "orientation_error",
    "iterations",
    "lower",
    "upper",
    "velocity_limits",
)


def save_trajectory_npz(traj: JointTrajectory, path: str | Path, *,
                        add_suffix: bool = True) -> None:
    """Write every field of a :class:`JointTrajectory` to an ``.npz`` file
    (atomically; ``.npz`` is appended to a name without it, as ``np.savez``
    does, unless ``add_suffix`` is false or ``path`` is an existing device or
    FIFO, which is written in place)."""
    traj = _check_traj(traj, "robot.save_trajectory_npz")
    arrays = {k: np.asarray(getattr(traj, k)) for k in _NPZ_ARRAYS}
    # np.savez's own rule for a file name: ".npz" is appended when missing.
    path = Path(path)
    if add_suffix and not path.name.endswith(".npz") and not _is_special(path):
        path = path.with_name(path.name + ".npz")
    with atomic_write(path) as fh:
        np.savez(
            fh,
            robot_name=np.array(traj.robot_name),
            joint_names=np.array(traj.joint_names),
            status=np.array([s.value for s in traj.status]),
            time_scale=np.array(traj.time_scale),
            peak_velocity_ratio=np.array(traj.peak_velocity_ratio),
            **arrays,
        )


def _is_special(path: Path) -> bool:
    """``path`` exists and is not a regular file (a device, a FIFO)."""
    try:
        return not stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def load_trajectory_npz(path: str | Path) -> JointTrajectory:
    """Read a file written by :func:`save_trajectory_npz`.

    The path must be a regular file of at most :data:`rpdhmm.limits.MAX_INPUT_BYTES`,
    and every array's header must fit in the archive (checked before reading it)."""
    import zipfile
    import zlib

    path = Path(path)
    try:
        f = read_npz(path, "joint trajectory .npz")
    except (FileNotFoundError, InputFileError):
        raise
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error, ValueError) as exc:
        raise ValueError(f"{path}: expected a trajectory .npz written by save_trajectory_npz, "
                         f"got a file that cannot be read as one ({type(exc).__name__}: "
                         f"{exc})"[:300]) from None
    if not isinstance(f, dict):
        raise ValueError(f"{path}: expected a trajectory .npz archive, got a .npy array")
    need = set(_NPZ_ARRAYS) | {
        "robot_name",
        "joint_names",
        "status",
        "time_scale",
        "peak_velocity_ratio",
    }
    missing = sorted(need - set(f))
    if missing:
        raise ValueError(
            f"{path}: expected a trajectory .npz with {sorted(need)}, missing {missing}"
        )
    try:
        status = tuple(IKStatus(str(s)) for s in f["status"])
    except ValueError as exc:
        raise ValueError(f"{path}: unknown IK status ({exc})") from exc
    return JointTrajectory(
        robot_name=str(f["robot_name"]),
        joint_names=tuple(str(n) for n in f["joint_names"]),
        status=status,
        time_scale=float(f["time_scale"]),
        peak_velocity_ratio=float(f["peak_velocity_ratio"]),
        **{k: np.array(f[k]) for k in _NPZ_ARRAYS},
    )
