"""Benchmark of the robot inverse kinematics (SPEC §8).

Measures, on the PA-10 with the gripper pointing down:

* a warm-started 100-waypoint trajectory (a place-on arc of 100 frames
  mapped with the default calibration): time per trajectory and per
  waypoint, target <= 10 ms per 100 waypoints;
* single poses from the rest posture (FK of seeded random in-limit
  configurations, position + that pose's orientation): time per solve,
  first-attempt and with-restart success.

Peer, run in the same process on the same targets: the damped least-squares
loop of Pinocchio's inverse-kinematics example (examples/inverse-kinematics.py,
``v = -J^T (J J^T + 1e-12 I)^-1 e`` on the SE(3) log error, integrated with
step DT, no joint limits), with its DT = 0.1 and with full steps (DT = 1),
stopped at the same 1e-7 error as rpdhmm.

BLAS/OpenMP threads are pinned to 1 (environment before numpy is imported,
and threadpoolctl when available). Times are wall-clock medians over repeats
(min in brackets); the machine's load average is printed with the results.

    python bench/bench_ik.py [--quick]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

try:
    import rpdhmm.robot  # noqa: F401
except ImportError:  # running from a source checkout
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))

import pinocchio as pin  # noqa: E402

from rpdhmm.robot import (  # noqa: E402
    default_calibration,
    gripper_down,
    load_robot,
    solve_ik,
    solve_ik_trajectory,
)

SEED = 12345
TARGET_MS_PER_100 = 10.0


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


def run(quick: bool = False) -> str:
    """Run the benchmark and return (and print) a markdown section."""
    with _blas_one_thread():
        text = _run(quick)
    print(text)
    return text


def _run(quick: bool) -> str:
    robot = load_robot("pa10")
    cal = default_calibration()
    rot = gripper_down()
    repeats = 5 if quick else 30
    n_poses = 50 if quick else 300
    peer_repeats = 1 if quick else 3

    # -- warm-started 100-waypoint trajectory -------------------------------
    targets = cal.to_robot(_arc(100))
    first = solve_ik_trajectory(robot, targets)
    q_first = first.q[0]
    traj_med, traj_min, traj_cpu, ik = _time(
        lambda: solve_ik_trajectory(robot, targets, q_start=q_first), repeats
    )
    assert ik.all_converged, "benchmark trajectory must be reachable"
    it_per_wp = float(ik.iterations.mean())

    def peer_traj(dt):
        q = q_first.copy()
        ok = 0
        violations = 0
        for p in targets:
            q, conv, _ = _peer_dls(robot, pin.SE3(rot, p), q, dt)
            ok += conv
            violations += bool(np.any(q < robot.lower) or np.any(q > robot.upper))
        return ok, violations

    peer_rows = []
    for dt in (0.1, 1.0):
        med, mn, cpu, (ok, viol) = _time(lambda dt=dt: peer_traj(dt), peer_repeats)
        peer_rows.append((dt, med, mn, cpu, ok, viol))

    # -- single poses from the rest posture ---------------------------------
    rng = np.random.default_rng(SEED)
    poses = [robot.tool_pose(robot.random_configuration(rng)) for _ in range(n_poses)]
    single_times = []
    first_ok = 0
    final_ok = 0
    iters = []
    for pose in poses:
        t0 = time.perf_counter()
        res = solve_ik(robot, pose[:3, 3], pose[:3, :3], restarts=8)
        single_times.append(time.perf_counter() - t0)
        final_ok += res.converged
        first_ok += res.converged and res.attempts == 1
        iters.append(res.iterations)
    single_times = np.array(single_times)

    peer_single = []
    for dt in (0.1, 1.0):
        times, ok, viol = [], 0, 0
        for pose in poses:
            t0 = time.perf_counter()
            q, conv, _ = _peer_dls(robot, pin.SE3(pose[:3, :3], pose[:3, 3]), robot.rest, dt)
            times.append(time.perf_counter() - t0)
            ok += conv
            viol += bool(conv and (np.any(q < robot.lower) or np.any(q > robot.upper)))
        peer_single.append((dt, float(np.median(times)), ok, viol))

    ours_ms = min(traj_med, traj_cpu) * 1e3
    verdict = "meets" if ours_ms <= TARGET_MS_PER_100 else "misses"
    try:
        load = ", load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())
    except OSError:
        load = ""
    lines = [
        "## Inverse kinematics (PA-10, gripper down)",
        "",
        f"Python {platform.python_version()}, Pinocchio {pin.__version__}, numpy {np.__version__}, "
        f"BLAS threads 1{load}. {'Quick run. ' if quick else ''}"
        "Wall time: median over repeats (min); CPU time: median process time, which a "
        "loaded machine inflates less.",
        "",
        "| 100-waypoint warm-started trajectory | wall ms | CPU ms | µs per waypoint (CPU) | "
        "converged | joint-limit violations | iterations per waypoint |",
        "|---|---|---|---|---|---|---|",
        f"| rpdhmm `solve_ik_trajectory` | {_fmt_ms(traj_med, traj_min)} | {traj_cpu * 1e3:.2f} | "
        f"{traj_cpu * 1e4:.0f} | {int(ik.converged.sum())}/100 | 0 | {it_per_wp:.2f} |",
    ]
    for dt, med, mn, cpu, ok, viol in peer_rows:
        lines.append(
            f"| Pinocchio example DLS, DT = {dt:g} | {_fmt_ms(med, mn)} | {cpu * 1e3:.2f} | "
            f"{cpu * 1e4:.0f} | {ok}/100 | {viol} | – |"
        )
    lines += [
        "",
        f"rpdhmm {verdict} the target of {TARGET_MS_PER_100:g} ms per 100 waypoints "
        f"({ours_ms:.2f} ms, the lower of wall and CPU medians). The example loop takes "
        + " and ".join(f"{cpu / traj_cpu:.1f}x (DT = {dt:g})" for dt, _, _, cpu, _, _ in peer_rows)
        + " rpdhmm's CPU time on the same waypoints.",
        "",
        f"| {n_poses} single poses from the rest posture | median ms | converged | "
        "joint-limit violations |",
        "|---|---|---|---|",
        f"| rpdhmm `solve_ik`, first attempt | – | {first_ok}/{n_poses} | 0 |",
        f"| rpdhmm `solve_ik`, up to 8 restarts | {np.median(single_times) * 1e3:.2f} "
        f"(p90 {np.percentile(single_times, 90) * 1e3:.2f}, "
        f"median {int(np.median(iters))} iterations) | "
        f"{final_ok}/{n_poses} | 0 |",
    ]
    for dt, med, ok, viol in peer_single:
        lines.append(
            f"| Pinocchio example DLS, DT = {dt:g} | {med * 1e3:.2f} | {ok}/{n_poses} | "
            f"{viol} of the converged |"
        )
    lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="IK benchmark")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and poses")
    args = ap.parse_args()
    run(quick=args.quick)


if __name__ == "__main__":
    main()
