"""The bad-input suite: every public entry point and both file formats against
NaN and inf, empty input, wrong shapes and dtypes, non-contiguous and
Fortran-ordered arrays, too-short sequences, enormous values, damaged files.

Each case is a function of a :class:`Context` (a scratch directory and a few
valid objects) registered with a category and an expectation:

* ``raises``: the call raises the documented exception type (ValueError,
  TypeError or a subclass such as DataError / ModelFormatError) and its
  message contains every given fragment (the argument, field or file it is
  about);
* ``same``: a call on an unusual array layout (Fortran order, strides,
  negative strides, read-only, byte-swapped, another dtype) returns exactly
  what the call on the C-ordered float64 copy returns;
* ``works``: the call completes and its check function (finite output,
  expected value) holds;
* ``exits``: the command line (``rpdhmm.cli.main(argv)``) exits with status 2
  and one line on stderr, ``rpdhmm <subcommand>: error: <message>``, whose
  message contains every given fragment, with no traceback, nothing on
  stdout and no file created, changed or removed.

Run it as a program to execute the cases in this process and print one JSON
line per case; ``tests/python/test_bad_input.py`` runs it per category in a
subprocess (so a crash or a hang is caught and named) and also runs every case
in-process as its own pytest test::

    python tests/python/badinput.py --category model-file
    python tests/python/badinput.py --list
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import io
import json
import math
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import rpdhmm
from rpdhmm import _io as rio
from rpdhmm import data as rdata
from rpdhmm import frames as rframes

CATEGORIES = {
    "api-values": "NaN, inf, empty and wrong-shape arrays at every array argument of the API",
    "api-dtypes": "bool, complex, string, object, ragged and None arguments",
    "api-layout": "Fortran order, strided, negative strides, read-only, byte-swapped, int and "
    "float32 arrays: same result as C-ordered float64",
    "api-edges": "sequences too short for the state count, one-frame trajectories, zero-variance "
    "data, enormous values, overflowing lengths and durations",
    "objects": "Scene, Demonstration, GenerationRequest, GroundTruth and Model arguments",
    "dataset-file": "dataset manifest, trajectory CSV, scene and ground-truth files: missing "
    "fields, unknown versions, duplicates, truncated and corrupted files",
    "model-file": "model JSON files: missing fields, unknown versions, truncated and corrupted "
    "files, bad parameters",
    "hmm-file": "LeftToRightHMM .npz files: missing arrays, unknown versions, truncated and "
    "corrupted files",
    "writers": "every writer with a failure injected while it writes (disk full at the flush, "
    "a failing rename): the old file stays whole and no temporary file is left",
    "special-files": "special files and symlinks as outputs and inputs: FIFOs, device nodes, "
    "symlinks, `-`, modes kept",
    "cpp-api": "the exported C++ API's contracts through the bindings: wrong shapes, sizes and "
    "overflowing counts",
    "cli": "the rpdhmm command line, every subcommand: missing, damaged and mistyped files, "
    "unknown verbs and objects, malformed numbers, missing and unknown arguments, outputs that "
    "cannot be written or would replace an input: exit status 2, one line naming the problem, "
    "no traceback, no file left behind; degenerate requests: refused with the reason, or done "
    "with a one-line warning",
    "signals": "SIGINT, SIGTERM and SIGKILL of running commands: no orphaned workers, no partial "
    "outputs",
    "unicode-digits": "non-ASCII digits in numbers of files and arguments",
    "duplicate-keys": "duplicate keys in every JSON file",
    "resource-bounds": "files, lengths and durations beyond the documented limits: refused "
    "before allocating",
    "magnitudes": "overflowing magnitudes: coordinates near the float range",
}


# --------------------------------------------------------------------------- registry


@dataclass
class Case:
    category: str
    name: str
    fn: Callable[[Context], Any]
    kind: str  # "raises", "same", "works" or "exits"
    exc: tuple[type, ...] = (ValueError, TypeError)
    words: tuple[str, ...] = ()
    check: Callable[[Any], bool] | None = None
    #: would take the interpreter down without the fix: run only in a subprocess
    crash_prone: bool = False

    @property
    def id(self) -> str:
        return f"{self.category}:{self.name}"


CASES: list[Case] = []


def raises(category: str, name: str, fn, exc=(ValueError, TypeError), words=(), *,
           crash_prone: bool = False) -> None:
    exc = exc if isinstance(exc, tuple) else (exc,)
    words = (words,) if isinstance(words, str) else tuple(words)
    CASES.append(Case(category, name, fn, "raises", exc, words, crash_prone=crash_prone))


def same(category: str, name: str, fn) -> None:
    """``fn(ctx, convert)`` is called with ``convert`` the identity and the
    layout under test; the results must be equal, element for element."""
    CASES.append(Case(category, name, fn, "same"))


def works(category: str, name: str, fn, check) -> None:
    CASES.append(Case(category, name, fn, "works", check=check))


class Context:
    """Valid inputs shared by the cases (built once per process) and a scratch
    directory per case."""

    def __init__(self) -> None:
        rng = np.random.default_rng(20110925)
        self.rng = rng
        s = np.linspace(0.0, 1.0, 40)
        self.traj = np.stack([100 + 80 * s + 3 * np.sin(7 * s), 50 + 60 * np.sin(np.pi * s)], 1)
        self.traj += 0.2 * rng.normal(size=self.traj.shape)
        self.X = rpdhmm.features(self.traj)  # (38, 6)
        self.lengths = np.array([20, 18])
        self.hmm = rpdhmm.LeftToRightHMM(3, n_iter=5).fit(self.X, self.lengths)
        self.hmm_diag = rpdhmm.LeftToRightHMM(3, "diag", n_iter=5).fit(self.X, self.lengths)
        F = 30
        self.means = rng.normal(size=(F, 6))
        a = rng.normal(size=(F, 6, 6)) * 0.3
        self.covs = a @ a.transpose(0, 2, 1) + 0.5 * np.eye(6)
        self.precs = rpdhmm.precisions_from_covariances(self.covs)
        self.diag_precs = rng.uniform(0.5, 2.0, size=(F, 6))
        self.state_means = self.hmm.means_
        self.state_precs = rpdhmm.precisions_from_covariances(self.hmm.covars_)
        self.state_index = np.repeat(np.arange(3), [10, 10, 10])
        self.frame = rpdhmm.make_frame("C2", [120.0, 60.0], [40.0, 30.0])
        self.durations = np.array([5, 6, 7])
        self.scene = rpdhmm.Scene({"cup": [250.0, 60.0], "box": [110.0, 75.0]})
        verb = rpdhmm.VerbModel("raise", "C1", self.hmm, rpdhmm.STANDARD_WINDOWS)
        self.model = rpdhmm.Model([verb])
        self.demo = rpdhmm.Demonstration("raise", "cup", self.traj,
                                         rpdhmm.Scene({"box": [110.0, 75.0]}), id="d1")
        self._tmp = tempfile.TemporaryDirectory(prefix="rpdhmm-badinput-")
        self._count = 0
        self._cli: dict[str, Path] | None = None

    def cli_inputs(self) -> dict[str, Path]:
        """Valid input files of the command line, written once (see _cli_inputs)."""
        if self._cli is None:
            self._cli = _cli_inputs(self, Path(self._tmp.name) / "cli-inputs")
        return self._cli

    def scratch(self) -> Path:
        self._count += 1
        path = Path(self._tmp.name) / f"case{self._count}"
        path.mkdir()
        return path

    def close(self) -> None:
        self._tmp.cleanup()


# --------------------------------------------------------------------------- array arguments
#
# Each entry: a function name, a builder of its good arguments from the context
# (a dict), and the call. Every array argument is then corrupted in turn.


def _api_entries():
    H = lambda c: c.hmm  # noqa: E731
    return [
        ("features", lambda c: {"x": c.traj}, lambda c, a: rpdhmm.features(a["x"])),
        ("mlpg", lambda c: {"means": c.means, "precisions": c.precs},
         lambda c, a: rpdhmm.mlpg(a["means"], a["precisions"])),
        ("mlpg-diagonal", lambda c: {"means": c.means, "precisions": c.diag_precs},
         lambda c, a: rpdhmm.mlpg(a["means"], a["precisions"])),
        ("mlpg_states", lambda c: {"state_means": c.state_means,
                                   "state_precisions": c.state_precs},
         lambda c, a: rpdhmm.mlpg_states(a["state_means"], a["state_precisions"],
                                         c.state_index)),
        ("TrajectoryDistribution.from_frames",
         lambda c: {"means": c.means, "precisions": c.precs},
         lambda c, a: rpdhmm.TrajectoryDistribution.from_frames(
             a["means"], a["precisions"]).covariance_blocks()),
        ("precisions_from_covariances", lambda c: {"covariances": c.covs},
         lambda c, a: rpdhmm.precisions_from_covariances(a["covariances"])),
        ("LeftToRightHMM.fit", lambda c: {"X": c.X},
         lambda c, a: rpdhmm.LeftToRightHMM(3, n_iter=3).fit(a["X"], c.lengths).means_),
        ("LeftToRightHMM.fit-diag", lambda c: {"X": c.X},
         lambda c, a: rpdhmm.LeftToRightHMM(3, "diag", n_iter=3).fit(a["X"], c.lengths).means_),
        ("LeftToRightHMM.score_sequences", lambda c: {"X": c.X},
         lambda c, a: H(c).score_sequences(a["X"], c.lengths)),
        ("LeftToRightHMM.predict_proba", lambda c: {"X": c.X},
         lambda c, a: H(c).predict_proba(a["X"], c.lengths)),
        ("LeftToRightHMM.decode", lambda c: {"X": c.X},
         lambda c, a: H(c).decode(a["X"], c.lengths)[1]),
        ("LeftToRightHMM.from_params",
         lambda c: {"means": c.hmm.means_, "covars": c.hmm.covars_,
                    "transmat": c.hmm.transmat_},
         lambda c, a: rpdhmm.LeftToRightHMM.from_params(a["means"], a["covars"], a["transmat"])
         .score(c.X, c.lengths)),
        ("make_frame", lambda c: {"x_first": np.array([120.0, 60.0]),
                                  "x_ref": np.array([40.0, 30.0])},
         lambda c, a: rpdhmm.make_frame("C2", a["x_first"], a["x_ref"]).R),
        ("to_intrinsic", lambda c: {"x": c.traj},
         lambda c, a: rpdhmm.to_intrinsic(a["x"], c.frame)),
        ("to_world", lambda c: {"x": c.traj}, lambda c, a: rpdhmm.to_world(a["x"], c.frame)),
        ("features_to_intrinsic", lambda c: {"features": c.X},
         lambda c, a: rframes.features_to_intrinsic(a["features"], c.frame)),
        ("candidate_features",
         lambda c: {"features": c.X, "candidates": np.array([[40.0, 30.0], [160.0, 120.0]])},
         lambda c, a: rpdhmm.candidate_features(a["features"], "C2", c.traj[0], a["candidates"],
                                                [160.0, 120.0]).features),
        ("model_to_world", lambda c: {"means": c.hmm.means_, "covars": c.hmm.covars_},
         lambda c, a: rpdhmm.model_to_world(a["means"], a["covars"], c.frame)[1]),
        ("generation_input", lambda c: {"means": c.hmm.means_, "covars": c.hmm.covars_,
                                        "x_traj": np.array([120.0, 60.0])},
         lambda c, a: rpdhmm.generation_input(a["means"], a["covars"], c.durations, "C2",
                                              a["x_traj"], x_ref=[40.0, 30.0]).precisions),
        ("Model.recognize", lambda c: {"trajectory": c.traj},
         lambda c, a: [r.loglik_per_frame for r in
                       c.model.recognize(c.scene, a["trajectory"], trajector="cup")]),
        ("generation_error", lambda c: {"demonstrated": c.traj, "generated": c.traj[::-1] + 1},
         lambda c, a: rpdhmm.generation_error(a["demonstrated"], a["generated"])),
        ("resample", lambda c: {"x": c.traj}, lambda c, a: rpdhmm.resample(a["x"], 17)),
        ("orientation_error", lambda c: {"demonstrated": _QUATS[0], "generated": _QUATS[1]},
         lambda c, a: rpdhmm.orientation_error(a["demonstrated"], a["generated"])),
        ("resample_orientations", lambda c: {"q": _QUATS[1]},
         lambda c, a: rpdhmm.resample_orientations(a["q"], 17)),
    ]


def _unit_quaternions(n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


#: orientations (unit quaternions, scalar first) of 12 and 9 frames
_QUATS = (_unit_quaternions(12, 1), _unit_quaternions(9, 2))


def _with(args: dict, name: str, value) -> dict:
    out = dict(args)
    out[name] = value
    return out


def _nan_at(a, v):
    a = np.array(a, dtype=float)
    a.flat[a.size // 2] = v
    return a


def _register_api() -> None:
    for fname, build, call in _api_entries():
        for arg in _ARG_NAMES[fname]:
            def mk(transform, _b=build, _c=call, _arg=arg):
                return lambda c: _c(c, _with(_b(c), _arg, transform(_b(c)[_arg])))

            def bad_value(label, transform, _fname=fname, _arg=arg):
                key = (_fname, _arg, label)
                name = f"{_fname}/{_arg}/{label}"
                if key in _VALID_SHAPES:  # a legitimate input after all: it must work
                    works("api-values", name, mk(transform), _VALID_SHAPES[key])
                else:
                    raises("api-values", name, mk(transform), ValueError,
                           _WORDS.get(key, (_arg,)))

            for label, v in (("nan", np.nan), ("inf", np.inf), ("-inf", -np.inf)):
                raises("api-values", f"{fname}/{arg}/{label}",
                       mk(lambda a, v=v: _nan_at(a, v)), ValueError, (arg, "finite"))
            bad_value("empty", lambda a: np.empty((0, *np.shape(a)[1:])))
            bad_value("extra-dimension", lambda a: np.asarray(a)[None])
            if np.ndim(build(_CTX_PEEK)[arg]) > 1:
                bad_value("missing-dimension", lambda a: np.asarray(a)[0])
                bad_value("wrong-width", lambda a: np.asarray(a)[..., :-1])
            bad_value("scalar", lambda a: 3.0)
            for label, conv in (
                ("bool", lambda a: np.asarray(a) > 0),
                ("complex", lambda a: np.asarray(a) + 0j),
                ("str", lambda a: np.asarray(a).astype(str)),
                ("object", lambda a: np.asarray(a).astype(object)),
                ("text", lambda a: "1.0, 2.0"),
            ):
                raises("api-dtypes", f"{fname}/{arg}/{label}", mk(conv), TypeError, arg)
            # None is "absent" for optional points (a ValueError when the frame needs
            # it) and the wrong type elsewhere
            raises("api-dtypes", f"{fname}/{arg}/None", mk(lambda a: None),
                   ValueError if arg in ("x_ref", "center") else TypeError, arg)
            raises("api-dtypes", f"{fname}/{arg}/ragged",
                   mk(lambda a: [[1.0, 2.0], [3.0]]), (TypeError, ValueError), arg)
            for label, conv in _LAYOUTS:
                def layout_case(c, convert, _b=build, _c=call, _arg=arg, _conv=conv):
                    args = _b(c)
                    return _c(c, _with(args, _arg, convert(args[_arg], _conv)))
                same("api-layout", f"{fname}/{arg}/{label}", layout_case)


def _shape_is(*shape):
    return lambda v: np.shape(v) == shape


#: corruptions that are valid input for that argument: they must then work
_VALID_SHAPES = {
    ("features", "x", "wrong-width"): _shape_is(38, 3),  # m = 1
    ("resample", "x", "wrong-width"): _shape_is(17, 1),
    ("LeftToRightHMM.fit", "X", "wrong-width"): _shape_is(3, 5),  # D = 5
    ("LeftToRightHMM.fit-diag", "X", "wrong-width"): _shape_is(3, 5),
    ("precisions_from_covariances", "covariances", "empty"): _shape_is(0, 6, 6),
    ("to_intrinsic", "x", "empty"): _shape_is(0, 2),  # no points
    ("to_world", "x", "empty"): _shape_is(0, 2),
    ("to_intrinsic", "x", "missing-dimension"): _shape_is(2),  # one point
    ("to_world", "x", "missing-dimension"): _shape_is(2),
}
#: fragments the message must contain where the argument's own name is not the
#: point (the mismatch is reported at the argument that disagrees)
_WORDS = {
    ("LeftToRightHMM.from_params", "means", "wrong-width"): ("covars", "shape (3, 5, 5)"),
    ("generation_error", "demonstrated", "wrong-width"): ("generated", "(T, 1)"),
}


def _fortran(a):
    return np.asfortranarray(a)


def _strided(a):
    a = np.asarray(a)
    big = np.zeros((*a.shape[:-1], 2 * a.shape[-1]), dtype=a.dtype) if a.ndim else a
    if a.ndim == 0:
        return a
    big[..., ::2] = a
    out = big[..., ::2]
    assert not out.flags.c_contiguous or a.shape[-1] <= 1
    return out


def _row_strided(a):
    a = np.asarray(a)
    if a.ndim == 0:
        return a
    big = np.zeros((2 * a.shape[0], *a.shape[1:]), dtype=a.dtype)
    big[::2] = a
    return big[::2]


def _reversed(a):
    a = np.asarray(a)
    if a.ndim == 0:
        return a
    return np.ascontiguousarray(a[::-1])[::-1]  # negative strides, same values


def _readonly(a):
    a = np.array(a)
    a.setflags(write=False)
    return a


def _byteswapped(a):
    a = np.asarray(a, dtype=np.float64)
    return a.astype(a.dtype.newbyteorder(">" if sys.byteorder == "little" else "<"))


def _float32(a):
    # values a float32 represents exactly, so that the result must equal the
    # float64 one bit for bit
    return np.asarray(a, dtype=np.float32)


_LAYOUTS = [
    ("fortran", _fortran),
    ("column-strided", _strided),
    ("row-strided", _row_strided),
    ("negative-strides", _reversed),
    ("read-only", _readonly),
    ("big-endian", _byteswapped),
    ("float32", _float32),
]

#: argument names of each entry, in order (kept in sync with _api_entries by
#: the check in _register_api)
_ARG_NAMES: dict[str, tuple[str, ...]] = {}
_CTX_PEEK: Any = None


# --------------------------------------------------------------------------- edges


def _register_edges() -> None:
    E = "api-edges"
    raises(E, "fit/sequence-shorter-than-states",
           lambda c: rpdhmm.LeftToRightHMM(10).fit(c.X, [30, 8]), ValueError,
           ("lengths", "at least 10 frames", "8 frames in sequence 1"))
    raises(E, "score/sequence-shorter-than-states",
           lambda c: c.hmm.score(c.X[:2]), ValueError, ("lengths", "at least 3 frames"))
    raises(E, "fit/lengths-sum-overflow",
           lambda c: c.hmm.score(c.X, [2**62, 2**62, 2**62, 2**62 + 38]), ValueError,
           ("lengths", "sum to len(X) = 38"), crash_prone=True)
    raises(E, "kernel/lengths-sum-overflow",
           lambda c: rpdhmm._core.hmm_log_likelihoods(
               *c.hmm._model_args("x"), c.X, np.array([2**62, 2**62, 2**62, 2**62 + 38]), 1,
               rpdhmm._core.ForwardAlgorithm.scaled),
           ValueError, ("lengths", "sum to len(X) = 38"), crash_prone=True)
    raises(E, "fit/lengths-huge", lambda c: c.hmm.score(c.X, [2**63 - 1]), ValueError, "lengths")
    raises(E, "fit/lengths-negative", lambda c: c.hmm.score(c.X, [40, -2]), ValueError,
           "positive lengths")
    raises(E, "fit/lengths-inf", lambda c: c.hmm.score(c.X, [np.inf, 10.0]), TypeError, "lengths")
    raises(E, "fit/lengths-nan", lambda c: c.hmm.score(c.X, [np.nan, 10.0]), TypeError, "lengths")
    raises(E, "fit/lengths-too-many", lambda c: c.hmm.score(c.X, [1] * 39), ValueError, "lengths")
    raises(E, "fit/zero-variance",
           lambda c: rpdhmm.LeftToRightHMM(3).fit(np.ones((30, 6))), ValueError,
           "feature that varies")
    works(E, "fit/one-constant-feature",
          lambda c: rpdhmm.LeftToRightHMM(3, n_iter=5).fit(
              np.column_stack([c.X[:, :5], np.full(38, 2.0)]), c.lengths).score(
              np.column_stack([c.X[:, :5], np.full(38, 2.0)]), c.lengths),
          lambda v: np.isfinite(v))
    raises(E, "features/one-frame", lambda c: rpdhmm.features(c.traj[:1]), ValueError,
           ("'x'", "at least 3 frames"))
    raises(E, "features/two-frames", lambda c: rpdhmm.features(c.traj[:2]), ValueError,
           "at least 3 frames")
    raises(E, "recognize/one-frame",
           lambda c: c.model.recognize(c.scene, c.traj[:1], trajector="cup"), ValueError,
           "trajectory")
    works(E, "generation_error/one-frame-demonstration",
          lambda c: rpdhmm.generation_error(c.traj[:1], c.traj), lambda v: np.isfinite(v))
    works(E, "resample/one-frame", lambda c: rpdhmm.resample(c.traj[:1], 5),
          lambda v: v.shape == (5, 2))
    works(E, "orientation_error/one-frame-each",
          lambda c: rpdhmm.orientation_error(_QUATS[0][:1], _QUATS[1][:1]),
          lambda v: 0.0 <= v <= 180.0)
    works(E, "orientation_error/one-generated-frame",
          lambda c: rpdhmm.orientation_error(_QUATS[0], _QUATS[1][:1]),
          lambda v: 0.0 <= v <= 180.0)
    works(E, "orientation_error/q-against-minus-q",
          lambda c: rpdhmm.orientation_error(_QUATS[0], -_QUATS[0]), lambda v: v == 0.0)
    raises(E, "orientation_error/not-unit", lambda c: rpdhmm.orientation_error(
        _QUATS[0], 1.01 * _QUATS[1]), ValueError, ("'generated'", "unit quaternions", "|q| ="))
    raises(E, "orientation_error/zero-quaternion", lambda c: rpdhmm.orientation_error(
        np.zeros((3, 4)), _QUATS[1]), ValueError, ("'demonstrated'", "unit quaternions"))
    works(E, "resample_orientations/one-frame",
          lambda c: rpdhmm.resample_orientations(_QUATS[1][:1], 5), lambda v: v.shape == (5, 4))
    works(E, "Demonstration/one-frame",
          lambda c: rpdhmm.Demonstration("raise", "cup", c.traj[:1],
                                         rpdhmm.Scene({"box": [1.0, 2.0]}), id="x").T,
          lambda v: v == 1)
    raises(E, "learn/one-frame-demonstration",
           lambda c: rpdhmm.learn([rpdhmm.Demonstration("raise", "cup", c.traj[:1],
                                                        rpdhmm.Scene({"box": [1.0, 2.0]}),
                                                        id="x")],
                                  executor="serial"),
           ValueError, ("frames",))
    raises(E, "learn/motionless-demonstrations",
           lambda c: rpdhmm.learn([rpdhmm.Demonstration(
               "raise", "cup", np.tile([[5.0, 7.0]], (40, 1)), rpdhmm.Scene({"box": [1.0, 2.0]}),
               id=f"x{i}") for i in range(2)], executor="serial"),
           ValueError, ("feature that varies",))
    raises(E, "precisions_from_covariances/zero-variance",
           lambda c: rpdhmm.precisions_from_covariances(np.zeros((3, 6))), ValueError,
           "variances > 0")
    raises(E, "precisions_from_covariances/singular",
           lambda c: rpdhmm.precisions_from_covariances(np.ones((2, 6, 6))), ValueError,
           "positive definite")
    raises(E, "mlpg/zero-precision",
           lambda c: rpdhmm.mlpg(c.means, np.zeros((30, 6))), ValueError, "precisions")
    raises(E, "mlpg/no-static-window",
           lambda c: rpdhmm.mlpg(c.means[:, 2:], c.diag_precs[:, 2:],
                                 windows=[[-0.5, 0.0, 0.5], [0.25, -0.5, 0.25]]), ValueError, "")
    raises(E, "mlpg/1e300-precision",
           lambda c: rpdhmm.mlpg(c.means, np.full((30, 6), 1e300)), ValueError, "precisions")
    works(E, "mlpg/1e300-means",
          lambda c: rpdhmm.mlpg(np.full((30, 6), 1e300), c.diag_precs), lambda v: _finite(v))
    raises(E, "mlpg/1e308-means-overflow",
           lambda c: rpdhmm.mlpg(np.full((30, 6), 1.5e308), np.full((30, 6), 4.0)), ValueError,
           "means")
    raises(E, "mlpg_states/state-index-out-of-range",
           lambda c: rpdhmm.mlpg_states(c.state_means, c.state_precs, [0, 1, 3]), ValueError,
           "state_index")
    raises(E, "mlpg_states/state-index-float",
           lambda c: rpdhmm.mlpg_states(c.state_means, c.state_precs, [0.0, 1.0]), TypeError,
           "state_index")
    raises(E, "features/1e300-overflows-to-inf",
           lambda c: rpdhmm.LeftToRightHMM(3).fit(rpdhmm.features(c.traj * 1e300)), ValueError,
           "")
    works(E, "features/coordinates-in-millions",
          lambda c: rpdhmm.features(c.traj + 5e6), lambda v: _finite(v))
    works(E, "hmm/coordinates-in-millions",
          lambda c: rpdhmm.LeftToRightHMM(3, n_iter=5).fit(c.X + 5e6, c.lengths).score(
              c.X + 5e6, c.lengths), lambda v: np.isfinite(v))
    raises(E, "pin_start/durations-sum-overflow",
           lambda c: rpdhmm.pin_start(c.hmm.means_, c.hmm.covars_, [2**63 - 2, 3, 1],
                                      [0.0, 0.0]), ValueError, "durations", crash_prone=True)
    raises(E, "pin_start/durations-zero",
           lambda c: rpdhmm.pin_start(c.hmm.means_, c.hmm.covars_, [2, 0, 1], [0.0, 0.0]),
           ValueError, "durations")
    raises(E, "pin_start/durations-fraction",
           lambda c: rpdhmm.pin_start(c.hmm.means_, c.hmm.covars_, [2, 1.5, 1], [0.0, 0.0]),
           ValueError, "durations")
    raises(E, "pin_start/eps-zero",
           lambda c: rpdhmm.pin_start(c.hmm.means_, c.hmm.covars_, [2, 2, 1], [0.0, 0.0],
                                      eps=0.0), ValueError, "eps")
    raises(E, "pin_start/eps-nan",
           lambda c: rpdhmm.pin_start(c.hmm.means_, c.hmm.covars_, [2, 2, 1], [0.0, 0.0],
                                      eps=float("nan")), ValueError, "eps")
    raises(E, "make_frame/C2-reference-at-start",
           lambda c: rpdhmm.generation_input(c.hmm.means_, c.hmm.covars_, c.durations, "C2",
                                             [1.0, 2.0], x_ref=[1.0, 2.0]), ValueError,
           ("x_ref", "degenerate"))
    raises(E, "make_frame/four-coordinates",
           lambda c: rpdhmm.make_frame("C3", [1.0, 2.0, 3.0, 4.0]), ValueError, "x_first")
    raises(E, "make_frame/unknown-type", lambda c: rpdhmm.make_frame("C9", [1.0, 2.0]),
           ValueError, "type")
    raises(E, "sample/negative-n",
           lambda c: rpdhmm.TrajectoryDistribution.from_frames(c.means, c.precs).sample(-1),
           ValueError, "'n'")
    raises(E, "sample/seed-too-large",
           lambda c: rpdhmm.TrajectoryDistribution.from_frames(c.means, c.precs).sample(
               1, seed=2**64), ValueError, "seed")
    raises(E, "hmm/n_states-huge",
           lambda c: rpdhmm.LeftToRightHMM(10**12).fit(c.X), ValueError, "lengths")
    raises(E, "hmm/n_iter-huge",
           lambda c: rpdhmm.LeftToRightHMM(3, n_iter=10**30).fit(c.X), (ValueError, TypeError),
           "")
    raises(E, "hmm/n_threads-huge",
           lambda c: rpdhmm.LeftToRightHMM(3, n_threads=10**30).fit(c.X), (ValueError, TypeError),
           "")
    raises(E, "DeltaWindows/even-window",
           lambda c: rpdhmm.DeltaWindows([[1.0], [0.5, 0.5]]), ValueError, "odd")
    raises(E, "DeltaWindows/nan-coefficient",
           lambda c: rpdhmm.DeltaWindows([[1.0], [np.nan, 0.0, 0.5]]), ValueError, "finite")
    raises(E, "DeltaWindows/empty", lambda c: rpdhmm.DeltaWindows([]), ValueError, "window")


def _finite(v) -> bool:
    return bool(np.all(np.isfinite(v)))


# --------------------------------------------------------------------------- C++ API
#
# The compiled kernels called directly (rpdhmm._core), past the Python layer's
# own checks: each must refuse what its C++ contract does not accept with a
# ValueError (std::invalid_argument) or TypeError (a pybind11 conversion),
# never read out of bounds or crash. Cases marked crash_prone aborted,
# segfaulted or read out of bounds before the C++ checks.


def _band(n: int) -> np.ndarray:
    """Banded left-to-right transitions (n, 3) [stay, next, skip]."""
    t = np.tile([0.5, 0.5, 0.0], (n, 1))
    t[-1] = [1.0, 0.0, 0.0]
    return t


def _floor_args(n_means: int, n_covars: int, d: int = 6, kind: str = "full"):
    """hmm_apply_covariance_floor's arguments before the variances and floor:
    n_means states of dimension d against n_covars covariances."""
    covars = (np.tile(np.eye(d), (n_covars, 1, 1)) if kind == "full"
              else np.ones((n_covars, d)))
    return (np.zeros((n_means, d)), covars, _band(max(n_means, 1)), kind, False, True)


def _params(means, covars, transitions, kind: str, allow_skip: bool, end_in_last_state: bool):
    """The kernels' HmmParams of loose arrays (``kind`` 'full' or 'diag')."""
    core = rpdhmm._core
    return core.HmmParams(means, covars, transitions, getattr(core.CovarianceType, kind),
                          allow_skip, end_in_last_state)


