"""The 3-D report (rpdhmm demo --3d): its files, its numbers, determinism, its figures.

One real ``python -m rpdhmm demo --3d`` run on a small configuration (TA-2 and
TA-4, state counts 6 and 10; a process pool) is shared by the module, and one
:func:`rpdhmm.experiments.report3d.run_demo3d` call in this process (serial)
with the same seed: the two must write the same ``results.json``, and its
numbers are checked against values computed here from the models and the
data, and against every number the Markdown prints.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import figure_checks
import numpy as np
import pytest
from test_cli import assert_one_line_error, run
from test_report import _has_pinocchio, _png_content

import rpdhmm
from rpdhmm import orientation as quat
from rpdhmm.experiments import figures, report, report3d
from rpdhmm.experiments.demonstrator import VERBS
from rpdhmm.experiments.demonstrator3d import (
    LANDMARK_VERBS3D,
    NATURAL_FRAME3D,
    OBJECT_HEIGHT,
    OBJECT_RADIUS,
    VERBS3D,
    make_experiment3d,
)
from rpdhmm.learner import LearnerConfig

SEED = 2
SIZES = (2, 4)
STATES = (6, 10)


def _run_cli(out: Path, *extra: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "rpdhmm", "demo", "--3d", "--out", str(out), "--seed", str(SEED),
         "--sizes", ",".join(map(str, SIZES)), "--states", ",".join(map(str, STATES)), *extra],
        capture_output=True, text=True, env=env, timeout=600,
    )


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("demo3d")
    proc = _run_cli(out)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr
    return out, proc


@pytest.fixture(scope="module")
def demo_dir(cli_run) -> Path:
    return cli_run[0]


@pytest.fixture(scope="module")
def api(tmp_path_factory):
    """The same demo through the API, in this process."""
    out = tmp_path_factory.mktemp("demo3d-api")
    return report3d.run_demo3d(out, seed=SEED, sizes=SIZES,
                               config=LearnerConfig(state_counts=STATES), executor="serial")


@pytest.fixture(scope="module")
def written(demo_dir) -> dict:
    """results.json and timings.json (parsed) and report.md of the command's run."""
    text = {p.name: p.read_text(encoding="utf-8") for p in demo_dir.iterdir()
            if p.suffix in (".json", ".md")}
    return {"results": json.loads(text["results.json"]),
            "timings": json.loads(text["timings.json"]), "markdown": text["report.md"]}


@pytest.fixture(scope="module")
def results(written) -> dict:
    return written["results"]


@pytest.fixture(scope="module")
def timings(written) -> dict:
    return written["timings"]


@pytest.fixture(scope="module")
def markdown(written) -> str:
    return written["markdown"]


@pytest.fixture(scope="module")
def exp():
    return make_experiment3d(SEED)


# ----------------------------------------------------------------------------- the files


def test_the_report_files_and_figures(demo_dir, results):
    for name in ("report.md", "report.html", "results.json", "timings.json"):
        assert (demo_dir / name).is_file(), name
    expected = {"type_scores.png", "error_vs_size.png", "orientation_error_vs_size.png",
                *(f"views_{v}.png" for v in VERBS3D)}
    if _has_pinocchio():
        expected |= {"robot_joints.png", "robot_tool_path.png"}
    assert {p.name for p in demo_dir.glob("*.png")} == expected
    for name in expected:
        non_white, colours = _png_content(demo_dir / name)
        assert non_white > 0.04 and colours > 100, (name, non_white, colours)
    page = (demo_dir / "report.html").read_text(encoding="utf-8")
    markdown = (demo_dir / "report.md").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "<script" not in page
    images = re.findall(r'<img src="([^"]+)"', page)
    assert images == re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)
    assert set(images) == expected
    assert results["seed"] == SEED and results["version"] == rpdhmm.__version__
    assert results["sizes"] == list(SIZES)


