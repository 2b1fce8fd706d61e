"""Benchmark of the simulated part of the demo (the ``[sim]`` extra).

What the demo report adds when MuJoCo is installed, on the TA-9 models and
the 35 RA-5 requests of seed 0:

* seconds per executed verb: generation, IK along the path with the gripper
  (tool point at the held object), the world built from the scene and the
  success measures (distances between the arm's URDF shapes, the gripper,
  the carried object and every box, at every waypoint, with Pinocchio's
  collision library);
* frames rendered per second offscreen (MuJoCo, EGL), at the demo's image
  size (480 x 360), for a keyframe strip (six frames and the matplotlib
  figure) and for video frames alone;
* the demo without the simulated part (``robot.sim`` made unimportable, as
  on a machine without the extra) against the demo with it, wall time.

No peer: the numbers say what the simulated part costs. Skipped, with a
printed line, without MuJoCo.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _setup  # noqa: F401  (thread pinning, source path)


def _demo_seconds(with_sim: bool) -> float:
    """Wall time of ``rpdhmm demo`` in a fresh process, with or without the
    simulated part (without: rpdhmm.robot.sim refuses to import)."""
    block = "" if with_sim else (
        "import sys; sys.modules['rpdhmm.robot.sim'] = None; ")
    code = (f"{block}import time; t = time.perf_counter(); "
            "from rpdhmm.cli import main; "
            "import sys; rc = main(['demo', '--out', sys.argv[1], '-q']); "
            "print('SECONDS', time.perf_counter() - t); sys.exit(rc)")
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run([sys.executable, "-c", code, str(Path(d) / "demo")],
                             capture_output=True, text=True, check=True)
    line = [x for x in out.stdout.splitlines() if x.startswith("SECONDS")][-1]
    return float(line.split()[1])


def run(quick: bool = False) -> str:
    try:
        from rpdhmm.robot import sim
    except ImportError as err:
        return f"## Simulated world\n\nSkipped: {err}.\n"
    import numpy as np

    import rpdhmm
    from rpdhmm.experiments.demonstrator import make_experiment
    from rpdhmm.experiments.execution import execute_request

    exp = make_experiment(0)
    model = rpdhmm.Model(rpdhmm.learn(exp.training(9), executor="serial")[0])
    requests = exp.requests[::5] if quick else exp.requests
    execute_request(model, requests[0])  # warm-up (URDF parse, geometry)
    per = []
    runs = []
    for r in requests:
        t = time.perf_counter()
        runs.append(execute_request(model, r))
        per.append(time.perf_counter() - t)
    e = runs[0]
    world = sim.SimWorld(e.world)
    world.render(e.traj.q[0])  # the GL context
    qs = e.traj.q
    n = 20 if quick else 90
    t = time.perf_counter()
    for k in range(n):
        world.render(qs[k % len(qs)])
    fps = n / (time.perf_counter() - t)
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        frames = sim.keyframe_strip(world, e.traj, Path(d) / "strip.png")
        strip = time.perf_counter() - t
    world.close()
    lines = [
        "## Simulated world (`[sim]`: MuJoCo)",
        "",
        f"{len(requests)} RA-5 requests of seed 0 (TA-9 models), MuJoCo {sim.mujoco.__version__}, "
        "images 480 x 360 offscreen (EGL).",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| seconds per executed verb (generate, IK with the gripper, world, measures) | "
        f"{statistics.median(per):.3f} median, {max(per):.3f} max |",
        f"| frames rendered per second (video frames) | {fps:.1f} |",
        f"| keyframe strip ({frames} frames and the figure) | {strip:.2f} s |",
        f"| waypoints per executed verb | {np.mean([len(x.traj.q) for x in runs]):.0f} |",
    ]
    if not quick:
        without = _demo_seconds(False)
        with_sim = _demo_seconds(True)
        lines += [f"| `rpdhmm demo` without the simulated part | {without:.1f} s |",
                  f"| `rpdhmm demo` with it (35 executions, 7 strips, the video) | "
                  f"{with_sim:.1f} s |"]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(run("--quick" in sys.argv))
