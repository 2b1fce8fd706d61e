"""Tests for the external data sets as scenes and the evaluation harness."""

from __future__ import annotations

import numpy as np
import pytest

from rpdhmm.data import Demonstration, GroundTruth
from rpdhmm.evaluation import generation_error, resample
from rpdhmm.experiments.baselines import MeanMethod, TPGMMMethod
from rpdhmm.experiments.demonstrator import IMAGE_SIZE, make_experiment
from rpdhmm.experiments.external import (
    DATA_SETS,
    EASY_CLEARANCE,
    MARGIN,
    NATURAL_FRAME,
    NEAR_PATH_GAP,
    NEAR_RADIUS,
    OBJECT_BORDER,
    TARGET,
    TRAJECTOR,
    RawDemo,
    WorkspaceMap,
    frame_spread,
    load_external,
    make_scenes,
    read_raw,
)
from rpdhmm.experiments.harness import (
    baseline_table,
    demonstrator_experiment,
    leave_one_out,
    train_and_test,
)
from rpdhmm.frames import make_frame, reference_heading, to_intrinsic

SIZES = {"reach_target": 9, "tp_hmm_reg": 8, "kltpgmm_dch": 25, "kltpgmm_izq": 25}


def _distractors(demo):
    return {k: v for k, v in demo.static_objects.items() if k != TARGET}


def _path_distance(q, traj):
    return float(np.min(np.linalg.norm(traj - q, axis=1)))


def _synthetic_raw(n=4, seed=3):
    """Reaching motions in arbitrary units: start near (0, 0), target around a circle."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        ang = 0.4 + 0.5 * k + 0.1 * rng.normal()
        target = 10.0 * np.array([np.cos(ang), np.sin(ang)])
        s = np.linspace(0, 1, 40 + 5 * k)[:, None]
        bow = 1.5 * np.sin(np.pi * s) * np.array([-np.sin(ang), np.cos(ang)])
        out.append(
            RawDemo(
                (s**2 * (3 - 2 * s)) * (target - 0.3) + bow + 0.1 * rng.normal(size=2),
                target,
                f"synthetic{k}",
            )
        )
    return out


# ------------------------------------------------------------------ without the shared data


def test_workspace_map_fits_the_image_with_the_margin_and_keeps_the_aspect_ratio():
    pts = np.array([[-1.0, -3.0], [3.0, 5.0], [0.0, 0.0]])
    wmap = WorkspaceMap.fit(pts)
    out = wmap(pts)
    lo, hi = out.min(axis=0), out.max(axis=0)
    w, h = IMAGE_SIZE
    assert lo[0] >= MARGIN - 1e-9 and hi[0] <= w - MARGIN + 1e-9
    assert lo[1] >= MARGIN - 1e-9 and hi[1] <= h - MARGIN + 1e-9
    np.testing.assert_allclose((lo + hi) / 2, [w / 2, h / 2])
    np.testing.assert_allclose(hi[1] - lo[1], h - 2 * MARGIN)  # the tall side fills the height
    np.testing.assert_allclose((hi - lo)[0] / (hi - lo)[1], 4.0 / 8.0)


def test_make_scenes_scales_places_and_keeps_the_truth_apart():
    raw = _synthetic_raw()
    es = make_scenes("reach_target", raw, placement="hard", seed=5)
    assert len(es) == 4 and es.placement == "hard"
    for d, r in zip(es.demonstrations, raw):
        np.testing.assert_allclose(d.trajectory, es.workspace(r.trajectory))
        np.testing.assert_allclose(d.scene[TARGET], es.workspace(r.target))
        assert d.trajector == TRAJECTOR
        assert es.truth[d.id] == GroundTruth(NATURAL_FRAME["reach_target"], TARGET)
    assert es.references() == [TARGET] * 4
    with pytest.raises(ValueError, match="'placement'"):
        make_scenes("reach_target", raw, placement="medium")
    with pytest.raises(ValueError, match="'name'"):
        make_scenes("nothing", raw)
    with pytest.raises(ValueError, match="'seed'"):
        make_scenes("reach_target", raw, seed=-1)


def test_read_raw_names_the_argument_and_the_folder(tmp_path):
    with pytest.raises(ValueError, match="'name'"):
        read_raw("letters", tmp_path)
    with pytest.raises(FileNotFoundError):
        read_raw("kltpgmm_dch", tmp_path)


class NearestToEnd:
    """A test double that estimates references: the object nearest the trajectory's end."""

    name = "nearest-end"
    estimates_references = True

    def __init__(self):
        self.fits = 0

    def fit(self, demos, references=None):
        assert references is None
        self.fits += 1
        self._chosen = []
        for d in demos:
            objs = d.static_objects
            self._chosen.append(min(objs, key=lambda k: np.linalg.norm(objs[k] - d.trajectory[-1])))
        self._inner = MeanMethod().fit(demos, self._chosen)
        return self

    def chosen_references(self):
        return list(self._chosen)

    def generate(self, scene, trajector, reference, n_frames):
        if reference is None:
            reference = min(
                (k for k in scene.objects if k != trajector),
                key=lambda k: np.linalg.norm(scene[k] - scene[trajector]),
            )
            self.generated_without_reference = True
        return self._inner.generate(scene, trajector, reference, n_frames)