def _floor(*args):
    """hmm_apply_covariance_floor on _floor_args-style loose arguments."""
    return rpdhmm._core.hmm_apply_covariance_floor(_params(*args[:6]), *args[6:])


def _crafted_frame(R, origin=(0.0, 0.0), valid: bool = True):
    """A Frame as a pickle would rebuild it, with any R."""
    f = rframes.Frame.__new__(rframes.Frame)
    f.__setstate__(("C2", np.asarray(R, dtype=float), np.asarray(origin, dtype=float), valid, ""))
    return f


def _system(c: Context):
    return rpdhmm._core.TrajectorySystem.from_frames(rpdhmm._core.DeltaWindows.standard(),
                                                     c.means, c.precs, False)


def _register_cpp_api() -> None:
    C = "cpp-api"
    core = rpdhmm._core
    floor = _floor
    ones = np.ones(6)
    # apply_covariance_floor: the shapes of issue 12 (abort, segfault, reads out of bounds).
    raises(C, "apply_covariance_floor/5-means-4-covariances",
           lambda c: floor(*_floor_args(5, 4), ones, 1e-3), ValueError,
           ("apply_covariance_floor", "'covars'", "5 blocks of 6x6"), crash_prone=True)
    for n in (1, 3, 5):
        raises(C, f"apply_covariance_floor/4-means-{n}-covariances",
               lambda c, n=n: floor(*_floor_args(4, n), ones, 1e-3), ValueError,
               ("'covars'", "4 blocks of 6x6"), crash_prone=True)
        raises(C, f"apply_covariance_floor/diag-4-means-{n}-variances",
               lambda c, n=n: floor(*_floor_args(4, n, kind="diag"), ones, 1e-3), ValueError,
               ("'covars'", "N = 4"), crash_prone=True)
    raises(C, "apply_covariance_floor/0-states",
           lambda c: floor(*_floor_args(0, 0), ones, 1e-3), ValueError,
           ("'means'", "at least one state"))
    raises(C, "apply_covariance_floor/0-features",
           lambda c: floor(np.zeros((4, 0)), np.zeros((4, 6, 6)), _band(4), "full", False, True,
                           np.ones(0), 1e-3), ValueError, ("'means'", "D >= 1"),
           crash_prone=True)
    raises(C, "apply_covariance_floor/0-d-variances",
           lambda c: floor(*_floor_args(4, 4), np.array(1.0), 1e-3), (TypeError, ValueError),
           "variances")
    raises(C, "apply_covariance_floor/5-variances-for-6-features",
           lambda c: floor(*_floor_args(4, 4), np.ones(5), 1e-3), ValueError,
           ("'variances'", "6 feature variances"))
    raises(C, "apply_covariance_floor/nan-covariance",
           lambda c: floor(np.zeros((2, 6)), np.stack([np.eye(6), np.full((6, 6), np.nan)]),
                           _band(2), "full", False, True, ones, 1e-3), ValueError,
           ("'covars'", "finite"))
    raises(C, "apply_covariance_floor/overflowing-scale",
           lambda c: floor(*_floor_args(4, 4, kind="diag"), np.full(6, 1e308), 10.0),
           ValueError, ("'variances'", "overflows"))
    raises(C, "apply_covariance_floor/overflowing-scale-full",
           lambda c: floor(*_floor_args(4, 4), np.full(6, 1e308), 10.0), ValueError,
           ("'variances'", "overflows"))
    # Headings of C1 frames: finite or NaN, 3-D only, one per candidate.
    raises(C, "make_frame/infinite-heading",
           lambda c: core.make_frame("C1", np.ones(3), np.zeros(3), np.zeros(0), math.inf),
           ValueError, ("make_frame", "'heading'", "finite"))
    raises(C, "make_frame/heading-in-2d-infinite",
           lambda c: core.make_frame("C1", np.ones(2), np.zeros(2), np.zeros(0), np.inf),
           ValueError, ("make_frame", "'heading'", "finite"))
    raises(C, "candidate_frames/too-many-headings",
           lambda c: core.candidate_frames("C1", np.ones(3), np.zeros((2, 3)), np.zeros(0),
                                           np.zeros(3)), ValueError,
           ("candidate_frames", "'headings'", "3 entries"))
    raises(C, "candidate_features/infinite-heading",
           lambda c: core.candidate_features("C1", np.zeros((3, 9)), np.ones(3),
                                             np.zeros((2, 3)), np.zeros(0),
                                             core.DeltaWindows.standard(),
                                             np.array([0.0, -math.inf])), ValueError,
           ("candidate_features", "'headings'", "candidate 1"))
    # TrajectorySystem.sample: n * T * m overflows (segfault before).
    for n in (2**63 - 1, 2**62, 2**61):
        raises(C, f"TrajectorySystem.sample/n={n}", lambda c, n=n: _system(c).sample(n, 0),
               ValueError, ("sample", "'n'"), crash_prone=True)
    raises(C, "TrajectorySystem.sample/n-too-large-for-an-index",
           lambda c: _system(c).sample(2**63, 0), TypeError, "")
    # DeltaWindows: indices and counts.
    for k in (-1, 3, 2**63 - 1):
        raises(C, f"DeltaWindows.half_width/k={k}",
               lambda c, k=k: core.DeltaWindows.standard().half_width(k), ValueError, "'k'")
    raises(C, "DeltaWindows.num_feature_frames/negative",
           lambda c: core.DeltaWindows.standard().num_feature_frames(-1), ValueError, "'T'")
    raises(C, "DeltaWindows.features/no-columns",
           lambda c: core.DeltaWindows.standard().features(np.zeros((10, 0))), ValueError, "'x'")
    raises(C, "DeltaWindows.transpose_apply/nan",
           lambda c: core.DeltaWindows.standard().transpose_apply(np.full((4, 6), np.nan)),
           ValueError, ("'g'", "finite"))
    # The HMM kernels: the floor's shapes everywhere else, topology and scale.
    for fname, call in (
        ("check_params", lambda a, c: _params(*a).check("check_params")),
        ("log_likelihoods", lambda a, c: core.hmm_log_likelihoods(_params(*a), c.X, c.lengths)),
        ("posteriors", lambda a, c: core.hmm_posteriors(_params(*a), c.X, c.lengths)),
        ("viterbi", lambda a, c: core.hmm_viterbi(_params(*a), c.X, c.lengths)),
        ("fit_em", lambda a, c: core.hmm_fit_em(_params(*a), c.X, c.lengths,
                                                core.EmOptions(2, 1e-4, 1e-3))),
        ("leave_one_out", lambda a, c: core.hmm_leave_one_out(_params(*a), c.X, c.lengths,
                                                               core.EmOptions(0, 1e-4, 1e-3))),
    ):
        raises(C, f"hmm_{fname}/5-means-4-covariances",
               lambda c, call=call: call(_floor_args(5, 4), c), ValueError, "'covars'")
        raises(C, f"hmm_{fname}/transitions-for-3-of-4-states",
               lambda c, call=call: call(_floor_args(4, 4)[:2] + (_band(3),)
                                         + _floor_args(4, 4)[3:], c),
               ValueError, "'transitions'")
    raises(C, "hmm_min_sequence_length/0-states",
           lambda c: core.hmm_min_sequence_length(0, False, True), ValueError, "n_states")
    raises(C, "hmm_viterbi/denormal-variance-huge-mean",
           lambda c: core.hmm_viterbi(_params(np.full((3, 6), 1e150), np.full((3, 6), 5e-324),
                                              _band(3), "diag", False, True), c.X, c.lengths),
           ValueError,
           ("'covars'", "whitening"))
    raises(C, "hmm_log_likelihoods/frames-beyond-the-models-range",
           lambda c: core.hmm_log_likelihoods(_params(np.zeros((3, 6)), np.full((3, 6), 1e-4),
                                                      _band(3), "diag", False, True),
                                              c.X * 1e306, c.lengths),
           ValueError, ("'X'", "score"))
    raises(C, "hmm_uniform_segmentation/sums-of-squares-overflow",
           lambda c: core.hmm_uniform_segmentation(c.X * 1e153, c.lengths, 3,
                                                   core.CovarianceType.full, False, True, 0.0),
           ValueError, ("'X'", "overflow"))
    # The floor's reference, the features' variances, as fit_em computes it.
    raises(C, "hmm_feature_variances/variance-overflows",
           lambda c: core.hmm_fit_em(*c.hmm._model_args("x"), c.X * 1e300, c.lengths,
                                     core.EmOptions(2, 1e-4, 1e-3)), ValueError,
           ("feature_variances", "'X'", "variance"))
    raises(C, "hmm_leave_one_out/one-sequence",
           lambda c: core.hmm_leave_one_out(*c.hmm._model_args("x"), c.X, [38],
                                            core.EmOptions(0, 1e-4, 1e-3)),
           ValueError, ("'lengths'", "at least 2 sequences"))
    # The generator kernels.
    raises(C, "mlpg/one-precision-block-short",
           lambda c: core.mlpg(core.DeltaWindows.standard(), c.means, c.precs[:-1], False),
           ValueError, ("'precisions'", "30 blocks"))
    raises(C, "mlpg_states/state-index-past-the-states",
           lambda c: core.mlpg_states(core.DeltaWindows.standard(), c.state_means, c.state_precs,
                                      np.array([0, 1, 2, 3]), False), ValueError, "state_index")
    raises(C, "TrajectorySystem.from_states/state-index-negative",
           lambda c: core.TrajectorySystem.from_states(
               core.DeltaWindows.standard(), c.state_means, c.state_precs, np.array([0, -1, 2]),
               False), ValueError, "state_index")
    # Frames: item 7 of issue 12 and frames rebuilt with a broken R.
    works(C, "make_frame/C2-axis-overflows-is-invalid",
          lambda c: core.make_frame("C2", np.zeros(2), np.array([1e200, 0.0]), np.empty(0)),
          lambda f: not f.valid and "overflows" in f.why and bool(np.all(f.R == np.eye(2))))
    works(C, "make_frame/C2-axis-underflows-is-invalid",
          lambda c: core.make_frame("C2", np.array([1e-160, 1e-160]), np.zeros(2), np.empty(0)),
          lambda f: not f.valid and "underflows" in f.why)
    raises(C, "generation_input/C2-axis-overflows",
           lambda c: rpdhmm.generation_input(c.hmm.means_, c.hmm.covars_, c.durations, "C2",
                                             [0.0, 0.0], x_ref=[1e200, 0.0]), ValueError,
           ("x_ref", "normalised"))
    for label, R in (("R-zero", np.zeros((2, 2))), ("R-nan", [[np.nan, 0.0], [0.0, 1.0]]),
                     ("R-scaled", 2.0 * np.eye(2))):
        raises(C, f"to_intrinsic/crafted-frame-{label}",
               lambda c, R=R: core.to_intrinsic(_crafted_frame(R), c.traj), ValueError,
               ("'frame'", "orthogonal"))
    raises(C, "model_to_world/crafted-frame-nan-origin",
           lambda c: core.model_to_world(_crafted_frame(np.eye(2), [np.nan, 0.0]),
                                         c.hmm.means_, c.hmm.covars_,
                                         core.DeltaWindows.standard(), "origin", np.empty(0)),
           ValueError, ("'frame'", "origin"))
    raises(C, "pin_start/covariance-whose-inverse-overflows",
           lambda c: core.pin_start(c.hmm.means_, np.stack([np.eye(6) * 5e-324] * 3),
                                    c.durations, np.zeros(2), core.DeltaWindows.standard(),
                                    "none", 1.0), ValueError, ("'covars'", "inverse"))
    raises(C, "pin_start/durations-sum-overflows",
           lambda c: core.pin_start(c.hmm.means_, c.hmm.covars_,
                                    np.array([2**62, 2**62, 2**62]), np.zeros(2),
                                    core.DeltaWindows.standard(), "frame", 1e-4), ValueError,
           "durations")


# --------------------------------------------------------------------------- objects


def _register_objects() -> None:
    O = "objects"
    Scene, Demo = rpdhmm.Scene, rpdhmm.Demonstration
    DE, DT = rdata.DataError, rdata.DataTypeError
    raises(O, "Scene/nan-position", lambda c: Scene({"a": [np.nan, 1.0]}), DE, "objects.a")
    raises(O, "Scene/inf-center", lambda c: Scene({"a": [1.0, 1.0]}, [np.inf, 0.0]), DE, "center")
    raises(O, "Scene/empty", lambda c: Scene({}), DE, "at least one object")
    raises(O, "Scene/four-coordinates", lambda c: Scene({"a": [1.0, 2.0, 3.0, 4.0]}), DE,
           "objects.a")
    raises(O, "Scene/mixed-dimensions", lambda c: Scene({"a": [1.0, 2.0], "b": [1.0, 2, 3]}), DE,
           "objects.b")
    raises(O, "Scene/reserved-name", lambda c: Scene({"center": [1.0, 2.0]}), DE, "reserved")
    raises(O, "Scene/not-a-mapping", lambda c: Scene([("a", [1.0, 2.0])]), DT, "objects")
    raises(O, "Scene/string-position", lambda c: Scene({"a": "12"}), DT, "objects.a")
    raises(O, "Scene/bool-position", lambda c: Scene({"a": [True, 1.0]}), DT, "objects.a")
    raises(O, "Scene/huge-int-position", lambda c: Scene({"a": [10**400, 1]}), DE, "objects.a")
    raises(O, "Scene/3d-without-center", lambda c: Scene({"a": [1.0, 2.0, 3.0]}), DE, "center")
    raises(O, "Scene/empty-id", lambda c: Scene({"": [1.0, 2.0]}), DE, "objects")
    # object orientations (m = 3 only, ids of the scene, unit quaternions)
    s3 = {"a": [1.0, 2.0, 3.0]}
    raises(O, "Scene/orientations-in-2d-tilted", lambda c: Scene({"a": [1.0, 2.0]}, None,
                                                                 {"a": [0.6, 0.8, 0, 0]}), DE,
           ("field 'orientations.a'", "2-D scene", "image plane"))
    raises(O, "Scene/orientations-unknown-id",
           lambda c: Scene(s3, [0.0, 0, 0], {"b": [1.0, 0, 0, 0]}), DE,
           ("orientations.b", "one of the scene's objects"))
    raises(O, "Scene/orientations-not-unit",
           lambda c: Scene(s3, [0.0, 0, 0], {"a": [1.0, 0, 0, 0.01]}), DE,
           ("orientations.a", "|q| = 1.0000"))
    raises(O, "Scene/orientations-three-numbers",
           lambda c: Scene(s3, [0.0, 0, 0], {"a": [1.0, 0, 0]}), DE,
           ("orientations.a", "shape (3,)"))
    raises(O, "Scene/orientations-nan",
           lambda c: Scene(s3, [0.0, 0, 0], {"a": [np.nan, 0, 0, 1.0]}), DE, "orientations.a")
    raises(O, "Scene/orientations-string",
           lambda c: Scene(s3, [0.0, 0, 0], {"a": "1,0,0,0"}), DT, "orientations.a")
    raises(O, "Scene/orientations-not-a-mapping",
           lambda c: Scene(s3, [0.0, 0, 0], [("a", [1.0, 0, 0, 0])]), DT,
           ("field 'orientations'", "a mapping"))
    raises(O, "make_frame/heading-string",
           lambda c: rpdhmm.make_frame("C1", [1.0, 2, 3], [0.0, 0, 0], heading="north"),
           TypeError, ("make_frame", "'heading'"))
    raises(O, "make_frame/heading-2d-text",
           lambda c: rpdhmm.make_frame("C1", [1.0, 2], [0.0, 0], heading="north"), TypeError,
           ("make_frame", "'heading'", "radians"))
    raises(O, "candidate_features/headings-wrong-count",
           lambda c: rpdhmm.candidate_features(rpdhmm.features(np.c_[c.traj, c.traj[:, 0]]),
                                               "C1", [0.0, 0, 0], np.zeros((2, 3)), None,
                                               headings=[0.5]), ValueError,
           ("candidate_features", "'headings'", "2 headings"))
    raises(O, "object_heading/not-unit",
           lambda c: rframes.object_heading([1.0, 1.0, 0, 0]), ValueError,
           ("object_heading", "'orientation'"))
    raises(O, "Demonstration/nan-trajectory",
           lambda c: Demo("raise", "cup", _nan_at(c.traj, np.nan), Scene({"b": [1.0, 2.0]})), DE,
           ("trajectory", "frame"))
    raises(O, "Demonstration/empty-trajectory",
           lambda c: Demo("raise", "cup", np.empty((0, 2)), Scene({"b": [1.0, 2.0]})), DE,
           "trajectory")
    raises(O, "Demonstration/wrong-m",
           lambda c: Demo("raise", "cup", np.zeros((5, 3)), Scene({"b": [1.0, 2.0]})), DE,
           "trajectory")
    raises(O, "Demonstration/bool-trajectory",
           lambda c: Demo("raise", "cup", np.zeros((5, 2), bool), Scene({"b": [1.0, 2.0]})), DT,
           "trajectory")
    raises(O, "Demonstration/trajector-not-at-x0",
           lambda c: Demo("raise", "cup", c.traj, Scene({"cup": [0.0, 0.0]})), DE, "objects.cup")
    raises(O, "Demonstration/scene-not-a-Scene",
           lambda c: Demo("raise", "cup", c.traj, {"b": [1.0, 2.0]}), DT, "scene")
    raises(O, "Demonstration/empty-verb",
           lambda c: Demo("", "cup", c.traj, Scene({"b": [1.0, 2.0]})), DE, "verb")
    same(O, "Demonstration/fortran-trajectory",
         lambda c, convert: Demo("raise", "cup", convert(c.traj, _fortran),
                                 Scene({"b": [1.0, 2.0]})).trajectory)
    raises(O, "GenerationRequest/unknown-trajector",
           lambda c: rdata.GenerationRequest("raise", c.scene, "ball"), DE, "trajector")
    raises(O, "GenerationRequest/unknown-reference",
           lambda c: rdata.GenerationRequest("raise", c.scene, "cup", "ball"), DE, "reference")
    raises(O, "GroundTruth/unknown-type", lambda c: rdata.GroundTruth("C7", "box"), DE, "type")
    raises(O, "GroundTruth/C3-with-object", lambda c: rdata.GroundTruth("C3", "box"), DE,
           "reference")
    raises(O, "save_dataset/duplicate-ids",
           lambda c: rpdhmm.save_dataset(c.scratch() / "d", [c.demo, c.demo]), DE,
           ("demos[1].id", "unique ids"))
    raises(O, "save_dataset/no-id",
           lambda c: rpdhmm.save_dataset(c.scratch() / "d", [Demo("raise", "cup", c.traj,
                                                                   Scene({"b": [1.0, 2.0]}))]),
           DE, "id")
    raises(O, "save_dataset/not-demonstrations",
           lambda c: rpdhmm.save_dataset(c.scratch() / "d", [1, 2]), DT, "demos[0]")
    raises(O, "write_trajectory_csv/nan",
           lambda c: rpdhmm.write_trajectory_csv(c.scratch() / "t.csv", _nan_at(c.traj, np.nan)),
           DE, "trajectory")
    raises(O, "Model/duplicate-verbs", lambda c: rpdhmm.Model([c.model["raise"]] * 2), ValueError,
           "one model per verb")
    raises(O, "Model/not-a-VerbModel", lambda c: rpdhmm.Model([1]), TypeError, "VerbModel")
    raises(O, "Model.generate/unknown-verb",
           lambda c: c.model.generate(c.scene, "jump", "cup", "box"), ValueError, "verb")
    raises(O, "Model.generate/unknown-trajector",
           lambda c: c.model.generate(c.scene, "raise", "ball", "box"), ValueError, "trajector")
    raises(O, "Model.generate/unknown-reference",
           lambda c: c.model.generate(c.scene, "raise", "cup", "ball"), ValueError, "reference")
    raises(O, "Model.generate/missing-reference",
           lambda c: c.model.generate(c.scene, "raise", "cup"), ValueError, "reference")
    raises(O, "Model.generate/scene-not-a-Scene",
           lambda c: c.model.generate({"cup": [1.0, 2.0]}, "raise", "cup", "box"), TypeError,
           "scene")
    raises(O, "Model.generate/3d-scene",
           lambda c: c.model.generate(Scene({"cup": [1.0, 2, 3], "box": [4.0, 5, 6]},
                                            [0.0, 0, 0]), "raise", "cup", "box"), ValueError,
           "dimension")
    raises(O, "Model.generate/negative-samples",
           lambda c: c.model.generate(c.scene, "raise", "cup", "box", samples=-1), ValueError,
           "'n'")
    raises(O, "Model.generate/bad-anchoring",
           lambda c: c.model.generate(c.scene, "raise", "cup", "box", anchoring="left"),
           ValueError, "anchoring")
    works(O, "Model.generate/coordinates-in-millions",
          lambda c: c.model.generate(Scene({"cup": [2.5e6, 6e5], "box": [1.1e6, 7.5e5]},
                                           [1.6e6, 1.2e6]), "raise", "cup", "box").trajectory,
          lambda v: _finite(v))
    raises(O, "Model.recognize/wrong-m",
           lambda c: c.model.recognize(c.scene, np.zeros((40, 3))), ValueError, "trajectory")
    raises(O, "learn/empty", lambda c: rpdhmm.learn([], executor="serial"), ValueError,
           "demonstrations")
    raises(O, "learn/not-demonstrations", lambda c: rpdhmm.learn([1, 2], executor="serial"),
           TypeError, "demonstrations")
    raises(O, "learn/mixed-dimensions",
           lambda c: rpdhmm.learn([c.demo, Demo("raise", "cup", np.c_[c.traj, c.traj[:, 0]],
                                                Scene({"b": [1.0, 2, 3]}, [0.0, 0, 0]), id="d2")],
                                  executor="serial"), ValueError, "")


