"""The 3-D demonstrator: determinism, the data sets, each verb's invariant in its frame,
orientations, the table, and Table II learned back from TA-9.

The frames are written here apart from rpdhmm's own (SPEC §4 in 3-D), so the
invariants are checked against the specification, not against the library.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpdhmm.data import Scene
from rpdhmm.experiments.demonstrator import VERBS, Demonstrator
from rpdhmm.experiments.demonstrator3d import (
    CLOSER_DISTANCE,
    JUMP_APEX,
    JUMP_LANDING,
    LANDMARK_VERBS3D,
    NATURAL_FRAME3D,
    OBJECT_HEIGHT,
    OBJECT_RADIUS,
    ON_TOP_OFFSET,
    POUR_OFFSET,
    POUR_TILT,
    PUT_DOWN_HEIGHT,
    RAISE_HEIGHT,
    REST_Z,
    ROTATE_ANGLE,
    ROTATE_RADIUS,
    TABLE,
    TABLE_CENTER,
    VERBS3D,
    Demonstrator3D,
    Experiment3D,
    format_results3d,
    make_experiment3d,
    run_demonstrator3d,
)
from rpdhmm.orientation import angle_between, inverse, log_map, multiply, to_matrix

SEEDS = (0, 1)


@pytest.fixture(scope="module")
def experiments():
    return {s: make_experiment3d(s) for s in SEEDS}


@pytest.fixture(scope="module")
def clean():
    """25 noise-free samples per verb from fresh scenes."""
    out = {}
    for i, verb in enumerate(VERBS3D):
        person = Demonstrator3D(300 + i, noise_mm=0.0, noise_deg=0.0)
        out[verb] = [person.sample(verb) for _ in range(25)]
    return out


def all_demos(ex):
    return list(ex.ta9) + list(ex.test)


def landmark_of(ex, demo):
    ref = ex.truth[demo.id].reference
    return demo.scene.objects[ref] if ref in demo.scene.objects else None


def frame3d(kind, demo, ref):
    """(R, o) of frame ``kind`` in 3-D (SPEC §4, §9); p' = Rᵀ (p - o)."""
    fixed = {"C3": demo.x0, "C4": demo.center}
    if kind in fixed:
        return np.eye(3), fixed[kind]
    o = demo.reference_point(ref)
    start = demo.x0 - o
    if kind == "C1":  # world axes, x mirrored for a start at negative x
        return np.diag([-1.0 if start[0] < 0 else 1.0, 1.0, 1.0]), o
    e1 = start / np.linalg.norm(start)
    e2 = np.array([0.0, 0.0, 1.0]) - e1[2] * e1  # the vertical made orthogonal to e1
    e2 /= np.linalg.norm(e2)
    return np.column_stack([e1, e2, np.cross(e1, e2)]), o


def resampled(x, n=40):
    t = np.linspace(0.0, 1.0, len(x))
    u = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(u, t, x[:, k]) for k in range(x.shape[1])], axis=1)


# --------------------------------------------------------------------------- determinism, sets


def test_same_seed_same_arrays_other_seed_other_arrays(experiments):
    again = make_experiment3d(0)
    a, b = all_demos(experiments[0]), all_demos(again)
    assert [d.id for d in a] == [d.id for d in b]
    for x, y in zip(a, b):
        assert x == y  # trajectory, orientation, scene, ids: every array bit for bit
        assert np.array_equal(x.orientation, y.orientation)
    assert dict(experiments[0].truth) == dict(again.truth)
    assert list(experiments[0].requests) == list(again.requests)
    other = all_demos(experiments[1])
    assert not any(np.array_equal(x.trajectory, y.trajectory) for x, y in zip(a, other))


def test_table_i_structure_and_truth(experiments):
    ex = experiments[0]
    assert isinstance(ex, Experiment3D) and ex.verbs == VERBS3D
    assert VERBS3D[:7] == VERBS and VERBS3D[7] == "pour"
    assert len(ex.ta9) == 9 * 8 and len(ex.test) == 5 * 8 == len(ex.requests)
    groups = ex.by_verb(ex.ta9)
    assert list(groups) == list(VERBS3D) and all(len(g) == 9 for g in groups.values())
    assert [d.id for d in ex.training(2)][:2] == ["TA-jump-over-01", "TA-jump-over-02"]
    counts = [len(d.scene) for d in ex.ta9]
    assert abs(np.mean(counts) - 28 / 9) < 1e-9
    for d in all_demos(ex):
        assert d.m == 3 and d.orientation.shape == (d.T, 4)
        assert np.array_equal(d.center, TABLE_CENTER)
        truth = ex.truth[d.id]
        assert truth.frame_type == NATURAL_FRAME3D[d.verb]
        if d.verb in LANDMARK_VERBS3D:
            assert truth.reference in d.static_objects
        else:
            assert truth.reference == "x0"
        assert 31 <= d.T <= (160 if d.verb == "pour" else 89)
    for req, d in zip(ex.requests, ex.test):
        assert req.id == d.id and req.scene == d.scene and req.trajector == d.trajector
        assert req.reference == (ex.truth[d.id].reference if d.verb in LANDMARK_VERBS3D
                                 else None)


