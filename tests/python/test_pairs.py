"""Verbs with two references (SPEC §11): the learner, the model, its files and the
command line on the demonstrator's place-between and pass-between."""

from __future__ import annotations

import json

import numpy as np
import pytest

import rpdhmm
from rpdhmm import cli
from rpdhmm.data import GenerationRequest, GroundTruth, load_dataset, load_ground_truth, save_scene
from rpdhmm.experiments.demonstrator import (
    PAIR_NATURAL_FRAME,
    PAIR_VERBS,
    make_experiment,
    make_pair_experiment,
)
from rpdhmm.experiments.pairs import format_pairs, run_pairs
from rpdhmm.frames import same_reference
from rpdhmm.learner import LearnerConfig


@pytest.fixture(scope="module")
def experiment():
    return make_pair_experiment(0)


@pytest.fixture(scope="module")
def learned(experiment):
    return rpdhmm.learn(list(experiment.ta9), executor="serial")


def test_the_learner_finds_the_type_and_both_references(experiment, learned):
    _, reports = learned
    for verb in PAIR_VERBS:
        r = reports[verb]
        assert r.chosen_type == PAIR_NATURAL_FRAME[verb], r.type_scores
        truth = [experiment.truth[i].reference for i in r.demonstration_ids]
        assert all(isinstance(x, tuple) and len(x) == 2 for x in r.references)
        assert all(same_reference(a, b) for a, b in zip(r.references, truth))
        # the pair type beats every type of fewer references on held-out
        # demonstrations too (the rule that lets it be chosen)
        s = r.type_scores
        assert s[r.chosen_type].held_out_per_frame > max(
            s[k].held_out_per_frame for k in ("C1", "C2", "C3", "C4"))


def test_the_pair_charge_is_two_references(learned):
    _, reports = learned
    r = reports["place-between"]
    s = r.type_scores["C5"]
    # 2 log |O_R| per demonstration, |O_R| = static objects + x0 + centre
    e = make_pair_experiment(0)
    demos = [d for d in e.ta9 if d.verb == "place-between"]
    frames = sum(d.T - 2 for d in demos)
    charge = sum(2 * np.log(len(d.static_objects) + 2) for d in demos) / frames
    assert s.loglik_per_frame - s.penalised_per_frame == pytest.approx(charge, rel=1e-9)


def test_generation_takes_the_pair_in_either_order(experiment, learned):
    models, _ = learned
    model = rpdhmm.Model(models)
    for d, q in zip(experiment.test, experiment.requests):
        a, b = q.reference
        g = model.generate(q.scene, d.verb, q.trajector, (a, b))
        again = model.generate(q.scene, d.verb, q.trajector, [b, a])
        np.testing.assert_array_equal(g.trajectory, again.trajectory)
        assert g.reference == (a, b)
        # the generated path ends where the verb does: between them
        mid = (q.scene.objects[a] + q.scene.objects[b]) / 2
        if d.verb == "place-between":
            assert np.linalg.norm(g.trajectory[-1] - mid) < 6.0


def test_the_second_reference_is_worth_it():
    res = run_pairs(0, executor="serial")
    for verb in PAIR_VERBS:
        right, total = res.references[verb]
        assert right == total == 9
        kind, one_D = res.one_reference[verb]
        assert kind in ("C1", "C2", "C3", "C4")
        assert res.D[verb] < 0.75 * one_D, (verb, res.D[verb], one_D)
    text = format_pairs(res)
    assert "place-between" in text and "9/9" in text


def test_clearance_keeps_both_references(experiment, learned):
    models, _ = learned
    model = rpdhmm.Model(models)
    q = next(q for q in experiment.requests if q.verb == "place-between")
    g = model.generate(q.scene, "place-between", q.trajector, q.reference, clearance=15.0)
    assert g.trajectory.shape[1] == 2
    with pytest.raises(ValueError, match="radii for objects other than the trajector and the "
                       "reference"):
        model.generate(q.scene, "place-between", q.trajector, q.reference,
                       clearance={q.reference[1]: 10.0})