# --------------------------------------------------------------------------- dataset files


def _dataset(c: Context) -> Path:
    root = c.scratch() / "ds"
    demos = [c.demo, rpdhmm.Demonstration("raise", "cup", c.traj[::-1].copy(),
                                          rpdhmm.Scene({"box": [10.0, 20.0]}), id="d2")]
    rpdhmm.save_dataset(root, demos)
    return root


class Text(str):
    """What an edit returns to replace the whole file by this text."""


def _edit_manifest(fn):
    """A case that loads a saved dataset after ``fn(doc)`` edited its manifest
    in place (or returned a :class:`Text` to write instead)."""
    def run(c):
        root = _dataset(c)
        path = root / "manifest.json"
        doc = json.loads(path.read_text())
        out = fn(doc)
        path.write_text(out if isinstance(out, Text) else json.dumps(doc))
        return rpdhmm.load_dataset(root)
    return run


def _edit_csv(text: str, name: str = "d1"):
    def run(c):
        root = _dataset(c)
        (root / "trajectories" / f"{name}.csv").write_bytes(
            text.encode() if isinstance(text, str) else text)
        return rpdhmm.load_dataset(root)
    return run


def _edit_bytes(fn, loader):
    def run(c):
        root = _dataset(c)
        path = root / "manifest.json"
        path.write_bytes(fn(path.read_bytes()))
        return loader(root)
    return run


def _register_dataset_files() -> None:
    D = "dataset-file"
    DE = rdata.DataError
    demo0 = lambda d: d["demonstrations"][0]  # noqa: E731
    for key in ("id", "verb", "trajector", "objects", "trajectory"):
        raises(D, f"manifest/missing-{key}",
               _edit_manifest(lambda d, k=key: demo0(d).pop(k)), DE,
               ("manifest.json", repr(key) if key != "id" else "id"))
    for key in ("format", "version", "demonstrations"):
        raises(D, f"manifest/missing-top-{key}", _edit_manifest(lambda d, k=key: d.pop(k)), DE,
               ("manifest.json", key))
    for label, v in (("2", 2), ("0", 0), ("string", "1"), ("true", True), ("float", 1.0),
                     ("null", None)):
        raises(D, f"manifest/version-{label}",
               _edit_manifest(lambda d, v=v: d.update(version=v)), DE, ("manifest.json",
                                                                       "'version'"))
    raises(D, "manifest/wrong-format",
           _edit_manifest(lambda d: d.update(format="rpdhmm-model")), DE, "'format'")
    raises(D, "manifest/unknown-top-field", _edit_manifest(lambda d: d.update(extra=1)), DE,
           "'extra'")
    raises(D, "manifest/unknown-demo-field",
           _edit_manifest(lambda d: demo0(d).update(speed=1)), DE, "'speed'")
    raises(D, "manifest/duplicate-ids",
           _edit_manifest(lambda d: d["demonstrations"][1].update(id="d1")), DE,
           ("'id'", "unique ids"))
    raises(D, "manifest/duplicate-object-ids",
           _edit_manifest(lambda d: Text(json.dumps(d).replace(
               '"box": [110.0, 75.0]', '"box": [110.0, 75.0], "box": [1.0, 2.0]', 1))), DE,
           ("objects.box", "twice"))
    raises(D, "manifest/duplicate-key",
           _edit_manifest(lambda d: Text(json.dumps(d).replace('"verb": "raise"',
                                                          '"verb": "raise", "verb": "x"', 1))),
           DE, ("'verb'", "twice"))
    raises(D, "manifest/demonstrations-not-a-list",
           _edit_manifest(lambda d: d.update(demonstrations={"a": 1})), DE, "'demonstrations'")
    raises(D, "manifest/demonstration-not-an-object",
           _edit_manifest(lambda d: d.update(demonstrations=[1])), DE, "#0")
    raises(D, "manifest/nan-position",
           _edit_manifest(lambda d: Text(json.dumps(d).replace("110.0", "NaN", 1))), DE,
           ("manifest.json", "objects.box"))
    raises(D, "manifest/infinity-position",
           _edit_manifest(lambda d: Text(json.dumps(d).replace("110.0", "-Infinity", 1))), DE,
           "objects.box")
    raises(D, "manifest/huge-int-position",
           _edit_manifest(lambda d: Text(json.dumps(d).replace("110.0", "1" + "0" * 400, 1))), DE,
           ("manifest.json", "objects.box"))
    raises(D, "manifest/5000-digit-int",
           _edit_manifest(lambda d: Text(json.dumps(d).replace("110.0", "1" * 5000, 1))), DE,
           "manifest.json")
    raises(D, "manifest/1e400-position",
           _edit_manifest(lambda d: Text(json.dumps(d).replace("110.0", "1e400", 1))), DE,
           "objects.box")
    raises(D, "manifest/deep-nesting",
           _edit_manifest(lambda d: Text("[" * 100000 + "]" * 100000)), DE,
           ("manifest.json", "deep"))
    raises(D, "manifest/string-position",
           _edit_manifest(lambda d: demo0(d)["objects"].update(box="110,75")), DE, "objects.box")
    raises(D, "manifest/reserved-object-id",
           _edit_manifest(lambda d: demo0(d)["objects"].update(x0=[1.0, 2.0])), DE, "reserved")
    raises(D, "manifest/trajector-moved",
           _edit_manifest(lambda d: demo0(d)["objects"].update(cup=[0.0, 0.0])), DE,
           "objects.cup")
    raises(D, "manifest/path-traversal",
           _edit_manifest(lambda d: demo0(d).update(trajectory="../d1.csv")), DE, "'trajectory'")
    raises(D, "manifest/absolute-path",
           _edit_manifest(lambda d: demo0(d).update(trajectory="/etc/passwd")), DE,
           "'trajectory'")
    raises(D, "manifest/missing-csv",
           _edit_manifest(lambda d: demo0(d).update(trajectory="trajectories/none.csv")), DE,
           ("'trajectory'", "does not exist"))
    raises(D, "manifest/csv-is-a-directory",
           _edit_manifest(lambda d: demo0(d).update(trajectory="trajectories")), DE,
           ("trajectory", "directory"))
    raises(D, "manifest/3d-center-for-2d",
           _edit_manifest(lambda d: demo0(d).update(center=[1.0, 2.0, 3.0])), DE, "center")
    raises(D, "manifest/empty-file", _edit_bytes(lambda b: b"", rpdhmm.load_dataset), DE,
           ("manifest.json", "JSON"))
    raises(D, "manifest/not-utf8", _edit_bytes(lambda b: b"\xff\xfe" + b, rpdhmm.load_dataset),
           DE, ("manifest.json", "UTF-8"))
    raises(D, "manifest/top-level-list", _edit_bytes(lambda b: b"[]", rpdhmm.load_dataset), DE,
           "top level")
    for frac in (0.1, 0.5, 0.9, 0.99):
        raises(D, f"manifest/truncated-{int(frac * 100)}%",
               _edit_bytes(lambda b, f=frac: b[: int(len(b) * f)], rpdhmm.load_dataset), DE,
               ("manifest.json", "JSON"))
    for pos in (0.2, 0.6):
        raises(D, f"manifest/corrupted-byte-{int(pos * 100)}%",
               _edit_bytes(lambda b, p=pos: b[: int(len(b) * p)] + b"\x00\xc3" +
                           b[int(len(b) * p) + 2:], rpdhmm.load_dataset), DE, "manifest.json")
    raises(D, "dataset/not-a-directory", lambda c: rpdhmm.load_dataset(c.scratch() / "nothing"),
           FileNotFoundError, "not a dataset directory")
    raises(D, "dataset/no-manifest", lambda c: rpdhmm.load_dataset(c.scratch()),
           FileNotFoundError, "manifest.json")
    raises(D, "dataset/manifest-is-a-directory",
           lambda c: (lambda r: ((r / "manifest.json").mkdir(), rpdhmm.load_dataset(r)))(
               c.scratch()), DE, ("manifest.json", "directory"))
    # trajectory CSV
    csv_cases = {
        "empty": ("", "empty file"),
        "header-only": ("x,y\n", "at least one frame"),
        "wrong-header": ("a,b\n1,2\n", "header"),
        "3d-header-in-2d-scene": ("x,y,z\n1,2,3\n", "header"),
        "missing-column": ("x,y\n110,75\n1\n", "line 3"),
        "extra-column": ("x,y\n110,75\n1,2,3\n", "line 3"),
        "text-cell": ("x,y\n110,75\nabc,2\n", "line 3"),
        "nan-cell": ("x,y\n110,75\nnan,2\n", "line 3"),
        "inf-cell": ("x,y\n110,75\ninf,2\n", "line 3"),
        "1e400-cell": ("x,y\n110,75\n1e400,2\n", "finite"),
        "hex-cell": ("x,y\n110,75\n0x10,2\n", "line 3"),
        "truncated-row": ("x,y\n110,75\n1,", "line 3"),
        "binary-junk": (b"x,y\n\x00\x01\x02\xff\n", "trajectory"),
        "not-utf8": (b"\xff\xfex,y\n1,2\n", "UTF-8"),
        "semicolons": ("x;y\n1;2\n", "header"),
    }
    for label, (text, word) in csv_cases.items():
        raises(D, f"csv/{label}", _edit_csv(text), DE, ("d1.csv", word))
    raises(D, "csv/first-row-not-the-trajector", _edit_csv("x,y\n1,2\n3,4\n"), DE, "objects.cup")
    works(D, "csv/bom-blank-lines-crlf", _bom_dataset,
          lambda v: v[0].T == 40 and v[0].trajectory[0, 0] == v[0].scene["cup"][0])
    works(D, "csv/one-frame", _one_frame_dataset, lambda v: v[0].T == 1)
    works(D, "csv/coordinates-in-millions", _million_dataset,
          lambda v: v[0].trajectory[0, 0] == 2.5e6)
    # scene files
    raises(D, "scene/missing-objects",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 1}'), DE,
           ("scene.json", "'objects'"))
    raises(D, "scene/version-2",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 2, "objects": {}}'),
           DE, "'version'")
    raises(D, "scene/empty-objects",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 1, "objects": {}}'),
           DE, "at least one object")
    raises(D, "scene/duplicate-object",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 1, "objects": '
                                    '{"a": [1, 2], "a": [3, 4]}}'), DE, "objects.a")
    raises(D, "scene/truncated",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 1, "objects": {"a": '),
           DE, ("scene.json", "JSON"))
    raises(D, "scene/huge-int",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 1, "objects": '
                                    '{"a": [1%s, 2]}}' % ("0" * 400)), DE, "objects.a")
    raises(D, "scene/deep-nesting", lambda c: _scene_file(c, "[" * 50000 + "]" * 50000), DE,
           "deep")
    # object orientations of a 3-D scene file
    head3 = ('{"format": "rpdhmm-scene", "version": 1, "center": [0, 0, 0], '
             '"objects": {"a": [1, 2, 3]}, "orientations": ')
    for label, text, words in (
        ("orientation-not-unit", '{"a": [2, 0, 0, 0]}', ("orientations.a", "|q| = 2")),
        ("orientation-of-an-unknown-object", '{"b": [1, 0, 0, 0]}', ("orientations.b",)),
        ("orientations-a-list", '[[1, 0, 0, 0]]', ("'orientations'", "{id: [qw, qx, qy, qz]}")),
        ("orientation-twice", '{"a": [1, 0, 0, 0], "a": [0, 1, 0, 0]}',
         ("orientations.a", "twice")),
    ):
        raises(D, f"scene/{label}", lambda c, t=text: _scene_file(c, head3 + t + "}"), DE,
               ("scene.json", *words))
    raises(D, "scene/orientations-in-2d-tilted",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "version": 1, "objects": '
                                 '{"a": [1, 2]}, "orientations": {"a": [0, 0, 1, 0]}}'), DE,
           ("scene.json", "'orientations.a'", "2-D scene", "image plane"))
    raises(D, "manifest/orientations-in-2d-tilted",
           _edit_manifest(lambda d: demo0(d).update(orientations={"box": [0, 1, 0, 0]})), DE,
           ("manifest.json", "'d1'", "'orientations.box'", "2-D scene"))
    raises(D, "manifest/orientations-not-an-object",
           _edit_manifest(lambda d: demo0(d).update(orientations=[1, 0, 0, 0])), DE,
           ("manifest.json", "'orientations'"))
    # ground truth
    raises(D, "ground_truth/unknown-id",
           lambda c: _truth_file(c, {"zz": {"type": "C1", "reference": "box"}}), DE, "'zz'")
    raises(D, "ground_truth/bad-reference",
           lambda c: _truth_file(c, {"d1": {"type": "C1", "reference": "lamp"}}), DE,
           "reference")
    raises(D, "ground_truth/missing-type",
           lambda c: _truth_file(c, {"d1": {"reference": "box"}}), DE, "'type'")
    raises(D, "ground_truth/version-9",
           lambda c: _truth_file(c, {}, version=9), DE, "'version'")


def _scene_file(c: Context, text: str):
    path = c.scratch() / "scene.json"
    path.write_text(text)
    return rpdhmm.load_scene(path)


def _truth_file(c: Context, entries: dict, version: int = 1):
    root = _dataset(c)
    (root / "ground_truth.json").write_text(json.dumps(
        {"format": "rpdhmm-ground-truth", "version": version, "demonstrations": entries}))
    return rpdhmm.load_ground_truth(root)


def _bom_dataset(c: Context):
    root = _dataset(c)
    path = root / "trajectories" / "d1.csv"
    lines = path.read_text().splitlines()
    path.write_bytes(("\ufeff" + lines[0] + "\r\n\r\n" + "\r\n".join(lines[1:]) + "\r\n\n")
                     .encode("utf-8"))
    return rpdhmm.load_dataset(root)


def _one_frame_dataset(c: Context):
    root = c.scratch() / "ds"
    rpdhmm.save_dataset(root, [rpdhmm.Demonstration("raise", "cup", [[1.0, 2.0]],
                                                    rpdhmm.Scene({"box": [3.0, 4.0]}), id="a")])
    return rpdhmm.load_dataset(root)


def _million_dataset(c: Context):
    root = c.scratch() / "ds"
    rpdhmm.save_dataset(root, [rpdhmm.Demonstration(
        "raise", "cup", c.traj * 1e4 + [2.5e6 - c.traj[0, 0] * 1e4, 0.0],
        rpdhmm.Scene({"box": [3e6, 4e6]}, [1e6, 1e6]), id="a")])
    return rpdhmm.load_dataset(root)


# --------------------------------------------------------------------------- model files


def _model_doc(c: Context) -> dict:
    return c.model.to_dict()


def _model_case(edit):
    def run(c):
        path = c.scratch() / "model.json"
        doc = _model_doc(c)
        out = edit(doc)
        path.write_text(out if isinstance(out, Text) else json.dumps(doc))
        return rpdhmm.Model.load(path)
    return run


def _edited_bytes(name: str, saved: Callable[[Context], Any], load: Callable[[Path], Any],
                  edit: Callable[[bytes], bytes]):
    """A case: ``saved(c)`` written to the scratch file ``name``, its bytes edited
    by ``edit``, then loaded by ``load``."""
    def run(c):
        path = c.scratch() / name
        saved(c).save(path)
        path.write_bytes(edit(path.read_bytes()))
        return load(path)
    return run


def _model_bytes(edit):
    return _edited_bytes("model.json", lambda c: c.model, rpdhmm.Model.load, edit)


def _register_model_files() -> None:
    M = "model-file"
    MF = rpdhmm.ModelFormatError
    V = lambda d: d["verbs"][0]  # noqa: E731
    Hm = lambda d: d["verbs"][0]["hmm"]  # noqa: E731
    for key in ("format", "version", "verbs"):
        raises(M, f"missing-{key}", _model_case(lambda d, k=key: d.pop(k)), MF,
               ("model.json", f"'{key}'"))
    for key in ("verb", "type", "windows", "hmm"):
        raises(M, f"verb/missing-{key}", _model_case(lambda d, k=key: V(d).pop(k)), MF,
               ("model.json", "verbs[0]", key))
    for key in ("params", "means", "covars", "transmat", "durations"):
        raises(M, f"hmm/missing-{key}", _model_case(lambda d, k=key: Hm(d).pop(k)), MF,
               ("model.json", "verbs[0]", key))
    from rpdhmm.model import MODEL_VERSION

    for label, v in (("next", MODEL_VERSION + 1), ("0", 0), ("string", "1"), ("true", True),
                     ("float", 1.5), ("null", None)):
        raises(M, f"version-{label}", _model_case(lambda d, v=v: d.update(version=v)), MF,
               ("model.json", "'version'"))
    raises(M, "newer-version-says-upgrade", _model_case(lambda d: d.update(version=7)), MF,
           "upgrade rpdhmm")
    raises(M, "wrong-format", _model_case(lambda d: d.update(format="rpdhmm-dataset")), MF,
           "'format'")
    raises(M, "verbs-empty", _model_case(lambda d: d.update(verbs=[])), MF, "'verbs'")
    raises(M, "verbs-not-objects", _model_case(lambda d: d.update(verbs=[1])), MF, "verbs[0]")
    raises(M, "duplicate-verbs", _model_case(lambda d: d["verbs"].append(V(d))), MF,
           "one model per verb")
    raises(M, "unknown-type", _model_case(lambda d: V(d).update(type="C9")), MF, "'type'")
    raises(M, "object-heading-a-number", _model_case(lambda d: V(d).update(object_heading=1)),
           MF, ("verbs[0]", "'object_heading'", "true or false"))
    raises(M, "object-heading-for-a-2d-verb-in-a-version-2-file",
           _model_case(lambda d: V(d).update(object_heading=True)), MF,
           ("'version'", "expected 5 or more", "2-D verb that turns with object headings",
            "verbs[0]", "got 2"))
    raises(M, "start-frame-axes-unknown",
           _model_case(lambda d: (d.update(version=5), V(d).update(start_frame_axes="world"))),
           MF, ("verbs[0]", "'start_frame_axes'", "frame, camera", "world"))
    raises(M, "start-frame-axes-camera-without-a-start-frame",
           _model_case(lambda d: (d.update(version=5), V(d).pop("start_frame", None),
                                  V(d).update(start_frame_axes="camera"))),
           MF, ("verbs[0]", "'start_frame_axes'", "not 'camera' without a 'start_frame'"))
    raises(M, "means-nan", _model_case(lambda d: Hm(d)["means"][0].__setitem__(0, math.nan)),
           MF, ("verbs[0]", "means", "finite"))
    raises(M, "covars-infinity",
           _model_case(lambda d: Hm(d)["covars"][0][0].__setitem__(0, math.inf)), MF,
           ("verbs[0]", "covars", "finite"))
    raises(M, "means-wrong-shape", _model_case(lambda d: Hm(d).update(means=Hm(d)["means"][:2])),
           MF, "verbs[0]")
    raises(M, "means-ragged", _model_case(lambda d: Hm(d)["means"][0].pop()), MF, "verbs[0]")
    raises(M, "means-strings", _model_case(lambda d: Hm(d).update(means=[["a"]])), MF,
           "verbs[0]")
    raises(M, "means-huge-int", _model_case(lambda d: Text(json.dumps(d).replace(
        json.dumps(Hm(d)["means"][0][0]), "1" + "0" * 400, 1))), MF, "verbs[0]")
    raises(M, "covars-not-positive-definite",
           _model_case(lambda d: Hm(d).update(covars=(-np.asarray(Hm(d)["covars"])).tolist())),
           MF, ("verbs[0]", "positive definite"))
    raises(M, "covars-asymmetric",
           _model_case(lambda d: Hm(d)["covars"][0][0].__setitem__(1, 5.0)), MF,
           ("verbs[0]", "symmetric"))
    raises(M, "transmat-rows-not-stochastic",
           _model_case(lambda d: Hm(d)["transmat"][0].__setitem__(0, 2.0)), MF,
           ("verbs[0]", "sum to 1"))
    raises(M, "transmat-backward-transition",
           _model_case(lambda d: Hm(d)["transmat"][1].__setitem__(0, 0.1)), MF,
           ("verbs[0]", "transmat"))
    raises(M, "durations-wrong-length",
           _model_case(lambda d: Hm(d).update(durations=[1.0])), MF, ("verbs[0]", "durations"))
    raises(M, "durations-negative",
           _model_case(lambda d: Hm(d).update(durations=[-3.0] * 3)), MF,
           ("verbs[0]", "durations"))
    raises(M, "durations-nan", _model_case(lambda d: Hm(d).update(durations=[math.nan] * 3)),
           MF, ("verbs[0]", "durations"))
    raises(M, "durations-sum-overflow",
           lambda c: _generate_from(c, lambda d: Hm(d).update(durations=[4.6e18, 4.6e18, 4.6e18])),
           (rpdhmm.ModelFormatError, ValueError), "durations", crash_prone=True)
    raises(M, "params-not-an-object", _model_case(lambda d: Hm(d).update(params=[1, 2])), MF,
           "verbs[0]")
    raises(M, "params-unknown-key", _model_case(lambda d: Hm(d)["params"].update(speed=2)), MF,
           "verbs[0]")
    raises(M, "params-bad-covariance-type",
           _model_case(lambda d: Hm(d)["params"].update(covariance_type="tied")), MF,
           ("verbs[0]", "covariance_type"))
    raises(M, "training-not-an-object", _model_case(lambda d: V(d).update(training=[1, 2])), MF,
           ("verbs[0]", "training"))
    raises(M, "windows-even", _model_case(lambda d: V(d).update(windows=[[1.0], [0.5, 0.5]])), MF,
           ("verbs[0]", "odd"))
    raises(M, "windows-not-numbers", _model_case(lambda d: V(d).update(windows=[["a"]])), MF,
           "verbs[0]")
    raises(M, "windows-do-not-match-means",
           _model_case(lambda d: V(d).update(windows=[[1.0], [-0.5, 0.0, 0.5],
                                                      [0.25, -0.5, 0.25], [1.0]])), MF,
           "verbs[0]")
    raises(M, "hmm-not-an-object", _model_case(lambda d: V(d).update(hmm="x")), MF, "verbs[0]")
    raises(M, "deep-nesting", _model_case(lambda d: Text("[" * 100000 + "]" * 100000)), MF,
           ("model.json", "deep"))
    raises(M, "5000-digit-int", _model_case(lambda d: Text(json.dumps(d).replace(
        f'"version": {d["version"]}', '"version": ' + "1" * 5000, 1))), MF, "model.json")

    def start_frame(doc, value):
        V(doc)["start_frame"] = value

    def start_frame_edit(edit):
        def run(doc):
            sf = V(doc).setdefault("start_frame", {"means": [[0.0, 0.0]] * len(Hm(doc)["means"]),
                                                   "covars": [[[1.0, 0.0], [0.0, 1.0]]]
                                                   * len(Hm(doc)["means"])})
            edit(sf)
        return run

    raises(M, "start-frame/not-an-object", _model_case(lambda d: start_frame(d, [1, 2])), MF,
           ("model.json", "'start_frame'"))
    raises(M, "start-frame/missing-covars",
           _model_case(start_frame_edit(lambda sf: sf.pop("covars"))), MF, "'start_frame'")
    raises(M, "start-frame/wrong-shape",
           _model_case(start_frame_edit(lambda sf: sf.update(means=[[0.0, 0.0, 0.0]]))), MF,
           ("'start_frame'", "shape"))
    raises(M, "start-frame/nan",
           _model_case(start_frame_edit(lambda sf: sf["means"].__setitem__(0, [math.nan, 0]))),
           MF, ("'start_frame'", "finite"))
    raises(M, "start-frame/not-positive-definite",
           _model_case(start_frame_edit(
               lambda sf: sf["covars"].__setitem__(0, [[1.0, 2.0], [2.0, 1.0]]))), MF,
           ("'start_frame'", "positive definite"))
    raises(M, "start-frame/text",
           _model_case(start_frame_edit(lambda sf: sf.update(means="x"))), MF, "'start_frame'")
    raises(M, "top-level-list", _model_case(lambda d: Text("[1, 2]")), MF, "'format'")
    raises(M, "empty-file", _model_bytes(lambda b: b""), MF, ("model.json", "JSON"))
    raises(M, "not-utf8", _model_bytes(lambda b: b"\xff" + b), MF, "model.json")
    raises(M, "binary-junk", _model_bytes(lambda b: bytes(range(256)) * 4), MF, "model.json")
    for frac in (0.05, 0.3, 0.6, 0.95, 0.999):
        raises(M, f"truncated-{frac * 100:g}%",
               _model_bytes(lambda b, f=frac: b[: int(len(b) * f)]),
               MF, ("model.json", "JSON"))
    for pos in (0.1, 0.5, 0.9):
        raises(M, f"corrupted-bytes-{int(pos * 100)}%",
               _model_bytes(lambda b, p=pos: b[: int(len(b) * p)] + b"\xff\x00}" +
                            b[int(len(b) * p) + 3:]), MF, "model.json")
    raises(M, "missing-file", lambda c: rpdhmm.Model.load(c.scratch() / "none.json"), MF,
           "no such file")
    raises(M, "a-directory", lambda c: rpdhmm.Model.load(c.scratch()), MF, "directory")


