"""Benchmark of the robot inverse kinematics (SPEC §8).

Cases, on each arm with the gripper pointing down (the PA-10; the Franka
Panda and the UR5 when ``example-robot-data`` is installed):

* a warm-started 100-waypoint trajectory (a place-on arc of 100 frames
  mapped with the default calibration): time per trajectory and per
  waypoint, target <= 10 ms per 100 waypoints on the PA-10;
* a 100-waypoint pose path (position and orientation per waypoint, from
  the arm's rest pose: 0.10 m forward, 0.12 m sideways and back, 0.06 m up,
  tilting 60 degrees about a horizontal axis as in pouring and turning 45
  degrees about the vertical, smooth start and stop), warm-started: time per
  waypoint and convergence, beside the gripper-down arc;
* single poses from the rest posture (FK of seeded random in-limit
  configurations, position + that pose's orientation): time per solve,
  first-attempt and with-restart success.

Each solver is measured on: time (wall and CPU), convergence, joint-limit
violations (a configuration more than ``LIMIT_TOL`` outside a limit; the
largest overshoot is printed too), tracking error of the returned
configuration (position in mm, orientation in degrees, from forward
kinematics, median and max), iterations and, along the trajectory, the
largest joint step between two waypoints.

Peers, run in the same process on the same targets:

* pink (``pin-pink``), the maintained differential-IK library built on
  Pinocchio, with its recommended set-up: a ``FrameTask`` on the tool frame,
  a ``PostureTask`` toward the rest posture, the configuration limits of the
  model (``ConfigurationLimit``) and a ``VelocityLimit``, each step a QP
  solved by daqp through qpsolvers (pink's examples pick daqp when it is
  installed: a dual active-set solver for small dense QPs, MIT-licensed, as
  fast as quadprog (GPL) on these QPs, about 4 times faster than proxqp, which
  at its default tolerance steps past the limits). Its gains are set to
  rpdhmm's (see ``_PinkIK``) and it is stopped by rpdhmm's rule (same
  tolerances, iteration cap and stall test) with the same restarts. Three
  variants: the posture task always on (as pink's examples), switched off
  below rpdhmm's posture threshold (rpdhmm's schedule), and no posture task.
  Skipped, with a printed line, when pin-pink (>= 4.4) or daqp is not
  installed.
* on the PA-10, the damped least-squares loop of Pinocchio's
  inverse-kinematics example (examples/inverse-kinematics.py,
  ``v = -J^T (J J^T + 1e-12 I)^-1 e`` on the SE(3) log error, integrated with
  step DT, no joint limits), with its DT = 0.1 and with full steps (DT = 1),
  stopped at the same 1e-7 error as rpdhmm.

BLAS/OpenMP threads are pinned to 1 (environment before numpy is imported,
and threadpoolctl when available). Times are wall-clock medians over repeats
(min in brackets) and medians of the process's CPU time, which a loaded
machine inflates less; the machine's load average is printed with the
results.

    python bench/bench_ik.py [--quick]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import os
import platform
import time
from dataclasses import dataclass

import _setup  # noqa: F401  (one BLAS thread, the source checkout when not installed)
import numpy as np
import pinocchio as pin

from rpdhmm.robot import (
    IKOptions,
    RobotDataMissingError,
    default_calibration,
    gripper_down,
    load_robot,
    solve_ik,
    solve_ik_trajectory,
)

try:
    import pink
    import qpsolvers
    from pink.exceptions import PinkError
    from pink.limits import ConfigurationLimit, VelocityLimit
    from pink.tasks import FrameTask, PostureTask
except ImportError as _exc:
    pink = None
    _PINK_MISSING = f"pin-pink is not installed ({_exc}); pip install pin-pink daqp"
else:
    if "daqp" not in qpsolvers.available_solvers:
        _PINK_MISSING = "its QP solver daqp is not installed; pip install daqp"
    elif tuple(int(v) for v in pink.__version__.split(".")[:2]) < (4, 4):
        # VelocityLimit takes a custom bound from 4.4 on
        _PINK_MISSING = f"pin-pink {pink.__version__} is older than 4.4; pip install -U pin-pink"
    else:
        _PINK_MISSING = None

SEED = 12345
TARGET_MS_PER_100 = 10.0
#: rad: a configuration farther than this outside a joint limit is a violation
LIMIT_TOL = 1e-9
RESTARTS = 8

#: pink's set-up (see _PinkIK)
PINK_SOLVER = "daqp"
PINK_PRIMAL_TOL = 1e-12
PINK_POSTURE_COST = 1e-3
PINK_POSTURE_GAIN = 0.1
PINK_VARIANTS = (
    ("always", "pink, posture task always on"),
    ("coarse", "pink, posture task off below 1e-4 m"),
    ("off", "pink, no posture task"),
)


def _blas_one_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def _arc(frames: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, frames)
    s = 0.5 - 0.5 * np.cos(np.pi * s)
    start, end = np.array([60.0, 50.0]), np.array([250.0, 90.0])
    pts = start + (end - start) * s[:, None]
    pts[:, 1] += 120.0 * np.sin(np.pi * s)
    return pts


def _pose_path(robot, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions (T, 3) and tool rotations (T, 3, 3) of the pose-path case."""
    from rpdhmm import orientation as quat

    s = np.linspace(0.0, 1.0, frames)
    s = 0.5 - 0.5 * np.cos(np.pi * s)
    rest = robot.tool_pose(robot.rest)
    xyz = rest[:3, 3] + np.c_[0.10 * s, 0.12 * np.sin(np.pi * s), 0.06 * s]
    turn = quat.multiply(quat.exp_map(np.deg2rad(45.0) * s[:, None] * [0.0, 0.0, 1.0]),
                         quat.exp_map(np.deg2rad(60.0) * s[:, None] * [1.0, 0.0, 0.0]))
    return xyz, quat.to_matrix(turn) @ rest[:3, :3]


