"""Tests for the clfd RoboTasks tasks as 3-D scenes, the 3-D peers and the
pose leave-one-out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdhmm.data import Demonstration, GroundTruth, Scene
from rpdhmm.evaluation import generation_error
from rpdhmm.experiments.baselines import (
    CartesianDMPMethod,
    DMPMethod,
    MeanMethod,
    Pose,
    TPGMMMethod,
)
from rpdhmm.experiments.external import frame_spread
from rpdhmm.experiments.harness import (
    RpdhmmMethod,
    baseline_table,
    pose_leave_one_out,
    pose_table,
)
from rpdhmm.experiments.robottasks import (
    DATA_FOLDER,
    EASY_CLEARANCE,
    NATURAL_FRAME,
    NEAR_PATH_GAP,
    NEAR_RADIUS,
    SCALE,
    SHIFT_RANGE,
    STRIDE,
    TARGET,
    TASKS,
    TRAJECTOR,
    YAW_RANGE,
    RoboTaskSet,
    load_robottask,
    make_robottask,
    orientation_error,
    read_robottask,
    resample_orientations,
)
from rpdhmm.orientation import angle_between, exp_map, multiply, to_matrix


def _distractors(demo):
    return {k: v for k, v in demo.static_objects.items() if k != TARGET}


def _path_distance(q, traj):
    return float(np.min(np.linalg.norm(traj - q, axis=1)))


def _synthetic(n=5, samples=200, seed=4):
    """Recorded-like data in cm: one lift-and-carry motion with a turn of the
    wrist, every demonstration a slightly different start, the same end."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, samples)[:, None]
    end = np.array([40.0, -40.0, 30.0])
    pos, quat = [], []
    for _ in range(n):
        start = np.array([45.0, 10.0, 20.0]) + rng.normal(scale=1.0, size=3)
        smooth = s * s * (3 - 2 * s)
        lift = 15.0 * np.sin(np.pi * s) * np.array([0.0, 0.0, 1.0])
        pos.append(start + smooth * (end - start) + lift)
        angle = (0.3 + 1.2 * smooth[:, 0]) + 0.05 * rng.normal()
        quat.append(exp_map(angle[:, None] * np.array([1.0, 0.0, 0.0])))
    return np.array(pos), np.array(quat)


@pytest.fixture(scope="module")
def synthetic_sets():
    pos, quat = _synthetic()
    return pos, quat, {p: make_robottask("pouring", pos, quat, placement=p, seed=2)
                       for p in ("easy", "hard")}


# ------------------------------------------------------------------ without the shared data


def test_make_robottask_subsamples_scales_to_mm_and_keeps_both_ends(synthetic_sets):
    pos, quat, sets = synthetic_sets
    es = sets["easy"]
    keep = list(range(0, 200, STRIDE)) + [199]
    assert isinstance(es, RoboTaskSet) and len(es) == 5 and es.placement == "easy"
    for k, d in enumerate(es.demonstrations):
        assert isinstance(d, Demonstration) and d.m == 3 and d.T == len(keep) == 24
        assert d.id == f"pouring-{k + 1:02d}" and d.trajector == TRAJECTOR
        rec = SCALE * pos[k, keep]
        # a rigid motion of the recorded positions (in mm): all distances kept
        np.testing.assert_allclose(
            np.linalg.norm(d.trajectory[:, None] - d.trajectory[None], axis=-1),
            np.linalg.norm(rec[:, None] - rec[None], axis=-1), atol=1e-9)
        # turned about the vertical through the end, then shifted horizontally
        yaw, shift = es.yaws[k], np.array(es.shifts[k])
        assert abs(yaw) <= math.radians(YAW_RANGE) and np.all(np.abs(shift) <= SHIFT_RANGE)
        assert shift[2] == 0.0
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        np.testing.assert_allclose(d.trajectory, (rec - rec[-1]) @ R.T + rec[-1] + shift,
                                   atol=1e-9)
        # the orientations are turned with the positions
        q = es.orientations[d.id]
        assert q.shape == (d.T, 4)
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(to_matrix(q), R @ to_matrix(quat[k, keep]), atol=1e-12)
        # the landmark is the end position, the trajector object the start
        np.testing.assert_array_equal(d.scene[TARGET], d.trajectory[-1])
        np.testing.assert_array_equal(d.scene[TRAJECTOR], d.trajectory[0])
        assert es.truth[d.id] == GroundTruth(NATURAL_FRAME["pouring"], TARGET)
    every = np.vstack([d.trajectory for d in es.demonstrations])
    np.testing.assert_allclose(es.demonstrations[0].center,
                               (every.min(axis=0) + every.max(axis=0)) / 2)
    assert es.references() == [TARGET] * 5