def _generate_from(c: Context, edit):
    path = c.scratch() / "model.json"
    doc = _model_doc(c)
    edit(doc)
    path.write_text(json.dumps(doc))
    model = rpdhmm.Model.load(path)
    return model.generate(c.scene, "raise", "cup", "box")


# --------------------------------------------------------------------------- HMM .npz files


def _npz_case(edit):
    def run(c):
        path = c.scratch() / "hmm.npz"
        c.hmm.save(path)
        arrays = dict(np.load(path))
        out = edit(arrays)
        if isinstance(out, bytes):
            path.write_bytes(out)
        else:
            with open(path, "wb") as fh:
                np.savez(fh, **arrays)
        return rpdhmm.LeftToRightHMM.load(path)
    return run


def _npz_bytes(edit):
    return _edited_bytes("hmm.npz", lambda c: c.hmm, rpdhmm.LeftToRightHMM.load, edit)


def _register_hmm_files() -> None:
    N = "hmm-file"
    for key in ("format_version", "params", "startprob", "transmat", "means", "covars"):
        raises(N, f"missing-{key}", _npz_case(lambda a, k=key: a.pop(k)), ValueError,
               ("LeftToRightHMM.load", key))
    raises(N, "missing-format", _npz_case(lambda a: a.pop("format")), ValueError, "format")
    raises(N, "wrong-format", _npz_case(lambda a: a.update(format=np.array("other"))), ValueError,
           "format")
    raises(N, "newer-version", _npz_case(lambda a: a.update(format_version=np.array(2))),
           ValueError, "newer rpdhmm")
    raises(N, "version-0", _npz_case(lambda a: a.update(format_version=np.array(0))), ValueError,
           "version")
    raises(N, "version-text", _npz_case(lambda a: a.update(format_version=np.array("1"))),
           ValueError, "format_version")
    raises(N, "version-array", _npz_case(lambda a: a.update(format_version=np.array([1, 1]))),
           ValueError, "format_version")
    raises(N, "params-not-json", _npz_case(lambda a: a.update(params=np.array("{n_states"))),
           ValueError, "params")
    raises(N, "params-a-list", _npz_case(lambda a: a.update(params=np.array("[1, 2]"))),
           ValueError, "params")
    raises(N, "params-unknown-key",
           _npz_case(lambda a: a.update(params=np.array('{"speed": 1}'))), ValueError, "params")
    raises(N, "params-number", _npz_case(lambda a: a.update(params=np.array(3.0))), ValueError,
           "params")
    raises(N, "means-nan", _npz_case(lambda a: a.update(means=_nan_at(a["means"], np.nan))),
           ValueError, ("means", "finite"))
    raises(N, "means-wrong-shape", _npz_case(lambda a: a.update(means=a["means"][:2])),
           ValueError, "means")
    raises(N, "covars-wrong-shape", _npz_case(lambda a: a.update(covars=a["covars"][..., :2])),
           ValueError, "covars")
    raises(N, "covars-not-positive-definite",
           _npz_case(lambda a: a.update(covars=-a["covars"])), ValueError, "positive definite")
    raises(N, "transmat-backward",
           _npz_case(lambda a: a["transmat"].__setitem__((1, 0), 0.2)), ValueError, "transmat")
    raises(N, "startprob-not-state-1",
           _npz_case(lambda a: a.update(startprob=np.array([0.0, 1.0, 0.0]))), ValueError,
           "startprob")
    raises(N, "durations-wrong-shape", _npz_case(lambda a: a.update(durations=np.ones(7))),
           ValueError, "durations")
    raises(N, "durations-nan",
           _npz_case(lambda a: a.update(durations=_nan_at(a["durations"], np.nan))), ValueError,
           "durations")
    raises(N, "em-n-iter-text", _npz_case(lambda a: a.update(em_n_iter=np.array("many"))),
           ValueError, "em_n_iter")
    raises(N, "em-log-space-esteps-negative",
           _npz_case(lambda a: a.update(em_log_space_esteps=np.array(-3))), ValueError,
           "em_log_space_esteps")
    raises(N, "object-array", _npz_case(lambda a: a.update(means=np.array([None], dtype=object))),
           ValueError, "path")
    raises(N, "empty-file", _npz_bytes(lambda b: b""), ValueError, "path")
    raises(N, "text-file", _npz_bytes(lambda b: b"means = [1, 2]\n"), ValueError, "path")
    raises(N, "npy-not-npz", lambda c: _npy_file(c), ValueError, ".npy")
    raises(N, "json-model-file", _json_as_npz, ValueError, "path")
    for frac in (0.1, 0.5, 0.9, 0.99):
        raises(N, f"truncated-{int(frac * 100)}%",
               _npz_bytes(lambda b, f=frac: b[: int(len(b) * f)]),
               ValueError, "path")
    for pos in (0.3, 0.5, 0.7, 0.95):
        raises(N, f"corrupted-bytes-{int(pos * 100)}%",
               _npz_bytes(lambda b, p=pos: b[: int(len(b) * p)] + bytes(
                   (x ^ 0xA5) for x in b[int(len(b) * p): int(len(b) * p) + 16]) +
                   b[int(len(b) * p) + 16:]), ValueError, "path")
    raises(N, "missing-file", lambda c: rpdhmm.LeftToRightHMM.load(c.scratch() / "none.npz"),
           FileNotFoundError, "none.npz")
    raises(N, "a-directory", lambda c: rpdhmm.LeftToRightHMM.load(c.scratch()), ValueError, "path")


def _json_as_npz(c: Context):
    path = c.scratch() / "m.npz"
    c.model.save(path)
    return rpdhmm.LeftToRightHMM.load(path)


def _npy_file(c: Context):
    path = c.scratch() / "hmm.npz"
    with open(path, "wb") as fh:
        np.save(fh, np.zeros(3))
    return rpdhmm.LeftToRightHMM.load(path)


# --------------------------------------------------------------------------- writers


class _Injected(OSError):
    pass


def _interrupted_write(c: Context, make_old, write, target_name: str, hook: str) -> dict:
    """Write ``target_name`` once (``make_old``), then again with ``hook``
    ("fsync": the data never reaches the disk; "replace"/"rename": the final
    rename fails; "exchange": the atomic swap of two directories fails)
    raising. Returns what a reader would find afterwards."""
    d = c.scratch()
    target = d / target_name
    make_old(target)
    before = _snapshot(target)
    seen_during = []
    owner = rio if hook == "exchange" else os
    real = getattr(owner, hook)

    def failing(*args, **kwargs):
        seen_during.append(_snapshot(target))  # what a reader sees mid-write
        raise _Injected(28, "No space left on device (injected)")

    setattr(owner, hook, failing)
    try:
        write(target)
        raised = None
    except _Injected as err:
        raised = err
    finally:
        setattr(owner, hook, real)
    return {"raised": raised is not None, "hook_called": bool(seen_during),
            "unchanged": _snapshot(target) == before and all(s == before for s in seen_during),
            "leftovers": sorted(p.name for p in d.iterdir() if p.name != target.name)}


def _snapshot(path: Path):
    if path.is_dir():
        return tuple(sorted((str(p.relative_to(path)), p.read_bytes())
                            for p in path.rglob("*") if p.is_file()))
    return path.read_bytes() if path.exists() else None


def _atomic_ok(v: dict) -> bool:
    return v["raised"] and v["hook_called"] and v["unchanged"] and not v["leftovers"]


def _joint_trajectory():
    from rpdhmm import robot

    T, nq = 4, 7
    return robot.JointTrajectory(
        robot_name="pa10", joint_names=tuple(f"j{i}" for i in range(nq)),
        times=np.arange(T) / 30.0, q=np.zeros((T, nq)), targets=np.zeros((T, 3)),
        tool_positions=np.zeros((T, 3)), status=(robot.IKStatus.CONVERGED,) * T,
        position_error=np.zeros(T), orientation_error=np.zeros(T),
        iterations=np.ones(T, dtype=int), lower=-np.ones(nq), upper=np.ones(nq),
        velocity_limits=np.ones(nq), time_scale=1.0, peak_velocity_ratio=0.5)


def _register_writers() -> None:
    W = "writers"

    def file_writers(c):
        other = rpdhmm.Model([rpdhmm.VerbModel("lift", "C3", c.hmm_diag,
                                               rpdhmm.STANDARD_WINDOWS)])
        out = {
            "Model.save": (lambda t: c.model.save(t), lambda t: other.save(t), "m.json"),
            "LeftToRightHMM.save": (lambda t: c.hmm.save(t), lambda t: c.hmm_diag.save(t),
                                    "h.npz"),
            "save_scene": (lambda t: rpdhmm.save_scene(t, c.scene),
                           lambda t: rpdhmm.save_scene(t, rpdhmm.Scene({"a": [1.0, 2.0]})),
                           "s.json"),
            "write_trajectory_csv": (lambda t: rpdhmm.write_trajectory_csv(t, c.traj),
                                     lambda t: rpdhmm.write_trajectory_csv(t, c.traj[:3]),
                                     "t.csv"),
        }
        return out

    def robot_writers():
        from rpdhmm import plotting, robot

        jt = _joint_trajectory()
        jt2 = dataclasses_replace(jt, time_scale=2.0)
        cal = robot.default_calibration()
        return {
            "robot.save_calibration": (lambda t: robot.save_calibration(cal, t),
                                       lambda t: robot.save_calibration(
                                           robot.Calibration(scale=0.002), t), "cal.json"),
            "robot.save_trajectory_csv": (lambda t: robot.save_trajectory_csv(jt, t),
                                          lambda t: robot.save_trajectory_csv(jt2, t), "q.csv"),
            "robot.save_trajectory_npz": (lambda t: robot.save_trajectory_npz(jt, t),
                                          lambda t: robot.save_trajectory_npz(jt2, t), "q.npz"),
            # plot_tool_path saves through the same helper (plotting.save); one
            # figure is enough (rendering takes seconds)
            "plotting.plot_joints": (lambda t: plotting.plot_joints(jt, t),
                                     lambda t: plotting.plot_joints(jt2, t), "joints.png"),
        }

    names = ["Model.save", "LeftToRightHMM.save", "save_scene", "write_trajectory_csv"]
    for name in names:
        for hook in ("fsync", "replace"):
            works(W, f"{name}/{hook}-fails",
                  lambda c, n=name, h=hook: _interrupted_write(c, *file_writers(c)[n], hook=h),
                  _atomic_ok)
    for name in ("robot.save_calibration", "robot.save_trajectory_csv",
                 "robot.save_trajectory_npz", "plotting.plot_joints"):
        for hook in ("fsync",) if name == "plotting.plot_joints" else ("fsync", "replace"):
            works(W, f"{name}/{hook}-fails",
                  lambda c, n=name, h=hook: _interrupted_write(c, *robot_writers()[n], hook=h),
                  _atomic_ok)

    def truth_writer(c, hook):
        def old(t):
            root = _dataset(c)
            return root
        root = _dataset(c)
        gt = {"d1": rdata.GroundTruth("C1", "box")}
        gt2 = {"d1": rdata.GroundTruth("C4", "center")}
        rpdhmm.save_ground_truth(root, gt)
        target = root / "ground_truth.json"
        before = target.read_bytes()
        real = getattr(os, hook)
        setattr(os, hook, lambda *a, **k: (_ for _ in ()).throw(_Injected(28, "injected")))
        try:
            rpdhmm.save_ground_truth(root, gt2)
            raised = False
        except _Injected:
            raised = True
        finally:
            setattr(os, hook, real)
        left = sorted(p.name for p in root.iterdir()
                      if p.name not in ("manifest.json", "trajectories", "ground_truth.json"))
        return {"raised": raised, "hook_called": raised, "unchanged": target.read_bytes() == before,
                "leftovers": left}

    for hook in ("fsync", "replace"):
        works(W, f"save_ground_truth/{hook}-fails", lambda c, h=hook: truth_writer(c, h),
              _atomic_ok)

    def dataset_writer(c, hook="rename"):
        def old(t):
            rpdhmm.save_dataset(t, [c.demo])

        def new(t):
            rpdhmm.save_dataset(t, [c.demo, rpdhmm.Demonstration(
                "raise", "cup", c.traj[:5], rpdhmm.Scene({"box": [1.0, 2.0]}), id="d2")],
                overwrite=True)
        if hook != "rename":
            return _interrupted_write(c, old, new, "ds", hook=hook)
        # the two renames of a system without renameat2(RENAME_EXCHANGE)
        saved, rio._renameat2 = rio._renameat2, False
        try:
            return _interrupted_write(c, old, new, "ds", hook=hook)
        finally:
            rio._renameat2 = saved

    works(W, "save_dataset/rename-fails", dataset_writer, _atomic_ok)
    works(W, "save_dataset/exchange-fails", lambda c: dataset_writer(c, "exchange"), _atomic_ok)


def dataclasses_replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)


# --------------------------------------------------------------------------- command line
#
# argv items are strings, formatted with the input files ("{model}", "{scene}",
# "{traj}", "{ds}", "{cal}") and the case's own empty directory "{out}", or
# callables f(ctx, out) that write a file for the case and return its path.
# Everything under the inputs and under {out} is compared before and after the
# run: a refused command must leave no file behind.

SUBCOMMANDS = ("demo", "simulate", "train", "generate", "recognize", "evaluate", "inspect",
               "execute")


def _cli_inputs(c: Context, root: Path) -> dict[str, Path]:
    """A model of three verbs (raise C1, place-on C2, rotate C3: the context's
    HMM, no learning), a scene, a trajectory, a two-demonstration dataset with
    ground truth and a calibration file."""
    root.mkdir()
    model = rpdhmm.Model([rpdhmm.VerbModel(v, t, c.hmm, rpdhmm.STANDARD_WINDOWS)
                          for v, t in (("raise", "C1"), ("place-on", "C2"), ("rotate", "C3"))])
    paths = {"model": root / "model.json", "scene": root / "scene.json",
             "traj": root / "traj.csv", "ds": root / "ds", "cal": root / "calibration.json"}
    model.save(paths["model"])
    rpdhmm.save_scene(paths["scene"], c.scene)
    rpdhmm.write_trajectory_csv(paths["traj"], c.traj)
    demos = [c.demo, rpdhmm.Demonstration("raise", "cup", c.traj[::-1].copy(),
                                          rpdhmm.Scene({"box": [10.0, 20.0]}), id="d2")]
    rpdhmm.save_dataset(paths["ds"], demos, ground_truth={
        "d1": rdata.GroundTruth("C1", "box"), "d2": rdata.GroundTruth("C1", "box")})
    # the built-in PA-10 calibration, written without importing the robot module
    paths["cal"].write_text(json.dumps(
        {"format": "rpdhmm.calibration", "version": 1, "kind": "plane",
         "scale_m_per_px": 0.0015, "origin_m": [0.42, 0.24, 0.1],
         "image_x_axis": [0.0, -1.0, 0.0], "image_y_axis": [1.0, 0.0, 0.0],
         "image_size_px": [320.0, 240.0]}), encoding="utf-8")
    return paths


@dataclass
class CliRun:
    """What one run of the command line did."""

    argv: list[str]
    code: int | None
    stdout: str
    stderr: str
    #: files created, changed or removed under the inputs and the case's directory
    changed: list[str]
    #: the exception that escaped main(), if one did
    escaped: BaseException | None = None


def _tree(root: Path) -> dict[str, bytes | None]:
    if not root.exists():
        return {}
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
            for p in root.rglob("*")}


def _changes(before: dict, after: dict) -> list[str]:
    return sorted(k for k in before.keys() | after.keys() if before.get(k, 0) != after.get(k, 0))


def _resolve_argv(c: Context, argv, out: Path) -> list[str]:
    names = {k: str(v) for k, v in c.cli_inputs().items()}
    names["out"] = str(out)
    return [str(a(c, out)) if callable(a) else str(a).format(**names) for a in argv]


@contextlib.contextmanager
def _no_debug_variable():
    """RPDHMM_DEBUG=1 would turn the one-line errors into tracebacks."""
    saved = os.environ.pop("RPDHMM_DEBUG", None)
    try:
        yield
    finally:
        if saved is not None:
            os.environ["RPDHMM_DEBUG"] = saved


def _run_cli(c: Context, argv, *, process: bool = False) -> CliRun:
    """rpdhmm argv, in this process (main(argv), stdout and stderr captured)
    or through ``python -m rpdhmm``."""
    from rpdhmm import cli

    out = c.scratch()
    args = _resolve_argv(c, argv, out)
    watched = (out, Path(c._tmp.name) / "cli-inputs")
    before = [_tree(w) for w in watched]
    escaped = None
    with _no_debug_variable():
        if process:
            proc = subprocess.run([sys.executable, "-m", "rpdhmm", *args], capture_output=True,
                                  text=True, timeout=120, cwd=out, env=dict(os.environ),
                                  check=False)
            code, stdout, stderr = proc.returncode, proc.stdout, proc.stderr
        else:
            o, e = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
                try:
                    code = cli.main(args)
                except SystemExit as exc:  # argparse: usage errors, --help
                    code = exc.code if isinstance(exc.code, int) or exc.code is None else 1
                except Exception as exc:  # what the interpreter would print, and status 1
                    escaped, code = exc, 1
                    traceback.print_exc(file=e)
            stdout, stderr = o.getvalue(), e.getvalue()
    changed = [f"{w.name}/{k}" for w, b in zip(watched, before) for k in _changes(b, _tree(w))]
    return CliRun(args, code, stdout, stderr, changed, escaped)


def _robot_available() -> bool:
    try:
        import rpdhmm.robot  # noqa: F401
    except ImportError:
        return False
    return True


def cli_fails(name: str, argv, words=(), *, prog: str | None = None, needs_robot: bool = False,
              process: bool = False) -> None:
    """Register a ``cli`` case: ``rpdhmm argv`` must exit with status 2 and
    one line ``<prog>: error: ...`` on stderr containing every fragment of
    ``words``, print nothing on stdout and leave every file as it was.
    ``prog`` defaults to "rpdhmm <the subcommand in argv>". Cases that get past
    the argument parser of ``execute`` (``needs_robot``) expect the one-line
    "needs Pinocchio" message instead where the robot module cannot be
    imported."""
    words = (words,) if isinstance(words, str) else tuple(words)
    if prog is None:
        sub = next((a for a in argv if isinstance(a, str) and a in SUBCOMMANDS), None)
        prog = f"rpdhmm {sub}" if sub else "rpdhmm"

    def run(c: Context) -> tuple[CliRun, str, tuple[str, ...]]:
        want = ("Pinocchio",) if needs_robot and not _robot_available() else words
        return _run_cli(c, argv, process=process), prog, want

    CASES.append(Case("cli", name, run, "exits", words=words))


def cli_works(name: str, argv, check) -> None:
    """Register a ``cli`` case that must succeed: status 0 and ``check(run)``."""
    works("cli", name, lambda c: _run_cli(c, argv),
          lambda r: r.code == 0 and "Traceback" not in r.stderr and check(r))


def _judge_exit(run: CliRun, prog: str, words: tuple[str, ...]) -> tuple[str, str]:
    err = run.stderr
    lines = err.strip().splitlines()
    shown = " ".join(err.split())[-400:]
    if run.escaped is not None:
        return "traceback", f"{type(run.escaped).__name__} escaped main(): {shown}"
    if "Traceback" in err:
        return "traceback", shown
    if run.code != 2:
        return "wrong-exit-status", f"status {run.code}: {shown}"
    if len(lines) != 1 or not lines[0].startswith(f"{prog}: error: "):
        return "not-one-line", f"expected one line '{prog}: error: ...', got {err[-400:]!r}"
    missing = [w for w in words if w not in err]
    if missing:
        return "message-lacks", f"{shown[:300]} (lacks {missing})"
    if run.stdout:
        return "printed-output", f"stdout: {run.stdout[:200]!r}; {shown}"
    if run.changed:
        return "left-files", f"{run.changed[:5]}; {shown}"
    return "ok", f"exit 2: {lines[0][:300]}"


def _write(name: str, content):
    """An argv item: the file ``name`` in the case's directory with ``content``
    (text, bytes, or a function of the context's input paths returning either)."""
    def make(c: Context, out: Path) -> Path:
        path = out / name
        data = content(c.cli_inputs()) if callable(content) else content
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, bytes):
            path.write_bytes(data)
        else:
            path.write_text(data, encoding="utf-8")
        return path
    return make


def _mkdir(name: str, files: dict[str, str] | None = None):
    """An argv item: the directory ``name`` in the case's directory, with files."""
    def make(c: Context, out: Path) -> Path:
        path = out / name
        path.mkdir(parents=True, exist_ok=True)
        for rel, text in (files or {}).items():
            (path / rel).parent.mkdir(parents=True, exist_ok=True)
            (path / rel).write_text(text, encoding="utf-8")
        return path
    return make


