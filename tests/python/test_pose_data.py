"""Demonstrations with orientations: the field, the pose CSV
(``x,y,z,qw,qx,qy,qz``) and datasets that carry them."""

from __future__ import annotations

import numpy as np
import pytest

import rpdhmm
from rpdhmm import orientation as ori
from rpdhmm.data import DataError, DataTypeError


def _pose_demo(T: int = 12, demo_id: str = "pour-1", seed: int = 0) -> rpdhmm.Demonstration:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(size=(T, 3)), axis=0)
    q = ori.exp_map(np.outer(np.linspace(0.0, 1.0, T), [0.0, 1.0, 0.0]))  # a tilt about y
    scene = rpdhmm.Scene({"cup": x[0], "bowl": [5.0, 1.0, 0.0]}, [0.0, 0.0, 0.0])
    return rpdhmm.Demonstration("pour", "cup", x, scene, id=demo_id, orientation=q)


def test_a_demonstration_keeps_its_orientation_renormalised_and_read_only():
    d = _pose_demo()
    assert d.orientation.shape == (12, 4)
    np.testing.assert_allclose(np.linalg.norm(d.orientation, axis=1), 1.0, atol=1e-15)
    with pytest.raises(ValueError):
        d.orientation[0, 0] = 2.0
    nudged = d.orientation * (1 + 5e-7)
    again = rpdhmm.Demonstration("pour", "cup", d.trajectory, d.scene, orientation=nudged)
    np.testing.assert_allclose(again.orientation, d.orientation, atol=1e-15)
    assert rpdhmm.Demonstration("pour", "cup", d.trajectory, d.scene).orientation is None


@pytest.mark.parametrize("edit, exc, message", [
    (lambda q: q[:-1], DataError, r"got an array of shape \(11, 4\)"),
    (lambda q: q[:, :3], DataError, r"got an array of shape \(12, 3\)"),
    (lambda q: q * 1.01, DataError, r"got \|q\| = 1.01 at frame 0"),
    (lambda q: np.where(np.arange(12)[:, None] == 3, np.nan, q), DataError,
     r"got nan at frame 3, component 0"),
    (lambda q: "1 0 0 0", DataTypeError, r"got '1 0 0 0'"),
    (lambda q: q.astype(bool), DataTypeError, r"got an array of dtype bool"),
])
def test_bad_orientations_are_refused(edit, exc, message):
    d = _pose_demo()
    with pytest.raises(exc, match=r"Demonstration 'x': field 'orientation': expected a 12 x 4 "
                       r"array of unit quaternions \(qw, qx, qy, qz\), one per frame of the "
                       r"trajectory, " + message):
        rpdhmm.Demonstration("pour", "cup", d.trajectory, d.scene, id="x",
                             orientation=edit(np.array(d.orientation)))


def test_a_2d_demonstration_cannot_carry_an_orientation():
    scene = rpdhmm.Scene({"cup": [1.0, 2.0]})
    with pytest.raises(DataError, match=r"field 'orientation': expected no orientation for a 2-D "
                       r"trajectory \(orientations need m = 3\)"):
        rpdhmm.Demonstration("raise", "cup", [[1.0, 2.0], [1.0, 3.0]], scene,
                             orientation=[[1.0, 0, 0, 0]] * 2)


def test_the_pose_csv_round_trips_exactly(tmp_path):
    d = _pose_demo()
    path = tmp_path / "pose.csv"
    rpdhmm.write_trajectory_csv(path, d.trajectory, d.orientation)
    assert path.read_text().splitlines()[0] == "x,y,z,qw,qx,qy,qz"
    x, q = rpdhmm.read_pose_csv(path)
    np.testing.assert_array_equal(x, d.trajectory)
    np.testing.assert_array_equal(q, d.orientation)
    # the positions alone, as every reader of trajectories takes them
    np.testing.assert_array_equal(rpdhmm.read_trajectory_csv(path, m=3), d.trajectory)
    # a file without orientations has none
    rpdhmm.write_trajectory_csv(tmp_path / "plain.csv", d.trajectory)
    assert rpdhmm.read_pose_csv(tmp_path / "plain.csv")[1] is None


def test_normalising_is_idempotent_so_files_keep_the_bits(tmp_path):
    rng = np.random.default_rng(5)
    raw = rng.normal(size=(500, 4))
    d = _pose_demo(T=500)
    once = rpdhmm.Demonstration("pour", "cup", d.trajectory, d.scene, orientation=raw
                                / np.linalg.norm(raw, axis=1, keepdims=True)).orientation
    twice = rpdhmm.Demonstration("pour", "cup", d.trajectory, d.scene, orientation=once)
    np.testing.assert_array_equal(twice.orientation, once)
    rpdhmm.write_trajectory_csv(tmp_path / "p.csv", d.trajectory, once)
    np.testing.assert_array_equal(rpdhmm.read_pose_csv(tmp_path / "p.csv")[1], once)


def test_a_dataset_keeps_the_orientations(tmp_path):
    demos = [_pose_demo(demo_id=f"pour-{i}", seed=i) for i in range(3)]
    rpdhmm.save_dataset(tmp_path / "set", demos)
    back = rpdhmm.load_dataset(tmp_path / "set")
    assert back == demos
    assert all(b.orientation is not None for b in back)
    plain = [rpdhmm.Demonstration(d.verb, d.trajector, d.trajectory, d.scene, id=d.id)
             for d in demos]
    assert plain != demos  # equality sees the orientation


@pytest.mark.parametrize("text, message", [
    ("x,y,z,qw,qx,qy\n0,0,0,1,0,0\n", r"expected the header 'x,y', 'x,y,z' or "
                                       r"'x,y,z,qw,qx,qy,qz', got 'x,y,z,qw,qx,qy'"),
    ("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0\n", r"line 2: expected 7 comma-separated decimal numbers"),
    ("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,0,2,0,0,0\n",
     r"line 3: expected a unit quaternion qw,qx,qy,qz \(\|q\| within 1e-06 of 1\), got \|q\| = 2"),
])
def test_bad_pose_files_name_the_line(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataError, match=message):
        rpdhmm.read_pose_csv(path)


def test_a_pose_file_for_a_2d_scene_is_refused(tmp_path):
    path = tmp_path / "pose.csv"
    d = _pose_demo()
    rpdhmm.write_trajectory_csv(path, d.trajectory, d.orientation)
    with pytest.raises(DataError, match=r"expected the header 'x,y' \(the scene has m = 2\)"):
        rpdhmm.read_trajectory_csv(path, m=2)