def test_both_sides_of_the_landmark(experiments):
    ex = experiments[0]
    for verb in LANDMARK_VERBS3D:
        demos = [d for d in ex.ta9 if d.verb == verb]
        right = sum(d.x0[0] > landmark_of(ex, d)[0] for d in demos)
        assert 4 <= right <= 5, verb


# --------------------------------------------------------------------------- invariants


def test_place_on_ends_on_top_of_the_landmark(clean, experiments):
    for smp in clean["place-on"]:
        d, lm = smp.demonstration, smp.demonstration.scene[smp.truth.reference]
        assert np.linalg.norm(d.trajectory[-1] - (lm + [0, 0, ON_TOP_OFFSET])) < 15.0
    ex = experiments[0]
    for d in all_demos(ex):
        if d.verb == "place-on":
            lm = landmark_of(ex, d)
            assert np.linalg.norm(d.trajectory[-1] - (lm + [0, 0, ON_TOP_OFFSET])) < 20.0


def test_jump_over_arcs_over_and_lands_beyond_along_world_x(clean):
    for smp in clean["jump-over"]:
        d, lm = smp.demonstration, smp.demonstration.scene[smp.truth.reference]
        side = 1.0 if d.x0[0] > lm[0] else -1.0
        landing = lm + [-side * JUMP_LANDING, 0.0, REST_Z - lm[2]]
        assert np.linalg.norm(d.trajectory[-1] - landing) < 25.0
        over = np.linalg.norm(d.trajectory[:, :2] - lm[:2], axis=1) < 20.0
        assert over.any() and d.trajectory[over, 2].max() > lm[2] + JUMP_APEX - 25.0
        # world x, not the line from the start: the start is off in depth, the landing not
    offsets = [abs(s.demonstration.x0[1] - s.demonstration.scene[s.truth.reference][1])
               for s in clean["jump-over"]]
    assert max(offsets) > 50.0


def test_move_closer_and_away_follow_the_line(clean):
    for verb in ("move-closer", "move-away"):
        for smp in clean[verb]:
            d, lm = smp.demonstration, smp.demonstration.scene[smp.truth.reference]
            start, end = (d.x0 - lm)[:2], (d.trajectory[-1] - lm)[:2]
            cos = start @ end / (np.linalg.norm(start) * np.linalg.norm(end))
            assert math.degrees(math.acos(min(1.0, cos))) < 8.0, verb
            if verb == "move-closer":
                assert abs(np.linalg.norm(end) - CLOSER_DISTANCE) < 20.0
            else:
                assert np.linalg.norm(end) > np.linalg.norm(start) + 100.0
            assert abs(d.trajectory[-1, 2] - REST_Z) < 1e-9  # slid on the table
    # from many directions: the start's direction from the landmark spreads widely
    angles = [math.degrees(math.atan2(abs(v[1]), abs(v[0]))) for v in
              ((s.demonstration.x0 - s.demonstration.scene[s.truth.reference])
               for s in clean["move-closer"])]
    assert max(angles) > 35.0


def test_raise_lifts_and_put_down_lowers_onto_the_table(clean):
    for smp in clean["raise"]:
        x = smp.demonstration.trajectory
        move = x[-1] - x[0]
        assert abs(move[2] - RAISE_HEIGHT) < 25.0 and np.linalg.norm(move[:2]) < 35.0
    for smp in clean["put-down"]:
        x = smp.demonstration.trajectory
        assert abs(x[-1, 2] - REST_Z) < 1e-9  # on the table
        assert abs(x[0, 2] - x[-1, 2] - PUT_DOWN_HEIGHT) <= 10.0 + 1e-9
        assert np.linalg.norm((x[-1] - x[0])[:2]) < 35.0


