"""The world an executed verb moves in, and what it measures there.

A scene's objects become boxes at their calibrated positions (Sugiura et
al., IROS 2011, Sec. VI-C: the PA-10 moves real objects on a desk), resting
on supports; the trajector hangs from a simple gripper while it is carried
(the paper's grasp was made by hand, too). Everything here is geometry:
Pinocchio's collision library (coal) gives the distances between the arm's
URDF shapes, the gripper, the carried object and every other box, so the
success measures (:func:`check_execution`) need no physics engine; the
simulated world of :mod:`rpdhmm.robot.sim` renders the same boxes with MuJoCo.

The layout (:func:`build_world`):

* **vertical image plane** (the default calibration: image y up): the
  objects are cubes standing in the plane, each on a thin shelf fixed to a
  back board behind the plane, the board standing on a table whose top is
  the base's plane (z = 0), below the image. A desk seen at an angle puts
  objects at different image heights; in the vertical plane those are
  heights, so each object gets a shelf of its own.
* **horizontal plane** (``table_calibration``): the objects stand on one
  table top, their centres on the image plane.

Success of one executed verb (:func:`check_execution`, :class:`VerbGoal`):
the carried object's end position, taken back to data coordinates by the
calibration and into the verb's intrinsic frame (C1-C4, SPEC §4), within the
goal's box there (the same rule for every scene: the target comes from the
verb's frame, not from the scene); no contact between the arm, the gripper or
the carried object and any box other than the landmark (the carried object
may rest on its own support at the start and on the support where the verb
ends on one); joint positions within the limits and joint speeds within the
velocity limits at the executed timing; and the minimum clearance to every
other object.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from .. import robots as _robots
from . import _checks as check
from .arm import Robot
from .calibration import Calibration, default_calibration

__all__ = [
    "CONTACT_DISTANCE",
    "GRIPPER_LENGTH",
    "OBJECT_SIZE_PX",
    "Box",
    "ExecutionCheck",
    "VerbGoal",
    "World",
    "build_world",
    "check_execution",
    "clearance_radius",
    "distances",
    "goal_coordinates",
    "goal_target",
    "gripper_boxes",
    "tool_orientation",
]

#: Edge of an object's cube in image pixels: the demonstrator's objects are
#: about 24 px wide and place-on ends 24 px (two half heights) above its
#: landmark.
OBJECT_SIZE_PX = 24.0
#: Flange to the held object's centre [m]: ``load_robot("pa10",
#: tool_offset=GRIPPER_LENGTH)`` puts the tool point there.
GRIPPER_LENGTH = 0.08
#: Thickness of a shelf and of the back board [m].
_SLAB = 0.006
#: Distances at or below this count as contact [m].
CONTACT_DISTANCE = 1e-3


@dataclass(frozen=True)
class Box:
    """An axis-aligned box of the world.

    ``kind`` is ``"object"`` (a scene object, ``owner`` its id),
    ``"support"`` (the shelf or table patch an object rests on, ``owner``
    that object's id), ``"table"`` or ``"board"``.
    """

    name: str
    centre: np.ndarray
    half: np.ndarray
    kind: str
    owner: str | None = None


@dataclass(frozen=True)
class World:
    """Boxes at their calibrated positions, the trajector held by the gripper.

    ``boxes`` are the static boxes (the trajector's own cube is not among
    them: it moves with the tool); ``carried_half`` the trajector's half
    extents [m]; ``start_support`` / ``end_support`` the names of the boxes
    the trajector rests on at the start and the end (None: held in the air).
    """

    boxes: tuple[Box, ...]
    trajector: str
    landmark: str | None
    carried_half: np.ndarray
    calibration: Calibration
    start_support: str | None = None
    end_support: str | None = None
    vertical: bool = True

    def box(self, name: str) -> Box:
        for b in self.boxes:
            if b.name == name:
                return b
        raise KeyError(name)

    @property
    def objects(self) -> tuple[Box, ...]:
        """The boxes of the scene's other objects (landmark included)."""
        return tuple(b for b in self.boxes if b.kind == "object")


@dataclass(frozen=True)
class VerbGoal:
    """Where a verb puts its trajector, in the verb's intrinsic frame.

    The end point ``e`` of the carried object (data coordinates) is taken
    into the frame of type ``frame`` (origin at the landmark for C1 and C2,
    at the start for C3, at the centre for C4; :func:`rpdhmm.frames.make_frame`)
    and, with ``relative_to_start``, the start's frame coordinates are
    subtracted. The verb succeeded at its end when the result lies within
    ``low`` .. ``high`` on every axis; ``target`` is the nominal point
    (reported as the distance off it). ``ends_on`` is where it comes to
    rest: ``"landmark"`` (contact with it expected), ``"support"`` (a
    support is placed under the target) or None (held where it ends);
    ``starts_resting`` False for a verb whose object starts held in the air.
    """

    frame: str
    target: tuple[float, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    relative_to_start: bool = False
    ends_on: str | None = None
    starts_resting: bool = True
    description: str = ""

    def __post_init__(self) -> None:
        where = "robot.VerbGoal"
        if self.frame not in ("C1", "C2", "C3", "C4"):
            check.reject(where, "frame", "one of 'C1', 'C2', 'C3', 'C4' (a goal has one "
                         "landmark)", repr(self.frame))
        t = check.float_array(self.target, where, "target")
        lo = check.float_array(self.low, where, "low")
        hi = check.float_array(self.high, where, "high")
        if t.ndim != 1 or t.shape[0] not in (2, 3) or lo.shape != t.shape or hi.shape != t.shape:
            check.reject(where, "target", "target, low and high of one shape (2,) or (3,)",
                         f"shapes {t.shape}, {lo.shape}, {hi.shape}")
        if np.any(lo > t) or np.any(t > hi):
            check.reject(where, "target", "low <= target <= high on every axis",
                         f"low {lo.tolist()}, target {t.tolist()}, high {hi.tolist()}")
        if self.ends_on not in (None, "landmark", "support"):
            check.reject(where, "ends_on", "None, 'landmark' or 'support'", repr(self.ends_on))


def goal_target(goal: VerbGoal, scene: Any, trajector: str, landmark: str | None,
                point: Any = None) -> np.ndarray:
    """The goal's target in data coordinates for this scene (``point``:
    another point of the frame instead of the target, e.g. a box corner)."""
    from .. import frames

    frame = _frame(goal, scene, trajector, landmark)
    p = np.asarray(goal.target if point is None else point, dtype=float)
    if goal.relative_to_start:
        p = p + frames.to_intrinsic(np.asarray(scene.objects[trajector])[None], frame)[0]
    return frames.to_world(p[None], frame)[0]


def _frame(goal: VerbGoal, scene: Any, trajector: str, landmark: str | None):
    from .. import frames

    x1 = np.asarray(scene.objects[trajector], dtype=float)
    ref = None
    if goal.frame in ("C1", "C2"):
        if landmark is None:
            check.reject("robot.check_execution", "landmark", f"a landmark for a {goal.frame} "
                         "goal", "None")
        ref = np.asarray(scene.objects[landmark], dtype=float)
    return frames.make_frame(goal.frame, x1, ref, np.asarray(scene.center, dtype=float))


def goal_coordinates(goal: VerbGoal, scene: Any, trajector: str, landmark: str | None,
                     end: Any) -> np.ndarray:
    """An end point (data coordinates) in the goal's frame, relative to the
    start's frame coordinates with ``relative_to_start``: what
    :func:`check_execution` compares with ``goal.low`` .. ``goal.high``."""
    from .. import frames

    end = np.asarray(end, dtype=float)
    frame = _frame(goal, scene, trajector, landmark)
    e = frames.to_intrinsic(end[None], frame)[0]
    if goal.relative_to_start:
        e = e - frames.to_intrinsic(np.asarray(scene.objects[trajector], float)[None], frame)[0]
    return e


def build_world(scene: Any, trajector: str, landmark: str | None = None,
                calibration: Calibration | None = None, *,
                object_size_px: float = OBJECT_SIZE_PX, starts_resting: bool = True,
                end_support_at: Any = None) -> World:
    """The boxes of ``scene`` at their calibrated positions (2-D scenes).

    Every object is a cube of ``object_size_px`` pixels (scaled by the
    calibration); each resting object gets a support under it (a shelf in a
    vertical image plane, the table top in a horizontal one). The trajector's
    support at its start exists when ``starts_resting``; ``end_support_at``
    (data coordinates) adds one under the place a verb ends on.
    """
    function = "robot.build_world"
    cal = default_calibration() if calibration is None else calibration
    if not isinstance(cal, Calibration) or cal.kind != "plane":
        check.reject(function, "calibration", "a plane Calibration", check.describe(cal),
                     TypeError if not isinstance(cal, Calibration) else ValueError)
    if getattr(scene, "m", None) != 2:
        check.reject(function, "scene", "a 2-D Scene (image pixels)", check.describe(scene))
    if trajector not in scene.objects:
        check.reject(function, "trajector", f"one of {list(scene.objects)}", repr(trajector))
    if landmark is not None and landmark not in scene.objects:
        check.reject(function, "landmark", f"None or one of {list(scene.objects)}",
                     repr(landmark))
    size = check.positive(object_size_px, function, "object_size_px")
    xa, ya = np.array(cal.x_axis), np.array(cal.y_axis)
    normal = np.cross(xa, ya)  # out of the image
    vertical = abs(ya[2]) > 0.5
    half_len = 0.5 * size * cal.scale
    half = np.abs(xa) * half_len + np.abs(ya) * half_len + np.abs(normal) * half_len
    up = ya if vertical else normal
    boxes: list[Box] = []
    depth = -normal  # behind the image plane (away from the viewer)

    def support(name: str, owner: str, centre: np.ndarray) -> Box:
        bottom = centre - up * half_len
        if vertical:  # a shelf from the object's front face back to the board
            reach = 2 * half_len + 2 * _SLAB
            c = bottom - up * (_SLAB / 2) + depth * (reach / 2 - half_len)
            h = np.abs(xa) * (half_len + 0.004) + np.abs(up) * (_SLAB / 2) \
                + np.abs(depth) * (reach / 2)
        else:  # a patch of the table top under it
            c = bottom - up * (_SLAB / 2)
            h = np.abs(xa) * (half_len + 0.004) + np.abs(ya) * (half_len + 0.004) \
                + np.abs(up) * (_SLAB / 2)
        return Box(name, c, h, "support", owner)

    centres = {k: cal.to_robot(np.asarray(v, dtype=float)[None])[0]
               for k, v in scene.objects.items()}
    for k, c in centres.items():
        if k != trajector:
            boxes.append(Box(k, c, half.copy(), "object", k))
        if k != trajector or starts_resting:
            boxes.append(support(f"{k}/support", k, c))
    end_name = None
    if end_support_at is not None:
        p = check.vector(end_support_at, function, "end_support_at", 2)
        boxes.append(support(f"{trajector}/end support", trajector, cal.to_robot(p[None])[0]))
        end_name = f"{trajector}/end support"
    corners = cal.workspace_corners()
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    if vertical:
        board_c = 0.5 * (lo + hi) + depth * (half_len + 2 * _SLAB + _SLAB / 2)
        board_c[2] = 0.5 * hi[2]
        board_h = np.abs(xa) * (0.5 * np.ptp(corners @ xa) + 0.04) \
            + np.abs(depth) * (_SLAB / 2) + np.array([0.0, 0.0, 0.5 * hi[2]])
        boxes.append(Box("board", board_c, board_h, "board"))
        top = 0.0
    else:
        top = float(lo[2]) - half_len - _SLAB
    centre_xy = 0.5 * (lo + hi)
    table_half = np.array([max(0.5 * (hi[0] - lo[0]) + 0.12, 0.2),
                           max(0.5 * (hi[1] - lo[1]) + 0.12, 0.2), 0.015])
    boxes.append(Box("table", np.array([centre_xy[0], centre_xy[1], top - 0.015]), table_half,
                     "table"))
    return World(tuple(boxes), trajector, landmark, half.copy(), cal,
                 start_support=f"{trajector}/support" if starts_resting else None,
                 end_support=end_name, vertical=vertical)


def tool_orientation(calibration: Calibration | None = None) -> np.ndarray:
    """The gripper's orientation in the world, (3, 3): its z axis (the
    approach) into the image plane, away from the viewer; its x axis (the
    fingers' side) along the image's x. In the default vertical plane the
    hand comes from the robot's side, horizontally, so the arm stays in front
    of the plane and never reaches over or under another object; in the
    table plane it points down."""
    cal = default_calibration() if calibration is None else calibration
    if not isinstance(cal, Calibration) or cal.kind != "plane":
        check.reject("robot.tool_orientation", "calibration", "a plane Calibration",
                     check.describe(cal), TypeError if not isinstance(cal, Calibration)
                     else ValueError)
    xa, ya = np.array(cal.x_axis), np.array(cal.y_axis)
    return np.column_stack([xa, -ya, -np.cross(xa, ya)])


def gripper_boxes(half: np.ndarray, tool_offset: float = GRIPPER_LENGTH
                  ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The gripper as boxes in the flange frame (``tool0``, z out of the
    flange): a palm at the flange and two fingers down the held object's
    sides; ``(name, centre, half extents)``. ``half`` is the held object's
    half extents [m], ``tool_offset`` the flange-to-object-centre distance."""
    palm_len = max(tool_offset - 2.0 * float(half.max()) - 0.005, 0.01)
    side = float(half.max())
    fingers_top = palm_len
    fingers_len = tool_offset - fingers_top
    out = [("palm", np.array([0.0, 0.0, palm_len / 2]), np.array([0.035, 0.035, palm_len / 2]))]
    for sign, name in ((1.0, "finger+"), (-1.0, "finger-")):
        out.append((name, np.array([sign * (side + 0.004), 0.0, fingers_top + fingers_len / 2]),
                    np.array([0.004, 0.012, fingers_len / 2])))
    return out


def clearance_radius(calibration: Calibration | None = None, *,
                     object_size_px: float = OBJECT_SIZE_PX,
                     tool_offset: float = GRIPPER_LENGTH,
                     contact_distance: float = CONTACT_DISTANCE) -> float:
    """The distance [px] between the held object's centre and another
    object's centre beyond which :func:`check_execution` finds no contact
    with that object, whatever the direction.

    Built from the boxes themselves (:func:`build_world`,
    :func:`gripper_boxes`, :func:`tool_orientation`): for every moving box
    (the carried cube, the fingers, the palm) and every box of another
    object (its cube, its support) whose extents across the image plane
    overlap (the palm stays in front of the objects and drops out), the
    centres' offsets in the image plane at which the two boxes come within
    ``contact_distance`` fill a rectangle; the radius is the farthest corner
    of those rectangles from the object's centre. A ball of this radius about
    every other object, kept by the carried centre (``clearance=`` of
    :meth:`rpdhmm.VerbModel.generate`), therefore rules out every contact of
    the carried object and the gripper with it at the generated positions
    (conservative: along the image axes less distance would do). In the
    default calibration it is the finger (8 mm beyond the cube's side) against
    the shelf's far corner (4 px wider than the cube and 4 px under it) plus
    the contact distance: about 40.9 px. The arm's own links are not part of
    it (with :func:`tool_orientation` they stay in front of the plane).
    """
    from ..data import Scene

    function = "robot.clearance_radius"
    cal = default_calibration() if calibration is None else calibration
    size = check.positive(object_size_px, function, "object_size_px")
    tool_offset = check.positive(tool_offset, function, "tool_offset")
    eps = check.nonnegative(contact_distance, function, "contact_distance")
    far = 10.0 * size  # the other object, well apart (only offsets count)
    world = build_world(Scene({"held": [0.0, 0.0], "other": [far, 0.0]}), "held", None, cal,
                        object_size_px=size)
    xa, ya = np.array(cal.x_axis), np.array(cal.y_axis)
    normal = np.cross(xa, ya)
    rot = tool_orientation(cal)
    tool_point = np.array([0.0, 0.0, tool_offset])
    moving = [(np.zeros(3), world.carried_half)]
    for _name, c, h in gripper_boxes(world.carried_half, tool_offset):
        moving.append((rot @ (c - tool_point), np.abs(rot) @ h))  # about the held centre
    centre = world.box("other").centre
    others = [(b.centre - centre, b.half) for b in world.boxes if b.owner == "other"]
    radius = 0.0
    for cm, hm in moving:
        for co, ho in others:
            d = co - cm
            if abs(d @ normal) > (hm + ho) @ np.abs(normal) + eps:
                continue  # apart across the plane at every offset
            a = abs(d @ xa) + (hm + ho) @ np.abs(xa) + eps
            b = abs(d @ ya) + (hm + ho) @ np.abs(ya) + eps
            radius = max(radius, math.hypot(a, b))
    return radius / cal.scale


# ----------------------------------------------------------------------------- distances


@dataclass
class _Geometry:
    """The arm, gripper, carried object and world boxes as one Pinocchio
    geometry model with the pairs whose distances the measures need."""

    model: Any
    geom: Any
    pairs: list[tuple[str, str]]  # (moving part, world box) per collision pair


def _geometry(robot: Robot, world: World, tool_offset: float) -> _Geometry:
    import coal

    model = robot.model
    text = _robots.urdf_text(_robots.PA10_URDF) if robot.name == "pa10" else None
    if text is None:
        check.reject("robot.check_execution", "robot", "the PA-10 (its URDF has the "
                     "collision shapes)", repr(robot.name))
    geom = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.COLLISION)
    moving = [o.name for o in geom.geometryObjects]
    flange = model.frames[model.getFrameId("tool0")]
    joint = flange.parentJoint
    for name, c, h in gripper_boxes(world.carried_half, tool_offset):
        placement = flange.placement * pin.SE3(np.eye(3), c)
        geom.addGeometryObject(pin.GeometryObject(name, joint, placement, coal.Box(*(2 * h))))
        moving.append(name)
    carried = flange.placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, tool_offset]))
    geom.addGeometryObject(pin.GeometryObject("carried", joint, carried,
                                              coal.Box(*(2 * world.carried_half))))
    moving.append("carried")
    n_moving = len(moving)
    for b in world.boxes:
        geom.addGeometryObject(pin.GeometryObject(b.name, 0, pin.SE3(np.eye(3), b.centre),
                                                  coal.Box(*(2 * b.half))))
    pairs = []
    for i, mname in enumerate(moving):
        for j, b in enumerate(world.boxes):
            geom.addCollisionPair(pin.CollisionPair(i, n_moving + j))
            pairs.append((mname, b.name))
    return _Geometry(model, geom, pairs)


def distances(robot: Robot, world: World, q: Any, tool_offset: float = GRIPPER_LENGTH
              ) -> tuple[list[tuple[str, str]], np.ndarray]:
    """Distances [m] between every moving part (arm shapes, gripper, carried
    object) and every world box for each configuration of ``q`` (T, nq):
    ``(pairs, D)`` with D of shape (T, len(pairs)); 0 or less is contact."""
    qs = np.atleast_2d(np.asarray(q, dtype=float))
    g = _geometry(robot, world, tool_offset)
    data = g.model.createData()
    gdata = pin.GeometryData(g.geom)
    for req in gdata.distanceRequests:
        req.enable_signed_distance = True
    out = np.empty((len(qs), len(g.pairs)))
    for t, qt in enumerate(qs):
        pin.computeDistances(g.model, data, g.geom, gdata, qt)
        out[t] = [r.min_distance for r in gdata.distanceResults]
    return g.pairs, out


# ----------------------------------------------------------------------------- success


@dataclass(frozen=True)
class ExecutionCheck:
    """The success measures of one executed verb (:func:`check_execution`).

    Attributes:
        success: every criterion below holds.
        end: the carried object's end point in data coordinates.
        target: the goal's target there; ``end_error`` the distance [data
            units] and ``end_error_m`` [m] between them; ``in_goal`` the end
            lies inside the goal's box (``goal_coordinates``: the end in the
            goal's frame).
        contacts: world box -> (first waypoint, moving part) of each contact
            that is not allowed; ``allowed_contacts`` the same for the
            allowed ones (the landmark, the supports the object rests on).
        clearance: every other object -> its minimum distance [m] from the
            arm, gripper and carried object over the whole motion (its
            support included: a shelf is part of what it stands on).
        within_position_limits, within_velocity_limits, peak_velocity_ratio:
            the joint limits at the executed timing.
        reasons: one line per failed criterion (empty on success).
    """

    success: bool
    end: np.ndarray
    target: np.ndarray
    end_error: float
    end_error_m: float
    in_goal: bool
    goal_coordinates: np.ndarray
    contacts: Mapping[str, tuple[int, str]]
    allowed_contacts: Mapping[str, tuple[int, str]]
    clearance: Mapping[str, float]
    within_position_limits: bool
    within_velocity_limits: bool
    peak_velocity_ratio: float
    reasons: tuple[str, ...] = field(default_factory=tuple)

    @property
    def min_clearance(self) -> float:
        """The smallest clearance to any other object [m] (inf: none)."""
        return min(self.clearance.values(), default=math.inf)


def check_execution(robot: Robot, traj: Any, world: World, goal: VerbGoal, scene: Any, *,
                    tool_offset: float = GRIPPER_LENGTH,
                    contact_distance: float = CONTACT_DISTANCE,
                    velocity_tolerance: float = 1e-9) -> ExecutionCheck:
    """Measure one executed verb in ``world`` (see the module docstring).

    ``traj`` is the :class:`~rpdhmm.robot.JointTrajectory` executed with the
    tool point at the held object's centre (``load_robot(...,
    tool_offset=tool_offset)``); ``scene`` the 2-D scene ``world`` was built
    from; ``goal`` the verb's :class:`VerbGoal`.
    """
    function = "robot.check_execution"
    from .trajectory import JointTrajectory

    if not isinstance(traj, JointTrajectory):
        check.reject(function, "traj", "a JointTrajectory", check.describe(traj), TypeError)
    if not isinstance(world, World):
        check.reject(function, "world", "a World from build_world", check.describe(world),
                     TypeError)
    if not isinstance(goal, VerbGoal):
        check.reject(function, "goal", "a VerbGoal", check.describe(goal), TypeError)
    tool_offset = check.nonnegative(tool_offset, function, "tool_offset")
    contact_distance = check.nonnegative(contact_distance, function, "contact_distance")
    cal = world.calibration
    end_robot = np.asarray(traj.tool_positions[-1], dtype=float)
    end = cal.to_image(end_robot[None])[0][:2]
    target = goal_target(goal, scene, world.trajector, world.landmark)
    coords = goal_coordinates(goal, scene, world.trajector, world.landmark, end)
    in_goal = bool(np.all(coords >= np.asarray(goal.low) - 1e-9)
                   and np.all(coords <= np.asarray(goal.high) + 1e-9))
    end_error = float(np.linalg.norm(end - target))
    end_error_m = float(np.linalg.norm(end_robot - cal.to_robot(target[None])[0]))

    pairs, dist = distances(robot, world, traj.q, tool_offset)
    kinds = {b.name: b for b in world.boxes}
    allowed_boxes = set()
    if world.landmark is not None:  # the landmark and the shelf it stands on
        allowed_boxes |= {world.landmark, f"{world.landmark}/support"}
    contacts: dict[str, tuple[int, str]] = {}
    allowed: dict[str, tuple[int, str]] = {}
    touching = dist <= contact_distance
    for k, (part, box) in enumerate(pairs):
        hits = np.flatnonzero(touching[:, k])
        if not len(hits):
            continue
        first = int(hits[0])
        ok = box in allowed_boxes or (part == "carried"
                                      and box in (world.start_support, world.end_support))
        target_map = allowed if ok else contacts
        if box not in target_map or first < target_map[box][0]:
            target_map[box] = (first, part)
    clearance: dict[str, float] = {}
    for k, (_part, box) in enumerate(pairs):
        b = kinds[box]
        if b.kind not in ("object", "support") or b.owner in (world.trajector, world.landmark):
            continue
        owner = b.owner
        clearance[owner] = min(clearance.get(owner, math.inf), float(dist[:, k].min()))
    within_pos = bool(traj.within_limits)
    if len(traj.times) > 1:
        ratio = float((np.abs(traj.velocities()) / traj.velocity_limits).max())
    else:
        ratio = 0.0
    within_vel = ratio <= 1.0 + velocity_tolerance
    reasons = []
    if not in_goal:
        reasons.append(f"ends {end_error:.1f} px ({1e3 * end_error_m:.0f} mm) from the target, "
                       f"outside the goal ({_box_text(coords, goal)})")
    for box, (t, part) in sorted(contacts.items(), key=lambda kv: kv[1][0]):
        reasons.append(f"{part} touches {box} at waypoint {t}")
    if not within_pos:
        reasons.append("a joint leaves its position limits")
    if not within_vel:
        reasons.append(f"joint speed {ratio:.2f} x its limit")
    return ExecutionCheck(
        success=not reasons, end=end, target=target, end_error=end_error,
        end_error_m=end_error_m, in_goal=in_goal, goal_coordinates=coords,
        contacts=contacts, allowed_contacts=allowed, clearance=clearance,
        within_position_limits=within_pos, within_velocity_limits=within_vel,
        peak_velocity_ratio=ratio, reasons=tuple(reasons))


def _box_text(coords: np.ndarray, goal: VerbGoal) -> str:
    names = "xyz"
    parts = []
    for i, (c, lo, hi) in enumerate(zip(coords, goal.low, goal.high)):
        if c < lo - 1e-9 or c > hi + 1e-9:
            parts.append(f"{names[i]} {c:.1f} not in [{lo:g}, {hi:g}]")
    rel = "relative to the start, " if goal.relative_to_start else ""
    return f"{goal.frame} frame, {rel}" + ", ".join(parts)

