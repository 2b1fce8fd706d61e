"""Timing that follows the scene: LearnerConfig(scene_timing=True),
VerbModel.timing, generate(timing=), durations_in, num_frames_in."""

import dataclasses
import json
import types

import numpy as np
import pytest

import rpdhmm
from rpdhmm.learner import LearnerConfig, _distance_slopes, _t_quantile
from rpdhmm.model import MODEL_VERSION


def _reach(start, goal, rng, hold=8, speed=4.0):
    """A reach that waits ``hold`` frames, moves at ``speed`` px per frame
    (so its duration grows with the distance) and waits again."""
    dist = np.linalg.norm(goal - start)
    n = max(4, round(dist / speed))
    s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n))
    path = start + s[:, None] * (goal - start)
    x = np.vstack([np.repeat(start[None], hold, 0), path, np.repeat(goal[None], hold, 0)])
    return x + rng.normal(0, 0.3, x.shape)


@pytest.fixture(scope="module")
def move_closer():
    """A C1 verb whose moving part lasts longer for longer reaches: 8
    demonstrations from 60 to 200 px, and a request 150 px away."""
    rng = np.random.default_rng(3)
    demos = []
    for k, dist in enumerate(np.linspace(60, 200, 8)):
        lm = np.array([160.0, 120.0])
        ang = rng.uniform(0, 2 * np.pi)
        start = lm + dist * np.array([np.cos(ang), np.sin(ang)])
        other = lm + 80 * np.array([np.cos(ang + 2), np.sin(ang + 2)])
        x = _reach(start, lm, rng)
        scene = rpdhmm.Scene({"obj": x[0].tolist(), "lm": lm.tolist(),
                              "other": other.tolist()}, [160.0, 120.0])
        demos.append(rpdhmm.Demonstration("reach", "obj", x, scene, id=f"reach-{k}"))
    cfg = LearnerConfig(types=("C1",), state_counts=(6,))
    timed, _ = rpdhmm.learn(demos, config=dataclasses.replace(cfg, scene_timing=True),
                            executor="serial")
    plain, _ = rpdhmm.learn(demos, config=cfg, executor="serial")
    req = types.SimpleNamespace(scene=rpdhmm.Scene({"obj": [310.0, 120.0], "lm": [160.0, 120.0],
                                                   "other": [160.0, 40.0]}, [160.0, 120.0]),
                                trajector="obj", reference="lm")
    return timed["reach"], plain["reach"], req


def test_t_quantile_matches_scipy():
    st = pytest.importorskip("scipy.stats")
    for dof in (1, 2, 3, 4, 7, 22):
        for n_lines in (1, 6, 10, 14, 18, 19):  # N + 1 lines for N states
            p = 1 - 0.05 / (2 * n_lines)
            tol = 1e-9 if dof <= 4 else 1e-2
            assert _t_quantile(p, dof) == pytest.approx(st.t.ppf(p, dof), rel=tol), (dof, p)


def test_scene_timing_is_checked():
    for bad in ("no", 1, None):
        with pytest.raises(TypeError, match=r"scene_timing.*True or False"):
            LearnerConfig(scene_timing=bad)
    with pytest.raises(ValueError, match="end_point_weight"):
        LearnerConfig(end_point_weight=np.array([1.0, 2.0]))


def test_timing_is_learned_only_when_asked_and_the_model_is_the_same_otherwise(move_closer):
    timed, plain, req = move_closer
    assert plain.timing is None and LearnerConfig().scene_timing is False
    slopes, s_bar = timed.timing
    assert slopes.shape == (timed.n_states,) and np.any(slopes != 0) and s_bar > 0
    np.testing.assert_array_equal(timed.hmm.means_, plain.hmm.means_)
    # timing="average" is the model without timing, bit for bit
    a = timed.generate(req.scene, req.trajector, req.reference, timing="average")
    b = plain.generate(req.scene, req.trajector, req.reference)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)


