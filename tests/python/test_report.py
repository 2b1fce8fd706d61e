"""The main job's report (rpdhmm demo): its numbers, its HTML, its figures.

One real ``python -m rpdhmm demo`` run on a small configuration (TA-2 and
TA-4, state counts 6 and 10) is shared by the module; its ``results.json``
and ``report.md`` are compared with :func:`rpdhmm.experiments.paper.run_experiment`
on the same seed, sizes and configuration.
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

import rpdhmm
from rpdhmm import plotting
from rpdhmm.experiments import figures, report
from rpdhmm.experiments.demonstrator import NATURAL_FRAME, VERBS, make_experiment
from rpdhmm.experiments.paper import run_experiment
from rpdhmm.learner import LearnerConfig

SEED = 3
SIZES = (2, 4)
STATES = (6, 10)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
REPO = Path(__file__).resolve().parents[2]


def _has_pinocchio() -> bool:
    try:
        import pinocchio  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    proc = _run_demo(out)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "\r" not in proc.stderr and "[####" not in proc.stderr  # not a terminal: no bar
    assert "report.md" in proc.stdout
    return out


def _run_demo(out: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "rpdhmm", "demo", "--out", str(out), "--seed", str(SEED),
         "--sizes", ",".join(map(str, SIZES)), "--states", ",".join(map(str, STATES))],
        capture_output=True, text=True, env=env, timeout=300,
    )


@pytest.fixture(scope="module")
def api():
    return run_experiment(seed=SEED, sizes=SIZES, config=LearnerConfig(state_counts=STATES),
                          executor="serial")


@pytest.fixture(scope="module")
def results(demo_dir) -> dict:
    return json.loads((demo_dir / "results.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def timings(demo_dir) -> dict:
    return json.loads((demo_dir / "timings.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def markdown(demo_dir) -> str:
    return (demo_dir / "report.md").read_text(encoding="utf-8")


# ----------------------------------------------------------------------------- the numbers


def test_results_json_equals_the_api(results, api):
    Lmax = max(SIZES)
    assert results["seed"] == SEED and results["version"] == rpdhmm.__version__
    assert results["sizes"] == list(SIZES)
    assert results["table2"] == api.table2
    assert results["states"] == api.states
    assert results["reference_accuracy"] == pytest.approx(api.reference_accuracy, abs=0)
    assert results["reference_counts"] == list(api.reference_counts)
    assert results["reference_counts"][1] > 0  # L = 4 counts
    assert results["recognition_accuracy"] == pytest.approx(api.recognition_accuracy, abs=0)
    assert set(results["D"]) == set(api.D)
    for verb, per in api.D.items():
        assert set(results["D"][verb]) == {str(L) for L in per}
        for L, d in per.items():
            assert results["D"][verb][str(L)] == pytest.approx(d, rel=1e-12), (verb, L)
    for verb, d in api.D_variants.items():
        assert results["D_variants"][verb] == pytest.approx(d, rel=1e-12)
        assert results["D_anchoring"][verb] == pytest.approx(
            {"origin": d["origin/exact"], "paper": d["paper/exact"]}, rel=1e-12)
        # the default (origin anchoring, frame pin) is what D holds
        assert results["D_anchoring"][verb]["origin"] == pytest.approx(
            results["D"][verb][str(Lmax)], rel=1e-12)
    for verb, rep in api.reports[Lmax].items():
        for t, s in rep.type_scores.items():
            # a type that could not be fitted (-inf: no pair of objects in TA-9's
            # two-object scenes) is null in JSON
            want = s.loglik_per_frame if math.isfinite(s.loglik_per_frame) else None
            assert results["type_scores"][verb][t]["raw"] == pytest.approx(want)


def test_timings_json_holds_the_wall_clock_times(results, timings, api):
    assert set(timings["learn_seconds"]) == set(api.learn_seconds)
    assert all(s > 0 for s in timings["learn_seconds"].values())
    assert timings["demo_seconds"] >= timings["experiment_seconds"] > 0
    assert timings["seed"] == results["seed"] == SEED
    # results.json holds no wall-clock time, so that it is the same every run
    assert not [k for k in results if "seconds" in k]


def test_a_second_run_writes_the_same_results_json(demo_dir, tmp_path):
    proc = _run_demo(tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "results.json").read_bytes() == (demo_dir / "results.json").read_bytes()


def test_report_md_carries_the_numbers(markdown, results, timings, api):
    Lmax = max(SIZES)
    fmt = report.fmt
    for verb, per in api.D.items():
        row = f"| {verb} | " + " | ".join(fmt(per[L]) for L in api.sizes) + " |"
        assert row in markdown, row
    for verb, r in api.reports[Lmax].items():
        assert re.search(rf"\| {re.escape(verb)} \| {r.chosen_type} \| "
                         rf"{NATURAL_FRAME[verb]} \| (yes|\*\*no\*\*) \| {r.n_states} \|",
                         markdown), verb
        d = api.D_variants[verb]
        assert (f"| {verb} | {r.chosen_type} | " + " | ".join(
            fmt(d[k]) for k in report._VARIANTS) in markdown)
        assert f"| {verb} | {fmt(timings['learn_seconds'][verb])} |" in markdown
    right, total = api.reference_counts
    assert f"{right}/{total}" in markdown
    assert f"{100 * api.recognition_accuracy:.1f} %" in markdown
    for heading in ("Table I", "Table II", "Fig. 5", "Fig. 6", "Fig. 7", "Fig. 8", "Fig. 9",
                    "Learning time per verb", "Anchoring, start pin and start frame", "Robot"):
        assert f"## {heading}" in markdown, heading


def test_table_i_counts_come_from_the_data(markdown):
    exp = make_experiment(SEED)
    for L in SIZES:
        demos = exp.training(L)
        objs = np.mean([len(d.scene.objects) for d in demos])
        assert f"| TA-{L} | A (demonstrator) | 7 | {L} | {len(demos)} | {objs:.1f} |" in markdown
    assert "| RA-5 | A (demonstrator) | 7 | 5 | 35 |" in markdown
    assert "| TA-3 |" not in markdown  # only the sizes that were run


def test_fig7_numbers_are_the_models(results, api):
    f7 = results["fig7"]
    exp = make_experiment(SEED)
    demo = next(d for d in exp.test if d.id == f7["demonstration"])
    assert demo.verb == "place-on" and demo.trajector == f7["trajector"]
    assert set(f7["by_L"]) == {str(L) for L in SIZES if L in report.FIG7_SIZES}
    for L, d in f7["by_L"].items():
        model = api.models[int(L)]
        g = model.generate(demo.scene, "place-on", f7["trajector"],
                           report.request_reference(model, "place-on", f7["landmark"]))
        assert d["D"] == pytest.approx(rpdhmm.generation_error(demo.trajectory, g.trajectory))
        assert d["final_state_vertical_variance"] == pytest.approx(
            float(model["place-on"].hmm.covars_[-1][1, 1]))


def test_robot_section(results, markdown):
    rob = results["robot"]
    if _has_pinocchio():
        assert rob["available"] is True
        assert 0.0 <= rob["ik_success_rate"] <= 1.0
        assert rob["converged"] == round(rob["ik_success_rate"] * rob["waypoints"])
        assert rob["velocity_scale_factor"] >= 1.0
        assert rob["worst_position_residual_m"] >= 0.0
        assert f"{rob['converged']}/{rob['waypoints']}" in markdown
        assert "velocity scale factor" in markdown
    else:
        assert rob["available"] is False
        assert "Not run" in markdown


def test_robot_section_says_so_without_pinocchio(monkeypatch):
    monkeypatch.setitem(sys.modules, "rpdhmm.robot", None)
    if "robot" in vars(rpdhmm):  # not getattr: that would import it lazily
        monkeypatch.delattr(rpdhmm, "robot")
    summary = report.execute_on_robot(np.zeros((5, 2)))
    assert summary["available"] is False and summary["reason"]


# ----------------------------------------------------------------------------- the HTML


def test_html_is_the_same_document_and_self_contained(demo_dir, markdown):
    page = (demo_dir / "report.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "<style>" in page and "<link" not in page and "<script" not in page
    assert not re.search(r'(src|href)="https?:', page)
    images = re.findall(r'<img src="([^"]+)"', page)
    assert images == re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)
    assert len(images) >= 5
    for name in images:
        assert (demo_dir / name).is_file(), name
    assert page.count("<table>") == markdown.count("\n|---|") + markdown.startswith("|---|")
    for line in markdown.splitlines():
        if line.startswith("| ") and "**" not in line and "`" not in line:
            for cell in line.strip("|").split(" | "):
                cell = cell.strip()
                if cell:
                    assert f"<td>{_html(cell)}</td>" in page or f"<th>{_html(cell)}</th>" in page


def _html(text: str) -> str:
    import html

    return html.escape(text)


def test_inline_markup_is_escaped_and_converted():
    page = report.to_html([report.Paragraph("a <b> & `x<y` **z**"),
                           report.Table(["h"], [["`c`"]]), report.Bullets(["**b**"])], "t<")
    assert "<p>a &lt;b&gt; &amp; <code>x&lt;y</code> <strong>z</strong></p>" in page
    assert "<td><code>c</code></td>" in page and "<li><strong>b</strong></li>" in page
    assert "<title>t&lt;</title>" in page
    md = report.to_markdown([report.Heading("H", 2), report.Table(["a", "b"], [["1", "2"]])])
    assert md == "## H\n\n| a | b |\n|---|---|\n| 1 | 2 |\n"


# ----------------------------------------------------------------------------- the figures


def _png_content(path: Path) -> tuple[float, int]:
    from matplotlib import image

    assert path.read_bytes()[:8] == PNG_MAGIC, path
    img = image.imread(str(path))
    rgb = (np.asarray(img)[..., :3] * 255).round().astype(np.uint32)
    non_white = float(np.mean(np.any(rgb < 245, axis=-1)))
    colours = len(np.unique((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]))
    return non_white, colours


def test_demo_figures_are_pngs_with_content(demo_dir):
    names = sorted(p.name for p in demo_dir.glob("*.png"))
    expected = {"fig5_output_densities_place_on.png", "fig6_type_scores.png",
                "fig7_training_sizes_place_on.png", "fig8_combinations.png",
                "fig9_error_vs_size.png", "pairs_two_references.png"}
    if _has_pinocchio():
        expected |= {"robot_joints.png", "robot_tool_path.png"}
        try:
            import rpdhmm.robot.sim  # noqa: F401
        except ImportError:
            pass
        else:  # the [sim] extra: a keyframe strip per verb, and the video
            expected |= {f"robot_strip_{v.replace('-', '_')}.png" for v in VERBS}
            assert (demo_dir / "robot_sim.mp4").exists() or (demo_dir / "robot_sim.gif").exists()
            # and a second strip where a verb's first request was run with clearance
            sim = json.loads((demo_dir / "results.json").read_text())["simulation"]
            expected |= {f"robot_strip_{v.replace('-', '_')}_clearance.png"
                         for v in sim["strips_clearance"]}
    assert expected == set(names)
    for name in names:
        non_white, colours = _png_content(demo_dir / name)
        assert non_white > 0.04, (name, non_white)
        assert colours > 100, (name, colours)


def test_demo_simulation_has_the_runs_with_and_without_clearance(demo_dir):
    """Where a generated path touched another object the results carry the
    run with clearance beside it; elsewhere the run is the same, and the
    report's table has both columns."""
    pytest.importorskip("rpdhmm.robot.sim", exc_type=ImportError)
    sim = json.loads((demo_dir / "results.json").read_text())["simulation"]
    assert sim["available"] and sim["clearance_radius_px"] > 2 * 12.0
    first = {}
    for r in sim["requests"]:
        first.setdefault(r["verb"], r)
        c = r["constrained"]
        if c is None:  # no contact with another object: its own run
            assert r["success_with_clearance"] == r["success"]
            assert r["success"] or {k.split("/")[0] for k in r["contacts"]} <= {
                r["trajector"], r["landmark"], "board", "table"}
            continue
        assert not r["success"] and set(c["touched"]) <= {k.split("/")[0] for k in r["contacts"]}
        assert r["success_with_clearance"] == c["success"]
        assert c["ran"] == (c["why_not"] is None)
        if c["ran"]:  # the kept objects are not touched
            assert not {k.split("/")[0] for k in c["contacts"]} & set(c["kept_clear"])
    assert sim["constrained_succeeded"] == sum(r["success_with_clearance"]
                                               for r in sim["requests"])
    assert sim["constrained_succeeded"] >= sim["succeeded"]
    for row in sim["by_verb"].values():
        assert row["constrained_succeeded"] >= row["succeeded"]
    assert set(sim["strips_clearance"]) == {
        v for v, r in first.items() if r["constrained"] is not None and r["constrained"]["ran"]}
    md = (demo_dir / "report.md").read_text()
    assert "| succeeded | with clearance | re-run of touching | demonstrated |" in md
    assert (f"{sim['succeeded']}/{sim['total']} generated, {sim['constrained_succeeded']}/"
            f"{sim['total']} with clearance") in md


