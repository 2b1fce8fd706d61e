"""The simulated part of the demo (rpdhmm.experiments.execution): a request
whose generated path touched another object is generated again with the
clearance of rpdhmm.robot.world.clearance_radius, executed the same way, and
both runs are in the results. The measures need Pinocchio only; the strips
need MuJoCo (the [sim] extra) and skip without it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

import rpdhmm
from rpdhmm.data import GenerationRequest
from rpdhmm.experiments import demonstrator
from rpdhmm.experiments import execution as ex
from rpdhmm.experiments.report import _simulation_blocks, to_markdown
from rpdhmm.robot import world as rw

R = rw.clearance_radius()


@pytest.fixture(scope="module")
def case():
    """The jump-over model (TA-5), RA-5's jump-over request in a scene of two
    objects (RA-jump-over-5), and that scene with a "blocker" on the
    unconstrained path half way (over the landmark), farther than the radius
    from the start and the target."""
    exp = demonstrator.make_experiment(0)
    models, _ = rpdhmm.learn([d for d in exp.training(5) if d.verb == "jump-over"],
                             executor="serial")
    model = rpdhmm.Model(models)
    req = next(r for r in exp.requests if r.id == "RA-jump-over-5")
    assert set(req.scene.objects) == {req.trajector, req.reference}
    free = ex.execute_request(model, req)
    assert free.check.success, free.check.reasons
    return model, req, free


def _with_blocker(req, at):
    objects = dict(req.scene.objects)
    objects["blocker"] = [float(v) for v in at]
    scene = rpdhmm.Scene(objects, center=req.scene.center)
    return GenerationRequest(req.verb, scene, req.trajector, req.reference, req.id)


def _half_way(free, req):
    target = rw.goal_target(ex.VERB_GOALS[req.verb], req.scene, req.trajector, free.landmark)
    pts = free.points
    far = np.minimum(np.linalg.norm(pts - pts[0], axis=1), np.linalg.norm(pts - target, axis=1))
    t = int(np.argmax(far))
    assert far[t] > R + 5.0  # room for the ball between the start and the target
    return pts[t]


def test_the_radius_is_the_farthest_contact_of_the_gripper_and_the_carried_object():
    """Carried around another object on a circle of the radius nothing
    touches it; 1 px closer a finger touches its shelf somewhere."""
    from rpdhmm.robot import default_calibration, load_robot, plan_trajectory

    cal = default_calibration()
    arm = load_robot("pa10", tool_offset=rw.GRIPPER_LENGTH)
    # 1.5 mm/px: a finger reaches 8 mm beyond the 12 px half cube and 12 mm
    # (8 px) up and down; a shelf is 4 mm wider than the cube on each side and
    # 6 mm (4 px) thick under it; contact within 1 mm. The farthest contact:
    # the finger at the shelf's far lower corner.
    fx = 12 + 8 / 1.5  # the finger's outer side from the held centre
    sx = 12 + 4 / 1.5  # the shelf's half width
    eps = 1.0 / 1.5
    assert R == pytest.approx(np.hypot(fx + sx + eps, 8 + 12 + 4 + eps), abs=1e-9)
    other = np.array([160.0, 120.0])
    scene = rpdhmm.Scene({"held": [60.0, 120.0], "other": other.tolist()})
    world = rw.build_world(scene, "held", None, cal)
    theta = np.linspace(0.0, 2 * np.pi, 361)
    ring = np.column_stack([np.cos(theta), np.sin(theta)])
    closest = {}
    for r in (R, R - 1.0):
        traj = plan_trajectory(arm, other + r * ring, cal, orientation=rw.tool_orientation(cal))
        assert traj.all_converged
        pairs, d = rw.distances(arm, world, traj.q)
        cols = [k for k, (_part, box) in enumerate(pairs) if box.startswith("other")]
        closest[r] = float(d[:, cols].min())
    assert closest[R] > rw.CONTACT_DISTANCE
    assert closest[R - 1.0] <= rw.CONTACT_DISTANCE
    # on the table plane the supports lie under the objects, across the image
    # plane from the fingers: a smaller radius
    from rpdhmm.robot import table_calibration

    assert 0 < rw.clearance_radius(table_calibration()) < R - 1.0
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.clearance_radius: argument "
                       r"'object_size_px': expected"):
        rw.clearance_radius(object_size_px=0.0)


def test_a_path_that_touched_an_object_is_run_again_clear_of_it(case):
    model, req, free = case
    blocked = _with_blocker(req, _half_way(free, req))
    e = ex.execute_request(model, blocked)
    assert not e.check.success and "blocker" in e.check.contacts
    assert ex.touched_objects(e) == ["blocker"]
    c = ex.execute_constrained(model, blocked, e)
    assert c is not None and c.why_not is None and c.left_out == {}
    assert c.touched == ("blocker",) and c.clearance == {"blocker": R} and c.radius == R
    k = c.execution
    assert k.clearance == {"blocker": R}
    # the generated positions keep the radius, so nothing touches the blocker
    assert np.linalg.norm(k.points - blocked.scene.objects["blocker"], axis=1).min() \
        >= R - 1e-6
    assert "blocker" not in k.check.contacts and "blocker/support" not in k.check.contacts
    assert k.check.clearance["blocker"] > rw.CONTACT_DISTANCE
    assert k.check.success, k.check.reasons
    # the start is the same (the exact start), the path is not
    np.testing.assert_array_equal(k.points[:2], e.points[:2])
    assert np.abs(k.points - e.points).max() > 5.0

    table = ex.success_table(model, None, [e], {e.id: c})
    row = table["requests"][0]
    assert row["success"] is False and row["contacts"]["blocker"]["part"]
    cons = row["constrained"]
    assert cons["ran"] and cons["success"] and cons["reasons"] == []
    assert cons["touched"] == ["blocker"] and cons["kept_clear"] == ["blocker"]
    assert cons["radius_px"] == R and cons["min_clearance_mm"] > 1.0
    assert cons["end_error_px"] < ex.END_TOLERANCE_PX
    assert row["success_with_clearance"] is True
    v = table["by_verb"]["jump-over"]
    assert (v["succeeded"], v["constrained_succeeded"], v["constrained_runs"],
            v["constrained_needed"], v["total"]) == (0, 1, 1, 1, 1)
    assert v["failures"] == {e.id: row["reasons"]} and v["constrained_failures"] == {}
    assert (table["succeeded"], table["constrained_succeeded"]) == (0, 1)


def test_a_path_without_contact_keeps_its_run(case):
    model, req, free = case
    assert ex.execute_constrained(model, req, free) is None
    plain = ex.success_table(model, None, [free])
    both = ex.success_table(model, None, [free], {free.id: None})
    assert "constrained" not in plain["requests"][0]
    row = both["requests"][0]
    assert row["constrained"] is None and row["success_with_clearance"] is True
    assert {k: v for k, v in row.items()
            if k not in ("constrained", "success_with_clearance")} == plain["requests"][0]
    assert both["constrained_succeeded"] == both["succeeded"] == 1
    assert both["constrained_runs"] == 0
    with pytest.raises(ValueError, match=r"^rpdhmm\.execute_request: argument 'clearance': "
                       r"expected None with 'points'"):
        ex.execute_request(None, req, points=free.points, clearance={"x": 1.0})
    for bad in (0.0, -3.0, float("nan"), "40", True):
        with pytest.raises(ValueError, match=r"^rpdhmm\.execute_constrained: argument "
                           r"'radius': expected None or a finite radius > 0 \[px\], got "):
            ex.execute_constrained(model, req, free, radius=bad)


def test_an_object_whose_radius_holds_the_start_cannot_be_kept_clear(case):
    model, req, free = case
    pts = free.points
    d = np.linalg.norm(pts - pts[0], axis=1)
    t = int(np.flatnonzero(d > 30.0)[0])  # on the path, within the radius of the start
    assert d[t] < R
    blocked = _with_blocker(req, pts[t])
    e = ex.execute_request(model, blocked)
    assert "blocker" in ex.touched_objects(e)
    c = ex.execute_constrained(model, blocked, e)
    assert c.execution is None and "blocker" in c.left_out and c.left_out["blocker"] < R
    assert c.why_not == (f"the start lies {c.left_out['blocker']:.1f} px from blocker, "
                         f"within the {R:.1f} px radius")
    table = ex.success_table(model, None, [e], {e.id: c})
    row = table["requests"][0]
    assert row["constrained"]["ran"] is False and row["success_with_clearance"] is False
    assert row["constrained"]["reasons"] == [f"no path with clearance: {c.why_not}"]
    assert table["by_verb"]["jump-over"]["constrained_failures"] == {
        e.id: row["constrained"]["reasons"]}

    # the report's section names both and what still fails
    sim = {"available": True, **table, "demonstrated_succeeded": 0,
           "clearance_radius_px": R, "clearance_radius_mm": 1.5 * R}
    for r in sim["by_verb"].values():
        r["demonstrated_succeeded"] = 0
    text = to_markdown(_simulation_blocks(sim, {}))
    assert "| with clearance | re-run of touching |" in text
    assert "| 0/1 | 0/1 | 0 of 1 |" in text
    assert "What still fails with clearance where needed" in text
    assert f"- {e.id}: no path with clearance, the start lies" in text


def test_the_strips_show_the_run_with_clearance(case, tmp_path):
    pytest.importorskip("rpdhmm.robot.sim", exc_type=ImportError)
    model, req, free = case
    blocked = _with_blocker(req, _half_way(free, req))
    e = ex.execute_request(model, blocked)
    c = ex.execute_constrained(model, blocked, e)
    out = ex.render_executions([e], tmp_path, constrained={"jump-over": c.execution},
                               video=None)
    assert out["strips"] == {"jump-over": "robot_strip_jump_over.png"}
    assert out["strips_clearance"] == {"jump-over": "robot_strip_jump_over_clearance.png"}
    assert out["strip_frames"] == 12
    for name in (*out["strips"].values(), *out["strips_clearance"].values()):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_available_says_in_a_few_words_why_not():
    """Without MuJoCo the reason is the one fact (the install hint comes
    beside it, once); another import failure keeps its message."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['mujoco'] = None\n"
            "from rpdhmm.experiments.execution import sim_available\n"
            "print(sim_available())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(False, 'MuJoCo is not installed')"
