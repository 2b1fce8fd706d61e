"""Tests of rpdhmm.robot (SPEC §8): PA-10 model, calibration, IK, timing, IO."""

from __future__ import annotations

import csv
import dataclasses
import importlib.metadata
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import figure_checks
import numpy as np
import pytest

import rpdhmm.robot
from rpdhmm.plotting import plot_joints, plot_tool_path
from rpdhmm.robot import (
    Calibration,
    IKOptions,
    IKStatus,
    JointTrajectory,
    Robot,
    RobotDataMissingError,
    check_velocity,
    check_workspace,
    default_calibration,
    gripper_down,
    load_calibration,
    load_robot,
    load_trajectory_csv,
    load_trajectory_npz,
    named_calibration,
    plan_trajectory,
    save_calibration,
    save_trajectory_csv,
    save_trajectory_npz,
    solve_ik,
    solve_ik_trajectory,
    table_calibration,
)

SEED = 20110925  # IROS 2011 opening day
REPO = Path(__file__).resolve().parents[2]

# The published modified-DH table of the PA-10 (docs/robot.md, set A):
# alpha_{i-1}, a_{i-1}, d_i per joint (Craig's convention).
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2])
DH_A = np.zeros(7)
DH_D = np.array([0.317, 0.0, 0.450, 0.0, 0.480, 0.0, 0.070])
LIMITS_DEG = np.array([177.0, 94.0, 174.0, 137.0, 255.0, 165.0, 255.0])