def test_distractors_keep_off_the_path_and_hard_adds_one_near_the_target(synthetic_sets):
    _, _, sets = synthetic_sets
    lo, hi = NEAR_RADIUS
    for de, dh in zip(sets["easy"].demonstrations, sets["hard"].demonstrations):
        np.testing.assert_array_equal(de.trajectory, dh.trajectory)
        target = de.scene[TARGET]
        easy = _distractors(de)
        assert 2 <= len(easy) <= 3
        for q in easy.values():
            assert q.shape == (3,)
            assert _path_distance(q, de.trajectory) >= EASY_CLEARANCE - 1e-9
            assert np.linalg.norm(q - target) >= EASY_CLEARANCE - 1e-9
        hard = _distractors(dh)
        extra = set(hard) - set(easy)
        assert len(extra) == 1
        for k in easy:
            np.testing.assert_array_equal(hard[k], easy[k])
        near = hard[extra.pop()]
        assert lo - 1e-9 <= np.linalg.norm(near - target) <= hi + 1e-9
        assert _path_distance(near, dh.trajectory) >= NEAR_PATH_GAP - 1e-9


def test_make_robottask_is_deterministic_per_seed_and_checks_its_arguments(synthetic_sets):
    pos, quat, sets = synthetic_sets
    again = make_robottask("pouring", pos, quat, placement="easy", seed=2)
    assert list(again.demonstrations) == list(sets["easy"].demonstrations)
    other = make_robottask("pouring", pos, quat, placement="easy", seed=3)
    assert all(not np.array_equal(a.trajectory, b.trajectory)
               for a, b in zip(again.demonstrations, other.demonstrations))
    # another task of the same data is placed differently
    task = make_robottask("openbox", pos, quat, placement="easy", seed=2)
    assert task.yaws != again.yaws
    with pytest.raises(ValueError, match=r"make_robottask: argument 'name'"):
        make_robottask("juggling", pos, quat)
    with pytest.raises(ValueError, match="'placement'"):
        make_robottask("pouring", pos, quat, placement="medium")
    with pytest.raises(ValueError, match="'seed'"):
        make_robottask("pouring", pos, quat, seed=-1)
    with pytest.raises(ValueError, match=r"'positions': expected an \(N >= 1"):
        make_robottask("pouring", pos[..., :2], quat)
    with pytest.raises(ValueError, match=r"'quaternions': expected shape \(5, 200, 4\)"):
        make_robottask("pouring", pos, quat[:, :100])


def test_read_robottask_names_the_task_and_the_folder(tmp_path):
    with pytest.raises(ValueError, match="'name'"):
        read_robottask("juggling", tmp_path)
    with pytest.raises(FileNotFoundError):
        read_robottask("pouring", tmp_path)
    (tmp_path / DATA_FOLDER).mkdir()
    np.save(tmp_path / DATA_FOLDER / "pouring.npy", np.zeros((2, 10, 6)))
    with pytest.raises(ValueError, match=r"pouring.npy: expected an array \(demos, samples, 7\)"):
        read_robottask("pouring", tmp_path)


