"""The embedded demonstrator: determinism, Table I structure, human-like motion, frame invariants.

The last tests stand in for the learner: every demonstration is moved into
every frame type (SPEC §4) and the across-demonstration spread of the
time-normalised trajectories must be clearly lowest in the verb's Table II
frame.  The frame transforms are written here, apart from rpdhmm's own.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdhmm.data import GroundTruth, load_dataset, load_ground_truth
from rpdhmm.experiments.demonstrator import (
    CLOSER_DISTANCE,
    DESK,
    JUMP_APEX,
    JUMP_LANDING,
    LANDMARK_VERBS,
    NATURAL_FRAME,
    ON_TOP_OFFSET,
    PUT_DOWN_HEIGHT,
    RAISE_HEIGHT,
    TABLE_I,
    VERBS,
    Demonstrator,
    make_experiment,
)

SEEDS = (0, 1, 2)


@pytest.fixture(scope="module")
def experiments():
    return {s: make_experiment(s) for s in SEEDS}


@pytest.fixture(scope="module")
def many():
    """30 noise-free and 30 noisy demonstrations per verb from fresh scenes."""
    clean, noisy = {}, {}
    for i, verb in enumerate(VERBS):
        c, n = Demonstrator(100 + i, noise_px=0.0), Demonstrator(200 + i)
        clean[verb] = [c.sample(verb) for _ in range(30)]
        noisy[verb] = [n.sample(verb) for _ in range(30)]
    return clean, noisy


def all_demos(ex):
    return list(ex.ta9) + list(ex.test)


# --------------------------------------------------------------------------- frames (independent)


def frame(kind, demo, ref):
    """(R, o) of frame ``kind`` for ``demo`` with reference name ``ref``; p' = R^T (p - o)."""
    x0 = demo.x0
    if kind == "C3":
        return np.eye(2), x0
    if kind == "C4":
        return np.eye(2), demo.center
    o = demo.reference_point(ref)
    if kind == "C1":
        return (np.diag([-1.0, 1.0]) if x0[0] - o[0] < 0 else np.eye(2)), o
    e = (x0 - o) / np.linalg.norm(x0 - o)
    return np.array([[e[0], -e[1]], [e[1], e[0]]]), o


def in_frame(kind, demo, ref):
    R, o = frame(kind, demo, ref)
    return (demo.trajectory - o) @ R


def test_frame_helper_matches_reference_vectors():
    """The private transforms agree with shared/vectors/frames.npz where it is available."""
    from pathlib import Path

    from rpdhmm.data import Demonstration, Scene

    path = Path("/work/shared/vectors/frames.npz")
    if not path.exists():
        pytest.skip("shared reference vectors not present")
    v = np.load(path)
    demo = Demonstration(
        "v", "t", v["traj"], Scene({"a": [200.0, 50.0], "b": [40.0, 70.0]}, v["center"])
    )
    for key, kind, ref in [
        ("C1_200", "C1", "a"),
        ("C1_40", "C1", "b"),
        ("C2_200", "C2", "a"),
        ("C3_none", "C3", None),
        ("C4_none", "C4", None),
    ]:
        R, o = frame(kind, demo, ref)
        np.testing.assert_allclose(R, v[f"{key}_R"], atol=1e-12)
        np.testing.assert_allclose(o, v[f"{key}_o"], atol=1e-12)
        np.testing.assert_allclose(in_frame(kind, demo, ref), v[f"{key}_intrinsic"], atol=1e-9)


def resample(traj, n=50):
    t = np.linspace(0.0, 1.0, len(traj))
    s = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(s, t, traj[:, k]) for k in range(traj.shape[1])], axis=1)


def spread(trajs):
    """Mean over 50 normalised time points of the summed across-demonstration position variance."""
    a = np.stack([resample(t) for t in trajs])
    return float(a.var(axis=0).sum(axis=-1).mean())


