"""Execute generated trajectories on a robot arm (SPEC §8).

The paper generates object trajectories in the 320 x 240 image plane of a
fixed camera recorded at 30 frame/s, and a Mitsubishi PA-10 (7 DOF) executes
them (Sugiura, Iwahashi, Kashioka, IROS 2011, Sec. II-B; the camera-to-world
transformation is fixed). This module is the robot side of that pipeline:

1. :func:`load_robot` -- the PA-10 (URDF shipped with rpdhmm) or, with the
   optional ``example-robot-data`` package, a Franka Panda or a UR5.
2. :class:`Calibration` -- the fixed map from image coordinates (pixels, y up,
   SPEC §1) to metres in the robot base frame: a plane (scale, origin, axes,
   plane height) or a full 4x4 homogeneous transform for 3-D data; stored as
   JSON (:func:`load_calibration`, :func:`save_calibration`).
3. :func:`solve_ik` / :func:`solve_ik_trajectory` -- inverse kinematics with
   Pinocchio: tool position plus a fixed tool orientation (gripper pointing
   down by default), damped least squares with error-scaled
   (Levenberg-Marquardt) damping and a step cap, joint limits enforced at
   every iterate, a null-space pull toward a rest posture, warm starts along
   a trajectory and an explicit per-waypoint :class:`IKStatus`.
4. :func:`check_velocity` -- joint velocities of the 30 frame/s trajectory
   against the velocity limits, with a uniform slow-down when they exceed.
5. :func:`plan_trajectory` -- all of the above for one image trajectory,
   returning a :class:`JointTrajectory` that saves to CSV / NPZ and plots.

A :class:`Robot` owns one ``pinocchio.Data``; use one :class:`Robot` per
thread.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib.metadata
import io
import json
import math
import os
import stat
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

try:  # LAPACK's Cholesky solve without numpy.linalg's per-call overhead
    from scipy.linalg.lapack import dposv as _dposv
except ImportError:  # pragma: no cover - scipy is optional
    _dposv = None

try:
    import pinocchio as pin
except ImportError as exc:  # pragma: no cover - exercised only without pin
    raise ImportError('rpdhmm.robot needs Pinocchio, which is not installed: '
                      'pip install "rpdhmm[robot]"') from exc

from rpdhmm import robots as _robots
from rpdhmm._inputs import DuplicateKeyError, InputFileError, loads_json, read_npz, read_text
from rpdhmm._io import atomic_write, atomic_write_text

__all__ = [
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
    "plan_trajectory",
    "plot_joints",
    "plot_tool_path",
    "save_calibration",
    "save_trajectory_csv",
    "save_trajectory_npz",
    "solve_ik",
    "solve_ik_trajectory",
]

#: Robots :func:`load_robot` knows. ``pa10`` ships with rpdhmm; the others
#: come from the optional ``example-robot-data`` package.
ROBOT_NAMES = ("pa10", "panda", "ur5")

#: Frame rate of the paper's recordings and generated trajectories (Sec. II-B).
DEFAULT_FPS = 30.0

_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------
# input checking
# ---------------------------------------------------------------------------


def _describe(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return f"array of shape {value.shape} and dtype {value.dtype}"
    return f"{type(value).__name__} {value!r}"[:200]


def _float_array(name: str, value: Any) -> np.ndarray:
    if isinstance(value, (str, bytes)) or value is None:
        raise TypeError(f"{name}: expected an array of numbers, got {_describe(value)}")
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError:
        raise ValueError(
            f"{name}: expected finite values, got an integer beyond the float range"
        ) from None
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected an array of numbers, got {_describe(value)}") from exc
    return arr


def _finite_float(name: str, value: Any, expected: str) -> float:
    try:
        v = float(value)
    except OverflowError:
        raise ValueError(
            f"{name}: expected {expected}, got an integer beyond the float range"
        ) from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: expected {expected}, got {value!r}")
    return v


def _check_finite(name: str, arr: np.ndarray) -> None:
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))
        raise ValueError(
            f"{name}: expected finite values, got NaN or inf at index "
            f"{tuple(int(i) for i in bad[0])} (of {len(bad)} non-finite entries)"
        )


def _vector(name: str, value: Any, size: int) -> np.ndarray:
    arr = _float_array(name, value)
    if arr.shape != (size,):
        raise ValueError(f"{name}: expected shape ({size},), got shape {arr.shape}")
    _check_finite(name, arr)
    return arr


def _points(name: str, value: Any, dims: Sequence[int]) -> np.ndarray:
    arr = _float_array(name, value)
    if arr.ndim != 2 or arr.shape[1] not in dims or arr.shape[0] < 1:
        want = " or ".join(f"(T, {d})" for d in dims)
        raise ValueError(f"{name}: expected shape {want} with T >= 1, got shape {arr.shape}")
    _check_finite(name, arr)
    return arr


def _rotation(name: str, value: Any) -> np.ndarray:
    arr = _float_array(name, value)
    if arr.shape != (3, 3):
        raise ValueError(f"{name}: expected a 3x3 rotation matrix, got shape {arr.shape}")
    _check_finite(name, arr)
    err = np.abs(arr.T @ arr - np.eye(3)).max()
    if err > 1e-6 or np.linalg.det(arr) < 0:
        raise ValueError(
            f"{name}: expected a rotation matrix (R^T R = I within 1e-6, det +1), "
            f"got |R^T R - I|max = {err:.3g}, det = {np.linalg.det(arr):.6g}"
        )
    # re-orthonormalise so that tolerances below 1e-6 rad stay meaningful
    u, _, vt = np.linalg.svd(arr)
    return u @ vt


def _positive(name: str, value: Any, *, integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a positive number, got {_describe(value)}")
    if _finite_float(name, value, "a positive finite number") <= 0:
        raise ValueError(f"{name}: expected a positive finite number, got {value!r}")
    if integer and int(value) != value:
        raise TypeError(f"{name}: expected a positive integer, got {value!r}")
    return float(value)


def _nonnegative(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name}: expected a number >= 0, got {_describe(value)}")
    if _finite_float(name, value, "a finite number >= 0") < 0:
        raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    return float(value)


# ---------------------------------------------------------------------------
# robots
# ---------------------------------------------------------------------------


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

    def check_configuration(self, q: Any, name: str = "q") -> np.ndarray:
        """Return ``q`` as a float vector of length ``nq`` or raise ValueError."""
        return _vector(name, q, self.nq)

    def within_limits(self, q: Any) -> bool:
        """True when ``q`` lies inside the position limits (inclusive)."""
        q = self.check_configuration(q)
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def tool_pose(self, q: Any) -> np.ndarray:
        """Forward kinematics: 4x4 pose of the tool frame in the base frame."""
        q = self.check_configuration(q)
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


def _limits_vector(name: str, value: Any, nq: int) -> np.ndarray:
    arr = _float_array(name, value)
    if arr.ndim == 0:
        arr = np.full(nq, float(arr))
    if arr.shape != (nq,):
        raise ValueError(f"{name}: expected a number or shape ({nq},), got shape {arr.shape}")
    _check_finite(name, arr)
    if np.any(arr <= 0):
        raise ValueError(f"{name}: expected positive values, got {arr.tolist()}")
    return arr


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
        vel = _limits_vector("velocity_limits", velocity_limits, model.nq)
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


def load_robot(
    name: str = "pa10",
    *,
    velocity_limits: Any = None,
    rest: Any = None,
    tool_offset: float = 0.0,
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
        tool_offset: distance [m] from the robot's tool frame to a tool
            centre point along the tool z axis (e.g. a gripper's length). When
            non-zero, a frame ``"tcp"`` is added and used as the tool frame.

    Raises:
        TypeError / ValueError: unknown name or bad arguments.
        RobotDataMissingError (an ImportError): ``panda``/``ur5`` without
            example-robot-data installed.
    """
    if not isinstance(name, str):
        raise TypeError(f"name: expected one of {ROBOT_NAMES}, got {_describe(name)}")
    key = name.strip().lower()
    if key not in ROBOT_NAMES:
        raise ValueError(f"name: expected one of {ROBOT_NAMES}, got {name!r}")
    tool_offset = _nonnegative("tool_offset", tool_offset)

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

    if tool_offset > 0:
        base = model.frames[model.getFrameId(tool)]
        placement = base.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, tool_offset]))
        model.addFrame(
            pin.Frame(
                "tcp", base.parentJoint, model.getFrameId(tool), placement, pin.FrameType.OP_FRAME
            )
        )
        tool = "tcp"

    if rest is None:
        rest_q = default_rest
    else:
        rest_q = _vector("rest", rest, model.nq)
        lo, hi = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
        if np.any(rest_q < lo) or np.any(rest_q > hi):
            raise ValueError(
                f"rest: expected a posture inside the joint limits [{lo.tolist()}, "
                f"{hi.tolist()}], got {rest_q.tolist()}"
            )
    return _make_robot(key, model, tool, rest_q, source, velocity_limits)


