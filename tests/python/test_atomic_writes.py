"""Every writer goes through a temporary file and a rename: when the write
fails (the disk is full at the flush, the rename fails) the previous file is
still whole and no temporary file is left. The bad-input suite's "writers"
category runs the same check for every writer, including the robot's."""

from __future__ import annotations

import os

import numpy as np
import pytest

import rpdhmm


@pytest.fixture(scope="module")
def hmms():
    rng = np.random.default_rng(5)
    X = rpdhmm.features(np.cumsum(rng.normal(size=(40, 2)), 0))
    return (rpdhmm.LeftToRightHMM(3, n_iter=2).fit(X),
            rpdhmm.LeftToRightHMM(4, n_iter=2).fit(X))


def _writers(hmms):
    a, b = hmms
    ma = rpdhmm.Model([rpdhmm.VerbModel("v", "C3", a, rpdhmm.STANDARD_WINDOWS)])
    mb = rpdhmm.Model([rpdhmm.VerbModel("w", "C3", b, rpdhmm.STANDARD_WINDOWS)])
    traj = np.arange(12.0).reshape(6, 2)
    return {
        "Model.save": (ma.save, mb.save, "m.json"),
        "LeftToRightHMM.save": (a.save, b.save, "h.npz"),
        "save_scene": (lambda p: rpdhmm.save_scene(p, rpdhmm.Scene({"a": [1.0, 2.0]})),
                       lambda p: rpdhmm.save_scene(p, rpdhmm.Scene({"b": [3.0, 4.0]})), "s.json"),
        "write_trajectory_csv": (lambda p: rpdhmm.write_trajectory_csv(p, traj),
                                 lambda p: rpdhmm.write_trajectory_csv(p, traj * 2), "t.csv"),
    }


@pytest.mark.parametrize("hook", ["fsync", "replace"])
@pytest.mark.parametrize("writer", ["Model.save", "LeftToRightHMM.save", "save_scene",
                                    "write_trajectory_csv"])
def test_a_failed_write_keeps_the_old_file(hmms, tmp_path, monkeypatch, writer, hook):
    first, second, name = _writers(hmms)[writer]
    path = tmp_path / name
    first(path)
    before = path.read_bytes()

    def failing(*args):
        assert path.read_bytes() == before  # the new data is written elsewhere first
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, hook, failing)
    with pytest.raises(OSError, match="No space"):
        second(path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [name]
    second(path)
    assert path.read_bytes() != before


def test_robot_writers_are_atomic(tmp_path, monkeypatch):
    robot = pytest.importorskip("rpdhmm.robot")
    T, nq = 3, 7
    traj = robot.JointTrajectory(
        robot_name="pa10", joint_names=tuple(f"j{i}" for i in range(nq)),
        times=np.arange(T) / 30.0, q=np.zeros((T, nq)), targets=np.zeros((T, 3)),
        tool_positions=np.zeros((T, 3)), status=(robot.IKStatus.CONVERGED,) * T,
        position_error=np.zeros(T), orientation_error=np.zeros(T),
        iterations=np.ones(T, dtype=int), lower=-np.ones(nq), upper=np.ones(nq),
        velocity_limits=np.ones(nq), time_scale=1.0, peak_velocity_ratio=0.5)
    writers = {
        "cal.json": lambda p: robot.save_calibration(robot.default_calibration(), p),
        "q.csv": lambda p: robot.save_trajectory_csv(traj, p),
        "q.npz": lambda p: robot.save_trajectory_npz(traj, p),
    }
    for name, write in writers.items():
        path = tmp_path / name
        path.write_bytes(b"old")
        monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(28, "full")))
        with pytest.raises(OSError, match="full"):
            write(path)
        monkeypatch.undo()
        assert path.read_bytes() == b"old"
        write(path)
        assert path.read_bytes() != b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(writers)
    # the .npz writer keeps np.savez's naming rule: ".npz" is added when missing
    robot.save_trajectory_npz(traj, tmp_path / "plain")
    assert (tmp_path / "plain.npz").exists()
    assert robot.load_trajectory_npz(tmp_path / "plain.npz").time_scale == 1.0


def test_figures_are_written_atomically(tmp_path, monkeypatch):
    """figures.save (the report's figures, ``rpdhmm generate --plot`` and
    ``rpdhmm execute --plot``) wrote straight into the target."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from rpdhmm import figures

    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    path = tmp_path / "f.png"
    path.write_bytes(b"old")
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(28, "full")))
    with pytest.raises(OSError, match="full"):
        figures.save(fig, path)
    monkeypatch.undo()
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    assert figures.save(fig, path) == path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    figures.save(fig, tmp_path / "f.svg")
    assert b"<svg" in (tmp_path / "f.svg").read_bytes()[:400]
