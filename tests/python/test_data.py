"""Data model and dataset files: exact round trips and every validation error path."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpdhmm.data import (
    DataError,
    DataTypeError,
    Demonstration,
    GenerationRequest,
    GroundTruth,
    Scene,
    load_dataset,
    load_ground_truth,
    load_scene,
    read_trajectory_csv,
    save_dataset,
    save_ground_truth,
    save_scene,
    take_per_verb,
    write_trajectory_csv,
)
from rpdhmm.data import files as data_files

AWKWARD = [
    0.1 + 0.2,
    -0.0,
    1e-300,
    5e-324,
    1.7976931348623157e308,
    -123456.789012345678,
    1 / 3,
    2.0**-40,
]


def make_demo(demo_id="d1", verb="place-on", m=2, T=5, seed=0, extra=None):
    rng = np.random.default_rng(seed)
    traj = rng.normal(100.0, 30.0, size=(T, m))
    objects = {
        "box": rng.normal(100.0, 30.0, size=m).tolist(),
        "cup": rng.normal(100.0, 30.0, size=m).tolist(),
    }
    if extra:
        objects.update(extra)
    center = None if m == 2 else [160.0, 120.0, 0.0]
    return Demonstration(verb, "toy", traj, Scene(objects, center), id=demo_id)


def write_manifest(root: Path, entries, **top):
    doc = {"format": "rpdhmm-dataset", "version": 1, "demonstrations": entries, **top}
    root.mkdir(parents=True, exist_ok=True)
    (root / "manifest.json").write_text(json.dumps(doc))


def good_dataset(root: Path):
    """A small valid dataset written by hand: two demonstrations."""
    (root / "traj").mkdir(parents=True)
    (root / "traj" / "a.csv").write_text("x,y\n10,20\n11,22.5\n12,25\n")
    (root / "traj" / "b.csv").write_text("x,y\n50,60\n49,61\n")
    entries = [
        {
            "id": "a",
            "verb": "raise",
            "trajector": "t",
            "objects": {"t": [10, 20], "l": [80, 40]},
            "center": [160, 120],
            "trajectory": "traj/a.csv",
        },
        {
            "id": "b",
            "verb": "raise",
            "trajector": "t",
            "objects": {"l": [30, 40]},
            "trajectory": "traj/b.csv",
        },
    ]
    write_manifest(root, entries)
    return entries


def assert_names(err: pytest.ExceptionInfo, *parts: str):
    msg = str(err.value)
    for p in parts:
        assert p in msg, f"{p!r} not in {msg!r}"


# --------------------------------------------------------------------------- model


def test_scene_defaults_and_readonly():
    s = Scene({"a": [1, 2], "b": (3.5, 4)})
    assert s.m == 2 and s.ids == ("a", "b") and len(s) == 2 and "a" in s
    np.testing.assert_array_equal(s.center, [160.0, 120.0])
    assert s["b"].dtype == np.float64
    with pytest.raises(ValueError):
        s["a"][0] = 7.0
    with pytest.raises(TypeError):
        s.objects["c"] = np.zeros(2)
    with pytest.raises(KeyError, match="'zz'"):
        s["zz"]
    s3 = Scene({"a": [1, 2, 3]}, center=[0, 0, 0])
    assert s3.m == 3


def test_demonstration_trajector_convention():
    traj = np.array([[10.0, 20.0], [11.0, 21.0]])
    d = Demonstration("raise", "t", traj, Scene({"l": [50, 50]}), id="d")
    np.testing.assert_array_equal(d.scene["t"], traj[0])
    assert list(d.static_objects) == ["l"]
    cands = d.reference_candidates()
    assert list(cands) == ["l", "x0", "center"]
    np.testing.assert_array_equal(cands["x0"], traj[0])
    np.testing.assert_array_equal(d.reference_point("center"), [160, 120])
    # Listed with a rounding difference: snapped to x(0).
    d2 = Demonstration("raise", "t", traj, Scene({"t": [10.0 + 1e-9, 20.0], "l": [50, 50]}))
    assert d2.scene["t"][0] == 10.0
    assert d.T == 2 and d.m == 2
    traj_copy = traj.copy()
    traj[0, 0] = 99.0  # the demonstration holds its own copy
    assert d.trajectory[0, 0] == traj_copy[0, 0]


@pytest.mark.parametrize(
    "kwargs, exc, parts",
    [
        (dict(objects={}), DataError, ["Scene", "objects", "at least one"]),
        (dict(objects=[1, 2]), DataTypeError, ["Scene", "objects", "mapping"]),
        (
            dict(objects={"a": [1, 2], "b": [1, 2, 3]}),
            DataError,
            ["Scene", "objects.b", "2 finite numbers"],
        ),
        (dict(objects={"a": "12"}), DataTypeError, ["Scene", "objects.a"]),
        (dict(objects={"a": [1, float("nan")]}), DataError, ["Scene", "objects.a", "finite"]),
        (dict(objects={"a": [True, 2]}), DataTypeError, ["Scene", "objects.a"]),
        (dict(objects={"x0": [1, 2]}), DataError, ["Scene", "objects", "reserved"]),
        (dict(objects={"": [1, 2]}), DataError, ["Scene", "objects", "non-empty"]),
        (dict(objects={3: [1, 2]}), DataTypeError, ["Scene", "objects", "string"]),
        (dict(objects={"a": [1, 2, 3]}), DataError, ["Scene", "center", "m = 3"]),
        (dict(objects={"a": [1, 2]}, center=[1, 2, 3]), DataError, ["Scene", "center", "2 finite"]),
        (dict(objects={"a": [1, 2, 3, 4]}), DataError, ["Scene", "objects.a", "2 or 3"]),
    ],
)
def test_scene_errors(kwargs, exc, parts):
    with pytest.raises(exc) as err:
        Scene(**kwargs)
    assert_names(err, *parts)
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize(
    "change, exc, parts",
    [
        (dict(trajectory=np.zeros((0, 2))), DataError, ["'d7'", "trajectory", "T >= 1"]),
        (dict(trajectory=np.zeros((3, 3))), DataError, ["'d7'", "trajectory", "T x 2"]),
        (dict(trajectory=np.zeros(3)), DataError, ["'d7'", "trajectory", "shape (3,)"]),
        (dict(trajectory="abc"), DataTypeError, ["'d7'", "trajectory"]),
        (dict(trajectory=np.array([["a", "b"]])), DataTypeError, ["'d7'", "trajectory", "dtype"]),
        (
            dict(trajectory=np.array([[1.0, 2.0], [np.inf, 0.0]])),
            DataError,
            ["'d7'", "trajectory", "inf at frame 1, axis 0"],
        ),
        (dict(verb=""), DataError, ["'d7'", "verb"]),
        (dict(verb=5), DataTypeError, ["'d7'", "verb"]),
        (dict(trajector="center"), DataError, ["'d7'", "trajector", "reserved"]),
        (dict(scene={"a": [1, 2]}), DataTypeError, ["'d7'", "scene", "Scene"]),
        (dict(scene=Scene({"t": [50.0, 50.0]})), DataError, ["'d7'", "objects.t", "x(0)"]),
        (dict(id=" d7"), DataError, ["Demonstration", "id"]),
    ],
)
def test_demonstration_errors(change, exc, parts):
    kwargs = dict(
        verb="raise", trajector="t", trajectory=np.ones((3, 2)), scene=Scene({"l": [5, 5]}), id="d7"
    )
    kwargs.update(change)
    with pytest.raises(exc) as err:
        Demonstration(**kwargs)
    assert_names(err, *parts)
    if "id" not in change:
        assert err.value.demonstration == "d7"


def test_generation_request_and_ground_truth():
    s = Scene({"t": [1, 2], "l": [3, 4]})
    r = GenerationRequest("place-on", s, "t", "l", id="r1")
    np.testing.assert_array_equal(r.reference_point, [3, 4])
    np.testing.assert_array_equal(r.x_traj, [1, 2])
    assert GenerationRequest("raise", s, "t").reference_point is None
    np.testing.assert_array_equal(GenerationRequest("raise", s, "t", "x0").reference_point, [1, 2])
    with pytest.raises(DataError) as err:
        GenerationRequest("place-on", s, "t", "t", id="r1")
    assert_names(err, "'r1'", "reference", "'l'")
    with pytest.raises(DataError) as err:
        GenerationRequest("place-on", s, "nope", id="r2")
    assert_names(err, "'r2'", "trajector")
    assert tuple(GroundTruth("C1", "l")) == ("C1", "l")
    for args, field in [
        (("C9", "l"), "type"),
        (("C3", "l"), "reference"),
        (("C4", "x0"), "reference"),
        (("C1", "x0"), "reference"),
        (("C2", "x0"), "reference"),
        (("C1", ""), "reference"),
    ]:
        with pytest.raises(DataError) as err:
            GroundTruth(*args)
        assert_names(err, "GroundTruth", field)
    GroundTruth("C2", "center")


def test_take_per_verb():
    demos = [make_demo(f"{v}{i}", verb=v, seed=i) for i in range(4) for v in ("a", "b")]
    got = take_per_verb(demos, 2)
    assert [d.id for d in got] == ["a0", "b0", "a1", "b1"]
    with pytest.raises(ValueError, match="'n'"):
        take_per_verb(demos, 0)


# --------------------------------------------------------------------------- round trips


@pytest.mark.parametrize("m", [2, 3])
def test_dataset_round_trip_exact(tmp_path, m):
    demos = [make_demo(f"d{i}", m=m, T=3 + i, seed=i) for i in range(4)]
    awk = np.array(AWKWARD[: 2 * m]).reshape(2, m)
    demos.append(
        Demonstration(
            "rotate",
            "toy",
            awk,
            Scene({"o": AWKWARD[-m:]}, None if m == 2 else AWKWARD[:m]),
            id="weird id/with slash",
        )
    )
    truth = {"d0": GroundTruth("C1", "box"), "d1": GroundTruth("C3", "x0")}
    save_dataset(tmp_path / "ds", demos, ground_truth=truth)
    back = load_dataset(tmp_path / "ds")
    assert back == demos
    for a, b in zip(back, demos):
        assert a.trajectory.tobytes() == b.trajectory.tobytes()  # -0.0 and subnormals too
        assert list(a.scene.objects) == list(b.scene.objects)
    assert load_ground_truth(tmp_path / "ds") == truth
    assert sorted(os.listdir(tmp_path)) == ["ds"]  # no temporary leftovers


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=2, max_size=2),
        min_size=1,
        max_size=6,
    )
)
def test_csv_round_trip_property(tmp_path_factory, rows):
    path = tmp_path_factory.mktemp("csv") / "t.csv"
    write_trajectory_csv(path, rows)
    back = read_trajectory_csv(path)
    assert back.tobytes() == np.array(rows, dtype=float).tobytes()


def test_scene_round_trip(tmp_path):
    s = Scene({"b": AWKWARD[:2], "a": AWKWARD[2:4]}, AWKWARD[4:6])
    save_scene(tmp_path / "s.json", s)
    back = load_scene(tmp_path / "s.json")
    assert back == s and back.ids == ("b", "a")
    (tmp_path / "h.json").write_text(
        '{"format": "rpdhmm-scene", "version": 1, "objects": {"a": [1, 2]}}'
    )
    np.testing.assert_array_equal(load_scene(tmp_path / "h.json").center, [160, 120])


def test_hand_written_dataset(tmp_path):
    good_dataset(tmp_path)
    a, b = load_dataset(tmp_path)
    assert a.id == "a" and a.T == 3 and list(a.static_objects) == ["l"]
    np.testing.assert_array_equal(b.scene["t"], [50, 60])  # the trajector may be left out
    np.testing.assert_array_equal(b.center, [160, 120])


def test_docs_example_loads(tmp_path):
    """The example of docs/dataset_format.md, written out file by file, loads."""
    doc = (Path(__file__).resolve().parents[2] / "docs" / "dataset_format.md").read_text()
    blocks = doc.split("```")
    files = {}
    for i in range(1, len(blocks), 2):
        _, _, body = blocks[i].partition("\n")
        first, _, rest = body.partition("\n")
        if first.startswith("# file: "):
            files[first[len("# file: ") :].strip()] = rest
    assert {"manifest.json", "trajectories/lift-1.csv", "ground_truth.json"} <= set(files)
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    demos = load_dataset(tmp_path)
    truth = load_ground_truth(tmp_path)
    assert {d.id for d in demos} >= set(truth)


# --------------------------------------------------------------------------- atomic writes


def test_save_refuses_non_empty_then_overwrites(tmp_path):
    demos = [make_demo("d0")]
    save_dataset(tmp_path / "ds", demos)
    with pytest.raises(FileExistsError, match="overwrite"):
        save_dataset(tmp_path / "ds", [make_demo("d1")])
    assert [d.id for d in load_dataset(tmp_path / "ds")] == ["d0"]
    save_dataset(tmp_path / "ds", [make_demo("d1")], overwrite=True)
    assert [d.id for d in load_dataset(tmp_path / "ds")] == ["d1"]
    assert not (tmp_path / "ds" / "trajectories" / "d0.csv").exists()
    assert sorted(os.listdir(tmp_path)) == ["ds"]


def test_failed_save_leaves_old_dataset(tmp_path, monkeypatch):
    save_dataset(tmp_path / "ds", [make_demo("d0")])
    calls = []

    def exploding(traj, orientation=None):
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        return "x,y\n1.0,2.0\n"

    monkeypatch.setattr(data_files, "_trajectory_csv_text", exploding)
    with pytest.raises(OSError, match="disk full"):
        save_dataset(tmp_path / "ds", [make_demo("e0"), make_demo("e1")], overwrite=True)
    assert [d.id for d in load_dataset(tmp_path / "ds")] == ["d0"]
    assert sorted(os.listdir(tmp_path)) == ["ds"]


def test_failed_atomic_write_keeps_old_file(tmp_path, monkeypatch):
    s = Scene({"a": [1, 2]})
    save_scene(tmp_path / "s.json", s)

    def broken_replace(src, dst):
        raise OSError("replace failed")

    monkeypatch.setattr(data_files.os, "replace", broken_replace)
    with pytest.raises(OSError, match="replace failed"):
        save_scene(tmp_path / "s.json", Scene({"b": [3, 4]}))
    monkeypatch.undo()
    assert load_scene(tmp_path / "s.json") == s
    assert os.listdir(tmp_path) == ["s.json"]


def test_save_input_errors(tmp_path):
    with pytest.raises(DataError, match=r"demos\[0\]\.id"):
        save_dataset(tmp_path / "a", [make_demo(None)])
    with pytest.raises(DataError, match=r"demos\[1\]\.id.*unique"):
        save_dataset(tmp_path / "a", [make_demo("x"), make_demo("x", seed=2)])
    with pytest.raises(DataError, match=r"demos\[1\]\.trajectory.*m = 2"):
        save_dataset(tmp_path / "a", [make_demo("x"), make_demo("y", m=3)])
    with pytest.raises(DataTypeError, match=r"demos\[0\]"):
        save_dataset(tmp_path / "a", ["not a demo"])
    with pytest.raises(DataError) as err:
        save_dataset(
            tmp_path / "a", [make_demo("x")], ground_truth={"x": GroundTruth("C1", "nope")}
        )
    assert_names(err, "'x'", "reference", "box")
    with pytest.raises(DataError) as err:
        save_dataset(tmp_path / "a", [make_demo("x")], ground_truth={"zz": GroundTruth("C3", "x0")})
    assert_names(err, "ground_truth", "'zz'")
    assert not (tmp_path / "a").exists()


def test_save_ground_truth_later(tmp_path):
    save_dataset(tmp_path / "ds", [make_demo("x")])
    with pytest.raises(FileNotFoundError, match="ground truth"):
        load_ground_truth(tmp_path / "ds")
    save_ground_truth(tmp_path / "ds", {"x": ("C2", "cup")})
    assert load_ground_truth(tmp_path / "ds") == {"x": GroundTruth("C2", "cup")}


# --------------------------------------------------------------------------- file validation

MANIFEST_CASES = [
    # (mutation of the hand-written dataset, substrings the message must contain)
    (lambda e, r: e[0].update(verb=""), ["'a'", "verb"]),
    (lambda e, r: e[0].update(verb=3), ["'a'", "verb"]),
    (lambda e, r: e[0].pop("trajector"), ["'a'", "trajector", "no such field"]),
    (lambda e, r: e[0].pop("objects"), ["'a'", "objects"]),
    (lambda e, r: e[0].pop("trajectory"), ["'a'", "trajectory"]),
    (lambda e, r: e[1].update(id="a"), ["'a'", "id", "unique", "#0"]),
    (lambda e, r: e[0].update(id=""), ["#0", "id"]),
    (lambda e, r: e[0].update(colour="red"), ["'a'", "colour", "unknown"]),
    (lambda e, r: e[0].update(objects=[1, 2]), ["'a'", "objects"]),
    (lambda e, r: e[0]["objects"].update(l=[1, 2, 3]), ["'a'", "objects.l", "2 finite numbers"]),
    (lambda e, r: e[0]["objects"].update(l=[1, "2"]), ["'a'", "objects.l"]),
    (lambda e, r: e[0]["objects"].update(l=[1, float("nan")]), ["'a'", "objects.l", "finite"]),
    (lambda e, r: e[0]["objects"].update(x0=[1, 2]), ["'a'", "objects", "reserved"]),
    (lambda e, r: e[0]["objects"].update(t=[10, 21]), ["'a'", "objects.t", "x(0)"]),
    (lambda e, r: e[0].update(center=[1, 2, 3]), ["'a'", "center"]),
    (lambda e, r: e[0].update(center="middle"), ["'a'", "center"]),
    (lambda e, r: e[0].update(trajectory="/etc/passwd"), ["'a'", "trajectory", "relative path"]),
    (lambda e, r: e[0].update(trajectory="../a.csv"), ["'a'", "trajectory", "relative path"]),
    (lambda e, r: e[0].update(trajectory=7), ["'a'", "trajectory"]),
    (lambda e, r: e[0].update(trajectory="traj/missing.csv"), ["'a'", "trajectory", "missing.csv"]),
    (lambda e, r: e.append("junk"), ["#2", "JSON object"]),
]


@pytest.mark.parametrize("case", range(len(MANIFEST_CASES)))
def test_manifest_errors_name_file_demo_field(tmp_path, case):
    mutate, parts = MANIFEST_CASES[case]
    entries = good_dataset(tmp_path)
    mutate(entries, tmp_path)
    write_manifest(tmp_path, entries)
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "manifest.json", *parts)
    assert err.value.file is not None and err.value.file.endswith("manifest.json")


@pytest.mark.parametrize(
    "text, parts",
    [
        ("{not json", ["line 1", "valid JSON"]),
        ('{"format": "other", "version": 1, "demonstrations": []}', ["'format'", "rpdhmm-dataset"]),
        (
            '{"format": "rpdhmm-dataset", "version": 2, "demonstrations": []}',
            ["'version'", "expected 1"],
        ),
        (
            '{"format": "rpdhmm-dataset", "version": 1, "demonstrations": {}}',
            ["'demonstrations'", "list"],
        ),
        (
            '{"format": "rpdhmm-dataset", "version": 1, "demonstrations": [], "windows": [1]}',
            ["'windows'", "unknown"],
        ),
        ("[1, 2]", ["top level"]),
        (
            '{"format": "rpdhmm-dataset", "format": "rpdhmm-dataset", "version": 1, "demonstrations": []}',
            ["'format'", "twice"],
        ),
    ],
)
def test_manifest_file_level_errors(tmp_path, text, parts):
    (tmp_path / "manifest.json").write_text(text)
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "manifest.json", *parts)


def test_duplicate_keys_in_demo_and_objects(tmp_path):
    good_dataset(tmp_path)
    text = (tmp_path / "manifest.json").read_text()
    (tmp_path / "manifest.json").write_text(
        text.replace('"l": [80, 40]', '"l": [80, 40], "l": [81, 40]')
    )
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "manifest.json", "'a'", "objects.l", "unique")
    (tmp_path / "manifest.json").write_text(
        text.replace('"verb": "raise",', '"verb": "raise", "verb": "lift",', 1)
    )
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "manifest.json", "'a'", "'verb'", "twice")


@pytest.mark.parametrize(
    "csv, parts",
    [
        ("", ["header", "empty file"]),
        ("x,y\n", ["at least one frame"]),
        ("a,b\n1,2\n", ["line 1", "header", "'a,b'"]),
        ("x,y,z\n1,2,3\n", ["'x,y'", "m = 2"]),
        ("x,y\n1,2\n3\n", ["line 3", "2 comma-separated"]),
        ("x,y\n1,2\n3,four\n", ["line 3", "'3,four'"]),
        ("x,y\n1,2\nnan,4\n", ["line 3"]),
        ("x,y\n1,2\n1e999,4\n", ["line 3", "finite"]),
        ("x,y\n1,2\n1_0,4\n", ["line 3"]),
    ],
)
def test_csv_errors_name_file_demo_field(tmp_path, csv, parts):
    good_dataset(tmp_path)
    (tmp_path / "traj" / "a.csv").write_text(csv)
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "a.csv", "'a'", "trajectory", *parts)


def test_mixed_dimension_dataset(tmp_path):
    entries = good_dataset(tmp_path)
    (tmp_path / "traj" / "b.csv").write_text("x,y,z\n50,60,1\n")
    entries[1]["objects"] = {"l": [30, 40, 0]}
    entries[1]["center"] = [0, 0, 0]
    write_manifest(tmp_path, entries)
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "manifest.json", "'b'", "m = 2")


def test_csv_columns_must_match_objects(tmp_path):
    good_dataset(tmp_path)
    (tmp_path / "traj" / "b.csv").write_text("x,y,z\n50,60,1\n")
    with pytest.raises(DataError) as err:
        load_dataset(tmp_path)
    assert_names(err, "b.csv", "'b'", "trajectory", "m = 2")


@pytest.mark.parametrize(
    "truth, parts",
    [
        ({"a": {"type": "C9", "reference": "l"}}, ["'a'", "type"]),
        ({"a": {"type": "C1", "reference": "zz"}}, ["'a'", "reference", "'l'"]),
        ({"a": {"type": "C3", "reference": "l"}}, ["'a'", "reference", "'x0'"]),
        ({"q": {"type": "C3", "reference": "x0"}}, ["'q'", "unknown id"]),
        ({"a": {"type": "C3"}}, ["'a'", "exactly the fields"]),
        ([], ["'demonstrations'"]),
    ],
)
def test_ground_truth_errors(tmp_path, truth, parts):
    good_dataset(tmp_path)
    doc = {"format": "rpdhmm-ground-truth", "version": 1, "demonstrations": truth}
    (tmp_path / "ground_truth.json").write_text(json.dumps(doc))
    with pytest.raises(DataError) as err:
        load_ground_truth(tmp_path)
    assert_names(err, "ground_truth.json", *parts)


def test_scene_file_errors(tmp_path):
    p = tmp_path / "s.json"
    p.write_text('{"format": "rpdhmm-scene", "version": 1, "objects": {"a": [1, 2], "b": [1]}}')
    with pytest.raises(DataError) as err:
        load_scene(p)
    assert_names(err, "s.json", "objects.b")
    p.write_text('{"format": "rpdhmm-scene", "version": 1}')
    with pytest.raises(DataError) as err:
        load_scene(p)
    assert_names(err, "s.json", "objects", "no such field")
    p.write_text('{"format": "rpdhmm-scene", "version": 1, "objects": {"a": [1, 2, 3]}}')
    with pytest.raises(DataError) as err:
        load_scene(p)
    assert_names(err, "s.json", "center")
    with pytest.raises(FileNotFoundError, match=r"nope\.json"):
        load_scene(tmp_path / "nope.json")


def test_scenes_and_demonstrations_pickle():
    import pickle

    from rpdhmm.experiments.demonstrator import make_experiment

    demo = make_experiment(0).ta9[0]
    again = pickle.loads(pickle.dumps(demo))
    assert again == demo and again.scene == demo.scene
    assert list(again.scene.objects) == list(demo.scene.objects)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            '{"format": "rpdhmm-scene", "version": 1, "objects": {"a": [1%s, 2]}}' % ("0" * 400),
            "field 'objects.a': expected a position",
        ),
        (
            '{"format": "rpdhmm-scene", "version": 1, "objects": {"a": [%s, 2]}}' % ("1" * 5000),
            "expected valid JSON numbers",
        ),
        ("[" * 100000 + "]" * 100000, "nested too deeply"),
    ],
    ids=["int-beyond-float", "5000-digit-int", "deep-nesting"],
)
def test_scene_loader_refuses_what_json_allows(tmp_path, text, words):
    # Integers beyond the float range raised OverflowError, 5000-digit ones a
    # bare ValueError without the file, deep nesting RecursionError.
    path = tmp_path / "scene.json"
    path.write_text(text)
    with pytest.raises(DataError) as info:
        load_scene(path)
    assert words in str(info.value) and str(path) in str(info.value)


def test_directories_in_place_of_files_are_data_errors(tmp_path):
    root = tmp_path / "ds"
    save_dataset(root, [make_demo("d0")])
    manifest = json.loads((root / "manifest.json").read_text())
    manifest["demonstrations"][0]["trajectory"] = "trajectories"
    (root / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(DataError, match="expected a CSV file, got a directory"):
        load_dataset(root)
    other = tmp_path / "other"
    (other / "manifest.json").mkdir(parents=True)
    with pytest.raises(DataError, match="got a directory"):
        load_dataset(other)