def _check_axes(fig, image_plane: bool = False) -> None:
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.axison and ax.get_label()
            != "<colorbar>"]
    assert axes
    for ax in axes:
        assert ax.get_xlabel() and ax.get_ylabel(), ax.get_title()
        if image_plane:
            assert ax.get_aspect() == 1.0
            x0, x1 = ax.get_xlim()
            y0, y1 = ax.get_ylim()
            assert x0 <= 0 and x1 >= 320 and y0 <= 0 and y1 >= 240  # y up: y0 < y1


def _fig7_place_on(api):
    """Fig. 7's RA-5 place-on demonstration, its request and the trajectory
    generated for it at every training-set size."""
    exp = make_experiment(SEED)
    demo, req = next((d, r) for d, r in zip(exp.test, exp.requests) if d.verb == "place-on")
    gen = {L: api.models[L].generate(req.scene, "place-on", req.trajector,
                                     report.request_reference(api.models[L], "place-on",
                                                              req.reference))
           for L in SIZES}
    return demo, req, gen


def test_figure_functions_label_every_axis(api, tmp_path):
    Lmax = max(SIZES)
    model = api.models[Lmax]
    fig = plotting.output_densities(model["place-on"])
    _check_axes(fig)
    assert [a.get_label() == "<colorbar>" for a in fig.axes] == [False] * 3 + [True]
    reports = api.reports[Lmax]
    fig = plotting.type_scores({v: r.type_scores for v, r in reports.items()},
                              {v: r.chosen_type for v, r in reports.items()})
    _check_axes(fig)
    assert sum(1 for a in fig.axes if a.get_visible() and a.axison) == 7
    demo, req, gen = _fig7_place_on(api)
    _check_axes(figures.training_sizes(req.scene, req.trajector, req.reference,
                                       demo.trajectory, gen), image_plane=True)
    gen8 = [model.generate(report.FIG8_SCENE, v, t, report.request_reference(model, v, r),
                           samples=2, seed=1) for v, t, r in report.FIG8_REQUESTS]
    fig = figures.combinations(report.FIG8_SCENE, report.FIG8_REQUESTS, gen8)
    _check_axes(fig, image_plane=True)
    assert sum(1 for a in fig.axes if a.get_visible()) == len(report.FIG8_REQUESTS) + 1
    _check_axes(figures.error_vs_size(api.D))
    fig = plotting.generated_trajectory(report.FIG8_SCENE, gen8[0], "obj3", "obj2")
    _check_axes(fig, image_plane=True)
    path = plotting.save(fig, tmp_path / "one.png")
    non_white, colours = _png_content(path)
    assert non_white > 0.04 and colours > 100