def test_durations_follow_the_distance_as_learned(move_closer):
    timed, _, req = move_closer
    slopes, s_bar = timed.timing
    x = np.asarray(req.scene.objects[req.trajector], dtype=float)
    lm = np.asarray(req.scene.objects[req.reference], dtype=float)
    for scale in (0.5, 1.0, 1.5):
        start = lm + (x - lm) / np.linalg.norm(x - lm) * s_bar * scale
        scene = rpdhmm.Scene({**req.scene.objects, req.trajector: start.tolist()},
                             req.scene.center)
        want = np.asarray(timed.hmm.durations_) + slopes * (s_bar * scale - s_bar)
        want = np.floor(np.maximum(want, 1.0) + 0.5).astype(int)
        got = timed.durations_in(scene, req.trajector, req.reference)
        np.testing.assert_array_equal(got, want)
        T = timed.num_frames_in(scene, req.trajector, req.reference)
        g = timed.generate(scene, req.trajector, req.reference)
        assert g.trajectory.shape[0] == T == got.sum() + 2
        assert timed.num_frames_in(scene, req.trajector, req.reference,
                                   timing="average") == timed.num_frames


def test_bad_timing_arguments_are_named(move_closer):
    timed, _, req = move_closer
    args = (req.scene, req.trajector, req.reference)
    with pytest.raises(ValueError, match=r"argument 'timing': expected one of \['scene', "):
        timed.generate(*args, timing="fast")
    with pytest.raises(ValueError, match="argument 'timing'"):
        timed.durations_in(*args, timing=None)
    far = rpdhmm.Scene({**req.scene.objects, req.trajector: [1e12, 1e12]}, req.scene.center)
    with pytest.raises(ValueError, match=r"argument 'scene'.*MAX_GENERATED_FRAMES"):
        timed.generate(far, req.trajector, req.reference)


def test_timing_is_saved_and_older_files_load_without_it(move_closer, tmp_path):
    timed, _, req = move_closer
    path = tmp_path / "m.json"
    rpdhmm.Model([timed]).save(path)
    doc = json.loads(path.read_text())
    # version 3: a verb with timing (4 is for verbs with two references)
    assert doc["version"] == 3 < MODEL_VERSION
    rpdhmm.Model([timed.__class__(**{**timed.__dict__, "timing": None})]).save(path)
    assert json.loads(path.read_text())["version"] == 2  # no timing: older readers read it
    rpdhmm.Model([timed]).save(path)
    doc = json.loads(path.read_text())
    back = rpdhmm.Model.load(path).verbs["reach"]
    np.testing.assert_array_equal(back.timing[0], timed.timing[0])
    assert back.timing[1] == timed.timing[1]
    # a version-2 file has no timing: the average in every scene
    del doc["verbs"][0]["timing"]
    doc["version"] = 2
    path.write_text(json.dumps(doc))
    old = rpdhmm.Model.load(path).verbs["reach"]
    assert old.timing is None
    np.testing.assert_array_equal(old.durations_in(req.scene, req.trajector, req.reference),
                                  old.durations)
    c3 = {**doc["verbs"][0], "type": "C3", "timing": {"slopes": [0.0] * timed.n_states,
                                                       "distance": 1.0}}
    path.write_text(json.dumps({**doc, "version": 3, "verbs": [c3]}))
    with pytest.raises(rpdhmm.ModelFormatError, match="field 'timing': expected none for a C3"):
        rpdhmm.Model.load(path)
    for bad in ({"slopes": [1.0], "distance": 3.0}, {"slopes": [0.0] * timed.n_states},
                {"slopes": [0.0] * timed.n_states, "distance": -1.0}, [1, 2]):
        doc["verbs"][0]["timing"] = bad
        path.write_text(json.dumps(doc))
        with pytest.raises(rpdhmm.ModelFormatError, match="field 'timing': expected"):
            rpdhmm.Model.load(path)


