"""Fuzzing of the file loaders with hypothesis: valid files mutated at random,
in their structure (any value anywhere in the JSON replaced by any JSON value,
keys dropped or repeated) and in their bytes (truncated, flipped, inserted,
deleted), then loaded. A loader may accept the file or refuse it with its
documented exception (DataError / ModelFormatError / ValueError, TypeError,
FileNotFoundError for a file that is not there); anything else, or an input
that takes longer than the deadline, is a finding.

Bounded in time for CI: ``RPDHMM_FUZZ_EXAMPLES`` inputs per loader (default
150). A longer campaign: ``RPDHMM_FUZZ_EXAMPLES=5000 RPDHMM_FUZZ_RANDOM=1
pytest tests/python/test_fuzz_loaders.py`` (random instead of derandomized
inputs). The inputs tried and the time are recorded for docs/reliability.md.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reliability_stats import Counter

import rpdhmm

EXAMPLES = int(os.environ.get("RPDHMM_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=5000,
                derandomize=not os.environ.get("RPDHMM_FUZZ_RANDOM"),
                suppress_health_check=list(HealthCheck), database=None)

#: what a loader may raise for bad input
DOCUMENTED = (ValueError, TypeError, FileNotFoundError)


# --------------------------------------------------------------------------- valid seeds


def _seed_files(root: Path) -> dict[str, bytes]:
    """Valid files written by the library itself."""
    rng = np.random.default_rng(11)
    s = np.linspace(0.0, 1.0, 25)
    traj = np.stack([100 + 40 * s, 60 + 30 * np.sin(3 * s)], 1) + 0.1 * rng.normal(size=(25, 2))
    demos = [rpdhmm.Demonstration("raise", "cup", traj, rpdhmm.Scene({"box": [110.0, 75.0]}),
                                  id="d1"),
             rpdhmm.Demonstration("raise", "cup", traj[::-1].copy(),
                                  rpdhmm.Scene({"box": [10.0, 20.0], "ball": [5.0, 5.0]}),
                                  id="d2")]
    ds = root / "ds"
    rpdhmm.save_dataset(ds, demos, ground_truth={"d1": rpdhmm.GroundTruth("C1", "box")})
    hmm = rpdhmm.LeftToRightHMM(3, n_iter=3).fit(rpdhmm.features(traj), [12, 11])
    model = rpdhmm.Model([rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS,
                                           {"references": ["box", "box"]})])
    model.save(root / "model.json")
    hmm.save(root / "hmm.npz")
    rpdhmm.save_scene(root / "scene.json", demos[1].scene)
    return {
        "manifest": (ds / "manifest.json").read_bytes(),
        "csv": (ds / "trajectories" / "d1.csv").read_bytes(),
        "csv2": (ds / "trajectories" / "d2.csv").read_bytes(),
        "ground_truth": (ds / "ground_truth.json").read_bytes(),
        "model": (root / "model.json").read_bytes(),
        "hmm": (root / "hmm.npz").read_bytes(),
        "scene": (root / "scene.json").read_bytes(),
    }


@pytest.fixture(scope="module")
def seeds():
    with tempfile.TemporaryDirectory() as d:
        yield _seed_files(Path(d))


@pytest.fixture(scope="module")
def counters():
    made: dict[str, Counter] = {}

    def get(name: str) -> Counter:
        return made.setdefault(name, Counter("fuzz", name))

    yield get
    for c in made.values():
        c.extra["outcomes"] = dict(sorted(c.extra.get("outcomes", {}).items()))
        c.write()


def _outcome(counter: Counter, load) -> None:
    """Run ``load``; count how it ended; fail on an undocumented exception."""
    counter.tick()
    outcomes = counter.extra.setdefault("outcomes", {})
    try:
        load()
        kind = "accepted"
    except DOCUMENTED as err:
        kind = type(err).__name__
        assert str(err), "an exception without a message"
    outcomes[kind] = outcomes.get(kind, 0) + 1


# --------------------------------------------------------------------------- mutations

json_values = st.recursive(
    st.none() | st.booleans()
    | st.integers(-(2**70), 2**70) | st.sampled_from([0, 1, -1, 2**63, 10**400])
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12) | st.sampled_from(["x0", "center", "C1", "C2", "../x.csv", "", " a"]),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                               max_size=4),
    max_leaves=12,
)


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


def _set(doc, path, value):
    if not path:
        return value
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return doc


def _delete(doc, path):
    if not path:
        return doc
    node = doc
    for k in path[:-1]:
        node = node[k]
    del node[path[-1]]
    return doc


@st.composite
def mutated_json(draw, text: bytes) -> bytes:
    doc = json.loads(text)
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "replace", "delete", "duplicate-key"]))
        if op == "replace":
            doc = _set(doc, path, draw(json_values))
        elif op == "delete" and path:
            doc = _delete(doc, path)
    out = json.dumps(doc, allow_nan=True)
    if draw(st.booleans()):
        # a key written twice: {"a": 1, "a": 2}
        keys = [k for p in _paths(doc) for k in p[-1:] if isinstance(k, str)]
        if keys:
            k = json.dumps(draw(st.sampled_from(keys)))
            out = out.replace(f"{k}: ", f"{k}: null, {k}: ", 1)
    return out.encode("utf-8", "surrogatepass")


@st.composite
def mutated_bytes(draw, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "flip", "insert", "delete", "splice"]))
        pos = draw(st.integers(0, max(0, len(b) - 1))) if b else 0
        if op == "truncate":
            del b[pos:]
        elif op == "flip" and b:
            b[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            b[pos:pos] = draw(st.binary(min_size=1, max_size=8)
                              | st.sampled_from([b"NaN", b"1e999", b'"', b"\x00", b"[", b"}",
                                                 b",", b"\xff\xfe"]))
        elif op == "delete":
            del b[pos:pos + draw(st.integers(1, 16))]
        elif op == "splice":
            n = draw(st.integers(1, 32))
            b[pos:pos] = b[max(0, pos - n):pos]
    return bytes(b)


def _json_or_bytes(text: bytes):
    return st.one_of(mutated_json(text), mutated_bytes(text))


# --------------------------------------------------------------------------- targets


@FUZZ
@given(st.data())
def test_fuzz_dataset_manifest(seeds, counters, tmp_path_factory, data):
    root = tmp_path_factory.mktemp("ds")
    (root / "trajectories").mkdir()
    (root / "trajectories" / "d1.csv").write_bytes(seeds["csv"])
    (root / "trajectories" / "d2.csv").write_bytes(seeds["csv2"])
    (root / "manifest.json").write_bytes(data.draw(_json_or_bytes(seeds["manifest"])))
    _outcome(counters("dataset manifest (load_dataset)"), lambda: rpdhmm.load_dataset(root))


@st.composite
def csv_texts(draw, seed: bytes) -> bytes:
    if draw(st.booleans()):
        return draw(mutated_bytes(seed))
    header = draw(st.sampled_from(["x,y", "x,y,z", "y,x", "x", "", "\ufeffx,y", "x ,y"]))
    cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                     st.integers(-(10**30), 10**30).map(str),
                     st.sampled_from(["", "nan", "inf", "1e400", "0x1", "1_0", "+.5", "-", "1e",
                                      " 3 ", "1,5", "٣"]),
                     st.text(max_size=4))
    rows = draw(st.lists(st.lists(cell, min_size=0, max_size=4), max_size=6))
    end = draw(st.sampled_from(["\n", "\r\n", "\r", ""]))
    return (end.join([header] + [",".join(r) for r in rows]) + end).encode("utf-8",
                                                                         "surrogatepass")


@FUZZ
@given(st.data())
def test_fuzz_trajectory_csv(seeds, counters, tmp_path_factory, data):
    root = tmp_path_factory.mktemp("csv")
    path = root / "t.csv"
    path.write_bytes(data.draw(csv_texts(seeds["csv"])))
    m = data.draw(st.sampled_from([None, 2, 3]))
    _outcome(counters("trajectory CSV (read_trajectory_csv)"),
             lambda: rpdhmm.read_trajectory_csv(path, m=m, demonstration="d"))


@FUZZ
@given(st.data())
def test_fuzz_scene_and_ground_truth(seeds, counters, tmp_path_factory, data):
    root = tmp_path_factory.mktemp("sc")
    path = root / "scene.json"
    path.write_bytes(data.draw(_json_or_bytes(seeds["scene"])))
    _outcome(counters("scene file (load_scene)"), lambda: rpdhmm.load_scene(path))
    ds = root / "ds"
    (ds / "trajectories").mkdir(parents=True)
    (ds / "trajectories" / "d1.csv").write_bytes(seeds["csv"])
    (ds / "trajectories" / "d2.csv").write_bytes(seeds["csv2"])
    (ds / "manifest.json").write_bytes(seeds["manifest"])
    (ds / "ground_truth.json").write_bytes(data.draw(_json_or_bytes(seeds["ground_truth"])))
    _outcome(counters("ground truth (load_ground_truth)"), lambda: rpdhmm.load_ground_truth(ds))


@FUZZ
@given(st.data())
def test_fuzz_model_file(seeds, counters, tmp_path_factory, data):
    path = tmp_path_factory.mktemp("model") / "model.json"
    path.write_bytes(data.draw(_json_or_bytes(seeds["model"])))

    def load_and_use():
        model = rpdhmm.Model.load(path)
        # a model that loads must also generate or refuse clearly
        scene = rpdhmm.Scene({"cup": [150.0, 60.0], "box": [110.0, 75.0]})
        for verb in model:
            vm = model[verb]
            if vm.dim == 2:
                out = model.generate(scene, verb, "cup", "box")
                assert np.all(np.isfinite(out.trajectory))

    _outcome(counters("model file (Model.load + generate)"), load_and_use)


@FUZZ
@given(st.data())
def test_fuzz_hmm_npz(seeds, counters, tmp_path_factory, data):
    path = tmp_path_factory.mktemp("hmm") / "hmm.npz"
    path.write_bytes(data.draw(mutated_bytes(seeds["hmm"])))
    _outcome(counters("HMM .npz (LeftToRightHMM.load)"),
             lambda: rpdhmm.LeftToRightHMM.load(path))