def test_fig8_jumps_over_either_landmark_to_opposite_sides(api):
    model = api.models[max(SIZES)]
    (a, b) = (model.generate(report.FIG8_SCENE, v, t, r) for v, t, r in report.FIG8_REQUESTS[:2])
    start = report.FIG8_SCENE["obj3"][0]
    assert a.trajectory[-1, 0] > start > b.trajectory[-1, 0]


def test_ellipse_of_a_covariance():
    w, h, ang = plotting.ellipse_1sigma(np.diag([9.0, 4.0]))
    assert (w, h) == pytest.approx((6.0, 4.0)) and math.isclose(abs(ang) % 180, 0, abs_tol=1e-9)
    c, s = math.cos(0.5), math.sin(0.5)
    R = np.array([[c, -s], [s, c]])
    w, h, ang = plotting.ellipse_1sigma(R @ np.diag([16.0, 1.0]) @ R.T)
    assert (w, h) == pytest.approx((8.0, 2.0))
    assert math.radians(ang) % math.pi == pytest.approx(0.5)


def test_run_demo_refuses_bad_sizes(tmp_path):
    with pytest.raises(ValueError, match="sizes"):
        report.run_demo(tmp_path, sizes=[0, 12], executor="serial")


# --------------------------------------------------------------------------
# figures show what their legends and titles say
# --------------------------------------------------------------------------