# ---------------------------------------------------------------------------
# image -> robot calibration
# ---------------------------------------------------------------------------

_CALIBRATION_FORMAT = "rpdhmm.calibration"
_CALIBRATION_VERSION = 1


@dataclass(frozen=True, eq=False)
class Calibration:
    """The fixed map from data coordinates to the robot base frame.

    The paper's camera is fixed, so one transformation takes camera
    coordinates to world coordinates (Sec. II-B). Data coordinates are image
    pixels with y pointing up (SPEC §1), or any 3-D unit for 3-D data.

    Two forms:

    * **plane** (``transform is None``): pixel ``(u, v)`` goes to
      ``origin + scale * (u * x_axis + v * y_axis)``; a third data coordinate
      ``w`` adds ``scale * w * (x_axis x y_axis)``. ``origin`` [m] is where
      pixel (0, 0) lands, ``x_axis`` / ``y_axis`` are the orthonormal robot
      directions of the image's +x / +y, ``scale`` is metres per pixel. With
      horizontal axes the plane is a table top at ``plane_height`` = origin z.
    * **transform**: ``robot = transform @ [x, y, z, 1]`` with a 4x4
      homogeneous (affine) matrix; 2-D data use ``z = 0``.

    The default (:func:`default_calibration`) puts the 320 x 240 image on a
    0.48 m x 0.36 m table region 0.10 m above the PA-10's base, from 0.42 m to
    0.78 m in front of it and centred left-right; image +y points away from
    the robot and image +x to the robot's right (-y). Every corner is
    reachable with the gripper pointing down (``check_workspace``), with the
    wrist centre at least 0.10 m inside full stretch and the elbow at least
    14 degrees from its fold limit (``docs/robot.md``).

    JSON (``save_calibration``)::

        {"format": "rpdhmm.calibration", "version": 1, "kind": "plane",
         "scale_m_per_px": 0.0015, "origin_m": [0.42, 0.24, 0.1],
         "image_x_axis": [0, -1, 0], "image_y_axis": [1, 0, 0],
         "image_size_px": [320, 240]}
        {"format": "rpdhmm.calibration", "version": 1, "kind": "transform",
         "matrix": [[...], [...], [...], [0, 0, 0, 1]],
         "image_size_px": [320, 240]}
    """

    scale: float = 0.0015
    origin: tuple[float, float, float] = (0.42, 0.24, 0.10)
    x_axis: tuple[float, float, float] = (0.0, -1.0, 0.0)
    y_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    transform: np.ndarray | None = None
    image_size: tuple[float, float] = (320.0, 240.0)

    def __post_init__(self) -> None:
        size = _calibration_size(self.image_size, _PYTHON_NAMES)
        object.__setattr__(self, "image_size", (float(size[0]), float(size[1])))
        if self.transform is not None:
            m = _calibration_transform(self.transform, _PYTHON_NAMES)
            m.setflags(write=False)
            object.__setattr__(self, "transform", m)
            return
        scale, origin, xa, ya = _calibration_plane(self.scale, self.origin, self.x_axis,
                                                   self.y_axis, _PYTHON_NAMES)
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "origin", tuple(float(v) for v in origin))
        object.__setattr__(self, "x_axis", tuple(float(v) for v in xa))
        object.__setattr__(self, "y_axis", tuple(float(v) for v in ya))

    @property
    def kind(self) -> str:
        """``"plane"`` or ``"transform"``."""
        return "plane" if self.transform is None else "transform"

    @property
    def plane_height(self) -> float:
        """Height [m] of the image plane's origin in the robot base frame."""
        return float(self.matrix[2, 3])

    @property
    def matrix(self) -> np.ndarray:
        """The map as a 4x4 homogeneous matrix (either form)."""
        if self.transform is not None:
            return np.array(self.transform)
        xa, ya = np.array(self.x_axis), np.array(self.y_axis)
        m = np.eye(4)
        m[:3, 0] = self.scale * xa
        m[:3, 1] = self.scale * ya
        m[:3, 2] = self.scale * np.cross(xa, ya)
        m[:3, 3] = self.origin
        return m

    def to_robot(self, points: Any) -> np.ndarray:
        """Map data points, shape (T, 2) or (T, 3), to robot positions (T, 3) [m]."""
        p = _points("points", points, (2, 3))
        if p.shape[1] == 2:
            p = np.hstack([p, np.zeros((len(p), 1))])
        m = self.matrix
        return p @ m[:3, :3].T + m[:3, 3]

    def to_image(self, positions: Any) -> np.ndarray:
        """Inverse map: robot positions (T, 3) [m] to data coordinates (T, 3)."""
        p = _points("positions", positions, (3,))
        m = self.matrix
        return np.linalg.solve(m[:3, :3], (p - m[:3, 3]).T).T

    def workspace_corners(self) -> np.ndarray:
        """Robot positions (4, 3) of the image corners (0,0), (W,0), (W,H), (0,H)."""
        w, h = self.image_size
        return self.to_robot([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])

    def to_dict(self) -> dict[str, Any]:
        """The JSON document for this calibration."""
        doc: dict[str, Any] = {"format": _CALIBRATION_FORMAT, "version": _CALIBRATION_VERSION}
        if self.transform is None:
            doc.update(
                kind="plane",
                scale_m_per_px=self.scale,
                origin_m=list(self.origin),
                image_x_axis=list(self.x_axis),
                image_y_axis=list(self.y_axis),
            )
        else:
            doc.update(kind="transform", matrix=np.asarray(self.transform).tolist())
        doc["image_size_px"] = list(self.image_size)
        return doc

    @classmethod
    def from_dict(cls, doc: Any, *, where: str = "calibration") -> Calibration:
        """Build from the JSON document written by :meth:`to_dict`."""
        if not isinstance(doc, dict):
            raise ValueError(f"{where}: expected a JSON object, got {type(doc).__name__}")
        if doc.get("format") != _CALIBRATION_FORMAT:
            raise ValueError(
                f'{where}: expected "format": "{_CALIBRATION_FORMAT}", got {doc.get("format")!r}'
            )
        if doc.get("version") != _CALIBRATION_VERSION:
            raise ValueError(
                f'{where}: expected "version": {_CALIBRATION_VERSION}, got {doc.get("version")!r}'
            )
        kind = doc.get("kind")
        required = {
            "plane": ("scale_m_per_px", "origin_m", "image_x_axis", "image_y_axis"),
            "transform": ("matrix",),
        }
        if kind not in required:
            raise ValueError(f'{where}: expected "kind" "plane" or "transform", got {kind!r}')
        allowed = {"format", "version", "kind", "image_size_px", *required[kind]}
        missing = [k for k in required[kind] if k not in doc]
        unknown = sorted(set(doc) - allowed)
        if missing:
            raise ValueError(
                f"{where}: kind {kind!r} expects keys {list(required[kind])}, missing {missing}"
            )
        if unknown:
            raise ValueError(f"{where}: unexpected keys {unknown}; allowed are {sorted(allowed)}")
        size = doc.get("image_size_px", (320.0, 240.0))
        try:
            # Checked under the file's own key names first, so that an error
            # says "scale_m_per_px", not the attribute's name "scale".
            _calibration_size(size, _JSON_NAMES)
            if kind == "plane":
                _calibration_plane(doc["scale_m_per_px"], doc["origin_m"], doc["image_x_axis"],
                                   doc["image_y_axis"], _JSON_NAMES)
                return cls(
                    scale=doc["scale_m_per_px"],
                    origin=tuple(doc["origin_m"]),
                    x_axis=tuple(doc["image_x_axis"]),
                    y_axis=tuple(doc["image_y_axis"]),
                    image_size=tuple(size),
                )
            _calibration_transform(doc["matrix"], _JSON_NAMES)
            return cls(transform=_float_array("matrix", doc["matrix"]), image_size=tuple(size))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: {exc}") from exc


