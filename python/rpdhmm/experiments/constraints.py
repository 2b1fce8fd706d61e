"""Generation under conditions on the demonstrator's RA-5 scenes
(docs/constraints.md): the exact start, clearance from the other objects,
and from a new object placed on the unconstrained path.

- *start*: the first frame's distance from the trajector and the start hook
  (:func:`rpdhmm.evaluation.start_hook`) with the first feature frame pinned
  (``pin="frame"``, the earlier default) and with the exact start (the
  default).

For every RA-5 request (the true trajector and landmark, TA-9 models):

- *free*: the trajectory without conditions, D against the held-out
  demonstration (eq. 16).
- *scene*: with clearance ``radius`` from the scene's other objects. Where the
  free trajectory keeps that distance already, nothing is active and the
  trajectory is the free one bit for bit; where it does not, the trajectory
  moves and D may change.
- *blocked*: a new object ("blocker") placed on the free trajectory at a
  seeded frame between 30 % and 70 % of it that is at least twice the radius
  from the start and the landmark, shifted sideways by up to a quarter of
  the radius; clearance ``radius`` from it and the other objects.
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

__all__ = ["ConstraintResults", "format_constraints", "format_external_constraints",
           "run_constraints", "run_external_constraints"]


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


def _blocked_case(vm, scene, trajector, ref, demo_traj, radius, rng, free):
    """(D with the blocker, margin, ms) for a blocker on ``free``'s path, or None
    when no frame between 30 % and 70 % is twice the radius from the start and
    the landmark."""
    from ..data import Scene
    from ..evaluation import generation_error
    from ..model import _obstacles

    T = len(free.trajectory)
    lm = ref if ref in scene.objects else None
    keep = [np.asarray(scene.objects[trajector], dtype=float)]
    if lm is not None:
        keep.append(np.asarray(scene.objects[lm], dtype=float))
    span = np.arange(int(0.3 * T), int(0.7 * T) + 1)
    ok = [t for t in span if all(np.linalg.norm(free.trajectory[t] - k) >= 2 * radius
                                 for k in keep)]
    side = rng.uniform(-0.25, 0.25) * radius
    if not ok:
        return None
    t_block = int(rng.choice(ok))
    step = free.trajectory[min(t_block + 1, T - 1)] - free.trajectory[max(t_block - 1, 0)]
    normal = np.array([-step[1], step[0]]) / max(np.linalg.norm(step), 1e-12)
    objects = dict(scene.objects)
    objects["blocker"] = free.trajectory[t_block] + side * normal
    blocked_scene = Scene(objects, center=scene.center)
    obs = _obstacles(blocked_scene, trajector, lm, radius, "run_constraints")
    t0 = time.perf_counter()
    g = vm.generate(blocked_scene, trajector, ref, clearance=radius)
    ms = (time.perf_counter() - t0) * 1e3
    return generation_error(demo_traj, g.trajectory), _min_distance(g.trajectory, obs), ms


def run_external_constraints(data_dir: Any, radius: float = 12.0, seed: int = 0,
                             names: Any = None) -> dict[str, list[dict[str, Any]]]:
    """Leave-one-out on the external data sets (easy placement): for every
    held-out demonstration, generation with its true landmark free, with
    clearance in its own scene and with a blocker on the free path."""
    from ..evaluation import generation_error
    from ..learner import learn
    from ..model import _obstacles
    from .external import DATA_SETS, load_external

    out: dict[str, list[dict[str, Any]]] = {}
    for name in (names or DATA_SETS):
        es = load_external(name, data_dir, placement="easy", seed=seed)
        demos = list(es.demonstrations)
        rng = np.random.default_rng([seed, 16, len(out)])
        rows = []
        for i, demo in enumerate(demos):
            train = demos[:i] + demos[i + 1:]
            models, _ = learn(train, executor="serial")
            vm = models[demo.verb]
            ref = es.truth[demo.id].reference
            free = vm.generate(demo.scene, demo.trajector, ref)
            obs_scene = _obstacles(demo.scene, demo.trajector, ref, radius, "run_constraints")
            in_scene = vm.generate(demo.scene, demo.trajector, ref, clearance=radius)
            blocked = _blocked_case(vm, demo.scene, demo.trajector, ref, demo.trajectory,
                                    radius, rng, free)
            rows.append({
                "D_free": generation_error(demo.trajectory, free.trajectory),
                "D_scene": generation_error(demo.trajectory, in_scene.trajectory),
                "active_scene": _min_distance(free.trajectory, obs_scene) < 0,
                "identical": bool(np.array_equal(in_scene.trajectory, free.trajectory)),
                "clearance_scene": _min_distance(in_scene.trajectory, obs_scene),
                "D_blocked": None if blocked is None else blocked[0],
                "clearance_blocked": None if blocked is None else blocked[1],
                "ms_blocked": None if blocked is None else blocked[2],
            })
        out[name] = rows
    return out


def format_external_constraints(rows_by_set: dict[str, list[dict[str, Any]]],
                                radius: float) -> str:
    """The external-set results as Markdown."""
    lines = [f"External data sets, leave-one-out, easy placement; clearance radius "
             f"{radius:g} px.", "",
             "| data set | held out | in its scene: active / D (free) | clearance met | "
             "with a blocker: D (free) | smallest margin, px | ms with a blocker |",
             "|---|---|---|---|---|---|---|"]
    for name, rows in rows_by_set.items():
        act = [r for r in rows if r["active_scene"]]
        blk = [r for r in rows if r["D_blocked"] is not None]
        ok = sum(r["clearance_scene"] >= -1e-6 and (r["clearance_blocked"] is None
                                                    or r["clearance_blocked"] >= -1e-6)
                 for r in rows)
        margins = [r["clearance_scene"] for r in rows] + [r["clearance_blocked"] for r in blk]
        lines.append(
            f"| {name} | {len(rows)} | {len(act)} / "
            + (f"{np.mean([r['D_scene'] for r in act]):.2f} "
               f"({np.mean([r['D_free'] for r in act]):.2f})" if act else "-")
            + f" | {ok}/{len(rows)} | "
            + (f"{np.mean([r['D_blocked'] for r in blk]):.2f} "
               f"({np.mean([r['D_free'] for r in blk]):.2f})" if blk else "-")
            + f" | {min(margins):.2e} | "
            + (f"{np.median([r['ms_blocked'] for r in blk]):.2f}" if blk else "-") + " |")
    same = sum(r["identical"] for rows in rows_by_set.values() for r in rows
               if not r["active_scene"])
    inactive = sum(not r["active_scene"] for rows in rows_by_set.values() for r in rows)
    lines += ["", f"Where nothing is in the way the trajectory is the free one bit for bit in "
              f"{same}/{inactive} held-out demonstrations."]
    return "\n".join(lines)


def run_constraints(seed: int = 0, radius: float = 12.0, L: int = 9,
                    executor: Any = None) -> ConstraintResults:
    """Learn TA-``L`` of the demonstrator and generate every RA-5 request free,
    with clearance in its scene, and with a blocker on the free path."""
    from ..evaluation import generation_error, start_hook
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
        pinned = vm.generate(req.scene, req.trajector, ref, pin="frame")
        x0 = np.asarray(req.scene.objects[req.trajector], dtype=float)
        lm = ref if ref in req.scene.objects else None
        obs_scene = _obstacles(req.scene, req.trajector, lm, radius, "run_constraints")
        in_scene = vm.generate(req.scene, req.trajector, ref, clearance=radius)
        blocked = _blocked_case(vm, req.scene, req.trajector, ref, demo.trajectory, radius,
                                rng, free)
        rows.setdefault(verb, []).append({
            "start_error_frame": float(np.linalg.norm(pinned.trajectory[0] - x0)),
            "start_error_exact": float(np.linalg.norm(free.trajectory[0] - x0)),
            "hook_frame": start_hook(pinned.trajectory, x0),
            "hook_exact": start_hook(free.trajectory, x0),
            "D_frame": generation_error(demo.trajectory, pinned.trajectory),
            "D_free": generation_error(demo.trajectory, free.trajectory),
            "D_scene": generation_error(demo.trajectory, in_scene.trajectory),
            "D_blocked": None if blocked is None else blocked[0],
            "active_scene": _min_distance(free.trajectory, obs_scene) < 0,
            "identical": bool(np.array_equal(in_scene.trajectory, free.trajectory)),
            "clearance_scene": _min_distance(in_scene.trajectory, obs_scene),
            "clearance_blocked": None if blocked is None else blocked[1],
            "ms_free": ms_free,
            "ms_blocked": None if blocked is None else blocked[2],
        })
    return ConstraintResults(seed, float(radius), rows)


def format_constraints(res: ConstraintResults) -> str:
    """The results as Markdown."""
    lines = [
        f"Demonstrator seed {res.seed}, TA-9 models, RA-5 requests.", "",
        "The start: the first frame's distance from the trajector (largest over the "
        "requests) and the start hook (mean and largest), px, with the first feature frame "
        "pinned (pin=frame) and with the exact start (pin=exact, the default); D of both.", "",
        "| verb | first frame off, frame / exact | hook mean (max), frame | "
        "hook mean (max), exact | D frame / exact |",
        "|---|---|---|---|---|",
    ]
    for verb, rows in res.rows.items():
        hf = [r["hook_frame"] for r in rows]
        he = [r["hook_exact"] for r in rows]
        lines.append(
            f"| {verb} | {max(r['start_error_frame'] for r in rows):.2f} / "
            f"{max(r['start_error_exact'] for r in rows):.2f} | {np.mean(hf):.2f} "
            f"({max(hf):.2f}) | {np.mean(he):.2f} ({max(he):.2f}) | "
            f"{np.mean([r['D_frame'] for r in rows]):.2f} / "
            f"{np.mean([r['D_free'] for r in rows]):.2f} |")
    lines += [
        "",
        f"Clearance radius "
        f"{res.radius:g} px from every object but the trajector and the landmark.", "",
        "| verb | requests | D free | in its scene: active / D | blocked: clearance met | "
        "D blocked | smallest margin, px | ms free / blocked |",
        "|---|---|---|---|---|---|---|---|",
    ]
    total = met = same = inactive = skipped = 0
    for verb, rows in res.rows.items():
        n = len(rows)
        act = [r for r in rows if r["active_scene"]]
        blk = [r for r in rows if r["D_blocked"] is not None]
        ok = sum(r["clearance_scene"] >= -1e-6 and (r["clearance_blocked"] is None
                                                    or r["clearance_blocked"] >= -1e-6)
                 for r in rows)
        total += n
        met += ok
        skipped += n - len(blk)
        inactive += n - len(act)
        same += sum(r["identical"] for r in rows if not r["active_scene"])
        d_scene = "-"
        if act:
            d_scene = (f"{np.mean([r['D_scene'] for r in act]):.2f} "
                       f"(free {np.mean([r['D_free'] for r in act]):.2f})")
        margins = [r["clearance_scene"] for r in rows] + [r["clearance_blocked"] for r in blk]
        lines.append(
            f"| {verb} | {n} | {np.mean([r['D_free'] for r in rows]):.2f} | "
            f"{len(act)} / {d_scene} | {ok}/{n}"
            + (f" ({n - len(blk)} without a blocker)" if len(blk) < n else "") + " | "
            + (f"{np.mean([r['D_blocked'] for r in blk]):.2f}" if blk else "-") + " | "
            f"{min(margins):.2e} | {np.median([r['ms_free'] for r in rows]):.2f} / "
            + (f"{np.median([r['ms_blocked'] for r in blk]):.2f}" if blk else "-") + " |")
    pairs = [(r["D_free"], r["D_blocked"]) for rows in res.rows.values() for r in rows
             if r["D_blocked"] is not None]
    d_free = np.mean([a for a, _ in pairs])
    d_block = np.mean([b for _, b in pairs])
    lines += ["",
              f"Clearance met in {met}/{total} requests (every frame not fixed at least the "
              f"radius from every obstacle, to 1e-6 px). Where nothing is in the way "
              f"({inactive} requests) the trajectory is the free one bit for bit in "
              f"{same}/{inactive}. With a blocker on the path ({len(pairs)} requests; "
              f"{skipped} have no frame between 30 % and 70 % of the path twice the radius "
              f"from the start and the landmark), D is {d_block:.2f} px against "
              f"{d_free:.2f} px free on the same requests (+{d_block - d_free:.2f} px, "
              f"{100 * (d_block / d_free - 1):+.1f} %)."]
    return "\n".join(lines)