def dh_forward(q: np.ndarray) -> np.ndarray:
    """Flange pose from the modified-DH product, numpy only."""
    t = np.eye(4)
    for alpha, a, d, theta in zip(DH_ALPHA, DH_A, DH_D, q):
        ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
        link = np.array(
            [
                [ct, -st, 0.0, a],
                [st * ca, ct * ca, -sa, -sa * d],
                [st * sa, ct * sa, ca, ca * d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
        t = t @ link
    return t


def rotation_angle(r: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0)))


@pytest.fixture(scope="module")
def pa10() -> Robot:
    return load_robot("pa10")


def place_on_arc(frames: int = 75) -> np.ndarray:
    """A synthetic place-on motion in pixels: lift, arc over, come down."""
    s = np.linspace(0.0, 1.0, frames)
    s = 0.5 - 0.5 * np.cos(np.pi * s)  # smooth start and stop
    start, end = np.array([60.0, 50.0]), np.array([250.0, 90.0])
    pts = start + (end - start) * s[:, None]
    pts[:, 1] += 120.0 * np.sin(np.pi * s)
    return pts


# --------------------------------------------------------------------------
# the PA-10 model
# --------------------------------------------------------------------------


def test_pa10_urdf_geometry_covers_the_arm(pa10):
    """The URDF's visual and collision shapes (cylinders along the published
    segments, spheres at the joints) load in Pinocchio, the same for both,
    and in the rest posture every segment of the kinematic chain lies inside
    the union of the collision shapes."""
    import pinocchio as pin

    from rpdhmm import robots

    text = robots.urdf_text(robots.PA10_URDF)
    geoms = {kind: pin.buildGeomFromUrdfString(pa10.model, text, kind)
             for kind in (pin.GeometryType.COLLISION, pin.GeometryType.VISUAL)}
    col, vis = geoms[pin.GeometryType.COLLISION], geoms[pin.GeometryType.VISUAL]
    assert col.ngeoms == vis.ngeoms == 8
    for a, b in zip(col.geometryObjects, vis.geometryObjects):
        assert a.parentJoint == b.parentJoint
        np.testing.assert_array_equal(a.placement.homogeneous, b.placement.homogeneous)
    data = pa10.model.createData()
    gdata = pin.GeometryData(col)
    pin.updateGeometryPlacements(pa10.model, data, col, gdata, pa10.rest)
    # points along the chain base -> S2 -> E1 -> W1 -> flange
    pin.forwardKinematics(pa10.model, data, pa10.rest)
    chain = [np.zeros(3)] + [np.array(data.oMi[j].translation) for j in (2, 4, 6, 7)]
    points = [a + (b - a) * u for a, b in zip(chain, chain[1:]) for u in np.linspace(0, 1, 25)]

    def inside(p, obj, placement) -> bool:
        local = placement.inverse().act(p)
        g = obj.geometry
        if type(g).__name__ == "Sphere":
            return bool(np.linalg.norm(local) <= g.radius + 1e-9)
        return bool(np.hypot(local[0], local[1]) <= g.radius + 1e-9
                    and abs(local[2]) <= g.halfLength + 1e-9)

    for p in points:
        assert any(inside(p, o, gdata.oMg[i]) for i, o in enumerate(col.geometryObjects)), p


def test_pa10_fk_equals_modified_dh_product(pa10):
    rng = np.random.default_rng(SEED)
    qs = [np.zeros(7)] + [pa10.random_configuration(rng) for _ in range(300)]
    for q in qs:
        np.testing.assert_allclose(pa10.tool_pose(q), dh_forward(q), atol=1e-12, rtol=0)


def test_pa10_known_postures(pa10):
    # straight up: the flange sits at the sum of the link lengths
    np.testing.assert_allclose(pa10.tool_position(np.zeros(7)), [0, 0, 1.317], atol=1e-15)
    q = np.zeros(7)
    q[1] = np.pi / 2  # S2 tilts the arm forward to the horizontal
    np.testing.assert_allclose(pa10.tool_position(q), [1.0, 0, 0.317], atol=1e-12)
    # the rest posture points the tool straight down
    r = pa10.tool_pose(pa10.rest)[:3, :3]
    assert rotation_angle(r @ gripper_down().T) < 1e-12


def test_pa10_limits_and_names(pa10):
    assert pa10.joint_names == ("S1", "S2", "S3", "E1", "E2", "W1", "W2")
    np.testing.assert_allclose(pa10.upper, np.deg2rad(LIMITS_DEG), rtol=1e-15)
    np.testing.assert_allclose(pa10.lower, -np.deg2rad(LIMITS_DEG), rtol=1e-15)
    np.testing.assert_allclose(pa10.velocity_limits, np.pi)
    assert pa10.tool_frame == "tool0"
    assert pa10.reach == pytest.approx(1.0)
    slow = load_robot("pa10", velocity_limits=1.0)
    np.testing.assert_allclose(slow.velocity_limits, 1.0)


def test_tool_offset_adds_tcp_frame(pa10):
    tcp = load_robot("pa10", tool_offset=0.2)
    assert tcp.tool_frame == "tcp"
    q = np.random.default_rng(SEED).uniform(pa10.lower, pa10.upper)
    flange = pa10.tool_pose(q)
    np.testing.assert_allclose(
        tcp.tool_position(q), flange[:3, 3] + 0.2 * flange[:3, 2], atol=1e-12
    )


def test_tool_offset_may_be_a_pose_in_the_flange_frame(pa10):
    """(x, y, z) [m] or (x, y, z, qw, qx, qy, qz): the tool's pose in the robot's
    tool frame, so that tool pose = flange pose @ offset."""
    half = math.sqrt(0.5)
    offset = np.eye(4)
    offset[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90° about z
    offset[:3, 3] = [0.01, -0.02, 0.15]
    tcp = load_robot("pa10", tool_offset=[0.01, -0.02, 0.15, half, 0.0, 0.0, half])
    moved = load_robot("pa10", tool_offset=(0.01, -0.02, 0.15))
    assert tcp.tool_frame == moved.tool_frame == "tcp"
    rng = np.random.default_rng(SEED)
    for q in rng.uniform(pa10.lower, pa10.upper, size=(5, 7)):
        flange = pa10.tool_pose(q)
        np.testing.assert_allclose(tcp.tool_pose(q), flange @ offset, atol=1e-12)
        np.testing.assert_allclose(moved.tool_pose(q)[:3, :3], flange[:3, :3], atol=1e-15)
        np.testing.assert_allclose(moved.tool_position(q), flange[:3, :3] @ [0.01, -0.02, 0.15]
                                   + flange[:3, 3], atol=1e-12)
    # along z only: the distance form, bit for bit
    q = rng.uniform(pa10.lower, pa10.upper)
    assert (load_robot("pa10", tool_offset=[0, 0, 0.2]).tool_pose(q).tobytes()
            == load_robot("pa10", tool_offset=0.2).tool_pose(q).tobytes())
    # zero and the identity add no frame
    for none in (0.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]):
        assert load_robot("pa10", tool_offset=none).tool_frame == "tool0"
    # IK then solves for the tool: its pose reaches the target
    target = pa10.tool_pose(pa10.rest) @ offset
    res = solve_ik(tcp, target[:3, 3], target[:3, :3])
    assert res.converged
    np.testing.assert_allclose(tcp.tool_pose(res.q), target, atol=1e-6)


def test_tool_offset_refuses_what_is_no_pose():
    P = r"^rpdhmm\.robot\.load_robot: argument 'tool_offset': expected "
    with pytest.raises(ValueError, match=P + r"a distance \[m\] >= 0 along the tool's z axis, "
                       r"or the tool's pose in the robot's tool frame: \(x, y, z\) \[m\] or "
                       r"\(x, y, z, qw, qx, qy, qz\), got shape \(4,\)$"):
        load_robot("pa10", tool_offset=[0.0, 0.0, 0.1, 1.0])
    with pytest.raises(ValueError, match=P + r"finite values, got nan at index \(1,\)$"):
        load_robot("pa10", tool_offset=[0.0, np.nan, 0.1])
    with pytest.raises(ValueError, match=P + r"a unit quaternion \(qw, qx, qy, qz\) after x, y, "
                       r"z \(\|q\| within 1e-06 of 1\), got \|q\| = 2$"):
        load_robot("pa10", tool_offset=[0.0, 0.0, 0.1, 2.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=P + r"a unit quaternion .*got \|q\| = 0$"):
        load_robot("pa10", tool_offset=[0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=P + r"a finite number >= 0, got -0.1$"):
        load_robot("pa10", tool_offset=-0.1)
    with pytest.raises(TypeError, match=P + r"a number >= 0, got str"):
        load_robot("pa10", tool_offset="0,0,0.1")
    with pytest.raises(TypeError, match=P + r"an array of real numbers"):
        load_robot("pa10", tool_offset=[0.0, 0.0, "x"])


def test_kdl_fixture_matches_urdf(pa10):
    """The committed fixture of tests/kdl must be FK of the shipped URDF."""
    path = REPO / "tests" / "kdl" / "pa10_fk_fixture.csv"
    rows = [
        r for r in csv.reader(ln for ln in path.read_text().splitlines() if not ln.startswith("#"))
    ]
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[:7] == list(pa10.joint_names)
    assert len(body) >= 50
    for row in body:
        pose = pa10.tool_pose(row[:7])
        np.testing.assert_allclose(row[7:10], pose[:3, 3], atol=1e-15)
        np.testing.assert_allclose(row[10:19].reshape(3, 3), pose[:3, :3], atol=1e-15)


# --------------------------------------------------------------------------
# inverse kinematics
# --------------------------------------------------------------------------


def test_ik_reaches_500_random_full_poses(pa10):
    """Position + the sampled pose's own orientation, from the rest posture."""
    rng = np.random.default_rng(SEED)
    first_try = 0
    for _ in range(500):
        q_true = pa10.random_configuration(rng)
        target = pa10.tool_pose(q_true)
        res = solve_ik(pa10, target[:3, 3], target[:3, :3], restarts=8)
        assert res.status is IKStatus.CONVERGED, (q_true, res)
        assert np.all(res.q >= pa10.lower) and np.all(res.q <= pa10.upper)
        reached = dh_forward(res.q)  # checked with the independent DH model
        assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) <= 1e-6
        assert rotation_angle(reached[:3, :3] @ target[:3, :3].T) <= 1e-5
        first_try += res.attempts == 1
    assert first_try >= 475  # restarts are the exception, not the rule


def test_ik_position_only(pa10):
    rng = np.random.default_rng(SEED + 1)
    for _ in range(50):
        target = pa10.tool_position(pa10.random_configuration(rng))
        res = solve_ik(pa10, target, orientation=None, restarts=4)
        assert res.converged
        assert np.linalg.norm(dh_forward(res.q)[:3, 3] - target) <= 1e-6
        assert res.orientation_error == 0.0


def test_ik_respects_limits_from_outside_start(pa10):
    q0 = pa10.rest.copy()
    q0[[1, 3]] = 2.5  # S2 and E1 beyond their limits
    target = pa10.tool_position(pa10.rest)
    res = solve_ik(pa10, target, q0=q0)
    assert res.converged
    assert np.all(res.q >= pa10.lower) and np.all(res.q <= pa10.upper)
    res = solve_ik(pa10, target, q0=pa10.upper + 1.0, restarts=8)  # outside every limit
    assert res.converged
    assert np.all(res.q >= pa10.lower) and np.all(res.q <= pa10.upper)


def test_ik_is_deterministic_and_prefers_rest(pa10):
    target = default_calibration().to_robot([[160.0, 120.0]])[0]
    a = solve_ik(pa10, target)
    b = solve_ik(pa10, target)
    np.testing.assert_array_equal(a.q, b.q)
    # the null-space pull keeps the solution near the rest posture
    assert np.abs(a.q - pa10.rest).max() < np.deg2rad(45)


@pytest.mark.parametrize("make", [default_calibration, table_calibration])
def test_default_workspace_reachable_gripper_down(pa10, make):
    cal = make()
    results = check_workspace(pa10, cal)
    assert len(results) == 5
    for res in results:
        assert res.status is IKStatus.CONVERGED
        assert res.position_error <= 1e-6
    # well inside: with the gripper down the wrist centre sits 0.07 m above
    # the target; shoulder-wrist distance 0.45 + 0.48 at full stretch and
    # sqrt(0.45^2 + 0.48^2 + 2 0.45 0.48 cos 137 deg) at the elbow's limit
    w, h = cal.image_size
    edge = cal.to_robot([[0, 0], [w, 0], [w, h], [0, h], [w / 2, 0], [w / 2, h]])
    wrist = edge + [0.0, 0.0, 0.07]
    dist = np.linalg.norm(wrist - [0.0, 0.0, 0.317], axis=1)
    fold = math.sqrt(0.45**2 + 0.48**2 + 2 * 0.45 * 0.48 * math.cos(np.deg2rad(137 - 14)))
    assert dist.max() <= 0.93 - 0.10
    assert dist.min() >= fold
    if make is default_calibration:  # docs/robot.md: 0.60-0.68 m from the shoulder
        assert 0.599 <= dist.min() and dist.max() <= 0.68
    # also with a 0.10 m tool (the simulated world's gripper)
    assert all(r.converged for r in check_workspace(load_robot("pa10", tool_offset=0.1), cal))


def test_unreachable_targets_are_flagged(pa10):
    far = solve_ik(pa10, [2.0, 0.0, 0.3])
    assert far.status is IKStatus.OUT_OF_REACH and not far.converged
    assert far.position_error > 0.9 and far.iterations == 0
    # inside the reach bound of 1.0 m, but the wrist centre 0.07 m above a
    # gripper-down target would be 0.953 m from the shoulder (max 0.93 m)
    edge = solve_ik(pa10, [0.95, 0.0, 0.317], restarts=2)
    assert edge.status in (IKStatus.STALLED, IKStatus.MAX_ITERATIONS)
    assert edge.position_error > 1e-3
    assert np.all(edge.q >= pa10.lower) and np.all(edge.q <= pa10.upper)
    # the reported residual is the true one
    assert edge.position_error == pytest.approx(
        np.linalg.norm(pa10.tool_position(edge.q) - [0.95, 0.0, 0.317]), rel=1e-9
    )


def test_trajectory_flags_exactly_the_unreachable_part(pa10):
    xs = np.linspace(0.5, 1.1, 61)
    targets = np.column_stack([xs, np.zeros_like(xs), np.full_like(xs, 0.317)])
    ik = solve_ik_trajectory(pa10, targets)
    wrist_dist = np.hypot(xs, 0.07)  # wrist centre to shoulder, gripper down
    reachable = wrist_dist < 0.93 - 1e-3
    unreachable = wrist_dist > 0.93 + 1e-9
    assert ik.converged[reachable].all()
    assert not ik.converged[unreachable].any()
    assert np.all(ik.position_error[unreachable] > 1e-4)
    assert np.all(ik.q >= pa10.lower) and np.all(ik.q <= pa10.upper)
    assert set(ik.failed_waypoints) >= set(np.flatnonzero(unreachable))
    # every reported residual is the true one of the returned configuration
    for q, target, err, rot in zip(ik.q, targets, ik.position_error, ik.orientation_error):
        pose = dh_forward(q)
        assert err == pytest.approx(np.linalg.norm(pose[:3, 3] - target), rel=1e-9, abs=1e-15)
        assert rot == pytest.approx(
            rotation_angle(pose[:3, :3] @ gripper_down().T), rel=1e-6, abs=1e-7
        )


def test_place_on_arc_tracks_target(pa10):
    points = place_on_arc(75)
    traj = plan_trajectory(pa10, points)
    assert isinstance(traj, JointTrajectory)
    assert traj.all_converged
    assert np.all(traj.q >= pa10.lower) and np.all(traj.q <= pa10.upper)
    # the tool path, by independent DH forward kinematics, within 1 mm
    tool = np.array([dh_forward(q)[:3, 3] for q in traj.q])
    np.testing.assert_allclose(tool, traj.tool_positions, atol=1e-12)
    assert np.linalg.norm(tool - traj.targets, axis=1).max() <= 1e-3
    assert traj.position_error.max() <= 1e-6
    np.testing.assert_allclose(traj.targets, default_calibration().to_robot(points), atol=1e-15)
    # the gripper stays pointing down
    for q in traj.q:
        assert rotation_angle(dh_forward(q)[:3, :3] @ gripper_down().T) <= 1e-5
    # continuous joint path (no configuration flips between frames)
    assert np.abs(np.diff(traj.q, axis=0)).max() < np.deg2rad(3)
    assert traj.time_scale == 1.0
    np.testing.assert_allclose(traj.times, np.arange(75) / 30.0)


def test_closed_path_returns_to_its_configuration(pa10):
    """Warm start + null-space pull: a loop ends where it started."""
    t = np.linspace(0, 2 * np.pi, 90)
    pts = np.column_stack([160 + 80 * np.cos(t), 120 + 60 * np.sin(t)])
    ik = solve_ik_trajectory(pa10, default_calibration().to_robot(np.vstack([pts, pts])))
    assert ik.all_converged
    np.testing.assert_allclose(ik.q[89], ik.q[0], atol=np.deg2rad(2))
    np.testing.assert_allclose(ik.q[179], ik.q[90], atol=np.deg2rad(0.5))


# --------------------------------------------------------------------------
# timing
# --------------------------------------------------------------------------


def test_velocity_known_answer():
    q = np.zeros((31, 2))
    q[:, 0] = np.linspace(0.0, 2.0, 31)  # 2 rad in 1 s at 30 frame/s
    chk = check_velocity(q, [1.0, 1.0], fps=30.0)
    assert chk.exceeded and chk.peak_ratio == pytest.approx(2.0)
    assert chk.factor == pytest.approx(2.0)
    assert chk.times[-1] == pytest.approx(2.0)
    assert np.abs(chk.velocities).max() == pytest.approx(1.0)
    ok = check_velocity(q, 4.0)
    assert not ok.exceeded and ok.factor == 1.0
    assert ok.times[-1] == pytest.approx(1.0)
    margin = check_velocity(q, 4.0, margin=0.25)
    assert margin.factor == pytest.approx(2.0)


def test_fast_trajectory_is_slowed_down(pa10):
    points = place_on_arc(12)  # the arc in 0.4 s: too fast for 0.5 rad/s joints
    slow = load_robot("pa10", velocity_limits=0.5)
    traj = plan_trajectory(slow, points)
    assert traj.all_converged
    assert traj.peak_velocity_ratio > 1.0
    assert traj.time_scale == pytest.approx(traj.peak_velocity_ratio)
    ratio = np.abs(traj.velocities()) / slow.velocity_limits
    assert ratio.max() == pytest.approx(1.0, rel=1e-9)
    np.testing.assert_allclose(traj.times, np.arange(12) / 30.0 * traj.time_scale)


# --------------------------------------------------------------------------
# calibration
# --------------------------------------------------------------------------


def test_default_calibration_geometry():
    """The default stands the image up in front of the arm: image x to the
    robot's right, image y up (SPEC §9), 0.60 m in front of the base."""
    cal = default_calibration()
    corners = cal.workspace_corners()
    np.testing.assert_allclose(
        corners,
        [[0.6, 0.24, 0.05], [0.6, -0.24, 0.05], [0.6, -0.24, 0.41], [0.6, 0.24, 0.41]],
        atol=1e-12,
    )
    np.testing.assert_allclose(cal.to_robot([[160.0, 120.0]])[0], [0.6, 0.0, 0.23], atol=1e-12)
    # raise lifts: +52 px in the image is +78 mm up
    lift = cal.to_robot([[100.0, 152.0]])[0] - cal.to_robot([[100.0, 100.0]])[0]
    np.testing.assert_allclose(lift, [0.0, 0.0, 0.078], atol=1e-12)
    assert cal.matrix.tobytes() == Calibration().matrix.tobytes()
    assert cal.matrix.tobytes() == named_calibration("front").matrix.tobytes()
    pts = np.array([[10.0, 20.0], [300.0, 7.0]])
    np.testing.assert_allclose(cal.to_image(cal.to_robot(pts))[:, :2], pts, atol=1e-9)
    # a third data coordinate points out of the image, toward the robot
    np.testing.assert_allclose(cal.to_robot([[0.0, 0.0, 100.0]])[0], [0.45, 0.24, 0.05],
                               atol=1e-12)


def test_table_calibration_geometry():
    """The old horizontal map, kept by name: the image as a table top."""
    cal = table_calibration()
    corners = cal.workspace_corners()
    np.testing.assert_allclose(
        corners,
        [[0.42, 0.24, 0.1], [0.42, -0.24, 0.1], [0.78, -0.24, 0.1], [0.78, 0.24, 0.1]],
        atol=1e-12,
    )
    assert cal.plane_height == pytest.approx(0.1)
    assert cal.matrix.tobytes() == named_calibration("table").matrix.tobytes()
    pts = np.array([[10.0, 20.0], [300.0, 7.0]])
    np.testing.assert_allclose(cal.to_image(cal.to_robot(pts))[:, :2], pts, atol=1e-9)
    # 3-D data: the third coordinate goes up (x_axis cross y_axis)
    np.testing.assert_allclose(cal.to_robot([[0.0, 0.0, 100.0]])[0], [0.42, 0.24, 0.25], atol=1e-12)
    # and 3-D data keep this map by default, so that their vertical stays up
    assert default_calibration(3).matrix.tobytes() == cal.matrix.tobytes()
    assert default_calibration(2).matrix.tobytes() == default_calibration().matrix.tobytes()


def test_plan_trajectory_maps_by_the_data_dimension(pa10):
    pts2 = np.array([[60.0, 50.0], [70.0, 60.0], [80.0, 70.0]])
    pts3 = np.column_stack([pts2, [10.0, 20.0, 30.0]])
    t2 = plan_trajectory(pa10, pts2)
    t3 = plan_trajectory(pa10, pts3)
    assert t2.targets.tobytes() == default_calibration().to_robot(pts2).tobytes()
    assert t3.targets.tobytes() == table_calibration().to_robot(pts3).tobytes()
    same = plan_trajectory(pa10, pts3, table_calibration())
    assert same.q.tobytes() == t3.q.tobytes()


def test_named_calibrations_and_their_errors():
    assert rpdhmm.robot.CALIBRATION_NAMES == ("front", "table")
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.named_calibration: argument 'name': "
                       r"expected one of \('front', 'table'\), got 'desk'$"):
        named_calibration("desk")
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.named_calibration: argument 'name': "
                       r"expected one of \('front', 'table'\), got int 3$"):
        named_calibration(3)
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.default_calibration: argument "
                       r"'dims': expected 2 \(image data\) or 3 \(3-D data\), got 4$"):
        default_calibration(4)