#: What errors call each field: the attribute names of :class:`Calibration`
#: and, for files, the keys of its JSON form.
_PYTHON_NAMES = {"scale": "scale", "origin": "origin", "x_axis": "x_axis", "y_axis": "y_axis",
                 "image_size": "image_size", "transform": "transform"}
_JSON_NAMES = {"scale": "scale_m_per_px", "origin": "origin_m", "x_axis": "image_x_axis",
               "y_axis": "image_y_axis", "image_size": "image_size_px", "transform": "matrix"}


def _calibration_size(value: Any, names: dict[str, str]) -> np.ndarray:
    name = names["image_size"]
    size = _vector(name, value, 2)
    if np.any(size <= 0):
        raise ValueError(f"{name}: expected two positive numbers, got {size.tolist()}")
    return size


def _calibration_transform(value: Any, names: dict[str, str]) -> np.ndarray:
    name = names["transform"]
    m = _float_array(name, value)
    if m.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 homogeneous matrix, got shape {m.shape}")
    _check_finite(name, m)
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-12):
        raise ValueError(f"{name}: expected last row [0, 0, 0, 1], got {m[3].tolist()}")
    if abs(np.linalg.det(m[:3, :3])) < 1e-15:
        raise ValueError(f"{name}: expected an invertible 3x3 linear part, got a singular one")
    return m.copy()


def _calibration_plane(scale: Any, origin: Any, x_axis: Any, y_axis: Any,
                       names: dict[str, str]) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    scale = _positive(names["scale"], scale)
    origin = _vector(names["origin"], origin, 3)
    xa = _vector(names["x_axis"], x_axis, 3)
    ya = _vector(names["y_axis"], y_axis, 3)
    for nm, a in ((names["x_axis"], xa), (names["y_axis"], ya)):
        if abs(np.linalg.norm(a) - 1.0) > 1e-6:
            raise ValueError(f"{nm}: expected a unit vector, got norm {np.linalg.norm(a):.6g}")
    if abs(float(xa @ ya)) > 1e-6:
        raise ValueError(f"{names['x_axis']}, {names['y_axis']}: expected orthogonal axes, got "
                         f"dot product {float(xa @ ya):.3g}")
    return scale, origin, xa, ya


