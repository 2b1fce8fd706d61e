"""The model file (Model.save / Model.load): damaged and hand-edited files are
refused with ModelFormatError naming the file and the field."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import rpdhmm
from rpdhmm import ModelFormatError


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, 30)
    traj = np.stack([10 + 50 * s, 20 + 30 * np.sin(3 * s)], 1) + 0.1 * rng.normal(size=(30, 2))
    X = rpdhmm.features(traj)
    hmm = rpdhmm.LeftToRightHMM(3, n_iter=3).fit(X, [14, 14])
    return rpdhmm.Model([rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS)])


def _write(tmp_path, model, edit):
    doc = model.to_dict()
    out = edit(doc)
    path = tmp_path / "model.json"
    path.write_text(out if isinstance(out, str) else json.dumps(doc))
    return path


def _hmm(doc):
    return doc["verbs"][0]["hmm"]


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda d: _hmm(d).update(params=[1, 2]), "verbs[0]: missing or malformed"),
        (lambda d: d["verbs"][0].update(training=[1, 2]), "field 'training'"),
        (lambda d: _hmm(d).update(durations=[-1.0, 2.0, 3.0]), "field 'durations'"),
        (lambda d: _hmm(d).update(durations=[math.nan, 2.0, 3.0]), "field 'durations'"),
        (lambda d: d["verbs"][0].update(windows=[[1.0]] * 4), "field 'windows'"),
        (lambda d: json.dumps(d).replace(f'"version": {d["version"]}',
                                         f'"version": {d["version"]}' + "0" * 5000, 1),
         "not a JSON model file"),
        (lambda d: json.dumps(d).replace(json.dumps(_hmm(d)["means"][0][0]),
                                         "1" + "0" * 400, 1), "verbs[0]"),
        (lambda d: "[" * 100000 + "]" * 100000, "nested too deeply"),
    ],
    ids=["params-list", "training-list", "negative-durations", "nan-durations",
         "windows-mismatch", "5000-digit-int", "int-beyond-float", "deep-nesting"],
)
def test_damaged_files_are_refused(tmp_path, model, edit, words):
    path = _write(tmp_path, model, edit)
    with pytest.raises(ModelFormatError) as info:
        rpdhmm.Model.load(path)
    assert words in str(info.value) and str(path) in str(info.value)


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(ModelFormatError, match="a directory"):
        rpdhmm.Model.load(tmp_path)


def test_huge_durations_are_refused_when_generating(tmp_path, model):
    # Durations near 2^63 wrapped the state-sequence length around and the
    # expansion wrote past its buffer (heap corruption, an abort); the kernel
    # now checks the total. The bad-input suite runs this in a subprocess too.
    path = _write(tmp_path, model, lambda d: _hmm(d).update(durations=[4.6e18] * 3))
    loaded = rpdhmm.Model.load(path)
    scene = rpdhmm.Scene({"cup": [250.0, 60.0], "box": [110.0, 75.0]})
    with pytest.raises(ValueError, match="durations"):
        loaded.generate(scene, "raise", "cup", "box")