def test_calibration_json_round_trip(tmp_path):
    plane = Calibration(scale=0.002, origin=(0.4, 0.1, 0.05), x_axis=(0, -1, 0), y_axis=(0, 0, 1))
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m = np.eye(4)
    m[:3, :3] = 0.001 * rot
    m[:3, 3] = [0.5, 0.0, 0.2]
    full = Calibration(transform=m, image_size=(640, 480))
    for cal in (plane, full):
        path = tmp_path / f"{cal.kind}.json"
        save_calibration(cal, path)
        back = load_calibration(path)
        assert back.kind == cal.kind
        np.testing.assert_array_equal(back.matrix, cal.matrix)
        assert back.image_size == cal.image_size
        assert json.loads(path.read_text())["format"] == "rpdhmm.calibration"
    np.testing.assert_allclose(full.to_robot([[100.0, 0.0, 0.0]])[0], [0.5, 0.1, 0.2])


@pytest.mark.parametrize(
    "doc, match",
    [
        ({"format": "other"}, "format"),
        ({"format": "rpdhmm.calibration", "version": 2}, "version"),
        ({"format": "rpdhmm.calibration", "version": 1, "kind": "cube"}, "kind"),
        ({"format": "rpdhmm.calibration", "version": 1, "kind": "plane"}, "missing"),
        (
            {
                "format": "rpdhmm.calibration",
                "version": 1,
                "kind": "plane",
                "scale_m_per_px": 0.001,
                "origin_m": [0, 0, 0],
                "image_x_axis": [1, 0, 0],
                "image_y_axis": [1, 0, 0],
            },
            "orthogonal",
        ),
        (
            {
                "format": "rpdhmm.calibration",
                "version": 1,
                "kind": "plane",
                "scale_m_per_px": -1,
                "origin_m": [0, 0, 0],
                "image_x_axis": [1, 0, 0],
                "image_y_axis": [0, 1, 0],
            },
            "positive",
        ),
        (
            {
                "format": "rpdhmm.calibration",
                "version": 1,
                "kind": "plane",
                "scale_m_per_px": 0.001,
                "origin_m": [0, 0],
                "image_x_axis": [1, 0, 0],
                "image_y_axis": [0, 1, 0],
            },
            r"shape \(3,\)",
        ),
        (
            {
                "format": "rpdhmm.calibration",
                "version": 1,
                "kind": "transform",
                "matrix": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
            },
            "last row",
        ),
        (
            {
                "format": "rpdhmm.calibration",
                "version": 1,
                "kind": "transform",
                "matrix": [[1, 0], [0, 1]],
            },
            "4x4",
        ),
        (
            {
                "format": "rpdhmm.calibration",
                "version": 1,
                "kind": "transform",
                "matrix": np.eye(4).tolist(),
                "colour": "red",
            },
            "unexpected",
        ),
    ],
)
def test_bad_calibration_files(tmp_path, doc, match):
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=match):
        load_calibration(path)


