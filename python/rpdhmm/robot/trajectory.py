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

from .. import orientation as quat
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
        target_orientations: (T, 4) target tool orientations in the base
            frame, unit quaternions (w, x, y, z), w >= 0, when the orientation
            was given per waypoint (the data's orientations mapped by the
            calibration, times ``tool_offset``); ``tool_orientations`` the
            reached ones (forward kinematics of ``q``, in the hemisphere of
            the target). Both None when the orientation was fixed or
            position only.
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
    target_orientations: np.ndarray | None = None
    tool_orientations: np.ndarray | None = None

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
    tool_offset: Any = None,
    q_start: Any = None,
    options: IKOptions | None = None,
    velocity_margin: float = 1.0,
) -> JointTrajectory:
    """Turn a generated image trajectory into a timed joint trajectory.

    ``points`` is a generated trajectory x_1..x_T (SPEC §6, shape (T, 2) in
    pixels or (T, 3)) sampled at ``fps``; it is mapped to the robot with
    ``calibration`` (default :func:`default_calibration` of the points'
    dimension: the vertical image plane for (T, 2), the table map, third
    axis up, for (T, 3)), solved with
    :func:`solve_ik_trajectory` and timed with :func:`check_velocity`.
    Unreachable waypoints are flagged in ``status``; nothing is dropped.

    ``orientation`` is the tool's: fixed in the base frame (``"down"``,
    ``None`` for position only, or a 3x3 rotation), or a generated pose's
    orientation per waypoint, (T, 4) unit quaternions (w, x, y, z) or (T, 3,
    3) rotations, in the same world as ``points``. A sequence is turned into
    the base frame by the calibration's rotation
    (:meth:`Calibration.rotation`; scale and origin move positions only) and
    composed with ``tool_offset`` (a 3x3 rotation, default identity: the
    tool's axes in the held object's axes), so the tool target at waypoint t
    is ``C R_t tool_offset``; IK then tracks position and orientation at
    every waypoint. An orientation sequence needs 3-D points: an
    image-plane trajectory has no orientation in space.
    """
    function = "robot.plan_trajectory"
    data = check.points(points, function, "points", (2, 3))
    cal = default_calibration(data.shape[1]) if calibration is None else calibration
    if not isinstance(cal, Calibration):
        check.reject(function, "calibration", "a Calibration", check.describe(cal), TypeError)
    targets = cal.to_robot(data)
    _check_robot(robot, function)
    r_target, opt, _, q_init = _settings(function, robot, orientation, options, None,
                                         ("q_start", q_start), len(targets))
    per_waypoint = r_target is not None and r_target.ndim == 3
    if per_waypoint and data.shape[1] == 2:
        check.reject(function, "orientation", "a fixed orientation ('down', None or a 3x3 "
                     "rotation) with 2-D points (an image-plane trajectory has no orientation "
                     "in space; give (T, 3) points)",
                     f"one per waypoint with points of shape {data.shape}")
    if tool_offset is not None:
        if not per_waypoint:
            check.reject(function, "tool_offset", "None with a fixed orientation (it places a "
                         "per-waypoint orientation in the gripper)", "a rotation")
        offset = check.rotation(tool_offset, function, "tool_offset")
    fps, velocity_margin = _rate(fps, velocity_margin, function, "velocity_margin")
    if per_waypoint:
        r_target = cal._rotation(function, "calibration") @ r_target
        if tool_offset is not None:
            r_target = r_target @ offset
    ik = _solve_path(robot, targets, r_target, q_init, opt, 16, 0, function)
    timing = check_velocity(ik.q, robot.velocity_limits, fps=fps, margin=velocity_margin)
    tool = np.array([robot.tool_position(q) for q in ik.q])
    reached = None
    if per_waypoint:
        rot = np.array([robot.tool_pose(q)[:3, :3] for q in ik.q])
        reached = quat.align_hemisphere(quat.from_matrix(rot, function), ik.target_orientations)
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
        target_orientations=ik.target_orientations,
        tool_orientations=reached,
    )