def _copy_dataset(edit_manifest=None, edit_bytes=None, csv: str | bytes | None = None,
                  truth: str | None = None):
    """An argv item: a copy of the input dataset with its manifest edited
    (``edit_manifest(doc)`` in place, or ``edit_bytes(b)``), d1.csv or
    ground_truth.json replaced ("" removes it)."""
    def make(c: Context, out: Path) -> Path:
        path = out / "ds"
        shutil.copytree(c.cli_inputs()["ds"], path)
        manifest = path / "manifest.json"
        if edit_manifest is not None:
            doc = json.loads(manifest.read_text(encoding="utf-8"))
            edit_manifest(doc)
            manifest.write_text(json.dumps(doc), encoding="utf-8")
        if edit_bytes is not None:
            manifest.write_bytes(edit_bytes(manifest.read_bytes()))
        if csv is not None:
            target = path / "trajectories" / "d1.csv"
            target.write_bytes(csv.encode() if isinstance(csv, str) else csv)
        if truth == "":
            (path / "ground_truth.json").unlink()
        elif truth is not None:
            (path / "ground_truth.json").write_text(truth, encoding="utf-8")
        return path
    return make


def _cli_model_bytes(edit):
    return _write("model.json", lambda i: edit(i["model"].read_bytes()))


def _cli_model_doc(edit):
    def text(i):
        doc = json.loads(i["model"].read_text(encoding="utf-8"))
        edit(doc)
        return json.dumps(doc)
    return _write("model.json", text)


def _scene_text(text: str):
    return _write("scene.json", text)


def _cal(edit=None, text=None):
    def content(i):
        if text is not None:
            return text
        doc = json.loads(i["cal"].read_text(encoding="utf-8"))
        edit(doc)
        return json.dumps(doc)
    return _write("cal.json", content)


def _opt(argv: list, option: str, value) -> list:
    """argv with ``option``'s value replaced (or the option added)."""
    out = list(argv)
    if option in out:
        out[out.index(option) + 1] = value
    else:
        out += [option, value]
    return out


def _drop(argv: list, option: str) -> list:
    out = list(argv)
    i = out.index(option)
    return out[:i] + out[i + 2:]


def _half(b: bytes) -> bytes:
    return b[: len(b) // 2]


def _flip(b: bytes, at: float = 0.5) -> bytes:
    i = int(len(b) * at)
    return b[:i] + bytes(x ^ 0xA5 for x in b[i:i + 16]) + b[i + 16:]


_SCENE_HEAD = '{"format": "rpdhmm-scene", "version": 1, "objects": '


def _register_cli() -> None:
    GEN = ["generate", "{model}", "--scene", "{scene}", "--verb", "raise", "--trajector", "cup",
           "--reference", "box"]
    REC = ["recognize", "{model}", "--scene", "{scene}", "--trajectory", "{traj}"]
    TRAIN = ["train", "{ds}", "-o", "{out}/m.json", "--states", "2", "--serial", "-q"]
    EVAL = ["evaluate", "{model}", "{ds}", "-q"]
    EXE = ["execute", *GEN[1:]]
    SIM = ["simulate", "-o", "{out}/sim", "-q"]
    DEMO = ["demo", "--out", "{out}/demo", "--serial", "--no-robot", "-q"]
    F = cli_fails

    # the inputs are valid: each subcommand works on them
    cli_works("works/generate", GEN, lambda r: r.stdout.startswith("x,y\n"))
    cli_works("works/generate-C1-reference-x0",
              _opt(GEN, "--reference", "x0"), lambda r: "relative to x0" in r.stderr)
    cli_works("works/recognize", REC, lambda r: "best:" in r.stdout)
    cli_works("works/inspect", ["inspect", "{model}"], lambda r: "3 verbs" in r.stdout)
    cli_works("works/evaluate", EVAL, lambda r: "2 demonstrations" in r.stdout)
    cli_works("works/train", TRAIN, lambda r: Path(r.argv[3]).is_file())
    cli_works("works/help", ["generate", "--help"], lambda r: "usage: rpdhmm generate" in r.stdout)

    # model files
    F("inspect/model-truncated", ["inspect", _cli_model_bytes(_half)], ("model.json", "JSON"))
    for sub, argv in (("generate", GEN), ("recognize", REC), ("evaluate", EVAL),
                      ("inspect", ["inspect", "{model}"])):
        at = argv.index("{model}")
        F(f"{sub}/model-missing", [*argv[:at], "{out}/none.json", *argv[at + 1:]], "none.json")
    F("execute/model-missing", [*EXE[:1], "{out}/none.json", *EXE[2:]], "none.json",
      needs_robot=True)
    F("generate/model-truncated", [GEN[0], _cli_model_bytes(_half), *GEN[2:]],
      ("model.json", "JSON"))
    F("inspect/model-corrupted", ["inspect", _cli_model_bytes(_flip)], "model.json")
    F("inspect/model-empty", ["inspect", _write("model.json", b"")], ("model.json", "JSON"))
    F("inspect/model-not-utf8", ["inspect", _cli_model_bytes(lambda b: b"\xff\xfe" + b)],
      "model.json")
    F("inspect/model-next-version",
      ["inspect", _cli_model_doc(lambda d: d.update(version=rpdhmm.model.MODEL_VERSION + 1))],
      ("model.json", "'version'"))
    F("inspect/model-newer-version", ["inspect", _cli_model_doc(lambda d: d.update(version=7))],
      ("model.json", "upgrade rpdhmm"))
    F("inspect/model-version-text", ["inspect", _cli_model_doc(lambda d: d.update(version="1"))],
      ("model.json", "'version'"))
    F("inspect/model-is-a-scene", ["inspect", "{scene}"], ("scene.json", "'format'"))
    F("inspect/model-is-a-directory", ["inspect", "{out}"], "directory")
    F("generate/scene-orientation-not-unit",
      [GEN[0], "{model}", "--scene", _write("scene.json", '{"format": "rpdhmm-scene", '
                                            '"version": 1, "objects": {"cup": [1, 2, 0], '
                                            '"box": [3, 4, 0]}, "center": [0, 0, 0], '
                                            '"orientations": {"box": [0.5, 0, 0, 0]}}'),
       *GEN[4:]], ("scene.json", "orientations.box", "|q| = 0.5"))
    F("recognize/model-means-nan",
      [REC[0], _cli_model_doc(lambda d: d["verbs"][0]["hmm"]["means"][0].__setitem__(0, math.nan)),
       *REC[2:]], ("model.json", "means", "finite"))

    # the command line itself
    F("no-arguments", [], ("SUBCOMMAND", "required"))
    F("unknown-subcommand", ["frobnicate"], ("'frobnicate'", "invalid choice"))
    F("unknown-option-before-the-subcommand", ["--frob", "inspect", "{model}"],
      ("unrecognized arguments: --frob",))
    for sub, argv in (("demo", DEMO), ("simulate", SIM), ("train", TRAIN), ("generate", GEN),
                      ("recognize", REC), ("evaluate", EVAL), ("inspect", ["inspect", "{model}"]),
                      ("execute", EXE)):
        F(f"{sub}/unknown-option", [*argv, "--bogus"], ("unrecognized arguments: --bogus",))
    F("inspect/extra-argument", ["inspect", "{model}", "more.json"],
      ("unrecognized arguments: more.json",))

    # missing required arguments and values
    F("inspect/missing-model", ["inspect"], ("MODEL", "required"))
    for opt in ("--scene", "--verb", "--trajector"):
        F(f"generate/missing-{opt[2:]}", _drop(GEN, opt), (opt, "required"))
    F("generate/missing-model", GEN[:1] + GEN[2:], ("MODEL", "required"))
    F("generate/option-without-value", [*GEN, "--seed"], ("--seed", "expected one argument"))
    F("recognize/missing-trajectory", _drop(REC, "--trajectory"), ("--trajectory", "required"))
    F("train/missing-output", _drop(TRAIN, "-o"), ("-o/--output", "required"))
    F("train/missing-dataset", ["train", "-o", "{out}/m.json"], ("DATASET", "required"))
    F("evaluate/missing-dataset", ["evaluate", "{model}"], ("DATASET", "required"))
    F("simulate/missing-output", ["simulate"], ("-o/--output", "required"))
    F("execute/missing-verb", _drop(EXE, "--verb"), ("--verb", "required"))

    # malformed numbers and choices
    for label, v in (("nan", "nan"), ("inf", "inf"), ("negative", "-1"), ("fraction", "1.5"),
                     ("text", "ten"), ("exponent", "1e3"), ("empty", ""),
                     ("huge", "1000000000000")):
        F(f"generate/samples-{label}", [*GEN, "--samples", v], ("argument --samples",))
    for label, v in (("negative", "-1"), ("nan", "nan"), ("2**64", str(2**64)), ("text", "x")):
        F(f"generate/seed-{label}", [*GEN, "--seed", v], ("argument --seed",))
    F("generate/seed-5000-digits", [*GEN, "--seed", "7" * 5000],
      ("argument --seed", "5000 characters"))
    for label, v in (("zero", "0"), ("negative", "-6"), ("text", "6,x"), ("nan", "nan"),
                     ("inf", "inf"), ("empty", ""), ("float", "6.5")):
        F(f"train/states-{label}", _opt(TRAIN, "--states", v), ("argument --states",))
    for label, v in (("zero", "0"), ("negative", "-1"), ("nan", "nan"), ("text", "two")):
        F(f"train/take-{label}", [*TRAIN, "--take", v], ("argument --take",))
    for label, v in (("zero", "0"), ("negative", "-5"), ("inf", "inf")):
        F(f"recognize/top-{label}", [*REC, "--top", v], ("argument --top",))
    for label, v in (("negative", "-1"), ("nan", "nan"), ("fraction", "0.5")):
        F(f"simulate/seed-{label}", [*SIM, "--seed", v], ("argument --seed",))
    F("demo/seed-negative", [*DEMO, "--seed", "-3"], ("argument --seed",))
    F("demo/sizes-zero", [*DEMO, "--sizes", "0"], ("argument --sizes",))
    F("demo/sizes-beyond-TA-9", [*DEMO, "--sizes", "2,12"], ("sizes", "from 1 to 9"))
    F("generate/unknown-anchoring", [*GEN, "--anchoring", "left"],
      ("argument --anchoring", "'left'"))
    F("generate/unknown-pin", [*GEN, "--pin", "none"], ("argument --pin", "'none'"))
    F("execute/unknown-robot", [*EXE, "--robot", "r2d2"], ("argument --robot", "'r2d2'"))
    # --tool-offset x,y,z[,qw,qx,qy,qz]: three or seven finite numbers, a unit quaternion
    COUNT = ("argument --tool-offset", "x,y,z in metres", "three or seven numbers")
    for label, v in (("two-numbers", "0,0.1"), ("four-numbers", "0,0,0.1,1"),
                     ("six-numbers", "0,0,0.1,1,0,0"), ("eight-numbers", "0,0,0.1,1,0,0,0,0"),
                     ("nan", "0,nan,0.1"), ("inf", "0,0,inf"), ("-inf", "0,0,0.1,-inf,0,0,0"),
                     ("text", "0,0,ten"), ("empty", ""), ("empty-item", "0,,0.1"),
                     ("underscore", "0,0,1_0"), ("semicolons", "0;0;0.1"),
                     ("1e400", "0,0,1e400")):
        F(f"execute/tool-offset-{label}", [*EXE, "--tool-offset", v], COUNT)
    UNIT = ("argument --tool-offset", "unit quaternion qw,qx,qy,qz after x,y,z", "within 1e-06")
    for label, v, norm in (("quaternion-norm-2", "0,0,0.1,2,0,0,0", "|q| = 2 "),
                           ("quaternion-zero", "0,0,0.1,0,0,0,0", "|q| = 0 "),
                           ("quaternion-four-digits", "0,0,0.1,0.7071,0,0.7071,0",
                            "|q| = 0.99999041"),
                           ("quaternion-nearly-unit", "0,0,0,1.00001,0,0,0", "|q| = 1.00001")):
        F(f"execute/tool-offset-{label}", [*EXE, "--tool-offset", v], (*UNIT, norm))
    F("execute/tool-offset-without-value", [*EXE, "--tool-offset"],
      ("--tool-offset", "expected one argument"))

    # verbs and objects
    F("generate/unknown-verb", _opt(GEN, "--verb", "fly"), ("'fly'", "verb"))
    F("generate/empty-verb", _opt(GEN, "--verb", ""), ("''", "verb"))
    F("generate/unknown-trajector", _opt(GEN, "--trajector", "ghost"), ("'ghost'", "trajector"))
    F("generate/unknown-reference", _opt(GEN, "--reference", "ghost"), ("'ghost'", "reference"))
    F("generate/C1-without-reference", _drop(GEN, "--reference"), ("--reference", "C1"))
    F("generate/C2-reference-is-the-trajector",
      _opt(_opt(GEN, "--verb", "place-on"), "--reference", "cup"), ("reference", "trajector"))
    F("generate/C2-reference-x0", _opt(_opt(GEN, "--verb", "place-on"), "--reference", "x0"),
      ("reference", "'x0'"))
    F("recognize/unknown-trajector", [*REC, "--trajector", "ghost"], ("'ghost'", "trajector"))
    F("execute/unknown-verb", _opt(EXE, "--verb", "fly"), ("'fly'", "verb"), needs_robot=True)
    F("execute/unknown-trajector", _opt(EXE, "--trajector", "ghost"), ("'ghost'", "trajector"),
      needs_robot=True)

    # scene and trajectory files
    def with_scene(argv, item):
        return _opt(argv, "--scene", item)
    F("generate/scene-missing", with_scene(GEN, "{out}/none.json"), "none.json")
    F("generate/scene-is-a-directory", with_scene(GEN, "{out}"), "directory")
    F("generate/scene-truncated", with_scene(GEN, _scene_text(_SCENE_HEAD + '{"cup": [1')),
      ("scene.json", "JSON"))
    for label, pos in (("nan", "[NaN, 60]"), ("infinity", "[Infinity, 60]"),
                       ("text", '"250,60"'), ("1e400", "[1e400, 60]"),
                       ("four-coordinates", "[1, 2, 3, 4]")):
        F(f"generate/scene-position-{label}",
          with_scene(GEN, _scene_text(_SCENE_HEAD + '{"cup": ' + pos + ', "box": [110, 75]}}')),
          ("scene.json", "objects.cup"))
    F("generate/scene-without-objects", with_scene(GEN, _scene_text(_SCENE_HEAD + "{}}")),
      ("scene.json", "at least one object"))
    F("generate/scene-3d-for-a-2d-model",
      with_scene(GEN, _scene_text(_SCENE_HEAD + '{"cup": [1, 2, 3], "box": [4, 5, 6]}, '
                                                '"center": [0, 0, 0]}')), ("scene", "dimension"))
    F("recognize/scene-missing", with_scene(REC, "{out}/none.json"), "none.json")

    def with_traj(text):
        return _opt(REC, "--trajectory", _write("t.csv", text))
    F("recognize/trajectory-missing", _opt(REC, "--trajectory", "{out}/none.csv"), "none.csv")
    F("recognize/trajectory-is-a-directory", _opt(REC, "--trajectory", "{out}"),
      ("trajectory", "directory"))
    for label, text in (("empty", ""), ("header-only", "x,y\n"),
                        ("nan-cell", "x,y\n250,60\nnan,61\n"),
                        ("inf-cell", "x,y\n250,60\ninf,61\n"),
                        ("text-cell", "x,y\n250,60\nabc,61\n"),
                        ("3d-in-a-2d-scene", "x,y,z\n250,60,0\n251,61,0\n"),
                        ("not-utf8", b"\xff\xfex,y\n1,2\n"),
                        ("truncated-row", "x,y\n250,60\n251,")):
        F(f"recognize/trajectory-{label}", with_traj(text), ("t.csv", "trajectory"))
    F("recognize/trajectory-one-frame", with_traj("x,y\n250,60\n"),
      ("trajectory", "at least 5 frames"))

    # dataset directories
    def train_on(item):
        return [TRAIN[0], item, *TRAIN[2:]]

    def evaluate_on(item):
        return [*EVAL[:2], item, *EVAL[3:]]
    F("train/dataset-missing", train_on("{out}/nowhere"), ("nowhere", "not a dataset directory"))
    F("train/dataset-is-a-file", train_on("{model}"), ("model.json", "not a dataset directory"))
    F("train/dataset-without-manifest", train_on(_mkdir("empty")), "manifest.json")
    F("train/manifest-truncated", train_on(_copy_dataset(edit_bytes=_half)),
      ("manifest.json", "JSON"))
    F("train/manifest-corrupted", train_on(_copy_dataset(edit_bytes=lambda b: _flip(b, 0.3))),
      "manifest.json")
    F("train/manifest-version-2", train_on(_copy_dataset(lambda d: d.update(version=2))),
      ("manifest.json", "'version'"))
    F("train/manifest-missing-verb",
      train_on(_copy_dataset(lambda d: d["demonstrations"][0].pop("verb"))),
      ("manifest.json", "'verb'"))
    F("train/manifest-no-demonstrations",
      train_on(_copy_dataset(lambda d: d.update(demonstrations=[]), truth="")),
      ("ds", "at least one demonstration"))
    F("train/csv-missing",
      train_on(_copy_dataset(lambda d: d["demonstrations"][0].update(
          trajectory="trajectories/none.csv"))), ("'trajectory'", "does not exist"))
    F("train/csv-nan-cell", train_on(_copy_dataset(csv="x,y\n110,75\nnan,2\n")),
      ("d1.csv", "line 3"))
    # (the trajector left out of the manifest's objects: it is then at the first row)
    one_frame = _copy_dataset(lambda d: d["demonstrations"][0]["objects"].pop("cup"),
                              csv="x,y\n250,60\n")
    F("train/one-frame-demonstration", train_on(one_frame), ("frames", "'d1'"))
    F("evaluate/dataset-missing", evaluate_on("{out}/nowhere"), "nowhere")
    F("evaluate/manifest-truncated", evaluate_on(_copy_dataset(edit_bytes=_half)),
      ("manifest.json", "JSON"))
    F("evaluate/no-demonstration-of-the-model's-verbs",
      evaluate_on(_copy_dataset(lambda d: [e.update(verb="jump-over")
                                           for e in d["demonstrations"]])),
      ("no demonstration", "raise"))
    F("evaluate/ground-truth-unknown-id",
      evaluate_on(_copy_dataset(truth='{"format": "rpdhmm-ground-truth", "version": 1, '
                                      '"demonstrations": {"zz": {"type": "C1", '
                                      '"reference": "box"}}}')), ("ground_truth.json", "'zz'"))
    F("evaluate/demonstration-too-short", evaluate_on(one_frame),
      ("demonstration 'd1'", "trajectory"))

    # calibration files
    def with_cal(item):
        return [*EXE, "--calibration", item]
    F("execute/calibration-missing", with_cal("{out}/none.json"), "none.json", needs_robot=True)
    F("execute/calibration-is-a-directory", with_cal("{out}"), "directory", needs_robot=True)
    for label, item, words in (
        ("truncated", _cal(text='{"format": "rpdhmm.calibration", "vers'), ("cal.json", "JSON")),
        ("deep-nesting", _cal(text="[" * 100000 + "]" * 100000), ("cal.json", "nested")),
        ("not-utf8", _write("cal.json", b"\xff\xfe{}"), ("cal.json", "UTF-8")),
        ("5000-digit-int", _cal(text='{"version": ' + "1" * 5000 + "}"), ("cal.json", "digits")),
        ("scale-1e400-int", _cal(lambda d: d.update(scale_m_per_px=10**400)),
         ("cal.json", "scale")),
        ("scale-nan", _cal(lambda d: d.update(scale_m_per_px=math.nan)), ("cal.json", "scale")),
        ("scale-negative", _cal(lambda d: d.update(scale_m_per_px=-1.0)), ("cal.json", "scale")),
        ("wrong-format", _cal(lambda d: d.update(format="rpdhmm-model")), ("cal.json", "format")),
        ("unknown-kind", _cal(lambda d: d.update(kind="cube")), ("cal.json", "kind")),
    ):
        F(f"execute/calibration-{label}", with_cal(item), words, needs_robot=True)

    # outputs
    F("generate/output-directory-missing", [*GEN, "-o", "{out}/no/t.csv"],
      ("-o/--output", "does not exist"))
    F("generate/output-is-a-directory", [*GEN, "-o", "{out}"], ("-o/--output", "directory"))
    F("generate/output-under-a-file",
      [*GEN, "-o", lambda c, out: _write("f.txt", "x")(c, out) / "t.csv"],
      ("-o/--output", "f.txt"))
    F("generate/output-is-the-model", [*GEN, "-o", "{model}"], ("-o/--output", "input MODEL"))
    F("generate/output-is-the-scene", [*GEN, "-o", "{scene}"], ("-o/--output", "input --scene"))
    F("generate/plot-directory-missing", [*GEN, "--plot", "{out}/no/t.png"],
      ("--plot", "does not exist"))
    F("generate/output-and-plot-the-same-file", [*GEN, "-o", "{out}/t.csv", "--plot",
                                                  "{out}/t.csv"], ("--plot", "both write"))
    F("generate/plot-is-a-sample-file", [*GEN, "-o", "{out}/t.csv", "--samples", "2", "--plot",
                                         "{out}/t_sample2.csv"], ("--plot", "both write"))
    F("train/output-directory-missing", _opt(TRAIN, "-o", "{out}/no/m.json"),
      ("-o/--output", "does not exist"))
    F("train/output-is-a-directory", _opt(TRAIN, "-o", "{out}"), ("-o/--output", "directory"))
    F("train/output-is-the-manifest", _opt(TRAIN, "-o", "{ds}/manifest.json"),
      ("-o/--output", "input DATASET"))
    F("train/output-is-the-ground-truth", _opt(TRAIN, "-o", "{ds}/ground_truth.json"),
      ("-o/--output", "input DATASET"))
    F("evaluate/json-directory-missing", [*EVAL, "--json", "{out}/no/e.json"],
      ("--json", "does not exist"))
    F("evaluate/json-is-a-directory", [*EVAL, "--json", "{out}"], ("--json", "directory"))
    F("evaluate/json-is-the-model", [*EVAL, "--json", "{model}"], ("--json", "input MODEL"))
    F("execute/output-directory-missing", [*EXE, "-o", "{out}/no/q.csv"],
      ("-o/--output", "does not exist"), needs_robot=True)
    F("execute/npz-is-the-output", [*EXE, "-o", "{out}/q.csv", "--npz", "{out}/q.csv"],
      ("--npz", "both write"), needs_robot=True)
    F("execute/plot-directory-missing", [*EXE, "--plot", "{out}/no/p"],
      ("--plot", "does not exist"), needs_robot=True)
    F("execute/output-is-the-calibration",
      [*EXE, "--calibration", "{cal}", "-o", "{cal}"], ("-o/--output", "input --calibration"),
      needs_robot=True)
    F("simulate/output-is-a-file", _opt(SIM, "-o", _write("f.txt", "x")),
      ("-o/--output", "expected a directory"))
    F("simulate/output-under-a-file",
      _opt(SIM, "-o", lambda c, out: _write("f.txt", "x")(c, out) / "sim"),
      ("-o/--output", "f.txt"))
    F("simulate/TA-9-exists", _opt(SIM, "-o", _mkdir("sim", {"TA-9/mine.txt": "keep"})),
      ("TA-9", "--force"))
    F("simulate/RA-5-exists-nothing-written",
      _opt(SIM, "-o", _mkdir("sim", {"RA-5/mine.txt": "keep"})), ("RA-5", "--force"))
    # one policy for every output: a file is replaced (requests.csv needed --force before);
    # only a data set, replaced whole, does
    cli_works("simulate/requests-exists-is-replaced",
              _opt(SIM, "-o", _mkdir("sim", {"requests.csv": "mine"})),
              lambda r: Path(r.argv[2], "requests.csv").read_text(
                  encoding="utf-8").startswith("id,verb,"))
    F("simulate/requests-is-a-directory-with-force",
      [*_opt(SIM, "-o", _mkdir("sim", {"requests.csv/x": "mine"})), "--force"],
      ("requests.csv", "directory"))
    F("simulate/TA-9-is-a-file-with-force",
      [*_opt(SIM, "-o", _mkdir("sim", {"TA-9": "mine"})), "--force"],
      ("TA-9", "expected a directory"))
    F("demo/out-is-a-file", _opt(DEMO, "--out", _write("f.txt", "x")),
      ("--out", "expected a directory"))

    # through a real interpreter: the status and stderr a shell sees
    F("process/unknown-subcommand", ["frobnicate"], ("'frobnicate'", "invalid choice"),
      process=True)
    F("process/model-truncated", ["inspect", _cli_model_bytes(_half)], ("model.json", "JSON"),
      process=True)


# --------------------------------------------------------------------------- special outputs
#
# Outputs that are not plain new files: '-', a symbolic link, a FIFO, a device
# node, a socket, a file with its own permissions. What users of other Unix
# tools expect: '-' is standard output (text outputs only), a link is written
# through, a FIFO or a device is written in place, a replaced file keeps its
# mode.


class _FifoReader:
    """A FIFO ``name`` in the case's directory and a thread that reads it to
    the end (what the writer sent is ``data`` after ``join``)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.data: bytes | None = None
        self.path: Path | None = None
        self._thread = None

    def __call__(self, c: Context, out: Path) -> Path:
        import threading

        self.path = out / self.name
        os.mkfifo(self.path)

        def read() -> None:
            with open(self.path, "rb") as fh:  # waits for the writer
                self.data = fh.read()
        self._thread = threading.Thread(target=read, daemon=True)
        self._thread.start()
        return self.path

    def join(self) -> bytes | None:
        if self._thread is not None:
            self._thread.join(timeout=30)
        return self.data


def _device(name: str):
    """An argv item: a character device like /dev/null (1, 3) named ``name``
    in the case's directory (a link to /dev/null where mknod is not allowed)."""
    def make(c: Context, out: Path) -> Path:
        path = out / name
        try:
            os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        except (PermissionError, AttributeError):
            os.symlink(os.devnull, path)
        return path
    return make


def _link(name: str, to: str):
    """An argv item: a symbolic link ``name`` -> ``to`` in the case's directory."""
    def make(c: Context, out: Path) -> Path:
        os.symlink(to, out / name)
        return out / name
    return make


def _with_mode(name: str, mode: int, content: str = "old\n"):
    def make(c: Context, out: Path) -> Path:
        path = _write(name, content)(c, out)
        os.chmod(path, mode)
        return path
    return make


def _socket_file(name: str):
    def make(c: Context, out: Path) -> Path:
        import socket

        path = out / name
        sock = socket.socket(socket.AF_UNIX)
        sock.bind(str(path))
        sock.close()
        return path
    return make


def _safe(check):
    """``check``, False where it raises (an output that is not what it should be)."""
    def run(v) -> bool:
        try:
            return bool(check(v))
        except Exception:
            return False
    return run


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _run_cli_elsewhere(c: Context, argv) -> CliRun:
    """_run_cli with a scratch directory as the working directory; the run
    records whether a file named '-' was left there (``dash_file``)."""
    here = os.getcwd()
    os.chdir(c.scratch())
    try:
        run = _run_cli(c, argv)
        run.dash_file = os.path.lexists("-")  # type: ignore[attr-defined]
    finally:
        os.chdir(here)
    return run


def _no_dash_file(run: CliRun) -> bool:
    """'-' was standard output, not a file named '-'."""
    return not run.dash_file  # type: ignore[attr-defined]


def _special_library_cases(S: str) -> None:
    def fifo_write(c: Context, write, name: str):
        reader = _FifoReader(name)
        path = reader(c, c.scratch())
        write(path)
        data = reader.join()
        plain = path.parent / ("plain-" + name)
        write(plain)
        expected = plain.read_bytes()
        if name.endswith(".npz") and data is not None:
            # a zip written to a pipe (no seeking) differs in bytes, not in content
            got = path.parent / ("got-" + name)
            got.write_bytes(data)
            with np.load(got) as a, np.load(plain) as b:
                same = sorted(a.files) == sorted(b.files) and all(
                    np.array_equal(a[k], b[k]) for k in a.files)
            got.unlink()
            data = expected if same else data
        return {"still_fifo": stat.S_ISFIFO(os.lstat(path).st_mode), "data": data,
                "expected": expected,
                "leftovers": sorted(p.name for p in path.parent.iterdir()
                                    if p.name not in (name, plain.name))}

    def fifo_ok(v):
        return v["still_fifo"] and v["data"] == v["expected"] and not v["leftovers"]

    writers = {
        "Model.save": (lambda c: c.model.save, "m.json"),
        "LeftToRightHMM.save": (lambda c: c.hmm.save, "h.npz"),
        "save_scene": (lambda c: (lambda t: rpdhmm.save_scene(t, c.scene)), "s.json"),
        "write_trajectory_csv": (lambda c: (lambda t: rpdhmm.write_trajectory_csv(t, c.traj)),
                                 "t.csv"),
    }
    for name, (make, target) in writers.items():
        works(S, f"{name}/fifo-written-in-place",
              lambda c, m=make, t=target: fifo_write(c, m(c), t), _safe(fifo_ok))

    def through_link(c: Context, write, name: str, dangling: bool):
        d = c.scratch()
        real = d / "real" / name
        real.parent.mkdir()
        if not dangling:
            real.write_bytes(b"old")
        link = d / name
        link.symlink_to(real)
        write(link)
        return {"link": link.is_symlink() and os.readlink(link) == str(real),
                "written": real.is_file() and real.read_bytes() != b"old",
                "leftovers": sorted(p.name for d2 in (d, real.parent) for p in d2.iterdir()
                                    if p.name not in (name, "real"))}

    def link_ok(v):
        return v["link"] and v["written"] and not v["leftovers"]

    for name, (make, target) in writers.items():
        works(S, f"{name}/symlink-written-through",
              lambda c, m=make, t=target: through_link(c, m(c), t, False), _safe(link_ok))
    works(S, "Model.save/dangling-symlink-creates-its-target",
          lambda c: through_link(c, c.model.save, "m.json", True), _safe(link_ok))

    def keeps_mode(c: Context, write, name: str, mode: int):
        path = c.scratch() / name
        path.write_bytes(b"old")
        os.chmod(path, mode)
        write(path)
        return {"mode": oct(_mode(path)), "want": oct(mode), "written": path.read_bytes() != b"old"}

    for name, (make, target) in writers.items():
        works(S, f"{name}/keeps-mode-0600", lambda c, m=make, t=target: keeps_mode(
            c, m(c), t, 0o600), _safe(lambda v: v["mode"] == v["want"] and v["written"]))
    works(S, "write_trajectory_csv/keeps-mode-0751", lambda c: keeps_mode(
        c, lambda t: rpdhmm.write_trajectory_csv(t, c.traj), "t.csv", 0o751),
        _safe(lambda v: v["mode"] == v["want"] and v["written"]))

    def device_write(c: Context, write):
        d = c.scratch()
        path = _device("null")(c, d)
        before = os.lstat(path)
        write(path)
        after = os.lstat(path)
        return {"same_node": (before.st_ino, before.st_mode) == (after.st_ino, after.st_mode),
                "leftovers": sorted(p.name for p in d.iterdir() if p.name != "null")}

    for name, (make, _target) in writers.items():
        works(S, f"{name}/device-written-in-place", lambda c, m=make: device_write(c, m(c)),
              _safe(lambda v: v["same_node"] and not v["leftovers"]))

    def refused(c: Context, write, make_target):
        d = c.scratch()
        path = make_target(c, d)
        try:
            write(path)
        except OSError as err:
            return {"error": str(err), "path": str(path)}
        return {"error": None, "path": str(path)}

    def names_the_path(v):
        return v["error"] is not None and v["path"] in v["error"] and ".tmp" not in v["error"]

    works(S, "Model.save/directory-refused-naming-it",
          lambda c: refused(c, c.model.save, _mkdir("m.json")), _safe(names_the_path))
    works(S, "Model.save/socket-refused-naming-it",
          lambda c: refused(c, c.model.save, _socket_file("m.sock")), _safe(names_the_path))
    works(S, "write_trajectory_csv/symlink-loop-refused-naming-it",
          lambda c: refused(c, lambda t: rpdhmm.write_trajectory_csv(t, c.traj),
                            _link("loop.csv", "loop.csv")), _safe(names_the_path))

    def dataset_through_link(c: Context):
        d = c.scratch()
        real = d / "real-ds"
        rpdhmm.save_dataset(real, [c.demo])
        link = d / "ds"
        link.symlink_to(real)
        rpdhmm.save_dataset(link, [c.demo, rpdhmm.Demonstration(
            "raise", "cup", c.traj[:5], rpdhmm.Scene({"box": [1.0, 2.0]}), id="d2")],
            overwrite=True)
        return {"link": link.is_symlink(), "ids": [x.id for x in rpdhmm.load_dataset(real)],
                "entries": sorted(p.name for p in d.iterdir())}

    works(S, "save_dataset/symlink-written-through", dataset_through_link,
          _safe(lambda v: v["link"] and v["ids"] == ["d1", "d2"]
                and v["entries"] == ["ds", "real-ds"]))


def _register_special_outputs() -> None:
    S = "special-files"
    GEN = ["generate", "{model}", "--scene", "{scene}", "--verb", "raise", "--trajector", "cup",
           "--reference", "box"]
    TRAIN = ["train", "{ds}", "-o", "{out}/m.json", "--states", "2", "--serial", "-q"]
    EVAL = ["evaluate", "{model}", "{ds}", "-q"]
    EXE = ["execute", *GEN[1:]]

    def exits(name, argv, words, needs_robot=False):
        """A cli_fails case of this category, run in a scratch working
        directory (a '-' taken for a file name must not land here)."""
        words = (words,) if isinstance(words, str) else tuple(words)
        sub = next(a for a in argv if isinstance(a, str) and a in SUBCOMMANDS)

        def run(c: Context):
            want = ("Pinocchio",) if needs_robot and not _robot_available() else words
            return _run_cli_elsewhere(c, argv), f"rpdhmm {sub}", want
        CASES.append(Case(S, name, run, "exits", words=words))

    def cli_ok(name, argv, check):
        works(S, name, lambda c: _run_cli_elsewhere(c, argv),
              _safe(lambda r: r.code == 0 and "Traceback" not in r.stderr and check(r)))

    # '-' is standard output for the text outputs
    cli_ok("generate/output-dash-is-stdout", [*GEN, "-o", "-"],
           lambda r: r.stdout.startswith("x,y\n") and "rpdhmm generate:" in r.stderr
           and _no_dash_file(r))
    cli_ok("train/output-dash-is-stdout", [*TRAIN[:3], "-", *TRAIN[4:]],
           lambda r: json.loads(r.stdout)["format"] == "rpdhmm-model"
           and "rpdhmm train:" in r.stderr and _no_dash_file(r))
    cli_ok("evaluate/json-dash-is-stdout", [*EVAL, "--json", "-"],
           lambda r: json.loads(r.stdout)["demonstrations"] == 2
           and "rpdhmm evaluate:" in r.stderr and _no_dash_file(r))
    exits("generate/plot-dash-refused", [*GEN, "--plot", "-"],
          ("--plot", "'-' (standard output) is not supported", "binary"))
    exits("generate/output-and-plot-dash", [*GEN, "-o", "-", "--plot", "-"], ("--plot", "'-'"))
    exits("generate/samples-with-output-dash", [*GEN, "-o", "-", "--samples", "2"],
          ("--samples", "-o FILE"))
    exits("simulate/output-dash-refused", ["simulate", "-o", "-", "-q"],
          ("-o/--output", "'-'", "directory"))
    exits("demo/out-dash-refused", ["demo", "--out", "-", "--serial", "--no-robot", "-q"],
          ("--out", "'-'", "directory"))
    exits("execute/npz-dash-refused", [*EXE, "--npz", "-"], ("--npz", "'-'", "binary"),
          needs_robot=True)
    exits("execute/plot-dash-refused", [*EXE, "--plot", "-"], ("--plot", "'-'", "PREFIX"),
          needs_robot=True)

    # FIFOs and device nodes are written in place, never replaced
    fifo = _FifoReader("t.csv")
    cli_ok("generate/output-fifo-written-in-place", [*GEN, "-o", fifo],
           lambda r: fifo.join() is not None and fifo.join().startswith(b"x,y\n")
           and stat.S_ISFIFO(os.lstat(fifo.path).st_mode))
    cli_ok("generate/output-device-written-in-place", [*GEN, "-o", _device("null")],
           lambda r: not Path(r.argv[-1]).is_file() and "wrote" in r.stdout)
    cli_ok("generate/output-and-plot-the-same-device",
           [*GEN, "-o", _device("null"), "--plot", lambda c, out: out / "null"],
           lambda r: not Path(r.argv[-1]).is_file())
    exits("generate/output-socket-refused", [*GEN, "-o", _socket_file("t.sock")],
          ("-o/--output", "t.sock", "socket"))

    # symbolic links are written through
    def link_kept(r, name="t.csv", real="real.csv"):
        d = Path(r.argv[-1]).parent
        return ((d / name).is_symlink() and (d / real).is_file()
                and (d / real).read_text(encoding="utf-8").startswith("x,y\n"))
    cli_ok("generate/output-symlink-written-through",
           [*GEN, "-o", lambda c, out: (_write("real.csv", "old")(c, out),
                                        _link("t.csv", "real.csv")(c, out))[1]], link_kept)
    cli_ok("generate/output-dangling-symlink-creates-its-target",
           [*GEN, "-o", _link("t.csv", "real.csv")], link_kept)
    exits("generate/output-symlink-to-the-model",
          [*GEN, "-o", lambda c, out: _link("m.json", str(c.cli_inputs()["model"]))(c, out)],
          ("-o/--output", "input MODEL"))
    exits("generate/output-symlink-to-a-directory", [*GEN, "-o", _link("t.csv", ".")],
          ("-o/--output", "directory"))
    exits("generate/output-symlink-into-a-missing-directory",
          [*GEN, "-o", _link("t.csv", "no/real.csv")], ("-o/--output", "does not exist"))
    exits("generate/output-symlink-loop", [*GEN, "-o", _link("t.csv", "t.csv")],
          ("-o/--output", "t.csv", "symbolic links"))

    # a replaced file keeps its permissions
    cli_ok("generate/output-keeps-mode-0600", [*GEN, "-o", _with_mode("p.csv", 0o600)],
           lambda r: _mode(r.argv[-1]) == 0o600
           and Path(r.argv[-1]).read_text(encoding="utf-8").startswith("x,y\n"))
    cli_ok("train/output-keeps-mode-0640", _opt(TRAIN, "-o", _with_mode("m.json", 0o640)),
           lambda r: _mode(r.argv[3]) == 0o640
           and rpdhmm.Model.load(r.argv[3]) is not None)

    _special_library_cases(S)

    # every output is checked before the work, the figure format too
    cli_fails("generate/plot-unknown-format-nothing-written",
              [*GEN, "-o", "{out}/t.csv", "--plot", "{out}/t.xyz"],
              ("--plot", "t.xyz", ".png", "'.xyz'"))
# --------------------------------------------------------------------------- special inputs
#
# Every loader meets a FIFO, a device node, a socket, a directory and symbolic
# links in and out of a dataset. A FIFO case cannot hang even where a loader
# (wrongly) opens it: _fifo's helper thread opens and closes the write end now
# and then, so a blocked reader sees an empty file and the case fails instead.
# Cases that would read /dev/zero run the loader in a child interpreter with a
# memory limit and a timeout (_in_child).


def _fifo(path: Path) -> Path:
    """A FIFO at ``path`` that nothing writes to; see the comment above."""
    os.mkfifo(path)

    def unblock() -> None:
        for _ in range(40):
            time.sleep(0.25)
            try:
                fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:  # no reader (ENXIO), or the case's directory is gone
                continue
            os.close(fd)

    threading.Thread(target=unblock, daemon=True).start()
    return path


def _socket_at(path: Path) -> Path:
    """A Unix socket bound at ``path`` (the socket itself is closed again)."""
    import socket

    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(path))
    return path