def test_calibration_not_json(tmp_path):
    path = tmp_path / "cal.json"
    path.write_text("scale: 0.001\n")
    with pytest.raises(ValueError, match="JSON"):
        load_calibration(path)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"[" * 100000 + b"]" * 100000, "nested too deeply"),
        (b"\xff\xfe{}", "not UTF-8"),
        (b'{"format": "rpdhmm.calibration", "version": ' + b"1" * 5000 + b"}", "digits"),
    ],
    ids=["deep-nesting", "not-utf8", "5000-digit-int"],
)
def test_damaged_calibration_files_are_a_value_error_naming_the_file(tmp_path, content, match):
    """These raised RecursionError, or a ValueError without the file's name."""
    path = tmp_path / "cal.json"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=match) as info:
        load_calibration(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("field", ["scale_m_per_px", "origin_m", "image_size_px", "matrix"])
def test_calibration_integers_beyond_float_range_name_the_field(tmp_path, field):
    """400-digit integers raised OverflowError from the float conversion. The
    message names the field as the JSON file spells it."""
    path = tmp_path / "cal.json"
    huge = 10**400
    if field == "matrix":
        doc = {"format": "rpdhmm.calibration", "version": 1, "kind": "transform",
               "matrix": [[huge, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}
    else:
        save_calibration(default_calibration(), path)
        doc = json.loads(path.read_text())
        doc[field] = huge if field == "scale_m_per_px" else [huge] * len(doc[field])
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=f"field '{field}': expected .*, got an integer beyond "
                       "the float range") as info:
        load_calibration(path)
    assert str(path) in str(info.value)


# --------------------------------------------------------------------------
# bad inputs
# --------------------------------------------------------------------------


def test_bad_inputs_raise_with_expected_and_got(pa10):
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.load_robot: argument 'name': "
                       r"expected one of .*got 'kuka'$"):
        load_robot("kuka")
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.load_robot: argument 'name': "
                       r"expected one of .*, got int 7$"):
        load_robot(7)
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.load_robot: argument "
                       r"'velocity_limits': expected a number or shape \(7,\), got shape \(2,\)$"):
        load_robot("pa10", velocity_limits=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.load_robot: argument 'rest': "
                       r"expected a posture inside the joint limits"):
        load_robot("pa10", rest=np.full(7, 10.0))
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik: argument 'position': "
                       r"expected shape \(3,\), got shape \(2,\)$"):
        solve_ik(pa10, [0.5, 0.0])
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik: argument 'position': "
                       r"expected finite values, got nan at index \(1,\)$"):
        solve_ik(pa10, [0.5, np.nan, 0.2])
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.solve_ik: argument 'position': "
                       r"expected an array of real numbers, got str 'here'$"):
        solve_ik(pa10, "here")
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik: argument 'orientation': "
                       r"expected a rotation matrix .*, got \|R\^T R - I\|max = 3, det = 0$"):
        solve_ik(pa10, [0.5, 0.0, 0.2], orientation=np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik: argument 'orientation': "
                       r"expected 'down', None .*, got 'up'$"):
        solve_ik(pa10, [0.5, 0.0, 0.2], orientation="up")
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik: argument 'q0': "
                       r"expected shape \(7,\), got shape \(6,\)$"):
        solve_ik(pa10, [0.5, 0.0, 0.2], q0=np.zeros(6))
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.solve_ik: argument 'robot': "
                       r"expected a Robot from load_robot, got str 'pa10'$"):
        solve_ik("pa10", [0.5, 0.0, 0.2])
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.plan_trajectory: argument 'points': "
                       r"expected shape \(T, 2\) or \(T, 3\) with T >= 1, got shape \(10, 4\)$"):
        plan_trajectory(pa10, np.zeros((10, 4)))
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik_trajectory: argument "
                       r"'positions': expected shape \(T, 3\) with T >= 1, got shape \(3,\)$"):
        solve_ik_trajectory(pa10, np.zeros(3))
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.check_velocity: argument 'q': "
                       r"expected finite values, got nan at index \(0, 0\)$"):
        check_velocity(np.full((3, 7), np.nan), pa10.velocity_limits)
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.check_velocity: argument 'fps': "
                       r"expected a positive finite number, got 0$"):
        check_velocity(np.zeros((3, 7)), pa10.velocity_limits, fps=0)
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.IKOptions: argument 'max_iterations': "
                       r"expected a positive finite number, got 0$"):
        IKOptions(max_iterations=0)
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.save_trajectory_csv: argument 'traj': "
                       r"expected a JointTrajectory, got an array of dtype float64 and shape "
                       r"\(3, 7\)$"):
        save_trajectory_csv(np.zeros((3, 7)), "x.csv")