def test_leave_one_out_on_a_tiny_set_matches_a_hand_computation():
    es = make_scenes("reach_target", _synthetic_raw(), placement="easy", seed=0)
    demos = list(es.demonstrations)
    res = leave_one_out(demos, es.truth, MeanMethod)
    expect = []
    for l, d in enumerate(demos):
        train = demos[:l] + demos[l + 1 :]
        model = MeanMethod().fit(train, [TARGET] * len(train))
        expect.append(
            generation_error(d.trajectory, model.generate(d.scene, d.trajector, TARGET, d.T))
        )
    np.testing.assert_allclose(res.errors, expect)
    assert res.ids == tuple(d.id for d in demos)
    assert res.mean == pytest.approx(np.mean(expect))
    assert res.chosen is None and res.reference_accuracy is None and res.method == "mean"


def test_leave_one_out_scores_the_references_an_estimating_method_picks():
    es = make_scenes("tp_hmm_reg", _synthetic_raw(5), placement="easy", seed=1)
    demos = list(es.demonstrations)
    truth = dict(es.truth)
    # make demo 0's truth disagree with what the double picks: 4 folds contain it
    truth[demos[0].id] = GroundTruth("C1", "obj1")
    template = NearestToEnd()
    res = leave_one_out(demos, truth, template)
    assert template.fits == 0  # the instance was copied, not used
    assert len(res.chosen) == 5 and all(len(c) == 4 for c in res.chosen)
    assert all(set(c) == {TARGET} for c in res.chosen)
    assert res.reference_accuracy == pytest.approx(16 / 20)
    res_none = leave_one_out(demos, truth, NearestToEnd, reference_at_generation="none")
    assert res_none.errors.shape == (5,)
    with pytest.raises(ValueError, match="'reference_at_generation'"):
        leave_one_out(demos, truth, NearestToEnd, reference_at_generation="maybe")
    with pytest.raises(ValueError, match="'demos'"):
        leave_one_out(demos[:1], truth, MeanMethod)
    with pytest.raises(ValueError, match="'truth'"):
        leave_one_out(demos, {}, MeanMethod)


def test_demonstrator_experiment_trains_on_ta9_and_tests_on_ra5():
    exp = make_experiment(0)
    res = demonstrator_experiment(MeanMethod, experiment=exp, verbs=("raise", "move-closer"))
    assert list(res) == ["raise", "move-closer"]
    test = exp.by_verb(exp.test)["move-closer"]
    assert res["move-closer"].ids == tuple(d.id for d in test)
    train = exp.by_verb(exp.training(9))["move-closer"]
    direct = train_and_test(train, test, exp.truth, MeanMethod())
    np.testing.assert_allclose(res["move-closer"].errors, direct.errors)
    assert np.all(res["raise"].errors < 15.0)
    with pytest.raises(ValueError, match="'verbs'"):
        demonstrator_experiment(MeanMethod, experiment=exp, verbs=("dance",))