def searched_spread(kind, demos):
    """Spread with one static object per demonstration chosen by coordinate descent."""
    cands = [list(d.static_objects) for d in demos]
    best = math.inf
    for start in range(max(len(c) for c in cands)):
        refs = [c[start % len(c)] for c in cands]
        for _ in range(10):
            changed = False
            for i, _ in enumerate(demos):

                def cost(r, i=i, refs=refs):
                    return spread(
                        [in_frame(kind, dd, r if j == i else refs[j]) for j, dd in enumerate(demos)]
                    )

                pick = min(cands[i], key=cost)
                if pick != refs[i]:
                    refs[i], changed = pick, True
            if not changed:
                break
        best = min(best, spread([in_frame(kind, d, r) for d, r in zip(demos, refs)]))
    return best


# --------------------------------------------------------------------------- structure


def test_tables():
    assert VERBS == (
        "jump-over",
        "move-away",
        "move-closer",
        "place-on",
        "put-down",
        "raise",
        "rotate",
    )
    assert dict(NATURAL_FRAME) == {
        "jump-over": "C1",
        "place-on": "C1",
        "move-away": "C2",
        "move-closer": "C2",
        "put-down": "C3",
        "raise": "C3",
        "rotate": "C3",
    }
    assert [(r.name, r.n_labels, r.n_per_label) for r in TABLE_I] == (
        [(f"TA-{n}", 7, n) for n in range(2, 10)] + [("RA-5", 7, 5)]
    )


def test_deterministic_per_seed(experiments):
    a, b = experiments[0], make_experiment(0)
    assert list(a.ta9) == list(b.ta9) and list(a.test) == list(b.test)
    assert list(a.requests) == list(b.requests) and dict(a.truth) == dict(b.truth)
    other = experiments[1]
    assert not np.array_equal(a.ta9[0].trajectory[:5], other.ta9[0].trajectory[:5])
    d1, d2 = Demonstrator(7), Demonstrator(7)
    assert d1.sample("rotate").demonstration == d2.sample("rotate").demonstration


def test_sets_and_subsets(experiments):
    ex = experiments[0]
    assert len(ex.ta9) == 63 and len(ex.test) == 35 and len(ex.requests) == 35
    ids = [d.id for d in all_demos(ex)]
    assert len(set(ids)) == len(ids) == len(ex.truth)
    previous = []
    for n in range(2, 10):
        ta = ex.training(n)
        per_verb = ex.by_verb(ta)
        assert all(len(per_verb[v]) == n for v in VERBS)
        assert [d.id for d in previous] == [d.id for d in ta if d.id in {p.id for p in previous}]
        assert {d.id for d in previous} <= {d.id for d in ta}
        assert all(
            d.id == f"TA-{d.verb}-{i + 1:02d}" for v in VERBS for i, d in enumerate(per_verb[v])
        )
        previous = ta
    train_scenes = [d.scene for d in ex.ta9]
    assert not any(t.scene == s for t in ex.test for s in train_scenes)  # new placements
    with pytest.raises(ValueError, match="'n'"):
        ex.training(10)


def test_truth_and_requests(experiments):
    for ex in experiments.values():
        for d in all_demos(ex):
            gt = ex.truth[d.id]
            assert isinstance(gt, GroundTruth) and gt.frame_type == NATURAL_FRAME[d.verb]
            if d.verb in LANDMARK_VERBS:
                assert gt.reference in d.static_objects
            else:
                assert gt.reference == "x0"
        for d, r in zip(ex.test, ex.requests):
            assert (
                r.id == d.id
                and r.verb == d.verb
                and r.trajector == d.trajector
                and r.scene == d.scene
            )
            assert r.reference == (ex.truth[d.id].reference if d.verb in LANDMARK_VERBS else None)