def test_plan_trajectory_names_its_own_arguments_before_solving(pa10, monkeypatch):
    """The errors of the settings plan_trajectory passes on name it and its
    argument (``velocity_margin``, not check_velocity's ``margin``), and come
    before any inverse kinematics is solved."""
    from rpdhmm.robot import ik

    def no_ik(*args, **kwargs):
        raise AssertionError("IK was solved before the arguments were checked")

    monkeypatch.setattr(ik, "_ik_attempt", no_ik)
    points = np.zeros((3, 2))
    for kwargs, exc, match in (
        ({"velocity_margin": 2}, ValueError, r"argument 'velocity_margin': expected a value in "
         r"\(0, 1\], got 2\.0$"),
        ({"fps": -1.0}, ValueError, r"argument 'fps': expected a positive finite number, got "
         r"-1\.0$"),
        ({"q_start": np.zeros(3)}, ValueError, r"argument 'q_start': expected shape \(7,\), got "
         r"shape \(3,\)$"),
        ({"orientation": "up"}, ValueError, r"argument 'orientation': expected 'down'"),
        ({"options": {}}, TypeError, r"argument 'options': expected IKOptions, got dict \{\}$"),
        ({"calibration": "cal.json"}, TypeError, r"argument 'calibration': expected a "
         r"Calibration, got str 'cal\.json'$"),
    ):
        with pytest.raises(exc, match=r"^rpdhmm\.robot\.plan_trajectory: " + match):
            plan_trajectory(pa10, points, **kwargs)
    with pytest.raises(TypeError, match=r"^rpdhmm\.robot\.plan_trajectory: argument 'robot': "
                       r"expected a Robot from load_robot, got str 'pa10'$"):
        plan_trajectory("pa10", points)