def test_rotate_turns_in_place(clean, experiments):
    for smp in clean["rotate"]:
        d = smp.demonstration
        assert np.linalg.norm(d.trajectory - d.x0, axis=1).max() < ROTATE_RADIUS
        turn = log_map(multiply(d.orientation[-1], inverse(d.orientation[0])))
        angle = math.degrees(np.linalg.norm(turn))
        assert abs(angle - ROTATE_ANGLE) < 20.0
        assert turn[2] > 0 and abs(turn[2]) / np.linalg.norm(turn) > 0.95  # about the vertical
    ex = experiments[0]
    for d in all_demos(ex):
        if d.verb == "rotate":
            assert np.linalg.norm(d.trajectory - d.x0, axis=1).max() < ROTATE_RADIUS + 10.0
            turned = math.degrees(angle_between(d.orientation[0], d.orientation[-1]))
            assert abs(turned - ROTATE_ANGLE) < 25.0


def test_pour_tilts_toward_the_container_above_it_and_back(clean):
    ahead, up = POUR_OFFSET
    for smp in clean["pour"]:
        d, lm = smp.demonstration, smp.demonstration.scene[smp.truth.reference]
        tilt = np.degrees(angle_between(d.orientation[0], d.orientation))
        k = int(np.argmax(tilt))
        assert abs(tilt[k] - POUR_TILT) < 20.0
        u = (d.x0 - lm)[:2] / np.linalg.norm((d.x0 - lm)[:2])
        at = d.trajectory[k] - lm
        assert np.linalg.norm(at[:2] - ahead * u) < 30.0 and abs(at[2] - up) < 25.0
        # the cup's axis (its z) points toward the container, level
        axis = to_matrix(d.orientation[k])[:, 2]
        assert axis[:2] @ -u > 0.85 and abs(axis[2]) < 0.45
        assert tilt[-1] < 15.0  # back upright at the end
        assert tilt[: k // 3].max() < 15.0  # upright while it is carried


def relative(q, R):
    """Orientations relative to a frame of rotation R (SPEC §9; mirrored: Rᵀ R_q M)."""
    rel = np.einsum("ji,...jk->...ik", R, to_matrix(q))
    if np.linalg.det(R) < 0:
        rel = rel @ np.diag([-1.0, 1.0, 1.0])
    return rel


def spread_deg(mats):
    """Mean geodesic angle (degrees) of rotation matrices from their chordal mean."""
    u, _, vt = np.linalg.svd(np.mean(mats, axis=0))
    mean = u @ vt
    cos = (np.einsum("ij,nij->n", mean, mats) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean())


def test_pour_orientation_is_fixed_in_c2(clean):
    """The jug faces the container at the start, and its pouring orientation relative to C2's
    axes is the same in every demonstration; in the world's (C1's) axes it is not."""
    at_tilt = {"C1": [], "C2": []}
    for smp in clean["pour"]:
        d, ref = smp.demonstration, smp.truth.reference
        lm = d.scene[ref]
        spout = to_matrix(d.orientation[0])[:, 0]
        toward = (lm - d.x0)[:2] / np.linalg.norm((lm - d.x0)[:2])
        assert math.degrees(math.acos(min(1.0, spout[:2] @ toward))) < 40.0
        k = int(np.argmax(angle_between(d.orientation[0], d.orientation)))
        for kind in at_tilt:
            R, _ = frame3d(kind, d, ref)
            at_tilt[kind].append(relative(d.orientation[k], R))
    c1, c2 = spread_deg(np.array(at_tilt["C1"])), spread_deg(np.array(at_tilt["C2"]))
    assert c2 < 15.0 and c1 > 2 * c2, (c1, c2)


def test_frames_here_agree_with_the_library(experiments):
    from rpdhmm.frames import make_frame

    ex = experiments[0]
    for d in all_demos(ex)[::7]:
        ref = ex.truth[d.id].reference
        for kind in ("C1", "C2", "C3", "C4"):
            r = ref if ref != "x0" else next(iter(d.static_objects), None)
            if kind in ("C1", "C2") and r is None:
                continue
            R, o = frame3d(kind, d, r)
            f = make_frame(kind, d.x0, d.reference_point(r) if r else None, d.center)
            assert np.allclose(np.asarray(f.R), R, atol=1e-12) and np.allclose(f.origin, o)


def test_spread_lowest_in_the_natural_frame(clean):
    """Across demonstrations, time-normalised trajectories agree best in each verb's frame
    (the learner's criterion, measured without it)."""
    for verb, samples in clean.items():
        spread = {}
        for kind in ("C1", "C2", "C3", "C4"):
            xs = []
            for smp in samples:
                d = smp.demonstration
                ref = smp.truth.reference if smp.truth.reference != "x0" else None
                if kind in ("C1", "C2") and ref is None:
                    others = list(d.static_objects)
                    if not others:
                        continue
                    ref = others[0]
                R, o = frame3d(kind, d, ref)
                xs.append(resampled((d.trajectory - o) @ R))
            spread[kind] = float(np.mean(np.std(np.array(xs), axis=0)))
        best = min(spread, key=spread.get)
        assert best == NATURAL_FRAME3D[verb], (verb, spread)


# --------------------------------------------------------------------------- orientations


def test_orientations_unit_and_smooth(experiments):
    for d in all_demos(experiments[0]):
        q = d.orientation
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0.0)  # no jump of the double cover
        step = np.degrees(angle_between(q[:-1], q[1:]))
        assert step.max() < 10.0, d.id  # below 300 degrees per second
        # an object at rest starts about square with the table (the jug faces the container)
        if d.verb != "pour":
            assert math.degrees(angle_between(q[0], [1.0, 0.0, 0.0, 0.0])) < 45.0