def _all_figures(api) -> dict:
    """Every figure of rpdhmm.experiments.figures, drawn from the small experiment."""
    Lmax = max(SIZES)
    model = api.models[Lmax]
    reports = api.reports[Lmax]
    demo, req, gen = _fig7_place_on(api)
    gen8 = [model.generate(report.FIG8_SCENE, v, t, report.request_reference(model, v, r),
                           samples=2, seed=1) for v, t, r in report.FIG8_REQUESTS]
    return {
        "fig5": plotting.output_densities(model["place-on"]),
        "fig6": plotting.type_scores({v: r.type_scores for v, r in reports.items()},
                                    {v: r.chosen_type for v, r in reports.items()}),
        "fig7": figures.training_sizes(req.scene, req.trajector, req.reference,
                                       demo.trajectory, gen),
        "fig8": figures.combinations(report.FIG8_SCENE, report.FIG8_REQUESTS, gen8),
        "fig9": figures.error_vs_size(api.D),
        "generated": plotting.generated_trajectory(report.FIG8_SCENE, gen8[0], "obj3", "obj2"),
        "frames": plotting.frame_types(),
    }


def test_every_legend_entry_is_drawn(api):
    for name, fig in _all_figures(api).items():
        assert figure_checks.untrue_legend_entries(fig) == [], name