class _ChildFailure(RuntimeError):
    """The call in the child interpreter hung, ran out of memory or raised an
    exception the case does not expect."""


_CHILD = r"""
import json, resource, sys
spec = json.loads(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (spec["memory"], spec["memory"]))
import importlib
fn = importlib.import_module(spec["module"])
for part in spec["function"].split("."):
    fn = getattr(fn, part)
try:
    fn(*spec["args"])
    out = {"returned": True}
except BaseException as err:
    out = {"type": type(err).__name__, "mro": [k.__name__ for k in type(err).__mro__],
           "message": str(err)[:2000]}
print(json.dumps(out))
"""


def _in_child(module: str, function: str, *args: str, seconds: float = 60.0,
              memory: int = 2**30):
    """``module.function(*args)`` in a fresh interpreter limited to ``memory``
    bytes of address space and ``seconds``: its exception is raised here again
    (DataError, ModelFormatError, ValueError or TypeError), anything else
    (a hang, MemoryError, a crash) as :class:`_ChildFailure`."""
    here = str(Path(__file__).resolve().parent)
    package = str(Path(rpdhmm.__file__).resolve().parent.parent)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([package, here, os.environ.get("PYTHONPATH", "")]))
    spec = {"module": module, "function": function, "args": list(args), "memory": memory}
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(spec)],
                              capture_output=True, text=True, timeout=seconds, env=env,
                              check=False)
    except subprocess.TimeoutExpired:
        raise _ChildFailure(f"{function} did not return within {seconds:g} s") from None
    try:
        out = json.loads(proc.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError):
        raise _ChildFailure(f"{function}: the child exited with status {proc.returncode}: "
                            f"{proc.stderr[-300:]}") from None
    if out.get("returned"):
        return "returned"
    known = {"ModelFormatError": rpdhmm.ModelFormatError, "DataError": rdata.DataError,
             "ValueError": ValueError, "TypeError": TypeError}
    for name in out["mro"]:
        if name in known:
            raise known[name](out["message"])
    raise _ChildFailure(f"{out['type']} in the child: {out['message'][:300]}")


def _dataset_with(edit):
    """A case: load the context's dataset after ``edit(root, c)`` changed it."""
    def run(c):
        root = _dataset(c)
        rpdhmm.save_ground_truth(root, {"d1": rdata.GroundTruth("C1", "box")})
        edit(root, c)
        return rpdhmm.load_dataset(root)
    return run


def _truth_with(edit):
    def run(c):
        root = _dataset(c)
        rpdhmm.save_ground_truth(root, {"d1": rdata.GroundTruth("C1", "box")})
        edit(root, c)
        return rpdhmm.load_ground_truth(root)
    return run


def _replace_by(path: Path, make) -> None:
    path.unlink()
    make(path)


def _outside(c: Context, path: Path, text: str | None = None) -> None:
    """Replace ``path`` by a symbolic link to a copy outside the dataset."""
    other = c.scratch() / path.name
    other.write_bytes(path.read_bytes() if text is None else text.encode())
    path.unlink()
    path.symlink_to(other)


def _loader_of(kind: str):
    """(file name, writer of a valid file, loader) of each single-file loader."""
    from rpdhmm import robot

    return {
        "scene": ("scene.json", lambda c, p: rpdhmm.save_scene(p, c.scene), rpdhmm.load_scene),
        "model": ("model.json", lambda c, p: c.model.save(p), rpdhmm.Model.load),
        "hmm-npz": ("hmm.npz", lambda c, p: c.hmm.save(p), rpdhmm.LeftToRightHMM.load),
        "calibration": ("cal.json", lambda c, p: robot.save_calibration(
            robot.default_calibration(), p), robot.load_calibration),
        "joint-csv": ("q.csv", lambda c, p: robot.save_trajectory_csv(_joint_trajectory(), p),
                      robot.load_trajectory_csv),
        "joint-npz": ("q.npz", lambda c, p: robot.save_trajectory_npz(_joint_trajectory(), p),
                      robot.load_trajectory_npz),
    }[kind]


_LOADER_EXC = {"scene": rdata.DataError, "model": rpdhmm.ModelFormatError}


def _single_file(kind: str, make):
    """A case: the loader of ``kind`` on ``make(path)`` in a scratch directory."""
    def run(c):
        name, _, load = _loader_of(kind)
        path = c.scratch() / name
        return load(make(path))
    return run


def _valid_then(kind: str, edit):
    """A case: a valid file of ``kind``, then ``edit(path, c)``, then its loader."""
    def run(c):
        name, write, load = _loader_of(kind)
        path = c.scratch() / name
        write(c, path)
        edit(path, c)
        return load(path)
    return run


def _link_to(target: str):
    def make(path: Path) -> Path:
        path.symlink_to(target)
        return path
    return make


def _category_cli(category: str, name: str, argv, words=(), *, needs_robot: bool = False):
    """A command-line case (see :func:`cli_fails`) in another category."""
    cli_fails(name, argv, words, needs_robot=needs_robot)
    CASES[-1].category = category


def _fifo_item(name: str):
    """An argv item: a FIFO ``name`` in the case's directory."""
    def make(c: Context, out: Path) -> Path:
        return _fifo(out / name)
    return make


def _dataset_item(edit):
    """An argv item: a copy of the command line's dataset after ``edit(root)``."""
    def make(c: Context, out: Path) -> Path:
        path = out / "ds"
        shutil.copytree(c.cli_inputs()["ds"], path)
        edit(path)
        return path
    return make


def _register_special_inputs() -> None:
    S = "special-files"
    DE = rdata.DataError
    MF = rpdhmm.ModelFormatError
    # FIFOs: refused without waiting for a writer
    raises(S, "manifest-is-a-fifo",
           _dataset_with(lambda r, c: _replace_by(r / "manifest.json", _fifo)), DE,
           ("manifest.json", "FIFO"))
    raises(S, "trajectory-csv-is-a-fifo",
           _dataset_with(lambda r, c: _replace_by(r / "trajectories" / "d1.csv", _fifo)), DE,
           ("d1.csv", "'trajectory'", "FIFO"))
    raises(S, "ground-truth-is-a-fifo",
           _truth_with(lambda r, c: _replace_by(r / "ground_truth.json", _fifo)), DE,
           ("ground_truth.json", "FIFO"))
    for kind in ("scene", "model", "hmm-npz", "calibration", "joint-csv", "joint-npz"):
        name = _loader_of(kind)[0]
        raises(S, f"{kind}-is-a-fifo", _single_file(kind, _fifo),
               _LOADER_EXC.get(kind, ValueError), (name, "FIFO"))
        raises(S, f"{kind}-is-a-socket", _single_file(kind, _socket_at),
               _LOADER_EXC.get(kind, ValueError), (name, "socket"))
    # device nodes, directly and through symbolic links
    raises(S, "scene-is-dev-null", lambda c: rpdhmm.load_scene("/dev/null"), DE,
           ("/dev/null", "character device"))
    raises(S, "model-is-dev-null", lambda c: rpdhmm.Model.load("/dev/null"), MF,
           ("/dev/null", "character device"))
    raises(S, "scene-is-a-link-to-dev-zero",
           lambda c: _in_child("rpdhmm", "load_scene",
                               str(_link_to("/dev/zero")(c.scratch() / "scene.json"))),
           DE, ("scene.json", "character device"))
    raises(S, "model-is-a-link-to-dev-zero",
           lambda c: _in_child("rpdhmm", "Model.load",
                               str(_link_to("/dev/zero")(c.scratch() / "model.json"))),
           MF, ("model.json", "character device"))
    raises(S, "trajectory-csv-is-a-link-to-dev-zero",
           lambda c: _in_child("rpdhmm", "load_dataset", str(_zero_dataset(c))),
           DE, ("'trajectory'", "symbolic link", "/dev/zero"))
    # symbolic links that lead out of the dataset
    raises(S, "trajectory-csv-links-out-of-the-dataset",
           _dataset_with(lambda r, c: _outside(c, r / "trajectories" / "d1.csv")), DE,
           ("manifest.json", "'trajectory'", "symbolic link", "out of the dataset"))
    raises(S, "trajectories-directory-links-out-of-the-dataset",
           _dataset_with(lambda r, c: _link_directory_out(c, r / "trajectories")), DE,
           ("'trajectory'", "symbolic link", "out of the dataset"))
    raises(S, "manifest-links-out-of-the-dataset",
           _dataset_with(lambda r, c: _outside(c, r / "manifest.json")), DE,
           ("manifest.json", "symbolic link", "out of it"))
    raises(S, "ground-truth-links-out-of-the-dataset",
           _truth_with(lambda r, c: _outside(c, r / "ground_truth.json")), DE,
           ("ground_truth.json", "symbolic link", "out of it"))
    raises(S, "trajectory-csv-is-a-dangling-link-out",
           _dataset_with(lambda r, c: _replace_by(r / "trajectories" / "d1.csv",
                                                  _link_to("/nonexistent/d1.csv"))), DE,
           ("'trajectory'", "symbolic link"))
    # what stays allowed: links inside the dataset, a dataset that is a link,
    # files named on the command line that are links to regular files
    works(S, "trajectory-csv-links-inside-the-dataset",
          _dataset_with(lambda r, c: _link_inside(r)), lambda v: v[0].T == 40 and v[1].T == 40)
    works(S, "dataset-directory-is-a-link", _linked_dataset, lambda v: len(v) == 2)
    for kind in ("scene", "model", "hmm-npz", "calibration"):
        works(S, f"{kind}-is-a-link-to-a-regular-file",
              _valid_then(kind, lambda p, c: _outside(c, p)), lambda v: v is not None)
    # directories where a file is expected
    for kind in ("calibration", "joint-csv", "joint-npz"):
        raises(S, f"{kind}-is-a-directory", _single_file(kind, lambda p: (p.mkdir(), p)[1]),
               ValueError, (_loader_of(kind)[0], "directory"))
    # the command line
    GEN = ["generate", "{model}", "--scene", "{scene}", "--verb", "raise", "--trajector", "cup",
           "--reference", "box"]
    REC = ["recognize", "{model}", "--scene", "{scene}", "--trajectory", "{traj}"]
    _category_cli(S, "cli/generate-scene-is-a-fifo", _opt(GEN, "--scene", _fifo_item("s.json")),
                  ("s.json", "FIFO"))
    _category_cli(S, "cli/generate-model-is-a-fifo", [GEN[0], _fifo_item("m.json"), *GEN[2:]],
                  ("m.json", "FIFO"))
    _category_cli(S, "cli/inspect-model-is-a-fifo", ["inspect", _fifo_item("m.json")],
                  ("m.json", "FIFO"))
    _category_cli(S, "cli/recognize-trajectory-is-a-fifo",
                  _opt(REC, "--trajectory", _fifo_item("t.csv")), ("t.csv", "FIFO"))
    _category_cli(S, "cli/train-csv-is-a-fifo",
                  ["train", _dataset_item(lambda r: _replace_by(r / "trajectories" / "d1.csv",
                                                                _fifo)),
                   "-o", "{out}/m.json", "--serial", "-q"], ("d1.csv", "FIFO"))
    _category_cli(S, "cli/evaluate-ground-truth-is-a-fifo",
                  ["evaluate", "{model}",
                   _dataset_item(lambda r: _replace_by(r / "ground_truth.json", _fifo)), "-q"],
                  ("ground_truth.json", "FIFO"))
    _category_cli(S, "cli/execute-calibration-is-a-fifo",
                  ["execute", *GEN[1:], "--calibration", _fifo_item("cal.json")],
                  ("cal.json", "FIFO"), needs_robot=True)
    _category_cli(S, "cli/train-csv-links-out-of-the-dataset",
                  ["train", _dataset_item(_link_csv_to_etc), "-o", "{out}/m.json", "--serial",
                   "-q"], ("'trajectory'", "symbolic link"))


