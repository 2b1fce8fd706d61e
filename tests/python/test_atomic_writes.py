"""Every writer goes through a temporary file and a rename: when the write
fails (the disk is full at the flush, the rename fails) the previous file is
still whole and no temporary file is left. The bad-input suite's "writers"
category runs the same check for every writer, including the robot's."""

from __future__ import annotations

import errno
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import rpdhmm
from rpdhmm import _io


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
    """plotting.save (the report's figures, ``rpdhmm generate --plot`` and
    ``rpdhmm execute --plot``) wrote straight into the target."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    from rpdhmm import plotting

    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    path = tmp_path / "f.png"
    path.write_bytes(b"old")
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(28, "full")))
    with pytest.raises(OSError, match="full"):
        plotting.save(fig, path)
    monkeypatch.undo()
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    assert plotting.save(fig, path) == path
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    plotting.save(fig, tmp_path / "f.svg")
    assert b"<svg" in (tmp_path / "f.svg").read_bytes()[:400]


# --------------------------------------------------------------------------- what the target is


def _root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def test_a_replaced_file_keeps_its_owner_and_mode(hmms, tmp_path):
    """A 0600 file became 0644 (the temporary file's mode), and another
    user's file became root's."""
    for writer, (first, _second, name) in _writers(hmms).items():
        path = tmp_path / name
        first(path)
        os.chmod(path, 0o640)
        if _root():
            os.chown(path, 4321, 4322)
        first(path)
        st = os.stat(path)
        assert stat.S_IMODE(st.st_mode) == 0o640, writer
        if _root():
            assert (st.st_uid, st.st_gid) == (4321, 4322), writer


def test_a_new_file_gets_the_usual_mode(tmp_path):
    old = os.umask(0o022)
    try:
        rpdhmm.write_trajectory_csv(tmp_path / "t.csv", np.zeros((3, 2)))
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "t.csv").st_mode) == 0o644


def test_a_symlink_is_written_through(hmms, tmp_path):
    for writer, (first, second, name) in _writers(hmms).items():
        real = tmp_path / f"real-{name}" / name
        real.parent.mkdir()
        first(real)
        before = real.read_bytes()
        link = tmp_path / name
        link.symlink_to(real.relative_to(tmp_path))
        second(link)
        assert link.is_symlink() and os.readlink(link) == str(real.relative_to(tmp_path)), writer
        assert real.read_bytes() != before, writer
        assert sorted(p.name for p in real.parent.iterdir()) == [name], writer


def test_a_fifo_is_written_in_place(tmp_path):
    path = tmp_path / "t.csv"
    os.mkfifo(path)
    got = {}

    def read():
        with open(path, "rb") as fh:
            got["data"] = fh.read()
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    rpdhmm.write_trajectory_csv(path, np.arange(6.0).reshape(3, 2))
    reader.join(timeout=30)
    assert stat.S_ISFIFO(os.lstat(path).st_mode)
    assert got["data"] == b"x,y\n0.0,1.0\n2.0,3.0\n4.0,5.0\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


@pytest.mark.skipif(not _root(), reason="mknod of a character device needs root")
def test_a_device_node_is_written_in_place_never_replaced(hmms, tmp_path):
    """As root, `-o /dev/null` replaced the system's node with a regular file."""
    path = tmp_path / "null"
    os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    before = os.lstat(path)
    for writer, (first, _second, _name) in _writers(hmms).items():
        first(path)
        after = os.lstat(path)
        assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev, writer
        assert after.st_ino == before.st_ino, writer
    assert [p.name for p in tmp_path.iterdir()] == ["null"]


def test_a_directory_or_a_socket_is_refused_naming_the_path(hmms, tmp_path):
    """Model.save(dir) named the temporary file ('.dir.<hex>.tmp -> dir')."""
    model = _writers(hmms)["Model.save"][0]
    with pytest.raises(IsADirectoryError) as err:
        model(tmp_path)
    assert str(tmp_path) in str(err.value) and ".tmp" not in str(err.value)
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(tmp_path / "s"))
    sock.close()
    with pytest.raises(OSError, match="socket") as err:
        model(tmp_path / "s")
    assert err.value.filename == str(tmp_path / "s")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