def test_the_command_prints_what_the_report_holds(cli_run, results):
    out, proc = cli_run
    lines = proc.stdout.splitlines()
    assert lines[0] == (f"rpdhmm demo --3d: seed {SEED}, TA-{SIZES[0]} .. TA-{SIZES[-1]}, RA-5 "
                        f"(8 pose verbs, mm)")
    same = sum(results["table2"][v] == NATURAL_FRAME3D[v] for v in VERBS)
    assert lines[1] == (f"  Table II: {same}/7 verbs get their natural type; pour: "
                        f"{results['table2']['pour']} (natural C2)")
    at = results["reference_at_largest"]
    assert lines[2].startswith(f"  references right (TA-{SIZES[-1]}): {at['right']}/{at['total']};")
    L = str(SIZES[-1])
    mean_D = np.mean([results["D"][v][L] for v in VERBS3D])
    mean_t = np.mean([results["orientation_error"][v][L] for v in VERBS3D])
    assert lines[3] == (f"  mean D at L = {L}: {mean_D:.2f} mm; mean orientation error: "
                        f"{mean_t:.2f} deg")
    assert lines[-1].startswith(f"  wrote {out / 'report.md'}, ")


def _same(a, b, where="") -> None:
    """``a`` and ``b`` equal, floats to 1e-9 relative."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert isinstance(b, float) and b == pytest.approx(a, rel=1e-9, abs=1e-15), where
    else:
        assert a == b, where


#: what the learner found: the same bits in every run
LEARNED = ("version", "seed", "sizes", "table2", "states", "natural_frame", "reference_accuracy",
           "reference_counts", "recognition_accuracy", "recognition", "type_scores",
           "cv_scores", "reference_by_verb", "reference_at_largest")


def test_two_runs_with_one_seed_give_the_same_results(results, timings, api):
    """The command (a process pool) and the API in this process (serial) with one
    seed: the learned results bit for bit, every number generated from them to 1e-9
    (the banded solve of a pose verb, 18 features a frame, is not bit-reproducible
    from call to call: last-digit differences of about 1e-12 relative)."""
    other = json.loads((api.out_dir / "results.json").read_text(encoding="utf-8"))
    assert list(other) == list(results)
    for key in LEARNED:
        assert other[key] == results[key], key
    _same(results, other)
    assert api.summary == other
    mine = json.loads((api.out_dir / "timings.json").read_text(encoding="utf-8"))
    assert set(mine) == set(timings) and mine["seed"] == timings["seed"] == SEED
    assert timings["demo_seconds"] >= timings["experiment_seconds"] > 0
    # results.json holds no wall-clock time, so that it is the same every run
    assert not [k for k in results if "seconds" in k]


# ----------------------------------------------------------------------------- the numbers


def test_learned_with_orientations(api, results):
    model = api.results.models[max(SIZES)]
    assert sorted(model.verbs) == sorted(VERBS3D)
    assert all(vm.has_orientation for vm in model.verbs.values())  # pose verbs
    assert results["natural_frame"] == dict(NATURAL_FRAME3D)
    reports = api.results.reports[max(SIZES)]
    assert results["table2"] == {v: r.chosen_type for v, r in reports.items()}


def test_references_against_the_truth(results, api, exp):
    """Counted here from the learner's reports and the demonstrator's truth."""
    reports = api.results.reports[max(SIZES)]
    right = total = 0
    for v in LANDMARK_VERBS3D:
        r = reports[v]
        got = sum(exp.truth[i].reference == ref for i, ref in zip(r.demonstration_ids,
                                                                   r.references))
        assert results["reference_by_verb"][v] == {"right": got, "total": max(SIZES)}
        right, total = right + got, total + max(SIZES)
    assert set(results["reference_by_verb"]) == set(LANDMARK_VERBS3D)
    at = results["reference_at_largest"]
    assert (at["L"], at["right"], at["total"]) == (max(SIZES), right, total)
    assert at["accuracy"] == right / total


def _slerp_resample(q: np.ndarray, n: int) -> np.ndarray:
    """q (T, 4) at n frames on normalised time, slerp between neighbours."""
    s = np.linspace(0.0, len(q) - 1, n)
    out = []
    for x in s:
        i = min(math.floor(x), len(q) - 2)
        f = x - i
        a, b = q[i], q[i + 1]
        if np.dot(a, b) < 0:
            b = -b
        w = math.acos(min(1.0, abs(float(np.dot(a, b)))))
        if w < 1e-12:
            out.append(a)
        else:
            out.append((math.sin((1 - f) * w) * a + math.sin(f * w) * b) / math.sin(w))
    return np.array(out)


def test_d_and_orientation_error_against_a_computation_here(results, api, exp):
    """D (eq. 16 in 3-D) and the mean geodesic angle 2 acos |<q, q̂>| of every verb and L,
    generating here from the models for every RA-5 request."""
    for L in SIZES:
        model = api.results.models[L]
        for v in VERBS3D:
            Ds, thetas = [], []
            for demo, req in zip(exp.test, exp.requests):
                if demo.verb != v:
                    continue
                ref = report.request_reference(model, v, req.reference)
                g = model.generate(req.scene, v, req.trajector, ref,
                                   orientation=demo.orientation[0])
                Ds.append(rpdhmm.generation_error(demo.trajectory, g.trajectory))
                q = _slerp_resample(g.orientation, demo.T)
                dots = np.clip(np.abs(np.sum(q * demo.orientation, axis=1)), 0.0, 1.0)
                thetas.append(np.degrees(np.mean(2.0 * np.arccos(dots))))
            assert len(Ds) == 5
            assert results["D"][v][str(L)] == pytest.approx(np.mean(Ds), rel=1e-9), (v, L)
            assert results["orientation_error"][v][str(L)] == pytest.approx(
                np.mean(thetas), rel=1e-6, abs=1e-5), (v, L)
    # the examples are RA-5 requests of their verb with their own numbers
    for v, e in results["examples"].items():
        assert e["demonstration"].startswith(f"RA-{v}-")
        assert 0 < e["D"] < 1000 and 0 <= e["orientation_error"] <= 180


def test_recognition_scores_orientations(results, api, exp):
    model = api.results.models[max(SIZES)]
    demo = next(d for d in exp.test if d.id in results["recognition"])
    ranked = model.recognize(demo.scene, demo.trajectory, demo.trajector,
                             orientation=demo.orientation)
    assert results["recognition"][demo.id] == {"verb": demo.verb, "recognised": ranked[0].verb,
                                               "reference": ranked[0].reference}
    assert len(results["recognition"]) == len(exp.test) == 40
    hits = sum(r["verb"] == r["recognised"] for r in results["recognition"].values())
    assert results["recognition_accuracy"] == hits / 40


def test_robot_executes_pour_with_its_orientation(results, markdown):
    rob = results["robot"]
    if not _has_pinocchio():
        assert rob["available"] is False and "Not run" in markdown
        return
    assert rob["available"] is True and rob["verb"] == "pour"
    assert rob["demonstration"] == results["examples"]["pour"]["demonstration"]
    assert rob["calibration"]["kind"] == "transform"
    assert 0 < rob["converged"] <= rob["waypoints"]
    assert rob["ik_success_rate"] == rob["converged"] / rob["waypoints"]
    if rob["converged"] == rob["waypoints"]:
        assert rob["worst_position_residual_m"] < 1e-3
        assert math.degrees(rob["worst_orientation_residual_rad"]) < 0.5
    assert "## Robot: the generated 'pour' on the PA-10, with its orientation" in markdown


def test_table_to_robot_puts_the_motion_in_front_of_the_arm():
    pts = np.array([[100.0, 300.0, 50.0], [500.0, 700.0, 250.0]])
    m = report3d.table_to_robot(pts)
    middle = np.array([300.0, 500.0, 0.0, 1.0])
    assert m[:3] @ middle == pytest.approx([report3d.ROBOT_REACH_M, 0.0,
                                            report3d.TABLE_HEIGHT_M])
    # table +x to the arm's right (-y), +y away from it (+x), 1 mm -> 1 mm
    assert m[:3, :3] @ [1, 0, 0] == pytest.approx([0, -0.001, 0])
    assert m[:3, :3] @ [0, 1, 0] == pytest.approx([0.001, 0, 0])
    r = report3d.TOOL_IN_OBJECT
    assert r.T @ r == pytest.approx(np.eye(3)) and np.linalg.det(r) == pytest.approx(1.0)
    assert r[:, 2] == pytest.approx([1, 0, 0])  # the tool's z along the object's x (spout)


# ----------------------------------------------------------------------------- the markdown


def test_markdown_tables_carry_the_json(markdown, results, timings):
    fmt = report.fmt
    L = [str(x) for x in SIZES]
    Lmax = L[-1]
    for v in VERBS3D:
        ok = "yes" if results["table2"][v] == NATURAL_FRAME3D[v] else "**no**"
        refs = results["reference_by_verb"].get(v)
        rr = f"{refs['right']}/{refs['total']}" if refs else "- (C3)"
        assert (f"| {v} | {results['table2'][v]} | {NATURAL_FRAME3D[v]} | {ok} | "
                f"{results['states'][v]} | {rr} | {fmt(timings['learn_seconds'][v])} |"
                in markdown), v
        assert f"| {v} | " + " | ".join(fmt(results["D"][v][x], 1) for x in L) + " |" in markdown
        assert (f"| {v} | " + " | ".join(fmt(results["orientation_error"][v][x], 1) for x in L)
                + " |" in markdown), v
        d = results["D_variants"][v]
        assert (f"| {v} | {results['table2'][v]} | "
                + " | ".join(fmt(d[k]) for k in report._VARIANTS) in markdown), v
        ts = results["type_scores"][v]["C3"]
        assert f"{fmt(ts['raw'], 3)} / {fmt(ts['penalised'], 3)}" in markdown
        e = results["examples"][v]
        assert (f"RA-5 demonstration {e['demonstration']}: D {fmt(e['D'], 1)} mm, orientation "
                f"error {fmt(e['orientation_error'], 1)}°." in markdown), v
    at = results["reference_at_largest"]
    assert f"| total |  |  | {at['right']}/{at['total']} ({100 * at['accuracy']:.1f} %) |" \
        in markdown
    seven = sum(results["table2"][v] == NATURAL_FRAME3D[v] for v in VERBS)
    assert f"Table II: {seven}/7 of Table I's verbs get their natural type" in markdown
    assert f"{100 * results['recognition_accuracy']:.1f} %" in markdown
    mean_D = np.mean([results["D"][v][Lmax] for v in VERBS3D])
    assert f"Mean over the verbs at L = {Lmax}: {fmt(mean_D, 1)} mm." in markdown
    for heading in ("Table I", "Table II", "Fig. 6", "Generated beside demonstrated",
                    "Fig. 9", "Orientation error", "References and recognition",
                    "Learning time per verb", "Anchoring, start pin and start frame", "Robot",
                    "Reproduce"):
        assert f"\n## {heading}" in markdown, heading
    # the 2-D report's section order
    order = [markdown.index(f"\n## {h}") for h in ("Table I", "Table II", "Fig. 6", "Fig. 9",
                                                   "References", "Learning time", "Anchoring",
                                                   "Robot", "Reproduce")]
    assert order == sorted(order)


def _numbers(tree) -> list[float]:
    """Every number of a JSON document, numeric keys (training-set sizes) included."""
    if isinstance(tree, dict):
        keys = [float(k) for k in tree if re.fullmatch(r"\d+", k)]
        return keys + [x for v in tree.values() for x in _numbers(v)]
    if isinstance(tree, list):
        return [x for v in tree for x in _numbers(v)]
    if isinstance(tree, bool) or tree is None or isinstance(tree, str):
        return []
    return [float(tree)]


def test_every_number_in_the_tables_is_the_jsons(markdown, results, timings, exp):
    """Every number in a table of report.md is a number of results.json or
    timings.json (or of the data, for Table I), as printed: a number that came from
    nowhere, or a wrong one, fails."""
    pool = _numbers(results) + _numbers(timings)
    pool += [100 * x for x in pool]  # percentages
    pool.append(float(np.mean(list(timings["learn_seconds"].values()))))  # their mean
    rob = results.get("robot", {})
    if rob.get("available"):
        pool += [rob["worst_position_residual_m"] * 1e3,
                 math.degrees(rob["worst_orientation_residual_rad"])]
    sets = [(f"TA-{L}", exp.training(L), L) for L in SIZES] + [("RA-5", list(exp.test), 5)]
    for _, demos, per in sets:
        pool += [len(VERBS3D), per, len(demos), np.mean([len(d.scene.objects) for d in demos]),
                 np.mean([d.T for d in demos]),
                 np.mean([np.degrees(np.max(quat.angle_between(d.orientation[0], d.orientation)))
                          for d in demos])]
    pool = np.array(pool)
    unmatched = []
    for line in markdown.splitlines():
        if not line.startswith("| ") or line.startswith("| verb |") or line.startswith("| type"):
            continue
        cells = line.strip("| ").split(" | ")[1:]  # the first cell names the row
        for cell in cells:
            for tok in re.findall(r"(?<![\w.-])-?\d+(?:\.\d+)?(?:e-?\d+)?", cell):
                value = float(tok)
                if "e" in tok:
                    ok = np.any(np.isclose(pool, value, rtol=5e-3, atol=0))
                else:
                    digits = len(tok.split(".")[1]) if "." in tok else 0
                    ok = np.any(np.abs(pool - value) <= 0.5 * 10.0 ** -digits + 1e-9)
                if not ok:
                    unmatched.append((line[:40], tok))
    assert unmatched == []


def test_every_number_in_the_tables_check_can_fail(markdown, results, timings, exp):
    """The check above finds a number changed in the document."""
    L = str(SIZES[-1])
    v = "pour"
    row = f"| {v} | " + " | ".join(report.fmt(results["D"][v][str(x)], 1) for x in SIZES) + " |"
    wrong = markdown.replace(row, row.replace(report.fmt(results["D"][v][L], 1), "987.6"))
    assert wrong != markdown
    with pytest.raises(AssertionError):
        test_every_number_in_the_tables_is_the_jsons(wrong, results, timings, exp)


# ----------------------------------------------------------------------------- bad input


def test_bad_sizes_with_3d_give_one_line(tmp_path, capsys):
    code, out, err = run(["demo", "--3d", "--out", tmp_path / "d", "--sizes", "12",
                          "--serial"], capsys)
    assert_one_line_error(code, err, "demo")
    assert "sizes" in err and "from 1 to 9" in err and out == ""
    assert not (tmp_path / "d").exists()


def test_an_out_that_is_a_file_with_3d_gives_one_line(tmp_path, capsys):
    f = tmp_path / "old.json"
    f.write_text("{}", encoding="utf-8")
    code, _, err = run(["demo", "--3d", "--out", f, "--serial"], capsys)
    assert_one_line_error(code, err, "demo")
    assert "expected a directory" in err
    assert f.read_text(encoding="utf-8") == "{}"


def test_run_demo3d_refuses_bad_sizes(tmp_path):
    with pytest.raises(ValueError, match=r"rpdhmm\.run_demo3d: argument 'sizes': expected "
                                         r"training-set sizes from 1 to 9, got \[0, 12\]"):
        report3d.run_demo3d(tmp_path, sizes=[0, 12], executor="serial")


# ----------------------------------------------------------------------------- the figures


def _views(api, exp, verb: str, orientation: bool = True):
    model = api.results.models[max(SIZES)]
    demo, req = report._fig7_demo(exp, verb)
    g = model.generate(req.scene, verb, req.trajector,
                       report.request_reference(model, verb, req.reference),
                       orientation=demo.orientation[0])
    return figures.pose_views(req.scene, req.trajector, req.reference, demo.trajectory, g,
                              demonstrated_orientation=demo.orientation if orientation else None,
                              object_size=(OBJECT_RADIUS, OBJECT_HEIGHT), verb=verb,
                              demonstration=demo.id)


def test_pose_views_show_what_they_say(api, exp):
    fig = figure_checks.render(_views(api, exp, "pour"))
    assert figure_checks.untrue_legend_entries(fig) == []
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 4
    for ax in panels:
        assert ax.get_xlabel() and ax.get_ylabel() and ax.get_title()
    for ax in panels[:3]:  # equal scales, the limits as set (no warning moved them)
        assert ax.get_aspect() == 1.0
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        bb = ax.get_window_extent()
        assert (x1 - x0) / bb.width == pytest.approx((y1 - y0) / bb.height, rel=0.02)
    assert [ax.get_title() for ax in panels] == ["top view (x, y)", "front view (x, z)",
                                                 "side view (y, z)", "orientation"]
    # the pour tilts about 90°: the orientation panel's demonstration curve says so
    demo_curve = panels[3].get_lines()[0].get_ydata()
    assert 60.0 < max(demo_curve) < 120.0
    # every object is labelled in every view
    n_objects = len(report._fig7_demo(exp, "pour")[1].scene.objects)
    for ax in panels[:3]:
        assert len(ax.texts) == n_objects


def test_pose_views_without_orientation_leave_the_panel_out(api, exp):
    fig = figure_checks.render(_views(api, exp, "rotate", orientation=False))
    assert figure_checks.untrue_legend_entries(fig) == []
    assert sum(ax.get_visible() for ax in fig.axes) == 3


def test_error_vs_size_names_its_error():
    fig = figures.error_vs_size({"pour": {2: 12.0, 4: 8.0}}, ylabel="orientation error [deg]")
    assert fig.axes[0].get_ylabel() == "orientation error [deg]"
    assert figures.error_vs_size({"pour": {2: 1.0}}).axes[0].get_ylabel() == \
        "generation error D [px] on RA-5"
