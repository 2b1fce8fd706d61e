"""The robot tracks a 3-D pose path: a position and an orientation per waypoint."""

from __future__ import annotations

import dataclasses

import figure_checks
import numpy as np
import pytest
from test_robot import needs_erd

from rpdhmm import orientation as quat
from rpdhmm.plotting import plot_tool_path
from rpdhmm.robot import (
    Calibration,
    IKStatus,
    JointTrajectory,
    gripper_down,
    load_robot,
    load_trajectory_csv,
    load_trajectory_npz,
    plan_trajectory,
    save_trajectory_csv,
    save_trajectory_npz,
    solve_ik_trajectory,
)

ROBOTS = ["pa10", pytest.param("panda", marks=needs_erd), pytest.param("ur5", marks=needs_erd)]


def axis_angle(axis, angle) -> np.ndarray:
    """Unit quaternions of rotations by ``angle`` [rad] about ``axis``."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return quat.exp_map(np.asarray(angle, dtype=float)[..., None] * axis)


def rot_z(angle: float) -> np.ndarray:
    return quat.to_matrix(axis_angle([0, 0, 1], angle))


#: data in millimetres, turned 90° about the vertical and moved: a similarity
DATA_TO_BASE = np.eye(4)
DATA_TO_BASE[:3, :3] = 0.001 * rot_z(np.pi / 2)
DATA_TO_BASE[:3, 3] = [0.05, -0.02, 0.01]
CAL = Calibration(transform=DATA_TO_BASE)


def pose_path(robot, frames: int = 90, tilt_deg: float = 60.0, yaw_deg: float = 45.0):
    """A pouring-like pose path in the data's frame, and the tool offset.

    The held object starts at the data's axes (identity), moves 0.16 m
    across, 0.12 m sideways and 0.06 m up, tilts by ``tilt_deg`` about a
    horizontal axis and turns by ``yaw_deg`` about the vertical, with a
    smooth start and stop. The tool holds it as the robot's rest posture
    holds its tool: at waypoint 0 the tool target is the rest orientation.

    Returns ``(points (T, 3) [mm], quaternions (T, 4), tool_offset, expected
    base-frame tool rotations (T, 3, 3))``.
    """
    s = np.linspace(0.0, 1.0, frames)
    s = 0.5 - 0.5 * np.cos(np.pi * s)
    rest = robot.tool_pose(robot.rest)
    c = rot_z(np.pi / 2)
    base = rest[:3, 3] + np.c_[0.10 * s, 0.12 * np.sin(np.pi * s), 0.06 * s]
    points = (c.T @ (base - DATA_TO_BASE[:3, 3]).T).T / 0.001
    q = quat.multiply(axis_angle([0, 0, 1], np.deg2rad(yaw_deg) * s),
                      axis_angle([1, 0, 0], np.deg2rad(tilt_deg) * s))
    offset = c.T @ rest[:3, :3]
    expected = c @ quat.to_matrix(q) @ offset
    return points, q, offset, expected


def assert_same_bits(a: JointTrajectory, b: JointTrajectory) -> None:
    """Every field of ``a`` and ``b`` equal, arrays bit for bit."""
    for f in dataclasses.fields(JointTrajectory):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name


def geodesic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles [rad] between rotation matrices (T, 3, 3): the rotation angle of
    ``aᵀ b`` from its quaternion (exact near 0, where acos of the trace is not)."""
    rel = np.einsum("tji,tjk->tik", a, b)
    return quat.angle_between(quat.from_matrix(rel), np.array([1.0, 0.0, 0.0, 0.0]))


@pytest.fixture(scope="module", params=ROBOTS)
def tracked(request):
    robot = load_robot(request.param)
    points, q, offset, expected = pose_path(robot)
    traj = plan_trajectory(robot, points, CAL, orientation=q, tool_offset=offset)
    return robot, points, q, offset, expected, traj