def test_distance_slopes_keep_what_follows_the_distance_without_any_one_demonstration():
    rng = np.random.default_rng(0)
    s = np.linspace(50.0, 200.0, 9)
    follows = 10.0 + 0.1 * s + rng.normal(0, 0.2, 9)
    noise = 10.0 + rng.normal(0, 2.0, 9)
    one_far = np.full(9, 10.0) + rng.normal(0, 0.01, 9)
    one_far[-1] += 50.0  # a single demonstration makes this slope
    b = _distance_slopes(s, np.stack([follows, noise, one_far], axis=1), 3)
    assert b[0] == pytest.approx(0.1, abs=0.01) and b[1] == 0.0 and b[2] == 0.0
    # one distance for all: nothing to fit
    assert np.all(_distance_slopes(np.full(9, 80.0), follows[:, None], 1) == 0.0)


def _timing_of_durations(s, d):
    """``_scene_timing`` of C1 demonstrations whose starts lie ``s`` from the
    landmark and whose Viterbi durations are the rows of ``d`` (L, N)."""
    import rpdhmm.learner as learner

    path = [np.repeat(np.arange(d.shape[1]), row.astype(int)) for row in d]

    class Decoded:
        means_ = np.zeros((d.shape[1], 6))

        def decode(self, X, lengths):
            return 0.0, np.concatenate(path)

    prepared = [types.SimpleNamespace(x0=np.array([v, 0.0]), positions=np.zeros((1, 2)),
                                      names=["lm"], pairs=False) for v in s]
    return learner._scene_timing("C1", prepared, ["lm"] * len(s),
                                 [np.zeros((len(p), 6)) for p in path], Decoded(),
                                 LearnerConfig(scene_timing=True))


def test_an_even_slow_down_moves_every_state_by_its_share():
    """Durations that all grow with the distance in proportion (the shares
    fixed) give the slopes B f̄_i of the whole duration, none of the shares."""
    s = np.linspace(60.0, 200.0, 8)
    d = np.round(np.outer(20.0 + 0.5 * s, [0.1, 0.2, 0.3, 0.4]))
    slopes, s_bar = _timing_of_durations(s, d)
    total = d.sum(axis=1)
    B = np.polyfit(s, total, 1)[0]
    np.testing.assert_allclose(slopes, B * (d / total[:, None]).mean(axis=0), rtol=1e-12)
    assert s_bar == pytest.approx(s.mean())


def test_the_timing_table_and_its_seeds():
    from rpdhmm.experiments.timing import TimingResults, format_timing, run_timing

    with pytest.raises(ValueError, match="seeds >= 1, got 0"):
        run_timing(None, seeds=0)
    res = TimingResults({"two references place-between": {"scene": 7.5, "average": 6.0,
                                                          "learned": (2, 10)}}, 3.0, seeds=10)
    text = format_timing(res)
    assert "| two references place-between | 7.50 | 6.00 | +25.0 % | 2/10 |" in text
    assert "seeds 0-9, every test placement" in text


def test_the_timing_command_refuses_no_seeds(capsys):
    from rpdhmm.experiments.__main__ import main

    with pytest.raises(SystemExit) as info:
        main(["timing", "--seeds", "0"])
    assert info.value.code == 2
    assert "--seeds: expected an integer >= 1, got 0" in capsys.readouterr().err


def test_a_share_that_follows_the_distance_leaves_the_whole_duration_alone():
    """State 0's share grows with the distance, the whole duration does not:
    the slopes move frames between the states and sum to 0."""
    s = np.linspace(60.0, 200.0, 8)
    first = np.round(4 + 0.1 * s)
    d = np.stack([first, np.full(8, 30.0) - first, np.full(8, 10.0), np.full(8, 10.0)], axis=1)
    slopes, _ = _timing_of_durations(s, d)
    assert slopes[0] > 0.05 and abs(float(np.sum(slopes))) < 1e-12