def test_resample_orientations_slerps_and_stays_unit():
    a = np.array([1.0, 0.0, 0.0, 0.0])
    b = exp_map(np.array([0.0, 0.0, 1.2]))
    out = resample_orientations(np.array([a, -b]), 5)  # -b: the same rotation as b
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.degrees(angle_between(out, a)),
                               np.degrees([0.0, 0.3, 0.6, 0.9, 1.2]), atol=1e-9)
    q = exp_map(np.random.default_rng(0).normal(size=(7, 3)))
    np.testing.assert_allclose(resample_orientations(q, 7), q, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="'n_frames'"):
        resample_orientations(q, 0)


def test_orientation_error_is_the_mean_geodesic_angle_in_degrees():
    q = exp_map(np.linspace(0.0, 1.0, 30)[:, None] * np.array([0.0, 1.0, 0.0]))
    turn = exp_map(np.array([math.radians(10.0), 0.0, 0.0]))
    assert orientation_error(q, q) == pytest.approx(0.0, abs=1e-9)
    assert orientation_error(q, multiply(q, turn)) == pytest.approx(10.0)
    # another length is resampled on normalised time first
    assert orientation_error(q, multiply(resample_orientations(q, 11), turn)) == \
        pytest.approx(10.0, abs=0.05)


# --------------------------------------------------------------------------- peers in 3-D


def _copies(n=4):
    """One pose path in n placements (turned about the vertical through its
    end and shifted), plus 0.5 mm of noise: in the C2 frame at the end they
    are nearly the same."""
    pos, quat = _synthetic(1, 120)
    p0, q0 = 10.0 * pos[0], quat[0]
    rng = np.random.default_rng(8)
    demos, quats = [], []
    for k in range(n):
        yaw = -1.0 + 0.6 * k
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        shift = np.array([30.0 * k, -20.0 * k, 0.0])
        p = (p0 - p0[-1]) @ R.T + p0[-1] + shift + rng.normal(scale=0.5, size=p0.shape)
        q = multiply(np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]), q0)
        scene = Scene({TARGET: p[-1].tolist(), "obj1": (p[-1] + [0, 0, 300.0]).tolist(),
                       TRAJECTOR: p[0].tolist()}, [400.0, -100.0, 300.0])
        demos.append(Demonstration("pouring", TRAJECTOR, p, scene, id=f"copy-{k}"))
        quats.append(q)
    return demos, quats


@pytest.mark.parametrize("method", [MeanMethod, DMPMethod, CartesianDMPMethod, TPGMMMethod])
def test_given_frame_peers_reproduce_a_placed_copy_in_3d(method):
    demos, quats = _copies()
    train, held = demos[:-1], demos[-1]
    model = method().fit(train, [TARGET] * len(train))
    if hasattr(model, "fit_orientations"):
        model.fit_orientations(quats[:-1])
    out = model.generate(held.scene, TRAJECTOR, TARGET, held.T)
    assert out.shape == (held.T, 3) and np.all(np.isfinite(out))
    path = np.linalg.norm(np.diff(held.trajectory, axis=0), axis=1).sum()
    bound = {MeanMethod: 0.005, DMPMethod: 0.01, CartesianDMPMethod: 0.01, TPGMMMethod: 0.03}
    assert generation_error(held.trajectory, out) < bound[method] * path
    # the reference frame follows the yaw: a copy turned elsewhere is not reproduced
    far = Scene({TARGET: held.scene[TARGET], "obj1": held.scene["obj1"],
                 TRAJECTOR: held.scene[TARGET] + (held.scene[TRAJECTOR] - held.scene[TARGET])
                 * [-1, -1, 1]}, held.center)
    moved = model.generate(far, TRAJECTOR, TARGET, held.T)
    assert generation_error(held.trajectory, moved) > 0.3 * path