def _peer_dls(
    robot, target: pin.SE3, q0: np.ndarray, dt: float, eps: float = 1e-7, it_max: int = 1000
):
    """Pinocchio example's DLS loop on the tool frame (no joint limits)."""
    model, data, fid = robot.model, robot.data, robot.tool_frame_id
    q = q0.copy()
    damp = 1e-12
    for i in range(it_max + 1):
        pin.framesForwardKinematics(model, data, q)
        i_m_d = data.oMf[fid].actInv(target)
        err = pin.log(i_m_d).vector
        if np.linalg.norm(err) < eps:
            return q, True, i
        if i == it_max:
            break
        jac = pin.computeFrameJacobian(model, data, q, fid)
        jac = -pin.Jlog6(i_m_d.inverse()) @ jac
        v = -jac.T @ np.linalg.solve(jac @ jac.T + damp * np.eye(6), err)
        q = pin.integrate(model, q, v * dt)
    return q, False, it_max


@dataclass
class _Attempt:
    q: np.ndarray
    converged: bool
    iterations: int
    cost: float


class _PinkIK:
    """pink's differential IK iterated to one pose, stopped by rpdhmm's rule.

    Set-up, pink's recommended one with rpdhmm's gains (``IKOptions()``):

    * ``FrameTask`` on the tool frame: position cost 1 [cost/m], orientation
      cost ``orientation_weight`` = 0.3 [cost/rad] (rpdhmm's metres per
      radian), Levenberg-Marquardt damping ``error_damping / 2`` = 0.5 (pink
      adds ``lm_damping * |W e|^2``, rpdhmm ``error_damping * |W e|^2 / 2``),
      gain 1 (dead-beat). With pink's example values (orientation cost 1,
      lm_damping 1) it took more iterations and converged less often on the
      UR5.
    * ``PostureTask`` toward ``robot.rest``, cost 1e-3 [cost/rad] (pink's
      examples), gain 0.1 (rpdhmm's ``posture_gain``: at pink's default 1 the
      null-space part jumps toward the rest posture in one step, on the Panda
      up to 12 degrees between two waypoints instead of 1.5). Mode
      ``"always"``: in every step (pink's usage); ``"coarse"``: while
      rpdhmm's weighted error exceeds its ``posture_threshold`` (rpdhmm's
      schedule); ``"off"``: never. Restarts go without it, as
      rpdhmm's.
    * Tikhonov damping ``damping`` = 1e-8 (rpdhmm's lambda_0).
    * ``ConfigurationLimit`` (pink's default gain 0.5) and a ``VelocityLimit``
      of ``max_step`` = 0.3 rad with dt = 1, i.e. the same cap on a joint's
      change per iteration as rpdhmm's.
    * daqp with ``primal_tol`` 1e-12: at daqp's default (1e-6) the UR5's
      iterates ended up to 1e-6 rad past a limit and pink's own limit check
      refused to continue (NotWithinConfigurationLimits).

    Stop: position error <= ``position_tolerance`` (1e-7 m) and orientation
    error <= ``orientation_tolerance`` (1e-6 rad), at most ``max_iterations``
    (200), stalled after ``stall_iterations`` (30) without a 1e-3 relative
    improvement of rpdhmm's cost; errors as rpdhmm's (base-frame position,
    ``log3(R_target R^T)``). A QP failure or a limit refusal ends the attempt
    (counted in ``errors``).
    """

    def __init__(self, robot, posture: str):
        opt = IKOptions()
        model = robot.model
        self.robot, self.opt, self.mode = robot, opt, posture
        self.fid = robot.tool_frame_id
        self.conf = pink.Configuration(model, model.createData(), robot.rest)
        self.frame = FrameTask(
            robot.tool_frame,
            position_cost=1.0,
            orientation_cost=opt.orientation_weight,
            lm_damping=opt.error_damping / 2.0,
        )
        self.posture = PostureTask(cost=PINK_POSTURE_COST, gain=PINK_POSTURE_GAIN)
        self.posture.set_target(robot.rest)
        self.limits = [
            ConfigurationLimit(model),
            VelocityLimit(model, np.full(model.nv, opt.max_step)),
        ]
        self.errors = 0

    def attempt(self, target: pin.SE3, q0: np.ndarray, posture: bool) -> _Attempt:
        opt, conf, fid = self.opt, self.conf, self.fid
        w2 = opt.orientation_weight**2
        tol_p2, tol_r2 = opt.position_tolerance**2, opt.orientation_tolerance**2
        pull_cost = 0.5 * opt.posture_threshold**2
        p_t, r_t = target.translation, target.rotation
        use_posture = posture and self.mode != "off"
        conf.update(q0)
        self.frame.set_target(target)
        best = None
        since_best = 0
        it = 0
        while True:
            pose = conf.data.oMf[fid]
            e_p = p_t - pose.translation
            e_r = pin.log3(r_t @ pose.rotation.T)
            pos2, rot2 = float(e_p @ e_p), float(e_r @ e_r)
            cost = 0.5 * (pos2 + w2 * rot2)
            if best is None or cost < best.cost * (1.0 - 1e-3):
                since_best = 0
            else:
                since_best += 1
            if best is None or cost < best.cost:
                best = _Attempt(conf.q.copy(), False, it, cost)
            if pos2 <= tol_p2 and rot2 <= tol_r2:
                return _Attempt(conf.q.copy(), True, it, cost)
            if it >= opt.max_iterations or since_best >= opt.stall_iterations:
                break
            it += 1
            if use_posture and (self.mode == "always" or cost > pull_cost):
                tasks = [self.frame, self.posture]
            else:
                tasks = [self.frame]
            try:
                v = pink.solve_ik(
                    conf,
                    tasks,
                    1.0,
                    solver=PINK_SOLVER,
                    damping=opt.damping,
                    limits=self.limits,
                    primal_tol=PINK_PRIMAL_TOL,
                )
            except PinkError:
                self.errors += 1
                break
            conf.integrate_inplace(v, 1.0)
        best.iterations = it
        return best

    def solve(self, target: pin.SE3, q0: np.ndarray, restarts: int, seed: int = 0):
        """rpdhmm's ``_solve_one`` restart scheme around :meth:`attempt`."""
        best = self.attempt(target, q0, posture=True)
        attempts, iterations = 1, best.iterations
        if not best.converged and restarts:
            rng = np.random.default_rng(seed)
            for k in range(restarts):
                first_free = k == 0 and self.mode != "off"
                start = q0 if first_free else self.robot.random_configuration(rng)
                res = self.attempt(target, start, posture=False)
                attempts += 1
                iterations += res.iterations
                if res.converged or (not best.converged and res.cost < best.cost):
                    best = res
                if best.converged:
                    break
        return best, attempts, iterations

    def trajectory(self, targets, q_first: np.ndarray):
        """Warm-started along the path; a failed waypoint is retried from the
        last converged one, as rpdhmm's ``solve_ik_trajectory``."""
        prev, last_good = q_first, None
        qs, ok, iters = [], [], []
        for target in targets:
            att = self.attempt(target, prev, posture=True)
            total = att.iterations
            if not att.converged and last_good is not None and last_good is not prev:
                cand = self.attempt(target, last_good, posture=True)
                total += cand.iterations
                if cand.converged or cand.cost < att.cost:
                    att = cand
            qs.append(att.q)
            ok.append(att.converged)
            iters.append(total)
            prev = att.q
            if att.converged:
                last_good = att.q
        return np.array(qs), np.array(ok), np.array(iters)