def _check_traj(traj: Any, function: str) -> JointTrajectory:
    if not isinstance(traj, JointTrajectory):
        check.reject(function, "traj", "a JointTrajectory", check.describe(traj), TypeError)
    return traj


#: the CSV columns of :attr:`JointTrajectory.target_orientations`
_CSV_ORIENTATION = ("target_qw", "target_qx", "target_qy", "target_qz")


def save_trajectory_csv(traj: JointTrajectory, path: str | Path) -> None:
    """Write ``time`` and one column per joint (header = joint names), %.17g;
    a trajectory with target orientations adds the columns ``target_qw,
    target_qx, target_qy, target_qz`` (unit quaternion, base frame)."""
    traj = _check_traj(traj, "robot.save_trajectory_csv")
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        _write_trajectory_csv_to(fh, traj)


def _write_trajectory_csv_to(fh, traj: JointTrajectory) -> None:
    """Write what :func:`save_trajectory_csv` writes to the open text file
    ``fh`` (``rpdhmm execute -o -`` writes standard output)."""
    traj = _check_traj(traj, "robot.save_trajectory_csv")
    columns = ("time", *tuple(traj.joint_names))
    arrays = [traj.times, traj.q]
    if traj.target_orientations is not None:
        columns += _CSV_ORIENTATION
        arrays.append(traj.target_orientations)
    header = ",".join(columns)
    table = np.column_stack(arrays)
    np.savetxt(fh, table, delimiter=",", header=header, comments="", fmt="%.17g")


def load_trajectory_csv(path: str | Path, *, orientations: bool = False) -> tuple:
    """Read a CSV written by :func:`save_trajectory_csv`: ``(times, q, joint_names)``,
    and with ``orientations`` also the (T, 4) target orientations (None when
    the file has no ``target_q*`` columns): ``(times, q, joint_names,
    target_orientations)``.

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
    n_joint = len(header)
    quats = None
    if tuple(header[-4:]) == _CSV_ORIENTATION:
        n_joint -= 4
        quats = table[:, n_joint:].copy()
        if len(header) < 6:
            raise ValueError(f"{path}: expected joint columns before {list(_CSV_ORIENTATION)}, "
                             "got none")
        norm = np.linalg.norm(quats, axis=1)
        if np.abs(norm - 1.0).max() > 1e-6:
            i = int(np.argmax(np.abs(norm - 1.0)))
            raise ValueError(f"{path}: columns {list(_CSV_ORIENTATION)}: expected unit "
                             f"quaternions, got |q| = {norm[i]:.9g} in row {i + 1}")
    out = (table[:, 0].copy(), table[:, 1:n_joint].copy(), tuple(header[1:n_joint]))
    return (*out, quats) if orientations else out


#: the version of the .npz layout; version 1 (no ``format_version`` entry)
#: had no orientation arrays and is still read
_NPZ_VERSION = 2
#: arrays a version-2 file has when the trajectory has them
_NPZ_OPTIONAL = ("target_orientations", "tool_orientations")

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
    arrays.update({k: np.asarray(getattr(traj, k)) for k in _NPZ_OPTIONAL
                   if getattr(traj, k) is not None})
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
            format_version=np.array(_NPZ_VERSION),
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
    version = int(f["format_version"]) if "format_version" in f else 1
    if version not in (1, _NPZ_VERSION):
        raise ValueError(f"{path}: expected format_version 1 or {_NPZ_VERSION}, got {version}")
    optional = {k: np.array(f[k]) if k in f else None for k in _NPZ_OPTIONAL}
    for k, v in optional.items():
        if v is not None and v.shape != (len(f["times"]), 4):
            raise ValueError(f"{path}: expected {k} of shape ({len(f['times'])}, 4), got "
                             f"shape {v.shape}")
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
        **optional,
    )