def test_cartesian_dmp_generates_a_unit_orientation_from_the_given_start():
    demos, quats = _copies()
    model = CartesianDMPMethod().fit(demos[:-1], [TARGET] * 3)
    with pytest.raises(ValueError, match=r"CartesianDMPMethod.generate_pose: argument 'self'"):
        model.generate_pose(demos[-1].scene, TRAJECTOR, TARGET, 50)
    model.fit_orientations(quats[:-1])
    pose = model.generate_pose(demos[-1].scene, TRAJECTOR, TARGET, 50, quats[-1][0])
    assert isinstance(pose, Pose) and pose.orientation.shape == (50, 4)
    np.testing.assert_allclose(np.linalg.norm(pose.orientation, axis=1), 1.0, atol=1e-9)
    assert np.degrees(angle_between(pose.orientation[0], quats[-1][0])) < 0.5
    assert orientation_error(quats[-1], pose.orientation) < 1.0
    # the same start orientation turned by 20 degrees: the path starts there
    turned = multiply(quats[-1][0], exp_map(np.array([0.0, math.radians(20.0), 0.0])))
    pose2 = model.generate_pose(demos[-1].scene, TRAJECTOR, TARGET, 50, turned)
    assert np.degrees(angle_between(pose2.orientation[0], turned)) < 0.5
    flat = [Demonstration("v", "h", d.trajectory[:, :2],
                          Scene({"t": d.trajectory[-1, :2], "h": d.trajectory[0, :2]}))
            for d in demos]
    with pytest.raises(ValueError, match=r"CartesianDMPMethod.fit: argument 'demos': expected "
                                         r"m = 3"):
        CartesianDMPMethod().fit(flat, ["t"] * 4)
    with pytest.raises(ValueError, match="'orientations'"):
        model.fit_orientations(quats[:2])


# --------------------------------------------------------------------------- pose leave-one-out


class _Fixed:
    """A given-frame test double: the mean, plus a fixed orientation."""

    name = "fixed"
    estimates_references = False

    def __init__(self, with_orientation):
        self.with_orientation = with_orientation

    def fit(self, demos, references):
        self._inner = MeanMethod().fit(demos, references)
        return self

    def generate(self, scene, trajector, reference, n_frames):
        traj = self._inner.generate(scene, trajector, reference, n_frames)
        if not self.with_orientation:
            return traj
        return Pose(traj, np.tile([1.0, 0.0, 0.0, 0.0], (n_frames, 1)))


def test_pose_leave_one_out_uses_a_generated_orientation_when_there_is_one(synthetic_sets):
    _, _, sets = synthetic_sets
    es = sets["easy"]
    plain = pose_leave_one_out(es, lambda: _Fixed(False))
    assert plain.orientation_errors is None and plain.orientation is None
    assert plain.reference_accuracy is None and plain.ids == tuple(d.id for d in es.demonstrations)
    mean = pose_leave_one_out(es, MeanMethod)
    np.testing.assert_array_equal(plain.position_errors, mean.position_errors)
    oriented = pose_leave_one_out(es, lambda: _Fixed(True))
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    expect = [np.degrees(np.mean(angle_between(es.orientations[d.id], identity)))
              for d in es.demonstrations]
    np.testing.assert_allclose(oriented.orientation_errors, expect)
    assert oriented.orientation == pytest.approx(np.mean(expect))
    with pytest.raises(TypeError, match="pose_leave_one_out: argument 'task'"):
        pose_leave_one_out(list(es.demonstrations), MeanMethod)


def test_rpdhmm_method_passes_on_the_orientation_of_a_pose_verb(synthetic_sets):
    class Result:
        def __init__(self, traj, orientation=None):
            self.trajectory = traj
            self.orientation = orientation

    class Model:
        type = "C2"
        verb = "task"

        def __init__(self, orientation):
            self.orientation = orientation
            self.has_orientation = orientation is not None
            self.given = "not called"

        def generate(self, scene, trajector, reference, orientation=None, **kwargs):
            self.given = orientation
            return Result(np.zeros((5, 3)), self.orientation)

    _, _, sets = synthetic_sets
    scene = sets["easy"].demonstrations[0].scene
    start = np.array([0.0, 0.0, 1.0, 0.0])
    method = RpdhmmMethod()
    method._model = Model(None)
    # a position verb gets no start orientation and gives none
    assert method.generate_pose(scene, TRAJECTOR, TARGET, 5, start).orientation is None
    assert method._model.given is None
    q = np.tile([0.0, 1.0, 0.0, 0.0], (5, 1))
    method._model = Model(q)
    np.testing.assert_array_equal(
        method.generate_pose(scene, TRAJECTOR, TARGET, 5, start).orientation, q)
    np.testing.assert_array_equal(method._model.given, start)  # a pose verb starts from it
    np.testing.assert_array_equal(method.generate(scene, TRAJECTOR, TARGET, 5), np.zeros((5, 3)))