def _time(fn, repeats: int):
    """Median and min wall time, median CPU time of this process, last result."""
    walls, cpus = [], []
    out = None
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return float(np.median(walls)), float(np.min(walls)), float(np.median(cpus)), out


def _fmt_ms(median_s: float, min_s: float) -> str:
    return f"{median_s * 1e3:.2f} ({min_s * 1e3:.2f})"


def _overshoot(robot, qs: np.ndarray) -> np.ndarray:
    """Per configuration, the largest distance [rad] outside a joint limit."""
    qs = np.atleast_2d(qs)
    return np.maximum(np.maximum(robot.lower - qs, qs - robot.upper).max(axis=1), 0.0)


def _tracking(robot, qs: np.ndarray, targets: list) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and orientation [rad] errors of each q against its target."""
    pos, rot = [], []
    for q, target in zip(qs, targets):
        pose = robot.tool_pose(q)
        pos.append(np.linalg.norm(target.translation - pose[:3, 3]))
        rot.append(np.linalg.norm(pin.log3(target.rotation @ pose[:3, :3].T)))
    return np.array(pos), np.array(rot)


def _g(x: float) -> str:
    return "0" if x == 0 else f"{x:.2g}"


def _quality(robot, qs, targets) -> dict:
    over = _overshoot(robot, qs)
    pos, rot = _tracking(robot, qs, targets)
    worst = float(over.max())
    viol = f"{int((over > LIMIT_TOL).sum())}"
    if worst > 0:
        viol += f" (max {worst:.1g} rad)"
    return {
        "viol": viol,
        "pos": f"{_g(np.median(pos) * 1e3)} / {_g(pos.max() * 1e3)}",
        "rot": f"{_g(np.degrees(np.median(rot)))} / {_g(np.degrees(rot.max()))}",
    }


def _pink_peers(robot):
    if pink is not None and _PINK_MISSING is None:
        return [(_PinkIK(robot, mode), label) for mode, label in PINK_VARIANTS]
    return []


def _trajectory_table(robot, targets_xyz, rot, repeats, peer_repeats, with_example, peers,
                      case: str = "warm-started trajectory"):
    """``rot``: the fixed gripper-down rotation (3, 3) or one per waypoint (T, 3, 3)."""
    per_waypoint = rot.ndim == 3
    orientation = rot if per_waypoint else "down"
    targets = [pin.SE3(rot[t] if per_waypoint else rot, p) for t, p in enumerate(targets_xyz)]
    first = solve_ik_trajectory(robot, targets_xyz, orientation)
    q_first = first.q[0]
    med, mn, cpu, ik = _time(
        lambda: solve_ik_trajectory(robot, targets_xyz, orientation, q_start=q_first), repeats
    )
    rows = [("rpdhmm `solve_ik_trajectory`", med, mn, cpu, ik.q, ik.converged, ik.iterations)]

    if with_example:

        def example(dt):
            q, qs, ok = q_first.copy(), [], []
            for target in targets:
                q, conv, _ = _peer_dls(robot, target, q, dt)
                qs.append(q)
                ok.append(conv)
            return np.array(qs), np.array(ok)

        for dt in (0.1, 1.0):
            med, mn, cpu, (qs, ok) = _time(lambda dt=dt: example(dt), peer_repeats)
            rows.append((f"Pinocchio example DLS, DT = {dt:g}", med, mn, cpu, qs, ok, None))

    for solver, label in peers:
        med, mn, cpu, (qs, ok, its) = _time(
            lambda s=solver: s.trajectory(targets, q_first), peer_repeats
        )
        rows.append((label, med, mn, cpu, qs, ok, its))

    n = len(targets)
    lines = [
        f"| {n}-waypoint {case} | wall ms | CPU ms | µs per waypoint (CPU) | "
        "converged | joint-limit violations | position error mm, median / max | "
        "orientation error deg, median / max | iterations per waypoint | "
        "largest joint step deg |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, med, mn, cpu, qs, ok, its in rows:
        qual = _quality(robot, qs, targets)
        step = np.degrees(np.abs(np.diff(qs, axis=0)).max())
        iters = "–" if its is None else f"{np.mean(its):.2f}"
        lines.append(
            f"| {label} | {_fmt_ms(med, mn)} | {cpu * 1e3:.2f} | {cpu / n * 1e6:.0f} | "
            f"{int(np.sum(ok))}/{n} | {qual['viol']} | {qual['pos']} | {qual['rot']} | "
            f"{iters} | {step:.2f} |"
        )
    ours_cpu = rows[0][3]
    ratios = [f"{label}: {cpu / ours_cpu:.1f}x" for label, _, _, cpu, *_ in rows[1:]]
    return lines, rows[0], ratios


def _single_table(robot, n_poses, peers):
    rng = np.random.default_rng(SEED)
    poses = [robot.tool_pose(robot.random_configuration(rng)) for _ in range(n_poses)]
    targets = [pin.SE3(p[:3, :3], p[:3, 3]) for p in poses]

    def ours(target):
        res = solve_ik(robot, target.translation, target.rotation, restarts=RESTARTS)
        return res.q, res.converged, res.converged and res.attempts == 1, res.iterations

    solvers = [("rpdhmm `solve_ik`", ours, True)]
    if robot.name == "pa10":
        for dt in (0.1, 1.0):

            def example(target, dt=dt):
                q, conv, it = _peer_dls(robot, target, robot.rest, dt)
                return q, conv, conv, it

            solvers.append((f"Pinocchio example DLS, DT = {dt:g}", example, False))
    for solver, label in peers:
        # the always-on posture task biases the solution away from the target
        # (a soft cost): it never meets the tolerance, restarts would only
        # multiply its time
        restarts = 0 if solver.mode == "always" else RESTARTS

        def peer(target, solver=solver, restarts=restarts):
            best, attempts, iterations = solver.solve(target, robot.rest, restarts)
            return best.q, best.converged, best.converged and attempts == 1, iterations

        solvers.append((label, peer, restarts > 0))

    lines = [
        f"| {n_poses} single poses from the rest posture | median wall ms (p90) | "
        "median CPU ms | "
        f"converged, first attempt | converged, up to {RESTARTS} restarts | "
        "joint-limit violations | position error mm, median / max | "
        "orientation error deg, median / max | median iterations |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    medians = []
    for label, fn, restarts in solvers:
        times, cpus, qs, ok, first, iters = [], [], [], 0, 0, []
        for target in targets:
            c0, t0 = time.process_time(), time.perf_counter()
            q, conv, conv_first, it = fn(target)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            qs.append(q)
            ok += conv
            first += conv_first
            iters.append(it)
        times = np.array(times)
        medians.append((label, float(np.median(cpus))))
        qual = _quality(robot, np.array(qs), targets)
        with_restarts = f"{ok}/{n_poses}" if restarts else "–"
        lines.append(
            f"| {label} | {np.median(times) * 1e3:.2f} "
            f"({np.percentile(times, 90) * 1e3:.2f}) | {np.median(cpus) * 1e3:.2f} | "
            f"{first}/{n_poses} | {with_restarts} | "
            f"{qual['viol']} | {qual['pos']} | {qual['rot']} | {int(np.median(iters))} |"
        )
    ours_med = medians[0][1]
    ratios = [f"{label}: {med / ours_med:.1f}x" for label, med in medians[1:]]
    return lines, ratios


def run(quick: bool = False) -> str:
    """Run the benchmark and return (and print) a markdown section."""
    with _blas_one_thread():
        text = _run(quick)
    print(text)
    return text


def _versions() -> str:
    out = f"Python {platform.python_version()}, Pinocchio {pin.__version__}"
    if pink is not None and _PINK_MISSING is None:
        dists = ("pin-pink", "qpsolvers", "daqp")
        out += ", " + ", ".join(f"{d} {importlib.metadata.version(d)}" for d in dists)
    return out + f", numpy {np.__version__}"


_ROBOT_TITLES = {
    "pa10": "PA-10",
    "panda": "Franka Panda (example-robot-data)",
    "ur5": "UR5 (example-robot-data)",
}


def _run(quick: bool) -> str:
    repeats = 5 if quick else 30
    peer_repeats = 1 if quick else 3
    cal = default_calibration()
    rot = gripper_down()
    targets_xyz = cal.to_robot(_arc(100))
    try:
        load = ", load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = ""
    lines = [
        "## Inverse kinematics (gripper down; a pose path)",
        "",
        f"{_versions()}, BLAS threads 1{load}. {'Quick run. ' if quick else ''}"
        "Wall time: median over repeats (min); CPU time: median process time, which a "
        "loaded machine inflates less. Errors are those of the returned configuration "
        "(forward kinematics against the target); a joint-limit violation is a "
        f"configuration more than {LIMIT_TOL:g} rad outside a limit (the largest overshoot "
        "in brackets).",
        "",
    ]
    if pink is None or _PINK_MISSING is not None:
        skipped = f"pink: skipped, {_PINK_MISSING}."
        print(skipped)
        lines += [skipped, ""]
    else:
        lines += [
            "pink: FrameTask on the tool frame (position cost 1 /m, orientation cost 0.3 /rad "
            "= rpdhmm's orientation weight, lm_damping 0.5 = rpdhmm's error damping, gain 1), "
            f"PostureTask toward the rest posture (cost {PINK_POSTURE_COST:g}, gain "
            f"{PINK_POSTURE_GAIN:g} = rpdhmm's posture gain), Tikhonov damping "
            "1e-8, ConfigurationLimit (gain 0.5) and VelocityLimit of 0.3 rad per step (dt = 1, "
            f"rpdhmm's step cap), QP by {PINK_SOLVER} (primal_tol {PINK_PRIMAL_TOL:g}) through "
            "qpsolvers; stopped by rpdhmm's rule (1e-7 m and 1e-6 rad, at most 200 iterations, "
            "stalled after 30 without progress), restarts and trajectory retries as rpdhmm's.",
            "",
        ]

    for name in ("pa10", "panda", "ur5"):
        try:
            robot = load_robot(name)
        except RobotDataMissingError as exc:
            skipped = f"{name}: skipped, {exc}"
            print(skipped)
            lines += [skipped, ""]
            continue
        pa10 = name == "pa10"
        n_poses = 50 if quick else 300
        peers = _pink_peers(robot)
        traj_lines, ours, traj_ratios = _trajectory_table(
            robot, targets_xyz, rot, repeats, peer_repeats, pa10, peers
        )
        single_lines, single_ratios = _single_table(robot, n_poses, peers)
        lines += [f"### {_ROBOT_TITLES[name]}", "", *traj_lines, ""]
        if not ours[5].all():
            lines += ["rpdhmm did not converge on every waypoint of this path.", ""]
        if pa10:
            ours_ms = min(ours[1], ours[3]) * 1e3
            verdict = "meets" if ours_ms <= TARGET_MS_PER_100 else "misses"
            lines += [
                f"rpdhmm {verdict} the target of {TARGET_MS_PER_100:g} ms per 100 waypoints "
                f"({ours_ms:.2f} ms, the lower of wall and CPU medians).",
                "",
            ]
        if traj_ratios:
            lines += [
                "CPU time per trajectory relative to rpdhmm: " + "; ".join(traj_ratios) + ".",
                "",
            ]
        pose_xyz, pose_rot = _pose_path(robot, 100)
        pose_lines, pose_ours, pose_ratios = _trajectory_table(
            robot, pose_xyz, pose_rot, repeats, peer_repeats, False, peers,
            "pose path (60° tilt, 45° yaw)")
        lines += [*pose_lines, ""]
        if not pose_ours[5].all():
            lines += ["rpdhmm did not converge on every waypoint of the pose path.", ""]
        if pose_ratios:
            lines += ["CPU time per pose path relative to rpdhmm: " + "; ".join(pose_ratios)
                      + ".", ""]
        lines += single_lines + [""]
        if single_ratios:
            lines += [
                "Median CPU time per pose relative to rpdhmm: " + "; ".join(single_ratios) + ".",
                "",
            ]
        errors = sum(solver.errors for solver, _ in peers)
        if errors:
            lines += [f"pink: {errors} attempts ended by a QP failure or a limit refusal.", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="IK benchmark")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and poses")
    args = ap.parse_args()
    run(quick=args.quick)


if __name__ == "__main__":
    main()