def test_scene_sizes_and_sides(experiments):
    for ex in experiments.values():
        counts = [len(d.scene) for d in ex.ta9]
        assert set(counts) <= {2, 3, 4}
        assert np.mean(counts) == pytest.approx(28 / 9)
        for verb in LANDMARK_VERBS:
            sides = [
                np.sign(d.x0[0] - d.static_objects[ex.truth[d.id].reference][0])
                for d in ex.ta9
                if d.verb == verb
            ]
            assert sides.count(1.0) >= 4 and sides.count(-1.0) >= 4
        for d in all_demos(ex):
            pos = list(d.static_objects.values())
            for i in range(len(pos)):
                assert (
                    DESK[0][0] <= pos[i][0] <= DESK[0][1] and DESK[1][0] <= pos[i][1] <= DESK[1][1]
                )
                for j in range(i):
                    assert np.linalg.norm(pos[i] - pos[j]) >= 28.0 - 1e-9


def test_distractors_near_the_path(experiments):
    near = total = 0
    for ex in experiments.values():
        for d in ex.ta9:
            lm = ex.truth[d.id].reference
            distractors = [p for k, p in d.static_objects.items() if k != lm]
            if not distractors:
                continue
            total += 1
            mid = d.trajectory[len(d.trajectory) // 4 : 3 * len(d.trajectory) // 4]
            gaps = [np.min(np.linalg.norm(mid - p, axis=1)) for p in distractors]
            near += min(gaps) < 60.0
    assert near >= 0.6 * total


def test_inside_the_image(experiments, many):
    demos = [d for ex in experiments.values() for d in all_demos(ex)]
    demos += [s.demonstration for group in many for v in VERBS for s in group[v]]
    for d in demos:
        assert np.all(d.trajectory >= 0.0) and np.all(d.trajectory[:, 0] <= 320.0)
        assert np.all(d.trajectory[:, 1] <= 240.0)


def test_durations(experiments, many):
    for ex in experiments.values():
        for d in all_demos(ex):
            assert 30 <= d.T <= 90, (d.id, d.T)
    for verb in VERBS:
        lengths = [s.demonstration.T for s in many[1][verb]]
        assert np.std(lengths) >= 2.0  # durations vary


def test_bell_shaped_speed(many):
    clean, _ = many
    for verb in VERBS:
        for s in clean[verb]:
            x = s.demonstration.trajectory
            v = np.linalg.norm(np.diff(x, axis=0), axis=1)
            peak = int(np.argmax(v))
            assert len(v) / 3 <= peak <= 2 * len(v) / 3, (verb, peak, len(v))
            assert v[0] < 0.1 * v.max() and v[-1] < 0.1 * v.max()
            # Rises to the peak and falls after it (allowing for the path's curvature).
            assert np.all(np.diff(v[: peak - 3]) > -0.15 * v.max())
            assert np.all(np.diff(v[peak + 3 :]) < 0.15 * v.max())


def test_measurement_noise_is_a_few_pixels(many):
    """Residual of the noisy tracks around a smooth fit: about the configured 1.5 px, not 0, not 10."""
    _, noisy = many
    res = []
    for verb in VERBS:
        for s in noisy[verb]:
            x = s.demonstration.trajectory
            t = np.linspace(-1, 1, len(x))
            basis = np.polynomial.chebyshev.chebvander(t, 12)
            coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
            res.append(np.std(x - basis @ coef))
    assert 0.4 <= np.median(res) <= 3.0


# --------------------------------------------------------------------------- invariants


def end_in(kind, sample):
    d = sample.demonstration
    ref = sample.truth.reference
    return in_frame(kind, d, ref)[-1]


def test_place_on_ends_on_top(many):
    for group in many:
        ends = np.array([end_in("C1", s) for s in group["place-on"]])
        np.testing.assert_allclose(ends.mean(axis=0), [0.0, ON_TOP_OFFSET], atol=2.0)
        assert np.all(ends.std(axis=0) < 3.0)
        for s in group["place-on"]:  # an arc: it rises above both start and end
            y = s.demonstration.trajectory[:, 1]
            assert y.max() > max(y[0], y[-1]) + 10.0


def test_jump_over_lands_beyond(many):
    for group in many:
        ends = np.array([end_in("C1", s) for s in group["jump-over"]])
        np.testing.assert_allclose(ends.mean(axis=0), [-JUMP_LANDING, 0.0], atol=3.0)
        assert np.all(ends.std(axis=0) < 4.0)
        for s in group["jump-over"]:
            c1 = in_frame("C1", s.demonstration, s.truth.reference)
            over = c1[np.argmin(np.abs(c1[:, 0]))]  # where it passes the landmark
            assert abs(over[1] - JUMP_APEX) < 10.0


def test_move_closer_fixed_distance(many):
    for group in many:
        ends = np.array([end_in("C2", s) for s in group["move-closer"]])
        dist = np.linalg.norm(ends, axis=1)
        assert abs(dist.mean() - CLOSER_DISTANCE) < 2.0 and dist.std() < 3.0
        assert np.all(
            np.abs(np.degrees(np.arctan2(ends[:, 1], ends[:, 0]))) < 12.0
        )  # along the line
        starts = np.array(
            [
                np.linalg.norm(s.demonstration.x0 - s.request.reference_point)
                for s in group["move-closer"]
            ]
        )
        assert starts.std() > 15.0  # so a fixed fraction would not fit
        angles = [
            np.degrees(np.arctan2(*(s.demonstration.x0 - s.request.reference_point)[::-1]))
            for s in group["move-closer"]
        ]
        assert np.std(np.abs(np.abs(angles) - 90)) > 10.0  # the joining line takes many directions


def test_move_away_varied_distance(many):
    for group in many:
        ends = np.array([end_in("C2", s) for s in group["move-away"]])
        starts = np.array(
            [in_frame("C2", s.demonstration, s.truth.reference)[0, 0] for s in group["move-away"]]
        )
        dist = np.linalg.norm(ends, axis=1)
        assert np.all(dist > starts + 35.0)
        assert dist.std() > 20.0
        assert np.all(np.abs(np.degrees(np.arctan2(ends[:, 1], ends[:, 0]))) < 15.0)


@pytest.mark.parametrize("verb, dy", [("raise", RAISE_HEIGHT), ("put-down", -PUT_DOWN_HEIGHT)])
def test_vertical_verbs_fixed_displacement(many, verb, dy):
    for group in many:
        disp = np.array([s.demonstration.trajectory[-1] - s.demonstration.x0 for s in group[verb]])
        np.testing.assert_allclose(disp.mean(axis=0), [0.0, dy], atol=2.5)
        assert np.all(disp.std(axis=0) < 4.5)
        if verb == "put-down":  # lowered to rest on the desk, at many image heights
            ends = np.array([s.demonstration.trajectory[-1] for s in group[verb]])
            assert np.all((ends[:, 1] > DESK[1][0] - 10) & (ends[:, 1] < DESK[1][1] + 10))
            assert ends[:, 1].std() > 15.0


def test_rotate_loops_in_place(many):
    for group in many:
        for s in group["rotate"]:
            c3 = in_frame("C3", s.demonstration, None)
            reach = np.linalg.norm(c3, axis=1).max()
            assert 10.0 < reach < 30.0
            assert np.linalg.norm(c3[-1]) < 9.0  # back where it started (both ends carry noise)
            length = np.sum(np.linalg.norm(np.diff(c3, axis=0), axis=1))
            assert length > 30.0


# --------------------------------------------------------------------------- learner proxy


def proxy_table(ex):
    rows = {}
    for verb in VERBS:
        demos = [d for d in ex.ta9 if d.verb == verb]
        refs = [ex.truth[d.id].reference for d in demos]
        row = {
            "C3": spread([in_frame("C3", d, None) for d in demos]),
            "C4": spread([in_frame("C4", d, None) for d in demos]),
        }
        for kind in ("C1", "C2"):
            if verb in LANDMARK_VERBS:
                row[kind] = spread([in_frame(kind, d, r) for d, r in zip(demos, refs)])
            else:  # the truth x(0) makes C1 = C3: search the objects instead
                row[kind] = searched_spread(kind, demos)
        rows[verb] = row
    return rows


@pytest.mark.parametrize("seed", SEEDS)
def test_natural_frame_has_lowest_spread(experiments, seed):
    rows = proxy_table(experiments[seed])
    print(f"\nseed {seed}: across-demo position variance (px^2), TA-9")
    for verb, row in rows.items():
        print(
            f"  {verb:12s} "
            + " ".join(f"{k} {row[k]:8.1f}" for k in ("C1", "C2", "C3", "C4"))
            + f"   Table II {NATURAL_FRAME[verb]}"
        )
    for verb, row in rows.items():
        nat = NATURAL_FRAME[verb]
        others = [v for k, v in row.items() if k != nat]
        assert row[nat] < 0.7 * min(others), (verb, row)
    for a, b in (("move-closer", "move-away"), ("place-on", "jump-over")):
        for verb in (a, b):  # C1 and C2 really differ on these verbs
            r = rows[verb]
            assert max(r["C1"], r["C2"]) > 1.4 * min(r["C1"], r["C2"]), (verb, r)


# --------------------------------------------------------------------------- API errors and files


def test_demonstrate_errors():
    person = Demonstrator(0)
    scene, traj, lm = person.scene("place-on", 3)
    with pytest.raises(ValueError, match="'verb'"):
        person.demonstrate("fly", scene, traj, lm)
    with pytest.raises(ValueError, match="'landmark'.*needs a landmark"):
        person.demonstrate("place-on", scene, traj, None)
    with pytest.raises(ValueError, match="'landmark'.*expected None"):
        person.demonstrate("raise", scene, traj, lm)
    with pytest.raises(ValueError, match="'trajector'"):
        person.demonstrate("raise", scene, "nobody")
    with pytest.raises(ValueError, match="'n_objects'"):
        person.scene("place-on", 1)
    with pytest.raises(ValueError, match="'side'"):
        person.scene("place-on", side=0)
    with pytest.raises(ValueError, match="'noise_px'"):
        Demonstrator(0, noise_px=-1.0)
    from rpdhmm.data import Scene

    with pytest.raises(ValueError, match="m = 3"):
        person.demonstrate("raise", Scene({"a": [1, 2, 3]}, [0, 0, 0]), "a")
    cornered = Scene({"t": [310.0, 120.0], "l": [250.0, 120.0]})
    with pytest.raises(ValueError, match="room"):
        person.demonstrate("move-away", cornered, "t", "l")


def test_demonstrate_in_a_given_scene():
    from rpdhmm.data import Scene

    person = Demonstrator(3)
    scene = Scene({"cup": [60.0, 60.0], "box": [200.0, 90.0], "ball": [150.0, 40.0]})
    d = person.demonstrate("place-on", scene, "cup", "box", id="mine")
    assert d.id == "mine" and d.trajector == "cup"
    np.testing.assert_array_equal(d.scene["cup"], d.x0)
    assert np.linalg.norm(d.x0 - [60.0, 60.0]) < 8.0
    np.testing.assert_allclose(d.trajectory[-1], [200.0, 90.0 + ON_TOP_OFFSET], atol=8.0)


def test_experiment_saves_as_datasets(experiments, tmp_path):
    ex = experiments[0]
    ex.save(tmp_path / "exp")
    ta9 = load_dataset(tmp_path / "exp" / "TA-9")
    assert ta9 == list(ex.ta9)
    assert load_dataset(tmp_path / "exp" / "RA-5") == list(ex.test)
    truth = load_ground_truth(tmp_path / "exp" / "TA-9")
    assert truth == {d.id: ex.truth[d.id] for d in ex.ta9}