def test_rpdhmm_finds_the_end_landmark_on_a_synthetic_task(synthetic_sets):
    _, _, sets = synthetic_sets
    # the defaults, start frame included: the synthetic motion never leaves a
    # plane in the start frame, an axis of zero spread the start frame floors
    res = pose_leave_one_out(sets["hard"], RpdhmmMethod)
    # the demonstrations carry orientations: a pose verb, its orientation generated
    assert res.reference_accuracy == 1.0 and 0.0 < res.orientation < 20.0
    assert np.all(np.isfinite(res.position_errors))


# --------------------------------------------------------------------------- the shared data


@pytest.fixture(scope="module")
def data_dir(shared_data_dir):
    if not (shared_data_dir / DATA_FOLDER).is_dir():
        pytest.skip(f"{shared_data_dir / DATA_FOLDER} is absent")
    return shared_data_dir


@pytest.fixture(scope="module")
def tasks(data_dir):
    return {(t, p): load_robottask(t, data_dir, placement=p, seed=0)
            for t in TASKS for p in ("easy", "hard")}


@pytest.mark.shared_data
def test_the_tasks_load_as_3d_scenes_in_mm_ending_on_the_landmark(data_dir, tasks):
    for (name, placement), es in tasks.items():
        pos, quat = read_robottask(name, data_dir)
        assert pos.shape == (9, 1000, 3) and quat.shape == (9, 1000, 4)
        assert len(es) == 9
        for k, d in enumerate(es.demonstrations):
            assert d.m == 3 and d.T == 112
            np.testing.assert_array_equal(d.scene[TARGET], d.trajectory[-1])
            # mm: the path is ten times the recorded one (cm), sampled every 9th sample
            rec = pos[k, ::STRIDE]
            np.testing.assert_allclose(np.linalg.norm(np.diff(d.trajectory, axis=0), axis=1),
                                       10.0 * np.linalg.norm(np.diff(rec, axis=0), axis=1))
            assert 500.0 < np.linalg.norm(np.diff(d.trajectory, axis=0), axis=1).sum() < 1100.0
            np.testing.assert_allclose(np.linalg.norm(es.orientations[d.id], axis=1), 1.0,
                                       atol=1e-9)
            n = len(_distractors(d))
            assert (2 <= n <= 3) if placement == "easy" else (3 <= n <= 4)
            for q in _distractors(d).values():
                assert _path_distance(q, d.trajectory) >= NEAR_PATH_GAP - 1e-9
    again = load_robottask("openbox", data_dir, placement="hard", seed=0)
    assert list(again.demonstrations) == list(tasks[("openbox", "hard")].demonstrations)


@pytest.mark.shared_data
def test_natural_frame_is_the_one_the_tasks_spread_least_in(tasks):
    for name in TASKS:
        es = tasks[(name, "easy")]
        spread = {t: frame_spread(list(es.demonstrations), es.references(), t)
                  for t in ("C1", "C2")}
        assert min(spread, key=spread.get) == NATURAL_FRAME[name], (name, spread)