def test_recognition_names_pairs(experiment, learned):
    models, _ = learned
    model = rpdhmm.Model(models)
    d = next(d for d in experiment.test if d.verb == "pass-between")
    q = next(q for q in experiment.requests if q.id == d.id)
    ranked = model.recognize(d.scene, d.trajectory, d.trajector)
    assert ranked[0].verb == "pass-between"
    assert same_reference(ranked[0].reference, q.reference)
    n_others = len(d.scene.objects) - 1
    assert len(ranked) == 2 * n_others * (n_others - 1) // 2  # every unordered pair, per verb


def test_model_files_of_pair_verbs_are_version_4_and_round_trip(learned, tmp_path):
    models, _ = learned
    model = rpdhmm.Model(models)
    path = tmp_path / "pairs.json"
    model.save(path)
    doc = json.loads(path.read_text())
    assert doc["version"] == 4 <= rpdhmm.model.MODEL_VERSION
    refs = doc["verbs"][0]["training"]["references"]
    assert all(isinstance(r, list) and len(r) == 2 for r in refs)
    again = rpdhmm.Model.load(path)
    for v in PAIR_VERBS:
        assert again[v].type == model[v].type
        assert again[v].training == model[v].training
    # a model of one-reference verbs keeps its older version
    paper, _ = rpdhmm.learn(make_experiment(0).training(4), executor="serial",
                            config=LearnerConfig(state_counts=(6,), types=("C1", "C3")))
    assert rpdhmm.Model(paper).to_dict()["version"] == 2


def test_few_demonstrations_do_not_choose_a_pair():
    # with 2 or 3 demonstrations a pair lines up a one-reference verb by chance
    e = make_experiment(0)
    for L in (2, 3):
        _, reports = rpdhmm.learn(e.training(L), executor="serial")
        for r in reports.values():
            assert rpdhmm.FrameType(r.chosen_type).reference_count < 2, (L, r.verb)
            for pair in ("C5", "C6"):
                err = r.type_scores[pair].error or ""
                assert ("needs at least 4" in err or "fewer than two static" in err), err
    with pytest.raises(ValueError, match="min_pair_demonstrations"):
        LearnerConfig(min_pair_demonstrations=1)


def test_ground_truth_and_requests_hold_pairs(experiment, tmp_path):
    gt = GroundTruth("C6", ["a", "b"])
    assert gt.reference == ("a", "b") and tuple(gt) == ("C6", ("a", "b"))
    for bad in ("a", ["a", "a"], ["a"], ["a", "x0"], 3):
        with pytest.raises(ValueError, match="reference"):
            GroundTruth("C5", bad)
    with pytest.raises(ValueError, match="one id for type C1"):
        GroundTruth("C1", ("a", "b"))
    q = experiment.requests[0]
    assert isinstance(q, GenerationRequest) and q.reference_point.shape == (2, 2)
    with pytest.raises(ValueError, match="a pair of the objects"):
        GenerationRequest(q.verb, q.scene, q.trajector, (q.trajector, q.reference[0]))
    experiment.save(tmp_path / "data")
    truth = load_ground_truth(tmp_path / "data" / "RA-5")
    assert truth == {k: experiment.truth[k] for k in truth}
    assert len(load_dataset(tmp_path / "data" / "TA-9")) == 18
    # a pair naming an object the scene does not have is refused, naming the file
    f = tmp_path / "data" / "RA-5" / "ground_truth.json"
    doc = json.loads(f.read_text())
    first = next(iter(doc["demonstrations"]))
    doc["demonstrations"][first]["reference"] = ["obj1", "ghost"]
    f.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"ground_truth\.json.*a pair of the demonstration's "
                       r"static objects"):
        load_ground_truth(tmp_path / "data" / "RA-5")


