"""Inverse kinematics with Pinocchio: one tool pose or a whole tool path.

The tool position plus a tool orientation (gripper pointing down by
default; along a path fixed or one per waypoint) is solved by damped least squares with error-scaled
(Levenberg-Marquardt) damping and a step cap, joint limits enforced at every
iterate, a null-space pull toward a rest posture, warm starts along a
trajectory and an explicit per-waypoint :class:`IKStatus`
(:func:`solve_ik`, :func:`solve_ik_trajectory`, :func:`check_workspace`).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

try:  # LAPACK's Cholesky solve without numpy.linalg's per-call overhead
    from scipy.linalg.lapack import dposv as _dposv
except ImportError:  # pragma: no cover - scipy is optional
    _dposv = None

from .. import orientation as quat
from . import _checks as check
from .arm import _TWO_PI, Robot
from .calibration import Calibration, default_calibration

__all__ = [
    "IKOptions",
    "IKResult",
    "IKStatus",
    "TrajectoryIK",
    "check_workspace",
    "gripper_down",
    "solve_ik",
    "solve_ik_trajectory",
]


def gripper_down(yaw: float = 0.0) -> np.ndarray:
    """Tool orientation with the tool z axis pointing straight down.

    ``yaw`` [rad] turns the tool about the vertical; at 0 the tool x axis
    points along the base's -x (toward the robot), which is the PA-10 rest
    posture's orientation.
    """
    if isinstance(yaw, bool) or not isinstance(yaw, (int, float, np.integer, np.floating)):
        check.reject("robot.gripper_down", "yaw", "a number [rad]", check.describe(yaw),
                     TypeError)
    if not math.isfinite(yaw):
        check.reject("robot.gripper_down", "yaw", "a finite angle", repr(yaw))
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
        where = "robot.IKOptions"
        check.positive(self.max_iterations, where, "max_iterations", integer=True)
        check.positive(self.stall_iterations, where, "stall_iterations", integer=True)
        for nm in ("position_tolerance", "orientation_tolerance", "orientation_weight", "max_step"):
            check.positive(getattr(self, nm), where, nm)
        for nm in ("damping", "error_damping", "posture_gain", "posture_threshold"):
            check.nonnegative(getattr(self, nm), where, nm)
        if self.posture_gain > 1:
            check.reject(where, "posture_gain", "a value in [0, 1]", repr(self.posture_gain))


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


def _check_robot(robot: Any, function: str) -> Robot:
    if not isinstance(robot, Robot):
        check.reject(function, "robot", "a Robot from load_robot", check.describe(robot),
                     TypeError)
    return robot


#: what ``orientation`` may be along a path (:func:`solve_ik_trajectory`)
_PATH_ORIENTATIONS = ("'down', None (position only), a 3x3 rotation, or one per waypoint: "
                      "(T, 4) unit quaternions (w, x, y, z) or (T, 3, 3) rotations")


def _resolve_orientation(orientation: Any, function: str,
                         t_len: int | None = None) -> np.ndarray | None:
    """The target rotation: None (position only), a (3, 3) matrix or, when
    ``t_len`` is given (a path of that many waypoints), also a (T, 3, 3)
    sequence (:func:`rpdhmm.robot._checks.orientations`)."""
    if orientation is None:
        return None
    if isinstance(orientation, str):
        if orientation != "down":
            expected = ("'down', None (position only) or a 3x3 rotation" if t_len is None
                        else _PATH_ORIENTATIONS)
            check.reject(function, "orientation", expected, repr(orientation))
        return gripper_down()
    if t_len is None:
        return check.rotation(orientation, function, "orientation")
    return check.orientations(orientation, function, "orientation", t_len)


def _settings(
    function: str,
    robot: Robot,
    orientation: Any,
    options: Any,
    restarts: tuple[str, Any] | None,
    start: tuple[str, Any],
    t_len: int | None = None,
) -> tuple[np.ndarray | None, IKOptions, int, np.ndarray]:
    """The checked settings of an IK call: the target rotation (None: position
    only; with ``t_len``, a path's length, also a (T, 3, 3) sequence), the
    options, the restart count (``(name, value)``; 0 when None) and the start
    configuration (``(name, value)``; ``robot.rest`` when None)."""
    r_target = _resolve_orientation(orientation, function, t_len)
    opt = IKOptions() if options is None else options
    if not isinstance(opt, IKOptions):
        check.reject(function, "options", "IKOptions", check.describe(opt), TypeError)
    n = 0 if restarts is None else check.count(restarts[1], function, restarts[0])
    name, q = start
    q_init = robot.rest if q is None else robot.check_configuration(q, name, function=function)
    return r_target, opt, n, q_init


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
    function = "robot.solve_ik"
    _check_robot(robot, function)
    p_target = check.vector(position, function, "position", 3)
    r_target, opt, restarts, q_init = _settings(function, robot, orientation, options,
                                                ("restarts", restarts), ("q0", q0))
    return _solve_one(robot, p_target, r_target, q_init, opt, restarts, seed)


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


class _PerWaypoint:
    """What a per-waypoint ``status`` tells (:class:`TrajectoryIK`,
    :class:`~rpdhmm.robot.JointTrajectory`)."""

    status: tuple[IKStatus, ...]

    @property
    def converged(self) -> np.ndarray:
        """(T,) bool, True where the waypoint converged."""
        return np.array([s is IKStatus.CONVERGED for s in self.status], dtype=bool)

    @property
    def all_converged(self) -> bool:
        return bool(self.converged.all())


@dataclass(frozen=True)
class TrajectoryIK(_PerWaypoint):
    """IK along a trajectory: one row per waypoint.

    Attributes:
        q: (T, nq) joint positions, always inside the limits.
        status: per-waypoint :class:`IKStatus`.
        position_error: (T,) tool position residual [m].
        orientation_error: (T,) tool orientation residual [rad].
        iterations: (T,) iterations used (summed over attempts and passes).
        targets: (T, 3) target tool positions [m].
        target_orientations: (T, 4) target tool orientations, unit
            quaternions (w, x, y, z) with w >= 0 in the base frame, when the
            orientation was given per waypoint; None when it was fixed or
            position only.
    """

    q: np.ndarray
    status: tuple[IKStatus, ...]
    position_error: np.ndarray
    orientation_error: np.ndarray
    iterations: np.ndarray
    targets: np.ndarray
    target_orientations: np.ndarray | None = None

    @property
    def failed_waypoints(self) -> np.ndarray:
        """Indices of waypoints that did not converge."""
        return np.flatnonzero(~self.converged)


#: extra passes along a path whose first pass leaves reachable waypoints
#: unconverged (the default of :func:`solve_ik_trajectory`'s ``path_restarts``)
_PATH_RESTARTS = 4


def solve_ik_trajectory(
    robot: Robot,
    positions: Any,
    orientation: Any = "down",
    *,
    q_start: Any = None,
    options: IKOptions | None = None,
    start_restarts: int = 16,
    seed: int | None = 0,
    path_restarts: int = _PATH_RESTARTS,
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

    A redundant arm reaches most poses in several ways, and the warm start
    keeps the branch of waypoint 0's solution; along a path that turns the
    tool far (a pose path), that branch may run into a joint limit where
    another would not. So when waypoints are left unconverged that are not
    provably out of reach (:attr:`IKStatus.OUT_OF_REACH`), up to
    ``path_restarts`` more passes are made: the path tracked backward from
    its last waypoint, then forward from random in-limit configurations
    (seeded by ``seed``); the pass with the fewest unconverged waypoints is
    returned (the first on a tie; ``iterations`` sums every pass), unless it
    moves a joint farther between two waypoints than the first pass does or
    than ``options.max_step``. A path that converges at every waypoint is
    solved in one pass; ``path_restarts=0`` keeps the first pass always.

    Args:
        positions: (T, 3) tool positions [m] in the base frame.
        orientation: as in :func:`solve_ik` (fixed along the path), or one
            tool orientation per waypoint in the base frame: (T, 4) unit
            quaternions (w, x, y, z; ``q`` and ``-q`` are the same) or
            (T, 3, 3) rotation matrices. Each waypoint then tracks its own
            position and orientation; ``orientation_error`` is per waypoint
            either way.
    """
    function = "robot.solve_ik_trajectory"
    _check_robot(robot, function)
    targets = check.points(positions, function, "positions", (3,))
    r_target, opt, start_restarts, q_init = _settings(
        function, robot, orientation, options, ("start_restarts", start_restarts),
        ("q_start", q_start), len(targets))
    path_restarts = check.count(path_restarts, function, "path_restarts")
    return _solve_path(robot, targets, r_target, q_init, opt, start_restarts, seed, function,
                       path_restarts)


def _solve_path(robot: Robot, targets: np.ndarray, r_target: np.ndarray | None,
                q_start: np.ndarray, opt: IKOptions, start_restarts: int,
                seed: int | None, function: str = "robot.solve_ik_trajectory",
                path_restarts: int = _PATH_RESTARTS) -> TrajectoryIK:
    """:func:`solve_ik_trajectory` on checked arguments (``r_target``: None,
    one (3, 3) rotation, or (T, 3, 3), one per waypoint).

    The path is tracked forward from ``q_start``. When that leaves waypoints
    unconverged that are not provably out of reach, the warm start has
    usually carried the arm into a branch of its redundancy that runs into a
    joint limit further on (every pose reachable on its own, the path not):
    up to ``path_restarts`` further passes are made, the first tracking the
    path backward from its last waypoint, the others forward from random
    in-limit configurations, and the pass with the fewest unconverged
    waypoints is kept (the first on a tie), provided that no joint steps
    farther between two waypoints than in the first pass or than
    ``opt.max_step``. A path that converges at every waypoint is solved once,
    as before."""
    per_waypoint = r_target is not None and r_target.ndim == 3
    far = np.linalg.norm(targets - robot.base_point, axis=1) > robot.reach * (1.0 + 1e-9)
    best = _track(robot, targets, r_target, q_start, opt, start_restarts, seed, far)
    n_far = int(far.sum())
    iters = best[4].copy()
    # a further pass must not bring a larger joint step between two waypoints
    # than the first has (or than one solver step, opt.max_step)
    max_jump = max(_largest_step(best[0]), opt.max_step)
    rng = None
    for k in range(path_restarts):
        if _unconverged(best) <= n_far:
            break
        if k == 0:  # backward: the last waypoint first, its solution tracked to waypoint 0
            rev = _track(robot, targets[::-1], r_target[::-1] if per_waypoint else r_target,
                         q_start, opt, start_restarts, seed, far[::-1])
            cand = tuple(a[::-1] for a in rev)
        else:
            if rng is None:
                rng = np.random.default_rng(None if seed is None else [seed, 1])
            cand = _track(robot, targets, r_target, robot.random_configuration(rng), opt,
                          start_restarts, seed, far)
        iters += cand[4]
        if _unconverged(cand) < _unconverged(best) and _largest_step(cand[0]) <= max_jump:
            best = cand
    qs, status, pos_err, rot_err, _ = best
    quats = quat.from_matrix(r_target, function) if per_waypoint else None
    return TrajectoryIK(qs, tuple(status), pos_err, rot_err, iters, targets, quats)


def _unconverged(path: tuple) -> int:
    return sum(s is not IKStatus.CONVERGED for s in path[1])


def _largest_step(q: np.ndarray) -> float:
    """The largest change of a joint between two waypoints [rad]."""
    return float(np.abs(np.diff(q, axis=0)).max()) if len(q) > 1 else 0.0


def _track(robot: Robot, targets: np.ndarray, r_target: np.ndarray | None,
           q_start: np.ndarray, opt: IKOptions, start_restarts: int, seed: int | None,
           far: np.ndarray) -> tuple:
    """One pass along the path, warm-started from waypoint to waypoint:
    (q, status, position errors, orientation errors, iterations), arrays of T
    rows (``far``: the waypoints provably out of reach)."""
    t_len = len(targets)
    per_waypoint = r_target is not None and r_target.ndim == 3
    r_first = r_target[0] if per_waypoint else r_target
    qs = np.empty((t_len, robot.nq))
    status: list[IKStatus] = []
    pos_err = np.empty(t_len)
    rot_err = np.empty(t_len)
    iters = np.zeros(t_len, dtype=int)

    first = _solve_one(robot, targets[0], r_first, q_start, opt, start_restarts, seed)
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
        r_t = r_target[t] if per_waypoint else r_target
        if far[t]:
            res = _out_of_reach_result(robot, targets[t], r_t, prev.q)
            qs[t] = res.q
            status.append(res.status)
            pos_err[t], rot_err[t] = res.position_error, res.orientation_error
            continue
        att = _ik_attempt(robot, targets[t], r_t, prev, opt, allow_wrap=False)
        total_it = att[4]
        if att[0] is not IKStatus.CONVERGED and last_good is not None and last_good is not prev:
            cand = _ik_attempt(robot, targets[t], r_t, last_good, opt, allow_wrap=False)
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
    return qs, np.array(status, dtype=object), pos_err, rot_err, iters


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
    function = "robot.check_workspace"
    cal = default_calibration() if calibration is None else calibration
    if not isinstance(cal, Calibration):
        check.reject(function, "calibration", "a Calibration", check.describe(cal), TypeError)
    _check_robot(robot, function)
    r_target, opt, restarts, q_init = _settings(function, robot, orientation, options,
                                                ("restarts", restarts), ("q0", None))
    w, h = cal.image_size
    points = np.vstack([cal.workspace_corners(), cal.to_robot([[w / 2, h / 2]])])
    return [_solve_one(robot, p, r_target, q_init, opt, restarts, 0) for p in points]
