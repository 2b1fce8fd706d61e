"""The ``rpdhmm`` command line.

Subcommands (each has ``--help``)::

    rpdhmm demo [--out DIR] [--seed S]          the paper's experiment and its report
    rpdhmm simulate [--seed S] -o DIR           the demonstrator's TA-9 and RA-5 as files
    rpdhmm train DATASET -o MODEL [--states 6,10,14,18] [--take L] [--serial]
    rpdhmm generate MODEL --scene S.json --verb V --trajector ID [--reference ID]
                    [-o traj.csv] [--plot traj.png] [--samples K]
                    [--anchoring origin|paper] [--pin exact|frame|state]
                    [--start-frame on|off]
    rpdhmm recognize MODEL --scene S.json --trajectory traj.csv [--trajector ID] [--top K]
    rpdhmm evaluate MODEL DATASET [--json FILE] D (and a pose verb's orientation
                                                error) per verb, recognition
    rpdhmm inspect MODEL                        what a model file holds
    rpdhmm execute MODEL --scene ... --verb ... --trajector ... [--reference ...]
                   [--robot pa10|panda|ur5] [--orientation qw,qx,qy,qz]
                   [--tool-offset x,y,z[,qw,qx,qy,qz]] [--calibration FILE|front|table]
                   [-o joints.csv] [--npz joints.npz] [--plot PREFIX] [--sim [--video out.mp4]]

Long work shows a progress bar on stderr when stderr is a terminal (not
with ``--quiet``). Bad input (a missing or malformed file, an unknown verb or
object) ends with exit status 2 and one line on stderr,
``rpdhmm <subcommand>: error: <message>``; set ``RPDHMM_DEBUG=1`` to see
the traceback instead. Output paths are checked before any work is done (an
existing directory, a missing parent directory, an input file, the same file
for two options, a figure format matplotlib lacks are refused), and files are
written atomically, so a refused or failed run leaves no output behind.

Outputs follow one policy (``_OUTPUTS``, printed by ``--help``): a file is
replaced like ``cp`` and ``gcc -o`` do, keeping its permissions, through a
symbolic link; a device or a FIFO is written in place; ``-`` is standard
output for the text outputs; only a directory that would be replaced whole
(``simulate``'s data sets) needs ``--force``. A standard output closed by its
reader ends the run quietly with status 141; characters the output encoding
lacks are written as backslash escapes.

Requests that can be done only in part are done with a warning, one line
``rpdhmm <subcommand>: warning: <message>`` on stderr (``train``: state counts
that a verb's demonstrations are too short for are not tried, a verb with a
single demonstration); ``--take 1`` is refused. Ctrl-C (SIGINT) ends a command
with status 130 ("interrupted"), SIGTERM with status 143 ("terminated"): the
jobs still running are stopped and the process pool's workers killed, and no
output is left half-written. The workers also end when the command is killed
outright (SIGKILL; :class:`rpdhmm.learner.WorkerPool`).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import shutil
import signal
import stat
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._core import __version__
from ._io import atomic_write_text, output_target
from ._progress import ProgressBar, _bar, _jobs
from .data import DataError
from .frames import FrameType, reference_name, same_reference

__all__ = ["ProgressBar", "main"]


# ----------------------------------------------------------------------------- argument types


def _shown(text: str, limit: int = 40) -> str:
    """``text`` quoted for a message, cut to ``limit`` characters."""
    return repr(text) if len(text) <= limit else f"{text[:limit]!r}... ({len(text)} characters)"


def _ascii_int(text: str) -> int:
    """``int(text)`` for the digits 0-9 only: ``int`` also reads Arabic-Indic,
    full-width and other Unicode digits, and underscores."""
    from ._inputs import parse_int

    return parse_int(text)


def _digits_note(text: str) -> str:
    """Why a number that looks right was refused: it has digits outside 0-9."""
    other = next((ch for ch in text if ch.isdigit() and not ch.isascii()), None)
    if other is None:
        return ""
    return f" (write the digits 0-9; {other!r} is U+{ord(other):04X})"


def _int_list(text: str) -> list[int]:
    try:
        values = [_ascii_int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers such as 6,10,14,18, got {_shown(text)}"
            f"{_digits_note(text)}") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers >= 1, got {_shown(text)}")
    return values


def _int_in(text: str, low: int, high: int | None, high_text: str | None = None) -> int:
    expected = (f"an integer >= {low}" if high is None
                else f"an integer from {low} to {high_text or high}")
    try:
        v = _ascii_int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {_shown(text)}"
                                         f"{_digits_note(text)}") from None
    if v < low or (high is not None and v > high):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {_shown(text)}")
    return v


def _nonnegative_int(text: str) -> int:
    return _int_in(text, 0, None)


def _positive_int(text: str) -> int:
    return _int_in(text, 1, None)


#: most trajectories ``generate --samples`` draws (each is a file beside -o)
MAX_SAMPLES = 1000


#: most states ``train --states`` accepts (a verb's shortest demonstration
#: bounds them further: at most one state per feature frame)
MAX_STATES = 1000


def _state_counts(text: str) -> list[int]:
    values = _int_list(text)
    if any(v > MAX_STATES for v in values):
        raise argparse.ArgumentTypeError(
            f"expected state counts from 1 to {MAX_STATES}, got {_shown(text)}")
    return values


def _numbers(text: str) -> list[float]:
    """Comma-separated finite decimal numbers in the digits 0-9 (``float``
    also reads other scripts' digits, underscores, 'nan' and 'inf'); an empty
    list for anything else."""
    from .data.files import _NUMBER_RE

    parts = [v.strip(" \t") for v in text.split(",")]
    if not all(_NUMBER_RE.match(v) for v in parts):
        return []
    values = [float(v) for v in parts]
    return values if all(math.isfinite(v) for v in values) else []


def _quaternion(text: str) -> list[float]:
    """``generate --orientation qw,qx,qy,qz``: four finite numbers (the library
    checks that they make a unit quaternion)."""
    values = _numbers(text)
    if len(values) != 4:
        raise argparse.ArgumentTypeError(
            f"expected a unit quaternion qw,qx,qy,qz (four numbers, scalar first), got "
            f"{_shown(text)}{_digits_note(text)}")
    return values


def _positive_float(text: str) -> float:
    values = _numbers(text)
    if len(values) != 1 or not values[0] > 0:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {_shown(text)}")
    return values[0]


def _via(text: str) -> tuple[int, list[float]]:
    """``--via T:X,Y[,Z]``: a frame index (negative: from the end) and a
    position of two or three finite numbers."""
    head, sep, tail = text.partition(":")
    try:
        t = int(head)
    except ValueError:
        t = None
    values = _numbers(tail) if sep and t is not None else None
    if t is None or not values or len(values) not in (2, 3):
        raise argparse.ArgumentTypeError(
            f"expected a via-point T:X,Y or T:X,Y,Z (a frame index, negative from the end, "
            f"then the position), got {_shown(text)}")
    return t, values


def _via_points(args: argparse.Namespace) -> list:
    from .generator import ViaPoint

    sigma = getattr(args, "via_sigma", None)
    cov = None if sigma is None else sigma**2
    return [ViaPoint(t, x, covariance=cov, frame=getattr(args, "via_frame", "world"))
            for t, x in (getattr(args, "via", None) or [])]


def _tool_offset(text: str) -> list[float]:
    """``execute --tool-offset x,y,z[,qw,qx,qy,qz]``: the tool's pose in the
    arm's tool frame, three or seven finite numbers, the last four a unit
    quaternion (what :func:`rpdhmm.robot.load_robot` takes as ``tool_offset``;
    checked here so that the message names the option)."""
    from .orientation import UNIT_TOLERANCE

    values = _numbers(text)
    if len(values) not in (3, 7):
        raise argparse.ArgumentTypeError(
            "expected the tool's offset from the arm's tool frame, x,y,z in metres, optionally "
            f"followed by a unit quaternion qw,qx,qy,qz (three or seven numbers), got "
            f"{_shown(text)}{_digits_note(text)}")
    if len(values) == 7:
        norm = math.sqrt(sum(v * v for v in values[3:]))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise argparse.ArgumentTypeError(
                f"expected a unit quaternion qw,qx,qy,qz after x,y,z (|q| within "
                f"{UNIT_TOLERANCE:g} of 1: write enough digits, e.g. 0.70710678), got "
                f"|q| = {norm:.9g} in {_shown(text)}")
    return values


def _take_count(text: str) -> int:
    """``train --take L``: L >= 2, as the paper's training sets TA-2 ... TA-9."""
    try:
        return _int_in(text, 2, None)
    except argparse.ArgumentTypeError:
        if text.strip() != "1":
            raise
    raise argparse.ArgumentTypeError(
        "expected an integer >= 2, got '1': from one demonstration per verb the state count "
        "cannot be cross-validated and the type and references rest on a single example (the "
        "paper's training sets start at TA-2)")


def _sample_count(text: str) -> int:
    return _int_in(text, 0, MAX_SAMPLES)


def _seed64(text: str) -> int:
    """A seed of the generator's sampler: 0 <= seed < 2**64."""
    return _int_in(text, 0, 2**64 - 1, "2**64 - 1")


# ----------------------------------------------------------------------------- output helpers


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _ranges(indices: Sequence[int]) -> str:
    """0,1,2,5,7,8 -> '0-2, 5, 7-8'."""
    out: list[str] = []
    idx = sorted(int(i) for i in indices)
    i = 0
    while i < len(idx):
        j = i
        while j + 1 < len(idx) and idx[j + 1] == idx[j] + 1:
            j += 1
        out.append(str(idx[i]) if i == j else f"{idx[i]}-{idx[j]}")
        i = j + 1
    return ", ".join(out)


def _f(x: float, digits: int = 2) -> str:
    return f"{x:.{digits}f}" if math.isfinite(x) else "n/a"


def _first_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists."""
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_directory(option: str, path: Path, what: str) -> None:
    """The directory ``path`` can be written to (or created, with its parents)."""
    base = _first_existing(path)
    if not base.is_dir():
        raise ValueError(f"argument {option}: {what}: expected a directory, got the file "
                         f"{base}")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"argument {option}: {what}: the directory {base} is not writable")


def _same_path(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return os.path.realpath(a) == os.path.realpath(b)


def _path_key(p: Path) -> tuple:
    """What _same_path compares, as a key: the file's identity where it exists,
    else its resolved path."""
    try:
        st = os.stat(p)
    except OSError:
        return ("path", os.path.realpath(p))
    return ("file", st.st_dev, st.st_ino)


#: An output path that means standard output.
STDOUT = "-"

#: Why an output option cannot be standard output.
_NOT_TO_STDOUT = {"--plot": "a figure is binary", "--npz": "an .npz archive is binary"}


def _is_dash(path: Any) -> bool:
    return path is not None and os.fspath(path) == STDOUT


def _is_standard_output(path: Any) -> bool:
    """``path`` is '-' or the file standard output already goes to (such as
    /dev/stdout, or the file of a shell's ``>``): the output is then written
    to standard output itself, after whatever was printed before."""
    if path is None:
        return False
    if _is_dash(path):
        return True
    try:
        here = os.fstat(sys.stdout.fileno())
        there = os.stat(path)
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


def _check_outputs(outputs: Sequence[tuple[str, Any]],
                   inputs: Sequence[tuple[str, Any]] = (), *,
                   stdout: Sequence[str] = ()) -> None:
    """Refuse, before any work is done, output files that cannot be written:
    a directory, a socket, a file in a directory that does not exist or is not
    writable, a file that is not writable, a file that is also one of the
    inputs or is written by two options, '-' for an option that cannot write
    standard output (``stdout`` lists the ones that can). ``outputs`` and
    ``inputs`` are (option, path) pairs; a path of None is left out. A
    character device (/dev/null) or a FIFO is written in place; an existing
    file is replaced, through a symbolic link."""
    seen: dict[tuple, str] = {}  # _path_key -> option (generate --samples: 1000 files)
    dash: str | None = None
    for option, path in outputs:
        if path is None:
            continue
        if _is_dash(path):
            if option not in stdout:
                why = _NOT_TO_STDOUT.get(option, "it takes a file name")
                raise ValueError(f"argument {option}: '-' (standard output) is not supported "
                                 f"for {option} ({why}); give a file name")
            if dash is not None:
                raise ValueError(f"arguments {dash} and {option} both write standard output")
            dash = option
            continue
        p = Path(path)
        try:
            kind, final, st = output_target(p)
        except IsADirectoryError:
            raise ValueError(f"argument {option}: expected a file to write, got the directory "
                             f"{p}") from None
        except OSError as err:
            raise ValueError(f"argument {option}: {_message(err)}") from None
        if kind == "stream":  # written in place
            if st is not None and stat.S_ISCHR(st.st_mode):
                continue  # /dev/null and terminals may take several outputs
        else:
            parent = final.parent
            if not parent.is_dir():
                base = _first_existing(parent)
                if base.is_dir():
                    raise ValueError(f"argument {option}: {p}: the directory {parent} does not "
                                     "exist (create it first)")
            _check_directory(option, parent, str(p))
        for in_option, q in inputs:
            if q is not None and _same_path(p, Path(q)):
                raise ValueError(f"argument {option}: {p} is also the input {in_option}; "
                                 "write the output to another file")
        key = _path_key(p)
        if key in seen:
            raise ValueError(f"arguments {seen[key]} and {option} both write {p}")
        seen[key] = option


def _check_output_directory(option: str, path: Any) -> Path:
    """An output directory: it is one or can be made (with its parents)."""
    if _is_dash(path):
        raise ValueError(f"argument {option}: '-' (standard output) is not supported for "
                         f"{option} (it names a directory); give a directory")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"argument {option}: expected a directory, got the file {p}")
    _check_directory(option, p, str(p))
    return p


def _check_figure_format(option: str, path: Any) -> None:
    """The figure format of ``path``'s suffix is one matplotlib writes (no
    suffix: PNG), checked before the work rather than at the write."""
    suffix = Path(path).suffix[1:].lower()
    if not suffix:
        return
    from matplotlib.backend_bases import FigureCanvasBase

    known = sorted(FigureCanvasBase.get_supported_filetypes())
    if suffix not in known:
        raise ValueError(f"argument {option}: {path}: expected a figure file name ending in "
                         f"one of {', '.join('.' + k for k in known)} (or no suffix: PNG), "
                         f"got {Path(path).suffix!r}")


def _write_text_output(path: Any, text: str) -> None:
    """``text`` to standard output (see :func:`_is_standard_output`) or,
    atomically, to the file ``path``."""
    if _is_standard_output(path):
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        atomic_write_text(path, text)


def _dataset_files(path: Any) -> list[tuple[str, Path]]:
    """The files of a dataset directory that no output may replace."""
    from .data import GROUND_TRUTH_NAME, MANIFEST_NAME

    return [("DATASET", Path(path) / MANIFEST_NAME), ("DATASET", Path(path) / GROUND_TRUTH_NAME)]


def _load_model(path: str):
    from .model import Model

    return Model.load(path)


def _orientation_arg(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--orientation", type=_quaternion, metavar="qw,qx,qy,qz",
                   help="the trajector's current orientation, a unit quaternion (scalar "
                        f"first); needed by a verb learned with orientations, {what}")


def _generate(args: argparse.Namespace, model, scene, conditions: bool = True):
    if args.verb not in model:
        raise ValueError(f"unknown verb {args.verb!r}; the model has {sorted(model)}")
    if args.trajector not in scene.objects:
        raise ValueError(f"unknown trajector {args.trajector!r}; the scene's objects are "
                         f"{list(scene.objects)}")
    from .frames import resolve_reference

    vm = model[args.verb]
    reference = args.reference
    kind = FrameType(vm.type)
    if kind.reference_count == 2:
        if reference is None:
            raise ValueError(f"verb {args.verb!r} has type {vm.type} and refers to two "
                             "landmarks: give --reference A,B (two object ids)")
        parts = reference.split(",")
        if len(parts) != 2:
            raise ValueError(f"--reference: expected two object ids A,B for the {vm.type} verb "
                             f"{args.verb!r}, got {reference!r}")
        reference = (parts[0], parts[1])
    elif reference is None and kind.needs_reference:
        raise ValueError(f"verb {args.verb!r} has type {vm.type} and refers to a landmark: give "
                         "--reference ID (an object id, or 'center'"
                         + (", or 'x0' for the trajector's own position)" if kind.accepts_start
                            else ")"))
    resolve_reference(kind, scene, args.trajector, reference, verb=args.verb,
                      function="generate")
    orientation = getattr(args, "orientation", None)
    if vm.has_orientation and orientation is None:
        raise ValueError(f"verb {args.verb!r} has orientation: give the trajector's current "
                         "one as --orientation qw,qx,qy,qz")
    return model.generate(scene, args.verb, args.trajector, reference,
                          anchoring=args.anchoring, pin=args.pin,
                          start_frame=args.start_frame == "on",
                          timing=getattr(args, "timing", "scene"),
                          samples=getattr(args, "samples", 0), seed=getattr(args, "seed", None),
                          orientation=orientation,
                          via=_via_points(args) if conditions else None,
                          clearance=getattr(args, "clearance", None) if conditions else None)


# ----------------------------------------------------------------------------- subcommands


def _cmd_demo(args: argparse.Namespace) -> int:
    _require("matplotlib", "drawing the report's figures")
    from .experiments.report import run_demo
    from .learner import LearnerConfig

    if args.out is None:
        args.out = "out/demo3d" if args.three_d else "out/demo"
    _check_output_directory("--out", args.out)
    config = LearnerConfig(state_counts=tuple(args.states)) if args.states else None
    if args.three_d:
        from .experiments.report3d import run_demo3d as run_demo
    bar = _bar(args, "demo")
    with _jobs(args.serial, lambda d, t: bar.detail(f"jobs {d}/{t}"), bar) as ex:
        demo = run_demo(args.out, seed=args.seed, sizes=args.sizes, config=config, executor=ex,
                        progress=bar.update, robot=not args.no_robot)
    if args.three_d:
        return _demo3d_summary(demo)
    res = demo.results
    from .experiments.demonstrator import NATURAL_FRAME

    same = sum(res.table2[v] == NATURAL_FRAME[v] for v in res.table2)
    print(f"rpdhmm demo: seed {res.seed}, TA-{min(res.sizes)} .. TA-{max(res.sizes)}, RA-5")
    print(f"  Table II: {same}/{len(res.table2)} verbs get the paper's type")
    print(f"  references right: {res.reference_counts[0]}/{res.reference_counts[1]}; "
          f"recognition on RA-5: {100 * res.recognition_accuracy:.1f} %")
    Lmax = max(res.sizes)
    D = [res.D[v][Lmax] for v in res.D if Lmax in res.D[v]]
    print(f"  mean D at L = {Lmax}: {_f(float(np.mean(D)) if D else math.nan)} px")
    pairs = demo.summary.get("pairs", {}).get("verbs", {})
    if pairs:
        print("  two references: " + ", ".join(
            f"{v} {r['chosen_type']} (references {r['right']}/{r['total']}, D {_f(r['D'])} px)"
            for v, r in pairs.items()))
    _demo_footer(demo, lambda rob: f"IK {rob['converged']}/{rob['waypoints']} waypoints, "
                                   f"velocity scale x{rob['velocity_scale_factor']:.2f}")
    return 0


def _demo_footer(demo: Any, robot: Callable[[dict[str, Any]], str]) -> None:
    """The last lines of ``rpdhmm demo``: the robot (``robot(summary)`` when it ran)
    and the files written."""
    rob = demo.summary["robot"]
    print(f"  robot: {robot(rob)}" if rob.get("available")
          else f"  robot: not run ({rob.get('reason')})")
    _print_simulation(demo.summary.get("simulation", {}))
    print(f"  wrote {demo.files['markdown']}, {demo.files['html']}, {demo.files['json']}, "
          f"{demo.files['timings']} and "
          f"{len(demo.figures)} figures in {demo.seconds:.1f} s")


def _demo3d_summary(demo: Any) -> int:
    """What ``rpdhmm demo --3d`` prints of the 3-D report it wrote."""
    from .experiments.demonstrator import VERBS
    from .experiments.demonstrator3d import NATURAL_FRAME3D
    from .experiments.report3d import ROBOT_VERB

    s = demo.summary
    res = demo.results
    Lmax = max(res.sizes)
    seven = [v for v in VERBS if v in res.table2]
    same = sum(res.table2[v] == NATURAL_FRAME3D[v] for v in seven)
    pour = (f"; pour: {res.table2['pour']} (natural {NATURAL_FRAME3D['pour']})"
            if "pour" in res.table2 else "")
    at = s["reference_at_largest"]
    print(f"rpdhmm demo --3d: seed {res.seed}, TA-{min(res.sizes)} .. TA-{Lmax}, RA-5 "
          f"({len(res.table2)} pose verbs, mm)")
    print(f"  Table II: {same}/{len(seven)} verbs get their natural type{pour}")
    print(f"  references right (TA-{Lmax}): {at['right']}/{at['total']}; recognition on RA-5: "
          f"{100 * res.recognition_accuracy:.1f} %")
    D = [res.D[v][Lmax] for v in res.D if Lmax in res.D[v]]
    theta = [x[str(Lmax)] for x in s["orientation_error"].values()
             if x.get(str(Lmax)) is not None]
    print(f"  mean D at L = {Lmax}: {_f(float(np.mean(D)) if D else math.nan)} mm; mean "
          f"orientation error: {_f(float(np.mean(theta)) if theta else math.nan)} deg")
    _demo_footer(demo, lambda rob: (
        f"{ROBOT_VERB} with its orientation on the {rob['robot']}, IK "
        f"{rob['converged']}/{rob['waypoints']} waypoints, max tracking error "
        f"{rob['worst_position_residual_m'] * 1e3:.2g} mm and "
        f"{math.degrees(rob['worst_orientation_residual_rad']):.2g} deg, velocity scale "
        f"x{rob['velocity_scale_factor']:.2f}"))
    return 0


def _print_simulation(sim: dict) -> None:
    """The demo's line on the simulated world: its success table, or how to get it."""
    if sim.get("available"):
        per = ", ".join(f"{v} {r['succeeded']}/{r['total']}" for v, r in sim["by_verb"].items())
        print(f"  simulated world: {sim['succeeded']}/{sim['total']} RA-5 executions succeed "
              f"({per}); demonstrated {sim['demonstrated_succeeded']}/{sim['total']}")
        if "constrained_succeeded" in sim:
            per = ", ".join(f"{v} {r['constrained_succeeded']}/{r['total']}"
                            for v, r in sim["by_verb"].items())
            print(f"  with clearance {sim['clearance_radius_px']:.1f} px where a path touched "
                  f"another object ({sim['constrained_needed']} did, "
                  f"{sim['constrained_runs']} re-run): "
                  f"{sim['constrained_succeeded']}/{sim['total']} ({per})")
    elif sim.get("install"):
        print(f"  simulated world: not run ({sim.get('reason')}); {sim['install']} adds it")


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .data import save_scene
    from .experiments.demonstrator import make_experiment

    out = _check_output_directory("-o/--output", args.output)
    scenes = out / "scenes"
    requests = out / "requests.csv"
    datasets = (out / "TA-9", out / "RA-5")
    # Every target is checked before the first is written, so that a refusal
    # leaves nothing behind. A dataset is replaced whole (every file in it is
    # deleted), so an existing one needs --force; the files (requests.csv,
    # scenes/*.json) are replaced like any output file.
    for target in (*datasets, scenes):
        if target.exists() and not target.is_dir():
            raise ValueError(f"argument -o/--output: {target}: expected a directory, got a file")
    for target in datasets:
        if not args.force and target.is_dir() and any(target.iterdir()):
            raise FileExistsError(f"{target} exists (use --force to replace it and every file "
                                  "in it)")
    if requests.is_dir():
        raise ValueError(f"argument -o/--output: {requests}: expected a file, got a directory")
    if os.path.lexists(requests):
        try:
            output_target(requests)
        except OSError as err:
            raise ValueError(f"argument -o/--output: {_message(err)}") from None
    exp = make_experiment(args.seed)
    # What this run makes new is removed again when it fails (a full disk).
    new = [p for p in (*datasets, scenes, requests) if not os.path.lexists(p)]
    made = []
    p = out
    while not os.path.lexists(p) and p != p.parent:
        made.append(p)
        p = p.parent
    try:
        exp.save(out, overwrite=args.force)
        scenes.mkdir(parents=True, exist_ok=True)
        lines = ["id,verb,trajector,reference,scene"]
        for req in exp.requests:
            name = f"{req.id}.json"
            save_scene(scenes / name, req.scene)
            lines.append(f"{req.id},{req.verb},{req.trajector},{req.reference or ''},"
                         f"scenes/{name}")
        atomic_write_text(requests, "\n".join(lines) + "\n")
    except BaseException:
        for q in new:
            if q.is_dir() and not q.is_symlink():
                shutil.rmtree(q, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    q.unlink()
        for d in made:  # deepest first
            try:
                d.rmdir()
            except OSError:
                break
        raise
    print(f"rpdhmm simulate: seed {exp.seed}")
    print(f"  {out / 'TA-9'}: {len(exp.ta9)} demonstrations (TA-L = the first L per verb), "
          "with ground_truth.json")
    print(f"  {out / 'RA-5'}: {len(exp.test)} demonstrations, with ground_truth.json")
    print(f"  {scenes}: the {len(exp.requests)} RA-5 start scenes; {out / 'requests.csv'}: "
          "their verb, trajector and true landmark")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from .data import load_dataset, load_ground_truth, take_per_verb
    from .learner import LearnerConfig, learn
    from .model import Model

    _check_outputs([("-o/--output", args.output)], _dataset_files(args.dataset),
                   stdout=["-o/--output"])
    report = sys.stderr if _is_standard_output(args.output) else sys.stdout
    demos = load_dataset(args.dataset)
    if not demos:
        raise ValueError(f"{args.dataset}: expected at least one demonstration to learn from, "
                         "got none")
    try:
        truth = load_ground_truth(args.dataset, demos)
    except FileNotFoundError:
        truth = {}
    if args.take is not None:
        demos = take_per_verb(demos, args.take)
    config = LearnerConfig(state_counts=tuple(args.states),
                           scene_timing=args.scene_timing == "on",
                           start_frame_axes=args.start_frame_axes)
    per_verb: dict[str, int] = {}
    for d in demos:
        per_verb[d.verb] = per_verb.get(d.verb, 0) + 1
    # Jobs of the learner: one per (verb, type), per (verb, state count, fold), per verb.
    expected = sum(len(config.types) + (n * len(config.state_counts) if n > 1 else 0) + 1
                   for n in per_verb.values())
    message = f"learning {len(per_verb)} verbs from {len(demos)} demonstrations"
    bar = _bar(args, "train")
    bar.update(0, expected, message)
    with _jobs(args.serial, lambda d, t: bar.update(d, max(expected, t), message), bar) as ex:
        t0 = time.perf_counter()
        models, reports = learn(demos, config=config, executor=ex)
    wall = time.perf_counter() - t0
    model = Model(models)
    if _is_standard_output(args.output):
        _write_text_output(args.output, model.to_json())
    else:
        model.save(args.output)
    rows = []
    for v, r in reports.items():
        refs = " ".join(reference_name(x) for x in r.references)
        row = [v, r.n_demonstrations, r.chosen_type, r.n_states, f"{r.seconds:.2f}"]
        if truth:
            known = [(i, ref) for i, ref in zip(r.demonstration_ids, r.references) if i in truth]
            right = sum(same_reference(truth[i].reference, ref) for i, ref in known)
            row.append(f"{right}/{len(known)}" if known else "-")
        rows.append([*row, refs])
    header = ["verb", "demos", "type", "states", "seconds"]
    if truth:
        header.append("refs right")
    print(_table([*header, "references (in demonstration order)"], rows), file=report)
    wrote = "standard output" if _is_dash(args.output) else args.output
    print(f"rpdhmm train: {len(models)} verbs from {len(demos)} demonstrations in {wall:.1f} s; "
          f"wrote {wrote}", file=report)
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    if args.plot:
        _require("matplotlib", "drawing --plot")
    from .data import load_scene, write_trajectory_csv
    from .data.files import _trajectory_csv_text

    to_file = args.output is not None and not _is_dash(args.output)
    if args.samples and not to_file and not args.plot:
        raise ValueError("argument --samples: the samples are written beside -o FILE "
                         "(NAME_sample1.csv ...) and drawn by --plot; give -o FILE or --plot")
    samples = [("--samples", _sample_path(args.output, k)) for k in range(1, args.samples + 1)
               ] if to_file else []
    _check_outputs([("-o/--output", args.output), *samples, ("--plot", args.plot)],
                   [("MODEL", args.model), ("--scene", args.scene)], stdout=["-o/--output"])
    if args.plot:
        _check_figure_format("--plot", args.plot)
    to_stdout = args.output is None or _is_standard_output(args.output)
    model = _load_model(args.model)
    scene = load_scene(args.scene)
    g = _generate(args, model, scene)
    x = g.trajectory
    info = sys.stderr if to_stdout else sys.stdout
    # a pose verb writes the pose CSV x,y,z,qw,qx,qy,qz
    if to_stdout:
        _write_text_output(STDOUT, _trajectory_csv_text(np.asarray(x, dtype=float),
                                                        g.orientation))
    else:
        write_trajectory_csv(args.output, x, g.orientation)
    if to_file:
        for k, s in enumerate(g.samples, start=1):
            write_trajectory_csv(_sample_path(args.output, k), s,
                                 None if g.orientation is None else g.orientation_samples[k - 1])
    if args.plot:
        from . import plotting

        extra = {}
        via, clearance = _via_points(args), getattr(args, "clearance", None)
        if via or clearance:
            from .model import _obstacles

            free = _generate(args, model, scene, conditions=False)
            world = [v for v in via if v.frame == "world"]
            extra = {"free": free, "via": world,
                     "obstacles": _obstacles(scene, args.trajector, g.reference, clearance,
                                             "generate")}
        plotting.save(plotting.generated_trajectory(scene, g, args.trajector, g.reference,
                                                    **extra), args.plot)
    sd_end = float(np.sqrt(np.trace(g.covariance[-1])))
    print(f"rpdhmm generate: {args.verb} ({model[args.verb].type}) of {args.trajector}"
          f" relative to {reference_name(g.reference or '-')}: {len(x)} frames from "
          f"({', '.join(_f(v, 1) for v in x[0])}) to ({', '.join(_f(v, 1) for v in x[-1])}), "
          f"end 1-σ {sd_end:.2f} px", file=info)
    wrote = [p for p in (args.output if to_file else None, args.plot) if p]
    if g.samples.shape[0] and to_file:
        wrote.append(f"{len(g.samples)} samples beside {args.output}")
    if wrote:
        print(f"  wrote {', '.join(wrote)}", file=info)
    return 0


def _sample_path(output: str, k: int) -> Path:
    out = Path(output)
    return out.with_name(f"{out.stem}_sample{k}{out.suffix or '.csv'}")


def _cmd_recognize(args: argparse.Namespace) -> int:
    from .data import load_scene, read_trajectory_csv

    model = _load_model(args.model)
    scene = load_scene(args.scene)
    x = read_trajectory_csv(args.trajectory, m=scene.m)
    trajector = args.trajector
    note = ""
    if trajector is None:
        ids = list(scene.objects)
        with np.errstate(over="ignore", invalid="ignore"):  # huge positions: refused below
            d = [float(np.linalg.norm(scene.objects[i] - x[0])) for i in ids]
        trajector = ids[int(np.argmin(d))]
        note = " (the object nearest the first position)"
    elif trajector not in scene.objects:
        raise ValueError(f"unknown trajector {trajector!r}; the scene's objects are "
                         f"{list(scene.objects)}")
    ranked = model.recognize(scene, x, trajector)
    if not ranked:
        pairs = [v for v in model if FrameType(model[v].type).reference_count == 2]
        hint = (f"; verbs with two references ({', '.join(pairs)}) need two objects besides "
                f"the trajector, and the scene has {len(scene.objects) - 1}"
                if pairs and len(scene.objects) < 3 else "")
        raise ValueError(f"no (verb, reference) pair could score the trajectory{hint}")
    rows = [[i + 1, r.verb, reference_name(r.reference), _f(r.loglik_per_frame, 3)]
            for i, r in enumerate(ranked[: args.top])]
    print(f"rpdhmm recognize: trajector {trajector}{note}, {len(x)} frames; best: "
          f"{ranked[0].verb} relative to {reference_name(ranked[0].reference)}")
    print(_table(["rank", "verb", "reference", "loglik/frame"], rows))
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .data import load_dataset, load_ground_truth

    _check_outputs([("--json", args.json)], [("MODEL", args.model),
                                             *_dataset_files(args.dataset)], stdout=["--json"])
    report = sys.stderr if _is_standard_output(args.json) else sys.stdout
    model = _load_model(args.model)
    demos = load_dataset(args.dataset)
    try:
        truth = load_ground_truth(args.dataset, demos)
    except FileNotFoundError:
        truth = {}
    known = [d for d in demos if d.verb in model]
    skipped = len(demos) - len(known)
    if not known:
        raise ValueError(f"{args.dataset}: no demonstration of the model's verbs "
                         f"{sorted(model)}")
    bar = _bar(args, "evaluate")
    per: dict[str, dict[str, Any]] = {}
    try:
        for i, d in enumerate(known):
            bar.update(i, len(known), d.id or "")
            try:
                source, D, theta, best = _evaluate_one(model, d, truth)
            except (ValueError, TypeError) as err:  # say which demonstration it was
                raise ValueError(f"{args.dataset}: demonstration {d.id!r}: "
                                 f"{_message(err)}") from err
            p = per.setdefault(d.verb, {"D": [], "theta": [], "right": 0, "n": 0,
                                        "sources": set()})
            p["D"].append(D)
            if theta is not None:
                p["theta"].append(theta)
            p["n"] += 1
            p["right"] += best.verb == d.verb
            p["sources"].add(source)
        bar.update(len(known), len(known), "done")
    finally:
        bar.close()
    # pose verbs add the orientation error (SPEC §9) beside D; without one
    # the output is what it was
    theta = {v: float(np.mean(p["theta"])) for v, p in per.items() if p["theta"]}
    rows = []
    for v, p in per.items():
        row = [v, model[v].type, p["n"], _f(float(np.mean(p["D"])))]
        if theta:
            row.append(_f(theta[v]) if v in theta else "-")
        rows.append([*row, f"{p['right']}/{p['n']}", " + ".join(sorted(p["sources"]))])
    n = sum(p["n"] for p in per.values())
    right = sum(p["right"] for p in per.values())
    header = ["verb", "type", "demos", "D [px]", *(["orientation [deg]"] if theta else []),
              "recognised", "references from"]
    print(_table(header, rows), file=report)
    mean_D = float(np.mean([np.mean(p["D"]) for p in per.values()]))
    mean_theta = float(np.mean(list(theta.values()))) if theta else None
    print(f"rpdhmm evaluate: {n} demonstrations, mean D over verbs {_f(mean_D)} px, "
          + (f"mean orientation error over pose verbs {_f(mean_theta)} deg, " if theta else "")
          + f"verb recognition {right}/{n} ({100.0 * right / n:.1f} %)"
          + (f"; {skipped} demonstrations of other verbs skipped" if skipped else ""),
          file=report)
    if args.json:
        doc = {"D": {v: float(np.mean(p["D"])) for v, p in per.items()},
               "D_per_demonstration": {v: [float(x) for x in p["D"]] for v, p in per.items()}}
        if theta:
            doc.update({"orientation_error": theta,
                        "orientation_error_per_demonstration": {
                            v: [float(x) for x in p["theta"]] for v, p in per.items()
                            if p["theta"]},
                        "mean_orientation_error": mean_theta})
        doc.update({"recognition_accuracy": right / n, "recognised": right, "demonstrations": n,
                    "skipped": skipped, "references": {v: sorted(p["sources"])
                                                       for v, p in per.items()}})
        _write_text_output(args.json, json.dumps(doc, indent=2) + "\n")
    return 0


def _evaluate_one(model, d, truth):
    """(where the reference came from, D, the orientation error in degrees of
    a pose verb (None for a position verb), best recognition) for one
    demonstration."""
    from .evaluation import generation_error, orientation_error
    from .frames import resolve_reference

    gt = truth.get(d.id) if d.id is not None else None
    # a pose verb scores and generates with the demonstration's orientations
    q = d.orientation if model[d.verb].has_orientation else None
    if gt is not None:
        # the model's type may differ from the truth's: a reference it cannot
        # use ("x0" for C2) becomes the candidate it can
        ref, _ = resolve_reference(model[d.verb].type, d.scene, d.trajector, gt.reference,
                                   fallback=True, verb=d.verb, function="evaluate")
        source = "ground truth"
    else:
        scores = model[d.verb].score_references(d.scene, d.trajector, d.trajectory, q)
        if not scores:
            raise ValueError("no reference candidate scores")
        ref = max(scores, key=lambda k: scores[k])
        source = "recognised"
    g = model.generate(d.scene, d.verb, d.trajector, ref,
                       orientation=None if q is None else q[0])
    D = generation_error(d.trajectory, g.trajectory)
    theta = None if q is None else orientation_error(q, g.orientation)
    best = model.recognize(d.scene, d.trajectory, d.trajector, orientation=q)[0]
    return source, D, theta, best


def _cmd_inspect(args: argparse.Namespace) -> int:
    from . import limits
    from .model import _generated_frames, _load_model_file

    model, doc = _load_model_file(args.model)  # the file is read once
    print(f"{args.model}: format {doc.get('format')} version {doc.get('version')}, written by "
          f"rpdhmm {str(doc.get('rpdhmm', 'unknown'))[:40]}; {len(model)} verbs")

    def count(x: float) -> str:  # a duration or a frame count, huge ones short
        return str(int(x)) if x < 1e15 else f"{x:.3g}"

    rows = []
    for v in model:
        vm = model[v]
        d = np.floor(np.asarray(vm.hmm.durations_, dtype=float) + 0.5)
        frames = _generated_frames(vm.hmm.durations_, vm.windows)
        shown = count(frames) + (f" (over the limit {limits.MAX_GENERATED_FRAMES})"
                                 if frames > limits.MAX_GENERATED_FRAMES else "")
        tr = vm.training
        rows.append([v, vm.type, vm.n_states, shown, " ".join(count(x) for x in d),
                     tr.get("n_demonstrations", "-")])
    print(_table(["verb", "type", "states", "frames", "durations (frames per state)",
                  "demos"], rows))
    for v in model:
        tr = model[v].training
        ids, refs = tr.get("demonstration_ids") or [], tr.get("references") or []
        if refs:
            pairs = ", ".join(f"{i}:{reference_name(r)}" if i is not None
                              else reference_name(r)
                              for i, r in zip(ids or [None] * len(refs), refs))
            print(f"  {v}: training references {pairs}")
        if model[v].object_heading:
            print(f"  {v}: the frame turns with the reference object's heading where the scene "
                  "gives its orientation")
        if model[v].start_frame_axes == "camera":
            print(f"  {v}: the start frame is in the camera's axes (the motion leaves its start "
                  "the same way in the image, whichever way the frame turns)")
        cv = tr.get("cv_scores") or {}
        if cv:
            print(f"  {v}: held-out loglik/frame by state count "
                  + ", ".join(f"{n}: {_f(s, 3) if s is not None else 'n/a'}"
                              for n, s in cv.items()))
    windows = {tuple(model[v].windows) for v in model}
    for w in windows:
        print("delta windows: " + "; ".join("(" + ", ".join(f"{c:g}" for c in win) + ")"
                                            for win in w))
    return 0


def _cmd_execute(args: argparse.Namespace) -> int:
    try:
        from . import robot
    except ImportError as err:
        raise _ToolMissing(str(err)) from None
    if args.plot:
        _require("matplotlib", "drawing --plot")
    from .data import load_scene

    if _is_dash(args.plot):
        raise ValueError("argument --plot: '-' (standard output) is not supported for --plot "
                         "(it is the PREFIX of two figure files); give a prefix")
    plots = [f"{args.plot}_{name}.png" for name in ("joints", "tool_path")] if args.plot else []
    if args.video and not args.sim:
        raise ValueError("argument --video: expected together with --sim (the video is of "
                         "the simulated world)")
    if args.sim:
        from .experiments.execution import VERB_GOALS

        if args.verb not in VERB_GOALS:
            raise ValueError(f"argument --sim: expected one of the verbs whose goal is known "
                             f"({', '.join(VERB_GOALS)}), got {args.verb!r}")
        if args.plot:
            plots.append(f"{args.plot}_strip.png")
    _check_outputs([("-o/--output", args.output), ("--npz", args.npz),
                    *(("--plot", p) for p in plots), ("--video", args.video)],
                   [("MODEL", args.model), ("--scene", args.scene),
                    ("--calibration", args.calibration)], stdout=["-o/--output"])
    to_stdout = _is_standard_output(args.output)
    out = sys.stderr if to_stdout else sys.stdout
    model = _load_model(args.model)
    scene = load_scene(args.scene)
    g = _generate(args, model, scene)
    try:
        arm = robot.load_robot(args.robot) if args.tool_offset is None \
            else robot.load_robot(args.robot, tool_offset=args.tool_offset)
    except ImportError as err:
        raise _ToolMissing(str(err)) from None
    cal = _calibration(robot, args.calibration)
    bar = _bar(args, "execute")
    bar.update(0, 1, f"inverse kinematics along {len(g.trajectory)} waypoints")
    try:
        # a pose verb's tool follows its generated orientations; else the tool points down
        jt = robot.plan_trajectory(arm, g.trajectory, cal,
                                   orientation="down" if g.orientation is None
                                   else g.orientation)
        bar.update(1, 1, "done")
    finally:
        bar.close()
    conv = jt.converged
    counts = {s.value: sum(1 for x in jt.status if x is s) for s in robot.IKStatus}
    offset = "" if args.tool_offset is None else (
        f", tool offset ({', '.join(f'{v:g}' for v in args.tool_offset[:3])}) m"
        + (f" turned by ({', '.join(f'{v:g}' for v in args.tool_offset[3:])})"
           if len(args.tool_offset) == 7 else ""))
    print(f"rpdhmm execute: {args.verb} of {args.trajector} relative to "
          f"{reference_name(g.reference or '-')} "
          f"on the {jt.robot_name} ({len(jt.joint_names)} joints){offset}", file=out)
    print(f"  waypoints: {len(jt.status)}; " + ", ".join(f"{k}: {n}" for k, n in counts.items()
                                                          if n), file=out)
    if not conv.all():
        print(f"  not converged at waypoints {_ranges(np.flatnonzero(~conv))}", file=out)
    print(f"  worst residual: position {jt.position_error.max() * 1e3:.3g} mm, orientation "
          f"{math.degrees(jt.orientation_error.max()):.3g} deg; inside joint limits: "
          f"{'yes' if jt.within_limits else 'no'}", file=out)
    nominal = (len(jt.times) - 1) / robot.DEFAULT_FPS
    print(f"  velocity: peak |qdot|/limit {jt.peak_velocity_ratio:.3f} at 30 frame/s; time "
          f"scale x{jt.time_scale:.3f} ({nominal:.2f} s -> {jt.times[-1]:.2f} s)", file=out)
    wrote = []
    if to_stdout:
        robot.trajectory._write_trajectory_csv_to(sys.stdout, jt)
        sys.stdout.flush()
    elif args.output:
        robot.save_trajectory_csv(jt, args.output)
        wrote.append(args.output)
    if args.npz:
        robot.save_trajectory_npz(jt, args.npz, add_suffix=False)  # the name given, as -o
        wrote.append(args.npz)
    if args.plot:
        from . import plotting

        for name, fn in (("joints", plotting.plot_joints),
                         ("tool_path", plotting.plot_tool_path)):
            path = f"{args.plot}_{name}.png"
            plotting.save(fn(jt), path)
            wrote.append(path)
    if args.sim:
        wrote += _execute_sim(args, scene, g, out)
    if wrote:
        print(f"  wrote {', '.join(wrote)}", file=out)
    if not conv.all():
        print(f"rpdhmm execute: warning: {_unconverged_advice(jt, robot.IKStatus)}",
              file=sys.stderr)
    return 0


def _execute_sim(args: argparse.Namespace, scene: Any, g: Any, out: Any) -> list[str]:
    """``execute --sim``: the request in the simulated world (MuJoCo), with the
    gripper's tool point at the held object; its success measured when the
    verb is one of the demonstrator's; a keyframe strip (with --plot) and a
    video (--video)."""
    from .experiments import execution

    ok, why = execution.sim_available()
    if not ok:
        raise _ToolMissing(f"--sim needs MuJoCo: {why}; install it with "
                           f"{execution.INSTALL_SIM}")
    if scene.m != 2 or args.robot != "pa10":
        raise ValueError("argument --sim: expected a 2-D scene on the pa10, got a "
                         f"{scene.m}-D scene on the {args.robot}")
    from .data import GenerationRequest
    from .robot import sim

    req = GenerationRequest(args.verb, scene, args.trajector, g.reference)
    e = execution.execute_request(None, req, points=g.trajectory)
    c = e.check
    clear = "-" if not c.clearance else f"{1e3 * c.min_clearance:.1f} mm"
    print(f"  simulated world: {'success' if c.success else 'FAILED'}; end {c.end_error:.1f} px "
          f"off the target ({execution.VERB_GOALS[args.verb].description}), IK "
          f"{int(e.traj.converged.sum())}/{len(e.traj.status)} with the gripper, min clearance "
          f"{clear}", file=out)
    for why in c.reasons:
        print(f"    {why}", file=out)
    world = sim.SimWorld(e.world)
    wrote = []
    if args.plot:
        path = f"{args.plot}_strip.png"
        sim.keyframe_strip(world, e.traj, path, title=f"{args.verb}: {args.trajector}")
        wrote.append(path)
    if args.video:
        path, _n = sim.write_video([(world, e.traj, args.verb)], args.video)
        wrote.append(str(path))
    world.close()
    return wrote


def _calibration(robot: Any, value: str | None):
    """``--calibration``: a built-in name (``front``, ``table``), a JSON file, or
    None (the default of the data's dimension, chosen by plan_trajectory)."""
    if value is None:
        return None
    if value in robot.CALIBRATION_NAMES:
        return robot.named_calibration(value)
    return robot.load_calibration(value)


def _unconverged_advice(jt, status) -> str:
    """The warning for a joint trajectory with unconverged waypoints: how many,
    why that usually is, and what to try."""
    conv = jt.converged
    far = sum(1 for s in jt.status if s is status.OUT_OF_REACH)
    text = (f"IK did not converge at {int((~conv).sum())} of {len(conv)} waypoints"
            + (f" ({far} beyond the arm's reach)" if far else "") + f": the {jt.robot_name} ")
    if jt.target_orientations is not None:
        text += ("cannot take those tool poses (positions too near its base or too far for its "
                 "joint limits, or orientations its wrist cannot take there); try --tool-offset "
                 "to say how the tool holds the object (without it the tool frame is the "
                 "object's, so an upright object points the tool's z axis up), ")
    else:
        text += ("cannot reach those positions with the tool pointing down; try --tool-offset "
                 "(a longer tool reaches farther and lower), ")
    return text + ("a --calibration that puts the scene nearer the middle of the arm's "
                   "workspace, or another --robot")


class _ToolMissing(Exception):
    """An optional dependency of a subcommand is not installed."""


#: The extra of pyproject.toml that installs each optional module.
_EXTRA_OF = {"matplotlib": "plot", "pinocchio": "robot"}


def _require(module: str, what: str) -> None:
    """Refuse, before any work is done, a request that needs an optional module
    that is not installed, naming the extra that installs it."""
    import importlib

    try:
        importlib.import_module(module)
    except ImportError:
        extra = _EXTRA_OF[module]
        raise _ToolMissing(f"{what} needs {module}, which is not installed: "
                           f'pip install "rpdhmm[{extra}]"') from None


# ----------------------------------------------------------------------------- parser


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``prog: error: message``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        #: the subcommands' parsers by name (filled by :func:`build_parser`)
        self.subcommands: dict[str, argparse.ArgumentParser] = {}

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def _print_message(self, message: str, file: Any = None) -> None:
        # argparse ignores a failed write; a closed pipe must end the run as
        # it does elsewhere (main(): quietly, status 141).
        if message:
            try:
                (file or sys.stderr).write(message)
            except BrokenPipeError:
                raise
            except (AttributeError, OSError):
                pass


def _stdout_help(what: str, printed: str) -> str:
    """Help of an output that may be standard output, where ``printed`` then goes."""
    return (f"{what} (replaced if it exists; '-': standard output, the {printed} then goes to "
            "stderr)")


def _model_arg(p: argparse.ArgumentParser, help: str = "model file") -> None:
    p.add_argument("model", metavar="MODEL", help=help)


def _scene_args(p: argparse.ArgumentParser) -> None:
    _model_arg(p, "model file written by 'rpdhmm train'")
    p.add_argument("--scene", required=True, metavar="SCENE.json",
                   help="scene file (docs/dataset_format.md; 'rpdhmm simulate' writes some)")
    p.add_argument("--verb", required=True, help="the verb to perform")
    p.add_argument("--trajector", required=True, metavar="ID", help="id of the object to move")
    p.add_argument("--reference", metavar="ID",
                   help="landmark object id, not the trajector (needed by C1/C2 verbs; "
                        "'center' is allowed, and for C1 'x0', the trajector's own start); "
                        "for a C5/C6 verb the two landmarks as A,B")
    p.add_argument("--anchoring", choices=("origin", "paper"), default="origin",
                   help="where the model's translation is anchored (default origin; "
                        "paper: eq. 12)")
    p.add_argument("--pin", choices=("exact", "frame", "state"), default="exact",
                   help="start: exact (default: the first frame on the trajector, at rest), "
                        "the first feature frame pinned, or the whole first state (eq. 15)")
    p.add_argument("--timing", choices=("scene", "average"), default="scene",
                   help="scene (default): the state durations follow the start-to-reference "
                        "distance where the verb learned that (train --scene-timing on); "
                        "average: the training average")
    p.add_argument("--start-frame", choices=("on", "off"), default="on",
                   help="multiply every state by its learned position relative to the start "
                        "(default on; off: the paper's plain generation)")
    p.add_argument("--via", type=_via, action="append", metavar="T:X,Y[,Z]",
                   help="pass through position X,Y[,Z] at frame T (negative: from the end, written "
                        "--via=-1:X,Y; "
                        "'rpdhmm inspect' shows a verb's frames); repeat for more")
    p.add_argument("--via-sigma", type=_positive_float, metavar="S",
                   help="make the via-points soft, with standard deviation S per coordinate "
                        "(default: exact)")
    p.add_argument("--clearance", type=_positive_float, metavar="R",
                   help="keep every frame at least R from the scene's other objects (all but "
                        "the trajector and the reference)")
    p.add_argument("--via-frame", choices=("world", "verb"), default="world",
                   help="the via-points' coordinates: the world (default) or the verb's "
                        "intrinsic frame")


_OUTPUTS = """\
Outputs: a file named by an option is replaced when it exists, as cp, gcc -o
or a shell's > do: atomically (a temporary file renamed over it), keeping its
permissions; a symbolic link is written through (the file it points to is
replaced, the link stays); a character device (/dev/null) or a FIFO is written
in place. '-' is standard output for the text outputs (generate -o, train -o,
evaluate --json, execute -o), not for figures, .npz files or directories. Only
a directory that would be replaced whole needs --force (simulate's data sets:
every file in them is deleted). Every output is checked before the work starts.
"""

_EPILOG = """\
Bad input exits with status 2 and one line on stderr; RPDHMM_DEBUG=1 shows the
traceback. A standard output closed by its reader (| head) ends the run
quietly with status 141 (128 + SIGPIPE, as for other tools).

""" + _OUTPUTS


def build_parser() -> _Parser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    ap = _Parser(prog="rpdhmm", description="Reference-point-dependent trajectory HMMs "
                 "(Sugiura, Iwahashi, Kashioka, IROS 2011): learn object-manipulation verbs "
                 "from demonstrations and generate trajectories for new scenes.",
                 epilog=_EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"rpdhmm {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="SUBCOMMAND", parser_class=_Parser)
    sub.required = True

    def command(name: str, func: Callable[[argparse.Namespace], int], **kwargs: Any
                ) -> argparse.ArgumentParser:
        """A subcommand's parser, with the common options, that runs ``func``."""
        p = sub.add_parser(name, parents=[common], **kwargs)
        p.set_defaults(func=func)
        return p

    p = command("demo", _cmd_demo, help="the paper's experiment and its report",
                description="The main job: learn the seven verbs from TA-2 ... TA-9 of "
                "the embedded demonstrator, evaluate on RA-5 and write DIR/report.md, "
                "DIR/report.html, DIR/results.json and the figures (Fig. 5-9, robot). "
                "With --3d the same in 3-D: the eight pose verbs (position and "
                "orientation) of the 3-D demonstrator.")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default out/demo, with --3d out/demo3d); the "
                        "report's files in it are replaced")
    p.add_argument("--3d", dest="three_d", action="store_true",
                   help="the 3-D demonstrator: Table I's seven verbs and pour on a table, "
                        "learned with their orientations; its report has Table II, the "
                        "references, D [mm], the orientation error [deg], figures in three "
                        "views and the PA-10 pouring with the generated orientation")
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="demonstrator seed "
                   "(default 0)")
    p.add_argument("--serial", action="store_true",
                   help="run the learning jobs in this process (default: a process pool)")
    p.add_argument("--sizes", type=_int_list, default=list(range(2, 10)), help=argparse.SUPPRESS)
    p.add_argument("--states", type=_int_list, default=None, help=argparse.SUPPRESS)
    p.add_argument("--no-robot", action="store_true", help=argparse.SUPPRESS)

    p = command("simulate", _cmd_simulate, help="write the demonstrator's data sets",
                description="Write the embedded demonstrator's TA-9 and RA-5 (Table I) "
                "as datasets with ground truth (DIR/TA-9, DIR/RA-5), the RA-5 start "
                "scenes (DIR/scenes/*.json) and DIR/requests.csv (verb, trajector and "
                "true landmark of each).")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output directory (requests.csv and scenes/*.json in it are replaced)")
    p.add_argument("--seed", type=_nonnegative_int, default=0, help="seed (default 0)")
    p.add_argument("--force", action="store_true",
                   help="replace existing DIR/TA-9 and DIR/RA-5 data sets (every file in them "
                        "is deleted; without --force an existing one is refused)")

    p = command("train", _cmd_train, help="learn every verb of a dataset",
                description="Learn every verb of DATASET (type, references and state "
                "count, eq. 8-9) and write the model file; prints the learning report.")
    p.add_argument("dataset", metavar="DATASET", help="dataset directory (manifest.json)")
    p.add_argument("-o", "--output", required=True, metavar="MODEL",
                   help=_stdout_help("model file to write", "report"))
    p.add_argument("--states", type=_state_counts, default=[6, 10, 14, 18], metavar="N,N,...",
                   help="candidate state counts, chosen among by leave-one-out (default "
                        f"6,10,14,18; each from 1 to {MAX_STATES}, and counts above the "
                        "feature frames of a verb's shortest demonstration, its frames minus "
                        "2, are not tried for it: a warning names them, and none left is an "
                        "error)")
    p.add_argument("--take", type=_take_count, metavar="L",
                   help="use only the first L demonstrations of every verb (TA-L from TA-9; "
                        "L >= 2: one demonstration leaves nothing to cross-validate; a verb "
                        "with a single demonstration in DATASET is learned with a warning)")
    p.add_argument("--scene-timing", choices=("on", "off"), default="off",
                   help="on: learn how each state's duration follows the distance from the "
                        "start to the reference (generation then follows it: generate "
                        "--timing); off (default): the training average")
    p.add_argument("--start-frame-axes", choices=("auto", "frame", "camera"), default="auto",
                   help="the axes of the positions relative to the start that generation "
                        "multiplies into every state: the verb's frame's, the camera's, or "
                        "auto (default): the ones they are more likely in (docs/frames.md)")
    p.add_argument("--serial", action="store_true",
                   help="run the jobs in this process (default: a process pool)")

    p = command("generate", _cmd_generate, help="generate a trajectory",
                description="Generate the maximum-likelihood trajectory of VERB for the "
                "trajector in a scene (eq. 24). Without -o the CSV goes to stdout.")
    _scene_args(p)
    p.add_argument("-o", "--output", metavar="traj.csv",
                   help="trajectory CSV to write (replaced if it exists; '-' or none: "
                        "standard output)")
    p.add_argument("--plot", metavar="traj.png",
                   help="plot the trajectory and its samples; the format comes from the "
                        "suffix (.png, .pdf, .svg, ...; none: PNG); replaced if it exists")
    p.add_argument("--samples", type=_sample_count, default=0, metavar="K",
                   help="also draw K trajectories from the distribution (written beside -o "
                        f"as NAME_sample1.csv ...; at most {MAX_SAMPLES})")
    p.add_argument("--seed", type=_seed64, default=0,
                   help="seed of the samples (0 to 2**64 - 1, default 0)")
    _orientation_arg(p, "whose CSV is then x,y,z,qw,qx,qy,qz")

    p = command("recognize", _cmd_recognize, help="rank (verb, reference) pairs",
                description="Rank (verb, reference) pairs for an observed trajectory "
                "by log-likelihood per frame. Every verb scores the trajectory, so it "
                "needs at least as many frames as the model's largest state count plus "
                "2 (the delta windows' ends): 12 frames for a 10-state verb ('rpdhmm "
                "inspect MODEL' shows the state counts).")
    _model_arg(p)
    p.add_argument("--scene", required=True, metavar="SCENE.json", help="scene file")
    p.add_argument("--trajectory", required=True, metavar="traj.csv",
                   help="trajectory CSV (at least the largest state count + 2 frames)")
    p.add_argument("--trajector", metavar="ID",
                   help="moved object (default: the one nearest the first position)")
    p.add_argument("--top", type=_positive_int, default=5, metavar="K",
                   help="show the K best pairs (default 5)")

    p = command("evaluate", _cmd_evaluate, help="D per verb and verb recognition",
                description="Generation error D (eq. 16) per verb against DATASET's "
                "demonstrations, generating with their ground-truth references when "
                "the dataset has ground_truth.json (else the best-scoring reference), "
                "and verb recognition accuracy with the scene given. A pose verb (learned "
                "with orientations) also gets its orientation error: the mean geodesic "
                "angle 2 acos |<q, q^>| in degrees between the demonstration's "
                "orientations and the generated ones resampled to its frames (as D "
                "resamples positions), per verb and as the mean over pose verbs, in the "
                "table and in --json (orientation_error, "
                "orientation_error_per_demonstration, mean_orientation_error).")
    _model_arg(p)
    p.add_argument("dataset", metavar="DATASET", help="dataset directory")
    p.add_argument("--json", metavar="FILE",
                   help=_stdout_help("also write the numbers as JSON", "table"))

    p = command("inspect", _cmd_inspect, help="what a model file holds",
                description="Verbs, types, state counts, durations, training references "
                "and the file's version.")
    _model_arg(p)

    p = command("execute", _cmd_execute, help="generate, then IK on a robot arm",
                description="Generate a trajectory, map it to the robot with the "
                "calibration, solve IK along it and check the joint speeds (needs "
                "Pinocchio).")
    _scene_args(p)
    p.add_argument("--robot", choices=("pa10", "panda", "ur5"), default="pa10",
                   help="arm (default pa10; panda/ur5 need example-robot-data)")
    _orientation_arg(p, "whose generated orientations the tool then follows (through the "
                        "calibration's rotation)")
    p.add_argument("--tool-offset", type=_tool_offset, metavar="x,y,z[,qw,qx,qy,qz]",
                   help="where the tool (the held object) is on the arm: its pose in the arm's "
                        "tool frame (flange to tool, in the flange's axes), x, y, z in metres "
                        "and optionally a unit quaternion, scalar first (default: none, the "
                        "arm's own tool frame: tool0, the flange, on the pa10 and the ur5, "
                        "panda_hand_tcp on the panda). The generated positions, and a pose "
                        "verb's orientations, are then the tool's, and a position verb points "
                        "the tool's z axis down. A value that starts with '-' is written "
                        "--tool-offset=-0.05,0,0.1")
    p.add_argument("--calibration", metavar="FILE|front|table",
                   help="image-to-robot calibration: a JSON file or a built-in name; front "
                        "(the default for images: the image stands up in front of the arm, "
                        "y up) or table (the image as a table top; 3-D data default to it)")
    p.add_argument("-o", "--output", metavar="joints.csv",
                   help=_stdout_help("joint trajectory CSV", "summary"))
    p.add_argument("--npz", metavar="joints.npz",
                   help="everything as .npz, under exactly this name (replaced if it "
                        "exists)")
    p.add_argument("--plot", metavar="PREFIX",
                   help="write PREFIX_joints.png and PREFIX_tool_path.png (replaced if they "
                        "exist); with --sim also PREFIX_strip.png")
    p.add_argument("--sim", action="store_true",
                   help="also execute it in the simulated world (MuJoCo, pip install "
                        "'rpdhmm[sim]'): the gripper holds the trajector among the scene's "
                        "objects; prints the verb's success measures")
    p.add_argument("--video", metavar="out.mp4",
                   help="with --sim: write a video of the execution (MP4, or GIF without "
                        "ffmpeg)")
    ap.subcommands = dict(sub.choices)
    for name in ("demo", "simulate", "train", "generate", "evaluate", "execute"):
        ap.subcommands[name].epilog = _OUTPUTS
        ap.subcommands[name].formatter_class = argparse.RawDescriptionHelpFormatter
    return ap


class _Terminated(BaseException):
    """SIGTERM arrived: end like an interrupt (not an Exception, so that no
    ``except Exception`` on the way swallows it)."""


def _raise_terminated(signum: int, frame: Any) -> None:
    raise _Terminated


@contextlib.contextmanager
def _terminate_on_sigterm():
    """Within the block SIGTERM raises :class:`_Terminated` in the main thread,
    so that a terminated command ends as an interrupted one does: the jobs
    still running are stopped and their workers killed, no output is left
    half-written, exit status 143. (Outside the main thread, where signal
    handlers cannot be set, nothing changes.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _warnings_on_stderr(prog: str):
    """The package's warnings (e.g. :class:`rpdhmm.learner.LearningWarning`)
    as one line each on stderr, ``<prog>: warning: <message>``, every time
    (also when an earlier call in this process gave the same one)."""
    with warnings.catch_warnings():
        show = warnings.showwarning
        warnings.simplefilter("always", UserWarning)

        def one_line(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, UserWarning) and category.__module__.startswith("rpdhmm"):
                text = " ".join(str(message).split())
                print(f"{prog}: warning: {text}", file=sys.stderr)
            else:
                show(message, category, filename, lineno, file, line)

        warnings.showwarning = one_line
        yield


def _message(err: BaseException) -> str:
    if isinstance(err, OSError) and err.strerror and err.filename:
        text = f"{err.filename}: {err.strerror}"
    else:
        text = str(err) or type(err).__name__
    return " ".join(text.split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status.

    Standard output and standard error never fail on a character their
    encoding lacks (it is written as a backslash escape, e.g. under
    ``PYTHONIOENCODING=ascii``), and a standard output closed by its reader
    (``rpdhmm recognize ... | head -1``) ends the run quietly with status 141,
    128 + SIGPIPE, what a shell reports for other tools stopped that way."""
    restore = _tolerant_streams()
    try:
        try:
            code = _main(argv)
        except SystemExit:  # argparse: --help, --version, usage errors
            _flush(sys.stdout)
            raise
        _flush(sys.stdout)
        return code
    except BrokenPipeError:
        _silence_stdout()
        return 141
    finally:
        restore()


def _flush(stream: Any) -> None:
    # Flushed here, so that a closed pipe is found inside main() and not at
    # the interpreter's exit ("Exception ignored ... BrokenPipeError").
    flush = getattr(stream, "flush", None)
    if flush is not None:
        flush()


def _silence_stdout() -> None:
    """Standard output goes to /dev/null from now on: the interpreter's final
    flush of what is still buffered must not fail again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
        return
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)


def _tolerant_streams() -> Callable[[], None]:
    """Make stdout and stderr write characters their encoding lacks as
    backslash escapes; returns the function that restores them."""
    saved = []
    for stream in (sys.stdout, sys.stderr):
        errors = getattr(stream, "errors", None)
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is None or errors not in ("strict", None):
            continue
        try:
            reconfigure(errors="backslashreplace")
        except (OSError, ValueError, TypeError):
            continue
        saved.append((stream, errors))

    def restore() -> None:
        for stream, errors in saved:
            with contextlib.suppress(OSError, ValueError, TypeError):
                stream.reconfigure(errors=errors or "strict")
    return restore


def _say(text: str) -> None:
    """One line on stderr; a stderr that cannot be written is left alone."""
    with contextlib.suppress(OSError, ValueError):
        print(text, file=sys.stderr)


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # reported by the subcommand's parser, so that its name is in the message
        parser.subcommands.get(args.command, parser).error(
            f"unrecognized arguments: {' '.join(extra)}")
    prog = f"rpdhmm {args.command}"
    debug = bool(os.environ.get("RPDHMM_DEBUG"))
    try:
        with _terminate_on_sigterm(), _warnings_on_stderr(prog):
            code = int(args.func(args) or 0)
            _flush(sys.stdout)
            return code
    except KeyboardInterrupt:
        _say(f"{prog}: interrupted")
        return 130
    except BrokenPipeError:
        raise
    except _Terminated:
        _say(f"{prog}: terminated")
        return 128 + signal.SIGTERM
    except _ToolMissing as err:
        if debug:
            raise
        _say(f"{prog}: error: {_message(err)}")
        return 2
    except MemoryError as err:  # a request too large for this machine
        if debug:
            raise
        _say(f"{prog}: error: not enough memory for this request ({_message(err)})")
        return 2
    except (DataError, ValueError, TypeError, OSError) as err:
        # ModelFormatError and DataError are ValueErrors.
        if debug:
            raise
        _say(f"{prog}: error: {_message(err)}")
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