def _type_scores(reduces: bool):
    from rpdhmm.learner import TypeScore

    per = {"C1": TypeScore("C1", -9.0, -9.03, ["box"] * 3, reduces_to="C3" if reduces else None),
           "C2": TypeScore("C2", -10.0, -10.03, ["box"] * 3),
           "C3": TypeScore("C3", -9.5, -9.5, ["x0"] * 3),
           "C4": TypeScore("C4", -12.0, -12.0, ["center"] * 3)}
    return {"place-on": per, "raise": dict(per)}, {"place-on": "C2", "raise": "C3"}


def _bar_pairs(ax):
    """(raw, penalised) bar pairs of one Fig. 6 panel, in type order."""
    bars = sorted((p for c in ax.containers for p in c), key=lambda p: p.get_x())
    assert len(bars) % 2 == 0
    return list(zip(bars[::2], bars[1::2]))


def test_fig6_penalised_bars_differ_from_raw_ones_and_the_legend_is_true(api):
    reports = api.reports[max(SIZES)]
    for scores, chosen in (
        ({v: r.type_scores for v, r in reports.items()},
         {v: r.chosen_type for v, r in reports.items()}),
        _type_scores(False),
        _type_scores(True),
    ):
        fig = figure_checks.render(plotting.type_scores(scores, chosen))
        assert figure_checks.untrue_legend_entries(fig) == []
        panels = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
        assert len(panels) == len(scores)
        for ax, per in zip(panels, scores.values()):
            pairs = _bar_pairs(ax)
            # a type that could not be fitted has no bars ("n/a")
            fitted = [s for s in per.values() if math.isfinite(s.loglik_per_frame)]
            assert len(pairs) == len(fitted)
            assert sum(t.get_text() == "n/a" for t in ax.texts) == len(per) - len(fitted)
            for (raw, pen), s in zip(pairs, fitted):
                # the two bars of a type look different even when their heights agree
                assert pen.get_hatch() and raw.get_hatch() != pen.get_hatch()
                # a type equivalent to a simpler one is drawn faded, the others are not
                assert ((raw.get_alpha() or 1.0) < 1.0) == bool(s.reduces_to)
        text = figure_checks.legend_texts(fig).lower()
        reduces = any(s.reduces_to for per in scores.values() for s in per.values())
        # the legend speaks of hatching and equivalent types only for what is drawn
        assert ("equivalent" in text) == reduces, text
        assert "hatch" not in text or any(
            p.get_hatch() for ax in panels for pair in _bar_pairs(ax) for p in pair)
        pen_entry = next(lb for lb in figure_checks.legend_labels(fig)
                         if lb.startswith("penalised"))
        (entry, _), = figure_checks.labelled_artists(fig, pen_entry)
        assert all(p.get_hatch() for p in entry)