def test_pose_path_is_tracked_in_position_and_orientation(tracked):
    robot, points, _q, _offset, expected, traj = tracked
    assert traj.all_converged, traj.status
    fk = np.array([robot.tool_pose(qq) for qq in traj.q])
    pos_err = np.linalg.norm(fk[:, :3, 3] - CAL.to_robot(points), axis=1)
    rot_err = geodesic(fk[:, :3, :3], expected)
    assert pos_err.max() < 1e-3, pos_err.max()
    assert np.rad2deg(rot_err).max() < 0.5, np.rad2deg(rot_err).max()
    # the path does what it says: 60° of tilt, 45° of yaw from the first waypoint
    assert np.rad2deg(geodesic(expected[:1], expected[-1:]))[0] > 60.0
    assert traj.within_limits
    assert np.all(traj.q >= robot.lower) and np.all(traj.q <= robot.upper)
    # the recorded target orientations are the mapped ones, the reached ones FK
    np.testing.assert_allclose(quat.to_matrix(traj.target_orientations), expected, atol=1e-12)
    assert np.all(traj.target_orientations[:, 0] >= 0.0)
    np.testing.assert_allclose(quat.to_matrix(traj.tool_orientations), fk[:, :3, :3],
                               atol=1e-12)
    np.testing.assert_allclose(traj.orientation_error, rot_err, atol=1e-9)
    assert np.rad2deg(traj.orientation_error).max() < 0.5
    # smooth joint motion: no jumps between 30 frame/s waypoints
    assert np.abs(np.diff(traj.q, axis=0)).max() < 0.1


def test_quaternions_matrices_and_their_negatives_give_the_same_bits(tracked):
    robot, points, q, offset, _, traj = tracked
    unit = q / np.linalg.norm(q, axis=-1)[:, None]  # the library's renormalisation
    as_matrices = plan_trajectory(robot, points, CAL, orientation=quat.to_matrix(unit),
                                  tool_offset=offset)
    flipped = q.copy()
    flipped[::3] *= -1.0
    negated = plan_trajectory(robot, points, CAL, orientation=flipped, tool_offset=offset)
    assert_same_bits(traj, as_matrices)
    assert_same_bits(traj, negated)


def test_a_sequence_of_one_rotation_is_the_fixed_rotation_bit_for_bit():
    robot = load_robot("pa10")
    rest = robot.tool_pose(robot.rest)
    s = np.linspace(0.0, 1.0, 40)[:, None]
    p = rest[:3, 3] + s * [0.1, 0.1, -0.05]
    for fixed in ("down", gripper_down(0.3), rest[:3, :3]):
        r = gripper_down() if isinstance(fixed, str) else fixed
        a = solve_ik_trajectory(robot, p, fixed)
        b = solve_ik_trajectory(robot, p, np.repeat(r[None], len(p), axis=0))
        assert a.q.tobytes() == b.q.tobytes()
        assert a.orientation_error.tobytes() == b.orientation_error.tobytes()
        assert a.iterations.tobytes() == b.iterations.tobytes() and a.status == b.status
        assert a.target_orientations is None and b.target_orientations.shape == (40, 4)


def test_a_fixed_orientation_records_no_orientation_sequence():
    robot = load_robot("pa10")
    traj = plan_trajectory(robot, np.array([[60.0, 50.0], [70.0, 60.0], [80.0, 70.0]]))
    assert traj.target_orientations is None and traj.tool_orientations is None
    fig = plot_tool_path(traj)
    assert not any("tool x axis" in t for t in figure_checks.legend_labels(fig))


def test_the_calibration_rotates_orientations_and_the_offset_composes():
    robot = load_robot("pa10")
    points, q, offset, expected = pose_path(robot, frames=12)
    # a plane calibration is a similarity too: its rotation is [x, y, x × y]
    plane = Calibration(scale=0.001, origin=(0.0, 0.0, 0.0), x_axis=(0, 1, 0),
                        y_axis=(-1, 0, 0))
    np.testing.assert_array_equal(plane.rotation(), rot_z(np.pi / 2).round(15) + 0.0)
    np.testing.assert_allclose(CAL.rotation(), rot_z(np.pi / 2), atol=1e-15)
    traj = plan_trajectory(robot, points, CAL, orientation=q, tool_offset=offset)
    no_offset = plan_trajectory(robot, points, CAL, orientation=quat.to_matrix(q) @ offset)
    np.testing.assert_allclose(traj.target_orientations, no_offset.target_orientations,
                               atol=1e-12)
    np.testing.assert_allclose(quat.to_matrix(traj.target_orientations), expected, atol=1e-12)


