"""The arms: a :class:`Robot` ready for inverse kinematics and :func:`load_robot`.

The PA-10 (7 DOF) of the paper's experiments (Sugiura et al., IROS 2011,
Sec. II-B) ships with rpdhmm (``rpdhmm/robots/pa10.urdf``); the Franka Panda
and the UR5 come from the optional ``example-robot-data`` package. A
:class:`Robot` owns one ``pinocchio.Data``; use one per thread.
"""

from __future__ import annotations

import importlib.metadata
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

try:
    import pinocchio as pin
except ImportError as exc:  # pragma: no cover - exercised only without pin
    raise ImportError('rpdhmm.robot needs Pinocchio, which is not installed: '
                      'pip install "rpdhmm[robot]"') from exc

from .. import robots as _robots
from . import _checks as check

__all__ = ["ROBOT_NAMES", "Robot", "RobotDataMissingError", "load_robot"]

#: Robots :func:`load_robot` knows. ``pa10`` ships with rpdhmm; the others
#: come from the optional ``example-robot-data`` package.
ROBOT_NAMES = ("pa10", "panda", "ur5")

_TWO_PI = 2.0 * math.pi
_LOAD = "robot.load_robot"


class RobotDataMissingError(ImportError):
    """An optional robot model package is not installed."""


@dataclass(eq=False)
class Robot:
    """A fixed-base serial arm ready for inverse kinematics.

    Attributes:
        name: robot name (``"pa10"``, ``"panda"``, ``"ur5"`` or the URDF's).
        model, data: the Pinocchio model and its (single) data.
        tool_frame: name of the tool frame; ``tool_frame_id`` its index.
        joint_names: the ``nq`` actuated joints, in configuration order.
        lower, upper: joint position limits [rad] (from the URDF).
        velocity_limits: joint speed limits [rad/s].
        rest: rest posture [rad], the target of the IK null-space pull.
        source: where the URDF came from.
    """

    name: str
    model: Any
    data: Any
    tool_frame: str
    tool_frame_id: int
    joint_names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity_limits: np.ndarray
    rest: np.ndarray
    source: str
    reach: float = field(init=False)
    base_point: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.base_point, self.reach = _reach_bound(self.model, self.tool_frame_id)

    @property
    def full_turn(self) -> np.ndarray:
        """(nq,) bool: revolute joints whose range spans at least 2 pi."""
        return (self.upper - self.lower) >= _TWO_PI

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    def check_configuration(self, q: Any, name: str = "q", *,
                            function: str = "robot.Robot.check_configuration") -> np.ndarray:
        """Return ``q`` as a float vector of length ``nq`` or raise ValueError
        (TypeError for what is not an array of numbers); the message names
        ``function`` and the argument ``name``."""
        return check.vector(q, function, name, self.nq)

    def within_limits(self, q: Any) -> bool:
        """True when ``q`` lies inside the position limits (inclusive)."""
        q = self.check_configuration(q, function="robot.Robot.within_limits")
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def tool_pose(self, q: Any) -> np.ndarray:
        """Forward kinematics: 4x4 pose of the tool frame in the base frame."""
        q = self.check_configuration(q, function="robot.Robot.tool_pose")
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[self.tool_frame_id].homogeneous)

    def tool_position(self, q: Any) -> np.ndarray:
        """Forward kinematics: tool frame origin [m] in the base frame."""
        return self.tool_pose(q)[:3, 3].copy()

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """Uniform random configuration inside the limits shrunk by ``margin`` rad."""
        lo, hi = self.lower + margin, self.upper - margin
        return rng.uniform(lo, hi)


def _reach_bound(model: Any, tool_frame_id: int) -> tuple[np.ndarray, float]:
    """Origin of the first joint and an upper bound of the tool's distance to it.

    The bound is the sum of the lengths of the joint placements after the
    first joint plus the tool frame's offset from its joint: no configuration
    can put the tool farther away from the first joint's origin.
    """
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    base = np.array(data.oMi[1].translation)
    length = sum(
        float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(2, model.njoints)
    )
    frame = model.frames[tool_frame_id]
    length += float(np.linalg.norm(frame.placement.translation))
    return base, length