def _cli(argv, capsys):
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def test_command_line_trains_and_generates_pairs(experiment, tmp_path, capsys):
    experiment.save(tmp_path / "data")
    model = tmp_path / "m.json"
    code, out, err = _cli(["train", tmp_path / "data" / "TA-9", "-o", model, "--serial"],
                          capsys)
    assert code == 0, err
    assert "9/9" in out and "+" in out
    q = next(q for q in experiment.requests if q.verb == "place-between")
    save_scene(tmp_path / "scene.json", q.scene)
    a, b = q.reference
    base = ["generate", model, "--scene", tmp_path / "scene.json", "--verb", "place-between",
            "--trajector", q.trajector, "-o", tmp_path / "g.csv"]
    code, out, err = _cli([*base, "--reference", f"{a},{b}"], capsys)
    assert code == 0, err
    assert f"relative to {a}+{b}" in err + out
    for ref, words in ((a, "expected two object ids A,B"), (f"{a},{a}", "the same object twice"),
                       (None, "give --reference A,B")):
        code, out, err = _cli(base + ([] if ref is None else ["--reference", ref]), capsys)
        assert code == 2 and words in err and "Traceback" not in err, err
    code, out, err = _cli(["inspect", model], capsys)
    assert code == 0 and "version 4" in out, out
    assert "training references TA-place-between-01:" in out and "+" in out, out


def test_the_held_out_rule_passes_over_a_chance_pair():
    from rpdhmm.learner import TypeScore, _choose

    def scores(**held_out_and_penalised):
        return {k: TypeScore(k, p, p, [], held_out_per_frame=h)
                for k, (p, h) in held_out_and_penalised.items()}

    # the most likely type has two references but C3 predicts held-out demonstrations
    # better: the most likely type with fewer references (C2) is chosen
    assert _choose(scores(C2=(-8.0, -300.0), C3=(-9.8, -25.0), C6=(-7.8, -58.0))) == "C2"
    # it predicts them better than every type with fewer: chosen
    assert _choose(scores(C2=(-8.0, -300.0), C3=(-9.8, -25.0), C6=(-7.8, -20.0))) == "C6"
    # a second pair type below the first that passes the test is chosen before C2
    assert _choose(scores(C2=(-8.0, -30.0), C5=(-7.9, -10.0), C6=(-7.8, -58.0))) == "C5"
    # only pair types: the most likely
    assert _choose(scores(C5=(-7.9, -10.0), C6=(-7.8, -58.0))) == "C6"


def test_model_files_refuse_references_that_do_not_fit_the_type(learned, tmp_path):
    models, _ = learned
    doc = rpdhmm.Model(models).to_dict()
    cases = {
        "pairs as names": (lambda d: d["verbs"][0]["training"].__setitem__(
            "references", ["obj1"] * 9), "expected pairs of two different object ids"),
        "a pair of one object": (lambda d: d["verbs"][0]["training"].__setitem__(
            "references", [["obj1", "obj1"]] * 9), "expected pairs of two different"),
        "an older version": (lambda d: d.__setitem__("version", 3),
                             "expected 4 or more for a verb of type C5"),
    }
    for name, (change, words) in cases.items():
        d = json.loads(json.dumps(doc))
        change(d)
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(d))
        with pytest.raises(rpdhmm.model.ModelFormatError, match=words):
            rpdhmm.Model.load(path)


def test_a_degenerate_pair_is_refused_naming_the_reference(learned):
    models, _ = learned
    scene = rpdhmm.Scene({"t": [10.0, 10.0], "a": [100.0, 100.0], "b": [100.0, 100.0]})
    with pytest.raises(ValueError, match=r"rpdhmm\.generate: argument 'reference': expected "
                       r"two landmarks that define a C6 frame, got \('a', 'b'\): the two "
                       r"references coincide"):
        models["pass-between"].generate(scene, "t", ("a", "b"))