def test_calibration_rotation_refuses_what_is_no_similarity():
    for change, match in (
        (lambda m: m.__setitem__((0, 1), m[0, 1] + 0.0005), r"expected a similarity transform "
         r"\(scale times a rotation, R\^T R = I within 1e-6\) to map orientations, got "
         r"\|R\^T R - I\|max = 0\.603 after dividing out the scale$"),
        (lambda m: m.__setitem__((slice(0, 3), 2), 2 * m[:3, 2]), r"expected a similarity "),
        (lambda m: m.__setitem__((slice(0, 3), 0), -m[:3, 0]), r"expected a transform without a "
         r"mirror \(det > 0\) to map orientations, got det -1e-09$"),
    ):
        m = DATA_TO_BASE.copy()
        change(m)
        with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.Calibration\.rotation: argument "
                           r"'transform': " + match):
            Calibration(transform=m).rotation()
    # a uniform scale is divided out: the rotation comes back orthonormal
    np.testing.assert_allclose(CAL.rotation() @ CAL.rotation().T, np.eye(3), atol=1e-15)


def test_pose_trajectory_files_round_trip(tmp_path, tracked):
    traj = tracked[-1]
    save_trajectory_csv(traj, tmp_path / "t.csv")
    header = (tmp_path / "t.csv").read_text().splitlines()[0].split(",")
    assert header[-4:] == ["target_qw", "target_qx", "target_qy", "target_qz"]
    _times, q, names = load_trajectory_csv(tmp_path / "t.csv")
    assert names == traj.joint_names and q.tobytes() == traj.q.tobytes()
    *_, quats = load_trajectory_csv(tmp_path / "t.csv", orientations=True)
    assert quats.tobytes() == traj.target_orientations.tobytes()
    save_trajectory_npz(traj, tmp_path / "t.npz")
    assert_same_bits(traj, load_trajectory_npz(tmp_path / "t.npz"))


def test_old_trajectory_files_still_load(tmp_path):
    """A version-1 .npz (no format_version, no orientation arrays) and a CSV
    without orientation columns load as before."""
    robot = load_robot("pa10")
    traj = plan_trajectory(robot, np.array([[60.0, 50.0], [70.0, 60.0]]))
    save_trajectory_npz(traj, tmp_path / "new.npz")
    with np.load(tmp_path / "new.npz") as f:
        old = {k: f[k] for k in f.files if k != "format_version"}
    assert "target_orientations" not in old
    np.savez(tmp_path / "old.npz", **old)
    back = load_trajectory_npz(tmp_path / "old.npz")
    assert back.target_orientations is None and back.q.tobytes() == traj.q.tobytes()
    np.savez(tmp_path / "future.npz", **old, format_version=np.array(3))
    with pytest.raises(ValueError, match=r"future\.npz: expected format_version 1 or 2, got 3$"):
        load_trajectory_npz(tmp_path / "future.npz")
    save_trajectory_csv(traj, tmp_path / "old.csv")
    *_, quats = load_trajectory_csv(tmp_path / "old.csv", orientations=True)
    assert quats is None


def test_pose_plot_draws_tool_triads_with_a_true_legend(tracked):
    traj = tracked[-1]
    fig = plot_tool_path(traj)
    assert figure_checks.untrue_legend_entries(fig) == []
    labels = figure_checks.legend_labels(fig)
    for axis in "xyz":
        assert f"tool {axis} axis (reached, 6 waypoints)" in labels
    assert "orientation residual [deg]" in labels
    # triads in the top and the side view: 6 segments per axis in each
    for ax in fig.axes[:2]:
        triads = [line for line in ax.get_lines() if line.get_color() in
                  ("#d62728", "#2ca02c", "#1f3fbf")]
        assert len(triads) == 3
        assert all(np.isnan(line.get_xdata()).sum() == 6 for line in triads)
    assert "°" in figure_checks.titles(fig)


P = r"^rpdhmm\.robot\.plan_trajectory: argument "