# --------------------------------------------------------------------------- the shared data


@pytest.fixture(scope="module")
def data_dir(shared_data_dir):
    return shared_data_dir


@pytest.fixture(scope="module")
def all_sets(data_dir):
    return {
        (n, p): load_external(n, data_dir, placement=p, seed=0)
        for n in DATA_SETS
        for p in ("easy", "hard")
    }


@pytest.mark.shared_data
def test_loaders_give_valid_demonstrations_inside_the_image(all_sets):
    w, h = IMAGE_SIZE
    for (name, placement), es in all_sets.items():
        assert len(es) == SIZES[name]
        for d in es.demonstrations:
            assert isinstance(d, Demonstration) and d.m == 2 and d.T >= 50
            assert d.id.startswith(name) and TARGET in d.scene
            traj = d.trajectory
            assert traj[:, 0].min() >= MARGIN - 1e-6 and traj[:, 0].max() <= w - MARGIN + 1e-6
            assert traj[:, 1].min() >= MARGIN - 1e-6 and traj[:, 1].max() <= h - MARGIN + 1e-6
            for q in d.scene.objects.values():
                assert OBJECT_BORDER - 1e-9 <= q[0] <= w - OBJECT_BORDER + 1e-9
                assert OBJECT_BORDER - 1e-9 <= q[1] <= h - OBJECT_BORDER + 1e-9
            n = len(_distractors(d))
            assert (2 <= n <= 3) if placement == "easy" else (3 <= n <= 4)
            assert es.truth[d.id] == GroundTruth(NATURAL_FRAME[name], TARGET)
            # the target's data-set meaning: the motion ends near it
            end_gap = np.linalg.norm(traj[-1] - d.scene[TARGET])
            assert end_gap < 20.0


@pytest.mark.shared_data
def test_targets_come_from_the_documented_frames(data_dir):
    kl = read_raw("kltpgmm_dch", data_dir)
    for r in kl:  # klTPGMM's end frame sits exactly on the last point
        np.testing.assert_allclose(r.target, r.trajectory[-1], atol=1e-9)
    reach = read_raw("reach_target", data_dir)
    assert len({tuple(np.round(r.target, 3)) for r in reach}) == len(reach)  # the target moves
    reg = read_raw("tp_hmm_reg", data_dir)
    assert all(np.linalg.norm(r.trajectory[-1] - r.target) < 10.0 for r in reg)


@pytest.mark.shared_data
def test_easy_distractors_keep_clear_and_hard_adds_one_near_the_target(all_sets):
    lo, hi = NEAR_RADIUS
    for name in DATA_SETS:
        easy, hard = all_sets[(name, "easy")], all_sets[(name, "hard")]
        for de, dh in zip(easy.demonstrations, hard.demonstrations):
            target = de.scene[TARGET]
            for q in _distractors(de).values():
                assert _path_distance(q, de.trajectory) >= EASY_CLEARANCE - 1e-9
                assert np.linalg.norm(q - target) >= EASY_CLEARANCE - 1e-9
            de_d, dh_d = _distractors(de), _distractors(dh)
            extra = set(dh_d) - set(de_d)
            assert len(extra) == 1  # the hard scene is the easy one plus one object
            for k in de_d:
                np.testing.assert_array_equal(dh_d[k], de_d[k])
            near = dh_d[extra.pop()]
            assert lo - 1e-9 <= np.linalg.norm(near - target) <= hi + 1e-9 <= 20.0 + 1e-9
            for q in dh_d.values():  # nothing on the path nor on its end
                assert _path_distance(q, dh.trajectory) >= NEAR_PATH_GAP - 1e-9
                assert np.linalg.norm(q - dh.trajectory[-1]) >= NEAR_PATH_GAP - 1e-9


@pytest.mark.shared_data
def test_placements_are_deterministic_per_seed(data_dir, all_sets):
    again = load_external("tp_hmm_reg", data_dir, placement="hard", seed=0)
    assert list(again.demonstrations) == list(all_sets[("tp_hmm_reg", "hard")].demonstrations)
    other = load_external("tp_hmm_reg", data_dir, placement="hard", seed=1)
    assert any(a.scene != b.scene for a, b in zip(again.demonstrations, other.demonstrations))
    for a, b in zip(again.demonstrations, other.demonstrations):
        np.testing.assert_array_equal(a.trajectory, b.trajectory)


