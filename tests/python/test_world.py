"""The world of an executed verb and its success measures (rpdhmm.robot.world),
on hand-made trajectories that pass and fail each criterion; the simulated
world (rpdhmm.robot.sim, MuJoCo) where it is installed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from rpdhmm import Scene
from rpdhmm.robot import default_calibration, load_robot, plan_trajectory
from rpdhmm.robot import world as rw

CAL = default_calibration()
PLACE_ON = rw.VerbGoal("C1", (0.0, 24.0), (-12.0, 12.0), (12.0, 36.0), ends_on="landmark")
# cup on the left, box to its right at the same height, ball above the middle
SCENE = Scene({"cup": [100.0, 60.0], "box": [200.0, 60.0], "ball": [150.0, 94.0]})


@pytest.fixture(scope="module")
def arm():
    return load_robot("pa10", tool_offset=rw.GRIPPER_LENGTH)


def _path(points, frames: int = 60) -> np.ndarray:
    """A smooth path through ``points`` (piecewise linear, minimum-jerk timing)."""
    pts = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    u = np.linspace(0.0, 1.0, frames)
    u = u**3 * (10 - 15 * u + 6 * u**2)
    return np.column_stack([np.interp(u, s, pts[:, k]) for k in range(2)])


def _execute(arm, points, scene=SCENE, goal=PLACE_ON, landmark="box"):
    traj = plan_trajectory(arm, points, CAL, orientation=rw.tool_orientation(CAL))
    assert traj.all_converged
    world = rw.build_world(scene, "cup", landmark, CAL, starts_resting=goal.starts_resting)
    return traj, world, rw.check_execution(arm, traj, world, goal, scene)


# the good place-on: lift well above the ball, over, down onto the box
GOOD = _path([[100, 60], [100, 140], [200, 140], [200, 84]])


def test_the_world_puts_the_boxes_at_their_calibrated_positions():
    world = rw.build_world(SCENE, "cup", "box", CAL)
    box = world.box("box")
    np.testing.assert_allclose(box.centre, CAL.to_robot([[200.0, 60.0]])[0], atol=1e-15)
    np.testing.assert_allclose(box.half, [0.018] * 3, atol=1e-15)  # 24 px at 1.5 mm/px
    assert {b.name for b in world.objects} == {"box", "ball"}  # the cup is carried
    shelf = world.box("box/support")
    assert shelf.centre[2] + shelf.half[2] == pytest.approx(box.centre[2] - box.half[2])
    assert world.start_support == "cup/support" and world.vertical
    table = world.box("table")
    assert table.centre[2] + table.half[2] == pytest.approx(0.0)  # the base's plane
    # the gripper approaches the vertical plane horizontally, fingers along image x
    r = rw.tool_orientation(CAL)
    np.testing.assert_allclose(r[:, 2], [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(r[:, 0], CAL.x_axis, atol=1e-15)


def test_a_good_place_on_succeeds(arm):
    _traj, _world, c = _execute(arm, GOOD)
    assert c.success, c.reasons
    assert c.in_goal and c.end_error < 1e-3 and c.end_error_m < 2e-6
    assert "box" in c.allowed_contacts and c.allowed_contacts["box"][1] == "carried"
    assert "cup/support" in c.allowed_contacts  # it starts resting on its shelf
    assert c.contacts == {}
    assert c.within_position_limits and c.within_velocity_limits
    assert 0.0 < c.peak_velocity_ratio < 1.0
    # the ball's clearance: on the way up at x = 100 the cube's side is 150 -
    # 12 - 112 = 26 px = 39 mm from the ball's side, and the finger on that
    # side sticks out 12 mm beyond the cube (over the top the cube passes
    # 22 px = 33 mm above it): 27 mm
    assert c.clearance["ball"] == pytest.approx(0.027, abs=2e-5)
    assert c.min_clearance == c.clearance["ball"]


def test_an_end_beside_the_target_fails(arm):
    # comes down 20 px too far right, over the box's edge: outside the 12 px box
    _traj, _world, c = _execute(arm, _path([[100, 60], [100, 140], [220, 140], [220, 84]]))
    assert not c.success and not c.in_goal
    assert c.end_error == pytest.approx(20.0, abs=1e-3)
    # C1 mirrors x for a start left of the landmark
    np.testing.assert_allclose(c.goal_coordinates, [-20.0, 24.0], atol=1e-3)
    assert c.reasons == ("ends 20.0 px (30 mm) from the target, outside the goal (C1 frame, "
                         "x -20.0 not in [-12, 12])",)


def test_a_path_through_another_object_fails_and_says_where(arm):
    # straight over at y = 90: the carried cube runs into the ball (94 px)
    _traj, _world, c = _execute(arm, _path([[100, 60], [100, 90], [200, 90], [200, 84]]))
    assert not c.success and c.in_goal
    assert set(c.contacts) == {"ball", "ball/support"}  # the finger leads, the cube follows
    assert c.contacts["ball"][1] in ("carried", "finger+")
    assert c.clearance["ball"] < 0.0  # penetration depth, signed
    assert any(" touches ball at waypoint " in r for r in c.reasons)


def test_passing_close_is_clearance_not_contact(arm):
    # under a higher ball (104 px): its shelf's underside at 104 - 12 px - 6 mm
    # = 88 px, the carried cube's top at 66 + 12 = 78 px: 10 px = 15 mm
    scene = Scene({"cup": [100.0, 60.0], "box": [200.0, 60.0], "ball": [150.0, 104.0]})
    _traj, _world, c = _execute(arm, _path([[100, 60], [100, 66], [200, 66], [200, 84]]),
                                scene=scene)
    assert c.contacts == {} and c.success
    assert c.clearance["ball"] == pytest.approx(0.015, abs=2e-5)


def test_joint_limits_are_measured(arm):
    traj, world, c = _execute(arm, GOOD)
    assert c.success
    upper = traj.upper.copy()
    upper[1] = traj.q[:, 1].max() - 0.01  # S2 now leaves its range
    out = rw.check_execution(arm, dataclasses.replace(traj, upper=upper), world, PLACE_ON, SCENE)
    assert not out.success and not out.within_position_limits
    assert "a joint leaves its position limits" in out.reasons
    fast = dataclasses.replace(traj, times=traj.times * (0.5 * c.peak_velocity_ratio))
    out = rw.check_execution(arm, fast, world, PLACE_ON, SCENE)
    assert not out.success and not out.within_velocity_limits
    assert out.peak_velocity_ratio == pytest.approx(2.0, rel=1e-9)
    assert "joint speed 2.00 x its limit" in out.reasons


def test_a_goal_relative_to_the_start_and_the_verb_frames():
    raise_goal = rw.VerbGoal("C3", (0.0, 52.0), (-12.0, 40.0), (12.0, 64.0))
    np.testing.assert_allclose(rw.goal_target(raise_goal, SCENE, "cup", None), [100.0, 112.0])
    away = rw.VerbGoal("C2", (85.0, 0.0), (28.0, -12.0), (142.0, 12.0), relative_to_start=True)
    # C2: x from the box toward the cup (-x in the image): 85 px farther left
    np.testing.assert_allclose(rw.goal_target(away, SCENE, "cup", "box"), [15.0, 60.0])
    np.testing.assert_allclose(rw.goal_coordinates(away, SCENE, "cup", "box", [40.0, 60.0]),
                               [60.0, 0.0], atol=1e-12)
    # C1 mirrors x for a start left of the landmark: 50 px beyond is to its right
    jump = rw.VerbGoal("C1", (-50.0, 0.0), (-62.0, -12.0), (-38.0, 12.0))
    np.testing.assert_allclose(rw.goal_target(jump, SCENE, "cup", "box"), [250.0, 60.0])


def test_bad_goals_and_arguments_are_refused(arm):
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.VerbGoal: argument 'frame': "
                       r"expected one of 'C1', 'C2', 'C3', 'C4' \(a goal has one landmark\), "
                       r"got 'C5'$"):
        rw.VerbGoal("C5", (0, 0), (0, 0), (0, 0))
    with pytest.raises(ValueError, match=r"low <= target <= high on every axis"):
        rw.VerbGoal("C1", (0, 30), (-1, 0), (1, 20))
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.check_execution: argument 'traj': "
                       r"expected a JointTrajectory, got int 3$"):
        rw.check_execution(arm, 3, rw.build_world(SCENE, "cup", "box"), PLACE_ON, SCENE)
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.build_world: argument 'trajector': "
                       r"expected one of \['cup', 'box', 'ball'\], got 'mug'$"):
        rw.build_world(SCENE, "mug")


def test_every_demonstrated_ra5_end_lies_in_its_verbs_goal():
    """The goals come from the verbs' frames, the same for every scene: the
    demonstrator's own RA-5 ends all lie inside them."""
    from rpdhmm.experiments.demonstrator import make_experiment
    from rpdhmm.experiments.execution import VERB_GOALS

    exp = make_experiment(0)
    for demo, req in zip(exp.test, exp.requests):
        goal = VERB_GOALS[demo.verb]
        landmark = req.reference if req.reference in req.scene.objects else None
        e = rw.goal_coordinates(goal, req.scene, req.trajector, landmark, demo.trajectory[-1])
        assert np.all(e >= goal.low) and np.all(e <= goal.high), (demo.id, e)