def _band(ax):
    return [a for a in (*ax.patches, *ax.collections) if a.get_label().startswith("1-σ band")]


def test_trajectory_figures_draw_the_1sigma_band_they_announce(api):
    figs = _all_figures(api)
    for name in ("fig8", "generated"):
        fig = figure_checks.render(figs[name])
        panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_title() != "all requests"]
        assert panels
        for ax in panels:
            bands = _band(ax)
            assert len(bands) == 1, (name, ax.get_title())
            assert figure_checks.is_drawn(bands[0], ax)
            face = bands[0].get_facecolor()
            assert np.asarray(face).reshape(-1, 4)[:, 3].min() > 0
        assert "shaded" not in figure_checks.titles(fig)


def test_the_band_spans_one_standard_deviation_across_the_path():
    T, sigma = 40, 4.0
    x = np.column_stack([np.linspace(60.0, 260.0, T), np.full(T, 120.0)])
    g = rpdhmm.Generated(x, np.tile(np.eye(2) * sigma**2, (T, 1, 1)), np.empty((0, T, 2)),
                         verb="slide")
    scene = rpdhmm.Scene({"cup": x[0], "box": [160.0, 60.0]})
    fig = figure_checks.render(plotting.generated_trajectory(scene, g, "cup"))
    ax = fig.axes[0]
    (band,) = _band(ax)
    ext = band.get_window_extent().transformed(ax.transData.inverted())
    assert ext.y0 == pytest.approx(120.0 - sigma, abs=0.05)
    assert ext.y1 == pytest.approx(120.0 + sigma, abs=0.05)
    assert ext.x0 == pytest.approx(60.0 - sigma, abs=0.05)
    assert "4.0 px" in band.get_label()


def test_fig5_marks_the_frame_origin(api):
    model = api.models[max(SIZES)]["place-on"]
    fig = figure_checks.render(plotting.output_densities(model))
    labels = figure_checks.legend_labels(fig)
    assert any(lb.startswith("origin") for lb in labels), labels
    assert figure_checks.untrue_legend_entries(fig) == []


def test_frame_types_figure_draws_the_library_frames():
    scene = rpdhmm.Scene({"cup": [80.0, 140.0], "box": [190.0, 70.0]})
    other = np.array([255.0, 40.0])
    fig = figure_checks.render(plotting.frame_types(scene, "cup", "box", other_start=other))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title().split(":")[0] for ax in panels] == ["C1", "C2", "C3", "C4"]
    for ax, kind in zip(panels, ("C1", "C2", "C3", "C4")):
        arrows = {t.get_gid(): t for t in ax.texts if t.get_gid()}
        for start, x1 in (("start", scene["cup"]), ("other", other)):
            frame = rpdhmm.make_frame(kind, x1, scene["box"], scene.center)
            for axis in (0, 1):
                arrow = arrows[f"{kind} {start} axis {axis}"]
                origin, tip = np.asarray(arrow.xyann), np.asarray(arrow.xy)
                np.testing.assert_allclose(origin, frame.origin, atol=1e-9)
                direction = (tip - origin) / np.linalg.norm(tip - origin)
                np.testing.assert_allclose(direction, frame.R[:, axis], atol=1e-9)
    # C1 mirrors x for the start left of the box, not for the one on its right
    c1 = {t.get_gid(): t for t in panels[0].texts if t.get_gid()}
    assert c1["C1 start axis 0"].xy[0] < scene["box"][0] < c1["C1 other axis 0"].xy[0]
    assert figure_checks.untrue_legend_entries(fig) == []


def test_frame_figure_tool_writes_a_small_png(tmp_path):
    out = tmp_path / "frames.png"
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "frame_figure.py"), "-o",
                           str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == PNG_MAGIC
    assert out.stat().st_size < 200_000
    committed = REPO / "docs" / "frames.png"
    assert committed.read_bytes()[:8] == PNG_MAGIC and committed.stat().st_size < 200_000