@pytest.mark.shared_data
def test_natural_frame_is_the_one_the_demonstrations_spread_least_in(all_sets):
    for name in DATA_SETS:
        es = all_sets[(name, "easy")]
        if name == "reach_target":
            continue  # the frame the data set records (the next test)
        demos, refs = list(es.demonstrations), es.references()
        assert not any(d.scene.orientations for d in demos), name
        spread = {t: frame_spread(demos, refs, t) for t in ("C1", "C2")}
        assert min(spread, key=spread.get) == NATURAL_FRAME[name], (name, spread)


def _late_spread(demos, frame_type: str) -> float:
    """RMS distance to the mean over the last 40 % of normalised time, in the
    frame at the target (turned with its heading for C1)."""
    local = []
    for d in demos:
        frame = make_frame(frame_type, d.x0, d.reference_point(TARGET), d.center,
                           heading=reference_heading(d.scene, TARGET))
        local.append(resample(to_intrinsic(d.trajectory, frame), 100)[60:])
    return float(np.mean(np.sqrt(np.array(local).var(axis=0).sum(axis=-1))))


def test_reach_target_gives_the_target_its_recorded_heading(all_sets, data_dir):
    raw = read_raw("reach_target", data_dir)
    for placement in ("easy", "hard"):
        es = all_sets[("reach_target", placement)]
        for r, d in zip(raw, es.demonstrations):
            # the recorded frame 1 is R(psi); the map neither turns nor flips
            assert reference_heading(d.scene, TARGET) == pytest.approx(r.target_heading,
                                                                        abs=1e-12)
            others = [o for o in d.scene.objects if o not in (TARGET, TRAJECTOR)]
            assert sorted(d.scene.orientations) == sorted(others + [TARGET])
    easy, hard = all_sets[("reach_target", "easy")], all_sets[("reach_target", "hard")]
    # the positions do not depend on the headings drawn beside them
    for a, b in zip(easy.demonstrations, hard.demonstrations):
        np.testing.assert_array_equal(a.scene[TARGET], b.scene[TARGET])
    # the motions arrive along the target's heading: late in the motion the
    # turned C1 frame holds them much tighter than C2
    demos = list(easy.demonstrations)
    assert _late_spread(demos, "C1") < 0.5 * _late_spread(demos, "C2")


@pytest.mark.shared_data
def test_given_frame_peers_ignore_the_distractors(all_sets):
    easy, hard = all_sets[("tp_hmm_reg", "easy")], all_sets[("tp_hmm_reg", "hard")]
    a = leave_one_out(list(easy.demonstrations), easy.truth, lambda: TPGMMMethod(4))
    b = leave_one_out(list(hard.demonstrations), hard.truth, lambda: TPGMMMethod(4))
    np.testing.assert_allclose(a.errors, b.errors)
    assert a.method == "TP-GMM" and np.all(np.isfinite(a.errors))


