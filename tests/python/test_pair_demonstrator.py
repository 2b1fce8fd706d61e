"""The two-landmark verbs of the demonstrator: place-between and pass-between.

Their invariant is the end point in a frame at the midpoint of the landmarks
A and B; here the frame along the pair (rpdhmm's C6: first axis along
A -> B, second perpendicular, turned by 180 degrees when the start is on the
negative side of the line), written apart from rpdhmm's own.  The seven verbs of the paper must
draw exactly the data they drew before the pair verbs came.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from rpdhmm.data import Scene
from rpdhmm.experiments import demonstrator as demonstrator_module
from rpdhmm.experiments.demonstrator import (
    _MAX_FRAMES,
    _MIN_FRAMES,
    _OBJECT_GAP,
    DESK,
    IMAGE_SIZE,
    PAIR_NATURAL_FRAME,
    PAIR_VERBS,
    PASS_DISTANCE,
    Experiment,
    PairDemonstrator,
    PairExperiment,
    Sample,
    _draw_sets,
    make_experiment,
    make_pair_experiment,
)
from rpdhmm.experiments.demonstrator3d import make_experiment3d
from rpdhmm.frames import FrameType


@pytest.fixture(scope="module")
def drawn():
    """verb -> 40 (scene, trajector, (A, B), noise-free demo, noisy demo)."""
    out = {}
    for i, verb in enumerate(PAIR_VERBS):
        clean, noisy = PairDemonstrator(300 + i, noise_px=0.0), PairDemonstrator(400 + i)
        rows = []
        for _ in range(40):
            scene, traj, pair = noisy.scene(verb)
            rows.append((scene, traj, pair, clean.demonstrate(verb, scene, traj, pair),
                         noisy.demonstrate(verb, scene, traj, pair)))
        out[verb] = rows
    return out


def along_pair(points, a, b, x0):
    """``points`` (T x 2) in the frame along landmarks ``a``, ``b`` with start ``x0``."""
    a, b, x0 = (np.asarray(v, dtype=float) for v in (a, b, x0))
    if tuple(b) < tuple(a):
        a, b = b, a
    mid = 0.5 * (a + b)
    e1 = (b - a) / np.linalg.norm(b - a)
    axes = np.stack([e1, [-e1[1], e1[0]]])
    if axes[1] @ (x0 - mid) < 0.0:  # turned by 180 degrees: the start on the + side
        axes = -axes
    return (np.asarray(points, dtype=float) - mid) @ axes.T


def positions(demo, pair):
    return tuple(np.asarray(demo.scene.objects[k]) for k in pair)


def segment_distance(q, a, b):
    t = np.clip(np.dot(q - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(q - (a + t * (b - a))))


# --------------------------------------------------------------------------- the seven verbs


def _h(exp):
    """A hash of the data sets, values rounded to 8 significant digits."""
    d = hashlib.sha256()
    for demo in exp.ta9 + exp.test:
        d.update(f"{demo.id} {demo.verb} {demo.trajector} {list(demo.scene.objects)}".encode())
        arrays = [demo.trajectory, *demo.scene.objects.values()]
        if demo.orientation is not None:
            arrays.append(demo.orientation)
        for a in arrays:
            a = np.asarray(a, dtype=float).ravel()
            d.update(",".join(f"{v:.7e}" for v in (a + 0.0)).encode())
    for r in exp.requests:
        d.update(f"{r.id} {r.trajector} {r.reference}".encode())
    for k in sorted(exp.truth):
        d.update(f"{k} {tuple(exp.truth[k])}".encode())
    return d.hexdigest()[:16]


def test_the_seven_verbs_draw_the_same_data():
    """make_experiment(0) and make_experiment3d(0) as drawn before the pair verbs."""
    ex = make_experiment(0)
    np.testing.assert_allclose(
        ex.ta9[0].trajectory[[0, 10, -1]],
        [[154.41163821939574, 56.677304833037994],
         [152.99995630915015, 64.21023708491498],
         [59.22822549210051, 71.92900903046434]],
        rtol=0, atol=1e-9)
    assert ex.ta9[0].id == "TA-jump-over-01" and len(ex.ta9[0].trajectory) == 52
    assert _h(ex) == "d5a077fa814c2173"
    assert _h(make_experiment3d(0)) == "90367983b8bb81f9"


# --------------------------------------------------------------------------- the API


def test_tables():
    assert PAIR_VERBS == ("place-between", "pass-between")
    assert dict(PAIR_NATURAL_FRAME) == {"place-between": "C5", "pass-between": "C6"}
    with pytest.raises(TypeError):
        PAIR_NATURAL_FRAME["raise"] = "C3"  # type: ignore[index]
    for name in ("PAIR_VERBS", "PAIR_NATURAL_FRAME", "PASS_DISTANCE", "PairDemonstrator",
                 "PairExperiment", "make_pair_experiment"):
        assert name in demonstrator_module.__all__
    assert PairDemonstrator.verbs == PAIR_VERBS
    assert PairDemonstrator.natural_frame is PAIR_NATURAL_FRAME
    assert issubclass(PairExperiment, Experiment)
    assert PairExperiment.verbs == PAIR_VERBS
    assert PairExperiment.natural_frame is PAIR_NATURAL_FRAME
    assert Experiment.verbs != PAIR_VERBS  # the paper's experiment keeps its seven


def test_deterministic_per_seed():
    def draw(seed):
        person = PairDemonstrator(seed)
        out = []
        for verb in PAIR_VERBS:
            scene, traj, pair = person.scene(verb)
            out.append((scene, traj, pair, person.demonstrate(verb, scene, traj, pair)))
        return out

    a, b, c = draw(11), draw(11), draw(12)
    for (s1, t1, p1, d1), (s2, t2, p2, d2) in zip(a, b):
        assert (t1, p1) == (t2, p2) and list(s1.objects) == list(s2.objects)
        for k in s1.objects:
            np.testing.assert_array_equal(s1.objects[k], s2.objects[k])
        assert d1 == d2
    assert not np.array_equal(a[0][3].trajectory[:5], c[0][3].trajectory[:5])


def test_scenes(drawn):
    counts = []
    (x_lo, x_hi), (y_lo, y_hi) = DESK
    for verb, rows in drawn.items():
        for scene, traj, pair, _, _ in rows:
            n = len(scene.objects)
            counts.append(n)
            assert 3 <= n <= 5
            assert sorted(scene.objects, key=lambda k: int(k[3:])) == [
                f"obj{k}" for k in range(1, n + 1)]
            assert len({traj, *pair}) == 3 and {traj, *pair} <= set(scene.objects)
            pts = np.array(list(scene.objects.values()))
            assert np.all((pts[:, 0] >= x_lo) & (pts[:, 0] <= x_hi))
            assert np.all((pts[:, 1] >= y_lo) & (pts[:, 1] <= y_hi))
            gaps = np.linalg.norm(pts[:, None] - pts[None], axis=2)[np.triu_indices(n, 1)]
            assert gaps.min() >= _OBJECT_GAP - 1e-9
            a, b = (scene.objects[k] for k in pair)
            p = scene.objects[traj]
            mid, gap = 0.5 * (a + b), float(np.linalg.norm(b - a))
            if verb == "place-between":
                assert 90.0 <= gap <= 220.0
                assert 50.0 <= np.linalg.norm(p - mid) <= 150.0
                assert min(np.linalg.norm(p - a), np.linalg.norm(p - b),
                           segment_distance(p, a, b)) >= 40.0
            else:
                assert 60.0 <= gap <= 140.0
                x, y = along_pair(p[None], a, b, p)[0]
                assert 45.0 <= y <= 90.0 and x <= 10.0
    assert 3.3 < np.mean(counts) < 3.9
    assert {3, 4, 5} <= set(counts)


def test_inside_the_image_and_timed(drawn):
    w, h = IMAGE_SIZE
    for rows in drawn.values():
        for scene, traj, pair, clean, noisy in rows:
            for d in (clean, noisy):
                x = d.trajectory
                assert np.all(x >= 0.0) and np.all(x[:, 0] <= w) and np.all(x[:, 1] <= h)
                assert _MIN_FRAMES <= len(x) <= _MAX_FRAMES
                np.testing.assert_array_equal(d.scene[traj], d.x0)
            # the moved object goes round A and B, and is put down where nothing stands
            x = clean.trajectory
            for k, q in scene.objects.items():
                if k in pair:
                    assert np.linalg.norm(x - q, axis=1).min() >= 24.0 - 1e-6
                if k != traj:
                    assert np.linalg.norm(x[-1] - q) >= _OBJECT_GAP - 1e-6


def test_place_between_ends_at_the_midpoint(drawn):
    ends = {"pair": [], "A": [], "B": [], "start": []}
    for _, _, pair, clean, noisy in drawn["place-between"]:
        for d in (clean, noisy):
            a, b = positions(d, pair)
            assert np.linalg.norm(d.trajectory[-1] - 0.5 * (a + b)) < 8.0
        a, b = positions(clean, pair)
        x = clean.trajectory
        ends["pair"].append(along_pair(x, a, b, x[0])[-1])
        ends["A"].append(x[-1] - a)
        ends["B"].append(x[-1] - b)
        ends["start"].append(x[-1] - x[0])
        # lifted and put down from above
        assert x[:, 1].max() > max(x[0, 1], x[-1, 1]) + 5.0
        assert x[-10, 1] > x[-1, 1]
    spread = {k: float(np.linalg.norm(np.std(v, axis=0))) for k, v in ends.items()}
    assert spread["pair"] < 3.5
    assert np.linalg.norm(np.mean(ends["pair"], axis=0)) < 1.0
    assert min(spread["A"], spread["B"], spread["start"]) > 10.0 * spread["pair"], spread


def test_pass_between_crosses_the_gap(drawn):
    ends = {"pair": [], "A": [], "B": [], "start": []}
    for _, _, pair, clean, noisy in drawn["pass-between"]:
        for d in (clean, noisy):
            a, b = positions(d, pair)
            x = d.trajectory
            local = along_pair(x, a, b, x[0])
            # from one side of the line AB to the other, through the segment
            assert local[0, 1] >= 40.0 and local[-1, 1] < 0.0
            k = int(np.nonzero(np.diff(np.sign(local[:, 1])) != 0)[0][0])
            t = local[k, 1] / (local[k, 1] - local[k + 1, 1])
            along = local[k, 0] + t * (local[k + 1, 0] - local[k, 0])
            assert abs(along) < min(20.0, 0.5 * np.linalg.norm(b - a)), along
            assert abs(local[-1, 1] + PASS_DISTANCE) < 12.0 and abs(local[-1, 0]) < 10.0
        a, b = positions(clean, pair)
        x = clean.trajectory
        ends["pair"].append(along_pair(x, a, b, x[0])[-1])
        ends["A"].append(x[-1] - a)
        ends["B"].append(x[-1] - b)
        ends["start"].append(x[-1] - x[0])
    spread = {k: float(np.linalg.norm(np.std(v, axis=0))) for k, v in ends.items()}
    assert spread["pair"] < 5.0
    assert min(spread["A"], spread["B"], spread["start"]) > 8.0 * spread["pair"], spread


def test_the_frame_does_not_depend_on_the_order_of_the_pair(drawn):
    for rows in drawn.values():
        for _, _, pair, clean, _ in rows[:5]:
            a, b = positions(clean, pair)
            x = clean.trajectory
            np.testing.assert_allclose(along_pair(x, a, b, x[0]), along_pair(x, b, a, x[0]),
                                       atol=1e-9)


def test_demonstrate_in_a_given_scene():
    person = PairDemonstrator(3)
    scene = Scene({"cup": [60.0, 60.0], "box": [150.0, 90.0], "tin": [250.0, 90.0],
                   "ball": [240.0, 40.0]})
    d = person.demonstrate("place-between", scene, "cup", ["box", "tin"], id="mine")
    assert d.id == "mine" and d.trajector == "cup" and d.verb == "place-between"
    np.testing.assert_allclose(d.trajectory[-1], [200.0, 90.0], atol=8.0)
    scene = Scene({"cup": [200.0, 40.0], "box": [160.0, 100.0], "tin": [240.0, 100.0]})
    d = person.demonstrate("pass-between", scene, "cup", ("tin", "box"))
    np.testing.assert_allclose(d.trajectory[-1], [200.0, 100.0 + PASS_DISTANCE], atol=12.0)


def test_errors():
    person = PairDemonstrator(0)
    scene, traj, (a, b) = person.scene("place-between", 4)
    other = next(k for k in scene.objects if k not in (traj, a, b))
    with pytest.raises(ValueError, match="'verb'"):
        person.demonstrate("place-on", scene, traj, (a, b))
    with pytest.raises(ValueError, match="'verb'"):
        person.scene("raise")
    with pytest.raises(TypeError, match=r"'landmarks'.*a pair"):
        person.demonstrate("place-between", scene, traj, a)
    with pytest.raises(TypeError, match=r"'landmarks'.*a pair"):
        person.demonstrate("place-between", scene, traj, None)
    with pytest.raises(ValueError, match=r"'landmarks'.*two object ids.*got 1"):
        person.demonstrate("place-between", scene, traj, (a,))
    with pytest.raises(ValueError, match=r"'landmarks'.*two object ids.*got 3"):
        person.demonstrate("place-between", scene, traj, (a, b, other))
    with pytest.raises(ValueError, match=r"'landmarks'.*ids among.*'nobody'"):
        person.demonstrate("place-between", scene, traj, (a, "nobody"))
    with pytest.raises(ValueError, match=r"'landmarks'.*ids among"):
        person.demonstrate("place-between", scene, traj, (a, 7))
    with pytest.raises(ValueError, match=r"'landmarks'.*ids among"):
        person.demonstrate("place-between", scene, traj, (np.zeros(2), b))
    with pytest.raises(ValueError, match=r"'landmarks'.*other than the trajector"):
        person.demonstrate("place-between", scene, traj, (traj, b))
    with pytest.raises(ValueError, match=r"'landmarks'.*two distinct objects"):
        person.demonstrate("place-between", scene, traj, [a, a])
    with pytest.raises(ValueError, match="'trajector'"):
        person.demonstrate("place-between", scene, "nobody", (a, b))
    with pytest.raises(TypeError, match="'scene'"):
        person.demonstrate("place-between", {"a": [0, 0]}, "a", (a, b))
    with pytest.raises(ValueError, match=r"'scene'.*m = 3"):
        person.demonstrate("place-between", Scene({"t": [1, 2, 3], "a": [4, 5, 6],
                                                   "b": [7, 8, 9]}, [0, 0, 0]), "t", ("a", "b"))
    same = Scene({"t": [60.0, 60.0], "a": [150.0, 90.0], "b": [150.0, 90.0]})
    with pytest.raises(ValueError, match=r"'landmarks'.*apart.*same position"):
        person.demonstrate("place-between", same, "t", ("a", "b"))
    on_t = Scene({"t": [60.0, 60.0], "a": [60.0, 60.0], "b": [150.0, 90.0]})
    with pytest.raises(ValueError, match=r"'landmarks'.*apart from the trajector"):
        person.demonstrate("place-between", on_t, "t", ("a", "b"))
    on_line = Scene({"t": [60.0, 90.0], "a": [150.0, 90.0], "b": [230.0, 90.0]})
    with pytest.raises(ValueError, match=r"'trajector'.*off the line"):
        person.demonstrate("pass-between", on_line, "t", ("a", "b"))
    cornered = Scene({"t": [160.0, 190.0], "a": [110.0, 228.0], "b": [210.0, 228.0]})
    with pytest.raises(ValueError, match=r"'scene'.*room"):
        person.demonstrate("pass-between", cornered, "t", ("a", "b"))
    for n in (2, 7, 3.0, True):
        with pytest.raises(ValueError, match=r"'n_objects'.*from 3 to 6"):
            person.scene("pass-between", n)
    with pytest.raises(ValueError, match="'noise_px'"):
        PairDemonstrator(0, noise_px=-1.0)
    with pytest.raises(ValueError, match="'seed'"):
        make_pair_experiment(-1)


def test_data_sets_from_their_own_streams():
    """TA-9 and RA-5 as make_pair_experiment draws them, without the truth's types."""

    class Person(PairDemonstrator):
        def sample(self, verb, n_objects=None, *, id=None):
            scene, traj, pair = self.scene(verb, n_objects)
            demo = self.demonstrate(verb, scene, traj, pair, id=id)
            return Sample(demo, ("C5", pair), (traj, pair))

    def sets(seed):
        return _draw_sets(seed, PAIR_VERBS, lambda rng: Person(rng), salt=(2,),
                          ta_counts=demonstrator_module._PAIR_TA_COUNTS,
                          count_probs=demonstrator_module._PAIR_COUNT_PROBS, sides=False)

    ta9, test, requests, truth = sets(0)
    assert [d.id for d in ta9] == [f"TA-{v}-{i:02d}" for v in PAIR_VERBS for i in range(1, 10)]
    assert [d.id for d in test] == [f"RA-{v}-{i}" for v in PAIR_VERBS for i in range(1, 6)]
    assert len(requests) == 10 and set(truth) == {d.id for d in ta9 + test}
    for verb in PAIR_VERBS:
        counts = sorted(len(d.scene.objects) for d in ta9 if d.verb == verb)
        assert counts == [3, 3, 3, 3, 3, 4, 4, 4, 5]
    again = sets(0)
    assert list(again[0]) == list(ta9) and list(again[1]) == list(test)
    assert not np.array_equal(sets(1)[0][0].trajectory[:5], ta9[0].trajectory[:5])