@pytest.mark.shared_data
@pytest.mark.parametrize("name", TASKS)
def test_one_fold_finds_the_end_pose_landmark_and_the_peer_generates_orientation(tasks, name):
    from rpdhmm.experiments.harness import _pose_fold

    es = tasks[(name, "easy")]
    demos, truth, quats = list(es.demonstrations), dict(es.truth), dict(es.orientations)
    (fold,) = _pose_fold([RpdhmmMethod, CartesianDMPMethod], [(demos, truth, quats)], 0)
    (d, theta, chosen, hits, method), (d_peer, theta_peer, chosen_peer, _, _) = fold
    assert method == "rpdhmm" and 0.0 < theta < 20.0
    assert len(chosen) == 8 and hits / len(chosen) >= 0.95, chosen
    assert 0.0 < d < 100.0
    assert chosen_peer is None and 0.0 < d_peer < 100.0 and 0.0 < theta_peer < 20.0


@pytest.mark.shared_data
def test_pose_table_prints_the_task_rows(data_dir):
    text = pose_table(data_dir, peers={"mean": MeanMethod, "CartesianDMP": CartesianDMPMethod},
                      estimators={"rpdhmm": RpdhmmMethod}, tasks=("pouring",))
    lines = text.splitlines()
    assert lines[0] == ("| task | L | mean D | CartesianDMP D | CartesianDMP θ | rpdhmm D (easy / "
                        "hard) | rpdhmm θ (easy / hard) | rpdhmm true ref. (easy / hard) | "
                        "rpdhmm D vs best peer | rpdhmm θ vs best peer |")
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells[:2] == ["pouring", "9"]
    assert float(cells[2]) > 0 and float(cells[3]) > 0 and 0 < float(cells[4]) < 20
    assert cells[7] == "100.0 % / 100.0 %"
    def percent(cell):
        assert cell.endswith(" %") and cell[0] in "+-"
        return float(cell[:-2])

    # the table's ratios are of the unrounded errors: recomputed from the
    # printed (2-decimal) cells they agree to the printed 0.1 % and rounding
    ours, best = float(cells[5].split(" / ")[0]), min(float(cells[2]), float(cells[3]))
    assert abs(percent(cells[8]) - 100 * (ours - best) / best) <= 0.05 + 100 * 0.01 / best
    theta = float(cells[6].split(" / ")[0])
    peer = float(cells[4])
    assert 0 < theta < 20
    assert abs(percent(cells[9]) - 100 * (theta - peer) / peer) <= 0.05 + 100 * 0.01 / peer
    assert f"- Mean over the 1 rows: rpdhmm {ours:.2f} mm, the best peer of each row " in text
    # through baseline_table: the 3-D rows alone when nothing 2-D is asked for
    text = baseline_table(data_dir, peers={"mean": MeanMethod}, estimators={},
                          names=("robottasks",), include_demonstrator=False,
                          pose_peers={"mean": MeanMethod})
    assert text.startswith("| task | L | mean D |\n")
    assert [ln.split(" | ")[0] for ln in text.splitlines()[2:6]] == [f"| {t}" for t in TASKS]


def test_the_baselines_command_offers_the_tasks_and_refuses_them_for_references(tmp_path, capsys):
    from rpdhmm.experiments.__main__ import build_parser, main

    parser, _ = build_parser()
    args = parser.parse_args(["baselines", "--sets", "robottasks", "tp_hmm_reg"])
    assert args.sets == ["robottasks", "tp_hmm_reg"]
    assert "robottasks" in parser.parse_args(["baselines"]).sets
    with pytest.raises(SystemExit) as info:
        main(["baselines", "--data", str(tmp_path), "--sets", "robottasks", "--references"])
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert "--references: expected a 2-D external data set in --sets, got robottasks" in err


def test_cartesian_dmp_missing_dependency_names_the_peer(monkeypatch):
    import sys

    from rpdhmm.experiments.baselines import MissingDependencyError

    monkeypatch.setitem(sys.modules, "movement_primitives.dmp", None)
    with pytest.raises(MissingDependencyError, match=r"^CartesianDMPMethod needs "
                                                     r"movement_primitives"):
        CartesianDMPMethod()