@pytest.mark.shared_data
def test_baseline_table_has_rows_columns_and_slots(data_dir):
    text = baseline_table(
        data_dir, peers={"mean": MeanMethod}, estimators={}, names=("reach_target",),
        include_demonstrator=False,
    )
    lines = text.splitlines()
    assert lines[0].startswith("| data set / verb | L | mean | rpdhmm D (easy / hard)")
    row = next(ln for ln in lines if ln.startswith("| reach_target |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "9" and float(cells[2]) > 0 and cells[3] == "—"
    text = baseline_table(
        data_dir,
        peers={"mean": MeanMethod},
        estimators={"nearest": NearestToEnd},
        names=("tp_hmm_reg",),
        include_demonstrator=False,
    )
    row = next(ln for ln in text.splitlines() if ln.startswith("| tp_hmm_reg |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    easy_acc, hard_acc = (float(v.rstrip(" %")) for v in cells[4].split(" / "))
    assert easy_acc == 100.0 and hard_acc < easy_acc  # the near distractor fools "nearest the end"
    # The last column: the estimator's easy D relative to the best peer.
    ours, mean = float(cells[3].split(" / ")[0]), float(cells[2])
    assert cells[5] == f"{100 * (ours - mean) / mean:+.1f} %"
    # one row: the mean over the rows is that row's
    assert (f"- Mean over the 1 rows: nearest {ours:.2f} px, the best peer of each row "
            f"{mean:.2f} px (") in text


def test_row_means_averages_each_rows_best_peer():
    from rpdhmm.experiments.harness import _row_means

    note = _row_means([(10.0, [12.0, 8.0]), (4.0, [5.0, None]), (None, [1.0]),
                       (3.0, [])], "rpdhmm", "px")
    # rows 1 and 2 count: rpdhmm (10 + 4) / 2 = 7, best peers (8 + 5) / 2 = 6.5
    assert note == ("Mean over the 2 rows: rpdhmm 7.00 px, the best peer of each row 6.50 px "
                    "(+7.7 %).")
    assert _row_means([(None, [1.0])], "rpdhmm", "px") is None


@pytest.fixture(scope="module")
def learned_references(data_dir):
    """(right, total) of the learner's references, learning every set whole."""
    from rpdhmm.experiments.harness import reference_counts

    return reference_counts(data_dir)


@pytest.mark.shared_data
@pytest.mark.parametrize("placement", ["easy", "hard"])
def test_learner_finds_the_target_in_95_percent_of_demonstrations(learned_references,
                                                                 placement):
    per_set = {n: learned_references[(n, placement)] for n in DATA_SETS}
    right = sum(r for r, _ in per_set.values())
    total = sum(t for _, t in per_set.values())
    assert right / total >= 0.95, per_set
    # klTPGMM's frames are unambiguous: every reference is found.
    for name in ("kltpgmm_dch", "kltpgmm_izq"):
        assert per_set[name][0] == per_set[name][1], per_set


@pytest.mark.shared_data
def test_reference_table_prints_every_set_and_the_totals(learned_references):
    from rpdhmm.experiments.harness import reference_table

    text = reference_table(learned_references)
    for name in DATA_SETS:
        (e, te), (h, th) = learned_references[(name, "easy")], learned_references[(name, "hard")]
        assert f"| {name} | {e}/{te} | {h}/{th} |" in text
    assert text.splitlines()[-1].startswith("| all | ")


@pytest.mark.shared_data
def test_the_end_weighing_as_a_state_finds_the_target_where_one_frame_did_not(data_dir):
    """tp_hmm_reg, hard placement, seed 5: with the end point at one frame's
    weight the learner takes the distractor next to the target in 3 of 8
    demonstrations (a whole-trajectory shift fits the early frames' spread);
    weighing as a state, it finds every target."""
    from rpdhmm.learner import LearnerConfig, learn

    es = load_external("tp_hmm_reg", data_dir, placement="hard", seed=5)
    truth = es.references()

    def right(cfg):
        _, reports = learn(list(es.demonstrations), config=cfg, executor="serial")
        (rep,) = reports.values()
        return sum(a == b for a, b in zip(rep.references, truth))

    assert right(LearnerConfig(end_point_weight=1.0)) <= len(truth) - 3
    assert right(LearnerConfig()) == len(truth)


@pytest.mark.shared_data
def test_reference_experiment_counts_every_method(data_dir):
    from rpdhmm.experiments.references import METHODS, format_references, run_references

    res = run_references(data_dir, seeds=1, names=("reach_target",))
    assert set(res.counts) == {("reach_target", "easy"), ("reach_target", "hard")}
    for row in res.counts.values():
        assert set(row) == set(METHODS)
        assert all(t == 9 and 0 <= r <= 9 for r, t in row.values())
    # the near distractor fools "nearest the end" on the hard placement only
    assert res.counts[("reach_target", "easy")]["nearest the end"] == (9, 9)
    text = format_references(res)
    assert "| reach_target | hard |" in text and "end-offset oracle" in text