# --------------------------------------------------------------------------- MuJoCo


def test_the_simulated_arm_has_pinocchios_kinematics(arm):
    """MuJoCo compiles the same URDF: the flange pose agrees with Pinocchio's
    to 1e-9 m (and 1e-9 in the rotation) over random postures."""
    sim = pytest.importorskip("rpdhmm.robot.sim", exc_type=ImportError)
    flange = load_robot("pa10")
    world = rw.build_world(SCENE, "cup", "box", CAL)
    s = sim.SimWorld(world, width=64, height=48)
    rng = np.random.default_rng(20110925)
    worst_p = worst_r = 0.0
    for _ in range(200):
        q = flange.random_configuration(rng)
        a, b = s.flange_pose(q), flange.tool_pose(q)
        worst_p = max(worst_p, float(np.abs(a[:3, 3] - b[:3, 3]).max()))
        worst_r = max(worst_r, float(np.abs(a[:3, :3] - b[:3, :3]).max()))
    assert worst_p < 1e-9 and worst_r < 1e-9
    np.testing.assert_array_equal(s.model.jnt_range, np.column_stack([flange.lower,
                                                                      flange.upper]))


def test_mujoco_sees_the_contacts_the_measure_finds(arm):
    sim = pytest.importorskip("rpdhmm.robot.sim", exc_type=ImportError)
    traj, world, c = _execute(arm, _path([[100, 60], [100, 90], [200, 90], [200, 84]]))
    s = sim.SimWorld(world, width=64, height=48)
    t = c.contacts["ball"][0]
    hit = [p for p in s.contacts(traj.q[t + 2]) if "ball" in p[:2]]
    assert hit and all(d < 0 for *_, d in hit)
    good, world, ok = _execute(arm, GOOD)
    assert ok.success
    named = {"ball", "ball/support", "board", "table"}
    for q in good.q:
        assert not [p for p in s.contacts(q) if named & set(p[:2])]


def test_a_keyframe_strip_and_a_video_are_written(tmp_path, arm):
    sim = pytest.importorskip("rpdhmm.robot.sim", exc_type=ImportError)
    traj, world, _ = _execute(arm, GOOD[::6])  # 10 waypoints: a short clip
    s = sim.SimWorld(world, width=96, height=72)
    img = s.render(traj.q[0])
    assert img.shape == (72, 96, 3) and img.std() > 10  # not a blank frame
    assert sim.keyframe_strip(s, traj, tmp_path / "strip.png", frames=3) == 3
    assert (tmp_path / "strip.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    path, n = sim.write_video([(s, traj, "place-on")], tmp_path / "clip.mp4", hold=0.1)
    assert path.suffix == "." + sim.video_format() and path.stat().st_size > 1000
    assert n == len(np.arange(0.0, traj.times[-1] + 1e-9, 1 / 30)) + 3
    assert math.isfinite(float(traj.times[-1]))