@pytest.mark.parametrize("make, exc, match", [
    (lambda q, R: np.zeros((12, 5)), ValueError,
     P + r"'orientation': expected a 3x3 rotation, \(T, 4\) unit quaternions \(w, x, y, z\) or "
         r"\(T, 3, 3\) rotation matrices, got shape \(12, 5\)$"),
    (lambda q, R: q[:, :3], ValueError, P + r"'orientation': expected a 3x3 rotation, .*got "
     r"shape \(12, 3\)$"),
    (lambda q, R: q[:7], ValueError, P + r"'orientation': expected one orientation per waypoint "
     r"\(12\), got 7 \(shape \(7, 4\)\)$"),
    (lambda q, R: R[:11], ValueError, P + r"'orientation': expected one orientation per waypoint "
     r"\(12\), got 11 \(shape \(11, 3, 3\)\)$"),
    (lambda q, R: q * 1.01, ValueError, P + r"'orientation': expected unit quaternions \(\|q\| "
     r"within 1e-06 of 1\), got \|q\| = 1\.01 at index \(0,\)$"),
    (lambda q, R: np.where(np.arange(12)[:, None] == 4, np.nan, q), ValueError,
     P + r"'orientation': expected finite values, got nan at index \(4, 0\)$"),
    (lambda q, R: np.concatenate([R[:5], 2 * R[5:6], R[6:]]), ValueError,
     P + r"'orientation': expected rotation matrices \(R\^T R = I within 1e-6, det \+1\), got "
         r"\|R\^T R - I\|max = 3, det = 8 at waypoint 5$"),
    (lambda q, R: -R, ValueError, P + r"'orientation': expected rotation matrices .*, det = -1 at "
     r"waypoint 0$"),
    (lambda q, R: "up", ValueError, P + r"'orientation': expected 'down', None \(position only\), "
     r"a 3x3 rotation, or one per waypoint: \(T, 4\) unit quaternions \(w, x, y, z\) or \(T, 3, "
     r"3\) rotations, got 'up'$"),
    (lambda q, R: [["a"] * 4] * 12, TypeError, P + r"'orientation': expected an array of real "
     r"numbers"),
])
def test_bad_orientation_sequences_name_the_argument(make, exc, match):
    robot = load_robot("pa10")
    points, q, _offset, _ = pose_path(robot, frames=12)
    with pytest.raises(exc, match=match):
        plan_trajectory(robot, points, CAL, orientation=make(q, quat.to_matrix(q)))


def test_orientation_sequences_need_3d_points_and_a_similarity(monkeypatch):
    from rpdhmm.robot import ik

    def no_ik(*args, **kwargs):
        raise AssertionError("IK was solved before the arguments were checked")

    monkeypatch.setattr(ik, "_ik_attempt", no_ik)
    robot = load_robot("pa10")
    points, q, _offset, _ = pose_path(robot, frames=12)
    with pytest.raises(ValueError, match=P + r"'orientation': expected a fixed orientation "
                       r"\('down', None or a 3x3 rotation\) with 2-D points \(an image-plane "
                       r"trajectory has no orientation in space; give \(T, 3\) points\), got one "
                       r"per waypoint with points of shape \(12, 2\)$"):
        plan_trajectory(robot, points[:, :2], orientation=q)
    with pytest.raises(ValueError, match=P + r"'tool_offset': expected None with a fixed "
                       r"orientation \(it places a per-waypoint orientation in the gripper\), "
                       r"got a rotation$"):
        plan_trajectory(robot, points, CAL, tool_offset=np.eye(3))
    with pytest.raises(ValueError, match=P + r"'tool_offset': expected a rotation matrix "
                       r"\(R\^T R = I within 1e-6, det \+1\), got "):
        plan_trajectory(robot, points, CAL, orientation=q, tool_offset=2 * np.eye(3))
    sheared = DATA_TO_BASE.copy()
    sheared[0, 1] += 0.0005
    with pytest.raises(ValueError, match=P + r"'calibration': expected a similarity transform "
                       r"\(scale times a rotation, R\^T R = I within 1e-6\) to map orientations, "
                       r"got \|R\^T R - I\|max = "):
        plan_trajectory(robot, points, Calibration(transform=sheared), orientation=q)
    mirrored = DATA_TO_BASE.copy()
    mirrored[:3, 0] *= -1.0
    with pytest.raises(ValueError, match=P + r"'calibration': expected a transform without a "
                       r"mirror \(det > 0\) to map orientations, got det -1e-09$"):
        plan_trajectory(robot, points, Calibration(transform=mirrored), orientation=q)
    # a fixed orientation needs no similarity: positions only are mapped
    monkeypatch.undo()
    plan_trajectory(robot, points[:2], Calibration(transform=sheared))