def test_argument_errors_name_the_function_called(pa10):
    for fn, exc, match in (
        (lambda: pa10.tool_pose([1.0, 2.0]), ValueError,
         r"^rpdhmm\.robot\.Robot\.tool_pose: argument 'q': expected shape \(7,\), got shape "
         r"\(2,\)$"),
        (lambda: check_workspace(pa10, restarts=-1), ValueError,
         r"^rpdhmm\.robot\.check_workspace: argument 'restarts': expected an integer >= 0, got "
         r"-1$"),
        (lambda: check_workspace("pa10"), TypeError,
         r"^rpdhmm\.robot\.check_workspace: argument 'robot': expected a Robot"),
        (lambda: gripper_down("x"), TypeError,
         r"^rpdhmm\.robot\.gripper_down: argument 'yaw': expected a number \[rad\], got str "
         r"'x'$"),
        (lambda: Calibration(scale=-1), ValueError,
         r"^rpdhmm\.robot\.Calibration: argument 'scale': expected a positive finite number, "
         r"got -1$"),
        (lambda: Calibration(x_axis=(1, 0, 0), y_axis=(1, 0, 0)), ValueError,
         r"^rpdhmm\.robot\.Calibration: argument 'x_axis': expected an axis orthogonal to "
         r"'y_axis', got dot product 1$"),
        (lambda: default_calibration().to_robot(np.zeros((2, 4))), ValueError,
         r"^rpdhmm\.robot\.Calibration\.to_robot: argument 'points': expected shape"),
        (lambda: solve_ik(pa10, [10**400, 0, 0]), ValueError,
         r"^rpdhmm\.robot\.solve_ik: argument 'position': expected finite values, got an "
         r"integer beyond the float range$"),
        (lambda: solve_ik(pa10, [True, False, True]), TypeError,
         r"^rpdhmm\.robot\.solve_ik: argument 'position': expected an array of real numbers, "
         r"got an array of dtype bool"),
        (lambda: load_robot("pa10", velocity_limits=-1.0), ValueError,
         r"^rpdhmm\.robot\.load_robot: argument 'velocity_limits': expected positive values, "
         r"got \[-1\.0, "),
        (lambda: load_robot("pa10", velocity_limits=np.array([2.0])), ValueError,
         r"^rpdhmm\.robot\.load_robot: argument 'velocity_limits': expected a number or shape "
         r"\(7,\), got shape \(1,\)$"),
    ):
        with pytest.raises(exc, match=match):
            fn()