# --------------------------------------------------------------------------- truth and requests


def test_sample_truth_and_request():
    from rpdhmm.data import GenerationRequest, GroundTruth

    person = PairDemonstrator(5)
    for verb in PAIR_VERBS:
        smp = person.sample(verb, id="x")
        demo, truth, request = smp
        assert isinstance(truth, GroundTruth) and isinstance(request, GenerationRequest)
        assert truth.frame_type == PAIR_NATURAL_FRAME[verb] and len(tuple(truth.reference)) == 2
        a, b = truth.reference
        assert {a, b} <= set(demo.scene.objects) and demo.trajector not in (a, b)
        assert tuple(request.reference) == (a, b)
        assert request.trajector == demo.trajector and request.id == "x" == demo.id
        assert request.scene is demo.scene


def test_make_pair_experiment():
    ex = make_pair_experiment(0)
    assert isinstance(ex, PairExperiment) and ex.seed == 0
    assert len(ex.ta9) == 18 and len(ex.test) == 10 and len(ex.requests) == 10
    assert [d.id for d in ex.ta9] == [f"TA-{v}-{i:02d}" for v in PAIR_VERBS
                                      for i in range(1, 10)]
    assert [r.id for r in ex.requests] == [d.id for d in ex.test]
    for d in ex.ta9 + ex.test:
        frame_type, (a, b) = ex.truth[d.id]
        assert frame_type == PAIR_NATURAL_FRAME[d.verb] and d.trajector not in (a, b)
        assert FrameType(frame_type).reference_count == 2
    assert len(ex.training(3)) == 6
    again = make_pair_experiment(0)
    assert list(again.ta9) == list(ex.ta9) and list(again.test) == list(ex.test)
    assert dict(again.truth) == dict(ex.truth)
    assert not np.array_equal(make_pair_experiment(1).ta9[0].trajectory[:5],
                              ex.ta9[0].trajectory[:5])