def _zero_dataset(c: Context) -> Path:
    root = _dataset(c)
    _replace_by(root / "trajectories" / "d1.csv", _link_to("/dev/zero"))
    return root


def _link_directory_out(c: Context, directory: Path) -> None:
    other = c.scratch() / "elsewhere"
    shutil.copytree(directory, other)
    shutil.rmtree(directory)
    directory.symlink_to(other, target_is_directory=True)


def _link_inside(root: Path) -> None:
    """d2.csv becomes a link to a copy of it elsewhere inside the dataset."""
    (root / "copies").mkdir()
    shutil.copy(root / "trajectories" / "d2.csv", root / "copies" / "d2.csv")
    (root / "trajectories" / "d2.csv").unlink()
    (root / "trajectories" / "d2.csv").symlink_to(Path("..") / "copies" / "d2.csv")


def _linked_dataset(c: Context):
    root = _dataset(c)
    link = c.scratch() / "link"
    link.symlink_to(root, target_is_directory=True)
    return rpdhmm.load_dataset(link)


def _link_csv_to_etc(root: Path) -> None:
    _replace_by(root / "trajectories" / "d1.csv", _link_to("/etc/hostname"))


# --------------------------------------------------------------------------- unicode digits

#: Digits that Python's int(), float() and the regular expression \d read as
#: 0-9, by script (the CSV reader and the command line accept 0-9 only).
_OTHER_DIGITS = {
    "arabic-indic": "\u0661\u0662",
    "extended-arabic-indic": "\u06f1\u06f2",
    "full-width": "\uff11\uff12",
    "devanagari": "\u0967\u0968",
    "bengali": "\u09e7\u09e8",
    "thai": "\u0e51\u0e52",
    "mathematical-bold": "\U0001d7cf\U0001d7d0",
}


def _register_unicode_digits() -> None:
    U = "unicode-digits"
    DE = rdata.DataError
    for script, digits in _OTHER_DIGITS.items():
        raises(U, f"csv/{script}-cell", _edit_csv(f"x,y\n110,75\n{digits},2\n"), DE,
               ("d1.csv", "line 3", "0-9"))
    raises(U, "csv/mixed-ascii-and-arabic-indic", _edit_csv("x,y\n110,75\n1\u0662,2\n"), DE,
           ("d1.csv", "line 3", "U+0662"))
    raises(U, "csv/arabic-indic-exponent", _edit_csv("x,y\n110,75\n1e\u0662,2\n"), DE,
           ("d1.csv", "line 3"))
    raises(U, "csv/arabic-indic-fraction", _edit_csv("x,y\n110,75\n1.\u0665,2\n"), DE,
           ("d1.csv", "line 3"))
    raises(U, "csv/full-width-first-row", _edit_csv("x,y\n\uff11\uff11\uff10,75\n1,2\n"), DE,
           ("d1.csv", "line 2"))
    raises(U, "read_trajectory_csv/full-width",
           lambda c: rpdhmm.read_trajectory_csv(_written(c, "t.csv", "x,y\n\uff11,\uff12\n")),
           DE, ("t.csv", "line 2", "0-9"))
    works(U, "csv/ascii-digits-still-read",
          _dataset_with(lambda r, c: (r / "trajectories" / "d1.csv").write_text(
              _first_row(c) + "+1.5e2,-.25\n")),
          lambda v: v[0].trajectory[1].tolist() == [150.0, -0.25])
    raises(U, "scene/arabic-indic-json-number",
           lambda c: _scene_file(c, _SCENE_HEAD + '{"a": [\u0661, 2]}}'), DE, "scene.json")
    raises(U, "joint-csv/arabic-indic", lambda c: _joint_csv(c, "time,j1\n0,\u0661\n"),
           ValueError, "q.csv")
    # the command line: every integer option
    TRAIN = ["train", "{ds}", "-o", "{out}/m.json", "--serial", "-q"]
    GEN = ["generate", "{model}", "--scene", "{scene}", "--verb", "raise", "--trajector", "cup",
           "--reference", "box"]
    REC = ["recognize", "{model}", "--scene", "{scene}", "--trajectory", "{traj}"]
    cases = (
        ("train/states-full-width", [*TRAIN, "--states", "\uff16"], "--states"),
        ("train/states-arabic-indic-in-a-list", [*TRAIN, "--states", "6,\u0661\u0660"],
         "--states"),
        ("train/take-full-width", [*TRAIN, "--take", "\uff13"], "--take"),
        ("train/take-devanagari", [*TRAIN, "--take", "\u0969"], "--take"),
        ("simulate/seed-arabic-indic", ["simulate", "-o", "{out}/sim", "--seed", "\u0663"],
         "--seed"),
        ("generate/samples-full-width", [*GEN, "--samples", "\uff12"], "--samples"),
        ("generate/seed-thai", [*GEN, "--seed", "\u0e51"], "--seed"),
        ("recognize/top-arabic-indic", [*REC, "--top", "\u0663"], "--top"),
        ("generate/orientation-arabic-indic", [*GEN, "--orientation", "\u0661,0,0,0"],
         "--orientation"),
        ("execute/tool-offset-arabic-indic", ["execute", *GEN[1:], "--tool-offset",
                                              "0,0,\u0661"], "--tool-offset"),
        ("execute/tool-offset-full-width", ["execute", *GEN[1:], "--tool-offset",
                                            "0,0,0.1,\uff11,0,0,0"], "--tool-offset"),
    )
    for name, argv, option in cases:
        _category_cli(U, f"cli/{name}", argv, (option, "0-9"))
    _category_cli(U, "cli/train-states-underscore", [*TRAIN, "--states", "1_0"], "--states")


def _first_row(c: Context) -> str:
    """The header and first row of d1.csv: the trajector's position x(0)."""
    return "x,y\n" + ",".join(repr(float(v)) for v in c.traj[0]) + "\n"


def _written(c: Context, name: str, text: str) -> Path:
    path = c.scratch() / name
    path.write_text(text, encoding="utf-8")
    return path


def _joint_csv(c: Context, text: str):
    from rpdhmm import robot

    return robot.load_trajectory_csv(_written(c, "q.csv", text))


# --------------------------------------------------------------------------- duplicate keys


def _dup(text: str, first: str, again: str) -> str:
    """``text`` with ``again`` written right after the first ``first``."""
    assert first in text, first
    return text.replace(first, f"{first}, {again}", 1)


def _model_text(edit):
    """A case: the context's model file with its JSON text edited, loaded."""
    def run(c):
        path = c.scratch() / "model.json"
        c.model.save(path)
        path.write_text(edit(path.read_text(encoding="utf-8")), encoding="utf-8")
        return rpdhmm.Model.load(path)
    return run


def _register_duplicate_keys() -> None:
    K = "duplicate-keys"
    DE = rdata.DataError
    MF = rpdhmm.ModelFormatError
    # model files: every level
    raises(K, "model/top-level-verbs", _model_text(
        lambda t: _dup(t, f'"version": {json.loads(t)["version"]}', '"verbs": []')), MF,
        ("model.json", "'verbs'", "twice"))
    raises(K, "model/top-level-format", _model_text(
        lambda t: _dup(t, '"format": "rpdhmm-model"', '"format": "rpdhmm-model"')), MF,
        ("model.json", "'format'", "twice"))
    raises(K, "model/verb-type", _model_text(
        lambda t: _dup(t, '"type": "C1"', '"type": "C3"')), MF,
        ("model.json", "verbs[0].type", "twice"))
    raises(K, "model/verb-name", _model_text(
        lambda t: _dup(t, '"verb": "raise"', '"verb": "lower"')), MF,
        ("model.json", "verbs[0].verb", "twice"))
    raises(K, "model/hmm-params", _model_text(
        lambda t: _dup(t, '"covariance_type": "full"', '"covariance_type": "diag"')), MF,
        ("model.json", "verbs[0].hmm.params.covariance_type", "twice"))
    raises(K, "model/hmm-durations", _model_text(
        lambda t: t.replace('"durations": [', '"durations": [1, 2, 3], "durations": [', 1)), MF,
        ("model.json", "durations", "twice"))
    raises(K, "model/training", _model_text(
        lambda t: t.replace('"training": {', '"training": {}, "training": {', 1)), MF,
        ("model.json", "training", "twice"))
    raises(K, "model/hmm-means", _model_text(
        lambda t: t.replace('"hmm": {', '"hmm": {"means": [], ', 1)), MF,
        ("model.json", "verbs[0].hmm.means", "twice"))
    # the dataset's files
    raises(K, "manifest/description-object",
           _edit_manifest(lambda d: Text(json.dumps(d)[:-1] + ', "description": '
                                         '{"by": "me", "by": "you"}}')), DE,
           ("manifest.json", "description.by", "twice"))
    raises(K, "manifest/top-level-demonstrations",
           _edit_manifest(lambda d: Text(_dup(json.dumps(d), '"version": 1',
                                              '"demonstrations": []'))), DE,
           ("manifest.json", "'demonstrations'", "twice"))
    raises(K, "manifest/center",
           _edit_manifest(lambda d: Text(_dup(json.dumps(d), '"center": [160.0, 120.0]',
                                              '"center": [0.0, 0.0]'))), DE,
           ("manifest.json", "'center'", "twice"))
    raises(K, "scene/objects",
           lambda c: _scene_file(c, _SCENE_HEAD + '{"a": [1, 2]}, "objects": {"b": [3, 4]}}'),
           DE, ("scene.json", "'objects'", "twice"))
    raises(K, "scene/center",
           lambda c: _scene_file(c, _SCENE_HEAD + '{"a": [1, 2]}, "center": [1, 2], '
                                                  '"center": [3, 4]}'),
           DE, ("scene.json", "'center'", "twice"))
    raises(K, "scene/format",
           lambda c: _scene_file(c, '{"format": "rpdhmm-scene", "format": "rpdhmm-scene", '
                                    '"version": 1, "objects": {"a": [1, 2]}}'),
           DE, ("scene.json", "'format'", "twice"))
    raises(K, "ground-truth/entry-type",
           lambda c: _truth_text(c, '{"d1": {"type": "C1", "type": "C3", "reference": "box"}}'),
           DE, ("ground_truth.json", "'type'", "twice"))
    raises(K, "ground-truth/demonstration-id",
           lambda c: _truth_text(c, '{"d1": {"type": "C1", "reference": "box"}, '
                                    '"d1": {"type": "C3", "reference": "x0"}}'),
           DE, ("ground_truth.json", "'d1'", "twice"))
    # calibration and HMM .npz parameters
    raises(K, "calibration/scale", lambda c: _calibration_text(c, lambda t: _dup(
        t, '"scale_m_per_px": 0.0015', '"scale_m_per_px": 0.002')), ValueError,
        ("cal.json", "scale_m_per_px", "twice"))
    raises(K, "calibration/kind", lambda c: _calibration_text(c, lambda t: _dup(
        t, '"kind": "plane"', '"kind": "transform"')), ValueError, ("cal.json", "kind", "twice"))
    raises(K, "hmm-npz/params", _npz_case(lambda a: a.update(params=np.array(
        _dup(str(a["params"]), '"n_states": 3', '"n_states": 2')))), ValueError,
        ("params", "n_states", "twice"))
    # the command line
    _category_cli(K, "cli/inspect-verb-type-twice",
                  ["inspect", _write("model.json", lambda i: _dup(
                      i["model"].read_text(encoding="utf-8"), '"type": "C1"', '"type": "C3"'))],
                  ("model.json", "verbs[0].type", "twice"))
    _category_cli(K, "cli/execute-calibration-key-twice",
                  ["execute", "{model}", "--scene", "{scene}", "--verb", "raise", "--trajector",
                   "cup", "--reference", "box", "--calibration", _write("cal.json", lambda i: _dup(
                       i["cal"].read_text(encoding="utf-8"), '"kind": "plane"',
                       '"kind": "plane"'))],
                  ("cal.json", "kind", "twice"), needs_robot=True)


def _truth_text(c: Context, entries: str):
    root = _dataset(c)
    (root / "ground_truth.json").write_text(
        '{"format": "rpdhmm-ground-truth", "version": 1, "demonstrations": ' + entries + "}")
    return rpdhmm.load_ground_truth(root)


def _calibration_text(c: Context, edit):
    from rpdhmm import robot

    path = c.scratch() / "cal.json"
    path.write_text(edit(json.dumps(robot.default_calibration().to_dict())), encoding="utf-8")
    return robot.load_calibration(path)


# --------------------------------------------------------------------------- resource bounds


def _sparse(path: Path, size: int) -> Path:
    """``path`` as a file of ``size`` bytes that takes no disk space (a hole)."""
    with open(path, "ab") as fh:
        fh.truncate(size)
    return path


def _over_limit(path: Path) -> Path:
    from rpdhmm import limits

    return _sparse(path, limits.MAX_INPUT_BYTES + 1)


def _npz_header(path: Path, arrays: dict[str, tuple[tuple[int, ...], str]]) -> Path:
    """An .npz whose arrays have only headers (shape, dtype) and 16 bytes of data."""
    import zipfile

    with zipfile.ZipFile(path, "w") as zf:
        for name, (shape, dtype) in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(
                buf, {"descr": np.dtype(dtype).str, "fortran_order": False, "shape": shape})
            zf.writestr(f"{name}.npy", buf.getvalue() + bytes(16))
    return path