def test_orientations_smooth_without_noise(clean):
    for verb, samples in clean.items():
        for smp in samples:
            q = smp.demonstration.orientation
            rate = np.degrees(angle_between(q[:-1], q[1:]))
            assert rate.max() < 10.0 and np.abs(np.diff(rate)).max() < 1.5, verb
            if verb not in ("rotate", "pour"):  # carried upright: a sway of a few degrees
                tilt = np.degrees(angle_between(q[0], q))
                assert tilt.max() < 20.0, verb


# --------------------------------------------------------------------------- the table


def test_scenes_on_the_table_and_objects_apart(experiments):
    (x0, x1), (y0, y1) = TABLE
    for ex in experiments.values():
        for d in all_demos(ex):
            pos = np.array(list(d.scene.objects.values()))
            r = OBJECT_RADIUS  # every object whole on the table
            assert np.all((pos[:, 0] >= x0 + r) & (pos[:, 0] <= x1 - r))
            assert np.all((pos[:, 1] >= y0 + r) & (pos[:, 1] <= y1 - r))
            for k, p in d.static_objects.items():
                assert p[2] == REST_Z, (d.id, k)
            x = d.trajectory
            assert np.all((x[:, 0] >= x0) & (x[:, 0] <= x1) & (x[:, 1] >= y0) & (x[:, 1] <= y1))
            assert x[:, 2].min() > REST_Z - 10.0
            gaps = np.linalg.norm(pos[:, None, :2] - pos[None, :, :2], axis=2)
            assert gaps[np.triu_indices(len(pos), 1)].min() >= 2 * OBJECT_RADIUS, d.id
            # the carried object never passes through another one
            for k, p in d.static_objects.items():
                near = np.linalg.norm(x[:, :2] - p[:2], axis=1) < 2 * OBJECT_RADIUS
                assert np.all(x[near, 2] >= p[2] + OBJECT_HEIGHT - 10.0), (d.id, k)


# --------------------------------------------------------------------------- bad input


def test_bad_arguments_say_what_was_expected():
    with pytest.raises(ValueError, match=r"Demonstrator3D: argument 'noise_mm': expected a "
                       r"finite number >= 0, got -1"):
        Demonstrator3D(0, noise_mm=-1)
    with pytest.raises(ValueError, match=r"make_experiment3d: argument 'seed': expected an "
                       r"integer >= 0"):
        make_experiment3d(-1)
    person = Demonstrator3D(0)
    with pytest.raises(ValueError, match=r"argument 'verb': expected one of .*'pour'"):
        person.sample("fly")
    flat = Scene({"a": [100.0, 100.0], "b": [200.0, 100.0]})
    with pytest.raises(ValueError, match=r"argument 'scene': expected a 3-D scene .*got m = 2"):
        person.demonstrate("raise", flat, "a")
    with pytest.raises(ValueError, match=r"argument 'verb'"):
        Demonstrator(0).sample("pour")  # the 2-D one keeps its seven verbs


# --------------------------------------------------------------------------- learned back


def test_table_ii_and_references_learned_from_ta9(experiments):
    res = run_demonstrator3d(experiment=experiments[0], executor="serial")
    assert res.table2 == dict(NATURAL_FRAME3D)
    right, total = res.reference_counts
    assert total == 9 * len(LANDMARK_VERBS3D) and right >= 0.95 * total
    assert all(math.isfinite(v) and 0 < v < 60.0 for v in res.D.values()), res.D
    # learned with the orientations: every verb has its orientation error
    assert set(res.theta) == set(VERBS3D)
    assert all(0 < t < 15.0 for t in res.theta.values()), res.theta
    text = format_results3d(res)
    assert "Table II: 7/7 of the seven verbs." in text and "| pour | C2 | C2 |" in text
    assert "(positions and orientations, mm)" in text and "θ on RA-5, deg" in text
    assert f"| {res.theta['pour']:.2f} | start |" in text