# rest postures: the PA-10's puts the tool at (0.657, 0, 0.226) m pointing
# straight down (upper arm 45 deg forward, elbow 90 deg, wrist 45 deg);
# the Panda's is example-robot-data's SRDF "default" state; the UR5's is the
# usual "tool down" home posture.
_PA10_REST = np.array([0.0, np.pi / 4, 0.0, np.pi / 2, 0.0, np.pi / 4, 0.0])
_PANDA_REST = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])
_UR5_REST = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])

_ERD_FILES = {
    "panda": ("robots/panda_description/urdf/panda.urdf", "panda_hand_tcp", _PANDA_REST),
    "ur5": ("robots/ur_description/urdf/ur5_robot.urdf", "tool0", _UR5_REST),
}


def _example_robot_data_urdf(name: str) -> Path:
    """Path of a URDF inside the installed ``example-robot-data`` package.

    The package (versions 5 and 6 on PyPI) installs its models under
    ``cmeel.prefix/share/example-robot-data``; the loader module of
    ``example-robot-data-loaders`` is not needed.
    """
    suffix = _ERD_FILES[name][0]
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise RobotDataMissingError(
            f"robot {name!r} needs the optional package example-robot-data; "
            "install it with: pip install example-robot-data "
            "(or pip install 'rpdhmm[robots]')"
        ) from exc
    for f in dist.files or ():
        if str(f).replace("\\", "/").endswith(suffix):
            path = Path(dist.locate_file(f))
            if path.is_file():
                return path
    raise RobotDataMissingError(
        f"robot {name!r}: example-robot-data {dist.version} is installed but holds no "
        f"file ending in {suffix!r}; reinstall it with: "
        "pip install --force-reinstall example-robot-data"
    )


def _make_robot(
    name: str,
    model: Any,
    tool_frame: str,
    rest: np.ndarray,
    source: str,
    velocity_limits: Any,
) -> Robot:
    if model.nq != model.nv:
        raise ValueError(
            f"robot {name!r}: expected only revolute/prismatic joints (nq == nv), "
            f"got nq = {model.nq}, nv = {model.nv}"
        )
    if not model.existFrame(tool_frame):
        frames = [f.name for f in model.frames]
        raise ValueError(f"robot {name!r}: no frame named {tool_frame!r}; frames are {frames}")
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
        raise ValueError(
            f"robot {name!r}: expected finite position limits with lower < upper, "
            f"got lower {lower.tolist()}, upper {upper.tolist()}"
        )
    if velocity_limits is None:
        vel = np.array(model.velocityLimit, dtype=float)
        if not np.all(np.isfinite(vel) & (vel > 0)):
            raise ValueError(
                f"robot {name!r}: the URDF gives no usable velocity limits "
                f"({vel.tolist()}); pass velocity_limits="
            )
    else:
        vel = check.limits(velocity_limits, _LOAD, "velocity_limits", model.nq)
    rest = np.clip(np.asarray(rest, dtype=float), lower, upper)
    names = tuple(model.names[j] for j in range(1, model.njoints))
    return Robot(
        name=name,
        model=model,
        data=model.createData(),
        tool_frame=tool_frame,
        tool_frame_id=int(model.getFrameId(tool_frame)),
        joint_names=names,
        lower=lower,
        upper=upper,
        velocity_limits=vel,
        rest=rest,
        source=source,
    )


#: what ``load_robot``'s ``tool_offset`` may be
_TOOL_OFFSET = ("a distance [m] >= 0 along the tool's z axis, or the tool's pose in the robot's "
                "tool frame: (x, y, z) [m] or (x, y, z, qw, qx, qy, qz)")