def _npz_bomb(path: Path) -> Path:
    """An .npz of one array of zeros whose uncompressed size passes the limit;
    written in 1 MiB pieces, a few hundred KiB on disk."""
    import zipfile

    from rpdhmm import limits

    n = (limits.MAX_INPUT_BYTES + 2**20) // 8
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("means.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "<f8", "fortran_order": False, "shape": (n,)})
            chunk = bytes(2**20)
            left = n * 8
            while left:
                fh.write(chunk[: min(left, len(chunk))])
                left -= min(left, len(chunk))
    return path


def _long_verb(c: Context, durations) -> rpdhmm.VerbModel:
    import copy

    hmm = copy.deepcopy(c.hmm)
    hmm.durations_ = np.asarray(durations, dtype=float)
    return rpdhmm.VerbModel("raise", "C1", hmm, rpdhmm.STANDARD_WINDOWS)


def _long_model_file(c: Context, durations) -> Path:
    path = c.scratch() / "model.json"
    rpdhmm.Model([_long_verb(c, durations)]).save(path)
    return path


def generate_from_file(path: str) -> None:
    """Load a model file and generate its verb "raise" in a fixed scene (for
    :func:`_in_child`)."""
    scene = rpdhmm.Scene({"cup": [250.0, 60.0], "box": [110.0, 75.0]})
    rpdhmm.Model.load(path).generate(scene, "raise", "cup", "box")


def _register_resource_bounds() -> None:
    R = "resource-bounds"
    DE = rdata.DataError
    L = "MAX_INPUT_BYTES"
    # files beyond the size limit: refused from their size, before reading
    raises(R, "manifest-beyond-the-size-limit",
           _dataset_with(lambda r, c: _over_limit(r / "manifest.json")), DE,
           ("manifest.json", "64 MiB", L))
    raises(R, "trajectory-csv-beyond-the-size-limit",
           _dataset_with(lambda r, c: _over_limit(r / "trajectories" / "d1.csv")), DE,
           ("d1.csv", "'trajectory'", L))
    raises(R, "ground-truth-beyond-the-size-limit",
           _truth_with(lambda r, c: _over_limit(r / "ground_truth.json")), DE,
           ("ground_truth.json", L))
    for kind in ("scene", "model", "hmm-npz", "calibration", "joint-csv", "joint-npz"):
        raises(R, f"{kind}-beyond-the-size-limit", _single_file(kind, _over_limit),
               _LOADER_EXC.get(kind, ValueError), (_loader_of(kind)[0], L))
    works(R, "trajectory-csv-of-100000-frames",
          _dataset_with(lambda r, c: (r / "trajectories" / "d1.csv").write_text(
              _first_row(c) + "".join(f"{110 + i % 7},75\n" for i in range(10**5 - 1)))),
          lambda v: v[0].T == 10**5)
    # .npz headers that declare more than the archive holds: no allocation
    raises(R, "hmm-npz-header-declares-10^12-means",
           _single_file("hmm-npz", lambda p: _npz_header(p, {"means": ((10**12,), "<f8")})),
           ValueError, ("LeftToRightHMM.load", "'means'", "shape (1000000000000,)"))
    raises(R, "hmm-npz-header-declares-2^40-by-6-covars",
           _single_file("hmm-npz", lambda p: _npz_header(p, {"covars": ((2**40, 6), "<f8")})),
           ValueError, ("'covars'", "fit"))
    raises(R, "hmm-npz-uncompressed-beyond-the-size-limit", _single_file("hmm-npz", _npz_bomb),
           ValueError, ("hmm.npz", "uncompressed", L))
    raises(R, "joint-npz-header-declares-10^12-times",
           _single_file("joint-npz", lambda p: _npz_header(p, {"times": ((10**12,), "<f8")})),
           ValueError, ("q.npz", "'times'", "fit"))
    raises(R, "hmm-npy-header-declares-10^12",
           _single_file("hmm-npz", lambda p: (p.write_bytes(_npy_header_only((10**12,))), p)[1]),
           ValueError, ("LeftToRightHMM.load", ".npy"))
    # resample: sizes checked before allocating
    raises(R, "resample-to-10^12-frames", lambda c: rpdhmm.resample(c.traj, 10**12), ValueError,
           ("resample", "'n_frames'", "MAX_ARRAY_ELEMENTS", "at most 67108864 frames"))
    raises(R, "resample-to-2^62-frames", lambda c: rpdhmm.resample(c.traj, 2**62), ValueError,
           ("'n_frames'", "MAX_ARRAY_ELEMENTS"))
    raises(R, "resample-one-frame-to-10^12", lambda c: rpdhmm.resample(c.traj[:1], 10**12),
           ValueError, "'n_frames'")
    works(R, "resample-to-a-million-frames", lambda c: rpdhmm.resample(c.traj, 10**6).shape,
          lambda v: v == (10**6, 2))
    raises(R, "resample_orientations-to-10^12-frames",
           lambda c: rpdhmm.resample_orientations(_QUATS[1], 10**12), ValueError,
           ("resample_orientations", "'n_frames'", "MAX_ARRAY_ELEMENTS", "m = 4"))
    # generation: the length and the sampled positions are bounded
    G = "MAX_GENERATED_FRAMES"
    raises(R, "generate-durations-beyond-the-frame-limit",
           lambda c: rpdhmm.Model([_long_verb(c, [70_000] * 3)]).generate(
               c.scene, "raise", "cup", "box"), ValueError, ("generate", "durations", G))
    raises(R, "generate-durations-1e7-from-a-file",
           lambda c: _in_child("badinput", "generate_from_file",
                               str(_long_model_file(c, [1e7] * 3))),
           ValueError, ("generate", "durations", G, "3e+07 frames"))
    raises(R, "generate-durations-1e300",
           lambda c: rpdhmm.Model([_long_verb(c, [1e300, 1.0, 1.0])]).generate(
               c.scene, "raise", "cup", "box"), ValueError, ("durations", G))
    works(R, "model-with-long-durations-still-loads",
          lambda c: rpdhmm.Model.load(_long_model_file(c, [1e7] * 3))["raise"].n_states,
          lambda v: v == 3)
    works(R, "generate-just-below-the-frame-limit",
          lambda c: rpdhmm.Model([_long_verb(c, [33_000] * 3)]).generate(
              c.scene, "raise", "cup", "box").trajectory.shape, lambda v: v == (99_002, 2))
    raises(R, "generate-samples-beyond-the-position-limit",
           lambda c: c.model.generate(c.scene, "raise", "cup", "box", samples=500_000),
           ValueError, ("samples", "MAX_SAMPLED_FRAMES"))
    GEN = ["generate", _write("model.json", lambda i: _long_model_text(i, [70_000] * 3)),
           "--scene", "{scene}", "--verb", "raise", "--trajector", "cup", "--reference", "box"]
    _category_cli(R, "cli/generate-durations-beyond-the-frame-limit", GEN, ("durations", G))
    _category_cli(R, "cli/generate-1000-samples-of-12000-frames",
                  [GEN[0], _write("model.json", lambda i: _long_model_text(i, [4_000] * 3)),
                   *GEN[2:], "--samples", "1000", "-o", "{out}/t.csv"],
                  ("samples", "MAX_SAMPLED_FRAMES"))
    _category_cli(R, "cli/recognize-trajectory-beyond-the-size-limit",
                  ["recognize", "{model}", "--scene", "{scene}", "--trajectory",
                   lambda c, out: _over_limit(out / "t.csv")], ("t.csv", L))
    _category_cli(R, "cli/train-manifest-beyond-the-size-limit",
                  ["train", _dataset_item(lambda r: _over_limit(r / "manifest.json")), "-o",
                   "{out}/m.json", "--serial", "-q"], ("manifest.json", L))


def _npy_header_only(shape) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return buf.getvalue() + bytes(16)


def _long_model_text(inputs: dict[str, Path], durations) -> str:
    doc = json.loads(inputs["model"].read_text(encoding="utf-8"))
    for verb in doc["verbs"]:
        verb["hmm"]["durations"] = list(durations)
    return json.dumps(doc)


# --------------------------------------------------------------------------- magnitudes


def _scaled_demos(c: Context, scale: float = 1.0, offset: float = 0.0, part: str = "all"):
    """The context's two demonstrations with positions ``x * scale + offset``
    (``part``: "all", "object" for the static object only, "center")."""
    out = []
    for i, traj in enumerate((c.traj, c.traj[::-1].copy())):
        box = np.array([110.0, 75.0])
        center = np.array([160.0, 120.0])
        if part == "all":
            traj, box, center = (v * scale + offset for v in (traj, box, center))
        elif part == "object":
            box = box * scale + offset
        elif part == "center":
            center = center * scale + offset
        out.append(rpdhmm.Demonstration("raise", "cup", traj, rpdhmm.Scene({"box": box}, center),
                                        id=f"d{i + 1}"))
    return out


def _learn(demos):
    return rpdhmm.learn(demos, config=rpdhmm.LearnerConfig(state_counts=(3,)),
                        executor="serial")


def _learn_and_generate(c: Context, offset: float):
    models, _ = _learn(_scaled_demos(c, offset=offset))
    d = _scaled_demos(c, offset=offset)[0]
    vm = models["raise"]
    ref = "box" if vm.type in ("C1", "C2") else None
    return rpdhmm.Model([vm]).generate(d.scene, "raise", "cup", ref).trajectory - offset


def _register_magnitudes() -> None:
    G = "magnitudes"
    B = "MAX_COORDINATE"
    for label, scale in (("1e80", 1e80), ("1e300", 1e300), ("-1e80", -1e80),
                         ("just-beyond-the-bound", 1.1e13)):
        raises(G, f"learn/coordinates-{label}", lambda c, s=scale: _learn(_scaled_demos(c, s)),
               ValueError, ("learn", "demonstrations", B, "trajectory of demonstration 'd1'"))
    raises(G, "learn/offset-1e80", lambda c: _learn(_scaled_demos(c, offset=1e80)), ValueError,
           ("learn", B, "1e+80"))
    raises(G, "learn/static-object-at-1e80",
           lambda c: _learn(_scaled_demos(c, 1e80, part="object")), ValueError,
           ("learn", B, "object 'box' of demonstration 'd1'"))
    raises(G, "learn/center-at-1e300",
           lambda c: _learn(_scaled_demos(c, 1e300, part="center")), ValueError,
           ("learn", B, "center of demonstration 'd1'"))
    raises(G, "learn/near-the-float-maximum",
           lambda c: _learn(_scaled_demos(c, 1.7e308 / 300.0)), ValueError, ("learn", B))
    works(G, "learn/offset-1e12-learns-and-generates",
          lambda c: _learn_and_generate(c, 1e12), lambda v: _finite(v) and v.shape[1] == 2)
    works(G, "Demonstration/holds-1e300",
          lambda c: _scaled_demos(c, 1e300)[0].trajectory, lambda v: _finite(v))
    works(G, "dataset/round-trip-at-1e300",
          lambda c: _saved_and_loaded(c, _scaled_demos(c, 1e300)),
          lambda v: np.array_equal(v[0], v[1]))
    raises(G, "recognize/trajectory-at-1e300",
           lambda c: c.model.recognize(c.scene, c.traj * 1e300, trajector="cup"), ValueError,
           ("recognize", "'trajectory'", B))
    raises(G, "recognize/trajectory-at-1e80",
           lambda c: c.model.recognize(c.scene, c.traj + 1e80, trajector="cup"), ValueError,
           ("recognize", "'trajectory'", B))
    raises(G, "recognize/scene-object-at-1e80",
           lambda c: c.model.recognize(rpdhmm.Scene({"cup": [250.0, 60.0], "box": [1e80, 0.0]}),
                                       c.traj, trajector="cup"), ValueError,
           ("recognize", "'scene'", "object 'box'", B))
    _category_cli(G, "cli/train-on-an-object-at-1e80",
                  ["train", _dataset_item(_far_object), "-o", "{out}/m.json", "--serial", "-q"],
                  ("learn", B, "object 'box'"))
    _category_cli(G, "cli/recognize-a-trajectory-at-1e300",
                  ["recognize", "{model}", "--scene", "{scene}", "--trajectory",
                   _write("t.csv", lambda i: "x,y\n" + "".join(
                       f"{x!r},{x / 2!r}\n" for x in np.linspace(1e300, 2e300, 40).tolist()))],
                  ("'trajectory'", B))


def _far_object(root: Path) -> None:
    path = root / "manifest.json"
    doc = json.loads(path.read_text(encoding="utf-8"))
    doc["demonstrations"][0]["objects"]["box"] = [1e80, 75.0]
    path.write_text(json.dumps(doc), encoding="utf-8")


def _saved_and_loaded(c: Context, demos):
    root = c.scratch() / "ds"
    rpdhmm.save_dataset(root, demos)
    return demos[0].trajectory, rpdhmm.load_dataset(root)[0].trajectory


# --------------------------------------------------------------------------- inspect


def _register_cli_inspect_training() -> None:
    """``rpdhmm inspect`` on model files whose learner report (``training``)
    has fields of the wrong type: refused when the model is loaded."""
    def with_training(**fields):
        def text(i):
            doc = json.loads(i["model"].read_text(encoding="utf-8"))
            doc["verbs"][0]["training"] = fields
            return json.dumps(doc)
        return ["inspect", _write("model.json", text)]

    for label, fields, words in (
        ("cv-scores-list", {"cv_scores": [1, 2]}, "training.cv_scores"),
        ("cv-scores-string", {"cv_scores": "6: -3.2"}, "training.cv_scores"),
        ("cv-score-a-string", {"cv_scores": {"6": "-3.2"}}, "training.cv_scores"),
        ("cv-score-an-object", {"cv_scores": {"6": {"a": 1}}}, "training.cv_scores"),
        ("cv-score-400-digits", {"cv_scores": {"6": 10**400}}, "training.cv_scores"),
        ("cv-score-true", {"cv_scores": {"6": True}}, "training.cv_scores"),
        ("references-string", {"references": "box box"}, "training.references"),
        ("references-numbers", {"references": [1, 2]}, "training.references"),
        ("references-object", {"references": {"a": "box"}}, "training.references"),
        ("demonstration-ids-number", {"references": ["box"], "demonstration_ids": 3},
         "training.demonstration_ids"),
        ("demonstration-ids-too-few", {"references": ["box", "box"], "demonstration_ids": ["a"]},
         "training.demonstration_ids"),
        ("n-demonstrations-list", {"n_demonstrations": [1]}, "training.n_demonstrations"),
        ("n-demonstrations-negative", {"n_demonstrations": -1}, "training.n_demonstrations"),
        ("n-demonstrations-true", {"n_demonstrations": True}, "training.n_demonstrations"),
    ):
        cli_fails(f"inspect/training-{label}", with_training(**fields),
                  ("model.json", "verbs[0]", words))
    cli_works("works/inspect-training-of-other-fields",
              with_training(notes={"free": ["any", 1]}, cv_scores={"6": None, "10": -3}),
              lambda r: "6: n/a" in r.stdout and "10: -3.000" in r.stdout)


def _short_dataset(rows: int):
    """An argv item: the input dataset with d1.csv cut to its first ``rows`` frames."""
    def make(c: Context, out: Path) -> Path:
        path = _copy_dataset()(c, out)
        csv = path / "trajectories" / "d1.csv"
        lines = csv.read_text(encoding="utf-8").splitlines()
        csv.write_text("\n".join(lines[: rows + 1]) + "\n", encoding="utf-8")
        return path
    return make


def _register_cli_degenerate() -> None:
    """Degenerate requests: refused with the reason, or done with a warning
    that says what was not done and why (category ``cli``)."""
    GEN = ["generate", "{model}", "--scene", "{scene}", "--verb", "raise", "--trajector", "cup",
           "--reference", "box"]
    TRAIN = ["train", "{ds}", "-o", "{out}/m.json", "--serial", "-q"]
    REC = ["recognize", "{model}", "--scene", "{scene}", "--trajectory", "{traj}"]
    F = cli_fails

    def warned(*words):
        return lambda r: (Path(r.argv[3]).is_file() and "rpdhmm train: warning: " in r.stderr
                          and all(w in r.stderr for w in words))

    # state counts: an upper bound, and what the demonstrations allow (40 frames: 38 feature
    # frames; the model of the inputs has 3 states per verb)
    F("train/states-above-the-bound", [*TRAIN, "--states", "1000000"],
      ("argument --states", "'1000000'", "from 1 to 1000"))
    F("train/states-longer-than-every-demonstration", [*TRAIN, "--states", "39,40"],
      ("state_counts", "at most 38 states", "'raise'", "'d1'", "40 frames", "got 39, 40"))
    F("train/states-longer-than-an-8-frame-demonstration",
      [TRAIN[0], _short_dataset(8), *TRAIN[2:], "--states", "7"],
      ("at most 6 states", "'d1'", "8 frames", "got 7"))
    cli_works("works/train-states-3-on-an-8-frame-demonstration",
              [TRAIN[0], _short_dataset(8), *TRAIN[2:], "--states", "3"],
              warned("'raise'", "reference search uses 6 states instead of 10", "'d1'"))
    cli_works("works/train-states-partly-too-long", [*TRAIN, "--states", "2,39,50"],
              warned("state counts 39, 50 not tried", "at most 38"))
    # one demonstration per verb
    F("train/take-1", [*TRAIN, "--take", "1"], ("argument --take", "'1'", "cross-validated"))
    cli_works("works/train-a-verb-with-one-demonstration",
              [TRAIN[0], _copy_dataset(lambda d: d["demonstrations"].pop(), truth=""),
               *TRAIN[2:], "--states", "2"], warned("single demonstration", "'raise'"))
    # the trajector as its own reference
    F("generate/C1-reference-is-the-trajector", _opt(GEN, "--reference", "cup"),
      ("reference", "'cup', the trajector itself", "'x0'"))
    F("generate/C3-reference-is-the-trajector",
      _opt(_opt(GEN, "--verb", "rotate"), "--reference", "cup"),
      ("reference", "the trajector itself", "C3", "leave it out"))
    F("execute/C1-reference-is-the-trajector", ["execute", *_opt(GEN, "--reference", "cup")[1:]],
      ("reference", "the trajector itself", "'x0'"), needs_robot=True)
    # recognition needs a frame per state and the delta windows' ends
    F("recognize/trajectory-shorter-than-the-states",
      _opt(REC, "--trajectory", _write("t.csv", "x,y\n250,60\n251,61\n252,62\n253,63\n")),
      ("trajectory", "at least 5 frames", "3 states", "got 4 frames"))
    cli_works("works/recognize-help-gives-the-minimum-length", ["recognize", "--help"],
              lambda r: "state count plus 2" in " ".join(r.stdout.split()))


# --------------------------------------------------------------------------- signals
#
# Each case starts a command in its own session (python -m rpdhmm), waits until
# it is working (with a process pool: its workers started; in one process: past
# a second of CPU time, the imports take a quarter), sends the signal and checks,
# within bounded times, that the command ended as documented (SIGINT: status
# 130, "interrupted"; SIGTERM: 143, "terminated"; no traceback), that none of
# the processes it started survives, and that it wrote no file.

# (together below the 60 s the runner gives a case)
_START_WAIT = 25.0  # seconds a command may take to start working
# seconds it may take to end after the signal: WorkerPool.kill_workers waits
# at most 5 s for each worker (2 on a 2-core machine) and 10 s for the pool's
# manager thread, 20 s in all
_END_WAIT = 22.0
_ORPHAN_WAIT = 10.0  # seconds its workers may take to end after it


def _proc_stat(pid: int) -> list[str] | None:
    """Fields 3.. of /proc/PID/stat (state, ppid, ...), or None when gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()


def _session(sid: int) -> list[int]:
    """The live processes of session ``sid`` (the command runs in its own, so
    these are it and everything it started, also once they are orphans)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _proc_stat(int(entry.name))
            if st is not None and st[0] != "Z" and int(st[3]) == sid:
                found.append(int(entry.name))
    return found


def _die_with_this_process() -> None:
    """(In the command's process, before it starts.) If the runner dies, a
    stopped case must not leave its command running: SIGKILL it then."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    # The command starts as from a terminal: SIGINT and SIGTERM at their default
    # disposition and not blocked, whatever the test runner's own state is (an
    # ignored or blocked signal is inherited across exec).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))


def _cpu_seconds(pid: int) -> float:
    st = _proc_stat(pid)
    return 0.0 if st is None else (int(st[11]) + int(st[12])) / os.sysconf("SC_CLK_TCK")


def _signal_inputs(c: Context) -> dict[str, Path]:
    """A dataset that takes many seconds to learn: the demonstrator's TA-9 of
    seeds 0 and 1 (18 demonstrations per verb), written once per context."""
    cached = getattr(c, "_signal_inputs", None)
    if cached is None:
        from rpdhmm.experiments.demonstrator import make_experiment

        root = Path(c._tmp.name) / "signal-inputs"
        demos = [*make_experiment(0).ta9,
                 *(dataclasses_replace(d, id=f"{d.id}-b") for d in make_experiment(1).ta9)]
        rpdhmm.save_dataset(root / "TA-18", demos)
        cached = c._signal_inputs = {"ds": root / "TA-18"}
    return cached


#: many state counts, so that learning lasts long after the workers start
_MANY_STATES = ",".join(str(n) for n in range(4, 29, 2))


def _signalled(c: Context, argv: list[str], sig: int, *, group: bool, pool: bool) -> dict:
    """Run ``rpdhmm argv``, signal it once it works, and report what it left."""
    if not Path("/proc/self/stat").exists():
        return {"not_applicable": "no /proc on this system"}
    inputs = _signal_inputs(c)
    out = c.scratch()
    logs = c.scratch()
    args = [a.format(ds=inputs["ds"], out=out) for a in argv]
    command = [sys.executable, *args] if args[0] == "-c" else [sys.executable, "-m", "rpdhmm",
                                                               *args]
    env = {k: v for k, v in os.environ.items() if k != "RPDHMM_DEBUG"}
    with open(logs / "stdout", "wb") as so, open(logs / "stderr", "wb") as se:
        proc = subprocess.Popen(command, stdout=so, stderr=se,
                                stdin=subprocess.DEVNULL, cwd=logs, env=env,
                                start_new_session=True, preexec_fn=_die_with_this_process)
    result: dict[str, Any] = {"argv": args, "signal": signal_name(sig)}
    try:
        deadline = time.monotonic() + _START_WAIT
        while proc.poll() is None and time.monotonic() < deadline:
            others = [q for q in _session(proc.pid) if q != proc.pid]
            if others if pool else _cpu_seconds(proc.pid) > 1.0:
                break
            time.sleep(0.02)
        if proc.poll() is not None:
            result["ended_before_the_signal"] = proc.returncode
            return result
        result["workers"] = len(others)
        if group:
            os.killpg(proc.pid, sig)
        else:
            os.kill(proc.pid, sig)
        try:
            result["code"] = proc.wait(timeout=_END_WAIT)
        except subprocess.TimeoutExpired:
            result["code"] = "still running"
        deadline = time.monotonic() + _ORPHAN_WAIT
        while _session(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        result["survivors"] = _session(proc.pid)
    finally:
        # never leave a process behind, whatever went wrong
        if proc.poll() is None or _session(proc.pid):
            with contextlib.suppress(OSError):
                os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    result["stderr"] = (logs / "stderr").read_text(encoding="utf-8", errors="replace")
    result["files"] = sorted(str(q.relative_to(out)) for q in out.rglob("*") if q.is_file())
    return result


def signal_name(sig: int) -> str:
    return signal.Signals(sig).name


def _signal_ok(r: dict) -> bool:
    """The command ended by the signal as documented, and left nothing behind."""
    if "not_applicable" in r:
        return True
    if "ended_before_the_signal" in r or r.get("survivors") or r.get("files"):
        return False
    if "Traceback" in r["stderr"]:
        return False
    lines = r["stderr"].strip().splitlines()
    code, line = r["expect"]
    return r["code"] == code and (line is None or (bool(lines) and lines[-1] == line))


def _signal_case(name: str, argv: list[str], sig: int, *, group: bool = False,
                 pool: bool = True, expect: tuple[int, str | None] | None = None) -> None:
    """Register a ``signals`` case: ``rpdhmm argv`` (or ``python -c SCRIPT`` when
    argv[0] is "-c") signalled with ``sig`` ends with the status and last
    stderr line ``expect`` (by default what the command line documents)."""
    if expect is None:
        prog = f"rpdhmm {argv[0]}"
        expect = {signal.SIGINT: (130, f"{prog}: interrupted"),
                  signal.SIGTERM: (143, f"{prog}: terminated"),
                  signal.SIGKILL: (-signal.SIGKILL, None)}[sig]

    def run(c: Context) -> dict:
        r = {**_signalled(c, argv, sig, group=group, pool=pool), "expect": expect}
        if "stderr" in r:
            lines = r["stderr"].strip().splitlines()
            r["last_line"] = lines[-1][-200:] if lines else ""
            r["stderr"] = r["stderr"][-600:]
        # the telling fields first: a failure's detail shows the start of this
        # (the status and stderr's last line: an exception's type and message)
        order = ("not_applicable", "code", "last_line", "signal", "expect",
                 "ended_before_the_signal", "survivors", "files", "stderr", "workers", "argv")
        return {k: r[k] for k in order if k in r}

    works("signals", name, run, _signal_ok)


def _register_signals() -> None:
    TRAIN = ["train", "{ds}", "-o", "{out}/m.json", "--states", _MANY_STATES, "-q"]
    DEMO = ["demo", "--out", "{out}/demo", "--no-robot", "-q"]
    INT, TERM, KILL = signal.SIGINT, signal.SIGTERM, signal.SIGKILL
    # the process pool: its workers must end with the command
    _signal_case("train/SIGINT-to-the-process-group", TRAIN, INT, group=True)
    _signal_case("train/SIGINT", TRAIN, INT)
    _signal_case("train/SIGTERM", TRAIN, TERM)
    _signal_case("train/SIGTERM-to-the-process-group", TRAIN, TERM, group=True)
    _signal_case("train/SIGKILL", TRAIN, KILL)
    _signal_case("demo/SIGINT-to-the-process-group", DEMO, INT, group=True)
    _signal_case("demo/SIGTERM", DEMO, TERM)
    _signal_case("demo/SIGKILL", DEMO, KILL)
    # in one process
    for sig in (INT, TERM, KILL):
        _signal_case(f"train-serial/{signal_name(sig)}", [*TRAIN, "--serial"], sig, pool=False)
    # the library's pool without the command line: a script killed while its
    # jobs run (the pool made by the main thread, or by another one), and a
    # learn() whose script ends on SIGTERM
    _signal_case("api/default_executor-parent-SIGKILL", ["-c", _POOL_SCRIPT, "main"], KILL)
    _signal_case("api/default_executor-from-a-thread-parent-SIGKILL",
                 ["-c", _POOL_SCRIPT, "thread"], KILL)
    _signal_case("api/learn-SIGTERM", ["-c", _LEARN_SCRIPT, "{ds}"], TERM, expect=(143, None))


_POOL_SCRIPT = """
import signal, sys, threading, time
from rpdhmm.learner import default_executor

def submit():
    ex = default_executor(2)
    return ex, [ex.submit(time.sleep, 60) for _ in range(4)]

box = []
if sys.argv[1] == "thread":
    thread = threading.Thread(target=lambda: (box.append(submit()), time.sleep(120)),
                              daemon=True)
    thread.start()
    while not box and thread.is_alive():
        time.sleep(0.01)
else:
    box.append(submit())
time.sleep(120)
"""
_LEARN_SCRIPT = """
import signal, sys
from rpdhmm import learn, load_dataset
from rpdhmm.learner import LearnerConfig

def stop(*args):
    raise SystemExit(143)

demos = load_dataset(sys.argv[1])
signal.signal(signal.SIGTERM, stop)
learn(demos, LearnerConfig(state_counts=tuple(range(4, 29, 2))))
"""


# --------------------------------------------------------------------------- running


def _register_all() -> None:
    global _CTX_PEEK
    if CASES:
        return

    class _Peek:
        """Enough of a Context to read the argument names and ranks."""

    peek = _Peek()
    peek.traj = np.zeros((40, 2))
    peek.X = np.zeros((38, 6))
    peek.means = np.zeros((30, 6))
    peek.precs = peek.covs = np.zeros((30, 6, 6))
    peek.diag_precs = np.zeros((30, 6))
    peek.state_means = np.zeros((3, 6))
    peek.state_precs = np.zeros((3, 6, 6))

    class _H:
        means_ = np.zeros((3, 6))
        covars_ = np.zeros((3, 6, 6))
        transmat_ = np.zeros((3, 3))

    peek.hmm = _H()
    _CTX_PEEK = peek
    for fname, build, _ in _api_entries():
        _ARG_NAMES[fname] = tuple(build(peek))
    _register_api()
    _register_edges()
    _register_objects()
    _register_dataset_files()
    _register_model_files()
    _register_hmm_files()
    _register_writers()
    _register_cpp_api()
    _register_cli()
    _register_special_outputs()
    _register_cli_inspect_training()
    _register_special_inputs()
    _register_unicode_digits()
    _register_duplicate_keys()
    _register_resource_bounds()
    _register_magnitudes()
    _register_cli_degenerate()
    _register_signals()
    names = [c.id for c in CASES]
    dups = {n for n in names if names.count(n) > 1}
    assert not dups, f"duplicate case names: {sorted(dups)}"


def all_cases() -> list[Case]:
    _register_all()
    return list(CASES)


def _convert(a, how):
    return a if how is None else how(a)


def run_case(case: Case, ctx: Context) -> tuple[str, str]:
    """("ok" or a failure kind, detail) for one case."""
    try:
        if case.kind == "exits":
            return _judge_exit(*case.fn(ctx))
        if case.kind == "same":
            ref = case.fn(ctx, lambda a, how: np.array(_convert(a, how), dtype=np.float64)
                          if how is _float32 else np.ascontiguousarray(a, dtype=np.float64))
            got = case.fn(ctx, _convert)
            if _equal(ref, got):
                return "ok", "same result as C-ordered float64"
            return "different-result", f"got {_summary(got)}, expected {_summary(ref)}"
        result = case.fn(ctx)
    except case.exc as err:
        if case.kind != "raises":
            return "unexpected-exception", f"{type(err).__name__}: {err}"[:400]
        msg = str(err)
        missing = [w for w in case.words if w not in msg]
        if missing:
            return "message-lacks", f"{type(err).__name__}: {msg[:300]} (lacks {missing})"
        return "ok", f"{type(err).__name__}: {msg[:160]}"
    except Exception as err:  # the wrong exception type
        if case.kind == "raises":
            return "wrong-exception", (f"{type(err).__name__}: {err}"[:300] + "\n"
                                       + "".join(traceback.format_exc(limit=-3))[-600:])
        return "unexpected-exception", f"{type(err).__name__}: {err}"[:400]
    if case.kind == "raises":
        return "no-exception", f"returned {_summary(result)}"
    if case.check is not None and not case.check(result):
        return "check-failed", f"returned {_summary(result)}"
    return "ok", f"works: {_summary(result)}"


def _equal(a, b) -> bool:
    if isinstance(a, (list, tuple)):
        return (isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(_equal(x, y) for x, y in zip(a, b)))
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


def _summary(v) -> str:
    if isinstance(v, np.ndarray):
        return f"array {v.shape} {v.dtype}"
    return repr(v)[:120]


def read_output(stdout: str) -> tuple[list[dict], str]:
    """The result rows :func:`main` printed, and the case that was running when
    the output ended ("" when none was: every announced case reported)."""
    rows, running = [], ""
    for line in stdout.splitlines():
        item = json.loads(line)
        if "start" in item:
            running = item["start"]
        else:
            rows.append(item)
            running = ""
    return rows, running


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--category", action="append", choices=sorted(CATEGORIES))
    p.add_argument("--list", action="store_true", help="list the cases and exit")
    p.add_argument("--timeout", type=float, default=60.0,
                   help="seconds one case may take before the process dumps its stack and exits")
    p.add_argument("--crash-demo", action="store_true",
                   help="run one case that dereferences a null pointer (tests the runner)")
    p.add_argument("--hang-demo", action="store_true",
                   help="run one case that never returns (tests the timeout)")
    args = p.parse_args(argv)
    cases = [c for c in all_cases() if not args.category or c.category in args.category]
    if args.crash_demo:
        import ctypes

        cases = [Case("demo", "null-pointer", lambda c: ctypes.string_at(0), "raises")]
    if args.hang_demo:
        cases = [Case("demo", "sleep", lambda c: time.sleep(3600), "raises")]
    if args.list:
        for c in cases:
            print(c.id)
        return 0
    ctx = Context()
    bad = 0
    try:
        for c in cases:
            # Announced first: if the process dies, the parent knows which case did it.
            print(json.dumps({"start": c.id}), flush=True)
            faulthandler.dump_traceback_later(args.timeout, exit=True)
            t0 = time.perf_counter()
            status, detail = run_case(c, ctx)
            faulthandler.cancel_dump_traceback_later()
            bad += status != "ok"
            print(json.dumps({"case": c.id, "category": c.category, "kind": c.kind,
                              "status": status, "detail": detail,
                              "seconds": round(time.perf_counter() - t0, 4)}), flush=True)
    finally:
        ctx.close()
    return 1 if bad else 0


if __name__ == "__main__":
    faulthandler.enable()
    sys.exit(main())
