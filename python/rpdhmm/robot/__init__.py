"""Execute generated trajectories on a robot arm (SPEC §8).

The paper generates object trajectories in the 320 x 240 image plane of a
fixed camera recorded at 30 frame/s, and a Mitsubishi PA-10 (7 DOF) executes
them (Sugiura, Iwahashi, Kashioka, IROS 2011, Sec. II-B; the camera-to-world
transformation is fixed). This package is the robot side of that pipeline,
one module a step:

1. :mod:`~rpdhmm.robot.arm` -- :func:`load_robot`: the PA-10 (URDF shipped
   with rpdhmm) or, with the optional ``example-robot-data`` package, a
   Franka Panda or a UR5.
2. :mod:`~rpdhmm.robot.calibration` -- :class:`Calibration`: the fixed map
   from image coordinates (pixels, y up, SPEC §1) to metres in the robot base
   frame: a plane (scale, origin, axes, plane height) or a full 4x4
   homogeneous transform for 3-D data; stored as JSON
   (:func:`load_calibration`, :func:`save_calibration`). The default stands
   the image up in front of the arm (image y up); :func:`table_calibration`
   lays it on a table.
3. :mod:`~rpdhmm.robot.ik` -- :func:`solve_ik` / :func:`solve_ik_trajectory`:
   inverse kinematics with Pinocchio: tool position plus a tool orientation
   (gripper pointing down by default; along a path fixed or one per
   waypoint, for a generated 3-D pose), damped least squares with
   error-scaled (Levenberg-Marquardt) damping and a step cap, joint limits
   enforced at every iterate, a null-space pull toward a rest posture, warm
   starts along a trajectory and an explicit per-waypoint :class:`IKStatus`.
4. :mod:`~rpdhmm.robot.timing` -- :func:`check_velocity`: joint velocities
   of the 30 frame/s trajectory against the velocity limits, with a uniform
   slow-down when they exceed.
5. :mod:`~rpdhmm.robot.trajectory` -- :func:`plan_trajectory`: all of the
   above for one image trajectory or 3-D pose path, returning a :class:`JointTrajectory` that
   saves to CSV / NPZ; :func:`rpdhmm.plotting.plot_joints` and
   :func:`rpdhmm.plotting.plot_tool_path` draw it.

Every name is importable from ``rpdhmm.robot``. A :class:`Robot` owns one
``pinocchio.Data``; use one :class:`Robot` per thread. Importing the package
does not import matplotlib.
"""

from __future__ import annotations

from .arm import ROBOT_NAMES, Robot, RobotDataMissingError, load_robot
from .calibration import (
    CALIBRATION_NAMES,
    Calibration,
    default_calibration,
    load_calibration,
    named_calibration,
    save_calibration,
    table_calibration,
)
from .ik import (
    IKOptions,
    IKResult,
    IKStatus,
    TrajectoryIK,
    check_workspace,
    gripper_down,
    solve_ik,
    solve_ik_trajectory,
)
from .timing import DEFAULT_FPS as DEFAULT_FPS  # the frame rate (Sec. II-B), used by the CLI
from .timing import VelocityCheck, check_velocity
from .trajectory import (
    JointTrajectory,
    load_trajectory_csv,
    load_trajectory_npz,
    plan_trajectory,
    save_trajectory_csv,
    save_trajectory_npz,
)

__all__ = [
    "CALIBRATION_NAMES",
    "ROBOT_NAMES",
    "Calibration",
    "IKOptions",
    "IKResult",
    "IKStatus",
    "JointTrajectory",
    "Robot",
    "RobotDataMissingError",
    "TrajectoryIK",
    "VelocityCheck",
    "check_velocity",
    "check_workspace",
    "default_calibration",
    "gripper_down",
    "load_calibration",
    "load_robot",
    "load_trajectory_csv",
    "load_trajectory_npz",
    "named_calibration",
    "plan_trajectory",
    "save_calibration",
    "save_trajectory_csv",
    "save_trajectory_npz",
    "solve_ik",
    "solve_ik_trajectory",
    "table_calibration",
]

#: The robot's plots, now in :mod:`rpdhmm.plotting`; the old names work, with a
#: DeprecationWarning, for one release.
_MOVED_TO_PLOTTING = ("plot_joints", "plot_tool_path")


def __getattr__(name: str):
    if name in _MOVED_TO_PLOTTING:
        from .._moved import forward

        return forward("rpdhmm.robot", name, "rpdhmm.plotting")
    raise AttributeError(f"module 'rpdhmm.robot' has no attribute {name!r}")