def test_saved_and_loaded_with_orientations_and_truth(experiments, tmp_path):
    from rpdhmm.data import load_dataset, load_ground_truth

    ex = experiments[0]
    ex.save(tmp_path / "exp")
    for name, demos in (("TA-9", ex.ta9), ("RA-5", ex.test)):
        loaded = load_dataset(tmp_path / "exp" / name)
        assert [d.id for d in loaded] == [d.id for d in demos]
        for a, b in zip(loaded, demos):
            assert np.array_equal(a.trajectory, b.trajectory) and a.scene == b.scene
            # the loader renormalises the quaternions once more: the last bit may move
            assert np.abs(a.orientation - b.orientation).max() <= 4e-16
    truth = load_ground_truth(tmp_path / "exp" / "TA-9")
    assert truth == {d.id: ex.truth[d.id] for d in ex.ta9}


def test_the_paper_experiment_runs_on_it(experiments):
    """rpdhmm.experiments.paper.run_experiment takes the 3-D experiment as it is."""
    from rpdhmm.experiments.paper import run_experiment

    res = run_experiment(experiment=experiments[1].positions(), sizes=[9], executor="serial")
    assert res.table2 == dict(NATURAL_FRAME3D)
    assert res.reference_counts[0] == res.reference_counts[1] == 9 * len(LANDMARK_VERBS3D)
    assert res.recognition_accuracy >= 0.9


# --------------------------------------------------------------------------- learned as poses


@pytest.fixture(scope="module")
def poses(experiments):
    """TA-9 of seed 0 learned with its orientations (pose verbs)."""
    from rpdhmm.learner import learn

    exp = experiments[0]
    models, reports = learn(exp.training(9))
    return exp, models, reports


def test_learned_with_orientations_table_ii_and_the_references_come_out(poses):
    exp, models, reports = poses
    assert all(models[v].has_orientation for v in VERBS3D)
    assert {v: r.chosen_type for v, r in reports.items()} == dict(NATURAL_FRAME3D)
    right = sum(exp.truth[d].reference == ref for v in LANDMARK_VERBS3D
                for d, ref in zip(reports[v].demonstration_ids, reports[v].references))
    assert right == 9 * len(LANDMARK_VERBS3D)
    # every verb but rotate and pour carries its object without turning it to
    # a goal: its orientation is the turn since the start
    for v in VERBS3D:
        assert models[v].orientation_relative_to == "start", v


def test_move_away_needs_the_orientation_relative_to_its_start(experiments):
    """Relative to C2's axes alone, the object's orientation (kept from the world)
    splits by the side it leaves toward, beyond the tangent space's reach: the
    type search then prefers C3. Relative to the start it is still."""
    from rpdhmm.learner import LearnerConfig, learn

    demos = [d for d in experiments[0].training(9) if d.verb == "move-away"]
    _, by_frame = learn(demos, LearnerConfig(orientation_relative_to="frame"), executor="serial")
    _, auto = learn(demos, executor="serial")
    assert by_frame["move-away"].chosen_type == "C3"
    assert auto["move-away"].chosen_type == "C2"
    scores = auto["move-away"].type_scores["C2"]
    assert scores.orientation_relative_to == "start"
    assert scores.penalised_per_frame > by_frame["move-away"].type_scores["C2"].penalised_per_frame


def test_rotate_generates_a_quarter_turn_from_any_start_orientation(poses):
    exp, models, _ = poses
    vm = models["rotate"]
    req = next(r for d, r in zip(exp.test, exp.requests) if d.verb == "rotate")
    for yaw in (0.0, 37.0, -120.0, 175.0):
        q0 = multiply(np.array([math.cos(math.radians(yaw) / 2), 0.0, 0.0,
                                math.sin(math.radians(yaw) / 2)]),
                      np.array([0.9995, 0.02, -0.01, 0.0]) / np.linalg.norm([0.9995, 0.02, -0.01]))
        g = vm.generate(req.scene, req.trajector, orientation=q0)
        q = g.orientation
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert math.degrees(angle_between(q[0], q0)) < 1.0
        turn = log_map(multiply(q[-1], inverse(q0)))  # the turn in the world
        assert abs(math.degrees(turn[2]) - ROTATE_ANGLE) < 10.0, (yaw, turn)
        assert math.degrees(np.linalg.norm(turn[:2])) < 5.0