def test_solve_ik_trajectory_takes_orientations_in_the_base_frame():
    robot = load_robot("pa10")
    points, _q, _offset, expected = pose_path(robot, frames=20)
    base = CAL.to_robot(points)
    ik = solve_ik_trajectory(robot, base, expected)
    assert ik.all_converged
    np.testing.assert_allclose(quat.to_matrix(ik.target_orientations), expected, atol=1e-12)
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik_trajectory: argument "
                       r"'orientation': expected one orientation per waypoint \(20\), got 19 "):
        solve_ik_trajectory(robot, base, expected[:19])


def _joint_path(robot, seed: int, frames: int = 40):
    """A path every waypoint of which the arm reaches continuously: the tool poses
    (forward kinematics) of a smooth joint motion inside the limits."""
    rng = np.random.default_rng(seed)
    qa = robot.random_configuration(rng, margin=0.3)
    qb = np.clip(qa + rng.uniform(-0.8, 0.8, robot.nq), robot.lower + 0.05, robot.upper - 0.05)
    w = 0.5 - 0.5 * np.cos(np.linspace(0.0, np.pi, frames))
    poses = np.array([robot.tool_pose(qa + s * (qb - qa)) for s in w])
    return poses[:, :3, 3], poses[:, :3, :3]


def test_a_path_the_first_pass_loses_is_tracked_by_another_pass():
    """The warm start keeps the branch of waypoint 0's solution (found from the
    rest posture); on this pose path that branch runs into a joint limit where
    the path's own branch does not: the further passes find it."""
    robot = load_robot("pa10")
    points, rotations = _joint_path(robot, 22)
    first = solve_ik_trajectory(robot, points, rotations, path_restarts=0)
    assert not first.all_converged  # each pose is reachable, the first pass's branch is not
    assert IKStatus.OUT_OF_REACH not in first.status
    traj = solve_ik_trajectory(robot, points, rotations)
    assert traj.all_converged, traj.status
    assert np.all(traj.q >= robot.lower) and np.all(traj.q <= robot.upper)
    fk = np.array([robot.tool_pose(q) for q in traj.q])
    assert np.linalg.norm(fk[:, :3, 3] - points, axis=1).max() < 1e-6
    assert np.rad2deg(geodesic(fk[:, :3, :3], rotations)).max() < 1e-4
    # a continuous joint path (no jump between waypoints), and every pass counted
    assert np.abs(np.diff(traj.q, axis=0)).max() < 0.05
    assert np.all(traj.iterations >= first.iterations)
    # the same through plan_trajectory (identity calibration, metres)
    plan = plan_trajectory(robot, points, Calibration(transform=np.eye(4)),
                           orientation=quat.from_matrix(rotations))
    assert plan.all_converged
    # deterministic
    again = solve_ik_trajectory(robot, points, rotations)
    assert again.q.tobytes() == traj.q.tobytes()


def test_a_path_that_converges_is_solved_in_one_pass():
    robot = load_robot("pa10")
    points, q, offset, _ = pose_path(robot, frames=30)
    rotations = CAL.rotation() @ quat.to_matrix(q) @ offset
    targets = CAL.to_robot(points)
    one = solve_ik_trajectory(robot, targets, rotations, path_restarts=0)
    assert one.all_converged
    default = solve_ik_trajectory(robot, targets, rotations)
    for a, b in ((one.q, default.q), (one.iterations, default.iterations),
                 (one.position_error, default.position_error)):
        assert a.tobytes() == b.tobytes()
    with pytest.raises(ValueError, match=r"^rpdhmm\.robot\.solve_ik_trajectory: argument "
                       r"'path_restarts': expected an integer >= 0, got -1$"):
        solve_ik_trajectory(robot, targets, rotations, path_restarts=-1)