def _tool_offset(value: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """``load_robot``'s ``tool_offset`` as (rotation, translation) of the tool
    in the robot's tool frame; None for no offset (zero, or the identity)."""
    from .. import orientation as quat

    if np.ndim(value) == 0:
        if isinstance(value, np.ndarray):
            value = value.item()
        length = check.nonnegative(value, _LOAD, "tool_offset")
        if length == 0:
            return None
        return np.eye(3), np.array([0.0, 0.0, length])
    arr = check.float_array(value, _LOAD, "tool_offset")
    if arr.shape not in ((3,), (7,)):
        check.reject(_LOAD, "tool_offset", _TOOL_OFFSET, f"shape {arr.shape}")
    check.finite(arr, _LOAD, "tool_offset")
    rotation = np.eye(3)
    if arr.shape == (7,):
        norm = float(np.linalg.norm(arr[3:]))
        if abs(norm - 1.0) > quat.UNIT_TOLERANCE:
            check.reject(_LOAD, "tool_offset", "a unit quaternion (qw, qx, qy, qz) after x, y, z "
                         f"(|q| within {quat.UNIT_TOLERANCE:g} of 1)", f"|q| = {norm:.9g}")
        rotation = quat.to_matrix(arr[3:] / norm)
    if not arr[:3].any() and np.array_equal(rotation, np.eye(3)):
        return None
    return rotation, arr[:3].copy()


def load_robot(
    name: str = "pa10",
    *,
    velocity_limits: Any = None,
    rest: Any = None,
    tool_offset: Any = 0.0,
) -> Robot:
    """Load an arm for inverse kinematics.

    Args:
        name: ``"pa10"`` (the URDF shipped with rpdhmm, see ``docs/robot.md``),
            ``"panda"`` or ``"ur5"`` (from the optional ``example-robot-data``
            package; the Panda's finger joints are locked).
        velocity_limits: joint speed limits [rad/s], a number or one per
            joint; default the URDF's (PA-10: 180 deg/s, the Choreonoid/OpenHRP
            model's value).
        rest: rest posture for the IK null-space pull (default per robot).
        tool_offset: where the tool is on the arm: a distance [m] from the
            robot's tool frame to a tool centre point along the tool z axis
            (e.g. a gripper's length), or the tool's pose in the robot's tool
            frame (flange to tool, in the flange's axes): ``(x, y, z)`` [m] or
            ``(x, y, z, qw, qx, qy, qz)``, a translation and a unit
            quaternion, scalar first (:mod:`rpdhmm.orientation`). When it is
            not zero (the identity), a frame ``"tcp"`` with that placement is
            added and used as the tool frame: every IK target, position and
            orientation, is then the tool's, and ``tool_pose`` is the flange's
            pose times the offset. The robot's own tool frame is the flange
            ``tool0`` on the PA-10 and the UR5, ``panda_hand_tcp`` on the
            Panda.

    Raises:
        TypeError / ValueError: unknown name or bad arguments.
        RobotDataMissingError (an ImportError): ``panda``/``ur5`` without
            example-robot-data installed.
    """
    if not isinstance(name, str):
        check.reject(_LOAD, "name", f"one of {ROBOT_NAMES}", check.describe(name), TypeError)
    key = name.strip().lower()
    if key not in ROBOT_NAMES:
        check.reject(_LOAD, "name", f"one of {ROBOT_NAMES}", repr(name))
    offset = _tool_offset(tool_offset)

    if key == "pa10":
        model = pin.buildModelFromXML(_robots.urdf_text(_robots.PA10_URDF))
        tool, default_rest, source = "tool0", _PA10_REST, f"rpdhmm/robots/{_robots.PA10_URDF}"
    else:
        path = _example_robot_data_urdf(key)
        model = pin.buildModelFromUrdf(str(path))
        _, tool, default_rest = _ERD_FILES[key]
        source = str(path)
        if key == "panda":
            locked = [model.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
            model = pin.buildReducedModel(model, locked, pin.neutral(model))

    if offset is not None:
        base = model.frames[model.getFrameId(tool)]
        placement = base.placement * pin.SE3(*offset)
        model.addFrame(
            pin.Frame(
                "tcp", base.parentJoint, model.getFrameId(tool), placement, pin.FrameType.OP_FRAME
            )
        )
        tool = "tcp"

    if rest is None:
        rest_q = default_rest
    else:
        rest_q = check.vector(rest, _LOAD, "rest", model.nq)
        lo, hi = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
        if np.any(rest_q < lo) or np.any(rest_q > hi):
            check.reject(_LOAD, "rest", f"a posture inside the joint limits [{lo.tolist()}, "
                         f"{hi.tolist()}]", str(rest_q.tolist()))
    return _make_robot(key, model, tool, rest_q, source, velocity_limits)