def default_calibration() -> Calibration:
    """The default image-to-PA-10 calibration (see :class:`Calibration`)."""
    return Calibration()


def save_calibration(calibration: Calibration, path: str | Path) -> None:
    """Write a calibration as JSON (format in :class:`Calibration`)."""
    if not isinstance(calibration, Calibration):
        raise TypeError(f"calibration: expected a Calibration, got {_describe(calibration)}")
    atomic_write_text(path, json.dumps(calibration.to_dict(), indent=2) + "\n")


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration JSON file; ValueError says what is wrong with it.

    The path must be a regular file (or a symbolic link to one) of at most
    :data:`rpdhmm.limits.MAX_INPUT_BYTES`; a key written twice is refused."""
    path = Path(path)
    try:
        text = read_text(path, "calibration")
    except IsADirectoryError:
        raise ValueError(f"{path}: expected a JSON calibration file, got a directory") from None
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{path}: expected a JSON calibration file, got bytes that are not UTF-8 ({exc})"
        ) from None
    try:
        doc = loads_json(text)
    except DuplicateKeyError as exc:
        raise ValueError(f"{path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{path}: expected a JSON calibration file, got invalid JSON ({exc})"
        ) from exc
    except RecursionError:
        raise ValueError(
            f"{path}: expected a JSON calibration file, got JSON nested too deeply to read"
        ) from None
    except ValueError as exc:  # integers longer than Python converts
        raise ValueError(
            f"{path}: expected a JSON calibration file, got an integer too long to read ({exc})"
        ) from None
    return Calibration.from_dict(doc, where=str(path))


# ---------------------------------------------------------------------------
# inverse kinematics
# ---------------------------------------------------------------------------


def gripper_down(yaw: float = 0.0) -> np.ndarray:
    """Tool orientation with the tool z axis pointing straight down.

    ``yaw`` [rad] turns the tool about the vertical; at 0 the tool x axis
    points along the base's -x (toward the robot), which is the PA-10 rest
    posture's orientation.
    """
    if isinstance(yaw, bool) or not isinstance(yaw, (int, float, np.integer, np.floating)):
        raise TypeError(f"yaw: expected a number [rad], got {_describe(yaw)}")
    if not math.isfinite(yaw):
        raise ValueError(f"yaw: expected a finite angle, got {yaw!r}")
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rz @ np.diag([-1.0, 1.0, -1.0])


class IKStatus(enum.Enum):
    """Outcome of one inverse-kinematics solve."""

    #: position and orientation residuals within tolerance
    CONVERGED = "converged"
    #: iteration budget used up while still making progress
    MAX_ITERATIONS = "max_iterations"
    #: no progress for ``IKOptions.stall_iterations`` iterations (local
    #: minimum, typically against joint limits or outside the workspace)
    STALLED = "stalled"
    #: the target is farther from the first joint than the arm's total
    #: length: provably unreachable, no iteration was run
    OUT_OF_REACH = "out_of_reach"


@dataclass(frozen=True)
class IKOptions:
    """Parameters of the damped least-squares solver (see :func:`solve_ik`).

    Attributes:
        max_iterations: iterations per attempt.
        position_tolerance: converged when the tool position error [m] and
        orientation_tolerance: the orientation error [rad] are both below.
        orientation_weight: metres per radian weighting the orientation rows.
        damping: constant part ``lambda_0`` of the damping.
        error_damping: factor of the error-scaled part (``lambda = lambda_0 +
            error_damping * E``, ``E`` the weighted squared error / 2).
        max_step: cap on the largest joint change per iteration [rad].
        posture_gain: null-space pull toward the rest posture per iteration
            (fraction of the remaining gap; 0 disables it).
        posture_threshold: the pull acts while the weighted task error
            exceeds this [m]; closer to the target only the task is solved.
        stall_iterations: iterations without a 1e-3 relative improvement
            that end the attempt as STALLED.
    """

    max_iterations: int = 200
    position_tolerance: float = 1e-7
    orientation_tolerance: float = 1e-6
    orientation_weight: float = 0.3
    damping: float = 1e-8
    error_damping: float = 1.0
    max_step: float = 0.3
    posture_gain: float = 0.1
    posture_threshold: float = 1e-4
    stall_iterations: int = 30

    def __post_init__(self) -> None:
        _positive("max_iterations", self.max_iterations, integer=True)
        _positive("stall_iterations", self.stall_iterations, integer=True)
        for nm in ("position_tolerance", "orientation_tolerance", "orientation_weight", "max_step"):
            _positive(nm, getattr(self, nm))
        for nm in ("damping", "error_damping", "posture_gain", "posture_threshold"):
            _nonnegative(nm, getattr(self, nm))
        if self.posture_gain > 1:
            raise ValueError(f"posture_gain: expected a value in [0, 1], got {self.posture_gain!r}")


@dataclass(frozen=True)
class IKResult:
    """Solution of one IK problem.

    ``q`` is always inside the joint limits; when ``status`` is not
    CONVERGED it is the best configuration found and the residuals say how far
    the tool is from the target.
    """

    q: np.ndarray
    status: IKStatus
    position_error: float
    orientation_error: float
    iterations: int
    attempts: int = 1

    @property
    def converged(self) -> bool:
        return self.status is IKStatus.CONVERGED


def _resolve_orientation(orientation: Any) -> np.ndarray | None:
    if orientation is None:
        return None
    if isinstance(orientation, str):
        if orientation != "down":
            raise ValueError(
                f"orientation: expected 'down', None (position only) or a 3x3 rotation, "
                f"got {orientation!r}"
            )
        return gripper_down()
    return _rotation("orientation", orientation)


class _Eval:
    """Forward kinematics, Jacobian and task error of one configuration."""

    __slots__ = ("jac", "p", "q", "rot")

    def __init__(self, robot: Robot, q: np.ndarray):
        model, data, fid = robot.model, robot.data, robot.tool_frame_id
        pin.computeJointJacobians(model, data, q)
        # a copy (data.oMf[fid].translation would be a view into data, which
        # the next evaluation overwrites)
        pose = pin.updateFramePlacement(model, data, fid).homogeneous
        self.q = q
        self.p = pose[:3, 3]
        self.rot = pose[:3, :3]
        self.jac = pin.getFrameJacobian(model, data, fid, _LWA)


_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# internal outcome of one attempt: (status, final evaluation, position
# error, orientation error, iterations); the evaluation carries q
_Attempt = tuple


def _ik_attempt(
    robot: Robot,
    p_target: np.ndarray,
    r_target: np.ndarray | None,
    start: np.ndarray | _Eval,
    opt: IKOptions,
    allow_wrap: bool = True,
) -> _Attempt:
    """One damped least-squares run (see :func:`solve_ik`).

    ``start`` is a configuration or the final evaluation of a previous run
    (a warm start along a trajectory reuses its kinematics). With
    ``allow_wrap``, joints whose range spans a full turn may jump by 2 pi
    (single poses only: along a trajectory that would be a full turn between
    two waypoints).
    """
    lower, upper, rest = robot.lower, robot.upper, robot.rest
    w = opt.orientation_weight
    full = r_target is not None
    if full:
        wcol = np.array([[1.0], [1.0], [1.0], [w], [w], [w]])
    gain = opt.posture_gain
    tol_p, tol_r = opt.position_tolerance, opt.orientation_tolerance
    pull_cost = 0.5 * opt.posture_threshold * opt.posture_threshold
    max_step2 = opt.max_step * opt.max_step
    full_turn = robot.full_turn
    wrap = allow_wrap and bool(full_turn.any())
    eye = np.eye(robot.nq)
    if isinstance(start, _Eval):
        ev = start
        clipped = True
    else:
        q = np.minimum(np.maximum(start, lower), upper)
        ev = _Eval(robot, q)
        clipped = True
    best = None
    best_cost = math.inf
    since_best = 0
    it = 0
    while True:
        q = ev.q
        # ndarray.dot: for these tiny arrays it is several microseconds
        # faster than the @ operator
        e_pos = p_target - ev.p
        pos2 = float(e_pos.dot(e_pos))
        if full:
            e_rot = pin.log3(r_target.dot(ev.rot.T))
            rot2 = float(e_rot.dot(e_rot))
        else:
            rot2 = 0.0
        cost = 0.5 * (pos2 + w * w * rot2)
        if cost < best_cost * (1.0 - 1e-3):
            since_best = 0
        else:
            since_best += 1
        if cost < best_cost:
            best_cost, best, best_pos2, best_rot2 = cost, ev, pos2, rot2
        if pos2 <= tol_p * tol_p and rot2 <= tol_r * tol_r:
            return IKStatus.CONVERGED, ev, math.sqrt(pos2), math.sqrt(rot2), it
        if it >= opt.max_iterations:
            status = IKStatus.MAX_ITERATIONS
            break
        if since_best >= opt.stall_iterations:
            status = IKStatus.STALLED
            break
        it += 1
        if full:
            err = np.concatenate((e_pos, w * e_rot))
            jac = ev.jac * wcol
        else:
            err = e_pos
            jac = ev.jac[:3]
        # Levenberg-Marquardt step with error-scaled damping (Sugihara 2011):
        # (J^T J + lambda I) dq = J^T e, lambda = lambda_0 + c E. The posture
        # pull z enters as dq = z + (J^T J + lambda I)^-1 J^T (e - J z): the
        # task undoes z's effect on the tool, which leaves z's component in
        # the null space of J. Below posture_threshold the pull stops and
        # the last steps are plain damped Newton steps (quadratic
        # convergence, no leak of the pull through near-singular directions).
        lam = opt.damping + opt.error_damping * cost
        if gain > 0 and cost > pull_cost:
            z = gain * (rest - q)
            dq = _lm_step(jac, err - jac.dot(z), lam, eye) + z
        else:
            z = None
            dq = _lm_step(jac, err, lam, eye)
        if clipped:
            # joints held at a limit and pushed outward leave the problem
            pushed = ((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0))
            if pushed.any():
                dq = _frozen_step(jac, err, lam, z, q, pushed, lower, upper)
        if float(dq.dot(dq)) > max_step2:
            step = float(np.abs(dq).max())
            if step > opt.max_step:
                dq *= opt.max_step / step
        q_raw = q + dq
        q = np.minimum(np.maximum(q_raw, lower), upper)
        clipped = q.tobytes() != q_raw.tobytes()  # cheaper than (q != q_raw).any()
        if clipped and wrap:
            # a joint whose range spans a full turn can continue through
            # the limit as q -/+ 2 pi: the same tool pose, inside the range
            over = full_turn & (q_raw > upper) & (q_raw - _TWO_PI >= lower)
            under = full_turn & (q_raw < lower) & (q_raw + _TWO_PI <= upper)
            if over.any() or under.any():
                q_raw = q_raw - _TWO_PI * over + _TWO_PI * under
                q = np.minimum(np.maximum(q_raw, lower), upper)
                clipped = bool((q != q_raw).any())
        ev = _Eval(robot, q)
    return status, best, math.sqrt(best_pos2), math.sqrt(best_rot2), it


def _frozen_step(jac, err, lam, z, q, pushed, lower, upper) -> np.ndarray:
    """Re-solve the step with the joints in ``pushed`` fixed (active set)."""
    nq = len(q)
    free = ~pushed
    dq = np.zeros(nq)
    for _ in range(nq):
        dq = np.zeros(nq)
        if not free.any():
            break
        jf = jac[:, free]
        if z is None:
            dq[free] = _lm_step(jf, err, lam)
        else:
            dq[free] = _lm_step(jf, err - jf @ z[free], lam) + z[free]
        pushed = free & (((q <= lower) & (dq < 0)) | ((q >= upper) & (dq > 0)))
        if not pushed.any():
            break
        free &= ~pushed
    return dq


def _lm_step(
    jac: np.ndarray, err: np.ndarray, lam: float, eye: np.ndarray | None = None
) -> np.ndarray:
    """Solve (J^T J + lam I) dq = J^T err (Cholesky; fallbacks if not SPD)."""
    h = jac.T.dot(jac)
    h += lam * (np.eye(h.shape[0]) if eye is None or eye.shape != h.shape else eye)
    g = err.dot(jac)
    if _dposv is not None:
        _, x, info = _dposv(h, g)
        if info == 0:
            return x
    try:
        return np.linalg.solve(h, g)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(h, g, rcond=None)[0]


def _out_of_reach(robot: Robot, p_target: np.ndarray) -> bool:
    return float(np.linalg.norm(p_target - robot.base_point)) > robot.reach * (1.0 + 1e-9)


def _attempt_cost(a: _Attempt, opt: IKOptions) -> float:
    return a[2] ** 2 + (opt.orientation_weight * a[3]) ** 2


def _better(a: _Attempt, b: _Attempt | None, opt: IKOptions) -> bool:
    if b is None:
        return True
    a_ok, b_ok = a[0] is IKStatus.CONVERGED, b[0] is IKStatus.CONVERGED
    if a_ok != b_ok:
        return a_ok
    return _attempt_cost(a, opt) < _attempt_cost(b, opt)


def solve_ik(
    robot: Robot,
    position: Any,
    orientation: Any = "down",
    *,
    q0: Any = None,
    options: IKOptions | None = None,
    restarts: int = 0,
    seed: int | None = 0,
) -> IKResult:
    """Inverse kinematics for one tool pose.

    Solves for ``q`` with ``tool_position(q) = position`` and the tool
    rotation equal to ``orientation`` by damped least squares: each iteration
    takes the Levenberg-Marquardt step ``(J^T J + lambda I) dq = J^T e`` with
    error-scaled damping ``lambda = lambda_0 + c E`` (Sugihara,
    "Solvability-unconcerned inverse kinematics by the Levenberg-Marquardt
    method", IEEE T-RO 27(5), 2011), adds a pull toward ``robot.rest`` in
    the null space of the Jacobian, caps the step, and projects onto the
    joint limits (joints at a limit pushed outward are frozen for that step).
    Every iterate is inside the limits. Errors: position in the base frame,
    orientation as the rotation vector ``log(R_target R^T)``.

    Args:
        robot: from :func:`load_robot`.
        position: target tool position, shape (3,) [m], base frame.
        orientation: ``"down"`` (:func:`gripper_down`), a 3x3 rotation, or
            ``None`` for position-only IK.
        q0: initial configuration (default ``robot.rest``).
        options: solver parameters.
        restarts: extra attempts when the first one does not converge: the
            first from ``q0`` without the posture pull, the others from random
            in-limit configurations (also without it); the best result is
            returned. On random PA-10 poses the first attempt converges about
            96 % of the time and two attempts about 99.6 %.
        seed: seed of the restart generator (``None``: fresh entropy).

    Returns:
        :class:`IKResult` (check ``status``; never raises on unreachable).
    """
    if not isinstance(robot, Robot):
        raise TypeError(f"robot: expected a Robot from load_robot, got {_describe(robot)}")
    p_target = _vector("position", position, 3)
    r_target = _resolve_orientation(orientation)
    opt = _check_options(options)
    restarts = _count("restarts", restarts)
    q_init = robot.rest if q0 is None else robot.check_configuration(q0, "q0")
    return _solve_one(robot, p_target, r_target, q_init, opt, restarts, seed)


def _check_options(options: Any) -> IKOptions:
    opt = IKOptions() if options is None else options
    if not isinstance(opt, IKOptions):
        raise TypeError(f"options: expected IKOptions, got {_describe(opt)}")
    return opt


def _count(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)


def _out_of_reach_result(robot, p_target, r_target, q_init) -> IKResult:
    q = np.minimum(np.maximum(q_init, robot.lower), robot.upper)
    pose = robot.tool_pose(q)
    rot_err = (
        0.0 if r_target is None else float(np.linalg.norm(pin.log3(r_target @ pose[:3, :3].T)))
    )
    pos_err = float(np.linalg.norm(p_target - pose[:3, 3]))
    return IKResult(q, IKStatus.OUT_OF_REACH, pos_err, rot_err, 0, 0)


def _solve_one(robot, p_target, r_target, q_init, opt, restarts, seed) -> IKResult:
    if _out_of_reach(robot, p_target):
        return _out_of_reach_result(robot, p_target, r_target, q_init)
    best = _ik_attempt(robot, p_target, r_target, q_init, opt)
    attempts = 1
    iterations = best[4]
    if best[0] is not IKStatus.CONVERGED and restarts:
        # the rest-posture pull can steer into a branch where the target
        # needs a joint beyond its limit: restart without it, first from q0,
        # then from random in-limit configurations
        free_opt = dataclasses.replace(opt, posture_gain=0.0) if opt.posture_gain > 0 else opt
        rng = np.random.default_rng(seed)
        for k in range(restarts):
            start = q_init if (k == 0 and free_opt is not opt) else robot.random_configuration(rng)
            res = _ik_attempt(robot, p_target, r_target, start, free_opt)
            attempts += 1
            iterations += res[4]
            if _better(res, best, opt):
                best = res
            if best[0] is IKStatus.CONVERGED:
                break
    status, ev, pos_err, rot_err, _ = best
    return IKResult(ev.q.copy(), status, pos_err, rot_err, iterations, attempts)


@dataclass(frozen=True)
class TrajectoryIK:
    """IK along a trajectory: one row per waypoint.

    Attributes:
        q: (T, nq) joint positions, always inside the limits.
        status: per-waypoint :class:`IKStatus`.
        position_error: (T,) tool position residual [m].
        orientation_error: (T,) tool orientation residual [rad].
        iterations: (T,) iterations used (summed over attempts).
        targets: (T, 3) target tool positions [m].
    """

    q: np.ndarray
    status: tuple[IKStatus, ...]
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    targets: np.ndarray

    @property
    def converged(self) -> np.ndarray:
        """(T,) bool, True where the waypoint converged."""
        return np.array([s is IKStatus.CONVERGED for s in self.status], dtype=bool)

    @property
    def all_converged(self) -> bool:
        return bool(self.converged.all())

    @property
    def failed_waypoints(self) -> np.ndarray:
        """Indices of waypoints that did not converge."""
        return np.flatnonzero(~self.converged)


def solve_ik_trajectory(
    robot: Robot,
    positions: Any,
    orientation: Any = "down",
    *,
    q_start: Any = None,
    options: IKOptions | None = None,
    start_restarts: int = 16,
    seed: int | None = 0,
) -> TrajectoryIK:
    """IK for every waypoint of a tool path, warm-started along the path.

    Waypoint 0 is solved as by :func:`solve_ik` from ``q_start`` (default
    ``robot.rest``) with up to ``start_restarts`` restarts; waypoint t starts
    from the solution of waypoint t-1 (reusing its kinematics), so the
    null-space pull toward the rest posture and the small steps between
    30 frame/s samples keep the joint path continuous and repeatable. A
    waypoint that fails is retried from the last converged solution and stays
    flagged in ``status``. After waypoint 0 no joint may wrap by 2 pi (a full
    turn between two frames): joints at a limit stay there and the waypoints
    that would need more are reported.

    Args:
        positions: (T, 3) tool positions [m] in the base frame.
        orientation: as in :func:`solve_ik` (fixed along the path).
    """
    if not isinstance(robot, Robot):
        raise TypeError(f"robot: expected a Robot from load_robot, got {_describe(robot)}")
    targets = _points("positions", positions, (3,))
    r_target = _resolve_orientation(orientation)
    opt = _check_options(options)
    start_restarts = _count("start_restarts", start_restarts)
    q_start = robot.rest if q_start is None else robot.check_configuration(q_start, "q_start")
    t_len = len(targets)
    qs = np.empty((t_len, robot.nq))
    status: list[IKStatus] = []
    pos_err = np.empty(t_len)
    rot_err = np.empty(t_len)
    iters = np.zeros(t_len, dtype=int)
    far = np.linalg.norm(targets - robot.base_point, axis=1) > robot.reach * (1.0 + 1e-9)

    first = _solve_one(robot, targets[0], r_target, q_start, opt, start_restarts, seed)
    qs[0] = first.q
    status.append(first.status)
    pos_err[0], rot_err[0], iters[0] = (
        first.position_error,
        first.orientation_error,
        first.iterations,
    )
    prev = _Eval(robot, first.q)
    last_good = prev if first.converged else None
    for t in range(1, t_len):
        if far[t]:
            res = _out_of_reach_result(robot, targets[t], r_target, prev.q)
            qs[t] = res.q
            status.append(res.status)
            pos_err[t], rot_err[t] = res.position_error, res.orientation_error
            continue
        att = _ik_attempt(robot, targets[t], r_target, prev, opt, allow_wrap=False)
        total_it = att[4]
        if att[0] is not IKStatus.CONVERGED and last_good is not None and last_good is not prev:
            cand = _ik_attempt(robot, targets[t], r_target, last_good, opt, allow_wrap=False)
            total_it += cand[4]
            if _better(cand, att, opt):
                att = cand
        st, ev, pe, re, _ = att
        qs[t] = ev.q
        status.append(st)
        pos_err[t], rot_err[t], iters[t] = pe, re, total_it
        prev = ev
        if st is IKStatus.CONVERGED:
            last_good = ev
    return TrajectoryIK(qs, tuple(status), pos_err, rot_err, iters, targets)


def check_workspace(
    robot: Robot,
    calibration: Calibration | None = None,
    orientation: Any = "down",
    *,
    options: IKOptions | None = None,
    restarts: int = 16,
) -> list[IKResult]:
    """IK for the four image corners and the image centre.

    Returns the five :class:`IKResult` (corners in the order of
    :meth:`Calibration.workspace_corners`, then the centre); all CONVERGED
    means the calibrated workspace is reachable with that tool orientation.
    """
    cal = default_calibration() if calibration is None else calibration
    if not isinstance(cal, Calibration):
        raise TypeError(f"calibration: expected a Calibration, got {_describe(cal)}")
    w, h = cal.image_size
    points = np.vstack([cal.workspace_corners(), cal.to_robot([[w / 2, h / 2]])])
    return [solve_ik(robot, p, orientation, options=options, restarts=restarts) for p in points]


# ---------------------------------------------------------------------------
# timing
# ---------------------------------------------------------------------------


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
    q = _float_array("q", q)
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] < 1:
        raise ValueError(f"q: expected shape (T, nq) with T >= 1, got shape {q.shape}")
    _check_finite("q", q)
    limits = _limits_vector("velocity_limits", velocity_limits, q.shape[1])
    fps = _positive("fps", fps)
    margin = _positive("margin", margin)
    if margin > 1:
        raise ValueError(f"margin: expected a value in (0, 1], got {margin!r}")
    dt = 1.0 / fps
    qdot = np.diff(q, axis=0) / dt
    peak = float((np.abs(qdot) / limits).max()) if len(qdot) else 0.0
    factor = max(1.0, peak / margin)
    times = np.arange(len(q)) * dt * factor
    return VelocityCheck(times, qdot / factor, limits, peak, factor)


# ---------------------------------------------------------------------------
# the whole pipeline and its outputs
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class JointTrajectory:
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
    def converged(self) -> np.ndarray:
        return np.array([s is IKStatus.CONVERGED for s in self.status], dtype=bool)

    @property
    def all_converged(self) -> bool:
        return bool(self.converged.all())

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
    cal = default_calibration() if calibration is None else calibration
    if not isinstance(cal, Calibration):
        raise TypeError(f"calibration: expected a Calibration, got {_describe(cal)}")
    targets = cal.to_robot(points)
    ik = solve_ik_trajectory(robot, targets, orientation, q_start=q_start, options=options)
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


def _check_traj(traj: Any) -> JointTrajectory:
    if not isinstance(traj, JointTrajectory):
        raise TypeError(f"trajectory: expected a JointTrajectory, got {_describe(traj)}")
    return traj


def save_trajectory_csv(traj: JointTrajectory, path: str | Path) -> None:
    """Write ``time`` and one column per joint (header = joint names), %.17g."""
    traj = _check_traj(traj)
    with atomic_write(path, "w", encoding="utf-8", newline="\n") as fh:
        _write_trajectory_csv_to(fh, traj)


def _write_trajectory_csv_to(fh, traj: JointTrajectory) -> None:
    """Write what :func:`save_trajectory_csv` writes to the open text file
    ``fh`` (``rpdhmm execute -o -`` writes standard output)."""
    traj = _check_traj(traj)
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
    _check_finite(str(path), table)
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
    traj = _check_traj(traj)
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


def _save_figure(fig, path: str | Path) -> None:
    # Atomic like every writer; the format comes from the suffix as in savefig.
    path = Path(path)
    fmt = path.suffix[1:].lower() or None
    with atomic_write(path) as fh:
        fig.savefig(fh, dpi=110, format=fmt)


def _figure(**kw):
    # the object-oriented API renders with Agg and never touches pyplot's
    # global backend
    from matplotlib.figure import Figure

    return Figure(**kw)


def plot_joints(traj: JointTrajectory, path: str | Path | None = None):
    """Joint angles over time, one panel per joint, with the position limits.

    Each panel spans the angles reached; a limit is drawn (dashed) when it
    lies within that view, and every panel states its limits and how close
    the joint came to them. Non-converged waypoints are marked. The legend
    lists only what is drawn. Returns the matplotlib Figure and writes it to
    ``path`` when given (format from the suffix, e.g. .png).
    """
    traj = _check_traj(traj)
    nq = len(traj.joint_names)
    ncols = 2 if nq > 3 else 1
    nrows = -(-nq // ncols)
    fig = _figure(figsize=(10, 1.9 * nrows + 0.8), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharex=True)
    bad = ~traj.converged
    deg = np.rad2deg
    entries: dict[str, Any] = {}
    for j in range(nrows * ncols):
        ax = axes[j // ncols][j % ncols]
        if j >= nq:
            ax.set_visible(False)
            continue
        (line,) = ax.plot(traj.times, deg(traj.q[:, j]), color="C0", label="joint angle")
        entries.setdefault("joint angle", line)
        span = deg(traj.upper[j] - traj.lower[j])
        lo_v, hi_v = deg(traj.q[:, j].min()), deg(traj.q[:, j].max())
        pad = max(0.1 * (hi_v - lo_v), 0.02 * span, 1.0)
        view = (max(deg(traj.lower[j]), lo_v) - pad - 0.05 * span,
                min(deg(traj.upper[j]), hi_v) + pad + 0.05 * span)
        ax.set_ylim(*view)
        for limit in (deg(traj.lower[j]), deg(traj.upper[j])):
            if view[0] <= limit <= view[1]:
                shown = "limits" not in entries
                hline = ax.axhline(limit, color="C3", ls="--", lw=1,
                                   label="limits" if shown else "_limit")
                entries.setdefault("limits", hline)
        if bad.any():
            (marks,) = ax.plot(traj.times[bad], deg(traj.q[bad, j]), "x", color="C3",
                               label="IK not converged")
            entries.setdefault("IK not converged", marks)
        ax.set_ylabel(f"{traj.joint_names[j]} [deg]")
        ax.set_xlabel("time [s]")
        ax.grid(alpha=0.3)
        margin = deg(min(traj.q[:, j].min() - traj.lower[j], traj.upper[j] - traj.q[:, j].max()))
        limits = (
            f"limits ±{deg(traj.upper[j]):.0f}°"
            if np.isclose(traj.lower[j], -traj.upper[j])
            else f"limits [{deg(traj.lower[j]):.0f}°, {deg(traj.upper[j]):.0f}°]"
        )
        ax.text(
            0.01,
            0.95,
            f"{limits}; closest approach {margin:.0f}° away",
            transform=ax.transAxes,
            va="top",
            fontsize=8,
            color="C3",
        )
    # With sharex only the last row numbers the time axis; a column that ends
    # a row earlier numbers it on its own last panel.
    for c in range(ncols):
        col = [axes[r][c] for r in range(nrows) if r * ncols + c < nq]
        if col:
            col[-1].xaxis.set_tick_params(labelbottom=True)
    order = [k for k in ("joint angle", "limits", "IK not converged") if k in entries]
    fig.legend([entries[k] for k in order], order, loc="outside lower center",
               ncols=len(order), fontsize=9)
    fig.suptitle(
        f"{traj.robot_name}: joint trajectory ({len(traj.times)} waypoints, "
        f"time scale x{traj.time_scale:.2f}, peak |qdot|/limit "
        f"{traj.peak_velocity_ratio:.2f} at the nominal rate)"
    )
    if path is not None:
        _save_figure(fig, path)
    return fig


def plot_tool_path(traj: JointTrajectory, path: str | Path | None = None):
    """Tool path against the target path: top view, side view, residual.

    Returns the matplotlib Figure and writes it to ``path`` when given.
    """
    traj = _check_traj(traj)
    fig = _figure(figsize=(13, 4.2), layout="constrained")
    ax_top, ax_side, ax_err = fig.subplots(1, 3)
    tg, tp = traj.targets, traj.tool_positions
    bad = ~traj.converged
    for ax, (i, j), title in (
        (ax_top, (0, 1), "top view"),
        (ax_side, (0, 2), "side view"),
    ):
        ax.plot(tg[:, i], tg[:, j], "-", color="C1", lw=3, alpha=0.5, label="target path")
        ax.plot(tp[:, i], tp[:, j], "-", color="C0", lw=1.2, label="tool path (FK of IK)")
        ax.plot(tg[0, i], tg[0, j], "o", color="C2", label="start")
        if bad.any():
            ax.plot(tg[bad, i], tg[bad, j], "x", color="C3", label="IK not converged")
        ax.set_xlabel("x [m] (forward)")
        ax.set_ylabel("y [m] (left)" if j == 1 else "z [m] (up)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title)
        ax.grid(alpha=0.3)
    ax_top.legend(fontsize=8, loc="best")
    err_mm = np.maximum(traj.position_error * 1e3, 1e-12)
    ax_err.semilogy(traj.times, err_mm, color="C0", label="position residual [mm]")
    ax_err.semilogy(
        traj.times,
        np.maximum(np.rad2deg(traj.orientation_error), 1e-12),
        color="C4",
        label="orientation residual [deg]",
    )
    ax_err.axhline(1.0, color="C3", ls="--", lw=1, label="1 mm")
    ax_err.set_xlabel("time [s]")
    ax_err.set_ylabel("residual [mm] / [deg]")
    ax_err.set_title("IK residual per waypoint")
    ax_err.grid(alpha=0.3, which="both")
    ax_err.legend(fontsize=8)
    fig.suptitle(
        f"{traj.robot_name}: tool path vs target ({int(traj.converged.sum())}/{len(traj.status)} "
        f"waypoints converged, max residual {traj.position_error.max() * 1e3:.2g} mm)"
    )
    if path is not None:
        _save_figure(fig, path)
    return fig
