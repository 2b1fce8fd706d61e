"""Generation under conditions on the demonstrator's RA-5 scenes
(docs/constraints.md): clearance from the other objects, and from a new
object placed on the unconstrained path.

For every RA-5 request (the true trajector and landmark, TA-9 models):

- *free*: the trajectory without conditions, D against the held-out
  demonstration (eq. 16).
- *scene*: with clearance ``radius`` from the scene's other objects. Where the
  free trajectory keeps that distance already, nothing is active and the
  trajectory is the free one bit for bit; where it does not, the trajectory
  moves and D may change.
- *blocked*: a new object ("blocker") placed on the free trajectory at a
  seeded frame between 30 % and 70 % of it, shifted sideways by up to a
  quarter of the radius; clearance ``radius`` from it and the other objects.
  The demonstration did not avoid it, so D grows by what the detour costs.

``python -m rpdhmm.experiments constraints`` prints the table
(:func:`run_constraints`, :func:`format_constraints`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

__all__ = ["ConstraintResults", "format_constraints", "run_constraints"]


@dataclasses.dataclass
class ConstraintResults:
    seed: int
    radius: float
    #: verb -> per-request rows: dict(D_free, D_scene, D_blocked, active_scene,
    #: clearance_scene, clearance_blocked, identical, ms_free, ms_blocked)
    rows: dict[str, list[dict[str, Any]]]


def _min_distance(x: np.ndarray, obstacles) -> float:
    return min((float(np.linalg.norm(x[:, :len(o.center)] - o.center, axis=1).min()
                       - o.radius) for o in obstacles), default=math.inf)


def run_constraints(seed: int = 0, radius: float = 12.0, L: int = 9,
                    executor: Any = None) -> ConstraintResults:
    """Learn TA-``L`` of the demonstrator and generate every RA-5 request free,
    with clearance in its scene, and with a blocker on the free path."""
    from ..data import Scene
    from ..evaluation import generation_error
    from ..learner import learn
    from ..model import Model, _obstacles
    from .demonstrator import make_experiment
    from .paper import request_reference

    exp = make_experiment(seed)
    models, _ = learn(exp.training(L), executor=executor)
    model = Model(models)
    rng = np.random.default_rng([seed, 16])
    rows: dict[str, list[dict[str, Any]]] = {}
    for demo, req in zip(exp.test, exp.requests):
        verb = demo.verb
        if verb not in model:
            continue
        ref = request_reference(model, verb, req.reference)
        vm = model[verb]
        t0 = time.perf_counter()
        free = vm.generate(req.scene, req.trajector, ref)
        ms_free = (time.perf_counter() - t0) * 1e3
        lm = ref if ref in req.scene.objects else None
        obs_scene = _obstacles(req.scene, req.trajector, lm, radius, "run_constraints")
        in_scene = vm.generate(req.scene, req.trajector, ref, clearance=radius)
        T = len(free.trajectory)
        t_block = int(rng.integers(int(0.3 * T), int(0.7 * T) + 1))
        side = rng.uniform(-0.25, 0.25) * radius
        step = free.trajectory[min(t_block + 1, T - 1)] - free.trajectory[max(t_block - 1, 0)]
        normal = np.array([-step[1], step[0]]) / max(np.linalg.norm(step), 1e-12)
        objects = dict(req.scene.objects)
        objects["blocker"] = free.trajectory[t_block] + side * normal
        blocked_scene = Scene(objects, center=req.scene.center)
        obs_blocked = _obstacles(blocked_scene, req.trajector, lm, radius, "run_constraints")
        t0 = time.perf_counter()
        blocked = vm.generate(blocked_scene, req.trajector, ref, clearance=radius)
        ms_blocked = (time.perf_counter() - t0) * 1e3
        rows.setdefault(verb, []).append({
            "D_free": generation_error(demo.trajectory, free.trajectory),
            "D_scene": generation_error(demo.trajectory, in_scene.trajectory),
            "D_blocked": generation_error(demo.trajectory, blocked.trajectory),
            "active_scene": _min_distance(free.trajectory, obs_scene) < 0,
            "identical": bool(np.array_equal(in_scene.trajectory, free.trajectory)),
            "clearance_scene": _min_distance(in_scene.trajectory, obs_scene),
            "clearance_blocked": _min_distance(blocked.trajectory, obs_blocked),
            "ms_free": ms_free,
            "ms_blocked": ms_blocked,
        })
    return ConstraintResults(seed, float(radius), rows)


def format_constraints(res: ConstraintResults) -> str:
    """The results as Markdown."""
    lines = [
        f"Demonstrator seed {res.seed}, TA-9 models, RA-5 requests; clearance radius "
        f"{res.radius:g} px from every object but the trajector and the landmark.", "",
        "| verb | requests | D free | in its scene: active / D | blocked: clearance met | "
        "D blocked | smallest margin, px | ms free / blocked |",
        "|---|---|---|---|---|---|---|---|",
    ]
    total = met = same = inactive = 0
    for verb, rows in res.rows.items():
        n = len(rows)
        act = [r for r in rows if r["active_scene"]]
        ok = sum(r["clearance_blocked"] >= -1e-6 and r["clearance_scene"] >= -1e-6
                 for r in rows)
        total += n
        met += ok
        inactive += n - len(act)
        same += sum(r["identical"] for r in rows if not r["active_scene"])
        d_scene = "-"
        if act:
            d_scene = (f"{np.mean([r['D_scene'] for r in act]):.2f} "
                       f"(free {np.mean([r['D_free'] for r in act]):.2f})")
        lines.append(
            f"| {verb} | {n} | {np.mean([r['D_free'] for r in rows]):.2f} | "
            f"{len(act)} / {d_scene} | {ok}/{n} | "
            f"{np.mean([r['D_blocked'] for r in rows]):.2f} | "
            f"{min(min(r['clearance_blocked'], r['clearance_scene']) for r in rows):.2e} | "
            f"{np.median([r['ms_free'] for r in rows]):.2f} / "
            f"{np.median([r['ms_blocked'] for r in rows]):.2f} |")
    d_free = np.mean([r["D_free"] for rows in res.rows.values() for r in rows])
    d_block = np.mean([r["D_blocked"] for rows in res.rows.values() for r in rows])
    lines += ["",
              f"Clearance met in {met}/{total} requests (every frame not fixed at least the "
              f"radius from every obstacle, to 1e-6 px). Where nothing is in the way "
              f"({inactive} requests) the trajectory is the free one bit for bit in "
              f"{same}/{inactive}. With a blocker on the path, D is {d_block:.2f} px against "
              f"{d_free:.2f} px free (+{d_block - d_free:.2f} px, "
              f"{100 * (d_block / d_free - 1):+.1f} %)."]
    return "\n".join(lines)