def test_integers_beyond_int64_are_numbers(pa10):
    """numpy holds them as objects; they are positions all the same."""
    res = solve_ik(pa10, [10**20, 0, 0])
    assert res.status is IKStatus.OUT_OF_REACH


def test_calibration_file_errors_name_the_file_and_field(tmp_path):
    path = tmp_path / "cal.json"
    for key, value, match in (
        ("origin_m", [0, "a", 0], r"expected an array of real numbers, got list \[0, 'a', 0\]$"),
        ("origin_m", 5, r"expected shape \(3,\), got shape \(\)$"),
        ("image_x_axis", [2, 0, 0], r"expected a unit vector, got norm 2$"),
        ("image_size_px", [320, 0], r"expected two positive numbers, got \[320\.0, 0\.0\]$"),
    ):
        doc = default_calibration().to_dict()
        doc[key] = value
        path.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: field '{key}': {match}"):
            load_calibration(path)
    path.write_text(json.dumps(dict(default_calibration().to_dict(), origin_m=[0, math.nan, 0])))
    with pytest.raises(ValueError, match=r"field 'origin_m': expected finite values, got nan at "
                       r"index \(1,\)$"):
        load_calibration(path)


# --------------------------------------------------------------------------
# outputs
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def arc_traj(pa10):
    return plan_trajectory(pa10, place_on_arc(60))


def test_csv_round_trip(tmp_path, arc_traj):
    path = tmp_path / "traj.csv"
    save_trajectory_csv(arc_traj, path)
    assert path.read_text().splitlines()[0] == "time,S1,S2,S3,E1,E2,W1,W2"
    times, q, names = load_trajectory_csv(path)
    np.testing.assert_array_equal(times, arc_traj.times)
    np.testing.assert_array_equal(q, arc_traj.q)
    assert names == arc_traj.joint_names
    bad = tmp_path / "bad.csv"
    bad.write_text("t,S1\n0,1\n")
    with pytest.raises(ValueError, match="header"):
        load_trajectory_csv(bad)


def test_npz_round_trip(tmp_path, arc_traj):
    path = tmp_path / "traj.npz"
    save_trajectory_npz(arc_traj, path)
    back = load_trajectory_npz(path)
    arrays = [f.name for f in dataclasses.fields(JointTrajectory)
              if isinstance(getattr(arc_traj, f.name), np.ndarray)]
    assert len(arrays) == 10
    for f in dataclasses.fields(JointTrajectory):  # every field comes back
        if f.name in arrays:
            np.testing.assert_array_equal(getattr(back, f.name), getattr(arc_traj, f.name))
        else:
            assert getattr(back, f.name) == getattr(arc_traj, f.name), f.name
    assert back.status == arc_traj.status
    assert back.joint_names == arc_traj.joint_names and back.robot_name == "pa10"
    assert back.time_scale == arc_traj.time_scale


def test_plots_render_with_labelled_axes(tmp_path, arc_traj):
    for fn, name in ((plot_joints, "joints.png"), (plot_tool_path, "path.png")):
        fig = fn(arc_traj, tmp_path / name)
        assert (tmp_path / name).stat().st_size > 10_000
        for ax in fig.axes:
            if ax.get_visible():
                assert ax.get_xlabel() and ax.get_ylabel(), (name, ax)


def test_joint_plot_legend_lists_only_what_is_drawn(arc_traj):
    fig = plot_joints(arc_traj)
    assert figure_checks.untrue_legend_entries(fig) == []


def test_joint_plot_draws_the_limits_a_joint_comes_near(arc_traj):
    import dataclasses

    lower = arc_traj.lower.copy()
    upper = arc_traj.upper.copy()
    j = 3  # E1: put its upper limit 4 degrees above the largest angle reached
    upper[j] = arc_traj.q[:, j].max() + math.radians(4.0)
    near = dataclasses.replace(arc_traj, lower=lower, upper=upper)
    fig = figure_checks.render(plot_joints(near))
    assert "limits" in figure_checks.legend_labels(fig)
    assert figure_checks.untrue_legend_entries(fig) == []
    ax = [a for a in fig.axes if a.get_visible()][j]
    drawn = [ln for ln in ax.lines if ln.get_color() == "C3" and figure_checks.is_drawn(ln, ax)]
    assert [ln.get_ydata()[0] for ln in drawn] == [pytest.approx(math.degrees(upper[j]))]


