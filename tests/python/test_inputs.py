"""The input side: special files, symbolic links, size limits, duplicate JSON
keys, ASCII digits, bounded generation and coordinates (docs/dataset_format.md,
"Reading files"; rpdhmm.limits). The bad-input suite (tests/python/badinput.py,
categories special-files, resource-bounds, unicode-digits, duplicate-keys and
magnitudes) has the case-by-case refusals; these tests cover what a case
cannot: the limits as settings, documentation, argparse exits, the helpers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rpdhmm
from rpdhmm import _inputs, cli, limits
from rpdhmm.data import DataError

HERE = Path(__file__).resolve().parent


@pytest.fixture()
def hmm():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(40, 6))
    return rpdhmm.LeftToRightHMM(3, n_iter=3).fit(X, [20, 20])


# --------------------------------------------------------------------------- files


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    """In a child interpreter with a timeout: a loader that opens the FIFO
    would wait for a writer that never comes."""
    fifo = tmp_path / "scene.json"
    os.mkfifo(fifo)
    code = ("import rpdhmm, sys\n"
            "try:\n    rpdhmm.load_scene(sys.argv[1])\n"
            "except rpdhmm.DataError as e:\n    print(e)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(fifo)], capture_output=True,
                          text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "FIFO" in proc.stdout and "scene.json" in proc.stdout


def test_the_size_limit_is_read_at_each_call(tmp_path, monkeypatch):
    path = tmp_path / "t.csv"
    path.write_text("x,y\n1,2\n3,4\n", encoding="utf-8")
    assert rpdhmm.read_trajectory_csv(path).shape == (2, 2)
    monkeypatch.setattr(limits, "MAX_INPUT_BYTES", 10)
    with pytest.raises(DataError, match=r"at most 10 bytes \(rpdhmm.limits.MAX_INPUT_BYTES\), "
                                        r"got 12 bytes"):
        rpdhmm.read_trajectory_csv(path)


def test_a_file_that_grows_past_the_limit_while_read_is_refused(tmp_path, monkeypatch):
    """The read itself is bounded (files in /proc report size 0)."""
    path = tmp_path / "m.json"
    path.write_text("{}", encoding="utf-8")
    real_fstat = os.fstat

    def grown(fd):  # the size seen at the stat, then the file has grown
        path.write_text("[" + "0," * 100 + "0]", encoding="utf-8")
        return real_fstat(fd)

    monkeypatch.setattr(limits, "MAX_INPUT_BYTES", 50)
    monkeypatch.setattr(_inputs.os, "fstat", grown)
    with pytest.raises(_inputs.InputFileError, match="more than 50 bytes"):
        _inputs.read_bytes(path, "model")


def test_read_text_translates_line_ends_as_text_mode(tmp_path):
    path = tmp_path / "a.txt"
    path.write_bytes(b"a\r\nb\rc\n")
    assert _inputs.read_text(path, "text") == "a\nb\nc\n"


def test_links_named_on_the_command_line_are_read_through(tmp_path, hmm):
    """A model and a scene given as symbolic links to regular files work."""
    model = rpdhmm.Model([rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS)])
    model.save(tmp_path / "real-model.json")
    scene = rpdhmm.Scene({"cup": [250.0, 60.0], "box": [110.0, 75.0]})
    rpdhmm.save_scene(tmp_path / "real-scene.json", scene)
    (tmp_path / "m.json").symlink_to(tmp_path / "real-model.json")
    (tmp_path / "s.json").symlink_to(tmp_path / "real-scene.json")
    assert cli.main(["generate", str(tmp_path / "m.json"), "--scene", str(tmp_path / "s.json"),
                     "--verb", "raise", "--trajector", "cup", "--reference", "box", "-q",
                     "-o", str(tmp_path / "t.csv")]) == 0
    assert rpdhmm.read_trajectory_csv(tmp_path / "t.csv").shape[1] == 2


def test_json_duplicate_keys_name_the_path():
    with pytest.raises(_inputs.DuplicateKeyError) as info:
        _inputs.loads_json('{"a": [{"b": 1}, {"c": {"d": 1, "d": 2}}]}')
    assert info.value.field == "a[1].c.d" and info.value.key == "d"
    assert _inputs.loads_json('{"a": {"a": 1}}') == {"a": {"a": 1}}


def test_a_duplicated_type_no_longer_changes_the_verb(tmp_path, hmm):
    """Before, the last "type" won: a C1 verb became C3 without a word."""
    model = rpdhmm.Model([rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS)])
    path = tmp_path / "m.json"
    model.save(path)
    path.write_text(path.read_text().replace('"type": "C1"', '"type": "C1", "type": "C3"'))
    with pytest.raises(rpdhmm.ModelFormatError, match=r"verbs\[0\]\.type.*twice"):
        rpdhmm.Model.load(path)


# --------------------------------------------------------------------------- numbers


@pytest.mark.parametrize("text", ["\u0663", "\uff13", "\u0969", "3\u0660", "1_0", "0x3", "3.0",
                                  "", "+", "\U0001d7d1"])
def test_parse_int_refuses_everything_but_ascii_digits(text):
    with pytest.raises(ValueError, match="digits 0-9"):
        _inputs.parse_int(text)


@pytest.mark.parametrize(("text", "value"), [("3", 3), (" 12 ", 12), ("-4", -4), ("+7", 7),
                                             ("0018446744073709551615", 2**64 - 1)])
def test_parse_int_reads_ascii_integers(text, value):
    assert _inputs.parse_int(text) == value


# The unknown option after the number ends a run that (wrongly) accepted it
# at once, instead of running the whole experiment.


@pytest.mark.parametrize("command", ["paper", "baselines"])
def test_module_command_lines_refuse_non_ascii_seeds(command, capsys):
    from rpdhmm.experiments.__main__ import main

    with pytest.raises(SystemExit) as info:
        main([command, "--seed", "\u0663", "--no-such-option"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--seed" in err and "digits 0-9" in err and "Traceback" not in err


def test_harness_jobs_refuse_full_width_digits(capsys):
    from rpdhmm.experiments.__main__ import main

    with pytest.raises(SystemExit) as info:
        main(["baselines", "--jobs", "\uff12", "--no-such-option"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "--jobs" in err and "digits 0-9" in err


def test_csv_error_names_the_non_ascii_digit(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("x,y\n1,2\n\u0661,2\n", encoding="utf-8")
    with pytest.raises(DataError, match=r"line 3: .*digits 0-9.*U\+0661"):
        rpdhmm.read_trajectory_csv(path)


# --------------------------------------------------------------------------- generation


def test_generation_checks_its_length_before_allocating(hmm, monkeypatch):
    """With the limit lowered to 10 frames, a 22-frame verb is refused; the
    check is the limit's, read at the call."""
    verb = rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS)
    scene = rpdhmm.Scene({"cup": [250.0, 60.0], "box": [110.0, 75.0]})
    frames = len(verb.generate(scene, "cup", "box").trajectory)
    monkeypatch.setattr(limits, "MAX_GENERATED_FRAMES", frames - 1)
    with pytest.raises(ValueError, match=rf"at most {frames - 1} frames.*got {frames} frames"):
        verb.generate(scene, "cup", "box")
    monkeypatch.setattr(limits, "MAX_GENERATED_FRAMES", frames)
    monkeypatch.setattr(limits, "MAX_SAMPLED_FRAMES", 3 * frames)
    assert verb.generate(scene, "cup", "box", samples=3).samples.shape[0] == 3
    with pytest.raises(ValueError, match="at most 3 samples"):
        verb.generate(scene, "cup", "box", samples=4)