@pytest.mark.skipif(_root(), reason="root may write any file")
def test_a_file_that_is_not_writable_is_refused(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("mine", encoding="utf-8")
    os.chmod(path, 0o444)
    with pytest.raises(PermissionError):
        rpdhmm.write_trajectory_csv(path, np.zeros((3, 2)))
    assert path.read_text(encoding="utf-8") == "mine"


@pytest.mark.parametrize("hook", ["fsync", "replace", "open"])
def test_errors_name_the_callers_file_not_the_temporary_one(hmms, tmp_path, monkeypatch, hook):
    """ENOSPC at the flush named no file; a failed rename or open named the
    hidden temporary file."""
    first, _second, name = _writers(hmms)["Model.save"]
    path = tmp_path / name
    real_open = os.open

    def failing(*args, **kwargs):
        if hook == "fsync":
            raise OSError(errno.ENOSPC, "No space left on device")
        if hook == "replace":
            raise OSError(errno.EXDEV, "Invalid cross-device link", args[0], args[1])
        if ".tmp" in str(args[0]):
            raise PermissionError(errno.EACCES, "Permission denied", args[0])
        return real_open(*args, **kwargs)

    monkeypatch.setattr(os, hook, failing)
    with pytest.raises(OSError) as err:
        first(path)
    assert err.value.filename == str(path)
    assert err.value.filename2 is None
    assert ".tmp" not in str(err.value)
    monkeypatch.undo()
    assert list(tmp_path.iterdir()) == []


def test_a_full_disk_is_reported_with_the_file_name(full_disk):
    path = full_disk / "t.csv"
    with pytest.raises(OSError) as err:
        rpdhmm.write_trajectory_csv(path, np.zeros((5000, 2)))
    assert err.value.errno == errno.ENOSPC
    assert err.value.filename == str(path)
    assert sorted(p.name for p in full_disk.iterdir()) == ["ballast"]


def test_a_full_disk_leaves_no_new_dataset_or_folder(full_disk):
    """simulate on a full disk left an empty folder behind."""
    demo = rpdhmm.Demonstration("raise", "cup", np.zeros((4000, 2)), rpdhmm.Scene({"b": [1, 2]}),
                                id="d1")
    with pytest.raises(OSError) as err:
        rpdhmm.save_dataset(full_disk / "new" / "deeper" / "ds", [demo])
    assert err.value.errno == errno.ENOSPC
    assert str(full_disk / "new" / "deeper" / "ds") in str(err.value.filename)
    assert ".tmp" not in str(err.value)
    assert sorted(p.name for p in full_disk.iterdir()) == ["ballast"]


# --------------------------------------------------------------------------- leftovers


def test_stale_temporary_files_are_removed_by_the_next_write(tmp_path):
    """Hidden .tmp files of a killed writer were never cleaned."""
    _io._forget_cleaned()
    old = tmp_path / ".m.json.0123456789ab.tmp"
    young = tmp_path / ".m.json.ba9876543210.tmp"
    other = tmp_path / ".notes.tmp"          # not our pattern
    folder = tmp_path / ".x.0123456789ab.tmp"  # a directory: save_dataset's business
    for p in (old, young, other):
        p.write_text("x", encoding="utf-8")
    folder.mkdir()
    long_ago = time.time() - _io.STALE_SECONDS - 60
    for p in (old, other, folder):
        os.utime(p, (long_ago, long_ago))
    rpdhmm.write_trajectory_csv(tmp_path / "t.csv", np.zeros((3, 2)))
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [young.name, other.name, folder.name, "t.csv"])