def test_joint_plot_numbers_the_time_axis_of_every_column(arc_traj):
    fig = figure_checks.render(plot_joints(arc_traj))
    axes = [a for a in fig.axes if a.get_visible()]
    columns: dict[float, list] = {}
    for ax in axes:
        columns.setdefault(round(ax.get_position().x0, 3), []).append(ax)
    assert len(columns) == 2
    for col in columns.values():
        bottom = min(col, key=lambda a: a.get_position().y0)
        labels = [t for t in bottom.get_xticklabels() if t.get_visible() and t.get_text()]
        assert labels and bottom.get_xlabel() == "time [s]"


def test_tool_path_plot_shows_the_plane_the_motion_lives_in(pa10, arc_traj):
    """The first view is the path's principal plane: the front view for the
    default (vertical) image plane, where place-on's arc shows; the top view
    for the same image trajectory on the table."""
    fig = plot_tool_path(arc_traj)
    front, second = fig.axes[:2]
    assert front.get_title() == "front view" and second.get_title() == "top view"
    assert front.get_xlabel() == "y [m] (left)" and front.get_ylabel() == "z [m] (up)"
    assert front.xaxis_inverted()  # seen from behind the arm: its left on the left
    _xs, zs = front.get_lines()[0].get_data()
    np.testing.assert_array_equal(zs, arc_traj.targets[:, 2])  # the arc's height is drawn
    assert np.ptp(zs) > 0.05
    table = plan_trajectory(pa10, place_on_arc(75), table_calibration())
    titles = [ax.get_title() for ax in plot_tool_path(table).axes[:2]]
    assert titles[0] == "top view"


def test_tool_path_plot_names_the_units_of_its_legend(arc_traj):
    fig = plot_tool_path(arc_traj)
    assert figure_checks.untrue_legend_entries(fig) == []
    labels = figure_checks.legend_labels(fig)
    assert "position residual [mm]" in labels


def test_plots_refuse_what_is_not_a_joint_trajectory():
    for fn in (plot_joints, plot_tool_path):
        with pytest.raises(TypeError, match=rf"^rpdhmm\.plotting\.{fn.__name__}: argument "
                           r"'traj': expected a JointTrajectory .*, got int 3$"):
            fn(3)


@pytest.mark.parametrize("name", ["plot_joints", "plot_tool_path"])
def test_old_plot_names_warn_and_give_the_plotting_functions(name):
    import rpdhmm.plotting

    with pytest.warns(DeprecationWarning, match=rf"rpdhmm\.robot\.{name} moved to "
                      rf"rpdhmm\.plotting\.{name}") as record:
        old = getattr(rpdhmm.robot, name)
    assert old is getattr(rpdhmm.plotting, name)
    assert record[0].filename == __file__  # the warning names the caller's line
    assert name not in rpdhmm.robot.__all__ and name in rpdhmm.plotting.__all__
    with pytest.raises(AttributeError, match="no attribute 'plot_nothing'"):
        rpdhmm.robot.plot_nothing  # noqa: B018


def test_robot_names_stay_importable_from_the_package():
    assert rpdhmm.robot.__all__ == [
        "CALIBRATION_NAMES", "ROBOT_NAMES", "Calibration", "IKOptions", "IKResult",
        "IKStatus", "JointTrajectory", "Robot", "RobotDataMissingError", "TrajectoryIK",
        "VelocityCheck", "check_velocity", "check_workspace", "default_calibration",
        "gripper_down", "load_calibration", "load_robot", "load_trajectory_csv",
        "load_trajectory_npz", "named_calibration", "plan_trajectory", "save_calibration",
        "save_trajectory_csv", "save_trajectory_npz", "solve_ik", "solve_ik_trajectory",
        "table_calibration"]
    for name in rpdhmm.robot.__all__:
        assert getattr(rpdhmm.robot, name) is not None
    assert rpdhmm.robot.DEFAULT_FPS == 30.0


def test_importing_the_robot_imports_neither_plotting_nor_matplotlib():
    code = ("import sys, rpdhmm.robot; "
            "print(sorted(m for m in ('rpdhmm.plotting', 'matplotlib') if m in sys.modules))")
    env = dict(os.environ)  # the rpdhmm under test
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(rpdhmm.robot.__file__).parents[2]), env.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120, check=True).stdout
    assert out.strip() == "[]"


# --------------------------------------------------------------------------
# optional arms from example-robot-data
# --------------------------------------------------------------------------


def _have_example_robot_data() -> bool:
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


needs_erd = pytest.mark.skipif(
    not _have_example_robot_data(),
    reason="example-robot-data not installed (pip install example-robot-data)",
)


@needs_erd
@pytest.mark.parametrize("name, nq, tool", [("panda", 7, "panda_hand_tcp"), ("ur5", 6, "tool0")])
def test_other_arms_ik(name, nq, tool):
    robot = load_robot(name)
    assert robot.nq == nq and robot.tool_frame == tool
    rng = np.random.default_rng(SEED)
    for _ in range(40):
        target = robot.tool_pose(robot.random_configuration(rng))
        res = solve_ik(robot, target[:3, 3], target[:3, :3], restarts=30)
        assert res.converged, res
        assert np.linalg.norm(robot.tool_position(res.q) - target[:3, 3]) <= 1e-6
        assert np.all(res.q >= robot.lower) and np.all(res.q <= robot.upper)


def test_missing_example_robot_data_says_what_to_install(monkeypatch):
    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(RobotDataMissingError, match="pip install example-robot-data") as info:
        load_robot("ur5")
    assert isinstance(info.value, ImportError)