def test_inspect_marks_durations_beyond_the_limit(tmp_path, hmm, capsys):
    hmm.durations_ = np.array([1e7, 1e7, 1e7])
    path = tmp_path / "m.json"
    rpdhmm.Model([rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS)]).save(path)
    assert cli.main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "30000002 (over the limit 100000)" in out and "10000000 10000000 10000000" in out


# --------------------------------------------------------------------------- documentation


def test_predict_documents_the_state_minus_one(hmm):
    """A state that never leaves makes the end unreachable: every frame of
    that sequence gets -1, the other sequence keeps its path."""
    stuck = rpdhmm.LeftToRightHMM.from_params(
        np.zeros((3, 2)), np.stack([np.eye(2)] * 3),
        np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]))
    X = np.random.default_rng(0).normal(size=(10, 2))
    assert stuck.predict(X).tolist() == [-1] * 10
    far = rpdhmm.LeftToRightHMM.from_params(
        np.zeros((3, 2)), np.stack([np.eye(2)] * 3),
        np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]))
    X2 = X.copy()
    X2[4] = 1e200
    states = far.predict(np.vstack([X, X2]), [10, 10])
    assert states[10:].tolist() == [-1] * 10 and (states[:10] >= 0).all()
    for method in (rpdhmm.LeftToRightHMM.predict, rpdhmm.LeftToRightHMM.decode):
        assert "-1" in method.__doc__ and "-inf" in method.__doc__


def test_the_limits_are_documented():
    text = (HERE.parents[1] / "docs" / "dataset_format.md").read_text(encoding="utf-8")
    for name in limits.__all__:
        assert f"`{name}`" in text, name
        assert name in limits.__doc__, name


# --------------------------------------------------------------------------- calibration


_PLANE = {"format": "rpdhmm.calibration", "version": 1, "kind": "plane",
          "scale_m_per_px": 0.0015, "origin_m": [0.42, 0.24, 0.1],
          "image_x_axis": [0.0, -1.0, 0.0], "image_y_axis": [1.0, 0.0, 0.0],
          "image_size_px": [320.0, 240.0]}


@pytest.mark.parametrize(("field", "value", "names"), [
    ("scale_m_per_px", -1.0, "field 'scale_m_per_px': expected"),
    ("scale_m_per_px", "1", "field 'scale_m_per_px': expected"),
    ("origin_m", [0.0, 1.0], "field 'origin_m': expected"),
    ("origin_m", 1.0, "field 'origin_m': expected"),
    ("image_x_axis", [0.0, -2.0, 0.0], "field 'image_x_axis': expected"),
    ("image_y_axis", [0.0, -1.0, 0.0],
     "field 'image_x_axis': expected an axis orthogonal to 'image_y_axis'"),
    ("image_size_px", [320.0, -1.0], "field 'image_size_px': expected"),
    ("matrix", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1]],
     "field 'matrix': expected"),
])
def test_calibration_errors_use_the_json_names(tmp_path, field, value, names):
    pytest.importorskip("pinocchio")
    from rpdhmm import robot

    doc = dict(_PLANE)
    if field == "matrix":
        doc = {"format": "rpdhmm.calibration", "version": 1, "kind": "transform"}
    doc[field] = value
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises((ValueError, TypeError)) as info:
        robot.load_calibration(path)
    assert str(info.value).startswith(f"{path}: {names}"), str(info.value)