def test_stale_dataset_leftovers_are_removed_by_the_next_save(tmp_path):
    demo = rpdhmm.Demonstration("raise", "cup", np.zeros((6, 2)), rpdhmm.Scene({"b": [1, 2]}),
                                id="d1")
    rpdhmm.save_dataset(tmp_path / "ds", [demo])
    stale_tmp = tmp_path / ".ds.0123456789ab.tmp"
    young_tmp = tmp_path / ".ds.ba9876543210.tmp"
    old = tmp_path / ".ds.00000000000a.old"
    for p in (stale_tmp, young_tmp, old):
        (p / "trajectories").mkdir(parents=True)
    long_ago = time.time() - _io.STALE_SECONDS - 60
    for p in (stale_tmp, stale_tmp / "trajectories"):
        os.utime(p, (long_ago, long_ago))
    rpdhmm.save_dataset(tmp_path / "ds", [demo], overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [young_tmp.name, "ds"]


# --------------------------------------------------------------------------- killed while replacing

_KILLER = r"""
import os, shutil, signal, sys
import numpy as np
import rpdhmm
from rpdhmm import _io

target, kill_at, fallback = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "fallback"
if fallback:
    _io._renameat2 = False
steps = 0

def step():
    global steps
    steps += 1
    if steps == kill_at:
        os.kill(os.getpid(), signal.SIGKILL)

def around(fn):
    def wrapped(*args, **kwargs):
        step()
        out = fn(*args, **kwargs)
        step()
        return out
    return wrapped

os.rename = around(os.rename)
shutil.rmtree = around(shutil.rmtree)
if hasattr(_io, "exchange"):
    _io.exchange = around(_io.exchange)
scene = rpdhmm.Scene({"box": [1.0, 2.0]})
demos = [rpdhmm.Demonstration("raise", "cup", np.full((6, 2), float(i)), scene, id=f"new{i}")
         for i in range(3)]
rpdhmm.save_dataset(target, demos, overwrite=True)
print("saved", steps)
"""


@pytest.mark.parametrize("how", ["exchange", "fallback"])
def test_a_dataset_replacement_killed_at_any_step_loses_nothing(tmp_path, how):
    """save_dataset(overwrite=True) killed between its two renames left the
    dataset missing, with only hidden .old/.tmp copies."""
    scene = rpdhmm.Scene({"box": [1.0, 2.0]})
    old = [rpdhmm.Demonstration("raise", "cup", np.zeros((6, 2)), scene, id="old")]
    target = tmp_path / "ds"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(rpdhmm.__file__).parents[1]), env.get("PYTHONPATH", "")])
    killed = 0
    for kill_at in range(1, 40):
        rpdhmm.save_dataset(target, old, overwrite=True)
        proc = subprocess.run([sys.executable, "-c", _KILLER, str(target), str(kill_at), how],
                              capture_output=True, text=True, env=env, timeout=120, check=False)
        if proc.returncode == 0:
            assert proc.stdout.startswith("saved")
            break
        assert proc.returncode == -signal.SIGKILL, proc.stderr
        killed += 1
        ids = [d.id for d in rpdhmm.load_dataset(target)]  # old or new, whole
        assert ids in (["old"], ["new0", "new1", "new2"]), (kill_at, ids)
        # the next save cleans up what the killed one left (.tmp ones once stale)
        long_ago = time.time() - _io.STALE_SECONDS - 60
        for p in tmp_path.glob(".ds.*"):
            for q in (p, *p.glob("*")):
                os.utime(q, (long_ago, long_ago))
        rpdhmm.save_dataset(target, old, overwrite=True)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"], kill_at
    else:
        pytest.fail("the save never completed")
    assert killed >= 2
    assert [d.id for d in rpdhmm.load_dataset(target)] == ["new0", "new1", "new2"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_a_dataset_left_as_old_is_recovered_by_the_next_load(tmp_path):
    """What a kill between the fallback's two renames leaves: no dataset,
    the previous one under .ds.<hex>.old and the new one under .ds.<hex>.tmp."""
    scene = rpdhmm.Scene({"box": [1.0, 2.0]})
    rpdhmm.save_dataset(tmp_path / "ds", [rpdhmm.Demonstration(
        "raise", "cup", np.zeros((6, 2)), scene, id="old")])
    os.rename(tmp_path / "ds", tmp_path / ".ds.00112233aabb.old")
    assert [d.id for d in rpdhmm.load_dataset(tmp_path / "ds")] == ["old"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


def test_a_dataset_symlink_is_written_through(tmp_path):
    scene = rpdhmm.Scene({"box": [1.0, 2.0]})
    real = tmp_path / "real"
    rpdhmm.save_dataset(real, [rpdhmm.Demonstration("raise", "cup", np.zeros((6, 2)), scene,
                                                    id="a")])
    (tmp_path / "ds").symlink_to("real")
    rpdhmm.save_dataset(tmp_path / "ds", [rpdhmm.Demonstration(
        "raise", "cup", np.ones((6, 2)), scene, id="b")], overwrite=True)
    assert (tmp_path / "ds").is_symlink()
    assert [d.id for d in rpdhmm.load_dataset(real)] == ["b"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds", "real"]
